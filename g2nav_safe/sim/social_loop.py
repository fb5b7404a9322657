"""The social-context stage in the simulator's closed loop (issue 12), in simulated time.

One :class:`SimSocialStage` per episode sits between perception and the control stack. Every
control cycle (:meth:`SimSocialStage.step`):

1. the objects' image boxes go into a history per object (each box stamped with its
   observation's time, the last :data:`BOX_HISTORY_S` seconds); with the ground-truth perception
   (which reports no boxes) each tracked person gets the simulated camera's box of its shape; a
   track that coasts (its last observation older than :data:`BOX_FRESH_S`) is sent without its
   stale box;
2. when :class:`~g2nav_safe.social.worker.SocialSchedule` says a request is due (``rate_hz``,
   none while one is in flight) a :class:`~g2nav_safe.social.types.SocialRequest` is built from
   this cycle's perception result: its objects with their boxes, the box history, the robot's
   measured velocity, the goal in the robot frame, the camera model and the camera's label image
   (rendered once per request by :func:`g2nav_safe.sim.camera_image.render_camera`); the RGB
   images (the last ``social.history_images``) only for a backend that reads images (the model
   backends: ``needs_images``); the backend is asked at once and its reply held back
   ``latency_s`` of simulated time;
3. the replies due now are offered to :class:`~g2nav_safe.social.context.SocialState`; the
   verification actions of an applied reply are carried out on perception
   (:func:`~g2nav_safe.social.context.carry_out`; depth: the stack perception's ``reregister``;
   heading: its tracker's ``inflate_velocity``; the ground truth has neither: skipped and counted), each written to the audit sink as its own record of guard
   ``social`` (:func:`verification_record`; not a guard intervention: the episode's
   ``intervention_cycles`` count the guard chain's results only);
4. the applied context is written into the perception result (:meth:`SocialState.apply`):
   scores only, and the traversable mask of the camera's labels
   (:class:`~g2nav_safe.social.traversability.TraversabilityMemory`, updated at the social rate
   from the label image alone); the ground-truth mask is never handed on.

Everything is deterministic per seed: the backend runs synchronously in the cycle its request
is due, and only the simulated clock decides when its reply counts.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections import deque
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from g2nav_safe.config import StackSettings
from g2nav_safe.errors import InputError
from g2nav_safe.geometry import to_robot_frame
from g2nav_safe.perception.ground_truth import GroundTruthPerception
from g2nav_safe.perception.types import PerceptionResult
from g2nav_safe.sim.metrics import WRONG_DEPTH_ERROR_M, SocialCounts
from g2nav_safe.social.context import SocialState, VerificationAction, carry_out
from g2nav_safe.social.types import LEADER_SCORE, SocialBackend, SocialRequest
from g2nav_safe.social.worker import SocialSchedule
from g2nav_safe.types import Pose2D, TrackedObject, TraversableMask

log = logging.getLogger(__name__)

__all__ = ["AUDIT_GUARD", "BOX_FRESH_S", "BOX_HISTORY_S", "MEMORY_MARGIN_M", "RENDER_SCALE", "SimSocialStage",
           "derotate_box", "needs_images", "social_request", "verification_record", "with_owner_boxes"]

#: how long the ring buffer of per-frame boxes reaches back [s] (for a backend that reads no images the
#: boxes are turned into the newest image's orientation from the robot's yaw: :func:`derotate_box`)
BOX_HISTORY_S = 0.5
#: a box is the camera's view of the object now only if its observation is at most this old [s]
#: (a track that coasts keeps the box of its last observation)
BOX_FRESH_S = 0.15
#: the traversable memory remembers this much more than the costmap's side [m]
MEMORY_MARGIN_M = 4.0
#: the camera image is rendered (rays cast) at this fraction of the camera's size, then upsampled
RENDER_SCALE = 0.5
#: the guard name of the social stage's audit records (not a guard: its records are no interventions)
AUDIT_GUARD = "social"
#: the audit record's action per verification kind
_AUDIT_ACTION = {"depth": "REREGISTER", "heading": "WIDEN_VELOCITY"}

Box = tuple[float, float, float, float]


def needs_images(backend: Any) -> bool:
    """Whether ``backend`` reads the RGB images (its ``needs_images``; default: all but the embedded reasoner)."""
    flag = getattr(backend, "needs_images", None)
    if isinstance(flag, bool):
        return flag
    return str(getattr(backend, "name", "")) != "embedded"


def verification_record(time_s: float, cycle: int, action: VerificationAction, outcome: str,
                        done: bool) -> dict[str, Any]:
    """The audit record of one verification action (guard :data:`AUDIT_GUARD`; commands zero: it sets none).

    Args:
        time_s: the cycle's time [s].
        cycle: the control stack's cycle counter.
        action: what the applied reply asked for.
        outcome: what perception did (``"reregistered"``, ``"velocity widened"``, or why not).
        done: whether perception acted on it.
    """
    from guards.audit import pipeline_record

    return pipeline_record(time_s, cycle, AUDIT_GUARD, _AUDIT_ACTION[action.kind], f"{action.kind}_mismatch",
                           None, None, {**action.as_record(), "outcome": outcome, "done": bool(done)})


def with_owner_boxes(perceived: PerceptionResult, truth: Any) -> PerceptionResult:
    """``perceived`` with each object that has no box getting the camera box of its person shape.

    Only for tracks whose ids are the shapes' owners (the ground-truth perception's). A bag
    shares its carrier's owner id, so only ``person`` shapes' boxes count: a carrier gets its
    own box, never its bag's.

    Args:
        perceived: the perception result (objects with a box keep it).
        truth: the frame's ``SimTruth`` (its ``boxes`` and ``shapes``; no boxes: unchanged).
    """
    boxes = getattr(truth, "boxes", ())
    if not boxes or all(o.box_xyxy is not None for o in perceived.objects):
        return perceived
    shapes = truth.shapes
    by_owner = {int(shapes.owner[b.shape_index]): b.box_xyxy for b in boxes
                if shapes.kind[b.shape_index] == "person"}
    objects = tuple(o if o.box_xyxy is not None or int(o.object_id) not in by_owner
                    else dataclasses.replace(o, box_xyxy=tuple(float(v) for v in by_owner[int(o.object_id)]))
                    for o in perceived.objects)
    return dataclasses.replace(perceived, objects=objects)


def social_request(time_s: float, objects: tuple[TrackedObject, ...],
                   box_history: Mapping[int, Sequence[tuple[float, Box]]], *,
                   images: Sequence[tuple[float, np.ndarray]] | None, robot_velocity: np.ndarray,
                   goal: np.ndarray, camera: Any, labels: Any, label_names: tuple[str, ...]) -> SocialRequest:
    """The :class:`~g2nav_safe.social.types.SocialRequest` about ``objects`` at ``time_s``.

    A coasting track's box (its observation older than :data:`BOX_FRESH_S`) is where the camera
    saw it last, not where it is: it is not sent. The box history keeps the objects of the
    request only, and with images only the boxes of the images' times (a model sees those).

    Args:
        time_s: the request's time [s].
        objects: the tracked objects, with their image boxes.
        box_history: per object id, ``(stamp [s], box)`` oldest first.
        images: ``(stamp [s], RGB image)`` oldest first, or ``None``: a backend that reads no
            images (no images sent, every frame's boxes kept).
        robot_velocity: ``(2,)`` the robot's velocity (robot frame) [m/s].
        goal: ``(2,)`` the goal in the robot frame [m].
        camera: the camera model, or ``None``.
        labels: the camera's label image, or ``None``.
        label_names: the name of each label value.
    """
    ids = {int(o.object_id) for o in objects}
    stamps = None if images is None else [t for t, _ in images]
    history: dict[int, tuple[tuple[float, Box], ...]] = {}
    for oid, h in box_history.items():
        kept = tuple(e for e in h if stamps is None or any(abs(e[0] - t) <= BOX_FRESH_S for t in stamps))
        if kept and int(oid) in ids:
            history[int(oid)] = kept
    sent = tuple(o if o.box_xyxy is None or (o.stamp_s is not None and time_s - float(o.stamp_s) <= BOX_FRESH_S)
                 else dataclasses.replace(o, box_xyxy=None) for o in objects)
    return SocialRequest(
        stamp_s=time_s, objects=sent, images=tuple(im for _, im in images or ()),
        image_stamps_s=tuple(float(t) for t, _ in images or ()), box_history=history,
        robot_velocity=np.asarray(robot_velocity, dtype=float), goal=np.asarray(goal, dtype=float),
        camera=camera, labels=labels, label_names=tuple(label_names))


def _angle(a: float) -> float:
    """``a`` [rad] wrapped into ``(-pi, pi]``."""
    return math.atan2(math.sin(a), math.cos(a))


def derotate_box(camera: Any, box: Box, dyaw: float) -> Box:
    """``box`` [px], seen with the robot turned by ``dyaw`` [rad] (its heading then minus now,
    counter-clockwise positive), moved to where the camera turned as now would see it: the box
    centre's ray turned by ``dyaw`` about the robot's z axis and projected again (the camera's offset
    from the turning axis neglected). The box keeps its size; an edge on the image border (within
    1 px) stays there, so a clipped axis stays clipped. Without a camera, for a turn below 1e-9 rad,
    a non-finite box or a centre turned behind the camera: ``box`` unchanged.
    """
    if camera is None or not abs(dyaw) > 1e-9 or not all(math.isfinite(float(v)) for v in box):
        return box
    u0, v0, u1, v1 = (float(v) for v in box)
    uc, vc = 0.5 * (u0 + u1), 0.5 * (v0 + v1)
    c, s = math.cos(dyaw), math.sin(dyaw)
    ray = camera.pixel_rays(np.array([[uc, vc]]))[0]
    turned = np.array([c * ray[0] - s * ray[1], s * ray[0] + c * ray[1], ray[2]])
    uv, depth = camera.project((camera.position_robot + 10.0 * turned)[None, :])
    if not depth[0] > 0.0 or not np.isfinite(uv).all():
        return box
    du, dv = float(uv[0, 0]) - uc, float(uv[0, 1]) - vc
    out = [u0 + du, v0 + dv, u1 + du, v1 + dv]
    w, h = float(camera.width_px), float(camera.height_px)
    for k, (edge, border) in enumerate(((u0, 0.0), (v0, 0.0), (u1, w), (v1, h))):
        if abs(edge - border) <= 1.0:
            out[k] = border
    return (out[0], out[1], out[2], out[3])


def _same_box(a: Box | None, b: Box | None) -> bool:
    return a is not None and b is not None and all(abs(float(x) - float(y)) < 1e-6 for x, y in zip(a, b))


class SimSocialStage:
    """The social stage of one simulated episode (see the module docstring).

    Args:
        backend: the social backend (from :func:`~g2nav_safe.social.registry.make_backend`).
        settings: the stack settings (``social`` and ``costmap`` are read).
        rate_hz: requests per second of simulated time [Hz].
        latency_s: the modelled reply time [s].
        camera_spec: the simulated camera (:class:`~g2nav_safe.sim.camera.CameraSpec`), or ``None``:
            no boxes, no label image, no traversable mask from the labels.
        audit: the run's audit sink (``write(record)``), or ``None``.

    Attributes:
        counts: what the stage did (the episode's :class:`~g2nav_safe.sim.metrics.SocialCounts`).
        state: the applied context.
        schedule: when requests go out and replies arrive.
        last_result: the perception result of the last :meth:`step`, scores applied.
    """

    def __init__(self, backend: SocialBackend, settings: StackSettings, *, rate_hz: float, latency_s: float,
                 camera_spec: Any = None, audit: Any = None) -> None:
        self.backend = backend
        self.settings = settings
        self.schedule = SocialSchedule(rate_hz, latency_s)
        self.state = SocialState(settings)
        self.counts = SocialCounts(leader=[])
        self.camera_spec = camera_spec
        self.camera = camera_spec.model() if camera_spec is not None else None
        self.audit = audit
        self.images_needed = needs_images(backend) and settings.social.history_images > 0
        self._boxes: dict[int, deque[tuple[float, Box]]] = {}
        self._yaws: deque[tuple[float, float]] = deque()  # (time [s], the robot's heading [rad])
        self._images: deque[tuple[float, np.ndarray]] = deque(maxlen=max(1, settings.social.history_images))
        self._misregistered: set[int] = set()
        self._positives: dict[float, frozenset[int]] = {}
        self._memory = self._make_memory()
        self._audit_failed = False
        self.last_result: PerceptionResult | None = None

    # ------------------------------------------------------------------ the cycle

    def step(self, time_s: float, frame: Any, perceived: PerceptionResult, perception: Any,
             ran: list[tuple[Any, tuple[Any, ...]]], goal_odom: np.ndarray, cycle: int) -> PerceptionResult:
        """This cycle's perception result with the applied social context (see the module docstring).

        Args:
            time_s: the cycle's time [s].
            frame: the cycle's :class:`~g2nav_safe.perception.SensorFrame` (its ``truth`` a ``SimTruth``).
            perceived: the perception result handed to the stack this cycle.
            perception: the run's perception (for the verification actions).
            ran: each ``(frame, observations)`` perception ran on this cycle (the truth of wrong depths).
            goal_odom: ``(2,)`` the goal in the odom frame [m].
            cycle: the control stack's cycle counter (for the audit records).
        """
        truth = frame.truth
        if perceived.valid:
            if isinstance(perception, GroundTruthPerception):  # its ids are the shapes' owners
                perceived = with_owner_boxes(perceived, truth)
            self._remember_boxes(time_s, perceived.objects)
            self._remember_yaw(time_s, float(frame.pose.theta))
            self._note_registration_errors(perceived.objects, ran)
            if self.schedule.due(time_s):
                self.schedule.submit(time_s, self._request(time_s, frame, perceived, goal_odom), self.backend)
        for reply in self.schedule.arrived(time_s):
            self._offer(reply, time_s)
        result = self.state.apply(dataclasses.replace(perceived, traversable=None) if perceived.valid else perceived,
                                  time_s, traversable=self._current_mask(frame.pose))
        for action in self.state.verification_actions():
            self._verify(time_s, cycle, action, perception)
        leader = result.valid and any(o.score is not None and o.score <= LEADER_SCORE for o in result.objects)
        self.counts.leader.append(bool(leader))  # type: ignore[union-attr]
        self.last_result = result
        return result

    # ------------------------------------------------------------------ request

    def _remember_boxes(self, time_s: float, objects: tuple[TrackedObject, ...]) -> None:
        """Each object's box, stamped with its observation's time, into its history (the last
        :data:`BOX_HISTORY_S`); a box repeated by a coasting track (same stamp) is kept once."""
        present = set()
        for o in objects:
            oid = int(o.object_id)
            present.add(oid)
            stamp = time_s if o.stamp_s is None else float(o.stamp_s)
            if o.box_xyxy is None or time_s - stamp > BOX_FRESH_S:
                continue
            h = self._boxes.setdefault(oid, deque())
            if not h or stamp > h[-1][0] + 1e-9:
                h.append((stamp, tuple(float(v) for v in o.box_xyxy)))  # type: ignore[arg-type]
        for oid in list(self._boxes):
            h = self._boxes[oid]
            while h and h[0][0] < time_s - BOX_HISTORY_S - 1e-9:
                h.popleft()
            if not h or oid not in present:
                del self._boxes[oid]

    def _remember_yaw(self, time_s: float, yaw: float) -> None:
        """The robot's heading [rad] at ``time_s`` [s], kept as long as the box history."""
        self._yaws.append((time_s, yaw))
        while len(self._yaws) > 1 and self._yaws[1][0] < time_s - BOX_HISTORY_S - BOX_FRESH_S - 1e-9:
            self._yaws.popleft()

    def _yaw_at(self, stamp: float, default: float) -> float:
        """The remembered heading [rad] of the cycle nearest ``stamp`` [s] (``default`` without one)."""
        if not self._yaws:
            return default
        return min(self._yaws, key=lambda e: abs(e[0] - stamp))[1]

    def _derotated_boxes(self, yaw_now: float) -> dict[int, tuple[tuple[float, Box], ...]]:
        """The box history with every box moved to where the camera would see it turned as now
        (:func:`derotate_box`): for a backend that reads no images (the embedded reasoner, whose
        heading check compares the box motion with the tracks' translation, the robot's turn taken
        out here where it is known)."""
        return {oid: tuple((t, derotate_box(self.camera, box, _angle(self._yaw_at(t, yaw_now) - yaw_now)))
                           for t, box in h) for oid, h in self._boxes.items()}

    def _note_registration_errors(self, objects: tuple[TrackedObject, ...],
                                  ran: list[tuple[Any, tuple[Any, ...]]]) -> None:
        """Which objects' observations of this cycle were registration errors (the truth, for the recall)."""
        if not ran:
            return
        bad: set[int] = set()
        for old, observations in ran:
            t = old.truth
            c, s = math.cos(t.pose.theta), math.sin(t.pose.theta)
            rot = np.array([[c, s], [-s, c]])
            for obs in observations:
                i = int(getattr(obs, "detection_index", -1))
                if not 0 <= i < len(t.boxes) or not t.boxes[i].wrong_depth:
                    continue
                true_xy = rot @ (t.shapes.xy[t.boxes[i].shape_index] - t.pose.xy)
                if float(np.hypot(*(np.asarray(obs.position) - true_xy))) <= WRONG_DEPTH_ERROR_M:
                    continue
                bad.update(int(o.object_id) for o in objects if _same_box(o.box_xyxy, obs.box_xyxy))
        self._misregistered = bad

    def _request(self, time_s: float, frame: Any, perceived: PerceptionResult, goal_odom: np.ndarray
                 ) -> SocialRequest:
        labels, names = self._render(time_s, frame)
        ids = {int(o.object_id) for o in perceived.objects}
        self._positives[time_s] = frozenset(self._misregistered & ids)
        m = frame.measured
        goal = to_robot_frame(frame.pose, np.asarray(goal_odom, dtype=float).reshape(2))
        boxes = self._boxes if self.images_needed else self._derotated_boxes(float(frame.pose.theta))
        return social_request(time_s, perceived.objects, boxes,
                              images=tuple(self._images) if self.images_needed else None,
                              robot_velocity=np.array([float(m.v), float(m.vy)]), goal=goal, camera=self.camera,
                              labels=labels, label_names=names)

    def _render(self, time_s: float, frame: Any) -> tuple[Any, tuple[str, ...]]:
        """The camera's label image (and, for a model backend, its RGB image into the history); the
        traversable memory is updated from the labels here, at the social rate."""
        if self.camera_spec is None:
            return None, ()
        from g2nav_safe.sim.camera_image import render_camera

        truth = frame.truth
        view = render_camera(truth.world, truth.pose, truth.shapes, self.camera_spec, scale=RENDER_SCALE,
                             stamp_s=time_s)
        if self.images_needed:
            self._images.append((time_s, view.rgb))
        self._update_mask(view.labels, tuple(view.names), frame.pose, time_s)
        return view.labels, tuple(view.names)

    # ------------------------------------------------------------------ traversability

    def _make_memory(self) -> Any:
        if self.camera_spec is None:
            return None
        from g2nav_safe.social.traversability import TraversabilityMemory

        cm = self.settings.costmap
        return TraversabilityMemory(resolution_m=cm.resolution_m, window_m=cm.size_m + MEMORY_MARGIN_M)

    def _update_mask(self, labels: Any, names: tuple[str, ...], pose: Pose2D, time_s: float) -> None:
        if self._memory is not None and labels is not None:
            self._memory.update(pose, labels, names, self.camera, time_s)

    def _current_mask(self, pose: Pose2D) -> TraversableMask | None:
        """The remembered labels as the mask at ``pose`` (the applied reply's labels, else the settings')."""
        if self._memory is None:
            return None
        cm, so = self.settings.costmap, self.settings.social
        reply = self.state.applied
        trav = reply.traversable_labels if reply is not None and reply.traversable_labels else so.traversable_labels
        non = (reply.non_traversable_labels if reply is not None and reply.non_traversable_labels
               else so.non_traversable_labels)
        non = tuple(dict.fromkeys(non))
        trav = tuple(x for x in trav if x not in non)  # a label in both lists is kept off
        try:
            return self._memory.mask(pose, cm.size_m, cm.resolution_m, trav, non)
        except InputError:  # a reply's labels the memory refuses: the settings' lists
            return self._memory.mask(pose, cm.size_m, cm.resolution_m, so.traversable_labels,
                                     so.non_traversable_labels)

    # ------------------------------------------------------------------ replies and verification

    def _offer(self, reply: Any, time_s: float) -> None:
        c = self.counts
        c.replies += 1
        if not reply.ok:
            c.failed += 1
        applied, _ = self.state.offer(reply, time_s)
        stamp = reply.request_stamp_s
        positives = self._positives.get(stamp, frozenset()) if isinstance(stamp, float) else frozenset()
        if isinstance(stamp, (int, float)) and not isinstance(stamp, bool):  # a bad stamp is the state's refusal
            for old in [k for k in self._positives if k <= stamp]:
                del self._positives[old]
        if not applied:
            return
        c.applied += 1
        flags = {int(k) for k, a in reply.assessments.items() if not a.depth_ok}
        c.depth_flags += len(flags)
        c.depth_positives += len(positives)
        c.depth_true_flags += len(flags & positives)
        c.heading_flags += sum(1 for a in reply.assessments.values() if not a.heading_ok)

    def _verify(self, time_s: float, cycle: int, action: VerificationAction, perception: Any) -> None:
        done, outcome = carry_out(action, perception)
        if action.kind == "depth":
            if done:
                self.counts.reregistrations += 1
            else:
                self.counts.reregistrations_skipped += 1
        self._write(verification_record(time_s, cycle, action, outcome, done))

    def _write(self, record: dict[str, Any]) -> None:
        if self.audit is None:
            return
        try:
            self.audit.write(record)
        except Exception as exc:  # noqa: BLE001 - the stack stops on its own write failure; log this one once
            if not self._audit_failed:
                log.warning("social audit record not written: %s: %s", type(exc).__name__, exc)
                self._audit_failed = True
