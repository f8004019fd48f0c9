# The docs site: `pip install -e ".[docs]"`, then `mkdocs serve` (http://127.0.0.1:8000) or
# `mkdocs build --strict` (what CI and tests/test_docs_site.py run; the site goes to site/).
site_name: ctr-oct-env
site_description: >-
  Gymnasium simulator of a concentric tube robot positioned under OCT guidance (Baran et al.),
  with the paper's visual servo and stable-baselines3 agents.
docs_dir: docs
site_dir: site

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      toggle: {icon: material/brightness-7, name: Dark mode}
    - scheme: slate
      toggle: {icon: material/brightness-4, name: Light mode}

# The fragments of docs/results/*.md are shown inside the pages' result blocks
# (ctr_oct_env/publish.py); they are not pages of their own (their figures, *.png, are files
# of the site). _griffe/ holds the docstring extension of the API reference.
exclude_docs: |
  results/*.md
  _griffe/

# Every link between pages, to a heading or to a figure must resolve (strict mode fails on a
# warning). The pages name files outside docs/ (README.md, source files, configs) as `code`,
# never as links, so the same text reads on GitHub and here; the home page includes README
# sections through pymdownx.snippets (those between `--8<--` markers, which hold no links).
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

nav:
  - Home: index.md
  - Results: results.md
  - Your own agent: own_agent.md
  - Guides:
      - Architecture: ARCHITECTURE.md
      - Agents and the harness: agents.md
      - Table II in simulation: table2.md
      - 3-D positioning: 3d.md
      - Imaging: imaging.md
      - Tracking: tracking.md
      - Stages: stages.md
      - The bench bridge: bridge.md
      - Calibration: calibration.md
  - API reference:
      - Environments: api/envs.md
      - Simulator: api/simulator.md
      - Tasks: api/tasks.md
      - Kinematics: api/kinematics.md
      - OCT imaging: api/oct.md
      - Tracking: api/tracking.md
      - Calibration: api/calibration.md
      - Evaluation harness: api/evaluation.md
      - Baselines (servos): api/baselines.md
      - Loading agents: api/agents.md

markdown_extensions:
  - tables
  - admonition
  - attr_list
  - md_in_html
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: [!relative $config_dir]
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          # The repository root: ctr_oct_env/, and agents/ and baselines/, which install as
          # ctr_oct_env.agents and ctr_oct_env.baselines (pyproject's package-dir); their pages
          # load them by folder and give them their installed names as headings.
          # Run mkdocs from the repository root: the extension's path is relative to it.
          paths: ["."]
          options:
            extensions: [docs/_griffe/sphinx_roles.py]
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: true
            merge_init_into_class: true
            show_signature_annotations: true
            separate_signature: true
