"""The ``sim`` detector: the simulated camera's boxes, as a detector.

The simulator's camera (:mod:`g2nav_safe.sim.camera`) models what a detector would report,
pixel noise and wrong depths included, and hands the boxes over in
:attr:`SensorFrame.detections <g2nav_safe.perception.base.SensorFrame.detections>`; this
detector passes them on, checked against the image size when it knows the camera (a box
partly outside is clipped, one wholly outside is refused).
"""

from __future__ import annotations

from typing import Any

from g2nav_safe.config import StackSettings
from g2nav_safe.perception.base import SensorFrame
from g2nav_safe.perception.detectors.base import check_detections
from g2nav_safe.perception.types import Detection

__all__ = ["SimDetector"]


class SimDetector:
    """Returns ``frame.detections`` (the simulator's camera boxes).

    Args:
        settings: the stack's settings (not read: the simulator decides the boxes).
        camera: a camera model with ``width_px`` and ``height_px``; when given, the boxes are
            checked against that image size (:func:`~g2nav_safe.perception.detectors.base.check_detections`).

    Attributes:
        name: ``"sim"``.
        needs_image: False: the boxes arrive with the frame.
    """

    name = "sim"
    needs_image = False

    def __init__(self, settings: StackSettings | None = None, *, camera: Any = None) -> None:
        self.settings = settings
        self.camera = camera

    def detect(self, image: Any, stamp_s: float) -> tuple[Detection, ...]:
        """Nothing: an image alone holds no simulated boxes (use :meth:`detect_frame`). Returns ``()``."""
        return ()

    def detect_frame(self, frame: SensorFrame) -> tuple[Detection, ...]:
        """``frame.detections``, clipped to the camera's image (when the camera is known).

        Raises:
            InputError: ``detections[i]`` lies wholly outside the image.
        """
        if self.camera is None:
            return tuple(frame.detections)
        return check_detections(frame.detections, int(self.camera.width_px), int(self.camera.height_px),
                                "frame.detections")
