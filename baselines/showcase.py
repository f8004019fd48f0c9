"""Frames that show the simulator at work: the servo bringing the tip to a target."""

from __future__ import annotations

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
