"""``ctr-oct bench env``: env steps per second, single env, native vector env and subprocesses.

For each id: the single env (``gym.make``), the native vector env
(``gym.make_vec(..., vectorization_mode="vector_entry_point")``) at N = 1, 4, 16, 64 (aggregate
steps/s), and Gymnasium's 2-process ``AsyncVectorEnv`` of single envs. In the same run, as
references whose ratio carries across machines: Gymnasium's ``CartPole-v1`` native vector env
(N = 16) and ``Pendulum-v1`` single. Compliant kinematics, full imaging and tracking, resets
included; every measurement starts after a warm-up long enough to build the episode sample pool
(a once-per-process cost) and to compile. Actions follow a fixed smooth sequence per env.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np

from ctr_oct_env.registration import ENV_IDS_V1 as ENV_IDS  # the latest version

NATIVE_N = (1, 4, 16, 64)
SUBPROC_N = 2
REFERENCES = ("CartPole-v1/native/16", "Pendulum-v1/single/1")


def _actions(k: int, n: int, space: gym.Space) -> np.ndarray:
    """The k-th action of n envs: a smooth sweep with a phase per env (alternating if discrete)."""
    if isinstance(space, gym.spaces.Discrete):
        return (k + np.arange(n)) % space.n
    t = k + 7.0 * np.arange(n)
    a = 0.4 * np.stack([np.sin(t / 9.0), np.cos(t / 13.0), np.sin(t / 17.0)], axis=1)
    return a[:, : space.shape[0]].astype(np.float32)


def _rate(step: Callable[[int], None], n: int, warmup: int, steps: int) -> float:
    """Aggregate steps/s of ``step(k)`` (one call steps n envs) after ``warmup`` calls."""
    for k in range(warmup):
        step(k)
    t0 = time.perf_counter()
    for k in range(warmup, warmup + steps):
        step(k)
    return n * steps / (time.perf_counter() - t0)


def _single(env_id: str, steps: int, warmup: int) -> float:
    env = gym.make(env_id)
    env.reset(seed=0)

    def step(k: int) -> None:
        *_, terminated, truncated, _ = env.step(_actions(k, 1, env.action_space)[0])
        if terminated or truncated:
            env.reset()

    rate = _rate(step, 1, warmup, steps)
    env.close()
    return rate


def _vector(env_id: str, mode: str, n: int, steps: int, warmup: int) -> float:
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode=mode)
    venv.reset(seed=0)
    space = venv.single_action_space
    rate = _rate(lambda k: venv.step(_actions(k, n, space)), n, warmup, steps)
    venv.close()
    return rate


PROFILE_N = 16
STAGES = ("physics", "draws", "images", "tracking")  # BatchSimulator.timings


def _profile(env_id: str, steps: int, warmup: int) -> dict[str, float]:
    """Where a native vector step of N = PROFILE_N envs goes, ms per env-step."""
    venv = gym.make_vec(env_id, num_envs=PROFILE_N, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    inner = venv.unwrapped
    space = venv.single_action_space
    for k in range(warmup):
        venv.step(_actions(k, PROFILE_N, space))
    batch = inner._batch
    batch.timings.clear()
    inner.reset_s = 0.0
    t0 = time.perf_counter()
    for k in range(warmup, warmup + steps):
        venv.step(_actions(k, PROFILE_N, space))
    total = time.perf_counter() - t0
    venv.close()
    per = 1e3 / (steps * PROFILE_N)
    out = {f"{env_id}/profile/{s}_ms": batch.timings.get(s, 0.0) * per for s in STAGES}
    out[f"{env_id}/profile/resets_ms"] = inner.reset_s * per
    stepped = sum(batch.timings.values()) + inner.reset_s
    out[f"{env_id}/profile/env_layer_ms"] = (total - stepped) * per
    out[f"{env_id}/profile/total_ms"] = total * per
    return out


def measure(quick: bool = False) -> dict[str, float]:
    """Steps/s keyed ``"<env id>/<mode>/<N>"`` (mode: single, native, subproc) and the ratios
    ``"<env id>/native/16:CartPole-v1/native/16"`` and ``"<env id>/single/1:Pendulum-v1/..."``."""
    total = 600 if quick else 6000
    warm = 200 if quick else 3000
    f: dict[str, float] = {}
    for env_id in ENV_IDS:
        f[f"{env_id}/single/1"] = _single(env_id, total // 2, warm // 2)
        for n in NATIVE_N:
            calls = max(total // n, 20)
            f[f"{env_id}/native/{n}"] = _vector(
                env_id, "vector_entry_point", n, calls, max(warm // n, 10)
            )
        f[f"{env_id}/subproc/{SUBPROC_N}"] = _vector(
            env_id, "async", SUBPROC_N, total // (2 * SUBPROC_N), warm // (4 * SUBPROC_N)
        )
    for env_id in ENV_IDS[:2]:
        f.update(_profile(env_id, max(total // PROFILE_N, 20), max(warm // PROFILE_N, 10)))
    f["CartPole-v1/native/16"] = _vector(
        "CartPole-v1", "vector_entry_point", 16, 20 * total // 16, 100
    )
    f["Pendulum-v1/single/1"] = _single("Pendulum-v1", 10 * total, 1000)
    for env_id in ENV_IDS:
        f[f"{env_id}/native/16:CartPole-v1/native/16"] = (
            f[f"{env_id}/native/16"] / f["CartPole-v1/native/16"]
        )
        f[f"{env_id}/single/1:Pendulum-v1/single/1"] = (
            f[f"{env_id}/single/1"] / f["Pendulum-v1/single/1"]
        )
    return f


def _rows(f: dict[str, float]) -> list[list[str]]:
    rows = []
    for env_id in ENV_IDS:
        rows.append(
            [f"`{env_id}`", f"{f[f'{env_id}/single/1']:,.0f}"]
            + [f"{f[f'{env_id}/native/{n}']:,.0f}" for n in NATIVE_N]
            + [f"{f[f'{env_id}/subproc/{SUBPROC_N}']:,.0f}"]
        )
    return rows


HEADER = ("env", "single", *(f"native N = {n}" for n in NATIVE_N), f"{SUBPROC_N} processes")


def describe(f: dict[str, float]) -> str:
    lines = ["steps/s (aggregate over the envs of a vector env)", "  ".join(HEADER)]
    lines += ["  ".join(row) for row in _rows(f)]
    lines.append(f"CartPole-v1 native N = 16: {f['CartPole-v1/native/16']:,.0f} steps/s; "
                 f"Pendulum-v1 single: {f['Pendulum-v1/single/1']:,.0f} steps/s")  # fmt: skip
    return "\n".join(lines)


def publish(f: dict[str, float]) -> dict[str, str]:
    """The README's env-speed tables (``bench_env``)."""
    from ctr_oct_env.evaluation import markdown_table

    table = markdown_table(HEADER, _rows(f))
    refs = [
        [
            f"`{env_id}`",
            f"{f[f'{env_id}/native/16:CartPole-v1/native/16']:.4f}",
            f"{f[f'{env_id}/single/1:Pendulum-v1/single/1']:.4f}",
        ]
        for env_id in ENV_IDS
    ]
    ref_header = (
        "env",
        f"native N = 16 / CartPole-v1 native N = 16 ({f['CartPole-v1/native/16']:,.0f} /s)",
        f"single / Pendulum-v1 single ({f['Pendulum-v1/single/1']:,.0f} /s)",
    )
    parts = (*STAGES, "resets", "env_layer")
    profile = [
        [f"`{env_id}`", *(f"{f[f'{env_id}/profile/{s}_ms']:.3f}" for s in parts),
         f"{f[f'{env_id}/profile/total_ms']:.3f}"]
        for env_id in ENV_IDS[:2]
    ]  # fmt: skip
    profile_header = ("env", "stages, kinematics (numba)", "frame draws", "B-scan regions (numba)",
                      "NCC tracking (OpenCV), measurement records", "resets", "env layer (Python)",
                      "total")  # fmt: skip
    body = "Steps/s, aggregate over the envs of a vector env:\n\n" + table
    body += "\nRatios to Gymnasium's references measured in the same run:\n\n"
    body += markdown_table(ref_header, refs)
    prof = f"Where a step of the native vector env goes at N = {PROFILE_N}, ms per env-step:\n\n"
    prof += markdown_table(profile_header, profile)
    return {"bench_env": body, "bench_env_profile": prof}
