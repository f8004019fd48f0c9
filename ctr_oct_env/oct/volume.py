"""Volumetric acquisition: a small C-scan (a stack of B-scans) around the last tracked tip.

A B-scan sees the fiber only within a slab about its own diameter thick, so the out-of-plane
coordinate comes from scanning several parallel planes. :class:`VolumeImager` renders
``n_slices`` B-scan slices, ``slice_spacing_m`` apart along the probe's plane normal and centred
on an out-of-plane offset (the tracker's last estimate), each with the existing
:class:`~ctr_oct_env.oct.OCTImager`: the same speckle, PSF, attenuation, confocal gate, noise,
sample and fiber. Slice k at offset z_k is the B-scan of the scene translated by −z_k n̂ (the
probe's plane moved by +z_k), so whatever changes in the imager flows into the volume.

The sample is a volume made by extruding the episode's B-scan sample along the normal: over
the few hundred µm a local C-scan spans, the layers and the surface (curvature radii of 8-25 mm)
change by well under a pixel, so every slice shows the same sample field (an assumption; its
speckle is then correlated across slices, where a real one decorrelates over one lateral PSF).
The detector noise is drawn per slice, as per B-scan in 2-D.

Cost (:meth:`VolumeImager.acquisition_s`): a galvo scanner takes one A-scan per column per
slice, so a C-scan of the tracker's search window costs ``n_slices × columns`` A-scans at
``a_scan_rate_hz``, plus ``slice_overhead_s`` per slice (flyback and settling).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from pydantic import Field, field_validator

from ctr_oct_env.config import StrictModel
from ctr_oct_env.oct.imager import Episode, OCTImager
from ctr_oct_env.oct.scene import SceneState

__all__ = ["TELESTO2_A_SCAN_RATE_HZ", "VolumeConfig", "VolumeImager"]

# Thorlabs Telesto II (TEL220C1) spec sheet: A-scan (line) rates 5.5 kHz to 76 kHz; the
# fastest mode is the default (the paper's 25 B-scans/s of 500 A-scans use only 12.5 kHz).
TELESTO2_A_SCAN_RATE_HZ = 76_000.0


class VolumeConfig(StrictModel):
    """The local C-scan: slices, their spacing, and what an acquisition costs."""

    preset_kind: ClassVar[str] = "volume"  # presets: configs/volume_<name>.yaml

    n_slices: int = Field(3, ge=3, le=31, description="B-scan slices per acquisition (odd)")
    slice_spacing_m: float = Field(
        50e-6, gt=0, le=200e-6,
        description="slice pitch along the plane normal, m: below half the fiber's 240 µm "
        "diameter, so three slices bracket the fiber (its NCC halves ~80 µm off plane)",
    )
    a_scan_rate_hz: float = Field(TELESTO2_A_SCAN_RATE_HZ, gt=0, description="A-scans per s")
    slice_overhead_s: float = Field(
        0.0, ge=0, description="galvo flyback and settling per slice, s (0: an assumption)"
    )
    search_start: bool = Field(
        False, description="episode start: find the tip's depth by a search C-scan at the "
        "clicked (x, y) (the -v1 ids) instead of taking the true depth (-v0)",
    )
    search_half_span_m: float = Field(
        300e-6, gt=0, le=2e-3,
        description="the search C-scan's half span around the plane, m: the 3-D starts' ±200 µm "
        "slab plus the fiber's 120 µm radius, rounded up",
    )
    search_spacing_m: float = Field(
        25e-6, gt=0, le=200e-6,
        description="the search C-scan's slice pitch, m (half the tracking pitch: 3.3 µm RMS depth "
        "error over 60 starts, measured when it was chosen)",
    )

    @field_validator("n_slices")
    @classmethod
    def _odd(cls, v: int) -> int:
        if v % 2 == 0:
            raise ValueError(f"must be odd (a centre slice), got {v}")
        return v

    @property
    def search_offsets_m(self) -> np.ndarray:
        """The search C-scan's slice offsets (m), symmetric about the plane."""
        n = int(np.ceil(self.search_half_span_m / self.search_spacing_m - 1e-9))
        return np.arange(-n, n + 1) * self.search_spacing_m

    @property
    def half_span_m(self) -> float:
        """Distance of the outer slices from the centre, m."""
        return 0.5 * (self.n_slices - 1) * self.slice_spacing_m


class VolumeImager:
    """Stacks of B-scan slices of an :class:`OCTImager` around an out-of-plane offset."""

    def __init__(self, imager: OCTImager, config: VolumeConfig | None = None) -> None:
        self.imager = imager
        self.config = config or VolumeConfig()
        self.normal = np.ascontiguousarray(imager.probe.matrix[:, 2])  # base frame, unit
        c = self.config
        self._rel = (np.arange(c.n_slices) - 0.5 * (c.n_slices - 1)) * c.slice_spacing_m

    def offsets_m(self, centre_m: float) -> np.ndarray:
        """Out-of-plane offsets (n_slices,) of the slices around ``centre_m``, m."""
        return centre_m + self._rel

    def slice_scene(self, state: SceneState, offset_m: float) -> SceneState:
        """The scene as the slice at ``offset_m`` sees it (translated by −offset · n̂)."""
        return state.moved(-offset_m * self.normal)

    def render_stack(self, ep: Episode, state: SceneState, rng: np.random.Generator,
                     centre_m: float, roi: tuple[int, int, int, int] | None = None) -> np.ndarray:
        """uint8 (n_slices, h, w): the slices around ``centre_m`` (region ``roi`` of each)."""
        x0, y0, x1, y1 = self.imager._roi(roi)
        out = np.empty((self.config.n_slices, y1 - y0, x1 - x0), dtype=np.uint8)
        for k, z in enumerate(self.offsets_m(centre_m)):
            out[k] = self.imager.render(ep, self.slice_scene(state, float(z)), rng,
                                        roi=(x0, y0, x1, y1))
        return out

    def a_scans(self, columns: int) -> int:
        """A-scans of one acquisition over ``columns`` lateral positions per slice."""
        return self.config.n_slices * int(columns)

    def acquisition_s(self, columns: int, slices: int | None = None) -> float:
        """Seconds one acquisition of ``columns`` per slice takes on the instrument (``slices``:
        that many instead of the tracking stack's, e.g. the start's search)."""
        c = self.config
        n = c.n_slices if slices is None else slices
        return n * int(columns) / c.a_scan_rate_hz + n * c.slice_overhead_s
