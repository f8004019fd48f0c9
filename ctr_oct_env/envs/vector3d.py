"""The 3-D native vector envs of earlier versions, now in :mod:`ctr_oct_env.envs.vector` (one
vector env and one batch for a plane and a volume): these names are aliases for one version."""

from __future__ import annotations

from ctr_oct_env.envs.vector import (
    Coords3DVectorEnv,
    CTROCTVectorEnv,
    Goal3DVectorEnv,
    Image3DVectorEnv,
)

__all__ = ["CTROCT3DVectorEnv", "Coords3DVectorEnv", "Goal3DVectorEnv", "Image3DVectorEnv"]

CTROCT3DVectorEnv = CTROCTVectorEnv
