"""The 3-D bench: actuated joint set → stages → kinematics → scene → C-scan stack → 3-D tracker.

:class:`Simulator3D` reuses the 2-D :class:`~ctr_oct_env.simulator.Simulator` for the robot's
side (its stages, kinematics, probe and imager, through their public methods) and replaces the
imaging side by a :class:`~ctr_oct_env.oct.volume.VolumeImager` and a
:class:`~ctr_oct_env.tracking3d.VolumeTracker`. Each iteration also reports its *bench time*:
the seconds the instrument would spend, the stage motion (the largest joint move over its
speed, the stages moving together) then the acquisition of the stack over the tracker's search
window (:meth:`VolumeImager.acquisition_s`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import Field

from ctr_oct_env.config import StrictModel
from ctr_oct_env.joints import JointSet, JointSetConfig
from ctr_oct_env.oct.imager import Episode
from ctr_oct_env.oct.volume import VolumeConfig, VolumeImager
from ctr_oct_env.simulator import SimConfig, Simulator
from ctr_oct_env.tracking3d import Track3DResult, VolumeTracker

__all__ = ["Measurement3D", "Sim3DConfig", "Simulator3D", "StageSpeedConfig"]


class StageSpeedConfig(StrictModel):
    """Stage speeds for the bench time (assumptions: OWIS LIMES/DRTM stages run faster, these
    are moderate closed-loop speeds for a fiber near tissue)."""

    linear_m_per_s: float = Field(2e-3, gt=0, description="linear stages, m/s (assumption)")
    rotary_rad_per_s: float = Field(0.35, gt=0, description="rotary stages, rad/s (assumption)")
    settle_s: float = Field(0.0, ge=0, description="added after every move, s (assumption: 0)")


class Sim3DConfig(StrictModel):
    """The 2-D setup plus the actuated joints, the C-scan and the stage speeds."""

    sim: SimConfig = Field(default_factory=SimConfig)
    joints: JointSetConfig = Field(default_factory=JointSetConfig)
    volume: VolumeConfig = Field(default_factory=VolumeConfig)
    speeds: StageSpeedConfig = Field(default_factory=StageSpeedConfig)


@dataclass(frozen=True)
class Measurement3D:
    """One 3-D control iteration: truth from the simulator, the track from the stack."""

    q: np.ndarray  # actual joints after the stages (6,) rad, m
    q_commanded: np.ndarray
    actuator_limited: bool
    tip: np.ndarray  # true fiber end [x_px, y_px, out_of_plane_m]
    track: Track3DResult
    stack: np.ndarray  # (n_slices, h, w) uint8: the search window of every slice
    motion_s: float  # bench time of the stage move
    imaging_s: float  # bench time of the acquisition
    roi: tuple[int, int, int, int]  # the stack's window in the B-scan (x0, y0, x1, y1), px
    offsets_m: np.ndarray  # (n_slices,) the slices' out-of-plane offsets, m

    @property
    def bench_s(self) -> float:
        return self.motion_s + self.imaging_s

    @property
    def tracked(self) -> np.ndarray:
        """Tracked tip [x_px, y_px, out_of_plane_m]."""
        return np.array([self.track.x_px, self.track.y_px, self.track.z_m])


class Simulator3D:
    """The bench in 3-D (see the module doc)."""

    def __init__(self, config: Sim3DConfig | None = None) -> None:
        self.config = config or Sim3DConfig()
        self.sim = Simulator(self.config.sim)
        self.robot = self.sim.robot
        self.joints = JointSet(self.config.joints, self.robot.q_home)
        self.volume = VolumeImager(self.sim.imager, self.config.volume)
        self.tracker = VolumeTracker(self.sim.tracker, self.config.volume)
        s = self.config.speeds
        self._speeds = np.tile([s.rotary_rad_per_s, s.linear_m_per_s], self.robot.n_tubes)
        self._q_last = self.robot.q_home

    @property
    def kinematics(self):
        return self.sim.kinematics

    @property
    def episode(self) -> Episode | None:
        """The current episode's sample and fiber texture (None before the first reset)."""
        return self.sim.episode

    def tip(self, q: np.ndarray) -> np.ndarray:
        """True fiber end at ``q`` as [x_px, y_px, out_of_plane_m] (raises KinematicsError)."""
        return self.sim.tip_pixel(q)

    def new_episode(self, rng: np.random.Generator) -> Episode:
        """Draw the episode's sample (before the task draws its start and target above it)."""
        return self.sim.imager.new_episode(self.sim.config.sample, rng,
                                           pool_size=self.sim.config.sample_pool_size)

    def reset(self, q_start: np.ndarray, rng: np.random.Generator,
              episode: Episode | None = None) -> Measurement3D:
        """Stages at ``q_start``, the sample ``episode`` (None: a new one), the template from the
        slice through the tip."""
        if episode is None:
            episode = self.new_episode(rng)
        state = self.sim.reset_stages(q_start, rng)
        imager = self.sim.imager
        self.sim.episode, self.sim.state = episode, state
        tip = imager.tip_pixel(state)
        roi = self.tracker.tracker.template_roi(tip[:2])
        region = imager.render(episode, self.volume.slice_scene(state, float(tip[2])), rng, roi)
        self.tracker.reset(region, roi[:2], tip)
        q = np.asarray(q_start, dtype=np.float64).copy()
        self._q_last = q
        return self._measure(q, q.copy(), False, 0.0, rng)

    def move(self, q_target: np.ndarray, rng: np.random.Generator) -> Measurement3D:
        """One iteration: command, solve, acquire, track (raises KinematicsError on a failure)."""
        act = self.sim.move_stages(q_target)
        motion = self.stage_motion_s(act.q_actual)
        return self._measure(act.q_actual, act.q_commanded, bool(np.any(act.limited)), motion,
                             rng)

    def stage_motion_s(self, q_actual: np.ndarray) -> float:
        """Bench time of the stages' move from where they stood to ``q_actual`` (remembered)."""
        moved = np.abs(q_actual - self._q_last) / self._speeds
        self._q_last = np.array(q_actual, dtype=np.float64)
        return float(moved.max()) + self.config.speeds.settle_s

    def acquisition(self) -> tuple[tuple[int, int, int, int], np.ndarray]:
        """The next C-scan: the search window (x0, y0, x1, y1) px and the slice offsets (m)."""
        return self.tracker.search_roi(), self.volume.offsets_m(self.tracker.z_m)

    def acquire(self, rng: np.random.Generator
                ) -> tuple[np.ndarray, tuple[int, int, int, int], np.ndarray]:
        """The stack around the last estimate: (stack, window, offsets), see :meth:`acquisition`."""
        roi, offsets = self.acquisition()
        stack = self.volume.render_stack(self.sim.episode, self.sim.state, rng,
                                         self.tracker.z_m, roi)
        return stack, roi, offsets

    def observe(self, rng: np.random.Generator) -> tuple[np.ndarray, Track3DResult, np.ndarray,
                                                         float]:
        """Acquire the stack around the last estimate and track: (stack, track, true tip, s)."""
        return self.track(*self.acquire(rng))

    def track(self, stack: np.ndarray, roi: tuple[int, int, int, int], offsets_m: np.ndarray
              ) -> tuple[np.ndarray, Track3DResult, np.ndarray, float]:
        """Track the tip in ``stack`` acquired over ``roi`` at ``offsets_m``: (stack, track,
        true tip, acquisition s)."""
        track = self.tracker.update(stack, roi[:2], offsets_m)
        tip = self.sim.imager.tip_pixel(self.sim.state)
        return stack, track, tip, self.volume.acquisition_s(roi[2] - roi[0])

    def measurement(self, q: np.ndarray, q_cmd: np.ndarray, limited: bool, motion_s: float,
                    stack: np.ndarray, roi: tuple[int, int, int, int], offsets_m: np.ndarray
                    ) -> Measurement3D:
        """The iteration's record: the stages' result, then the stack tracked."""
        _, track, tip, imaging_s = self.track(stack, roi, offsets_m)
        return Measurement3D(q, q_cmd, limited, tip, track, stack, motion_s, imaging_s,
                             tuple(int(v) for v in roi), np.asarray(offsets_m, dtype=np.float64))

    def _measure(self, q: np.ndarray, q_cmd: np.ndarray, limited: bool, motion_s: float,
                 rng: np.random.Generator) -> Measurement3D:
        return self.measurement(q, q_cmd, limited, motion_s, *self.acquire(rng))
