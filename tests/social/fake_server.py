"""A loopback model server for the social backends' tests: OpenAI-compatible and Ollama, scripted per request.

:class:`FakeModelServer` is an :class:`http.server.ThreadingHTTPServer` on 127.0.0.1, port 0
(the OS picks a free one), serving in a thread; use it as a context manager. It answers

* ``POST /v1/chat/completions`` (OpenAI chat completions: ``choices[0].message.content``),
* ``POST /api/chat`` (Ollama's native chat: ``message.content``, ``done``),

each request with the next :class:`Scripted` response queued by :meth:`FakeModelServer.push`
(or the server's ``default`` once the queue is empty): a reply text, a status code (with a
``Retry-After``), a stall, garbage bytes, or a closed connection. Every request is recorded
(:class:`Recorded`: path, headers, parsed JSON body, arrival time) so a test can check that
the images, the schema and the model name arrived.
"""

from __future__ import annotations

import dataclasses
import json
import socket
import threading
import time
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any, Self

import numpy as np

from g2nav_safe.config import ModelServerSettings, StackSettings
from g2nav_safe.social.types import SocialRequest
from g2nav_safe.types import TrackedObject

__all__ = ["FakeModelServer", "Recorded", "Scripted", "closed_port", "ollama_chat", "one_exchange", "openai_completion",
           "people_request", "server_settings"]

OPENAI_PATH = "/v1/chat/completions"
OLLAMA_PATH = "/api/chat"


@dataclass(frozen=True)
class Scripted:
    """One scripted response.

    Attributes:
        text: the model's reply text (the message content), when the status is 2xx.
        status: the HTTP status code.
        retry_after: the ``Retry-After`` header's value [s] (``None``: not sent).
        stall_s: wait this long before answering [s] (the server's exit cuts it short).
        garbage: send these bytes as the whole body instead of JSON (``Content-Type: text/plain``).
        close: close the connection without any response.
        refusal: an OpenAI refusal (``message.refusal``, content null) instead of ``text``.
        body: send this JSON body as is (overrides ``text`` and the error body).
        echo_auth: an error body that repeats the request's ``Authorization`` header (a server
            that leaks the key back: the backend must not pass it on).
    """

    text: str = "{}"
    status: int = 200
    retry_after: float | None = None
    stall_s: float = 0.0
    garbage: bytes | None = None
    close: bool = False
    refusal: str | None = None
    body: Any = None
    echo_auth: bool = False


@dataclass(frozen=True)
class Recorded:
    """One request the server received: ``path``, ``headers`` (lower-case names), ``body``
    (the parsed JSON, or ``None`` if it was not JSON), ``raw`` bytes and ``time_s`` (monotonic)."""

    path: str
    headers: dict[str, str]
    body: Any
    raw: bytes
    time_s: float


def openai_completion(text: str | None, model: str, refusal: str | None = None) -> dict[str, Any]:
    """An OpenAI chat-completion body whose single choice says ``text`` (or refuses)."""
    return {"id": "chatcmpl-fake", "object": "chat.completion", "created": int(time.time()), "model": model,
            "choices": [{"index": 0, "finish_reason": "stop",
                         "message": {"role": "assistant", "content": text, "refusal": refusal}}],
            "usage": {"prompt_tokens": 10, "completion_tokens": 10, "total_tokens": 20}}


def ollama_chat(text: str, model: str) -> dict[str, Any]:
    """An Ollama ``/api/chat`` body (``stream: false``) whose message says ``text``."""
    return {"model": model, "created_at": "2026-01-01T00:00:00Z", "done": True, "done_reason": "stop",
            "message": {"role": "assistant", "content": text}}


def server_settings(base_url: str, *, exchange_log: str = "", **server: Any) -> StackSettings:
    """Default settings with ``social.server`` at ``base_url`` (model ``"fake-vlm"``, timeout 1 s, no
    backoff to speak of unless given) and ``server``'s fields over them."""
    fields: dict[str, Any] = {"model": "fake-vlm", "timeout_s": 1.0, "backoff_s": 0.01, **server}
    base = StackSettings()
    social = dataclasses.replace(base.social, exchange_log=exchange_log,
                                 server=ModelServerSettings(base_url=base_url, **fields))
    return dataclasses.replace(base, social=social)


def people_request(ids: tuple[int, ...] = (3, 7), n_images: int = 2, stamp_s: float = 12.5) -> SocialRequest:
    """A request about people ``ids`` (2 m apart ahead of the robot) with ``n_images`` small grey images."""
    objects = tuple(TrackedObject(i, np.array([2.0 + k, 0.5 * k]), np.array([0.0, 0.5]), 0.3, None, "person",
                                  stamp_s=stamp_s, box_xyxy=(10.0 + 20 * k, 10.0, 25.0 + 20 * k, 50.0))
                    for k, i in enumerate(ids))
    images = tuple(np.full((60, 80, 3), 100 + 20 * k, dtype=np.uint8) for k in range(n_images))
    return SocialRequest(stamp_s=stamp_s, objects=objects, images=images,
                         image_stamps_s=tuple(stamp_s - 0.5 * (n_images - 1 - k) for k in range(n_images)))


def one_exchange(backend_cls: Any, request: SocialRequest, text: str, *, api: str = "openai", **server: Any
                 ) -> tuple[StackSettings, Recorded, Any]:
    """One ``assess`` of ``request`` by ``backend_cls`` against a server that answers ``text``, on the
    ``api`` (``"openai"``: ``.../v1``; ``"ollama"``: the root); (the settings, the one request, the reply)."""
    with FakeModelServer(default=Scripted(text=text)) as srv:
        settings = server_settings(srv.openai_url if api == "openai" else srv.url, **server)
        reply = backend_cls(settings).assess(request)
    (rec,) = srv.requests
    return settings, rec, reply


def closed_port() -> int:
    """A loopback port nothing listens on (bound, then released)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class _Handler(BaseHTTPRequestHandler):
    server: _Server
    protocol_version = "HTTP/1.1"

    def log_message(self, format: str, *args: Any) -> None:
        pass  # quiet: the tests read self.server.requests

    def do_GET(self) -> None:
        self._send_json(404, {"error": {"message": f"no GET {self.path}"}})

    def do_POST(self) -> None:
        length = int(self.headers.get("Content-Length") or 0)
        raw = self.rfile.read(length) if length else b""
        try:
            body = json.loads(raw) if raw else None
        except ValueError:
            body = None
        headers = {k.lower(): v for k, v in self.headers.items()}
        owner = self.server.owner
        with owner.lock:
            owner.requests.append(Recorded(self.path, headers, body, raw, time.monotonic()))
            step = owner.queue.popleft() if owner.queue else owner.default
        if step.stall_s > 0.0 and owner.stopping.wait(step.stall_s):
            self.close_connection = True
            return
        if step.close:
            self.close_connection = True
            self.connection.shutdown(socket.SHUT_RDWR)
            return
        if self.path not in (OPENAI_PATH, OLLAMA_PATH):
            self._send_json(404, {"error": {"message": f"no POST {self.path}"}})
            return
        extra = {} if step.retry_after is None else {"Retry-After": f"{step.retry_after:g}"}
        if step.garbage is not None:
            self._send(step.status, step.garbage, "text/plain", extra)
            return
        if step.body is not None:
            self._send_json(step.status, step.body, extra)
            return
        model = str(body.get("model", "")) if isinstance(body, dict) else ""
        if step.status >= 400:
            message = f"scripted error {step.status}"
            if step.echo_auth:
                message += f" for {headers.get('authorization', '')}"
            self._send_json(step.status, {"error": {"message": message, "type": "fake", "code": step.status}},
                            extra)
            return
        if self.path == OPENAI_PATH:
            self._send_json(step.status, openai_completion(None if step.refusal else step.text, model,
                                                           step.refusal), extra)
        else:
            self._send_json(step.status, ollama_chat(step.text, model), extra)

    def _send_json(self, status: int, body: Any, extra: dict[str, str] | None = None) -> None:
        self._send(status, json.dumps(body).encode(), "application/json", extra or {})

    def _send(self, status: int, data: bytes, content_type: str, extra: dict[str, str]) -> None:
        self.send_response(status)
        self.send_header("Content-Type", content_type)
        self.send_header("Content-Length", str(len(data)))
        for k, v in extra.items():
            self.send_header(k, v)
        self.end_headers()
        self.wfile.write(data)


class _Server(ThreadingHTTPServer):
    daemon_threads = True
    block_on_close = False  # a stalled handler must not hold the test's exit
    owner: FakeModelServer


class FakeModelServer:
    """A scripted loopback model server (a context manager).

    Args:
        script: responses for the first requests, in order.
        default: the response once the script is used up.

    Attributes:
        requests: every request received, in order (:class:`Recorded`).
    """

    def __init__(self, script: Iterable[Scripted] = (), default: Scripted | None = None) -> None:
        self.queue: deque[Scripted] = deque(script)
        self.default = default if default is not None else Scripted()
        self.requests: list[Recorded] = []
        self.lock = threading.Lock()
        self.stopping = threading.Event()
        self._server: _Server | None = None
        self._thread: threading.Thread | None = None

    def push(self, *steps: Scripted) -> None:
        """Queue responses for the next requests."""
        with self.lock:
            self.queue.extend(steps)

    @property
    def port(self) -> int:
        if self._server is None:
            raise RuntimeError("the fake server is not running (use it as a context manager)")
        return int(self._server.server_address[1])

    @property
    def url(self) -> str:
        """``http://127.0.0.1:PORT`` (Ollama's base URL)."""
        return f"http://127.0.0.1:{self.port}"

    @property
    def openai_url(self) -> str:
        """``http://127.0.0.1:PORT/v1`` (an OpenAI-compatible base URL)."""
        return f"{self.url}/v1"

    def __enter__(self) -> Self:
        self._server = _Server(("127.0.0.1", 0), _Handler)
        self._server.owner = self
        self._thread = threading.Thread(target=self._server.serve_forever, kwargs={"poll_interval": 0.05},
                                        name="fake-model-server", daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stopping.set()
        if self._server is not None:
            self._server.shutdown()
            self._server.server_close()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self._server = None

