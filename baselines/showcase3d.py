"""The 3-D pictures of earlier versions, now in :mod:`ctr_oct_env.baselines.showcase` (one
module for the plane's frames and the volume's figure): aliases for one version."""

from __future__ import annotations

from ctr_oct_env.baselines.showcase import servo_path_3d, write_volume_figure

__all__ = ["servo_path_3d", "write_volume_figure"]
