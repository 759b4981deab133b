"""Integrators on the configuration manifold: order of convergence, energy behaviour, agreement with ABA."""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.special import ellipj, ellipk

from biodyn.engines import EngineOps
from biodyn.errors import ConfigError

from _simulation_models import OpaqueEngine, double_pendulum, free_flyer_chain, pendulum
from biodyn.simulation import (
    METHODS,
    ComputedTorqueDrive,
    DivergenceCriterion,
    NewtonOptions,
    OpenLoopDrive,
    PDDrive,
    ReferenceSamples,
    closed_loop_jacobian_from_derivatives,
    simulate,
)

NO_LIMIT = DivergenceCriterion(translation_m=np.inf, rotation_rad=np.inf)
ORDER = {"trapezoidal": 2, "semi-implicit-euler": 1, "rk4": 4}


def passive_reference(engine, q0, h, t_end, method):
    """Zero actuation on the integration grid (half steps for RK4)."""
    sub = 2 if method == "rk4" else 1
    n = int(round(t_end / h)) * sub + 1
    t = np.arange(n) * (h / sub)
    z = np.zeros((n, engine.nv))
    return ReferenceSamples(t, np.tile(q0, (n, 1)), z, z.copy(), z.copy())


def run_passive(engine, q0, v0, h, t_end, method, **kw):
    ref = passive_reference(engine, q0, h, t_end, method)
    return simulate(engine, ref, OpenLoopDrive(), method=method, dt=h, q0=q0, v0=v0, divergence=NO_LIMIT, **kw)


def pendulum_exact(t, theta0, omega0):
    """Large-amplitude pendulum released from rest: sin(θ/2) = k sn(K − ω₀t | k²), k = sin(θ₀/2)."""
    k = np.sin(theta0 / 2)
    sn = ellipj(ellipk(k * k) - omega0 * t, k * k)[0]
    return 2 * np.arcsin(k * sn)


@pytest.mark.parametrize("method", METHODS)
def test_order_of_convergence_on_the_exact_pendulum(method):
    eng = pendulum(length=1.0, mass=2.0)
    theta0, w0 = 1.2, np.sqrt(9.81 / 1.0)
    steps = [0.04, 0.02, 0.01]
    errs = []
    for h in steps:
        r = run_passive(eng, np.array([theta0]), np.zeros(1), h, 2.0, method)
        assert r.completed
        errs.append(abs(r.q[-1, 0] - pendulum_exact(r.time[-1], theta0, w0)))
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(np.abs(orders - ORDER[method]) < 0.15), (method, errs, orders)


@pytest.mark.parametrize("method", METHODS)
def test_order_on_a_free_flyer_chain_against_a_fine_rk4_solution(method):
    """Free-flyer root + spherical joints (quaternions): the manifold versions keep their orders."""
    eng = free_flyer_chain(2)
    rng = np.random.default_rng(11)
    q0 = pin.neutral(eng.model)
    for j in range(1, eng.model.njoints):
        jm = eng.model.joints[j]
        q0[jm.idx_q + jm.nq - 4:jm.idx_q + jm.nq] = pin.Quaternion(pin.exp3(rng.normal(size=3) * 0.5)).coeffs()
    v0 = rng.normal(size=eng.nv) * 0.5
    fine = run_passive(eng, q0, v0, 0.0005, 0.5, "rk4")
    steps = [0.02, 0.01, 0.005]
    errs = [np.linalg.norm(pin.difference(eng.model, run_passive(eng, q0, v0, h, 0.5, method).q[-1], fine.q[-1]))
            for h in steps]
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(np.abs(orders - ORDER[method]) < 0.3), (method, errs, orders)


def energy_quarters(engine, result):
    e = np.array([engine.energy(q, v) for q, v in zip(result.q, result.v)])
    de = (e - e[0]) / abs(e[0])
    n = len(de) // 4
    return de[:n], de[-n:]


def test_energy_trapezoidal_bounded_rk4_drifts_on_a_double_pendulum():
    """Trapezoidal rule (symmetric): no secular energy drift; RK4 (dissipative at large h): drift grows with time."""
    eng = double_pendulum()
    q0, v0 = np.array([0.6, -0.4]), np.zeros(2)
    first, last = energy_quarters(eng, run_passive(eng, q0, v0, 0.05, 100.0, "trapezoidal"))
    assert np.max(np.abs(last)) < 1.1 * np.max(np.abs(first)) and np.max(np.abs(last)) < 1e-3
    first, last = energy_quarters(eng, run_passive(eng, q0, v0, 0.05, 100.0, "rk4"))
    assert np.mean(last) < 0 and abs(np.mean(last)) > 3 * abs(np.mean(first))


def test_energy_semi_implicit_euler_bounded_on_a_pendulum():
    """Symplectic Euler (separable Hamiltonian: constant inertia): bounded oscillating energy error."""
    eng = pendulum()
    q0, v0 = np.array([1.0]), np.zeros(1)
    first, last = energy_quarters(eng, run_passive(eng, q0, v0, 0.05, 100.0, "semi-implicit-euler"))
    assert np.max(np.abs(last)) < 1.05 * np.max(np.abs(first))
    first_rk, last_rk = energy_quarters(eng, run_passive(eng, q0, v0, 0.05, 100.0, "rk4"))
    assert abs(np.mean(last_rk)) > 3 * abs(np.mean(first_rk))


def test_energy_of_a_tumbling_free_flyer_chain_stays_bounded_with_the_trapezoidal_rule():
    eng = free_flyer_chain(3, gravity=False)
    rng = np.random.default_rng(3)
    q0 = pin.neutral(eng.model)
    v0 = rng.normal(size=eng.nv) * 0.5
    first, last = energy_quarters(eng, run_passive(eng, q0, v0, 0.01, 20.0, "trapezoidal"))
    assert np.max(np.abs(last)) < 2.0 * np.max(np.abs(first)) and np.max(np.abs(last)) < 1e-4


@pytest.mark.parametrize("method", METHODS)
def test_recorded_accelerations_are_aba_of_the_recorded_state(method):
    eng = free_flyer_chain(2)
    rng = np.random.default_rng(5)
    q0 = pin.neutral(eng.model)
    v0 = rng.normal(size=eng.nv) * 0.3
    n = 41 if method != "rk4" else 81
    t = np.arange(n) * (0.01 if method != "rk4" else 0.005)
    tau = rng.normal(size=(n, eng.nv))
    z = np.zeros((n, eng.nv))
    ref = ReferenceSamples(t, np.tile(q0, (n, 1)), z, z.copy(), tau)
    r = simulate(eng, ref, OpenLoopDrive(), method=method, dt=0.01, q0=q0, v0=v0, divergence=NO_LIMIT)
    data = eng.model.createData()
    for k in range(len(r.time)):
        np.testing.assert_allclose(r.a[k], pin.aba(eng.model, data, r.q[k], r.v[k], r.tau[k]), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(r.tau, tau[::(2 if method == "rk4" else 1)], atol=0)


def test_generic_engine_path_matches_the_pinocchio_fast_path():
    """Without a Pinocchio model the integrators use only the Engine protocol (FD Jacobians) — same trajectory."""
    eng = free_flyer_chain(2)
    rng = np.random.default_rng(9)
    q0 = pin.neutral(eng.model)
    v0 = rng.normal(size=eng.nv) * 0.3
    for method in METHODS:
        fast = run_passive(eng, q0, v0, 0.01, 0.3, method)
        slow = run_passive(OpaqueEngine(eng), q0, v0, 0.01, 0.3, method)
        assert type(OpaqueEngine(eng).ops()) is EngineOps  # the base class's ops: no Pinocchio fast path
        np.testing.assert_allclose(slow.q, fast.q, atol=1e-8)


def test_closed_loop_jacobian_of_computed_torque_is_the_commanded_one():
    """∂FD(q,v,ID(q,v,a_cmd))/∂(q,v) from the ABA/RNEA derivatives equals ∂a_cmd/∂(q,v): the CTC Newton shortcut."""
    eng = free_flyer_chain(3)
    rng = np.random.default_rng(2)
    ops = eng.ops()
    q = pin.randomConfiguration(eng.model, -np.ones(eng.nq), np.ones(eng.nq))
    v = rng.normal(size=eng.nv)
    cp, cd = 400.0, 40.0
    dq, dv = -cp * np.eye(eng.nv), -cd * np.eye(eng.nv)
    a_cmd = rng.normal(size=eng.nv)
    jq, jv = closed_loop_jacobian_from_derivatives(ops, q, v, a_cmd, dq, dv)
    np.testing.assert_allclose(jq, dq, atol=1e-8 * cp)
    np.testing.assert_allclose(jv, dv, atol=1e-8 * cp)


def test_trapezoidal_ctc_newton_converges_in_two_evaluations_per_step():
    eng = pendulum()
    t = np.arange(201) * 0.005
    qr = 0.3 * np.sin(3 * t)[:, None]
    vr = 0.9 * np.cos(3 * t)[:, None]
    ar = -2.7 * np.sin(3 * t)[:, None]
    tau = np.array([eng.inverse_dynamics(q, v, a) for q, v, a in zip(qr, vr, ar)])
    ref = ReferenceSamples(t, qr, vr, ar, tau)
    r = simulate(eng, ref, ComputedTorqueDrive(100.0), dt=0.005, q0=np.array([0.05]))
    assert r.completed and r.diagnostics["newton_failures"] == 0
    assert r.diagnostics["rhs_evals"] <= 2 * 200 + 1
    # critically damped error dynamics: e(t) = e0 (1 + ω t) exp(−ω t), ω = √cp = 10 s⁻¹ (to O(h²))
    e_exact = 0.05 * (1 + 10 * t) * np.exp(-10 * t)
    assert np.max(np.abs(r.q[:, 0] - qr[:, 0] - e_exact)) < 1e-3 * 0.05


def test_divergence_is_reported_not_raised():
    eng = pendulum()
    t = np.arange(401) * 0.01
    n = len(t)
    z = np.zeros((n, 1))
    ref = ReferenceSamples(t, z + np.pi, z, z.copy(), z.copy())  # inverted: an unstable equilibrium
    r = simulate(eng, ref, OpenLoopDrive(), dt=0.01, q0=np.array([np.pi - 1e-3]),
                 divergence=DivergenceCriterion(rotation_rad=0.5))
    assert not r.completed and not r.success
    assert r.diverged_at_s is not None and 0 < r.diverged_at_s < t[-1]
    assert r.diverged_coordinate == "bob: hinge_0"
    # every sample kept is within the threshold and the stop time is the first sample beyond it
    assert np.all(np.abs(r.error) <= 0.5 + 1e-12)


def test_nan_stops_the_run_with_what_was_computed():
    eng = free_flyer_chain(1)
    t = np.arange(101) * 0.01
    z = np.zeros((101, eng.nv))
    tau = z.copy()
    tau[60:, 4] = np.nan
    q0 = pin.neutral(eng.model)
    ref = ReferenceSamples(t, np.tile(q0, (101, 1)), z, z.copy(), tau)
    for method in ("trapezoidal", "semi-implicit-euler"):
        r = simulate(eng, ref, OpenLoopDrive(), method=method, dt=0.01, divergence=NO_LIMIT)
        assert not r.completed and r.diverged_at_s is not None
        assert 0.5 <= r.diverged_at_s <= 0.62
        assert np.all(np.isfinite(r.q)) and len(r.time) == len(r.q) >= 59


def test_pd_drive_uses_the_derivative_jacobian_and_reuses_it():
    eng = free_flyer_chain(2)
    q0 = pin.neutral(eng.model)
    n = 201
    t = np.arange(n) * 0.005
    z = np.zeros((n, eng.nv))
    g = np.array([eng.inverse_dynamics(q0, np.zeros(eng.nv), np.zeros(eng.nv))] * n)
    ref = ReferenceSamples(t, np.tile(q0, (n, 1)), z, z.copy(), g)
    drive = PDDrive(kp=np.full(eng.nv, 50.0), kd=np.full(eng.nv, 5.0))
    v0 = np.full(eng.nv, 0.2)
    reuse = simulate(eng, ref, drive, dt=0.005, v0=v0)
    fresh = simulate(eng, ref, drive, dt=0.005, v0=v0, newton=NewtonOptions(reuse=False))
    assert reuse.completed and fresh.completed
    assert reuse.diagnostics["jacobian_builds"] < fresh.diagnostics["jacobian_builds"] / 5
    np.testing.assert_allclose(reuse.q, fresh.q, atol=1e-9)


def test_feedback_drives_on_a_protocol_only_engine_match_the_fast_path():
    """CTC and joint-space PD (FD Jacobians of the protocol for Newton) give the Pinocchio trajectories."""
    eng = free_flyer_chain(2)
    q0 = pin.neutral(eng.model)
    n = 41
    t = np.arange(n) * 0.005
    rng = np.random.default_rng(8)
    z = np.zeros((n, eng.nv))
    g = np.tile(eng.inverse_dynamics(q0, np.zeros(eng.nv), np.zeros(eng.nv)), (n, 1))
    ref = ReferenceSamples(t, np.tile(q0, (n, 1)), z, z.copy(), g)
    v0 = rng.normal(size=eng.nv) * 0.2
    pd = PDDrive(np.full(eng.nv, 40.0), np.full(eng.nv, 4.0), coordinates="joint")
    for drive in (ComputedTorqueDrive(300.0), pd):
        fast = simulate(eng, ref, drive, dt=0.005, v0=v0)
        slow = simulate(OpaqueEngine(eng), ref, drive, dt=0.005, v0=v0)
        assert fast.completed and slow.completed
        np.testing.assert_allclose(slow.q, fast.q, atol=1e-8)
        np.testing.assert_allclose(slow.tau, fast.tau, atol=1e-6)


class _VelocityLawDrive:
    """A drive commanding ``a = A sin(ω v) + c`` through the inverse dynamics (``rhs.jacobian`` exact).

    With ``h A ω / 2 > 1`` the trapezoidal step equation ``v₁ − v − h/2 (a + a(v₁)) = 0`` is not monotone: it has
    several roots and the modified Newton iteration from the Adams–Bashforth predictor need not converge.
    """

    name = "velocity-law"

    def __init__(self, amp, omega, bias=0.0):
        self.amp, self.omega, self.bias = amp, omega, bias

    def law(self, v):
        return self.amp * np.sin(self.omega * v) + self.bias

    def make_rhs(self, ops, ref, /):
        def rhs(k, q, v):
            tau = ops.id(q, v, self.law(v))
            return ops.fd(q, v, tau), tau, ops.difference(q, ref.q[k])

        nv = ops.nv
        rhs.gains = lambda k: (np.zeros(nv), np.zeros(nv))
        rhs.jacobian = lambda k, q, v: (np.zeros((nv, nv)), np.diag(self.amp * self.omega * np.cos(self.omega * v)))
        return rhs


class _LinearGrowthDrive(_VelocityLawDrive):
    """``a = λ v`` (an unstable linear mode)."""

    name = "linear-growth"

    def __init__(self, lam):
        self.lam = lam

    def law(self, v):
        return self.lam * v

    def make_rhs(self, ops, ref, /):
        rhs = super().make_rhs(ops, ref)
        rhs.jacobian = lambda k, q, v: (np.zeros((ops.nv, ops.nv)), self.lam * np.eye(ops.nv))
        return rhs


def _still_reference(engine, h, n):
    t = np.arange(n + 1) * h
    z = np.zeros((n + 1, engine.nv))
    return ReferenceSamples(t, np.zeros((n + 1, engine.nq)), z, z.copy(), z.copy())


def test_damped_newton_solves_a_step_equation_with_several_roots():
    """``a = 50 sin(2 v) + 30`` from v = 0.3, h = 0.04 s (h A ω / 2 = 2): the modified Newton iteration fails on the
    first steps; the damped one solves each step's equation to the tolerance and the run settles on the stable
    equilibrium ``sin(2 v*) = −0.6``, ``cos(2 v*) < 0`` (v* = (π + asin 0.6) / 2) that the flow reaches from 0.3."""
    eng = pendulum()
    h, n = 0.04, 50
    drive = _VelocityLawDrive(50.0, 2.0, 30.0)
    r = simulate(eng, _still_reference(eng, h, n), drive, dt=h, q0=np.zeros(1), v0=np.full(1, 0.3),
                 divergence=NO_LIMIT)
    assert r.completed, r.message
    d = r.diagnostics
    assert d["newton_failures"] > 0 and d["damped_steps"] > 0  # the case the damped method is for
    v = r.v[:, 0]
    if d["halved_steps"] == 0:  # every grid step solves the trapezoidal equation of its own step
        res = v[1:] - v[:-1] - 0.5 * h * (drive.law(v[:-1]) + drive.law(v[1:]))
        assert np.abs(res).max() < 1e-8
    v_star = (np.pi + np.arcsin(0.6)) / 2
    assert abs(v[-1] - v_star) < 1e-6


def test_a_singular_step_is_halved_and_matches_the_half_step_recursion():
    """``a = λ v`` with ``λ h / 2 = 1``: the trapezoidal step at h is singular (its pole), no root; each step is taken
    as two half steps, whose recursion is ``v ← v (1 + λh/4) / (1 − λh/4) = 3 v`` — so ``v_n = 9ⁿ v₀`` exactly."""
    eng = pendulum()
    h, n, lam = 0.25, 6, 8.0
    r = simulate(eng, _still_reference(eng, h, n), _LinearGrowthDrive(lam), dt=h, q0=np.zeros(1),
                 v0=np.full(1, 1e-3), divergence=NO_LIMIT)
    assert r.completed, r.message
    assert r.diagnostics["halved_steps"] == n and r.diagnostics["max_substeps"] == 2
    np.testing.assert_allclose(r.v[:, 0], 1e-3 * 9.0 ** np.arange(n + 1), rtol=1e-9)
    # q: the half steps' trapezoidal positions, q += (h/2)/2 (v + v₊) per half step
    vh = 1e-3 * 3.0 ** np.arange(2 * n + 1)
    qh = np.concatenate([[0.0], np.cumsum(0.25 * h * (vh[:-1] + vh[1:]))])
    np.testing.assert_allclose(r.q[:, 0], qh[::2], rtol=1e-9)


def test_an_unsolvable_step_stops_the_run_and_says_so():
    """With no halving allowed the singular step of the test above cannot be taken: the run stops at the first step,
    with the reason, instead of accepting an unconverged iterate."""
    eng = pendulum()
    r = simulate(eng, _still_reference(eng, 0.25, 6), _LinearGrowthDrive(8.0), dt=0.25, q0=np.zeros(1),
                 v0=np.full(1, 1e-3), divergence=NO_LIMIT, newton=NewtonOptions(max_halvings=0))
    assert not r.completed and not r.success
    assert len(r.time) == 1 and r.diverged_at_s == 0.25
    assert "no solution the damped Newton method finds" in r.message


def test_converged_runs_take_the_modified_newton_steps_only():
    """Where the modified iteration converges (a PD drive on a free-flyer chain) the fallback never runs."""
    eng = free_flyer_chain(2)
    q0 = pin.neutral(eng.model)
    ref = _still_reference(eng, 0.005, 100)
    g = eng.inverse_dynamics(q0, np.zeros(eng.nv), np.zeros(eng.nv))
    ref = ReferenceSamples(ref.time, np.tile(q0, (101, 1)), ref.v, ref.a, np.tile(g, (101, 1)))
    r = simulate(eng, ref, PDDrive(kp=np.full(eng.nv, 50.0), kd=np.full(eng.nv, 5.0)), dt=0.005,
                 v0=np.full(eng.nv, 0.2))
    assert r.completed
    d = r.diagnostics
    assert d["newton_failures"] == 0 and d["damped_steps"] == 0 and d["halved_steps"] == 0


def test_newton_options_are_checked():
    with pytest.raises(ConfigError, match="max_halvings"):
        NewtonOptions(max_halvings=-1)
    with pytest.raises(ConfigError, match="tol"):
        NewtonOptions(tol=0.0)
