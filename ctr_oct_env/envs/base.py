"""The Gymnasium layer shared by every env id: episodes, one step, ends, info and rendering.

Subclasses only say what the agent observes (:meth:`CTROCTEnv._make_observation_space`,
:meth:`CTROCTEnv._observe`). An id whose observation needs no more than a bench tracker's outputs
also defines the classmethod ``observe_tracker(task, config, tracked, target, tracked_error_um,
score, image)`` (tracked tip and target in image px, and m out of plane in a volume; the error
µm per axis; the whole B-scan for an id with ``needs_full_frame``, else None), which its
``_observe`` uses and the bench bridge calls. The physics lives in
:class:`~ctr_oct_env.simulator.Simulator`, the episode rules (starts, targets, errors, ends,
failure, reward, success) in :class:`~ctr_oct_env.tasks.PositioningTask`.
"""

from __future__ import annotations

import abc
import copy
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, ClassVar, TypeVar

import cv2
import gymnasium as gym
import numpy as np

from ctr_oct_env.envs.config import EnvConfig
from ctr_oct_env.joints import JointSet, tip_jacobian
from ctr_oct_env.kinematics import KinematicsError
from ctr_oct_env.oct.imager import Episode
from ctr_oct_env.randomization import randomized_sim_config
from ctr_oct_env.registration import OWN_VERSIONS
from ctr_oct_env.simulator import Measurement, Simulator
from ctr_oct_env.tasks import Errors, NoStartFound, PositioningTask, is_failure, solver_failure

ConfigLike = EnvConfig | Mapping[str, Any] | str | Path | None
# A randomized draw whose probe, robot or sample leaves no start in view is drawn again, this
# many times, before the reset raises (rare: the ranges are small; a nominal setup raises at once)
REDRAWS = 10
T = TypeVar("T")


@dataclass(frozen=True)
class _Last:
    """The latest measurement with its errors and observation (for render and a failed solve)."""

    measurement: Measurement
    errors: Errors
    observation: Any


def paper_joints(config: EnvConfig) -> JointSet:
    """The actuated inputs (α3, ρ2 = ρ3) of ``config`` with its action scaling ``joints.step``."""
    return JointSet(config.joints, config.sim.robot.q_home)


def joint_target(config: EnvConfig, command: np.ndarray, action: Any) -> np.ndarray:
    """The action scaling of every 2-D id and of the bench bridge
    (:meth:`~ctr_oct_env.joints.JointSet.command`): (Δα3, Δρ) = clip(a, −1, 1) · ``joints.step``,
    added to the last commanded (α3, ρ) (rad, m); returns the joint targets [α1, ρ1, ...].
    Raises ValueError for anything but two finite numbers."""
    joints = paper_joints(config)
    return joints.q(joints.command(command, action))


# The marks of every ``render()`` (RGB), defined once: the rendered frames and the published
# figure's legend (ctr_oct_env.baselines.showcase) both draw with these
TRAIL_RGB = (255, 200, 0)  # the tracked tip's path (orange)
TARGET_RGB = (0, 255, 0)  # the target (green cross)
TIP_RGB = (255, 255, 0)  # the last tracked tip (yellow circle)
LOST_RGB = (255, 0, 0)  # the last tracked tip when the tracker has lost it (red circle)
TARGET_MARKER_PX = 17  # the target cross's size
TIP_RADIUS_PX = 6  # the tip circle's radius


def draw_trail(rgb: np.ndarray, points: np.ndarray) -> None:
    """The tracked path through ``points`` (N, ≥ 2) image px, in place."""
    pts = np.round(np.asarray(points)[:, :2]).astype(np.int32).reshape(-1, 1, 2)
    cv2.polylines(rgb, [pts], False, TRAIL_RGB, 1, cv2.LINE_AA)


def draw_target(rgb: np.ndarray, point: np.ndarray) -> None:
    """The target's green cross at ``point`` (image px), in place."""
    tx, ty = np.round(np.asarray(point)[:2]).astype(int)
    cv2.drawMarker(rgb, (int(tx), int(ty)), TARGET_RGB, cv2.MARKER_CROSS, TARGET_MARKER_PX, 1,
                   cv2.LINE_AA)


def draw_tip(rgb: np.ndarray, point: np.ndarray, lost: bool) -> None:
    """The tracked tip's circle at ``point`` (image px), red when lost, in place."""
    px, py = np.round(np.asarray(point)[:2]).astype(int)
    cv2.circle(rgb, (int(px), int(py)), TIP_RADIUS_PX, LOST_RGB if lost else TIP_RGB, 1,
               cv2.LINE_AA)


def draw_marks(frame: np.ndarray, trail: deque[np.ndarray], target_px: np.ndarray,
               lost: bool) -> np.ndarray:
    """RGB of a grey B-scan with the tracked trail (orange), the target (green cross) and the
    last tracked tip (yellow circle, red when lost); points are image px, only their (x, y) is
    drawn. The colours are :data:`TRAIL_RGB`, :data:`TARGET_RGB`, :data:`TIP_RGB` and
    :data:`LOST_RGB`."""
    rgb = cv2.cvtColor(frame, cv2.COLOR_GRAY2RGB)
    if len(trail) > 1:
        draw_trail(rgb, np.array(trail))
    draw_target(rgb, target_px)
    draw_tip(rgb, trail[-1], lost)
    return rgb


class MeasurementDelay:
    """What a controller with ``frames`` of latency sees: the image (or stack, with its window and
    slice offsets) and track of frames ago.

    The robot, the bench time and the simulator's truth (``tip``, ``q``) stay current.
    """

    def __init__(self, frames: int) -> None:
        self._queue: deque[Measurement] = deque(maxlen=frames + 1)

    def reset(self, m: Measurement) -> Measurement:
        self._queue.clear()
        self._queue.extend([m] * self._queue.maxlen)
        return m

    def __call__(self, m: Measurement) -> Measurement:
        self._queue.append(m)
        old = self._queue[0]
        if old is m:
            return m
        return replace(m, track=old.track, image=old.image, roi=old.roi, offsets_m=old.offsets_m)


def with_redraws(draw: Callable[[], T], randomized: bool) -> T:
    """``draw()`` (a reset's simulator, start and target), drawn again up to ``REDRAWS`` times
    when a randomized draw leaves no start in view; a nominal setup raises at once."""
    for _ in range(REDRAWS):
        try:
            return draw()
        except NoStartFound:
            if not randomized:
                raise
    return draw()


class MeasuredStep(abc.ABC):
    """What every id shares, plane or volume: the action through the joint set, and the end of
    ``step()`` from the simulator's measurement (or its solver failure) to errors, end,
    observation, reward and info. An env defines ``_goal`` and ``_info_extra`` (its positions in
    ``info``) and holds ``joints``, ``task``, ``_command``, ``steps``, ``_latency`` and
    ``_trail``."""

    task: Any
    joints: JointSet
    _last: _Last | None
    _trail: deque[np.ndarray]
    _latency: MeasurementDelay
    bench_s: float  # the episode's bench time so far (stage motion and acquisitions), s

    def _measured(self, m: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """The step after the simulator measured ``m`` (the vector env batches the part before)."""
        self.bench_s += m.bench_s
        m = self._advance(m)
        errors = self.task.errors(m, self._goal())
        reason = self.task.end_reason(m, errors)
        obs = self._observe(m, errors)
        reward = self._reward(obs, errors, reason)
        self._remember(m, errors, obs)
        return obs, reward, reason is not None, False, self._info(m, errors, reason)

    def _failed_solve(self, reason: str) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """A solver failure ends the episode on the last measurement (the stages did not move)."""
        last = self._last
        assert last is not None, "step() before reset()"
        obs = copy.deepcopy(last.observation)  # the last observation, as a fresh object
        reward = self._reward(obs, last.errors, reason)
        return obs, reward, True, False, self._info(last.measurement, last.errors, reason)

    def _info(self, m: Any, errors: Any, reason: str | None) -> dict[str, Any]:
        """What a step reports: true values from the simulator, tracked ones from the image."""
        info: dict[str, Any] = {
            "is_success": self.task.is_success(reason, errors),
            "error_um": errors.true_norm_um,
            "tracked_error_um": errors.tracked_norm_um,
            **self._info_extra(m, errors),
            "bench_s": float(m.bench_s),
            "imaging_s": float(m.imaging_s),
            "motion_s": float(m.motion_s),
            "episode_bench_s": float(self.bench_s),
            "score": float(m.track.score),
            "q": m.q.copy(),
            "actuator_limited": m.actuator_limited,
            "failure": is_failure(reason),
        }
        if reason is not None:
            info["reason"] = reason
        return info

    def _check_render_mode(self, render_mode: str | None) -> None:
        modes = self.metadata["render_modes"]  # type: ignore[attr-defined]
        if render_mode is not None and render_mode not in modes:
            raise ValueError(f"render_mode={render_mode!r} is not supported; use one of {modes} "
                             "or None")

    def _joint_target(self, action: np.ndarray) -> np.ndarray:
        """Commanded joints (6,) rad, m: the actuated inputs moved by the scaled action."""
        return self.joints.q(self.joints.command(self._command, action))

    def _advance(self, m: Any) -> Any:
        """Bookkeeping of one move (the command, the step count); returns the measurement the
        controller sees: the image and track of ``latency_frames`` ago."""
        self._command = self.joints.u(m.q_commanded)
        self.steps += 1
        return self._latency(m)

    def _reward(self, observation: Any, errors: Errors, reason: str | None) -> float:
        """The task's reward of one step (the Goal envs compute it from their goals)."""
        return self.task.step_reward(errors, reason)

    def _remember(self, m: Any, errors: Errors, obs: Any) -> None:
        self._last = _Last(m, errors, obs)
        self._trail.append(m.tracked)

    @abc.abstractmethod
    def _goal(self) -> np.ndarray:
        """The episode's target."""

    @abc.abstractmethod
    def _info_extra(self, m: Any, errors: Any) -> dict[str, Any]:
        """The env's own ``info`` entries: tip, tracked tip and target, costs."""


class CTROCTEnv(MeasuredStep, gym.Env):
    """Base class of every OCT-guided CTR positioning env, plane or volume (see the subclasses'
    docstrings), on the one :class:`EnvConfig` of the id's family (``volume_family``: a volume's
    acquisition, ``sim.volume`` set, else the plane's)."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 25}
    needs_full_frame: ClassVar[bool] = False  # the Image env observes the whole B-scan
    observes_image: ClassVar[bool] = False  # the observation needs the image (a bench sends it)
    tolerance_task: ClassVar[bool] = False  # the id can draw and observe ξ per episode
    volume_family: ClassVar[bool] = False  # the id acquires C-scans (the CTROCT3D-* ids)
    own_versions: ClassVar[tuple[int, ...]] = ()  # its family's registration.OWN_VERSIONS

    def __init__(self, config: ConfigLike = None, task: str | None = None,
                 render_mode: str | None = None, version: int = 0) -> None:
        cfg = EnvConfig.of_family(config, volume=self.volume_family)
        if task is not None:
            cfg = cfg.replace(task=cfg.task.replace(task=task))
        self._check_render_mode(render_mode)
        if version not in (*VERSIONS, *self.own_versions):
            raise ValueError(f"version={version!r}: this id's versions are "
                             f"{[*VERSIONS, *self.own_versions]}")  # fmt: skip
        self.version = version
        self.config = cfg = versioned(cfg, version)
        if cfg.out_of_plane_cue and CUE_VERSION not in self.own_versions:
            raise ValueError("out_of_plane_cue=True: the cue is the volume's Image ids' "
                             "(CTROCT3D-Image-v2); leave it unset here")  # fmt: skip
        self.render_mode = render_mode
        self.sim = Simulator(cfg.sim)
        self.volume = cfg.sim.volume is not None
        self.task = PositioningTask(cfg.task, cfg.sim.imaging)
        tolerance = cfg.task.tolerance_range_um is not None or cfg.task.observe_tolerance
        if tolerance and not self.tolerance_task:
            raise ValueError(
                f"task.tolerance_range_um={cfg.task.tolerance_range_um} / observe_tolerance="
                f"{cfg.task.observe_tolerance}: a tolerance-conditioned task is the plane's Coords "
                "ids' (CTROCT-Coords-v*); leave them unset here"
            )
        self.height_px, self.width_px = cfg.sim.imaging.shape
        self.pixel_size_um = cfg.sim.imaging.pixel_size_um
        self.joints = scaled_joints(cfg, self.task, self.sim)
        self.scale = self.joints.scale  # each input's increment at |a| = 1 (rad or m)
        self._half = self.task.input_ranges(self.sim, self.joints)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(self.joints.k,), dtype=np.float32)
        self.observation_space = self._make_observation_space()
        self._trail: deque[np.ndarray] = deque(maxlen=max(cfg.trail_length, 1))
        self._latency = MeasurementDelay(cfg.latency_frames)
        self._last = None

    # -- what subclasses define --
    @abc.abstractmethod
    def _make_observation_space(self) -> gym.spaces.Space:
        """The observation space, built once in ``__init__``."""

    @abc.abstractmethod
    def _observe(self, m: Measurement, errors: Errors) -> Any:
        """The observation of one measurement (tracker outputs only, never the truth)."""

    # -- Gymnasium API --
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed)
        episode, q_start, self.target = self._draw_episode()
        self._render_seed = int(self.np_random.integers(2**62))
        self._command = self.joints.u(q_start)
        self._trail.clear()
        self.steps = 0
        m = self._latency.reset(self.sim.reset(q_start, self.np_random, episode=episode,
                                               full_frame=self.needs_full_frame))
        # -v1 charges the start's acquisitions (the search C-scan in a volume) to the episode
        self.bench_s = m.bench_s if self.version >= 1 else 0.0
        self.task.draw_tolerance(self.np_random)  # last: the episode's other draws unchanged
        errors = self.task.errors(m, self.target)
        obs = self._observe(m, errors)
        self._remember(m, errors, obs)
        return obs, self._info(m, errors, reason=None)

    def _draw_episode(self) -> tuple[Episode | None, np.ndarray, np.ndarray]:
        """The episode's simulator (randomized if on), start joints and target. With the task's
        surface clearance on (and in a volume always, :attr:`PositioningTask.draws_sample_first`)
        the sample is drawn first, since starts and targets must clear its surface; otherwise the
        simulator draws it after the start (None here)."""
        cfg = self.config

        def draw() -> tuple[Episode | None, np.ndarray, np.ndarray]:
            if cfg.randomization.enabled:
                self.sim = Simulator(
                    randomized_sim_config(cfg.sim, cfg.randomization, self.np_random)
                )
            episode = self.sim.new_episode(self.np_random) if self.task.draws_sample_first else None
            surface = None if episode is None else episode.sample.surface_px
            q_start, target = self.task.sample(self.sim, self.np_random, self.joints,
                                               self._half, surface)
            return episode, q_start, target

        return with_redraws(draw, cfg.randomization.enabled)

    def step(self, action: np.ndarray) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        q_target = self._joint_target(action)  # action → Δ inputs → commanded joints
        try:  # stages → kinematics → scene → B-scan or C-scan → tracker
            m = self.sim.move(q_target, self.np_random, full_frame=self.needs_full_frame)
        except KinematicsError as err:
            return self._failed_solve(solver_failure(err))
        return self._measured(m)

    def _goal(self) -> np.ndarray:
        return self.target

    @property
    def target_px(self) -> np.ndarray:
        """The episode's target (the plane's: (x, y) px)."""
        return self.target

    def render(self) -> np.ndarray | None:
        """The B-scan (in a volume: the slice at the tracked depth) with the target (green
        cross), the tracked tip and its trail."""
        if self.render_mode != "rgb_array" or self._last is None:
            return None
        m = self._last.measurement
        if self.needs_full_frame:
            frame = m.image
        else:
            frame = self.sim.frame(self._render_rng, z_m=m.track.z_m if self.volume else None)
        return draw_marks(frame, self._trail, self.target, m.track.lost)

    # -- pieces of a step --
    def _info_extra(self, m: Measurement, errors: Errors) -> dict[str, Any]:
        """The positions in ``info``, one schema for a plane and a volume: points
        [x_px, y_px, z_m] (``tip``, ``tracked``, ``target``; z is the out-of-plane distance, 0
        for a plane's tracked tip and target), their (x, y) px (``tip_px``, ``tracked_px``,
        ``target_px``) and the true tip's out-of-plane distance; a volume adds its per-axis
        errors and whether the start's search C-scan saw the tip."""
        target = self.target if self.volume else np.append(self.target, 0.0)
        info = {
            "tip": m.tip.copy(),
            "tracked": m.tracked,
            "target": target.copy(),
            "tip_px": m.tip[:2].copy(),
            "out_of_plane_um": float(m.tip[2] * 1e6),
            "tracked_px": m.tracked_px,
            "target_px": target[:2].copy(),
        }
        if self.volume:
            info.update(search_found=bool(self.sim.volume_tracker.found),
                        error_xyz_um=errors.true_um.copy(),
                        tracked_error_xyz_um=errors.tracked_um.copy())
        return info

    # -- episodes --
    @property
    def _render_rng(self) -> np.random.Generator:
        """Noise for rendered frames: seeded by the episode, separate from the trajectory's."""
        return np.random.default_rng([self._render_seed, self.steps])


VERSIONS = (0, 1)  # the versions of every id (CHANGELOG.md), the ids' -vN suffix
LATER = tuple(sorted({v for vs in OWN_VERSIONS.values() for v in vs}))  # one family's own
CUE_VERSION = 2  # the version that observes the out-of-plane cue (CTROCT3D-Image's own)


def versioned(config: Any, version: int) -> Any:
    """``config`` with the behaviour of env ``version``: 0 as it was; 1 ends only on what a
    bench can see (``task.true_tip_ends`` off) and, in a volume, finds the start's depth by a
    search C-scan (``sim.volume.search_start``); 2 (``CTROCT3D-Image`` only) is 1 with the
    out-of-plane cue in the observation (``out_of_plane_cue``)."""
    if version not in (*VERSIONS, *LATER):
        raise ValueError(f"version={version!r}: the env versions are "
                         f"{[*VERSIONS, *LATER]}")  # fmt: skip
    if version == 0:
        return config
    sim = config.sim
    if sim.volume is not None:
        sim = sim.replace(volume=sim.volume.replace(search_start=True))
    config = config.replace(task=config.task.replace(true_tip_ends=False), sim=sim)
    return config.replace(out_of_plane_cue=True) if version >= CUE_VERSION else config


def scaled_joints(config: EnvConfig, task: PositioningTask, sim: Simulator | None = None
                  ) -> JointSet:
    """The actuated inputs of ``config`` with their action scaling: its ``joints.step``, else
    ``max_step_um`` of tip motion at home per input (the volume ids, :func:`action_scale`, on
    ``sim``: None builds the config's). The env's and the bench bridge's, so a policy's action
    moves the same joints by the same amount on both."""
    joints = JointSet(config.joints, config.sim.robot.q_home)
    if joints.scale is not None:
        return joints
    sim = sim if sim is not None else Simulator(config.sim)
    return joints.scaled(action_scale(sim, joints, task, config.max_step_um))


def action_scale(sim: Simulator, joints: JointSet, task: PositioningTask, step_um: float
                 ) -> np.ndarray:
    """Input increment (k,) (rad or m) at |a| = 1: ``step_um`` of tip motion at home, capped by
    the stages' per-step velocity limit."""
    sim.kinematics.reset()
    jac = tip_jacobian(lambda q: task.error_um(sim.tip(q), np.zeros(3)), joints,
                       np.zeros(joints.k))
    act = sim.config.actuators
    cap = np.where(joints.rotary, act.max_rotary_step_rad, act.max_linear_step_m)
    return np.minimum(step_um / np.maximum(np.linalg.norm(jac, axis=0), 1e-30), cap)
