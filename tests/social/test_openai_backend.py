"""The ``openai`` social backend against the loopback OpenAI-compatible server: what goes over the wire, what
comes back, and the API key's secrecy."""

from __future__ import annotations

import base64
import json
import logging
import sys

import pytest

from g2nav_safe.errors import ConfigError, MissingDependency
from g2nav_safe.social.backends.model_server import REDACTED
from g2nav_safe.social.backends.openai_backend import NO_KEY_PLACEHOLDER, OpenAIBackend
from g2nav_safe.social.prompt import build_prompt
from g2nav_safe.social.schema import reply_json_schema
from tests.social.fake_server import FakeModelServer, Scripted, one_exchange, people_request, server_settings

pytest.importorskip("openai")

KEY_MARKER = "sk-test-MARKER-7f3a9c1e55"

GOOD_REPLY = json.dumps({"objects": [
    {"id": 3, "relevant": True, "score": -1, "depth_ok": True, "heading_ok": True, "reason": "walks ahead"},
    {"id": 7, "relevant": True, "score": 4.5, "depth_ok": False, "heading_ok": False, "reason": "crossing"}],
    "traversable": ["path"], "non_traversable": ["grass"]})


def test_request_carries_model_prompt_images_and_schema() -> None:
    request = people_request(n_images=2)
    settings, rec, _ = one_exchange(OpenAIBackend, request, GOOD_REPLY, temperature=0.3, max_tokens=500)
    assert rec.path == "/v1/chat/completions"
    body = rec.body
    assert body["model"] == "fake-vlm" and body["temperature"] == 0.3 and body["max_tokens"] == 500
    prompt = build_prompt(request, settings.social)
    system, user = body["messages"]
    assert system == {"role": "system", "content": prompt.system}
    assert user["role"] == "user" and user["content"][0] == {"type": "text", "text": prompt.user_text}
    urls = [part["image_url"]["url"] for part in user["content"][1:]]
    assert all(part["type"] == "image_url" for part in user["content"][1:])
    prefix = "data:image/jpeg;base64,"
    assert [base64.b64decode(u.removeprefix(prefix)) for u in urls] == list(prompt.images_jpeg)
    assert len(urls) == 2 and all(u.startswith(prefix) for u in urls)
    fmt = body["response_format"]
    assert fmt["type"] == "json_schema" and fmt["json_schema"]["schema"] == reply_json_schema()
    assert "structured_outputs" not in body  # only for vLLM >= 0.12, when the setting says so


def test_vllm_structured_outputs_sends_the_schema_in_the_body() -> None:
    _, rec, _ = one_exchange(OpenAIBackend, people_request(), GOOD_REPLY, vllm_structured_outputs=True)
    assert rec.body["structured_outputs"] == {"json": reply_json_schema()}


def test_reply_is_parsed_into_assessments_and_labels() -> None:
    _, _, reply = one_exchange(OpenAIBackend, people_request(), GOOD_REPLY)
    assert reply.ok and reply.backend == "openai" and reply.model == "fake-vlm"
    assert reply.request_stamp_s == 12.5 and reply.latency_s > 0.0
    assert reply.assessments[3].score == -1.0 and reply.assessments[3].depth_ok
    a7 = reply.assessments[7]
    assert (a7.score, a7.depth_ok, a7.heading_ok) == (4.5, False, False)
    assert reply.traversable_labels == ("path",) and reply.non_traversable_labels == ("grass",)
    assert reply.raw_text == GOOD_REPLY


def test_no_key_variable_sends_the_placeholder(monkeypatch: pytest.MonkeyPatch) -> None:
    with FakeModelServer(default=Scripted(text=GOOD_REPLY)) as srv:
        OpenAIBackend(server_settings(srv.openai_url)).assess(people_request())
        monkeypatch.setenv("G2NAV_TEST_VLM_KEY", KEY_MARKER)
        OpenAIBackend(server_settings(srv.openai_url, api_key_env="G2NAV_TEST_VLM_KEY")).assess(people_request())
    assert srv.requests[0].headers["authorization"] == f"Bearer {NO_KEY_PLACEHOLDER}"
    assert srv.requests[1].headers["authorization"] == f"Bearer {KEY_MARKER}"


def test_unset_key_variable_is_a_config_error_naming_the_setting(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("G2NAV_TEST_UNSET_KEY", raising=False)
    with pytest.raises(ConfigError, match="G2NAV_TEST_UNSET_KEY") as info:
        OpenAIBackend(server_settings("http://127.0.0.1:9/v1", api_key_env="G2NAV_TEST_UNSET_KEY"))
    assert info.value.field == "social.server.api_key_env"


def test_missing_model_name_is_a_config_error() -> None:
    with pytest.raises(ConfigError) as info:
        OpenAIBackend(server_settings("http://127.0.0.1:9/v1", model=""))
    assert info.value.field == "social.server.model"


def test_missing_openai_package_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "openai", None)  # import openai -> ImportError
    with pytest.raises(MissingDependency, match=r"g2nav-safe\[vlm\]"):
        OpenAIBackend(server_settings("http://127.0.0.1:9/v1"))


def test_key_never_reaches_reply_logs_or_exchange_log(monkeypatch: pytest.MonkeyPatch, tmp_path,
                                                      caplog: pytest.LogCaptureFixture) -> None:
    """A server that echoes the Authorization header in its 401 body and in a reply text: the key is sent,
    but it appears nowhere the backend writes: the reply, the logs (DEBUG, every logger), the exchange log."""
    monkeypatch.setenv("G2NAV_TEST_VLM_KEY", KEY_MARKER)
    log_path = tmp_path / "exchanges.jsonl"
    caplog.set_level(logging.DEBUG)
    echo = f'{{"objects": [{{"id": 3, "score": 4, "reason": "key {KEY_MARKER}"}}]}} Bearer {KEY_MARKER}'
    with FakeModelServer([Scripted(status=401, echo_auth=True), Scripted(text=echo)]) as srv:
        backend = OpenAIBackend(server_settings(srv.openai_url, api_key_env="G2NAV_TEST_VLM_KEY",
                                                exchange_log=str(log_path)))
        failed = backend.assess(people_request())
        echoed = backend.assess(people_request())
    assert srv.requests[0].headers["authorization"] == f"Bearer {KEY_MARKER}"  # it was sent ...
    assert not failed.ok and "401" in failed.error and REDACTED in failed.error  # ... the echo was cut
    assert echoed.ok and REDACTED in echoed.raw_text
    texts = [failed.error, failed.raw_text, echoed.raw_text, *(a.reason for a in echoed.assessments.values()),
             caplog.text, log_path.read_text(), repr(backend)]
    assert not any(KEY_MARKER in t for t in texts)
    assert len(log_path.read_text().splitlines()) == 2  # both exchanges were logged


def test_every_exchange_goes_to_the_exchange_log(tmp_path) -> None:
    log_path = tmp_path / "ex.jsonl"
    request = people_request(n_images=2)
    with FakeModelServer([Scripted(text=GOOD_REPLY), Scripted(status=400)]) as srv:
        settings = server_settings(srv.openai_url, exchange_log=str(log_path))
        backend = OpenAIBackend(settings)
        replies = [backend.assess(request), backend.assess(request)]
    ok, failed = (json.loads(line) for line in log_path.read_text().splitlines())
    prompt = build_prompt(request, settings.social)
    for line, reply in zip((ok, failed), replies, strict=True):
        assert (line["backend"], line["model"], line["error"]) == ("openai", "fake-vlm", reply.error)
        assert line["prompt_hash"] == prompt.prompt_hash and line["image_hashes"] == list(prompt.image_hashes)
        assert line["latency_s"] == pytest.approx(reply.latency_s, rel=1e-3)
    assert ok["reply_text"] == GOOD_REPLY and [a["object_id"] for a in ok["parsed"]["assessments"]] == [3, 7]
    assert failed["error"].startswith("HTTP 400") and failed["parsed"]["assessments"] == []


def test_a_base_url_without_v1_gets_a_hint_on_404() -> None:
    with FakeModelServer() as srv:
        reply = OpenAIBackend(server_settings(srv.url)).assess(people_request())  # the root, not .../v1
    assert not reply.ok and "HTTP 404" in reply.error and "/v1" in reply.error
    assert srv.requests[0].path == "/chat/completions"
