"""A distortion-free pinhole camera with its pose in the robot (or LiDAR) frame.

A point ``X`` of the robot frame maps to the optical frame (x right, y down, z forward) as

    X_cam = R X + t,

and to the image as ``s [u, v, 1]^T = K X_cam`` with ``s = z_cam``, the optical-axis
depth [m]. ``K`` is the ``(3, 3)`` intrinsic matrix (last row ``0 0 1``).

Sources of a model:

* :meth:`CameraModel.from_settings`: a :class:`~g2nav_safe.config.CameraSettings` (the
  simulator's camera by default; a ``kitti_calib`` file replaces it);
* :meth:`CameraModel.from_kitti_calib`: a KITTI ``calib/*.txt``. A Velodyne point ``p``
  projects to ``image_2`` as ``P2 . R0_rect . Tr_velo_to_cam . [p, 1]``; with
  ``P2 = K [I | b]`` (rectified cameras: ``P2[:, :3]`` is upper triangular) the model is
  ``K``, ``R = R0_rect Tr_R``, ``t = R0_rect Tr_t + b``, and projects exactly like the formula;
* :meth:`CameraModel.from_projection`: any ``(3, 4)`` projection (decomposed by RQ) and a
  robot -> camera transform;
* :meth:`CameraModel.from_nuscenes`: nuScenes (mmdetection3d info) ``cam2img`` and ``lidar2cam``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from g2nav_safe.errors import InputError

if TYPE_CHECKING:
    from g2nav_safe.config import CameraSettings

__all__ = ["KITTI_IMAGE_SIZE", "CameraModel", "KittiCalib", "read_kitti_calib"]

FloatArray = NDArray[np.float64]

#: the usual size of a KITTI ``image_2`` frame ``(width, height)`` [px]
KITTI_IMAGE_SIZE = (1242, 375)
#: the KITTI calib entries the camera model needs, with their number of values
_KITTI_KEYS = {"P2": 12, "R0_rect": 9, "Tr_velo_to_cam": 12}
#: a matrix whose condition number exceeds this is singular for our purposes
_MAX_COND = 1e8
#: how far ``R R^T`` may be from the identity (KITTI's extrinsics are orthonormal to ~1e-6)
_ORTHO_TOL = 1e-3


def _matrix(value: Any, shape: tuple[int, int], field: str) -> FloatArray:
    try:
        arr = np.array(value, dtype=float)  # a copy: the model's arrays are made read-only
    except (TypeError, ValueError) as exc:
        raise InputError(field, f"a {shape[0]}x{shape[1]} matrix of numbers", repr(value)[:80]) from exc
    if arr.shape != shape:
        raise InputError(field, f"a {shape[0]}x{shape[1]} matrix", f"shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise InputError(field, "finite values", "NaN or inf")
    return arr


def _check_rotation(R: FloatArray, field: str) -> None:
    err = float(np.abs(R @ R.T - np.eye(3)).max())
    if err > _ORTHO_TOL or np.linalg.det(R) <= 0.0:
        raise InputError(field, "a rotation (R R^T = I, det R = +1)",
                         f"max |R R^T - I| = {err:.3g}, det = {np.linalg.det(R):.3g}")


def _check_intrinsics(K: FloatArray, field: str) -> None:
    if not np.allclose(K[2], (0.0, 0.0, 1.0), atol=1e-9) or abs(K[1, 0]) > 1e-9:
        raise InputError(field, "an intrinsic matrix [[fx, s, cx], [0, fy, cy], [0, 0, 1]]", f"got {K.tolist()}")
    if not (K[0, 0] > 0.0 and K[1, 1] > 0.0):
        raise InputError(field, "focal lengths fx > 0 and fy > 0 [px]", f"fx = {K[0, 0]}, fy = {K[1, 1]}")


def _size(value: Any, field: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 1 <= value <= 100_000:
        raise InputError(field, "an integer in [1, 100000] [px]", repr(value))
    return int(value)


def _rot_x(a: float) -> FloatArray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_y(a: float) -> FloatArray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rot_z(a: float) -> FloatArray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


#: optical axes in the camera body frame (x forward, y left, z up): x right = -y, y down = -z, z forward = x
_OPTICAL_FROM_BODY = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])


class KittiCalib(NamedTuple):
    """The entries of a KITTI calib file the camera model uses.

    Attributes:
        P2: ``(3, 4)`` projection of the rectified left colour camera (``image_2``) [px].
        R0_rect: ``(3, 3)`` rectifying rotation.
        Tr_velo_to_cam: ``(3, 4)`` Velodyne -> camera 0 transform [m].
    """

    P2: FloatArray
    R0_rect: FloatArray
    Tr_velo_to_cam: FloatArray


def read_kitti_calib(path: str | Path) -> KittiCalib:
    """Read ``P2``, ``R0_rect`` and ``Tr_velo_to_cam`` from a KITTI ``calib/*.txt``.

    Lines are ``key: v1 v2 ...`` (row-major); other keys are ignored.

    Raises:
        InputError: the file cannot be read, a needed key is missing, a line has the wrong
            number of values or a value that is not a finite number, or ``P2``'s left 3x3
            block or ``R0_rect`` is singular (the file, the line and the key are named).
    """
    path = Path(path)
    source = f"kitti calib {path}"
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(source, "a readable KITTI calib text file", str(exc)) from exc
    found: dict[str, FloatArray] = {}
    for lineno, line in enumerate(text.splitlines(), start=1):
        key, sep, rest = line.partition(":")
        key = key.strip()
        if not sep or key not in _KITTI_KEYS:
            continue
        n = _KITTI_KEYS[key]
        where = f"{source}, line {lineno} ({key})"
        words = rest.split()
        if len(words) != n:
            raise InputError(where, f"{n} numbers", f"got {len(words)}")
        try:
            values = np.array([float(w) for w in words])
        except ValueError as exc:
            raise InputError(where, f"{n} numbers", f"not a number in {rest.strip()[:60]!r}") from exc
        if not np.isfinite(values).all():
            raise InputError(where, "finite numbers", "NaN or inf")
        found[key] = values
    missing = [k for k in _KITTI_KEYS if k not in found]
    if missing:
        raise InputError(source, "lines " + ", ".join(f"'{k}:'" for k in _KITTI_KEYS),
                         "missing " + ", ".join(missing))
    calib = KittiCalib(found["P2"].reshape(3, 4), found["R0_rect"].reshape(3, 3),
                       found["Tr_velo_to_cam"].reshape(3, 4))
    for key, m in (("P2", calib.P2[:, :3]), ("R0_rect", calib.R0_rect), ("Tr_velo_to_cam", calib.Tr_velo_to_cam[:, :3])):
        if np.linalg.cond(m) > _MAX_COND:
            raise InputError(f"{source} ({key})", "a non-singular 3x3 block", f"condition number {np.linalg.cond(m):.3g}")
    return calib


@dataclass(frozen=True, eq=False)
class CameraModel:
    """A pinhole camera: intrinsics ``K`` and the robot -> optical transform ``(R, t)``.

    ``X_cam = R X_robot + t`` (optical frame: x right, y down, z forward), ``[u, v, 1]^T ~ K X_cam``.

    Attributes:
        K: ``(3, 3)`` intrinsics [px], ``[[fx, s, cx], [0, fy, cy], [0, 0, 1]]``, ``fx, fy > 0``.
        R: ``(3, 3)`` rotation robot frame -> optical frame.
        t: ``(3,)`` translation [m] (the robot origin in the optical frame).
        width_px, height_px: image size [px].

    Raises:
        InputError: a matrix of the wrong shape, non-finite, ``K`` not an intrinsic matrix,
            ``R`` not a rotation, or a bad image size (the field is named).
    """

    K: FloatArray
    R: FloatArray
    t: FloatArray
    width_px: int
    height_px: int
    _K_inv: FloatArray = dataclasses.field(init=False, repr=False)

    def __post_init__(self) -> None:
        K = _matrix(self.K, (3, 3), "camera.K")
        _check_intrinsics(K, "camera.K")
        R = _matrix(self.R, (3, 3), "camera.R")
        _check_rotation(R, "camera.R")
        try:
            t = np.array(self.t, dtype=float).reshape(-1)
        except (TypeError, ValueError) as exc:
            raise InputError("camera.t", "3 numbers [m]", repr(self.t)[:80]) from exc
        if t.shape != (3,) or not np.isfinite(t).all():
            raise InputError("camera.t", "3 finite numbers [m]", f"shape {t.shape}")
        for arr in (K, R, t):
            arr.setflags(write=False)
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "R", R)
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "width_px", _size(self.width_px, "camera.width_px"))
        object.__setattr__(self, "height_px", _size(self.height_px, "camera.height_px"))
        object.__setattr__(self, "_K_inv", np.linalg.inv(K))

    # ------------------------------------------------------------------ geometry

    @property
    def fx(self) -> float:
        """Focal length along image x [px]."""
        return float(self.K[0, 0])

    @property
    def fy(self) -> float:
        """Focal length along image y [px]."""
        return float(self.K[1, 1])

    @property
    def position_robot(self) -> FloatArray:
        """``(3,)`` optical centre in the robot frame [m] (``-R^T t``)."""
        return -(self.R.T @ self.t)

    @property
    def P(self) -> FloatArray:
        """``(3, 4)`` projection matrix ``K [R | t]`` of robot-frame points."""
        return self.K @ np.column_stack([self.R, self.t])

    def to_optical(self, points_xyz: Any, field: str = "points_xyz") -> FloatArray:
        """``(N, 3)`` points in the optical frame [m].

        Raises:
            InputError: not a finite ``(N, 3)`` array (``field`` is named).
        """
        p = _points(points_xyz, field)
        return p @ self.R.T + self.t

    def project(self, points_xyz: Any) -> tuple[FloatArray, FloatArray]:
        """Image coordinates and optical-axis depths of robot-frame points.

        Args:
            points_xyz: ``(N, 3)`` points [m].

        Returns:
            ``(uv (N, 2) [px], depth (N,) [m])``; ``uv`` is NaN where ``depth <= 0`` (behind
            the camera). Points are not clipped to the image (see :meth:`in_image`).

        Raises:
            InputError: not a finite ``(N, 3)`` array.
        """
        q = self.to_optical(points_xyz)
        depth = q[:, 2]
        front = depth > 0.0
        z = np.where(front, depth, 1.0)
        K = self.K
        x, y = q[:, 0] / z, q[:, 1] / z
        u = np.where(front, K[0, 0] * x + K[0, 1] * y + K[0, 2], np.nan)
        v = np.where(front, K[1, 1] * y + K[1, 2], np.nan)
        return np.column_stack([u, v]), depth

    def in_image(self, uv: Any, depth: Any) -> NDArray[np.bool_]:
        """``(N,)`` True where a projected point is in front of the camera and inside the image.

        Inside: ``0 <= u < width_px`` and ``0 <= v < height_px`` (NaN is outside).
        """
        uv = np.asarray(uv, dtype=float).reshape(-1, 2)
        depth = np.asarray(depth, dtype=float).reshape(-1)
        with np.errstate(invalid="ignore"):
            return ((depth > 0.0) & (uv[:, 0] >= 0.0) & (uv[:, 0] < self.width_px)
                    & (uv[:, 1] >= 0.0) & (uv[:, 1] < self.height_px))

    def pixel_rays(self, uv: Any) -> FloatArray:
        """Unit directions ``(N, 3)`` in the robot frame of the rays through pixels ``(N, 2)`` [px].

        Raises:
            InputError: the pixels are not finite ``(N, 2)``.
        """
        try:
            uv = np.asarray(uv, dtype=float).reshape(-1, 2)
        except (TypeError, ValueError) as exc:
            raise InputError("uv", "an (N, 2) array of pixels", repr(uv)[:80]) from exc
        if not np.isfinite(uv).all():
            raise InputError("uv", "finite pixel coordinates", "NaN or inf")
        ray = np.column_stack([uv, np.ones(len(uv))]) @ self._K_inv.T
        d = ray @ self.R  # optical -> robot (R is orthonormal)
        return d / np.linalg.norm(d, axis=1, keepdims=True)

    def point_at_depth(self, uv: Any, depth_m: Any) -> FloatArray:
        """``(N, 3)`` robot-frame points on the rays through pixels ``uv`` at optical-axis depths ``depth_m`` [m]."""
        uv = np.asarray(uv, dtype=float).reshape(-1, 2)
        depth = np.broadcast_to(np.asarray(depth_m, dtype=float), (len(uv),))
        q = (np.column_stack([uv, np.ones(len(uv))]) @ self._K_inv.T) * depth[:, None]
        return (q - self.t) @ self.R

    # ------------------------------------------------------------------ constructors

    @classmethod
    def from_settings(cls, settings: CameraSettings) -> CameraModel:
        """The camera of a :class:`~g2nav_safe.config.CameraSettings`.

        The optical centre is at ``(x_m, y_m, z_m)`` in the robot frame; the camera body
        (x forward, y left, z up) is rotated from the robot frame by
        ``Rz(yaw) Ry(pitch) Rx(roll)`` (REP 103: yaw left of +x, pitch positive nose down,
        roll about the forward axis, positive left side up). With yaw = roll = 0 this is the
        simulator's :attr:`~g2nav_safe.sim.camera.CameraSpec.rotation`. A non-empty
        ``kitti_calib`` replaces all of this by :meth:`from_kitti_calib` (image size from
        ``width_px``, ``height_px``: set them to your images', KITTI's are 1242 x 375).

        Raises:
            InputError: not a CameraSettings, or the calib file does not parse.
        """
        from g2nav_safe.config import CameraSettings

        if not isinstance(settings, CameraSettings):
            raise InputError("perception.camera", "a CameraSettings", f"got {type(settings).__name__}")
        if settings.kitti_calib:
            return cls.from_kitti_calib(settings.kitti_calib, settings.width_px, settings.height_px)
        s = settings
        K = np.array([[s.fx, 0.0, s.cx], [0.0, s.fy, s.cy], [0.0, 0.0, 1.0]])
        body = _rot_z(math.radians(s.yaw_deg)) @ _rot_y(math.radians(s.pitch_deg)) @ _rot_x(math.radians(s.roll_deg))
        R = _OPTICAL_FROM_BODY @ body.T
        centre = np.array([s.x_m, s.y_m, s.z_m])
        return cls(K, R, -R @ centre, s.width_px, s.height_px)

    @classmethod
    def from_kitti_calib(cls, path: str | Path, width_px: int = KITTI_IMAGE_SIZE[0],
                         height_px: int = KITTI_IMAGE_SIZE[1]) -> CameraModel:
        """The ``image_2`` camera of a KITTI calib file, with the Velodyne frame as the robot frame.

        Raises:
            InputError: the file does not parse (see :func:`read_kitti_calib`), or its
                matrices do not make a pinhole camera (the file and the key are named).
        """
        calib = read_kitti_calib(path)
        T = np.eye(4)
        T[:3, :] = calib.Tr_velo_to_cam
        rect = np.eye(4)
        rect[:3, :3] = calib.R0_rect
        source = f"kitti calib {path}"
        try:
            return cls.from_projection(calib.P2, rect @ T, width_px, height_px)
        except InputError as exc:
            raise InputError(f"{source} (P2, R0_rect, Tr_velo_to_cam)", exc.expected, str(exc)) from exc

    @classmethod
    def from_projection(cls, P: Any, T_cam_from_robot: Any, width_px: int, height_px: int) -> CameraModel:
        """The camera projecting robot-frame points as ``P . T_cam_from_robot . [p, 1]``.

        ``P = M [I | m]`` with ``M = P[:, :3]``; ``M`` is split as ``K Q`` (RQ, ``K`` upper
        triangular with a positive diagonal, scaled to ``K[2, 2] = 1``, ``Q`` a rotation), so
        ``R = Q R_T`` and ``t = Q (t_T + m)``. The depth is ``P``'s third row divided by ``M``'s
        scale (exact for a rectified KITTI ``P2``, whose ``M[2] = (0, 0, 1)``).

        Args:
            P: ``(3, 4)`` projection matrix [px].
            T_cam_from_robot: ``(4, 4)`` (or ``(3, 4)``) rigid transform robot -> camera [m].
            width_px, height_px: image size [px].

        Raises:
            InputError: wrong shapes, non-finite values, a singular ``P[:, :3]``, or a
                transform whose rotation is not a rotation.
        """
        P = _matrix(P, (3, 4), "P")
        T = np.asarray(T_cam_from_robot, dtype=float)
        T = _matrix(T[:3] if T.shape == (4, 4) else T, (3, 4), "T_cam_from_robot")
        M = P[:, :3]
        if np.linalg.cond(M) > _MAX_COND:
            raise InputError("P", "a projection with a non-singular left 3x3 block", f"P = {P.tolist()}")
        if abs(M[1, 0]) < 1e-12 and abs(M[2, 0]) < 1e-12 and abs(M[2, 1]) < 1e-12:
            K, Q = M.copy(), np.eye(3)
        else:
            import scipy.linalg

            K, Q = scipy.linalg.rq(M)
        signs = np.diag(np.sign(np.diag(K)))
        K, Q = K @ signs, signs @ Q
        if np.linalg.det(Q) < 0.0:  # P up to scale: flip both
            K, Q = -K, -Q
        scale = K[2, 2]
        m = np.linalg.solve(M, P[:, 3])
        _check_rotation(T[:, :3], "T_cam_from_robot")
        R = Q @ T[:, :3]
        t = Q @ (T[:, 3] + m)
        return cls(K / scale, R, t, width_px, height_px)

    @classmethod
    def from_nuscenes(cls, cam2img: Any, lidar2cam: Any, width_px: int = 1600, height_px: int = 900) -> CameraModel:
        """A nuScenes camera (mmdetection3d ``info`` layout), with the LiDAR frame as the robot frame.

        Args:
            cam2img: ``(3, 3)`` intrinsics (a ``(3, 4)`` or ``(4, 4)`` padding is accepted).
            lidar2cam: ``(4, 4)`` LiDAR -> camera transform [m].
            width_px, height_px: image size [px] (nuScenes: 1600 x 900).

        Raises:
            InputError: wrong shapes, non-finite values, not an intrinsic matrix or a rotation.
        """
        K = np.asarray(cam2img, dtype=float)
        if K.ndim == 2 and K.shape[0] >= 3 and K.shape[1] >= 3 and K.shape != (3, 3):
            K = K[:3, :3]
        K = _matrix(K, (3, 3), "cam2img")
        _check_intrinsics(K, "cam2img")
        T = _matrix(lidar2cam, (4, 4), "lidar2cam")
        _check_rotation(T[:3, :3], "lidar2cam")
        return cls(K, T[:3, :3], T[:3, 3], width_px, height_px)


def _points(points_xyz: Any, field: str) -> FloatArray:
    try:
        p = np.asarray(points_xyz, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(field, "a finite (N, 3) array [m]", repr(points_xyz)[:80]) from exc
    if p.ndim != 2 or p.shape[1] != 3:
        raise InputError(field, "a finite (N, 3) array [m]", f"shape {p.shape}")
    if not np.isfinite(p).all():
        raise InputError(field, "a finite (N, 3) array [m]", f"{int((~np.isfinite(p)).any(axis=1).sum())} "
                         "points with NaN or inf")
    return p
