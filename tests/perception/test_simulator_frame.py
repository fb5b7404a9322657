"""The simulator's side of the seam: Simulation.sense gives a perception SensorFrame with SimTruth, and
run_episode calls the perception named by RunOptions.perception."""

from __future__ import annotations

import numpy as np
import pytest

from g2nav_safe.config import StackSettings
from g2nav_safe.perception import PerceptionNotFound, SensorFrame, make_perception
from g2nav_safe.perception.types import Detection
from g2nav_safe.sim.camera import CameraSpec
from g2nav_safe.sim.runner import RunOptions, SimTruth, Simulation, run_episode
from g2nav_safe.sim.scenarios import build_scenario


def test_sense_gives_a_stamped_perception_frame_with_the_simulator_truth():
    sc = build_scenario("crossing", seed=1)
    sim = Simulation(sc, StackSettings(), RunOptions(seed=1, camera=CameraSpec()))
    frame = sim.sense()
    assert isinstance(frame, SensorFrame) and isinstance(frame.truth, SimTruth)
    t = sim.time_s
    assert frame.time_s == frame.points_stamp_s == frame.odom_stamp_s == frame.image_stamp_s == t
    assert frame.pose == sim.robot.odometry()[0] and frame.truth.pose == sim.robot.pose
    assert frame.truth.lidar.points_xyz is frame.points_xyz or np.array_equal(frame.truth.lidar.points_xyz,
                                                                             frame.points_xyz)
    assert frame.truth.hit.shape == (len(frame.points_xyz),)
    # the detections are the camera boxes' Detection part; the ground truth stays in the truth
    assert all(isinstance(d, Detection) for d in frame.detections)
    assert frame.detections == tuple(b.detection for b in frame.truth.boxes)


def test_without_a_camera_there_is_no_image_stamp_and_no_detections():
    sim = Simulation(build_scenario("crossing", seed=0), StackSettings(), RunOptions())
    frame = sim.sense()
    assert frame.image_stamp_s is None and frame.detections == () and frame.truth.boxes == ()


def test_ground_truth_perception_reads_the_simulator_truth():
    sc = build_scenario("car-park", seed=0)  # has untraversable ground: a mask is given
    settings = StackSettings()
    sim = Simulation(sc, settings, RunOptions())
    frame = sim.sense()
    res = make_perception("ground-truth", settings, rng=0).perceive(frame)
    assert res.cloud is not None and len(res.cloud) == len(frame.points_xyz)
    assert res.traversable is not None
    ref = sim.traversable_mask(settings.costmap.size_m, settings.costmap.resolution_m)
    np.testing.assert_array_equal(res.traversable.mask, ref.mask)
    # a person's points are registered only if that person is tracked
    tracked = {o.object_id for o in res.objects}
    owners = frame.truth.shapes.owner
    hit = frame.truth.hit
    for j in np.flatnonzero(hit >= 0):
        assert res.cloud.registered[j] == (int(owners[hit[j]]) in tracked
                                           and frame.truth.shapes.kind[hit[j]] == "person")


def test_open_ground_gives_no_traversable_mask():
    sim = Simulation(build_scenario("crossing", seed=0), StackSettings(), RunOptions())
    assert make_perception("ground-truth").perceive(sim.sense()).traversable is None


def test_an_unknown_perception_option_is_refused_before_the_episode():
    sc = build_scenario("crossing", seed=0)
    with pytest.raises(PerceptionNotFound, match=r"^RunOptions.perception: unknown perception 'radar'; "
                                                 r"available: ground-truth"):
        run_episode(sc, options=RunOptions(perception="radar", max_time_s=0.2))


def test_run_takes_perception_from_the_registry(capsys):
    from g2nav_safe.cli import build_parser
    from g2nav_safe.sim.runner import RUN_PERCEPTION

    assert (build_parser().parse_args(["run"]).perception or "ground-truth") == RUN_PERCEPTION
    assert build_parser().parse_args(["table"]).perception is None  # tables: the library default
    assert build_parser().parse_args(["run", "--perception", "ground-truth"]).perception == "ground-truth"
    with pytest.raises(SystemExit) as exit_:
        build_parser().parse_args(["run", "--perception", "radar"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "--perception" in err and "radar" in err and "ground-truth" in err
