"""Trajectory optimisers behind one interface, and Pure Pursuit.

``make_planner(name, settings)`` returns a planner by name. Backends are
registered with the module that implements them and the pip extra that
provides their dependency; a backend whose import fails is listed as
unavailable with the extra to install.

This registry owns the planner names: :class:`~g2nav_safe.config.PlannerSettings`
checks only that ``planner.name`` and ``planner.fallback`` are strings;
:func:`check_planner_names` (called by :func:`g2nav_safe.registries.validate_names`)
and :func:`make_planner` refuse an unknown name with :class:`UnknownPlanner`, naming
the field (``planner.name``, ``planner.fallback[1]``) and listing the available names.
"""

from __future__ import annotations

from g2nav_safe.config import PlannerSettings, RobotSettings, StackSettings
from g2nav_safe.errors import ConfigError, LazyClass, PlannerNotFound, not_installed_note
from planners.base import Planner, PlanResult

_REGISTRY: dict[str, LazyClass] = {
    "casadi": LazyClass("planners.casadi_nlp", "CasadiPlanner", "casadi", "casadi"),
    "gradient": LazyClass("planners.gradient", "GradientPlanner", "core", "numpy"),
    "straight": LazyClass("planners.straight", "StraightPlanner", "core", "numpy"),
}


def known_planners() -> list[str]:
    """Every registered planner name, installed or not."""
    return list(_REGISTRY)


def available_planners() -> list[str]:
    """Names of planners whose dependencies import on this installation."""
    return [n for n, b in _REGISTRY.items() if b.installed()]


class UnknownPlanner(PlannerNotFound, ConfigError):
    """An unknown planner name: a :class:`PlannerNotFound` that is also a :class:`ConfigError`.

    ``field`` names where the name came from (``planner.name``, ``planner.fallback[1]``,
    ``--planner``; ``planner`` when :func:`make_planner` is called with a name that is not
    in the settings). Message: ``"<field>: unknown planner 'x'; available: ...[; not
    installed: ...]"``.

    Attributes:
        name, available, unavailable: as :class:`PlannerNotFound`.
        field, value, expected: as :class:`ConfigError`.
    """

    def __init__(self, name: str, field: str) -> None:
        avail = available_planners()
        missing = {n: b.extra for n, b in _REGISTRY.items() if n not in avail}
        self.name, self.available, self.unavailable = name, avail, missing
        self.field, self.value = field, name
        self.expected = "one of the planners " + ", ".join(known_planners())
        msg = f"{field}: unknown planner {name!r}; available: {', '.join(avail) or 'none'}"
        Exception.__init__(self, msg + not_installed_note(missing))  # not the bases' __init__: each would build its own message


def check_planner_name(name: str, field: str = "planner.name") -> None:
    """Refuse a name that is not registered (a registered one whose extra is missing passes).

    Raises:
        UnknownPlanner: naming ``field`` and listing the available names.
    """
    if name not in _REGISTRY:
        raise UnknownPlanner(name, field)


def check_planner_names(settings: PlannerSettings) -> None:
    """Refuse an unknown ``planner.name`` or ``planner.fallback[i]``.

    Raises:
        UnknownPlanner: naming the field and listing the available names.
    """
    check_planner_name(settings.name, "planner.name")
    for i, name in enumerate(settings.fallback):
        check_planner_name(name, f"planner.fallback[{i}]")


def _field_of(name: str, psettings: PlannerSettings) -> str:
    if name == psettings.name:
        return "planner.name"
    if name in psettings.fallback:
        return f"planner.fallback[{psettings.fallback.index(name)}]"
    return "planner"


def make_planner(name: str, settings: StackSettings | tuple[PlannerSettings, RobotSettings]) -> Planner:
    """Construct the planner registered as ``name``.

    Raises:
        UnknownPlanner: unknown name (a :class:`PlannerNotFound`; the message names the
            setting it came from, when it is the settings' ``planner.name`` or one of
            ``planner.fallback``, and lists what is available).
        MissingDependency: known name whose optional dependency is missing.
    """
    if isinstance(settings, StackSettings):
        psettings, robot = settings.planner, settings.robot
    else:
        psettings, robot = settings
    backend = _REGISTRY.get(name)
    if backend is None:
        raise UnknownPlanner(name, _field_of(name, psettings))
    planner: Planner = backend.load(f"planner {name!r}")(psettings, robot)
    return planner


__all__ = ["PlanResult", "Planner", "UnknownPlanner", "available_planners", "check_planner_name",
           "check_planner_names", "known_planners", "make_planner"]
