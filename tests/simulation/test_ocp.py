"""The gait-cycle tracking OCP (issue 14 part 1): the trapezoidal-step action model's derivatives against central
differences, a small contact OCP whose optimum is known (a block at rest on four spheres: zero actuation, zero cost),
the re-simulation identity (biodyn's trapezoidal rule driven by the optimal actuation reproduces the optimum), the
periodicity option, and the Lie Jacobians of ``engines._tangent`` against differences.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest
from _simulation_models import PinEngine

from biodyn.dynamics.contact import ContactDynamics, ContactModel, ContactParameters, ContactSphere, Floor
from biodyn.dynamics.contact_fit import ContactReference
from biodyn.engines._tangent import difference_jacobians, integrate_jacobians
from biodyn.errors import ConfigError
from biodyn.simulation.ocp import (
    OCPOptions,
    OCPSolution,
    OCPWeights,
    PassiveJoints,
    build_tracking_problem,
    compute_ocp_metrics,
    find_gait_cycle,
    open_loop_growth,
    policy_gains,
    replay_policy,
    resimulate,
    solve_tracking_problem,
)
from biodyn.simulation.predict import _BoundedStep

MASS = 10.0
G = 9.81
HALF = 0.1  # sphere centres at (±HALF, −HALF, ±HALF) in the block frame
RADIUS = 0.02


class BlockEngine(PinEngine):
    """A free-flying block (frame "block") on four contact spheres."""

    @property
    def coordinate_bodies(self):
        return ("block",) * 6


def _block_engine():
    m = pin.Model()
    j = m.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root")
    m.appendBodyToJoint(j, pin.Inertia.FromBox(MASS, 2 * HALF, 2 * HALF, 2 * HALF), pin.SE3.Identity())
    m.addFrame(pin.Frame("block", j, 0, pin.SE3.Identity(), pin.FrameType.BODY))
    m.gravity.linear = np.array([0.0, -G, 0.0])
    return BlockEngine(m, name="block")


def _contact(friction=0.5, transition_velocity=1.0):
    """Four spheres under the block's corners (friction as smooth as subject01_walk1's fitted model, v_t = 1 m/s)."""
    par = ContactParameters(stiffness=2e6, dissipation=1.0, static_friction=friction, dynamic_friction=friction,
                            viscous_friction=0.0, transition_velocity=transition_velocity)
    sph = [ContactSphere(f"s{i}", "block", (sx * HALF, -HALF, sz * HALF), RADIUS, par)
           for i, (sx, sz) in enumerate(((1, 1), (1, -1), (-1, 1), (-1, -1)))]
    return ContactModel(tuple(sph), floor=Floor())


def _rest_height(engine, contact):
    """Block origin height at which the four spheres carry the weight (bisection on the vertical contact force)."""
    from biodyn.dynamics.contact import ContactDynamics

    cd = ContactDynamics(contact, engine)

    def fy(y):
        q = engine.neutral()
        q[1] = y
        return cd.forces(q, np.zeros(6)).force[:, 1].sum() - MASS * G

    lo, hi = HALF + RADIUS - 0.01, HALF + RADIUS + 0.001
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if fy(mid) > 0 else (lo, mid)
    return 0.5 * (lo + hi)


def _reference(engine, q_of_t, time):
    Q = np.array([q_of_t(t) for t in time])
    V = np.zeros((time.size, 6))
    F = np.tile([0.0, MASS * G, 0.0], (time.size, 1))
    return ContactReference(engine, time, Q, V, {"r": F}, {"r": np.full((time.size, 3), np.nan)}, {"r": ("block",)},
                            MASS * G, Floor(), measured={"r": np.ones(time.size, bool)})


@pytest.fixture(scope="module")
def block():
    eng = _block_engine()
    contact = _contact()
    y = _rest_height(eng, contact)
    time = np.linspace(0.0, 0.4, 25)

    def q_of_t(t):
        q = eng.neutral()
        q[1] = y
        return q

    return eng, contact, _reference(eng, q_of_t, time), y


def test_integrate_and_difference_jacobians_match_differences(block):
    eng = block[0]
    rng = np.random.default_rng(3)
    q = eng.integrate(eng.neutral(), rng.normal(size=6))
    q1 = eng.integrate(eng.neutral(), rng.normal(size=6))
    dq = rng.normal(size=6)
    J0, J1 = integrate_jacobians(eng, q, dq)
    D0, D1 = difference_jacobians(eng, q, q1)
    s = 1e-6
    for k in range(6):
        e = np.zeros(6)
        e[k] = s
        r = eng.integrate(q, dq)
        fd0 = (eng.difference(r, eng.integrate(eng.integrate(q, e), dq))
               - eng.difference(r, eng.integrate(eng.integrate(q, -e), dq))) / (2 * s)
        fd1 = (eng.difference(r, eng.integrate(q, dq + e)) - eng.difference(r, eng.integrate(q, dq - e))) / (2 * s)
        np.testing.assert_allclose(J0[:, k], fd0, atol=1e-8)
        np.testing.assert_allclose(J1[:, k], fd1, atol=1e-8)
        fdd0 = (eng.difference(eng.integrate(q, e), q1) - eng.difference(eng.integrate(q, -e), q1)) / (2 * s)
        fdd1 = (eng.difference(q, eng.integrate(q1, e)) - eng.difference(q, eng.integrate(q1, -e))) / (2 * s)
        np.testing.assert_allclose(D0[:, k], fdd0, atol=1e-8)
        np.testing.assert_allclose(D1[:, k], fdd1, atol=1e-8)


def _check_model_derivatives(pb, k, x, u, rtol):
    """Central differences of the step (``xnext``) and of the cost against ``Fx``, ``Fu``, ``Lx``, ``Lu``."""
    m = pb.models[k]
    st = pb.state
    d = m.createData()
    m.calc(d, x, u)
    m.calcDiff(d, x, u)
    Fx, Fu, Lx, Lu = (np.array(a) for a in (d.Fx, d.Fu, d.Lx, d.Lu))
    s = 1e-6
    worst = 0.0
    for j in range(st.ndx):
        dx = np.zeros(st.ndx)
        dx[j] = s
        dp, dm = m.createData(), m.createData()
        m.calc(dp, st.integrate(x, dx), u)
        m.calc(dm, st.integrate(x, -dx), u)
        fd = st.diff(np.array(dm.xnext), np.array(dp.xnext)) / (2 * s)
        worst = max(worst, np.abs(fd - Fx[:, j]).max() / (1 + np.abs(Fx[:, j]).max()))
        worst = max(worst, abs((dp.cost - dm.cost) / (2 * s) - Lx[j]) / (1 + abs(Lx[j])))
    for j in range(m.nu):
        du = np.zeros(m.nu)
        du[j] = s
        dp, dm = m.createData(), m.createData()
        m.calc(dp, x, u + du)
        m.calc(dm, x, u - du)
        fd = st.diff(np.array(dm.xnext), np.array(dp.xnext)) / (2 * s)
        worst = max(worst, np.abs(fd - Fu[:, j]).max() / (1 + np.abs(Fu[:, j]).max()))
        worst = max(worst, abs((dp.cost - dm.cost) / (2 * s) - Lu[j]) / (1 + abs(Lu[j])))
    assert worst < rtol
    return worst


@pytest.mark.slow
def test_step_derivatives_match_central_differences_in_sliding_contact(block):
    eng, _, ref, y = block
    contact = _contact(friction=0.8, transition_velocity=0.1)  # a stiff friction law: the hardest derivatives
    pb = build_tracking_problem(ref, contact, t0=0.0, t1=0.1, options=OCPOptions(dt=0.02))
    rng = np.random.default_rng(0)
    x = pb.xs_init[1].copy()
    x[:7] = eng.integrate(x[:7], np.r_[0.0, -0.003, 0.0, 0.05, 0.02, -0.04])  # pressed in, tilted
    x[7:13] = np.r_[0.3, -0.05, 0.1, 0.5, -0.2, 0.3]  # sliding, spinning
    x[13:] = rng.normal(scale=5.0, size=6)
    u = rng.normal(scale=5.0, size=6)
    _check_model_derivatives(pb, 1, x, u, rtol=2e-6)


@pytest.mark.slow
def test_the_bound_barrier_is_zero_inside_and_its_derivatives_match_central_differences(block):
    """The weak-joint bound of ``biodyn predict`` (a quadratic barrier on one coordinate's control) on the block's
    step: inside the bound the cost is the unbounded step's (a bound never active changes nothing); outside it
    adds ``½ w (|u_i| − τ_max)²``; the cost's and the step's derivatives match central differences on both sides."""
    eng, _, ref, y = block
    contact = _contact(friction=0.8, transition_velocity=0.1)
    pb = build_tracking_problem(ref, contact, t0=0.0, t1=0.1, options=OCPOptions(dt=0.02))
    i, lim, sw = 4, 3.0, 0.7
    base = pb.models[1]
    pb.models = [_BoundedStep(m, i, lim) if not m.terminal else m for m in pb.models]
    for m in pb.models[:-1]:
        m.sqrt_weight = sw
    rng = np.random.default_rng(0)
    x = pb.xs_init[1].copy()  # the state of the sliding-contact derivative test above
    x[:7] = eng.integrate(x[:7], np.r_[0.0, -0.003, 0.0, 0.05, 0.02, -0.04])
    x[7:13] = np.r_[0.3, -0.05, 0.1, 0.5, -0.2, 0.3]
    x[13:] = rng.normal(scale=5.0, size=6)
    u = rng.normal(scale=5.0, size=6)
    for ui, excess in ((0.5 * lim, 0.0), (-1.5 * lim, -0.5 * lim)):
        u[i] = ui
        d0, d1 = base.createData(), pb.models[1].createData()
        base.calc(d0, x, u)
        pb.models[1].calc(d1, x, u)
        assert d1.cost == pytest.approx(d0.cost + 0.5 * (sw * excess) ** 2, rel=1e-12)
        _check_model_derivatives(pb, 1, x, u, rtol=2e-6)


@pytest.fixture(scope="module")
def rest_solution(block):
    """The block at rest: known optimum x = x_ref, τ = 0 (the spheres carry the weight), cost 0; warm start off it."""
    eng, contact, ref, y = block
    pb = build_tracking_problem(ref, contact, t0=0.0, t1=0.3, weights=OCPWeights(torque=1.0),
                                options=OCPOptions(dt=0.02, max_iter=60, th_stop=1e-12))
    xs = [x.copy() for x in pb.xs_init]
    us = [u.copy() for u in pb.us_init]
    for x in xs[1:]:
        x[1] += 0.004
        x[13:16] += (5.0, 20.0, -5.0)
    us = [u + np.r_[5.0, 20.0, -5.0, 1.0, -1.0, 0.5] for u in us]
    return solve_tracking_problem(pb, xs_init=xs, us_init=us)


@pytest.mark.slow
def test_rest_ocp_finds_the_known_optimum(rest_solution):
    sol = rest_solution
    assert sol.success and sol.converged
    assert sol.diagnostics["cost"] < 1e-8
    assert np.abs(sol.tau).max() < 1e-3  # N, N·m: the contact carries the block, no actuation
    err = np.abs(sol.q - sol.problem.reference.q).max()
    assert err < 1e-6
    np.testing.assert_allclose(sol.grf["r"][:, 1], MASS * G, rtol=1e-5)
    assert [h["iter"] for h in sol.history] == list(range(len(sol.history)))  # progress per iteration


@pytest.mark.slow
def test_metrics_and_resimulation_identity(block):
    """A non-trivial optimum (the block tracking a sideways sway it cannot follow with its contact alone):
    re-simulating its actuation with biodyn's trapezoidal rule on the OCP grid reproduces it.
    """
    eng, contact, _, y = block
    time = np.linspace(0.0, 0.4, 25)

    def q_of_t(t):
        q = eng.neutral()
        q[0] = 0.02 * np.sin(2 * np.pi * t / 0.4)
        q[1] = y
        return q

    ref = _reference(eng, q_of_t, time)
    pb = build_tracking_problem(ref, contact, t0=0.0, t1=0.3, options=OCPOptions(dt=0.02, max_iter=40))
    sol = solve_tracking_problem(pb)
    met = compute_ocp_metrics(sol)
    assert met["dynamics_defect_max"] < 1e-8
    assert met["nodes"] == 15 and met["iterations"] == sol.iterations
    assert set(met["grf_rms_pct_bw"]) == {"x", "y", "z"}
    re = resimulate(sol)
    assert re["completed"]
    assert re["max_error_m"] < 1e-8 and re["max_error_rad"] < 1e-8
    # a finer grid: the transcription's integration error, small for this slow motion
    fine = resimulate(sol, substeps=4)
    assert fine["completed"] and fine["max_error_m"] < 1e-3


def _sway_solution(eng, contact, y):
    """The block tracking a sideways sway (15 nodes of 0.02 s): a non-trivial optimum, solved in about a second."""
    time = np.linspace(0.0, 0.4, 25)

    def q_of_t(t):
        q = eng.neutral()
        q[0] = 0.02 * np.sin(2 * np.pi * t / 0.4)
        q[1] = y
        return q

    ref = _reference(eng, q_of_t, time)
    pb = build_tracking_problem(ref, contact, t0=0.0, t1=0.3, options=OCPOptions(dt=0.02, max_iter=40))
    return solve_tracking_problem(pb, feedback_gains=True)


def _trajectory_cost(pb, rep):
    """The OCP's cost ``½ Σ ‖r_k‖²`` of a replayed trajectory (its nodes ``x_k`` and controls ``u_k = τ_{k+1}``)."""
    xs = [np.concatenate([q, v, t]) for q, v, t in zip(rep["q"], rep["v"], rep["tau"])]
    return pb.problem.calc(xs, [np.array(t) for t in rep["tau"][1:]])


@pytest.mark.slow
def test_policy_replay_reproduces_the_optimum_and_its_feedback_is_the_locally_optimal_one(block):
    """The optimal policy (torques + FDDP's gains) through biodyn's trapezoidal rule: on the optimum it reproduces the
    trajectory to the Newton tolerance with the feedback term vanishing; from a perturbed start (metamorphic) the
    gains with Crocoddyl's sign ``u = u* − K (x ⊖ x*)`` give a lower cost than no feedback, and the opposite sign a
    higher one (the DDP policy is the locally optimal feedback), and the rotation departs least from the optimum.
    """
    eng, contact, _, y = block
    sol = _sway_solution(eng, contact, y)
    pb = sol.problem
    K = sol.feedback_gains
    assert K is not None and K.shape == (15, 6, 18) and np.abs(K).max() > 1.0
    # the gains recomputed by one backward pass at the trajectory are the stored ones (up to the steps' Newton roots)
    again = policy_gains(dataclasses.replace(sol, feedback_gains=None))
    np.testing.assert_allclose(again, K, rtol=0, atol=1e-7 * np.abs(K).max())
    rep = replay_policy(sol)
    assert rep["completed"] and rep["kind"].startswith("optimal policy")
    assert rep["max_error_m"] < 1e-8 and rep["max_error_rad"] < 1e-8
    assert rep["max_torque_deviation_rel"] < 1e-6
    assert np.isnan(rep["max_joint_torque_deviation_Nm"])  # the block has no joints, only its root's actuation
    assert _trajectory_cost(pb, rep) == pytest.approx(sol.diagnostics["cost"], rel=1e-9)
    # with zero gains the same loop is the open-loop re-simulation of the optimal torques
    zero = replay_policy(sol, gains=np.zeros_like(K))
    assert zero["kind"].startswith("open loop") and zero["max_torque_deviation"] == 0.0
    assert zero["max_error_m"] == pytest.approx(resimulate(sol)["max_error_m"], abs=1e-10)
    v0 = sol.v[0] + 0.01 * np.array([1.0, 0.0, 1.0, 0.0, 2.0, 1.0])  # [m/s, rad/s]
    runs = {name: replay_policy(sol, gains=G, v0=v0) for name, G in (("policy", K), ("open", 0 * K), ("wrong", -K))}
    assert all(r["completed"] for r in runs.values())
    cost = {name: _trajectory_cost(pb, r) for name, r in runs.items()}
    assert cost["policy"] < cost["open"] < cost["wrong"]
    assert runs["policy"]["max_error_rad"] < runs["open"]["max_error_rad"] < runs["wrong"]["max_error_rad"]
    assert runs["policy"]["max_torque_deviation"] > 1e-3  # the feedback acted
    # linear regime: the departure at the end is bounded by the norm of the loop's step-map product (open loop: on
    # (q, v), the actuation held; closed loop: on (q, v, τ) with Φ_k = Fx − Fu K_k)
    ops = eng.ops()
    dv0 = 1e-6 * np.array([1.0, 0.0, 1.0, 0.0, 2.0, 1.0])
    for G, growth in ((K, open_loop_growth(sol, gains=K)), (0 * K, open_loop_growth(sol))):
        r = replay_policy(sol, gains=G, v0=sol.v[0] + dv0)
        dx = np.concatenate([ops.difference(sol.q[-1], r["q"][-1]), r["v"][-1] - sol.v[-1]]
                            + ([r["tau"][-1] - sol.tau[-1]] if G.any() else []))
        assert np.linalg.norm(dx) <= np.exp(growth["ln_growth_from_node"][0]) * np.linalg.norm(dv0) * 1.01
    assert open_loop_growth(sol, gains=K)["loop"] == "closed (optimal policy)"


@pytest.mark.slow
def test_periodicity_option_closes_the_cycle(block):
    """A reference turning about the vertical (not periodic): the periodicity penalty brings the end back."""
    eng, contact, _, y = block
    time = np.linspace(0.0, 0.4, 25)

    def q_of_t(t):
        q = eng.neutral()
        q[1] = y
        q[3:7] = (0.0, np.sin(0.5 * 1.5 * t), 0.0, np.cos(0.5 * 1.5 * t))  # yaw 1.5 rad/s
        return q

    ref = _reference(eng, q_of_t, time)
    gaps = {}
    for per in (0.0, 100.0):
        pb = build_tracking_problem(ref, contact, t0=0.0, t1=0.2, weights=OCPWeights(periodic=per),
                                    options=OCPOptions(dt=0.02, max_iter=40))
        sol = solve_tracking_problem(pb)
        gaps[per] = abs(eng.difference(sol.q[0], sol.q[-1])[4])
        if per:  # the pelvis translation along the floor (x, z) is left free: the body may progress
            pq = pb.models[-1].tg.periodic[1]
            assert pq[0] == 0 and pq[2] == 0 and pq[1] > 0 and np.all(pq[3:] > 0)
    assert gaps[0.0] > 0.05  # rad: it turns without the penalty
    assert gaps[100.0] < 0.2 * gaps[0.0]


def test_bad_windows_and_models_are_refused(block):
    eng, contact, ref, y = block
    with pytest.raises(ConfigError, match="foot strike"):
        find_gait_cycle(ref)  # always loaded: no strike
    with pytest.raises(ConfigError, match="inside the reference"):
        build_tracking_problem(ref, contact, t0=0.3, t1=0.9)
    other = ContactModel((ContactSphere("x", "block", (0, 0, 0), 0.01),))
    ref2 = ContactReference(eng, ref.time, ref.q, ref.v, ref.force, ref.cop, {"r": ("foot",)}, ref.body_weight_N,
                            ref.floor)
    with pytest.raises(ConfigError, match="no sphere on the 'r' foot"):
        build_tracking_problem(ref2, other, t0=0.0, t1=0.1)


def test_ocp_track_cli_refuses_a_missing_reference_in_one_line(tmp_path, capsys):
    from biodyn.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["ocp-track", "--reference", str(tmp_path / "nope"), "--out", str(tmp_path / "o")])
    assert exc.value.code != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "id_arrays.npz" in err[0] and "biodyn id" in err[0]


def test_ocp_track_cli_refuses_a_bad_dt(tmp_path, capsys):
    from biodyn.cli import main

    (tmp_path / "id_arrays.npz").write_bytes(b"")
    with pytest.raises(SystemExit) as exc:
        main(["ocp-track", "--reference", str(tmp_path), "--out", str(tmp_path / "o"), "--dt", "0"])
    assert exc.value.code != 0
    assert "--dt must be > 0 s" in capsys.readouterr().err


# ---------------------------------------------------------------------------------------------- passive joint elements
ARM_MASS, ARM_LEN = 1.0, 0.3


class BlockArmEngine(PinEngine):
    """The block with an arm on a spherical joint at its top (frames "block", "arm")."""

    @property
    def coordinate_bodies(self):
        return ("block",) * 6 + ("arm",) * 3


def _block_arm_engine():
    m = pin.Model()
    j = m.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root")
    m.appendBodyToJoint(j, pin.Inertia.FromBox(MASS, 2 * HALF, 2 * HALF, 2 * HALF), pin.SE3.Identity())
    m.addFrame(pin.Frame("block", j, 0, pin.SE3.Identity(), pin.FrameType.BODY))
    a = m.addJoint(j, pin.JointModelSpherical(), pin.SE3(np.eye(3), np.array([0.0, HALF, 0.0])), "arm")
    m.appendBodyToJoint(a, pin.Inertia.FromCylinder(ARM_MASS, 0.02, ARM_LEN),
                        pin.SE3(np.eye(3), np.array([0.0, 0.5 * ARM_LEN, 0.0])))
    m.addFrame(pin.Frame("arm", a, 0, pin.SE3.Identity(), pin.FrameType.BODY))
    m.gravity.linear = np.array([0.0, -G, 0.0])
    return BlockArmEngine(m, name="block-arm")


def _arm_q(eng, y, rot):
    """Block at height ``y`` (level), the arm rotated by the rotation vector ``rot`` [rad] from upright."""
    q = eng.integrate(eng.neutral(), np.r_[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, rot])
    q[1] = y
    return q


@pytest.fixture(scope="module")
def block_arm():
    eng = _block_arm_engine()
    contact = _contact()
    cd = ContactDynamics(contact, eng)

    def fy(y):
        return cd.forces(_arm_q(eng, y, np.zeros(3)), np.zeros(9)).force[:, 1].sum() - (MASS + ARM_MASS) * G

    lo, hi = HALF + RADIUS - 0.01, HALF + RADIUS + 0.001
    for _ in range(80):  # the height at which the spheres carry block and arm
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if fy(mid) > 0 else (lo, mid)
    y = 0.5 * (lo + hi)
    time = np.linspace(0.0, 0.4, 25)
    Q = np.array([_arm_q(eng, y, (0.0, 0.0, 0.3 * np.sin(2 * np.pi * t / 0.4))) for t in time])
    V = np.array([eng.difference(a, b) for a, b in zip(Q[:-1], Q[1:])] + [np.zeros(9)]) / (time[1] - time[0])
    F = np.tile([0.0, (MASS + ARM_MASS) * G, 0.0], (time.size, 1))
    ref = ContactReference(eng, time, Q, V, {"r": F}, {"r": np.full((time.size, 3), np.nan)}, {"r": ("block",)},
                           (MASS + ARM_MASS) * G, Floor(), measured={"r": np.ones(time.size, bool)})
    return eng, contact, ref


def test_passive_joint_torques_are_the_law_and_their_derivatives_match_central_differences(block_arm):
    eng = block_arm[0]
    rng = np.random.default_rng(5)
    rots = rng.normal(scale=0.3, size=(12, 3))
    window = np.array([_arm_q(eng, 0.12, r) for r in rots])
    d, K = 0.7, np.array([2.0, 5.0, 1.5])
    el = PassiveJoints(damping_Nms_per_rad=d, stiffness_Nm_per_rad={"arm": tuple(K)}).on(eng, window)
    # the rest orientation is the tangent mean of the window about its first sample
    mean = np.mean([eng.difference(window[0], q)[6:] for q in window], axis=0)
    np.testing.assert_allclose(eng.difference(window[0], el.q_rest)[6:], mean, atol=1e-12)
    q = eng.integrate(window[3], rng.normal(scale=0.2, size=9))
    v = rng.normal(size=9)
    tau, dq, dv = el.generalized_force_derivatives(q, v)
    np.testing.assert_array_equal(tau[:6], 0.0)  # nothing on the root (the pelvis residual actuators)
    np.testing.assert_allclose(tau[6:], -d * v[6:] - K * eng.difference(el.q_rest, q)[6:], atol=1e-14)
    np.testing.assert_allclose(el.generalized_forces(el.q_rest, v)[6:], -d * v[6:], atol=1e-12)  # at rest: damper
    s = 1e-6
    for k in range(9):
        e = np.zeros(9)
        e[k] = s
        fq = el.generalized_forces
        fd_q = (fq(eng.integrate(q, e), v) - fq(eng.integrate(q, -e), v)) / (2 * s)
        fd_v = (el.generalized_forces(q, v + e) - el.generalized_forces(q, v - e)) / (2 * s)
        np.testing.assert_allclose(dq[:, k], fd_q, atol=1e-8)
        np.testing.assert_allclose(dv[:, k], fd_v, atol=1e-8)
    # a rest orientation given as a rotation from the neutral configuration
    el2 = PassiveJoints(stiffness_Nm_per_rad={"arm": 3.0}, rest={"arm": (0.0, 0.1, 0.2)}).on(eng, window)
    np.testing.assert_allclose(eng.difference(eng.neutral(), el2.q_rest)[6:], (0.0, 0.1, 0.2), atol=1e-12)


def test_passive_joints_refuse_bad_input_in_one_line(block_arm):
    eng, _, ref = block_arm
    with pytest.raises(ConfigError, match="'knee' is not a joint"):
        PassiveJoints(stiffness_Nm_per_rad={"knee": 1.0}).on(eng, ref.q)
    with pytest.raises(ConfigError, match="'root' is not a joint"):  # the free-flyer carries the residuals
        PassiveJoints(stiffness_Nm_per_rad={"root": 1.0}).on(eng, ref.q)
    with pytest.raises(ConfigError, match="one number or 3"):
        PassiveJoints(stiffness_Nm_per_rad={"arm": (1.0, 2.0)}).on(eng, ref.q)
    with pytest.raises(ConfigError, match=">= 0"):
        PassiveJoints(damping_Nms_per_rad=-0.1)
    with pytest.raises(ConfigError, match=">= 0"):
        PassiveJoints(stiffness_Nm_per_rad={"arm": -1.0})


@pytest.mark.slow
def test_step_derivatives_with_passive_joints_match_central_differences(block_arm):
    eng, contact, ref = block_arm
    opts = OCPOptions(dt=0.02, passive=PassiveJoints(damping_Nms_per_rad=0.5, stiffness_Nm_per_rad={"arm": 4.0}))
    pb = build_tracking_problem(ref, contact, t0=0.0, t1=0.1, options=opts)
    rng = np.random.default_rng(1)
    x = pb.xs_init[1].copy()
    nq, nv = eng.nq, eng.nv
    x[:nq] = eng.integrate(x[:nq], np.r_[0.0, -0.002, 0.0, 0.03, 0.01, -0.02, 0.2, -0.1, 0.3])
    x[nq:nq + nv] = rng.normal(scale=0.3, size=nv)
    x[nq + nv:] = rng.normal(scale=3.0, size=nv)
    _check_model_derivatives(pb, 1, x, rng.normal(scale=3.0, size=nv), rtol=2e-6)


@pytest.mark.slow
def test_passive_joints_act_in_the_ocp_and_in_its_resimulation(block_arm):
    """The passive torques are part of the dynamics of both: the re-simulation of the optimal actuation reproduces
    the optimum with them, and departs from it without them; the reference actuation is ``ID − τ_c − τ_p``."""
    eng, contact, ref = block_arm
    pj = PassiveJoints(damping_Nms_per_rad=2.0, stiffness_Nm_per_rad={"arm": 20.0})
    pb = build_tracking_problem(ref, contact, t0=0.0, t1=0.2, options=OCPOptions(dt=0.02, max_iter=25, passive=pj))
    smp = pb.reference
    k = 4
    tp = pb.dynamics.extra.generalized_forces(smp.q[k], smp.v[k])
    assert np.abs(tp[6:]).max() > 0.5  # N·m: the elements matter along this swing
    tc = pb.dynamics.all.generalized_forces(smp.q[k], smp.v[k])  # contact + passive
    np.testing.assert_allclose(smp.tau[k] + tc, eng.inverse_dynamics(smp.q[k], smp.v[k], smp.a[k]), atol=1e-8)
    sol = solve_tracking_problem(pb)
    re = resimulate(sol)
    assert re["completed"] and re["max_error_rad"] < 1e-8 and re["max_error_m"] < 1e-8
    bare = build_tracking_problem(ref, contact, t0=0.0, t1=0.2, options=OCPOptions(dt=0.02))
    off = resimulate(type(sol)(**{**{f: getattr(sol, f) for f in sol.__dataclass_fields__}, "problem": bare}))
    assert not off["completed"] or off["max_error_rad_reached_span"] > 1e-3
    g = open_loop_growth(sol)
    assert g["ln_growth_from_node"].shape == (len(sol.time) - 1,)
    assert g["ln_growth_max"] == pytest.approx(g["ln_growth_from_node"].max())
    assert g["fastest_coordinate"] in eng.coordinate_names


def test_open_loop_growth_of_a_free_block_is_the_drift_of_the_trapezoidal_rule():
    """A block at rest in the air without gravity: every step map is ``Φ = [[I, h I], [0, I]]`` (a velocity
    perturbation drifts the position), so ``ln ‖Φ^(N−k)‖₂ = ln σ_max([[1, T_k], [0, 1]]) = ln((T_k + √(T_k² + 4))/2)``
    with ``T_k = (N − k) h``, and every continuous-time rate is 0."""
    eng = _block_engine()
    eng.model.gravity.linear = np.zeros(3)
    contact = _contact()
    time = np.linspace(0.0, 0.4, 25)

    def q_of_t(t):
        q = eng.neutral()
        q[1] = 1.0  # [m] far above the floor: no contact force
        return q

    ref = _reference(eng, q_of_t, time)
    pb = build_tracking_problem(ref, contact, t0=0.0, t1=0.2, options=OCPOptions(dt=0.02))
    X = np.array(pb.xs_init)
    nq, nv = eng.nq, eng.nv
    sol = OCPSolution(time=pb.time, q=X[:, :nq], v=X[:, nq:nq + nv], a=np.zeros((len(X), nv)), tau=X[:, nq + nv:],
                      problem=pb)
    g = open_loop_growth(sol)
    T = (len(pb.time) - 1 - np.arange(len(pb.time) - 1)) * pb.h
    np.testing.assert_allclose(g["ln_growth_from_node"], np.log((T + np.sqrt(T**2 + 4)) / 2), rtol=1e-9)
    assert g["ln_growth_max"] == pytest.approx(np.log((0.2 + np.sqrt(0.04 + 4)) / 2), rel=1e-9)
    assert abs(g["fastest_rate_per_s"]) < 1e-9 and abs(g["ln_spectral_radius_sum"]) < 1e-6
