"""What perception hands to the stack: a stamped result with its cloud, tracks and ground mask."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from g2nav_safe.errors import InputError
from g2nav_safe.types import TrackedObject, TraversableMask

__all__ = ["Detection", "Observation", "PerceptionResult", "PersonFootprint", "RegisteredCloud"]


def _finite(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


@dataclass(frozen=True)
class Detection:
    """One 2D detection in an image: what a camera detector reports about one object.

    Attributes:
        box_xyxy: ``(x0, y0, x1, y1)`` [px], ``x0 <= x1``, ``y0 <= y1``.
        label: semantic label (``"person"``, ``"bag"``, ...).
        confidence: the detector's confidence in ``[0, 1]``.
        depth_m: optical-axis depth the detector attaches to the box [m], ``None`` if it gives none
            (an RGB-D or stereo detector can be wrong here: attached to the background).
        tags: free-form attributes the detector adds (e.g. ``"child"``), for later stages.

    Raises:
        InputError: a field is not as described (the field is named).
    """

    box_xyxy: tuple[float, float, float, float]
    label: str
    confidence: float = 1.0
    depth_m: float | None = None
    tags: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        box = tuple(self.box_xyxy)
        if len(box) != 4 or not all(_finite(v) for v in box):
            raise InputError("detection.box_xyxy", "four finite pixel coordinates (x0, y0, x1, y1)", repr(box))
        if box[0] > box[2] or box[1] > box[3]:
            raise InputError("detection.box_xyxy", "x0 <= x1 and y0 <= y1", repr(box))
        if not isinstance(self.label, str):
            raise InputError("detection.label", "a string", repr(self.label))
        if not _finite(self.confidence) or not 0.0 <= self.confidence <= 1.0:
            raise InputError("detection.confidence", "a number in [0, 1]", repr(self.confidence))
        if self.depth_m is not None and (not _finite(self.depth_m) or self.depth_m < 0.0):
            raise InputError("detection.depth_m", "None or a finite depth >= 0 [m]", repr(self.depth_m))
        tags = tuple(self.tags)
        if not all(isinstance(t, str) for t in tags):
            raise InputError("detection.tags", "a tuple of strings", repr(self.tags))
        object.__setattr__(self, "box_xyxy", tuple(float(v) for v in box))
        object.__setattr__(self, "tags", tags)


@dataclass(frozen=True)
class Observation:
    """One object seen in one frame, placed in the robot frame: what the tracker takes in.

    Made by depth registration (a camera box registered in the cloud), by the ``lidar``
    detector (a cluster), or by the pinhole fallback (a box without enough points).

    Attributes:
        position: ``(2,)`` centre ``x, y`` in the robot frame [m] (a cluster's median).
        radius_m: footprint radius [m] (from the cluster's horizontal extent, or the label's prior).
        label: semantic label.
        confidence: the detector's confidence in ``[0, 1]``.
        source: ``"cluster"`` (a box registered in the cloud), ``"lidar"`` (a LiDAR cluster
            with no box from a camera detector), or ``"pinhole"`` (range from the box
            height and the label's prior height: no points; flagged, its position is coarse).
        box_xyxy: the image box [px] (a camera detection's, or a cluster's projection), ``None`` without.
        point_indices: ``(K,)`` indices into the frame's cloud of the cluster's points (empty for ``pinhole``).
        height_m: the cluster's height above the ground [m], ``None`` if not measured.
        detection_index: index of the camera detection it came from, ``-1`` for none.
        tags: free-form attributes.
    """

    position: NDArray[np.float64]
    radius_m: float
    label: str
    confidence: float = 1.0
    source: str = "cluster"
    box_xyxy: tuple[float, float, float, float] | None = None
    point_indices: NDArray[np.intp] = field(default_factory=lambda: np.zeros(0, dtype=np.intp))
    height_m: float | None = None
    detection_index: int = -1
    tags: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        pos = np.asarray(self.position, dtype=float).reshape(-1)
        if pos.shape != (2,) or not np.isfinite(pos).all():
            raise InputError("observation.position", "a finite (x, y) [m]", repr(self.position))
        if not _finite(self.radius_m) or self.radius_m < 0.0:
            raise InputError("observation.radius_m", "a finite radius >= 0 [m]", repr(self.radius_m))
        if self.source not in ("cluster", "lidar", "pinhole"):
            raise InputError("observation.source", "one of cluster, lidar, pinhole", repr(self.source))
        object.__setattr__(self, "position", pos)
        object.__setattr__(self, "point_indices", np.asarray(self.point_indices, dtype=np.intp).reshape(-1))
        object.__setattr__(self, "radius_m", float(self.radius_m))


@dataclass(frozen=True)
class RegisteredCloud:
    """A LiDAR cloud and the mask of its points perception assigned to an object.

    The two travel together (index-aligned), so they cannot come from different frames.

    Attributes:
        points_xyz: ``(N, 3)`` points in the robot frame [m].
        registered: ``(N,)`` bool, True for a point of a tracked object's cluster.
        stamp_s: acquisition time of the points [s].

    Raises:
        InputError: a shape or the stamp is not as described (the field is named).
    """

    points_xyz: NDArray[np.float64]
    registered: NDArray[np.bool_]
    stamp_s: float

    def __post_init__(self) -> None:
        pts = np.asarray(self.points_xyz, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise InputError("cloud.points_xyz", "an (N, 3) array", f"shape {pts.shape}")
        reg = np.asarray(self.registered)
        if reg.shape != (len(pts),):
            raise InputError("cloud.registered", f"a ({len(pts)},) bool array aligned with the points",
                             f"shape {reg.shape}")
        if reg.dtype != bool:
            raise InputError("cloud.registered", "a bool array", f"dtype {reg.dtype}")
        if not isinstance(self.stamp_s, (int, float)) or not math.isfinite(self.stamp_s):
            raise InputError("cloud.stamp_s", "a finite time [s]", repr(self.stamp_s))
        object.__setattr__(self, "points_xyz", pts)
        object.__setattr__(self, "registered", reg)

    def __len__(self) -> int:
        return len(self.points_xyz)


@dataclass(frozen=True)
class PersonFootprint:
    """Where perception has a person standing at a result's stamp: the evidence the blind zone's people
    assumption vouches the ground with (:func:`g2nav_safe.memory.blind_zone.people_footprints`).

    Attributes:
        position: ``(2,)`` the person's centre [m], robot frame at the result's stamp.
        radius_m: the person's radius as perceived [m].
        sigma_m: how far ``position`` may be off because it is predicted, not seen [m] (a standard
            deviation; 0 for a person seen in the frame; the disc vouched shrinks by twice this).
        on_surface: ``position`` is a point of the person's visible surface, not the centre (a sliver
            of a person partly hidden behind someone nearer,
            :class:`~g2nav_safe.perception.detectors.lidar.OccludedSliver`): the disc vouched is the
            clearance alone about it (it lies within the body's radius of the centre), no body radius;
            ``radius_m`` is then the sliver's spread and is not used.
    """

    position: NDArray[np.float64]
    radius_m: float
    sigma_m: float = 0.0
    on_surface: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", np.asarray(self.position, dtype=float).reshape(2))
        object.__setattr__(self, "radius_m", float(self.radius_m))
        object.__setattr__(self, "sigma_m", float(self.sigma_m))
        object.__setattr__(self, "on_surface", bool(self.on_surface))


@dataclass(frozen=True)
class PerceptionResult:
    """One stamped output of a :class:`~g2nav_safe.perception.Perception` implementation.

    Attributes:
        stamp_s: time of the sensor data it was computed from [s].
        cloud: the LiDAR cloud with its registered mask (``None``: no cloud).
        objects: tracked objects, robot frame at ``stamp_s``, each with the stamp of its last update.
        traversable: traversable-ground mask (robot frame), ``None`` if not known.
        error: why this result is invalid (perception failed on the frame: bad image, a
            detector that raised, ...), ``None`` when valid. The input check STOPs on an
            invalid result with reason ``perception_failed`` and this text in its evidence.
        footprints: the people perception has standing somewhere at ``stamp_s``, with the
            uncertainty of each position (:class:`PersonFootprint`), for the blind zone's people
            assumption; ``None``: the stack takes them from ``objects`` (label ``person``, updated
            at ``stamp_s``; the ground truth's way). The stage's own perception fills it from its
            tracker (people updated by the frame, and confirmed people occluded for a moment).
    """

    stamp_s: float
    cloud: RegisteredCloud | None
    objects: tuple[TrackedObject, ...] = ()
    traversable: TraversableMask | None = None
    error: str | None = None
    footprints: tuple[PersonFootprint, ...] | None = None

    @property
    def valid(self) -> bool:
        """False when perception failed on the frame (see ``error``)."""
        return self.error is None

    @classmethod
    def invalid(cls, stamp_s: float, error: str, cloud: RegisteredCloud | None = None) -> PerceptionResult:
        """A result marking the frame as failed (the guards STOP with ``perception_failed``)."""
        return cls(stamp_s, cloud, (), None, str(error))

    @classmethod
    def of_points(cls, points_xyz: NDArray[np.float64] | None, stamp_s: float,
                  objects: tuple[TrackedObject, ...] = (), registered: NDArray[np.bool_] | None = None,
                  traversable: TraversableMask | None = None) -> PerceptionResult:
        """A result from a bare cloud (``registered`` defaults to no point registered).

        For a robot without a perception stage, and for tests. ``points_xyz=None``
        gives a result without a cloud (the guards STOP: no point cloud).
        """
        cloud = None
        if points_xyz is not None:
            pts = np.asarray(points_xyz, dtype=float)
            reg = np.zeros(len(pts), dtype=bool) if registered is None else registered
            cloud = RegisteredCloud(pts, reg, stamp_s)
        return cls(stamp_s, cloud, tuple(objects), traversable)
