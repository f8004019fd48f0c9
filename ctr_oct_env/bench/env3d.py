"""``ctr-oct bench env3d``: steps per second of the 3-D envs on this machine (docs/3d.md).

Single envs (``gym.make``) of each 3-D id and, in the same run as the reference, the 2-D
``CTROCT-Coords-v1``; compliant kinematics, the C-scan stack and the 3-D tracker, resets
included; a warm-up builds the sample pool and compiles first. Actions follow the fixed smooth
sweep of ``ctr-oct bench env``. Also the 3-D coordinate env as the native vector env
(:mod:`ctr_oct_env.envs.vector`, N = 4 and 16 in one process) and in two worker processes
(``gym.make_vec(..., vectorization_mode="async")``, one per core here), the share of a single
step spent in the stack (rendering and NCC of every slice), and where a native step of N = 16
goes.
"""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np

from ctr_oct_env.bench.env import PROFILE_N, SUBPROC_N, _profile, _single, _vector
from ctr_oct_env.registration import NEWEST_IDS, VOLUME_IDS

ENV3D_IDS = tuple(i for i in NEWEST_IDS if i in VOLUME_IDS)  # each volume id at its newest

REFERENCE = "CTROCT-Coords-v1"
NATIVE_N = (4, PROFILE_N)
PROFILE_STAGES = ("physics", "draws", "images", "tracking", "resets", "env_layer")


def _stack_ms(steps: int) -> float:
    env = gym.make("CTROCT3D-Coords-v1")
    env.reset(seed=0)
    sim = env.unwrapped.sim
    rng = np.random.default_rng(0)
    sim.observe(rng)
    t0 = time.perf_counter()
    for _ in range(steps):
        sim.observe(rng)
    return 1e3 * (time.perf_counter() - t0) / steps


def measure(quick: bool = False) -> dict[str, float]:
    steps, warmup = (300, 300) if quick else (3000, 1500)
    fig = {f"{i}_steps_per_s": _single(i, steps, warmup) for i in ENV3D_IDS}
    fig[f"{REFERENCE}_steps_per_s"] = _single(REFERENCE, steps, warmup)
    for n in NATIVE_N:
        fig[f"native_{n}_steps_per_s"] = _vector(ENV3D_IDS[0], "vector_entry_point", n,
                                                 steps // n, warmup // n)
    fig["async_steps_per_s"] = _vector(ENV3D_IDS[0], "async", SUBPROC_N, steps // SUBPROC_N,
                                       warmup // SUBPROC_N)
    profile = _profile(ENV3D_IDS[0], steps // PROFILE_N, warmup // PROFILE_N)
    fig.update({f"profile_{k}_ms": profile[f"{ENV3D_IDS[0]}/profile/{k}_ms"]
                for k in (*PROFILE_STAGES, "total")})
    fig["stack_and_tracking_ms"] = _stack_ms(steps)
    fig["steps"] = float(steps)
    return fig


def describe(fig: dict[str, float]) -> str:
    from ctr_oct_env.evaluation import markdown_table

    return markdown_table(("env", "steps/s"), _rows(fig))


def _rows(fig: dict[str, float]) -> list[list[str]]:
    rows = [[f"`{i}` (single)", f"{fig[f'{i}_steps_per_s']:,.0f}"] for i in ENV3D_IDS]
    rows += [[f"`{ENV3D_IDS[0]}` (native vector env, N = {n}, one process)",
              f"{fig[f'native_{n}_steps_per_s']:,.0f}"] for n in NATIVE_N if
             f"native_{n}_steps_per_s" in fig]
    rows.append([f"`{ENV3D_IDS[0]}` ({SUBPROC_N} worker processes, async, total)",
                 f"{fig['async_steps_per_s']:,.0f}"])
    rows.append([f"`{REFERENCE}` (single, reference)", f"{fig[f'{REFERENCE}_steps_per_s']:,.0f}"])
    rows.append(["of a 3-D step: C-scan stack + 3-D tracking, ms",
                 f"{fig['stack_and_tracking_ms']:.2f}"])
    return rows


def publish(fig: dict[str, float]) -> dict[str, str]:
    from ctr_oct_env.evaluation import markdown_table

    text = (f"{fig['steps']:.0f} steps after a warm-up, resets included, on this machine (the "
            "async row: its workers' total).\n\n"
            + markdown_table(("env", "steps/s"), _rows(fig)))
    if "profile_total_ms" in fig:
        rows = [[k.replace("_", " "), f"{fig[f'profile_{k}_ms']:.3f}"]
                for k in (*PROFILE_STAGES, "total")]
        text = (text.rstrip("\n") + f"\n\nWhere a step of the native vector env goes at N = "
                f"{PROFILE_N}, ms per env-step:\n\n" + markdown_table(("stage", "ms"), rows))
    return {"bench_env3d": text}

