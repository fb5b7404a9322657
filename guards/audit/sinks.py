"""Audit sinks: the append-only hash-chained log file and its in-memory twin."""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Self

from g2nav_safe.errors import AuditVerifyError, AuditWriteError
from guards.audit.records import ZERO_HASH, RecordChain
from guards.audit.verify import VerifyReport, verify_lines

logger = logging.getLogger(__name__)

__all__ = ["AuditLog", "MemoryAuditSink"]


class MemoryAuditSink:
    """An in-memory audit sink (tests, the simulator): same ``write`` as :class:`AuditLog`.

    Attributes:
        records: the sealed records, in order.
        lines: their JSON lines (each ending in a newline), as a file would hold them.
    """

    def __init__(self) -> None:
        self._chain = RecordChain()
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
        self._chain = RecordChain(last_hash, next_seq)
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
