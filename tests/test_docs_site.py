"""The docs site (mkdocs.yml) builds in strict mode, and its results page shows every table.

The build needs the ``docs`` extra (``pip install -e ".[docs]"``); without it the build test is
skipped, the checks of the sources still run.
"""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from ctr_oct_env import publish

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / publish.RESULTS_DIR
PAGE = ROOT / "docs" / "results.md"
ACROSS_SEEDS = ("eval_", "eval3d_", "benchmark_")  # the result files the results page shows
DOCS_MODULES = ("mkdocs", "material", "mkdocstrings", "mkdocstrings_handlers.python")


def _missing_docs_modules() -> list[str]:
    missing = []
    for name in DOCS_MODULES:
        try:
            found = importlib.util.find_spec(name) is not None
        except ModuleNotFoundError:
            found = False
        if not found:
            missing.append(name)
    return missing


def test_mkdocs_build_strict(tmp_path: Path) -> None:
    missing = _missing_docs_modules()
    if missing:
        pytest.skip(f'the docs extra is not installed (pip install -e ".[docs]"): no {missing}')
    site = tmp_path / "site"
    out = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(ROOT / "mkdocs.yml"),
         "-d", str(site)],
        cwd=ROOT, capture_output=True, text=True, timeout=600,
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1"},
    )  # fmt: skip
    assert out.returncode == 0, f"mkdocs build --strict failed:\n{out.stdout}\n{out.stderr}"
    results = (site / "results" / "index.html").read_text()
    assert results.count("<table>") >= 10  # the blocks' tables render as tables
    for png in sorted(RESULTS.glob("*.png")):
        assert (site / "results" / png.name).is_file(), png.name
    api = (site / "api" / "evaluation" / "index.html").read_text()
    assert "run_seeds" in api and "Policy" in api  # the API reference comes from docstrings
    assert ":func:" not in api and ":class:" not in api  # Sphinx roles shown as code
    home = (site / "index.html").read_text()
    assert "How to cite" in home and "constraints.txt" in home  # the README's shared sections


def test_results_page_shows_every_evaluation_and_benchmark_file() -> None:
    shown = {b.name for b in publish.blocks(PAGE.read_text())}
    files = {f.stem for f in RESULTS.glob("*.md") if f.name.startswith(ACROSS_SEEDS)}
    assert files, "no evaluation or benchmark result files"
    assert not files - shown, f"docs/results.md lacks the blocks {sorted(files - shown)}"
    assert not shown - files, f"docs/results.md shows other blocks {sorted(shown - files)}"
    figures = {f.name for f in RESULTS.glob("*.png") if f.name.startswith(ACROSS_SEEDS)}
    linked = set(re.findall(r"\]\(results/([^)]+\.png)\)", PAGE.read_text()))
    assert figures <= linked, f"docs/results.md lacks the figures {sorted(figures - linked)}"


def test_every_page_is_in_the_nav_and_the_site_is_ignored() -> None:
    config = (ROOT / "mkdocs.yml").read_text()
    nav = set(re.findall(r":\s+([\w/]+\.md)\s*$", config, re.M))
    pages = {p.relative_to(ROOT / "docs").as_posix() for p in (ROOT / "docs").rglob("*.md")}
    pages = {p for p in pages if not p.startswith("results/")}  # fragments, shown in blocks
    assert pages == nav, f"pages outside the nav: {sorted(pages - nav)}; missing: {nav - pages}"
    assert "site/" in (ROOT / ".gitignore").read_text().split()
    extra = re.search(r"^docs = \[(.*)\]$", (ROOT / "pyproject.toml").read_text(), re.M)
    assert extra, "pyproject.toml has no docs extra"
    for package in ("mkdocs>=", "mkdocs-material>=", "mkdocstrings[python]>="):
        assert f'"{package}' in extra.group(1), package


def test_how_to_add_a_row_gives_a_valid_spec(tmp_path: Path) -> None:
    import yaml

    from ctr_oct_env.agents import benchmark
    from ctr_oct_env.agents.config import load_config

    example = re.search(
        r"<!-- results-row-example[^>]*-->\s*```yaml\n(.*?)```", PAGE.read_text(), re.S
    )
    assert example, "docs/results.md lost its marked spec example"
    spec = yaml.safe_load((ROOT / "configs" / "benchmarks" / "default.yaml").read_text())
    spec["agents"] = yaml.safe_load(example.group(1))["agents"]
    (tmp_path / "row.yaml").write_text(yaml.safe_dump(spec))
    loaded = benchmark.load_spec(tmp_path / "row.yaml")
    for agent in loaded.agents:  # each has a shipped training config
        load_config(agent.algo, agent.env, agent.config)
