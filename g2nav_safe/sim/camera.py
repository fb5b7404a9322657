"""Simulated camera: a pinhole model that reports 2D boxes of the dynamic shapes it sees.

The camera sits at ``(mount_x_m, 0, mount_height_m)`` in the robot frame, looking along
robot +x, pitched down by ``pitch_rad`` (positive = nose down, as a rotation about robot
+y in REP 103). Optical frame: X right, Y down, Z along the optical axis; a point
projects to ``u = fx X / Z + cx``, ``v = fy Y / Z + cy`` [px], and ``Z`` is its depth [m].

A shape (a vertical cylinder of :class:`~g2nav_safe.sim.shapes.DynamicShapes`) gives a box
(a :class:`CameraBox`: the :class:`~g2nav_safe.perception.types.Detection` a detector would
report, with the ground truth behind it) when all of these hold:

* its centre at mid-height is in front of the camera (depth > 0), no farther than
  ``max_range_m`` (3D distance), and the camera is not inside its footprint;
* the line of sight from the camera to that centre point is not blocked: the first
  thing it meets (walls and posts with their height bands, other shapes) is the shape
  itself;
* its box is at least ``min_box_px`` wide and high after clipping to the image.

The box is the bounding box of the projections of the cylinder's silhouette: its two
tangent points as seen from the camera and ``_RING`` points around its rim, at its
bottom and its top (points less than ``_NEAR_M`` in front of the camera are left out).
Each corner gets Gaussian noise (``pixel_noise_px``) and the box is then clipped to the
image.

Depth: ``depth_m`` is the optical-axis depth of the shape's centre at mid-height. With
probability ``wrong_depth_prob`` the box is instead attached to the background: the
depth of the first wall or post hit by the ray through the box centre beyond the
shape's far side, or, when there is none beyond the true depth, the true depth plus
``uniform(2, 5)`` m; such a box has ``wrong_depth = True``.

Every call draws the same amount of randomness for the same number of shapes
(noise, wrong-depth coin and offset for every shape), so the generator state alone
decides the output.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from g2nav_safe.errors import InputError
from g2nav_safe.geometry import to_odom_frame, to_robot_frame
from g2nav_safe.perception.camera_model import CameraModel
from g2nav_safe.perception.types import Detection
from g2nav_safe.sim.checks import check_number
from g2nav_safe.sim.lidar import HIT_NONE, cast_rays, shape_arrays
from g2nav_safe.sim.shapes import DynamicShapes
from g2nav_safe.sim.world import World, check_pose
from g2nav_safe.types import FloatArray, Pose2D

logger = logging.getLogger(__name__)

#: rim points per circle used for the silhouette (plus the two tangent points)
_RING = 16
#: silhouette points closer than this in front of the camera are not projected [m]
_NEAR_M = 0.05
#: how far the background ray of a wrong-depth box looks [m]
_BACKGROUND_RANGE_M = 100.0


@dataclass(frozen=True)
class CameraSpec:
    """Pinhole camera model and its detection limits.

    Attributes:
        width_px, height_px: image size [px].
        fx, fy: focal lengths [px], > 0.
        cx, cy: principal point [px].
        mount_height_m: optical centre above the ground [m], > 0.
        mount_x_m: optical centre ahead of the robot origin [m].
        pitch_rad: downward tilt of the optical axis [rad], in (-pi/2, pi/2).
        max_range_m: shapes farther than this are not reported [m].
        pixel_noise_px: standard deviation of the noise on each box coordinate [px].
        min_box_px: smallest reported box width and height after clipping [px].
        wrong_depth_prob: probability that a box is attached to the background depth.
    """

    width_px: int = 1280
    height_px: int = 720
    fx: float = 640.0
    fy: float = 640.0
    cx: float = 640.0
    cy: float = 360.0
    mount_height_m: float = 0.4
    mount_x_m: float = 0.2
    pitch_rad: float = 0.0
    max_range_m: float = 20.0
    pixel_noise_px: float = 2.0
    min_box_px: float = 4.0
    wrong_depth_prob: float = 0.0

    def __post_init__(self) -> None:
        for name in ("width_px", "height_px"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or not 1 <= value <= 100_000:
                raise InputError(f"camera.{name}", "an integer in [1, 100000] [px]", f"got {value!r}")

        def num(name: str, lo: float, hi: float, lo_open: bool, hi_open: bool = False) -> float:
            return check_number(getattr(self, name), f"camera.{name}", lo, hi, lo_open=lo_open, hi_open=hi_open)

        num("fx", 0.0, 1e6, lo_open=True)
        num("fy", 0.0, 1e6, lo_open=True)
        num("cx", -1e6, 1e6, lo_open=False)
        num("cy", -1e6, 1e6, lo_open=False)
        num("mount_height_m", 0.0, 10.0, lo_open=True)
        num("mount_x_m", -5.0, 5.0, lo_open=False)
        num("pitch_rad", -math.pi / 2.0, math.pi / 2.0, lo_open=True, hi_open=True)
        num("max_range_m", 0.0, 1000.0, lo_open=True)
        num("pixel_noise_px", 0.0, 1000.0, lo_open=False)
        num("min_box_px", 0.0, 100_000.0, lo_open=False)
        num("wrong_depth_prob", 0.0, 1.0, lo_open=False)

    @property
    def K(self) -> FloatArray:
        """``(3, 3)`` intrinsic matrix [px]."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def rotation(self) -> FloatArray:
        """``(3, 3)`` rotation taking robot-frame vectors to the optical frame."""
        sp, cp = math.sin(self.pitch_rad), math.cos(self.pitch_rad)
        # optical X = -robot left, Y = -camera up, Z = camera forward
        return np.array([[0.0, -1.0, 0.0], [-sp, 0.0, -cp], [cp, 0.0, -sp]])

    @property
    def position_robot(self) -> FloatArray:
        """``(3,)`` optical centre in the robot frame [m]."""
        return np.array([self.mount_x_m, 0.0, self.mount_height_m])

    def model(self) -> CameraModel:
        """The perception-side :class:`~g2nav_safe.perception.camera_model.CameraModel` of this camera
        (same intrinsics, pose and image size: it projects exactly like :meth:`Camera.project`)."""
        rot = self.rotation
        return CameraModel(self.K, rot, -rot @ self.position_robot, self.width_px, self.height_px)


@dataclass(frozen=True)
class CameraBox:
    """One simulated detection: what the camera reports, and the ground truth behind it.

    Attributes:
        detection: what a detector would report (:class:`~g2nav_safe.perception.types.Detection`):
            the box ``(x0, y0, x1, y1)`` [px] clipped to the image, the shape's label,
            confidence 1, and the optical-axis depth the box is attached to [m].
        shape_index: index into the :class:`DynamicShapes` observed (ground truth).
        wrong_depth: True when the detection's depth is the background's, not the shape's (ground truth).
    """

    detection: Detection
    shape_index: int
    wrong_depth: bool

    @property
    def label(self) -> str:
        """The detection's label (the shape's semantic label)."""
        return self.detection.label

    @property
    def box_xyxy(self) -> tuple[float, float, float, float]:
        """The detection's box [px]."""
        return self.detection.box_xyxy

    @property
    def depth_m(self) -> float | None:
        """The depth the detection's box is attached to [m] (the simulated camera always gives one)."""
        return self.detection.depth_m


class Camera:
    """A camera with the geometry and noise of a :class:`CameraSpec`.

    Args:
        spec: the camera model.
        rng: source of all randomness (pixel noise, wrong depths).
    """

    def __init__(self, spec: CameraSpec, rng: np.random.Generator) -> None:
        if not isinstance(spec, CameraSpec):
            raise InputError("spec", "a CameraSpec", f"got {type(spec).__name__}")
        if not isinstance(rng, np.random.Generator):
            raise InputError("rng", "a numpy.random.Generator", f"got {type(rng).__name__}")
        self.spec = spec
        self.rng = rng
        self._rot = spec.rotation
        self._origin = spec.position_robot

    def project(self, points_robot_xyz: Any) -> tuple[FloatArray, FloatArray]:
        """Image coordinates and depths of robot-frame points.

        Args:
            points_robot_xyz: ``(N, 3)`` points [m] (x forward, y left, z up from the ground).

        Returns:
            ``(uv (N, 2) [px], depth (N,) [m])``; ``uv`` is NaN where ``depth <= 0`` (behind
            the camera). Points are not clipped to the image.

        Raises:
            InputError: for a malformed or non-finite array.
        """
        p = np.asarray(points_robot_xyz, dtype=float)
        if p.ndim != 2 or p.shape[1] != 3 or not np.isfinite(p).all():
            raise InputError("points_robot_xyz", "a finite (N, 3) array [m]", f"shape {p.shape}")
        q = (p - self._origin) @ self._rot.T
        depth = q[:, 2]
        s = self.spec
        front = depth > 0.0
        with np.errstate(divide="ignore", invalid="ignore"):
            u = np.where(front, s.fx * q[:, 0] / depth + s.cx, np.nan)
            v = np.where(front, s.fy * q[:, 1] / depth + s.cy, np.nan)
        return np.column_stack([u, v]), depth

    def pixel_rays(self, uv: Any) -> FloatArray:
        """Unit directions ``(N, 3)`` in the robot frame of the rays through pixels ``(N, 2)`` [px]."""
        uv = np.asarray(uv, dtype=float).reshape(-1, 2)
        s = self.spec
        ray = np.column_stack([(uv[:, 0] - s.cx) / s.fx, (uv[:, 1] - s.cy) / s.fy, np.ones(uv.shape[0])])
        d = ray @ self._rot  # optical -> robot (the rotation is orthonormal)
        return d / np.linalg.norm(d, axis=1, keepdims=True)

    def _silhouette(self, centre_r: FloatArray, radius: FloatArray, z: FloatArray) -> FloatArray:
        """``(M, 2 * (_RING + 2), 3)`` silhouette points of the cylinders, robot frame."""
        m = centre_r.shape[0]
        ang = np.linspace(0.0, 2.0 * math.pi, _RING, endpoint=False)
        rel = centre_r - self._origin[:2]                       # camera -> centre, horizontal
        dist = np.hypot(rel[:, 0], rel[:, 1])
        back = np.arctan2(-rel[:, 1], -rel[:, 0])               # centre -> camera
        alpha = np.arccos(np.clip(radius / np.maximum(dist, 1e-12), -1.0, 1.0))
        angles = np.concatenate([np.broadcast_to(ang, (m, _RING)),
                                 (back - alpha)[:, None], (back + alpha)[:, None]], axis=1)   # (M, R)
        rim_x = centre_r[:, 0:1] + radius[:, None] * np.cos(angles)
        rim_y = centre_r[:, 1:2] + radius[:, None] * np.sin(angles)
        n = angles.shape[1]
        pts = np.empty((m, 2 * n, 3))
        pts[:, :n, 0] = rim_x
        pts[:, n:, 0] = rim_x
        pts[:, :n, 1] = rim_y
        pts[:, n:, 1] = rim_y
        pts[:, :n, 2] = z[:, 0:1]
        pts[:, n:, 2] = z[:, 1:2]
        return pts

    def observe(self, world: World, pose: Pose2D, shapes: DynamicShapes) -> tuple[CameraBox, ...]:
        """Boxes of the shapes visible from ``pose`` (odom), ordered by shape index.

        Raises:
            InputError: for a bad world, pose or shapes.
        """
        if not isinstance(world, World):
            raise InputError("world", "a World", f"got {type(world).__name__}")
        check_pose(pose)
        xy, radius, z = shape_arrays(shapes)
        m = xy.shape[0]
        s = self.spec
        # the same draws for the same number of shapes, whatever is visible
        noise: FloatArray = self.rng.standard_normal((m, 4)) * s.pixel_noise_px
        wrong: NDArray[np.bool_] = np.asarray(self.rng.random(m) < s.wrong_depth_prob)
        offset: FloatArray = np.asarray(self.rng.uniform(2.0, 5.0, m), dtype=np.float64)
        if m == 0:
            return ()
        centre_r = to_robot_frame(pose, xy)
        z_mid = 0.5 * (z[:, 0] + z[:, 1])
        centre3 = np.column_stack([centre_r, z_mid])
        _, depth_c = self.project(centre3)
        rel = centre3 - self._origin
        dist3 = np.linalg.norm(rel, axis=1)
        dist_h = np.hypot(rel[:, 0], rel[:, 1])
        candidate = (depth_c > 0.0) & (dist3 <= s.max_range_m) & (dist_h > radius)
        idx = np.flatnonzero(candidate)
        if idx.size == 0:
            return ()
        # boxes from the silhouette
        sil = self._silhouette(centre_r[idx], radius[idx], z[idx])
        uv, depth = self.project(sil.reshape(-1, 3))
        uv = uv.reshape(idx.size, -1, 2)
        front = (depth > _NEAR_M).reshape(idx.size, -1)
        has = front.any(axis=1)
        raw = np.column_stack([np.where(front, uv[..., 0], np.inf).min(axis=1),
                               np.where(front, uv[..., 1], np.inf).min(axis=1),
                               np.where(front, uv[..., 0], -np.inf).max(axis=1),
                               np.where(front, uv[..., 1], -np.inf).max(axis=1)])
        box = raw + noise[idx]
        x0 = np.clip(np.minimum(box[:, 0], box[:, 2]), 0.0, s.width_px)
        x1 = np.clip(np.maximum(box[:, 0], box[:, 2]), 0.0, s.width_px)
        y0 = np.clip(np.minimum(box[:, 1], box[:, 3]), 0.0, s.height_px)
        y1 = np.clip(np.maximum(box[:, 1], box[:, 3]), 0.0, s.height_px)
        big = has & np.isfinite(raw).all(axis=1) & (x1 - x0 >= s.min_box_px) & (y1 - y0 >= s.min_box_px)
        # line of sight to the centre at mid-height: the first thing met must be the shape
        cam_xy = to_odom_frame(pose, self._origin[:2])
        cam3 = np.array([cam_xy[0], cam_xy[1], s.mount_height_m])
        sel = np.flatnonzero(big)
        if sel.size == 0:
            return ()
        tgt = idx[sel]
        target_odom = np.column_stack([xy[tgt], z_mid[tgt]])
        sight = target_odom - cam3
        _, hit = cast_rays(world, shapes, cam3, sight, float(dist3[tgt].max()) + 1e-6, ground=False)
        seen = hit == tgt
        out: list[CameraBox] = []
        for j, k in zip(sel[seen].tolist(), tgt[seen].tolist()):
            true_depth = float(depth_c[k])
            depth_m, is_wrong = true_depth, False
            box_j = (float(x0[j]), float(y0[j]), float(x1[j]), float(y1[j]))
            if wrong[k]:
                depth_m, is_wrong = self._background_depth(world, pose, cam3, box_j, float(dist_h[k] + radius[k]),
                                                           true_depth, float(offset[k])), True
            out.append(CameraBox(Detection(box_j, str(shapes.label[k]), depth_m=depth_m), shape_index=int(k),
                                 wrong_depth=is_wrong))
        logger.debug("camera: %d of %d shapes seen", len(out), m)
        return tuple(out)

    def _background_depth(self, world: World, pose: Pose2D, cam3: FloatArray,
                          box: tuple[float, float, float, float], far_side_h_m: float, true_depth_m: float,
                          offset_m: float) -> float:
        """Depth [m] of the first wall or post beyond the shape on the box-centre ray, or
        ``true_depth_m + offset_m`` when there is none beyond the true depth."""
        d_robot = self.pixel_rays([[(box[0] + box[2]) / 2.0, (box[1] + box[3]) / 2.0]])[0]
        d_odom_xy = to_odom_frame(Pose2D(0.0, 0.0, pose.theta), d_robot[:2])
        d_odom = np.array([d_odom_xy[0], d_odom_xy[1], d_robot[2]])
        cos_e = max(math.hypot(d_robot[0], d_robot[1]), 1e-9)
        rng_m, hit = cast_rays(world, None, cam3, d_odom[None, :], _BACKGROUND_RANGE_M,
                               min_range_m=far_side_h_m / cos_e, ground=False)
        if hit[0] != HIT_NONE:
            depth = float(rng_m[0] * (d_robot @ self._rot[2]))
            if depth > true_depth_m:
                return depth
        return true_depth_m + offset_m
