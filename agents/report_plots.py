"""Figures of the evaluation report: error vs iteration, tip paths over a B-scan, success curve."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ctr_oct_env import stats

STYLES = ("-", "--", ":", "-.")


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(plt: Any, fig: Any, out: Path, name: str) -> str:
    """Lay out, write ``out/name`` as PNG, close the figure; returns ``name``."""
    fig.tight_layout()
    fig.savefig(out / name, dpi=120)
    plt.close(fig)
    return name


def _padded_errors(records: list[Any]) -> np.ndarray:
    """True error per iteration, each episode carried forward at its final value."""
    length = max(len(r.errors_um) for r in records)
    return np.array(
        [r.errors_um + [r.errors_um[-1]] * (length - len(r.errors_um)) for r in records]
    )


def error_vs_iteration(out: Path, results: dict, tolerance_um: float) -> str:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.5, 4))
    for name, eps in results["nominal"].items():
        recs = [e.record for e in eps if e.record is not None]
        if not recs:
            continue
        err = _padded_errors(recs)
        it = np.arange(err.shape[1])
        (line,) = ax.plot(it, np.median(err, axis=0), label=name)
        q1, q3 = np.percentile(err, [25, 75], axis=0)
        ax.fill_between(it, q1, q3, color=line.get_color(), alpha=0.15)
    ax.axhline(tolerance_um, ls=":", color="k", lw=0.8, label=f"ξ = {tolerance_um:g} µm")
    ax.set_yscale("log")
    ax.set_xlim(0, 60)
    ax.set_xlabel("iteration (servo probing included)")
    ax.set_ylabel("true error (µm): median, IQR band")
    ax.set_title("Error vs iteration, nominal simulator (ended episodes carried forward)")
    ax.legend(fontsize=8)
    return _save(plt, fig, out, "error_vs_iteration.png")


def tip_paths(out: Path, results: dict, envs: dict) -> str:
    """Tip paths of every policy from the first held-out seed, over that episode's B-scan."""
    plt = _plt()
    nominal = results["nominal"]
    first = next(e for eps in nominal.values() for e in eps if e.record is not None)
    env = next(env for (cond, _), env in envs.items() if cond == "nominal")
    env.reset(seed=first.seed)
    frame = env.unwrapped.sim.frame(np.random.default_rng(0))
    fig, ax = plt.subplots(figsize=(6.5, 4.8))
    ax.imshow(frame, cmap="gray", extent=(0, frame.shape[1], frame.shape[0], 0))
    for name, eps in nominal.items():
        rec = next((e.record for e in eps if e.seed == first.seed and e.record), None)
        if rec is None:
            continue
        p = np.array(rec.tip_path_px)
        ax.plot(p[:, 0], p[:, 1], "-o", ms=2, lw=1, label=f"{name} ({rec.steps} it.)")
    ax.plot(*first.record.target_px[:2], "g+", ms=16, mew=2, label="target")
    ax.set_title(f"Tip paths, held-out seed {first.seed}")
    ax.legend(fontsize=7, loc="lower right")
    return _save(plt, fig, out, "tip_paths.png")


def success_vs_tolerance(out: Path, summary: dict, tolerance_um: float) -> str:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.5, 4))
    colors: dict[str, Any] = {}
    for k, (cond, by_policy) in enumerate(summary.items()):
        for name, a in by_policy.items():
            (line,) = ax.plot(
                stats.TOLERANCES_UM,
                100 * np.asarray(a["success_curve"]),
                STYLES[k % len(STYLES)],
                color=colors.get(name),
                label=f"{name} ({cond})",
            )
            colors.setdefault(name, line.get_color())
    ax.axvline(tolerance_um, ls=":", color="k", lw=0.8)
    ax.set_xlabel("tolerance on the final true error (µm)")
    ax.set_ylabel("episodes within tolerance (%)")
    ax.set_ylim(-2, 102)
    ax.set_title("Success vs tolerance (failed episodes never count)")
    ax.legend(fontsize=7, ncol=2)
    return _save(plt, fig, out, "success_vs_tolerance.png")


def write_all(out: Path, results: dict, summary: dict, envs: dict) -> list[str]:
    """Write every figure that the conditions allow; returns their file names."""
    any_env = next(iter(envs.values()))
    tolerance = any_env.unwrapped.config.task.tolerance_um
    figures = [success_vs_tolerance(out, summary, tolerance)]
    if "nominal" in results and any(e.record for eps in results["nominal"].values() for e in eps):
        figures = [
            error_vs_iteration(out, results, tolerance),
            tip_paths(out, results, envs),
            *figures,
        ]
    return figures
