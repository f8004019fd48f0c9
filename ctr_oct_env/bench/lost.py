"""``ctr-oct bench lost``: how often the tracker's lost flag is wrong, over many episodes.

Every frame compares the tracker's output (``Measurement.track``) with the simulator's truth
(``Measurement.tip_px``) on ``CTROCT-Coords-v1`` episodes (which do not end when the true tip
leaves the field; ``--env-version 0``: ``-v0``'s), nominal and with domain randomization
(``config="randomized"``). The rates are measured on the seeds of a split (``split``, ``ctr-oct
bench lost --split``: test, 1,000,000 + i, the published figures, by default; validation,
2,000,000 + i, to confirm a threshold decision before publishing); the threshold sweep (one of
the tracker's lost thresholds moved at a time, :data:`SWEEP`), which is where the thresholds are
chosen, always runs on tuning seeds (500,000 + i), never on test seeds.
Protocols:

- ``servo``: the paper's visual servo (gain 0.1, ξ = 30 µm) runs the env's episode to its end;
- ``random``: a persistent random walk of actions (a ← clip(0.8 a + 0.5 u), u uniform in
  [−1, 1]², seeded by the episode) runs the env's episode to its end, so exits out of the field
  and the plane and passes near the sample occur;
- ``stress``: the same walk for 150 iterations on the episode's :class:`Simulator`, past every
  end (lost, out of the field) until a solver failure: re-entries and re-acquisitions, which an
  env episode never shows because it ends at the first lost frame.

A frame is a *false lost* when it is flagged lost although this frame's NCC peak (the candidate
the tracker rejected, ``TrackResult.peak_*``) is within 2 px of the true tip; a *missed lost*
when it is not flagged although the position it reports is more than 5 px off. Per-frame rates
are over the frames where the peak is within 2 px (false lost) or more than 5 px off (missed
lost); per-episode rates are the share of episodes with at least one such frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

import ctr_oct_env  # noqa: F401  (registers the env ids)
from ctr_oct_env.baselines import VisualServoPolicy
from ctr_oct_env.envs.config import EnvConfig
from ctr_oct_env.kinematics import KinematicsError
from ctr_oct_env.registration import LATEST_VERSION
from ctr_oct_env.seeds import HELD_OUT_SEED, SPLITS, TUNING_SEED
from ctr_oct_env.simulator import Measurement, Simulator
from ctr_oct_env.tracking import TrackerConfig

__all__ = ["PROTOCOLS", "Frame", "describe", "episode", "measure", "publish", "summarize"]

PROTOCOLS = ("servo", "random", "stress")
CONFIGS = ("nominal", "randomized")
SEED0 = HELD_OUT_SEED  # the rates' seeds by default (the test split: the published figures)
SWEEP_SEED0 = TUNING_SEED  # the threshold sweep's: thresholds are tuned on tuning seeds
CORRECT_PX = 2.0
WRONG_PX = 5.0
STRESS_STEPS = 150
# one threshold changed at a time, on fewer random and stress episodes
SWEEP = (("lost_score", (0.60, 0.72)), ("min_peak_drop", (0.05, 0.14)))
SWEEP_EPISODES = {"random": 100, "stress": 40}
PLANE_UM = 40.0  # the task starts within this of the plane (TaskConfig.max_out_of_plane_m)


@dataclass(frozen=True)
class Frame:
    """One tracked frame against the truth (px, µm)."""

    lost: bool
    test: str | None
    score: float
    ridge_drop: float
    peak_err_px: float
    reported_err_px: float
    out_of_plane_um: float
    border_px: float  # distance of the true tip from the nearer left/right image border


    @classmethod
    def of(cls, m: Measurement, width_px: int) -> Frame:
        t, tip = m.track, m.tip_px
        return cls(t.lost, t.lost_test, t.score, t.ridge_drop,
                   math.hypot(t.peak_x_px - tip[0], t.peak_y_px - tip[1]),
                   math.hypot(t.x_px - tip[0], t.y_px - tip[1]), abs(float(tip[2])) * 1e6,
                   min(float(tip[0]), width_px - 1 - float(tip[0])))


def _recorder(sim: Simulator, log: list[Frame]) -> None:
    """Make ``sim.move`` append each measurement's :class:`Frame` to ``log``."""
    move, width = sim.move, sim.config.imaging.width_px

    def recording_move(*args, **kwargs) -> Measurement:
        m = move(*args, **kwargs)
        log.append(Frame.of(m, width))
        return m

    sim.move = recording_move  # type: ignore[method-assign]


def _walk(rng: np.random.Generator, a: np.ndarray) -> np.ndarray:
    return np.clip(0.8 * a + 0.5 * rng.uniform(-1.0, 1.0, 2), -1.0, 1.0)


def env_config(config: str, **tracker: float) -> EnvConfig:
    """The env preset ``config`` ("nominal" is the default), the tracker's fields overridden."""
    cfg = EnvConfig.from_any(None if config == "nominal" else config)
    if tracker:
        cfg = cfg.replace(sim=cfg.sim.replace(tracker=cfg.sim.tracker.replace(**tracker)))
    return cfg


def episode(protocol: str, config: str, seed: int, version: int = LATEST_VERSION,
            **tracker: float) -> list[Frame]:
    """The frames of one episode of ``protocol`` on ``config`` (see the module doc) of
    ``CTROCT-Coords-v<version>``, with the tracker fields ``tracker`` overridden (default:
    none)."""
    env = gym.make(f"CTROCT-Coords-v{version}", config=env_config(config, **tracker))
    obs, _ = env.reset(seed=seed)
    sim, log = env.unwrapped.sim, []
    rng = np.random.default_rng([seed, 7])
    action = rng.uniform(-1.0, 1.0, 2)
    if protocol == "stress":
        joints = env.unwrapped.joints  # the env's own action scaling, past its ends
        command = joints.u(sim.actuators.q_commanded)
        for _ in range(STRESS_STEPS):
            action = _walk(rng, action)
            try:
                m = sim.move(joints.q(joints.command(command, action)), rng)
            except KinematicsError:
                break
            command = joints.u(m.q_commanded)
            log.append(Frame.of(m, sim.config.imaging.width_px))
        env.close()
        return log
    _recorder(sim, log)
    servo = VisualServoPolicy.from_env(env, gain=0.1, tolerance_um=30.0)
    while True:
        if protocol == "servo":
            action, _ = servo.predict(obs)
        else:
            action = _walk(rng, action)
        obs, _, terminated, truncated, _ = env.step(action.astype(np.float32))
        if terminated or truncated:
            break
    env.close()
    return log


def summarize(episodes: list[list[Frame]]) -> dict[str, float]:
    """Counts of frames and episodes: correct/wrong, false/missed lost, false lost by test."""
    frames = [f for ep in episodes for f in ep]
    correct = [f for f in frames if f.peak_err_px <= CORRECT_PX]
    wrong = [f for f in frames if f.peak_err_px > WRONG_PX]
    false = [f for f in correct if f.lost]
    missed = [f for f in frames if not f.lost and f.reported_err_px > WRONG_PX]
    out = {
        "episodes": len(episodes), "frames": len(frames),
        "correct_frames": len(correct), "wrong_frames": len(wrong),
        "false_lost_frames": len(false), "missed_lost_frames": len(missed),
        "false_lost_episodes": sum(any(f.lost and f.peak_err_px <= CORRECT_PX for f in ep)
                                   for ep in episodes),
        "missed_lost_episodes": sum(any(not f.lost and f.reported_err_px > WRONG_PX for f in ep)
                                    for ep in episodes),
        "false_lost_in_plane_frames": sum(f.out_of_plane_um <= PLANE_UM for f in false),
    }
    for test in ("score", "edge", "ridge"):
        out[f"false_lost_{test}_frames"] = sum(f.test == test for f in false)
    tracked = [f for f in correct if f.test in (None, "ridge")]  # reached the ridge test
    drops = [f.ridge_drop for f in tracked if math.isfinite(f.ridge_drop)]
    in_plane = [f.score for f in correct if f.out_of_plane_um <= PLANE_UM]
    out["correct_ridge_drop_min"] = float(min(drops)) if drops else math.nan
    by_score = [f.out_of_plane_um for f in false if f.test == "score"]
    by_edge = [f.border_px for f in false if f.test == "edge"]
    out["false_lost_score_oop_min_um"] = float(min(by_score)) if by_score else math.nan
    out["false_lost_edge_border_max_px"] = float(max(by_edge)) if by_edge else math.nan
    out["correct_in_plane_score_min"] = float(min(in_plane)) if in_plane else math.nan
    return out


def measure(quick: bool = False, split: str = "test",
            version: int = LATEST_VERSION) -> dict[str, object]:
    """Episodes per (protocol, config): 250 servo, 250 random, 100 stress (``quick``: 3 each),
    on the seeds of ``split`` (test, validation or tuning) of env ``version``; the threshold
    sweep on tuning seeds."""
    if split not in SPLITS:
        raise ValueError(f"unknown seed split {split!r}; choose from {', '.join(SPLITS)}")
    seed0 = SPLITS[split]
    counts = {"servo": 3, "random": 3, "stress": 3} if quick else \
        {"servo": 250, "random": 250, "stress": 100}
    rows = {}
    for protocol in PROTOCOLS:
        for config in CONFIGS:
            episodes = [episode(protocol, config, seed0 + i, version)
                        for i in range(counts[protocol])]
            rows[f"{protocol}/{config}"] = summarize(episodes)
    sweep = []
    n = {k: 3 for k in SWEEP_EPISODES} if quick else SWEEP_EPISODES
    defaults = TrackerConfig()
    variants = [("default", getattr(defaults, SWEEP[0][0]))] + [
        (name, v) for name, values in SWEEP for v in values]
    for name, value in variants:
        over = {} if name == "default" else {name: value}
        for protocol, count in n.items():
            episodes = [episode(protocol, config, SWEEP_SEED0 + i, version, **over)
                        for config in CONFIGS for i in range(count)]
            sweep.append({"field": name, "value": value, "protocol": protocol,
                          **summarize(episodes)})
    env_rows = [r for k, r in rows.items() if not k.startswith("stress")]
    total = {key: sum(r[key] for r in env_rows) for key in env_rows[0]
             if not key.endswith(("_min", "_min_um", "_max_px"))}
    for key in env_rows[0]:
        pick = max if key.endswith("_max_px") else min
        if key.endswith(("_min", "_min_um", "_max_px")):
            total[key] = pick((r[key] for r in env_rows if math.isfinite(r[key])),
                              default=math.nan)
    return {"rows": rows, "env_total": total, "seed0": seed0, "split": split, "version": version,
            "sweep": sweep,
            "sweep_seed0": SWEEP_SEED0}  # fmt: skip


def _rate(k: float, n: float) -> str:
    return f"{int(k)} / {int(n)} ({100.0 * k / n:.2f} %)" if n else f"{int(k)} / 0"


def _table(f: dict) -> str:
    lines = ["| protocol | config | episodes | frames | false lost, frames | false lost, "
             "episodes | missed lost, frames | missed lost, episodes |",
             "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |"]
    rows = dict(f["rows"])
    rows["env episodes, all"] = f["env_total"]
    for key, r in rows.items():
        protocol, _, config = key.partition("/")
        lines.append(
            f"| {protocol} | {config or 'both'} | {r['episodes']} | {r['frames']} | "
            f"{_rate(r['false_lost_frames'], r['correct_frames'])} | "
            f"{_rate(r['false_lost_episodes'], r['episodes'])} | "
            f"{_rate(r['missed_lost_frames'], r['wrong_frames'])} | "
            f"{_rate(r['missed_lost_episodes'], r['episodes'])} |")
    t = f["env_total"]
    stress = [r for k, r in f["rows"].items() if k.startswith("stress")]
    by_test = ", ".join(f"{t[f'false_lost_{x}_frames']} by the {x} test"
                        for x in ("score", "edge", "ridge"))
    notes = [
        "",
        f"`CTROCT-Coords-v{f.get('version', 0)}`, seeds {f['seed0']:,} + i. Frame rates: "
        "false lost over the frames whose NCC peak is "
        f"within {CORRECT_PX:g} px of the truth, missed lost over those whose peak is more than "
        f"{WRONG_PX:g} px off; episode rates: episodes with at least one such frame.",
        "",
        f"Env episodes: of the {t['false_lost_frames']} false-lost frames, {by_test}; "
        f"{t['false_lost_in_plane_frames']} within {PLANE_UM:g} µm of the plane."
        + (f" The score test's were all at least {t['false_lost_score_oop_min_um']:.0f} µm out of "
           "plane (the fiber fading out of the B-scan)." if t["false_lost_score_frames"] else "")
        + (f" The edge test's had the tip within {t['false_lost_edge_border_max_px']:.0f} px of "
           "the left or right border (where the template no longer fits around the tip with room "
           "to search beyond it)." if t["false_lost_edge_frames"] else "")
        + " Correct matches "
        f"within {PLANE_UM:g} µm of the plane scored at least {t['correct_in_plane_score_min']:.3f}"
        f"; correct matches that reached the ridge test fell by at least "
        f"{t['correct_ridge_drop_min']:.3f} (threshold: `min_peak_drop`).",
        "",
        "Stress walks (past every end): false-lost frames by test: " + "; ".join(
            f"{k.split('/')[1]}: " + ", ".join(f"{r[f'false_lost_{x}_frames']} {x}"
                                               for x in ("score", "edge", "ridge"))
            for k, r in f["rows"].items() if k.startswith("stress")) + f"; "
        f"{sum(r['false_lost_in_plane_frames'] for r in stress)} of them within {PLANE_UM:g} µm "
        "of the plane.",
    ]
    return "\n".join(lines + notes)


def _sweep_table(f: dict) -> str:
    cfg = TrackerConfig()
    lines = [f"One threshold changed at a time (the others at their defaults: `lost_score` "
             f"{cfg.lost_score:g}, `min_peak_drop` {cfg.min_peak_drop:g}), on the first "
             + " and ".join(f"{n} {p}" for p, n in SWEEP_EPISODES.items())
             + f" episodes of each config, on tuning seeds {f.get('sweep_seed0', SWEEP_SEED0):,}"
             " + i (the thresholds are chosen here, never on the test seeds).", "",
             "| threshold | value | protocol | false lost, frames | false lost, episodes | "
             "missed lost, frames | missed lost, episodes |",
             "| --- | ---: | --- | ---: | ---: | ---: | ---: |"]
    for r in f["sweep"]:
        name = "defaults" if r["field"] == "default" else f"`{r['field']}`"
        value = "" if r["field"] == "default" else f"{r['value']:g}"
        lines.append(f"| {name} | {value} | {r['protocol']} | "
                     f"{_rate(r['false_lost_frames'], r['correct_frames'])} | "
                     f"{_rate(r['false_lost_episodes'], r['episodes'])} | "
                     f"{_rate(r['missed_lost_frames'], r['wrong_frames'])} | "
                     f"{_rate(r['missed_lost_episodes'], r['episodes'])} |")
    return "\n".join(lines)


def describe(figures: dict) -> str:
    """The published tables, as plain Markdown."""
    return _table(figures) + "\n\n" + _sweep_table(figures)


def publish(figures: dict) -> dict[str, str]:
    """``tracking_lost_rates``: false-lost and missed-lost rates per protocol and config;
    ``tracking_lost_sweep``: the same with one threshold moved."""
    return {"tracking_lost_rates": _table(figures), "tracking_lost_sweep": _sweep_table(figures)}
