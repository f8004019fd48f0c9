"""Calibration: fit the simulator's robot, probe pose and stages to a bench log.

``read_log`` / ``write_bench_log`` (:mod:`.log`) read and write the logs (docs/calibration.md),
``simulate_log`` and ``perturbed_config`` (:mod:`.simulate`) make test logs from a robot the fit
does not know, ``fit_log`` (:mod:`.fit`) fits and reports. No gymnasium here: the outputs are
EnvConfig YAML files that the env ids load.
"""

from ctr_oct_env.calibration.fit import CalibrationResult, Parameter, TipModel, fit_log, parameters
from ctr_oct_env.calibration.log import (
    FORMAT_NAME,
    FORMAT_VERSION,
    CalibrationLog,
    LogError,
    from_bridge_records,
    read_log,
    write_bench_log,
)
from ctr_oct_env.calibration.simulate import perturbed_config, simulate_log

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "CalibrationLog",
    "CalibrationResult",
    "LogError",
    "Parameter",
    "TipModel",
    "fit_log",
    "from_bridge_records",
    "parameters",
    "perturbed_config",
    "read_log",
    "simulate_log",
    "write_bench_log",
]
