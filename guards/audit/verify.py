"""Verifying an audit log's records and hash chain, and refusing what is not an audit log."""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Iterator
from typing import Any, NamedTuple

from g2nav_safe.errors import AuditVerifyError, InputError
from guards.audit.records import FIELDS, SCHEMA, ZERO_HASH, record_hash

__all__ = ["VerifyReport", "check_audit_file", "iter_lines", "verify_lines", "verify_log"]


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
    missing = [k for k in FIELDS if k not in rec]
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


def iter_lines(path: str | os.PathLike[str]) -> Iterator[str]:
    """The lines of the file at ``path``, without their newlines (bad UTF-8 replaced)."""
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
        return verify_lines(iter_lines(path))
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
