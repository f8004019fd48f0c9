"""3-D tip tracking in a C-scan stack: NCC per slice, a peak across slices, sub-slice depth.

:class:`VolumeTracker` runs the paper's NCC tracker (:class:`~ctr_oct_env.tracking.NCCTracker`,
its template, search window, sub-pixel fit and lost tests unchanged) on every slice of a stack
from :class:`~ctr_oct_env.oct.volume.VolumeImager`, searching each slice from the same last
estimate. The fiber is a cylinder crossing the slices, so its NCC peaks on the slice through its
axis and falls off on both sides (to about half ~80 µm off plane): the slice with the highest
peak gives the in-plane position (that slice's sub-pixel peak) and the out-of-plane coordinate
is refined between slices by the vertex of the parabola through the best score and its two
neighbours (at an edge slice, the outer three), clamped to ± half a pitch of the best slice and
never beyond the stack (a parabola extrapolates a fiber's NCC profile badly).

Lost: the best slice's own 2-D tests (``"score"``, ``"edge"``, ``"ridge"``): a tip beyond the
scanned range leaves only speckle or a single wall in every slice and fails the score test.
When the best slice is the first or the last (``z_at_edge``) the estimate stays within the
stack; the next stack, centred there, brackets the tip again. A lost frame leaves the
estimate where it was. The next stack is centred on the new out-of-plane estimate.

Start without the true depth (:func:`depth_from_search`, the ``-v1`` ids): nobody can click a tip
out of plane, so a search C-scan of finely spaced slices over the template window at the
clicked (x, y) gives the depth: the centroid of the slices' mean grey level above its median (a
slice through the capillary shows two walls, one grazing it a broad band, so the profile peaks
either side of the axis and its centroid is the axis). A search whose brightest slice is less
than :data:`SEARCH_MIN_CONTRAST` above the median saw no fiber: the tracker starts lost
(``lost_test="search"``) and says so.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ctr_oct_env.oct.volume import VolumeConfig
from ctr_oct_env.tracking import NCCTracker, TrackResult

__all__ = ["SEARCH_MIN_CONTRAST", "Track3DResult", "VolumeTracker", "depth_from_search",
           "subslice_offset"]

# Grey levels of the brightest search slice's mean over the median: 27-75 with the fiber in the
# window, 0.3 with it 600 µm off the plane (measured over 40 starts when it was chosen).
SEARCH_MIN_CONTRAST = 5.0


def depth_from_search(regions: np.ndarray, offsets_m: np.ndarray) -> tuple[float, bool]:
    """The tip's out-of-plane coordinate (m) from a search stack ``regions`` (n, h, w) at
    ``offsets_m`` (n,), and whether the fiber was seen at all (see the module doc)."""
    means = np.asarray(regions, dtype=np.float64).reshape(len(offsets_m), -1).mean(axis=1)
    weight = np.clip(means - np.median(means), 0.0, None)
    if weight.max() < SEARCH_MIN_CONTRAST:
        return 0.0, False
    return float(np.sum(weight * offsets_m) / np.sum(weight)), True


@dataclass(frozen=True)
class Track3DResult:
    """One tracked stack: tip (x_px, y_px) in the image, z_m out of plane, score, lost flag."""

    x_px: float
    y_px: float
    z_m: float
    score: float  # NCC peak of the best slice
    lost: bool
    lost_test: str | None  # "score", "edge", "ridge": the 2-D tests of the best slice
    best_slice: int
    z_at_edge: bool  # the best slice is the first or the last of the stack
    slice_scores: np.ndarray  # (n_slices,) peak NCC per slice

    @property
    def xy_px(self) -> np.ndarray:
        return np.array([self.x_px, self.y_px])


def subslice_offset(left: float, centre: float, right: float, lo: float = -0.5,
                    hi: float = 0.5) -> float:
    """Vertex of the parabola through (−1, left), (0, centre), (1, right), clamped to [lo, hi]
    (0 when the three points have no maximum)."""
    den = left - 2.0 * centre + right
    if den >= 0.0:  # not a maximum
        return float(np.clip(0.0, lo, hi))
    return float(np.clip(0.5 * (left - right) / den, lo, hi))


class VolumeTracker:
    """The NCC tracker of one B-scan applied to a stack, with a 3-D peak (see the module doc)."""

    def __init__(self, tracker: NCCTracker, volume: VolumeConfig) -> None:
        self.tracker = tracker
        self.volume = volume
        self.z_m = 0.0  # last good out-of-plane estimate, m
        self.found = True  # the start's depth was found (always, when it is given)

    def reset(self, region: np.ndarray, origin_xy: tuple[int, int], tip: np.ndarray,
              found: bool = True) -> None:
        """Template from ``region`` (the slice at the start's depth) at the start (x, y, z_m);
        ``found`` False: the start's search saw no fiber, every update is lost."""
        self.tracker.reset(region, origin_xy, (float(tip[0]), float(tip[1])))
        self.z_m = float(tip[2])
        self.found = found

    def search_roi(self) -> tuple[int, int, int, int]:
        return self.tracker.search_roi()

    def update(self, stack: np.ndarray, origin_xy: tuple[int, int], offsets_m: np.ndarray
               ) -> Track3DResult:
        """Track in ``stack`` (n, h, w) uint8 whose slices lie at ``offsets_m`` (n,) m."""
        stack = np.asarray(stack)
        n = stack.shape[0]
        if stack.ndim != 3 or stack.dtype != np.uint8 or n != len(offsets_m) or n < 3:
            raise ValueError(
                f"stack must be (n >= 3, h, w) uint8 with one offset per slice, got "
                f"{stack.dtype} {stack.shape} and {len(offsets_m)} offsets"
            )
        state = self.tracker.state
        if not self.found:  # nothing was seen at the start: nothing to track, and it says so
            nan = float("nan")
            return Track3DResult(float(state[0]), float(state[1]), self.z_m, nan, True, "search",
                                 -1, False, np.full(n, nan))
        saved = state.copy()
        results: list[TrackResult] = []
        for k in range(n):
            state[:] = saved
            results.append(self.tracker.update(stack[k], origin_xy))
        scores = np.array([r.score for r in results])
        k = int(np.argmax(scores))
        best = results[k]
        state[:] = saved
        edge = k in (0, n - 1)
        if not best.lost:  # parabola through the best and its neighbours (the outer three at
            c = min(max(k, 1), n - 2)  # an edge), vertex within half a pitch of the best slice
            lo, hi = k - c - (0.0 if k == 0 else 0.5), k - c + (0.0 if k == n - 1 else 0.5)
            dz = subslice_offset(scores[c - 1], scores[c], scores[c + 1], lo, hi)
            self.z_m = float(offsets_m[c] + dz * (offsets_m[1] - offsets_m[0]))
            state[0], state[1] = best.peak_x_px, best.peak_y_px
        x, y = float(state[0]), float(state[1])
        return Track3DResult(x, y, self.z_m, float(best.score), best.lost, best.lost_test, k,
                             edge, scores)
