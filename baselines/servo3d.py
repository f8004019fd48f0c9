"""The paper's model-less servo generalised to 3-D: probing moves on every actuated input,
Ĵ of size 3 × k (µm of tracked tip motion per unit action), Δa = −λ Ĵ⁺ (s − s*) until
‖s − s*‖ ≤ ξ, with the 2-D servo's guards (re-probe at a larger amplitude when cond(Ĵ)
exceeds ``max_condition``, at most ``max_reprobes`` times, then stop with a reason; stop on a
non-finite command) and its optional adaptive gain.

s and s* are the tracked tip and the target in µm (image X, image Y, plane normal), read from
the ``CTROCT3D-Coords-v1`` observation with the device's known constants (image size, pixel
size, the volume's half depth): no simulator internals. Ĵ⁺ is the Moore-Penrose pseudo-inverse
(the inverse for k = 3; the least-norm command for k > 3).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from pydantic import Field, model_validator

from ctr_oct_env.baselines.visual_servo import ServoConfig, VisualServoPolicy

__all__ = ["Device3D", "Servo3DConfig", "VisualServo3DPolicy"]


class Servo3DConfig(ServoConfig):
    """:class:`ServoConfig` with probing as a fraction of the action (inputs differ in units)."""

    probe_action: float = Field(0.5, gt=0, le=1, description="probing move, fraction of |a| = 1")
    probe_series: int = Field(1, ge=1, le=10, description="series of ± moves averaged")

    @model_validator(mode="after")
    def _no_broyden(self) -> Servo3DConfig:
        if self.broyden:
            raise ValueError("broyden: not available for the 3-D servo (probing Jacobian only)")
        return self


@dataclass(frozen=True)
class Device3D:
    """What the bench knows: image geometry, the volume's half depth, the number of inputs."""

    width_px: int
    height_px: int
    pixel_size_um: tuple[float, float]
    volume_half_um: float
    n_inputs: int

    @classmethod
    def from_env(cls, env: Any) -> Device3D:
        u = env.unwrapped
        return cls(u.width_px, u.height_px, tuple(u.config.sim.imaging.pixel_size_um),
                   u.config.task.volume_half_um, u.joints.k)  # fmt: skip


class VisualServo3DPolicy(VisualServoPolicy):
    """Model-less 3-D visual servo with an SB3-style ``predict`` (observations of the 3-D
    Coords env, one controller per vectorized env)."""

    def __init__(self, config: Servo3DConfig, device: Device3D) -> None:
        super().__init__(config, device)  # type: ignore[arg-type]
        self.n_actions = device.n_inputs
        half = np.array([device.width_px / 2.0 * device.pixel_size_um[0],
                         device.height_px / 2.0 * device.pixel_size_um[1],
                         device.volume_half_um])  # fmt: skip
        self._half_um = half

    @classmethod
    def from_env(cls, env: Any, **config: Any) -> VisualServo3DPolicy:
        return cls(Servo3DConfig(**config), Device3D.from_env(env))

    def _probe_schedule(self, scale: float) -> list[np.ndarray]:
        a = min(scale * self.config.probe_action, 1.0)
        eye = np.eye(self.n_actions) * a
        series = [sign * eye[j] for j in range(self.n_actions) for sign in (1.0, -1.0)]
        return [m for _ in range(self.config.probe_series) for m in series]

    def _features(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Tracked tip and target in µm (centre of the field, plane) from the observation."""
        return obs[0:3] * self._half_um, obs[3:6] * self._half_um

    def _error(self, s: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, float]:
        e_um = s - target
        return e_um, float(np.linalg.norm(e_um))

    @staticmethod
    def _solve(jacobian: np.ndarray, e: np.ndarray) -> np.ndarray:
        """Ĵ⁺ e: the inverse for k = 3, the least-norm command for k > 3."""
        return np.linalg.pinv(jacobian) @ e
