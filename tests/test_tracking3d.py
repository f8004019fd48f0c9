"""The C-scan stack and the 3-D tracker: slices follow the imager, the tracker finds z."""

from __future__ import annotations

import numpy as np
import pytest

from ctr_oct_env.config import ConfigError
from ctr_oct_env.oct.volume import VolumeConfig
from ctr_oct_env.simulator import SimConfig, Simulator
from ctr_oct_env.tracking3d import subslice_offset


def _sim(**volume) -> Simulator:
    return Simulator(SimConfig(volume=VolumeConfig(**volume)))


def test_centre_slice_is_the_b_scan_of_the_imager() -> None:
    sim = _sim()
    rng = np.random.default_rng(0)
    sim.reset(sim.robot.q_home, rng)
    roi = sim.volume_tracker.search_roi()
    stack = sim.volume.render_stack(sim.episode, sim.state, np.random.default_rng(1),
                                    0.0, roi)
    r = np.random.default_rng(1)
    r.random(3)  # the first slice's draws
    plane = sim.imager.render(sim.episode, sim.state, r, roi=roi)
    assert np.array_equal(stack[1], plane)


def test_the_acquisition_costs_a_scans_at_the_instrument_rate() -> None:
    sim = _sim(n_slices=5, a_scan_rate_hz=50_000.0, slice_overhead_s=1e-3)
    assert sim.volume.a_scans(112) == 560
    assert sim.volume.acquisition_s(112) == pytest.approx(560 / 50_000.0 + 5e-3)


def test_bad_volume_settings_are_rejected_naming_them() -> None:
    with pytest.raises(ConfigError, match="odd"):
        VolumeConfig(n_slices=4)
    with pytest.raises(ConfigError, match="slice_spacing_m"):
        VolumeConfig(slice_spacing_m=0.0)


def test_subslice_vertex() -> None:
    assert subslice_offset(0.5, 1.0, 0.5) == 0.0
    assert subslice_offset(0.6, 1.0, 0.4) == pytest.approx(-0.1)  # towards the higher side
    assert subslice_offset(0.5, 0.9, 0.9, 0.5, 1.5) == pytest.approx(0.5)
    assert subslice_offset(1.0, 0.5, 1.0) == 0.0  # a minimum is no peak


@pytest.mark.parametrize("dz_um", [-45.0, -20.0, 0.0, 25.0, 40.0])
def test_out_of_plane_offset_is_tracked_within_a_fraction_of_the_pitch(dz_um: float) -> None:
    """A tip moved off the plane by dz is found at dz (true tip from the simulator)."""
    sim = _sim()
    rng = np.random.default_rng(2)
    sim.reset(sim.robot.q_home, rng)
    sim.state = sim.volume.slice_scene(sim.state, -dz_um * 1e-6)  # move the tip by +dz
    _, track, tip = sim.observe(rng)
    assert tip[2] == pytest.approx(dz_um * 1e-6, abs=1e-9)
    assert not track.lost
    assert abs(track.z_m - tip[2]) * 1e6 < 15.0
    assert abs(track.x_px - tip[0]) < 1.5 and abs(track.y_px - tip[1]) < 1.5


def test_a_tip_far_out_of_the_stack_is_lost_and_the_estimate_stays() -> None:
    sim = _sim()
    rng = np.random.default_rng(3)
    sim.reset(sim.robot.q_home, rng)
    z0 = sim.volume_tracker.z_m
    sim.state = sim.volume.slice_scene(sim.state, -400e-6)
    _, track, _ = sim.observe(rng)
    assert track.lost and track.lost_test is not None
    assert track.z_m == z0
