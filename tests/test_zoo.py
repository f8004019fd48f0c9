"""rl-zoo3 trains every shipped config, ``ctr-oct evaluate`` loads its runs with their statistics.

Each shipped config is trained by ``python -m rl_zoo3.train`` on a hundred-odd steps (the
config's own keys; only the sizes that make a run short are overridden), as a new user would
run it; ``ctr-oct train`` reads the same keys (``tests/test_agents.py`` trains them all).
"""

from __future__ import annotations

import importlib.util
import json
import pickle
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import ctr_oct_env
from ctr_oct_env import cli
from ctr_oct_env.agents.config import load_config, zoo_literal
from ctr_oct_env.agents.loading import build_policy, resolve_policy

if importlib.util.find_spec("rl_zoo3") is None:  # not imported here: on import it replaces
    pytest.skip("rl_zoo3 is not installed", allow_module_level=True)  # gymnasium's TimeLimit
CONFIGS = Path(__file__).resolve().parents[1] / "configs" / "agents"
TINY = {  # file: (zoo algo, env id, -params that make it short)
    "ppo_coords.yaml": ("ppo", "CTROCT-Coords-v1", ["n_steps:64", "batch_size:64"]),
    "sac_coords.yaml": ("sac", "CTROCT-Coords-v1", ["learning_starts:64"]),
    "td3_coords.yaml": ("td3", "CTROCT-Coords-v1", ["learning_starts:64"]),
    "sac_her_goal.yaml": ("sac", "CTROCT-Goal-v1", ["learning_starts:64"]),
    "ppo_image.yaml": ("ppo", "CTROCT-Image-v1", ["n_steps:32", "batch_size:64"]),
}


def zoo_train(file: Path, algo: str, env_id: str, params: list[str], logs: Path) -> Path:
    """A tiny ``python -m rl_zoo3.train`` run of ``file``; returns its run folder."""
    argv = [
        sys.executable, "-m", "rl_zoo3.train", "--algo", algo, "--env", env_id,
        "--gym-packages", "ctr_oct_env", "-conf", str(file), "-n", "128", "--seed", "0",
        "--eval-freq", "-1", "--vec-env", "dummy", "--log-folder", str(logs), "-params", *params,
    ]  # fmt: skip
    done = subprocess.run(argv, capture_output=True, text=True, timeout=300, cwd=logs)
    assert done.returncode == 0, done.stderr[-3000:]
    runs = sorted((logs / algo).glob(f"{env_id}_*"))
    assert runs, done.stdout[-2000:]
    return runs[-1]


@pytest.fixture(scope="module")
def ppo_run(tmp_path_factory) -> Path:
    logs = tmp_path_factory.mktemp("zoo")
    algo, env_id, params = TINY["ppo_coords.yaml"]
    return zoo_train(CONFIGS / "ppo_coords.yaml", algo, env_id, params, logs)


@pytest.mark.parametrize("name", [n for n in TINY if n != "ppo_coords.yaml"])
@pytest.mark.slow
def test_every_shipped_config_trains_under_rl_zoo3(name, tmp_path) -> None:
    algo, env_id, params = TINY[name]
    run = zoo_train(CONFIGS / name, algo, env_id, params, tmp_path)
    assert (run / f"{env_id}.zip").is_file()
    spec = resolve_policy(str(run))
    env = gym.make(env_id)
    policy = build_policy(spec, env)
    obs, _ = env.reset(seed=1_000_000)
    action, _ = policy.predict(obs)
    assert env.action_space.contains(np.asarray(action, dtype=np.float32))
    if name == "ppo_image.yaml":
        from ctr_oct_env.agents.policies import SmallCNN

        assert isinstance(policy.model.policy.features_extractor, SmallCNN)
    if name == "sac_her_goal.yaml":  # trained with the HER buffer the config names
        with zipfile.ZipFile(run / f"{env_id}.zip") as zf:
            buffer = json.loads(zf.read("data"))["replay_buffer_class"]
        assert ".her." in buffer["__module__"], buffer


def test_zoo_run_evaluates_with_its_statistics(ppo_run, tmp_path, capsys) -> None:
    stats = ppo_run / "CTROCT-Coords-v1" / "vecnormalize.pkl"
    assert stats.is_file()
    spec = resolve_policy(str(ppo_run))
    assert spec.stats == stats and spec.meta["algo"] == "ppo"
    env = gym.make("CTROCT-Coords-v1")
    policy = build_policy(spec, env)
    with stats.open("rb") as f:
        saved = pickle.load(f)
    np.testing.assert_array_equal(policy.obs_normalizer.obs_rms.mean, saved.obs_rms.mean)
    assert saved.obs_rms.count > 100  # statistics of the 128 training steps, not fresh ones
    obs, _ = env.reset(seed=1_000_000)
    expected, _ = policy.model.predict(saved.normalize_obs(obs), deterministic=True)
    np.testing.assert_array_equal(policy.predict(obs)[0], expected)
    argv = ["evaluate", "--policies", str(ppo_run), "--episodes", "2", "--nominal-only",
            "--no-progress", "--out", str(tmp_path / "eval")]  # fmt: skip
    assert cli.main(argv) == 0
    assert "| CTROCT-Coords-v1_1 |" in capsys.readouterr().out


def test_zoo_run_without_its_statistics_is_refused(ppo_run, tmp_path, capsys) -> None:
    run = tmp_path / ppo_run.name
    shutil.copytree(ppo_run, run)
    shutil.copy(run / "CTROCT-Coords-v1.zip", run / "best_model.zip")
    best = ["evaluate", "--policies", str(run / "best_model.zip"), "--out", str(tmp_path / "e")]
    assert cli.main(best) == 2
    assert "keeps only the final model's VecNormalize statistics" in capsys.readouterr().err
    (run / "CTROCT-Coords-v1" / "vecnormalize.pkl").unlink()
    assert cli.main(["evaluate", "--policies", str(run), "--out", str(tmp_path / "e")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "refusing to evaluate it without its statistics" in err[0]


def test_ctr_oct_train_reads_the_keys_rl_zoo3_reads(tmp_path) -> None:
    ppo = load_config("ppo", "CTROCT-Coords-v1")
    assert ppo.wrapper == "ctr_oct_env.agents.wrappers.TrueSuccessBonus"
    assert ppo.env_kwargs == {"task": "xy"}
    her = load_config("sac-her", "CTROCT-Goal-v1")
    assert her.hyperparameters["replay_buffer_class"] == "HerReplayBuffer"
    assert her.hyperparameters["replay_buffer_kwargs"]["copy_info_dict"] is True
    pixel = load_config("ppo", "CTROCT-Image-v1")
    assert pixel.policy == "ctr_oct_env.agents.policies.SmallCNNPolicy"
    parsed = zoo_literal("dict(net_arch=[64, 64], activation_fn=nn.ReLU)", "policy_kwargs")
    assert parsed == {"net_arch": [64, 64], "activation_fn": "relu"}
    with pytest.raises(ValueError, match="policy_kwargs: cannot read"):
        zoo_literal("__import__('os').system('true')", "policy_kwargs")
    file = tmp_path / "zoo.yaml"
    file.write_text(
        "CTROCT-Coords-v1:\n  policy: MlpPolicy\n"
        "  normalize: dict(norm_obs=True, norm_reward=False)\n"
        "  policy_kwargs: dict(net_arch=[32], activation_fn=nn.Tanh)\n"
        "  env_wrapper: ctr_oct_env.agents.wrappers.TrueSuccessBonus\n"
    )
    cfg = load_config("ppo", "CTROCT-Coords-v1", file)
    assert cfg.normalize == {"norm_obs": True, "norm_reward": False}
    assert cfg.hyperparameters["policy_kwargs"] == {"net_arch": [32], "activation_fn": "tanh"}
    again = tmp_path / "again.yaml"
    again.write_text(cfg.to_zoo_yaml())  # what a run folder's config.yaml holds
    assert load_config("ppo", "CTROCT-Coords-v1", again) == cfg
    shipped = Path(ctr_oct_env.__file__).parent / "models" / "ppo_coords" / "config.yaml"
    old = load_config("ppo", "CTROCT-Coords-v1", shipped)  # the older ctr_oct.wrapper form
    assert old.wrapper == ppo.wrapper and old.env_kwargs == {"task": "xy"}
