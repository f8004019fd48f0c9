"""``ctr-oct bench calibration``: ``ctr-oct calibrate`` on simulated logs of unknown robots.

Three logs of the paper's two task joints (α3, ρ2 = ρ3 = ρ, a seeded random walk,
:func:`~ctr_oct_env.calibration.simulate_log`), each fitted on its first rows from the default
config as the prior and checked on the rows the fit did not see (held out), against the
tracked tip and against the true one:

- ``perturbed``: :func:`~ctr_oct_env.calibration.perturbed_config`'s robot (every κ, both
  transmissions and every home offset changed beyond the env's randomization, a shifted and
  tilted probe, 3× the stages' play);
- ``lost_outliers``: the same robot, 10 % of the rows flagged lost and 5 % false matches;
- ``identifiable``: a robot changed only where a 2-joint log can see it (κ3, transmission 3,
  home tip 3, the in-plane probe shift and rotation, backlash, hysteresis), whose fitted values
  are compared with the true ones.

The fit's time is wall-clock on this machine (one process).
"""

from __future__ import annotations

import math

import numpy as np

from ctr_oct_env.calibration import (
    CalibrationLog,
    TipModel,
    fit_log,
    perturbed_config,
    simulate_log,
)
from ctr_oct_env.simulator import SimConfig

__all__ = ["describe", "measure", "publish"]

IDENTIFIABLE_TRUTH = {"kappa3": 1.08, "transmission3": 0.07, "home_tip3": 0.2e-3,
                      "probe_dy": 120e-6, "probe_rz": 0.01, "backlash": 30e-6,
                      "hysteresis": math.radians(0.15)}  # fmt: skip
# display: (scale, unit) of each compared parameter's error
_SHOW = {"kappa3": (1.0, "1/m"), "transmission3": (1e3, "mm"), "home_tip3": (1e6, "µm"),
         "probe_dy": (1e6, "µm"), "probe_rz": (1e3, "mrad"), "backlash": (1e6, "µm"),
         "hysteresis": (1e3 * 180 / math.pi, "m°")}  # fmt: skip


def _identifiable_truth(prior: SimConfig) -> tuple[SimConfig, np.ndarray, list[str]]:
    pitch = prior.imaging.pixel_size_um
    home = CalibrationLog(np.zeros((1, 6)), np.zeros((1, 2)), np.zeros(1, bool), pitch)
    model = TipModel(prior, home)
    names = [p.name for p in model.params]
    true = model.theta0.copy()
    for k, v in IDENTIFIABLE_TRUTH.items():
        j = names.index(k)
        if k == "kappa3":
            true[j] *= v
        elif k in ("transmission3", "home_tip3"):
            true[j] += v
        else:
            true[j] = v
    # the operator puts the B-scan plane through the home tip (a shift along its normal)
    true[names.index("probe_dz")] = model.probe(true).to_bscan(model.tips_base(true))[0, 2]
    return model.sim_config(true), true, names


def _case(g: dict[str, float], key: str, log: CalibrationLog, prior: SimConfig, n_fit: int,
          true: np.ndarray | None = None, names: list[str] | None = None) -> None:
    res = fit_log(log, prior, n_fit=n_fit)
    pitch = np.asarray(log.pixel_size_um)
    pred = TipModel(prior, log).predict_px(res.theta)
    rows = res.test_rows
    err = (pred[rows] - log.true_tip_px[rows]) * pitch
    g[f"{key}_rows_fitted"] = float(res.fit_rows.sum())
    g[f"{key}_rows_held_out"] = float(rows.sum())
    g[f"{key}_fit_s"] = res.fit_s
    g[f"{key}_held_out_before_um"] = res.rms_um["test_before"]
    g[f"{key}_held_out_after_um"] = res.rms_um["test_after"]
    g[f"{key}_held_out_after_inliers_um"] = res.rms_um["test_after_inliers"]
    g[f"{key}_held_out_vs_true_um"] = float(np.sqrt(np.mean(np.sum(err**2, axis=1))))
    g[f"{key}_held"] = float(len(res.held))
    if true is not None and names is not None:
        for k in IDENTIFIABLE_TRUTH:
            j = names.index(k)
            g[f"{key}_{k}_error"] = float(res.theta[j] - true[j])
            g[f"{key}_{k}_sigma"] = float(res.sigma[j])


def measure(quick: bool = False) -> dict[str, float]:
    """Fit the three logs (``quick``: 200 iterations, 150 fitted; else 400, 300 fitted)."""
    prior = SimConfig()
    n, n_fit = (200, 150) if quick else (400, 300)
    g: dict[str, float] = {"iterations": float(n), "fitted_iterations": float(n_fit)}
    truth = perturbed_config(prior)
    _case(g, "perturbed", simulate_log(truth, n, seed=1), prior, n_fit)
    _case(g, "lost_outliers", simulate_log(truth, n, seed=2, lost_fraction=0.1,
                                           outlier_fraction=0.05), prior, n_fit)  # fmt: skip
    sim, true, names = _identifiable_truth(prior)
    _case(g, "identifiable", simulate_log(sim, n, seed=5), prior, n_fit, true, names)
    return g


def _rows(g: dict[str, float]) -> list[list[str]]:
    out = []
    for key, what in (("perturbed", "perturbed robot, probe and stages"),
                      ("lost_outliers", "the same, 10 % lost, 5 % outliers"),
                      ("identifiable", "perturbed where a 2-joint log sees")):  # fmt: skip
        out.append([what, f"{g[f'{key}_rows_fitted']:.0f} / {g[f'{key}_rows_held_out']:.0f}",
                    f"{g[f'{key}_held_out_before_um']:.0f}",
                    f"{g[f'{key}_held_out_after_um']:.1f}",
                    f"{g[f'{key}_held_out_after_inliers_um']:.1f}",
                    f"{g[f'{key}_held_out_vs_true_um']:.1f}", f"{g[f'{key}_held']:.0f}",
                    f"{g[f'{key}_fit_s']:.1f}"])  # fmt: skip
    return out


def _param_rows(g: dict[str, float]) -> list[list[str]]:
    out = []
    for k in IDENTIFIABLE_TRUTH:
        scale, unit = _SHOW[k]
        e, s = g[f"identifiable_{k}_error"], g[f"identifiable_{k}_sigma"]
        out.append([k, f"{e * scale:+.3g} {unit}", f"{s * scale:.3g} {unit}",
                    f"{e / s:+.1f}" if s > 0 else "-"])  # fmt: skip
    return out


_HEAD = ("log", "rows fitted / held out", "held-out RMS, prior (µm)", "calibrated (µm)",
         "calibrated, inliers (µm)", "calibrated vs true tip (µm)", "parameters held",
         "fit (s)")  # fmt: skip


def describe(g: dict[str, float]) -> str:
    from ctr_oct_env.evaluation import markdown_table

    return (markdown_table(_HEAD, _rows(g)) + "\n\n"
            + markdown_table(("parameter", "fitted − true", "σ", "error / σ"),
                             _param_rows(g)))  # fmt: skip


def publish(g: dict[str, float]) -> dict[str, str]:
    """docs/calibration.md's blocks: the fits (``calibration_fits``) and the parameters of the
    identifiable robot (``calibration_parameters``)."""
    from ctr_oct_env.evaluation import markdown_table

    return {
        "calibration_fits": markdown_table(_HEAD, _rows(g)),
        "calibration_parameters": markdown_table(
            ("parameter", "fitted − true", "σ", "error / σ"), _param_rows(g)),
    }
