"""Baseline for ``biodyn bench id``: OpenSim's ``InverseDynamicsSolver`` on the same model, per frame.

:func:`time_opensim_id` builds the spec as an OpenSim model (:func:`biodyn.engines.build_opensim_model`),
maps every Pinocchio frame ``(q, v, a)`` to OpenSim's state slots once (outside the timing), then times the loop an
OpenSim user would write: ``State.setQ``, ``State.setU``, ``InverseDynamicsSolver.solve(state, udot)`` (which
realises the state to Dynamics and includes gravity). The conversions are prebuilt ``opensim.Vector`` objects, so
the figure is OpenSim's own cost plus the unavoidable Python call overhead — the fair baseline for a Python
library. The result is the best of ``repeats`` runs (seconds per frame).
"""
from __future__ import annotations

import time

import numpy as np

from biodyn.engines import (
    OpenSimEngine,
    build_opensim_model,
    compute_opensim_velocity_map,
    convert_pinocchio_state_to_opensim,
)
from biodyn.engines._opensim import _import_opensim
from biodyn.errors import ShapeError

__all__ = ["time_opensim_id", "solve_opensim_id"]


def _prepare(spec, q, v, a):
    """(state, solver, frames as prebuilt opensim Vectors, engine) for the frames ``(q, v, a)``."""
    q, v, a = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (q, v, a))
    if not (q.shape[0] == v.shape[0] == a.shape[0]) or v.shape != a.shape:
        raise ShapeError(f"q, v, a must have the same number of frames and v, a the same shape; found {q.shape}, "
                         f"{v.shape}, {a.shape}")
    osim = _import_opensim()
    engine = OpenSimEngine(build_opensim_model(spec))
    state = osim.State(engine.model.getWorkingState())
    solver = osim.InverseDynamicsSolver(engine.model)
    qi, ui = engine.state_q_index, engine.state_u_index
    nQ, nU = state.getNQ(), state.getNU()
    frames = []
    for k in range(q.shape[0]):
        qo, vo, ao = convert_pinocchio_state_to_opensim(spec, q[k], v[k], a[k])
        Q, U, Ud = np.zeros(nQ), np.zeros(nU), np.zeros(nU)
        Q[qi], U[ui], Ud[ui] = qo, vo, ao
        frames.append(tuple(osim.Vector.createFromMat(x) for x in (Q, U, Ud)))
    return state, solver, frames, engine


def solve_opensim_id(spec, q, v, a, /) -> np.ndarray:
    """OpenSim ``InverseDynamicsSolver`` generalized forces of the frames, mapped to Pinocchio's ``v`` (N, nv).

    The computation :func:`time_opensim_id` times; ``tau_pin = Tᵀ tau_os`` (:func:`compute_opensim_velocity_map`).
    """
    state, solver, frames, engine = _prepare(spec, q, v, a)
    q = np.atleast_2d(np.asarray(q, dtype=float))
    out = []
    for k, (Q, U, Ud) in enumerate(frames):
        state.setQ(Q)
        state.setU(U)
        tau_os = solver.solve(state, Ud).to_numpy()[engine.state_u_index]
        out.append(compute_opensim_velocity_map(spec, q[k]).T @ tau_os)
    return np.array(out)


def time_opensim_id(spec, q, v, a, /, *, repeats: int = 3) -> float:
    """Seconds per frame of OpenSim's inverse dynamics over the frames ``(q, v, a)``.

    Parameters
    ----------
    spec : ModelSpec
        The model (e.g. :func:`biodyn.models.segments18.segments18_spec`).
    q : (N, nq) ndarray
        Pinocchio configurations (free-flyer + quaternions) of the spec's Pinocchio model.
    v, a : (N, nv) ndarray
        Pinocchio velocities and accelerations.
    repeats : int, keyword-only
        Timed passes over the frames; the fastest is returned.

    Returns
    -------
    float
        [s] per frame.
    """
    state, solver, frames, engine = _prepare(spec, q, v, a)  # keep engine: it owns the model the solver uses
    best = np.inf
    for _repeat in range(max(1, int(repeats))):
        t0 = time.perf_counter()
        for Q, U, Ud in frames:
            state.setQ(Q)
            state.setU(U)
            solver.solve(state, Ud)
        best = min(best, (time.perf_counter() - t0) / len(frames))
    del engine
    return float(best)
