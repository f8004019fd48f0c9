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
LATEST_VERSION = 1  # the newest version of every id: what commands train, evaluate and publish on
# A family's own later versions (CHANGELOG.md): its observation changed, on the simulator of
# LATEST_VERSION (its env class's own_versions). -v2 of the volume's Image id adds an
# out-of-plane cue; a policy trained on it runs on it, one trained on -v1 or -v0 on -v1.
OWN_VERSIONS: dict[str, tuple[int, ...]] = {"CTROCT3D-Image": (2,)}
OWN_IDS: tuple[str, ...] = tuple(f"{f}-v{v}" for f, vs in OWN_VERSIONS.items() for v in vs)
PLANE_IDS: tuple[str, ...] = (*ENV_IDS_V1, *ENV_IDS)  # every version of the 2-D ids, newest first
VOLUME_IDS: tuple[str, ...] = (*OWN_IDS, *ENV3D_IDS_V1, *ENV3D_IDS)


def family(env_id: str) -> str:
    """The id without its version (``CTROCT-Coords-v1`` → ``CTROCT-Coords``): the envs of one
    family act alike, and observe alike within :func:`latest`'s versions."""
    name, _, version = env_id.rpartition("-v")
    return name if version.isdigit() else env_id


def latest(env_id: str) -> str:
    """The newest id a policy trained on ``env_id`` runs on: its family at :data:`LATEST_VERSION`
    (``CTROCT-Coords-v0`` → ``CTROCT-Coords-v1``), or ``env_id`` itself when it is one of its
    family's own later versions (:data:`OWN_VERSIONS`: another observation)."""
    return env_id if env_id in OWN_IDS else f"{family(env_id)}-v{LATEST_VERSION}"


def simulator_version(env_id: str) -> int:
    """The version of ``env_id``'s simulator behaviour (an own later version: LATEST_VERSION)."""
    return min(int(env_id.rpartition("-v")[2]), LATEST_VERSION)


def at_version(env_id: str, version: int) -> str:
    """The id with the simulator behaviour of ``version`` that observes as ``env_id`` does: its
    family at ``version``, or ``env_id`` itself (one of :data:`OWN_IDS`, whose simulator is
    :data:`LATEST_VERSION`'s) when ``version`` is LATEST_VERSION; refused otherwise."""
    if env_id not in OWN_IDS:
        return f"{family(env_id)}-v{version}"
    if version != LATEST_VERSION:
        raise ValueError(f"{env_id} observes what no -v{version} id does (its simulator is "
                         f"-v{LATEST_VERSION}'s); run it at version {LATEST_VERSION}")
    return env_id


# each family at its newest version, the plane's then the volume's
NEWEST_IDS: tuple[str, ...] = tuple(
    f"{f}-v{max((LATEST_VERSION, *OWN_VERSIONS.get(f, ())))}"
    for f in (family(i) for i in ENV_IDS + ENV3D_IDS)
)


def env_class(env_id: str) -> type:
    """The env class a registered ``env_id`` makes (its entry point, imported)."""
    register_envs()
    if env_id not in gym.registry:
        raise ValueError(f"unknown env id {env_id!r}; the ids are {list(PLANE_IDS + VOLUME_IDS)}")
    return gym.envs.registration.load_env_creator(gym.spec(env_id).entry_point)


def register_envs() -> None:
    """Register every id with Gymnasium (idempotent): each env at versions 0 to LATEST_VERSION
    and its family's own later versions."""
    for env_id, entry_point in {**_ENTRY_POINTS, **_ENTRY_POINTS_3D}.items():
        for version in (*range(LATEST_VERSION + 1), *OWN_VERSIONS.get(family(env_id), ())):
            name = env_id.replace("-v0", f"-v{version}")
            if name not in gym.registry:
                gym.register(name, entry_point=entry_point,
                             vector_entry_point=_VECTOR_ENTRY_POINTS[env_id],
                             max_episode_steps=MAX_EPISODE_STEPS, kwargs={"version": version})
