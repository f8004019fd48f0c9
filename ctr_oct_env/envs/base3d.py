"""The Gymnasium layer of the 3-D task: config, episodes, one step, ends, info, rendering.

Subclasses (:mod:`ctr_oct_env.envs.coords3d`) say what the agent observes. The physics lives in
:class:`~ctr_oct_env.simulator.Simulator` with a volume acquisition, the rules in
:class:`~ctr_oct_env.tasks.PositioningTask` (axes ``"xyz"``).
"""

from __future__ import annotations

import abc
from collections import deque
from collections.abc import Mapping
from pathlib import Path
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from pydantic import Field, model_validator

from ctr_oct_env.config import StrictModel
from ctr_oct_env.envs.base import MeasuredStep, MeasurementDelay, draw_marks, with_redraws
from ctr_oct_env.joints import JointSet, JointSetConfig, tip_jacobian
from ctr_oct_env.kinematics import KinematicsError
from ctr_oct_env.oct.imager import Episode
from ctr_oct_env.oct.volume import VolumeConfig
from ctr_oct_env.randomization import RandomizationConfig, randomized_sim_config
from ctr_oct_env.simulator import Measurement, SimConfig, Simulator
from ctr_oct_env.tasks import Errors, PositioningTask, Task3DConfig, solver_failure


class Env3DConfig(StrictModel):
    """Everything a 3-D env id can be configured with (``gym.make(id, config=...)``).

    ``sim`` is the one simulator's config with a volume acquisition (``sim.volume``, a C-scan;
    the default when left out); ``joints`` the actuated inputs. ``max_step_um`` scales the
    action: at |a_j| = 1 input j moves the tip this far at home (from the home Jacobian), capped
    by the stages' velocity limit; about a third of the tracker's in-plane search margin and of
    the C-scan's out-of-plane capture, so one step cannot outrun the tracker.

    The nesting of earlier versions (``sim: {sim: {...}, joints, volume, speeds}``) is read as
    ``sim: {..., volume, speeds}`` and ``joints``, for one version.
    """

    preset_kind: ClassVar[str] = "env3d"  # presets: configs/env3d_<name>.yaml

    sim: SimConfig = Field(default_factory=lambda: SimConfig(volume=VolumeConfig()))
    joints: JointSetConfig = Field(default_factory=JointSetConfig)
    task: Task3DConfig = Field(default_factory=Task3DConfig)
    randomization: RandomizationConfig = Field(default_factory=RandomizationConfig)
    max_step_um: float = Field(40.0, gt=0, le=150, description="tip motion at |a| = 1, µm")
    image_size_px: int = Field(64, ge=36, le=256, description="Image id: side of each channel, px")
    latency_frames: int = Field(
        0, ge=0, le=25, description="the agent sees the stack and track of this many frames ago"
    )
    trail_length: int = Field(30, ge=0, description="render: tracked positions drawn")

    @model_validator(mode="before")
    @classmethod
    def _volume_sim(cls, data: Any) -> Any:
        """The old nesting flattened (see the class doc); a volume when ``sim`` has none."""
        if not isinstance(data, dict):
            return data
        data = dict(data)
        sim = data.get("sim")
        sim = sim.model_dump() if isinstance(sim, SimConfig) else dict(sim or {})
        if "sim" in sim or "joints" in sim:  # the nesting of earlier versions
            inner = sim.pop("sim", None)
            inner = inner.model_dump() if isinstance(inner, SimConfig) else dict(inner or {})
            if "joints" in sim:
                if "joints" in data:
                    raise ValueError("give the joints once: joints (or the older sim.joints)")
                data["joints"] = sim.pop("joints")
            sim = {**inner, **sim}
        sim.setdefault("volume", {})
        if sim["volume"] is None:
            raise ValueError("sim.volume: the 3-D ids acquire a C-scan; give its settings or "
                             "leave it out for the default")  # fmt: skip
        data["sim"] = sim
        return data


ConfigLike = Env3DConfig | Mapping[str, Any] | str | Path | None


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


class CTROCT3DEnv(MeasuredStep, gym.Env):
    """Base class of the 3-D envs (see :class:`~ctr_oct_env.envs.coords3d.Coords3DEnv`)."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 25}

    def __init__(self, config: ConfigLike = None, render_mode: str | None = None) -> None:
        cfg = Env3DConfig.from_any(config)
        self._check_render_mode(render_mode)
        self.config = cfg
        self.render_mode = render_mode
        self.sim = Simulator(cfg.sim)
        self.task = PositioningTask(cfg.task, cfg.sim.imaging)
        self.height_px, self.width_px = cfg.sim.imaging.shape
        joints = JointSet(cfg.joints, self.sim.robot.q_home)
        self.joints = joints.scaled(action_scale(self.sim, joints, self.task, cfg.max_step_um))
        self.scale = self.joints.scale
        self._half = self.task.input_ranges(self.sim, self.joints)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(self.joints.k,),
                                           dtype=np.float32)
        self.observation_space = self._make_observation_space()
        self._trail: deque[np.ndarray] = deque(maxlen=max(cfg.trail_length, 1))
        self._latency = MeasurementDelay(cfg.latency_frames)
        self._last = None

    @abc.abstractmethod
    def _make_observation_space(self) -> gym.spaces.Space: ...

    @abc.abstractmethod
    def _observe(self, m: Measurement, errors: Errors) -> Any: ...

    # -- Gymnasium API --
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed)
        episode, q_start, self.target = self._draw_episode()
        self._render_seed = int(self.np_random.integers(2**62))
        self._command = self.joints.u(q_start)
        self._trail.clear()
        self.steps = 0
        self.bench_s = 0.0
        m = self._latency.reset(self.sim.reset(q_start, self.np_random, episode=episode))
        errors = self.task.errors(m, self.target)
        obs = self._observe(m, errors)
        self._remember(m, errors, obs)
        return obs, self._info(m, errors, None)

    def _draw_episode(self) -> tuple[Episode, np.ndarray, np.ndarray]:
        """The episode's simulator (randomized if on), sample, start joints and target."""
        cfg = self.config

        def draw() -> tuple[Episode, np.ndarray, np.ndarray]:
            if cfg.randomization.enabled:
                self.sim = Simulator(
                    randomized_sim_config(cfg.sim, cfg.randomization, self.np_random)
                )
            episode = self.sim.new_episode(self.np_random)
            q_start, target = self.task.sample(self.sim, self.np_random, self.joints,
                                               self._half, episode.sample.surface_px)
            return episode, q_start, target

        return with_redraws(draw, cfg.randomization.enabled)

    def step(self, action: np.ndarray) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        q_target = self._joint_target(action)  # action → Δ inputs → commanded joints
        try:  # stages → kinematics → scene → C-scan stack → 3-D tracker
            m = self.sim.move(q_target, self.np_random)
        except KinematicsError as err:
            return self._failed_solve(solver_failure(err))
        return self._measured(m)

    def render(self) -> np.ndarray | None:
        """The B-scan slice at the tracked depth, target (green), tracked tip and trail."""
        if self.render_mode != "rgb_array" or self._last is None:
            return None
        m = self._last.measurement
        rng = np.random.default_rng([self._render_seed, self.steps])
        frame = self.sim.frame(rng, z_m=m.track.z_m)
        return draw_marks(frame, self._trail, self.target, m.track.lost)

    # -- pieces --
    def _goal(self) -> np.ndarray:
        return self.target

    def _info_extra(self, m: Measurement, errors: Errors) -> dict[str, Any]:
        """Per-axis errors and points [x_px, y_px, z_m]."""
        return {
            "error_xyz_um": errors.true_um.copy(),
            "tracked_error_xyz_um": errors.tracked_um.copy(),
            "tip": m.tip.copy(),
            "tracked": m.tracked,
            "target": self.target.copy(),
        }
