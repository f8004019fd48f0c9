"""A trained agent that approaches and a model-less Jacobian step that finishes.

Near the target a coordinate agent's actions are coarse for the tolerance: at ξ = 10 µm PPO's
first tracked error inside ξ lies a few µm inside it, and the tracker's bias then leaves some
true errors outside. The finisher keeps the agent's own moves, as the paper's servo keeps its
probing moves: each executed action a (in units of the action) and the change of the tracked
error it caused, Δe (µm, from two observations), and, once the tracked error is within
``threshold_um``, acts as the servo does::

    a = clip(−gain · Ĵ⁻¹ e, −1, 1),    Ĵ = argmin Σ ‖Δe_k − Ĵ a_k‖²  over the last ``window`` moves

with the agent's action instead while fewer than two moves are known or cond(Ĵ) exceeds
``max_condition`` (the moves do not span both inputs). Ĵ (µm per unit action) is refitted after
every move, its own steps included (a Broyden-like update in least squares).

It never lands from afar. The episode ends at the first tracked error within ξ, and the
tracker's bias (a few µm, varying with the pose) then decides whether the true error is within
too: a move that lands just inside ξ from far away fails often, one that lands deep inside from
close by does not. So a move that Ĵ predicts to end within :data:`STANDOFF` · ξ of the target,
the agent's or its own, from farther than :data:`REACH` · ξ, is aimed instead at the point
:data:`STANDOFF` · ξ short of the target along the error (``e`` above replaced by
``e − STANDOFF · ξ · e/‖e‖``); from within :data:`REACH` · ξ it aims at the target. ξ is the
task's (``env.unwrapped.task.tolerance_um``, or the observed one of a tolerance-conditioned
observation, entry 9). It reads the Coords observation only (the tracked error, entries 4-5, in
µm by the device's constants): no simulator truth. The settings (``finish`` of a training
config's ``ctr_oct`` block, defaults :data:`FINISH_DEFAULTS`) were chosen on tuning seeds; the
agent trains as it would without it (its checkpoint is selected without it too), and the
evaluation harness runs the saved model with the finisher when its ``meta.json`` carries the
block.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ctr_oct_env.agents.residual import rows

# chosen on tuning seeds (500,000-500,099, ξ = 10 µm) over the five precision-benchmark PPO runs
FINISH_DEFAULTS: dict[str, float] = {"threshold_um": 60.0, "gain": 1.0, "window": 8,
                                     "max_condition": 50.0}  # fmt: skip
_LIMITS = {"threshold_um": (0.0, 1000.0), "gain": (0.0, 2.0), "window": (2, 100),
           "max_condition": (1.0, 1e6)}  # fmt: skip
# the stand-off landing (units of ξ), chosen on tuning seeds (500,000-500,199, ξ = 10 µm) over
# the five precision-benchmark PPO runs: 2 / 3 against 2.5 / 3.5 and none (docs/agents.md)
STANDOFF, REACH = 2.0, 3.0
VERSION = 2  # of the finisher's behaviour; 2: the stand-off landing (a benchmark re-evaluates)


def versions() -> dict[str, int]:
    """The policy mechanisms' versions a published figure records (ctr_oct_env.publish) and
    ``ctr-oct report --check`` compares: the finisher's."""
    return {"finisher": VERSION}


def finish_settings(block: Any) -> dict[str, float]:
    """A config's ``finish`` block with its defaults, validated (ValueError naming the key)."""
    if block is True:
        block = {}
    if not isinstance(block, dict):
        raise ValueError(f"finish must be a mapping {sorted(FINISH_DEFAULTS)} or true, got "
                         f"{block!r}")  # fmt: skip
    unknown = sorted(set(block) - set(FINISH_DEFAULTS))
    if unknown:
        raise ValueError(f"finish: unknown key(s) {unknown}; allowed: {sorted(FINISH_DEFAULTS)}")
    out = {**FINISH_DEFAULTS, **block}
    for key, (lo, hi) in _LIMITS.items():
        v = out[key]
        if isinstance(v, bool) or not isinstance(v, int | float) or not lo < v <= hi:
            raise ValueError(f"finish.{key} {v!r}: a number in ({lo:g}, {hi:g}]")
    out["window"] = int(out["window"])
    return out


class JacobianFinish:
    """``agent`` (an SB3-style ``predict`` on CTROCT-Coords observations) with the finisher (see
    the module doc), one controller per row of a batch."""

    batch_invariant = True  # each row its own history; the agent is called row by row

    def __init__(self, agent: Any, env: Any, settings: dict[str, Any]) -> None:
        u = env.unwrapped
        self.agent = agent
        self.settings = finish_settings(settings)
        # µm per unit of the observation's normalized error (entries 4-5)
        self.half_um = np.array([u.width_px / 2.0 * u.pixel_size_um[0],
                                 u.height_px / 2.0 * u.pixel_size_um[1]])  # fmt: skip
        self.tolerance_um = float(u.task.tolerance_um)  # ξ when the observation does not say
        self._rows: list[dict[str, Any]] = []

    def _row(self, i: int) -> dict[str, Any]:
        while len(self._rows) <= i:
            self._rows.append({"moves": [], "last": None})
        return self._rows[i]

    def predict(self, observation: np.ndarray, state: Any = None,
                episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, None]:  # fmt: skip
        batch, starts, single = rows(observation, episode_start)
        starts = np.ones(len(batch), bool) if starts is None else starts
        out = np.empty((len(batch), 2), np.float32)
        for i, row in enumerate(batch):
            out[i] = self._act(i, row, bool(starts[i]), deterministic)
        return (out[0] if single else out), None

    def executed(self, action: np.ndarray, row: int = 0) -> None:
        """The env executed ``action`` on ``row`` in place of this controller's last output (a
        DAgger student drove, agents.distill): the next Jacobian fit sees the move made."""
        mem = self._row(row)
        if mem["last"] is not None:
            a = np.clip(np.asarray(action, np.float64).reshape(-1), -1.0, 1.0)
            mem["last"] = (a, mem["last"][1])

    def _act(self, i: int, obs: np.ndarray, start: bool, deterministic: bool) -> np.ndarray:
        mem = self._row(i)
        e = obs[4:6].astype(np.float64) * self.half_um  # the tracked error, µm
        if start:
            mem["moves"], mem["last"] = [], None
        elif mem["last"] is not None:
            a_prev, e_prev = mem["last"]
            mem["moves"] = [*mem["moves"], (a_prev, e - e_prev)][-self.settings["window"]:]
        jac = self._jacobian(mem["moves"])
        xi = self._tolerance(obs)
        if jac is not None and np.linalg.norm(e) < self.settings["threshold_um"]:
            a = self._step(jac, e, xi)  # the finishing step; the agent is not asked (no state)
        else:
            a, _ = self.agent.predict(obs[None], deterministic=deterministic)
            a = np.clip(np.asarray(a, np.float64).reshape(-1), -1.0, 1.0)
            if jac is not None and np.linalg.norm(e + jac @ a) < STANDOFF * xi:
                a = self._step(jac, e, xi)  # the agent's move would land from afar
        mem["last"] = (a, e)
        return a.astype(np.float32)

    def _step(self, jac: np.ndarray, e: np.ndarray, xi: float) -> np.ndarray:
        """The servo's step towards the target, or towards the stand-off point from afar."""
        distance = float(np.linalg.norm(e))
        aim = e if distance <= REACH * xi else e - STANDOFF * xi * e / distance
        return np.clip(-self.settings["gain"] * np.linalg.solve(jac, aim), -1.0, 1.0)

    def _tolerance(self, obs: np.ndarray) -> float:
        """ξ (µm): the observed one (entry 9, log10(ξ / 10 µm)) or the task's."""
        return 10.0 * 10.0 ** float(obs[9]) if obs.shape[0] > 9 else self.tolerance_um

    def _jacobian(self, moves: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray | None:
        """Ĵ (2 × 2, µm per unit action) of the moves, None if they do not determine it."""
        if len(moves) < 2:
            return None
        actions = np.array([m[0] for m in moves])
        changes = np.array([m[1] for m in moves])
        fit, *_ = np.linalg.lstsq(actions, changes, rcond=None)  # changes ≈ actions @ fit
        jac = fit.T
        if not np.all(np.isfinite(jac)) or np.linalg.cond(jac) > self.settings["max_condition"]:
            return None
        return jac
