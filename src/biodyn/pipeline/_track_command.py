"""``biodyn track``: the pipeline with ``output.layout = "track"``, forward-dynamics tracking of a ``biodyn id`` run.

:func:`track_config` turns the command's options into the set-up (``trial.reference`` and ``[tracking]``);
:func:`biodyn.pipeline.run_pipeline` runs it (``biodyn run`` / ``batch`` on a set-up with ``output.layout =
"track"`` run the same stages). The stages (:func:`track_reference`):

1. reload the reference — ``DIR/id_arrays.npz`` (``time``, ``q``, ``tau``, ``model``, ``engine``) and
   ``DIR/results.json`` (``info``: the built-in model's height and mass, or the ``.osim`` file), the engine
   rebuilt as the run built it (:func:`read_id_reference`);
2. tracking — fit the B-spline reference to ``q`` (``tracking.knot_spacing_s``), recompute the model's ID at every
   integration instant and simulate the one drive of ``tracking.drives`` with ``tracking.integrator`` (the implicit
   trapezoidal rule, RK4 or semi-implicit Euler), after tuning Table I's PD ratios when ``tracking.tune_pd_runs``;
   or, with ``tracking.contact_model``, the contact-model tracking of :mod:`biodyn.pipeline._contact_track`;
3. the files — ``OUT/results.json`` (one run record: completion, divergence, maximum errors, wall time),
   ``OUT/tracking.npz`` (time series) and ``OUT/report.html`` (figures in the form of Cuadrado et al. Figs. 4–8,
   :mod:`biodyn.simulation.figures`) when the model's legs follow a known naming
   (:mod:`biodyn.simulation._segments`: the 18-segment model's, OpenSim gait23xx's), which also picks the lumbar
   frame and the lower-limb segments of the errors (any other model: every body).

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

from biodyn.errors import ConfigError, InputFileError, SimulationDivergedError
from biodyn.pipeline._config import PipelineConfig, parse_config
from biodyn.pipeline._id_models import reload_model
from biodyn.pipeline._stages import PipelineResult, run_pipeline
from biodyn.pipeline._tracking import make_drive
from biodyn.progress import progress_counter
from biodyn.report.html import Section, table_html, track_summary_rows, write_report
from biodyn.results import write_json
from biodyn.simulation import PDDrive, TableIGains, table_i_gains, tune_table_i_gains
from biodyn.simulation._segments import find_lower_limb_segments, find_lumbar_frame
from biodyn.simulation.figures import plot_actuation_errors, plot_position_errors, plot_sagittal_angles
from biodyn.simulation.integrators import DivergenceCriterion
from biodyn.simulation.reference import fit_tracking_reference
from biodyn.simulation.tracking import run_tracking

__all__ = ["IdReference", "read_id_reference", "track_config", "track_reference", "track_id_reference"]

#: ``model.kind`` of the back end that tracks a reference, by the ``model`` its ``id_arrays.npz`` records (any other:
#: an ``.osim`` model's stem, ``osim``).
_KIND_OF_MODEL = {"18seg": "gait18"}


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


def _read_reference_files(directory, /) -> tuple[Any, dict, Path]:
    """``DIR/id_arrays.npz`` (opened, its arrays checked), ``DIR/results.json``'s ``info`` and results.json's path."""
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
    return arrays, json.loads(res.read_text(encoding="utf-8")).get("info", {}), res


def read_id_reference(directory, /) -> IdReference:
    """Stage 1 of ``output.layout = "track"``: reload a ``biodyn id`` output directory (see the module docstring)."""
    arrays, info, res = _read_reference_files(directory)
    model = str(arrays["model"])
    engine = reload_model(model, info, source=res).engine  # as the run built it
    t = np.asarray(arrays["time"], dtype=float)
    q = np.asarray(arrays["q"], dtype=float)
    npz = Path(directory) / "id_arrays.npz"
    if q.shape != (t.size, engine.nq):
        raise InputFileError(npz, f"q has shape {q.shape}; expected ({t.size}, {engine.nq}) for model {model!r}")
    return IdReference(engine, t, q, np.asarray(arrays["tau"], dtype=float), model, Path(directory))


def _reference_model(directory, /) -> tuple[str, str]:
    """The ``model.kind`` and ``model.file`` of the back end that tracks the ``biodyn id`` run in ``directory``."""
    arrays, info, res = _read_reference_files(directory)
    model = str(arrays["model"])
    if str(info.get("file", "")).endswith(".osim"):
        return "osim", str(info["file"])
    if model not in _KIND_OF_MODEL:
        reload_model(model, info, source=res)  # refuses a run whose model cannot be rebuilt (planar), naming it
    return _KIND_OF_MODEL.get(model, model), ""


def track_config(reference, /, *, drive: str | None = None, dt: float, gain: float | None = None,
                 knot_spacing_s: float | None = 0.05, consistency: str = "bspline", method: str = "trapezoidal",
                 tune_pd_runs: int = 0, contact=None, belt: str = "contact") -> PipelineConfig:
    """The set-up of ``biodyn track``: ``output.layout = "track"`` on the ``biodyn id`` run in ``reference``.

    ``model.kind`` (and an ``.osim`` model's ``model.file``) are the reference run's; the options fill
    ``trial.reference`` and ``[tracking]``. ``run_pipeline(track_config(...), out=OUT)`` is the command.

    Parameters
    ----------
    reference : path
        A ``biodyn id`` output directory (``trial.reference``).
    drive : {"open-loop", "pd", "ctc"}, optional, keyword-only
        ``tracking.drives = [drive]``; required without ``contact``.
    dt : float [s], keyword-only
        ``tracking.dt_s``.
    gain : float, optional, keyword-only
        ``ctc``: c_p [1/s²] (``tracking.ctc_gain``, c_d = 2√c_p); ``pd``: Table I's K_p [1/s²]
        (``tracking.pd_kp``). Default: the set-up's (1e3, 350).
    knot_spacing_s : float or None, keyword-only
        B-spline knot spacing [s] (``tracking.knot_spacing_s``; ``None`` or 0: the interpolating quintic spline).
    consistency : {"bspline", "trapezoidal"}, keyword-only
        ``tracking.reference_kind`` (:func:`biodyn.simulation.tracking.run_tracking`'s ``consistency``).
    method : {"trapezoidal", "rk4", "semi-implicit-euler"}, keyword-only
        ``tracking.integrator`` (:func:`biodyn.simulation.simulate`).
    tune_pd_runs : int, keyword-only
        ``tracking.tune_pd_runs``: ``pd`` only, tune the ratios of Table I's form first with that many tracking runs
        (:func:`biodyn.simulation.tune_table_i_gains`).
    contact : path, optional, keyword-only
        ``tracking.contact_model``: a contact model (.toml of ``biodyn fit-contact``) instead of ``drive``.
    belt : {"contact", "reference"}, keyword-only
        ``tracking.belt``: with ``contact``, the contact file's belt velocity or the reference's estimate.

    Returns
    -------
    PipelineConfig

    Raises
    ------
    InputFileError
        ``reference`` is not a ``biodyn id`` output directory.
    ConfigError
        An option the layout or the reference's back end refuses (one line naming it and the fix).
    """
    kind, file = _reference_model(reference)
    tracking: dict[str, Any] = {"dt_s": float(dt), "integrator": method, "reference_kind": consistency,
                                "knot_spacing_s": 0.0 if knot_spacing_s is None else float(knot_spacing_s),
                                "tune_pd_runs": int(tune_pd_runs)}
    if contact is not None:
        if drive is not None or gain is not None:
            raise ConfigError("--contact runs its own QP controller (tracking.contact_model): drop --drive and --gain")
        tracking.update(contact_model=str(contact), belt=belt)
    elif drive is None:
        raise ConfigError("biodyn track needs --drive (open-loop, pd or ctc), or --contact FILE (a contact model)")
    else:
        tracking["drives"] = [drive]
        if gain is not None:
            tracking["pd_kp" if drive == "pd" else "ctc_gain"] = float(gain)
    data = {"trial": {"reference": str(reference)}, "model": {"kind": kind, **({"file": file} if file else {})},
            "report": {"enabled": True}, "tracking": tracking, "output": {"layout": "track"}}
    return parse_config(data, source="biodyn track")


def track_reference(cfg: PipelineConfig, /, *, out, quiet: bool = False) -> PipelineResult:
    """The stages of ``output.layout = "track"`` (:func:`biodyn.pipeline.run_pipeline` calls it).

    Parameters
    ----------
    cfg : PipelineConfig
        ``trial.reference`` and ``[tracking]`` (:func:`track_config`, or a set-up file).
    out : path, keyword-only
    quiet : bool, keyword-only
        No progress output and no summary line.

    Returns
    -------
    PipelineResult
        ``results``: the run record written to ``OUT/results.json``; ``success`` True (a run that diverged is a
        result, ``completed`` False; ``tracking.fail_on_divergence`` makes it an error).

    Raises
    ------
    ConfigError
        ``model.kind`` / ``model.file`` are not the reference run's; ``tracking.tune_pd_runs`` on an engine without
        a free-flyer base; a diverged run under ``tracking.fail_on_divergence``.
    """
    reference = cfg.path(cfg.trial.reference)
    assert reference is not None  # parse_config's layout check requires trial.reference
    _check_reference_model(cfg, reference)
    out = Path(out)
    if cfg.tracking.contact_model:
        from biodyn.pipeline._contact_track import track_contact_reference  # the contact model and its QP

        contact = cfg.path(cfg.tracking.contact_model)
        record = track_contact_reference(reference, contact, out=out, dt=cfg.tracking.dt_s, quiet=quiet,
                                         keep_belt=cfg.tracking.belt == "contact", report=cfg.report.enabled)
    else:
        record = _track_drive(cfg, reference, out=out, quiet=quiet)
    done = bool(record["tracking"]["completed"] if "tracking" in record else record["completed"])
    _check_track_divergence(cfg, done, out=out)
    return PipelineResult(success=True, message="tracking " + ("completed" if done else "stopped (diverged)"),
                          results=record, summary={"tracking_completed": done},
                          results_path=out / "results.json",
                          report_path=out / "report.html" if (out / "report.html").exists() else None)


def _check_reference_model(cfg: PipelineConfig, reference, /) -> None:
    """Refuse a set-up whose ``model.kind`` (``model.file``) is not the model of the reference's ``biodyn id`` run."""
    kind, file = _reference_model(reference)
    if kind != cfg.model.kind:
        raise ConfigError(f"trial.reference = {reference!r} holds a `biodyn id` run of model.kind = {kind!r}; the "
                          f"set-up says model.kind = {cfg.model.kind!r}: set model.kind = {kind!r}"
                          + (f" and model.file = {file!r}" if file else ""))
    if file and Path(cfg.path(cfg.model.file) or "").resolve() != Path(file).resolve():
        raise ConfigError(f"trial.reference = {reference!r} is a `biodyn id` run of {file!r}; the set-up says "
                          f"model.file = {cfg.model.file!r}: set model.file = {file!r}")


def _check_track_divergence(cfg: PipelineConfig, completed: bool, /, *, out: Path) -> None:
    """With ``tracking.fail_on_divergence``, a run that did not complete is an error (its files are written)."""
    if cfg.tracking.fail_on_divergence and not completed:
        raise SimulationDivergedError(
            f"{cfg.trial.reference}: tracking did not complete (see {out / 'results.json'}). Use a feedback "
            "drive (pd, ctc), a smaller tracking.dt_s, or set tracking.fail_on_divergence = false to report "
            "divergence without failing")


def track_id_reference(*, reference, drive: str, dt: float, out, gain: float | None = None,
                       knot_spacing_s: float | None = 0.05, consistency: str = "bspline", method: str = "trapezoidal",
                       tune_pd_runs: int = 0, quiet: bool = False) -> dict:
    """The ``biodyn track`` command: ``run_pipeline(track_config(reference, ...), out=out)``; returns the run record.

    Parameters
    ----------
    reference : path, keyword-only
        A ``biodyn id`` output directory.
    drive : {"open-loop", "pd", "ctc"}, keyword-only
    dt : float [s], keyword-only
    out : path, keyword-only
        Output folder (created): ``results.json``, ``tracking.npz``, ``report.html``.
    gain : float, optional, keyword-only
        c_p [1/s²] for ``ctc`` (c_d = 2√c_p); K_p of Table I [1/s²] for ``pd``.
    knot_spacing_s : float or None, keyword-only
        B-spline knot spacing [s] (``None``: interpolating quintic spline).
    consistency : {"bspline", "trapezoidal"}, keyword-only
        See :func:`biodyn.simulation.tracking.run_tracking`.
    method : {"trapezoidal", "rk4", "semi-implicit-euler"}, keyword-only
        Integrator (:func:`biodyn.simulation.simulate`).
    tune_pd_runs : int, keyword-only
        ``pd`` only: tune Table I's ratios first with that many tracking runs (the record's ``pd_tuning``).
    quiet : bool, keyword-only
        No progress output and no summary line.

    Returns
    -------
    dict
        The run record written to ``OUT/results.json``.
    """
    cfg = track_config(reference, drive=drive, dt=dt, gain=gain, knot_spacing_s=knot_spacing_s,
                       consistency=consistency, method=method, tune_pd_runs=tune_pd_runs)
    return run_pipeline(cfg, out=out, quiet=quiet).results


def _track_drive(cfg: PipelineConfig, reference: str, /, *, out: Path, quiet: bool) -> dict:
    """Stages 1–3 with one drive (see the module docstring); returns the run record written to results.json."""
    tc = cfg.tracking
    (drive,) = tc.drives
    drive = drive.replace("_", "-")  # the record spells the drive as the command line does
    dt, method, consistency = tc.dt_s, tc.integrator, tc.reference_kind
    idr = read_id_reference(reference)
    eng = idr.engine
    t0 = _time.perf_counter()
    ref = fit_tracking_reference(eng, idr.time, idr.q, knot_spacing_s=tc.knot_spacing_s or None)
    free_flyer = eng.has("free_flyer_base")  # Table I's gains and the pelvis-frame residual need a free-flyer base
    if tc.tune_pd_runs and not free_flyer:
        raise ConfigError(f"--tune-pd needs a Pinocchio model (the built-in 18seg); {idr.model!r} runs on "
                          f"{eng.name}: run --drive pd without --tune-pd")
    drv = make_drive(eng, drive, pd_kp=tc.pd_kp, pd_kd=tc.pd_kd, pd_coordinates=tc.pd_coordinates,
                     ctc_gain=tc.ctc_gain)
    seg_names = set(eng.body_names)
    lower = find_lower_limb_segments(seg_names)
    lumbar = find_lumbar_frame(eng.body_names)
    divergence = DivergenceCriterion(rotation_rad=tc.divergence_threshold_rad)
    tuning = None
    if tc.tune_pd_runs:
        with progress_counter(description="PD gain tuning (tracking runs)", total=int(tc.tune_pd_runs),
                              quiet=quiet) as update:
            tuning = tune_table_i_gains(eng, ref, dt=dt, method=method, max_runs=int(tc.tune_pd_runs),
                                        start=TableIGains(kp_base=tc.pd_kp),
                                        lumbar_frame=lumbar, lower_limb_segments=lower or tuple(seg_names),
                                        progress=update)
        assert isinstance(tuning.table, TableIGains)  # PDTuning.table: the tuned gains
        drv = PDDrive(*table_i_gains(eng, table=tuning.table), coordinates=drv.coordinates)
    with progress_counter(description=f"integration, {method} (steps)", total=None, quiet=quiet) as update:
        run = run_tracking(eng, ref, drv, dt=dt, method=method, consistency=consistency, lumbar_frame=lumbar,
                           lower_limb_segments=lower or tuple(seg_names), divergence=divergence, progress=update)
    wall = _time.perf_counter() - t0
    e, sim = run.errors, run.simulation
    assert e is not None and sim is not None  # run_tracking with its segment errors (the default) simulates
    record: dict[str, Any] = {
        "drive": drive, "dt_s": float(dt), "gain": None if drive == "open-loop" else
        float(getattr(drv, "cp", tc.pd_kp)),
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
    if lower and len(sim.time) > 1 and cfg.report.enabled:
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
