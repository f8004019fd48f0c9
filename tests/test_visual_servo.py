"""The paper's visual servo: convergence on Table II settings, gain trend, SB3 shape, guards."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv

import ctr_oct_env  # noqa: F401
from ctr_oct_env.baselines.servos import PLANE_SERVOS, make_servo
from ctr_oct_env.baselines.table2 import PAPER_ROWS, Row, make_env, records, run_row
from ctr_oct_env.baselines.visual_servo import (
    Device,
    DeviceConstants,
    ServoConfig,
    VisualServoPolicy,
)
from ctr_oct_env.evaluation import run_episode

SEEDS = list(range(100, 120))


@pytest.mark.slow
@pytest.mark.parametrize("row", PAPER_ROWS, ids=lambda r: f"{r.task}-{r.gain}-{r.tolerance_um:g}")
def test_servo_converges_on_paper_settings(row: Row) -> None:
    recs = records(run_row(row, "servo", SEEDS))
    assert len(recs) == len(SEEDS)
    outcome = [(r.seed, r.reason, round(r.final_error_um, 1)) for r in recs]
    assert np.mean([r.reason == "reached" for r in recs]) >= 0.95, outcome  # it converges
    # success also needs the true error within ξ: a servo that stops with its tracked error just
    # inside ξ can end a tracking error (about a µm, docs/stages.md) outside it
    assert np.mean([r.success for r in recs]) >= 0.9, outcome
    for r in recs:
        if r.success:  # success is judged on the true error from the simulator
            assert r.final_error_um <= row.tolerance_um, (r.seed, r.final_error_um)
        if r.reason == "reached":  # the servo stopped on the tracked error: bias stays < 1 px
            assert r.final_error_um <= row.tolerance_um + 6.0, (r.seed, r.final_error_um)


@pytest.mark.parametrize(
    ("slow_row", "fast_row"),
    [(PAPER_ROWS[1], PAPER_ROWS[2]), (PAPER_ROWS[4], PAPER_ROWS[5])],
    ids=["x", "y"],
)
def test_iterations_fall_as_gain_grows(slow_row: Row, fast_row: Row) -> None:
    seeds = SEEDS[:8]
    slow = np.mean([r.steps for r in records(run_row(slow_row, "servo", seeds))])
    fast = np.mean([r.steps for r in records(run_row(fast_row, "servo", seeds))])
    assert fast < slow, (slow, fast)


def test_improved_variants_run_and_converge() -> None:
    row = PAPER_ROWS[7]
    for servo in [s for s in PLANE_SERVOS if s != "servo"]:
        recs = records(run_row(row, servo, SEEDS[:5]))
        assert len(recs) == 5 and np.mean([r.success for r in recs]) >= 0.8, servo


def test_same_behaviour_in_vector_env_and_single_env() -> None:
    row = PAPER_ROWS[6]
    singles = []
    for seed in (5, 6):
        env = make_env(row)
        policy = make_servo("servo", env, gain=row.gain)
        singles.append(run_episode(env, policy, seed))
    venv = DummyVecEnv([lambda: make_env(row), lambda: make_env(row)])
    venv.seed(5)  # env i gets seed 5 + i
    obs = venv.reset()
    policy = make_servo("servo", make_env(row), gain=row.gain)
    starts = np.ones(2, bool)
    steps = np.zeros(2, int)
    done_at = [None, None]
    for _ in range(200):
        actions, _ = policy.predict(obs, episode_start=starts)
        obs, _, dones, infos = venv.step(actions)
        starts = dones
        for i in range(2):
            if done_at[i] is None:
                steps[i] += 1
                if dones[i]:
                    done_at[i] = infos[i]["error_um"]
        if all(d is not None for d in done_at):
            break
    assert list(steps) == [s.steps for s in singles]
    assert done_at == [s.final_error_um for s in singles]


def _device() -> Device:
    return Device.plane(500, 350, (6.0, 10.114), (0.05, 100e-6))


@pytest.mark.parametrize(("probe_action", "moves"), [(None, (0.4, 0.5)), (0.3, (0.3, 0.3))])
def test_the_plane_probes_in_joint_units_or_in_a_fraction_of_the_action(probe_action, moves):
    assert DeviceConstants(500, 350, (6.0, 10.114), (0.05, 100e-6)) == _device()  # one version
    policy = VisualServoPolicy(ServoConfig(probe_action=probe_action, probe_series=1), _device())
    obs = np.array([0.0, 0.0, 0.5, 0.5, 0, 0, 0, 0, 1.0])
    actions = [policy.predict(obs, episode_start=np.array([i == 0]))[0] for i in range(4)]
    a, r = moves  # 0.02 rad of 0.05 rad, 50 µm of 100 µm per unit action (the paper's moves)
    expected = [[a, 0.0], [-a, 0.0], [0.0, r], [0.0, -r]]
    np.testing.assert_allclose(actions, np.array(expected, np.float32))


def test_singular_jacobian_stops_with_reason_and_no_nan() -> None:
    policy = VisualServoPolicy(ServoConfig(max_reprobes=1), _device())
    obs = np.array([0.0, 0.0, 0.5, 0.5, 0, 0, 0, 0, 1.0], dtype=np.float32)  # the tip never moves
    actions = [policy.predict(obs, episode_start=np.array([i == 0]))[0] for i in range(40)]
    assert np.all(np.isfinite(actions))
    status = policy.status(0)
    assert status["phase"] == "stopped" and "ill-conditioned" in status["reason"]
    assert np.array_equal(actions[-1], np.zeros(2, np.float32))
    assert status["probe_steps"] == 16  # two rounds of 2 series x 4 moves


def test_jacobian_estimate_matches_a_known_linear_plant() -> None:
    device = _device()
    jac = np.array([[3.0, 12.0], [-6.0, 1.0]])  # px per unit action
    policy = VisualServoPolicy(ServoConfig(gain=0.5, tolerance_um=5.0), device)
    s = np.array([200.0, 150.0])
    target = np.array([260.0, 120.0])
    size = np.array([500.0, 350.0])
    start = True
    for _ in range(60):
        obs = np.concatenate([2 * s / size - 1, 2 * target / size - 1, np.zeros(4), [1.0]])
        action, _ = policy.predict(obs, episode_start=np.array([start]))
        start = False
        s = s + jac @ action
    np.testing.assert_allclose(policy.status(0)["jacobian"], jac, rtol=1e-6)
    assert policy.status(0)["phase"] == "done"
    assert np.linalg.norm((s - target) * device.unit_um) <= 5.0  # µm per px


def test_adaptive_gain_follows_vpadaptivegain() -> None:
    cfg = ServoConfig(gain=0.1, adaptive_gain=True, adaptive_gain_ratio=8, gain_slope_per_um=0.02)
    policy = VisualServoPolicy(cfg, _device())
    assert policy._gain(0.0) == pytest.approx(0.8)
    assert policy._gain(1e6) == pytest.approx(0.1)
    eps = 1e-3
    assert (policy._gain(eps) - policy._gain(0.0)) / eps == pytest.approx(-0.02, rel=1e-3)


def test_servo_works_on_the_env_through_gym_make() -> None:
    env = gym.make("CTROCT-Coords-v0", max_episode_steps=200)
    policy = VisualServoPolicy.from_env(env, gain=0.3)
    record = run_episode(env, policy, seed=3)
    assert record.success and record.probe_steps == 8
