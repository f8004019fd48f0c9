"""Every env id through one parametrized suite (MiniGrid style)."""

from __future__ import annotations

import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from helpers import assert_same
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import ctr_oct_env
from ctr_oct_env import ENV3D_IDS, ENV_IDS
from ctr_oct_env.config import ConfigError
from ctr_oct_env.registration import MAX_EPISODE_STEPS, NEWEST_IDS, VOLUME_IDS
from ctr_oct_env.tasks import LOST, OUT_OF_FIELD, REACHED, TASKS, is_failure

CASES = [(env_id, task) for env_id in ENV_IDS for task in TASKS]


def make(env_id: str, task: str = "xy", **kwargs) -> gym.Env:
    return gym.make(env_id, task=task, **kwargs)


def rollout(env: gym.Env, seed: int, n: int, action_seed: int = 0) -> list:
    obs, info = env.reset(seed=seed)
    env.action_space.seed(action_seed)
    out = [(obs, info)]
    for _ in range(n):
        step = env.step(env.action_space.sample())
        out.append(step)
        if step[2] or step[3]:
            out.append(env.reset())
    return out


def test_registered_and_torch_free() -> None:
    import subprocess
    import sys

    code = (
        "import sys, gymnasium as gym, ctr_oct_env\n"
        "env = gym.make('CTROCT-Coords-v0'); env.reset(seed=0)\n"
        "env.step(env.action_space.sample())\n"
        "bad = [m for m in ('torch', 'stable_baselines3') if m in sys.modules]\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
    assert set(ENV_IDS) <= set(gym.registry)
    assert ctr_oct_env.ENV_IDS == ENV_IDS


@pytest.mark.parametrize(("env_id", "task"), CASES)
def test_checkers_pass(env_id: str, task: str) -> None:
    env = make(env_id, task)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(env.unwrapped)
        sb3_check_env(env.unwrapped, warn=True)


@pytest.mark.parametrize(("env_id", "task"), CASES)
def test_same_seed_same_trajectory_and_image(env_id: str, task: str) -> None:
    a = rollout(make(env_id, task), seed=7, n=25)
    b = rollout(make(env_id, task), seed=7, n=25)
    assert_same(a, b)
    env1, env2 = (
        make(env_id, task, render_mode="rgb_array"),
        make(env_id, task, render_mode="rgb_array"),
    )
    for env in (env1, env2):
        env.reset(seed=3)
        env.step(np.array([0.3, -0.2], dtype=np.float32))
    assert np.array_equal(env1.render(), env2.render())


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_observations_stay_in_space_and_info_is_complete(env_id: str) -> None:
    env = make(env_id)
    for obs, *rest in rollout(env, seed=1, n=300):
        assert env.observation_space.contains(obs)
        info = rest[-1]
        for key in (
            "is_success",
            "error_um",
            "tracked_error_um",
            "tip_px",
            "tracked_px",
            "q",
            "score",
            "target_px",
        ):
            assert key in info
        if len(rest) == 4 and (rest[1] or rest[2]):
            assert "reason" in info or rest[2]


INFO_SCHEMA = {  # what every id's info reports, plane or volume (shape of the value, () scalar)
    "is_success": (), "error_um": (), "tracked_error_um": (), "tip": (3,), "tracked": (3,),
    "target": (3,), "tip_px": (2,), "tracked_px": (2,), "target_px": (2,),
    "out_of_plane_um": (), "bench_s": (), "imaging_s": (), "motion_s": (),
    "episode_bench_s": (), "score": (), "q": (6,), "actuator_limited": (), "failure": (),
}  # fmt: skip


@pytest.mark.parametrize("env_id", NEWEST_IDS)
def test_every_id_reports_one_info_schema(env_id: str) -> None:
    env = gym.make(env_id)
    _, first = env.reset(seed=2)
    *_, info = env.step(env.action_space.sample())
    for record in (first, info):
        shapes = {k: np.shape(record[k]) for k in INFO_SCHEMA if k in record}
        assert shapes == INFO_SCHEMA
        assert np.array_equal(record["tip_px"], record["tip"][:2])
        assert np.array_equal(record["target_px"], record["target"][:2])
        assert record["out_of_plane_um"] == pytest.approx(record["tip"][2] * 1e6)
    if env_id in VOLUME_IDS:
        assert info["error_xyz_um"].shape == (3,)
    else:  # a plane's tracker and target lie in the B-scan
        assert info["tracked"][2] == 0.0 and info["target"][2] == 0.0


@pytest.mark.slow
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_ten_thousand_random_steps_end_every_episode_with_a_known_reason(env_id: str) -> None:
    env = make(env_id)
    task = env.unwrapped.config.task
    episodes, steps_in_episode = 0, 0
    for obs, *rest in rollout(env, seed=11, n=10_000):
        assert env.observation_space.contains(obs)
        if len(rest) != 4:  # a reset
            steps_in_episode = 0
            continue
        reward, terminated, truncated, info = rest
        steps_in_episode += 1
        assert np.isfinite(reward) and -task.failure_penalty <= reward <= task.success_bonus
        assert np.isfinite(info["error_um"]) and np.isfinite(info["tracked_error_um"])
        if terminated:
            reason = info["reason"]
            assert reason in (REACHED, LOST, OUT_OF_FIELD) or reason.startswith("kinematics:")
            assert info["failure"] == is_failure(reason)
        elif truncated:
            assert steps_in_episode == MAX_EPISODE_STEPS and not info["failure"]
        else:
            assert "reason" not in info and not info["failure"]
        episodes += terminated or truncated
    assert episodes >= 10_000 // MAX_EPISODE_STEPS  # the time limit bounds every episode


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_pickle_and_vector_envs(env_id: str) -> None:
    env = make(env_id)
    env.reset(seed=0)
    clone = pickle.loads(pickle.dumps(env))
    a = env.step(np.array([0.5, 0.5], dtype=np.float32))
    b = clone.step(np.array([0.5, 0.5], dtype=np.float32))
    assert_same(a, b)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_a_sync_vector_env_steps_like_single_envs_with_the_same_seeds(env_id: str) -> None:
    venv = gym.make_vec(env_id, num_envs=2, vectorization_mode="sync")
    singles = [make(env_id), make(env_id)]

    def row(batch, i):
        return {k: v[i] for k, v in batch.items()} if isinstance(batch, dict) else batch[i]

    obs, _ = venv.reset(seed=[4, 9])
    for i, env in enumerate(singles):
        assert_same(row(obs, i), env.reset(seed=(4, 9)[i])[0])
    rng = np.random.default_rng(0)
    for _ in range(12):
        actions = rng.uniform(-1, 1, size=(2, 2)).astype(np.float32)
        obs, rewards, terms, truncs, _ = venv.step(actions)
        ended = False
        for i, env in enumerate(singles):
            o, r, term, trunc, _ = env.step(actions[i])
            assert_same(row(obs, i), o)
            assert (rewards[i], terms[i], truncs[i]) == (r, term, trunc)
            ended |= term or trunc
        if ended:  # the vector env resets on its next step (next-step autoreset): stop here
            break
    venv.close()


def test_sb3_subproc_vec_env() -> None:
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    # "module:id" makes the worker processes import (and so register) ctr_oct_env first
    venv = make_vec_env("ctr_oct_env:CTROCT-Coords-v0", n_envs=2, seed=0, vec_env_cls=SubprocVecEnv)
    venv.reset()
    for _ in range(10):
        _, _, _, infos = venv.step(np.zeros((2, 2), dtype=np.float32))
    assert all("error_um" in info for info in infos)
    venv.close()


def test_out_of_plane_motion_ends_lost() -> None:
    env = make("CTROCT-Coords-v0")
    env.reset(seed=0)
    for _ in range(200):
        *_, terminated, truncated, info = env.step(np.array([1.0, 0.0], dtype=np.float32))
        if terminated or truncated:
            break
    assert info.get("reason") == "lost", info
    assert abs(info["out_of_plane_um"]) > 40.0  # beyond the band starts are drawn in


def test_leaving_the_field_ends_out_of_field() -> None:
    # big steps and a tracker that searches the whole image and never gives up: the true tip
    # leaves the image before the track is lost
    tracker = {"lost_score": -0.999, "search_margin_px": (500, 350)}
    cfg = {"joints": {"step": [0.05, 2e-3]}, "sim": {"tracker": tracker}}
    env = make("CTROCT-Coords-v0", config=cfg)
    env.reset(seed=0)
    for _ in range(200):
        *_, terminated, truncated, info = env.step(np.array([0.0, -1.0], dtype=np.float32))
        if terminated or truncated:
            break
    assert info.get("reason") == "out_of_field", info


def test_actions_nan_raise_and_out_of_box_clip() -> None:
    env = make("CTROCT-Coords-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([np.nan, 0.0], dtype=np.float32))
    a, b = make("CTROCT-Coords-v0"), make("CTROCT-Coords-v0")
    a.reset(seed=4)
    b.reset(seed=4)
    assert_same(a.step(np.array([5.0, -3.0])), b.step(np.array([1.0, -1.0])))


@pytest.mark.parametrize(
    ("config", "field"),
    [
        ({"task": {"tolerance_um": -1}}, "tolerance_um"),
        ({"joints": {"step": [0.05, 0.0]}}, "step of rho23 is 0.0 m"),
        ({"joints": {"step": [0.05]}}, "step has 1 values"),
        ({"joints": {"inputs": ["alpha1", "rho2"]}}, "the 2-D ids actuate"),
        ({"bogus": 1}, "bogus"),
        ({"sim": {"kinematics": "spline"}}, "kinematics"),
    ],
)
def test_bad_config_fails_at_construction(config: dict, field: str) -> None:
    with pytest.raises(ConfigError, match=field):
        make("CTROCT-Coords-v0", config=config)


def test_goal_env_reward_matches_compute_reward() -> None:
    env = make("CTROCT-Goal-v0")
    obs, _ = env.reset(seed=2)
    rewards, achieved, desired, infos = [], [], [], []
    for _ in range(20):
        obs, r, term, trunc, info = env.step(env.action_space.sample())
        rewards.append(r)
        achieved.append(obs["achieved_goal"])
        desired.append(obs["desired_goal"])
        infos.append(info)
        if term or trunc:
            break
    batched = env.unwrapped.compute_reward(np.array(achieved), np.array(desired), infos)
    np.testing.assert_allclose(batched, rewards, rtol=1e-6)


def test_success_ends_episode_with_bonus() -> None:
    env = make(
        "CTROCT-Coords-v0", config={"task": {"tolerance_um": 5000, "min_target_distance_um": 0}}
    )
    env.reset(seed=0)
    *_, reward, terminated, _, info = env.step(np.zeros(2, dtype=np.float32))
    assert terminated and info["is_success"] and info["reason"] == "reached"
    task = env.unwrapped.config.task  # the bonus, less the dense term on the tracked error
    expected = task.success_bonus - task.error_weight_per_um * info["tracked_error_um"]
    assert reward == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("task", TASKS)
def test_targets_follow_the_protocol(task: str) -> None:
    env = make("CTROCT-Coords-v0", task=task)
    for seed in range(5):
        _, info = env.reset(seed=seed)
        start, target = info["tracked_px"], info["target_px"]
        if task == "x":
            assert abs(target[1] - start[1]) < 1.0
        if task == "y":
            assert abs(target[0] - start[0]) < 1.0
        assert info["error_um"] >= env.unwrapped.config.task.min_target_distance_um - 10


def test_sample_pool_reuses_seeded_samples_and_fresh_draws_differ() -> None:
    pooled = make("CTROCT-Coords-v0", config={"sim": {"sample_pool_size": 2}})
    fields = set()
    for seed in range(6):
        pooled.reset(seed=seed)
        fields.add(hash(pooled.unwrapped.sim.episode.sample.field.tobytes()))
    assert len(fields) == 2
    fresh = make("CTROCT-Coords-v0", config={"sim": {"sample_pool_size": 0}})
    fresh.reset(seed=0)
    a = fresh.unwrapped.sim.episode.sample.field.copy()
    fresh.reset(seed=1)
    assert not np.array_equal(a, fresh.unwrapped.sim.episode.sample.field)


@pytest.mark.parametrize("env_id", [*ENV_IDS, *ENV3D_IDS])
def test_latency_delays_what_the_agent_sees_not_the_robot(env_id: str) -> None:
    mk = gym.make if env_id in ENV3D_IDS else make
    now, late = mk(env_id), mk(env_id, config={"latency_frames": 2})
    obs_now = [now.reset(seed=5)[0]]
    obs_late = [late.reset(seed=5)[0]]
    tracked_now, tracked_late = [], []
    tip, tracked = ("tip", "tracked") if env_id in ENV3D_IDS else ("tip_px", "tracked_px")
    for k in range(8):
        action = np.full(now.action_space.shape, -0.4, dtype=np.float32)
        action[0] = 0.3 * np.sin(k)
        o1, _, t1, _, i1 = now.step(action)
        o2, _, t2, _, i2 = late.step(action)
        assert np.array_equal(i1[tip], i2[tip]) and np.array_equal(i1["q"], i2["q"])
        assert i1["bench_s"] == i2["bench_s"]  # the instrument's time is not delayed
        obs_now.append(o1)
        obs_late.append(o2)
        tracked_now.append(i1[tracked])
        tracked_late.append(i2[tracked])
        if t1 or t2:
            break
    for k in range(2, len(obs_late)):  # what it sees at step k is what it would have at k - 2
        assert_same(obs_late[k], obs_now[k - 2])
    assert_same(obs_late[1], obs_now[0])
    np.testing.assert_array_equal(tracked_late[2:], tracked_now[:-2])


@pytest.mark.parametrize("env_id", ["CTROCT-Coords-v0", "CTROCT3D-Coords-v0"])
def test_a_randomized_draw_with_no_start_in_view_is_drawn_again(env_id, monkeypatch):
    from ctr_oct_env.tasks import NoStartFound

    env = gym.make(env_id, config="randomized").unwrapped
    real, sims = env.task.sample, []

    def sample(sim, *args):
        sims.append(sim)
        if len(sims) < 3:
            raise NoStartFound("nothing in view")
        return real(sim, *args)

    monkeypatch.setattr(env.task, "sample", sample)
    env.reset(seed=0)
    assert len(sims) == 3 and len({id(s) for s in sims}) == 3  # a new simulator each time
    nominal = gym.make(env_id).unwrapped
    monkeypatch.setattr(nominal.task, "sample", lambda *a: (_ for _ in ()).throw(
        NoStartFound("nothing in view")))
    with pytest.raises(NoStartFound, match="nothing in view"):
        nominal.reset(seed=0)  # a nominal setup that shows no start is a configuration error


def test_bench_time_is_the_stage_move_then_one_frame() -> None:
    """2-D bench time (as the 3-D ids'): the slowest joint's move at its stage speed plus
    settling, then one B-scan at the paper's 25 frames/s; the episode's is their sum."""
    env = make("CTROCT-Coords-v0")
    u = env.unwrapped
    speeds = u.config.sim.speeds
    per_joint = np.tile([speeds.rotary_rad_per_s, speeds.linear_m_per_s], 3)  # rad/s, m/s
    _, info = env.reset(seed=5)
    assert info["episode_bench_s"] == 0.0
    # the first move counts from the commanded start (as in 3-D), later ones from the stages
    q, total = u._last.measurement.q_commanded, 0.0
    for a in ([0.5, 0.0], [0.0, 1.0], [-1.0, -1.0], [0.0, 0.0]):
        *_, info = env.step(np.array(a, dtype=np.float32))
        motion = np.max(np.abs(info["q"] - q) / per_joint) + speeds.settle_s
        assert info["motion_s"] == pytest.approx(motion, rel=1e-12)
        assert info["imaging_s"] == 1.0 / 25.0
        assert info["bench_s"] == pytest.approx(motion + 0.04, rel=1e-12)
        total += info["bench_s"]
        assert info["episode_bench_s"] == pytest.approx(total, rel=1e-12)
        q = info["q"]
    assert info["motion_s"] == speeds.settle_s  # no action, no move
