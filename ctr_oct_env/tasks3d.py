"""The 3-D task of earlier versions, now the one :class:`~ctr_oct_env.tasks.PositioningTask`
over the axes ``"xyz"`` (:class:`~ctr_oct_env.tasks.Task3DConfig`): aliases for one version."""

from __future__ import annotations

from ctr_oct_env.tasks import Errors, PositioningTask, Task3DConfig

__all__ = ["Errors3D", "PositioningTask3D", "Task3DConfig"]

Errors3D = Errors
PositioningTask3D = PositioningTask
