"""The coarse views of the pixel observations: an image area-averaged to S × S px.

:func:`area_resize` is ``cv2.resize(image, (s, s), interpolation=cv2.INTER_AREA)`` bit for bit
(``tests/test_coarse.py`` compares them), several times faster. At a non-integer reduction (a
350 × 500 px B-scan to 64 × 64 px: 5.47 and 7.81 source px per view px) OpenCV's area resize sums
every view pixel's terms one after another, a chain of dependent float additions per pixel and
source row. This kernel makes the same float32 sums in the same order for each view pixel
(OpenCV's weight tables, ``computeResizeAreaTab``, its row-then-column order), but adds one
source column to the sums of every source row at once (vector instructions), on the image
transposed by OpenCV. Integer reductions and enlargements, where OpenCV takes other paths, are
left to OpenCV.
"""

from __future__ import annotations

import functools
import math

import cv2
import numpy as np
from numba import njit

Table = tuple[np.ndarray, np.ndarray, np.ndarray]  # source index, view index, float32 weight


@functools.lru_cache(maxsize=64)
def area_table(source_px: int, view_px: int) -> Table:
    """The terms of OpenCV's area reduction of ``source_px`` to ``view_px`` along one axis
    (``computeResizeAreaTab`` with one channel), in its order, read-only."""
    scale = 1.0 / (view_px / source_px)  # OpenCV's 1 / inv_scale, rounding included
    src, dst, weight = [], [], []
    for d in range(view_px):
        f1 = d * scale
        f2 = f1 + scale
        cell = min(scale, source_px - f1)
        s2 = min(math.floor(f2), source_px - 1)
        s1 = min(math.ceil(f1), s2)
        if s1 - f1 > 1e-3:
            src.append(s1 - 1), dst.append(d), weight.append((s1 - f1) / cell)
        for s in range(s1, s2):
            src.append(s), dst.append(d), weight.append(1.0 / cell)
        if f2 - s2 > 1e-3:
            src.append(s2), dst.append(d), weight.append(min(f2 - s2, 1.0, cell) / cell)
    table = (np.array(src, dtype=np.int64), np.array(dst, dtype=np.int64),
             np.array(weight, dtype=np.float32))  # fmt: skip
    for a in table:
        a.flags.writeable = False
    return table


def area_resize(image: np.ndarray, s: int) -> np.ndarray:
    """``image`` (uint8, (h, w)) area-averaged to (s, s) uint8, as OpenCV's ``INTER_AREA``."""
    h, w = image.shape
    if h < s or w < s or (h % s == 0 and w % s == 0):  # OpenCV's other paths
        return cv2.resize(np.ascontiguousarray(image), (s, s), interpolation=cv2.INTER_AREA)
    out = np.empty((s, s), dtype=np.uint8)
    _area_resize(cv2.transpose(np.ascontiguousarray(image)), *area_table(w, s),
                 *area_table(h, s), out)  # fmt: skip
    return out


@njit(cache=True, nogil=True)
def _area_resize(columns, xs, xd, xa, ys, yd, ya, out):  # pragma: no cover - compiled
    """OpenCV's ``ResizeArea_Invoker`` for one channel on the transposed image ``columns``
    (w, h): the row sums ``rows[x_view, y]`` (each view column's terms in table order), then
    each view row's sum over its source rows, rounded half to even and saturated."""
    s = out.shape[1]
    rows = np.zeros((s, columns.shape[1]), dtype=np.float32)
    for k in range(xs.shape[0]):
        weight, acc, column = xa[k], rows[xd[k]], columns[xs[k]]
        for y in range(column.shape[0]):
            acc[y] += np.float32(column[y]) * weight
    total = np.zeros(s, dtype=np.float32)
    row = yd[0]
    for j in range(ys.shape[0]):
        beta, y = ya[j], ys[j]
        if yd[j] != row:
            for x in range(s):
                out[row, x] = min(max(np.rint(total[x]), 0.0), 255.0)
                total[x] = beta * rows[x, y]
            row = yd[j]
        else:
            for x in range(s):
                total[x] += beta * rows[x, y]
    for x in range(s):
        out[row, x] = min(max(np.rint(total[x]), 0.0), 255.0)
