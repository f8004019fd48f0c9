"""The evaluation harness: shipped models, reproducibility, bad input, a failing episode."""

from __future__ import annotations

import itertools
import json
import zipfile

import gymnasium as gym
import numpy as np
import pytest

import ctr_oct_env
from ctr_oct_env import cli, evaluation, stats
from ctr_oct_env.agents import evaluate as ev
from ctr_oct_env.agents.config import HELD_OUT_SEED
from ctr_oct_env.agents.loading import MODELS_DIR, build_policy, resolve_policy


def test_shipped_models_are_small():
    """The wheel carries every shipped model: a few MB in all (nine models: the pixel ones about
    0.8 MB each, the coordinate ones 0.2-0.3 MB), none over 1 MB."""
    sizes = {d.name: sum(f.stat().st_size for f in d.rglob("*") if f.is_file())
             for d in MODELS_DIR.iterdir() if d.is_dir()}  # fmt: skip
    assert sum(sizes.values()) < 3_500_000, sizes
    assert max(sizes.values()) < 1_000_000, sizes


def test_same_seeds_same_numbers(tmp_path):
    kw = {"policies": ["servo", "sac"], "episodes": 3, "plots": False, "progress": False}
    _, a = ev.evaluate(out=tmp_path / "a", **kw)
    _, b = ev.evaluate(out=tmp_path / "b", **kw)
    timing = ("wall_ms_per_step", "policy_ms_per_step", "env_ms_per_step", "wall_clock_s")

    def strip(rows):
        return [{k: v for k, v in r.items() if k not in timing} for r in rows]

    ra = json.loads((tmp_path / "a" / "episodes.json").read_text())
    rb = json.loads((tmp_path / "b" / "episodes.json").read_text())
    assert strip(ra) == strip(rb)
    for cond in a["summary"]:
        for name, agg in a["summary"][cond].items():
            other = b["summary"][cond][name]
            assert agg["success_rate"] == other["success_rate"]
            assert agg["final_error_iqm_um"] == other["final_error_iqm_um"]


def test_policies_see_the_same_starts_and_targets():
    seed = HELD_OUT_SEED + 3
    starts = []
    for env_id in ctr_oct_env.ENV_IDS:
        _, info = gym.make(env_id).reset(seed=seed)
        starts.append((info["tip_px"].tolist(), info["target_px"].tolist()))
    assert starts[0] == starts[1] == starts[2]


def test_report_folder_has_table_plots_and_episodes(tmp_path):
    md, _ = ev.evaluate(policies=["servo", "ppo"], episodes=2, out=tmp_path, progress=False)
    assert "| servo |" in md and "| ppo |" in md and "randomized" in md
    for name in (
        "report.md",
        "episodes.csv",
        "episodes.json",
        "summary.json",
        "error_vs_iteration.png",
        "tip_paths.png",
        "success_vs_tolerance.png",
    ):
        assert (tmp_path / name).is_file(), name


def test_tolerance_sets_the_success_radius(tmp_path):
    """--tolerance-um ξ: an episode succeeds only within ξ (tracked and true), and a smaller ξ
    never makes an episode end sooner."""
    kw = {"policies": ["servo"], "episodes": 3, "plots": False, "progress": False,
          "conditions": ("nominal",)}  # fmt: skip
    _, wide = ev.evaluate(out=tmp_path / "a", **kw)
    _, tight = ev.evaluate(out=tmp_path / "b", tolerance_um=10.0, **kw)
    assert tight["meta"]["tolerance_um"] == 10.0 and "ξ = 10 µm" in ev.describe(tight["meta"])
    for w, t in zip(wide["results"]["nominal"]["servo"], tight["results"]["nominal"]["servo"],
                    strict=True):  # fmt: skip
        assert t.record.steps >= w.record.steps
        if t.record.success:
            assert t.record.final_error_um <= 10.0 and t.record.final_tracked_error_um <= 10.0
    published = ev.publish_tolerance(tight, "ctr-oct evaluate --tolerance-um 10", tmp_path / "r")
    assert published == "eval_xi_10um" and (tmp_path / "r" / "eval_xi_10um.md").is_file()


def test_per_sample_conditions_hold_the_sample_and_name_bad_ones(tmp_path):
    assert ev.sample_conditions() == ("randomized:cucumber", "randomized:kiwi", "randomized:grape")
    cfg = ev.env_config(None, "randomized:grape")
    assert cfg.randomization.enabled and cfg.randomization.samples == ("grape",)
    for bad in ("randomized:banana", "nominal:kiwi", "windy"):
        with pytest.raises(ValueError, match=bad):
            ev.env_config(None, bad)
    _, res = ev.evaluate(policies=["servo"], episodes=2, plots=False, progress=False,
                         conditions=("randomized:grape",), out=tmp_path / "a")  # fmt: skip
    env = gym.make("CTROCT-Coords-v1", config=ev.env_config(None, "randomized:grape"))
    env.reset(seed=HELD_OUT_SEED)
    assert env.unwrapped.sim.config.sample.name == "grape"
    assert len(res["results"]["randomized:grape"]["servo"]) == 2
    ev.publish_samples(res, "ctr-oct evaluate --per-sample --publish", tmp_path / "r")
    assert "randomized, sample grape" in (tmp_path / "r" / "eval_samples.md").read_text()


@pytest.mark.parametrize("where", ["reset", "step"])
def test_one_failing_episode_is_reported_and_does_not_sink_the_run(where, tmp_path, monkeypatch):
    from ctr_oct_env.envs.coords import CoordsEnv

    bad = HELD_OUT_SEED + 1
    real_reset, real_step = CoordsEnv.reset, CoordsEnv.step

    def reset(self, *, seed=None, options=None):
        self._bad = seed == bad
        if where == "reset" and self._bad:
            raise RuntimeError("simulated crash")
        return real_reset(self, seed=seed, options=options)

    def measured(self, m):
        if where == "step" and getattr(self, "_bad", False):
            raise RuntimeError("simulated crash")
        return real_measured(self, m)

    real_measured = CoordsEnv._measured
    monkeypatch.setattr(CoordsEnv, "reset", reset)
    monkeypatch.setattr(CoordsEnv, "_measured", measured)
    monkeypatch.setattr(CoordsEnv, "step", real_step)
    _, out = ev.evaluate(
        policies=["servo"],
        episodes=3,
        out=tmp_path,
        conditions=["nominal"],
        plots=False,
        progress=False,
    )
    agg = out["summary"]["nominal"]["servo"]
    ran = [o for o in out["results"]["nominal"]["servo"] if o.record is not None]
    assert agg["episodes"] == 3 and agg["errors"] == 1 and len(ran) == 2
    assert agg["failures"] == 1 + sum(o.record.failure for o in ran)
    rows = json.loads((tmp_path / "episodes.json").read_text())
    assert rows[1]["error"] == "RuntimeError: simulated crash"
    plain = [evaluation.run_episode(gym.make("CTROCT-Coords-v1"), _servo(), s) for s in (
        HELD_OUT_SEED, HELD_OUT_SEED + 2)]  # fmt: skip
    assert [o.record.final_error_um for o in ran] == [r.final_error_um for r in plain]


def _servo():
    from ctr_oct_env.baselines.servos import make_servo

    return make_servo("servo", gym.make("CTROCT-Coords-v1"))


@pytest.mark.parametrize("name", ["servo", "ppo", "pixel"])
def test_batched_episodes_equal_episodes_one_after_the_other(name):
    spec = resolve_policy(name)
    env = gym.make(spec.env_id)
    seeds = list(range(HELD_OUT_SEED, HELD_OUT_SEED + 10))
    one_by_one = evaluation.run_seeds(env, build_policy(spec, env), seeds, name)
    venv = evaluation.batched_env(spec.env_id, 4)  # fewer envs than seeds: slots are reused
    batched = evaluation.run_batched(venv, build_policy(spec, env), seeds, name)
    timing = ("wall_ms_per_step",)
    for a, b in zip(one_by_one, batched, strict=True):
        ra = {k: v for k, v in a.record.__dict__.items() if k not in timing}
        rb = {k: v for k, v in b.record.__dict__.items() if k not in timing}
        assert ra == rb, (a.seed, ra["reason"], rb["reason"])


def _bad_zip(path):
    path.write_bytes(b"not a zip")
    return str(path)


def _zip_without_data(path):
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("policy.pth", b"")
    return str(path)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--policies", "servo", "dqn"], "unknown policy 'dqn'"),
        (["--env", "CTROCT-Foo-v0"], "unknown env 'CTROCT-Foo-v0'"),
        (["--policies", "runs/none/model.zip"], "model file runs/none/model.zip not found"),
        (["--policies", "sac", "--env", "CTROCT-Image-v1"],
         "not CTROCT-Image-v1: give --policies that observe CTROCT-Image-v1"),
        (["--policies", "servo", "--env", "CTROCT-Image-v1"],
         "policy 'servo' observes CTROCT-Coords-v1, not CTROCT-Image-v1"),
        (["--env", "CTROCT3D-Coords-v1", "--policies", "servo"],
         "policy 'servo' observes CTROCT-Coords-v1, a plane id, and CTROCT3D-Coords-v1 is a "
         "volume id: give policies of a volume id (on CTROCT3D-Coords-v1: servo3d"),
        (["--env", "CTROCT-Coords-v1", "--policies", "sac3d"], "a volume id, and"),
        (["--env", "CTROCT3D-Goal-v1"],
         "policy 'servo3d' observes CTROCT3D-Coords-v1, not CTROCT3D-Goal-v1"),
        (["--env", "CTROCT3D-Coords-v1", "--publish", "P"], "takes the default protocol only"),
        (["--episodes", "0"], "--episodes must be at least 1"),
        (["--tolerance-um", "-5"], "tolerance_um"),
        (["--policies", "BAD"], "not a stable-baselines3 model file"),
        (["--policies", "NODATA"], "not a stable-baselines3 model file"),
    ],
)
def test_bad_evaluation_input_gives_one_clear_line(argv, message, capsys, tmp_path):
    argv = [str(tmp_path / "pub") if a == "P" else a for a in argv]
    argv = [
        _bad_zip(tmp_path / "bad.zip")
        if a == "BAD"
        else _zip_without_data(tmp_path / "nodata.zip")
        if a == "NODATA"
        else a
        for a in argv
    ]
    assert cli.main(["evaluate", *argv, "--out", str(tmp_path / "r"), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    err = [line for line in err if line != evaluation.COMPILE_NOTICE]  # a cold cache says so
    assert len(err) == 1 and err[0].startswith("ctr-oct evaluate: error: ")
    assert message in err[0]


def test_a_model_is_refused_on_observations_it_was_not_trained_on():
    with pytest.raises(ValueError, match=r"trained on observations Box.* but CTROCT-Coords-v1"):
        build_policy(resolve_policy("pixel"), gym.make("CTROCT-Coords-v1"))


def test_two_policies_of_one_name_are_refused_before_any_episode(tmp_path):
    import shutil

    for run in ("a", "b"):
        shutil.copytree(MODELS_DIR / "ppo_coords", tmp_path / run)
    twins = [str(tmp_path / run / "model.zip") for run in ("a", "b")]
    with pytest.raises(ValueError, match=r"share the name\(s\) \['model'\]"):
        ev.evaluate(twins, episodes=1, out=tmp_path / "out", plots=False, progress=False)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(("name", "env_id"), [("servo", "CTROCT-Coords-v1"),
                                              ("servo3d", "CTROCT3D-Coords-v1")])  # fmt: skip
def test_one_protocol_for_plane_and_volume_with_the_bench_time_of_each_episode(
    name, env_id, tmp_path
):
    """The records are the env's own episodes, their bench time included, in both families."""
    from ctr_oct_env.baselines.servos import make_servo

    _, result = ev.evaluate([name], env_id=env_id, episodes=2, out=tmp_path, plots=False,
                            progress=False, conditions=("nominal",))  # fmt: skip
    first = result["results"]["nominal"][name][0].record
    env = gym.make(env_id)
    servo = make_servo(name, env)
    obs, info = env.reset(seed=HELD_OUT_SEED)
    steps, done, bench_s = 0, False, info["bench_s"]  # -v1 charges the start's acquisitions
    while not done:
        action, _ = servo.predict(obs, episode_start=np.array([steps == 0]))
        obs, _, terminated, truncated, info = env.step(action)
        steps, done, bench_s = steps + 1, terminated or truncated, bench_s + info["bench_s"]
    assert (first.seed, first.steps, first.success) == (HELD_OUT_SEED, steps, info["is_success"])
    assert first.bench_s == info["episode_bench_s"] == pytest.approx(bench_s, rel=1e-12)
    assert first.bench_s > 0
    agg = result["summary"]["nominal"][name]
    assert agg["env_id"] == env_id and agg["bench_s_to_success_median"].n == 2
    row = ev.table(result["summary"]["nominal"]).splitlines()[2]
    assert row.startswith(f"| {name} |") and row.count("|") == len(ev.HEADER) + 1


def test_the_volume_runs_every_option_of_the_command_line(capsys, tmp_path):
    """--nominal-only, --task, --split, comma lists and the per-policy ids on a volume."""
    argv = ["evaluate", "--env", "CTROCT3D-Coords-v1", "--policies", "servo3d-fast,pixel3d",
            "--episodes", "1", "--nominal-only", "--task", "x", "--split", "validation",
            "--out", str(tmp_path), "--no-progress"]  # fmt: skip
    assert cli.main(argv) == 0
    out = capsys.readouterr().out
    assert "validation seeds 2000000-2000000" in out and "task x" in out
    assert "| servo3d-fast | CTROCT3D-Coords-v1 |" in out
    assert "| pixel3d | CTROCT3D-Image-v2 |" in out
    assert "### nominal" in out and "### randomized" not in out
    assert cli.main(["evaluate", "--env", "CTROCT-Coords-v1", "--task", "z"]) == 2
    assert "Input should be 'x', 'y' or 'xy' (got 'z')" in capsys.readouterr().err
    with pytest.raises(ValueError, match="unknown condition 'windy'"):
        ev.env_config(None, "windy", volume=True)


def test_bootstrap_intervals_bracket_the_estimate():
    x = np.random.default_rng(0).normal(50, 10, size=40)
    for statistic in (stats.median, stats.iqm, stats.mean):
        e = stats.estimate(x, statistic)
        assert e.low <= e.value <= e.high and e.n == 40
    assert stats.estimate([1.0, 1.0], stats.mean).low == 1.0
    assert stats.estimate([], stats.mean).n == 0
    curve = stats.success_curve(np.array([10.0, 40.0, 5.0]), np.array([False, False, True]))
    assert curve[0] == pytest.approx(0.0) and curve[-1] == pytest.approx(2 / 3)


@pytest.mark.parametrize(("name", "folder"), [("pixel", "sac_image"), ("sac3d", "sac_coords3d")])
def test_claim_from_a_run_exports_into_the_shipped_folder(name, folder, monkeypatch, tmp_path):
    from ctr_oct_env.agents import export, loading

    calls = []
    monkeypatch.setattr(loading, "MODELS_DIR", tmp_path)
    monkeypatch.setattr(export, "export_model", lambda run, dest: calls.append(dest) or dest)
    fake = {"success_rate": 1.0, "success_rate_randomized": 1.0, "final_error_median_um": 1.0}
    monkeypatch.setattr(export, "write_claims", lambda f, episodes: fake)
    assert cli.main(["claim", name, "--from-run", str(tmp_path / "run")]) == 2
    assert calls == []  # a shipped model is rewritten only with --force
    assert cli.main(["claim", name, "--from-run", str(tmp_path / "run"), "--force"]) == 0
    assert calls == [tmp_path / folder]


def test_a_short_claim_or_one_over_a_shipped_model_needs_force(capsys, tmp_path):
    assert cli.main(["claim", "pixel3d", "--episodes", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "shipped model" in err[0] and "--force" in err[0]
    assert cli.main(["claim", str(tmp_path / "mine"), "--episodes", "1"]) == 2
    err = capsys.readouterr().err
    assert "--episodes 1 is fewer than the protocol's 100" in err and "--force" in err


def test_the_seed_splits_are_disjoint_and_validation_is_not_publishable(capsys, tmp_path):
    from ctr_oct_env import seeds

    starts = sorted(seeds.SPLITS.values())
    assert all(b - a >= 500_000 for a, b in itertools.pairwise(starts))  # room for episodes
    assert seeds.EVAL_CALLBACK_SEED_OFFSET * 2 <= seeds.TUNING_SEED  # training + selection below
    assert seeds.split_seeds("validation", 2) == [2_000_000, 2_000_001]
    with pytest.raises(ValueError, match="unknown seed split 'holdout'; choose from tuning"):
        seeds.split_seeds("holdout", 1)
    _, result = ev.evaluate(policies=["servo"], episodes=2, out=tmp_path / "v", plots=False,
                            progress=False, split="validation", conditions=("nominal",))
    assert result["meta"]["seeds"] == [2_000_000, 2_000_001]
    argv = ["evaluate", "--split", "validation", "--publish", "--out", str(tmp_path / "p")]
    assert cli.main(argv) == 2
    assert "measured on the test split" in capsys.readouterr().err


def test_the_agents_table_says_how_a_distilled_agent_was_trained() -> None:
    """A DAgger agent (no RL step) shows its samples and that its run resumed another; the
    wall-clock of one run of a chain is not the chain's."""
    from ctr_oct_env.agents.loading import PolicySpec

    meta = {"algo": "sac", "seed": 2, "timesteps": 0, "wall_clock_s": 940.0, "n_envs": 1,
            "vec_env": "dummy", "distill": {"samples": 30000}, "resumed_from": "runs/a/model.zip"}
    row = ev._agents_table([PolicySpec("pixel", "CTROCT-Image-v1", "agent", None, meta)])
    assert "| 0 + DAgger 30,000 samples | 940.0 s (this run; it resumed an earlier one) |" in row
    plain = ev._agents_table([PolicySpec("ppo", "CTROCT-Coords-v1", "agent", None,
                                         {**meta, "distill": None, "resumed_from": None})])
    assert "| 0 | 940.0 s |" in plain
