"""The perception stage ``stack``: detection, depth registration, tracking and the registered mask.

:class:`StackPerception` composes the parts of :mod:`g2nav_safe.perception` into one
:class:`~g2nav_safe.perception.base.Perception` (the paper's perception module, section 3.1):

1. **detect**: the detector's 2D boxes (:func:`~g2nav_safe.perception.detectors.detect_frame`;
   the ``sim`` detector returns the simulated camera's boxes), checked and clipped to the
   image (:func:`~g2nav_safe.perception.detectors.check_detections`);
2. **register**: the cloud is projected once
   (:meth:`~g2nav_safe.perception.registration.Registrar.project`) and every box is placed
   on its LiDAR cluster (``source="cluster"``), or by the pinhole range from the box height
   when its crop holds too few points (``source="pinhole"``: no points);
3. **lidar** (``perception.lidar_fill``, or the ``lidar`` detector): clusters of the
   :class:`~g2nav_safe.perception.detectors.lidar.LidarDetector` that no camera observation
   explains are observations too (``source="lidar"``). A cluster is explained by a camera
   observation when they share a point, or when their centres are closer than
   ``max(r_camera + r_cluster, 0.5 m)``. A cluster that shares points with a camera
   observation and has its label adds its points to it (the box's crop is shrunk by
   ``registration.box_shrink``, so the crop's cluster misses the object's rim, head and
   feet; the LiDAR cluster holds them), and when it is the only such cluster its centre (the
   crop's median lies on the object's near surface; the LiDAR detector places a round
   object's centre behind it). The front camera sees 90 degrees, the LiDAR 360:
   people beside and behind the robot are tracked from the LiDAR alone. Inside the
   camera's view (the cluster projects into the image) an unexplained cluster is an
   observation only when the LiDAR detector calls it a ``register_labels`` class (a person
   the camera missed, or whose box a wrong depth sent to the background): there the camera
   says what the objects are, and wall fragments the LiDAR detector takes for poles or cars
   would be tracks with noisy velocities (their points stay obstacles for the guards). A
   pinhole observation (no points, a coarse range) explains a cluster only by that centre rule;
   otherwise both are observed (the tracker may then hold two tracks for one object: the
   pinhole's registers no point, so this costs no safety);
4. **track**: :meth:`~g2nav_safe.perception.tracking.Tracker.update` in the odom frame; then the
   LiDAR detector's occluded slivers (a walker partly hidden behind a nearer one,
   :class:`~g2nav_safe.perception.detectors.lidar.OccludedSliver`), which are not observations (their
   pole observations are left out: a sliver may be a real pole), correct the confirmed people the frame
   missed (:meth:`StackPerception._surface_updates`) and vouch for the clearance about their centroid
   (``PersonFootprint.on_surface``); their points are never registered;
5. **mask**: the registered mask of the cloud (what the reflex zone ignores because the
   costmap's object layer carries it).

The registered mask, safety first: a point is registered as a point of an observation
assigned THIS frame to a CONFIRMED track (or by the footprint rules below, nothing else)
when all of these hold:

* the observation's label is in ``perception.register_labels`` (default person, cyclist),
  and so is the track's (the tracker's label: its most confident camera observation's), or
  at least ``tracking.confirm_hits`` of the track's observations were of such a class and
  no camera observation of it said otherwise (a person's LiDAR cluster is sometimes classed
  a pole, and the tracker keeps the most confident class it has seen);
* it is not a pinhole observation (that has no points);
* a camera observation, while the LiDAR detector runs, shares points with a LiDAR cluster of
  a ``register_labels`` class: the two sensors agree it is a person (a box that a wrong depth
  attached to the wall behind the person registers wall points, and the LiDAR detector calls
  a wall structure, so they stay obstacles). Without a LiDAR detector (``lidar_fill`` off
  and a camera detector) this is not checked: a wrong-depth box's cluster is then
  registered until the upstream verification calls :meth:`StackPerception.reregister`;
* a LiDAR-only observation is outside the camera's view (no image box), or the camera has
  seen its track as a ``register_labels`` class (a person occluded for the camera now): a
  pillar the LiDAR detector takes for a person stays an obstacle in the view. With the
  ``lidar`` detector (no camera detector) the LiDAR's classes are the only ones.

Never from a tentative track, never for another label: a bag, a pole, a car, a wall stay
obstacles the reflex zone sees. A registered observation's mask also holds its feet: the
points within ``radius + CARRY_MARGIN_M`` of its centre below
``registration.ground_clearance_m`` (no cluster holds them) and above
``memory.ground_tolerance_m`` (the ground stays ground); else the obstacle memory keeps a
walker's trail of feet as static obstacles. A track registered in an earlier frame that gets
no observation in this one (a person beside the robot merged with a door jamb into one
structure-sized cluster, a person leaving the camera's view) keeps, as in
:meth:`StackPerception.carry`, the points within its predicted footprint registered for
``CARRY_MAX_AGE_S`` after its last update; else the memory would keep that person's points
as a static obstacle where they stood.

The scene (``objects``) is the tracker's confirmed tracks, robot frame, with the default
:class:`~g2nav_safe.perception.detectors.VocabularyTagger`'s tags merged with the
detections'; of two tracks of one label whose centres are closer than the larger radius
(one object the tracker holds twice) only the one with more hits is reported.

A frame perception cannot use (an empty cloud or one without a finite point, an image a
detector cannot read, a detector that raises, a box wholly outside the image) gives
:meth:`PerceptionResult.invalid <g2nav_safe.perception.types.PerceptionResult.invalid>`
naming the field and what was wrong, with the frame's cloud and no point registered: the
input check then STOPs with ``perception_failed``. The tracker is not touched on such a
frame (no update, no miss; the next valid frame predicts over the gap). Non-finite rows of
an otherwise usable cloud are left out of perception; the cloud goes to the guards as it
came (their input check decides about those rows) with the mask index-aligned to it.
"""

from __future__ import annotations

import copy
import dataclasses
import logging
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from g2nav_safe.config import StackSettings
from g2nav_safe.errors import ConfigError, InputError
from g2nav_safe.geometry import to_robot_frame
from g2nav_safe.memory.blind_zone import PERSON_LABELS
from g2nav_safe.perception.base import SensorFrame
from g2nav_safe.perception.camera_model import CameraModel
from g2nav_safe.perception.detectors import VocabularyTagger, check_detections, detect_frame, make_detector
from g2nav_safe.perception.detectors.lidar import LidarDetector, OccludedSliver
from g2nav_safe.perception.registration import Registrar
from g2nav_safe.perception.tracking import Tracker
from g2nav_safe.perception.types import (
    Detection,
    Observation,
    PerceptionResult,
    PersonFootprint,
    RegisteredCloud,
)
from g2nav_safe.types import Pose2D, TrackedObject

logger = logging.getLogger(__name__)

__all__ = ["CARRY_MARGIN_M", "CARRY_MAX_AGE_S", "EXPLAIN_MIN_DISTANCE_M", "StackPerception"]

#: a LiDAR cluster whose centre is closer than ``max(radius sum, this)`` to a camera observation is that object [m]
EXPLAIN_MIN_DISTANCE_M = 0.5
#: :meth:`StackPerception.carry` marks points within a track's radius plus this of its predicted centre [m]
CARRY_MARGIN_M = 0.15
#: :meth:`StackPerception.carry` marks only around tracks updated at most this long ago [s]
CARRY_MAX_AGE_S = 0.5

#: an occluded sliver corrects a missed confirmed person whose predicted centre is this close to it [m]
SLIVER_GATE_M = 0.6
#: the centre of a person is taken this far across the ray from the sliver of their limb [m] (the
#: simulator's 0.25 m people; an adult's half shoulder width)
SLIVER_BODY_RADIUS_M = 0.25
#: the standard deviation of that centre [m] (an adult's body radius varies by about this)
SLIVER_STD_M = 0.15

_TIMING_KEYS = ("detect", "register", "lidar", "track", "mask", "total")


@dataclass
class _History:
    """What the observations of one track said about it (for the registered-mask rule)."""

    person_votes: int = 0        # observations of a register_labels class
    camera_person: bool = False  # a camera observation of a register_labels class
    camera_other: bool = False   # a camera observation of another class

    def add(self, obs: Observation, register_labels: frozenset[str]) -> None:
        person = obs.label in register_labels
        self.person_votes += int(person)
        if obs.source in ("cluster", "pinhole"):
            self.camera_person |= person
            self.camera_other |= not person


@dataclass
class _LastFrame:
    """What :meth:`StackPerception.reregister` needs from the last perceived frame."""

    pose: Pose2D
    stamp_s: float
    projected: Any = None                               # the Registrar's ProjectedCloud of the finite points
    finite_index: NDArray[np.intp] | None = None        # finite row -> row of the frame's cloud (None: all finite)
    detections: tuple[Detection, ...] = ()
    observations: tuple[Observation, ...] = ()
    assigned: dict[int, int] = field(default_factory=dict)   # track id -> index into observations


class StackPerception:
    """Perception from the robot's own sensors: detector boxes registered in the LiDAR cloud, tracked.

    See the module docstring for the stages and the registered-mask rule.

    Args:
        settings: the stack's settings (``settings.perception``; default: the defaults).
        detector: a detector name (built with :func:`~g2nav_safe.perception.detectors.make_detector`),
            a detector object (used as is), or ``None`` for ``settings.perception.detector``.
        camera: the camera model, or ``None`` for ``CameraModel.from_settings(settings.perception.camera)``
            when ``settings.perception.camera.enabled`` (no camera otherwise).
        rng: accepted and ignored (the runner offers it to every perception; this one draws no
            random numbers).
        **options: anything else is refused.

    Raises:
        InputError: an unknown option, or a detector object without ``name`` and ``detect``.
        ConfigError: an unknown detector name (the available ones are listed), or a detector that
            gives image boxes with no camera model to register them.
    """

    name = "stack"

    def __init__(self, settings: StackSettings | None = None, *, detector: Any = None,
                 camera: CameraModel | None = None, rng: Any = None, **options: Any) -> None:
        del rng  # documented: ignored
        if options:
            raise InputError(f"options.{min(options)}", "no option other than detector, camera and rng "
                             "(the stack perception takes its settings from settings.perception)",
                             f"got {', '.join(sorted(options))}")
        settings = settings if settings is not None else StackSettings()
        if not isinstance(settings, StackSettings):
            raise InputError("settings", "a StackSettings", f"got {type(settings).__name__}")
        self.settings = settings
        ps = settings.perception
        if camera is None and ps.camera.enabled:
            camera = CameraModel.from_settings(ps.camera)
        if camera is not None and not isinstance(camera, CameraModel):
            raise InputError("camera", "a CameraModel or None", f"got {type(camera).__name__}")
        self.camera = camera
        if detector is None or isinstance(detector, str):
            detector = make_detector(ps.detector if detector is None else detector, settings, camera=camera,
                                     field="perception.detector")
        elif not (isinstance(getattr(detector, "name", None), str) and callable(getattr(detector, "detect", None))):
            raise InputError("detector", "a detector name or an object with name and detect(image, stamp_s)",
                             f"got {type(detector).__name__}")
        self.detector = detector
        self._points_detector = bool(getattr(detector, "uses_points", False)) and callable(
            getattr(detector, "detect_points", None))
        if camera is None and not self._points_detector:
            raise ConfigError("perception.camera.enabled", False, f"true: detector {detector.name!r} gives image "
                              "boxes, which need a camera model to be registered in the cloud")
        self.registrar = Registrar(camera, ps.registration) if camera is not None else None
        if self._points_detector:
            self.lidar: Any = detector
        elif ps.lidar_fill:
            self.lidar = LidarDetector(settings, camera=camera)
        else:
            self.lidar = None
        self.tracker = Tracker(ps.tracking)
        self.tagger = VocabularyTagger(ps.vocabulary)
        self.register_labels = frozenset(ps.register_labels)
        self.max_track_age_s = float(ps.max_track_age_s)
        self.timings_ms: dict[str, float] = dict.fromkeys(_TIMING_KEYS, 0.0)
        self._last: _LastFrame | None = None
        self._registered_ids: frozenset[int] = frozenset()
        self._tags: dict[int, tuple[str, ...]] = {}
        self._history: dict[int, _History] = {}
        self._failing: str | None = None
        self._last_stamp_s: float | None = None

    # ------------------------------------------------------------------ state

    def reset(self) -> None:
        """Forget every track and the last frame (the state right after construction)."""
        self.tracker.reset()
        reset = getattr(self.detector, "reset", None)
        if callable(reset):
            reset()
        self._last = None
        self._registered_ids = frozenset()
        self._tags = {}
        self._history = {}
        self._failing = None
        self._last_stamp_s = None
        self.timings_ms = dict.fromkeys(_TIMING_KEYS, 0.0)

    @property
    def last_observations(self) -> tuple[Observation, ...]:
        """The last perceived frame's observations (``point_indices`` into its cloud, ``detection_index``
        into its detections); ``()`` after an invalid frame."""
        return self._last.observations if self._last is not None else ()

    @property
    def last_assignments(self) -> dict[int, Observation]:
        """Which observation each track was given in the last perceived frame: track id -> observation
        (tracks missed in that frame are absent); ``{}`` after an invalid frame."""
        if self._last is None:
            return {}
        return {tid: self._last.observations[j] for tid, j in self._last.assigned.items()}

    @property
    def last_detections(self) -> tuple[Detection, ...]:
        """The last perceived frame's checked (clipped) detections; ``()`` after an invalid frame."""
        return self._last.detections if self._last is not None else ()

    # ------------------------------------------------------------------ perceive

    def perceive(self, frame: SensorFrame) -> PerceptionResult:
        """Detect, register, track and mask one frame.

        Args:
            frame: the sensor frame (points in the robot frame at ``frame.pose``).

        Returns:
            The result: the frame's cloud with its registered mask, the confirmed tracks
            (robot frame at ``frame.time_s``), ``traversable=None``; or an invalid result
            naming the field and what was wrong (see the module docstring). Never raises
            for the frame's content.

        Raises:
            InputError: ``frame`` is not a :class:`SensorFrame` (a programming error).
        """
        if not isinstance(frame, SensorFrame):
            raise InputError("frame", "a perception SensorFrame", f"got {type(frame).__name__}")
        t_start = time.perf_counter()
        timings = dict.fromkeys(_TIMING_KEYS, 0.0)
        self.timings_ms = timings
        pts = frame.points_xyz
        blank = RegisteredCloud(pts, np.zeros(len(pts), dtype=bool), frame.points_stamp_s)
        stage = "frame.points_xyz"
        try:
            late = self._out_of_order(frame)
            if late is not None:
                return self._invalid(frame, late, blank)
            usable = self._usable_points(pts)
            if isinstance(usable, str):
                return self._invalid(frame, usable, blank)
            work, finite_index = usable
            stage = "detect"
            t0 = time.perf_counter()
            dets = self._detect(frame)
            if isinstance(dets, str):
                return self._invalid(frame, dets, blank)
            t1 = time.perf_counter()
            stage = "register"
            projected, camera_obs = self._register(work, dets, finite_index)
            t2 = time.perf_counter()
            stage = "lidar"
            camera_obs, lidar_obs, vouched, slivers = self._lidar(work, frame.time_s, finite_index, camera_obs)
            observations = tuple(self._tagged(o, dets) for o in camera_obs + lidar_obs)
            t3 = time.perf_counter()
            stage = "track"
            tracks = self.tracker.update(observations, frame.pose, frame.time_s)
            assigned = _assignments(tracks, observations, frame.time_s)
            if slivers:
                self._surface_updates(slivers, tracks, set(assigned), frame.pose, frame.time_s)
            t4 = time.perf_counter()
            stage = "mask"
            for tr in tracks:
                j = assigned.get(tr.track_id)
                if j is not None:
                    self._tags[tr.track_id] = _merge(self._tags.get(tr.track_id, ()), observations[j].tags)
                    self._history.setdefault(tr.track_id, _History()).add(observations[j], self.register_labels)
            live = {tr.track_id for tr in tracks}
            self._tags = {k: v for k, v in self._tags.items() if k in live}
            self._history = {k: v for k, v in self._history.items() if k in live}
            objects = self._objects(frame.pose, frame.time_s)
            footprints = self._people(frame.pose, frame.time_s) + _sliver_footprints(slivers)
            registered, reg_ids = self._mask(pts, tracks, observations, assigned, vouched)
            missed = self._registered_ids - set(assigned)    # registered before, no observation now
            if missed:
                coast, coasted = self._footprints(pts, objects, frame.time_s, missed)
                registered |= coast
                reg_ids |= coasted
            for v in slivers:   # a sliver may be a pole beside a person's shadow: its points stay obstacles
                registered[v.point_indices] = False
            t5 = time.perf_counter()
        except Exception as exc:  # fail closed: a stage that raises makes the frame invalid, never the loop crash
            logger.warning("perception stage %s raised on the frame at %.3f s", stage, frame.time_s, exc_info=True)
            return self._invalid(frame, f"perception.{stage}: {type(exc).__name__}: {exc}", blank)
        self._registered_ids = frozenset(reg_ids)
        self._last_stamp_s = float(frame.time_s)
        self._last = _LastFrame(frame.pose, frame.time_s, projected, finite_index, dets, observations, assigned)
        if self._failing is not None:
            logger.info("perception valid again at %.3f s (was: %s)", frame.time_s, self._failing)
            self._failing = None
        timings.update(detect=(t1 - t0) * 1e3, register=(t2 - t1) * 1e3, lidar=(t3 - t2) * 1e3,
                       track=(t4 - t3) * 1e3, mask=(t5 - t4) * 1e3, total=(time.perf_counter() - t_start) * 1e3)
        cloud = RegisteredCloud(pts, registered, frame.points_stamp_s)
        return PerceptionResult(frame.time_s, cloud, objects, None, footprints=footprints)

    def _invalid(self, frame: SensorFrame, error: str, blank: RegisteredCloud) -> PerceptionResult:
        self._last = None
        self._registered_ids = frozenset()
        if self._failing is None:
            logger.warning("perception invalid at %.3f s: %s", frame.time_s, error)
        self._failing = error
        return PerceptionResult.invalid(frame.time_s, error, cloud=blank)

    def _out_of_order(self, frame: SensorFrame) -> str | None:
        """Why ``frame`` cannot follow the last perceived frame (it is older), ``None`` if it can."""
        last = self._last_stamp_s
        if last is not None and frame.time_s < last:
            return (f"frame.time_s: expected a time >= the last perceived frame's ({last!r} s) "
                    f"(got {frame.time_s!r}; call reset() to start over)")
        return None

    @staticmethod
    def _usable_points(pts: NDArray[np.float64]) -> str | tuple[NDArray[np.float64], NDArray[np.intp] | None]:
        """The finite rows and their indices in the cloud (``None``: all), or why there are none."""
        n = len(pts)
        if n == 0:
            return "frame.points_xyz: expected a cloud with finite points (got an empty cloud: no LiDAR return)"
        if np.isfinite(pts).all():   # the usual cloud: no per-row test (all(axis=1) costs 25 times as much)
            return pts, None
        finite = np.isfinite(pts).all(axis=1)
        if not finite.any():
            return f"frame.points_xyz: expected a cloud with finite points (all {n} points are non-finite)"
        return pts[finite], np.flatnonzero(finite).astype(np.intp)

    def _detect(self, frame: SensorFrame) -> tuple[Detection, ...] | str:
        """The frame's checked detections, or the error text of a detector or an input that failed."""
        if self._points_detector:
            return ()
        image = frame.image
        if self.camera is not None and getattr(self.detector, "needs_image", False) and image is not None:
            shape = np.shape(image)
            size = (self.camera.height_px, self.camera.width_px)
            if tuple(shape[:2]) != size:   # boxes in another image's pixels cannot be registered
                return (f"frame.image: expected a {size[0]} x {size[1]} px image (the camera model's size) "
                        f"(got shape {tuple(shape)})")
        try:
            dets = tuple(detect_frame(self.detector, frame))
            if self.camera is not None:
                dets = tuple(check_detections(dets, self.camera.width_px, self.camera.height_px))
        except InputError as exc:
            return str(exc)
        except Exception as exc:  # noqa: BLE001 - a detector is third-party code: its failure is the frame's
            return f"perception.detector: detector {self.detector.name!r} raised {type(exc).__name__}: {exc}"
        return dets

    def _register(self, work: NDArray[np.float64], dets: tuple[Detection, ...],
                  finite_index: NDArray[np.intp] | None) -> tuple[Any, list[Observation]]:
        if self.registrar is None:
            return None, []
        projected = self.registrar.project(work)
        if not dets:
            return projected, []
        regs = self.registrar.register(work, dets, projected)
        out = []
        for i, reg in enumerate(regs):
            if reg.observation is not None:
                obs = reg.observation
                if obs.detection_index != i:
                    obs = _evolve(obs, detection_index=i)
                out.append(_in_cloud(obs, finite_index))
        return projected, out

    def _lidar(self, work: NDArray[np.float64], stamp_s: float, finite_index: NDArray[np.intp] | None,
               camera_obs: list[Observation]
               ) -> tuple[list[Observation], list[Observation], frozenset[int], tuple[OccludedSliver, ...]]:
        """The camera observations (each grown by the same-label clusters it explains), the LiDAR
        clusters no camera observation explains (all of them for the ``lidar`` detector), the
        camera observations a ``register_labels`` cluster shares points with (all without a LiDAR
        detector), and the LiDAR detector's occluded slivers (``point_indices`` into the frame's cloud;
        ``()`` from a detector other than :class:`LidarDetector`)."""
        if self.lidar is None:
            return camera_obs, [], frozenset(range(len(camera_obs))), ()
        # the image box (a projection per cluster) is needed only for the clusters no camera observation explains
        lazy_boxes = isinstance(self.lidar, LidarDetector)
        slivers: tuple[OccludedSliver, ...] = ()
        if lazy_boxes:
            clusters, slivers = self.lidar.detect_with_slivers(work, stamp_s, boxes=False)
            if slivers:   # a sliver is no observation: it corrects a hidden person's track (_surface_updates)
                keys = {(len(v.point_indices), int(v.point_indices[0]), int(v.point_indices[-1])) for v in slivers}
                clusters = tuple(c for c in clusters if not len(c.point_indices) or (
                    len(c.point_indices), int(c.point_indices[0]), int(c.point_indices[-1])) not in keys)
            if finite_index is not None:
                slivers = tuple(dataclasses.replace(v, point_indices=finite_index[v.point_indices]) for v in slivers)
        else:
            clusters = self.lidar.detect_points(work, stamp_s)
        if not clusters:
            return camera_obs, [], frozenset(), slivers
        owner = np.full(len(work), -1, dtype=np.intp)   # finite row -> camera observation holding it
        for k, o in enumerate(camera_obs):
            owner[_to_work(o.point_indices, finite_index)] = k
        cam_xy = np.array([o.position for o in camera_obs]).reshape(-1, 2)
        cam_r = np.array([o.radius_m for o in camera_obs])
        grown: dict[int, list[Observation]] = {}
        vouched: set[int] = set()
        out = []
        for c in clusters:
            held = owner[c.point_indices]
            held = held[held >= 0]
            holders = np.flatnonzero(np.bincount(held)) if len(held) else held   # the distinct ones, ascending
            if len(holders):
                # the box's crop is shrunk: the cluster holds the rest of the object; take its points
                # only when it agrees on the label (a cluster classed otherwise may be more than the object)
                for k in holders.tolist():
                    if c.label in self.register_labels:
                        vouched.add(k)
                    if c.label == camera_obs[k].label:
                        grown.setdefault(k, []).append(c)
                continue
            if len(cam_xy):
                d = np.hypot(*(cam_xy - c.position).T)
                if (d < np.maximum(cam_r + c.radius_m, EXPLAIN_MIN_DISTANCE_M)).any():
                    continue
            box = self.lidar.image_box(work[c.point_indices]) if lazy_boxes else c.box_xyxy
            if box is not None and not self._points_detector and c.label not in self.register_labels:
                continue   # in the camera's view the camera says what objects are (its points stay obstacles)
            out.append(_in_cloud(_evolve(c, source="lidar", detection_index=-1, box_xyxy=box), finite_index))
        if grown:
            camera_obs = list(camera_obs)
            member = np.zeros(len(work), dtype=bool)   # the union of the index sets, sorted (np.union1d sorts)
            for k, parts in grown.items():
                o = camera_obs[k]
                member[:] = False
                member[_to_work(o.point_indices, finite_index)] = True
                for c in parts:
                    member[c.point_indices] = True
                idx = np.flatnonzero(member)
                change: dict[str, Any] = {"point_indices": idx}
                if len(parts) == 1:   # one cluster: the LiDAR detector's centre (behind the near side) is better
                    change.update(position=parts[0].position, radius_m=max(o.radius_m, parts[0].radius_m))
                camera_obs[k] = _in_cloud(_evolve(o, **change), finite_index)
        return camera_obs, out, frozenset(vouched), slivers

    def _surface_updates(self, slivers: tuple[OccludedSliver, ...], tracks: Any, assigned: set[int],
                         pose: Pose2D, stamp_s: float) -> None:
        """Correct the confirmed people the frame missed with the occluded slivers on their surface.

        Each sliver goes to the nearest confirmed ``person`` track that got no observation this frame
        and whose predicted centre is within :data:`SLIVER_GATE_M` of the sliver's centroid, each track
        to one sliver at most (nearest pairs first):
        :meth:`~g2nav_safe.perception.tracking.Tracker.update_surface` with the centre
        :data:`SLIVER_BODY_RADIUS_M` across the ray from the sliver toward the shadow (the sliver is the
        hidden person's limb) and :data:`SLIVER_STD_M`. Only the filter moves (no label, no points, no
        registration); the person then vouches with the filter's own uncertainty.
        """
        cand = [t for t in tracks if t.confirmed and t.label in PERSON_LABELS and t.track_id not in assigned]
        if not cand:
            return
        tp = to_robot_frame(pose, np.array([t.position for t in cand]).reshape(-1, 2))
        sp = np.array([v.position for v in slivers]).reshape(-1, 2)
        d = np.hypot(tp[:, None, 0] - sp[None, :, 0], tp[:, None, 1] - sp[None, :, 1])
        used_t: set[int] = set()
        used_s: set[int] = set()
        for flat in np.argsort(d, axis=None).tolist():
            i, j = divmod(flat, len(slivers))
            if d[i, j] > SLIVER_GATE_M:
                break
            if i in used_t or j in used_s:
                continue
            used_t.add(i)
            used_s.add(j)
            centre = slivers[j].position + SLIVER_BODY_RADIUS_M * slivers[j].toward_shadow
            self.tracker.update_surface(cand[i].track_id, centre, pose, stamp_s, SLIVER_STD_M)

    def _tagged(self, obs: Observation, dets: tuple[Detection, ...]) -> Observation:
        """``obs`` with the default tagger's tags merged with its detection's (and its own)."""
        if 0 <= obs.detection_index < len(dets):
            det = dets[obs.detection_index]
        else:
            det = Detection(obs.box_xyxy or (0.0, 0.0, 0.0, 0.0), obs.label, obs.confidence)
        tags = _merge(tuple(self.tagger.tags(det)), det.tags, obs.tags)
        return obs if tags == obs.tags else _evolve(obs, tags=tags)

    def _mask(self, pts: NDArray[np.float64], tracks: Any, observations: tuple[Observation, ...],
              assigned: Mapping[int, int], vouched: frozenset[int]) -> tuple[NDArray[np.bool_], set[int]]:
        """The registered mask (see the module docstring) and the ids of the tracks it marks."""
        registered = np.zeros(len(pts), dtype=bool)
        ids = set()
        low = self._low_points(pts)
        for tr in tracks:
            j = assigned.get(tr.track_id)
            if j is None or not tr.confirmed:
                continue
            hist = self._history.get(tr.track_id, _History())
            if tr.label not in self.register_labels and not (
                    hist.person_votes >= self.settings.perception.tracking.confirm_hits and not hist.camera_other):
                continue
            obs = observations[j]
            if obs.source == "pinhole" or obs.label not in self.register_labels or not len(obs.point_indices):
                continue
            if obs.source == "cluster" and j not in vouched:
                continue
            if obs.source == "lidar" and obs.box_xyxy is not None and not self._points_detector \
                    and not hist.camera_person:
                continue    # in the camera's view, and the camera never saw it as a person
            registered[obs.point_indices] = True
            if len(low):   # its feet: below the clusters' height band, above the ground
                d = np.hypot(pts[low, 0] - obs.position[0], pts[low, 1] - obs.position[1])
                registered[low[d <= obs.radius_m + CARRY_MARGIN_M]] = True
            ids.add(tr.track_id)
        return registered, ids

    def _floor_z(self) -> float:
        """Points at or below this height are ground (the obstacle memory's ``ground_tolerance_m``) [m]."""
        return self.settings.perception.registration.ground_z_m + self.settings.memory.ground_tolerance_m

    def _low_points(self, pts: NDArray[np.float64]) -> NDArray[np.intp]:
        """Rows above the ground but below registration's ground clearance (no cluster holds them)."""
        top = self.settings.perception.registration.ground_z_m + self.settings.perception.registration.ground_clearance_m
        with np.errstate(invalid="ignore"):
            return np.flatnonzero((pts[:, 2] > self._floor_z()) & (pts[:, 2] < top))

    def _footprints(self, pts: NDArray[np.float64], objects: tuple[TrackedObject, ...], stamp_s: float,
                    ids: frozenset[int] | set[int]) -> tuple[NDArray[np.bool_], frozenset[int]]:
        """The points within the predicted footprints of the tracks ``ids`` (see :meth:`carry`), and
        the ids that marked any."""
        registered = np.zeros(len(pts), dtype=bool)
        marked = set()
        with np.errstate(invalid="ignore"):
            above = pts[:, 2] > self._floor_z()   # the ground stays ground (the memory sees it free)
            for o in objects:
                if (o.object_id not in ids or o.label not in self.register_labels
                        or o.stamp_s is None or stamp_s - o.stamp_s > CARRY_MAX_AGE_S):
                    continue
                d = np.hypot(pts[:, 0] - o.position[0], pts[:, 1] - o.position[1])
                registered |= above & (d <= o.radius_m + CARRY_MARGIN_M)
                marked.add(o.object_id)
        return registered, frozenset(marked)

    def _people(self, pose: Pose2D, stamp_s: float) -> tuple[PersonFootprint, ...]:
        """The people the tracker has standing somewhere now, for the blind zone's people assumption.

        People updated by this frame with two hits or more (a person the tracker has not yet
        confirmed still stands where they were seen), and confirmed people not seen for at most
        ``max_track_age_s`` (hidden behind someone for a moment), at their predicted position with
        its uncertainty (:meth:`~g2nav_safe.perception.tracking.Tracker.person_footprints`; the disc
        each vouches for shrinks by twice that). In the 50-person ``corridor`` the confirmed,
        updated tracks alone left a fifth of the people the LiDAR saw beyond 3 m without a disc,
        and the robot was held by floor it had seen walked on (docs/perception.md).
        """
        return self.tracker.person_footprints(pose, stamp_s, self.max_track_age_s, PERSON_LABELS)

    def _objects(self, pose: Pose2D, stamp_s: float) -> tuple[TrackedObject, ...]:
        """The scene: the tracker's confirmed tracks with their tags, duplicates left out.

        Two tracks of one label whose centres are closer than the larger radius are one object
        (two people's centres cannot be inside each other's footprint): the tracker can hold
        such a pair when one object gave two observations for a while (a camera box and a
        LiDAR cluster, far away), and then feed them in turn. The one with more hits is reported.
        """
        objs = self.tracker.scene(pose, stamp_s, self.max_track_age_s)
        if len(objs) > 1:
            hits = {t.track_id: t.hits for t in self.tracker.tracks}
            kept: list[TrackedObject] = []
            for o in sorted(objs, key=lambda o: (-hits.get(o.object_id, 0), o.object_id)):
                if not any(k.label == o.label and float(np.hypot(*(k.position - o.position))) < max(k.radius_m,
                                                                                                    o.radius_m)
                           for k in kept):
                    kept.append(o)
            order = {id(o): i for i, o in enumerate(objs)}
            objs = tuple(sorted(kept, key=lambda o: order[id(o)]))
        out = []
        for o in objs:
            tags = _merge(o.tags, self._tags.get(o.object_id, ()))
            out.append(o if tags == o.tags else _evolve(o, tags=tags))
        return tuple(out)

    # ------------------------------------------------------------------ between runs

    def carry(self, frame: SensorFrame) -> PerceptionResult:
        """A result for a frame between perception runs, from the tracks alone.

        The tracks are predicted to ``frame.time_s`` (no update: nothing is detected). The
        registered mask of the frame's CURRENT cloud marks the points within
        ``radius + CARRY_MARGIN_M`` (horizontally; above ``registration.ground_z_m +
        memory.ground_tolerance_m``: the ground stays ground) of the predicted centre of each confirmed
        ``register_labels`` track that the last perceived frame registered and that was
        updated at most ``CARRY_MAX_AGE_S`` before ``frame.time_s``. This is weaker than a
        fresh registration (a prediction, not a cluster: whatever stands within the disc is
        ignored by the reflex zone too), which is why the default perception rate is every
        frame.

        Returns:
            The carried result, or an invalid one for an empty cloud or one without a finite point.

        Raises:
            InputError: ``frame`` is not a :class:`SensorFrame`.
        """
        if not isinstance(frame, SensorFrame):
            raise InputError("frame", "a perception SensorFrame", f"got {type(frame).__name__}")
        t0 = time.perf_counter()
        pts = frame.points_xyz
        blank = RegisteredCloud(pts, np.zeros(len(pts), dtype=bool), frame.points_stamp_s)
        usable = self._out_of_order(frame) or self._usable_points(pts)
        if isinstance(usable, str):
            return self._invalid(frame, usable, blank)
        try:
            objects = self._objects(frame.pose, frame.time_s)
            footprints = self._people(frame.pose, frame.time_s)
        except Exception as exc:  # fail closed, as perceive
            logger.warning("perception carry raised on the frame at %.3f s", frame.time_s, exc_info=True)
            return self._invalid(frame, f"perception.carry: {type(exc).__name__}: {exc}", blank)
        registered, _ = self._footprints(pts, objects, frame.time_s, self._registered_ids)
        self.timings_ms = dict.fromkeys(_TIMING_KEYS, 0.0)
        self.timings_ms.update(mask=(time.perf_counter() - t0) * 1e3, total=(time.perf_counter() - t0) * 1e3)
        return PerceptionResult(frame.time_s, RegisteredCloud(pts, registered, frame.points_stamp_s), objects, None,
                                footprints=footprints)

    # ------------------------------------------------------------------ upstream verification

    def reregister(self, track_id: int) -> Observation | None:
        """Register a track's last camera detection again, without the cluster it was given.

        The paper's upstream verification calls this when a track's depth does not match
        (e.g. a camera box attached to the background). The track's camera detection of the
        last perceived frame is registered again in that frame's projected cloud, with the
        points within ``registration.exclude_radius_m`` of the rejected cluster (the
        observation's and the track's current position) left out, and the track is
        re-initialised there (:meth:`~g2nav_safe.perception.tracking.Tracker.reinitialise`:
        position reset, velocity uncertainty reset). The registered mask already returned
        for that frame is not changed; the next frame registers the moved track.

        Args:
            track_id: a live track's id.

        Returns:
            The new observation (``point_indices`` into the last frame's cloud), or ``None``
            (the track is left as is) when the last frame gave the track no camera detection,
            when the track is not live, or when no other cluster is there (the new
            registration is a pinhole fallback or nothing).

        Raises:
            InputError: ``track_id`` is not an integer.
        """
        if not isinstance(track_id, (int, np.integer)) or isinstance(track_id, bool):
            raise InputError("track_id", "a track id (an integer)", repr(track_id))
        last = self._last
        if last is None or self.registrar is None or last.projected is None:
            return None
        j = last.assigned.get(int(track_id))
        if j is None:
            return None
        rejected = last.observations[j]
        i = rejected.detection_index
        if not 0 <= i < len(last.detections):
            return None
        track = next((t for t in self.tracker.tracks if t.track_id == int(track_id)), None)
        if track is None:
            return None
        exclude = [np.asarray(rejected.position, dtype=float),
                   np.asarray(to_robot_frame(last.pose, np.asarray(track.position, dtype=float)), dtype=float)]
        reg = self.registrar.register_one(last.projected, last.detections[i], i, exclude_xy=exclude)
        obs = reg.observation
        if obs is None or obs.source == "pinhole" or not len(obs.point_indices):
            return None
        obs = self._tagged(_in_cloud(dataclasses.replace(obs, detection_index=i), last.finite_index),
                           last.detections)
        self.tracker.reinitialise(int(track_id), obs, last.pose, last.stamp_s)
        observations = list(last.observations)
        observations[j] = obs
        last.observations = tuple(observations)
        return obs


def _sliver_footprints(slivers: tuple[OccludedSliver, ...]) -> tuple[PersonFootprint, ...]:
    """The blind zone's evidence from the occluded slivers: each sliver's centroid as a point of a
    person's surface (``on_surface``: it vouches for the clearance about it, no body radius)."""
    return tuple(PersonFootprint(v.position, v.spread_m, 0.0, on_surface=True) for v in slivers)


def _merge(*groups: tuple[str, ...]) -> tuple[str, ...]:
    """The tags of ``groups`` in order, each once."""
    return tuple(dict.fromkeys(t for g in groups for t in g))


def _evolve(obj: Any, **changes: Any) -> Any:
    """A copy of the frozen dataclass ``obj`` with ``changes``, values already in the fields' checked form
    (another observation's position and indices, a tuple of tags, a source name): ``dataclasses.replace``
    runs the checks of ``__post_init__`` again, 17 us each, some 40 times a frame."""
    new = copy.copy(obj)
    for name, value in changes.items():
        object.__setattr__(new, name, value)
    return new


def _in_cloud(obs: Observation, finite_index: NDArray[np.intp] | None) -> Observation:
    """``obs`` with its point indices over the finite rows mapped to the frame's cloud."""
    if finite_index is None or not len(obs.point_indices):
        return obs
    return dataclasses.replace(obs, point_indices=finite_index[obs.point_indices])


def _to_work(indices: NDArray[np.intp], finite_index: NDArray[np.intp] | None) -> NDArray[np.intp]:
    """Cloud row indices back to indices over the finite rows (all of them are finite rows)."""
    if finite_index is None or not len(indices):
        return indices
    return np.searchsorted(finite_index, indices).astype(np.intp)


def _assignments(tracks: Any, observations: tuple[Observation, ...], stamp_s: float) -> dict[int, int]:
    """Which observation each track was given this frame: track id -> observation index.

    A track updated this frame carries that observation's ``point_indices`` (the same
    array); a pinhole observation (no points) is recognised by its box.
    """
    by_key: dict[tuple[int, int, int], list[int]] = {}
    pinhole: list[int] = []
    for j, o in enumerate(observations):
        if len(o.point_indices):
            by_key.setdefault((len(o.point_indices), int(o.point_indices[0]), int(o.point_indices[-1])),
                              []).append(j)
        else:
            pinhole.append(j)
    out: dict[int, int] = {}
    taken: set[int] = set()
    for tr in tracks:
        idx = np.asarray(tr.point_indices, dtype=np.intp)
        last = tr.last_update_s
        if last is None or not math.isclose(float(last), float(stamp_s), abs_tol=1e-9):
            continue
        if len(idx):
            for j in by_key.get((len(idx), int(idx[0]), int(idx[-1])), ()):
                if j not in taken and np.array_equal(observations[j].point_indices, idx):
                    out[tr.track_id] = j
                    taken.add(j)
                    break
        elif tr.box_xyxy is not None:
            for j in pinhole:
                box = observations[j].box_xyxy
                if j not in taken and box is not None and np.allclose(box, tr.box_xyxy):
                    out[tr.track_id] = j
                    taken.add(j)
                    break
    return out
