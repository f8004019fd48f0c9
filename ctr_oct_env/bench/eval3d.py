"""``ctr-oct bench eval3d``: the volume's servos and the shipped volume agents on the same
held-out episodes, nominal and randomized, with bench time to success: ``ctr-oct evaluate``'s
one protocol (:func:`ctr_oct_env.agents.evaluate.evaluate`) on ``CTROCT3D-Coords-v1``."""

from __future__ import annotations

import tempfile

from ctr_oct_env.seeds import HELD_OUT_SEED

ENV_ID = "CTROCT3D-Coords-v1"


def measure(quick: bool = False) -> dict[str, object]:
    from ctr_oct_env.agents.evaluate import evaluate, table
    from ctr_oct_env.evaluation import jsonable

    episodes = 10 if quick else 100
    with tempfile.TemporaryDirectory() as tmp:
        _, result = evaluate(env_id=ENV_ID, episodes=episodes, out=tmp, plots=False,
                             progress=False)  # fmt: skip
    summary = result["summary"]
    return {
        "episodes": episodes,
        "tables": {c: table(s) for c, s in summary.items()},
        "summary": {c: {n: jsonable(a) for n, a in s.items()} for c, s in summary.items()},
    }


def describe(fig: dict) -> str:
    return "\n\n".join(f"{c}:\n{t}" for c, t in fig["tables"].items())


def publish(fig: dict) -> dict[str, str]:
    head = (f"{fig['episodes']} held-out episodes of the 3-D task per policy and condition, "
            "each policy on the id it observes at the simulator of `CTROCT3D-Coords-v1` (the "
            f"id column; seeds from {HELD_OUT_SEED}, the same starts and targets for "
            "every policy), ξ = the default tolerance, by `ctr-oct evaluate`'s protocol. "
            "Success: reached on the tracked error and the true 3-D error within ξ. Bench s: "
            "stage motion and C-scan acquisitions on the instrument. Brackets: 95 % bootstrap "
            "intervals.\n\n")
    return {f"eval3d_{c}": (head if c == "nominal" else "") + t for c, t in fig["tables"].items()}
