"""Build guards and the guard chain by name from the stack settings."""

from __future__ import annotations

from collections.abc import Callable

from g2nav_safe.config import StackSettings
from g2nav_safe.errors import G2NavError
from guards.base import Guard
from guards.cbf_qp import CbfQpGuard
from guards.chain import GuardChain
from guards.input_check import InputCheckGuard
from guards.reflex_zone import ReflexZoneGuard

__all__ = ["GuardNotAvailable", "GuardNotFound", "available_guards", "make_chain", "make_guard"]

_FACTORIES: dict[str, Callable[[StackSettings], Guard]] = {
    "input": lambda s: InputCheckGuard(s.reflex_zone),
    "reflex": lambda s: ReflexZoneGuard(s.reflex_zone, s.robot, s.costmap),
    "cbf": lambda s: CbfQpGuard(s.cbf, s.robot, s.costmap, s.reflex_zone, 1.0 / s.control_rate_hz),
}
# Known names that cannot be built yet, with what they are.
_NOT_YET: dict[str, str] = {}


class GuardNotFound(G2NavError, KeyError):
    """An unknown guard name was requested.

    Attributes:
        name: the requested name.
        available: the names that can be built.
    """

    def __init__(self, name: str, available: list[str], message: str | None = None) -> None:
        self.name = name
        self.available = available
        super().__init__(message or f"unknown guard {name!r}; available: {', '.join(available)}")

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


class GuardNotAvailable(GuardNotFound):
    """A known guard that is not implemented yet (none at the moment; ``"cbf"`` was one)."""

    def __init__(self, name: str, available: list[str]) -> None:
        super().__init__(name, available,
                         f"guard {name!r} ({_NOT_YET.get(name, name)}) is not available yet; "
                         f"available: {', '.join(available)}")


def available_guards() -> list[str]:
    """Names :func:`make_guard` can build."""
    return sorted(_FACTORIES)


def make_guard(name: str, settings: StackSettings) -> Guard:
    """Build the guard ``name`` (``"input"``, ``"reflex"``, ``"cbf"``) from the stack settings.

    Raises:
        GuardNotAvailable: ``name`` is known but not implemented yet.
        GuardNotFound: ``name`` is unknown.
    """
    if name in _FACTORIES:
        return _FACTORIES[name](settings)
    if name in _NOT_YET:
        raise GuardNotAvailable(name, available_guards())
    raise GuardNotFound(name, available_guards())


def make_chain(settings: StackSettings) -> GuardChain:
    """The guard chain of ``settings.guards.stages``, in that order."""
    return GuardChain([make_guard(name, settings) for name in settings.guards.stages])
