"""The volume ids' base: the one env base (:class:`~ctr_oct_env.envs.base.CTROCTEnv`) on the
one :class:`~ctr_oct_env.envs.config.EnvConfig` with a volume acquisition.

Subclasses (:mod:`ctr_oct_env.envs.coords3d`) say what the agent observes. The physics lives in
:class:`~ctr_oct_env.simulator.Simulator` with a volume acquisition, the rules in
:class:`~ctr_oct_env.tasks.PositioningTask` (axes ``"xyz"``).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any, ClassVar

from ctr_oct_env.config import ConfigError
from ctr_oct_env.envs.base import CTROCTEnv, action_scale  # noqa: F401 (action_scale re-exported)
from ctr_oct_env.envs.config import EnvConfig, _as_volume


class Env3DConfig(EnvConfig):
    """An :class:`EnvConfig` with a volume acquisition (the default C-scan when ``sim.volume`` is
    left out), for one version: use ``EnvConfig.of_family(value, volume=True)``, or an
    ``EnvConfig`` with ``sim.volume`` set."""

    preset_kind: ClassVar[str] = "env3d"  # presets: configs/env3d_<name>.yaml

    def __init__(self, **data: Any) -> None:
        try:
            data = _as_volume(data)
        except ValueError as err:
            raise ConfigError(f"invalid Env3DConfig: {err}") from None
        super().__init__(**data)


ConfigLike = EnvConfig | Mapping[str, Any] | str | Path | None


class CTROCT3DEnv(CTROCTEnv):
    """Base class of the volume ids (see :class:`~ctr_oct_env.envs.coords3d.Coords3DEnv`): the
    one env base on a volume's :class:`EnvConfig` (``task``: the protocol, ``"xyz"`` by
    default, or ``"x"``, ``"y"``, ``"z"``, ``"xy"``)."""

    volume_family: ClassVar[bool] = True
