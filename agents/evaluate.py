"""``ctr-oct evaluate``: every policy on the same held-out seeded starts and targets, on any id.

A protocol over the shared harness (:mod:`ctr_oct_env.evaluation`, the same code as the servo's
Table II). Each episode seed fixes the start and the target (the env draws them from
``reset(seed=...)`` before any rendering, so ``CTROCT-Coords-v1``, ``-Image-v1`` and ``-Goal-v1``
give the same start and target for a seed, and so do the volume's ``CTROCT3D-*`` ids among
themselves). Held-out seeds start at :data:`~ctr_oct_env.seeds.HELD_OUT_SEED` (1 000 000),
disjoint from the training workers' seeds (< 50 000) and the EvalCallback's (50 000 + training
seed). Each policy runs on the id it observes (:func:`run_id`), on the nominal simulator and on
a domain-randomized one (the robustness condition). One loop, one aggregate and one table for
the plane and the volume: success, final error, iterations and **bench time** to success (the
episode's stage motion and image acquisitions on the instrument, ``info["episode_bench_s"]``).
"""

from __future__ import annotations

import json
import shutil
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm import tqdm

from ctr_oct_env import evaluation, publish
from ctr_oct_env.agents.loading import (
    DEFAULT_POLICIES,
    MODELS_DIR,
    SHIPPED,
    PolicySpec,
    build_policy,
    model_note,
    observed_config,
    observes_volume,
    resolve_policy,
)
from ctr_oct_env.baselines.servos import SERVOS, VOLUME_SERVOS
from ctr_oct_env.envs import EnvConfig
from ctr_oct_env.evaluation import Outcome
from ctr_oct_env.oct import SAMPLE_PRESETS
from ctr_oct_env.registration import (
    PLANE_IDS,
    VOLUME_IDS,
    at_version,
    family,
    latest,
    simulator_version,
)
from ctr_oct_env.seeds import split_seeds

BASELINES: tuple[str, ...] = ("servo", "servo-tuned")  # the paper's servo and the tuned one
DEFAULT_EPISODES = 100
CONDITIONS: dict[str, bool] = {"nominal": False, "randomized": True}  # randomization on?
PUBLISHED_FIGURES = ("error_vs_iteration.png", "success_vs_tolerance.png")


# The ids every policy of a family may run on at their version (each on the one it observes)
COORDS_FAMILIES = ("CTROCT-Coords", "CTROCT3D-Coords")


def default_policies(env_id: str | None = None) -> tuple[str, ...]:
    """What ``ctr-oct evaluate`` compares when no policy is named: on a plane id (or none) the
    servos and the shipped plane agents (:data:`DEFAULT_POLICIES`), on a volume id the volume's
    servos and the shipped volume models present in this checkout."""
    if env_id is None or env_id not in VOLUME_IDS:
        return DEFAULT_POLICIES
    shipped = [n for n, d in SHIPPED.items()
               if observes_volume(MODELS_DIR / d) and (MODELS_DIR / d / "model.zip").is_file()]
    return (*(n for n in SERVOS if n in VOLUME_SERVOS), *shipped)  # fmt: skip


def run_id(spec: PolicySpec, env_id: str | None) -> str:
    """The id the policy ``spec`` runs on: with no ``env_id`` the latest version of the id it
    observes; with a Coords ``env_id`` (plane or volume) the id it observes at that version
    (:func:`~ctr_oct_env.registration.at_version` of its simulator's); with
    any other ``env_id``, that id, for a policy that observes it. Refuses the rest in one line."""
    if env_id is None:
        return latest(spec.env_id)
    if env_id not in (*PLANE_IDS, *VOLUME_IDS):
        raise ValueError(f"unknown env {env_id!r}; choose from {[*PLANE_IDS, *VOLUME_IDS]}")
    volume = env_id in VOLUME_IDS
    own = at_version(spec.env_id, simulator_version(env_id))
    if (own in VOLUME_IDS) != volume:
        kind, other = ("a volume", "a plane") if volume else ("a plane", "a volume")
        raise ValueError(
            f"policy {spec.name!r} observes {spec.env_id}, {other} id, and {env_id} is {kind} "
            f"id: give policies of {kind} id (on {env_id}: {', '.join(default_policies(env_id))}"
            " or a model folder)"
        )
    if family(env_id) in COORDS_FAMILIES or family(own) == family(env_id):
        return own
    raise ValueError(f"policy {spec.name!r} observes {spec.env_id}, not {env_id}: give "
                     f"--policies that observe {env_id}")  # fmt: skip


def sample_conditions(base: Any = None, volume: bool = False) -> tuple[str, ...]:
    """``"randomized:<preset>"`` for each sample preset the randomization draws from: the
    randomized condition with the sample held to that preset (the rest still drawn)."""
    cfg = EnvConfig.of_family(base, volume)
    return tuple(f"randomized:{s}" for s in cfg.randomization.samples)


def env_config(base: Any, condition: str, volume: bool = False) -> EnvConfig:
    """The base config (of a plane, or with ``volume`` of a volume) with the condition's domain
    randomization on or off; a condition ``"randomized:<preset>"`` also holds the sample to that
    preset."""
    cfg = EnvConfig.of_family(base, volume)
    kind, _, sample = condition.partition(":")
    held = not sample or (kind == "randomized" and sample in SAMPLE_PRESETS)
    if kind not in CONDITIONS or not held:
        raise ValueError(
            f"unknown condition {condition!r}; choose from {list(CONDITIONS)} or "
            f"'randomized:<sample>' with a sample of {list(SAMPLE_PRESETS)}"
        )
    rnd = cfg.randomization.replace(enabled=CONDITIONS[kind])
    if sample:
        rnd = rnd.replace(samples=(sample,))
    return cfg.replace(randomization=rnd)


HEADER = (
    "policy", "env", "success %", "final error median µm", "final error IQM µm",
    "iterations to success median", "IQM", "bench s to success median", "straightness", "lost",
    "failures", "ms/step env + policy",
)  # fmt: skip


def table(summary: dict[str, dict[str, Any]]) -> str:
    """Markdown table of one condition's aggregates (policy → aggregate)."""
    rows = [
        [
            name,
            a["env_id"].removeprefix("CTROCT-"),
            a["success_rate"].fmt(0, 100),
            a["final_error_median_um"].fmt(),
            a["final_error_iqm_um"].fmt(),
            a["iterations_to_success_median"].fmt(),
            a["iterations_to_success_iqm"].fmt(),
            a["bench_s_to_success_median"].fmt(2),
            f"{a['straightness_median']:.2f}",
            str(a["tracking_losses"]),
            str(a["failures"]),
            f"{a['env_ms_per_step']:.2f} + {a['policy_ms_per_step']:.2f}",
        ]
        for name, a in summary.items()
    ]
    return evaluation.markdown_table(HEADER, rows)


def evaluate(
    policies: Sequence[str] | None = None,
    env_id: str | None = None,
    episodes: int = DEFAULT_EPISODES,
    seeds: Sequence[int] | None = None,
    out: str | Path = "reports/eval",
    config: Any = None,
    task: str | None = None,
    conditions: Sequence[str] = tuple(CONDITIONS),
    plots: bool = True,
    progress: bool = True,
    tolerance_um: float | None = None,
    say: Callable[[str], None] | None = None,
    split: str = "test",
) -> tuple[str, dict[str, Any]]:
    """Run the comparison, write the report folder; return (Markdown tables, results).

    ``policies``: names (a comma-separated entry is several), None: :func:`default_policies`
    of ``env_id``. Each runs on :func:`run_id` (``env_id`` None: the id it observes, plane or
    volume); ``config`` (a preset name, YAML path or mapping) is read for each policy's family.
    ``split``: the seed range of the episodes (``ctr_oct_env.seeds``): "test" (the held-out
    seeds of the published tables), "validation" (for decisions) or "tuning"; ``seeds``
    replaces it. ``task``: the protocol (the plane's x, y, xy; a volume's also z, xyz).

    ``tolerance_um`` (µm) replaces the config's success radius ξ (``task.tolerance_um``); an
    agent trained on a tolerance-conditioned task runs on the env that observes it
    (:func:`observed_config`), so it sees that ξ.
    ``say`` (the command line: a line on stderr) gets the lines for the user before the
    episodes: that the kernels compile on a first run, which file a model folder stands for.
    The kernels are compiled (or loaded) on a throwaway env before the timed episodes, so their
    ms per step leave that time out; the episodes themselves are the same either way.
    """
    say = say or _quiet
    if episodes < 1 and not seeds:
        raise ValueError("--episodes must be at least 1")
    listed = default_policies(env_id) if policies is None else policies
    names = list(dict.fromkeys(n for p in listed for n in p.split(",") if n))
    specs = [resolve_policy(p) for p in names]
    labels = [s.name for s in specs]
    twins = sorted({n for n in labels if labels.count(n) > 1})
    if twins:  # their rows would overwrite each other's
        raise ValueError(f"policies {list(names)} share the name(s) {twins}: give each a "
                         "distinct file or folder name")  # fmt: skip
    ids = {s.name: run_id(s, env_id) for s in specs}  # a clear error before any episode

    def base(spec: PolicySpec) -> EnvConfig:
        volume = ids[spec.name] in VOLUME_IDS
        cfg = EnvConfig.of_family(config, volume)
        if tolerance_um is not None:
            cfg = cfg.replace(task=cfg.task.replace(tolerance_um=tolerance_um))
        for cond in conditions:
            env_config(cfg, cond, volume)
        return cfg

    bases = {s.name: base(s) for s in specs}
    seed_list = list(seeds) if seeds else split_seeds(split, episodes)
    for name, spec in zip(names, specs, strict=True):
        note = model_note(name, spec)
        if note:
            say(note)
    evaluation.compile_notice(len(seed_list), say)  # before the first env: making one compiles
    cells: dict[tuple[str, str], tuple[gym.Env, Any]] = {}
    for cond in conditions:  # build every policy up front: bad input fails before any episode
        for spec in specs:
            rid = ids[spec.name]
            cfg = env_config(bases[spec.name], cond, rid in VOLUME_IDS)
            env = gym.make(rid, config=observed_config(spec, cfg), task=task)
            cells[(cond, spec.name)] = (env, build_policy(spec, env))
    batched = {  # the episodes run side by side on native vector envs, the numbers unchanged
        key: evaluation.batched_env(env.spec.id, len(seed_list), config=env.unwrapped.config)
        for key, (env, _) in cells.items()
    }
    warm = {(env.spec.id, cond): env for (cond, _), (env, _) in cells.items()}
    for env in warm.values():  # kernels compiled or loaded here, outside the timed steps
        evaluation.warm_up(env.spec.id, len(seed_list), config=env.unwrapped.config)
    t0 = time.perf_counter()
    results: dict[str, dict[str, list[Outcome]]] = {c: {} for c in conditions}
    with tqdm(
        total=len(cells) * len(seed_list), desc="evaluate", unit="ep", disable=not progress
    ) as bar:

        def report(o: Outcome) -> None:
            if o.error is not None:
                tqdm.write(f"episode failed: {o.policy} seed {o.seed}: {o.error}")
            bar.update(1)

        for (cond, name), (_, policy) in cells.items():
            bar.set_postfix_str(f"{name} ({cond})")
            venv = batched[(cond, name)]
            results[cond][name] = evaluation.run_batched(venv, policy, seed_list, name, report)
            venv.close()
    wall = time.perf_counter() - t0
    summary = {
        cond: {
            s.name: {**evaluation.aggregate(results[cond][s.name]), "env_id": ids[s.name]}
            for s in specs
        }
        for cond in conditions
    }
    md = "".join(f"\n### {c}\n\n{table(summary[c])}" for c in conditions)
    meta = {
        "policies": [_spec_meta(s) for s in specs],
        "seeds": seed_list,
        "task": task,
        "tolerance_um": tolerance_um,
        "env_id": env_id,
        "conditions": list(conditions),
        "wall_clock_s": round(wall, 1),
    }
    out_dir = Path(out)
    out_dir.mkdir(parents=True, exist_ok=True)
    _write(out_dir, results, summary, meta, md)
    figures: list[str] = []
    if plots:
        from ctr_oct_env.agents import report_plots

        envs = {key: env for key, (env, _) in cells.items()}
        figures = report_plots.write_all(out_dir, results, summary, envs)
    _write_report(out_dir, md, meta, figures)
    return md, {"meta": meta, "summary": summary, "results": results, "specs": specs}


def _quiet(line: str) -> None:
    """Says nothing (the default ``say`` of a library call)."""


def _spec_meta(spec: PolicySpec) -> dict[str, Any]:
    return {**asdict(spec), "path": str(spec.path) if spec.path else None}


def _write(out: Path, results: dict, summary: dict, meta: dict, md: str) -> None:
    rows, traces = [], []
    for cond, by_policy in results.items():
        for name, outcomes in by_policy.items():
            env_id = summary[cond][name]["env_id"]
            r, t = evaluation.episode_rows(outcomes, condition=cond, env_id=env_id)
            rows += r
            traces += t
    evaluation.write_episodes(out, rows, traces)
    jsonable = {c: {p: evaluation.jsonable(a) for p, a in s.items()} for c, s in summary.items()}
    (out / "summary.json").write_text(
        json.dumps({"meta": meta, "summary": jsonable}, indent=2, default=str)
    )


def _write_report(out_dir: Path, md: str, meta: dict[str, Any], figures: list[str]) -> None:
    text = f"# Evaluation: servo vs agents\n\n{describe(meta)}\n{md}\n{policy_legend(meta)}\n"
    for fig in figures:
        text += f"![{fig}]({fig})\n\n"
    text += "Files: `episodes.csv` (one row per episode), `episodes.json` (with error and tip "
    text += "traces), `summary.json` (aggregates with intervals).\n"
    (out_dir / "report.md").write_text(text)


def describe(meta: dict[str, Any]) -> str:
    """The protocol of a run, in words (printed above its tables)."""
    seeds = meta["seeds"]
    names = ", ".join(p["name"] for p in meta["policies"])
    return (
        f"Policies: {names}. {len(seeds)} held-out episodes per policy and condition, seeds "
        f"{seeds[0]}–{seeds[-1]} (the same starts and targets for every policy of a family), task "
        f"{meta['task'] or 'from the config (default: xy in a plane, xyz in a volume)'}"
        + (f", ξ = {meta['tolerance_um']:g} µm" if meta.get("tolerance_um") is not None else "")
        + f"; wall-clock {meta['wall_clock_s']} s.\n\n{DEFINITIONS}"
    )


DEFINITIONS = (  # what the tables' figures mean (report.md, the published protocol, stdout)
    "Success: the episode ended with the tracked error within ξ *and* the true error "
    "within ξ. Final error: true error at the last iteration. Iterations to success count "
    "every env step of successful episodes, the servo's probing moves included. Bench s to "
    "success: the time of a successful episode on the instrument (stage motion at the stages' "
    "speeds, image acquisitions), median. Brackets: "
    "95 % percentile-bootstrap intervals over episodes (scipy.stats.bootstrap). IQM: "
    "interquartile mean. Straightness: true tip path length / start-to-end distance. "
    "Failures: lost track, solver failure (on -v0 also the true tip out of the field), or an "
    "episode that raised.\n"
)
SERVO_LEGEND = {  # the servo variants of agents/loading.py (baselines/servos.py), in a phrase
    "servo": "the paper's visual servo (probing-move Jacobian, Δq = −λ Ĵ⁻¹ e) at λ = 0.1",
    "servo-broyden": "the paper's servo with rank-one Broyden updates of its Jacobian",
    "servo-adaptive": "the paper's servo with an adaptive gain λ(‖e‖)",
    "servo-broyden-adaptive": "the paper's servo with Broyden updates and the adaptive gain",
    "servo-tuned": "the servo with every parameter chosen by `ctr-oct sweep servo` on tuning "
    "seeds (never the held-out ones), frozen in configs/servo_tuned.yaml",
    "servo3d": "the servo on a volume (probing-move 3-by-k Jacobian, Δa = −λ Ĵ⁺ e) at λ = 0.3",
    "servo3d-fast": "the servo on a volume at λ = 0.6",
    "servo3d-tuned": "the servo on a volume with every parameter chosen by `ctr-oct sweep "
    "servo3d` on tuning seeds, frozen in configs/servo3d_tuned.yaml",
}


def policy_legend(meta: dict[str, Any]) -> str:
    """What each evaluated policy is, a line each (report.md and the command's stdout)."""
    lines = []
    for p in meta["policies"]:
        what = SERVO_LEGEND.get(p["name"], "a servo variant")
        if p["kind"] == "agent":
            algo = str((p.get("meta") or {}).get("algo", "?")).upper()
            what = f"{algo} agent trained on {p['env_id']} ({p['path']})"
        lines.append(f"- {p['name']}: {what}")
    return "Policies:\n" + "\n".join(lines) + "\n"


def legend(meta: dict[str, Any]) -> str:
    """The legend printed under the tables: the policies, then what the figures mean."""
    return f"{policy_legend(meta)}\n{DEFINITIONS}"


def publish_results(result: dict[str, Any], report_dir: Path, command: str, folder: Path) -> None:
    """The README's evaluation blocks: protocol, one table per condition, the agents, figures."""
    meta, summary = result["meta"], result["summary"]
    publish.write_result("eval_protocol", describe(meta), command, folder)
    for cond in meta["conditions"]:
        publish.write_result(f"eval_{cond}", table(summary[cond]), command, folder)
    publish.write_result("eval_agents", _agents_table(result["specs"]), command, folder)
    publish.write_result("eval_findings", findings(summary), command, folder)
    for fig in PUBLISHED_FIGURES:
        if (report_dir / fig).is_file():
            shutil.copy(report_dir / fig, folder / fig)


def publish_samples(result: dict[str, Any], command: str, folder: Path) -> None:
    """The per-sample block (``eval_samples``): a table for each condition of the run, the
    nominal one first, then the randomized condition held to each sample preset."""
    meta, summary = result["meta"], result["summary"]
    body = describe(meta) + "".join(
        f"\n{c.replace(':', ', sample ')}:\n\n{table(summary[c])}" for c in meta["conditions"]
    )
    publish.write_result("eval_samples", body, command, folder)


def tolerance_block(tolerance_um: float) -> str:
    """The result name of an evaluation at ξ = ``tolerance_um`` µm (``eval_xi_10um``)."""
    return f"eval_xi_{tolerance_um:g}um".replace(".", "_")


def publish_tolerance(result: dict[str, Any], command: str, folder: Path) -> str:
    """One block for an evaluation at a chosen ξ: its protocol and a table per condition."""
    meta, summary = result["meta"], result["summary"]
    if meta.get("tolerance_um") is None:
        raise ValueError("publish_tolerance needs an evaluation run with tolerance_um")
    body = describe(meta) + "".join(
        f"\n{c}:\n\n{table(summary[c])}" for c in meta["conditions"]
    )
    name = tolerance_block(meta["tolerance_um"])
    publish.write_result(name, body, command, folder)
    return name


def _agents_table(specs: Sequence[PolicySpec]) -> str:
    """Where each evaluated agent comes from: its training run as its meta.json records it."""
    rows = []
    for s in specs:
        if s.kind != "agent":
            continue
        m = s.meta or {}
        pretrain = (m.get("config") or {}).get("pretrain")
        distill = m.get("distill") or {}
        steps = f"{m['timesteps']:,}" if isinstance(m.get("timesteps"), int) else "?"
        rows.append(
            [
                s.name,
                f"{str(m.get('algo', '?')).upper()}, `{s.env_id}`",
                str(m.get("seed", "?")),
                steps + (f" + DAgger {distill['samples']:,} samples" if distill else ""),
                f"{m.get('wall_clock_s', '?')} s"
                + (" (with encoder pretraining)" if pretrain else "")
                + (" (this run; it resumed an earlier one)" if m.get("resumed_from") else ""),
                _first_good_evaluation(m),
                str(m.get("n_envs", "?")) + f" ({m.get('vec_env', '?')})",
                str(m.get("exported", "model.zip")),
                f"{_folder_kb(s.path.parent):.0f} kB" if s.path else "?",
            ]
        )
    header = ("agent", "algorithm, env", "seed", "timesteps", "training wall-clock",
              f"first evaluation ≥ {GOOD_EVAL:.0%}: steps, s", "envs", "file", "size")  # fmt: skip
    return evaluation.markdown_table(header, rows) if rows else "No trained agent evaluated.\n"


GOOD_EVAL = 0.95  # success rate of the training's EvalCallback that counts as trained


def _first_good_evaluation(meta: dict[str, Any]) -> str:
    """Steps and wall-clock of the first EvalCallback evaluation at ≥ GOOD_EVAL success."""
    for e in meta.get("evaluations") or []:
        if e["success_rate"] >= GOOD_EVAL:
            return f"{e['timesteps']:,}, {e['wall_clock_s']} s"
    done = meta.get("evaluations") or []
    return f"never (of {len(done)})" if done else "not recorded"


def _folder_kb(folder: Path) -> float:
    """The size of what loading a model reads: its zips and pickles (not the card or claims)."""
    files = [f for f in folder.iterdir() if f.is_file() and f.suffix in (".zip", ".pkl")]
    return sum(f.stat().st_size for f in files) / 1e3


COMPARED = (  # (aggregate key, what it is, unit, higher is better)
    ("success_rate", "success", " %", True),
    ("iterations_to_success_median", "iterations to success (median)", "", False),
    ("final_error_median_um", "final error (median)", " µm", False),
)


def _versus(mine: Any, theirs: Any, better_high: bool) -> str:
    """ "better", "worse" or "no difference shown" from two bootstrap intervals."""
    if mine.n == 0 or theirs.n == 0 or not (np.isfinite(mine.low) and np.isfinite(theirs.low)):
        return "not comparable"
    if mine.low > theirs.high:
        return "better (disjoint)" if better_high else "worse (disjoint)"
    if mine.high < theirs.low:
        return "worse (disjoint)" if better_high else "better (disjoint)"
    return "no difference shown (intervals overlap)"


def findings(
    summary: dict[str, dict[str, dict[str, Any]]], baselines: Sequence[str] = BASELINES
) -> str:
    """Each policy against each baseline per condition and figure, from the intervals alone.

    Against the paper's servo (the first baseline) every other policy is compared; against a
    later baseline (the tuned servo), the policies that are not servos.
    """
    lines = []
    for i, (baseline, cond) in enumerate((b, c) for b in baselines for c in summary):
        by_policy = summary[cond]
        if baseline not in by_policy:
            continue
        base = by_policy[baseline]
        first = i < len(summary)
        for name, a in by_policy.items():
            if name == baseline or (not first and name.startswith("servo")):
                continue
            parts = []
            for key, what, unit, high in COMPARED:
                scale = 100 if unit == " %" else 1
                mine, theirs = a[key], base[key]
                parts.append(
                    f"{what} {mine.value * scale:.3g}{unit} vs {theirs.value * scale:.3g}{unit}: "
                    f"{_versus(mine, theirs, high)}"
                )
            lines.append(f"- **{name}** vs {baseline}, {cond}: " + "; ".join(parts) + ".")
    return "\n".join(lines) + "\n" if lines else f"No policy was compared with {baselines}.\n"


SUMMARY_KEYS = (
    "success_rate", "final_error_median_um", "final_error_iqm_um", "iterations_to_success_median",
    "iterations_to_success_iqm", "tracking_losses", "failures", "episodes",
)  # fmt: skip


def summary_row(aggregate: dict[str, Any]) -> dict[str, float]:
    """The scalar figures of one policy's aggregate (point values, no intervals): one run's row."""
    out = {}
    for key in SUMMARY_KEYS:
        value = aggregate[key]
        out[key] = float(value.value if hasattr(value, "value") else value)
    return out
