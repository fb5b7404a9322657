"""Perception: sensor frames in, stamped tracks, registered clouds and ground masks out.

A floor below the pipeline: it depends on :mod:`g2nav_safe.types` and the settings only,
never on the simulator or the stack. The pieces:

- :class:`SensorFrame` (LiDAR points, odometry, optional image and 2D detections, each
  stamped; a simulator's ground truth travels opaque in ``truth``);
- the :class:`Perception` protocol (``name``, ``reset()``, ``perceive(frame)``);
- its result :class:`PerceptionResult` (a :class:`RegisteredCloud`: the points and their
  registered mask together, the tracked objects, the traversable mask) and the 2D
  :class:`Detection`;
- the registry: :func:`make_perception` / :func:`available_perception`; ``"ground-truth"``
  (:class:`~g2nav_safe.perception.ground_truth.GroundTruthPerception`, the simulator's
  stand-in) is the only implementation so far.
"""

from __future__ import annotations

from g2nav_safe.perception.base import Perception, SensorFrame
from g2nav_safe.perception.registry import PerceptionNotFound, available_perception, make_perception
from g2nav_safe.perception.types import Detection, PerceptionResult, RegisteredCloud

__all__ = ["Detection", "Perception", "PerceptionNotFound", "PerceptionResult", "RegisteredCloud", "SensorFrame",
           "available_perception", "make_perception"]
