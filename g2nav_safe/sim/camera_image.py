"""The simulated camera's picture: a rendered RGB image and its per-pixel label image.

What a vision-language model (or the embedded palette segmenter) sees of a scenario.
Every pixel is a ray of the :class:`~g2nav_safe.sim.camera.CameraSpec`'s pinhole model
(``spec.model()``, through the pixel's centre), and shows the nearest of:

* the ground ``z = 0``, in the :data:`~g2nav_safe.social.segment.GROUND_PALETTE` colour of
  the world's region kind at the point where the ray meets it (the last region containing
  it, else the world's default ground); inside a :class:`~g2nav_safe.sim.world.Drop` the
  same kind, darker (the drop's own floor and walls are not drawn: the ray stops at ``z = 0``);
* walls and posts, within their height bands (colour ``wall``, darker with distance and
  where the surface turns away from the camera);
* the :class:`~g2nav_safe.sim.shapes.DynamicShapes` cylinders within their height bands
  (shapes of kind ``person`` in the ``person`` colour, all others -- bags -- in the
  ``object`` colour), shaded by the angle between the surface normal and the line of sight
  so they look round; their top and bottom faces are flat;
* the sky (``sky``) where a ray meets nothing (above the horizon, or past every shape).

Shading changes the palette colour by at most :data:`MAX_SHADE` per channel (the same
amount on all three), which is what the palette segmenter tolerates, so the label of a
pixel can be read back from its colour. The label image holds ids into
:data:`~g2nav_safe.social.segment.LABEL_NAMES` (``-1`` = unknown; the renderer labels
every pixel). Boxes and ids are not drawn here: the prompt builder draws them
(:func:`g2nav_safe.social.prompt.annotate_image`).

Speed: the rays are cast at ``scale`` times the spec's size (rays through the centres of
the coarse pixels, in the spec's own camera model: no scaled ``K``) and the result is
upsampled nearest to the spec's full size, so the returned image always has the spec's
size and every full-size pixel shows what the ray through the centre of its coarse pixel
sees (off by at most half a coarse pixel). The ground is one vectorised pass; every wall,
post and shape is intersected only with the rays inside its projected bounding box (the
box of its clipped bounding prism), so the cost is about the image plus the area the
shapes cover.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from g2nav_safe.errors import InputError
from g2nav_safe.geometry import to_odom_frame, to_robot_frame
from g2nav_safe.sim.camera import CameraSpec
from g2nav_safe.sim.lidar import _inv_tan, shape_arrays
from g2nav_safe.sim.shapes import DynamicShapes
from g2nav_safe.sim.world import World, check_pose
from g2nav_safe.social.segment import GROUND_PALETTE, LABEL_NAMES, label_id
from g2nav_safe.types import FloatArray, Pose2D

logger = logging.getLogger(__name__)

__all__ = ["EXAMPLE_SPEC", "MAX_SHADE", "RENDER_RANGE_M", "CameraImage", "example_scene", "render_camera",
           "save_example"]

#: largest change of a palette colour by shading, per channel [0-255]
MAX_SHADE = 20
#: walls, posts and shapes farther than this (horizontally) are not drawn [m]
RENDER_RANGE_M = 100.0
#: distance at which a wall is drawn darkest [m]
_WALL_FADE_M = 20.0
#: optical depth of the near clipping plane used for the bounding boxes [m]
_NEAR_M = 1e-3
#: |cos(elevation)| below this counts as a vertical ray
_VERTICAL = 1e-9

_WALL = label_id("wall")
_PERSON = label_id("person")
_OBJECT = label_id("object")
_SKY = label_id("sky")
#: palette colour of every label id, with one extra row (black) for -1
_COLOURS = np.array([GROUND_PALETTE[n] for n in LABEL_NAMES] + [(0, 0, 0)], dtype=np.int16)

IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class CameraImage:
    """One rendered camera frame.

    Attributes:
        rgb: ``(H, W, 3)`` uint8 RGB image, the spec's size.
        labels: ``(H, W)`` int16 label ids into ``names`` (``-1`` unknown).
        names: label names in id order (:data:`~g2nav_safe.social.segment.LABEL_NAMES`).
        stamp_s: the time the frame shows [s], if given.
        scale: the fraction of the spec's size at which the rays were cast.
    """

    rgb: NDArray[np.uint8]
    labels: NDArray[np.int16]
    names: tuple[str, ...]
    stamp_s: float | None = None
    scale: float = 1.0

    def __post_init__(self) -> None:
        if self.rgb.ndim != 3 or self.rgb.shape[2] != 3 or self.rgb.dtype != np.uint8:
            raise InputError("camera_image.rgb", "an (H, W, 3) uint8 array", f"{self.rgb.dtype} {self.rgb.shape}")
        if self.labels.shape != self.rgb.shape[:2] or self.labels.dtype != np.int16:
            raise InputError("camera_image.labels", f"an int16 array of shape {self.rgb.shape[:2]}",
                             f"{self.labels.dtype} {self.labels.shape}")

    @property
    def width_px(self) -> int:
        """Image width [px]."""
        return int(self.rgb.shape[1])

    @property
    def height_px(self) -> int:
        """Image height [px]."""
        return int(self.rgb.shape[0])

    def mask(self, name: str) -> NDArray[np.bool_]:
        """``(H, W)`` bool: the pixels labelled ``name``.

        Raises:
            InputError: ``name`` is not one of ``names``.
        """
        if name not in self.names:
            raise InputError("name", f"one of {list(self.names)}", f"got {name!r}")
        return self.labels == self.names.index(name)


@dataclass(frozen=True)
class _Rays:
    """The rays of the coarse pixels of one camera, in the robot frame (pose-independent).

    ``hx, hy``: unit horizontal direction; ``tan_e``: tangent of the elevation; ``inv_tan``:
    its inverse (finite); ``cos_e``: horizontal part of the unit ray. All ``(h, w)``.
    ``rows``, ``cols``: the coarse pixel shown by each full-size row and column.
    """

    hx: FloatArray
    hy: FloatArray
    tan_e: FloatArray
    inv_tan: FloatArray
    cos_e: FloatArray
    rows: IntArray
    cols: IntArray
    sx: float
    sy: float


@functools.lru_cache(maxsize=8)
def _rays(spec: CameraSpec, w: int, h: int) -> _Rays:
    sx, sy = w / spec.width_px, h / spec.height_px
    jj, ii = np.meshgrid((np.arange(w) + 0.5) / sx, (np.arange(h) + 0.5) / sy)
    d = spec.model().pixel_rays(np.column_stack([jj.ravel(), ii.ravel()])).reshape(h, w, 3)
    cos_e = np.hypot(d[..., 0], d[..., 1])
    vertical = cos_e < _VERTICAL
    safe = np.where(vertical, 1.0, cos_e)
    hx = np.where(vertical, 1.0, d[..., 0] / safe)
    hy = np.where(vertical, 0.0, d[..., 1] / safe)
    # a vertical ray gets a steep finite slope: it meets the ground right below the camera
    tan_e = np.where(vertical, np.sign(d[..., 2]) / _VERTICAL, d[..., 2] / safe)
    rows = np.minimum(np.floor((np.arange(spec.height_px) + 0.5) * sy).astype(np.int64), h - 1)
    cols = np.minimum(np.floor((np.arange(spec.width_px) + 0.5) * sx).astype(np.int64), w - 1)
    arrays = (hx, hy, tan_e, _inv_tan(tan_e), cos_e, rows, cols)
    for arr in arrays:
        arr.setflags(write=False)
    return _Rays(*arrays, sx=sx, sy=sy)


def _pixel_boxes(spec: CameraSpec, corners: FloatArray, edges: tuple[tuple[int, int], ...],
                 sx: float, sy: float, w: int, h: int) -> IntArray:
    """Coarse-pixel ranges ``(N, 4)`` ``[i0, i1, j0, j1)`` covering the projections of ``N``
    convex bodies (robot-frame ``(N, V, 3)`` vertices joined by ``edges``), clipped to the
    near plane and the image; empty (``i0 >= i1``) where a body is not in view."""
    rot = spec.rotation
    q = (corners - spec.position_robot) @ rot.T                                    # (N, V, 3) optical
    a = np.array([e[0] for e in edges])
    b = np.array([e[1] for e in edges])
    qa, qb = q[:, a], q[:, b]
    za, zb = qa[..., 2], qb[..., 2]
    cross = (za > _NEAR_M) != (zb > _NEAR_M)
    with np.errstate(divide="ignore", invalid="ignore"):
        f = np.where(cross, (_NEAR_M - za) / (zb - za), 0.0)
    qe = qa + f[..., None] * (qb - qa)                                              # on the near plane
    pts = np.concatenate([q, qe], axis=1)
    ok = np.concatenate([q[..., 2] > _NEAR_M, cross], axis=1)
    z = np.where(ok, pts[..., 2], 1.0)
    u = spec.fx * pts[..., 0] / z + spec.cx
    v = spec.fy * pts[..., 1] / z + spec.cy
    big = 1e9
    u0 = np.where(ok, u, big).min(axis=1)
    u1 = np.where(ok, u, -big).max(axis=1)
    v0 = np.where(ok, v, big).min(axis=1)
    v1 = np.where(ok, v, -big).max(axis=1)
    # coarse pixel j shows the full-size u = (j + 0.5) / sx; one pixel of margin each side
    j0 = np.clip(np.ceil(np.clip(u0, -big, big) * sx - 0.5) - 1, 0, w).astype(np.int64)
    j1 = np.clip(np.floor(np.clip(u1, -big, big) * sx - 0.5) + 2, 0, w).astype(np.int64)
    i0 = np.clip(np.ceil(np.clip(v0, -big, big) * sy - 0.5) - 1, 0, h).astype(np.int64)
    i1 = np.clip(np.floor(np.clip(v1, -big, big) * sy - 0.5) + 2, 0, h).astype(np.int64)
    none = ~ok.any(axis=1)
    i1[none] = 0
    i0[none] = 0
    return np.column_stack([i0, i1, j0, j1])


_QUAD_EDGES = ((0, 1), (1, 2), (2, 3), (3, 0))
_PRISM_EDGES = ((0, 1), (1, 2), (2, 3), (3, 0), (4, 5), (5, 6), (6, 7), (7, 4), (0, 4), (1, 5), (2, 6), (3, 7))


def _check_scale(scale: Any) -> float:
    if isinstance(scale, bool):
        raise InputError("scale", "a number in (0, 1] (fraction of the spec's size)", f"got {scale!r}")
    try:
        out = float(scale)
    except (TypeError, ValueError) as exc:
        raise InputError("scale", "a number in (0, 1] (fraction of the spec's size)", f"got {scale!r}") from exc
    if not 0.0 < out <= 1.0:
        raise InputError("scale", "a number in (0, 1] (fraction of the spec's size)", f"got {scale!r}")
    return out


class _Canvas:
    """Depth (horizontal distance along the ray [m]), label and shade buffers of the coarse image."""

    def __init__(self, rays: _Rays, origin_xy: FloatArray, height_m: float, theta: float) -> None:
        c, s = math.cos(theta), math.sin(theta)
        self.ux = c * rays.hx - s * rays.hy          # odom-frame horizontal directions
        self.uy = s * rays.hx + c * rays.hy
        self.rays = rays
        self.o = origin_xy
        self.h = height_m
        shape = rays.hx.shape
        self.t = np.full(shape, np.inf)
        self.label = np.full(shape, _SKY, dtype=np.int16)
        self.shade = np.zeros(shape)

    def ground(self, world: World) -> None:
        """The ground everywhere a ray goes down: its region kind, darker inside drops."""
        down = self.rays.tan_e < 0.0
        if not down.any():
            return
        t = self.h / -self.rays.tan_e[down]
        pts = np.column_stack([self.o[0] + t * self.ux[down], self.o[1] + t * self.uy[down]])
        region, _ = world._ground_flags(pts)
        kind_ids = np.array([label_id(r.kind) for r in world.regions] + [label_id(world.default_ground)],
                            dtype=np.int16)
        self.t[down] = t
        self.label[down] = kind_ids[region]
        if world.drops:
            shade = np.zeros(t.shape[0])
            shade[world.drop_index(pts) >= 0] = -1.0
            self.shade[down] = shade

    def segments(self, world: World, spec: CameraSpec, pose: Pose2D, w: int, h: int) -> None:
        """Wall panels and fixtures: zero-thickness vertical strips within their height bands."""
        a, b, band = world.seg_a, world.seg_b, world.seg_z
        if a.shape[0] == 0:
            return
        e = b - a
        wa = a - self.o
        s = np.clip(-np.einsum("ij,ij->i", wa, e) / np.einsum("ij,ij->i", e, e), 0.0, 1.0)
        keep = np.flatnonzero(np.hypot(wa[:, 0] + s * e[:, 0], wa[:, 1] + s * e[:, 1]) <= RENDER_RANGE_M)
        if keep.size == 0:
            return
        quad = np.empty((keep.size, 4, 3))
        for k, (p, z) in enumerate(((a, 0), (b, 0), (b, 1), (a, 1))):
            quad[:, k, :2] = to_robot_frame(pose, p[keep])
            quad[:, k, 2] = band[keep, z]
        boxes = _pixel_boxes(spec, quad, _QUAD_EDGES, self.rays.sx, self.rays.sy, w, h)
        for n, k in enumerate(keep.tolist()):
            i0, i1, j0, j1 = (int(v) for v in boxes[n])
            if i0 >= i1 or j0 >= j1:
                continue
            ux, uy = self.ux[i0:i1, j0:j1], self.uy[i0:i1, j0:j1]
            wx, wy = float(wa[k, 0]), float(wa[k, 1])
            ex, ey = float(e[k, 0]), float(e[k, 1])
            den = ux * ey - uy * ex
            with np.errstate(divide="ignore", invalid="ignore"):
                t = (wx * ey - wy * ex) / den                  # along the ray to the panel's line [m]
                along = (wx * uy - wy * ux) / den              # where on the panel, 0..1
            z = self.h + t * self.rays.tan_e[i0:i1, j0:j1]
            sub = self.t[i0:i1, j0:j1]
            hit = (along >= 0.0) & (along <= 1.0) & (t > 0.0) & (z >= band[k, 0]) & (z <= band[k, 1]) & (t < sub)
            if not hit.any():
                continue
            facing = np.abs(den) / math.hypot(ex, ey)           # |cos| of the ray and the panel's normal
            np.copyto(sub, t, where=hit)
            np.copyto(self.label[i0:i1, j0:j1], np.int16(_WALL), where=hit)
            np.copyto(self.shade[i0:i1, j0:j1], _wall_shade(t, facing), where=hit)

    def cylinders(self, centres: FloatArray, radius: FloatArray, band: FloatArray, labels: NDArray[np.int16],
                  spec: CameraSpec, pose: Pose2D, w: int, h: int) -> None:
        """Vertical cylinders within their height bands: side shaded by its normal, flat caps."""
        if centres.shape[0] == 0:
            return
        wc = centres - self.o
        dist = np.hypot(wc[:, 0], wc[:, 1])
        # a camera inside a footprint sees nothing of that shape (as the camera's boxes)
        keep = np.flatnonzero((dist > radius) & (dist - radius <= RENDER_RANGE_M))
        if keep.size == 0:
            return
        prism = np.empty((keep.size, 8, 3))
        c_r = to_robot_frame(pose, centres[keep])
        r = radius[keep]
        for k, (dx, dy) in enumerate(((-1, -1), (1, -1), (1, 1), (-1, 1))):
            for z in (0, 1):
                prism[:, k + 4 * z, 0] = c_r[:, 0] + dx * r
                prism[:, k + 4 * z, 1] = c_r[:, 1] + dy * r
                prism[:, k + 4 * z, 2] = band[keep, z]
        boxes = _pixel_boxes(spec, prism, _PRISM_EDGES, self.rays.sx, self.rays.sy, w, h)
        # nearest first, so that a shape hidden behind what is already drawn is skipped
        for n in np.argsort(dist[keep] - radius[keep], kind="stable").tolist():
            k = int(keep[n])
            i0, i1, j0, j1 = (int(v) for v in boxes[n])
            if i0 >= i1 or j0 >= j1:
                continue
            sub = self.t[i0:i1, j0:j1]
            if not sub.max() > dist[k] - radius[k]:
                continue  # every ray of its box already shows something nearer
            ux, uy = self.ux[i0:i1, j0:j1], self.uy[i0:i1, j0:j1]
            inv_tan = self.rays.inv_tan[i0:i1, j0:j1]
            wx, wy, rk = float(wc[k, 0]), float(wc[k, 1]), float(radius[k])
            p = ux * wx + uy * wy                              # distance to the point nearest the axis
            half = np.sqrt(np.maximum(p * p - (wx * wx + wy * wy - rk * rk), 0.0))  # half the chord [m]
            t_in = p - half
            b1 = (band[k, 0] - self.h) * inv_tan
            b2 = (band[k, 1] - self.h) * inv_tan
            t_hit = np.maximum(t_in, np.minimum(b1, b2))
            # a miss: the ray passes the circle (chord 0 at p^2 < c0 means no real root) or the band
            hit = (p * p >= wx * wx + wy * wy - rk * rk) & (t_hit <= np.minimum(p + half, np.maximum(b1, b2)))
            hit &= (t_in > 0.0) & (t_hit < sub)
            if not hit.any():
                continue
            # on the side, the normal's cosine with the line of sight is half / r
            cap = 0.5 if self.h > band[k, 1] else -0.5       # a top seen from above is lit
            shade = np.where(t_hit == t_in, 2.0 * half / rk - 1.0, cap)
            np.copyto(sub, t_hit, where=hit)
            np.copyto(self.label[i0:i1, j0:j1], labels[k], where=hit)
            np.copyto(self.shade[i0:i1, j0:j1], shade, where=hit)

    def sky(self) -> None:
        """A lighter sky towards the horizon."""
        sky = self.label == _SKY
        self.shade[sky] = np.clip(1.0 - 2.0 * np.arctan(self.rays.tan_e[sky]) / (0.5 * math.pi), -1.0, 1.0)

    def image(self) -> tuple[NDArray[np.uint8], NDArray[np.int16]]:
        shade = np.rint(MAX_SHADE * np.clip(self.shade, -1.0, 1.0)).astype(np.int16)
        colour = np.take(_COLOURS, self.label, axis=0)
        colour += shade[..., None]
        return np.clip(colour, 0, 255).astype(np.uint8), self.label


def _wall_shade(t_hit: FloatArray, facing: FloatArray) -> FloatArray:
    """``[-1, 1]``: lighter near and facing the camera, darker far and at a grazing angle."""
    with np.errstate(invalid="ignore"):
        near = 1.0 - np.clip(t_hit / _WALL_FADE_M, 0.0, 1.0)
    return near + 0.5 * facing - 0.5


def render_camera(world: World, pose: Pose2D, shapes: DynamicShapes, spec: CameraSpec, *, scale: float = 1.0,
                  stamp_s: float | None = None) -> CameraImage:
    """Render what the camera of ``spec`` on a robot at ``pose`` sees of ``world`` and ``shapes``.

    Args:
        world: the static world (walls, posts, ground regions, drops), odom frame.
        pose: the robot's pose in odom.
        shapes: the moving cylinders (people, bags), odom frame.
        spec: the camera (its pinhole model, mount and image size; its noise is not used).
        scale: cast the rays at this fraction of the spec's size, in (0, 1]; the image is
            upsampled nearest to the spec's full size (the camera model stays the spec's).
        stamp_s: the time the frame shows [s], kept on the result.

    Returns:
        the image and its labels, the spec's size (see the module docstring for what is drawn).

    Raises:
        InputError: a bad world, pose, shapes, spec, scale or stamp (the field is named).
    """
    if not isinstance(world, World):
        raise InputError("world", "a World", f"got {type(world).__name__}")
    check_pose(pose)
    if not isinstance(spec, CameraSpec):
        raise InputError("spec", "a CameraSpec", f"got {type(spec).__name__}")
    sc = _check_scale(scale)
    if stamp_s is not None and (isinstance(stamp_s, bool) or not isinstance(stamp_s, (int, float))
                                or not math.isfinite(stamp_s)):
        raise InputError("stamp_s", "a finite time [s] or None", f"got {stamp_s!r}")
    xy, radius, band = shape_arrays(shapes)
    w = max(1, round(spec.width_px * sc))
    h = max(1, round(spec.height_px * sc))
    rays = _rays(spec, w, h)
    origin = to_odom_frame(pose, spec.position_robot[:2])
    canvas = _Canvas(rays, np.asarray(origin, dtype=float), spec.mount_height_m, pose.theta)
    canvas.ground(world)
    canvas.segments(world, spec, pose, w, h)
    canvas.cylinders(world.post_xy, world.post_r, world.post_z, np.full(world.post_r.shape[0], _WALL, np.int16),
                     spec, pose, w, h)
    shape_labels = np.array([_PERSON if k == "person" else _OBJECT for k in shapes.kind], dtype=np.int16)
    canvas.cylinders(xy, radius, band, shape_labels, spec, pose, w, h)
    canvas.sky()
    rgb, labels = canvas.image()
    if (w, h) != (spec.width_px, spec.height_px):
        # two takes: much faster than one 2D fancy index
        rgb = np.take(np.take(rgb, rays.cols, axis=1), rays.rows, axis=0)
        labels = np.take(np.take(labels, rays.cols, axis=1), rays.rows, axis=0)
    return CameraImage(rgb=rgb, labels=labels, names=LABEL_NAMES,
                       stamp_s=None if stamp_s is None else float(stamp_s), scale=sc)


#: the camera of :func:`save_example`: 640 x 360, 90 degrees across, 0.4 m high, 3 degrees down
EXAMPLE_SPEC = CameraSpec(width_px=640, height_px=360, fx=320.0, fy=320.0, cx=320.0, cy=180.0,
                          pitch_rad=math.radians(3.0))


def example_scene() -> tuple[World, Pose2D, DynamicShapes]:
    """A scene with every class the camera draws: a floor apron, a path across grass, a road
    beyond a kerb line, a car park, a wall with a post, a hole, two people and a carried bag.

    Returns:
        ``(world, robot pose, shapes)`` in odom (the robot at the origin, looking along +x).
    """
    from g2nav_safe.sim.world import Drop, Post, Region, Segment

    regions = [Region(((-1.0, -1.5), (0.9, -1.5), (0.9, 1.5), (-1.0, 1.5)), "floor"),
               Region(((0.9, -0.9), (8.0, -1.3), (8.0, 1.3), (0.9, 0.9)), "path"),
               Region(((8.0, -30.0), (11.0, -30.0), (11.0, 30.0), (8.0, 30.0)), "road"),
               Region(((3.0, -9.0), (7.0, -9.0), (7.0, -2.5), (3.0, -2.5)), "car-park")]
    walls = [Segment((1.0, 2.0), (7.0, 3.5), 0.0, 1.6, "wall")]
    posts = [Post((5.0, 2.2), 0.15, 0.0, 1.2)]
    drops = [Drop(((2.0, -2.0), (2.6, -2.0), (2.6, -1.4), (2.0, -1.4)), 0.5)]
    world = World(walls, posts, regions, default_ground="grass", drops=drops)
    xy = np.array([[4.0, 0.4], [6.0, -0.5], [6.0, -0.85]])
    shapes = DynamicShapes(xy=xy, radius_m=np.array([0.25, 0.25, 0.15]),
                           z_m=np.array([[0.0, 1.75], [0.0, 1.65], [0.3, 0.75]]),
                           velocity_xy=np.zeros((3, 2)), kind=("person", "person", "bag"),
                           label=("person", "person", "bag"), owner=np.array([0, 1, 1], dtype=np.int64))
    return world, Pose2D(0.0, 0.0, 0.0), shapes


def save_example(path: str | Path, scenario: str | None = None, seed: int = 0, *, t_s: float = 0.0,
                 spec: CameraSpec | None = None, annotate: bool = True) -> CameraImage:
    """Render :func:`example_scene` (or a scenario, as its robot sees it at ``t_s``) and save it as a PNG.

    With ``annotate`` the saved picture is what a model is shown: the camera's boxes
    (:meth:`~g2nav_safe.sim.camera.Camera.observe`, without noise) with their shape index as the
    id, drawn by :func:`g2nav_safe.social.prompt.annotate_image`; the returned image is the plain one.

    Args:
        path: output file (``.png``).
        scenario: a scenario name (:func:`g2nav_safe.sim.scenarios.build_scenario`), or ``None``
            for :func:`example_scene`.
        seed: the scenario's seed.
        t_s: the time of the crowd's shapes [s] (the robot at its start pose).
        spec: the camera (default :data:`EXAMPLE_SPEC`).
        annotate: draw the boxes and ids on the saved picture.

    Returns:
        the rendered image (without the boxes).

    Raises:
        InputError: an unknown scenario or a file that cannot be written.
    """
    import cv2

    if scenario is None:
        world, pose, shapes = example_scene()
    else:
        from g2nav_safe.sim.crowd import Crowd
        from g2nav_safe.sim.scenarios import build_scenario

        sc = build_scenario(scenario, seed)
        world, pose = sc.world, sc.start
        shapes = Crowd(sc.agents, sc.world, rng=np.random.default_rng(seed)).shapes(t_s)
    spec = spec or EXAMPLE_SPEC
    img = render_camera(world, pose, shapes, spec, stamp_s=t_s)
    picture = img.rgb
    if annotate:
        from g2nav_safe.sim.camera import Camera
        from g2nav_safe.social.prompt import annotate_image
        from g2nav_safe.types import TrackedObject

        boxes = Camera(dataclasses.replace(spec, pixel_noise_px=0.0, wrong_depth_prob=0.0),
                       np.random.default_rng(0)).observe(world, pose, shapes)
        objects = [TrackedObject(b.shape_index, np.asarray(shapes.xy[b.shape_index], dtype=float), np.zeros(2),
                                 label=b.label, box_xyxy=b.box_xyxy) for b in boxes]
        picture = annotate_image(img.rgb, objects)
    out = Path(path)
    if not cv2.imwrite(str(out), np.ascontiguousarray(picture[..., ::-1]), [cv2.IMWRITE_PNG_COMPRESSION, 9]):
        raise InputError("path", "a writable .png file", f"could not write {out}")
    logger.info("camera image of %s saved to %s", scenario or "the example scene", out)
    return img
