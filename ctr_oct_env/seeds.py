"""The project's seed ranges, one definition for every command (the rule: docs/agents.md).

- **training**: a run with seed s steps its n envs from seeds s ... s + n - 1, s < 50,000;
- **checkpoint selection** (the EvalCallback of ``ctr-oct train``): 50,000 + s;
- **tuning** (``ctr-oct sweep``, the tuned servos' studies): 500,000, 500,001, ...;
- **held-out test** (``ctr-oct evaluate``, ``ctr-oct claim``, ``ctr-oct benchmark``, the
  published tables): 1,000,000, 1,000,001, ... .

The ranges are disjoint for any run the commands accept, so a published figure is never
measured on an episode that was trained, tuned or selected on.
"""

from __future__ import annotations

EVAL_CALLBACK_SEED_OFFSET = 50_000  # checkpoint selection: this + the training seed
TUNING_SEED = 500_000
HELD_OUT_SEED = 1_000_000
