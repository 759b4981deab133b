"""``biodyn bench ocp --json FILE``: the gait-cycle tracking OCP's solve time and where an iteration's time goes.

The problem is ``biodyn reproduce ocp-gait``'s (subject01_walk1, first right-foot cycle, nodes at 1/60 s, the contact
model fitted in the gait layout): solve time, iterations, time per iteration, and the per-node cost of its parts — the
action model's ``calc`` (one trapezoidal step, Newton) and ``calcDiff`` (analytic derivatives, Python on the engine and
contact API), and Crocoddyl's backward pass (C++) — with the OpenMP/BLAS threads at one and at the library default (the
measurement behind running the solve single-threaded). No second solver family is run: CasADi's direct collocation would
need the 57-DOF dynamics and the contact model as CasADi expressions (Pinocchio's CasADi bindings are not in the PyPI
wheel), so only the Crocoddyl figures are reported.
"""
from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

import crocoddyl  # type: ignore[import-untyped]
import numpy as np

from biodyn.datasets import dataset_path
from biodyn.dynamics.contact_fit import fit_contact_model, read_contact_reference
from biodyn.pipeline._contact_track import GAIT_FIT_OPTIONS
from biodyn.results import write_json
from biodyn.simulation.ocp import (
    OCPOptions,
    _single_threaded_blas,
    build_tracking_problem,
    rollout_warm_start,
    solve_tracking_problem,
)

DATASET = "opensim_subject01_walk1"


def _id_folder(tmp: Path) -> Path:
    exp = dataset_path(DATASET) / "experimental"
    subprocess.run([sys.executable, "-m", "biodyn.cli", "id", "--model", "18seg", "--markers",
                    str(exp / "subject01_walk1.trc"), "--static", str(exp / "subject01_static.trc"), "--grf",
                    str(exp / "subject01_walk1_grf.mot"), "--height", "1.8034", "--mass", "72.6", "--method",
                    "bottom-up", "--out", str(tmp), "--quiet"], check=True, capture_output=True)
    return tmp


def _per_node_timings(pb, xs, us, repeats: int = 3) -> dict:
    """Median per-node times [ms] of calc, calcDiff and of the backward pass (one and default threads)."""
    k = len(pb.models) // 2
    m = pb.models[k]
    d = m.createData()
    tc, td = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        m.calc(d, xs[k], us[k])
        t1 = time.perf_counter()
        m.calcDiff(d, xs[k], us[k])
        tc.append(t1 - t0)
        td.append(time.perf_counter() - t1)
    solver = crocoddyl.SolverFDDP(pb.problem)
    solver.setCandidate(xs, us, False)
    solver.calcDiff()
    n = len(pb.models) - 1
    t0 = time.perf_counter()
    solver.backwardPass()
    default = (time.perf_counter() - t0) / n
    with _single_threaded_blas():
        t0 = time.perf_counter()
        solver.backwardPass()
        single = (time.perf_counter() - t0) / n
    return {"calc_ms": 1e3 * float(np.median(tc)), "calc_diff_ms": 1e3 * float(np.median(td)),
            "backward_pass_ms_single_thread": 1e3 * single, "backward_pass_ms_default_threads": 1e3 * default}


def measure(*, quiet: bool = False, max_iter: int = 60) -> dict:
    """Solve the problem once and time its parts; returns the JSON content."""
    with tempfile.TemporaryDirectory() as tmp:
        ref = read_contact_reference(_id_folder(Path(tmp)))
    contact = fit_contact_model(ref.decimated(3), **GAIT_FIT_OPTIONS).contact  # as `reproduce ocp-gait`
    pb = build_tracking_problem(ref, contact, options=OCPOptions(dt=1.0 / 60.0, max_iter=max_iter))
    t0 = time.perf_counter()
    xs, us = rollout_warm_start(pb)
    warm = time.perf_counter() - t0
    with _single_threaded_blas():
        parts = _per_node_timings(pb, xs, us)
    sol = solve_tracking_problem(pb, xs_init=xs, us_init=us,
                                 progress=None if quiet else lambda r: print(f"iter {r['iter']} cost {r['cost']:.4e}"))
    return {"problem": {"nodes": len(pb.models) - 1, "dt_s": pb.h, "nx": int(pb.state.nx), "ndx": int(pb.state.ndx),
                        "nu": int(pb.engine.nv), "cycle_s": [float(pb.time[0]), float(pb.time[-1])]},
            "solver": "crocoddyl FDDP", "warm_start_s": warm, "solve_time_s": sol.solve_time_s,
            "iterations": sol.iterations, "converged": sol.converged,
            "time_per_iteration_s": sol.solve_time_s / max(sol.iterations, 1), "cost": sol.diagnostics["cost"],
            "per_node": parts,
            "other_solver_family": "not run (CasADi needs the dynamics and the contact as CasADi expressions)"}


def run(*, json_path, quiet=False):
    """``biodyn bench ocp --json FILE``: print and write the timings."""
    res = measure(quiet=quiet)
    write_json(json_path, res)
    if not quiet:
        for k in ("solve_time_s", "iterations", "time_per_iteration_s"):
            print(f"{k:<28s} {res[k]:10.3f}")
        for k, v in res["per_node"].items():
            print(f"{k:<36s} {v:8.2f}")
    return res
