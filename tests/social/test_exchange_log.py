"""The exchange log: one strict-JSON line per exchange with every field, redaction, failures counted not raised."""

import dataclasses
import json
import logging
import os
import threading

import numpy as np
import pytest

from g2nav_safe.config import StackSettings
from g2nav_safe.errors import InputError
from g2nav_safe.social.exchange_log import REDACTED, REPLY_TEXT_MAX_CHARS, ExchangeLog, read_exchanges
from g2nav_safe.social.parse import parse_reply
from g2nav_safe.social.types import SocialReply, SocialRequest
from g2nav_safe.types import TrackedObject

FIELDS = {"time", "backend", "model", "request_stamp_s", "n_objects", "prompt_hash", "image_hashes", "reply_text",
          "reply_text_chars", "parsed", "rejected", "latency_s", "error"}


def _request() -> SocialRequest:
    return SocialRequest(stamp_s=4.25, objects=(TrackedObject(1, [1.0, 0.0], [0.0, 0.0]),
                                                TrackedObject(2, [3.0, 1.0], [0.5, 0.0])))


def _reply(text='{"objects": [{"id": 1, "score": 9, "depth_ok": false}, {"id": 8, "score": 1}],'
                ' "traversable": ["path"]}') -> SocialReply:
    return parse_reply(text, _request(), "openai", latency_s=1.25, model="qwen-vl")


def test_each_write_appends_one_line_with_every_field(tmp_path):
    path = tmp_path / "sub" / "exchanges.jsonl"  # the folder is created
    pytest.importorskip("cv2")  # the prompt's images
    from g2nav_safe.social.prompt import build_prompt

    request = dataclasses.replace(_request(), images=(np.zeros((32, 48, 3), np.uint8),), image_stamps_s=(4.25,))
    prompt = build_prompt(request, StackSettings().social)
    with ExchangeLog(path) as log:
        assert log.write(request, _reply(), prompt=prompt, wall_time_s=1000.5)
        assert log.write(request, SocialReply.failed(request, "openai", "timeout after 10 s", latency_s=10.0))
    lines = path.read_text().splitlines()
    assert len(lines) == 2 and log.written == 2 and log.failures == 0
    first, second = read_exchanges(path)
    assert set(first) == FIELDS
    assert (first["time"], first["backend"], first["model"], first["request_stamp_s"]) == (1000.5, "openai",
                                                                                          "qwen-vl", 4.25)
    assert first["prompt_hash"] == prompt.prompt_hash and first["image_hashes"] == list(prompt.image_hashes)
    assert first["parsed"]["assessments"] == [{"object_id": 1, "relevant": True, "score": 5.0, "depth_ok": False,
                                               "heading_ok": True, "reason": ""}]
    assert first["parsed"]["traversable_labels"] == ["path"]
    assert {"what": "objects[1].id", "why": "id 8 was not in the request"} in first["rejected"]
    assert first["latency_s"] == 1.25 and first["error"] is None and first["n_objects"] == 2
    assert second["error"] == "timeout after 10 s" and second["prompt_hash"] is None and second["image_hashes"] == []


def test_appends_to_an_existing_log(tmp_path):
    path = tmp_path / "x.jsonl"
    for _ in range(2):
        with ExchangeLog(path) as log:
            log.write(_request(), _reply())
    assert len(read_exchanges(path)) == 2


def test_long_reply_text_is_cut_and_its_length_kept(tmp_path):
    text = '{"objects": [{"id": 1, "score": 2}]}' + " pad" * 20_000
    with ExchangeLog(tmp_path / "x.jsonl") as log:
        log.write(_request(), _reply(text))
    (rec,) = read_exchanges(tmp_path / "x.jsonl")
    assert len(rec["reply_text"]) == REPLY_TEXT_MAX_CHARS and rec["reply_text_chars"] == len(text)


def test_lines_are_strict_json_even_with_non_finite_numbers(tmp_path):
    reply = SocialReply(request_stamp_s=float("nan"), backend="openai", latency_s=float("inf"))
    with ExchangeLog(tmp_path / "x.jsonl") as log:
        assert log.write(dataclasses.replace(_request(), stamp_s=float("nan")), reply)
    line = (tmp_path / "x.jsonl").read_text()
    rec = json.loads(line, parse_constant=lambda c: pytest.fail(f"non-standard JSON constant {c}"))
    assert rec["latency_s"] is None and rec["request_stamp_s"] is None


def test_a_key_in_the_named_environment_variable_never_reaches_the_file(tmp_path, monkeypatch):
    key = "sk-test-0123456789abcdef"
    monkeypatch.setenv("G2NAV_TEST_VLM_KEY", key)
    settings = StackSettings()
    settings = dataclasses.replace(settings, social=dataclasses.replace(
        settings.social, exchange_log=str(tmp_path / "x.jsonl"),
        server=dataclasses.replace(settings.social.server, api_key_env="G2NAV_TEST_VLM_KEY")))
    log = ExchangeLog.from_settings(settings)
    echoed = f'Your key is {key}. {{"objects": [{{"id": 1, "score": 2, "reason": "key {key}"}}]}}'
    reply = _reply(echoed)
    assert key in reply.raw_text and key in reply.assessments[1].reason  # the parser keeps text as it is
    log.write(_request(), dataclasses.replace(reply, error=f"server said {key}"))
    log.close()
    content = (tmp_path / "x.jsonl").read_text()
    assert key not in content and content.count(REDACTED) == 4  # twice in the reply text, the reason, the error
    rec, = read_exchanges(tmp_path / "x.jsonl")
    assert rec["parsed"]["assessments"][0]["reason"] == f"key {REDACTED}"


def test_no_log_when_settings_name_none():
    assert ExchangeLog.from_settings(StackSettings()) is None


def test_write_failure_is_counted_and_warned_once_never_raised(tmp_path, caplog):
    blocker = tmp_path / "file"
    blocker.write_text("")
    log = ExchangeLog(blocker / "x.jsonl")  # its folder is a file: every write fails
    with caplog.at_level(logging.WARNING, logger="g2nav_safe.social.exchange_log"):
        results = [log.write(_request(), _reply()) for _ in range(3)]
    assert results == [False, False, False] and log.failures == 3 and log.written == 0
    assert len([r for r in caplog.records if "write failed" in r.getMessage()]) == 1  # a transition, not a flood


def test_a_closed_descriptor_is_a_counted_failure(tmp_path):
    log = ExchangeLog(tmp_path / "x.jsonl")
    assert log.write(_request(), _reply())
    os.close(log._fd)  # the file went away under the writer (a disk unmounted)
    assert log.write(_request(), _reply()) is False and log.failures == 1
    log._fd = None
    assert log.write(_request(), _reply()) and len(read_exchanges(tmp_path / "x.jsonl")) == 2


def test_concurrent_writers_do_not_interleave_lines(tmp_path):
    path = tmp_path / "x.jsonl"
    logs = [ExchangeLog(path) for _ in range(4)]
    text = '{"objects": [{"id": 1, "score": 2}]}' + "y" * 8000

    def work(log):
        for _ in range(20):
            log.write(_request(), _reply(text))

    threads = [threading.Thread(target=work, args=(lg,)) for lg in logs]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(read_exchanges(path)) == 80  # every line parses: none was torn


def test_read_exchanges_names_the_bad_line(tmp_path):
    path = tmp_path / "x.jsonl"
    path.write_text('{"a": 1}\nnot json\n')
    with pytest.raises(InputError) as err:
        read_exchanges(path)
    assert err.value.field == f"{path}:2"
