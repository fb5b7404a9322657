"""The social backend registry: which social-context backends exist, and building one by name.

This module owns the backend names (like the detector registry,
:mod:`g2nav_safe.perception.detectors.registry`). :func:`make_backend` builds the one registered
under a name as ``Cls(settings, camera=camera)``; ``"none"`` builds nothing (``None``: the stage
is off and every object keeps the default score). An unknown name raises
:class:`BackendNotFound` (a :class:`~g2nav_safe.errors.ConfigError` naming ``social.backend``,
listing the available names and naming the extra of each known one that is not installed); a
known one whose optional dependency is missing raises
:class:`~g2nav_safe.errors.MissingDependency` naming the pip extra (``vlm``).

============  ==========================================================  ==================
name          class                                                       extra (module)
============  ==========================================================  ==================
``embedded``  :class:`~g2nav_safe.social.backends.embedded.EmbeddedReasoner`  core (numpy)
``openai``    ``g2nav_safe.social.backends.openai_backend.OpenAIBackend``  vlm (openai)
``ollama``    ``g2nav_safe.social.backends.ollama.OllamaBackend``          vlm (pydantic)
``none``      no backend: the social stage is off                         core
============  ==========================================================  ==================
"""

from __future__ import annotations

from typing import Any

from g2nav_safe.config import StackSettings
from g2nav_safe.errors import ConfigError, LazyClass, not_installed_note
from g2nav_safe.social.types import SocialBackend

__all__ = ["NO_BACKEND", "BackendNotFound", "available_backends", "check_backend_name", "known_backends",
           "make_backend"]

_PKG = "g2nav_safe.social.backends"

#: the name that turns the social stage off (:func:`make_backend` returns ``None``)
NO_BACKEND = "none"

_REGISTRY: dict[str, LazyClass] = {
    "embedded": LazyClass(f"{_PKG}.embedded", "EmbeddedReasoner", "core", "numpy"),
    "openai": LazyClass(f"{_PKG}.openai_backend", "OpenAIBackend", "vlm", "openai"),
    # the native API goes over the standard library's HTTP; the reply schema needs pydantic
    "ollama": LazyClass(f"{_PKG}.ollama", "OllamaBackend", "vlm", "pydantic"),
}


class BackendNotFound(ConfigError, KeyError):
    """An unknown social backend name was requested.

    A :class:`~g2nav_safe.errors.ConfigError`: ``field`` names where the name came from
    (``social.backend`` by default, ``--social`` from the command line), ``value`` is the name.
    Message: ``"<field>: unknown social backend 'x'; available: embedded, openai, ollama, none
    [; not installed: name (pip install 'g2nav-safe[vlm]'), ...]"``.

    Attributes:
        name: the requested name.
        available: the names that can be built on this installation.
        unavailable: names known but not installed, mapped to the pip extra to install.
    """

    def __init__(self, name: Any, available: list[str] | tuple[str, ...], unavailable: dict[str, str] | None = None,
                 field: str = "social.backend") -> None:
        self.name = name
        self.available = tuple(available)
        self.unavailable = dict(unavailable or {})
        self.field = field
        self.value = name
        self.expected = "one of the social backends " + ", ".join(known_backends())
        msg = f"{field}: unknown social backend {name!r}; available: {', '.join(self.available) or 'none'}"
        Exception.__init__(self, msg + not_installed_note(self.unavailable))

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


def known_backends() -> tuple[str, ...]:
    """Every registered backend name, installed or not, and ``"none"``."""
    return (*_REGISTRY, NO_BACKEND)


def available_backends() -> tuple[str, ...]:
    """Names of the backends whose dependencies import on this installation, and ``"none"``."""
    return (*(n for n, b in _REGISTRY.items() if b.installed()), NO_BACKEND)


def _not_found(name: Any, field: str) -> BackendNotFound:
    avail = available_backends()
    missing = {n: b.extra for n, b in _REGISTRY.items() if n not in avail}
    return BackendNotFound(name, avail, missing, field)


def check_backend_name(name: Any, field: str = "social.backend") -> None:
    """Refuse a name that is not registered (a registered one whose extra is missing passes).

    Raises:
        BackendNotFound: naming ``field`` and listing the available names.
    """
    if not isinstance(name, str) or (name not in _REGISTRY and name != NO_BACKEND):
        raise _not_found(name, field)


def make_backend(name: str, settings: StackSettings | None = None, *, camera: Any = None,
                 field: str = "social.backend") -> SocialBackend | None:
    """Construct the social backend registered as ``name``.

    Args:
        name: a name of :func:`available_backends` (``"none"``: no backend).
        settings: the stack's settings (``None``: the defaults).
        camera: the camera model (:class:`~g2nav_safe.perception.camera_model.CameraModel`) the
            request's boxes are in, for the backends that check them against the geometry.
        field: where ``name`` came from, for the error message.

    Returns:
        The backend, or ``None`` for ``"none"``.

    Raises:
        BackendNotFound: unknown name (the message lists what is available).
        MissingDependency: known name whose optional dependency is missing (the extra is named).
    """
    check_backend_name(name, field)
    if name == NO_BACKEND:
        return None
    cls = _REGISTRY[name].load(f"social backend {name!r}")
    backend: SocialBackend = cls(StackSettings() if settings is None else settings, camera=camera)
    return backend
