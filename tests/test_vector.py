"""Native vector envs: the observations, rewards, ends and infos of single envs, bit for bit."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from helpers import assert_same

import ctr_oct_env  # noqa: F401
from ctr_oct_env import ENV3D_IDS, ENV_IDS
from ctr_oct_env.envs.vector import CTROCTVectorEnv
from ctr_oct_env.registration import ENV3D_IDS_V1, ENV_IDS_V1, OWN_IDS

CONFIGS = {
    "nominal": None,
    "randomized": "randomized",
    "latency": {"latency_frames": 2},
    "rigid": "rigid",
    "home_angles": {"sim": {"robot": {"home_angle_rad": [0.03, -0.04, 0.05]}}},
}


def native(env_id: str, n: int, **kwargs) -> CTROCTVectorEnv:
    return gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)


def sync(env_id: str, n: int, **kwargs) -> gym.vector.VectorEnv:
    mode = {"autoreset_mode": AutoresetMode.SAME_STEP}
    return gym.make_vec(env_id, num_envs=n, vectorization_mode="sync", vector_kwargs=mode, **kwargs)


@pytest.mark.parametrize("config", CONFIGS)
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_native_vector_env_equals_single_envs_with_the_same_seeds(env_id, config) -> None:
    n, steps = 4, 120  # 4: the parallel compiled path (smaller batches run the serial one)
    assert gym.wrappers.TimeLimit.__module__.startswith("gymnasium."), (
        "gymnasium's TimeLimit was replaced (rl_zoo3 does that on import): the reference is off"
    )
    a = assert_native_equals_sync(env_id, CONFIGS[config], n, steps, seed=11, action_seed=0)
    assert a.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP


def assert_native_equals_sync(env_id: str, config, n: int, steps: int, seed: int,
                              action_seed: int) -> CTROCTVectorEnv:
    """Step a native and a sync vector env with the same random actions: equal bit for bit."""
    a, b = native(env_id, n, config=config), sync(env_id, n, config=config)
    assert_same(a.reset(seed=seed), b.reset(seed=seed))
    rng = np.random.default_rng(action_seed)
    ends = 0
    for _ in range(steps):
        actions = rng.uniform(-1, 1, size=a.action_space.shape).astype(np.float32)
        out_a, out_b = a.step(actions), b.step(actions)
        assert_same(out_a, out_b)
        ends += int(np.sum(out_a[2] | out_a[3]))
    assert ends >= n  # resets happened, and they matched too
    assert a.observation_space == b.observation_space and a.action_space == b.action_space
    return a


@pytest.mark.parametrize(("env_id", "config"), [("CTROCT3D-Coords-v0", None),
                                               ("CTROCT3D-Goal-v0", "randomized"),
                                               ("CTROCT3D-Image-v2", "randomized"),
                                               ("CTROCT3D-Coords-v1", "randomized")])
def test_native_3d_vector_env_equals_single_envs_with_the_same_seeds(env_id, config) -> None:
    # 110 steps: every env truncates once (randomized: its reset builds a new simulator)
    assert_native_equals_sync(env_id, config, 4, 110, seed=3, action_seed=1)


def test_native_3d_vector_env_ends_one_episode_on_a_solver_failure() -> None:
    vec = native("CTROCT3D-Coords-v0", 2, autoreset_mode=AutoresetMode.DISABLED)
    single = gym.make("CTROCT3D-Coords-v0")
    vec.reset(seed=5)
    single.reset(seed=6)
    for kin in (vec.unwrapped.envs[1].sim.kinematics, single.unwrapped.sim.kinematics):
        kin.max_shots = 0  # every further solve of env 1 fails: "no_convergence"
    vec.unwrapped._batch.adopt(1, vec.unwrapped.envs[1].sim)
    actions = np.full((2, 3), 0.1, dtype=np.float32)
    obs, rewards, terms, _, infos = vec.step(actions)
    assert terms.tolist() == [False, True]
    assert infos["reason"][1] == "kinematics:no_convergence"
    o, r, term, _, _ = single.step(actions[1])
    assert_same(obs[1], o)
    assert rewards[1] == r and term
    with pytest.raises(ValueError, match="Input should be 'x', 'y', 'z', 'xy' or 'xyz'"):
        native("CTROCT3D-Coords-v0", 2, task="q")
    with pytest.raises(ValueError, match=r"actions must have shape \(2, 3\)"):
        vec.step(np.zeros((2, 2), dtype=np.float32))
    vec.close()


def test_every_id_has_a_native_vector_env() -> None:
    for env_id in ENV_IDS + ENV3D_IDS + ENV_IDS_V1 + ENV3D_IDS_V1 + OWN_IDS:
        assert gym.spec(env_id).vector_entry_point is not None, env_id


@pytest.mark.parametrize("env_id", ["CTROCT-Coords-v1", "CTROCT-Goal-v1"])
def test_native_v1_vector_env_equals_single_envs_with_the_same_seeds(env_id) -> None:
    assert_native_equals_sync(env_id, "randomized", 4, 110, seed=3, action_seed=1)


def test_a_solver_failure_ends_one_episode_not_the_batch() -> None:
    vec = native("CTROCT-Coords-v0", 3, autoreset_mode=AutoresetMode.DISABLED)
    singles = [gym.make("CTROCT-Coords-v0") for _ in range(3)]
    vec.reset(seed=5)
    for i, env in enumerate(singles):
        env.reset(seed=5 + i)
    for kin in (vec.unwrapped.envs[1].sim.kinematics, singles[1].unwrapped.sim.kinematics):
        kin.max_shots = 0  # every further solve of env 1 fails: "no_convergence"
    vec.unwrapped._batch.adopt(1, vec.unwrapped.envs[1].sim)
    actions = np.full((3, 2), 0.1, dtype=np.float32)
    obs, rewards, terms, truncs, infos = vec.step(actions)
    assert terms.tolist() == [False, True, False] and not truncs.any()
    assert infos["reason"][1] == "kinematics:no_convergence" and infos["_reason"].tolist() == [
        False, True, False
    ]  # fmt: skip
    for i, env in enumerate(singles):
        o, r, term, _, _ = env.step(actions[i])
        assert_same(obs[i], o)
        assert rewards[i] == r and terms[i] == term
    with pytest.raises(RuntimeError, match="reset them"):
        vec.step(actions)
    vec.unwrapped.envs[1].sim.kinematics.max_shots = 4000  # the batch reads it at adoption:
    vec.unwrapped._batch.adopt(1, vec.unwrapped.envs[1].sim)
    mask = np.array([False, True, False])
    obs, info = vec.reset(seed=[None, 99, None], options={"reset_mask": mask})
    assert info["_tip_px"].tolist() == mask.tolist()  # only env 1 was reset
    single = gym.make("CTROCT-Coords-v0")
    assert_same(obs[1], single.reset(seed=99)[0])
    *_, terms, truncs, _ = vec.step(actions)
    assert not terms.any() and not truncs.any()
    vec.close()


def test_bad_input_names_the_value() -> None:
    with pytest.raises(ValueError, match="num_envs must be >= 1, got 0"):
        native("CTROCT-Coords-v0", 0)
    with pytest.raises(ValueError, match="NEXT_STEP is not supported"):
        native("CTROCT-Coords-v0", 2, autoreset_mode=AutoresetMode.NEXT_STEP)
    vec = native("CTROCT-Coords-v0", 2)
    vec.reset(seed=0)
    with pytest.raises(ValueError, match=r"actions must have shape \(2, 2\)"):
        vec.step(np.zeros((3, 2), dtype=np.float32))
    with pytest.raises(ValueError, match="finite"):
        vec.step(np.array([[0.0, np.nan], [0.0, 0.0]], dtype=np.float32))
    with pytest.raises(ValueError, match="2 seeds"):
        vec.reset(seed=[1, 2, 3])


def test_the_batch_kernels_take_their_packs_field_by_field() -> None:
    """The kernels' parameters are the packs' fields in order (the callers splat the packs)."""
    import inspect

    from ctr_oct_env import batch as B

    def params(f) -> tuple[str, ...]:
        return tuple(inspect.signature(f).parameters)

    physics = (*B.Stages._fields, *B.Robots._fields, *B.Scenes._fields, *B.Solves._fields)
    assert params(B._physics_py) == ("active", "targets", "noise", *physics)
    render = (*B.Jobs._fields, *B.Scenes._fields, *B.Imagers._fields)
    assert params(B._render_py) == (*render, "width", "height", "px_x", "px_y", "out")


class _Gymnasium(gym.vector.VectorEnv):
    """Only for its ``_add_info`` (Gymnasium's env-by-env merge of infos)."""

    def __init__(self, num_envs: int) -> None:
        self.num_envs = num_envs


def test_merged_infos_equal_gymnasiums_env_by_env_merge() -> None:
    from ctr_oct_env.envs.vector_info import merge_infos

    n, rng = 5, np.random.default_rng(3)
    entries = [
        (1, {"a": 1, "b": np.float32(2.5), "limited": np.bool_(True), "q": rng.normal(size=3)}),
        (3, {"final_obs": rng.normal(size=2), "final_info": {"a": 2.0, "reason": "lost"}}),
        (3, {"a": 3.7, "q": rng.normal(size=3), "reason": "reached", "pair": (1, 2)}),
        (4, {"b": 1, "limited": False, "nested": {"x": True, "y": np.arange(2)}}),
        (0, {"a": False, "nested": {"x": 0.2}, "pair": (3, 4)}),
    ]
    reference: dict = {}
    for i, info in entries:
        reference = _Gymnasium(n)._add_info(reference, info, i)
    merged = merge_infos(entries, n)
    assert_same(merged, reference)
    assert list(merged) == list(reference)  # the same keys in the same order
    assert merged["a"].dtype == np.int64 and merged["a"][3] == 3  # the first env's type decides
    assert merged["pair"][0] == (3, 4)  # a sequence value stays one object
