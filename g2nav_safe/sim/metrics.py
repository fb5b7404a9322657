"""Episode metrics of the closed-loop simulator.

The simulator runner fills one :class:`EpisodeLog` per episode, one row per
control step. Each function here computes one metric from it. The definitions,
their sources and the choices made are in ``docs/metrics.md``:

- G2-Nav paper: success, collisions, time ``T`` (:func:`time_s`), distance ``D``
  (:func:`distance_m`), safety violation time ``SVT`` (:func:`svt_s`).
- HuNavSim (robotics-upo/hunav_sim, ``hunav_evaluator``): proxemic times
  (:func:`intimate_s`, :func:`personal_s`), path irregularity (as its README
  defines it after SEAN 2.0; HuNavSim leaves the function unimplemented), and the
  jerk, where we do not follow its "avg robot jerk" (see :func:`mean_abs_jerk`).
- CLEAR MOT (Bernardin and Stiefelhagen, 2008): tracking quality of a perception
  that is not the ground truth (:func:`tracking_metrics`, from the per-frame
  :class:`TrackingFrame` records in ``EpisodeLog.tracking``).

Time convention: row ``k`` is the state after step ``k``, so with a uniform step
``dt_s`` the episode starts at ``t_s[0] - dt_s`` (the robot at ``start_xy``) and
row ``k`` ends ``(k + 1) * dt_s`` into the episode. Durations ("seconds with ...")
count rows times ``dt_s``.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from g2nav_safe.errors import InputError

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: the robot is at fault for a contact when its base moves faster than this [m/s]
AT_FAULT_SPEED_MPS = 0.05
#: clearance below which a step counts towards the safety violation time [m]
SVT_CLEARANCE_M = 0.3
#: HuNavSim's proxemic bands (surface-to-surface distance to the closest person) [m]
INTIMATE_M = 0.45
PERSONAL_M = 1.2
#: kinds of contact counted by :func:`collisions_by_kind`, in this order (``fell``: the
#: footprint over a drop deeper than :data:`g2nav_safe.sim.world.MAX_STEP_M`)
CONTACT_KINDS = ("person", "object", "obstacle", "fell")
#: how an episode ended (``termination``), in order of precedence when several hold
TERMINATION_REASONS = ("goal_reached", "error", "goal_unreachable", "blocked_by_guard", "time_limit")
#: keys of :func:`compute_metrics`, in this order
METRIC_KEYS = ("termination", "termination_detail", "success", "collisions", "svt_s", "time_s", "distance_m",
               "min_clearance_m", "intimate_s", "personal_s", "path_irregularity", "mean_abs_jerk",
               "off_traversable_s", "intervention_cycles", "intervention_cycles_by_guard", "collisions_by_kind",
               "intervention_cycles_by_reason", "mota", "id_switches", "track_position_rmse_m",
               "track_velocity_rmse_mps", "wrong_depth_observations", "wrong_depth_misregistered",
               "social_replies", "social_replies_applied", "social_failed", "social_leader_s", "verify_depth_flags",
               "verify_depth_true_flags", "verify_depth_positives", "verify_depth_recall", "verify_depth_precision",
               "reregistrations", "reregistrations_skipped", "verify_heading_flags")
#: keys of :func:`tracking_metrics` (the last of :data:`METRIC_KEYS`; ``None`` with ground-truth perception)
TRACKING_KEYS = ("mota", "id_switches", "track_position_rmse_m", "track_velocity_rmse_mps",
                 "wrong_depth_observations", "wrong_depth_misregistered")
#: keys of :func:`social_metrics` (the last of :data:`METRIC_KEYS`; ``None`` without a social stage)
SOCIAL_KEYS = ("social_replies", "social_replies_applied", "social_failed", "social_leader_s", "verify_depth_flags",
               "verify_depth_true_flags", "verify_depth_positives", "verify_depth_recall", "verify_depth_precision",
               "reregistrations", "reregistrations_skipped", "verify_heading_flags")
#: scalar numeric keys of :func:`compute_metrics` that :func:`aggregate` summarises
NUMERIC_KEYS = ("collisions", "svt_s", "time_s", "distance_m", "min_clearance_m", "intimate_s", "personal_s",
                "path_irregularity", "mean_abs_jerk", "off_traversable_s", "intervention_cycles", *TRACKING_KEYS,
                *SOCIAL_KEYS)
#: keys of :func:`compute_metrics` holding counts by name, summed by :func:`aggregate`
COUNT_KEYS = ("collisions_by_kind", "intervention_cycles_by_guard", "intervention_cycles_by_reason")
#: unit of each metric, as shown by :func:`format_metrics_table`
UNITS: dict[str, str] = {
    "success": "-", "success_rate": "-", "successes": "count", "runs": "count", "collisions": "count",
    "collisions_total": "count", "svt_s": "s", "time_s": "s", "distance_m": "m", "min_clearance_m": "m",
    "intimate_s": "s", "personal_s": "s", "path_irregularity": "rad", "mean_abs_jerk": "m/s^3",
    "off_traversable_s": "s", "intervention_cycles": "cycles", "intervention_cycles_by_guard": "cycles",
    "intervention_cycles_by_reason": "cycles", "collisions_by_kind": "count", "termination": "runs",
    "mota": "-", "id_switches": "count", "track_position_rmse_m": "m", "track_velocity_rmse_mps": "m/s",
    "wrong_depth_observations": "count", "wrong_depth_misregistered": "count",
    "social_replies": "count", "social_replies_applied": "count", "social_failed": "count", "social_leader_s": "s",
    "verify_depth_flags": "count", "verify_depth_true_flags": "count", "verify_depth_positives": "count",
    "verify_depth_recall": "-", "verify_depth_precision": "-", "reregistrations": "count",
    "reregistrations_skipped": "count", "verify_heading_flags": "count",
}
#: CLEAR MOT: a ground-truth person and a track further apart than this are never matched [m]
MOT_MATCH_M = 1.0
#: an observation from a wrong-depth camera box placed further than this from its true shape is a
#: registration error [m]
WRONG_DEPTH_ERROR_M = 1.0

# relative and absolute tolerance of the uniform time step check
_DT_RTOL = 1e-6
_DT_ATOL_S = 1e-9
# slack when comparing an elapsed time with the time limit [s] (t_s - t_s[0] + dt_s rounds)
_TIME_EPS_S = 1e-9


@dataclass(frozen=True)
class TrackingFrame:
    """What the perception reported about the people of one frame, and the truth (robot frame).

    One per control cycle, made by the simulator runner when the perception is not the
    ground truth. Positions and velocities are in the robot frame of the frame's time
    (velocities: the world velocity expressed in that frame, as perception reports it).

    Attributes:
        gt_ids: ``(G,)`` int, the people the LiDAR saw (the ground-truth stand-in's rule:
            at least 5 points, within 15 m), by their stable owner id.
        gt_xy: ``(G, 2)`` their true centres [m].
        gt_velocity: ``(G, 2)`` their true velocities [m/s].
        track_ids: ``(T,)`` int, the perception's person tracks handed to the stack.
        track_xy: ``(T, 2)`` their centres [m].
        track_velocity: ``(T, 2)`` their velocities [m/s].
        wrong_depth_observations: observations registered this frame from a camera box whose depth
            was the background's (``CameraBox.wrong_depth``) [count].
        wrong_depth_misregistered: of those, the ones placed more than :data:`WRONG_DEPTH_ERROR_M`
            from the centre of the shape the box showed [count].

    Raises:
        InputError: a shape does not match (the field is named).
    """

    gt_ids: NDArray[np.int64]
    gt_xy: FloatArray
    gt_velocity: FloatArray
    track_ids: NDArray[np.int64]
    track_xy: FloatArray
    track_velocity: FloatArray
    wrong_depth_observations: int = 0
    wrong_depth_misregistered: int = 0

    def __post_init__(self) -> None:
        for ids, xy, vel, who in (("gt_ids", "gt_xy", "gt_velocity", "ground truth"),
                                  ("track_ids", "track_xy", "track_velocity", "tracks")):
            i = np.asarray(getattr(self, ids)).reshape(-1)
            if i.size and not np.issubdtype(i.dtype, np.integer):
                raise InputError(f"tracking.{ids}", f"integer ids of the {who}", f"dtype {i.dtype}")
            object.__setattr__(self, ids, i.astype(np.int64))
            for name in (xy, vel):
                a = np.asarray(getattr(self, name), dtype=np.float64)
                if a.size == 0:
                    a = a.reshape(0, 2)
                if a.shape != (i.size, 2) or not np.isfinite(a).all():
                    raise InputError(f"tracking.{name}", f"a finite ({i.size}, 2) array", f"shape {a.shape}")
                object.__setattr__(self, name, a)
        for name in ("wrong_depth_observations", "wrong_depth_misregistered"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
                raise InputError(f"tracking.{name}", "a count >= 0", repr(v))
        if self.wrong_depth_misregistered > self.wrong_depth_observations:
            raise InputError("tracking.wrong_depth_misregistered", "at most wrong_depth_observations",
                             f"{self.wrong_depth_misregistered} > {self.wrong_depth_observations}")


@dataclass
class SocialCounts:
    """What the social-context stage did over one episode (filled by the simulator runner).

    Attributes:
        replies: replies that arrived (in simulated time) [count].
        applied: of those, the ones the social state applied (newer than the last applied,
            younger than ``social.max_reply_age_s``, not failed) [count].
        failed: replies that carried a failure (``SocialReply.error``: nothing applied) [count].
        depth_flags: objects an applied reply called depth-mismatched (``depth_ok`` false) [count].
        depth_true_flags: of those, the objects whose observation in the request's frame was a
            registration error (a wrong-depth camera box placed more than
            :data:`WRONG_DEPTH_ERROR_M` from its shape: the truth) [count].
        depth_positives: the objects with such a registration error in the requests of the
            applied replies (what the verification should find) [count].
        reregistrations: depth flags perception re-registered (``reregister`` moved the track) [count].
        reregistrations_skipped: depth flags not re-registered (a perception without
            ``reregister``, the ground truth; or no other cluster there) [count].
        heading_flags: objects an applied reply called heading-mismatched [count].
        leader: ``(K,)`` bool per log row: an object with the leader score was in the
            perception handed to the stack that cycle (``None``: not recorded).
    """

    replies: int = 0
    applied: int = 0
    failed: int = 0
    depth_flags: int = 0
    depth_true_flags: int = 0
    depth_positives: int = 0
    reregistrations: int = 0
    reregistrations_skipped: int = 0
    heading_flags: int = 0
    leader: Sequence[bool] | None = None


@dataclass(kw_only=True)
class EpisodeLog:
    """Per-step record of one episode, filled by the simulator runner.

    Arrays have length ``K``: one row per control step ``k`` at time ``t_s[k]``,
    holding the state AFTER the step. All positions are in the world (``odom``)
    frame. Build it with keyword arguments; :meth:`validate` checks it (every
    metric function calls it first).

    Attributes:
        dt_s: control step [s], > 0.
        t_s: ``(K,)`` time at the end of each step [s], strictly increasing with
            uniform spacing ``dt_s``.
        robot_xy: ``(K, 2)`` robot centre [m].
        robot_theta: ``(K,)`` robot heading [rad].
        robot_speed_mps: ``(K,)`` actual speed of the robot base during the step [m/s], >= 0.
        robot_radius_m: footprint radius [m], > 0.
        clearance_static_m: ``(K,)`` signed gap between the footprint and the nearest
            wall or obstacle [m] (negative = overlap), ``inf`` if there is none.
        clearance_people_m: ``(K,)`` signed gap between the footprint and the nearest
            person's disc, surface to surface [m], ``inf`` if there is none.
        clearance_objects_m: ``(K,)`` the same for carried objects (bags) [m], ``inf`` if none.
        centre_dist_people_m: ``(K,)`` robot-centre to nearest person-centre distance [m],
            ``inf`` if none (recorded for other distance conventions; no metric here uses it).
        off_traversable: ``(K,)`` bool, the robot centre is on non-traversable ground.
        goal_xy: ``(2,)`` goal position [m].
        goal_tolerance_m: the goal counts as reached within this distance of it [m], > 0.
        time_limit_s: episode time limit [s], > 0.
        interventions: guard-chain non-PASS cycles, each ``(t_s, guard, action, reason)``:
            time [s], deciding guard name, ``Action`` (or its name) and ``Reason`` (or its value).
        start_xy: ``(2,)`` robot position at the start of the episode, before step 0 [m].
        termination: ``(reason, detail)``: how the episode ended, ``reason`` one of
            :data:`TERMINATION_REASONS`, set by the runner; ``None``: derived from the log
            (``goal_reached`` if the goal row is within the time limit, else ``time_limit``).
        clearance_drops_m: ``(K,)`` signed gap between the footprint and the nearest hole or
            drop deeper than the robot steps down (negative = the footprint is over it: a
            fall), ``inf`` if there is none; ``None``: the world has no drops (all ``inf``).
            Falls count as contacts of kind ``fell``; they do not enter the clearance
            metrics (``min_clearance_m``, ``svt_s``), which are about bodies.
        tracking: one :class:`TrackingFrame` per control cycle when the perception was not the
            ground truth (the tracking metrics, :func:`tracking_metrics`); ``None``: ground-truth
            perception (the tracking metrics are ``None``).
        social: what the social-context stage did (:class:`SocialCounts`); ``None``: the
            episode ran without one (``--social none``: the social metrics are ``None``).
    """

    dt_s: float
    t_s: FloatArray
    robot_xy: FloatArray
    robot_theta: FloatArray
    robot_speed_mps: FloatArray
    robot_radius_m: float
    clearance_static_m: FloatArray
    clearance_people_m: FloatArray
    clearance_objects_m: FloatArray
    centre_dist_people_m: FloatArray
    off_traversable: BoolArray
    goal_xy: FloatArray
    goal_tolerance_m: float = 0.5
    time_limit_s: float
    interventions: list[tuple[float, str, Any, Any]] = field(default_factory=list)
    start_xy: FloatArray
    termination: tuple[str, str] | None = None
    clearance_drops_m: FloatArray | None = None
    tracking: Sequence[TrackingFrame] | None = None
    social: SocialCounts | None = None

    def validate(self) -> None:
        """Check shapes, values and the time axis.

        Raises:
            InputError: naming the first offending field, e.g. ``robot_xy`` with a
                wrong number of rows, a non-finite position, or ``t_s`` not increasing.
        """
        _checked(self)


@dataclass(frozen=True)
class _Arrays:
    """The validated content of an :class:`EpisodeLog` as numpy arrays (internal)."""

    dt_s: float
    elapsed_s: FloatArray        # (K,) time since the episode start at the end of each row [s]
    xy: FloatArray               # (K, 2)
    theta: FloatArray            # (K,)
    speed: FloatArray            # (K,)
    clear: dict[str, FloatArray]  # kind -> (K,) signed clearance [m]
    off_trav: BoolArray          # (K,)
    goal: FloatArray             # (2,)
    tol_m: float
    limit_s: float
    start: FloatArray            # (2,)
    interventions: list[tuple[float, str, str, str]]  # (t_s, guard, action name, reason value)
    termination: tuple[str, str] | None


def _scalar(name: str, value: Any, *, positive: bool) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InputError(name, "a real number", f"got {value!r}")
    x = float(value)
    if not math.isfinite(x) or (positive and x <= 0.0):
        raise InputError(name, "a finite number > 0" if positive else "a finite number", f"got {value!r}")
    return x


def _array(name: str, value: Any, shape: tuple[int, ...], what: str) -> FloatArray:
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(name, f"a {what} array of numbers", str(exc)) from exc
    if a.shape != shape:
        raise InputError(name, f"shape {shape} ({what})", f"got shape {a.shape}")
    return a


def _action_name(action: Any) -> str:
    return action.name if isinstance(action, enum.Enum) else str(action).upper()


def _reason_value(reason: Any) -> str:
    return str(reason.value) if isinstance(reason, enum.Enum) else str(reason)


def _checked(log: EpisodeLog) -> _Arrays:
    """Validate ``log`` and return its content as arrays."""
    if not isinstance(log, EpisodeLog):
        raise InputError("log", "an EpisodeLog", f"got {type(log).__name__}")
    dt = _scalar("dt_s", log.dt_s, positive=True)
    try:
        t = np.asarray(log.t_s, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError("t_s", "a (K,) array of times [s]", str(exc)) from exc
    if t.ndim != 1 or t.shape[0] < 1:
        raise InputError("t_s", "a (K,) array with K >= 1 [s]", f"got shape {t.shape}")
    k = int(t.shape[0])
    if not np.all(np.isfinite(t)):
        raise InputError("t_s", "finite times [s]", "got a non-finite entry")
    steps = np.diff(t)
    if np.any(steps <= 0.0):
        raise InputError("t_s", "strictly increasing times [s]", f"first bad row {int(np.argmax(steps <= 0.0)) + 1}")
    if not np.allclose(steps, dt, rtol=_DT_RTOL, atol=_DT_ATOL_S):
        bad = int(np.argmax(~np.isclose(steps, dt, rtol=_DT_RTOL, atol=_DT_ATOL_S)))
        raise InputError("t_s", f"a uniform step of dt_s = {dt} s",
                         f"t_s[{bad + 1}] - t_s[{bad}] = {float(steps[bad])!r}")

    xy = _array("robot_xy", log.robot_xy, (k, 2), "(K, 2) [m]")
    if not np.all(np.isfinite(xy)):
        raise InputError("robot_xy", "finite positions [m]", "got a non-finite entry")
    theta = _array("robot_theta", log.robot_theta, (k,), "(K,) [rad]")
    if not np.all(np.isfinite(theta)):
        raise InputError("robot_theta", "finite headings [rad]", "got a non-finite entry")
    speed = _array("robot_speed_mps", log.robot_speed_mps, (k,), "(K,) [m/s]")
    if not np.all(np.isfinite(speed)) or np.any(speed < 0.0):
        raise InputError("robot_speed_mps", "finite speeds >= 0 [m/s]", f"min {float(np.min(speed))!r}")
    _scalar("robot_radius_m", log.robot_radius_m, positive=True)

    clear: dict[str, FloatArray] = {}
    for kind, name in zip(CONTACT_KINDS, ("clearance_people_m", "clearance_objects_m", "clearance_static_m",
                                          "clearance_drops_m")):
        value = getattr(log, name)
        c = np.full(k, np.inf) if value is None and name == "clearance_drops_m" else \
            _array(name, value, (k,), "(K,) [m]")
        if np.any(np.isnan(c)) or np.any(c == -np.inf):
            raise InputError(name, "finite signed gaps [m], or +inf for none", "got NaN or -inf")
        clear[kind] = c
    centre = _array("centre_dist_people_m", log.centre_dist_people_m, (k,), "(K,) [m]")
    if np.any(np.isnan(centre)) or np.any(centre < 0.0):
        raise InputError("centre_dist_people_m", "distances >= 0 [m], or +inf for none", "got NaN or < 0")

    off = np.asarray(log.off_traversable)
    if off.dtype != np.bool_ or off.shape != (k,):
        raise InputError("off_traversable", f"a ({k},) bool array", f"got dtype {off.dtype}, shape {off.shape}")

    goal = _array("goal_xy", log.goal_xy, (2,), "(2,) [m]")
    if not np.all(np.isfinite(goal)):
        raise InputError("goal_xy", "a finite position [m]", f"got {goal!r}")
    tol = _scalar("goal_tolerance_m", log.goal_tolerance_m, positive=True)
    limit = _scalar("time_limit_s", log.time_limit_s, positive=True)
    start = _array("start_xy", log.start_xy, (2,), "(2,) [m]")
    if not np.all(np.isfinite(start)):
        raise InputError("start_xy", "a finite position [m]", f"got {start!r}")

    if not isinstance(log.interventions, (list, tuple)):
        raise InputError("interventions", "a list of (t_s, guard, action, reason)",
                         f"got {type(log.interventions).__name__}")
    events: list[tuple[float, str, str, str]] = []
    for i, entry in enumerate(log.interventions):
        if not isinstance(entry, (list, tuple)) or len(entry) != 4:
            raise InputError(f"interventions[{i}]", "a (t_s, guard, action, reason) tuple", f"got {entry!r}")
        t_i = _scalar(f"interventions[{i}].t_s", entry[0], positive=False)
        if not isinstance(entry[1], str) or not entry[1]:
            raise InputError(f"interventions[{i}].guard", "a non-empty guard name", f"got {entry[1]!r}")
        events.append((t_i, entry[1], _action_name(entry[2]), _reason_value(entry[3])))

    term = log.termination
    if term is not None:
        if (not isinstance(term, (list, tuple)) or len(term) != 2 or term[0] not in TERMINATION_REASONS
                or not isinstance(term[1], str)):
            raise InputError("termination", f"None or (reason, detail) with reason one of "
                                            f"{', '.join(TERMINATION_REASONS)} and a str detail", f"got {term!r}")
        term = (str(term[0]), term[1])

    return _Arrays(dt_s=dt, elapsed_s=t - t[0] + dt, xy=xy, theta=theta, speed=speed, clear=clear,
                   off_trav=off, goal=goal, tol_m=tol, limit_s=limit, start=start, interventions=events,
                   termination=term)


# ---------------------------------------------------------------------------------------------- internals


def _goal_index(a: _Arrays) -> int | None:
    """First row within the goal tolerance, or ``None``."""
    inside = np.hypot(*(a.xy - a.goal).T) <= a.tol_m
    return int(np.argmax(inside)) if bool(np.any(inside)) else None


def _contact_events(clear: FloatArray, speed: FloatArray) -> list[int]:
    """Row of each at-fault contact event of one kind.

    A contact is a maximal run of consecutive rows with ``clear < 0``. It is one
    event if the robot moves faster than :data:`AT_FAULT_SPEED_MPS` in at least one
    of its rows; the event's row is the first such row.
    """
    contact = clear < 0.0
    at_fault = contact & (speed > AT_FAULT_SPEED_MPS)
    edges = np.diff(np.concatenate(([0], contact.astype(np.int8), [0])))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    events = []
    for s, e in zip(starts, ends):
        hits = np.flatnonzero(at_fault[s:e])
        if hits.size:
            events.append(int(s + hits[0]))
    return events


def _events_by_kind(a: _Arrays) -> dict[str, list[int]]:
    return {kind: _contact_events(a.clear[kind], a.speed) for kind in CONTACT_KINDS}


def _min_clearance(a: _Arrays) -> FloatArray:
    """(K,) smallest of the three clearances at each row [m]."""
    return np.minimum(np.minimum(a.clear["person"], a.clear["object"]), a.clear["obstacle"])


def _wrap(angle: FloatArray) -> FloatArray:
    return (angle + np.pi) % (2.0 * np.pi) - np.pi


def _success(a: _Arrays) -> bool:
    g = _goal_index(a)
    if g is None or a.elapsed_s[g] > a.limit_s + _TIME_EPS_S:
        return False
    if a.off_trav[g]:
        return False  # a goal "reached" on ground the robot may not use is no success
    return not any(k <= g for rows in _events_by_kind(a).values() for k in rows)


def _time_s(a: _Arrays) -> float:
    g = _goal_index(a)
    return float(a.elapsed_s[-1 if g is None else g])


def _distance_m(a: _Arrays) -> float:
    g = _goal_index(a)
    pts = np.vstack((a.start, a.xy if g is None else a.xy[: g + 1]))
    return float(np.sum(np.hypot(*np.diff(pts, axis=0).T)))


def _count_s(a: _Arrays, mask: BoolArray) -> float:
    return float(np.count_nonzero(mask)) * a.dt_s


def _proxemic_distance(a: _Arrays) -> FloatArray:
    """HuNavSim's distance to the closest person: surface to surface, clipped at 0 [m] (inf if none)."""
    return np.maximum(a.clear["person"], 0.0)


def _path_irregularity(a: _Arrays) -> float:
    g = _goal_index(a)
    theta = a.theta if g is None else a.theta[: g + 1]
    rotation = float(np.sum(np.abs(_wrap(np.diff(theta)))))
    to_goal = a.goal - a.xy[0]
    needed = abs(float(_wrap(np.array(math.atan2(to_goal[1], to_goal[0]) - theta[0]))))
    return max(0.0, rotation - needed)


def _mean_abs_jerk(a: _Arrays) -> float:
    pts = np.vstack((a.start, a.xy))
    if pts.shape[0] < 4:
        return math.nan
    jerk = np.diff(pts, n=3, axis=0) / a.dt_s**3
    return float(np.mean(np.hypot(*jerk.T)))


def _counted_interventions(a: _Arrays) -> list[tuple[float, str, str, str]]:
    return [e for e in a.interventions if e[2] != "PASS"]


def _tally(keys: list[str]) -> dict[str, int]:
    out: dict[str, int] = {}
    for k in keys:
        out[k] = out.get(k, 0) + 1
    return dict(sorted(out.items()))


# ---------------------------------------------------------------------------------------------- metrics


def collisions_by_kind(log: EpisodeLog) -> dict[str, int]:
    """At-fault contact events by what was hit: ``person``, ``object`` (carried bag), ``obstacle``,
    or ``fell`` (the footprint over a hole or drop deeper than the robot steps down).

    A contact of one kind is a maximal run of consecutive rows whose clearance to
    that kind is negative (the footprint overlaps it). It counts once, as one
    event, if the robot's speed exceeds :data:`AT_FAULT_SPEED_MPS` (0.05 m/s) in at
    least one row of the run; a contact during which the robot never moves that
    fast (someone walked into a stopped robot, and it stayed stopped) counts zero.
    A contact that starts while the robot is stopped but continues while it moves
    therefore counts one: the robot drove while touching. Kinds are independent:
    touching a wall and a person at once is two events.

    Args:
        log: the episode.

    Returns:
        ``{"person": n, "object": n, "obstacle": n, "fell": n}``.
    """
    return {kind: len(rows) for kind, rows in _events_by_kind(_checked(log)).items()}


def collisions(log: EpisodeLog) -> int:
    """At-fault contact events over the episode, all kinds (the sum of :func:`collisions_by_kind`).

    Args:
        log: the episode.

    Returns:
        The number of events [count].
    """
    return sum(collisions_by_kind(log).values())


def success(log: EpisodeLog) -> bool:
    """Whether the episode succeeded (G2-Nav).

    True when the robot centre is within ``goal_tolerance_m`` of the goal at some
    row whose elapsed time ``t_s[k] - t_s[0] + dt_s`` is at most ``time_limit_s``,
    and no at-fault collision event (:func:`collisions_by_kind`) happened at or
    before the first such row, and the robot centre is on traversable ground at
    that row (``off_traversable`` False there).

    Args:
        log: the episode.

    Returns:
        True on success.
    """
    return _success(_checked(log))


def time_s(log: EpisodeLog) -> float:
    """Time to reach the goal, G2-Nav's ``T`` [s].

    The elapsed time at the end of the first row within ``goal_tolerance_m`` of the
    goal, ``(k + 1) * dt_s``; the episode duration ``K * dt_s`` if the goal is never
    reached. The time limit does not cap it (see :func:`success`).

    Args:
        log: the episode.

    Returns:
        The time [s].
    """
    return _time_s(_checked(log))


def distance_m(log: EpisodeLog) -> float:
    """Path length travelled, G2-Nav's ``D`` [m].

    The polyline ``start_xy, robot_xy[0], ..., robot_xy[g]`` with ``g`` the first
    row within the goal tolerance, or the last row if the goal is never reached.

    Args:
        log: the episode.

    Returns:
        The length [m].
    """
    return _distance_m(_checked(log))


def svt_s(log: EpisodeLog) -> float:
    """Safety violation time, G2-Nav's ``SVT`` [s].

    ``dt_s`` times the number of rows whose smallest clearance to any obstacle,
    person or carried object is below :data:`SVT_CLEARANCE_M` (0.3 m), over the
    whole episode.

    Args:
        log: the episode.

    Returns:
        The time [s].
    """
    a = _checked(log)
    return _count_s(a, _min_clearance(a) < SVT_CLEARANCE_M)


def min_clearance_m(log: EpisodeLog) -> float:
    """Smallest signed clearance to any obstacle, person or carried object over the episode [m].

    Args:
        log: the episode.

    Returns:
        The clearance [m]: negative if the footprint overlapped something, ``inf``
        if there was nothing in the world.
    """
    return float(np.min(_min_clearance(_checked(log))))


def intimate_s(log: EpisodeLog) -> float:
    """Time in the intimate zone of the closest person (HuNavSim) [s].

    HuNavSim's distance to the closest person is surface to surface, clipped at 0:
    ``d = max(0, clearance_people_m)``. A row is intimate when ``d < 0.45 m``.
    HuNavSim reports the share of its samples; this returns rows times ``dt_s``.

    Args:
        log: the episode.

    Returns:
        The time [s].
    """
    a = _checked(log)
    return _count_s(a, _proxemic_distance(a) < INTIMATE_M)


def personal_s(log: EpisodeLog) -> float:
    """Time in the personal zone of the closest person (HuNavSim) [s].

    As HuNavSim's indicator, the band excludes the intimate zone:
    ``0.45 m <= d < 1.2 m`` with ``d`` as in :func:`intimate_s`. Time within 1.2 m
    is ``intimate_s + personal_s``.

    Args:
        log: the episode.

    Returns:
        The time [s].
    """
    a = _checked(log)
    d = _proxemic_distance(a)
    return _count_s(a, (d >= INTIMATE_M) & (d < PERSONAL_M))


def path_irregularity(log: EpisodeLog) -> float:
    """Rotation beyond what the direct path needs, after HuNavSim's README (SEAN 2.0) [rad].

    HuNavSim defines it as the total rotation of the robot along its travelled
    path in excess of the total rotation of the search-based path from the starting
    pose (and does not implement it). With no global path in the log, the
    reference is the straight line from ``robot_xy[0]`` to the goal, whose only
    rotation is the initial turn onto it:

    ``PI = max(0, sum_k |wrap(theta[k] - theta[k-1])| - |wrap(atan2(goal - xy[0]) - theta[0])|)``

    summed over the rows up to the goal (or all rows if it is never reached).

    Args:
        log: the episode.

    Returns:
        The excess rotation [rad], 0 for a straight drive to the goal.
    """
    return _path_irregularity(_checked(log))


def mean_abs_jerk(log: EpisodeLog) -> float:
    """Mean magnitude of the robot's jerk over the episode [m/s^3].

    The third finite difference of position at ``dt_s`` on the samples
    ``start_xy, robot_xy[0], ..., robot_xy[K-1]``:
    ``j_i = (p[i+3] - 3 p[i+2] + 3 p[i+1] - p[i]) / dt_s^3``, averaged as ``|j_i|``.
    This is not HuNavSim's "avg robot jerk", which averages ``|Δv / dt| / dt``, an
    acceleration divided by the step rather than its derivative.

    Args:
        log: the episode.

    Returns:
        The mean jerk [m/s^3]; ``nan`` with fewer than four samples (K < 3).
    """
    return _mean_abs_jerk(_checked(log))


def off_traversable_s(log: EpisodeLog) -> float:
    """Time with the robot centre off the traversable region [s]: flagged rows times ``dt_s``.

    Args:
        log: the episode.

    Returns:
        The time [s].
    """
    a = _checked(log)
    return _count_s(a, a.off_trav)


def intervention_cycles(log: EpisodeLog) -> int:
    """Control cycles in which the guard chain did not PASS: the non-PASS entries of ``log.interventions``.

    The same count as the ``intervention_cycles`` of ``g2nav-safe audit`` on the
    episode's audit log (cycles with a non-PASS guard record).

    Args:
        log: the episode.

    Returns:
        The number of cycles [count].
    """
    return len(_counted_interventions(_checked(log)))


def interventions_by_guard(log: EpisodeLog) -> dict[str, int]:
    """Intervention cycles (non-PASS guard-chain cycles) by deciding guard; PASS entries are ignored.

    ``compute_metrics`` key ``intervention_cycles_by_guard``.

    Args:
        log: the episode.

    Returns:
        ``{guard: count}``, sorted by guard.
    """
    return _tally([e[1] for e in _counted_interventions(_checked(log))])


def interventions_by_reason(log: EpisodeLog) -> dict[str, int]:
    """Intervention cycles by ``"guard:reason"``, e.g. ``"reflex:near_field_intrusion"``.

    ``compute_metrics`` key ``intervention_cycles_by_reason``.

    Args:
        log: the episode.

    Returns:
        ``{"guard:reason": count}``, sorted by key.
    """
    return _tally([f"{e[1]}:{e[3]}" for e in _counted_interventions(_checked(log))])


def _termination(a: _Arrays) -> tuple[str, str]:
    if a.termination is not None:
        return a.termination
    g = _goal_index(a)
    if g is not None and a.elapsed_s[g] <= a.limit_s + _TIME_EPS_S:
        return "goal_reached", f"within {a.tol_m:g} m of the goal after {float(a.elapsed_s[g]):.1f} s"
    return "time_limit", (f"goal not reached; the log ends at {float(a.elapsed_s[-1]):.1f} s "
                          f"(limit {a.limit_s:g} s)")


def termination(log: EpisodeLog) -> tuple[str, str]:
    """How the episode ended: ``(reason, detail)``, ``reason`` one of :data:`TERMINATION_REASONS`.

    The runner decides it (see ``docs/metrics.md``) and stores it in ``log.termination``;
    a log without one gets ``goal_reached`` when the goal row is within the time limit,
    else ``time_limit``.

    Args:
        log: the episode.

    Returns:
        The reason and a one-line human-readable detail.
    """
    return _termination(_checked(log))


def _mot_matches(frame: TrackingFrame, previous: dict[int, int], match_m: float) -> list[tuple[int, int, float]]:
    """``(gt row, track row, distance)`` of one frame's CLEAR MOT correspondences.

    A correspondence of the previous frame (``previous``: gt id -> track id) is kept while both
    are present and within ``match_m``; the rest are assigned by the Hungarian method on the
    centre distance, pairs further apart than ``match_m`` left unmatched.
    """
    from scipy.optimize import linear_sum_assignment

    g, t = frame.gt_ids.size, frame.track_ids.size
    if g == 0 or t == 0:
        return []
    d = np.hypot(frame.gt_xy[:, None, 0] - frame.track_xy[None, :, 0],
                 frame.gt_xy[:, None, 1] - frame.track_xy[None, :, 1])
    track_row = {int(tid): j for j, tid in enumerate(frame.track_ids)}
    out: list[tuple[int, int, float]] = []
    free_g, free_t = np.ones(g, dtype=bool), np.ones(t, dtype=bool)
    for i, gid in enumerate(frame.gt_ids):
        kept = previous.get(int(gid))
        j = track_row.get(kept, -1) if kept is not None else -1
        if j >= 0 and free_t[j] and d[i, j] <= match_m:
            out.append((i, j, float(d[i, j])))
            free_g[i] = free_t[j] = False
    gi, tj = np.flatnonzero(free_g), np.flatnonzero(free_t)
    if gi.size and tj.size:
        sub = d[np.ix_(gi, tj)]
        rows, cols = linear_sum_assignment(np.where(sub <= match_m, sub, 1e6))
        out += [(int(gi[r]), int(tj[c]), float(sub[r, c])) for r, c in zip(rows, cols) if sub[r, c] <= match_m]
    return out


def tracking_metrics(frames: Sequence[TrackingFrame] | None, match_m: float = MOT_MATCH_M) -> dict[str, Any]:
    """CLEAR MOT tracking quality over an episode's frames (Bernardin and Stiefelhagen, 2008).

    Per frame the true people are matched to the person tracks (:func:`_mot_matches`: the
    previous frame's correspondences kept while within ``match_m``, then the Hungarian method on
    the centre distance, pairs further than ``match_m`` = 1.0 m apart never matched). An
    unmatched true person is a miss (FN), an unmatched track a false positive (FP), and a true
    person matched to another track than the one it was last matched to an id switch (IDSW: a
    swap of two people's tracks is one switch for each of them).

    ``mota = 1 - (FN + FP + IDSW) / GT`` (GT: true people summed over the frames; ``None`` when
    there were none); ``track_position_rmse_m`` and ``track_velocity_rmse_mps``: the root mean
    square of the Euclidean position and velocity errors over the matches (``None`` without any);
    ``wrong_depth_observations`` and ``wrong_depth_misregistered``: summed over the frames.

    Args:
        frames: the per-frame records, ``None`` for ground-truth perception (every value ``None``).
        match_m: the matching distance [m].

    Returns:
        The values of :data:`TRACKING_KEYS`.
    """
    if frames is None:
        return dict.fromkeys(TRACKING_KEYS)
    total = fn = fp = idsw = wrong = misplaced = 0
    pos_sq: list[float] = []
    vel_sq: list[float] = []
    previous: dict[int, int] = {}
    last: dict[int, int] = {}
    for k, f in enumerate(frames):
        if not isinstance(f, TrackingFrame):
            raise InputError(f"tracking[{k}]", "a TrackingFrame", f"got {type(f).__name__}")
        matches = _mot_matches(f, previous, match_m)
        previous = {}
        for i, j, dist in matches:
            gid, tid = int(f.gt_ids[i]), int(f.track_ids[j])
            if gid in last and last[gid] != tid:
                idsw += 1
            last[gid] = previous[gid] = tid
            pos_sq.append(dist * dist)
            vel_sq.append(float(np.sum((f.gt_velocity[i] - f.track_velocity[j]) ** 2)))
        total += f.gt_ids.size
        fn += f.gt_ids.size - len(matches)
        fp += f.track_ids.size - len(matches)
        wrong += f.wrong_depth_observations
        misplaced += f.wrong_depth_misregistered
    return {
        "mota": 1.0 - (fn + fp + idsw) / total if total else None,
        "id_switches": idsw,
        "track_position_rmse_m": math.sqrt(float(np.mean(pos_sq))) if pos_sq else None,
        "track_velocity_rmse_mps": math.sqrt(float(np.mean(vel_sq))) if vel_sq else None,
        "wrong_depth_observations": wrong,
        "wrong_depth_misregistered": misplaced,
    }


def social_metrics(social: SocialCounts | None, dt_s: float, rows: int) -> dict[str, Any]:
    """What the social-context stage did and how well its depth verification found the
    registration errors (:data:`SOCIAL_KEYS`; every value ``None`` without a social stage).

    ``verify_depth_recall = depth_true_flags / depth_positives`` (``None`` without positives)
    and ``verify_depth_precision = depth_true_flags / depth_flags`` (``None`` without flags):
    a flag is an object an applied reply called depth-mismatched; a positive is an object of
    that reply's request whose observation in the request's frame came from a wrong-depth
    camera box and was placed more than :data:`WRONG_DEPTH_ERROR_M` from its shape.
    ``social_leader_s``: rows with a leader in the perception times ``dt_s``.

    Args:
        social: the stage's counts, ``None`` without a social stage.
        dt_s: control step [s].
        rows: the log's rows (``social.leader`` is cut or padded to them).

    Returns:
        The values of :data:`SOCIAL_KEYS`.

    Raises:
        InputError: a count that is not an integer >= 0, or more true flags than flags or positives.
    """
    if social is None:
        return dict.fromkeys(SOCIAL_KEYS)
    if not isinstance(social, SocialCounts):
        raise InputError("social", "a SocialCounts", f"got {type(social).__name__}")
    counts = {}
    for name in ("replies", "applied", "failed", "depth_flags", "depth_true_flags", "depth_positives",
                 "reregistrations", "reregistrations_skipped", "heading_flags"):
        v = getattr(social, name)
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
            raise InputError(f"social.{name}", "a count >= 0", repr(v))
        counts[name] = int(v)
    tp = counts["depth_true_flags"]
    if tp > counts["depth_flags"] or tp > counts["depth_positives"]:
        raise InputError("social.depth_true_flags", "at most depth_flags and depth_positives",
                         f"{tp} (flags {counts['depth_flags']}, positives {counts['depth_positives']})")
    leader = np.zeros(0, dtype=bool) if social.leader is None else np.asarray(social.leader, dtype=bool)[:rows]
    return {
        "social_replies": counts["replies"],
        "social_replies_applied": counts["applied"],
        "social_failed": counts["failed"],
        "social_leader_s": float(np.count_nonzero(leader)) * dt_s,
        "verify_depth_flags": counts["depth_flags"],
        "verify_depth_true_flags": tp,
        "verify_depth_positives": counts["depth_positives"],
        "verify_depth_recall": tp / counts["depth_positives"] if counts["depth_positives"] else None,
        "verify_depth_precision": tp / counts["depth_flags"] if counts["depth_flags"] else None,
        "reregistrations": counts["reregistrations"],
        "reregistrations_skipped": counts["reregistrations_skipped"],
        "verify_heading_flags": counts["heading_flags"],
    }


def _json_float(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def compute_metrics(log: EpisodeLog) -> dict[str, Any]:
    """All metrics of one episode as a JSON-serialisable dict.

    Keys are :data:`METRIC_KEYS`, in that order. Values are plain Python strs
    (``termination``, ``termination_detail``), bools, ints, floats and dicts of ints.
    ``intervention_cycles`` counts the control cycles in which the guard chain did not
    PASS (the entries of ``log.interventions`` that are not PASS), by deciding guard in
    ``intervention_cycles_by_guard`` and by ``"guard:reason"`` in
    ``intervention_cycles_by_reason`` (named apart from the audit summary's intervention
    *stretches*, a different count). A metric that is not defined is ``None``:
    ``min_clearance_m`` when the world held nothing (clearance ``inf``), and
    ``mean_abs_jerk`` with fewer than four position samples. The tracking keys
    (:data:`TRACKING_KEYS`, :func:`tracking_metrics` of ``log.tracking``) are ``None`` when the
    episode ran on ground-truth perception; the social keys (:data:`SOCIAL_KEYS`,
    :func:`social_metrics` of ``log.social``) are ``None`` when it ran without a social stage.

    Args:
        log: the episode.

    Returns:
        The metrics.

    Raises:
        InputError: if ``log`` is malformed (see :meth:`EpisodeLog.validate`).
    """
    a = _checked(log)
    events = _events_by_kind(a)
    d_prox = _proxemic_distance(a)
    counted = _counted_interventions(a)
    by_kind = {kind: len(rows) for kind, rows in events.items()}
    by_guard = _tally([e[1] for e in counted])
    by_reason = _tally([f"{e[1]}:{e[3]}" for e in counted])
    reason, detail = _termination(a)
    return {
        "termination": reason,
        "termination_detail": detail,
        "success": bool(_success(a)),
        "collisions": int(sum(by_kind.values())),
        "svt_s": _count_s(a, _min_clearance(a) < SVT_CLEARANCE_M),
        "time_s": _time_s(a),
        "distance_m": _distance_m(a),
        "min_clearance_m": _json_float(float(np.min(_min_clearance(a)))),
        "intimate_s": _count_s(a, d_prox < INTIMATE_M),
        "personal_s": _count_s(a, (d_prox >= INTIMATE_M) & (d_prox < PERSONAL_M)),
        "path_irregularity": _path_irregularity(a),
        "mean_abs_jerk": _json_float(_mean_abs_jerk(a)),
        "off_traversable_s": _count_s(a, a.off_trav),
        "intervention_cycles": len(counted),
        "intervention_cycles_by_guard": by_guard,
        "collisions_by_kind": by_kind,
        "intervention_cycles_by_reason": by_reason,
        **tracking_metrics(log.tracking),
        **social_metrics(log.social, a.dt_s, len(a.elapsed_s)),
    }


# ---------------------------------------------------------------------------------------------- many runs


def _stats(values: list[float]) -> dict[str, float | int | None]:
    if not values:
        return {"mean": None, "std": None, "min": None, "max": None, "n": 0}
    v = np.asarray(values, dtype=np.float64)
    return {"mean": float(np.mean(v)), "std": float(np.std(v)), "min": float(np.min(v)),
            "max": float(np.max(v)), "n": int(v.size)}


def aggregate(runs: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Summarise the :func:`compute_metrics` dicts of several runs (e.g. seeds).

    Args:
        runs: one metrics dict per run.

    Returns:
        A JSON-serialisable dict with ``runs`` (count), ``successes``, ``success_rate``
        (fraction in [0, 1]), ``collisions_total``; for each of :data:`NUMERIC_KEYS`
        the stats ``{"mean", "std", "min", "max", "n"}`` over the runs where it is not
        ``None`` (``std`` is the population deviation, ddof = 0; all ``None`` with
        ``n = 0`` if no run has a value); and for each of :data:`COUNT_KEYS` the
        counts summed over the runs (kinds in :data:`CONTACT_KINDS` order, other
        names sorted); ``termination``: the number of runs per termination reason
        (:data:`TERMINATION_REASONS` order; runs without the key are not counted).

    Raises:
        InputError: for an empty list, or a run without ``success``/``collisions``
            or with a non-numeric value.
    """
    if isinstance(runs, Mapping) or not isinstance(runs, Sequence) or len(runs) == 0:
        raise InputError("runs", "a non-empty list of metrics dicts", f"got {runs!r}")
    for i, r in enumerate(runs):
        if not isinstance(r, Mapping):
            raise InputError(f"runs[{i}]", "a metrics dict", f"got {type(r).__name__}")
        if not isinstance(r.get("success"), bool):
            raise InputError(f"runs[{i}].success", "a bool", f"got {r.get('success')!r}")
    out: dict[str, Any] = {"runs": len(runs)}
    successes = sum(1 for r in runs if r["success"])
    out["successes"] = successes
    out["success_rate"] = successes / len(runs)
    for key in NUMERIC_KEYS:
        values: list[float] = []
        for i, r in enumerate(runs):
            v = r.get(key)
            if v is None:
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise InputError(f"runs[{i}].{key}", "a number or None", f"got {v!r}")
            if not math.isnan(v):
                values.append(float(v))
        if key == "collisions":
            if len(values) != len(runs):
                raise InputError("runs[].collisions", "a count in every run", f"{len(values)} of {len(runs)}")
            out["collisions_total"] = int(sum(values))
        out[key] = _stats(values)
    for key in COUNT_KEYS:
        total: dict[str, int] = {}
        for i, r in enumerate(runs):
            counts = r.get(key) or {}
            if not isinstance(counts, Mapping):
                raise InputError(f"runs[{i}].{key}", "a dict of counts", f"got {counts!r}")
            for name, n in counts.items():
                total[str(name)] = total.get(str(name), 0) + int(n)
        if key == "collisions_by_kind":
            kinds = [k for k in CONTACT_KINDS if k in total] + sorted(k for k in total if k not in CONTACT_KINDS)
            out[key] = {k: total[k] for k in kinds}
        else:
            out[key] = dict(sorted(total.items()))
    ends: dict[str, int] = {}
    for i, r in enumerate(runs):
        reason = r.get("termination")
        if reason is None:
            continue
        if reason not in TERMINATION_REASONS:
            raise InputError(f"runs[{i}].termination", f"one of {', '.join(TERMINATION_REASONS)}",
                             f"got {reason!r}")
        ends[reason] = ends.get(reason, 0) + 1
    out["termination"] = {k: ends[k] for k in TERMINATION_REASONS if k in ends}
    return out


# ---------------------------------------------------------------------------------------------- table


def _fmt_value(v: Any) -> str:
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return "n/a" if math.isnan(v) else f"{float(v):.3f}"
    return str(v)


def _is_stats(v: Any) -> bool:
    return isinstance(v, Mapping) and {"mean", "std", "min", "max", "n"} <= set(v)


def format_metrics_table(metrics: Mapping[str, Any], title: str = "") -> str:
    """A readable, aligned text table of one run's metrics or of an :func:`aggregate`.

    One row per metric with its value and unit. Counts by name (collisions by
    kind, intervention cycles) are indented rows under their metric. The
    ``termination_detail`` is an indented line under ``termination``, outside the
    columns. For an aggregate,
    each numeric metric shows ``mean +/- std`` and ``[min, max]`` over the runs that
    have it. ``n/a`` marks an undefined value.

    Args:
        metrics: a :func:`compute_metrics` or :func:`aggregate` dict.
        title: optional first line.

    Returns:
        The table, lines joined by ``\\n`` (no trailing newline).
    """
    rows: list[tuple[str, str, str]] = []
    notes: dict[int, str] = {}  # row index -> a free line printed after it
    for key, value in metrics.items():
        unit = UNITS.get(key, "")
        if key == "termination_detail":
            if value and rows:
                notes[len(rows) - 1] = f"  {value}"
            continue
        if key == "termination" and isinstance(value, str):
            unit = ""
        if _is_stats(value):
            if value["n"] == 0:
                text = "n/a"
            else:
                text = (f"{_fmt_value(value['mean'])} +/- {_fmt_value(value['std'])}  "
                        f"[{_fmt_value(value['min'])}, {_fmt_value(value['max'])}]  n={value['n']}")
            rows.append((key, text, unit))
        elif isinstance(value, Mapping):
            rows.append((key, str(sum(int(n) for n in value.values())) if value else "0", unit))
            rows.extend((f"  {name}", _fmt_value(n), unit) for name, n in value.items())
        else:
            rows.append((key, _fmt_value(value), unit))
    header = ("metric", "value", "unit")
    w_name = max(len(r[0]) for r in [header, *rows])
    w_value = max(len(r[1]) for r in [header, *rows])
    lines = [title] if title else []
    lines.append(f"{header[0]:<{w_name}}  {header[1]:>{w_value}}  {header[2]}")
    lines.append("-" * (w_name + w_value + 4 + max(len(r[2]) for r in [header, *rows])))
    for i, (n, v, u) in enumerate(rows):
        lines.append(f"{n:<{w_name}}  {v:>{w_value}}  {u}".rstrip())
        if i in notes:
            lines.append(notes[i])
    return "\n".join(lines)
