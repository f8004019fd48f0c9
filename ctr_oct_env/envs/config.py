"""Configuration of the Gymnasium environments: one validated object, loadable from YAML."""

from __future__ import annotations

import warnings
from typing import Any, ClassVar

from pydantic import Field, field_validator, model_validator

from ctr_oct_env.config import StrictModel
from ctr_oct_env.joints import PAPER_INPUTS, JointSetConfig
from ctr_oct_env.randomization import RandomizationConfig
from ctr_oct_env.simulator import SimConfig
from ctr_oct_env.tasks import TaskConfig


class EnvConfig(StrictModel):
    """Everything an env id can be configured with (``gym.make(id, config=...)``).

    ``joints`` are the actuated inputs, the paper's (α3, ρ2 = ρ3), and their ``step``: the
    increments (0.05 rad, 100 µm) that scale the action [-1, 1]² to one control iteration's joint
    increment. They move the tip by at most ~9 px (90 µm) along Y and ~19 px (110 µm) along X per
    step on the prototype: a few percent of the 3 mm × 3.54 mm field, and inside the tracker's
    search margin (±24 × ±12 px). The keys ``max_delta_alpha3_rad`` and ``max_delta_rho_m`` of
    earlier versions are read as ``joints.step`` (with a DeprecationWarning) for one version.

    ``latency_frames`` models the bench's asynchrony (the paper's two computers talk over UDP):
    the observation, the reward and the "reached" and "lost" ends use the image and tracker
    output of that many frames ago, while the robot, the truth in ``info`` and the out-of-field
    end are current. 0 (the default) is a controller that sees each frame before it acts.
    """

    preset_kind: ClassVar[str] = "env"  # presets: configs/env_<name>.yaml

    sim: SimConfig = Field(default_factory=SimConfig)
    task: TaskConfig = Field(default_factory=TaskConfig)
    randomization: RandomizationConfig = Field(default_factory=RandomizationConfig)
    joints: JointSetConfig = Field(
        default_factory=JointSetConfig,
        description="actuated inputs (the paper's α3, ρ2 = ρ3) and their increments at |a| = 1",
    )
    crop_size_px: int = Field(64, ge=36, le=256, description="Image env: side of each view, px")
    latency_frames: int = Field(
        0, ge=0, le=25, description="the agent sees the image and track of this many frames ago"
    )
    trail_length: int = Field(30, ge=0, description="render: tracked positions drawn")

    @model_validator(mode="before")
    @classmethod
    def _joint_defaults(cls, data: Any) -> Any:
        """A partial ``joints`` mapping takes the paper's inputs and steps for what it leaves
        out; ``max_delta_alpha3_rad`` / ``max_delta_rho_m`` (before the joint set owned the
        scaling) are read as ``joints.step``, for one version."""
        if not isinstance(data, dict):
            return data
        data = dict(data)
        joints = data.get("joints")
        if isinstance(joints, JointSetConfig):
            joints = joints.model_dump()
        joints = dict(joints or {})
        old = [k for k in _OLD_STEP_KEYS if k in data]
        if old:
            warnings.warn(
                f"{', '.join(old)}: use joints.step [Δα3 rad, Δρ m] instead (the old keys go in "
                "the next version)", DeprecationWarning, stacklevel=2,
            )
            if "step" in joints:
                raise ValueError("give joints.step or the old max_delta_* keys, not both")
            joints["step"] = tuple(data.pop(k, d) for k, d in zip(_OLD_STEP_KEYS, PAPER_STEP,
                                                                   strict=True))
        joints.setdefault("inputs", PAPER_INPUTS)
        joints.setdefault("step", PAPER_STEP)
        data["joints"] = joints
        return data

    @field_validator("joints")
    @classmethod
    def _paper_inputs(cls, v: JointSetConfig) -> JointSetConfig:
        if tuple(v.inputs) != PAPER_INPUTS:
            raise ValueError(
                f"the 2-D ids actuate the paper's inputs {list(PAPER_INPUTS)}, got "
                f"{list(v.inputs)}; other joint sets are the 3-D ids' (CTROCT3D-*)"
            )
        if v.step is None:
            raise ValueError("joints.step is required: [Δα3 rad, Δρ m] at |a| = 1")
        return v

    @property
    def step(self) -> tuple[float, float]:
        """(Δα3 rad, Δρ m) at |a| = 1."""
        assert self.joints.step is not None
        return (self.joints.step[0], self.joints.step[1])

    @property
    def max_delta_alpha3_rad(self) -> float:
        """Δα3 at |a| = 1, rad (deprecated: ``joints.step[0]``)."""
        return self.step[0]

    @property
    def max_delta_rho_m(self) -> float:
        """Δρ at |a| = 1, m (deprecated: ``joints.step[1]``)."""
        return self.step[1]


PAPER_STEP = (0.05, 100e-6)  # (Δα3 rad, Δρ m) at |a| = 1, see EnvConfig
_OLD_STEP_KEYS = ("max_delta_alpha3_rad", "max_delta_rho_m")


def default_config() -> EnvConfig:
    """The configuration every env id uses unless told otherwise (``configs/env_default.yaml``)."""
    return EnvConfig()
