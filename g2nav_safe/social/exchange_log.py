"""The exchange log: one JSON line per social-stage exchange (request -> reply), for audits and docs.

A line holds ``time`` (wall clock [s]), ``backend``, ``model``, ``request_stamp_s``, ``n_objects`` (the
request's), ``prompt_hash`` and ``image_hashes`` (:class:`~g2nav_safe.social.prompt.Prompt`; ``null`` /
``[]`` without a prompt), ``reply_text`` (cut to :data:`REPLY_TEXT_MAX_CHARS`; ``reply_text_chars`` is the
full length), ``parsed`` (the assessments as dicts and the two label lists), ``rejected`` (``what``, ``why``),
``latency_s`` and ``error``. Non-finite numbers are written as ``null``: every line is strict JSON.

Keys: the log never receives an API key (the backends keep it to their HTTP client). As a second line of
defence, the value of every environment variable named in ``secret_env`` (the backends pass
``settings.server.api_key_env``) is replaced by ``[redacted]`` wherever it appears in a line's strings (a
server that echoes the key in its reply text or error), read from the environment at each write.

Each line is appended with one ``os.write`` on a file opened ``O_APPEND`` (no buffer to flush; lines of
concurrent writers do not interleave). A failed write is logged (``logging.warning``, once per failure
streak) and counted in :attr:`ExchangeLog.failures`, never raised: the exchange log must not stop the stage.
"""

from __future__ import annotations

import json
import logging
import math
import os
import threading
import time
from collections.abc import Iterable
from dataclasses import asdict
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any, Self

from g2nav_safe.errors import InputError
from g2nav_safe.social.types import SocialReply, SocialRequest

if TYPE_CHECKING:
    from g2nav_safe.config import StackSettings
    from g2nav_safe.social.prompt import Prompt

__all__ = ["REDACTED", "REPLY_TEXT_MAX_CHARS", "ExchangeLog", "read_exchanges"]

logger = logging.getLogger(__name__)

#: the reply text kept in a line [characters]
REPLY_TEXT_MAX_CHARS = 16 * 1024
#: what a secret's value is replaced by
REDACTED = "[redacted]"


def _finite(value: Any) -> Any:
    """``value`` with every non-finite float replaced by ``None`` (recursively through lists and dicts)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value


def _redact(value: Any, secrets: list[str]) -> Any:
    """``value`` with each secret replaced by :data:`REDACTED` in every string (recursively)."""
    if isinstance(value, str):
        for secret in secrets:
            value = value.replace(secret, REDACTED)
        return value
    if isinstance(value, dict):
        return {k: _redact(v, secrets) for k, v in value.items()}
    if isinstance(value, list):
        return [_redact(v, secrets) for v in value]
    return value


def exchange_record(request: SocialRequest, reply: SocialReply, prompt: Prompt | None = None,
                    wall_time_s: float | None = None) -> dict[str, Any]:
    """The JSON-ready record of one exchange (not yet redacted; see :meth:`ExchangeLog.write`)."""
    text = reply.raw_text if isinstance(reply.raw_text, str) else ""
    return _finite({
        "time": time.time() if wall_time_s is None else float(wall_time_s),
        "backend": reply.backend,
        "model": reply.model,
        "request_stamp_s": float(request.stamp_s),
        "n_objects": len(request.objects),
        "prompt_hash": None if prompt is None else prompt.prompt_hash,
        "image_hashes": [] if prompt is None else list(prompt.image_hashes),
        "reply_text": text[:REPLY_TEXT_MAX_CHARS],
        "reply_text_chars": len(text),
        "parsed": {
            "assessments": [asdict(a) for _, a in sorted(reply.assessments.items())],
            "traversable_labels": list(reply.traversable_labels),
            "non_traversable_labels": list(reply.non_traversable_labels),
        },
        "rejected": [{"what": r.what, "why": r.why} for r in reply.rejected],
        "latency_s": float(reply.latency_s),
        "error": reply.error,
    })


class ExchangeLog:
    """An append-only JSONL file of exchanges.

    Args:
        path: the file (created with its folder on the first write; appended to if it exists).
        secret_env: names of environment variables whose values must never appear in the file.

    Attributes:
        path: the file.
        written: lines written.
        failures: writes that failed (each logged, none raised).
    """

    def __init__(self, path: str | Path, secret_env: Iterable[str] = ()) -> None:
        self.path = Path(path)
        self.secret_env = tuple(str(n) for n in secret_env if n)
        self.written = 0
        self.failures = 0
        self._fd: int | None = None
        self._lock = threading.Lock()
        self._failing = False

    @classmethod
    def from_settings(cls, settings: StackSettings) -> ExchangeLog | None:
        """The log ``settings.social.exchange_log`` names, redacting ``settings.social.server.api_key_env``;
        ``None`` when it names none."""
        social = settings.social
        if not social.exchange_log:
            return None
        return cls(social.exchange_log, secret_env=(social.server.api_key_env,))

    def _secrets(self) -> list[str]:
        values = (os.environ.get(name, "") for name in self.secret_env)
        return sorted({v for v in values if v}, key=len, reverse=True)  # longest first: no partial leftovers

    def _open(self) -> int:
        if self._fd is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        return self._fd

    def write(self, request: SocialRequest, reply: SocialReply, prompt: Prompt | None = None,
              wall_time_s: float | None = None) -> bool:
        """Append one exchange; never raises.

        Args:
            request: what was asked.
            reply: what came back (parsed), with its raw text.
            prompt: the prompt that was sent (its hashes are logged), ``None`` for the embedded reasoner.
            wall_time_s: the line's ``time`` [s] (default: now).

        Returns:
            Whether the line was written.
        """
        try:
            record = _redact(exchange_record(request, reply, prompt, wall_time_s), self._secrets())
            data = (json.dumps(record, ensure_ascii=True, allow_nan=False, default=str) + "\n").encode("ascii")
            with self._lock:
                fd = self._open()
                done = os.write(fd, data)
                while done < len(data):  # a short write (a full disk): finish the line or fail
                    done += os.write(fd, data[done:])
                self.written += 1
                self._failing = False
            return True
        except Exception as exc:  # noqa: BLE001 - the exchange log must never stop the social stage
            self.failures += 1
            if not self._failing:
                logger.warning("exchange log %s: write failed: %s", self.path, exc)
            self._failing = True
            return False

    def close(self) -> None:
        """Close the file (a later write opens it again)."""
        with self._lock:
            if self._fd is not None:
                try:
                    os.close(self._fd)
                finally:
                    self._fd = None

    def __enter__(self) -> Self:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


def read_exchanges(path: str | Path) -> list[dict[str, Any]]:
    """Every exchange of the log at ``path``, in order (for tests and docs).

    Raises:
        InputError: a line is not a JSON object (the field names the file and line).
    """
    out: list[dict[str, Any]] = []
    with open(path, encoding="utf-8") as fh:
        for n, line in enumerate(fh, start=1):
            if not line.strip():
                continue
            try:
                record = json.loads(line)
            except ValueError as exc:
                raise InputError(f"{path}:{n}", "one JSON object per line", str(exc)) from exc
            if not isinstance(record, dict):
                raise InputError(f"{path}:{n}", "one JSON object per line", type(record).__name__)
            out.append(record)
    return out
