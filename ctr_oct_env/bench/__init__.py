"""Benchmarks behind ``ctr-oct bench NAME``: they measure and print, they assert nothing.

Each submodule ``NAME`` exposes ``measure(quick: bool) -> dict[str, float]`` returning figures
named with their units (``compliant_warm_solves_per_s``, ``render_ms_median``) and
``describe(figures) -> str`` for the human-readable table, and may expose
``publish(figures) -> dict[str, str]``: Markdown fragments by result name, written to
``docs/results/`` by ``ctr-oct bench NAME --publish`` (see :mod:`ctr_oct_env.publish`), and
``versions() -> dict[str, int]``, the versions of the policy mechanisms its figures depend on
(they go in the fragments' provenance). A
module whose ``measure`` takes ``split`` (:data:`SPLIT_BENCHES`) runs on the seeds of a split
(``ctr-oct bench NAME --split validation``: a decision's confirmation); only the test split
publishes.

Benchmarks sit above the simulator, beside the command line: they may run the servo or agents,
and nothing in the simulator imports them.
"""

from __future__ import annotations

import importlib
import inspect
import json
import platform
from pathlib import Path
from types import ModuleType

from ctr_oct_env import publish as _publish

BENCHES = ("kinematics", "imaging", "realism", "tracking", "lost", "env", "bridge", "stages",
           "jointsets", "tracking3d", "env3d", "servo3d", "eval3d", "calibration", "layout",
           "tolerance")


def load(name: str) -> ModuleType:
    if name not in BENCHES:
        raise ValueError(f"unknown benchmark {name!r}; choose one of {', '.join(BENCHES)}")
    return importlib.import_module(f"ctr_oct_env.bench.{name}")


SPLIT_BENCHES = ("lost",)  # their measure takes split (ctr_oct_env.seeds.SPLITS)


def run(
    name: str,
    as_json: bool = False,
    quick: bool = False,
    publish: str | Path | None = None,
    split: str | None = None,
    version: int | None = None,
) -> str:
    """Run benchmark ``name`` and return its report (a JSON object when ``as_json``).

    With ``publish`` (a folder), also write the module's result fragments there. ``split``
    (tuning, validation, test; default: the module's own, test): the seeds of a module of
    :data:`SPLIT_BENCHES`; publishing takes the test split only. ``version``: the env version
    of a module whose ``measure`` takes one (default: its own).
    """
    module = load(name)
    if publish is not None and not hasattr(module, "publish"):
        raise ValueError(f"benchmark {name!r} publishes no result fragments")
    kwargs = {}
    if split is not None:
        if "split" not in inspect.signature(module.measure).parameters:
            raise ValueError(f"benchmark {name!r} takes no --split (those that do: "
                             f"{', '.join(SPLIT_BENCHES)})")  # fmt: skip
        if publish is not None and split != "test":
            raise ValueError(f"--split {split} does not publish: published figures are "
                             "measured on the test split")  # fmt: skip
        kwargs["split"] = split
    if version is not None:
        if "version" not in inspect.signature(module.measure).parameters:
            raise ValueError(f"benchmark {name!r} takes no --env-version")
        kwargs["version"] = version
    figures = module.measure(quick=quick, **kwargs)
    if publish is not None:
        flags = (" --quick" if quick else "")
        flags += f" --env-version {version}" if version is not None else ""
        command = f"ctr-oct bench {name}{flags} --publish"
        versions = module.versions() if hasattr(module, "versions") else None
        for result, body in module.publish(figures).items():
            _publish.write_result(result, body, command, folder=publish, versions=versions)
    if as_json:
        return json.dumps(figures, sort_keys=True)
    header = f"ctr-oct bench {name}  ({platform.processor() or platform.machine()}, "
    header += f"python {platform.python_version()})"
    return header + "\n" + module.describe(figures)
