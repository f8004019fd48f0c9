"""The project's seed ranges, one definition for every command.

The rule (docs/agents.md, "Seeds"): **tune** on tuning seeds, **decide** on validation seeds
(which checkpoint, which model ships, when training stops, thresholds), and **publish** figures
measured on test seeds, once, after the decision, whatever they say.

- training: a run with seed s steps its n envs from seeds s ... s + n - 1, s < 50,000;
- checkpoint selection (the EvalCallback of ``ctr-oct train``): 50,000 + s;
- tuning (``ctr-oct sweep``, the tuned servos' studies): 500,000, 500,001, ...;
- test (``ctr-oct evaluate``, ``ctr-oct claim``, ``ctr-oct benchmark``, the published tables):
  1,000,000, 1,000,001, ... (the "held-out" seeds);
- validation (``ctr-oct evaluate --split validation``: every decision before publishing):
  2,000,000, 2,000,001, ... .

The ranges are disjoint for any run the commands accept.
"""

from __future__ import annotations

EVAL_CALLBACK_SEED_OFFSET = 50_000  # checkpoint selection: this + the training seed
TUNING_SEED = 500_000
HELD_OUT_SEED = 1_000_000  # the test split
VALIDATION_SEED = 2_000_000
SPLITS: dict[str, int] = {"tuning": TUNING_SEED, "validation": VALIDATION_SEED,
                          "test": HELD_OUT_SEED}  # fmt: skip


def split_seeds(split: str, episodes: int) -> list[int]:
    """The first ``episodes`` seeds of ``split`` (tuning, validation or test)."""
    if split not in SPLITS:
        raise ValueError(f"unknown seed split {split!r}; choose from {', '.join(SPLITS)}")
    return list(range(SPLITS[split], SPLITS[split] + episodes))
