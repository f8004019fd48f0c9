"""Training-only wrappers (the policy's observations are unchanged; rewards may use ground truth).

:class:`TrueSuccessBonus` withholds the env's success bonus when the episode ends "reached" on the
*tracked* error but the *true* error is outside ξ (``info["is_success"]`` is false): a reward
shaped with the simulator's truth, in training only (:data:`USES_TRUTH`; every use of the truth
in training is listed in docs/agents.md, "Ground truth in training"). The policy still sees only
the tracker's observation; evaluation and model selection run on the plain env.
:class:`BenchTimeCost` charges a 3-D step its bench time, the second cost the 3-D evaluation
reports (the bench's own stage motion and acquisition time, not the truth).

A config names it the way rl-zoo3 does, in the env's block:
``env_wrapper: ctr_oct_env.agents.wrappers.TrueSuccessBonus`` (``ctr-oct train`` and
``python -m rl_zoo3.train`` both read it); the short name ``true_success`` of older configs
(``ctr_oct.wrapper``) is still accepted.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

import gymnasium as gym


def withheld_bonus(info: dict[str, Any], success_bonus: float) -> float:
    """The bonus to take back from a step: its "reached" was not a true success."""
    return success_bonus if info.get("reason") == "reached" and not info["is_success"] else 0.0


class TrueSuccessBonus(gym.Wrapper):
    """Subtract ``task.success_bonus`` from a "reached" step that is not a true success."""

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        reward -= withheld_bonus(info, self.env.unwrapped.config.task.success_bonus)
        return obs, reward, terminated, truncated, info


class BenchTimeCost(gym.Wrapper):
    """Subtract ``cost_per_s`` × the step's bench time (``info["bench_s"]``: stage motion and
    acquisition on the instrument, s) from the reward of a 3-D env.

    The env's reward counts iterations (a penalty per step on the error); the 3-D evaluation
    also counts bench time, which the slow out-of-plane stage dominates (a full step of ρ2 costs
    about half a second). At 1 per s a full ρ2 step costs about what 500 µm of error costs in
    one step: the agent moves that stage when the out-of-plane error needs it, not by habit.
    """

    cost_per_s: float = 1.0

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward - self.cost_per_s * float(info["bench_s"]), terminated, truncated, info


def vec_true_success_bonus(venv: Any) -> Any:
    """:class:`TrueSuccessBonus` on an SB3 ``VecEnv`` (the native vector env's adapter)."""
    bonus = venv.get_attr("config")[0].task.success_bonus
    return _vec_reward_wrapper(venv, lambda info: -withheld_bonus(info, bonus), "TrueSuccessBonus")


def vec_bench_time_cost(venv: Any) -> Any:
    """:class:`BenchTimeCost` on an SB3 ``VecEnv`` (the native vector env's adapter)."""
    cost = BenchTimeCost.cost_per_s
    return _vec_reward_wrapper(venv, lambda info: -cost * float(info["bench_s"]), "BenchTimeCost")


def _vec_reward_wrapper(venv: Any, change: Any, name: str) -> Any:
    """``venv`` with ``change(info)`` added to each env's reward (the info of the step it ends);
    ``name``: the wrapper it is the vector form of (its ``reward_change``)."""
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class VecRewardChange(VecEnvWrapper):
        reward_change = name

        def reset(self) -> Any:
            return self.venv.reset()

        def step_wait(self) -> Any:
            obs, rewards, dones, infos = self.venv.step_wait()
            for i, info in enumerate(infos):
                rewards[i] += change(info)
            return obs, rewards, dones, infos

    return VecRewardChange(venv)


def vec_plain(venv: Any) -> Any:
    """The env's own rewards, standing where a truth-using wrapper's vector form stands in a
    training env's chain (SB3 syncs VecNormalize statistics level by level)."""
    return _vec_reward_wrapper(venv, lambda info: 0.0, "plain")


WRAPPERS: dict[str, str] = {"true_success": f"{__name__}.TrueSuccessBonus"}
# Wrappers whose reward reads the simulator's truth: training only, never on the env a model is
# evaluated or selected on (BenchTimeCost reads the bench's own motion and acquisition time).
USES_TRUTH: frozenset[str] = frozenset({f"{__name__}.TrueSuccessBonus"})
VECTOR_FORMS: dict[str, Any] = {  # a wrapper's form for the native vector env's SB3 adapter
    f"{__name__}.TrueSuccessBonus": vec_true_success_bonus,
    f"{__name__}.BenchTimeCost": vec_bench_time_cost,
}


def wrapper_path(name: str | None) -> str | None:
    """The dotted class path of a config's wrapper (a short name or ``module.Class``)."""
    if name is None:
        return None
    if name in WRAPPERS:
        return WRAPPERS[name]
    if "." not in name:
        raise ValueError(f"unknown wrapper {name!r}; use {list(WRAPPERS)} or module.Class")
    return name


def wrapper_class(name: str | None) -> type[gym.Wrapper] | None:
    """The wrapper class of a config's ``env_wrapper`` (None: no wrapper)."""
    path = wrapper_path(name)
    if path is None:
        return None
    module, _, attr = path.rpartition(".")
    try:
        cls = getattr(import_module(module), attr)
    except (ImportError, AttributeError) as err:
        raise ValueError(f"env_wrapper {path!r} cannot be imported: {err}") from None
    if not (isinstance(cls, type) and issubclass(cls, gym.Wrapper)):
        raise ValueError(f"env_wrapper {path!r} is not a gymnasium.Wrapper subclass")
    return cls
