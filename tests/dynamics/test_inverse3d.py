"""3D inverse dynamics (biodyn.dynamics.inverse3d): identities against Pinocchio, the residual definitions,
seed 1's double-support correction and absolute torques, plate assignment."""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from biodyn.engines import PinocchioEngine, spatial_force_at_origin
from biodyn.dynamics.inverse3d import (assign_plates_to_feet, compute_inverse_dynamics_3d, correct_double_support,
                                       wrenches_at_origin)
from biodyn.errors import ConfigError, ModelError, ShapeError
from biodyn.trial import ForcePlate, Wrench

from _biped3d import build_biped, random_motion


@pytest.fixture(scope="module")
def model():
    return build_biped()


@pytest.fixture
def motion(model, rng):
    return random_motion(model, rng, n=25)


def _wrench(t, F, M, p, body, name="w"):
    return Wrench(t, F, M, p, applied_to=body, name=name)


def test_base_rows_from_centroidal_map_equal_crba(model, motion):
    _, q, _, _ = motion
    eng = PinocchioEngine(model)
    B = eng.base_mass_rows_batch(q)
    J0 = eng.base_jacobian_batch(q)
    d = model.createData()
    for k in range(q.shape[0]):
        M = pin.crba(model, d, q[k])
        M = np.triu(M) + np.triu(M, 1).T
        np.testing.assert_allclose(B[k], M[:6], atol=1e-11)
        np.testing.assert_allclose(J0[k], pin.computeJointJacobians(model, d, q[k])[:, :6], atol=1e-12)



def test_external_generalized_forces_equal_pinocchio_fext(model, motion, rng):
    t, q, v, a = motion
    n = q.shape[0]
    F, M, p = rng.normal(size=(n, 3)) * 300, rng.normal(size=(n, 3)) * 5, rng.normal(size=(n, 3))
    w = _wrench(t, F, M, p, "r_forefoot")
    res = compute_inverse_dynamics_3d(model, q, v, a, wrenches=[w], method="bottom-up")
    d = model.createData()
    jr = model.getJointId("r_forefoot")
    for k in range(n):
        pin.forwardKinematics(model, d, q[k])
        fext = pin.StdVec_Force()
        for _ in range(model.njoints):
            fext.append(pin.Force.Zero())
        fw = pin.Force(F[k], M[k] + np.cross(p[k], F[k]))  # world spatial force at the world origin
        fext[jr] = d.oMi[jr].actInv(fw)
        np.testing.assert_allclose(res.tau[k], pin.rnea(model, d, q[k], v[k], a[k], fext), atol=1e-9)


def test_top_down_residual_is_the_ground_reaction_bottom_up_with_it_is_free(model, motion, rng):
    """Applying the top-down (kinematic) resultant as a plate wrench leaves no residual; joint rows change by JᵀF."""
    t, q, v, a = motion
    td = compute_inverse_dynamics_3d(model, q, v, a, method="top-down")
    eng = PinocchioEngine(model)
    fO = eng.base_wrench_batch(q, td.residual_generalized)
    cop = rng.normal(size=(q.shape[0], 3)) * 0.2
    F = fO[:, :3]
    M = fO[:, 3:] - np.cross(cop, F)
    bu = compute_inverse_dynamics_3d(model, q, v, a, wrenches=[_wrench(t, F, M, cop, "l_hindfoot")])
    assert np.abs(bu.residual_generalized).max() < 1e-8 * np.abs(td.residual_generalized).max()
    # in ground: residual force of top-down = total ground reaction = m (a_G - g) (Newton for the whole body)
    d = model.createData()
    mass = sum(i.mass for i in model.inertias)
    for k in range(q.shape[0]):
        pin.centerOfMass(model, d, q[k], v[k], a[k])
        np.testing.assert_allclose(td.residual_force_ground[k], mass * (d.acom[0] - model.gravity.linear), atol=1e-8)
    # joints not on the left leg are unaffected by a load on the left foot
    right = np.r_[[np.arange(eng.nv)[eng.joint_groups[b]] for b in ("r_thigh", "r_shank", "torso")]].ravel()
    np.testing.assert_allclose(bu.tau[:, right], td.tau[:, right], atol=1e-9)


def test_double_support_correction_seed1(model, motion, rng):
    """Seed 1 §IV: corrected reactions sum to the kinematic resultant; discrepancy split ∝ |component|."""
    t, q, v, a = motion
    n = q.shape[0]
    td = compute_inverse_dynamics_3d(model, q, v, a, method="top-down")
    eng = PinocchioEngine(model)
    required = eng.base_wrench_batch(q, td.residual_generalized)
    w1 = _wrench(t, required[:, :3] * 0.6 + rng.normal(size=(n, 3)) * 20, np.zeros((n, 3)),
                 np.tile([0.1, -0.1, 0], (n, 1)), "r_hindfoot", "p1")
    w2 = _wrench(t, required[:, :3] * 0.3 + rng.normal(size=(n, 3)) * 20, np.zeros((n, 3)),
                 np.tile([0.5, 0.1, 0], (n, 1)), "l_forefoot", "p2")
    loads = wrenches_at_origin(eng, q, [w1, w2])
    corr = correct_double_support(required, loads)
    f1, f2 = corr[0][1], corr[1][1]
    np.testing.assert_allclose(f1 + f2, required, atol=1e-9)
    g1, g2 = loads[0][1], loads[1][1]
    delta = required - g1 - g2
    np.testing.assert_allclose(f1 - g1, delta * np.abs(g1) / (np.abs(g1) + np.abs(g2)), atol=1e-9)
    res = compute_inverse_dynamics_3d(model, q, v, a, wrenches=[w1, w2], method="corrected")
    assert np.abs(res.residual_generalized).max() < 1e-7
    bu = compute_inverse_dynamics_3d(model, q, v, a, wrenches=[w1, w2], method="bottom-up")
    assert np.abs(bu.residual_generalized).max() > 10.0  # inconsistent measurement shows up bottom-up


def test_single_support_correction_equals_top_down_resultant_on_that_foot(model, motion):
    t, q, v, a = motion
    n = q.shape[0]
    w = _wrench(t, np.tile([5.0, 3.0, 700.0], (n, 1)), np.zeros((n, 3)), np.zeros((n, 3)), "r_hindfoot")
    res = compute_inverse_dynamics_3d(model, q, v, a, wrenches=[w], method="corrected")
    eng = PinocchioEngine(model)
    required = eng.base_wrench_batch(q, compute_inverse_dynamics_3d(model, q, v, a, method="top-down").residual_generalized)
    applied = wrenches_at_origin(eng, q, res.wrenches)[0][1]
    np.testing.assert_allclose(applied, required, atol=1e-8)


def test_absolute_segment_torques_conserve_power(model, motion):
    """Σᵢ ωᵢ·Tᵢ + f_base·v_base = τ·v: the seed-1 absolute torques are conjugate to absolute angular velocities."""
    t, q, v, a = motion
    res = compute_inverse_dynamics_3d(model, q, v, a, method="top-down")
    eng = PinocchioEngine(model)
    d = model.createData()
    for k in range(q.shape[0]):
        pin.forwardKinematics(model, d, q[k], v[k])
        power = res.tau[k, :3] @ v[k, :3]
        for j in range(1, model.njoints):
            w_world = d.oMi[j].rotation @ d.v[j].angular
            power += w_world @ res.segment_torques[model.names[j]][k]
        assert power == pytest.approx(res.tau[k] @ v[k], rel=1e-10, abs=1e-8)


def test_joint_moments_are_the_joint_slices(model, motion):
    t, q, v, a = motion
    res = compute_inverse_dynamics_3d(model, q, v, a, method="top-down")
    j = model.getJointId("r_shank")
    np.testing.assert_array_equal(res.joint_moments["r_shank"], res.tau[:, model.joints[j].idx_v:model.joints[j].idx_v + 3])
    assert res.joint_moments["r_shank"].shape == (q.shape[0], 3)


def test_residual_invariant_to_lab_rotation_about_vertical(model, motion, rng):
    """Metamorphic: rotating the lab (pelvis pose and the wrenches) about z changes no joint moment."""
    t, q, v, a = motion
    n = q.shape[0]
    F, p = rng.normal(size=(n, 3)) * 200, rng.normal(size=(n, 3)) * 0.3
    res = compute_inverse_dynamics_3d(model, q, v, a, wrenches=[_wrench(t, F, np.zeros((n, 3)), p, "r_forefoot")])
    Rz = pin.utils.rotate("z", 0.7)
    q2 = q.copy()
    for k in range(n):
        M0 = pin.XYZQUATToSE3(q[k, :7])
        q2[k, :7] = pin.SE3ToXYZQUAT(pin.SE3(Rz, np.zeros(3)) * M0)
    res2 = compute_inverse_dynamics_3d(model, q2, v, a, wrenches=[_wrench(t, F @ Rz.T, np.zeros((n, 3)), p @ Rz.T, "r_forefoot")])
    np.testing.assert_allclose(res2.tau, res.tau, atol=1e-8)
    np.testing.assert_allclose(res2.residual_force_ground, res.residual_force_ground @ Rz.T, atol=1e-8)


def _plate(name, t, F, cop):
    n = len(t)
    return ForcePlate(name, t, F, np.zeros((n, 3)), cop, np.zeros((n, 3)))


def test_assign_plates_by_cop_and_override(model, rng):
    q = np.tile(pin.neutral(model), (4, 1))
    q[:, 2] = 0.95
    eng = PinocchioEngine(model)
    pos = eng.body_positions_batch(q, ["r_hindfoot", "r_forefoot", "l_hindfoot", "l_forefoot"])
    t = np.arange(4) / 100.0
    F = np.tile([0.0, 0.0, 600.0], (4, 1))
    cop_r_fore = pos["r_forefoot"] + np.array([0.05, 0.0, -0.05])
    cop_l_heel = pos["l_hindfoot"] + np.array([-0.03, 0.0, -0.5])
    cop = np.where((np.arange(4) < 2)[:, None], cop_l_heel, cop_l_heel + [0.2, 0, 0])  # heel then forefoot
    w = assign_plates_to_feet(model, q, [_plate("p1", t, F, cop_r_fore), _plate("p2", t, F, cop)])
    byname = {x.name: x for x in w}
    assert set(byname) == {"p1:r_forefoot", "p2:l_hindfoot", "p2:l_forefoot"}
    np.testing.assert_array_equal(byname["p2:l_hindfoot"].force[:, 2], [600, 600, 0, 0])
    np.testing.assert_array_equal(byname["p2:l_forefoot"].force[:, 2], [0, 0, 600, 600])
    w2 = assign_plates_to_feet(model, q, [_plate("p1", t, F, cop_r_fore)], override={"p1": "l_shank"})
    assert [x.applied_to for x in w2] == ["l_shank"]
    unloaded = assign_plates_to_feet(model, q, [_plate("p1", t, F * 0.01, cop_r_fore)])
    assert all(np.all(x.force == 0) for x in unloaded)


def test_errors_name_the_problem(model, motion):
    t, q, v, a = motion
    with pytest.raises(ShapeError, match=r"q must have shape \(N, 43\)"):
        compute_inverse_dynamics_3d(model, q[:, :-1], v, a)
    with pytest.raises(ConfigError, match="method must be one of"):
        compute_inverse_dynamics_3d(model, q, v, a, method="sideways")
    n = q.shape[0]
    with pytest.raises(ConfigError, match="not applied to any body"):
        compute_inverse_dynamics_3d(model, q, v, a, wrenches=[Wrench(t, np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3)))])
    with pytest.raises(ModelError, match="no body 'wing'"):
        compute_inverse_dynamics_3d(model, q, v, a, wrenches=[_wrench(t, np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3)), "wing")])
    fixed = pin.buildSampleModelManipulator()
    with pytest.raises(ModelError, match="free-flyer"):
        PinocchioEngine(fixed, require=("floating_base",))
    with pytest.raises(ModelError, match="free-flyer"):
        compute_inverse_dynamics_3d(fixed, np.zeros((2, fixed.nq)), np.zeros((2, fixed.nv)), np.zeros((2, fixed.nv)))
