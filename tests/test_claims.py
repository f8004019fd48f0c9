"""Every shipped model's claim: its check episodes replay on any CPU, and repeat on this one.

A neural policy's closed loop is not compared bit for bit across machines (a last-bit
difference of its float32 output becomes another trajectory): the check is replayed open loop,
under its recorded actions, and the policy must return those actions within
:data:`~ctr_oct_env.agents.replay.ACTION_ATOL` on the observations the simulator gives.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

import ctr_oct_env  # noqa: F401
from ctr_oct_env.agents.config import HELD_OUT_SEED
from ctr_oct_env.agents.export import check_episodes
from ctr_oct_env.agents.loading import MODELS_DIR, SHIPPED
from ctr_oct_env.agents.replay import (
    ACTION_ATOL,
    machine,
    model_env,
    record_check,
    replay_check,
)

FOLDERS = SHIPPED
SHIPPED_HERE = sorted(n for n, d in FOLDERS.items() if (MODELS_DIR / d / "meta.json").is_file())


def claimed(name: str) -> dict:
    meta = json.loads((MODELS_DIR / FOLDERS[name] / "meta.json").read_text())
    for key in ("algo", "env_id", "seed", "timesteps", "wall_clock_s", "config", "claimed"):
        assert key in meta, key
    return meta["claimed"]


@pytest.mark.parametrize("name", SHIPPED_HERE)
def test_shipped_model_replays_its_claimed_episodes_open_loop(name: str) -> None:
    """Under the recorded actions the episodes end as claimed, and the model still chooses
    those actions (within ACTION_ATOL) on the observations it is given."""
    claim = claimed(name)
    check = claim["check"]
    count = check_episodes(claim["env_id"])
    assert check["seeds"] == list(range(HELD_OUT_SEED, HELD_OUT_SEED + count))
    assert claim["episodes"] >= count
    replay = replay_check(*model_env(MODELS_DIR / FOLDERS[name]), check)
    got = replay["outcomes"]
    assert all(o["ended"] for o in got), "an episode did not end at its last recorded action"
    assert [o["success"] for o in got] == check["success"], "run `ctr-oct claim` if expected"
    assert [o["steps"] for o in got] == check["steps"]
    np.testing.assert_allclose([o["final_error_um"] for o in got], check["final_error_um"],
                               atol=1e-3)  # fmt: skip
    assert replay["max_action_deviation"] <= ACTION_ATOL


@pytest.mark.parametrize("name", SHIPPED_HERE)
def test_shipped_model_closed_loop_repeats_exactly_on_this_machine(name: str) -> None:
    """Two fresh closed loops from the same seeds: the same actions, bit for bit."""
    seeds = claimed(name)["check"]["seeds"][:2]
    a, b = (record_check(*model_env(MODELS_DIR / FOLDERS[name]), seeds) for _ in range(2))
    assert a == b


def test_a_different_action_fails_the_replay() -> None:
    """The replay sees a recorded action the model would not take."""
    check = claimed("ppo")["check"]
    one = {k: v[:1] for k, v in check.items() if k != "recorded_on"}
    one["actions"] = [[[-a for a in step] for step in one["actions"][0]]]
    replay = replay_check(*model_env(MODELS_DIR / FOLDERS["ppo"]), one)
    assert replay["max_action_deviation"] > 100 * ACTION_ATOL


@pytest.mark.slow
def test_the_replay_passes_on_other_cpu_kernels() -> None:
    """oneDNN held to AVX2 (other convolution kernels, as on a CPU without AVX-512) moves the
    pixel agents' actions in their last bits, enough to send a closed loop elsewhere (the 3-D
    pixel agent's, recorded with AVX-512); the open-loop replay still passes."""
    tests = [f"{__file__}::test_shipped_model_replays_its_claimed_episodes_open_loop[{n}]"
             for n in ("pixel", "pixel3d") if n in SHIPPED_HERE]  # fmt: skip
    env = {**os.environ, "ONEDNN_MAX_CPU_ISA": "AVX2"}
    run = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *tests],
                         env=env, capture_output=True, text=True, timeout=600)  # fmt: skip
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    assert f"{len(tests)} passed" in run.stdout


def test_claim_check_only_rerecords_the_check_and_keeps_the_figures(tmp_path, capsys) -> None:
    from ctr_oct_env import cli

    folder = tmp_path / "sac"
    shutil.copytree(MODELS_DIR / FOLDERS["sac"], folder)
    before = json.loads((folder / "meta.json").read_text())["claimed"]
    assert cli.main(["claim", str(folder), "--check-only"]) == 0
    after = json.loads((folder / "meta.json").read_text())["claimed"]

    def figures(claim: dict) -> dict:
        return {k: v for k, v in claim.items() if k != "check"}

    assert figures(after) == figures(before)
    assert after["check"]["seeds"] == before["check"]["seeds"]
    assert after["check"]["recorded_on"] == machine()
    assert "check re-recorded on" in capsys.readouterr().out
    assert cli.main(["claim", "sac", "--check-only"]) == 2  # a shipped one needs --force
    assert "--force" in capsys.readouterr().err
    assert cli.main(["claim", str(folder), "--check-only", "--from-run", str(tmp_path)]) == 2
    assert "--check-only" in capsys.readouterr().err


def test_a_claim_rewrites_the_model_card(tmp_path) -> None:
    from ctr_oct_env.agents.export import write_meta
    from ctr_oct_env.agents.model_card import CARD, card

    folder = tmp_path / "sac"
    shutil.copytree(MODELS_DIR / FOLDERS["sac"], folder)
    claim = claimed("sac")
    write_meta(folder, "claimed", lambda _: {**claim, "success_rate": 0.5})
    assert (folder / CARD).read_text() == card(folder)
    assert "| success, nominal simulator | 50 % |" in (folder / CARD).read_text()
