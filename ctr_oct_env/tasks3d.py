"""The 3-D positioning task: bring the tracked tip to a target point in the imaged volume.

The rules follow :mod:`ctr_oct_env.tasks` (the same reward function, failure rule, "reached"
and "lost" ends and success test, through a :class:`~ctr_oct_env.tasks.PositioningTask`), with
errors in 3-D: tip − target in µm along image X, image Y and the plane normal (the C-scan's
out-of-plane axis), and one more end, ``"out_of_volume"``, when the true tip leaves the field
of view or lies farther than ``volume_half_um`` from the B-scan plane (the volume the probe
can scan around it).

Starts and targets are drawn in the actuated inputs around home, each input within the range
that moves the tip ``tip_range_um`` at home (so inputs with slow tip motion get a wide range),
kept where the tip is in the field (``field_margin_px`` from the edges), within
``max_out_of_plane_um`` of the plane and with the fiber end's axis at least
``surface_clearance_um`` above the sample surface; the target is the tip of another such
configuration, at least ``min_target_distance_um`` from the start. The clearance exists
because the simulator has no tissue contact: a fiber pressed into a sample would deform it,
and the renderer would draw the fiber through it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from pydantic import Field, model_validator

from ctr_oct_env.config import StrictModel
from ctr_oct_env.joints import tip_jacobian
from ctr_oct_env.kinematics import KinematicsError
from ctr_oct_env.tasks import (
    OUT_OF_VOLUME,
    Errors,
    NoStartFound,
    PositioningTask,
    TaskConfig,
    is_failure,
)

if TYPE_CHECKING:
    from ctr_oct_env.joints import JointSet
    from ctr_oct_env.simulator import Measurement, Simulator

__all__ = ["Errors3D", "PositioningTask3D", "Task3DConfig"]


class Task3DConfig(StrictModel):
    """Starts, targets, tolerance and reward weights of the 3-D task."""

    tolerance_um: float = Field(30.0, gt=0, description="success radius ξ (3-D), µm")
    tip_range_um: float = Field(900.0, gt=0, description="input ranges: this tip motion at home")
    max_rotary_range_rad: float = Field(0.35, gt=0, description="cap of an angle's range, rad")
    max_linear_range_m: float = Field(15e-3, gt=0, description="cap of a translation's range, m")
    max_out_of_plane_um: float = Field(200.0, gt=0, description="starts/targets |z|, µm")
    volume_half_um: float = Field(400.0, gt=0, description="out_of_volume beyond this |z|, µm")
    min_target_distance_um: float = Field(150.0, ge=0, description="start-target distance, µm")
    surface_clearance_um: float = Field(
        170.0, ge=0,
        description="starts/targets: the fiber end's axis this far above the sample surface "
        "within ± this laterally, µm (the fiber's 120 µm radius plus 50 µm; 0 disables)",
    )
    field_margin_px: float = Field(40.0, ge=0, description="starts/targets this far from edges")
    max_tries: int = Field(500, ge=1, description="rejection-sampling budget per draw")
    error_weight_per_um: float = Field(1e-3, gt=0, description="dense reward: -w * error_um")
    success_bonus: float = Field(10.0, ge=0)
    failure_penalty: float = Field(20.0, ge=0, description="reward of a failing step: -this")

    @model_validator(mode="after")
    def _consistent(self) -> Task3DConfig:
        if self.min_target_distance_um and self.min_target_distance_um <= self.tolerance_um:
            raise ValueError(
                f"min_target_distance_um ({self.min_target_distance_um}) must exceed "
                f"tolerance_um ({self.tolerance_um}) or be 0"
            )
        if self.max_out_of_plane_um >= self.volume_half_um:
            raise ValueError(
                f"max_out_of_plane_um ({self.max_out_of_plane_um}) must be below "
                f"volume_half_um ({self.volume_half_um}): starts would end at once"
            )
        return self

    def rules(self) -> TaskConfig:
        """The 2-D rule set with this task's tolerance and reward weights."""
        return TaskConfig(tolerance_um=self.tolerance_um,
                          error_weight_per_um=self.error_weight_per_um,
                          success_bonus=self.success_bonus, failure_penalty=self.failure_penalty,
                          min_target_distance_um=0.0)  # fmt: skip


Errors3D = Errors  # the one Errors (ctr_oct_env.tasks), for one version


class PositioningTask3D:
    """The 3-D episode rules of one configuration on one image geometry (see the module doc)."""

    def __init__(self, config: Task3DConfig, imaging) -> None:
        self.config = config
        self.rules = PositioningTask(config.rules(), imaging)
        self.height_px, self.width_px = imaging.shape
        self.scale_um = np.array([*imaging.pixel_size_um, 1e6])  # px, px, m → µm

    def error_um(self, tip: np.ndarray, target: np.ndarray) -> np.ndarray:
        """(tip − target) in µm of [x_px, y_px, z_m] points; batched over leading axes."""
        return (np.asarray(tip, dtype=np.float64) - np.asarray(target)) * self.scale_um

    def errors(self, m: Measurement, target: np.ndarray) -> Errors:
        return Errors(self.error_um(m.tracked, target), self.error_um(m.tip, target))

    def in_volume(self, tip: np.ndarray) -> bool:
        return bool(self.rules.in_field(tip)
                    and abs(tip[2]) * 1e6 <= self.config.volume_half_um)  # fmt: skip

    def end_reason(self, m: Measurement, errors: Errors) -> str | None:
        if not self.in_volume(m.tip):
            return OUT_OF_VOLUME
        return self.rules.tracked_end_reason(m.track.lost, errors.tracked_norm_um)

    def step_reward(self, errors: Errors, reason: str | None) -> float:
        return float(self.rules.reward(errors.tracked_norm_um, is_failure(reason)))

    def is_success(self, reason: str | None, errors: Errors) -> bool:
        return self.rules.is_success(reason, errors)

    # -- starts and targets --
    def input_ranges(self, sim: Simulator, joints: JointSet) -> np.ndarray:
        """Half-range (k,) of each input (rad or m): ``tip_range_um`` of tip motion at home."""
        cfg = self.config
        sim.kinematics.reset()
        norms = np.linalg.norm(
            tip_jacobian(lambda q: self.error_um(sim.tip(q), np.zeros(3)), joints,
                         np.zeros(joints.k)), axis=0)
        caps = np.where(joints.rotary, cfg.max_rotary_range_rad, cfg.max_linear_range_m)
        return np.minimum(cfg.tip_range_um / np.maximum(norms, 1e-30), caps)

    def sample(self, sim: Simulator, joints: JointSet, rng: np.random.Generator, half: np.ndarray,
               surface_px: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Start joints (6,) and a reachable target [x_px, y_px, z_m] (see the module doc).

        ``surface_px`` (W,): the episode's sample surface row per column (None: no clearance
        test, as for a bench without a sample).
        """
        cfg = self.config
        _, start_tip, q_start = self._draw(sim, joints, rng, half, surface_px)
        for _ in range(cfg.max_tries):
            _, tip, _ = self._draw(sim, joints, rng, half, surface_px)
            if np.linalg.norm(self.error_um(start_tip, tip)) >= cfg.min_target_distance_um:
                return q_start, tip
        raise NoStartFound(
            f"no target at >= {cfg.min_target_distance_um} µm found in {cfg.max_tries} draws; "
            "widen task.tip_range_um or lower task.min_target_distance_um"
        )

    def clear_of_surface(self, tip: np.ndarray, surface_px: np.ndarray | None) -> bool:
        """Whether the tip [x_px, y_px, ...] is ``surface_clearance_um`` above the surface rows
        ``surface_px`` (W,) over the columns within that distance of it."""
        clearance = self.config.surface_clearance_um
        if surface_px is None or clearance == 0.0:
            return True
        px_x, px_y = self.scale_um[:2]
        x = round(float(tip[0]))
        reach = int(np.ceil(clearance / px_x))
        below = surface_px[max(x - reach, 0): x + reach + 1]
        return bool(below.size == 0 or tip[1] + clearance / px_y <= below.min())

    def _draw(self, sim: Simulator, joints: JointSet, rng: np.random.Generator, half: np.ndarray,
              surface_px: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        cfg = self.config
        margin = cfg.field_margin_px
        for _ in range(cfg.max_tries):
            u = rng.uniform(-half, half)
            q = joints.q(u)
            if not sim.robot.is_within_limits(q):
                continue
            try:
                sim.kinematics.reset()
                tip = sim.tip(q)
            except KinematicsError:
                continue
            inside = (margin <= tip[0] < self.width_px - margin
                      and margin <= tip[1] < self.height_px - margin)  # fmt: skip
            if (inside and abs(tip[2]) * 1e6 <= cfg.max_out_of_plane_um
                    and self.clear_of_surface(tip, surface_px)):
                return u, tip, q
        raise NoStartFound(
            f"no configuration with the tip in the volume and {cfg.surface_clearance_um} µm "
            f"above the sample found in {cfg.max_tries} draws; check the probe pose, narrow "
            "task.tip_range_um or lower task.surface_clearance_um"
        )
