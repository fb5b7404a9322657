"""The guard registry: which guard stages exist, the order rule, and building the chain.

This module owns the guard names. The settings (:class:`~g2nav_safe.config.GuardSettings`)
check only that ``guards.stages`` is a list of distinct strings; whether each name
exists, and whether the stages are in an allowed order, is decided here:

- an unknown name raises :class:`GuardNotFound` (a :class:`~g2nav_safe.errors.ConfigError`
  naming the field, e.g. ``guards.stages[1]``, and listing the available names);
- ``"cbf"`` must be the last stage (:data:`LAST_ONLY`), else :class:`StageOrderError`:
  the chain sends exactly the command it lets through, and the CBF-QP filter's barrier
  rows hold only for the command that comes out of it; a later stage could change it;
- ``"input"`` (:data:`FIRST`) always runs first: :func:`make_chain` inserts it when it is
  left out (``stages: []`` is the input check alone), and it is refused anywhere but first;
- a stage named twice is refused (a ConfigError naming ``guards.stages[i]``).

:func:`guard_stages` turns a ``--guards`` value (``"reflex+cbf"``, ``"reflex,cbf"``,
``"none"``) into stages in an allowed order.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from g2nav_safe.config import StackSettings
from g2nav_safe.errors import ConfigError
from guards.base import Guard
from guards.cbf import CbfQpGuard
from guards.chain import GuardChain
from guards.input_check import InputCheckGuard
from guards.reflex_zone import ReflexZoneGuard

__all__ = ["FIRST", "LAST_ONLY", "GuardNotAvailable", "GuardNotFound", "StageOrderError", "available_guards",
           "check_stages", "guard_stages", "make_chain", "make_guard"]

_FACTORIES: dict[str, Callable[[StackSettings], Guard]] = {
    "input": lambda s: InputCheckGuard(s.input_check),
    "reflex": lambda s: ReflexZoneGuard(s.reflex_zone, s.robot, s.costmap, s.input_check),
    "cbf": lambda s: CbfQpGuard(s.cbf, s.robot, s.costmap, s.reflex_zone, 1.0 / s.control_rate_hz,
                                s.input_check),
    "blind_zone": lambda s: _blind_zone_guard(s),
}


def _blind_zone_guard(s: StackSettings) -> Guard:
    """The blind-zone stage; refused without the obstacle memory it reads (it would only ever STOP)."""
    from guards.blind_zone import BlindZoneGuard, check_memory_enabled

    check_memory_enabled(s, building=True)
    return BlindZoneGuard(s.blind_zone, s.robot, s.reflex_zone, s.costmap, s.sensor, s.input_check,
                          1.0 / s.control_rate_hz)
# Known names that cannot be built yet, with what they are.
_NOT_YET: dict[str, str] = {}

#: the stage that always runs first (:func:`make_chain` inserts it when it is left out)
FIRST = "input"

#: stages that must come last in the chain, with why
LAST_ONLY: dict[str, str] = {
    "cbf": "the chain sends exactly the command it lets through, and the CBF-QP filter's barrier rows "
           "must hold for that sent command: a stage after it could change the command",
}


class GuardNotFound(ConfigError, KeyError):
    """An unknown guard name was requested.

    A :class:`~g2nav_safe.errors.ConfigError`: ``field`` names where the name came from
    (``guards.stages[1]``, ``--guards``; ``guard`` when :func:`make_guard` is called
    directly), ``value`` is the name. Message: ``"<field>: unknown guard 'x'; available:
    cbf, input, reflex"`` (no field prefix for a direct :func:`make_guard` call).

    Attributes:
        name: the requested name.
        available: the names that can be built.
        field: where the name came from.
    """

    def __init__(self, name: str, available: list[str], message: str | None = None,
                 field: str | None = None) -> None:
        self.name = name
        self.available = available
        self.field = field or "guard"
        self.value = name
        self.expected = "one of the guards " + ", ".join(available)
        text = message or f"unknown guard {name!r}; available: {', '.join(available)}"
        Exception.__init__(self, f"{field}: {text}" if field else text)

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


class GuardNotAvailable(GuardNotFound):
    """A known guard that is not implemented yet (none at the moment; ``"cbf"`` was one)."""

    def __init__(self, name: str, available: list[str], field: str | None = None) -> None:
        super().__init__(name, available,
                         f"guard {name!r} ({_NOT_YET.get(name, name)}) is not available yet; "
                         f"available: {', '.join(available)}", field)


class StageOrderError(ConfigError):
    """The stages are in an order the chain cannot run (a :data:`LAST_ONLY` stage is not last).

    Attributes (besides ``field``, ``value``, ``expected``):
        stage: the stage that is out of place.
    """

    def __init__(self, field: str, stages: Sequence[str], stage: str) -> None:
        self.stage = stage
        super().__init__(field, list(stages), f"{stage!r} as the last stage ({LAST_ONLY[stage]})")


def available_guards() -> list[str]:
    """Names :func:`make_guard` can build."""
    return sorted(_FACTORIES)


def _lookup(name: str, field: str | None) -> Callable[[StackSettings], Guard]:
    if name in _FACTORIES:
        return _FACTORIES[name]
    if name in _NOT_YET:
        raise GuardNotAvailable(name, available_guards(), field)
    raise GuardNotFound(name, available_guards(), field=field)


def check_stages(stages: Sequence[str], field: str = "guards.stages") -> None:
    """Refuse stages the chain cannot run: an unknown name, or a :data:`LAST_ONLY` stage not last.

    Raises:
        GuardNotFound: naming ``field[i]`` and listing the available names
            (:class:`GuardNotAvailable` for a known name that is not built yet).
        StageOrderError: naming ``field`` and why the stage must be last.
    """
    seen: dict[str, int] = {}
    for i, name in enumerate(stages):
        _lookup(name, f"{field}[{i}]")
        if name in seen:
            raise ConfigError(f"{field}[{i}]", name, f"no duplicate stages ({name!r} is already {field}[{seen[name]}])")
        seen[name] = i
    for i, name in enumerate(stages):
        if name in LAST_ONLY and i != len(stages) - 1:
            raise StageOrderError(field, stages, name)
        if name == FIRST and i != 0:
            raise ConfigError(f"{field}[{i}]", name, f"{FIRST!r} only as the first stage (or left out: the input "
                                                    "check always runs first, whatever the configuration)")


def make_guard(name: str, settings: StackSettings) -> Guard:
    """Build the guard ``name`` (``"input"``, ``"reflex"``, ``"cbf"``) from the stack settings.

    Raises:
        GuardNotAvailable: ``name`` is known but not implemented yet.
        GuardNotFound: ``name`` is unknown.
    """
    return _lookup(name, None)(settings)


def make_chain(settings: StackSettings) -> GuardChain:
    """The guard chain of ``settings.guards.stages``, in that order, with the input check first.

    The input check (:data:`FIRST`) is not optional: when ``guards.stages`` leaves it out
    (``stages: []`` included) it is inserted in front, so no configuration lets a NaN or a
    malformed input reach the other stages unchecked.

    Raises:
        GuardNotFound: a stage name is unknown (the field, e.g. ``guards.stages[1]``, and the
            available names are in the message).
        StageOrderError: ``"cbf"`` is not the last stage.
        ConfigError: a stage is named twice, or ``"input"`` is not the first stage.
    """
    stages = settings.guards.stages
    check_stages(stages)
    if FIRST not in stages:
        stages = (FIRST, *stages)
    return GuardChain([make_guard(name, settings) for name in stages])


def guard_stages(spec: str, option: str = "--guards") -> tuple[str, ...]:
    """A guard spec -> guard stages: ``"reflex+cbf"`` (or ``"reflex,cbf"``), ``"cbf"``, ``"none"``.

    The input-validity stage always runs first; the other names run in the order given,
    except that a :data:`LAST_ONLY` stage (``cbf``) is moved to the end. ``"none"`` is the
    input stage alone. ``"reflex"`` brings the ``blind_zone`` stage with it, right after it
    (the reflex zone cannot see low obstacles in the LiDAR's blind zone; name
    ``guards.stages`` in the settings to run the reflex zone without it).

    Raises:
        ConfigError: naming ``option``: an empty spec, ``none`` with other names.
        GuardNotFound: naming ``option``: an unknown name (the message lists the available ones).
    """
    expected = "guard names joined by + or , (e.g. reflex+cbf, reflex, cbf) or none"
    names = [n.strip() for n in spec.replace("+", ",").split(",")]
    if not spec.strip() or any(not n for n in names):
        raise ConfigError(option, spec, expected)
    if names == ["none"]:
        return ("input",)
    if "none" in names:
        raise ConfigError(option, spec, f"{expected}; none stands alone")
    for n in names:
        _lookup(n, option)
    ordered = [n for n in dict.fromkeys(["input", *names])]
    if "reflex" in ordered and "blind_zone" not in ordered:
        # the reflex zone cannot see low obstacles in the LiDAR's blind zone: the preset brings its stage
        ordered.insert(ordered.index("reflex") + 1, "blind_zone")
    ordered = [n for n in ordered if n not in LAST_ONLY] + [n for n in ordered if n in LAST_ONLY]
    return tuple(ordered)
