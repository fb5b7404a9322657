"""The ``lidar`` detector: objects from the point cloud alone, classified by size and shape.

No camera and no model weights: the embedded default on a real robot. One frame:

1. keep the points between ``ground_z_m + min_height_m`` and ``ground_z_m + max_height_m``
   and within ``max_range_m`` horizontally of the cloud's origin (the sensor);
2. optionally downsample on a ``voxel_m`` grid in ``x, y`` (``numpy.unique`` on the voxel
   keys, with the inverse map kept, so every result refers to the INPUT points; a voxel weighs
   as many points as it holds in DBSCAN's core test);
3. cluster the ``x, y`` of the kept points with DBSCAN (:func:`weighted_dbscan`, eps
   ``cluster_eps_m``, ``cluster_min_points``; the voxels weighted by their point counts; on
   unit weights it gives open3d's ``cluster_dbscan`` clusters) in the plane: a person's head,
   torso and legs fall into one cluster, whatever the height of the rings that hit them;
4. describe each cluster by its footprint (PCA of its ``x, y``: the extents along the major and
   the minor axis), its height (its highest point above the ground) and its point count, and
   classify it (first match, extents [m], heights above the ground [m]):

   ========== ========================================================================
   class      rule
   ========== ========================================================================
   structure  long and thin (major > 1.5, minor < 0.3; a car's side excepted, below) or larger
              than a car (major > 6 or minor > 2.5): walls, hedges, parked rows. NOT reported
   car        major 2.5-6 and minor 1.2-2.5, or a car seen side-on: major 2.5-6, minor < 0.3,
              top 1.0-2.0 (a wall reaches the band's top), or its end seen from above (a roof
              sensor sees the boot or the bonnet): major 1.4-2.5, minor 1.0 to the major, top
              1.0-2.0 (seen end-on from a low sensor it is a line, structure: an obstacle anyway)
   pole       major < 0.2 and top > 1.5, or major < 0.3 and top > 2.1 (taller than a person)
   bag        top < 0.9 and major < 0.6 (a small object)
   person     major 0.2-1.0, minor >= 0.05 (a person 15 m from a 32-beam LiDAR shows 0.08), top 1.0-2.1
   ========== ========================================================================

   A cluster that fits no class (a table, a bench) is not reported: its points stay in the
   cloud, where the guards see them as obstacles.

5. people merged into one cluster (DBSCAN joins surfaces closer than ``cluster_eps_m``; in a
   dense crowd a third of the walkers near the robot were in such clusters, their points left
   as obstacles for the guards):

   * a row of 2-4 people side by side within :data:`SPLIT_RANGE_M` (wider than one person,
     :data:`SPLIT_MIN_MAJOR_M` to :data:`SPLIT_MAX_MAJOR_M`, person heights, thick, at least
     :data:`SPLIT_MIN_POINTS` points a part): split by k-means on ``x, y``
     (``scipy.cluster.vq.kmeans2``, started at evenly spaced points along the major axis:
     deterministic), ``k`` the smallest from 2 to 4 whose every part is a person on its own,
     at most :data:`SPLIT_PART_MAX_MAJOR_M` long, thick (an arc, not a line), with the parts'
     centres at least :data:`SPLIT_MIN_SEPARATION_M` apart; else the cluster stays as it was;
   * people against a tall structure (a wall rises above ``PERSON_MAX_TOP_M``, a person does
     not): within :data:`PEEL_RANGE_M`, the structure's voxels whose :data:`PEEL_CELL_M` cell
     stays below a person's top and that are farther than :data:`PEEL_CLEARANCE_M` from the
     taller cells are clustered again, and the thick person-class parts (or rows, as above)
     standing at least :data:`PEEL_MIN_OFFSET_M` off the line of the taller voxels beside them,
     without their voxels on that line, are reported (a stretch of wall beside the sensor, whose
     top its beams do not reach, lies on that line). The person's side against the wall stays with the structure (an obstacle).

   Neither ever reports a part that is not a person by the person rule: a wrong person would be
   tracked and its points registered, which the reflex zone ignores.

6. people partly hidden behind nearer people (:meth:`LidarDetector.detect_with_slivers` only): in a
   dense crowd a walker behind a walker shows a thin vertical sliver (about 10 points, 1.57-1.75 m
   tops in the ``corridor``), classed a pole. A pole-class cluster within :data:`SLIVER_RANGE_M`, of
   person height (:data:`SLIVER_MIN_TOP_M` to :data:`SLIVER_MAX_TOP_M`), with a nearer object's shadow
   beside one end of its bearings and none beside the other (the hidden person's limb), and not within
   :data:`SLIVER_WALL_CLEARANCE_M` of a taller cluster (a wall's piece), is an
   :class:`OccludedSliver` besides its pole observation. In the ``corridor`` (seeds 0-2, 150 frames)
   all 191 slivers were walkers' (the wall's pieces between shadows were excluded by the range, top and
   two-shadow rules); a pole of person height beside a nearer person's shadow is one too, which is why a
   sliver is never tracked as a person nor registered (g2nav_safe/perception/stack.py).

Flat clouds: when every kept point lies at one height (a LaserScan turned into points at the
scan's height) the height is unknown, and classes are told by the footprint alone. A person is
two legs (each 0.1-0.15 m across, apart by up to a stride, merged into one cluster at eps 0.3)
or one leg hiding the other: major 0.05-0.6 (:data:`FLAT_PERSON_MAJOR_M`; on the leg_tracker
bag 99 % of the walkers' clusters span less than 0.5 m). Not reported: a longer cluster, a
thinner one (a chair or table leg), a straight piece (major >= 0.15 with minor under 0.02 m or
8 % of the major: legs are arcs, walls are lines; on the bag this drops about half of the 0.15-0.25 m
wall fragments and 5 % of the walkers' clusters), and a cluster whose two ends both border
nearer points at the neighbouring bearings (within 6 beam spacings, 0.3 m nearer: a piece of
background left between two shadows, ``_Shadows``). A pole or a bag of leg size cannot be told
from a leg and is reported as a person. Heights are then ``None``, and the confidence is lower
(below).

Position: for a round object (person, pole, bag) the points lie on its near side, so the
centre is placed behind the nearest point along the sensor ray by the smaller of the half width
across the ray and the visible depth along it (both robust percentiles); this is the true centre
for a full cylinder and for its visible half. A person's radius (with heights) is at least
:data:`PERSON_MIN_RADIUS_M`: an occluder cuts a walker's cluster to a sliver. A car's centre is its PCA box centre, pushed away
from the sensor along the minor axis when only one side (less than 1.8 m) is seen.

Confidence: a size-fit score in ``(0, 1]``: each measured feature scores ``1`` at the middle of
its class range falling linearly to ``0.5`` at the range's edges (features with open ranges
score 1), times ``min(1, n / (2 min_points))`` for sparse clusters, times 0.7 for a flat cloud.

Speed: :func:`bench_lidar_case` (20k points: a corridor and six people, two of them peeled off
the walls) takes 8.8 ms (median of 200, 2 cores shared with other jobs at load 1-3; 11.5 ms before
the union-find components, the column-wise voxels and the numpy-exact quantiles), the ``g2nav-safe
bench`` frame 5.9 ms; the voxel grid bounds the DBSCAN input (1.7k voxels there), which dense
clouds would otherwise dominate. A 512-beam scan takes about 1.3 ms. Needs numpy and scipy only.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from g2nav_safe.config import LidarDetectorSettings, StackSettings
from g2nav_safe.errors import InputError
from g2nav_safe.perception.footprint import fit_person_footprint
from g2nav_safe.perception.quantiles import median, percentile, percentile_span
from g2nav_safe.perception.types import Detection, Observation

__all__ = ["ClusterShape", "LidarDetector", "OccludedSliver", "bench_lidar_case", "classify_cluster",
           "person_points", "weighted_dbscan"]

logger = logging.getLogger(__name__)

#: kept points spanning less than this in z make a flat cloud (a scan plane) [m]
FLAT_TOLERANCE_M = 0.01
#: a person's smallest minor extent in a cloud with heights [m] (sparse far clusters show less depth)
PERSON_MIN_MINOR_M = 0.05
#: footprint span of a person in a flat cloud (one leg's arc to two legs apart) [m]
FLAT_PERSON_MAJOR_M = (0.05, 0.6)
#: in a flat cloud, a cluster at least _STRAIGHT_MAJOR_M long whose minor extent is under
#: max(_STRAIGHT_MINOR_M, _STRAIGHT_RATIO * major) is a straight piece of wall, not legs (legs are arcs) [m]
_STRAIGHT_MAJOR_M = 0.15
_STRAIGHT_MINOR_M = 0.02
_STRAIGHT_RATIO = 0.08
#: a car seen from one side is assumed this wide [m]
_CAR_WIDTH_M = 1.8
#: confidence factor of a flat-cloud classification (footprint only)
_FLAT_CONFIDENCE = 0.7
#: a cluster's shape is measured on at most this many of its voxels (spread evenly over the grid order)
_SHAPE_SAMPLES = 512
#: smallest footprint radius reported [m]
_MIN_RADIUS_M = 0.05
#: smallest radius of a person in a cloud with heights (a person cut to a sliver by an occluder; the
#: blind zone takes the floor under a tracked person's disc as seen free) [m]
PERSON_MIN_RADIUS_M = 0.2
#: a cluster wider than this (and at most SPLIT_MAX_MAJOR_M) with person heights may be people side by side [m]
SPLIT_MIN_MAJOR_M = 0.9
#: the widest row of merged people that is split (SPLIT_MAX_PEOPLE of them) [m]
SPLIT_MAX_MAJOR_M = 2.8
#: most people a merged cluster is split into
SPLIT_MAX_PEOPLE = 4
#: a split part spans at most this (one person) [m]
SPLIT_PART_MAX_MAJOR_M = 0.65
#: a split cluster and each part are at least this thick: people show arcs (about 0.2 m deep), a low
#: wall or a rail a line (2 cm range noise makes it about 0.08 m thick) [m]
SPLIT_MIN_MINOR_M = 0.12
#: the parts' centres are at least this far apart (two people cannot stand closer) [m]
SPLIT_MIN_SEPARATION_M = 0.4
#: fewest voxels of a split part
SPLIT_MIN_VOXELS = 3
#: fewest points of a split part (a sparse far cluster's parts are anything: on nuScenes, 5-15 points
#: 13-17 m away split into false people)
SPLIT_MIN_POINTS = 20
#: clusters are split within this range of the sensor (where a person's cluster is dense) [m]
SPLIT_RANGE_M = 10.0
#: a person's highest point is below this above the ground (the person class's top) [m]
PERSON_MAX_TOP_M = 2.1
#: a voxel of a tall structure's cluster that is lower than PERSON_MAX_TOP_M and this close to a
#: taller one is the structure's own (peeling people off a wall) [m]
PEEL_CLEARANCE_M = 0.1
#: a structure's tallness is judged per cell of this size (its 5 cm voxels hold too few points) [m]
PEEL_CELL_M = 0.2
#: people are peeled off structures within this range of the sensor (where the guards look) [m]
PEEL_RANGE_M = 5.0
#: a voxel peeled off a structure holds at least this many points (a near person's columns are dense) [count]
PEEL_MIN_VOXEL_POINTS = 4
#: a peeled part's centre is at least this far from the line of the structure's taller voxels [m]
PEEL_MIN_OFFSET_M = 0.2
#: a peeled part is at least this thick (its side against the wall is cut off: a flatter arc) [m]
PEEL_MIN_MINOR_M = 0.08
#: the structure's taller voxels within this of a peeled part give that line [m]
PEEL_LINE_RADIUS_M = 1.5
#: an occluded person's sliver: a pole-class cluster whose top is a person's, from this [m] ...
SLIVER_MIN_TOP_M = 1.3
#: ... to this [m] (lower than PERSON_MAX_TOP_M: in the ``corridor`` the wall's pieces left between two
#: walkers' shadows top out at 1.96-2.09 m, the hidden walkers' slivers at 1.54-1.74 m)
SLIVER_MAX_TOP_M = 1.9
#: a sliver's neighbouring bearings are searched this far across the ray at its range [m]
SLIVER_WINDOW_M = 0.25
#: a point this much nearer than the sliver at a neighbouring bearing is its occluder's [m]
SLIVER_NEARER_M = 0.3
#: slivers are looked for within this range of the sensor (beyond it, in the ``corridor``, the wall's pieces
#: between shadows are as thin, as sparse and as low as the hidden walkers') [m]
SLIVER_RANGE_M = 10.0
#: a sliver this close to a cluster taller than SLIVER_MAX_TOP_M may be a piece of that wall [m]
SLIVER_WALL_CLEARANCE_M = 0.6


@dataclass(frozen=True)
class OccludedSliver:
    """A thin vertical sliver of person height beside a nearer object's shadow: most likely a person
    partly hidden behind someone nearer, possibly a pole (:meth:`LidarDetector.detect_with_slivers`).

    It is NOT an observation (never tracked as a person, its points never registered: a pole taken
    for a person must stay an obstacle). The blind zone may take the ground within its clearance
    of the sliver's points as seen free: a point on a person's surface lies within the body's
    radius of the centre, so that disc lies inside the person's body-and-clearance disc.

    Attributes:
        position: ``(2,)`` the centroid of its points' ``x, y`` [m] (robot frame).
        spread_m: the largest horizontal distance of its points from ``position`` [m].
        top_m: its highest point above the ground [m].
        point_indices: its rows in the input cloud.
        toward_shadow: ``(2,)`` unit vector across the sensor's ray at ``position``, toward the side the
            nearer object's shadow is on: the sliver is the hidden person's limb (its other side is
            free), where the ray grazes the body, so the centre lies about a body radius that way.
    """

    position: NDArray[np.float64]
    spread_m: float
    top_m: float
    point_indices: NDArray[np.intp]
    toward_shadow: NDArray[np.float64]


@dataclass(frozen=True)
class ClusterShape:
    """What the classifier knows about one cluster.

    Attributes:
        major_m: extent along the footprint's principal axis [m].
        minor_m: extent across it [m].
        top_m: highest point above the ground [m], ``None`` for a flat cloud (height unknown).
        n_points: number of input points in the cluster.
    """

    major_m: float
    minor_m: float
    top_m: float | None
    n_points: int


def _fit(value: float, lo: float, hi: float) -> float:
    """1 at the middle of ``[lo, hi]``, 0.5 at its edges (linear), clipped at 0.1 outside."""
    half = 0.5 * (hi - lo)
    if half <= 0.0:
        return 1.0
    return max(0.1, 1.0 - 0.5 * abs(value - 0.5 * (lo + hi)) / half)


def classify_cluster(shape: ClusterShape, min_points: int = 5) -> tuple[str | None, float]:
    """``(label, confidence)`` of a cluster by the rules of the module docstring.

    Args:
        shape: the cluster's footprint extents, height and point count.
        min_points: the detector's ``min_points`` (sparse clusters get a lower confidence).

    Returns:
        ``(None, 0.0)`` for structure and for a cluster that fits no class.
    """
    major, minor, top = shape.major_m, shape.minor_m, shape.top_m
    count = min(1.0, shape.n_points / (2.0 * max(1, min_points)))
    if major > 6.0 or minor > 2.5:
        return None, 0.0
    long_thin = major > 1.5 and minor < 0.3
    if top is None:  # flat cloud: footprint only
        lo, hi = FLAT_PERSON_MAJOR_M
        straight = major >= _STRAIGHT_MAJOR_M and minor < max(_STRAIGHT_MINOR_M, _STRAIGHT_RATIO * major)
        if not lo <= major <= hi or straight:
            return None, 0.0
        return "person", _FLAT_CONFIDENCE * _fit(major, lo, hi) * count
    if 2.5 <= major <= 6.0 and (1.2 <= minor <= 2.5 or (minor < 0.3 and 1.0 <= top <= 2.0)):
        score = _fit(major, 2.5, 6.0) * (_fit(minor, 1.2, 2.5) if minor >= 1.2 else 0.75)
        return "car", score * _fit(top, 1.0, 2.0) * count
    if 1.4 <= major < 2.5 and 1.0 <= minor <= major and 1.0 <= top <= 2.0:  # an end seen from above
        return "car", 0.75 * _fit(major, 1.4, 2.5) * _fit(top, 1.0, 2.0) * count
    if long_thin:
        return None, 0.0
    if (major < 0.2 and top > 1.5) or (major < 0.3 and top > 2.1):
        return "pole", _fit(major, 0.0, 0.3) * count
    if top < 0.9 and major < 0.6:
        return "bag", _fit(major, 0.0, 0.6) * _fit(top, 0.0, 0.9) * count
    if 0.2 <= major <= 1.0 and minor >= PERSON_MIN_MINOR_M and 1.0 <= top <= 2.1:
        return "person", _fit(major, 0.2, 1.0) * _fit(top, 1.0, 2.1) * count
    return None, 0.0


def _check_points(points_xyz: Any) -> NDArray[np.float64]:
    pts = np.asarray(points_xyz, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise InputError("points_xyz", "an (N, 3) array [m]", f"shape {pts.shape}")
    if not np.isfinite(pts).all():
        bad = int((~np.isfinite(pts).all(axis=1)).sum())
        raise InputError("points_xyz", "finite points [m]", f"{bad} of {len(pts)} rows hold NaN or inf")
    return pts


def weighted_dbscan(xy: NDArray[np.float64], weights: NDArray[np.integer], eps_m: float,
                    min_points: int) -> NDArray[np.intp]:
    """DBSCAN of weighted points in the plane: a label per row of ``xy`` (``-1``: noise).

    A point is core when the weights of the points within ``eps_m`` (itself included) sum to at
    least ``min_points``; core points within ``eps_m`` of each other share a cluster; a non-core
    point within ``eps_m`` of a core point joins (one of) its cluster(s). With unit weights this is
    DBSCAN (Ester et al. 1996, as open3d's ``cluster_dbscan``); with a voxel's point count as its
    weight it is DBSCAN on the points the voxels stand for, so a thin pole that fills two voxels
    still forms a cluster. Labels are numbered from 0 in no particular order.

    Args:
        xy: ``(N, 2)`` points [m].
        weights: ``(N,)`` positive weights (point counts).
        eps_m: neighbourhood radius [m].
        min_points: weight a core point's neighbourhood needs.
    """
    from scipy.spatial import cKDTree

    n = len(xy)
    if n == 0:
        return np.zeros(0, dtype=np.intp)
    w = np.asarray(weights, dtype=float)
    pairs = cKDTree(xy).query_pairs(eps_m, output_type="ndarray")
    i, j = pairs[:, 0], pairs[:, 1]
    core = w + np.bincount(i, w[j], n) + np.bincount(j, w[i], n) >= min_points
    both = core[i] & core[j]
    comp = _component_roots(n, i[both], j[both])
    labels = np.where(core, comp, -1).astype(np.intp)
    border = core[i] & ~core[j]
    labels[j[border]] = comp[i[border]]
    border = core[j] & ~core[i]
    labels[i[border]] = comp[j[border]]
    _, labels[labels >= 0] = np.unique(labels[labels >= 0], return_inverse=True)
    return labels


def _component_roots(n: int, a: NDArray[np.intp], b: NDArray[np.intp]) -> NDArray[np.intp]:
    """The connected components of the graph on ``0 .. n-1`` with the edges ``(a[k], b[k])``: each node's
    component named by its smallest node.

    Union-find in whole-array steps: every edge between two trees hooks the root of the larger
    name under the smaller one (``np.minimum.at``), then every node jumps to its root; repeated until
    no edge joins two trees. The names order the components as ``scipy.sparse.csgraph.connected_components``
    numbers them (by their smallest node), without building the sparse graph and its transpose
    (3 times faster on a frame's 1-2k voxels).
    """
    parent = np.arange(n, dtype=np.intp)
    while len(a):
        ra, rb = parent[a], parent[b]
        cross = ra != rb
        if not cross.any():
            break
        ra, rb = ra[cross], rb[cross]
        np.minimum.at(parent, np.maximum(ra, rb), np.minimum(ra, rb))
        while True:   # to the roots (a parent is never larger than its node: this ends)
            up = parent[parent]
            if np.array_equal(up, parent):
                break
            parent = up
    return parent


class _Shadows:
    """Which clusters of a flat cloud (a scan from the origin) lie between two nearer objects' shadows.

    A piece of wall left between the shadows of two walkers is a short cluster whose two ends
    touch nearer points (the walkers) at the neighbouring bearings; legs in the open do not (their
    neighbours are the farther background). Such a piece is not reported: its extent is not its
    object's, and its centre slides along the wall as the shadows move (a false walker).
    """

    #: bearings searched beyond each end of a cluster, in beam spacings
    BEAMS = 6
    #: a neighbour this much nearer than the cluster's end casts the shadow [m]
    NEARER_M = 0.3

    def __init__(self, xy: NDArray[np.float64]) -> None:
        angle = np.arctan2(xy[:, 1], xy[:, 0])
        order = np.argsort(angle)
        self.angle, self.range = angle[order], np.hypot(xy[order, 0], xy[order, 1])
        steps = np.diff(self.angle)
        steps = steps[steps > 1e-9]
        self.spacing = float(np.median(steps)) if len(steps) else 0.0

    def _hidden(self, lo: float, hi: float, end_range_m: float) -> bool:
        a, b = np.searchsorted(self.angle, (lo, hi))
        return bool(b > a and (self.range[a:b] < end_range_m - self.NEARER_M).any())

    def cut_on_both_sides(self, xy: NDArray[np.float64]) -> bool:
        if self.spacing <= 0.0:
            return False
        angle = np.arctan2(xy[:, 1], xy[:, 0])
        rng = np.hypot(xy[:, 0], xy[:, 1])
        i, j = int(np.argmin(angle)), int(np.argmax(angle))
        window = self.BEAMS * self.spacing
        return (self._hidden(angle[i] - window, angle[i] - 1e-9, rng[i])
                and self._hidden(angle[j] + 1e-9, angle[j] + window, rng[j]))


def _groups(labels: NDArray[np.intp]) -> list[tuple[int, NDArray[np.intp]]]:
    """``(label, rows)`` for each distinct value of ``labels``, in increasing label order."""
    small = len(labels) and -(2 ** 15) <= int(labels.min()) and int(labels.max()) < 2 ** 15
    # the same stable order; on 16-bit keys numpy sorts by radix, 6x faster than on the labels' intp
    order = np.argsort(labels.astype(np.int16) if small else labels, kind="stable")
    ordered = labels[order]
    starts = np.flatnonzero(np.r_[True, ordered[1:] != ordered[:-1]]) if len(order) else np.zeros(0, int)
    ends = np.r_[starts[1:], len(order)]
    return [(int(ordered[a]), order[a:b]) for a, b in zip(starts, ends)]


def _extents(xy: NDArray[np.float64]) -> tuple[float, float, NDArray[np.float64]]:
    """``(major, minor, major_axis)``: the robust extents [m] of ``xy`` along and across its principal axis."""
    d = xy - median(xy)
    _, vecs = np.linalg.eigh(d.T @ d / max(1, len(d) - 1))
    return _robust_extent(d @ vecs[:, 1]), _robust_extent(d @ vecs[:, 0]), vecs[:, 1]


def _group_max(groups: NDArray[np.intp], values: NDArray[np.float64], n: int) -> NDArray[np.float64]:
    """The largest of ``values`` in each group ``0 .. n-1`` (``-inf`` for an empty one); ``np.maximum.at``
    without its per-element cost."""
    out = np.full(n, -np.inf)
    if len(groups):
        order = np.lexsort((values, groups))
        last = np.r_[groups[order][1:] != groups[order][:-1], True]
        out[groups[order][last]] = values[order][last]
    return out


def _structure_line(part_xy: NDArray[np.float64], tall_xy: NDArray[np.float64]
                    ) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    """``(point, unit normal)`` of the line of the tall voxels within :data:`PEEL_LINE_RADIUS_M` of a
    part's centre (their principal axis), ``None`` when too few are there to tell."""
    centre = median(part_xy)
    near = tall_xy[np.hypot(*(tall_xy - centre).T) <= PEEL_LINE_RADIUS_M]
    if len(near) < 2 * SPLIT_MIN_VOXELS:
        return None
    mid = near.mean(axis=0)
    _, vecs = np.linalg.eigh(np.cov((near - mid).T))
    return mid, vecs[:, 0]


def _robust_extent(values: NDArray[np.float64]) -> float:
    if len(values) < 20:
        return float(values.max() - values.min())
    lo, hi = percentile_span(values, 2.0, 98.0)
    return float(hi - lo)


class LidarDetector:
    """Clusters above the ground, classified by size and shape (see the module docstring).

    Args:
        settings: the stack's settings (``perception.lidar`` and ``perception.camera`` are read),
            or a :class:`~g2nav_safe.config.LidarDetectorSettings` alone, ``None`` for the defaults.
        camera: a camera model (``project``, ``in_image``; see
            :class:`~g2nav_safe.perception.camera_model.CameraModel`); when given, each
            observation carries the image box of its points (and their ground footprint) if in view.

    Attributes:
        name: ``"lidar"``.
        needs_image: False (it reads the cloud, not the image).
        uses_points: True: call :meth:`detect_points` with the frame's cloud.
        settings: the detector's settings.
        camera: the camera model, or ``None``.
    """

    name = "lidar"
    needs_image = False
    uses_points = True

    def __init__(self, settings: StackSettings | LidarDetectorSettings | None = None, *,
                 camera: Any = None) -> None:
        if settings is None:
            settings = LidarDetectorSettings()
        elif isinstance(settings, StackSettings):
            settings = settings.perception.lidar
        if not isinstance(settings, LidarDetectorSettings):
            raise InputError("settings", "StackSettings, LidarDetectorSettings or None",
                             f"got {type(settings).__name__}")
        self.settings = settings
        self.camera = camera
        self._flat: bool | None = None  # the last frame's kind, to log when it changes

    def detect(self, image: Any, stamp_s: float) -> tuple[Detection, ...]:
        """No image detections: this detector reads the cloud (:meth:`detect_points`). Returns ``()``."""
        return ()

    def detect_points(self, points_xyz: NDArray[np.float64], stamp_s: float, *,
                      boxes: bool = True) -> tuple[Observation, ...]:
        """The objects in one cloud, nearest first.

        Args:
            points_xyz: ``(N, 3)`` points [m], robot (sensor) frame; ``N = 0`` is allowed.
            stamp_s: acquisition time of the points [s] (kept for the protocol; not used).
            boxes: with a camera model, give each observation its image box (:meth:`image_box`);
                ``False`` leaves ``box_xyxy`` ``None`` for a caller that needs the boxes of a few
                observations only (the stack's LiDAR fill asks :meth:`image_box` for those).

        Returns:
            One :class:`~g2nav_safe.perception.types.Observation` (source ``"lidar"``) per
            classified cluster; ``point_indices`` index ``points_xyz``.

        Raises:
            InputError: ``points_xyz`` is not ``(N, 3)`` or holds a non-finite value.
        """
        return self._detect(points_xyz, boxes, slivers=False)[0]

    def detect_with_slivers(self, points_xyz: NDArray[np.float64], stamp_s: float, *, boxes: bool = True
                            ) -> tuple[tuple[Observation, ...], tuple[OccludedSliver, ...]]:
        """:meth:`detect_points` (the same observations), and the frame's occluded slivers.

        A sliver is a cluster of the ``pole`` class (major extent < 0.2 m) whose top is a person's
        (:data:`SLIVER_MIN_TOP_M` to :data:`PERSON_MAX_TOP_M`) and that has, at a bearing just beyond
        either end of its angular span (within :data:`SLIVER_WINDOW_M` across the ray at its range),
        a clustered point at least :data:`SLIVER_NEARER_M` nearer than its nearest point: the
        shadow's edge of a nearer object. In the 50-person ``corridor`` these are walkers behind
        walkers (1.57-1.75 m tops, about 10 points); a pole in the open has no such neighbour. The
        pole's observation is reported as before: a sliver changes no label and no track.

        Args:
            points_xyz, stamp_s, boxes: as :meth:`detect_points`.

        Returns:
            ``(observations, slivers)``; slivers in the order of the clusters.

        Raises:
            InputError: as :meth:`detect_points`.
        """
        return self._detect(points_xyz, boxes, slivers=True)

    def _detect(self, points_xyz: NDArray[np.float64], boxes: bool, slivers: bool
                ) -> tuple[tuple[Observation, ...], tuple[OccludedSliver, ...]]:
        pts = _check_points(points_xyz)
        s = self.settings
        if len(pts) == 0:
            return (), ()
        z = pts[:, 2] - s.ground_z_m
        r2 = pts[:, 0] * pts[:, 0]   # as x**2 + y**2, in place: a cloud-sized temporary less
        r2 += pts[:, 1] * pts[:, 1]
        keep = np.flatnonzero((z >= s.min_height_m) & (z <= s.max_height_m) & (r2 <= s.max_range_m ** 2))
        if len(keep) < s.min_points:
            return (), ()
        kz = z[keep]
        flat = float(kz.max() - kz.min()) < FLAT_TOLERANCE_M
        if flat != self._flat:
            logger.info("lidar detector: %s", "a flat cloud (a scan): classes by footprint only" if flat
                        else "a cloud with heights: classes by footprint and height")
            self._flat = flat
        kxy = np.column_stack([pts[keep, 0], pts[keep, 1]])   # pts[keep, :2], a third of its time
        centres, inverse, counts = self._voxels(kxy)
        vlabels = weighted_dbscan(centres, counts, s.cluster_eps_m, s.cluster_min_points)
        if vlabels.max(initial=-1) < 0:
            return (), ()
        labels = vlabels[inverse]
        groups = _groups(labels)
        vgroups = dict(_groups(vlabels))
        shadows = _Shadows(kxy) if flat else None
        out = []
        poles: list[tuple[int, NDArray[np.intp], float]] = []
        for label, members in groups:
            if label < 0 or len(members) < s.min_points:
                continue
            if shadows is not None and shadows.cut_on_both_sides(pts[keep[members], :2]):
                continue
            top = None if flat else float(kz[members].max())
            vox = vgroups[label]
            obs = self._observation(centres[vox], len(members), top, keep[members], pts)
            if top is not None and (obs is None or obs.label == "person"):
                parts = self._split_people(centres[vox], vox, inverse[members], kz[members], keep[members], pts)
                if not parts and obs is None and top > PERSON_MAX_TOP_M:
                    parts = self._peel_people(centres, counts, vox, inverse[members], kz[members], keep[members],
                                              pts)
                if parts:
                    out.extend(parts)
                    continue
            if obs is not None:
                out.append(obs)
                if slivers and obs.label == "pole" and top is not None and SLIVER_MIN_TOP_M <= top <= SLIVER_MAX_TOP_M:
                    poles.append((label, members, top))
        out.sort(key=lambda o: float(np.hypot(*o.position)))
        if boxes and self.camera is not None:
            out = [dataclasses.replace(o, box_xyxy=self.image_box(pts[o.point_indices])) for o in out]
        if poles:
            tall_labels = [label for label, members in groups if label >= 0 and kz[members].max() > SLIVER_MAX_TOP_M]
            tall = centres[np.isin(vlabels, tall_labels)]
            found = self._slivers(poles, centres, vlabels, kxy, keep, tall)
        else:
            found = ()
        return tuple(out), found

    @staticmethod
    def _slivers(poles: list[tuple[int, NDArray[np.intp], float]], centres: NDArray[np.float64],
                 vlabels: NDArray[np.intp], kxy: NDArray[np.float64], keep: NDArray[np.intp],
                 tall: NDArray[np.float64]) -> tuple[OccludedSliver, ...]:
        """The pole-class clusters of person height beside a nearer clustered voxel's bearing
        (:meth:`detect_with_slivers`); ``tall``: the voxel centres of the clusters taller than
        :data:`SLIVER_MAX_TOP_M` [m]."""
        from scipy.spatial import cKDTree

        walls = cKDTree(tall) if len(tall) else None
        clustered = np.flatnonzero(vlabels >= 0)
        angle = np.arctan2(centres[clustered, 1], centres[clustered, 0])
        order = np.argsort(angle)
        angle, rng, owner = angle[order], np.hypot(*centres[clustered[order]].T), vlabels[clustered[order]]
        # the bearings wrap at +-pi: the table is extended by a turn on both sides
        angle = np.concatenate([angle - 2.0 * math.pi, angle, angle + 2.0 * math.pi])
        rng, owner = np.tile(rng, 3), np.tile(owner, 3)
        out = []
        for label, members, top in poles:
            xy = kxy[members]
            a = np.arctan2(xy[:, 1], xy[:, 0])
            ref = float(a[0])
            a = ref + (a - ref + math.pi) % (2.0 * math.pi) - math.pi   # unwrapped about one point
            r = np.hypot(xy[:, 0], xy[:, 1])
            near = float(r.min())
            if near <= 1e-6 or near > SLIVER_RANGE_M:
                continue
            window = math.atan2(SLIVER_WINDOW_M, near)
            lo, hi = float(a.min()), float(a.max())
            shadow, level = [], []
            for a0, a1 in ((lo - window, lo), (hi, hi + window)):
                i, j = np.searchsorted(angle, (a0, a1))
                other = owner[i:j] != label
                shadow.append(bool((other & (rng[i:j] < near - SLIVER_NEARER_M)).any()))
                level.append(bool((other & (np.abs(rng[i:j] - near) < SLIVER_NEARER_M)).any()))
            # one side a nearer object's shadow, the other a limb (farther background or nothing beside it):
            # no shadow is a pole in the open, two a piece of background between two shadows, something at
            # the sliver's own range beside its free end the rest of a wall
            if shadow[0] == shadow[1] or level[1 if shadow[0] else 0]:
                continue
            centre = xy.mean(axis=0)
            ray = centre / max(float(np.hypot(*centre)), 1e-9)
            side = np.array([-ray[1], ray[0]]) * (-1.0 if shadow[0] else 1.0)   # counter-clockwise: larger bearing
            if walls is not None and walls.query(centre, distance_upper_bound=SLIVER_WALL_CLEARANCE_M)[0] < math.inf:
                continue   # beside a wall: perhaps a piece of it
            out.append(OccludedSliver(centre, float(np.hypot(*(xy - centre).T).max()), top, keep[members], side))
        return tuple(out)

    def _voxels(self, xy: NDArray[np.float64]
                ) -> tuple[NDArray[np.float64], NDArray[np.intp], NDArray[np.intp]]:
        """``(centres, inverse, counts)``: the centroids of the occupied ``voxel_m`` cells of ``xy``, each
        row's cell and each cell's number of rows (``xy`` itself, the identity and ones when
        ``voxel_m = 0``)."""
        s = self.settings
        if s.voxel_m <= 0.0:
            return xy, np.arange(len(xy), dtype=np.intp), np.ones(len(xy), dtype=np.intp)
        kx, ky = (np.floor(xy[:, k] / s.voxel_m).astype(np.int64) for k in (0, 1))   # by column: no row broadcast
        kx -= kx.min()
        ky -= ky.min()
        code = kx * (int(ky.max()) + 1) + ky
        _, inverse, counts = np.unique(code, return_inverse=True, return_counts=True)
        centres = np.column_stack([np.bincount(inverse, xy[:, 0]), np.bincount(inverse, xy[:, 1])])
        return centres / counts[:, None], inverse.astype(np.intp), counts.astype(np.intp)

    def _observation(self, xy: NDArray[np.float64], n_points: int, top: float | None,
                     indices: NDArray[np.intp], pts: NDArray[np.float64]) -> Observation | None:
        """The observation of one cluster, ``None`` if it is not reported.

        Args:
            xy: its voxel centroids (its points without voxels) [m]: the shape is measured on these.
            n_points: its number of input points.
            top: its highest point above the ground [m], ``None`` for a flat cloud.
            indices: its rows in ``pts``.
            pts: the input cloud.
        """
        s = self.settings
        if len(xy) > _SHAPE_SAMPLES:  # a wall's hundreds of voxels: an even subset measures it as well
            xy = xy[np.linspace(0, len(xy) - 1, _SHAPE_SAMPLES).astype(np.intp)]
        centre = median(xy)
        d = xy - centre
        cov = d.T @ d / max(1, len(d) - 1)
        _, vecs = np.linalg.eigh(cov)
        major_axis, minor_axis = vecs[:, 1], vecs[:, 0]
        along, across = d @ major_axis, d @ minor_axis
        major, minor = _robust_extent(along), _robust_extent(across)
        label, confidence = classify_cluster(ClusterShape(major, minor, top, n_points), s.min_points)
        if label is None:
            return None
        if label == "car":
            position = centre + major_axis * 0.5 * (along.max() + along.min()) \
                + minor_axis * 0.5 * (across.max() + across.min())
            missing = max(0.0, _CAR_WIDTH_M - minor)
            away = 1.0 if float(minor_axis @ position) >= 0.0 else -1.0
            position = position + away * minor_axis * 0.5 * missing
            radius = 0.5 * math.hypot(major, max(minor, _CAR_WIDTH_M))
        else:
            fitted = None
            if label == "person" and top is not None:  # on the points: voxel centroids sit inside the surface
                raw = pts[indices[np.linspace(0, len(indices) - 1, min(len(indices), _SHAPE_SAMPLES)).astype(np.intp)],
                          :2]
                fitted = fit_person_footprint(raw, np.zeros(2))
            if fitted is not None:  # a circle on the visible arc (g2nav_safe/perception/footprint.py)
                position, radius = fitted
            else:
                position, radius = self._round_centre(xy, centre, top is None)
            if label == "person" and top is not None:   # a sliver of a person (occluded) is still a person's width
                radius = max(radius, PERSON_MIN_RADIUS_M)
        return Observation(position, max(radius, _MIN_RADIUS_M), label, float(min(1.0, max(0.0, confidence))),
                           "lidar", None, indices, top, -1, ())

    def _split_people(self, xy: NDArray[np.float64], vox: NDArray[np.intp], member_vox: NDArray[np.intp],
                      member_z: NDArray[np.float64], indices: NDArray[np.intp],
                      pts: NDArray[np.float64]) -> list[Observation]:
        """The people of a cluster that is a row of 2-4 people merged by DBSCAN, ``[]`` if it is not one.

        A candidate spans more than :data:`SPLIT_MIN_MAJOR_M` (wider than one person) and at most
        :data:`SPLIT_MAX_MAJOR_M`, is thick (minor extent >= :data:`SPLIT_MIN_MINOR_M`: people show
        arcs, a low wall a line) and reaches a person's height. Its voxels are split by k-means on
        ``x, y`` (``scipy.cluster.vq.kmeans2``, seeded, ``k`` = 2 to 4, the smallest that works):
        the split is kept when every part is classified a person on its own, spans at most
        :data:`SPLIT_PART_MAX_MAJOR_M`, is thick as well, and the part centres are at least
        :data:`SPLIT_MIN_SEPARATION_M` apart. Anything else stays as it was (not reported, or
        one person): a wrong split would make a track of something that is not a person.

        Args:
            xy: the cluster's voxel centroids [m].
            vox: their voxel numbers.
            member_vox: the voxel of each of the cluster's input points.
            member_z: their heights above the ground [m].
            indices: their rows in ``pts``.
            pts: the input cloud.
        """
        from scipy.cluster.vq import kmeans2

        if len(xy) < 2 * SPLIT_MIN_VOXELS or len(member_z) < 2 * SPLIT_MIN_POINTS \
                or float(np.hypot(*np.ptp(xy, axis=0))) <= SPLIT_MIN_MAJOR_M \
                or float(np.hypot(*median(xy))) > SPLIT_RANGE_M:
            return []   # (the box's diagonal bounds the major extent: one person, no PCA needed)
        major, minor, major_axis = _extents(xy)
        top = float(member_z.max())
        if not (SPLIT_MIN_MAJOR_M < major <= SPLIT_MAX_MAJOR_M and minor >= SPLIT_MIN_MINOR_M
                and 1.0 <= top <= 2.1):
            return []
        row = np.full(int(vox.max()) + 1, -1, dtype=np.intp)
        row[vox] = np.arange(len(vox))
        member_row = row[member_vox]
        along = (xy - xy.mean(axis=0)) @ major_axis
        for k in range(2, SPLIT_MAX_PEOPLE + 1):
            # seeded at evenly spaced points along the row: deterministic, and the right start for a row
            seeds = np.quantile(along, (np.arange(k) + 0.5) / k)
            init = xy.mean(axis=0) + seeds[:, None] * major_axis[None, :]
            centroids, part = kmeans2(xy, init, iter=10, minit="matrix", seed=0)
            parts = []
            for c in range(k):
                sel = np.flatnonzero(part == c)
                if len(sel) < SPLIT_MIN_VOXELS:
                    break
                pmaj, pmin, _ = _extents(xy[sel])
                mine = np.isin(member_row, sel)
                n = int(mine.sum())
                label, _ = classify_cluster(ClusterShape(pmaj, pmin, float(member_z[mine].max()), n),
                                            self.settings.min_points)
                if label != "person" or pmaj > SPLIT_PART_MAX_MAJOR_M or pmin < SPLIT_MIN_MINOR_M \
                        or n < SPLIT_MIN_POINTS:
                    break
                parts.append((sel, mine))
            else:
                gaps = np.hypot(*(centroids[:, None, :] - centroids[None, :, :]).T)
                if gaps[~np.eye(k, dtype=bool)].min() < SPLIT_MIN_SEPARATION_M:
                    continue
                out = []
                for sel, mine in parts:
                    top_part = float(member_z[mine].max())
                    obs = self._observation(xy[sel], int(mine.sum()), top_part, indices[mine], pts)
                    if obs is None or obs.label != "person":
                        return []
                    out.append(obs)
                return out
        return []

    def _peel_people(self, centres: NDArray[np.float64], counts: NDArray[np.intp], vox: NDArray[np.intp],
                     member_vox: NDArray[np.intp], member_z: NDArray[np.float64], indices: NDArray[np.intp],
                     pts: NDArray[np.float64]) -> list[Observation]:
        """The people standing against a tall structure that DBSCAN merged them with, ``[]`` if none.

        A wall rises above a person (:data:`PERSON_MAX_TOP_M`); a person does not. The cluster's
        voxels within :data:`PEEL_RANGE_M` of the sensor whose :data:`PEEL_CELL_M` cell's highest
        point is lower than that, and that are farther than
        :data:`PEEL_CLEARANCE_M` from every taller voxel (the wall's own lower voxels touch its
        taller ones), are clustered again (DBSCAN as the frame); each new cluster is reported
        when, without its voxels within :data:`PEEL_CLEARANCE_M` of the line of the taller voxels
        near it (:func:`_structure_line`: a stretch of wall beside the sensor, whose top the beams
        do not reach, lies on that line), it is a person (or a row of people,
        :meth:`_split_people`) that is thick (at least :data:`PEEL_MIN_MINOR_M` across: an arc)
        and stands :data:`PEEL_MIN_OFFSET_M` off the line. Everything else stays in the structure
        (not reported).

        Args:
            centres: the frame's voxel centroids [m]; counts: their point counts.
            vox: the cluster's voxel numbers.
            member_vox, member_z, indices: the voxel, the height above the ground [m] and the row in
                ``pts`` of each of the cluster's input points.
            pts: the input cloud.
        """
        from scipy.spatial import cKDTree

        s = self.settings
        near_sensor = np.hypot(centres[vox, 0], centres[vox, 1]) <= PEEL_RANGE_M + PEEL_CELL_M
        if np.count_nonzero(near_sensor) < SPLIT_MIN_VOXELS:
            return []
        vox = vox[near_sensor]
        # tallness per PEEL_CELL_M cell: a wall's 5 cm voxel holds a point or two of its column, its cell many
        cell = np.floor(centres[vox] / PEEL_CELL_M).astype(np.int64)
        _, cell_of, = np.unique(cell[:, 0] * 1_000_003 + cell[:, 1], return_inverse=True)
        vtop = _group_max(member_vox, member_z, len(centres))
        cell_top = _group_max(cell_of, vtop[vox], int(cell_of.max()) + 1)
        is_tall = cell_top[cell_of] > PERSON_MAX_TOP_M
        # a person within PEEL_RANGE_M fills its 5 cm columns with a dozen points or more; a wall's
        # sparse low voxels (1-3 points: far, or between the beams) hold no one and cost the clustering
        low = vox[~is_tall & (np.hypot(centres[vox, 0], centres[vox, 1]) <= PEEL_RANGE_M)
                  & (counts[vox] >= PEEL_MIN_VOXEL_POINTS)]
        tall = vox[is_tall]
        if len(tall) == 0 or len(low) < SPLIT_MIN_VOXELS:
            return []
        near, _ = cKDTree(centres[tall]).query(centres[low], distance_upper_bound=PEEL_CLEARANCE_M)
        low = low[~np.isfinite(near)]
        if len(low) < SPLIT_MIN_VOXELS:
            return []
        labels = weighted_dbscan(centres[low], counts[low], s.cluster_eps_m, s.cluster_min_points)
        out: list[Observation] = []
        for label, rows in _groups(labels):
            if label < 0:
                continue
            part_vox = low[rows]
            if float(vtop[part_vox].max()) < 1.0:   # lower than any person (and than a split's row)
                continue
            line = _structure_line(centres[part_vox], centres[tall])
            if line is None:
                continue
            mid, normal = line
            # the part's voxels on the structure's line are the structure's (a wall beside the sensor)
            part_vox = part_vox[np.abs((centres[part_vox] - mid) @ normal) >= PEEL_CLEARANCE_M]
            if len(part_vox) < SPLIT_MIN_VOXELS:
                continue
            if abs(float((median(centres[part_vox]) - mid) @ normal)) < PEEL_MIN_OFFSET_M:
                continue
            mine = np.isin(member_vox, part_vox)
            n = int(mine.sum())
            if n < s.min_points:
                continue
            _, minor, _ = _extents(centres[part_vox])
            if minor < PEEL_MIN_MINOR_M:
                continue
            top = float(member_z[mine].max())
            obs = self._observation(centres[part_vox], n, top, indices[mine], pts)
            parts = self._split_people(centres[part_vox], part_vox, member_vox[mine], member_z[mine],
                                       indices[mine], pts)
            if parts:
                out.extend(parts)
            elif obs is not None and obs.label == "person":
                out.append(obs)
        return out

    @staticmethod
    def _round_centre(xy: NDArray[np.float64], centre: NDArray[np.float64],
                      flat: bool) -> tuple[NDArray[np.float64], float]:
        """Centre and radius of a round object whose near side the points are (module docstring)."""
        dist = float(np.hypot(*centre))
        if dist < 1e-6:
            return centre, 0.5 * _robust_extent(xy[:, 0])
        ray = centre / dist
        perp = np.array([-ray[1], ray[0]])
        depth = xy @ ray
        half_width = 0.5 * _robust_extent(xy @ perp)
        if flat:  # legs: the person stands between them, just behind the arcs
            return centre, max(half_width, 0.1)
        lo = percentile(depth, 2.0) if len(depth) >= 20 else float(depth.min())
        visible = _robust_extent(depth)
        along = lo + min(half_width, visible)
        across = float(median(xy @ perp))
        return ray * along + perp * across, max(half_width, 0.5 * visible)

    def image_box(self, cluster_xyz: NDArray[np.float64]) -> tuple[float, float, float, float] | None:
        """Image box [px] of a cluster's ``(K, 3)`` points [m] and their ground footprint, clipped to the
        image; ``None`` if none is in view or there is no camera model."""
        if self.camera is None:
            return None
        ground = cluster_xyz.copy()
        ground[:, 2] = self.settings.ground_z_m
        uv, depth = self.camera.project(np.vstack([cluster_xyz, ground]))
        seen = np.asarray(self.camera.in_image(uv, depth), dtype=bool)
        if not seen.any():
            return None
        inside = uv[seen]
        w, h = float(self.camera.width_px), float(self.camera.height_px)
        x0, y0 = inside.min(axis=0)
        x1, y1 = inside.max(axis=0)
        return (float(np.clip(x0, 0, w)), float(np.clip(y0, 0, h)), float(np.clip(x1, 0, w)),
                float(np.clip(y1, 0, h)))


def person_points(x: float, y: float, rng: np.random.Generator, *, n: int = 300, radius_m: float = 0.25,
                  height_m: float = 1.75, visible_only: bool = True) -> NDArray[np.float64]:
    """A person as an upright cylinder of surface points [m], seen from the origin when ``visible_only``.

    Args:
        x, y: centre of the cylinder [m].
        rng: random generator.
        n: number of points.
        radius_m: the cylinder's radius [m].
        height_m: its height above z = 0 [m].
        visible_only: keep only the half facing the origin (what a LiDAR there sees).
    """
    facing = math.atan2(-y, -x)
    span = math.pi / 2.0 if visible_only else math.pi
    ang = facing + rng.uniform(-span, span, n)
    return np.column_stack([x + radius_m * np.cos(ang), y + radius_m * np.sin(ang),
                            rng.uniform(0.0, height_m, n)])


def bench_lidar_case(n_points: int = 20000, seed: int = 0) -> NDArray[np.float64]:
    """The ``lidar`` detector's benchmark frame: ``n_points`` points [m].

    :func:`g2nav_safe.bench.mid360_like_cloud` (a corridor: ground, walls at ``y = +-2`` m,
    ceiling) with six people (300 points each) standing in it, replacing as many corridor
    points, so the frame holds exactly ``n_points``.
    """
    from g2nav_safe.bench import mid360_like_cloud

    rng = np.random.default_rng(seed)
    people = [(2.0, 0.5), (3.5, -1.0), (5.0, 1.2), (-2.5, 0.0), (-4.0, -1.3), (7.0, 0.3)]
    crowd = np.vstack([person_points(px, py, rng) for px, py in people])
    base = mid360_like_cloud(max(0, n_points - len(crowd)), rng)
    pts = np.vstack([base, crowd])[:n_points]
    return pts[rng.permutation(len(pts))]
