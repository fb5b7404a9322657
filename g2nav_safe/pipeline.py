"""One control cycle: costmap -> planner (with fallback) -> guards -> Pure Pursuit.

:class:`ControlStack` wires the stages and owns their state (warm starts, guard
holds, Pure Pursuit's last command, the reflex zone's cost injection for the
next plan). ``step`` never raises for bad input or a failed stage: any
problem becomes a zero command with a reason in the audit log.

Ordering (see ``docs/architecture.md``):

1. build the costmap in the robot frame, with last cycle's reflex injection;
2. plan with the selected planner; on ``found=False`` try the fallbacks in
   order (casadi -> gradient), then stop;
3. preview the nominal command Pure Pursuit would give for the plan;
4. the guard chain checks points, odometry, command and plan and returns the
   most restrictive action and a speed limit;
5. Pure Pursuit computes the command under that limit (STOP: zero at once;
   BRAKE: ramp to zero at the robot's braking deceleration);
5b. with a CBF stage (``"cbf"`` in ``guards.stages``): the CBF-QP filter is applied
   once more, to the command Pure Pursuit computed, and its result is what leaves
   the stack (STOP: zero at once). The chain's CBF stage judged the unramped
   nominal; this last step makes the command actually sent satisfy the barrier
   rows (see ``docs/guards.md``). Audited as guard ``"cbf_output"``;
6. the guards' audit records (and planner fallbacks) go to the audit sink.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from g2nav_safe.config import StackSettings
from g2nav_safe.costmap import CostmapBuilder
from g2nav_safe.errors import AuditWriteError, G2NavError
from g2nav_safe.geometry import to_odom_frame, to_robot_frame
from g2nav_safe.types import (
    ZERO_TWIST,
    CostInjection,
    CostmapGrid,
    FloatArray,
    Pose2D,
    TrackedObject,
    Trajectory,
    TraversableMask,
    Twist2D,
)
from guards import make_chain
from guards.audit import pipeline_record
from guards.base import Action, GuardInput, GuardResult, Reason
from guards.cbf_qp import CbfQpGuard
from guards.chain import ChainResult
from planners import make_planner
from planners.base import PlanResult
from planners.progress import ProgressRatchet
from planners.pure_pursuit import PurePursuit

logger = logging.getLogger(__name__)

#: audit name of the CBF-QP filter applied to the outgoing command (step 5b)
CBF_OUTPUT = "cbf_output"


class AuditSink(Protocol):
    def write(self, record: dict[str, Any]) -> None: ...


@dataclass(frozen=True)
class CycleInput:
    """Sensor data and goal for one cycle.

    Attributes:
        time_s: cycle time [s].
        pose: robot pose in the ``odom`` frame (from odometry).
        measured: measured twist (robot frame).
        odom_stamp_s: time of ``pose``/``measured`` [s].
        goal: goal pose in the ``odom`` frame.
        points_xyz: ``(N, 3)`` LiDAR points in the robot frame [m], or ``None``.
        points_stamp_s: acquisition time of the points [s].
        objects: tracked objects in the robot frame (with scores, if analysed).
        registered_mask: ``(N,)`` points perception assigned to an object.
        traversable: traversable-ground mask in the robot frame, if known.
    """

    time_s: float
    pose: Pose2D
    measured: Twist2D
    odom_stamp_s: float | None
    goal: Pose2D
    points_xyz: FloatArray | None
    points_stamp_s: float | None
    objects: tuple[TrackedObject, ...] = ()
    registered_mask: np.ndarray | None = None
    traversable: TraversableMask | None = None


@dataclass
class CycleOutput:
    """What one cycle produced."""

    cycle: int
    command: Twist2D
    nominal: Twist2D
    plan: PlanResult | None
    planner_used: str | None
    guard: ChainResult | None
    costmap: CostmapGrid | None
    goal_reached: bool
    reason: str
    timings_s: dict[str, float] = field(default_factory=dict)
    audit_error: str | None = None


class ControlStack:
    """The guarded control stack for one robot."""

    def __init__(self, settings: StackSettings | None = None, audit: AuditSink | None = None,
                 planner: str | None = None) -> None:
        self.settings = settings or StackSettings()
        s = self.settings
        self.audit = audit
        self.costmap_builder = CostmapBuilder(s.costmap, s.robot)
        names = [planner or s.planner.name] + [n for n in s.planner.fallback if n != (planner or s.planner.name)]
        self.planners = [make_planner(n, s) for n in names]
        self.guards = make_chain(s)
        # the chain's CBF stage, if any, also filters the outgoing command (step 5b)
        self._cbf: CbfQpGuard | None = next((g for g in self.guards.stages if isinstance(g, CbfQpGuard)), None)
        self._cbf_state: tuple[Action, Reason] = (Action.PASS, Reason.CLEAR)
        self.follower = PurePursuit(s.pure_pursuit, s.robot)
        self.dt_s = 1.0 / s.control_rate_hz
        self.cycle = 0
        self._warm_odom: FloatArray | None = None   # last plan, odom frame (N, 2)
        self._warm_backend: str | None = None
        self._injection_odom: CostInjection | None = None
        self._last_planner: str | None = "<start>"
        self._pending: list[dict[str, Any]] = []
        pl = s.planner
        self._ratchet = ProgressRatchet(pl.max_regress_m, unicycle=s.robot.model != "holonomic") \
            if pl.limit_regress else None
        self._ratchet_goal: FloatArray | None = None
        self._regress_cut = False

    def reset(self) -> None:
        """Forget warm starts, holds and the last command."""
        for p in self.planners:
            p.reset()
        self.guards.reset()
        self._cbf_state = (Action.PASS, Reason.CLEAR)
        self.follower.reset()
        self._warm_odom = None
        self._injection_odom = None
        self._last_planner = "<start>"
        if self._ratchet is not None:
            self._ratchet.reset()
        self._ratchet_goal = None
        self._regress_cut = False

    # -- stages ------------------------------------------------------------------------------------
    def _warm_start(self, pose: Pose2D) -> Trajectory | None:
        if self._warm_odom is None or len(self._warm_odom) < 2:
            return None
        xy = to_robot_frame(pose, self._warm_odom)
        return Trajectory.from_xy(xy, self.settings.planner.dt_s)

    def _injection(self, pose: Pose2D) -> CostInjection | None:
        inj = self._injection_odom
        if inj is None:
            return None
        return CostInjection(to_robot_frame(pose, inj.points_xy), inj.costs, inj.radius_m)

    def _plan(self, costmap: CostmapGrid, goal: Pose2D, pose: Pose2D) -> tuple[PlanResult | None, list[str]]:
        start = Pose2D(0.0, 0.0, 0.0)
        failures: list[str] = []
        for planner in self.planners:
            warm = self._warm_start(pose) if self._warm_backend == planner.name else None
            try:
                res = planner.plan(costmap, start, goal, warm_start=warm)
            except Exception as exc:  # a planner bug must not crash the loop
                logger.exception("planner %s raised", planner.name)
                failures.append(f"{planner.name}: raised {type(exc).__name__}: {exc}")
                continue
            if res.found and res.trajectory is not None:
                return res, failures
            failures.append(f"{planner.name}: {res.reason}")
        return None, failures

    def _observe_progress(self, pose: Pose2D, goal: Pose2D, costmap: CostmapGrid) -> float | None:
        """Progress distance at the robot [m] (``None``: no ratchet); a new goal (moved > 0.5 m) restarts it."""
        if self._ratchet is None:
            return None
        if self._ratchet_goal is None or float(np.hypot(*(goal.xy - self._ratchet_goal))) > 0.5:
            self._ratchet.reset()
            self._ratchet_goal = goal.xy.copy()
        robot_m = float(self.costmap_builder.goal_distance_m(costmap, np.zeros(2)))
        self._ratchet.observe(robot_m, pose.xy)
        return robot_m

    def _limit_regress(self, time_s: float, robot_m: float, costmap: CostmapGrid, traj: Trajectory) -> Trajectory:
        """Cut a plan that goes too far back from the best progress (planners/progress.py); audited on change."""
        if self._ratchet is None:
            return traj
        out, cut = self._ratchet.limit(traj, self.costmap_builder.goal_distance_m(costmap, traj.xy), robot_m)
        if cut.cut != self._regress_cut:
            evidence = {"allowed_m": round(cut.allowed_m, 3), "best_m": round(cut.best_m, 3),
                        "robot_m": round(cut.robot_m, 3), "index": cut.index, "hold": cut.hold}
            if cut.cut:
                logger.info("plan cut: it regresses beyond %.2f m from the goal (best %.2f m)",
                            cut.allowed_m, cut.best_m)
            self._record(time_s, "planner", Action.LIMIT if cut.cut else Action.PASS,
                         (Reason.REGRESS_LIMITED if cut.cut else Reason.CLEAR).value, ZERO_TWIST, ZERO_TWIST,
                         evidence)
            self._regress_cut = cut.cut
        return out

    def _filter_output(self, ginp: GuardInput, cmd: Twist2D, chain: ChainResult
                       ) -> tuple[Twist2D, ChainResult]:
        """Step 5b: the CBF-QP filter on the command Pure Pursuit computed; its result is sent.

        STOP (infeasible, unsolved, unverified, bad input) sends zero at once. The follower's
        last command becomes the one sent, so its next ramp starts from it. A result more
        restrictive than the chain's becomes the cycle's deciding result.
        """
        cbf = self._cbf
        if cbf is None:
            return cmd, chain
        res = cbf.apply(dataclasses.replace(ginp, command=cmd))
        res = dataclasses.replace(res, guard=CBF_OUTPUT)
        out = ZERO_TWIST if res.action >= Action.BRAKE else res.command
        if out != cmd:
            # the follower ramps from its last command: make that the command actually sent
            self.follower._last = out
        state = (res.action, res.reason)
        changed = state != self._cbf_state
        if changed:
            logger.info("guard %s: %s/%s -> %s/%s", CBF_OUTPUT, self._cbf_state[0].name,
                        self._cbf_state[1].value, res.action.name, res.reason.value)
            self._cbf_state = state
        records = chain.records
        if res.action != Action.PASS or changed:
            rec = pipeline_record(ginp.time_s, self.cycle, CBF_OUTPUT, res.action, res.reason, cmd, out,
                                  res.evidence, changed)
            self._pending.append(rec)
            records = records + (rec,)
        results: tuple[GuardResult, ...] = chain.results + (res,)
        if res.action > chain.action:
            limit = 0.0 if res.action >= Action.BRAKE else min(chain.speed_limit_mps, res.speed_limit_mps)
            chain = dataclasses.replace(chain, action=res.action, guard=CBF_OUTPUT, reason=res.reason,
                                        speed_limit_mps=limit, command=out, results=results, records=records)
        else:
            chain = dataclasses.replace(chain, results=results, records=records)
        return out, chain

    def _record(self, time_s: float, guard: str, action: Action, reason: str, cmd_in: Twist2D,
                cmd_out: Twist2D, evidence: dict[str, Any], state_change: bool = True) -> None:
        self._pending.append(pipeline_record(time_s, self.cycle, guard, action, reason, cmd_in, cmd_out,
                                             evidence, state_change))

    def _flush_audit(self) -> str | None:
        if self.audit is None:
            self._pending.clear()
            return None
        while self._pending:
            try:
                self.audit.write(self._pending[0])
            except AuditWriteError as exc:
                logger.error("audit log not writable, stopping the robot: %s", exc)
                return str(exc)
            self._pending.pop(0)
        return None

    # -- the cycle ---------------------------------------------------------------------------------
    def step(self, inp: CycleInput) -> CycleOutput:
        """Run one control cycle; never raises."""
        self.cycle += 1
        timings: dict[str, float] = {}
        t_start = time.perf_counter()
        try:
            out = self._step(inp, timings)
        except Exception as exc:  # fail closed: zero command, reason logged
            logger.exception("control cycle %d failed", self.cycle)
            cmd = self.follower.compute(None, inp.measured, self.dt_s, speed_limit_mps=0.0, emergency=True)
            self._record(inp.time_s, "pipeline", Action.STOP, Reason.GUARD_ERROR.value, ZERO_TWIST, cmd,
                         {"error": f"{type(exc).__name__}: {exc}"})
            out = CycleOutput(self.cycle, cmd, ZERO_TWIST, None, None, None, None, False,
                              f"cycle error: {type(exc).__name__}: {exc}")
        err = self._flush_audit()
        if err is not None:
            out.command = ZERO_TWIST
            out.reason = "audit log not writable"
            out.audit_error = err
            self.follower.reset()
        timings["total"] = time.perf_counter() - t_start
        out.timings_s = timings
        return out

    def _step(self, inp: CycleInput, timings: dict[str, float]) -> CycleOutput:
        s = self.settings
        pose = inp.pose
        goal_ok = pose.is_finite() and inp.goal.is_finite()
        goal_xy = to_robot_frame(pose, inp.goal.xy) if goal_ok else np.array([math.nan, math.nan])
        goal_dist = float(np.hypot(*goal_xy)) if goal_ok else math.inf
        reached = goal_ok and goal_dist <= s.pure_pursuit.goal_tolerance_m

        t = time.perf_counter()
        costmap: CostmapGrid | None = None
        cm_error = None
        if goal_ok:
            try:
                costmap = self.costmap_builder.build(goal_xy, inp.points_xyz, inp.objects, inp.traversable,
                                                     self._injection(pose))
            except G2NavError as exc:
                cm_error = str(exc)
        else:
            cm_error = "non-finite pose or goal"
        robot_m = self._observe_progress(pose, inp.goal, costmap) if costmap is not None else None
        timings["costmap"] = time.perf_counter() - t

        t = time.perf_counter()
        plan: PlanResult | None = None
        failures: list[str] = []
        if costmap is not None and not reached:
            goal_rf = Pose2D(float(goal_xy[0]), float(goal_xy[1]), 0.0)
            plan, failures = self._plan(costmap, goal_rf, pose)
        timings["plan"] = time.perf_counter() - t
        used = plan.backend if plan is not None else None
        if used != self._last_planner and not reached:
            if plan is None:
                why = cm_error or "; ".join(failures)
                logger.warning("no plan: %s", why)
                self._record(inp.time_s, "planner", Action.BRAKE, Reason.NO_PLAN.value, ZERO_TWIST, ZERO_TWIST,
                             {"failures": why})
            elif failures:
                logger.warning("planner fell back to %s: %s", used, "; ".join(failures))
                self._record(inp.time_s, "planner", Action.LIMIT, Reason.PLANNER_FALLBACK.value, ZERO_TWIST, ZERO_TWIST,
                             {"used": used, "failures": "; ".join(failures)})
            else:
                self._record(inp.time_s, "planner", Action.PASS, Reason.CLEAR.value, ZERO_TWIST, ZERO_TWIST,
                             {"used": used})
            self._last_planner = used

        traj = plan.trajectory if plan is not None else None
        reads_costmap = next((getattr(p, "reads_costmap", True) for p in self.planners if p.name == used), True)
        if traj is not None and robot_m is not None and costmap is not None and reads_costmap:
            traj = self._limit_regress(inp.time_s, robot_m, costmap, traj)
        if traj is not None:
            self._warm_odom = to_odom_frame(pose, traj.xy[1:])  # shifted by one step for the next cycle
            self._warm_backend = used
        cost_ahead = 0.0
        if traj is not None and costmap is not None and len(traj) > 1:
            # speed regulation looks at hazards (obstacles, people, terrain, reflex), not the goal term
            # bilinear interpolation is linear in the grid, so sampling the goal layer at the
            # few points ahead equals sampling (total - w_goal*goal), without a full-grid pass
            ahead = traj.xy[1:min(len(traj), 6)]
            hazard = costmap.value(ahead)
            if "goal" in costmap.layers:
                hazard = hazard - s.costmap.w_goal * costmap.layer("goal").value(ahead)
            cost_ahead = float(hazard.max())

        t = time.perf_counter()
        nominal = self.follower.preview(traj, inp.measured, cost_ahead=cost_ahead, goal_distance_m=goal_dist) \
            if traj is not None else ZERO_TWIST
        ginp = GuardInput(time_s=inp.time_s, cycle=self.cycle, points_xyz=inp.points_xyz,
                          points_stamp_s=inp.points_stamp_s, measured=inp.measured,
                          odom_stamp_s=inp.odom_stamp_s, command=nominal, trajectory=traj,
                          objects=inp.objects, registered_mask=inp.registered_mask)
        chain = self.guards.apply(ginp)
        timings["guards"] = time.perf_counter() - t
        self._pending.extend(chain.records)
        inj = chain.injection
        self._injection_odom = (CostInjection(to_odom_frame(pose, inj.points_xy), inj.costs, inj.radius_m)
                                if inj is not None else None)

        t = time.perf_counter()
        limit = chain.speed_limit_mps
        emergency = chain.action == Action.STOP
        # BRAKE: ramp down at the braking deceleration; no plan / goal reached: the follower
        # already slows to rest along its ramp, so those are soft limits of zero as well.
        soft = chain.action == Action.BRAKE or traj is None or reached
        if traj is None or reached:
            limit = 0.0
        cmd = self.follower.compute(None if reached else traj, inp.measured, self.dt_s, speed_limit_mps=limit,
                                    cost_ahead=cost_ahead, goal_distance_m=goal_dist, emergency=emergency,
                                    hard_limit=not soft)
        timings["follow"] = time.perf_counter() - t
        if self._cbf is not None and chain.action != Action.STOP:
            # 5b: the command that leaves the stack is the CBF-filtered one (a STOP is zero already)
            t = time.perf_counter()
            cmd, chain = self._filter_output(ginp, cmd, chain)
            timings["guards"] += time.perf_counter() - t
        if reached:
            reason = "goal reached"
        elif chain.action != Action.PASS:
            reason = f"{chain.guard}: {chain.reason.value}"
        elif traj is None:
            reason = "no plan"
        else:
            reason = "ok"
        return CycleOutput(self.cycle, cmd, nominal, plan, used, chain, costmap, reached, reason)
