"""-v1: nothing an agent observes, is rewarded on or is stopped by comes from the simulator's truth.

Structural check: the same episodes run twice, the second with every measurement's true tip moved
far away (what the simulator reports as truth, ``Measurement.tip``); observations, rewards,
``terminated`` and ``truncated`` must be equal bit for bit, only ``info`` (the truth) may differ.
"""

from __future__ import annotations

from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest
from helpers import assert_same

import ctr_oct_env  # noqa: F401  (registers the ids)
from ctr_oct_env.registration import ENV3D_IDS_V1, ENV_IDS_V1
from ctr_oct_env.simulator import Simulator

FAR = np.array([1e4, -1e4, 1.0])  # px, px, m: far outside every field and volume
SEEDS = (0, 1, 2)
STEPS = 25


def _episodes(env_id: str) -> list[tuple]:
    """(obs, reward, terminated, truncated) of every step, and the true errors, of fixed
    episodes: random actions, then a steady push that drives the tip towards an edge."""
    env = gym.make(env_id)
    k = env.action_space.shape[0]
    rng = np.random.default_rng(7)
    actions = np.concatenate([rng.uniform(-1, 1, (STEPS // 2, k)),
                              np.ones((STEPS - STEPS // 2, k))]).astype(np.float32)
    out = []
    for seed in SEEDS:
        obs, info = env.reset(seed=seed)
        out.append((obs, None, None, None, info["error_um"]))
        for a in actions:
            obs, reward, terminated, truncated, info = env.step(a)
            out.append((obs, reward, terminated, truncated, info["error_um"]))
            if terminated or truncated:
                break
    return out


def _truth_moved(monkeypatch: pytest.MonkeyPatch) -> None:
    measure = Simulator._measure

    def moved(self, *args, **kwargs):
        m = measure(self, *args, **kwargs)
        return replace(m, tip=m.tip + FAR)

    monkeypatch.setattr(Simulator, "_measure", moved)


@pytest.mark.parametrize("env_id", [*ENV_IDS_V1, *ENV3D_IDS_V1])
def test_v1_never_reads_the_true_tip(env_id: str, monkeypatch: pytest.MonkeyPatch) -> None:
    normal = _episodes(env_id)
    _truth_moved(monkeypatch)
    moved = _episodes(env_id)
    assert len(normal) == len(moved)
    for (o1, r1, t1, u1, e1), (o2, r2, t2, u2, e2) in zip(normal, moved, strict=True):
        assert_same(o1, o2)
        assert (r1, t1, u1) == (r2, t2, u2)
        assert e1 != e2  # the truth in info did move: the check is not vacuous


@pytest.mark.parametrize("env_id", ["CTROCT-Coords-v0", "CTROCT3D-Coords-v0"])
def test_v0_ends_on_the_true_tip(env_id: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """The check above fails on -v0, whose out-of-field end reads the truth."""
    _truth_moved(monkeypatch)
    env = gym.make(env_id)
    env.reset(seed=0)
    *_, terminated, _, info = env.step(np.zeros(env.action_space.shape, dtype=np.float32))
    assert terminated and info["reason"] in ("out_of_field", "out_of_volume")
    assert info["failure"]


def test_v1_3d_start_finds_the_depth_and_charges_the_search() -> None:
    """The 3-D start's depth comes from a search C-scan, not the truth: close to it, its bench
    time is charged to the episode."""
    env = gym.make("CTROCT3D-Coords-v1")
    u = env.unwrapped
    vol = u.config.sim.volume
    errors = []
    for seed in range(12):
        _, info = env.reset(seed=seed)
        assert info["search_found"]
        errors.append(u.sim.volume_tracker.z_m - info["tip"][2])
        x0, _, x1, _ = u.sim.tracker.template_roi(info["tip"][:2])  # the search's window
        search = len(vol.search_offsets_m) * (x1 - x0) / vol.a_scan_rate_hz
        a0, _, a1, _ = u._last.measurement.roi  # the first tracking stack's
        stack = vol.n_slices * (a1 - a0) / vol.a_scan_rate_hz
        assert info["episode_bench_s"] == info["imaging_s"]
        assert info["imaging_s"] == pytest.approx(search + stack, rel=1e-12)
    assert np.sqrt(np.mean(np.square(errors))) * 1e6 < 25.0  # µm, after the first acquisition


def test_v1_3d_search_that_sees_no_fiber_starts_lost() -> None:
    from ctr_oct_env.tracking3d import SEARCH_MIN_CONTRAST, depth_from_search

    offsets = np.linspace(-3e-4, 3e-4, 25)
    flat = np.full((25, 40, 64), 30, dtype=np.uint8)
    assert depth_from_search(flat, offsets) == (0.0, False)
    bright = flat.copy()
    bright[10:15] += np.uint8(2 * SEARCH_MIN_CONTRAST)
    z, found = depth_from_search(bright, offsets)
    assert found and z == pytest.approx(offsets[12])
