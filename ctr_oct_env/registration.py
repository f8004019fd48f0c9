"""Gymnasium registration of the env ids (imports gymnasium only; the envs load on make)."""

from __future__ import annotations

import gymnasium as gym

MAX_EPISODE_STEPS = 100
_ENTRY_POINTS = {
    "CTROCT-Coords-v0": "ctr_oct_env.envs.coords:CoordsEnv",
    "CTROCT-Image-v0": "ctr_oct_env.envs.image:ImageEnv",
    "CTROCT-Goal-v0": "ctr_oct_env.envs.goal:GoalEnv",
}
_VECTOR_ENTRY_POINTS = {
    "CTROCT-Coords-v0": "ctr_oct_env.envs.vector:CoordsVectorEnv",
    "CTROCT-Image-v0": "ctr_oct_env.envs.vector:ImageVectorEnv",
    "CTROCT-Goal-v0": "ctr_oct_env.envs.vector:GoalVectorEnv",
}
ENV_IDS: tuple[str, ...] = tuple(_ENTRY_POINTS)
# The 3-D task (docs/3d.md).
_ENTRY_POINTS_3D = {
    "CTROCT3D-Coords-v0": "ctr_oct_env.envs.coords3d:Coords3DEnv",
    "CTROCT3D-Goal-v0": "ctr_oct_env.envs.coords3d:Goal3DEnv",
    "CTROCT3D-Image-v0": "ctr_oct_env.envs.image3d:Image3DEnv",
}
_VECTOR_ENTRY_POINTS.update({
    "CTROCT3D-Coords-v0": "ctr_oct_env.envs.vector3d:Coords3DVectorEnv",
    "CTROCT3D-Goal-v0": "ctr_oct_env.envs.vector3d:Goal3DVectorEnv",
    "CTROCT3D-Image-v0": "ctr_oct_env.envs.vector3d:Image3DVectorEnv",
})
ENV3D_IDS: tuple[str, ...] = tuple(_ENTRY_POINTS_3D)


def register_envs() -> None:
    """Register every id with Gymnasium (idempotent)."""
    for env_id, entry_point in _ENTRY_POINTS.items():
        if env_id not in gym.registry:
            gym.register(
                env_id,
                entry_point=entry_point,
                vector_entry_point=_VECTOR_ENTRY_POINTS[env_id],
                max_episode_steps=MAX_EPISODE_STEPS,
            )
    for env_id, entry_point in _ENTRY_POINTS_3D.items():
        if env_id not in gym.registry:
            gym.register(env_id, entry_point=entry_point,
                         vector_entry_point=_VECTOR_ENTRY_POINTS[env_id],
                         max_episode_steps=MAX_EPISODE_STEPS)
