"""The perception registry: which perception implementations exist, and building one by name.

This module owns the perception names. :func:`make_perception` builds the one registered
under a name; an unknown name raises :class:`PerceptionNotFound` (a
:class:`~g2nav_safe.errors.ConfigError` listing the available names), a known one whose
optional dependency is not installed raises :class:`~g2nav_safe.errors.MissingDependency`
naming the pip extra.
"""

from __future__ import annotations

import importlib
from typing import Any, NamedTuple

from g2nav_safe.config import StackSettings
from g2nav_safe.errors import ConfigError, MissingDependency, importable
from g2nav_safe.perception.base import Perception

__all__ = ["PerceptionNotFound", "available_perception", "make_perception"]


class _Backend(NamedTuple):
    module: str
    cls: str
    extra: str
    requires: str  # the third-party module whose absence makes it unavailable


_REGISTRY: dict[str, _Backend] = {
    "ground-truth": _Backend("g2nav_safe.perception.ground_truth", "GroundTruthPerception", "core", "numpy"),
}


class PerceptionNotFound(ConfigError, KeyError):
    """An unknown perception name was requested.

    A :class:`~g2nav_safe.errors.ConfigError`: ``field`` names where the name came from
    (``perception`` by default, ``--perception`` from the command line), ``value`` is the name.
    Message: ``"<field>: unknown perception 'x'; available: ground-truth"``.

    Attributes:
        name: the requested name.
        available: the names that can be built on this installation.
        unavailable: names known but not installed, mapped to the pip extra to install.
    """

    def __init__(self, name: str, available: list[str], unavailable: dict[str, str] | None = None,
                 field: str = "perception") -> None:
        self.name = name
        self.available = available
        self.unavailable = dict(unavailable or {})
        self.field = field
        self.value = name
        self.expected = "one of " + (", ".join(available) or "none")
        msg = f"{field}: unknown perception {name!r}; available: {', '.join(available) or 'none'}"
        if self.unavailable:
            msg += "; not installed: " + ", ".join(
                f"{k} (pip install 'g2nav-safe[{v}]')" for k, v in self.unavailable.items())
        Exception.__init__(self, msg)

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


def available_perception() -> list[str]:
    """Names of the perception implementations whose dependencies import on this installation."""
    return [n for n, b in _REGISTRY.items() if importable(b.requires)]


def make_perception(name: str, settings: StackSettings | None = None, *, field: str = "perception",
                    **options: Any) -> Perception:
    """Construct the perception registered as ``name``.

    Args:
        name: a name of :func:`available_perception`.
        settings: the stack's settings (e.g. the costmap's size for the traversable mask).
        field: where ``name`` came from, for the error message.
        **options: the implementation's own options (ground-truth: ``noise``, ``rng``).

    Raises:
        PerceptionNotFound: unknown name (the message lists what is available).
        MissingDependency: known name whose optional dependency is missing.
    """
    backend = _REGISTRY.get(name) if isinstance(name, str) else None
    if backend is None:
        avail = available_perception()
        missing = {n: b.extra for n, b in _REGISTRY.items() if n not in avail}
        raise PerceptionNotFound(name, avail, missing, field)
    if not importable(backend.requires):
        raise MissingDependency(f"perception {name!r}", backend.requires, backend.extra)
    module = importlib.import_module(backend.module)
    perception: Perception = getattr(module, backend.cls)(settings, **options)
    return perception
