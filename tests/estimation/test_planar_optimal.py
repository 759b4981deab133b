"""Optimal accelerations (Cahouët 2002, eqs. 3–10): GUM weights vs finite differences, solver, missing rows."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from biodyn.errors import DataGapError, MissingChannelError, RankDeficientError, ShapeError, UnitsError
from biodyn.estimation.gum import (
    compute_operator_bands,
    compute_operator_matrix,
    differentiate_complex_step,
    standard_uncertainty_from_resolution,
)
from biodyn.estimation.planar_optimal import (
    MeasurementChain,
    estimate_optimal_accelerations,
    propagate_acceleration_covariance,
)
from biodyn.models.planar import FootSegment, PlanarChainModel, compute_ankle_wrench, compute_ground_reaction
from biodyn.signal import differentiate_centred_second
from _tiers import examples

FS = 100.0
E_TH = np.deg2rad(1.0)
E_F = (1.0, 3.0, 3.0)


@pytest.fixture(scope="module")
def case():
    model = PlanarChainModel(lengths=[0.89, 0.52, 0.60], masses=[20.5, 40.5, 7.0], com_distances=[0.56, 0.35, 0.31],
                             inertias=[1.3, 2.8, 0.34], foot=FootSegment(0.071, 0.10, 0.069, 2.03), gravity=9.81)
    t = np.arange(40) / FS
    w = 2 * np.pi * np.array([0.7, 0.9, 1.0])
    A = np.array([0.02, 0.05, 1.2])
    th = np.array([-0.02, 0.03, np.pi + 0.4]) + A * np.sin(w * t[:, None])
    td = A * w * np.cos(w * t[:, None])
    tdd = -A * w**2 * np.sin(w * t[:, None])
    plate = compute_ground_reaction(model, th, td, tdd)
    return model, th, tdd, plate


def test_uniform_resolution_to_standard_uncertainty():
    """Eq. (7): the standard deviation of U(-E/2, E/2) is E/(2√3) = E/√12."""
    assert standard_uncertainty_from_resolution(1.0) == pytest.approx(1 / np.sqrt(12.0), rel=1e-15)
    x = np.random.default_rng(0).uniform(-0.5, 0.5, 400_000)
    assert np.std(x) == pytest.approx(float(standard_uncertainty_from_resolution(1.0)), rel=5e-3)


def test_weights_equal_finite_difference_gum(case):
    """Eq. (6): Δs_i² = Σ_k (∂s_i/∂x_k)² Δx_k² with every θ sample and plate component, by central differences."""
    model, th, _, plate = case
    th, plate = th[:20], plate[:20]  # 60 angle samples perturbed one by one: 5 edge rows each end, 10 interior rows
    est = estimate_optimal_accelerations(model, th, plate, fs_hz=FS, e_theta_rad=E_TH, e_force=E_F)
    sig_th = float(standard_uncertainty_from_resolution(E_TH))
    sig_f = standard_uncertainty_from_resolution(np.array(E_F))
    var = np.zeros_like(est.s)
    h = 1e-6
    for tt in range(th.shape[0]):
        for j in range(3):
            d = np.zeros_like(th)
            d[tt, j] = h
            sp = estimate_optimal_accelerations(model, th + d, plate, fs_hz=FS, e_theta_rad=E_TH).s
            sm = estimate_optimal_accelerations(model, th - d, plate, fs_hz=FS, e_theta_rad=E_TH).s
            var += ((sp - sm) / (2 * h)) ** 2 * sig_th**2
    for k in range(3):
        d = np.zeros_like(plate)
        d[:, k] = 1e-3
        sp = estimate_optimal_accelerations(model, th, plate + d, fs_hz=FS, e_theta_rad=E_TH).s
        sm = estimate_optimal_accelerations(model, th, plate - d, fs_hz=FS, e_theta_rad=E_TH).s
        var += ((sp - sm) / 2e-3) ** 2 * sig_f[k] ** 2
    np.testing.assert_allclose(1.0 / est.weights, var, rtol=1e-5)
    # kinematic rows in the interior: the paper's closed form Δs_k² = 3 Δf_e⁴/8 Δθ² (Appendix B)
    np.testing.assert_allclose(1.0 / est.weights[5:-5, 3:], 3 * FS**4 / 8 * sig_th**2, rtol=1e-12)


def test_complex_step_matches_finite_differences(case):
    model, th, _, _ = case
    td = np.full_like(th, 0.7)

    def f(x):
        return compute_ankle_wrench(model, x, td, np.zeros_like(td))
    J = differentiate_complex_step(f, th)
    h = 1e-6
    for j in range(3):
        d = np.zeros_like(th)
        d[:, j] = h
        np.testing.assert_allclose(J[:, :, j], (f(th + d) - f(th - d)) / (2 * h), rtol=1e-6, atol=1e-6)


def test_operator_bands_equal_dense_matrix():
    def op(x):
        return differentiate_centred_second(x, fs_hz=FS, step=2)
    n = 25
    A = compute_operator_matrix(op, n)
    B = compute_operator_bands(op, n, reach=4)
    for t in range(n):
        for o in range(-4, 5):
            if 0 <= t + o < n:
                assert B[t, o + 4] == A[t, t + o]
    assert np.count_nonzero(A) == np.count_nonzero(B)


def test_solution_is_weighted_least_squares(case):
    """Eq. (10) by QR equals numpy's lstsq of W^1/2 U per sample, and the exact data give ~exact accelerations."""
    model, th, tdd, plate = case
    est = estimate_optimal_accelerations(model, th, plate, fs_hz=FS, e_theta_rad=E_TH)
    for tt in (0, 7, 20, 39):
        sw = np.sqrt(est.weights[tt])
        ref = np.linalg.lstsq(sw[:, None] * est.U[tt], sw * est.s[tt], rcond=None)[0]
        np.testing.assert_allclose(est.theta_ddot[tt], ref, rtol=1e-10, atol=1e-10)
    # exact plate, exact angles: the force rows determine the accelerations (P invertible here)
    inner = slice(3, -3)  # the one-sided edge stencils of δ are less accurate
    np.testing.assert_allclose(est.theta_ddot[inner], tdd[inner], atol=2e-3 * np.abs(tdd).max())
    # residual definition
    np.testing.assert_allclose(est.residuals, np.einsum("tmi,ti->tm", est.U, est.theta_ddot) - est.s, atol=1e-9)


@settings(max_examples=examples(15), deadline=None)
@given(scale=st.floats(0.01, 100.0))
def test_common_scaling_of_uncertainties_does_not_change_the_estimate(case, scale):
    model, th, _, plate = case
    noisy = plate + np.random.default_rng(3).normal(0, 2, plate.shape)
    a = estimate_optimal_accelerations(model, th, noisy, fs_hz=FS, e_theta_rad=E_TH, e_force=E_F)
    b = estimate_optimal_accelerations(model, th, noisy, fs_hz=FS, e_theta_rad=E_TH * scale,
                                       e_force=tuple(scale * np.array(E_F)))
    np.testing.assert_allclose(a.theta_ddot, b.theta_ddot, rtol=1e-8, atol=1e-8)


def test_any_subset_of_force_rows(case):
    model, th, tdd, plate = case
    no_mz = {"fx": plate[:, 0], "fy": plate[:, 1]}
    est = estimate_optimal_accelerations(model, th, no_mz, fs_hz=FS, e_theta_rad=E_TH, rows=("fx", "fy"))
    assert est.row_names == ("fx", "fy", "acc:joint1", "acc:joint2", "acc:joint3")
    assert est.U.shape == (th.shape[0], 5, 3)
    inner = slice(5, -5)
    assert np.abs(est.theta_ddot[inner] - tdd[inner]).max() < 0.05 * np.abs(tdd).max()
    only_mz = estimate_optimal_accelerations(model, th, plate, fs_hz=FS, e_theta_rad=E_TH, rows=("mz",))
    assert only_mz.weights.shape == (th.shape[0], 4)
    # TimeSeries inputs: rate from the time axis, plate channels by label
    from biodyn.timeseries import TimeSeries
    t = np.arange(th.shape[0]) / FS
    ts = estimate_optimal_accelerations(model, TimeSeries(t, th), TimeSeries(t, plate[:, :2], labels=("fx", "fy")),
                                        e_theta_rad=E_TH, rows=("fx", "fy"))
    np.testing.assert_allclose(ts.theta_ddot, est.theta_ddot, rtol=1e-9, atol=1e-9)
    kin = estimate_optimal_accelerations(model, th, {}, fs_hz=FS, e_theta_rad=E_TH, rows=())
    np.testing.assert_allclose(kin.theta_ddot, kin.theta_ddot_diff, atol=1e-9)
    with pytest.raises(MissingChannelError, match="needs f_x0 and f_y0"):
        estimate_optimal_accelerations(model, th, {"mz": plate[:, 2]}, fs_hz=FS, e_theta_rad=E_TH, rows=("mz",))


def test_zero_uncertainty_is_rank_deficient(case):
    model, th, _, plate = case
    with pytest.raises(RankDeficientError, match="e_theta_rad"):
        estimate_optimal_accelerations(model, th, plate, fs_hz=FS, e_theta_rad=0.0)
    # standing still, the f_x0 row has no θ-dependence: a perfect force sensor gives an infinite weight
    still = np.tile(th[:1], (th.shape[0], 1))
    plate_still = compute_ground_reaction(model, still, 0 * still, 0 * still)
    with pytest.raises(RankDeficientError, match="not finite at sample"):
        estimate_optimal_accelerations(model, still, plate_still, fs_hz=FS, e_theta_rad=E_TH,
                                       e_force=(0.0, 3.0, 3.0))


def _identity_chain(th, plate, sig_th, sig_f):
    N, n = th.shape
    S = np.eye(N * n).reshape(N, n, N * n)
    Sp = np.eye(N * 3).reshape(N, 3, N * 3)
    return MeasurementChain(S, np.full(N * n, sig_th**2), Sp, np.tile(np.asarray(sig_f) ** 2, N))


@pytest.mark.parametrize("weighting", ["diagonal", "full"])
def test_chain_covariance_equals_finite_difference_jacobian(case, weighting):
    """The linearised whole-chain covariance equals J Σ Jᵀ with J from finite differences of the estimator.

    The motion is quadratic in time, so centred differences (and the cubic-exact edge stencils) are exact, the
    data are consistent and the residual vanishes: the linearisation is then exact to first order.
    """
    model = case[0]
    t = np.arange(16) / FS  # 16 samples: 96 perturbed inputs, the edge stencils and 6 interior rows present
    th = np.array([-0.02, 0.03, np.pi + 0.4]) + np.array([0.05, -0.1, 2.0]) * t[:, None] \
        + 0.5 * np.array([0.3, -0.8, 9.0]) * t[:, None] ** 2
    td = np.array([0.05, -0.1, 2.0]) + np.array([0.3, -0.8, 9.0]) * t[:, None]
    plate = compute_ground_reaction(model, th, td, np.broadcast_to([0.3, -0.8, 9.0], th.shape))
    sig_th, sig_f = 1e-3, standard_uncertainty_from_resolution(np.array(E_F))
    chain = _identity_chain(th, plate, sig_th, sig_f)
    est = estimate_optimal_accelerations(model, th, plate, fs_hz=FS, e_theta_rad=E_TH, weighting=weighting,
                                         chain=chain)
    cov = propagate_acceleration_covariance(model, est, chain, fs_hz=FS)
    N = th.shape[0]
    Jz = np.zeros((N, 3, N * 3))
    h = 1e-6
    for z in range(N * 3):
        d = np.zeros(N * 3)
        d[z] = h
        d = d.reshape(N, 3)
        ap = estimate_optimal_accelerations(model, th + d, plate, fs_hz=FS, weighting=weighting, chain=chain)
        am = estimate_optimal_accelerations(model, th - d, plate, fs_hz=FS, weighting=weighting, chain=chain)
        Jz[:, :, z] = (ap.theta_ddot - am.theta_ddot) / (2 * h)
    Jy = np.zeros((N, 3, N * 3))
    for y in range(N * 3):
        d = np.zeros(N * 3)
        d[y] = 1e-4
        d = d.reshape(N, 3)
        ap = estimate_optimal_accelerations(model, th, plate + d, fs_hz=FS, weighting=weighting, chain=chain)
        am = estimate_optimal_accelerations(model, th, plate - d, fs_hz=FS, weighting=weighting, chain=chain)
        Jy[:, :, y] = (ap.theta_ddot - am.theta_ddot) / 2e-4
    ref = (np.einsum("tiz,tjz->tij", Jz, Jz) * sig_th**2
           + np.einsum("tiy,y,tjy->tij", Jy, np.tile(sig_f**2, N), Jy))
    np.testing.assert_allclose(cov, ref, rtol=2e-4, atol=1e-9 * np.abs(ref).max())
    if weighting == "full":
        Lc = np.linalg.cholesky(est.s_covariance[10])
        A = np.linalg.solve(Lc, est.U[10])
        b = np.linalg.solve(Lc, est.s[10])
        np.testing.assert_allclose(est.theta_ddot[10], np.linalg.lstsq(A, b, rcond=None)[0], rtol=1e-9)


def test_bad_input_is_named(case):
    model, th, _, plate = case
    with pytest.raises(UnitsError, match=r"theta must be in radians.*looks like degrees; convert with np\.deg2rad"):
        estimate_optimal_accelerations(model, np.rad2deg(th), plate, fs_hz=FS, e_theta_rad=E_TH)
    with pytest.raises(ShapeError, match=r"e_force must be the 3 resolutions.*found 2 value"):
        estimate_optimal_accelerations(model, th, plate, fs_hz=FS, e_theta_rad=E_TH, e_force=(1.0, 3.0))
    gap = th.copy()
    gap[7, 2] = np.nan
    with pytest.raises(DataGapError, match="theta is not finite at sample"):
        estimate_optimal_accelerations(model, gap, plate, fs_hz=FS, e_theta_rad=E_TH)
    with pytest.raises(ShapeError, match=r"plate must have shape \(40, 3\).*found \(30, 3\)"):
        estimate_optimal_accelerations(model, th, plate[:30], fs_hz=FS, e_theta_rad=E_TH)
