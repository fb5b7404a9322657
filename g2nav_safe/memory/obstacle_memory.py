"""The obstacle memory: voxels in the odom frame, cleared by rays that pass through them or by age.

What is remembered (from each cloud, with the cycle's odometry pose):

* obstacle voxels: the finite points in the costmap's height band
  (``costmap.min_height_m <= z <= costmap.max_height_m``) that perception has NOT registered to a
  tracked object (``registered`` mask False: people move, the tracker keeps them) and that lie
  outside the self filter (``reflex_zone.self_filter_radius_m``: the robot's own body moves
  with it); and drops: returns with ``z < -memory.drop_threshold_m`` (the floor of a hole, the
  road beyond a kerb) and, for each, the point where its ray crossed ``z = 0`` (there was no
  ground there: the near part of a hole, which its floor returns do not show). A voxel is ``resolution_m`` x ``resolution_m`` x ``height_step_m`` in
  odom; it keeps its newest point (odom x, y, z) and the time it was last seen;
* seen-free cells (2D, ``resolution_m``): cells where a ground return landed
  (``|z| <= memory.ground_tolerance_m``) and the cells the ray to such a return crossed
  below the band's bottom (``costmap.min_height_m``) within ``memory.free_ray_span_m`` of the
  return (a ray landing beyond a hole crossed the hole low as well, but proves no ground there),
  with the time they were last seen free.

How it is forgotten:

* raytrace clearing: a return at range ``r`` along a ray proves the space the ray crossed
  before ``r`` is free. Each frame is binned into a range image of ``clear_azimuth_bin_deg`` x
  ``clear_elevation_bin_deg`` bins as seen from the sensor (its origin is
  ``sensor.mount_x_m``, ``sensor.mount_height_m`` in the robot frame, moved by the pose);
  each bin keeps its SHORTEST return. A remembered voxel, at range ``d`` and direction
  ``(azimuth, elevation)`` from the sensor (of its point), is cleared when its bin or the
  bins just above and below it hold a return and the shortest return of the three is longer
  than ``d + clear_margin_m``: every ray of the frame in that direction went through it. A bin without a return (out of the field of
  view, nothing in range, a dropout) clears nothing, nor does a ray that stops short of the
  voxel (it hit something in front: the voxel is hidden, not free) or one in another bin
  (it passes above or beside it). So an obstacle that has left the field of view (a low
  box inside the blind zone) stays remembered. Drops are missing ground, which a ray over
  them does not disprove: they are not ray-cleared;
* age: a voxel not seen for ``max_age_s`` is dropped; a cell not seen free for
  ``free_max_age_s`` is unknown again;
* the rolling window: voxels and cells more than ``window_m / 2`` from the robot
  (per axis) are dropped.

Clearing is per remembered voxel (few voxels, many rays): the frame's points are binned
once, only the bins that hold a voxel are reduced (``np.minimum.at``), and every voxel is
tested against its bin.

Use (the stack does this, :mod:`g2nav_safe.pipeline`)::

    memory = ObstacleMemory.from_settings(settings)
    memory.update(cloud.stamp_s, pose, cloud.points_xyz, cloud.registered)
    xy = memory.remembered_xy(pose)          # (R, 2) robot frame, not seen in this frame
    view = memory.view(pose)                 # GuardInput.memory
    view.cell_state(xy_robot)                # 0 unknown, 1 seen free, 2 remembered obstacle

The memory has no clock: time comes with :meth:`ObstacleMemory.update` and
:meth:`ObstacleMemory.mark_free_disc`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from g2nav_safe.costmap.obstacles import as_points
from g2nav_safe.errors import InputError
from g2nav_safe.types import Pose2D

__all__ = ["FREE", "OBSTACLE", "UNKNOWN", "MemoryUpdate", "MemoryView", "ObstacleMemory"]

#: :meth:`MemoryView.cell_state` code: never observed (or forgotten)
UNKNOWN = 0
#: :meth:`MemoryView.cell_state` code: seen free (a ground return, or a low ray crossed it)
FREE = 1
#: :meth:`MemoryView.cell_state` code: a remembered obstacle voxel (or drop) in the column
OBSTACLE = 2

# key layout of a voxel: 21 bits x cell, 21 bits y cell, 8 bits height band
_XY_BITS = 21
_XY_OFF = 1 << (_XY_BITS - 1)
_XY_MAX = (1 << _XY_BITS) - 1
_Z_BITS = 8
_Z_MAX = (1 << _Z_BITS) - 1
#: height of the bottom of band 0 [m] (drops down to this depth have their own band)
_Z_FLOOR_M = -2.0
# a frame's voxels within the window and its point indices, packed in one int64 to sort once
_WIN_BITS = 11
_WIN_MASK = (1 << _WIN_BITS) - 1
_IDX_BITS = 64 - 1 - 2 * _WIN_BITS - _Z_BITS  # 33: up to 8.6e9 points
_IDX_MASK = (1 << _IDX_BITS) - 1
#: samples per ground ray of its part below the band's bottom (seen free)
_FREE_SAMPLES = 6


@dataclass(frozen=True)
class MemoryUpdate:
    """What one :meth:`ObstacleMemory.update` did (counts), for the evidence and the bench."""

    n_voxels: int          # remembered voxels after the update
    n_added: int           # voxels new in this update
    n_seen: int            # voxels holding a point of this frame
    n_cleared_ray: int     # voxels a ray went through
    n_cleared_age: int     # voxels older than max_age_s
    n_cleared_window: int  # voxels that left the rolling window
    n_free_marked: int     # seen-free cell writes (with repeats)
    skipped: str = ""      # why nothing was done ("" = updated)


class ObstacleMemory:
    """Obstacle voxels and seen-free cells in the odom frame (see the module docstring).

    Args:
        memory: :class:`~g2nav_safe.config.MemorySettings`.
        sensor: :class:`~g2nav_safe.config.SensorSettings` (the ray origin).
        min_height_m, max_height_m: the obstacle height band (``costmap.min_height_m``,
            ``costmap.max_height_m``).
        self_filter_radius_m: points this near the robot origin are its body (never remembered).

    Attributes:
        resolution_m: horizontal cell size [m].
        time_s: time of the last update (``None`` before the first).
        pose: odom pose of the last update (``None`` before the first).
    """

    def __init__(self, memory: Any, sensor: Any, *, min_height_m: float, max_height_m: float,
                 self_filter_radius_m: float = 0.0) -> None:
        self.settings = memory
        self.sensor = sensor
        self.resolution_m = float(memory.resolution_m)
        self.height_step_m = float(memory.height_step_m)
        self.min_height_m = float(min_height_m)
        self.max_height_m = float(max_height_m)
        self.self_filter_radius_m = float(self_filter_radius_m)
        self._n = max(4, math.ceil(float(memory.window_m) / self.resolution_m))
        self._half = self._n // 2
        self._daz = math.radians(float(memory.clear_azimuth_bin_deg))
        # elevation bins of equal tan(elevation) (one division, no arctan), clear_elevation_bin_deg
        # wide at the horizon and narrower above and below it, over the field of view and 1 deg more
        self._dtan = math.tan(math.radians(float(memory.clear_elevation_bin_deg)))
        self._tan_lo = math.tan(math.radians(max(float(sensor.lowest_elevation_deg) - 1.0, -89.5)))
        self._tan_hi = math.tan(math.radians(min(float(sensor.highest_elevation_deg) + 1.0, 89.5)))
        self._n_az = math.ceil(2.0 * math.pi / self._daz)
        self._n_el = math.ceil((self._tan_hi - self._tan_lo) / self._dtan) + 1
        self._n_bins = self._n_az * self._n_el
        self._img = np.full(self._n_bins + 1, np.inf, dtype=np.float32)  # + a slot for "no bin"
        self._wanted = np.zeros(self._n_bins + 1, dtype=bool)
        self.reset()

    @classmethod
    def from_settings(cls, settings: Any) -> ObstacleMemory:
        """The memory of a :class:`~g2nav_safe.config.StackSettings` (memory, sensor, costmap band, self filter)."""
        return cls(settings.memory, settings.sensor, min_height_m=settings.costmap.min_height_m,
                   max_height_m=settings.costmap.max_height_m,
                   self_filter_radius_m=settings.reflex_zone.self_filter_radius_m)

    def reset(self) -> None:
        """Forget everything (a new run)."""
        self._keys = np.zeros(0, dtype=np.int64)        # sorted voxel keys
        self._xyz = np.zeros((0, 3))                    # newest point of each voxel (odom)
        self._seen = np.zeros(0)                        # time each voxel was last seen [s]
        self._drop = np.zeros(0, dtype=bool)            # the voxel holds a drop
        self._hidden = np.zeros(0, dtype=bool)          # the last frame's ray stopped short of it
        self._columns: NDArray[np.int64] | None = None  # sorted column keys (cache)
        n = self._n
        # seen-free cells: a toroidal n x n grid of slots; slot (ix mod n, iy mod n) holds the cell
        # (ix, iy) whose column key is in _owner (-1: none), seen free at _free_t
        self._free_t = np.full(n * n, -np.inf)
        self._owner = np.full(n * n, -1, dtype=np.int64)
        self.time_s: float | None = None
        self.pose: Pose2D | None = None
        self.last_update: MemoryUpdate | None = None

    # -- what it holds -------------------------------------------------------------------------------
    def __len__(self) -> int:
        return int(self._keys.shape[0])

    def __repr__(self) -> str:
        return f"ObstacleMemory({len(self)} voxels, {self.resolution_m:g} m cells, t={self.time_s})"

    @property
    def voxels_xyz(self) -> NDArray[np.float64]:
        """``(K, 3)`` the remembered voxels' points, odom frame [m] (a copy)."""
        return self._xyz.copy()

    @property
    def voxels_seen_s(self) -> NDArray[np.float64]:
        """``(K,)`` when each voxel was last seen [s] (a copy)."""
        return self._seen.copy()

    @property
    def voxels_drop(self) -> NDArray[np.bool_]:
        """``(K,)`` which voxels hold a drop (a return below the ground) (a copy)."""
        return self._drop.copy()

    def remembered_xy(self, pose: Pose2D, radius_m: float | None = None, *,
                      include_seen_now: bool = False) -> NDArray[np.float64]:
        """``(R, 2)`` x, y [m] in the robot frame of ``pose`` of the remembered voxels within ``radius_m``.

        ``radius_m`` defaults to ``memory.merge_radius_m``. Voxels seen in the last update
        are left out unless ``include_seen_now`` (their points are in this frame already; not so
        a drop's, which is below the band: drops are always in),
        as are voxels within the self filter (the robot is on them: a ghost of odometry
        drift or something it already touched, and no ray can clear it there). Of the voxels
        above the sensor (``sensor.mount_height_m``) only those the last frame's rays stopped
        short of (hidden behind something nearer) are handed on: up there a ray past a
        remembered point often has nothing to return from (the sky), so a ghost of a person's
        upper body would never be cleared; what the frame can see there, it holds itself. Below
        the sensor (the blind zone's heights) every ray ends on the ground or on something.
        """
        if not len(self) or not pose.is_finite():
            return np.zeros((0, 2))
        r = float(self.settings.merge_radius_m if radius_m is None else radius_m)
        sel = np.ones(len(self), dtype=bool) if include_seen_now or self.time_s is None \
            else (self._seen < self.time_s) | self._drop  # a drop is never among the frame's band points
        xy = self._to_robot(pose, self._xyz[:, 0], self._xyz[:, 1])
        d2 = xy[:, 0] * xy[:, 0] + xy[:, 1] * xy[:, 1]
        sel &= d2 <= r * r
        # what the frame could have seen and did not is not handed on: above the sensor a ray past
        # a remembered point often has nothing to return from (the sky), so nothing clears it there
        sel &= self._drop | (self._xyz[:, 2] < float(self.sensor.mount_height_m)) | self._hidden
        if self.self_filter_radius_m > 0.0:
            sel &= d2 > self.self_filter_radius_m ** 2
        return np.ascontiguousarray(xy[sel])

    def view(self, pose: Pose2D) -> MemoryView:
        """The memory seen from ``pose`` (odom): what :attr:`GuardInput.memory <guards.base.GuardInput.memory>` holds."""
        return MemoryView(self, pose)

    # -- cell states ---------------------------------------------------------------------------------
    def cell_state_odom(self, xy_odom: Any, time_s: float | None = None) -> NDArray[np.int8]:
        """``(K,)`` int8 state of the cells holding the odom points ``xy_odom`` ``(K, 2)``.

        :data:`OBSTACLE` (2) if a remembered voxel (any height, or a drop) is in the cell's
        column, else :data:`FREE` (1) if the cell was seen free within ``free_max_age_s`` of
        ``time_s`` (default: the last update's time), else :data:`UNKNOWN` (0). Non-finite
        points and points outside the rolling window are unknown.

        Raises:
            InputError: ``xy_odom`` is not a ``(K, 2)`` array of numbers.
        """
        xy = _as_xy(xy_odom, "xy_odom")
        out = np.zeros(xy.shape[0], dtype=np.int8)
        if not xy.shape[0]:
            return out
        ok = np.isfinite(xy).all(axis=1)
        if self.pose is not None:
            ok &= (np.abs(xy[:, 0] - self.pose.x) <= self._half * self.resolution_m) & (
                np.abs(xy[:, 1] - self.pose.y) <= self._half * self.resolution_m)
        idx = np.flatnonzero(ok)
        if not idx.size:
            return out
        ix, iy = self._cell(xy[idx, 0], xy[idx, 1])
        t = self.time_s if time_s is None else float(time_s)
        seen_t = self._free_time(ix, iy)
        if t is not None:
            free = seen_t >= t - float(self.settings.free_max_age_s)
        else:
            free = np.isfinite(seen_t)
        state = np.where(free, FREE, UNKNOWN).astype(np.int8)
        cols = self._column_keys()
        if cols.size:
            ck = _column_key(ix, iy)
            pos = np.minimum(np.searchsorted(cols, ck), cols.size - 1)
            state[cols[pos] == ck] = OBSTACLE
        out[idx] = state
        return out

    def free_time_odom(self, xy_odom: Any) -> NDArray[np.float64]:
        """``(K,)`` when each cell of the odom points was last seen free [s] (``-inf``: never)."""
        xy = _as_xy(xy_odom, "xy_odom")
        out = np.full(xy.shape[0], -np.inf)
        ok = np.flatnonzero(np.isfinite(xy).all(axis=1))
        if ok.size:
            out[ok] = self._free_time(*self._cell(xy[ok, 0], xy[ok, 1]))
        return out

    def mark_free_disc(self, center_xy_odom: Any, radius_m: float, time_s: float | None = None) -> int:
        """Mark the cells whose centre lies within ``radius_m`` of ``center_xy_odom`` seen free at ``time_s``.

        For an assumption the sensor cannot check (the documented start assumption: the
        area around the start pose is free). ``time_s`` defaults to the last update's time
        (0 before the first). Remembered obstacle voxels there stay (the state of such a cell
        is still :data:`OBSTACLE`). Returns the number of cells marked.

        Raises:
            InputError: a non-finite centre, or a radius that is not a finite number >= 0.
        """
        c = np.asarray(center_xy_odom, dtype=float).reshape(-1)
        if c.shape != (2,) or not np.isfinite(c).all():
            raise InputError("center_xy_odom", "a finite (x, y) [m]", f"got {center_xy_odom!r}")
        r = float(radius_m)
        if not math.isfinite(r) or r < 0.0:
            raise InputError("radius_m", "a finite number >= 0 [m]", f"got {radius_m!r}")
        r = min(r, self._half * self.resolution_m)
        t = float(time_s) if time_s is not None else (self.time_s if self.time_s is not None else 0.0)
        res = self.resolution_m
        k = math.ceil(r / res) + 1
        cx, cy = self._cell(np.array([c[0]]), np.array([c[1]]))
        di, dj = np.meshgrid(np.arange(-k, k + 1), np.arange(-k, k + 1), indexing="ij")
        ix, iy = cx[0] + di.ravel(), cy[0] + dj.ravel()
        centre_x, centre_y = (ix + 0.5) * res, (iy + 0.5) * res
        inside = (centre_x - c[0]) ** 2 + (centre_y - c[1]) ** 2 <= r * r
        self._mark_free(ix[inside], iy[inside], t)
        return int(np.count_nonzero(inside))

    # -- the update ----------------------------------------------------------------------------------
    def update(self, time_s: float, pose: Pose2D, points_xyz: Any,
               registered: NDArray[np.bool_] | None = None) -> MemoryUpdate:
        """Take one frame: clear by its rays and by age, then remember its points.

        Args:
            time_s: the frame's time [s] (its acquisition stamp).
            pose: the robot's odom pose the frame was taken from.
            points_xyz: ``(N, 3)`` returns in the robot frame [m] (z up from the ground).
            registered: ``None`` or ``(N,)`` bool: points of tracked objects (never remembered,
                but their rays still clear what lies before them).

        Raises:
            InputError: a non-finite time or pose, time before the last update's, a cloud
                that is not ``(N, 3)``, or a mask that does not match it (nothing is changed).
        """
        t = float(time_s)
        if not math.isfinite(t):
            raise InputError("time_s", "a finite time [s]", f"got {time_s!r}")
        if self.time_s is not None and t < self.time_s:
            raise InputError("time_s", f"no earlier than the last update ({self.time_s})", f"got {t}")
        if not isinstance(pose, Pose2D) or not pose.is_finite():
            raise InputError("pose", "a finite Pose2D (odom)", f"got {pose!r}")
        if points_xyz is None:
            raise InputError("points_xyz", "an (N, 3) array of numbers", "got None")
        pts = as_points(points_xyz)
        n = pts.shape[0]
        if registered is not None and (not isinstance(registered, np.ndarray) or registered.dtype != np.bool_
                                       or registered.shape != (n,)):
            raise InputError("registered", f"None or a ({n},) bool array",
                             f"shape {getattr(registered, 'shape', None)}")
        s = self.settings
        if pts.shape[0] and not np.isfinite(pts).all():
            finite = np.isfinite(pts).all(axis=1)
            pts = pts[finite]
            registered = registered[finite] if registered is not None else None

        # this frame's obstacle voxels: unregistered band points and drops, off the robot's body
        z = pts[:, 2]
        band = (z >= self.min_height_m) & (z <= self.max_height_m)
        if registered is not None:
            band &= ~registered
        drop = z < -float(s.drop_threshold_m)
        take = band | drop
        if self.self_filter_radius_m > 0.0:
            take &= pts[:, 0] * pts[:, 0] + pts[:, 1] * pts[:, 1] > self.self_filter_radius_m ** 2
        sel = np.flatnonzero(take)
        mine, mine_drop = pts.take(sel, axis=0), drop[sel]
        if mine_drop.any():
            # where a drop's ray went below z = 0 there was no ground: the hole's near part, which its
            # floor returns (farther in, past the occluding edge) do not show
            mine = np.concatenate((mine, self._ground_crossings(mine[mine_drop])))
            mine_drop = np.concatenate((mine_drop, np.ones(int(mine_drop.sum()), dtype=bool)))
        fkeys, fxyz, fdrop = self._frame_voxels(pose, mine, mine_drop)

        # 1. the rolling window and the age limit
        k = len(self)
        keep = np.ones(k, dtype=bool)
        n_age = n_win = n_ray = 0
        seen = np.zeros(k, dtype=bool)
        hidden = np.zeros(k, dtype=bool)
        pos = np.searchsorted(self._keys, fkeys)
        found = pos < k
        found[found] = self._keys[pos[found]] == fkeys[found]
        seen[pos[found]] = True
        if k:
            old = self._seen < t - float(s.max_age_s)
            rx, ry = self._cell(np.array([pose.x]), np.array([pose.y]))
            ix, iy = _decode_xy(self._keys)
            out = (np.abs(ix - rx[0]) > self._half) | (np.abs(iy - ry[0]) > self._half)
            old &= ~seen
            out &= ~(old | seen)
            n_age, n_win = int(np.count_nonzero(old)), int(np.count_nonzero(out))
            keep &= ~(old | out)
            # 2. ray clearing of the voxels this frame holds no point of
            # (drops are absent ground: a ray over them proves nothing, only age clears them)
            test = np.flatnonzero(keep & ~seen & ~self._drop)
            if test.size and pts.shape[0]:
                cleared, hidden_idx = self._ray_cleared(pose, pts, test)
                n_ray = int(cleared.size)
                keep[cleared] = False
                hidden[hidden_idx] = True
        # 3. the voxels seen again take this frame's point and time; the new ones are inserted
        fpos = pos[found]
        self._xyz[fpos] = fxyz[found]
        self._seen[fpos] = t
        self._drop[fpos] = fdrop[found]
        self._hidden = hidden
        if not keep.all():
            self._keys, self._xyz = self._keys[keep], self._xyz[keep]
            self._seen, self._drop = self._seen[keep], self._drop[keep]
            self._hidden = hidden[keep]
            self._columns = None
        new = ~found
        n_added = int(np.count_nonzero(new))
        if n_added:
            self._insert(fkeys[new], fxyz[new], fdrop[new], t)

        # 4. seen-free ground
        ground = np.flatnonzero(np.abs(z) <= float(s.ground_tolerance_m))
        n_free = self._mark_ground(pose, pts.take(ground, axis=0), t)

        self.time_s, self.pose = t, pose
        self.last_update = MemoryUpdate(len(self), n_added, int(fkeys.size), n_ray, n_age, n_win, n_free)
        return self.last_update

    # -- internals -----------------------------------------------------------------------------------
    def _cell(self, x: NDArray[np.float64], y: NDArray[np.float64]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        res = self.resolution_m
        lim = float(_XY_OFF - 1)
        ix = np.clip(np.floor(x / res), -lim, lim).astype(np.int64)
        iy = np.clip(np.floor(y / res), -lim, lim).astype(np.int64)
        return ix, iy

    @staticmethod
    def _to_robot(pose: Pose2D, x: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.float64]:
        c, s = math.cos(pose.theta), math.sin(pose.theta)
        dx, dy = x - pose.x, y - pose.y
        return np.stack((c * dx + s * dy, -s * dx + c * dy), axis=1)

    def _column_keys(self) -> NDArray[np.int64]:
        if self._columns is None:
            self._columns = np.unique(self._keys >> _Z_BITS)
        return self._columns

    def _slots(self, ix: NDArray[np.int64], iy: NDArray[np.int64]) -> NDArray[np.int64]:
        n = self._n
        result: NDArray[np.int64] = (ix % n) * n + (iy % n)
        return result

    def _free_time(self, ix: NDArray[np.int64], iy: NDArray[np.int64]) -> NDArray[np.float64]:
        slot = self._slots(ix, iy)
        return np.where(self._owner[slot] == _column_key(ix, iy), self._free_t[slot], -np.inf)

    def _mark_free(self, ix: NDArray[np.int64], iy: NDArray[np.int64], t: float) -> None:
        slot = self._slots(ix, iy)
        self._owner[slot] = _column_key(ix, iy)
        self._free_t[slot] = t

    def _sensor_frame(self, pose: Pose2D, xyz_odom: NDArray[np.float64]
                      ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Squared range, azimuth and tan(elevation) of odom points from the sensor at ``pose``."""
        xy = self._to_robot(pose, xyz_odom[:, 0], xyz_odom[:, 1])
        return _polar(xy[:, 0] - float(self.sensor.mount_x_m), xy[:, 1],
                      xyz_odom[:, 2] - float(self.sensor.mount_height_m))

    def _bins(self, az: NDArray[np.float32], tan_el: NDArray[np.float32]) -> NDArray[np.int64]:
        """Range-image bin of each direction; ``n_bins`` (no bin) outside the field of view and 1 deg."""
        ia = np.floor((az + math.pi) / self._daz).astype(np.int64) % self._n_az
        with np.errstate(invalid="ignore"):
            inside = (tan_el >= self._tan_lo) & (tan_el < self._tan_hi)
            ie = np.floor((np.where(inside, tan_el, self._tan_lo) - self._tan_lo) / self._dtan).astype(np.int64)
        result: NDArray[np.int64] = np.where(inside, ie * self._n_az + ia, self._n_bins)
        return result

    def _ray_cleared(self, pose: Pose2D, pts: NDArray[np.float64], idx: NDArray[np.intp]
                     ) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        """Indices (of ``idx``'s voxels) that a ray of this frame went through, and those it stopped short of."""
        d2, az, tan_el = self._sensor_frame(pose, self._xyz[idx])
        vbin = self._bins(az, tan_el)
        visible = vbin < self._n_bins
        none = np.zeros(0, dtype=np.intp)
        if not visible.any():
            return none, none
        idx, d2, vbin = idx[visible], d2[visible], vbin[visible]
        r2, paz, ptan = _polar(pts[:, 0] - float(self.sensor.mount_x_m), pts[:, 1],
                               pts[:, 2] - float(self.sensor.mount_height_m))
        pbin = self._bins(paz, ptan)
        # the voxel's bin and the bins just above and below it: more of a frame's rays judge it (the
        # pattern moves every frame), and one of them stopping short of it keeps it
        n_az, n_bins = self._n_az, self._n_bins
        near = np.stack((vbin, vbin - n_az, vbin + n_az))
        near[(near < 0) | (near >= n_bins)] = n_bins  # "no bin": never wanted, always inf
        wanted, img = self._wanted, self._img
        wanted[near] = True
        wanted[n_bins] = False
        sel = wanted[pbin]
        wanted[near] = False
        if not sel.any():
            return none, none
        hit_bins = pbin[sel]
        np.minimum.at(img, hit_bins, r2[sel])  # the shortest return of each bin (squared)
        shortest2 = img[near].min(axis=0)
        img[hit_bins] = np.inf
        margin = float(self.settings.clear_margin_m)
        beyond = (np.sqrt(d2) + margin) ** 2
        through = np.isfinite(shortest2) & (shortest2 > beyond)
        short = shortest2 < np.maximum(np.sqrt(d2) - margin, 0.0) ** 2
        return idx[through], idx[short]

    def _ground_crossings(self, below: NDArray[np.float64]) -> NDArray[np.float64]:
        """Where the rays from the sensor to the robot-frame returns ``below`` (``z < 0``) cross ``z = 0``.

        Given the height ``-drop_threshold_m`` (the top of the drop band): they are kept as drops too,
        in the height band below the ground's, apart from the obstacles above it.
        """
        sx, h = float(self.sensor.mount_x_m), float(self.sensor.mount_height_m)
        f = h / (h - below[:, 2])
        out = np.empty_like(below)
        out[:, 0] = sx + f * (below[:, 0] - sx)
        out[:, 1] = f * below[:, 1]
        out[:, 2] = -float(self.settings.drop_threshold_m)
        return out

    def _frame_voxels(self, pose: Pose2D, pts: NDArray[np.float64], drop: NDArray[np.bool_]
                      ) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.bool_]]:
        """Sorted unique voxel keys of robot-frame points within the rolling window, one odom point and drop flag each."""
        if not pts.shape[0]:
            return np.zeros(0, dtype=np.int64), np.zeros((0, 3)), np.zeros(0, dtype=bool)
        c, s = math.cos(pose.theta), math.sin(pose.theta)
        px, py, pz = pts[:, 0], pts[:, 1], pts[:, 2]
        x = pose.x + c * px - s * py
        y = pose.y + s * px + c * py
        ix, iy = self._cell(x, y)
        rx, ry = self._cell(np.array([pose.x]), np.array([pose.y]))
        inside = (np.abs(ix - rx[0]) <= self._half) & (np.abs(iy - ry[0]) <= self._half)  # the rolling window
        index = np.arange(ix.size, dtype=np.int64)
        z = pz
        if not inside.all():
            index = np.flatnonzero(inside).astype(np.int64)
            if not index.size:
                return np.zeros(0, dtype=np.int64), np.zeros((0, 3)), np.zeros(0, dtype=bool)
            ix, iy, z = ix[index], iy[index], pz[index]
        iz = np.clip(np.floor((z - _Z_FLOOR_M) / self.height_step_m), 0, _Z_MAX).astype(np.int64)
        # one sort of (voxel within the window, point index) in one int64: voxels in order, and the
        # first point of each (the window is at most 2001 cells a side: 11 bits each, 8 for the height)
        ox, oy = rx[0] - self._half, ry[0] - self._half
        local = ((((ix - ox) << _WIN_BITS) | (iy - oy)) << _Z_BITS) | iz
        packed = np.sort((local << _IDX_BITS) | index)
        lkeys = packed >> _IDX_BITS
        head = np.concatenate(([True], lkeys[1:] != lkeys[:-1]))
        first = packed[head] & _IDX_MASK
        lk = lkeys[head]
        col = lk >> _Z_BITS
        ukeys = (_column_key((col >> _WIN_BITS) + ox, (col & _WIN_MASK) + oy) << _Z_BITS) | (lk & _Z_MAX)
        return ukeys, np.column_stack((x[first], y[first], pz[first])), drop[first]

    def _insert(self, keys: NDArray[np.int64], xyz: NDArray[np.float64], drop: NDArray[np.bool_], t: float) -> None:
        """Merge new sorted ``keys`` (none held yet) into the sorted voxel arrays."""
        n_old, n_new = self._keys.size, keys.size
        dest = np.searchsorted(self._keys, keys) + np.arange(n_new)
        is_new = np.zeros(n_old + n_new, dtype=bool)
        is_new[dest] = True
        is_old = ~is_new
        out_k = np.empty(n_old + n_new, dtype=np.int64)
        out_k[dest], out_k[is_old] = keys, self._keys
        out_x = np.empty((n_old + n_new, 3))
        out_x[dest], out_x[is_old] = xyz, self._xyz
        out_t = np.empty(n_old + n_new)
        out_t[dest], out_t[is_old] = t, self._seen
        out_d = np.empty(n_old + n_new, dtype=bool)
        out_d[dest], out_d[is_old] = drop, self._drop
        out_h = np.zeros(n_old + n_new, dtype=bool)
        out_h[is_old] = self._hidden
        self._keys, self._xyz, self._seen, self._drop, self._hidden = out_k, out_x, out_t, out_d, out_h
        self._columns = None

    def _mark_ground(self, pose: Pose2D, ground: NDArray[np.float64], t: float) -> int:
        """Seen free: the cells of the ground returns within ``free_range_m``, and cells their rays crossed
        below the band's bottom within ``free_ray_span_m`` of the return, at ``k + 1`` evenly spaced points of each ray's low part (``k`` at most
        ``_FREE_SAMPLES``, fewer when a cell apart covers it): a cell between two samples may stay
        unknown, but no cell is marked that a ray did not cross low."""
        if not ground.shape[0]:
            return 0
        res = self.resolution_m
        reach = min(float(self.settings.free_range_m), self._half * res)
        sx, h = float(self.sensor.mount_x_m), float(self.sensor.mount_height_m)
        dx, gy, gz = ground[:, 0] - sx, ground[:, 1], ground[:, 2]
        horiz2 = dx * dx + gy * gy
        near = np.flatnonzero(horiz2 <= reach * reach)
        if not near.size:
            return 0
        dx, gy, gz, horiz = dx[near], gy[near], gz[near], np.sqrt(horiz2[near])
        # along the ray from the sensor (sx, 0, h) to the return, the part below min_height_m:
        # fractions f in [f0, 1] of the way, f0 = (h - zlow) / (h - z)
        f0 = np.clip((h - self.min_height_m) / np.maximum(h - gz, 1e-9), 0.0, 1.0)
        # only the last free_ray_span_m before the return: a ray that lands beyond a hole crossed it low too
        span = np.minimum(1.0 - f0, float(self.settings.free_ray_span_m) / np.maximum(horiz, 1e-9))
        k = min(_FREE_SAMPLES, max(1, math.ceil(float((span * horiz).max()) / res)))
        f = 1.0 - span[:, None] * (np.arange(k + 1) / k)[None, :]  # from the return (f = 1) back to f0
        x = (sx + f * dx[:, None]).ravel()
        y = (f * gy[:, None]).ravel()
        c, s = math.cos(pose.theta), math.sin(pose.theta)
        ix, iy = self._cell(pose.x + c * x - s * y, pose.y + s * x + c * y)
        self._mark_free(ix, iy, t)
        return int(ix.size)


class MemoryView:
    """The obstacle memory seen from one odom pose (the current robot frame): ``GuardInput.memory``.

    Attributes:
        memory: the :class:`ObstacleMemory`.
        pose: the odom pose the robot frame belongs to.
        resolution_m: the memory's cell size [m].
        time_s: the memory's last update time (``None`` before the first).

    The states are those of :meth:`ObstacleMemory.cell_state_odom`: 0 unknown, 1 seen free,
    2 remembered obstacle.
    """

    __slots__ = ("memory", "pose")

    def __init__(self, memory: ObstacleMemory, pose: Pose2D) -> None:
        self.memory = memory
        self.pose = pose

    def __repr__(self) -> str:
        return f"MemoryView({self.memory!r} at {self.pose})"

    @property
    def resolution_m(self) -> float:
        return self.memory.resolution_m

    @property
    def time_s(self) -> float | None:
        return self.memory.time_s

    def to_odom(self, xy_robot: Any) -> NDArray[np.float64]:
        """``(K, 2)`` robot-frame points of :attr:`pose` in odom.

        Raises:
            InputError: not a ``(K, 2)`` array of numbers.
        """
        xy = _as_xy(xy_robot, "xy_robot")
        p = self.pose
        c, s = math.cos(p.theta), math.sin(p.theta)
        return np.stack((p.x + c * xy[:, 0] - s * xy[:, 1], p.y + s * xy[:, 0] + c * xy[:, 1]), axis=1)

    def cell_state(self, xy_robot: Any) -> NDArray[np.int8]:
        """``(K,)`` int8: 0 unknown, 1 seen free, 2 remembered obstacle, of the cells at ``xy_robot`` ``(K, 2)``.

        All unknown (0) when the pose is not finite.

        Raises:
            InputError: ``xy_robot`` is not a ``(K, 2)`` array of numbers.
        """
        xy = _as_xy(xy_robot, "xy_robot")
        if not self.pose.is_finite():
            return np.zeros(xy.shape[0], dtype=np.int8)
        return self.memory.cell_state_odom(self.to_odom(xy))

    def free_time(self, xy_robot: Any) -> NDArray[np.float64]:
        """``(K,)`` when each cell at ``xy_robot`` was last seen free [s] (``-inf``: never)."""
        xy = _as_xy(xy_robot, "xy_robot")
        if not self.pose.is_finite():
            return np.full(xy.shape[0], -np.inf)
        return self.memory.free_time_odom(self.to_odom(xy))

    def mark_free_disc(self, center_xy_odom: Any, radius_m: float, time_s: float | None = None) -> int:
        """:meth:`ObstacleMemory.mark_free_disc` (odom centre)."""
        return self.memory.mark_free_disc(center_xy_odom, radius_m, time_s)


def _as_xy(xy: Any, name: str) -> NDArray[np.float64]:
    try:
        arr = np.asarray(xy, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(name, "a (K, 2) array of numbers", str(exc)) from exc
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise InputError(name, "a (K, 2) array of numbers", f"shape {arr.shape}")
    return arr


def _column_key(ix: NDArray[np.int64], iy: NDArray[np.int64]) -> NDArray[np.int64]:
    result: NDArray[np.int64] = ((ix + _XY_OFF) << _XY_BITS) | (iy + _XY_OFF)
    return result


def _decode_xy(keys: NDArray[np.int64]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    col = keys >> _Z_BITS
    return (col >> _XY_BITS) - _XY_OFF, (col & _XY_MAX) - _XY_OFF


def _polar(x: NDArray[np.float64], y: NDArray[np.float64], z: NDArray[np.float64]
           ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Squared range, azimuth and tan(elevation) of sensor-frame points (float32: the bins are far coarser)."""
    x, y, z = x.astype(np.float32), y.astype(np.float32), z.astype(np.float32)
    h2 = x * x + y * y
    with np.errstate(divide="ignore", invalid="ignore"):
        tan_el = z / np.sqrt(h2)
    return h2 + z * z, np.arctan2(y, x), tan_el
