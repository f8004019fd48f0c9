"""Pictures of the simulator at work: the servo bringing the tip to a target, in the plane
(:func:`servo_frames`, the env's own render) and in a volume (:func:`write_volume_figure`, the
last C-scan's slices and the 3-D tip path)."""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import cv2
import gymnasium as gym
import numpy as np

import ctr_oct_env  # noqa: F401  (registers the envs)
from ctr_oct_env.envs.base import (
    LOST_RGB,
    TARGET_RGB,
    TIP_RGB,
    TRAIL_RGB,
    draw_target,
    draw_tip,
    draw_trail,
)
from ctr_oct_env.seeds import HELD_OUT_SEED


class LegendEntry(NamedTuple):
    """One mark of ``env.render()`` as the legend shows it: its label, colour and shape."""

    label: str
    rgb: tuple[int, int, int]
    mark: str  # "trail", "target", "tip" or "lost": what draw_marks draws it with


# what each mark of env.render() is, in the order the legend shows them
LEGEND: tuple[LegendEntry, ...] = (
    LegendEntry("tracked path", TRAIL_RGB, "trail"),
    LegendEntry("target", TARGET_RGB, "target"),
    LegendEntry("tracked tip", TIP_RGB, "tip"),
    LegendEntry("tip lost", LOST_RGB, "lost"),
)
_FONT = cv2.FONT_HERSHEY_SIMPLEX
_FONT_SCALE = 0.45
_SWATCH_PX = 22  # the width of a legend entry's mark
_STRIP_PX = 26  # the height of the legend strip under the frame


def legend_labels() -> list[str]:
    """The legend's labels, in order."""
    return [e.label for e in LEGEND]


def with_legend(frame: np.ndarray) -> np.ndarray:
    """``frame`` (an RGB ``env.render()``) above a black strip with the legend of its marks,
    each drawn by the same function, in the same colour, as in the frame."""
    w = frame.shape[1]
    strip = np.zeros((_STRIP_PX, w, 3), dtype=np.uint8)
    strip[0] = 96  # a grey line between the frame and its legend
    sizes = [cv2.getTextSize(e.label, _FONT, _FONT_SCALE, 1)[0][0] for e in LEGEND]
    gap = max(8, (w - sum(sizes) - len(LEGEND) * (_SWATCH_PX + 6)) // (len(LEGEND) + 1))
    x, y = gap, _STRIP_PX // 2
    for entry, size in zip(LEGEND, sizes, strict=True):
        centre = np.array([x + _SWATCH_PX / 2, y])
        if entry.mark == "trail":
            draw_trail(strip, np.array([[x, y + 5], [x + _SWATCH_PX / 2, y],
                                        [x + _SWATCH_PX, y - 4]]))
        elif entry.mark == "target":
            draw_target(strip, centre)
        else:
            draw_tip(strip, centre, lost=entry.mark == "lost")
        x += _SWATCH_PX + 6
        cv2.putText(strip, entry.label, (x, y + 5), _FONT, _FONT_SCALE, (255, 255, 255), 1,
                    cv2.LINE_AA)
        x += size + gap
    return np.concatenate([np.ascontiguousarray(frame[..., :3], dtype=np.uint8), strip], axis=0)


def servo_frames(seed: int = 0, steps: int = 60,
                 config: dict | None = None) -> tuple[np.ndarray, list[np.ndarray]]:
    """A full B-scan (uint8) at the start and the RGB frames of one servo episode.

    The frames are ``CTROCT-Coords-v1``'s ``rgb_array`` render (``draw_marks``): target (green
    cross), tracked tip (yellow circle, red when lost) and its path (orange); :func:`with_legend`
    adds the legend of these marks. ``config``: env config overrides (default: none).
    """
    from ctr_oct_env.baselines.visual_servo import VisualServoPolicy

    env = gym.make("CTROCT-Coords-v1", render_mode="rgb_array", max_episode_steps=steps,
                   **({"config": config} if config is not None else {}))
    policy = VisualServoPolicy.from_env(env, gain=0.3)
    obs, _ = env.reset(seed=seed)
    bscan = env.unwrapped.sim.frame(np.random.default_rng(seed))
    frames = [env.render()]
    start = True
    for _ in range(steps):
        action, _ = policy.predict(obs, episode_start=np.array([start]))
        start = False
        obs, _, terminated, truncated, _ = env.step(action)
        frames.append(env.render())
        if terminated or truncated:
            break
    return bscan, frames


def servo_path_3d(seed: int = HELD_OUT_SEED, gain: float = 0.3) -> dict[str, np.ndarray]:
    """One servo episode of ``CTROCT3D-Coords-v1``: true tip path (µm), target, last stack."""
    from ctr_oct_env.baselines.servo3d import VisualServo3DPolicy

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
