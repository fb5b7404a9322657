"""Stamped results passed between stages that run at their own rates.

A stage (planning now; perception and the social-context model later) produces
results stamped with the time of the data they were computed from. A result
may become available later than its stamp (a slow planner, a remote model):
``ready_s`` is when a consumer may see it. :class:`Latest` keeps the results
in flight and hands a consumer the newest one that has arrived; its age is
judged from ``stamp_s``, the time of the data, not from when it arrived.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Generic, TypeVar

from g2nav_safe.errors import InputError

__all__ = ["Latest", "Stamped"]

T = TypeVar("T")


@dataclass(frozen=True)
class Stamped(Generic[T]):
    """A stage's result.

    Attributes:
        value: the result.
        stamp_s: time of the data it was computed from [s].
        ready_s: time from which a consumer may use it [s] (``>= stamp_s``).
    """

    value: T
    stamp_s: float
    ready_s: float

    def __post_init__(self) -> None:
        for name in ("stamp_s", "ready_s"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                raise InputError(name, "a finite time [s]", repr(v))
        if self.ready_s < self.stamp_s:
            raise InputError("ready_s", f"a time >= stamp_s ({self.stamp_s})", repr(self.ready_s))

    def age_s(self, now_s: float) -> float:
        """How old the data behind the result is at ``now_s`` [s]."""
        return float(now_s) - self.stamp_s


class Latest(Generic[T]):
    """The newest arrived result of one stage, with the results still in flight.

    ``offer`` queues a result; ``newest(now)`` returns the result with the
    largest stamp among those with ``ready_s <= now`` (a result that arrives
    after a newer one was already seen is dropped: data never goes backwards).
    """

    def __init__(self) -> None:
        self._current: Stamped[T] | None = None
        self._pending: list[Stamped[T]] = []

    def offer(self, result: Stamped[T]) -> None:
        if not isinstance(result, Stamped):
            raise InputError("result", "a Stamped result", type(result).__name__)
        self._pending.append(result)

    def newest(self, now_s: float) -> Stamped[T] | None:
        """The newest result available at ``now_s`` (``None`` if none arrived yet)."""
        arrived = [r for r in self._pending if r.ready_s <= now_s]
        if arrived:
            self._pending = [r for r in self._pending if r.ready_s > now_s]
            best = max(arrived, key=lambda r: r.stamp_s)
            if self._current is None or best.stamp_s >= self._current.stamp_s:
                self._current = best
        return self._current

    @property
    def in_flight(self) -> int:
        """Results offered that have not arrived yet."""
        return len(self._pending)

    def clear(self) -> None:
        self._current = None
        self._pending.clear()
