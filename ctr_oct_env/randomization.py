"""Domain randomization: per-episode draws of the parameters the bench does not know exactly.

Off by default. :func:`randomized_sim_config` returns a new validated :class:`SimConfig` whose
robot, stages, probe pose, sample, imager noise and the image's appearance (display window,
fixed pattern, surface reflectivity, cell-wall statistics) are perturbed with draws from the env's
``np_random``. Each parameter here changes the simulated tip or image (a test checks each one):
equal scaling of every tube's E would change nothing in the unloaded model, so each tube's E is
drawn independently.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from pydantic import Field, field_validator

from ctr_oct_env.config import StrictModel

if TYPE_CHECKING:
    from ctr_oct_env.simulator import SimConfig

RANDOMIZED = (
    "curvature",
    "transmission",
    "stiffness",
    "probe",
    "sample",
    "noise",
    "backlash",
    "friction",
    "display",
    "fixed_pattern",
    "surface",
    "cells",
)
N_IMAGING_DRAWS = 9  # uniforms of the appearance parameters, after the 3 n + 10 of the others


class RandomizationConfig(StrictModel):
    """Ranges of the per-episode draws (uniform, ± around the nominal value)."""

    enabled: bool = False
    curvature_rel: float = Field(0.05, ge=0, lt=1, description="± relative κ per tube")
    transmission_m: float = Field(0.05, ge=0, description="± straight length, Table I ±50 mm")
    stiffness_rel: float = Field(0.10, ge=0, lt=1, description="± relative E per tube")
    probe_shift_m: float = Field(30e-6, ge=0, description="± probe origin shift per axis, m")
    probe_tilt_rad: float = Field(0.01, ge=0, description="± probe rotation per axis, rad")
    samples: tuple[str, ...] = ("cucumber", "kiwi", "grape")
    noise_db: float = Field(3.0, ge=0, description="± SNR change, dB")
    backlash_rel: float = Field(0.5, ge=0, lt=1, description="± relative linear backlash")
    friction_rel: float = Field(0.5, ge=0, lt=1, description="± relative rotary hysteresis")
    display_floor_db: float = Field(2.0, ge=0, description="± black level, dB")
    display_range_db: float = Field(5.0, ge=0, description="± display window (gain), dB")
    fixed_pattern_db: float = Field(4.0, ge=0, description="± fixed-pattern power, dB")
    dc_line_db: float = Field(6.0, ge=0, description="± DC line, dB")
    specular_log10: float = Field(0.7, ge=0, description="± log10 of the specular fraction")
    surface_boost_rel: float = Field(0.4, ge=0, lt=1, description="± relative skin brightness")
    cell_wall_gain_rel: float = Field(0.3, ge=0, lt=1, description="± relative wall µb gain")
    cell_wall_sigma_rel: float = Field(0.5, ge=0, lt=1,
                                       description="± relative wall brightness/thickness spread")
    cell_bead_depth: float = Field(0.3, ge=0, le=1, description="± bead depth (clipped to 0-1)")
    only: tuple[str, ...] = Field(RANDOMIZED, description="which parameters are drawn")

    @field_validator("samples")
    @classmethod
    def _known_samples(cls, v: tuple[str, ...]) -> tuple[str, ...]:
        from ctr_oct_env.oct.sample import preset_sample

        if not v:
            raise ValueError("samples: at least one sample preset to draw from")
        for name in v:
            preset_sample(name)
        return v


def _rot(rv: np.ndarray) -> np.ndarray:
    """Rotation matrix of a rotation vector (Rodrigues), rad."""
    theta = float(np.linalg.norm(rv))
    if theta == 0.0:
        return np.eye(3)
    k = rv / theta
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(theta) * kx + (1 - np.cos(theta)) * kx @ kx


def randomized_sim_config(
    nominal: SimConfig, cfg: RandomizationConfig, rng: np.random.Generator
) -> SimConfig:
    """A perturbed copy of ``nominal``; a fixed number of draws whatever ``cfg.only`` says."""
    from ctr_oct_env.simulator import default_probe  # needs the perturbed robot

    n = nominal.robot.n_tubes
    # fixed count: same stream for any `only`
    u = rng.uniform(-1.0, 1.0, size=(3 * n + 10 + N_IMAGING_DRAWS,))
    pick = {name: name in cfg.only for name in RANDOMIZED}
    tubes = []
    for i, tube in enumerate(nominal.robot.tubes):
        changes = {}
        if pick["curvature"]:
            changes["curvature_per_m"] = tube.curvature_per_m * (1 + cfg.curvature_rel * u[i])
        if pick["transmission"] and tube.straight_length_m > 0:
            changes["straight_length_m"] = max(
                tube.straight_length_m + cfg.transmission_m * u[n + i], 0.0
            )
        if pick["stiffness"]:
            changes["youngs_modulus_pa"] = tube.youngs_modulus_pa * (
                1 + cfg.stiffness_rel * u[2 * n + i]
            )
        tubes.append(tube.replace(**changes) if changes else tube)
    sim = nominal.replace(robot=nominal.robot.replace(tubes=tuple(tubes)))
    k = 3 * n
    if pick["sample"]:
        sim = sim.replace(
            sample=cfg.samples[int((u[k] + 1) / 2 * len(cfg.samples)) % len(cfg.samples)]
        )
    imaging = sim.imaging
    if pick["noise"]:  # a new imager each episode: pooled samples would never be reused
        sim = sim.replace(sample_pool_size=0)
        imaging = imaging.replace(
            snr_db_per_unit_backscatter=imaging.snr_db_per_unit_backscatter
            + cfg.noise_db * u[k + 1]
        )
    actuators = sim.actuators
    if pick["backlash"]:
        actuators = actuators.replace(
            linear_backlash_m=actuators.linear_backlash_m * (1 + cfg.backlash_rel * u[k + 2])
        )
    if pick["friction"]:
        actuators = actuators.replace(
            rotary_hysteresis_rad=actuators.rotary_hysteresis_rad
            * (1 + cfg.friction_rel * u[k + 9])
        )
    v = u[3 * n + 10 :]
    if pick["display"]:
        imaging = imaging.replace(
            display_floor_db=imaging.display_floor_db + cfg.display_floor_db * v[0],
            display_range_db=float(np.clip(imaging.display_range_db + cfg.display_range_db * v[1],
                                           40.0, 60.0)),
        )
    if pick["fixed_pattern"]:
        imaging = imaging.replace(
            fixed_pattern_db=imaging.fixed_pattern_db + cfg.fixed_pattern_db * v[2],
            dc_line_snr_db=imaging.dc_line_snr_db + cfg.dc_line_db * v[3],
        )
    if pick["surface"] or pick["cells"]:
        sim = sim.replace(sample=_appearance(sim.sample, cfg, v, pick), sample_pool_size=0)
    sim = sim.replace(imaging=imaging, actuators=actuators)
    if pick["probe"]:
        probe = sim.probe or default_probe(sim)  # the operator aligns the probe on the tip
        rot = _rot(cfg.probe_tilt_rad * u[k + 6 : k + 9]) @ probe.matrix[:3, :3]
        origin = probe.origin + cfg.probe_shift_m * u[k + 3 : k + 6]
        sim = sim.replace(
            probe=type(probe)(origin_m=tuple(origin), rotation=tuple(map(tuple, rot)))
        )
    return sim


def _appearance(sample, cfg: RandomizationConfig, v: np.ndarray, pick: dict[str, bool]):
    """The sample (a preset name or config) with its surface and cell-wall statistics drawn."""
    from ctr_oct_env.oct.sample import SAMPLE_PRESETS

    s = SAMPLE_PRESETS[sample] if isinstance(sample, str) else sample
    if pick["surface"]:
        s = s.replace(
            specular_fraction=float(min(s.specular_fraction * 10.0 ** (cfg.specular_log10 * v[4]),
                                        1.0)),
            surface_boost=s.surface_boost * (1 + cfg.surface_boost_rel * v[5]),
        )
    if pick["cells"]:
        layers = []
        for layer in s.layers:
            if layer.cell_size_m > 0.0:
                f = 1 + cfg.cell_wall_sigma_rel * v[7]
                layer = layer.replace(
                    cell_wall_gain=layer.cell_wall_gain * (1 + cfg.cell_wall_gain_rel * v[6]),
                    cell_wall_brightness_sigma=min(layer.cell_wall_brightness_sigma * f, 3.0),
                    cell_wall_thickness_sigma=min(layer.cell_wall_thickness_sigma * f, 2.0),
                    cell_bead_depth=float(np.clip(layer.cell_bead_depth + cfg.cell_bead_depth
                                                  * v[8], 0.0, 1.0)),
                )
            layers.append(layer)
        s = s.replace(layers=tuple(layers))
    return s
