"""Images from FRAME datagrams: rows gathered per frame number until the image is whole; on a
volume bench each frame's geometry (window, slice offsets) comes in its SCAN datagram."""

from __future__ import annotations

import numpy as np

from ctr_oct_env.bridge.protocol import Frame, Scan
from ctr_oct_env.envs.image3d import CScan

KEPT_FRAMES = 4  # frames being gathered at once; older ones are given up


class FrameAssembler:
    """Gathers the rows of B-scans of ``shape`` (height_px, width_px) by frame number, or with
    ``shape`` None a volume's C-scans, each of the geometry its :class:`Scan` gives."""

    def __init__(self, shape: tuple[int, int] | None, kept: int = KEPT_FRAMES) -> None:
        self.shape = None if shape is None else tuple(shape)
        self.kept = kept
        self._images: dict[int, np.ndarray] = {}
        self._rows: dict[int, np.ndarray] = {}
        self._scans: dict[int, Scan] = {}

    def add(self, part: Frame, newest: int) -> bool:
        """Store ``part``; False (dropped) if its geometry is not its frame's or it is too old.

        ``newest`` is the newest frame number seen in a TIP.
        """
        shape = (part.height_px, part.width_px)
        if part.frame + self.kept <= newest or shape != self._shape(part.frame, shape):
            return False
        if part.frame not in self._images:
            self._images[part.frame] = np.zeros(shape, dtype=np.uint8)
            self._rows[part.frame] = np.zeros(shape[0], dtype=bool)
            self._forget_old()
        rows = slice(part.row0, part.row0 + part.pixels.shape[0])
        self._images[part.frame][rows] = part.pixels
        self._rows[part.frame][rows] = True
        return True

    def add_scan(self, scan: Scan, newest: int) -> bool:
        """Store a C-scan's geometry; False (dropped) on a plane, for an old frame, or when rows
        of another geometry came first (they are given up: the frame cannot complete)."""
        if self.shape is not None or scan.frame + self.kept <= newest:
            return False
        image = self._images.get(scan.frame)
        if image is not None and image.shape != scan.shape:
            del self._images[scan.frame], self._rows[scan.frame]
            return False
        self._scans[scan.frame] = scan
        self._forget_old()
        return True

    def complete(self, frame: int) -> np.ndarray | CScan | None:
        """The whole B-scan ``frame`` (uint8), a volume's :class:`CScan`, or None while rows
        (or a volume's SCAN) are missing."""
        rows = self._rows.get(frame)
        if rows is None or not rows.all():
            return None
        if self.shape is not None:
            return self._images[frame]
        scan = self._scans.get(frame)
        if scan is None:
            return None
        n, (rows_px, width_px) = len(scan.offsets_m), scan.shape
        stack = self._images[frame].reshape(n, rows_px // n, width_px)
        return CScan(stack, scan.roi, np.array(scan.offsets_m))

    def _shape(self, frame: int, given: tuple[int, int]) -> tuple[int, int]:
        """The geometry rows of ``frame`` must have: the B-scan's, else its SCAN's (the first
        rows' own until the SCAN comes)."""
        if self.shape is not None:
            return self.shape
        scan = self._scans.get(frame)
        if scan is not None:
            return scan.shape
        image = self._images.get(frame)
        return given if image is None else image.shape

    def _forget_old(self) -> None:
        frames = sorted(set(self._images) | set(self._scans))
        for old in frames[: -self.kept]:
            self._images.pop(old, None)
            self._rows.pop(old, None)
            self._scans.pop(old, None)
