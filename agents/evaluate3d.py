"""The 3-D evaluation: the 3-D servo and the 3-D agents on the same held-out episodes.

Every policy runs the 3-D task from the same seeds (``HELD_OUT_SEED`` + i, never used in
training or tuning; ``split="validation"``: ``VALIDATION_SEED`` + i, where decisions such as
``servo3d-tuned`` against ``servo3d`` are taken; ``"tuning"``: ``TUNING_SEED`` + i), on the id
it observes (the servo and the coordinate agents ``CTROCT3D-Coords-v1``, the pixel agent
``CTROCT3D-Image-v1``: the same episodes, tested), on the nominal simulator and with domain
randomization (the ``randomized`` preset's ranges). Per policy and condition: success (ended
"reached" with the true 3-D error within ξ), iterations to success (probing moves included),
**bench time to success** (the episode's stage motion and C-scan acquisitions on the
instrument, s, from ``info["episode_bench_s"]``), final true error, failures; 95 % bootstrap
intervals.

Shipped 3-D models (:data:`SHIPPED_3D`) carry claims measured here (:func:`measure_claims_3d`,
through the one claims writer :func:`~ctr_oct_env.agents.export.write_claims`, ``ctr-oct claim
sac3d``); ``tests/test_claims.py`` replays their first episodes.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from ctr_oct_env import evaluation, publish
from ctr_oct_env.agents.config import HELD_OUT_SEED
from ctr_oct_env.agents.loading import (
    MODELS_DIR,
    SHIPPED,
    build_policy,
    observes_volume,
    resolve_policy,
)
from ctr_oct_env.agents.replay import model_env, record_check
from ctr_oct_env.baselines.servos import SERVOS, VOLUME_SERVOS, make_servo
from ctr_oct_env.registration import family
from ctr_oct_env.seeds import split_seeds
from ctr_oct_env.stats import estimate

ENV_ID = "CTROCT3D-Coords-v1"
# The shipped models that observe a 3-D id (of the one registry, agents.loading.SHIPPED).
SHIPPED_3D: dict[str, str] = {n: d for n, d in SHIPPED.items()
                              if observes_volume(MODELS_DIR / d)}  # fmt: skip
# The 3-D servo at two gains of the Table-II-style rows (ctr-oct bench servo3d, ξ = 30 µm):
# λ 0.3, the paper-like setting (success and iterations within the best row's intervals, less
# bench time than λ 0.6), and λ 0.6, the fewest iterations and the highest success there. Those
# rows were read on test seeds; the tuned 3-D servo (servo3d-tuned, ctr-oct sweep servo3d on
# tuning seeds) is compared with servo3d on validation seeds instead (--split validation).
SERVO_3D_GAINS: dict[str, float] = {n: SERVOS[n]["gain"] for n in ("servo3d", "servo3d-fast")}
# servo3d, servo3d-fast, servo3d-tuned: the volume's servos of the one registry
SERVOS_3D_NAMES: tuple[str, ...] = tuple(n for n in SERVOS if n in VOLUME_SERVOS)
CONDITIONS = ("nominal", "randomized")
CHECK_EPISODES = 5


def env_config(condition: str) -> str:
    """The 3-D env preset of a condition (``configs/env3d_<condition>.yaml``)."""
    if condition in CONDITIONS:
        return "default" if condition == "nominal" else condition
    raise ValueError(f"unknown condition {condition!r}; choose from {CONDITIONS}")


def available() -> list[str]:
    """The 3-D servo and the shipped 3-D models present in this checkout."""
    shipped = [n for n, d in SHIPPED_3D.items() if (MODELS_DIR / d / "model.zip").is_file()]
    return list(SERVOS_3D_NAMES) + shipped


def _path(name: str) -> Path:
    return MODELS_DIR / SHIPPED_3D[name] if name in SHIPPED_3D else Path(name)


def env_id_of(name: str) -> str:
    """The 3-D id whose observations the policy ``name`` reads."""
    return ENV_ID if name in VOLUME_SERVOS else resolve_policy(str(_path(name))).env_id


def make_policy(name: str, env: gym.Env) -> Any:
    """The policy (an SB3 ``predict``) ``name`` on ``env``: a 3-D servo or a model."""
    if name in VOLUME_SERVOS:
        return make_servo(name, env)
    return build_policy(resolve_policy(str(_path(name))), env)


def run_policy(name: str, env: gym.Env, seeds: list[int]) -> list[dict[str, Any]]:
    """One record per seed: success, steps, bench time, final error, reason, failure."""
    return run_episodes(make_policy(name, env), env, seeds, name)


def run_episodes(policy: Any, env: gym.Env, seeds: list[int], name: str = "policy"
                 ) -> list[dict[str, Any]]:
    """:func:`run_policy` for a built policy, through the one episode loop of every protocol
    (:func:`ctr_oct_env.evaluation.run_seeds`; an episode that raises is recorded as a failure
    with reason ``"error"``)."""
    return [_row(o) for o in evaluation.run_seeds(env, policy, seeds, name)]


def _row(outcome: evaluation.Outcome) -> dict[str, Any]:
    """An episode's figures of the 3-D tables (success, steps, bench time, final error)."""
    r = outcome.record
    if r is None:
        return {"seed": outcome.seed, "success": False, "steps": 0, "bench_s": float("nan"),
                "final_error_um": float("nan"), "reason": evaluation.RAISED, "failure": True}
    return {"seed": r.seed, "success": r.success, "steps": r.steps, "bench_s": r.bench_s,
            "final_error_um": r.final_error_um, "reason": r.reason, "failure": r.failure}


def summarize(records: list[dict[str, Any]]) -> dict[str, Any]:
    ok = [r for r in records if r["success"]]
    return {
        "success_pct": estimate([100.0 * r["success"] for r in records], np.mean),
        "iterations": estimate([r["steps"] for r in ok], np.median),
        "bench_s": estimate([r["bench_s"] for r in ok], np.median),
        "final_error_um": estimate([r["final_error_um"] for r in records], np.median),
        "failures": sum(r["failure"] for r in records),
        "n": len(records),
    }


def check_policies(names: list[str], env_id: str = ENV_ID) -> None:
    """Refuse, naming what is allowed, a policy that reads no 3-D id's observations, or (for an
    ``env_id`` other than the default protocol's, where each policy runs on the id it observes)
    one that does not read ``env_id``'s."""
    from ctr_oct_env.registration import VOLUME_IDS

    if env_id not in VOLUME_IDS:
        raise ValueError(f"{env_id} is not a 3-D id; the 3-D ids: {', '.join(VOLUME_IDS)}")
    for name in names:
        observed = env_id_of(name)
        if observed not in VOLUME_IDS:
            raise ValueError(
                f"policy {name!r} observes {observed}, a 2-D id; the 3-D evaluation runs "
                f"{', '.join(available())} or a model folder of a 3-D id"
            )
        if family(env_id) != family(ENV_ID) and family(observed) != family(env_id):
            raise ValueError(f"policy {name!r} observes {observed}, not {env_id}: give "
                             f"--policies that observe {env_id}")  # fmt: skip


def at_version(observed: str, env_id: str) -> str:
    """The id a policy observing ``observed`` runs on: its own family at ``env_id``'s version."""
    return f"{family(observed)}-v{env_id.rpartition('-v')[2]}"


def evaluate3d(policies: list[str] | None = None, episodes: int = 100,
               conditions: tuple[str, ...] = CONDITIONS, env_id: str = ENV_ID,
               split: str = "test", task: str | None = None) -> dict[str, Any]:
    """Every policy × condition on the same seeds (the first ``episodes`` of ``split``: test,
    validation or tuning); records and summaries (each policy on the id it observes;
    :func:`check_policies` refuses the rest first). ``task``: the volume's protocol (``"xyz"``,
    the default, or ``"x"``, ``"y"``, ``"z"``, ``"xy"``)."""
    names = [n for p in policies for n in p.split(",") if n] if policies else available()
    check_policies(names, env_id)
    for condition in conditions:
        env_config(condition)  # an unknown condition fails before any episode
    seeds = split_seeds(split, episodes)
    results: dict[str, dict[str, list]] = {c: {} for c in conditions}
    for condition in conditions:
        for name in names:
            env = gym.make(at_version(env_id_of(name), env_id), config=env_config(condition),
                           task=task)  # fmt: skip
            results[condition][name] = run_policy(name, env, seeds)
    summary = {c: {n: summarize(r) for n, r in results[c].items()} for c in conditions}
    return {"policies": names, "episodes": episodes, "split": split, "seeds": seeds,
            "task": task or "xyz", "results": results, "summary": summary}  # fmt: skip


def measure_claims_3d(folder: Path, episodes: int) -> dict[str, Any]:
    """The ``claimed`` block of a 3-D model folder: nominal and randomized."""
    seeds = list(range(HELD_OUT_SEED, HELD_OUT_SEED + episodes))
    env_id = at_version(env_id_of(str(folder)), ENV_ID)
    out = {}
    for condition in CONDITIONS:
        env = gym.make(env_id, config=env_config(condition))
        out[condition] = run_policy(str(folder), env, seeds)
    nominal, randomized = summarize(out["nominal"]), summarize(out["randomized"])
    return {
        "source": "ctr-oct claim (agents/evaluate3d.py, the held-out 3-D protocol)",
        "commit": publish.commit(), "env_id": env_id,
        "episodes": episodes, "seeds": f"{seeds[0]}-{seeds[-1]}",
        "success_rate": nominal["success_pct"].value / 100.0,
        "success_rate_randomized": randomized["success_pct"].value / 100.0,
        "final_error_median_um": nominal["final_error_um"].value,
        "iterations_to_success_median": nominal["iterations"].value,
        "bench_s_to_success_median": nominal["bench_s"].value,
        "check": record_check(*model_env(folder), seeds[:CHECK_EPISODES]),
    }  # fmt: skip


HEADER = ("policy", "success %", "iterations to success (median)",
          "bench time to success s (median)", "final error µm (median)", "failures")


def table(summary: dict[str, dict[str, Any]]) -> list[list[str]]:
    return [[name, s["success_pct"].fmt(0), s["iterations"].fmt(1), s["bench_s"].fmt(2),
             s["final_error_um"].fmt(1), str(s["failures"])] for name, s in summary.items()]
