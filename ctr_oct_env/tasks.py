"""The paper's positioning task: bring the tracked tip to a target picked in the B-scan.

:class:`PositioningTask` owns the episode rules, and every consumer (the envs, the servo's
Table II, the evaluation harness) uses them from here:

- **starts and targets** (:meth:`~PositioningTask.sample`): drawn in the 2-DOF task space
  (α3, ρ) around home, kept only where the tip is in the field of view and in the imaged slab;
- **errors** (:meth:`~PositioningTask.errors`): tip − target in µm along image (X, Y), from the
  tracker (what the agent observes and is rewarded on) and from the simulator (what success is
  judged on);
- **ends** (:meth:`~PositioningTask.end_reason`): ``"reached"`` when the *tracked* error is within
  ξ, ``"lost"``, ``"out_of_field"``, or ``"kinematics:<why>"`` on a solver failure;
- **failure** (:func:`is_failure`): lost, out of field and solver failures;
- **reward** (:meth:`~PositioningTask.reward`): ``-w·e + bonus·[e ≤ ξ]`` on the tracked error,
  and ``-failure_penalty`` instead on a failing step, for every env id;
- **success** (:meth:`~PositioningTask.is_success`): ended "reached" *and* the true error ≤ ξ.

Three protocols (paper Section V): the target displaced along image X only (``"x"``), along
image Y only (``"y"``), or anywhere in the plane (``"xy"``). In the 1-D protocols only the error
along the tested axis counts, for the reward, for success and for the servo's stop test, as in
Table II. Image X and Y have different pixel sizes (6.0 and 10.1 µm/px by default).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

import numpy as np
from pydantic import Field, model_validator

from ctr_oct_env.config import StrictModel
from ctr_oct_env.kinematics import KinematicsError

if TYPE_CHECKING:
    from ctr_oct_env.oct import ImagingConfig
    from ctr_oct_env.simulator import Measurement, Simulator

TaskName = Literal["x", "y", "xy"]
TASKS: tuple[TaskName, ...] = ("x", "y", "xy")

REACHED = "reached"
LOST = "lost"
OUT_OF_FIELD = "out_of_field"
OUT_OF_VOLUME = "out_of_volume"  # the 3-D task (ctr_oct_env.tasks3d): the tip left the volume
SOLVER_FAILURE_PREFIX = "kinematics:"  # + KinematicsError.reason: "no_convergence", "snapping"


def is_failure(reason: str | None) -> bool:
    """The one failure rule: a lost track, the tip out of the field (or, in 3-D, the volume), or
    a solver failure."""
    return reason is not None and (
        reason in (LOST, OUT_OF_FIELD, OUT_OF_VOLUME) or reason.startswith(SOLVER_FAILURE_PREFIX)
    )


def solver_failure(err: KinematicsError) -> str:
    """The end reason of a failed kinematics solve."""
    return f"{SOLVER_FAILURE_PREFIX}{err.reason}"



class NoStartFound(RuntimeError):
    """No start or target satisfied the task's rules within ``max_tries`` draws: the simulator
    (its probe pose, robot or sample) leaves too little of the workspace in view."""

class TaskConfig(StrictModel):
    """Start and target sampling, success tolerance and reward weights."""

    task: TaskName = "xy"
    tolerance_um: float = Field(30.0, gt=0, description="success radius ξ, µm")
    alpha3_range_rad: float = Field(0.35, gt=0, description="starts/targets: |α3 - home| ≤ this")
    rho_range_m: float = Field(1.2e-3, gt=0, description="starts/targets: |ρ - home| ≤ this, m")
    min_target_distance_um: float = Field(150.0, ge=0, description="start-target distance, µm")
    field_margin_px: float = Field(40.0, ge=0, description="starts/targets this far from edges")
    max_out_of_plane_m: float = Field(40e-6, gt=0, description="starts/targets |out-of-plane|")
    max_tries: int = Field(500, ge=1, description="rejection-sampling budget per draw")
    error_weight_per_um: float = Field(1e-3, gt=0, description="dense reward: -w * error_um")
    success_bonus: float = Field(10.0, ge=0)
    failure_penalty: float = Field(20.0, ge=0, description="reward of a failing step: -this")

    @model_validator(mode="after")
    def _tolerance_below_distance(self) -> TaskConfig:
        if self.min_target_distance_um and self.min_target_distance_um <= self.tolerance_um:
            raise ValueError(
                f"min_target_distance_um ({self.min_target_distance_um}) must exceed "
                f"tolerance_um ({self.tolerance_um}) or be 0"
            )
        return self

    @property
    def axis_mask(self) -> np.ndarray:
        """Which image axes (X, Y) count in the error."""
        return np.array([self.task != "y", self.task != "x"], dtype=bool)


@dataclass(frozen=True)
class Errors:
    """Tip − target of one measurement, µm: along image (X, Y) in a plane (the untested axis
    zeroed), along image X, Y and the plane normal in a volume.

    The norms are ``np.hypot`` of two components and ``np.linalg.norm`` of three, the same
    arithmetic one row at a time and batched.
    """

    tracked_um: np.ndarray  # from the NCC tracker: what observations and rewards use
    true_um: np.ndarray  # from the simulator: what success and reports use
    tracked_norm_um: float = field(init=False)
    true_norm_um: float = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "tracked_norm_um", norm_um(self.tracked_um))
        object.__setattr__(self, "true_norm_um", norm_um(self.true_um))


def norm_um(error_um: np.ndarray) -> float:
    """|error| of an (X, Y) or (X, Y, Z) error in µm."""
    if len(error_um) == 2:
        return float(np.hypot(error_um[0], error_um[1]))
    return float(np.linalg.norm(error_um))


class PositioningTask:
    """The episode rules of one task configuration on one image geometry (see the module doc)."""

    def __init__(self, config: TaskConfig, imaging: ImagingConfig) -> None:
        self.config = config
        self.height_px, self.width_px = imaging.shape
        self.pixel_size_um = np.asarray(imaging.pixel_size_um, dtype=np.float64)
        self._mask = config.axis_mask

    # -- errors --
    def error_um(self, xy_px: np.ndarray, target_px: np.ndarray) -> np.ndarray:
        """``xy_px - target_px`` in µm, untested axis zeroed; batched over leading axes."""
        diff = np.asarray(xy_px, dtype=np.float64)[..., :2] - np.asarray(target_px)[..., :2]
        return diff * self.pixel_size_um * self._mask

    def errors(self, m: Measurement, target_px: np.ndarray) -> Errors:
        """Tracked and true errors of one measurement (one array operation for both)."""
        both = np.array([[m.track.x_px, m.track.y_px], [m.tip[0], m.tip[1]]])
        e = (both - target_px[:2]) * self.pixel_size_um * self._mask
        return Errors(e[0], e[1])

    # -- ends, failure, reward, success --
    def in_field(self, tip_px: np.ndarray) -> bool:
        x, y = tip_px[0], tip_px[1]
        return bool(0.0 <= x < self.width_px and 0.0 <= y < self.height_px)

    def end_reason(self, m: Measurement, errors: Errors) -> str | None:
        """Why the episode ends after measurement ``m`` (None: it goes on)."""
        if not self.in_field(m.tip):
            return OUT_OF_FIELD
        return self.tracked_end_reason(m.track.lost, errors.tracked_norm_um)

    def tracked_end_reason(self, lost: bool, tracked_error_um: float) -> str | None:
        """The ends a bench controller knows from the tracker alone: ``"lost"``, ``"reached"``.

        ``tracked_error_um`` is the norm of :meth:`error_um` of the tracked tip (µm). The third
        end, the tip out of the field, needs the true tip: only the simulator knows it.
        """
        if lost:
            return LOST
        return REACHED if tracked_error_um <= self.config.tolerance_um else None

    def reward(
        self, tracked_error_um: np.ndarray | float, failed: np.ndarray | bool = False
    ) -> np.ndarray | float:
        """``-w·e + bonus·[e ≤ ξ]``, or ``-failure_penalty`` where ``failed``; batched."""
        cfg = self.config
        if isinstance(tracked_error_um, float) and isinstance(failed, bool):  # one step, fast
            if failed:
                return -cfg.failure_penalty
            bonus = cfg.success_bonus if tracked_error_um <= cfg.tolerance_um else 0.0
            return -cfg.error_weight_per_um * tracked_error_um + bonus
        e = np.asarray(tracked_error_um, dtype=np.float64)
        dense = -cfg.error_weight_per_um * e + cfg.success_bonus * (e <= cfg.tolerance_um)
        r = np.where(np.asarray(failed, dtype=bool), -cfg.failure_penalty, dense)
        return r if r.ndim else float(r)

    def step_reward(self, errors: Errors, reason: str | None) -> float:
        return float(self.reward(errors.tracked_norm_um, is_failure(reason)))

    def is_success(self, reason: str | None, errors: Errors) -> bool:
        """Ended "reached" on the tracked error *and* the true error within ξ."""
        return reason == REACHED and errors.true_norm_um <= self.config.tolerance_um

    # -- starts and targets --
    def sample(self, sim: Simulator, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Start joints with the tip in the field and the imaged slab; a reachable target (px).

        The target is the tip of another such configuration, moved along the protocol's axes
        only, at least ``min_target_distance_um`` from the start.
        """
        cfg = self.config
        home = sim.robot.task_from_q(sim.robot.q_home)
        start_task, start_tip = self._draw_valid(sim, rng, home, free=(True, True))
        free = {"x": (False, True), "y": (True, False), "xy": (True, True)}[cfg.task]
        for _ in range(cfg.max_tries):
            _, tip = self._draw_valid(sim, rng, start_task, free=free, center=home)
            target = np.where(self._mask, tip[:2], start_tip[:2])
            if np.linalg.norm(self.error_um(start_tip, target)) >= cfg.min_target_distance_um:
                return sim.robot.q_from_task(*start_task), target
        raise NoStartFound(
            f"no target at >= {cfg.min_target_distance_um} µm found in {cfg.max_tries} draws; "
            "widen task.alpha3_range_rad / task.rho_range_m or lower min_target_distance_um"
        )

    def _draw_valid(
        self,
        sim: Simulator,
        rng: np.random.Generator,
        base: np.ndarray,
        free: tuple[bool, bool],
        center: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Task joints (α3, ρ) drawn around ``center`` on the ``free`` axes (else ``base``)."""
        cfg = self.config
        center = base if center is None else center
        half = np.array([cfg.alpha3_range_rad, cfg.rho_range_m])
        margin = cfg.field_margin_px
        for _ in range(cfg.max_tries):
            task = np.where(free, center + rng.uniform(-half, half), base)
            q = sim.robot.q_from_task(*task)
            if not sim.robot.is_within_limits(q):
                continue
            try:
                sim.kinematics.reset()  # cold solves: sampling is not a continuation
                tip = sim.tip_pixel(q)
            except KinematicsError:
                continue
            inside = (
                margin <= tip[0] < self.width_px - margin
                and margin <= tip[1] < self.height_px - margin
            )
            if inside and abs(tip[2]) <= cfg.max_out_of_plane_m:
                return task, tip
        raise NoStartFound(
            f"no configuration with the tip in the field found in {cfg.max_tries} draws; "
            "check the probe pose or narrow task.alpha3_range_rad / task.rho_range_m"
        )
