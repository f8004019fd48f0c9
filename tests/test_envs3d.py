"""The 3-D ids: Gymnasium/SB3 checks, determinism, bad input, spaces, info, vector envs."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import ctr_oct_env
from ctr_oct_env.config import ConfigError
from ctr_oct_env.registration import OWN_IDS
from ctr_oct_env.tasks import LOST, OUT_OF_VOLUME, REACHED, is_failure

IDS = ctr_oct_env.ENV3D_IDS
WITH_OWN = (*IDS, *OWN_IDS)  # and the volume's own later versions (CTROCT3D-Image-v2)


def rollout(env: gym.Env, seed: int, n: int) -> list[tuple]:
    rng = np.random.default_rng(seed)
    out = [env.reset(seed=seed)]
    for _ in range(n):
        step = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
        out.append(step)
        if step[2] or step[3]:
            out.append(env.reset())
    return out


def _flat(obs) -> np.ndarray:
    if isinstance(obs, dict):
        return np.concatenate([np.ravel(obs[k]) for k in sorted(obs)])
    return np.ravel(obs)


@pytest.mark.parametrize("env_id", WITH_OWN)
def test_checkers_pass(env_id: str) -> None:
    env = gym.make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(env.unwrapped)
        sb3_check_env(env.unwrapped, warn=True)


@pytest.mark.parametrize("env_id", WITH_OWN)
def test_same_seed_same_trajectory_and_image(env_id: str) -> None:
    a = rollout(gym.make(env_id), seed=5, n=30)
    b = rollout(gym.make(env_id), seed=5, n=30)
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(_flat(x[0]), _flat(y[0]))
        assert np.array_equal(x[-1]["tip"], y[-1]["tip"])
        assert x[-1].get("bench_s") == y[-1].get("bench_s")
    envs = [gym.make(env_id, render_mode="rgb_array") for _ in range(2)]
    for env in envs:
        env.reset(seed=2)
        env.step(np.full(env.action_space.shape, 0.3, dtype=np.float32))
    assert np.array_equal(envs[0].render(), envs[1].render())


@pytest.mark.parametrize("env_id", IDS)
def test_bad_input_is_rejected_naming_it(env_id: str) -> None:
    env = gym.make(env_id)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="3 finite numbers"):
        env.step(np.array([0.1, np.nan, 0.0]))
    with pytest.raises(ValueError, match="3 finite numbers"):
        env.step(np.array([0.1, 0.2]))
    with pytest.raises(ConfigError, match="max_step_um"):
        gym.make(env_id, config={"max_step_um": -1.0})
    with pytest.raises(ConfigError, match="n_slices"):
        gym.make(env_id, config={"sim": {"volume": {"n_slices": 4}}})


def test_observations_in_space_info_complete_and_ends_known() -> None:
    env = gym.make("CTROCT3D-Coords-v0")
    ends = set()
    for obs, *rest in rollout(env, seed=1, n=700):
        assert env.observation_space.contains(obs)
        info = rest[-1]
        for key in ("is_success", "error_um", "tracked_error_um", "error_xyz_um", "tip",
                    "tracked", "target", "q", "score", "bench_s", "episode_bench_s"):
            assert key in info
        if len(rest) == 4 and rest[1]:
            ends.add(info["reason"])
            assert info["failure"] == is_failure(info["reason"])
            assert info["reason"] in (REACHED, LOST, OUT_OF_VOLUME) or info["reason"].startswith(
                "kinematics:")
        if len(rest) == 4:
            assert info["bench_s"] > info["imaging_s"] > 0.0
    assert ends  # the rollout saw episodes end
    # driving the second input (rho2) steadily carries the tip out of the C-scan's volume
    env.reset(seed=1)
    for _ in range(100):
        *_, terminated, truncated, info = env.step(np.array([0.0, 1.0, 0.0], dtype=np.float32))
        if terminated or truncated:
            break
    assert info["reason"] == OUT_OF_VOLUME and info["failure"]


def test_starts_and_targets_keep_the_fiber_clear_of_the_sample() -> None:
    env = gym.make("CTROCT3D-Coords-v0", config="randomized")
    u = env.unwrapped
    radius_px = 120.0 / u.sim.config.imaging.pixel_size_um[1]
    for seed in range(12):
        _, info = env.reset(seed=seed)
        surface = u.sim.episode.sample.surface_px
        for point in (info["tip"], info["target"]):
            x = round(float(point[0]))
            assert point[1] + radius_px < surface[x - 5 : x + 6].min()  # no contact
    cfg = {"task": {"surface_clearance_um": 0.0}}
    assert gym.make("CTROCT3D-Coords-v0", config=cfg).unwrapped.task.clear_of_surface(
        np.array([10.0, 1e6, 0.0]), surface)  # 0 disables the test
    assert not u.task.clear_of_surface(np.array([10.0, surface[10] - 1.0, 0.0]), surface)


def test_a_true_error_within_tolerance_is_reported_from_the_simulator() -> None:
    env = gym.make("CTROCT3D-Coords-v0")
    _, info = env.reset(seed=3)
    e = info["error_xyz_um"]
    assert info["error_um"] == pytest.approx(float(np.linalg.norm(e)))
    assert info["error_um"] >= env.unwrapped.config.task.min_target_distance_um - 1e-9
    assert not info["is_success"]


def test_goal_reward_matches_the_coords_reward_and_batches() -> None:
    coords, goal = gym.make("CTROCT3D-Coords-v0"), gym.make("CTROCT3D-Goal-v0")
    coords.reset(seed=4)
    goal.reset(seed=4)
    a = np.array([0.5, -0.5, 0.2], dtype=np.float32)
    _, r_c, *_ = coords.step(a)
    obs, r_g, *_, info = goal.step(a)
    assert r_g == pytest.approx(r_c, abs=1e-4)
    batch = goal.unwrapped.compute_reward(
        np.stack([obs["achieved_goal"]] * 2), np.stack([obs["desired_goal"]] * 2), [info] * 2)
    assert batch.shape == (2,) and batch[0] == pytest.approx(r_g)


def test_make_vec_sync_equals_single_envs() -> None:
    vec = gym.make_vec("CTROCT3D-Coords-v0", num_envs=2, vectorization_mode="sync")
    obs, _ = vec.reset(seed=[10, 11])
    single = [gym.make("CTROCT3D-Coords-v0") for _ in range(2)]
    for i, env in enumerate(single):
        o, _ = env.reset(seed=10 + i)
        assert np.array_equal(o, obs[i])
    a = np.array([[0.2, 0.1, -0.3], [-0.4, 0.0, 0.5]], dtype=np.float32)
    obs, *_ = vec.step(a)
    for i, env in enumerate(single):
        assert np.array_equal(env.step(a[i])[0], obs[i])


def test_the_joint_set_is_configurable() -> None:
    env = gym.make("CTROCT3D-Coords-v0",
                   config={"joints": {"inputs": ["rho1", "alpha3", "rho23"]}})
    assert env.action_space.shape == (3,)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([0.0, 1.0, 0.0], dtype=np.float32))
    assert info["q"][4] != 0.0 and info["q"][0] == 0.0  # α3 moved, α1 held


def test_presets_equal_the_defaults_and_randomize_like_the_2d_preset() -> None:
    from ctr_oct_env.envs import EnvConfig
    from ctr_oct_env.envs.base3d import Env3DConfig
    from ctr_oct_env.oct.volume import VolumeConfig

    volume = EnvConfig.of_family(None, volume=True)
    assert EnvConfig.of_family("default", volume=True) == volume
    assert Env3DConfig.from_any("default") == Env3DConfig()  # the alias, for one version
    assert Env3DConfig().model_dump() == volume.model_dump()
    assert VolumeConfig.from_any("cscan") == VolumeConfig()
    assert EnvConfig.of_family("randomized", volume=True).randomization == EnvConfig.from_any(
        "randomized").randomization


def test_one_config_for_both_families_refuses_a_mixed_one() -> None:
    from ctr_oct_env.config import ConfigError
    from ctr_oct_env.envs import EnvConfig
    from ctr_oct_env.tasks import Task3DConfig, TaskConfig

    plane, volume = EnvConfig(), EnvConfig.of_family({"task": {"tolerance_um": 10.0}}, True)
    assert isinstance(plane.task, TaskConfig) and not plane.volume
    assert isinstance(volume.task, Task3DConfig) and volume.task.tolerance_um == 10.0
    assert volume.joints.step is None and volume.volume
    with pytest.raises(ConfigError, match=r"task is a TaskConfig \(task\.task='xy'\), the plane's"):
        EnvConfig(sim={"volume": {}}, task=TaskConfig(task="xy"))
    with pytest.raises(ConfigError, match=r"task is a Task3DConfig \(task\.task='z'\), the volume"):
        EnvConfig(task={"task": "z"})
    assert EnvConfig(sim={"volume": {}}, task={"task": "xy"}).task.axis_mask.tolist() == [
        True, True, False]  # a volume's "xy": its protocol, not the plane's
    with pytest.raises(ConfigError, match="needs a volume config, got a plane"):
        gym.make("CTROCT3D-Coords-v1", config=plane)
    with pytest.raises(ConfigError, match="needs a plane config, got a volume"):
        gym.make("CTROCT-Coords-v1", config={"sim": {"volume": {}}})


def test_bench_time_is_the_stage_move_then_the_c_scan() -> None:
    """Each step's bench time: the slowest joint's move at its stage speed (stages move
    together) plus settling, then n_slices × window columns A-scans at the A-scan rate plus a
    per-slice overhead; the episode's bench time is their sum."""
    env = gym.make(IDS[0])
    u = env.unwrapped
    speeds, volume = u.sim.config.speeds, u.sim.config.volume
    per_joint = np.tile([speeds.rotary_rad_per_s, speeds.linear_m_per_s], 3)  # rad/s, m/s
    _, info = env.reset(seed=5)
    assert info["episode_bench_s"] == 0.0
    q, total = info["q"], 0.0
    for a in ([0.5, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [0.0, 0.0, 0.0]):
        *_, info = env.step(np.array(a, dtype=np.float32))
        motion = np.max(np.abs(info["q"] - q) / per_joint) + speeds.settle_s
        x0, _, x1, _ = u._last.measurement.roi
        scan = volume.n_slices * ((x1 - x0) / volume.a_scan_rate_hz + volume.slice_overhead_s)
        assert info["motion_s"] == pytest.approx(motion, rel=1e-12)
        assert info["imaging_s"] == pytest.approx(scan, rel=1e-12)
        assert info["bench_s"] == pytest.approx(motion + scan, rel=1e-12)
        total += info["bench_s"]
        assert info["episode_bench_s"] == pytest.approx(total, rel=1e-12)
        q = info["q"]
    assert info["motion_s"] == speeds.settle_s  # no action, no move


def test_bench_time_cost_charges_each_step_its_bench_time() -> None:
    from ctr_oct_env.agents.wrappers import BenchTimeCost

    plain, charged = gym.make(IDS[0]), BenchTimeCost(gym.make(IDS[0]))
    plain.reset(seed=5)
    charged.reset(seed=5)
    for a in ([0.5, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]):
        _, r0, *_, info = plain.step(np.array(a, dtype=np.float32))
        _, r1, *_ = charged.step(np.array(a, dtype=np.float32))
        assert info["bench_s"] > 0.0
        assert r1 == pytest.approx(r0 - BenchTimeCost.cost_per_s * info["bench_s"], abs=1e-12)


def test_image_observation_is_this_steps_stack_and_the_scan_maps() -> None:
    import cv2

    env, coords = gym.make("CTROCT3D-Image-v0"), gym.make("CTROCT3D-Coords-v0")
    obs, info = env.reset(seed=2)
    _, info_c = coords.reset(seed=2)
    u = env.unwrapped
    s, n = u.config.image_size_px, u.sim.config.volume.n_slices
    a = np.array([0.4, -0.3, 0.2], dtype=np.float32)
    obs, *_, info = env.step(a)
    *_, info_c = coords.step(a)
    assert np.array_equal(info["tip"], info_c["tip"]) and info["bench_s"] == info_c["bench_s"]
    m = u._last.measurement
    for k in range(n):
        assert np.array_equal(obs[k], cv2.resize(m.stack[k], (s, s), interpolation=cv2.INTER_AREA))
    target = info["target"]

    def peak(channel: np.ndarray) -> tuple[float, float]:  # (column, row) of the brightest px
        row, col = np.unravel_index(np.argmax(channel), channel.shape)
        return float(col), float(row)

    half_m = u.config.task.volume_half_um * 1e-6
    x, y = (target[0] + 0.5) * s / u.width_px - 0.5, (target[1] + 0.5) * s / u.height_px - 0.5
    z = (target[2] + half_m) / (2 * half_m) * s - 0.5
    assert np.allclose(peak(obs[n + 1]), (x, y), atol=0.5)  # plane map: the target (x, y)
    assert np.allclose(peak(obs[n + 2]), (x, z), atol=0.5)  # en-face map: the target (x, z)
    x0, y0, x1, y1 = m.roi  # the window's centre, half as bright, where the stack was taken
    cx, cy = 0.5 * (x0 + x1 - 1), 0.5 * (y0 + y1 - 1)
    col, row = round((cx + 0.5) * s / u.width_px - 0.5), round((cy + 0.5) * s / u.height_px - 0.5)
    assert obs[n + 1][row, col] >= 100
    inside = x0 <= target[0] < x1 and y0 <= target[1] < y1
    assert (obs[n].max() >= 200) == inside  # the target in the slices' frame when in it


def test_v2_adds_the_out_of_plane_cue_to_the_v1_observation_of_the_same_episode() -> None:
    from ctr_oct_env.envs.image3d import CUE_SCALE_UM

    v1, v2 = gym.make("CTROCT3D-Image-v1"), gym.make("CTROCT3D-Image-v2")
    assert v2.observation_space.shape == (v1.observation_space.shape[0] + 1, 64, 64)
    rng = np.random.default_rng(0)
    rows = []
    for step in range(12):
        if step == 0:
            (o1, i1), (o2, i2) = v1.reset(seed=7), v2.reset(seed=7)
        else:
            a = rng.uniform(-1, 1, 3).astype(np.float32)
            (o1, *_, i1), (o2, *_, i2) = v1.step(a), v2.step(a)
        assert np.array_equal(o2[:-1], o1) and np.array_equal(i2["tip"], i1["tip"])
        offsets = v2.unwrapped._last.measurement.offsets_m
        offset_um = (i2["target"][2] - 0.5 * (offsets[0] + offsets[-1])) * 1e6
        band = o2[-1]
        assert (band == band[:, :1]).all()  # the same profile in every column
        row = float(np.argmax(band[:, 0]))
        assert row == pytest.approx(31.5 + 32 * np.tanh(offset_um / CUE_SCALE_UM), abs=0.5)
        rows.append((offset_um, row))
    offsets_um, bands = np.array(rows).T
    assert np.all(np.sign(bands - 31.5)[np.abs(offsets_um) > 5] == np.sign(offsets_um)[
        np.abs(offsets_um) > 5])  # deeper targets lower, shallower higher
    with pytest.raises(ValueError, match="out_of_plane_cue=True: the cue is the volume's Image"):
        gym.make("CTROCT3D-Coords-v1", config={"out_of_plane_cue": True})
    with pytest.raises(ValueError, match=r"version=2: this id's versions are \[0, 1\]"):
        ctr_oct_env.envs.coords3d.Coords3DEnv(version=2)


def test_image_id_trains_with_an_sb3_cnn_policy() -> None:
    from stable_baselines3 import SAC

    env = gym.make("CTROCT3D-Image-v0")
    model = SAC("CnnPolicy", env, buffer_size=64, learning_starts=8, batch_size=8, seed=0)
    before = [p.detach().clone() for p in model.actor.parameters()]
    model.learn(16)
    after = [p.detach() for p in model.actor.parameters()]
    moved = [not np.array_equal(b.numpy(), a.numpy()) for b, a in zip(before, after, strict=True)]
    assert any(moved)  # gradient steps on the pixel observations
    stored = model.replay_buffer.observations[: model.replay_buffer.pos]
    assert stored.dtype == np.uint8 and stored.shape[1:] == (1, *env.observation_space.shape)
    assert stored.any()  # the C-scan slices and maps, not blank frames


def test_native_vector_env_with_the_bench_time_cost_gives_the_wrapped_single_envs_rewards() -> None:
    from stable_baselines3.common.vec_env import DummyVecEnv

    from ctr_oct_env.agents.vec_env import NativeVecEnv
    from ctr_oct_env.agents.wrappers import BenchTimeCost, vec_bench_time_cost

    native = vec_bench_time_cost(NativeVecEnv(gym.make_vec(
        IDS[0], num_envs=2, vectorization_mode="vector_entry_point")))
    dummy = DummyVecEnv([lambda: BenchTimeCost(gym.make(IDS[0])) for _ in range(2)])
    native.seed(4)
    dummy.seed(4)
    assert np.array_equal(native.reset(), dummy.reset())
    rng = np.random.default_rng(0)
    for _ in range(12):
        actions = rng.uniform(-1, 1, (2, 3)).astype(np.float32)
        obs_n, r_n, done_n, _ = native.step(actions)
        obs_d, r_d, done_d, _ = dummy.step(actions)
        assert np.array_equal(obs_n, obs_d) and np.array_equal(done_n, done_d)
        np.testing.assert_allclose(r_n, r_d, rtol=0, atol=1e-5)  # float32 rewards of the adapter


@pytest.mark.parametrize("task", ["x", "y", "z", "xy"])
def test_the_volumes_protocols_test_only_their_axes(task: str) -> None:
    """``task="x"`` etc. in a volume: the target moves along the named axes only, and only
    their error counts (observation, reward, success), as in the plane's 1-D protocols."""
    mask = np.array([axis in task for axis in "xyz"])
    coords = gym.make("CTROCT3D-Coords-v1", task=task)
    goal = gym.make("CTROCT3D-Goal-v1", task=task)
    for seed in range(3):
        obs, info = coords.reset(seed=seed)
        goal.reset(seed=seed)
        assert np.all(info["error_xyz_um"][~mask] == 0)
        assert np.all(info["tracked_error_xyz_um"][~mask] == 0)
        assert np.all(obs[6:9][~mask] == 0) and np.all(obs[9:12][~mask] == 0)
        assert np.linalg.norm(info["error_xyz_um"]) >= 100.0  # moved along the tested axes
        rng = np.random.default_rng(seed)
        for _ in range(3):
            a = rng.uniform(-1, 1, 3).astype(np.float32)
            obs, r_c, _, _, info = coords.step(a)
            _, r_g, *_ = goal.step(a)
            assert np.all(info["error_xyz_um"][~mask] == 0)
            assert r_g == pytest.approx(r_c, abs=1e-4)  # the Goal id's reward masks them too
    assert gym.make("CTROCT3D-Coords-v1").unwrapped.config.task.task == "xyz"
    with pytest.raises(ConfigError, match="Input should be"):
        gym.make("CTROCT3D-Coords-v1", task="q")


def test_a_policy_runs_on_the_version_that_observes_as_its_training_id() -> None:
    from ctr_oct_env.agents.evaluate import run_id
    from ctr_oct_env.agents.loading import PolicySpec
    from ctr_oct_env.registration import at_version, latest

    assert latest("CTROCT3D-Image-v0") == "CTROCT3D-Image-v1"  # same observation, newest
    assert latest("CTROCT3D-Image-v2") == "CTROCT3D-Image-v2"
    assert at_version("CTROCT3D-Image-v2", 1) == "CTROCT3D-Image-v2"  # -v1's simulator
    assert at_version("CTROCT3D-Image-v1", 0) == "CTROCT3D-Image-v0"
    pixels = PolicySpec("pixels", "CTROCT3D-Image-v2", "agent")
    assert run_id(pixels, None) == run_id(pixels, "CTROCT3D-Coords-v1") == "CTROCT3D-Image-v2"
    old = PolicySpec("old", "CTROCT3D-Image-v0", "agent")
    assert run_id(old, "CTROCT3D-Coords-v1") == "CTROCT3D-Image-v1"
    coords = PolicySpec("coords", "CTROCT3D-Coords-v1", "agent")
    assert run_id(coords, "CTROCT3D-Coords-v0") == "CTROCT3D-Coords-v0"
    with pytest.raises(ValueError, match="CTROCT3D-Image-v2 observes what no -v0 id does"):
        run_id(pixels, "CTROCT3D-Coords-v0")


def test_each_env_class_declares_its_familys_own_versions() -> None:
    from ctr_oct_env.registration import OWN_VERSIONS, env_class, family

    for env_id in (*ctr_oct_env.ENV_IDS, *IDS):
        assert env_class(env_id).own_versions == OWN_VERSIONS.get(family(env_id), ()), env_id
