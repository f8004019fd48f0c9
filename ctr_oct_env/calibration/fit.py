"""Fit the simulator to a calibration log: robot, probe pose and stages, by robust least squares.

The model of one log row is the simulator's robot half and the probe, without imaging: the
commanded joints go through the stage model (:class:`~ctr_oct_env.actuators.Actuators`, the
prior's stages with the fitted backlash and hysteresis, the random repeatability scatter off),
the compliant kinematics solve the scene, and the fiber end is projected into the B-scan by
the fitted probe pose (px, as :meth:`OCTImager.tip_pixel`). Residuals are predicted − tracked
tip, in µm (x and y), over the rows not flagged lost.

The parameters (:func:`parameters`) are each a prior value (the prior config's) and a prior
standard deviation σ; the optimiser works on z = (θ − prior) / σ. ``scipy.optimize.
least_squares`` (trust region reflective, bounds) with a robust loss (``soft_l1`` by default)
downweights outliers. Identifiability: from the Jacobian of the residuals w.r.t. z, the
posterior standard deviation of each parameter with the data and its prior combined, relative
to its prior σ; a parameter above ``IDENTIFIABLE_RATIO`` is one the log cannot see (it hardly
narrows it), is held at its prior and reported, and the test is repeated on the rest (greedy,
worst first) at the prior and again at the optimum. The uncertainties reported are the data's
alone: cov = s² (JᵀJ)⁻¹ at the optimum over the inlier rows, s² their residual variance
inflated for the residuals' correlation along the log (:func:`_correlation_factor`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from pydantic import ValidationError
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from ctr_oct_env.actuators import Actuators
from ctr_oct_env.calibration.log import CalibrationLog
from ctr_oct_env.kinematics import JointLimitError, KinematicsError, make_kinematics
from ctr_oct_env.oct import ProbePose, scene_from_nodes
from ctr_oct_env.randomization import RandomizationConfig
from ctr_oct_env.simulator import SimConfig, default_probe

__all__ = [
    "IDENTIFIABLE_RATIO",
    "CalibrationResult",
    "Parameter",
    "TipModel",
    "fit_log",
    "parameters",
]

# A parameter is identifiable when the log shrinks its prior σ to at most this fraction
# (a choice of this module: "the data at least halve what we knew").
IDENTIFIABLE_RATIO = 0.5
# Assumed tip measurement noise for the identifiability test at the prior, µm: the tracker's
# RMS error is 0.1-0.2 px (≈ 1-2 µm, docs/tracking.md), plus the stages' scatter; 3 µm rounds up.
PRIOR_NOISE_UM = 3.0
# Residual of a row the model cannot solve (joint limit, snapping) at a trial point, µm: large
# against any tip error in the 3 × 3.5 mm field, so the optimiser steps back.
FAILED_ROW_UM = 3000.0
# Out-of-plane distance of a tip the tracker follows, µm (1σ): the env keeps starts and targets
# within 40 µm of the plane (TaskConfig.max_out_of_plane_m) and the tracker's score test fails
# from about 47 µm (docs/tracking.md); ±40 µm is taken as ±2σ.
VISIBLE_UM = 20.0
# Finite-difference step of the Jacobian, in prior σ (the compliant solve converges to 1e-9 /m,
# so a 1e-3 σ step is far above its noise).
FD_STEP_SIGMA = 1e-3
# Randomization ranges from the fit: ± this many posterior σ (a uniform draw over ±3σ covers
# 99.7 % of a normal posterior; the module's choice).
RANGE_SIGMAS = 3.0


@dataclass(frozen=True)
class Parameter:
    """One fitted quantity: its prior value and σ (SI units), bounds and how it is shown."""

    name: str
    prior: float
    sigma: float
    lower: float = -math.inf
    upper: float = math.inf
    unit: str = ""  # display unit
    scale: float = 1.0  # display value = SI value × scale
    group: str = "robot"  # robot, probe or stages
    what: str = ""


def parameters(prior: SimConfig) -> list[Parameter]:
    """The fitted parameters of ``prior`` (its values are the priors).

    Robot: each tube's precurvature κ_i (σ 10 %: twice the randomization's ±5 %), each
    non-zero straight transmission (σ 50 mm: Table I's ±50 mm), one Poisson ratio ν for all
    tubes (it sets the torsional/bending stiffness ratio GJ/EI = 1/(1 + ν) of a tube; σ 0.05, an
    assumption around NiTi's 0.33), each tube's home tip arc length (the home configuration's
    offset of its linear stage; σ 0.5 mm, an assumption for a homing reference), each tube's
    home angle (the angle of its precurvature plane at its rotary stage's zero, the rotary
    offset; σ 0.03 rad ≈ 1.7°, an assumption for a tube clamped in its collet by eye). Probe: the
    origin's shift along the prior's B-scan axes x̂, ŷ, ẑ (σ 200 µm, an assumption for an
    operator's alignment) and a rotation vector in the B-scan frame (σ 0.03 rad ≈ 1.7°, an
    assumption). Stages: linear backlash (σ 20 µm) and rotary hysteresis (σ 0.1°), assumptions
    around the stage model's 10 µm and 0.05° (docs/stages.md).
    """
    robot = prior.robot
    out: list[Parameter] = []
    for i, tube in enumerate(robot.tubes):
        out.append(Parameter(f"kappa{i + 1}", tube.curvature_per_m, 0.10 * tube.curvature_per_m,
                             0.0, unit="1/m", what=f"tube {i + 1} precurvature"))  # fmt: skip
    for i, tube in enumerate(robot.tubes):
        if tube.straight_length_m > 0:
            out.append(Parameter(f"transmission{i + 1}", tube.straight_length_m, 0.05, 0.0,
                                 unit="mm", scale=1e3,
                                 what=f"tube {i + 1} straight transmission length"))  # fmt: skip
    nus = {t.poisson_ratio for t in robot.tubes}
    out.append(Parameter("poisson", float(np.mean(list(nus))), 0.05, 0.01, 0.49,
                         what="Poisson ratio ν of every tube: GJ/EI = 1/(1 + ν)"))  # fmt: skip
    for i, s in enumerate(robot.home_tip_s_m):
        out.append(Parameter(f"home_tip{i + 1}", s, 0.5e-3, unit="mm", scale=1e3,
                             what=f"tube {i + 1} tip arc length at home"))  # fmt: skip
    for i, a in enumerate(robot.alpha_home_rad):
        out.append(Parameter(f"home_angle{i + 1}", float(a), 0.03, unit="mrad", scale=1e3,
                             what=f"tube {i + 1} precurvature angle at its stage's zero"))
    for ax in "xyz":
        out.append(Parameter(f"probe_d{ax}", 0.0, 200e-6, unit="µm", scale=1e6, group="probe",
                             what=f"probe origin shift along the B-scan {ax}̂"))  # fmt: skip
    for ax in "xyz":
        out.append(Parameter(f"probe_r{ax}", 0.0, 0.03, -0.5, 0.5, unit="mrad", scale=1e3,
                             group="probe", what=f"probe rotation about the B-scan {ax}̂"))
    act = prior.actuators
    out.append(Parameter("backlash", act.linear_backlash_m if act.backlash else 0.0, 20e-6, 0.0,
                         unit="µm", scale=1e6, group="stages",
                         what="linear stages' backlash"))  # fmt: skip
    out.append(Parameter("hysteresis", act.rotary_hysteresis_rad if act.hysteresis else 0.0,
                         math.radians(0.1), 0.0, unit="°", scale=180.0 / math.pi,
                         group="stages", what="rotary stages' friction hysteresis"))  # fmt: skip
    return out


class TipModel:
    """The predicted tip (px) of every row of ``log`` for a parameter vector (SI, see
    :func:`parameters`); rows the robot cannot reach there are NaN."""

    def __init__(self, prior: SimConfig, log: CalibrationLog) -> None:
        self.prior = prior
        self.log = log
        self.params = parameters(prior)
        self.index = {p.name: j for j, p in enumerate(self.params)}
        self.theta0 = np.array([p.prior for p in self.params])
        self.probe0 = prior.probe or default_probe(prior)
        self._robot_cols = [j for j, p in enumerate(self.params) if p.group != "probe"]
        self._cache_key: tuple[float, ...] | None = None
        self._cache_tips = np.zeros((0, 3))
        self.solves = 0

    # -- configs of a parameter vector --
    def sim_config(self, theta: np.ndarray) -> SimConfig:
        """The SimConfig of ``theta``: robot, explicit probe and stages (raises ValidationError
        for a robot outside its own checks)."""
        v = {p.name: float(theta[j]) for j, p in enumerate(self.params)}
        robot = self.prior.robot
        tubes = []
        for i, tube in enumerate(robot.tubes):
            ch = {"curvature_per_m": v[f"kappa{i + 1}"], "poisson_ratio": v["poisson"]}
            if f"transmission{i + 1}" in v:
                ch["straight_length_m"] = v[f"transmission{i + 1}"]
            tubes.append(tube.replace(**ch))
        home = tuple(v[f"home_tip{i + 1}"] for i in range(robot.n_tubes))
        angles = tuple(v[f"home_angle{i + 1}"] for i in range(robot.n_tubes))
        robot = robot.replace(tubes=tuple(tubes), home_tip_s_m=home, home_angle_rad=angles)
        act = self.prior.actuators.replace(linear_backlash_m=v["backlash"], backlash=True,
                                           rotary_hysteresis_rad=v["hysteresis"],
                                           hysteresis=True)  # fmt: skip
        return self.prior.replace(robot=robot, actuators=act, probe=self.probe(theta))

    def probe(self, theta: np.ndarray) -> ProbePose:
        """The probe pose of ``theta``: the prior's, shifted and turned in its own frame."""
        r0, o0 = self.probe0.matrix, self.probe0.origin
        d = np.array([theta[self.index[f"probe_d{a}"]] for a in "xyz"])
        rv = np.array([theta[self.index[f"probe_r{a}"]] for a in "xyz"])
        rot = r0 @ Rotation.from_rotvec(rv).as_matrix()
        origin = o0 + r0 @ d
        return ProbePose(origin_m=tuple(float(x) for x in origin),
                         rotation=tuple(tuple(float(x) for x in row) for row in rot))  # fmt: skip

    # -- the robot half: stages and kinematics → fiber end in the base frame --
    def tips_base(self, theta: np.ndarray) -> np.ndarray:
        """Fiber end (N, 3) m in the base frame at each row (NaN where unsolvable); cached on
        the robot and stage parameters (the probe's change nothing here)."""
        key = tuple(float(theta[j]) for j in self._robot_cols)
        if key == self._cache_key:
            return self._cache_tips
        n = len(self.log)
        tips = np.full((n, 3), np.nan)
        try:
            sim = self.sim_config(theta).replace(probe=None)
        except ValidationError:
            self._cache_key, self._cache_tips = key, tips
            return tips
        kin = make_kinematics(sim.kinematics, sim.robot)
        act = Actuators(sim.actuators.replace(repeatability=False), sim.robot)
        q_cmd = self.log.q_commanded
        try:
            act.reset(q_cmd[0])
        except JointLimitError:
            self._cache_key, self._cache_tips = key, tips
            return tips
        fiber = sim.fiber
        for i in range(n):
            try:
                if i > 0:
                    act.command(q_cmd[i])
                pos, tangent, radius = kin.scene_nodes(act.q_actual)
                self.solves += 1
            except (KinematicsError, JointLimitError):
                kin.reset()
                continue
            tips[i] = scene_from_nodes(pos, tangent, radius, fiber).fiber_tip_m
        self._cache_key, self._cache_tips = key, tips
        return tips

    def project(self, theta: np.ndarray, tips_m: np.ndarray) -> np.ndarray:
        """Base-frame points (N, 3) → image (N, 2) px through the probe of ``theta``."""
        probe = self.probe(theta)
        b = probe.to_bscan(tips_m)
        px_x_m, px_y_m = self.prior.imaging.pixel_size_m
        width = self.prior.imaging.shape[1]
        return np.stack([b[:, 0] / px_x_m + 0.5 * (width - 1), b[:, 1] / px_y_m], axis=1)

    def predict_px(self, theta: np.ndarray) -> np.ndarray:
        """Predicted tip (N, 2) px at every row of the log."""
        return self.project(theta, self.tips_base(theta))


@dataclass
class CalibrationResult:
    """What a fit found (SI values; see :meth:`report` for the printed summary)."""

    params: list[Parameter]
    theta: np.ndarray  # fitted values (held ones at their prior)
    sigma: np.ndarray  # posterior σ from the data (NaN for held ones)
    held: dict[str, str]  # parameter → why the log cannot identify it
    fit_rows: np.ndarray  # the rows fitted (bool, N)
    test_rows: np.ndarray  # usable rows after the fitted ones (held-out, bool, N)
    rms_um: dict[str, float]  # before/after on the fitted and held-out rows
    inlier_fraction: float
    fit_s: float
    nfev: int
    solves: int
    model: TipModel = field(repr=False)
    correlation: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 0)))

    @property
    def values(self) -> dict[str, float]:
        return {p.name: float(v) for p, v in zip(self.params, self.theta, strict=True)}

    @property
    def sim_config(self) -> SimConfig:
        """The calibrated SimConfig (explicit probe pose)."""
        return self.model.sim_config(self.theta)

    def report(self) -> str:
        """The printed summary: RMS before/after, each parameter ± σ, the held ones, times."""
        r = self.rms_um
        n_fit, n_test = int(self.fit_rows.sum()), int(self.test_rows.sum())
        lines = [
            f"fitted {n_fit} rows ({self.inlier_fraction:.0%} inliers), "
            f"{n_test} held-out rows; {self.fit_s:.1f} s, {self.nfev} evaluations, "
            f"{self.solves} compliant solves",
            f"tip RMS, fitted rows:   prior {r['fit_before']:8.1f} µm → calibrated "
            f"{r['fit_after']:6.1f} µm (inliers {r['fit_after_inliers']:.1f} µm)",
        ]
        if n_test:
            lines.append(f"tip RMS, held-out rows: prior {r['test_before']:8.1f} µm → calibrated "
                         f"{r['test_after']:6.1f} µm (inliers {r['test_after_inliers']:.1f} µm)")
        lines.append(f"{'parameter':<14} {'prior':>12} {'fitted':>12} {'±σ':>10}  unit")
        for j, p in enumerate(self.params):
            s = p.scale
            sig = "held" if p.name in self.held else f"{self.sigma[j] * s:10.4g}"
            lines.append(f"{p.name:<14} {p.prior * s:12.6g} {self.theta[j] * s:12.6g} "
                         f"{sig:>10}  {p.unit}")
        if r["fit_after"] > r["fit_before"]:
            lines.append("WARNING: the fit did not reduce the residuals: check that the log's "
                         "joints and tip belong together and that the prior is near the bench")
        if self.held:
            lines.append("not identifiable from this log (held at the prior unless said):")
            lines += [f"  {name}: {why}" for name, why in self.held.items()]
        return "\n".join(lines)

    def randomization(self, base: RandomizationConfig | None = None) -> RandomizationConfig:
        """Domain randomization around the calibrated values, ranges ±3σ of the fit; a group
        with a held parameter keeps at least the base range (the prior's guess)."""
        base = base or RandomizationConfig()
        v, sig = self.values, dict(zip([p.name for p in self.params], self.sigma, strict=True))

        def rng_of(names: list[str], default: float, rel: bool = False) -> float:
            out = 0.0
            for n in names:
                if n in self.held or not math.isfinite(sig[n]):
                    return max(out, default)
                w = RANGE_SIGMAS * sig[n] / (abs(v[n]) if rel else 1.0)
                out = max(out, w)
            return out

        kap = [p.name for p in self.params if p.name.startswith("kappa")]
        trans = [p.name for p in self.params if p.name.startswith("transmission")]
        return base.replace(
            enabled=True,
            curvature_rel=min(rng_of(kap, base.curvature_rel, rel=True), 0.5),
            transmission_m=rng_of(trans, base.transmission_m) if trans else base.transmission_m,
            probe_shift_m=rng_of(["probe_dx", "probe_dy", "probe_dz"], base.probe_shift_m),
            probe_tilt_rad=rng_of(["probe_rx", "probe_ry", "probe_rz"], base.probe_tilt_rad),
            backlash_rel=min(rng_of(["backlash"], base.backlash_rel, rel=True), 0.9),
            friction_rel=min(rng_of(["hysteresis"], base.friction_rel, rel=True), 0.9),
        )


def _rms(a: np.ndarray) -> float:
    a = a[np.all(np.isfinite(a), axis=-1)] if a.ndim > 1 else a[np.isfinite(a)]
    return float(np.sqrt(np.mean(np.sum(a**2, axis=-1)))) if a.size else math.nan


def _posterior_ratio(jz: np.ndarray, noise_um: float) -> np.ndarray:
    """Posterior σ / prior σ of each column, data (noise ``noise_um``) and unit prior combined."""
    h = jz.T @ jz / noise_um**2 + np.eye(jz.shape[1])
    return np.sqrt(np.clip(np.diag(np.linalg.inv(h)), 0.0, None))


def _select(jz: np.ndarray, names: list[str], free: list[int], noise_um: float,
            held: dict[str, str], when: str) -> list[int]:
    """Hold, worst first, the free columns whose posterior ratio exceeds the threshold."""
    free = list(free)
    while free:
        ratio = _posterior_ratio(jz[:, free], noise_um)
        k = int(np.argmax(ratio))
        if ratio[k] <= IDENTIFIABLE_RATIO:
            break
        j = free.pop(k)
        col = jz[:, j]
        norm = float(np.linalg.norm(col))
        why = f"the log narrows its prior σ only to {ratio[k]:.2f} of it ({when})"
        if norm / math.sqrt(max(jz.shape[0], 1)) < 0.1 * noise_um:
            why += "; it hardly moves the tip in the B-scan"
        elif free:
            others = jz[:, free]
            cos = np.abs(others.T @ col) / (np.linalg.norm(others, axis=0) * norm + 1e-300)
            m = int(np.argmax(cos))
            why += f"; its effect resembles that of {names[free[m]]} (|cos| {cos[m]:.2f})"
        held[names[j]] = why
    return free


def fit_log(
    log: CalibrationLog,
    prior: SimConfig,
    n_fit: int | None = None,
    loss: str = "soft_l1",
    f_scale_um: float = 5.0,
    max_nfev: int = 60,
    say: Callable[[str], None] | None = None,
) -> CalibrationResult:
    """Fit ``prior``'s robot, probe and stages to the first ``n_fit`` rows of ``log``.

    ``n_fit`` None fits every row; otherwise the usable rows after it are the held-out test.
    ``loss`` and ``f_scale_um`` (µm, the residual size where the robust loss starts to bend)
    go to ``scipy.optimize.least_squares``. Raises ValueError for a log with too few usable
    rows to fit the parameters, or a log of another number of tubes than the prior's robot.
    """
    t0 = time.perf_counter()
    if log.n_tubes != prior.robot.n_tubes:
        raise ValueError(f"{log.source}: a log of a {log.n_tubes}-tube robot, the prior's robot "
                         f"has {prior.robot.n_tubes} tubes: calibrate with a prior of that "
                         "robot (--config, sim.robot)")  # fmt: skip
    n = len(log)
    n_fit = n if n_fit is None else min(int(n_fit), n)
    usable = log.usable
    fit_rows = usable & (np.arange(n) < n_fit)
    test_rows = usable & (np.arange(n) >= n_fit)
    model = TipModel(prior, log.head(n_fit) if n_fit < n else log)
    params, names = model.params, [p.name for p in model.params]
    sig = np.array([p.sigma for p in params])
    lo = np.array([(p.lower - p.prior) / p.sigma for p in params])
    hi = np.array([(p.upper - p.prior) / p.sigma for p in params])
    m_fit = fit_rows[:n_fit]
    n_rows = int(m_fit.sum())
    if n_rows < len(params):
        raise ValueError(f"{log.source}: {n_rows} usable rows (not lost, finite tip) in the "
                         f"fitted part; a fit of {len(params)} parameters needs at least "
                         f"{len(params)}")
    pitch = np.asarray(log.pixel_size_um)
    meas = log.tip_px[:n_fit][m_fit]

    def theta_of(z_free: np.ndarray, free: list[int]) -> np.ndarray:
        z = np.zeros(len(params))
        z[free] = z_free
        return model.theta0 + sig * z

    def resid(theta: np.ndarray) -> np.ndarray:
        pred = model.predict_px(theta)[m_fit]
        r = ((pred - meas) * pitch).ravel()
        return np.where(np.isfinite(r), r, FAILED_ROW_UM)

    def jac_z(theta: np.ndarray, cols: list[int], r0: np.ndarray) -> np.ndarray:
        out = np.empty((r0.size, len(cols)))
        for k, j in enumerate(cols):
            h = FD_STEP_SIGMA
            if theta[j] + h * sig[j] > params[j].upper:
                h = -h
            t = theta.copy()
            t[j] += h * sig[j]
            out[:, k] = (resid(t) - r0) / h
        return out

    held: dict[str, str] = {}
    all_cols = list(range(len(params)))
    r_prior = resid(model.theta0)
    j_prior = jac_z(model.theta0, all_cols, r_prior)
    free = _select(j_prior, names, all_cols, PRIOR_NOISE_UM, held, "at the prior")
    if say:
        say(f"fitting {len(free)} of {len(params)} parameters on {n_rows} rows "
            f"({len(held)} held at the prior)")
    nfev = 0
    z = np.zeros(len(params))
    for _round in range(2):
        def fun(zf: np.ndarray, free: list[int] = free) -> np.ndarray:
            return resid(theta_of(zf, free))

        def jac(zf: np.ndarray, free: list[int] = free) -> np.ndarray:
            th = theta_of(zf, free)
            return jac_z(th, free, resid(th))

        sol = least_squares(fun, z[free], jac=jac, bounds=(lo[free], hi[free]), loss=loss,
                            f_scale=f_scale_um, max_nfev=max_nfev, x_scale=1.0)  # fmt: skip
        nfev += int(sol.nfev)
        z = np.zeros(len(params))
        z[free] = sol.x
        theta = theta_of(sol.x, free)
        r_opt = resid(theta)
        noise = _robust_sigma(r_opt)
        j_opt = jac_z(theta, all_cols, r_opt)
        inl = _inlier_rows(r_opt, noise)
        jz_in = j_opt[np.repeat(inl, 2)]
        before = set(held)
        free = _select(jz_in, names, free, max(noise, 0.5), held, "at the optimum")
        if set(held) == before:
            break
        if say:
            say(f"refitting without {sorted(set(held) - before)} (not identifiable at the "
                "optimum)")
        z[[j for j in all_cols if j not in free]] = 0.0
    theta = theta_of(z[free], free)
    inl_rows = _inlier_rows(resid(theta), _robust_sigma(resid(theta)))
    theta = _visible_plane(model, theta, m_fit, held,
                           lambda t: resid(t).reshape(-1, 2)[inl_rows].ravel(),
                           _robust_sigma(resid(theta)))  # fmt: skip
    r_opt = resid(theta)
    noise = _robust_sigma(r_opt)
    inl = _inlier_rows(r_opt, noise)
    j_opt = jac_z(theta, free, r_opt)[np.repeat(inl, 2)]
    r_in = r_opt[np.repeat(inl, 2)]
    dof = max(r_in.size - len(free), 1)
    s2 = float(r_in @ r_in) / dof * _correlation_factor(r_opt.reshape(-1, 2)[inl])
    cov_z = s2 * np.linalg.pinv(j_opt.T @ j_opt)
    sigma = np.full(len(params), np.nan)
    sigma[free] = np.sqrt(np.clip(np.diag(cov_z), 0, None)) * sig[free]
    d = np.sqrt(np.clip(np.diag(cov_z), 1e-300, None))
    corr = cov_z / np.outer(d, d)
    # residuals before/after on every row (the held-out rows need the whole log)
    full = TipModel(prior, log)
    err_prior = (full.predict_px(full.theta0) - log.tip_px) * pitch
    err_fit = (full.predict_px(theta) - log.tip_px) * pitch
    def inlier_rms(err: np.ndarray) -> float:
        return _rms(err[_inlier_rows(err.ravel(), noise)])

    rms = {
        "fit_before": _rms(err_prior[fit_rows]),
        "fit_after": _rms(err_fit[fit_rows]),
        "fit_after_inliers": inlier_rms(err_fit[fit_rows]),
        "test_before": _rms(err_prior[test_rows]),
        "test_after": _rms(err_fit[test_rows]),
        "test_after_inliers": inlier_rms(err_fit[test_rows]),
    }
    return CalibrationResult(params, theta, sigma, held, fit_rows, test_rows, rms,
                             float(inl.mean()), time.perf_counter() - t0, nfev,
                             model.solves + full.solves, model, corr)  # fmt: skip


def _visible_plane(model: TipModel, theta: np.ndarray, rows: np.ndarray, held: dict[str, str],
                   inplane_um: Callable[[np.ndarray], np.ndarray], noise_um: float
                   ) -> np.ndarray:
    """Set the held out-of-plane probe parameters (shift along ẑ, tilts about x̂ and ŷ) from
    the tips' visibility: the tracker saw the tip on the fitted rows, so the plane passes
    within about ``VISIBLE_UM`` of each. A small least-squares problem in those three alone:
    the out-of-plane distances / ``VISIBLE_UM``, the in-plane residuals / the fit's noise (a
    tilt changes them to second order) and each parameter's prior (value and σ), all in units
    of their σ. The image alone gives none of the three; this keeps the calibrated env's starts
    in the plane (``TaskConfig.max_out_of_plane_m``)."""
    vis = [model.index[n] for n in ("probe_dz", "probe_rx", "probe_ry") if n in held]
    if not vis:
        return theta
    tips = model.tips_base(theta)[rows]
    ok = np.all(np.isfinite(tips), axis=1)
    tips = tips[ok]
    if tips.shape[0] < len(vis):
        return theta
    sig = np.array([model.params[j].sigma for j in vis])
    prior = model.theta0[vis]
    noise = max(noise_um, 0.5)

    def stacked(x: np.ndarray) -> np.ndarray:
        t = theta.copy()
        t[vis] = x
        oop = model.probe(t).to_bscan(tips)[:, 2] * 1e6 / VISIBLE_UM
        return np.concatenate([oop, inplane_um(t) / noise, (x - prior) / sig])

    lo = np.array([model.params[j].lower for j in vis])
    hi = np.array([model.params[j].upper for j in vis])
    sol = least_squares(stacked, np.clip(theta[vis], lo, hi), x_scale=sig, bounds=(lo, hi))
    out = theta.copy()
    out[vis] = sol.x
    t = theta.copy()
    t[vis] = sol.x
    rms = float(np.sqrt(np.mean((model.probe(t).to_bscan(tips)[:, 2] * 1e6) ** 2)))
    for j in vis:
        name = model.params[j].name
        held[name] += (f"; set instead from the tips' visibility (RMS out of plane "
                       f"{rms:.1f} µm): the tracker saw them in the plane")
    return out


def _correlation_factor(r: np.ndarray) -> float:
    """Variance inflation (1 + ρ) / (1 − ρ) for residuals (N, 2) correlated along the log, ρ
    their lag-1 autocorrelation (mean of x and y, clipped to 0-0.9): an AR(1) series of N rows
    carries the information of N (1 − ρ) / (1 + ρ) independent ones. The tracker's sub-pixel
    error changes slowly with the tip's position, so neighbouring rows share it."""
    if r.shape[0] < 3:
        return 1.0
    rho = []
    for col in r.T:
        c = col - col.mean()
        den = float(c @ c)
        if den > 0:
            rho.append(float(c[1:] @ c[:-1]) / den)
    a = float(np.clip(np.mean(rho), 0.0, 0.9)) if rho else 0.0
    return (1.0 + a) / (1.0 - a)


def _robust_sigma(r: np.ndarray) -> float:
    """σ of the residuals from their median absolute deviation (1.4826 × MAD: normal data)."""
    return float(1.4826 * np.median(np.abs(r - np.median(r))))


def _inlier_rows(r: np.ndarray, noise_um: float) -> np.ndarray:
    """Rows (N,) whose x and y residuals are both within 4σ (σ robust; 4σ: a normal row is an
    outlier once in ~16 000)."""
    rr = np.asarray(r).reshape(-1, 2)
    lim = 4.0 * max(noise_um, 0.5)
    return np.all(np.abs(rr) <= lim, axis=1)
