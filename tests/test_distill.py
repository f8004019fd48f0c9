"""DAgger of the pixel agents: the teacher sees what the Coords id sees; the student learns."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import ctr_oct_env  # noqa: F401
from ctr_oct_env.agents.distill import collect, distill, fit_actor, teacher_observation


@pytest.mark.parametrize(("image_id", "coords_id"), [("CTROCT3D-Image-v0", "CTROCT3D-Coords-v0"),
                                                     ("CTROCT-Image-v1", "CTROCT-Coords-v1")])
def test_the_teacher_observes_what_the_coords_id_observes_at_the_same_state(
        image_id: str, coords_id: str) -> None:  # fmt: skip
    image, coords = gym.make(image_id), gym.make(coords_id)
    _, info = image.reset(seed=7)
    obs_c, _ = coords.reset(seed=7)
    rng = np.random.default_rng(0)
    k = image.action_space.shape[0]
    for _ in range(5):
        assert np.array_equal(teacher_observation(image, info), obs_c)
        a = rng.uniform(-1, 1, k).astype(np.float32)
        _, _, term, trunc, info = image.step(a)
        obs_c, *_ = coords.step(a)
        if term or trunc:
            break


class Scripted:
    """A teacher whose action is a fixed linear map of its observation (clipped)."""

    def predict(self, obs, episode_start=None, deterministic=True):
        return np.clip(-np.asarray(obs)[6:9], -1, 1).astype(np.float32), None


class Remembering(Scripted):
    """A teacher with memory: it records each episode start and each executed action."""

    def __init__(self) -> None:
        self.starts: list[bool] = []
        self.executed_actions: list[np.ndarray] = []

    def predict(self, obs, episode_start=None, deterministic=True):
        self.starts.append(bool(episode_start[0]))
        return super().predict(obs)

    def executed(self, action) -> None:
        self.executed_actions.append(np.asarray(action))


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
    with pytest.raises(ValueError, match="rounds, samples, epochs and window must be >= 1, got 0"):
        distill(model, env, Scripted(), rounds=0)


def test_a_windowed_fit_sees_the_latest_rounds_on_training_seeds_only(monkeypatch) -> None:
    from ctr_oct_env.agents import distill as dagger

    model, env = _student()
    seeds, fitted = [], []
    real_collect = dagger.collect

    def spy_collect(env, teacher, student, samples, seed):
        seeds.append(seed)
        return real_collect(env, teacher, student, samples, seed)

    monkeypatch.setattr(dagger, "collect", spy_collect)
    monkeypatch.setattr(dagger, "fit_actor", lambda m, obs, *a: fitted.append(len(obs)) or 0.0)
    dagger.distill(model, env, Scripted(), rounds=4, samples=8, epochs=1, seed=3, window=2)
    assert fitted == [8, 16, 16, 16] and seeds == [3, 12_503, 25_003, 37_503]
    fitted.clear()
    dagger.distill(model, env, Scripted(), rounds=3, samples=8, epochs=1)
    assert fitted == [8, 16, 24]  # no window: DAgger's aggregate
    monkeypatch.setattr(dagger, "collect", lambda *a: (*real_collect(*a)[:2], {"episodes": 30.0}))
    with pytest.raises(ValueError, match="seeds 0-29: beyond its stride 25"):
        dagger.distill(model, env, Scripted(), rounds=2_000, samples=4, epochs=1)


def test_a_teacher_with_memory_hears_of_starts_and_of_the_moves_the_student_made() -> None:
    model, env = _student()
    teacher = Remembering()
    _, _, stats = collect(env, teacher, None, 12, seed=0)  # the teacher drives: nothing to hear
    assert teacher.executed_actions == [] and teacher.starts[0]
    assert sum(teacher.starts) == stats["episodes"]
    teacher = Remembering()
    obs, labels, _ = collect(env, teacher, model, 12, seed=0)
    students = np.stack([model.predict(o, deterministic=True)[0] for o in obs])
    assert np.allclose(np.stack(teacher.executed_actions), students)
    assert not np.allclose(students, labels)


def test_the_finisher_fits_its_jacobian_to_the_moves_executed_not_to_its_own() -> None:
    from ctr_oct_env.agents.finish import JacobianFinish

    class Agent:
        def predict(self, obs, deterministic=True):
            return np.array([[0.5, 0.5]], np.float32), None

    env = gym.make("CTROCT-Coords-v1")
    finish = JacobianFinish(Agent(), env, {})
    obs = np.zeros(9, np.float32)
    finish.predict(obs, episode_start=np.array([True]))
    finish.executed(np.array([1.0, 0.0]))
    obs[4] = 0.01  # the tracked error moved along x only
    finish.predict(obs, episode_start=np.array([False]))
    (a, de), = finish._row(0)["moves"]
    assert np.array_equal(a, [1.0, 0.0]) and de[0] > 0 and de[1] == 0


def test_the_plane_pixel_recipe_distills_from_the_finisher_at_its_own_tolerance(tmp_path,
                                                                               monkeypatch):
    """configs/agents/sac_image.yaml: DAgger from the shipped finisher, built on the run's env
    config, so that the teacher finishes at the run's ξ (10 µm), under randomization."""
    import json
    from dataclasses import replace

    from ctr_oct_env.agents import finish as finish_module
    from ctr_oct_env.agents.config import load_config
    from ctr_oct_env.agents.train import train

    cfg = load_config("sac", "CTROCT-Image-v1")
    assert cfg.distill["teacher"] == "finish" and cfg.n_timesteps == 0
    seen = []
    real_init = finish_module.JacobianFinish.__init__

    def spy(self, agent, env, settings):
        real_init(self, agent, env, settings)
        seen.append((self.tolerance_um, env.unwrapped.config.randomization.enabled))

    monkeypatch.setattr(finish_module.JacobianFinish, "__init__", spy)
    cfg = replace(cfg, distill={**cfg.distill, "rounds": 2, "samples": 8, "epochs": 1})
    train(cfg, tmp_path, progress_bar=False)
    assert seen == [(10.0, True)]
    rounds = json.loads((tmp_path / "meta.json").read_text())["distill"]["rounds"]
    assert [r["driver"] for r in rounds] == ["teacher", "student"]


def test_the_windowed_recipe_differs_from_the_shipped_pixel_recipe_in_its_schedule_only(
        ) -> None:
    """configs/agents/sac_image_window.yaml (the pixels benchmark's): sac_image.yaml with ten
    rounds fitted over the latest five, so that a comparison of the two measures the DAgger
    schedule alone."""
    from ctr_oct_env.agents.config import load_config

    root = Path(__file__).resolve().parents[1] / "configs" / "agents"
    shipped = load_config("sac", "CTROCT-Image-v1").to_dict()
    candidate = load_config("sac", "CTROCT-Image-v1", root / "sac_image_window.yaml").to_dict()
    assert candidate.pop("distill") == {**shipped.pop("distill"), "rounds": 10, "window": 5}
    assert candidate == shipped
