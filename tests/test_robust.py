"""pipeline.robust.nanmedian0 is np.nanmedian over axis 0, bit for bit: odd and even counts, all-NaN pixels,
float32 and float64, and the stack shapes the pipeline and scoring give it."""

import warnings

import numpy as np
import pytest

from pipeline.robust import nanmedian0


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("shape", [(1, 7), (2, 5, 4), (9, 12, 16, 3), (66, 24, 32, 3)])
def test_nanmedian0_is_numpys_nanmedian(dtype, shape):
    rng = np.random.default_rng(sum(shape))
    x = rng.normal(100, 30, shape).astype(dtype)
    x[rng.random(shape) < 0.3] = np.nan
    x[:, 0] = np.nan  # a pixel no view saw
    if shape[0] > 1:
        x[1:, -1] = np.nan  # a pixel one view saw
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        want = np.nanmedian(x, axis=0)
    got = nanmedian0(x)
    assert got.dtype == want.dtype and got.shape == want.shape
    assert np.array_equal(got, want, equal_nan=True)


def test_nanmedian0_of_known_values():
    x = np.array([[1.0, np.nan, 5.0], [3.0, np.nan, np.nan], [2.0, np.nan, 7.0], [10.0, np.nan, np.nan]])
    assert np.array_equal(nanmedian0(x), [2.5, np.nan, 6.0], equal_nan=True)
