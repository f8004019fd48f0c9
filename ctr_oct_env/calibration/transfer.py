"""The calibration scenario of the benchmark's ``transfer`` spec: a bench the simulator does not
know, and the simulator calibrated on that bench's log.

- ``calibration:bench``: the prior (the default env config) on the perturbed bench of ``ctr-oct
  bench calibration`` (:func:`~ctr_oct_env.calibration.perturbed_config`: every κ, both
  transmissions and every home offset changed beyond the env's randomization, a shifted and
  tilted probe, 3× the stages' play): where the agents are evaluated, as a real bench would be.
- ``calibration:calibrated``: the prior with the robot, probe and stages ``ctr-oct calibrate``
  fits to that bench's simulated log (:data:`LOG_ROWS` iterations, the first :data:`FIT_ROWS`
  fitted, the log of ``ctr-oct bench calibration``'s ``perturbed`` row): what an adopter trains on.

A benchmark spec names them as an agent's ``env_config`` (its training env) and as the spec's
``eval_config`` (:func:`resolve`). No gymnasium here: they are EnvConfig mappings.
"""

from __future__ import annotations

from functools import cache
from typing import Any

from ctr_oct_env.calibration.fit import fit_log
from ctr_oct_env.calibration.simulate import perturbed_config, simulate_log

__all__ = ["FIT_ROWS", "LOG_ROWS", "LOG_SEED", "PREFIX", "SCENARIOS", "check", "resolve",
           "scenario_config"]

PREFIX = "calibration:"
SCENARIOS = ("bench", "calibrated")
LOG_ROWS, FIT_ROWS, LOG_SEED = 400, 300, 1  # ctr-oct bench calibration's "perturbed" log


def check(config: Any) -> None:
    """Refuse a ``"calibration:<scenario>"`` reference to no scenario (without computing it)."""
    unknown = isinstance(config, str) and config.startswith(PREFIX) and (
        config.removeprefix(PREFIX) not in SCENARIOS)
    if unknown:
        raise ValueError(f"{config!r}: the calibration scenarios are "
                         f"{[PREFIX + n for n in SCENARIOS]}")  # fmt: skip


@cache
def scenario_config(name: str) -> dict[str, Any]:
    """The env config (a JSON-able mapping) of the scenario ``name`` (see the module doc)."""
    from ctr_oct_env.envs.config import EnvConfig

    check(PREFIX + name)
    prior = EnvConfig()
    truth = perturbed_config(prior.sim)
    if name == "bench":
        return prior.replace(sim=truth).model_dump(mode="json")
    fit = fit_log(simulate_log(truth, LOG_ROWS, seed=LOG_SEED), prior.sim, n_fit=FIT_ROWS)
    return prior.replace(sim=fit.sim_config).model_dump(mode="json")


def resolve(config: Any) -> Any:
    """``config`` with a ``"calibration:<scenario>"`` reference replaced by its env config
    mapping; anything else (None, a preset name, a path, a mapping) as it is."""
    if isinstance(config, str) and config.startswith(PREFIX):
        return scenario_config(config.removeprefix(PREFIX))
    return config
