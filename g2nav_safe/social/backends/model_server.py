"""What the model-server backends (``openai``, ``ollama``) share: the API key, one call's life cycle, redaction.

A :class:`ModelServerBackend` subclass only says how one prompt goes over the wire
(:meth:`ModelServerBackend._call`: the reply text, or :class:`ServerCallError` with a one-line
reason). The base does the rest of :meth:`~ModelServerBackend.assess`, the same for every server:

1. build the prompt (:func:`g2nav_safe.social.prompt.build_prompt`: images with boxes and ids,
   the scene dictionary as text);
2. call the server, timing it (wall clock);
3. parse the text tolerantly (:func:`g2nav_safe.social.parse.parse_reply`: unknown ids rejected,
   scores clamped);
4. write the exchange to the JSONL exchange log when ``social.exchange_log`` names one.

Any failure on the way (refused connection, timeout, HTTP error after the retries, a refusal, an
unparsable reply, even a bug in a step) becomes :meth:`SocialReply.failed` with a one-line
reason: ``assess`` never raises. The API key never leaves this object: every text that could
carry it (an error message, a server's echo of the request, the reply text) has it replaced by
:data:`REDACTED` before it is returned, logged or written.
"""

from __future__ import annotations

import logging
import os
import re
import time
from typing import Any

from g2nav_safe.config import ModelServerSettings, StackSettings
from g2nav_safe.errors import ConfigError
from g2nav_safe.social.exchange_log import ExchangeLog
from g2nav_safe.social.parse import parse_reply
from g2nav_safe.social.prompt import build_prompt
from g2nav_safe.social.types import SocialReply, SocialRequest

__all__ = ["MAX_REASON_CHARS", "REDACTED", "ModelServerBackend", "ServerCallError", "one_line", "redact",
           "resolve_api_key"]

logger = logging.getLogger(__name__)

#: what stands in for the API key wherever a text would have carried it
REDACTED = "[redacted]"
#: a failure reason is cut to this many characters (it goes to logs and the exchange log)
MAX_REASON_CHARS = 300
#: keys shorter than this are not searched for in texts (a placeholder such as "EMPTY" is no secret)
_MIN_SECRET_CHARS = 6
_CONTROL_RE = re.compile(r"[\x00-\x08\x0b-\x1f\x7f-\x9f]+")


class ServerCallError(Exception):
    """One call to the model server failed; ``reason`` is a one-line description (no key in it).

    Attributes:
        reason: what went wrong, e.g. ``"timeout after 0.5 s"``, ``"HTTP 401: ..."``.
        raw_text: the server's reply text when there was one (a refusal, an error body).
    """

    def __init__(self, reason: str, raw_text: str = "") -> None:
        super().__init__(reason)
        self.reason = reason
        self.raw_text = raw_text


def resolve_api_key(server: ModelServerSettings) -> str | None:
    """The API key from the environment variable ``server.api_key_env`` names.

    Returns:
        The key, or ``None`` when ``api_key_env`` is ``''`` (no key).

    Raises:
        ConfigError: ``social.server.api_key_env`` names a variable that is not set or is empty
            (the message names the variable, never a value).
    """
    name = server.api_key_env
    if not name:
        return None
    value = os.environ.get(name, "")
    if not value:
        raise ConfigError("social.server.api_key_env", name,
                          f"the name of a set, non-empty environment variable holding the API key ({name} is not "
                          "set; or '' for a server without a key)")
    return value


def redact(text: str, secret: str | None) -> str:
    """``text`` with every occurrence of ``secret`` replaced by :data:`REDACTED`."""
    if not secret or len(secret) < _MIN_SECRET_CHARS or not text:
        return text
    return text.replace(secret, REDACTED)


def one_line(text: Any, limit: int = MAX_REASON_CHARS) -> str:
    """``text`` on one line (lines joined by ``"; "``, control characters as ``?``), at most ``limit``
    characters."""
    s = "; ".join(part.strip() for part in _CONTROL_RE.sub("?", str(text)).splitlines() if part.strip())
    return s if len(s) <= limit else s[: limit - 3] + "..."


class ModelServerBackend:
    """Base of the backends that ask a model server (see the module docstring).

    Args:
        settings: the stack's settings; ``settings.social`` (prompt, exchange log) and
            ``settings.social.server`` (URL, model, key, timeout, retries) are read.
        camera: accepted for the registry's uniform signature; the request carries its own camera.

    Raises:
        ConfigError: no model name (``social.server.model``), or the key's variable is not set
            (``social.server.api_key_env``).
    """

    name = "model-server"
    #: the simulator's default latency for this backend when none is given [s]
    nominal_latency_s = 1.5

    def __init__(self, settings: StackSettings, camera: Any = None) -> None:
        if not isinstance(settings, StackSettings):
            raise ConfigError("settings", type(settings).__name__, "a StackSettings")
        self.settings = settings
        self.server = settings.social.server
        if not self.server.model:
            raise ConfigError("social.server.model", self.server.model,
                              f"the model's name on the server (the {self.name} backend needs one)")
        self.camera = camera
        self._api_key = resolve_api_key(self.server)
        self._exchange_log = ExchangeLog.from_settings(settings)  # it redacts the key's value as well
        self._last_error: str | None = None

    def __repr__(self) -> str:  # never the key
        return f"{type(self).__name__}(base_url={self.server.base_url!r}, model={self.server.model!r})"

    @property
    def model(self) -> str:
        """The model's name on the server."""
        return self.server.model

    def _call(self, prompt: Any) -> str:
        """Send ``prompt`` (a :class:`g2nav_safe.social.prompt.Prompt`); the reply text.

        Raises:
            ServerCallError: the call failed (after the retries), with a one-line reason.
        """
        raise NotImplementedError

    def assess(self, request: SocialRequest) -> SocialReply:
        """Ask the server about ``request``; blocks for up to the timeout (and the retries).

        Returns:
            The parsed reply, or :meth:`SocialReply.failed` with the reason; never raises.
        """
        t0 = time.perf_counter()
        prompt = None
        try:
            prompt = build_prompt(request, self.settings.social)
            text = self._call(prompt)
            latency = time.perf_counter() - t0
            reply = parse_reply(redact(text, self._api_key), request, self.name, latency_s=latency,
                                model=self.model)
        except ServerCallError as exc:
            reply = self._failed(request, exc.reason, t0, exc.raw_text)
        except Exception as exc:  # noqa: BLE001 - assess never raises: a bug is a failed reply too
            reply = self._failed(request, f"{type(exc).__name__}: {exc}", t0)
        self._note(reply)
        if self._exchange_log is not None:
            self._exchange_log.write(request, reply, prompt=prompt)  # never raises
        return reply

    def _failed(self, request: SocialRequest, reason: str, t0: float, raw_text: str = "") -> SocialReply:
        return SocialReply.failed(request, self.name, one_line(redact(reason, self._api_key)),
                                  latency_s=time.perf_counter() - t0, raw_text=redact(raw_text, self._api_key),
                                  model=self.model)

    def _note(self, reply: SocialReply) -> None:
        """Log transitions only (working -> failing, a new kind of failure, failing -> working)."""
        if reply.error is not None and reply.error != self._last_error:
            logger.warning("%s backend (%s): call failed: %s", self.name, self.model, reply.error)
        elif reply.error is None and self._last_error is not None:
            logger.info("%s backend (%s): replies again (%.2f s)", self.name, self.model, reply.latency_s)
        self._last_error = reply.error
