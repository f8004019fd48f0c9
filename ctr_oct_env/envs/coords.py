"""``CTROCT-Coords-v1``: positioning from NCC-tracked tip coordinates."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from numba import njit

from ctr_oct_env.envs.base import CTROCTEnv
from ctr_oct_env.envs.config import EnvConfig
from ctr_oct_env.simulator import Measurement
from ctr_oct_env.tasks import Errors, PositioningTask

FINE_ERROR_SCALE_UM = 200.0  # tanh scale of the fine error features, µm
OBS_LOW = np.array([-1, -1, -1, -1, -2, -2, -1, -1, -1], dtype=np.float32)


def normalized_px(task: PositioningTask, xy_px: np.ndarray) -> np.ndarray:
    """Image px (x, y) → [-1, 1] over the image; batched over leading axes."""
    return 2.0 * np.asarray(xy_px, dtype=np.float64) / (task.width_px, task.height_px) - 1.0


def tolerance_feature(tolerance_um: float) -> float:
    """The observed ξ: log10(ξ / 10 µm), 1-100 µm onto [-1, 1] (clipped there)."""
    return min(max(float(np.log10(tolerance_um / 10.0)), -1.0), 1.0)


def coords_observation(
    task: PositioningTask,
    tracked_px: np.ndarray,
    target_px: np.ndarray,
    tracked_error_um: np.ndarray,
    score: np.ndarray | float,
) -> np.ndarray:
    """The ``CTROCT-Coords-v1`` observation from tracker outputs (batched over leading axes);
    with ``task.config.observe_tolerance`` one more entry, :func:`tolerance_feature` of the
    episode's ξ.

    ``tracked_error_um`` is ``task.error_um(tracked_px, target_px)``; a bench controller builds
    the same observation from the same tracker outputs.
    """
    obs = _coords(task, tracked_px, target_px, tracked_error_um, score)
    if not task.config.observe_tolerance:
        return obs
    xi = np.full((*obs.shape[:-1], 1), tolerance_feature(task.tolerance_um), dtype=np.float32)
    return np.concatenate([obs, xi], axis=-1)


def _coords(task: PositioningTask, tracked_px: np.ndarray, target_px: np.ndarray,
            tracked_error_um: np.ndarray, score: np.ndarray | float) -> np.ndarray:
    err = np.asarray(tracked_error_um, dtype=np.float64)
    if err.ndim == 1:  # one env: skip the broadcasting below
        out = np.empty((1, OBS_LOW.shape[0]), dtype=np.float32)
        _coords_rows(np.asarray(tracked_px, dtype=np.float64).reshape(1, 2),
                     np.asarray(target_px, dtype=np.float64).reshape(1, 2), err.reshape(1, 2),
                     np.array([score], dtype=np.float64), float(task.width_px),
                     float(task.height_px), task.pixel_size_um, out)  # fmt: skip
        return out[0]
    rows = err.reshape(-1, 2)
    out = np.empty((rows.shape[0], OBS_LOW.shape[0]), dtype=np.float32)
    _coords_rows(
        np.broadcast_to(np.asarray(tracked_px, dtype=np.float64), err.shape).reshape(-1, 2),
        np.broadcast_to(np.asarray(target_px, dtype=np.float64), err.shape).reshape(-1, 2),
        rows,
        np.broadcast_to(np.asarray(score, dtype=np.float64), err.shape[:-1]).reshape(-1),
        float(task.width_px),
        float(task.height_px),
        task.pixel_size_um,
        out,
    )
    return out.reshape(*err.shape[:-1], OBS_LOW.shape[0])


@njit(cache=True)
def _coords_rows(tracked, target, err, score, width, height, pixel_um, out) -> None:
    """Rows of the observation (see the class docstring), clipped to the space, float32."""
    half_x, half_y = pixel_um[0] * width / 2.0, pixel_um[1] * height / 2.0
    for i in range(err.shape[0]):
        v = (
            2.0 * tracked[i, 0] / width - 1.0,
            2.0 * tracked[i, 1] / height - 1.0,
            2.0 * target[i, 0] / width - 1.0,
            2.0 * target[i, 1] / height - 1.0,
            err[i, 0] / half_x,
            err[i, 1] / half_y,
            np.tanh(err[i, 0] / FINE_ERROR_SCALE_UM),
            np.tanh(err[i, 1] / FINE_ERROR_SCALE_UM),
            score[i],
        )
        for k in range(9):
            out[i, k] = min(max(v[k], OBS_LOW[k]), -OBS_LOW[k])


class CoordsEnv(CTROCTEnv):
    """Move the CTR tip, tracked in OCT B-scans, to a target picked in the image.

    ## Description
    The paper's task (Baran et al., Sections IV-V): a 3-tube concentric tube robot carries a
    240 µm capillary fiber; an OCT probe above it (eye-to-hand) images a 3.0 mm × 3.54 mm B-scan
    (500 × 350 px) through the tip and a fruit sample below. Two joints are actuated, the inner
    tube's rotation α3 and the joint translation ρ2 = ρ3. One step is one control iteration of
    the paper: one command, one B-scan, one NCC tracking update.

    ## Action Space
    ``Box(-1, 1, (2,), float32)``: (Δα3, Δρ) as fractions of ``joints.step`` (0.05 rad, 100 µm),
    added to the last command (:meth:`ctr_oct_env.joints.JointSet.command`). Out-of-Box actions
    are clipped; NaN/inf raise ValueError.
    The OWIS stage model (microsteps, drive error, backlash, hysteresis, scatter, limits) sits
    between the command and the tubes.

    ## Observation Space
    ``Box(float32, (9,))``, from the tracker only (never the simulator's ground truth):

    | index | value | range |
    | --- | --- | --- |
    | 0-1 | tracked tip (x, y), normalized to [-1, 1] over the image | [-1, 1] |
    | 2-3 | target (x, y), normalized | [-1, 1] |
    | 4-5 | error tip - target (x, y), normalized (0 on the untested axis of 1-D tasks) | [-2, 2] |
    | 6-7 | fine error tanh(e_µm / 200 µm) per axis | [-1, 1] |
    | 8 | NCC peak score of the last tracking update | [-1, 1] |
    | 9 | only with ``task.observe_tolerance``: the episode's ξ, log10(ξ / 10 µm) | [-1, 1] |

    ``task.tolerance_range_um = [low, high]`` draws each episode's ξ log-uniformly from that
    range at reset (training one agent for every tolerance, with ``observe_tolerance``); at
    ``gym.make`` a user then picks ξ by ``task.tolerance_um`` without retraining.

    ## Rewards
    ``-0.001 · e`` per step with e the tracked error in µm (norm over the tested axes), plus
    ``+10`` when e ≤ ξ (``task.tolerance_um``, 30 µm). A failing step (track lost, tip out of the
    field, solver failure) pays ``-20`` instead. All weights are ``task`` config values; the rule
    is :meth:`ctr_oct_env.tasks.PositioningTask.reward`, the same for every env id.

    ## Starting State
    Start and target are drawn from ``self.np_random`` in the task space around the home
    configuration (|Δα3| ≤ 0.35 rad, |Δρ| ≤ 1.2 mm) with the tip in the field and the imaged
    slab; the target is the image of such a reachable configuration, ≥ 150 µm from the start,
    moved along X only (``task="x"``), Y only (``"y"``) or both (``"xy"``). With
    ``task.surface_clearance_um`` set (0, off, by default; the volume's 170 µm) both keep the
    fiber that far above the episode's sample, as in a volume. The tracker's template is taken
    at the start, as the operator does.

    ## Episode End
    Terminated when the tracked error is within ξ (``reason="reached"``: what a bench controller
    can know), on a lost track (``"lost"``) or when the kinematics fails
    (``"kinematics:no_convergence"`` / ``"kinematics:snapping"``); ``-v0`` also ends when the true
    tip leaves the field of view (``"out_of_field"``, a failure), ``-v1`` never reads the true
    tip (a tip that leaves the field is lost by the tracker). Truncated by the TimeLimit (100
    steps by default).
    ``info["is_success"]`` is true only if the episode ended "reached" *and* the true error
    (``info["error_um"]``, from the simulator) is within ξ, so success rates are never flattered
    by tracking bias.
    ``info`` always has ``is_success``, ``error_um``, ``tracked_error_um``, ``tip_px``,
    ``tracked_px``, ``target_px``, ``q``, ``score``, ``failure``
    (:func:`ctr_oct_env.tasks.is_failure` of the end reason), the bench time as in the 3-D ids
    (``bench_s``: this iteration's stage motion at ``sim.speeds`` plus one B-scan at 25 frames/s;
    ``motion_s``, ``imaging_s``, ``episode_bench_s``; ``-v1`` charges the reset's frame to it),
    and ``reason`` on an end.

    ## Arguments
    ``gym.make("CTROCT-Coords-v1", config=None, task=None, render_mode=None)``: ``config`` is an
    :class:`~ctr_oct_env.envs.EnvConfig`, a mapping of overrides, a preset name (``"default"``,
    ``"randomized"``, ``"rigid"``) or a YAML path; ``task`` overrides
    ``config.task.task``; ``render_mode="rgb_array"`` draws the target, tracked tip and trail.
    """

    tolerance_task = True
    def _make_observation_space(self) -> gym.spaces.Box:
        low = OBS_LOW
        if self.config.task.observe_tolerance:
            low = np.append(OBS_LOW, np.float32(-1.0))
        return gym.spaces.Box(low, -low, dtype=np.float32)

    def _observe(self, m: Measurement, errors: Errors) -> np.ndarray:
        return self.observe_tracker(self.task, self.config, m.tracked_px, self.target_px,
                                    errors.tracked_um, m.track.score)

    @classmethod
    def observe_tracker(cls, task: PositioningTask, config: EnvConfig, tracked_px: np.ndarray,
                        target_px: np.ndarray, tracked_error_um: np.ndarray, score: float,
                        image: np.ndarray | None = None) -> np.ndarray:
        return coords_observation(task, tracked_px, target_px, tracked_error_um, score)
