"""The 3-D evaluation: same seeds same numbers, bench time reported, 2-D options refused."""

from __future__ import annotations

import pytest

import ctr_oct_env  # noqa: F401
from ctr_oct_env.agents import evaluate3d as ev
from ctr_oct_env.agents.config import HELD_OUT_SEED


def test_same_seeds_same_numbers_and_bench_time_beside_iterations() -> None:
    a = ev.evaluate3d(["servo3d"], episodes=2)
    b = ev.evaluate3d(["servo3d"], episodes=2)
    assert a["results"] == b["results"]
    for condition in ev.CONDITIONS:
        records = a["results"][condition]["servo3d"]
        assert [r["seed"] for r in records] == [HELD_OUT_SEED, HELD_OUT_SEED + 1]
        for r in records:
            assert r["bench_s"] > 0.0 and r["steps"] >= 1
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
