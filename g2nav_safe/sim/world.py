"""Static geometry and labelled ground of the simulated world (``odom`` frame, metres).

The world is vertically extruded: every static shape is a footprint in the plane plus a
height band ``[z_min_m, z_max_m]`` above the flat ground ``z = 0``.

* :class:`Segment` -- a wall panel between two points, or a thin horizontal fixture (a
  pipe, a handrail) seen from the side: a zero-thickness vertical strip.
* :class:`Post` -- a vertical cylinder (a post, a pillar, a bollard).
* :class:`Region` -- a labelled ground polygon (floor, path, grass, car park, road);
  whether the robot may use it is :data:`REGION_TRAVERSABLE` of its kind.
* :class:`Drop` -- a ground polygon lower than ``z = 0`` by ``depth_m`` (a hole, a kerb
  drop onto a road, a stairwell: ``depth_m`` may be ``inf``), with vertical walls along
  its outline. The robot's footprint over a drop deeper than :data:`MAX_STEP_M` is a fall
  (:meth:`World.drop_clearance`); the LiDAR sees its floor and walls.

Regions are painted in order: where two overlap, the later one wins. Ground outside every
region is ``default_ground``. Point-in-polygon tests use the even-odd rule on the given
point (for masks: the cell centre); a point exactly on an edge may fall either way.

Height bands: a query band ``(lo, hi)`` and a shape band ``(z_min, z_max)`` overlap when
``z_min < hi and lo < z_max`` (touching at one height is not an overlap), so a pipe at
0.35-0.55 m does not block a query band that starts at 0.6 m.
"""

from __future__ import annotations

import logging
import math
import numbers
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from g2nav_safe.errors import InputError
from g2nav_safe.geometry import to_robot_frame
from g2nav_safe.types import FloatArray, Frame, Pose2D, TraversableMask

logger = logging.getLogger(__name__)

#: ground kinds and whether the robot may drive on them
REGION_TRAVERSABLE: dict[str, bool] = {"floor": True, "path": True, "grass": False, "car-park": False,
                                       "road": False}

#: the highest step (up onto a shape, or down into a drop) the robot drives over [m]: a
#: shape no higher than this is not a contact, a drop no deeper is not a fall
MAX_STEP_M = 0.08

#: points per chunk in the (points x shapes) distance computations, to bound memory
_CHUNK_POINTS = 8192


def _finite_xy(field: str, value: Any) -> tuple[float, float]:
    """``value`` as a finite ``(x, y)`` [m]; raises InputError(field) otherwise."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(field, "a finite (x, y) pair [m]", f"got {value!r}") from exc
    if arr.shape != (2,) or not np.isfinite(arr).all():
        raise InputError(field, "a finite (x, y) pair [m]", f"got {value!r}")
    return (float(arr[0]), float(arr[1]))


def _finite(field: str, value: Any) -> float:
    """``value`` as a finite float; raises InputError(field) otherwise."""
    try:
        out = float(value)
    except (TypeError, ValueError) as exc:
        raise InputError(field, "a finite number", f"got {value!r}") from exc
    if not math.isfinite(out):
        raise InputError(field, "a finite number", f"got {value!r}")
    return out


def _band(field: str, z_min: Any, z_max: Any) -> tuple[float, float]:
    """A validated height band ``(z_min, z_max)`` [m] with ``z_max > z_min``."""
    lo = _finite(f"{field}.z_min_m", z_min)
    hi = _finite(f"{field}.z_max_m", z_max)
    if not hi > lo:
        raise InputError(f"{field}.z_max_m", f"a number > z_min_m = {lo} [m]", f"got {hi}")
    return lo, hi


def check_z_band(z_band: Any, field: str = "z_band") -> tuple[float, float]:
    """A query height band ``(lo, hi)`` [m] with finite ``hi >= lo``.

    Raises:
        InputError: naming ``field`` for anything else.
    """
    try:
        lo, hi = (float(v) for v in z_band)
    except (TypeError, ValueError) as exc:
        raise InputError(field, "a pair (lo, hi) of finite heights [m]", f"got {z_band!r}") from exc
    if not (math.isfinite(lo) and math.isfinite(hi) and hi >= lo):
        raise InputError(field, "a pair (lo, hi) of finite heights with hi >= lo [m]", f"got {z_band!r}")
    return lo, hi


def check_pose(pose: Any, field: str = "pose") -> Pose2D:
    """``pose`` if it is a :class:`Pose2D` with finite ``x, y, theta``.

    Raises:
        InputError: naming ``field`` otherwise.
    """
    if not isinstance(pose, Pose2D) or not all(isinstance(v, numbers.Real) for v in pose[:3]) \
            or not pose.is_finite():
        raise InputError(field, "a Pose2D with finite x, y [m] and theta [rad]", f"got {pose!r}")
    return pose


def _outline(field: str, vertices: Any) -> tuple[tuple[float, float], ...]:
    """``vertices`` as at least 3 finite ``(x, y)`` corners; raises InputError(field...) otherwise."""
    try:
        verts = tuple(_finite_xy(f"{field}[{i}]", v) for i, v in enumerate(vertices))
    except TypeError as exc:
        raise InputError(field, "a sequence of (x, y) points [m]", f"got {vertices!r}") from exc
    if len(verts) < 3:
        raise InputError(field, "at least 3 vertices", f"got {len(verts)}")
    return verts


def _points(field: str, xy: Any) -> tuple[FloatArray, bool]:
    """``xy`` as finite ``(N, 2)`` points and whether a single ``(2,)`` point was given."""
    try:
        arr = np.asarray(xy, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(field, "an (N, 2) or (2,) array of finite points [m]", str(exc)) from exc
    single = arr.shape == (2,)
    if single:
        arr = arr.reshape(1, 2)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise InputError(field, "an (N, 2) or (2,) array of finite points [m]", f"shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise InputError(field, "finite points [m]", "got NaN or inf")
    return arr, single


@dataclass(frozen=True)
class Segment:
    """A vertical zero-thickness strip above the line from ``a`` to ``b`` (odom frame).

    A wall panel (``z_min_m = 0``) or a thin horizontal fixture seen from the side
    (a pipe at ``z_min_m = 0.35, z_max_m = 0.55``).

    Attributes:
        a: first end ``(x, y)`` [m].
        b: second end ``(x, y)`` [m], different from ``a``.
        z_min_m: bottom of the strip above the ground [m].
        z_max_m: top of the strip [m], > ``z_min_m``.
        label: free text for pictures and logs.
    """

    a: tuple[float, float]
    b: tuple[float, float]
    z_min_m: float = 0.0
    z_max_m: float = 2.5
    label: str = "wall"

    def __post_init__(self) -> None:
        a = _finite_xy("segment.a", self.a)
        b = _finite_xy("segment.b", self.b)
        if a == b:
            raise InputError("segment.b", "a point different from segment.a", f"both are {a}")
        lo, hi = _band("segment", self.z_min_m, self.z_max_m)
        object.__setattr__(self, "a", a)
        object.__setattr__(self, "b", b)
        object.__setattr__(self, "z_min_m", lo)
        object.__setattr__(self, "z_max_m", hi)

    @property
    def length_m(self) -> float:
        """Length of the footprint [m]."""
        return math.dist(self.a, self.b)


@dataclass(frozen=True)
class Post:
    """A vertical cylinder (odom frame).

    Attributes:
        centre: ``(x, y)`` of the axis [m].
        radius_m: radius [m], > 0.
        z_min_m: bottom above the ground [m].
        z_max_m: top [m], > ``z_min_m``.
        label: free text for pictures and logs.
    """

    centre: tuple[float, float]
    radius_m: float
    z_min_m: float = 0.0
    z_max_m: float = 2.0
    label: str = "post"

    def __post_init__(self) -> None:
        c = _finite_xy("post.centre", self.centre)
        r = _finite("post.radius_m", self.radius_m)
        if not r > 0.0:
            raise InputError("post.radius_m", "a finite number > 0 [m]", f"got {r}")
        lo, hi = _band("post", self.z_min_m, self.z_max_m)
        object.__setattr__(self, "centre", c)
        object.__setattr__(self, "radius_m", r)
        object.__setattr__(self, "z_min_m", lo)
        object.__setattr__(self, "z_max_m", hi)


@dataclass(frozen=True)
class Region:
    """A labelled ground polygon (odom frame), even-odd filled.

    Attributes:
        vertices: at least 3 ``(x, y)`` corners [m], in order (either orientation); the
            outline closes from the last vertex back to the first.
        kind: a key of :data:`REGION_TRAVERSABLE`.
    """

    vertices: tuple[tuple[float, float], ...]
    kind: str

    def __post_init__(self) -> None:
        verts = _outline("region.vertices", self.vertices)
        if self.kind not in REGION_TRAVERSABLE:
            raise InputError("region.kind", f"one of {sorted(REGION_TRAVERSABLE)}", f"got {self.kind!r}")
        object.__setattr__(self, "vertices", verts)

    @property
    def traversable(self) -> bool:
        """Whether the robot may drive on this kind of ground."""
        return REGION_TRAVERSABLE[self.kind]


@dataclass(frozen=True)
class Drop:
    """A ground polygon (odom frame) whose floor lies ``depth_m`` below ``z = 0``, even-odd filled.

    A kerb drop onto a road is a wide shallow drop, a hole a small deep one, a stairwell
    or a cliff one of ``depth_m = inf`` (no floor). Its walls are vertical, along the
    outline. Drops should not overlap each other; where they do, the deepest one at a
    point decides there.

    Attributes:
        vertices: at least 3 ``(x, y)`` corners [m], in order (either orientation).
        depth_m: depth of the floor below ``z = 0`` [m], > 0, or ``inf``.
        label: free text for pictures and logs.
    """

    vertices: tuple[tuple[float, float], ...]
    depth_m: float
    label: str = "hole"

    def __post_init__(self) -> None:
        verts = _outline("drop.vertices", self.vertices)
        if isinstance(self.depth_m, bool):
            raise InputError("drop.depth_m", "a number > 0 [m] or inf", f"got {self.depth_m!r}")
        try:
            depth = float(self.depth_m)
        except (TypeError, ValueError) as exc:
            raise InputError("drop.depth_m", "a number > 0 [m] or inf", f"got {self.depth_m!r}") from exc
        if not depth > 0.0:  # NaN fails too
            raise InputError("drop.depth_m", "a number > 0 [m] or inf", f"got {self.depth_m!r}")
        arr = np.array(verts)
        if float(np.ptp(arr[:, 0])) == 0.0 or float(np.ptp(arr[:, 1])) == 0.0:
            raise InputError("drop.vertices", "corners spanning a non-zero area", f"got {verts}")
        object.__setattr__(self, "vertices", verts)
        object.__setattr__(self, "depth_m", depth)
        object.__setattr__(self, "label", str(self.label))


def _even_odd(points: FloatArray, verts: FloatArray) -> NDArray[np.bool_]:
    """Even-odd point-in-polygon test of ``(N, 2)`` points against an ``(V, 2)`` outline."""
    inside = np.zeros(points.shape[0], dtype=bool)
    px = points[:, 0]
    py = points[:, 1]
    xi, yi = verts[:, 0], verts[:, 1]
    xj, yj = np.roll(xi, 1), np.roll(yi, 1)
    for k in range(verts.shape[0]):  # a loop over edges, vectorised over the points
        if yi[k] == yj[k]:
            continue  # a horizontal edge never toggles the even-odd count
        straddle = (yi[k] > py) != (yj[k] > py)
        x_cross = xi[k] + (py - yi[k]) * (xj[k] - xi[k]) / (yj[k] - yi[k])
        inside ^= straddle & (px < x_cross)
    return inside


def _scanline_fill(verts: FloatArray, x0: float, y0: float, res: float, nx: int,
                   ny: int) -> NDArray[np.bool_]:
    """Even-odd fill of the polygon ``verts`` on the centres of an axis-aligned grid.

    Cell ``[i, j]`` has its centre at ``(x0 + (j + 0.5) res, y0 + (i + 0.5) res)``. For each
    row, the edge crossings of the row's centre line toggle every cell whose centre lies
    to the right of them; a cumulative sum of the toggles gives the even-odd parity.
    Cost: O(rows x edges + cells), no loop in Python.
    """
    xi, yi = verts[:, 0], verts[:, 1]
    xj, yj = np.roll(xi, 1), np.roll(yi, 1)
    keep = yi != yj
    xi, yi, xj, yj = xi[keep], yi[keep], xj[keep], yj[keep]
    ys = y0 + (np.arange(ny) + 0.5) * res
    straddle = (yi[None, :] > ys[:, None]) != (yj[None, :] > ys[:, None])      # (ny, E)
    rows, edges = np.nonzero(straddle)
    if rows.size == 0:
        return np.zeros((ny, nx), dtype=bool)
    x_cross = xi[edges] + (ys[rows] - yi[edges]) * (xj[edges] - xi[edges]) / (yj[edges] - yi[edges])
    # first column whose centre lies strictly right of the crossing
    first = np.floor((x_cross - x0) / res - 0.5) + 1.0
    first = np.clip(first, 0, nx).astype(np.int64)
    # column-major toggles, so the running sum runs over contiguous rows of memory (fast)
    toggles = np.bincount(first * ny + rows, minlength=(nx + 1) * ny).astype(np.uint8).reshape(nx + 1, ny)
    parity = np.cumsum(toggles[:nx], axis=0, dtype=np.uint8) & np.uint8(1)
    return parity.T.view(bool)


class World:
    """Static shapes and ground regions, with vectorised distance and ground queries.

    Args:
        segments: wall panels and fixtures.
        posts: cylinders.
        regions: ground polygons, painted in order (later over earlier).
        default_ground: kind of the ground outside every region (a key of
            :data:`REGION_TRAVERSABLE`).
        drops: holes and drops in the ground (they do not change the ground's kind:
            :meth:`traversable_at` and :meth:`traversable_mask` are about the kind only).

    Attributes:
        segments, posts, regions, drops: the shapes as given (tuples).
        drop_depth: ``(D,)`` depth of each drop [m] (``inf`` allowed).
        drop_verts: per drop its ``(V, 2)`` outline [m].
        seg_a, seg_b: ``(S, 2)`` segment ends [m].
        seg_z: ``(S, 2)`` segment height bands [m].
        post_xy: ``(P, 2)`` post centres [m].
        post_r: ``(P,)`` post radii [m].
        post_z: ``(P, 2)`` post height bands [m].

    The arrays are read-only views; the world does not change after construction.

    Raises:
        InputError: for an element of the wrong type or an unknown ``default_ground``.
    """

    def __init__(self, segments: Iterable[Segment] = (), posts: Iterable[Post] = (),
                 regions: Iterable[Region] = (), default_ground: str = "floor",
                 drops: Iterable[Drop] = ()) -> None:
        self.segments: tuple[Segment, ...] = tuple(segments)
        self.posts: tuple[Post, ...] = tuple(posts)
        self.regions: tuple[Region, ...] = tuple(regions)
        self.drops: tuple[Drop, ...] = tuple(drops)
        for name, items, cls in (("segments", self.segments, Segment), ("posts", self.posts, Post),
                                 ("regions", self.regions, Region), ("drops", self.drops, Drop)):
            for i, item in enumerate(items):
                if not isinstance(item, cls):
                    raise InputError(f"world.{name}[{i}]", f"a {cls.__name__}", f"got {type(item).__name__}")
        if default_ground not in REGION_TRAVERSABLE:
            raise InputError("world.default_ground", f"one of {sorted(REGION_TRAVERSABLE)}",
                             f"got {default_ground!r}")
        self.default_ground: str = default_ground

        def frozen(arr: FloatArray) -> FloatArray:
            arr.setflags(write=False)
            return arr

        s = self.segments
        self.seg_a: FloatArray = frozen(np.array([g.a for g in s], dtype=float).reshape(-1, 2))
        self.seg_b: FloatArray = frozen(np.array([g.b for g in s], dtype=float).reshape(-1, 2))
        self.seg_z: FloatArray = frozen(np.array([(g.z_min_m, g.z_max_m) for g in s], dtype=float).reshape(-1, 2))
        p = self.posts
        self.post_xy: FloatArray = frozen(np.array([q.centre for q in p], dtype=float).reshape(-1, 2))
        self.post_r: FloatArray = frozen(np.array([q.radius_m for q in p], dtype=float).reshape(-1))
        self.post_z: FloatArray = frozen(np.array([(q.z_min_m, q.z_max_m) for q in p], dtype=float).reshape(-1, 2))
        self._region_verts: tuple[FloatArray, ...] = tuple(np.array(r.vertices, dtype=float) for r in self.regions)
        self._region_bbox: tuple[tuple[float, float, float, float], ...] = tuple(
            (float(v[:, 0].min()), float(v[:, 1].min()), float(v[:, 0].max()), float(v[:, 1].max()))
            for v in self._region_verts)
        self.drop_depth: FloatArray = frozen(np.array([d.depth_m for d in self.drops], dtype=float).reshape(-1))
        self.drop_verts: tuple[FloatArray, ...] = tuple(np.array(d.vertices, dtype=float) for d in self.drops)
        self._drop_bbox: tuple[tuple[float, float, float, float], ...] = tuple(
            (float(v[:, 0].min()), float(v[:, 1].min()), float(v[:, 0].max()), float(v[:, 1].max()))
            for v in self.drop_verts)
        logger.debug("world: %d segments, %d posts, %d regions, %d drops, default ground %s",
                     len(s), len(p), len(self.regions), len(self.drops), default_ground)

    # ------------------------------------------------------------------ builders

    @staticmethod
    def polygon(vertices: Sequence[Sequence[float]], z_min_m: float = 0.0, z_max_m: float = 2.5,
                label: str = "wall") -> tuple[Segment, ...]:
        """The closed outline through ``vertices`` as wall segments (last vertex back to the first).

        Raises:
            InputError: for fewer than 3 vertices, or a bad vertex or band (see :class:`Segment`).
        """
        verts = [_finite_xy(f"polygon.vertices[{i}]", v) for i, v in enumerate(vertices)]
        if len(verts) < 3:
            raise InputError("polygon.vertices", "at least 3 vertices", f"got {len(verts)}")
        n = len(verts)
        return tuple(Segment(verts[i], verts[(i + 1) % n], z_min_m, z_max_m, label) for i in range(n))

    @staticmethod
    def box(x0: float, y0: float, x1: float, y1: float, **kw: Any) -> tuple[Segment, ...]:
        """The four walls of the axis-aligned rectangle with corners ``(x0, y0)``, ``(x1, y1)`` [m].

        Keyword arguments go to :meth:`polygon` (``z_min_m``, ``z_max_m``, ``label``).

        Raises:
            InputError: for a rectangle of zero width or height.
        """
        xa, xb = sorted((_finite("box.x0", x0), _finite("box.x1", x1)))
        ya, yb = sorted((_finite("box.y0", y0), _finite("box.y1", y1)))
        if xa == xb or ya == yb:
            raise InputError("box", "corners spanning a non-zero width and height",
                             f"got ({x0}, {y0}), ({x1}, {y1})")
        return World.polygon(((xa, ya), (xb, ya), (xb, yb), (xa, yb)), **kw)

    # ------------------------------------------------------------------ shapes

    def _shape_mask(self, z_band: tuple[float, float]) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
        lo, hi = z_band
        seg_ok = (self.seg_z[:, 0] < hi) & (lo < self.seg_z[:, 1])
        post_ok = (self.post_z[:, 0] < hi) & (lo < self.post_z[:, 1])
        return seg_ok, post_ok

    def nearest_point(self, xy: Any, z_band: Any = (0.0, 0.7)) -> tuple[FloatArray, FloatArray]:
        """Nearest point on the static shapes whose band overlaps ``z_band``, per query point.

        For a post, the nearest point is on its circle; the distance is negative inside the
        post (and the nearest point is the closest point of the circle, on the +x side
        for a query exactly at the centre).

        Args:
            xy: ``(N, 2)`` or ``(2,)`` query points [m].
            z_band: ``(lo, hi)`` height band of interest [m].

        Returns:
            ``(points, distances)``: ``(N, 2)`` nearest points [m] (NaN where no shape
            qualifies) and ``(N,)`` distances [m] (``inf`` where none); for a single
            ``(2,)`` query, a ``(2,)`` point and a scalar.

        Raises:
            InputError: for non-finite or misshapen points or a bad band.
        """
        pts, single = _points("xy", xy)
        band = check_z_band(z_band)
        seg_ok, post_ok = self._shape_mask(band)
        a, b = self.seg_a[seg_ok], self.seg_b[seg_ok]
        c, r = self.post_xy[post_ok], self.post_r[post_ok]
        n = pts.shape[0]
        near = np.full((n, 2), np.nan)
        dist = np.full(n, np.inf)
        e = b - a
        ee = np.einsum("ij,ij->i", e, e)
        for start in range(0, n, _CHUNK_POINTS):
            p = pts[start:start + _CHUNK_POINTS]
            best_d = np.full(p.shape[0], np.inf)
            best_p = np.full((p.shape[0], 2), np.nan)
            if a.shape[0]:
                w = p[:, None, :] - a[None, :, :]                                   # (n, S, 2)
                s = np.clip(np.einsum("nsk,sk->ns", w, e) / ee, 0.0, 1.0)
                q = a[None, :, :] + s[..., None] * e[None, :, :]
                d = np.hypot(p[:, None, 0] - q[..., 0], p[:, None, 1] - q[..., 1])
                k = np.argmin(d, axis=1)
                rows = np.arange(p.shape[0])
                best_d = d[rows, k]
                best_p = q[rows, k]
            if c.shape[0]:
                v = p[:, None, :] - c[None, :, :]                                   # (n, P, 2)
                norm = np.hypot(v[..., 0], v[..., 1])
                d = norm - r[None, :]
                k = np.argmin(d, axis=1)
                rows = np.arange(p.shape[0])
                dk = d[rows, k]
                nk = norm[rows, k]
                vk = v[rows, k]
                unit = np.where(nk[:, None] > 0.0, vk / np.where(nk > 0.0, nk, 1.0)[:, None],
                                np.array([1.0, 0.0]))
                qk = c[k] + r[k][:, None] * unit
                better = dk < best_d
                best_d = np.where(better, dk, best_d)
                best_p = np.where(better[:, None], qk, best_p)
            dist[start:start + p.shape[0]] = best_d
            near[start:start + p.shape[0]] = best_p
        if single:
            return near[0], dist[0]
        return near, dist

    def clearance(self, xy: Any, radius_m: float = 0.0, z_band: Any = (0.0, 0.7)) -> FloatArray:
        """Gap between discs of ``radius_m`` at ``xy`` and the nearest static shape in ``z_band``.

        Args:
            xy: ``(N, 2)`` or ``(2,)`` disc centres [m].
            radius_m: disc radius [m], >= 0 (0 = points).
            z_band: ``(lo, hi)`` height band of the discs [m]; shapes whose band does not
                overlap it are ignored.

        Returns:
            ``(N,)`` gaps [m] (a scalar for a single point): negative where a disc
            overlaps a shape, ``inf`` where no shape qualifies.

        Raises:
            InputError: for bad points, radius or band.
        """
        r = _finite("radius_m", radius_m)
        if r < 0.0:
            raise InputError("radius_m", "a finite number >= 0 [m]", f"got {r}")
        _, dist = self.nearest_point(xy, z_band)
        return dist - r

    # ------------------------------------------------------------------ ground

    def _ground_flags(self, pts: FloatArray) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
        """Index of the region drawn at each point (-1 = default ground) and traversability."""
        idx = np.full(pts.shape[0], -1, dtype=np.int64)
        for k, (verts, (x0, y0, x1, y1)) in enumerate(zip(self._region_verts, self._region_bbox)):
            cand = np.flatnonzero((pts[:, 0] >= x0) & (pts[:, 0] <= x1) & (pts[:, 1] >= y0) & (pts[:, 1] <= y1))
            if cand.size:
                idx[cand[_even_odd(pts[cand], verts)]] = k
        trav_of = np.array([r.traversable for r in self.regions] + [REGION_TRAVERSABLE[self.default_ground]],
                           dtype=bool)
        return idx, trav_of[idx]  # idx -1 picks the last entry, the default ground

    def traversable_at(self, xy: Any) -> NDArray[np.bool_]:
        """Whether the ground at each point is traversable.

        Args:
            xy: ``(N, 2)`` or ``(2,)`` points [m].

        Returns:
            ``(N,)`` bool (a scalar for a single point). The last region containing a
            point decides; outside every region, ``REGION_TRAVERSABLE[default_ground]``.
        """
        pts, single = _points("xy", xy)
        _, trav = self._ground_flags(pts)
        return trav[0] if single else trav

    def region_at(self, xy: Any) -> str | list[str]:
        """Kind of ground at each point (the last region containing it, else ``default_ground``).

        Args:
            xy: ``(N, 2)`` or ``(2,)`` points [m].

        Returns:
            a list of ``N`` kinds, or one kind for a single ``(2,)`` point.
        """
        pts, single = _points("xy", xy)
        idx, _ = self._ground_flags(pts)
        kinds = [self.regions[i].kind if i >= 0 else self.default_ground for i in idx.tolist()]
        return kinds[0] if single else kinds

    def traversable_mask(self, pose: Pose2D, size_m: float, resolution_m: float) -> TraversableMask:
        """Robot-centred bird's-eye traversability grid in the robot frame of ``pose``.

        The grid has ``n = round(size_m / resolution_m)`` cells per side, its cell ``[0, 0]``
        has its lower-left corner at ``(-n*res/2, -n*res/2)`` (the costmap builder's
        geometry), row ``i`` runs along robot y and column ``j`` along robot x. A cell is
        traversable when the ground at its centre is. Instead of transforming every cell
        centre into ``odom``, each region is moved into the robot frame and scan-line
        filled, so the cost is O(rows x edges) per region.

        Args:
            pose: robot pose in ``odom``.
            size_m: side of the square grid [m].
            resolution_m: cell size [m].

        Raises:
            InputError: for a non-finite pose, or a size or resolution that gives no cells.
        """
        check_pose(pose)
        res = _finite("resolution_m", resolution_m)
        if not res > 0.0:
            raise InputError("resolution_m", "a finite number > 0 [m]", f"got {res}")
        size = _finite("size_m", size_m)
        n = round(size / res)
        if n < 1 or n > 20000:
            raise InputError("size_m", f"a side giving 1..20000 cells at {res} m", f"got {size} m -> {n} cells")
        origin = (-n * res / 2.0, -n * res / 2.0)
        mask = np.full((n, n), REGION_TRAVERSABLE[self.default_ground], dtype=bool)
        half_diag = n * res / math.sqrt(2.0)
        for region, verts, (x0, y0, x1, y1) in zip(self.regions, self._region_verts, self._region_bbox):
            # skip regions whose bounding box is far from the grid
            if x0 > pose.x + half_diag or x1 < pose.x - half_diag or y0 > pose.y + half_diag \
                    or y1 < pose.y - half_diag:
                continue
            local = to_robot_frame(pose, verts)
            inside = _scanline_fill(local, origin[0], origin[1], res, n, n)
            np.copyto(mask, region.traversable, where=inside)
        return TraversableMask(mask=mask, resolution_m=res, origin_xy=origin, frame=Frame.ROBOT)

    # ------------------------------------------------------------------ drops

    def drop_index(self, pts: FloatArray) -> NDArray[np.int64]:
        """Index of the deepest drop containing each of the ``(N, 2)`` points, ``-1`` where none.

        Internal fast path (no validation): the LiDAR calls it on its ground points.
        """
        idx = np.full(pts.shape[0], -1, dtype=np.int64)
        depth = np.zeros(pts.shape[0])
        for k, (verts, (x0, y0, x1, y1)) in enumerate(zip(self.drop_verts, self._drop_bbox)):
            cand = np.flatnonzero((pts[:, 0] >= x0) & (pts[:, 0] <= x1) & (pts[:, 1] >= y0) & (pts[:, 1] <= y1))
            if cand.size:
                inside = cand[_even_odd(pts[cand], verts)]
                deeper = inside[self.drop_depth[k] > depth[inside]]
                idx[deeper] = k
                depth[deeper] = self.drop_depth[k]
        return idx

    def drop_depth_at(self, xy: Any) -> FloatArray:
        """Depth of the ground below ``z = 0`` at each point [m]: 0 outside every drop.

        Args:
            xy: ``(N, 2)`` or ``(2,)`` points [m].

        Returns:
            ``(N,)`` depths (a scalar for a single point); ``inf`` in a bottomless drop.
        """
        pts, single = _points("xy", xy)
        idx = self.drop_index(pts)
        depth = np.where(idx >= 0, self.drop_depth[np.maximum(idx, 0)] if self.drops else 0.0, 0.0)
        return depth[0] if single else depth

    def drop_clearance(self, xy: Any, radius_m: float = 0.0, min_depth_m: float = MAX_STEP_M) -> FloatArray:
        """Gap between discs of ``radius_m`` at ``xy`` and the drops deeper than ``min_depth_m``.

        Args:
            xy: ``(N, 2)`` or ``(2,)`` disc centres [m].
            radius_m: disc radius [m], >= 0.
            min_depth_m: drops no deeper than this are ignored (a step the robot drives
                down) [m], >= 0.

        Returns:
            ``(N,)`` signed gaps [m] (a scalar for a single point): the distance from the
            disc to the nearest such drop's outline, negative where the disc overlaps the
            drop (minus the disc radius and the centre's distance inside it), ``inf``
            where no drop qualifies.

        Raises:
            InputError: for bad points, radius or depth.
        """
        pts, single = _points("xy", xy)
        r = _finite("radius_m", radius_m)
        if r < 0.0:
            raise InputError("radius_m", "a finite number >= 0 [m]", f"got {r}")
        floor = _finite("min_depth_m", min_depth_m)
        if floor < 0.0:
            raise InputError("min_depth_m", "a finite number >= 0 [m]", f"got {floor}")
        best = np.full(pts.shape[0], np.inf)
        for k, verts in enumerate(self.drop_verts):
            if not self.drop_depth[k] > floor:
                continue
            a = verts
            e = np.roll(verts, -1, axis=0) - verts
            ee = np.einsum("ij,ij->i", e, e)
            ok = ee > 0.0
            a, e, ee = a[ok], e[ok], ee[ok]
            for start in range(0, pts.shape[0], _CHUNK_POINTS):
                p = pts[start:start + _CHUNK_POINTS]
                w = p[:, None, :] - a[None, :, :]
                s = np.clip(np.einsum("nsk,sk->ns", w, e) / ee, 0.0, 1.0)
                d = np.hypot(w[..., 0] - s * e[None, :, 0], w[..., 1] - s * e[None, :, 1]).min(axis=1)
                signed = np.where(_even_odd(p, verts), -d, d) - r
                np.minimum(best[start:start + p.shape[0]], signed, out=best[start:start + p.shape[0]])
        return best[0] if single else best

    # ------------------------------------------------------------------ extent

    def bounds(self) -> tuple[float, float, float, float]:
        """``(xmin, ymin, xmax, ymax)`` [m] over segments, posts (with radii), regions and drops.

        An empty world gives ``(0.0, 0.0, 0.0, 0.0)``.
        """
        lows: list[FloatArray] = []
        highs: list[FloatArray] = []
        if self.seg_a.shape[0]:
            ends = np.vstack([self.seg_a, self.seg_b])
            lows.append(ends.min(axis=0))
            highs.append(ends.max(axis=0))
        if self.post_xy.shape[0]:
            lows.append((self.post_xy - self.post_r[:, None]).min(axis=0))
            highs.append((self.post_xy + self.post_r[:, None]).max(axis=0))
        for v in self._region_verts + self.drop_verts:
            lows.append(v.min(axis=0))
            highs.append(v.max(axis=0))
        if not lows:
            return (0.0, 0.0, 0.0, 0.0)
        lo = np.min(lows, axis=0)
        hi = np.max(highs, axis=0)
        return (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))
