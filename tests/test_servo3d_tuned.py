"""The tuned 3-D servo (``servo3d-tuned``, ``ctr-oct sweep servo3d``) and the seed splits of the
decisions: tuned on tuning seeds, chosen on validation seeds, never on the test seeds."""

from __future__ import annotations

import gymnasium as gym
import pytest

import ctr_oct_env  # noqa: F401
from ctr_oct_env import evaluation
from ctr_oct_env.agents import evaluate as ev
from ctr_oct_env.agents import sweep as sw
from ctr_oct_env.agents.loading import resolve_policy
from ctr_oct_env.baselines.servo3d import Servo3DConfig
from ctr_oct_env.baselines.servos import (
    FROM_ENV,
    SERVOS_3D,
    TUNED_3D_PRESET,
    make_servo3d,
    servo_preset,
)
from ctr_oct_env.seeds import TUNING_SEED, VALIDATION_SEED

ENV_ID = "CTROCT3D-Coords-v1"


def test_the_tuned_3d_servo_preset_validates_and_is_a_named_3d_servo() -> None:
    tuned = servo_preset(TUNED_3D_PRESET, Servo3DConfig)
    assert tuned == SERVOS_3D["servo3d-tuned"]
    assert set(tuned) <= set(sw.SERVO3D_SPACE) and not set(tuned) & set(FROM_ENV)
    Servo3DConfig(**tuned)
    assert "servo3d-tuned" in ev.default_policies(ENV_ID)
    assert resolve_policy("servo3d-tuned").env_id == ENV_ID
    env = gym.make(ENV_ID)
    servo = make_servo3d("servo3d-tuned", env)
    assert servo.config.gain == tuned["gain"]
    assert servo.config.tolerance_um == env.unwrapped.config.task.tolerance_um
    # the named servos keep their gains (servo3d 0.3, servo3d-fast 0.6)
    assert {n: SERVOS_3D[n]["gain"] for n in ("servo3d", "servo3d-fast")} == {
        "servo3d": 0.3, "servo3d-fast": 0.6}  # fmt: skip


def test_servo3d_tuned_runs_an_episode_on_validation_seeds(capsys) -> None:
    from ctr_oct_env import cli

    argv = ["evaluate", "--env", ENV_ID, "--policies", "servo3d-tuned", "--episodes", "1",
            "--nominal-only", "--split", "validation"]  # fmt: skip
    assert cli.main(argv) == 0
    out = capsys.readouterr().out
    assert f"validation seeds {VALIDATION_SEED}-{VALIDATION_SEED}" in out
    assert "| servo3d-tuned |" in out


def test_the_3d_evaluation_honours_the_split_and_comma_lists(tmp_path) -> None:
    kw = {"env_id": ENV_ID, "episodes": 1, "conditions": ("nominal",), "out": tmp_path,
          "plots": False, "progress": False}  # fmt: skip
    _, result = ev.evaluate(["servo3d,servo3d-tuned"], split="validation", **kw)
    assert [p["name"] for p in result["meta"]["policies"]] == ["servo3d", "servo3d-tuned"]
    for outcomes in result["results"]["nominal"].values():
        assert [o.seed for o in outcomes] == [VALIDATION_SEED]
    with pytest.raises(ValueError, match="unknown seed split"):
        ev.evaluate(["servo3d"], split="heldout", **kw)


def test_a_servo3d_trial_scores_on_3d_tuning_seeds(monkeypatch) -> None:
    reports: list[dict] = []
    seen: list[int] = []
    run = evaluation.run_seeds

    def spy(env, policy, seeds, name, on_episode=None):
        seen.extend(seeds)
        return run(env, policy, seeds, name, on_episode)

    monkeypatch.setattr(sw, "_report", reports.append)
    monkeypatch.setattr(evaluation, "run_seeds", spy)
    context = sw.Context(sw.SERVO3D, sw.SERVO3D_ENV, None, 2, 2, 0, "unused")
    sw.servo_trial(dict(sw.SERVO3D_STARTS[0]), context)
    assert seen == [TUNING_SEED, TUNING_SEED + 1]
    assert [r["episodes"] for r in reports] == [1.0, 2.0]
    last = reports[-1]
    assert last[sw.METRIC] == pytest.approx(
        sw.objective(last["success_rate"], last["iterations_mean"])
    )
    assert sw.servo_config(sw.SERVO3D_STARTS[1], sw.SERVO3D)["gain"] == 0.6
    Servo3DConfig(**sw.servo_config(sw.SERVO3D_STARTS[0], sw.SERVO3D))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"env_id": "CTROCT-Coords-v1"}, "the 3-D servo reads CTROCT3D-Coords-v1"),
        ({"task": "x"}, "--task"),
    ],
)
def test_the_servo3d_sweep_refuses_a_2d_env_or_a_task(kwargs, message) -> None:
    with pytest.raises(ValueError, match=message):
        sw.sweep(sw.SERVO3D, trials=1, episodes=1, rungs=1, **kwargs)


def test_bench_lost_sweeps_on_tuning_seeds_and_rates_on_the_split(monkeypatch) -> None:
    from ctr_oct_env.bench import lost

    calls: list[tuple] = []

    versions: set[int] = set()

    def fake(protocol, config, seed, version=1, **tracker):
        calls.append((protocol, config, seed, bool(tracker)))
        versions.add(version)
        return []

    monkeypatch.setattr(lost, "episode", fake)
    figures = lost.measure(quick=True, split="validation")
    assert figures["seed0"] == VALIDATION_SEED and figures["sweep_seed0"] == TUNING_SEED
    assert versions == {1} and figures["version"] == 1  # the latest version by default
    n_rows = 3 * len(lost.PROTOCOLS) * len(lost.CONFIGS)
    rows, sweep = calls[:n_rows], calls[n_rows:]
    assert {s for *_, s, _ in rows} == {VALIDATION_SEED + i for i in range(3)}
    assert sweep and {s for *_, s, _ in sweep} == {TUNING_SEED + i for i in range(3)}
    assert lost.SWEEP_SEED0 == TUNING_SEED
    calls.clear()
    assert lost.measure(quick=True)["seed0"] == lost.HELD_OUT_SEED  # the published: test
    versions.clear()
    assert lost.measure(quick=True, version=0)["version"] == 0 and versions == {0}  # -v0 episodes


def test_bench_split_is_refused_where_it_does_not_apply() -> None:
    from ctr_oct_env import bench

    with pytest.raises(ValueError, match="takes no --split"):
        bench.run("kinematics", quick=True, split="validation")
    with pytest.raises(ValueError, match="does not publish"):
        bench.run("lost", quick=True, split="validation", publish="unused")
