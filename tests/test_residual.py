"""The residual agent: the servo's command plus a learned correction, held off while it probes."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import ctr_oct_env  # noqa: F401
from ctr_oct_env.agents.residual import (
    ResidualPolicy,
    augmented_space,
    residual_settings,
    residual_vec_env,
)
from ctr_oct_env.baselines.servos import make_servo
from ctr_oct_env.seeds import VALIDATION_SEED

ENV = "CTROCT-Coords-v1"
CONFIG = Path(__file__).resolve().parents[1] / "configs" / "agents" / "residual_ppo_coords.yaml"


class Constant:
    """An agent that always outputs ``value`` (and records what it observed)."""

    def __init__(self, value: float) -> None:
        self.value, self.seen = value, []

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        self.seen.append(np.array(obs))
        return np.full((len(obs), 2), self.value, np.float32), None


def episode(policy, seed: int) -> tuple[list[np.ndarray], dict]:
    env = gym.make(ENV)
    obs, info = env.reset(seed=seed)
    actions, done, first = [], False, True
    while not done:
        action, _ = policy.predict(obs, episode_start=np.array([first]))
        actions.append(action)
        obs, _, terminated, truncated, info = env.step(action)
        done, first = terminated or truncated, False
    return actions, info


def test_a_zero_correction_is_the_servo_itself() -> None:
    env = gym.make(ENV)
    settings = residual_settings({})
    for seed in (VALIDATION_SEED, VALIDATION_SEED + 1):
        servo_actions, servo_info = episode(make_servo(settings["servo"], env), seed)
        residual_actions, info = episode(ResidualPolicy(Constant(0.0), env, settings), seed)
        np.testing.assert_array_equal(np.array(residual_actions), np.array(servo_actions))
        assert info["error_um"] == servo_info["error_um"]


def test_the_correction_is_held_off_while_the_servo_probes_and_added_after() -> None:
    env = gym.make(ENV)
    settings = residual_settings({"scale": 0.25})
    agent = Constant(1.0)
    actions, _ = episode(ResidualPolicy(agent, env, settings), VALIDATION_SEED)
    probing = [bool(o[0, -1]) for o in agent.seen]
    assert probing[0] and not all(probing)  # the episode starts probing and leaves it
    for k, flag in enumerate(probing):
        command = agent.seen[k][0, 9:11]  # what the servo commanded at step k
        expected = command if flag else np.clip(command + 0.25, -1, 1)
        np.testing.assert_allclose(actions[k], expected, atol=1e-7)


def test_the_training_env_observes_the_command_and_the_flag() -> None:
    from stable_baselines3.common.vec_env import DummyVecEnv

    settings = residual_settings({})
    env = gym.make(ENV)
    venv = residual_vec_env(DummyVecEnv([lambda: gym.make(ENV)] * 2), env, settings)
    assert venv.observation_space == augmented_space(env.observation_space, 2)
    venv.seed(VALIDATION_SEED)
    obs = venv.reset()
    assert obs.shape == (2, 12) and np.all(obs[:, -1] == 1.0)  # both start probing
    ended = None
    for _ in range(120):
        obs, _, dones, infos = venv.step(np.zeros((2, 2), np.float32))
        assert obs.shape == (2, 12)
        if dones.any():
            ended = infos[int(np.flatnonzero(dones)[0])]
            break
    assert ended is not None and ended["terminal_observation"].shape == (12,)
    assert venv.observation_space.contains(ended["terminal_observation"].astype(np.float32))


@pytest.mark.parametrize(
    ("block", "message"),
    [
        ({"servo": "banana"}, "residual.servo 'banana'"),
        ({"scale": 0}, "residual.scale 0"),
        ({"scale": "big"}, "residual.scale 'big'"),
        ({"gain": 1.0}, "unknown key(s) ['gain']"),
    ],
)
def test_a_bad_residual_block_is_refused_naming_it(block: dict, message: str) -> None:
    with pytest.raises(ValueError, match=None) as err:
        residual_settings(block)
    assert message in str(err.value)


def test_a_residual_config_trains_and_the_harness_runs_it_as_the_servo_plus_the_agent(
    tmp_path,
) -> None:
    from ctr_oct_env.agents.config import load_config
    from ctr_oct_env.agents.loading import build_policy, resolve_policy
    from ctr_oct_env.agents.residual import ResidualPolicy
    from ctr_oct_env.agents.train import train
    from ctr_oct_env.evaluation import run_episode

    cfg = load_config("ppo", ENV, CONFIG, n_timesteps=128, n_envs=2)
    assert cfg.residual == {"servo": "servo-tuned", "scale": 0.5}
    assert cfg.env_kwargs["config"]["task"]["tolerance_um"] == 10  # trained at the paper's ξ
    cfg.eval_freq, cfg.eval_episodes, cfg.checkpoint_freq, cfg.vec_env = 128, 1, 128, "dummy"
    cfg.hyperparameters.update(n_steps=64, batch_size=64)
    out = train(cfg, tmp_path / "run", progress_bar=False)
    spec = resolve_policy(str(out))
    env = gym.make(spec.env_id, config={"task": {"tolerance_um": 10}})
    policy = build_policy(spec, env)
    assert isinstance(policy, ResidualPolicy) and policy.core.servo.config.tolerance_um == 10
    record = run_episode(env, policy, VALIDATION_SEED)
    assert record.steps >= 1


def test_a_residual_block_needs_the_coords_id(tmp_path) -> None:
    from ctr_oct_env.agents.config import load_config

    image = tmp_path / "image.yaml"
    image.write_text(CONFIG.read_text().replace("CTROCT-Coords-v1:", "CTROCT-Image-v1:"))
    with pytest.raises(ValueError, match="residual agent acts on the servo of CTROCT-Coords"):
        load_config("ppo", "CTROCT-Image-v1", image)
