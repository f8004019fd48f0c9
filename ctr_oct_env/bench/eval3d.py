"""``ctr-oct bench eval3d``: the 3-D servo and the shipped 3-D agents on the same held-out
episodes, nominal and randomized, with bench time to target (agents/evaluate3d.py)."""

from __future__ import annotations

from ctr_oct_env.agents.evaluate3d import HEADER, evaluate3d, table
from ctr_oct_env.seeds import HELD_OUT_SEED


def measure(quick: bool = False) -> dict[str, object]:
    return evaluate3d(episodes=10 if quick else 100)


def describe(fig: dict) -> str:
    from ctr_oct_env.evaluation import markdown_table

    return "\n\n".join(f"{c}:\n" + markdown_table(HEADER, table(s))
                       for c, s in fig["summary"].items())  # fmt: skip


def publish(fig: dict) -> dict[str, str]:
    from ctr_oct_env.evaluation import markdown_table

    head = (f"{fig['episodes']} held-out episodes of the 3-D task per policy and condition, "
            "each policy on the id it observes (`CTROCT3D-Coords-v1`, the pixel agent "
            f"`CTROCT3D-Image-v1`; seeds from {HELD_OUT_SEED}, the same starts and targets for "
            "every policy), "
            "ξ = the default tolerance. Success: reached on the tracked error and the true "
            "3-D error within ξ. Bench time: stage motion and C-scan acquisitions on the "
            "instrument. Brackets: 95 % bootstrap intervals.\n\n")
    return {f"eval3d_{c}": (head if c == "nominal" else "") + markdown_table(HEADER, table(s))
            for c, s in fig["summary"].items()}
