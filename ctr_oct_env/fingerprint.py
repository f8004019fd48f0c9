"""Behavioural fingerprints: what an id's simulator does, in twelve hex digits.

The fingerprint of an id is a hash of a short fixed rollout on its default config: from each of
:data:`ROLLOUT_SEEDS`, :data:`ROLLOUT_STEPS` steps of a fixed action sequence (a new episode
from the next seed when one ends), from env version 1 on also :data:`EXIT_STEPS` of a steady
push from the first seed (so that the ends of a tip leaving the field are part of it), and of
every reset and step the observation, the reward, the
ends and the true and tracked errors. Values are rounded before hashing (errors to 1e-3 µm,
coordinates to 1e-4, rewards to 1e-6, an image by its mean to 1e-3 of a grey level) so that the
last-bit differences between CPUs leave it unchanged, while a change of behaviour a user could
see (another start, image, track, reward or end) changes it. Unlike a commit id it does not move
with a typo.

``ctr_oct_env/fingerprints.json`` holds the fingerprints of the current ids, written by
``ctr-oct report --fingerprints --write``; ``tests/test_fingerprints.py`` fails when the
simulator no longer matches it, so a behaviour change is seen (and versioned) when it is made.
"""

from __future__ import annotations

import functools
import hashlib
import json
from pathlib import Path
from typing import Any

import numpy as np

ROLLOUT_SEEDS = (0, 1)
ROLLOUT_STEPS = 12
EXIT_STEPS = 40  # from env version 1 on: a steady push, until the episode ends
RECORDED = Path(__file__).with_name("fingerprints.json")


def _rounded(obs: Any) -> Any:
    if isinstance(obs, dict):
        return {k: _rounded(obs[k]) for k in sorted(obs)}
    a = np.asarray(obs)
    if a.dtype == np.uint8:  # an image: its shape and mean grey level
        return [list(a.shape), round(float(a.mean()), 3)]
    return np.round(a.astype(np.float64), 4).tolist()


def _record(obs: Any, info: dict[str, Any], *step: Any) -> list[Any]:
    errors = [round(float(info[k]), 3) for k in ("error_um", "tracked_error_um")]
    rounded = [round(float(step[0]), 6), *map(bool, step[1:])] if step else []
    return [_rounded(obs), errors, info.get("reason"), *rounded]


def rollout(env_id: str, **make_kwargs: Any) -> list[list[Any]]:
    """The rounded records of the fixed rollout of ``env_id`` (see the module doc);
    ``make_kwargs`` go to ``gym.make`` (none: the default config the fingerprint is of)."""
    import gymnasium as gym

    import ctr_oct_env  # noqa: F401  (registers the ids)

    env = gym.make(env_id, **make_kwargs)
    k = env.action_space.shape[0]
    actions = np.random.default_rng(0).uniform(-1.0, 1.0, (ROLLOUT_STEPS, k)).astype(np.float32)
    episodes = [(seed, actions) for seed in ROLLOUT_SEEDS]
    if env.unwrapped.version >= 1:  # and a steady push out of the field: the ends are seen too
        episodes.append((ROLLOUT_SEEDS[0], np.ones((EXIT_STEPS, k), dtype=np.float32)))
    records = []
    for seed, actions in episodes:
        obs, info = env.reset(seed=seed)
        records.append(_record(obs, info))
        for action in actions:
            obs, reward, terminated, truncated, info = env.step(action)
            records.append(_record(obs, info, reward, terminated, truncated))
            if terminated or truncated:
                break
    env.close()
    return records


def fingerprint(env_id: str) -> str:
    """Twelve hex digits of the SHA-256 of :func:`rollout` of ``env_id``."""
    text = json.dumps(rollout(env_id), separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def fingerprints(env_ids: tuple[str, ...] | None = None) -> dict[str, str]:
    """The fingerprint of every registered id (or of ``env_ids``), computed once a process."""
    from ctr_oct_env.registration import ENV3D_IDS, ENV3D_IDS_V1, ENV_IDS, ENV_IDS_V1, OWN_IDS

    ids = env_ids or (*ENV_IDS, *ENV3D_IDS, *ENV_IDS_V1, *ENV3D_IDS_V1, *OWN_IDS)
    return {env_id: _cached(env_id) for env_id in ids}


@functools.cache
def _cached(env_id: str) -> str:
    return fingerprint(env_id)


def recorded() -> dict[str, str]:
    """The fingerprints written by ``ctr-oct report --fingerprints --write`` (none yet: {})."""
    return json.loads(RECORDED.read_text()) if RECORDED.is_file() else {}


def write(prints: dict[str, str]) -> Path:
    RECORDED.write_text(json.dumps(prints, indent=2) + "\n")
    return RECORDED
