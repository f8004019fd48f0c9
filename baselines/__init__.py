"""Baseline policies to compare agents with: the paper's model-less OCT visual servo."""

from ctr_oct_env.baselines.servos import PAPER_GAIN, SERVOS, make_servo
from ctr_oct_env.baselines.visual_servo import (
    Device,
    DeviceConstants,
    ServoConfig,
    VisualServoPolicy,
)

__all__ = [
    "PAPER_GAIN",
    "SERVOS",
    "Device",
    "DeviceConstants",
    "ServoConfig",
    "VisualServoPolicy",
    "make_servo",
]
