"""``CTROCT3D-Image-v2``: 3-D positioning from the C-scan's slices, two scan maps and an
out-of-plane cue (pixels; ``-v1`` and ``-v0`` without the cue)."""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from ctr_oct_env.envs.base3d import CTROCT3DEnv
from ctr_oct_env.envs.coarse import area_resize
from ctr_oct_env.envs.config import EnvConfig
from ctr_oct_env.envs.image import TARGET_MARK_SIGMA_PX
from ctr_oct_env.simulator import Measurement
from ctr_oct_env.tasks import Errors, PositioningTask

SCAN_MARK = 128  # peak grey level of the scan's centre mark in the maps (the target's: 255)
# tanh scale of the -v2 out-of-plane cue: ξ = 30 µm lies ~9 px of S = 64 off the middle row,
# offsets past ~250 µm near the edge (a design choice, as FINE_ERROR_SCALE_UM of the Coords ids)
CUE_SCALE_UM = 100.0


@dataclass(frozen=True)
class CScan:
    """One C-scan as the observation reads it (a :class:`~ctr_oct_env.simulator.Measurement`
    has the same fields): its slices ``stack`` (n, h, w) uint8 over the window ``roi``
    (x0, y0, x1, y1) px, at ``offsets_m`` (n,) from the B-scan plane (m)."""

    stack: np.ndarray
    roi: tuple[int, int, int, int]
    offsets_m: np.ndarray


def _mark(u: float, v: float, s: int, peak: float = 255.0) -> np.ndarray:
    """A Gaussian mark (σ = TARGET_MARK_SIGMA_PX) at map pixel (u, v), sub-pixel placed."""
    yy, xx = np.mgrid[0:s, 0:s]
    g = np.exp(-((xx - u) ** 2 + (yy - v) ** 2) / (2 * TARGET_MARK_SIGMA_PX**2))
    return np.round(peak * g).astype(np.uint8)


def _cell(value: float, lo: float, hi: float, s: int) -> float:
    """Where ``value`` of the extent [lo, hi) falls on s cells (cell k centred at k)."""
    return (value - lo) / (hi - lo) * s - 0.5


def slab_centre_m(offsets_m: np.ndarray) -> float:
    """The out-of-plane centre (m) of the slab a C-scan's slices span (their ``offsets_m``)."""
    return 0.5 * (float(offsets_m[0]) + float(offsets_m[-1]))


def scan_views(roi: tuple[int, int, int, int], offsets_m: np.ndarray, target: np.ndarray,
               shape: tuple[int, int], half_depth_m: float, s: int) -> np.ndarray:
    """The three geometry channels (3, s, s) uint8 of one acquisition (``target`` is
    [x_px, y_px, z_m], ``shape`` the B-scan's (height, width) px).

    0: the target in the scanned window's frame (the slices' frame), zero when outside it;
    1: plane map, the whole B-scan field (x across, depth down) with the target and the
    window's centre; 2: en-face map, x across and the out-of-plane offset down over
    ± ``half_depth_m``, with the target and the centre of the slab the slices span.
    """
    height, width = shape
    x0, y0, x1, y1 = roi
    tx, ty, tz = (float(v) for v in target)
    cx, cy = 0.5 * (x0 + x1 - 1), 0.5 * (y0 + y1 - 1)
    cz = slab_centre_m(offsets_m)

    def x_map(x: float) -> float:
        return _cell(x, -0.5, width - 0.5, s)

    def y_map(y: float) -> float:
        return _cell(y, -0.5, height - 0.5, s)

    def z_map(z: float) -> float:
        return _cell(z, -half_depth_m, half_depth_m, s)

    window = _mark(_cell(tx, x0 - 0.5, x1 - 0.5, s), _cell(ty, y0 - 0.5, y1 - 0.5, s), s)
    plane = np.maximum(_mark(x_map(tx), y_map(ty), s), _mark(x_map(cx), y_map(cy), s, SCAN_MARK))
    face = np.maximum(_mark(x_map(tx), z_map(tz), s), _mark(x_map(cx), z_map(cz), s, SCAN_MARK))
    return np.stack([window, plane, face])


def out_of_plane_cue(offset_m: float, s: int) -> np.ndarray:
    """The -v2 cue (1, s, s) uint8: the target's out-of-plane offset from the slab's centre
    ``offset_m`` (m) as a horizontal band, a Gaussian row profile (σ = TARGET_MARK_SIGMA_PX,
    peak 255) centred at row (s - 1) / 2 + (s / 2)·tanh(offset / CUE_SCALE_UM), the same in
    every column: the middle row when the slab is centred on the target, lower when the target
    lies deeper along the normal."""
    row = (s - 1) / 2 + s / 2 * np.tanh(offset_m * 1e6 / CUE_SCALE_UM)
    profile = np.exp(-((np.arange(s) - row) ** 2) / (2 * TARGET_MARK_SIGMA_PX**2))
    return np.repeat(np.round(255.0 * profile).astype(np.uint8)[None, :, None], s, axis=2)


def image3d_observation(m: Measurement | CScan, target: np.ndarray, shape: tuple[int, int],
                        half_depth_m: float, s: int, cue: bool = False) -> np.ndarray:
    """The ``CTROCT3D-Image`` observation (n_slices + 3, s, s) uint8 of one iteration's
    C-scan ``m`` (its stack, window and offsets); with ``cue`` (-v2) one more channel,
    :func:`out_of_plane_cue`."""
    slices = [area_resize(k, s) for k in m.stack]
    views = [np.stack(slices), scan_views(m.roi, m.offsets_m, target, shape, half_depth_m, s)]
    if cue:
        views.append(out_of_plane_cue(float(target[2]) - slab_centre_m(m.offsets_m), s))
    return np.concatenate(views)


class Image3DEnv(CTROCT3DEnv):
    """Move the CTR tip to a target point in the volume, observing the C-scan (pixels).

    Same task, actions, rewards, starts and ends as ``CTROCT3D-Coords-v1`` (see
    :class:`~ctr_oct_env.envs.coords3d.Coords3DEnv`); only the observation differs. The 3-D
    tracker still runs: it places the next C-scan (around the last tracked tip, as on the
    bench) and gives the lost-track end and ``info``. No extra acquisition: the agent sees the
    stack the step acquired, and ``bench_s`` is the Coords id's.

    ## Observation Space
    ``Box(0, 255, (n_slices + 4, S, S), uint8)`` on ``-v2`` (``n_slices + 3`` on ``-v1`` and
    ``-v0``), channel-first (SB3's ``CnnPolicy`` works as is), S = ``image_size_px`` (64),
    n_slices = 3 by default:

    - channels 0 … n_slices − 1: the slices of this step's C-scan (the tracker's search window,
      113 × 65 px by default, clipped at the image edge), area-resampled to S × S; the fiber
      is sharpest in the slice nearest its axis;
    - channel n_slices: the target in the window's frame (the slices' frame), a Gaussian mark
      (σ = 1.5 px of S, peak 255, sub-pixel placed), blank when the target is outside it;
    - channel n_slices + 1: the plane map, the whole B-scan field at S × S with the target
      (x, y) marked the same way and the scanned window's centre (peak 128);
    - channel n_slices + 2: the en-face map, x across the field and the out-of-plane offset
      down over ± ``volume_half_um``, with the target (x, z) and the centre of the slab the
      slices span (peak 128).

    - channel n_slices + 3, on ``-v2`` only (``out_of_plane_cue``): the target's out-of-plane
      offset from the centre of the slab the slices span, a horizontal band whose row is
      (S − 1)/2 + (S/2)·tanh(offset / 100 µm) (:func:`out_of_plane_cue`). The en-face map
      holds the same offset as the distance between two marks, which a small CNN did not
      learn to read (docs/3d.md); the band puts it in one place, as the target's mark in the
      window's frame does in the plane.

    The maps show where the instrument scanned, which follows the tracker: they carry its
    estimate as geometry, not as numbers.
    """

    observes_image = True
    own_versions = (2,)  # -v2: the out-of-plane cue

    def _make_observation_space(self) -> gym.spaces.Box:
        n, s = self.sim.config.volume.n_slices, self.config.image_size_px
        n_views = n + 3 + int(self.config.out_of_plane_cue)
        return gym.spaces.Box(0, 255, shape=(n_views, s, s), dtype=np.uint8)

    def _observe(self, m: Measurement, errors: Errors) -> np.ndarray:
        return self.observe_tracker(self.task, self.config, m.tracked, self.target,
                                    errors.tracked_um, m.track.score, m)

    @classmethod
    def observe_tracker(cls, task: PositioningTask, config: EnvConfig, tracked_px: np.ndarray,
                        target_px: np.ndarray, tracked_error_um: np.ndarray, score: float,
                        image: Measurement | CScan | None = None) -> np.ndarray:
        """The observation of a bench's C-scan ``image`` (its stack, window and offsets, see
        :class:`CScan`; the tracker's outputs only place the maps' marks through it)."""
        if image is None:
            raise ValueError("the volume's Image ids observe the C-scan: give it (a CScan)")
        return image3d_observation(image, target_px, (task.height_px, task.width_px),
                                   config.task.volume_half_um * 1e-6, config.image_size_px,
                                   cue=config.out_of_plane_cue)
