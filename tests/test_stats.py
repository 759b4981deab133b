"""biodyn._stats: median, nanmedian and nanpercentile give NumPy's numbers bit for bit, without importing numpy.ma."""
import subprocess
import sys
import warnings

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from biodyn._stats import median, nanmedian, nanpercentile

_FLOATS = st.floats(allow_nan=False, allow_infinity=True, width=64)
_SHAPES = hnp.array_shapes(min_dims=1, max_dims=3, min_side=1, max_side=9)


def _same(a, b) -> bool:
    """Equal values, dtypes and shapes, NaN equal to NaN and the sign of zero compared (bit for bit)."""
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


@given(hnp.arrays(np.float64, _SHAPES, elements=_FLOATS | st.just(np.nan)), st.data())
def test_median_is_numpys_median_bit_for_bit(a, data):
    """Floats with NaN and infinities, every axis: the same bits as np.median."""
    axis = data.draw(st.none() | st.integers(-a.ndim, a.ndim - 1))
    assert _same(median(a, axis=axis), np.median(a, axis=axis))


@given(hnp.arrays(np.int64, _SHAPES, elements=st.integers(-10**6, 10**6)))
def test_median_of_integers_is_numpys_float_median(a):
    """Integers: the float64 median NumPy gives (the mean of the two middle values)."""
    assert _same(median(a), np.median(a))
    assert _same(median(a, axis=0), np.median(a, axis=0))


@given(hnp.arrays(np.float64, _SHAPES, elements=st.floats(-1e6, 1e6) | st.just(np.nan)), st.data())
def test_nanmedian_is_numpys_nanmedian_bit_for_bit(a, data):
    """NaN ignored, all-NaN slices NaN with NumPy's warning: the same bits as np.nanmedian."""
    axis = data.draw(st.none() | st.integers(-a.ndim, a.ndim - 1))
    with warnings.catch_warnings(record=True) as ours:
        warnings.simplefilter("always")
        got = nanmedian(a, axis=axis)
    with warnings.catch_warnings(record=True) as numpys:
        warnings.simplefilter("always")
        want = np.nanmedian(a, axis=axis)
    assert _same(got, want)
    assert [str(w.message) for w in ours] == [str(w.message) for w in numpys]  # "All-NaN slice encountered" each


@given(hnp.arrays(np.float64, _SHAPES, elements=_FLOATS | st.just(np.nan) | st.just(-0.0)), st.data())
def test_nanpercentile_is_numpys_nanpercentile_bit_for_bit(a, data):
    """Signed zeros, NaN and infinities, any percentile and axis: the same bits as np.nanpercentile."""
    axis = data.draw(st.none() | st.integers(-a.ndim, a.ndim - 1))
    q = data.draw(st.sampled_from([0, 5, 50, 95, 100]) | st.floats(0, 100))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN slices; inf - inf in NumPy's interpolation
        assert _same(nanpercentile(a, q, axis=axis), np.nanpercentile(a, q, axis=axis))


def test_known_values():
    """Hand-computed medians and percentiles."""
    assert median([3.0, 1.0, 2.0]) == 2.0
    assert median([4.0, 1.0, 2.0, 3.0]) == 2.5
    assert np.isnan(median([1.0, np.nan, 2.0]))
    assert nanmedian([1.0, np.nan, 2.0, 7.0]) == 2.0
    np.testing.assert_array_equal(nanmedian(np.array([[1.0, np.nan], [3.0, 5.0], [np.nan, 9.0]]), axis=0), [2.0, 7.0])
    with pytest.warns(RuntimeWarning, match="All-NaN slice"):
        assert np.isnan(nanmedian([np.nan, np.nan]))
    assert nanpercentile(np.array([1.0, np.nan, 2.0, 3.0, 5.0]), 50) == 2.5
    assert nanpercentile(np.array([0.0, 10.0]), 5) == 0.5
    np.testing.assert_array_equal(nanpercentile(np.array([[0.0, np.nan], [10.0, np.nan]]), 25, axis=0), [2.5, np.nan])


def test_none_imports_numpy_ma():
    """A fresh interpreter that calls all three has not loaded numpy.ma."""
    code = ("import sys, numpy as np; from biodyn._stats import median, nanmedian, nanpercentile; "
            "median(np.arange(5.0)); median(np.ones((4, 3)), axis=0); nanmedian(np.array([1.0, np.nan, 3.0])); "
            "nanmedian(np.array([[1.0, np.nan], [2.0, 3.0]]), axis=1); "
            "nanpercentile(np.array([[1.0, np.nan], [2.0, 3.0]]), 5, axis=0); print('numpy.ma' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"
