"""``CTROCT-Image-v1``: positioning from B-scan crops."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from ctr_oct_env.envs.base import CTROCTEnv
from ctr_oct_env.envs.coarse import area_resize
from ctr_oct_env.envs.config import EnvConfig
from ctr_oct_env.simulator import Measurement
from ctr_oct_env.tasks import Errors, PositioningTask

TARGET_MARK_SIGMA_PX = 1.5  # width of the target mark in the coarse view, px of that view


def target_mark(target_px: np.ndarray, frame_shape: tuple[int, int], s: int) -> np.ndarray:
    """Channel 1: a Gaussian mark at the target in the coarse ``s`` × ``s`` view (uint8)."""
    height, width = frame_shape
    cx = (target_px[0] + 0.5) * s / width - 0.5
    cy = (target_px[1] + 0.5) * s / height - 0.5
    yy, xx = np.mgrid[0:s, 0:s]
    g = np.exp(-((xx - cx) ** 2 + (yy - cy) ** 2) / (2 * TARGET_MARK_SIGMA_PX**2))
    return np.round(255 * g).astype(np.uint8)


def fine_crop(frame: np.ndarray, target_px: np.ndarray, s: int) -> np.ndarray:
    """Channel 2: the ``s`` × ``s`` native-resolution crop centred on the target (0 outside)."""
    height, width = frame.shape
    x0 = int(np.round(target_px[0])) - s // 2
    y0 = int(np.round(target_px[1])) - s // 2
    crop = np.zeros((s, s), dtype=np.uint8)
    xs, ys = max(x0, 0), max(y0, 0)
    xe, ye = min(x0 + s, width), min(y0 + s, height)
    crop[ys - y0 : ye - y0, xs - x0 : xe - x0] = frame[ys:ye, xs:xe]
    return crop


def image_observation(
    frame: np.ndarray, target_px: np.ndarray, s: int, mark: np.ndarray | None = None
) -> np.ndarray:
    """The ``CTROCT-Image-v1`` observation of one full B-scan (uint8, (3, s, s))."""
    coarse = area_resize(frame, s)
    mark = target_mark(target_px, frame.shape, s) if mark is None else mark
    return np.stack([coarse, mark, fine_crop(frame, target_px, s)])


class ImageEnv(CTROCTEnv):
    """Move the CTR tip to a target, observing B-scan crops (pixels, no tracker coordinates).

    Same task, actions, rewards, starts and ends as ``CTROCT-Coords-v1`` (see
    :class:`~ctr_oct_env.envs.coords.CoordsEnv`); only the observation differs. The NCC tracker
    still runs, for the lost-track end and for ``info``.

    ## Observation Space
    ``Box(0, 255, (3, S, S), uint8)``, channel-first (SB3's ``CnnPolicy`` works as is), S =
    ``image_size_px`` (64):

    - channel 0: the whole B-scan, area-averaged to S × S (the tip is in view whenever it is in
      the field);
    - channel 1: the target in that coarse view, a Gaussian mark (σ = 1.5 coarse px) peaking at
      255, so the target is recoverable;
    - channel 2: an S × S crop of the B-scan at native resolution (6.0 µm × 10.1 µm per px)
      centred on the target (zero outside the image): fine enough near the target for a 20 µm
      tolerance.
    """

    needs_full_frame = True
    observes_image = True
    def _make_observation_space(self) -> gym.spaces.Box:
        s = self.config.image_size_px
        return gym.spaces.Box(0, 255, shape=(3, s, s), dtype=np.uint8)

    def _observe(self, m: Measurement, errors: Errors) -> np.ndarray:
        key = (tuple(self.target_px), self.config.image_size_px)
        if getattr(self, "_mark_key", None) != key:  # the same mark all episode: draw it once
            self._mark_key, self._mark = key, target_mark(self.target_px, m.image.shape, key[1])
        return image_observation(m.image, self.target_px, key[1], self._mark)

    @classmethod
    def observe_tracker(cls, task: PositioningTask, config: EnvConfig, tracked_px: np.ndarray,
                        target_px: np.ndarray, tracked_error_um: np.ndarray, score: float,
                        image: np.ndarray | None = None) -> np.ndarray:
        if image is None:
            raise ValueError("the Image ids observe the whole B-scan: give its image")
        return image_observation(image, target_px, config.image_size_px)
