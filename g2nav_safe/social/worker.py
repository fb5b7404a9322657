"""Running the social stage beside the control loop: the loop never waits for a backend.

Two ways, one contract (a request goes in, a :class:`~g2nav_safe.social.types.SocialReply`
comes out later, never an exception):

- :class:`SocialSchedule`, the simulator's: simulated time, deterministic. The backend is
  called synchronously when a request is due and its reply is held back until
  ``latency_s`` of simulated time has passed, as :class:`~g2nav_safe.sim.runner.PerceptionSchedule`
  does for perception; so an episode is the same for a seed whatever the machine's speed,
  and shows what a 1-2 s model delay does.
- :class:`SocialWorker`, the robot's: a daemon thread calls the backend; ``submit`` and
  ``poll`` never block (a request while one is in flight is dropped and counted).

Both turn an exception inside ``backend.assess`` (or a return that is not a reply) into
:meth:`SocialReply.failed <g2nav_safe.social.types.SocialReply.failed>` with the reason
(:func:`assess_safely`). Which reply is applied is :class:`~g2nav_safe.social.context.SocialState`'s
business, not theirs.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from typing import Any, Self

from g2nav_safe.errors import InputError
from g2nav_safe.social.types import SocialBackend, SocialReply, SocialRequest

logger = logging.getLogger(__name__)

__all__ = ["SocialSchedule", "SocialWorker", "assess_safely"]

#: slack for comparing simulated times [s] (cycle times are sums of periods)
_EPS_S = 1e-9


def _backend_name(backend: Any) -> str:
    return str(getattr(backend, "name", type(backend).__name__))


def assess_safely(backend: SocialBackend, request: SocialRequest) -> SocialReply:
    """``backend.assess(request)``; an exception or a non-reply becomes a failed reply (never raises).

    The failed reply's ``latency_s`` is the wall time the call took [s].
    """
    name = _backend_name(backend)
    t0 = time.perf_counter()
    try:
        reply = backend.assess(request)
    except Exception as exc:  # noqa: BLE001 - a backend bug must not reach the loop: a failed reply
        logger.warning("social backend %s raised: %s: %s", name, type(exc).__name__, exc)
        return SocialReply.failed(request, name, f"backend raised {type(exc).__name__}: {str(exc)[:200]}",
                                  latency_s=time.perf_counter() - t0)
    if not isinstance(reply, SocialReply):
        return SocialReply.failed(request, name, f"backend returned {type(reply).__name__}, not a SocialReply",
                                  latency_s=time.perf_counter() - t0)
    return reply


class SocialSchedule:
    """When the social stage runs in simulated time, and when its replies arrive.

    A request is due at ``rate_hz`` (the first one at once), and only when no earlier
    request is still in flight (its reply not yet due): with a latency longer than the
    period the effective rate is ``1 / latency_s``. :meth:`submit` calls the backend at
    once and holds its reply until ``now_s + latency_s``; :meth:`arrived` hands over the
    replies due by then, in submission order. With ``latency_s = 0`` the reply arrives in
    the cycle it was asked in. Per cycle::

        if schedule.due(t):
            schedule.submit(t, request, backend)
        for reply in schedule.arrived(t):
            state.offer(reply, t)

    Args:
        rate_hz: requests per second of simulated time [Hz], finite and > 0.
        latency_s: the modelled time a reply takes [s], finite and >= 0.

    Raises:
        InputError: a rate or latency out of range (the field is named).
    """

    def __init__(self, rate_hz: float, latency_s: float) -> None:
        if isinstance(rate_hz, bool) or not isinstance(rate_hz, (int, float)) or not (
                math.isfinite(rate_hz) and rate_hz > 0.0):
            raise InputError("rate_hz", "a finite rate > 0 [Hz]", repr(rate_hz))
        if isinstance(latency_s, bool) or not isinstance(latency_s, (int, float)) or not (
                math.isfinite(latency_s) and latency_s >= 0.0):
            raise InputError("latency_s", "a finite latency >= 0 [s]", repr(latency_s))
        self.period_s = 1.0 / float(rate_hz)
        self.latency_s = float(latency_s)
        self._next_s = -math.inf
        self._pending: deque[tuple[float, SocialReply]] = deque()
        #: requests submitted so far
        self.submitted = 0

    def in_flight(self, now_s: float) -> bool:
        """A submitted request's reply is not due yet at ``now_s``."""
        return any(t > now_s + _EPS_S for t, _ in self._pending)

    def due(self, now_s: float) -> bool:
        """Time for a new request: the period has passed and nothing is in flight."""
        return now_s >= self._next_s - _EPS_S and not self.in_flight(now_s)

    def submit(self, now_s: float, request: SocialRequest, backend: SocialBackend) -> None:
        """Ask ``backend`` now (synchronously); its reply arrives at ``now_s + latency_s``.

        Raises:
            InputError: ``now_s`` is not finite or ``request`` is not a :class:`SocialRequest`.
        """
        if isinstance(now_s, bool) or not isinstance(now_s, (int, float)) or not math.isfinite(now_s):
            raise InputError("now_s", "a finite time [s]", repr(now_s))
        if not isinstance(request, SocialRequest):
            raise InputError("request", "a SocialRequest", f"got {type(request).__name__}")
        reply = assess_safely(backend, request)
        self._pending.append((now_s + self.latency_s, reply))
        self.submitted += 1
        nxt = self._next_s + self.period_s
        self._next_s = nxt if nxt > now_s + _EPS_S else now_s + self.period_s  # no burst after a long wait

    def arrived(self, now_s: float) -> list[SocialReply]:
        """The replies due by ``now_s``, in submission order (each handed over once)."""
        out: list[SocialReply] = []
        while self._pending and self._pending[0][0] <= now_s + _EPS_S:
            out.append(self._pending.popleft()[1])
        return out

    def reset(self) -> None:
        """Forget the pending replies; the next request is due at once."""
        self._pending.clear()
        self._next_s = -math.inf


class SocialWorker:
    """The social backend on a daemon thread, for a real robot (the ROS node).

    :meth:`submit` hands a request to the thread and returns at once; while
    ``max_pending`` requests are queued or running a new one is dropped (``False``,
    counted in :attr:`dropped`): the loop never waits and never builds a backlog of stale
    snapshots. :meth:`poll` returns the finished replies without blocking. The backend's
    exceptions become failed replies (:func:`assess_safely`); nothing is raised in the caller.
    A backend stuck in a call (a stalled server without a timeout) holds only this thread,
    which is a daemon: it never keeps the process alive.

    Args:
        backend: the social backend (its ``assess`` may block).
        max_pending: requests allowed in flight at once (>= 1).

    Attributes:
        submitted: requests accepted.
        dropped: requests refused because ``max_pending`` were in flight (or the worker was closed).
        completed: replies produced (failed ones included).
    """

    def __init__(self, backend: SocialBackend, *, max_pending: int = 1) -> None:
        if not callable(getattr(backend, "assess", None)):
            raise InputError("backend", "a SocialBackend (with assess(request))", f"got {type(backend).__name__}")
        if isinstance(max_pending, bool) or not isinstance(max_pending, int) or max_pending < 1:
            raise InputError("max_pending", "an integer >= 1", repr(max_pending))
        self.backend = backend
        self.max_pending = max_pending
        self.submitted = 0
        self.dropped = 0
        self.completed = 0
        self._lock = threading.Lock()
        self._wake = threading.Condition(self._lock)
        self._queue: deque[SocialRequest] = deque()
        self._done: deque[SocialReply] = deque()
        self._in_flight = 0
        self._closed = False
        self._thread = threading.Thread(target=self._run, name=f"social-{_backend_name(backend)}", daemon=True)
        self._thread.start()

    @property
    def busy(self) -> bool:
        """A request is queued or running."""
        with self._lock:
            return self._in_flight > 0

    def submit(self, request: SocialRequest) -> bool:
        """Queue ``request`` without blocking; ``False`` (dropped, counted) when the worker is full or closed.

        Raises:
            InputError: ``request`` is not a :class:`SocialRequest`.
        """
        if not isinstance(request, SocialRequest):
            raise InputError("request", "a SocialRequest", f"got {type(request).__name__}")
        with self._lock:
            if self._closed or self._in_flight >= self.max_pending:
                self.dropped += 1
                return False
            self._in_flight += 1
            self.submitted += 1
            self._queue.append(request)
            self._wake.notify()
        return True

    def poll(self) -> list[SocialReply]:
        """The replies finished since the last poll, in the order they finished (never blocks)."""
        with self._lock:
            out = list(self._done)
            self._done.clear()
        return out

    def _run(self) -> None:
        while True:
            with self._lock:
                while not self._queue and not self._closed:
                    self._wake.wait()
                if self._closed and not self._queue:
                    return
                request = self._queue.popleft()
            try:
                reply = assess_safely(self.backend, request)
            except BaseException as exc:  # noqa: BLE001 - SystemExit & co. in a backend: the thread lives on
                reply = SocialReply.failed(request, _backend_name(self.backend),
                                           f"backend raised {type(exc).__name__}: {str(exc)[:200]}")
            with self._lock:
                self._done.append(reply)
                self._in_flight -= 1
                self.completed += 1

    def close(self, timeout_s: float = 1.0) -> bool:
        """Stop taking requests and wait up to ``timeout_s`` [s] for the thread to finish.

        Queued requests not yet started are dropped. Returns ``True`` when the thread has
        ended (``False``: the backend is still in a call; the daemon thread ends with it).
        """
        with self._lock:
            self._closed = True
            self._in_flight -= len(self._queue)
            self.dropped += len(self._queue)
            self._queue.clear()
            self._wake.notify_all()
        self._thread.join(max(float(timeout_s), 0.0))
        return not self._thread.is_alive()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
