"""Social context (the paper's section 3.2): a vision-language model or the embedded reasoner reads the
images and the tracked objects and returns the traversable ground, which objects matter, a social score per
object in [-1, 5] and a check of each track's depth and heading. It runs asynchronously: the control loop
never waits for it, and nothing it says can lower the obstacle cost or change a guard's decision.

Modules: :mod:`~g2nav_safe.social.types` (request, reply, backend protocol).
"""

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

__all__ = ["DEFAULT_SCORE", "LEADER_SCORE", "SCORE_MAX", "SCORE_MIN", "ObjectAssessment", "Rejection", "SocialBackend",
           "SocialReply", "SocialRequest", "clamp_score"]
