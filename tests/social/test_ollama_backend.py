"""The ``ollama`` social backend against the loopback server's native ``/api/chat``: the body, the reply,
the retry waits."""

from __future__ import annotations

import base64
import email.utils
import json

import pytest

from g2nav_safe.social.backends.ollama import OllamaBackend, retry_after_s
from g2nav_safe.social.prompt import build_prompt
from g2nav_safe.social.schema import reply_json_schema
from tests.social.fake_server import FakeModelServer, Scripted, one_exchange, people_request, server_settings

REPLY = json.dumps({"objects": [{"id": 7, "relevant": True, "score": 5, "depth_ok": True, "heading_ok": False,
                                 "reason": "running at the robot"}], "traversable": ["floor"]})


def test_body_is_the_native_chat_request() -> None:
    request = people_request(n_images=3)
    settings, rec, _ = one_exchange(OllamaBackend, request, REPLY, api="ollama", temperature=0.2, max_tokens=300)
    assert rec.path == "/api/chat" and "authorization" not in rec.headers
    body = rec.body
    prompt = build_prompt(request, settings.social)
    assert body["model"] == "fake-vlm" and body["stream"] is False
    assert body["format"] == reply_json_schema()
    assert body["options"] == {"temperature": 0.2, "num_predict": 300}
    system, user = body["messages"]
    assert system == {"role": "system", "content": prompt.system}
    assert user["role"] == "user" and user["content"] == prompt.user_text
    # raw base64, no data-URL prefix
    assert [base64.b64decode(s, validate=True) for s in user["images"]] == list(prompt.images_jpeg)
    assert len(user["images"]) == 3


def test_openai_style_base_url_still_reaches_the_native_api() -> None:
    with FakeModelServer(default=Scripted(text=REPLY)) as srv:
        reply = OllamaBackend(server_settings(srv.openai_url + "/")).assess(people_request())
    assert reply.ok and srv.requests[0].path == "/api/chat"


def test_reply_is_parsed() -> None:
    with FakeModelServer(default=Scripted(text=REPLY)) as srv:
        reply = OllamaBackend(server_settings(srv.url)).assess(people_request(ids=(3, 7)))
    assert reply.ok and reply.backend == "ollama" and reply.model == "fake-vlm"
    assert set(reply.assessments) == {7}  # 3 was not mentioned: it keeps what it had
    assert reply.assessments[7].score == 5.0 and not reply.assessments[7].heading_ok
    assert reply.traversable_labels == ("floor",)


def test_key_variable_sends_a_bearer_header(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("G2NAV_TEST_OLLAMA_KEY", "ollama-secret-123456")
    with FakeModelServer(default=Scripted(text=REPLY)) as srv:
        OllamaBackend(server_settings(srv.url, api_key_env="G2NAV_TEST_OLLAMA_KEY")).assess(people_request())
    assert srv.requests[0].headers["authorization"] == "Bearer ollama-secret-123456"


def test_backoff_doubles_from_backoff_s() -> None:
    with FakeModelServer([Scripted(status=503), Scripted(status=502), Scripted(text=REPLY)]) as srv:
        backend = OllamaBackend(server_settings(srv.url, backoff_s=0.05, max_retries=2))
        reply = backend.assess(people_request())
    assert reply.ok and len(srv.requests) == 3
    assert backend.last_waits_s == pytest.approx((0.05, 0.1))
    gaps = [b.time_s - a.time_s for a, b in zip(srv.requests, srv.requests[1:], strict=False)]
    assert gaps[0] >= 0.045 and gaps[1] >= 0.095


def test_retry_after_is_capped_at_the_timeout() -> None:
    with FakeModelServer([Scripted(status=429, retry_after=120), Scripted(text=REPLY)]) as srv:
        backend = OllamaBackend(server_settings(srv.url, timeout_s=0.3, max_retries=1))
        reply = backend.assess(people_request())
    assert reply.ok and backend.last_waits_s == (0.3,)


def test_retry_after_reads_seconds_and_http_dates() -> None:
    assert retry_after_s("2.5") == 2.5
    now = 1_000_000.0
    assert retry_after_s(email.utils.formatdate(now + 4.0, usegmt=True), now_s=now) == pytest.approx(4.0)
    assert retry_after_s(email.utils.formatdate(now - 9.0, usegmt=True), now_s=now) == 0.0  # past: at once
    for bad in (None, "", "soon", "nan", "inf"):
        assert retry_after_s(bad) is None
