"""The positioning task: bring the tracked tip to a target, in the B-scan or in a volume.

:class:`PositioningTask` owns the episode rules of every id, over the axes of its config's
``task``: ``"x"``, ``"y"``, ``"xy"`` (:class:`TaskConfig`, the paper's plane) or ``"xyz"`` and
its subsets ``"x"``, ``"y"``, ``"z"``, ``"xy"`` (:class:`Task3DConfig`, the volume of the 3-D
ids); both configs share one set of rule and reward fields (:class:`TaskRules`). Every consumer
(the envs, the servo's Table II, the evaluation harness, the bench bridge) uses the rules from
here:

- **starts and targets** (:meth:`~PositioningTask.sample`): drawn in the 2-DOF task space
  (α3, ρ) around home, kept only where the tip is in the field of view and in the imaged slab;
- **errors** (:meth:`~PositioningTask.errors`): tip − target in µm along image (X, Y), from the
  tracker (what the agent observes and is rewarded on) and from the simulator (what success is
  judged on);
- **ends** (:meth:`~PositioningTask.end_reason`): ``"reached"`` when the *tracked* error is within
  ξ, ``"lost"``, ``"out_of_field"`` (in a volume ``"out_of_volume"``: the tip left the field or
  ± ``volume_half_um`` of the plane), or ``"kinematics:<why>"`` on a solver failure;
- **failure** (:func:`is_failure`): lost, out of field and solver failures;
- **reward** (:meth:`~PositioningTask.reward`): ``-w·e + bonus·[e ≤ ξ]`` on the tracked error,
  and ``-failure_penalty`` instead on a failing step, for every env id;
- **success** (:meth:`~PositioningTask.is_success`): ended "reached" *and* the true error ≤ ξ.

Three protocols in the plane (paper Section V): the target displaced along image X only
(``"x"``), along image Y only (``"y"``), or anywhere in the plane (``"xy"``); in the volume the
target is a point anywhere (``"xyz"``), the error has a third axis, the plane's normal (µm), and
the same protocols restrict it to the named axes (``"x"``, ``"y"``, ``"z"``, ``"xy"``: the
target is the start moved along those axes only, to where a reachable configuration's tip is).
In a protocol that tests fewer axes only the error along the tested ones counts, for the reward,
for success and for the servo's stop test, as in Table II. Image X and Y have different pixel
sizes (6.0 and 10.1 µm/px by default).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar, Literal

import numpy as np
from pydantic import Field, SerializerFunctionWrapHandler, model_serializer, model_validator

from ctr_oct_env.config import StrictModel
from ctr_oct_env.joints import JointSet, paper_joint_set, tip_jacobian
from ctr_oct_env.kinematics import KinematicsError

if TYPE_CHECKING:
    from ctr_oct_env.oct import ImagingConfig
    from ctr_oct_env.simulator import Measurement, Simulator

TaskName = Literal["x", "y", "xy"]
TASKS: tuple[TaskName, ...] = ("x", "y", "xy")  # the plane's protocols
VolumeTaskName = Literal["x", "y", "z", "xy", "xyz"]
VOLUME_TASKS: tuple[VolumeTaskName, ...] = ("xyz", "x", "y", "z", "xy")  # the volume's

REACHED = "reached"
LOST = "lost"
OUT_OF_FIELD = "out_of_field"
OUT_OF_VOLUME = "out_of_volume"  # the volume task ("xyz"): the tip left the volume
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

class TaskRules(StrictModel):
    """The rules and reward weights every task shares (one definition for plane and volume).

    ``surface_clearance_um`` keeps starts and targets clear of the episode's sample (the
    simulator has no tissue contact: a fiber pressed into a sample would deform it, and the
    renderer would draw the fiber through it); the episode's sample is then drawn before its
    start. On in a volume (170 µm); off (0) in the plane, whose ids draw their sample after the
    start: on by default there it would change their starts and random streams, a behaviour
    change for a new env version.
    """

    tolerance_um: float = Field(30.0, gt=0, description="success radius ξ, µm")
    min_target_distance_um: float = Field(150.0, ge=0, description="start-target distance, µm")
    field_margin_px: float = Field(40.0, ge=0, description="starts/targets this far from edges")
    max_tries: int = Field(500, ge=1, description="rejection-sampling budget per draw")
    error_weight_per_um: float = Field(1e-3, gt=0, description="dense reward: -w * error_um")
    success_bonus: float = Field(10.0, ge=0)
    failure_penalty: float = Field(20.0, ge=0, description="reward of a failing step: -this")
    true_tip_ends: bool = Field(
        True, description="the true tip leaving the field (or the volume) ends the episode as "
        "a failure (-v0); False: only what a bench can see ends it (-v1)",
    )
    tolerance_range_um: tuple[float, float] | None = Field(
        None, description="each episode's ξ drawn log-uniformly from [low, high] µm at reset "
        "(training one agent for every tolerance); None: tolerance_um in every episode",
    )
    observe_tolerance: bool = Field(
        False, description="the Coords observation ends with the episode's ξ, log-scaled "
        "(log10(ξ / 10 µm), 1-100 µm onto [-1, 1]): one agent, ξ chosen at gym.make",
    )
    surface_clearance_um: float = Field(
        0.0,
        ge=0,
        description="starts/targets: the fiber end's axis this far above the sample surface "
        "within ± this laterally, µm (0: off, the plane's default)",
    )

    @model_validator(mode="after")
    def _tolerance_below_distance(self) -> TaskRules:
        widest = self.tolerance_um
        if self.tolerance_range_um is not None:
            lo, hi = self.tolerance_range_um
            if not 0 < lo < hi:
                raise ValueError(f"tolerance_range_um {[lo, hi]}: give [low, high] µm with "
                                 "0 < low < high")  # fmt: skip
            widest = max(hi, widest)
        if self.min_target_distance_um and self.min_target_distance_um <= widest:
            raise ValueError(
                f"min_target_distance_um ({self.min_target_distance_um}) must exceed "
                f"tolerance_um ({widest}, the widest ξ) or be 0"
            )
        return self

    AXES: ClassVar[str] = "xy"  # the error's axes: image X, Y (and the plane normal z)

    @property
    def axis_mask(self) -> np.ndarray:
        """Which axes count in the error: image (X, Y), and the plane normal in a volume."""
        task = self.task  # type: ignore[attr-defined]
        return np.array([axis in task for axis in self.AXES], dtype=bool)


class TaskConfig(TaskRules):
    """The paper's task in the B-scan plane: the protocol, and starts and targets drawn in the
    task space (α3, ρ2 = ρ3) around home."""

    task: TaskName = "xy"
    alpha3_range_rad: float = Field(0.35, gt=0, description="starts/targets: |α3 - home| ≤ this")
    rho_range_m: float = Field(1.2e-3, gt=0, description="starts/targets: |ρ - home| ≤ this, m")
    max_out_of_plane_m: float = Field(40e-6, gt=0, description="starts/targets |out-of-plane|")

    def in_slab(self, z_m: float) -> bool:
        """A start or target this far out of the plane (m) is allowed."""
        return abs(z_m) <= self.max_out_of_plane_m

    @model_serializer(mode="wrap")
    def _dump(self, handler: SerializerFunctionWrapHandler) -> dict[str, Any]:
        # off, the clearance is left out of a dump: dumped configs (and the benchmark's run
        # fingerprints of them) stay those of before the plane had the field
        data = handler(self)
        if self.surface_clearance_um == 0.0:
            data.pop("surface_clearance_um", None)
        return data


class Task3DConfig(TaskRules):
    """The task in the volume: a target point anywhere; starts and targets drawn in the actuated
    inputs, each within the range that moves the tip ``tip_range_um`` at home (inputs with slow
    tip motion get a wide range), within ``max_out_of_plane_um`` of the plane and with the fiber
    end's axis ``surface_clearance_um`` above the sample surface (on by default here, see
    :class:`TaskRules`)."""

    AXES: ClassVar[str] = "xyz"

    task: VolumeTaskName = "xyz"
    tip_range_um: float = Field(900.0, gt=0, description="input ranges: this tip motion at home")
    max_rotary_range_rad: float = Field(0.35, gt=0, description="cap of an angle's range, rad")
    max_linear_range_m: float = Field(15e-3, gt=0, description="cap of a translation's range, m")
    max_out_of_plane_um: float = Field(200.0, gt=0, description="starts/targets |z|, µm")
    volume_half_um: float = Field(400.0, gt=0, description="out_of_volume beyond this |z|, µm")
    surface_clearance_um: float = Field(
        170.0, ge=0,
        description="starts/targets: the fiber end's axis this far above the sample surface "
        "within ± this laterally, µm (the fiber's 120 µm radius plus 50 µm; 0: off)",
    )

    @model_validator(mode="after")
    def _slab_inside_volume(self) -> Task3DConfig:
        if self.max_out_of_plane_um >= self.volume_half_um:
            raise ValueError(
                f"max_out_of_plane_um ({self.max_out_of_plane_um}) must be below "
                f"volume_half_um ({self.volume_half_um}): starts would end at once"
            )
        return self

    def in_slab(self, z_m: float) -> bool:
        """A start or target this far out of the plane (m) is allowed."""
        return abs(z_m) * 1e6 <= self.max_out_of_plane_um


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

    def __init__(self, config: TaskConfig | Task3DConfig, imaging: ImagingConfig) -> None:
        self.config = config
        self.volume = isinstance(config, Task3DConfig)
        self.height_px, self.width_px = imaging.shape
        self.pixel_size_um = np.asarray(imaging.pixel_size_um, dtype=np.float64)
        # µm per unit of a point's coordinates: px, px (and m out of plane in a volume)
        self.scale_um = np.append(self.pixel_size_um, 1e6) if self.volume else self.pixel_size_um
        self._axes = len(self.scale_um)
        self._mask = config.axis_mask
        self.tolerance_um = config.tolerance_um  # the episode's ξ, µm (see draw_tolerance)

    def draw_tolerance(self, rng: np.random.Generator) -> float:
        """The episode's ξ (µm): log-uniform over ``tolerance_range_um`` (one draw from
        ``rng``), else ``tolerance_um`` (no draw)."""
        span = self.config.tolerance_range_um
        if span is not None:
            self.tolerance_um = float(np.exp(rng.uniform(np.log(span[0]), np.log(span[1]))))
        return self.tolerance_um

    @property
    def rules(self) -> PositioningTask:
        """The task itself (the 3-D task of earlier versions delegated its rules to a 2-D one)."""
        return self

    # -- errors --
    def error_um(self, point: np.ndarray, target: np.ndarray) -> np.ndarray:
        """``point - target`` in µm over the task's axes, untested axis zeroed; points are
        [x_px, y_px] or [x_px, y_px, z_m]; batched over leading axes."""
        n = self._axes
        diff = np.asarray(point, dtype=np.float64)[..., :n] - np.asarray(target)[..., :n]
        return diff * self.scale_um * self._mask

    def errors(self, m: Measurement, target: np.ndarray) -> Errors:
        """Tracked and true errors of one measurement (one array operation for both)."""
        if self.volume:
            return Errors(self.error_um(m.tracked, target), self.error_um(m.tip, target))
        both = np.array([[m.track.x_px, m.track.y_px], [m.tip[0], m.tip[1]]])
        e = (both - target[:2]) * self.pixel_size_um * self._mask
        return Errors(e[0], e[1])

    # -- ends, failure, reward, success --
    def in_field(self, tip_px: np.ndarray) -> bool:
        x, y = tip_px[0], tip_px[1]
        return bool(0.0 <= x < self.width_px and 0.0 <= y < self.height_px)

    def in_volume(self, tip: np.ndarray) -> bool:
        """In the field and within ± ``volume_half_um`` of the plane (a volume task's)."""
        return bool(self.in_field(tip) and abs(tip[2]) * 1e6 <= self.config.volume_half_um)

    def end_reason(self, m: Measurement, errors: Errors) -> str | None:
        """Why the episode ends after measurement ``m`` (None: it goes on). With
        ``true_tip_ends`` off (-v1) only the tracker's ends: ``m.tip`` is not read."""
        if not self.config.true_tip_ends:
            return self.tracked_end_reason(m.track.lost, errors.tracked_norm_um)
        if self.volume:
            if not self.in_volume(m.tip):
                return OUT_OF_VOLUME
        elif not self.in_field(m.tip):
            return OUT_OF_FIELD
        return self.tracked_end_reason(m.track.lost, errors.tracked_norm_um)

    def tracked_end_reason(self, lost: bool, tracked_error_um: float) -> str | None:
        """The ends a bench controller knows from the tracker alone: ``"lost"``, ``"reached"``.

        ``tracked_error_um`` is the norm of :meth:`error_um` of the tracked tip (µm). The third
        end, the tip out of the field, needs the true tip: only the simulator knows it.
        """
        if lost:
            return LOST
        return REACHED if tracked_error_um <= self.tolerance_um else None

    def reward(
        self, tracked_error_um: np.ndarray | float, failed: np.ndarray | bool = False
    ) -> np.ndarray | float:
        """``-w·e + bonus·[e ≤ ξ]``, or ``-failure_penalty`` where ``failed``; batched."""
        cfg = self.config
        if isinstance(tracked_error_um, float) and isinstance(failed, bool):  # one step, fast
            if failed:
                return -cfg.failure_penalty
            bonus = cfg.success_bonus if tracked_error_um <= self.tolerance_um else 0.0
            return -cfg.error_weight_per_um * tracked_error_um + bonus
        e = np.asarray(tracked_error_um, dtype=np.float64)
        dense = -cfg.error_weight_per_um * e + cfg.success_bonus * (e <= self.tolerance_um)
        r = np.where(np.asarray(failed, dtype=bool), -cfg.failure_penalty, dense)
        return r if r.ndim else float(r)

    def step_reward(self, errors: Errors, reason: str | None) -> float:
        return float(self.reward(errors.tracked_norm_um, is_failure(reason)))

    def is_success(self, reason: str | None, errors: Errors) -> bool:
        """Ended "reached" on the tracked error *and* the true error within ξ."""
        return reason == REACHED and errors.true_norm_um <= self.tolerance_um

    # -- starts and targets --
    def input_ranges(self, sim: Simulator, joints: JointSet) -> np.ndarray:
        """Half-range (k,) of each input around home (rad or m): in the plane the config's
        (α3, ρ) ranges; in a volume ``tip_range_um`` of tip motion at home, capped."""
        cfg = self.config
        if not self.volume:
            return np.array([cfg.alpha3_range_rad, cfg.rho_range_m])
        sim.kinematics.reset()
        norms = np.linalg.norm(
            tip_jacobian(lambda q: self.error_um(sim.tip(q), np.zeros(3)), joints,
                         np.zeros(joints.k)), axis=0)  # fmt: skip
        caps = np.where(joints.rotary, cfg.max_rotary_range_rad, cfg.max_linear_range_m)
        return np.minimum(cfg.tip_range_um / np.maximum(norms, 1e-30), caps)

    def sample(self, sim: Simulator, rng: np.random.Generator, joints: JointSet | None = None,
               half: np.ndarray | None = None, surface_px: np.ndarray | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
        """Start joints (2n,) with the tip in view and a reachable target (image px, and m out of
        plane in a volume).

        The target is the tip of another such configuration, at least
        ``min_target_distance_um`` from the start; in the plane moved along the protocol's axes
        only (its inputs redrawn around home on the free axes). ``joints`` default to the
        paper's (α3, ρ2 = ρ3), ``half`` to :meth:`input_ranges`; ``surface_px`` (W,): the
        episode's sample surface row per column, for the clearance test (None: none; see
        :attr:`draws_sample_first`).
        """
        cfg = self.config
        if joints is None:
            joints = paper_joint_set(sim.robot)
        half = self.input_ranges(sim, joints) if half is None else half
        home = np.zeros(joints.k)
        start_u, start_tip, q_start = self._draw(sim, joints, rng, half, home, None, surface_px)
        # the plane's 1-D protocols redraw the input of the tested axis only (α3 moves the tip
        # along Y, ρ along X); a volume's redraws every input and keeps the tested axes' part
        free = None if self.volume else {"x": (False, True), "y": (True, False)}.get(cfg.task)
        for _ in range(cfg.max_tries):
            _, tip, _ = self._draw(sim, joints, rng, half, start_u, free, surface_px)
            # the untested axes keep the start's coordinates (they do not count in the error)
            target = np.where(self._mask, tip[:self._axes], start_tip[:self._axes])
            if np.linalg.norm(self.error_um(start_tip, target)) >= cfg.min_target_distance_um:
                return q_start, target
        raise NoStartFound(
            f"no target at >= {cfg.min_target_distance_um} µm found in {cfg.max_tries} draws; "
            f"widen {self._ranges_named()} or lower task.min_target_distance_um"
        )

    @property
    def draws_sample_first(self) -> bool:
        """Whether an episode draws its sample before its start and target, so that
        :meth:`sample` can keep them clear of its surface: when the clearance is on, and in a
        volume always (its random stream since the rule came, clearance on or off)."""
        return self.volume or self.config.surface_clearance_um > 0.0

    def clear_of_surface(self, tip: np.ndarray, surface_px: np.ndarray | None) -> bool:
        """Whether the tip [x_px, y_px, ...] is ``surface_clearance_um`` above the surface rows
        ``surface_px`` (W,) over the columns within that distance of it (True when off)."""
        clearance = self.config.surface_clearance_um
        if surface_px is None or clearance == 0.0:
            return True
        px_x, px_y = self.scale_um[:2]
        x = round(float(tip[0]))
        reach = int(np.ceil(clearance / px_x))
        below = surface_px[max(x - reach, 0): x + reach + 1]
        return bool(below.size == 0 or tip[1] + clearance / px_y <= below.min())

    def _draw(self, sim: Simulator, joints: JointSet, rng: np.random.Generator, half: np.ndarray,
              base: np.ndarray, free: tuple[bool, ...] | None, surface_px: np.ndarray | None
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Inputs drawn around home (uniform within ``half``) on the ``free`` axes (None: all),
        the others at ``base``, until the tip is in view: (inputs, tip, joints)."""
        cfg = self.config
        margin = cfg.field_margin_px
        for _ in range(cfg.max_tries):
            u = rng.uniform(-half, half)
            if free is not None:
                u = np.where(free, u, base)
            q = joints.q(u)
            if not sim.robot.is_within_limits(q):
                continue
            try:
                sim.kinematics.reset()  # cold solves: sampling is not a continuation
                tip = sim.tip(q)
            except KinematicsError:
                continue
            inside = (margin <= tip[0] < self.width_px - margin
                      and margin <= tip[1] < self.height_px - margin)  # fmt: skip
            if inside and cfg.in_slab(tip[2]) and self.clear_of_surface(tip, surface_px):
                return u, tip, q
        raise NoStartFound(
            f"no configuration with the tip in view found in {cfg.max_tries} draws; check the "
            f"probe pose or narrow {self._ranges_named()}"
            + (" or lower task.surface_clearance_um" if cfg.surface_clearance_um else "")
        )

    def _ranges_named(self) -> str:
        if self.volume:
            return "task.tip_range_um"
        return "task.alpha3_range_rad / task.rho_range_m"
