"""``biodyn bench id``: optimal accelerations + inverse dynamics per frame on the 57-DOF model, against baselines.

What is timed (same frames, same process, best of interleaved repeats):

* **biodyn** — :func:`~biodyn.estimation.optimal3d.estimate_optimal_accelerations_3d` on the 18-segment,
  57-DOF model (:func:`~biodyn.models.segments18.build_18seg`) with two plate wrenches on the feet and ISO-GUM
  weights given — the whole library call and everything it returns (optimal accelerations, joint moments, residuals
  before/after in generalized and ground form, seed-1 absolute torques, diagnostics). With the native kernel
  (:mod:`biodyn.engines._native`, built at install; the JSON's ``kernel`` says which path ran) the per-frame work is one
  C++ call over all frames: Newton–Euler with the measured accelerations and the plate loads, the base rows of ``M``
  from composite inertias, the 6×6 Woodbury solve and ``M Δa``. With ``num_threads=1`` (the library default) and
  ``num_threads=2``. Also bottom-up ID alone (:func:`~biodyn.dynamics.inverse3d.compute_inverse_dynamics_3d`, Python
  path: one ``computeJointJacobians`` per frame + one ``pin.rneaInParallel``).
* **pin.rnea loop** — ``for k in range(N): pin.rnea(model, data, q[k], v[k], a[k])`` (no external forces, nothing
  else): ``ratio_vs_pin_rnea_loop`` = biodyn / this (floor ≤ 2).
* **OpenSim** — ``InverseDynamicsSolver.solve`` on the same model built in OpenSim
  (:func:`biodyn.bench._opensim_baseline.time_opensim_id`): ``speedup_vs_opensim`` = OpenSim / biodyn (floor ≥ 10).

Clocks: ``us_per_frame`` is process CPU time (``time.process_time``, all threads — what the work costs, robust to
other processes on a shared machine); ``us_per_frame_wall`` is wall-clock (``time.perf_counter``), the only clock
on which a second thread can win. The headline ratios use the single-thread CPU figures; the two-thread figures
are reported next to them as ``*_2threads_wall``.

Frames: N configurations of a smooth synthetic gait-like motion about the standing pose (random smooth joint
excursions of ~0.3 rad, pelvis translating at 1.2 m/s), velocities and accelerations from the same path.

Writes ``us_per_frame`` / ``us_per_frame_wall`` per method, the ratios, ``floors`` and ``pass``, ``kernel`` (which
path ran) and the machine; what was measured on the development machine is quoted in the README.
"""
from __future__ import annotations

import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from biodyn.dynamics.inverse3d import compute_inverse_dynamics_3d
from biodyn.estimation.optimal3d import estimate_optimal_accelerations_3d, plate_wrench_covariance
from biodyn.models.segments18 import standing_configuration
from biodyn.results import write_json
from biodyn.trial import Wrench

__all__ = ["run", "measure_id_benchmark", "FLOORS"]

FLOORS = {"ratio_vs_pin_rnea_loop": 2.0, "speedup_vs_opensim": 10.0}


def _frames(n: int, seed: int = 2002):
    """q (n, 75), v, a (n, 57) of a smooth gait-like path on the 18-segment model; and the engine."""
    import pinocchio as pin

    from biodyn.engines import build_18seg  # here: it loads Pinocchio, after measure_id_benchmark set OMP_WAIT_POLICY

    eng = build_18seg(height_m=1.80, mass_kg=75.0)
    m = eng.model
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 100.0
    f = rng.uniform(0.5, 2.0, size=m.nv)
    ph = rng.uniform(0, 2 * np.pi, size=m.nv)
    amp = np.full(m.nv, 0.3)
    amp[:3] = 0.02
    w = 2 * np.pi * f
    d = amp * np.sin(np.outer(t, w) + ph)
    dd = amp * w * np.cos(np.outer(t, w) + ph)
    ddd = -amp * w**2 * np.sin(np.outer(t, w) + ph)
    d[:, 0] += 1.2 * t
    dd[:, 0] += 1.2
    q0 = standing_configuration(eng.spec)
    arg = pin.ArgumentPosition.ARG1
    q = np.array([pin.integrate(m, q0, x) for x in d])
    v = np.empty((n, m.nv))
    a = np.empty((n, m.nv))
    h = 1e-6
    for k in range(n):  # v = J(d) ḋ, a = J(d) d̈ + (∂J/∂d · ḋ) ḋ on the chart q0 ⊕ d
        Jk = pin.dIntegrate(m, q0, d[k], arg)
        dJ = (pin.dIntegrate(m, q0, d[k] + h * dd[k], arg) - pin.dIntegrate(m, q0, d[k] - h * dd[k], arg)) / (2 * h)
        v[k] = Jk @ dd[k]
        a[k] = Jk @ ddd[k] + dJ @ dd[k]
    return eng, t, q, v, a


def _best_interleaved(fns: dict, repeats: int) -> tuple[dict, dict]:
    """Best (min over repeats) process CPU time (all threads) and wall time of each function, interleaved."""
    cpu = {k: np.inf for k in fns}
    wall = {k: np.inf for k in fns}
    for _ in range(repeats):
        for k, fn in fns.items():
            w0, c0 = time.perf_counter(), time.process_time()
            fn()
            cpu[k] = min(cpu[k], time.process_time() - c0)
            wall[k] = min(wall[k], time.perf_counter() - w0)
    return cpu, wall


def measure_id_benchmark(*, n_frames: int = 500, repeats: int = 7, opensim: bool = True) -> dict:
    """Run the timings of the module docstring; returns the results dict (µs per frame and ratios).

    Pinocchio's threads are OpenMP (libgomp), which by default spin-waits; on a machine whose other core is busy
    that makes ``num_threads=2`` several times *slower* than one thread. When Pinocchio is not loaded yet, the
    benchmark sets ``OMP_WAIT_POLICY=PASSIVE`` (unless the user set it) before loading it, and records the policy.
    """
    if "pinocchio" not in sys.modules:
        os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
        policy = os.environ["OMP_WAIT_POLICY"]
    else:
        policy = os.environ.get("OMP_WAIT_POLICY", "libgomp default (pinocchio was loaded before the benchmark)")
    import pinocchio as pin

    eng, t, q, v, a = _frames(n_frames)
    m = eng.model
    d = m.createData()
    n = n_frames
    W = [Wrench(t, np.tile([20.0, 380.0, 5.0], (n, 1)), np.tile([0.0, 2.0, 0.0], (n, 1)),
                np.tile([0.1 + 0.3 * s, 0.0, 0.1 * s], (n, 1)), applied_to=b)
         for s, b in ((1.0, "hindfoot_r"), (-1.0, "forefoot_l"))]
    cov = sum(plate_wrench_covariance(force_sigma_N=[0.29, 0.87, 0.29], moment_sigma_Nm=0.87, origin=w.point[0])
              for w in W)
    sig_a = np.full(m.nv, 0.5)

    def bare():
        for k in range(n):
            pin.rnea(m, d, q[k], v[k], a[k])

    def optimal(threads=1):
        return estimate_optimal_accelerations_3d(eng, q, v, a, wrenches=W, sigma_a=sig_a, base_covariance=cov,
                                                 num_threads=threads)

    fns = {"pin_rnea_loop": bare, "optimal_plus_id": optimal, "optimal_plus_id_2threads": lambda: optimal(2),
           "bottom_up_id": lambda: compute_inverse_dynamics_3d(eng, q, v, a, wrenches=W)}
    if opensim:
        from biodyn.bench._opensim_baseline import _prepare, time_opensim_id

        state, solver, os_frames, _ = _prepare(eng.spec, q, v, a)

        def opensim_loop():  # the loop time_opensim_id times: setQ, setU, InverseDynamicsSolver.solve
            for Q, U, Ud in os_frames:
                state.setQ(Q)
                state.setU(U)
                solver.solve(state, Ud)

        fns["opensim_id_solver"] = opensim_loop
    one, two = optimal(1), optimal(2)
    cpu, wall = _best_interleaved(fns, repeats)
    us = {k: 1e6 * x / n for k, x in cpu.items()}
    usw = {k: 1e6 * x / n for k, x in wall.items()}
    res = {
        "n_frames": n, "repeats": repeats, "model": {"nq": int(m.nq), "nv": int(m.nv), "bodies": 18},
        "timing": "best of interleaved repeats; us_per_frame = process CPU time (all threads), us_per_frame_wall = "
                  "wall clock; headline ratios from the single-thread CPU figures",
        "us_per_frame": us, "us_per_frame_wall": usw,
        "ratio_vs_pin_rnea_loop": us["optimal_plus_id"] / us["pin_rnea_loop"],
        "ratio_vs_pin_rnea_loop_wall": usw["optimal_plus_id"] / usw["pin_rnea_loop"],
        "ratio_vs_pin_rnea_loop_2threads_wall": usw["optimal_plus_id_2threads"] / usw["pin_rnea_loop"],
        "bottom_up_ratio_vs_pin_rnea_loop": us["bottom_up_id"] / us["pin_rnea_loop"],
        "threads_agree_max_abs_tau": float(np.max(np.abs(one.inverse_dynamics.tau - two.inverse_dynamics.tau))),
        "check_residual_after_over_before": float(np.linalg.norm(one.residual_after)
                                                  / np.linalg.norm(one.residual_before)),
        "kernel": one.diagnostics["kernel"], "kernel_2threads": two.diagnostics["kernel"],
        "omp_wait_policy": policy, "floors": FLOORS,
        "machine": {"python": platform.python_version(), "processor": platform.machine(), "cpu_count": os.cpu_count()},
    }
    if opensim:
        res["speedup_vs_opensim"] = us["opensim_id_solver"] / us["optimal_plus_id"]
        res["speedup_vs_opensim_wall"] = usw["opensim_id_solver"] / usw["optimal_plus_id"]
        res["speedup_vs_opensim_2threads_wall"] = usw["opensim_id_solver"] / usw["optimal_plus_id_2threads"]
        res["bottom_up_speedup_vs_opensim"] = us["opensim_id_solver"] / us["bottom_up_id"]
        res["opensim_helper_time_opensim_id_wall_us"] = 1e6 * time_opensim_id(eng.spec, q, v, a, repeats=3)
    res["pass"] = {"ratio_vs_pin_rnea_loop": bool(res["ratio_vs_pin_rnea_loop"] <= FLOORS["ratio_vs_pin_rnea_loop"])}
    if "speedup_vs_opensim" in res:
        res["pass"]["speedup_vs_opensim"] = bool(res["speedup_vs_opensim"] >= FLOORS["speedup_vs_opensim"])
    return res


def run(*, json_path, quiet: bool = False) -> dict:
    """Entry point of ``biodyn bench id --json FILE``."""
    res = measure_id_benchmark()
    Path(json_path).parent.mkdir(parents=True, exist_ok=True)
    write_json(json_path, res)
    if not quiet:
        u, w = res["us_per_frame"], res["us_per_frame_wall"]
        print(f"bench id ({res['n_frames']} frames, 57 DOF, µs/frame CPU): optimal+ID {u['optimal_plus_id']:.2f} "
              f"(2 threads, wall {w['optimal_plus_id_2threads']:.2f}), bottom-up ID {u['bottom_up_id']:.2f}, bare "
              f"pin.rnea loop {u['pin_rnea_loop']:.2f}, OpenSim {u.get('opensim_id_solver', float('nan')):.1f} -> "
              f"ratio_vs_pin_rnea_loop {res['ratio_vs_pin_rnea_loop']:.2f} (2 threads, wall "
              f"{res['ratio_vs_pin_rnea_loop_2threads_wall']:.2f}; floor ≤ 2), speedup_vs_opensim "
              f"{res.get('speedup_vs_opensim', float('nan')):.1f} (2 threads, wall "
              f"{res.get('speedup_vs_opensim_2threads_wall', float('nan')):.1f}; floor ≥ 10); path: {res['kernel']}")
    return res
