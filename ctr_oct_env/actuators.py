"""The OWIS stages between commanded and actual joints (LIMES 90-55-HSM linear stages, DRMT
65-D25-HSM rotary stages, Baran et al. Section III): stepper-driven spindle / worm drives.

Accuracy is not resolution. A stepper-driven spindle stage resolves microsteps (here 0.5 µm,
0.002°) and is *inaccurate* through a smooth, repeatable error of its drive over the travel
(the paper's "positioning accuracy < 16 µm" bounds its range), plus backlash and a small
repeatability scatter. A closed loop on the image sees the repeatable errors and corrects them;
what it cannot beat is resolution, scatter and tracking noise (docs/stages.md).

One :meth:`Actuators.command` call is one control step, in this order:

1. velocity limit: each joint moves at most ``max_linear_step_m`` / ``max_rotary_step_rad``
   toward its target;
2. joint limits: the linear stages stop together at the first limit met along the move
   (:meth:`RobotConfig.clip_to_limits` with ``q_from``), angles are unlimited. Steps 1-2 give
   ``q_commanded``; ``limited[j]`` is True when joint j's move was cut by either;
3. resolution (``quantization``): the motor stops on the nearest microstep (from home);
4. drive error (``lead_error``): the spindle nut (worm wheel) sits at
   ``motor + e(motor)``, ``e(x) = k·x + A_w·sin(2πx/P_w) + A_p·sin(2πx/P_p)``: a cumulative
   pitch error k, one long wave over the linear travel (once per turn of the worm wheel for a
   rotary stage, its eccentricity) and a periodic error per spindle (worm) turn; e(0) = 0 (the
   stages are referenced at home). It is a fixed function of position: repeatable;
5. backlash (linear) and friction hysteresis (rotary): a play operator of total width w, the
   output follows the nut only once the nut has moved w/2 past it on reversal;
6. repeatability scatter: each joint whose motor moved this step comes to rest at a fresh
   offset drawn N(0, σ²), σ = R/4 for a repeatability R (ISO 230-2 defines R = 4 s); a joint
   that did not move keeps its offset. The draws come from the stages' own stream, seeded at
   :meth:`Actuators.reset` by one integer of the env's ``np_random`` (or from a generator
   passed to :meth:`Actuators.command`): 2n normals every command while the effect is on;
7. the result is brought back inside the joint limits (nearest point) → ``q_actual``.

Every effect has a switch; with all off ``q_actual == q_commanded``. :meth:`Actuators.reset`
commands the start pose through steps 3-5 and 7 (no scatter, no pending play).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numba import njit
from pydantic import Field

from ctr_oct_env.config import StrictModel
from ctr_oct_env.kinematics import JointLimitError, RobotConfig
from ctr_oct_env.kinematics._geometry import project_limits

__all__ = [
    "ActuatorConfig",
    "ActuatorResult",
    "Actuators",
    "command_allowed",
    "drive_error",
    "drive_errors",
    "limit_command",
    "step_limits",
]


class ActuatorConfig(StrictModel):
    """Stage imperfections and limits (SI). Sources: "paper" = Baran et al. Section III;
    "assumption" = a documented choice where no OWIS data sheet figure was available."""

    preset_kind: ClassVar[str] = "actuators"  # presets: configs/actuators_<name>.yaml

    # -- resolution: microsteps of a 2-phase stepper through the spindle / worm --
    quantization: bool = True
    spindle_pitch_m: float = Field(
        default=1e-3, gt=0.0, description="assumption: LIMES 90 spindle pitch 1 mm per turn"
    )
    rotary_gear_ratio: float = Field(
        default=90.0, gt=0.0, description="assumption: DRMT 65 worm gear 90:1"
    )
    full_steps_per_turn: int = Field(
        default=200, gt=0, description="assumption: 1.8° hybrid stepper (HSM), both stages"
    )
    microsteps: int = Field(
        default=10, gt=0, description="assumption: controller microstepping, 10 per full step"
    )
    # -- accuracy: the drive's repeatable error over the travel --
    lead_error: bool = True
    linear_pitch_error: float = Field(
        default=80e-6, ge=-1e-3, le=1e-3,
        description="assumption: cumulative pitch error 80 ppm (m/m); precision leadscrews "
        "hold 100 ppm (Dover Motion, motion control handbook, linear positioning accuracy)",
    )
    linear_wave_error_m: float = Field(
        default=4e-6, ge=0.0, description="assumption: 4 µm amplitude, one wave over the travel"
    )
    linear_periodic_error_m: float = Field(
        default=1.5e-6, ge=0.0, description="assumption: 1.5 µm amplitude per spindle turn"
    )
    rotary_wave_error_rad: float = Field(
        default=math.radians(0.01), ge=0.0,
        description="assumption: 0.01° amplitude once per wheel turn (eccentricity)",
    )
    rotary_periodic_error_rad: float = Field(
        default=math.radians(0.003), ge=0.0, description="assumption: 0.003° per worm turn"
    )
    # -- play on reversal --
    backlash: bool = True
    linear_backlash_m: float = Field(
        default=10e-6, ge=0.0, description="assumption: 10 µm dead band on reversal"
    )
    hysteresis: bool = True
    rotary_hysteresis_rad: float = Field(
        default=math.radians(0.05), ge=0.0, description="assumption: 0.05° friction play"
    )
    # -- repeatability: scatter of the rest position of each move, σ = R / 4 (ISO 230-2) --
    repeatability: bool = True
    linear_repeatability_m: float = Field(
        default=2e-6, ge=0.0, description="assumption: unidirectional repeatability R = 2 µm"
    )
    rotary_repeatability_rad: float = Field(
        default=math.radians(0.02), ge=0.0, description="paper: DRMT 65 repeatability < 0.02°"
    )
    # -- speed --
    velocity_limit: bool = True
    max_linear_step_m: float = Field(
        default=1e-3, gt=0.0, description="assumption: at most 1 mm per control step"
    )
    max_rotary_step_rad: float = Field(
        default=0.1, gt=0.0, description="assumption: at most 0.1 rad per control step"
    )

    @property
    def linear_resolution_m(self) -> float:
        """One microstep of a linear stage (m): pitch / (full steps × microsteps)."""
        return self.spindle_pitch_m / (self.full_steps_per_turn * self.microsteps)

    @property
    def rotary_resolution_rad(self) -> float:
        """One microstep of a rotary stage (rad): 2π / (gear ratio × full steps × microsteps)."""
        return 2.0 * math.pi / (self.rotary_gear_ratio * self.full_steps_per_turn * self.microsteps)

    @property
    def worm_period_rad(self) -> float:
        """One worm turn of a rotary stage (rad), the period of its periodic error."""
        return 2.0 * math.pi / self.rotary_gear_ratio


@dataclass(frozen=True)
class ActuatorResult:
    """One control step: joints after velocity/joint limits and what the tubes really do."""

    q_commanded: np.ndarray  # (2n,) rad / m, within the joint limits
    q_actual: np.ndarray  # (2n,) after quantization, backlash, hysteresis, noise
    limited: np.ndarray  # (2n,) bool: the move of this joint was cut by a velocity or joint limit


LIMIT_TOL_M = 1e-12  # slack on the linear joint limits, as RobotConfig.check_q
SCATTER_SEED_BOUND = 2**62  # the episode's scatter stream is seeded by an integer below this


@njit(cache=True)
def _limit(
    target: np.ndarray,
    q_from: np.ndarray,
    max_step: np.ndarray,
    lim_a: np.ndarray,
    lim_b: np.ndarray,
    new: np.ndarray,
    limited: np.ndarray,
) -> None:
    """Steps 1-2 of a command: the velocity limit, then the joint limits along the move from
    ``q_from`` (within the limits); writes the commanded joints ``new`` and ``limited``."""
    m = target.shape[0]
    n = lim_a.shape[1]
    for j in range(m):
        delta = target[j] - q_from[j]
        clipped = min(max(delta, -max_step[j]), max_step[j])
        limited[j] = clipped != delta
        new[j] = q_from[j] + clipped
    violated = False
    for k in range(lim_a.shape[0]):
        at_new = 0.0
        for i in range(n):
            at_new += lim_a[k, i] * new[2 * i + 1]
        violated |= at_new - lim_b[k] > LIMIT_TOL_M
    if violated:  # the linear stages stop together at the first limit met along the move
        t = 1.0
        for k in range(lim_a.shape[0]):
            rate, at_old = 0.0, 0.0
            for i in range(n):
                rate += lim_a[k, i] * (new[2 * i + 1] - q_from[2 * i + 1])
                at_old += lim_a[k, i] * q_from[2 * i + 1]
            if rate > 0.0:
                t = min(t, max(lim_b[k] - at_old, 0.0) / rate)
        for i in range(n):
            j = 2 * i + 1
            rho = q_from[j] + t * (new[j] - q_from[j])
            if abs(rho - new[j]) > 1e-15:
                limited[j] = True
            new[j] = rho


@njit(cache=True)
def _nut(motor: float, j: int, drive: np.ndarray) -> float:
    """Step 4: where the spindle nut (worm wheel) of joint j sits when its motor is at
    ``motor``; ``drive[:, j]`` is (k, A_w, P_w, A_p, P_p) of the module docstring (A = 0: off)."""
    err = drive[0, j] * motor
    if drive[1, j] != 0.0:
        err += drive[1, j] * math.sin(2.0 * math.pi * motor / drive[2, j])
    if drive[3, j] != 0.0:
        err += drive[3, j] * math.sin(2.0 * math.pi * motor / drive[4, j])
    return motor + err


@njit(cache=True)
def _motor(q: float, quantum: float) -> float:
    """Step 3: the microstep the motor stops on for a command ``q`` (``quantum`` 0: exact)."""
    return np.rint(q / quantum) * quantum if quantum > 0.0 else q


@njit(cache=True)
def _inside(q_act: np.ndarray, lim_a: np.ndarray, lim_b: np.ndarray) -> None:
    """Step 7: bring the linear joints of ``q_act`` back inside the limits (nearest point)."""
    n = lim_a.shape[1]
    outside = False
    for k in range(lim_a.shape[0]):
        acc = 0.0
        for i in range(n):
            acc += lim_a[k, i] * q_act[2 * i + 1]
        if acc - lim_b[k] > LIMIT_TOL_M:
            outside = True
    if outside:  # angles are never limited
        rho = project_limits(q_act[1::2].copy(), lim_a, lim_b)
        for i in range(n):
            q_act[2 * i + 1] = rho[i]


@njit(cache=True)
def _place(
    q: np.ndarray,
    q_cmd: np.ndarray,
    q_out: np.ndarray,
    q_sc: np.ndarray,
    quantum: np.ndarray,
    drive: np.ndarray,
    lim_a: np.ndarray,
    lim_b: np.ndarray,
    q_act: np.ndarray,
) -> None:
    """Reset: the stages commanded to ``q`` (within limits), no pending play, no scatter."""
    for j in range(q.shape[0]):
        q_cmd[j] = q[j]
        q_out[j] = _nut(_motor(q[j], quantum[j]), j, drive)
        q_sc[j] = 0.0
        q_act[j] = q_out[j]
    _inside(q_act, lim_a, lim_b)


@njit(cache=True)
def _step(
    target: np.ndarray,
    q_cmd: np.ndarray,
    q_out: np.ndarray,
    q_sc: np.ndarray,
    max_step: np.ndarray,
    quantum: np.ndarray,
    drive: np.ndarray,
    play: np.ndarray,
    noise: np.ndarray,
    lim_a: np.ndarray,
    lim_b: np.ndarray,
    q_act: np.ndarray,
    limited: np.ndarray,
) -> None:
    """One command (see the module docstring), in place on q_cmd, q_out, q_sc and q_act.

    ``max_step`` is inf, ``quantum`` 0 and ``drive`` 0 where an effect is off; ``noise`` is
    the drawn scatter (zeros when off), taken by the joints whose motor moved. Writes
    ``limited``.
    """
    m = target.shape[0]
    new = np.empty(m)
    _limit(target, q_cmd, max_step, lim_a, lim_b, new, limited)
    for j in range(m):
        before = _motor(q_cmd[j], quantum[j])
        q_cmd[j] = new[j]
        motor = _motor(new[j], quantum[j])
        nut = _nut(motor, j, drive)
        half = 0.5 * play[j]
        q_out[j] = min(max(q_out[j], nut - half), nut + half)
        if motor != before:
            q_sc[j] = noise[j]
        q_act[j] = q_out[j] + q_sc[j]
    _inside(q_act, lim_a, lim_b)


def step_limits(config: ActuatorConfig, n_tubes: int) -> np.ndarray:
    """Velocity limit of one control step per joint [α1, ρ1, ...], (2n,) rad / m; inf if off."""
    if not config.velocity_limit:
        return np.full(2 * n_tubes, np.inf)
    return np.tile([config.max_rotary_step_rad, config.max_linear_step_m], n_tubes)


def limit_command(
    robot: RobotConfig, q_from: np.ndarray, q_target: np.ndarray, max_step: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Steps 1-2 of a command: the velocity limit, then the joint limits along the move.

    ``q_from`` (within the limits) is the last commanded position, ``max_step`` the per-joint
    limit of :func:`step_limits`. Returns (q_commanded, limited (2n,) bool). A bench controller
    applies the same rule before it sends a command, so it never sends one the stages would cut.
    """
    a, b, _ = robot.limit_constraints
    q_cmd = np.empty(len(q_from))
    limited = np.empty(len(q_from), dtype=np.bool_)
    _limit(np.asarray(q_target, dtype=np.float64), np.asarray(q_from, dtype=np.float64),
           np.asarray(max_step, dtype=np.float64), np.ascontiguousarray(a),
           np.ascontiguousarray(b), q_cmd, limited)  # fmt: skip
    return q_cmd, limited


def command_allowed(
    robot: RobotConfig, q_from: np.ndarray, q: np.ndarray, max_step: np.ndarray
) -> bool:
    """``q`` inside the joint limits and within ``max_step`` of ``q_from`` on every joint.

    What :func:`limit_command` returns always passes (to 1e-12 rad / m, the rounding of a
    command computed from the limits themselves).
    """
    step_ok = np.all(np.abs(np.asarray(q, dtype=float) - q_from) <= max_step + 1e-12)
    return bool(step_ok) and robot.is_within_limits(q)


def drive_errors(config: ActuatorConfig, robot: RobotConfig) -> np.ndarray:
    """Step 4's drive error per joint, (5, 2n): rows k, A_w, P_w, A_p, P_p (SI; zeros when
    ``lead_error`` is off). The linear wave spans the stage travel, the rotary one a turn."""
    n = robot.n_tubes
    drive = np.zeros((5, 2 * n))
    drive[2], drive[4] = 1.0, 1.0  # periods of an amplitude-0 term: never used
    if not config.lead_error:
        return drive
    c = config
    rot = [0.0, c.rotary_wave_error_rad, 2.0 * math.pi, c.rotary_periodic_error_rad,
           c.worm_period_rad]  # fmt: skip
    lin = [c.linear_pitch_error, c.linear_wave_error_m, robot.stage_travel_m,
           c.linear_periodic_error_m, c.spindle_pitch_m]  # fmt: skip
    drive[:, 0::2] = np.array(rot)[:, None]
    drive[:, 1::2] = np.array(lin)[:, None]
    return drive


def drive_error(
    config: ActuatorConfig, robot: RobotConfig, joint: int, x: np.ndarray
) -> np.ndarray:
    """Actual minus commanded position (rad / m) of ``joint`` on a forward approach to each of
    ``x``, from resolution and drive error alone (steps 3-4): the stage's accuracy curve over
    its whole travel, which the joint limits of the robot need not let one joint sweep."""
    quantum = config.linear_resolution_m if joint % 2 else config.rotary_resolution_rad
    quantum = quantum if config.quantization else 0.0
    drive = drive_errors(config, robot)
    xs = np.asarray(x, dtype=np.float64)
    return np.array([_nut(_motor(v, quantum), joint, drive) - v for v in xs.ravel()]).reshape(
        xs.shape
    )


class Actuators:
    """Stateful stage model for ``robot``; call :meth:`reset` before the first command."""

    def __init__(self, config: ActuatorConfig | None, robot: RobotConfig) -> None:
        self.config = config if config is not None else ActuatorConfig()
        self.robot = robot
        n = robot.n_tubes
        self._is_linear = np.tile([False, True], n)
        cfg = self.config
        self._max_step = step_limits(cfg, n)
        self._quantum = (
            np.tile([cfg.rotary_resolution_rad, cfg.linear_resolution_m], n)
            if cfg.quantization else np.zeros(2 * n)
        )  # fmt: skip
        self._drive = drive_errors(cfg, robot)
        self._play = np.where(
            self._is_linear,
            cfg.linear_backlash_m if cfg.backlash else 0.0,
            cfg.rotary_hysteresis_rad if cfg.hysteresis else 0.0,
        )
        self._noise = 0.25 * np.tile(
            [cfg.rotary_repeatability_rad, cfg.linear_repeatability_m], n
        )  # σ = R / 4 (ISO 230-2)
        self._zero = np.zeros(2 * n)
        a, b, _ = robot.limit_constraints
        self._lim_a, self._lim_b = np.ascontiguousarray(a), np.ascontiguousarray(b)
        self._q_cmd, self._q_out, self._q_act = np.zeros(2 * n), np.zeros(2 * n), np.zeros(2 * n)
        self._q_sc = np.zeros(2 * n)  # each joint's scatter offset of its last move
        self._rng: np.random.Generator | None = None  # the scatter stream, seeded by reset
        self.reset(robot.q_home)

    @property
    def q_commanded(self) -> np.ndarray:
        return self._q_cmd.copy()

    @property
    def q_actual(self) -> np.ndarray:
        return self._q_act.copy()

    def batch_arrays(self) -> dict[str, np.ndarray]:
        """The stage model's arrays by the names the batched kernels take
        (:mod:`ctr_oct_env.batch`): its state (commanded, output, scatter, actual; the batch
        updates them in place) and its constant parameters."""
        return {"q_cmd": self._q_cmd, "q_out": self._q_out, "q_sc": self._q_sc,
                "q_act": self._q_act, "max_step": self._max_step, "quantum": self._quantum,
                "drive": self._drive, "play": self._play, "lim_a": self._lim_a,
                "lim_b": self._lim_b}  # fmt: skip

    def reset(self, q: np.ndarray, rng: np.random.Generator | None = None) -> None:
        """Command the stages to q (within limits): resolution and drive error apply, no
        pending backlash or hysteresis, no scatter; :attr:`q_actual` is where they stand.

        With ``rng`` (the env's ``np_random``), one integer drawn from it seeds the stages'
        own scatter stream for the episode (so the scatter never shifts the draws of the
        imaging side, and the bridge's robot node reproduces it). The state arrays are
        written in place (a batched step may hold views of them).
        """
        q = self.robot.check_q(q)
        if rng is not None:
            self._rng = np.random.default_rng(int(rng.integers(SCATTER_SEED_BOUND)))
        _place(q, self._q_cmd, self._q_out, self._q_sc, self._quantum, self._drive,
               self._lim_a, self._lim_b, self._q_act)  # fmt: skip

    def draw_scatter(self, rng: np.random.Generator | None = None) -> np.ndarray:
        """The scatter of one command (2n,) rad / m: 2n normals × σ from ``rng``, else from the
        stream seeded at :meth:`reset`; zeros while ``repeatability`` is off (nothing drawn)."""
        if not self.config.repeatability:
            return self._zero
        rng = rng if rng is not None else self._rng
        if rng is None:
            raise ValueError(
                "ActuatorConfig.repeatability is on: reset(q, rng) or command(q, rng) with a "
                "numpy.random.Generator"
            )
        return rng.normal(0.0, 1.0, size=self._zero.size) * self._noise

    def command(
        self, q_target: np.ndarray, rng: np.random.Generator | None = None
    ) -> ActuatorResult:
        """Move toward ``q_target`` (2n,) for one control step; see the module docstring.

        The scatter is drawn from ``rng`` if given, else from the stream :meth:`reset` seeded.
        """
        target = np.asarray(q_target, dtype=float)
        if target.shape != self._q_cmd.shape or not np.all(np.isfinite(target)):
            raise JointLimitError(
                f"actuator target must be finite with shape {self._q_cmd.shape}, got {target}"
            )
        noise = self.draw_scatter(rng)
        limited = np.empty(target.size, dtype=bool)
        _step(target, self._q_cmd, self._q_out, self._q_sc, self._max_step, self._quantum,
              self._drive, self._play, noise, self._lim_a, self._lim_b, self._q_act,
              limited)  # fmt: skip
        return ActuatorResult(self._q_cmd.copy(), self._q_act.copy(), limited)
