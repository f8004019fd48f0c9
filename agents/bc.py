"""Behaviour cloning from a demonstration dataset (:mod:`ctr_oct_env.agents.dataset`).

A small MLP maps the observation (a flat Box: CTROCT-Coords-v1's) to the demonstrator's action,
trained with mean squared error. The result, :class:`BCPolicy`, has stable-baselines3's
``predict``, so the evaluation harness runs it like any other policy::

    from ctr_oct_env.agents import bc, dataset
    from ctr_oct_env.evaluation import run_seeds

    policy = bc.train(dataset.load("ctroct/coords/servo-v0", "datasets"), epochs=20)
    policy.save("runs/bc_servo")
    outcomes = run_seeds(env, bc.BCPolicy.load("runs/bc_servo"), seeds, "bc")

``ctr-oct dataset ... --bc FOLDER`` records a dataset and trains and saves the policy in one go.
The folder holds ``bc.json`` (sizes, normalization, provenance) and ``weights.pt`` (a state
dict, read back with ``torch.load(weights_only=True)``: no unpickling of code).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

CONFIG_FILE = "bc.json"
WEIGHTS_FILE = "weights.pt"


def _mlp(obs_dim: int, act_dim: int, hidden: tuple[int, ...]) -> Any:
    import torch.nn as nn

    layers: list[Any] = []
    size = obs_dim
    for width in hidden:
        layers += [nn.Linear(size, width), nn.Tanh()]
        size = width
    layers += [nn.Linear(size, act_dim)]
    return nn.Sequential(*layers)


def dataset_arrays(dataset: Any) -> tuple[np.ndarray, np.ndarray]:
    """(observations, actions) of every step of a Minari dataset: each action with the
    observation it was taken on (an episode's last observation has none)."""
    obs, actions = [], []
    for episode in dataset.iterate_episodes():
        if isinstance(episode.observations, dict):
            raise ValueError("behaviour cloning here reads flat (Box) observations, not a Dict")
        obs.append(np.asarray(episode.observations[:-1], dtype=np.float32))
        actions.append(np.asarray(episode.actions, dtype=np.float32))
    if not obs:
        raise ValueError("the dataset has no episodes")
    return np.concatenate(obs), np.concatenate(actions)


class BCPolicy:
    """An MLP policy ``observation -> action`` with SB3's ``predict`` (stateless, deterministic).

    Observations are standardized with the training set's mean and deviation, and actions are
    clipped to the action space's bounds.
    """

    batch_invariant = True  # rows are independent: the batched harness may call it once

    def __init__(self, net: Any, config: dict[str, Any]) -> None:
        self.net = net.eval()
        self.config = config
        self._mean = np.asarray(config["obs_mean"], dtype=np.float32)
        self._std = np.asarray(config["obs_std"], dtype=np.float32)
        self._low = np.asarray(config["action_low"], dtype=np.float32)
        self._high = np.asarray(config["action_high"], dtype=np.float32)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        import torch

        obs = np.asarray(observation, dtype=np.float32)
        single = obs.ndim == 1
        x = (obs.reshape(1, -1) if single else obs) - self._mean
        with torch.no_grad():
            action = self.net(torch.from_numpy(x / self._std)).numpy()
        action = np.clip(action, self._low, self._high)
        return (action[0] if single else action), None

    def save(self, folder: str | os.PathLike) -> Path:
        """Write ``bc.json`` and ``weights.pt`` into ``folder`` (created); returns it."""
        import torch

        path = Path(folder)
        path.mkdir(parents=True, exist_ok=True)
        torch.save(self.net.state_dict(), path / WEIGHTS_FILE)
        (path / CONFIG_FILE).write_text(json.dumps(self.config, indent=2) + "\n")
        return path

    @classmethod
    def load(cls, folder: str | os.PathLike) -> BCPolicy:
        """The policy :meth:`save` wrote into ``folder``."""
        import torch

        path = Path(folder)
        if not (path / CONFIG_FILE).is_file():
            raise FileNotFoundError(f"no {CONFIG_FILE} in {path}: not a behaviour-cloning folder")
        config = json.loads((path / CONFIG_FILE).read_text())
        net = _mlp(config["obs_dim"], config["act_dim"], tuple(config["hidden"]))
        net.load_state_dict(torch.load(path / WEIGHTS_FILE, map_location="cpu", weights_only=True))
        return cls(net, config)


def train(
    dataset: Any,
    epochs: int = 20,
    hidden: tuple[int, ...] = (64, 64),
    lr: float = 1e-3,
    batch_size: int = 256,
    seed: int = 0,
) -> BCPolicy:
    """Fit a :class:`BCPolicy` to a Minari dataset (MSE on the actions, Adam, ``epochs`` passes
    over the shuffled steps)."""
    import torch

    if epochs < 1:
        raise ValueError("--bc-epochs must be at least 1")
    obs, actions = dataset_arrays(dataset)
    space = dataset.action_space
    mean, std = obs.mean(axis=0), obs.std(axis=0) + 1e-6
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    net = _mlp(obs.shape[1], actions.shape[1], tuple(hidden))
    optimizer = torch.optim.Adam(net.parameters(), lr=lr)
    x = torch.from_numpy((obs - mean) / std)
    y = torch.from_numpy(actions)
    for _ in range(epochs):
        order = torch.from_numpy(rng.permutation(len(x)))
        for start in range(0, len(x), batch_size):
            rows = order[start : start + batch_size]
            loss = torch.nn.functional.mse_loss(net(x[rows]), y[rows])
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
    metadata = dict(dataset.storage.metadata)
    config = {
        "obs_dim": int(obs.shape[1]),
        "act_dim": int(actions.shape[1]),
        "hidden": list(hidden),
        "obs_mean": mean.tolist(),
        "obs_std": std.tolist(),
        "action_low": np.asarray(space.low, dtype=np.float32).tolist(),
        "action_high": np.asarray(space.high, dtype=np.float32).tolist(),
        "epochs": epochs,
        "lr": lr,
        "batch_size": batch_size,
        "seed": seed,
        "steps": len(x),
        "dataset_id": metadata.get("dataset_id"),
        "demonstrator": metadata.get("policy"),
        "env_id": metadata.get("env_id"),
    }
    return BCPolicy(net, config)
