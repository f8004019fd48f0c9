"""Behavioural fingerprints: the simulator still behaves as recorded, on any CPU."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from ctr_oct_env import fingerprint


def test_every_id_behaves_as_its_recorded_fingerprint() -> None:
    """A behaviour change fails here: bump the env version, add a CHANGELOG.md line, re-publish
    what it invalidates, then record the new fingerprints (``ctr-oct report --fingerprints
    --write``)."""
    assert fingerprint.fingerprints() == fingerprint.recorded()


def test_a_behaviour_change_changes_the_fingerprint_and_a_repeat_does_not() -> None:
    env_id = "CTROCT-Coords-v0"
    base = fingerprint.rollout(env_id)
    assert fingerprint.rollout(env_id) == base
    assert fingerprint.rollout(env_id, config={"sim": {"sample": "kiwi"}}) != base  # images
    assert fingerprint.rollout(env_id, config={"task": {"error_weight_per_um": 2e-3}}) != base


@pytest.mark.slow
def test_the_fingerprints_hold_with_other_numeric_kernels() -> None:
    """numpy, numba, OpenBLAS and oneDNN held to AVX2 code (as on a CPU without AVX-512)."""
    env = {**os.environ, "NUMBA_CPU_NAME": "haswell", "OPENBLAS_CORETYPE": "Haswell",
           "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",
           "ATEN_CPU_CAPABILITY": "avx2", "ONEDNN_MAX_CPU_ISA": "AVX2"}  # fmt: skip
    run = subprocess.run([sys.executable, "-m", "ctr_oct_env.cli", "report", "--fingerprints"],
                         env=env, capture_output=True, text=True, timeout=600)  # fmt: skip
    assert run.returncode == 0, run.stdout + run.stderr
