"""The ``hog`` detector on real images (KITTI pedestrians, a ROS bag's JPEG) and its errors."""

from __future__ import annotations

import math
import sys
import types

import numpy as np
import pytest

from g2nav_safe.config import PerceptionSettings, StackSettings
from g2nav_safe.errors import ConfigError, InputError, MissingDependency
from g2nav_safe.perception.detectors import make_detector

cv2 = pytest.importorskip("cv2", reason="the hog detector needs OpenCV (extra 'perception')")

from g2nav_safe.perception.detectors import hog
from g2nav_safe.perception.detectors.hog import HogDetector, HogParameters, OpenCvWithoutHog
from tests.perception.data import shared_data_dir


@pytest.fixture(scope="module")
def kitti_frames() -> list[tuple[np.ndarray, list[tuple[float, float, float, float]]]]:
    """(RGB image, labelled pedestrian boxes xyxy [px]) of every frame of the KITTI sample."""
    root = shared_data_dir() / "kitti_sample" / "training"
    if not (root / "image_2").is_dir():
        pytest.skip(f"KITTI sample not found at {root}")
    frames = []
    for png in sorted((root / "image_2").glob("*.png")):
        image = cv2.cvtColor(cv2.imread(str(png)), cv2.COLOR_BGR2RGB)
        lines = (root / "label_2" / f"{png.stem}.txt").read_text().splitlines()
        boxes = [tuple(float(v) for v in ln.split()[4:8]) for ln in lines if ln.startswith("Pedestrian ")]
        frames.append((image, boxes))
    return frames


def _iou(a, b) -> float:
    w = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    h = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = w * h
    return inter / ((a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter)


def test_kitti_pedestrians_are_found_at_iou_half(kitti_frames):
    """Measured with the defaults: both labelled pedestrians (165 px and 60 px tall) are found at
    IoU >= 0.5 (recall 2/2), with 4 other boxes over the 6 frames. The defaults were tuned on these
    frames (see the module docstring of ``hog``): the number is not a held-out one."""
    detector = make_detector("hog")
    labelled = matched = false_positives = 0
    for image, people in kitti_frames:
        boxes = [d.box_xyxy for d in detector.detect(image, 0.0)]
        used = set()
        for person in people:
            labelled += 1
            ious = [_iou(b, person) for b in boxes]
            if ious and max(ious) >= 0.5:
                matched += 1
                used.add(int(np.argmax(ious)))
        false_positives += len(boxes) - len(used)
    assert labelled == 2
    assert matched == 2
    assert false_positives <= 4


def test_at_native_size_the_far_pedestrian_is_missed(kitti_frames):
    """Without the enlargement (upscale 1) the 60 px pedestrian of frame 000005 is not found:
    the reason small images are enlarged."""
    image, (person,) = kitti_frames[5]
    native = HogDetector(parameters=HogParameters(upscale=1.0))
    assert all(_iou(d.box_xyxy, person) < 0.5 for d in native.detect(image, 0.0))
    assert any(_iou(d.box_xyxy, person) >= 0.5 for d in HogDetector().detect(image, 0.0))


def test_boxes_are_in_the_input_image_after_enlargement(kitti_frames):
    image, _ = kitti_frames[5]
    inside = HogDetector(parameters=HogParameters(upscale=1.5)).detect(image, 0.0)
    big = cv2.resize(image, None, fx=1.5, fy=1.5, interpolation=cv2.INTER_LINEAR)
    outside = HogDetector(parameters=HogParameters(upscale_below_px=0)).detect(big, 0.0)
    assert len(inside) == len(outside) > 0
    h, w = image.shape[:2]
    for a, b in zip(inside, outside):
        np.testing.assert_allclose(np.array(a.box_xyxy) * 1.5, np.clip(b.box_xyxy, 0, [w * 1.5, h * 1.5] * 2),
                                   atol=1e-6)
        assert 0 <= a.box_xyxy[0] <= a.box_xyxy[2] <= w and 0 <= a.box_xyxy[1] <= a.box_xyxy[3] <= h


def test_confidence_is_the_squashed_margin_and_the_threshold_drops_weaker_boxes(kitti_frames):
    image, _ = kitti_frames[5]
    loose = HogDetector(parameters=HogParameters(hit_threshold=0.0)).detect(image, 0.0)
    strict = HogDetector(parameters=HogParameters(hit_threshold=1.0)).detect(image, 0.0)
    assert len(strict) < len(loose)
    assert all(d.confidence > 1.0 / (1.0 + math.exp(-1.0)) for d in strict)
    assert all(0.5 < d.confidence < 1.0 for d in loose)
    confidences = [d.confidence for d in loose]
    assert confidences == sorted(confidences, reverse=True)
    assert all(d.label == "person" and d.tags[0] == "person" for d in loose)


def test_tags_are_the_vocabulary_words_of_person(kitti_frames):
    image, _ = kitti_frames[5]
    settings = StackSettings(perception=PerceptionSettings(vocabulary=("pedestrian", "bag", "human")))
    dets = make_detector("hog", settings).detect(image, 0.0)
    assert dets and all(d.tags == ("person", "pedestrian", "human") for d in dets)


def test_the_person_in_the_fiducials_bag_is_not_found():
    """Measured: the person holding the marker board (seen from below, lying across the 1280 x 960
    frame, head and arms only, cut by the edge) gets no box overlapping him at IoU >= 0.5 (HOG
    was trained on upright whole pedestrians)."""
    pytest.importorskip("rosbags", reason="reading the ROS bag needs rosbags (extra 'ros')")
    from rosbags.highlevel import AnyReader

    bag = shared_data_dir() / "bags" / "fiducials_camera" / "aruco_images.bag"
    if not bag.is_file():
        pytest.skip(f"bag not found at {bag}")
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic.endswith("image/compressed")]
        _, _, raw = next(reader.messages(connections=conns))
        msg = reader.deserialize(raw, conns[0].msgtype)
    image = cv2.cvtColor(cv2.imdecode(np.frombuffer(bytes(msg.data), np.uint8), cv2.IMREAD_COLOR),
                         cv2.COLOR_BGR2RGB)
    assert image.shape == (960, 1280, 3)
    person = (0.0, 0.0, 660.0, 580.0)  # his visible head, shoulders and arms, read off the image
    dets = make_detector("hog").detect(image, 0.0)
    assert all(_iou(d.box_xyxy, person) < 0.5 for d in dets)


@pytest.mark.parametrize("image, why", [
    (np.zeros((40, 60, 3), np.float32), "float32"),
    (np.zeros((40, 60, 4), np.uint8), "(40, 60, 4)"),
    (np.zeros((40,), np.uint8), "(40,)"),
    ([[0, 0, 0]], "list"),
])
def test_a_malformed_image_is_an_input_error_naming_it(image, why):
    with pytest.raises(InputError) as err:
        HogDetector().detect(image, 0.0)
    assert err.value.field == "image"
    assert why in str(err.value)


def test_a_non_finite_stamp_is_an_input_error():
    with pytest.raises(InputError, match="stamp_s"):
        HogDetector().detect(np.zeros((200, 100, 3), np.uint8), float("nan"))


def test_a_grey_image_is_accepted_and_a_blank_one_has_no_people():
    assert HogDetector().detect(np.full((300, 200), 128, np.uint8), 0.0) == ()


def test_opencv_without_hog_names_the_pin(monkeypatch):
    monkeypatch.setitem(sys.modules, "cv2", types.SimpleNamespace(__version__="5.0.0"))
    with pytest.raises(OpenCvWithoutHog) as err:
        HogDetector()
    assert isinstance(err.value, MissingDependency)
    assert "opencv-python-headless<5" in str(err.value) and "5.0.0" in str(err.value)


def test_missing_opencv_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "cv2", None)  # import cv2 -> ImportError
    with pytest.raises(MissingDependency, match=r"g2nav-safe\[perception\]"):
        hog._load_cv2()


@pytest.mark.parametrize("kwargs, field", [
    ({"win_stride_px": 12}, "perception.hog.win_stride_px"),
    ({"scale": 1.0}, "perception.hog.scale"),
    ({"nms_iou": 0.0}, "perception.hog.nms_iou"),
])
def test_bad_parameters_are_config_errors_naming_them(kwargs, field):
    with pytest.raises(ConfigError) as err:
        HogParameters(**kwargs)
    assert err.value.field == field


def test_the_registry_builds_it_as_an_image_detector():
    det = make_detector("hog")
    assert isinstance(det, HogDetector) and det.name == "hog" and det.needs_image


def test_through_detect_frame_a_bad_frame_image_names_frame_image(kitti_frames):
    from g2nav_safe.perception.base import SensorFrame
    from g2nav_safe.perception.detectors import detect_frame
    from g2nav_safe.types import Pose2D, Twist2D

    image, (person,) = kitti_frames[0]

    def frame(img):
        return SensorFrame(time_s=1.0, points_xyz=np.zeros((0, 3)), points_stamp_s=1.0, pose=Pose2D(0.0, 0.0, 0.0),
                           measured=Twist2D(0.0, 0.0), odom_stamp_s=1.0, image=img, image_stamp_s=0.9)

    detector = make_detector("hog")
    assert any(_iou(d.box_xyxy, person) >= 0.5 for d in detect_frame(detector, frame(image)))
    with pytest.raises(InputError) as err:
        detect_frame(detector, frame(image.astype(np.float32)))
    assert err.value.field == "frame.image"
