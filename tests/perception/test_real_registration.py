"""Registration on real frames (issue 11, "Real data"): labelled 2D boxes registered in the LiDAR cloud land
on the labelled 3D centres; the lidar detector finds the labelled people; perception-check reports it."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from g2nav_safe.errors import G2NavError
from g2nav_safe.perception import datasets
from g2nav_safe.perception.check import registration_check

pytest.importorskip("open3d", reason="registration clusters with open3d (the perception extra)")

#: the issue's bars: ground-plane error to the labelled centre [m]
MEDIAN_BAR_M = 0.3
P90_BAR_M = 0.8
NUSCENES_CAMERAS = ("CAM_FRONT", "CAM_FRONT_LEFT", "CAM_FRONT_RIGHT", "CAM_BACK", "CAM_BACK_LEFT", "CAM_BACK_RIGHT")


def _data(name: str, marker: str) -> Path:
    from g2nav_safe.sim.replay import default_data_dir

    try:
        path = default_data_dir() / name
    except G2NavError as exc:
        pytest.skip(f"shared data not found: {exc}")
    if not (path / marker).exists():
        pytest.skip(f"{name} not found at {path}")
    return path


@pytest.fixture(scope="module")
def kitti_dir() -> Path:
    return _data("kitti_sample", "training/label_2")


@pytest.fixture(scope="module")
def nuscenes_dir() -> Path:
    return _data("nuscenes_sample", "info.derived.json")


@pytest.fixture(scope="module")
def kitti_report(kitti_dir):
    return registration_check(datasets.load_kitti(kitti_dir), hog=False)


@pytest.fixture(scope="module")
def nuscenes_report(nuscenes_dir):
    return registration_check(datasets.load_nuscenes(nuscenes_dir), hog=False)


def _meets_bars(stats) -> None:
    assert stats.n > 0 and stats.n_missing == 0, stats
    assert stats.median_error_m <= MEDIAN_BAR_M, stats
    assert stats.p90_error_m <= P90_BAR_M, stats


#: measured (docs/perception.md): 8 of the 9 pedestrians of the six nuScenes cameras register within 0.76 m, but
#: the one in CAM_FRONT_LEFT (17.6 m, partly hidden: 6 of its points in the box) loses to a background cluster
#: 2.7 m behind it, and with 9 boxes the 90th percentile reaches into that one (1.13 m). strict: the mark fails
#: once the bar is met.
PARTLY_HIDDEN = pytest.mark.xfail(strict=True, reason="nuScenes CAM_FRONT_LEFT: a partly hidden pedestrian "
                                                      "registers on the background; see PARTLY_HIDDEN")


@pytest.mark.parametrize("kind", ["Pedestrian", "Car"])
def test_kitti_unoccluded_boxes_register_onto_their_labelled_centres(kitti_report, kind):
    _meets_bars(kitti_report.registration[kind])


def test_kitti_report_names_every_label_in_scope(kitti_report):
    # the sample's only cyclist is occluded (state 3, 46 m): the row is there, empty, not left out
    assert set(kitti_report.registration) == {"Pedestrian", "Cyclist", "Car"}
    assert kitti_report.registration["Cyclist"].n == 0
    assert math.isnan(kitti_report.registration["Cyclist"].median_error_m)
    assert kitti_report.registration_occluded_1 == {}  # none in the sample
    assert kitti_report.registration["Pedestrian"].n == 2 and kitti_report.registration["Car"].n == 5


def test_nuscenes_front_camera_pedestrians_register_onto_their_centres(nuscenes_report):
    _meets_bars(nuscenes_report.registration["pedestrian"])


def test_nuscenes_scope_is_the_pedestrians_with_five_points(nuscenes_dir, nuscenes_report):
    assert nuscenes_report.registration["pedestrian"].n == 1  # CAM_FRONT holds one pedestrian with >= 5 points
    samples = [next(datasets.load_nuscenes(nuscenes_dir, camera)) for camera in NUSCENES_CAMERAS]
    assert registration_check(samples, lidar=False, hog=False).registration["pedestrian"].n == 9


@PARTLY_HIDDEN
def test_nuscenes_pedestrians_of_all_six_cameras_register_onto_their_centres(nuscenes_dir):
    samples = [next(datasets.load_nuscenes(nuscenes_dir, camera)) for camera in NUSCENES_CAMERAS]
    report = registration_check(samples, lidar=False, hog=False)
    _meets_bars(report.registration["pedestrian"])


def test_lidar_detector_finds_the_labelled_people(kitti_report, nuscenes_report):
    # measured (docs/perception.md): KITTI 1/1 pedestrian and 1/1 car within 20 m; nuScenes 5/8 pedestrians within
    # 20 m with 5 of 10 person detections true; asserted one detection below that
    assert kitti_report.lidar["Pedestrian"].n_labels == 1 and kitti_report.lidar["Pedestrian"].n_matched == 1
    assert kitti_report.lidar["Car"].n_labels == 1
    nus = nuscenes_report.lidar["pedestrian"]
    assert nus.n_labels == 8 and nus.n_matched >= 4
    person = nuscenes_report.lidar_precision["person"]
    assert person.n_true >= 4 and person.precision >= 0.4


def test_hog_recall_on_kitti_pedestrians_is_reported(kitti_dir):
    from g2nav_safe.perception.detectors import available_detectors

    if "hog" not in available_detectors():
        pytest.skip("the hog detector is not available on this installation")
    report = registration_check(datasets.load_kitti(kitti_dir), lidar=False)
    assert report.hog is not None and report.hog.n_labels == 2
    assert 0 <= report.hog.n_matched <= 2 and report.hog.n_true == report.hog.n_matched


def _frame_with_calib(kitti_dir: Path, dest: Path, yaw_deg: float) -> Path:
    """Frame 000000 copied with its Velodyne -> camera rotation turned by ``yaw_deg`` about the camera's y axis."""
    root = dest / "training"
    for sub, ext in (("image_2", "png"), ("velodyne", "bin"), ("calib", "txt"), ("label_2", "txt")):
        (root / sub).mkdir(parents=True)
        shutil.copy(kitti_dir / "training" / sub / f"000000.{ext}", root / sub / f"000000.{ext}")
    path = root / "calib" / "000000.txt"
    lines = path.read_text().splitlines()
    for k, line in enumerate(lines):
        if line.startswith("Tr_velo_to_cam:"):
            tr = np.array([float(v) for v in line.split()[1:]]).reshape(3, 4)
            a = math.radians(yaw_deg)
            turn = np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])
            tr = turn @ tr
            lines[k] = "Tr_velo_to_cam: " + " ".join(f"{v:.12e}" for v in tr.ravel())
    path.write_text("\n".join(lines) + "\n")
    return dest


def test_a_wrong_calibration_shows_in_the_errors(kitti_dir, tmp_path):
    good = registration_check(datasets.load_kitti(kitti_dir, ["000000"]), lidar=False, hog=False)
    bad_dir = _frame_with_calib(kitti_dir, tmp_path, yaw_deg=4.0)
    bad = registration_check(datasets.load_kitti(bad_dir), lidar=False, hog=False)
    assert good.registration["Pedestrian"].median_error_m <= MEDIAN_BAR_M
    # the labels move with the calib too (they are in camera coordinates): the error is the cluster missing
    assert bad.registration["Pedestrian"].median_error_m > 2 * MEDIAN_BAR_M


def test_perception_check_writes_the_statistics_per_label(kitti_dir, tmp_path, capsys):
    from g2nav_safe.cli import main

    out = tmp_path / "check.json"
    assert main(["perception-check", "--kitti", str(kitti_dir), "--json", str(out), "--no-detectors"]) == 0
    text = capsys.readouterr().out
    data = json.loads(out.read_text())
    assert data["dataset"] == "kitti" and data["n_frames"] == 6
    for label in ("Pedestrian", "Car"):
        row = data["registration"][label]
        assert {"n", "median_error_m", "p90_error_m", "n_fallback"} <= set(row)
        assert f"{row['median_error_m']:.2f}" in text and label in text
    assert data["registration"]["Cyclist"]["median_error_m"] is None  # no unoccluded cyclist: null, not NaN


def test_perception_check_on_nuscenes_writes_the_pedestrian_row(nuscenes_dir, tmp_path, capsys):
    from g2nav_safe.cli import main

    out = tmp_path / "check.json"
    assert main(["perception-check", "--nuscenes", str(nuscenes_dir), "--json", str(out), "--no-detectors"]) == 0
    row = json.loads(out.read_text())["registration"]["pedestrian"]
    assert row["n"] == 1 and row["median_error_m"] <= MEDIAN_BAR_M and row["p90_error_m"] <= P90_BAR_M
    assert "pedestrian" in capsys.readouterr().out


def test_progress_bar_only_over_more_than_one_frame(kitti_dir, capsys):
    registration_check(datasets.load_kitti(kitti_dir, ["000000"]), lidar=False, hog=False, progress=True, total=1)
    assert "perception-check" not in capsys.readouterr().err
    registration_check(datasets.load_kitti(kitti_dir, ["000000", "000003"]), lidar=False, hog=False,
                       progress=True, total=2)
    assert "2/2" in capsys.readouterr().err
