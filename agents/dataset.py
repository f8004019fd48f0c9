"""Demonstration datasets: episodes of any policy the harness loads, as a Minari dataset.

``ctr-oct dataset --policy servo --episodes 100 --out datasets`` plays the policy (a servo
variant, a shipped agent by name or a model folder, see :mod:`ctr_oct_env.agents.loading`) on
the id it observes (or ``--env``) from the **validation** seeds (:mod:`ctr_oct_env.seeds`; the
test seeds stay reserved for the published figures), stepping it as the evaluation harness does,
and writes the episodes with :class:`minari.DataCollector` under the output folder. The dataset's
metadata names the policy, the env id with its version, the seed split and seeds, and the
recorded episodes' success rate. The episodes are handed to Minari as episode buffers
(:func:`minari.create_dataset_from_buffers`: the same files a :class:`minari.DataCollector`
writes, without its ``jax`` dependency). Nothing touches the network: the folder is Minari's
local datasets root while writing and loading (:func:`load`).

Minari is the optional ``data`` extra: ``pip install -e ".[data]"``.
"""

from __future__ import annotations

import contextlib
import os
import re
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from ctr_oct_env.registration import latest

SEED_SPLIT = "validation"


def _minari() -> Any:
    try:
        import minari
    except ImportError as err:  # the optional extra
        raise ValueError(
            'datasets need the optional "data" extra: pip install "ctr-oct-env[data]" '
            '(from a checkout: pip install -e ".[data]")'
        ) from err
    return minari


@contextlib.contextmanager
def datasets_root(folder: str | os.PathLike) -> Iterator[Path]:
    """Minari's local datasets root (``MINARI_DATASETS_PATH``) set to ``folder`` for the block."""
    path = Path(folder).resolve()
    path.mkdir(parents=True, exist_ok=True)
    before = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(path)
    try:
        yield path
    finally:
        if before is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = before


def default_dataset_id(policy: str, env_id: str) -> str:
    """``ctroct/<env>/<policy>-v0``, e.g. ``ctroct/coords/servo-v0`` (Minari's id syntax)."""
    env = re.sub(r"-v\d+$", "", env_id).removeprefix("CTROCT").strip("-").lower() or "env"
    name = re.sub(r"[^a-z0-9]+", "-", Path(policy.rstrip("/")).name.lower()).strip("-")
    return f"ctroct/{re.sub(r'[^a-z0-9]+', '-', env)}/{name or 'policy'}-v0"


def _action(space: gym.Space, action: Any) -> np.ndarray:
    """The action the env applies, as the space's dtype (out-of-range components clipped, as the
    env clips them), so the dataset holds what was done."""
    a = np.asarray(action, dtype=space.dtype).reshape(space.shape)
    return np.clip(a, space.low, space.high) if isinstance(space, gym.spaces.Box) else a


def record(
    policy: str,
    episodes: int,
    out: str | os.PathLike,
    env_id: str | None = None,
    dataset_id: str | None = None,
    max_episode_steps: int | None = None,
    say: Callable[[str], None] | None = None,
) -> Any:
    """Record ``episodes`` episodes of ``policy`` on ``env_id`` (default: the id it observes) as
    the Minari dataset ``dataset_id`` under ``out``; returns the :class:`minari.MinariDataset`."""
    from ctr_oct_env.agents.loading import build_policy, resolve_policy
    from ctr_oct_env.seeds import split_seeds

    minari = _minari()
    if episodes < 1:
        raise ValueError("--episodes must be at least 1")
    if max_episode_steps is not None and max_episode_steps < 1:
        raise ValueError("--max-episode-steps must be at least 1")
    spec = resolve_policy(policy)
    env_id = env_id or latest(spec.env_id)
    dataset_id = dataset_id or default_dataset_id(spec.name, env_id)
    seeds = split_seeds(SEED_SPLIT, episodes)
    kwargs = {} if max_episode_steps is None else {"max_episode_steps": max_episode_steps}
    if (Path(out) / dataset_id).exists():
        raise ValueError(f"dataset {dataset_id} already exists in {out}")
    env = gym.make(env_id, **kwargs)
    try:
        actor = build_policy(spec, env)
        buffers, successes = [], []
        for i, seed in enumerate(seeds):
            buffer, success = _episode(env, actor, seed, i, minari)
            buffers.append(buffer)
            successes.append(success)
            if say is not None:
                say(f"seed {seed}: {len(buffer)} steps, {'success' if success else 'no success'}")
        # a local dataset: no permalink nor contact e-mail (Minari warns of both)
        with datasets_root(out), warnings.catch_warnings():
            warnings.filterwarnings("ignore", r"`(code_permalink|author_email)` is set")
            dataset = minari.create_dataset_from_buffers(
                dataset_id=dataset_id,
                buffer=buffers,
                env=env,
                eval_env=env_id,
                algorithm_name=spec.name,
                author="ctr-oct dataset",
                description=f"{episodes} episodes of policy {spec.name} on {env_id}, from "
                f"the {SEED_SPLIT} seeds {seeds[0]}..{seeds[-1]} (ctr_oct_env.seeds).",
                jpeg_encoding=False,  # image observations kept exactly (JPEG is lossy)
            )
    finally:
        env.close()
    dataset.storage.update_metadata(
        {
            "policy": spec.name,
            "policy_source": policy,
            "env_id": env_id,
            "seed_split": SEED_SPLIT,
            "seeds": seeds,
            "successes": int(sum(successes)),
            "success_rate": float(np.mean(successes)),
            "max_episode_steps": env.spec.max_episode_steps if env.spec else None,
        }
    )
    return dataset


def _stack(items: list[Any]) -> Any:
    """Per-step observations or actions as one array per leaf (a Dict space's: a dict)."""
    if isinstance(items[0], dict):
        return {k: _stack([x[k] for x in items]) for k in items[0]}
    return np.stack([np.asarray(x) for x in items])


def _episode(env: gym.Env, policy: Any, seed: int, index: int, minari: Any) -> tuple[Any, bool]:
    """One episode stepped as :func:`ctr_oct_env.evaluation.run_episode` steps it: its Minari
    episode buffer (observations, one more than actions) and its success."""
    if hasattr(policy, "reset"):
        policy.reset()
    obs, info = env.reset(seed=seed)
    observations, actions, rewards, terminations, truncations = [obs], [], [], [], []
    first = True
    while True:
        action, _ = policy.predict(obs, episode_start=np.array([first]), deterministic=True)
        first = False
        action = _action(env.action_space, action)
        obs, reward, terminated, truncated, info = env.step(action)
        observations.append(obs)
        actions.append(action)
        rewards.append(float(reward))
        terminations.append(bool(terminated))
        truncations.append(bool(truncated))
        if terminated or truncated:
            break
    buffer = minari.data_collector.EpisodeBuffer(
        id=index,
        seed=seed,
        observations=_stack(observations),
        actions=_stack(actions),
        rewards=rewards,
        terminations=terminations,
        truncations=truncations,
        infos={},
    )
    return buffer, bool(info["is_success"])


def load(dataset_id: str, folder: str | os.PathLike) -> Any:
    """The local dataset ``dataset_id`` under ``folder`` (never downloads)."""
    minari = _minari()
    with datasets_root(folder):
        return minari.load_dataset(dataset_id, download=False)


def metadata(dataset: Any) -> dict[str, Any]:
    """The dataset's metadata (Minari's keys and the ones :func:`record` adds)."""
    return dict(dataset.storage.metadata)
