"""The embedded social reasoner: the paper's social context from geometry alone, no model.

Everything is in the robot frame of the request (x forward, y left); object velocities are
ground velocities in that frame, the robot's is ``request.robot_velocity`` ``v_r``.

Score (per object ``j``, position ``p``, velocity ``v``, radius ``r``): the relative velocity
``w = v - v_r`` gives the closest approach time and distance

    t* = max(0, -p.w / |w|^2),    d* = |p + w t*|,

and a contact when ``d* < R = r + r_robot + contact_margin_m`` while closing (``p.w < 0``), at
the time-to-collision ``ttc`` (the first root of ``|p + w t| = R``; 0 when already inside). With

    f(t) = 5 - 4 clip((t - ttc_critical_s) / (ttc_ignore_s - ttc_critical_s), 0, 1)

a contact scores ``f(ttc)`` (5 within ``ttc_critical_s``, falling to 1 at ``ttc_ignore_s``), a
near miss ``1 + (f(t*) - 1) exp(-((d* - R) / miss_scale_m)^2)``; an object walking at the robot
adds ``approach_bump * max(0, cos a)`` (``a`` the angle between ``v`` and ``-p``); relevant
scores are clipped to ``[1, 5]``. An object moving away (``p.w >= 0``, outside ``R``) or farther
than ``relevant_range_m`` is not relevant: score 0. A non-person object (a bag, a pole, a
stroller) within ``relevant_range_m`` stays relevant with at least 1, and at least
``object_near_path_score`` (4) within ``object_path_distance_m`` of the path (the segment robot ->
goal; along the robot's heading without a goal): the paper's swinging bag.

People's floors (within ``relevant_range_m``; scores that do not hurt): a person on a collision
course (a contact within ``ttc_ignore_s``) or within ``personal_space_m`` scores at least
``person_near_score`` (3, the default); one walking away farther than ``person_far_m`` scores 0;
any other at least ``person_min_score`` (2). A leader is exempt (it is never that near).

Leader (score :data:`~g2nav_safe.social.types.LEADER_SCORE`): a person ahead (``x > 0``, farther
than ``personal_space_m``: the following gap, within ``leader_max_range_m``, within
``leader_corridor_m`` of the path), walking within ``leader_angle_deg`` of the robot's direction
of travel (of the goal direction when the robot stands, below ``slow_speed_mps``), at a speed
``|v|`` with ``||v| - s| <= leader_speed_ratio s`` (``s`` the robot's speed, or
``robot.max_speed_mps`` when it stands), and not on a collision course (no contact within
``ttc_ignore_s``) unless the robot catches up slowly (``|w| <= leader_closing_mps`` and the
contact beyond ``ttc_critical_s``: the robot then follows it). At most ``leader_max_count``
leaders (the held ones first, then the nearest ahead along the path).

Hysteresis (the reasoner's own state, keyed by object id; deterministic per episode): an object
that led in a reply of the last ``leader_hold_s`` keeps leading while the looser conditions hold
(angle ``+ leader_hold_angle_deg``, speed ratio and closing speed ``+ leader_hold_speed_ratio``,
range and corridor ``+ leader_hold_m``; the following gap and ``ttc_critical_s`` are not relaxed).
A request whose stamp is not newer than the last one's (a new episode, a replay) starts afresh,
as does :meth:`EmbeddedReasoner.reset`.

Depth check (needs the camera model and the object's ``box_xyxy``): a box of height ``h`` [px]
of an object of prior height ``H`` (the registrar's :data:`PRIOR_HEIGHTS_M`) implies the
optical depth ``fy H / h`` of the object's near side; the registered one is the optical depth of
the object's position at half its height minus its radius. ``depth_ok`` is False when they differ
by more than ``depth_tolerance`` of the box's depth. A box touching the image border is clipped:
its height says nothing, and it is not judged; nor is a label without a prior height (a wrong
guess of the height would call a right depth wrong, and a re-registration is not free).

Heading check (``request.box_history[id]``, at least ``heading_min_boxes`` boxes): the box
centre's image velocity is a Theil-Sen fit (the median of the slopes of every pair of boxes) over
the whole history, its motion ``m`` that velocity times the history's span ``T``; the track's
relative velocity ``w`` projected over the same span (the position at half height at the first
and at the last box) gives ``q``. The noise of ``m`` follows from the residual spread ``sigma``
of the boxes about the fitted line (1.4826 MAD, at least ``heading_pixel_noise_px``): ``se = sigma
T / sqrt(sum (t_i - mean t)^2)``; the threshold is the largest of ``heading_min_motion_px``,
``heading_noise_sigmas * se`` and ``heading_size_fraction`` of the box height. ``heading_ok`` is
False when both ``|m|`` and ``|q|`` exceed the threshold and their directions differ by more than
``heading_tolerance_deg``, or when only one exceeds it, by ``heading_still_factor`` thresholds,
and ``|m - q| > heading_still_gap * max(|m|, |q|)`` (a box walking while its track stands, or the
other way round). Along an image axis where any box of the history touches the border the
motion is not read (a clipped box's centre moves with the clipping, e.g. down as a near person's
feet come into view while the person rises in the image). The robot's own turn is not in the
request: the boxes must come turned into the newest image's orientation (the simulator's loop does
it, :func:`g2nav_safe.sim.social_loop.derotate_box`; on the robot the worker's caller, from the
odometry's yaw); the robot's translation is in ``w``.

Traversability: the labels of ``social.traversable_labels`` (``non_traversable_labels``) that are
in ``request.label_names``, all of them when the request has no label image.

Bad input never raises: an object with a non-finite position, velocity or radius (or a repeated
id) is rejected by name; a request whose robot velocity is not finite fails as a whole.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from g2nav_safe.config import CameraSettings, StackSettings
from g2nav_safe.errors import InputError
from g2nav_safe.perception.camera_model import CameraModel
from g2nav_safe.perception.registration import PRIOR_HEIGHTS_M
from g2nav_safe.social.types import (
    LEADER_SCORE,
    SCORE_MAX,
    ObjectAssessment,
    Rejection,
    SocialReply,
    SocialRequest,
)
from g2nav_safe.types import TrackedObject

__all__ = ["EmbeddedReasoner", "bench_embedded_case"]

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

#: a box edge within this of the image border is clipped [px]
_BORDER_PX = 1.0
#: a relative speed below this has no closest approach (the object keeps its range) [m/s]
_EPS_SPEED = 1e-6
#: the heading check reads at most this many of an object's newest boxes
_MAX_HISTORY = 32


class EmbeddedReasoner:
    """The ``embedded`` social backend: scores, leaders, depth and heading checks from geometry.

    Deterministic and vectorised over the objects; the maths is in the module docstring.

    Args:
        settings: the stack's settings (``social.embedded``, ``social.traversable_labels``,
            ``robot``, ``perception.registration``).
        camera: the camera model (:class:`~g2nav_safe.perception.camera_model.CameraModel`) the
            boxes are in; a request's own ``camera`` takes its place. Without one, depth and
            heading are not judged (``True``).
    """

    name = "embedded"
    #: the reasoner answers at once; the simulator models no delay unless told
    nominal_latency_s = 0.0
    #: it reads boxes, box histories and the label image, never the RGB images (none need be sent)
    needs_images = False

    def __init__(self, settings: StackSettings | None = None, camera: Any = None) -> None:
        self.settings = StackSettings() if settings is None else settings
        self.camera = camera
        reg = self.settings.perception.registration
        self._heights = dict(PRIOR_HEIGHTS_M)
        self._default_height_m = float(reg.default_height_m)
        self._ground_z_m = float(reg.ground_z_m)
        self._people = frozenset(self.settings.social.embedded.people_labels)
        self._leader_seen: dict[int, float] = {}  # leader id -> the last request stamp it led at [s]
        self._last_stamp = -math.inf

    def reset(self) -> None:
        """Forget the leaders of earlier replies (a new episode; also done when a request's stamp is not
        newer than the last one's)."""
        self._leader_seen.clear()
        self._last_stamp = -math.inf

    def _held_leaders(self, stamp: float, ids: list[int]) -> NDArray[np.bool_]:
        """Which of ``ids`` led within ``leader_hold_s`` before ``stamp`` (a stamp not newer than the
        last request's, or not finite, starts afresh)."""
        if not (math.isfinite(stamp) and stamp > self._last_stamp):
            self.reset()
        hold = float(self.settings.social.embedded.leader_hold_s)
        seen = self._leader_seen
        return np.array([oid in seen and stamp - seen[oid] <= hold for oid in ids], dtype=bool)

    def _remember_leaders(self, stamp: float, ids: list[int], leader: NDArray[np.bool_]) -> None:
        if not math.isfinite(stamp):
            return
        self._last_stamp = stamp
        hold = float(self.settings.social.embedded.leader_hold_s)
        for oid, ld in zip(ids, leader.tolist()):
            if ld:
                self._leader_seen[oid] = stamp
        for oid in [k for k, t in self._leader_seen.items() if stamp - t > hold]:
            del self._leader_seen[oid]

    # ------------------------------------------------------------------ the backend protocol

    def assess(self, request: SocialRequest) -> SocialReply:
        """Assess every object of ``request`` (never raises: a failure is a failed reply)."""
        t0 = time.perf_counter()
        try:
            reply = self._assess(request)
        except Exception as exc:  # a bug here must not take the worker down; nothing is applied
            logger.exception("embedded reasoner failed")
            return SocialReply.failed(request, self.name, f"embedded reasoner error: {type(exc).__name__}: {exc}",
                                      time.perf_counter() - t0)
        return reply

    # ------------------------------------------------------------------ parts

    def _assess(self, request: SocialRequest) -> SocialReply:
        t0 = time.perf_counter()
        stamp = float(request.stamp_s)
        vr = np.asarray(request.robot_velocity, dtype=float).reshape(-1)
        if vr.shape != (2,) or not np.isfinite(vr).all():
            return SocialReply.failed(request, self.name, "request.robot_velocity: expected 2 finite numbers [m/s], "
                                      f"got {vr.tolist()!r}"[:200])
        rejected: list[Rejection] = []
        goal = self._goal(request.goal, rejected)
        objects, pos, vel, radius = self._valid_objects(request.objects, rejected)
        trav, non_trav = self._ground_labels(request)
        if not objects:
            return SocialReply(stamp, self.name, {}, trav, non_trav, tuple(rejected), time.perf_counter() - t0)
        person = np.array([o.label in self._people for o in objects])
        height = np.array([self._heights.get(o.label, self._default_height_m) for o in objects])

        ids = [int(o.object_id) for o in objects]
        held = self._held_leaders(stamp, ids)
        geo = self._geometry(pos, vel, radius, person, vr, goal, held)
        self._remember_leaders(stamp, ids, geo["leader"])
        depth_ok, depth_why, heading_ok, heading_why = self._camera_checks(request, objects, pos, vel, radius, height,
                                                                           vr)

        assessments: dict[int, ObjectAssessment] = {}
        for obj, rel, score, d_ok, h_ok, *why in zip(objects, geo["relevant"].tolist(), geo["score"].tolist(),
                                                      depth_ok.tolist(), heading_ok.tolist(), geo["why"], depth_why,
                                                      heading_why):
            assessments[obj.object_id] = ObjectAssessment(obj.object_id, relevant=rel, score=score, depth_ok=d_ok,
                                                          heading_ok=h_ok, reason="; ".join(filter(None, why)))
        return SocialReply(stamp, self.name, assessments, trav, non_trav, tuple(rejected), time.perf_counter() - t0)

    @staticmethod
    def _goal(goal: Any, rejected: list[Rejection]) -> FloatArray | None:
        if goal is None:
            return None
        try:
            g = np.asarray(goal, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            g = np.full(1, np.nan)
        if g.shape != (2,) or not np.isfinite(g).all():
            rejected.append(Rejection("request.goal", "expected 2 finite numbers [m]; the path runs along the "
                                      "robot's heading instead"))
            return None
        return g

    @staticmethod
    def _valid_objects(objects: Sequence[Any], rejected: list[Rejection]
                       ) -> tuple[list[TrackedObject], FloatArray, FloatArray, FloatArray]:
        """The objects that can be assessed with their positions, velocities and radii; the rest rejected by name."""
        tracked: list[tuple[int, TrackedObject]] = []
        for i, obj in enumerate(objects):
            if isinstance(obj, TrackedObject):
                tracked.append((i, obj))
            else:
                rejected.append(Rejection(f"objects[{i}]", f"expected a TrackedObject, got {type(obj).__name__}"))
        n = len(tracked)
        pos = np.array([o.position for _, o in tracked], dtype=float).reshape(n, 2)
        vel = np.array([o.velocity for _, o in tracked], dtype=float).reshape(n, 2)
        radius = np.full(n, np.nan)
        for k, (_, obj) in enumerate(tracked):
            try:
                radius[k] = float(obj.radius_m)
            except (TypeError, ValueError):
                pass
        good_pos = np.isfinite(pos).all(axis=1)
        good_vel = np.isfinite(vel).all(axis=1)
        good_r = np.isfinite(radius) & (radius >= 0.0)
        keep: list[int] = []
        seen: set[int] = set()
        for k, ((i, obj), p_ok, v_ok, r_ok) in enumerate(zip(tracked, good_pos.tolist(), good_vel.tolist(),
                                                             good_r.tolist())):
            if p_ok and v_ok and r_ok and obj.object_id not in seen:
                seen.add(obj.object_id)
                keep.append(k)
                continue
            what = f"objects[{i}] (id {obj.object_id})"
            if not (p_ok and v_ok and r_ok):
                bad = [name for name, ok in (("position", p_ok), ("velocity", v_ok), ("radius_m", r_ok)) if not ok]
                rejected.append(Rejection(what, ", ".join(bad) + " not finite (a radius also >= 0): not assessed"))
            else:
                rejected.append(Rejection(what, "repeated id; the first object with it is assessed"))
        return [tracked[k][1] for k in keep], pos[keep], vel[keep], radius[keep]

    def _ground_labels(self, request: SocialRequest) -> tuple[tuple[str, ...], tuple[str, ...]]:
        social = self.settings.social
        if request.labels is None:
            return tuple(social.traversable_labels), tuple(social.non_traversable_labels)
        seen = set(request.label_names)
        return (tuple(n for n in social.traversable_labels if n in seen),
                tuple(n for n in social.non_traversable_labels if n in seen))

    def _geometry(self, pos: FloatArray, vel: FloatArray, radius: FloatArray, person: NDArray[np.bool_],
                  vr: FloatArray, goal: FloatArray | None, held: NDArray[np.bool_] | None = None
                  ) -> dict[str, Any]:
        """Scores, relevance and leaders (the module docstring's formulas), one array each; ``held``
        marks the objects that were leaders in the last replies (the looser hold conditions)."""
        e = self.settings.social.embedded
        max_speed = float(self.settings.robot.max_speed_mps)
        reach = radius + float(self.settings.robot.footprint_radius_m) + e.contact_margin_m
        w = vel - vr
        a = np.einsum("ij,ij->i", w, w)
        b = np.einsum("ij,ij->i", pos, w)
        rng = np.hypot(pos[:, 0], pos[:, 1])
        c = rng ** 2 - reach ** 2
        moving = a > _EPS_SPEED ** 2
        safe_a = np.where(moving, a, 1.0)
        t_star = np.where(moving, np.maximum(-b / safe_a, 0.0), 0.0)
        d_star = np.hypot(pos[:, 0] + w[:, 0] * t_star, pos[:, 1] + w[:, 1] * t_star)
        inside = c <= 0.0
        closing = b < 0.0
        contact = inside | (closing & (d_star < reach))
        root = np.sqrt(np.maximum(b * b - a * c, 0.0))
        ttc = np.where(inside, 0.0, np.where(contact, (-b - root) / safe_a, np.inf))

        def f(t: FloatArray) -> FloatArray:
            span = e.ttc_ignore_s - e.ttc_critical_s
            return SCORE_MAX - 4.0 * np.clip((t - e.ttc_critical_s) / span, 0.0, 1.0)

        miss = np.maximum(d_star - reach, 0.0)
        s_time = np.where(contact, f(ttc), 1.0 + (f(t_star) - 1.0) * np.exp(-(miss / e.miss_scale_m) ** 2))
        speed = np.hypot(vel[:, 0], vel[:, 1])
        heads = (speed > e.min_speed_mps) & (rng > 0.0)
        cos_a = np.where(heads, -np.einsum("ij,ij->i", pos, vel) / np.where(heads, rng * speed, 1.0), 0.0)
        score = np.clip(s_time + e.approach_bump * np.maximum(cos_a, 0.0), 1.0, SCORE_MAX)

        # the path: robot -> goal, or along the direction of travel (+x when standing) without a goal
        robot_speed = float(np.hypot(vr[0], vr[1]))
        standing = robot_speed < e.slow_speed_mps
        travel = vr / robot_speed if robot_speed > 0.0 and not standing else np.array([1.0, 0.0])
        goal_len = float(np.hypot(goal[0], goal[1])) if goal is not None else 0.0
        if goal is not None and goal_len > 1e-3:
            path_dir, path_len = goal / goal_len, goal_len
        else:
            path_dir, path_len = travel, float(e.relevant_range_m)
        along = np.clip(pos @ path_dir, 0.0, path_len)
        d_path = np.hypot(pos[:, 0] - along * path_dir[0], pos[:, 1] - along * path_dir[1])

        in_range = rng <= e.relevant_range_m
        relevant = in_range & (closing | inside)
        thing = ~person & in_range
        near_path = thing & (d_path <= e.object_path_distance_m)
        floor = np.where(near_path, e.object_near_path_score, 1.0)
        score = np.where(thing, np.maximum(score, floor), score)
        relevant = relevant | thing
        score = np.where(relevant, score, 0.0)

        ref_dir = path_dir if standing and goal is not None and goal_len > 1e-3 else travel
        ref_speed = max_speed if standing else robot_speed
        cos_lead = np.where(speed > 0.0, (vel @ ref_dir) / np.where(speed > 0.0, speed, 1.0), -1.0)
        collision_course = contact & (ttc <= e.ttc_ignore_s)
        w_speed = np.sqrt(a)
        held = np.zeros(len(pos), dtype=bool) if held is None else held

        def lead_ok(extra_angle: float, extra_ratio: float, extra_m: float) -> NDArray[np.bool_]:
            # a leader the robot catches up with slowly stays one (the robot follows it), a fast approach not
            catching = collision_course & ~((w_speed <= e.leader_closing_mps + extra_ratio * ref_speed)
                                            & (ttc > e.ttc_critical_s))
            return (person & (pos[:, 0] > 0.0) & (rng > e.personal_space_m)
                    & (rng <= e.leader_max_range_m + extra_m) & (d_path <= e.leader_corridor_m + extra_m)
                    & (cos_lead >= math.cos(math.radians(min(90.0, e.leader_angle_deg + extra_angle))))
                    & (np.abs(speed - ref_speed) <= (e.leader_speed_ratio + extra_ratio) * ref_speed)
                    & (speed > 0.0) & ~catching)

        candidate = lead_ok(0.0, 0.0, 0.0) | (held & lead_ok(e.leader_hold_angle_deg, e.leader_hold_speed_ratio,
                                                             e.leader_hold_m))
        # at most leader_max_count: the held ones first, then the nearest ahead along the path
        leader = np.zeros(len(pos), dtype=bool)
        order = sorted(np.flatnonzero(candidate).tolist(), key=lambda k: (not held[k], float(along[k]), k))
        leader[order[: e.leader_max_count]] = True
        # a person on a collision course or within personal space never below person_near_score; one
        # walking away scores low only when far (person_far_m); any other person at least person_min_score
        near = person & in_range & (collision_course | (rng <= e.personal_space_m))
        away = person & ~relevant & ~near & (rng > e.person_far_m)
        floor_p = np.where(near, e.person_near_score, np.where(away, 0.0, e.person_min_score))
        personal = person & ~relevant & ~leader & ~away & in_range
        # the cap spares a person walking at the robot (head-on)
        cap = np.where(cos_a >= e.person_head_on_cos, SCORE_MAX, np.maximum(e.person_max_score, floor_p))
        score = np.where(person & in_range & ~leader, np.clip(score, floor_p, cap), score)
        score = np.where(leader, LEADER_SCORE, score)
        relevant = relevant | leader | (person & near)

        why = []
        lists = (leader, in_range, contact, near_path, thing, relevant, personal, speed, rng, ttc, d_path, d_star,
                 t_star)
        for ld, inr, con, near, th, rel, pers, spd, dist, tc, dp, ds, ts in zip(*(x.tolist() for x in lists)):
            if ld:
                why.append(f"leader: walking the robot's way at {spd:.2f} m/s, {dist:.1f} m ahead")
            elif not inr:
                why.append(f"beyond {e.relevant_range_m:g} m ({dist:.1f} m)")
            elif con:
                why.append(f"contact in {tc:.1f} s")
            elif near:
                why.append(f"{'static ' if spd <= e.min_speed_mps else ''}object {dp:.1f} m from the path")
            elif th:
                why.append(f"object {dp:.1f} m from the path")
            elif not rel:
                why.append("not closing in (moving away or keeping pace)" + (", within person_far_m" if pers else ""))
            else:
                why.append(f"closest approach {ds:.1f} m in {ts:.1f} s")
        return {"score": score, "relevant": relevant, "leader": leader, "why": why}

    def _camera_checks(self, request: SocialRequest, objects: list[TrackedObject], pos: FloatArray,
                       vel: FloatArray, radius: FloatArray, height: FloatArray, vr: FloatArray
                       ) -> tuple[NDArray[np.bool_], list[str], NDArray[np.bool_], list[str]]:
        """The depth and the heading checks: ``(depth_ok, depth_why, heading_ok, heading_why)``.

        The depth check projects each object's position at half its height; the heading check its
        relative motion over its box history.
        """
        n = len(objects)
        depth_ok, heading_ok = np.ones(n, dtype=bool), np.ones(n, dtype=bool)
        depth_why, heading_why = [""] * n, [""] * n
        cam = request.camera if request.camera is not None else self.camera
        if cam is None:
            return depth_ok, depth_why, heading_ok, heading_why
        centre = np.empty((n, 3))
        centre[:, :2] = pos
        centre[:, 2] = self._ground_z_m + 0.5 * height
        _, depth = cam.project(centre)
        self._depth_check(cam, objects, radius, height, np.asarray(depth, dtype=float), depth_ok, depth_why)
        self._heading_check(cam, request, objects, pos, vel - vr, centre[:, 2], heading_ok, heading_why)
        return depth_ok, depth_why, heading_ok, heading_why

    def _depth_check(self, cam: Any, objects: list[TrackedObject], radius: FloatArray, height: FloatArray,
                     depth: FloatArray, ok: NDArray[np.bool_], why: list[str]) -> None:
        """Box height against the registered depth (in place in ``ok`` and ``why``)."""
        boxes, malformed = _stack_boxes([o.box_xyxy for o in objects])
        for k in malformed:
            why[k] = "depth not judged: box is not 4 numbers"
        finite = np.isfinite(boxes).all(axis=1)
        good = finite & (boxes[:, 2:] > boxes[:, :2]).all(axis=1)
        free = ((boxes[:, :2] > _BORDER_PX) & (boxes[:, 2:] < np.array([cam.width_px, cam.height_px]) - _BORDER_PX)
                ).all(axis=1)
        prior = np.array([o.label in self._heights for o in objects])
        judge = good & free & prior
        for k, g, f in zip(np.flatnonzero(finite & ~judge).tolist(), good[finite & ~judge].tolist(),
                           free[finite & ~judge].tolist()):
            why[k] = ("depth not judged: empty box" if not g else "depth not judged: box clipped at the image border"
                      if not f else f"depth not judged: no prior height for {objects[k].label!r}")
        idx = np.flatnonzero(judge)
        if idx.size == 0:
            return
        near = depth[idx] - radius[idx]
        d_box = float(cam.K[1, 1]) * height[idx] / (boxes[idx, 3] - boxes[idx, 1])
        tol = self.settings.social.embedded.depth_tolerance
        behind = ~(near > 0.0)  # NaN compares False without a warning
        wrong = behind | (np.abs(near - d_box) > tol * d_box)
        ok[idx] = ~wrong
        for j in np.flatnonzero(wrong).tolist():
            why[int(idx[j])] = ("depth: registered position not in front of the camera, yet the camera sees it"
                                if behind[j] else f"depth: box height says {d_box[j]:.1f} m, registered "
                                f"{near[j]:.1f} m")

    @staticmethod
    def _box_tracks(request: SocialRequest, objects: list[TrackedObject], why: list[str]
                    ) -> tuple[FloatArray, FloatArray]:
        """Per object its box history as arrays: ``stamps (n, M)`` [s] and ``boxes (n, M, 4)`` [px],
        NaN-padded (``M`` the longest history; an object without a usable history is all NaN)."""
        n = len(objects)
        hists: list[Any] = [None] * n
        history = request.box_history
        if history:
            for k, obj in enumerate(objects):
                hist = history.get(obj.object_id)
                if hist:
                    hists[k] = hist
        m = max((len(h) for h in hists if h is not None), default=1)
        try:
            m = max(1, min(int(m), _MAX_HISTORY))
        except TypeError:
            m = 1
        table = np.full((n, m, 5), np.nan)
        flat: list[Any] = []
        where: list[tuple[int, int]] = []
        for k, hist in enumerate(hists):
            if hist is None:
                continue
            try:
                rows = [(entry[0], *entry[1]) for entry in tuple(hist)[-m:]]
            except (TypeError, IndexError):
                why[k] = "heading not judged: box history is not (stamp, box) pairs"
                continue
            flat.extend(rows)
            where.extend((k, j) for j in range(len(rows)))
        if flat:
            arr, bad = _stack_boxes(flat, 5)
            for i in bad:
                why[where[i][0]] = "heading not judged: box history is not (stamp, box) pairs"
            ks, js = np.array(where).T
            table[ks, js] = arr
            for i in bad:  # a malformed entry spoils its object's whole history
                table[where[i][0]] = np.nan
        bad = ~np.isfinite(table).all(axis=2)
        table[bad] = np.nan
        return table[:, :, 0], table[:, :, 1:]

    def _heading_check(self, cam: Any, request: SocialRequest, objects: list[TrackedObject], pos: FloatArray,
                       w: FloatArray, z_mid: FloatArray, ok: NDArray[np.bool_], why: list[str]) -> None:
        """The box centre's motion, a robust fit over the whole history, against the image motion of
        the track's relative velocity ``w`` (in place; the module docstring's heading check)."""
        e = self.settings.social.embedded
        stamps, boxes = self._box_tracks(request, objects, why)
        n, m = stamps.shape
        have = np.isfinite(stamps)
        count = have.sum(axis=1)
        if m < 2 or not (count >= e.heading_min_boxes).any():
            return
        size = np.array([float(cam.width_px), float(cam.height_px)])
        centre = 0.5 * (boxes[:, :, :2] + boxes[:, :, 2:])                    # (n, m, 2)
        with np.errstate(invalid="ignore"):
            lo = np.nanmin(np.where(have[:, :, None], boxes[:, :, :2], np.inf), axis=1)
            hi = np.nanmax(np.where(have[:, :, None], boxes[:, :, 2:], -np.inf), axis=1)
        axes = (lo > _BORDER_PX) & (hi < size - _BORDER_PX)                     # (n, 2)
        # Theil-Sen slope per axis over every pair of boxes (robust to a jumpy box)
        t = np.where(have, stamps, 0.0)
        dt_pair = t[:, None, :] - t[:, :, None]                                  # (n, m, m): t_j - t_i
        pair = have[:, None, :] & have[:, :, None] & (dt_pair > 1e-6)
        safe_dt = np.where(pair, dt_pair, 1.0)
        c0 = np.where(have[:, :, None], centre, 0.0)
        slopes = (c0[:, None, :, :] - c0[:, :, None, :]) / safe_dt[..., None]    # (n, m, m, 2)
        slopes = np.where(pair[..., None], slopes, np.nan).reshape(n, m * m, 2)
        enough = (count >= e.heading_min_boxes) & pair.reshape(n, -1).any(axis=1)
        idx = np.flatnonzero(enough)
        if idx.size == 0:
            return
        slope = _median_rows(slopes[idx])                                        # (k, 2) [px/s]
        tk, hk = t[idx], have[idx]
        t_first = np.where(hk, tk, np.inf).min(axis=1)
        t_last = np.where(hk, tk, -np.inf).max(axis=1)
        span = t_last - t_first
        # the residual spread about the fitted line: the box's pixel noise (floored)
        inter = _median_rows(np.where(hk[:, :, None], centre[idx] - slope[:, None, :] * tk[:, :, None], np.nan))
        resid = np.where(hk[:, :, None], centre[idx] - inter[:, None, :] - slope[:, None, :] * tk[:, :, None], np.nan)
        mad = 1.4826 * _median_rows(np.abs(resid).reshape(idx.size, -1, 1))[:, 0]
        sigma = np.maximum(mad, e.heading_pixel_noise_px)
        t_mean = np.nanmean(np.where(hk, tk, np.nan), axis=1)
        spread = np.sqrt(np.nansum(np.where(hk, (tk - t_mean[:, None]) ** 2, np.nan), axis=1))
        noise_motion = sigma * span / np.maximum(spread, 1e-9)                   # 1-sigma of the fitted motion
        last = np.clip(count[idx] - 1, 0, m - 1)
        last_box = boxes[idx, last]
        box_h = last_box[:, 3] - last_box[:, 1]
        threshold = np.maximum.reduce([np.full(idx.size, e.heading_min_motion_px),
                                       e.heading_noise_sigmas * noise_motion,
                                       e.heading_size_fraction * np.where(np.isfinite(box_h), box_h, 0.0)])
        motion = slope * span[:, None]
        # the track's relative motion over the same span, projected (start and end at half height)
        stamp = float(request.stamp_s)
        ends = np.empty((2 * idx.size, 3))
        ends[: idx.size, :2] = pos[idx] - w[idx] * (stamp - t_last)[:, None]
        ends[idx.size:, :2] = pos[idx] - w[idx] * (stamp - t_first)[:, None]
        ends[:, 2] = np.concatenate([z_mid[idx], z_mid[idx]])
        uv, _ = cam.project(ends)
        proj = uv[: idx.size] - uv[idx.size:]
        ax = axes[idx]
        motion = np.where(ax, motion, 0.0)
        proj = np.where(ax & np.isfinite(proj), proj, 0.0)
        m_img = np.hypot(motion[:, 0], motion[:, 1])
        m_proj = np.hypot(proj[:, 0], proj[:, 1])
        valid = np.isfinite(span) & (span > 0.0)
        judged = valid & (m_img > threshold) & (m_proj > threshold)
        with np.errstate(invalid="ignore", divide="ignore"):
            cos = np.einsum("ij,ij->i", motion, proj) / np.where(judged, m_img * m_proj, 1.0)
        off = judged & (cos < math.cos(math.radians(e.heading_tolerance_deg)))
        # one moves, the other does not: the box moves well beyond what the track says, or the other way
        gap = np.hypot(motion[:, 0] - proj[:, 0], motion[:, 1] - proj[:, 1])
        big = np.maximum(m_img, m_proj)
        apart = valid & ~judged & (big > e.heading_still_factor * threshold) & (gap > e.heading_still_gap * big)
        wrong = off | apart
        ok[idx[wrong]] = False
        for j in np.flatnonzero(wrong).tolist():
            if off[j]:
                angle = math.degrees(math.acos(max(-1.0, min(1.0, float(cos[j])))))
                what = f"the box moves {angle:.0f} deg off the track's projected velocity"
            else:
                what = (f"the box moves {m_img[j]:.0f} px, the track's projected velocity {m_proj[j]:.0f} px")
            why[int(idx[j])] = f"heading: {what} ({m_img[j]:.0f} px over {span[j]:.2f} s, {count[idx[j]]} boxes)"


def _median_rows(a: FloatArray) -> FloatArray:
    """The median over axis 1 of ``a`` ``(k, P, c)`` ignoring NaN (NaN where a row has none): a sort
    and a gather, much cheaper than ``np.nanmedian`` on small rows."""
    srt = np.sort(a, axis=1)  # NaN last
    cnt = np.count_nonzero(~np.isnan(a), axis=1)                                   # (k, c)
    top = a.shape[1] - 1
    lo = np.minimum(np.maximum(cnt - 1, 0) // 2, top)
    hi = np.minimum(cnt // 2, top)
    rows = np.arange(a.shape[0])[:, None]
    cols = np.arange(a.shape[2])[None, :]
    med = 0.5 * (srt[rows, lo, cols] + srt[rows, hi, cols])
    return np.where(cnt > 0, med, np.nan)


def _stack_boxes(rows: Sequence[Any], width: int = 4) -> tuple[FloatArray, list[int]]:
    """``(n, width)`` floats of ``rows`` (``None``: NaN), and the indices of malformed rows (NaN too).

    One conversion for the usual case of well-formed rows; row by row only when one is not.
    """
    n = len(rows)
    blank = (math.nan,) * width
    filled = [blank if r is None else r for r in rows]
    try:
        out = np.array(filled, dtype=float).reshape(n, width)
        return out, []
    except (TypeError, ValueError):
        pass
    out = np.full((n, width), np.nan)
    bad: list[int] = []
    for k, r in enumerate(filled):
        try:
            out[k] = np.asarray(r, dtype=float).reshape(width)
        except (TypeError, ValueError):
            bad.append(k)
    return out, bad


def bench_embedded_case(n_objects: int = 30, seed: int = 0) -> tuple[EmbeddedReasoner, SocialRequest]:
    """A scene for timing :meth:`EmbeddedReasoner.assess`: the simulator's default camera, the robot at
    0.8 m/s towards a goal 8 m ahead, ``n_objects`` objects 1 - 9 m ahead (a quarter of them bags, the
    rest walking people) with their image boxes (one in five registered 3 m too far) and a three-box
    history each, and a label image of floor and grass.

    Raises:
        InputError: ``n_objects < 1``.
    """
    if isinstance(n_objects, bool) or not isinstance(n_objects, int) or n_objects < 1:
        raise InputError("n_objects", "an integer >= 1", repr(n_objects))
    rng = np.random.default_rng(seed)
    camera = CameraModel.from_settings(CameraSettings())
    settings = StackSettings()
    bearing = rng.uniform(-0.7, 0.7, n_objects)
    dist = rng.uniform(1.0, 9.0, n_objects)
    xy = np.column_stack([dist * np.cos(bearing), dist * np.sin(bearing)])
    vel = rng.uniform(-1.2, 1.2, (n_objects, 2))
    robot_v = np.array([0.8, 0.0])
    objects, history = [], {}
    for i in range(n_objects):
        label = "bag" if i % 4 == 0 else "person"
        r, h = (0.2, 0.5) if label == "bag" else (0.3, 1.7)

        def box(centre: FloatArray, r: float = r, h: float = h) -> tuple[float, float, float, float]:
            near = np.array([[centre[0] - r, centre[1] - r, 0.0], [centre[0] - r, centre[1] + r, h]])
            uv, _ = camera.project(near)
            lo, hi = uv.min(axis=0), uv.max(axis=0)
            return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])
        history[i] = tuple((2.0 - dt, box(xy[i] - (vel[i] - robot_v) * dt)) for dt in (0.2, 0.1, 0.0))
        registered = xy[i] * (1.0 + 3.0 / dist[i]) if i % 5 == 1 else xy[i]
        objects.append(TrackedObject(i, registered, vel[i], r, label=label, stamp_s=2.0, box_xyxy=history[i][-1][1]))
    labels = np.zeros((camera.height_px // 4, camera.width_px // 4), dtype=np.int32)
    labels[: labels.shape[0] // 3] = 1
    request = SocialRequest(2.0, tuple(objects), box_history=history, robot_velocity=robot_v,
                            goal=np.array([8.0, 0.5]), camera=camera, labels=labels, label_names=("floor", "grass"))
    return EmbeddedReasoner(settings, camera), request
