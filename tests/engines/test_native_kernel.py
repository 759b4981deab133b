"""The native kernel (biodyn.engines._native) against Pinocchio's Python API and the Python path (57-DOF model)."""
from __future__ import annotations

import numpy as np
import pytest

from biodyn.errors import ConfigError, RankDeficientError
from biodyn.estimation.optimal3d import estimate_optimal_accelerations_3d, plate_wrench_covariance
from biodyn.trial import Wrench


@pytest.fixture(scope="module")
def model57():
    from biodyn.engines import build_18seg

    return build_18seg(height_m=1.74, mass_kg=68.0)


def _random_states(m, rng, n):
    import pinocchio as pin

    q = np.array([pin.randomConfiguration(m, -np.ones(m.nq), np.ones(m.nq)) for _ in range(n)])
    return q, rng.normal(0.0, 2.0, (n, m.nv)), rng.normal(0.0, 10.0, (n, m.nv))


def _plates(t, rng):
    n = t.shape[0]
    return [Wrench(t, rng.normal([20.0, 380.0, 5.0], 40.0, (n, 3)), rng.normal(0.0, 3.0, (n, 3)),
                   rng.normal([0.1 * s, 0.0, 0.1 * s], 0.05, (n, 3)), applied_to=b)
            for s, b in ((1.0, "hindfoot_r"), (-1.0, "forefoot_l"))]


def test_kernel_model_equals_the_python_model(native_kernel, model57, rng):
    """The model copied into C++ gives Pinocchio's RNEA (random states, gravity, all 18 bodies) to 1e-12."""
    import pinocchio as pin

    from biodyn.engines._native import native_model_of, run_rnea

    m = model57.model
    nm, why = native_model_of(m)
    assert nm is not None, why
    q, v, a = _random_states(m, rng, 30)
    d = m.createData()
    ref = np.array([pin.rnea(m, d, q[k], v[k], a[k]) for k in range(q.shape[0])])
    np.testing.assert_allclose(run_rnea(nm, q, v, a), ref, rtol=0, atol=1e-12 * np.abs(ref).max())


@pytest.mark.parametrize("threads", [1, 2])
def test_kernel_equals_python_path_with_two_plates(native_kernel, model57, rng, threads):
    """Native and Python paths agree to 1e-10 (relative) on every output, random states, two plates, per-frame
    base covariance and per-frame acceleration uncertainties."""
    m = model57.model
    n = 25
    q, v, a = _random_states(m, rng, n)
    t = np.arange(n) / 100.0
    W = _plates(t, rng)
    cov = np.stack([plate_wrench_covariance(force_sigma_N=rng.uniform(0.2, 2.0, 3), moment_sigma_Nm=0.9,
                                            origin=rng.normal(0.0, 0.3, 3)) for _ in range(n)])
    sig = rng.uniform(0.1, 3.0, (n, m.nv))
    kw = dict(wrenches=W, sigma_a=sig, base_covariance=cov, time=t, num_threads=threads)
    nat = estimate_optimal_accelerations_3d(model57, q, v, a, backend="native", **kw)
    py = estimate_optimal_accelerations_3d(model57, q, v, a, backend="python", **kw)
    assert nat.diagnostics["kernel"] == "native" and py.diagnostics["kernel"].startswith("python")

    def close(x, y):
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-10 * np.abs(y).max())

    for f in ("a_optimal", "residual_before", "residual_after", "base_covariance"):
        close(getattr(nat, f), getattr(py, f))
    ni, pi = nat.inverse_dynamics, py.inverse_dynamics
    for f in ("tau", "residual_generalized", "residual_force_ground", "residual_moment_ground"):
        close(getattr(ni, f), getattr(pi, f))
    for name in pi.segment_torques:
        close(ni.segment_torques[name], pi.segment_torques[name])
        close(ni.joint_moments[name], pi.joint_moments[name])
    for k in ("residual_force_rms_N", "residual_moment_rms_Nm", "residual_force_peak_N", "residual_moment_peak_Nm",
              "residual_before_force_rms", "residual_before_moment_rms", "n_frames"):
        assert nat.diagnostics[k] == pytest.approx(py.diagnostics[k], rel=1e-10), k
    # the optimum lowers the residual (the plates are inconsistent with random kinematics)
    assert np.linalg.norm(nat.residual_after) < np.linalg.norm(nat.residual_before)


def test_kernel_builds_the_plate_covariance_like_the_python_path(native_kernel, model57, rng):
    """plate_covariances= (needs the base Jacobian, built from q on the native path) gives the same Σ_b and result."""
    m = model57.model
    n = 12
    q, v, a = _random_states(m, rng, n)
    t = np.arange(n) / 100.0
    W = _plates(t, rng)
    pc = [plate_wrench_covariance(force_sigma_N=[0.3, 0.9, 0.3], moment_sigma_Nm=0.9, origin=w.point) for w in W]
    kw = dict(wrenches=W, sigma_a=np.full(m.nv, 0.7), plate_covariances=pc)
    nat = estimate_optimal_accelerations_3d(model57, q, v, a, backend="native", **kw)
    py = estimate_optimal_accelerations_3d(model57, q, v, a, backend="python", **kw)
    np.testing.assert_allclose(nat.base_covariance, py.base_covariance, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(nat.a_optimal, py.a_optimal, rtol=0, atol=1e-10 * np.abs(py.a_optimal).max())


def test_kernel_refuses_what_it_does_not_handle(native_kernel, model57, rng):
    """Singular 6×6 systems raise like the Python path; infinite sigma_a or other joint types use the Python path,
    and backend='native' then says why."""
    import pinocchio as pin

    m = model57.model
    q, v, a = _random_states(m, rng, 4)
    sig = np.zeros(m.nv)
    sig[:2] = 1.0  # exact plates and only two uncertain accelerations
    with pytest.raises(RankDeficientError, match="singular at frame 0"):
        estimate_optimal_accelerations_3d(model57, q, v, a, sigma_a=sig, base_covariance=np.zeros((6, 6)),
                                          backend="native")
    sig = np.full(m.nv, 0.5)
    sig[10] = np.inf
    res = estimate_optimal_accelerations_3d(model57, q, v, a, sigma_a=sig, base_covariance=np.eye(6))
    assert res.diagnostics["kernel"] == "python (some sigma_a are infinite (dense normal equations))"
    with pytest.raises(ConfigError, match="backend='native' is not available here: some sigma_a are infinite"):
        estimate_optimal_accelerations_3d(model57, q, v, a, sigma_a=sig, base_covariance=np.eye(6), backend="native")
    rev = pin.Model()
    j = rev.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "base")
    rev.appendBodyToJoint(j, pin.Inertia.Random(), pin.SE3.Identity())
    k = rev.addJoint(j, pin.JointModelRX(), pin.SE3.Random(), "hinge")
    rev.appendBodyToJoint(k, pin.Inertia.Random(), pin.SE3.Identity())
    qr = np.array([pin.randomConfiguration(rev, -np.ones(rev.nq), np.ones(rev.nq)) for _ in range(3)])
    vr = rng.normal(size=(3, rev.nv))
    res = estimate_optimal_accelerations_3d(rev, qr, vr, vr, sigma_a=np.ones(rev.nv), base_covariance=np.eye(6))
    assert "spherical joints only" in res.diagnostics["kernel"] and "JointModelRX" in res.diagnostics["kernel"]


def test_rebuild_is_a_no_op_while_the_libraries_match_the_source(native_kernel):
    """``python -m biodyn.engines._native.build`` reads the hash compiled into each library: built from this
    kernel.cpp, nothing is recompiled (the libraries keep their modification times)."""
    from biodyn.engines._native import build

    libs = [build.HERE / name for _, name in build.kernel_variants()]
    assert all(build._built_hash(p) == build.source_hash() for p in libs)
    before = [p.stat().st_mtime_ns for p in libs]
    assert build.build_kernel(quiet=True) == build.KERNEL_LIBRARY
    assert [p.stat().st_mtime_ns for p in libs] == before
