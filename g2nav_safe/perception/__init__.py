"""Perception: sensor frames in, stamped tracks, registered clouds and ground masks out.

A floor below the pipeline: it depends on :mod:`g2nav_safe.types` and the settings only,
never on the simulator or the stack. The pieces:

- :class:`SensorFrame` (LiDAR points, odometry, optional image and 2D detections, each
  stamped; a simulator's ground truth travels opaque in ``truth``);
- the :class:`Perception` protocol (``name``, ``reset()``, ``perceive(frame)``);
- its result :class:`PerceptionResult` (a :class:`RegisteredCloud`: the points and their
  registered mask together, the tracked objects, the traversable mask) and the 2D
  :class:`Detection`;
- the registry: :func:`make_perception` / :func:`available_perception`: ``"stack"``
  (:class:`~g2nav_safe.perception.stack.StackPerception`, the robot's own perception: detector
  boxes registered in the LiDAR cloud, LiDAR clusters outside the camera's view, Kalman
  tracks, the registered mask; extra ``perception``) and ``"ground-truth"``
  (:class:`~g2nav_safe.perception.ground_truth.GroundTruthPerception`, the simulator's stand-in);
- the parts of ``stack``: :mod:`~g2nav_safe.perception.camera_model` (the pinhole
  :class:`~g2nav_safe.perception.camera_model.CameraModel`),
  :mod:`~g2nav_safe.perception.registration` (box -> cluster -> :class:`Observation`),
  :mod:`~g2nav_safe.perception.tracking` (the multi-object tracker) and
  :mod:`~g2nav_safe.perception.detectors` (``sim``, ``lidar``, ``hog``, ``grounding-dino``, ``owlv2``; tags).

``StackPerception`` is importable from here but loaded on first use, so importing this
package needs neither open3d nor scipy.
"""

from __future__ import annotations

from typing import Any

from g2nav_safe.perception.base import Perception, SensorFrame
from g2nav_safe.perception.registry import PerceptionNotFound, available_perception, make_perception
from g2nav_safe.perception.types import Detection, Observation, PerceptionResult, RegisteredCloud

__all__ = ["Detection", "Observation", "Perception", "PerceptionNotFound", "PerceptionResult", "RegisteredCloud",
           "SensorFrame", "StackPerception", "available_perception", "make_perception"]


def __getattr__(name: str) -> Any:
    if name == "StackPerception":  # loaded on first use: it needs the perception extra
        from g2nav_safe.perception.stack import StackPerception

        return StackPerception
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
