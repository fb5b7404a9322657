"""Depth registration: simulated people in front of a wall, wrong depth hints, re-registration, the pinhole
fallback, boxes that cannot be registered, a real KITTI pedestrian, bad input."""

from __future__ import annotations

import dataclasses
import math
import sys

import numpy as np
import pytest

from g2nav_safe.config import RegistrationSettings
from g2nav_safe.errors import G2NavError, InputError, MissingDependency
from g2nav_safe.perception.camera_model import CameraModel
from g2nav_safe.perception.registration import (
    ProjectedCloud,
    Registrar,
    bench_registration_case,
    cluster_dbscan,
    completed_centre,
)
from g2nav_safe.perception.types import Detection
from g2nav_safe.sim.camera import Camera, CameraSpec
from g2nav_safe.sim.lidar import HIT_STATIC, Lidar, LidarSpec
from g2nav_safe.sim.shapes import DynamicShapes
from g2nav_safe.sim.world import Segment, World
from g2nav_safe.types import Pose2D

PERSON_XY = (3.5, 0.3)
WALL_X = 7.0
SPEC = CameraSpec(pixel_noise_px=0.0)


def _person(xy=PERSON_XY, radius=0.25, height=1.7) -> DynamicShapes:
    return DynamicShapes(np.array([xy], dtype=float), np.array([radius]), np.array([[0.0, height]]), np.zeros((1, 2)),
                         ("person",), ("person",), np.array([0]))


def _scene(xy=PERSON_XY, lidar: LidarSpec | None = None):
    """A person in front of a wall, scanned by the simulated 3D LiDAR and seen by the simulated camera."""
    world = World([Segment((WALL_X, -4.0), (WALL_X, 4.0))])
    shapes = _person(xy)
    pose = Pose2D(0.0, 0.0, 0.0)
    scan = Lidar(lidar or LidarSpec(non_repetitive=False), np.random.default_rng(0)).scan(world, pose, shapes)
    (box,) = Camera(SPEC, np.random.default_rng(0)).observe(world, pose, shapes)
    return scan, box.detection


@pytest.fixture(scope="module")
def scene():
    scan, det = _scene()
    reg = Registrar(SPEC.model())
    return reg, scan, det, reg.project(scan.points_xyz)


def _loose(det: Detection, factor: float = 0.6, depth_m: float | None = None) -> Detection:
    """The box widened by ``factor`` of its width on each side (a loose detector box: wall on both sides)."""
    x0, y0, x1, y1 = det.box_xyxy
    w = x1 - x0
    return Detection((x0 - factor * w, y0, x1 + factor * w, y1), det.label, depth_m=depth_m)


def test_a_person_box_registers_on_the_person_points(scene):
    reg, scan, det, projected = scene
    r = reg.register_one(projected, det, 0)
    obs = r.observation
    assert obs is not None and obs.source == "cluster" and not r.fallback
    assert np.hypot(*(obs.position - PERSON_XY)) <= 0.15
    assert len(obs.point_indices) >= 50 and (scan.hit[obs.point_indices] == 0).all()
    # the box shrink cuts the top 10 % off the crop: the height is that of the points kept
    assert 0.1 <= obs.radius_m <= 0.4 and 1.7 * 0.8 <= obs.height_m <= 1.75
    assert obs.detection_index == 0 and obs.box_xyxy == det.box_xyxy and obs.label == "person"


def test_surface_completion_moves_the_position_from_the_visible_side_to_the_centre(scene):
    reg, _, det, projected = scene
    near = Registrar(SPEC.model(), RegistrationSettings(surface_completion=False)).register_one(projected, det)
    full = reg.register_one(projected, det)
    err_near = np.hypot(*(near.observation.position - PERSON_XY))
    err_full = np.hypot(*(full.observation.position - PERSON_XY))
    assert err_full < 0.6 * err_near  # the median of the visible half lies ~0.7 r in front of the centre


def test_without_a_depth_hint_the_person_wins_over_the_wall_behind(scene):
    reg, scan, det, projected = scene
    r = reg.register_one(projected, _loose(det), 0)
    crop_hits = set(scan.hit[r.observation.point_indices].tolist())
    assert r.n_clusters >= 2  # the wall is in the window too
    assert crop_hits == {0} and np.hypot(*(r.observation.position - PERSON_XY)) <= 0.15


def test_a_wrong_depth_hint_picks_the_wall_and_reregistration_without_it_finds_the_person(scene):
    reg, scan, det, projected = scene
    wrong = _loose(det, depth_m=WALL_X - SPEC.mount_x_m)
    first = reg.register_one(projected, wrong, 3)
    assert first.observation is not None and (scan.hit[first.observation.point_indices] == HIT_STATIC).all()
    assert first.observation.position[0] == pytest.approx(WALL_X, abs=0.3)
    assert first.depth_m == pytest.approx(WALL_X - SPEC.mount_x_m, abs=0.3)
    # the person's shadow splits the wall in two: exclude one piece, then the other
    second = reg.register_one(projected, wrong, 3, exclude_xy=[first.observation.position])
    assert (scan.hit[second.observation.point_indices] == HIT_STATIC).all()
    assert abs(second.observation.position[1] - first.observation.position[1]) > 0.5
    third = reg.register_one(projected, wrong, 3,
                             exclude_xy=[first.observation.position, second.observation.position])
    assert (scan.hit[third.observation.point_indices] == 0).all()
    assert np.hypot(*(third.observation.position - PERSON_XY)) <= 0.15
    assert third.n_crop_points < first.n_crop_points


def test_excluding_the_person_returns_the_wall(scene):
    reg, scan, det, projected = scene
    r = reg.register_one(projected, _loose(det), 0, exclude_xy=[PERSON_XY])
    assert (scan.hit[r.observation.point_indices] == HIT_STATIC).all()
    assert r.observation.position[0] == pytest.approx(WALL_X, abs=0.3)


def test_too_few_points_fall_back_to_the_pinhole_range_of_a_person():
    scan, det = _scene(xy=(6.0, -0.5))
    reg = Registrar(SPEC.model())
    person = np.flatnonzero(scan.hit == 0)
    keep = person[np.argsort(np.abs(scan.points_xyz[person, 2] - 0.85))[:3]]  # three mid-height points
    r = reg.register(scan.points_xyz[keep], [det])[0]
    obs = r.observation
    assert r.fallback and obs.source == "pinhole" and len(obs.point_indices) == 0 and obs.height_m is None
    assert r.n_crop_points == 3 and "min_points" in r.reason
    true_range = math.hypot(6.0 - SPEC.mount_x_m, -0.5)
    assert np.hypot(*(obs.position - SPEC.position_robot[:2])) == pytest.approx(true_range, rel=0.10)
    assert np.hypot(*(obs.position - (6.0, -0.5))) <= 0.1 * true_range


def test_an_empty_cloud_registers_every_box_by_the_pinhole_range(scene):
    reg, _, det, _ = scene
    out = reg.register(np.zeros((0, 3)), [det, _loose(det)])
    assert [r.detection_index for r in out] == [0, 1]
    assert all(r.fallback and r.observation.source == "pinhole" for r in out)


def test_the_pinhole_range_follows_the_label_prior_height(scene):
    reg, _, det, _ = scene
    taller = Registrar(SPEC.model(), label_heights={"person": 3.4})
    assert taller.pinhole_depth_m(det) == pytest.approx(2.0 * reg.pinhole_depth_m(det))
    dog = dataclasses.replace(det, label="dog")
    assert reg.pinhole_depth_m(dog) == pytest.approx(reg.pinhole_depth_m(det) * 0.6 / 1.7)
    unknown = dataclasses.replace(det, label="thing")
    assert reg.pinhole_depth_m(unknown) == pytest.approx(reg.pinhole_depth_m(det) / 1.7)  # default 1 m


@pytest.mark.parametrize(("box", "why"), [
    ((100.0, 100.0, 100.0, 300.0), "degenerate"),
    ((100.0, 100.0, 300.0, 100.5), "degenerate"),
    ((1300.0, 100.0, 1400.0, 300.0), "outside"),
    ((-300.0, -200.0, -100.0, -10.0), "outside"),
])
def test_a_degenerate_box_or_one_outside_the_image_gives_no_observation(scene, box, why):
    reg, _, _, projected = scene
    r = reg.register_one(projected, Detection(box, "person"), 5)
    assert r.observation is None and why in r.reason and r.detection_index == 5


def test_a_box_partly_outside_the_image_is_cropped_to_it(scene):
    reg, scan, det, projected = scene
    x0, y0, x1, y1 = det.box_xyxy
    r = reg.register_one(projected, Detection((x0, y0 - 2000.0, x1, y1), "person"))
    assert r.observation is not None and (scan.hit[r.observation.point_indices] == 0).all()


def test_register_keeps_the_order_and_reuses_the_projection(scene):
    reg, scan, det, projected = scene
    dets = [_loose(det, depth_m=WALL_X - SPEC.mount_x_m), det, Detection((0.0, 0.0, 0.0, 10.0), "bag")]
    out = reg.register(scan.points_xyz, dets, projected)
    assert [r.detection_index for r in out] == [0, 1, 2]
    assert out[0].observation.position[0] > 6.0 and out[1].observation.position[0] < 4.0
    assert out[2].observation is None
    with pytest.raises(InputError, match="projected"):
        reg.register(scan.points_xyz[:10], dets, projected)


def test_the_projected_cloud_keeps_only_usable_points(scene):
    _, scan, _, projected = scene
    assert isinstance(projected, ProjectedCloud) and len(projected) == len(scan.points_xyz)
    usable = projected.points_xyz[projected.usable]
    assert (usable[:, 2] > 0.15).all()  # the ground is not registered
    assert not projected.usable[scan.hit == -2].any()
    assert (projected.depth[projected.usable] > 0).all()
    far = Registrar(SPEC.model(), RegistrationSettings(max_range_m=5.0)).project(scan.points_xyz)
    assert not far.usable[scan.hit == HIT_STATIC].any() and far.usable[scan.hit == 0].any()


def test_completed_centre_of_a_cylinder_and_of_a_car_seen_from_behind():
    rng = np.random.default_rng(0)
    a = rng.uniform(-0.5 * math.pi, 0.5 * math.pi, 300) + math.pi  # the side facing a viewer at the origin
    cyl = np.column_stack([5.0 + 0.3 * np.cos(a), 0.3 * np.sin(a)])
    assert np.hypot(*(np.median(cyl, axis=0) - (5.0, 0.0))) > 0.15
    assert np.hypot(*(completed_centre(cyl, np.zeros(2), "person") - (5.0, 0.0))) < 0.05
    rear = np.column_stack([np.full(100, 20.0), rng.uniform(-0.9, 0.9, 100)])  # a car's rear face
    np.testing.assert_allclose(completed_centre(rear, np.zeros(2), "car"), (22.1, 0.0), atol=0.1)
    side = np.column_stack([np.full(100, 19.1), rng.uniform(-2.1, 2.1, 100)])  # a car crossing: its side
    np.testing.assert_allclose(completed_centre(side, np.zeros(2), "car"), (20.0, 0.0), atol=0.15)


def test_bench_case_registers_every_person_as_a_cluster():
    reg, points, dets = bench_registration_case(n_points=20000, n_boxes=10, seed=1)
    assert points.shape == (20000, 3) and len(dets) == 10
    out = reg.register(points, dets)
    assert all(r.observation is not None and r.observation.source == "cluster" for r in out)
    for r in out:
        p = points[r.observation.point_indices]
        assert p[:, 0].max() < 14.0  # person points, not the wall at 15 m
        assert 1.7 * 0.8 <= r.observation.height_m <= 1.75 and r.observation.radius_m < 0.4
    with pytest.raises(InputError, match="n_points"):
        bench_registration_case(n_points=5, n_boxes=10)


def test_the_counted_voxels_of_a_crop_are_the_sorted_ones(monkeypatch):
    # _cluster_crop finds a small crop's voxels by counting its box of cells: labels exactly as with np.unique
    from g2nav_safe.perception import registration

    reg, points, dets = bench_registration_case(n_points=20000, n_boxes=10, seed=2)
    projected = reg.project(points)
    crops = []
    for d in dets:
        x0, y0, x1, y1 = d.box_xyxy
        inside = ((projected.u_usable >= x0) & (projected.u_usable <= x1) & (projected.v_usable >= y0)
                  & (projected.v_usable <= y1))
        crops.append(points[projected.index[inside]])
    crops.append(points[projected.index])   # the whole view: many cells, the sorting path either way
    assert all(len(c) > registration.VOXEL_ABOVE for c in crops)
    for eps in (0.3, 0.45):
        monkeypatch.setattr(registration, "_DENSE_CELLS_PER_POINT", 10**9)
        counted = [registration._cluster_crop(c, eps, 4) for c in crops]
        monkeypatch.setattr(registration, "_DENSE_CELLS_PER_POINT", 0)
        sorted_ = [registration._cluster_crop(c, eps, 4) for c in crops]
        for a, b in zip(counted, sorted_, strict=True):
            np.testing.assert_array_equal(a, b)
        assert sum(int(a.max()) >= 1 for a in counted) >= 2   # crops with a person and the wall: two clusters
    reference = reg.register(points, dets)   # every crop by sorting
    monkeypatch.setattr(registration, "_DENSE_CELLS_PER_POINT", 16)
    for r, ref in zip(reg.register(points, dets), reference, strict=True):
        np.testing.assert_array_equal(r.observation.point_indices, ref.observation.point_indices)
        np.testing.assert_array_equal(r.observation.position, ref.observation.position)


def test_missing_open3d_names_the_perception_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "open3d", None)  # import open3d -> ImportError
    with pytest.raises(MissingDependency, match=r"g2nav-safe\[perception\]"):
        cluster_dbscan(np.zeros((10, 3)), 0.3, 4)


def test_bad_input_is_named(scene):
    reg, scan, det, projected = scene
    with pytest.raises(InputError, match="points_xyz"):
        reg.project(np.full((5, 3), np.nan))
    with pytest.raises(InputError, match="points_xyz"):
        reg.project(np.zeros((5, 2)))
    with pytest.raises(InputError, match=r"detections\[1\]"):
        reg.register(scan.points_xyz, [det, "box"], projected)  # type: ignore[list-item]
    with pytest.raises(InputError, match="exclude_xy"):
        reg.register_one(projected, det, exclude_xy=[[np.nan, 0.0]])
    with pytest.raises(InputError, match="exclude_xy"):
        reg.register_one(projected, det, exclude_xy=[1.0, 2.0, 3.0])
    with pytest.raises(InputError, match=r"label_heights\['person'\]"):
        Registrar(SPEC.model(), label_heights={"person": -1.0})
    with pytest.raises(InputError, match="camera"):
        Registrar(SPEC)  # type: ignore[arg-type]


# ---------------------------------------------------------------------- a real frame


def _kitti_frame(frame: str):
    from g2nav_safe.sim.replay import default_data_dir

    try:
        root = default_data_dir() / "kitti_sample" / "training"
    except G2NavError as exc:
        pytest.skip(f"shared data not found: {exc}")
    if not (root / "velodyne" / f"{frame}.bin").is_file():
        pytest.skip(f"KITTI frame {frame} not found in {root}")
    return root


@pytest.mark.parametrize(("frame", "width", "height"), [("000000", 1224, 370), ("000005", 1242, 375)])
def test_a_labelled_kitti_pedestrian_registers_near_its_labelled_centre(frame, width, height):
    root = _kitti_frame(frame)
    camera = CameraModel.from_kitti_calib(root / "calib" / f"{frame}.txt", width, height)
    points = np.fromfile(root / "velodyne" / f"{frame}.bin", np.float32).reshape(-1, 4)[:, :3].astype(float)
    row = next(line.split() for line in (root / "label_2" / f"{frame}.txt").read_text().splitlines()
               if line.startswith("Pedestrian"))
    box = tuple(float(v) for v in row[4:8])
    h = float(row[8])
    x, y, z = (float(v) for v in row[11:14])
    # the label's bottom centre (rectified camera frame) raised to mid-height, in the Velodyne frame
    from g2nav_safe.perception.camera_model import read_kitti_calib

    calib = read_kitti_calib(root / "calib" / f"{frame}.txt")
    tr = np.eye(4)
    tr[:3, :] = calib.Tr_velo_to_cam
    rect = np.eye(4)
    rect[:3, :3] = calib.R0_rect
    centre = (np.linalg.inv(rect @ tr) @ [x, y - h / 2.0, z, 1.0])[:2]
    reg = Registrar(camera, RegistrationSettings(ground_z_m=-1.73, max_range_m=80.0))
    (r,) = reg.register(points, [Detection(box, "person")])
    assert r.observation is not None and r.observation.source == "cluster"
    assert np.hypot(*(r.observation.position - centre)) <= 0.3
