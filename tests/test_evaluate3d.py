"""The 3-D evaluation: same seeds same numbers, bench time reported, 2-D options refused."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import ctr_oct_env  # noqa: F401
from ctr_oct_env.agents import evaluate3d as ev
from ctr_oct_env.agents.config import HELD_OUT_SEED
from ctr_oct_env.baselines.servo3d import VisualServo3DPolicy


def test_same_seeds_same_numbers_and_bench_time_beside_iterations() -> None:
    a = ev.evaluate3d(["servo3d"], episodes=2)
    b = ev.evaluate3d(["servo3d"], episodes=2)
    assert a["results"] == b["results"]
    for condition in ev.CONDITIONS:
        records = a["results"][condition]["servo3d"]
        assert [r["seed"] for r in records] == [HELD_OUT_SEED, HELD_OUT_SEED + 1]
    # each record carries the env's own episode: its steps and its summed bench time
    env = gym.make(ev.ENV_ID)
    servo = VisualServo3DPolicy.from_env(env, gain=ev.SERVO_3D_GAINS["servo3d"])
    obs, info = env.reset(seed=HELD_OUT_SEED)
    steps, done, bench_s = 0, False, info["bench_s"]  # -v1 charges the start's search scan
    while not done:
        action, _ = servo.predict(obs, episode_start=np.array([steps == 0]))
        obs, _, terminated, truncated, info = env.step(action)
        steps, done, bench_s = steps + 1, terminated or truncated, bench_s + info["bench_s"]
    first = a["results"]["nominal"]["servo3d"][0]
    assert (first["steps"], first["success"]) == (steps, info["is_success"])
    assert first["bench_s"] == info["episode_bench_s"] == pytest.approx(bench_s, rel=1e-12)
    # the randomized condition draws other robots and samples from the same seeds
    assert a["results"]["nominal"] != a["results"]["randomized"]
    rows = ev.table(a["summary"]["nominal"])
    assert rows[0][0] == "servo3d" and len(rows[0]) == len(ev.HEADER)


def test_an_unknown_condition_is_refused() -> None:
    with pytest.raises(ValueError, match="unknown condition 'windy'"):
        ev.env_config("windy")


def test_ctr_oct_evaluate_runs_the_3d_protocol_and_refuses_2d_options(capsys) -> None:
    from ctr_oct_env import cli

    argv = ["evaluate", "--env", ev.ENV_ID, "--policies", "servo3d-fast", "--episodes", "1"]
    assert cli.main(argv) == 0
    out = capsys.readouterr().out
    assert "bench time to success" in out and "| servo3d-fast |" in out
    assert cli.main([*argv, "--publish"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--publish" in err[0] and "ctr-oct bench eval3d" in err[0]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--env", "CTROCT3D-Coords-v1", "--policies", "servo"],
         "policy 'servo' observes CTROCT-Coords-v1, a 2-D id; the 3-D evaluation runs servo3d"),
        (["--env", "CTROCT3D-Goal-v1"],
         "policy 'servo3d' observes CTROCT3D-Coords-v1, not CTROCT3D-Goal-v1"),
        (["--env", "CTROCT3D-Coords-v1", "--seeds", "3"],
         "takes --policies, --episodes, --split, --task and"),
    ],
)  # fmt: skip
def test_the_3d_evaluation_refuses_what_it_cannot_run_in_one_line(argv, message, capsys) -> None:
    from ctr_oct_env import cli

    assert cli.main(["evaluate", *argv, "--episodes", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err


def test_the_3d_evaluation_runs_a_volume_protocol(capsys) -> None:
    from ctr_oct_env import cli

    argv = ["evaluate", "--env", ev.ENV_ID, "--policies", "servo3d-fast", "--episodes", "2",
            "--nominal-only", "--task", "x", "--split", "validation"]
    assert cli.main(argv) == 0
    assert "task x" in capsys.readouterr().out
    assert cli.main(["evaluate", "--env", "CTROCT-Coords-v1", "--task", "z"]) == 2
    assert "Input should be 'x', 'y' or 'xy' (got 'z')" in capsys.readouterr().err


def test_the_3d_evaluation_takes_nominal_only(capsys) -> None:
    from ctr_oct_env import cli

    argv = ["evaluate", "--env", ev.ENV_ID, "--policies", "servo3d-fast", "--episodes", "1"]
    assert cli.main([*argv, "--nominal-only"]) == 0
    out = capsys.readouterr().out
    assert "nominal:" in out and "randomized:" not in out
