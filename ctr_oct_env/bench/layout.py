"""``ctr-oct bench layout``: how many source files one env step passes through, per id.

A profiler hook (``sys.setprofile``) records the package's source files entered, in call order,
during one ``env.step`` of every id (after a reset and one warm step, zero action): the number of
distinct files and the number of boundary crossings (a call that enters another file than the
last one entered). It measures how far a reader follows one action through the code (issue 21's
"files a step crosses"); compiled kernels count as the file that defines them, entered once.
"""

from __future__ import annotations

import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

import ctr_oct_env
from ctr_oct_env.registration import ENV3D_IDS_V1, ENV_IDS_V1

ROOT = Path(ctr_oct_env.__file__).resolve().parent


def step_files(env_id: str) -> list[str]:
    """The package files entered during one step of ``env_id``, in order (repeats collapsed)."""
    env = gym.make(env_id).unwrapped
    env.reset(seed=0)
    action = np.zeros(env.action_space.shape, dtype=np.float32)
    env.step(action)
    entered: list[str] = []

    def hook(frame, event, arg) -> None:
        if event != "call":
            return
        path = Path(frame.f_code.co_filename)
        if path.is_relative_to(ROOT):
            name = path.relative_to(ROOT).as_posix()
            if not entered or entered[-1] != name:
                entered.append(name)

    sys.setprofile(hook)
    try:
        env.step(action)
    finally:
        sys.setprofile(None)
    env.close()
    return entered


def measure(quick: bool = False) -> dict[str, object]:
    ids = (ENV_IDS_V1[0], ENV3D_IDS_V1[0]) if quick else (*ENV_IDS_V1, *ENV3D_IDS_V1)
    out: dict[str, object] = {}
    for env_id in ids:
        entered = step_files(env_id)
        out[env_id] = {"files": sorted(set(entered)), "crossings": len(entered) - 1}
    return out


def describe(figures: dict) -> str:
    rows = ["| id | files | boundary crossings | files entered |", "| --- | ---: | ---: | --- |"]
    for env_id, f in figures.items():
        rows.append(f"| `{env_id}` | {len(f['files'])} | {f['crossings']} | "
                    f"{', '.join(f['files'])} |")
    return "\n".join(rows)
