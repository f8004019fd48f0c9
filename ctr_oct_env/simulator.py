"""The bench in software, without Gymnasium: actuators → kinematics → scene → B-scan → tracker.

:class:`Simulator` composes the components of one setup (the robot, its OWIS stages, a
kinematics model, the OCT imager with its probe pose and sample, and the NCC tracker) and runs
one control iteration of the paper per :meth:`Simulator.move`: one command, one image, one
tracked position. Only the tracker's search window is rendered each iteration; it equals the
same region of the full frame bit for bit (see :meth:`OCTImager.render`).

Its two halves follow the paper's two computers: the robot's side
(:meth:`~Simulator.reset_stages`, :meth:`~Simulator.move_stages`: stages and kinematics) and the
imaging side (:meth:`~Simulator.reset_imaging`, :meth:`~Simulator.observe`: imager and tracker),
joined by the scene (the fiber pose). ``reset`` and ``move`` run both; the bench bridge
(:mod:`ctr_oct_env.bridge`) runs them in two processes.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import Field, field_validator

from ctr_oct_env.actuators import ActuatorConfig, ActuatorResult, Actuators
from ctr_oct_env.config import StrictModel
from ctr_oct_env.joints import paper_joint_set
from ctr_oct_env.kinematics import KinematicsName, RobotConfig, make_kinematics
from ctr_oct_env.oct import (
    Episode,
    FiberConfig,
    ImagingConfig,
    OCTImager,
    ProbePose,
    SampleConfig,
    SceneState,
    preset_sample,
    scene_from_backbone,
    scene_from_nodes,
)
from ctr_oct_env.oct.volume import VolumeConfig, VolumeImager
from ctr_oct_env.tracking import NCCTracker, TrackerConfig
from ctr_oct_env.tracking3d import VolumeTracker, depth_from_search

# Finite-difference steps for the probe's default orientation (small against the field).
_FD_ALPHA_RAD = 1e-3
_FD_RHO_M = 10e-6


class StageSpeedConfig(StrictModel):
    """Stage speeds for the bench time (assumptions: OWIS LIMES/DRTM stages run faster, these
    are moderate closed-loop speeds for a fiber near tissue)."""

    linear_m_per_s: float = Field(2e-3, gt=0, description="linear stages, m/s (assumption)")
    rotary_rad_per_s: float = Field(0.35, gt=0, description="rotary stages, rad/s (assumption)")
    settle_s: float = Field(0.0, ge=0, description="added after every move, s (assumption: 0)")


class SimConfig(StrictModel):
    """One simulated setup: robot, stages, kinematics model, imager, sample and tracker."""

    robot: RobotConfig = Field(default_factory=RobotConfig)
    kinematics: KinematicsName = "compliant"
    actuators: ActuatorConfig = Field(default_factory=ActuatorConfig)
    imaging: ImagingConfig = Field(default_factory=ImagingConfig)
    fiber: FiberConfig = Field(default_factory=FiberConfig)
    sample: str | SampleConfig = "cucumber"
    sample_pool_size: int = Field(
        32, ge=0, description="episodes draw one of this many seeded samples; 0: a fresh one"
    )
    tracker: TrackerConfig = Field(default_factory=TrackerConfig)
    probe: ProbePose | None = Field(
        None, description="B-scan frame → base frame; None: through the tip at home, see below"
    )
    tip_depth_fraction: float = Field(
        0.35, gt=0, lt=1, description="default probe: home tip at this fraction of the depth"
    )
    speeds: StageSpeedConfig = Field(
        default_factory=StageSpeedConfig, description="stage speeds of the bench time"
    )
    volume: VolumeConfig | None = Field(
        None, description="None: one B-scan per iteration (the paper's plane); a C-scan: "
        "n slices around the last tracked depth (the 3-D ids)",
    )

    @field_validator("robot", mode="before")
    @classmethod
    def _robot_preset(cls, v: Any) -> Any:
        """A robot preset name (``configs/robot_<name>.yaml``: ``baran2017``, ``two_tube``,
        ``four_tube``) or a YAML path."""
        return RobotConfig.from_any(v) if isinstance(v, (str, Path)) else v

    @field_validator("sample")
    @classmethod
    def _known_sample(cls, v: str | SampleConfig) -> str | SampleConfig:
        if isinstance(v, str):
            preset_sample(v)  # a name is checked here, not at the first reset
        return v


@dataclass(frozen=True)
class Measurement:
    """One control iteration, in a plane (one B-scan) or a volume (a C-scan stack): true values
    from the simulator, tracked ones from the image, and the iteration's bench time."""

    q: np.ndarray  # actual joints after the stages (2n,), [α1, ρ1, α2, ρ2, ...] (rad, m)
    q_commanded: np.ndarray  # commanded joints after limits (rad, m)
    actuator_limited: bool  # a joint or velocity limit clipped the command
    tip: np.ndarray  # true fiber end [x_px, y_px, out_of_plane_m]
    track: Any  # the tracker's output: TrackResult (plane) or Track3DResult (volume, has z_m)
    image: np.ndarray  # plane: the search window or the full frame; volume: (n, h, w) stack
    motion_s: float = 0.0  # bench time of the stage move, s
    imaging_s: float = 0.0  # bench time of the acquisition, s
    roi: tuple[int, int, int, int] | None = None  # volume: the stack's window (x0, y0, x1, y1)
    offsets_m: np.ndarray | None = None  # volume: the slices' out-of-plane offsets (n,), m

    @property
    def tip_px(self) -> np.ndarray:
        """The true tip [x_px, y_px, out_of_plane_m] (the name of earlier versions)."""
        return self.tip

    @property
    def tracked_px(self) -> np.ndarray:
        """Tracked tip (x, y), px."""
        return np.array([self.track.x_px, self.track.y_px])

    @property
    def tracked(self) -> np.ndarray:
        """Tracked tip [x_px, y_px, out_of_plane_m] (in a plane the tracker's z is 0)."""
        return np.array([self.track.x_px, self.track.y_px, getattr(self.track, "z_m", 0.0)])

    @property
    def stack(self) -> np.ndarray:
        """The volume's (n, h, w) stack (the name of the 3-D measurement of earlier versions)."""
        return self.image

    @property
    def bench_s(self) -> float:
        """Seconds the iteration takes on the instrument: stage motion, then acquisition."""
        return self.motion_s + self.imaging_s


def default_probe(config: SimConfig, kinematics: Any | None = None) -> ProbePose:
    """Plane through the home tip spanned by the tip motions of α3 and ρ2 = ρ3.

    The two actuated joints then move the tip in the B-scan to first order; image X follows the
    ρ motion (≈ the fiber axis), image Y is the beam (depth) direction. This is how an operator
    sets the probe up: on the tip, along the directions it moves in.
    """
    robot = config.robot
    kin = kinematics or make_kinematics(config.kinematics, robot)
    task = paper_joint_set(robot)
    home = task.u(robot.q_home)

    def fiber_tip(alpha3: float, rho: float) -> np.ndarray:
        return scene_from_backbone(kin.solve(task.q([alpha3, rho])), config.fiber).fiber_tip_m

    tip = fiber_tip(*home)
    da, dr = np.array([_FD_ALPHA_RAD, 0.0]), np.array([0.0, _FD_RHO_M])
    d_alpha = (fiber_tip(*(home + da)) - fiber_tip(*(home - da))) / (2 * _FD_ALPHA_RAD)
    d_rho = (fiber_tip(*(home + dr)) - fiber_tip(*(home - dr))) / (2 * _FD_RHO_M)
    kin.reset()
    return ProbePose.from_tip_motion(
        tip, d_alpha, d_rho, imaging=config.imaging, tip_depth_fraction=config.tip_depth_fraction
    )


class Simulator:
    """Robot, stages, kinematics, imager and tracker composed into one bench (see the module doc).

    With ``config.volume`` it acquires a C-scan stack around the last tracked depth each
    iteration and tracks the tip in 3-D (:attr:`volume`, :attr:`volume_tracker`); without, one
    B-scan (the paper's plane).
    """

    def __init__(self, config: SimConfig | None = None) -> None:
        self.config = config or SimConfig()
        self.robot = self.config.robot
        self.kinematics = make_kinematics(self.config.kinematics, self.robot)
        self.actuators = Actuators(self.config.actuators, self.robot)
        self.probe = self.config.probe or default_probe(self.config, self.kinematics)
        self.imager = OCTImager(self.config.imaging, self.probe, self.config.fiber)
        self.tracker = NCCTracker(self.config.tracker, self.config.imaging)
        vol = self.config.volume
        self.volume = None if vol is None else VolumeImager(self.imager, vol)
        self.volume_tracker = None if vol is None else VolumeTracker(self.tracker, vol)
        self.episode: Episode | None = None
        self.state: SceneState | None = None
        self.search_s = 0.0  # bench time of the start's search C-scan (volume, search_start), s
        sp = self.config.speeds
        self._speeds = np.tile([sp.rotary_rad_per_s, sp.linear_m_per_s], self.robot.n_tubes)
        self._q_last = self.robot.q_home

    # -- geometry without imaging --
    def scene(self, q: np.ndarray) -> SceneState:
        """Scene (fiber and tubes, base frame) at joints ``q``; raises KinematicsError."""
        return scene_from_nodes(*self.kinematics.scene_nodes(q), self.config.fiber)

    def tip_pixel(self, q: np.ndarray) -> np.ndarray:
        """True fiber end at ``q`` as [x_px, y_px, out_of_plane_m]."""
        return self.imager.tip_pixel(self.scene(q))

    tip = tip_pixel

    # -- one episode: both sides --
    def new_episode(self, rng: np.random.Generator) -> Episode:
        """Draw an episode's sample and fiber texture (the 3-D task draws it before its start
        and target, which must clear the sample's surface)."""
        return self.imager.new_episode(self.config.sample, rng,
                                       pool_size=self.config.sample_pool_size)

    def reset(self, q_start: np.ndarray, rng: np.random.Generator, *, full_frame: bool = False,
              episode: Episode | None = None) -> Measurement:
        """Stages at ``q_start``, the sample ``episode`` (None: a new draw after the stages'),
        the tracker's template taken at the known start tip (in a volume: from the slice
        through it)."""
        state = self.reset_stages(q_start, rng)
        self.reset_imaging(state, rng, episode)
        if self.volume is None:
            act = self.actuators
            return self._measure(act.q_actual, act.q_commanded, False, 0.0, rng, full_frame)
        q = np.asarray(q_start, dtype=np.float64).copy()
        m = self._measure(q, q.copy(), False, 0.0, rng, full_frame)
        if not self.search_s:
            return m
        return replace(m, imaging_s=m.imaging_s + self.search_s)  # the search is charged too

    def move(
        self, q_target: np.ndarray, rng: np.random.Generator, full_frame: bool = False
    ) -> Measurement:
        """One control iteration: command the stages, solve, image, track.

        Raises :class:`~ctr_oct_env.kinematics.KinematicsError` if the solver fails or snaps.
        """
        act = self.move_stages(q_target)
        return self._measure(act.q_actual, act.q_commanded, bool(np.any(act.limited)),
                             self.stage_motion_s(act.q_actual), rng, full_frame)

    # -- the robot's side (the paper's computer 1): stages and kinematics --
    def reset_stages(
        self, q_start: np.ndarray, rng: np.random.Generator | None = None
    ) -> SceneState:
        """Stages commanded to ``q_start`` (they stand at :attr:`Actuators.q_actual`, within
        their resolution and drive error of it), the solver's continuation restarted; the
        scene there. ``rng`` seeds the stages' scatter stream (one integer drawn)."""
        self.kinematics.reset()
        self.actuators.reset(q_start, rng)
        self._q_last = np.asarray(q_start, dtype=np.float64).copy()
        self.state = self.scene(self.actuators.q_actual)
        return self.state

    def move_stages(self, q_target: np.ndarray) -> ActuatorResult:
        """Command the stages toward ``q_target`` (rad, m) and solve the scene they reach
        (their scatter from the stream :meth:`reset_stages` seeded)."""
        act = self.actuators.command(q_target)
        self.state = self.scene(act.q_actual)
        return act

    def stage_motion_s(self, q_actual: np.ndarray) -> float:
        """Bench time of the stages' move from where they stood to ``q_actual`` (remembered):
        the largest joint move over its speed (the stages move together), plus settling."""
        moved = np.abs(q_actual - self._q_last) / self._speeds
        self._q_last = np.array(q_actual, dtype=np.float64)
        return float(moved.max()) + self.config.speeds.settle_s

    @property
    def frame_s(self) -> float:
        """Bench time of one B-scan: the paper's frame period (25 frames/s), s."""
        return 1.0 / self.config.imaging.frame_rate_hz

    # -- the imaging side (the paper's computer 2): imager and tracker --
    def reset_imaging(self, state: SceneState, rng: np.random.Generator,
                      episode: Episode | None = None) -> None:
        """The sample ``episode`` (None: a new draw from ``rng``); the tracker's template at the
        true tip of ``state`` (in a volume: in the slice through it)."""
        self.state = state
        self.episode = self.new_episode(rng) if episode is None else episode
        tip = self.imager.tip_pixel(state)
        roi = self.tracker.template_roi(tip[:2])
        if self.volume_tracker is None:
            region = self.imager.render(self.episode, state, rng, roi=roi)
            self.tracker.reset(region, roi[:2], tip[:2])
            return
        found, self.search_s = True, 0.0
        if self.config.volume.search_start:  # the depth from a search C-scan, not the truth
            offsets = self.config.volume.search_offsets_m
            regions = [self.imager.render(self.episode, self.volume.slice_scene(state, float(z)),
                                          rng, roi) for z in offsets]  # fmt: skip
            z, found = depth_from_search(np.stack(regions), offsets)
            self.search_s = self.volume.acquisition_s(roi[2] - roi[0], len(offsets))
            tip = np.array([tip[0], tip[1], z])
        scene = self.volume.slice_scene(state, float(tip[2]))
        self.volume_tracker.reset(self.imager.render(self.episode, scene, rng, roi), roi[:2], tip,
                                  found)

    def observe(
        self, rng: np.random.Generator, full_frame: bool = False
    ) -> tuple[np.ndarray, Any, np.ndarray]:
        """Image the current scene (in the plane: the search window only unless ``full_frame``;
        in a volume: the stack around the last estimate) and track the tip. Returns (image or
        stack, track, true tip [x_px, y_px, out_of_plane_m])."""
        if self.episode is None or self.state is None:
            raise RuntimeError("Simulator.observe() called before reset_imaging()")
        image, roi, offsets = self.acquire(rng, full_frame)
        return image, *self.track(image, roi, offsets)

    def acquisition(self, full_frame: bool = False
                    ) -> tuple[tuple[int, int, int, int], np.ndarray | None]:
        """The next acquisition: its window (x0, y0, x1, y1) px and the slice offsets (m). In
        the plane the tracker's search window (the whole B-scan when ``full_frame``) and no
        offsets; in a volume the search window and the C-scan's slices around the last depth."""
        if self.volume_tracker is None:
            h, w = self.config.imaging.shape
            return ((0, 0, w, h) if full_frame else self.tracker.search_roi()), None
        return self.volume_tracker.search_roi(), self.volume.offsets_m(self.volume_tracker.z_m)

    def acquire(self, rng: np.random.Generator, full_frame: bool = False
                ) -> tuple[np.ndarray, tuple[int, int, int, int], np.ndarray | None]:
        """The next acquisition made: (image or stack, window, offsets), see :meth:`acquisition`."""
        roi, offsets = self.acquisition(full_frame)
        if offsets is None:
            return self.imager.render(self.episode, self.state, rng, roi=roi), roi, None
        stack = self.volume.render_stack(self.episode, self.state, rng, self.volume_tracker.z_m,
                                         roi)
        return stack, roi, offsets

    def measurement(self, q: np.ndarray, q_cmd: np.ndarray, limited: bool, motion_s: float,
                    image: np.ndarray, roi: tuple[int, int, int, int],
                    offsets_m: np.ndarray | None = None) -> Measurement:
        """An iteration's record: the stages' result, then ``image`` tracked (a B-scan region
        over ``roi``, or a volume's stack over ``roi`` at ``offsets_m``)."""
        track, tip = self.track(image, roi, offsets_m)
        if offsets_m is None:
            return Measurement(q, q_cmd, limited, tip, track, image, motion_s, self.frame_s)
        imaging_s = self.volume.acquisition_s(roi[2] - roi[0])
        return Measurement(q, q_cmd, limited, tip, track, image, motion_s, imaging_s,
                           tuple(int(v) for v in roi), np.asarray(offsets_m, dtype=np.float64))

    def track(self, image: np.ndarray, roi: tuple[int, int, int, int],
              offsets_m: np.ndarray | None) -> tuple[Any, np.ndarray]:
        """The track of ``image`` (a plane's region, or a stack at ``offsets_m``) and the true
        tip [x_px, y_px, out_of_plane_m]."""
        if offsets_m is None:
            track = self.tracker.update(image, roi[:2])
        else:
            track = self.volume_tracker.update(image, roi[:2], offsets_m)
        return track, self.imager.tip_pixel(self.state)

    def _measure(self, q: np.ndarray, q_cmd: np.ndarray, limited: bool, motion_s: float,
                 rng: np.random.Generator, full: bool) -> Measurement:
        return self.measurement(q, q_cmd, limited, motion_s, *self.acquire(rng, full))

    def frame(self, rng: np.random.Generator, z_m: float | None = None) -> np.ndarray:
        """The full current B-scan (uint8, 350 × 500) with noise drawn from ``rng``; ``z_m``:
        the slice that far out of the plane instead (m)."""
        if self.episode is None or self.state is None:
            raise RuntimeError("Simulator.frame() called before reset()")
        state = self.state if z_m is None else self.volume.slice_scene(self.state, z_m)
        return self.imager.render(self.episode, state, rng)
