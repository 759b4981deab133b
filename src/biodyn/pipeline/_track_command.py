"""``biodyn track``: forward-dynamics tracking of the motion in a ``biodyn id`` output directory.

Reads ``DIR/id_arrays.npz`` (``time``, ``q``, ``tau``, ``model``, ``engine``) and ``DIR/results.json`` (``info``: the
built-in model's height and mass, or the ``.osim`` file), rebuilds the engine, fits the B-spline reference to ``q``,
recomputes the model's ID at every integration instant and simulates one drive with the implicit trapezoidal rule
(or RK4 / semi-implicit Euler, ``--method``). Writes ``OUT/results.json`` (one run record: completion, divergence,
maximum errors, wall time), ``OUT/tracking.npz`` (time series) and ``OUT/report.html`` (figures in the form of
Cuadrado et al. Figs. 4–8, :mod:`biodyn.simulation.figures`) when the model's legs follow a known naming
(:mod:`biodyn.simulation._segments`: the 18-segment model's, OpenSim gait23xx's), which also picks the lumbar frame
and the lower-limb segments of the errors (any other model: every body).

An ``.osim`` model runs on :class:`~biodyn.engines.OpenSimEngine`: the PD gains take its body masses,
the reaction-force error its root translations (a ``FreeJoint`` lists them after the rotations; the force is then in
ground axes, Pinocchio's in the pelvis frame); the figures read its body placements.
"""
from __future__ import annotations

import json
import time as _time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from biodyn.errors import ConfigError, InputFileError
from biodyn.pipeline._id import reload_model
from biodyn.pipeline._tracking import make_drive
from biodyn.progress import progress_counter
from biodyn.results import write_json
from biodyn.simulation._segments import find_lower_limb_segments, find_lumbar_frame
from biodyn.simulation.reference import fit_tracking_reference
from biodyn.simulation.tracking import run_tracking

__all__ = ["IdReference", "read_id_reference", "track_id_reference"]



@dataclass(frozen=True)
class IdReference:
    """The contents of a ``biodyn id`` directory that tracking needs.

    Attributes
    ----------
    engine : Engine
    time : (N,) ndarray [s]
    q : (N, nq) ndarray
    tau : (N, nv) ndarray [N, N·m]
        The directory's ID generalized forces, with the measured ground reactions applied (not used by tracking,
        which has no contact and recomputes the ID of its B-spline reference).
    model : str
    path : Path
    """

    engine: Any
    time: np.ndarray
    q: np.ndarray
    tau: np.ndarray
    model: str
    path: Path


def read_id_reference(directory, /) -> IdReference:
    """Read a ``biodyn id`` output directory (see the module docstring)."""
    d = Path(directory)
    npz, res = d / "id_arrays.npz", d / "results.json"
    for p in (npz, res):
        if not p.exists():
            raise InputFileError(p, "not found: pass the output directory of `biodyn id` (it holds id_arrays.npz "
                                    "and results.json)")
    arrays = np.load(npz, allow_pickle=False)
    for key in ("time", "q", "tau", "model"):
        if key not in arrays:
            raise InputFileError(npz, f"lacks the array {key!r}; found {sorted(arrays.files)}")
    info = json.loads(res.read_text(encoding="utf-8")).get("info", {})
    model = str(arrays["model"])
    engine = reload_model(model, info, source=res).engine  # as the run built it
    t = np.asarray(arrays["time"], dtype=float)
    q = np.asarray(arrays["q"], dtype=float)
    if q.shape != (t.size, engine.nq):
        raise InputFileError(npz, f"q has shape {q.shape}; expected ({t.size}, {engine.nq}) for model {model!r}")
    return IdReference(engine, t, q, np.asarray(arrays["tau"], dtype=float), model, d)


def track_id_reference(*, reference, drive: str, dt: float, out, gain: float | None = None,
                       knot_spacing_s: float | None = 0.05, consistency: str = "bspline", method: str = "trapezoidal",
                       tune_pd_runs: int = 0, quiet: bool = False) -> dict:
    """The ``biodyn track`` command; returns the run record written to ``OUT/results.json``.

    Parameters
    ----------
    reference : path
        A ``biodyn id`` output directory.
    drive : {"open-loop", "pd", "ctc"}
    dt : float [s]
    out : path
    gain : float, optional
        c_p [1/s²] for ``ctc`` (c_d = 2√c_p); K_p of Table I for ``pd``.
    knot_spacing_s : float or None
        B-spline knot spacing (``None``: interpolating quintic spline).
    consistency : {"bspline", "trapezoidal"}
        See :func:`biodyn.simulation.tracking.run_tracking`.
    method : {"trapezoidal", "rk4", "semi-implicit-euler"}
        Integrator (:func:`biodyn.simulation.simulate`); the seed's is the implicit trapezoidal rule.
    tune_pd_runs : int
        ``pd`` only: first tune the ratios of Table I's form for this model, reference and step with that many
        tracking runs (:func:`biodyn.simulation.tune_table_i_gains`, the seed's PD results as targets, left/right
        segment pairs sharing ratios); the record's ``pd_tuning`` gives the table and the search.
    quiet : bool
        No progress output and no summary line.

    Returns
    -------
    dict
        The run record written to ``OUT/results.json``.
    """
    if not (dt > 0):
        raise ConfigError(f"--dt must be > 0 s; got {dt}")
    idr = read_id_reference(reference)
    eng = idr.engine
    t0 = _time.perf_counter()
    ref = fit_tracking_reference(eng, idr.time, idr.q, knot_spacing_s=knot_spacing_s)
    if tune_pd_runs and drive != "pd":
        raise ConfigError(f"--tune-pd tunes the PD drive's gains: use it with --drive pd (got --drive {drive})")
    if tune_pd_runs < 0:
        raise ConfigError(f"--tune-pd must be a number of runs >= 0; got {tune_pd_runs}")
    free_flyer = eng.has("free_flyer_base")  # Table I's gains and the pelvis-frame residual need a free-flyer base
    if tune_pd_runs and not free_flyer:
        raise ConfigError(f"--tune-pd needs a Pinocchio model (the built-in 18seg); {idr.model!r} runs on "
                          f"{eng.name}: run --drive pd without --tune-pd")
    drv = make_drive(eng, drive, pd_kp=350.0 if gain is None else float(gain),
                     ctc_gain=1e3 if gain is None else float(gain))
    seg_names = set(eng.body_names)
    lower = find_lower_limb_segments(seg_names)
    lumbar = find_lumbar_frame(eng.body_names)
    tuning = None
    if tune_pd_runs:
        from biodyn.simulation import PDDrive, TableIGains, table_i_gains, tune_table_i_gains

        with progress_counter(description="PD gain tuning (tracking runs)", total=int(tune_pd_runs),
                              quiet=quiet) as update:
            tuning = tune_table_i_gains(eng, ref, dt=dt, method=method, max_runs=int(tune_pd_runs),
                                        start=TableIGains(kp_base=350.0 if gain is None else float(gain)),
                                        lumbar_frame=lumbar, lower_limb_segments=lower or tuple(seg_names),
                                        progress=update)
        assert isinstance(tuning.table, TableIGains)  # PDTuning.table: the tuned gains
        drv = PDDrive(*table_i_gains(eng, table=tuning.table), coordinates=drv.coordinates)
    with progress_counter(description=f"integration, {method} (steps)", total=None, quiet=quiet) as update:
        run = run_tracking(eng, ref, drv, dt=dt, method=method, consistency=consistency, lumbar_frame=lumbar,
                           lower_limb_segments=lower or tuple(seg_names), progress=update)
    wall = _time.perf_counter() - t0
    e, sim = run.errors, run.simulation
    assert e is not None and sim is not None  # run_tracking with its segment errors (the default) simulates
    record: dict[str, Any] = {
        "drive": drive, "dt_s": float(dt), "gain": None if drive == "open-loop" else
        float(getattr(drv, "cp", 350.0 if gain is None else gain)),
        "reference": consistency, "method": method, "reference_directory": str(Path(reference)), "model": idr.model,
        "completed": bool(sim.completed),
        "diverged_at_fraction_of_cycle": run.diverged_at_fraction_of_cycle,
        "diverged_where": sim.diverged_coordinate,
        "max_position_error_m": e.max_position_error_m, "max_orientation_error_rad": e.max_orientation_error_rad,
        "max_orientation_error_segment": _worst_segment(e),
        "max_reaction_force_error_N": e.max_reaction_force_error_N, "max_torque_error_Nm": e.max_torque_error_Nm,
        "wall_time_s": float(wall), "integration_wall_time_s": float(sim.wall_time_s),
        "realtime_factor": float((sim.time[-1] - sim.time[0]) / sim.wall_time_s)
        if sim.wall_time_s > 0 else None,
        "newton": dict(run.diagnostics),
        "pd_tuning": None if tuning is None else {
            "met_targets": tuning.success, "message": tuning.message, "targets": tuning.diagnostics["targets"],
            "worst_error_over_target": 10.0 ** tuning.objective,
            "start_worst_error_over_target": 10.0 ** tuning.start_objective, "runs": tuning.evaluations,
            "groups": tuning.groups, "table": tuning.table},
        "note": "errors against the model's ID of the B-spline kinematics at the integration instants, without "
                "ground contact (the 6 root actuators carry the reaction, as in Cuadrado et al.); the directory's "
                "own torques include the measured ground reactions and are not used",
    }
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "results.json", record)
    steps = run.reference
    assert steps is not None  # run_tracking returns the reference on the step grid
    np.savez(out / "tracking.npz", time=sim.time, q=sim.q, v=sim.v, tau=sim.tau, q_ref=steps.q[:len(sim.time)],
             tau_ref=steps.tau[:len(sim.time)], position_error=e.position_error,
             orientation_error=e.orientation_error, segment_names=np.array(e.segment_names),
             reaction_force_error=e.reaction_force_error, torque_error=e.torque_error,
             lower_limb_joints=np.array(e.lower_limb_joints))
    if lower and len(sim.time) > 1:
        _write_track_report(out / "report.html", eng, run, record,
                            force_axes="pelvis frame" if free_flyer else "ground axes")
    if not quiet:
        state = "completed" if record["completed"] else (
            f"stopped at {100 * record['diverged_at_fraction_of_cycle']:.1f} % ({record['diverged_where']})")
        print(f"biodyn track: {drive} dt={dt:g} s ({method}) on {idr.model}: {state}; max errors: position "
              f"{e.max_position_error_m:.3g} m, angle {e.max_orientation_error_rad:.3g} rad, reaction force "
              f"{e.max_reaction_force_error_N:.3g} N, lower-limb torque {e.max_torque_error_Nm:.3g} N·m -> {out}")
    return record


def _worst_segment(errors) -> str | None:
    """The segment whose orientation error reaches ``max_orientation_error_rad`` (None without a finite one)."""
    ori = np.asarray(errors.orientation_error, dtype=float)
    if ori.size == 0 or not np.isfinite(ori).any():
        return None
    return str(errors.segment_names[int(np.nanargmax(np.nanmax(ori, axis=0)))])


def _write_track_report(path, engine, run, record, /, *, force_axes):
    from biodyn.report.html import Section, table_html, track_summary_rows, write_report
    from biodyn.simulation.figures import plot_actuation_errors, plot_position_errors, plot_sagittal_angles

    summary = table_html(track_summary_rows(record), header=["quantity", "value"])
    name = f"{record['drive']}, dt = {record['dt_s'] * 1e3:g} ms"
    figs = [plot_sagittal_angles(engine, run, f"{name}: sagittal angles, FDA vs IDA"),
            plot_position_errors(run, f"{name}: FDA − IDA, position level"),
            plot_actuation_errors(run, f"{name}: FDA − IDA, force/torque level", force_axes=force_axes)]
    write_report(path, title=f"biodyn track — {name}", sections=[
        Section("Run", summary + f"<p>{record['note']}</p>"),
        Section("Figures", "", figs, ["Sagittal hip, knee, ankle angles (seed Fig. 4 form).",
                                      "Lumbar point and leg segment orientation errors (Figs. 5/7 form).",
                                      "Lumbar reaction force and lower-limb torque errors (Figs. 6/8 form)."])])
