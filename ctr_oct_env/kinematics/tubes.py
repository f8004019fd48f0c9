"""Tubes, robot configuration and joint limits (the paper's 2-DOF task map is the joint set's:
:func:`ctr_oct_env.joints.paper_joint_set`).

Conventions (see ``docs/ARCHITECTURE.md``): tube 1 is the outermost tube and comes first;
q = [α1, ρ1, α2, ρ2, α3, ρ3] (rad, m); ρ_i = 0 at home; the base of tube i sits at arc length
β_i = β_i,home + ρ_i ≤ 0 (s = 0 is the front plate, s < 0 is inside the actuation unit).

Each tube is a straight transmission of length ``straight_length_m`` (at its base, behind)
followed by a precurved part of length ``curved_length_m`` (at its tip). Table I of Baran et al.
gives "Lengths L_i" = 0.12, 0.155, 0.2 m, read here as the precurved parts, and "Transmission
lengths" = 0, 200 ± 50, 400 ± 50 mm, read as the straight parts behind them; the ±50 mm is the
paper's stated uncertainty, drawn by domain randomization
(``RandomizationConfig.transmission_m``). The whole tube length is ℓ_i = curved + straight.
"""

from __future__ import annotations

import math
import warnings
from functools import lru_cache
from typing import TYPE_CHECKING, ClassVar

import numpy as np
from pydantic import Field, model_validator

from ctr_oct_env.config import StrictModel

from ._geometry import project_limits
from .backbone import JointLimitError

if TYPE_CHECKING:
    from ctr_oct_env.joints import JointSet

__all__ = [
    "NITI_POISSON_RATIO",
    "NITI_YOUNGS_MODULUS_PA",
    "OWIS_LIMES_90_55_TRAVEL_M",
    "RobotConfig",
    "Tube",
]

# Superelastic NiTi (austenite) Young's modulus: Nitinol suppliers quote 41-75 GPa
# (e.g. Fort Wayne Metals / Confluent "Nitinol technical properties"); 60 GPa is the value
# used across CTR papers (e.g. Dupont et al. 2010 T-RO, Rucker et al. 2010 T-RO use 50-80 GPa).
NITI_YOUNGS_MODULUS_PA = 60.0e9
# Poisson ratio of NiTi: 0.33 (Nitinol supplier data sheets; the value used by Webster 2009).
NITI_POISSON_RATIO = 0.33
# OWIS part numbers read LIMES <profile width>-<travel in mm>-<motor>: LIMES 90-55-HSM has 55 mm
# travel (assumption from the part-number convention of the OWIS catalogue; home at mid-travel).
OWIS_LIMES_90_55_TRAVEL_M = 0.055


class Tube(StrictModel):
    """One superelastic NiTi tube: straight transmission then precurved part (SI units).

    The precurvature (1/m) bends the tube toward +x of its own material frame, i.e. toward +x of
    the robot base frame when its rotary stage is at α = 0.
    """

    curvature_per_m: float = Field(ge=0.0, description="precurvature κ of the curved part, 1/m")
    curved_length_m: float = Field(gt=0.0, description="length of the precurved part (tip), m")
    straight_length_m: float = Field(
        ge=0.0, description="straight transmission length behind the curved part, m"
    )
    outer_diameter_m: float = Field(gt=0.0, description="outer diameter, m")
    wall_thickness_m: float = Field(gt=0.0, description="wall thickness, m")
    youngs_modulus_pa: float = Field(
        default=NITI_YOUNGS_MODULUS_PA, gt=1.0e9, lt=1.0e12, description="Young's modulus E, Pa"
    )
    poisson_ratio: float = Field(
        default=NITI_POISSON_RATIO, gt=0.0, lt=0.5, description="Poisson ratio ν"
    )

    @model_validator(mode="after")
    def _wall_inside_radius(self) -> Tube:
        if self.wall_thickness_m >= 0.5 * self.outer_diameter_m:
            raise ValueError(
                f"wall_thickness_m ({self.wall_thickness_m}) must be smaller than the outer "
                f"radius ({0.5 * self.outer_diameter_m})"
            )
        return self

    @property
    def length_m(self) -> float:
        """Whole tube length ℓ = straight + curved, m."""
        return self.straight_length_m + self.curved_length_m

    @property
    def inner_diameter_m(self) -> float:
        return self.outer_diameter_m - 2.0 * self.wall_thickness_m

    @property
    def second_moment_m4(self) -> float:
        """Area moment of inertia I = π(OD⁴ − ID⁴)/64, m⁴."""
        return math.pi * (self.outer_diameter_m**4 - self.inner_diameter_m**4) / 64.0

    @property
    def polar_moment_m4(self) -> float:
        """Polar moment J = 2I, m⁴."""
        return 2.0 * self.second_moment_m4

    @property
    def shear_modulus_pa(self) -> float:
        """G = E / (2(1 + ν)), Pa."""
        return self.youngs_modulus_pa / (2.0 * (1.0 + self.poisson_ratio))

    @property
    def bending_stiffness_nm2(self) -> float:
        """EI, N·m²."""
        return self.youngs_modulus_pa * self.second_moment_m4

    @property
    def torsional_stiffness_nm2(self) -> float:
        """GJ, N·m²."""
        return self.shear_modulus_pa * self.polar_moment_m4


def _table_i_tubes() -> tuple[Tube, ...]:
    """Baran et al., Table I (outermost first); E and ν are the NiTi constants above."""
    return (
        Tube(
            curvature_per_m=4.91,
            curved_length_m=0.12,
            straight_length_m=0.0,
            outer_diameter_m=3.112e-3,
            wall_thickness_m=0.222e-3,
        ),
        Tube(
            curvature_per_m=7.2,
            curved_length_m=0.155,
            straight_length_m=0.2,
            outer_diameter_m=2.032e-3,
            wall_thickness_m=0.279e-3,
        ),
        Tube(
            curvature_per_m=9.76,
            curved_length_m=0.2,
            straight_length_m=0.4,
            outer_diameter_m=1.32e-3,
            wall_thickness_m=0.180e-3,
        ),
    )


class RobotConfig(StrictModel):
    """A concentric tube robot: its tubes (outermost first), home pose and joint limits.

    ``home_tip_s_m[i]`` is the arc length of tube i's tip at home, i.e. how far it reaches past
    the front plate; the home base positions follow as β_i,home = home_tip_s_m[i] − ℓ_i, so they
    adapt when transmission lengths are randomized. Default (a documented choice, not from the
    paper): tube 1 exposed 20 mm, tube 2 15 mm beyond tube 1's tip, tube 3 15 mm beyond tube 2's.
    ``home_angle_rad[i]`` is the angle of tube i's precurvature plane when its rotary stage
    reads 0 (how the tube sits in its collet), so the tube turns to α_i,home + α_i; None: every
    plane at 0 (the model's reference, x̂ of the base frame), as on a bench homed to it.

    Joint limits (``check_q``): every linear stage within ±``stage_travel_m``/2 of home (home at
    mid-travel, an assumption); bases behind the front plate (β_i ≤ 0); hardware ordering of the
    bases (β1 ≥ β2 ≥ β3, the outer carriage ahead) and of the tips (β1+ℓ1 ≤ β2+ℓ2 ≤ β3+ℓ3, the
    inner tip beyond the outer). Angles are unlimited (rotary stages turn freely) but finite.
    """

    preset_kind: ClassVar[str] = "robot"  # presets: configs/robot_<name>.yaml

    tubes: tuple[Tube, ...] = Field(default_factory=_table_i_tubes, min_length=1)
    home_tip_s_m: tuple[float, ...] = (0.020, 0.035, 0.050)
    home_angle_rad: tuple[float, ...] | None = None
    stage_travel_m: float = Field(default=OWIS_LIMES_90_55_TRAVEL_M, gt=0.0)

    @model_validator(mode="after")
    def _check_geometry(self) -> RobotConfig:
        for i in range(1, len(self.tubes)):
            outer, inner = self.tubes[i - 1], self.tubes[i]
            if inner.outer_diameter_m >= outer.inner_diameter_m:
                raise ValueError(
                    f"tubes.{i}.outer_diameter_m ({inner.outer_diameter_m}) does not fit inside "
                    f"tubes.{i - 1} (inner diameter {outer.inner_diameter_m:.6g} m)"
                )
        if len(self.home_tip_s_m) != len(self.tubes):
            raise ValueError(
                f"home_tip_s_m has {len(self.home_tip_s_m)} entries for {len(self.tubes)} tubes"
            )
        angles = self.home_angle_rad
        if angles is not None and (len(angles) != len(self.tubes)
                                   or not all(math.isfinite(a) for a in angles)):
            raise ValueError(f"home_angle_rad must be {len(self.tubes)} finite angles (rad), "
                             f"one per tube, got {angles}")  # fmt: skip
        try:
            self.check_q(self.q_home)
        except JointLimitError as err:
            raise ValueError(f"home_tip_s_m gives a home outside the joint limits: {err}") from None
        return self

    # ---- arrays used by the models -----------------------------------------------------------
    @property
    def n_tubes(self) -> int:
        return len(self.tubes)

    @property
    def q_home(self) -> np.ndarray:
        """Home joints (2n,) for n tubes: all angles 0, all ρ 0."""
        return np.zeros(2 * self.n_tubes)

    @property
    def tube_lengths_m(self) -> np.ndarray:
        return np.array([t.length_m for t in self.tubes])

    @property
    def straight_lengths_m(self) -> np.ndarray:
        return np.array([t.straight_length_m for t in self.tubes])

    @property
    def curvatures_per_m(self) -> np.ndarray:
        return np.array([t.curvature_per_m for t in self.tubes])

    @property
    def bending_stiffness_nm2(self) -> np.ndarray:
        return np.array([t.bending_stiffness_nm2 for t in self.tubes])

    @property
    def torsional_stiffness_nm2(self) -> np.ndarray:
        return np.array([t.torsional_stiffness_nm2 for t in self.tubes])

    @property
    def outer_radii_m(self) -> np.ndarray:
        return np.array([0.5 * t.outer_diameter_m for t in self.tubes])

    @property
    def base_home_m(self) -> np.ndarray:
        """β_i,home (m): arc length of each tube's base at home (≤ 0)."""
        return np.asarray(self.home_tip_s_m, dtype=float) - self.tube_lengths_m

    @property
    def alpha_home_rad(self) -> np.ndarray:
        """α_i,home (rad): each tube's precurvature angle at its rotary stage's zero."""
        if self.home_angle_rad is None:
            return np.zeros(self.n_tubes)
        return np.asarray(self.home_angle_rad, dtype=float)

    @property
    def rho_limits_m(self) -> tuple[float, float]:
        """Travel of each linear stage relative to home (m), home at mid-travel."""
        return (-0.5 * self.stage_travel_m, 0.5 * self.stage_travel_m)

    # ---- joint limits ------------------------------------------------------------------------
    @property
    def limit_constraints(self) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
        """Linear limits A·ρ ≤ b on the linear joints ρ (n,), with a name for each row."""
        return _limit_constraints(self)

    def _build_constraints(self) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
        n = self.n_tubes
        lo, hi = self.rho_limits_m
        bh, ell = self.base_home_m, self.tube_lengths_m
        rows, rhs, names = [], [], []

        def add(a: np.ndarray, b: float, name: str) -> None:
            rows.append(a)
            rhs.append(b)
            names.append(name)

        for i in range(n):
            e = np.zeros(n)
            e[i] = 1.0
            add(e, hi, f"ρ{i + 1} ≤ {hi * 1e3:g} mm (stage travel)")
            add(-e, -lo, f"ρ{i + 1} ≥ {lo * 1e3:g} mm (stage travel)")
            add(e, -bh[i], f"β{i + 1} ≤ 0 (base behind the front plate)")
        for i in range(n - 1):
            d = np.zeros(n)
            d[i], d[i + 1] = -1.0, 1.0  # ρ_{i+1} − ρ_i
            add(d, bh[i] - bh[i + 1], f"β{i + 1} ≥ β{i + 2} (base ordering)")
            add(
                -d,
                (bh[i + 1] + ell[i + 1]) - (bh[i] + ell[i]),
                f"tip{i + 1} ≤ tip{i + 2} (tip ordering: inner tube reaches beyond the outer)",
            )
        a_mat, b_vec = np.array(rows), np.array(rhs)
        a_mat.setflags(write=False)
        b_vec.setflags(write=False)
        return a_mat, b_vec, tuple(names)

    def check_q(self, q: np.ndarray) -> np.ndarray:
        """Return q as a float array (2n,) or raise :class:`JointLimitError` naming the limit.

        NaN or infinite entries are rejected; the tolerance on the linear limits is 1e-12 m.
        """
        arr = np.asarray(q, dtype=float)
        if arr.shape != (2 * self.n_tubes,):
            raise JointLimitError(
                f"q must have shape ({2 * self.n_tubes},) = [α1, ρ1, ...], got {arr.shape}"
            )
        if not np.all(np.isfinite(arr)):
            bad = [i for i in range(arr.size) if not math.isfinite(arr[i])]
            raise JointLimitError(f"q has non-finite entries at indices {bad}: {arr.tolist()}")
        a, b, names = self.limit_constraints
        slack = a @ arr[1::2] - b
        k = int(np.argmax(slack))
        if slack[k] > 1e-12:
            raise JointLimitError(
                f"joint limit violated: {names[k]} by {slack[k] * 1e3:.6g} mm "
                f"(ρ = {(arr[1::2] * 1e3).round(6).tolist()} mm)"
            )
        return arr

    def is_within_limits(self, q: np.ndarray) -> bool:
        try:
            self.check_q(q)
        except JointLimitError:
            return False
        return True

    def clip_to_limits(
        self, q: np.ndarray, q_from: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Bring q inside the joint limits; returns (q_clipped, limited (2n,) bool).

        Without ``q_from``: the nearest q (Euclidean in the linear joints, Dykstra projection
        onto the limit polytope); angles are never limited. With a feasible ``q_from``: the
        linear stages stop together at the first limit met along the straight move from
        ``q_from`` to ``q`` (what the actuators do, so held joints stay held and ρ2 = ρ3 stays
        equal); angles move fully. ``limited`` flags the linear joints whose move was cut.
        """
        arr = np.asarray(q, dtype=float)
        if arr.shape != (2 * self.n_tubes,) or not np.all(np.isfinite(arr)):
            raise JointLimitError(f"cannot clip a q of shape {arr.shape} or with NaN/inf: {arr}")
        a, b, _ = self.limit_constraints
        rho = arr[1::2].copy()
        if np.all(a @ rho - b <= 1e-12):
            return arr.copy(), np.zeros(arr.size, dtype=bool)
        if q_from is not None:
            rho0 = self.check_q(q_from)[1::2]
            drho = rho - rho0
            rate = a @ drho
            room = b - a @ rho0
            t = 1.0
            for r_k, room_k in zip(rate, room, strict=True):
                if r_k > 0.0:
                    t = min(t, max(room_k, 0.0) / r_k)
            new = rho0 + t * drho
        else:
            new = project_limits(rho, np.ascontiguousarray(a), np.ascontiguousarray(b))
        out = arr.copy()
        out[1::2] = new
        limited = np.zeros(arr.size, dtype=bool)
        limited[1::2] = np.abs(new - rho) > 1e-15
        return out, limited

    # ---- the paper's 2-DOF task --------------------------------------------------------------
    def q_from_task(self, alpha3_rad: float, rho_m: float) -> np.ndarray:
        """Joints (2n,) of the paper's task inputs (α3 rad, ρ2 = ρ3 = ρ m), the others at home.

        Deprecated, removed in the next version: use
        ``ctr_oct_env.joints.paper_joint_set(robot).q([alpha3_rad, rho_m])``.
        """
        return _paper_joint_set(self, "q_from_task", "q([alpha3_rad, rho_m])").q(
            [alpha3_rad, rho_m])  # fmt: skip

    def task_from_q(self, q: np.ndarray) -> np.ndarray:
        """(α3 rad, ρ m) of joints q (2n,); ρ is the innermost linear joint.

        Deprecated, removed in the next version: use
        ``ctr_oct_env.joints.paper_joint_set(robot).u(q)``.
        """
        return _paper_joint_set(self, "task_from_q", "u(q)").u(q)

    def task_rho_limits_m(self) -> tuple[float, float]:
        """Range of ρ (m) allowed by the joint limits for the 2-DOF task (other joints home)."""
        lo, hi = self.rho_limits_m
        a, b, _ = self.limit_constraints
        direction = np.zeros(self.n_tubes)
        direction[-2:] = 1.0  # ρ moves the two innermost stages together (one tube: its own)
        rate = a @ direction
        for r_k, b_k in zip(rate, b, strict=True):
            if r_k > 0.0:
                hi = min(hi, b_k / r_k)
            elif r_k < 0.0:
                lo = max(lo, b_k / r_k)
        return lo, hi


def _paper_joint_set(robot: RobotConfig, old: str, new: str) -> JointSet:
    """The paper's joint set, after a DeprecationWarning that ``RobotConfig.<old>`` is
    ``paper_joint_set(robot).<new>``."""
    # imported here: the joint sets sit above the kinematics, which import them only for this
    from ctr_oct_env.joints import paper_joint_set

    warnings.warn(f"RobotConfig.{old} is deprecated and goes in the next version: use "
                  f"ctr_oct_env.joints.paper_joint_set(robot).{new}", DeprecationWarning,
                  stacklevel=3)  # fmt: skip
    return paper_joint_set(robot)


@lru_cache(maxsize=256)
def _limit_constraints(robot: RobotConfig) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
    return robot._build_constraints()


