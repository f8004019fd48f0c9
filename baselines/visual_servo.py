"""The paper's model-less OCT visual servo as a policy, for a plane and a volume, plus the
field's usual improvements.

Baran et al., Section III Remark 1 and Section IV: the image Jacobian Ĵ of the tracked tip with
respect to the actuated inputs is estimated from probing moves of each input from the start pose
(several series averaged); then each iteration commands Δa = −λ Ĵ⁺ (s − s*) until ‖e‖ ≤ ξ (in
the 1-D protocols, the error along the tested axis). One controller serves k inputs and m
features; what differs between a plane and a volume is data, a :class:`Device`:

- a plane (``CTROCT-Coords-v1``): m = 2 features in px (image X, Y), k = 2 inputs, the paper's
  (α3, ρ2 = ρ3), Ĵ 2 × 2 px per unit action, probed in joint units (``probe_alpha3_rad``,
  ``probe_rho_m``) as in the paper;
- a volume (``CTROCT3D-Coords-v1``): m = 3 features in µm (image X, Y, plane normal), k inputs
  (three by default), Ĵ 3 × k µm per unit action, probed by ``probe_action`` of the action on
  every input (the inputs differ in units; the registry's volume servos set it).

Ĵ⁺ is Ĵ⁻¹ (``np.linalg.solve``) for a square Ĵ and the pseudo-inverse otherwise (k > m: the
least-norm command). The servo sees only the Coords observation an agent gets and the device's
known constants (image size, pixel size, the volume's half depth, the action scaling), never
simulator internals.

Options, each compared in ``ctr-oct servo --table2``:

- ``broyden``: rank-one Broyden update of Ĵ (Jägersand, Fuentes & Nelson, ICRA 1997) over the
  secant of the moves since the last update, taken once that baseline exceeds
  ``broyden_min_move`` (actions) and ``broyden_min_motion_px`` (features) so stage quantization,
  backlash and tracking noise do not dominate it; for a square Ĵ an update that would flip the
  sign of det Ĵ is skipped (a non-square Ĵ has no determinant: that guard is skipped, the
  condition guard remains), and the servo re-probes when cond(Ĵ) degrades;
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

from ctr_oct_env.config import ConfigError, StrictModel
from ctr_oct_env.joints import paper_inputs

Phase = Literal["probe", "servo", "done", "stopped"]
AXES = "xyz"  # the features' names, in the observation's order


class ServoConfig(StrictModel):
    """Gains, tolerance and probing of the visual servo (units in the names)."""

    gain: float = Field(0.1, gt=0, le=1, description="λ of Δa = −λ Ĵ⁺ e")
    tolerance_um: float = Field(30.0, gt=0, description="ξ: stop when ‖e‖ ≤ ξ, µm")
    task: Literal["x", "y", "z", "xy", "xyz"] | None = Field(
        None, description="the features servoed; None: all (xy in a plane, xyz in a volume)"
    )
    probe_action: float | None = Field(
        None, gt=0, le=1, description="probing move of every input, fraction of |a| = 1; "
        "None: the paper's joint moves below (the paper's inputs α3, ρ2 = ρ3 only)",
    )  # fmt: skip
    probe_alpha3_rad: float = Field(0.02, gt=0, description="probing move of α3, rad")
    probe_rho_m: float = Field(50e-6, gt=0, description="probing move of ρ2 = ρ3, m")
    probe_series: int = Field(2, ge=1, le=10, description="series of ± moves averaged")
    max_condition: float = Field(200.0, gt=1, description="re-probe above this cond(Ĵ)")
    max_reprobes: int = Field(2, ge=0, description="then stop with a reason")
    broyden: bool = False
    broyden_min_move: float = Field(0.3, gt=0, description="secant baseline ‖Σ Δa‖, actions")
    broyden_min_motion_px: float = Field(
        3.0, gt=0, description="secant baseline ‖Σ Δs‖ in the features' units (px in a plane, "
        "µm in a volume)",
    )  # fmt: skip
    adaptive_gain: bool = False
    adaptive_gain_ratio: float = Field(4.0, ge=1, description="λ0 / λ∞ of the adaptive gain")
    gain_slope_per_um: float = Field(0.01, gt=0, description="λ'0, 1/µm")


@dataclass(frozen=True)
class Device:
    """What the bench knows without a model: how a Coords observation maps to the m features,
    their size, and the k inputs' action scaling.

    The tip is s = (obs[:m] + offset) · scale and the target s* = (obs[m:2m] + offset) · scale,
    in feature units (px in a plane, µm in a volume); ``unit_um`` is the µm of one feature unit
    (the error's norm, compared with ξ, is in µm). ``max_delta`` is the paper's inputs'
    (α3 rad, ρ2 = ρ3 m) increment at |a| = 1, which the paper's probing moves in joint units
    need; None where the inputs are other ones (probe with ``probe_action`` then).
    """

    offset: tuple[float, ...]
    scale: tuple[float, ...]
    unit_um: tuple[float, ...]
    n_inputs: int
    max_delta: tuple[float, ...] | None = None

    @property
    def n_features(self) -> int:
        return len(self.scale)

    @classmethod
    def plane(cls, width_px: int, height_px: int, pixel_size_um: tuple[float, float],
              max_delta: tuple[float, ...] | None) -> Device:  # fmt: skip
        """A B-scan's: px from the normalized image coordinates, the paper's two inputs."""
        return cls((1.0, 1.0), (width_px / 2.0, height_px / 2.0), tuple(pixel_size_um), 2,
                   max_delta)  # fmt: skip

    @classmethod
    def volume(cls, width_px: int, height_px: int, pixel_size_um: tuple[float, float],
               volume_half_um: float, n_inputs: int,
               max_delta: tuple[float, ...] | None = None) -> Device:  # fmt: skip
        """A C-scan's: µm from the field's centre and the plane (the observation spans the half
        field and ± ``volume_half_um``), ``n_inputs`` inputs."""
        half = (width_px / 2.0 * pixel_size_um[0], height_px / 2.0 * pixel_size_um[1],
                volume_half_um)  # fmt: skip
        return cls((0.0, 0.0, 0.0), half, (1.0, 1.0, 1.0), n_inputs, max_delta)

    @classmethod
    def from_env(cls, env: Any) -> Device:
        """The device of a plane's or a volume's Coords env, or of a VecEnv of one (its first)."""
        config, joints = env_attr(env, "config"), env_attr(env, "joints")
        h, w = config.sim.imaging.shape
        px = tuple(config.sim.imaging.pixel_size_um)
        if not config.volume:
            return cls.plane(w, h, px, tuple(config.step))
        paper = tuple(joints.inputs) == paper_inputs(config.sim.robot.n_tubes)
        step = tuple(float(d) for d in joints.scale) if paper else None
        return cls.volume(w, h, px, config.task.volume_half_um, joints.k, step)


def env_attr(env: Any, name: str) -> Any:
    """``name`` of an env (under its wrappers) or of the first env of a VecEnv (SB3's, or a
    Gymnasium vector env)."""
    if hasattr(env, "get_attr"):
        return env.get_attr(name)[0]
    env = env.unwrapped
    return getattr(env.envs[0] if hasattr(env, "envs") else env, name)


DeviceConstants = Device.plane  # for one version: a plane's Device (width, height, px, max_delta)


@dataclass
class _Controller:
    """State of one env's servo: the probing schedule, Ĵ (feature units per unit action), the
    last move and the Broyden secant (features, actions) since the last update."""

    secant_ds: np.ndarray
    secant_da: np.ndarray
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


class VisualServoPolicy:
    """Model-less image-based visual servo over k inputs with an SB3-style ``predict``."""

    batch_invariant = True  # one controller per row: a batched call gives each row's own action

    def __init__(self, config: ServoConfig, device: Device) -> None:
        m = device.n_features
        axes = AXES[:m] if config.task is None else config.task
        if not set(axes) <= set(AXES[:m]):
            raise ConfigError(f"task {config.task!r}: this device's features are "
                              f"{AXES[:m]!r}")  # fmt: skip
        if config.probe_action is None and device.max_delta is None:
            raise ConfigError("probe_action None probes the paper's inputs (α3, ρ2 = ρ3) in "
                              f"joint units; this device's {device.n_inputs} inputs are other "
                              "ones: give probe_action (a fraction of |a| = 1)")  # fmt: skip
        self.config = config
        self.device = device
        self.n_actions = device.n_inputs
        self._controllers: list[_Controller] = []
        self._mask = np.array([a in axes for a in AXES[:m]], dtype=float)
        self._offset = np.asarray(device.offset, dtype=np.float64)
        self._scale = np.asarray(device.scale, dtype=np.float64)
        self._unit_um = np.asarray(device.unit_um, dtype=np.float64)

    @classmethod
    def from_env(cls, env: Any, **config: Any) -> VisualServoPolicy:
        """The servo of ``config`` (:class:`ServoConfig` fields) for ``env``'s device."""
        return cls(ServoConfig(**config), Device.from_env(env))

    # -- SB3 interface --
    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        """Actions (n_envs, k) for a batch (n_envs, n_obs) or (k,) for a single Coords
        observation.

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
        """Phase, probing steps, Ĵ (m × k) and stop reason of env ``i`` (for reports)."""
        c = self._controllers[i]
        return {
            "phase": c.phase,
            "probe_steps": c.probe_steps,
            "jacobian": c.jacobian,
            "reason": c.reason,
        }

    # -- one controller --
    def _new_controller(self, scale: float = 1.0, reprobes: int = 0) -> _Controller:
        c = _Controller(np.zeros(self.device.n_features), np.zeros(self.n_actions),
                        probe_scale=scale, reprobes=reprobes)  # fmt: skip
        c.schedule = self._probe_schedule(scale)
        return c

    def _probe_schedule(self, scale: float) -> list[np.ndarray]:
        """± moves of each input in turn, in units of the action, ``probe_series`` times."""
        cfg, dev = self.config, self.device
        if cfg.probe_action is None:  # the paper's: joint moves over each input's |a| = 1 step
            joint = (cfg.probe_alpha3_rad, cfg.probe_rho_m)
            sizes = [min(scale * p / d, 1.0) for p, d in zip(joint, dev.max_delta, strict=True)]
        else:
            sizes = [min(scale * cfg.probe_action, 1.0)] * self.n_actions
        series = []
        for j, size in enumerate(sizes):
            for signed in (size, -size):
                move = np.zeros(self.n_actions)
                move[j] = signed
                series.append(move)
        return [m for _ in range(cfg.probe_series) for m in series]

    def _features(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Tracked tip s and target s* in feature units (px or µm) from the observation."""
        m = self.device.n_features
        tip, target = obs[0:m], obs[m : 2 * m]
        return (tip + self._offset) * self._scale, (target + self._offset) * self._scale

    def _act(self, c: _Controller, obs: np.ndarray) -> np.ndarray:
        s, target = self._features(obs)
        if c.last_s is not None and c.last_action is not None:
            self._learn(c, s - c.last_s, c.last_action)
        action = self._next_action(c, s, target)
        c.last_s, c.last_action = s, action
        return action.astype(np.float32)

    def _learn(self, c: _Controller, ds: np.ndarray, da: np.ndarray) -> None:
        if c.phase == "probe":
            c.deltas.append((ds, da))
        elif c.phase == "servo" and self.config.broyden and c.jacobian is not None:
            c.secant_ds, c.secant_da = c.secant_ds + ds, c.secant_da + da
            self._broyden(c)

    def _broyden(self, c: _Controller) -> None:
        ds, da = c.secant_ds, c.secant_da
        cfg = self.config
        if (
            np.linalg.norm(da) < cfg.broyden_min_move
            or np.linalg.norm(ds) < cfg.broyden_min_motion_px
        ):
            return
        c.secant_ds, c.secant_da = np.zeros_like(ds), np.zeros_like(da)
        updated = c.jacobian + np.outer(ds - c.jacobian @ da, da) / (da @ da)
        square = updated.shape[0] == updated.shape[1]  # a non-square Ĵ has no det to guard
        if square and np.sign(np.linalg.det(updated)) != np.sign(np.linalg.det(c.jacobian)):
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
        """The error s − s* in the units of Ĵ (the task's features) and its norm in µm."""
        e = (s - target) * self._mask
        return e, float(np.linalg.norm(e * self._unit_um))

    @staticmethod
    def _solve(jacobian: np.ndarray, e: np.ndarray) -> np.ndarray:
        """Ĵ⁺ e: Ĵ⁻¹ e for a square Ĵ (well conditioned, by the condition guard), else the
        pseudo-inverse's (k > m: the least-norm command)."""
        if jacobian.shape[0] == jacobian.shape[1]:
            return np.linalg.solve(jacobian, e)
        return np.linalg.pinv(jacobian) @ e

    def _estimate(self, c: _Controller) -> None:
        """Ĵ columns: average of Δs / Δa over the probing moves of each input."""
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
