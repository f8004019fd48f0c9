"""``ctr-oct bench bridge``: the servo and PPO over the UDP bridge, under packet loss and jitter.

Each policy runs the same held-out seeds twice: in-process (``gym.make`` and the evaluation
harness) and over the bridge (:mod:`ctr_oct_env.bridge`): the simulated robot and imaging
nodes in two processes on 127.0.0.1 at the device's 25 frames/s, the controller in this one,
every datagram of all three through the seeded fault layer. Episode ``e`` of the bench starts as
``env.reset(seed=seeds[e])`` does, and the controller is given that episode's target, so both
runs share starts and targets. Success is the task's rule in both: ended ``"reached"`` on the
tracked error, and the true error (the simulator's, at the final pose) within ξ.

Policies are loaded here (the application layer) and handed to the controller as objects;
:func:`load_policy` and :func:`run_on_bench` also serve ``ctr-oct bridge run``.
"""

from __future__ import annotations

import csv
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import asdict, fields
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import ctr_oct_env  # noqa: F401  (registers the env ids)
from ctr_oct_env import evaluation, stats
from ctr_oct_env.bridge import (
    BridgeEpisode,
    Controller,
    ControllerConfig,
    FaultConfig,
    IterationRecord,
    SimBench,
    SimBenchConfig,
)
from ctr_oct_env.envs import EnvConfig
from ctr_oct_env.registration import latest
from ctr_oct_env.seeds import HELD_OUT_SEED
from ctr_oct_env.tasks import Errors, PositioningTask

POLICIES = ("servo", "ppo")
JITTER_MS = 40.0
FRAME_RATE_HZ = 25.0
CONDITIONS: dict[str, FaultConfig] = {  # name → the fault layer on every node's datagrams
    "loss0": FaultConfig(jitter_ms=JITTER_MS),
    "loss5": FaultConfig(loss=0.05, jitter_ms=JITTER_MS),
    "loss20": FaultConfig(loss=0.2, jitter_ms=JITTER_MS),
    "stress": FaultConfig(
        loss=0.2, duplicate=0.05, reorder=0.05, corrupt=0.01, jitter_ms=JITTER_MS
    ),
}
EPISODES, QUICK_EPISODES = 50, 3
FIRST_SEED = HELD_OUT_SEED  # the held-out seeds of ctr-oct evaluate
DROPPED = ("tips_stale", "tips_reordered", "tips_duplicate")  # measurements not acted on
WAITS = ("holds", "resends")  # zero commands while silent, CMD resends for lost ACKs


def bench_config(env_id: str, config: Any = None) -> EnvConfig:
    """The env config a bench of ``env_id`` runs: ``config`` (a preset, YAML, mapping or None)
    in the id's family (plane or volume) with the id's version's behaviour."""
    from ctr_oct_env.envs.base import versioned
    from ctr_oct_env.registration import VOLUME_IDS

    version = gym.spec(env_id).kwargs["version"]  # registered with every id
    return versioned(EnvConfig.of_family(config, volume=env_id in VOLUME_IDS), version)


def policy_env(name: str) -> str:
    """The id (latest version) whose observations policy ``name`` reads."""
    from ctr_oct_env.agents.loading import resolve_policy

    return latest(resolve_policy(name).env_id)


def load_policy(name: str, config: EnvConfig) -> tuple[Any, str]:
    """(policy object, env id it reads) for a servo variant, a shipped agent or a model path
    (:func:`ctr_oct_env.agents.loading.load_policy` on ``config``)."""
    from ctr_oct_env.agents.loading import load_policy as load

    policy, env = load(name, config)
    return policy, env.spec.id


# -- one episode over the bridge, for the command line --
def run_on_bench(
    controller: Controller,
    episode: int,
    target_px: Sequence[float],
    log_path: Path | None = None,
    progress: bool = True,
) -> BridgeEpisode:
    """One episode with a progress bar and a CSV row per iteration in ``log_path``.

    The CSV is written from the first iteration on: an episode that never got a measurement
    (no bench answered, say) writes none and leaves an earlier file at ``log_path`` as it was.
    """
    from tqdm import tqdm

    bar = tqdm(total=controller.settings.max_iterations, desc=f"episode {episode}",
               unit="it", disable=not progress)  # fmt: skip
    log = _IterationLog(log_path)

    def on_record(rec: IterationRecord) -> None:
        bar.n = rec.iteration
        bar.set_postfix_str(f"error {rec.tracked_error_um:.1f} µm, score {rec.score:.2f}, "
                            f"holds {rec.holds}, resends {rec.resends}")  # fmt: skip
        log.write(rec)

    controller.on_record = on_record
    try:
        ep = controller.run_episode(episode, target_px)
        for rec in ep.records[log.rows :]:  # recorded but not reported (the episode failed)
            log.write(rec)
        return ep
    finally:
        bar.close()
        log.close()


class _IterationLog:
    """CSV rows of :class:`IterationRecord`, the file created (or replaced) at the first row."""

    def __init__(self, path: Path | None) -> None:
        self.path, self.rows = path, 0
        self._file: Any = None
        self._writer: csv.DictWriter | None = None

    def write(self, rec: IterationRecord) -> None:
        if self.path is None:
            return
        if self._writer is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file = self.path.open("w", newline="")
            self._writer = csv.DictWriter(self._file, [f.name for f in fields(IterationRecord)])
            self._writer.writeheader()
        row = {k: " ".join(map(repr, v)) if isinstance(v, tuple) else v
               for k, v in asdict(rec).items()}  # an action or inputs: k numbers in one cell
        self._writer.writerow(row)
        self._file.flush()
        self.rows += 1

    def close(self) -> None:
        if self._file is not None:
            self._file.close()


def _say(line: str) -> None:
    print(line, flush=True)  # a line at once, also into a pipe


def serve(
    config: SimBenchConfig,
    episodes: int | None = None,
    duration_s: float | None = None,
    say: Callable[[str], None] = _say,
) -> int:
    """Run the simulated bench until ``episodes`` have ended, ``duration_s`` or Ctrl-C."""
    with SimBench(config) as bench:
        rate = f"{config.frame_rate_hz:g} frames/s" if config.frame_rate_hz else "a frame a move"
        say(f"robot node   {_url(bench.robot_address)}")
        say(f"imaging node {_url(bench.imaging_address)}")
        say(f"{rate}; episode e starts as env.reset(seed={config.seed} + e); Ctrl-C stops")
        ended, t_end = 0, time.monotonic() + (duration_s or float("inf"))
        try:
            while (episodes is None or ended < episodes) and time.monotonic() < t_end:
                for kind, report in bench.poll_events():
                    ended += kind == "robot:ended"
                    line = _event_line(kind, report)
                    if line:
                        say(line)
                time.sleep(0.05)
        except KeyboardInterrupt:
            say("interrupted")
    return 0


def _url(addr: tuple[str, int]) -> str:
    return f"udp://{addr[0]}:{addr[1]}"


def _event_line(kind: str, r: dict[str, Any]) -> str | None:
    e = r["key"][1]
    if kind == "robot:started":
        x, y, *z = r["target_px"]  # a volume's also has its z (m)
        depth = f", {z[0] * 1e6:.1f} µm out of the plane" if z else ""
        return (f"episode {e}: start of seed {r['seed']}; that seed's target {x:.1f} {y:.1f} "
                f"px{depth}")
    if kind == "robot:ended":
        return (f"episode {e} ended ({r['why']}): true error {r['true_error_norm_um']:.1f} µm, "
                f"{r['commands']} commands, {r['outside_limits']} outside the limits")  # fmt: skip
    if kind == "imaging:ended":
        return (f"episode {e}: {r['frames']} acquisitions, {r['lost_frames']} lost, "
                f"{r['out_of_field_frames']} with the tip out of the field")  # fmt: skip
    return None


# -- the measurement --
def _reference(
    policy: Any, env_id: str, config: EnvConfig, seeds: Sequence[int]
) -> dict[int, dict[str, Any]]:
    """In-process episodes by seed: end, success, true final error, iterations, target."""
    env = gym.make(env_id, config=config)
    rows = {}
    for o in evaluation.run_seeds(env, policy, seeds, "reference"):
        r = o.record
        if r is None:
            _, info = env.reset(seed=o.seed)
            rows[o.seed] = {"reason": evaluation.RAISED, "success": False,
                            "final_error_um": np.nan, "iterations": np.nan,
                            "target_px": info["target_px"]}  # fmt: skip
            continue
        reason = "max_iterations" if r.reason == evaluation.TRUNCATED else r.reason  # the bridge's
        rows[o.seed] = {"reason": reason, "success": r.success, "final_error_um": r.final_error_um,
                        "iterations": r.steps, "target_px": np.asarray(r.target_px)}  # fmt: skip
    env.close()
    return rows


def _bridge(
    policy: Any,
    env_id: str,
    config: EnvConfig,
    reference: dict[int, dict[str, Any]],
    faults: FaultConfig,
) -> tuple[list[dict[str, Any]], Counter[str]]:
    """The reference's seeds over the bridge with ``faults`` on every node; rows and counts.

    ``same_end``: episodes that ended for the reason the in-process one did, at its final true
    error (to 1e-6 µm: the same final pose).
    """
    task = PositioningTask(config.task, config.sim.imaging)
    seeds = list(reference)
    bench_cfg = SimBenchConfig(env=config, frame_rate_hz=FRAME_RATE_HZ, seed=seeds[0],
                               faults=faults)  # fmt: skip
    rows, counts = [], Counter()
    with SimBench(bench_cfg) as bench:
        ctl = Controller(policy, env_id, config, bench.robot_address, bench.imaging_address,
                         ControllerConfig(), faults.replace(seed=faults.seed + 10))  # fmt: skip
        try:
            for e, seed in enumerate(seeds):
                ref = reference[seed]
                ep = ctl.run_episode(e, ref["target_px"])
                robot = bench.end_episode((ep.session, e))["robot"] or {}
                errors = _final_errors(task, ep, robot, ref["target_px"])
                rows.append({
                    "reason": ep.reason,
                    "success": task.is_success(ep.reason, errors),
                    "final_error_um": errors.true_norm_um,
                    "iterations": ep.iterations,
                    "wall_s": ep.wall_s,
                })  # fmt: skip
                same = abs(errors.true_norm_um - ref["final_error_um"]) < 1e-6
                counts["same_end"] += bool(ep.reason == ref["reason"] and same)
                counts.update({k: v for k, v in ep.counts.items() if k in DROPPED + WAITS})
                counts["episodes_unstopped"] += not ep.stopped
            node_stats = bench.stats()
        finally:
            ctl.close()
        for s in (*node_stats.values(), ctl.stats()):
            counts.update({k: s.get(k, 0) for k in ("sent", "fault_dropped", "malformed")})
        robot = node_stats["robot"]
        counts.update(commands=robot.get("commands", 0),  # each new cmd_id, checked once
                      outside_limits=robot.get("outside_limits", 0))  # fmt: skip
    return rows, counts


def _final_errors(
    task: PositioningTask, ep: BridgeEpisode, robot: dict[str, Any], target: np.ndarray
) -> Errors:
    """Tracked error of the last measurement, true error of the final pose (the robot's)."""
    last = ep.records[-1] if ep.records else None
    tracked = np.array([last.tracked_x_px, last.tracked_y_px]) if last else np.full(2, np.nan)
    true = np.asarray(robot.get("true_error_um", [np.nan, np.nan]), dtype=np.float64)
    return Errors(task.error_um(tracked, target), true)


def _figures(prefix: str, rows: list[dict[str, Any]], counts: Counter | None) -> dict[str, float]:
    success = stats.estimate([100.0 * r["success"] for r in rows], stats.mean)
    final = stats.estimate([r["final_error_um"] for r in rows], stats.median)
    iterations = [r["iterations"] for r in rows]
    f = {f"{prefix}_episodes": float(len(rows)), f"{prefix}_iterations_median": _median(iterations)}
    if rows and "wall_s" in rows[0]:
        f[f"{prefix}_episode_wall_median_s"] = _median([r["wall_s"] for r in rows])
    for name, est in (("success_pct", success), ("final_error_median_um", final)):
        f[f"{prefix}_{name}"] = est.value
        f[f"{prefix}_{name}_low"], f[f"{prefix}_{name}_high"] = est.low, est.high
    for reason, n in Counter(r["reason"] for r in rows).items():
        f[f"{prefix}_ends_{reason}"] = float(n)
    for k, v in (counts or {}).items():
        f[f"{prefix}_{k}"] = float(v)
    return f


def _median(values: Sequence[float]) -> float:
    x = np.asarray(values, dtype=np.float64)
    x = x[np.isfinite(x)]
    return float(np.median(x)) if x.size else float("nan")


def measure(quick: bool = False) -> dict[str, float]:
    """Figures ``POLICY_RUN_NAME``: RUN is ``inprocess`` or a condition of :data:`CONDITIONS`."""
    n = QUICK_EPISODES if quick else EPISODES
    seeds = list(range(FIRST_SEED, FIRST_SEED + n))
    config = EnvConfig()
    t0 = time.perf_counter()
    fig: dict[str, float] = {"episodes": float(n), "first_seed": float(seeds[0])}
    for name in POLICIES:
        policy, env_id = load_policy(name, config)
        reference = _reference(policy, env_id, config, seeds)
        fig |= _figures(f"{name}_inprocess", list(reference.values()), None)
        for k, (cond, faults) in enumerate(CONDITIONS.items()):
            rows, counts = _bridge(policy, env_id, config, reference, faults.replace(seed=100 * k))
            fig |= _figures(f"{name}_{cond}", rows, counts)
    fig["wall_clock_s"] = time.perf_counter() - t0
    return fig


def _conditions(f: dict[str, float]) -> list[tuple[str, str, str]]:
    """(policy, run key, run label) of every run in ``f``."""
    runs = [("inprocess", "in-process env")]
    runs += [(c, f"bridge, {_fault_label(cfg)}") for c, cfg in CONDITIONS.items()]
    return [(p, k, label) for p in POLICIES for k, label in runs if f"{p}_{k}_episodes" in f]


def _fault_label(cfg: FaultConfig) -> str:
    rates = (("loss", cfg.loss), ("dup.", cfg.duplicate), ("reorder", cfg.reorder),
             ("corrupt", cfg.corrupt))  # fmt: skip
    parts = [f"{name} {100 * v:g} %" for name, v in rates if v or name == "loss"]
    return ", ".join([*parts, f"jitter 0–{cfg.jitter_ms:g} ms"])


def _ends(f: dict[str, float], prefix: str) -> str:
    ends = {k.removeprefix(f"{prefix}_ends_"): int(v) for k, v in f.items()
            if k.startswith(f"{prefix}_ends_")}  # fmt: skip
    return ", ".join(f"{k} {v}" for k, v in sorted(ends.items(), key=lambda kv: -kv[1]))


def _est(f: dict[str, float], key: str, digits: int) -> str:
    return stats.Estimate(f[key], f[f"{key}_low"], f[f"{key}_high"], 1).fmt(digits)


def _row(f: dict[str, float], policy: str, run: str, label: str) -> list[str]:
    p = f"{policy}_{run}"
    cells = [
        policy,
        label,
        _est(f, f"{p}_success_pct", 0),
        _est(f, f"{p}_final_error_median_um", 1),
        f"{f[f'{p}_iterations_median']:.0f}",
        _ends(f, p),
    ]
    if run == "inprocess":
        return cells + ["–"] * 7
    same = f"{f.get(f'{p}_same_end', 0):.0f} of {f[f'{p}_episodes']:.0f}"
    dropped = " / ".join(f"{f.get(f'{p}_{k}', 0):.0f}" for k in DROPPED)
    waits = " / ".join(f"{f.get(f'{p}_{k}', 0):.0f}" for k in WAITS)
    lost = f"{f.get(f'{p}_fault_dropped', 0):.0f} of {f.get(f'{p}_sent', 0):.0f}"
    limits = f"{f.get(f'{p}_outside_limits', 0):.0f} of {f.get(f'{p}_commands', 0):.0f}"
    wall = f"{f[f'{p}_episode_wall_median_s']:.1f}"
    return [*cells, wall, same, dropped, waits, lost, f"{f.get(f'{p}_malformed', 0):.0f}", limits]


HEADER = (
    "policy", "run", "success %", "final error median µm", "iterations median", "ends",
    "episode wall-clock median s", "same end and final pose as in-process",
    "measurements dropped: stale / reordered / duplicate", "holds / CMD resends",
    "datagrams lost by the fault layer", "malformed datagrams dropped",
    "commands outside the limits (robot's check)",
)  # fmt: skip


def describe(f: dict[str, float]) -> str:
    rows = [_row(f, *c) for c in _conditions(f)]
    return evaluation.markdown_table(HEADER, rows)


def publish(f: dict[str, float]) -> dict[str, str]:
    """``docs/bridge.md``'s fault table (``bridge_faults``)."""
    n, first = int(f["episodes"]), int(f["first_seed"])
    outside = sum(f.get(f"{p}_{k}_outside_limits", 0) for p, k, _ in _conditions(f))
    commands = sum(f.get(f"{p}_{k}_commands", 0) for p, k, _ in _conditions(f))
    intro = (
        f"{n} episodes per policy and run, seeds {first}–{first + n - 1} (each bridge episode "
        f"starts and aims as `env.reset(seed)` of the in-process run). Bridge: robot and imaging "
        f"nodes in two processes on 127.0.0.1 at {FRAME_RATE_HZ:g} frames/s, the controller in "
        "a third; the fault layer on every datagram of all three. Success: ended \"reached\" "
        "and the true error at the final pose within ξ; final error: that true error. Brackets: "
        "95 % bootstrap intervals over episodes. Wall-clock of the measurement: "
        f"{f['wall_clock_s']:.0f} s.\n\n"
        f"Commands outside the joint or velocity limits sent: {outside:.0f} of {commands:.0f} "
        "commands the robot nodes received and checked.\n\n"
    )
    return {"bridge_faults": intro + describe(f)}
