"""What ``ctr-oct calibrate`` writes: the calibrated EnvConfig preset, its randomization preset
and the report, from a fit (:func:`~ctr_oct_env.calibration.fit.fit_log`)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from ctr_oct_env.calibration.fit import CalibrationResult

__all__ = ["CALIBRATED", "RANDOMIZED", "REPORT", "write_outputs"]

CALIBRATED = "calibrated.yaml"  # EnvConfig: the calibrated robot, probe and stages
RANDOMIZED = "calibrated_randomized.yaml"  # the same with randomization ranges from the fit
REPORT = "calibration.json"  # the numbers of the report


def write_outputs(result: CalibrationResult, prior_env: Any, out_dir: str | Path,
                  source: str = "") -> dict[str, Path]:
    """Write the presets and the report under ``out_dir``; returns their paths by kind.

    ``prior_env`` is the EnvConfig the fit started from (its task, action scaling and imaging
    are kept; its sim's robot, probe and stages are replaced by the fit's).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    calibrated = prior_env.replace(sim=result.sim_config)
    randomized = calibrated.replace(randomization=result.randomization(prior_env.randomization))
    head = (f"# ctr-oct calibrate{(' ' + source) if source else ''}: EnvConfig preset "
            "(gym.make(id, config=PATH)); see docs/calibration.md\n")
    paths = {"calibrated": out / CALIBRATED, "randomized": out / RANDOMIZED,
             "report": out / REPORT}  # fmt: skip
    paths["calibrated"].write_text(head + calibrated.to_yaml())
    paths["randomized"].write_text(
        head + "# randomization ranges: ±3σ of the fit; parameters the log cannot identify keep "
        "the prior's range\n" + randomized.to_yaml()
    )
    params = []
    for j, p in enumerate(result.params):
        s = result.sigma[j]
        params.append({"name": p.name, "what": p.what, "unit_si": _si(p.unit),
                       "prior": p.prior, "fitted": float(result.theta[j]),
                       "sigma": None if not math.isfinite(s) else float(s),
                       "held": p.name in result.held})  # fmt: skip
    report = {
        "source": source,
        "rows_fitted": int(result.fit_rows.sum()),
        "rows_held_out": int(result.test_rows.sum()),
        "inlier_fraction": result.inlier_fraction,
        "rms_um": {k: (v if math.isfinite(v) else None) for k, v in result.rms_um.items()},
        "fit_s": result.fit_s,
        "evaluations": result.nfev,
        "compliant_solves": result.solves,
        "parameters": params,
        "not_identifiable": result.held,
    }
    paths["report"].write_text(json.dumps(report, indent=2, allow_nan=False) + "\n")
    return paths


def _si(unit: str) -> str:
    return {"mm": "m", "µm": "m", "mrad": "rad", "°": "rad"}.get(unit, unit)
