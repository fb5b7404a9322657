"""Exception hierarchy of g2nav-safe.

Every error raised by the project derives from :class:`G2NavError` and carries
the offending data as attributes, so callers can react without parsing text.
"""

from __future__ import annotations

from typing import Any, NamedTuple


class G2NavError(Exception):
    """Base class of every error raised by g2nav-safe."""


class ConfigError(G2NavError, ValueError):
    """A setting has a value outside its allowed range.

    Attributes:
        field: dotted name of the setting, e.g. ``"reflex_zone.horizon_s"``.
        value: the value that was given.
        expected: human-readable description of what is allowed.
    """

    def __init__(self, field: str, value: Any, expected: str) -> None:
        self.field = field
        self.value = value
        self.expected = expected
        super().__init__(f"{field}: got {value!r}, expected {expected}")


class InputError(G2NavError, ValueError):
    """Data crossing a boundary (array, file, message) is malformed.

    Attributes:
        field: name of the offending input.
        expected: what was expected instead.
    """

    def __init__(self, field: str, expected: str, detail: str = "") -> None:
        self.field = field
        self.expected = expected
        self.detail = detail
        msg = f"{field}: expected {expected}"
        if detail:
            msg += f" ({detail})"
        super().__init__(msg)


class PlannerNotFound(G2NavError, KeyError):
    """An unknown planner name was requested.

    Attributes:
        name: the requested name.
        available: names that can be used on this installation.
        unavailable: names known but not importable, mapped to the pip extra to install.
    """

    def __init__(self, name: str, available: list[str], unavailable: dict[str, str]) -> None:
        self.name = name
        self.available = available
        self.unavailable = unavailable
        msg = f"unknown planner {name!r}; available: {', '.join(available) or 'none'}"
        super().__init__(msg + not_installed_note(unavailable))

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


def not_installed_note(missing: dict[str, str]) -> str:
    """``"; not installed: name (pip install 'g2nav-safe[extra]'), ..."`` for known names whose
    dependency is missing (``""`` when none is): the tail of every registry's unknown-name message."""
    if not missing:
        return ""
    return "; not installed: " + ", ".join(f"{k} (pip install 'g2nav-safe[{v}]')" for k, v in missing.items())


class LazyClass(NamedTuple):
    """A registry entry: a class imported only when it is built, and the dependency it needs.

    Attributes:
        module: the module that defines it.
        cls: its name there.
        extra: the pip extra that installs its dependency.
        requires: the third-party module whose absence makes it unavailable.
    """

    module: str
    cls: str
    extra: str
    requires: str

    def installed(self) -> bool:
        return importable(self.requires)

    def load(self, feature: str) -> Any:
        """The class; raises :class:`MissingDependency` (naming ``feature`` and the extra) if not installed."""
        if not self.installed():
            raise MissingDependency(feature, self.requires, self.extra)
        import importlib

        return getattr(importlib.import_module(self.module), self.cls)


def importable(module: str) -> bool:
    """Whether ``module`` imports on this installation (an optional dependency's test)."""
    import importlib

    try:
        importlib.import_module(module)
    except ImportError:
        return False
    return True


class MissingDependency(G2NavError, ImportError):
    """An optional dependency needed by the requested feature is not installed."""

    def __init__(self, feature: str, module: str, extra: str) -> None:
        self.feature = feature
        self.module = module
        self.extra = extra
        super().__init__(
            f"{feature} needs the Python module {module!r}: pip install 'g2nav-safe[{extra}]'"
        )


class AuditWriteError(G2NavError, OSError):
    """The audit log could not be written; the pipeline stops the robot."""


class AuditVerifyError(G2NavError):
    """An audit log failed verification.

    Attributes:
        line: 1-based number of the first bad line.
        why: what is wrong with it.
    """

    def __init__(self, line: int, why: str) -> None:
        self.line = line
        self.why = why
        super().__init__(f"line {line}: {why}")
