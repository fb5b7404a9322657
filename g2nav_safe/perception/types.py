"""What perception hands to the stack: a stamped result with its cloud, tracks and ground mask."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from g2nav_safe.errors import InputError
from g2nav_safe.types import TrackedObject, TraversableMask

__all__ = ["Detection", "PerceptionResult", "RegisteredCloud"]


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
class PerceptionResult:
    """One stamped output of a :class:`~g2nav_safe.perception.Perception` implementation.

    Attributes:
        stamp_s: time of the sensor data it was computed from [s].
        cloud: the LiDAR cloud with its registered mask (``None``: no cloud).
        objects: tracked objects, robot frame at ``stamp_s``, each with the stamp of its last update.
        traversable: traversable-ground mask (robot frame), ``None`` if not known.
    """

    stamp_s: float
    cloud: RegisteredCloud | None
    objects: tuple[TrackedObject, ...] = ()
    traversable: TraversableMask | None = None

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
