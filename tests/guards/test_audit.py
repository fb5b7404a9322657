"""Audit records: JSON lines, hash chain, tamper detection, write failures, summary."""

from __future__ import annotations

import errno
import json
import math
from pathlib import Path

import numpy as np
import pytest

from g2nav_safe.errors import AuditVerifyError, AuditWriteError, G2NavError
from g2nav_safe.types import Twist2D
from guards.audit import (
    NOT_GUARDS,
    ZERO_HASH,
    AuditLog,
    MemoryAuditSink,
    canonical_json,
    check_audit_file,
    format_summary,
    json_safe,
    make_record,
    pipeline_record,
    record_hash,
    summarise_log,
    summarise_records,
    verify_lines,
    verify_log,
)
from guards.base import Action, Reason


def rec(t: float, guard: str = "reflex", action: Action | str = Action.BRAKE,
        reason: Reason | str = Reason.UNREGISTERED_POINTS_IN_ZONE, change: bool = True, **evidence) -> dict:
    return make_record(t, int(t * 10), guard, action, reason, Twist2D(1.0, 0.1), Twist2D(0.0, 0.0),
                       evidence or {"points_in_zone": 4}, change)


def write_log(path: Path, n: int = 5) -> list[dict]:
    with AuditLog(path) as log:
        return [log.write(rec(0.1 * i)) for i in range(n)]


def lines_of(path: Path) -> list[str]:
    return path.read_text().splitlines(keepends=True)


def put(path: Path, lines: list[str]) -> None:
    path.write_text("".join(lines))


# --- records and the chain ----------------------------------------------------------------------------

def test_records_round_trip_through_the_log(tmp_path):
    path = tmp_path / "audit.jsonl"
    written = write_log(path, 3)
    read = [json.loads(line) for line in lines_of(path)]
    assert read == written
    first = read[0]
    assert first["schema"] == 1 and first["seq"] == 0 and first["prev"] == ZERO_HASH
    assert first["action"] == "BRAKE" and first["reason"] == "unregistered_points_in_zone"
    assert first["cmd_in"] == {"v": 1.0, "omega": 0.1, "vy": 0.0}
    assert first["evidence"] == {"points_in_zone": 4}
    assert [r["seq"] for r in read] == [0, 1, 2]


def test_each_line_is_canonical_json_hashed_without_its_hash(tmp_path):
    path = tmp_path / "audit.jsonl"
    write_log(path, 2)
    for line in lines_of(path):
        r = json.loads(line)
        assert line == canonical_json(r) + "\n"
        assert r["hash"] == record_hash(r) and len(r["hash"]) == 64


def test_a_clean_log_verifies(tmp_path):
    path = tmp_path / "audit.jsonl"
    written = write_log(path, 6)
    rep = verify_log(path)
    assert rep.ok and rep.lines == 6 and rep.first_bad_line is None and rep.why == ""
    assert rep.last_hash == written[-1]["hash"]


def test_an_empty_log_verifies_only_with_a_matching_anchor(tmp_path):
    path = tmp_path / "audit.jsonl"
    path.write_text("")
    rep = verify_log(path)
    assert not rep.ok and "empty log" in rep.why
    AuditLog(path).close()  # a log opened and closed with no record: its anchor counts 0
    assert path.read_text() == "" and verify_log(path).ok
    write_log(tmp_path / "other.jsonl", 2)  # an anchor of another log does not match
    assert not verify_log(path, anchor=tmp_path / "other.jsonl.anchor").ok


def test_editing_a_line_is_detected_at_that_line(tmp_path):
    path = tmp_path / "audit.jsonl"
    write_log(path)
    lines = lines_of(path)
    lines[2] = lines[2].replace('"points_in_zone":4', '"points_in_zone":0')
    put(path, lines)
    rep = verify_log(path)
    assert not rep.ok and rep.first_bad_line == 3 and "edited" in rep.why


def test_editing_a_line_and_fixing_its_hash_breaks_the_chain_at_the_next_line(tmp_path):
    path = tmp_path / "audit.jsonl"
    write_log(path)
    lines = lines_of(path)
    r = json.loads(lines[2])
    r["action"] = "PASS"
    r["hash"] = record_hash(r)
    lines[2] = canonical_json(r) + "\n"
    put(path, lines)
    rep = verify_log(path)
    assert not rep.ok and rep.first_bad_line == 4 and "chain break" in rep.why


def test_deleting_a_middle_line_is_detected(tmp_path):
    path = tmp_path / "audit.jsonl"
    write_log(path)
    lines = lines_of(path)
    del lines[2]
    put(path, lines)
    rep = verify_log(path)
    assert not rep.ok and rep.first_bad_line == 3 and rep.lines == 4


def test_deleting_the_first_line_is_detected(tmp_path):
    path = tmp_path / "audit.jsonl"
    write_log(path)
    put(path, lines_of(path)[1:])
    rep = verify_log(path)
    assert not rep.ok and rep.first_bad_line == 1 and "first line" in rep.why


def test_reordering_lines_is_detected(tmp_path):
    path = tmp_path / "audit.jsonl"
    write_log(path)
    lines = lines_of(path)
    lines[1], lines[2] = lines[2], lines[1]
    put(path, lines)
    rep = verify_log(path)
    assert not rep.ok and rep.first_bad_line == 2


def test_bad_json_is_detected(tmp_path):
    path = tmp_path / "audit.jsonl"
    write_log(path)
    lines = lines_of(path)
    lines[3] = lines[3][:40] + "\n"
    put(path, lines)
    rep = verify_log(path)
    assert not rep.ok and rep.first_bad_line == 4 and "bad JSON" in rep.why


def test_wrong_schema_is_detected_even_with_a_valid_hash(tmp_path):
    path = tmp_path / "audit.jsonl"
    write_log(path, 2)
    lines = lines_of(path)
    r = json.loads(lines[0])
    r["schema"] = 2
    r["hash"] = record_hash(r)
    lines[0] = canonical_json(r) + "\n"
    put(path, lines)
    rep = verify_log(path)
    assert not rep.ok and rep.first_bad_line == 1 and "schema" in rep.why


def test_an_unreadable_log_does_not_verify(tmp_path):
    rep = verify_log(tmp_path / "missing.jsonl")
    assert not rep.ok and rep.first_bad_line is None and rep.lines == 0
    with pytest.raises(AuditVerifyError):
        rep.raise_if_bad()


# --- writing ------------------------------------------------------------------------------------------

def test_appending_to_an_existing_log_continues_the_chain(tmp_path):
    path = tmp_path / "audit.jsonl"
    first = write_log(path, 3)
    with AuditLog(path) as log:
        more = log.write(rec(1.0))
    assert more["seq"] == 3 and more["prev"] == first[-1]["hash"]
    assert verify_log(path).ok and verify_log(path).lines == 4


def test_appending_after_a_last_line_without_newline_keeps_lines_apart(tmp_path):
    path = tmp_path / "audit.jsonl"
    write_log(path, 2)
    path.write_text(path.read_text().rstrip("\n"))
    with AuditLog(path) as log:
        log.write(rec(1.0))
    assert verify_log(path).ok and verify_log(path).lines == 3


def test_a_log_whose_last_line_was_cut_short_is_not_continued(tmp_path):
    path = tmp_path / "audit.jsonl"
    write_log(path, 3)
    path.write_text(path.read_text()[:-30])
    with pytest.raises(AuditVerifyError) as exc:
        AuditLog(path)
    assert exc.value.line == 3


@pytest.mark.parametrize("where", ["missing directory", "a directory"])
def test_unwritable_path_raises_audit_write_error(tmp_path, where):
    path = tmp_path / "no" / "such" / "dir" / "audit.jsonl" if where == "missing directory" else tmp_path
    with pytest.raises(AuditWriteError) as exc:
        AuditLog(path)
    assert isinstance(exc.value, G2NavError) and isinstance(exc.value, OSError)


class FlakyDisk:
    """``_write_bytes`` replacement: fail the next ``failures`` writes (after writing ``partial`` bytes)."""

    def __init__(self, log: AuditLog, failures: int, partial: int = 0) -> None:
        self.real = log._write_bytes
        self.failures, self.partial = failures, partial

    def __call__(self, data):
        if self.failures:
            self.failures -= 1
            if self.partial:
                self.real(data[: self.partial])
            raise OSError(errno.ENOSPC, "No space left on device")
        return self.real(data)


@pytest.mark.parametrize("partial", [0, 25])
def test_a_failed_write_raises_keeps_the_record_and_retries_it_first(tmp_path, partial):
    path = tmp_path / "audit.jsonl"
    log = AuditLog(path)
    log.write(rec(0.0))
    log._write_bytes = FlakyDisk(log, failures=1, partial=partial)  # type: ignore[method-assign]
    with pytest.raises(AuditWriteError):
        log.write(rec(0.1, reason=Reason.HOLDING))
    assert [r["reason"] for r in log.pending] == ["holding_after_trigger"]
    log.write(rec(0.2, action=Action.PASS, reason=Reason.CLEAR))
    log.close()
    assert log.pending == []
    read = [json.loads(line) for line in lines_of(path)]
    assert [r["reason"] for r in read] == ["unregistered_points_in_zone", "holding_after_trigger", "clear"]
    assert verify_log(path).ok


def test_retrying_the_same_record_after_a_failure_does_not_log_it_twice(tmp_path):
    path = tmp_path / "audit.jsonl"
    log = AuditLog(path)
    log._write_bytes = FlakyDisk(log, failures=2)  # type: ignore[method-assign]
    r = rec(0.0)
    for _ in range(2):
        with pytest.raises(AuditWriteError):
            log.write(r)  # the pipeline retries the record it could not write
    log.write(r)
    log.close()
    assert len(lines_of(path)) == 1 and verify_log(path).ok


def test_evidence_is_made_json_safe():
    r = make_record(1.0, np.int64(3), "reflex", Action.BRAKE, Reason.HOLDING, Twist2D(1.0, 0.0),
                    Twist2D(0.0, 0.0), {"a": np.float32(0.5), "b": np.int64(7), "c": np.bool_(True),
                                        "inf": math.inf, "ninf": -math.inf, "nan": math.nan,
                                        "arr": np.array([1.0, 2.0]), "reason": Reason.CLEAR})
    sealed = MemoryAuditSink().write(r)
    ev = sealed["evidence"]
    assert ev == {"a": 0.5, "b": 7, "c": True, "inf": "inf", "ninf": "-inf", "nan": "nan", "arr": [1.0, 2.0],
                  "reason": "clear"}
    assert sealed["cycle"] == 3 and type(sealed["cycle"]) is int
    json.loads(canonical_json(sealed))  # strict JSON: no NaN/Infinity literals


def test_json_safe_turns_unknown_objects_into_strings():
    assert json_safe(object).startswith("<class") and json_safe(None) is None


def test_memory_sink_chains_like_the_file_log():
    sink = MemoryAuditSink()
    for i in range(4):
        sink.write(rec(0.1 * i))
    assert sink.verify().ok and [r["seq"] for r in sink.records] == [0, 1, 2, 3]
    bad = list(sink.lines)
    del bad[1]
    assert verify_lines(bad).first_bad_line == 2


# --- summary ------------------------------------------------------------------------------------------

def hand_made_log(path: Path) -> None:
    with AuditLog(path) as log:
        for r in [
            rec(0.0),                                                            # reflex starts braking
            rec(0.1, reason=Reason.HOLDING),
            rec(0.5, action=Action.PASS, reason=Reason.CLEAR),                   # reflex: 0.0 .. 0.5
            rec(1.0, guard="input", action=Action.STOP, reason=Reason.STALE_POINTS),
            rec(1.2, guard="input", action=Action.PASS, reason=Reason.CLEAR),   # input: 1.0 .. 1.2
            rec(2.0, reason=Reason.NEAR_FIELD_INTRUSION),                        # reflex again from 2.0 ...
            rec(3.5, guard="planner", action="LIMIT", reason="fallback"),
            rec(4.0, reason=Reason.NEAR_FIELD_INTRUSION, change=False),          # ... still at the end
        ]:
            log.write(r)


def test_summary_counts_records_by_guard_action_and_reason(tmp_path):
    path = tmp_path / "audit.jsonl"
    hand_made_log(path)
    s = summarise_log(path)
    assert s.records == 8 and s.bad_lines == 0
    assert s.by_guard == {"reflex": 5, "input": 2, "planner": 1}
    assert s.by_action == {"BRAKE": 4, "PASS": 2, "STOP": 1, "LIMIT": 1}
    assert s.by_reason["near_field_intrusion"] == 2 and s.by_reason["clear"] == 2
    assert (s.first_time_s, s.last_time_s) == (0.0, 4.0)


def test_summary_finds_the_longest_intervention(tmp_path):
    path = tmp_path / "audit.jsonl"
    hand_made_log(path)
    s = summarise_log(path)
    assert s.longest is not None
    assert (s.longest.guard, s.longest.start_s, s.longest.closed) == ("reflex", 2.0, False)
    assert s.longest.duration_s == pytest.approx(2.0)
    assert s.longest_by_guard["input"].duration_s == pytest.approx(0.2) and s.longest_by_guard["input"].closed
    assert s.stretches_by_guard == {"reflex": 2, "input": 1, "planner": 1}


def test_only_a_pass_that_changes_state_ends_an_intervention():
    sink = MemoryAuditSink()
    sink.write(rec(0.0))
    sink.write(rec(0.2, action=Action.PASS, reason=Reason.CLEAR, change=False))
    sink.write(rec(0.6, action=Action.PASS, reason=Reason.CLEAR, change=True))
    s = summarise_records(sink.records)
    assert s.longest is not None and s.longest.duration_s == pytest.approx(0.6) and s.longest.closed


def test_time_going_back_starts_a_new_run_and_ends_open_interventions():
    sink = MemoryAuditSink()
    sink.write(rec(5.0))                       # run 1: braking from 5.0 ...
    sink.write(rec(7.0, change=False))         # ... to 7.0, the run's end
    sink.write(rec(0.0, guard="input", action=Action.STOP, reason=Reason.NO_POINTS))  # run 2
    sink.write(rec(1.0, guard="input", action=Action.PASS, reason=Reason.CLEAR))
    s = summarise_records(sink.records)
    assert s.runs == 2
    reflex = s.longest_by_guard["reflex"]
    assert (reflex.start_s, reflex.duration_s, reflex.closed) == (5.0, 2.0, False)


def test_summary_table_names_guards_and_the_longest_intervention(tmp_path):
    path = tmp_path / "audit.jsonl"
    hand_made_log(path)
    text = format_summary(summarise_log(path))
    for word in ("reflex", "input", "planner", "BRAKE", "stale_points"):
        assert word in text
    assert "longest intervention stretch: reflex from 2.000 s for 2.000 s" in text
    assert "intervention cycles  5" in text and "records              8" in text


def test_summary_skips_and_counts_unreadable_lines(tmp_path):
    path = tmp_path / "audit.jsonl"
    hand_made_log(path)
    with open(path, "a") as fh:
        fh.write("not json\n")
    s = summarise_log(path)
    assert s.records == 8 and s.bad_lines == 1


def test_intervention_cycles_count_cycles_with_a_non_pass_guard_record_not_records():
    sink = MemoryAuditSink()
    for r in [
        make_record(0.0, 1, "planner", Action.PASS, Reason.CLEAR, None, None),        # planner: not a guard
        make_record(0.1, 2, "reflex", Action.BRAKE, Reason.NEAR_FIELD_INTRUSION, None, None),
        make_record(0.1, 2, "cbf_output", Action.LIMIT, Reason.CLEAR, None, None),    # same cycle: one
        make_record(0.2, 3, "reflex", Action.BRAKE, Reason.HOLDING, None, None, state_change=False),
        make_record(0.3, 4, "reflex", Action.PASS, Reason.CLEAR, None, None),          # the return to PASS
        make_record(0.4, 5, "planner", Action.BRAKE, Reason.NO_PLAN, None, None),      # not a guard
        make_record(0.5, 6, "pipeline", Action.STOP, Reason.GUARD_ERROR, None, None),  # not a guard
        pipeline_record(0.5, 6, "social", "REREGISTER", "depth_mismatch", None, None, {"object_id": 3}),  # nor this
        make_record(0.0, 1, "input", Action.STOP, Reason.NO_POINTS, None, None),       # run 2, cycle 1
    ]:
        sink.write(r)
    s = summarise_records(sink.records)
    assert s.records == 9 and s.runs == 2
    assert s.intervention_cycles == 3  # run 1: cycles 2 and 3; run 2: cycle 1
    assert set(NOT_GUARDS) == {"planner", "pipeline", "audit", "social"}


# --- files that are not audit logs --------------------------------------------------------------------

@pytest.mark.parametrize("content, why", [
    (None, "no such file"),
    ("", "empty"),
    ("\n\n", "blank"),
    ("hello, this is not a log\n", "not JSON: not an audit log"),
    ('{"a": 1}\n', "not an audit record"),
    ("[1, 2]\n", "not an audit record"),
])
def test_check_audit_file_names_the_file_and_what_is_wrong(tmp_path, content, why):
    path = tmp_path / "x.jsonl"
    if content is not None:
        path.write_text(content)
    with pytest.raises(G2NavError, match=why) as exc:
        check_audit_file(path)
    assert f"audit log {path}" in str(exc.value) and "\n" not in str(exc.value)
    with pytest.raises(G2NavError, match="directory"):
        check_audit_file(tmp_path)


def test_a_log_that_starts_with_a_record_passes_the_check_even_if_damaged_later(tmp_path):
    path = tmp_path / "audit.jsonl"
    write_log(path, 3)
    with open(path, "a") as fh:
        fh.write("garbage\n")
    check_audit_file(path)  # for --verify to report the line
    assert verify_log(path).first_bad_line == 4


@pytest.mark.parametrize("verify", [True, False])
@pytest.mark.parametrize("content", [None, "", "random text\nmore\n"])
def test_the_audit_command_refuses_what_is_not_an_audit_log_in_one_line(tmp_path, capsys, verify, content):
    from g2nav_safe.cli import main

    path = tmp_path / "log.jsonl"
    if content is not None:
        path.write_text(content)
    assert main(["audit", *(["--verify"] if verify else []), str(path)]) == 2
    out, err = capsys.readouterr()
    assert out == "" and len(err.strip().splitlines()) == 1
    assert err.startswith(f"error: audit log {path}: expected an audit log") and "None" not in err


def test_the_audit_command_verifies_a_damaged_log_with_its_line(tmp_path, capsys):
    from g2nav_safe.cli import main

    path = tmp_path / "audit.jsonl"
    write_log(path, 3)
    lines = lines_of(path)
    put(path, lines[:1] + lines[2:])
    assert main(["audit", "--verify", str(path)]) == 1
    assert capsys.readouterr().out.startswith("BROKEN at line 2: chain break")


# --- the keyed chain (HMAC-SHA256) --------------------------------------------------------------------

KEY = b"0123456789abcdef-test-key"


def write_keyed(path: Path, n: int = 5, key: bytes = KEY) -> list[dict]:
    with AuditLog(path, key=key) as log:
        return [log.write(rec(0.1 * i, action=Action.BRAKE if i % 2 else Action.PASS)) for i in range(n)]


def reseal_unkeyed(records: list[dict]) -> list[str]:
    """What a forger without the key can do: rewrite records and recompute every hash and link."""
    out, prev = [], ZERO_HASH
    for i, r in enumerate(records):
        body = {k: v for k, v in r.items() if k != "hash"}
        body["seq"], body["prev"] = i, prev
        body["hash"] = record_hash(body)
        prev = body["hash"]
        out.append(canonical_json(body) + "\n")
    return out


def test_an_unkeyed_log_forged_to_pass_with_its_chain_recomputed_verifies_but_says_unkeyed(tmp_path):
    path = tmp_path / "audit.jsonl"
    write_log(path, 4)
    forged = [dict(json.loads(line), action="PASS") for line in lines_of(path)]
    put(path, reseal_unkeyed(forged))
    rep = verify_log(path, anchor=False)
    assert rep.ok and not rep.keyed  # nothing in the file can tell: that is what "unkeyed" means
    assert "unkeyed: integrity only against accidents" in rep.summary()


@pytest.mark.parametrize("forgery", ["to PASS", "interventions removed"])
def test_a_keyed_log_rewritten_without_the_key_does_not_verify(tmp_path, forgery):
    path = tmp_path / "audit.jsonl"
    written = write_keyed(path, 6)
    assert verify_log(path, KEY).ok and verify_log(path, KEY).keyed
    if forgery == "to PASS":
        forged = [dict(r, action="PASS") for r in written]
    else:
        forged = [r for r in written if r["action"] == "PASS"]
    # a forger keeps the mac/key_id fields and recomputes plain hashes: the MACs do not match
    put(path, reseal_unkeyed(forged))
    rep = verify_log(path, KEY, anchor=False)
    assert not rep.ok and rep.first_bad_line == 1 and "MAC mismatch" in rep.why
    # ... or drops the keyed fields: a plain record where a MAC belongs
    put(path, reseal_unkeyed([{k: v for k, v in r.items() if k not in ("mac", "key_id")} for r in forged]))
    rep = verify_log(path, KEY, anchor=False)
    assert not rep.ok and "not keyed" in rep.why


def test_a_keyed_log_checked_with_another_key_or_none_does_not_verify(tmp_path):
    path = tmp_path / "audit.jsonl"
    write_keyed(path, 3)
    rep = verify_log(path, b"another-key-of-enough-bytes")
    assert not rep.ok and "another key" in rep.why
    rep = verify_log(path, anchor=False)
    assert not rep.ok and "keyed record" in rep.why and "--key-file" in rep.why


def test_the_key_is_never_written_to_the_log_or_the_anchor(tmp_path):
    path = tmp_path / "audit.jsonl"
    write_keyed(path, 3)
    for f in (path, Path(str(path) + ".anchor")):
        assert KEY not in f.read_bytes()
    assert json.loads(lines_of(path)[0])["mac"] == "hmac-sha256"


def test_a_keyed_log_cannot_be_continued_without_its_key_nor_an_unkeyed_one_with_a_key(tmp_path):
    keyed, plain = tmp_path / "k.jsonl", tmp_path / "p.jsonl"
    write_keyed(keyed, 2)
    write_log(plain, 2)
    with pytest.raises(AuditVerifyError, match="keyed log"):
        AuditLog(keyed)
    with pytest.raises(AuditVerifyError, match="another key"):
        AuditLog(keyed, key=b"another-key-of-enough-bytes")
    with pytest.raises(AuditVerifyError, match="without a key"):
        AuditLog(plain, key=KEY)
    write_keyed(keyed, 2)  # with its key it continues
    assert verify_log(keyed, KEY).ok and verify_log(keyed, KEY).lines == 4


def test_open_audit_log_takes_the_key_from_a_file_or_the_environment(tmp_path):
    from guards.audit import AUDIT_KEY_ENV, open_audit_log

    kf = tmp_path / "key"
    kf.write_bytes(KEY + b"\n")
    kf.chmod(0o600)
    with open_audit_log(tmp_path / "a.jsonl", kf) as log:
        log.write(rec(0.0))
    assert verify_log(tmp_path / "a.jsonl", KEY).ok
    with open_audit_log(tmp_path / "b.jsonl", env={AUDIT_KEY_ENV: KEY.decode()}) as log:
        log.write(rec(0.0))
    assert verify_log(tmp_path / "b.jsonl", KEY).ok
    with open_audit_log(tmp_path / "c.jsonl", env={}) as log:
        log.write(rec(0.0))
    assert verify_log(tmp_path / "c.jsonl").ok and not verify_log(tmp_path / "c.jsonl").keyed


@pytest.mark.parametrize("content, mode, why", [
    (KEY, 0o644, "only its owner can access (mode 0644; run: chmod 600"),
    (KEY, 0o640, "mode 0640"),
    (b"", 0o600, "it is empty"),
    (b"\n  \n", 0o600, "it is empty"),
    (b"short", 0o600, "at least 16 bytes (it has 5)"),
    (None, 0o600, "no such file"),
])
def test_a_bad_key_file_is_one_clear_error_naming_the_option(tmp_path, content, mode, why):
    from g2nav_safe.errors import ConfigError
    from guards.audit import load_key

    kf = tmp_path / "key"
    if content is not None:
        kf.write_bytes(content)
        kf.chmod(mode)
    with pytest.raises(ConfigError) as exc:
        load_key(kf, field="--audit-key-file")
    msg = str(exc.value)
    assert msg.startswith(f"--audit-key-file: got '{kf}'") and why in msg and "\n" not in msg
    with pytest.raises(ConfigError, match="not a regular file"):
        load_key(tmp_path)


def test_an_empty_or_short_key_variable_is_refused_without_showing_it():
    from g2nav_safe.errors import ConfigError
    from guards.audit import AUDIT_KEY_ENV, load_key

    with pytest.raises(ConfigError, match=f"{AUDIT_KEY_ENV}.*empty"):
        load_key(env={AUDIT_KEY_ENV: ""})
    with pytest.raises(ConfigError, match="at least 16") as exc:
        load_key(env={AUDIT_KEY_ENV: "secret"})
    assert "secret" not in str(exc.value)


# --- the anchor: truncation at a line boundary ----------------------------------------------------------

def test_removing_the_last_lines_is_detected_by_the_anchor(tmp_path):
    path = tmp_path / "audit.jsonl"
    write_log(path, 5)
    assert verify_log(path).ok and "anchor matches: 5 records, log closed" in verify_log(path).summary()
    put(path, lines_of(path)[:3])  # cut at a line boundary: the chain alone still holds
    assert verify_log(path, anchor=False).ok
    rep = verify_log(path)
    assert not rep.ok and rep.first_bad_line == 4 and "truncated" in rep.why and "5 records" in rep.why
    path.write_text("")  # every line removed
    assert not verify_log(path).ok


def test_the_anchor_of_a_keyed_log_cannot_be_rewritten_without_the_key(tmp_path):
    from guards.audit import Anchor, read_anchor

    path = tmp_path / "audit.jsonl"
    written = write_keyed(path, 5)
    anchor = Path(str(path) + ".anchor")
    put(path, lines_of(path)[:3])
    # the forger rewrites the anchor to match the cut log, sealing it without the key
    anchor.write_bytes(Anchor(3, written[2]["hash"], "closed").text(None))
    rep = verify_log(path, KEY)
    assert not rep.ok and "not keyed" in rep.why
    anchor.write_bytes(Anchor(3, written[2]["hash"], "closed").text(b"a-guessed-key-of-16-bytes"))
    assert not verify_log(path, KEY).ok
    with pytest.raises(G2NavError, match="edited"):
        body = json.loads(Anchor(5, written[4]["hash"], "closed").text(KEY))
        body["records"] = 3
        anchor.write_text(canonical_json(body))
        read_anchor(anchor, KEY)


def test_the_anchor_is_replaced_every_n_records_while_the_log_is_open(tmp_path):
    from guards.audit import read_anchor

    path = tmp_path / "audit.jsonl"
    log = AuditLog(path, anchor_every=3)
    anchor = Path(str(path) + ".anchor")
    assert read_anchor(anchor, None).records == 0 and read_anchor(anchor, None).ended == "open"
    for i in range(7):
        log.write(rec(0.1 * i))
    a = read_anchor(anchor, None)
    assert a.records == 6 and a.ended == "open"  # a crash now: the 7th is not covered, the first 6 are
    assert verify_log(path).ok and "not closed" in verify_log(path).summary()
    put(path, lines_of(path)[:5])
    assert "truncated" in verify_log(path).why
    log.close()


def test_a_log_cut_short_since_its_anchor_is_not_continued(tmp_path):
    path = tmp_path / "audit.jsonl"
    write_log(path, 4)
    put(path, lines_of(path)[:2])
    with pytest.raises(AuditVerifyError, match="does not match its anchor"):
        AuditLog(path)


# --- lines that are not records -------------------------------------------------------------------------

def _first_line(tmp_path: Path) -> bytes:
    """The line of a one-record log."""
    good = tmp_path / "good.jsonl"
    if not good.exists():
        write_log(good, 1)
    return good.read_bytes()


@pytest.mark.parametrize("bad, why", [
    (b'{"schema": 1, "x": NaN}\n', "the literal NaN is not a JSON number"),
    (b'{"schema": 1, "x": -Infinity}\n', "the literal -Infinity"),
    (b"[" * 30000 + b"]" * 30000 + b"\n", "nested too deeply"),
    (b'{"a":' * 10000 + b"1" + b"}" * 10000 + b"\n", "nested too deeply"),
    (b"\xff\xfe\x00\x01garbage\n", "non-ASCII byte 0xff at column 1"),
    (b"x" * 200_000 + b"\n", "longer than 65536 bytes"),
    (b"\x00\x01\x02\n", "bad JSON"),
])
def test_a_bad_line_is_reported_with_its_number_not_raised(tmp_path, bad, why):
    path = tmp_path / "audit.jsonl"
    path.write_bytes(_first_line(tmp_path) + bad + _first_line(tmp_path))
    rep = verify_log(path, anchor=False)
    assert not rep.ok and rep.first_bad_line == 2 and why in rep.why and rep.lines == 3
    s = summarise_log(path)
    assert s.bad_lines == 1 and s.records == 2


def test_a_record_with_evidence_too_deep_to_hash_is_reported(tmp_path):
    path = tmp_path / "audit.jsonl"
    deep = {"evidence": json.loads("[" * 900 + "]" * 900)}
    line = dict(json.loads(_first_line(tmp_path)), **deep)
    path.write_text(json.dumps(line) + "\n")
    rep = verify_log(path, anchor=False)
    assert not rep.ok and rep.first_bad_line == 1


# --- files that are not regular files -------------------------------------------------------------------

@pytest.mark.parametrize("device", ["/dev/full", "/dev/zero", "/dev/null"])
def test_a_device_is_refused_as_an_audit_log_without_reading_it(device):
    if not Path(device).exists():
        pytest.skip(f"no {device}")
    with pytest.raises(AuditWriteError, match="regular file, not a character device") as exc:
        AuditLog(device)
    assert "\n" not in str(exc.value)
    with pytest.raises(G2NavError, match="not a regular file"):
        check_audit_file(device)
    assert not verify_log(device).ok and verify_log(device).unreadable


def test_a_pipe_is_refused_as_an_audit_log_without_blocking(tmp_path):
    import os

    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    with pytest.raises(AuditWriteError, match="regular file, not a pipe"):
        AuditLog(fifo)


# --- a full disk ------------------------------------------------------------------------------------------

class ShortWrites:
    """``_write_bytes`` replacement: write only ``keep`` bytes and report them (a short write)."""

    def __init__(self, log: AuditLog, keep: int = 7) -> None:
        self.real, self.keep, self.on = log._write_bytes, keep, True

    def __call__(self, data):
        if self.on:
            return self.real(data[: self.keep])
        return self.real(data)


def test_a_short_write_is_cut_back_so_the_file_always_ends_in_a_whole_line(tmp_path):
    path = tmp_path / "audit.jsonl"
    log = AuditLog(path)
    log.write(rec(0.0))
    size = path.stat().st_size
    log._write_bytes = ShortWrites(log)  # type: ignore[method-assign]
    with pytest.raises(AuditWriteError, match="short write"):
        log.write(rec(0.1))
    assert path.stat().st_size == size and path.read_bytes().endswith(b"\n")
    assert verify_log(path, anchor=False).ok
    log._write_bytes.on = False
    log.close()
    assert verify_log(path).ok and verify_log(path).lines == 2


def test_the_queue_is_bounded_drops_pass_records_first_and_says_so(tmp_path):
    path = tmp_path / "audit.jsonl"
    log = AuditLog(path, queue_limit=4)
    log.write(rec(0.0))
    disk = FlakyDisk(log, failures=10**6)
    log._write_bytes = disk  # type: ignore[method-assign]
    kinds = [Action.PASS, Action.BRAKE, Action.PASS, Action.PASS, Action.STOP, Action.PASS, Action.BRAKE]
    msg = ""
    for i, a in enumerate(kinds):
        with pytest.raises(AuditWriteError) as exc:
            log.write(rec(0.1 * (i + 1), action=a))
        msg = str(exc.value)
    assert len(log.pending) == 4 and log.dropped == 3
    assert [r["action"] for r in log.pending] == ["BRAKE", "STOP", "PASS", "BRAKE"]  # the oldest PASS went
    assert "4 record(s) pending, 3 dropped" in msg  # the true length, not "1 pending"
    disk.failures = 0
    log.close()
    read = [json.loads(line) for line in lines_of(path)]
    marker = read[1]
    assert marker["guard"] == "audit" and marker["reason"] == "audit_records_dropped"
    assert marker["evidence"] == {"dropped": 3, "dropped_interventions": 0, "queue_limit": 4}
    assert [r["action"] for r in read[2:]] == ["BRAKE", "STOP", "PASS", "BRAKE"]
    assert verify_log(path).ok
    assert summarise_log(path).intervention_cycles == 4  # the audit's own record is not a guard's


def test_closing_a_log_that_cannot_be_written_marks_it_ended_by_a_write_failure(tmp_path):
    from guards.audit import read_anchor

    path = tmp_path / "audit.jsonl"
    log = AuditLog(path)
    log.write(rec(0.0))
    log._write_bytes = FlakyDisk(log, failures=10**6, partial=12)  # type: ignore[method-assign]
    for i in range(3):
        with pytest.raises(AuditWriteError):
            log.write(rec(0.1 * (i + 1)))
    with pytest.raises(AuditWriteError, match="ended by a write failure: 3 record.s. not written.*marked in the anchor"):
        log.close()
    assert path.read_bytes().endswith(b"\n") and len(lines_of(path)) == 1
    a = read_anchor(Path(str(path) + ".anchor"), None)
    assert (a.records, a.ended, a.unwritten) == (1, "write_failure", 3)
    rep = verify_log(path)
    assert rep.ok and "ENDED BY A WRITE FAILURE" in rep.summary()


def test_a_final_record_marks_the_failure_when_it_can_still_be_written(tmp_path):
    path = tmp_path / "audit.jsonl"
    log = AuditLog(path)
    log.write(rec(0.0))
    big = rec(0.1, evidence_blob="x" * 4000)
    real = log._write_bytes

    def no_room_for_big_lines(data):
        if len(data) > 1000:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(data)

    log._write_bytes = no_room_for_big_lines  # type: ignore[method-assign]
    with pytest.raises(AuditWriteError):
        log.write(big)
    with pytest.raises(AuditWriteError, match="marked in a final record and the anchor"):
        log.close()
    last = json.loads(lines_of(path)[-1])
    assert last["reason"] == "audit_log_ended_by_write_failure" and last["evidence"]["unwritten"] == 1
    assert verify_log(path).ok


def test_the_stack_stays_stopped_while_the_log_cannot_be_written_and_reports_the_true_queue(tmp_path):
    from g2nav_safe.pipeline import ControlStack
    from tests.test_pipeline import cycle_input

    path = tmp_path / "audit.jsonl"
    log = AuditLog(path)
    stack = ControlStack(audit=log)
    disk = FlakyDisk(log, failures=10**6)
    log._write_bytes = disk  # type: ignore[method-assign]
    outs = [stack.step(cycle_input(0.1 * k, measured=Twist2D(0.5, 0.0))) for k in range(5)]
    assert all(o.audit_error is not None and o.command == Twist2D(0.0, 0.0, 0.0) for o in outs)
    assert f"{len(log.pending)} record(s) pending" in outs[-1].audit_error
    assert len(stack._pending) == 0  # the log owns the queue: nothing is kept twice or lost silently
    disk.failures = 0
    stack.step(cycle_input(0.6, measured=Twist2D(0.0, 0.0)))
    log.close()
    assert log.pending == [] and verify_log(path).ok


FILE_SIZE_LIMIT_SCRIPT = r"""
import json, resource, signal, sys
from guards.audit import AuditLog, make_record
from g2nav_safe.errors import AuditWriteError
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit then fails (EFBIG) or is cut short
resource.setrlimit(resource.RLIMIT_FSIZE, (3000, resource.RLIM_INFINITY))
log = AuditLog(sys.argv[1])
failures = 0
for i in range(40):
    try:
        log.write(make_record(0.1 * i, i, "reflex", "BRAKE", "x", None, None, {"i": i}))
    except AuditWriteError:
        failures += 1
try:
    log.close()
    print(json.dumps({"failures": failures, "close": "ok"}))
except AuditWriteError as exc:
    print(json.dumps({"failures": failures, "close": str(exc)}))
"""


def test_a_real_file_size_limit_leaves_whole_lines_and_an_anchor_that_says_so(tmp_path):
    """The kernel's own short writes and EFBIG (RLIMIT_FSIZE, in a child process), not a stand-in."""
    import subprocess
    import sys

    from guards.audit import read_anchor

    path = tmp_path / "audit.jsonl"
    res = subprocess.run([sys.executable, "-c", FILE_SIZE_LIMIT_SCRIPT, str(path)], capture_output=True,
                         text=True, timeout=120, check=False)
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert out["failures"] > 0 and "ended by a write failure" in out["close"]
    data = path.read_bytes()
    assert len(data) <= 3000 and data.endswith(b"\n")
    n = len(data.splitlines())
    a = read_anchor(Path(str(path) + ".anchor"), None)
    assert (a.records, a.ended) == (n, "write_failure") and a.unwritten > 0
    rep = verify_log(path)
    assert rep.ok and rep.lines == n and "ENDED BY A WRITE FAILURE" in rep.summary()


class _RaisingSink:
    """A sink with a bug: ``write`` raises something other than ``AuditWriteError``."""

    def __init__(self) -> None:
        self.calls = 0

    def write(self, record):
        self.calls += 1
        raise ValueError("sink bug")


def test_a_sink_that_raises_anything_stops_the_robot_instead_of_escaping_the_stack():
    from g2nav_safe.pipeline import ControlStack
    from tests.test_pipeline import cycle_input

    sink = _RaisingSink()
    stack = ControlStack(audit=sink)
    out = stack.step(cycle_input(0.0, measured=Twist2D(0.5, 0.0)))  # documented never to raise
    assert out.command == Twist2D(0.0, 0.0, 0.0) and "ValueError: sink bug" in out.audit_error
    assert len(stack._pending) > 0 and sink.calls == 1
