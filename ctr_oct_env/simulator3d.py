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

from typing import Any

import numpy as np
from pydantic import Field, model_validator

from ctr_oct_env.config import StrictModel
from ctr_oct_env.joints import JointSet, JointSetConfig
from ctr_oct_env.oct.imager import Episode
from ctr_oct_env.oct.volume import VolumeConfig, VolumeImager
from ctr_oct_env.simulator import Measurement, SimConfig, Simulator, StageSpeedConfig
from ctr_oct_env.tracking3d import Track3DResult, VolumeTracker

__all__ = ["Measurement3D", "Sim3DConfig", "Simulator3D", "StageSpeedConfig"]


class Sim3DConfig(StrictModel):
    """The 2-D setup (its stage speeds included) plus the actuated joints and the C-scan.

    ``speeds`` given here (as the 3-D config of earlier versions had them) are the setup's
    ``sim.speeds``.
    """

    sim: SimConfig = Field(default_factory=SimConfig)
    joints: JointSetConfig = Field(default_factory=JointSetConfig)
    volume: VolumeConfig = Field(default_factory=VolumeConfig)

    @model_validator(mode="before")
    @classmethod
    def _speeds_into_sim(cls, data: Any) -> Any:
        if not isinstance(data, dict) or "speeds" not in data:
            return data
        data = dict(data)
        sim = data.get("sim")
        sim = sim.model_dump() if isinstance(sim, SimConfig) else dict(sim or {})
        if "speeds" in sim:
            raise ValueError("give the stage speeds once: sim.speeds (or the older speeds)")
        sim["speeds"] = data.pop("speeds")
        data["sim"] = sim
        return data

    @property
    def speeds(self) -> StageSpeedConfig:
        return self.sim.speeds


Measurement3D = Measurement  # the one Measurement (ctr_oct_env.simulator), for one version


class Simulator3D:
    """The bench in 3-D (see the module doc)."""

    def __init__(self, config: Sim3DConfig | None = None) -> None:
        self.config = config or Sim3DConfig()
        self.sim = Simulator(self.config.sim)
        self.robot = self.sim.robot
        self.joints = JointSet(self.config.joints, self.robot.q_home)
        self.volume = VolumeImager(self.sim.imager, self.config.volume)
        self.tracker = VolumeTracker(self.sim.tracker, self.config.volume)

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
              episode: Episode | None = None) -> Measurement:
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
        return self._measure(q, q.copy(), False, 0.0, rng)

    def move(self, q_target: np.ndarray, rng: np.random.Generator) -> Measurement:
        """One iteration: command, solve, acquire, track (raises KinematicsError on a failure)."""
        act = self.sim.move_stages(q_target)
        motion = self.stage_motion_s(act.q_actual)
        return self._measure(act.q_actual, act.q_commanded, bool(np.any(act.limited)), motion,
                             rng)

    def stage_motion_s(self, q_actual: np.ndarray) -> float:
        """Bench time of the stages' move to ``q_actual`` (:meth:`Simulator.stage_motion_s`)."""
        return self.sim.stage_motion_s(q_actual)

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
                    ) -> Measurement:
        """The iteration's record: the stages' result, then the stack tracked."""
        _, track, tip, imaging_s = self.track(stack, roi, offsets_m)
        return Measurement(q, q_cmd, limited, tip, track, stack, motion_s, imaging_s,
                           tuple(int(v) for v in roi), np.asarray(offsets_m, dtype=np.float64))

    def _measure(self, q: np.ndarray, q_cmd: np.ndarray, limited: bool, motion_s: float,
                 rng: np.random.Generator) -> Measurement:
        return self.measurement(q, q_cmd, limited, motion_s, *self.acquire(rng))
