"""``ctr-oct bench tolerance``: success against the tolerance ξ, 5-60 µm, across training seeds.

Every finished run of the precision benchmark (``ctr-oct benchmark --spec precision``, folder
``reports/benchmark_precision``: PPO, the residual PPO and PPO with the Jacobian finisher
trained at ξ = 10 µm, the tolerance-conditioned PPO trained over 5-60 µm and told ξ) and of the
pixels benchmark (``--spec pixels``, ``reports/benchmark_pixels``: the pixel agent, DAgger at
ξ = 10 µm on ``CTROCT-Image-v1``), five training seeds each, each run's best model as the
benchmark evaluates it, on its spec's env id, and both servos, run at each ξ of
:data:`TOLERANCES_UM` on the same held-out episodes (test seeds, task xy: the same starts and
targets on every id), on the nominal simulator and under domain randomization (``ctr-oct
evaluate``'s two conditions): the env stops at that ξ and judges success by it. Per policy and
ξ: success IQM over its runs with a 95 % percentile-bootstrap interval over runs (the
benchmark's estimator, with one task; computed here with a seeded generator, so a rerun prints
the same figures), and the median over runs of each run's median final error. A servo is one
deterministic run; an agent trained at one ξ is not told another, the tolerance-conditioned one
is.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from scipy.stats import trim_mean

from ctr_oct_env.agents.finish import versions as versions  # the finish agent's: provenance
from ctr_oct_env.seeds import HELD_OUT_SEED

# benchmark spec → the folder its runs are in (``ctr-oct benchmark --spec NAME``'s default)
RUNS = {"precision": Path("reports/benchmark_precision"),
        "pixels": Path("reports/benchmark_pixels")}  # fmt: skip
TOLERANCES_UM = (5.0, 10.0, 20.0, 30.0, 60.0)
SERVOS = ("servo", "servo-tuned")
SERVO_ENV_ID = "CTROCT-Coords-v1"


def _models(runs: Mapping[str, str | Path]) -> dict[str, tuple[str, list[Path]]]:
    """Agent name → (its spec's env id, the model files of its finished runs: the file each run
    evaluated), over the folders of ``runs`` (spec name → folder)."""
    from ctr_oct_env.agents.benchmark import load_spec

    out: dict[str, tuple[str, list[Path]]] = {}
    for spec_name, folder in runs.items():
        envs = {agent.name: agent.env for agent in load_spec(spec_name).agents}
        records = [(f, json.loads(f.read_text()))
                   for f in sorted((Path(folder) / "runs").glob("*/run.json"))]  # fmt: skip
        done = [(f, r) for f, r in records if r.get("status") == "done" and r.get("task") == "xy"]
        if not done:
            raise FileNotFoundError(f"no finished runs in {folder}/runs: run `ctr-oct benchmark "
                                    f"--spec {spec_name}` first")  # fmt: skip
        for record_file, record in done:
            agent = record["agent"]
            if agent not in envs:
                raise ValueError(f"{record_file}: agent {agent!r} is not in the {spec_name} spec "
                                 f"(its agents: {sorted(envs)})")  # fmt: skip
            if agent in out and out[agent][0] != envs[agent]:
                raise ValueError(f"agent {agent!r} is in two specs on different env ids")
            out.setdefault(agent, (envs[agent], []))[1].append(record_file.parent / record["model"])
    return out


CONDITIONS = ("nominal", "randomized")


def _episodes(spec: Any, env_id: str, tolerance_um: float, seeds: list[int], condition: str
              ) -> tuple[float, float]:
    """(success rate, median final error µm) of one policy on ``env_id`` at ξ on ``seeds`` in
    ``condition``."""
    from ctr_oct_env import evaluation
    from ctr_oct_env.agents.evaluate import env_config
    from ctr_oct_env.agents.loading import build_policy, observed_config

    base = env_config(None, condition)
    config = observed_config(spec, base.replace(task=base.task.replace(task="xy",
                                                                       tolerance_um=tolerance_um)))
    policy = build_policy(spec, gym.make(env_id, config=config))  # the harness's way
    venv = evaluation.batched_env(env_id, len(seeds), config=config)
    try:
        agg = evaluation.aggregate(evaluation.run_batched(venv, policy, seeds, spec.name))
    finally:
        venv.close()
    return float(agg["success_rate"].value), float(agg["final_error_median_um"].value)


def measure(quick: bool = False, runs: Mapping[str, str | Path] = RUNS) -> dict[str, Any]:
    """Success and final error per policy, ξ and run (see the module docstring); ``runs``: spec
    name → the folder of its runs."""
    from ctr_oct_env.agents.loading import resolve_policy

    models = _models(runs)
    if quick:
        models = {agent: (env_id, paths[:1]) for agent, (env_id, paths) in models.items()}
    tolerances = TOLERANCES_UM[::2] if quick else TOLERANCES_UM
    seeds = list(range(HELD_OUT_SEED, HELD_OUT_SEED + (10 if quick else 100)))
    policies = {**{s: (SERVO_ENV_ID, [resolve_policy(s)]) for s in SERVOS},
                **{a: (env_id, [resolve_policy(str(p)) for p in paths])
                   for a, (env_id, paths) in models.items()}}  # fmt: skip
    rows: dict[str, dict[str, dict[str, list[list[float]]]]] = {}
    for cond in CONDITIONS:
        rows[cond] = {name: {f"{xi:g}": [list(_episodes(s, env_id, xi, seeds, cond))
                                         for s in specs]
                             for xi in tolerances}
                      for name, (env_id, specs) in policies.items()}  # fmt: skip
    return {"episodes": len(seeds), "tolerances_um": list(tolerances),
            "runs": {name: str(folder) for name, folder in runs.items()},
            "env_ids": {name: env_id for name, (env_id, _) in policies.items()},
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

    sources = " and ".join(f"`ctr-oct benchmark --spec {name}` ({folder})"
                           for name, folder in fig["runs"].items())  # fmt: skip
    env_ids = ", ".join(f"{name} on {env_id}" for name, env_id in fig["env_ids"].items())
    text = (f"{fig['episodes']} held-out episodes per policy and ξ (seeds from {HELD_OUT_SEED}, "
            f"the same starts and targets at every ξ and on every id), nominal simulator, task "
            f"xy; the agents are the finished runs of {sources}; {env_ids}. "
            "Each cell: success % (IQM over runs [95 % percentile-bootstrap interval over runs, "
            f"{REPS} resamples]; a servo is one run) and, in brackets, the median over runs "
            "of the median final error. "
            "ppo, residual, finish and pixel were trained at ξ = 10 µm and are not told another "
            "ξ (finish runs with the Jacobian finisher; pixel, from pixels, was trained by "
            "DAgger from finish); tolerance was trained over 5-60 µm and is told the cell's "
            "ξ.\n\n")
    randomized = ("The same policies, ξ and seeds under domain randomization (`ctr-oct "
                  "evaluate`'s randomized condition: robot, stages, probe, sample and image "
                  "drawn per episode); cells as above.\n\n")
    return {"benchmark_tolerance_curve": text + markdown_table(*_rows(fig, "nominal")),
            "benchmark_tolerance_curve_randomized":
                randomized + markdown_table(*_rows(fig, "randomized"))}  # fmt: skip
