"""Residual RL on the servo: the agent adds a learned correction to the servo's command.

The executed action of a residual agent (Johannink et al., 2019, "Residual Reinforcement Learning
for Robot Control"; Silver et al., 2018, "Residual Policy Learning") is::

    a = clip(a_servo + scale · m · a_agent, −1, 1),    m = 0 while the servo probes, else 1

``a_servo`` is the model-less servo's command (``servo-tuned`` by default,
:mod:`ctr_oct_env.baselines.servos`) and ``a_agent`` the agent's output in [−1, 1]. The
correction is held off while the servo probes: its Jacobian is the mean of single-joint moves,
and a correction would move both joints at once. The servo learns (probing, Broyden) from the
executed action, not from its own command. The agent observes the env's observation, the
servo's command and whether it probes (CTROCT-Coords: 9 + 2 + 1 = 12 entries). The servo reads
only the env's observation, so nothing here uses the simulator's truth.

A training config names it in its ``ctr_oct`` block, ``residual: {servo: servo-tuned,
scale: 0.5}``; ``ctr-oct train`` then trains on :class:`ResidualVecEnv` and the evaluation
harness runs the saved model as a :class:`ResidualPolicy` (``meta.json`` carries the block).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from ctr_oct_env.baselines.servos import SERVOS, make_servo

RESIDUAL_DEFAULTS: dict[str, Any] = {"servo": "servo-tuned", "scale": 0.5}


def rows(observation: Any, episode_start: Any) -> tuple[np.ndarray, np.ndarray | None, bool]:
    """A policy's input as rows: (observations (n, d) float32, episode starts (n,) or None,
    whether one observation came without a batch axis)."""
    obs = np.asarray(observation, np.float32)
    starts = None if episode_start is None else np.asarray(episode_start, bool).reshape(-1)
    return obs.reshape(-1, obs.shape[-1]), starts, obs.ndim == 1


def residual_settings(block: Any) -> dict[str, Any]:
    """A config's ``residual`` block with its defaults, validated (ValueError naming the key)."""
    if not isinstance(block, dict):
        raise ValueError(f"residual must be a mapping {{servo, scale}}, got {block!r}")
    unknown = sorted(set(block) - set(RESIDUAL_DEFAULTS))
    if unknown:
        raise ValueError(f"residual: unknown key(s) {unknown}; allowed: {list(RESIDUAL_DEFAULTS)}")
    out = {**RESIDUAL_DEFAULTS, **block}
    if out["servo"] not in SERVOS:
        raise ValueError(f"residual.servo {out['servo']!r}: choose from {list(SERVOS)}")
    scale = out["scale"]
    if isinstance(scale, bool) or not isinstance(scale, int | float) or not 0.0 < scale <= 2.0:
        raise ValueError(f"residual.scale {scale!r}: a number in (0, 2] (units of the action)")
    out["scale"] = float(scale)
    return out


def augmented_space(space: gym.spaces.Box, n_actions: int) -> gym.spaces.Box:
    """The agent's observation space: the env's, the servo's command (n_actions) and the probing
    flag (0 or 1)."""
    low = np.concatenate([space.low, -np.ones(n_actions), [0.0]]).astype(np.float32)
    high = np.concatenate([space.high, np.ones(n_actions), [1.0]]).astype(np.float32)
    return gym.spaces.Box(low, high, dtype=np.float32)


class ResidualCore:
    """The servo beside the agent, for a batch of envs: commands, flags and executed actions."""

    def __init__(self, env: Any, servo: str, scale: float) -> None:
        self.servo = make_servo(servo, env)
        self.scale = scale
        self.base = np.zeros((0, self.servo.n_actions), np.float32)
        self.probing = np.zeros(0, bool)

    def observe(self, obs: np.ndarray, starts: np.ndarray | None) -> np.ndarray:
        """The agent's observations for the batch ``obs`` (``starts``: first step of an episode
        per env; None: every env goes on); the servo takes its step here."""
        self.base, _ = self.servo.predict(obs, episode_start=starts)
        self.probing = self.servo.probing()
        return self._augment(obs, self.base, self.probing)

    def peek(self, obs: np.ndarray, i: int) -> np.ndarray:
        """The agent's observation of env ``i``'s ``obs`` (one row) without moving its servo
        controller (a terminal observation, which SB3 bootstraps the value from)."""
        ghost = self.servo.row(i)
        base, _ = ghost.predict(np.asarray(obs)[None])
        return self._augment(np.asarray(obs)[None], base, ghost.probing())[0]

    def execute(self, correction: np.ndarray) -> np.ndarray:
        """The executed actions of the batch: the servo's commands plus the agent's correction."""
        mask = (~self.probing).astype(np.float32)[:, None]
        action = np.clip(self.base + self.scale * mask * np.asarray(correction, np.float32), -1, 1)
        self.servo.executed(action)
        return action.astype(np.float32)

    @staticmethod
    def _augment(obs: np.ndarray, base: np.ndarray, probing: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, np.float32).reshape(len(base), -1)
        return np.concatenate([obs, base, probing[:, None].astype(np.float32)], axis=1)


class ResidualPolicy:
    """A trained residual agent as a policy with an SB3 ``predict`` (the evaluation's form)."""

    # the servo takes the batch (one controller per row), the agent each row alone (torch rounds
    # batches of different sizes differently), so a row's actions do not depend on the others
    batch_invariant = True

    def __init__(self, agent: Any, env: Any, settings: dict[str, Any]) -> None:
        self.agent = agent
        self.core = ResidualCore(env, settings["servo"], settings["scale"])

    def predict(self, observation: np.ndarray, state: Any = None,
                episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, None]:  # fmt: skip
        batch, starts, single = rows(observation, episode_start)
        seen = self.core.observe(batch, starts)  # None: every controller goes on
        correction = np.concatenate([
            np.asarray(self.agent.predict(row[None], deterministic=deterministic)[0]).reshape(1, -1)
            for row in seen
        ])  # fmt: skip
        action = self.core.execute(correction)
        return (action[0] if single else action), None


def residual_vec_env(venv: Any, env: Any, settings: dict[str, Any]) -> Any:
    """``venv`` (an SB3 VecEnv) with the agent acting as the servo's residual; ``env``: a single
    env of the same config (the servo's device constants and ξ)."""
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class ResidualVecEnv(VecEnvWrapper):
        """The SB3 VecEnv the residual agent trains on (see the module docstring)."""

        def __init__(self) -> None:
            self.core = ResidualCore(env, settings["servo"], settings["scale"])
            space = augmented_space(venv.observation_space, self.core.servo.n_actions)
            super().__init__(venv, observation_space=space)

        def reset(self) -> np.ndarray:
            obs = self.venv.reset()
            return self.core.observe(obs, np.ones(self.num_envs, bool))

        def step_async(self, actions: np.ndarray) -> None:
            self.venv.step_async(self.core.execute(actions))

        def step_wait(self) -> tuple[Any, np.ndarray, np.ndarray, list[dict[str, Any]]]:
            obs, rewards, dones, infos = self.venv.step_wait()
            for i in np.flatnonzero(dones):
                if "terminal_observation" in infos[i]:
                    infos[i]["terminal_observation"] = self.core.peek(
                        infos[i]["terminal_observation"], i
                    )
            return self.core.observe(obs, np.asarray(dones, bool)), rewards, dones, infos

    return ResidualVecEnv()
