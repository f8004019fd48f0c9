"""``CTROCT3D-Coords-v1`` and ``CTROCT3D-Goal-v1``: 3-D positioning from the tracked tip."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from ctr_oct_env.envs.base3d import CTROCT3DEnv
from ctr_oct_env.envs.config import EnvConfig
from ctr_oct_env.envs.goal import failures
from ctr_oct_env.simulator import Measurement
from ctr_oct_env.tasks import Errors, PositioningTask, is_failure

FINE_ERROR_SCALE_UM = 200.0  # tanh scale of the fine error features, µm (as in 2-D)
OBS_LOW = np.array([-1] * 6 + [-2] * 3 + [-1] * 4, dtype=np.float32)


def normalized(task: PositioningTask, point: np.ndarray) -> np.ndarray:
    """[x_px, y_px, z_m] → [-1, 1]³ over the image and ± the volume's half depth."""
    p = np.asarray(point, dtype=np.float64)
    half = np.array([task.width_px / 2.0, task.height_px / 2.0,
                     task.config.volume_half_um * 1e-6])  # fmt: skip
    return (p - np.array([half[0], half[1], 0.0])) / half


def coords3d_observation(task: PositioningTask, tracked: np.ndarray, target: np.ndarray,
                         tracked_error_um: np.ndarray, score: float) -> np.ndarray:
    """The ``CTROCT3D-Coords-v1`` observation (13,) from tracker outputs (see the env doc):
    the tracked tip and the target [x_px, y_px, z_m], the tracked error (µm per axis) and the
    NCC score."""
    half_um = np.array([task.width_px, task.height_px]) / 2.0 * task.scale_um[:2]
    half_um = np.append(half_um, task.config.volume_half_um)
    v = np.concatenate([normalized(task, tracked), normalized(task, target),
                        tracked_error_um / half_um, np.tanh(tracked_error_um / FINE_ERROR_SCALE_UM),
                        [score]])  # fmt: skip
    return np.clip(v, OBS_LOW, -OBS_LOW).astype(np.float32)


class Coords3DEnv(CTROCT3DEnv):
    """Move the CTR tip, tracked in a small OCT C-scan, to a target point in the volume.

    ## Description
    The 3-D extension of the paper's task (docs/3d.md): the target is a point in the tissue
    volume; three joints are actuated (default α1, ρ2, ρ3, chosen by ``ctr-oct bench
    jointsets``; ``config={"joints": {"inputs": [...]}}`` picks others). Each step is
    one control iteration: one command, one C-scan of a few parallel B-scan slices around the
    last tracked tip, one 3-D NCC tracking update (:mod:`ctr_oct_env.tracking3d`).

    ## Action Space
    ``Box(-1, 1, (k,), float32)`` (k = 3 by default): increments of the actuated inputs, each
    scaled so that |a_j| = 1 moves the tip ``max_step_um`` at home (``env.scale``, rad or m),
    capped by the stages' velocity limit. Out-of-Box actions are clipped; NaN/inf or a wrong
    length raise ValueError.

    ## Observation Space
    ``Box(float32, (13,))``, from the tracker only:

    | index | value | range |
    | --- | --- | --- |
    | 0-2 | tracked tip (x, y, z): x, y over the image, z over ± ``volume_half_um`` | [-1, 1] |
    | 3-5 | target (x, y, z), normalized the same way | [-1, 1] |
    | 6-8 | error tip − target, µm, over the half field / half volume | [-2, 2] |
    | 9-11 | fine error tanh(e_µm / 200 µm) per axis | [-1, 1] |
    | 12 | NCC peak score of the best slice | [-1, 1] |

    ## Rewards
    The task's rule (:meth:`ctr_oct_env.tasks.PositioningTask.reward`) on the 3-D tracked error
    norm e (µm): ``-0.001 · e + 10 · [e ≤ ξ]``, ``-20`` on a failing step.

    ## Starting State
    Start and target drawn from ``self.np_random`` in the actuated inputs around home
    (:class:`~ctr_oct_env.tasks.Task3DConfig`), the tip in the field and within
    ``max_out_of_plane_um`` of the B-scan plane, the fiber ``surface_clearance_um`` above the
    episode's sample (no contact model), ≥ ``min_target_distance_um`` apart; the template is
    taken at the start: ``-v0`` in the slice through the true tip, ``-v1`` in the slice at the
    depth a search C-scan at the clicked (x, y) finds (its time charged to the episode; a search
    that sees no fiber starts the tracker lost, ``info["search_found"]``). The protocol
    ``task="xyz"`` (default) moves the target anywhere; ``"x"``, ``"y"``, ``"z"`` or ``"xy"``
    move it along those axes only (the others keep the start's), and only their error counts
    (observation, reward, ends, success), as the plane's 1-D protocols do.

    ## Episode End
    Terminated when the tracked 3-D error is within ξ (``"reached"``), on a lost track
    (``"lost"``), or on a solver failure (``"kinematics:..."``); ``-v0`` also when the true tip
    leaves the field or ± ``volume_half_um`` (``"out_of_volume"``, a failure), ``-v1`` never
    reads the true tip; truncated at 100 steps. ``info``: ``is_success`` (reached *and* the true
    error within ξ), ``error_um``,
    ``tracked_error_um``, per-axis ``error_xyz_um`` and ``tracked_error_xyz_um``, ``tip``,
    ``tracked``, ``target`` ([x_px, y_px, z_m]), ``score``, ``q``, ``bench_s`` (this
    iteration's stage motion + acquisition on the instrument, s), ``imaging_s``, ``motion_s``,
    ``episode_bench_s``, ``search_found``, ``failure``, and ``reason`` on an end.

    ## Arguments
    ``gym.make("CTROCT3D-Coords-v1", config=None, task=None, render_mode=None)``: ``config`` an
    :class:`~ctr_oct_env.envs.EnvConfig` of a volume (a mapping, a preset ``"default"`` /
    ``"randomized"`` of ``configs/env3d_*.yaml`` or a YAML path); ``task`` overrides
    ``config.task.task`` (``"xyz"``, ``"x"``, ``"y"``, ``"z"``, ``"xy"``).
    """

    def _make_observation_space(self) -> gym.spaces.Box:
        return gym.spaces.Box(OBS_LOW, -OBS_LOW, dtype=np.float32)

    def _observe(self, m: Measurement, errors: Errors) -> np.ndarray:
        return self.observe_tracker(self.task, self.config, m.tracked, self.target,
                                    errors.tracked_um, m.track.score, None)

    @classmethod
    def observe_tracker(cls, task: PositioningTask, config: EnvConfig, tracked_px: np.ndarray,
                        target_px: np.ndarray, tracked_error_um: np.ndarray, score: float,
                        image: np.ndarray | None = None) -> np.ndarray:
        """The observation from a bench tracker's outputs (the tracked tip and the target
        [x_px, y_px, z_m], the error per axis µm, the score; see :mod:`~ctr_oct_env.envs.base`)."""
        return coords3d_observation(task, tracked_px, target_px, tracked_error_um, score)


class Goal3DEnv(CTROCT3DEnv):
    """The 3-D task as a goal-conditioned env (SB3 ``HerReplayBuffer(copy_info_dict=True)``).

    Same task, actions, starts and ends as :class:`Coords3DEnv`.

    ## Observation Space
    ``Dict``: ``observation`` ``Box(-1, 1, (4,))`` (tracked tip normalized as in the Coords env,
    NCC score), ``achieved_goal`` ``Box(-1, 1, (3,))`` (the tracked tip), ``desired_goal``
    ``Box(-1, 1, (3,))`` (the target).

    ## Rewards
    :meth:`compute_reward` (batched): the task's rule on the µm distance between the goals,
    ``-20`` where ``info["failure"]``.
    """

    def _make_observation_space(self) -> gym.spaces.Dict:
        goal = gym.spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
        obs = gym.spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float32)
        return gym.spaces.Dict({"observation": obs, "achieved_goal": goal, "desired_goal": goal})

    def _observe(self, m: Measurement, errors: Errors) -> dict[str, np.ndarray]:
        return self.observe_tracker(self.task, self.config, m.tracked, self.target,
                                    errors.tracked_um, m.track.score, None)

    @classmethod
    def observe_tracker(cls, task: PositioningTask, config: EnvConfig, tracked_px: np.ndarray,
                        target_px: np.ndarray, tracked_error_um: np.ndarray, score: float,
                        image: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """The goal observation from a bench tracker's outputs (the tracked tip and the target
        [x_px, y_px, z_m], the score; see :mod:`~ctr_oct_env.envs.base`)."""
        tip = np.clip(normalized(task, tracked_px), -1, 1).astype(np.float32)
        return {
            "observation": np.append(tip, np.float32(np.clip(score, -1, 1))),
            "achieved_goal": tip,
            "desired_goal": np.clip(normalized(task, target_px), -1, 1).astype(np.float32),
        }

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray,
                       info: Mapping[str, Any] | Sequence[Mapping[str, Any]] | None
                       ) -> np.ndarray | float:
        half_um = np.array([self.width_px / 2.0 * self.task.scale_um[0],
                            self.height_px / 2.0 * self.task.scale_um[1],
                            self.config.task.volume_half_um])  # fmt: skip
        # the protocol's untested axes do not count, as in the error
        d = (np.asarray(achieved_goal, dtype=np.float64)
             - np.asarray(desired_goal, dtype=np.float64)) * half_um * self.task.config.axis_mask
        e = np.linalg.norm(d, axis=-1)
        failed = failures(info, e.shape)
        return self.task.reward(e if e.ndim else float(e),
                                      failed if e.ndim else bool(failed))

    def _reward(self, observation: Any, errors: Errors, reason: str | None) -> float:
        goals = observation["achieved_goal"], observation["desired_goal"]
        return float(self.compute_reward(*goals, {"failure": is_failure(reason)}))
