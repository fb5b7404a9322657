"""Social term: velocity-aware scored Gaussians, leaders' trails, default and clipped scores."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from g2nav_safe.config import CostmapSettings
from g2nav_safe.costmap.social import (
    STILL_SPEED_MPS,
    SocialLayer,
    effective_score,
    gaussian_centre,
    gaussian_sigmas,
    social_layer,
    truncated_gaussian,
)
from g2nav_safe.errors import InputError
from g2nav_safe.types import TrackedObject

SETTINGS = CostmapSettings(size_m=16.0, resolution_m=0.1)
ORIGIN = (-8.0, -8.0)
SHAPE = (160, 160)
XS = ORIGIN[0] + (np.arange(160) + 0.5) * 0.1
X, Y = np.meshgrid(XS, XS)


def layer(*objects: TrackedObject, settings: CostmapSettings = SETTINGS) -> np.ndarray:
    return social_layer(list(objects), settings, ORIGIN, 0.1, SHAPE)


def person(x=0.0, y=0.0, vx=0.0, vy=0.0, score: float | None = 3.0, oid=1) -> TrackedObject:
    return TrackedObject(oid, np.array([x, y]), np.array([vx, vy]), score=score)


def moments(w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean [m] and covariance [m^2] of a (non-negative) weight map over the grid."""
    w = np.abs(w)
    total = w.sum()
    mean = np.array([(w * X).sum(), (w * Y).sum()]) / total
    dx, dy = X - mean[0], Y - mean[1]
    cov = np.array([[(w * dx * dx).sum(), (w * dx * dy).sum()],
                    [(w * dx * dy).sum(), (w * dy * dy).sum()]]) / total
    return mean, cov


def reference_layer(objects, settings=SETTINGS) -> np.ndarray:
    """Straight float64 evaluation of the documented formula on the whole grid."""
    acc = np.zeros(SHAPE)
    for o in objects:
        s = effective_score(o.score, settings)
        speed = float(np.hypot(*o.velocity))
        sa, sb = gaussian_sigmas(speed, settings)
        c = gaussian_centre(o.position, o.velocity, s, settings)
        u = o.velocity / speed if speed > 0 else np.array([1.0, 0.0])
        dx, dy = X - c[0], Y - c[1]
        a = dx * u[0] + dy * u[1]
        b = dy * u[0] - dx * u[1]
        acc += s * truncated_gaussian((a / sa) ** 2 + (b / sb) ** 2)
    return np.clip(acc, settings.score_min, settings.score_max)


def test_still_person_gives_a_round_gaussian_of_side_sigma():
    sa, sb = gaussian_sigmas(0.0, SETTINGS)
    assert sa == sb == SETTINGS.sigma_side_m
    mean, cov = moments(layer(person(1.0, -2.0)))
    np.testing.assert_allclose(mean, [1.0, -2.0], atol=0.06)
    assert math.isclose(cov[0, 0], cov[1, 1], rel_tol=0.02)
    assert abs(cov[0, 1]) < 1e-3


def test_moving_person_spreads_further_along_its_velocity_than_sideways():
    _, cov = moments(layer(person(vx=1.0)))
    assert cov[0, 0] > 2.0 * cov[1, 1]


@given(st.floats(0.0, 2 * math.pi), st.floats(0.3, 2.0))
def test_gaussian_long_axis_follows_the_velocity_direction(heading, speed):
    v = speed * np.array([math.cos(heading), math.sin(heading)])
    _, cov = moments(layer(person(vx=v[0], vy=v[1])))
    evals, evecs = np.linalg.eigh(cov)
    assert evals[1] > evals[0]
    assert abs(float(evecs[:, 1] @ v) / speed) > 0.99


def test_front_spread_grows_with_speed_faster_than_side_spread():
    covs = [moments(layer(person(vx=v)))[1] for v in (0.5, 1.0, 1.5)]
    along = [c[0, 0] for c in covs]
    side = [c[1, 1] for c in covs]
    assert along[0] < along[1] < along[2]
    assert side[0] <= side[1] <= side[2]
    assert along[2] - along[0] > side[2] - side[0]


def test_centre_of_a_moving_person_is_ahead_by_the_lead_time():
    mean, _ = moments(layer(person(x=-1.0, y=0.5, vx=1.0, vy=0.0)))
    expected = np.array([-1.0 + SETTINGS.lead_time_s * 1.0, 0.5])
    np.testing.assert_allclose(mean, expected, atol=0.06)
    assert mean[0] > -1.0


def test_leader_trail_is_behind_the_leader_and_attractive():
    w = layer(person(x=2.0, y=0.0, vx=-1.0, score=-1.0))  # walking towards the robot
    assert w.max() <= 0.0 and w.min() < -0.9
    mean, cov = moments(w)
    np.testing.assert_allclose(mean, [2.0 + SETTINGS.leader_trail_s, 0.0], atol=0.06)
    assert cov[0, 0] > cov[1, 1]  # stretched along -v, i.e. along x here


def test_unanalysed_object_uses_the_default_score():
    assert effective_score(None, SETTINGS) == SETTINGS.default_score == 3.0
    np.testing.assert_array_equal(layer(person(vx=0.7, score=None)), layer(person(vx=0.7, score=3.0)))


@pytest.mark.parametrize("raw, used", [(9.0, 5.0), (-4.0, -1.0), (2.5, 2.5), (1e300, 5.0)])
def test_scores_outside_the_range_are_clipped(raw, used):
    assert effective_score(raw, SETTINGS) == used
    np.testing.assert_array_equal(layer(person(score=raw)), layer(person(score=used)))


def test_peak_of_a_lone_person_is_its_score():
    w = layer(person(x=0.05, y=0.05, score=4.0))  # a cell centre
    assert math.isclose(w.max(), 4.0, rel_tol=1e-6)


def test_overlapping_people_add_up_and_are_clipped_at_score_max():
    crowd = [person(0.05, 0.05, score=5.0, oid=i) for i in range(3)]
    w = layer(*crowd)
    assert w.max() == SETTINGS.score_max
    two = layer(person(0.05, 0.05, score=1.0, oid=1), person(0.05, 0.05, score=1.5, oid=2))
    assert math.isclose(two.max(), 2.5, rel_tol=1e-6)


def test_zero_score_and_far_away_objects_add_nothing():
    assert not layer(person(score=0.0)).any()
    assert not layer(person(x=40.0, y=40.0, vx=1.0)).any()


def test_cost_is_exactly_zero_outside_the_window_ellipse():
    w = layer(person(vx=1.0))
    sa, sb = gaussian_sigmas(1.0, SETTINGS)
    c = gaussian_centre(np.zeros(2), np.array([1.0, 0.0]), 3.0, SETTINGS)
    q = ((X - c[0]) / sa) ** 2 + ((Y - c[1]) / sb) ** 2
    assert not w[q > 3.5 ** 2 * 1.0001].any()
    assert w[q < 3.5 ** 2 * 0.98].min() > 0.0


@given(st.floats(0.0, 3.0), st.floats(0.0, 3.0))
def test_shape_is_continuous_in_speed_through_the_still_threshold(s1, s2):
    a1, b1 = gaussian_sigmas(s1, SETTINGS)
    a2, b2 = gaussian_sigmas(s2, SETTINGS)
    lipschitz = (SETTINGS.sigma_front_m - SETTINGS.sigma_side_m) / STILL_SPEED_MPS + 1.0
    assert abs(a1 - a2) <= lipschitz * abs(s1 - s2) + 1e-12
    assert abs(b1 - b2) <= lipschitz * abs(s1 - s2) + 1e-12


def test_above_still_speed_sigmas_follow_the_documented_formula():
    sa, sb = gaussian_sigmas(1.2, SETTINGS)
    assert math.isclose(sa, SETTINGS.sigma_front_m + SETTINGS.sigma_front_gain_s * 1.2)
    assert math.isclose(sb, SETTINGS.sigma_side_m + SETTINGS.sigma_side_gain_s * 1.2)


objects_st = st.lists(
    st.builds(person,
              x=st.floats(-10.0, 10.0), y=st.floats(-10.0, 10.0),
              vx=st.floats(-2.0, 2.0), vy=st.floats(-2.0, 2.0),
              score=st.one_of(st.none(), st.floats(-1.0, 5.0)),
              oid=st.integers(0, 100)),
    max_size=12)


@given(objects_st)
@example([person(7.95, 7.95, 1.5, 1.5, 5.0), person(-7.95, 7.95, -1.5, 0.0, -1.0)])  # corner windows
def test_windowed_layer_matches_the_full_grid_formula(objects):
    np.testing.assert_allclose(layer(*objects), reference_layer(objects), atol=2e-5)


@given(objects_st)
def test_social_layer_stays_within_score_bounds(objects):
    w = layer(*objects)
    assert w.dtype == np.float64 and w.shape == SHAPE
    assert w.min() >= SETTINGS.score_min and w.max() <= SETTINGS.score_max


def test_reused_layer_gives_the_same_result_as_a_fresh_one():
    reused = SocialLayer(SETTINGS, ORIGIN, 0.1, SHAPE)
    crowd = [person(i - 5.0, 0.3 * i, 0.2 * i, -0.1 * i, score=float(i % 5), oid=i) for i in range(10)]
    reused([person(vx=2.0)])
    np.testing.assert_array_equal(reused(crowd), layer(*crowd))


@pytest.mark.parametrize("field, obj", [
    ("objects[0].position", TrackedObject(1, np.array([np.nan, 0.0]), np.zeros(2))),
    ("objects[0].velocity", TrackedObject(1, np.zeros(2), np.array([0.0, np.inf]))),
    ("objects[0].score", TrackedObject(1, np.zeros(2), np.zeros(2), score=float("nan"))),
])
def test_nonfinite_object_raises_input_error_naming_the_field(field, obj):
    with pytest.raises(InputError) as err:
        layer(person(), obj)
    assert err.value.field == field.replace("[0]", "[1]")


def test_object_without_the_expected_attributes_raises_input_error():
    with pytest.raises(InputError) as err:
        layer(person(), object())
    assert err.value.field.startswith("objects[1]")


def test_implausibly_fast_track_is_clipped_to_the_speed_limit_not_trusted():
    from g2nav_safe.costmap.social import MAX_TRACK_SPEED_MPS

    glitch = layer(person(vx=1e200))
    capped = layer(person(vx=MAX_TRACK_SPEED_MPS))
    assert np.isfinite(glitch).all()
    np.testing.assert_array_equal(glitch, capped)
