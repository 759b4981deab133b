"""biodyn's numpy Butterworth / IIR filtering and interpolating splines against SciPy's (which they replace).

The IIR routines perform SciPy's floating-point operations in SciPy's order: equal bit for bit. The splines solve
the same linear system by another elimination: equal to rounding (≤ 1e-12 relative to the data's size).
"""
from __future__ import annotations

import numpy as np
import pytest
from _tiers import examples
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import signal as sps
from scipy.interpolate import CubicSpline, make_interp_spline

from biodyn.signal import _iir
from biodyn.signal._splines import interpolating_spline


@settings(max_examples=examples(60), deadline=None)
@given(order=st.integers(1, 8), wn=st.floats(1e-3, 0.999))
def test_butter_lowpass_is_scipys_butter_bit_for_bit(order, wn):
    b, a = _iir.butter_lowpass(order, wn)
    B, A = sps.butter(order, wn)
    assert np.array_equal(b, B) and np.array_equal(a, A)


@settings(max_examples=examples(40), deadline=None)
@given(order=st.integers(1, 4), fs=st.sampled_from([50.0, 60.0, 100.0, 120.0, 250.0, 1000.0]),
       cutoff=st.floats(0.5, 20.0), n=st.integers(40, 300), cols=st.integers(1, 4), seed=st.integers(0, 2**31))
def test_filtfilt_odd_is_scipys_filtfilt_bit_for_bit(order, fs, cutoff, n, cols, seed):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, cols)).cumsum(axis=0) * rng.uniform(0.01, 100.0)
    b, a = sps.butter(order, cutoff, fs=fs)
    padlen = 3 * (order + 1)
    if n <= padlen:
        return
    got = _iir.filtfilt_odd(b, a, x, padlen=padlen)
    assert np.array_equal(got, sps.filtfilt(b, a, x, axis=0, padtype="odd", padlen=padlen))


@settings(max_examples=examples(40), deadline=None)
@given(order=st.integers(1, 5), wn=st.floats(0.01, 0.9), n=st.integers(1, 120), seed=st.integers(0, 2**31))
def test_lfilter_lfiltic_lfilter_zi_are_scipys_bit_for_bit(order, wn, n, seed):
    rng = np.random.default_rng(seed)
    b, a = sps.butter(order, wn)
    x = rng.normal(size=(n, 3))
    zi = rng.normal(size=(order, 3))
    y, zf = _iir.lfilter(b, a, x, zi)
    Y, ZF = sps.lfilter(b, a, x, axis=0, zi=zi)
    assert np.array_equal(y, Y) and np.array_equal(zf, ZF)
    past_y, past_x = rng.normal(size=order), rng.normal(size=order)
    assert np.array_equal(_iir.lfiltic(b, a, past_y, past_x), sps.lfiltic(b, a, past_y, past_x))
    assert np.array_equal(_iir.lfilter_zi(b, a), sps.lfilter_zi(b, a))


def test_filter_butterworth_is_unchanged_and_keeps_a_line():
    """The module's own filter (net cut-off correction, odd padding) equals the SciPy chain it used, bit for bit,
    and leaves a constant signal constant (its odd extension is the constant, the filter starts in its steady state)."""
    from biodyn.signal import butterworth_design_cutoff, filter_butterworth

    rng = np.random.default_rng(7)
    x = rng.normal(size=(151, 57)).cumsum(axis=0)
    fd = butterworth_design_cutoff(6.0, fs_hz=60.0, order=4)
    b, a = sps.butter(2, fd, btype="low", fs=60.0)
    want = sps.filtfilt(b, a, x, axis=0, padtype="odd", padlen=9)
    assert np.array_equal(filter_butterworth(x, cutoff_hz=6.0, fs_hz=60.0), want)
    assert np.array_equal(filter_butterworth(x.T, cutoff_hz=6.0, fs_hz=60.0, axis=1), want.T)
    const = np.full((200, 2), 0.37)
    np.testing.assert_allclose(filter_butterworth(const, cutoff_hz=5.0, fs_hz=100.0), const, rtol=0, atol=1e-12)


def _spline_data(n, cols, seed, spread):
    rng = np.random.default_rng(seed)
    x = np.cumsum(rng.uniform(1.0, spread, n)) / 60.0
    y = rng.normal(size=(n, cols)).cumsum(axis=0) * rng.uniform(0.01, 1000.0)
    return x, y


@settings(max_examples=examples(60), deadline=None)
@given(k=st.integers(1, 5), n=st.integers(6, 400), cols=st.integers(1, 5), seed=st.integers(0, 2**31),
       spread=st.floats(1.0, 4.0))
def test_not_a_knot_spline_is_scipys_make_interp_spline(k, n, cols, seed, spread):
    x, y = _spline_data(n, cols, seed, spread)
    mine, ref = interpolating_spline(x, y, k=k), make_interp_spline(x, y, k=k)
    assert np.array_equal(mine.t, ref.t)
    xe = np.linspace(x[0] - 0.02, x[-1] + 0.02, 257)  # inside and a little outside (extrapolation)
    for nu in range(k + 1):
        want = ref(xe, nu)
        assert np.max(np.abs(mine(xe, nu) - want)) <= 1e-12 * max(1.0, np.max(np.abs(want)))
    np.testing.assert_allclose(mine(x), y, rtol=0, atol=1e-9 * np.max(np.abs(y)))


@settings(max_examples=examples(40), deadline=None)
@given(m=st.integers(2, 3), n=st.integers(6, 1600), seed=st.integers(0, 2**31), spread=st.floats(1.0, 3.0))
def test_natural_spline_is_scipys_make_interp_spline_with_zero_end_derivatives(m, n, seed, spread):
    """Natural cubic (m = 2) and quintic (m = 3) splines, up to 1600 samples (the block elimination)."""
    k = 2 * m - 1
    x, y = _spline_data(n, 3, seed, spread)
    orders = tuple(range(m, 2 * m - 1))
    bc = [(d, np.zeros(3)) for d in orders]
    mine, ref = interpolating_spline(x, y, k=k, end_derivatives=orders), make_interp_spline(x, y, k=k, bc_type=(bc, bc))
    xe = np.linspace(x[0], x[-1], 301)
    for nu in range(k + 1):
        want = ref(xe, nu)
        assert np.max(np.abs(mine(xe, nu) - want)) <= 1e-12 * max(1.0, np.max(np.abs(want)))
    for d in orders:  # the end conditions hold
        scale = np.max(np.abs(mine(xe, d)))
        assert np.max(np.abs(mine(x[[0, -1]], d))) <= 1e-9 * max(1.0, scale)


@pytest.mark.parametrize("n", [2, 3, 4, 9])
def test_gap_filling_spline_is_scipys_cubic_spline(n):
    """fill_gaps' not-a-knot cubic through n valid samples (a line for 2, a parabola for 3) = CubicSpline's."""
    x, y = _spline_data(n, 2, n, 2.0)
    s = interpolating_spline(x, y, k=min(3, n - 1))
    xe = np.linspace(x[0], x[-1], 50)
    want = CubicSpline(x, y, axis=0, bc_type="not-a-knot")(xe)
    assert np.max(np.abs(s(xe) - want)) <= 1e-12 * np.max(np.abs(want))


def test_spline_reproduces_polynomials_of_its_degree_exactly():
    x = np.sort(np.random.default_rng(3).uniform(0, 2, 30))
    for k in (1, 3, 5):
        p = np.polynomial.Polynomial(np.arange(1.0, k + 2))
        s = interpolating_spline(x, p(x), k=k)
        xe = np.linspace(0.1, 1.9, 40)
        np.testing.assert_allclose(s(xe), p(xe), rtol=1e-10)
        np.testing.assert_allclose(s(xe, 1), p.deriv()(xe), rtol=1e-8)


def test_signal_package_imports_no_scipy():
    """Importing biodyn.signal (the filters and interpolating splines) loads no SciPy module."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    src = str(Path(__file__).resolve().parents[2] / "src")
    code = ("import sys, biodyn.signal, biodyn.signal.opensim_processing, biodyn.kinematics.rotations; "
            "print(sorted(m for m in sys.modules if m.startswith('scipy')))")
    r = subprocess.run([sys.executable, "-c", code], check=False, capture_output=True, text=True,
                       env={**os.environ, "PYTHONPATH": src + os.pathsep + os.environ.get("PYTHONPATH", "")})
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"


@pytest.mark.parametrize("k, orders", [(3, (2,)), (5, (3, 4)), (5, ())])
def test_long_records_are_solved_block_by_block(monkeypatch, k, orders):
    """1500 samples (a force plate at 600 Hz): no dense 1500 × 1500 solve, only blocks of at most 2 × _BLOCK rows."""
    from biodyn.signal import _splines

    sizes = []
    solve = np.linalg.solve

    def spy(A, B):
        sizes.append(A.shape[0])
        return solve(A, B)

    monkeypatch.setattr(_splines.np.linalg, "solve", spy)
    x, y = _spline_data(1500, 3, 11, 1.5)
    s = interpolating_spline(x, y, k=k, end_derivatives=orders)
    assert sizes and max(sizes) < 2 * _splines._BLOCK + 2 * k + 2
    np.testing.assert_allclose(s(x), y, rtol=0, atol=1e-9 * np.max(np.abs(y)))


@settings(max_examples=examples(25), deadline=None)
@given(n=st.integers(20, 200), window=st.integers(3, 19), r=st.integers(1, 3), seed=st.integers(0, 2**31))
def test_ssa_equals_the_scipy_hankel_svd_fftconvolve_chain(n, window, r, seed):
    """filter_ssa (numpy Hankel, numpy's gesdd SVD, anti-diagonal sums) = the SciPy chain it replaced, to rounding."""
    from scipy import linalg

    from biodyn.signal import filter_ssa

    r = min(r, window, n - window + 1)
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 100.0
    x = np.column_stack([np.sin(2 * np.pi * 1.7 * t), t**2]) * 30 + rng.normal(size=(n, 2))
    got = filter_ssa(x, window=window, n_components=r, fs_hz=100.0)
    counts = np.minimum.reduce([np.arange(1, n + 1), np.arange(n, 0, -1), np.full(n, min(window, n - window + 1))])
    for c in range(2):
        u, s, vt = linalg.svd(linalg.hankel(x[:window, c], x[window - 1:, c]), full_matrices=False, lapack_driver="gesdd")
        want = sps.fftconvolve(u[:, :r].T * s[:r, None], vt[:r], axes=1).sum(axis=0) / counts
        assert np.max(np.abs(got[:, c] - want)) <= 1e-12 * np.max(np.abs(x[:, c]))


@pytest.mark.parametrize("k, orders, cols", [(3, (2,), 3), (5, (3, 4), 1), (3, (), 4)])
def test_a_spline_on_samples_already_seen_is_the_fresh_spline_bit_for_bit(k, orders, cols):
    """The kept elimination (:data:`_splines._PLANS`) and collocation (:data:`_SYSTEMS`) change no bit of the result."""
    from biodyn.signal import _splines

    x, y1 = _spline_data(1500, cols, 3, 1.5)
    y2 = np.random.default_rng(4).normal(size=y1.shape) * 250.0
    _splines._PLANS.clear()
    _splines._SYSTEMS.clear()
    fresh = interpolating_spline(x, y2, k=k, end_derivatives=orders).c
    _splines._PLANS.clear()
    _splines._SYSTEMS.clear()
    interpolating_spline(x, y1, k=k, end_derivatives=orders)  # leaves its system and elimination behind
    assert len(_splines._PLANS) == 1 and len(_splines._SYSTEMS) == 1
    again = interpolating_spline(x, y2, k=k, end_derivatives=orders)
    assert again.c.tobytes() == fresh.tobytes()
    np.testing.assert_allclose(again(x), y2, rtol=0, atol=1e-9 * np.max(np.abs(y2)))
