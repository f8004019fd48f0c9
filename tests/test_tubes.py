"""Tube set and robot configuration: Table I preset, validation, joint limits, 2-DOF map."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from ctr_oct_env.config import ConfigError
from ctr_oct_env.joints import paper_joint_set
from ctr_oct_env.kinematics import JointLimitError, KinematicsError, RobotConfig, Tube

ROOT = Path(__file__).resolve().parents[1]


def test_yaml_preset_equals_code_default() -> None:
    assert RobotConfig.from_yaml(ROOT / "configs" / "robot_baran2017.yaml") == RobotConfig()


def test_table_i_values_and_derived_stiffness() -> None:
    robot = RobotConfig()
    np.testing.assert_allclose(robot.curvatures_per_m, [4.91, 7.2, 9.76])
    np.testing.assert_allclose([t.curved_length_m for t in robot.tubes], [0.12, 0.155, 0.2])
    np.testing.assert_allclose(robot.straight_lengths_m, [0.0, 0.2, 0.4])
    t3 = robot.tubes[2]
    i3 = math.pi * (1.32e-3**4 - 0.96e-3**4) / 64.0
    assert t3.second_moment_m4 == pytest.approx(i3, rel=1e-12)
    assert t3.polar_moment_m4 == pytest.approx(2 * i3, rel=1e-12)
    assert t3.shear_modulus_pa == pytest.approx(60e9 / 2.66, rel=1e-12)
    assert t3.bending_stiffness_nm2 == pytest.approx(60e9 * i3, rel=1e-12)
    # home: tube 1 exposed 20 mm, each next tube 15 mm further
    np.testing.assert_allclose(robot.base_home_m, [-0.100, -0.320, -0.550], atol=1e-15)
    np.testing.assert_array_equal(robot.q_home, np.zeros(6))


def _tube(**over: float) -> dict:
    base = dict(
        curvature_per_m=5.0,
        curved_length_m=0.1,
        straight_length_m=0.1,
        outer_diameter_m=1e-3,
        wall_thickness_m=1e-4,
    )
    base.update(over)
    return base


@pytest.mark.parametrize(
    ("over", "field"),
    [
        ({"curved_length_m": 0.0}, "curved_length_m"),
        ({"straight_length_m": -0.01}, "straight_length_m"),
        ({"outer_diameter_m": -1e-3}, "outer_diameter_m"),
        ({"wall_thickness_m": 0.0}, "wall_thickness_m"),
        ({"wall_thickness_m": 5e-4}, "wall_thickness_m"),
        ({"youngs_modulus_pa": 5e8}, "youngs_modulus_pa"),
        ({"youngs_modulus_pa": 2e12}, "youngs_modulus_pa"),
        ({"poisson_ratio": 0.5}, "poisson_ratio"),
        ({"poisson_ratio": 0.0}, "poisson_ratio"),
    ],
)
def test_tube_validation_names_the_field(over: dict, field: str) -> None:
    with pytest.raises(ConfigError, match=field):
        Tube(**_tube(**over))


def test_robot_validation_names_the_field() -> None:
    good = RobotConfig().model_dump()
    too_big = dict(good)
    too_big["tubes"] = [dict(t) for t in good["tubes"]]
    too_big["tubes"][1]["outer_diameter_m"] = 2.7e-3  # tube 1 inner diameter is 2.668 mm
    with pytest.raises(ConfigError, match=r"tubes\.1\.outer_diameter_m"):
        RobotConfig(**too_big)
    with pytest.raises(ConfigError, match="home_tip_s_m"):
        RobotConfig(home_tip_s_m=(0.02, 0.01, 0.05))  # tube 2's tip behind tube 1's
    with pytest.raises(ConfigError, match="home_tip_s_m"):
        RobotConfig(home_tip_s_m=(0.02, 0.035))
    with pytest.raises(ConfigError, match="stage_travel_m"):
        RobotConfig(stage_travel_m=0.0)
    with pytest.raises(ConfigError, match="unknown_key"):
        RobotConfig(unknown_key=1.0)


def test_task_map_round_trip_and_range() -> None:
    robot = RobotConfig()
    task = paper_joint_set(robot)
    q = task.q([0.3, 0.004])
    np.testing.assert_array_equal(q, [0.0, 0.0, 0.0, 0.004, 0.3, 0.004])
    np.testing.assert_array_equal(task.u(q), [0.3, 0.004])
    lo, hi = robot.task_rho_limits_m()
    assert lo == pytest.approx(-0.015, abs=1e-12)  # tube 2's tip meets tube 1's
    assert hi == pytest.approx(0.0275, abs=1e-12)  # stage travel
    robot.check_q(task.q([100.0, hi]))  # angles are unlimited
    with pytest.raises(JointLimitError, match="tip1 ≤ tip2"):
        robot.check_q(task.q([0.0, lo - 1e-6]))


@pytest.mark.parametrize("preset", ["baran2017", "two_tube", "four_tube"])
def test_the_deprecated_task_map_warns_and_is_the_joint_sets(preset: str) -> None:
    robot = RobotConfig.from_any(preset)
    task, q = paper_joint_set(robot), np.arange(1.0, 2 * robot.n_tubes + 1)
    assert paper_joint_set(robot.n_tubes).inputs == task.inputs
    with pytest.warns(DeprecationWarning, match=r"paper_joint_set\(robot\)\.q\("):
        old = robot.q_from_task(0.3, 0.004)
    with pytest.warns(DeprecationWarning, match=r"paper_joint_set\(robot\)\.u\(q\)"):
        back = robot.task_from_q(q)
    assert old.tobytes() == task.q([0.3, 0.004]).tobytes()
    assert back.tobytes() == task.u(q).tobytes() == np.array([q[-2], q[-1]]).tobytes()
    assert old[-3] == old[-1] == 0.004 and old[-2] == 0.3 and not old[:-3].any()


@pytest.mark.parametrize(
    ("q", "match"),
    [
        ([0, 0, 0, 0, np.nan, 0], "non-finite"),
        ([0, 0, np.inf, 0, 0, 0], "non-finite"),
        ([0, 0, 0, 0, 0], "shape"),
        ([0, 0, 0, 0, 0, 0.03], "ρ3 ≤ 27.5 mm"),
        ([0, -0.03, 0, 0, 0, 0], "ρ1 ≥ -27.5 mm"),
        ([0, 0, 0, 0, 0, -0.02], "tip2 ≤ tip3"),
        ([0, 0.0, 0, 0.025, 0, 0.0], "tip2 ≤ tip3"),
    ],
)
def test_check_q_rejects_with_the_limit_named(q: list, match: str) -> None:
    with pytest.raises(JointLimitError, match=match) as info:
        RobotConfig().check_q(np.array(q, dtype=float))
    assert isinstance(info.value, KinematicsError)
    assert isinstance(info.value, ValueError)
    assert info.value.reason == "joint_limits"


def test_clip_to_limits_nearest_and_along_the_move() -> None:
    robot = RobotConfig()
    q, lim = robot.clip_to_limits(np.array([0.1, 0.0, 0.0, 0.0, 0.2, 0.04]))
    # nearest point: only ρ3 beyond travel → clipped to 27.5 mm, nothing else touched
    np.testing.assert_allclose(q, [0.1, 0.0, 0.0, 0.0, 0.2, 0.0275], atol=1e-15)
    np.testing.assert_array_equal(lim, [False, False, False, False, False, True])
    assert robot.is_within_limits(q)
    # along the move from home: ρ2 = ρ3 = −30 mm stops together at −15 mm, ρ1 stays
    task = paper_joint_set(robot)
    target = task.q([0.5, -0.03])
    q2, lim2 = robot.clip_to_limits(target, q_from=robot.q_home)
    np.testing.assert_allclose(q2, task.q([0.5, -0.015]), atol=1e-14)
    np.testing.assert_array_equal(lim2, [False, False, False, True, False, True])
    # the unconstrained nearest point instead moves ρ1 too, and is feasible
    q3, _ = robot.clip_to_limits(target)
    assert robot.is_within_limits(q3)
    assert np.linalg.norm(q3 - target) <= np.linalg.norm(q2 - target) + 1e-15
    with pytest.raises(JointLimitError):
        robot.clip_to_limits(np.full(6, np.nan))
