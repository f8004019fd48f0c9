"""Domain randomization: every randomized parameter really changes the simulated tip or image."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import ctr_oct_env  # noqa: F401
from ctr_oct_env.joints import paper_joint_set
from ctr_oct_env.randomization import RANDOMIZED, RandomizationConfig, randomized_sim_config
from ctr_oct_env.simulator import SimConfig, Simulator, default_probe

NOMINAL = SimConfig()


def _observable(sim: Simulator, name: str) -> np.ndarray:
    """The simulated quantity parameter ``name`` acts on."""
    q = paper_joint_set(sim.robot).q([0.3, 0.4e-3])  # α3 away from the others: torsion matters
    if name in ("curvature", "transmission", "stiffness"):
        return sim.kinematics.tip_position(q)
    if name == "probe":
        return sim.tip_pixel(sim.robot.q_home)
    if name in IMAGE_PARAMETERS:
        sim.reset(sim.robot.q_home, np.random.default_rng(0))
        return sim.frame(np.random.default_rng(1)).astype(float)
    # backlash / friction: the stages' response to a move and its reversal
    sim.actuators.reset(sim.robot.q_home)
    rng = np.random.default_rng(0)
    out = []
    for d in (0.2, -0.1):
        target = paper_joint_set(sim.robot).q([d * 0.05, d * 1e-4])
        out.append(sim.actuators.command(target, rng).q_actual)
    return np.concatenate(out)


# Smallest change of the observable that counts, per parameter (its draws move it far more):
# tip position (m), true tip pixel (px), share of image pixels, stage output (m or rad).
MIN_EFFECT = {"curvature": 20e-6, "transmission": 1e-6, "stiffness": 2e-6, "probe": 0.5,
              "sample": 0.05, "noise": 0.05, "backlash": 0.5e-6, "friction": 2e-5,
              "display": 0.05, "fixed_pattern": 0.05, "surface": 0.01, "cells": 0.01}
IMAGE_PARAMETERS = ("sample", "noise", "display", "fixed_pattern", "surface", "cells")


def _effect(name: str, values: list[np.ndarray]) -> float:
    if name in IMAGE_PARAMETERS:  # images: the share of pixels that differ
        return max(float(np.mean(v != values[0])) for v in values[1:])
    return max(float(np.max(np.abs(v - values[0]))) for v in values[1:])


@pytest.mark.parametrize("name", RANDOMIZED)
def test_each_parameter_changes_the_simulation(name: str) -> None:
    cfg = RandomizationConfig(enabled=True, only=(name,), samples=("cucumber", "kiwi", "grape"))
    values = [
        _observable(Simulator(randomized_sim_config(NOMINAL, cfg, np.random.default_rng(s))), name)
        for s in range(4)
    ]
    assert _effect(name, values) >= MIN_EFFECT[name], f"randomizing {name} changed too little"


def _drawn(sim: SimConfig) -> dict[str, np.ndarray]:
    """The randomized parameters of ``sim`` relative to the nominal ones."""
    tubes, nominal = sim.robot.tubes, NOMINAL.robot.tubes
    probe = sim.probe
    home = default_probe(sim.replace(probe=None))  # aligned on this robot's tip, then perturbed
    rel_rot = probe.matrix @ home.matrix.T
    return {
        "curvature": np.array([t.curvature_per_m / n.curvature_per_m - 1
                               for t, n in zip(tubes, nominal, strict=True)]),
        "transmission": np.array([t.straight_length_m - n.straight_length_m
                                  for t, n in zip(tubes, nominal, strict=True)]),
        "stiffness": np.array([t.youngs_modulus_pa / n.youngs_modulus_pa - 1
                               for t, n in zip(tubes, nominal, strict=True)]),
        "probe_shift": probe.origin - home.origin,
        "probe_angle": np.array([np.arccos(np.clip((np.trace(rel_rot) - 1) / 2, -1, 1))]),
        "noise": np.array([sim.imaging.snr_db_per_unit_backscatter
                           - NOMINAL.imaging.snr_db_per_unit_backscatter]),
        "backlash": np.array([sim.actuators.linear_backlash_m
                              / NOMINAL.actuators.linear_backlash_m - 1]),
        "friction": np.array([sim.actuators.rotary_hysteresis_rad
                              / NOMINAL.actuators.rotary_hysteresis_rad - 1]),
    }


def test_draws_stay_in_their_ranges_and_span_them() -> None:
    cfg = RandomizationConfig(enabled=True)
    draws = [_drawn(randomized_sim_config(NOMINAL, cfg, np.random.default_rng(s)))
             for s in range(24)]
    limits = {"curvature": cfg.curvature_rel, "transmission": cfg.transmission_m,
              "stiffness": cfg.stiffness_rel, "probe_shift": cfg.probe_shift_m,
              "probe_angle": np.sqrt(3) * cfg.probe_tilt_rad, "noise": cfg.noise_db,
              "backlash": cfg.backlash_rel, "friction": cfg.friction_rel}
    for key, limit in limits.items():
        values = np.concatenate([d[key] for d in draws])
        assert np.all(np.abs(values) <= limit * (1 + 1e-9)), (key, values.max(), limit)
        assert np.max(np.abs(values)) >= 0.5 * limit, (key, values, limit)  # not stuck near 0
    assert [d["transmission"][0] for d in draws] == [0.0] * 24  # tube 1 has no transmission
    drawn = [randomized_sim_config(NOMINAL, cfg, np.random.default_rng(s)).sample
             for s in range(24)]  # the preset drawn, then its appearance (a SampleConfig)
    samples = {d if isinstance(d, str) else d.name for d in drawn}
    assert samples == set(cfg.samples)


def test_nothing_changes_when_nothing_is_picked() -> None:
    cfg = RandomizationConfig(enabled=True, only=())
    assert randomized_sim_config(NOMINAL, cfg, np.random.default_rng(0)).robot == NOMINAL.robot


def test_randomized_env_is_seeded_and_varies_across_episodes() -> None:
    cfg = {"randomization": {"enabled": True}}
    a, b = gym.make("CTROCT-Coords-v0", config=cfg), gym.make("CTROCT-Coords-v0", config=cfg)
    oa, _ = a.reset(seed=5)
    ob, _ = b.reset(seed=5)
    assert np.array_equal(oa, ob)
    kappas = set()
    for seed in range(3):
        a.reset(seed=seed)
        kappas.add(a.unwrapped.sim.robot.tubes[2].curvature_per_m)
    assert len(kappas) == 3
