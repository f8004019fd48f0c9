"""Simulated calibration logs: a robot the fit does not know, run through the Simulator.

:func:`perturbed_config` makes the "unknown bench": precurvatures and transmission lengths
perturbed beyond the env's domain randomization (:mod:`ctr_oct_env.randomization`: κ ±5 %,
transmissions ±50 mm), home offsets (linear and rotary), a shifted and tilted probe and more
stage play. :func:`simulate_log` drives it with a seeded random walk of the paper's two task
joints (α3, ρ2 = ρ3 = ρ; on n tubes the innermost angle and pair) and records what a bench
would: the commanded and the stages' joints, the NCC tracker's tip and lost flag, plus the true
tip (simulated logs only). Lost frames and outliers can be injected on top of the tracker's own.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

from ctr_oct_env.calibration.log import CalibrationLog
from ctr_oct_env.joints import paper_joint_set
from ctr_oct_env.kinematics import KinematicsError
from ctr_oct_env.oct import ProbePose
from ctr_oct_env.simulator import SimConfig, Simulator, default_probe

__all__ = ["PER_TUBE", "perturbed_config", "simulate_log"]

# The unknown bench's per-tube changes for up to four tubes (outermost first); a robot of n tubes
# takes the first n (three: the published bench of ``ctr-oct bench calibration``).
PER_TUBE = {
    "curvature_rel": (0.08, -0.07, 0.09, -0.06),
    "transmission_m": (0.0, 0.07, -0.08, 0.06),
    "home_offset_m": (0.2e-3, -0.15e-3, 0.1e-3, -0.1e-3),
    "home_angle_rad": (0.02, -0.03, 0.04, -0.02),
}


def perturbed_config(
    nominal: SimConfig,
    curvature_rel: tuple[float, ...] | None = None,
    transmission_m: tuple[float, ...] | None = None,
    home_offset_m: tuple[float, ...] | None = None,
    home_angle_rad: tuple[float, ...] | None = None,
    probe_shift_m: tuple[float, float, float] = (120e-6, -150e-6, 60e-6),
    probe_tilt_rad: tuple[float, float, float] = (0.02, -0.015, 0.025),
    backlash_m: float = 30e-6,
    hysteresis_rad: float = math.radians(0.15),
) -> SimConfig:
    """The unknown bench: ``nominal`` with each tube's κ × (1 + ``curvature_rel[i]``), its
    straight transmission + ``transmission_m[i]`` (m; a tube without one keeps none), its home
    tip + ``home_offset_m[i]`` (m), its home angle + ``home_angle_rad[i]`` (rad), the probe
    (``nominal.probe`` or the default one on this robot's home tip) shifted by ``probe_shift_m``
    (base frame, m) and tilted by the rotation vector ``probe_tilt_rad`` (base frame, rad), the
    linear stages' backlash ``backlash_m`` (m) and the rotary stages' hysteresis
    ``hysteresis_rad`` (rad). A per-tube change left None is :data:`PER_TUBE`'s for this
    robot's tube count.

    The defaults lie beyond the domain randomization's ranges (κ ±5 %, ±50 mm, probe ±30 µm and
    ±0.01 rad, backlash 10 µm ± 50 %: ``RandomizationConfig``; it does not turn the tubes in
    their collets at all).
    """
    robot = nominal.robot
    n = robot.n_tubes

    def per_tube(name: str, given: tuple[float, ...] | None) -> tuple[float, ...]:
        values = PER_TUBE[name][:n] if given is None else tuple(given)
        if len(values) != n:
            raise ValueError(f"{name} has {len(values)} values for a {n}-tube robot")
        return values

    curvature_rel = per_tube("curvature_rel", curvature_rel)
    transmission_m = per_tube("transmission_m", transmission_m)
    home_offset_m = per_tube("home_offset_m", home_offset_m)
    home_angle_rad = per_tube("home_angle_rad", home_angle_rad)
    tubes = []
    for i, tube in enumerate(robot.tubes):
        straight = tube.straight_length_m
        if straight > 0:
            straight = max(straight + transmission_m[i], 0.0)
        tubes.append(tube.replace(curvature_per_m=tube.curvature_per_m * (1 + curvature_rel[i]),
                                  straight_length_m=straight))  # fmt: skip
    home = tuple(float(h + d) for h, d in zip(robot.home_tip_s_m, home_offset_m, strict=True))
    angles = tuple(float(a + d) for a, d in zip(robot.alpha_home_rad, home_angle_rad, strict=True))
    sim = nominal.replace(robot=robot.replace(tubes=tuple(tubes), home_tip_s_m=home,
                                              home_angle_rad=angles))  # fmt: skip
    probe = sim.probe or default_probe(sim)
    rot = Rotation.from_rotvec(np.asarray(probe_tilt_rad, dtype=float)).as_matrix() @ probe.matrix
    origin = probe.origin + np.asarray(probe_shift_m, dtype=float)
    probe = ProbePose(origin_m=tuple(float(v) for v in origin),
                      rotation=tuple(tuple(float(v) for v in r) for r in rot))  # fmt: skip
    act = sim.actuators.replace(linear_backlash_m=backlash_m, rotary_hysteresis_rad=hysteresis_rad)
    return sim.replace(probe=probe, actuators=act)


def simulate_log(
    config: SimConfig,
    n_iterations: int = 400,
    seed: int = 0,
    alpha3_range_rad: float = 0.3,
    rho_range_m: float = 1.0e-3,
    step_alpha3_rad: float = 0.04,
    step_rho_m: float = 80e-6,
    lost_fraction: float = 0.0,
    outlier_fraction: float = 0.0,
    outlier_px: float = 40.0,
) -> CalibrationLog:
    """A log of ``n_iterations`` control iterations on the bench ``config``.

    The commands are a seeded random walk of (α3, ρ) within ±``alpha3_range_rad`` (rad) and
    ±``rho_range_m`` (m) of home: each axis keeps its direction with probability 0.8 per step
    (so the walk sweeps and reverses, which shows the stages' play), steps of 30-100 % of
    ``step_alpha3_rad`` / ``step_rho_m`` (the defaults keep the tip inside the tracker's search
    margin, docs/tracking.md). Row 0 is the start (home). On top of the tracker's own lost
    flags, a ``lost_fraction`` of the rows is flagged lost (the tip then stays at the last good
    estimate, as the tracker reports it) and an ``outlier_fraction`` is displaced by up to
    ``outlier_px`` px in x and y without being flagged (a false match).
    """
    if n_iterations < 2:
        raise ValueError(f"n_iterations must be at least 2, got {n_iterations}")
    rng = np.random.default_rng(seed)
    sim = Simulator(config)
    robot = sim.robot
    task = paper_joint_set(robot)
    lo_a, hi_a = -alpha3_range_rad, alpha3_range_rad
    lo_r, hi_r = max(-rho_range_m, robot.task_rho_limits_m()[0]), min(
        rho_range_m, robot.task_rho_limits_m()[1])  # fmt: skip
    n = n_iterations
    q_cmd, q_act = np.zeros((n, 2 * robot.n_tubes)), np.zeros((n, 2 * robot.n_tubes))
    tip, truth = np.zeros((n, 2)), np.zeros((n, 2))
    lost, score = np.zeros(n, dtype=bool), np.zeros(n)
    m = sim.reset(robot.q_home, rng)
    a3, rho = 0.0, 0.0
    direction = rng.choice([-1.0, 1.0], size=2)
    for i in range(n):
        if i > 0:
            flip = rng.random(2) > 0.8
            direction = np.where(flip, -direction, direction)
            step = rng.uniform(0.3, 1.0, size=2) * (step_alpha3_rad, step_rho_m) * direction
            na, nr = a3 + step[0], rho + step[1]
            if not lo_a <= na <= hi_a:
                direction[0] = -direction[0]
                na = a3 - step[0]
            if not lo_r <= nr <= hi_r:
                direction[1] = -direction[1]
                nr = rho - step[1]
            try:
                m = sim.move(task.q([na, nr]), rng)
                a3, rho = na, nr
            except KinematicsError:  # a command the robot cannot reach: stay (hold)
                m = sim.move(task.q([a3, rho]), rng)
        q_cmd[i], q_act[i] = m.q_commanded, m.q
        tip[i], truth[i] = m.tracked_px, m.tip_px[:2]
        lost[i], score[i] = m.track.lost, m.track.score
    u = rng.random(n)
    injected_lost = (u < lost_fraction) & (np.arange(n) > 0)
    for i in np.flatnonzero(injected_lost):
        tip[i] = tip[i - 1]
    lost |= injected_lost
    outlier = (u >= lost_fraction) & (u < lost_fraction + outlier_fraction) & ~lost
    tip[outlier] += rng.uniform(-outlier_px, outlier_px, size=(int(outlier.sum()), 2))
    frame_s = 1.0 / 25.0  # the B-scan rate, 25 frames/s (docs/tracking.md, the device's)
    meta = {"simulated": f"seed {seed}, {int(injected_lost.sum())} lost and "
                         f"{int(outlier.sum())} outlier rows injected"}  # fmt: skip
    return CalibrationLog(q_cmd, tip, lost, config.imaging.pixel_size_um, q_act,
                          np.arange(n) * frame_s, score, truth, meta=meta)  # fmt: skip
