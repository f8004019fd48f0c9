"""``ctr-oct bench servo3d``: the paper's Table II protocol in 3-D, for the generalised servo.

The rows of ``ctr-oct servo --table2 --env CTROCT3D-Coords-v1`` (one protocol, one episode loop:
:mod:`ctr_oct_env.baselines.table2`) with intervals and bench time: (λ, ξ), each on the same
held-out starts and targets of ``CTROCT3D-Coords-v1`` (the env's tolerance set to the row's ξ,
so the stop rule and the success test agree):

- λ = 0.1, ξ = 30 µm: the paper's gain at the default tolerance;
- λ = 0.3 and 0.6, ξ = 30 µm: larger gains, fewer iterations, larger stage moves (the bench
  time grows with the moves, not only with the iterations);
- λ = 0.3, ξ = 100 µm and ξ = 10 µm: the paper's coarse tolerance and its best accuracy.

Success: ended "reached" with the true 3-D error within ξ. Iterations count every step of
successful episodes, the probing moves included; bench time is the episode's stage motion and
acquisitions on the instrument (``info["episode_bench_s"]``). Brackets: 95 % bootstrap.
"""

from __future__ import annotations

import numpy as np

from ctr_oct_env.baselines.table2 import VOLUME_ID, VOLUME_ROWS, VOLUME_SERVO, Row
from ctr_oct_env.baselines.table2 import run_row as table2_row
from ctr_oct_env.evaluation import EpisodeRecord
from ctr_oct_env.seeds import HELD_OUT_SEED
from ctr_oct_env.stats import estimate


def run_row(row: Row, episodes: int, seed0: int = HELD_OUT_SEED) -> list[EpisodeRecord | None]:
    """Episodes of the servo on one of Table II's volume rows
    (:func:`ctr_oct_env.baselines.table2.run_row`, the one episode loop); one record each
    (None: the episode raised, counted as a failure)."""
    seeds = list(range(seed0, seed0 + episodes))
    return [o.record for o in table2_row(row, VOLUME_SERVO, seeds, env_id=VOLUME_ID)]


def _summary(records: list[EpisodeRecord | None]) -> dict[str, object]:
    ok = [r for r in records if r is not None and r.success]
    return {
        "success": estimate([100.0 * (r is not None and r.success) for r in records], np.mean),
        "iterations": estimate([r.steps for r in ok], np.median),
        "bench_s": estimate([r.bench_s for r in ok], np.median),
        "final_um": estimate([np.nan if r is None else r.final_error_um for r in records],
                             np.median),
        "failures": sum(r is None or r.failure for r in records),
        "n": len(records),
    }


def measure(quick: bool = False) -> dict[str, object]:
    episodes = 6 if quick else 50
    return {"episodes": episodes,
            "rows": {f"{r.gain}/{r.tolerance_um:g}": _summary(run_row(r, episodes))
                     for r in VOLUME_ROWS}}


HEADER = ("λ", "ξ µm", "success %", "iterations to success (median)", "bench time to success s",
          "final error µm (median)", "failures")  # fmt: skip


def _rows(fig: dict) -> list[list[str]]:
    rows = []
    for name, v in fig["rows"].items():
        g, x = name.split("/")
        rows.append([g, x, v["success"].fmt(0), v["iterations"].fmt(1), v["bench_s"].fmt(2),
                     v["final_um"].fmt(1), str(v["failures"])])
    return rows


def describe(fig: dict) -> str:
    from ctr_oct_env.evaluation import markdown_table

    return markdown_table(HEADER, _rows(fig))


def publish(fig: dict) -> dict[str, str]:
    from ctr_oct_env.evaluation import markdown_table

    text = (f"{fig['episodes']} held-out episodes per row (seeds from {HELD_OUT_SEED}, the same "
            "starts and targets in every row), nominal simulator, default joint set and C-scan."
            "\n\n" + markdown_table(HEADER, _rows(fig)))
    return {"servo3d_table": text}
