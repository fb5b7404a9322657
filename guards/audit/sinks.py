"""Audit sinks: the append-only hash-chained log file, its in-memory twin, and the bounded write queue."""

from __future__ import annotations

import errno
import logging
import os
import stat
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any, Self

from g2nav_safe.errors import AuditVerifyError, AuditWriteError, InputError
from guards.audit.anchor import Anchor, AnchorFile, anchor_path, read_anchor
from guards.audit.keys import load_key
from guards.audit.records import ZERO_HASH, RecordChain, key_id, make_record, record_hash
from guards.audit.verify import MAX_LINE_BYTES, VerifyReport, parse_line, verify_lines

logger = logging.getLogger(__name__)

__all__ = ["ANCHOR_EVERY", "AUDIT_QUEUE_LIMIT", "AuditLog", "AuditQueue", "MemoryAuditSink", "open_audit_log"]

#: most records waiting to be written while the log cannot be written; beyond it the oldest
#: PASS records (then the oldest of any kind) are dropped and counted
AUDIT_QUEUE_LIMIT = 1000
#: the anchor file is replaced after this many records (and when the log is closed)
ANCHOR_EVERY = 50


class AuditQueue:
    """A bounded FIFO of unsealed records waiting to be written.

    When it holds more than ``limit`` records, the oldest record that is not an
    intervention (action ``PASS``) is dropped; if every record is an intervention,
    the oldest one is. Drops are counted (:attr:`dropped`, :attr:`dropped_interventions`)
    and :meth:`marker` makes the ``audit_records_dropped`` record that says so in the log.
    """

    def __init__(self, limit: int = AUDIT_QUEUE_LIMIT) -> None:
        if limit < 1:
            raise ValueError(f"queue limit must be >= 1, got {limit}")
        self.limit = limit
        self._items: list[Mapping[str, Any]] = []
        self.dropped = 0
        self.dropped_interventions = 0
        self._unreported = (0, 0)

    def __len__(self) -> int:
        return len(self._items)

    def __iter__(self) -> Iterator[Mapping[str, Any]]:
        return iter(list(self._items))

    def __getitem__(self, i: int) -> Mapping[str, Any]:
        return self._items[i]

    def append(self, record: Mapping[str, Any]) -> None:
        self._items.append(record)
        while len(self._items) > self.limit:
            i = next((j for j, r in enumerate(self._items) if r.get("action") == "PASS"), 0)
            gone = self._items.pop(i)
            iv = gone.get("action") != "PASS"
            self.dropped += 1
            self.dropped_interventions += iv
            self._unreported = (self._unreported[0] + 1, self._unreported[1] + iv)

    def extend(self, records: list[Mapping[str, Any]]) -> None:
        for r in records:
            self.append(r)

    def popleft(self) -> Mapping[str, Any]:
        return self._items.pop(0)

    def clear(self) -> int:
        """Forget every queued record; returns how many there were (not counted as dropped)."""
        n = len(self._items)
        self._items.clear()
        return n

    def marker(self) -> dict[str, Any] | None:
        """The ``audit_records_dropped`` record for drops not yet reported (``None``: none)."""
        n, iv = self._unreported
        if n == 0:
            return None
        head = self._items[0] if self._items else {}
        return make_record(head.get("time_s", "nan"), head.get("cycle", -1), "audit", "STOP",
                           "audit_records_dropped", None, None,
                           {"dropped": n, "dropped_interventions": iv, "queue_limit": self.limit}, True)

    def reported(self) -> None:
        """The marker was written."""
        self._unreported = (0, 0)


class MemoryAuditSink:
    """An in-memory audit sink (tests, the simulator): same ``write`` as :class:`AuditLog`.

    Attributes:
        records: the sealed records, in order.
        lines: their JSON lines (each ending in a newline), as a file would hold them.
    """

    def __init__(self, key: bytes | None = None) -> None:
        self.key = key
        self._chain = RecordChain(key=key)
        self.records: list[dict[str, Any]] = []
        self.lines: list[str] = []

    def write(self, record: Mapping[str, Any]) -> dict[str, Any]:
        """Seal and keep ``record``; returns the sealed record."""
        sealed, line = self._chain.seal(record)
        self.records.append(sealed)
        self.lines.append(line)
        return sealed

    def anchor(self) -> Anchor:
        """The anchor of what is held (closed: the sink knows its whole content)."""
        return Anchor(self._chain.next_seq, self._chain.last_hash, "closed")

    def verify(self) -> VerifyReport:
        """Verify the lines against the sink's own count and last hash."""
        return verify_lines(self.lines, self.key, self.anchor())

    def close(self) -> None:
        """Nothing to release."""


def _kind(mode: int) -> str:
    for test, name in ((stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
                       (stat.S_ISFIFO, "a pipe"), (stat.S_ISSOCK, "a socket"), (stat.S_ISDIR, "a directory")):
        if test(mode):
            return name
    return "not a regular file"


class AuditLog:
    """Append-only, hash-chained JSON-lines audit log on disk, with its anchor file.

    Opening an existing log continues its chain (the last line's hash and seq), after
    checking that line (with ``key``: its MAC) and, if the anchor exists, that the log
    was not cut short since. Only a regular file is accepted (not ``/dev/full``, a
    pipe, a device). One process writes a log at a time.

    Writing: each record is sealed when its turn comes and its whole line is written
    with one ``os.write``; a short or failed write is cut back to the end of the last
    whole line (``ftruncate``), so the file always ends in a whole record
    (``fsync=True`` also forces each line to the disk, at a cost).

    Failure handling: an ``OSError`` while writing becomes
    :class:`~g2nav_safe.errors.AuditWriteError` (the pipeline stops the robot on
    it); the record stays queued (:attr:`pending`) and every later ``write`` first
    retries the queue in order. The queue holds at most ``queue_limit`` records
    (:class:`AuditQueue`: the oldest PASS records are dropped first); a record
    ``audit_records_dropped`` says how many when writing resumes. Writing a record
    object that is still queued is a retry, not a new record. :meth:`close` with
    records still unwritten ends the log as *ended by a write failure*: a final
    ``audit_log_ended_by_write_failure`` record if it can still be written, and the
    anchor's ``ended: write_failure`` (see :mod:`guards.audit.anchor`).

    Args:
        path: the log file.
        fsync: ``fsync`` after every line.
        key: the secret key of a keyed log (HMAC-SHA256; :mod:`guards.audit.keys`).
        anchor: write the anchor to ``FILE.anchor`` (``True``), to this path, or not (``False``).
        anchor_every: replace the anchor after this many records (and at close).
        queue_limit: most records kept while the log cannot be written.

    Raises (constructor):
        AuditWriteError: the path is not a regular file, or cannot be opened for appending,
            or the anchor cannot be written.
        AuditVerifyError: the existing file's last line is not a sealed record (e.g. cut
            short by a crash), is keyed differently from ``key``, or the log does not match
            its anchor, so its chain cannot be continued.
    """

    #: a failed ``write`` keeps the record queued (the pipeline need not retry it)
    keeps_failed_records = True

    def __init__(self, path: str | os.PathLike[str], fsync: bool = False, key: bytes | None = None,
                 anchor: bool | str | os.PathLike[str] = True, anchor_every: int = ANCHOR_EVERY,
                 queue_limit: int = AUDIT_QUEUE_LIMIT) -> None:
        self.path = Path(path)
        self.fsync = fsync
        self.key = key
        self.anchor_every = max(1, int(anchor_every))
        self._queue = AuditQueue(queue_limit)
        self._dirty = False
        self._since_anchor = 0
        self._last: tuple[Any, Any] = ("nan", -1)
        #: how the log was left: ``None`` while open, then ``"closed"`` or ``"write_failure"``
        self.ended: str | None = None
        #: records still queued when the log was closed after a write failure
        self.unwritten = 0
        #: the last anchor write failure (``None``: every anchor was written)
        self.anchor_error: str | None = None
        self._fd: int | None = self._open()
        try:
            self._size = os.fstat(self._fd).st_size
            last_hash, next_seq, needs_newline = self._read_tail()
            self._chain = RecordChain(last_hash, next_seq, key)
            self.anchor_path: Path | None = None
            self._anchor: AnchorFile | None = None
            if anchor is not False:
                self.anchor_path = anchor_path(self.path) if anchor is True else Path(anchor)
                self._check_anchor()
                self._anchor = AnchorFile(self.anchor_path, fsync)
            if needs_newline:  # the last record lacks its newline: end it before appending
                self._write_line(b"\n")
            if self._anchor is not None and not self._update_anchor("open"):
                raise AuditWriteError(errno.EIO, f"cannot write the audit anchor: {self.anchor_error}",
                                      str(self.anchor_path))
        except OSError as exc:
            os.close(self._fd)
            if isinstance(exc, AuditWriteError):
                raise
            raise AuditWriteError(exc.errno, f"cannot append to audit log: {exc.strerror}",
                                  str(self.path)) from exc
        except BaseException:
            os.close(self._fd)
            raise

    # -- opening -----------------------------------------------------------------------------------
    def _open(self) -> int:
        flags = os.O_RDWR | os.O_APPEND | os.O_CREAT | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0)
        try:
            fd = os.open(self.path, flags, 0o644)
        except IsADirectoryError as exc:
            raise AuditWriteError(exc.errno, f"audit log path is a directory: {exc.strerror}",
                                  str(self.path)) from exc
        except OSError as exc:
            if exc.errno == errno.ENXIO:
                raise AuditWriteError(exc.errno, "audit log must be a regular file, not a pipe or socket",
                                      str(self.path)) from exc
            raise AuditWriteError(exc.errno, f"cannot open audit log for appending: {exc.strerror}",
                                  str(self.path)) from exc
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            os.close(fd)
            raise AuditWriteError(errno.EINVAL, f"audit log must be a regular file, not {_kind(mode)}",
                                  str(self.path))
        os.set_blocking(fd, True)
        return fd

    def _line_number(self, offset: int) -> int:
        """1-based number of the line that starts at byte ``offset``."""
        assert self._fd is not None
        n, pos = 1, 0
        while pos < offset:
            chunk = os.pread(self._fd, min(1 << 20, offset - pos), pos)
            if not chunk:
                break
            n += chunk.count(b"\n")
            pos += len(chunk)
        return n

    def _read_tail(self) -> tuple[str, int, bool]:
        """``(last hash, next seq, file lacks a final newline)`` of the existing log (from its end only)."""
        assert self._fd is not None
        size = self._size
        if size == 0:
            return ZERO_HASH, 0, False
        start = max(0, size - (MAX_LINE_BYTES + 2))
        buf = os.pread(self._fd, size - start, start)
        body = buf.rstrip()
        cut = body.rfind(b"\n")
        if not body:
            raise AuditVerifyError(self._line_number(size), f"{self.path} holds no record, only blank space; "
                                                            "move the file aside to start a new log")
        if cut < 0 and start > 0:
            raise AuditVerifyError(self._line_number(start), f"last line of {self.path} is longer than "
                                   f"{MAX_LINE_BYTES} bytes: not a record; move the file aside")
        last = body[cut + 1:]
        line = self._line_number(start + cut + 1)
        rec, why = parse_line(last)
        try:
            if rec is None:
                raise ValueError(why)
            h, seq = rec["hash"], rec["seq"]
            if not (isinstance(h, str) and len(h) == 64 and isinstance(seq, int) and not isinstance(seq, bool)):
                raise ValueError("bad hash or seq")
            keyed = "mac" in rec
        except (ValueError, KeyError, TypeError) as exc:
            raise AuditVerifyError(line, f"last line of {self.path} is not a sealed audit record ({exc}); "
                                         "move the file aside to start a new log") from exc
        if self.key is None and keyed:
            raise AuditVerifyError(line, f"{self.path} is a keyed log (key id {rec.get('key_id')}): continue it "
                                         "with its key, or move it aside")
        if self.key is not None and not keyed:
            raise AuditVerifyError(line, f"{self.path} was written without a key: a keyed log cannot continue "
                                         "it; move it aside")
        if self.key is not None and rec.get("key_id") != key_id(self.key):
            raise AuditVerifyError(line, f"{self.path} was written with another key (key id {rec.get('key_id')}, "
                                         f"this key's id {key_id(self.key)}); move it aside")
        try:
            good = record_hash(rec, self.key) == h
        except (ValueError, TypeError, RecursionError):
            good = False
        if not good:
            raise AuditVerifyError(line, f"the last record of {self.path} does not match its hash (edited?); "
                                         "verify it (g2nav-safe audit --verify) and move it aside")
        return h, seq + 1, not buf.endswith(b"\n")

    def _check_anchor(self) -> None:
        """Refuse to continue a log that no longer matches its anchor (cut short, rewritten)."""
        assert self.anchor_path is not None
        if not os.path.lexists(self.anchor_path):
            return
        n = self._chain.next_seq
        try:
            anc = read_anchor(self.anchor_path, self.key)
        except InputError as exc:
            raise AuditVerifyError(n + 1, f"{self.path} cannot be continued: {exc}; move the log and its "
                                          "anchor aside to start a new log") from None
        problem = ""
        if anc.records > n:
            problem = f"the anchor counts {anc.records} records, the log holds {n} (cut short)"
        elif anc.records == n and anc.last_hash != self._chain.last_hash:
            problem = "its last record is not the one the anchor names (rewritten)"
        elif anc.records < n and anc.ended == "closed":
            problem = f"{n - anc.records} record(s) were appended after the anchor closed it"
        if problem:
            raise AuditVerifyError(n + 1, f"{self.path} does not match its anchor {self.anchor_path}: {problem}; "
                                          "verify it (g2nav-safe audit --verify) and move both aside")

    # -- state -------------------------------------------------------------------------------------
    @property
    def pending(self) -> list[Mapping[str, Any]]:
        """Records queued but not yet on disk (oldest first; unsealed: sealed when written)."""
        return list(self._queue)

    @property
    def dropped(self) -> int:
        """Records dropped from the full queue so far."""
        return self._queue.dropped

    @property
    def records(self) -> int:
        """Records in the log (its next ``seq``)."""
        return self._chain.next_seq

    @property
    def last_hash(self) -> str:
        """Hash of the log's last record (64 zeros for an empty log)."""
        return self._chain.last_hash

    def anchor_line(self) -> str:
        """One line naming the log's count and last hash (printed at the end of a run)."""
        where = f" (kept in {self.anchor_path})" if self.anchor_path is not None else ""
        return f"audit anchor: {self.records} records, last hash {self.last_hash}{where}"

    # -- writing -----------------------------------------------------------------------------------
    def write(self, record: Mapping[str, Any]) -> dict[str, Any] | None:
        """Queue ``record`` and write the queue, in order.

        Returns:
            The sealed record (``None`` if the record had been dropped from a full queue).

        Raises:
            AuditWriteError: the log could not be written; the record stays queued
                and is retried by the next ``write``/``flush``.
        """
        if self._fd is None:
            raise AuditWriteError(f"audit log {self.path} is closed; {len(self._queue)} record(s) pending")
        if not any(r is record for r in self._queue):  # else: a caller retrying what failed
            self._queue.append(record)
        for source, sealed in self.flush():
            if source is record:
                return sealed
        return None

    def flush(self) -> list[tuple[Mapping[str, Any], dict[str, Any]]]:
        """Write the queued records, in order; returns ``(record, sealed)`` of each written.

        Raises:
            AuditWriteError: a write failed; what remains stays queued.
        """
        if self._fd is None:
            raise AuditWriteError(f"audit log {self.path} is closed; {len(self._queue)} record(s) pending")
        written: list[tuple[Mapping[str, Any], dict[str, Any]]] = []
        marker = self._queue.marker()
        while marker is not None or len(self._queue):
            source = marker if marker is not None else self._queue[0]
            sealed, line = self._chain.seal(source, commit=False)
            try:
                self._write_line(line.encode("ascii"))
            except OSError as exc:
                dropped = f", {self._queue.dropped} dropped (queue full)" if self._queue.dropped else ""
                raise AuditWriteError(exc.errno, f"audit log write failed, {len(self._queue)} record(s) "
                                                 f"pending{dropped}: {exc.strerror or exc}",
                                      str(self.path)) from exc
            self._chain.commit(sealed)
            self._last = (sealed.get("time_s"), sealed.get("cycle"))
            if marker is not None:
                self._queue.reported()
                marker = None
            else:
                self._queue.popleft()
            written.append((source, sealed))
            self._since_anchor += 1
            if self._anchor is not None and self._since_anchor >= self.anchor_every:
                self._update_anchor("open")
        return written

    def _write_line(self, data: bytes) -> None:
        """Append ``data`` (a whole line) with one write; cut back a short or failed write."""
        if self._fd is None:
            raise AuditWriteError(f"audit log {self.path} is closed")
        if self._dirty:  # an earlier cut-back failed: do it before appending
            os.ftruncate(self._fd, self._size)
            self._dirty = False
        try:
            n = self._write_bytes(memoryview(data))
            if n != len(data):
                raise OSError(errno.ENOSPC, f"short write ({n} of {len(data)} bytes; cut back)")
            if self.fsync:
                os.fsync(self._fd)
        except OSError:
            self._cut_back()
            raise
        self._size += n

    def _cut_back(self) -> None:
        assert self._fd is not None
        try:
            os.ftruncate(self._fd, self._size)
        except OSError:
            self._dirty = True

    def _write_bytes(self, data: memoryview) -> int:
        """One ``os.write`` (a seam for tests that simulate a full disk)."""
        if self._fd is None:
            raise AuditWriteError(f"audit log {self.path} is closed")
        return os.write(self._fd, data)

    def _update_anchor(self, ended: str) -> bool:
        """Replace the anchor; ``False`` (and :attr:`anchor_error`) if it could not be written."""
        if self._anchor is None:
            return True
        anc = Anchor(self._chain.next_seq, self._chain.last_hash, ended, self._size, self.unwritten,
                     self._queue.dropped, self._chain.key_id)
        try:
            self._anchor.write(anc, self.key)
        except OSError as exc:
            if self.anchor_error is None:
                logger.error("audit anchor %s not writable: %s", self.anchor_path, exc)
            self.anchor_error = f"{exc.strerror or exc}"
            return False
        self._since_anchor = 0
        return True

    def close(self) -> None:
        """Write what is queued, the final anchor, and close the file.

        If records remain unwritten, the log is ended by a write failure (see the
        class docstring) and :class:`~g2nav_safe.errors.AuditWriteError` is raised
        after the file is closed, saying how many records were lost and where the
        failure is marked.

        Raises:
            AuditWriteError: records are unwritten, or the final anchor could not be written.
        """
        if self._fd is None:
            return
        failure: AuditWriteError | None = None
        try:
            try:
                self.flush()
            except AuditWriteError as exc:
                failure = exc
            if failure is None:
                self.ended = "closed"
                if not self._update_anchor("closed"):
                    raise AuditWriteError(errno.EIO, f"audit log closed but its anchor could not be written: "
                                                     f"{self.anchor_error}", str(self.anchor_path))
                return
            self.ended = "write_failure"
            self.unwritten = self._queue.clear()
            marked = []
            cause = failure.__cause__ if isinstance(failure.__cause__, OSError) else failure
            end = make_record(self._last[0], self._last[1], "audit", "STOP", "audit_log_ended_by_write_failure",
                              None, None, {"unwritten": self.unwritten, "dropped": self._queue.dropped,
                                           "dropped_interventions": self._queue.dropped_interventions,
                                           "error": str(cause.strerror or cause)}, True)
            sealed, line = self._chain.seal(end, commit=False)
            try:
                self._write_line(line.encode("ascii"))
                self._chain.commit(sealed)
                marked.append("a final record")
            except OSError:
                pass
            if self._anchor is not None and self._update_anchor("write_failure"):
                marked.append(f"the anchor {self.anchor_path}")
            where = " and ".join(marked) or "nothing (no room for a final record or the anchor)"
            logger.error("audit log %s ended by a write failure: %d record(s) not written", self.path,
                         self.unwritten)
            raise AuditWriteError(cause.errno, f"audit log ended by a write failure: {self.unwritten} record(s) "
                                               f"not written, {self._queue.dropped} dropped from the full queue; "
                                               f"marked in {where}: {cause.strerror or cause}",
                                  str(self.path)) from failure
        finally:
            os.close(self._fd)
            self._fd = None
            if self._anchor is not None:
                self._anchor.discard_spare()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def open_audit_log(path: str | os.PathLike[str], key_file: str | os.PathLike[str] | None = None, *,
                   env: Mapping[str, str] | None = None, key_field: str = "--audit-key-file",
                   **options: Any) -> AuditLog:
    """The audit log at ``path``, keyed with the key from ``key_file`` or ``$G2NAV_AUDIT_KEY`` if either is given.

    The one entry point for writers (``g2nav-safe run --audit FILE --audit-key-file K``;
    a ROS node passes its ``audit_log`` and ``audit_key_file`` parameters). ``options``
    go to :class:`AuditLog` (``fsync``, ``anchor``, ``anchor_every``, ``queue_limit``).

    Raises:
        ConfigError: a bad key file or key variable (:func:`~guards.audit.keys.load_key`).
        AuditWriteError, AuditVerifyError: see :class:`AuditLog`.
    """
    return AuditLog(path, key=load_key(key_file, env=env, field=key_field), **options)
