"""The paper's model-less OCT visual servo as a policy, plus the field's usual improvements.

Baran et al., Section III Remark 1 and Section IV: the 2 × 2 image Jacobian Ĵ of the tip with
respect to (α3, ρ2 = ρ3) is estimated from probing moves of each joint from the start pose
(several series averaged); then each iteration commands Δq = −λ Ĵ⁻¹ (s − s*) until ‖e‖ ≤ ξ
(in the 1-D protocols, the error along the tested axis). The policy sees only the observation
an agent gets from ``CTROCT-Coords-v1`` (tracked tip and target) and the device's known
constants (image size, pixel size, action scaling), never simulator internals.

Options, each compared in ``ctr-oct servo --table2``:

- ``broyden``: rank-one Broyden update of Ĵ (Jägersand, Fuentes & Nelson, ICRA 1997) over the
  secant of the moves since the last update, taken once that baseline exceeds
  ``broyden_min_move`` (actions) and ``broyden_min_motion_px`` (image) so stage quantization,
  backlash and tracking noise do not dominate it; an update that would flip the sign of det Ĵ
  is skipped, and the servo re-probes when cond(Ĵ) degrades;
- ``adaptive_gain``: λ(‖e‖) = (λ0 − λ∞)·exp(−λ'0·‖e‖/(λ0 − λ∞)) + λ∞ (Kermorgant & Chaumette
  2014; ViSP's ``vpAdaptiveGain``), with ‖e‖ in µm, λ∞ = ``gain`` (far from the target) and
  λ0 = min(``adaptive_gain_ratio`` · ``gain``, 1) (at the target).

The policy has the stable-baselines3 ``predict`` shape and keeps one controller state per
vectorized env, so it runs in the same evaluation code as any agent.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from pydantic import Field

from ctr_oct_env.config import StrictModel

Phase = Literal["probe", "servo", "done", "stopped"]


class ServoConfig(StrictModel):
    """Gains, tolerance and probing of the visual servo (units in the names)."""

    gain: float = Field(0.1, gt=0, le=1, description="λ of Δq = −λ Ĵ⁻¹ e")
    tolerance_um: float = Field(30.0, gt=0, description="ξ: stop when ‖e‖ ≤ ξ, µm")
    task: Literal["x", "y", "xy"] = "xy"
    probe_alpha3_rad: float = Field(0.02, gt=0, description="probing move of α3, rad")
    probe_rho_m: float = Field(50e-6, gt=0, description="probing move of ρ2 = ρ3, m")
    probe_series: int = Field(2, ge=1, le=10, description="series of ± moves averaged")
    max_condition: float = Field(200.0, gt=1, description="re-probe above this cond(Ĵ)")
    max_reprobes: int = Field(2, ge=0, description="then stop with a reason")
    broyden: bool = False
    broyden_min_move: float = Field(0.3, gt=0, description="secant baseline ‖Σ Δa‖, actions")
    broyden_min_motion_px: float = Field(3.0, gt=0, description="secant baseline ‖Σ Δs‖, px")
    adaptive_gain: bool = False
    adaptive_gain_ratio: float = Field(4.0, ge=1, description="λ0 / λ∞ of the adaptive gain")
    gain_slope_per_um: float = Field(0.01, gt=0, description="λ'0, 1/µm")


@dataclass(frozen=True)
class DeviceConstants:
    """What the bench knows without a model: image geometry and the action scaling."""

    width_px: int
    height_px: int
    pixel_size_um: tuple[float, float]
    max_delta: tuple[float, float]  # (rad, m) per unit action

    @classmethod
    def from_env(cls, env: Any) -> DeviceConstants:
        cfg = env.unwrapped.config if hasattr(env, "unwrapped") else env.get_attr("config")[0]
        h, w = cfg.sim.imaging.shape
        return cls(w, h, cfg.sim.imaging.pixel_size_um, cfg.step)


@dataclass
class _Controller:
    """State of one env's servo: the probing schedule, Ĵ (px per unit action), last move."""

    phase: Phase = "probe"
    schedule: list[np.ndarray] = field(default_factory=list)
    deltas: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)
    jacobian: np.ndarray | None = None
    last_s: np.ndarray | None = None
    last_action: np.ndarray | None = None
    probe_scale: float = 1.0
    reprobes: int = 0
    probe_steps: int = 0
    reason: str | None = None
    secant_ds: np.ndarray = field(default_factory=lambda: np.zeros(2))  # px since last update
    secant_da: np.ndarray = field(default_factory=lambda: np.zeros(2))  # actions since then


class VisualServoPolicy:
    """Model-less image-based visual servo with an SB3-style ``predict``."""

    batch_invariant = True  # one controller per row: a batched call gives each row's own action
    n_actions = 2  # (Δα3, Δρ); the 3-D servo (baselines/servo3d.py) has one per actuated input

    def __init__(self, config: ServoConfig, device: DeviceConstants) -> None:
        self.config = config
        self.device = device
        self._controllers: list[_Controller] = []
        self._mask = np.array([config.task != "y", config.task != "x"], dtype=float)
        self._um_per_px = np.asarray(device.pixel_size_um, dtype=np.float64)

    @classmethod
    def from_env(cls, env: Any, **config: Any) -> VisualServoPolicy:
        return cls(ServoConfig(**config), DeviceConstants.from_env(env))

    # -- SB3 interface --
    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        """Actions for a batch (n_envs, 9) or a single (9,) Coords observation.

        ``episode_start`` (one bool per env, as SB3's evaluation passes it) restarts that env's
        controller, probing included; ``None`` continues every controller (call :meth:`reset`
        between episodes then). ``state`` and ``deterministic`` are accepted for SB3
        compatibility; the servo is deterministic.
        """
        obs = np.asarray(observation, dtype=np.float64)
        single = obs.ndim == 1
        obs = obs.reshape(-1, obs.shape[-1])
        n = obs.shape[0]
        if len(self._controllers) != n:
            self._controllers = [self._new_controller() for _ in range(n)]
        starts = np.zeros(n, bool) if episode_start is None else np.asarray(episode_start, bool)
        starts = np.broadcast_to(starts.reshape(-1), (n,))
        actions = np.zeros((n, self.n_actions), dtype=np.float32)
        for i in range(n):
            if starts[i]:
                self._controllers[i] = self._new_controller()
            actions[i] = self._act(self._controllers[i], obs[i])
        return (actions[0] if single else actions), None

    def reset(self) -> None:
        self._controllers = []

    def probing(self) -> np.ndarray:
        """Per env of the last batch: whether its controller is probing (its command a probing
        move, or none while it re-probes)."""
        return np.array([c.phase == "probe" for c in self._controllers], dtype=bool)

    def executed(self, actions: np.ndarray) -> None:
        """The actions the envs executed, where they are not the commands of the last
        :meth:`predict` (a residual agent's sum): each controller learns from its env's move."""
        rows = np.asarray(actions, dtype=np.float32).reshape(len(self._controllers), -1)
        for c, a in zip(self._controllers, rows, strict=True):
            own = c.last_action
            if own is not None and not np.array_equal(own.astype(np.float32), a):
                c.last_action = a.astype(np.float64)

    def row(self, i: int) -> VisualServoPolicy:
        """A copy of env ``i``'s controller alone: a look ahead that leaves this one as it is."""
        ghost = copy.copy(self)
        ghost._controllers = [copy.deepcopy(self._controllers[i])]
        return ghost

    def status(self, i: int = 0) -> dict[str, Any]:
        """Phase, probing steps, Ĵ and stop reason of env ``i`` (for reports)."""
        c = self._controllers[i]
        return {
            "phase": c.phase,
            "probe_steps": c.probe_steps,
            "jacobian": c.jacobian,
            "reason": c.reason,
        }

    # -- one controller --
    def _new_controller(self, scale: float = 1.0, reprobes: int = 0) -> _Controller:
        c = _Controller(probe_scale=scale, reprobes=reprobes)
        c.schedule = self._probe_schedule(scale)
        return c

    def _probe_schedule(self, scale: float) -> list[np.ndarray]:
        """± moves of each joint, in units of the action, repeated ``probe_series`` times."""
        cfg, dev = self.config, self.device
        a = min(scale * cfg.probe_alpha3_rad / dev.max_delta[0], 1.0)
        r = min(scale * cfg.probe_rho_m / dev.max_delta[1], 1.0)
        series = [np.array([a, 0.0]), np.array([-a, 0.0]), np.array([0.0, r]), np.array([0.0, -r])]
        return [m for _ in range(cfg.probe_series) for m in series]

    def _features(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Tracked tip s and target s* in px from the normalized Coords observation."""
        size = np.array([self.device.width_px, self.device.height_px], dtype=np.float64)
        return (obs[0:2] + 1.0) * size / 2.0, (obs[2:4] + 1.0) * size / 2.0

    def _act(self, c: _Controller, obs: np.ndarray) -> np.ndarray:
        s, target = self._features(obs)
        if c.last_s is not None and c.last_action is not None:
            self._learn(c, s - c.last_s, c.last_action)
        action = self._next_action(c, s, target)
        c.last_s, c.last_action = s, action
        return action.astype(np.float32)

    def _learn(self, c: _Controller, ds_px: np.ndarray, da: np.ndarray) -> None:
        if c.phase == "probe":
            c.deltas.append((ds_px, da))
        elif c.phase == "servo" and self.config.broyden and c.jacobian is not None:
            c.secant_ds, c.secant_da = c.secant_ds + ds_px, c.secant_da + da
            self._broyden(c)

    def _broyden(self, c: _Controller) -> None:
        ds, da = c.secant_ds, c.secant_da
        cfg = self.config
        if (
            np.linalg.norm(da) < cfg.broyden_min_move
            or np.linalg.norm(ds) < cfg.broyden_min_motion_px
        ):
            return
        c.secant_ds, c.secant_da = np.zeros(2), np.zeros(2)
        updated = c.jacobian + np.outer(ds - c.jacobian @ da, da) / (da @ da)
        if np.sign(np.linalg.det(updated)) != np.sign(np.linalg.det(c.jacobian)):
            return  # a secant through quantization steps or backlash, not the plant
        c.jacobian = updated
        if _condition(c.jacobian) > cfg.max_condition:
            self._reprobe(c, "Broyden update degraded cond(Ĵ)")

    def _next_action(self, c: _Controller, s: np.ndarray, target: np.ndarray) -> np.ndarray:
        if c.phase == "probe":
            if c.schedule:
                c.probe_steps += 1
                return c.schedule.pop(0)
            self._estimate(c)
        zero = np.zeros(self.n_actions)
        if c.phase != "servo":
            return zero
        e, e_um = self._error(s, target)
        if e_um <= self.config.tolerance_um:
            c.phase, c.reason = "done", "reached"
            return zero
        action = -self._gain(e_um) * self._solve(c.jacobian, e)
        if not np.all(np.isfinite(action)):
            c.phase, c.reason = "stopped", "non-finite command"
            return zero
        return np.clip(action, -1.0, 1.0)

    def _error(self, s: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, float]:
        """The error s − s* in the units of Ĵ (px, the task's axes) and its norm in µm."""
        e_px = (s - target) * self._mask
        return e_px, float(np.linalg.norm(e_px * self._um_per_px))

    @staticmethod
    def _solve(jacobian: np.ndarray, e: np.ndarray) -> np.ndarray:
        """Ĵ⁻¹ e (Ĵ square and, by the condition guard, well conditioned)."""
        return np.linalg.solve(jacobian, e)

    def _estimate(self, c: _Controller) -> None:
        """Ĵ columns: average of Δs / Δa over the probing moves of each joint."""
        cols = []
        for j in range(self.n_actions):
            moves = [(ds, da[j]) for ds, da in c.deltas if da[j] != 0.0]
            cols.append(np.mean([ds / daj for ds, daj in moves], axis=0))
        jac = np.column_stack(cols)
        cond = _condition(jac)
        if cond <= self.config.max_condition:
            c.jacobian, c.phase = jac, "servo"
        else:
            self._reprobe(c, f"ill-conditioned Ĵ (cond {cond:.3g})")

    def _reprobe(self, c: _Controller, why: str) -> None:
        if c.reprobes >= self.config.max_reprobes:
            c.phase, c.reason = "stopped", why
            return
        fresh = self._new_controller(scale=c.probe_scale * 2.0, reprobes=c.reprobes + 1)
        fresh.probe_steps = c.probe_steps
        c.__dict__.update(fresh.__dict__)

    def _gain(self, e_um: float) -> float:
        cfg = self.config
        if not cfg.adaptive_gain:
            return cfg.gain
        l0, linf = min(cfg.adaptive_gain_ratio * cfg.gain, 1.0), cfg.gain
        if l0 == linf:
            return l0
        return (l0 - linf) * np.exp(-cfg.gain_slope_per_um * e_um / (l0 - linf)) + linf


def _condition(jac: np.ndarray) -> float:
    """2-norm condition number; inf for a singular or non-finite matrix (no warnings)."""
    if not np.all(np.isfinite(jac)):
        return float("inf")
    sv = np.linalg.svd(jac, compute_uv=False)
    return float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")
