"""The audit record: its schema, JSON-safe values, canonical JSON and hash, and unsealed records.

A record is one JSON object per line::

    {"schema": 1, "seq": n, "time_s": ..., "cycle": ..., "guard": "reflex",
     "action": "BRAKE", "reason": "unregistered_points_in_zone", "state_change": true,
     "cmd_in": {"v": .., "omega": .., "vy": ..}, "cmd_out": {...}, "evidence": {...},
     "prev": "<hash of the previous line, or 64 zeros>", "hash": "<sha256 hex>"}

``hash`` is the SHA-256 of the canonical JSON (``sort_keys=True``,
``separators=(',', ':')``, ASCII) of the record without ``hash``; ``prev`` is
the previous line's ``hash`` (64 zeros for the first line) and ``seq`` counts
from 0. So an edited line fails its own hash, and a removed, inserted or
reordered line breaks the chain at the first line after the change.

An unkeyed chain protects only against accidents: anyone can rewrite a record
and recompute every hash after it. A *keyed* log (written with a secret key,
:mod:`guards.audit.keys`) seals each record with ``"mac": "hmac-sha256"`` and
``"key_id"`` (:func:`key_id`, a tag that names the key without revealing it) and
its ``hash`` is the HMAC-SHA256 of the same canonical JSON under the key: without
the key a changed record cannot be resealed. The key itself is never written.
Removing lines from the *end* of a log cannot be detected from the log alone:
the anchor file (:mod:`guards.audit.anchor`) keeps the count and last hash apart.

Values in ``evidence`` and the commands are made JSON-safe: numpy scalars
become Python numbers, small arrays lists, other objects their ``str``, and
non-finite floats the strings ``"inf"``, ``"-inf"`` and ``"nan"`` (JSON has no
such numbers, and ``null`` would lose which one it was).

Producers (the guard chain, the pipeline) make unsealed records with
:func:`make_record`; :class:`RecordChain` seals them (``schema``, ``seq``,
``prev``, ``hash``) for the sinks in :mod:`guards.audit.sinks`.
"""

from __future__ import annotations

import enum
import hashlib
import hmac
import json
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from g2nav_safe.types import Twist2D

__all__ = [
    "FIELDS",
    "MAC",
    "NOT_GUARDS",
    "SCHEMA",
    "ZERO_HASH",
    "RecordChain",
    "canonical_json",
    "json_safe",
    "key_id",
    "make_record",
    "pipeline_record",
    "record_hash",
]

SCHEMA = 1
ZERO_HASH = "0" * 64
#: the ``mac`` field of a keyed record (an unkeyed record has no ``mac`` and no ``key_id``)
MAC = "hmac-sha256"
#: the fields of a sealed record
FIELDS = ("schema", "seq", "time_s", "cycle", "guard", "action", "reason", "state_change", "cmd_in",
          "cmd_out", "evidence", "prev", "hash")
#: record sources that are not guard decisions: the planner's state (no plan, fallback), the
#: pipeline's own fail-closed stops (cycle errors) and the audit log's own records (records
#: dropped from a full queue, a log ended by a write failure); they are not intervention cycles
NOT_GUARDS = ("planner", "pipeline", "audit", "social")


def json_safe(value: Any) -> Any:
    """``value`` as plain JSON data (see this module's docstring for the rules)."""
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, enum.Enum):
        return json_safe(value.value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        f = float(value)
        if math.isnan(f):
            return "nan"
        if math.isinf(f):
            return "inf" if f > 0 else "-inf"
        return f
    if isinstance(value, Twist2D):
        return {"v": json_safe(value.v), "omega": json_safe(value.omega), "vy": json_safe(value.vy)}
    if isinstance(value, Mapping):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    return str(value)


def canonical_json(obj: Any) -> str:
    """The canonical JSON text the hashes are computed over."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False)


def record_hash(record: Mapping[str, Any], key: bytes | None = None) -> str:
    """Hex digest of the canonical JSON of ``record`` without its ``hash`` field.

    SHA-256 without ``key``; HMAC-SHA256 under ``key`` with it.
    """
    body = {k: v for k, v in record.items() if k != "hash"}
    data = canonical_json(body).encode("ascii")
    if key is None:
        return hashlib.sha256(data).hexdigest()
    return hmac.new(key, data, hashlib.sha256).hexdigest()


def key_id(key: bytes) -> str:
    """A 16-hex-digit tag naming ``key`` in the records and anchors (an HMAC of a constant, not the key)."""
    return hmac.new(key, b"g2nav-safe audit key id", hashlib.sha256).hexdigest()[:16]


def _twist_dict(cmd: Any) -> dict[str, Any]:
    if isinstance(cmd, Mapping):
        return {k: json_safe(cmd.get(k, 0.0)) for k in ("v", "omega", "vy")}
    if cmd is None:
        return {"v": 0.0, "omega": 0.0, "vy": 0.0}
    return {"v": json_safe(getattr(cmd, "v", "nan")), "omega": json_safe(getattr(cmd, "omega", "nan")),
            "vy": json_safe(getattr(cmd, "vy", 0.0))}


def make_record(time_s: float, cycle: int, guard: str, action: Any, reason: Any, cmd_in: Any, cmd_out: Any,
                evidence: Mapping[str, Any] | None = None, state_change: bool = True) -> dict[str, Any]:
    """An unsealed audit record (JSON-safe), ready for a sink's ``write``.

    Args:
        time_s: cycle time [s].
        cycle: cycle counter.
        guard: who decided (a guard name, ``"planner"``, ``"pipeline"``).
        action: an :class:`~guards.base.Action` (written by name) or a string.
        reason: a :class:`~guards.base.Reason` (written by value) or a string.
        cmd_in, cmd_out: commands (:class:`Twist2D` or mappings with v, omega, vy).
        evidence: small mapping of numbers/strings.
        state_change: whether this record marks a change of the guard's state.
    """
    action_name = action.name if isinstance(action, enum.Enum) else str(action)
    reason_value = reason.value if isinstance(reason, enum.Enum) else str(reason)
    return {"time_s": json_safe(time_s), "cycle": json_safe(cycle), "guard": str(guard),
            "action": action_name, "reason": reason_value, "state_change": bool(state_change),
            "cmd_in": _twist_dict(cmd_in), "cmd_out": _twist_dict(cmd_out),
            "evidence": json_safe(dict(evidence or {}))}


pipeline_record = make_record
"""Alias of :func:`make_record` for records the pipeline writes itself (planner fallback, cycle errors)."""


class RecordChain:
    """Seals records: assigns ``schema``, ``seq``, ``prev`` and ``hash`` (and ``mac``, ``key_id`` with a key).

    Args:
        last_hash, next_seq: where the chain continues.
        key: the secret key of a keyed chain (``None``: plain SHA-256).
    """

    def __init__(self, last_hash: str = ZERO_HASH, next_seq: int = 0, key: bytes | None = None) -> None:
        self.last_hash = last_hash
        self.next_seq = next_seq
        self.key = key
        self.key_id = key_id(key) if key is not None else None

    def seal(self, record: Mapping[str, Any], commit: bool = True) -> tuple[dict[str, Any], str]:
        """``(sealed record, its line)``; with ``commit=False`` the chain does not advance
        (call :meth:`commit` once the line is stored)."""
        body = {k: json_safe(v) for k, v in record.items()
                if k not in ("schema", "seq", "prev", "hash", "mac", "key_id")}
        body["schema"] = SCHEMA
        body["seq"] = self.next_seq
        body["prev"] = self.last_hash
        if self.key is not None:
            body["mac"] = MAC
            body["key_id"] = self.key_id
        sealed = dict(body)
        sealed["hash"] = record_hash(body, self.key)
        if commit:
            self.commit(sealed)
        return sealed, canonical_json(sealed) + "\n"

    def commit(self, sealed: Mapping[str, Any]) -> None:
        """Advance the chain past ``sealed`` (a record :meth:`seal` made with ``commit=False``)."""
        self.last_hash = sealed["hash"]
        self.next_seq = sealed["seq"] + 1
