"""Training as fast as the env allows: the EvalCallback's cadence counted in env steps of the whole
vector env (at most once per rollout for PPO, once at the end of a run too short for one), its
seeded episodes, the tqdm progress bar, the note for a run shorter than one PPO rollout."""

from __future__ import annotations

import contextlib
import io
import json
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import ctr_oct_env  # noqa: F401
from ctr_oct_env import cli
from ctr_oct_env.agents.config import EVAL_CALLBACK_SEED_OFFSET, load_config


def small(algo: str, steps: int, eval_freq: int, seed: int = 0, vec_env: str = "native"):
    """The shipped Coords config of ``algo`` on two envs, cut down: PPO rollouts of 32 x 2."""
    cfg = load_config(algo, "CTROCT-Coords-v0", n_timesteps=steps, seed=seed, n_envs=2)
    cfg.eval_freq, cfg.eval_episodes, cfg.checkpoint_freq = eval_freq, 2, 10**6
    cfg.vec_env = vec_env
    hp = cfg.hyperparameters
    if "learning_starts" in hp:
        hp["learning_starts"] = 16
    if "n_steps" in hp:
        hp["n_steps"], hp["batch_size"] = 32, 32
    return cfg


def evaluated_at(out: Path) -> list[int]:
    """The timesteps of a run's evaluations (its evaluations.npz, and meta.json agreeing)."""
    at = [int(t) for t in np.load(out / "evaluations.npz")["timesteps"]]
    meta = json.loads((out / "meta.json").read_text())
    assert [e["timesteps"] for e in meta["evaluations"]] == at
    return at


@pytest.fixture(scope="module")
def short_ppo(tmp_path_factory):
    """PPO asked for 40 steps, less than one rollout of 32 x 2, eval_freq far beyond the run;
    what it wrote to stderr (not a terminal: no progress bar)."""
    from ctr_oct_env.agents.train import train

    out = tmp_path_factory.mktemp("short") / "run"
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        train(small("ppo", steps=40, eval_freq=10**6, seed=3), out)
    return out, err.getvalue()


def test_a_run_shorter_than_one_ppo_rollout_says_it_trains_one_rollout(short_ppo):
    out, err = short_ppo
    lines = err.splitlines()
    assert len(lines) == 1, err  # the note, and no progress bar off a terminal
    assert "40 timesteps" in lines[0] and "will train 64 steps, one rollout" in lines[0]
    assert json.loads((out / "meta.json").read_text())["timesteps"] == 64


def test_a_run_shorter_than_eval_freq_evaluates_its_final_model_once_at_the_end(short_ppo):
    out, _ = short_ppo
    assert evaluated_at(out) == [64]
    assert (out / "best_model.zip").is_file()


def test_the_evaluations_replay_the_episodes_of_the_eval_callback_seed(short_ppo):
    """The final model with its statistics, replayed on one env from EVAL_CALLBACK_SEED_OFFSET +
    seed (then reset without a seed, as the eval env goes on), scores what the run recorded."""
    from ctr_oct_env.agents.loading import build_policy, resolve_policy

    out, _ = short_ppo
    data = np.load(out / "evaluations.npz")
    spec = resolve_policy(str(out / "model.zip"))

    def episodes(seed: int) -> tuple[list[float], list[int]]:
        env = gym.make("CTROCT-Coords-v0", task="xy")
        policy = build_policy(spec, env)
        returns, lengths = [], []
        obs, _ = env.reset(seed=seed)
        for _ in range(2):
            total, steps, done = 0.0, 0, False
            while not done:
                action, _ = policy.predict(obs[None], deterministic=True)
                obs, reward, terminated, truncated, _ = env.step(action[0])
                total, steps, done = total + float(reward), steps + 1, terminated or truncated
            returns.append(total)
            lengths.append(steps)
            obs, _ = env.reset()
        return returns, lengths

    returns, lengths = episodes(EVAL_CALLBACK_SEED_OFFSET + 3)
    assert list(data["ep_lengths"][0]) == lengths
    np.testing.assert_allclose(data["results"][0], returns, rtol=1e-5)
    other, _ = episodes(EVAL_CALLBACK_SEED_OFFSET + 4)
    assert not np.allclose(data["results"][0], other, rtol=1e-5)  # the seed is what fixes them


def test_ppo_evaluates_at_most_once_per_rollout():
    """eval_freq 8 on 2 envs would be an evaluation every 4 steps of the vector env, 8 within
    each rollout of the same policy: one at the end of each rollout instead."""
    from ctr_oct_env.agents.train import eval_every

    cfg = small("ppo", steps=256, eval_freq=8)
    assert eval_every(cfg) == 4 and eval_every(cfg, rollout=32) == 32
    cfg.eval_freq = 20_000  # the shipped cadence is left as it is (more than one rollout)
    assert eval_every(cfg, rollout=32) == 10_000


def test_ppo_run_evaluates_once_per_rollout(tmp_path):
    from ctr_oct_env.agents.train import train

    out = train(small("ppo", steps=192, eval_freq=8), tmp_path / "ppo")
    assert evaluated_at(out) == [64, 128, 192]


def test_eval_freq_counts_env_steps_of_the_whole_vector_env(tmp_path):
    from ctr_oct_env.agents.train import train

    out = train(small("sac", steps=128, eval_freq=32), tmp_path / "sac")
    assert evaluated_at(out) == [32, 64, 96, 128]
    out = train(small("sac", steps=64, eval_freq=10**6), tmp_path / "sac_once")
    assert evaluated_at(out) == [64]  # one evaluation, of the final model


@pytest.mark.parametrize("flags, bar", [((), True), (("--no-progress",), False)])
def test_cli_train_shows_a_tqdm_progress_bar_on_a_terminal(flags, bar, tmp_path, capsys,
                                                           monkeypatch):  # fmt: skip
    cfg_file = tmp_path / "ppo.yaml"
    cfg_file.write_text(small("ppo", steps=64, eval_freq=10**6).to_zoo_yaml())
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)
    argv = ["train", "--algo", "ppo", "--config", str(cfg_file), "--out", str(tmp_path / "r")]
    assert cli.main([*argv, *flags]) == 0
    err = capsys.readouterr().err
    assert ("training: 100%" in err and "64/64" in err) == bar, err
    assert ("evaluating 2 episodes" in err) == bar
