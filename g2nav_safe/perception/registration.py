"""Depth registration: a 2D box in the image -> the LiDAR points of its object -> an :class:`Observation`.

Per frame the cloud is projected once (:meth:`Registrar.project`, a :class:`ProjectedCloud`);
a point is *usable* when it is in front of the camera, inside the image, higher than
``ground_z_m + ground_clearance_m`` and within ``max_range_m`` of the camera. Per detection
(:meth:`Registrar.register_one`):

1. **crop**: the usable points whose pixels fall in the box shrunk by ``box_shrink`` of its
   width and height on each side (the frustum of the box);
2. **cluster** the crop only, with DBSCAN (open3d ``cluster_dbscan(eps, min_points)``, ``eps`` the
   larger of ``dbscan_eps_m`` and ``dbscan_eps_per_m`` times the crop's median depth: far objects
   are hit by sparser beams; a crop of
   more than :data:`VOXEL_ABOVE` points is clustered on the centroids of its voxels of edge
   ``eps / 1.5``, each point taking its voxel's label);
3. **choose** a cluster of at least ``min_points`` points. With a depth hint (``depth_m``,
   an RGB-D detector's) the one whose median optical depth is nearest the hint. Without, the
   best score ``fill * plausibility``: ``fill`` is the IoU of the cluster's projected bounding
   box with the crop window, ``plausibility`` is 1 when the cluster's median depth is within
   a factor ``range_factor`` of the pinhole depth ``fy H / h`` (``H`` the label's prior
   height, ``h`` the box height [px]) and ``range_factor / ratio`` beyond; scores within
   ``score_tie`` of the best are ties, won by the nearest cluster (an object in front occludes
   what is behind it);
4. **place**: position = median ``x, y`` of the cluster (robot frame), moved to the centre of
   the footprint completed behind the visible side (:func:`completed_centre`; setting
   ``surface_completion``), radius = 90th percentile of its points' horizontal distance to
   their median, clipped to ``[0.1, 2.0]`` m, height = its highest point above ``ground_z_m``
   (of the crop: the box shrink cuts the object's top off, so this is a lower bound);
   ``source = "cluster"``, ``point_indices`` index the full cloud.

**Fallback** when the crop or every cluster has fewer than ``min_points`` points: the pinhole
depth along the ray through the box centre, ``source = "pinhole"``, the label's prior radius,
no points, no height (the position is coarse; the tracker trusts it less).

**No observation** (``Registration.observation is None``, with ``reason``) for a box narrower
or lower than one pixel, or one that does not overlap the image. A wrong depth hint picks the
wrong cluster (the background): that is the error upstream verification must catch, and
:meth:`Registrar.register_one` with ``exclude_xy`` searches the same window again without the
rejected cluster.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from g2nav_safe.config import CameraSettings, RegistrationSettings
from g2nav_safe.errors import InputError, MissingDependency
from g2nav_safe.perception.camera_model import CameraModel, _points
from g2nav_safe.perception.footprint import fit_person_footprint
from g2nav_safe.perception.quantiles import median as _median
from g2nav_safe.perception.types import Detection, Observation

logger = logging.getLogger(__name__)

__all__ = ["FOOTPRINT_M", "PRIOR_HEIGHTS_M", "PRIOR_RADII_M", "VOXEL_ABOVE", "ProjectedCloud", "Registrar", "Registration",
           "bench_registration_case", "cluster_dbscan", "completed_centre"]

FloatArray = NDArray[np.float64]

#: prior object heights per label [m] (pinhole range, range plausibility)
PRIOR_HEIGHTS_M: Mapping[str, float] = {"person": 1.7, "cyclist": 1.7, "car": 1.5, "bag": 0.5, "stroller": 1.0,
                                        "wheelchair": 1.3, "dog": 0.6, "pole": 2.5}
#: prior footprint radii per label [m] (the pinhole fallback's radius)
PRIOR_RADII_M: Mapping[str, float] = {"person": 0.3, "cyclist": 0.6, "car": 2.0, "bag": 0.2, "stroller": 0.4,
                                      "wheelchair": 0.45, "dog": 0.3, "pole": 0.15}
#: prior radius of a label without its own [m]
DEFAULT_RADIUS_M = 0.3
#: a registered cluster's radius is clipped to this interval [m]
RADIUS_RANGE_M = (0.1, 2.0)
#: footprints ``(length, breadth)`` [m] of elongated labels (surface completion); others are round
FOOTPRINT_M: Mapping[str, tuple[float, float]] = {"car": (4.2, 1.8), "cyclist": (1.8, 0.6)}
#: candidate yaws of an elongated footprint relative to the viewing ray [rad]
_YAWS = np.linspace(0.0, 0.5 * math.pi, 46)
#: weight of the along-ray span in the yaw fit (a face seen edge-on returns few points: trust it less)
_ALONG_WEIGHT = 0.1
#: a crop with more points than this is clustered on the centroids of its voxels (DBSCAN's cost grows
#: with the density: the neighbours of every point are visited)
VOXEL_ABOVE = 128
#: the voxel's edge as a fraction of DBSCAN's eps (neighbouring voxels' centroids stay within eps)
VOXEL_OF_EPS = 1.0 / 1.5
#: a crop's voxels are found by counting over its box of cells (no sort) when it has at most this many cells per point
_DENSE_CELLS_PER_POINT = 16


def _rank(n: int, q: float) -> int:
    """Index of the ``q`` quantile in ``n`` sorted values (the nearest rank)."""
    return min(n - 1, max(0, round(q * (n - 1))))


def completed_centre(points_xy: FloatArray, viewpoint_xy: FloatArray, label: str,
                     median_xy: FloatArray | None = None) -> FloatArray:
    """The centre ``(2,)`` [m] of an object's footprint from the points on its visible side.

    A LiDAR sees the near side of an object only, so the median of its points lies in front of
    its centre (by ``0.7 r`` for a cylinder of radius ``r``, by half the length for a car seen
    from behind). In the frame of the viewing ray (through ``median_xy`` from ``viewpoint_xy``)
    let ``W`` be the points' lateral span and ``A`` their span along the ray (2nd to 98th
    percentiles). The footprint is completed as a square of side ``W`` (a round object) or, for a
    label in :data:`FOOTPRINT_M`, as its ``L x D`` rectangle at the yaw ``theta`` whose visible
    spans best match (least squares, the along-ray span weighted 0.1): lateral
    ``L sin(theta) + D cos(theta)``, along ``max(L cos(theta), D sin(theta))``.
    The centre is mid-span laterally and half the footprint's along-ray span ``S`` behind the
    nearest points (``S = W``, or ``L cos(theta) + D sin(theta)``; never less than ``A``).
    """
    median_xy = _median(points_xy) if median_xy is None else median_xy
    ray = median_xy - viewpoint_xy
    norm = float(np.hypot(*ray))
    if norm < 1e-6 or len(points_xy) < 3:
        return median_xy
    d = ray / norm
    n = np.array([-d[1], d[0]])
    rel = points_xy - viewpoint_xy
    spans = np.sort(np.column_stack([rel @ d, rel @ n]), axis=0)
    lo, hi = spans[_rank(len(spans), 0.02)], spans[_rank(len(spans), 0.98)]
    a_lo, a_hi, l_lo, l_hi = float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])
    width, depth_seen = float(l_hi - l_lo), float(a_hi - a_lo)
    if label in FOOTPRINT_M:
        length, breadth = FOOTPRINT_M[label]
        th = _YAWS
        lat = length * np.sin(th) + breadth * np.cos(th)
        vis = np.maximum(length * np.cos(th), breadth * np.sin(th))
        k = int(np.argmin((lat - width) ** 2 + _ALONG_WEIGHT * (vis - depth_seen) ** 2))
        span = float(length * np.cos(th[k]) + breadth * np.sin(th[k]))
    else:
        span = width
    span = max(span, depth_seen)
    return viewpoint_xy + (a_lo + 0.5 * span) * d + 0.5 * (l_lo + l_hi) * n


def cluster_dbscan(points_xyz: FloatArray, eps_m: float, min_points: int) -> NDArray[np.int64]:
    """DBSCAN labels of ``(N, 3)`` points (open3d): ``(N,)`` cluster ids ``>= 0``, ``-1`` for noise.

    Raises:
        MissingDependency: open3d is not installed (extra ``perception``).
    """
    try:
        import open3d as o3d
    except ImportError as exc:
        raise MissingDependency("depth registration (DBSCAN)", "open3d", "perception") from exc
    if len(points_xyz) == 0:
        return np.zeros(0, dtype=np.int64)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.ascontiguousarray(points_xyz, dtype=np.float64)))
    return np.asarray(cloud.cluster_dbscan(eps=float(eps_m), min_points=int(min_points), print_progress=False),
                      dtype=np.int64)


def _cluster_crop(points_xyz: FloatArray, eps_m: float, min_points: int) -> NDArray[np.int64]:
    """DBSCAN labels of a crop; above :data:`VOXEL_ABOVE` points, of its voxels' centroids."""
    n = len(points_xyz)
    if n <= VOXEL_ABOVE:
        return cluster_dbscan(points_xyz, eps_m, min_points)
    edge = VOXEL_OF_EPS * eps_m
    # column by column: an (n, 3) array minus a row is a numpy loop of length 3 per point, twice as slow
    cell = [np.floor((col - col.min()) / edge).astype(np.int64) for col in points_xyz.T]
    span = [int(c.max()) + 1 for c in cell]
    key = (cell[0] * span[1] + cell[1]) * span[2] + cell[2]
    n_cells = span[0] * span[1] * span[2]
    if n_cells <= _DENSE_CELLS_PER_POINT * n:   # a crop's box of cells is small: count them, no sort
        occupied = np.bincount(key, minlength=n_cells)
        cells = np.flatnonzero(occupied)
        rank = np.empty(n_cells, dtype=np.intp)
        rank[cells] = np.arange(len(cells))
        inverse, counts = rank[key], occupied[cells]   # as np.unique's: the occupied cells in key order
    else:
        _, inverse, counts = np.unique(key, return_inverse=True, return_counts=True)
    centroids = np.column_stack([np.bincount(inverse, weights=points_xyz[:, k]) for k in range(3)]) / counts[:, None]
    return cluster_dbscan(centroids, eps_m, min_points)[inverse]


@dataclass(frozen=True, eq=False)
class ProjectedCloud:
    """A cloud projected once into the camera, for all the boxes of a frame.

    Attributes:
        points_xyz: ``(N, 3)`` the cloud, robot frame [m].
        uv: ``(N, 2)`` pixels [px] (NaN behind the camera).
        depth: ``(N,)`` optical-axis depths [m].
        usable: ``(N,)`` True for a point that may be registered (in front, in the image,
            above the ground clearance, within range).
        index: ``(M,)`` indices of the usable points (into ``points_xyz``).
        u_usable, v_usable: ``(M,)`` their pixel coordinates (contiguous, for the crops) [px].
    """

    points_xyz: FloatArray
    uv: FloatArray
    depth: FloatArray
    usable: NDArray[np.bool_]
    index: NDArray[np.intp]
    u_usable: FloatArray = dataclasses.field(init=False, repr=False)
    v_usable: FloatArray = dataclasses.field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "u_usable", np.ascontiguousarray(self.uv[self.index, 0]))
        object.__setattr__(self, "v_usable", np.ascontiguousarray(self.uv[self.index, 1]))

    def __len__(self) -> int:
        return len(self.points_xyz)


@dataclass(frozen=True)
class Registration:
    """What registering one detection gave.

    Attributes:
        observation: the object in the robot frame, ``None`` when the box cannot be
            registered (see ``reason``).
        detection_index: index of the detection in the frame's list.
        n_crop_points: usable points inside the (shrunk) box, after any exclusion.
        n_clusters: DBSCAN clusters in the crop (noise not counted).
        fallback: True when the position is the pinhole range (no cluster was big enough).
        depth_m: optical-axis depth of the chosen cluster's median, or the pinhole depth [m]
            (``None`` without an observation): compare with the detection's depth hint.
        reason: why there is no observation or why it is a fallback (``""`` for a cluster).
    """

    observation: Observation | None
    detection_index: int
    n_crop_points: int
    n_clusters: int
    fallback: bool
    depth_m: float | None = None
    reason: str = ""


_NO_EXCLUSION = np.zeros((0, 2))


def _check_exclude(exclude_xy: Any) -> FloatArray:
    try:
        ex = np.asarray(exclude_xy, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError("exclude_xy", "a list of finite (x, y) positions [m]", repr(exclude_xy)[:80]) from exc
    if ex.size == 0:
        return np.zeros((0, 2))
    ex = ex.reshape(-1, 2) if ex.ndim <= 2 and ex.shape[-1] == 2 else ex
    if ex.ndim != 2 or ex.shape[1] != 2 or not np.isfinite(ex).all():
        raise InputError("exclude_xy", "a list of finite (x, y) positions [m]", f"shape {ex.shape}")
    return ex


class Registrar:
    """Registers 2D detections in the LiDAR cloud of the same instant (see the module docstring).

    Args:
        camera: the camera the boxes come from, its pose in the cloud's frame.
        settings: the registration settings (default: the default settings).
        label_heights: prior heights [m] per label, over :data:`PRIOR_HEIGHTS_M`.

    Raises:
        InputError: a wrong type, or a prior height that is not a finite number > 0.
    """

    def __init__(self, camera: CameraModel, settings: RegistrationSettings | None = None,
                 label_heights: Mapping[str, float] | None = None) -> None:
        if not isinstance(camera, CameraModel):
            raise InputError("camera", "a CameraModel", f"got {type(camera).__name__}")
        settings = RegistrationSettings() if settings is None else settings
        if not isinstance(settings, RegistrationSettings):
            raise InputError("settings", "a RegistrationSettings", f"got {type(settings).__name__}")
        heights = dict(PRIOR_HEIGHTS_M)
        if label_heights is not None:
            if not isinstance(label_heights, Mapping):
                raise InputError("label_heights", "a mapping label -> height [m]", f"got {type(label_heights).__name__}")
            for k, v in label_heights.items():
                if (not isinstance(k, str) or isinstance(v, bool) or not isinstance(v, (int, float))
                        or not math.isfinite(v) or v <= 0.0):
                    raise InputError(f"label_heights[{k!r}]", "a finite height > 0 [m]", repr(v))
                heights[k] = float(v)
        self.camera = camera
        self.settings = settings
        self.label_heights: Mapping[str, float] = heights

    @classmethod
    def from_settings(cls, camera: CameraSettings | CameraModel, settings: RegistrationSettings | None = None,
                      label_heights: Mapping[str, float] | None = None) -> Registrar:
        """A registrar for a camera given by its settings (or already a model)."""
        model = camera if isinstance(camera, CameraModel) else CameraModel.from_settings(camera)
        return cls(model, settings, label_heights)

    def prior_height_m(self, label: str) -> float:
        """The prior height of ``label`` [m] (``default_height_m`` for an unknown label)."""
        return float(self.label_heights.get(label, self.settings.default_height_m))

    def pinhole_depth_m(self, detection: Detection) -> float:
        """Optical-axis depth [m] at which an object of the label's prior height fills the box's height.

        ``inf`` for a box of zero height.
        """
        h = detection.box_xyxy[3] - detection.box_xyxy[1]
        return self.camera.fy * self.prior_height_m(detection.label) / h if h > 0.0 else math.inf

    # ------------------------------------------------------------------ per frame

    def project(self, points_xyz: Any) -> ProjectedCloud:
        """Project the frame's cloud once (for every box of the frame).

        Raises:
            InputError: ``points_xyz`` is not a finite ``(N, 3)`` array (an empty cloud is allowed:
                every box then falls back to the pinhole range).
        """
        pts = _points(points_xyz, "points_xyz")
        uv, depth = self.camera.project(pts)
        s = self.settings
        rel = pts - self.camera.position_robot
        q_dist2 = np.einsum("ij,ij->i", rel, rel)
        usable = (self.camera.in_image(uv, depth) & (pts[:, 2] > s.ground_z_m + s.ground_clearance_m)
                  & (q_dist2 <= s.max_range_m ** 2))
        return ProjectedCloud(pts, uv, depth, usable, np.flatnonzero(usable))

    def register(self, points_xyz: Any, detections: Sequence[Detection],
                 projected: ProjectedCloud | None = None) -> list[Registration]:
        """Register every detection of a frame (one :class:`Registration` each, same order).

        Args:
            points_xyz: ``(N, 3)`` the frame's cloud, robot frame [m].
            detections: the frame's detections.
            projected: the cloud already projected by :meth:`project` (not projected again).

        Raises:
            InputError: a bad cloud, a detection that is not a :class:`Detection`, or a
                ``projected`` cloud of another size.
        """
        if projected is None:
            projected = self.project(points_xyz)
        elif not isinstance(projected, ProjectedCloud):
            raise InputError("projected", "a ProjectedCloud from Registrar.project", f"got {type(projected).__name__}")
        elif points_xyz is not None and len(points_xyz) != len(projected):
            raise InputError("projected", f"the projection of the {len(points_xyz)} points given",
                             f"it has {len(projected)} points")
        return [self.register_one(projected, d, i) for i, d in enumerate(detections)]

    def register_one(self, projected: ProjectedCloud, detection: Detection, index: int = -1,
                     exclude_xy: Any = ()) -> Registration:
        """Register one detection in a projected cloud.

        Args:
            projected: the frame's :class:`ProjectedCloud`.
            detection: the box.
            index: the detection's index in its frame (kept in the result and the observation).
            exclude_xy: ``(x, y)`` robot-frame positions [m]: crop points within
                ``exclude_radius_m`` (horizontally) of any are dropped first (re-registration
                after a cluster was rejected).

        Raises:
            InputError: ``projected`` or ``detection`` of the wrong type, bad ``exclude_xy``.
        """
        if not isinstance(projected, ProjectedCloud):
            raise InputError("projected", "a ProjectedCloud from Registrar.project", f"got {type(projected).__name__}")
        if not isinstance(detection, Detection):
            raise InputError(f"detections[{index}]", "a Detection", f"got {type(detection).__name__}")
        exclude = _NO_EXCLUSION if isinstance(exclude_xy, tuple) and not exclude_xy else _check_exclude(exclude_xy)
        cam, s = self.camera, self.settings
        x0, y0, x1, y1 = detection.box_xyxy
        w, h = x1 - x0, y1 - y0
        if w < 1.0 or h < 1.0:
            return Registration(None, index, 0, 0, False, reason=f"degenerate box {w:.3g} x {h:.3g} px")
        if x1 <= 0.0 or y1 <= 0.0 or x0 >= cam.width_px or y0 >= cam.height_px:
            return Registration(None, index, 0, 0, False, reason="box outside the image")
        win = (max(x0 + s.box_shrink * w, 0.0), max(y0 + s.box_shrink * h, 0.0),
               min(x1 - s.box_shrink * w, float(cam.width_px)), min(y1 - s.box_shrink * h, float(cam.height_px)))
        u, v = projected.u_usable, projected.v_usable
        sel = np.flatnonzero((u >= win[0]) & (u <= win[2]))   # into the usable points; v on the column only
        v_sel = v[sel]
        sel = sel[(v_sel >= win[1]) & (v_sel <= win[3])]
        crop = projected.index[sel]
        if len(exclude) and len(crop):
            xy = projected.points_xyz[crop, :2]
            d2 = ((xy[:, None, :] - exclude[None, :, :]) ** 2).sum(axis=2)
            kept = (d2 > s.exclude_radius_m ** 2).all(axis=1)
            sel, crop = sel[kept], crop[kept]
        n_crop = len(crop)
        if n_crop < s.min_points:
            return self._pinhole(detection, index, n_crop, 0, f"{n_crop} points in the box (< min_points)")
        pts = projected.points_xyz[crop]
        depth = projected.depth[crop]
        eps = s.dbscan_eps_m
        if s.dbscan_eps_per_m > 0.0:
            eps = max(eps, s.dbscan_eps_per_m * float(_median(depth)))
        labels = _cluster_crop(pts, eps, s.dbscan_min_points)
        n_clusters = int(labels.max()) + 1 if len(labels) else 0
        sizes = np.bincount(labels[labels >= 0], minlength=n_clusters)
        big = np.flatnonzero(sizes >= s.min_points)
        if big.size == 0:
            return self._pinhole(detection, index, n_crop, n_clusters,
                                 f"no cluster of min_points in the {n_crop} points of the box")
        masks = [labels == c for c in big]
        med = np.array([float(_median(depth[m])) for m in masks])
        if detection.depth_m is not None:
            choice = int(np.argmin(np.abs(med - detection.depth_m)))
        else:
            choice = self._best_by_score(masks, u[sel], v[sel], med_depth=med, window=win,
                                         pinhole_m=self.pinhole_depth_m(detection))
        members = crop[masks[choice]]
        obs = self._observation(projected.points_xyz, members, detection, index)
        return Registration(obs, index, n_crop, n_clusters, False, float(med[choice]))

    # ------------------------------------------------------------------ helpers

    def _best_by_score(self, masks: list[NDArray[np.bool_]], u: FloatArray, v: FloatArray, med_depth: FloatArray,
                       window: tuple[float, float, float, float], pinhole_m: float) -> int:
        s = self.settings
        win_area = max((window[2] - window[0]) * (window[3] - window[1]), 1e-9)
        scores = np.empty(len(masks))
        for k, m in enumerate(masks):
            cu, cv = u[m], v[m]
            bx0, by0, bx1, by1 = cu.min(), cv.min(), cu.max(), cv.max()
            # the cluster's box lies inside the window: its IoU with the window is the area ratio
            fill = (bx1 - bx0) * (by1 - by0) / win_area
            ratio = med_depth[k] / pinhole_m if math.isfinite(pinhole_m) and pinhole_m > 0 else 1.0
            off = max(ratio, 1.0 / ratio) if ratio > 0 else math.inf
            plaus = 1.0 if off <= s.range_factor else s.range_factor / off
            scores[k] = fill * plaus
        ties = np.flatnonzero(scores >= scores.max() - s.score_tie)
        return int(ties[np.argmin(med_depth[ties])])

    def _observation(self, points_xyz: FloatArray, members: NDArray[np.intp], detection: Detection,
                     index: int) -> Observation:
        p = points_xyz[members]
        fitted = None
        if self.settings.surface_completion and detection.label == "person":
            fitted = fit_person_footprint(p[:, :2], self.camera.position_robot[:2])  # a circle on the visible arc
        if fitted is not None:
            centre, radius = fitted[0], min(max(float(fitted[1]), RADIUS_RANGE_M[0]), RADIUS_RANGE_M[1])
        else:
            centre = _median(p[:, :2])
            if self.settings.surface_completion:
                centre = completed_centre(p[:, :2], self.camera.position_robot[:2], detection.label, centre)
            dist = np.hypot(p[:, 0] - centre[0], p[:, 1] - centre[1])
            radius = float(np.clip(np.partition(dist, _rank(len(dist), 0.9))[_rank(len(dist), 0.9)],
                                   *RADIUS_RANGE_M))
        height = float(p[:, 2].max() - self.settings.ground_z_m)
        return Observation(centre, radius, detection.label, detection.confidence, "cluster", detection.box_xyxy,
                           np.sort(members).astype(np.intp), height, index, detection.tags)

    def _pinhole(self, detection: Detection, index: int, n_crop: int, n_clusters: int, why: str) -> Registration:
        depth = self.pinhole_depth_m(detection)
        x0, y0, x1, y1 = detection.box_xyxy
        if not (math.isfinite(depth) and depth > 0.0):
            return Registration(None, index, n_crop, n_clusters, True, reason=f"{why}; no pinhole range")
        point = self.camera.point_at_depth([[(x0 + x1) / 2.0, (y0 + y1) / 2.0]], depth)[0]
        radius = float(PRIOR_RADII_M.get(detection.label, DEFAULT_RADIUS_M))
        obs = Observation(point[:2], radius, detection.label, detection.confidence, "pinhole", detection.box_xyxy,
                          np.zeros(0, dtype=np.intp), None, index, detection.tags)
        return Registration(obs, index, n_crop, n_clusters, True, float(depth), why)


# ---------------------------------------------------------------------- benchmark case


def _cylinder_box(camera: CameraModel, centre_xy: FloatArray, radius_m: float, z0: float, z1: float
                  ) -> tuple[float, float, float, float]:
    ang = np.linspace(0.0, 2.0 * math.pi, 24, endpoint=False)
    ring = np.column_stack([centre_xy[0] + radius_m * np.cos(ang), centre_xy[1] + radius_m * np.sin(ang)])
    rim = np.vstack([np.column_stack([ring, np.full(len(ang), z)]) for z in (z0, z1)])
    uv, _ = camera.project(rim)
    lo = np.clip(uv.min(axis=0), 0.0, [camera.width_px, camera.height_px])
    hi = np.clip(uv.max(axis=0), 0.0, [camera.width_px, camera.height_px])
    return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])


def bench_registration_case(n_points: int = 20000, n_boxes: int = 10, seed: int = 0
                            ) -> tuple[Registrar, FloatArray, tuple[Detection, ...]]:
    """A synthetic frame for timing :meth:`Registrar.register`: the simulator's default camera,
    ``n_boxes`` people (1.7 m cylinders of radius 0.25 m, 3 - 12 m ahead, their camera-facing
    surface sampled as LiDAR returns) with their image boxes (no depth hints), a wall 15 m ahead
    behind them and the ground; ``n_points`` points in all (30 % people, 30 % wall, 40 % ground).

    Returns:
        ``(registrar, points_xyz (n_points, 3) [m], detections)``.

    Raises:
        InputError: ``n_points < 10 * n_boxes`` or ``n_boxes < 1``.
    """
    if isinstance(n_boxes, bool) or not isinstance(n_boxes, int) or n_boxes < 1:
        raise InputError("n_boxes", "an integer >= 1", repr(n_boxes))
    if isinstance(n_points, bool) or not isinstance(n_points, int) or n_points < 10 * n_boxes:
        raise InputError("n_points", f"an integer >= 10 * n_boxes = {10 * n_boxes}", repr(n_points))
    rng = np.random.default_rng(seed)
    camera = CameraModel.from_settings(CameraSettings())
    n_person = int(0.3 * n_points) // n_boxes
    n_wall = int(0.3 * n_points)
    n_ground = n_points - n_person * n_boxes - n_wall
    # people on a spread of bearings and ranges, so that their boxes do not coincide
    bearing = np.linspace(-0.6, 0.6, n_boxes) + rng.uniform(-0.03, 0.03, n_boxes)
    rng_m = rng.uniform(3.0, 12.0, n_boxes)
    centres = np.column_stack([rng_m * np.cos(bearing), rng_m * np.sin(bearing)])
    radius, height = 0.25, 1.7
    parts, dets = [], []
    cam_xy = camera.position_robot[:2]
    for c in centres:
        facing = math.atan2(cam_xy[1] - c[1], cam_xy[0] - c[0])
        a = facing + rng.uniform(-0.5 * math.pi, 0.5 * math.pi, n_person)
        z = rng.uniform(0.0, height, n_person)
        parts.append(np.column_stack([c[0] + radius * np.cos(a), c[1] + radius * np.sin(a), z]))
        dets.append(Detection(_cylinder_box(camera, c, radius, 0.0, height), "person", 0.9))
    parts.append(np.column_stack([np.full(n_wall, 15.0), rng.uniform(-12.0, 12.0, n_wall),
                                  rng.uniform(0.0, 2.5, n_wall)]))
    parts.append(np.column_stack([rng.uniform(0.5, 15.0, n_ground), rng.uniform(-12.0, 12.0, n_ground),
                                  rng.normal(0.0, 0.02, n_ground)]))
    points = np.vstack(parts) + rng.normal(0.0, 0.01, (n_points, 3))
    return Registrar(camera, RegistrationSettings()), points, tuple(dets)
