"""The episode rules of ``ctr_oct_env.tasks``, and that every env id and the harness obey them.

The central honesty rule: what an agent observes and is rewarded on comes from the tracker,
never from the simulator's truth; success and the reported error come from the truth. The tests
below replace the tracker by one that reports the true tip plus a known offset, so the two
differ by a known amount, and check which one each output follows.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import ctr_oct_env  # noqa: F401
from ctr_oct_env import ENV_IDS, evaluation, stats
from ctr_oct_env.kinematics import KinematicsError
from ctr_oct_env.tasks import (
    LOST,
    OUT_OF_FIELD,
    REACHED,
    TASKS,
    NoStartFound,
    PositioningTask,
    is_failure,
)
from ctr_oct_env.tracking import TrackResult

CASES = [(env_id, task) for env_id in ENV_IDS for task in TASKS]
OFFSET_PX = np.array([7.0, -4.0])  # tracker bias in the honesty tests: 42 µm in X, 40 µm in Y


def fake_tracker(env: gym.Env, offset_px: np.ndarray | None = None, at_target: bool = False):
    """Make the env's tracker report truth + ``offset_px`` (or the target itself), never lost."""
    sim = env.unwrapped.sim

    def update(region: np.ndarray, origin_xy=(0, 0)) -> TrackResult:
        tip = sim.imager.tip_pixel(sim.state)[:2]
        xy = env.unwrapped.target_px if at_target else tip + offset_px
        px = sim.config.imaging.pixel_size_um
        return TrackResult(xy[0], xy[1], xy[0] * px[0], xy[1] * px[1], 0.9, False)

    sim.tracker.update = update


class _BrokenKinematics:
    """A kinematics model whose every solve raises KinematicsError(reason)."""

    def __init__(self, reason: str) -> None:
        self.reason = reason

    def reset(self) -> None:
        pass

    def _fail(self, q) -> None:
        raise KinematicsError("forced by the test", self.reason)

    solve = scene_nodes = tip_position = _fail


def force_solver_failure(env: gym.Env, reason: str = "snapping") -> None:
    """Make every further solve of ``env`` raise KinematicsError(reason)."""
    env.unwrapped.sim.kinematics = _BrokenKinematics(reason)


def normalized(xy_px: np.ndarray, env: gym.Env) -> np.ndarray:
    e = env.unwrapped
    return 2.0 * np.asarray(xy_px) / (e.width_px, e.height_px) - 1.0


def test_the_failure_rule() -> None:
    for reason in (LOST, OUT_OF_FIELD, "kinematics:snapping", "kinematics:no_convergence"):
        assert is_failure(reason)
    for reason in (None, REACHED, "truncated"):
        assert not is_failure(reason)


def test_reward_and_success_rules() -> None:
    env = gym.make("CTROCT-Coords-v0")
    task: PositioningTask = env.unwrapped.task
    cfg = task.config
    assert task.reward(100.0) == pytest.approx(-0.1)
    assert task.reward(cfg.tolerance_um) == pytest.approx(-0.03 + cfg.success_bonus)
    assert task.reward(10.0, failed=True) == -cfg.failure_penalty
    batch = task.reward(np.array([10.0, 100.0]), np.array([True, False]))
    np.testing.assert_allclose(batch, [-cfg.failure_penalty, -0.1])
    close = task.error_um(np.array([100.0, 100.0]), np.array([103.0, 101.0]))
    far = task.error_um(np.array([100.0, 100.0]), np.array([110.0, 100.0]))
    errors = type("E", (), {})
    inside = errors()
    inside.true_norm_um = float(np.linalg.norm(close))  # 20.2 µm: within ξ = 30 µm
    outside = errors()
    outside.true_norm_um = float(np.linalg.norm(far))  # 60 µm
    assert task.is_success(REACHED, inside) and not task.is_success(REACHED, outside)
    assert not task.is_success(None, inside) and not task.is_success(LOST, inside)


@pytest.mark.parametrize(("env_id", "task"), CASES)
def test_observation_and_reward_follow_the_tracker_info_follows_the_truth(env_id, task) -> None:
    env = gym.make(env_id, task=task, config={"task": {"tolerance_um": 5.0}})
    e = env.unwrapped
    env.reset(seed=3)
    fake_tracker(env, OFFSET_PX)
    obs, reward, terminated, _, info = env.step(np.array([0.2, -0.3], dtype=np.float32))
    assert not terminated
    tip, tracked, target = info["tip_px"], info["tracked_px"], info["target_px"]
    np.testing.assert_allclose(tracked, tip + OFFSET_PX)
    tracked_error = np.linalg.norm(e.task.error_um(tracked, target))
    true_error = np.linalg.norm(e.task.error_um(tip, target))
    assert abs(tracked_error - true_error) > 1.0  # the offset matters in every protocol
    assert info["tracked_error_um"] == pytest.approx(tracked_error)
    assert info["error_um"] == pytest.approx(true_error)
    assert reward == pytest.approx(e.task.reward(tracked_error), abs=1e-6)
    assert reward != pytest.approx(e.task.reward(true_error), abs=1e-4)
    if env_id == "CTROCT-Coords-v0":
        np.testing.assert_allclose(obs[0:2], normalized(tracked, env), atol=1e-6)
        scale = np.array(e.pixel_size_um) * (e.width_px, e.height_px) / 2.0
        np.testing.assert_allclose(obs[4:6], e.task.error_um(tracked, target) / scale, atol=1e-6)
    if env_id == "CTROCT-Goal-v0":
        np.testing.assert_allclose(obs["achieved_goal"], normalized(tracked, env), atol=1e-6)
        again = e.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)
        assert again == pytest.approx(reward, abs=1e-9)
    if env_id == "CTROCT-Image-v0":  # pixels only: the tracker's bias does not reach them
        clean = gym.make(env_id, task=task, config={"task": {"tolerance_um": 5.0}})
        clean.reset(seed=3)
        clean_obs, *_ = clean.step(np.array([0.2, -0.3], dtype=np.float32))
        assert np.array_equal(obs, clean_obs)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_reached_on_the_tracker_is_a_success_only_if_the_truth_is_within_tolerance(env_id) -> None:
    env = gym.make(env_id)
    env.reset(seed=0)
    fake_tracker(env, at_target=True)  # the tracker says "on target"; the truth is >= 150 µm off
    _, reward, terminated, _, info = env.step(np.zeros(2, dtype=np.float32))
    assert terminated and info["reason"] == REACHED
    assert info["tracked_error_um"] == pytest.approx(0.0, abs=1e-3)
    assert info["error_um"] > env.unwrapped.config.task.tolerance_um
    assert not info["is_success"] and not info["failure"]
    assert reward == pytest.approx(env.unwrapped.config.task.success_bonus, abs=1e-3)
    wide = gym.make(env_id, config={"task": {"tolerance_um": 5000, "min_target_distance_um": 0}})
    wide.reset(seed=0)
    fake_tracker(wide, np.zeros(2))
    *_, terminated, _, info = wide.step(np.zeros(2, dtype=np.float32))
    assert terminated and info["reason"] == REACHED and info["is_success"]


class _FailOnFirstStep:
    """A policy that breaks the env's kinematics, then asks for a move."""

    def __init__(self, env: gym.Env) -> None:
        self.env = env

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        force_solver_failure(self.env)
        return np.zeros(2, dtype=np.float32), None


@pytest.mark.parametrize(("env_id", "task"), CASES)
def test_every_id_and_the_harness_agree_on_a_solver_failure(env_id, task) -> None:
    env = gym.make(env_id, task=task)
    _obs, _ = env.reset(seed=1)
    force_solver_failure(env, "no_convergence")
    obs2, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert terminated and not truncated
    assert info["reason"] == "kinematics:no_convergence" and info["failure"]
    assert reward == -env.unwrapped.config.task.failure_penalty  # one failure reward, every id
    if env_id == "CTROCT-Goal-v0":
        assert env.unwrapped.compute_reward(obs2["achieved_goal"], obs2["desired_goal"], info) == (
            reward
        )
    fresh = gym.make(env_id, task=task)
    outcomes = evaluation.run_seeds(fresh, _FailOnFirstStep(fresh), [1], name="failing")
    assert outcomes[0].error is None, outcomes[0].error
    record = outcomes[0].record
    assert record is not None and record.failure and not record.success
    assert record.reason == "kinematics:snapping" and record.steps == 1
    summary = evaluation.aggregate(outcomes)
    assert summary["failures"] == 1 and summary["success_rate"].value == 0.0
    assert summary["success_curve"] == [0.0] * len(stats.TOLERANCES_UM)


# a deeper home tip than the default's (0.35 of the depth): without the clearance about a third
# of the plane's starts and targets then lie within it of the sample (the default's never do)
NEAR_SURFACE = {"sim": {"tip_depth_fraction": 0.5}}
CLEARANCE_UM = 170.0


def _clearance_um(env: gym.Env, point_px: np.ndarray) -> float:
    """Height (µm) of a point above the episode's sample surface over ± CLEARANCE_UM."""
    u = env.unwrapped
    px_x, px_y = u.sim.config.imaging.pixel_size_um
    surface = u.sim.episode.sample.surface_px
    x, reach = round(float(point_px[0])), math.ceil(CLEARANCE_UM / px_x)
    return float((surface[max(x - reach, 0) : x + reach + 1].min() - point_px[1]) * px_y)


def test_a_plane_with_the_surface_clearance_starts_clear_of_the_sample() -> None:
    """The volume's rule in the plane, on request (off by default: the plane's ids unchanged,
    ``ctr_oct_env/fingerprints.json``): the sample is drawn first and every start and target
    has the true tip ≥ the clearance above its surface over ± the clearance laterally."""
    clear = {**NEAR_SURFACE, "task": {"surface_clearance_um": CLEARANCE_UM}}
    on, off = (gym.make("CTROCT-Coords-v1", config=c) for c in (clear, NEAR_SURFACE))
    assert on.unwrapped.task.draws_sample_first and not off.unwrapped.task.draws_sample_first
    heights = {}
    for name, env in (("on", on), ("off", off)):
        heights[name] = []
        for seed in range(20):
            _, info = env.reset(seed=seed)
            heights[name] += [_clearance_um(env, info[k]) for k in ("tip_px", "target_px")]
    assert min(heights["on"]) >= CLEARANCE_UM
    assert sum(h < CLEARANCE_UM for h in heights["off"]) >= 5  # without it the rule is broken
    far = gym.make("CTROCT-Coords-v1", config={"task": {"surface_clearance_um": 5000.0}})
    with pytest.raises(NoStartFound, match=r"or lower task\.surface_clearance_um"):
        far.reset(seed=0)


def test_the_planes_clearance_is_dumped_only_when_on() -> None:
    """Off, a plane's dumped config is the one of before it had the field (the benchmark's run
    fingerprints hash dumped env configs); on, it round-trips; a volume's is always dumped."""
    from ctr_oct_env.envs import EnvConfig

    assert "surface_clearance_um" not in EnvConfig().model_dump()["task"]
    on = EnvConfig.from_any({"task": {"surface_clearance_um": CLEARANCE_UM}})
    assert on.model_dump(mode="json")["task"]["surface_clearance_um"] == CLEARANCE_UM
    assert EnvConfig.from_any(on.model_dump(mode="json")) == on
    volume = EnvConfig.of_family({"task": {"surface_clearance_um": 0.0}}, volume=True)
    assert volume.model_dump()["task"]["surface_clearance_um"] == 0.0
    assert EnvConfig.of_family(volume.model_dump(), volume=True) == volume
