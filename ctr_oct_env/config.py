"""Typed, validated configuration shared by every component.

Each component (robot, actuators, imager, tracker, env) defines one frozen pydantic model that
derives from :class:`StrictModel`. Unknown keys are rejected, values are validated on
construction, and any failure is re-raised as a :class:`ConfigError` whose message names the
offending field (``tubes.1.outer_diameter_m: ...``) and what is allowed.
"""

from __future__ import annotations

from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any, ClassVar, TypeVar

import yaml
from pydantic import BaseModel, ConfigDict, ValidationError

__all__ = ["ConfigError", "StrictModel", "load_yaml", "preset_names", "preset_text"]

PRESETS_PACKAGE = "ctr_oct_env.presets"  # the repository's configs/ folder, installed

M = TypeVar("M", bound="StrictModel")


class ConfigError(ValueError):
    """A configuration value or key is invalid; the message names the field(s)."""

    def __init__(self, message: str, problems: tuple[tuple[str, str], ...] = ()) -> None:
        super().__init__(message)
        self.problems = problems  # ((dotted field, what is wrong), ...)


def _join(outer: str, inner: str) -> str:
    if inner == "<root>":
        return outer or inner
    return f"{outer}.{inner}" if outer else inner


def _problems(err: ValidationError) -> list[tuple[str, str]]:
    """(dotted field, message) pairs, flattening errors raised by nested StrictModels."""
    out: list[tuple[str, str]] = []
    for e in err.errors():
        loc = ".".join(str(part) for part in e["loc"])
        inner = e.get("ctx", {}).get("error")
        if isinstance(inner, ConfigError) and inner.problems:
            out.extend((_join(loc, f), m) for f, m in inner.problems)
            continue
        got = e.get("input")
        got_txt = "" if isinstance(got, (Mapping, list, tuple)) else f" (got {got!r})"
        msg = e["msg"].removeprefix("Value error, ")
        out.append((loc or "<root>", f"{msg}{got_txt}"))
    return out


def _mapping(text: str, source: str) -> dict[str, Any]:
    data = yaml.safe_load(text) or {}
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: top level must be a mapping, got {type(data).__name__}")
    return data


def load_yaml(path: str | Path) -> dict[str, Any]:
    """Read a YAML mapping from ``path``; a missing file or a non-mapping is a ConfigError."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"config file not found: {p}")
    return _mapping(p.read_text(), str(p))


def preset_names(kind: str) -> list[str]:
    """Names of the shipped ``<kind>_<name>.yaml`` presets (package data), sorted."""
    files = resources.files(PRESETS_PACKAGE).iterdir()
    return sorted(
        f.name[len(kind) + 1 : -len(".yaml")]
        for f in files
        if f.name.startswith(f"{kind}_") and f.name.endswith(".yaml")
    )


def preset_text(relative: str) -> str:
    """The text of a shipped preset file, ``relative`` to the presets package."""
    node = resources.files(PRESETS_PACKAGE).joinpath(*relative.split("/"))
    if not node.is_file():
        raise ConfigError(f"no shipped preset {relative!r}")
    return node.read_text()


def _is_path(value: str | Path) -> bool:
    """A string with a folder separator or a YAML suffix names a file, anything else a preset."""
    text = str(value)
    has_folder = "/" in text or "\\" in text
    return isinstance(value, Path) or has_folder or text.endswith((".yaml", ".yml"))


class StrictModel(BaseModel):
    """Frozen pydantic model that forbids unknown keys and reports errors by field name."""

    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True)
    preset_kind: ClassVar[str | None] = None  # presets are ``<preset_kind>_<name>.yaml``

    def __init__(self, **data: Any) -> None:
        try:
            super().__init__(**data)
        except ValidationError as err:
            problems = tuple(_problems(err))
            text = "; ".join(f"{field}: {msg}" for field, msg in problems)
            raise ConfigError(f"invalid {type(self).__name__}: {text}", problems) from None

    @classmethod
    def from_yaml(cls: type[M], path: str | Path) -> M:
        """Build the config from a YAML file (keys as the field names)."""
        return cls(**load_yaml(path))

    @classmethod
    def from_preset(cls: type[M], name: str) -> M:
        """A shipped preset by name (``configs/<kind>_<name>.yaml``, installed as package data)."""
        return cls(**cls._preset_mapping(name))

    @classmethod
    def _preset_mapping(cls, name: str, kind: str | None = None) -> dict[str, Any]:
        """The mapping of the shipped preset ``<kind>_<name>.yaml`` (``kind``: the class's)."""
        kind = kind or cls.preset_kind
        names = preset_names(kind) if kind else []
        if name not in names:
            listed = ", ".join(names) if names else "none"
            raise ConfigError(
                f"{cls.__name__}: unknown preset {name!r} (presets: {listed}); "
                "or pass a path to a YAML file"
            )
        return _mapping(preset_text(f"{kind}_{name}.yaml"), f"preset {name!r}")

    @classmethod
    def mapping_of(cls, value: Mapping[str, Any] | str | Path | None,
                   kind: str | None = None) -> dict[str, Any]:
        """The overrides a config is built from: a mapping, a preset name (of ``kind``, default
        the class's presets), a YAML path, or None (no overrides).

        A string is a path if it has a ``/`` or ends in ``.yaml``/``.yml``, else a preset name.
        """
        if value is None:
            return {}
        if isinstance(value, (str, Path)):
            return load_yaml(value) if _is_path(value) else cls._preset_mapping(str(value), kind)
        if isinstance(value, Mapping):
            return dict(value)
        raise ConfigError(
            f"{cls.__name__}: expected a mapping, a preset name, a YAML path or a "
            f"{cls.__name__}, got {type(value).__name__}"
        )

    @classmethod
    def from_any(cls: type[M], value: M | Mapping[str, Any] | str | Path | None) -> M:
        """Accept an instance, or what :meth:`mapping_of` reads (a mapping of overrides, a preset
        name, a YAML path, or None)."""
        if isinstance(value, cls):
            return value
        return cls(**cls.mapping_of(value))

    def replace(self: M, **changes: Any) -> M:
        """A validated copy with ``changes`` applied (nested models may be given as dicts)."""
        data = self.model_dump()
        data.update(changes)
        return type(self)(**data)

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.model_dump(mode="json"), sort_keys=False)
