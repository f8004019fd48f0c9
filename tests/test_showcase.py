"""The published servo figure (``ctr-oct render --publish``): env.render()'s marks and a legend."""

from __future__ import annotations

import gymnasium as gym
import imageio.v2 as imageio
import numpy as np

from ctr_oct_env.baselines.showcase import LEGEND, legend_labels, servo_frames, with_legend
from ctr_oct_env.baselines.visual_servo import VisualServoPolicy
from ctr_oct_env.cli import main
from ctr_oct_env.envs.base import LOST_RGB, TARGET_RGB, TIP_RGB, TRAIL_RGB

# anti-aliased marks: a pixel of a mark is within this of its colour (the trail's orange and the
# tip's yellow stay apart: no blend of yellow over a dark pixel comes this close to orange)
TOL = 25


def _near(img: np.ndarray, rgb: tuple[int, int, int]) -> np.ndarray:
    return np.abs(img[..., :3].astype(int) - np.array(rgb)).max(axis=-1) <= TOL


def _window(img: np.ndarray, point: np.ndarray, half: int = 8) -> np.ndarray:
    x, y = np.round(np.asarray(point)[:2]).astype(int)
    return img[max(y - half, 0):y + half + 1, max(x - half, 0):x + half + 1]


def test_the_legend_names_every_mark_in_draw_marks_colours() -> None:
    assert legend_labels() == ["tracked path", "target", "tracked tip", "tip lost"]
    assert [e.rgb for e in LEGEND] == [TRAIL_RGB, TARGET_RGB, TIP_RGB, LOST_RGB]


def test_the_figure_is_env_render_with_its_marks_and_the_legend_under_it() -> None:
    env = gym.make("CTROCT-Coords-v0", render_mode="rgb_array", max_episode_steps=20)
    policy = VisualServoPolicy.from_env(env, gain=0.3)
    obs, _ = env.reset(seed=0)
    for i in range(8):
        action, _ = policy.predict(obs, episode_start=np.array([i == 0]))
        obs, *_ = env.step(action)
    frame = env.render()
    fig = with_legend(frame)
    h, w = frame.shape[:2]
    assert fig.shape[1] == w and fig.shape[0] > h
    assert np.array_equal(fig[:h], frame)  # the frame itself: env.render(), untouched
    base = env.unwrapped
    assert _near(_window(frame, base.target_px), TARGET_RGB).any()  # green cross at the target
    assert _near(frame, TRAIL_RGB).any()  # the tracked path
    assert _near(_window(frame, base._trail[-1]), TIP_RGB).any()  # the tracked tip's circle
    strip = fig[h:]
    for rgb in (TRAIL_RGB, TARGET_RGB, TIP_RGB, LOST_RGB):  # each mark drawn in the legend
        assert _near(strip, rgb).any(), rgb
    env.close()


def test_render_writes_the_last_frame_with_its_legend(tmp_path) -> None:
    assert main(["render", "--out", str(tmp_path), "--steps", "3"]) == 0
    png = imageio.imread(tmp_path / "episode_end.png")
    _, frames = servo_frames(seed=0, steps=3)
    assert np.array_equal(png[..., :3], with_legend(frames[-1]))
