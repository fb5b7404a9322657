"""Trajectory optimisers behind one interface, and Pure Pursuit.

``make_planner(name, settings)`` returns a planner by name. Backends are
registered with the module that implements them and the pip extra that
provides their dependency; a backend whose import fails is listed as
unavailable with the extra to install.
"""

from __future__ import annotations

import importlib
from typing import NamedTuple

from g2nav_safe.config import PlannerSettings, RobotSettings, StackSettings
from g2nav_safe.errors import MissingDependency, PlannerNotFound
from planners.base import Planner, PlanResult


class _Backend(NamedTuple):
    module: str
    cls: str
    extra: str
    requires: str  # the third-party module whose absence makes it unavailable


_REGISTRY: dict[str, _Backend] = {
    "casadi": _Backend("planners.casadi_nlp", "CasadiPlanner", "casadi", "casadi"),
    "gradient": _Backend("planners.gradient", "GradientPlanner", "core", "numpy"),
    "straight": _Backend("planners.straight", "StraightPlanner", "core", "numpy"),
}


def _importable(module: str) -> bool:
    try:
        importlib.import_module(module)
    except ImportError:
        return False
    return True


def available_planners() -> list[str]:
    """Names of planners whose dependencies import on this installation."""
    return [n for n, b in _REGISTRY.items() if _importable(b.requires)]


def make_planner(name: str, settings: StackSettings | tuple[PlannerSettings, RobotSettings]) -> Planner:
    """Construct the planner registered as ``name``.

    Raises:
        PlannerNotFound: unknown name (the message lists what is available).
        MissingDependency: known name whose optional dependency is missing.
    """
    if isinstance(settings, StackSettings):
        psettings, robot = settings.planner, settings.robot
    else:
        psettings, robot = settings
    backend = _REGISTRY.get(name)
    if backend is None:
        avail = available_planners()
        missing = {n: b.extra for n, b in _REGISTRY.items() if n not in avail}
        raise PlannerNotFound(name, avail, missing)
    if not _importable(backend.requires):
        raise MissingDependency(f"planner {name!r}", backend.requires, backend.extra)
    module = importlib.import_module(backend.module)
    planner: Planner = getattr(module, backend.cls)(psettings, robot)
    return planner


__all__ = ["PlanResult", "Planner", "available_planners", "make_planner"]
