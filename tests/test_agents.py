"""Training: every algorithm end to end on a few hundred steps, determinism, resume, configs."""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import ctr_oct_env  # noqa: F401
from ctr_oct_env import cli
from ctr_oct_env.agents.config import ALGOS, load_config

ENV_OF = {
    "ppo": "CTROCT-Coords-v1",
    "sac": "CTROCT-Coords-v1",
    "td3": "CTROCT-Coords-v1",
    "sac-her": "CTROCT-Goal-v1",
}


def tiny(algo: str, env_id: str | None = None, steps: int = 256, vec_env: str = "dummy"):
    """The shipped config of ``algo`` cut down to a smoke run."""
    cfg = load_config(algo, env_id or ENV_OF[algo], n_timesteps=steps)
    cfg.eval_freq, cfg.eval_episodes, cfg.checkpoint_freq = 128, 1, 128
    cfg.vec_env = vec_env
    hp = cfg.hyperparameters
    if "learning_starts" in hp:
        hp["learning_starts"] = 64
    if "n_steps" in hp:
        hp["n_steps"], hp["batch_size"] = 64, 64
    if cfg.pretrain:
        cfg.pretrain = {**cfg.pretrain, "samples": 64, "epochs": 1}
    return cfg


def _params(folder: Path, algo: str) -> list[np.ndarray]:
    from ctr_oct_env.agents.loading import build_policy, resolve_policy

    spec = resolve_policy(str(folder))
    policy = build_policy(spec, gym.make(spec.env_id))
    return [p.detach().numpy().copy() for p in policy.model.policy.parameters()]


@pytest.mark.parametrize("algo", [pytest.param(a, marks=pytest.mark.slow) if a == "ppo" else a
                                  for a in ALGOS])  # fmt: skip
def test_training_runs_end_to_end_and_writes_a_loadable_model(algo, tmp_path, monkeypatch):
    from ctr_oct_env.agents.loading import build_policy, resolve_policy
    from ctr_oct_env.agents.train import train
    from ctr_oct_env.evaluation import run_episode

    monkeypatch.delenv("SB3_LOGDIR")  # SB3's default: a new folder in the system's temp dir,
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "system_tmp"))  # here this one
    (tmp_path / "system_tmp").mkdir()
    out = train(tiny(algo), tmp_path / algo, progress_bar=False)
    assert not list((tmp_path / "system_tmp").glob("SB3-*"))  # its logs stay in the run folder
    assert (out / "sb3_log" / "progress.csv").is_file() or (out / "tb").is_dir()
    for name in ("model.zip", "config.yaml", "meta.json", "evaluations.npz", "learning_curve.png"):
        assert (out / name).is_file(), name
    assert any((out / "checkpoints").glob("*_steps.zip"))
    meta = json.loads((out / "meta.json").read_text())
    assert meta["algo"] == algo and meta["timesteps"] >= 256 and "torch" in meta["versions"]
    assert (out / "vecnormalize.pkl").is_file() == (meta["config"]["normalize"] is not None)
    spec = resolve_policy(str(out))
    env = gym.make(spec.env_id)
    rec = run_episode(env, build_policy(spec, env), seed=1_000_000, name=algo)
    assert rec.steps >= 1
    (out / "meta.json").unlink()  # without meta.json, algo and env are read from the zip
    bare = resolve_policy(str(out / "model.zip"))
    assert (bare.meta["algo"], bare.env_id) == (algo, ENV_OF[algo])


@pytest.mark.slow
def test_cli_train_uses_subprocess_workers_and_resumes(tmp_path):
    cfg_file = tmp_path / "ppo.yaml"
    cfg = tiny("ppo", steps=128, vec_env="subproc")
    cfg.n_envs = 2  # two worker processes
    cfg_file.write_text(cfg.to_zoo_yaml())
    out = tmp_path / "run"
    args = ["train", "--algo", "ppo", "--config", str(cfg_file), "--out", str(out)]
    assert cli.main([*args, "--no-progress"]) == 0
    meta = json.loads((out / "meta.json").read_text())
    assert meta["vec_env"] == "subproc" and meta["n_envs"] == 2
    checkpoint = sorted((out / "checkpoints").glob("ppo_*_steps.zip"))[0]
    resumed = tmp_path / "resumed"
    more = ["--timesteps", "256", "--out", str(resumed), "--resume", str(checkpoint)]
    argv = ["train", "--algo", "ppo", "--config", str(cfg_file), *more, "--no-progress"]
    assert cli.main(argv) == 0
    meta = json.loads((resumed / "meta.json").read_text())
    assert meta["timesteps"] >= 256 and meta["resumed_from"] == str(checkpoint)


@pytest.mark.parametrize("algo", [pytest.param("ppo", marks=pytest.mark.slow), "sac"])
def test_same_seed_and_config_give_the_same_model(algo, tmp_path):
    from ctr_oct_env.agents.train import train

    a = train(tiny(algo), tmp_path / "a", progress_bar=False)
    b = train(tiny(algo), tmp_path / "b", progress_bar=False)
    for pa, pb in zip(_params(a, algo), _params(b, algo), strict=True):
        np.testing.assert_array_equal(pa, pb)


def test_the_pixel_config_builds_a_small_cnn(tmp_path):
    from ctr_oct_env.agents.loading import build_policy, resolve_policy
    from ctr_oct_env.agents.policies import SmallCNN
    from ctr_oct_env.agents.train import train

    cfg = tiny("ppo", "CTROCT-Image-v1", steps=64)
    out = train(cfg, tmp_path / "pix", progress_bar=False)
    spec = resolve_policy(str(out))
    policy = build_policy(spec, gym.make(spec.env_id)).model.policy
    wanted = cfg.hyperparameters["policy_kwargs"]["features_extractor_kwargs"]
    assert isinstance(policy.features_extractor, SmallCNN)  # the config's CNN, not NatureCNN
    assert policy.features_extractor.features_dim == wanted["features_dim"]
    assert (out / "model.zip").stat().st_size < 1_000_000  # the config's promise: under 1 MB


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--algo", "a2c"], "invalid choice"),
        (["--algo", "ppo", "--config", "nope.yaml"], "config file nope.yaml not found"),
        (["--algo", "ppo", "--env", "CTROCT-Goal-v1"], "no shipped config agents/ppo_goal.yaml"),
        (["--algo", "ppo", "--seed", "60000"], "seed must be in [0, 50000)"),
        (["--algo", "ppo", "--resume", "missing.zip"], "checkpoint missing.zip not found"),
    ],
)
def test_bad_training_input_gives_one_clear_line(argv, message, capsys, tmp_path):
    if argv[1] == "a2c":
        with pytest.raises(SystemExit):
            cli.main(["train", *argv])
    else:
        assert cli.main(["train", *argv, "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert message in err[-1]


def test_wrong_env_block_in_config(tmp_path):
    file = tmp_path / "c.yaml"
    file.write_text("CTROCT-Image-v1: {n_envs: 1}\n")
    with pytest.raises(ValueError, match="no block for env 'CTROCT-Coords-v1'"):
        load_config("ppo", "CTROCT-Coords-v1", file)


def test_importing_the_package_and_the_cli_never_imports_torch_or_ray():
    code = (
        "import sys, gymnasium as gym, ctr_oct_env; from ctr_oct_env import cli; "
        "cli.build_parser(); import agents.evaluate, agents.config; "
        "import ctr_oct_env.agents.benchmark, ctr_oct_env.agents.sweep; "
        "import ctr_oct_env.agents.across_runs, ctr_oct_env.agents.distributed; "
        "gym.make('CTROCT-Coords-v1').reset(seed=0); "
        "heavy = [m for m in ('torch', 'stable_baselines3', 'ray', 'rliable', 'optuna') "
        "if m in sys.modules]; assert not heavy, heavy"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_the_native_vector_env_trains_the_same_model_as_in_process_envs(algo, tmp_path):
    from ctr_oct_env.agents.train import train

    native = train(tiny(algo, vec_env="native"), tmp_path / "native", progress_bar=False)
    dummy = train(tiny(algo, vec_env="dummy"), tmp_path / "dummy", progress_bar=False)
    for pa, pb in zip(_params(native, algo), _params(dummy, algo), strict=True):
        np.testing.assert_array_equal(pa, pb)
    assert json.loads((native / "meta.json").read_text())["vec_env"] == "native"


@pytest.mark.parametrize("algo", ["td3", "sac-her"])
def test_td3_and_her_train_on_the_native_vector_env(algo, tmp_path):
    from ctr_oct_env.agents.train import train

    out = train(tiny(algo, vec_env="native"), tmp_path / algo, progress_bar=False)
    meta = json.loads((out / "meta.json").read_text())
    assert meta["vec_env"] == "native" and meta["timesteps"] >= 256
    assert (out / "model.zip").is_file()


@pytest.mark.parametrize("vec_env", ["native", "dummy"])
def test_the_best_model_is_selected_on_the_plain_env(vec_env, tmp_path):
    """A config's truth-using reward wrapper (TrueSuccessBonus) wraps the training envs only:
    the EvalCallback's env rewards as the plain env does, and its VecNormalize statistics
    still sync from the training env."""
    from stable_baselines3.common.vec_env import sync_envs_normalization

    from ctr_oct_env.agents.config import EVAL_CALLBACK_SEED_OFFSET
    from ctr_oct_env.agents.train import _vecnormalize, make_vec, selection_env

    cfg = tiny("ppo", "CTROCT-Coords-v1", vec_env=vec_env)
    assert cfg.wrapper is not None  # the shipped PPO config trains with TrueSuccessBonus
    train_env = _vecnormalize(cfg, make_vec(cfg, 2, 0, None, vec_env), training=True, stats=None)
    eval_env = selection_env(cfg)
    sync_envs_normalization(train_env, eval_env)
    plain = gym.make(cfg.env_id, **cfg.env_kwargs)
    plain.reset(seed=EVAL_CALLBACK_SEED_OFFSET + cfg.seed)
    eval_env.reset()
    rng = np.random.default_rng(0)
    for _ in range(20):
        a = rng.uniform(-1, 1, (1, 2)).astype(np.float32)
        eval_env.step(a)
        _, r_plain, terminated, truncated, _ = plain.step(a[0])
        assert eval_env.get_original_reward()[0] == pytest.approx(r_plain, abs=1e-6)
        if terminated or truncated:
            break
    chain, names = eval_env, []
    while hasattr(chain, "venv"):
        names.append(getattr(chain, "reward_change", type(chain).__name__))
        chain = chain.venv
    inner = chain.envs[0] if hasattr(chain, "envs") else None
    while inner is not None and hasattr(inner, "env"):
        names.append(type(inner).__name__)
        inner = inner.env
    assert "TrueSuccessBonus" not in names
    assert ("plain" in names) == (vec_env == "native")  # it keeps the training chain's depth
    train_env.close()
    eval_env.close()
