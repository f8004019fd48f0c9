"""The coarse view of the pixel observations equals OpenCV's area resize bit for bit."""

from __future__ import annotations

import cv2
import gymnasium as gym
import numpy as np
import pytest

import ctr_oct_env  # noqa: F401  (registers the ids)
from ctr_oct_env.envs.coarse import area_resize, area_table


def opencv(image: np.ndarray, s: int) -> np.ndarray:
    return cv2.resize(image, (s, s), interpolation=cv2.INTER_AREA)


@pytest.mark.parametrize("shape", [(350, 500), (65, 113), (64, 129), (128, 200), (97, 64)])
@pytest.mark.parametrize("s", [64, 48, 32])
def test_area_resize_equals_opencv_on_speckle_and_edges(shape, s) -> None:
    rng = np.random.default_rng([shape[0], shape[1], s])
    frames = [rng.integers(0, 256, shape, dtype=np.uint8),
              rng.rayleigh(40.0, shape).clip(0, 255).astype(np.uint8),
              np.full(shape, 255, dtype=np.uint8)]  # fmt: skip
    edge = np.zeros(shape, dtype=np.uint8)
    edge[shape[0] // 3 :, shape[1] // 2 :] = 200  # sharp edges: the partial weights matter
    for frame in [*frames, edge]:
        assert np.array_equal(area_resize(frame, s), opencv(frame, s))


def test_area_resize_on_many_random_shapes() -> None:
    rng = np.random.default_rng(0)
    for _ in range(200):
        h, w, s = int(rng.integers(8, 360)), int(rng.integers(8, 520)), int(rng.integers(4, 80))
        frame = rng.integers(0, 256, (h, w), dtype=np.uint8)
        assert np.array_equal(area_resize(frame, s), opencv(frame, s)), (h, w, s)


def test_area_resize_of_a_bscan_and_the_image_observation() -> None:
    env = gym.make("CTROCT-Image-v1")
    obs, _ = env.reset(seed=4)
    frame = env.unwrapped._last.measurement.image
    assert frame.shape == (350, 500)
    assert np.array_equal(obs[0], opencv(frame, obs.shape[1]))


def test_area_table_weights_of_each_view_pixel_sum_to_one() -> None:
    for source, view in [(500, 64), (350, 64), (113, 64), (129, 64)]:
        src, dst, weight = area_table(source, view)
        assert src.min() == 0 and src.max() == source - 1
        sums = np.bincount(dst, weights=weight.astype(np.float64), minlength=view)
        np.testing.assert_allclose(sums, 1.0, atol=1e-6)
        assert not weight.flags.writeable  # cached: a caller cannot change the next one's


def test_the_volume_observation_slices_equal_opencv_along_a_rollout() -> None:
    env = gym.make("CTROCT3D-Image-v2")
    obs, _ = env.reset(seed=2)
    actions = np.random.default_rng(0).uniform(-1, 1, (6, env.action_space.shape[0]))
    for action in [None, *actions]:
        if action is not None:
            obs, *_ = env.step(action.astype(np.float32))
        stack = env.unwrapped._last.measurement.stack
        s = obs.shape[1]
        expected = [opencv(np.ascontiguousarray(k), s) for k in stack]
        assert np.array_equal(obs[: len(stack)], np.stack(expected))
