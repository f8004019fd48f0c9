"""Configuration of the Gymnasium environments: one validated object, loadable from YAML."""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from typing import Annotated, Any, ClassVar

from pydantic import Discriminator, Field, Tag, model_validator

from ctr_oct_env.config import ConfigError, StrictModel
from ctr_oct_env.joints import JointSetConfig, paper_inputs, volume_inputs
from ctr_oct_env.kinematics import RobotConfig
from ctr_oct_env.randomization import RandomizationConfig
from ctr_oct_env.simulator import SimConfig
from ctr_oct_env.tasks import TASKS, VOLUME_TASKS, Task3DConfig, TaskConfig, TaskRules

# a key only the volume's task has: the family's defaults put it in a volume's task mapping, so
# that its protocols "x", "y", "xy" (also the plane's names) are read as the volume's
_VOLUME_KEY = "volume_half_um"


def _task_family(value: Any) -> str:
    """The task config's family: a Task3DConfig, or a mapping with a volume-only key or a
    volume-only protocol, is the volume's."""
    if isinstance(value, TaskRules):
        return "volume" if isinstance(value, Task3DConfig) else "plane"
    if isinstance(value, Mapping):
        volume_only = set(Task3DConfig.model_fields) - set(TaskConfig.model_fields)
        if value.get("task") in ("xyz", "z") or volume_only & set(value):
            return "volume"
    return "plane"


class EnvConfig(StrictModel):
    """Everything an env id can be configured with (``gym.make(id, config=...)``), plane or
    volume: one config, whose family is its acquisition (``sim.volume`` None: the paper's
    B-scan plane, the ``CTROCT-*`` ids; set: a C-scan, the ``CTROCT3D-*`` ids, which fill it in
    when it is left out, :meth:`of_family`).

    ``task`` is the family's: :class:`~ctr_oct_env.tasks.TaskConfig` (protocols ``x``, ``y``,
    ``xy``) in the plane, :class:`~ctr_oct_env.tasks.Task3DConfig` (``xyz``, and ``x``, ``y``,
    ``z``, ``xy``) in a volume.

    ``joints`` are the actuated inputs and their ``step``, each input's increment at |a| = 1. In
    the plane they are the paper's (α3, ρ2 = ρ3) with steps (0.05 rad, 100 µm), which move the
    tip by at most ~9 px (90 µm) along Y and ~19 px (110 µm) along X per step on the prototype: a
    few percent of the 3 mm × 3.54 mm field, and inside the tracker's search margin (±24 × ±12
    px). In a volume the default inputs are ``ctr-oct bench jointsets``'s choice and, with no
    ``step``, ``max_step_um`` scales the action: at |a_j| = 1 input j moves the tip this far at
    home (from the home Jacobian), capped by the stages' velocity limit; about a third of the
    tracker's in-plane search margin and of the C-scan's out-of-plane capture.

    ``latency_frames`` models the bench's asynchrony (the paper's two computers talk over UDP):
    the observation, the reward and the "reached" and "lost" ends use the image and tracker
    output of that many frames ago, while the robot, the truth in ``info`` and the out-of-field
    end are current. 0 (the default) is a controller that sees each frame before it acts.

    Keys of earlier versions, read for one version (with a DeprecationWarning where they were
    public): ``max_delta_alpha3_rad`` / ``max_delta_rho_m`` as ``joints.step``, ``crop_size_px``
    as ``image_size_px``, and the volume's nesting ``sim: {sim: {...}, joints, volume, speeds}``
    as ``sim: {..., volume, speeds}`` and ``joints``.
    """

    preset_kind: ClassVar[str] = "env"  # presets: configs/env_<name>.yaml (a volume's: env3d_)

    sim: SimConfig = Field(default_factory=SimConfig)
    task: Annotated[
        Annotated[TaskConfig, Tag("plane")] | Annotated[Task3DConfig, Tag("volume")],
        Discriminator(_task_family),
    ] = Field(default_factory=TaskConfig)
    randomization: RandomizationConfig = Field(default_factory=RandomizationConfig)
    joints: JointSetConfig = Field(
        default_factory=JointSetConfig,
        description="actuated inputs and their increments at |a| = 1 (the plane: the paper's "
        "α3, ρ2 = ρ3)",
    )
    max_step_um: float = Field(
        40.0, gt=0, le=150, description="tip motion at |a| = 1 when joints.step is unset, µm"
    )
    image_size_px: int = Field(64, ge=36, le=256, description="Image ids: side of each view, px")
    out_of_plane_cue: bool = Field(
        False, description="CTROCT3D-Image: observe the target's out-of-plane offset from the "
        "scanned slab (on from -v2)"
    )
    latency_frames: int = Field(
        0, ge=0, le=25, description="the agent sees the image and track of this many frames ago"
    )
    trail_length: int = Field(30, ge=0, description="render: tracked positions drawn")

    @classmethod
    def of_family(cls, value: Any, volume: bool) -> EnvConfig:
        """``value`` as :meth:`from_any` reads it, for a plane id or (``volume``) a volume id:
        None, a mapping and a preset name take the family's defaults (a volume's presets are
        ``configs/env3d_<name>.yaml``); a config of the other family is refused."""
        if isinstance(value, EnvConfig):
            config = value
        else:
            data = cls.mapping_of(value, "env3d" if volume else None)
            config = cls(**(_as_volume(data) if volume else data))
        if config.volume != volume:
            family = "a volume (CTROCT3D-*)" if config.volume else "a plane (CTROCT-*)"
            raise ConfigError(f"EnvConfig: this id needs {'a volume' if volume else 'a plane'}"
                              f" config, got {family} one (sim.volume={config.sim.volume})")
        return config

    @property
    def volume(self) -> bool:
        """The family: a volume (C-scan) config, else the plane's."""
        return self.sim.volume is not None

    @model_validator(mode="before")
    @classmethod
    def _family_defaults(cls, data: Any) -> Any:
        """The family's defaults for what a mapping leaves out (see the class doc), and the keys
        of earlier versions."""
        if not isinstance(data, dict):
            return data
        data = dict(data)
        if "crop_size_px" in data:
            warnings.warn("crop_size_px: use image_size_px (the old key goes in the next "
                          "version)", DeprecationWarning, stacklevel=2)  # fmt: skip
            if "image_size_px" in data:
                raise ValueError("give image_size_px or the old crop_size_px, not both")
            data["image_size_px"] = data.pop("crop_size_px")
        sim = data.get("sim")
        if isinstance(sim, dict) and ("sim" in sim or "joints" in sim):
            data = _as_volume(data)  # the volume's nesting of earlier versions
        sim = data.get("sim")
        volume = (sim.volume if isinstance(sim, SimConfig) else (sim or {}).get("volume"))
        task = data.get("task")
        if not isinstance(task, TaskRules):  # a task config object keeps its family
            task = dict(task or {})
            task.setdefault("task", "xyz" if volume is not None else "xy")
            if volume is not None:
                task.setdefault(_VOLUME_KEY, Task3DConfig.model_fields[_VOLUME_KEY].default)
        data["task"] = task
        n_tubes = _tube_count(data.get("sim"))
        if volume is None:
            data["joints"] = _paper_joints(data, n_tubes)
        else:
            data["joints"] = _volume_joints(data.get("joints"), n_tubes)
        return data

    @model_validator(mode="after")
    def _one_family(self) -> EnvConfig:
        if self.volume != isinstance(self.task, Task3DConfig):
            kind = type(self.task).__name__
            raise ValueError(
                f"task is a {kind} (task.task={self.task.task!r}), the "
                f"{'volume' if not self.volume else 'plane'}'s, but sim.volume is "
                f"{self.sim.volume}: a plane's task is a TaskConfig (protocols {list(TASKS)}), "
                f"a volume's a Task3DConfig ({list(VOLUME_TASKS)})"
            )
        if not self.volume:
            paper = paper_inputs(self.sim.robot.n_tubes)
            if tuple(self.joints.inputs) != paper:
                raise ValueError(
                    f"the 2-D ids actuate the paper's inputs {list(paper)} (on this "
                    f"{self.sim.robot.n_tubes}-tube robot), got {list(self.joints.inputs)}; other "
                    "joint sets are the 3-D ids' (CTROCT3D-*)"
                )
            if self.joints.step is None:
                raise ValueError("joints.step is required: [Δα3 rad, Δρ m] at |a| = 1")
        return self

    @property
    def crop_size_px(self) -> int:
        """The Image ids' view side, px (deprecated: ``image_size_px``)."""
        return self.image_size_px

    @property
    def step(self) -> tuple[float, ...]:
        """Each input's increment at |a| = 1 (the plane: Δα3 rad, Δρ m)."""
        if self.joints.step is None:
            raise AttributeError("joints.step is unset: the env scales the action from "
                                 "max_step_um")  # fmt: skip
        return tuple(self.joints.step)

    @property
    def max_delta_alpha3_rad(self) -> float:
        """Δα3 at |a| = 1, rad (deprecated: ``joints.step[0]``)."""
        return self.step[0]

    @property
    def max_delta_rho_m(self) -> float:
        """Δρ at |a| = 1, m (deprecated: ``joints.step[1]``)."""
        return self.step[1]


def _tube_count(sim: Any) -> int:
    """The tube count of a ``sim`` config or mapping (3, the prototype's, when its robot is left
    out or does not validate: the field's own validation reports that)."""
    if isinstance(sim, SimConfig):
        return sim.robot.n_tubes
    robot = sim.get("robot") if isinstance(sim, Mapping) else None
    if robot is None:
        return RobotConfig().n_tubes
    try:
        return RobotConfig.from_any(robot).n_tubes
    except ValueError:
        return RobotConfig().n_tubes


def _paper_joints(data: dict[str, Any], n_tubes: int) -> dict[str, Any]:
    """A plane's ``joints``: the paper's inputs (on ``n_tubes``, :func:`paper_inputs`) and steps
    for what a mapping leaves out;
    ``max_delta_alpha3_rad`` / ``max_delta_rho_m`` (before the joint set owned the scaling) read
    as ``joints.step``, for one version (popped from ``data``)."""
    joints = data.get("joints")
    if isinstance(joints, JointSetConfig):
        joints = joints.model_dump()
    joints = dict(joints or {})
    old = [k for k in _OLD_STEP_KEYS if k in data]
    if old:
        warnings.warn(
            f"{', '.join(old)}: use joints.step [Δα3 rad, Δρ m] instead (the old keys go in "
            "the next version)", DeprecationWarning, stacklevel=4,
        )
        if "step" in joints:
            raise ValueError("give joints.step or the old max_delta_* keys, not both")
        joints["step"] = tuple(data.pop(k, d) for k, d in zip(_OLD_STEP_KEYS, PAPER_STEP,
                                                               strict=True))
    joints.setdefault("inputs", paper_inputs(n_tubes))
    joints.setdefault("step", PAPER_STEP)
    return joints


def _volume_joints(joints: Any, n_tubes: int) -> Any:
    """A volume's ``joints``, with :func:`volume_inputs` when a mapping leaves them out."""
    if isinstance(joints, JointSetConfig):
        return joints
    joints = dict(joints or {})
    joints.setdefault("inputs", volume_inputs(n_tubes))
    return joints


def _as_volume(data: dict[str, Any]) -> dict[str, Any]:
    """``data`` with a volume acquisition (the default C-scan unless given), the volume's
    nesting of earlier versions (``sim: {sim: {...}, joints}``) flattened."""
    data = dict(data)
    sim = data.get("sim")
    sim = sim.model_dump() if isinstance(sim, SimConfig) else dict(sim or {})
    if "sim" in sim or "joints" in sim:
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


PAPER_STEP = (0.05, 100e-6)  # (Δα3 rad, Δρ m) at |a| = 1, see EnvConfig
_OLD_STEP_KEYS = ("max_delta_alpha3_rad", "max_delta_rho_m")


def default_config() -> EnvConfig:
    """The configuration every env id uses unless told otherwise (``configs/env_default.yaml``)."""
    return EnvConfig()
