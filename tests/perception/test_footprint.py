"""The person footprint fit (g2nav_safe/perception/footprint.py): a circle on the visible arc."""

from __future__ import annotations

import numpy as np
import pytest

from g2nav_safe.perception.footprint import (
    PERSON_FALLBACK_RADIUS_M,
    PERSON_RADIUS_RANGE_M,
    fit_circle,
    fit_person_footprint,
)
from g2nav_safe.perception.registration import completed_centre


def visible_arc(centre, radius, n=120, noise=0.0, seed=0, viewpoint=(0.0, 0.0)):
    """Points on the half of a circle that faces ``viewpoint``, uniform in bearing from it (a LiDAR's)."""
    rng = np.random.default_rng(seed)
    c = np.asarray(centre, float)
    v = np.asarray(viewpoint, float)
    d = np.hypot(*(c - v))
    half = np.arcsin(min(1.0, radius / d))
    base = np.arctan2(*(c - v)[::-1])
    pts = []
    for b in np.linspace(base - half * 0.999, base + half * 0.999, n):
        u = np.array([np.cos(b), np.sin(b)])
        # nearest intersection of the ray v + t u with the circle
        w = v - c
        bb = w @ u
        disc = bb * bb - (w @ w - radius ** 2)
        t = -bb - np.sqrt(max(disc, 0.0))
        pts.append(v + t * u)
    return np.asarray(pts) + rng.normal(0.0, noise, (n, 2))


def test_fit_circle_recovers_a_circle_and_refuses_degenerate_sets():
    pts = visible_arc((4.0, 1.0), 0.25)
    centre, r = fit_circle(pts)
    np.testing.assert_allclose(centre, (4.0, 1.0), atol=1e-6)
    assert r == pytest.approx(0.25, abs=1e-6)
    assert fit_circle(pts[:2]) is None
    assert fit_circle(np.column_stack([np.linspace(0, 1, 10), np.zeros(10)])) is None  # collinear
    assert fit_circle(np.array([[0.0, 0.0], [1.0, np.nan], [2.0, 1.0]])) is None


@pytest.mark.parametrize("centre", [(3.0, 0.0), (2.0, -1.5), (6.0, 2.0)])
def test_person_centre_is_behind_the_visible_side_where_the_span_rule_fell_short(centre):
    """The noisy visible half of a 0.25 m person: the fit's centre is within 4 cm of the truth, while
    the percentile-span rule it replaced sat 7-9 cm in front of it (module docstring)."""
    errs, span_errs = [], []
    for seed in range(20):
        pts = visible_arc(centre, 0.25, n=60, noise=0.01, seed=seed)
        c, r = fit_person_footprint(pts, np.zeros(2))
        errs.append(np.hypot(*(c - centre)))
        span_errs.append(np.hypot(*(completed_centre(pts, np.zeros(2), "pole") - centre)))
        assert PERSON_RADIUS_RANGE_M[0] <= r <= PERSON_RADIUS_RANGE_M[1]
    assert np.median(errs) < 0.04
    assert np.median(errs) < np.median(span_errs)


def test_a_straight_sliver_falls_back_behind_the_nearest_point():
    """An occluder cut the person to a straight sliver: no circle; the centre goes behind the nearest
    point along the ray by the fallback radius, not in front of it."""
    sliver = np.column_stack([np.full(15, 3.0), np.linspace(-0.05, 0.05, 15)])
    c, r = fit_person_footprint(sliver, np.zeros(2))
    assert r == PERSON_FALLBACK_RADIUS_M
    np.testing.assert_allclose(c, (3.0 + PERSON_FALLBACK_RADIUS_M, 0.0), atol=1e-9)
    assert fit_person_footprint(sliver[:2], np.zeros(2)) is None


def test_a_circle_too_large_for_a_person_is_not_taken():
    wall_arc = visible_arc((6.0, 0.0), 2.0)
    c, r = fit_person_footprint(wall_arc, np.zeros(2))
    assert r <= PERSON_FALLBACK_RADIUS_M  # clamped, placed behind the nearest point
    assert np.hypot(*c) < 6.0
