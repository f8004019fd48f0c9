"""The volume ids' config and base: the one env base (:class:`~ctr_oct_env.envs.base.CTROCTEnv`)
on an :class:`Env3DConfig`.

Subclasses (:mod:`ctr_oct_env.envs.coords3d`) say what the agent observes. The physics lives in
:class:`~ctr_oct_env.simulator.Simulator` with a volume acquisition, the rules in
:class:`~ctr_oct_env.tasks.PositioningTask` (axes ``"xyz"``).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any, ClassVar

from pydantic import Field, model_validator

from ctr_oct_env.config import StrictModel
from ctr_oct_env.envs.base import CTROCTEnv, action_scale  # noqa: F401 (action_scale re-exported)
from ctr_oct_env.joints import JointSetConfig
from ctr_oct_env.oct.volume import VolumeConfig
from ctr_oct_env.randomization import RandomizationConfig
from ctr_oct_env.simulator import SimConfig
from ctr_oct_env.tasks import Task3DConfig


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


class CTROCT3DEnv(CTROCTEnv):
    """Base class of the volume ids (see :class:`~ctr_oct_env.envs.coords3d.Coords3DEnv`): the
    one env base on an :class:`Env3DConfig` (``task`` must be None: the volume's axes are
    ``"xyz"``)."""

    config_class: ClassVar[type[Any]] = Env3DConfig

    def __init__(self, config: ConfigLike = None, task: str | None = None,
                 render_mode: str | None = None, version: int = 0) -> None:
        if task is not None:
            raise ValueError(f"task={task!r}: the 3-D ids take no task (their joints and "
                             "tolerance are set in config)")
        super().__init__(config, render_mode=render_mode, version=version)
