"""``ctr-oct bench kinematics``: speed and accuracy of the rigid and compliant models.

Warm solves follow a random walk of small 2-DOF steps (Δα3 ~ N(0, 0.01 rad), Δρ ~ N(0, 50 µm),
ρ kept inside the task range, α1 = α2 = ρ1 = 0) on the paper's prototype; cold solves reset the
model before each call. Numba compilation is excluded (one warm-up call first). The tip error
is against a converged 8000-step reference solved at the same q.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from ctr_oct_env.joints import paper_joint_set
from ctr_oct_env.kinematics import CompliantKinematics, RigidKinematics, RobotConfig

NODES = (10, 25, 50, 100, 200, 400)
REFERENCE_NODES = 8000


def _walk(robot: RobotConfig, count: int, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    lo, hi = robot.task_rho_limits_m()
    task = paper_joint_set(robot)
    a3, rho = 0.0, 0.0
    out = []
    for _ in range(count):
        a3 += 0.01 * rng.standard_normal()
        rho = float(np.clip(rho + 50e-6 * rng.standard_normal(), lo, hi))
        out.append(task.q([a3, rho]))
    return out


def _times_us(fn: Callable[[np.ndarray], object], qs: list[np.ndarray]) -> np.ndarray:
    t = np.empty(len(qs))
    for k, q in enumerate(qs):
        t0 = time.perf_counter()
        fn(q)
        t[k] = time.perf_counter() - t0
    return t * 1e6


def measure(quick: bool = False) -> dict[str, float]:
    """Figures named with their units; ``quick`` uses fewer samples."""
    robot = RobotConfig()
    n_walk = 500 if quick else 5000
    qs = _walk(robot, n_walk)
    fig: dict[str, float] = {}

    rigid = RigidKinematics(robot)
    rigid.tip_position(qs[0])
    t = _times_us(rigid.tip_position, qs)
    fig["rigid_tip_evals_per_s"] = 1e6 / float(t.mean())
    fig["rigid_tip_us_median"] = float(np.median(t))
    rigid.solve(qs[0])
    fig["rigid_backbone_us_median"] = float(np.median(_times_us(rigid.solve, qs[:500])))

    model = CompliantKinematics(robot)
    model.tip_position(qs[0])
    model.solve(qs[0])
    model.reset()
    t = _times_us(model.tip_position, qs)
    fig["compliant_warm_solves_per_s"] = 1e6 / float(t.mean())
    fig["compliant_warm_solve_us_median"] = float(np.median(t))
    fig["compliant_warm_solve_us_p99"] = float(np.percentile(t, 99))
    model.reset()
    fig["compliant_warm_backbone_us_median"] = float(np.median(_times_us(model.solve, qs[:500])))

    cold_qs = qs[:: max(1, len(qs) // (100 if quick else 500))]

    def cold(q: np.ndarray) -> None:
        model.reset()
        model.tip_position(q)

    t = _times_us(cold, cold_qs)
    fig["compliant_cold_solves_per_s"] = 1e6 / float(t.mean())
    fig["compliant_cold_solve_us_median"] = float(np.median(t))

    check = qs[:: max(1, len(qs) // (20 if quick else 100))]
    ref = CompliantKinematics(robot, n_nodes=REFERENCE_NODES)
    ref_tips = []
    for q in check:
        ref.reset()
        ref_tips.append(ref.tip_position(q))
    ref_tips_arr = np.array(ref_tips)

    def tip_error_um(m: CompliantKinematics) -> float:
        tips = []
        for q in check:
            m.reset()
            tips.append(m.tip_position(q))
        return float(np.max(np.linalg.norm(np.array(tips) - ref_tips_arr, axis=1)) * 1e6)

    lo, hi = robot.task_rho_limits_m()
    task = paper_joint_set(robot)
    grid = [task.q([a, r]) for a in (-3.0, -1.5, 0.0, 1.5, 3.0) for r in (lo, 0.0, hi)]
    ref_grid = []
    for q in grid:
        ref.reset()
        ref_grid.append(ref.tip_position(q))
    model = CompliantKinematics(robot)
    tips = []
    for q in grid:
        model.reset()
        tips.append(model.tip_position(q))
    err = np.linalg.norm(np.array(tips) - np.array(ref_grid), axis=1)
    fig["compliant_tip_error_um_workspace_grid"] = float(np.max(err) * 1e6)
    fig["compliant_default_nodes"] = float(model.n_nodes)
    fig["compliant_tip_error_um_vs_reference"] = tip_error_um(model)
    for n in NODES:
        m = CompliantKinematics(robot, n_nodes=n)
        m.tip_position(qs[0])
        m.reset()
        t = _times_us(m.tip_position, qs[: len(qs) // 5])
        fig[f"compliant_solve_us_nodes_{n}"] = float(np.median(t))
        fig[f"compliant_tip_error_um_nodes_{n}"] = tip_error_um(m)
    return fig


def describe(figures: dict[str, float]) -> str:
    """A text table of :func:`measure`'s figures."""
    g = figures
    lines = [
        f"{'figure':<44}{'value':>14}",
        f"{'rigid tip evaluations / s':<44}{g['rigid_tip_evals_per_s']:>14,.0f}",
        f"{'rigid tip, median µs':<44}{g['rigid_tip_us_median']:>14.2f}",
        f"{'rigid full backbone, median µs':<44}{g['rigid_backbone_us_median']:>14.2f}",
        f"{'compliant warm solves / s (tip)':<44}{g['compliant_warm_solves_per_s']:>14,.0f}",
        f"{'compliant warm solve, median µs':<44}{g['compliant_warm_solve_us_median']:>14.1f}",
        f"{'compliant warm solve, p99 µs':<44}{g['compliant_warm_solve_us_p99']:>14.1f}",
        f"{'compliant warm full backbone, median µs':<44}"
        f"{g['compliant_warm_backbone_us_median']:>14.1f}",
        f"{'compliant cold solves / s':<44}{g['compliant_cold_solves_per_s']:>14,.0f}",
        f"{'compliant cold solve, median µs':<44}{g['compliant_cold_solve_us_median']:>14.1f}",
        f"{'compliant tip error vs 8000-step ref, µm':<44}"
        f"{g['compliant_tip_error_um_vs_reference']:>14.4f}"
        f"  (n_nodes = {g['compliant_default_nodes']:.0f})",
        f"{'tip error, cold, 5×3 (α3, ρ) grid, µm':<44}"
        f"{g['compliant_tip_error_um_workspace_grid']:>14.4f}",
        "",
        f"{'n_nodes':>8}{'warm solve µs (median)':>26}{'tip error µm (max)':>22}",
    ]
    for n in NODES:
        lines.append(
            f"{n:>8}{g[f'compliant_solve_us_nodes_{n}']:>26.1f}"
            f"{g[f'compliant_tip_error_um_nodes_{n}']:>22.5f}"
        )
    return "\n".join(lines)


def publish(g: dict[str, float]) -> dict[str, str]:
    """The README's kinematics-speed table (``bench_kinematics``)."""
    from ctr_oct_env.evaluation import markdown_table

    rows = [
        ["rigid tip evaluations", f"{g['rigid_tip_evals_per_s']:,.0f} /s "
         f"(median {g['rigid_tip_us_median']:.1f} µs)"],
        ["compliant solves, warm-started along a random walk",
         f"{g['compliant_warm_solves_per_s']:,.0f} /s (median "
         f"{g['compliant_warm_solve_us_median']:.0f} µs, "
         f"p99 {g['compliant_warm_solve_us_p99']:.0f} µs)"],
        ["compliant solves, cold", f"{g['compliant_cold_solves_per_s']:,.0f} /s "
         f"(median {g['compliant_cold_solve_us_median']:.0f} µs)"],
        [f"compliant tip vs {REFERENCE_NODES}-step reference "
         f"({g['compliant_default_nodes']:.0f} nodes): walk, workspace grid",
         f"{g['compliant_tip_error_um_vs_reference']:.4f} µm, "
         f"{g['compliant_tip_error_um_workspace_grid']:.3f} µm"],
        ["solve time vs RK4 nodes " + " / ".join(str(n) for n in NODES),
         " / ".join(f"{g[f'compliant_solve_us_nodes_{n}']:.0f}" for n in NODES) + " µs"],
    ]  # fmt: skip
    return {"bench_kinematics": markdown_table(("benchmark", "figure"), rows)}
