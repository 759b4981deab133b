"""Inverse kinematics by Newton steps with the exact Hessian (issue 15, part 1): the Hessian against finite
differences along ``integrate``, first-order optimality at the solution, an independent solver (scipy's
``least_squares``) on the same problem, and the native kernel equal to the Python path."""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from biodyn.kinematics.ik import _MarkerKinematics, marker_table, solve_ik
from biodyn.timeseries import TimeSeries

from _biped3d import SEGMENTS, build_biped


@pytest.fixture(scope="module")
def biped():
    return build_biped()


def _noisy_trial(model, n=8, seed=3, noise=0.01):
    """Markers on every segment of the biped along a smooth path, with ``noise`` [m] so the residual is large
    (the regime where Gauss–Newton converges slowly and the second-order term matters)."""
    rng = np.random.default_rng(seed)
    ms = {f"{name}_m{i}": (name, rng.uniform(-0.08, 0.08, size=3) + [0.0, 0.0, -0.1])
          for name, *_ in SEGMENTS for i in range(3)}
    q0 = pin.neutral(model)
    q0[:3] = [0.2, 0.1, 0.95]
    c = rng.normal(scale=0.4, size=model.nv)
    Q = [pin.integrate(model, q0, c * k / n) for k in range(n)]
    d = model.createData()
    Y = np.empty((n, len(ms), 3))
    for k, q in enumerate(Q):
        pin.framesForwardKinematics(model, d, q)
        for i, (body, p) in enumerate(ms.values()):
            Y[k, i] = d.oMf[model.getFrameId(body, pin.FrameType.BODY)].act(p)
    Y += rng.normal(scale=noise, size=Y.shape)
    return ms, TimeSeries(np.arange(n) / 100.0, Y, labels=tuple(ms), unit="m")


def _cost(model, mk, y, w, q, prior):
    p = mk.positions(q, False)[0]
    d = np.sqrt(prior) * pin.difference(model, pin.neutral(model), q)
    return float(np.sum(w[:, None] * (p - y) ** 2) + d @ d)


def test_newton_hessian_equals_finite_differences_along_integrate(biped):
    """``JᵀWJ + S`` = the second derivative of the marker cost in q ⊕ δ (prior off: its Gauss–Newton part only)."""
    ms, mkr = _noisy_trial(biped, n=1, noise=0.03)
    names = mkr.labels
    mk = _MarkerKinematics(biped, marker_table(ms), names)
    y = mkr.values[0]
    w = np.linspace(0.5, 2.0, len(names))
    q = pin.integrate(biped, pin.neutral(biped), np.full(biped.nv, 0.1))
    p, Jp, A = mk.positions(q, True)
    r = w[:, None] * (p - y)
    H = np.einsum("m,mka,mkb->ab", w, Jp, Jp) + mk.residual_hessian(Jp, A, r)
    h, nv = 1e-4, biped.nv
    E = np.eye(nv) * h
    zero = np.zeros(nv)
    Hfd = np.empty((nv, nv))
    for a in range(nv):
        for b in range(a, nv):
            f = [0.5 * _cost(biped, mk, y, w, pin.integrate(biped, q, sa * E[a] + sb * E[b]), zero)
                 for sa, sb in ((1, 1), (1, -1), (-1, 1), (-1, -1))]
            Hfd[a, b] = Hfd[b, a] = (f[0] - f[1] - f[2] + f[3]) / (4 * h * h)
    gn = np.einsum("m,mka,mkb->ab", w, Jp, Jp)
    assert np.abs(gn - Hfd).max() > 1e-3  # the second-order term is not negligible here
    np.testing.assert_allclose(H, Hfd, atol=1e-6 * np.abs(Hfd).max())


@pytest.mark.parametrize("backend", ["python", "native"])
def test_solution_is_a_stationary_point_and_equals_scipy_least_squares(biped, backend, native_kernel):
    from scipy.optimize import least_squares

    ms, mkr = _noisy_trial(biped, n=4)  # 4 frames, each from the previous one's solution
    res = solve_ik(biped, mkr, ms, prior_weight=1e-4, backend=backend)
    names = res.marker_names
    mk = _MarkerKinematics(biped, marker_table(ms), names)
    prior = np.r_[np.zeros(6), np.full(biped.nv - 6, 1e-4)]
    assert res.iterations.max() <= 20
    for k in range(mkr.n_samples):
        q = res.q[k]
        y = mkr.values[k]

        def resid(dv):
            qq = pin.integrate(biped, q, dv)
            return np.concatenate([(mk.positions(qq, False)[0] - y).ravel(),
                                   np.sqrt(prior) * pin.difference(biped, pin.neutral(biped), qq)])

        # scipy's trust-region solver from a start 3° / 3 cm away ends where biodyn ended
        start = np.random.default_rng(k).normal(scale=0.05, size=biped.nv)
        sol = least_squares(resid, start, xtol=1e-15, ftol=1e-15, gtol=1e-15, method="lm")
        assert np.degrees(np.abs(sol.x[3:]).max()) < 1e-3 and np.abs(sol.x[:3]).max() < 1e-5
        # first-order optimality: the gradient in the tangent space vanishes
        dv = np.eye(biped.nv) * 1e-7
        grad = [(resid(dv[i]) @ resid(dv[i]) - resid(-dv[i]) @ resid(-dv[i])) / 4e-7 for i in range(biped.nv)]
        assert np.abs(grad).max() < 1e-8


def test_native_kernel_equals_python_path(biped, native_kernel):
    ms, mkr = _noisy_trial(biped, n=12)
    vals = mkr.values.copy()
    vals[3:6, 0] = np.nan  # a gap
    vals[7, :] = np.nan  # a frame with no marker: keeps the previous configuration
    mkr = mkr.with_values(vals)
    a = solve_ik(biped, mkr, ms, prior_weight=1e-4, backend="native")
    b = solve_ik(biped, mkr, ms, prior_weight=1e-4, backend="python")
    d = np.array([pin.difference(biped, x, y) for x, y in zip(a.q, b.q)])
    assert np.abs(d).max() < 1e-7  # the stop tolerance: the two differ in round-off only
    np.testing.assert_array_equal(np.isnan(a.marker_errors), np.isnan(b.marker_errors))
    np.testing.assert_allclose(a.marker_errors, b.marker_errors, atol=1e-9)
    np.testing.assert_array_equal(a.iterations, b.iterations)
    np.testing.assert_array_equal(a.q[7], a.q[6])
    assert np.isnan(a.sigma_q[7]).all() and np.isnan(b.sigma_q[7]).all()
    np.testing.assert_allclose(a.sigma_q, b.sigma_q, rtol=1e-6)


def test_native_backend_refused_where_the_kernel_does_not_apply(biped, native_kernel):
    from biodyn.errors import ConfigError

    ms, mkr = _noisy_trial(biped, n=2)
    with pytest.raises(ConfigError, match="backend must be"):
        solve_ik(biped, mkr, ms, backend="fast")
    # a revolute joint: the kernel handles a free-flyer root with spherical joints only
    arm = pin.Model()
    root = arm.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root")
    elbow = arm.addJoint(root, pin.JointModelRZ(), pin.SE3(np.eye(3), np.array([0.3, 0.0, 0.0])), "elbow")
    for j in (root, elbow):
        arm.appendBodyToJoint(j, pin.Inertia.Random(), pin.SE3.Identity())
        arm.addFrame(pin.Frame(arm.names[j], j, pin.SE3.Identity(), pin.FrameType.BODY))
    mset = {"r0": ("root", [0.0, 0.1, 0.0]), "r1": ("root", [0.1, 0.0, 0.0]), "r2": ("root", [0.0, 0.0, 0.1]),
            "e0": ("elbow", [0.2, 0.0, 0.0])}
    y = TimeSeries([0.0], np.array([[[0.0, 0.1, 0.0], [0.1, 0.0, 0.0], [0.0, 0.0, 0.1], [0.5, 0.0, 0.0]]]),
                   labels=tuple(mset), unit="m")
    with pytest.raises(ConfigError, match="spherical joints only"):
        solve_ik(arm, y, mset, backend="native")
    r = solve_ik(arm, y, mset)  # auto: the Python path
    assert r.max_m < 1e-9


@pytest.mark.slow
@pytest.mark.data
def test_subject01_walk1_native_equals_python_and_is_converged(shared_data, native_kernel):
    """The 18-segment model on OpenSim's subject01_walk1 (41 markers, 151 frames, 20 mm RMS residual)."""
    from biodyn.pipeline._id_models import load_model
    from biodyn.pipeline._id_read import _read_markers, detect_lab_up, lab_to_model_rotation, rotate_markers
    from biodyn.reproduce.gait_18seg import read_subject

    folder = shared_data / "opensim_subject01_walk1"
    h, m = read_subject(folder / "gait2354" / "subject01_Setup_Scale.xml")
    lm = load_model("18seg", height_m=h, mass_kg=m, static=folder / "experimental" / "subject01_static.trc")
    mk = _read_markers(folder / "experimental" / "subject01_walk1.trc")
    model = lm.engine.model
    mk = rotate_markers(mk, lab_to_model_rotation(detect_lab_up(markers=mk), model_up=-np.asarray(model.gravity.linear)))
    sub = lm.markerset.subset([n for n in lm.markerset.names if n in mk.labels])
    mk = mk.slice_time(0.5, 1.0)
    a = solve_ik(lm.engine, mk, sub, prior_weight=1e-4, backend="native")
    b = solve_ik(lm.engine, mk, sub, prior_weight=1e-4, backend="python")
    d = np.array([pin.difference(model, x, y) for x, y in zip(a.q, b.q)])
    assert np.degrees(np.abs(d[:, 3:]).max()) < 1e-3 and np.abs(d[:, :3]).max() < 1e-6
    assert abs(a.rms_m - b.rms_m) < 1e-9
    assert 0.015 < a.rms_m < 0.025
    assert a.iterations[1:].max() <= 20
    # tighter tolerance moves nothing by more than 0.001° / 1 µm: converged at the stated tolerance
    c = solve_ik(lm.engine, mk, sub, prior_weight=1e-4, backend="native", tol=1e-10, max_iter=200)
    d = np.array([pin.difference(model, x, y) for x, y in zip(a.q, c.q)])
    assert np.degrees(np.abs(d[:, 3:]).max()) < 1e-3 and np.abs(d[:, :3]).max() < 1e-6


@pytest.mark.slow
@pytest.mark.data
def test_biodyn_id_18seg_outputs_are_bit_identical_between_runs(shared_data, tmp_path, native_kernel):
    """Issue 15 part 5: the same command twice (IK in the native kernel, optimal ID) writes the same bytes."""
    from biodyn.cli import main

    d = shared_data / "opensim_subject01_walk1" / "experimental"
    for k in (1, 2):
        main(["id", "--model", "18seg", "--markers", str(d / "subject01_walk1.trc"), "--static",
              str(d / "subject01_static.trc"), "--grf", str(d / "subject01_walk1_grf.mot"), "--height", "1.8",
              "--mass", "72.6", "--method", "optimal", "--t0", "0.5", "--t1", "1.0", "--out", str(tmp_path / f"r{k}"),
              "--quiet"])
    for f in ("inverse_dynamics.sto", "kinematics_q.sto", "results.json", "id_arrays.npz"):
        assert (tmp_path / "r1" / f).read_bytes() == (tmp_path / "r2" / f).read_bytes(), f
