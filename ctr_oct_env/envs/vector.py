"""Native vector envs: N CTROCT envs of one id stepped in one call (Gymnasium 1.x ``VectorEnv``).

``gym.make_vec("CTROCT-Coords-v1", num_envs=N, vectorization_mode="vector_entry_point")`` (and
the same for every other id, plane or volume) builds a :class:`CTROCTVectorEnv`. Each sub-env is
the id's own env class (its episode rules, seeds, domain randomization and observations); their
simulators are stepped together by a :class:`~ctr_oct_env.batch.BatchSimulator`, whose compiled
stages are the single simulator's (every slice of every env's C-scan in one parallel call).
The observations, rewards, ends and ``info`` are those of N single envs made with ``gym.make``
and the same seeds, bit for bit (``tests/test_vector.py``), in Gymnasium's vector ``info``
layout (arrays with ``_key`` masks).

Autoreset is ``SAME_STEP`` (declared in ``metadata``): an env whose episode ends is reset in the
same step; the step returns its first observation of the new episode, with the last one in
``info["final_obs"]`` and the last info in ``info["final_info"]`` (masks ``_final_obs``,
``_final_info``). ``autoreset_mode=AutoresetMode.DISABLED`` leaves the resets to the caller:
``reset(seed=[...], options={"reset_mask": mask})`` resets only the masked envs (the evaluation
harness uses this to give each env its held-out seeds). A solver failure or a lost track ends
that env's episode, never the batch. Truncation is at ``max_episode_steps`` (100), as the
TimeLimit of the single ids.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space, concatenate, create_empty_array

from ctr_oct_env.batch import BatchSimulator
from ctr_oct_env.envs.base import ConfigLike
from ctr_oct_env.envs.coords import CoordsEnv
from ctr_oct_env.envs.coords3d import Coords3DEnv, Goal3DEnv
from ctr_oct_env.envs.goal import GoalEnv
from ctr_oct_env.envs.image import ImageEnv
from ctr_oct_env.envs.image3d import Image3DEnv
from ctr_oct_env.envs.vector_info import merge_infos
from ctr_oct_env.registration import MAX_EPISODE_STEPS
from ctr_oct_env.tasks import solver_failure

Step = tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]


class CTROCTVectorEnv(VectorEnv):
    """N envs of ``env_class`` stepped together (see the module docstring)."""

    metadata: ClassVar[dict[str, Any]] = {
        "autoreset_mode": AutoresetMode.SAME_STEP,
        "render_modes": [],
    }
    env_class: ClassVar[type[Any]]  # a CTROCTEnv subclass

    def __init__(
        self,
        num_envs: int,
        config: ConfigLike = None,
        task: str | None = None,
        max_episode_steps: int = MAX_EPISODE_STEPS,
        autoreset_mode: AutoresetMode | str = AutoresetMode.SAME_STEP,
        version: int = 0,
    ) -> None:
        if int(num_envs) < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        if int(max_episode_steps) < 1:
            raise ValueError(f"max_episode_steps must be >= 1, got {max_episode_steps}")
        mode = AutoresetMode(autoreset_mode)
        if mode == AutoresetMode.NEXT_STEP:
            raise ValueError(
                "autoreset_mode NEXT_STEP is not supported; use SAME_STEP (default) or DISABLED"
            )
        self.autoreset_mode = mode
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        self.num_envs = int(num_envs)
        self.max_episode_steps = int(max_episode_steps)
        self.version = version
        self.envs = [self._make_env(config, task) for _ in range(self.num_envs)]
        first = self.envs[0]
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._obs = create_empty_array(self.single_observation_space, self.num_envs)
        self._elapsed = np.zeros(self.num_envs, dtype=np.int64)
        self._needs_reset = np.ones(self.num_envs, dtype=np.bool_)
        self._batch: BatchSimulator | None = None  # after the first reset
        self.reset_s = 0.0  # s spent in sub-env resets (the profile of ctr-oct bench env)
        # per env, for adapters that want SB3-style infos: the info of the last step (of the new
        # episode after an autoreset) and, for an env that ended this step, its last obs/info
        self.last_infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        self.final: list[tuple[Any, dict[str, Any]] | None] = [None] * self.num_envs

    # -- Gymnasium VectorEnv API --
    def reset(
        self,
        *,
        seed: int | Sequence[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[Any, dict[str, Any]]:
        """Reset every env (or those of ``options["reset_mask"]``); ``seed`` as SyncVectorEnv:
        an int seeds env i with seed + i, a list gives one seed (or None) per env."""
        seeds = _seeds(seed, self.num_envs)
        options = dict(options or {})
        mask = np.asarray(options.pop("reset_mask", np.ones(self.num_envs, bool)), dtype=bool)
        if mask.shape != (self.num_envs,):
            raise ValueError(f"reset_mask must have shape ({self.num_envs},), got {mask.shape}")
        env_obs, entries = [None] * self.num_envs, []
        for i in np.flatnonzero(mask):
            env_obs[i], info = self._reset_one(i, seeds[i], options or None)
            entries.append((i, info))
        self._write_obs(env_obs, mask)
        return self._obs_copy(), merge_infos(entries, self.num_envs)

    def step(self, actions: np.ndarray) -> Step:
        return self.step_some(actions, np.ones(self.num_envs, dtype=np.bool_))

    def step_some(self, actions: np.ndarray, active: np.ndarray, vector_info: bool = True) -> Step:
        """:meth:`step` of the ``active`` envs only (the others keep their state; their rows of
        the returned arrays are 0 / False and their observation is the last one).

        ``vector_info=False`` skips building Gymnasium's vector ``info`` (an adapter that reads
        :attr:`last_infos` and :attr:`final` per env does not need it)."""
        actions = np.asarray(actions)
        if actions.shape != self.action_space.shape:
            raise ValueError(
                f"actions must have shape {self.action_space.shape} (num_envs, "
                f"{self.single_action_space.shape[0]}), got "
                f"{actions.shape}"
            )
        active = np.asarray(active, dtype=np.bool_)
        waiting = self._needs_reset & active
        if self.autoreset_mode == AutoresetMode.DISABLED and waiting.any():
            raise RuntimeError(
                f"envs {np.flatnonzero(waiting).tolist()} ended: reset them "
                "(reset(options={'reset_mask': mask})) before stepping (autoreset DISABLED)"
            )
        assert self._batch is not None, "step() before reset()"
        targets = np.zeros((self.num_envs, 2 * self.envs[0].sim.robot.n_tubes))
        for i in np.flatnonzero(active):
            targets[i] = self.envs[i]._joint_target(actions[i])
        rngs = [env.np_random for env in self.envs]
        batch = self._batch.move(targets, rngs, active)
        rewards = np.zeros(self.num_envs)
        terms = np.zeros(self.num_envs, dtype=np.bool_)
        truncs = np.zeros(self.num_envs, dtype=np.bool_)
        env_obs: list[Any] = [None] * self.num_envs
        entries: list[tuple[int, dict[str, Any]]] = []  # the vector info's, in Gymnasium's order
        self.final = [None] * self.num_envs
        for i in np.flatnonzero(active):
            env = self.envs[i]
            m, err = batch.measurements[i], batch.errors[i]
            if err is not None:
                obs, r, term, trunc, info = env._failed_solve(solver_failure(err))
            else:
                obs, r, term, trunc, info = env._measured(m)
            self._elapsed[i] += 1
            trunc = trunc or self._elapsed[i] >= self.max_episode_steps  # the ids' TimeLimit
            rewards[i], terms[i], truncs[i] = r, term, trunc
            if (term or trunc) and self.autoreset_mode == AutoresetMode.SAME_STEP:
                entries.append((i, {"final_obs": obs, "final_info": info}))
                self.final[i] = (obs, info)
                obs, info = self._reset_one(i, None, None)
            elif term or trunc:
                self._needs_reset[i] = True
            env_obs[i] = obs
            self.last_infos[i] = info
            entries.append((i, info))
        self._write_obs(env_obs, active)
        infos = merge_infos(entries, self.num_envs) if vector_info else {}
        return self._obs_copy(), rewards, terms, truncs, infos

    def close_extras(self, **kwargs: Any) -> None:
        for env in getattr(self, "envs", []):  # [] when __init__ refused its arguments
            env.close()

    # -- pieces --
    def _reset_one(self, i: int, seed: int | None, options: dict | None) -> tuple[Any, dict]:
        env = self.envs[i]
        t0 = time.perf_counter()
        obs, info = env.reset(seed=seed, options=options)
        self._elapsed[i] = 0
        self._needs_reset[i] = False
        self.last_infos[i] = info
        if self._batch is None:
            if all(e.sim.episode is not None for e in self.envs):
                self._batch = self._make_batch()
        elif self._batch.sims[i] is not env.sim:
            self._batch.adopt(i, env.sim)  # randomization built a new simulator
        else:
            self._batch.refresh_episode(i)
        self.reset_s += time.perf_counter() - t0
        return obs, info

    def _make_env(self, config: ConfigLike, task: str | None) -> Any:
        return self.env_class(config=config, task=task, version=self.version)

    def _make_batch(self) -> BatchSimulator:
        """The batched simulator of the sub-envs (after each has been reset once)."""
        return BatchSimulator([e.sim for e in self.envs], self.envs[0].needs_full_frame)

    def _write_obs(self, env_obs: list[Any], mask: np.ndarray) -> None:
        if mask.all():
            self._obs = concatenate(self.single_observation_space, env_obs, self._obs)
            return
        current = list(_rows(self._obs, self.num_envs))
        merged = [env_obs[i] if mask[i] else current[i] for i in range(self.num_envs)]
        self._obs = concatenate(self.single_observation_space, merged, self._obs)

    def _obs_copy(self) -> Any:
        if isinstance(self._obs, dict):
            return {k: v.copy() for k, v in self._obs.items()}
        return self._obs.copy()


def _rows(obs: Any, n: int) -> list[Any]:
    if isinstance(obs, dict):
        return [{k: v[i].copy() for k, v in obs.items()} for i in range(n)]
    return [obs[i].copy() for i in range(n)]


def _seeds(seed: int | Sequence[int | None] | None, n: int) -> list[int | None]:
    if seed is None:
        return [None] * n
    if isinstance(seed, (int, np.integer)):
        return [int(seed) + i for i in range(n)]
    seeds = list(seed)
    if len(seeds) != n:
        raise ValueError(f"seed must be an int or {n} seeds (one per env), got {len(seeds)}")
    return seeds


class CoordsVectorEnv(CTROCTVectorEnv):
    """``CTROCT-Coords-v1`` × N (see :class:`~ctr_oct_env.envs.coords.CoordsEnv`)."""

    env_class = CoordsEnv


class ImageVectorEnv(CTROCTVectorEnv):
    """``CTROCT-Image-v1`` × N (see :class:`~ctr_oct_env.envs.image.ImageEnv`)."""

    env_class = ImageEnv


class GoalVectorEnv(CTROCTVectorEnv):
    """``CTROCT-Goal-v1`` × N (see :class:`~ctr_oct_env.envs.goal.GoalEnv`)."""

    env_class = GoalEnv

    def compute_reward(self, achieved_goal: Any, desired_goal: Any, info: Any) -> Any:
        """The Goal env's batched ``compute_reward`` (the same rule for every sub-env)."""
        return self.envs[0].compute_reward(achieved_goal, desired_goal, info)


class Coords3DVectorEnv(CTROCTVectorEnv):
    """``CTROCT3D-Coords-v1`` × N (see :class:`~ctr_oct_env.envs.coords3d.Coords3DEnv`)."""

    env_class = Coords3DEnv


class Goal3DVectorEnv(CTROCTVectorEnv):
    """``CTROCT3D-Goal-v1`` × N (see :class:`~ctr_oct_env.envs.coords3d.Goal3DEnv`)."""

    env_class = Goal3DEnv
    compute_reward = GoalVectorEnv.compute_reward  # the sub-envs' batched rule


class Image3DVectorEnv(CTROCTVectorEnv):
    """``CTROCT3D-Image-v*`` × N (see :class:`~ctr_oct_env.envs.image3d.Image3DEnv`)."""

    env_class = Image3DEnv
