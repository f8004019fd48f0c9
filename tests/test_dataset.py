"""ctr-oct dataset: a servo's episodes as a local Minari dataset, and behaviour cloning from it
evaluated by the harness like any other policy (the optional "data" extra)."""

from __future__ import annotations

import os
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("minari")
pytest.importorskip("h5py")

import ctr_oct_env  # noqa: F401  (registers the envs)
from ctr_oct_env import cli
from ctr_oct_env.agents import bc, dataset
from ctr_oct_env.evaluation import run_seeds
from ctr_oct_env.seeds import HELD_OUT_SEED, VALIDATION_SEED, split_seeds

EPISODES, STEPS = 3, 25


def test_dataset_ids_follow_minaris_syntax() -> None:
    assert dataset.default_dataset_id("servo", "CTROCT-Coords-v1") == "ctroct/coords/servo-v0"
    assert dataset.default_dataset_id("runs/My_PPO/", "CTROCT3D-Goal-v1") == (
        "ctroct/3d-goal/my-ppo-v0"
    )


def test_a_servo_dataset_trains_a_bc_policy_the_harness_evaluates(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv("MINARI_DATASETS_PATH", raising=False)
    out, folder = tmp_path / "datasets", tmp_path / "bc_servo"
    argv = ["dataset", "--policy", "servo", "--episodes", str(EPISODES), "--out", str(out),
            "--max-episode-steps", str(STEPS), "--bc", str(folder),
            "--bc-epochs", "60"]  # fmt: skip
    assert cli.main(argv) == 0
    assert "MINARI_DATASETS_PATH" not in os.environ  # set only while writing

    loaded = dataset.load("ctroct/coords/servo-v0", out)
    meta = dataset.metadata(loaded)
    seeds = split_seeds("validation", EPISODES)
    assert meta["policy"] == "servo" and meta["env_id"] == "CTROCT-Coords-v1"
    assert meta["seed_split"] == "validation" and meta["seeds"] == seeds
    assert min(seeds) >= VALIDATION_SEED > HELD_OUT_SEED  # never the test seeds
    assert meta["success_rate"] == pytest.approx(meta["successes"] / EPISODES)
    assert meta["max_episode_steps"] == STEPS
    assert loaded.total_episodes == EPISODES
    episodes = list(loaded.iterate_episodes())
    assert [int(e.id) for e in episodes] == list(range(EPISODES))
    for e in episodes:
        assert len(e.actions) + 1 == len(e.observations) and 1 <= len(e.actions) <= STEPS
        assert loaded.action_space.contains(e.actions[0])

    # the same name cannot be written twice (nothing recorded, nothing overwritten)
    assert cli.main(argv[:-4]) == 2

    policy = bc.BCPolicy.load(folder)
    assert policy.config["demonstrator"] == "servo" and policy.config["env_id"] == meta["env_id"]
    obs, actions = bc.dataset_arrays(loaded)
    predicted, state = policy.predict(obs)
    assert state is None and predicted.shape == actions.shape
    single, _ = policy.predict(obs[0], episode_start=np.array([True]))
    assert single.shape == actions.shape[1:]
    bc_error = float(np.mean((predicted - actions) ** 2))
    zero_error = float(np.mean(actions**2))
    assert bc_error < zero_error  # it learned something of the servo's actions

    env = gym.make(meta["env_id"], max_episode_steps=10)
    try:
        outcomes = run_seeds(env, policy, split_seeds("validation", 2), "bc")
    finally:
        env.close()
    assert [o.seed for o in outcomes] == split_seeds("validation", 2)
    for outcome in outcomes:
        assert outcome.error is None and outcome.record is not None
        record = outcome.record
        assert record.policy == "bc" and 1 <= record.steps <= 10
        assert np.isfinite(record.final_error_um) and isinstance(record.success, bool)
        assert {"policy", "seed", "steps", "success", "final_error_um",
                "policy_ms_per_step"} <= set(outcome.row())  # fmt: skip
