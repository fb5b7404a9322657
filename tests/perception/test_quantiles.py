"""The cluster quantiles equal numpy's bit for bit (the perception stage's outputs must not move)."""

import numpy as np
from hypothesis import example, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from g2nav_safe.perception.quantiles import median, percentile, percentile_span

_FINITE = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)


@settings(max_examples=300, deadline=None)
@given(values=arrays(np.float64, st.integers(1, 400), elements=_FINITE),
       q=st.sampled_from([0.0, 2.0, 10.0, 50.0, 90.0, 98.0, 100.0]) | st.floats(0.0, 100.0))
@example(values=np.array([1.0, 2.0]), q=50.0)
@example(values=np.array([3.0]), q=98.0)
@example(values=np.array([5.0, 1.0, 1.0, 5.0, 2.0]), q=75.0)   # the weight is exactly 0.5 or above
def test_percentile_is_numpys_linear_percentile(values, q):
    assert percentile(values, q) == float(np.percentile(values, q))


@settings(max_examples=300, deadline=None)
@given(values=arrays(np.float64, st.integers(1, 400), elements=_FINITE),
       lo=st.floats(0.0, 50.0), hi=st.floats(50.0, 100.0))
def test_percentile_span_is_two_numpy_percentiles(values, lo, hi):
    assert percentile_span(values, lo, hi) == tuple(float(v) for v in np.percentile(values, (lo, hi)))


@settings(max_examples=300, deadline=None)
@given(values=arrays(np.float64, st.tuples(st.integers(1, 300), st.integers(1, 3)), elements=_FINITE))
def test_median_is_numpys_median_along_the_first_axis(values):
    np.testing.assert_array_equal(median(values), np.median(values, axis=0))
    np.testing.assert_array_equal(median(values[:, 0]), np.median(values[:, 0]))


def test_the_cluster_sizes_of_a_frame_give_numpys_values_on_noisy_coordinates():
    rng = np.random.default_rng(3)
    for n in range(1, 600, 7):
        v = rng.normal(4.0, 0.3, n)
        assert percentile_span(v, 2.0, 98.0) == tuple(float(x) for x in np.percentile(v, (2.0, 98.0)))
        assert percentile(v, 2.0) == float(np.percentile(v, 2.0))
        xy = rng.normal(size=(n, 2))
        np.testing.assert_array_equal(median(xy), np.median(xy, axis=0))
