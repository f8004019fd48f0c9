"""A shipped model's check: its first claimed episodes, action by action, replayable on any CPU.

A neural policy's float32 output differs in its last bits between CPUs (other BLAS and oneDNN
kernels), and a closed loop turns such a difference into another trajectory: a shipped model's
claimed episodes cannot be replayed bit for bit on another machine. What survives a last-bit
difference is the open loop. The simulator under the recorded actions gives the recorded
episode (it is deterministic by construction), and on the observations it gives, the policy
must return the recorded actions within :data:`ACTION_ATOL` (a last-bit difference moves an
action by about 1e-6; another model, or another observation, moves it by far more).

:func:`record_check` runs the closed loop and records it (``ctr-oct claim`` writes it into
``meta.json["claimed"]["check"]``, with the machine it ran on); :func:`replay_check` replays it
open loop. ``tests/test_claims.py`` replays every shipped model so, and checks that the closed
loop repeats exactly on the machine that runs the tests.
"""

from __future__ import annotations

import platform
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from ctr_oct_env.registration import latest

# Largest |policy action - recorded action| accepted in an open-loop replay, in the action
# space's units ([-1, 1]): 1,000 times a float32 last-bit difference, 0.1 % of the range.
ACTION_ATOL = 1e-3


def machine() -> dict[str, str]:
    """The CPU and the numeric libraries a check was recorded with (for the reader)."""
    import torch

    cpu = platform.processor() or platform.machine()
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file():
        names = [ln.split(":", 1)[1].strip() for ln in cpuinfo.read_text().splitlines()
                 if ln.startswith("model name")]  # fmt: skip
        cpu = names[0] if names else cpu
    return {"cpu": cpu, "torch": torch.__version__, "numpy": np.__version__}


def _outcome(seed: int, steps: int, info: dict[str, Any]) -> dict[str, Any]:
    return {"seed": seed, "success": bool(info["is_success"]), "steps": steps,
            "final_error_um": float(info["error_um"])}  # fmt: skip


def _action(policy: Any, obs: Any, first: bool) -> np.ndarray:
    action, _ = policy.predict(obs, episode_start=np.array([first]), deterministic=True)
    return np.asarray(action, dtype=np.float32).reshape(-1)


def record_check(env: gym.Env, policy: Any, seeds: list[int]) -> dict[str, Any]:
    """The closed-loop episodes of ``policy`` from ``seeds``: outcomes and every action (each
    float32 component written as its shortest decimal, which reads back as the same float32)."""
    episodes = []
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        actions: list[list[float]] = []
        done, info = False, {}
        while not done:
            action = _action(policy, obs, not actions)
            actions.append([float(str(a)) for a in action])
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
        episodes.append({**_outcome(seed, len(actions), info), "actions": actions})
    check = {f"{k}s" if k == "seed" else k: [e[k] for e in episodes]
             for k in ("seed", "success", "steps", "final_error_um", "actions")}  # fmt: skip
    return {**check, "recorded_on": machine()}


def replay_check(env: gym.Env, policy: Any, check: dict[str, Any]) -> dict[str, Any]:
    """Replay ``check`` open loop: the outcome of each episode under its recorded actions
    (``ended``: the episode ended at its last recorded action, not before nor after), and the
    largest deviation of the policy's actions from the recorded ones."""
    outcomes, deviation = [], 0.0
    for seed, actions in zip(check["seeds"], check["actions"], strict=True):
        obs, _ = env.reset(seed=seed)
        steps, done, info = 0, False, {}
        for recorded in np.asarray(actions, dtype=np.float32):
            if done:
                break
            deviation = max(deviation, float(np.abs(_action(policy, obs, steps == 0)
                                                    - recorded).max()))  # fmt: skip
            obs, _, terminated, truncated, info = env.step(recorded)
            steps, done = steps + 1, terminated or truncated
        ended = done and steps == len(actions)
        outcomes.append({**_outcome(seed, steps, info), "ended": ended})
    return {"outcomes": outcomes, "max_action_deviation": deviation}


def model_env(folder: str | Path) -> tuple[gym.Env, Any]:
    """(the default env of the id a model folder observes, at the latest version, observing ξ
    if the model was trained to; the model as a policy on it)."""
    from ctr_oct_env.agents.loading import build_policy, observed_config, resolve_policy

    spec = resolve_policy(str(folder))
    env = gym.make(latest(spec.env_id))
    config = observed_config(spec, env.unwrapped.config)
    if config is not env.unwrapped.config:  # a tolerance-conditioned agent: the env tells ξ
        env = gym.make(latest(spec.env_id), config=config)
    return env, build_policy(spec, env)
