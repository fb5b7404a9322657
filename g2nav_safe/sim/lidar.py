"""Simulated LiDAR: ray casting against the vertically extruded world.

Everything a ray can hit is a vertical prism over a planar footprint: wall segments and
posts of the :class:`~g2nav_safe.sim.world.World`, the cylinders of a
:class:`~g2nav_safe.sim.shapes.DynamicShapes` snapshot (each with a height band), and the
flat ground ``z = 0``.

Geometry of one ray: from the sensor at height ``h`` with horizontal direction ``u`` and
elevation ``e``, the point at horizontal distance ``t`` is at height ``z(t) = h + t tan e``
and range ``t / cos e``. A footprint meets the horizontal ray over ``t in [t_in, t_out]``
(``t_in = t_out`` for a segment; a sensor inside a cylinder's footprint has ``t_in = 0``);
the ray is inside the shape where additionally ``z(t)`` lies in the shape's band, and it
hits the shape at the smallest such ``t``. That is a side hit (``z(t_in)`` in the band) or,
for a cylinder, a hit on its top or bottom face. The ground is hit at
``t = h / tan(-e)`` for ``e < 0``. The first of all these is the return.

Drops (:class:`~g2nav_safe.sim.world.Drop`): where a ray reaches ``z = 0`` inside a
drop's outline, the ground is missing there and the ray goes on down: it returns from the
drop's floor (``z = -depth_m``, at ``t = (h + depth) / tan(-e)``) or, if its horizontal
path leaves the outline first, from the drop's vertical wall where it leaves it. The
walls are exact for a vertical-walled drop; a ray never meets a drop's wall from outside
(above the ground the wall is not there, below it the ground hides it). A bottomless drop
(``depth_m = inf``) returns only from its far wall, within range. Floor and wall returns
carry the ground's hit code.

Speed: the footprint intersections depend on the azimuth only. :meth:`Lidar.scan` first
finds, from each footprint's arc of directions, the azimuths that can meet it, intersects
only those (azimuth, footprint) pairs, and keeps the ``_CANDIDATES`` nearest entries of
every azimuth; the height bands are then tested for all elevations on those only
(``E x A x C``, azimuths contiguous). The answer is exact, not a heuristic: a ray whose
first hit (or ground, or nothing) lies beyond the first unexamined entry, and whose
height there does not already rule out every unexamined band, is finished against all
of its azimuth's remaining entries. :func:`cast_rays` is the brute-force reference.

Measurement model: the range gets Gaussian noise (``range_noise_m``), a return is lost
with probability ``dropout_prob``, and only measured ranges in
``[range_min_m, range_max_m]`` are returned. All randomness comes from the generator
given to :class:`Lidar`, so the same generator state gives the same frame.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from g2nav_safe.errors import InputError
from g2nav_safe.sim.checks import check_number
from g2nav_safe.sim.shapes import DynamicShapes
from g2nav_safe.sim.world import World, check_pose
from g2nav_safe.types import FloatArray, Pose2D

logger = logging.getLogger(__name__)

#: hit code of a return from a wall segment or a post
HIT_STATIC = -1
#: hit code of a return from the ground
HIT_GROUND = -2
#: hit code of a ray of :func:`cast_rays` that hits nothing
HIT_NONE = -3

#: footprint entries examined per azimuth before the exact fall-back
_CANDIDATES = 4
#: |tan(elevation)| below this counts as a horizontal ray (avoids 0 * inf)
_FLAT_TAN = 1e-12

IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class LidarSpec:
    """Sensor model.

    Attributes:
        mode: ``"3d"`` (a Livox Mid-360-like 360 deg x ``vfov_deg`` pattern) or ``"2d"``
            (a planar LaserScan at elevation 0).
        mount_height_m: sensor height above the ground [m], > 0.
        mount_x_m: sensor position ahead of the robot origin [m].
        vfov_deg: ``(lowest, highest)`` elevation [deg], within (-90, 90).
        n_elevations: elevations per frame (3d mode).
        n_azimuths: azimuths per frame over 360 deg (3d mode).
        beams_2d: beams over 360 deg (2d mode).
        range_min_m: shortest measurable range [m].
        range_max_m: longest measurable range [m], > ``range_min_m``.
        range_noise_m: standard deviation of the range noise [m].
        dropout_prob: probability that a return is lost, in [0, 1].
        rate_hz: frame rate [Hz] (for the simulator's scheduler).
        non_repetitive: 3d mode only: shift the azimuth and elevation pattern by a
            random fraction of a step every frame, so that successive frames fill the
            gaps (like the Mid-360's non-repetitive scan). The 2d scan is always fixed.
    """

    mode: str = "3d"
    mount_height_m: float = 0.45
    mount_x_m: float = 0.0
    vfov_deg: tuple[float, float] = (-7.0, 52.0)
    n_elevations: int = 40
    n_azimuths: int = 500
    beams_2d: int = 720
    range_min_m: float = 0.1
    range_max_m: float = 40.0
    range_noise_m: float = 0.02
    dropout_prob: float = 0.02
    rate_hz: float = 10.0
    non_repetitive: bool = True

    def __post_init__(self) -> None:
        def num(name: str, lo: float, hi: float, lo_open: bool, hi_open: bool = False) -> float:
            return check_number(getattr(self, name), f"lidar.{name}", lo, hi, lo_open=lo_open, hi_open=hi_open)

        def count(name: str, hi: int) -> None:
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or not 1 <= value <= hi:
                raise InputError(f"lidar.{name}", f"an integer in [1, {hi}]", f"got {value!r}")

        if self.mode not in ("3d", "2d"):
            raise InputError("lidar.mode", "'3d' or '2d'", f"got {self.mode!r}")
        num("mount_height_m", 0.0, 10.0, lo_open=True)
        num("mount_x_m", -5.0, 5.0, lo_open=False)
        try:
            lo, hi = (float(v) for v in self.vfov_deg)
        except (TypeError, ValueError) as exc:
            raise InputError("lidar.vfov_deg", "a pair (lowest, highest) [deg]", f"got {self.vfov_deg!r}") from exc
        if not (math.isfinite(lo) and math.isfinite(hi) and -90.0 < lo < hi < 90.0):
            raise InputError("lidar.vfov_deg", "-90 < lowest < highest < 90 [deg]", f"got {self.vfov_deg!r}")
        object.__setattr__(self, "vfov_deg", (lo, hi))
        count("n_elevations", 10_000)
        count("n_azimuths", 100_000)
        count("beams_2d", 100_000)
        num("range_min_m", 0.0, 1000.0, lo_open=False)
        num("range_max_m", self.range_min_m, 1000.0, lo_open=True)
        num("range_noise_m", 0.0, 10.0, lo_open=False)
        num("dropout_prob", 0.0, 1.0, lo_open=False)
        num("rate_hz", 0.0, 1000.0, lo_open=True)
        if not isinstance(self.non_repetitive, bool):
            raise InputError("lidar.non_repetitive", "a bool", f"got {self.non_repetitive!r}")

    @property
    def n_rays(self) -> int:
        """Rays cast per frame."""
        return self.n_elevations * self.n_azimuths if self.mode == "3d" else self.beams_2d


@dataclass(frozen=True)
class LidarFrame:
    """One frame of returns, in the robot frame of the pose it was taken from.

    Attributes:
        points_xyz: ``(N, 3)`` float64 returns [m]: x forward, y left, z up from the
            ground under the robot (the sensor height is included).
        hit: ``(N,)`` int64: ``>= 0`` index into the :class:`DynamicShapes` scanned,
            :data:`HIT_STATIC` (-1) a wall segment or post, :data:`HIT_GROUND` (-2) the ground
            (``z = 0``, or the floor or a wall of a drop, below it).
        ranges_2d: 2d mode: ``(B,)`` measured range per beam [m], ``inf`` where there is
            no return (nothing in range, or a dropout); ``None`` in 3d mode.
        angle_min_rad: azimuth of the first beam (2d) or of the first azimuth column (3d),
            in the robot frame [rad].
        angle_increment_rad: azimuth step [rad].
    """

    points_xyz: FloatArray
    hit: IntArray
    ranges_2d: FloatArray | None
    angle_min_rad: float
    angle_increment_rad: float

    def __len__(self) -> int:
        return int(self.points_xyz.shape[0])


def shape_arrays(shapes: Any) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Validated ``(xy (M, 2), radius (M,), z band (M, 2))`` of a :class:`DynamicShapes`.

    Raises:
        InputError: naming ``shapes...`` for a wrong type, inconsistent sizes, non-finite
            values, a radius <= 0 or a band with ``z_max <= z_min``.
    """
    if not isinstance(shapes, DynamicShapes):
        raise InputError("shapes", "a DynamicShapes", f"got {type(shapes).__name__}")
    xy = np.asarray(shapes.xy, dtype=float).reshape(-1, 2) if np.size(shapes.xy) else np.zeros((0, 2))
    m = xy.shape[0]
    r = np.asarray(shapes.radius_m, dtype=float).reshape(-1)
    z = np.asarray(shapes.z_m, dtype=float).reshape(-1, 2) if np.size(shapes.z_m) else np.zeros((0, 2))
    if r.shape != (m,) or z.shape != (m, 2):
        raise InputError("shapes", f"radius_m (M,) and z_m (M, 2) with M = {m}",
                         f"got {r.shape} and {z.shape}")
    if not (np.isfinite(xy).all() and np.isfinite(r).all() and np.isfinite(z).all()):
        raise InputError("shapes", "finite centres, radii and bands", "got NaN or inf")
    if m and (r.min() <= 0.0 or (z[:, 1] <= z[:, 0]).any()):
        raise InputError("shapes", "radius_m > 0 and z_max > z_min", "got a degenerate shape")
    return xy, r, z


def _ray_segment_t(wx: Any, wy: Any, ex: Any, ey: Any, num_t: Any, ux: Any, uy: Any) -> FloatArray:
    """Horizontal distance along rays ``u`` to segments ``a + s e`` (``w = a - origin``); ``inf`` on a miss.

    All arguments broadcast together; ``num_t = cross(w, e)``.
    """
    den = ux * ey - uy * ex
    with np.errstate(divide="ignore", invalid="ignore"):
        t = num_t / den
        s = (wx * uy - wy * ux) / den
    return np.where((s >= 0.0) & (s <= 1.0) & (t > 0.0), t, np.inf)


def _ray_circle_t(wx: Any, wy: Any, c0: Any, ux: Any, uy: Any) -> tuple[FloatArray, FloatArray]:
    """Entry and exit distances along rays ``u`` through circles at ``w`` (from the origin).

    ``c0 = |w|^2 - r^2``. A ray starting inside a circle enters at 0. ``inf`` (both) on a
    miss or when the circle lies behind the origin. All arguments broadcast together.
    """
    p = ux * wx + uy * wy
    disc = p * p - c0
    sq = np.sqrt(np.maximum(disc, 0.0))
    t_out = p + sq
    miss = (disc < 0.0) | (t_out <= 0.0)
    return np.where(miss, np.inf, np.maximum(p - sq, 0.0)), np.where(miss, np.inf, t_out)


class _Footprints:
    """Planar footprints within reach of one sensor position, in one flat list of K entries.

    Entries ``[0, n_seg)`` are segments, ``[n_seg, K)`` circles (posts, then dynamic
    shapes). ``code`` is the hit code of each entry, ``z_lo``/``z_hi`` its band [m].
    Positions are kept relative to the sensor (``seg_w = a - origin``, ``circ_w``).
    """

    def __init__(self, world: World, shape_xy: FloatArray, shape_r: FloatArray, shape_z: FloatArray,
                 origin_xy: FloatArray, reach_m: float, static: bool = True, dynamic: bool = True) -> None:
        origin = np.array([float(origin_xy[0]), float(origin_xy[1])])
        if static and world.seg_a.shape[0]:
            w = world.seg_a - origin
            e = world.seg_b - world.seg_a
            s = np.clip(-np.einsum("ij,ij->i", w, e) / np.einsum("ij,ij->i", e, e), 0.0, 1.0)
            keep = np.hypot(w[:, 0] + s * e[:, 0], w[:, 1] + s * e[:, 1]) <= reach_m
            w, e, seg_z = w[keep], e[keep], world.seg_z[keep]
        else:
            w, e, seg_z = np.zeros((0, 2)), np.zeros((0, 2)), np.zeros((0, 2))
        parts: list[tuple[FloatArray, FloatArray, FloatArray, IntArray]] = []
        if static and world.post_xy.shape[0]:
            parts.append((world.post_xy, world.post_r, world.post_z,
                          np.full(world.post_r.shape[0], HIT_STATIC, dtype=np.int64)))
        if dynamic and shape_xy.shape[0]:
            parts.append((shape_xy, shape_r, shape_z, np.arange(shape_xy.shape[0], dtype=np.int64)))
        if parts:
            cw = np.vstack([p[0] for p in parts]) - origin
            r = np.concatenate([p[1] for p in parts])
            cz = np.vstack([p[2] for p in parts])
            code = np.concatenate([p[3] for p in parts])
            keep = np.hypot(cw[:, 0], cw[:, 1]) - r <= reach_m
            cw, r, cz, code = cw[keep], r[keep], cz[keep], code[keep]
        else:
            cw, r, cz, code = np.zeros((0, 2)), np.zeros(0), np.zeros((0, 2)), np.zeros(0, dtype=np.int64)
        self.n_seg = int(w.shape[0])
        self.seg_wx, self.seg_wy = w[:, 0].copy(), w[:, 1].copy()
        self.seg_ex, self.seg_ey = e[:, 0].copy(), e[:, 1].copy()
        # the ray/segment numerator cross(w, e) does not depend on the ray
        self.seg_num_t = self.seg_wx * self.seg_ey - self.seg_wy * self.seg_ex
        self.circ_wx, self.circ_wy = cw[:, 0].copy(), cw[:, 1].copy()
        self.circ_r = r
        self.circ_c0 = self.circ_wx ** 2 + self.circ_wy ** 2 - r * r
        self.z_lo = np.concatenate([seg_z[:, 0], cz[:, 0]])
        self.z_hi = np.concatenate([seg_z[:, 1], cz[:, 1]])
        self.code = np.concatenate([np.full(self.n_seg, HIT_STATIC, dtype=np.int64), code])

    @property
    def size(self) -> int:
        return int(self.code.shape[0])

    def intervals(self, ux: FloatArray, uy: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Entry and exit distances ``(R, K)`` [m] of rays with unit directions ``(R,)`` to every entry."""
        u = ux[:, None]
        v = uy[:, None]
        seg_t = _ray_segment_t(self.seg_wx, self.seg_wy, self.seg_ex, self.seg_ey, self.seg_num_t, u, v)
        c_in, c_out = _ray_circle_t(self.circ_wx, self.circ_wy, self.circ_c0, u, v)
        return np.concatenate([seg_t, c_in], axis=1), np.concatenate([seg_t, c_out], axis=1)

    def spans(self) -> tuple[FloatArray, FloatArray]:
        """Directions seen by each entry: ``(start, width)`` [rad] of the arc of azimuths
        (odom frame) from the sensor; a circle around the sensor spans the full turn."""
        phi_a = np.arctan2(self.seg_wy, self.seg_wx)
        phi_b = np.arctan2(self.seg_wy + self.seg_ey, self.seg_wx + self.seg_ex)
        d = (phi_b - phi_a + math.pi) % (2.0 * math.pi) - math.pi
        seg_start = np.where(d >= 0.0, phi_a, phi_b)
        dist = np.hypot(self.circ_wx, self.circ_wy)
        half = np.arcsin(np.clip(self.circ_r / np.maximum(dist, 1e-12), 0.0, 1.0))
        circ_width = np.where(dist <= self.circ_r, 2.0 * math.pi, 2.0 * half)
        start = np.concatenate([seg_start, np.arctan2(self.circ_wy, self.circ_wx) - half])
        return start, np.concatenate([np.abs(d), circ_width])


def _first_in_band(t_in: FloatArray, t_out: FloatArray, dz_lo: FloatArray, dz_hi: FloatArray,
                   inv_tan: FloatArray) -> FloatArray:
    """Smallest horizontal distance where each ray is inside each prism; ``inf`` if never.

    All arguments broadcast together. ``dz_lo``/``dz_hi`` are the band limits relative to
    the sensor height [m]; ``inv_tan`` is ``1 / tan(elevation)`` (finite: flat rays use a
    tiny tangent). Along the ray the height is in the band for ``t`` between
    ``dz_lo * inv_tan`` and ``dz_hi * inv_tan``; the hit is the start of the overlap of
    that interval with ``[t_in, t_out]``.
    """
    b1 = dz_lo * inv_tan
    b2 = dz_hi * inv_tan
    t_hit = np.maximum(t_in, np.minimum(b1, b2))
    ok = t_hit <= np.minimum(t_out, np.maximum(b1, b2))
    return np.where(ok, t_hit, np.inf)


def _inv_tan(tan_e: FloatArray) -> FloatArray:
    flat = np.abs(tan_e) < _FLAT_TAN
    return 1.0 / np.where(flat, np.where(tan_e < 0.0, -_FLAT_TAN, _FLAT_TAN), tan_e)


def _ground_t(height_m: float, tan_e: FloatArray) -> FloatArray:
    """Horizontal distance [m] at which rays reach the ground; ``inf`` for rays not going down."""
    down = tan_e < -_FLAT_TAN
    return np.where(down, height_m / -np.where(down, tan_e, -1.0), np.inf)


def _through_drops(world: World, origin_xy: FloatArray, ux: FloatArray, uy: FloatArray, tan_e: FloatArray,
                   t_ground: FloatArray, height_m: float) -> FloatArray:
    """Horizontal distance [m] at which rays meet the ground, the drops of ``world`` included.

    Rays ``(R,)`` (unit horizontal directions ``ux, uy``, elevation tangents ``tan_e``) from
    ``origin_xy`` at ``height_m`` reach ``z = 0`` at ``t_ground`` (``inf``: never). Where that
    point lies in a drop (the deepest one there), the ray goes on down and returns from
    the drop's floor at ``(h + depth) / -tan e`` or, if it leaves the drop's outline
    first, from the drop's vertical wall where it leaves it (the first crossing of the
    outline beyond ``t_ground``); a bottomless drop returns only from its walls.
    """
    out = t_ground.copy()
    if not world.drops:
        return out
    fin = np.flatnonzero(np.isfinite(t_ground))
    if fin.size == 0:
        return out
    tg = t_ground[fin]
    pts = np.column_stack([origin_xy[0] + tg * ux[fin], origin_xy[1] + tg * uy[fin]])
    which = world.drop_index(pts)
    into = which >= 0
    rays, which = fin[into], which[into]
    for k in np.unique(which):
        sel = rays[which == k]
        verts = world.drop_verts[int(k)]
        w = verts - origin_xy
        e = np.roll(verts, -1, axis=0) - verts
        num_t = w[:, 0] * e[:, 1] - w[:, 1] * e[:, 0]
        t_edge = _ray_segment_t(w[None, :, 0], w[None, :, 1], e[None, :, 0], e[None, :, 1], num_t[None, :],
                                ux[sel, None], uy[sel, None])
        t0 = t_ground[sel]
        t_exit = np.where(t_edge > t0[:, None], t_edge, np.inf).min(axis=1)
        depth = float(world.drop_depth[int(k)])
        t_floor = (height_m + depth) / -tan_e[sel] if math.isfinite(depth) else np.full(sel.shape[0], np.inf)
        out[sel] = np.minimum(t_floor, t_exit)
    return out


def _cast_exact(fp: _Footprints, ux: FloatArray, uy: FloatArray, tan_e: FloatArray, height_m: float,
                t_min: FloatArray, ground: bool, world: World | None = None,
                origin_xy: FloatArray | None = None) -> tuple[FloatArray, IntArray]:
    """First hit of each ray against every footprint: horizontal distance [m] and hit code."""
    n = ux.shape[0]
    best = np.full(n, np.inf)
    code = np.full(n, HIT_NONE, dtype=np.int64)
    if fp.size and n:
        t_in, t_out = fp.intervals(ux, uy)
        t_in = np.maximum(t_in, t_min[:, None])
        th = _first_in_band(t_in, t_out, (fp.z_lo - height_m)[None, :], (fp.z_hi - height_m)[None, :],
                            _inv_tan(tan_e)[:, None])
        k = np.argmin(th, axis=1)
        best = th[np.arange(n), k]
        code = np.where(np.isfinite(best), fp.code[k], HIT_NONE)
    if ground:
        tg = _ground_t(height_m, tan_e)
        if world is not None and origin_xy is not None:
            tg = _through_drops(world, origin_xy, ux, uy, tan_e, tg, height_m)
        below = (tg < best) & (tg >= t_min)
        best = np.where(below, tg, best)
        code = np.where(below, HIT_GROUND, code)
    return best, code


def cast_rays(world: World, shapes: DynamicShapes | None, origin_xyz: Any, directions_xyz: Any,
              max_range_m: float, min_range_m: Any = 0.0, ground: bool = True,
              static: bool = True) -> tuple[FloatArray, IntArray]:
    """Exact first hits of arbitrary rays (odom frame), without noise.

    For a few rays (the camera's lines of sight, checks in tests); :meth:`Lidar.scan` is
    the fast path for a full pattern.

    Args:
        world: static shapes.
        shapes: dynamic cylinders, or ``None`` for none.
        origin_xyz: ``(3,)`` ray origin ``x, y`` [m] and height above the ground [m].
        directions_xyz: ``(R, 3)`` directions (normalised here); a vertical ray sees only
            the ground.
        max_range_m: hits farther than this are not reported [m].
        min_range_m: scalar or ``(R,)``: hits nearer than this are skipped [m] (the ray
            starts there).
        ground: whether the ground ``z = 0`` returns.
        static: whether the world's segments and posts return, and its drops open the
            ground (without it the ground is flat everywhere).

    Returns:
        ``(ranges (R,) [m], hit (R,))``: ``inf`` and :data:`HIT_NONE` where nothing is hit
        within ``[min_range_m, max_range_m]``; otherwise the hit code as in
        :class:`LidarFrame`.

    Raises:
        InputError: for malformed origin, directions, ranges or shapes.
    """
    o = np.asarray(origin_xyz, dtype=float)
    if o.shape != (3,) or not np.isfinite(o).all():
        raise InputError("origin_xyz", "a finite (x, y, z) [m]", f"got {origin_xyz!r}")
    d = np.asarray(directions_xyz, dtype=float)
    if d.ndim != 2 or d.shape[1] != 3 or not np.isfinite(d).all():
        raise InputError("directions_xyz", "a finite (R, 3) array", f"shape {d.shape}")
    norm = np.linalg.norm(d, axis=1)
    if (norm <= 0.0).any():
        raise InputError("directions_xyz", "non-zero directions", "got a zero row")
    d = d / norm[:, None]
    try:
        rmax = float(max_range_m)
    except (TypeError, ValueError) as exc:
        raise InputError("max_range_m", "a number > 0 [m]", f"got {max_range_m!r}") from exc
    if not rmax > 0.0:
        raise InputError("max_range_m", "a number > 0 [m]", f"got {max_range_m!r}")
    rmin = np.broadcast_to(np.asarray(min_range_m, dtype=float), (d.shape[0],))
    if not np.isfinite(rmin).all() or (rmin < 0.0).any():
        raise InputError("min_range_m", "finite ranges >= 0 [m]", f"got {min_range_m!r}")
    if shapes is None:
        sxy, sr, sz = np.zeros((0, 2)), np.zeros(0), np.zeros((0, 2))
    else:
        sxy, sr, sz = shape_arrays(shapes)
    fp = _Footprints(world, sxy, sr, sz, o[:2], rmax, static=static, dynamic=True)
    horiz = np.hypot(d[:, 0], d[:, 1])
    slanted = horiz > 1e-9
    cos_e = np.where(slanted, horiz, 1.0)
    t, code = _cast_exact(fp, np.where(slanted, d[:, 0] / cos_e, 1.0), np.where(slanted, d[:, 1] / cos_e, 0.0),
                          np.where(slanted, d[:, 2] / cos_e, 0.0), float(o[2]), rmin * cos_e, ground,
                          world if static else None, o[:2])
    rng_m = t / cos_e
    # a vertical ray meets only the ground (or a drop's floor), straight below the origin
    below_m = o[2] + (float(world.drop_depth_at(o[:2])) if static and world.drops else 0.0)
    down = ground & (d[:, 2] < 0.0) & (below_m >= rmin)
    rng_m = np.where(slanted, rng_m, np.where(down, below_m, np.inf))
    code = np.where(slanted, code, np.where(down, HIT_GROUND, HIT_NONE))
    far = ~(rng_m <= rmax)
    return np.where(far, np.inf, rng_m), np.where(far, HIT_NONE, code)


@dataclass(frozen=True)
class _Candidates:
    """The nearest ``C`` footprint entries of every azimuth of a scan, plus what is needed
    to finish the rays they do not settle.

    Dense ``(C, A)`` arrays (rank by entry distance, azimuth); missing entries have
    ``t_in = inf``. ``t_next``, ``rest_lo``, ``rest_hi`` ``(A,)``: entry distance of the
    first entry not examined, and the lowest bottom / highest top among all entries not
    examined. ``pair_*``: every entry met by every azimuth, sorted by azimuth then
    entry distance, azimuth ``a`` owning ``pair_first[a] : pair_first[a] + pair_count[a]``.
    """

    t_in: FloatArray
    t_out: FloatArray
    z_lo: FloatArray
    z_hi: FloatArray
    code: IntArray
    t_next: FloatArray
    rest_lo: FloatArray
    rest_hi: FloatArray
    pair_k: IntArray
    pair_t_in: FloatArray
    pair_t_out: FloatArray
    pair_first: IntArray
    pair_count: IntArray


def _ragged(starts: IntArray, counts: IntArray) -> tuple[IntArray, IntArray]:
    """Flattened ``[starts[i], starts[i] + counts[i])`` ranges and the owner ``i`` of each element."""
    owner = np.repeat(np.arange(counts.shape[0]), counts)
    ends = np.cumsum(counts)
    within = np.arange(int(ends[-1]) if ends.size else 0) - np.repeat(ends - counts, counts)
    return starts[owner] + within, owner


def _select_candidates(fp: _Footprints, ux: FloatArray, uy: FloatArray, az0: float, d_az: float,
                       reach_m: float, n_cand: int) -> _Candidates:
    """Intersect only the (azimuth, entry) pairs an entry's arc of directions can contain,
    and keep the ``n_cand`` nearest entries of every azimuth."""
    n_az = ux.shape[0]
    start, width = fp.spans()
    # one extra azimuth each side: the exact intersection below decides
    j_lo = np.floor((start - az0) / d_az).astype(np.int64)
    j_hi = np.ceil((start + width - az0) / d_az).astype(np.int64)
    count = np.minimum(j_hi - j_lo + 1, n_az)
    j, k = _ragged(j_lo, count)
    j %= n_az
    n_seg_pairs = int(count[:fp.n_seg].sum())
    t_in = np.empty(j.shape[0])
    t_out = np.empty(j.shape[0])
    ks, js = k[:n_seg_pairs], j[:n_seg_pairs]
    t_in[:n_seg_pairs] = _ray_segment_t(fp.seg_wx[ks], fp.seg_wy[ks], fp.seg_ex[ks], fp.seg_ey[ks],
                                        fp.seg_num_t[ks], ux[js], uy[js])
    t_out[:n_seg_pairs] = t_in[:n_seg_pairs]
    kc, jc = k[n_seg_pairs:] - fp.n_seg, j[n_seg_pairs:]
    t_in[n_seg_pairs:], t_out[n_seg_pairs:] = _ray_circle_t(fp.circ_wx[kc], fp.circ_wy[kc], fp.circ_c0[kc],
                                                            ux[jc], uy[jc])
    keep = t_in <= reach_m
    j, k, t_in, t_out = j[keep], k[keep], t_in[keep], t_out[keep]
    order = np.lexsort((t_in, j))
    j, k, t_in, t_out = j[order], k[order], t_in[order], t_out[order]
    pair_count = np.bincount(j, minlength=n_az)
    pair_first = np.cumsum(pair_count) - pair_count
    rank = np.arange(j.shape[0]) - pair_first[j]
    d_in = np.full((n_cand, n_az), np.inf)
    d_out = np.full((n_cand, n_az), np.inf)
    d_lo = np.zeros((n_cand, n_az))
    d_hi = np.zeros((n_cand, n_az))
    d_code = np.full((n_cand, n_az), HIT_NONE, dtype=np.int64)
    sel = rank < n_cand
    r_s, j_s, k_s = rank[sel], j[sel], k[sel]
    d_in[r_s, j_s] = t_in[sel]
    d_out[r_s, j_s] = t_out[sel]
    d_lo[r_s, j_s] = fp.z_lo[k_s]
    d_hi[r_s, j_s] = fp.z_hi[k_s]
    d_code[r_s, j_s] = fp.code[k_s]
    t_next = np.full(n_az, np.inf)
    nxt = rank == n_cand
    t_next[j[nxt]] = t_in[nxt]
    rest_lo = np.full(n_az, np.inf)
    rest_hi = np.full(n_az, -np.inf)
    rest = ~sel
    np.minimum.at(rest_lo, j[rest], fp.z_lo[k[rest]])
    np.maximum.at(rest_hi, j[rest], fp.z_hi[k[rest]])
    return _Candidates(d_in, d_out, d_lo, d_hi, d_code, t_next, rest_lo, rest_hi, k, t_in, t_out,
                       pair_first, pair_count)


#: stands for "no hit" inside the dense band test (inf would give 0 * inf = NaN)
_BIG = 1e300


def _dense_hits(cand: _Candidates, tan_e: FloatArray, height_m: float) -> tuple[FloatArray, IntArray]:
    """First hit among the candidates for every ``(elevation, azimuth)``: ``(E, A)`` horizontal
    distances [m] (``inf`` for none) and hit codes.

    The layout keeps the azimuths (the long axis) contiguous, and the choice of the nearest
    candidate is done with arithmetic rather than ``argmin``/``where`` (both are slow on
    small inner axes and random masks).
    """
    n_cand, n_az = cand.t_in.shape
    n_el = tan_e.shape[0]
    inv = np.empty((n_el, n_az))
    inv[:] = _inv_tan(tan_e)[:, None]
    th = np.empty((n_cand, n_el, n_az))
    for c in range(n_cand):
        b1 = inv * (cand.z_lo[c] - height_m)
        b2 = inv * (cand.z_hi[c] - height_m)
        lo = np.minimum(b1, b2)
        hi = np.maximum(b1, b2, out=b2)
        np.maximum(lo, cand.t_in[c], out=lo)
        np.minimum(hi, cand.t_out[c], out=hi)
        np.maximum(lo, (lo > hi) * _BIG, out=th[c])
    best = th.min(axis=0)
    code = np.zeros((n_el, n_az), dtype=np.int64)
    for c in range(n_cand - 1, -1, -1):  # the lowest rank among equal distances wins
        code += (th[c] == best) * (cand.code[c] - code)
    none = best >= _BIG
    best[none] = np.inf
    code[none] = HIT_NONE
    return best, code


def _finish_rays(cand: _Candidates, fp: _Footprints, best: FloatArray, code: IntArray, tan_e: FloatArray,
                 height_m: float) -> int:
    """Re-cast, against all their azimuth's entries, the rays whose answer the candidates
    cannot settle; updates ``best``/``code`` in place and returns how many there were.

    A ray is settled when its hit lies before the first unexamined entry, or when its
    height there already rules out every unexamined band (rising above the highest top,
    or sinking below the lowest bottom).
    """
    e, a = np.nonzero(best > cand.t_next[None, :])
    if e.size == 0:
        return 0
    tan = tan_e[e]
    z_next = height_m + tan * cand.t_next[a]
    open_ = ((tan < 0.0) | (z_next <= cand.rest_hi[a])) & ((tan > 0.0) | (z_next >= cand.rest_lo[a]))
    e, a = e[open_], a[open_]
    if e.size == 0:
        return 0
    n_cand = cand.t_in.shape[0]
    pos, ray = _ragged(cand.pair_first[a] + n_cand, cand.pair_count[a] - n_cand)
    k = cand.pair_k[pos]
    th = _first_in_band(cand.pair_t_in[pos], cand.pair_t_out[pos], fp.z_lo[k] - height_m,
                        fp.z_hi[k] - height_m, _inv_tan(tan_e[e])[ray])
    order = np.lexsort((th, ray))
    first = np.cumsum(cand.pair_count[a] - n_cand) - (cand.pair_count[a] - n_cand)
    t_new = th[order[first]]
    k_new = k[order[first]]
    better = t_new < best[e, a]
    best[e[better], a[better]] = t_new[better]
    code[e[better], a[better]] = fp.code[k_new[better]]
    return int(e.size)


class Lidar:
    """A LiDAR with the pattern and noise of a :class:`LidarSpec`.

    Args:
        spec: the sensor model.
        rng: source of all randomness (pattern shifts, noise, dropouts).
    """

    def __init__(self, spec: LidarSpec, rng: np.random.Generator) -> None:
        if not isinstance(spec, LidarSpec):
            raise InputError("spec", "a LidarSpec", f"got {type(spec).__name__}")
        if not isinstance(rng, np.random.Generator):
            raise InputError("rng", "a numpy.random.Generator", f"got {type(rng).__name__}")
        self.spec = spec
        self.rng = rng
        #: rays of the last scan that the candidate pass could not settle (re-cast exactly)
        self.last_recast_rays: int = 0

    def _pattern(self) -> tuple[FloatArray, FloatArray]:
        """This frame's azimuths (robot frame) and elevations [rad]."""
        s = self.spec
        if s.mode == "2d":
            step = 2.0 * math.pi / s.beams_2d
            return -math.pi + step * np.arange(s.beams_2d, dtype=np.float64), np.zeros(1)
        du, dv = (float(v) for v in self.rng.random(2)) if s.non_repetitive else (0.0, 0.5)
        step = 2.0 * math.pi / s.n_azimuths
        az = -math.pi + step * (np.arange(s.n_azimuths, dtype=np.float64) + du)
        lo, hi = (math.radians(v) for v in s.vfov_deg)
        el = lo + ((hi - lo) / s.n_elevations) * (np.arange(s.n_elevations, dtype=np.float64) + dv)
        return az, el

    def _ground_with_drops(self, world: World, origin: FloatArray, ux: FloatArray, uy: FloatArray,
                           tan_e: FloatArray, tg: FloatArray) -> FloatArray:
        """``(E, A)`` horizontal distance to the ground of every ray, drops included (see :func:`_through_drops`)."""
        n_az = ux.shape[0]
        out = np.repeat(tg[:, None], n_az, axis=1)
        down = np.flatnonzero(np.isfinite(tg))
        if down.size:
            grid = np.repeat(tg[down, None], n_az, axis=1).ravel()
            t = _through_drops(world, origin, np.tile(ux, down.size), np.tile(uy, down.size),
                               np.repeat(tan_e[down], n_az), grid, self.spec.mount_height_m)
            out[down] = t.reshape(down.size, n_az)
        return out

    def scan(self, world: World, pose: Pose2D, shapes: DynamicShapes) -> LidarFrame:
        """One frame from ``pose`` (odom) of ``world`` and ``shapes`` (odom).

        Returns:
            the returns in the robot frame of ``pose``.

        Raises:
            InputError: for a non-finite pose, or malformed shapes or world.
        """
        if not isinstance(world, World):
            raise InputError("world", "a World", f"got {type(world).__name__}")
        check_pose(pose)
        sxy, sr, sz = shape_arrays(shapes)
        s = self.spec
        h = s.mount_height_m
        c, si = math.cos(pose.theta), math.sin(pose.theta)
        origin = np.array([pose.x + c * s.mount_x_m, pose.y + si * s.mount_x_m])
        az, el = self._pattern()
        n_az = az.shape[0]
        tan_e = np.tan(el)
        cos_e = np.cos(el)
        reach = s.range_max_m * float(cos_e.max())  # horizontal reach of the flattest ray
        fp = _Footprints(world, sxy, sr, sz, origin, reach)
        az_world = az + pose.theta
        tg = _ground_t(h, tan_e)[:, None]                          # (E, 1), or (E, A) with drops
        if world.drops:
            tg = self._ground_with_drops(world, origin, np.cos(az_world), np.sin(az_world), tan_e, tg[:, 0])
        if fp.size:
            cand = _select_candidates(fp, np.cos(az_world), np.sin(az_world), float(az_world[0]),
                                      2.0 * math.pi / n_az, reach, _CANDIDATES)
            t_hit, code = _dense_hits(cand, tan_e, h)              # (E, A)
            ground = tg < t_hit
            np.minimum(t_hit, tg, out=t_hit)
            code += ground * (HIT_GROUND - code)
            self.last_recast_rays = _finish_rays(cand, fp, t_hit, code, tan_e, h)
        else:
            t_hit = np.broadcast_to(tg, (tan_e.shape[0], n_az)).copy()
            code = np.full(t_hit.shape, HIT_GROUND, dtype=np.int64)
            self.last_recast_rays = 0
        flat = np.flatnonzero(t_hit.ravel() < np.inf)
        ei, ai = np.divmod(flat, n_az)
        rng_m = t_hit.ravel()[flat] * (1.0 / cos_e)[ei]
        code = code.ravel()[flat]
        if s.range_noise_m > 0.0:
            rng_m += s.range_noise_m * self.rng.standard_normal(rng_m.shape[0])
        keep = (rng_m >= s.range_min_m) & (rng_m <= s.range_max_m)
        if s.dropout_prob > 0.0:
            keep &= self.rng.random(rng_m.shape[0]) >= s.dropout_prob
        kept = np.flatnonzero(keep)
        ai, ei, rng_m, code = ai[kept], ei[kept], rng_m[kept], code[kept]
        horiz = rng_m * cos_e[ei]
        pts = np.empty((rng_m.shape[0], 3))
        pts[:, 0] = s.mount_x_m + horiz * np.cos(az)[ai]
        pts[:, 1] = horiz * np.sin(az)[ai]
        pts[:, 2] = h + rng_m * np.sin(el)[ei]
        ranges_2d = None
        if s.mode == "2d":
            ranges_2d = np.full(n_az, np.inf)
            ranges_2d[ai] = rng_m
        return LidarFrame(points_xyz=pts, hit=code.astype(np.int64, copy=False), ranges_2d=ranges_2d,
                          angle_min_rad=float(az[0]), angle_increment_rad=2.0 * math.pi / n_az)
