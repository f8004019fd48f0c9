"""DAgger: a pixel policy trained to act as a coordinate teacher does (Ross et al., AISTATS 2011).

The pixel agents (``CTROCT-Image-v1``, ``CTROCT3D-Image-v2``) learn from pixels by imitation
rather than by RL from scratch (a CNN SAC from pixels costs ~0.4 s per gradient step on this
machine's CPU). The teacher is a shipped coordinate agent (``finish`` in a plane, ``sac3d`` in a
volume, which read the tracker's numbers); its observation at each step is rebuilt from the
step's public ``info`` (the tracked tip, the target, the tracked error and the NCC score: what
the family's Coords id observes at the same state). A teacher with memory (the finisher fits a
Jacobian to the moves it saw) is told each episode's start and, when the student drives, the
action the env executed instead of its own (its ``executed`` method).

Round 0 rolls the teacher and records (pixels, teacher action); every later round rolls the
student (the pixel policy) and records the teacher's action on the states the student visits;
after each round the student's actor is fitted to all pairs so far (mean squared error of its
deterministic action), or to the latest ``window`` rounds' (the actor stays warm across rounds,
so that a long run's fit costs linear, not quadratic, time in its rounds). The trained agent
acts on pixels only: the teacher is used in training. Round r's episodes are seeded
``seed + r * stride + k``, stride = 50,000 / rounds: training seeds, never another split's.
"""

from __future__ import annotations

import time
from typing import Any

import gymnasium as gym
import numpy as np

from ctr_oct_env.envs.coords import coords_observation
from ctr_oct_env.envs.coords3d import coords3d_observation
from ctr_oct_env.seeds import EVAL_CALLBACK_SEED_OFFSET as TRAINING_SEED_END


def teacher_observation(env: gym.Env, info: dict[str, Any]) -> np.ndarray:
    """The family's Coords observation (``CTROCT-Coords-v1``, ``CTROCT3D-Coords-v1``) of the
    state ``info`` reports."""
    task = env.unwrapped.task
    if env.unwrapped.volume:
        return coords3d_observation(task, info["tracked"], info["target"],
                                    info["tracked_error_xyz_um"], info["score"])
    tracked, target = np.asarray(info["tracked_px"]), np.asarray(info["target_px"])
    return coords_observation(task, tracked, target, task.error_um(tracked, target),
                              info["score"]).astype(np.float32)


def collect(env: gym.Env, teacher: Any, student: Any | None, samples: int, seed: int
            ) -> tuple[np.ndarray, np.ndarray, dict[str, float]]:
    """``samples`` (observation, teacher action) pairs from episodes the ``student`` drives
    (None: the teacher drives); episode k is seeded ``seed + k``."""
    obs_list, actions = [], []
    episodes = successes = 0
    while len(obs_list) < samples:
        obs, info = env.reset(seed=seed + episodes)
        episodes += 1
        done, start = False, True
        while not done and len(obs_list) < samples:
            label, _ = teacher.predict(teacher_observation(env, info),
                                       episode_start=np.array([start]), deterministic=True)
            start = False
            obs_list.append(obs)
            actions.append(np.asarray(label, dtype=np.float32))
            act = label if student is None else student.predict(obs, deterministic=True)[0]
            if student is not None and hasattr(teacher, "executed"):
                teacher.executed(act)
            obs, _, terminated, truncated, info = env.step(act)
            done = terminated or truncated
        successes += bool(done and info["is_success"])
    stats = {"episodes": float(episodes), "success_rate": successes / max(episodes, 1)}
    return np.stack(obs_list), np.stack(actions), stats


def fit_actor(model: Any, obs: np.ndarray, actions: np.ndarray, epochs: int, lr: float,
              batch_size: int, seed: int) -> float:
    """Fit ``model.actor`` (an SB3 SAC actor) to ``actions`` on ``obs``; final epoch's MSE."""
    import torch

    actor = model.actor
    optimizer = torch.optim.Adam(actor.parameters(), lr=lr)
    gen = torch.Generator().manual_seed(seed)
    x_all, y_all = torch.as_tensor(obs), torch.as_tensor(actions)
    loss_sum = 0.0
    for _ in range(epochs):
        order = torch.randperm(len(x_all), generator=gen)
        loss_sum = 0.0
        for start in range(0, len(order), batch_size):
            idx = order[start : start + batch_size]
            pred = actor(x_all[idx].float(), deterministic=True)
            loss = torch.mean((pred - y_all[idx]) ** 2)
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            loss_sum += loss.item() * len(idx)
    return loss_sum / len(x_all)


def distill(model: Any, env: gym.Env, teacher: Any, rounds: int = 4, samples: int = 8000,
            epochs: int = 5, lr: float = 1e-3, batch_size: int = 128, seed: int = 0,
            window: int | None = None) -> dict[str, Any]:
    """DAgger (see the module docstring): ``rounds`` rounds of ``samples`` pairs each, each fit
    over the latest ``window`` rounds' pairs (None: all)."""
    if rounds < 1 or samples < 1 or epochs < 1 or (window is not None and window < 1):
        raise ValueError(f"rounds, samples, epochs and window must be >= 1, got {rounds}, "
                         f"{samples}, {epochs}, {window}")
    stride = TRAINING_SEED_END // rounds  # 10,000 for 5 rounds
    t0 = time.perf_counter()
    xs, ys, log = [], [], []
    for r in range(rounds):
        first = seed + r * stride
        x, y, stats = collect(env, teacher, model if r else None, samples, first)
        last = first + int(stats["episodes"]) - 1
        if stats["episodes"] > stride or last >= TRAINING_SEED_END:
            raise ValueError(f"DAgger round {r} used seeds {first}-{last}: beyond its stride "
                             f"{stride} or the training seeds (< {TRAINING_SEED_END}); use "
                             "fewer rounds or samples")  # fmt: skip
        xs.append(x)
        ys.append(y)
        recent = slice(-window, None) if window else slice(None)
        mse = fit_actor(model, np.concatenate(xs[recent]), np.concatenate(ys[recent]), epochs,
                        lr, batch_size, seed + r)
        log.append({"round": r, "driver": "student" if r else "teacher", **stats, "mse": mse})
    return {"rounds": log, "samples": rounds * samples, "wall_clock_s": time.perf_counter() - t0}
