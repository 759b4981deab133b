"""``biodyn bench track``: real-time factors of forward-dynamics tracking on the 18-segment 57-DOF model.

Problem: one measured gait cycle of ``opensim_subject01_walk1`` (right heel strike to right heel strike, 1.235 s),
reference as in ``biodyn reproduce cuadrado`` (B-spline of the ``biodyn id`` 18-segment IK, model ID at every step),
dt = 1 ms. Timed (best of ``REPEATS`` runs, wall clock of the integration loop; the machine may be shared, so the
process CPU time of the whole ``simulate`` call — loop plus set-up, e.g. the PD drive's per-step ``Z`` maps — is
reported beside it as ``cpu_best_s``; the reference resampling — B-spline evaluation and one ID per step, done
once before the loop — is timed separately and reported):

* ``realtime_factor_ctc_trapezoidal`` — computed torque (c_p = 1e3), implicit trapezoidal rule (Newton with the
  closed-loop scalar Jacobian: no factorization);
* ``realtime_factor_pd_trapezoidal`` — PD + ID (Table I), implicit trapezoidal rule (ABA-derivative Jacobian, reused);
* ``realtime_factor_semi_implicit`` — computed torque, semi-implicit Euler;
* ``realtime_factor_opensim_ctc`` — the same computed-torque tracking through OpenSim's own fixed-step integrator
  (:mod:`biodyn.bench._opensim_tracking`), and ``speedup_vs_opensim`` = ctc_trapezoidal / opensim;
* ``realtime_factor_contact_trapezoidal`` — tracking with foot–ground contact (issue 13): the ``biodyn id --model
  18seg`` reference of the trial, the contact spheres fitted to it, the per-step QP controller
  (:class:`~biodyn.simulation.contact_tracking.ContactQPDrive`), implicit trapezoidal rule at 1 ms over the right gait
  cycle of the measured forces (one run: wall clock of the integration loop).

Real-time factor = simulated time / wall time. All ratios come from one process run.
"""
from __future__ import annotations

import platform
import time
from pathlib import Path
from typing import Any

import numpy as np

from biodyn.datasets import dataset_path
from biodyn.dynamics.contact_fit import fit_contact_model, read_contact_reference
from biodyn.pipeline._contact_track import GAIT_FIT_OPTIONS, simulate_contact_gait
from biodyn.pipeline._id import run_id
from biodyn.pipeline._walk_reference import DATASET, build_reference
from biodyn.results import write_json
from biodyn.simulation import ComputedTorqueDrive, PDDrive, simulate, table_i_gains

__all__ = ["REPEATS", "measure", "run"]

REPEATS = 9
DT = 1e-3
CP = 1e3


def _best(fn, repeats):
    """(best wall, median wall, best process CPU time, last result) over ``repeats`` calls of ``fn``."""
    walls, cpus, last = [], [], None
    for _ in range(repeats):
        c0 = time.process_time()
        last = fn()
        cpus.append(time.process_time() - c0)
        walls.append(last[0])
    return min(walls), float(np.median(walls)), min(cpus), last


def measure(*, data=None, repeats: int = REPEATS, quiet: bool = True) -> dict:
    """Run the timings; returns the results dict (see the module docstring)."""
    from biodyn.bench._opensim_tracking import run_opensim_ctc

    folder = Path(data) if data is not None else dataset_path(DATASET)
    import tempfile

    with tempfile.TemporaryDirectory() as work:
        engine, cycle, reference, notes = build_reference(folder, workdir=Path(work))
    n_steps = int(np.floor(cycle.duration_s / DT + 1e-9))
    times = cycle.start_s + np.arange(n_steps + 1) * DT
    t0 = time.perf_counter()
    grid = reference.sample(times)
    t_ref = time.perf_counter() - t0
    span = float(times[-1] - times[0])
    kp, kd = table_i_gains(engine)
    out: dict[str, Any] = {"benchmark": "track", "model": "segments18 (57 DOF, Pinocchio)", "dt_s": DT,
                           "simulated_s": span, "steps": n_steps, "repeats": repeats, "reference_resampling_s": t_ref,
                           "python": platform.python_version(), "machine": platform.machine()}
    cases = {
        "ctc_trapezoidal": (ComputedTorqueDrive(CP), "trapezoidal"),
        "pd_trapezoidal": (PDDrive(kp, kd), "trapezoidal"),
        "semi_implicit": (ComputedTorqueDrive(CP), "semi-implicit-euler"),
    }
    for name, (drive, method) in cases.items():
        def one():
            r = simulate(engine, grid, drive, method=method, dt=DT)
            return r.wall_time_s, r
        best, median, cpu, (_, r) = _best(one, repeats)
        out[f"realtime_factor_{name}"] = span / best
        out[f"{name}"] = {"wall_best_s": best, "wall_median_s": median, "us_per_step": 1e6 * best / n_steps,
                          "cpu_best_s": cpu,
                          "realtime_factor_median": span / median, "completed": bool(r.completed),
                          "max_abs_coordinate_error": float(np.nanmax(np.abs(r.error))),
                          "diagnostics": dict(r.diagnostics)}
        if not quiet:
            print(f"  {name:<18s} {1e6 * best / n_steps:8.1f} us/step  RTF {span / best:7.2f}")
    best, median, cpu, (_, err, ok) = _best(lambda: run_opensim_ctc(engine.spec, grid, cp=CP, dt=DT),
                                            max(1, repeats // 2))
    out["realtime_factor_opensim_ctc"] = span / best
    out["opensim_ctc"] = {"wall_best_s": best, "wall_median_s": median, "us_per_step": 1e6 * best / n_steps,
                          "cpu_best_s_including_model_build": cpu,
                          "completed": bool(ok), "max_abs_euler_angle_error_rad": err,
                          "integrator": "OpenSim Manager ExplicitEuler, fixed step, ZOH actuation"}
    out["speedup_vs_opensim"] = out["realtime_factor_ctc_trapezoidal"] / out["realtime_factor_opensim_ctc"]
    out["floors"] = {"realtime_factor_ctc_trapezoidal": {"floor": 10.0,
                                                         "met": out["realtime_factor_ctc_trapezoidal"] >= 10.0},
                     "realtime_factor_semi_implicit": {"floor": 30.0,
                                                       "met": out["realtime_factor_semi_implicit"] >= 30.0}}
    out["reference_source"] = notes["source"]
    out.update(_contact_case(folder, quiet=quiet))
    return out


def _contact_case(folder, *, quiet=True) -> dict:
    """``realtime_factor_contact_trapezoidal`` and its record (module docstring)."""
    import tempfile

    exp = Path(folder) / "experimental"
    with tempfile.TemporaryDirectory() as work:
        idd = Path(work) / "id"
        run_id(model="18seg", markers=exp / "subject01_walk1.trc", static=exp / "subject01_static.trc",
               grf=exp / "subject01_walk1_grf.mot", height_m=1.8034, mass_kg=72.6, method="bottom-up", out=idd,
               quiet=True)
        fitted = fit_contact_model(read_contact_reference(idd).decimated(3), **GAIT_FIT_OPTIONS)
        c0 = time.process_time()
        res, _, _ = simulate_contact_gait(idd, fitted.contact, dt=DT,
                                          keep_belt=GAIT_FIT_OPTIONS.get("belt_range_m_s", 0.0) > 0)
        cpu = time.process_time() - c0
    sim = res.run.simulation
    assert sim is not None  # a contact-tracking run always carries its simulation
    span = float(sim.time[-1] - sim.time[0])
    rtf = span / sim.wall_time_s
    if not quiet:
        print(f"  {'contact_trapezoidal':<18s} {1e6 * sim.wall_time_s / max(1, len(sim.time) - 1):8.1f} us/step  "
              f"RTF {rtf:7.3f}")
    return {"realtime_factor_contact_trapezoidal": rtf,
            "contact_trapezoidal": {"wall_s": float(sim.wall_time_s), "simulated_s": span,
                                    "us_per_step": 1e6 * sim.wall_time_s / max(1, len(sim.time) - 1),
                                    "cpu_s_including_reference_and_outputs": cpu, "completed": bool(sim.completed),
                                    "diagnostics": dict(sim.diagnostics)}}


def run(*, json_path, quiet=False):
    """``biodyn bench track --json FILE``: print and write the ratios."""
    res = measure(quiet=quiet)
    write_json(json_path, res)
    if not quiet:
        for k in ("realtime_factor_ctc_trapezoidal", "realtime_factor_pd_trapezoidal", "realtime_factor_semi_implicit",
                  "realtime_factor_opensim_ctc", "speedup_vs_opensim", "realtime_factor_contact_trapezoidal"):
            print(f"{k:<36s} {res[k]:8.2f}")
    return res
