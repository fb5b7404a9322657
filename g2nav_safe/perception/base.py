"""The perception seam: a sensor frame in, a stamped :class:`PerceptionResult` out.

Everything a perception implementation may read arrives in one :class:`SensorFrame`
(robot frame unless named). A simulator's ground truth travels in
``SensorFrame.truth`` as an object the protocol knows nothing about; only an
implementation that needs it (:class:`~g2nav_safe.perception.ground_truth.GroundTruthPerception`)
reads it, so nothing here depends on the simulator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from g2nav_safe.errors import InputError
from g2nav_safe.perception.types import Detection, PerceptionResult
from g2nav_safe.types import FloatArray, Pose2D, Twist2D

__all__ = ["Perception", "SensorFrame"]


def _check_stamp(name: str, value: object, optional: bool = False) -> None:
    if value is None and optional:
        return
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
        raise InputError(f"frame.{name}", "a finite time [s]" + (" or None" if optional else ""), repr(value))


@dataclass(frozen=True)
class SensorFrame:
    """Raw sensor data of one cycle, each stream with its own stamp.

    Attributes:
        time_s: the time the frame describes (when it was assembled) [s].
        points_xyz: ``(N, 3)`` LiDAR points in the robot frame [m].
        points_stamp_s: acquisition time of the points [s].
        pose: odometry pose (``odom`` frame).
        measured: measured body twist (robot frame).
        odom_stamp_s: time of ``pose`` and ``measured`` [s].
        image: the camera image, if any (any array-like; not interpreted here).
        image_stamp_s: acquisition time of the image and of ``detections`` [s], ``None`` without a camera.
        detections: 2D detections in that image (a detector upstream, or a simulated camera).
        truth: ground truth behind the frame, for a stand-in that needs it (a simulator's;
            opaque to the protocol), ``None`` for real sensors.

    Raises:
        InputError: a shape or a stamp is not as described (the field is named).
    """

    time_s: float
    points_xyz: FloatArray
    points_stamp_s: float
    pose: Pose2D
    measured: Twist2D
    odom_stamp_s: float
    image: Any = None
    image_stamp_s: float | None = None
    detections: tuple[Detection, ...] = ()
    truth: Any = None

    def __post_init__(self) -> None:
        _check_stamp("time_s", self.time_s)
        _check_stamp("points_stamp_s", self.points_stamp_s)
        _check_stamp("odom_stamp_s", self.odom_stamp_s)
        _check_stamp("image_stamp_s", self.image_stamp_s, optional=True)
        pts = np.asarray(self.points_xyz, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise InputError("frame.points_xyz", "an (N, 3) array [m]", f"shape {pts.shape}")
        object.__setattr__(self, "points_xyz", pts)
        if not isinstance(self.pose, Pose2D):
            raise InputError("frame.pose", "a Pose2D (odom frame)", f"got {type(self.pose).__name__}")
        if not isinstance(self.measured, Twist2D):
            raise InputError("frame.measured", "a Twist2D", f"got {type(self.measured).__name__}")
        dets = tuple(self.detections)
        if not all(isinstance(d, Detection) for d in dets):
            raise InputError("frame.detections", "a tuple of Detection", repr(self.detections)[:80])
        object.__setattr__(self, "detections", dets)


@runtime_checkable
class Perception(Protocol):
    """Turns sensor frames into stamped perception results.

    Attributes:
        name: the name it is registered under (see :func:`~g2nav_safe.perception.make_perception`).
    """

    name: str

    def reset(self) -> None:
        """Forget every track and return to the state right after construction."""
        ...

    def perceive(self, frame: SensorFrame) -> PerceptionResult:
        """The result for ``frame``: its cloud with the registered mask, tracks and ground mask.

        Raises:
            InputError: the frame lacks what this implementation needs (the field is named).
        """
        ...
