"""Shared by the 3-D benches: run one episode of a 3-D env with a policy or random actions."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np


def run_episode(env: gym.Env, seed: int, act: Callable[[np.ndarray, bool], np.ndarray],
                on_step: Callable[[dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """One episode from ``env.reset(seed=seed)``; ``act(obs, first)`` gives the action.

    Returns the last info with ``steps`` added.
    """
    obs, info = env.reset(seed=seed)
    first, done, steps = True, False, 0
    while not done:
        obs, _, terminated, truncated, info = env.step(act(obs, first))
        first, done, steps = False, terminated or truncated, steps + 1
        if on_step is not None:
            on_step(info)
    return {**info, "steps": steps}
