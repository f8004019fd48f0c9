"""N simulators stepped together: each stage of a control iteration is one compiled call.

:class:`BatchSimulator` holds N :class:`~ctr_oct_env.simulator.Simulator` objects (one per env,
each with its own robot, stages, probe, sample and tracker, so per-env domain randomization is
kept) and runs :meth:`Simulator.move` for all of them at once: a numba ``prange`` over the envs
for the stages, the kinematics and the scene, then one for the B-scan windows, then the NCC
tracker per env (OpenCV). The compiled stages are the very functions the single simulator
calls, on the same arrays (the batch holds references to each simulator's own state arrays and
updates them in place), so every env evolves bit for bit as its simulator alone would, and a
simulator stays usable on its own between batched steps (resets are done on it directly).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit, prange, typed

from ctr_oct_env.actuators import _step as stage_step
from ctr_oct_env.kinematics import CompliantKinematics, KinematicsError, RigidKinematics
from ctr_oct_env.kinematics._continuation import (
    NO_CONVERGENCE,
    NON_FINITE,
    OK,
    SNAPPING,
    solve_warm,
)
from ctr_oct_env.kinematics._shooting import nodes
from ctr_oct_env.kinematics.rigid import _rigid_backbone
from ctr_oct_env.oct import SceneState
from ctr_oct_env.oct import kernels as K
from ctr_oct_env.simulator import Measurement, Simulator
from ctr_oct_env.tracking import search_window

__all__ = ["BatchMeasurement", "BatchSimulator", "BatchStages"]

COMPLIANT, RIGID = 0, 1
FAILURE_REASONS = {SNAPPING: "snapping", NO_CONVERGENCE: "no_convergence", NON_FINITE: "non_finite"}


def _physics_py(active, targets, noise, q_cmd, q_out, q_sc, q_act, limited, max_step, quantum,
             drive, play, lim_a, lim_b, model, robot, warm_q, warm_c, has_warm, solver,
             rigid_spacing, fiber_length, node_pos, node_rad, node_count, tip, direction, status,
             done, shots, cold):  # pragma: no cover - numba
    """Stages, then kinematics and the fiber end, for the active envs (see the module doc).

    ``robot[i]`` is (7, n): β_home, ℓ, straight lengths, κ, EI, GJ, outer radii (SI);
    ``solver[i]`` holds the compliant model's n_nodes, tolerance, max Newton iterations, trust
    radius, min substep and max shots. Writes the nodes into ``node_pos[i]``/``node_rad[i]``
    (``node_count[i]`` of them), the fiber end, and a status per env (0: OK).
    """
    for k in prange(active.shape[0]):
        i = np.int64(k)  # prange counts unsigned; typed lists index signed
        if not active[i]:
            continue
        stage_step(targets[i], q_cmd[i], q_out[i], q_sc[i], max_step[i], quantum[i], drive[i],
                   play[i], noise[i], lim_a[i], lim_b[i], q_act[i], limited[i])
        r = robot[i]
        q = q_act[i]
        if model[i] == COMPLIANT:
            sv = solver[i]
            st, dn, sh, cd, _, alpha, beta, _, _ = solve_warm(
                q, r[0], r[1], r[2], r[3], r[4], r[5], int(sv[0]), sv[1], int(sv[2]), sv[3],
                sv[4], int(sv[5]), warm_q[i], warm_c[i], has_warm[i])
            status[i], done[i], shots[i], cold[i] = st, dn, sh, cd
            if st != OK:
                continue
            _, pos, frames, _, rad = nodes(warm_c[i], alpha, beta, r[1], r[2], r[3], r[4], r[5],
                                           int(sv[0]), r[6])
        else:
            n = r.shape[1]
            alpha = np.empty(n)
            beta = np.empty(n)
            for t in range(n):
                alpha[t] = q[2 * t]
                beta[t] = r[0, t] + q[2 * t + 1]
            _, pos, frames, rad = _rigid_backbone(alpha, beta, r[1], r[2], r[3], r[4], r[6],
                                                  rigid_spacing[i])
            status[i] = OK
        count = pos.shape[0]
        node_count[i] = count
        node_pos[i][:count] = pos
        node_rad[i][:count] = rad
        last = frames.shape[0] - 1
        K.fiber_end(pos[count - 1], frames[last, :, 2].copy(), fiber_length[i], tip[i],
                    direction[i])


def _images_py(render, roi, full, track_state, tw, th, mx, my, width, height, px_x, px_y, rot,
            origin, tip, direction, node_pos, node_rad, node_count, static_fib, beam, opt,
            wall_intensity, grow, tex_re, tex_im, tube_band, first_signal, field, bank, oy, ox,
            nc, ns, fpn, lut, lut_base, lut_shift, windows, tip_px):  # pragma: no cover
    """The tip pixel and the B-scan region of each env to ``render`` (its tracker's search
    window, or the full frame when ``full``), into ``windows[i][:y1 - y0, :x1 - x0]``."""
    for k in prange(render.shape[0]):
        i = np.int64(k)
        if not render[i]:
            continue
        K.pixel_of(rot[i], origin[i], tip[i], px_x, px_y, width, tip_px[i])
        if full:
            x0, y0, x1, y1 = 0, 0, width, height
        else:
            x0, y0, x1, y1 = search_window(track_state[i], tw, th, mx, my, width, height)
        roi[i, 0], roi[i, 1], roi[i, 2], roi[i, 3] = x0, y0, x1, y1
        count = node_count[i]
        K.render_u8(x0, y0, x1, y1, width, height, px_x, px_y, rot[i], origin[i], tip[i],
                    direction[i], node_pos[i][:count], node_rad[i][:count], static_fib[i],
                    beam[i], opt[i], wall_intensity[i], grow[i], tex_re[i], tex_im[i],
                    tube_band[i], first_signal[i], field[i], bank[i], oy[i], ox[i], nc[i], ns[i],
                    fpn[i], lut[i], lut_base[i], lut_shift[i], windows[i][: y1 - y0, : x1 - x0])


def _shifted_py(env, shift, direction, roi, width, height, px_x, px_y, rot, origin, tip,
                node_pos, node_rad, node_count, static_fib, beam, opt, wall_intensity, grow,
                tex_re, tex_im, tube_band, first_signal, field, bank, oy, ox, nc, ns, fpn, lut,
                lut_base, lut_shift, out):  # pragma: no cover - numba
    """Job j: region ``roi[j]`` of env ``env[j]``'s scene moved by ``shift[j]`` into ``out[j]``."""
    for k in prange(env.shape[0]):
        j = np.int64(k)
        i = env[j]
        count = node_count[i]
        moved_tip = tip[i] + shift[j]
        points = node_pos[i][:count] + shift[j]
        x0, y0, x1, y1 = roi[j, 0], roi[j, 1], roi[j, 2], roi[j, 3]
        K.render_u8(x0, y0, x1, y1, width, height, px_x, px_y, rot[i], origin[i], moved_tip,
                    direction[j], points, node_rad[i][:count], static_fib[i], beam[i], opt[i],
                    wall_intensity[i], grow[i], tex_re[i], tex_im[i], tube_band[i],
                    first_signal[i], field[i], bank[i], oy[j], ox[j], nc[j], ns[j], fpn[i],
                    lut[i], lut_base[i], lut_shift[i], out[j, : y1 - y0, : x1 - x0])


# Each batched stage compiled twice: over the envs in parallel, and in one thread for a batch
# too small to pay for waking the other one.
_physics = njit(cache=True, parallel=True)(_physics_py)
_images = njit(cache=True, parallel=True)(_images_py)
_physics_serial = njit(cache=True)(_physics_py)
_images_serial = njit(cache=True)(_images_py)
_shifted = njit(cache=True, parallel=True)(_shifted_py)
_shifted_serial = njit(cache=True)(_shifted_py)
PARALLEL_FROM = 4  # envs


# The typed lists of the batch's arrays are built and updated through these compiled helpers:
# cached on disk per array type, they load in a new process where typed.List's own methods
# would compile again for every array type (seconds per process).
@njit(cache=True)
def _list_of(first):  # pragma: no cover - numba
    out = typed.List()
    out.append(first)
    return out


@njit(cache=True)
def _push(items, value):  # pragma: no cover - numba
    items.append(value)


@njit(cache=True)
def _put(items, i, value):  # pragma: no cover - numba
    items[i] = value


@dataclass
class BatchStages:
    """The stages and kinematics of one batched iteration; row i is env i."""

    ok: np.ndarray  # (N,) bool: the env was stepped and its solve succeeded
    errors: list[KinematicsError | None]  # the failure of each env (None: none, or not stepped)
    limited: np.ndarray  # (N, 2n) bool: the stage hit a limit


@dataclass
class BatchMeasurement:
    """One batched control iteration; row i is env i. Rows of failed solves are stale."""

    ok: np.ndarray  # (N,) bool: the env was stepped and its solve succeeded
    errors: list[KinematicsError | None]  # the failure of each env (None: none, or not stepped)
    measurements: list[Measurement | None]  # per env, as Simulator.move would return


class BatchSimulator:
    """N simulators stepped by batched compiled calls (see the module docstring).

    ``full_frame``: render whole B-scans (the Image env) instead of the trackers' windows.
    """

    def __init__(self, sims: Sequence[Simulator], full_frame: bool = False) -> None:
        if not sims:
            raise ValueError("BatchSimulator needs at least one simulator")
        self.full_frame = full_frame
        self.sims: list[Simulator] = []
        first = sims[0]
        self._geometry = (first.config.imaging.shape, first.config.imaging.pixel_size_m,
                          first.config.tracker.template_size_px,
                          first.config.tracker.search_margin_px, first.robot.n_tubes)
        self._lists: dict[str, typed.List] = {}
        self._py: dict[str, list[np.ndarray]] = {}  # the same arrays, for Python-side reads
        n = len(sims)
        self._tip = np.zeros((n, 3))
        self._dir = np.zeros((n, 3))
        self._tip_px = np.zeros((n, 3))
        self._roi = np.zeros((n, 4), dtype=np.int64)
        self._node_count = np.zeros(n, dtype=np.int64)
        self._scalars = {k: np.zeros(n, dtype=d) for k, d in _SCALARS.items()}
        self._noisy = np.zeros(n, dtype=np.bool_)
        self.timings: dict[str, float] = {}  # s spent per stage of move(), summed over calls
        for sim in sims:
            self._append(sim)

    @property
    def num_envs(self) -> int:
        return len(self.sims)

    # -- which arrays of which simulator --
    def adopt(self, i: int, sim: Simulator) -> None:
        """Env ``i`` now runs ``sim`` (after a reset that built a new simulator).

        The state arrays are shared with ``sim``; its constant parameters (stage limits, robot,
        solver settings, probe, imager) are read here, once.
        """
        self._check(sim)
        self.sims[i] = sim
        for name, value in self._arrays(sim).items():
            _put(self._lists[name], i, value)
            self._py[name][i] = value
        self._set_scalars(i, sim)

    def refresh_episode(self, i: int) -> None:
        """Env ``i``'s simulator started a new episode (new sample and texture arrays)."""
        ep = self.sims[i].episode
        assert ep is not None
        for name, value in _episode_arrays(ep).items():
            _put(self._lists[name], i, value)
            self._py[name][i] = value
        self._scalars["wall_intensity"][i] = ep.wall_intensity

    def _append(self, sim: Simulator) -> None:
        self._check(sim)
        self.sims.append(sim)
        for name, value in self._arrays(sim).items():
            if name in self._lists:
                _push(self._lists[name], value)
            else:
                self._lists[name] = _list_of(value)
            self._py.setdefault(name, []).append(value)
        self._set_scalars(len(self.sims) - 1, sim)

    def _check(self, sim: Simulator) -> None:
        geometry = (sim.config.imaging.shape, sim.config.imaging.pixel_size_m,
                    sim.config.tracker.template_size_px, sim.config.tracker.search_margin_px,
                    sim.robot.n_tubes)
        if geometry != self._geometry:
            raise ValueError(
                "every simulator of a batch needs the same image geometry, tracker window and "
                f"tube count: {geometry} is not {self._geometry}"
            )
        if sim.episode is None:
            raise ValueError("reset() a simulator before it joins a batch")

    def _arrays(self, sim: Simulator) -> dict[str, np.ndarray]:
        kin = sim.kinematics
        h, w = sim.config.imaging.shape
        if self.full_frame:
            win = (h, w)
        else:
            tracker = sim.config.tracker
            (tw, th), (mx, my) = tracker.template_size_px, tracker.search_margin_px
            win = (th + 2 * my + 1, tw + 2 * mx + 1)
        compliant = isinstance(kin, CompliantKinematics)
        max_nodes = kin.n_nodes + 2 * sim.robot.n_tubes + 2 if compliant else kin.max_nodes
        return {
            **sim.actuators.batch_arrays(), **kin.batch_arrays(), **sim.imager.batch_arrays(),
            "node_pos": np.zeros((max_nodes, 3)), "node_rad": np.zeros(max_nodes),
            "track_state": sim.tracker.state, "window": np.zeros(win, dtype=np.uint8),
            "limited": np.zeros(2 * sim.robot.n_tubes, dtype=np.bool_),
            **_episode_arrays(sim.episode),
        }  # fmt: skip

    def _set_scalars(self, i: int, sim: Simulator) -> None:
        kin = sim.kinematics
        s = self._scalars
        s["model"][i] = COMPLIANT if isinstance(kin, CompliantKinematics) else RIGID
        s["rigid_spacing"][i] = kin.node_spacing_m if isinstance(kin, RigidKinematics) else 1.0
        s["fiber_length"][i] = sim.config.fiber.length_m
        for name, value in sim.imager.batch_scalars().items():
            s[name][i] = value
        s["wall_intensity"][i] = sim.episode.wall_intensity
        self._noisy[i] = sim.actuators.config.repeatability

    # -- one batched control iteration --
    def move(
        self, q_targets: np.ndarray, rngs: Sequence[np.random.Generator], active: np.ndarray
    ) -> BatchMeasurement:
        """:meth:`Simulator.move` of every ``active`` env at ``q_targets[i]`` (N, 2n)."""
        n = self.num_envs
        lists, s = self._lists, self._scalars
        stages = self.move_stages(q_targets, active)
        ok = stages.ok
        clock = time.perf_counter()
        oy, ox = np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64)
        nc, ns = np.zeros(n, dtype=np.float32), np.zeros(n, dtype=np.float32)
        for i in np.flatnonzero(ok):  # OCTImager.render's 3 uniforms, after a good solve only
            oy[i], ox[i], c, sn = self.sims[i].imager.draw(rngs[i])
            nc[i], ns[i] = c, sn
        (h, w), px, (tw, th), (mx, my), _ = self._geometry
        images = _images if n >= PARALLEL_FROM else _images_serial
        clock = self.tick("draws", clock)
        images(ok, self._roi, self.full_frame, lists["track_state"], tw, th, mx, my, w, h,
                px[0], px[1], lists["rot"], lists["origin"], self._tip, self._dir,
                lists["node_pos"], lists["node_rad"], self._node_count, lists["static_fib"],
                lists["beam"], lists["opt"], s["wall_intensity"], lists["grow"],
                lists["tex_re"], lists["tex_im"], s["tube_band"], lists["first_signal"],
                lists["field"], lists["bank"], oy, ox, nc, ns, lists["fpn"], lists["lut"],
                s["lut_base"], s["lut_shift"], lists["window"], self._tip_px)  # fmt: skip
        good = np.flatnonzero(ok)
        clock = self.tick("images", clock)
        tracks = self._track(good, self._py["window"])
        clock = self.tick("tracking", clock)
        measurements: list[Measurement | None] = [None] * n
        for i, (image, track) in zip(good, tracks, strict=True):
            sim = self.sims[i]
            act = sim.actuators
            measurements[i] = Measurement(act.q_actual, act.q_commanded,
                                          bool(stages.limited[i].any()),
                                          self._tip_px[i].copy(), track, image,
                                          sim.stage_motion_s(act.q_actual), sim.frame_s)
        self.tick("bookkeeping", clock)
        return BatchMeasurement(ok, stages.errors, measurements)

    def move_stages(self, q_targets: np.ndarray, active: np.ndarray) -> BatchStages:
        """:meth:`Simulator.move_stages` of every ``active`` env at ``q_targets[i]`` (N, 2n):
        stages, kinematics, and each solved env's ``sim.state``, in one compiled call."""
        n = self.num_envs
        lists, s = self._lists, self._scalars
        targets = np.ascontiguousarray(q_targets, dtype=np.float64)
        noise = np.zeros_like(targets)
        stepped = np.flatnonzero(active)
        shape = (n, 2 * self._geometry[4])
        if targets.shape != shape or not np.isfinite(targets[stepped]).all():
            bad = [int(i) for i in stepped if not np.all(np.isfinite(targets[i]))]
            raise ValueError(f"actuator targets must be finite with shape {shape}, got shape "
                             f"{targets.shape} (non-finite rows {bad})")  # fmt: skip
        for i in stepped[self._noisy[stepped]]:  # the draws of Actuators.command, env by env
            noise[i] = self.sims[i].actuators.draw_scatter()  # the stages' own stream
        status = np.zeros(n, dtype=np.int64)
        done, shots = np.zeros(n), np.zeros(n, dtype=np.int64)
        cold = np.zeros(n, dtype=np.bool_)
        active = np.ascontiguousarray(active, dtype=np.bool_)
        physics = _physics if n >= PARALLEL_FROM else _physics_serial
        clock = time.perf_counter()
        physics(active, targets, noise, lists["q_cmd"], lists["q_out"], lists["q_sc"],
                 lists["q_act"], lists["limited"], lists["max_step"], lists["quantum"],
                 lists["drive"], lists["play"],
                 lists["lim_a"], lists["lim_b"], s["model"], lists["robot"], lists["warm_q"],
                 lists["warm_c"], lists["has_warm"], lists["solver"], s["rigid_spacing"],
                 s["fiber_length"], lists["node_pos"], lists["node_rad"], self._node_count,
                 self._tip, self._dir, status, done, shots, cold)  # fmt: skip
        ok = active & (status == OK)
        errors: list[KinematicsError | None] = [None] * n
        for i in stepped[~ok[stepped]]:
            errors[i] = _error(self.sims[i], status[i], done[i], shots[i], cold[i])
        py = self._py
        for i in np.flatnonzero(ok):
            count = self._node_count[i]
            self.sims[i].state = SceneState.of_unit(
                self._tip[i].copy(), self._dir[i].copy(), py["node_pos"][i][:count].copy(),
                py["node_rad"][i][:count].copy())  # fmt: skip
        self.tick("physics", clock)
        limited = np.array([py["limited"][i] for i in range(n)])
        return BatchStages(ok, errors, limited)

    def render_shifted(self, env: np.ndarray, shift_m: np.ndarray, direction: np.ndarray,
                       roi: np.ndarray, rngs: Sequence[np.random.Generator],
                       out: np.ndarray) -> None:
        """Region ``roi[j]`` of env ``env[j]``'s B-scan of its scene translated by
        ``shift_m[j]`` (base frame, m), with fiber direction ``direction[j]`` (unit), into
        ``out[j]`` (uint8; rows and columns beyond the region untouched), all J in one parallel
        compiled call: :meth:`OCTImager.render` of ``state.moved(shift)`` for each, bit for bit
        (the noise draws from ``rngs[env[j]]`` in the order of j)."""
        jobs = env.shape[0]
        clock = time.perf_counter()
        oy, ox = np.zeros(jobs, dtype=np.int64), np.zeros(jobs, dtype=np.int64)
        nc, ns = np.zeros(jobs, dtype=np.float32), np.zeros(jobs, dtype=np.float32)
        for j, i in enumerate(env):
            oy[j], ox[j], c, sn = self.sims[i].imager.draw(rngs[i])
            nc[j], ns[j] = c, sn
        (h, w), px, *_ = self._geometry
        lists, s = self._lists, self._scalars
        clock = self.tick("draws", clock)
        shifted = _shifted if jobs >= PARALLEL_FROM else _shifted_serial
        shifted(np.ascontiguousarray(env, dtype=np.int64), shift_m, direction,
                 np.ascontiguousarray(roi, dtype=np.int64), w, h, px[0], px[1], lists["rot"],
                 lists["origin"], self._tip, lists["node_pos"], lists["node_rad"],
                 self._node_count, lists["static_fib"], lists["beam"], lists["opt"],
                 s["wall_intensity"], lists["grow"], lists["tex_re"], lists["tex_im"],
                 s["tube_band"], lists["first_signal"], lists["field"], lists["bank"], oy, ox,
                 nc, ns, lists["fpn"], lists["lut"], s["lut_base"], s["lut_shift"],
                 out)  # fmt: skip
        self.tick("images", clock)

    def tick(self, stage: str, since: float) -> float:
        """Add the time since ``since`` to ``timings[stage]`` (s); returns now."""
        now = time.perf_counter()
        self.timings[stage] = self.timings.get(stage, 0.0) + now - since
        return now

    def _track(self, good: np.ndarray, windows: list[np.ndarray]) -> list[tuple[np.ndarray, Any]]:
        """(image, TrackResult) of each env in ``good``: the NCC of its tracker on its window.

        One env after the other: OpenCV's ``matchTemplate`` releases the GIL, but two threads
        measured no faster here (the Python around it serialises them).
        """

        def one(i: int) -> tuple[np.ndarray, Any]:
            x0, y0, x1, y1 = (int(v) for v in self._roi[i])
            image = windows[i][: y1 - y0, : x1 - x0].copy()
            tracker = self.sims[i].tracker
            if self.full_frame:
                sx0, sy0, sx1, sy1 = tracker.search_roi()
                return image, tracker.track(image[sy0:sy1, sx0:sx1], sx0, sy0)
            return image, tracker.track(image, x0, y0)

        return [one(i) for i in good]


_SCALARS = {
    "model": np.int64, "rigid_spacing": np.float64, "fiber_length": np.float64,
    "tube_band": np.float64, "lut_base": np.int64, "lut_shift": np.int64,
    "wall_intensity": np.float64,
}  # fmt: skip


def _episode_arrays(ep) -> dict[str, np.ndarray]:
    """The episode's arrays, as read-only views (pooled samples and the noise bank are read-only
    already, and a typed list holds one array type)."""
    arrays = {"tex_re": ep.tex_re, "tex_im": ep.tex_im, "first_signal": ep.sample.first_signal_row,
              "field": ep.sample.field, "bank": ep.noise_bank}  # fmt: skip
    return {k: _read_only(v) for k, v in arrays.items()}


def _read_only(a: np.ndarray) -> np.ndarray:
    view = a.view()
    view.flags.writeable = False
    return view


def _error(sim: Simulator, status: int, done: float, shots: int, cold: bool) -> KinematicsError:
    """The KinematicsError the single simulator raises for this failure (same message)."""
    kin = sim.kinematics
    try:
        kin.raise_failure(int(status), sim.actuators.q_actual, float(done), int(shots), bool(cold))
    except KinematicsError as err:
        return err
    raise AssertionError(f"unknown solver status {status}")
