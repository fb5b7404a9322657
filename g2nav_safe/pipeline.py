"""The guarded control stack: a planning stage and a guarded follow stage, at one rate or two.

:class:`ControlStack` owns the two stages of :mod:`g2nav_safe.stack` and the
audit queue. ``plan`` runs the planning stage (costmap + planner with
fallback; may be slow) and offers its stamped result; ``follow`` runs the
guarded follow stage (Pure Pursuit + guard chain) on the newest plan that has
arrived, and should run on every LiDAR frame; ``step`` is both in one call
(the synchronous mode of the tests and of the simulator's default). No call
raises for bad input or a failed stage: any problem becomes a zero command (or
a plan-less result) with a reason in the audit log.

The cycle (see ``docs/architecture.md``):

1. planning: the costmap from the perception result and the follow stage's last
   cost injection; the selected planner, then the fallbacks; the progress
   ratchet; hazard costs along the plan. The plan is stamped with its data's time;
2. follow: the newest plan moved into the current robot frame; Pure Pursuit's
   target; the candidate = the target ramped from the last sent command;
3. the guard chain (plan age, ``guards.stages`` with the CBF-QP last) judges
   the candidate once; what it lets through is sent and becomes the last sent
   command;
4. the stages' audit records go to the audit sink.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from typing import Any, Protocol

from g2nav_safe.config import StackSettings
from g2nav_safe.errors import AuditWriteError, InputError
from g2nav_safe.memory import MemoryView, ObstacleMemory
from g2nav_safe.obstacle_points import ObstaclePoints
from g2nav_safe.perception.types import PerceptionResult
from g2nav_safe.stack.follow import FollowResult, FollowStage
from g2nav_safe.stack.input_gate import refusal, time_of
from g2nav_safe.stack.planning import Plan, PlanningStage
from g2nav_safe.stack.stamped import Latest, Stamped
from g2nav_safe.types import ZERO_TWIST, CostmapGrid, Pose2D, Twist2D
from guards.audit import AuditQueue, pipeline_record
from guards.base import Action, Reason
from guards.chain import ChainResult, GuardChain
from guards.input_check import InputProblem
from planners.base import Planner, PlanResult

logger = logging.getLogger(__name__)

__all__ = ["AuditSink", "ControlStack", "CycleInput", "CycleOutput"]


def _sink_error(exc: Exception) -> str:
    """The message of an audit sink's failure (its type too, unless it is an ``AuditWriteError``)."""
    return str(exc) if isinstance(exc, AuditWriteError) else f"{type(exc).__name__}: {exc}"


class AuditSink(Protocol):
    """Where the stack's audit records go (:class:`guards.audit.AuditLog`, :class:`guards.audit.MemoryAuditSink`).

    ``write`` raises :class:`~g2nav_safe.errors.AuditWriteError` when the record cannot be
    stored. A sink with ``keeps_failed_records = True`` keeps such a record queued itself
    (bounded); for any other sink the stack keeps it and retries it first next cycle.
    Any other exception from a sink is treated the same way (the robot stops), never raised.
    """

    def write(self, record: dict[str, Any]) -> Any: ...


@dataclass(frozen=True)
class CycleInput:
    """Sensor data and goal for one call.

    Attributes:
        time_s: the call's time [s].
        pose: robot pose in the ``odom`` frame (from odometry).
        measured: measured twist (robot frame).
        odom_stamp_s: time of ``pose``/``measured`` [s].
        goal: goal pose in the ``odom`` frame.
        perception: the newest perception result: the LiDAR cloud with its registered
            mask, tracked objects, traversable mask (``None``: nothing perceived yet).
    """

    time_s: float
    pose: Pose2D
    measured: Twist2D
    odom_stamp_s: float | None
    goal: Pose2D
    perception: PerceptionResult | None


@dataclass
class CycleOutput:
    """What one follow step (or synchronous cycle) produced.

    ``target`` is Pure Pursuit's target, ``candidate`` the target ramped from the last
    sent command (what the guards judged), ``command`` what was sent.
    """

    cycle: int
    command: Twist2D
    target: Twist2D
    candidate: Twist2D
    plan: PlanResult | None
    planner_used: str | None
    guard: ChainResult | None
    costmap: CostmapGrid | None
    goal_reached: bool
    reason: str
    plan_age_s: float | None = None
    timings_s: dict[str, float] = field(default_factory=dict)
    audit_error: str | None = None
    #: the planning stage declared the goal unreachable (``reason`` says why; the robot comes to rest)
    goal_unreachable: bool = False


class ControlStack:
    """The guarded control stack for one robot.

    Args:
        settings: stack settings (defaults: :class:`StackSettings`).
        audit: where audit records go (``None``: dropped).
        planner: overrides ``settings.planner.name``.

    Raises:
        GuardNotFound, PlannerNotFound: a stage or planner name the registries do not know.
    """

    def __init__(self, settings: StackSettings | None = None, audit: AuditSink | None = None,
                 planner: str | None = None) -> None:
        self.settings = settings or StackSettings()
        self.audit = audit
        self._pending = AuditQueue()  # records of this cycle (and, for a sink that keeps none, failed ones)
        self._audit_failing = False
        self.cycle = 0
        self.planning = PlanningStage(self.settings, self._record, planner)
        self.following = FollowStage(self.settings)
        self.plans: Latest[Plan] = Latest()
        self.dt_s = self.following.dt_s
        #: the obstacle memory (``memory.enabled``; ``None``: off), fed once per new cloud
        self.memory: ObstacleMemory | None = (ObstacleMemory.from_settings(self.settings)
                                              if self.settings.memory.enabled else None)
        self._fed: Any = None  # the cloud the memory last took
        self._cloud_points: tuple[Any, ObstaclePoints | None] = (None, None)
        self._shared: tuple[Any, Pose2D | None, ObstaclePoints | None] = (None, None, None)

    # views of the stages' parts
    @property
    def guards(self) -> GuardChain:
        """The follow stage's guard chain (the plan-age check, then ``guards.stages``)."""
        return self.following.guards

    @property
    def planners(self) -> list[Planner]:
        """The planning stage's planners, in fallback order."""
        return self.planning.planners

    @property
    def last_sent(self) -> Twist2D | None:
        """The command sent last (``None`` at the start and after a reset)."""
        return self.following.last_sent

    def reset(self) -> None:
        """Forget warm starts, holds, plans, the last sent command and the obstacle memory."""
        self.planning.reset()
        self.following.reset()
        self.plans.clear()
        if self.memory is not None:
            self.memory.reset()
        self._fed = None
        self._shared = (None, None, None)

    def _obstacles(self, perception: PerceptionResult | None, pose: Pose2D) -> ObstaclePoints | None:
        """The shared obstacle points of the perception result's cloud and the memory, once per cloud and pose.

        The cloud's points are built once per cloud; the obstacle memory takes each new
        cloud once (with ``pose``, the cycle's odometry pose, and the cloud's stamp), and
        its remembered points near the robot (:meth:`ObstacleMemory.remembered_xy
        <g2nav_safe.memory.ObstacleMemory.remembered_xy>`) are appended as remembered rows
        (:meth:`ObstaclePoints.with_remembered`). The planning stage's costmap and the
        follow stage's guards of the same cloud and pose share the result (``None`` for a
        missing or malformed cloud: each user derives and reports on its own; the memory
        then neither learns nor adds anything).
        """
        cloud = perception.cloud if perception is not None else None
        if cloud is None:
            return None
        if self._shared[0] is cloud and self._shared[1] == pose:
            return self._shared[2]
        if self._cloud_points[0] is not cloud:
            s = self.settings
            self._cloud_points = (cloud, ObstaclePoints.from_settings(cloud.points_xyz, cloud.registered,
                                                                      s.costmap, s.reflex_zone))
        points = self._cloud_points[1]
        if points is not None and self.memory is not None:
            if self._fed is not cloud:
                self._fed = cloud
                try:
                    if self.memory.time_s is None and pose.is_finite():
                        self._assume_start_free(pose, cloud.stamp_s)
                    self.memory.update(cloud.stamp_s, pose, cloud.points_xyz, cloud.registered)
                    self._people_vouch(perception, pose, cloud.stamp_s)
                except InputError as exc:  # a non-finite pose, a cloud older than the memory: not learnt
                    logger.warning("obstacle memory skipped a cloud: %s", exc)
            points = points.with_remembered(self.memory.remembered_xy(pose))
        self._shared = (cloud, pose, points)
        return points

    def _assume_start_free(self, pose: Pose2D, stamp_s: float) -> None:
        """The documented start assumption: the LiDAR's blind disc about the start pose is free.

        At the first cloud (after construction or :meth:`reset`) the robot cannot have seen the
        ground within the blind radius of obstacles ``costmap.min_height_m`` tall; the operator
        vouches for it (README, "Sensor assumptions and the blind zone"), and the memory takes
        that disc (grown by ``blind_zone.start_free_margin_m``) as seen free.
        """
        from guards.blind_zone import start_free_disc

        s = self.settings
        if self.memory is None:
            return
        centre, radius = start_free_disc(pose, s.sensor, s.costmap.min_height_m, s.blind_zone.start_free_margin_m)
        if math.isfinite(radius):
            self.memory.mark_free_disc(centre, radius, stamp_s)

    def _people_vouch(self, perception: PerceptionResult, pose: Pose2D, stamp_s: float) -> None:
        """The documented people assumption: the ground under each person tracked in this frame is free.

        :func:`~g2nav_safe.memory.blind_zone.people_footprints` picks the tracks that vouch
        (label ``person``, updated by this frame), or, when perception gives them
        (``PerceptionResult.footprints``), :func:`~g2nav_safe.memory.blind_zone.footprint_discs` draws
        its people with their position uncertainty; their discs (radius, at least
        ``people_vouch_min_body_radius_m``, + ``people_vouch_clearance_m`` - ``people_vouch_shrink_m``),
        moved to odom with ``pose``
        (the pose the memory took the cloud with), are marked seen free at ``stamp_s``
        (``blind_zone.people_vouch``; README, "Sensor assumptions and the blind zone").
        """
        s = self.settings.blind_zone
        if self.memory is None or not s.people_vouch or not pose.is_finite():
            return
        from g2nav_safe.memory.blind_zone import footprint_discs, people_footprints

        if getattr(perception, "footprints", None) is not None:  # perception's own people, with their uncertainty
            centres, radii = footprint_discs(perception.footprints, s.people_vouch_shrink_m,
                                             s.people_vouch_max_radius_m, s.people_vouch_clearance_m,
                                             s.people_vouch_min_body_radius_m)
        else:
            centres, radii = people_footprints(perception.objects, perception.stamp_s, s.people_vouch_shrink_m,
                                               s.people_vouch_max_radius_m, s.people_vouch_clearance_m,
                                               s.people_vouch_min_body_radius_m)
        c, sn = math.cos(pose.theta), math.sin(pose.theta)
        for (px, py), r in zip(centres, radii, strict=True):
            self.memory.mark_free_disc((pose.x + c * px - sn * py, pose.y + sn * px + c * py), float(r), stamp_s)

    def _memory_view(self, pose: Pose2D) -> MemoryView | None:
        """The obstacle memory seen from ``pose`` (``GuardInput.memory``); ``None`` without memory."""
        return self.memory.view(pose) if self.memory is not None else None

    def _record(self, time_s: float, guard: str, action: Action, reason: str, cmd_in: Twist2D,
                cmd_out: Twist2D, evidence: dict[str, Any], state_change: bool = True) -> None:
        self._pending.append(pipeline_record(time_s, self.cycle, guard, action, reason, cmd_in, cmd_out,
                                             evidence, state_change))

    def _flush_audit(self) -> str | None:
        """Hand this cycle's records to the sink; the write error (the robot stops on it) or ``None``.

        A sink that keeps failed records (:class:`~guards.audit.AuditLog`) gets every record
        and owns the bounded queue; for another sink the failed records stay in
        ``_pending`` (an :class:`~guards.audit.AuditQueue`, bounded too) and are retried first.
        The failure is logged once, when it starts, not every cycle.
        """
        if self.audit is None:
            self._pending.clear()
            return None
        err: str | None = None
        if getattr(self.audit, "keeps_failed_records", False):
            for record in list(self._pending):
                try:
                    self.audit.write(record)
                except Exception as exc:  # noqa: BLE001 - any sink failure stops the robot (fail closed)
                    err = _sink_error(exc)  # the last message: the sink's true queue length
            self._pending.clear()
            if err is None and getattr(self.audit, "pending", None):  # a cycle with no record of its own:
                try:  # still retry the sink's queue, and stay stopped while it fails
                    self.audit.flush()  # type: ignore[attr-defined]
                except Exception as exc:  # noqa: BLE001
                    err = _sink_error(exc)
        else:
            while len(self._pending):
                marker = self._pending.marker()
                try:
                    self.audit.write(marker if marker is not None else self._pending[0])
                except Exception as exc:  # noqa: BLE001 - any sink failure stops the robot (fail closed)
                    err = (f"{_sink_error(exc)} ({len(self._pending)} record(s) queued, "
                           f"{self._pending.dropped} dropped)")
                    break
                if marker is not None:
                    self._pending.reported()
                else:
                    self._pending.popleft()
        if err is not None and not self._audit_failing:
            logger.error("audit log not writable, stopping the robot: %s", err)
        elif err is None and self._audit_failing:
            logger.warning("audit log writable again")
        self._audit_failing = err is not None
        return err

    # -- the planning stage ------------------------------------------------------------------------
    def plan(self, inp: CycleInput, latency_s: float = 0.0) -> Plan:
        """Run the planning stage on ``inp``; its plan reaches the follow stage ``latency_s`` later.

        Never raises: an exception inside becomes a plan-less result (the follow
        stage then comes to rest) and a ``planner`` BRAKE record; an input the gate
        refuses (:func:`~g2nav_safe.stack.input_gate.refusal`) is a plan-less result that
        is not offered to the follow stage, with an ``input`` STOP record.
        """
        problem = refusal(inp, self.settings.input_check)
        if problem is not None:
            t = time_of(inp)
            self._record(t, "input", Action.STOP, problem.reason.value, ZERO_TWIST, ZERO_TWIST, problem.evidence())
            return Plan(t, Pose2D(math.nan, math.nan, math.nan), None, None, None, None, None, False,
                        f"input refused: {problem.field}: {problem.detail}")
        try:
            plan = self.planning.plan(inp.time_s, inp.pose, inp.goal, inp.perception,
                                      self._obstacles(inp.perception, inp.pose))
        except Exception as exc:  # a bug in planning must not crash the loop
            logger.exception("planning stage failed")
            self._record(inp.time_s, "planner", Action.BRAKE, Reason.NO_PLAN.value, ZERO_TWIST, ZERO_TWIST,
                         {"error": f"{type(exc).__name__}: {exc}"})
            plan = Plan(inp.time_s, inp.pose, None, None, None, None, None, False,
                        f"no plan: {type(exc).__name__}: {exc}")
        self.plans.offer(Stamped(plan, inp.time_s, inp.time_s + max(float(latency_s), 0.0)))
        return plan  # its audit records are written with the next follow step's

    # -- the follow stage --------------------------------------------------------------------------
    def follow(self, inp: CycleInput) -> CycleOutput:
        """One guarded follow step on the newest plan that has arrived; never raises."""
        self.cycle += 1
        return self._follow(inp)

    def _refused(self, inp: Any, problem: InputProblem) -> CycleOutput:
        """The cycle's output for an input the gate refuses: a zero command and an ``input`` STOP record."""
        self.following.hold()
        self._record(time_of(inp), "input", Action.STOP, problem.reason.value, ZERO_TWIST, ZERO_TWIST,
                     problem.evidence())
        out = CycleOutput(self.cycle, ZERO_TWIST, ZERO_TWIST, ZERO_TWIST, None, None, None, None, False,
                          f"input: {problem.reason.value} ({problem.field}: {problem.detail})")
        err = self._flush_audit()
        if err is not None:
            out.reason = "audit log not writable"
            out.audit_error = err
        return out

    def _follow(self, inp: CycleInput) -> CycleOutput:
        problem = refusal(inp, self.settings.input_check)
        if problem is not None:
            return self._refused(inp, problem)
        timings: dict[str, float] = {}
        t0 = time.perf_counter()
        newest = self.plans.newest(inp.time_s)
        plan = newest.value if newest is not None else None
        try:
            res = self.following.step(inp.time_s, self.cycle, inp.pose, inp.measured, inp.odom_stamp_s,
                                      inp.goal, inp.perception, plan, self._obstacles(inp.perception, inp.pose),
                                      memory=self._memory_view(inp.pose))
            self._pending.extend(res.chain.records)
            out = self._output(res, plan, inp.time_s)
        except Exception as exc:  # fail closed: zero command, reason logged
            logger.exception("control cycle %d failed", self.cycle)
            self.following.hold()
            self._record(inp.time_s, "pipeline", Action.STOP, Reason.GUARD_ERROR.value, ZERO_TWIST, ZERO_TWIST,
                         {"error": f"{type(exc).__name__}: {exc}"})
            out = CycleOutput(self.cycle, ZERO_TWIST, ZERO_TWIST, ZERO_TWIST, None, None, None, None, False,
                              f"cycle error: {type(exc).__name__}: {exc}")
        self.planning.note_injection(self.following.injection_odom)
        timings["follow"] = time.perf_counter() - t0
        err = self._flush_audit()
        if err is not None:
            out.command = ZERO_TWIST
            out.reason = "audit log not writable"
            out.audit_error = err
            self.following.hold()
        out.timings_s.update(timings)
        return out

    def _output(self, res: FollowResult, plan: Plan | None, time_s: float) -> CycleOutput:
        chain = res.chain
        if res.goal_reached:
            reason = "goal reached"
        elif chain.action != Action.PASS:
            reason = f"{chain.guard}: {chain.reason.value}"
        elif res.trajectory is None:
            reason = "no plan" if plan is None or plan.reason == "ok" else plan.reason
        else:
            reason = "ok"
        return CycleOutput(
            self.cycle, res.command, res.target, res.candidate,
            plan.result if plan is not None else None, plan.planner if plan is not None else None,
            chain, plan.costmap if plan is not None else None, res.goal_reached, reason,
            plan_age_s=(time_s - plan.stamp_s) if plan is not None else None,
            goal_unreachable=plan is not None and plan.goal_unreachable and not res.goal_reached)

    # -- both, synchronously -----------------------------------------------------------------------
    def step(self, inp: CycleInput) -> CycleOutput:
        """Plan and follow in one call (the synchronous mode); never raises."""
        t = time.perf_counter()
        self.cycle += 1  # one cycle: the plan's records and the follow step's share its number
        problem = refusal(inp, self.settings.input_check)
        if problem is not None:  # refused once, by the follow step (not by the planning stage too)
            out = self._refused(inp, problem)
            out.timings_s["total"] = time.perf_counter() - t
            return out
        plan = self.plan(inp)
        out = self._follow(inp)
        out.timings_s.update(plan.timings_s)
        out.timings_s["total"] = time.perf_counter() - t
        return out
