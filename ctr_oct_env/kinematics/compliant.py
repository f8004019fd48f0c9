"""Torsionally compliant kinematics (Dupont et al. 2010 IEEE T-RO; Rucker et al. 2010), no load.

With θ_i(s) the twist of tube i relative to the torsion-free (Bishop) frame of the backbone,
the elastic energy ∫ ½ GJ_i θ_i'² + E_b(θ) ds, E_b = ½ Σ EI_i κ_i² − ½ |Σ_j EI_j κ_j e^{iθ_j}|² /
Σ EI, is stationary for

    θ_i'' = (EI_i κ_i / GJ_i) Σ_j (EI_j κ_j / Σ_k EI_k) sin(θ_i − θ_j),

κ_i(s) being tube i's precurvature at s (0 on its straight part and for s < 0, where the
actuation unit holds the tubes straight), sums over the tubes present at s. Boundary conditions:
θ_i(β_i) = α_i at the rotary stage, θ_i'(β_i + ℓ_i) = 0 at the free tip. On [β_i, 0] the twist
rate is a constant c_i (the straight transmission is a torsional spring), so the problem is
shot on the n unknowns c_i with fixed-step RK4 on each piece of constant tube set, the exact
n×n Jacobian from the variational equations, and Newton warm-started from the last solution.
The backbone bends with u_xy = Σ EI_j κ_j (cos θ_j, sin θ_j) / Σ EI in the Bishop frame; the
shape is composed from constant-curvature arcs, one per RK4 step (Simpson average curvature).

Snapping: the shooting Jacobian's determinant vanishes at a fold of the solution branch. Each
call follows the branch from the previous solution (or, cold, from the torsion-free solution
with all tubes aligned to tube 1, rotating the others by their wrapped relative angle) along
the straight joint path, accepting a step only on the stable sign det > 0 and within a twist
trust region, halving it otherwise; a step that cannot be accepted down to ``min_substep`` of
the path means the branch ends there and :class:`KinematicsError` "snapping" is raised. The warm
start is kept at the last good solution after any error.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._continuation import NO_CONVERGENCE, NON_FINITE, OK, SNAPPING, solve_warm
from ._geometry import checked_q, material_frames, rotz_right
from ._shooting import nodes
from .backbone import Backbone, KinematicsError
from .tubes import RobotConfig

__all__ = ["CompliantKinematics", "CompliantSolution"]


@dataclass(frozen=True)
class CompliantSolution:
    """Solver data of the last successful solve (for tests and diagnostics)."""

    twist_rate_base_per_m: np.ndarray  # c_i, 1/m
    residual_per_m: np.ndarray  # θ_i'(tip_i), 1/m
    jacobian_det: float  # det ∂r/∂c (> 0 on the stable branch)
    shots: int  # RK4 sweeps used
    cold: bool


class CompliantKinematics:
    """Torsionally compliant model with warm-started shooting.

    Args:
        robot: tube set and joint limits.
        n_nodes: RK4 steps over the exposed length (each piece gets at least one); 30 keeps
            the prototype's tip within 0.05 µm of an 8000-step reference (see the benchmark).
        tol_residual_per_m: Newton stops when max_i |θ_i'(tip_i)| ≤ this (1/m).
        max_newton_iter: Newton iterations per continuation step.
        trust_rad: largest twist change |δc_i| ℓ_i of one Newton step (rad).
        min_substep: smallest continuation step, as a fraction of the joint path.
        max_shots: RK4 sweeps allowed per call before "no_convergence".
        torsional_stiffness_scale: multiplies every GJ (1 = physical; large values approach
            the torsionally rigid model, used by the tests).
    """

    name = "compliant"

    def __init__(
        self,
        robot: RobotConfig,
        n_nodes: int = 30,
        tol_residual_per_m: float = 1e-9,
        max_newton_iter: int = 8,
        trust_rad: float = 0.3,
        min_substep: float = 1e-6,
        max_shots: int = 4000,
        torsional_stiffness_scale: float = 1.0,
    ) -> None:
        if n_nodes < 1 or max_newton_iter < 1 or max_shots < 1:
            raise ValueError("n_nodes, max_newton_iter and max_shots must be >= 1")
        if not (tol_residual_per_m > 0 and trust_rad > 0 and 0 < min_substep < 1):
            raise ValueError("tol_residual_per_m, trust_rad > 0 and 0 < min_substep < 1 needed")
        if not torsional_stiffness_scale > 0:
            raise ValueError("torsional_stiffness_scale must be > 0")
        self.robot = robot
        self.n_nodes = int(n_nodes)
        self.tol_residual_per_m = float(tol_residual_per_m)
        self.max_newton_iter = int(max_newton_iter)
        self.trust_rad = float(trust_rad)
        self.min_substep = float(min_substep)
        self.max_shots = int(max_shots)
        self._ell = robot.tube_lengths_m
        self._lstr = robot.straight_lengths_m
        self._kappa = robot.curvatures_per_m
        self._ei = robot.bending_stiffness_nm2
        self._gj = robot.torsional_stiffness_nm2 * float(torsional_stiffness_scale)
        self._radii = robot.outer_radii_m
        self._beta_home = robot.base_home_m
        self._alpha_home = robot.alpha_home_rad
        a, b, _ = robot.limit_constraints
        self._lim_a, self._lim_b = np.ascontiguousarray(a), np.ascontiguousarray(b)
        self.last_solution: CompliantSolution | None = None
        n = robot.n_tubes
        self._warm_q = np.zeros(2 * n)  # the last solved joints (rad, m) and twist rates (1/m)
        self._warm_c = np.zeros(n)
        self._has_warm = np.zeros(1, dtype=np.bool_)

    def reset(self) -> None:
        """Forget the warm start: the next call solves cold (in place: a batched step may
        hold views of these arrays)."""
        self._has_warm[0] = False

    def _check(self, q: np.ndarray) -> np.ndarray:
        return checked_q(self.robot, q, self._lim_a, self._lim_b)

    @property
    def solver_args(self) -> tuple:
        """The constants :func:`solve_warm` takes after q (the vector env passes them too)."""
        return (self._beta_home, self._alpha_home, self._ell, self._lstr, self._kappa, self._ei,
                self._gj, self.n_nodes, self.tol_residual_per_m, self.max_newton_iter,
                self.trust_rad, self.min_substep, self.max_shots)  # fmt: skip

    def batch_arrays(self) -> dict[str, np.ndarray]:
        """The model's arrays by the names the batched kernels take (:mod:`ctr_oct_env.batch`):
        the robot's per-tube constants stacked (β_home, ℓ, ℓ_straight, κ, EI, GJ, radius,
        α_home), the
        warm start (the batch updates it in place) and the solver settings."""
        robot = np.stack([self._beta_home, self._ell, self._lstr, self._kappa, self._ei,
                          self._gj, self._radii, self._alpha_home])  # fmt: skip
        return {"robot": np.ascontiguousarray(robot), "warm_q": self._warm_q,
                "warm_c": self._warm_c, "has_warm": self._has_warm,
                "solver": np.array(self.solver_args[7:], dtype=np.float64)}  # fmt: skip

    def raise_failure(self, status: int, q: np.ndarray, done: float, shots: int,
                      cold: bool) -> None:
        """Raise the KinematicsError of a failed solve's ``status`` (what a batched solve
        reports, raised as the single solve does)."""
        self._raise(status, q, done, shots, cold)

    def _run(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Solve at q; returns (alpha used, beta, twist at tips); the warm start moves to q."""
        q = self._check(q)
        status, done, shots, cold, det, alpha, beta, res, twist = solve_warm(
            q, *self.solver_args, self._warm_q, self._warm_c, self._has_warm
        )
        if status != OK:
            self._raise(status, q, done, shots, cold)
        c = self._warm_c.copy()
        self.last_solution = CompliantSolution(c, res.copy(), float(det), int(shots), cold)
        return alpha, beta, twist

    def _raise(self, status: int, q: np.ndarray, done: float, shots: int, cold: bool) -> None:
        start = "the aligned torsion-free start (cold)" if cold else "the previous solution"
        if status == SNAPPING:
            raise KinematicsError(
                f"snapping: the stable solution branch followed from {start} ends at "
                f"{done:.6f} of the joint path to q = {q.tolist()} (shooting Jacobian det → 0, "
                "an elastic instability); the warm start keeps the last good solution",
                "snapping",
            )
        if status == NON_FINITE:
            raise KinematicsError(f"non-finite values while solving q = {q.tolist()}", "non_finite")
        assert status == NO_CONVERGENCE
        raise KinematicsError(
            f"no convergence after {shots} RK4 sweeps (max_shots = {self.max_shots}) from "
            f"{start} to q = {q.tolist()}; reached {done:.6f} of the joint path",
            "no_convergence",
        )

    def tip_pose(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(tip position (3,) m, tip material frame (3, 3)); updates the warm start."""
        alpha, beta, twist = self._run(q)
        _, pos, bishop, _, _ = self._nodes(alpha, beta)
        out = np.empty((3, 3))
        rotz_right(bishop[-1], alpha[-1] + twist[-1], out)
        return pos[-1].copy(), out

    def tip_position(self, q: np.ndarray) -> np.ndarray:
        """Tip position (3,) m."""
        return self.tip_pose(q)[0]

    def scene_nodes(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """What the imager needs at q: node positions (N, 3) m, the tip tangent (3,) and the
        outer radius at each node (N,) m (the fast path of the env step: no material frames)."""
        alpha, beta, _ = self._run(q)
        _, pos, bishop, _, radius = self._nodes(alpha, beta)
        return pos, bishop[-1, :, 2].copy(), radius

    def _nodes(self, alpha: np.ndarray, beta: np.ndarray) -> tuple[np.ndarray, ...]:
        return nodes(self._warm_c, alpha, beta, self._ell, self._lstr, self._kappa, self._ei,
                     self._gj, self.n_nodes, self._radii)  # fmt: skip

    def solve(self, q: np.ndarray) -> Backbone:
        """Backbone at joints q (2n,); raises KinematicsError (see the module docstring)."""
        q = self._check(q)
        alpha, beta, twist = self._run(q)
        s, pos, bishop, theta, radius = self._nodes(alpha, beta)
        tip_s = beta + self._ell
        rotations, _ = material_frames(bishop, theta, s, tip_s, self._radii)
        return Backbone(
            s_m=s,
            positions_m=pos,
            rotations=rotations,
            outer_radius_m=radius,
            twist_tip_rad=twist,
            tube_tip_s_m=tip_s,
            q=q,
        )
