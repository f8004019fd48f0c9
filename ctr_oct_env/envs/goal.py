"""``CTROCT-Goal-v1``: goal-conditioned positioning for hindsight experience replay."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from ctr_oct_env.envs.base import CTROCTEnv
from ctr_oct_env.envs.config import EnvConfig
from ctr_oct_env.envs.coords import normalized_px
from ctr_oct_env.simulator import Measurement
from ctr_oct_env.tasks import Errors, PositioningTask, is_failure


def goal_observation(
    task: PositioningTask, tracked_px: np.ndarray, target_px: np.ndarray, score: float
) -> dict[str, np.ndarray]:
    """The ``CTROCT-Goal-v1`` observation from tracker outputs."""
    tip = np.clip(normalized_px(task, tracked_px), -1, 1).astype(np.float32)
    return {
        "observation": np.append(tip, np.float32(np.clip(score, -1, 1))).astype(np.float32),
        "achieved_goal": tip,
        "desired_goal": np.clip(normalized_px(task, target_px), -1, 1).astype(np.float32),
    }


class GoalEnv(CTROCTEnv):
    """The positioning task as a goal-conditioned env (SB3's ``HerReplayBuffer`` works with it).

    Same task, actions, starts and ends as ``CTROCT-Coords-v1`` (see
    :class:`~ctr_oct_env.envs.coords.CoordsEnv`).

    ## Observation Space
    ``Dict``:

    - ``observation``: ``Box(float32, (3,))``: tracked tip (x, y) normalized to [-1, 1] and the
      NCC score;
    - ``achieved_goal``: ``Box(-1, 1, (2,), float32)``: the tracked tip, normalized;
    - ``desired_goal``: ``Box(-1, 1, (2,), float32)``: the target, normalized.

    ## Rewards
    The task's rule, as for every id (:meth:`ctr_oct_env.tasks.PositioningTask.reward`):
    :meth:`compute_reward` (batched) gives ``-0.001 · e + 10 · [e ≤ ξ]`` with e the distance in
    µm between achieved and desired goals over the task's axes, and ``-20`` instead where
    ``info["failure"]`` (lost track, out of field, solver failure). Use
    ``HerReplayBuffer(copy_info_dict=True)`` to keep failures in relabelled transitions. A step's
    reward is ``compute_reward(achieved_goal, desired_goal, info)`` of that step (e from the
    float32 goals, so it equals the Coords reward to float32 precision).
    """

    def _make_observation_space(self) -> gym.spaces.Dict:
        goal = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        obs = gym.spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
        return gym.spaces.Dict({"observation": obs, "achieved_goal": goal, "desired_goal": goal})

    def _observe(self, m: Measurement, errors: Errors) -> dict[str, np.ndarray]:
        return self.observe_tracker(self.task, self.config, m.tracked_px, self.target_px,
                                    errors.tracked_um, m.track.score)

    @classmethod
    def observe_tracker(cls, task: PositioningTask, config: EnvConfig, tracked_px: np.ndarray,
                        target_px: np.ndarray, tracked_error_um: np.ndarray, score: float,
                        image: np.ndarray | None = None) -> dict[str, np.ndarray]:
        return goal_observation(task, tracked_px, target_px, score)

    def compute_reward(
        self,
        achieved_goal: np.ndarray,
        desired_goal: np.ndarray,
        info: Mapping[str, Any] | Sequence[Mapping[str, Any]] | None,
    ) -> np.ndarray | float:
        """Reward of (batches of) goals, as documented above; ``info`` may be a dict or a list."""
        half_field_px = np.array([self.width_px, self.height_px]) / 2.0
        achieved_px = (np.asarray(achieved_goal, dtype=np.float64) + 1.0) * half_field_px
        desired_px = (np.asarray(desired_goal, dtype=np.float64) + 1.0) * half_field_px
        e = self.task.error_um(achieved_px, desired_px)
        error_um = np.hypot(e[..., 0], e[..., 1])
        return self.task.reward(error_um, failures(info, error_um.shape))

    def _reward(self, observation: Any, errors: Errors, reason: str | None) -> float:
        info = {"failure": is_failure(reason)}
        goals = observation["achieved_goal"], observation["desired_goal"]
        return float(self.compute_reward(*goals, info))


def failures(info: Any, shape: tuple[int, ...]) -> np.ndarray:
    """``info["failure"]`` of one info dict or a sequence of them, as a bool array."""
    if info is None:
        return np.zeros(shape, dtype=bool)
    if isinstance(info, Mapping):
        return np.full(shape, bool(info.get("failure", False)))
    return np.array([bool(i.get("failure", False)) for i in info]).reshape(shape)
