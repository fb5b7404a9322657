"""Bad input to the perception stage (issue 11, "Done when"): a frame perception cannot use gives an
invalid result naming what was wrong, and the control stack fed that result STOPs with
``perception_failed``; never an exception out of ``perceive``."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

pytest.importorskip("open3d")

from g2nav_safe.config import StackSettings
from g2nav_safe.errors import InputError
from g2nav_safe.perception.stack import StackPerception
from g2nav_safe.perception.types import Detection
from g2nav_safe.pipeline import ControlStack, CycleInput
from g2nav_safe.sim.camera import CameraSpec
from g2nav_safe.types import ZERO_TWIST, Pose2D
from guards.audit import MemoryAuditSink
from guards.base import Reason
from tests.perception.test_stack import Mover, Scene

WALKER = Mover((4.0, 0.3))
GOAL = Pose2D(6.0, 0.0, 0.0)


class ImageDetector:
    """A stand-in image detector: one person box on any image it is given, or an exception."""

    name = "stand-in"
    needs_image = True

    def __init__(self, fail: Exception | None = None, box=(600.0, 300.0, 680.0, 700.0)) -> None:
        self.fail = fail
        self.box = box
        self.images: list[np.ndarray] = []

    def detect(self, image, stamp_s):
        self.images.append(image)
        if self.fail is not None:
            raise self.fail
        return (Detection(self.box, "person"),)


def _image(shape=(720, 1280, 3), dtype=np.uint8):
    return np.zeros(shape, dtype=dtype)


def _frame(k: int = 0, **changes):
    frame = Scene([WALKER]).frame(k)[0]
    return dataclasses.replace(frame, **changes) if changes else frame


def _sim_stack() -> StackPerception:
    return StackPerception(StackSettings(), detector="sim", camera=CameraSpec().model())


def _image_stack(detector: ImageDetector) -> StackPerception:
    return StackPerception(StackSettings(), detector=detector, camera=CameraSpec().model())


#: case -> (the stage, the frame, what the error must name)
CASES = {
    "image of another size than the camera's": (lambda: _image_stack(ImageDetector()),
                                                lambda: _frame(image=_image((4, 4))), ["frame.image", "720 x 1280"]),
    "image with four channels": (lambda: _image_stack(ImageDetector()),
                                 lambda: _frame(image=_image((720, 1280, 4))), ["frame.image", "(720, 1280, 4)"]),
    "image of the wrong dtype": (lambda: _image_stack(ImageDetector()),
                                 lambda: _frame(image=_image(dtype=np.float32)), ["frame.image", "float32"]),
    "no image for an image detector": (lambda: _image_stack(ImageDetector()), lambda: _frame(image=None),
                                       ["frame.image", "stand-in"]),
    "empty cloud": (_sim_stack, lambda: _frame(points_xyz=np.zeros((0, 3))), ["frame.points_xyz", "empty"]),
    "non-finite cloud": (_sim_stack, lambda: _frame(points_xyz=np.full((50, 3), np.nan)),
                         ["frame.points_xyz", "non-finite"]),
    "detection outside the image": (_sim_stack, lambda: _frame(detections=(
        Detection((2000.0, 10.0, 2100.0, 50.0), "person"),)), ["detections[0]", "1280 x 720"]),
    "detector that raises": (lambda: _image_stack(ImageDetector(RuntimeError("CUDA out of memory"))),
                             lambda: _frame(image=_image()), ["detector 'stand-in'", "RuntimeError",
                                                              "CUDA out of memory"]),
}


@pytest.mark.parametrize("case", list(CASES))
def test_a_bad_frame_gives_an_invalid_result_naming_the_problem_and_the_guards_stop(case):
    make, frame_of, words = CASES[case]
    stack, frame = make(), frame_of()
    res = stack.perceive(frame)
    assert not res.valid, case
    for w in words:
        assert w in res.error, (w, res.error)
    assert res.objects == () and res.stamp_s == frame.time_s
    assert res.cloud is not None and len(res.cloud) == len(frame.points_xyz) and not res.cloud.registered.any()
    assert stack.last_observations == ()
    sink = MemoryAuditSink()
    control = ControlStack(StackSettings(), planner="straight", audit=sink)
    out = control.step(CycleInput(time_s=frame.time_s, pose=frame.pose, measured=frame.measured,
                                  odom_stamp_s=frame.time_s, goal=GOAL, perception=res))
    assert out.command == ZERO_TWIST
    rec = [r for r in sink.records if r["action"] == "STOP" and r["reason"] == Reason.PERCEPTION_FAILED.value]
    assert rec and words[0] in rec[-1]["evidence"]["perception_error"], sink.records


def test_a_valid_result_of_the_same_frame_does_not_stop_for_perception():
    frame = _frame()
    res = _sim_stack().perceive(frame)
    assert res.valid
    sink = MemoryAuditSink()
    control = ControlStack(StackSettings(), planner="straight", audit=sink)
    out = control.step(CycleInput(time_s=frame.time_s, pose=frame.pose, measured=frame.measured,
                                  odom_stamp_s=frame.time_s, goal=GOAL, perception=res))
    assert out.guard is None or out.guard.reason != Reason.PERCEPTION_FAILED


def test_the_image_detector_gets_the_checked_image_and_a_good_image_is_perceived():
    det = ImageDetector()
    res = _image_stack(det).perceive(_frame(image=_image()))
    assert res.valid and len(det.images) == 1 and det.images[0].shape == (720, 1280, 3)


def test_the_tracks_survive_an_invalid_frame_untouched():
    scene = Scene([WALKER])
    stack = _sim_stack()
    for k in range(4):
        res = stack.perceive(scene.frame(k)[0])
    before = {t.track_id: (t.hits, t.misses) for t in stack.tracker.tracks}
    ids = {o.object_id for o in res.objects}
    assert ids
    bad = stack.perceive(dataclasses.replace(scene.frame(4)[0], points_xyz=np.zeros((0, 3))))
    assert not bad.valid
    assert {t.track_id: (t.hits, t.misses) for t in stack.tracker.tracks} == before   # no update, no miss
    assert stack.reregister(next(iter(ids))) is None        # nothing of the failed frame to re-register in
    again = stack.perceive(scene.frame(5)[0])
    assert again.valid and ids <= {o.object_id for o in again.objects}
    assert again.cloud.registered.any()


def test_a_frame_older_than_the_last_one_is_invalid_not_an_exception():
    scene = Scene([WALKER])
    stack = _sim_stack()
    stack.perceive(scene.frame(3)[0])
    res = stack.perceive(scene.frame(1)[0])
    assert not res.valid and "frame.time_s" in res.error and "0.3" in res.error
    carried = stack.carry(scene.frame(1)[0])
    assert not carried.valid and "frame.time_s" in carried.error


def test_a_partly_outside_box_is_clipped_not_refused():
    res = _image_stack(ImageDetector(box=(1200.0, 300.0, 1500.0, 700.0))).perceive(_frame(image=_image()))
    assert res.valid


@pytest.mark.parametrize("junk", [None, "frame", (1.0, np.zeros((3, 3)))])
def test_a_non_frame_is_a_programming_error(junk):
    stack = _sim_stack()
    with pytest.raises(InputError, match=r"^frame: "):
        stack.perceive(junk)
    with pytest.raises(InputError, match=r"^frame: "):
        stack.carry(junk)


def test_carry_of_an_empty_cloud_is_invalid():
    res = _sim_stack().carry(_frame(points_xyz=np.zeros((0, 3))))
    assert not res.valid and "frame.points_xyz" in res.error
