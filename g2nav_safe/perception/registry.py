"""The perception registry: which perception implementations exist, and building one by name.

This module owns the perception names. :func:`make_perception` builds the one registered
under a name; an unknown name raises :class:`PerceptionNotFound` (a
:class:`~g2nav_safe.errors.ConfigError` listing the available names), a known one whose
optional dependency is not installed raises :class:`~g2nav_safe.errors.MissingDependency`
naming the pip extra.
"""

from __future__ import annotations

from typing import Any

from g2nav_safe.config import StackSettings
from g2nav_safe.errors import ConfigError, LazyClass, not_installed_note
from g2nav_safe.perception.base import Perception

__all__ = ["PerceptionNotFound", "available_perception", "make_perception"]


_REGISTRY: dict[str, LazyClass] = {
    "ground-truth": LazyClass("g2nav_safe.perception.ground_truth", "GroundTruthPerception", "core", "numpy"),
    "stack": LazyClass("g2nav_safe.perception.stack", "StackPerception", "perception", "open3d"),
}


class PerceptionNotFound(ConfigError, KeyError):
    """An unknown perception name was requested.

    A :class:`~g2nav_safe.errors.ConfigError`: ``field`` names where the name came from
    (``perception`` by default, ``--perception`` from the command line), ``value`` is the name.
    Message: ``"<field>: unknown perception 'x'; available: ground-truth, stack"``.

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
        Exception.__init__(self, msg + not_installed_note(self.unavailable))

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


def available_perception() -> list[str]:
    """Names of the perception implementations whose dependencies import on this installation."""
    return [n for n, b in _REGISTRY.items() if b.installed()]


def make_perception(name: str, settings: StackSettings | None = None, *, field: str = "perception",
                    **options: Any) -> Perception:
    """Construct the perception registered as ``name``.

    Args:
        name: a name of :func:`available_perception`.
        settings: the stack's settings (e.g. the costmap's size for the traversable mask).
        field: where ``name`` came from, for the error message.
        **options: the implementation's own options (ground-truth: ``noise``, ``rng``; stack:
            ``detector``, ``camera``, ``rng`` (ignored)).

    Raises:
        PerceptionNotFound: unknown name (the message lists what is available).
        MissingDependency: known name whose optional dependency is missing.
    """
    backend = _REGISTRY.get(name) if isinstance(name, str) else None
    if backend is None:
        avail = available_perception()
        missing = {n: b.extra for n, b in _REGISTRY.items() if n not in avail}
        raise PerceptionNotFound(name, avail, missing, field)
    perception: Perception = backend.load(f"perception {name!r}")(settings, **options)
    return perception
