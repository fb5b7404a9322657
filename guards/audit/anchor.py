"""The anchor of an audit log: its record count and last hash, kept beside it in ``FILE.anchor``.

A log alone cannot show that records were cut from its end (the remaining lines
still chain). The writer (:class:`~guards.audit.sinks.AuditLog`) therefore keeps a
small JSON file beside the log, replaced atomically (``os.replace``) every
``anchor_every`` records and when the log is closed::

    {"anchor": 1, "records": n, "last_hash": "<hash of record n-1, or 64 zeros>",
     "ended": "open" | "closed" | "write_failure", "unwritten": u, "dropped": d,
     "log_bytes": size, "hash": "..."}

``hash`` seals the anchor like a record (SHA-256, or HMAC-SHA256 with ``mac`` and
``key_id`` for a keyed log), so with a key it cannot be rewritten to match a
truncated log. ``ended`` says how the writer left the log: ``open`` while it runs
(or if it crashed: records after the anchored one are not covered), ``closed``
(the anchor covers exactly the whole log) or ``write_failure`` (the log ended
because it could not be written; ``unwritten`` records were lost, ``dropped`` were
dropped from the full queue before). The anchor is padded to :data:`ANCHOR_BYTES`
and its replacement is written into a spare file prepared while the disk had room,
so a full disk can usually still record a write failure there.
"""

from __future__ import annotations

import json
import os
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from g2nav_safe.errors import InputError
from guards.audit.records import MAC, canonical_json, key_id, record_hash

__all__ = ["ANCHOR_BYTES", "ANCHOR_SUFFIX", "ENDINGS", "Anchor", "AnchorFile", "anchor_path", "read_anchor"]

ANCHOR_SUFFIX = ".anchor"
#: size of an anchor file (JSON padded with spaces, then a newline) [bytes]
ANCHOR_BYTES = 512
#: how a writer left the log
ENDINGS = ("open", "closed", "write_failure")


def anchor_path(log_path: str | os.PathLike[str]) -> Path:
    """The default anchor of the log at ``log_path``: ``FILE.anchor``."""
    return Path(os.fspath(log_path) + ANCHOR_SUFFIX)


@dataclass(frozen=True)
class Anchor:
    """What an anchor file says (see the module docstring)."""

    records: int
    last_hash: str
    ended: str = "open"
    log_bytes: int = 0
    unwritten: int = 0
    dropped: int = 0
    key_id: str | None = None

    def text(self, key: bytes | None) -> bytes:
        """The anchor file's content, sealed with ``key`` (or SHA-256), padded to :data:`ANCHOR_BYTES`."""
        body: dict[str, Any] = {"anchor": 1, "records": self.records, "last_hash": self.last_hash,
                                "ended": self.ended, "log_bytes": self.log_bytes, "unwritten": self.unwritten,
                                "dropped": self.dropped}
        if key is not None:
            body["mac"] = MAC
            body["key_id"] = key_id(key)
        body["hash"] = record_hash(body, key)
        data = canonical_json(body).encode("ascii")
        return data.ljust(ANCHOR_BYTES - 1) + b"\n"

    def describe(self) -> str:
        """One phrase for the verify output."""
        if self.ended == "closed":
            return f"anchor matches: {self.records} records, log closed"
        if self.ended == "write_failure":
            return (f"anchor matches: {self.records} records; the log was ENDED BY A WRITE FAILURE "
                    f"({self.unwritten} record(s) not written, {self.dropped} dropped from the full queue)")
        return (f"anchor matches: {self.records} records, log not closed (writer running or crashed: "
                "records after the anchored one are not covered)")


def read_anchor(path: str | os.PathLike[str], key: bytes | None) -> Anchor:
    """Read and check the anchor file at ``path``.

    Raises:
        InputError: naming the anchor file: unreadable, not an anchor, its seal broken,
            unkeyed while a key is given, or keyed without the key or with another one.
    """
    field = f"audit anchor {os.fspath(path)}"
    what = "an anchor file as g2nav-safe run --audit FILE writes it (FILE.anchor)"
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except FileNotFoundError:
        raise InputError(field, what, "no such file") from None
    except OSError as exc:
        raise InputError(field, what, f"cannot read it: {exc.strerror or exc}") from None
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise InputError(field, what, "not a regular file")
        data = os.read(fd, 4 * ANCHOR_BYTES)
    except OSError as exc:
        raise InputError(field, what, f"cannot read it: {exc.strerror or exc}") from None
    finally:
        os.close(fd)
    try:
        body = json.loads(data.decode("ascii"), parse_constant=_refuse)
        records, last, ended = body["records"], body["last_hash"], body["ended"]
        ok = (isinstance(records, int) and not isinstance(records, bool) and records >= 0
              and isinstance(last, str) and len(last) == 64 and ended in ENDINGS
              and isinstance(body.get("hash"), str))
    except (ValueError, KeyError, TypeError, AttributeError, RecursionError):
        ok = False
    if not ok:
        raise InputError(field, what, "its content is not an anchor")
    keyed = body.get("mac") == MAC
    if key is None and keyed:
        raise InputError(field, what, f"it is keyed (key id {body.get('key_id')}): give the key to check it")
    if key is not None and not keyed:
        raise InputError(field, what, "it is not keyed, but the log is checked with a key: forged or "
                                      "written without the key")
    if key is not None and body.get("key_id") != key_id(key):
        raise InputError(field, what, f"it was written with another key (key id {body.get('key_id')}, "
                                      f"this key's id {key_id(key)})")
    if record_hash(body, key) != body["hash"]:
        raise InputError(field, what, "its seal does not match its content: the anchor was edited")
    return Anchor(records, last, ended, int(body.get("log_bytes", 0)), int(body.get("unwritten", 0)),
                  int(body.get("dropped", 0)), body.get("key_id"))


def _refuse(literal: str) -> Any:
    raise ValueError(f"non-finite literal {literal}")


class AnchorFile:
    """Writes the anchor at ``path`` atomically: into a spare file, then ``os.replace``.

    The spare (``path`` + ``.spare``) is created at full size as soon as the previous
    one has been used, so writing the next anchor needs no new disk space on
    file systems that overwrite in place (ext4, xfs, tmpfs; not copy-on-write ones).
    With ``fsync`` the spare is forced to the disk before it replaces the anchor.
    """

    def __init__(self, path: str | os.PathLike[str], fsync: bool = False) -> None:
        self.path = Path(path)
        self.spare = Path(os.fspath(path) + ".spare")
        self.fsync = fsync
        self._prepare()

    def _prepare(self) -> None:
        """Create the full-size spare file (best effort: a failure is retried by :meth:`write`)."""
        try:
            fd = os.open(self.spare, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        except OSError:
            return
        try:
            os.write(fd, b" " * (ANCHOR_BYTES - 1) + b"\n")
        except OSError:
            pass
        finally:
            os.close(fd)

    def write(self, anchor: Anchor, key: bytes | None) -> None:
        """Replace the anchor file by ``anchor``.

        Raises:
            OSError: the spare could not be written or renamed (the old anchor stays).
        """
        data = anchor.text(key)
        fd = os.open(self.spare, os.O_WRONLY | os.O_CREAT, 0o644)
        try:
            n = os.pwrite(fd, data, 0)
            if n != len(data):
                raise OSError(28, f"short write of the anchor ({n} of {len(data)} bytes)")
            os.ftruncate(fd, len(data))
            if self.fsync:
                os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(self.spare, self.path)
        self._prepare()

    def discard_spare(self) -> None:
        """Remove the spare file (at close)."""
        try:
            os.unlink(self.spare)
        except OSError:
            pass


