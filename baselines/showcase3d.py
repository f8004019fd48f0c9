"""A picture of the 3-D task: the C-scan slices around the tip and the servo's 3-D tip path."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np

from ctr_oct_env.baselines.servo3d import VisualServo3DPolicy
from ctr_oct_env.seeds import HELD_OUT_SEED


def servo_path_3d(seed: int = HELD_OUT_SEED, gain: float = 0.3) -> dict[str, np.ndarray]:
    """One servo episode of ``CTROCT3D-Coords-v1``: true tip path (µm), target, last stack."""
    env = gym.make("CTROCT3D-Coords-v1")
    servo = VisualServo3DPolicy.from_env(env, gain=gain)
    task = env.unwrapped.task
    obs, info = env.reset(seed=seed)
    path = [task.error_um(info["tip"], np.zeros(3))]
    first, done = True, False
    while not done:
        action, _ = servo.predict(obs, episode_start=np.array([first]))
        obs, _, terminated, truncated, info = env.step(action)
        path.append(task.error_um(info["tip"], np.zeros(3)))
        first, done = False, terminated or truncated
    m = env.unwrapped._last.measurement
    offsets = env.unwrapped.sim.volume.offsets_m(m.track.z_m) * 1e6
    return {"path_um": np.array(path), "target_um": task.error_um(info["target"], np.zeros(3)),
            "stack": m.stack, "offsets_um": offsets, "reason": info.get("reason", "truncated"),
            "error_um": info["error_um"]}  # fmt: skip


def write_volume_figure(path: str | Path, seed: int = HELD_OUT_SEED + 1) -> Path:
    """PNG: the last C-scan's slices (search window) and the tip path in the volume."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ep = servo_path_3d(seed)
    stack, p, t = ep["stack"], ep["path_um"], ep["target_um"]
    n = stack.shape[0]
    fig = plt.figure(figsize=(3.0 * n + 5.0, 4.0))
    for k in range(n):
        ax = fig.add_subplot(1, n + 1, k + 1)
        ax.imshow(stack[k], cmap="gray", vmin=0, vmax=255)
        ax.set_title(f"slice z = {ep['offsets_um'][k]:+.0f} µm", fontsize=9)
        ax.set_axis_off()
    ax = fig.add_subplot(1, n + 1, n + 1, projection="3d")
    ax.plot(p[:, 0], p[:, 2], p[:, 1], "-", color="tab:orange", lw=1.2, label="true tip path")
    ax.scatter(*p[0, [0, 2, 1]], color="tab:blue", s=20, label="start")
    ax.scatter(*t[[0, 2, 1]], color="tab:green", marker="x", s=40, label="target")
    ax.set_xlabel("image X µm", fontsize=8)
    ax.set_ylabel("out of plane µm", fontsize=8)
    ax.set_zlabel("depth µm", fontsize=8)
    ax.invert_zaxis()
    ax.legend(fontsize=7, loc="upper left")
    ax.set_title(f"3-D servo, seed {seed}: {ep['reason']}, true error {ep['error_um']:.0f} µm",
                 fontsize=9)
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out
