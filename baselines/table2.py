"""Table II of Baran et al. in simulation: ``ctr-oct servo --table2 [--env ID]``.

Runs the paper's protocol (the servo along X, along Y and in 2-D with the paper's (λ, ξ)) over
seeded episodes, starts and targets drawn as the environment does, for the paper's controller
and its improved variants, and writes a Markdown table, CSVs and figures in the paper's style
(error versus iteration, Fig. 8b / 9b; 2-D tip path over the B-scan, Fig. 10).

On a volume id (``--env CTROCT3D-Coords-v1``) the same protocol runs the generalised servo
(``servo3d``) over :data:`VOLUME_ROWS`: the volume's one protocol (``xyz``) at the paper's gain
and larger ones, and at the paper's coarse tolerance and its best accuracy (no paper figures to
compare with; ``ctr-oct bench servo3d`` publishes these rows with intervals and bench time).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm import tqdm

import ctr_oct_env  # noqa: F401  (registers the envs)
from ctr_oct_env import evaluation
from ctr_oct_env.baselines.servos import GAIN_VARIANTS, make_servo, servo_env
from ctr_oct_env.envs import EnvConfig
from ctr_oct_env.evaluation import EpisodeRecord, Outcome
from ctr_oct_env.registration import MAX_EPISODE_STEPS, family
from ctr_oct_env.seeds import HELD_OUT_SEED


@dataclass(frozen=True)
class Row:
    task: str
    gain: float
    tolerance_um: float
    paper_iterations: int | None
    paper_error_um: float | None  # None: a row the paper did not run (the volume's)


# Baran et al., Table II and Section V.C (the 2-D rows; no iteration count for the second).
PAPER_ROWS: tuple[Row, ...] = (
    Row("x", 0.01, 240.0, 22, 210.0),
    Row("x", 0.05, 60.0, 10, 10.0),
    Row("x", 0.1, 60.0, 6, 12.0),
    Row("y", 0.05, 300.0, 18, 290.0),
    Row("y", 0.2, 100.0, 23, 79.0),
    Row("y", 0.3, 100.0, 7, 74.0),
    Row("xy", 0.1, 300.0, 19, 295.0),
    Row("xy", 0.1, 100.0, None, 55.0),
)
# The volume's rows (ctr-oct bench servo3d's): the paper's λ at the default ξ, larger gains, and
# the paper's coarse tolerance and its best accuracy at λ = 0.3.
VOLUME_ROWS: tuple[Row, ...] = tuple(
    Row("xyz", gain, xi, None, None)
    for gain, xi in ((0.1, 30.0), (0.3, 30.0), (0.6, 30.0), (0.3, 100.0), (0.3, 10.0))
)
PAPER_SERVO = "servo"
VOLUME_SERVO = "servo3d"
PLANE_ID, VOLUME_ID = servo_env(PAPER_SERVO), servo_env(VOLUME_SERVO)  # the ids they read
MAX_STEPS = 600  # λ = 0.01 needs a few hundred iterations from a 1 mm start
# The volume's rows (λ ≥ 0.1) end in a few tens of iterations: they run at the ids' own limit
VOLUME_MAX_STEPS = MAX_EPISODE_STEPS


def rows_of(env_id: str) -> tuple[Row, ...]:
    """The protocol's rows on ``env_id``'s family: the paper's in the plane, the volume's."""
    return VOLUME_ROWS if is_volume(env_id) else PAPER_ROWS


def is_volume(env_id: str) -> bool:
    """Whether Table II on ``env_id`` runs the volume's rows (ValueError: not a Coords id)."""
    if family(env_id) not in (family(PLANE_ID), family(VOLUME_ID)):
        raise ValueError(f"Table II runs on a Coords id ({PLANE_ID} or {VOLUME_ID}), not "
                         f"{env_id!r}")  # fmt: skip
    return family(env_id) == family(VOLUME_ID)


def max_steps(env_id: str) -> int:
    """The rows' time limit on ``env_id``'s family (iterations)."""
    return VOLUME_MAX_STEPS if is_volume(env_id) else MAX_STEPS


def make_env(row: Row, render: bool = False, config: Any = None, env_id: str = PLANE_ID
             ) -> gym.Env:
    """The Coords env (plane or volume) of one row: its task and ξ as the success tolerance."""
    base = EnvConfig.of_family(config, volume=is_volume(env_id))
    cfg = base.replace(
        task=base.task.replace(
            task=row.task,
            tolerance_um=row.tolerance_um,
            min_target_distance_um=max(base.task.min_target_distance_um, 1.5 * row.tolerance_um),
        )
    )
    return gym.make(
        env_id,
        config=cfg,
        max_episode_steps=max_steps(env_id),
        render_mode="rgb_array" if render else None,
    )


def run_row(row: Row, servo: str, seeds: list[int], config: Any = None,
            env_id: str = PLANE_ID) -> list[Outcome]:
    """The seeded episodes of one row with one servo variant (at the row's λ and ξ), side by
    side on a native vector env (the same records as one env after the other)."""
    env = make_env(row, config=config, env_id=env_id)
    cfg = env.unwrapped.config
    venv = evaluation.batched_env(env.spec.id, len(seeds), config=cfg,
                                  max_episode_steps=max_steps(env_id))
    try:
        return evaluation.run_batched(venv, make_servo(servo, env, gain=row.gain), seeds, servo)
    finally:
        venv.close()


def records(outcomes: list[Outcome]) -> list[EpisodeRecord]:
    """The episodes that ran to an end (an episode that raised has no record)."""
    return [o.record for o in outcomes if o.record is not None]


def markdown(results: list[tuple[Row, str, dict[str, Any]]]) -> str:
    header = [
        "axis", "λ", "ξ (µm)", "servo", "paper it.", "paper error (µm)", "it. (with probing)",
        "it. (w/o probing)", "error mean / median / sd (µm)", "success", "straightness",
    ]  # fmt: skip
    rows = []
    for row, servo, a in results:
        paper_it = "–" if row.paper_iterations is None else str(row.paper_iterations)
        paper_error = "–" if row.paper_error_um is None else f"{row.paper_error_um:g}"
        rows.append(
            [
                row.task.upper(),
                f"{row.gain}",
                f"{row.tolerance_um:g}",
                servo,
                paper_it,
                paper_error,
                f"{a['iterations_mean']:.1f}",
                f"{a['iterations_without_probing_mean']:.1f}",
                f"{a['final_error_mean_um'].value:.1f} / {a['final_error_median_um'].value:.1f}"
                f" / {_sd(a)}",
                f"{100 * a['success_rate'].value:.0f} %",
                f"{a['straightness_median']:.2f}",
            ]
        )
    return evaluation.markdown_table(header, rows)


def _sd(a: dict[str, Any]) -> str:
    """The final error's sample sd (µm), or why there is none (it takes two episodes)."""
    sd = a["final_error_sd_um"]
    if np.isfinite(sd):
        return f"{sd:.1f}"
    n = a["final_error_mean_um"].n  # episodes with a finite final error
    return f"n/a ({n} episode{'' if n == 1 else 's'})"


def plots(out: Path, by_row: dict[tuple[Row, str], list[EpisodeRecord]], config: Any) -> list[str]:
    """Figures in the paper's style (Fig. 8b, 9b, 10) of the paper's servo; their file names."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    for task, name, fig_label in (
        ("x", "fig8b_error_x.png", "Fig. 8b"),
        ("y", "fig9b_error_y.png", "Fig. 9b"),
    ):
        fig, ax = plt.subplots(figsize=(6, 3.5))
        for (row, variant), recs in by_row.items():
            if row.task != task or variant != PAPER_SERVO or not recs:
                continue
            ax.plot(recs[0].errors_um, marker=".", label=f"λ={row.gain}, ξ={row.tolerance_um:g} µm")
            ax.axhline(row.tolerance_um, ls=":", lw=0.8, color=ax.lines[-1].get_color())
        ax.set_xlabel("iteration (probing moves included)")
        ax.set_ylabel(f"error along {task.upper()} (µm)")
        ax.set_title(f"Servo along {task.upper()}, seed of episode 0 ({fig_label} style)")
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / name, dpi=120)
        plt.close(fig)
    row = PAPER_ROWS[6]
    env = make_env(row, render=True, config=config)
    rec = by_row[(row, PAPER_SERVO)][0]
    env.reset(seed=rec.seed)
    frame = env.unwrapped.sim.frame(np.random.default_rng(0))
    path = np.array(rec.tip_path_px)
    fig, ax = plt.subplots(figsize=(6, 4.4))
    ax.imshow(frame, cmap="gray", extent=(0, frame.shape[1], frame.shape[0], 0))
    ax.plot(path[:, 0], path[:, 1], "-o", ms=2, color="tab:orange", label="tip path")
    ax.plot(*rec.target_px, "g+", ms=14, mew=2, label="target s*")
    ax.set_title(f"2-D servo, λ={row.gain}, ξ={row.tolerance_um:g} µm, {rec.steps} iterations")
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    fig.savefig(out / "fig10_path_xy.png", dpi=120)
    plt.close(fig)
    return ["fig8b_error_x.png", "fig9b_error_y.png", "fig10_path_xy.png"]


def run_table2(
    out_dir: str | Path = "reports/table2",
    episodes: int = 30,
    seed: int = HELD_OUT_SEED,
    servos: tuple[str, ...] | None = None,
    config: Any = None,
    progress: bool = True,
    say: Callable[[str], None] | None = None,
    env_id: str = PLANE_ID,
) -> tuple[str, dict[str, Any]]:
    """Every row × servo over ``episodes`` seeds; writes the report; returns (Markdown, summary).

    ``env_id``: a plane's Coords id (the paper's rows, ``servos`` default
    :data:`~ctr_oct_env.baselines.servos.GAIN_VARIANTS`) or a volume's (:data:`VOLUME_ROWS`,
    default ``servo3d``). ``say`` (the command line: a line on stderr) is told when the kernels
    compile (a first run).
    """
    volume = is_volume(env_id)
    fits = [VOLUME_SERVO] if volume else list(GAIN_VARIANTS)  # the servos at a row's λ
    servos = tuple(servos) if servos else ((VOLUME_SERVO,) if volume else GAIN_VARIANTS)
    unknown = [s for s in servos if s not in fits]
    if unknown:
        raise ValueError(f"servo(s) {unknown} cannot run Table II's rows (each at the row's λ) on "
                         f"{env_id}; choose from {fits}")
    if episodes < 1:
        raise ValueError(f"--episodes must be at least 1, got {episodes}")
    if say is not None:
        evaluation.compile_notice(episodes, say)  # before the first env: making one compiles
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    seeds = list(range(seed, seed + episodes))
    jobs = [(row, s) for s in servos for row in rows_of(env_id)]
    outcomes = {
        (row, s): run_row(row, s, seeds, config, env_id)
        for row, s in tqdm(jobs, desc="Table II", unit="row", disable=not progress)
    }
    results = [(row, s, evaluation.aggregate(o)) for (row, s), o in outcomes.items()]
    table = markdown(results)
    rows, traces = [], []
    for (row, _), o in outcomes.items():
        r, tr = evaluation.episode_rows(
            o, task=row.task, gain=row.gain, tolerance_um=row.tolerance_um
        )
        rows += r
        traces += tr
    evaluation.write_episodes(out, rows, traces)
    summary = {
        "meta": {"episodes": episodes, "seeds": seeds, "servos": list(servos), "env_id": env_id},
        "rows": [
            {"task": row.task, "gain": row.gain, "tolerance_um": row.tolerance_um, "servo": s,
             "paper_iterations": row.paper_iterations, "paper_error_um": row.paper_error_um,
             **evaluation.jsonable(a)}
            for row, s, a in results
        ],
    }  # fmt: skip
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=float))
    (out / "table2.md").write_text(
        f"# Table II in simulation\n\n`ctr-oct servo --table2 --episodes {episodes} "
        f"--seed {seed}{'' if env_id == PLANE_ID else ' --env ' + env_id}`\n\n{table}"
    )
    figures = []
    if PAPER_SERVO in servos and not volume:
        figures = plots(out, {k: records(o) for k, o in outcomes.items()}, config)
    return table, {"results": results, "figures": figures, "outcomes": outcomes}


def headline(results: list[tuple[Row, str, dict[str, Any]]], servo: str | None = None) -> str:
    """One sentence of counts: how many episodes of ``servo`` succeeded over all rows (None: the
    paper's servo, or ``servo3d`` on the volume's rows)."""
    if servo is None:
        servo = VOLUME_SERVO if results and results[0][0].task == "xyz" else PAPER_SERVO
    mine = [a for _, s, a in results if s == servo]
    total = sum(a["episodes"] for a in mine)
    ok = sum(round(a["success_rate"].value * a["episodes"]) for a in mine)
    lost = sum(a["tracking_losses"] for a in mine)
    failed = sum(a["failures"] for a in mine)
    settings = "the volume's rows" if servo == VOLUME_SERVO else "the paper's settings"
    return (
        f"{ok} of the {total} episodes of `{servo}` succeed with {settings} "
        f"({failed} failures, {lost} of them lost tracks)."
    )
