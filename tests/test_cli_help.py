"""What the command line tells a new user: help with defaults and durations, one-line errors,
the evaluation's legend and notices, and the small messages of issue 24."""

from __future__ import annotations

import argparse
import csv
import shutil
import socket
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import ctr_oct_env  # noqa: F401  (registers the envs)
from ctr_oct_env import cli, evaluation
from ctr_oct_env.agents import distributed
from ctr_oct_env.agents import evaluate as ev
from ctr_oct_env.agents.loading import DEFAULT_POLICIES, MODELS_DIR, model_note, resolve_policy
from ctr_oct_env.baselines import table2
from ctr_oct_env.bench import BENCHES
from ctr_oct_env.evaluation import EpisodeRecord, Outcome

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True)
def _wide_help(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("COLUMNS", "200")  # no wrapping inside the phrases the tests look for


def _commands() -> dict[str, argparse.ArgumentParser]:
    """Every subcommand's parser by name, ``bridge sim`` and ``bridge run`` included."""
    def subparsers(p: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
        actions = [a for a in p._actions if isinstance(a, argparse._SubParsersAction)]
        return dict(actions[0].choices) if actions else {}

    out = {}
    for name, p in subparsers(cli.build_parser()).items():
        out[name] = p
        out |= {f"{name} {m}": q for m, q in subparsers(p).items()}
    return out


def _help(command: str) -> str:
    return " ".join(_commands()[command].format_help().split())


def test_every_command_says_roughly_how_long_it_takes() -> None:
    commands = _commands()
    assert {"evaluate", "train", "servo", "bench", "render", "bridge sim", "bridge run"} <= set(
        commands
    )
    for name in commands:
        assert "Takes " in _help(name), f"`ctr-oct {name} --help` says nothing of its duration"


def test_evaluate_help_shows_its_defaults() -> None:
    text = _help("evaluate")
    assert "--episodes EPISODES held-out episodes per policy (default: 100)" in text
    assert "(default: reports/eval)" in text
    assert f"(default: {' '.join(DEFAULT_POLICIES)}; on a volume id its servos" in text
    assert "a few minutes" in text and "first run" in text


def test_train_render_and_bridge_sim_help() -> None:
    train = _help("train")
    assert "Train a stable-baselines3 agent" in train
    assert "(default: CTROCT-Coords-v1)" in train and "the algorithm (required)" in train
    render = _help("render")
    assert "--seed SEED episode seed: the start and the target (default: 0)" in render
    assert "--fps FPS GIF frames per second (default: 8.0)" in render
    assert "robot node port (0: any free one) (default: 5600)" in _help("bridge sim")
    assert "does nothing without --table2" in _help("servo")


def test_bench_help_lists_each_name_with_its_module_docstring() -> None:
    text = _commands()["bench"].format_help()
    assert "evaluations and studies" in " ".join(text.split())
    for name in BENCHES:
        lines = [line.split(None, 1) for line in text.splitlines() if line.startswith(f"  {name} ")]
        assert len(lines) == 1 and len(lines[0]) == 2, f"{name} is not listed with a phrase"
    listed = " ".join(text.split())
    assert "kinematics speed and accuracy of the rigid and compliant models" in listed
    assert "servo3d the paper's Table II protocol in 3-D, for the generalised servo" in listed


def test_servo_without_table2_is_one_line_and_exit_2(capsys: pytest.CaptureFixture) -> None:
    assert cli.main(["servo"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("ctr-oct servo: error: ") and "--table2" in err[0]


@pytest.mark.parametrize("steps", ["0", "-5"])
def test_train_refuses_non_positive_timesteps(steps: str, capsys: pytest.CaptureFixture) -> None:
    assert cli.main(["train", "--algo", "ppo", "--timesteps", steps]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("ctr-oct train: error: --timesteps")
    assert err[0].endswith(f"got {steps}")


def _record(seed: int, error_um: float) -> Outcome:
    rec = EpisodeRecord("servo", seed, 20, 8, True, False, "reached", error_um, error_um, 500.0,
                        1.0, 1.0, [500.0, error_um], [[0.0, 0.0], [1.0, 1.0]], [1.0, 1.0])
    return Outcome(seed, "servo", rec, 0.1)


def test_table2_with_one_episode_prints_no_nan() -> None:
    row = table2.PAPER_ROWS[0]
    one = table2.markdown([(row, "servo", evaluation.aggregate([_record(0, 40.0)]))])
    assert "nan" not in one and "40.0 / 40.0 / n/a (1 episode)" in one
    two = table2.markdown([(row, "servo", evaluation.aggregate([_record(0, 40.0),
                                                                 _record(1, 50.0)]))])
    assert "45.0 / 45.0 / 7.1" in two


def test_the_legend_reuses_the_reports_wording() -> None:
    meta = {"policies": [{"name": n, "kind": "servo", "env_id": "CTROCT-Coords-v1"}
                         for n in ("servo", "servo-broyden", "servo-tuned")]}  # fmt: skip
    text = ev.legend(meta)
    assert "- servo-tuned: the servo with every parameter chosen by `ctr-oct sweep servo`" in text
    assert "- servo-broyden: the paper's servo with rank-one Broyden updates" in text
    assert text.endswith(ev.DEFINITIONS) and "IQM: interquartile mean" in text
    assert "Straightness: true tip path length" in text
    # the published protocol block was written with this very wording
    assert ev.DEFINITIONS.strip() in (ROOT / "docs/results/eval_protocol.md").read_text()


def _run_folder(tmp_path: Path) -> Path:
    """A training run's folder: its final model.zip and its best_model.zip."""
    run = tmp_path / "run"
    shutil.copytree(MODELS_DIR / "ppo_coords", run)
    shutil.copy(run / "model.zip", run / "best_model.zip")
    shutil.copy(run / "vecnormalize.pkl", run / "best_vecnormalize.pkl")
    return run


def test_a_run_folder_says_which_model_it_stands_for(tmp_path: Path) -> None:
    run = _run_folder(tmp_path)
    spec = resolve_policy(str(run))
    assert spec.path == run / "model.zip"  # the final model, as before
    note = model_note(str(run), spec)
    assert note and str(run / "model.zip") in note and str(run / "best_model.zip") in note
    assert model_note("ppo", resolve_policy("ppo")) is None  # a shipped name is no folder


def test_evaluate_prints_its_legend_and_notices(
    tmp_path: Path, capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    run = _run_folder(tmp_path)
    monkeypatch.setattr(evaluation, "kernels_cached", lambda episodes: False)  # a first run
    argv = ["evaluate", "--policies", "servo", str(run), "--episodes", "1", "--nominal-only",
            "--out", str(tmp_path / "eval"), "--no-progress"]  # fmt: skip
    assert cli.main(argv) == 0
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert lines[0].startswith(f"{run}: evaluating {run / 'model.zip'}")
    assert lines[1] == evaluation.COMPILE_NOTICE
    tables, legend = out.split("Policies:\n", 1)
    assert "| servo |" in tables and "- servo: the paper's visual servo" in legend
    assert f"- run: PPO agent trained on CTROCT-Coords-v0 ({run / 'model.zip'})" in legend
    assert "IQM: interquartile mean" in legend and "Straightness:" in legend
    report = (tmp_path / "eval" / "report.md").read_text()
    assert "- servo: the paper's visual servo" in report and ev.DEFINITIONS in report


def test_the_warm_up_changes_no_episode(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    timing = ("wall_ms_per_step", "policy_ms_per_step")

    def rows(folder: Path) -> list[dict[str, str]]:
        with (folder / "episodes.csv").open() as f:
            return [{k: v for k, v in r.items() if k not in timing} for r in csv.DictReader(f)]

    kw = {"policies": ["servo"], "episodes": 2, "plots": False, "progress": False}
    said: list[str] = []
    ev.evaluate(out=tmp_path / "warm", say=said.append, **kw)
    monkeypatch.setattr(evaluation, "warm_up", lambda *a, **k: None)
    ev.evaluate(out=tmp_path / "cold", **kw)
    assert rows(tmp_path / "warm") == rows(tmp_path / "cold") and len(rows(tmp_path / "cold")) == 4
    assert evaluation.kernels_cached(2) and said == []  # compiled by now: nothing to say


def test_the_action_error_says_out_of_range_actions_are_clipped() -> None:
    env = gym.make("CTROCT-Coords-v1")
    env.reset(seed=0)
    env.step(np.array([5.0, 5.0], dtype=np.float32))  # accepted: clipped to the Box
    with pytest.raises(ValueError, match="outside are clipped"):
        env.step(np.array([np.nan, 0.0]))


def test_the_scale_hint_fits_the_install(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(ROOT)
    assert distributed.install_hint() == 'pip install -e ".[scale]"'  # this source checkout
    wheel = tmp_path / "site-packages" / "ctr_oct_env" / "agents" / "distributed.py"
    monkeypatch.setattr(distributed, "__file__", str(wheel))
    assert distributed.install_hint() == 'pip install "ctr-oct-env[scale]"'


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_bridge_run_without_a_bench_says_so_and_keeps_the_log(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    port = _free_udp_port()
    log = tmp_path / "episode.csv"
    log.write_text("the last episode's log\n")
    t0 = time.monotonic()
    argv = ["bridge", "run", "--policy", "servo", "--bench", f"udp://127.0.0.1:{port}",
            "--target", "250", "150", "--log", str(log), "--no-progress"]  # fmt: skip
    assert cli.main(argv) == 1
    assert time.monotonic() - t0 < 60
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ctr-oct bridge run: no bench answered")
    assert f"udp://127.0.0.1:{port}" in lines[0] and f"udp://127.0.0.1:{port + 1}" in lines[0]
    assert "nan" not in out + err
    assert log.read_text() == "the last episode's log\n"
