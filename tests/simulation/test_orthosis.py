"""The knee orthosis (issue 14 part 2b): its generalized force's derivatives against central differences on the
manifold, ``θ̇ = g·ω`` against a difference of the angle along ``integrate``, its power as generalized force times
velocity, the energy balance of the spring-damper with the contact switch, and the shank mass (parallel axes).

On the 18-segment model (no data needed) standing on its right foot: the pelvis is lowered until the right foot's
spheres carry about half the body weight, so the contact switch sits in its transition and every term is active.
"""
from __future__ import annotations

import numpy as np
import pytest

from biodyn.dynamics.contact import make_foot_contact_model
from biodyn.engines import build_18seg
from biodyn.errors import ConfigError
from biodyn.simulation.ocp import OCPOptions
from biodyn.simulation.orthosis import (
    KneeOrthosis,
    OrthosisSpec,
    add_device_mass,
    device_energy,
    knee_flexion_angle,
)

FEET = {"r": ("hindfoot_r", "forefoot_r"), "l": ("hindfoot_l", "forefoot_l")}


@pytest.fixture(scope="module")
def standing():
    """``(engine, contact, q, v, fn)``: the right foot pressed into the floor, knee flexed 20°, moving."""
    eng = build_18seg(height_m=1.8, mass_kg=72.6)
    contact = make_foot_contact_model(eng.spec, sides=("r",))
    ops = eng.ops()
    names = list(eng.coordinate_names)
    q = eng.neutral()
    dq = np.zeros(eng.nv)
    dq[names.index("knee_r_rz")] = -20 * np.pi / 180
    dq[names.index("knee_r_rx")] = 0.05
    dq[names.index("hip_r_rz")] = 0.1
    q = ops.integrate(q, dq)
    rng = np.random.default_rng(3)
    v = rng.normal(scale=0.3, size=eng.nv)
    v[:3] = (0.2, -0.05, 0.0)  # pelvis sliding forward, sinking
    v[names.index("knee_r_rz")] = -1.5
    dev = KneeOrthosis(_spec(), eng, contact, FEET["r"], 0.0)

    def lowered(y):
        return ops.integrate(q, np.r_[0.0, y, 0.0, np.zeros(eng.nv - 3)])

    lo, hi = 0.0, 2.0  # neutral: the lumbar point at the origin, the feet a metre under the floor
    for _ in range(60):  # the pelvis height at which the right foot's normal force is 350 N
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if dev.normal_force(lowered(mid), v) > 350.0 else (lo, mid)
    q = lowered(0.5 * (lo + hi))
    return eng, contact, q, v


def _spec(**kw):
    base = dict(stiffness_Nm_per_rad=400.0, damping_Nms_per_rad=6.0, contact_threshold_N=350.0, switch_width_N=150.0)
    base.update(kw)
    return OrthosisSpec(**base)


def test_the_foot_is_in_the_switch_transition(standing):
    eng, contact, q, v = standing
    st = KneeOrthosis(_spec(), eng, contact, FEET["r"], 0.0).state(q, v)
    assert 0.2 < st["switch"] < 0.8 and abs(st["torque"]) > 10.0  # [1], [N·m]: every term of the law acts


def test_the_heel_trigger_is_the_heel_spheres_force(standing):
    """``lock_trigger = "heel"``: ``F_n`` is the normal force of the foot's ``heel*`` spheres alone (the whole foot's
    trigger on a contact model that has only them), below the whole foot's; a model without one is refused."""
    eng, contact, q, v = standing
    heel_only = type(contact)(tuple(s for s in contact.spheres if s.name == "heel_r"), floor=contact.floor)
    f_heel = KneeOrthosis(_spec(lock_trigger="heel"), eng, contact, FEET["r"], 0.0).normal_force(q, v)
    f_ref = KneeOrthosis(_spec(lock_trigger="foot"), eng, heel_only, FEET["r"], 0.0).normal_force(q, v)
    f_foot = KneeOrthosis(_spec(lock_trigger="foot"), eng, contact, FEET["r"], 0.0).normal_force(q, v)
    assert f_heel == pytest.approx(f_ref, rel=1e-12) and 0.0 < f_heel < f_foot
    no_heel = type(contact)(tuple(s for s in contact.spheres if s.name != "heel_r"), floor=contact.floor)
    with pytest.raises(ConfigError, match=r"lock_trigger = \"heel\" needs a contact sphere named heel\*"):
        KneeOrthosis(_spec(lock_trigger="heel"), eng, no_heel, FEET["r"], 0.0)
    with pytest.raises(ConfigError, match="lock_trigger 'toe'"):
        KneeOrthosis(_spec(lock_trigger="toe"), eng, contact, FEET["r"], 0.0)


@pytest.mark.parametrize("trigger", ["heel", "foot"])
def test_generalized_force_derivatives_match_central_differences(standing, trigger):
    eng, contact, q, v = standing
    dev = KneeOrthosis(_spec(lock_trigger=trigger), eng, contact, FEET["r"], -0.1)
    ops = eng.ops()
    tau, dq, dv = dev.generalized_force_derivatives(q, v)
    np.testing.assert_allclose(tau, dev.generalized_forces(q, v), rtol=0, atol=1e-12)
    eps = 1e-6
    nq_fd = np.zeros_like(dq)
    nv_fd = np.zeros_like(dv)
    for j in range(eng.nv):
        d = np.zeros(eng.nv)
        d[j] = eps
        nq_fd[:, j] = (dev.generalized_forces(ops.integrate(q, d), v)
                       - dev.generalized_forces(ops.integrate(q, -d), v)) / (2 * eps)
        nv_fd[:, j] = (dev.generalized_forces(q, v + d) - dev.generalized_forces(q, v - d)) / (2 * eps)
    assert np.abs(dq).max() > 100 and np.abs(dv).max() > 1  # non-trivial: contact and knee terms present
    assert np.abs(nq_fd - dq).max() <= 2e-6 * (1 + np.abs(dq).max())
    assert np.abs(nv_fd - dv).max() <= 2e-6 * (1 + np.abs(dv).max())


def test_the_gain_scales_the_torque_law_and_its_derivatives(standing):
    """A prediction's continuation ramps ``gain``: ``τ_d`` and both derivatives are linear in it, zero at 0."""
    eng, contact, q, v = standing
    dev = KneeOrthosis(_spec(), eng, contact, FEET["r"], -0.1)
    full = dev.generalized_force_derivatives(q, v)
    st = dev.state(q, v)
    assert np.abs(full[0]).max() > 1.0  # [N·m] the lock acts here
    dev.gain = 0.3
    for a, b in zip(dev.generalized_force_derivatives(q, v), full):
        np.testing.assert_allclose(a, 0.3 * b, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(dev.generalized_forces(q, v), 0.3 * full[0], rtol=1e-12, atol=1e-12)
    assert dev.state(q, v)["torque"] == pytest.approx(0.3 * st["torque"], rel=1e-12)
    dev.gain = 0.0
    assert not np.any(dev.generalized_force_derivatives(q, v)[1]) and not np.any(dev.generalized_forces(q, v))


def test_angle_rate_is_g_dot_omega_and_power_is_torque_times_rate(standing):
    eng, contact, q, v = standing
    ops = eng.ops()
    names = list(eng.coordinate_names)
    pure = np.zeros(eng.nv)
    pure[names.index("knee_r_rz")] = -0.35
    assert knee_flexion_angle(eng, ops.integrate(eng.neutral(), pure), joint="knee_r")[0] == pytest.approx(-0.35,
                                                                                                         abs=1e-12)
    th, g, G = knee_flexion_angle(eng, q, joint="knee_r")
    assert th == pytest.approx(-20 * np.pi / 180, abs=1e-3)  # the fixture's flexion, with 0.05 rad of rx [rad]
    h = 1e-6
    rate = (knee_flexion_angle(eng, ops.integrate(q, h * v), joint="knee_r")[0]
            - knee_flexion_angle(eng, ops.integrate(q, -h * v), joint="knee_r")[0]) / (2 * h)
    dev = KneeOrthosis(_spec(), eng, contact, FEET["r"], 0.0)
    assert rate == pytest.approx(float(g @ v[dev.vs]), rel=1e-7)
    # ∂g/∂δ against differences of g
    Gfd = np.zeros((3, 3))
    for j in range(3):
        d = np.zeros(eng.nv)
        d[dev.vs[j]] = 1e-6
        Gfd[:, j] = (knee_flexion_angle(eng, ops.integrate(q, d), joint="knee_r")[1]
                     - knee_flexion_angle(eng, ops.integrate(q, -d), joint="knee_r")[1]) / 2e-6
    np.testing.assert_allclose(G, Gfd, atol=1e-8)
    st = dev.state(q, v)
    assert float(dev.generalized_forces(q, v) @ v) == pytest.approx(st["torque"] * st["theta_dot"], rel=1e-12)


def test_energy_balance_of_the_spring_damper_with_the_switch():
    """``∫ T θ̇ dt = −ΔE_s − ∫ σ D θ̇² dt + ∫ ½ σ̇ K e² dt`` on a dense, smooth trajectory through stance and swing."""
    spec = _spec(stiffness_Nm_per_rad=500.0, damping_Nms_per_rad=4.0, contact_threshold_N=300.0,
                 switch_width_N=80.0)
    t = np.linspace(0.0, 1.2, 20001)
    theta = -0.3 + 0.25 * np.sin(2 * np.pi * t / 1.2) + 0.05 * np.sin(9 * t)  # [rad]
    theta_dot = 0.25 * 2 * np.pi / 1.2 * np.cos(2 * np.pi * t / 1.2) + 0.45 * np.cos(9 * t)
    fn = 700.0 * np.clip(np.sin(np.pi * t / 0.75), 0, None) * (t < 0.75)  # stance 0–0.75 s, then swing [N]
    en = device_energy(t, theta, theta_dot, fn, spec, -0.25)
    assert abs(en["work_J"]) > 1.0 and en["dissipated_J"] > 0.1 and abs(en["switching_J"]) > 0.1  # all terms act
    assert abs(en["closure_J"]) < 1e-5 * (abs(en["work_J"]) + en["dissipated_J"])
    # pure spring, engaged at rest length and held: the work is minus the stored energy
    en2 = device_energy(t, theta, theta_dot, np.full_like(t, 1e4), _spec(damping_Nms_per_rad=0.0), float(theta[0]))
    assert en2["work_J"] == pytest.approx(-en2["stored_change_J"], rel=1e-6)
    assert en2["dissipated_J"] == 0.0 and abs(en2["switching_J"]) < 1e-9


def test_shank_mass_parallel_axes(standing):
    eng = standing[0]
    heavy = add_device_mass(eng, OrthosisSpec(mass_kg=1.5, com_m=(0.0, -0.1, 0.02), inertia_kg_m2=(0.01, 0.002,
                                                                                                  0.01)))
    a, b = eng.spec.segment("shank_r"), heavy.spec.segment("shank_r")
    assert heavy.total_mass == pytest.approx(eng.total_mass + 1.5)
    assert b.mass == pytest.approx(a.mass + 1.5)
    c = (a.mass * np.array(a.com) + 1.5 * np.array([0.0, -0.1, 0.02])) / b.mass
    np.testing.assert_allclose(b.com, c, atol=1e-15)
    # the inertia about the proximal joint (origin) adds: I_o = I_c + m (|c|² 1 − c cᵀ)
    def about_origin(m, com, inertia):
        com = np.asarray(com)
        return np.asarray(inertia) + m * (com @ com * np.eye(3) - np.outer(com, com))
    dev = about_origin(1.5, (0.0, -0.1, 0.02), np.diag([0.01, 0.002, 0.01]))
    np.testing.assert_allclose(about_origin(b.mass, b.com, b.inertia), about_origin(a.mass, a.com, a.inertia) + dev,
                               atol=1e-12)
    assert add_device_mass(eng, OrthosisSpec()) is eng  # no mass: the same engine
    assert heavy.spec.segment("shank_l") == eng.spec.segment("shank_l")


def test_bad_joint_and_axis_are_refused_in_one_line(standing):
    eng, contact = standing[:2]
    with pytest.raises(ConfigError, match="not a spherical joint.*joint to one of"):
        KneeOrthosis(OrthosisSpec(joint="knee_x"), eng, contact, FEET["r"], 0.0)
    with pytest.raises(ConfigError, match="axis 'w'"):
        KneeOrthosis(OrthosisSpec(axis="w"), eng, contact, FEET["r"], 0.0)
    assert OCPOptions().dt > 0
