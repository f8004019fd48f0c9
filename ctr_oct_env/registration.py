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
    "CTROCT3D-Coords-v0": "ctr_oct_env.envs.vector:Coords3DVectorEnv",
    "CTROCT3D-Goal-v0": "ctr_oct_env.envs.vector:Goal3DVectorEnv",
    "CTROCT3D-Image-v0": "ctr_oct_env.envs.vector:Image3DVectorEnv",
})
ENV3D_IDS: tuple[str, ...] = tuple(_ENTRY_POINTS_3D)


# -v1 (CHANGELOG.md): the same envs with the behaviour of env version 1 (ctr_oct_env.envs.base
# .versioned): only what a bench can see ends an episode, and the 3-D start's depth is searched
ENV_IDS_V1: tuple[str, ...] = tuple(i.replace("-v0", "-v1") for i in ENV_IDS)
ENV3D_IDS_V1: tuple[str, ...] = tuple(i.replace("-v0", "-v1") for i in ENV3D_IDS)
PLANE_IDS: tuple[str, ...] = (*ENV_IDS_V1, *ENV_IDS)  # every version of the 2-D ids, newest first
VOLUME_IDS: tuple[str, ...] = (*ENV3D_IDS_V1, *ENV3D_IDS)
LATEST_VERSION = 1  # the version every command trains, evaluates and publishes on by default


def family(env_id: str) -> str:
    """The id without its version (``CTROCT-Coords-v1`` → ``CTROCT-Coords``): the envs of one
    family observe and act alike, so a policy of one version runs on the others."""
    name, _, version = env_id.rpartition("-v")
    return name if version.isdigit() else env_id


def latest(env_id: str) -> str:
    """``env_id``'s family at :data:`LATEST_VERSION` (``CTROCT-Coords-v0`` → ``CTROCT-Coords-v1``):
    the id a policy trained on any version is evaluated on by default."""
    return f"{family(env_id)}-v{LATEST_VERSION}"


def env_class(env_id: str) -> type:
    """The env class a registered ``env_id`` makes (its entry point, imported)."""
    register_envs()
    if env_id not in gym.registry:
        raise ValueError(f"unknown env id {env_id!r}; the ids are {list(PLANE_IDS + VOLUME_IDS)}")
    return gym.envs.registration.load_env_creator(gym.spec(env_id).entry_point)


def register_envs() -> None:
    """Register every id with Gymnasium (idempotent): each env at versions 0 to LATEST_VERSION."""
    for env_id, entry_point in {**_ENTRY_POINTS, **_ENTRY_POINTS_3D}.items():
        for version in range(LATEST_VERSION + 1):
            name = env_id.replace("-v0", f"-v{version}")
            if name not in gym.registry:
                gym.register(name, entry_point=entry_point,
                             vector_entry_point=_VECTOR_ENTRY_POINTS[env_id],
                             max_episode_steps=MAX_EPISODE_STEPS, kwargs={"version": version})
