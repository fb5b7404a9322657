"""The perception data types: the registered cloud, the sensor frame, the 2D detection; each names a bad field."""

from __future__ import annotations

import math

import numpy as np
import pytest

from g2nav_safe.errors import InputError
from g2nav_safe.perception import Detection, RegisteredCloud, SensorFrame
from g2nav_safe.types import Pose2D, Twist2D


def test_a_registered_cloud_keeps_the_mask_aligned_with_the_points():
    cloud = RegisteredCloud(np.zeros((4, 3)), np.array([True, False, False, True]), 1.0)
    assert len(cloud) == 4 and cloud.registered.dtype == bool and cloud.points_xyz.dtype == float


@pytest.mark.parametrize("points, registered, stamp, field", [
    (np.zeros((4, 2)), np.zeros(4, dtype=bool), 0.0, "cloud.points_xyz"),
    (np.zeros(4), np.zeros(4, dtype=bool), 0.0, "cloud.points_xyz"),
    (np.zeros((4, 3)), np.zeros(3, dtype=bool), 0.0, "cloud.registered"),
    (np.zeros((4, 3)), np.zeros((4, 1), dtype=bool), 0.0, "cloud.registered"),
    (np.zeros((4, 3)), np.zeros(4, dtype=int), 0.0, "cloud.registered"),
    (np.zeros((4, 3)), np.zeros(4, dtype=bool), math.nan, "cloud.stamp_s"),
    (np.zeros((4, 3)), np.zeros(4, dtype=bool), None, "cloud.stamp_s"),
])
def test_registered_cloud_validation_names_the_field(points, registered, stamp, field):
    with pytest.raises(InputError) as err:
        RegisteredCloud(points, registered, stamp)
    assert err.value.field == field and field in str(err.value)


def frame(**changes):
    kw = {"time_s": 1.0, "points_xyz": np.zeros((2, 3)), "points_stamp_s": 1.0, "pose": Pose2D(0.0, 0.0, 0.0),
          "measured": Twist2D(0.0, 0.0), "odom_stamp_s": 1.0}
    kw.update(changes)
    return SensorFrame(**kw)


def test_a_sensor_frame_has_optional_image_detections_and_truth():
    f = frame()
    assert f.image is None and f.image_stamp_s is None and f.detections == () and f.truth is None
    d = Detection((1.0, 2.0, 3.0, 4.0), "person")
    f = frame(image_stamp_s=0.9, detections=[d], truth="anything")
    assert f.detections == (d,) and f.truth == "anything"


@pytest.mark.parametrize("changes, field", [
    ({"time_s": math.inf}, "frame.time_s"),
    ({"points_stamp_s": None}, "frame.points_stamp_s"),
    ({"odom_stamp_s": "now"}, "frame.odom_stamp_s"),
    ({"image_stamp_s": math.nan}, "frame.image_stamp_s"),
    ({"points_xyz": np.zeros((2, 2))}, "frame.points_xyz"),
    ({"pose": (0.0, 0.0, 0.0)}, "frame.pose"),
    ({"measured": (0.0, 0.0)}, "frame.measured"),
    ({"detections": ((1.0, 2.0, 3.0, 4.0),)}, "frame.detections"),
])
def test_sensor_frame_validation_names_the_field(changes, field):
    with pytest.raises(InputError) as err:
        frame(**changes)
    assert err.value.field == field


def test_a_detection_is_a_box_label_confidence_depth_and_tags():
    d = Detection((1, 2, 3, 4), "bag", confidence=0.5, depth_m=3.0, tags=["carried"])
    assert d.box_xyxy == (1.0, 2.0, 3.0, 4.0) and d.tags == ("carried",)
    assert Detection((0.0, 0.0, 0.0, 0.0), "person").depth_m is None


@pytest.mark.parametrize("kwargs, field", [
    ({"box_xyxy": (3.0, 0.0, 1.0, 2.0)}, "detection.box_xyxy"),
    ({"box_xyxy": (0.0, 0.0, 1.0)}, "detection.box_xyxy"),
    ({"box_xyxy": (0.0, 0.0, math.nan, 1.0)}, "detection.box_xyxy"),
    ({"label": 3}, "detection.label"),
    ({"confidence": 1.5}, "detection.confidence"),
    ({"depth_m": -1.0}, "detection.depth_m"),
    ({"tags": (1,)}, "detection.tags"),
])
def test_detection_validation_names_the_field(kwargs, field):
    args = {"box_xyxy": (0.0, 0.0, 1.0, 1.0), "label": "person", **kwargs}
    with pytest.raises(InputError) as err:
        Detection(**args)
    assert err.value.field == field
