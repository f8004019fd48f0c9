"""``CTROCT3D-Image-v0``: 3-D positioning from the C-scan's slices and two scan maps (pixels)."""

from __future__ import annotations

import cv2
import gymnasium as gym
import numpy as np

from ctr_oct_env.envs.base3d import CTROCT3DEnv
from ctr_oct_env.envs.image import TARGET_MARK_SIGMA_PX
from ctr_oct_env.simulator3d import Measurement3D
from ctr_oct_env.tasks3d import Errors3D

SCAN_OUTLINE = 96  # grey level of the scanned region's outline in the maps


def _mark(u: float, v: float, s: int) -> np.ndarray:
    """A Gaussian mark (σ = TARGET_MARK_SIGMA_PX) peaking at 255 at map pixel (u, v)."""
    yy, xx = np.mgrid[0:s, 0:s]
    g = np.exp(-((xx - u) ** 2 + (yy - v) ** 2) / (2 * TARGET_MARK_SIGMA_PX**2))
    return np.round(255 * g).astype(np.uint8)


def scan_maps(roi: tuple[int, int, int, int], offsets_m: np.ndarray, target: np.ndarray,
              shape: tuple[int, int], half_depth_m: float, s: int) -> np.ndarray:
    """The two map channels (2, s, s) uint8 of one acquisition.

    Plane map: the B-scan field (x across, depth down, ``shape`` = (height, width) px) with the
    scanned window's outline and the target (x, y). En-face map: x across, out-of-plane z down
    over ± ``half_depth_m``, with the slab the slices cover over the window's columns and the
    target (x, z). ``target`` is [x_px, y_px, z_m].
    """
    height, width = shape
    fx, fy, fz = s / width, s / height, s / (2.0 * half_depth_m)
    x0, y0, x1, y1 = roi
    z0, z1 = float(offsets_m[0]), float(offsets_m[-1])
    plane, face = np.zeros((s, s), np.uint8), np.zeros((s, s), np.uint8)
    cv2.rectangle(plane, (int(x0 * fx), int(y0 * fy)), (int((x1 - 1) * fx), int((y1 - 1) * fy)),
                  SCAN_OUTLINE, 1)
    zr = [int(np.clip((z + half_depth_m) * fz, 0, s - 1)) for z in (z0, z1)]
    cv2.rectangle(face, (int(x0 * fx), zr[0]), (int((x1 - 1) * fx), zr[1]), SCAN_OUTLINE, 1)
    u = (target[0] + 0.5) * fx - 0.5
    plane = np.maximum(plane, _mark(u, (target[1] + 0.5) * fy - 0.5, s))
    face = np.maximum(face, _mark(u, (target[2] + half_depth_m) * fz - 0.5, s))
    return np.stack([plane, face])


def image3d_observation(m: Measurement3D, target: np.ndarray, shape: tuple[int, int],
                        half_depth_m: float, s: int) -> np.ndarray:
    """The ``CTROCT3D-Image-v0`` observation (n_slices + 2, s, s) uint8 of one iteration."""
    slices = [cv2.resize(np.ascontiguousarray(k), (s, s), interpolation=cv2.INTER_AREA)
              for k in m.stack]
    return np.concatenate([np.stack(slices), scan_maps(m.roi, m.offsets_m, target, shape,
                                                       half_depth_m, s)])


class Image3DEnv(CTROCT3DEnv):
    """Move the CTR tip to a target point in the volume, observing the C-scan (pixels).

    Same task, actions, rewards, starts and ends as ``CTROCT3D-Coords-v0`` (see
    :class:`~ctr_oct_env.envs.coords3d.Coords3DEnv`); only the observation differs. The 3-D
    tracker still runs: it places the next C-scan (around the last tracked tip, as on the
    bench) and gives the lost-track end and ``info``. No extra acquisition: the agent sees the
    stack the step acquired, and ``bench_s`` is the Coords id's.

    ## Observation Space
    ``Box(0, 255, (n_slices + 2, S, S), uint8)``, channel-first (SB3's ``CnnPolicy`` works as
    is), S = ``image_size_px`` (64), n_slices = 3 by default:

    - channels 0 … n_slices − 1: the slices of this step's C-scan (the tracker's search window,
      113 × 65 px by default, clipped at the image edge), area-resampled to S × S; the fiber
      is sharpest in the slice nearest its axis;
    - channel n_slices: the plane map, the whole B-scan field at S × S with the scanned
      window's outline (grey 96) and the target (x, y) as a Gaussian mark (σ = 1.5 map
      px, peak 255);
    - channel n_slices + 1: the en-face map, x across the field and the out-of-plane offset
      down over ± ``volume_half_um``, with the slab the slices span over the window's columns
      (outline, grey 96) and the target (x, z) marked the same way.

    The maps show where the instrument scanned, which follows the tracker: they carry its
    estimate as geometry, not as numbers.
    """

    def _make_observation_space(self) -> gym.spaces.Box:
        n, s = self.sim.config.volume.n_slices, self.config.image_size_px
        return gym.spaces.Box(0, 255, shape=(n + 2, s, s), dtype=np.uint8)

    def _observe(self, m: Measurement3D, errors: Errors3D) -> np.ndarray:
        return image3d_observation(m, self.target, (self.height_px, self.width_px),
                                   self.config.task.volume_half_um * 1e-6,
                                   self.config.image_size_px)
