"""The named servo policies every report uses: one registry for Table II and the evaluation.

Each variant is a set of :class:`~ctr_oct_env.baselines.visual_servo.ServoConfig` overrides on
the paper's controller; the tolerance ξ and the protocol (task) always come from the env.

- ``servo`` is the paper's controller at the paper's 2-D gain λ = 0.1, and ``servo-broyden``,
  ``servo-adaptive``, ``servo-broyden-adaptive`` the field's usual improvements of it; these take
  their gain from the caller (Table II runs each at the row's λ).
- ``servo-tuned`` is the servo with every parameter (gain, adaptive-gain profile, probing
  amplitudes and series, Broyden on or off) chosen by ``ctr-oct sweep servo`` on tuning seeds
  (never the held-out ones) and frozen in the preset ``configs/servo_tuned.yaml``; its gain is
  part of it.

The volume's servos (:data:`VOLUME_SERVOS`, run by ``ctr-oct evaluate --env
CTROCT3D-Coords-v1``) are the same controller on a volume's device; their probing is set here
(:data:`VOLUME_PROBING`: half the action on every input, one
series, where the plane's probes the paper's joint moves). :func:`make_servo` builds either kind
for the env it is given and refuses a servo of the other kind:

- ``servo3d`` (λ = 0.3) and ``servo3d-fast`` (λ = 0.6), gains read off the Table-II-style rows
  of ``ctr-oct bench servo3d``;
- ``servo3d-tuned``: every parameter of the 3-D servo (gain, adaptive-gain profile, probing
  amplitude and series) chosen by ``ctr-oct sweep servo3d`` on 3-D tuning seeds and frozen in
  ``configs/servo3d_tuned.yaml``; it is compared with ``servo3d`` on validation seeds
  (``ctr-oct evaluate --env CTROCT3D-Coords-v1 --policies servo3d servo3d-tuned --split
  validation``), never on the test seeds.
"""

from __future__ import annotations

from typing import Any

import yaml

from ctr_oct_env.baselines.visual_servo import ServoConfig, VisualServoPolicy, env_attr
from ctr_oct_env.config import ConfigError, preset_text

PAPER_GAIN = 0.1  # the paper's λ for the 2-D protocol (Table II, Section V.C)
FROM_ENV = ("tolerance_um", "task")  # never frozen in a preset: the env's task decides them
TUNED_PRESET = "servo_tuned.yaml"
TUNED_3D_PRESET = "servo3d_tuned.yaml"
# The volume's probing: half the action on every input, one series (the inputs differ in units)
VOLUME_PROBING: dict[str, Any] = {"probe_action": 0.5, "probe_series": 1}


def servo_preset(relative: str, model: type[ServoConfig] = ServoConfig) -> dict[str, Any]:
    """The ``model`` (:class:`ServoConfig`) overrides of a shipped servo preset (validated; ξ and
    task not allowed)."""
    data = yaml.safe_load(preset_text(relative)) or {}
    if not isinstance(data, dict):
        raise ConfigError(f"preset {relative}: expected a mapping of ServoConfig fields")
    fixed = sorted(set(data) & set(FROM_ENV))
    if fixed:
        raise ConfigError(f"preset {relative}: {fixed} come from the env, not from a servo preset")
    model(**data)  # unknown keys and bad values fail here, naming the field
    return data


SERVOS: dict[str, dict[str, Any]] = {
    # the plane's (CTROCT-Coords ids)
    "servo": {},  # the paper's: probing-move Jacobian, Δq = −λ Ĵ⁻¹ e
    "servo-broyden": {"broyden": True},
    "servo-adaptive": {"adaptive_gain": True},
    "servo-broyden-adaptive": {"broyden": True, "adaptive_gain": True},
    "servo-tuned": servo_preset(TUNED_PRESET),
    # the volume's (CTROCT3D-Coords ids)
    "servo3d": {"gain": 0.3, **VOLUME_PROBING},  # the paper-like row of ctr-oct bench servo3d
    "servo3d-fast": {"gain": 0.6, **VOLUME_PROBING},  # its fewest-iterations row
    "servo3d-tuned": {**VOLUME_PROBING, **servo_preset(TUNED_3D_PRESET)},
}
VOLUME_SERVOS: frozenset[str] = frozenset({"servo3d", "servo3d-fast", "servo3d-tuned"})
PLANE_SERVOS: tuple[str, ...] = tuple(n for n in SERVOS if n not in VOLUME_SERVOS)
# The paper's controller and its variants at a caller's gain (Table II's rows): not the tuned one
GAIN_VARIANTS: tuple[str, ...] = tuple(n for n in PLANE_SERVOS if "gain" not in SERVOS[n])
SERVOS_3D: dict[str, dict[str, Any]] = {n: SERVOS[n] for n in SERVOS if n in VOLUME_SERVOS}
"""The volume's servos of :data:`SERVOS` (for one version: use ``SERVOS`` and
:data:`VOLUME_SERVOS`)."""


def servo_env(name: str) -> str:
    """The id whose observations the servo ``name`` reads (the latest version)."""
    return "CTROCT3D-Coords-v1" if name in VOLUME_SERVOS else "CTROCT-Coords-v1"


def make_servo(
    name: str, env: Any, gain: float | None = None, tolerance_um: float | None = None
) -> VisualServoPolicy:
    """The servo ``name`` for ``env`` (a single env or a VecEnv of a plane's or a volume's
    Coords id): its protocol and (unless given) its ξ come from the env.

    ``gain`` overrides the variant's own λ (the tuned servos' and the volume's) or the paper's
    λ = 0.1. A plane's servo on a volume id, or the other way round, is refused.
    """
    if name not in SERVOS:
        raise ValueError(f"unknown servo {name!r}; choose from {list(SERVOS)}")
    config = env_attr(env, "config")
    volume = config.volume
    if volume != (name in VOLUME_SERVOS):
        fits = sorted(VOLUME_SERVOS) if volume else list(PLANE_SERVOS)
        raise ValueError(
            f"servo {name!r} reads {servo_env(name)} observations, not a "
            f"{'volume' if volume else 'plane'} id's: choose from {fits}"
        )
    overrides = dict(SERVOS[name])
    own_gain = overrides.pop("gain", PAPER_GAIN)
    xi = config.task.tolerance_um if tolerance_um is None else tolerance_um
    gain = own_gain if gain is None else gain
    task = None if volume else config.task.task  # a volume's servo moves on all three features
    return VisualServoPolicy.from_env(env, gain=gain, tolerance_um=xi, task=task, **overrides)


def make_servo3d(name: str, env: Any) -> VisualServoPolicy:
    """:func:`make_servo` of a volume's servo (for one version: use ``make_servo``)."""
    if name not in VOLUME_SERVOS:
        raise ValueError(f"unknown 3-D servo {name!r}; choose from {sorted(VOLUME_SERVOS)}")
    return make_servo(name, env)
