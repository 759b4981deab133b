"""Planar inverse dynamics: top-down, bottom-up and optimal agree on exact data; Pinocchio agreement."""
import numpy as np
import pytest

from biodyn.dynamics.planar import (
    compute_inverse_dynamics_bottom_up,
    compute_inverse_dynamics_optimal,
    compute_inverse_dynamics_top_down,
)
from biodyn.estimation.planar_optimal import estimate_optimal_accelerations
from biodyn.models.planar import (
    build_pinocchio_planar_model,
    FootSegment,
    PlanarChainModel,
    compute_ankle_wrench,
    compute_plate_from_ankle_wrench,
)


def model_n(n, rng):
    return PlanarChainModel(lengths=rng.uniform(0.3, 0.9, n), masses=rng.uniform(5, 30, n),
                            com_distances=rng.uniform(0.1, 0.4, n), inertias=rng.uniform(0.1, 2, n),
                            foot=FootSegment(0.07, 0.1, 0.05, 2.0), gravity=9.81)


@pytest.mark.parametrize("n", [1, 3, 5])
def test_top_down_equals_pinocchio_rnea(rng, n):
    import pinocchio as pin

    model = model_n(n, rng)
    pm = build_pinocchio_planar_model(model)
    data = pm.createData()
    q, v, a = rng.normal(size=(5, n)), rng.normal(size=(5, n)), 5 * rng.normal(size=(5, n))
    td = compute_inverse_dynamics_top_down(model, q, v, a)
    for k in range(5):
        np.testing.assert_allclose(td.joint_moment[k], pin.rnea(pm, data, q[k], v[k], a[k]), atol=1e-10)
    np.testing.assert_allclose(td.joint_wrench[:, 0], compute_ankle_wrench(model, q, v, a), atol=1e-10)


def smooth_motion(n, fs=100.0, dur=3.0):
    t = np.arange(0.0, dur, 1 / fs)
    w = 2 * np.pi * np.array([0.5, 0.8, 1.1, 0.6, 0.9])[:n]
    A = np.array([0.05, 0.1, 1.0, 0.2, 0.3])[:n]
    th = A * np.sin(w * t[:, None]) + np.array([0.02, -0.05, np.pi, 0.1, 0.2])[:n]
    return t, th, A * w * np.cos(w * t[:, None]), -A * w**2 * np.sin(w * t[:, None])


@pytest.mark.parametrize("n", [2, 3])
def test_three_methods_agree_on_exact_data(rng, n):
    model = model_n(n, rng)
    _, th, td, tdd = smooth_motion(n)
    plate = compute_plate_from_ankle_wrench(model, compute_ankle_wrench(model, th, td, tdd))
    pid = compute_inverse_dynamics_top_down(model, th, td, tdd)
    bu = compute_inverse_dynamics_bottom_up(model, th, td, tdd, plate)
    np.testing.assert_allclose(bu.joint_wrench, pid.joint_wrench, atol=1e-9)
    assert np.abs(bu.top_residual).max() < 1e-9
    assert np.abs(pid.top_residual).max() == 0.0
    # optimal with exact plate: force rows dominate -> WLS accelerations match the true ones closely
    est = estimate_optimal_accelerations(model, th, plate, fs_hz=100.0, e_theta_rad=np.pi / 180)
    opt = compute_inverse_dynamics_optimal(model, th, td, est)
    inner = slice(5, -5)
    np.testing.assert_allclose(opt.joint_moment[inner], pid.joint_moment[inner], atol=0.05 * n)
    # the residual of bottom-up with the optimal accelerations is tiny compared to the moments
    bu_opt = compute_inverse_dynamics_bottom_up(model, th, td, est.theta_ddot, plate)
    assert np.abs(bu_opt.top_residual[inner, 2]).max() < 1e-2 * np.abs(pid.joint_moment).max()


def test_bottom_up_residual_equals_top_segment_defect(rng):
    """With wrong accelerations, the bottom-up residual equals (plate - predicted plate) moved to O_n."""
    model = model_n(1, rng)
    _, th, td, tdd = smooth_motion(1)
    plate = compute_plate_from_ankle_wrench(model, compute_ankle_wrench(model, th, td, tdd))
    bad = tdd + 0.5
    bu = compute_inverse_dynamics_bottom_up(model, th, td, bad, plate)
    # n = 1: residual force = φ_1(measured) - φ_1(bad); moment about O_1 (= O_n)
    diff = compute_ankle_wrench(model, th, td, tdd) - compute_ankle_wrench(model, th, td, bad)
    np.testing.assert_allclose(bu.top_residual, diff, atol=1e-9)
