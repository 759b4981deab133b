"""OpenSim InverseDynamicsSolver on the 18-segment 57-DOF model: agreement with Pinocchio and time per frame.

Run: ``.venv/bin/python benchmarks/bench_opensim_baseline.py [N_FRAMES]``. Prints the largest relative
difference of OpenSim's mass matrix (vs ``pin.crba``) and generalized forces (vs ``pin.rnea``), mapped to
Pinocchio's velocity convention, over N random states; OpenSim's seconds per frame
(:func:`biodyn.bench._opensim_baseline.time_opensim_id`) and a bare ``pin.rnea`` loop's over the same frames,
timed in this process.
"""
from __future__ import annotations

import sys
import time

import numpy as np
import pinocchio as pin

from biodyn.bench._opensim_baseline import solve_opensim_id, time_opensim_id
from biodyn.dynamics.opensim_engine import OpenSimEngine
from biodyn.models.osim_build import (build_opensim_model, compute_opensim_velocity_map,
                                      convert_pinocchio_state_to_opensim)
from biodyn.models.segments18 import build_pinocchio_model, segments18_spec


def main(n_frames: int = 200) -> None:
    spec = segments18_spec(height_m=1.803, mass_kg=72.6)
    model = build_pinocchio_model(spec)
    data = model.createData()
    rng = np.random.default_rng(2026)
    Q = np.array([pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq)) for _ in range(n_frames)])
    V = rng.normal(size=(n_frames, model.nv))
    A = 3 * rng.normal(size=(n_frames, model.nv))
    ref = np.array([pin.rnea(model, data, q, v, a) for q, v, a in zip(Q, V, A)])
    tau = solve_opensim_id(spec, Q, V, A)
    rel = np.max(np.abs(tau - ref), axis=1) / np.max(np.abs(ref), axis=1)
    engine = OpenSimEngine(build_opensim_model(spec))
    rel_m = 0.0
    for q in Q[:50]:
        M = np.array(pin.crba(model, data, q))
        M = np.triu(M) + np.triu(M, 1).T
        T = compute_opensim_velocity_map(spec, q)
        M_os = engine.mass_matrix(convert_pinocchio_state_to_opensim(spec, q)[0])
        rel_m = max(rel_m, float(np.max(np.abs(T.T @ M_os @ T - M)) / np.max(np.abs(M))))
    t_os = time_opensim_id(spec, Q, V, A, repeats=5)
    best = np.inf
    for _ in range(5):
        t0 = time.perf_counter()
        for q, v, a in zip(Q, V, A):
            pin.rnea(model, data, q, v, a)
        best = min(best, (time.perf_counter() - t0) / n_frames)
    print(f"frames: {n_frames}; OpenSim ID vs pin.rnea: max relative difference {rel.max():.2e}; "
          f"OpenSimEngine M vs pin.crba (first 50): {rel_m:.2e}")
    print(f"OpenSim InverseDynamicsSolver: {t_os * 1e6:.1f} us/frame; pin.rnea loop: {best * 1e6:.1f} us/frame; "
          f"ratio {t_os / best:.2f}")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 200)
