"""DAgger of the 3-D pixel agent: the teacher sees what the Coords id sees; the student learns."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import ctr_oct_env  # noqa: F401
from ctr_oct_env.agents.distill import collect, distill, fit_actor, teacher_observation


def test_the_teacher_observes_what_the_coords_id_observes_at_the_same_state() -> None:
    image, coords = gym.make("CTROCT3D-Image-v0"), gym.make("CTROCT3D-Coords-v0")
    _, info = image.reset(seed=7)
    obs_c, _ = coords.reset(seed=7)
    rng = np.random.default_rng(0)
    for _ in range(5):
        assert np.array_equal(teacher_observation(image, info), obs_c)
        a = rng.uniform(-1, 1, 3).astype(np.float32)
        _, _, term, trunc, info = image.step(a)
        obs_c, *_ = coords.step(a)
        if term or trunc:
            break


class Scripted:
    """A teacher whose action is a fixed linear map of its observation (clipped)."""

    def predict(self, obs, deterministic=True):
        return np.clip(-np.asarray(obs)[6:9], -1, 1).astype(np.float32), None


def _student():
    from stable_baselines3 import SAC

    env = gym.make("CTROCT3D-Image-v0")
    return SAC("CnnPolicy", env, buffer_size=16, seed=0,
               policy_kwargs={"net_arch": [32], "normalize_images": True}), env


def test_fitting_moves_the_students_actions_to_the_teachers() -> None:
    import torch

    model, env = _student()
    obs, actions, stats = collect(env, Scripted(), None, 48, seed=0)
    assert obs.shape == (48, *env.observation_space.shape) and actions.shape == (48, 3)
    assert stats["episodes"] >= 1

    def mse() -> float:
        with torch.no_grad():
            pred = model.actor(torch.as_tensor(obs).float(), deterministic=True).numpy()
        return float(np.mean((pred - actions) ** 2))

    before = mse()
    fit_actor(model, obs, actions, epochs=30, lr=3e-3, batch_size=16, seed=0)
    assert mse() < 0.5 * before


def test_distill_runs_its_rounds_and_refuses_bad_settings() -> None:
    model, env = _student()
    log = distill(model, env, Scripted(), rounds=2, samples=16, epochs=1, seed=3)
    assert [r["driver"] for r in log["rounds"]] == ["teacher", "student"]
    assert log["samples"] == 32
    with pytest.raises(ValueError, match="rounds, samples and epochs must be >= 1, got 0"):
        distill(model, env, Scripted(), rounds=0)
