"""``ctr-oct bench tolerance``: success against the tolerance ξ, 5-60 µm, across training seeds.

Every finished run of the precision benchmark (``ctr-oct benchmark --spec precision``, folder
``reports/benchmark_precision``: PPO, the residual PPO and PPO with the Jacobian finisher
trained at ξ = 10 µm, the tolerance-conditioned PPO trained over 5-60 µm and told ξ; five
training seeds each, each run's best model as the benchmark evaluates it) and both servos, run
at each ξ of :data:`TOLERANCES_UM` on the same held-out episodes (test seeds, task xy), on the
nominal simulator and under domain randomization (``ctr-oct evaluate``'s two conditions): the
env stops at that ξ and judges success by it. Per policy and ξ: success IQM over
its runs with a 95 % percentile-bootstrap interval over runs (the benchmark's estimator, with
one task; computed here with a seeded generator, so a rerun prints the same figures), and the
median over runs of each run's median final error. A servo is one deterministic run; an agent
trained at one ξ is not told another, the tolerance-conditioned one is.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from scipy.stats import trim_mean

from ctr_oct_env.agents.finish import versions as versions  # the finish agent's: provenance
from ctr_oct_env.seeds import HELD_OUT_SEED

RUNS = Path("reports/benchmark_precision")  # the folder of ctr-oct benchmark --spec precision
TOLERANCES_UM = (5.0, 10.0, 20.0, 30.0, 60.0)
SERVOS = ("servo", "servo-tuned")
ENV_ID = "CTROCT-Coords-v1"


def _models(folder: Path) -> dict[str, list[Path]]:
    """Agent name → the model files of its finished runs (the file each run evaluated)."""
    out: dict[str, list[Path]] = {}
    for record_file in sorted((folder / "runs").glob("*/run.json")):
        record = json.loads(record_file.read_text())
        if record.get("status") == "done" and record.get("task") == "xy":
            out.setdefault(record["agent"], []).append(record_file.parent / record["model"])
    if not out:
        raise FileNotFoundError(f"no finished runs in {folder}/runs: run `ctr-oct benchmark "
                                "--spec precision` first")  # fmt: skip
    return out


CONDITIONS = ("nominal", "randomized")


def _episodes(spec: Any, tolerance_um: float, seeds: list[int], condition: str
              ) -> tuple[float, float]:
    """(success rate, median final error µm) of one policy at ξ on ``seeds`` in ``condition``."""
    from ctr_oct_env import evaluation
    from ctr_oct_env.agents.evaluate import env_config
    from ctr_oct_env.agents.loading import build_policy, observed_config

    base = env_config(None, condition)
    config = observed_config(spec, base.replace(task=base.task.replace(task="xy",
                                                                       tolerance_um=tolerance_um)))
    policy = build_policy(spec, gym.make(ENV_ID, config=config))  # the harness's way
    venv = evaluation.batched_env(ENV_ID, len(seeds), config=config)
    try:
        agg = evaluation.aggregate(evaluation.run_batched(venv, policy, seeds, spec.name))
    finally:
        venv.close()
    return float(agg["success_rate"].value), float(agg["final_error_median_um"].value)


def measure(quick: bool = False, runs: str | Path = RUNS) -> dict[str, Any]:
    """Success and final error per policy, ξ and run (see the module docstring)."""
    from ctr_oct_env.agents.loading import resolve_policy

    models = _models(Path(runs))
    if quick:
        models = {agent: paths[:1] for agent, paths in models.items()}
    tolerances = TOLERANCES_UM[::2] if quick else TOLERANCES_UM
    seeds = list(range(HELD_OUT_SEED, HELD_OUT_SEED + (10 if quick else 100)))
    policies = {**{s: [resolve_policy(s)] for s in SERVOS},
                **{a: [resolve_policy(str(p)) for p in paths] for a, paths in models.items()}}
    rows: dict[str, dict[str, dict[str, list[list[float]]]]] = {}
    for cond in CONDITIONS:
        rows[cond] = {name: {f"{xi:g}": [list(_episodes(s, xi, seeds, cond)) for s in specs]
                             for xi in tolerances}
                      for name, specs in policies.items()}  # fmt: skip
    return {"episodes": len(seeds), "tolerances_um": list(tolerances), "runs": str(runs),
            "conditions": rows}  # fmt: skip


REPS, SEED = 2000, 0  # bootstrap resamples over runs and the generator's seed


def _iqm(per_run: list[list[float]]) -> list[float]:
    """Success % over runs: [IQM, 95 % interval low, high], a percentile bootstrap over runs
    (the benchmark's estimator: one task, so stratified = resampling the runs); one run: its
    value three times."""
    x = 100.0 * np.array([r[0] for r in per_run])
    point = float(trim_mean(x, 0.25))
    if len(x) == 1:
        return [point, point, point]
    draws = np.random.default_rng(SEED).integers(0, len(x), size=(REPS, len(x)))
    low, high = np.percentile(trim_mean(x[draws], 0.25, axis=1), [2.5, 97.5])
    return [point, float(low), float(high)]


def summarize(fig: dict[str, Any], condition: str = "nominal"
              ) -> dict[str, dict[str, dict[str, Any]]]:
    """Per policy and ξ of ``condition``: success % [IQM, low, high] and the median over runs
    of the median final error (µm)."""
    return {name: {xi: {"success_pct": _iqm(runs),
                        "final_error_um": float(np.median([r[1] for r in runs])),
                        "runs": len(runs)}
                   for xi, runs in by_xi.items()}
            for name, by_xi in fig["conditions"][condition].items()}  # fmt: skip


def _rows(fig: dict[str, Any], condition: str) -> tuple[list[str], list[list[str]]]:
    header = ["policy", "runs", *(f"ξ = {xi:g} µm" for xi in fig["tolerances_um"])]
    rows = []
    for name, by_xi in summarize(fig, condition).items():
        cells = []
        for cell in by_xi.values():
            pt, low, high = cell["success_pct"]
            interval = f" [{low:.0f}, {high:.0f}]" if cell["runs"] > 1 else ""
            cells.append(f"{pt:.0f}{interval} % ({cell['final_error_um']:.1f} µm)")
        rows.append([name, str(next(iter(by_xi.values()))["runs"]), *cells])
    return header, rows


def describe(fig: dict[str, Any]) -> str:
    from ctr_oct_env.evaluation import markdown_table

    return "\n".join(f"{c}:\n{markdown_table(*_rows(fig, c))}" for c in fig["conditions"])


def publish(fig: dict[str, Any]) -> dict[str, str]:
    from ctr_oct_env.evaluation import markdown_table

    text = (f"{fig['episodes']} held-out episodes per policy and ξ (seeds from {HELD_OUT_SEED}, "
            f"the same starts and targets at every ξ), nominal simulator, task xy; the agents "
            f"are the finished runs of `ctr-oct benchmark --spec precision` ({fig['runs']}). "
            "Each cell: success % (IQM over runs [95 % percentile-bootstrap interval over runs, "
            f"{REPS} resamples]; a servo is one run) and, in brackets, the median over runs "
            "of the median final error. "
            "ppo, residual and finish were trained at ξ = 10 µm and are not told another ξ "
            "(finish runs with the Jacobian finisher); tolerance was trained over 5-60 µm and "
            "is told the cell's ξ.\n\n")
    randomized = ("The same policies, ξ and seeds under domain randomization (`ctr-oct "
                  "evaluate`'s randomized condition: robot, stages, probe, sample and image "
                  "drawn per episode); cells as above.\n\n")
    return {"benchmark_tolerance_curve": text + markdown_table(*_rows(fig, "nominal")),
            "benchmark_tolerance_curve_randomized":
                randomized + markdown_table(*_rows(fig, "randomized"))}  # fmt: skip
