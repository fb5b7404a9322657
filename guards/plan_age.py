"""The follow stage's own check: the plan it follows must be recent.

Planning runs at its own rate and may be slow (a large costmap, a model-scale
delay). The follow stage keeps following the newest plan on every LiDAR frame,
but a plan made from data older than ``planner.max_plan_age_s`` describes a
world that has moved on: BRAKE (a ramp to rest from the last sent command)
with reason ``stale_plan`` until a fresh plan arrives. A plan stamped in the
future means the clocks disagree, and is treated the same way. It is part of
every follow stage (not a stage of ``guards.stages``): switching the guards
off for an ablation does not let a command follow a stale plan.
"""

from __future__ import annotations

import math

from g2nav_safe.types import ZERO_TWIST
from guards.base import Action, GuardInput, GuardResult, Reason

__all__ = ["PlanAgeGuard"]


class PlanAgeGuard:
    """BRAKE with ``stale_plan`` when the plan's stamp is older than ``max_age_s`` (or in the future).

    Args:
        max_age_s: the oldest plan the robot may follow [s].
    """

    name = "plan_age"

    def __init__(self, max_age_s: float) -> None:
        self.max_age_s = float(max_age_s)

    def apply(self, inp: GuardInput) -> GuardResult:
        stamp = inp.plan_stamp_s
        if stamp is None:  # no plan: the follower already comes to rest
            return GuardResult(self.name, Action.PASS, Reason.CLEAR, math.inf, inp.command, inp.trajectory)
        try:
            age = float(inp.time_s) - float(stamp)
        except (TypeError, ValueError):
            age = math.nan
        if math.isfinite(age) and 0.0 <= age <= self.max_age_s:
            return GuardResult(self.name, Action.PASS, Reason.CLEAR, math.inf, inp.command, inp.trajectory,
                               {"plan_age_s": age})
        return GuardResult(self.name, Action.BRAKE, Reason.STALE_PLAN, 0.0, ZERO_TWIST, inp.trajectory,
                           {"plan_age_s": age, "max_plan_age_s": self.max_age_s})
