"""Stress scenarios: liveness (see the package docstring)."""

from __future__ import annotations

from typing import Any

#: name -> (one-line description, builder)
SCENARIOS: dict[str, tuple[str, Any]] = {}
