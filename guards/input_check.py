"""Input checks shared by the guards, and the input-check guard stage.

Every check returns ``None`` when the field is fine, or an :class:`InputProblem`
naming the field and the :class:`~guards.base.Reason` to STOP with. The checks
never raise: a value of the wrong type is itself a problem
(``Reason.MALFORMED_INPUT``). :class:`InputCheckGuard` runs all of them over a
:class:`~guards.base.GuardInput`; other guards call the ones they rely on, so a
guard is safe on its own and not only behind the input stage.

The limits come from :class:`~g2nav_safe.config.InputCheckSettings` (settings
section ``input_check``).

Timing rule (points, odometry and the perception result alike): the age
``time_s - stamp_s`` must lie in ``[-max_age, max_age]``. Data from the future by
more than the allowed age means the clocks disagree, and is treated like stale
data (the evidence shows the negative age).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from g2nav_safe.config import InputCheckSettings
from g2nav_safe.types import ZERO_TWIST, Frame, Pose2D, TrackedObject, Trajectory, Twist2D
from guards.base import Action, GuardInput, GuardResult, Reason

logger = logging.getLogger(__name__)

__all__ = [
    "InputCheckGuard",
    "InputProblem",
    "PointsCheck",
    "check_cycle",
    "check_object_count",
    "check_objects",
    "check_perception",
    "check_points",
    "check_pose",
    "check_registered_mask",
    "check_speed_limit",
    "check_stamp",
    "check_time",
    "check_trajectory",
    "check_twist",
    "is_real",
    "objects_table",
    "stop_result",
]


class InputProblem(NamedTuple):
    """What is wrong with one input field.

    Attributes:
        reason: the reason to STOP with.
        field: name of the offending field of :class:`GuardInput`.
        detail: short human-readable description.
        values: extra evidence (numbers/strings).
    """

    reason: Reason
    field: str
    detail: str
    values: Mapping[str, float | int | str] | None = None

    def evidence(self) -> dict[str, float | int | str]:
        return {"field": self.field, "detail": self.detail, **(self.values or {})}


#: the most columns a LiDAR cloud may have (x, y, z, intensity); more means a transposed ``(3, N)`` array
MAX_POINT_COLUMNS = 4


class PointsCheck(NamedTuple):
    """Outcome of :func:`check_points`.

    Attributes:
        problem: ``None`` if the cloud can be used.
        points: the usable ``(M, k)`` float64 points (non-finite rows dropped
            when allowed), ``None`` with a problem.
        keep: ``(N,)`` bool of the input rows kept, ``None`` if all were kept.
        n_dropped: number of non-finite rows dropped.
    """

    problem: InputProblem | None
    points: NDArray[np.float64] | None = None
    keep: NDArray[np.bool_] | None = None
    n_dropped: int = 0


def is_real(x: Any) -> bool:
    """A real number (Python or numpy), not a bool."""
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, (bool, np.bool_))


def check_time(time_s: Any) -> InputProblem | None:
    if not is_real(time_s) or not math.isfinite(float(time_s)):
        return InputProblem(Reason.MALFORMED_INPUT, "time_s", "not a finite number", {"value": repr(time_s)})
    return None


def check_cycle(cycle: Any) -> InputProblem | None:
    ok = is_real(cycle) and math.isfinite(float(cycle)) and float(cycle).is_integer()
    if not ok:
        return InputProblem(Reason.MALFORMED_INPUT, "cycle", "not an integer", {"value": repr(cycle)})
    return None


def check_speed_limit(limit: Any) -> InputProblem | None:
    """A speed limit is a number in ``[0, inf]``; NaN or negative is malformed."""
    if not is_real(limit) or math.isnan(float(limit)) or float(limit) < 0.0:
        return InputProblem(Reason.MALFORMED_INPUT, "speed_limit_mps", "not a number >= 0",
                            {"value": repr(limit)})
    return None


def _check_finite_fields(value: Any, kind: type, names: tuple[str, ...], field: str,
                         nonfinite: Reason) -> InputProblem | None:
    """A ``kind`` whose attributes ``names`` are real, finite numbers (``nonfinite`` for NaN or inf)."""
    if not isinstance(value, kind):
        return InputProblem(Reason.MALFORMED_INPUT, field, f"not a {kind.__name__}", {"type": type(value).__name__})
    for name in names:
        item = getattr(value, name)
        if not is_real(item):
            return InputProblem(Reason.MALFORMED_INPUT, f"{field}.{name}", "not a number",
                                {"type": type(item).__name__})
        if not math.isfinite(float(item)):
            return InputProblem(nonfinite, f"{field}.{name}", "not finite", {"value": float(item)})
    return None


def check_twist(twist: Any, field: str, nonfinite: Reason) -> InputProblem | None:
    """A :class:`Twist2D` with real, finite components."""
    return _check_finite_fields(twist, Twist2D, ("v", "omega", "vy"), field, nonfinite)


def check_stamp(time_s: float, stamp_s: Any, max_age_s: float, field: str, stale: Reason,
                missing: Reason) -> InputProblem | None:
    """The stamp exists, is finite, and ``|time_s - stamp_s| <= max_age_s``."""
    if stamp_s is None:
        return InputProblem(missing, field, "no data yet (stamp is None)")
    if not is_real(stamp_s) or not math.isfinite(float(stamp_s)):
        return InputProblem(Reason.MALFORMED_INPUT, field, "not a finite number", {"value": repr(stamp_s)})
    age = float(time_s) - float(stamp_s)
    if age > max_age_s or age < -max_age_s:
        detail = "older than allowed" if age > 0 else "from the future (clock mismatch)"
        return InputProblem(stale, field, detail, {"age_s": age, "max_age_s": max_age_s})
    return None


def check_perception(time_s: float, stamp_s: Any, max_age_s: float) -> InputProblem | None:
    """The perception stamp, if there is one, is finite and ``|time_s - stamp_s| <= max_age_s``.

    ``None`` (no perception result; the objects and mask are not dated) is not checked.
    A stale or future stamp gives STALE_PERCEPTION, a non-finite or non-numeric one
    MALFORMED_INPUT.
    """
    if stamp_s is None:
        return None
    return check_stamp(time_s, stamp_s, max_age_s, "perception_stamp_s", Reason.STALE_PERCEPTION,
                       Reason.STALE_PERCEPTION)


def check_points(points: Any, stamp_s: Any, time_s: float, max_age_s: float,
                 drop_nonfinite: bool, min_points: int = 0, max_points: int | None = None) -> PointsCheck:
    """The cloud exists, is an ``(N, 3)`` real array (x, y, z rows; ``(N, k)`` with ``2 <= k <=``
    :data:`MAX_POINT_COLUMNS` is accepted too: x, y first, e.g. a planar scan or an intensity
    column), is fresh, and is finite.

    A transposed cloud (``(3, N)`` for ``N >`` :data:`MAX_POINT_COLUMNS`) is refused as
    MALFORMED_INPUT naming the shape (it used to pass as 3 points; a ``(3, k)`` array with
    ``k <= 4`` cannot be told from 3 points). More than ``max_points`` rows STOP with
    INPUT_TOO_LARGE before anything is computed on them.

    A point (row) is non-finite if any of its coordinates is. With
    ``drop_nonfinite`` such rows are dropped and counted; otherwise they STOP.
    A cloud with no finite point at all STOPs either way (a broken sensor is
    not an empty scene). Fewer than ``min_points`` points STOP with NO_POINTS: a
    3D LiDAR always sees the ground, so an empty frame is missing data (a blocked
    or failed sensor, or one inside an object), not a clear scene.
    """
    if points is None:
        return PointsCheck(InputProblem(Reason.NO_POINTS, "points_xyz", "no point cloud"))
    rows = np.shape(points)[0] if isinstance(points, np.ndarray) and points.ndim else None
    if max_points is not None and rows is not None and rows > max_points:
        return PointsCheck(InputProblem(Reason.INPUT_TOO_LARGE, "points_xyz", f"more than {max_points} points "
                                        "(input_check.max_frame_points)", {"n_points": int(rows)}))
    if isinstance(points, np.ndarray) and points.dtype.kind not in "fiu":
        return PointsCheck(InputProblem(Reason.MALFORMED_INPUT, "points_xyz", "not a real-valued array",
                                        {"dtype": str(points.dtype)}))
    try:
        arr = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        return PointsCheck(InputProblem(Reason.MALFORMED_INPUT, "points_xyz", "not a numeric array",
                                        {"error": type(exc).__name__}))
    if arr.ndim != 2 or not 2 <= arr.shape[1] <= MAX_POINT_COLUMNS:
        detail = f"not an (N, 3) array of x, y, z rows (or (N, 2..{MAX_POINT_COLUMNS}): x, y first)"
        if arr.ndim == 2 and arr.shape[0] in (2, 3):
            detail += f" ({arr.shape[0]} rows of {arr.shape[1]}: transposed?)"
        return PointsCheck(InputProblem(Reason.MALFORMED_INPUT, "points_xyz", detail, {"shape": str(arr.shape)}))
    if max_points is not None and arr.shape[0] > max_points:
        return PointsCheck(InputProblem(Reason.INPUT_TOO_LARGE, "points_xyz", f"more than {max_points} points "
                                        "(input_check.max_frame_points)", {"n_points": int(arr.shape[0])}))
    stale = check_stamp(time_s, stamp_s, max_age_s, "points_stamp_s", Reason.STALE_POINTS,
                        Reason.MALFORMED_INPUT)
    if stale is not None:
        if stamp_s is None:
            stale = stale._replace(detail="points given without a stamp")
        return PointsCheck(stale)
    if arr.shape[0] < min_points:
        return PointsCheck(InputProblem(Reason.NO_POINTS, "points_xyz", f"fewer than {min_points} points",
                                        {"n_points": int(arr.shape[0])}))
    finite = np.isfinite(arr)
    if finite.all():
        return PointsCheck(None, arr)
    rows = finite.all(axis=1)
    n_bad = int(arr.shape[0] - np.count_nonzero(rows))
    if not drop_nonfinite or n_bad == arr.shape[0]:
        return PointsCheck(InputProblem(Reason.NONFINITE_POINTS, "points_xyz", "non-finite coordinates",
                                        {"n_nonfinite": n_bad, "n_points": int(arr.shape[0])}))
    return PointsCheck(None, arr[rows], rows, n_bad)


def check_registered_mask(mask: Any, n_points: int) -> InputProblem | None:
    """``None`` or an ``(N,)`` bool array matching the cloud."""
    if mask is None:
        return None
    if not isinstance(mask, np.ndarray) or mask.dtype != np.bool_ or mask.shape != (n_points,):
        shape = str(getattr(mask, "shape", None))
        dtype = str(getattr(mask, "dtype", type(mask).__name__))
        return InputProblem(Reason.MALFORMED_INPUT, "registered_mask", f"not a ({n_points},) bool array",
                            {"shape": shape, "dtype": dtype})
    return None


#: the last tuple of objects tabled and its result: the input, reflex and CBF stages of one
#: cycle (and the follow steps that share one perception result) table the same tuple
_LAST_TABLE: list[Any] = [None, None]


def objects_table(objects: Any) -> tuple[InputProblem | None, NDArray[np.float64] | None]:
    """Validate the tracked objects and stack them as ``(M, 6)`` rows
    ``x, y, vx, vy, radius_m, score`` (score 0 when not analysed yet).

    The result for the last tuple seen is kept (a tuple of frozen objects is
    the same data for as long as it lives; the cache holds a reference, so the
    tuple's identity cannot be reused); lists are tabled every time. The
    returned table is read-only.

    Returns:
        ``(problem, table)``; ``table`` is ``None`` when there is a problem.
    """
    if isinstance(objects, tuple) and _LAST_TABLE[0] is objects:
        return _LAST_TABLE[1]
    result = _objects_table(objects)
    if result[1] is not None:
        result[1].setflags(write=False)
    if isinstance(objects, tuple):
        _LAST_TABLE[0], _LAST_TABLE[1] = objects, result
    return result


def _objects_table(objects: Any) -> tuple[InputProblem | None, NDArray[np.float64] | None]:
    if not isinstance(objects, (tuple, list)):
        return InputProblem(Reason.MALFORMED_INPUT, "objects", "not a tuple of TrackedObject",
                            {"type": type(objects).__name__}), None
    for i, obj in enumerate(objects):
        if not isinstance(obj, TrackedObject):
            return InputProblem(Reason.MALFORMED_INPUT, f"objects[{i}]", "not a TrackedObject",
                                {"type": type(obj).__name__}), None
        if not is_real(obj.radius_m) or not (obj.score is None or is_real(obj.score)):
            return InputProblem(Reason.MALFORMED_INPUT, f"objects[{i}]", "radius or score not a number"), None
    if not objects:
        return None, np.zeros((0, 6))
    table = np.array([(o.position[0], o.position[1], o.velocity[0], o.velocity[1], o.radius_m,
                       0.0 if o.score is None else o.score) for o in objects], dtype=np.float64)
    if np.isfinite(table).all() and bool((table[:, 4] >= 0.0).all()):
        return None, table
    for i, obj in enumerate(objects):  # name the culprit
        if not obj.is_finite():
            return InputProblem(Reason.NONFINITE_OBJECTS, f"objects[{i}]", "non-finite position, "
                                "velocity, radius or score", {"object_id": int(obj.object_id)}), None
        if obj.radius_m < 0.0:
            return InputProblem(Reason.MALFORMED_INPUT, f"objects[{i}].radius_m", "negative radius",
                                {"value": float(obj.radius_m)}), None
    return InputProblem(Reason.MALFORMED_INPUT, "objects", "unexpected values"), None  # not reached


def internal_error_result(name: str, exc: BaseException, inp: GuardInput) -> GuardResult:
    """STOP GUARD_ERROR for a guard whose own code raised, with the exception in the evidence."""
    return stop_result(name, InputProblem(Reason.GUARD_ERROR, "guard", "internal error",
                                          {"error": type(exc).__name__, "message": str(exc)[:200]}), inp)


def check_motion(inp: GuardInput, time_s: float, max_odom_age_s: float) -> InputProblem | None:
    """Speed limit, command, measured twist and odometry stamp, in that order.

    The checks every command-filtering guard makes before it looks at the cloud
    (``time_s`` already checked by the caller).
    """
    return (check_speed_limit(inp.speed_limit_mps)
            or check_twist(inp.command, "command", Reason.NONFINITE_COMMAND)
            or check_twist(inp.measured, "measured", Reason.NONFINITE_ODOMETRY)
            or check_stamp(time_s, inp.odom_stamp_s, max_odom_age_s, "odom_stamp_s",
                           Reason.STALE_ODOMETRY, Reason.STALE_ODOMETRY))


class CloudCheck(NamedTuple):
    """Outcome of :func:`check_cloud`.

    Attributes:
        problem: ``None`` if the cloud, mask and objects can be used.
        points: the usable points (see :func:`check_points`).
        registered: the registered mask aligned with ``points`` (``None`` if none was given).
        objects: the objects as :func:`objects_table` rows.
        n_dropped: non-finite rows dropped from the cloud.
    """

    problem: InputProblem | None
    points: NDArray[np.float64] | None = None
    registered: NDArray[np.bool_] | None = None
    objects: NDArray[np.float64] | None = None
    n_dropped: int = 0


def check_cloud(inp: GuardInput, time_s: float, settings: InputCheckSettings) -> CloudCheck:
    """The cloud (:func:`check_points`), the registered mask against it, and the objects table."""
    pc = check_points(inp.points_xyz, inp.points_stamp_s, time_s, settings.max_points_age_s,
                      settings.drop_nonfinite_points, settings.min_frame_points, settings.max_frame_points)
    if pc.problem is not None or pc.points is None:
        return CloudCheck(pc.problem or InputProblem(Reason.NO_POINTS, "points_xyz", "no points"))
    problem = (check_registered_mask(inp.registered_mask, int(pc.points.shape[0]) + pc.n_dropped)
               or check_object_count(inp.objects, settings.max_objects))
    table: NDArray[np.float64] | None = None
    if problem is None:
        problem, table = objects_table(inp.objects)
    if problem is not None or table is None:
        return CloudCheck(problem or InputProblem(Reason.MALFORMED_INPUT, "objects", "unusable"))
    reg = inp.registered_mask
    if reg is not None and pc.keep is not None:
        reg = reg[pc.keep]
    return CloudCheck(None, pc.points, reg, table, pc.n_dropped)


def check_object_count(objects: Any, max_objects: int) -> InputProblem | None:
    """At most ``max_objects`` tracked objects (INPUT_TOO_LARGE otherwise; checked before they are tabled)."""
    n = len(objects) if isinstance(objects, (tuple, list)) else 0
    if n > max_objects:
        return InputProblem(Reason.INPUT_TOO_LARGE, "objects", f"more than {max_objects} tracked objects "
                            "(input_check.max_objects)", {"n_objects": n})
    return None


def check_pose(pose: Any, field: str, nonfinite: Reason) -> InputProblem | None:
    """A :class:`Pose2D` with real, finite ``x``, ``y``, ``theta`` (``nonfinite`` for NaN or inf)."""
    return _check_finite_fields(pose, Pose2D, ("x", "y", "theta"), field, nonfinite)


def check_objects(objects: Any) -> InputProblem | None:
    """A tuple/list of finite :class:`TrackedObject` with radius >= 0."""
    return objects_table(objects)[0]


def check_trajectory(traj: Any) -> InputProblem | None:
    """``None`` (no plan) or a finite, time-ordered :class:`Trajectory` in the robot frame."""
    if traj is None:
        return None
    if not isinstance(traj, Trajectory):
        return InputProblem(Reason.MALFORMED_INPUT, "trajectory", "not a Trajectory",
                            {"type": type(traj).__name__})
    if not traj.is_finite():
        return InputProblem(Reason.NONFINITE_TRAJECTORY, "trajectory", "non-finite poses, times or speeds")
    if len(traj) > 1 and bool((np.diff(traj.times_s) < 0.0).any()):
        return InputProblem(Reason.MALFORMED_INPUT, "trajectory.times_s", "times decrease")
    if traj.frame != Frame.ROBOT:
        return InputProblem(Reason.MALFORMED_INPUT, "trajectory.frame", "not in the robot frame",
                            {"frame": str(getattr(traj.frame, "value", traj.frame))})
    return None


def stop_result(guard: str, problem: InputProblem, inp: GuardInput) -> GuardResult:
    """STOP with the problem's reason and evidence; zero command, zero speed."""
    traj = inp.trajectory if isinstance(getattr(inp, "trajectory", None), Trajectory) else None
    return GuardResult(guard=guard, action=Action.STOP, reason=problem.reason, speed_limit_mps=0.0,
                       command=ZERO_TWIST, trajectory=traj, evidence=problem.evidence())


def _speeds_up(command: Twist2D, last_sent: Any) -> bool:
    """``command`` is faster than ``last_sent`` (a missing or broken last command counts as rest)."""
    last = last_sent.speed if isinstance(last_sent, Twist2D) and last_sent.is_finite() else 0.0
    return command.speed > last + 1e-12


class InputCheckGuard:
    """STOP on non-finite, stale or malformed input; PASS otherwise.

    Checks every field of :class:`GuardInput`, in this order, and reports the
    first problem found (each with its own reason):

    ========================  =============================================
    field                     reason
    ========================  =============================================
    time_s, cycle             MALFORMED_INPUT; TIME_WENT_BACKWARDS when
                              ``time_s`` is earlier than the last cycle's
    speed_limit_mps           MALFORMED_INPUT (NaN or negative)
    command                   NONFINITE_COMMAND / MALFORMED_INPUT
    measured                  NONFINITE_ODOMETRY / MALFORMED_INPUT
    odom_stamp_s              STALE_ODOMETRY (missing, too old or future)
    perception_stamp_s        STALE_PERCEPTION (too old or future; None is
                              not checked) / MALFORMED_INPUT (not finite)
    perception_error          PERCEPTION_FAILED (perception marked its
                              result invalid; the text is in the evidence)
    points_xyz                NO_POINTS / MALFORMED_INPUT (not (N, 3)) /
                              INPUT_TOO_LARGE / STALE_POINTS /
                              NONFINITE_POINTS
    registered_mask           MALFORMED_INPUT
    objects                   INPUT_TOO_LARGE / NONFINITE_OBJECTS /
                              MALFORMED_INPUT
    trajectory                NONFINITE_TRAJECTORY / MALFORMED_INPUT;
                              NO_PLAN when there is no plan but the command
                              is faster than the last sent one
    ========================  =============================================

    The limits are ``settings`` (:class:`~g2nav_safe.config.InputCheckSettings`).
    With ``settings.drop_nonfinite_points`` non-finite points are not a
    problem here (the reflex guard drops them); their count is in the evidence.
    Its one piece of state is the latest cycle time seen (time running backwards
    STOPs until it passes that time again, or until :meth:`reset`). It never raises.
    """

    name = "input"

    def __init__(self, settings: InputCheckSettings) -> None:
        self.settings = settings
        self._last_time_s: float | None = None

    def reset(self) -> None:
        """Forget the latest cycle time (call between runs)."""
        self._last_time_s = None

    def apply(self, inp: GuardInput) -> GuardResult:
        try:
            return self._apply(inp)
        except Exception as exc:  # fail closed, never raise in the loop
            logger.exception("input check raised")
            return internal_error_result(self.name, exc, inp)

    def _apply(self, inp: GuardInput) -> GuardResult:
        s = self.settings
        problem = check_time(inp.time_s)
        if problem is None:
            t = float(inp.time_s)
            if self._last_time_s is not None and t < self._last_time_s:
                problem = InputProblem(Reason.TIME_WENT_BACKWARDS, "time_s", "earlier than the last cycle",
                                       {"time_s": t, "last_time_s": self._last_time_s})
            else:
                self._last_time_s = t
        problem = problem or check_cycle(inp.cycle) or check_speed_limit(inp.speed_limit_mps)
        problem = problem or check_twist(inp.command, "command", Reason.NONFINITE_COMMAND)
        problem = problem or check_twist(inp.measured, "measured", Reason.NONFINITE_ODOMETRY)
        if problem is None:
            problem = check_stamp(inp.time_s, inp.odom_stamp_s, s.max_odom_age_s, "odom_stamp_s",
                                  Reason.STALE_ODOMETRY, Reason.STALE_ODOMETRY)
        problem = problem or check_perception(inp.time_s, inp.perception_stamp_s, s.max_perception_age_s)
        if problem is None and inp.perception_error is not None:
            problem = InputProblem(Reason.PERCEPTION_FAILED, "perception_error", "perception marked its result invalid",
                                   {"perception_error": str(inp.perception_error)[:300]})
        pts = PointsCheck(None)
        if problem is None:
            pts = check_points(inp.points_xyz, inp.points_stamp_s, inp.time_s, s.max_points_age_s,
                               s.drop_nonfinite_points, s.min_frame_points, s.max_frame_points)
            problem = pts.problem
        if problem is None:
            n = 0 if inp.points_xyz is None else int(np.shape(inp.points_xyz)[0])
            problem = check_registered_mask(inp.registered_mask, n)
        problem = (problem or check_object_count(inp.objects, s.max_objects) or check_objects(inp.objects)
                   or check_trajectory(inp.trajectory))
        if problem is None and inp.trajectory is None and _speeds_up(inp.command, inp.last_sent):
            # without a plan the robot may only come to rest (from the last sent command)
            problem = InputProblem(Reason.NO_PLAN, "trajectory", "no plan, but the command speeds the robot up",
                                   {"v": float(inp.command.v), "vy": float(inp.command.vy)})
        if problem is not None:
            return stop_result(self.name, problem, inp)
        evidence: dict[str, float | int | str] = {
            "n_points": int(pts.points.shape[0]) if pts.points is not None else 0,
            "n_dropped_nonfinite": pts.n_dropped,
            "points_age_s": float(inp.time_s) - float(inp.points_stamp_s),  # type: ignore[arg-type]
            "odom_age_s": float(inp.time_s) - float(inp.odom_stamp_s),  # type: ignore[arg-type]
        }
        if inp.perception_stamp_s is not None:
            evidence["perception_age_s"] = float(inp.time_s) - float(inp.perception_stamp_s)
        return GuardResult(guard=self.name, action=Action.PASS, reason=Reason.CLEAR,
                           speed_limit_mps=float(inp.speed_limit_mps), command=inp.command,
                           trajectory=inp.trajectory, evidence=evidence)
