"""Fixtures every test gets: stable-baselines3 logs under the test's own tmp_path."""

from __future__ import annotations

import pytest


@pytest.fixture(autouse=True)
def _sb3_logs_in_tmp_path(tmp_path, monkeypatch) -> None:
    """A ``learn()`` without a log folder writes where ``SB3_LOGDIR`` says, not to a new
    ``SB3-<date>`` folder in the system's temporary directory."""
    monkeypatch.setenv("SB3_LOGDIR", str(tmp_path / "sb3"))
