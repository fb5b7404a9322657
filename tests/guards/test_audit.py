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


def test_an_empty_log_verifies(tmp_path):
    path = tmp_path / "audit.jsonl"
    path.write_text("")
    assert verify_log(path).ok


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
        make_record(0.0, 1, "input", Action.STOP, Reason.NO_POINTS, None, None),       # run 2, cycle 1
    ]:
        sink.write(r)
    s = summarise_records(sink.records)
    assert s.records == 8 and s.runs == 2
    assert s.intervention_cycles == 3  # run 1: cycles 2 and 3; run 2: cycle 1
    assert set(NOT_GUARDS) == {"planner", "pipeline"}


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
