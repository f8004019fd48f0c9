"""N simulators stepped together: each stage of a control iteration is one compiled call.

:class:`BatchSimulator` holds N :class:`~ctr_oct_env.simulator.Simulator` objects (one per env,
each with its own robot, stages, probe, sample and tracker, so per-env domain randomization is
kept) and runs :meth:`Simulator.move` for all of them at once: a numba ``prange`` over the envs
for the stages, the kinematics and the scene, then one over the images to render, then each
env's NCC tracker (OpenCV). A plane and a volume are one mechanism: an env's acquisition
(:meth:`Simulator.acquisition`) is one image job in the plane (its search window, or the whole
B-scan for the Image ids) and one job per slice in a volume (slice k: the scene moved by
−z_k n̂, as :meth:`~ctr_oct_env.oct.volume.VolumeImager.slice_scene`).

The compiled stages are the very functions the single simulator calls, on the same arrays (the
batch holds references to each simulator's own state arrays and updates them in place), so every
env evolves bit for bit as its simulator alone would (``tests/test_vector.py``), and a simulator
stays usable on its own between batched steps (resets are done on it directly). The kernels'
arguments are named parameter packs (:class:`Stages`, :class:`Robots`, :class:`Scenes`,
:class:`Solves`, :class:`Imagers`, :class:`Jobs`), row i of a field env i (job j for
:class:`Jobs`), handed over field by field.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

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

__all__ = ["BatchMeasurement", "BatchSimulator", "BatchStages"]

COMPLIANT, RIGID = 0, 1
FAILURE_REASONS = {SNAPPING: "snapping", NO_CONVERGENCE: "no_convergence", NON_FINITE: "non_finite"}


class Stages(NamedTuple):
    """The stages of every env (:meth:`Actuators.batch_arrays`; the state updated in place)."""

    q_cmd: Any
    q_out: Any
    q_sc: Any
    q_act: Any
    limited: Any  # (2n,) bool per env: the stage hit a limit
    max_step: Any
    quantum: Any
    drive: Any
    play: Any
    lim_a: Any
    lim_b: Any


class Robots(NamedTuple):
    """The kinematics of every env (``batch_arrays`` of the kinematics model).

    ``robot[i]`` is (8, n): β_home, ℓ, straight lengths, κ, EI, GJ, outer radii, α_home (SI);
    ``solver[i]`` the compliant model's n_nodes, tolerance, max Newton iterations, trust radius,
    min substep and max shots; ``model`` (N,) COMPLIANT or RIGID; ``rigid_spacing`` and
    ``fiber_length`` (N,) m.
    """

    model: Any
    robot: Any
    warm_q: Any
    warm_c: Any
    has_warm: Any
    solver: Any
    rigid_spacing: Any
    fiber_length: Any


class Scenes(NamedTuple):
    """What the kinematics hands the imager, per env: backbone nodes (``node_count[i]`` of
    them, m), fiber end (N, 3) m and its unit direction (N, 3)."""

    node_pos: Any
    node_rad: Any
    node_count: Any
    tip: Any
    direction: Any


class Solves(NamedTuple):
    """The solver's report per env (N,): status (0: OK), done fraction, shots, cold start."""

    status: Any
    done: Any
    shots: Any
    cold: Any


class Imagers(NamedTuple):
    """The imager and episode arrays of every env (:meth:`OCTImager.batch_arrays` and
    ``batch_scalars``, the episode's sample, texture and noise bank)."""

    rot: Any
    origin: Any
    static_fib: Any
    beam: Any
    opt: Any
    grow: Any
    lut: Any
    fpn: Any
    tube_band: Any
    lut_base: Any
    lut_shift: Any
    wall_intensity: Any
    tex_re: Any
    tex_im: Any
    first_signal: Any
    field: Any
    bank: Any


class Jobs(NamedTuple):
    """The images to render, job j of env ``env[j]``: its region ``roi[j]`` (x0, y0, x1, y1) px,
    the scene moved by ``shift[j]`` (m, base frame) when ``moved[j]``, the fiber direction
    ``slice_direction[j]`` (unit), and the frame's noise draws (bank offsets, phase cosine and
    sine)."""

    env: Any
    roi: Any
    moved: Any
    shift: Any
    slice_direction: Any
    oy: Any
    ox: Any
    nc: Any
    ns: Any


# The kernels take the packs' fields flat, in the packs' order (the callers splat the packs):
# numba unboxes a tuple argument through Python on every call, which costs more than the work
# of a small batch, while array and typed-list arguments take its fast path.
def _physics_py(active, targets, noise,
                q_cmd, q_out, q_sc, q_act, limited, max_step, quantum, drive, play, lim_a, lim_b,
                model, robot, warm_q, warm_c, has_warm, solver, rigid_spacing, fiber_length,
                node_pos, node_rad, node_count, tip, direction,
                status, done, shots, cold):  # pragma: no cover - numba
    """Stages, then kinematics and the fiber end, of every ``active`` env (the fields of
    :class:`Stages`, :class:`Robots`, :class:`Scenes` and :class:`Solves`): writes the nodes,
    the fiber end and a status per env (0: OK)."""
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
                q, r[0], r[7], r[1], r[2], r[3], r[4], r[5], int(sv[0]), sv[1], int(sv[2]), sv[3],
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
                alpha[t] = r[7, t] + q[2 * t]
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


def _render_py(env, roi, moved, shift, slice_direction, oy, ox, nc, ns,
               node_pos, node_rad, node_count, tip, direction,
               rot, origin, static_fib, beam, opt, grow, lut, fpn, tube_band, lut_base,
               lut_shift, wall_intensity, tex_re, tex_im, first_signal, field, bank,
               width, height, px_x, px_y, out):  # pragma: no cover - numba
    """Every job (the fields of :class:`Jobs`, :class:`Scenes` and :class:`Imagers`): region
    ``roi[j]`` of env ``env[j]``'s B-scan into ``out[j]``, its scene moved by ``shift[j]`` when
    ``moved[j]`` (:meth:`OCTImager.render` of ``state.moved(shift)``, bit for bit)."""
    for k in prange(env.shape[0]):
        j = np.int64(k)
        i = env[j]
        count = node_count[i]
        points = node_pos[i][:count]
        at = tip[i]
        if moved[j]:
            points = points + shift[j]
            at = at + shift[j]
        x0, y0, x1, y1 = roi[j, 0], roi[j, 1], roi[j, 2], roi[j, 3]
        K.render_u8(x0, y0, x1, y1, width, height, px_x, px_y, rot[i], origin[i], at,
                    slice_direction[j], points, node_rad[i][:count], static_fib[i], beam[i],
                    opt[i], wall_intensity[i], grow[i], tex_re[i], tex_im[i], tube_band[i],
                    first_signal[i], field[i], bank[i], oy[j], ox[j], nc[j], ns[j], fpn[i],
                    lut[i], lut_base[i], lut_shift[i], out[j, : y1 - y0, : x1 - x0])


# Each batched stage compiled twice: over the envs in parallel, and in one thread for a batch
# too small to pay for waking the other one.
_physics = njit(cache=True, parallel=True)(_physics_py)
_render = njit(cache=True, parallel=True)(_render_py)
_physics_serial = njit(cache=True)(_physics_py)
_render_serial = njit(cache=True)(_render_py)
PARALLEL_FROM = 4  # envs (render: jobs)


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

    Every simulator acquires the same way: all planes or all volumes of one slice count.
    ``full_frame``: in the plane, render whole B-scans (the Image ids) instead of the trackers'
    search windows (as :meth:`Simulator.move`'s ``full_frame``; a volume ignores it).
    """

    def __init__(self, sims: Sequence[Simulator], full_frame: bool = False) -> None:
        if not sims:
            raise ValueError("BatchSimulator needs at least one simulator")
        self.full_frame = full_frame
        self.sims: list[Simulator] = []
        self._geometry = _geometry(sims[0])
        self._lists: dict[str, typed.List] = {}
        self._py: dict[str, list[np.ndarray]] = {}  # the same arrays, for Python-side reads
        n = len(sims)
        self._scalars = {k: np.zeros(n, dtype=d) for k, d in _SCALARS.items()}
        self._noisy = np.zeros(n, dtype=np.bool_)
        self.timings: dict[str, float] = {}  # s spent per stage of move(), summed over calls
        for sim in sims:
            self._append(sim)
        lists, s = self._lists, self._scalars
        self._stages = Stages(*(lists[f] for f in Stages._fields))
        self._robots = Robots(*(lists[f] if f in lists else s[f] for f in Robots._fields))
        self._scenes = Scenes(lists["node_pos"], lists["node_rad"], np.zeros(n, dtype=np.int64),
                              np.zeros((n, 3)), np.zeros((n, 3)))
        self._imagers = Imagers(*(lists[f] if f in lists else s[f] for f in Imagers._fields))
        (h, w), _, (tw, th), (mx, my), _, slices = self._geometry
        window = (h, w) if full_frame and slices is None else (th + 2 * my + 1, tw + 2 * mx + 1)
        self._slices = slices or 1
        self._out = np.zeros((n * self._slices, *window), dtype=np.uint8)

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
        for name, value in _arrays(sim).items():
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
        for name, value in _arrays(sim).items():
            if name in self._lists:
                _push(self._lists[name], value)
            else:
                self._lists[name] = _list_of(value)
            self._py.setdefault(name, []).append(value)
        self._set_scalars(len(self.sims) - 1, sim)

    def _check(self, sim: Simulator) -> None:
        geometry = _geometry(sim)
        if geometry != self._geometry:
            raise ValueError(
                "every simulator of a batch needs the same image geometry, tracker window, tube "
                f"count and slice count (None: a plane): {geometry} is not {self._geometry}"
            )
        if sim.episode is None:
            raise ValueError("reset() a simulator before it joins a batch")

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
        stages = self.move_stages(q_targets, active)
        good = np.flatnonzero(stages.ok)
        clock = time.perf_counter()
        plans = [self.sims[i].acquisition(self.full_frame) for i in good]
        jobs = self._jobs(good, plans, rngs)
        clock = self.tick("draws", clock)
        render = _render if len(jobs.env) >= PARALLEL_FROM else _render_serial
        (h, w), px, *_ = self._geometry
        render(*jobs, *self._scenes, *self._imagers, w, h, px[0], px[1], self._out)
        clock = self.tick("images", clock)
        measurements: list[Measurement | None] = [None] * self.num_envs
        n = self._slices
        for g, i in enumerate(good):
            sim, (roi, offsets) = self.sims[i], plans[g]
            x0, y0, x1, y1 = roi
            image = self._out[g * n : (g + 1) * n, : y1 - y0, : x1 - x0].copy()
            act = sim.actuators
            q = act.q_actual
            measurements[i] = sim.measurement(q, act.q_commanded, bool(stages.limited[i].any()),
                                              sim.stage_motion_s(q),
                                              image[0] if offsets is None else image, roi,
                                              offsets)  # fmt: skip
        self.tick("tracking", clock)
        return BatchMeasurement(stages.ok, stages.errors, measurements)

    def _jobs(self, good: np.ndarray, plans: list[tuple[Any, np.ndarray | None]],
              rngs: Sequence[np.random.Generator]) -> Jobs:
        """The image jobs of the envs ``good`` (one per slice) and their noise draws, made from
        each env's stream in job order (what :meth:`OCTImager.render` draws, frame by frame)."""
        count = len(good) * self._slices
        jobs = Jobs(np.repeat(good, self._slices).astype(np.int64),
                    np.zeros((count, 4), dtype=np.int64), np.zeros(count, dtype=np.bool_),
                    np.zeros((count, 3)), np.zeros((count, 3)), np.zeros(count, dtype=np.int64),
                    np.zeros(count, dtype=np.int64), np.zeros(count, dtype=np.float32),
                    np.zeros(count, dtype=np.float32))  # fmt: skip
        n = self._slices
        for g, (i, (roi, offsets)) in enumerate(zip(good, plans, strict=True)):
            sim = self.sims[i]
            rows = slice(g * n, (g + 1) * n)
            jobs.roi[rows] = roi
            d = sim.state.fiber_direction
            if offsets is None:
                jobs.slice_direction[rows] = d
            else:  # a slice's scene is state.moved(shift), which renormalises the direction
                jobs.moved[rows] = True
                jobs.slice_direction[rows] = d / float(np.linalg.norm(d))
                jobs.shift[rows] = [-float(z) * sim.volume.normal for z in offsets]
            for j in range(g * n, (g + 1) * n):
                jobs.oy[j], jobs.ox[j], jobs.nc[j], jobs.ns[j] = sim.imager.draw(rngs[i])
        return jobs

    def move_stages(self, q_targets: np.ndarray, active: np.ndarray) -> BatchStages:
        """:meth:`Simulator.move_stages` of every ``active`` env at ``q_targets[i]`` (N, 2n):
        stages, kinematics, and each solved env's ``sim.state``, in one compiled call."""
        n = self.num_envs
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
        solves = Solves(np.zeros(n, dtype=np.int64), np.zeros(n), np.zeros(n, dtype=np.int64),
                        np.zeros(n, dtype=np.bool_))
        active = np.ascontiguousarray(active, dtype=np.bool_)
        physics = _physics if n >= PARALLEL_FROM else _physics_serial
        clock = time.perf_counter()
        physics(active, targets, noise, *self._stages, *self._robots, *self._scenes, *solves)
        ok = active & (solves.status == OK)
        errors: list[KinematicsError | None] = [None] * n
        for i in stepped[~ok[stepped]]:
            errors[i] = _error(self.sims[i], *(v[i] for v in solves))
        py, sc = self._py, self._scenes
        for i in np.flatnonzero(ok):
            count = sc.node_count[i]
            self.sims[i].state = SceneState.of_unit(
                sc.tip[i].copy(), sc.direction[i].copy(), py["node_pos"][i][:count].copy(),
                py["node_rad"][i][:count].copy())  # fmt: skip
        self.tick("physics", clock)
        limited = np.array([py["limited"][i] for i in range(n)])
        return BatchStages(ok, errors, limited)

    def tick(self, stage: str, since: float) -> float:
        """Add the time since ``since`` to ``timings[stage]`` (s); returns now."""
        now = time.perf_counter()
        self.timings[stage] = self.timings.get(stage, 0.0) + now - since
        return now


def _geometry(sim: Simulator) -> tuple[Any, ...]:
    """What every simulator of one batch shares: image shape and pixel size, tracker template
    and margin, tube count, slice count (None: a plane)."""
    c = sim.config
    return (c.imaging.shape, c.imaging.pixel_size_m, c.tracker.template_size_px,
            c.tracker.search_margin_px, sim.robot.n_tubes,
            None if c.volume is None else c.volume.n_slices)  # fmt: skip


def _arrays(sim: Simulator) -> dict[str, np.ndarray]:
    """The simulator's arrays the batch shares (by the packs' field names), and its node buffers."""
    kin = sim.kinematics
    compliant = isinstance(kin, CompliantKinematics)
    max_nodes = kin.n_nodes + 2 * sim.robot.n_tubes + 2 if compliant else kin.max_nodes
    return {
        **sim.actuators.batch_arrays(), **kin.batch_arrays(), **sim.imager.batch_arrays(),
        "node_pos": np.zeros((max_nodes, 3)), "node_rad": np.zeros(max_nodes),
        "limited": np.zeros(2 * sim.robot.n_tubes, dtype=np.bool_),
        **_episode_arrays(sim.episode),
    }  # fmt: skip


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
