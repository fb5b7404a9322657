"""The guard interface: inputs, results, actions and reasons.

A guard is one stage of the chain that sits between the planner and Pure
Pursuit. It is pure in the sense of the architecture: no I/O and no clock
reads (time comes in :class:`GuardInput`). It never raises inside the loop:
bad input gives ``Action.STOP`` with its own :class:`Reason`.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from g2nav_safe.types import ZERO_TWIST, CostInjection, TrackedObject, Trajectory, Twist2D

__all__ = ["Action", "CostInjection", "Guard", "GuardInput", "GuardResult", "Reason"]


class Action(enum.IntEnum):
    """What a guard lets through, ordered from least to most restrictive."""

    PASS = 0
    LIMIT = 1   # cap the speed at ``speed_limit_mps``
    BRAKE = 2   # come to rest at the robot's braking deceleration, then hold
    STOP = 3    # zero command now (bad input, unverified data)


class Reason(str, enum.Enum):
    """Why a guard acted. Values are stable strings written to the audit log."""

    CLEAR = "clear"
    UNREGISTERED_POINTS_IN_ZONE = "unregistered_points_in_zone"
    NEAR_FIELD_INTRUSION = "near_field_intrusion"
    PREDICTED_CONTACT = "predicted_contact_with_tracked_object"
    HOLDING = "holding_after_trigger"
    ROTATE_ONLY = "near_field_rotate_only"  # held, but a turn in place sweeps nothing: speed 0, the turn passes
    STALE_POINTS = "stale_points"
    STALE_ODOMETRY = "stale_odometry"
    NONFINITE_POINTS = "nonfinite_points"
    NONFINITE_ODOMETRY = "nonfinite_odometry"
    NONFINITE_COMMAND = "nonfinite_command"
    NONFINITE_TRAJECTORY = "nonfinite_trajectory"
    NONFINITE_OBJECTS = "nonfinite_objects"
    MALFORMED_INPUT = "malformed_input"
    INPUT_TOO_LARGE = "input_too_large"  # more points or objects than input_check allows in one cycle
    NO_POINTS = "no_point_cloud"
    NO_PLAN = "no_plan"
    GOAL_UNREACHABLE = "goal_unreachable"  # static structure makes the goal unreachable, persistently
    PLANNER_FALLBACK = "planner_fallback"
    REGRESS_LIMITED = "regress_limited"  # the plan was cut: it went too far back from the best progress
    TIME_WENT_BACKWARDS = "time_went_backwards"
    GUARD_ERROR = "guard_internal_error"
    CBF_FILTERED = "cbf_filtered"        # the CBF-QP changed the command to keep every barrier
    CBF_INFEASIBLE = "cbf_infeasible"    # inside an obstacle's radius, or no command keeps every barrier
    CBF_UNSOLVED = "cbf_unsolved"        # the QP solver failed
    CBF_UNVERIFIED = "cbf_unverified"    # the solution violates its own constraints
    STALE_PLAN = "stale_plan"            # the newest plan is older than planner.max_plan_age_s
    STALE_PERCEPTION = "stale_perception"  # the perception result is older than its allowed age
    UNOBSERVED_IN_PATH = "unobserved_cells_in_path"  # blind zone: cells never seen free within the stopping path
    UNOBSERVED_CREEP = "unobserved_cells_creep"  # blind zone: held too long; creep speed into unobserved cells
    NO_MEMORY = "no_obstacle_memory"     # the blind-zone stage runs without the obstacle memory it reads
    PERCEPTION_FAILED = "perception_failed"  # perception marked its result invalid (bad image, detector error, ...)


@dataclass(frozen=True)
class GuardInput:
    """Everything a guard may look at in one cycle (robot frame).

    Attributes:
        time_s: the cycle's time [s] (the guard never reads a clock).
        cycle: cycle counter.
        points_xyz: ``(N, 3)`` LiDAR points in the robot frame [m], already
            height-filtered by the caller or not (guards use x, y only).
        points_stamp_s: acquisition time of ``points_xyz`` [s]; ``None`` if no cloud yet.
        measured: measured twist from odometry.
        odom_stamp_s: time of ``measured`` [s].
        command: the nominal command the guard is asked to let through.
        trajectory: the planned trajectory the command follows (``None``: no plan).
        objects: tracked objects whose points are registered (not "unknown").
        registered_mask: optional ``(N,)`` bool, points perception has assigned to
            an object's cluster.
        speed_limit_mps: speed cap from earlier stages [m/s].
        last_sent: the command the stack sent last cycle (BRAKE ramps down from it; the
            reflex zone is sized to cover it).
        dt_s: the control period [s] (the BRAKE ramp's step).
        perception_stamp_s: stamp of the perception result the objects and the
            registered mask come from (``None``: no perception result; not checked).
        plan_stamp_s: stamp of the plan the command follows (``None``: no plan; not checked).
        perception_error: why perception marked its result invalid (``None``: valid, or no result).
        obstacles: the cycle's shared obstacle-point preprocessing of ``points_xyz``
            (``None``: each guard derives what it needs from ``points_xyz``).
        memory: the stack's obstacle memory seen from this cycle's pose (``None``: no
            memory; see :mod:`g2nav_safe.memory`).
    """

    time_s: float
    cycle: int
    points_xyz: NDArray[np.float64] | None
    points_stamp_s: float | None
    measured: Twist2D
    odom_stamp_s: float | None
    command: Twist2D
    trajectory: Trajectory | None = None
    objects: tuple[TrackedObject, ...] = ()
    registered_mask: NDArray[np.bool_] | None = None
    speed_limit_mps: float = float("inf")
    last_sent: Twist2D = ZERO_TWIST
    dt_s: float = 0.1
    perception_stamp_s: float | None = None
    plan_stamp_s: float | None = None
    perception_error: str | None = None
    obstacles: Any = None
    memory: Any = None


@dataclass(frozen=True)
class GuardResult:
    """What one guard decided.

    Attributes:
        guard: name of the guard.
        action: the action.
        reason: why.
        speed_limit_mps: highest forward speed it lets through [m/s]; 0 for BRAKE/STOP.
        command: the command it lets through (already limited).
        trajectory: the trajectory it lets through (may be the input one).
        evidence: small mapping of numbers supporting the decision.
        injection: cost to add to the next costmap, if any.
    """

    guard: str
    action: Action
    reason: Reason
    speed_limit_mps: float
    command: Twist2D
    trajectory: Trajectory | None = None
    evidence: Mapping[str, float | int | str] = field(default_factory=dict)
    injection: CostInjection | None = None


@runtime_checkable
class Guard(Protocol):
    """One guard stage."""

    name: str

    def apply(self, inp: GuardInput) -> GuardResult:
        """Decide what to let through; never raises for bad input."""
        ...
