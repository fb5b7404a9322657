"""Issue 12's faults against the loopback model server, for both server backends (``openai``, ``ollama``).

The documented behaviour: a fault never raises out of ``assess``; a call that yields nothing usable is a
failed reply (``error`` set, a one-line reason, no assessment: every object keeps the score it had, the
default 3 for a new one) and its reason is logged once; a partly usable reply keeps what is usable and
lists the rest in ``rejected``. Each test waits well under 2 s.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import time
from typing import Any

import numpy as np
import pytest

from g2nav_safe.social.backends.ollama import OllamaBackend
from g2nav_safe.social.backends.openai_backend import OpenAIBackend
from g2nav_safe.social.types import SocialReply
from tests.social.fake_server import FakeModelServer, Scripted, closed_port, people_request, server_settings

pytest.importorskip("openai")

BACKENDS = {"openai": OpenAIBackend, "ollama": OllamaBackend}


def base_url(kind: str, srv: FakeModelServer) -> str:
    return srv.openai_url if kind == "openai" else srv.url


def ask(kind: str, script: list[Scripted], **server: Any) -> tuple[SocialReply, FakeModelServer, float]:
    """One ``assess`` of the two-person request against a server running ``script``; (reply, server, wall s)."""
    with FakeModelServer(script) as srv:
        backend = BACKENDS[kind](server_settings(base_url(kind, srv), **server))
        t0 = time.perf_counter()
        reply = backend.assess(people_request(ids=(3, 7)))
        return reply, srv, time.perf_counter() - t0


def assert_nothing_applied(reply: SocialReply) -> None:
    assert not reply.ok and reply.error and "\n" not in reply.error
    assert reply.assessments == {} and reply.traversable_labels == () and reply.non_traversable_labels == ()


@pytest.fixture(params=sorted(BACKENDS))
def kind(request: pytest.FixtureRequest) -> str:
    return str(request.param)


def test_garbage_bytes_fail_the_call(kind: str, caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.WARNING)
    reply, _, _ = ask(kind, [Scripted(garbage=b"\x00\xff\xfe<html>oops\r\n\x1b[2J")])
    assert_nothing_applied(reply)
    assert "not" in reply.error  # "not a chat completion" / "not JSON"
    assert not any(c in reply.error for c in "\x00\x1b\r")
    assert reply.error in caplog.text  # the reason is logged


@pytest.mark.parametrize("text", ['{"objects": [{"id": 3, "score": 4', "{objects: [id 3 score four]}", ""])
def test_invalid_json_reply_fails(kind: str, text: str) -> None:
    reply, _, _ = ask(kind, [Scripted(text=text)])
    assert_nothing_applied(reply)


@pytest.mark.parametrize("text", ['{"answer": 42}', "[1, 2, 3]", '{"objects": "all fine"}', "null"])
def test_valid_json_of_the_wrong_shape_fails(kind: str, text: str) -> None:
    reply, _, _ = ask(kind, [Scripted(text=text)])
    assert_nothing_applied(reply)


def test_unknown_ids_are_rejected_and_known_ones_kept(kind: str) -> None:
    text = json.dumps({"objects": [{"id": 99, "score": 5}, {"id": 7, "score": 1}, {"id": -4, "score": 0}]})
    reply, _, _ = ask(kind, [Scripted(text=text)])
    assert reply.ok and set(reply.assessments) == {7} and reply.assessments[7].score == 1.0
    rejected = " ".join(f"{r.what} {r.why}" for r in reply.rejected)
    assert "99" in rejected and "-4" in rejected


def test_only_unknown_ids_apply_nothing(kind: str) -> None:
    reply, _, _ = ask(kind, [Scripted(text=json.dumps({"objects": [{"id": 42, "score": -1}]}))])
    assert_nothing_applied(reply)
    assert any("42" in r.why for r in reply.rejected)


def test_out_of_range_scores_are_clamped_and_noted(kind: str) -> None:
    text = json.dumps({"objects": [{"id": 3, "score": 17}, {"id": 7, "score": -250}]})
    reply, _, _ = ask(kind, [Scripted(text=text)])
    assert reply.ok and reply.assessments[3].score == 5.0 and reply.assessments[7].score == -1.0
    assert {r.what for r in reply.rejected} >= {"objects[0].score", "objects[1].score"}


def test_a_30_s_stall_times_out_fast(kind: str) -> None:
    reply, srv, wall = ask(kind, [Scripted(stall_s=30.0)], timeout_s=0.5, max_retries=0)
    assert_nothing_applied(reply)
    assert "timeout" in reply.error and wall < 1.5 and len(srv.requests) == 1
    assert 0.4 < reply.latency_s < 1.5


def test_ollama_does_not_retry_a_stall() -> None:
    reply, srv, wall = ask("ollama", [Scripted(stall_s=30.0)], timeout_s=0.5, max_retries=2)
    assert "timeout" in reply.error and wall < 1.5 and len(srv.requests) == 1


def test_connection_refused_fails_after_the_retries(kind: str) -> None:
    backend = BACKENDS[kind](server_settings(f"http://127.0.0.1:{closed_port()}", max_retries=1))
    t0 = time.perf_counter()
    reply = backend.assess(people_request())
    assert_nothing_applied(reply)
    assert "connection" in reply.error and "1 retries" in reply.error and time.perf_counter() - t0 < 2.0


def test_a_dropped_connection_fails(kind: str) -> None:
    reply, srv, _ = ask(kind, [Scripted(close=True)] * 2, max_retries=1)
    assert_nothing_applied(reply)
    assert "connection" in reply.error and len(srv.requests) == 2


def test_http_500_then_success_uses_a_retry(kind: str) -> None:
    text = json.dumps({"objects": [{"id": 3, "score": 2}]})
    reply, srv, _ = ask(kind, [Scripted(status=500), Scripted(text=text)], max_retries=2)
    assert reply.ok and reply.assessments[3].score == 2.0 and len(srv.requests) == 2


def test_http_500_every_time_fails_after_the_retries(kind: str) -> None:
    reply, srv, _ = ask(kind, [Scripted(status=500)] * 3, max_retries=1)
    assert_nothing_applied(reply)
    assert "HTTP 500" in reply.error and len(srv.requests) == 2


def test_429_waits_for_retry_after(kind: str) -> None:
    """Retry-After 1 s is honoured: longer than either backend's own first backoff (0.5 s at most for openai,
    backoff_s = 0.01 s here for ollama)."""
    text = json.dumps({"objects": [{"id": 7, "score": 0}]})
    reply, srv, wall = ask(kind, [Scripted(status=429, retry_after=1.0), Scripted(text=text)], max_retries=1)
    assert reply.ok and reply.assessments[7].score == 0.0 and len(srv.requests) == 2
    assert srv.requests[1].time_s - srv.requests[0].time_s >= 0.95 and wall < 2.0


def test_401_fails_without_retries(kind: str) -> None:
    reply, srv, _ = ask(kind, [Scripted(status=401)] * 3, max_retries=2)
    assert_nothing_applied(reply)
    assert "HTTP 401" in reply.error and len(srv.requests) == 1


def test_openai_refusal_fails_with_its_text() -> None:
    reply, _, _ = ask("openai", [Scripted(refusal="I cannot help with that.")])
    assert_nothing_applied(reply)
    assert "refused" in reply.error and reply.raw_text == "I cannot help with that."


def test_failures_are_logged_on_change_only(kind: str, caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.INFO, logger="g2nav_safe.social.backends")
    good = json.dumps({"objects": [{"id": 3, "score": 1}]})
    with FakeModelServer([Scripted(status=400)] * 3 + [Scripted(text=good)]) as srv:
        backend = BACKENDS[kind](server_settings(base_url(kind, srv), max_retries=0))
        replies = [backend.assess(people_request()) for _ in range(4)]
    assert [r.ok for r in replies] == [False, False, False, True]
    messages = [r.getMessage() for r in caplog.records]
    assert sum("HTTP 400" in m for m in messages) == 1 and sum("replies again" in m for m in messages) == 1


@pytest.mark.parametrize("body", [{"choices": "nope", "message": 5}, {"choices": [], "message": {"content": 7}},
                                  {"error": "model 'fake-vlm' not found"}, [1, 2]])
def test_a_200_body_of_the_wrong_shape_fails(kind: str, body: Any) -> None:
    reply, _, _ = ask(kind, [Scripted(body=body)])
    assert_nothing_applied(reply)


def test_a_request_the_prompt_cannot_take_fails_without_a_call(kind: str) -> None:
    bad = dataclasses.replace(people_request(), images=(np.zeros((10, 10), dtype=np.float32),))
    with FakeModelServer() as srv:
        reply = BACKENDS[kind](server_settings(base_url(kind, srv))).assess(bad)
    assert_nothing_applied(reply)
    assert "images" in reply.error and srv.requests == []
