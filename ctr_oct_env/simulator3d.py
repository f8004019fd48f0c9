"""The 3-D bench of earlier versions, now the one :class:`~ctr_oct_env.simulator.Simulator` with
a volume acquisition (``SimConfig.volume``): these names are aliases for one version."""

from __future__ import annotations

from ctr_oct_env.simulator import Measurement, Simulator, StageSpeedConfig

__all__ = ["Measurement3D", "Simulator3D", "StageSpeedConfig"]

Measurement3D = Measurement
Simulator3D = Simulator
