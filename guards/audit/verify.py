"""Verifying an audit log's records, hash chain and anchor, and refusing what is not an audit log.

Every line is read as bytes, at most :data:`MAX_LINE_BYTES` of it, and parsed by
:func:`parse_line`, which never raises: binary garbage, a ``NaN`` literal, a line
nested too deeply or too long are reported with the line's number and what is wrong.
"""

from __future__ import annotations

import json
import os
import stat
from collections.abc import Iterable, Iterator
from typing import Any, NamedTuple

from g2nav_safe.errors import AuditVerifyError, InputError
from guards.audit.anchor import Anchor, anchor_path, read_anchor
from guards.audit.records import FIELDS, MAC, SCHEMA, ZERO_HASH, key_id, record_hash

__all__ = ["MAX_LINE_BYTES", "VerifyReport", "check_audit_file", "iter_raw_lines", "iter_records",
           "parse_line", "verify_lines", "verify_log"]

#: the longest line read [bytes]; a record is a few hundred bytes
MAX_LINE_BYTES = 1 << 16


class VerifyReport(NamedTuple):
    """Outcome of :func:`verify_log`.

    Attributes:
        ok: every line is a sealed record, the chain is unbroken, and the anchor (if
            any) matches; with a key, every record's MAC is right.
        lines: number of lines in the log.
        first_bad_line: 1-based number of the first bad line (``None`` if ok, or if
            the file or its anchor could not be read or the anchor is bad).
        why: what is wrong (``""`` if ok).
        last_hash: hash of the last good line before the first bad one (the
            log's last hash when ok).
        keyed: the records were checked with a key (HMAC-SHA256).
        anchor: what the anchor check found (``""``: no anchor was used).
        unreadable: the log file itself could not be read.
    """

    ok: bool
    lines: int
    first_bad_line: int | None
    why: str
    last_hash: str = ZERO_HASH
    keyed: bool = False
    anchor: str = ""
    unreadable: bool = False

    def raise_if_bad(self) -> None:
        """Raise :class:`~g2nav_safe.errors.AuditVerifyError` if not ok."""
        if not self.ok:
            raise AuditVerifyError(self.first_bad_line or 0, self.why)

    def summary(self) -> str:
        """One line: ``OK: ...`` or ``BROKEN ...`` (what ``g2nav-safe audit --verify`` prints)."""
        if not self.ok:
            where = f" at line {self.first_bad_line}" if self.first_bad_line is not None else ""
            return f"BROKEN{where}: {self.why}"
        integrity = ("keyed (HMAC-SHA256): records cannot be rewritten without the key" if self.keyed
                     else "unkeyed: integrity only against accidents (anyone can rewrite it and its hashes)")
        end = self.anchor or "no anchor: records cut from the end would not be noticed"
        return f"OK: {self.lines} lines, hash chain intact; {integrity}; {end}"


class _NonFinite(ValueError):
    pass


def _refuse_constant(literal: str) -> Any:
    raise _NonFinite(literal)


def parse_line(raw: bytes | str | None) -> tuple[dict[str, Any] | None, str]:
    """``(record, "")`` for a line holding a JSON object, else ``(None, what is wrong)``; never raises.

    ``raw`` is the line without its newline; ``None`` stands for a line longer than
    :data:`MAX_LINE_BYTES`.
    """
    if raw is None:
        return None, f"line longer than {MAX_LINE_BYTES} bytes (not a record)"
    if isinstance(raw, str):
        raw = raw.encode("utf-8", "surrogateescape")
    try:
        text = raw.decode("ascii")
    except UnicodeDecodeError as exc:
        return None, f"non-ASCII byte 0x{raw[exc.start]:02x} at column {exc.start + 1} (binary data, not a record)"
    if not text.strip():
        return None, "empty line"
    try:
        rec = json.loads(text, parse_constant=_refuse_constant)
    except _NonFinite as exc:
        return None, f"bad JSON (the literal {exc.args[0]} is not a JSON number)"
    except RecursionError:
        return None, "bad JSON (nested too deeply)"
    except ValueError as exc:
        msg = getattr(exc, "msg", str(exc))
        col = getattr(exc, "colno", None)
        return None, f"bad JSON ({msg}{f' at column {col}' if col else ''})"
    if not isinstance(rec, dict):
        return None, "not a JSON object"
    return rec, ""


def _check_line(raw: bytes | str | None, expected_prev: str, expected_seq: int,
                key: bytes | None) -> tuple[str, dict[str, Any] | None]:
    """``("", record)`` if the line is the expected next record, else ``(why, None)``."""
    rec, why = parse_line(raw)
    if rec is None:
        return why, None
    try:
        return _check_record(rec, expected_prev, expected_seq, key)
    except (RecursionError, TypeError, ValueError) as exc:  # e.g. evidence nested too deeply to hash
        return f"malformed record ({type(exc).__name__})", None


def _check_record(rec: dict[str, Any], expected_prev: str, expected_seq: int,
                  key: bytes | None) -> tuple[str, dict[str, Any] | None]:
    if rec.get("schema") != SCHEMA:
        return f"wrong schema {str(rec.get('schema'))[:40]!r} (expected {SCHEMA})", None
    missing = [k for k in FIELDS if k not in rec]
    if missing:
        return "missing field(s) " + ", ".join(missing), None
    keyed = "mac" in rec or "key_id" in rec
    if key is None and keyed:
        return (f"keyed record (key id {str(rec.get('key_id'))[:20]}): verify it with the key "
                "(g2nav-safe audit --verify --key-file K)"), None
    if key is not None:
        if not keyed:
            return ("not keyed: a plain hash where the key's MAC belongs (forged, or written "
                    "without the key)"), None
        if rec.get("mac") != MAC:
            return f"unknown mac {str(rec.get('mac'))[:20]!r} (expected {MAC})", None
        if rec.get("key_id") != key_id(key):
            return (f"written with another key (key id {str(rec.get('key_id'))[:20]}, "
                    f"this key's id {key_id(key)})"), None
    if record_hash(rec, key) != rec["hash"]:
        if key is not None:
            return "MAC mismatch: the line was edited (or forged without the key)", None
        return "hash mismatch: the line was edited", None
    if rec["prev"] != expected_prev:
        if expected_seq == 0:
            return ("chain break: the first line does not start the chain "
                    "(lines removed from the start?)"), None
        return "chain break: prev is not the previous line's hash (line removed, inserted or reordered)", None
    if rec["seq"] != expected_seq:
        return f"seq {str(rec['seq'])[:20]}, expected {expected_seq} (line removed or reordered)", None
    return "", rec


def _check_anchor(anchor: Anchor, n: int, hash_at_anchor: str | None) -> tuple[bool, str]:
    """``(ok, why-or-description)`` of a verified log of ``n`` records against its anchor."""
    if n < anchor.records:
        return False, (f"truncated: the anchor counts {anchor.records} records, the log holds {n} "
                       f"({anchor.records - n} removed from the end)")
    expected = hash_at_anchor if anchor.records > 0 else ZERO_HASH
    if expected != anchor.last_hash:
        return False, (f"the anchor's last hash is not that of record {anchor.records} "
                       "(the log was rewritten, or the anchor belongs to another log)")
    if anchor.ended == "closed" and n > anchor.records:
        return False, (f"{n - anchor.records} line(s) after the record the anchor closed the log at "
                       "(appended by something other than the log's writer)")
    return True, anchor.describe()


def verify_lines(lines: Iterable[bytes | str | None], key: bytes | None = None,
                 anchor: Anchor | None = None) -> VerifyReport:
    """Verify an iterable of lines (``bytes`` or ``str``, without newlines; ``None``: too long).

    See :func:`verify_log`; ``anchor`` is an anchor already read (``None``: none).
    """
    prev, seq, n = ZERO_HASH, 0, 0
    bad: tuple[int, str] | None = None
    at_anchor: str | None = None
    for raw in lines:
        n += 1
        if bad is not None:
            continue
        why, rec = _check_line(raw, prev, seq, key)
        if rec is None:
            bad = (n, why)
            continue
        prev, seq = rec["hash"], seq + 1
        if anchor is not None and seq == anchor.records:
            at_anchor = prev
    keyed = key is not None
    if bad is not None:
        return VerifyReport(False, n, bad[0], bad[1], prev, keyed)
    if anchor is None:
        if n == 0:
            return VerifyReport(False, 0, 1, "empty log: no records (an empty log verifies only with a "
                                             "matching anchor)", prev, keyed)
        return VerifyReport(True, n, None, "", prev, keyed)
    ok, what = _check_anchor(anchor, n, at_anchor)
    if not ok:
        return VerifyReport(False, n, n + 1 if what.startswith("truncated") else None, what, prev, keyed, what)
    return VerifyReport(True, n, None, "", prev, keyed, what)


def iter_raw_lines(path: str | os.PathLike[str]) -> Iterator[bytes | None]:
    """The lines of the file at ``path`` as bytes without their newline; ``None`` for a line
    longer than :data:`MAX_LINE_BYTES` (skipped without reading it into memory)."""
    with open(path, "rb") as fh:
        while True:
            raw = fh.readline(MAX_LINE_BYTES + 1)
            if not raw:
                return
            if len(raw) > MAX_LINE_BYTES and not raw.endswith(b"\n"):
                while raw and not raw.endswith(b"\n"):
                    raw = fh.readline(MAX_LINE_BYTES)
                yield None
                continue
            yield raw.rstrip(b"\n").rstrip(b"\r")


def iter_records(path: str | os.PathLike[str]) -> Iterator[tuple[dict[str, Any] | None, str]]:
    """``(record, "")`` or ``(None, what is wrong)`` for each line of the file at ``path``."""
    for raw in iter_raw_lines(path):
        yield parse_line(raw)


def _regular(path: str | os.PathLike[str]) -> str | None:
    """What is wrong with ``path`` as a file to read (``None``: a regular file)."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return "no such file"
    except OSError as exc:
        return f"cannot read it: {exc.strerror or exc}"
    if stat.S_ISDIR(st.st_mode):
        return "it is a directory"
    if not stat.S_ISREG(st.st_mode):
        return "not a regular file (a device, pipe or socket)"
    return None


def verify_log(path: str | os.PathLike[str], key: bytes | None = None,
               anchor: str | os.PathLike[str] | bool | None = None) -> VerifyReport:
    """Check every line of an audit log, its hash chain and its anchor.

    Detects edited lines (hash or, with ``key``, HMAC), removed / inserted /
    reordered lines (``prev`` chain and ``seq``), bad JSON and wrong schema, and
    reports the first bad line (1-based). With ``key`` every record must be keyed
    with it (a plain-hash record is a forgery). Records removed from the end are
    detected by the anchor: ``anchor=None`` uses ``FILE.anchor`` when it exists, a
    path uses that file (it must exist), ``False`` uses none. A log with no
    records verifies only with a matching anchor. An unreadable file is reported
    as not ok with ``unreadable`` set.
    """
    problem = _regular(path)
    if problem is not None:
        return VerifyReport(False, 0, None, f"cannot read {os.fspath(path)}: {problem}", unreadable=True)
    anc: Anchor | None = None
    if anchor is None:
        default = anchor_path(path)
        anchor = default if os.path.lexists(default) else False
    if anchor is not False and anchor is not True:
        try:
            anc = read_anchor(anchor, key)
        except InputError as exc:
            return VerifyReport(False, 0, None, str(exc), keyed=key is not None, anchor=str(exc))
    try:
        return verify_lines(iter_raw_lines(path), key, anc)
    except OSError as exc:
        return VerifyReport(False, 0, None, f"cannot read {os.fspath(path)}: {exc.strerror or exc}",
                            unreadable=True)


_WHAT = "an audit log: JSON lines of sealed records (as written by g2nav-safe run --audit FILE)"


def check_audit_file(path: str | os.PathLike[str], allow_empty: bool = False) -> None:
    """Refuse what is not an audit log at all, before verifying or summarising it.

    A file that starts with a sealed record passes (a damaged line further on is
    for :func:`verify_log` to report); with ``allow_empty`` so does an empty file
    (its anchor decides).

    Raises:
        InputError: naming the file when it does not exist, is a directory, a device
            or unreadable, is empty, or its first non-blank line is not an audit record.
    """
    field_ = f"audit log {os.fspath(path)}"
    problem = _regular(path)
    if problem is not None:
        raise InputError(field_, _WHAT, problem)
    first: bytes | None = b""
    n = 0
    try:
        for raw in iter_raw_lines(path):
            n += 1
            if raw is None or raw.strip():
                first = raw
                break
    except OSError as exc:
        raise InputError(field_, _WHAT, f"cannot read it: {exc.strerror or exc}") from None
    if first == b"":
        if allow_empty and n == 0:
            return
        raise InputError(field_, _WHAT, "the file is empty: no records" if n == 0 else "only blank lines")
    rec, why = parse_line(first)
    if rec is None and why.startswith("bad JSON"):
        raise InputError(field_, _WHAT, f"line {n} is not JSON: not an audit log")
    if rec is not None and rec.keys() >= {"schema", "hash", "guard", "action"}:
        return
    if rec is None and why != "not a JSON object":
        raise InputError(field_, _WHAT, f"line {n}: {why}: not an audit log")
    raise InputError(field_, _WHAT, f"line {n} is JSON but not an audit record "
                                    "(no schema/hash/guard/action): not an audit log")
