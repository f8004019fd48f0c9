"""The Jacobian finisher (ctr_oct_env.agents.finish): an agent approaches, the Jacobian of its own
moves finishes, from the observations alone."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import ctr_oct_env  # noqa: F401
from ctr_oct_env.agents.finish import (
    FINISH_DEFAULTS,
    REACH,
    STANDOFF,
    JacobianFinish,
    finish_settings,
)

ENV = "CTROCT-Coords-v1"


class Fixed:
    """An agent that always gives the same action."""

    def __init__(self, action: tuple[float, float]) -> None:
        self.action = np.array(action, np.float32)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.tile(self.action, (len(obs), 1)), None


def _obs(error_um: np.ndarray, half_um: np.ndarray, tolerance_feature: float | None = None
         ) -> np.ndarray:
    obs = np.zeros(9 if tolerance_feature is None else 10, np.float32)
    obs[4:6] = error_um / half_um
    if tolerance_feature is not None:
        obs[9] = tolerance_feature
    return obs


def test_near_the_target_it_takes_the_newton_step_of_the_agents_moves() -> None:
    """On a linear plant e' = e + J a the finisher, after two independent agent moves, lands on
    the target in one step (gain 1); far from it the agent acts."""
    env = gym.make(ENV)
    agents = [Fixed((0.3, -0.2)), Fixed((-0.1, 0.4))]
    jac = np.array([[40.0, 5.0], [-8.0, 30.0]])  # µm per unit action
    finisher = JacobianFinish(agents[0], env, {"threshold_um": 60.0})
    half = finisher.half_um
    e = np.array([20.0, -10.0])
    a0, _ = finisher.predict(_obs(e, half)[None], episode_start=np.array([True]))
    assert np.allclose(a0, agents[0].action)  # no moves known yet: the agent's
    e = e + jac @ a0[0]
    finisher.agent = agents[1]
    a1, _ = finisher.predict(_obs(e, half)[None], episode_start=np.array([False]))
    assert np.allclose(a1, agents[1].action)  # one move: Ĵ is not determined yet
    e = e + jac @ a1[0]
    a2, _ = finisher.predict(_obs(e, half)[None], episode_start=np.array([False]))
    e = e + jac @ a2[0]
    assert np.linalg.norm(e) < 1e-3  # the agent's two moves determined Ĵ: one exact step
    far = JacobianFinish(agents[0], env, {"threshold_um": 1.0})
    for start in (True, False, False, False):
        a, _ = far.predict(_obs(np.array([35.0, -20.0]), half)[None],
                           episode_start=np.array([start]))  # fmt: skip
        assert np.allclose(a, agents[0].action)  # never within 1 µm: the agent throughout


@pytest.mark.parametrize("told", [False, True], ids=["task's xi", "observed xi"])
def test_a_move_that_would_land_from_afar_stops_short_then_finishes_from_close_by(told) -> None:
    """On a linear plant, an agent's move that would end within STANDOFF·ξ of the target from
    afar is replaced by one ending STANDOFF·ξ short of it along the error; from there (within
    REACH·ξ) the finisher lands on the target. ξ is the task's, or the observed one."""
    env = gym.make(ENV, config={"task": {"tolerance_um": 30 if told else 10}})
    jac = np.array([[400.0, 50.0], [-80.0, 300.0]])  # µm per unit action
    finisher = JacobianFinish(Fixed((0.3, -0.2)), env, {"threshold_um": 60.0})
    feature = 0.0 if told else None  # log10(ξ / 10 µm): ξ = 10 µm
    half, xi = finisher.half_um, 10.0
    e = np.array([100.0, 30.0])
    for k, action in enumerate([(0.3, -0.2), (-0.1, 0.4)]):  # two moves: Ĵ is known
        finisher.agent = Fixed(action)
        a, _ = finisher.predict(_obs(e, half, feature), episode_start=np.array(k == 0))
        assert np.allclose(a, action)
        e = e + jac @ a
    assert np.linalg.norm(e) > REACH * xi
    finisher.agent = Fixed(tuple(np.linalg.solve(jac, np.array([3.0, 0.0]) - e)))  # lands at 3 µm
    a, _ = finisher.predict(_obs(e, half, feature), episode_start=np.array(False))
    direction = e / np.linalg.norm(e)
    e = e + jac @ a
    assert np.allclose(e, STANDOFF * xi * direction, atol=1e-3)  # short of it, along the error
    a, _ = finisher.predict(_obs(e, half, feature), episode_start=np.array(False))
    assert np.linalg.norm(e + jac @ a) < 1e-3  # within threshold_um and REACH·ξ: on the target


def test_rows_keep_their_own_moves_and_a_new_episode_forgets_them() -> None:
    env = gym.make(ENV)
    finisher = JacobianFinish(Fixed((0.3, -0.2)), env, {})
    half = finisher.half_um
    e = np.array([[30.0, 10.0], [-30.0, 5.0]])
    for start in (True, False, False):
        finisher.predict(np.stack([_obs(r, half) for r in e]), episode_start=np.array([start] * 2))
        e = e + np.array([[5.0, 1.0], [2.0, -3.0]])
    assert len(finisher._rows) == 2 and all(len(r["moves"]) == 2 for r in finisher._rows)
    finisher.predict(np.stack([_obs(r, half) for r in e]), episode_start=np.array([True, False]))
    assert [len(r["moves"]) for r in finisher._rows] == [0, 3]


@pytest.mark.parametrize(("block", "message"), [
    ({"threshold": 5}, "unknown key(s) ['threshold']"),
    ({"gain": 3.0}, "finish.gain 3.0: a number in (0, 2]"),
    ({"window": 1}, "finish.window 1"),
    ("yes", "finish must be a mapping"),
])  # fmt: skip
def test_a_bad_finish_block_is_refused_naming_it(block, message) -> None:
    with pytest.raises(ValueError) as err:
        finish_settings(block)
    assert message in str(err.value)
    assert finish_settings(True) == FINISH_DEFAULTS


def test_a_finish_config_trains_as_ppo_and_the_harness_evaluates_it_finished(tmp_path) -> None:
    from ctr_oct_env.agents.config import load_config
    from ctr_oct_env.agents.loading import build_policy, resolve_policy
    from ctr_oct_env.agents.train import train
    from ctr_oct_env.evaluation import run_episode
    from ctr_oct_env.presets import __path__ as presets

    config = f"{presets[0]}/agents/ppo_coords_finish.yaml"
    cfg = load_config("ppo", ENV, config, n_timesteps=128, n_envs=2)
    plain = load_config("ppo", ENV, None, n_timesteps=128, n_envs=2)
    assert cfg.finish == FINISH_DEFAULTS and {**cfg.to_dict(), "finish": None} == plain.to_dict()
    cfg.eval_freq, cfg.eval_episodes, cfg.checkpoint_freq, cfg.vec_env = 128, 1, 128, "dummy"
    cfg.hyperparameters.update(n_steps=64, batch_size=64)
    out = train(cfg, tmp_path / "run", progress_bar=False)
    env = gym.make(ENV)
    policy = build_policy(resolve_policy(str(out)), env)
    assert isinstance(policy, JacobianFinish)
    assert run_episode(env, policy, 2_000_000).steps >= 1
    image = tmp_path / "image.yaml"
    image.write_text(Path(config).read_text().replace("CTROCT-Coords-v1:", "CTROCT-Image-v1:"))
    with pytest.raises(ValueError, match="the finisher acts on a CTROCT-Coords agent"):
        load_config("ppo", "CTROCT-Image-v1", image)


def test_any_shipped_coords_agent_runs_finished_by_name() -> None:
    from ctr_oct_env.agents.loading import build_policy, resolve_policy
    from ctr_oct_env.evaluation import run_episode

    spec = resolve_policy("ppo+finish")
    assert spec.name == "ppo+finish" and spec.meta["config"]["finish"] == FINISH_DEFAULTS
    assert resolve_policy("ppo").meta["config"].get("finish") is None  # the shipped one untouched
    env = gym.make(ENV)
    policy = build_policy(spec, env)
    assert isinstance(policy, JacobianFinish)
    assert run_episode(env, policy, 2_000_000).steps >= 1
    for other in ("servo-tuned+finish", "pixel+finish"):
        with pytest.raises(ValueError, match="the finisher acts on a CTROCT-Coords agent"):
            resolve_policy(other)
