"""The applied social context: which reply counts, and what it does to a perception result.

:class:`SocialState` is the loop's side of the social stage. Replies arrive whenever the
backend finishes (:mod:`g2nav_safe.social.worker`); :meth:`SocialState.offer` keeps one of
them as the *applied* reply, and every control cycle :meth:`SocialState.apply` writes that
reply's scores into the cycle's perception result. The rules (issue 12, "Asynchronous,
never blocking" and "Upstream verification"):

- a reply is applied only if its call succeeded, it is about a snapshot newer than the
  applied one (``request_stamp_s``), that snapshot is at most ``social.max_reply_age_s``
  old, and its stamp is not in the future;
- objects the applied reply covers get its score (an irrelevant object without a score of
  its own has 0 there: :func:`~g2nav_safe.social.parse.parse_reply` decides it, it knows
  whether a score was given), objects it does not cover keep ``score=None`` (the costmap's default 3),
  assessments about ids that are gone are dropped;
- once the applied reply is older than ``max_reply_age_s`` every score returns to the
  default: a stale context never lingers;
- with ``social.verify``: a depth mismatch asks perception to re-register the object once
  per reply (:class:`VerificationAction` ``"depth"``), a heading mismatch raises the
  object's score by ``heading_score_bump`` (capped at :data:`SCORE_MAX`) until a later
  reply says its heading is fine (or the id is gone), and asks the tracker to widen its
  velocity uncertainty once per reply (``"heading"``).

Only ``TrackedObject.score`` (and, when given, the traversable mask) is ever changed: the
cloud, its registered mask, the positions and velocities are passed on as they are, so the
obstacle layer and every guard decision are the same with or without this stage.
"""

from __future__ import annotations

import copy
import dataclasses
import logging
import math
from collections import Counter
from dataclasses import dataclass
from typing import Any

import numpy as np

from g2nav_safe.config import StackSettings
from g2nav_safe.errors import InputError
from g2nav_safe.perception.types import PerceptionResult
from g2nav_safe.social.types import DEFAULT_SCORE, SCORE_MAX, ObjectAssessment, SocialReply, clamp_score
from g2nav_safe.types import TrackedObject, TraversableMask

logger = logging.getLogger(__name__)

__all__ = ["OFFER_REASONS", "SocialState", "VerificationAction", "carry_out"]

#: a reply stamped this far after ``now_s`` [s] is still taken as "now" (rounding of stamps)
FUTURE_TOLERANCE_S = 1e-6

#: the counter keys of :attr:`SocialState.counts`, one per outcome of :meth:`SocialState.offer`
OFFER_REASONS: tuple[str, ...] = ("applied", "failed", "older", "too_old", "future", "bad_stamp", "malformed")

_VERIFY_KINDS = ("depth", "heading")


@dataclass(frozen=True)
class VerificationAction:
    """One upstream-verification step the caller performs on perception.

    ``"depth"``: the registered depth disagrees with the images; the caller re-registers the
    object (``StackPerception.reregister(object_id)``). ``"heading"``: the tracked heading
    disagrees; the caller widens its velocity uncertainty (``tracker.inflate_velocity(object_id)``).
    :func:`carry_out` does either. Audited as its own record (not a guard intervention): :meth:`as_record`.

    Attributes:
        kind: ``"depth"`` or ``"heading"``.
        object_id: the track id.
        request_stamp_s: the stamp of the reply's request [s].
        reason: the reply's reason for the object (bounded, for the audit log).
    """

    kind: str
    object_id: int
    request_stamp_s: float
    reason: str = ""

    def __post_init__(self) -> None:
        if self.kind not in _VERIFY_KINDS:
            raise InputError("verification.kind", "one of " + ", ".join(_VERIFY_KINDS), repr(self.kind))
        object.__setattr__(self, "object_id", int(self.object_id))
        object.__setattr__(self, "request_stamp_s", float(self.request_stamp_s))
        object.__setattr__(self, "reason", str(self.reason)[:200])

    def as_record(self) -> dict[str, Any]:
        """The audit record's evidence: ``kind``, ``object_id``, ``request_stamp_s``, ``reason``."""
        return {"kind": self.kind, "object_id": self.object_id, "request_stamp_s": self.request_stamp_s,
                "reason": self.reason}


class SocialState:
    """The applied social context of one robot (see the module docstring for the rules).

    Typical cycle: ``for r in arrived: state.offer(r, t)``; ``result = state.apply(result, t)``;
    ``for a in state.verification_actions(): ...``.

    Args:
        settings: the stack settings (``social.max_reply_age_s``, ``social.verify``,
            ``social.heading_score_bump`` are read).

    Attributes:
        counts: how many offered replies had each outcome (keys :data:`OFFER_REASONS`).
    """

    def __init__(self, settings: StackSettings) -> None:
        if not isinstance(settings, StackSettings):
            raise InputError("settings", "a StackSettings", f"got {type(settings).__name__}")
        self.settings = settings
        self.max_age_s = float(settings.social.max_reply_age_s)
        self.verify = bool(settings.social.verify)
        self.bump = float(settings.social.heading_score_bump)
        self.counts: Counter[str] = Counter({k: 0 for k in OFFER_REASONS})
        self._applied: SocialReply | None = None
        self._last_stamp_s = -math.inf  # stays after expiry: an older reply is still refused
        self._heading_flags: set[int] = set()
        self._actions: list[VerificationAction] = []
        self._expired_logged = False

    @property
    def applied(self) -> SocialReply | None:
        """The reply in force (``None``: none yet, or it expired)."""
        return self._applied

    @property
    def applied_stamp_s(self) -> float | None:
        """``request_stamp_s`` of the newest reply ever applied [s] (``None``: none yet)."""
        return None if self._last_stamp_s == -math.inf else self._last_stamp_s

    @property
    def heading_flags(self) -> frozenset[int]:
        """Ids whose heading the applied replies flagged and no later reply cleared."""
        return frozenset(self._heading_flags)

    def reset(self) -> None:
        """Forget the applied reply, the flags and the pending actions (counts stay)."""
        self._applied = None
        self._last_stamp_s = -math.inf
        self._heading_flags.clear()
        self._actions.clear()

    def offer(self, reply: SocialReply, now_s: float) -> tuple[bool, str]:
        """Take ``reply`` as the applied one if it passes the rules.

        Args:
            reply: a backend's reply.
            now_s: the current time [s] (the clock of the request stamps).

        Returns:
            ``(True, "applied")``, or ``(False, reason)``: ``"failed: <error>"``, ``"older than the
            applied reply"``, ``"too old: 7.2 s > 5 s"``, ``"from the future: ..."`` or
            ``"bad stamp: ..."``, ``"malformed: ..."`` (an assessment that is not an
            :class:`~g2nav_safe.social.types.ObjectAssessment` filed under its own id); the
            outcome is counted in :attr:`counts`.

        Raises:
            InputError: ``reply`` is not a :class:`SocialReply` or ``now_s`` is not a finite time.
        """
        if not isinstance(reply, SocialReply):
            raise InputError("reply", "a SocialReply", f"got {type(reply).__name__}")
        now = _finite_time("now_s", now_s)
        stamp = reply.request_stamp_s
        if not reply.ok:
            return self._refuse("failed", f"failed: {str(reply.error)[:200]}")
        if not isinstance(stamp, (int, float)) or isinstance(stamp, bool) or not math.isfinite(stamp):
            return self._refuse("bad_stamp", f"bad stamp: {stamp!r}")
        if stamp > now + FUTURE_TOLERANCE_S:
            return self._refuse("future", f"from the future: stamp {stamp:.3f} s > now {now:.3f} s")
        problem = _malformed(reply)
        if problem:
            return self._refuse("malformed", f"malformed: {problem}")
        if stamp <= self._last_stamp_s:
            return self._refuse("older", "older than the applied reply")
        age = now - stamp
        if age > self.max_age_s:
            return self._refuse("too_old", f"too old: {age:.1f} s > {self.max_age_s:g} s")
        self._applied = reply
        self._last_stamp_s = float(stamp)
        self._expired_logged = False
        self.counts["applied"] += 1
        if self.verify:
            self._verify(reply)
        return True, "applied"

    def _refuse(self, key: str, reason: str) -> tuple[bool, str]:
        self.counts[key] += 1
        logger.debug("social reply not applied: %s", reason)
        return False, reason

    def _verify(self, reply: SocialReply) -> None:
        """The reply's verification flags: heading flags set/cleared, one action per flag."""
        for oid, a in reply.assessments.items():
            oid = int(oid)
            if not a.depth_ok:
                self._actions.append(VerificationAction("depth", oid, reply.request_stamp_s, a.reason))
            if a.heading_ok:
                self._heading_flags.discard(oid)
            else:
                self._heading_flags.add(oid)
                self._actions.append(VerificationAction("heading", oid, reply.request_stamp_s, a.reason))

    def expired(self, now_s: float) -> bool:
        """The applied reply is older than ``max_reply_age_s`` at ``now_s`` (or there is none)."""
        return self._applied is None or now_s - self._applied.request_stamp_s > self.max_age_s

    def score_of(self, object_id: int) -> float | None:
        """The score the applied context gives ``object_id`` (``None``: the default), ignoring expiry."""
        reply = self._applied
        oid = int(object_id)
        a = reply.assessments.get(oid) if reply is not None else None
        flagged = self.verify and oid in self._heading_flags
        if a is None:
            return min(DEFAULT_SCORE + self.bump, SCORE_MAX) if flagged else None
        # the irrelevant-without-a-score rule (score 0) is the parser's, which knows whether one was given
        score = clamp_score(a.score)  # again: a backend may have built the assessment past its clamp
        return min(score + self.bump, SCORE_MAX) if flagged else score

    def apply(self, result: PerceptionResult, now_s: float,
              traversable: TraversableMask | None = None) -> PerceptionResult:
        """``result`` with the applied context's scores (and ``traversable``, when given).

        Each object present in ``result`` and covered by the applied reply gets its score
        (:meth:`score_of`); objects not covered keep their ``score`` (``None`` from
        perception: the costmap's default 3), except an object whose heading is flagged
        (``DEFAULT_SCORE + heading_score_bump``, capped). Assessments, heading flags and pending
        verification actions about ids no longer in ``result`` are dropped. Once the applied
        reply is older than ``max_reply_age_s`` it is dropped: every score returns to ``None``
        (the defaults) until a newer reply is applied. Only the objects' scores and the
        traversable mask change: the cloud (the same object), the registered mask, the
        positions and velocities are those of ``result``.

        Args:
            result: the cycle's perception result; an invalid one is returned unchanged.
            now_s: the current time [s].
            traversable: a traversable mask that replaces ``result.traversable`` (``None``: kept).

        Raises:
            InputError: ``result`` is not a :class:`PerceptionResult`, ``now_s`` is not finite,
                or ``traversable`` is not a :class:`TraversableMask`.
        """
        if not isinstance(result, PerceptionResult):
            raise InputError("result", "a PerceptionResult", f"got {type(result).__name__}")
        now = _finite_time("now_s", now_s)
        if traversable is not None and not isinstance(traversable, TraversableMask):
            raise InputError("traversable", "a TraversableMask or None", f"got {type(traversable).__name__}")
        if not result.valid:
            return result
        present = {int(o.object_id) for o in result.objects}
        self._forget_gone(present)
        if self._applied is not None and self.expired(now):
            if not self._expired_logged:
                logger.info("social context expired: reply of %.2f s is older than %g s at %.2f s",
                            self._applied.request_stamp_s, self.max_age_s, now)
                self._expired_logged = True
            self._applied = None
            self._heading_flags.clear()
        objects = tuple(self._scored(o) for o in result.objects)
        trav = result.traversable if traversable is None else traversable
        if trav is result.traversable and all(a is b for a, b in zip(objects, result.objects, strict=True)):
            return result
        return dataclasses.replace(result, objects=objects, traversable=trav)

    def _scored(self, obj: TrackedObject) -> TrackedObject:
        if self._applied is None:
            return obj
        score = self.score_of(obj.object_id)
        if score is None or score == obj.score:
            return obj
        out = copy.copy(obj)  # the same position/velocity arrays: only the score differs
        object.__setattr__(out, "score", score)
        return out

    def _forget_gone(self, present: set[int]) -> None:
        """Drop flags, pending actions and assessments about ids not in ``present``."""
        self._heading_flags &= present
        self._actions = [a for a in self._actions if a.object_id in present]
        reply = self._applied
        if reply is not None and not set(reply.assessments) <= present:
            kept = {k: v for k, v in reply.assessments.items() if int(k) in present}
            self._applied = dataclasses.replace(reply, assessments=kept)

    def verification_actions(self) -> list[VerificationAction]:
        """The verification actions since the last call (each once per reply; none with ``verify`` off)."""
        out, self._actions = self._actions, []
        return out


def carry_out(action: VerificationAction, perception: Any) -> tuple[bool, str]:
    """Perform ``action`` on ``perception`` (a :class:`~g2nav_safe.perception.stack.StackPerception`);
    whether it changed the track, and the outcome for the action's audit record. Never raises.

    ``"depth"``: ``perception.reregister(object_id)``; ``"heading"``:
    ``perception.tracker.inflate_velocity(object_id)`` (velocity kept, its uncertainty widened).

    Returns:
        ``(True, "reregistered")``, ``(True, "velocity widened")``, or ``(False, why)``:
        ``"left as is (no other cluster, or no camera detection)"``, ``"not supported by
        perception <type>"`` (the ground truth has neither method), ``"failed: <error>"``
        (e.g. the track is gone by now).
    """
    try:
        if action.kind == "depth":
            rereg = getattr(perception, "reregister", None)
            if not callable(rereg):
                return False, f"not supported by perception {type(perception).__name__}"
            if rereg(action.object_id) is None:
                return False, "left as is (no other cluster, or no camera detection)"
            return True, "reregistered"
        inflate = getattr(getattr(perception, "tracker", None), "inflate_velocity", None)
        if not callable(inflate):
            return False, f"not supported by perception {type(perception).__name__}"
        inflate(action.object_id)
        return True, "velocity widened"
    except Exception as exc:  # noqa: BLE001 - verification is advisory: it never stops the loop
        logger.warning("social verification %s of %d failed: %s", action.kind, action.object_id, exc)
        return False, f"failed: {type(exc).__name__}: {str(exc)[:160]}"


def _malformed(reply: SocialReply) -> str:
    """Why ``reply.assessments`` cannot be used ('' when it can): a backend built it by hand."""
    items = getattr(reply.assessments, "items", None)
    if not callable(items):
        return f"assessments is a {type(reply.assessments).__name__}, not a mapping"
    for key, a in items():
        if not isinstance(a, ObjectAssessment):
            return f"assessment for {str(key)[:40]!r} is a {type(a).__name__}"
        if isinstance(key, bool) or not isinstance(key, (int, np.integer)) or int(key) != a.object_id:
            return f"assessment of id {a.object_id} filed under {str(key)[:40]!r}"
    return ""


def _finite_time(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise InputError(name, "a finite time [s]", repr(value))
    return float(value)
