"""``g2nav-safe run --audit`` / ``audit --verify``: keyed logs, the anchor, bad lines, devices, a full disk."""

from __future__ import annotations

import errno
import json
import os
from pathlib import Path

import pytest

from g2nav_safe.cli import main
from guards.audit import ZERO_HASH, canonical_json, record_hash

KEY = b"cli-test-key-0123456789abcdef"
RUN = ["run", "--scenario", "step-in", "--seed", "0", "--planner", "straight", "--quiet"]


def key_file(d: Path, content: bytes = KEY, mode: int = 0o600) -> Path:
    k = d / "audit.key"
    k.write_bytes(content + b"\n")
    k.chmod(mode)
    return k


@pytest.fixture(scope="module")
def keyed_run(tmp_path_factory) -> tuple[Path, Path, str]:
    """A keyed audit log of one run (the reflex guard intervenes), its key file and the run's output."""
    d = tmp_path_factory.mktemp("keyed")
    k = key_file(d)
    log = d / "run.jsonl"
    cap = d / "out.txt"
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main([*RUN, "--audit", str(log), "--audit-key-file", str(k)]) == 0
    cap.write_text(buf.getvalue())
    return log, k, buf.getvalue()


def lines(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def reseal(records: list[dict]) -> str:
    """A forger without the key: rewrite records and recompute every hash and link."""
    out, prev = [], ZERO_HASH
    for i, r in enumerate(records):
        body = {k: v for k, v in r.items() if k != "hash"}
        body["seq"], body["prev"] = i, prev
        body["hash"] = prev = record_hash(body)
        out.append(canonical_json(body) + "\n")
    return "".join(out)


def test_a_keyed_run_prints_its_anchor_and_verifies_with_its_key(keyed_run, capsys):
    log, k, out = keyed_run
    recs = lines(log)
    assert all(r["mac"] == "hmac-sha256" for r in recs) and any(r["action"] != "PASS" for r in recs)
    assert f"audit anchor: {len(recs)} records, last hash {recs[-1]['hash']}" in out
    assert f"--key-file {k}" in out
    assert KEY not in log.read_bytes() and KEY not in Path(f"{log}.anchor").read_bytes()
    assert main(["audit", "--verify", "--key-file", str(k), str(log)]) == 0
    said = capsys.readouterr().out
    assert said.startswith(f"OK: {len(recs)} lines") and "keyed (HMAC-SHA256)" in said and "anchor matches" in said


@pytest.mark.parametrize("forgery", ["rewritten to PASS", "interventions removed"])
def test_a_forged_keyed_log_fails_verification(keyed_run, tmp_path, capsys, forgery):
    log, k, _ = keyed_run
    recs = lines(log)
    if forgery == "rewritten to PASS":
        forged = [dict(r, action="PASS") for r in recs]
    else:
        forged = [r for r in recs if r["action"] == "PASS" and r["guard"] != "reflex"]
    bad = tmp_path / "forged.jsonl"
    bad.write_text(reseal([{k_: v for k_, v in r.items() if k_ not in ("mac", "key_id")} for r in forged]))
    assert main(["audit", "--verify", "--key-file", str(k), str(bad)]) == 1
    assert "BROKEN at line 1: not keyed" in capsys.readouterr().out
    bad.write_text(reseal(forged))  # keeping the mac fields: the MAC does not match
    assert main(["audit", "--verify", "--key-file", str(k), str(bad)]) == 1
    assert "MAC mismatch" in capsys.readouterr().out


def test_a_keyed_log_without_its_key_is_a_one_line_usage_error(keyed_run, capsys, monkeypatch):
    monkeypatch.delenv("G2NAV_AUDIT_KEY", raising=False)
    log, _, _ = keyed_run
    assert main(["audit", "--verify", str(log)]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.startswith("error: --key-file: expected the key the log was written with")
    assert len(err.strip().splitlines()) == 1


def test_the_key_can_come_from_the_environment(keyed_run, capsys, monkeypatch):
    log, _, _ = keyed_run
    monkeypatch.setenv("G2NAV_AUDIT_KEY", KEY.decode())
    assert main(["audit", "--verify", str(log)]) == 0
    assert "keyed (HMAC-SHA256)" in capsys.readouterr().out


def test_an_unkeyed_log_says_it_protects_only_against_accidents(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("G2NAV_AUDIT_KEY", raising=False)
    log = tmp_path / "plain.jsonl"
    log.write_text(reseal([{"time_s": 0.0, "cycle": 1, "guard": "reflex", "action": "BRAKE", "reason": "x",
                            "state_change": True, "cmd_in": {}, "cmd_out": {}, "evidence": {}, "schema": 1}]))
    assert main(["audit", "--verify", str(log)]) == 0
    out = capsys.readouterr().out
    assert "unkeyed: integrity only against accidents" in out and "no anchor" in out


def test_removing_the_last_lines_of_a_run_log_is_detected(keyed_run, tmp_path, capsys):
    log, k, _ = keyed_run
    cut = tmp_path / "cut.jsonl"
    text = log.read_text().splitlines(keepends=True)
    cut.write_text("".join(text[:-2]))
    anchor = tmp_path / "cut.jsonl.anchor"
    anchor.write_bytes(Path(f"{log}.anchor").read_bytes())
    assert main(["audit", "--verify", "--key-file", str(k), str(cut)]) == 1
    assert "truncated" in capsys.readouterr().out
    cut.write_text("")  # everything removed: an empty log verifies only with a matching anchor
    assert main(["audit", "--verify", "--key-file", str(k), str(cut)]) == 1
    assert "truncated" in capsys.readouterr().out
    anchor.unlink()
    assert main(["audit", "--verify", "--key-file", str(k), str(cut)]) == 2
    assert "empty" in capsys.readouterr().err
    other = tmp_path / "elsewhere.anchor"  # --anchor: the anchor kept elsewhere
    other.write_bytes(Path(f"{log}.anchor").read_bytes())
    cut.write_text("".join(text[:-1]))
    assert main(["audit", "--verify", "--key-file", str(k), "--anchor", str(other), str(cut)]) == 1
    assert main(["audit", "--verify", "--key-file", str(k), "--anchor", str(tmp_path / "no"), str(cut)]) == 2


@pytest.mark.parametrize("content, mode, why", [
    (KEY, 0o644, "mode 0644"),
    (b"", 0o600, "empty"),
])
def test_run_refuses_a_bad_key_file_in_one_line_before_running(tmp_path, capsys, content, mode, why):
    k = key_file(tmp_path, content, mode)
    log = tmp_path / "a.jsonl"
    assert main([*RUN, "--audit", str(log), "--audit-key-file", str(k)]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.startswith("error: --audit-key-file:") and why in err
    assert len(err.strip().splitlines()) == 1 and not log.exists()
    assert main([*RUN, "--audit-key-file", str(k)]) == 2
    assert "--audit FILE as well" in capsys.readouterr().err


@pytest.mark.parametrize("bad, why", [
    (b'{"schema":1,"x":NaN}', "NaN"),
    (b"[" * 30000 + b"]" * 30000, "nested too deeply"),
    (b"\x89PNG\r\x1a\x00\x00", "non-ASCII"),
    (b"1" * 300_000, "longer than"),
])
def test_audit_reports_a_bad_line_instead_of_a_traceback(keyed_run, tmp_path, capsys, bad, why):
    log, k, _ = keyed_run
    text = log.read_bytes().splitlines(keepends=True)
    damaged = tmp_path / "damaged.jsonl"
    damaged.write_bytes(text[0] + bad + b"\n" + b"".join(text[1:]))
    assert main(["audit", "--verify", "--key-file", str(k), str(damaged)]) == 1
    out = capsys.readouterr().out
    assert out.startswith("BROKEN at line 2:") and why in out
    assert main(["audit", str(damaged)]) == 0
    assert "unreadable lines     1" in capsys.readouterr().out


@pytest.mark.parametrize("device", ["/dev/full", "/dev/zero"])
def test_a_device_as_the_audit_log_is_refused_in_one_line(capsys, device):
    if not Path(device).exists():
        pytest.skip(f"no {device}")
    assert main([*RUN, "--audit", device]) == 2
    out, err = capsys.readouterr()
    assert out == "" and len(err.strip().splitlines()) == 1
    assert "regular file, not a character device" in err and device in err
    for args in (["audit", device], ["audit", "--verify", device]):
        assert main(args) == 2
        assert "not a regular file" in capsys.readouterr().err


def test_a_disk_full_mid_run_stops_the_robot_writes_the_metrics_and_ends_the_log_cleanly(
        tmp_path, capsys, monkeypatch, caplog):
    log, metrics = tmp_path / "full.jsonl", tmp_path / "m.json"
    real_write = os.write
    state = {"writes": 0}

    def disk_fills_after_3_records(fd, data):
        try:
            target = os.readlink(f"/proc/self/fd/{fd}")
        except OSError:
            target = ""
        if target == str(log):
            state["writes"] += 1
            if state["writes"] > 3:
                real_write(fd, bytes(data[:10]))  # part of the line reaches the disk, then it is full
                raise OSError(errno.ENOSPC, "No space left on device")
        return real_write(fd, data)

    monkeypatch.setattr(os, "write", disk_fills_after_3_records)
    rc = main([*RUN, "--audit", str(log), "--json", str(metrics)])
    monkeypatch.setattr(os, "write", real_write)
    out, err = capsys.readouterr()
    assert rc == 2
    m = json.loads(metrics.read_text())  # the metrics are written regardless
    assert m["termination"] == "error" and m["success"] is False and m["collisions"] == 0
    assert "termination" in out and "audit anchor: 3 records" in out
    assert err.count("ended by a write failure") == 1 and "not written" in err
    said_once = [r for r in caplog.records if "audit log not writable" in r.getMessage()]
    assert len(said_once) == 1  # logged when it starts, not every cycle
    assert log.read_bytes().endswith(b"\n") and len(log.read_text().splitlines()) == 3
    assert main(["audit", "--verify", str(log)]) == 0
    said = capsys.readouterr().out
    assert said.startswith("OK: 3 lines") and "ENDED BY A WRITE FAILURE" in said
