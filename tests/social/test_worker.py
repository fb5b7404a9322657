"""The social stage beside the loop: SocialSchedule (simulated time) and SocialWorker (a thread)."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from g2nav_safe.config import StackSettings
from g2nav_safe.errors import InputError
from g2nav_safe.perception.types import PerceptionResult
from g2nav_safe.social.context import SocialState
from g2nav_safe.social.types import ObjectAssessment, SocialReply, SocialRequest
from g2nav_safe.social.worker import SocialSchedule, SocialWorker, assess_safely
from g2nav_safe.types import TrackedObject


def _request(stamp_s: float) -> SocialRequest:
    return SocialRequest(stamp_s=stamp_s, objects=(TrackedObject(1, np.array([3.0, 0.0]), np.zeros(2)),))


class ScoreBackend:
    """Replies score = the request's stamp (so a test can tell replies apart); sleeps ``sleep_s`` per call."""

    name = "score"

    def __init__(self, sleep_s: float = 0.0) -> None:
        self.sleep_s = sleep_s
        self.calls: list[float] = []

    def assess(self, request: SocialRequest) -> SocialReply:
        self.calls.append(request.stamp_s)
        if self.sleep_s:
            time.sleep(self.sleep_s)
        return SocialReply(request.stamp_s, self.name, {1: ObjectAssessment(1, score=min(request.stamp_s, 5.0))})


class RaisingBackend:
    name = "raising"

    def assess(self, request: SocialRequest) -> SocialReply:
        raise RuntimeError("model server exploded")


class WrongTypeBackend:
    name = "wrong"

    def assess(self, request: SocialRequest) -> dict:
        return {"objects": []}


# -- assess_safely ---------------------------------------------------------------------------------


def test_an_exception_in_the_backend_becomes_a_failed_reply() -> None:
    reply = assess_safely(RaisingBackend(), _request(2.0))
    assert not reply.ok and reply.request_stamp_s == 2.0 and reply.backend == "raising"
    assert "RuntimeError" in reply.error and "exploded" in reply.error


def test_a_return_that_is_not_a_reply_becomes_a_failed_reply() -> None:
    reply = assess_safely(WrongTypeBackend(), _request(2.0))  # type: ignore[arg-type]
    assert not reply.ok and "dict" in reply.error


# -- SocialSchedule --------------------------------------------------------------------------------


def test_latency_zero_gives_the_reply_in_the_same_cycle_at_the_rate() -> None:
    sched, backend = SocialSchedule(rate_hz=2.0, latency_s=0.0), ScoreBackend()
    got: list[tuple[float, float]] = []
    for k in range(21):  # 0 .. 2 s at 10 Hz
        t = round(k * 0.1, 10)
        if sched.due(t):
            sched.submit(t, _request(t), backend)
        got += [(t, r.request_stamp_s) for r in sched.arrived(t)]
    assert got == [(0.0, 0.0), (0.5, 0.5), (1.0, 1.0), (1.5, 1.5), (2.0, 2.0)]


def test_a_reply_arrives_after_the_latency_and_no_request_is_made_while_one_is_in_flight() -> None:
    sched, backend = SocialSchedule(rate_hz=2.0, latency_s=1.2), ScoreBackend()
    arrivals: list[tuple[float, float]] = []
    for k in range(41):  # 0 .. 4 s
        t = k * 0.1
        if sched.due(t):
            sched.submit(t, _request(t), backend)
        arrivals += [(round(t, 6), round(r.request_stamp_s, 6)) for r in sched.arrived(t)]
    # asked at 0, arrives 1.2; the next is asked when it arrives (the period has long passed)
    assert arrivals == [(1.2, 0.0), (2.4, 1.2), (3.6, 2.4)]
    assert [round(c, 6) for c in backend.calls] == [0.0, 1.2, 2.4, 3.6]


def test_the_schedule_is_deterministic() -> None:
    def run() -> list[float]:
        sched, backend, out = SocialSchedule(1.5, 0.35), ScoreBackend(), []
        for k in range(60):
            t = k * 0.05
            if sched.due(t):
                sched.submit(t, _request(t), backend)
            out += [r.request_stamp_s for r in sched.arrived(t)]
        return out

    first = run()
    assert first and first == run()


def test_the_schedule_turns_a_raising_backend_into_failed_replies() -> None:
    sched = SocialSchedule(1.0, 0.5)
    sched.submit(0.0, _request(0.0), RaisingBackend())
    assert sched.arrived(0.4) == []
    (reply,) = sched.arrived(0.5)
    assert not reply.ok


def test_the_schedule_refuses_bad_settings_naming_the_field() -> None:
    with pytest.raises(InputError, match="rate_hz"):
        SocialSchedule(0.0, 1.0)
    with pytest.raises(InputError, match="latency_s"):
        SocialSchedule(1.0, float("nan"))
    with pytest.raises(InputError, match="latency_s"):
        SocialSchedule(1.0, -0.1)
    with pytest.raises(InputError, match="request"):
        SocialSchedule(1.0, 0.0).submit(0.0, "scene", ScoreBackend())  # type: ignore[arg-type]


# -- SocialWorker ----------------------------------------------------------------------------------


def test_submit_and_poll_never_wait_for_a_slow_backend() -> None:
    worker = SocialWorker(ScoreBackend(sleep_s=1.0))
    try:
        t0 = time.perf_counter()
        assert worker.submit(_request(1.0))
        assert time.perf_counter() - t0 < 0.05
        t0 = time.perf_counter()
        assert worker.poll() == []
        assert time.perf_counter() - t0 < 0.05
        t0 = time.perf_counter()
        assert not worker.submit(_request(1.1))  # one in flight: dropped, counted
        assert time.perf_counter() - t0 < 0.05
        assert worker.dropped == 1 and worker.busy
        deadline = time.perf_counter() + 5.0
        replies: list[SocialReply] = []
        while not replies and time.perf_counter() < deadline:
            replies = worker.poll()
            time.sleep(0.02)
        assert [r.request_stamp_s for r in replies] == [1.0]
        assert not worker.busy and worker.submit(_request(2.0))  # free again
    finally:
        worker.close(0.0)


def test_an_exception_in_the_worker_is_a_failed_reply_not_a_dead_thread() -> None:
    with SocialWorker(RaisingBackend()) as worker:
        assert worker.submit(_request(1.0))
        replies = _wait_for(worker, 1)
        assert not replies[0].ok and "exploded" in replies[0].error
        assert worker.submit(_request(2.0))  # the thread still runs
        assert not _wait_for(worker, 1)[0].ok


def test_a_backend_raising_system_exit_does_not_end_the_worker() -> None:
    class Exiting(ScoreBackend):
        def assess(self, request: SocialRequest) -> SocialReply:
            if request.stamp_s < 1.5:
                raise SystemExit(3)
            return super().assess(request)

    with SocialWorker(Exiting()) as worker:
        assert worker.submit(_request(1.0))
        assert "SystemExit" in _wait_for(worker, 1)[0].error
        assert worker.submit(_request(2.0))
        assert _wait_for(worker, 1)[0].ok


def test_a_slow_reply_overtaken_by_a_newer_one_is_not_applied() -> None:
    """A slow model (asked about the snapshot at 1 s) answers after a fast one asked about 2 s."""
    state = SocialState(StackSettings())
    gate = threading.Event()

    class Gated(ScoreBackend):
        def assess(self, request: SocialRequest) -> SocialReply:
            gate.wait(5.0)
            return super().assess(request)

    slow, fast = SocialWorker(Gated()), SocialWorker(ScoreBackend())
    try:
        assert slow.submit(_request(1.0)) and fast.submit(_request(2.0))
        (newer,) = _wait_for(fast, 1)
        assert state.offer(newer, 2.5) == (True, "applied")
        gate.set()
        (older,) = _wait_for(slow, 1)
        assert state.offer(older, 2.6) == (False, "older than the applied reply")
        res = PerceptionResult.of_points(np.zeros((1, 3)), 2.6, _request(0.0).objects)
        assert state.apply(res, 2.6).objects[0].score == 2.0  # the newer reply's score, not 1.0
    finally:
        slow.close(0.0)
        fast.close(0.0)


def test_max_pending_queues_that_many_then_drops() -> None:
    gate = threading.Event()

    class Gated(ScoreBackend):
        def assess(self, request: SocialRequest) -> SocialReply:
            gate.wait(5.0)
            return super().assess(request)

    worker = SocialWorker(Gated(), max_pending=2)
    try:
        assert worker.submit(_request(1.0)) and worker.submit(_request(2.0))
        assert not worker.submit(_request(3.0)) and worker.dropped == 1
        gate.set()
        replies = _wait_for(worker, 2)
        assert [r.request_stamp_s for r in replies] == [1.0, 2.0] and worker.completed == 2
    finally:
        worker.close(0.0)


def test_a_closed_worker_drops_requests_and_its_thread_ends() -> None:
    worker = SocialWorker(ScoreBackend())
    assert worker.close(1.0)
    assert not worker.submit(_request(1.0)) and worker.dropped == 1


def test_a_stuck_backend_does_not_hold_close() -> None:
    worker = SocialWorker(ScoreBackend(sleep_s=2.0))
    worker.submit(_request(1.0))
    time.sleep(0.05)
    t0 = time.perf_counter()
    assert worker.close(0.1) is False  # still in the call: reported, not waited for
    assert time.perf_counter() - t0 < 0.5


def test_the_worker_refuses_bad_arguments() -> None:
    with pytest.raises(InputError, match="backend"):
        SocialWorker(object())  # type: ignore[arg-type]
    with pytest.raises(InputError, match="max_pending"):
        SocialWorker(ScoreBackend(), max_pending=0)
    with SocialWorker(ScoreBackend()) as worker, pytest.raises(InputError, match="request"):
        worker.submit({"stamp_s": 1.0})  # type: ignore[arg-type]


def _wait_for(worker: SocialWorker, n: int, timeout_s: float = 5.0) -> list[SocialReply]:
    out: list[SocialReply] = []
    deadline = time.perf_counter() + timeout_s
    while len(out) < n and time.perf_counter() < deadline:
        out += worker.poll()
        time.sleep(0.01)
    assert len(out) == n, f"expected {n} replies, got {len(out)}"
    return out


def test_the_embedded_reasoner_through_the_schedule_and_the_state() -> None:
    """The registry's embedded backend at 1 Hz with 1.5 s of modelled latency: its scores appear
    1.5 s after each snapshot, never earlier, and the same in two runs."""
    import dataclasses

    from g2nav_safe.social.backends.embedded import bench_embedded_case
    from g2nav_safe.social.registry import make_backend

    _, request0 = bench_embedded_case(8)

    def run() -> list[tuple[float, tuple]]:
        backend = make_backend("embedded", StackSettings(), camera=request0.camera)
        sched, state, seen = SocialSchedule(1.0, 1.5), SocialState(StackSettings()), []
        for k in range(40):
            t = 2.0 + k * 0.1
            if sched.due(t):
                sched.submit(t, dataclasses.replace(request0, stamp_s=t), backend)
            for reply in sched.arrived(t):
                assert state.offer(reply, t) == (True, "applied")
            res = state.apply(PerceptionResult.of_points(np.zeros((1, 3)), t, request0.objects), t)
            seen.append((round(t, 6), tuple(o.score for o in res.objects)))
        return seen

    seen = run()
    assert all(all(s is None for s in scores) for t, scores in seen if t < 3.5 - 1e-6)
    first = next(t for t, scores in seen if any(s is not None for s in scores))
    assert first == 3.5
    assert any(s is not None and s != 3.0 for _, scores in seen for s in scores)
    assert seen == run()
