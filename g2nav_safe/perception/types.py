"""What perception hands to the stack: a stamped result with its cloud, tracks and ground mask."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from g2nav_safe.errors import InputError
from g2nav_safe.types import TrackedObject, TraversableMask

__all__ = ["PerceptionResult", "RegisteredCloud"]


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
