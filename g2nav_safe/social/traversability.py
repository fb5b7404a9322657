"""Ground labels seen by the camera -> the bird's-eye traversable mask of the costmap's ``C_trav``.

A cell of the ground plane (``z = 0``, robot frame) with centre ``X = (x, y, 0)`` is seen at
pixel ``[u, v, 1]^T ~ K (R X + t)`` (:class:`~g2nav_safe.perception.camera_model.CameraModel`):
its label is the label image's value at the pixel containing that point (nearest pixel);
cells behind the camera or outside the image are unknown (-1). A pixel shows the first
surface along its ray, so a person or a wall in front of the ground gives that cell the
person's or the wall's label: the memory keeps only ground labels (``GROUND_KINDS``), so an
occluder never erases the ground remembered under it. Far away a pixel row covers much
ground (:func:`ground_footprint_m`), so the memory writes only cells where it covers little;
nearer views refine the far ones as the robot moves on (the newest label wins).

:class:`TraversabilityMemory` keeps, in the ``odom`` frame, each seen cell's newest ground
label over a rolling square window around the robot, and turns it into a robot-frame
:class:`~g2nav_safe.types.TraversableMask` in the costmap's geometry (``n = round(size_m /
resolution_m)`` cells a side, cell ``[0, 0]``'s lower-left corner at ``(-n res / 2, -n res /
2)``, row ``i`` along robot y, column ``j`` along robot x; the same as the ground-truth
perception's ``World.traversable_mask``). A cell is non-traversable only when its
remembered label is one of ``non_traversable_labels``: unseen ground and every other label
count as traversable. ``C_trav`` thereby penalises ground *seen* to be off limits (a road,
a car park); it is a preference, not a safety layer: the LiDAR obstacle layer and the
guards own safety and never read this mask.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from g2nav_safe.errors import InputError
from g2nav_safe.geometry import to_odom_frame
from g2nav_safe.social.segment import GROUND_KINDS
from g2nav_safe.types import FloatArray, Frame, Pose2D, TraversableMask

__all__ = ["TraversabilityMemory", "check_label_image", "ground_footprint_m", "ground_labels_at",
           "ground_labels_on_grid"]

logger = logging.getLogger(__name__)

#: the largest grid side accepted [cells] (the costmap allows 2000)
_MAX_CELLS = 20000
#: below this many seen samples the update's search block is not trusted (see :func:`_visible_span`)
_FEW_SAMPLES = 12


def check_label_image(labels: Any, names: Sequence[str], camera: Any, field: str = "labels") -> NDArray[np.int16]:
    """``labels`` as an ``(H, W)`` int16 image of the camera's size whose ids index ``names``.

    Raises:
        InputError: ``camera`` is not a camera model, ``names`` not a sequence of strings, or
            ``labels`` not an integer image of shape ``(camera.height_px, camera.width_px)``
            with ids in ``-1 .. len(names) - 1`` (the field is named).
    """
    if not all(hasattr(camera, a) for a in ("P", "width_px", "height_px")):
        raise InputError("camera", "a CameraModel (g2nav_safe.perception.camera_model)", type(camera).__name__)
    if isinstance(names, str) or not all(isinstance(n, str) for n in names):
        raise InputError("names", "a sequence of label names (str)", repr(names)[:80])
    arr = np.asarray(labels)
    shape = (camera.height_px, camera.width_px)
    if arr.shape != shape:
        raise InputError(field, f"an (H, W) = {shape} label image (the camera's size)", f"shape {arr.shape}")
    if not np.issubdtype(arr.dtype, np.integer):
        raise InputError(field, "an integer label image", f"dtype {arr.dtype}")
    if arr.size and (int(arr.min()) < -1 or int(arr.max()) >= len(names)):
        raise InputError(field, f"label ids in -1..{len(names) - 1} (indices of names)",
                         f"range {int(arr.min())}..{int(arr.max())}")
    return arr.astype(np.int16, copy=False)


def ground_footprint_m(camera: Any, x: Any, y: Any) -> FloatArray:
    """The ground length one pixel row covers along the line of sight at ground points ``(x, y, 0)`` [m].

    With ``h`` the camera's height and ``d`` the horizontal distance from it, the ray's angle
    below the horizon is ``atan(h / d)`` and one pixel spans ``1 / fy`` [rad], so a pixel covers
    ``(d^2 + h^2) / (h fy)`` of ground (pitch neglected): a label read there is uncertain by
    half of that. ``inf`` for a camera at or below the ground.
    """
    c = camera.position_robot
    h = float(c[2])
    if not h > 0.0:
        return np.full(np.shape(x), np.inf)
    d2 = (np.asarray(x) - c[0]) ** 2 + (np.asarray(y) - c[1]) ** 2
    return (d2 + h * h) / (h * camera.fy)


def _in_view(camera: Any, r0: FloatArray, r1: FloatArray, w: FloatArray,
             front: NDArray[np.bool_]) -> tuple[NDArray[np.bool_], FloatArray, FloatArray]:
    """``(ok, u, v)`` of homogeneous image points ``(r0, r1, w)``: ``u = r0 / w``, ``v = r1 / w``
    [px], ``ok`` where ``front`` and inside the image."""
    wz = np.where(front, w, 1.0)
    u = r0 / wz
    v = r1 / wz
    return front & (u >= 0.0) & (u < camera.width_px) & (v >= 0.0) & (v < camera.height_px), u, v


def _pixels(labels: NDArray[np.int16], camera: Any, r0: FloatArray, r1: FloatArray, w: FloatArray,
            front: NDArray[np.bool_]) -> NDArray[np.int16]:
    """The labels at homogeneous image points ``(r0, r1, w)`` where ``front`` and inside the image; -1 elsewhere."""
    ok, u, v = _in_view(camera, r0, r1, w, front)
    out = np.full(w.shape, -1, dtype=np.int16)
    out[ok] = labels[v[ok].astype(np.intp), u[ok].astype(np.intp)]
    return out


def _lookup(labels: NDArray[np.int16], camera: Any, x: FloatArray, y: FloatArray) -> NDArray[np.int16]:
    """Label of the pixel seeing each ground point ``(x, y, 0)`` (robot frame), -1 where none does."""
    P = camera.P
    w = P[2, 0] * x + P[2, 1] * y + P[2, 3]  # the optical-axis depth
    return _pixels(labels, camera, P[0, 0] * x + P[0, 1] * y + P[0, 3], P[1, 0] * x + P[1, 1] * y + P[1, 3], w,
                   w > 1e-6)


def _grid_projection(camera: Any, ax: FloatArray, ay: FloatArray, c: float, s: float,
                     max_footprint_m: float) -> tuple[FloatArray, FloatArray, FloatArray, NDArray[np.bool_]]:
    """Homogeneous image points ``(r0, r1, w)`` and ``front`` of the ground points ``(ax[j], ay[i])``
    of a frame rotated from the robot frame (robot ``x = c ax + s ay``, ``y = -s ax + c ay``), each
    ``(len(ay), len(ax))``. ``front`` also drops the cells where a pixel covers more than
    ``max_footprint_m`` of ground (:func:`ground_footprint_m`).

    Every homogeneous coordinate is affine in ``(ax, ay)``, so it is an outer sum of two 1-D
    arrays: no per-cell transform.
    """
    P = camera.P
    rows = []
    for k in range(3):
        a, b = P[k, 0] * c - P[k, 1] * s, P[k, 0] * s + P[k, 1] * c
        rows.append((a * ax)[None, :] + (b * ay + P[k, 3])[:, None])
    front = rows[2] > 1e-6
    if math.isfinite(max_footprint_m):
        cam = camera.position_robot
        h = float(cam[2])
        if not h > 0.0:
            front[...] = False
        else:
            cx, cy = c * cam[0] - s * cam[1], s * cam[0] + c * cam[1]  # the camera in the (ax, ay) frame
            d2 = ((ax - cx) ** 2)[None, :] + ((ay - cy) ** 2)[:, None]
            front &= d2 <= max_footprint_m * h * camera.fy - h * h
    return rows[0], rows[1], rows[2], front


def _lookup_grid(labels: NDArray[np.int16], camera: Any, ax: FloatArray, ay: FloatArray, c: float, s: float,
                 max_footprint_m: float = math.inf) -> NDArray[np.int16]:
    """:func:`_lookup` on a grid (see :func:`_grid_projection`); ``(len(ay), len(ax))``."""
    return _pixels(labels, camera, *_grid_projection(camera, ax, ay, c, s, max_footprint_m))


def _visible_span(camera: Any, ax: FloatArray, ay: FloatArray, c: float, s: float, max_footprint_m: float,
                  step: int = 4) -> tuple[slice, slice]:
    """``(columns, rows)`` of the grid (see :func:`_grid_projection`) holding every cell the camera
    sees, found on every ``step``-th cell (and the last) and widened by two samples each way.

    Why that suffices: the seen ground is convex (the image's half-planes on the ground, cut by
    the footprint's disc and the window), contains the wide patch just ahead of the camera, and
    its corners are no sharper than 45 degrees (a field-of-view edge from near the window's
    centre meets the window's sides at >= 45 degrees and the disc at 90), so it cannot reach
    more than a sample past the last sample row or column it covers. A patch seen by fewer
    than :data:`_FEW_SAMPLES` samples may be a sliver between them: then the whole grid is
    returned (the exact, slower path; also when no sample is seen).
    """
    ix = np.unique(np.r_[np.arange(0, len(ax), step), len(ax) - 1])
    iy = np.unique(np.r_[np.arange(0, len(ay), step), len(ay) - 1])
    ok, _, _ = _in_view(camera, *_grid_projection(camera, ax[ix], ay[iy], c, s, max_footprint_m))
    if np.count_nonzero(ok) < _FEW_SAMPLES:
        return slice(None), slice(None)
    cols, rows = np.flatnonzero(ok.any(axis=0)), np.flatnonzero(ok.any(axis=1))
    return (slice(int(ix[max(int(cols[0]) - 2, 0)]), int(ix[min(int(cols[-1]) + 2, len(ix) - 1)]) + 1),
            slice(int(iy[max(int(rows[0]) - 2, 0)]), int(iy[min(int(rows[-1]) + 2, len(iy) - 1)]) + 1))


def ground_labels_at(labels: Any, names: Sequence[str], camera: Any, xy: Any) -> NDArray[np.int16]:
    """The label the camera sees at ground points ``xy`` ``(N, 2)`` (robot frame, ``z = 0``) [m].

    Returns:
        ``(N,)`` int16 ids into ``names``; -1 behind the camera, outside the image or unknown.

    Raises:
        InputError: a bad label image (see :func:`check_label_image`) or ``xy`` not finite ``(N, 2)``.
    """
    lab = check_label_image(labels, names, camera)
    try:
        pts = np.asarray(xy, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError("xy", "a finite (N, 2) array [m]", repr(xy)[:80]) from exc
    if pts.ndim != 2 or pts.shape[1] != 2 or not np.isfinite(pts).all():
        raise InputError("xy", "a finite (N, 2) array [m]", f"shape {pts.shape}")
    return _lookup(lab, camera, pts[:, 0], pts[:, 1])


def ground_labels_on_grid(labels: Any, names: Sequence[str], camera: Any, xs: Any, ys: Any) -> NDArray[np.int16]:
    """The label the camera sees at each cell centre of a robot-frame grid on the ground plane.

    Args:
        labels: ``(H, W)`` integer label image of the camera's size, ids into ``names`` (-1 unknown).
        names: the name of each label id.
        camera: the :class:`~g2nav_safe.perception.camera_model.CameraModel` that took the image.
        xs: ``(nx,)`` cell-centre x [m] (robot frame, columns).
        ys: ``(ny,)`` cell-centre y [m] (robot frame, rows).

    Returns:
        ``(ny, nx)`` int16 label ids; -1 for cells behind the camera, outside the image, or unknown.

    Raises:
        InputError: a bad label image (see :func:`check_label_image`), or ``xs``/``ys`` not finite 1-D.
    """
    lab = check_label_image(labels, names, camera)
    axes = []
    for field, v in (("xs", xs), ("ys", ys)):
        a = np.asarray(v, dtype=float)
        if a.ndim != 1 or not np.isfinite(a).all():
            raise InputError(field, "a finite 1-D array of cell centres [m]", f"shape {a.shape}")
        axes.append(a)
    return _lookup_grid(lab, camera, axes[0], axes[1], 1.0, 0.0)


def _check_pose(pose: Any) -> Pose2D:
    try:
        p = Pose2D(float(pose[0]), float(pose[1]), float(pose[2]), Frame.ODOM)
    except (TypeError, ValueError, IndexError) as exc:
        raise InputError("pose", "a Pose2D (x [m], y [m], theta [rad]) in odom", repr(pose)[:80]) from exc
    if not p.is_finite():
        raise InputError("pose", "a finite Pose2D (x [m], y [m], theta [rad]) in odom", f"got {tuple(p[:3])}")
    return p


def _positive(field: str, value: Any, hi: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise InputError(field, f"a finite number in (0, {hi}] [m]", repr(value)) from exc
    if not (math.isfinite(v) and 0.0 < v <= hi):
        raise InputError(field, f"a finite number in (0, {hi}] [m]", f"got {v!r}")
    return v


def _label_set(field: str, value: Any) -> frozenset[str]:
    if isinstance(value, str) or not all(isinstance(v, str) for v in value):
        raise InputError(field, "a sequence of label names (str)", repr(value)[:80])
    return frozenset(value)


class TraversabilityMemory:
    """The newest ground label of each cell seen, in ``odom``, over a rolling window around the robot.

    Storage is a ring buffer of ``M x M`` cells (``M`` the power of two >= ``N = ceil(window_m
    / resolution_m)``): the odom cell ``(gx, gy) = floor(p / resolution_m)`` lives in slot
    ``(gx mod M, gy mod M)`` with its key, so the ``N`` consecutive cells of any window map to
    distinct slots and the robot's motion costs nothing. Each update first clears the slots
    whose cell has left the window centred on the robot (the memory forgets ground more than
    ``window_m / 2`` away along odom x or y), then projects only the block of the window the
    camera can see; a mask gathers only the block around the remembered off-limits cells.
    One update from a 1280 x 720 label image plus a 20 m mask at 0.1 m: about 1.5 ms
    (``g2nav-safe bench``).

    Args:
        resolution_m: cell size of the memory [m].
        window_m: side of the remembered square, centred on the robot [m].
        ground_labels: the labels remembered (others, such as ``person`` or ``wall``, occlude
            the ground and leave the cell as it was).
        max_footprint_m: cells where one pixel row covers more ground than this
            (:func:`ground_footprint_m`; far away, near the horizon) are not written [m]: their
            label could belong to ground half a footprint nearer or farther. 0.3 m is about
            8.7 m ahead for the simulator's camera (0.4 m up, fy = 640 px).

    Raises:
        InputError: a resolution, window or footprint that is not a positive number, or
            more than 20000 cells a side.
    """

    def __init__(self, resolution_m: float = 0.1, window_m: float = 20.0,
                 ground_labels: Sequence[str] = GROUND_KINDS, max_footprint_m: float = 0.3) -> None:
        self.resolution_m = _positive("resolution_m", resolution_m, 10.0)
        self.window_m = _positive("window_m", window_m, 1000.0)
        self.max_footprint_m = _positive("max_footprint_m", max_footprint_m, math.inf)
        n = math.ceil(self.window_m / self.resolution_m - 1e-9)
        if n > _MAX_CELLS:
            raise InputError("window_m", f"at most {_MAX_CELLS} cells a side at {self.resolution_m} m",
                             f"{self.window_m} m -> {n} cells")
        self._n = max(n, 1)
        # the ring's side: a power of two >= N, so ``g & (M - 1)`` is ``g mod M`` (negative g too)
        self._m = 1 << (self._n - 1).bit_length()
        self.ground_labels = _label_set("ground_labels", ground_labels)
        self.names: list[str] = []  # the memory's own label vocabulary (id order)
        # slot [gy mod M, gx mod M] holds odom cell (kx, ky)'s label and the stamp of its image
        self._label = np.full((self._m, self._m), -1, dtype=np.int16)
        self._kx = np.zeros((self._m, self._m), dtype=np.int64)
        self._ky = np.zeros((self._m, self._m), dtype=np.int64)
        self._stamp = np.full((self._m, self._m), -np.inf)
        self._robot_cell: tuple[int, int] | None = None

    @classmethod
    def from_settings(cls, settings: Any) -> TraversabilityMemory:
        """The memory for a stack: cells of ``costmap.resolution_m``, a window large enough that
        the costmap's square (``costmap.size_m`` a side, any heading) lies inside it.

        Raises:
            InputError: ``settings`` is not a :class:`~g2nav_safe.config.StackSettings`.
        """
        costmap = getattr(settings, "costmap", None)
        if costmap is None or not hasattr(costmap, "size_m") or not hasattr(costmap, "resolution_m"):
            raise InputError("settings", "a StackSettings (with a costmap section)", type(settings).__name__)
        # the mask's corners are size / sqrt(2) from the robot; one cell more for the robot's own cell
        window = math.ceil(costmap.size_m * math.sqrt(2.0) / costmap.resolution_m + 2.0) * costmap.resolution_m
        return cls(resolution_m=costmap.resolution_m, window_m=window)

    # ------------------------------------------------------------------ geometry

    def _cell(self, xy: FloatArray) -> NDArray[np.int64]:
        return np.floor(xy / self.resolution_m).astype(np.int64)

    def _window_cells(self, centre: tuple[int, int]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """The odom cell indices ``(gx, gy)`` (each ``(N,)``) of the window around ``centre``."""
        h = self._n // 2
        return np.arange(centre[0] - h, centre[0] - h + self._n), np.arange(centre[1] - h, centre[1] - h + self._n)

    def _in_window(self, gx: NDArray[np.int64], gy: NDArray[np.int64], centre: tuple[int, int]) -> NDArray[np.bool_]:
        h = self._n // 2
        return ((gx >= centre[0] - h) & (gx < centre[0] - h + self._n)
                & (gy >= centre[1] - h) & (gy < centre[1] - h + self._n))

    # ------------------------------------------------------------------ update

    def _vocabulary_ids(self, names: Sequence[str]) -> NDArray[np.int16]:
        """Memory id of each of ``names`` (-1 for the non-ground ones); the last entry maps -1 -> -1."""
        ids = []
        for name in names:
            if name not in self.ground_labels:
                ids.append(-1)
                continue
            if name not in self.names:
                self.names.append(name)
            ids.append(self.names.index(name))
        return np.array(ids + [-1], dtype=np.int16)

    def update(self, pose: Pose2D, labels: Any, names: Sequence[str], camera: Any, stamp_s: float) -> int:
        """Remember what the camera sees of the ground from ``pose``.

        Every cell of the window around the robot is projected through ``camera``; cells
        seen with a ground label, where a pixel covers at most ``max_footprint_m``, take it
        unless the memory holds a label newer than ``stamp_s``.

        Args:
            pose: the robot's pose in ``odom`` when the image was taken.
            labels: ``(H, W)`` integer label image of the camera's size (ids into ``names``, -1 unknown).
            names: the name of each label id.
            camera: the camera model (robot frame) that took the image.
            stamp_s: the image's time [s].

        Returns:
            The number of cells written.

        Raises:
            InputError: a non-finite pose or stamp, or a bad label image (see
                :func:`check_label_image`: its shape must be the camera's).
        """
        p = _check_pose(pose)
        try:
            stamp = float(stamp_s)
        except (TypeError, ValueError) as exc:
            raise InputError("stamp_s", "a finite time [s]", repr(stamp_s)) from exc
        if not math.isfinite(stamp):
            raise InputError("stamp_s", "a finite time [s]", f"got {stamp!r}")
        lab = check_label_image(labels, names, camera)
        centre = tuple(int(c) for c in self._cell(np.array([p.x, p.y])))
        self._forget_outside(centre)
        self._robot_cell = centre
        gxs, gys = self._window_cells(centre)
        c, s = math.cos(p.theta), math.sin(p.theta)
        # robot frame = odom rotated by -theta about the robot: x = c dx + s dy, y = -s dx + c dy
        ax, ay = (gxs + 0.5) * self.resolution_m - p.x, (gys + 0.5) * self.resolution_m - p.y
        span = _visible_span(camera, ax, ay, c, s, self.max_footprint_m)
        gxs, gys, ax, ay = gxs[span[0]], gys[span[1]], ax[span[0]], ay[span[1]]
        seen = _lookup_grid(lab, camera, ax, ay, c, s, self.max_footprint_m)
        mem_id = self._vocabulary_ids(names)[seen]  # seen == -1 picks the trailing -1
        # the window's N <= M consecutive cells a side land in distinct slots
        sy, sx = np.ix_(gys & (self._m - 1), gxs & (self._m - 1))
        gy, gx = np.broadcast_arrays(gys[:, None], gxs[None, :])
        write = (mem_id >= 0) & (self._stamp[sy, sx] <= stamp)
        rows, cols = np.broadcast_arrays(sy, sx)
        rows, cols = rows[write], cols[write]
        self._label[rows, cols] = mem_id[write]
        self._kx[rows, cols] = gx[write]
        self._ky[rows, cols] = gy[write]
        self._stamp[rows, cols] = stamp
        return int(write.sum())

    def _forget_outside(self, centre: tuple[int, int]) -> None:
        """Clear the slots whose cell is outside the window around ``centre``."""
        if self._robot_cell == centre:
            return
        stale = (self._label >= 0) & ~self._in_window(self._kx, self._ky, centre)
        self._label[stale] = -1
        self._stamp[stale] = -np.inf

    # ------------------------------------------------------------------ queries

    def labels_at(self, pose: Pose2D, xy: Any) -> list[str | None]:
        """The remembered label at robot-frame points ``xy`` ``(N, 2)`` [m] of ``pose`` (``None`` = unseen)."""
        p = _check_pose(pose)
        pts = np.asarray(xy, dtype=float).reshape(-1, 2)
        g = self._cell(to_odom_frame(p, pts))
        ids = self._ids_at(p, g[:, 0], g[:, 1])
        return [self.names[i] if i >= 0 else None for i in ids.tolist()]

    def _ids_at(self, pose: Pose2D, gx: NDArray[np.int64], gy: NDArray[np.int64]) -> NDArray[np.int16]:
        """The memory's label id of odom cells ``(gx, gy)`` (-1 = unseen or outside the window)."""
        sx, sy = gx & (self._m - 1), gy & (self._m - 1)
        hit = (self._kx[sy, sx] == gx) & (self._ky[sy, sx] == gy)
        centre = tuple(int(c) for c in self._cell(np.array([pose.x, pose.y])))
        hit &= self._in_window(gx, gy, centre)
        return np.where(hit, self._label[sy, sx], np.int16(-1)).astype(np.int16)

    def mask(self, pose: Pose2D, size_m: float, resolution_m: float, traversable_labels: Sequence[str],
             non_traversable_labels: Sequence[str]) -> TraversableMask | None:
        """The robot-frame traversable mask around ``pose``, in the costmap's geometry.

        A cell is False (non-traversable) only when the memory's label at its centre is in
        ``non_traversable_labels``; unseen cells and every other label are True (see the
        module docstring: ``C_trav`` penalises ground seen to be off limits).

        Args:
            pose: the robot's pose in ``odom``.
            size_m: side of the square mask [m] (the costmap's ``size_m``).
            resolution_m: its cell size [m] (the costmap's ``resolution_m``).
            traversable_labels: the labels the robot may use (``social.traversable_labels``);
                they and labels in neither list count as traversable.
            non_traversable_labels: the labels it must keep off (``social.non_traversable_labels``).

        Returns:
            The mask, or ``None`` when no cell of it is known to be non-traversable.

        Raises:
            InputError: a non-finite pose, a size or resolution giving no cells (or more than
                20000 a side), label lists that are not strings or share a label.
        """
        p = _check_pose(pose)
        res = _positive("resolution_m", resolution_m, 10.0)
        size = _positive("size_m", size_m, 1e5)
        n = round(size / res)
        if not 1 <= n <= _MAX_CELLS:
            raise InputError("size_m", f"a side giving 1..{_MAX_CELLS} cells at {res} m", f"{size} m -> {n} cells")
        allowed = _label_set("traversable_labels", traversable_labels)
        banned = _label_set("non_traversable_labels", non_traversable_labels)
        if allowed & banned:
            raise InputError("non_traversable_labels", "labels not also in traversable_labels",
                             f"both: {sorted(allowed & banned)}")
        bad = np.array([name in banned for name in self.names] + [False], dtype=bool)
        if not bad.any():
            return None
        slots = np.flatnonzero(bad[self._label])  # -1 (empty) picks the trailing False
        if slots.size == 0:
            return None
        origin = (-n * res / 2.0, -n * res / 2.0)
        c, s = math.cos(p.theta), math.sin(p.theta)
        # only the block of mask cells within half a memory cell's diagonal of a banned cell can be off
        dx = (self._kx.ravel()[slots] + 0.5) * self.resolution_m - p.x
        dy = (self._ky.ravel()[slots] + 0.5) * self.resolution_m - p.y
        xr, yr = c * dx + s * dy, -s * dx + c * dy
        pad = 0.75 * self.resolution_m + res
        j0, j1 = (int(np.clip(np.floor((v - origin[0]) / res), 0, n)) for v in (xr.min() - pad, xr.max() + pad + res))
        i0, i1 = (int(np.clip(np.floor((v - origin[1]) / res), 0, n)) for v in (yr.min() - pad, yr.max() + pad + res))
        if j0 >= j1 or i0 >= i1:
            return None
        xs = origin[0] + (np.arange(j0, j1) + 0.5) * res
        ys = origin[1] + (np.arange(i0, i1) + 0.5) * res
        # odom x = px + c x - s y, y = py + s x + c y: outer sums over columns (x) and rows (y)
        gx = np.floor(((p.x + c * xs)[None, :] + (-s * ys)[:, None]) / self.resolution_m)
        gy = np.floor(((p.y + s * xs)[None, :] + (c * ys)[:, None]) / self.resolution_m)
        block = bad[self._ids_at(p, gx.astype(np.int64), gy.astype(np.int64))]
        if not block.any():
            return None
        off = np.zeros((n, n), dtype=bool)
        off[i0:i1, j0:j1] = block
        return TraversableMask(mask=~off, resolution_m=res, origin_xy=origin, frame=Frame.ROBOT)

    def clear(self) -> None:
        """Forget everything (a new episode, a relocalisation)."""
        self._label.fill(-1)
        self._stamp.fill(-np.inf)
        self._robot_cell = None


def bench_traversability_case(window_m: float = 20.0, resolution_m: float = 0.1) -> Any:
    """A callable for the bench: one memory update from a 1280 x 720 label image (the simulator's
    camera) and one robot-frame mask of ``window_m`` a side at ``resolution_m``, as the loop does
    each social cycle. The image shows floor with a road across it 3-5 m ahead."""
    from g2nav_safe.config import CameraSettings
    from g2nav_safe.perception.camera_model import CameraModel
    from g2nav_safe.social.segment import LABEL_NAMES, label_id

    camera = CameraModel.from_settings(CameraSettings())
    labels = np.full((camera.height_px, camera.width_px), label_id("sky"), np.int16)
    horizon = int(camera.K[1, 2])
    labels[horizon:] = label_id("floor")
    labels[horizon + 50: horizon + 85] = label_id("road")  # rows seeing the ground ~3-5 m ahead
    memory = TraversabilityMemory(resolution_m=resolution_m, window_m=window_m)
    state = {"k": 0}

    def cycle() -> TraversableMask | None:
        state["k"] += 1
        pose = Pose2D(0.01 * state["k"], 0.0, 0.0, Frame.ODOM)
        memory.update(pose, labels, LABEL_NAMES, camera, float(state["k"]))
        return memory.mask(pose, window_m, resolution_m, ("floor",), ("road",))

    return cycle
