"""PinocchioEngine on the 18-segment model: identities between algorithms, finite differences on the manifold,
external-wrench equivalences and metamorphic checks (rotated lab frame, supporting ground wrench)."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from biodyn.engines import Engine, ExternalWrench
from biodyn.errors import ConfigError, DataGapError, NonUnitQuaternionError, ShapeError
from biodyn.models import standing_configuration
from biodyn.engines import build_18seg

from _biped3d import _quaternions
from biodyn.trial import Wrench
from _tiers import examples

MASS, HEIGHT = 85.0, 1.82


@pytest.fixture(scope="module")
def eng():
    return build_18seg(height_m=HEIGHT, mass_kg=MASS)


def _state(eng, rng):
    q = eng.random_configuration(rng)
    return q, rng.normal(size=eng.nv), rng.normal(size=eng.nv)


def _rel(a, b):
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-300))


def test_is_an_engine(eng):
    assert isinstance(eng, Engine)
    assert (eng.nq, eng.nv) == (75, 57)
    assert len(eng.coordinate_names) == 57 and len(set(eng.coordinate_names)) == 57
    assert eng.coordinate_names[:6] == ("pelvis_tx", "pelvis_ty", "pelvis_tz", "pelvis_rx", "pelvis_ry", "pelvis_rz")
    assert len(eng.body_names) == 18


def test_total_mass_is_subject_mass(eng):
    assert eng.total_mass == pytest.approx(MASS, rel=1e-13)


def test_rnea_aba_round_trip(eng, rng):
    for _ in range(5):
        q, v, a = _state(eng, rng)
        tau = eng.inverse_dynamics(q, v, a)
        assert _rel(eng.forward_dynamics(q, v, tau), a) < 1e-10
        assert _rel(eng.inverse_dynamics(q, v, eng.forward_dynamics(q, v, tau)), tau) < 1e-10


def test_mass_matrix_is_finite_difference_of_rnea_in_a(eng, rng):
    q, v, a = _state(eng, rng)
    M = eng.mass_matrix(q)
    assert np.array_equal(M, M.T)
    tau0 = eng.inverse_dynamics(q, v, a)
    E = np.eye(eng.nv)
    Mfd = np.column_stack([eng.inverse_dynamics(q, v, a + E[k]) - tau0 for k in range(eng.nv)])
    assert _rel(Mfd, M) < 1e-10
    assert np.all(np.linalg.eigvalsh(M) > 0)
    assert _rel(eng.inverse_mass_matrix(q) @ M, np.eye(eng.nv)) < 1e-9


def test_bias_and_gravity_are_rnea_at_zero(eng, rng):
    q, v, _ = _state(eng, rng)
    z = np.zeros(eng.nv)
    assert _rel(eng.bias_forces(q, v), eng.inverse_dynamics(q, v, z)) < 1e-13
    assert _rel(eng.gravity_forces(q), eng.inverse_dynamics(q, z, z)) < 1e-13


def _fd_q(fun, eng, q, h=1e-6):
    """Central differences on the manifold: column k = d fun(integrate(q, ε e_k)) / dε."""
    E = np.eye(eng.nv)
    return np.column_stack([(fun(eng.integrate(q, h * E[k])) - fun(eng.integrate(q, -h * E[k]))) / (2 * h)
                            for k in range(eng.nv)])


def _fd_v(fun, v, h=1e-6):
    E = np.eye(v.size)
    return np.column_stack([(fun(v + h * E[k]) - fun(v - h * E[k])) / (2 * h) for k in range(v.size)])


def test_rnea_derivatives_vs_finite_differences(eng, rng):
    q, v, a = _state(eng, rng)
    dq, dv, M = eng.rnea_derivatives(q, v, a)
    assert _rel(dq, _fd_q(lambda x: eng.inverse_dynamics(x, v, a), eng, q)) < 1e-7
    assert _rel(dv, _fd_v(lambda x: eng.inverse_dynamics(q, x, a), v)) < 1e-7
    assert _rel(M, eng.mass_matrix(q)) < 1e-13


def test_aba_derivatives_vs_finite_differences(eng, rng):
    q, v, _ = _state(eng, rng)
    tau = eng.inverse_dynamics(q, v, rng.normal(size=eng.nv))
    dq, dv, Minv = eng.aba_derivatives(q, v, tau)
    assert _rel(dq, _fd_q(lambda x: eng.forward_dynamics(x, v, tau), eng, q)) < 1e-6
    assert _rel(dv, _fd_v(lambda x: eng.forward_dynamics(q, x, tau), v)) < 1e-6
    assert _rel(Minv @ eng.mass_matrix(q), np.eye(eng.nv)) < 1e-9


def test_integrate_difference_inverse(eng, rng):
    q0, q1 = eng.random_configuration(rng), eng.random_configuration(rng)
    d = eng.difference(q0, q1)
    assert np.allclose(eng.difference(eng.integrate(q0, d), q1), 0.0, atol=1e-12)


@settings(max_examples=examples(25), deadline=None)
@given(seed=st.integers(0, 2 ** 31 - 1), body=st.sampled_from(["hindfoot_r", "hand_l", "head", "pelvis"]),
       frame=st.sampled_from(["torso", "forefoot_l", "arm_r"]))
def test_external_wrench_equivalent_forms(eng, seed, body, frame):
    """A pure force f at point p equals (f, (p − o) × f) about o, in ground or in any body frame."""
    rng = np.random.default_rng(seed)
    q, v, a = _state(eng, rng)
    f, p, o = rng.normal(size=3) * 300, rng.normal(size=3), rng.normal(size=3)
    tau_ref = eng.inverse_dynamics(q, v, a, external=[ExternalWrench(body, f, np.zeros(3), p)])
    about_o = ExternalWrench(body, f, np.cross(p - o, f), o)
    R, t = eng.body_placement(q, frame)
    in_frame = ExternalWrench(body, R.T @ f, R.T @ np.cross(p - o, f), R.T @ (o - t), expressed_in=frame,
                              point_expressed_in=frame)
    mixed = ExternalWrench(body, R.T @ f, np.zeros(3), p, expressed_in=frame, point_expressed_in="ground")
    for w in (about_o, in_frame, mixed):
        assert _rel(eng.inverse_dynamics(q, v, a, external=[w]), tau_ref) < 1e-11
    # forward dynamics sees the same load
    assert _rel(eng.forward_dynamics(q, v, tau_ref, external=[in_frame]), a) < 1e-9


def test_external_force_is_minus_point_jacobian_transpose(eng, rng):
    q, v, a = _state(eng, rng)
    r = np.array([0.05, -0.02, 0.03])
    pos, J = eng.point_jacobians(q, ["shank_l"], [r])
    f = rng.normal(size=3) * 100
    tau = eng.inverse_dynamics(q, v, a, external=[ExternalWrench("shank_l", f, point=pos[0])])
    assert _rel(tau, eng.inverse_dynamics(q, v, a) - J[0].T @ f) < 1e-12


def test_static_pose_with_exact_ground_wrench_has_zero_pelvis_residual(eng, rng):
    for q in (standing_configuration(eng.spec), eng.random_configuration(rng)):
        z = np.zeros(eng.nv)
        weight = eng.total_mass * eng.gravity
        support = ExternalWrench("hindfoot_r", -weight, np.zeros(3), eng.centre_of_mass(q))
        tau = eng.inverse_dynamics(q, z, z, external=[support])
        assert np.abs(tau[:6]).max() < 1e-10 * np.linalg.norm(weight)
        # without the support the pelvis residual carries the whole weight
        assert np.linalg.norm(eng.inverse_dynamics(q, z, z)[:3]) == pytest.approx(np.linalg.norm(weight), rel=1e-12)


def test_rotating_the_lab_frame_leaves_generalized_forces_unchanged(eng, rng):
    Rl = Rotation.random(random_state=7).as_matrix()
    eng_rot = eng.with_gravity(Rl @ eng.gravity)
    for _ in range(3):
        q, v, a = _state(eng, rng)
        q2 = q.copy()
        q2[:3] = Rl @ q[:3]
        q2[3:7] = (Rotation.from_matrix(Rl) * Rotation.from_quat(q[3:7])).as_quat()
        f, p = rng.normal(size=3) * 200, rng.normal(size=3)
        w = ExternalWrench("forefoot_r", f, rng.normal(size=3) * 10, p)
        w2 = ExternalWrench("forefoot_r", Rl @ f, Rl @ w.moment, Rl @ p)
        tau = eng.inverse_dynamics(q, v, a, external=[w])
        assert _rel(eng_rot.inverse_dynamics(q2, v, a, external=[w2]), tau) < 1e-11
        assert _rel(eng_rot.mass_matrix(q2), eng.mass_matrix(q)) < 1e-12


def test_batch_inverse_dynamics_matches_per_frame(eng, rng):
    N = 20
    Q = np.array([eng.random_configuration(rng) for _ in range(N)])
    V, A = rng.normal(size=(N, eng.nv)), rng.normal(size=(N, eng.nv))
    T = eng.inverse_dynamics_batch(Q, V, A)
    for n in (0, 7, N - 1):
        assert _rel(T[n], eng.inverse_dynamics(Q[n], V[n], A[n])) < 1e-13
    F, Mo, P = rng.normal(size=(N, 3)) * 100, rng.normal(size=(N, 3)), rng.normal(size=(N, 3))
    F[3] = np.nan  # a gap: zero wrench in that frame
    plate = Wrench(np.arange(N) * 0.01, F, Mo, P, applied_to="hindfoot_l")
    local = Wrench(np.arange(N) * 0.01, F, Mo, P, applied_to="hand_r", expressed_in="torso",
                   point_expressed_in="hand_r")
    Te = eng.inverse_dynamics_batch(Q, V, A, external=[plate, local])
    for n in (0, 3, 11):
        ok = np.all(np.isfinite(F[n]))
        ws = [ExternalWrench("hindfoot_l", F[n], Mo[n], P[n]),
              ExternalWrench("hand_r", F[n], Mo[n], P[n], expressed_in="torso", point_expressed_in="hand_r")]
        expect = eng.inverse_dynamics(Q[n], V[n], A[n], external=ws if ok else [])
        assert _rel(Te[n], expect) < 1e-12
    assert _rel(eng.forward_dynamics_batch(Q, V, T), A) < 1e-9


def test_point_and_com_jacobians_vs_finite_differences(eng, rng):
    q = eng.random_configuration(rng)
    bodies = ["hand_r", "forefoot_l", "pelvis"]
    pts = rng.normal(size=(3, 3)) * 0.1
    pos, J = eng.point_jacobians(q, bodies, pts)
    assert np.allclose(pos, eng.point_positions(q, bodies, pts), atol=1e-14)
    Jfd = _fd_q(lambda x: eng.point_positions(x, bodies, pts).ravel(), eng, q).reshape(3, 3, eng.nv)
    assert _rel(J, Jfd) < 1e-8
    Jc = eng.centre_of_mass_jacobian(q)
    assert _rel(Jc, _fd_q(eng.centre_of_mass, eng, q)) < 1e-8
    # the body Jacobian (local_world_aligned) is the point Jacobian of the body origin
    Jb = eng.body_jacobian(q, "hand_r")
    _, Jo = eng.point_jacobians(q, ["hand_r"], [np.zeros(3)])
    assert _rel(Jb[:3], Jo[0]) < 1e-13


def test_centre_of_mass_is_mass_weighted_segment_cms(eng, rng):
    q = eng.random_configuration(rng)
    spec = eng.spec
    R, p = eng.body_placements(q)
    cms = np.array([p[i] + R[i] @ np.asarray(spec.segment(b).com) for i, b in enumerate(eng.body_names)])
    masses = np.array([spec.segment(b).mass for b in eng.body_names])
    assert np.allclose(eng.centre_of_mass(q), masses @ cms / masses.sum(), atol=1e-13)


def test_copy_has_its_own_workspace(eng, rng):
    q, v, a = _state(eng, rng)
    other = eng.copy()
    assert other.model is eng.model and other.data is not eng.data
    assert np.array_equal(other.inverse_dynamics(q, v, a), eng.inverse_dynamics(q, v, a))


def test_bad_input_names_the_problem(eng):
    with pytest.raises(ShapeError, match=r"q must have shape \(nq,\)=\(75,\).*did you pass v"):
        eng.inverse_dynamics(np.zeros(57), np.zeros(57), np.zeros(57))
    with pytest.raises(ConfigError, match="body 'femur_r' is not in model"):
        eng.inverse_dynamics(eng.neutral(), np.zeros(57), np.zeros(57),
                             external=[ExternalWrench("femur_r", np.ones(3))])
    with pytest.raises(ShapeError, match=r"Q must have shape \(N, 75\)"):
        eng.inverse_dynamics_batch(np.zeros((3, 57)), np.zeros((3, 57)), np.zeros((3, 57)))
    v = np.zeros(57)
    v[[4, 9]] = np.nan
    with pytest.raises(DataGapError, match=r"v has NaN/Inf at index \[4, 9\].*fill_gaps"):
        eng.inverse_dynamics(eng.neutral(), v, np.zeros(57))
    with pytest.raises(DataGapError, match=r"tau has NaN/Inf at index \[0\]"):
        eng.forward_dynamics(eng.neutral(), np.zeros(57), np.r_[np.inf, np.zeros(56)])
    with pytest.raises(ShapeError, match=r"ExternalWrench on 'pelvis': force must be 3 numbers"):
        eng.inverse_dynamics(eng.neutral(), np.zeros(57), np.zeros(57), external=[ExternalWrench("pelvis", np.ones(2))])
    with pytest.raises(DataGapError, match=r"ExternalWrench on 'pelvis': point is not finite"):
        eng.inverse_dynamics(eng.neutral(), np.zeros(57), np.zeros(57),
                             external=[ExternalWrench("pelvis", np.ones(3), point=np.full(3, np.nan))])
    with pytest.raises(ShapeError, match=r"points must have shape \(M, 3\) with M = len\(bodies\) = 2"):
        eng.point_positions(eng.neutral(), ["pelvis", "torso"], [np.zeros(3)])
    with pytest.raises(ShapeError, match=r"q must be a numeric array"):
        eng.mass_matrix("abc")
    with pytest.raises(ShapeError, match=r"gravity must be 3 finite numbers"):
        eng.with_gravity([0.0, -9.81])


def test_capabilities(eng):
    from biodyn.engines import Engine

    assert isinstance(eng, Engine)
    assert eng.has("floating_base") and eng.has("free_flyer_base") and eng.has("body_frame_loads")
    assert eng.require("floating_base", "free_flyer_base") is eng


def test_batch_kinematics_match_pinocchio(eng, rng):
    N = 7
    Q = np.array([eng.random_configuration(rng) for _ in range(N)])
    R, p = eng.body_placements_batch(Q)
    for n in (0, N - 1):
        Rn, pn = eng.body_placements(Q[n])
        assert np.allclose(R[n], Rn, atol=1e-14) and np.allclose(p[n], pn, atol=1e-14)
    bodies, pts = ["hand_l", "forefoot_r", "head"], rng.normal(size=(3, 3)) * 0.1
    P = eng.point_positions_batch(Q, bodies, pts)
    assert np.allclose(P[3], eng.point_positions(Q[3], bodies, pts), atol=1e-14)
    F = rng.normal(size=(N, 3)) * 50
    w = Wrench(np.arange(N) * 0.01, F, np.zeros((N, 3)), P[:, 1], applied_to="forefoot_r")
    G = eng.external_generalized_forces_batch(Q, [w])
    _, J = eng.point_jacobians(Q[2], ["forefoot_r"], [pts[1]])
    assert _rel(G[2], J[0].T @ F[2]) < 1e-12


def test_model_without_body_frames_names_bodies_after_joints(rng):
    import pinocchio as pin

    from biodyn.engines import PinocchioEngine

    m = pin.Model()
    j1 = m.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "ankle")
    m.appendBodyToJoint(j1, pin.Inertia(30.0, np.array([0, 0.5, 0]), np.diag([1.0, 1.0, 2.0])), pin.SE3.Identity())
    j2 = m.addJoint(j1, pin.JointModelRZ(), pin.SE3(np.eye(3), np.array([0, 0.9, 0])), "hip")
    m.appendBodyToJoint(j2, pin.Inertia(40.0, np.array([0, 0.3, 0]), np.diag([1.0, 1.0, 1.5])), pin.SE3.Identity())
    eng = PinocchioEngine(m)
    assert eng.body_names == ("ankle", "hip") and eng.coordinate_names == ("ankle", "hip")
    q, v, a = rng.normal(size=2), rng.normal(size=2), rng.normal(size=2)
    f, r = rng.normal(size=3) * 100, np.array([0.1, 0.4, 0.0])
    pos, J = eng.point_jacobians(q, ["hip"], [r])
    tau = eng.inverse_dynamics(q, v, a, external=[ExternalWrench("hip", f, point=pos[0])])
    assert _rel(tau, eng.inverse_dynamics(q, v, a) - J[0].T @ f) < 1e-12
    # batches on a model the numpy kinematics does not cover (revolute joints) fall back to per-frame calls
    N = 4
    Q, V, A = rng.normal(size=(N, 2)), rng.normal(size=(N, 2)), rng.normal(size=(N, 2))
    F, P = rng.normal(size=(N, 3)) * 100, rng.normal(size=(N, 3))
    T = eng.inverse_dynamics_batch(Q, V, A, external=[Wrench(np.arange(N) * 0.1, F, np.zeros((N, 3)), P,
                                                             applied_to="hip")])
    for n in range(N):
        expect = eng.inverse_dynamics(Q[n], V[n], A[n], external=[ExternalWrench("hip", F[n], point=P[n])])
        assert _rel(T[n], expect) < 1e-12
    R, p = eng.body_placements_batch(Q)
    assert np.allclose(p[2, 1], eng.body_placement(Q[2], "hip")[1], atol=1e-14)


def test_engine_benchmark_times_the_same_computation():
    """``biodyn bench engine``: the batch results it times equal the bare ``pin.rnea`` loop and the per-frame ID."""
    from biodyn.bench.engine import measure_engine

    res = measure_engine(n_frames=12, repeats=1)
    assert res["max_rel_diff"]["batch_id_vs_pin_rnea_loop"] < 1e-12
    assert res["max_rel_diff"]["batch_id_two_plates_vs_loop_id_two_plates"] < 1e-12
    for variant in ("batch_id", "batch_id_two_plates", "loop_id_two_plates"):
        r = res[f"ratio_{variant}_vs_pin_rnea_loop"]
        assert r == pytest.approx(res["per_frame_us"][variant] / res["per_frame_us"]["pin_rnea_loop"], rel=1e-12)


# ------------------------------------------------------------------------------------------------ unit quaternions
def _scaled(q, i, factor):
    q = np.array(q, dtype=float)
    q[i:i + 4] *= factor
    return q


#: Every single-configuration entry point, called with the configuration as ``q`` (the name the error gives).
_SINGLE = {
    "inverse_dynamics": lambda e, q, x: e.inverse_dynamics(q, x, x),
    "inverse_dynamics with a wrench": lambda e, q, x: e.inverse_dynamics(
        q, x, x, external=[ExternalWrench("hindfoot_r", np.array([0.0, 700.0, 0.0]))]),
    "forward_dynamics": lambda e, q, x: e.forward_dynamics(q, x, x),
    "mass_matrix": lambda e, q, x: e.mass_matrix(q),
    "inverse_mass_matrix": lambda e, q, x: e.inverse_mass_matrix(q),
    "bias_forces": lambda e, q, x: e.bias_forces(q, x),
    "gravity_forces": lambda e, q, x: e.gravity_forces(q),
    "external_forces": lambda e, q, x: e.external_forces(q, [ExternalWrench("hand_l", np.ones(3))]),
    "rnea_derivatives": lambda e, q, x: e.rnea_derivatives(q, x, x),
    "aba_derivatives": lambda e, q, x: e.aba_derivatives(q, x, x),
    "integrate": lambda e, q, x: e.integrate(q, x),
    "integrate_jacobian": lambda e, q, x: e.integrate_jacobian(q, x),
    "body_placement": lambda e, q, x: e.body_placement(q, "hand_r"),
    "body_placements": lambda e, q, x: e.body_placements(q),
    "body_jacobian": lambda e, q, x: e.body_jacobian(q, "hand_r"),
    "point_positions": lambda e, q, x: e.point_positions(q, ["head"], [np.zeros(3)]),
    "point_jacobians": lambda e, q, x: e.point_jacobians(q, ["head"], [np.zeros(3)]),
    "centre_of_mass": lambda e, q, x: e.centre_of_mass(q),
    "centre_of_mass_jacobian": lambda e, q, x: e.centre_of_mass_jacobian(q),
}


@pytest.mark.parametrize("method", sorted(_SINGLE))
def test_non_unit_quaternion_is_refused_by_every_single_entry_point(eng, rng, method):
    quats = _quaternions(eng)
    assert len(quats) == 18  # pelvis free-flyer + 17 spherical joints
    q = eng.random_configuration(rng)
    x = rng.normal(size=eng.nv) * 0.01
    _SINGLE[method](eng, q, x)  # a unit configuration runs
    name, i = quats[int(rng.integers(len(quats)))]
    factor = float(rng.choice([0.9, 1.001, 1.5]))
    with pytest.raises(NonUnitQuaternionError) as info:
        _SINGLE[method](eng, _scaled(q, i, factor), x)
    msg = str(info.value)
    assert msg.startswith("q (model 'segments18'): ")
    assert f"joint {name!r}, q[{i}:{i + 4}], has norm {factor:.9g};" in msg
    assert "engine.normalize(q)" in msg and "engine.integrate(q, dq)" in msg and "frame" not in msg


def test_difference_names_which_configuration(eng, rng):
    q0, q1 = eng.random_configuration(rng), eng.random_configuration(rng)
    with pytest.raises(NonUnitQuaternionError, match=r"^q1 .*joint 'pelvis', q1\[3:7\], has norm 1\.2;"):
        eng.difference(q0, _scaled(q1, 3, 1.2))
    with pytest.raises(NonUnitQuaternionError, match=r"^q0 .*joint 'pelvis', q0\[3:7\], has norm 0\.8;"):
        eng.difference(_scaled(q0, 3, 0.8), q1)


def test_non_unit_quaternion_changes_pinocchio_dynamics_and_normalize_restores_them(eng, rng):
    """Why the check exists: Pinocchio takes the quaternion as given (no error, other torques); ``normalize`` is the
    documented fix and gives back the unit configuration's dynamics exactly (q and λq are the same rotation)."""
    import pinocchio as pin

    q, v, a = _state(eng, rng)
    tau = eng.inverse_dynamics(q, v, a)
    for name, i in _quaternions(eng)[:3]:
        bad = _scaled(q, i, 1.05)
        tau_bad = pin.rnea(eng.model, eng.model.createData(), bad, v, a)
        assert np.isfinite(tau_bad).all() and _rel(tau_bad, tau) > 1e-2, name
        fixed = eng.normalize(bad)
        np.testing.assert_allclose(fixed, q, rtol=0, atol=1e-15)
        assert _rel(eng.inverse_dynamics(fixed, v, a), tau) < 1e-13


def test_quaternion_tolerance_admits_rounding_and_refuses_beyond_1e_5(eng, rng):
    q, v, a = _state(eng, rng)
    for _ in range(5):  # a configuration written to a text file with six decimals is accepted
        eng.inverse_dynamics(np.round(eng.random_configuration(rng), 6), v, a)
    eng.inverse_dynamics(_scaled(q, 3, 1 + 0.9e-5), v, a)
    eng.inverse_dynamics(_scaled(q, 3, 1 - 0.9e-5), v, a)
    with pytest.raises(NonUnitQuaternionError, match=r"has norm 1\.0000[12]"):
        eng.inverse_dynamics(_scaled(q, 3, 1 + 1.2e-5), v, a)


def test_integrate_keeps_quaternions_unit_over_a_long_path(eng, rng):
    """q moved only with ``integrate`` (as the simulators do) never trips the check: 2000 steps of a random walk."""
    q = eng.random_configuration(rng)
    for _ in range(2000):
        q = eng.integrate(q, rng.normal(size=eng.nv) * 0.05)
    norms = [np.linalg.norm(q[i:i + 4]) for _, i in _quaternions(eng)]
    assert np.max(np.abs(np.array(norms) - 1.0)) < 1e-12
    eng.forward_dynamics(q, np.zeros(eng.nv), np.zeros(eng.nv))


def test_nan_in_a_quaternion_is_reported_as_a_gap_not_a_norm(eng):
    q = eng.neutral()
    q[5] = np.nan
    with pytest.raises(DataGapError, match=r"q has NaN/Inf at index \[5\]"):
        eng.inverse_dynamics(q, np.zeros(eng.nv), np.zeros(eng.nv))


def test_normalize_accepts_any_norm(eng, rng):
    q = eng.random_configuration(rng)
    out = eng.normalize(_scaled(_scaled(q, 3, 3.0), 7, 0.2))
    np.testing.assert_allclose(out, q, rtol=0, atol=1e-15)


_BATCH = {
    "inverse_dynamics_batch": lambda e, Q, X: e.inverse_dynamics_batch(Q, X, X),
    "inverse_dynamics_batch with a plate": lambda e, Q, X: e.inverse_dynamics_batch(
        Q, X, X, external=[Wrench(np.arange(len(Q)) * 0.01, np.tile([0.0, 700.0, 0.0], (len(Q), 1)),
                                  np.zeros((len(Q), 3)), np.zeros((len(Q), 3)), applied_to="hindfoot_l")]),
    "forward_dynamics_batch": lambda e, Q, X: e.forward_dynamics_batch(Q, X, X),
    "mass_matrix_batch": lambda e, Q, X: e.mass_matrix_batch(Q),
    "joint_placements_batch": lambda e, Q, X: e.joint_placements_batch(Q),
    "body_placements_batch": lambda e, Q, X: e.body_placements_batch(Q),
    "point_positions_batch": lambda e, Q, X: e.point_positions_batch(Q, ["head"], [np.zeros(3)]),
    "external_generalized_forces_batch": lambda e, Q, X: e.external_generalized_forces_batch(
        Q, [Wrench(np.arange(len(Q)) * 0.01, np.ones((len(Q), 3)), np.zeros((len(Q), 3)), np.zeros((len(Q), 3)),
                   applied_to="hand_r")]),
}


@settings(max_examples=examples(6), deadline=None)
@given(method=st.sampled_from(sorted(_BATCH)), seed=st.integers(0, 2**16), n_bad=st.integers(1, 4))
def test_batch_entry_points_name_the_first_bad_frame(eng, method, seed, n_bad):
    rng = np.random.default_rng(seed)
    N = 9
    Q = np.array([eng.random_configuration(rng) for _ in range(N)])
    X = rng.normal(size=(N, eng.nv)) * 0.01
    _BATCH[method](eng, Q, X)  # unit configurations run
    quats = _quaternions(eng)
    frames = sorted(int(f) for f in rng.choice(N, size=n_bad, replace=False))
    joint_of = {}
    for f in frames:
        k = int(rng.integers(len(quats)))
        joint_of[f] = quats[k]
        Q[f] = _scaled(Q[f], quats[k][1], 1.1)
    f = frames[0]
    name, i = joint_of[f]
    with pytest.raises(NonUnitQuaternionError) as info:
        _BATCH[method](eng, Q, X)
    msg = str(info.value)
    assert msg.startswith(f"Q at frame {f} (model 'segments18'): ")
    assert f"joint {name!r}, Q[{f}, {i}:{i + 4}], has norm 1.1; {n_bad} of {N} frames have a non-unit quaternion"\
        in msg
    assert "engine.normalize(q) for q in Q" in msg and "engine.integrate(q, dq)" in msg


def test_point_jacobians_of_points_sharing_bodies_equal_each_point_alone(eng, rng):
    """Points on one body share its placement and Jacobian: each point's position and Jacobian are bit for bit those
    of the point asked alone (``J_lin − [p]× J_ang`` per point, the same products), for repeated and mixed bodies."""
    bodies = ["pelvis", "hand_r", "pelvis", "forefoot_l", "hand_r", "pelvis"]
    pts = rng.normal(size=(len(bodies), 3)) * 0.1
    for _ in range(5):
        q = eng.random_configuration(rng)
        pos, J = eng.point_jacobians(q, bodies, pts)
        assert eng.point_positions(q, bodies, pts).tobytes() == pos.tobytes()
        for k, b in enumerate(bodies):
            p1, J1 = eng.point_jacobians(q, [b], pts[k:k + 1])
            assert p1[0].tobytes() == pos[k].tobytes() and J1[0].tobytes() == J[k].tobytes()
            assert eng.point_positions(q, [b], pts[k:k + 1])[0].tobytes() == pos[k].tobytes()
