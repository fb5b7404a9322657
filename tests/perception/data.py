"""Where the tests find ``../shared/data`` (skipping with the reason when it is absent)."""

from __future__ import annotations

from pathlib import Path

import pytest

from g2nav_safe.errors import G2NavError


def shared_data_dir() -> Path:
    """The shared data folder (:func:`~g2nav_safe.sim.replay.default_data_dir`); skips the test without it."""
    from g2nav_safe.sim.replay import default_data_dir

    try:
        return default_data_dir()
    except G2NavError as exc:
        pytest.skip(f"shared data not found: {exc}")
