"""constraints.txt: exact pins that pip accepts, matching the versions of the published claims."""

from __future__ import annotations

import json
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "ctr_oct_env" / "models"
PIN = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s;+]+)$")


def _pins() -> dict[str, str]:
    pins = {}
    for line in (ROOT / "constraints.txt").read_text().splitlines():
        if not line.strip() or line.startswith("#"):
            continue
        match = PIN.match(line.strip())
        assert match, f"constraints.txt: not an exact public pin: {line!r}"
        pins[re.sub(r"[-_.]+", "-", match.group(1)).lower()] = match.group(2)
    return pins


def test_constraints_pin_what_the_shipped_claims_were_measured_with() -> None:
    pins = _pins()
    assert "ctr-oct-env" not in pins  # the project keeps its ranges; only its dependencies pinned
    for meta_file in sorted(MODELS.glob("*/meta.json")):
        versions = json.loads(meta_file.read_text())["versions"]
        for package in ("stable_baselines3", "torch", "gymnasium", "numpy"):
            name = package.replace("_", "-")
            public = versions[package].split("+")[0]  # torch 2.13.0+cpu satisfies torch==2.13.0
            assert pins.get(name) == public, f"{meta_file.parent.name}: {package} {public}"
