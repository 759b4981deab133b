"""Metrics of Cahouët et al. (2002): relative RMS error (eq. 10′) and absolute RMS, analytic values."""
import numpy as np
import pytest

from biodyn.errors import DataGapError, ShapeError
from biodyn.metrics import compute_relative_rms_error, compute_rms_error

T = np.linspace(0.0, 2 * np.pi, 20001)[:-1]  # whole periods, uniform samples


def test_constant_offset():
    s1 = np.sin(T)
    c = 0.3
    assert compute_rms_error(s1, s1 + c) == pytest.approx(c, rel=1e-12)
    # both peak-to-peak amplitudes are 2: 100 · c / 2
    assert compute_relative_rms_error(s1, s1 + c) == pytest.approx(50 * c, rel=1e-6)


def test_amplitude_error_uses_the_mean_peak_to_peak():
    s1, s2 = np.sin(T), 2 * np.sin(T)
    # RMS of sin over whole periods = 1/√2; mean ptp = (2 + 4) / 2 = 3
    assert compute_rms_error(s1, s2) == pytest.approx(1 / np.sqrt(2), rel=1e-9)
    assert compute_relative_rms_error(s1, s2) == pytest.approx(100 / (3 * np.sqrt(2)), rel=1e-6)


def test_columns_and_symmetry(rng):
    a, b = rng.normal(size=(500, 3)), rng.normal(size=(500, 3))
    r = compute_relative_rms_error(a, b)
    assert r.shape == (3,)
    np.testing.assert_allclose(r, compute_relative_rms_error(b, a))
    np.testing.assert_allclose(compute_rms_error(a, b), np.sqrt(((a - b) ** 2).mean(0)))
    # scale invariance of the relative error
    np.testing.assert_allclose(compute_relative_rms_error(7 * a, 7 * b), r)


def test_shape_mismatch():
    with pytest.raises(ShapeError):
        compute_rms_error(np.zeros(3), np.zeros(4))

    x = np.zeros((5, 2))
    x[3, 1] = np.nan
    with pytest.raises(DataGapError, match=r"s2 is not finite at sample 3 \(1 samples\); compare only the finite"):
        compute_relative_rms_error(np.zeros((5, 2)), x)
