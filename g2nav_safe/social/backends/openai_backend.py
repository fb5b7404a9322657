"""The ``openai`` social backend: any OpenAI-compatible chat-completions server (vLLM, Ollama's ``/v1``,
a hosted API), through the ``openai`` package (extra ``vlm``).

One request is one chat completion: the system text, then a user message with the scene text and
each image as a base64 JPEG data URL (``{"type": "image_url", "image_url": {"url": ...}}``); the
reply is asked for as structured output, ``response_format`` = ``json_schema`` with
:func:`g2nav_safe.social.schema.reply_json_schema` (strict), and, for vLLM >= 0.12 only
(``social.server.vllm_structured_outputs``), also ``extra_body={"structured_outputs": {"json":
schema}}`` (vLLM's older ``guided_json`` is gone). The schema constrains what the server generates;
the reply is still parsed tolerantly (:func:`g2nav_safe.social.parse.parse_reply`).

The client is built once: ``base_url``, the key from the environment variable
``social.server.api_key_env`` names (``''``: the placeholder ``"EMPTY"`` local servers accept),
``timeout = timeout_s`` per attempt and ``max_retries`` (at most 2): the client retries connection
errors, timeouts, 408/409/429 and 5xx itself, with its own exponential backoff (0.5 s doubled,
jittered) or the server's ``Retry-After`` (honoured up to 120 s); 4xx other than those (401, 400)
fail at once. ``social.server.backoff_s`` is the ``ollama`` backend's; this client keeps its own.
"""

from __future__ import annotations

from typing import Any

from g2nav_safe.config import StackSettings
from g2nav_safe.errors import MissingDependency
from g2nav_safe.social.backends.model_server import ModelServerBackend, ServerCallError, one_line
from g2nav_safe.social.prompt import data_url

__all__ = ["NO_KEY_PLACEHOLDER", "OpenAIBackend", "chat_messages"]

#: the key sent when ``social.server.api_key_env`` is ``''`` (vLLM and Ollama accept any)
NO_KEY_PLACEHOLDER = "EMPTY"


def chat_messages(prompt: Any) -> list[dict[str, Any]]:
    """The chat messages of ``prompt``: the system text, then the user text and every image as a data URL."""
    content: list[dict[str, Any]] = [{"type": "text", "text": prompt.user_text}]
    content += [{"type": "image_url", "image_url": {"url": data_url(jpeg)}} for jpeg in prompt.images_jpeg]
    return [{"role": "system", "content": prompt.system}, {"role": "user", "content": content}]


class OpenAIBackend(ModelServerBackend):
    """Social context from an OpenAI-compatible server (see the module docstring).

    Args:
        settings: ``settings.social.server`` names the server, model, key variable, timeout and
            retries; ``settings.social`` the prompt and the exchange log.
        camera: unused (the request carries its camera); the registry passes it to every backend.

    Raises:
        MissingDependency: the ``openai`` package is not installed (extra ``vlm``).
        ConfigError: no model name, or the key's variable is not set.
    """

    name = "openai"
    nominal_latency_s = 1.5

    def __init__(self, settings: StackSettings, camera: Any = None) -> None:
        try:
            import openai
        except ImportError as exc:
            raise MissingDependency("the openai social backend", "openai", "vlm") from exc
        super().__init__(settings, camera)
        from g2nav_safe.social.schema import response_format

        self._openai = openai
        self._response_format = response_format()
        self._client = openai.OpenAI(base_url=self.server.base_url,
                                     api_key=self._api_key if self._api_key is not None else NO_KEY_PLACEHOLDER,
                                     timeout=self.server.timeout_s, max_retries=self.server.max_retries,
                                     on_call_finished=self._finished)
        #: the client's account of the last call (attempts, retries, waits), or ``None``
        self.last_call: Any = None

    def _finished(self, event: Any) -> None:
        self.last_call = event

    def close(self) -> None:
        """Close the client's connections."""
        self._client.close()

    def request_arguments(self, prompt: Any) -> dict[str, Any]:
        """The keyword arguments of ``chat.completions.create`` for ``prompt``."""
        kwargs: dict[str, Any] = {"model": self.server.model, "messages": chat_messages(prompt),
                                  "response_format": self._response_format,
                                  "temperature": self.server.temperature, "max_tokens": self.server.max_tokens}
        if self.server.vllm_structured_outputs:
            kwargs["extra_body"] = {"structured_outputs": {"json": self._response_format["json_schema"]["schema"]}}
        return kwargs

    def _call(self, prompt: Any) -> str:
        oa = self._openai
        self.last_call = None
        try:
            completion = self._client.chat.completions.create(**self.request_arguments(prompt))
        except oa.APITimeoutError as exc:
            raise ServerCallError(f"timeout after {self.server.timeout_s:g} s{self._retries()}") from exc
        except oa.APIConnectionError as exc:
            cause = exc.__cause__ if exc.__cause__ is not None else exc
            raise ServerCallError(f"connection to {self.server.base_url} failed{self._retries()}: "
                                  f"{one_line(cause)}") from exc
        except oa.APIResponseValidationError as exc:
            raise ServerCallError(f"the server's response is not a chat completion: {one_line(exc)}") from exc
        except oa.APIStatusError as exc:
            hint = ""
            if exc.status_code == 404 and not self.server.base_url.rstrip("/").endswith("/v1"):
                hint = " (an OpenAI-compatible base URL usually ends in /v1)"
            raise ServerCallError(f"HTTP {exc.status_code}: {one_line(exc.message)}{self._retries()}{hint}") from exc
        except oa.OpenAIError as exc:
            raise ServerCallError(f"{type(exc).__name__}: {one_line(exc)}") from exc
        return self._reply_text(completion)

    def _retries(self) -> str:
        n = getattr(self.last_call, "retries_sent", None)
        return f" ({n} retries)" if n is not None else ""

    @staticmethod
    def _reply_text(completion: Any) -> str:
        """The text of the first choice; a refusal, no choice or an empty reply is a failed call."""
        choices = getattr(completion, "choices", None)
        if not isinstance(choices, list):
            extra = getattr(completion, "model_extra", None) or {}
            err = extra.get("error")
            if err:  # an error body sent with status 200
                err = err.get("message", err) if isinstance(err, dict) else err
                raise ServerCallError(f"the server says: {one_line(err, 200)}")
            shown = one_line(completion, 120) if isinstance(completion, str | list) else f"choices = {choices!r}"
            raise ServerCallError(f"the server's response is not a chat completion: {shown}")
        if not choices:
            raise ServerCallError("the server returned no choices")
        message = choices[0].message
        refusal = getattr(message, "refusal", None)
        if refusal:
            raise ServerCallError(f"the model refused: {one_line(refusal, 200)}", raw_text=str(refusal))
        text = message.content
        if not text:
            raise ServerCallError(f"empty reply (finish_reason {choices[0].finish_reason})")
        return str(text)
