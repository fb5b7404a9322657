"""The guard chain: ordered stages, the most restrictive action wins.

The chain judges the candidate command the stack is about to send, and what
it lets through is what is sent. Each stage sees the speed limit and the
command as limited by the stages before it:

- PASS: the command goes on unchanged; LIMIT: it is scaled down to the limit
  (:func:`limit_command`, or the stage's own filtered command);
- BRAKE: it becomes one step of the ramp to rest from the command sent last
  cycle (``GuardInput.last_sent``) at the braking deceleration the chain was
  built with (:func:`~planners.pure_pursuit.brake_ramp`), never faster than the
  command it replaces; later stages (the CBF-QP filter, last) still judge it;
- STOP: zero at once, and it stays zero.

The chain's result is the most restrictive action (by
:class:`~guards.base.Action` order; the first stage to reach it decides, and
among LIMITs the lowest limit), the lowest speed limit, the command that comes
out of the last stage, every stage's result, the stages' cost injections and
the audit records of the cycle.

Audit records (as Nav2's collision monitor logs state): one per non-PASS stage
result, and one whenever a stage's ``(action, reason)`` differs from the
previous cycle's, so a return to PASS is logged once and a quiet PASS is not
logged at all. Every stage starts the run in ``(PASS, CLEAR)``.

Fail closed: a stage that raises, or returns something that is not a valid
:class:`~guards.base.GuardResult`, counts as STOP GUARD_ERROR. A NaN, negative or
non-numeric ``speed_limit_mps`` in the input is a STOP MALFORMED_INPUT of the chain's
own (guard ``"chain"``, with its record), before any stage runs.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from g2nav_safe.errors import InputError
from g2nav_safe.types import ZERO_TWIST, CostInjection, Trajectory, Twist2D
from guards.audit import make_record
from guards.base import Action, Guard, GuardInput, GuardResult, Reason
from planners.pure_pursuit import brake_ramp

logger = logging.getLogger(__name__)

__all__ = ["ChainResult", "GuardChain", "limit_command", "merge_injections"]


def limit_command(cmd: Twist2D, speed_limit_mps: float) -> Twist2D:
    """Scale ``cmd`` so that its translational speed is at most the limit, keeping its curvature.

    ``v``, ``vy`` and ``omega`` are scaled by the same factor, so the path
    (curvature ``omega / speed``) is unchanged and only slower. A turn in place
    (speed 0) is not touched. A NaN or negative limit gives zero.
    """
    if math.isnan(speed_limit_mps) or speed_limit_mps < 0.0:
        return ZERO_TWIST
    speed = cmd.speed
    if speed <= speed_limit_mps:
        return cmd
    k = speed_limit_mps / speed
    return Twist2D(cmd.v * k, cmd.omega * k, cmd.vy * k)


def merge_injections(injections: Sequence[CostInjection]) -> CostInjection | None:
    """One injection holding every disc (the largest radius, so no disc shrinks)."""
    if not injections:
        return None
    if len(injections) == 1:
        return injections[0]
    pts = np.concatenate([np.asarray(i.points_xy, dtype=float).reshape(-1, 2) for i in injections])
    costs = np.concatenate([np.asarray(i.costs, dtype=float).reshape(-1) for i in injections])
    return CostInjection(pts, costs, max(float(i.radius_m) for i in injections))


@dataclass(frozen=True)
class ChainResult:
    """What the chain decided in one cycle.

    Attributes:
        action: the most restrictive action of all stages.
        guard: name of the deciding stage (``"chain"`` if there are no stages).
        reason: its reason.
        speed_limit_mps: the lowest speed limit of the input and all stages [m/s].
        command: the command let through (zero for BRAKE/STOP).
        trajectory: the trajectory as passed on by the last stage.
        results: every stage's result, in order.
        injections: the stages' cost injections, in order.
        records: the audit records of this cycle (unsealed, for an audit sink).
    """

    action: Action
    guard: str
    reason: Reason
    speed_limit_mps: float
    command: Twist2D
    trajectory: Trajectory | None
    results: tuple[GuardResult, ...]
    injections: tuple[CostInjection, ...]
    records: tuple[dict[str, Any], ...]

    @property
    def injection(self) -> CostInjection | None:
        """All injections merged into one (``None`` if there are none)."""
        return merge_injections(self.injections)

    @property
    def deciding(self) -> GuardResult | None:
        """The deciding stage's result."""
        for r in self.results:
            if r.guard == self.guard and r.action == self.action and r.reason == self.reason:
                return r
        return None


def _error_result(name: str, inp: GuardInput, error: str, message: str) -> GuardResult:
    return GuardResult(guard=name, action=Action.STOP, reason=Reason.GUARD_ERROR, speed_limit_mps=0.0,
                       command=ZERO_TWIST, trajectory=inp.trajectory,
                       evidence={"error": error, "message": message[:200]})


def _invalid(result: Any, name: str) -> str | None:
    """Why ``result`` is not a usable GuardResult from stage ``name`` (``None`` if it is)."""
    if not isinstance(result, GuardResult):
        return f"returned {type(result).__name__}, not a GuardResult"
    if not isinstance(result.action, Action) or not isinstance(result.reason, Reason):
        return "action or reason of the wrong type"
    lim = result.speed_limit_mps
    if not isinstance(lim, (int, float)) or math.isnan(lim) or lim < 0.0:
        return f"speed limit {lim!r} is not a number >= 0"
    if not isinstance(result.command, Twist2D) or not result.command.is_finite():
        return "command is not a finite Twist2D"
    return None


class GuardChain:
    """Run guard stages in order; the most restrictive action wins.

    Args:
        stages: the guards, in order. An empty chain passes everything (for
            ablations); the stack builds its chain from ``settings.guards.stages``.
        brake_decel_mps2: deceleration of a BRAKE's ramp [m/s^2] (the robot's
            ``max_decel_mps2``); ``inf`` makes a BRAKE zero at once.

    Raises:
        InputError: a stage lacks ``name`` or ``apply``, or the deceleration is not > 0.
    """

    def __init__(self, stages: Sequence[Guard], brake_decel_mps2: float = math.inf) -> None:
        if not isinstance(brake_decel_mps2, (int, float)) or not brake_decel_mps2 > 0.0:
            raise InputError("brake_decel_mps2", "a deceleration > 0 [m/s^2] (inf: stop at once)",
                             repr(brake_decel_mps2))
        self.brake_decel_mps2 = float(brake_decel_mps2)
        for i, stage in enumerate(stages):
            named = isinstance(getattr(stage, "name", None), str)
            if not named or not callable(getattr(stage, "apply", None)):
                raise InputError(f"stages[{i}]", "a guard with a name and an apply() method",
                                 type(stage).__name__)
        self.stages: tuple[Guard, ...] = tuple(stages)
        self._state: list[tuple[Action, Reason]] = [(Action.PASS, Reason.CLEAR)] * len(self.stages)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.stages)

    def reset(self) -> None:
        """Forget the stages' last states and reset every stage that can be reset."""
        self._state = [(Action.PASS, Reason.CLEAR)] * len(self.stages)
        for stage in self.stages:
            reset = getattr(stage, "reset", None)
            if callable(reset):
                reset()

    def apply(self, inp: GuardInput) -> ChainResult:
        """Run every stage (a STOP does not skip the rest: each stage keeps its state and audit).

        Never raises: input that is not a :class:`GuardInput` gives STOP GUARD_ERROR from ``"chain"``.
        """
        if not isinstance(inp, GuardInput):
            logger.error("guard chain given %s, not a GuardInput", type(inp).__name__)
            evidence = {"error": "InvalidInput", "message": f"not a GuardInput: {type(inp).__name__}"}
            rec = make_record(math.nan, -1, "chain", Action.STOP, Reason.GUARD_ERROR, ZERO_TWIST, ZERO_TWIST,
                              evidence, True)
            return ChainResult(Action.STOP, "chain", Reason.GUARD_ERROR, 0.0, ZERO_TWIST, None, (), (),
                               (rec,))
        limit = inp.speed_limit_mps
        bad_limit = (isinstance(limit, bool) or not isinstance(limit, (int, float)) or math.isnan(limit)
                     or limit < 0.0)
        if bad_limit:
            limit = 0.0  # a broken limit from upstream fails closed, as a STOP of the chain's own (audited)
        command = inp.command
        if isinstance(command, Twist2D) and command.is_finite():
            command = limit_command(command, limit)
        trajectory = inp.trajectory
        results: list[GuardResult] = []
        records: list[dict[str, Any]] = []
        stopped = False
        if bad_limit:
            evidence = {"field": "speed_limit_mps", "detail": "not a number >= 0",
                        "value": repr(inp.speed_limit_mps)[:80]}
            results.append(GuardResult("chain", Action.STOP, Reason.MALFORMED_INPUT, 0.0, ZERO_TWIST,
                                       trajectory if isinstance(trajectory, Trajectory) else None, evidence))
            records.append(make_record(inp.time_s, inp.cycle, "chain", Action.STOP, Reason.MALFORMED_INPUT,
                                       ZERO_TWIST, ZERO_TWIST, evidence, True))
            stopped = True
            command = ZERO_TWIST
        for i, stage in enumerate(self.stages):
            stage_inp = dataclasses.replace(inp, speed_limit_mps=limit, command=command,
                                            trajectory=trajectory)
            try:
                res = stage.apply(stage_inp)
                why = _invalid(res, stage.name)
                if why is not None:
                    logger.error("guard %s: %s", stage.name, why)
                    res = _error_result(stage.name, stage_inp, "InvalidResult", why)
            except Exception as exc:  # fail closed: a broken stage stops the robot
                logger.exception("guard %s raised", stage.name)
                res = _error_result(stage.name, stage_inp, type(exc).__name__, str(exc))
            results.append(res)
            if res.action == Action.STOP or stopped:
                stopped = True
                limit = 0.0
                command = ZERO_TWIST
            elif res.action == Action.BRAKE:
                command = self._brake(inp, stage_inp.command)
                limit = min(limit, command.speed)
            else:
                limit = min(limit, float(res.speed_limit_mps))
                command = limit_command(res.command, limit)
            if isinstance(res.trajectory, Trajectory):
                trajectory = res.trajectory
            state = (res.action, res.reason)
            changed = state != self._state[i]
            if changed:
                logger.info("guard %s: %s/%s -> %s/%s", stage.name, self._state[i][0].name,
                            self._state[i][1].value, res.action.name, res.reason.value)
                self._state[i] = state
            if res.action != Action.PASS or changed:
                records.append(make_record(inp.time_s, inp.cycle, stage.name, res.action, res.reason,
                                           stage_inp.command, command, res.evidence, changed))
        deciding = self._deciding(results)
        action = deciding.action if deciding is not None else Action.PASS
        if action == Action.STOP:
            command = ZERO_TWIST
            limit = 0.0
        return ChainResult(
            action=action,
            guard=deciding.guard if deciding is not None else "chain",
            reason=deciding.reason if deciding is not None else Reason.CLEAR,
            speed_limit_mps=limit,
            command=command,
            trajectory=trajectory,
            results=tuple(results),
            injections=tuple(r.injection for r in results if r.injection is not None),
            records=tuple(records),
        )

    def _brake(self, inp: GuardInput, command: Twist2D) -> Twist2D:
        """A BRAKE's command: the ramp to rest from the last sent command (zero for bad input)."""
        last, dt = inp.last_sent, inp.dt_s
        if not isinstance(last, Twist2D) or not isinstance(dt, (int, float)):
            return ZERO_TWIST
        ramp = brake_ramp(last, float(dt), self.brake_decel_mps2)
        if isinstance(command, Twist2D) and command.is_finite() and command.speed < ramp.speed:
            ramp = limit_command(ramp, command.speed)
        return ramp

    @staticmethod
    def _deciding(results: Sequence[GuardResult]) -> GuardResult | None:
        best: GuardResult | None = None
        for r in results:
            if best is None or r.action > best.action or (
                    r.action == best.action == Action.LIMIT and r.speed_limit_mps < best.speed_limit_mps):
                best = r
        return best
