"""Social context (the paper's section 3.2): a vision-language model or the embedded reasoner reads the
images and the tracked objects and returns the traversable ground, which objects matter, a social score per
object in [-1, 5] and a check of each track's depth and heading. It runs asynchronously: the control loop
never waits for it, and nothing it says can lower the obstacle cost or change a guard's decision.

Modules:

* :mod:`~g2nav_safe.social.types`: the request, the reply, the backend protocol;
* :mod:`~g2nav_safe.social.registry`: ``make_backend`` (``embedded``, ``openai``, ``ollama``, ``none``);
  the backends in :mod:`~g2nav_safe.social.backends`;
* :mod:`~g2nav_safe.social.schema` (the reply's JSON schema; extra ``vlm``), :mod:`~g2nav_safe.social.parse`
  (the tolerant reply parser), :mod:`~g2nav_safe.social.prompt` (prompt text and annotated images; OpenCV),
  :mod:`~g2nav_safe.social.exchange_log` (one JSON line per exchange);
* :mod:`~g2nav_safe.social.worker`: ``SocialSchedule`` (simulated time) and ``SocialWorker`` (a thread, for
  a robot); :mod:`~g2nav_safe.social.context`: ``SocialState`` (which reply applies, the scores it sets),
  ``VerificationAction`` and ``carry_out`` (re-registration, velocity inflation);
* :mod:`~g2nav_safe.social.segment` (segmenters) and :mod:`~g2nav_safe.social.traversability` (ground labels
  to the bird's-eye traversable mask).

Only the types and the stage's state are imported here, so the embedded reasoner needs neither pydantic
nor OpenCV.
"""

from g2nav_safe.social.context import SocialState, VerificationAction, carry_out
from g2nav_safe.social.types import (
    DEFAULT_SCORE,
    LEADER_SCORE,
    SCORE_MAX,
    SCORE_MIN,
    ObjectAssessment,
    Rejection,
    SocialBackend,
    SocialReply,
    SocialRequest,
    clamp_score,
)
from g2nav_safe.social.worker import SocialSchedule, SocialWorker

__all__ = [
    "DEFAULT_SCORE",
    "LEADER_SCORE",
    "SCORE_MAX",
    "SCORE_MIN",
    "ObjectAssessment",
    "Rejection",
    "SocialBackend",
    "SocialReply",
    "SocialRequest",
    "SocialSchedule",
    "SocialState",
    "SocialWorker",
    "VerificationAction",
    "carry_out",
    "clamp_score",
]
