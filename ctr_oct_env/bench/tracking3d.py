"""``ctr-oct bench tracking3d``: accuracy and lost rates of the 3-D tracker (docs/3d.md).

Episodes of ``CTROCT3D-Coords-v1`` driven by uniform random actions (each input's full step,
the hardest motion the env allows), held-out seeds, for several C-scan settings (slices ×
pitch). Per step: tracked − true tip per axis (µm; image X, image Y, plane normal) on frames
not flagged lost, the lost rate, the *wrong-track* rate (not lost but more than
``WRONG_UM`` from the truth: a lost frame the tests missed), the A-scans and seconds of one
acquisition on the instrument, and the wall-clock ms of one acquisition + tracking here.
"""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np

from ctr_oct_env.bench.episodes3d import run_episode
from ctr_oct_env.seeds import HELD_OUT_SEED

SETTINGS = ((3, 50e-6), (5, 40e-6), (3, 70e-6))  # (n_slices, slice_spacing_m); first: default
WRONG_UM = 50.0


def _one(n: int, pitch_m: float, episodes: int) -> dict[str, float]:
    env = gym.make("CTROCT3D-Coords-v1",
                   config={"sim": {"volume": {"n_slices": n, "slice_spacing_m": pitch_m}}})
    rng = np.random.default_rng(0)
    errs, lost, wrong, imaging = [], [], [], []
    sim = env.unwrapped.sim

    def on_step(info: dict) -> None:
        e = info["tracked_error_xyz_um"] - info["error_xyz_um"]  # tracked − true tip, µm
        is_lost = info.get("reason") == "lost"
        lost.append(is_lost)
        if not is_lost and info.get("reason") != "out_of_volume":
            errs.append(e)
            wrong.append(float(np.linalg.norm(e)) > WRONG_UM)
        imaging.append(info["imaging_s"])

    run_episode(env, HELD_OUT_SEED - 1, lambda o, f: env.action_space.sample())  # warm-up
    t0 = time.perf_counter()
    steps = 0
    for i in range(episodes):
        out = run_episode(env, HELD_OUT_SEED + i,
                          lambda o, f: rng.uniform(-1, 1, env.action_space.shape), on_step)
        steps += out["steps"]
    wall = time.perf_counter() - t0
    e = np.array(errs)
    roi = sim.volume_tracker.search_roi()
    return {
        "rms_x_um": float(np.sqrt(np.mean(e[:, 0] ** 2))),
        "rms_y_um": float(np.sqrt(np.mean(e[:, 1] ** 2))),
        "rms_z_um": float(np.sqrt(np.mean(e[:, 2] ** 2))),
        "p95_3d_um": float(np.percentile(np.linalg.norm(e, axis=1), 95)),
        "lost_per_step_pct": 100.0 * float(np.mean(lost)),
        "wrong_track_pct": 100.0 * float(np.mean(wrong)),
        "frames": float(len(lost)),
        "a_scans": float(sim.volume.a_scans(roi[2] - roi[0])),
        "acquisition_ms_instrument": 1e3 * float(np.median(imaging)),
        "step_ms_wall": 1e3 * wall / max(steps, 1),
    }


def measure(quick: bool = False) -> dict[str, object]:
    episodes = 8 if quick else 60
    return {"episodes": episodes,
            "settings": {f"{n}x{p * 1e6:.0f}": _one(n, p, episodes) for n, p in SETTINGS}}


HEADER = ("slices × pitch µm", "RMS X µm", "RMS Y µm", "RMS Z µm", "3-D error p95 µm",
          "lost per step %", "wrong track %", "frames", "A-scans per acquisition",
          "acquisition ms (instrument)", "ms per step here")  # fmt: skip


def _rows(fig: dict) -> list[list[str]]:
    rows = []
    for name, v in fig["settings"].items():
        n, p = name.split("x")
        rows.append([f"{n} × {p}", f"{v['rms_x_um']:.1f}", f"{v['rms_y_um']:.1f}",
                     f"{v['rms_z_um']:.1f}", f"{v['p95_3d_um']:.1f}",
                     f"{v['lost_per_step_pct']:.2f}", f"{v['wrong_track_pct']:.2f}",
                     f"{v['frames']:.0f}", f"{v['a_scans']:.0f}",
                     f"{v['acquisition_ms_instrument']:.2f}", f"{v['step_ms_wall']:.2f}"])
    return rows


def describe(fig: dict) -> str:
    from ctr_oct_env.evaluation import markdown_table

    return markdown_table(HEADER, _rows(fig))


def publish(fig: dict) -> dict[str, str]:
    from ctr_oct_env.evaluation import markdown_table

    text = (f"{fig['episodes']} episodes per setting of `CTROCT3D-Coords-v1` under uniform "
            "random actions (held-out seeds); errors are tracked − true tip on frames not "
            f"flagged lost; a wrong track is a frame not flagged lost with a 3-D error above "
            f"{WRONG_UM:.0f} µm. The first row is the default C-scan.\n\n"
            + markdown_table(HEADER, _rows(fig)))  # fmt: skip
    return {"tracking3d": text}
