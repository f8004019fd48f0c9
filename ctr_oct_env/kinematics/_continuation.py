"""Numba Newton on the initial twist rates and natural-parameter continuation with halving."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ._shooting import lu_solve, setup, shoot

OK, SNAPPING, NO_CONVERGENCE, NON_FINITE = 0, 1, 2, 3
_N_OK, _N_NOCONV, _N_TRUST, _N_NONFINITE, _N_SINGULAR = 0, 1, 2, 3, 4


@njit(cache=True)
def newton(
    c: np.ndarray,
    alpha: np.ndarray,
    beta: np.ndarray,
    ell: np.ndarray,
    brk: np.ndarray,
    acoef: np.ndarray,
    bcoef: np.ndarray,
    tip_idx: np.ndarray,
    nsteps: np.ndarray,
    tol: float,
    max_iter: int,
    trust: float,
    res: np.ndarray,
    jmat: np.ndarray,
    th_tip: np.ndarray,
    pos: np.ndarray,
    rot: np.ndarray,
) -> tuple[int, int, float]:
    """Newton on c (updated in place) until max|r| ≤ tol (1/m).

    Every step must move each tube's twist by at most ``trust`` rad (|δc_i| ℓ_i), which keeps
    the iteration on the branch it started from. Returns (status, shots, det ∂r/∂c).
    """
    n = c.shape[0]
    dummy1 = np.zeros(1)
    dummy2 = np.zeros((1, 3))
    dummy3 = np.zeros((1, 3, 3))
    for it in range(max_iter + 1):
        shoot(
            c,
            alpha,
            beta,
            brk,
            acoef,
            bcoef,
            tip_idx,
            nsteps,
            True,
            False,
            res,
            jmat,
            th_tip,
            pos,
            rot,
            dummy1,
            dummy2,
            dummy3,
            dummy1,
        )
        worst = 0.0
        for i in range(n):
            if not math.isfinite(res[i]):
                return _N_NONFINITE, it + 1, 0.0
            worst = max(worst, abs(res[i]))
        if worst <= tol:
            _, det = lu_solve(jmat, res)
            return _N_OK, it + 1, det
        if it == max_iter:
            return _N_NOCONV, it + 1, 0.0
        delta, det = lu_solve(jmat, -res)
        if det == 0.0 or not math.isfinite(det):
            return _N_SINGULAR, it + 1, 0.0
        for i in range(n):
            if not abs(delta[i]) * ell[i] <= trust:
                return _N_TRUST, it + 1, det
        for i in range(n):
            c[i] += delta[i]
    return _N_NOCONV, max_iter + 1, 0.0


@njit(cache=True)
def continuation(
    c0: np.ndarray,
    alpha0: np.ndarray,
    beta0: np.ndarray,
    alpha1: np.ndarray,
    beta1: np.ndarray,
    ell: np.ndarray,
    lstraight: np.ndarray,
    kappa: np.ndarray,
    ei: np.ndarray,
    gj: np.ndarray,
    n_nodes: int,
    tol: float,
    max_iter: int,
    trust: float,
    min_substep: float,
    max_shots: int,
) -> tuple[int, np.ndarray, float, int, np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """Follow the solution branch through (c0 at q0) along the straight joint path to q1.

    A substep is accepted when Newton converges within the trust region and det ∂r/∂c > 0
    (the sign of the stable branch, which contains the torsion-free solution J = I). A failed
    substep is halved; when it falls below ``min_substep`` (fraction of the path) the branch
    ends at a fold: the robot snaps. Returns (status, c, det, shots, residual, twist at tips,
    tip position, tip Bishop frame, fraction of the path done).
    """
    n = c0.shape[0]
    c = c0.copy()
    trial = c0.copy()
    res = np.zeros(n)
    jmat = np.zeros((n, n))
    th_tip = np.zeros(n)
    pos = np.zeros(3)
    rot = np.eye(3)
    done = 0.0
    step = 1.0
    shots = 0
    det_ok = 1.0
    last_fail = _N_OK
    alpha = alpha1.copy()
    beta = beta1.copy()
    while done < 1.0:
        t = min(1.0, done + step)
        for i in range(n):
            if t == 1.0:
                alpha[i] = alpha1[i]
                beta[i] = beta1[i]
            else:
                alpha[i] = alpha0[i] + t * (alpha1[i] - alpha0[i])
                beta[i] = beta0[i] + t * (beta1[i] - beta0[i])
        brk, acoef, bcoef, tip_idx, nsteps = setup(beta, ell, lstraight, kappa, ei, gj, n_nodes)
        trial[:] = c
        status, used, det = newton(
            trial,
            alpha,
            beta,
            ell,
            brk,
            acoef,
            bcoef,
            tip_idx,
            nsteps,
            tol,
            max_iter,
            trust,
            res,
            jmat,
            th_tip,
            pos,
            rot,
        )
        shots += used
        if status == _N_OK and det > 0.0:
            c[:] = trial
            det_ok = det
            done = t
            step = min(2.0 * step, 1.0)
        else:
            last_fail = status
            step *= 0.5
            if step < min_substep:
                code = NON_FINITE if last_fail == _N_NONFINITE else SNAPPING
                return code, c, det_ok, shots, res, th_tip, pos, rot, done
        if shots > max_shots:
            return NO_CONVERGENCE, c, det_ok, shots, res, th_tip, pos, rot, done
    return OK, c, det_ok, shots, res, th_tip, pos, rot, done


@njit(cache=True)
def solve_warm(
    q: np.ndarray,
    beta_home: np.ndarray,
    alpha_home: np.ndarray,
    ell: np.ndarray,
    lstraight: np.ndarray,
    kappa: np.ndarray,
    ei: np.ndarray,
    gj: np.ndarray,
    n_nodes: int,
    tol: float,
    max_iter: int,
    trust: float,
    min_substep: float,
    max_shots: int,
    warm_q: np.ndarray,
    warm_c: np.ndarray,
    has_warm: np.ndarray,
) -> tuple[int, float, int, bool, float, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Solve at joints q (2n,) from the warm start, which is updated in place on success.

    The tubes turn to α = ``alpha_home`` + q[0::2] and their bases sit at β = ``beta_home`` +
    q[1::2] (rad, m). Warm (``has_warm[0]``): continuation from the last solution (``warm_q``,
    ``warm_c``). Cold: from the torsion-free solution with every tube aligned to tube 1, the
    others rotated by their wrapped relative angle. Returns (status, path fraction done, RK4
    sweeps, cold, det ∂r/∂c, α used (n,), β (n,), residual (n,), twist rates c (n,)); on
    success also
    returns the tip's twist and pose through :func:`continuation`'s outputs, recomputed by the
    caller with :func:`~ctr_oct_env.kinematics._shooting.nodes` when it needs the backbone.
    """
    n = beta_home.shape[0]
    alpha1 = np.empty(n)
    beta1 = np.empty(n)
    for i in range(n):
        alpha1[i] = alpha_home[i] + q[2 * i]
        beta1[i] = beta_home[i] + q[2 * i + 1]
    cold = not has_warm[0]
    alpha0 = np.empty(n)
    beta0 = np.empty(n)
    if cold:
        ref = alpha1[0]
        for i in range(1, n):
            d = alpha1[i] - ref
            alpha1[i] = ref + math.atan2(math.sin(d), math.cos(d))
        for i in range(n):
            alpha0[i] = ref
            beta0[i] = beta1[i]
        c0 = np.zeros(n)
    else:
        for i in range(n):
            alpha0[i] = alpha_home[i] + warm_q[2 * i]
            beta0[i] = beta_home[i] + warm_q[2 * i + 1]
        c0 = warm_c.copy()
    status, c, det, shots, res, th_tip, pos, rot, done = continuation(
        c0, alpha0, beta0, alpha1, beta1, ell, lstraight, kappa, ei, gj, n_nodes, tol, max_iter,
        trust, min_substep, max_shots,
    )  # fmt: skip
    if status == OK:
        for j in range(3):
            if not math.isfinite(pos[j]):
                status = NON_FINITE
            for k in range(3):
                if not math.isfinite(rot[j, k]):
                    status = NON_FINITE
    if status == OK:
        for j in range(2 * n):
            warm_q[j] = q[j]
        for i in range(n):
            warm_c[i] = c[i]
        has_warm[0] = True
    twist = np.empty(n)
    for i in range(n):
        twist[i] = th_tip[i] - alpha1[i]
    return status, done, shots, cold, det, alpha1, beta1, res, twist
