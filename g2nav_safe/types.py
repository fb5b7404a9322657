"""Core value types: poses, twists, trajectories, costmap grids, robot limits.

All quantities are SI (m, s, rad, m/s, rad/s). Every spatial type names the
frame it is expressed in. The robot frame has x forward, y left, z up.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from g2nav_safe.errors import InputError

FloatArray = NDArray[np.float64]


class Frame(str, enum.Enum):
    """Named coordinate frames."""

    ROBOT = "robot"
    ODOM = "odom"


class Pose2D(NamedTuple):
    """Planar pose ``(x [m], y [m], theta [rad])`` in a named frame."""

    x: float
    y: float
    theta: float
    frame: Frame = Frame.ROBOT

    def is_finite(self) -> bool:
        return math.isfinite(self.x) and math.isfinite(self.y) and math.isfinite(self.theta)

    @property
    def xy(self) -> FloatArray:
        return np.array([self.x, self.y], dtype=float)


class Twist2D(NamedTuple):
    """Planar velocity in the robot frame.

    Attributes:
        v: forward speed [m/s].
        omega: yaw rate [rad/s], positive counter-clockwise.
        vy: lateral speed [m/s], non-zero only for holonomic robots.
    """

    v: float
    omega: float
    vy: float = 0.0

    def is_finite(self) -> bool:
        return math.isfinite(self.v) and math.isfinite(self.omega) and math.isfinite(self.vy)

    @property
    def speed(self) -> float:
        """Magnitude of the translational velocity [m/s]."""
        return math.hypot(self.v, self.vy)

    def as_dict(self) -> dict[str, float]:
        return {"v": float(self.v), "omega": float(self.omega), "vy": float(self.vy)}


ZERO_TWIST = Twist2D(0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Trajectory:
    """A timed path.

    Attributes:
        poses: ``(N, 3)`` array of ``x [m], y [m], theta [rad]``; row 0 is the start.
        times_s: ``(N,)`` non-decreasing times from the start [s].
        speeds_mps: ``(N,)`` planned forward speed at each pose [m/s].
        frame: frame of ``poses``.
    """

    poses: FloatArray
    times_s: FloatArray
    speeds_mps: FloatArray
    frame: Frame = Frame.ROBOT

    def __post_init__(self) -> None:
        poses = np.asarray(self.poses, dtype=float)
        times = np.asarray(self.times_s, dtype=float)
        speeds = np.asarray(self.speeds_mps, dtype=float)
        if poses.ndim != 2 or poses.shape[1] != 3 or poses.shape[0] < 1:
            raise InputError("trajectory.poses", "an (N, 3) array with N >= 1", f"shape {poses.shape}")
        n = poses.shape[0]
        if times.shape != (n,):
            raise InputError("trajectory.times_s", f"shape ({n},)", f"shape {times.shape}")
        if speeds.shape != (n,):
            raise InputError("trajectory.speeds_mps", f"shape ({n},)", f"shape {speeds.shape}")
        object.__setattr__(self, "poses", poses)
        object.__setattr__(self, "times_s", times)
        object.__setattr__(self, "speeds_mps", speeds)

    def __len__(self) -> int:
        return int(self.poses.shape[0])

    @property
    def xy(self) -> FloatArray:
        return self.poses[:, :2]

    def is_finite(self) -> bool:
        return bool(
            np.isfinite(self.poses).all()
            and np.isfinite(self.times_s).all()
            and np.isfinite(self.speeds_mps).all()
        )

    def length_m(self) -> float:
        """Arc length of the path [m]."""
        if len(self) < 2:
            return 0.0
        return float(np.linalg.norm(np.diff(self.xy, axis=0), axis=1).sum())

    @staticmethod
    def from_xy(xy: FloatArray, dt_s: float, frame: Frame = Frame.ROBOT,
                start_theta: float | None = None) -> Trajectory:
        """Build a trajectory from waypoints spaced ``dt_s`` apart in time.

        Headings follow the segment directions; speeds are segment length / dt.
        """
        xy = np.asarray(xy, dtype=float)
        n = xy.shape[0]
        seg = np.diff(xy, axis=0)
        seg_len = np.linalg.norm(seg, axis=1)
        theta = np.zeros(n)
        if n > 1:
            heading = np.arctan2(seg[:, 1], seg[:, 0])
            # a zero-length segment keeps the previous heading
            for i in range(n - 1):
                if seg_len[i] < 1e-9:
                    heading[i] = heading[i - 1] if i > 0 else (start_theta or 0.0)
            theta[:-1] = heading
            theta[-1] = heading[-1]
        if start_theta is not None:
            theta[0] = start_theta if n == 1 or seg_len[0] < 1e-9 else theta[0]
        speeds = np.zeros(n)
        if n > 1:
            speeds[:-1] = seg_len / dt_s
            speeds[-1] = 0.0
        poses = np.column_stack([xy, theta])
        return Trajectory(poses, np.arange(n) * dt_s, speeds, frame)


@dataclass(frozen=True)
class TrackedObject:
    """An object known to perception, in the robot frame.

    Attributes:
        object_id: stable track identifier.
        position: ``(2,)`` centre ``x, y`` [m].
        velocity: ``(2,)`` ``vx, vy`` [m/s].
        radius_m: radius of the object's footprint [m].
        score: social score in [-1, 5]; ``None`` means "not analysed yet" and the
            costmap uses the default score.
        label: text tag from the detector.
        stamp_s: time of the track's last update [s] (``None``: not known).
        box_xyxy: the object's last image box ``(x0, y0, x1, y1)`` [px], ``None`` if not seen by a camera.
        velocity_cov: ``(2, 2)`` covariance of ``velocity`` [(m/s)^2] (robot frame), ``None`` if not known.
        tags: free-form attributes (from the detector or a tagger).
    """

    object_id: int
    position: FloatArray
    velocity: FloatArray
    radius_m: float = 0.3
    score: float | None = None
    label: str = "person"
    stamp_s: float | None = None
    box_xyxy: tuple[float, float, float, float] | None = None
    velocity_cov: FloatArray | None = None
    tags: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", np.asarray(self.position, dtype=float).reshape(2))
        object.__setattr__(self, "velocity", np.asarray(self.velocity, dtype=float).reshape(2))
        if self.velocity_cov is not None:
            object.__setattr__(self, "velocity_cov", np.asarray(self.velocity_cov, dtype=float).reshape(2, 2))

    def is_finite(self) -> bool:
        ok = bool(np.isfinite(self.position).all() and np.isfinite(self.velocity).all())
        ok = ok and math.isfinite(self.radius_m)
        return ok and (self.score is None or math.isfinite(self.score))


@dataclass(frozen=True)
class CostmapGrid:
    """A robot-centred bird's-eye grid of costs.

    Cell ``[i, j]`` (row ``i`` along y, column ``j`` along x) covers
    ``[origin_x + j*res, origin_x + (j+1)*res) x [origin_y + i*res, origin_y + (i+1)*res)``;
    its value is taken to sit at the cell centre.

    Attributes:
        cost: ``(ny, nx)`` total cost.
        resolution_m: cell size [m].
        origin_xy: ``(x, y)`` of the lower-left corner of cell ``[0, 0]`` [m].
        frame: frame of the grid.
        lethal: ``(ny, nx)`` bool, cells inside inflated obstacles.
        layers: the individual terms (``goal``, ``obs``, ``obj``, ``trav``, ``reflex``),
            unweighted, for inspection and pictures.
    """

    cost: FloatArray
    resolution_m: float
    origin_xy: tuple[float, float]
    frame: Frame = Frame.ROBOT
    lethal: NDArray[np.bool_] | None = None
    layers: dict[str, FloatArray] = field(default_factory=dict)

    @property
    def shape(self) -> tuple[int, int]:
        return (int(self.cost.shape[0]), int(self.cost.shape[1]))

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(xmin, xmax, ymin, ymax)`` [m] of the grid."""
        ny, nx = self.shape
        x0, y0 = self.origin_xy
        return (x0, x0 + nx * self.resolution_m, y0, y0 + ny * self.resolution_m)

    def layer(self, name: str) -> CostmapGrid:
        """One of :attr:`layers` as a grid of its own (same geometry), for :meth:`value` lookups."""
        return CostmapGrid(self.layers[name], self.resolution_m, self.origin_xy, self.frame)

    def world_to_cell(self, xy: FloatArray) -> NDArray[np.int64]:
        """Cell indices ``(row, col)`` containing the points; may be out of bounds."""
        xy = np.asarray(xy, dtype=float)
        col = np.floor((xy[..., 0] - self.origin_xy[0]) / self.resolution_m).astype(np.int64)
        row = np.floor((xy[..., 1] - self.origin_xy[1]) / self.resolution_m).astype(np.int64)
        return np.stack([row, col], axis=-1)

    def cell_centres(self) -> tuple[FloatArray, FloatArray]:
        """``(X, Y)`` arrays of cell-centre coordinates [m], each ``(ny, nx)``."""
        ny, nx = self.shape
        xs = self.origin_xy[0] + (np.arange(nx) + 0.5) * self.resolution_m
        ys = self.origin_xy[1] + (np.arange(ny) + 0.5) * self.resolution_m
        return np.meshgrid(xs, ys)

    def _continuous(self, xy: FloatArray) -> tuple[FloatArray, FloatArray]:
        xy = np.asarray(xy, dtype=float)
        u = (xy[..., 0] - self.origin_xy[0]) / self.resolution_m - 0.5
        w = (xy[..., 1] - self.origin_xy[1]) / self.resolution_m - 0.5
        return u, w

    def value(self, xy: FloatArray) -> FloatArray:
        """Bilinear interpolation of ``cost`` at points ``(..., 2)``; clamped at the border."""
        val, _ = self.value_and_gradient(xy)
        return val

    def value_and_gradient(self, xy: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Bilinear value and its exact gradient ``d value / d (x, y)`` [cost/m].

        Outside the grid the border value is used and the gradient is zero along
        the clamped axis.
        """
        ny, nx = self.shape
        u, w = self._continuous(xy)
        uc = np.clip(u, 0.0, nx - 1.0)
        wc = np.clip(w, 0.0, ny - 1.0)
        j0 = np.minimum(np.floor(uc).astype(np.int64), max(nx - 2, 0))
        i0 = np.minimum(np.floor(wc).astype(np.int64), max(ny - 2, 0))
        j1 = np.minimum(j0 + 1, nx - 1)
        i1 = np.minimum(i0 + 1, ny - 1)
        fu = uc - j0
        fw = wc - i0
        c = self.cost
        c00 = c[i0, j0]
        c01 = c[i0, j1]
        c10 = c[i1, j0]
        c11 = c[i1, j1]
        val = (c00 * (1 - fu) * (1 - fw) + c01 * fu * (1 - fw) + c10 * (1 - fu) * fw + c11 * fu * fw)
        du = ((c01 - c00) * (1 - fw) + (c11 - c10) * fw) / self.resolution_m
        dw = ((c10 - c00) * (1 - fu) + (c11 - c01) * fu) / self.resolution_m
        du = np.where((u < 0) | (u > nx - 1), 0.0, du)
        dw = np.where((w < 0) | (w > ny - 1), 0.0, dw)
        return val, np.stack([du, dw], axis=-1)

    def is_lethal(self, xy: FloatArray) -> NDArray[np.bool_]:
        """True where a point lies in a lethal cell; points off the grid are not lethal."""
        if self.lethal is None:
            return np.zeros(np.asarray(xy).shape[:-1], dtype=bool)
        rc = self.world_to_cell(xy)
        ny, nx = self.shape
        inside = (rc[..., 0] >= 0) & (rc[..., 0] < ny) & (rc[..., 1] >= 0) & (rc[..., 1] < nx)
        out = np.zeros(rc.shape[:-1], dtype=bool)
        out[inside] = self.lethal[rc[..., 0][inside], rc[..., 1][inside]]
        return out


@dataclass(frozen=True)
class CostInjection:
    """Extra cost for the next costmap: discs around points, robot frame.

    Written by the reflex-zone guard, read by the costmap builder.

    Attributes:
        points_xy: ``(K, 2)`` disc centres [m].
        costs: ``(K,)`` cost inside each disc, in ``[0, costmap.reflex_cost_max]``.
        radius_m: disc radius [m].
    """

    points_xy: FloatArray
    costs: FloatArray
    radius_m: float


@dataclass(frozen=True)
class TraversableMask:
    """Bird's-eye boolean grid of traversable ground (True = traversable).

    Same cell convention as :class:`CostmapGrid`; it may have its own geometry.
    """

    mask: NDArray[np.bool_]
    resolution_m: float
    origin_xy: tuple[float, float]
    frame: Frame = Frame.ROBOT


class RobotModel(str, enum.Enum):
    """Kinematic model of the base."""

    UNICYCLE = "unicycle"
    HOLONOMIC = "holonomic"
