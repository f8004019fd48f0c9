"""One agent for every tolerance: ξ drawn per episode and observed (issue 23)."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import ctr_oct_env  # noqa: F401
from ctr_oct_env.config import ConfigError
from ctr_oct_env.envs.coords import tolerance_feature
from ctr_oct_env.seeds import VALIDATION_SEED

ENV = "CTROCT-Coords-v1"
RANGE = {"task": {"tolerance_range_um": [5, 60], "observe_tolerance": True}}
CONFIG = Path(__file__).resolve().parents[1] / "configs" / "agents" / "ppo_coords_tolerance.yaml"


def test_each_episode_draws_its_tolerance_and_keeps_the_starts_and_targets() -> None:
    ranged, plain = gym.make(ENV, config=RANGE), gym.make(ENV)
    drawn = []
    for seed in range(VALIDATION_SEED, VALIDATION_SEED + 40):
        obs, info = ranged.reset(seed=seed)
        _, info_plain = plain.reset(seed=seed)
        xi = ranged.unwrapped.task.tolerance_um
        drawn.append(xi)
        assert 5 <= xi <= 60 and obs[9] == np.float32(tolerance_feature(xi))
        np.testing.assert_array_equal(info["target_px"], info_plain["target_px"])
        np.testing.assert_array_equal(info["tip_px"], info_plain["tip_px"])
    logs = np.log(drawn)  # log-uniform: the log's mean near the middle, both ends reached
    assert abs(logs.mean() - np.log(np.sqrt(5 * 60))) < 0.3 and min(drawn) < 8 and max(drawn) > 40


def test_the_observed_tolerance_is_the_one_the_episode_is_judged_by() -> None:
    env = gym.make(ENV, config={"task": {"tolerance_um": 5, "observe_tolerance": True}})
    obs, _ = env.reset(seed=VALIDATION_SEED)
    assert env.observation_space.shape == (10,) and obs[9] == pytest.approx(np.log10(0.5))
    task = env.unwrapped.task
    assert task.tracked_end_reason(False, 4.9) == "reached"
    assert task.tracked_end_reason(False, 5.1) is None
    assert gym.make(ENV).observation_space.shape == (9,)  # off by default: -v1 unchanged


def test_tolerance_features_span_one_to_a_hundred_micrometres() -> None:
    assert tolerance_feature(1.0) == -1.0 and tolerance_feature(100.0) == 1.0
    assert tolerance_feature(10.0) == 0.0 and tolerance_feature(1e4) == 1.0


def test_bad_tolerance_settings_are_refused_naming_the_value() -> None:
    with pytest.raises(ConfigError, match=r"tolerance_range_um \[60.0, 5.0\]"):
        gym.make(ENV, config={"task": {"tolerance_range_um": [60, 5]}})
    with pytest.raises(ConfigError, match="must exceed tolerance_um"):
        gym.make(ENV, config={"task": {"tolerance_range_um": [5, 200]}})
    for other in ("CTROCT-Goal-v1", "CTROCT-Image-v1", "CTROCT3D-Coords-v1"):
        with pytest.raises(ValueError, match="observe_tolerance=True"):
            gym.make(other, config={"task": {"observe_tolerance": True}})


def test_a_tolerance_agent_is_evaluated_on_the_env_that_observes_its_tolerance(tmp_path) -> None:
    from ctr_oct_env.agents.config import load_config
    from ctr_oct_env.agents.evaluate import evaluate
    from ctr_oct_env.agents.loading import observes_tolerance, resolve_policy
    from ctr_oct_env.agents.train import train

    cfg = load_config("ppo", ENV, CONFIG, n_timesteps=128, n_envs=2)
    assert cfg.env_kwargs["config"] == RANGE
    cfg.eval_freq, cfg.eval_episodes, cfg.checkpoint_freq, cfg.vec_env = 128, 1, 128, "dummy"
    cfg.hyperparameters.update(n_steps=64, batch_size=64)
    out = train(cfg, tmp_path / "run", progress_bar=False)
    spec = resolve_policy(str(out))
    assert observes_tolerance(spec) and not observes_tolerance(resolve_policy("servo"))
    _, result = evaluate([str(out), "servo"], episodes=2, out=tmp_path / "eval", plots=False,
                         progress=False, tolerance_um=8, conditions=("nominal",))
    assert set(result["summary"]["nominal"]) == {spec.name, "servo"}


def test_the_tolerance_bench_needs_every_specs_runs(tmp_path) -> None:
    from ctr_oct_env.bench import tolerance

    _record(tmp_path / "precision", "ppo_coords_xy_s0", "ppo")
    with pytest.raises(FileNotFoundError, match="ctr-oct benchmark --spec pixels"):
        tolerance.measure(quick=True, runs={"precision": tmp_path / "precision",
                                            "pixels": tmp_path / "pixels"})


def _record(folder: Path, run_id: str, agent: str) -> None:
    import json

    (folder / "runs" / run_id).mkdir(parents=True)
    record = {"agent": agent, "task": "xy", "status": "done", "model": "best_model.zip"}
    (folder / "runs" / run_id / "run.json").write_text(json.dumps(record))


def test_the_tolerance_bench_runs_each_agent_on_its_specs_env_id(tmp_path) -> None:
    from ctr_oct_env.bench.tolerance import _models

    _record(tmp_path / "precision", "ppo_coords_xy_s0", "ppo")
    _record(tmp_path / "precision", "ppo_coords_xy_s1", "ppo")
    _record(tmp_path / "pixels", "pixel_image_xy_s0", "pixel")
    models = _models({"precision": tmp_path / "precision", "pixels": tmp_path / "pixels"})
    assert {a: (env, len(paths)) for a, (env, paths) in models.items()} == {
        "ppo": ("CTROCT-Coords-v1", 2), "pixel": ("CTROCT-Image-v1", 1)}
    _record(tmp_path / "pixels", "sac_image_xy_s0", "sac")
    with pytest.raises(ValueError, match="agent 'sac' is not in the pixels spec"):
        _models({"pixels": tmp_path / "pixels"})


@pytest.mark.slow
def test_the_tolerance_bench_runs_every_policy_at_every_tolerance(tmp_path) -> None:
    import json

    from ctr_oct_env.agents.config import load_config
    from ctr_oct_env.agents.train import train
    from ctr_oct_env.bench import tolerance

    cfg = load_config("ppo", ENV, CONFIG, n_timesteps=128, n_envs=2)
    cfg.eval_freq, cfg.eval_episodes, cfg.checkpoint_freq, cfg.vec_env = 128, 1, 128, "dummy"
    cfg.hyperparameters.update(n_steps=64, batch_size=64)
    run = tmp_path / "runs" / "tolerance_coords_xy_s0"
    train(cfg, run, progress_bar=False)
    record = {"agent": "tolerance", "task": "xy", "status": "done", "model": "model.zip"}
    (run / "run.json").write_text(json.dumps(record))
    fig = tolerance.measure(quick=True, runs={"precision": tmp_path})
    assert list(fig["conditions"]) == ["nominal", "randomized"]
    for policies in fig["conditions"].values():
        assert set(policies) == {"servo", "servo-tuned", "tolerance"}
        for by_xi in policies.values():
            assert list(by_xi) == [f"{x:g}" for x in fig["tolerances_um"]]
            assert all(0.0 <= r[0] <= 1.0 for runs in by_xi.values() for r in runs)
    assert fig["conditions"]["nominal"] != fig["conditions"]["randomized"]
    assert tolerance.describe(fig).count("| tolerance | 1 |") == 2
    assert set(tolerance.publish(fig)) == {"benchmark_tolerance_curve",
                                           "benchmark_tolerance_curve_randomized"}
