"""The planner interface and its result type.

Every trajectory optimiser implements :class:`Planner`. ``plan`` never returns
``None`` and never raises for a hard problem: a failed or unverified solve is a
:class:`PlanResult` with ``found=False`` and a ``reason`` the pipeline acts on.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

from g2nav_safe.types import CostmapGrid, Pose2D, Trajectory


@dataclass(frozen=True)
class PlanResult:
    """Outcome of one planning call.

    Attributes:
        found: True only when ``trajectory`` passed verification.
        trajectory: the plan (robot frame), or ``None`` when not found.
        cost: objective value of the plan under the costmap (``inf`` if not found).
        iterations: solver iterations used.
        solve_time_s: wall time of the call [s].
        backend: name of the planner that produced it.
        reason: ``"ok"`` or why no plan was found.
        extras: backend-specific numbers (solver status, SQP iterations...).
    """

    found: bool
    trajectory: Trajectory | None
    cost: float
    iterations: int
    solve_time_s: float
    backend: str
    reason: str = "ok"
    extras: dict[str, float | str] = field(default_factory=dict)


@runtime_checkable
class Planner(Protocol):
    """A trajectory optimiser over a costmap."""

    name: str
    #: the plan follows the costmap (False: the straight test planner, which ignores it on
    #: purpose so that only the guards stand between it and a collision); the pipeline's
    #: costmap-based liveness rule (planners/progress.py) applies to such plans only
    reads_costmap: bool

    def plan(self, costmap: CostmapGrid, start: Pose2D, goal: Pose2D,
             warm_start: Trajectory | None = None) -> PlanResult:
        """Plan from ``start`` towards ``goal``, both in the costmap's frame."""
        ...

    def reset(self) -> None:
        """Forget any warm-start state."""
        ...
