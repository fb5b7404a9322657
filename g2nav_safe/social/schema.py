"""The structured reply a model is asked for: pydantic models and the JSON schema a server's structured output
takes (``response_format={"type": "json_schema", "json_schema": {"name": REPLY_SCHEMA_NAME, "schema":
reply_json_schema(), "strict": True}}``; Ollama's ``format``; vLLM's ``structured_outputs``).

The schema constrains what a server generates; it is not trusted: every reply still goes through the
tolerant parser (:func:`g2nav_safe.social.parse.parse_reply`), which rejects unknown ids, clamps scores and
bounds strings whether or not the server honoured the schema.

Needs pydantic (extra ``vlm``); the parser does not.
"""

from __future__ import annotations

import copy
from typing import Any

from g2nav_safe.errors import MissingDependency
from g2nav_safe.social.types import DEFAULT_SCORE, SCORE_MAX, SCORE_MIN

try:
    from pydantic import BaseModel, ConfigDict, Field
except ImportError as exc:  # pragma: no cover - the test install has pydantic
    raise MissingDependency("the social reply schema", "pydantic", "vlm") from exc

__all__ = ["REPLY_SCHEMA_NAME", "ObjectReply", "ReplyModel", "reply_json_schema", "response_format"]

#: the schema's name in ``response_format`` (letters, digits, ``_`` and ``-`` only)
REPLY_SCHEMA_NAME = "social_reply"


class ObjectReply(BaseModel):
    """What the model says about one tracked object of the request.

    Attributes:
        id: the object's id as given in the scene list.
        relevant: whether it matters for the robot's path.
        score: social score in [-1, 5]: -1 a leader to follow, 0 ignore, 3 default, 5 safety-critical.
        depth_ok: the registered position (range) agrees with the images.
        heading_ok: the tracked velocity's direction agrees with the images.
        reason: a short reason.
    """

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    id: int
    relevant: bool = True
    score: float = Field(default=DEFAULT_SCORE, ge=SCORE_MIN, le=SCORE_MAX)
    depth_ok: bool = True
    heading_ok: bool = True
    reason: str = ""


class ReplyModel(BaseModel):
    """The whole reply: per-object assessments and the ground labels the robot may use / must keep off."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    objects: list[ObjectReply]
    traversable: list[str] = []
    non_traversable: list[str] = []


# keywords that strict structured-output implementations reject or that only document
_DROP_KEYS = ("title", "default", "description")


def _inline(node: Any, defs: dict[str, Any]) -> Any:
    """``node`` with every ``{"$ref": "#/$defs/X"}`` replaced by a copy of ``X`` (recursively)."""
    if isinstance(node, dict):
        if "$ref" in node:
            name = str(node["$ref"]).rsplit("/", 1)[-1]
            return _inline(copy.deepcopy(defs[name]), defs)
        return {k: _inline(v, defs) for k, v in node.items() if k != "$defs"}
    if isinstance(node, list):
        return [_inline(v, defs) for v in node]
    return node


def _strict(node: Any) -> Any:
    """Make ``node`` strict-mode compatible: every object closed (``additionalProperties: false``) with
    all its properties required; titles and defaults dropped."""
    if isinstance(node, dict):
        out = {k: _strict(v) for k, v in node.items() if k not in _DROP_KEYS}
        if out.get("type") == "object" and "properties" in node:
            out["properties"] = {k: _strict(v) for k, v in node["properties"].items()}
            out["required"] = list(node["properties"])
            out["additionalProperties"] = False
        return out
    if isinstance(node, list):
        return [_strict(v) for v in node]
    return node


def reply_json_schema() -> dict[str, Any]:
    """The reply's JSON schema for a server's structured output (a fresh dict on each call).

    Self-contained (no ``$ref``/``$defs``: some grammar compilers do not follow them), every object closed and
    every property required (OpenAI's ``strict: true`` demands both), the score bounded by ``minimum`` /
    ``maximum``.
    """
    raw = ReplyModel.model_json_schema()
    return _strict(_inline(raw, raw.get("$defs", {})))


def response_format() -> dict[str, Any]:
    """The OpenAI ``response_format`` argument that asks for :func:`reply_json_schema`, strict."""
    return {"type": "json_schema",
            "json_schema": {"name": REPLY_SCHEMA_NAME, "schema": reply_json_schema(), "strict": True}}
