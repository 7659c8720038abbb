"""scenarios.median against np.median: bit-equal on samples of odd and even size, NaN and empty."""

import numpy as np
import pytest

from northbench.scenarios.median import median


@pytest.mark.parametrize("n", [1, 2, 3, 4, 7, 10, 101, 1000])
def test_median_equals_numpys(n):
    rng = np.random.default_rng(n)
    for _ in range(40):
        x = rng.normal(size=n) * 10 ** rng.uniform(-6, 6)
        if rng.random() < 0.3:  # ties: a log's periods are mostly equal
            x = np.round(x, 1)
        assert median(x) == float(np.median(x))
    y = rng.normal(size=(n, 3))  # any shape: all its values
    assert median(y) == float(np.median(y))


def test_median_of_a_sample_with_nan_or_nothing_is_nan():
    assert np.isnan(median([1.0, np.nan, 3.0]))
    assert np.isnan(median([np.nan]))
    assert np.isnan(median([]))


def test_median_over_an_axis_equals_numpys():
    rng = np.random.default_rng(7)
    for shape, axis in (((5, 4, 3), 1), ((6, 3), 0), ((3, 8), -1), ((2, 5, 4), 2)):
        x = rng.normal(size=shape)
        x[(0,) * len(shape)] = np.nan  # the slice holding it gives NaN, as numpy's
        for keepdims in (False, True):
            np.testing.assert_array_equal(median(x, axis=axis, keepdims=keepdims), np.median(x, axis=axis, keepdims=keepdims))
