"""The tolerant reply parser: any text a model (or a broken server) sends -> a :class:`SocialReply`.

Accepted forms, tried in this order:

1. a JSON object in a code fence (```` ```json {...} ``` ````), 2. the whole text as JSON, 3. the first JSON
object inside prose that has the reply's keys (at most :data:`MAX_JSON_STARTS` ``{`` are tried), 4. free-text score lines,
one object a line: ``person_3: 4``, ``id 3: score 4``, ``3 -> 4``, ``- track 3 = -1 (leader)``;
the score ends the line or punctuation follows it (``Step 1: 2 people ahead`` is prose, not a score).

A JSON reply is ``{"objects": [{"id", "relevant", "score", "depth_ok", "heading_ok", "reason"}, ...],
"traversable": [...], "non_traversable": [...]}`` (:mod:`g2nav_safe.social.schema`); a bare list of object
entries is taken as ``objects``, and so is a mapping ``{"3": {...}}`` or ``{"3": 4}``. Per entry: an id not in the request, a repeated id (the first is kept), a
missing, non-numeric or non-finite score reject the entry; a score outside [-1, 5] is clamped and noted; a
flag that is not a boolean keeps its default (``True``: no verification action) and is noted; the reason is
cut to :data:`REASON_MAX_CHARS`. A ground label must be a short plain word (:data:`LABEL_RE`, at most
:data:`LABEL_MAX_CHARS`); a label given as both traversable and not is kept as non-traversable only (the
cautious reading). Everything not used is a :class:`Rejection` (``what``, ``why``) in ``reply.rejected``.

The parser never raises: text that yields nothing usable gives ``error`` set and no assessment, and the
work is bounded (text cut at :data:`MAX_TEXT_CHARS`, at most :data:`MAX_ENTRIES` entries and
:data:`MAX_LINES` lines looked at). Pure Python: no pydantic needed.
"""

from __future__ import annotations

import json
import logging
import math
import re
from typing import Any

from g2nav_safe.social.types import (
    SCORE_MAX,
    SCORE_MIN,
    ObjectAssessment,
    Rejection,
    SocialReply,
    SocialRequest,
)

__all__ = ["LABEL_MAX_CHARS", "LABEL_RE", "MAX_TEXT_CHARS", "NO_REPLY_ERROR", "REASON_MAX_CHARS",
           "clean_text", "parse_reply"]

logger = logging.getLogger(__name__)

#: reply text beyond this many characters (256 KiB of ASCII) is cut before parsing
MAX_TEXT_CHARS = 256 * 1024
#: an object's reason is cut to this many characters
REASON_MAX_CHARS = 200
#: a ground label's longest accepted form
LABEL_MAX_CHARS = 40
#: a ground label: a plain lower-case word or words (``car-park``, ``car park``, ``sidewalk_2``)
LABEL_RE = re.compile(r"[a-z][a-z0-9_\- ]*")
#: at most this many object entries (or labels per list) are looked at
MAX_ENTRIES = 1000
#: at most this many ``{`` positions are tried as the start of a JSON object inside prose
MAX_JSON_STARTS = 64
#: at most this many lines are looked at for free-text scores
MAX_LINES = 5000
#: at most this many rejections are recorded (the rest are counted in one)
MAX_REJECTIONS = 200
#: the error of a reply in which nothing could be read
NO_REPLY_ERROR = "no JSON object or score lines in the reply"

_FENCE_RE = re.compile(r"```[ \t]*(?:json|JSON|javascript)?[ \t]*\r?\n?(.*?)```", re.DOTALL)
# one score line: optional bullet, optional name (person_3, id 3, track #3, obj-3), the id, a separator, an
# optional "score", the number. No nested quantifiers: linear time on any line.
_LINE_RE = re.compile(
    r"^[ \t>*\-\u2022]*"
    r"(?:[A-Za-z][A-Za-z]{0,30}[ \t_#\-]{0,3})?"
    r"(\d{1,9})[ \t]*"
    r"(?::|->|=>|=|\u2192)[ \t]*"
    r"(?:score[ \t]*[:=]?[ \t]*)?"
    r"([-+]?(?:\d{1,6}(?:\.\d{0,6})?|\.\d{1,6})|[-+]?nan|[-+]?inf(?:inity)?)"
    r"(?=[ \t]*(?:$|[,;/(\[|\-\u2013\u2014]|\.(?!\d)))",  # the line ends or punctuation follows: not prose
    re.IGNORECASE)
_LINE_MAX_CHARS = 200
_ID_RE = re.compile(r"\s*(?:[A-Za-z][A-Za-z ]{0,30}[ _#\-]?|#)?(\d{1,12})\s*")
_CONTROL_RE = re.compile(r"[\x00-\x1f\x7f-\x9f\u2028\u2029]+")
_TRUE = frozenset({"true", "yes", "1", "ok"})
_FALSE = frozenset({"false", "no", "0"})


def clean_text(value: str, max_chars: int) -> str:
    """``value`` on one line (control characters and line breaks -> one space, unpaired surrogates dropped),
    stripped and cut to ``max_chars``."""
    one_line = _CONTROL_RE.sub(" ", value[: 4 * max_chars + 16])
    one_line = one_line.encode("utf-8", "ignore").decode("utf-8")
    return one_line.strip()[:max_chars]


def _show(value: Any) -> str:
    """A short printable form of a JSON value for a rejection (containers by their type only)."""
    if isinstance(value, (dict, list)):
        return f"a JSON {'object' if isinstance(value, dict) else 'list'}"
    return clean_text(repr(value), 40)


class _Notes:
    """The rejections of one parse, bounded."""

    def __init__(self) -> None:
        self.items: list[Rejection] = []
        self.dropped = 0

    def add(self, what: str, why: str) -> None:
        if len(self.items) < MAX_REJECTIONS:
            self.items.append(Rejection(what, why))
        else:
            self.dropped += 1

    def done(self) -> tuple[Rejection, ...]:
        if self.dropped:
            return (*self.items, Rejection("rejected", f"{self.dropped} more rejections not recorded"))
        return tuple(self.items)


def _json_candidates(text: str) -> list[Any]:
    """The JSON values found in ``text``, most explicit first: fenced blocks, the whole text, objects in prose."""
    found: list[Any] = []
    decoder = json.JSONDecoder()

    def load(chunk: str) -> None:
        try:
            found.append(json.loads(chunk))
        except (ValueError, RecursionError):
            pass

    for m in _FENCE_RE.finditer(text):
        load(m.group(1).strip())
        if len(found) >= 4:
            return found
    stripped = text.strip()
    if stripped[:1] in "{[":
        load(stripped)
    if found:
        return found
    start, tries = text.find("{"), 0
    while start >= 0 and tries < MAX_JSON_STARTS:
        tries += 1
        try:
            value, end = decoder.raw_decode(text, start)
        except (ValueError, RecursionError):
            start = text.find("{", start + 1)
            continue
        found.append(value)
        start = text.find("{", end)
    return found


def _pick(candidates: list[Any]) -> tuple[dict[str, Any] | list[Any] | None, bool]:
    """The reply among ``candidates`` (a dict with one of the reply's keys, else a list of entries) and
    whether one of them was a JSON object/list at all."""
    any_json = False
    for value in candidates:
        if isinstance(value, dict):
            any_json = True
            if any(_key(value, k) is not None for k in ("objects", "traversable", "non_traversable")):
                return value, True
        elif isinstance(value, list):
            any_json = True
            if value and all(isinstance(v, dict) for v in value[:MAX_ENTRIES]):
                return value, True
    return None, any_json


_ALIASES = {
    "objects": ("objects", "assessments", "object_assessments"),
    "traversable": ("traversable", "traversable_labels"),
    "non_traversable": ("non_traversable", "non_traversable_labels", "non-traversable", "not_traversable"),
}


def _key(data: dict[str, Any], name: str) -> Any:
    for alias in _ALIASES[name]:
        if alias in data:
            return data[alias]
    return None


def _as_id(value: Any) -> int | None:
    """An object id from an int, an integral float, or a string such as ``"3"``, ``"person_3"``, ``"#3"``."""
    if isinstance(value, bool):
        return None
    if isinstance(value, int):
        return value if abs(value) < 2 ** 62 else None
    if isinstance(value, float):
        return int(value) if math.isfinite(value) and value.is_integer() and abs(value) < 2 ** 53 else None
    if isinstance(value, str) and len(value) <= 64:
        m = _ID_RE.fullmatch(value)
        return int(m.group(1)) if m else None
    return None


def _as_score(value: Any) -> float | None:
    """A finite score from a number or a numeric string (``None`` otherwise: bool, text, NaN, inf)."""
    if isinstance(value, bool):
        return None
    if isinstance(value, int):
        return float(max(min(value, 10 ** 6), -(10 ** 6)))
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, str) and len(value) <= 32:
        try:
            v = float(value.strip())
        except ValueError:
            return None
        return v if math.isfinite(v) else None
    return None


def _as_flag(value: Any) -> bool | None:
    if isinstance(value, bool):
        return value
    if isinstance(value, int) and value in (0, 1):
        return bool(value)
    if isinstance(value, str) and len(value) <= 8:
        word = value.strip().lower()
        if word in _TRUE:
            return True
        if word in _FALSE:
            return False
    return None


def _clamped(score: float, what: str, notes: _Notes) -> float:
    if score < SCORE_MIN or score > SCORE_MAX:
        clamped = min(max(score, SCORE_MIN), SCORE_MAX)
        notes.add(what, f"score {score:g} outside [{SCORE_MIN:g}, {SCORE_MAX:g}]; clamped to {clamped:g}")
        return clamped
    return score


class _Assessments:
    """Accepted assessments of one reply, in order, with the checks every source (JSON, lines) shares."""

    def __init__(self, request: SocialRequest, notes: _Notes) -> None:
        self.allowed = request.object_ids
        self.notes = notes
        self.by_id: dict[int, ObjectAssessment] = {}

    def admit(self, what: str, raw_id: Any) -> int | None:
        """The id if it may get an assessment: known to the request and not seen before."""
        oid = _as_id(raw_id)
        if oid is None:
            self.notes.add(f"{what}.id", f"missing or not an integer id: {_show(raw_id)}")
            return None
        if oid not in self.allowed:
            self.notes.add(f"{what}.id", f"id {oid} was not in the request")
            return None
        if oid in self.by_id:
            self.notes.add(f"{what}.id", f"id {oid} appeared before; the first is kept")
            return None
        return oid

    def add(self, assessment: ObjectAssessment) -> None:
        self.by_id[assessment.object_id] = assessment


def _entry(i: int, entry: Any, acc: _Assessments, notes: _Notes) -> None:
    """Check one JSON object entry and add its assessment, or record why not."""
    what = f"objects[{i}]"
    if not isinstance(entry, dict):
        notes.add(what, f"not a JSON object: {type(entry).__name__}")
        return
    oid = acc.admit(what, entry.get("id", entry.get("object_id")))
    if oid is None:
        return
    flags: dict[str, bool] = {}
    for name in ("relevant", "depth_ok", "heading_ok"):
        if name not in entry:
            continue
        flag = _as_flag(entry[name])
        if flag is None:
            notes.add(f"{what}.{name}", f"not true or false: {_show(entry[name])}; default kept")
        else:
            flags[name] = flag
    relevant = flags.get("relevant", True)
    if entry.get("score") is None:
        if relevant:
            notes.add(f"{what}.score", f"id {oid}: no score")
            return
        score = 0.0  # irrelevant and unscored: the types' rule, ignored
    else:
        parsed = _as_score(entry["score"])
        if parsed is None:
            notes.add(f"{what}.score", f"id {oid}: not a finite number: {_show(entry['score'])}")
            return
        score = _clamped(parsed, f"{what}.score", notes)
    reason = entry.get("reason", "")
    if not isinstance(reason, str):
        notes.add(f"{what}.reason", "not a string; dropped")
        reason = ""
    elif len(reason) > REASON_MAX_CHARS:
        notes.add(f"{what}.reason", f"{len(reason)} characters; cut to {REASON_MAX_CHARS}")
    acc.add(ObjectAssessment(object_id=oid, relevant=relevant, score=score,
                             depth_ok=flags.get("depth_ok", True), heading_ok=flags.get("heading_ok", True),
                             reason=clean_text(reason, REASON_MAX_CHARS)))


def _labels(name: str, value: Any, notes: _Notes) -> list[str]:
    """The valid labels of one list (lower-cased, stripped, unique, in order)."""
    if value is None:
        return []
    if not isinstance(value, list):
        notes.add(name, f"not a list of labels: {type(value).__name__}")
        return []
    out: list[str] = []
    for j, item in enumerate(value[:MAX_ENTRIES]):
        label = item.strip().lower() if isinstance(item, str) and len(item) <= 4 * LABEL_MAX_CHARS else None
        if label is None or len(label) > LABEL_MAX_CHARS or not LABEL_RE.fullmatch(label):
            shown = clean_text(item, LABEL_MAX_CHARS) if isinstance(item, str) else _show(item)
            notes.add(f"{name}[{j}]", f"not a short plain label (letters, digits, ' ', '_', '-'; at most "
                                      f"{LABEL_MAX_CHARS} characters): {shown!r}")
            continue
        if label not in out:
            out.append(label)
    if len(value) > MAX_ENTRIES:
        notes.add(name, f"{len(value)} labels; only the first {MAX_ENTRIES} looked at")
    return out


def _by_id(entries: Any) -> Any:
    """A mapping ``{id: entry}`` or ``{id: score}`` (a form models like) as the list form; anything else as is."""
    if not isinstance(entries, dict):
        return entries
    return [{**v, "id": v.get("id", k)} if isinstance(v, dict) else {"id": k, "score": v}
            for k, v in list(entries.items())[: MAX_ENTRIES + 1]]


def _from_json(data: dict[str, Any] | list[Any], acc: _Assessments,
               notes: _Notes) -> tuple[list[str], list[str], bool]:
    """Fill ``acc`` from a JSON reply; the two label lists, and whether the reply had an object list."""
    if isinstance(data, list):
        entries: Any = data
        trav: list[str] = []
        non: list[str] = []
    else:
        entries = _by_id(_key(data, "objects"))
        trav = _labels("traversable", _key(data, "traversable"), notes)
        non = _labels("non_traversable", _key(data, "non_traversable"), notes)
    has_objects = isinstance(entries, list)
    if entries is not None and not has_objects:
        notes.add("objects", f"not a list: {type(entries).__name__}")
    if has_objects:
        for i, entry in enumerate(entries[:MAX_ENTRIES]):
            _entry(i, entry, acc, notes)
        if len(entries) > MAX_ENTRIES:
            notes.add("objects", f"{len(entries)} entries; only the first {MAX_ENTRIES} looked at")
    both = [label for label in trav if label in non]
    for label in both:
        notes.add("traversable", f"{label!r} is also non-traversable; kept as non-traversable")
    return [label for label in trav if label not in non], non, has_objects


def _from_lines(text: str, acc: _Assessments, notes: _Notes) -> bool:
    """Fill ``acc`` from free-text score lines; whether any line looked like one."""
    seen = False
    for n, line in enumerate(text.splitlines()[:MAX_LINES]):
        m = _LINE_RE.match(line[:_LINE_MAX_CHARS])
        if m is None:
            continue
        seen = True
        what = f"line {n + 1}"
        oid = acc.admit(what, int(m.group(1)))
        if oid is None:
            continue
        score = _as_score(m.group(2))
        if score is None:
            notes.add(f"{what}.score", f"id {oid}: not a finite number: {m.group(2)!r}")
            continue
        acc.add(ObjectAssessment(object_id=oid, score=_clamped(score, f"{what}.score", notes)))
    return seen


def parse_reply(text: str, request: SocialRequest, backend: str, latency_s: float = 0.0,
                model: str = "") -> SocialReply:
    """Read a model's reply text into a :class:`SocialReply` about ``request``; never raises.

    Args:
        text: the reply as received (any text).
        request: the request it answers (its ids are the only ones accepted).
        backend: the backend's name, copied into the reply.
        latency_s: the call's duration [s], copied into the reply.
        model: the model's name, copied into the reply.

    Returns:
        The reply: ``error`` is ``None`` when something usable was read (its ``rejected`` says what was
        not), else says why nothing was (then ``assessments`` is empty).
    """
    notes = _Notes()
    try:
        if not isinstance(text, str):
            return SocialReply.failed(request, backend, f"the reply is not text: {type(text).__name__}",
                                      latency_s=latency_s, model=model)
        if len(text) > MAX_TEXT_CHARS:
            notes.add("text", f"{len(text)} characters; cut to the first {MAX_TEXT_CHARS}")
            text = text[:MAX_TEXT_CHARS]
        acc = _Assessments(request, notes)
        trav: list[str] = []
        non: list[str] = []
        data, any_json = _pick(_json_candidates(text))
        if data is not None:
            trav, non, has_objects = _from_json(data, acc, notes)
            if not has_objects and not trav and not non:
                error: str | None = "the JSON reply has no usable objects, traversable or non_traversable list"
            elif has_objects and not acc.by_id and not trav and not non and request.objects:
                error = "no usable object in the reply (every entry was rejected)" if notes.items else None
            else:
                error = None
        elif _from_lines(text, acc, notes):
            error = None if acc.by_id else "no usable score line in the reply (every line was rejected)"
        else:
            error = ("a JSON value without the reply's keys (objects, traversable, non_traversable)"
                     if any_json else NO_REPLY_ERROR)
        return SocialReply(request_stamp_s=request.stamp_s, backend=backend,
                           assessments={} if error else dict(acc.by_id),
                           traversable_labels=() if error else tuple(trav),
                           non_traversable_labels=() if error else tuple(non),
                           rejected=notes.done(), latency_s=latency_s, error=error, raw_text=text, model=model)
    except Exception as exc:  # noqa: BLE001 - a parser bug must not take the worker down: a failed reply
        logger.warning("social reply parser failed: %r", exc)
        return SocialReply.failed(request, backend, f"parser error: {type(exc).__name__}",
                                  latency_s=latency_s, raw_text=text if isinstance(text, str) else "",
                                  model=model)
