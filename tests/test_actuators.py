"""OWIS stage model: resolution, drive error, play, scatter, limits and a closed loop below the
16 µm accuracy, each effect with its switch, with reproducible randomness."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from ctr_oct_env.actuators import ActuatorConfig, Actuators, drive_error
from ctr_oct_env.config import ConfigError
from ctr_oct_env.joints import paper_joint_set
from ctr_oct_env.kinematics import JointLimitError, RobotConfig

ROBOT = RobotConfig()
task_q = paper_joint_set(ROBOT).q  # joints (6,) of the paper's inputs [α3 rad, ρ m]
ROOT = Path(__file__).resolve().parents[1]
ALL_OFF = dict(
    quantization=False, lead_error=False, backlash=False, hysteresis=False, velocity_limit=False,
    repeatability=False,
)  # fmt: skip
RES_M, RES_RAD = 0.5e-6, math.radians(0.002)  # 1 mm / 2000 microsteps; 360° / (90 × 2000)


def _act(**over: object) -> Actuators:
    return Actuators(ActuatorConfig(**{**ALL_OFF, **over}), ROBOT)


def _error_curve(act: Actuators, rho: np.ndarray) -> np.ndarray:
    """Actual minus commanded ρ3 (m) on one slow forward sweep over ``rho`` (m)."""
    out = []
    for r in rho:
        out.append(act.command(task_q([0.0, r])).q_actual[5] - r)
    return np.array(out)


def test_yaml_preset_equals_default_and_resolution() -> None:
    cfg = ActuatorConfig.from_yaml(ROOT / "configs" / "actuators_owis.yaml")
    assert cfg == ActuatorConfig()
    assert cfg.linear_resolution_m == pytest.approx(RES_M, rel=1e-12)
    assert cfg.rotary_resolution_rad == pytest.approx(RES_RAD, rel=1e-12)
    assert cfg.rotary_repeatability_rad == pytest.approx(math.radians(0.02), rel=1e-15)


def test_bad_config_values_are_named() -> None:
    with pytest.raises(ConfigError, match="microsteps"):
        ActuatorConfig(microsteps=0)
    with pytest.raises(ConfigError, match="linear_pitch_error"):
        ActuatorConfig(linear_pitch_error=0.01)  # 1 %: no spindle is that far off
    with pytest.raises(ConfigError, match="spindle_pitch_m"):
        ActuatorConfig(spindle_pitch_m=-1e-3)


def test_all_effects_off_is_identity() -> None:
    act = _act()
    q = task_q([2.345678, 0.0123456])
    res = act.command(q, np.random.default_rng(0))
    np.testing.assert_array_equal(res.q_commanded, q)
    np.testing.assert_array_equal(res.q_actual, q)
    assert not res.limited.any()


def test_resolution_is_the_microstep_and_switch() -> None:
    q = task_q([0.0101, 0.00100712])
    res = _act(quantization=True).command(q)
    assert res.q_actual[4] == pytest.approx(round(0.0101 / RES_RAD) * RES_RAD, abs=1e-15)
    assert res.q_actual[5] == pytest.approx(2014 * RES_M, abs=1e-15)  # 1.00712 mm → 1.0070 mm
    assert abs(res.q_actual[5] - q[5]) <= 0.5 * RES_M
    np.testing.assert_array_equal(res.q_commanded, q)  # quantization is after the command
    act = _act(quantization=True)  # a 1 µm move is resolved (the old model stepped 16 µm)
    a = act.command(task_q([0.0, 5e-6])).q_actual[5]
    b = act.command(task_q([0.0, 6e-6])).q_actual[5]
    assert b - a == pytest.approx(1e-6, abs=1e-15)


def test_drive_error_is_repeatable_within_the_paper_accuracy() -> None:
    cfg = ActuatorConfig()
    half = 0.5 * ROBOT.stage_travel_m
    x = np.linspace(-half, half, 55001)  # 1 µm spacing over the 55 mm travel
    err = drive_error(cfg, ROBOT, 5, x)
    assert np.ptp(err) < 16e-6  # paper: positioning accuracy < 16 µm over the travel
    assert np.ptp(err) > 8e-6  # and it is an error the loop has to correct
    assert drive_error(cfg, ROBOT, 5, np.zeros(1))[0] == 0.0  # referenced at home
    # periodic per spindle turn: one turn later the error differs only by the smooth part
    turn = np.linspace(0.0, 1e-3, 101)
    d = drive_error(cfg, ROBOT, 5, turn + 1e-3) - drive_error(cfg, ROBOT, 5, turn)
    assert np.ptp(d) < 0.1 * cfg.linear_periodic_error_m
    # the stage does what the curve says, and the same again on a second pass (repeatable)
    act = _act(lead_error=True, quantization=True)
    rho = np.linspace(-0.012, 0.02, 321)  # the reach of ρ2 = ρ3 in these joint limits
    act.reset(task_q([0.0, rho[0]]))
    first = _error_curve(act, rho)
    np.testing.assert_allclose(first, drive_error(act.config, ROBOT, 5, rho), atol=1e-15)
    act.reset(task_q([0.0, rho[0]]))
    np.testing.assert_array_equal(_error_curve(act, rho), first)
    off = _act(lead_error=False).command(task_q([0.0, 0.01234]))
    assert off.q_actual[5] == 0.01234


def test_rotary_drive_error_is_eccentricity_plus_worm_turn() -> None:
    act = _act(lead_error=True)
    cfg = act.config
    for alpha in (math.pi / 2, 1.0, -2.5):
        got = act.command(task_q([alpha, 0.0])).q_actual[4] - alpha
        want = cfg.rotary_wave_error_rad * math.sin(alpha) + cfg.rotary_periodic_error_rad * (
            math.sin(2 * math.pi * alpha / cfg.worm_period_rad))
        assert got == pytest.approx(want, abs=1e-15)


def test_linear_backlash_dead_band_on_reversal() -> None:
    w = 10e-6
    act = _act(backlash=True, linear_backlash_m=w)
    up = act.command(task_q([0.0, 1e-3])).q_actual[5]
    assert up == pytest.approx(1e-3 - w / 2, abs=1e-15)  # lags by half the band going up
    back = act.command(task_q([0.0, 1e-3 - 8e-6])).q_actual[5]
    assert back == pytest.approx(up, abs=1e-15)  # reversal inside the dead band: no motion
    down = act.command(task_q([0.0, 0.5e-3])).q_actual[5]
    assert down == pytest.approx(0.5e-3 + w / 2, abs=1e-15)
    off = _act(backlash=False, linear_backlash_m=w).command(task_q([0.0, 1e-3]))
    assert off.q_actual[5] == 1e-3


def test_rotary_hysteresis_play_and_switch() -> None:
    h = math.radians(0.05)
    act = _act(hysteresis=True, rotary_hysteresis_rad=h)
    a = act.command(task_q([0.05, 0.0])).q_actual[4]
    assert a == pytest.approx(0.05 - h / 2, abs=1e-15)
    b = act.command(task_q([0.05 - 0.5 * h, 0.0])).q_actual[4]
    assert b == pytest.approx(a, abs=1e-15)
    off = _act(hysteresis=False).command(task_q([0.05, 0.0]))
    assert off.q_actual[4] == 0.05


def test_velocity_limit_clips_and_reports() -> None:
    act = _act(velocity_limit=True, max_linear_step_m=1e-3, max_rotary_step_rad=0.1)
    res = act.command(task_q([0.5, 3e-3]))
    np.testing.assert_allclose(res.q_commanded, task_q([0.1, 1e-3]), atol=1e-15)
    np.testing.assert_array_equal(res.limited, [False, False, False, True, True, True])
    res2 = act.command(task_q([0.5, 3e-3]))
    assert res2.q_commanded[4] == pytest.approx(0.2)
    small = act.command(task_q([0.25, 2.5e-3]))  # within one step: not limited
    np.testing.assert_allclose(small.q_commanded, task_q([0.25, 2.5e-3]), atol=1e-15)
    assert not small.limited.any()
    off = _act(velocity_limit=False).command(task_q([0.5, 3e-3]))
    assert not off.limited.any()


def test_joint_limit_stops_the_linear_stages_and_reports() -> None:
    act = _act()
    res = act.command(task_q([0.2, -0.03]))
    np.testing.assert_allclose(res.q_commanded, task_q([0.2, -0.015]), atol=1e-14)
    assert res.q_commanded[1] == 0.0  # tube 1 is held
    np.testing.assert_array_equal(res.limited, [False, False, False, True, False, True])
    a, b, names = ROBOT.limit_constraints
    active = [n for n, slack in zip(names, a @ res.q_commanded[1::2] - b, strict=True)
              if abs(slack) < 1e-12]
    assert active == ["tip1 ≤ tip2 (tip ordering: inner tube reaches beyond the outer)"]
    assert ROBOT.is_within_limits(res.q_actual)


def test_scatter_only_from_the_generator_and_only_on_moves() -> None:
    act1, act2 = _act(repeatability=True), _act(repeatability=True)
    q = task_q([0.1, 1e-3])
    r1 = act1.command(q, np.random.default_rng(7))
    r2 = act2.command(q, np.random.default_rng(7))
    np.testing.assert_array_equal(r1.q_actual, r2.q_actual)
    held = act1.command(q, np.random.default_rng(99)).q_actual  # no move: the offset stays
    np.testing.assert_array_equal(held, r1.q_actual)
    act = _act(repeatability=True)
    rng = np.random.default_rng(8)
    dev = []
    for k in range(2000):  # a fresh move each time, back and forth
        target = q if k % 2 else task_q([0.2, 2e-3])
        dev.append(act.command(target, rng).q_actual - target)
    dev = np.array(dev)
    assert np.std(dev[:, 5]) == pytest.approx(0.5e-6, rel=0.1)  # σ = R / 4, R = 2 µm
    assert np.std(dev[:, 4]) == pytest.approx(math.radians(0.005), rel=0.1)  # R = 0.02°
    assert abs(np.mean(dev[:, 5])) < 0.05e-6  # unbiased
    np.testing.assert_array_equal(dev[:, 1], 0.0)  # tube 1 is held: never moved, no scatter
    with pytest.raises(ValueError, match="Generator"):
        act1.command(q)
    quiet = _act(repeatability=False).command(q, np.random.default_rng(7))
    np.testing.assert_array_equal(quiet.q_actual, q)


def test_reset_seeds_the_scatter_stream_from_one_draw() -> None:
    """The episode's scatter comes from a stream seeded by one integer of the env's rng."""
    runs = []
    for _ in range(2):
        act, env_rng = _act(repeatability=True), np.random.default_rng(11)
        act.reset(ROBOT.q_home, env_rng)
        runs.append([act.command(task_q([0.01 * k, 1e-5 * k])).q_actual for k in range(1, 6)])
    np.testing.assert_array_equal(runs[0], runs[1])
    probe = np.random.default_rng(11)
    probe.integers(2**62)  # exactly one draw taken from the env's stream
    env_rng = np.random.default_rng(11)
    _act(repeatability=True).reset(ROBOT.q_home, env_rng)
    assert env_rng.random() == probe.random()


def test_a_closed_loop_positions_below_the_accuracy() -> None:
    """An integral loop on the measured position (what the image gives the servo) reaches
    targets within resolution + scatter, far below the 16 µm accuracy, from either side."""
    act = Actuators(ActuatorConfig(), ROBOT)
    rng = np.random.default_rng(3)
    errs_open, errs_closed = [], []
    for target in rng.uniform(-0.01, 0.018, size=20):  # within the reach of ρ2 = ρ3
        cmd = task_q([0.0, target])
        for _ in range(30):  # open loop: command the target until the stages get there
            act.command(cmd, rng)
        errs_open.append(act.q_actual[5] - target)
        for _ in range(40):
            cmd = task_q([0.0, cmd[5] + 0.5 * (target - act.q_actual[5])])
            act.command(cmd, rng)
        errs_closed.append(act.q_actual[5] - target)
    assert np.max(np.abs(errs_open)) > 4e-6  # open loop: drive error + backlash
    assert np.max(np.abs(errs_closed)) < 3e-6  # closed loop: microsteps and scatter remain


def test_defaults_stay_within_limits_on_a_random_walk() -> None:
    act = Actuators(ActuatorConfig(), ROBOT)
    rng = np.random.default_rng(1)
    target = ROBOT.q_home
    for _ in range(300):
        target = task_q([target[4] + rng.normal(0, 0.05), target[5] + rng.normal(0, 2e-3)])
        res = act.command(target, rng)
        assert ROBOT.is_within_limits(res.q_commanded) and ROBOT.is_within_limits(res.q_actual)
        assert np.max(np.abs(res.q_actual - res.q_commanded)[1::2]) < 30e-6
        target = res.q_commanded


def test_bad_targets_and_reset() -> None:
    act = Actuators(None, ROBOT)
    with pytest.raises(JointLimitError):
        act.command(np.full(6, np.nan))
    with pytest.raises(JointLimitError):
        act.reset(task_q([0.0, 0.05]))
    q = task_q([0.3, 0.01])
    act.reset(q)
    np.testing.assert_array_equal(act.q_commanded, q)
    assert np.max(np.abs(act.q_actual - q)[1::2]) < 16e-6  # where the stages really stand
    plain = _act()
    plain.reset(q)
    np.testing.assert_array_equal(plain.q_actual, q)
