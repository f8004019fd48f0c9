"""Torsionally rigid constant-curvature kinematics (Webster & Jones 2010, IJRR).

Each tube keeps its actuator angle along its whole length (θ_i = α_i). Between transition
points (tube tips and curved/straight boundaries with s ≥ 0) the backbone is an arc whose
curvature vector is the stiffness-weighted sum of the precurvatures of the tubes present,

    b = Σ_i EI_i κ_i(s) (cos α_i, sin α_i) / Σ_i EI_i     (in the base frame's xy, 1/m),

so α = 0 bends toward +x. Each link is composed in closed form, so the model is exact for its
assumptions; s < 0 (inside the actuation unit) is straight.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ._geometry import arc_step, checked_q, outer_radius_at, pieces, rotz_right
from .backbone import Backbone
from .tubes import RobotConfig

__all__ = ["RigidKinematics"]


@njit(cache=True)
def _link_curvatures(
    alpha: np.ndarray, kap: np.ndarray, ei: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    m, n = kap.shape
    bx = np.zeros(m)
    by = np.zeros(m)
    for p in range(m):
        num_x = 0.0
        num_y = 0.0
        den = 0.0
        for i in range(n):
            if not math.isnan(kap[p, i]):
                den += ei[i]
                num_x += ei[i] * kap[p, i] * math.cos(alpha[i])
                num_y += ei[i] * kap[p, i] * math.sin(alpha[i])
        bx[p] = num_x / den
        by[p] = num_y / den
    return bx, by


@njit(cache=True)
def _rigid_tip(
    alpha: np.ndarray,
    beta: np.ndarray,
    ell: np.ndarray,
    lstraight: np.ndarray,
    kappa: np.ndarray,
    ei: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    brk, kap, _ = pieces(beta, ell, lstraight, kappa)
    bx, by = _link_curvatures(alpha, kap, ei)
    rot = np.eye(3)
    pos = np.zeros(3)
    for p in range(kap.shape[0]):
        arc_step(rot, pos, bx[p], by[p], brk[p + 1] - brk[p])
    out = np.empty((3, 3))
    rotz_right(rot, alpha[alpha.shape[0] - 1], out)
    return pos, out


@njit(cache=True)
def _rigid_backbone(
    alpha: np.ndarray,
    beta: np.ndarray,
    ell: np.ndarray,
    lstraight: np.ndarray,
    kappa: np.ndarray,
    ei: np.ndarray,
    radii: np.ndarray,
    spacing: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    brk, kap, _ = pieces(beta, ell, lstraight, kappa)
    bx, by = _link_curvatures(alpha, kap, ei)
    m = kap.shape[0]
    nsub = np.empty(m, dtype=np.int64)
    total = 1
    for p in range(m):
        nsub[p] = max(1, math.ceil((brk[p + 1] - brk[p]) / spacing - 1e-9))
        total += nsub[p]
    s_out = np.empty(total)
    p_out = np.empty((total, 3))
    r_out = np.empty((total, 3, 3))
    rad = np.empty(total)
    tip_s = beta + ell
    rot = np.eye(3)
    pos = np.zeros(3)
    a_n = alpha[alpha.shape[0] - 1]
    s_out[0] = 0.0
    p_out[0] = pos
    rotz_right(rot, a_n, r_out[0])
    rad[0] = outer_radius_at(0.0, tip_s, radii)
    k = 1
    for p in range(m):
        h = (brk[p + 1] - brk[p]) / nsub[p]
        for j in range(nsub[p]):
            arc_step(rot, pos, bx[p], by[p], h)
            s_out[k] = brk[p] + (j + 1) * h if j + 1 < nsub[p] else brk[p + 1]
            p_out[k] = pos
            rotz_right(rot, a_n, r_out[k])
            rad[k] = outer_radius_at(s_out[k], tip_s, radii)
            k += 1
    return s_out, p_out, r_out, rad


class RigidKinematics:
    """Torsionally rigid model: exact constant-curvature links, no solver state.

    Args:
        robot: the tube set and joint limits.
        node_spacing_m: largest arc-length spacing of the returned backbone nodes (m); the
            shape itself is exact whatever the spacing.
    """

    name = "rigid"

    def __init__(self, robot: RobotConfig, node_spacing_m: float = 5e-4) -> None:
        if not node_spacing_m > 0.0:
            raise ValueError(f"node_spacing_m must be > 0, got {node_spacing_m}")
        self.robot = robot
        self.node_spacing_m = float(node_spacing_m)
        self._ell = robot.tube_lengths_m
        self._lstr = robot.straight_lengths_m
        self._kappa = robot.curvatures_per_m
        self._ei = robot.bending_stiffness_nm2
        self._radii = robot.outer_radii_m
        self._beta_home = robot.base_home_m
        self._alpha_home = robot.alpha_home_rad
        a, b, _ = robot.limit_constraints
        self._lim_a, self._lim_b = np.ascontiguousarray(a), np.ascontiguousarray(b)

    def reset(self) -> None:
        """No state to forget (present for the common interface)."""

    def batch_arrays(self) -> dict[str, np.ndarray]:
        """The model's arrays by the names the batched kernels take (:mod:`ctr_oct_env.batch`,
        the compliant model's layout: no torsion, so GJ = 1, no warm start, no solver)."""
        n = self.robot.n_tubes
        robot = np.stack([self._beta_home, self._ell, self._lstr, self._kappa, self._ei,
                          np.ones_like(self._ell), self._radii, self._alpha_home])  # fmt: skip
        return {"robot": np.ascontiguousarray(robot), "warm_q": np.zeros(2 * n),
                "warm_c": np.zeros(n), "has_warm": np.zeros(1, np.bool_),
                "solver": np.zeros(6)}  # fmt: skip

    @property
    def max_nodes(self) -> int:
        """The most backbone nodes a solve returns (the batch's buffers are this long)."""
        total = float(np.sum(self._ell)) + float(np.max(np.abs(self._beta_home)))
        return int(np.ceil(total / self.node_spacing_m)) + 4 * self.robot.n_tubes + 4

    def solve(self, q: np.ndarray) -> Backbone:
        """Backbone for joints q (2n,) after checking the joint limits."""
        q = checked_q(self.robot, q, self._lim_a, self._lim_b)
        alpha = self._alpha_home + q[0::2]
        beta = self._beta_home + q[1::2]
        s, p, r, rad = _rigid_backbone(
            alpha,
            beta,
            self._ell,
            self._lstr,
            self._kappa,
            self._ei,
            self._radii,
            self.node_spacing_m,
        )
        return Backbone(
            s_m=s,
            positions_m=p,
            rotations=r,
            outer_radius_m=rad,
            twist_tip_rad=np.zeros(self.robot.n_tubes),
            tube_tip_s_m=beta + self._ell,
            q=q,
        )

    def scene_nodes(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Node positions (N, 3) m, tip tangent (3,), outer radius per node (N,) m."""
        bb = self.solve(q)
        return bb.positions_m, bb.rotations[-1, :, 2].copy(), bb.outer_radius_m

    def tip_pose(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(tip position (3,) m, tip material frame (3, 3)) without the backbone arrays."""
        q = checked_q(self.robot, q, self._lim_a, self._lim_b)
        return _rigid_tip(
            self._alpha_home + q[0::2],
            self._beta_home + q[1::2],
            self._ell,
            self._lstr,
            self._kappa,
            self._ei,
        )

    def tip_position(self, q: np.ndarray) -> np.ndarray:
        """Tip position (3,) m: the fast path for the env step."""
        return self.tip_pose(q)[0]
