"""The volume's names of the one servo (:mod:`ctr_oct_env.baselines.visual_servo`), for one
version: :class:`~ctr_oct_env.baselines.visual_servo.VisualServoPolicy` with a volume's
:class:`~ctr_oct_env.baselines.visual_servo.Device` serves ``CTROCT3D-Coords-v1`` (probing on
every input, Ĵ 3 × k µm per unit action, Ĵ⁺ e), and the registry
(:mod:`ctr_oct_env.baselines.servos`) sets the volume servos' probing explicitly
(:data:`~ctr_oct_env.baselines.servos.VOLUME_PROBING`).
"""

from __future__ import annotations

from typing import Any

from pydantic import Field

from ctr_oct_env.baselines.servos import VOLUME_PROBING
from ctr_oct_env.baselines.visual_servo import Device, ServoConfig, VisualServoPolicy

__all__ = ["Device3D", "Servo3DConfig", "VisualServo3DPolicy"]

Device3D = Device.volume  # for one version: a volume's Device (width, height, px, half, k)


class Servo3DConfig(ServoConfig):
    """:class:`ServoConfig` with the volume's probing defaults (:data:`VOLUME_PROBING`), for one
    version: use ``ServoConfig(**VOLUME_PROBING, ...)``."""

    probe_action: float | None = Field(
        VOLUME_PROBING["probe_action"], gt=0, le=1, description="probing move, fraction of |a| = 1"
    )
    probe_series: int = Field(
        VOLUME_PROBING["probe_series"], ge=1, le=10, description="series of ± moves averaged"
    )


class VisualServo3DPolicy(VisualServoPolicy):
    """The one servo, built by :meth:`from_env` with :class:`Servo3DConfig`'s defaults (for one
    version: use ``VisualServoPolicy.from_env(env, **VOLUME_PROBING, ...)``)."""

    @classmethod
    def from_env(cls, env: Any, **config: Any) -> VisualServo3DPolicy:
        return cls(Servo3DConfig(**config), Device.from_env(env))
