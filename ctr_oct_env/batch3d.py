"""N 3-D simulators stepped together: one compiled call per stage of a 3-D control iteration.

:class:`BatchSimulator3D` holds N volume :class:`~ctr_oct_env.simulator.Simulator` objects and
runs :meth:`Simulator.move` for all of them at once: the stages and kinematics of every env in
one call of the plane batch (:meth:`BatchSimulator.move_stages`), then every slice of every
env's C-scan in one parallel call
(:meth:`BatchSimulator.render_shifted`: slice k is the scene moved by −z_k n̂, as
:meth:`VolumeImager.slice_scene`), then each env's 3-D tracker. The compiled stages are the
single simulator's, on the same arrays, so every env evolves bit for bit as its simulator alone
would (``tests/test_vector.py``), and a simulator stays usable on its own between batched steps
(resets are done on it directly).
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np

from ctr_oct_env.batch import BatchMeasurement, BatchSimulator
from ctr_oct_env.simulator import Measurement, Simulator

__all__ = ["BatchSimulator3D"]


class BatchSimulator3D:
    """N 3-D simulators stepped by batched compiled calls (see the module docstring)."""

    def __init__(self, sims: Sequence[Simulator]) -> None:
        if not sims:
            raise ValueError("BatchSimulator3D needs at least one simulator")
        self.sims: list[Simulator] = []
        self._n_slices = sims[0].config.volume.n_slices
        for sim in sims:
            self._check(sim)
            self.sims.append(sim)
        self.batch = BatchSimulator(self.sims)
        tracker = sims[0].config.tracker
        (tw, th), (mx, my) = tracker.template_size_px, tracker.search_margin_px
        self._window = (th + 2 * my + 1, tw + 2 * mx + 1)
        self._out = np.zeros((len(self.sims) * self._n_slices, *self._window), dtype=np.uint8)

    @property
    def num_envs(self) -> int:
        return len(self.sims)

    @property
    def timings(self) -> dict[str, float]:
        """s spent per stage of :meth:`move`, summed over calls."""
        return self.batch.timings

    def adopt(self, i: int, sim: Simulator) -> None:
        """Env ``i`` now runs ``sim`` (after a reset that built a new simulator)."""
        self._check(sim)
        self.sims[i] = sim
        self.batch.adopt(i, sim)

    def refresh_episode(self, i: int) -> None:
        """Env ``i``'s simulator started a new episode (new sample and texture arrays)."""
        self.batch.refresh_episode(i)

    def _check(self, sim: Simulator) -> None:
        if sim.config.volume.n_slices != self._n_slices:
            raise ValueError(
                "every simulator of a 3-D batch needs the same slice count: "
                f"{sim.config.volume.n_slices} is not {self._n_slices}"
            )

    def move(self, q_targets: np.ndarray, rngs: Sequence[np.random.Generator],
             active: np.ndarray) -> BatchMeasurement:
        """:meth:`Simulator.move` of every ``active`` env at ``q_targets[i]`` (N, 2n)."""
        stages = self.batch.move_stages(q_targets, active)
        good = np.flatnonzero(stages.ok)
        n = self._n_slices
        jobs = len(good) * n
        env = np.repeat(good, n)
        shift, direction = np.empty((jobs, 3)), np.empty((jobs, 3))
        roi = np.empty((jobs, 4), dtype=np.int64)
        plans = []
        for g, i in enumerate(good):
            sim = self.sims[i]
            plan = sim.acquisition()
            plans.append(plan)
            state = sim.state
            d = state.fiber_direction  # SceneState renormalises it on every move: so do we
            rows = slice(g * n, (g + 1) * n)
            direction[rows] = d / float(np.linalg.norm(d))
            shift[rows] = [-float(z) * sim.volume.normal for z in plan[1]]
            roi[rows] = plan[0]
        self.batch.render_shifted(env, shift, direction, roi, rngs, self._out)
        clock = time.perf_counter()
        measurements: list[Measurement | None] = [None] * self.num_envs
        for g, i in enumerate(good):
            sim, (box, offsets) = self.sims[i], plans[g]
            x0, y0, x1, y1 = box
            stack = self._out[g * n : (g + 1) * n, : y1 - y0, : x1 - x0].copy()
            act = sim.actuators
            q = act.q_actual
            measurements[i] = sim.measurement(q, act.q_commanded, bool(stages.limited[i].any()),
                                              sim.stage_motion_s(q), stack, box, offsets)
        self.batch.tick("tracking", clock)
        return BatchMeasurement(stages.ok, stages.errors, measurements)
