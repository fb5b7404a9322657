"""The detector seam: an image and its stamp in, 2D detections out; and the checks at that boundary.

A :class:`Detector` turns one camera image (``HxWx3`` uint8) into
:class:`~g2nav_safe.perception.types.Detection` boxes in pixels. Some detectors need no
image (the simulator's camera boxes arrive with the frame; the ``lidar`` detector reads the
cloud): ``needs_image`` says which, and :func:`detect_frame` runs any detector on a
:class:`~g2nav_safe.perception.base.SensorFrame` the right way.

What crosses the boundary is checked, not trusted: :func:`check_image` refuses an image of
the wrong shape or dtype, :func:`check_detections` clips boxes to the image and refuses a box
wholly outside it (the stack turns either :class:`~g2nav_safe.errors.InputError` into an
invalid perception result, so the guards STOP with the reason).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from g2nav_safe.errors import InputError
from g2nav_safe.perception.base import SensorFrame
from g2nav_safe.perception.types import Detection

__all__ = ["MAX_IMAGE_SIDE_PX", "Detector", "check_detections", "check_image", "detect_frame"]

#: the largest image side a detector accepts [px] (a larger one is a bug upstream, not a camera)
MAX_IMAGE_SIDE_PX = 8192


@runtime_checkable
class Detector(Protocol):
    """Finds objects in a camera image: boxes [px] with labels, confidences and tags.

    Attributes:
        name: the name it is registered under (see :func:`~g2nav_safe.perception.detectors.make_detector`).
        needs_image: True when :meth:`detect` reads the image (False: the detector finds its
            objects elsewhere, e.g. in the frame's own detections or in the cloud).
    """

    name: str
    needs_image: bool

    def detect(self, image: NDArray[np.uint8], stamp_s: float) -> tuple[Detection, ...]:
        """The detections in ``image`` (taken at ``stamp_s`` [s]).

        Args:
            image: ``(H, W, 3)`` uint8, C-contiguous (see :func:`check_image`).
            stamp_s: acquisition time of the image [s].

        Raises:
            InputError: the image is not as described (the field is named).
        """
        ...


def check_image(image: Any, field: str = "frame.image") -> NDArray[np.uint8]:
    """``image`` as an ``(H, W, 3)`` uint8 C-contiguous array, or an InputError naming ``field``.

    A grey ``(H, W)`` uint8 image is expanded to three equal channels (a copy); a
    non-contiguous array (a crop, a flipped view) is copied to C order. Nothing else is
    converted: a float image or a 4-channel one is refused rather than guessed at.

    Args:
        image: the camera image.
        field: the name of the input, for the error message.

    Raises:
        InputError: not an array, wrong number of dimensions or channels, not uint8, empty,
            or a side longer than :data:`MAX_IMAGE_SIDE_PX` (the message names the shape and dtype).
    """
    if not isinstance(image, np.ndarray):
        raise InputError(field, "an (H, W, 3) uint8 image array", f"got {type(image).__name__}")
    got = f"shape {image.shape}, dtype {image.dtype}"
    if image.dtype != np.uint8:
        raise InputError(field, "an (H, W, 3) uint8 image array", got)
    if image.ndim == 2:
        image = np.repeat(image[:, :, None], 3, axis=2)
    if image.ndim != 3 or image.shape[2] != 3:
        raise InputError(field, "an (H, W, 3) uint8 image array (or a grey (H, W) one)", got)
    h, w = image.shape[:2]
    if h == 0 or w == 0:
        raise InputError(field, "a non-empty image", got)
    if h > MAX_IMAGE_SIDE_PX or w > MAX_IMAGE_SIDE_PX:
        raise InputError(field, f"an image at most {MAX_IMAGE_SIDE_PX} px a side", got)
    return np.ascontiguousarray(image)


def check_detections(detections: Sequence[Any], width_px: int, height_px: int,
                     field: str = "detections") -> tuple[Detection, ...]:
    """The detections with their boxes clipped to a ``width_px`` x ``height_px`` image.

    A box partly outside the image is clipped to it (a detector may report a person cut by
    the image border with corners beyond it). A box wholly outside is an error: a detector that reports it
    is broken or was given the wrong image size. A box that only touches the border from outside
    (``x1 == 0``) counts as outside.

    Args:
        detections: what the detector reported.
        width_px: image width [px].
        height_px: image height [px].
        field: the name of the input, for the error message (``detections[i]``).

    Raises:
        InputError: ``detections[i]`` is not a :class:`Detection` or lies wholly outside the image.
    """
    if isinstance(detections, (str, bytes)) or not isinstance(detections, Sequence):
        raise InputError(field, "a sequence of Detection", f"got {type(detections).__name__}")
    out = []
    for i, det in enumerate(detections):
        if not isinstance(det, Detection):
            raise InputError(f"{field}[{i}]", "a Detection", f"got {type(det).__name__}")
        x0, y0, x1, y1 = det.box_xyxy
        if x1 <= 0.0 or y1 <= 0.0 or x0 >= width_px or y0 >= height_px:
            raise InputError(f"{field}[{i}]", f"a box overlapping the {width_px} x {height_px} px image",
                             f"box {det.box_xyxy}")
        clipped = (min(max(x0, 0.0), width_px), min(max(y0, 0.0), height_px),
                   min(max(x1, 0.0), width_px), min(max(y1, 0.0), height_px))
        if clipped != det.box_xyxy:
            det = Detection(clipped, det.label, det.confidence, det.depth_m, det.tags)
        out.append(det)
    return tuple(out)


def detect_frame(detector: Detector, frame: SensorFrame) -> tuple[Detection, ...]:
    """Run ``detector`` on ``frame``: its image (checked) when it needs one, else ``detect`` with no image.

    A detector with ``needs_image = False`` gets ``frame`` itself when it defines
    ``detect_frame(frame)`` (the ``sim`` detector reads ``frame.detections``), else
    ``detect(None, stamp)``.

    Raises:
        InputError: the detector needs an image and ``frame.image`` is missing or malformed.
    """
    stamp = frame.image_stamp_s if frame.image_stamp_s is not None else frame.time_s
    if not detector.needs_image:
        own = getattr(detector, "detect_frame", None)
        if callable(own):
            return tuple(own(frame))
        return tuple(detector.detect(None, stamp))  # type: ignore[arg-type]
    if frame.image is None:
        raise InputError("frame.image", f"an image (detector {detector.name!r} needs one)", "got None")
    return tuple(detector.detect(check_image(frame.image, "frame.image"), stamp))
