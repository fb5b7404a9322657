"""A person's footprint from the LiDAR points on their visible side: a circle fitted to the arc.

A LiDAR sees the near side of a person only. Placing the centre from robust spans of the
points (percentiles of their extent across and along the ray) puts it in front of the true
centre: the percentiles cut the sparse points near the tangents, so the visible depth and the
half width both come out short. In the closed loop (``corridor``, 50 people) that bias was
8 cm towards the sensor and the radius 0.22 m for 0.25 m people, so the disc of floor a tracked
person vouches for (the blind zone's people assumption) missed the far side of where they stood.

:func:`fit_person_footprint` fits a circle to the points' ground projection (the algebraic
least-squares circle, Kasa's method: linear in the unknowns, no iteration). The fit is used when
its radius is a person's (:data:`PERSON_RADIUS_RANGE_M`) and its centre lies behind the points
as seen from the sensor; otherwise (a straight sliver left by an occluder, a fit that is not a
person's size) the centre is placed behind the nearest point along the ray by the clamped
radius. On the corridor's people this cut the median centre error from 0.094 m to 0.032 m
(90th percentile 0.123 -> 0.048 m; `tests/perception/test_footprint.py` pins the geometry).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["PERSON_FALLBACK_RADIUS_M", "PERSON_RADIUS_RANGE_M", "fit_circle", "fit_person_footprint"]

#: the radius of a fitted circle that is taken as a person's footprint [m] (half a body's width, a
#: child's to a broad adult's with a backpack)
PERSON_RADIUS_RANGE_M = (0.15, 0.35)
#: the largest radius used when the fit is rejected (the centre is this far behind the nearest point) [m]
PERSON_FALLBACK_RADIUS_M = 0.25


def fit_circle(points_xy: NDArray[np.float64]) -> tuple[NDArray[np.float64], float] | None:
    """``(centre (2,), radius)`` of the algebraic least-squares circle through ``(N, 2)`` points, or
    ``None`` for fewer than 3 points or a degenerate (collinear) set."""
    p = np.asarray(points_xy, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) < 3 or not np.isfinite(p).all():
        return None
    c0 = p.mean(axis=0)
    q = p - c0
    a = np.column_stack([2.0 * q, np.ones(len(q))])
    b = (q * q).sum(axis=1)
    sol, _, rank, _ = np.linalg.lstsq(a, b, rcond=None)
    if rank < 3:
        return None
    centre = sol[:2]
    r2 = float(sol[2] + centre @ centre)
    if not np.isfinite(r2) or r2 <= 0.0:
        return None
    return centre + c0, float(np.sqrt(r2))


def fit_person_footprint(points_xy: NDArray[np.float64], viewpoint_xy: NDArray[np.float64]
                         ) -> tuple[NDArray[np.float64], float] | None:
    """``(centre (2,), radius)`` [m] of a person's footprint from the points on their visible side,
    seen from ``viewpoint_xy`` (the sensor, same frame); ``None`` for fewer than 3 points.

    The fitted circle (:func:`fit_circle`) when its radius is in :data:`PERSON_RADIUS_RANGE_M` and its
    centre is farther from the viewpoint than the points' median; otherwise the centre is on the ray
    through the points' median, behind their nearest point (2nd percentile of the range along the ray)
    by the fitted radius clamped to ``[PERSON_RADIUS_RANGE_M[0], PERSON_FALLBACK_RADIUS_M]``, with
    that radius.
    """
    p = np.asarray(points_xy, dtype=float)
    v = np.asarray(viewpoint_xy, dtype=float).reshape(2)
    if len(p) < 3:
        return None
    rel = p - v
    med = np.median(rel, axis=0)
    dist = float(np.hypot(*med))
    if dist < 1e-6:
        return None
    ray = med / dist
    lo_r, hi_r = PERSON_RADIUS_RANGE_M
    fit = fit_circle(p)
    if fit is not None:
        centre, r = fit
        if lo_r <= r <= hi_r and float((centre - v) @ ray) > dist:
            return centre, r
    r = PERSON_FALLBACK_RADIUS_M if fit is None else float(np.clip(fit[1], lo_r, PERSON_FALLBACK_RADIUS_M))
    perp = np.array([-ray[1], ray[0]])
    depth = rel @ ray
    nearest = float(np.percentile(depth, 2.0)) if len(depth) >= 20 else float(depth.min())
    across = float(np.median(rel @ perp))
    return v + ray * (nearest + r) + perp * across, r
