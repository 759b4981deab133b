"""Baseline for ``biodyn bench track``: the same computed-torque tracking run through OpenSim's own integrator.

The 18-segment spec is built as an OpenSim model (:func:`biodyn.engines.build_opensim_model`) with one
``CoordinateActuator`` per coordinate (57, optimal force 1 N or N·m, actuation overridden each step). Every step of
``h``: read ``(q, u)`` from the Manager's state, form the computed-torque command in OpenSim's coordinates::

    u̇_cmd = u̇_ref + c_d (u_ref − u) + c_p E(q) (q_ref − q)

(``E`` maps XYZ body-fixed Euler-angle rates to the parent-frame angular velocity of a Ball/Free joint,
``E = [e_x, R_x(α) e_y, R_x(α) R_y(β) e_z]``; identity for translations), solve OpenSim's
``InverseDynamicsSolver`` for the generalized forces, override the 57 actuations and let ``Manager.integrate``
advance one fixed step (``ExplicitEuler``, the cheapest fixed-step method, so the baseline is OpenSim's best case).
This is the loop an OpenSim user writes for state feedback from Python; the reference (B-spline kinematics mapped to
OpenSim's coordinates) is prepared outside the timing.
"""
from __future__ import annotations

import time

import numpy as np

from biodyn.engines import OpenSimEngine, build_opensim_model, convert_pinocchio_state_to_opensim
from biodyn.engines._opensim import _import_opensim

__all__ = ["run_opensim_ctc"]


def _euler_rate_map(q_rot):
    """(n, 3, 3) maps from XYZ Euler-angle rates to parent-frame angular velocity, for angles (n, 3)."""
    a, b = q_rot[:, 0], q_rot[:, 1]
    E = np.zeros((len(q_rot), 3, 3))
    E[:, 0, 0] = 1.0
    E[:, 1, 1], E[:, 2, 1] = np.cos(a), np.sin(a)
    E[:, 0, 2], E[:, 1, 2], E[:, 2, 2] = np.sin(b), -np.sin(a) * np.cos(b), np.cos(a) * np.cos(b)
    return E


def run_opensim_ctc(spec, reference, /, *, cp: float, dt: float):
    """CTC tracking of ``reference`` (ReferenceSamples on the step grid, Pinocchio convention) in OpenSim.

    Returns
    -------
    wall_s : float
        Wall time of the stepping loop [s].
    max_rotation_error_rad : float
        Largest |q_ref − q| over the Euler-angle coordinates along the run (a sanity check that the run tracks).
    completed : bool
    """
    osim = _import_opensim()
    osim.Logger.setLevelString("error")
    slots = OpenSimEngine(build_opensim_model(spec))
    qi, ui = np.asarray(slots.state_q_index), np.asarray(slots.state_u_index)
    model = build_opensim_model(spec)
    cs = model.getCoordinateSet()
    n = cs.getSize()
    for i in range(n):
        act = osim.CoordinateActuator(cs.get(i).getName())
        act.setName(f"act_{cs.get(i).getName()}")
        act.setOptimalForce(1.0)
        model.addForce(act)
    state = model.initSystem()
    acts = [osim.CoordinateActuator.safeDownCast(model.getForceSet().get(i)) for i in range(n)]
    ref = [convert_pinocchio_state_to_opensim(spec, reference.q[k], reference.v[k], reference.a[k])
           for k in range(len(reference))]
    Qr = np.array([r[0] for r in ref])
    Ur = np.array([r[1] for r in ref])
    Udr = np.array([r[2] for r in ref])
    rot = np.ones(n, dtype=bool)
    rot[3:6] = False  # FreeJoint translations (coordinate order: root rx ry rz tx ty tz, then ball joints)
    rot_idx = np.flatnonzero(rot).reshape(-1, 3)
    cd = 2.0 * np.sqrt(cp)
    st = osim.State(state)
    Q, U = np.zeros(st.getNQ()), np.zeros(st.getNU())
    Q[qi], U[ui] = Qr[0], Ur[0]
    st.setQ(osim.Vector.createFromMat(Q))
    st.setU(osim.Vector.createFromMat(U))
    for a in acts:
        a.overrideActuation(st, True)
        a.setOverrideActuation(st, 0.0)
    solver = osim.InverseDynamicsSolver(model)
    mgr = osim.Manager(model)
    mgr.setIntegratorMethod(osim.Manager.IntegratorMethod_ExplicitEuler)
    mgr.setIntegratorFixedStepSize(dt)
    mgr.setWriteToStorage(False)
    mgr.setRecordStatesTrajectory(False)
    mgr.initialize(st)
    cur = mgr.getState()
    udot = np.zeros(st.getNU())
    applied = np.zeros(n)  # the actuations in the state: the solver returns the forces needed *beyond* them
    max_err, completed = 0.0, True
    t0 = time.perf_counter()
    for k in range(len(reference) - 1):
        q = cur.getQ().to_numpy()[qi]
        u = cur.getU().to_numpy()[ui]
        e = Qr[k] - q
        if not np.all(np.isfinite(e)) or np.max(np.abs(e[rot])) > 0.5:
            completed = False
            break
        max_err = max(max_err, float(np.max(np.abs(e[rot]))))
        ue = e.copy()
        ue[rot_idx] = np.einsum("nij,nj->ni", _euler_rate_map(q[rot_idx]), e[rot_idx])
        udot[ui] = Udr[k] + cd * (Ur[k] - u) + cp * ue
        tau = solver.solve(cur, osim.Vector.createFromMat(udot)).to_numpy()[ui] + applied
        for a, f in zip(acts, tau):
            a.setOverrideActuation(cur, float(f))
        applied = tau
        cur = mgr.integrate(float(reference.time[k + 1] - reference.time[0]))
    wall = time.perf_counter() - t0
    return wall, max_err, completed
