"""Rigid and torsionally compliant CTR kinematics: physics checks with stated tolerances.

Measured gaps (prototype, tip, compliant vs rigid, at (α3, ρ) = (1, 10 mm), (2, 0), (−1.5,
20 mm), (0.5, −15 mm)): 1360, 1950, 2780, 270 µm with the physical GJ; they fall as 1/GJ
(35, 26, 73, 5 µm at 100 × GJ; 0.36, 0.26, 0.74, 0.05 µm at 10⁴ × GJ). With the transmission
lengths set to 0 the gaps are 685, 829, 1530, 113 µm: the rest is the twist of the curved parts
inside the actuation unit and along the exposed overlap.
"""

from __future__ import annotations

from itertools import pairwise

import numpy as np
import pytest

from ctr_oct_env.joints import paper_joint_set
from ctr_oct_env.kinematics import (
    Backbone,
    CompliantKinematics,
    JointLimitError,
    KinematicsError,
    RigidKinematics,
    RobotConfig,
    Tube,
    make_kinematics,
)

ROBOT = RobotConfig()
task_q = paper_joint_set(ROBOT).q  # joints (6,) of the paper's inputs [α3 rad, ρ m]
TASK_POINTS = [(1.0, 0.01), (2.0, 0.0), (-1.5, 0.02), (0.5, -0.015)]


def _rz(g: float) -> np.ndarray:
    c, s = np.cos(g), np.sin(g)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _one_tube(kappa: float = 8.0) -> RobotConfig:
    tube = Tube(
        curvature_per_m=kappa,
        curved_length_m=0.1,
        straight_length_m=0.2,
        outer_diameter_m=1.2e-3,
        wall_thickness_m=0.2e-3,
    )
    return RobotConfig(tubes=(tube,), home_tip_s_m=(0.06,))


@pytest.mark.parametrize("name", ["rigid", "compliant"])
def test_one_curved_tube_lies_on_its_circle(name: str) -> None:
    kappa, alpha = 8.0, 0.7
    robot = _one_tube(kappa)
    bb = make_kinematics(name, robot).solve(np.array([alpha, 0.01]))
    s = bb.s_m
    assert s[-1] == pytest.approx(0.07, abs=1e-12)
    radial = (1.0 - np.cos(kappa * s)) / kappa
    expected = np.stack([radial * np.cos(alpha), radial * np.sin(alpha), np.sin(kappa * s) / kappa])
    err = np.max(np.abs(bb.positions_m - expected.T))
    assert err < 1e-12, f"{name}: {err * 1e6:.3g} µm off the circle"
    # material frame at the tip: tangent of the circle, x axis toward the centre side
    t = np.array(
        [
            np.sin(kappa * s[-1]) * np.cos(alpha),
            np.sin(kappa * s[-1]) * np.sin(alpha),
            np.cos(kappa * s[-1]),
        ]
    )
    np.testing.assert_allclose(bb.tip_rotation[:, 2], t, atol=1e-12)
    np.testing.assert_allclose(bb.twist_tip_rad, [0.0], atol=1e-12)


def test_alpha_zero_bends_toward_plus_x() -> None:
    for name in ("rigid", "compliant"):
        tip = make_kinematics(name, ROBOT).tip_position(ROBOT.q_home)
        assert tip[0] > 1e-3 and abs(tip[1]) < 1e-15, name


def _two_cancelling_tubes() -> RobotConfig:
    outer = Tube(
        curvature_per_m=6.0,
        curved_length_m=0.08,
        straight_length_m=0.05,
        outer_diameter_m=2.0e-3,
        wall_thickness_m=0.2e-3,
    )
    inner_od, inner_wall = 1.4e-3, 0.2e-3
    inner = Tube(
        curvature_per_m=1.0,
        curved_length_m=0.08,
        straight_length_m=0.07,
        outer_diameter_m=inner_od,
        wall_thickness_m=inner_wall,
    )
    k_inner = 6.0 * outer.bending_stiffness_nm2 / inner.bending_stiffness_nm2  # EI κ equal
    inner = inner.replace(curvature_per_m=k_inner)
    return RobotConfig(tubes=(outer, inner), home_tip_s_m=(0.02, 0.02))


@pytest.mark.parametrize("name", ["rigid", "compliant"])
def test_two_equal_tubes_rotated_by_pi_cancel(name: str) -> None:
    robot = _two_cancelling_tubes()
    bb = make_kinematics(name, robot).solve(np.array([0.3, 0.0, 0.3 + np.pi, 0.0]))
    lateral = np.max(np.linalg.norm(bb.positions_m[:, :2], axis=1))
    assert lateral < 1e-9, f"{name}: backbone leaves the axis by {lateral * 1e6:.3g} µm"
    assert bb.tip_position_m[2] == pytest.approx(0.02, abs=1e-12)


@pytest.mark.parametrize("name", ["rigid", "compliant"])
def test_rotating_all_tubes_rotates_the_backbone_about_z(name: str) -> None:
    gamma = 1.1
    q = task_q([0.8, 0.005])
    q_rot = q.copy()
    q_rot[0::2] += gamma
    bb = make_kinematics(name, ROBOT).solve(q)
    bb_rot = make_kinematics(name, ROBOT).solve(q_rot)
    rz = _rz(gamma)
    np.testing.assert_allclose(bb_rot.positions_m, bb.positions_m @ rz.T, atol=1e-12)
    np.testing.assert_allclose(bb_rot.rotations, rz @ bb.rotations, atol=1e-10)
    np.testing.assert_allclose(bb_rot.twist_tip_rad, bb.twist_tip_rad, atol=1e-10)


@pytest.mark.parametrize("name", ["rigid", "compliant"])
def test_home_angles_turn_the_tubes_as_their_joints_would(name: str) -> None:
    """A tube mounted at α_home in its collet is the tube at joint α_home + α."""
    home = (0.04, -0.03, 0.05)
    turned = ROBOT.replace(home_angle_rad=home)
    q = task_q([0.8, 0.005])
    q_turned = q.copy()
    q_turned[0::2] += home
    bb = make_kinematics(name, turned).solve(q)
    ref = make_kinematics(name, ROBOT).solve(q_turned)
    np.testing.assert_allclose(bb.positions_m, ref.positions_m, atol=1e-12)
    np.testing.assert_allclose(bb.rotations, ref.rotations, atol=1e-10)
    moved = np.linalg.norm(bb.tip_position_m - make_kinematics(name, ROBOT).solve(q).tip_position_m)
    assert moved > 1e-4  # the offsets matter: the tip moved by more than 100 µm


@pytest.mark.parametrize("bad", [(0.1, 0.2), (0.0, float("nan"), 0.0)])
def test_home_angles_need_one_finite_angle_per_tube(bad: tuple[float, ...]) -> None:
    with pytest.raises(ValueError, match="home_angle_rad must be 3 finite angles"):
        RobotConfig(home_angle_rad=bad)


def _gaps_um(model: CompliantKinematics, rigid: RigidKinematics) -> np.ndarray:
    gaps = []
    for a3, rho in TASK_POINTS:
        q = task_q([a3, rho])
        model.reset()
        gaps.append(np.linalg.norm(model.tip_position(q) - rigid.tip_position(q)) * 1e6)
    return np.array(gaps)


def test_compliant_tends_to_rigid_as_torsional_stiffness_grows() -> None:
    rigid = RigidKinematics(ROBOT)
    gaps = {
        s: _gaps_um(CompliantKinematics(ROBOT, torsional_stiffness_scale=s), rigid)
        for s in (1.0, 100.0, 1e4)
    }
    msg = "tip gap compliant−rigid (µm) per GJ scale: " + str(
        {s: np.round(g, 3).tolist() for s, g in gaps.items()}
    )
    assert np.all(gaps[1.0] > 100.0), msg  # torsion matters for the prototype (mm scale)
    assert np.all(gaps[100.0] < 0.05 * gaps[1.0]), msg
    assert np.all(gaps[1e4] < 0.012 * gaps[100.0]), msg  # ∝ 1/GJ once torsion is small
    assert np.max(gaps[1e4]) < 1.0, msg


def test_compliant_gap_shrinks_when_transmissions_vanish() -> None:
    short = ROBOT.replace(tubes=[t.replace(straight_length_m=0.0) for t in ROBOT.tubes])
    full = _gaps_um(CompliantKinematics(ROBOT), RigidKinematics(ROBOT))
    none = _gaps_um(CompliantKinematics(short), RigidKinematics(short))
    msg = f"gap with Table I transmissions {np.round(full, 1)} µm, without {np.round(none, 1)} µm"
    assert np.all(none < 0.7 * full), msg
    # the rigid model does not depend on the transmissions (bases move, exposed shape does not)
    for a3, rho in TASK_POINTS:
        q = task_q([a3, rho])
        np.testing.assert_allclose(
            RigidKinematics(short).tip_position(q),
            RigidKinematics(ROBOT).tip_position(q),
            atol=1e-15,
        )


def test_bvp_residual_below_tolerance_and_stable_branch() -> None:
    model = CompliantKinematics(ROBOT, tol_residual_per_m=1e-9)
    for a3, rho in [*TASK_POINTS, (3.0, 0.0275)]:
        model.solve(task_q([a3, rho]))
        sol = model.last_solution
        assert sol is not None
        assert np.max(np.abs(sol.residual_per_m)) <= 1e-9
        assert sol.jacobian_det > 0.0


def test_warm_and_cold_agree_and_tip_fast_path_matches() -> None:
    warm = CompliantKinematics(ROBOT)
    rng = np.random.default_rng(3)
    a3, rho = 0.0, 0.0
    for _ in range(100):
        a3 += 0.01 * rng.standard_normal()
        rho = float(np.clip(rho + 5e-5 * rng.standard_normal(), -0.015, 0.0275))
        tip_warm = warm.tip_position(task_q([a3, rho]))
    cold = CompliantKinematics(ROBOT)
    bb = cold.solve(task_q([a3, rho]))
    assert cold.last_solution is not None and cold.last_solution.cold
    np.testing.assert_allclose(bb.tip_position_m, tip_warm, atol=1e-10)
    np.testing.assert_allclose(cold.tip_position(task_q([a3, rho])), tip_warm, atol=1e-10)
    pos, rot = cold.tip_pose(task_q([a3, rho]))
    np.testing.assert_allclose(pos, bb.tip_position_m, atol=1e-12)
    np.testing.assert_allclose(rot, bb.tip_rotation, atol=1e-12)


def test_deterministic_after_reset() -> None:
    qs = [task_q([0.1 * k, 1e-3 * k]) for k in range(8)]
    model = CompliantKinematics(ROBOT)
    first = [model.tip_position(q) for q in qs]
    model.reset()
    again = [model.tip_position(q) for q in qs]
    fresh = [CompliantKinematics(ROBOT).tip_position(q) for q in qs[:1]]
    assert all(np.array_equal(a, b) for a, b in zip(first, again, strict=True))
    assert np.array_equal(fresh[0], first[0])


@pytest.mark.parametrize("name", ["rigid", "compliant"])
def test_backbone_is_consistent(name: str) -> None:
    bb = make_kinematics(name, ROBOT).solve(task_q([1.3, 0.012]))
    assert isinstance(bb, Backbone)
    n = bb.n_nodes
    assert bb.positions_m.shape == (n, 3) and bb.rotations.shape == (n, 3, 3)
    assert bb.outer_radius_m.shape == (n,) and bb.twist_tip_rad.shape == (3,)
    assert np.all(np.diff(bb.s_m) > 0) and bb.s_m[0] == 0.0
    assert bb.s_m[-1] == pytest.approx(0.062, abs=1e-12)
    eye = np.einsum("nji,njk->nik", bb.rotations, bb.rotations)
    np.testing.assert_allclose(eye, np.broadcast_to(np.eye(3), eye.shape), atol=1e-12)
    chord = np.diff(bb.positions_m, axis=0) / np.diff(bb.s_m)[:, None]
    mean_tangent = 0.5 * (bb.rotations[1:, :, 2] + bb.rotations[:-1, :, 2])
    np.testing.assert_allclose(chord, mean_tangent, atol=2e-3)
    assert set(np.unique(bb.outer_radius_m)) <= set(ROBOT.outer_radii_m)
    assert bb.outer_radius_m[0] == ROBOT.outer_radii_m[0]
    assert bb.outer_radius_m[-1] == ROBOT.outer_radii_m[2]


@pytest.mark.parametrize("name", ["rigid", "compliant"])
def test_out_of_limits_and_nan_raise_joint_limit_error(name: str) -> None:
    model = make_kinematics(name, ROBOT)
    for q in (
        np.array([0.0, 0.0, 0.0, 0.0, np.nan, 0.0]),  # α3 not a number
        task_q([0.0, 0.03]),
        task_q([0.0, -0.016]),
    ):
        with pytest.raises(JointLimitError) as info:
            model.tip_position(q)
        assert info.value.reason == "joint_limits"
        with pytest.raises(JointLimitError):
            model.solve(q)


def test_prototype_snaps_when_alpha3_turns_past_the_fold() -> None:
    """At ρ = 0, turning α3 up from 0 (α1 = α2 = 0) the branch folds at α3 ≈ 3.40 rad."""
    model = CompliantKinematics(ROBOT)
    last_ok = 0.0
    with pytest.raises(KinematicsError) as info:
        for a3 in np.arange(0.0, 4.0, 0.05):
            model.tip_position(task_q([float(a3), 0.0]))
            last_ok = float(a3)
    assert info.value.reason == "snapping"
    assert 3.3 <= last_ok <= 3.45, last_ok
    # the warm start keeps the last good solution: the previous q still solves
    model.tip_position(task_q([last_ok, 0.0]))
    # and a stiff-torsion robot does not snap on the same sweep
    stiff = CompliantKinematics(ROBOT, torsional_stiffness_scale=10.0)
    for a3 in np.arange(0.0, 4.0, 0.05):
        stiff.tip_position(task_q([float(a3), 0.0]))


def test_make_kinematics_names() -> None:
    assert isinstance(make_kinematics("rigid"), RigidKinematics)
    assert isinstance(make_kinematics("compliant", ROBOT, n_nodes=20), CompliantKinematics)
    with pytest.raises(ValueError, match="unknown kinematics"):
        make_kinematics("soft")  # type: ignore[arg-type]


# -- robots of 2 to 4 tubes against an independent solution of the same model ------------------
def _pieces(robot: RobotConfig, q: np.ndarray) -> tuple[np.ndarray, ...]:
    """Bases β, tips, curve starts (m) and the breaks of the exposed length [0, last tip]."""
    beta = robot.base_home_m + q[1::2]
    tip, bend = beta + robot.tube_lengths_m, beta + robot.straight_lengths_m
    return beta, tip, bend, np.array(sorted({0.0, *(float(x) for x in (*tip, *bend) if x > 0)}))


def _bending(robot: RobotConfig, s: float, tip: np.ndarray, bend: np.ndarray) -> tuple:
    """EI_i κ_i(s) of the tubes present at s and their Σ EI (the pieces are constant)."""
    present = s < tip
    kappa = np.where(present & (s >= bend), robot.curvatures_per_m, 0.0)
    ei = robot.bending_stiffness_nm2
    return ei * kappa, np.sum(ei[present])


def _scipy_solution(robot: RobotConfig, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Twist rates at the front plate c_i (1/m) and the tip (m) by scipy's collocation BVP
    solver and an adaptive ODE integration, written from the model's equations alone:
    θ_i'' = (EI_i κ_i / GJ_i) Σ_j (EI_j κ_j / Σ EI) sin(θ_i − θ_j) on [0, L], θ_i(0) + β_i θ_i'(0)
    = α_i (the straight transmission twists at a constant rate), θ_i'(L) = 0 (free tips); the
    backbone's tangent turns toward Σ EI_j κ_j (cos θ_j, sin θ_j) / Σ EI in the torsion-free
    frame. One BVP variable block per piece of constant tube set, joined by continuity."""
    from scipy.integrate import solve_bvp, solve_ivp

    n, alpha = robot.n_tubes, q[0::2]
    beta, tip, bend, brk = _pieces(robot, q)
    spans = np.diff(brk)
    parts = [_bending(robot, 0.5 * (a + b), tip, bend) for a, b in pairwise(brk)]
    gj = robot.torsional_stiffness_nm2

    def rhs(_t: np.ndarray, y: np.ndarray) -> np.ndarray:
        out = np.empty_like(y)
        for p, ((eik, total), h) in enumerate(zip(parts, spans, strict=True)):
            th, w = y[2 * n * p : 2 * n * p + n], y[2 * n * p + n : 2 * n * (p + 1)]
            pull = np.einsum("j,ijk->ik", eik / total, np.sin(th[:, None] - th[None, :]))
            out[2 * n * p : 2 * n * p + n] = h * w
            out[2 * n * p + n : 2 * n * (p + 1)] = h * (eik / gj)[:, None] * pull
        return out

    def bc(ya: np.ndarray, yb: np.ndarray) -> np.ndarray:
        joins = [yb[2 * n * p : 2 * n * (p + 1)] - ya[2 * n * (p + 1) : 2 * n * (p + 2)]
                 for p in range(len(parts) - 1)]  # fmt: skip
        return np.concatenate([ya[:n] + beta * ya[n : 2 * n] - alpha, *joins, yb[-n:]])

    mesh = np.linspace(0.0, 1.0, 50)
    guess = np.tile(np.r_[alpha, np.zeros(n)], len(parts))[:, None] * np.ones(mesh.size)
    sol = solve_bvp(rhs, bc, mesh, guess, tol=1e-10, max_nodes=100_000)
    assert sol.success, sol.message
    pos, rot = np.zeros(3), np.eye(3)
    for p, ((eik, total), (a, b)) in enumerate(zip(parts, pairwise(brk), strict=True)):

        def shape(s: float, z: np.ndarray, p: int = p, a: float = a, b: float = b,
                  eik: np.ndarray = eik, total: float = total) -> np.ndarray:
            th = sol.sol((s - a) / (b - a))[2 * n * p : 2 * n * p + n]
            dx, dy = eik @ np.cos(th) / total, eik @ np.sin(th) / total
            r = z[3:].reshape(3, 3)
            turn = np.array([[0.0, 0.0, dx], [0.0, 0.0, dy], [-dx, -dy, 0.0]])
            return np.r_[r[:, 2], (r @ turn).ravel()]

        run = solve_ivp(shape, (a, b), np.r_[pos, rot.ravel()], rtol=1e-11, atol=1e-13)
        pos, rot = run.y[:3, -1], run.y[3:, -1].reshape(3, 3)
    return sol.sol(0.0)[n : 2 * n], pos


@pytest.mark.parametrize("name", ["two_tube", "baran2017", "four_tube"])
def test_compliant_model_of_any_tube_count_equals_an_independent_bvp_solve(name: str) -> None:
    """Measured: tips within 0.01 µm of scipy's solution at the default 30 RK4 steps, twist
    rates within 1e-9 1/m, on 2, 3 and 4 tubes."""
    robot = RobotConfig.from_any(name)
    rng = np.random.default_rng(7)
    for _ in range(3):
        q = robot.q_home.copy()
        q[0::2] = rng.uniform(-1.0, 1.0, robot.n_tubes)
        q[-1] = q[-3] = rng.uniform(-5e-3, 5e-3)  # the innermost pair's translation
        model = CompliantKinematics(robot, tol_residual_per_m=1e-10)
        tip = model.tip_position(q)
        rates, reference = _scipy_solution(robot, q)
        assert model.last_solution is not None
        np.testing.assert_allclose(model.last_solution.twist_rate_base_per_m, rates, atol=1e-8)
        assert np.linalg.norm(tip - reference) < 0.05e-6, (q, tip, reference)


@pytest.mark.parametrize("name", ["two_tube", "four_tube"])
def test_snapping_is_detected_for_any_tube_count(name: str) -> None:
    """Turning the innermost tube from 0 the stable branch folds (2 tubes near 3.6 rad, 4 near
    6.25 rad): the model raises "snapping" there, with the shooting Jacobian's determinant
    falling toward 0 on the way, and keeps its last good solution; a robot of ten times the
    torsional stiffness does not snap on the same sweep."""
    robot = RobotConfig.from_any(name)
    model = CompliantKinematics(robot)
    q, dets = robot.q_home.copy(), []
    with pytest.raises(KinematicsError) as info:
        for a in np.arange(0.0, 3 * np.pi, 0.05):
            q[-2] = a
            model.tip_position(q)
            assert model.last_solution is not None
            dets.append(model.last_solution.jacobian_det)
    assert info.value.reason == "snapping"
    assert 0 < dets[-1] < 0.2 * dets[0], (dets[0], dets[-1])
    q[-2] -= 0.05  # the warm start keeps the last good solution: the previous q still solves
    model.tip_position(q)
    stiff = CompliantKinematics(robot, torsional_stiffness_scale=10.0)
    for a in np.arange(0.0, 3 * np.pi, 0.05):
        q[-2] = a
        stiff.tip_position(q)
