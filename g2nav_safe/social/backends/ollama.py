"""The ``ollama`` social backend: Ollama's native chat API, over the standard library's HTTP (extra ``vlm``
for the reply schema, pydantic).

One request is ``POST {base_url}/api/chat`` with ``model``, ``messages`` (the system text, then the
user text with ``images`` = the raw base64 JPEGs, no data-URL prefix), ``format`` = the reply's JSON
schema (:func:`g2nav_safe.social.schema.reply_json_schema`: Ollama's structured output),
``stream: false`` and ``options: {temperature, num_predict = max_tokens}``; the reply text is
``message.content``. ``base_url`` is the server's root (``http://host:11434``); a trailing ``/v1``
(Ollama's OpenAI-compatible endpoint, the ``openai`` backend's) is dropped.

Timeout and retries: each attempt has ``social.server.timeout_s`` (per socket operation: connect,
send, each read). A refused or dropped connection, HTTP 429 and 5xx are retried up to
``max_retries`` times, waiting ``backoff_s`` and then twice that, or the server's ``Retry-After``
(seconds or an HTTP date) when it sends one, each wait capped at ``timeout_s``. A timeout is not
retried (a stalled server is still busy: a second request would only queue behind the first), nor
is any other 4xx (401, 404: asking again gives the same answer). With an ``api_key_env`` the key
goes as ``Authorization: Bearer`` (a hosted Ollama); without one no header is sent.
"""

from __future__ import annotations

import email.utils
import http.client
import json
import math
import time
import urllib.error
import urllib.request
from typing import Any

from g2nav_safe.config import StackSettings
from g2nav_safe.social.backends.model_server import ModelServerBackend, ServerCallError, one_line
from g2nav_safe.social.prompt import b64

__all__ = ["OllamaBackend", "chat_body", "retry_after_s"]

#: HTTP statuses worth asking again (rate limit, server errors)
_RETRY_STATUS = frozenset({429, 500, 502, 503, 504})
#: a server's error text is read up to this many bytes
_MAX_ERROR_BYTES = 4096


def chat_body(prompt: Any, model: str, schema: dict[str, Any], temperature: float, max_tokens: int
              ) -> dict[str, Any]:
    """The JSON body of ``/api/chat`` for ``prompt`` (see the module docstring)."""
    images = [b64(jpeg) for jpeg in prompt.images_jpeg]
    user: dict[str, Any] = {"role": "user", "content": prompt.user_text}
    if images:
        user["images"] = images
    return {"model": model, "messages": [{"role": "system", "content": prompt.system}, user], "format": schema,
            "stream": False, "options": {"temperature": temperature, "num_predict": max_tokens}}


def retry_after_s(value: str | None, now_s: float | None = None) -> float | None:
    """The wait a ``Retry-After`` header asks for [s] (delay seconds or an HTTP date), ``None`` if absent or bad."""
    if not value:
        return None
    try:
        wait = float(value)
    except ValueError:
        try:
            parsed = email.utils.parsedate_tz(value)
            if parsed is None:
                return None
            wait = email.utils.mktime_tz(parsed) - (time.time() if now_s is None else now_s)
        except (TypeError, ValueError, OverflowError):
            return None
    return max(wait, 0.0) if math.isfinite(wait) else None


class _Retry(Exception):
    """An attempt failed in a way worth retrying; ``wait_s`` is the server's ``Retry-After`` if any."""

    def __init__(self, reason: str, wait_s: float | None = None) -> None:
        super().__init__(reason)
        self.reason = reason
        self.wait_s = wait_s


class OllamaBackend(ModelServerBackend):
    """Social context from an Ollama server's native API (see the module docstring).

    Args:
        settings: ``settings.social.server`` names the server, model, timeout, retries and backoff;
            ``settings.social`` the prompt and the exchange log.
        camera: unused (the request carries its camera); the registry passes it to every backend.

    Raises:
        MissingDependency: pydantic (the reply schema, extra ``vlm``) is not installed.
        ConfigError: no model name, or a named key variable is not set.
    """

    name = "ollama"
    nominal_latency_s = 1.5

    def __init__(self, settings: StackSettings, camera: Any = None) -> None:
        super().__init__(settings, camera)
        from g2nav_safe.social.schema import reply_json_schema

        self._schema = reply_json_schema()
        root = self.server.base_url.rstrip("/")
        root = root.removesuffix("/v1")
        self.chat_url = f"{root}/api/chat"
        #: the waits of the last call's retries [s] (for tests and vlm-check)
        self.last_waits_s: tuple[float, ...] = ()

    def _call(self, prompt: Any) -> str:
        s = self.server
        data = json.dumps(chat_body(prompt, s.model, self._schema, s.temperature, s.max_tokens)).encode()
        headers = {"Content-Type": "application/json", "Accept": "application/json"}
        if self._api_key is not None:
            headers["Authorization"] = f"Bearer {self._api_key}"
        waits: list[float] = []
        try:
            for attempt in range(s.max_retries + 1):
                try:
                    return self._attempt(data, headers)
                except _Retry as exc:
                    if attempt == s.max_retries:
                        raise ServerCallError(f"{exc.reason} ({attempt} retries)") from exc
                    wait = exc.wait_s if exc.wait_s is not None else s.backoff_s * 2.0 ** attempt
                    wait = min(wait, s.timeout_s)
                    waits.append(wait)
                    time.sleep(wait)
        finally:
            self.last_waits_s = tuple(waits)
        raise ServerCallError("no attempt made")  # unreachable: max_retries >= 0

    def _attempt(self, data: bytes, headers: dict[str, str]) -> str:
        """One POST; the reply text, or :class:`_Retry` / :class:`ServerCallError`."""
        req = urllib.request.Request(self.chat_url, data=data, headers=headers, method="POST")
        try:
            with urllib.request.urlopen(req, timeout=self.server.timeout_s) as resp:
                raw = resp.read()
        except urllib.error.HTTPError as exc:
            detail = _error_text(exc)
            reason = f"HTTP {exc.code}: {detail}" if detail else f"HTTP {exc.code}"
            if exc.code in _RETRY_STATUS:
                raise _Retry(reason, retry_after_s(exc.headers.get("Retry-After"))) from exc
            raise ServerCallError(reason) from exc
        except TimeoutError as exc:
            raise ServerCallError(f"timeout after {self.server.timeout_s:g} s") from exc
        except urllib.error.URLError as exc:
            if isinstance(exc.reason, TimeoutError):
                raise ServerCallError(f"timeout after {self.server.timeout_s:g} s") from exc
            raise _Retry(f"connection to {self.chat_url} failed: {one_line(exc.reason)}") from exc
        except (ConnectionError, http.client.HTTPException) as exc:
            raise _Retry(f"connection to {self.chat_url} dropped: {type(exc).__name__}: {one_line(exc)}") from exc
        return _message_text(raw)


def _error_text(exc: urllib.error.HTTPError) -> str:
    """The server's error message (``{"error": ...}``) or the start of its body."""
    try:
        raw = exc.read(_MAX_ERROR_BYTES)
    except (OSError, http.client.HTTPException):
        return ""
    text = raw.decode("utf-8", "replace")
    try:
        body = json.loads(text)
    except ValueError:
        return one_line(text, 200)
    err = body.get("error") if isinstance(body, dict) else None
    if isinstance(err, dict):
        err = err.get("message", err)
    return one_line(err if err is not None else text, 200)


def _message_text(raw: bytes) -> str:
    """``message.content`` of an ``/api/chat`` reply body; a body of another shape is a failed call."""
    try:
        body = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise ServerCallError(f"the server's response is not JSON: {one_line(raw[:120].decode('utf-8', 'replace'))}",
                              raw_text=raw[:_MAX_ERROR_BYTES].decode("utf-8", "replace")) from exc
    if isinstance(body, dict) and body.get("error"):
        raise ServerCallError(f"the server says: {one_line(body['error'], 200)}")
    message = body.get("message") if isinstance(body, dict) else None
    content = message.get("content") if isinstance(message, dict) else None
    if not isinstance(content, str):
        raise ServerCallError("the server's response has no message.content (not an /api/chat reply)",
                              raw_text=one_line(body, _MAX_ERROR_BYTES))
    if not content.strip():
        raise ServerCallError(f"empty reply (done_reason {body.get('done_reason')})")
    return content
