"""The cycle's obstacle points: one preprocessing of the LiDAR cloud shared by its users.

The reflex guard, the CBF stage and the costmap all look at the same points: the finite
rows of ``points_xyz`` inside the costmap's height band (``costmap.min_height_m <= z <=
costmap.max_height_m``; a cloud of x, y only has no band), without the robot's own body
(``|p| <= reflex_zone.self_filter_radius_m``). :class:`ObstaclePoints` computes that once
and holds:

* ``xy``: ``(M, 2)`` float64, C-contiguous: x, y of the band points outside the self filter;
* ``r2``: ``(M,)`` their squared distance from the robot, ``x*x + y*y`` [m^2];
* ``rows``: ``(M,)`` their row indices in the original ``points_xyz``;
* ``body_xy``: ``(B,)`` band points inside the self filter (only the costmap uses them:
  it has no self filter);
* the counts ``n_points``, ``n_nonfinite``, ``n_outside_band``, ``n_self``;
* the registered flags (:attr:`registered`, from ``registered_mask``) and the test against
  tracked objects (:meth:`registered_at`);
* grid cells of the points, computed on first use for a given grid and kept
  (:meth:`cells`, :meth:`grid_cells`);
* remembered rows (:meth:`with_remembered`): the obstacle memory's points
  (:mod:`g2nav_safe.memory`) that this cloud does not hold, appended after the cloud's
  rows: the last :attr:`n_remembered` rows of ``xy``, with ``rows == -1`` (no row of the
  cloud), never registered by the mask (only an object's reach can explain them). The
  costmap, the reflex zone and the CBF see them like the cloud's own points;
  :attr:`remembered` tells them apart.

Every user derives the same object itself when it is not given one, so a result never
depends on whether the points were shared (the tests compare both ways).

Once per cycle
==============

The pipeline builds it once, right after it has the cycle's cloud, and hands it on::

    from g2nav_safe.obstacle_points import ObstaclePoints

    obstacles = ObstaclePoints.from_settings(points_xyz, registered_mask,
                                             settings.costmap, settings.reflex_zone)
    costmap = builder.build(goal, points_xyz, objects, ..., obstacles=obstacles)
    ginp = GuardInput(..., points_xyz=points_xyz, registered_mask=registered_mask,
                      obstacles=obstacles)

:meth:`from_settings` never raises for data: it returns ``None`` for a missing or
malformed cloud (then each user derives what it needs and reports the problem in its own
way: the guards STOP, the costmap raises :class:`~g2nav_safe.errors.InputError`). A user
that is handed an :class:`ObstaclePoints` built from another array, another mask or other
settings (:meth:`matches`) ignores it and derives its own. Non-finite rows are dropped here
and counted; whether they are acceptable is still each guard's decision (its input check
runs on ``points_xyz`` as before).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from g2nav_safe.errors import InputError

__all__ = ["ObstaclePoints"]

_EMPTY_XY = np.zeros((0, 2))
_EMPTY_XY.setflags(write=False)


class ObstaclePoints:
    """The obstacle points of one cloud (see the module docstring); build with :meth:`build`.

    Attributes:
        xy: ``(M, 2)`` float64 C-contiguous x, y [m] (robot frame) of the finite points in the
            height band and outside the self filter.
        r2: ``(M,)`` ``x*x + y*y`` of ``xy`` [m^2].
        rows: ``(M,)`` index of each point in the original cloud.
        body_xy: ``(B, 2)`` the finite band points within the self-filter radius.
        n_points: rows of the original cloud.
        n_nonfinite: rows dropped for a non-finite coordinate.
        n_outside_band: finite rows outside the height band.
        n_self: finite band rows within the self-filter radius (``B``).
        n_remembered: rows of ``xy`` that come from the obstacle memory (the last ones;
            ``rows`` is -1 there).
        min_height_m, max_height_m, self_filter_radius_m: the settings it was built with.
        source, registered_mask: the arrays it was built from (compared by identity in :meth:`matches`).

    The arrays are read-only; treat the object as immutable.
    """

    __slots__ = ("_cells", "_registered", "body_xy", "max_height_m", "min_height_m", "n_nonfinite",
                 "n_outside_band", "n_points", "n_remembered", "n_self", "r2", "registered_mask", "rows",
                 "self_filter_radius_m", "source", "xy")

    def __init__(self, *, xy: NDArray[np.float64], r2: NDArray[np.float64], rows: NDArray[np.intp],
                 body_xy: NDArray[np.float64], n_points: int, n_nonfinite: int, n_outside_band: int,
                 min_height_m: float, max_height_m: float, self_filter_radius_m: float, source: Any,
                 registered_mask: NDArray[np.bool_] | None, n_remembered: int = 0) -> None:
        for arr in (xy, r2, rows, body_xy):
            # the arrays it made are read-only; never the caller's own (xy may be the cloud itself)
            if arr.flags.writeable and arr.base is None and not (
                    isinstance(source, np.ndarray) and np.may_share_memory(arr, source)):
                arr.setflags(write=False)
        self.xy = xy
        self.r2 = r2
        self.rows = rows
        self.body_xy = body_xy
        self.n_points = int(n_points)
        self.n_nonfinite = int(n_nonfinite)
        self.n_outside_band = int(n_outside_band)
        self.n_self = int(body_xy.shape[0])
        self.n_remembered = int(n_remembered)
        self.min_height_m = float(min_height_m)
        self.max_height_m = float(max_height_m)
        self.self_filter_radius_m = float(self_filter_radius_m)
        self.source = source
        self.registered_mask = registered_mask
        self._registered: NDArray[np.bool_] | None = None
        self._cells: dict[tuple[float, float, float], tuple[NDArray[np.int64], NDArray[np.int64]]] = {}

    def __len__(self) -> int:
        return int(self.xy.shape[0])

    def __repr__(self) -> str:
        extra = f" + {self.n_remembered} remembered" if self.n_remembered else ""
        return (f"ObstaclePoints({len(self) - self.n_remembered} of {self.n_points} points{extra}; band [{self.min_height_m:g}, "
                f"{self.max_height_m:g}] m, self filter {self.self_filter_radius_m:g} m)")

    # -- construction --------------------------------------------------------------------------------
    @classmethod
    def build(cls, points_xyz: Any, registered_mask: NDArray[np.bool_] | None = None, *,
              min_height_m: float, max_height_m: float, self_filter_radius_m: float = 0.0) -> ObstaclePoints:
        """The obstacle points of ``points_xyz``.

        Args:
            points_xyz: ``(N, k >= 2)`` points [m], robot frame; with ``k >= 3`` the third
                column is the height the band applies to.
            registered_mask: ``None`` or ``(N,)`` bool, the rows perception has explained.
            min_height_m, max_height_m: the height band, both ends included [m].
            self_filter_radius_m: points with ``x*x + y*y <= radius^2`` are the robot's own body
                (0: none are).

        Raises:
            InputError: ``points_xyz`` is not an ``(N, >=2)`` numeric array, or the mask does
                not match it.
        """
        if points_xyz is None:
            raise InputError("points_xyz", "an (N, >=2) array of numbers", "got None")
        try:
            arr = np.asarray(points_xyz, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InputError("points_xyz", "an (N, >=2) array of numbers", str(exc)) from exc
        if arr.ndim != 2 or arr.shape[1] < 2:
            raise InputError("points_xyz", "an (N, >=2) array of numbers", f"shape {arr.shape}")
        n = int(arr.shape[0])
        if registered_mask is not None and (not isinstance(registered_mask, np.ndarray)
                                            or registered_mask.dtype != np.bool_
                                            or registered_mask.shape != (n,)):
            raise InputError("registered_mask", f"None or a ({n},) bool array",
                             f"shape {getattr(registered_mask, 'shape', None)}")
        for name, value in (("min_height_m", min_height_m), ("max_height_m", max_height_m),
                            ("self_filter_radius_m", self_filter_radius_m)):
            if not math.isfinite(float(value)):
                raise InputError(name, "a finite number", f"got {value!r}")
        lo, hi, sf = float(min_height_m), float(max_height_m), float(self_filter_radius_m)

        finite: NDArray[np.bool_] | None = None
        n_nonfinite = 0
        if n and not np.isfinite(arr).all():
            finite = np.isfinite(arr).all(axis=1)
            n_nonfinite = n - int(np.count_nonzero(finite))
        if arr.shape[1] >= 3:
            z = arr[:, 2]
            with np.errstate(invalid="ignore"):
                keep = z >= lo
                keep &= z <= hi
            if finite is not None:
                keep &= finite
            rows = np.flatnonzero(keep)
            n_outside = n - n_nonfinite - int(rows.size)
        elif finite is not None:
            rows = np.flatnonzero(finite)
            n_outside = 0
        else:
            rows = np.arange(n, dtype=np.intp)
            n_outside = 0
        if rows.size == n and arr.shape[1] == 2:
            xy = np.ascontiguousarray(arr)
        else:
            picked = arr.take(rows, axis=0)  # contiguous (M, k): far faster than arr[rows, :2]
            xy = np.stack((picked[:, 0], picked[:, 1]), axis=1)
        with np.errstate(over="ignore"):  # a huge coordinate: r2 = inf, far from everything
            r2 = xy[:, 0] * xy[:, 0] + xy[:, 1] * xy[:, 1]
        body = _EMPTY_XY
        if sf > 0.0 and rows.size:
            inside = r2 <= sf * sf
            if inside.any():
                out = ~inside
                body = xy[inside]
                xy, r2, rows = xy[out], r2[out], rows[out]
        return cls(xy=xy, r2=r2, rows=rows, body_xy=body, n_points=n, n_nonfinite=n_nonfinite,
                   n_outside_band=n_outside, min_height_m=lo, max_height_m=hi, self_filter_radius_m=sf,
                   source=points_xyz, registered_mask=registered_mask)

    @classmethod
    def from_settings(cls, points_xyz: Any, registered_mask: NDArray[np.bool_] | None, costmap: Any,
                      reflex: Any) -> ObstaclePoints | None:
        """:meth:`build` with the stack's settings; ``None`` for a cloud it cannot use (never raises for data).

        Args:
            points_xyz: the cycle's cloud (or ``None``).
            registered_mask: the cycle's registered mask (or ``None``).
            costmap: :class:`~g2nav_safe.config.CostmapSettings` (the height band).
            reflex: :class:`~g2nav_safe.config.ReflexZoneSettings` (``self_filter_radius_m``).
        """
        if points_xyz is None:
            return None
        try:
            return cls.build(points_xyz, registered_mask, min_height_m=costmap.min_height_m,
                             max_height_m=costmap.max_height_m,
                             self_filter_radius_m=reflex.self_filter_radius_m)
        except InputError:
            return None

    @classmethod
    def reuse_or_build(cls, given: ObstaclePoints | None, points_xyz: Any,
                       registered_mask: NDArray[np.bool_] | None, *, min_height_m: float, max_height_m: float,
                       self_filter_radius_m: float = 0.0) -> ObstaclePoints:
        """``given`` when it :meth:`matches` these arrays and settings, else a fresh :meth:`build`.

        What a user of the points calls: the result is the same whether or not the cycle
        shared its points.

        Raises:
            InputError: as :meth:`build` (only when it has to build).
        """
        if given is not None and given.matches(points_xyz, registered_mask, min_height_m, max_height_m,
                                               self_filter_radius_m):
            return given
        return cls.build(points_xyz, registered_mask, min_height_m=min_height_m, max_height_m=max_height_m,
                         self_filter_radius_m=self_filter_radius_m)

    def matches(self, points_xyz: Any, registered_mask: Any, min_height_m: float, max_height_m: float,
                self_filter_radius_m: float | None) -> bool:
        """Built from these very arrays (identity) with these settings (``None``: any self filter)."""
        return (self.source is points_xyz and self.registered_mask is registered_mask
                and self.min_height_m == float(min_height_m) and self.max_height_m == float(max_height_m)
                and (self_filter_radius_m is None or self.self_filter_radius_m == float(self_filter_radius_m)))

    def with_remembered(self, xy: NDArray[np.float64]) -> ObstaclePoints:
        """These points plus the remembered points ``xy`` ``(R, 2)`` (robot frame) as the last rows.

        The result matches (:meth:`matches`) the same cloud, mask and settings as this one, so
        every user of the cycle's points takes it. Non-finite rows of ``xy`` are dropped.

        Raises:
            InputError: ``xy`` is not an ``(R, 2)`` array of numbers.
        """
        try:
            extra = np.asarray(xy, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InputError("remembered_xy", "an (R, 2) array of numbers", str(exc)) from exc
        if extra.ndim != 2 or extra.shape[1] != 2:
            raise InputError("remembered_xy", "an (R, 2) array of numbers", f"shape {extra.shape}")
        if not np.isfinite(extra).all():
            extra = extra[np.isfinite(extra).all(axis=1)]
        if not extra.shape[0]:
            return self
        with np.errstate(over="ignore"):
            r2 = extra[:, 0] * extra[:, 0] + extra[:, 1] * extra[:, 1]
        return ObstaclePoints(
            xy=np.ascontiguousarray(np.concatenate((self.xy, extra))), r2=np.concatenate((self.r2, r2)),
            rows=np.concatenate((self.rows, np.full(extra.shape[0], -1, dtype=np.intp))), body_xy=self.body_xy,
            n_points=self.n_points, n_nonfinite=self.n_nonfinite, n_outside_band=self.n_outside_band,
            min_height_m=self.min_height_m, max_height_m=self.max_height_m,
            self_filter_radius_m=self.self_filter_radius_m, source=self.source,
            registered_mask=self.registered_mask, n_remembered=self.n_remembered + int(extra.shape[0]))

    @property
    def remembered(self) -> NDArray[np.bool_]:
        """``(M,)`` True for the rows that come from the obstacle memory (a new array)."""
        out = np.zeros(self.rows.shape, dtype=bool)
        if self.n_remembered:
            out[len(self) - self.n_remembered:] = True
        return out

    def _mask_at(self, rows: NDArray[np.intp]) -> NDArray[np.bool_]:
        """The mask's flags of cloud ``rows`` (False for -1, a remembered row, and without a mask)."""
        if self.registered_mask is None:
            return np.zeros(rows.shape, dtype=bool)
        if not self.n_remembered:
            return self.registered_mask[rows]
        out = np.zeros(rows.shape, dtype=bool)
        cloud = rows >= 0
        out[cloud] = self.registered_mask[rows[cloud]]
        return out

    # -- registered points ---------------------------------------------------------------------------
    @property
    def registered(self) -> NDArray[np.bool_]:
        """``(M,)`` the mask's flags of ``xy`` (all False without a mask); computed on first use."""
        if self._registered is None:
            reg = self._mask_at(self.rows)
            reg.setflags(write=False)
            self._registered = reg
        return self._registered

    def registered_at(self, sel: NDArray[np.intp], objects: NDArray[np.float64], margin_m: float,
                      xy: NDArray[np.float64] | None = None, mask_margin_m: float = 0.5) -> NDArray[np.bool_]:
        """Which of the points ``xy[sel]`` perception explains: inside an object's reach, or flagged in
        the mask and near a tracked object.

        The mask is trusted only near what it claims to explain: a flagged point farther than
        ``mask_margin_m`` from every tracked object's disc is not explained (a mask that flags a
        wall no object accounts for must not hide the wall). Without tracked objects no flag counts.

        Args:
            sel: indices into :attr:`xy`.
            objects: ``(K, >=5)`` rows ``x, y, vx, vy, radius_m, ...``
                (:func:`guards.input_check.objects_table`).
            margin_m: added to each object's radius (``reflex_zone.known_object_margin_m``).
            xy: ``self.xy[sel]`` when the caller already has it.
            mask_margin_m: how far beyond an object's disc a flagged point is still explained
                (``reflex_zone.mask_trust_margin_m``).

        Returns:
            ``(len(sel),)`` bool, a new array.
        """
        flagged = self._mask_at(self.rows[sel])
        reg = np.zeros(flagged.shape, dtype=bool)
        if objects.shape[0] and sel.size:
            pts = self.xy[sel] if xy is None else xy
            trust = objects[:, 4] + max(float(mask_margin_m), float(margin_m))
            reach = trust if flagged.any() else objects[:, 4] + margin_m
            # only objects whose reach (padded for rounding) meets the points' bounding box can hold one
            pad = reach * (1.0 + 1e-9) + 1e-9
            lo, hi = pts.min(axis=0), pts.max(axis=0)
            meets = ((objects[:, 0] + pad >= lo[0]) & (objects[:, 0] - pad <= hi[0])
                     & (objects[:, 1] + pad >= lo[1]) & (objects[:, 1] - pad <= hi[1]))
            if meets.any():
                obj = objects[meets]
                dx = pts[:, 0:1] - obj[:, 0]
                dy = pts[:, 1:2] - obj[:, 1]
                d2 = dx * dx + dy * dy
                near = obj[:, 4] + margin_m
                reg |= (d2 <= near * near).any(axis=1)
                if flagged.any():
                    far = trust[meets]
                    reg |= flagged & (d2 <= far * far).any(axis=1)
        return reg

    # -- grid cells ----------------------------------------------------------------------------------
    def cells(self, origin_xy: tuple[float, float], resolution_m: float
              ) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """``(col, row)``: ``floor((x - ox) / res)`` and ``floor((y - oy) / res)`` of :attr:`xy`, as int64.

        Computed on the first call for a grid and kept (read-only). Coordinates too large for
        int64 saturate (such points are off any grid).
        """
        key = (float(origin_xy[0]), float(origin_xy[1]), float(resolution_m))
        hit = self._cells.get(key)
        if hit is None:
            hit = _cell_indices(self.xy, key[0], key[1], key[2])
            for arr in hit:
                arr.setflags(write=False)
            self._cells[key] = hit
        return hit

    def grid_cells(self, origin_xy: tuple[float, float], resolution_m: float, shape: tuple[int, int],
                   include_body: bool = True) -> NDArray[np.int64]:
        """Flat indices ``row * nx + col`` of the cells of a ``shape = (ny, nx)`` grid holding a point.

        Points off the grid are left out; duplicates are kept. ``include_body``: also the points
        within the self filter (:attr:`body_xy`), as the costmap wants.
        """
        ny, nx = shape
        out = [_on_grid(*self.cells(origin_xy, resolution_m), nx, ny)]
        if include_body and self.body_xy.shape[0]:
            out.append(_on_grid(*_cell_indices(self.body_xy, float(origin_xy[0]), float(origin_xy[1]),
                                               float(resolution_m)), nx, ny))
        return out[0] if len(out) == 1 else np.concatenate(out)


_I64_LIMIT = float(2 ** 62)


def _cell_indices(xy: NDArray[np.float64], ox: float, oy: float, res: float
                  ) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    with np.errstate(over="ignore", invalid="ignore"):
        col = np.floor((xy[:, 0] - ox) / res)
        row = np.floor((xy[:, 1] - oy) / res)
    np.clip(col, -_I64_LIMIT, _I64_LIMIT, out=col)
    np.clip(row, -_I64_LIMIT, _I64_LIMIT, out=row)
    return col.astype(np.int64), row.astype(np.int64)


def _on_grid(col: NDArray[np.int64], row: NDArray[np.int64], nx: int, ny: int) -> NDArray[np.int64]:
    keep = (col >= 0) & (col < nx) & (row >= 0) & (row < ny)
    result: NDArray[np.int64] = row[keep] * nx + col[keep]
    return result
