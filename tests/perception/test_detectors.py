"""The detector seam: the registry, the image and detection checks, the sim detector, the tagger."""

import numpy as np
import pytest

from g2nav_safe.config import StackSettings
from g2nav_safe.errors import ConfigError, InputError, LazyClass, MissingDependency
from g2nav_safe.perception.base import SensorFrame
from g2nav_safe.perception.detectors import (
    Detector,
    DetectorNotFound,
    VocabularyTagger,
    available_detectors,
    canonical_label,
    check_detections,
    check_detector_name,
    check_image,
    detect_frame,
    known_detectors,
    make_detector,
)
from g2nav_safe.perception.detectors import registry as detector_registry
from g2nav_safe.perception.types import Detection
from g2nav_safe.types import Pose2D, Twist2D


def _frame(detections=(), image=None):
    return SensorFrame(time_s=1.0, points_xyz=np.zeros((0, 3)), points_stamp_s=1.0,
                       pose=Pose2D(0.0, 0.0, 0.0),
                       measured=Twist2D(0.0, 0.0), odom_stamp_s=1.0, image=image,
                       image_stamp_s=None if image is None and not detections else 0.9, detections=detections)


class _Camera:
    width_px, height_px = 640, 480


# --- registry -------------------------------------------------------------------------------------

def test_registry_knows_the_agreed_names():
    assert known_detectors() == ["sim", "lidar", "hog", "grounding-dino", "owlv2"]
    assert {"sim", "lidar"} <= set(available_detectors())


def test_unknown_detector_lists_the_available_and_names_the_field():
    with pytest.raises(DetectorNotFound) as err:
        make_detector("yolo", field="--detector")
    assert isinstance(err.value, ConfigError) and err.value.field == "--detector"
    msg = str(err.value)
    assert msg.startswith("--detector: unknown detector 'yolo'; available: ")
    for name in available_detectors():
        assert name in msg


def test_a_non_string_name_is_refused_as_unknown():
    with pytest.raises(DetectorNotFound, match="perception.detector"):
        check_detector_name(3)


def test_a_missing_dependency_names_the_extra(monkeypatch):
    monkeypatch.setitem(detector_registry._REGISTRY, "ghost",
                        LazyClass("g2nav_safe.perception.detectors.sim", "SimDetector", "models",
                                  "a_module_that_is_not_installed"))
    with pytest.raises(MissingDependency, match=r"g2nav-safe\[models\]"):
        make_detector("ghost")
    note = r"not installed: ghost \(pip install 'g2nav-safe\[models\]'\)"
    with pytest.raises(DetectorNotFound, match=note):
        make_detector("nope")


def test_make_detector_builds_sim_and_lidar_with_the_protocol():
    sim = make_detector("sim")
    lidar = make_detector("lidar", StackSettings())
    for det, name in ((sim, "sim"), (lidar, "lidar")):
        assert isinstance(det, Detector)
        assert det.name == name and det.needs_image is False
    assert lidar.uses_points is True
    assert lidar.settings == StackSettings().perception.lidar


# --- check_image ----------------------------------------------------------------------------------

@pytest.mark.parametrize("image, what", [
    (np.zeros((4, 5, 3), dtype=np.float32), "dtype float32"),
    (np.zeros((4, 5, 4), dtype=np.uint8), "shape (4, 5, 4)"),
    (np.zeros((4,), dtype=np.uint8), "shape (4,)"),
    (np.zeros((0, 5, 3), dtype=np.uint8), "shape (0, 5, 3)"),
    (np.zeros((8193, 2, 3), dtype=np.uint8), "8192 px"),
    ([[0, 1], [2, 3]], "list"),
])
def test_check_image_refuses_a_wrong_shape_or_dtype_naming_the_field(image, what):
    with pytest.raises(InputError) as err:
        check_image(image, "camera.image")
    assert err.value.field == "camera.image"
    assert what in str(err.value)


def test_check_image_expands_grey_and_copies_a_strided_view_to_c_order():
    grey = np.arange(12, dtype=np.uint8).reshape(3, 4)
    out = check_image(grey)
    assert out.shape == (3, 4, 3) and (out[:, :, 2] == grey).all()
    flipped = np.zeros((6, 8, 3), dtype=np.uint8)[:, ::-1]
    assert not flipped.flags.c_contiguous
    assert check_image(flipped).flags.c_contiguous


# --- check_detections -----------------------------------------------------------------------------

def test_check_detections_clips_boxes_to_the_image_and_keeps_the_rest():
    inside = Detection((10.0, 20.0, 30.0, 40.0), "person", 0.8, 3.0, ("child",))
    spill = Detection((-15.0, 400.0, 50.0, 530.0), "bag", 0.6)
    out = check_detections([inside, spill], 640, 480)
    assert out[0] == inside
    assert out[1].box_xyxy == (0.0, 400.0, 50.0, 480.0)
    assert (out[1].label, out[1].confidence) == ("bag", 0.6)


@pytest.mark.parametrize("box", [(-30.0, 10.0, -1.0, 20.0), (700.0, 10.0, 720.0, 20.0),
                                 (10.0, 480.0, 20.0, 500.0),
                                 (-10.0, 5.0, 0.0, 9.0)])
def test_check_detections_refuses_a_box_wholly_outside_naming_its_index(box):
    dets = [Detection((1.0, 1.0, 2.0, 2.0), "person"), Detection(box, "person")]
    with pytest.raises(InputError) as err:
        check_detections(dets, 640, 480)
    assert err.value.field == "detections[1]"
    assert "640 x 480" in str(err.value)


def test_check_detections_refuses_what_is_not_a_detection():
    with pytest.raises(InputError, match=r"detections\[0\]: expected a Detection"):
        check_detections([(0, 0, 1, 1)], 640, 480)


# --- the sim detector and detect_frame --------------------------------------------------------------

def test_sim_detector_returns_the_frames_boxes_clipped_to_its_camera():
    dets = (Detection((600.0, 10.0, 700.0, 90.0), "person", 1.0, 4.0),)
    frame = _frame(dets)
    assert detect_frame(make_detector("sim"), frame) == dets
    clipped = detect_frame(make_detector("sim", camera=_Camera()), frame)
    assert clipped[0].box_xyxy == (600.0, 10.0, 640.0, 90.0) and clipped[0].depth_m == 4.0


def test_sim_detector_refuses_a_box_outside_its_camera():
    frame = _frame((Detection((900.0, 10.0, 950.0, 90.0), "person"),))
    with pytest.raises(InputError, match=r"frame.detections\[0\]"):
        detect_frame(make_detector("sim", camera=_Camera()), frame)


class _ImageDetector:
    name, needs_image = "fake", True

    def __init__(self):
        self.seen = []

    def detect(self, image, stamp_s):
        self.seen.append((image.shape, stamp_s))
        return (Detection((0.0, 0.0, 1.0, 1.0), "person"),)


def test_detect_frame_checks_the_image_of_an_image_detector():
    det = _ImageDetector()
    with pytest.raises(InputError, match="frame.image: expected an image"):
        detect_frame(det, _frame())
    with pytest.raises(InputError, match="frame.image.*dtype float64"):
        detect_frame(det, _frame(image=np.zeros((4, 4, 3))))
    out = detect_frame(det, _frame(image=np.zeros((4, 6), dtype=np.uint8)))
    assert len(out) == 1 and det.seen == [((4, 6, 3), 0.9)]


def test_detect_frame_on_the_lidar_detector_gives_no_image_boxes():
    assert detect_frame(make_detector("lidar"), _frame(image=np.zeros((4, 4, 3), dtype=np.uint8))) == ()


# --- tags -----------------------------------------------------------------------------------------

def test_vocabulary_tagger_maps_synonyms_to_the_vocabulary_and_keeps_the_label_first():
    tagger = VocabularyTagger(StackSettings().perception.vocabulary)
    assert tagger.tags(Detection((0, 0, 1, 1), "person")) == ("person",)
    assert tagger.tags(Detection((0, 0, 1, 1), "Pedestrian")) == ("Pedestrian", "person")
    assert tagger.tags(Detection((0, 0, 1, 1), "suitcase")) == ("suitcase", "bag")
    assert tagger.tags(Detection((0, 0, 1, 1), "a person walking")) == ("a person walking", "person")
    assert tagger.tags(Detection((0, 0, 1, 1), "bench")) == ("bench",)


def test_vocabulary_tagger_matches_only_the_words_in_its_vocabulary():
    tagger = VocabularyTagger(("pedestrian", "car"))
    assert tagger.tags(Detection((0, 0, 1, 1), "person")) == ("person", "pedestrian")
    assert tagger.tags(Detection((0, 0, 1, 1), "backpack")) == ("backpack",)


def test_canonical_label_handles_case_plurals_and_phrases():
    assert canonical_label("Cyclist") == "cyclist"
    assert canonical_label("bicycles") == "cyclist"
    assert canonical_label("baby carriage") == "stroller"
    assert canonical_label("Traffic_Sign") == "traffic sign"


def test_vocabulary_tagger_refuses_a_bad_vocabulary():
    with pytest.raises(InputError, match="vocabulary"):
        VocabularyTagger("person")
    with pytest.raises(InputError, match="vocabulary"):
        VocabularyTagger(("person", ""))
