"""Detectors: camera images (or the cloud) in, 2D detections (or LiDAR observations) out.

- the :class:`Detector` protocol (``name``, ``needs_image``, ``detect(image, stamp_s)``), the
  boundary checks :func:`check_image` and :func:`check_detections`, and :func:`detect_frame`
  (runs any detector on a :class:`~g2nav_safe.perception.base.SensorFrame`);
- the registry: :func:`make_detector`, :func:`available_detectors`, :class:`DetectorNotFound`;
  ``sim`` (the simulator's camera boxes), ``lidar`` (clusters classified by size and shape;
  :class:`~g2nav_safe.perception.detectors.lidar.LidarDetector`), ``hog`` (OpenCV's people
  detector), ``grounding-dino`` and ``owlv2`` (open-set, through ``transformers``);
- tags: the :class:`Tagger` protocol and the default :class:`VocabularyTagger`.

The camera backends are imported when built, so this package imports without OpenCV or torch (the
``lidar`` detector needs numpy and scipy only, and is exported here).
"""

from __future__ import annotations

from g2nav_safe.perception.detectors.base import Detector, check_detections, check_image, detect_frame
from g2nav_safe.perception.detectors.lidar import LidarDetector
from g2nav_safe.perception.detectors.registry import (
    DetectorNotFound,
    available_detectors,
    check_detector_name,
    known_detectors,
    make_detector,
)
from g2nav_safe.perception.detectors.tags import Tagger, VocabularyTagger, canonical_label

__all__ = ["Detector", "DetectorNotFound", "LidarDetector", "Tagger", "VocabularyTagger",
           "available_detectors",
           "canonical_label", "check_detections", "check_detector_name", "check_image", "detect_frame",
           "known_detectors", "make_detector"]
