"""Configs: shipped presets by name (package data) or by path, and errors that name the value."""

from __future__ import annotations

import gymnasium as gym
import pytest

import ctr_oct_env  # noqa: F401
from ctr_oct_env.actuators import ActuatorConfig
from ctr_oct_env.config import ConfigError, preset_names, preset_text
from ctr_oct_env.envs import EnvConfig, default_config
from ctr_oct_env.kinematics import RobotConfig
from ctr_oct_env.oct import ImagingConfig
from ctr_oct_env.tracking import TrackerConfig


def test_presets_load_by_name_and_by_path(tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)  # preset names resolve from the installed package, not the cwd
    assert EnvConfig.from_any("default") == default_config()
    assert EnvConfig.from_any("randomized").randomization.enabled
    assert EnvConfig.from_any("rigid").sim.kinematics == "rigid"
    assert preset_names("env") == ["default", "randomized", "rigid"]
    file = tmp_path / "mine.yaml"
    file.write_text(preset_text("env_rigid.yaml"))
    assert EnvConfig.from_any(str(file)) == EnvConfig.from_any("rigid")
    env = gym.make("CTROCT-Coords-v0", config="randomized")
    assert env.unwrapped.config.randomization.enabled


def test_every_component_preset_equals_its_defaults() -> None:
    assert RobotConfig.from_any("baran2017") == RobotConfig()
    assert ActuatorConfig.from_any("owis") == ActuatorConfig()
    assert ImagingConfig.from_any("telesto2") == ImagingConfig()
    assert TrackerConfig.from_any("ncc") == TrackerConfig()


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ("randomised", "unknown preset 'randomised' (presets: default, randomized, rigid)"),
        ("nowhere/env.yaml", "config file not found: nowhere/env.yaml"),
        (3, "expected a mapping, a preset name, a YAML path or a EnvConfig, got int"),
    ],
)
def test_a_bad_config_reference_names_what_is_allowed(value, message) -> None:
    with pytest.raises(ConfigError) as info:
        EnvConfig.from_any(value)
    assert message in str(info.value)


@pytest.mark.parametrize(
    ("env_id", "config", "field"),
    [
        ("CTROCT-Coords-v0", {"sim": {"sample": "banana"}}, "sim.sample"),
        ("CTROCT-Image-v0", {"randomization": {"samples": ["kiwi", "banana"]}},
         "randomization.samples"),
        ("CTROCT3D-Coords-v0", {"sim": {"sample": "banana"}}, "sim.sample"),
        ("CTROCT3D-Coords-v0", {"sim": {"sim": {"sample": "banana"}}}, "sim.sample"),  # old
    ],
)  # fmt: skip
def test_a_bad_sample_name_fails_at_construction(env_id, config, field) -> None:
    """Not at the first reset: gym.make names the field, the value and the presets."""
    with pytest.raises(ConfigError) as info:
        gym.make(env_id, config=config)
    assert f"{field}: unknown sample preset 'banana'; choose one of cucumber, kiwi, grape" in str(
        info.value
    )
