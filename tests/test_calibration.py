"""Issue 25: `ctr-oct calibrate` fits the simulator to a bench log.

Logs are simulated from a robot the fit does not know (calibration.perturbed_config: κ +8 %,
−7 %, +9 %, transmissions +70 / −80 mm, home offsets, a shifted and tilted probe, 3× the
backlash and hysteresis), fitted on their first rows and checked on the rows the fit did not
see. Tolerances: held-out tip RMS ≤ 20 µm (the issue's target) from ≤ 300 iterations; the
uncalibrated simulator ≥ 100 µm; backlash within 3 µm, hysteresis within 0.05°; parameters
of a robot perturbed only where a 2-joint log can see within a stated absolute bound and 6σ.
"""

from __future__ import annotations

import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import ctr_oct_env  # noqa: F401  (registers the envs)
from ctr_oct_env import cli
from ctr_oct_env.calibration import (
    CalibrationLog,
    LogError,
    TipModel,
    fit_log,
    perturbed_config,
    read_log,
    simulate_log,
    write_bench_log,
)
from ctr_oct_env.calibration.outputs import write_outputs
from ctr_oct_env.envs import EnvConfig
from ctr_oct_env.simulator import SimConfig

PRIOR = SimConfig()
PITCH = PRIOR.imaging.pixel_size_um
N_FIT = 300


def _rms_um(a_px: np.ndarray, b_px: np.ndarray) -> float:
    d = (a_px - b_px) * np.asarray(PITCH)
    return float(np.sqrt(np.mean(np.sum(d**2, axis=1))))


@pytest.fixture(scope="module")
def truth() -> SimConfig:
    return perturbed_config(PRIOR)


@pytest.fixture(scope="module")
def clean(truth: SimConfig):
    log = simulate_log(truth, 400, seed=1)
    return log, fit_log(log, PRIOR, n_fit=N_FIT)


def test_fit_back_a_perturbed_robot_within_20_um_on_held_out_iterations(clean) -> None:
    log, res = clean
    assert int(res.fit_rows.sum()) <= N_FIT and res.test_rows.sum() >= 80
    assert res.rms_um["test_before"] > 100.0  # the uncalibrated simulator: hundreds of µm
    assert res.rms_um["test_after"] <= 20.0
    # against the true tip too (tracker error included in the above)
    pred = TipModel(PRIOR, log).project(res.theta, TipModel(PRIOR, log).tips_base(res.theta))
    assert _rms_um(pred[res.test_rows], log.true_tip_px[res.test_rows]) <= 20.0
    v = res.values
    assert abs(v["backlash"] - 30e-6) <= 3e-6
    assert abs(v["hysteresis"] - math.radians(0.15)) <= math.radians(0.05)
    # what a 2-joint log cannot see is reported and held (the out-of-plane shift is invisible)
    assert "probe_dz" in res.held and "kappa1" in res.held
    for name in res.held:
        j = [p.name for p in res.params].index(name)
        assert math.isnan(res.sigma[j])
    assert res.fit_s > 0 and "not identifiable" in res.report()


def test_parameters_the_log_can_see_are_fitted_back() -> None:
    """A robot perturbed only in the parameters a 2-joint log identifies (κ3, transmission 3,
    home tip 3, the in-plane probe shift and rotation, the stages' play)."""
    dummy = CalibrationLog(np.zeros((2, 6)), np.zeros((2, 2)), np.zeros(2, bool), PITCH)
    model = TipModel(PRIOR, dummy)
    names = [p.name for p in model.params]
    true = model.theta0.copy()
    changes = {"kappa3": 9.76 * 1.08, "transmission3": 0.47, "home_tip3": 0.0502,
               "probe_dy": 120e-6, "probe_rz": 0.01, "backlash": 30e-6,
               "hysteresis": math.radians(0.15)}  # fmt: skip
    for k, val in changes.items():
        true[names.index(k)] = val
    # the operator puts the B-scan plane through the tip: shift it along its normal onto the
    # home tip (an out-of-plane shift, which the image cannot see and the fit does not compare)
    home = CalibrationLog(np.zeros((1, 6)), np.zeros((1, 2)), np.zeros(1, bool), PITCH)
    at_home = TipModel(PRIOR, home)
    tip = at_home.tips_base(true)
    true[names.index("probe_dz")] = at_home.probe(true).to_bscan(tip)[0, 2]
    log = simulate_log(model.sim_config(true), 260, seed=5)
    assert log.lost.sum() <= 5
    res = fit_log(log, PRIOR, n_fit=200)
    bounds = {"kappa3": 0.3, "transmission3": 0.03, "home_tip3": 20e-6, "probe_dy": 5e-6,
              "probe_rz": 1e-3, "backlash": 3e-6, "hysteresis": math.radians(0.03)}  # fmt: skip
    for k, bound in bounds.items():
        j = names.index(k)
        assert k not in res.held, res.held
        err = abs(res.theta[j] - true[j])
        assert err <= bound, (k, res.theta[j], true[j])
        # σ of white residuals; the tracker's bias along the path makes it optimistic
        assert res.sigma[j] > 0 and err <= 6 * res.sigma[j] + 1e-3 * bound, (k, err, res.sigma)
    assert res.rms_um["test_after"] <= 20.0


def test_lost_frames_and_outliers_still_fit(truth: SimConfig) -> None:
    log = simulate_log(truth, 330, seed=2, lost_fraction=0.1, outlier_fraction=0.05)
    assert log.lost.sum() >= 20
    res = fit_log(log, PRIOR, n_fit=250)
    assert res.inlier_fraction < 0.99  # the outliers were seen as such
    assert res.rms_um["test_after_inliers"] <= 20.0
    model = TipModel(PRIOR, log)
    pred = model.predict_px(res.theta)
    assert _rms_um(pred[res.test_rows], log.true_tip_px[res.test_rows]) <= 20.0
    assert abs(res.values["backlash"] - 30e-6) <= 3e-6


def test_written_presets_load_through_gym_make(clean, tmp_path: Path) -> None:
    log, res = clean
    paths = write_outputs(res, EnvConfig(), tmp_path, source="test")
    env = gym.make("CTROCT-Coords-v0", config=str(paths["calibrated"]))
    env.reset(seed=0)
    sim = env.unwrapped.config.sim
    v = res.values
    assert sim.robot.tubes[2].curvature_per_m == pytest.approx(v["kappa3"])
    assert sim.robot.tubes[2].straight_length_m == pytest.approx(v["transmission3"])
    assert sim.robot.home_tip_s_m[2] == pytest.approx(v["home_tip3"])
    assert sim.actuators.linear_backlash_m == pytest.approx(v["backlash"])
    assert sim.actuators.rotary_hysteresis_rad == pytest.approx(v["hysteresis"])
    # the loaded simulator predicts the log's tips as the fit did
    model = TipModel(sim, log)
    np.testing.assert_allclose(model.predict_px(model.theta0),
                               TipModel(PRIOR, log).predict_px(res.theta), atol=1e-6)
    env.close()
    rnd = gym.make("CTROCT-Coords-v0", config=str(paths["randomized"]))
    rnd.reset(seed=0)
    r = rnd.unwrapped.config.randomization
    assert r.enabled
    j = [p.name for p in res.params].index("backlash")
    assert r.backlash_rel == pytest.approx(3 * res.sigma[j] / v["backlash"])
    rnd.close()


def test_bench_log_round_trip_and_plain_csv(clean, tmp_path: Path) -> None:
    log, _ = clean
    path = write_bench_log(tmp_path / "bench.csv", log.head(30))
    back = read_log(path, PITCH)
    np.testing.assert_allclose(back.q_commanded, log.q_commanded[:30])
    np.testing.assert_allclose(back.tip_px, log.tip_px[:30])
    np.testing.assert_array_equal(back.lost, log.lost[:30])
    np.testing.assert_allclose(back.true_tip_px, log.true_tip_px[:30])
    assert "format 1" in back.meta["format"]
    # plain CSV: the two task joints and the tip in µm
    um = log.tip_um[:30]
    lines = ["alpha3_rad,rho_m,x_um,y_um"]
    lines += [",".join(repr(float(v)) for v in (q[4], q[5], x, y))
              for q, (x, y) in zip(log.q_commanded[:30], um, strict=True)]
    (tmp_path / "plain.csv").write_text("\n".join(lines) + "\n")
    plain = read_log(tmp_path / "plain.csv", PITCH)
    np.testing.assert_allclose(plain.tip_px, log.tip_px[:30])
    np.testing.assert_allclose(plain.q_commanded[:, 3], log.q_commanded[:30, 5])
    assert not plain.lost.any()


def test_bridge_iteration_log_is_read(tmp_path: Path) -> None:
    text = ("iteration,frame,tracked_x_px,tracked_y_px,score,lost,alpha3_rad,rho_m\n"
            "0,1,250.0,122.0,0.9,False,0.01,0.0001\n"
            "1,2,255.0,124.0,0.9,False,0.02,0.0002\n"
            "2,3,260.0,126.0,0.9,True,,\n")  # fmt: skip
    (tmp_path / "bridge.csv").write_text(text)
    log = read_log(tmp_path / "bridge.csv", PITCH)
    assert len(log) == 2  # row 0's joints (the start) are not in the log
    np.testing.assert_allclose(log.q_commanded[:, 4], [0.01, 0.02])
    np.testing.assert_allclose(log.tip_px[0], [255.0, 124.0])
    assert log.lost.tolist() == [False, True]


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("alpha3_rad,x_um,y_um\n0.1,1,2\n", "rho_m"),
        ("alpha3_rad,rho_m,x_um,y_um\n0.1,abc,1,2\n", "'abc'"),
        ("alpha3_rad,rho_m,x_um,y_um\n", "empty log"),
        ("", "empty log"),
        ("alpha3_rad,rho_m,x_um\n0.1,0,1\n", "y_um"),
        ("alpha3_rad,rho_m,x_um,y_um,lost\n0.1,0,1,2,maybe\n", "'maybe'"),
    ],
)
def test_bad_logs_give_a_clear_error(tmp_path: Path, text: str, needle: str) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(LogError, match=needle.replace("(", r"\(")) as err:
        read_log(path, PITCH)
    assert str(path) in str(err.value)


def test_cli_reports_a_bad_log_in_one_line(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    path = tmp_path / "bad.csv"
    path.write_text("alpha3_rad,rho_m,x_um,y_um\n0.1,nan?,1,2\n")
    assert cli.main(["calibrate", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "ctr-oct calibrate: error:" in err and "'nan?'" in err and "row 1" in err
    assert cli.main(["calibrate"]) == 2
    assert "--simulate" in capsys.readouterr().err


def test_too_few_rows_to_fit(tmp_path: Path) -> None:
    log = CalibrationLog(np.zeros((5, 6)), np.full((5, 2), 100.0), np.zeros(5, bool), PITCH)
    with pytest.raises(ValueError, match="5 usable rows"):
        fit_log(log, PRIOR)


def test_bridge_records_become_a_bench_log(tmp_path: Path) -> None:
    from ctr_oct_env.bridge.episode import IterationRecord
    from ctr_oct_env.calibration import from_bridge_records

    recs = [IterationRecord(i, i + 1, 40_000 * i, 0, 1.0, 250.0 + i, 122.0, 0.9, i == 2, 50.0,
                            None, alpha3_rad=0.01 * i if i < 3 else None,
                            rho_m=1e-5 * i if i < 3 else None) for i in range(4)]  # fmt: skip
    log = from_bridge_records(recs, PITCH)
    assert len(log) == 3
    np.testing.assert_allclose(log.q_commanded[:, 4], [0.0, 0.01, 0.02])
    np.testing.assert_allclose(log.q_commanded[:, 3], log.q_commanded[:, 5])
    np.testing.assert_allclose(log.t_s, [0.0, 0.04, 0.08])
    back = read_log(write_bench_log(tmp_path / "b.csv", log), PITCH)
    assert back.lost.tolist() == [False, True, False]
    np.testing.assert_allclose(back.tip_px[:, 0], [251.0, 252.0, 253.0])


def test_cli_simulates_fits_and_writes_the_presets(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture) -> None:
    import json

    log = tmp_path / "sim.csv"
    assert cli.main(["calibrate", "--simulate", str(log), "--iterations", "60"]) == 0
    assert read_log(log, PITCH).true_tip_px is not None
    out = tmp_path / "out"
    assert cli.main(["calibrate", str(log), "--out", str(out), "--fit-rows", "50"]) == 0
    text = capsys.readouterr().out
    assert "tip RMS, held-out rows" in text and "not identifiable" in text and " s, " in text
    report = json.loads((out / "calibration.json").read_text())
    assert report["rows_fitted"] == 50 and report["fit_s"] > 0
    assert {"probe_dz"} <= set(report["not_identifiable"])
    assert EnvConfig.from_yaml(out / "calibrated.yaml").sim.probe is not None
    assert EnvConfig.from_yaml(out / "calibrated_randomized.yaml").randomization.enabled


@pytest.mark.slow
def test_a_plain_least_squares_fit_is_misled_by_the_outliers(truth: SimConfig) -> None:
    log = simulate_log(truth, 330, seed=2, lost_fraction=0.1, outlier_fraction=0.05)
    robust = fit_log(log, PRIOR, n_fit=250)
    plain = fit_log(log, PRIOR, n_fit=250, loss="linear")
    # measured: 11.1 µm plain against 6.0 µm robust (the bench's turned tubes, which this log
    # cannot identify, leave the robust fit more than the outliers do; 2.7 µm without them)
    assert plain.rms_um["test_after_inliers"] > 1.5 * robust.rms_um["test_after_inliers"]


# robots of 2 and 4 tubes: the innermost angle's walk on 2 tubes is kept within ±0.15 rad (its
# tip leaves the B-scan plane sooner than the prototype's), 4 tubes take the defaults
OTHER_ROBOTS = {"two_tube": {"alpha3_range_rad": 0.15, "step_alpha3_rad": 0.02},
                "four_tube": {}}


@pytest.mark.parametrize("robot", OTHER_ROBOTS)
def test_logs_of_other_tube_counts_are_written_read_and_fitted(robot: str,
                                                               tmp_path: Path) -> None:
    prior = EnvConfig.from_any({"sim": {"robot": robot}}).sim
    n = prior.robot.n_tubes
    log = simulate_log(perturbed_config(prior), 400, seed=1, **OTHER_ROBOTS[robot])
    assert log.n_tubes == n and log.lost.sum() <= 20
    back = read_log(write_bench_log(tmp_path / "bench.csv", log), PITCH)
    assert back.q_commanded.shape == (400, 2 * n)
    np.testing.assert_allclose(back.q_commanded, log.q_commanded)
    header = (tmp_path / "bench.csv").read_text().splitlines()[4]  # after the # lines
    assert f"cmd_alpha{n}_rad" in header and f"cmd_alpha{n + 1}_rad" not in header
    res = fit_log(back, prior, n_fit=N_FIT)
    assert res.rms_um["test_before"] > 100.0 and res.rms_um["test_after"] <= 20.0
    assert {f"home_angle{i}" for i in range(1, n + 1)} <= {p.name for p in res.params}
    with pytest.raises(ValueError, match=f"a log of a {n}-tube robot, the prior's robot has 3"):
        fit_log(back, PRIOR)


def test_a_plain_csv_of_a_two_tube_robots_task_joints(tmp_path: Path) -> None:
    (tmp_path / "plain.csv").write_text("alpha2_rad,rho_m,x_px,y_px\n0.1,0.0002,250,120\n")
    log = read_log(tmp_path / "plain.csv", PITCH)
    assert log.n_tubes == 2
    np.testing.assert_allclose(log.q_commanded, [[0.0, 0.0002, 0.1, 0.0002]])


def test_home_angles_are_fitted_and_written_to_the_preset(clean, tmp_path: Path) -> None:
    """The bench's tubes sit turned in their collets (perturbed_config: +20, −30, +40 mrad); the
    fit reports each home angle, fitted or held with why, and the preset carries them."""
    _, res = clean
    angles = [f"home_angle{i}" for i in (1, 2, 3)]
    for name in angles:
        assert name in res.held or res.sigma[[p.name for p in res.params].index(name)] > 0
    assert any(name in res.held for name in angles)  # a 2-joint log cannot see all three
    paths = write_outputs(res, EnvConfig(), tmp_path, source="test")
    robot = EnvConfig.from_yaml(paths["calibrated"]).sim.robot
    assert robot.home_angle_rad == pytest.approx([res.values[n] for n in angles])
