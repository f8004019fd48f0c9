"""The one evaluation harness: episodes of any SB3-style policy, their aggregates and tables.

The servo's Table II (``ctr-oct servo --table2``) and the comparison of agents with the servo
(``ctr-oct evaluate``) are two protocols over this module, so every policy is measured by the
same code: iterations (every env step, the servo's probing moves included), true final error in
µm (from the simulator, ``info["error_um"]``), success and failure (the env's, i.e. the task's
rule: :meth:`~ctr_oct_env.tasks.PositioningTask.is_success`, :func:`~ctr_oct_env.tasks.is_failure`),
tracking losses, path straightness (path length of the true tip over the straight start-to-end
distance, from the end of any probing phase on) and wall-clock per step of env and policy.
"""

from __future__ import annotations

import csv
import json
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Protocol

import gymnasium as gym
import numpy as np

from ctr_oct_env import stats
from ctr_oct_env.tasks import LOST, is_failure

TRUNCATED = "truncated"  # an episode that hit the time limit without an end reason
RAISED = "error"  # an episode whose env or policy raised (reported, counted as a failure)


class Policy(Protocol):
    """What the harness runs: any object with stable-baselines3's ``predict``.

    ``predict`` gets the env's observation and ``episode_start`` (true on an episode's first
    step) and returns ``(action, state)``. Optional: ``batch_invariant = True`` lets
    :func:`run_batched` call it once for all its envs, ``status(i)`` reports the
    ``probe_steps`` a record counts apart (the servo's probing moves).
    """

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]: ...


class TimedPolicy:
    """Wraps a policy; counts the wall-clock of its ``predict`` calls (ms per call)."""

    def __init__(self, policy: Policy) -> None:
        self.policy = policy
        self.calls = 0
        self.seconds = 0.0

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        t0 = time.perf_counter()
        out = self.policy.predict(
            observation, state=state, episode_start=episode_start, deterministic=deterministic
        )
        self.seconds += time.perf_counter() - t0
        self.calls += 1
        return out

    def take_ms_per_call(self) -> float:
        """Mean ms per call since the last take, then reset the counters."""
        ms = 1e3 * self.seconds / max(self.calls, 1)
        self.calls, self.seconds = 0, 0.0
        return ms

    @property
    def batch_invariant(self) -> bool:
        """The wrapped policy's rows do not depend on each other (one call may serve a batch)."""
        return bool(getattr(self.policy, "batch_invariant", False))

    def status(self, i: int = 0) -> dict[str, Any]:
        """The wrapped policy's status (the servo's probing steps), or nothing."""
        return self.policy.status(i) if hasattr(self.policy, "status") else {}


@dataclass
class EpisodeRecord:
    """One episode of one policy: the figures the reports aggregate."""

    policy: str
    seed: int
    steps: int
    probe_steps: int
    success: bool
    failure: bool
    reason: str
    final_error_um: float
    final_tracked_error_um: float
    initial_error_um: float
    path_straightness: float
    wall_ms_per_step: float
    errors_um: list[float] = field(default_factory=list)  # true error after each iteration
    tip_path_px: list[list[float]] = field(default_factory=list)  # true tip (x, y) per iteration
    target_px: list[float] = field(default_factory=list)
    bench_s: float = float("nan")  # the episode's time on the instrument (stage moves, images), s

    def summary(self) -> dict[str, Any]:
        """The scalar fields (for CSV rows)."""
        d = asdict(self)
        for k in ("errors_um", "tip_path_px", "target_px"):
            d.pop(k)
        return d


@dataclass
class Outcome:
    """One seeded episode as the harness saw it: a record, or the error it raised."""

    seed: int
    policy: str
    record: EpisodeRecord | None
    policy_ms_per_step: float = float("nan")
    error: str | None = None

    @property
    def failure(self) -> bool:
        return self.record is None or self.record.failure

    def row(self) -> dict[str, Any]:
        """The episode's scalars (one CSV row)."""
        if self.record is None:
            return {
                "policy": self.policy,
                "seed": self.seed,
                "reason": RAISED,
                "success": False,
                "failure": True,
                "error": self.error,
            }
        return {
            **self.record.summary(),
            "policy_ms_per_step": self.policy_ms_per_step,
            "error": None,
        }


def path_straightness(path_px: np.ndarray, pixel_size_um: tuple[float, float]) -> float:
    """Path length over the straight start-to-end distance (1 = straight line), in µm."""
    p = np.asarray(path_px, dtype=np.float64) * np.asarray(pixel_size_um)
    length = float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))
    chord = float(np.linalg.norm(p[-1] - p[0]))
    return length / chord if chord > 0 else float("nan")


def run_episode(env: gym.Env, policy: Policy, seed: int, name: str = "policy") -> EpisodeRecord:
    """Roll ``policy`` out for one episode from ``env.reset(seed=seed)``."""
    obs, info = env.reset(seed=seed)
    slot = _Slot(seed, [info["tip_px"].tolist()], [info["error_um"]])
    while True:
        action, _ = policy.predict(obs, episode_start=np.array([slot.start]), deterministic=True)
        slot.start = False
        t0 = time.perf_counter()
        obs, _, terminated, truncated, info = env.step(action)
        slot.wall += time.perf_counter() - t0
        slot.steps += 1
        slot.path.append(info["tip_px"].tolist())
        slot.errors.append(info["error_um"])
        if terminated or truncated:
            break
    status = policy.status(0) if hasattr(policy, "status") else {}
    return _record(name, slot, info, status, env.unwrapped.pixel_size_um)


def _record(
    name: str,
    slot: _Slot,
    info: dict[str, Any],
    status: dict[str, Any],
    pixel_size_um: tuple[float, float],
) -> EpisodeRecord:
    """The record of a finished episode from its last info and the policy's status."""
    reason = info.get("reason", TRUNCATED)
    if bool(info["failure"]) != is_failure(reason):
        raise RuntimeError(f"env reports failure={info['failure']} for reason {reason!r}")
    probe_steps = int(status.get("probe_steps", 0))
    return EpisodeRecord(
        policy=name,
        seed=slot.seed,
        steps=slot.steps,
        probe_steps=probe_steps,
        success=bool(info["is_success"]),
        failure=bool(info["failure"]),
        reason=reason,
        final_error_um=float(info["error_um"]),
        final_tracked_error_um=float(info["tracked_error_um"]),
        initial_error_um=float(slot.errors[0]),
        path_straightness=path_straightness(np.array(slot.path[probe_steps:]), pixel_size_um),
        wall_ms_per_step=1e3 * slot.wall / max(slot.steps, 1),
        errors_um=[float(e) for e in slot.errors],
        tip_path_px=slot.path,
        target_px=info["target_px"].tolist(),
        bench_s=float(info["episode_bench_s"]),
    )


def run_seeds(
    env: gym.Env,
    policy: Policy,
    seeds: Sequence[int],
    name: str,
    on_episode: Callable[[Outcome], None] | None = None,
) -> list[Outcome]:
    """Every seed of one policy on one env; an episode that raises is recorded, the rest go on."""
    timed = policy if isinstance(policy, TimedPolicy) else TimedPolicy(policy)
    out = []
    for seed in seeds:
        try:
            rec = run_episode(env, timed, seed, name=name)
            outcome = Outcome(seed, name, rec, timed.take_ms_per_call())
        except Exception as err:  # one failing episode is reported, not fatal
            timed.take_ms_per_call()
            outcome = Outcome(seed, name, None, error=f"{type(err).__name__}: {err}")
        out.append(outcome)
        if on_episode is not None:
            on_episode(outcome)
    return out


@dataclass
class _Slot:
    """One env of a batched run: the episode it is playing and what has been recorded of it."""

    seed: int
    path: list[list[float]]
    errors: list[float]
    steps: int = 0
    wall: float = 0.0  # s in env.step
    policy_ms: float = 0.0  # ms in policy.predict, summed over the steps
    start: bool = True


def _predict_rows(policy: Policy, obs: Any, starts: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Actions of ``rows``: one batched call when the policy's rows do not interact
    (``batch_invariant``), else one call per row (torch rounds batches of different sizes
    differently, so a batched call would change an agent's numbers)."""
    n = starts.shape[0]
    actions = np.zeros((n, 2), dtype=np.float32)
    if getattr(policy, "batch_invariant", False):
        a, _ = policy.predict(obs, episode_start=starts, deterministic=True)
        actions[rows] = np.asarray(a).reshape(n, -1)[rows]
        return actions
    for i in rows:
        one = {k: v[i : i + 1] for k, v in obs.items()} if isinstance(obs, dict) else obs[i : i + 1]
        a, _ = policy.predict(one, episode_start=starts[i : i + 1], deterministic=True)
        actions[i] = np.asarray(a).reshape(-1)
    return actions


def run_batched(
    venv: Any,
    policy: Policy,
    seeds: Sequence[int],
    name: str,
    on_episode: Callable[[Outcome], None] | None = None,
) -> list[Outcome]:
    """:func:`run_seeds` on a native vector env (autoreset DISABLED): its envs play the seeds
    side by side, each taking the next seed when its episode ends; the records are those of
    :func:`run_episode`, episode for episode (the servo's controller is per env; an agent is
    called one row at a time, see :func:`_predict_rows`). An episode that raises is rerun alone
    by :func:`run_seeds`, so it is reported the same way.
    """
    env = venv.unwrapped
    n = env.num_envs
    pixel_size = env.envs[0].pixel_size_um
    timed = policy if isinstance(policy, TimedPolicy) else TimedPolicy(policy)
    queue = list(seeds)
    slots: list[_Slot | None] = [None] * n
    done: dict[int, Outcome] = {}
    obs = None

    def start(i: int) -> None:
        """Env i takes the next seed whose reset works (a reset that raises is reported)."""
        nonlocal obs
        while queue:
            seed = queue.pop(0)
            mask = np.zeros(n, dtype=bool)
            mask[i] = True
            seeds_i: list[int | None] = [None] * n
            seeds_i[i] = seed
            try:
                obs, info = env.reset(seed=seeds_i, options={"reset_mask": mask})
            except Exception as err:  # as run_seeds: one failing episode is reported
                done[seed] = Outcome(seed, name, None, error=f"{type(err).__name__}: {err}")
                if on_episode is not None:
                    on_episode(done[seed])
                continue
            slots[i] = _Slot(seed, [info["tip_px"][i].tolist()], [float(info["error_um"][i])])
            return
        slots[i] = None

    for i in range(n):
        start(i)
    while any(s is not None for s in slots):
        rows = np.array([i for i, s in enumerate(slots) if s is not None])
        starts = np.array([s is not None and s.start for s in slots])
        try:
            actions = _predict_rows(timed, obs, starts, rows)
            active = np.zeros(n, dtype=bool)
            active[rows] = True
            t0 = time.perf_counter()
            obs, _, terms, truncs, _ = env.step_some(actions, active, vector_info=False)
            wall = (time.perf_counter() - t0) / len(rows)
        except Exception:  # rerun the episodes in play one by one: the one that raises is found
            timed.take_ms_per_call()
            for i in rows:
                seed = slots[i].seed
                alone = gym.wrappers.TimeLimit(env.envs[i], env.max_episode_steps)
                done[seed] = run_seeds(alone, timed.policy, [seed], name, on_episode)[0]
                slots[i] = None
                start(i)
            continue
        calls = 1 if timed.batch_invariant else len(rows)
        policy_ms = timed.take_ms_per_call() * calls / len(rows)
        for i in rows:
            s = slots[i]
            s.start = False
            s.steps += 1
            s.wall += wall
            s.path.append(env.last_infos[i]["tip_px"].tolist())
            s.errors.append(float(env.last_infos[i]["error_um"]))
            s.policy_ms += policy_ms
            if not (terms[i] or truncs[i]):
                continue
            info = env.last_infos[i]
            record = _record(name, s, info, timed.status(i), pixel_size)
            outcome = Outcome(s.seed, name, record, s.policy_ms / s.steps)
            done[s.seed] = outcome
            if on_episode is not None:
                on_episode(outcome)
            slots[i] = None
            start(i)
    return [done[s] for s in seeds]


BATCH_ENVS = 16  # envs side by side in a batched run (the numbers do not depend on it)


def batched_env(env_id: str, episodes: int, **kwargs: Any) -> Any:
    """The native vector env :func:`run_batched` needs: at most :data:`BATCH_ENVS` envs of
    ``env_id`` (``kwargs`` as ``gym.make``: config, task, max_episode_steps), resets left to it."""
    from gymnasium.vector import AutoresetMode

    n = max(1, min(BATCH_ENVS, episodes))
    return gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point",
                        autoreset_mode=AutoresetMode.DISABLED, **kwargs)  # fmt: skip


COMPILE_NOTICE = (
    "first run: compiling the simulator's kernels (a minute or a few; numba caches them for "
    "later runs)"
)


def kernels_cached(episodes: int) -> bool:
    """Whether numba's cache holds, for this machine and this source, the batched stages that
    :func:`batched_env` of ``episodes`` calls (the first run compiles them, the next load them).

    False when unsure (numba's cache layout is its own): the caller then says it may compile.
    """
    from ctr_oct_env import batch

    parallel = max(1, min(BATCH_ENVS, episodes)) >= batch.PARALLEL_FROM
    kernels = (batch._physics, batch._render) if parallel else (
        batch._physics_serial, batch._render_serial)  # fmt: skip
    try:
        return all(_kernel_cached(k) for k in kernels)
    except Exception:  # an internal of numba changed: assume nothing is cached
        return False


def _kernel_cached(kernel: Any) -> bool:
    if kernel.signatures:  # compiled (or loaded) in this process already
        return True
    magic = kernel.targetctx.codegen().magic_tuple()  # this machine's target
    return any(key[1] == magic for key in kernel._cache._cache_file._load_index())


def compile_notice(episodes: int, say: Callable[[str], None] | None = None) -> bool:
    """Say :data:`COMPILE_NOTICE` (on stderr by default) when the kernels a batched run of
    ``episodes`` needs are not cached yet; True if it was said. Call it before the first env
    is made: making, resetting and stepping envs compiles."""
    if kernels_cached(episodes):
        return False
    if say is None:
        import sys

        print(COMPILE_NOTICE, file=sys.stderr, flush=True)
    else:
        say(COMPILE_NOTICE)
    return True


WARM_UP_SEED = 0  # seeds of the throwaway env (any: it shares nothing with a measured env)


def warm_up(env_id: str, episodes: int, **kwargs: Any) -> None:
    """One reset and one step of a throwaway :func:`batched_env` like the run's (``episodes``
    and ``kwargs`` as there), so that compiling or loading numba's kernels happens before any
    timed step. The measured envs, their seeds and RNGs are not touched: the records of a run
    are the same with or without it, only its ms per step lose the compile time. A warm-up that
    raises (a randomized draw with no start in view, say) is given up: the kernels then compile
    in the run, which reports its own episodes' errors."""
    venv = batched_env(env_id, episodes, **kwargs)
    try:
        env = venv.unwrapped
        n = env.num_envs
        env.reset(seed=WARM_UP_SEED)
        env.step_some(np.zeros((n, *env.single_action_space.shape), dtype=np.float32),
                      np.ones(n, dtype=bool), vector_info=False)  # fmt: skip
    except Exception:  # not a measured episode: nothing of the run depends on it
        pass
    finally:
        venv.close()


def aggregate(outcomes: Sequence[Outcome]) -> dict[str, Any]:
    """Every figure either protocol reports, with 95 % bootstrap intervals over episodes.

    An episode that raised counts as a failure and a miss; its errors are unknown.
    """
    recs = [o.record for o in outcomes if o.record is not None]
    n, raised = len(outcomes), len(outcomes) - len(recs)
    success = np.array([r.success for r in recs] + [False] * raised, dtype=float)
    failed = np.array([o.failure for o in outcomes], dtype=bool)
    final = np.array([r.final_error_um for r in recs] + [np.inf] * raised)
    steps = np.array([r.steps for r in recs], dtype=float)
    probe = np.array([r.probe_steps for r in recs], dtype=float)
    to_success = np.array([r.steps for r in recs if r.success], dtype=float)
    bench_to_success = np.array([r.bench_s for r in recs if r.success], dtype=float)
    finite = final[np.isfinite(final)]
    straight = np.array([r.path_straightness for r in recs], dtype=float)
    straight = straight[np.isfinite(straight)]
    nan = float("nan")
    return {
        "episodes": n,
        "errors": raised,
        "success_rate": stats.estimate(success, stats.mean),
        "final_error_mean_um": stats.estimate(finite, stats.mean),
        "final_error_median_um": stats.estimate(finite, stats.median),
        "final_error_iqm_um": stats.estimate(finite, stats.iqm),
        "final_error_sd_um": float(finite.std(ddof=1)) if finite.size > 1 else nan,
        "iterations_mean": float(steps.mean()) if recs else nan,
        "iterations_without_probing_mean": float((steps - probe).mean()) if recs else nan,
        "iterations_to_success_median": stats.estimate(to_success, stats.median),
        "iterations_to_success_iqm": stats.estimate(to_success, stats.iqm),
        "bench_s_to_success_median": stats.estimate(bench_to_success, stats.median),
        "probe_steps_mean": float(probe.mean()) if recs else nan,
        "straightness_median": float(np.median(straight)) if straight.size else nan,
        "tracking_losses": int(sum(r.reason == LOST for r in recs)),
        "failures": int(failed.sum()),
        "env_ms_per_step": float(np.mean([r.wall_ms_per_step for r in recs])) if recs else nan,
        "policy_ms_per_step": float(np.nanmean([o.policy_ms_per_step for o in outcomes]))
        if recs
        else nan,
        "success_curve": stats.success_curve(final, failed).tolist(),
    }


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A GitHub Markdown table."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def jsonable(summary: dict[str, Any]) -> dict[str, Any]:
    """An aggregate with its estimates as plain dicts (for ``summary.json``)."""
    return {k: (v.as_dict() if isinstance(v, stats.Estimate) else v) for k, v in summary.items()}


def write_episodes(out: Path, rows: Sequence[dict[str, Any]], traces: Sequence[dict]) -> None:
    """``episodes.csv`` (one row of scalars per episode) and ``episodes.json`` (with traces)."""
    keys = list(dict.fromkeys(k for r in rows for k in r))
    with (out / "episodes.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    (out / "episodes.json").write_text(json.dumps(list(traces), default=float))


def episode_rows(
    outcomes: Sequence[Outcome], **labels: Any
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """(CSV rows, JSON rows with traces) of ``outcomes``, each prefixed with ``labels``."""
    rows, traces = [], []
    for o in outcomes:
        row = {**labels, **o.row()}
        rows.append(row)
        traces.append({**row, **(asdict(o.record) if o.record else {})})
    return rows, traces
