"""Robots of 2 and 4 tubes through every id: the env checks, the joints named per tube, the
native vector env equal to single envs, the servos reaching targets, clear refusals."""

from __future__ import annotations

import gymnasium as gym
import pytest
from gymnasium.utils.env_checker import check_env
from test_vector import assert_native_equals_sync

import ctr_oct_env  # noqa: F401
from ctr_oct_env import evaluation
from ctr_oct_env.baselines.servos import make_servo
from ctr_oct_env.config import ConfigError
from ctr_oct_env.kinematics import RobotConfig
from ctr_oct_env.registration import ENV3D_IDS_V1, ENV_IDS_V1

ROBOTS = {"two_tube": 2, "four_tube": 4}


@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("env_id", ENV_IDS_V1 + ENV3D_IDS_V1)
def test_every_id_runs_a_robot_of_two_or_four_tubes(env_id: str, robot: str) -> None:
    n = ROBOTS[robot]
    env = gym.make(env_id, config={"sim": {"robot": robot}})
    check_env(env.unwrapped, skip_render_check=True)
    u = env.unwrapped
    volume = env_id.startswith("CTROCT3D-")
    expected = ("alpha1", f"rho{n - 1}", f"rho{n}") if volume else (f"alpha{n}", f"rho{n - 1}{n}")
    assert u.joints.inputs == expected and env.action_space.shape == (len(expected),)
    _, info = env.reset(seed=3)
    for _ in range(5):
        *_, info = env.step(env.action_space.sample())
    assert info["q"].shape == (2 * n,)


def test_presets_of_two_and_four_tubes_load() -> None:
    assert [RobotConfig.from_any(name).n_tubes for name in ROBOTS] == list(ROBOTS.values())
    assert RobotConfig.from_any("two_tube").tubes == RobotConfig().tubes[1:]  # Table I's 2, 3
    assert RobotConfig.from_any("four_tube").tubes[:3] == RobotConfig().tubes


def test_a_four_tube_native_vector_env_equals_single_envs() -> None:
    assert_native_equals_sync("CTROCT-Coords-v1", {"sim": {"robot": "four_tube"}}, 4, 110,
                              seed=3, action_seed=1)  # fmt: skip


@pytest.mark.parametrize("robot", ROBOTS)
def test_the_servos_reach_targets_on_two_and_four_tubes(robot: str) -> None:
    for env_id, servo in (("CTROCT-Coords-v1", "servo-tuned"), ("CTROCT3D-Coords-v1", "servo3d")):
        env = gym.make(env_id, config={"sim": {"robot": robot}})
        outcomes = evaluation.run_seeds(env, make_servo(servo, env), range(500_000, 500_004), servo)
        assert sum(o.record is not None and o.record.success for o in outcomes) >= 3, robot


def test_a_joint_the_robot_lacks_or_a_plane_set_of_another_count_is_refused() -> None:
    with pytest.raises(ConfigError, match=r"paper's inputs \['alpha2', 'rho12'\] \(on this "
                       "2-tube robot\\), got \\['alpha3', 'rho23'\\]"):  # fmt: skip
        gym.make("CTROCT-Coords-v1", config={"sim": {"robot": "two_tube"},
                                             "joints": {"inputs": ["alpha3", "rho23"]}})
    with pytest.raises(ValueError, match=r"inputs \['alpha4'\] move tubes this 3-tube robot"):
        gym.make("CTROCT3D-Coords-v1", config={"joints": {"inputs": ["alpha4", "rho2", "rho3"]}})


@pytest.mark.parametrize("robot", ROBOTS)
def test_domain_randomization_draws_robots_of_two_and_four_tubes(robot: str) -> None:
    from ctr_oct_env.envs import EnvConfig

    ranges = EnvConfig.from_any("randomized").randomization.model_dump()
    env = gym.make("CTROCT-Coords-v1", config={"sim": {"robot": robot}, "randomization": ranges})
    curvatures = set()
    for seed in range(4):
        env.reset(seed=seed)
        curvatures.add(tuple(env.unwrapped.sim.robot.curvatures_per_m))
        env.step(env.action_space.sample())
    assert len(curvatures) == 4 and all(len(c) == ROBOTS[robot] for c in curvatures)
