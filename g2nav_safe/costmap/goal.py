"""Goal term ``C_goal`` of the costmap (paper eq. 2): a term penalising distance to the goal.

Two metrics (``costmap.goal_metric``):

**geodesic** (default): a navigation function. ``d_geo(x)`` is the length of the shortest
path from ``x`` to the goal that avoids lethal cells (:class:`NavigationFunction`), and

.. math::

    C_{goal}(x) = \\min\\left(1, \\max\\left(0, \\frac{d_{geo}(x) - d_{off}}{d_{norm}}\\right)\\right),
    \\qquad d_{norm} = 2L, \\quad d_{off} = \\max(0, \\lVert g - o \\rVert - L)

with ``L`` the grid's half-diagonal [m] and ``o`` the grid centre (the robot). Why this
normalisation:

* ``d_geo(x) >= ||x - g|| >= ||g - o|| - L`` on the grid, so ``d_geo - d_off >= 0``; in free
  space ``d_geo - d_off <= ||x - o|| + L <= 2L``: the clip at 1 is not reached on a free
  grid (up to the graph's metric error, below), so the gradient towards the goal is
  non-zero everywhere that is reachable. Only detours longer than the slack and
  unreachable cells saturate at 1.
* The slope is ``1 / d_norm`` per metre of path, a constant of the grid: the relative weight
  of the goal term against the obstacle and social terms does not change with the goal's
  distance or from cycle to cycle (a goal 100 m away pulls exactly as hard as one 6 m
  away; ``min(1, d / d_norm)`` with ``d_norm`` growing with the goal distance would fade
  it out). ``d_off`` only shifts the whole field by a constant, which moves smoothly as
  the robot drives (at most ``v dt / d_norm`` per cycle) and changes no gradient.
* For a goal within ``L`` of the robot (every goal on the grid is) ``d_off = 0`` and this
  is ``min(1, d_geo / d_norm)``: zero at the goal.

**euclidean**: the straight-line bowl, unchanged from earlier versions,

.. math::

    C_{goal}(x) = \\min\\left(1, \\frac{\\lVert x - g \\rVert}{d_{norm}}\\right),
    \\qquad d_{norm} = L = \\text{side} \\sqrt{2} / 2

(:func:`goal_layer`); it saturates at 1 on the whole grid when the goal is farther than
``2L``. Local optimisers get stuck in front of a wall across its straight line.

Both lie in ``[0, GOAL_COST_MAX] = [0, 1]``.

**The navigation function** (:class:`NavigationFunction`) is computed on a coarse grid of
``factor x factor`` fine cells (``costmap.goal_coarse_factor``; ~0.4 m cells) with
``scipy.sparse.csgraph.dijkstra``:

* A coarse cell is *passable* if ANY of its fine cells is non-lethal (optimistic: this is
  guidance; the fine lethal mask and plan verification keep the robot safe). The coarse
  grid is padded with a ring of passable cells one cell outside the map: space beyond the
  map is unknown and taken as free (as the straight line to an off-grid goal already
  assumes), so a wall spanning the whole map still leaves a way round it.
* Edges: 16-connected (the 8 neighbours plus the 8 knight moves), weight = the Euclidean
  length [m] between cell centres. The knight moves cut the graph's metric error from
  8.2 % (8-connected) to at most 2.7 %, i.e. at most about one coarse cell over the
  16 m default grid, and the gradient direction error in free space from 22.5 deg to
  13.3 deg. No edge passes between two impassable cells that touch at a corner: a
  diagonal step needs one of its two side cells passable, a knight step both cells its
  segment crosses.
* Source: a virtual node. Goal on the map: linked to the passable cells whose centre lies
  within one coarse diagonal of the goal (if there is none, e.g. the goal is inside an
  obstacle, to the nearest passable cells), weight = the straight distance to the goal.
  Goal off the map (common: 10-100 m away): linked to every ring cell, weight = the
  straight distance from that cell to the goal; the field is then the straight-line
  distance beyond the map plus the geodesic on it.
* Impassable cells next to reachable ones get one more step of distance (the minimum over
  their reachable 8-neighbours of distance plus step), so the field extends smoothly up
  to walls. Cells still without a distance (deep inside obstacles, enclosed regions) are
  *unreachable*.
* The fine field is the bilinear interpolation of the coarse distances at the fine cell
  centres (continuous, so is its gradient almost everywhere); a fine cell whose
  interpolation stencil holds an unreachable coarse cell gets the maximum cost 1.

The edge structure is built once per grid geometry; each cycle only masks it by
passability. Cost at 200 x 200 fine cells (factor 4): about 1 ms.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.sparse.csgraph import dijkstra

from g2nav_safe.costmap.bounds import GOAL_COST_MAX
from g2nav_safe.types import FloatArray

#: Goal coordinates are clipped to +-this [m]; any grid is far smaller, so the layer is unchanged.
GOAL_CLIP_M: float = 1e12

#: Coarse cell size [m] the automatic ``goal_coarse_factor`` aims at.
GOAL_COARSE_TARGET_M: float = 0.4

GOAL_METRICS: tuple[str, ...] = ("geodesic", "euclidean")

#: Undirected moves of the coarse graph ``(di, dj, all_of, any_of)``: 8 neighbours, 8 knight
#: moves and the 8 ``(1, 3)`` moves, 24 directions. The segment between the two cell centres
#: runs through the interior of the cells ``all_of`` (offsets from the move's first cell),
#: which must be passable, and through the corner point shared by the cell pair ``any_of``
#: (and the two cells it comes from and goes to), one of which must be passable, so no move
#: slips between two impassable cells that touch at a corner.
_MOVES: tuple[tuple[int, int, tuple[tuple[int, int], ...], tuple[tuple[int, int], ...]], ...] = (
    (0, 1, (), ()),
    (1, 0, (), ()),
    (1, 1, (), ((0, 1), (1, 0))),
    (1, -1, (), ((0, -1), (1, 0))),
    (1, 2, ((0, 1), (1, 1)), ()),
    (2, 1, ((1, 0), (1, 1)), ()),
    (1, -2, ((0, -1), (1, -1)), ()),
    (2, -1, ((1, 0), (1, -1)), ()),
    (1, 3, ((0, 1), (1, 2)), ((0, 2), (1, 1))),
    (3, 1, ((1, 0), (2, 1)), ((2, 0), (1, 1))),
    (1, -3, ((0, -1), (1, -2)), ((0, -2), (1, -1))),
    (3, -1, ((1, 0), (2, -1)), ((2, 0), (1, -1))),
)
_NEIGHBOURS_8: tuple[tuple[int, int], ...] = ((0, 1), (0, -1), (1, 0), (-1, 0), (1, 1), (1, -1), (-1, 1),
                                              (-1, -1))


def goal_norm_m(side_m: float) -> float:
    """Euclidean ``d_norm`` [m]: half the diagonal of a square grid of side ``side_m`` [m]."""
    return side_m * math.sqrt(2.0) / 2.0


def geodesic_norm_m(side_m: float) -> float:
    """Geodesic ``d_norm`` [m]: the whole diagonal of a square grid of side ``side_m`` [m]."""
    return side_m * math.sqrt(2.0)


def auto_coarse_factor(resolution_m: float, footprint_radius_m: float) -> int:
    """The coarse factor used when ``costmap.goal_coarse_factor`` is 0.

    ``round(GOAL_COARSE_TARGET_M / resolution_m)``, but at most ``floor(r) + 1`` with ``r``
    the footprint radius in cells: a wall's lethal band is ``2 floor(r) + 1`` fine cells
    thick, which then always holds a whole coarse cell, so the (optimistic) coarse graph
    cannot step through a wall. At least 1. (0.1 m, 0.35 m footprint: 4.)
    """
    target = max(1, int(round(GOAL_COARSE_TARGET_M / resolution_m)))
    by_footprint = int(math.floor(footprint_radius_m / resolution_m + 1e-9)) + 1
    return max(1, min(target, by_footprint))


def goal_cost(dist_m: Any, norm_m: float) -> Any:
    """Closed form of the Euclidean ``C_goal``: ``min(1, dist_m / norm_m)``; elementwise.

    Args:
        dist_m: distance to the goal [m], >= 0.
        norm_m: normalising distance ``d_norm`` [m], > 0.
    """
    return np.minimum(GOAL_COST_MAX, dist_m / norm_m)


def clip_goal(goal_xy: FloatArray) -> FloatArray:
    """The goal scaled towards the origin so no coordinate exceeds ``GOAL_CLIP_M`` (direction kept)."""
    g = np.asarray(goal_xy, dtype=np.float64)
    m = float(np.max(np.abs(g)))
    return g * (GOAL_CLIP_M / m) if m > GOAL_CLIP_M else g


def goal_layer(xs: FloatArray, ys: FloatArray, goal_xy: FloatArray, norm_m: float) -> FloatArray:
    """Euclidean ``C_goal`` on the grid whose cell centres are ``xs`` (columns) and ``ys`` (rows).

    Args:
        xs: ``(nx,)`` x of the column centres [m], robot frame.
        ys: ``(ny,)`` y of the row centres [m], robot frame.
        goal_xy: ``(2,)`` finite goal [m], robot frame; may lie off the grid.
        norm_m: normalising distance [m].

    Returns:
        ``(ny, nx)`` float64 array in [0, 1].
    """
    # a goal farther than GOAL_CLIP_M saturates every cell either way; clipping keeps
    # the squares finite
    gx, gy = np.clip(goal_xy, -GOAL_CLIP_M, GOAL_CLIP_M)
    dx = xs - gx
    dy = ys - gy
    dist = np.sqrt((dy * dy)[:, None] + (dx * dx)[None, :])
    return goal_cost(dist, norm_m)


def _excess_over_norm(px: FloatArray, py: FloatArray, gx: float, gy: float, g_norm: float) -> FloatArray:
    """``|p - g| - |g|`` without cancellation, for points ``p`` near the origin and any goal ``g``."""
    dist = np.hypot(px - gx, py - gy)
    num = px * px + py * py - 2.0 * (px * gx + py * gy)
    den = dist + g_norm
    return np.divide(num, den, out=np.zeros_like(dist), where=den > 0.0)


class NavigationFunction:
    """Geodesic goal term on a fixed grid geometry; see the module docstring.

    Builds the coarse graph's edge structure and the upsampling weights once;
    :meth:`cost` and :meth:`distance_m` then mask the edges by passability and run one
    Dijkstra per call.

    Args:
        shape: ``(ny, nx)`` fine cells.
        origin_xy: lower-left corner of fine cell ``[0, 0]`` [m].
        resolution_m: fine cell size [m].
        factor: fine cells per coarse cell along each axis, >= 1.

    Attributes:
        norm_m: ``d_norm`` [m], the grid's diagonal.
        half_diagonal_m: ``L`` [m].
        coarse_m: coarse cell size [m].
    """

    def __init__(self, shape: tuple[int, int], origin_xy: tuple[float, float], resolution_m: float,
                 factor: int) -> None:
        ny, nx = int(shape[0]), int(shape[1])
        f = int(factor)
        if ny < 1 or nx < 1 or f < 1 or not resolution_m > 0.0:
            raise ValueError(f"NavigationFunction needs a non-empty grid, resolution > 0 and factor >= 1, "
                             f"got {shape}, {resolution_m}, {factor}")
        res = float(resolution_m)
        self.shape = (ny, nx)
        self.factor = f
        self.resolution_m = res
        self.coarse_m = f * res
        self.centre_xy = (origin_xy[0] + nx * res / 2.0, origin_xy[1] + ny * res / 2.0)
        self.half_diagonal_m = math.hypot(nx * res, ny * res) / 2.0
        self.norm_m = 2.0 * self.half_diagonal_m
        self._ncy, self._ncx = -(-ny // f), -(-nx // f)
        my, mx = self._ncy + 2, self._ncx + 2  # with the ring of outside cells
        self._my, self._mx = my, mx
        # coarse centres relative to the grid centre [m]; padded index 1 = coarse cell 0
        self._cx = origin_xy[0] + (f * (np.arange(mx) - 1) + f / 2.0) * res - self.centre_xy[0]
        self._cy = origin_xy[1] + (f * (np.arange(my) - 1) + f / 2.0) * res - self.centre_xy[1]
        ring = np.ones((my, mx), dtype=bool)
        ring[1:-1, 1:-1] = False
        self._ring_idx = np.flatnonzero(ring).astype(np.int32)
        self._passable = np.ones((my, mx), dtype=bool)  # the ring stays True
        self._fine_pad = np.ones((self._ncy * f, self._ncx * f), dtype=bool)  # padding is lethal
        self._build_edges()
        self._build_upsampling()

    # ------------------------------------------------------------------ init
    def _build_edges(self) -> None:
        """Directed edges in source-major (CSR) order: slot ``(i, j, k)`` = move ``k`` from cell ``(i, j)``."""
        my, mx = self._my, self._mx
        nodes = np.arange(my * mx, dtype=np.int32).reshape(my, mx)
        n_dir = 2 * len(_MOVES)
        dst = np.zeros((my, mx, n_dir), dtype=np.int32)
        wt = np.zeros((my, mx, n_dir))
        # per undirected move: the window (rows i0:i1, cols j0:j1) of its first cell
        self._windows: list[tuple[int, int, int, int]] = []
        for k, (di, dj, _, _) in enumerate(_MOVES):
            i0, i1 = 0, my - di
            j0, j1 = max(0, -dj), mx - max(0, dj)
            self._windows.append((i0, i1, j0, j1))
            a = (slice(i0, i1), slice(j0, j1))
            b = (slice(i0 + di, i1 + di), slice(j0 + dj, j1 + dj))
            length = math.hypot(di, dj) * self.coarse_m
            dst[a + (2 * k,)] = nodes[b]  # forward: first cell -> second
            dst[b + (2 * k + 1,)] = nodes[a]  # backward
            wt[a + (2 * k,)] = length
            wt[b + (2 * k + 1,)] = length
        self._dst = dst.reshape(-1)
        self._wt = wt.reshape(-1)
        self._mask = np.zeros((my, mx, n_dir), dtype=bool)
        self._indptr = np.zeros(my * mx + 2, dtype=np.int32)

    def _build_upsampling(self) -> None:
        """Bilinear stencil of fine row / column ``f * I + q`` (``I`` a coarse index, ``q`` in
        ``[0, f)``): padded coarse cells ``I + lo_q`` and ``I + lo_q + 1`` with weights
        ``1 - t_q`` and ``t_q``, the same for every ``I``."""
        f = self.factor
        delta = (np.arange(f) + 0.5 - f / 2.0) / f  # offset from the coarse centre, in (-1/2, 1/2)
        lo = np.where(delta < 0.0, 0, 1)
        self._stencil = [(int(lo[q]), float(delta[q] + 1.0 - lo[q])) for q in range(f)]

    # ------------------------------------------------------------- per cycle
    def _coarse_passable(self, lethal: NDArray[np.bool_] | None) -> NDArray[np.bool_]:
        """Padded ``(my, mx)`` passability: a coarse cell with any non-lethal fine cell; ring True."""
        f, (ny, nx) = self.factor, self.shape
        p = self._passable
        inner = p[1:-1, 1:-1]
        if lethal is None or not lethal.any():
            inner[...] = True
            return p
        if lethal.shape != self.shape:
            raise ValueError(f"lethal mask shape {lethal.shape} != grid shape {self.shape}")
        if f == 1:
            np.logical_not(lethal, out=inner)
            return p
        if lethal.shape == self._fine_pad.shape:
            fine = lethal
        else:
            fine = self._fine_pad
            fine[:ny, :nx] = lethal
        cols = fine.reshape(fine.shape[0], self._ncx, f)
        blocked_rows = cols[:, :, 0].copy()
        for q in range(1, f):
            blocked_rows &= cols[:, :, q]
        rows = blocked_rows.reshape(self._ncy, f, self._ncx)
        blocked = rows[:, 0].copy()
        for q in range(1, f):
            blocked &= rows[:, q]
        np.logical_not(blocked, out=inner)
        return p

    def _sources(self, p: NDArray[np.bool_], gx: float, gy: float) -> NDArray[np.int32]:
        """Coarse nodes (flat padded indices) the virtual source links to; goal relative to the centre."""
        hx = self.shape[1] * self.resolution_m / 2.0
        hy = self.shape[0] * self.resolution_m / 2.0
        if not (abs(gx) <= hx and abs(gy) <= hy):
            return self._ring_idx
        c = self.coarse_m
        # the goal in padded lattice coordinates; the window holds every cell within one
        # coarse diagonal of it
        ju = int(math.floor((gx - self._cx[0]) / c))
        iu = int(math.floor((gy - self._cy[0]) / c))
        j0, j1 = max(0, ju - 1), min(self._mx, ju + 3)
        i0, i1 = max(0, iu - 1), min(self._my, iu + 3)
        dx = self._cx[j0:j1] - gx
        dy = self._cy[i0:i1] - gy
        near = ((dy * dy)[:, None] + (dx * dx)[None, :] <= 2.0 * c * c * (1.0 + 1e-9)) & p[i0:i1, j0:j1]
        ii, jj = np.nonzero(near)
        if ii.size:
            return ((ii + i0) * self._mx + (jj + j0)).astype(np.int32)
        # the goal sits in an obstacle: the nearest passable cells (the ring always is)
        d2 = (self._cy[:, None] - gy) ** 2 + (self._cx[None, :] - gx) ** 2
        d2 = np.where(p, d2, np.inf)
        return np.flatnonzero(d2 <= d2.min() * (1.0 + 1e-9)).astype(np.int32)

    def _coarse_distance(self, p: NDArray[np.bool_], src: NDArray[np.int32], src_w: FloatArray) -> FloatArray:
        """Dijkstra from the virtual source over the passable cells: ``(my, mx)`` [m], inf = unreached."""
        my, mx = self._my, self._mx
        mask = self._mask
        for k, (di, dj, all_of, any_of) in enumerate(_MOVES):
            i0, i1, j0, j1 = self._windows[k]
            ok = p[i0:i1, j0:j1] & p[i0 + di:i1 + di, j0 + dj:j1 + dj]
            for oi, oj in all_of:
                ok &= p[i0 + oi:i1 + oi, j0 + oj:j1 + oj]
            if any_of:
                (ai, aj), (bi, bj) = any_of
                ok &= p[i0 + ai:i1 + ai, j0 + aj:j1 + aj] | p[i0 + bi:i1 + bi, j0 + bj:j1 + bj]
            # slots outside every window are never written and stay False
            mask[i0:i1, j0:j1, 2 * k] = ok
            mask[i0 + di:i1 + di, j0 + dj:j1 + dj, 2 * k + 1] = ok
        n_nodes = my * mx
        flat = mask.reshape(-1)
        # out-degree per node: the mask's bytes are 0/1, so a popcount of 8 at a time sums them
        counts = np.bitwise_count(mask.reshape(n_nodes, -1).view(np.uint64)).sum(axis=1, dtype=np.int32)
        indptr = self._indptr
        np.cumsum(counts, out=indptr[1:n_nodes + 1])
        indptr[n_nodes + 1] = indptr[n_nodes] + src.size
        data = np.concatenate([self._wt[flat], src_w])
        indices = np.concatenate([self._dst[flat], src])
        graph = sp.csr_matrix((data, indices, indptr), shape=(n_nodes + 1, n_nodes + 1))
        dist = dijkstra(graph, directed=True, indices=n_nodes)
        return dist[:n_nodes].reshape(my, mx)

    def _extend(self, d: FloatArray, p: NDArray[np.bool_]) -> FloatArray:
        """Impassable cells take one more step of distance from their reachable 8-neighbours."""
        ext = np.full_like(d, np.inf)
        my, mx = d.shape
        c = self.coarse_m
        for oi, oj in _NEIGHBOURS_8:
            step = c * math.hypot(oi, oj)
            to = (slice(max(0, -oi), my - max(0, oi)), slice(max(0, -oj), mx - max(0, oj)))
            frm = (slice(max(0, oi), my - max(0, -oi)), slice(max(0, oj), mx - max(0, -oj)))
            np.minimum(ext[to], d[frm] + step, out=ext[to])
        return np.where(p, d, ext)

    def _upsample(self, d: FloatArray) -> FloatArray:
        """Bilinear interpolation of the padded coarse field at the fine centres, separable,
        by strided slices; inf where a stencil cell with non-zero weight is unreachable."""
        f, (ny, nx) = self.factor, self.shape
        ncy, ncx = self._ncy, self._ncx
        bad = ~np.isfinite(d)
        any_bad = bool(bad.any())
        z = np.where(bad, 0.0, d) if any_bad else d
        rows = np.empty((ncy * f, self._mx))
        out = np.empty((ncy * f, ncx * f))
        for q, (lo, t) in enumerate(self._stencil):
            np.multiply(z[lo:lo + ncy], 1.0 - t, out=rows[q::f])
            rows[q::f] += t * z[lo + 1:lo + 1 + ncy]
        for q, (lo, t) in enumerate(self._stencil):
            np.multiply(rows[:, lo:lo + ncx], 1.0 - t, out=out[:, q::f])
            out[:, q::f] += t * rows[:, lo + 1:lo + 1 + ncx]
        if any_bad:
            brows = np.empty((ncy * f, self._mx), dtype=bool)
            bout = np.empty((ncy * f, ncx * f), dtype=bool)
            for q, (lo, t) in enumerate(self._stencil):
                brows[q::f] = bad[lo:lo + ncy] | (bad[lo + 1:lo + 1 + ncy] & (t > 0.0))
            for q, (lo, t) in enumerate(self._stencil):
                bout[:, q::f] = brows[:, lo:lo + ncx] | (brows[:, lo + 1:lo + 1 + ncx] & (t > 0.0))
            out[bout] = np.inf
        return out[:ny, :nx] if out.shape != (ny, nx) else out

    def _relative(self, lethal: NDArray[np.bool_] | None, goal_xy: FloatArray) -> tuple[FloatArray, float, float]:
        """Fine ``d_geo - d_ref`` [m] (inf = unreachable), ``d_ref`` [m] and ``d_ref - d_off`` [m]."""
        g = clip_goal(goal_xy)
        gx, gy = float(g[0]) - self.centre_xy[0], float(g[1]) - self.centre_xy[1]
        g_norm = math.hypot(gx, gy)
        p = self._coarse_passable(lethal)
        src = self._sources(p, gx, gy)
        sy, sx = np.divmod(src, self._mx)
        excess = _excess_over_norm(self._cx[sx], self._cy[sy], gx, gy, g_norm)  # |c - g| - |g|
        e_min = float(excess.min())
        coarse = self._coarse_distance(p, src, excess - e_min)
        fine = self._upsample(self._extend(coarse, p))
        return fine, g_norm + e_min, e_min + min(g_norm, self.half_diagonal_m)

    def distance_m(self, lethal: NDArray[np.bool_] | None, goal_xy: FloatArray) -> FloatArray:
        """Geodesic distance [m] from every fine cell centre to the goal; inf = unreachable.

        Args:
            lethal: ``(ny, nx)`` bool lethal mask, or ``None`` (all free).
            goal_xy: ``(2,)`` finite goal [m], same frame as the grid; may lie off the grid.
        """
        fine, d_ref, _ = self._relative(lethal, goal_xy)
        return fine + d_ref

    def cost(self, lethal: NDArray[np.bool_] | None, goal_xy: FloatArray) -> FloatArray:
        """``C_goal = min(1, max(0, d_geo - d_off) / d_norm)``: ``(ny, nx)`` in [0, 1]; 1 = unreachable.

        Args:
            lethal: ``(ny, nx)`` bool lethal mask, or ``None`` (all free).
            goal_xy: ``(2,)`` finite goal [m], same frame as the grid; may lie off the grid.
        """
        fine, _, shift = self._relative(lethal, goal_xy)
        fine += shift
        fine *= 1.0 / self.norm_m
        np.clip(fine, 0.0, GOAL_COST_MAX, out=fine)  # inf -> GOAL_COST_MAX
        return fine
