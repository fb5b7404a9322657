"""Real labelled LiDAR + camera frames: the KITTI object layout and an mmdetection3d nuScenes info file.

A :class:`Sample` is one frame as perception sees it: the cloud in the LiDAR frame (which
plays the robot frame: z up), the camera model of the labelled camera, the labelled
objects (2D box and 3D centre in the same LiDAR frame) and the frame's ground height.

KITTI (``DIR/training/{image_2,velodyne,calib,label_2}/NNNNNN.*``, or ``DIR`` the
``training`` folder itself): velodyne ``.bin`` (float32 x 4), ``calib/*.txt`` (``P2``,
``R0_rect``, ``Tr_velo_to_cam``), ``label_2/*.txt`` (15 columns; the 3D location is the
bottom centre of the box in rectified camera coordinates: it is mapped to the Velodyne
frame with ``(R0_rect . Tr_velo_to_cam)^-1`` and raised by half the box height).

nuScenes (``DIR/info.derived.json``, the mmdetection3d info file as JSON): per camera
``cam2img`` and ``lidar2cam``; ``instances`` with ``bbox_3d`` (x, y, z, dx, dy, dz, yaw;
LiDAR frame, the box's centre), ``bbox_label_3d``, ``num_lidar_pts``; ``cam_instances``
per camera with 2D boxes. A camera instance carries no id of its 3D instance, but its
``bbox_3d`` is the 3D instance's box moved into the camera frame; each one is matched
to the 3D instance whose centre, moved by ``lidar2cam``, is nearest (within 0.05 m).

Ground height (:func:`estimate_ground_z`): a RANSAC plane (open3d ``segment_plane``,
fixed seed) through the low points within 40 m, evaluated below the sensor. A plane
rather than a low percentile because a percentile of a sloped or kerbed scene lands
on whatever is lowest (a ditch, the road behind a kerb); the plane is refused unless
it is close to horizontal, and the 5th percentile of the low points is the fallback.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from g2nav_safe.errors import InputError, MissingDependency

logger = logging.getLogger(__name__)

__all__ = ["KITTI_LABELS", "NUSCENES_PEDESTRIAN", "LabelledObject", "Sample", "estimate_ground_z",
           "kitti_cam_from_velo", "kitti_frame_ids", "kitti_root", "load_kitti", "load_kitti_frame",
           "load_nuscenes", "nuscenes_frame_count", "read_image", "read_kitti_labels", "read_velodyne_bin"]

#: KITTI label type -> the detector label registration is asked for
KITTI_LABELS = {"Pedestrian": "person", "Person_sitting": "person", "Cyclist": "cyclist", "Car": "car",
                "Van": "car", "Truck": "car", "Tram": "car", "Misc": "object"}
#: the pedestrian category of the nuScenes info file (``metainfo.categories``)
NUSCENES_PEDESTRIAN = "pedestrian"
#: nuScenes category -> detector label
_NUSCENES_LABELS = {"pedestrian": "person", "car": "car", "truck": "car", "bus": "car", "trailer": "car",
                    "construction_vehicle": "car", "bicycle": "cyclist", "motorcycle": "cyclist",
                    "traffic_cone": "pole", "barrier": "object"}
#: a camera instance's 3D centre and its 3D instance's centre moved into the camera agree to this [m]
_MATCH_TOL_M = 0.05


@dataclass(frozen=True)
class LabelledObject:
    """One labelled object of a frame.

    Attributes:
        kind: the dataset's class name (``"Pedestrian"``, ``"pedestrian"``, ``"Car"``, ...).
        label: the detector label it corresponds to (``"person"``, ``"cyclist"``, ``"car"``, ...).
        centre_xyz: ``(3,)`` the centre of its 3D box in the LiDAR frame [m].
        size_lwh: ``(3,)`` length, width, height of the 3D box [m].
        box_xyxy: its 2D box in the labelled camera's image [px], ``None`` if not seen there.
        occluded: KITTI occlusion state (0 fully visible, 1 partly, 2 largely, 3 unknown), ``-1`` unknown.
        truncated: KITTI truncation in ``[0, 1]``, ``nan`` unknown.
        num_points: LiDAR points in the box (nuScenes), ``-1`` unknown.
        yaw_rad: heading of the box's length axis in the LiDAR frame [rad] (about z, from x).
    """

    kind: str
    label: str
    centre_xyz: NDArray[np.float64]
    size_lwh: NDArray[np.float64]
    box_xyxy: tuple[float, float, float, float] | None = None
    occluded: int = -1
    truncated: float = math.nan
    num_points: int = -1
    yaw_rad: float = 0.0


@dataclass(frozen=True)
class Sample:
    """One labelled frame: cloud, camera, labels.

    Attributes:
        name: the frame's name (KITTI ``000000``, nuScenes the sample token and camera).
        points_xyz: ``(N, 3)`` LiDAR points in the LiDAR frame (z up) [m].
        camera: the labelled camera (:class:`~g2nav_safe.perception.camera_model.CameraModel`),
            LiDAR frame -> optical frame.
        objects: the labelled objects.
        image_path: the camera image.
        ground_z_m: the ground's height in the LiDAR frame below the sensor [m] (:func:`estimate_ground_z`).
        stamp_s: the frame's time [s] (0 when the dataset has none).
        dataset: ``"kitti"`` or ``"nuscenes"``.
    """

    name: str
    points_xyz: NDArray[np.float64]
    camera: Any
    objects: tuple[LabelledObject, ...]
    image_path: Path
    ground_z_m: float
    stamp_s: float = 0.0
    dataset: str = ""

    def image(self) -> NDArray[np.uint8]:
        """The camera image, ``HxWx3`` uint8 RGB.

        Raises:
            InputError: the file is missing or not an image OpenCV reads.
        """
        return read_image(self.image_path)


def _cv2() -> Any:
    try:
        import cv2
    except ImportError as exc:
        raise MissingDependency("reading camera images", "cv2", "perception") from exc
    return cv2


def read_image(path: str | Path) -> NDArray[np.uint8]:
    """An image file as ``HxWx3`` uint8 RGB (OpenCV).

    Raises:
        InputError: the file is missing or not an image OpenCV reads (the path is named).
    """
    cv2 = _cv2()
    path = Path(path)
    img = cv2.imread(str(path), cv2.IMREAD_COLOR) if path.is_file() else None
    if img is None:
        raise InputError(str(path), "an image file OpenCV reads (png, jpg)", "missing or unreadable")
    return np.ascontiguousarray(img[:, :, ::-1])


def read_velodyne_bin(path: str | Path, columns: int = 4) -> NDArray[np.float64]:
    """The ``x, y, z`` of a raw LiDAR file of little-endian float32 rows (KITTI 4 columns, nuScenes 5).

    Raises:
        InputError: missing, empty, not a whole number of rows, or with non-finite points (the path is named).
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(str(path), f"a LiDAR file of float32 x {columns} rows", "missing")
    raw = np.fromfile(path, dtype="<f4")
    if raw.size == 0 or raw.size % columns:
        raise InputError(str(path), f"a LiDAR file of float32 x {columns} rows",
                         f"{raw.size * 4} bytes, not a positive multiple of {columns * 4}")
    pts = raw.reshape(-1, columns)[:, :3].astype(np.float64)
    finite = np.isfinite(pts).all(axis=1)
    if not finite.all():
        raise InputError(str(path), "finite LiDAR points", f"{int((~finite).sum())} of {len(pts)} not finite")
    return pts


def kitti_cam_from_velo(calib_path: str | Path) -> NDArray[np.float64]:
    """``(4, 4)`` ``R0_rect . Tr_velo_to_cam`` of a KITTI calib file: Velodyne -> rectified camera.

    Raises:
        InputError: the calib file does not parse (:func:`~g2nav_safe.perception.camera_model.read_kitti_calib`).
    """
    from g2nav_safe.perception.camera_model import read_kitti_calib

    calib = read_kitti_calib(calib_path)
    r0 = np.eye(4)
    r0[:3, :3] = calib.R0_rect
    tr = np.eye(4)
    tr[:3, :] = calib.Tr_velo_to_cam
    return r0 @ tr


def read_kitti_labels(path: str | Path, T_cam_from_velo: NDArray[np.float64]) -> tuple[LabelledObject, ...]:
    """The labelled objects of a KITTI ``label_2/*.txt`` (``DontCare`` rows skipped), centres in the Velodyne frame.

    Args:
        path: the label file.
        T_cam_from_velo: ``(4, 4)`` ``R0_rect . Tr_velo_to_cam`` (:func:`kitti_cam_from_velo`).

    Raises:
        InputError: missing file or a row that is not 15 (or 16, with a score) columns of numbers.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(str(path), "a KITTI label file (15 columns a row)", "missing")
    velo_from_cam = np.linalg.inv(T_cam_from_velo)
    objects = []
    for n, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
        cols = line.split()
        if not cols:
            continue
        if len(cols) not in (15, 16):
            raise InputError(f"{path}:{n}", "15 columns (type truncated occluded alpha box4 hwl xyz ry)",
                             f"{len(cols)} columns")
        kind = cols[0]
        if kind == "DontCare":
            continue
        try:
            vals = [float(v) for v in cols[1:15]]
        except ValueError:
            raise InputError(f"{path}:{n}", "numbers in columns 2-15", line.strip()[:60]) from None
        truncated, occluded, _alpha, x0, y0, x1, y1, h, w, length, x, y, z, ry = vals
        # rectified camera: y down; the location is the bottom centre, the centre is h/2 above it
        centre_cam = np.array([x, y - h / 2.0, z, 1.0])
        centre = (velo_from_cam @ centre_cam)[:3]
        # rotation_y turns about the camera's y (down) axis from camera x: the length axis in the Velodyne frame
        axis = velo_from_cam[:3, :3] @ np.array([math.cos(ry), 0.0, -math.sin(ry)])
        objects.append(LabelledObject(kind=kind, label=KITTI_LABELS.get(kind, kind.lower()), centre_xyz=centre,
                                      size_lwh=np.array([length, w, h]), box_xyxy=(x0, y0, x1, y1),
                                      occluded=int(occluded), truncated=truncated,
                                      yaw_rad=math.atan2(axis[1], axis[0])))
    return tuple(objects)


def estimate_ground_z(points_xyz: NDArray[np.float64], max_range_m: float = 40.0,
                      distance_threshold_m: float = 0.08, seed: int = 0) -> float:
    """The ground's height below the sensor [m] (LiDAR frame, z up).

    A RANSAC plane (open3d ``segment_plane``) through the points within ``max_range_m``
    whose height is below the 25th percentile plus 0.5 m, evaluated at ``x = y = 0``.
    If open3d is missing, or the plane is tilted more than 10 degrees (a wall, a slope the
    low points do not describe), the 5th percentile of those low points is used instead.

    Raises:
        InputError: fewer than 3 points within range.
    """
    pts = np.asarray(points_xyz, dtype=float)
    rng = np.hypot(pts[:, 0], pts[:, 1])
    near = pts[(rng <= max_range_m) & (rng >= 1.0)]
    if len(near) < 3:
        raise InputError("points_xyz", f"at least 3 points between 1 and {max_range_m:g} m", f"{len(near)}")
    low = near[near[:, 2] <= np.percentile(near[:, 2], 25.0) + 0.5]
    fallback = float(np.percentile(low[:, 2], 5.0))
    try:
        import open3d as o3d
    except ImportError:
        return fallback
    o3d.utility.random.seed(seed)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(low))
    (_a, _b, c, d), inliers = cloud.segment_plane(distance_threshold_m, 3, 500)
    if abs(c) < math.cos(math.radians(10.0)) or len(inliers) < 0.2 * len(low):
        logger.info("ground plane refused (normal z %.2f, %d inliers): low percentile instead", c, len(inliers))
        return fallback
    return float(-d / c)


def kitti_root(directory: str | Path) -> Path:
    """The KITTI ``training`` folder of ``directory`` (itself, or its ``training`` sub-folder).

    Raises:
        InputError: neither holds ``image_2``, ``velodyne``, ``calib`` and ``label_2`` (the path is named).
    """
    base = Path(directory)
    need = ("image_2", "velodyne", "calib", "label_2")
    for root in (base / "training", base):
        if all((root / sub).is_dir() for sub in need):
            return root
    raise InputError(str(base), "a KITTI object folder: DIR/training/{image_2,velodyne,calib,label_2} "
                                "or DIR/{image_2,velodyne,calib,label_2}", "not found")


def kitti_frame_ids(root: Path) -> list[str]:
    """Frame ids (``000000``, ...) that have a label file and a velodyne file, sorted."""
    ids = [p.stem for p in sorted((root / "label_2").glob("*.txt"))]
    return [i for i in ids if (root / "velodyne" / f"{i}.bin").is_file()]


def load_kitti_frame(root: str | Path, frame_id: str) -> Sample:
    """One KITTI frame of the ``training`` folder ``root`` (:func:`kitti_root`).

    Raises:
        InputError: a file is missing or does not parse (the path is named).
    """
    from g2nav_safe.perception.camera_model import CameraModel

    root = Path(root)
    image_path = root / "image_2" / f"{frame_id}.png"
    if not image_path.is_file():
        raise InputError(str(image_path), "the frame's image (png)", "missing")
    calib_path = root / "calib" / f"{frame_id}.txt"
    cam_from_velo = kitti_cam_from_velo(calib_path)
    points = read_velodyne_bin(root / "velodyne" / f"{frame_id}.bin", 4)
    width, height = _image_size(image_path)
    camera = CameraModel.from_kitti_calib(calib_path, width_px=width, height_px=height)
    objects = read_kitti_labels(root / "label_2" / f"{frame_id}.txt", cam_from_velo)
    return Sample(frame_id, points, camera, objects, image_path, estimate_ground_z(points), 0.0, "kitti")


def _image_size(path: Path) -> tuple[int, int]:
    """``(width, height)`` of an image file (OpenCV)."""
    cv2 = _cv2()
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise InputError(str(path), "an image file OpenCV reads (png, jpg)", "unreadable")
    return int(img.shape[1]), int(img.shape[0])


def load_kitti(directory: str | Path, frame_ids: Sequence[str] | None = None) -> Iterator[Sample]:
    """The labelled frames of a KITTI object folder, one :class:`Sample` at a time.

    Args:
        directory: ``DIR`` holding ``training/`` or the ``training`` folder itself.
        frame_ids: only these frames (default: every frame with a label and a velodyne file).

    Raises:
        InputError: not a KITTI layout, no frames, or a file that does not parse (the path is named).
    """
    root = kitti_root(directory)
    ids = kitti_frame_ids(root) if frame_ids is None else list(frame_ids)
    if not ids:
        raise InputError(str(root / "label_2"), "label files NNNNNN.txt with a velodyne/NNNNNN.bin each", "none")
    for frame_id in ids:
        yield load_kitti_frame(root, frame_id)


def _read_info(directory: Path) -> tuple[dict[str, Any], dict[str, Any]]:
    path = directory / "info.derived.json"
    if not path.is_file():
        raise InputError(str(directory), "a nuScenes folder holding info.derived.json (mmdetection3d info as JSON)",
                         "no info.derived.json")
    try:
        info = json.loads(path.read_text())
        frames = info["data_list"]
        categories = info["metainfo"]["categories"]
    except (ValueError, KeyError, TypeError) as exc:
        raise InputError(str(path), "JSON with data_list and metainfo.categories", f"{type(exc).__name__}: {exc}"
                         ) from None
    if not isinstance(frames, list) or not frames or not isinstance(categories, dict):
        raise InputError(str(path), "a non-empty data_list and a categories mapping", "empty or not a list")
    return info, {int(v): str(k) for k, v in categories.items()}


def nuscenes_frame_count(directory: str | Path) -> int:
    """The number of keyframes in ``directory``'s ``info.derived.json``.

    Raises:
        InputError: no readable info file (see :func:`load_nuscenes`).
    """
    return len(_read_info(Path(directory))[0]["data_list"])


def load_nuscenes(directory: str | Path, camera: str = "CAM_FRONT") -> Iterator[Sample]:
    """The keyframes of a nuScenes info file, with ``camera``'s 2D boxes, one :class:`Sample` at a time.

    Every 3D instance is an object (centre, size, ``num_points``); those with a camera
    instance in ``camera`` carry its 2D box (see the module docstring for the matching).

    Raises:
        InputError: no ``info.derived.json``, a frame without the camera or the LiDAR file, a
            malformed entry (the path and key are named).
    """
    from g2nav_safe.perception.camera_model import CameraModel

    directory = Path(directory)
    info_path = directory / "info.derived.json"
    info, categories = _read_info(directory)
    for k, frame in enumerate(info["data_list"]):
        where = f"{info_path}: data_list[{k}]"
        try:
            cam = frame["images"][camera]
            cam2img = np.asarray(cam["cam2img"], dtype=float)
            lidar2cam = np.asarray(cam["lidar2cam"], dtype=float)
            lidar_path = directory / frame["lidar_points"]["lidar_path"]
            ncols = int(frame["lidar_points"].get("num_pts_feats", 5))
            instances = frame["instances"]
            cam_instances = frame.get("cam_instances", {}).get(camera, [])
            image_path = directory / cam["img_path"]
        except (KeyError, TypeError) as exc:
            raise InputError(where, f"images.{camera} (cam2img, lidar2cam, img_path), lidar_points, instances",
                             f"missing {exc}") from None
        if cam2img.shape != (3, 3) or lidar2cam.shape != (4, 4):
            raise InputError(f"{where}.images.{camera}", "cam2img 3x3 and lidar2cam 4x4",
                             f"{cam2img.shape} and {lidar2cam.shape}")
        points = read_velodyne_bin(lidar_path, ncols)
        width, height = _image_size(image_path)
        model = CameraModel.from_nuscenes(cam2img, lidar2cam, width, height)
        boxes3d = np.asarray([i["bbox_3d"] for i in instances], dtype=float).reshape(-1, 7)
        centres_cam = boxes3d[:, :3] @ lidar2cam[:3, :3].T + lidar2cam[:3, 3]
        box_of: dict[int, tuple[float, float, float, float]] = {}
        for c in cam_instances:
            d = np.linalg.norm(centres_cam - np.asarray(c["bbox_3d"][:3], dtype=float), axis=1)
            j = int(np.argmin(d)) if len(d) else -1
            if j < 0 or d[j] > _MATCH_TOL_M or int(c["bbox_label_3d"]) != int(instances[j]["bbox_label_3d"]):
                logger.info("%s: a %s camera instance matches no 3D instance", where, camera)
                continue
            box_of[j] = tuple(float(v) for v in c["bbox"])  # type: ignore[assignment]
        objects = []
        for j, inst in enumerate(instances):
            kind = categories.get(int(inst["bbox_label_3d"]), str(inst["bbox_label_3d"]))
            objects.append(LabelledObject(kind=kind, label=_NUSCENES_LABELS.get(kind, kind),
                                          centre_xyz=boxes3d[j, :3].copy(), size_lwh=boxes3d[j, 3:6].copy(),
                                          box_xyxy=box_of.get(j), num_points=int(inst.get("num_lidar_pts", -1)),
                                          yaw_rad=float(boxes3d[j, 6])))
        name = f"{frame.get('token', k)}/{camera}"
        yield Sample(name, points, model, tuple(objects), image_path, estimate_ground_z(points),
                     float(frame.get("timestamp", 0.0)), "nuscenes")
