"""The social-context stage's data: what is asked (:class:`SocialRequest`) and what comes back
(:class:`SocialReply`), shared by every backend, the worker and the loop.

The paper's section 3.2: a model (or the embedded reasoner) reads the last images and the
scene dictionary D and returns, per object, whether it matters, a social score in
``[SCORE_MIN, SCORE_MAX]`` (-1 = a leader to follow, 0 = ignore, 5 = safety-critical; objects
not analysed yet keep :data:`DEFAULT_SCORE`), and whether its registered depth and its
estimated heading agree with the images; and which ground labels the robot may use.

Frames: every position and velocity here is in the robot frame of the perception result
the request was built from (x forward, y left), at ``SocialRequest.stamp_s``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from g2nav_safe.types import TrackedObject

__all__ = ["DEFAULT_SCORE", "LEADER_SCORE", "SCORE_MAX", "SCORE_MIN", "ObjectAssessment", "Rejection",
           "SocialBackend", "SocialReply", "SocialRequest", "clamp_score"]

#: the score of an object no reply has covered yet (the paper's default)
DEFAULT_SCORE = 3.0
#: the score range every reply is clamped into
SCORE_MIN = -1.0
SCORE_MAX = 5.0
#: the score of a social leader (a person walking the robot's way, ahead of it, to follow)
LEADER_SCORE = -1.0


def clamp_score(value: float) -> float:
    """``value`` clamped into ``[SCORE_MIN, SCORE_MAX]``; a non-finite value gives :data:`DEFAULT_SCORE`."""
    v = float(value)
    if not math.isfinite(v):
        return DEFAULT_SCORE
    return float(min(max(v, SCORE_MIN), SCORE_MAX))


@dataclass(frozen=True)
class SocialRequest:
    """One question to the social stage: a scene snapshot and the images behind it.

    Attributes:
        stamp_s: the stamp of the perception result the snapshot comes from [s]; a reply
            carries it back (``SocialReply.request_stamp_s``) and is applied only if newer
            than the last applied one.
        objects: the scene dictionary D: the tracked objects (robot frame, predicted to
            ``stamp_s``), with their last image box (``box_xyxy``) when a camera saw them.
        images: the last ``n`` camera images, oldest first, each ``(H, W, 3)`` uint8 RGB,
            raw (the prompt builder draws the boxes and ids and resizes); may be empty.
        image_stamps_s: the time of each image [s], same length as ``images``.
        box_history: per object id, ``((stamp_s, box_xyxy), ...)`` oldest first: the boxes of
            that object in the images of ``images`` (the heading check reads its motion).
        robot_velocity: ``(2,)`` the robot's velocity (robot frame) [m/s].
        goal: ``(2,)`` the goal in the robot frame [m], or ``None``.
        camera: the camera model (``g2nav_safe.perception.camera_model.CameraModel``) the boxes
            are in, or ``None`` without a camera.
        labels: ``(H, W)`` integer ground-label image of the newest image (a segmenter's or the
            simulator's), or ``None``; ``labels[v, u]`` indexes ``label_names``.
        label_names: the name of each label id (``"floor"``, ``"path"``, ``"road"``, ...).
    """

    stamp_s: float
    objects: tuple[TrackedObject, ...]
    images: tuple[NDArray[np.uint8], ...] = ()
    image_stamps_s: tuple[float, ...] = ()
    box_history: Mapping[int, tuple[tuple[float, tuple[float, float, float, float]], ...]] = field(
        default_factory=dict)
    robot_velocity: NDArray[np.float64] = field(default_factory=lambda: np.zeros(2))
    goal: NDArray[np.float64] | None = None
    camera: Any = None
    labels: NDArray[np.integer[Any]] | None = None
    label_names: tuple[str, ...] = ()

    @property
    def object_ids(self) -> frozenset[int]:
        """The ids a reply may speak about (any other id in a reply is rejected)."""
        return frozenset(int(o.object_id) for o in self.objects)


@dataclass(frozen=True)
class ObjectAssessment:
    """What the social stage says about one object.

    Attributes:
        object_id: the track id (one of the request's).
        relevant: whether the object matters for the robot's path; an irrelevant object
            gets score 0 unless the reply gave one.
        score: social score, clamped into ``[SCORE_MIN, SCORE_MAX]`` (:func:`clamp_score`).
        depth_ok: the registered depth agrees with the images (``False``: re-register it).
        heading_ok: the tracked heading agrees with the images (``False``: raise its score,
            widen its velocity uncertainty).
        reason: the model's (or the reasoner's) short reason, for the exchange log.
    """

    object_id: int
    relevant: bool = True
    score: float = DEFAULT_SCORE
    depth_ok: bool = True
    heading_ok: bool = True
    reason: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "object_id", int(self.object_id))
        object.__setattr__(self, "score", clamp_score(self.score))


@dataclass(frozen=True)
class Rejection:
    """A part of a reply that was not used: ``what`` (e.g. ``"objects[2].id"``) and ``why``."""

    what: str
    why: str


@dataclass(frozen=True)
class SocialReply:
    """The parsed answer to one :class:`SocialRequest`.

    Attributes:
        request_stamp_s: the request's ``stamp_s``.
        backend: the backend's name (``embedded``, ``openai``, ``ollama``).
        assessments: per object id (only ids of the request), its assessment.
        traversable_labels: ground labels the robot may use.
        non_traversable_labels: ground labels the robot must keep off.
        rejected: what of the reply was not used, and why.
        latency_s: the time the backend took (wall clock; the simulator models it apart).
        error: ``None``, or why the call failed as a whole (timeout, refused, unparsable):
            then nothing is applied and every object keeps what it had.
        raw_text: the reply text as received (``""`` for the embedded reasoner).
        model: the model's name (``""`` for the embedded reasoner).
    """

    request_stamp_s: float
    backend: str
    assessments: Mapping[int, ObjectAssessment] = field(default_factory=dict)
    traversable_labels: tuple[str, ...] = ()
    non_traversable_labels: tuple[str, ...] = ()
    rejected: tuple[Rejection, ...] = ()
    latency_s: float = 0.0
    error: str | None = None
    raw_text: str = ""
    model: str = ""

    @property
    def ok(self) -> bool:
        """The call succeeded (its assessments may still be partial)."""
        return self.error is None

    @staticmethod
    def failed(request: SocialRequest, backend: str, error: str, latency_s: float = 0.0,
               raw_text: str = "", model: str = "") -> SocialReply:
        """A reply that carries only a failure: nothing in it is applied."""
        return SocialReply(request_stamp_s=request.stamp_s, backend=backend, latency_s=latency_s,
                           error=error, raw_text=raw_text, model=model)


@runtime_checkable
class SocialBackend(Protocol):
    """A social-context backend: the embedded reasoner or a model client.

    ``assess`` may block (a model call); the loop never calls it directly, only a worker
    (:mod:`g2nav_safe.social.worker`) does. It never raises for a bad reply or a failed
    call: it returns :meth:`SocialReply.failed` with the reason.
    """

    name: str

    def assess(self, request: SocialRequest) -> SocialReply: ...
