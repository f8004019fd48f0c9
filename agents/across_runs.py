"""Aggregates of a benchmark across training runs, with rliable (Agarwal et al., NeurIPS 2021).

Each run (one training seed of one agent on one task) is one sample. Per condition (nominal,
randomized) and agent, the run scores are matrices of shape (runs, tasks):

- **success** (% of the held-out episodes), **final error** (the run's median over episodes, µm)
  and **iterations to success** (the run's median; the episode limit, 100, if it never succeeds):
  interquartile mean and median over runs, with 95 % stratified-bootstrap intervals over runs
  (``rliable.library.get_interval_estimates``, :data:`REPS` resamples, fixed random state);
- the **performance profile of the final error**: the fraction of held-out episodes whose final
  true error is below τ, for τ in :data:`TAUS_UM` (a failed episode never counts), with
  stratified-bootstrap bands over runs;
- the **probability of improvement** P(agent > servo) of each agent over each servo, for each
  of the three scores (higher success, lower error, fewer iterations), with bootstrap intervals
  (``rliable.metrics.probability_of_improvement``).

A servo is deterministic and untrained: it is one "run" (its held-out episodes), so its
intervals over runs have zero width and P(agent > servo) is the fraction of agent runs that beat
it (ties count one half), the uncertainty being that of the agent's runs. Episode-level intervals
of each run are in its ``heldout/`` report.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ctr_oct_env.evaluation import markdown_table
from ctr_oct_env.seeds import HELD_OUT_SEED

REPS = 2000
SEED = 0
TAUS_UM = np.arange(0.0, 101.0, 2.0)
NO_SUCCESS_ITERATIONS = 100.0  # a run that never succeeded: the episode limit
SCORES = (  # key, label, unit, higher is better, scale
    ("success_rate", "success", " %", True, 100.0),
    ("final_error_median_um", "final error", " µm", False, 1.0),
    ("iterations_to_success_median", "iterations to success", "", False, 1.0),
    ("bench_s_to_success_median", "bench time to success", " s", False, 1.0),
)


def _rliable() -> tuple[Any, Any]:
    try:
        from rliable import library, metrics
    except ImportError as err:
        from ctr_oct_env.agents.distributed import install_hint

        hint = install_hint()
        raise ValueError(f"the benchmark aggregates need rliable: {hint} ({err})") from None
    return library, metrics


@contextlib.contextmanager
def _seeded(seed: int = 0) -> Iterator[None]:
    """NumPy's global generator seeded for one rliable call, then given back: rliable's
    ``StratifiedBootstrap`` draws its resamples with ``np.random.choice``, not from the
    ``random_state`` it is passed, so without this its intervals move between calls."""
    state = np.random.get_state()  # noqa: NPY002 (the legacy generator is what rliable reads)
    np.random.seed(seed)  # noqa: NPY002
    try:
        yield
    finally:
        np.random.set_state(state)  # noqa: NPY002


def _matrix(records: Sequence[dict[str, Any]], cond: str, key: str, tasks: Sequence[str]):
    """(runs, tasks) scores of one agent; seeds missing a task are dropped (rectangular)."""
    by_task = {t: {r["seed"]: r for r in records if r["task"] == t} for t in tasks}
    seeds = sorted(set.intersection(*(set(v) for v in by_task.values()))) if by_task else []
    out = np.full((len(seeds), len(tasks)), np.nan)
    for i, seed in enumerate(seeds):
        for j, task in enumerate(tasks):
            record = by_task[task][seed]
            if key == BENCH_KEY:
                value = bench_to_success_s(record["episodes"][cond])
            else:
                value = record["results"][cond][key]
            if key == "iterations_to_success_median" and not np.isfinite(value):
                value = NO_SUCCESS_ITERATIONS
            out[i, j] = value
    return out


BENCH_KEY = "bench_s_to_success_median"


def _timed(episode: dict[str, Any]) -> bool:
    """Whether an episode row carries its bench time (rows of runs made before it did not)."""
    value = episode.get("bench_s")
    return value is not None and bool(np.isfinite(value))


def scores_of(records: Sequence[dict[str, Any]]) -> tuple[tuple[Any, ...], ...]:
    """:data:`SCORES`, less bench time to success when a record's episode rows predate it (a
    raised episode's row has none and does not count)."""
    rows = [e for r in records for eps in r["episodes"].values() for e in eps
            if e.get("error") is None]  # fmt: skip
    timed = bool(rows) and all(_timed(e) for e in rows)
    return SCORES if timed else tuple(sc for sc in SCORES if sc[0] != BENCH_KEY)


def _used(agg: dict[str, Any]) -> tuple[tuple[Any, ...], ...]:
    """The scores an aggregate holds, as :data:`SCORES` rows."""
    keys = agg.get("scores") or [key for key, *_ in SCORES]
    return tuple(sc for sc in SCORES if sc[0] in keys)


def bench_to_success_s(episodes: Sequence[dict[str, Any]]) -> float:
    """A run's median bench time to success (s) from its episode rows (every run's rows carry
    each episode's ``bench_s``); a run without a success: the median over all its episodes,
    the time it spent without reaching (so that it ranks behind any run that succeeds
    faster)."""
    timed = [e for e in episodes if _timed(e)]
    times = [float(e["bench_s"]) for e in timed if e.get("success")]
    times = times or [float(e["bench_s"]) for e in timed]
    return float(np.median(times)) if times else float("nan")


def _errors(records: Sequence[dict[str, Any]], cond: str, tasks: Sequence[str]) -> np.ndarray:
    """(runs, tasks × episodes) of −final error in µm (−inf for a failed episode)."""
    rows = []
    for seed in sorted({r["seed"] for r in records}):
        mine = [r for r in records if r["seed"] == seed]
        if {r["task"] for r in mine} != set(tasks):
            continue
        row = []
        for task in tasks:
            rec = next(r for r in mine if r["task"] == task)
            for ep in rec["episodes"][cond]:
                bad = ep.get("failure") or ep.get("final_error_um") is None
                row.append(-np.inf if bad else -float(ep["final_error_um"]))
        rows.append(row)
    width = min((len(r) for r in rows), default=0)
    return np.array([r[:width] for r in rows], dtype=float)


def aggregate(records: Sequence[dict], servos: Sequence[dict], spec: Any) -> dict[str, Any]:
    """Interval estimates, profiles and probabilities of improvement for every condition."""
    library, metrics = _rliable()
    agents = [a.name for a in spec.agents]
    policies = {**{a: [r for r in records if r["agent"] == a] for a in agents}}
    policies |= {s: [{**r, "seed": 0} for r in servos if r["agent"] == s] for s in spec.servos}
    policies = {k: v for k, v in policies.items() if v}

    def iqm_median(x: np.ndarray) -> np.ndarray:
        # rliable's IQM pools every run × task score; the median pools them too (rliable's own
        # aggregate_median is the median over tasks of the mean over runs: one task, a mean)
        return np.array([metrics.aggregate_iqm(x), np.median(x)])

    used = scores_of([r for rs in policies.values() for r in rs])
    out: dict[str, Any] = {"conditions": {}, "agents": agents, "servos": list(spec.servos),
                           "scores": [key for key, *_ in used]}  # fmt: skip
    for cond in spec.conditions:
        scores, intervals, points = {}, {}, {}
        for key, *_ in used:
            mats = {p: _matrix(rs, cond, key, spec.tasks) for p, rs in policies.items()}
            mats = {p: m for p, m in mats.items() if m.size}
            with _seeded(SEED):
                pt, ci = library.get_interval_estimates(
                    mats, iqm_median, reps=REPS, random_state=np.random.RandomState(SEED)
                )
            scores[key], points[key], intervals[key] = mats, pt, ci
        errs = {p: _errors(rs, cond, spec.tasks) for p, rs in policies.items()}
        errs = {p: e for p, e in errs.items() if e.size}

        def profile(x: np.ndarray) -> np.ndarray:
            return np.array([np.mean(x > -tau) for tau in TAUS_UM])

        with _seeded(SEED):
            prof, prof_ci = library.get_interval_estimates(
                errs, profile, reps=REPS, random_state=np.random.RandomState(SEED)
            )
        improvement: dict[str, dict[str, Any]] = {}
        for key, _, _, higher, _ in used:
            sign = 1.0 if higher else -1.0
            pairs = {
                f"{a},{s}": [sign * scores[key][a], sign * scores[key][s]]
                for a in agents
                for s in spec.servos
                if a in scores[key] and s in scores[key]
            }
            if pairs:
                with _seeded(SEED):
                    pi, pci = library.get_interval_estimates(
                        pairs, metrics.probability_of_improvement, reps=REPS,
                        random_state=np.random.RandomState(SEED),
                    )  # fmt: skip
                improvement[key] = {"point": pi, "interval": pci}
        runs = {p: int(next(iter(scores.values()))[p].shape[0]) for p in scores["success_rate"]}
        out["conditions"][cond] = {
            "points": points, "intervals": intervals, "scores": scores, "runs": runs,
            "profile": prof, "profile_ci": prof_ci, "improvement": improvement,
        }  # fmt: skip
    return out


WHAT = {"success_rate": "higher success", "final_error_median_um": "lower final error",
        "iterations_to_success_median": "fewer iterations",
        "bench_s_to_success_median": "less bench time"}  # fmt: skip


def _fmt(point: float, ci: np.ndarray, scale: float, digits: int) -> str:
    return f"{scale * point:.{digits}f} [{scale * ci[0]:.{digits}f}, {scale * ci[1]:.{digits}f}]"


HEADER = (
    "policy", "runs", "success % IQM", "success % median", "final error µm IQM",
    "final error µm median", "iterations to success IQM", "iterations median",
    "bench s to success IQM", "bench s median",
)  # fmt: skip


def table(agg: dict[str, Any], cond: str) -> str:
    """Across-runs table of one condition: IQM and median with 95 % intervals over runs."""
    c = agg["conditions"][cond]
    used = _used(agg)
    rows = []
    for policy in c["runs"]:
        row = [policy, str(c["runs"][policy])]
        for key, _, _, _, scale in used:
            pt, ci = c["points"][key][policy], c["intervals"][key][policy]
            digits = {"success_rate": 0, BENCH_KEY: 2}.get(key, 1)
            row += [_fmt(pt[0], ci[:, 0], scale, digits), _fmt(pt[1], ci[:, 1], scale, digits)]
        rows.append(row)
    return markdown_table(HEADER[: 2 + 2 * len(used)], rows)


def improvement_table(agg: dict[str, Any]) -> str:
    """P(agent > servo) per condition and score, with 95 % bootstrap intervals."""
    used = _used(agg)
    header = ["condition", "agent vs servo", *(f"P({WHAT[k]})" for k, *_ in used)]
    rows = []
    for cond, c in agg["conditions"].items():
        pairs = next(iter(c["improvement"].values()), {}).get("point", {})
        for pair in pairs:
            cells = []
            for key, *_ in used:
                imp = c["improvement"].get(key)
                if imp is None or pair not in imp["point"]:
                    cells.append("–")
                    continue
                ci = np.ravel(imp["interval"][pair])
                cells.append(f"{float(imp['point'][pair]):.2f} [{ci[0]:.2f}, {ci[1]:.2f}]")
            rows.append([cond, pair.replace(",", " vs "), *cells])
    return markdown_table(header, rows) if rows else "No agent was compared with a servo.\n"




def findings(agg: dict[str, Any]) -> str:
    """Each agent against each servo, in words, from the intervals of P(agent better) alone:
    the agent is better when the whole interval is above 0.5, the servo when it is below."""
    lines = []
    for cond, c in agg["conditions"].items():
        pairs = next(iter(c["improvement"].values()), {}).get("point", {})
        for pair in pairs:
            agent, servo = pair.split(",")
            parts = []
            for key, *_ in _used(agg):
                imp = c["improvement"].get(key)
                if imp is None or pair not in imp["point"]:
                    continue
                lo, hi = (float(v) for v in np.ravel(imp["interval"][pair]))
                verdict = (f"{agent} better" if lo > 0.5 else f"{servo} better" if hi < 0.5
                           else "no difference shown")  # fmt: skip
                parts.append(f"{WHAT.get(key, key)}: {verdict} (P = "
                             f"{float(imp['point'][pair]):.2f} [{lo:.2f}, {hi:.2f}])")  # fmt: skip
            lines.append(f"- **{agent}** vs {servo}, {cond}: " + "; ".join(parts) + ".")
    return "\n".join(lines) + "\n" if lines else "No agent was compared with a servo.\n"


def run_rows(records: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per run: its config, timings and held-out figures (each condition)."""
    rows = []
    used = scores_of(records)
    for r in sorted(records, key=lambda r: (r["agent"], r["task"], r["seed"])):
        row = {k: r[k] for k in ("id", "agent", "task", "seed", "timesteps", "train_s", "eval_s")}
        for cond, res in r["results"].items():
            for key, *_ in used:
                row[f"{cond}_{key}"] = (bench_to_success_s(r["episodes"][cond])
                                        if key == BENCH_KEY else res[key])  # fmt: skip
        rows.append(row)
    return rows


def runs_table(records: Sequence[dict[str, Any]]) -> str:
    """The per-run table (Markdown)."""
    rows = run_rows(records)
    if not rows:
        return "No run finished.\n"
    conds = [k.removesuffix("_success_rate") for k in rows[0] if k.endswith("_success_rate")]
    timed = f"{conds[0]}_{BENCH_KEY}" in rows[0]
    header = ["run", "timesteps", "train s", "eval s"]
    header += [f"{c}: success %, error µm, iterations" + (", bench s" if timed else "")
               for c in conds]  # fmt: skip
    body = []
    for r in rows:
        cells = [r["id"], f"{r['timesteps']:,}", f"{r['train_s']:.0f}", f"{r['eval_s']:.0f}"]
        for c in conds:
            it = r[f"{c}_iterations_to_success_median"]
            cell = f"{100 * r[f'{c}_success_rate']:.0f}, {r[f'{c}_final_error_median_um']:.1f}, "
            cell += f"{it:.0f}" if np.isfinite(it) else "–"
            if timed:
                cell += f", {r[f'{c}_{BENCH_KEY}']:.2f}" if np.isfinite(it) else ", –"
            cells.append(cell)
        body.append(cells)
    return markdown_table(header, body)


def plots(agg: dict[str, Any], out: Path) -> list[str]:
    """Interval estimates, performance profiles and probabilities of improvement (PNG names)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = []
    conds, used = list(agg["conditions"]), _used(agg)
    fig, axes = plt.subplots(len(conds), len(used), figsize=(11 / 3 * len(used),
                             1.2 + 1.6 * len(conds)), squeeze=False)  # fmt: skip
    for i, cond in enumerate(conds):
        c = agg["conditions"][cond]
        for j, (key, label, unit, _, scale) in enumerate(used):
            ax = axes[i, j]
            policies = list(c["points"][key])
            for k, p in enumerate(policies):
                pt, ci = c["points"][key][p][0], c["intervals"][key][p][:, 0]
                ax.plot([scale * ci[0], scale * ci[1]], [k, k], lw=6, alpha=0.5)
                ax.plot(scale * pt, k, "k|", ms=12)
            ax.set_yticks(range(len(policies)), policies if j == 0 else [""] * len(policies))
            ax.set_title(f"{cond}: {label} IQM{unit and f' ({unit.strip()})'}", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "interval_estimates.png", dpi=110)
    plt.close(fig)
    names.append("interval_estimates.png")
    fig, axes = plt.subplots(1, len(conds), figsize=(5 * len(conds), 3.6), squeeze=False)
    for ax, cond in zip(axes[0], conds, strict=True):
        c = agg["conditions"][cond]
        for p, curve in c["profile"].items():
            (line,) = ax.plot(TAUS_UM, curve, label=p)
            lo, hi = c["profile_ci"][p]
            ax.fill_between(TAUS_UM, lo, hi, color=line.get_color(), alpha=0.2)
        ax.set_xlabel("final true error τ (µm)")
        ax.set_ylabel("fraction of episodes with error < τ")
        ax.set_title(f"performance profile, {cond}")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "performance_profile.png", dpi=110)
    plt.close(fig)
    names.append("performance_profile.png")
    return names


def report(agg: dict[str, Any], outcome: Any, figures: Sequence[str], command: str) -> str:
    """The benchmark's ``report.md``."""
    spec = outcome.spec
    text = f"# Benchmark `{spec.name}`\n\n`{command}`\n\n{protocol(outcome)}\n"
    for cond in agg["conditions"]:
        text += f"\n## Across runs, {cond}\n\n{table(agg, cond)}"
    text += f"\n## Probability of improvement over the servos\n\n{improvement_table(agg)}"
    text += f"\n## Runs\n\n{runs_table(outcome.records)}"
    if outcome.failed:
        rows = [[f["id"], str(f["attempts"]), f["error"]] for f in outcome.failed]
        text += "\n## Failed runs\n\n" + markdown_table(("run", "attempts", "error"), rows)
    for fig in figures:
        text += f"\n![{fig}]({fig})\n"
    return text


def protocol(outcome: Any) -> str:
    """The benchmark's protocol and cost, in words."""
    spec = outcome.spec
    agents = ", ".join(f"{a.name} ({a.algo.upper()}, `{a.env}`"
                       + (f", trained on `{a.env_config}`" if a.env_config else "") + ")"
                       for a in spec.agents)  # fmt: skip
    steps = sorted({r["timesteps"] for r in outcome.records})
    train = sum(r["train_s"] for r in outcome.records)
    text = (
        f"Agents: {agents}; training seeds {', '.join(map(str, spec.seeds))}; task(s) "
        f"{', '.join(spec.tasks)}; {len(outcome.records)} runs finished"
        f" ({', '.join(f'{s:,}' for s in steps)} timesteps), {len(outcome.failed)} failed. "
        f"Each run's best model on {spec.episodes} held-out episodes per condition"
        + (f" of `{spec.eval_config}`" if spec.eval_config else "") + " (seeds "
        f"{HELD_OUT_SEED}–{HELD_OUT_SEED + spec.episodes - 1}"
        + (f", ξ = {spec.tolerance_um:g} µm, the ξ the agents trained at"
           + "".join(f"; {a} trained over a range of ξ and is told this one"
                     for a in _tolerance_agents(spec))
           if spec.tolerance_um is not None else "")
        + f"); servos {', '.join(spec.servos)} on the same "
        f"episodes. Wall-clock {outcome.wall_clock_s:.0f} s for the runs this call made "
        f"({len(outcome.skipped)} found finished), training {train:.0f} s summed over runs; "
        f"{outcome.cpus_per_run} CPUs per run.\n\n"
        "IQM: interquartile mean over runs; brackets: 95 % stratified-bootstrap intervals over "
        f"runs (rliable, {REPS} resamples). Per run: success = % of its held-out episodes, final "
        "error = its median true final error, iterations = its median iterations to success, "
        "bench time = its median time on the instrument (stage motion, image acquisitions) to "
        "success. "
        "A servo is one deterministic run.\n"
    )
    return text


def _tolerance_agents(spec: Any) -> list[str]:
    """The agents of ``spec`` whose training draws ξ per episode (``task.tolerance_range_um``)."""
    from ctr_oct_env.agents.config import load_config

    out = []
    for a in spec.agents:
        config = load_config(a.algo, a.env, a.config).env_kwargs.get("config")
        task = config.get("task") if isinstance(config, dict) else None
        if isinstance(task, dict) and task.get("tolerance_range_um") is not None:
            out.append(a.name)
    return out


def jsonable(agg: dict[str, Any]) -> dict[str, Any]:
    """``agg`` with arrays as lists (for ``benchmark.json``)."""

    def conv(x: Any) -> Any:
        if isinstance(x, dict):
            return {k: conv(v) for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return [conv(v) for v in x]
        if isinstance(x, np.ndarray):
            return np.where(np.isfinite(x), x, np.nan).tolist()
        return float(x) if isinstance(x, np.floating) else x

    return conv(agg)
