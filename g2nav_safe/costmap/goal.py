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
``factor x factor`` fine cells (``costmap.goal_coarse_factor``, auto: ~0.4 m cells) with
``scipy.sparse.csgraph.dijkstra``:

* A coarse cell is *passable* if ANY of its fine cells is non-lethal (optimistic: this is
  guidance; the fine lethal mask and plan verification keep the robot safe), *free* if
  none is. The coarse grid is padded with a ring of free cells one cell outside the map:
  space beyond the map is unknown and taken as free (as the straight line to an off-grid
  goal already assumes), so a wall spanning the whole map still leaves a way round it.
* Edges, weight = Euclidean length [m] between cell centres: the 8-neighbourhood between
  passable cells, plus the 8 knight moves between free cells. The knight moves cut the
  graph's metric error in open space from 8.2 % (8-connected: 1.4 m over the 200-cell
  grid) to at most 2.7 % (0.5 m), and the gradient's direction error from 22.5 deg to
  13.3 deg. No edge slips between two blocked cells that touch at a corner: a diagonal
  step needs one of its two side cells open, a knight step both cells its segment crosses.
* Entering a partly lethal cell costs ``1 + PARTIAL_CELL_PENALTY * (lethal fraction)`` times
  the length, so the path keeps a coarse cell's clearance from obstacles where there is
  room and squeezes through narrow gaps only when it must. Without it the field runs
  along the cells that graze an obstacle and its gradient points into the obstacle at
  corners (a gradient walk gets stuck there); with it, and with knight moves kept out of
  partly lethal cells (they would jump the penalty), every reached coarse cell has an
  8-neighbour nearer the goal, so the interpolated field has no local minima.
* Source: a virtual node. Goal on the map: linked to the passable cells whose centre lies
  within one coarse diagonal of the goal (if there is none, e.g. the goal is inside an
  obstacle, to the nearest passable cells), weight = the straight distance to the goal.
  Goal off the map (common: 10-100 m away): linked to every ring cell, weight = the
  straight distance from that cell to the goal; the field is then the straight-line
  distance beyond the map plus the geodesic on it. (Weights are offset by their minimum,
  computed without cancellation, so a goal 1e12 m away keeps full precision.)
* Unreached coarse cells (impassable, or cut off) next to reached ones take the LARGEST
  distance among their reached 8-neighbours, so the interpolated field never slopes down
  into a wall. The fine field is the bilinear interpolation of the coarse field at the
  fine cell centres: continuous, with a continuous gradient inside each coarse square.
* Maximum cost 1 (*unreachable*): fine cells whose interpolation stencil holds a coarse
  cell that is still unreached (enclosed regions, deep inside obstacles), and lethal fine
  cells (no path through non-lethal space starts in one; this also makes the field rise
  at every lethal boundary instead of leading into it).

The edge structure, the bilinear stencil and all scratch buffers are built once per grid
geometry (an instance is therefore not thread-safe); each cycle only masks the edges by
passability and reweights the short ones. Cost at 200 x 200 fine cells (factor 4, 52 x 52
coarse nodes, ~37k edges): about 1 ms, of which Dijkstra is about a third.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.sparse.csgraph import dijkstra

from g2nav_safe.costmap.bounds import GOAL_COST_MAX
from g2nav_safe.costmap.ops import NUMPY_OPS
from g2nav_safe.types import FloatArray

#: Goal coordinates are clipped to +-this [m]; any grid is far smaller, so the layer is unchanged.
GOAL_CLIP_M: float = 1e12

#: Coarse cell size [m] the automatic ``goal_coarse_factor`` aims at.
GOAL_COARSE_TARGET_M: float = 0.4

#: Extra cost of crossing a partly lethal coarse cell, per unit lethal fraction: an edge
#: leaving a cell with lethal fraction ``a`` weighs ``length * (1 + k a)``.
PARTIAL_CELL_PENALTY: float = 2.0

#: Undirected moves of the coarse graph ``(di, dj, all_of, any_of)``: the 8-neighbourhood and
#: the 8 knight moves, 16 directions. The segment between the two cell centres runs through
#: the interior of the cells ``all_of`` (offsets from the move's first cell), which must be
#: open, and through the corner point of the cell pair ``any_of``, one of which must be open,
#: so no move slips between two blocked cells that touch at a corner.
_MOVES: tuple[tuple[int, int, tuple[tuple[int, int], ...], tuple[tuple[int, int], ...]], ...] = (
    (0, 1, (), ()),
    (1, 0, (), ()),
    (1, 1, (), ((0, 1), (1, 0))),
    (1, -1, (), ((0, -1), (1, 0))),
    (1, 2, ((0, 1), (1, 1)), ()),
    (2, 1, ((1, 0), (1, 1)), ()),
    (1, -2, ((0, -1), (1, -1)), ()),
    (2, -1, ((1, 0), (1, -1)), ()),
)
#: the first ``_N_SHORT`` moves are the 8-neighbourhood
_N_SHORT = 4


def _row_counts(rows: NDArray[np.bool_]) -> NDArray[np.int32]:
    """Number of True per row of a C-contiguous 2-D bool array."""
    if hasattr(np, "bitwise_count") and rows.shape[1] % 8 == 0:
        # bool bytes are 0 or 1, so the popcount of 8 of them at a time is their sum
        return np.bitwise_count(rows.view(np.uint64)).sum(axis=1, dtype=np.int32)
    return rows.sum(axis=1, dtype=np.int32)  # numpy < 2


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
    target = max(1, round(GOAL_COARSE_TARGET_M / resolution_m))
    by_footprint = math.floor(footprint_radius_m / resolution_m + 1e-9) + 1
    return max(1, min(target, by_footprint))


def goal_cost(dist_m: Any, norm_m: float, ops: Any = NUMPY_OPS) -> Any:
    """Closed form of the Euclidean ``C_goal``: ``min(1, dist_m / norm_m)``; elementwise.

    Args:
        dist_m: distance to the goal [m], >= 0.
        norm_m: normalising distance ``d_norm`` [m], > 0.
        ops: backend (:mod:`g2nav_safe.costmap.ops`; the proofs pass a symbolic one).
    """
    return ops.minimum(GOAL_COST_MAX, dist_m / norm_m)


def geodesic_cost(relative_m: Any, shift_m: float, norm_m: float, ops: Any = NUMPY_OPS) -> Any:
    """Closed form of the geodesic ``C_goal``: ``clip((relative_m + shift_m) / norm_m, 0, 1)``; elementwise.

    Args:
        relative_m: ``d_geo - d_ref`` [m] (``inf`` = unreachable, which gives 1).
        shift_m: ``d_ref - d_off`` [m].
        norm_m: ``d_norm`` [m], > 0.
        ops: backend.
    """
    return ops.clip((relative_m + shift_m) * (1.0 / norm_m), 0.0, GOAL_COST_MAX)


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
        self.last_offset_m = 0.0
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
        self._frac = np.zeros((my, mx))  # the ring stays 0
        self._free = np.ones((my, mx), dtype=bool)  # passable and not partly lethal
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
        length = np.zeros((my, mx, n_dir))
        # per undirected move: the window (rows i0:i1, cols j0:j1) of its first cell
        self._windows: list[tuple[int, int, int, int]] = []
        self._lengths: list[float] = []
        for k, (di, dj, _, _) in enumerate(_MOVES):
            i0, i1 = 0, my - di
            j0, j1 = max(0, -dj), mx - max(0, dj)
            self._windows.append((i0, i1, j0, j1))
            self._lengths.append(math.hypot(di, dj) * self.coarse_m)
            a = (slice(i0, i1), slice(j0, j1))
            b = (slice(i0 + di, i1 + di), slice(j0 + dj, j1 + dj))
            dst[a + (2 * k,)] = nodes[b]  # forward: first cell -> second
            dst[b + (2 * k + 1,)] = nodes[a]  # backward
            length[a + (2 * k,)] = self._lengths[k]
            length[b + (2 * k + 1,)] = self._lengths[k]
        self._dst = dst.reshape(-1)
        self._wt = length  # per-cycle edge weights [m]: the short moves' slots are rewritten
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
    def _coarse_cells(self, lethal: NDArray[np.bool_] | None) -> tuple[NDArray[np.bool_], FloatArray]:
        """Padded ``(my, mx)`` passability (any non-lethal fine cell; the ring is passable) and
        lethal fraction of every coarse cell (fine cells past the map's edge count as lethal)."""
        f, (ny, nx) = self.factor, self.shape
        p, frac = self._passable, self._frac
        inner, finner = p[1:-1, 1:-1], frac[1:-1, 1:-1]
        if lethal is None or not lethal.any():
            inner[...] = True
            finner[...] = 0.0
            return p, frac
        if lethal.shape != self.shape:
            raise ValueError(f"lethal mask shape {lethal.shape} != grid shape {self.shape}")
        if lethal.shape == self._fine_pad.shape:
            fine = lethal
        else:
            fine = self._fine_pad
            fine[:ny, :nx] = lethal
        # lethal count per coarse cell: sums of f columns, then of f rows (bool bytes are 0/1)
        cols = fine.view(np.uint8).reshape(fine.shape[0], self._ncx, f)
        count_rows = cols[:, :, 0].astype(np.uint16)
        for q in range(1, f):
            count_rows += cols[:, :, q]
        rows = count_rows.reshape(self._ncy, f, self._ncx)
        count = rows[:, 0].copy()
        for q in range(1, f):
            count += rows[:, q]
        np.less(count, f * f, out=inner)
        np.multiply(count, 1.0 / (f * f), out=finner)
        return p, frac

    def _sources(self, p: NDArray[np.bool_], gx: float, gy: float) -> NDArray[np.int32]:
        """Coarse nodes (flat padded indices) the virtual source links to; goal relative to the centre."""
        hx = self.shape[1] * self.resolution_m / 2.0
        hy = self.shape[0] * self.resolution_m / 2.0
        if not (abs(gx) <= hx and abs(gy) <= hy):
            return self._ring_idx
        c = self.coarse_m
        # the goal in padded lattice coordinates; the window holds every cell within one
        # coarse diagonal of it
        ju = math.floor((gx - self._cx[0]) / c)
        iu = math.floor((gy - self._cy[0]) / c)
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

    def _coarse_distance(self, p: NDArray[np.bool_], frac: FloatArray, src: NDArray[np.int32],
                         src_w: FloatArray) -> FloatArray:
        """Dijkstra from the virtual source over the passable cells: ``(my, mx)`` [m], inf = unreached."""
        my, mx = self._my, self._mx
        mask, wt = self._mask, self._wt
        free = np.logical_and(p, frac == 0.0, out=self._free)
        for k, (di, dj, all_of, any_of) in enumerate(_MOVES):
            i0, i1, j0, j1 = self._windows[k]
            a = (slice(i0, i1), slice(j0, j1))
            b = (slice(i0 + di, i1 + di), slice(j0 + dj, j1 + dj))
            short = k < _N_SHORT
            q = p if short else free  # long moves stay in free space, so they jump no penalty
            ok = q[a] & q[b]
            for oi, oj in all_of:
                ok &= q[i0 + oi:i1 + oi, j0 + oj:j1 + oj]
            if any_of:
                (ai, aj), (bi, bj) = any_of
                ok &= q[i0 + ai:i1 + ai, j0 + aj:j1 + aj] | q[i0 + bi:i1 + bi, j0 + bj:j1 + bj]
            # slots outside every window are never written and stay False
            mask[a + (2 * k,)] = ok
            mask[b + (2 * k + 1,)] = ok
            if short:  # entering a partly lethal cell costs more
                length = self._lengths[k]
                wt[a + (2 * k,)] = length + (PARTIAL_CELL_PENALTY * length) * frac[b]
                wt[b + (2 * k + 1,)] = length + (PARTIAL_CELL_PENALTY * length) * frac[a]
        n_nodes = my * mx
        flat = mask.reshape(-1)
        counts = _row_counts(mask.reshape(n_nodes, -1))
        indptr = self._indptr
        np.cumsum(counts, out=indptr[1:n_nodes + 1])
        indptr[n_nodes + 1] = indptr[n_nodes] + src.size
        data = np.concatenate([wt.reshape(-1)[flat], src_w])
        indices = np.concatenate([self._dst[flat], src])
        graph = sp.csr_matrix((data, indices, indptr), shape=(n_nodes + 1, n_nodes + 1))
        return dijkstra(graph, directed=True, indices=n_nodes)[:n_nodes].reshape(my, mx)

    @staticmethod
    def _fill(d: FloatArray) -> FloatArray:
        """Unreached cells (impassable or cut off) next to reached ones take the largest distance
        among their reached 8-neighbours, so the interpolated field never slopes down into a
        wall; cells with no reached neighbour stay inf."""
        bad = ~np.isfinite(d)
        if not bad.any():
            return d
        z = np.where(bad, -np.inf, d)
        top = np.full_like(d, -np.inf)
        my, mx = d.shape
        for oi in (-1, 0, 1):
            for oj in (-1, 0, 1):
                if oi == 0 and oj == 0:
                    continue
                to = (slice(max(0, -oi), my - max(0, oi)), slice(max(0, -oj), mx - max(0, oj)))
                frm = (slice(max(0, oi), my - max(0, -oi)), slice(max(0, oj), mx - max(0, -oj)))
                np.maximum(top[to], z[frm], out=top[to])
        top[top == -np.inf] = np.inf
        return np.where(bad, top, d)

    def _interpolate(self, z: FloatArray) -> FloatArray:
        """Bilinear interpolation of a padded coarse array at the fine centres (separable,
        strided slices): ``(ncy * f, ncx * f)``. A zero weight is skipped, so an inf only
        reaches the fine cells that really weigh it."""
        f = self.factor
        ncy, ncx = self._ncy, self._ncx
        rows = np.empty((ncy * f, self._mx))
        out = np.empty((ncy * f, ncx * f))
        for q, (lo, t) in enumerate(self._stencil):
            if t == 0.0:
                rows[q::f] = z[lo:lo + ncy]
            else:
                np.multiply(z[lo:lo + ncy], 1.0 - t, out=rows[q::f])
                rows[q::f] += t * z[lo + 1:lo + 1 + ncy]
        for q, (lo, t) in enumerate(self._stencil):
            if t == 0.0:
                out[:, q::f] = rows[:, lo:lo + ncx]
            else:
                np.multiply(rows[:, lo:lo + ncx], 1.0 - t, out=out[:, q::f])
                out[:, q::f] += t * rows[:, lo + 1:lo + 1 + ncx]
        ny, nx = self.shape
        return out[:ny, :nx] if out.shape != (ny, nx) else out

    def _relative(self, lethal: NDArray[np.bool_] | None, goal_xy: FloatArray) -> tuple[FloatArray, float, float]:
        """Fine ``d_geo - d_ref`` [m] (inf = unreachable), ``d_ref`` [m] and ``d_ref - d_off`` [m]."""
        g = clip_goal(goal_xy)
        gx, gy = float(g[0]) - self.centre_xy[0], float(g[1]) - self.centre_xy[1]
        g_norm = math.hypot(gx, gy)
        p, frac = self._coarse_cells(lethal)
        src = self._sources(p, gx, gy)
        sy, sx = np.divmod(src, self._mx)
        excess = _excess_over_norm(self._cx[sx], self._cy[sy], gx, gy, g_norm)  # |c - g| - |g|
        e_min = float(excess.min())
        coarse = self._coarse_distance(p, frac, src, excess - e_min)
        fine = self._interpolate(self._fill(coarse))
        if lethal is not None:
            fine[lethal] = np.inf  # no path through non-lethal space starts in a lethal cell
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
        fine, d_ref, shift = self._relative(lethal, goal_xy)
        #: ``d_off`` [m] of the last :meth:`cost`: ``d_geo = C_goal * d_norm + d_off`` where ``C_goal < 1``
        self.last_offset_m = d_ref - shift
        return geodesic_cost(fine, shift, self.norm_m)  # inf -> GOAL_COST_MAX


class GoalReachability:
    """Whether the STATIC structure around the robot makes the goal unreachable (one costmap's verdict).

    :meth:`verdict` looks at the lethal mask of the obstacle points that no tracked object
    explains (people are not walls: a person standing on the goal or in a door is not
    structure) and at the traversable mask. It answers only for a goal on the grid (the
    costmap is local: of a goal beyond it nothing can be said), and then says why the goal
    cannot be reached, in this order:

    * the goal's cell is lethal (the goal lies in or next to an obstacle);
    * the traversable mask marks the goal's cell as ground the robot may not use;
    * the navigation function (:class:`NavigationFunction` on that lethal mask) reaches no
      cell within the footprint of the robot: the robot is walled off from the goal (a
      closed room, either side of its wall).

    A single verdict is not a decision: the planning stage requires it to persist
    (``planner.unreachable_after_s``).

    Args:
        shape, origin_xy, resolution_m, factor: the costmap's grid and the coarse factor.
        footprint_radius_m: lethal radius around an obstacle point [m].
    """

    def __init__(self, shape: tuple[int, int], origin_xy: tuple[float, float], resolution_m: float,
                 factor: int, footprint_radius_m: float, after_s: float = 2.0) -> None:
        self.after_s = float(after_s)
        self.reset()
        self._nav = NavigationFunction(shape, origin_xy, resolution_m, factor)
        self.shape = (int(shape[0]), int(shape[1]))
        self.origin_xy = (float(origin_xy[0]), float(origin_xy[1]))
        self.resolution_m = float(resolution_m)
        self.footprint_radius_m = float(footprint_radius_m)
        ny, nx = self.shape
        xs = self.origin_xy[0] + (np.arange(nx) + 0.5) * self.resolution_m
        ys = self.origin_xy[1] + (np.arange(ny) + 0.5) * self.resolution_m
        # cells whose centre lies within the footprint of the robot (the grid centre)
        self._robot_cells = (ys * ys)[:, None] + (xs * xs)[None, :] <= footprint_radius_m ** 2 + 1e-12

    def reset(self) -> None:
        """Forget the persistence (a new run, or a new goal)."""
        self._since_s: float | None = None
        self._goal_key: FloatArray | None = None
        self.declared: str | None = None

    def observe(self, time_s: float, goal_key: FloatArray, verdict: str | None) -> str | None:
        """Persistence: the verdict once it has held for ``after_s`` without a break, else ``None``.

        ``goal_key`` is the goal in a fixed frame (odom); a goal moved by more than 0.5 m
        starts again. A ``None`` verdict (reachable, or not known) ends the run of verdicts and
        withdraws a declaration. ``after_s = 0`` never declares.
        """
        key = np.asarray(goal_key, dtype=np.float64)
        if self._goal_key is None or float(np.hypot(*(key - self._goal_key))) > 0.5:
            self.reset()
            self._goal_key = key.copy()
        if verdict is None or self.after_s <= 0.0:
            self._since_s = None
            self.declared = None
            return None
        if self._since_s is None:
            self._since_s = float(time_s)
        if float(time_s) - self._since_s >= self.after_s - 1e-9:
            self.declared = f"{verdict} for {float(time_s) - self._since_s:.1f} s"
        return self.declared

    def _cell(self, xy: FloatArray) -> tuple[int, int] | None:
        j = math.floor((float(xy[0]) - self.origin_xy[0]) / self.resolution_m)
        i = math.floor((float(xy[1]) - self.origin_xy[1]) / self.resolution_m)
        return (i, j) if 0 <= i < self.shape[0] and 0 <= j < self.shape[1] else None

    def verdict(self, static_lethal: NDArray[np.bool_], goal_xy: FloatArray,
                traversable: Any = None, goal_cost: Any = None) -> str | None:
        """Why the goal is unreachable in this costmap, or ``None`` (reachable, or not known).

        Args:
            static_lethal: ``(ny, nx)`` lethal mask of the static structure (the grid's geometry).
            goal_xy: ``(2,)`` finite goal [m], robot frame.
            traversable: a :class:`~g2nav_safe.types.TraversableMask` (robot frame) or ``None``.
            goal_cost: optionally the costmap's geodesic ``C_goal`` for this goal, computed on a
                lethal mask that holds ``static_lethal`` (the costmap's own, people included): a
                value below 1 at a free robot cell proves a path, so the navigation function is
                not run again (the usual case costs nothing).
        """
        goal = np.asarray(goal_xy, dtype=np.float64)
        cell = self._cell(goal)
        if cell is None:
            return None
        if static_lethal[cell]:
            return "the goal's cell is lethal (inside or next to an obstacle)"
        if traversable is not None and not _traversable_at(traversable, goal):
            return "the goal lies on ground the robot may not use (traversable mask)"
        free = self._robot_cells & ~static_lethal
        if not free.any():
            return None  # structure inside the footprint: the guards' case, not a verdict on the goal
        if goal_cost is not None and bool((np.asarray(goal_cost)[free] < GOAL_COST_MAX - 1e-9).any()):
            return None  # reachable around a superset of this structure: no Dijkstra needed
        dist = self._nav.distance_m(static_lethal, goal)
        if not np.isfinite(dist[free]).any():
            return "no path: the static structure walls the robot off from the goal"
        return None


def _traversable_at(mask: Any, xy: FloatArray) -> bool:
    """The mask's value at the cell holding ``xy``; True off the mask (unknown ground is not refused)."""
    res = float(mask.resolution_m)
    j = math.floor((float(xy[0]) - float(mask.origin_xy[0])) / res)
    i = math.floor((float(xy[1]) - float(mask.origin_xy[1])) / res)
    m = np.asarray(mask.mask)
    if not (0 <= i < m.shape[0] and 0 <= j < m.shape[1]):
        return True
    return bool(m[i, j])
