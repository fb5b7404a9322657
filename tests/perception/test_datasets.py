"""The KITTI and nuScenes loaders on the shipped frames, their ground estimate, and their bad-input errors."""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from g2nav_safe.errors import InputError
from g2nav_safe.perception import datasets
from tests.perception.data import shared_data_dir


@pytest.fixture(scope="module")
def kitti_dir() -> Path:
    path = shared_data_dir() / "kitti_sample"
    if not (path / "training" / "label_2").is_dir():
        pytest.skip(f"KITTI sample not found at {path}")
    return path


@pytest.fixture(scope="module")
def nuscenes_dir() -> Path:
    path = shared_data_dir() / "nuscenes_sample"
    if not (path / "info.derived.json").is_file():
        pytest.skip(f"nuScenes sample not found at {path}")
    return path


@pytest.fixture(scope="module")
def kitti_samples(kitti_dir):
    return list(datasets.load_kitti(kitti_dir))


def _points_in_box(points: np.ndarray, obj: datasets.LabelledObject, yaw: float | None = None) -> int:
    """Points inside an upright box around the label's centre (axis-aligned, grown to its diagonal when no yaw)."""
    half = obj.size_lwh / 2.0
    d = points - obj.centre_xyz
    if yaw is None:
        r = float(np.hypot(half[0], half[1]))
        inside = (np.hypot(d[:, 0], d[:, 1]) <= r) & (np.abs(d[:, 2]) <= half[2])
    else:
        c, s = np.cos(-yaw), np.sin(-yaw)
        x, y = c * d[:, 0] - s * d[:, 1], s * d[:, 0] + c * d[:, 1]
        inside = (np.abs(x) <= half[0]) & (np.abs(y) <= half[1]) & (np.abs(d[:, 2]) <= half[2])
    return int(inside.sum())


def test_kitti_dir_and_its_training_folder_give_the_same_frames(kitti_dir):
    a = [s.name for s in datasets.load_kitti(kitti_dir)]
    b = [s.name for s in datasets.load_kitti(kitti_dir / "training", frame_ids=a)]
    assert a == b == [f"{i:06d}" for i in range(6)]


def test_kitti_labels_centres_project_into_their_boxes(kitti_samples):
    n = 0
    for sample in kitti_samples:
        centres = np.array([o.centre_xyz for o in sample.objects])
        uv, depth = sample.camera.project(centres)
        for obj, (u, v), z in zip(sample.objects, uv, depth, strict=True):
            x0, y0, x1, y1 = obj.box_xyxy
            assert z > 0 and x0 - 2 <= u <= x1 + 2 and y0 - 2 <= v <= y1 + 2, (sample.name, obj.kind)
            n += 1
    assert n == 10  # DontCare rows are skipped


def test_kitti_pedestrian_centre_is_raised_to_mid_height_in_the_velodyne_frame(kitti_samples):
    ped = next(o for o in kitti_samples[0].objects if o.kind == "Pedestrian")
    assert ped.label == "person" and ped.occluded == 0
    # the label's bottom centre is 8.4 m ahead (camera z) and 1.84 m right (camera x); Velodyne: x fwd, y left
    assert ped.centre_xyz[0] == pytest.approx(8.41 + 0.27, abs=0.1)
    assert ped.centre_xyz[1] == pytest.approx(-1.84, abs=0.1)
    # the Velodyne sits 1.73 m above the road: mid-height of a 1.89 m person is about -1.73 + 0.95
    assert ped.centre_xyz[2] == pytest.approx(-1.73 + 1.89 / 2, abs=0.15)
    # the data README counts 376 points in this box (and 70 in 000005's): the converted box holds them
    assert _points_in_box(kitti_samples[0].points_xyz, ped, yaw=ped.yaw_rad) == pytest.approx(376, abs=3)
    far = next(o for o in kitti_samples[5].objects if o.kind == "Pedestrian")
    assert _points_in_box(kitti_samples[5].points_xyz, far, yaw=far.yaw_rad) == pytest.approx(70, abs=3)


def test_kitti_box_heading_is_converted_to_the_velodyne_frame(kitti_samples):
    # frame 000003's car is aligned with the road (rotation_y 1.62 rad): its length runs along the Velodyne's x;
    # the same box turned by 90 degrees holds far fewer of its points
    car = kitti_samples[3].objects[0]
    assert abs(math.cos(car.yaw_rad)) > 0.99
    turned = dataclasses.replace(car, yaw_rad=car.yaw_rad + math.pi / 2)
    pts = kitti_samples[3].points_xyz
    assert _points_in_box(pts, car, yaw=car.yaw_rad) > 2 * _points_in_box(pts, turned, yaw=turned.yaw_rad)


def test_kitti_ground_is_found_below_the_velodyne(kitti_samples):
    for sample in kitti_samples:
        assert sample.ground_z_m == pytest.approx(-1.73, abs=0.1), sample.name
        assert sample.dataset == "kitti" and sample.points_xyz.shape[1] == 3


def test_kitti_image_is_rgb_uint8_of_the_camera_size(kitti_samples):
    img = kitti_samples[0].image()
    assert img.dtype == np.uint8 and img.shape == (kitti_samples[0].camera.height_px,
                                                   kitti_samples[0].camera.width_px, 3)


def test_nuscenes_instances_and_front_camera_boxes(nuscenes_dir):
    sample = next(datasets.load_nuscenes(nuscenes_dir))
    info = json.loads((nuscenes_dir / "info.derived.json").read_text())["data_list"][0]
    assert len(sample.objects) == 69
    peds = [o for o in sample.objects if o.kind == datasets.NUSCENES_PEDESTRIAN]
    assert len(peds) == 30 and all(o.label == "person" for o in peds)
    boxed = [o for o in sample.objects if o.box_xyxy is not None]
    assert len(boxed) == len(info["cam_instances"]["CAM_FRONT"]) == 47  # every camera instance matched
    # the matched 3D centre projects where the camera instance says its centre is (its box may be clipped)
    uv, depth = sample.camera.project(np.array([o.centre_xyz for o in boxed]))
    by_box = {tuple(c["bbox"]): c for c in info["cam_instances"]["CAM_FRONT"]}
    for obj, point, z in zip(boxed, uv, depth, strict=True):
        cam = by_box[obj.box_xyxy]
        assert z == pytest.approx(cam["depth"], abs=0.01)
        np.testing.assert_allclose(point, cam["center_2d"], atol=1.0)


def test_nuscenes_box_centre_is_the_middle_of_its_points(nuscenes_dir):
    sample = next(datasets.load_nuscenes(nuscenes_dir))
    info = json.loads((nuscenes_dir / "info.derived.json").read_text())["data_list"][0]
    for obj, inst in zip(sample.objects, info["instances"], strict=True):
        if obj.kind == "pedestrian" and obj.num_points >= 10:
            # num_lidar_pts counts the points in the labelled box: the box is centred on bbox_3d's z
            assert _points_in_box(sample.points_xyz, obj, yaw=inst["bbox_3d"][6]) >= 0.8 * obj.num_points


def test_ground_estimate_recovers_a_plane_under_clutter():
    pytest.importorskip("open3d", reason="the RANSAC plane is open3d's (the perception extra)")
    rng = np.random.default_rng(3)
    xy = rng.uniform(-30, 30, size=(20000, 2))
    ground = np.column_stack([xy, -1.6 + rng.normal(0, 0.02, len(xy))])
    people = np.column_stack([rng.uniform(4, 6, (800, 2)), rng.uniform(-1.5, 0.2, 800)])
    pit = np.column_stack([rng.uniform(10, 12, (300, 2)), np.full(300, -3.5)])  # a ditch under the low percentile
    cloud = np.vstack([ground, people, pit])
    assert datasets.estimate_ground_z(cloud) == pytest.approx(-1.6, abs=0.03)
    assert np.percentile(cloud[:, 2], 1) < -3.0  # a low percentile alone would have picked the ditch


def test_ground_estimate_needs_points():
    with pytest.raises(InputError, match="points_xyz"):
        datasets.estimate_ground_z(np.zeros((2, 3)))


def test_not_a_kitti_folder_is_named(tmp_path):
    with pytest.raises(InputError) as err:
        list(datasets.load_kitti(tmp_path))
    assert str(tmp_path) in str(err.value) and "image_2" in str(err.value)


def _copy_kitti_frame(kitti_dir: Path, dest: Path, frame: str = "000000") -> Path:
    root = dest / "training"
    for sub, ext in (("image_2", "png"), ("velodyne", "bin"), ("calib", "txt"), ("label_2", "txt")):
        (root / sub).mkdir(parents=True)
        shutil.copy(kitti_dir / "training" / sub / f"{frame}.{ext}", root / sub / f"{frame}.{ext}")
    return root


def test_truncated_velodyne_file_is_named(kitti_dir, tmp_path):
    root = _copy_kitti_frame(kitti_dir, tmp_path)
    path = root / "velodyne" / "000000.bin"
    path.write_bytes(path.read_bytes()[:-6])
    with pytest.raises(InputError) as err:
        list(datasets.load_kitti(tmp_path))
    assert str(path) in str(err.value) and "float32 x 4" in str(err.value)


def test_label_row_with_missing_columns_is_named_with_its_line(kitti_dir, tmp_path):
    root = _copy_kitti_frame(kitti_dir, tmp_path)
    path = root / "label_2" / "000000.txt"
    path.write_text("Pedestrian 0.00 0 -0.20 712.40 143.00 810.73 307.92 1.89 0.48 1.20 1.84 1.47 8.41\n")
    with pytest.raises(InputError) as err:
        list(datasets.load_kitti(tmp_path))
    assert f"{path}:1" in str(err.value) and "15 columns" in str(err.value)


def test_calib_without_its_velodyne_transform_is_refused(kitti_dir, tmp_path):
    root = _copy_kitti_frame(kitti_dir, tmp_path)
    path = root / "calib" / "000000.txt"
    path.write_text("\n".join(line for line in path.read_text().splitlines() if not line.startswith("Tr_velo")))
    with pytest.raises(InputError, match="Tr_velo_to_cam"):
        list(datasets.load_kitti(tmp_path))


def test_nuscenes_folder_without_info_is_named(tmp_path):
    with pytest.raises(InputError) as err:
        list(datasets.load_nuscenes(tmp_path))
    assert str(tmp_path) in str(err.value) and "info.derived.json" in str(err.value)


def test_nuscenes_unknown_camera_is_named(nuscenes_dir):
    with pytest.raises(InputError, match="CAM_NOPE"):
        list(datasets.load_nuscenes(nuscenes_dir, camera="CAM_NOPE"))


def test_perception_check_on_a_bad_dir_is_one_line_and_exit_2(tmp_path, capsys):
    from g2nav_safe.cli import main

    assert main(["perception-check", "--kitti", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and str(tmp_path) in err[0]
    assert main(["perception-check", "--nuscenes", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "info.derived.json" in err[0]
