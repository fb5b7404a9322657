"""Audit records: hash-chained JSON lines, their log, verification and summary.

A record is one JSON object per line::

    {"schema": 1, "seq": n, "time_s": ..., "cycle": ..., "guard": "reflex",
     "action": "BRAKE", "reason": "unregistered_points_in_zone", "state_change": true,
     "cmd_in": {"v": .., "omega": .., "vy": ..}, "cmd_out": {...}, "evidence": {...},
     "prev": "<hash of the previous line, or 64 zeros>", "hash": "<sha256 hex>"}

``hash`` is the SHA-256 of the canonical JSON (``sort_keys=True``,
``separators=(',', ':')``, ASCII) of the record without ``hash``; ``prev`` is
the previous line's ``hash`` (64 zeros for the first line) and ``seq`` counts
from 0. So an edited line fails its own hash, and a removed, inserted or
reordered line breaks the chain at the first line after the change. Removing
lines from the *end* of a log cannot be detected from the log alone: keep the
last hash (``VerifyReport.last_hash``) elsewhere if that matters.

Values in ``evidence`` and the commands are made JSON-safe: numpy scalars
become Python numbers, small arrays lists, other objects their ``str``, and
non-finite floats the strings ``"inf"``, ``"-inf"`` and ``"nan"`` (JSON has no
such numbers, and ``null`` would lose which one it was).

Producers (the guard chain, the pipeline) make unsealed records with
:func:`make_record`; a sink (:class:`AuditLog`, :class:`MemoryAuditSink`)
seals them (``schema``, ``seq``, ``prev``, ``hash``) when writing.
"""

from __future__ import annotations

import enum
import hashlib
import json
import logging
import math
import os
from collections import Counter
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple, Self

import numpy as np

from g2nav_safe.errors import AuditVerifyError, AuditWriteError, InputError
from g2nav_safe.types import Twist2D

logger = logging.getLogger(__name__)

__all__ = [
    "SCHEMA",
    "ZERO_HASH",
    "AuditLog",
    "AuditSummary",
    "Intervention",
    "MemoryAuditSink",
    "VerifyReport",
    "canonical_json",
    "check_audit_file",
    "format_summary",
    "json_safe",
    "make_record",
    "pipeline_record",
    "record_hash",
    "summarise_log",
    "summarise_records",
    "verify_lines",
    "verify_log",
]

SCHEMA = 1
ZERO_HASH = "0" * 64
_FIELDS = ("schema", "seq", "time_s", "cycle", "guard", "action", "reason", "state_change", "cmd_in",
           "cmd_out", "evidence", "prev", "hash")
#: record sources that are not guard decisions: the planner's state (no plan, fallback) and the
#: pipeline's own fail-closed stops (cycle errors); they are not counted as intervention cycles
NOT_GUARDS = ("planner", "pipeline")


# --- values and hashing ----------------------------------------------------------------------------

def json_safe(value: Any) -> Any:
    """``value`` as plain JSON data (see the module docstring for the rules)."""
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, enum.Enum):
        return json_safe(value.value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        f = float(value)
        if math.isnan(f):
            return "nan"
        if math.isinf(f):
            return "inf" if f > 0 else "-inf"
        return f
    if isinstance(value, Twist2D):
        return {"v": json_safe(value.v), "omega": json_safe(value.omega), "vy": json_safe(value.vy)}
    if isinstance(value, Mapping):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    return str(value)


def canonical_json(obj: Any) -> str:
    """The canonical JSON text the hashes are computed over."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False)


def record_hash(record: Mapping[str, Any]) -> str:
    """SHA-256 hex of the canonical JSON of ``record`` without its ``hash`` field."""
    body = {k: v for k, v in record.items() if k != "hash"}
    return hashlib.sha256(canonical_json(body).encode("ascii")).hexdigest()


def _twist_dict(cmd: Any) -> dict[str, Any]:
    if isinstance(cmd, Mapping):
        return {k: json_safe(cmd.get(k, 0.0)) for k in ("v", "omega", "vy")}
    if cmd is None:
        return {"v": 0.0, "omega": 0.0, "vy": 0.0}
    return {"v": json_safe(getattr(cmd, "v", "nan")), "omega": json_safe(getattr(cmd, "omega", "nan")),
            "vy": json_safe(getattr(cmd, "vy", 0.0))}


def make_record(time_s: float, cycle: int, guard: str, action: Any, reason: Any, cmd_in: Any, cmd_out: Any,
                evidence: Mapping[str, Any] | None = None, state_change: bool = True) -> dict[str, Any]:
    """An unsealed audit record (JSON-safe), ready for a sink's ``write``.

    Args:
        time_s: cycle time [s].
        cycle: cycle counter.
        guard: who decided (a guard name, ``"planner"``, ``"pipeline"``).
        action: an :class:`~guards.base.Action` (written by name) or a string.
        reason: a :class:`~guards.base.Reason` (written by value) or a string.
        cmd_in, cmd_out: commands (:class:`Twist2D` or mappings with v, omega, vy).
        evidence: small mapping of numbers/strings.
        state_change: whether this record marks a change of the guard's state.
    """
    action_name = action.name if isinstance(action, enum.Enum) else str(action)
    reason_value = reason.value if isinstance(reason, enum.Enum) else str(reason)
    return {"time_s": json_safe(time_s), "cycle": json_safe(cycle), "guard": str(guard),
            "action": action_name, "reason": reason_value, "state_change": bool(state_change),
            "cmd_in": _twist_dict(cmd_in), "cmd_out": _twist_dict(cmd_out),
            "evidence": json_safe(dict(evidence or {}))}


pipeline_record = make_record
"""Alias of :func:`make_record` for records the pipeline writes itself (planner fallback, cycle errors)."""


class _Chain:
    """Seals records: assigns ``schema``, ``seq``, ``prev`` and ``hash``."""

    def __init__(self, last_hash: str = ZERO_HASH, next_seq: int = 0) -> None:
        self.last_hash = last_hash
        self.next_seq = next_seq

    def seal(self, record: Mapping[str, Any]) -> tuple[dict[str, Any], str]:
        body = {k: json_safe(v) for k, v in record.items() if k not in ("schema", "seq", "prev", "hash")}
        body["schema"] = SCHEMA
        body["seq"] = self.next_seq
        body["prev"] = self.last_hash
        sealed = dict(body)
        sealed["hash"] = record_hash(body)
        self.last_hash = sealed["hash"]
        self.next_seq += 1
        return sealed, canonical_json(sealed) + "\n"


# --- sinks -----------------------------------------------------------------------------------------

class MemoryAuditSink:
    """An in-memory audit sink (tests, the simulator): same ``write`` as :class:`AuditLog`.

    Attributes:
        records: the sealed records, in order.
        lines: their JSON lines (each ending in a newline), as a file would hold them.
    """

    def __init__(self) -> None:
        self._chain = _Chain()
        self.records: list[dict[str, Any]] = []
        self.lines: list[str] = []

    def write(self, record: Mapping[str, Any]) -> dict[str, Any]:
        """Seal and keep ``record``; returns the sealed record."""
        sealed, line = self._chain.seal(record)
        self.records.append(sealed)
        self.lines.append(line)
        return sealed

    def verify(self) -> VerifyReport:
        return verify_lines(self.lines)

    def close(self) -> None:
        """Nothing to release."""


class AuditLog:
    """Append-only, hash-chained JSON-lines audit log on disk.

    Opening an existing log continues its chain (the last line's hash and seq).
    Each record is written with one ``os.write`` and so reaches the OS at once
    (``fsync=True`` also forces it to the disk, at a cost).

    Failure handling: an ``OSError`` while writing becomes
    :class:`~g2nav_safe.errors.AuditWriteError` (the pipeline stops the robot on
    it). The record is already sealed and stays in :attr:`pending`; every later
    ``write`` first retries the pending records in order, so nothing is lost or
    reordered while the process lives. Writing a record object that is still
    pending is a retry, not a new record (the pipeline retries its own queue).
    A partly written line is cut off before the retry.

    Raises (constructor):
        AuditWriteError: the file cannot be opened for appending.
        AuditVerifyError: the existing file's last line is not a sealed record
            (e.g. cut short by a crash), so its chain cannot be continued.
    """

    def __init__(self, path: str | os.PathLike[str], fsync: bool = False) -> None:
        self.path = Path(path)
        self.fsync = fsync
        self._pending: list[tuple[Mapping[str, Any], dict[str, Any], bytes]] = []
        last_hash, next_seq, needs_newline = self._read_tail()
        self._chain = _Chain(last_hash, next_seq)
        try:
            self._fd: int | None = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
            self._size = os.fstat(self._fd).st_size
        except OSError as exc:
            raise AuditWriteError(exc.errno, f"cannot open audit log for appending: {exc.strerror}",
                                  str(self.path)) from exc
        self._dirty = False
        if needs_newline:  # the last record lacks its newline: end it before appending
            try:
                self._write_line(b"\n")
            except OSError as exc:
                os.close(self._fd)
                raise AuditWriteError(exc.errno, f"cannot append to audit log: {exc.strerror}",
                                      str(self.path)) from exc

    def _read_tail(self) -> tuple[str, int, bool]:
        """``(last hash, next seq, file lacks a final newline)`` of an existing log."""
        try:
            with open(self.path, "rb") as fh:
                last, n = b"", 0
                for raw in fh:
                    n += 1
                    if raw.strip():
                        last = raw
        except FileNotFoundError:
            return ZERO_HASH, 0, False
        except OSError as exc:
            if isinstance(exc, IsADirectoryError):
                raise AuditWriteError(exc.errno, f"audit log path is a directory: {exc.strerror}",
                                      str(self.path)) from exc
            raise AuditWriteError(exc.errno, f"cannot read existing audit log: {exc.strerror}",
                                  str(self.path)) from exc
        if n == 0 or not last:
            return ZERO_HASH, 0, False
        try:
            rec = json.loads(last)
            h, seq = rec["hash"], rec["seq"]
            if not (isinstance(h, str) and len(h) == 64 and isinstance(seq, int)):
                raise ValueError("bad hash or seq")
        except (ValueError, KeyError, TypeError) as exc:
            raise AuditVerifyError(n, f"last line of {self.path} is not a sealed audit record ({exc}); "
                                      "move the file aside to start a new log") from exc
        return h, seq + 1, not last.endswith(b"\n")

    @property
    def pending(self) -> list[dict[str, Any]]:
        """Sealed records not yet on disk (oldest first)."""
        return [sealed for _, sealed, _ in self._pending]

    def write(self, record: Mapping[str, Any]) -> dict[str, Any]:
        """Seal ``record`` and append it (after any pending ones).

        Returns:
            The sealed record.

        Raises:
            AuditWriteError: the log could not be written; the record is kept
                in :attr:`pending` and retried by the next ``write``/``flush``.
        """
        for source, sealed, _ in self._pending:
            if source is record:  # a caller retrying what failed: do not log it twice
                self.flush()
                return sealed
        sealed, line = self._chain.seal(record)
        self._pending.append((record, sealed, line.encode("ascii")))
        self.flush()
        return sealed

    def flush(self) -> None:
        """Write the pending records, in order.

        Raises:
            AuditWriteError: a write failed; what remains stays pending.
        """
        if self._fd is None:
            raise AuditWriteError(f"audit log {self.path} is closed; {len(self._pending)} record(s) pending")
        while self._pending:
            data = self._pending[0][2]
            try:
                self._write_line(data)
            except OSError as exc:
                self._dirty = True
                raise AuditWriteError(exc.errno, f"audit log write failed, {len(self._pending)} record(s) "
                                                 f"pending: {exc.strerror or exc}", str(self.path)) from exc
            self._pending.pop(0)

    def _write_line(self, data: bytes) -> None:
        if self._fd is None:
            raise AuditWriteError(f"audit log {self.path} is closed")
        if self._dirty:  # a failed write may have left part of a line: cut it off
            os.ftruncate(self._fd, self._size)
            self._dirty = False
        view = memoryview(data)
        while view:
            n = self._write_bytes(view)
            view = view[n:]
        if self.fsync:
            os.fsync(self._fd)
        self._size += len(data)

    def _write_bytes(self, data: memoryview) -> int:
        """One ``os.write`` (a seam for tests that simulate a full disk)."""
        if self._fd is None:
            raise AuditWriteError(f"audit log {self.path} is closed")
        return os.write(self._fd, data)

    def close(self) -> None:
        """Try the pending records once more and close the file.

        Raises:
            AuditWriteError: records are still pending (the file is closed anyway).
        """
        if self._fd is None:
            return
        try:
            if self._pending:
                self.flush()
        finally:
            os.close(self._fd)
            self._fd = None
            if self._pending:
                logger.error("audit log %s closed with %d unwritten record(s)", self.path, len(self.pending))

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# --- verification ----------------------------------------------------------------------------------

class VerifyReport(NamedTuple):
    """Outcome of :func:`verify_log`.

    Attributes:
        ok: every line is a sealed record and the chain is unbroken.
        lines: number of lines in the log.
        first_bad_line: 1-based number of the first bad line (``None`` if ok).
        why: what is wrong with it (``""`` if ok).
        last_hash: hash of the last good line before the first bad one (the
            log's last hash when ok); keep it to detect truncation later.
    """

    ok: bool
    lines: int
    first_bad_line: int | None
    why: str
    last_hash: str = ZERO_HASH

    def raise_if_bad(self) -> None:
        """Raise :class:`~g2nav_safe.errors.AuditVerifyError` if not ok."""
        if not self.ok:
            raise AuditVerifyError(self.first_bad_line or 0, self.why)


def _check_line(text: str, expected_prev: str, expected_seq: int) -> tuple[str, dict[str, Any] | None]:
    """``("", record)`` if the line is the expected next record, else ``(why, None)``."""
    if not text.strip():
        return "empty line", None
    try:
        rec = json.loads(text)
    except ValueError as exc:
        return f"bad JSON ({exc.msg})", None
    if not isinstance(rec, dict):
        return "not a JSON object", None
    if rec.get("schema") != SCHEMA:
        return f"wrong schema {rec.get('schema')!r} (expected {SCHEMA})", None
    missing = [k for k in _FIELDS if k not in rec]
    if missing:
        return "missing field(s) " + ", ".join(missing), None
    if record_hash(rec) != rec["hash"]:
        return "hash mismatch: the line was edited", None
    if rec["prev"] != expected_prev:
        if expected_seq == 0:
            return ("chain break: the first line does not start the chain "
                    "(lines removed from the start?)"), None
        return "chain break: prev is not the previous line's hash (line removed, inserted or reordered)", None
    if rec["seq"] != expected_seq:
        return f"seq {rec['seq']!r}, expected {expected_seq} (line removed or reordered)", None
    return "", rec


def verify_lines(lines: Iterable[str]) -> VerifyReport:
    """Verify an iterable of JSON lines (see :func:`verify_log`)."""
    prev, seq, n = ZERO_HASH, 0, 0
    bad: tuple[int, str] | None = None
    for text in lines:
        n += 1
        if bad is not None:
            continue
        why, rec = _check_line(text, prev, seq)
        if rec is None:
            bad = (n, why)
            continue
        prev, seq = rec["hash"], seq + 1
    if bad is None:
        return VerifyReport(True, n, None, "", prev)
    return VerifyReport(False, n, bad[0], bad[1], prev)


def _iter_lines(path: str | os.PathLike[str]) -> Iterator[str]:
    with open(path, "r", encoding="utf-8", errors="replace", newline="\n") as fh:
        for line in fh:
            yield line.rstrip("\n")


def verify_log(path: str | os.PathLike[str]) -> VerifyReport:
    """Check every line of an audit log and its hash chain.

    Detects edited lines (hash), removed / inserted / reordered lines (``prev``
    chain and ``seq``), bad JSON and wrong schema, and reports the first bad
    line (1-based). An unreadable file is reported as not ok with
    ``first_bad_line`` ``None``. Truncation at the end is not detectable from
    the file alone (compare ``last_hash`` with a value kept elsewhere).
    """
    try:
        return verify_lines(_iter_lines(path))
    except OSError as exc:
        return VerifyReport(False, 0, None, f"cannot read {path}: {exc.strerror or exc}")


_WHAT = "an audit log: JSON lines of sealed records (as written by g2nav-safe run --audit FILE)"


def check_audit_file(path: str | os.PathLike[str]) -> None:
    """Refuse what is not an audit log at all, before verifying or summarising it.

    A file that starts with a sealed record passes (a damaged line further on is
    for :func:`verify_log` to report).

    Raises:
        InputError: naming the file when it does not exist, is a directory or is
            unreadable, is empty, or its first non-blank line is not an audit record.
    """
    field_ = f"audit log {os.fspath(path)}"
    try:
        with open(path, "r", encoding="utf-8", errors="replace", newline="\n") as fh:
            first, n = None, 0
            for line in fh:
                n += 1
                if line.strip():
                    first = line
                    break
    except FileNotFoundError:
        raise InputError(field_, _WHAT, "no such file") from None
    except IsADirectoryError:
        raise InputError(field_, _WHAT, "it is a directory") from None
    except OSError as exc:
        raise InputError(field_, _WHAT, f"cannot read it: {exc.strerror or exc}") from None
    if first is None:
        raise InputError(field_, _WHAT, "the file is empty: no records" if n == 0 else "only blank lines")
    try:
        rec = json.loads(first)
    except ValueError:
        raise InputError(field_, _WHAT, f"line {n} is not JSON: not an audit log") from None
    if not isinstance(rec, dict) or not {"schema", "hash", "guard", "action"} <= set(rec):
        raise InputError(field_, _WHAT, f"line {n} is JSON but not an audit record "
                                        "(no schema/hash/guard/action): not an audit log")


# --- summary ---------------------------------------------------------------------------------------

class Intervention(NamedTuple):
    """A stretch during which a guard did not PASS.

    Attributes:
        guard: the guard.
        start_s: time of its first non-PASS record [s].
        duration_s: until its next PASS state-change record, or the log's last record [s].
        reason: reason of the first record.
        closed: False if the log ended before the guard returned to PASS.
    """

    guard: str
    start_s: float
    duration_s: float
    reason: str
    closed: bool


@dataclass
class AuditSummary:
    """Counts and the longest intervention of an audit log.

    Attributes:
        records: every record (line) of the log: guard decisions, including the
            PASS records that mark a guard's return to PASS, and the planner's and
            pipeline's records (see :data:`NOT_GUARDS`).
        intervention_cycles: control cycles with at least one non-PASS record of a
            guard (not :data:`NOT_GUARDS`), i.e. cycles in which the guard chain or the
            CBF output filter did not PASS: the same count as the ``intervention_cycles``
            of ``g2nav-safe run``'s metrics for the episode the log was written by.
        stretches_by_guard: per guard, its intervention stretches: a stretch runs from
            a non-PASS record to the guard's next PASS state-change record.
        longest, longest_by_guard: the longest stretch, overall and per guard.
        runs: episodes in the log (a record earlier than the one before starts a new run).
    """

    records: int = 0
    bad_lines: int = 0
    by_guard: dict[str, int] = field(default_factory=dict)
    by_action: dict[str, int] = field(default_factory=dict)
    by_reason: dict[str, int] = field(default_factory=dict)
    first_time_s: float | None = None
    last_time_s: float | None = None
    longest: Intervention | None = None
    longest_by_guard: dict[str, Intervention] = field(default_factory=dict)
    stretches_by_guard: dict[str, int] = field(default_factory=dict)
    runs: int = 0
    intervention_cycles: int = 0


def _time(rec: Mapping[str, Any]) -> float | None:
    t = rec.get("time_s")
    return float(t) if isinstance(t, (int, float)) and not isinstance(t, bool) else None


def summarise_records(records: Iterable[Mapping[str, Any]], bad_lines: int = 0) -> AuditSummary:
    """Summarise sealed (or unsealed) records, in log order."""
    by_guard: Counter[str] = Counter()
    by_action: Counter[str] = Counter()
    by_reason: Counter[str] = Counter()
    n_interventions: Counter[str] = Counter()
    cycles: set[tuple[int, Any]] = set()
    open_: dict[str, tuple[float, str]] = {}
    longest: dict[str, Intervention] = {}
    first_t: float | None = None
    last_t: float | None = None
    prev_t: float | None = None
    n = 0
    runs = 0

    def close(guard: str, end_s: float, closed: bool) -> None:
        start, reason = open_.pop(guard)
        iv = Intervention(guard, start, max(0.0, end_s - start), reason, closed)
        if guard not in longest or iv.duration_s > longest[guard].duration_s:
            longest[guard] = iv

    for rec in records:
        n += 1
        guard, action, reason = str(rec.get("guard")), str(rec.get("action")), str(rec.get("reason"))
        by_guard[guard] += 1
        by_action[action] += 1
        by_reason[reason] += 1
        t = _time(rec)
        if t is None:
            continue
        if first_t is None:
            first_t = t
        last_t = t
        if prev_t is None or t < prev_t:  # time went back: a new run (e.g. the next demo episode)
            runs += 1
            for g in list(open_):
                close(g, prev_t if prev_t is not None else t, False)
        prev_t = t
        if action != "PASS":
            if guard not in NOT_GUARDS:
                cycles.add((runs, rec.get("cycle")))
            if guard not in open_:
                open_[guard] = (t, reason)
                n_interventions[guard] += 1
        elif rec.get("state_change") and guard in open_:
            close(guard, t, True)
    for guard in list(open_):
        close(guard, last_t if last_t is not None else open_[guard][0], False)
    best = max(longest.values(), key=lambda iv: iv.duration_s, default=None)
    return AuditSummary(records=n, bad_lines=bad_lines, by_guard=dict(by_guard), by_action=dict(by_action),
                        by_reason=dict(by_reason), first_time_s=first_t, last_time_s=last_t, longest=best,
                        longest_by_guard=longest, stretches_by_guard=dict(n_interventions), runs=runs,
                        intervention_cycles=len(cycles))


def summarise_log(path: str | os.PathLike[str]) -> AuditSummary:
    """Counts by guard, action and reason, intervention cycles, time span, and the longest stretch.

    An intervention stretch of a guard runs from a non-PASS record of that guard to its
    next PASS record marked ``state_change`` (or the log's last record, if it
    never returns to PASS). A record earlier than the one before it starts a
    new run (a log appended to by several episodes): interventions still open
    end at the last record of their run. ``first_time_s``/``last_time_s`` are
    the times of the first and last records in file order. Lines that are not JSON objects are skipped and
    counted in ``bad_lines``; use :func:`verify_log` for integrity.

    Raises:
        OSError: the file cannot be read.
    """
    bad = 0

    def records() -> Iterator[dict[str, Any]]:
        nonlocal bad
        for text in _iter_lines(path):
            try:
                rec = json.loads(text)
            except ValueError:
                bad += 1
                continue
            if isinstance(rec, dict):
                yield rec
            else:
                bad += 1

    summary = summarise_records(records())
    summary.bad_lines = bad
    return summary


def _fmt_t(t: float | None) -> str:
    return "-" if t is None else f"{t:.3f}"


def format_summary(summary: AuditSummary) -> str:
    """A readable plain-text table of an :class:`AuditSummary`.

    ``records`` counts every line; ``intervention cycles`` the cycles in which a guard
    did not PASS (the run metrics' ``intervention_cycles``); per guard, its records
    and its intervention stretches (non-PASS until its next PASS state change).
    """
    out = [(f"records              {summary.records}  (every line: guard decisions incl. returns to PASS, "
            "planner and pipeline records)"),
           f"intervention cycles  {summary.intervention_cycles}  (control cycles in which a guard did not PASS)",
           f"time span [s]        {_fmt_t(summary.first_time_s)} .. {_fmt_t(summary.last_time_s)}"
           + (f" ({summary.runs} runs: time restarts)" if summary.runs > 1 else "")]
    if summary.bad_lines:
        out.append(f"unreadable lines     {summary.bad_lines}")
    out.append("")
    head = f"{'guard':12s} {'records':>8s} {'stretches':>9s} {'longest [s]':>12s} {'from [s]':>10s}  reason"
    out += [head, "-" * len(head)]
    for guard in sorted(summary.by_guard):
        iv = summary.longest_by_guard.get(guard)
        if iv is None:
            out.append(f"{guard:12s} {summary.by_guard[guard]:8d} {0:9d} {'-':>12s} {'-':>10s}  -")
        else:
            mark = "" if iv.closed else " (until end of log)"
            n_iv = summary.stretches_by_guard.get(guard, 0)
            out.append(f"{guard:12s} {summary.by_guard[guard]:8d} {n_iv:9d} "
                       f"{iv.duration_s:12.3f} {iv.start_s:10.3f}  {iv.reason}{mark}")
    out.append("(a stretch: from a guard's non-PASS record to its next PASS state change)")
    for title, counts in (("action", summary.by_action), ("reason", summary.by_reason)):
        out.append("")
        width = max([len(title)] + [len(k) for k in counts])
        out.append(f"{title:{width}s} {'records':>8s}")
        out.append("-" * (width + 9))
        for key, count in sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])):
            out.append(f"{key:{width}s} {count:8d}")
    out.append("")
    iv = summary.longest
    if iv is None:
        out.append("longest intervention stretch: none")
    else:
        out.append(f"longest intervention stretch: {iv.guard} from {iv.start_s:.3f} s for {iv.duration_s:.3f} s "
                   f"({iv.reason}{'' if iv.closed else ', still active at the end of the log'})")
    return "\n".join(out)
