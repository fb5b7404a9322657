"""CameraModel: the simulator's camera, KITTI and nuScenes calibrations, projection matrices, bad input."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from g2nav_safe.config import CameraSettings
from g2nav_safe.errors import InputError
from g2nav_safe.perception.camera_model import CameraModel, read_kitti_calib
from g2nav_safe.sim.camera import Camera, CameraSpec
from tests.perception.data import shared_data_dir


@pytest.fixture(scope="module")
def kitti_calibs() -> list[Path]:
    calib = shared_data_dir() / "kitti_sample" / "training" / "calib"
    files = sorted(calib.glob("*.txt"))
    if not files:
        pytest.skip(f"KITTI calib files not found in {calib}")
    return files


def _cloud(seed: int = 0, n: int = 400) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-5.0, 30.0, n), rng.uniform(-15.0, 15.0, n), rng.uniform(-2.0, 3.0, n)])


# ---------------------------------------------------------------------- the simulator's camera


@pytest.mark.parametrize("pitch_rad", [0.0, 0.25, -0.1])
def test_camera_spec_model_projects_like_the_simulated_camera(pitch_rad):
    spec = CameraSpec(pitch_rad=pitch_rad, mount_x_m=0.3, mount_height_m=0.6)
    model, cam = spec.model(), Camera(spec, np.random.default_rng(0))
    pts = _cloud()
    uv_m, depth_m = model.project(pts)
    uv_c, depth_c = cam.project(pts)
    np.testing.assert_allclose(depth_m, depth_c, atol=1e-12)
    np.testing.assert_array_equal(np.isnan(uv_m), np.isnan(uv_c))
    front = depth_c > 0
    assert front.sum() > 100 and (~front).sum() > 20
    np.testing.assert_allclose(uv_m[front], uv_c[front], atol=1e-9)
    np.testing.assert_allclose(model.pixel_rays(uv_m[front]), cam.pixel_rays(uv_c[front]), atol=1e-12)


def test_settings_with_pitch_only_give_the_simulator_rotation():
    spec = CameraSpec(pitch_rad=math.radians(12.0))
    model = CameraModel.from_settings(CameraSettings(pitch_deg=12.0, x_m=spec.mount_x_m, z_m=spec.mount_height_m))
    np.testing.assert_allclose(model.R, spec.rotation, atol=1e-15)
    np.testing.assert_allclose(model.position_robot, spec.position_robot, atol=1e-15)
    np.testing.assert_allclose(model.K, spec.K)


def test_default_settings_are_the_simulator_camera():
    a, b = CameraModel.from_settings(CameraSettings()), CameraSpec().model()
    pts = _cloud(1)
    np.testing.assert_allclose(a.project(pts)[1], b.project(pts)[1])
    assert (a.width_px, a.height_px) == (b.width_px, b.height_px) == (1280, 720)


def test_yaw_turns_the_optical_axis_to_the_left():
    model = CameraModel.from_settings(CameraSettings(yaw_deg=90.0, x_m=0.0, y_m=0.0, z_m=1.0))
    uv, depth = model.project([[0.0, 5.0, 1.0], [5.0, 0.0, 1.0], [0.0, 5.0, 2.0]])
    np.testing.assert_allclose(uv[0], [640.0, 360.0])
    assert depth[0] == pytest.approx(5.0) and depth[1] == pytest.approx(0.0, abs=1e-12)
    assert uv[2, 1] < 360.0  # higher in the world is higher in the image


def test_pitch_down_moves_a_point_on_the_axis_up_the_image():
    level = CameraModel.from_settings(CameraSettings())
    down = CameraModel.from_settings(CameraSettings(pitch_deg=10.0))
    p = [[5.2, 0.0, 0.4]]  # on the level camera's axis
    assert level.project(p)[0][0, 1] == pytest.approx(360.0)
    assert down.project(p)[0][0, 1] < 360.0 - 100.0


def test_roll_half_turn_mirrors_the_image_about_the_principal_point():
    level = CameraModel.from_settings(CameraSettings())
    rolled = CameraModel.from_settings(CameraSettings(roll_deg=180.0))
    pts = np.array([[4.0, 1.0, 1.0], [6.0, -2.0, 0.0]])
    a, b = level.project(pts)[0], rolled.project(pts)[0]
    np.testing.assert_allclose(b, np.column_stack([1280.0 - a[:, 0], 720.0 - a[:, 1]]), atol=1e-9)


def test_rays_through_projected_pixels_point_at_the_points():
    model = CameraModel.from_settings(CameraSettings(yaw_deg=20.0, pitch_deg=5.0, roll_deg=3.0, y_m=0.1))
    pts = _cloud(2)
    uv, depth = model.project(pts)
    front = depth > 0
    rays = model.pixel_rays(uv[front])
    to_pts = pts[front] - model.position_robot
    np.testing.assert_allclose(rays, to_pts / np.linalg.norm(to_pts, axis=1, keepdims=True), atol=1e-9)
    np.testing.assert_allclose(model.point_at_depth(uv[front], depth[front]), pts[front], atol=1e-9)


def test_in_image_is_front_and_inside_the_image():
    model = CameraSpec().model()
    uv = np.array([[0.0, 0.0], [1279.9, 719.9], [1280.0, 10.0], [-0.1, 10.0], [10.0, 720.0], [np.nan, np.nan],
                   [10.0, 10.0]])
    depth = np.array([1.0, 1.0, 1.0, 1.0, 1.0, -1.0, -1.0])
    assert model.in_image(uv, depth).tolist() == [True, True, False, False, False, False, False]


# ---------------------------------------------------------------------- KITTI


def test_kitti_calib_projection_equals_the_kitti_formula(kitti_calibs):
    pts = _cloud(3, 2000)
    for path in kitti_calibs:
        calib = read_kitti_calib(path)
        model = CameraModel.from_kitti_calib(path)
        rect, tr = np.eye(4), np.eye(4)
        rect[:3, :3] = calib.R0_rect
        tr[:3, :] = calib.Tr_velo_to_cam
        h = (calib.P2 @ rect @ tr @ np.column_stack([pts, np.ones(len(pts))]).T).T
        uv, depth = model.project(pts)
        front = h[:, 2] > 0
        assert front.sum() > 500
        np.testing.assert_allclose(depth, h[:, 2], atol=1e-9)
        np.testing.assert_allclose(uv[front], h[front, :2] / h[front, 2:], atol=1e-6)
        assert np.isnan(uv[~front]).all()
        # the colour camera sits just ahead of the Velodyne and below it
        assert 0.2 < model.position_robot[0] < 0.4 and -0.2 < model.position_robot[2] < 0.0


def test_kitti_calib_from_settings_uses_the_file_and_the_image_size(kitti_calibs):
    model = CameraModel.from_settings(CameraSettings(kitti_calib=str(kitti_calibs[0]), width_px=1224,
                                                     height_px=370))
    ref = CameraModel.from_kitti_calib(kitti_calibs[0], 1224, 370)
    np.testing.assert_allclose(model.P, ref.P)
    assert (model.width_px, model.height_px) == (1224, 370)


def _write_calib(tmp_path: Path, kitti_calibs: list[Path], edit) -> Path:
    lines = kitti_calibs[0].read_text().splitlines()
    out = tmp_path / "bad.txt"
    out.write_text("\n".join(edit(lines)) + "\n")
    return out


@pytest.mark.parametrize(("edit", "names"), [
    (lambda ls: [x for x in ls if not x.startswith("R0_rect")], ["missing R0_rect"]),
    (lambda ls: [x + " 1.0" if x.startswith("P2") else x for x in ls], ["line 3", "P2", "12 numbers", "got 13"]),
    (lambda ls: [x.replace("9.999128000000e-01", "abc") if x.startswith("R0_rect") else x for x in ls],
     ["line 5", "R0_rect", "not a number"]),
    (lambda ls: [x.replace("9.999128000000e-01", "nan") if x.startswith("R0_rect") else x for x in ls],
     ["R0_rect", "finite"]),
    (lambda ls: ["R0_rect: " + " ".join(["0"] * 9) if x.startswith("R0_rect") else x for x in ls],
     ["R0_rect", "non-singular"]),
])
def test_malformed_kitti_calib_names_the_file_the_key_and_what_was_expected(tmp_path, kitti_calibs, edit, names):
    bad = _write_calib(tmp_path, kitti_calibs, edit)
    with pytest.raises(InputError) as info:
        CameraModel.from_kitti_calib(bad)
    msg = str(info.value)
    assert str(bad) in msg
    for name in names:
        assert name in msg


def test_missing_calib_file_is_an_input_error(tmp_path):
    with pytest.raises(InputError, match="nothing.txt"):
        read_kitti_calib(tmp_path / "nothing.txt")


def test_non_rotation_extrinsics_in_a_calib_are_rejected(tmp_path, kitti_calibs):
    bad = _write_calib(tmp_path, kitti_calibs, lambda ls: [
        "Tr_velo_to_cam: 2 0 0 0 0 2 0 0 0 0 2 0" if x.startswith("Tr_velo_to_cam") else x for x in ls])
    with pytest.raises(InputError, match="rotation"):
        CameraModel.from_kitti_calib(bad)


# ---------------------------------------------------------------------- projection matrices, nuScenes


def test_a_general_projection_matrix_is_decomposed_to_the_same_projection():
    rng = np.random.default_rng(4)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q if np.linalg.det(q) > 0 else -q
    K = np.array([[800.0, 0.5, 600.0], [0.0, 780.0, 200.0], [0.0, 0.0, 1.0]])
    P = 2.5 * K @ np.column_stack([q, [0.3, -0.2, 1.0]])  # P is defined up to scale
    model = CameraModel.from_projection(P, np.eye(4), 1200, 400)
    pts = _cloud(5)
    h = (P @ np.column_stack([pts, np.ones(len(pts))]).T).T
    uv, depth = model.project(pts)
    front = h[:, 2] > 0
    np.testing.assert_allclose(uv[front], h[front, :2] / h[front, 2:], atol=1e-6)
    np.testing.assert_allclose(depth, h[:, 2] / 2.5, atol=1e-9)
    np.testing.assert_allclose(model.K, K, atol=1e-9)


def test_nuscenes_front_camera_projects_the_lidar_boxes_onto_their_2d_centres():
    path = shared_data_dir() / "nuscenes_sample" / "info.derived.json"
    if not path.is_file():
        pytest.skip(f"nuScenes sample not found at {path}")
    info = json.loads(path.read_text())["data_list"][0]
    cam = info["images"]["CAM_FRONT"]
    model = CameraModel.from_nuscenes(cam["cam2img"], cam["lidar2cam"], 1600, 900)
    centres_2d = np.array([c["center_2d"] for c in info["cam_instances"]["CAM_FRONT"]])
    # LiDAR-frame boxes (x, y, z of the centre, dx, dy, dz, yaw); center_2d is the projected 3D centre
    centres = np.array([b["bbox_3d"][:3] for b in info["instances"]])
    uv, depth = model.project(centres)
    seen = model.in_image(uv, depth)
    assert seen.sum() >= 20
    nearest = np.min(np.linalg.norm(uv[seen][:, None, :] - centres_2d[None, :, :], axis=2), axis=1)
    assert np.median(nearest) < 1.0


# ---------------------------------------------------------------------- bad input


@pytest.mark.parametrize(("kwargs", "field"), [
    ({"K": np.eye(2)}, "camera.K"),
    ({"K": [[100.0, 0, 5], [0, -100.0, 5], [0, 0, 1]]}, "camera.K"),
    ({"K": [[100.0, 0, 5], [0, 100.0, 5], [0, 1, 1]]}, "camera.K"),
    ({"R": 2.0 * np.eye(3)}, "camera.R"),
    ({"R": np.diag([1.0, 1.0, -1.0])}, "camera.R"),
    ({"t": [0.0, np.nan, 0.0]}, "camera.t"),
    ({"t": [0.0, 1.0]}, "camera.t"),
    ({"width_px": 0}, "camera.width_px"),
    ({"height_px": 2.5}, "camera.height_px"),
])
def test_bad_camera_fields_are_named(kwargs, field):
    base = {"K": CameraSpec().K, "R": np.eye(3), "t": np.zeros(3), "width_px": 640, "height_px": 480}
    with pytest.raises(InputError) as info:
        CameraModel(**{**base, **kwargs})
    assert info.value.field == field


def test_bad_points_are_an_input_error():
    model = CameraSpec().model()
    with pytest.raises(InputError, match="points_xyz"):
        model.project(np.zeros((3, 2)))
    with pytest.raises(InputError, match="1 points with NaN"):
        model.project([[1.0, 0.0, 0.0], [np.inf, 0.0, 0.0]])
    with pytest.raises(InputError, match="uv"):
        model.pixel_rays([[np.nan, 1.0]])


def test_from_settings_rejects_other_types():
    with pytest.raises(InputError, match="perception.camera"):
        CameraModel.from_settings(CameraSpec())  # type: ignore[arg-type]


def test_the_model_keeps_its_own_read_only_copies_of_the_matrices():
    K, R, t = CameraSpec().K, np.eye(3), np.zeros(3)
    model = CameraModel(K, R, t, 640, 480)
    K[0, 0], t[0] = 1.0, 5.0
    assert model.K[0, 0] == 640.0 and model.t[0] == 0.0 and K.flags.writeable
    with pytest.raises(ValueError):
        model.R[0, 0] = 2.0
