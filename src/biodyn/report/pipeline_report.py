"""results.json and report.html of the pipeline (:func:`biodyn.pipeline.run_pipeline`).

``results.json`` is a pure function of the set-up and the input files: no wall times, no absolute paths, keys
sorted, floats written by ``repr`` — the same input gives the same bytes.
"""
from __future__ import annotations

import ast
import html
from pathlib import Path
from typing import Any

import numpy as np

from biodyn.dynamics.clinical_gait import clinical_gait_of_c3d
from biodyn.io._toml import config_to_dict
from biodyn.kinematics.angles import align_angles
from biodyn.metrics import compute_relative_rms_error
from biodyn.report.checklist import check_residual_force, edge_frames_of_filter, grade_residuals, list_failures
from biodyn.report.clinical_report import clinical_sections

__all__ = ["build_results", "write_pipeline_report"]

_GRADE_ORDER = {"n/a": -1, "pass": 0, "marginal": 1, "fail": 2}


def _relative_rms(a, b):
    """Eq. (10′) of Cahouët et al. (2002) (:func:`biodyn.metrics.compute_relative_rms_error`) on the finite samples."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    m = np.isfinite(a) & np.isfinite(b)
    return float(compute_relative_rms_error(a[m], b[m])) if m.any() else float("nan")


def _rms(x, axis=0):
    return np.sqrt(np.nanmean(np.asarray(x, dtype=float) ** 2, axis=axis))


def _per(names, values):
    return {n: float(v) for n, v in zip(names, values)}


def _method_entry(name, r, backend, prepared, sigma, truth, edge_frames=0):
    if not r.success:
        return {"success": False, "error": r.message, "error_type": r.diagnostics.get("error_type", "")}
    joints = backend.joint_names
    e = {"success": True, "message": r.message, "diagnostics": r.diagnostics,
         "peak_moment_Nm": _per(joints, np.nanmax(np.abs(r.moments), axis=0)),
         "rms_moment_Nm": _per(joints, _rms(r.moments))}
    rows = grade_residuals(r.residual_force, r.residual_moment, force_labels=backend.residual_force_labels,
                           moment_labels=backend.residual_moment_labels, edge_frames=edge_frames)
    e["residuals"] = rows
    e["worst_residual_grade"] = max((x["grade"] for x in rows), key=_GRADE_ORDER.get, default="n/a")
    if r.ground_reaction is not None and np.isfinite(r.ground_reaction).any():
        measured = (backend.measured_ground_reaction(prepared) if r.measured_ground_reaction is None
                    else r.measured_ground_reaction)
        e["grf_rel_rms_pct"] = {row: _relative_rms(r.ground_reaction[:, j], measured[:, j])
                                for j, row in enumerate(backend.plate_labels) if row in prepared.available_rows}
    if name in sigma:
        e["mean_sigma_Nm"] = _per(joints, np.mean(sigma[name], axis=0))
    if truth.get("moments") is not None:
        e["moment_rms_vs_truth_Nm"] = _per(joints, _rms(r.moments - truth["moments"]))
    return e


def _tracking_entry(run, names):
    if not run.success and run.error is None:
        return {"success": False, "error": run.message, "completed": False}
    err = np.asarray(run.error)
    deg = np.degrees(err)
    return {"success": run.success, "message": run.message, "completed": bool(run.completed),
            "diverged_at_s": run.diverged_at_s, "n_steps": int(err.shape[0]),
            "rms_error_deg": _per(names, _rms(deg)), "max_error_deg": _per(names, np.max(np.abs(deg), axis=0)),
            "diagnostics": run.diagnostics}


def build_results(state, /, *, version: str) -> tuple[dict, dict]:
    """The results.json document and the one-row batch summary.

    Parameters
    ----------
    state : biodyn.pipeline.PipelineState
        What the stages produced.
    version : str, keyword-only
        biodyn version written into the document.

    Returns
    -------
    results : dict
        ``success`` (False with the reasons in ``failures``: :func:`biodyn.pipeline.list_failures`), ``task_checks``
        (whether the trial is the model's task, thresholds included), ``residual_check`` (the reference method's
        peak residual force against the body weight), trial, notes, kinematics, each method, tracking, the series,
        the summary.
    summary : dict
        Scalars: ``n_frames``, ``duration_s``, ``methods``, ``residual_grades`` (worst checklist grade per method),
        ``residual_method`` (optimal when it ran), ``max_residual_force_N`` and ``max_residual_moment_Nm`` (peaks of
        that method), ``tracking_completed``.
    """
    cfg, backend, raw, prepared, q = state.cfg, state.backend, state.raw, state.prepared, state.q
    methods, sigma, runs = state.methods, state.sigma, state.runs
    t = prepared.time
    coords = backend.coordinate_names
    ik_deg = np.degrees(q)
    failures = list_failures(state)
    edge = edge_frames_of_filter(prepared.fs_hz, cfg.filter.marker_cutoff_hz, t.size)
    results: dict[str, Any] = {
        "success": not failures,
        "failures": failures,
        "biodyn_version": version,
        "config": config_to_dict(cfg),
        "trial": {"source": raw.source or "synthetic", "n_frames": int(t.size), "rate_hz": prepared.fs_hz,
                  "duration_s": float(t[-1] - t[0]), "plate_rows_available": list(prepared.available_rows),
                  "plate_rows_missing": dict(prepared.missing_rows), "truth_available": bool(prepared.truth)},
        "notes": list(state.notes),
        "task_checks": dict(state.task_checks),
        "residual_check": check_residual_force(state),
        "inverse_kinematics": {"coordinates": list(coords), "unit": "rad", "diagnostics": state.ik_diagnostics,
                               "range_deg": {c: [float(ik_deg[:, j].min()), float(ik_deg[:, j].max())]
                                             for j, c in enumerate(coords)}},
        "inverse_dynamics": {m: _method_entry(m, r, backend, prepared, sigma, prepared.truth, edge)
                             for m, r in methods.items()},
        "residual_edge_frames": {"frames": edge, "seconds": edge / prepared.fs_hz if prepared.fs_hz else None,
                                 "why": "the residual statistics are graded away from the filter edges: half a "
                                        f"period of the {cfg.filter.marker_cutoff_hz:g} Hz marker cut-off at each "
                                        "end (value_all_frames: with them)"},
        "tracking": {"reference": state.tracking_reference,
                     "drives": {d: _tracking_entry(run, coords) for d, run in runs.items()}},
        "series": {"time_s": t, "q_rad": q,
                   "moments_Nm": {m: r.moments for m, r in methods.items() if r.success},
                   "sigma_Nm": sigma},
    }
    if prepared.truth.get("q") is not None:
        dq = q - align_angles(prepared.truth["q"], q)
        results["inverse_kinematics"]["rms_vs_truth_deg"] = _per(coords, _rms(np.degrees(dq)))
    ok = {m: e for m, e in results["inverse_dynamics"].items() if e["success"]}
    best = "optimal" if "optimal" in ok else next(iter(ok), None)

    def peak(quantity):
        if best is None:
            return None
        vals = [x["value"] for x in ok[best]["residuals"] if x["quantity"] == quantity and x["statistic"] == "peak"]
        return max((v for v in vals if v is not None and np.isfinite(v)), default=None)

    summary = {"n_frames": int(t.size), "duration_s": float(t[-1] - t[0]), "methods": " ".join(ok),
               "residual_grades": " ".join(f"{m}:{e['worst_residual_grade']}" for m, e in ok.items()),
               "residual_method": best, "max_residual_force_N": peak("force"), "max_residual_moment_Nm": peak("moment"),
               "tracking_completed": " ".join(f"{d}:{'yes' if e.get('completed') else 'no'}"
                                              for d, e in results["tracking"]["drives"].items())}
    results["summary"] = summary
    return results, summary


def _fmt(x):
    if x is None:
        return "—"
    if isinstance(x, float):
        return f"{x:.4g}"
    return str(x)


def _note_html(note) -> str:
    """One note as readable text: a ``{…}`` mapping (as a back end may format it) as ``key = value`` pairs."""
    mapping: Any = None
    if isinstance(note, dict):
        label, mapping = "", note
    else:
        text = str(note)
        i = text.find("{")
        if i >= 0 and text.rstrip().endswith("}"):
            try:
                mapping = ast.literal_eval(text[i:].strip())
            except (ValueError, SyntaxError):
                mapping = None
        if not isinstance(mapping, dict):
            return html.escape(text)
        label = text[:i].rstrip().rstrip(":")
    pairs = ", ".join(f"{str(k).replace('_', ' ')} = {_fmt(v)}" for k, v in mapping.items())
    return html.escape(f"{label}: {pairs}" if label else pairs)


def _residual_table(results) -> str:
    head = ("method", "component", "statistic", "value", "unit", "pass ≤", "fail >", "grade", "all frames")
    out = ["<table><tr>" + "".join(f"<th>{h}</th>" for h in head) + "</tr>"]
    for m, e in results["inverse_dynamics"].items():
        if not e["success"]:
            out.append(f"<tr><td>{html.escape(m)}</td><td colspan='8' class='fail'>{html.escape(e['error'])}</td></tr>")
            continue
        for x in e["residuals"]:
            cls = {"pass": "pass", "fail": "fail"}.get(x["grade"], "")
            cells = [m, x["component"], x["statistic"], _fmt(x["value"]), x["unit"], _fmt(x["good"]), _fmt(x["limit"])]
            out.append("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in cells)
                       + f"<td class='{cls}'>{html.escape(x['grade'])}</td>"
                       f"<td>{html.escape(_fmt(x.get('value_all_frames')))}</td></tr>")
    out.append("</table>")
    return "\n".join(out)


def _dict_table(rows: dict, cols, /, *, first: str) -> str:
    from biodyn.report.html import table_html

    return table_html([[k] + [_fmt(v.get(c)) for c in cols] for k, v in rows.items()], header=[first, *cols])


def _model_row(cfg, backend, coords) -> str:
    """The model's size and what the figures show of it (a 57-DOF model shows 6 coordinates: say both)."""
    nv = getattr(getattr(backend, "engine", None), "nv", None)
    if nv is None or nv == len(coords):
        return f"{cfg.model.kind}, {len(coords)} coordinates"
    return (f"{cfg.model.kind}: {nv} degrees of freedom; the figures show {len(coords)} of them "
            f"({', '.join(coords)})")


def _top_down_remark(results, joints) -> str:
    """Say why top-down leg moments are ≈ 0 when they are (the plates are not used: no ground reaction in them)."""
    idr = {m: e for m, e in results["inverse_dynamics"].items() if e["success"]}
    if "top_down" not in idr or len(idr) < 2:
        return ""
    other = "optimal" if "optimal" in idr else next(m for m in idr if m != "top_down")
    small = [j for j in joints if idr[other]["rms_moment_Nm"].get(j, 0.0) > 0
             and idr["top_down"]["rms_moment_Nm"].get(j, 0.0) < 0.35 * idr[other]["rms_moment_Nm"][j]]
    if not small:
        return ""
    vals = ", ".join(f"{j} {idr['top_down']['rms_moment_Nm'][j]:.3g} vs {idr[other]['rms_moment_Nm'][j]:.3g} N·m"
                     for j in small)
    return (f"<p>Top-down moments are small at {', '.join(small)} (RMS top-down vs {html.escape(other)}: "
            f"{html.escape(vals)}): top-down does not use the plates; each joint's moment comes from the segments "
            "beyond it, so a leg in stance carries none of its ground reaction (the pelvis residual carries it, "
            "see Residuals). These values are not the subject's stance moments.</p>")


def _divergence(entry, coords) -> str:
    """``diverged at 8.721 s (ankle_r_rz, error 6.01 deg)``: when, and the coordinate whose error was largest."""
    where = (entry.get("diagnostics") or {}).get("diverged_coordinate")
    worst = max(coords, key=lambda c: entry["max_error_deg"].get(c, 0.0)) if entry.get("max_error_deg") else None
    if not where and worst is not None:
        where = worst
    when = f"diverged at {entry['diverged_at_s']:.4g} s" if entry.get("diverged_at_s") is not None else "diverged"
    err = (f", error {entry['max_error_deg'][where]:.3g} deg" if where in (entry.get("max_error_deg") or {}) else
           ", not among the plotted coordinates" if where else "")
    return f"{when} ({where}{err})" if where else when


def _clinical_part(cfg) -> list:
    """The clinician's curves of a Plug-in Gait C3D analysed with ``gait18`` (:mod:`biodyn.report.clinical_report`).

    Over the whole file (every frame with the Plug-in Gait markers), not only the analysed time window; nothing for
    another model or file type; a section saying why when the file lacks the landmarks or measurements.
    """
    from biodyn.report.html import Section

    if cfg.model.kind != "gait18" or not str(cfg.trial.markers).lower().endswith(".c3d"):
        return []
    markers = cfg.resolve(cfg.trial.markers)
    cg, info = clinical_gait_of_c3d(markers, static=cfg.resolve(cfg.model.static) if cfg.model.static else None)
    heading = "Clinical gait curves (Plug-in Gait)"
    if cg is None:
        return [Section(heading, f"<p>Not drawn: {html.escape(info['why'])}.</p>")]
    intro, parts = clinical_sections(cg, info=info, trial_name=markers.name)
    lead = Section(heading, "<p>The hip, knee and ankle curves a gait lab reads, from the marker-defined Conventional "
                            "Gait Model over the whole file (every frame with the Plug-in Gait markers, not only "
                            "the window analysed below); <code>biodyn id --model 18seg --markers FILE.c3d</code> "
                            "writes them as <code>joint_angles.sto</code> … with the options to change them.</p>"
                   + intro)
    return [lead, *[Section(f"Clinical: {p.heading}", p.body_html, p.figures, p.captions) for p in parts]]


def write_pipeline_report(path, state, /, *, results: dict) -> Path:
    """The self-contained HTML report of one pipeline run (figures embedded as PNG data URIs).

    Sections: trial and notes; kinematics; ground reactions measured vs predicted; joint moments by the methods
    with ±2σ bands; residuals graded against OpenSim's checklist; tracking errors per drive.

    Parameters
    ----------
    path : str or Path
        The HTML file to write.
    state : biodyn.pipeline.PipelineState
        What the stages produced.
    results : dict, keyword-only
        The results.json document of the same run (:func:`build_results`), for the tables.

    Returns
    -------
    Path
    """
    from biodyn.report import figures
    from biodyn.report.html import Section, table_html, write_report

    cfg, backend, prepared, q = state.cfg, state.backend, state.prepared, state.q
    methods, sigma, runs = state.methods, state.sigma, state.runs
    t = prepared.time
    coords, joints = backend.coordinate_names, backend.joint_names
    truth = dict(prepared.truth)
    if truth.get("q") is not None:
        truth["q"] = align_angles(truth["q"], q)
    ok = {m: r for m, r in methods.items() if r.success}
    tr = results["trial"]
    intro = table_html([["source", tr["source"]], ["frames", tr["n_frames"]], ["rate [Hz]", tr["rate_hz"]],
                        ["duration [s]", tr["duration_s"]], ["plate rows", ", ".join(tr["plate_rows_available"])
                                                             or "none"],
                        ["model", _model_row(cfg, backend, coords)],
                        ["subject", f"{cfg.subject.name}, {cfg.subject.mass_kg:g} kg, {cfg.subject.height_m:g} m"]])
    if results["failures"]:
        intro += ("<h3 class='fail'>Not a success</h3><ul>"
                  + "".join(f"<li class='fail'>{html.escape(n)}</li>" for n in results["failures"]) + "</ul>")
    tc = results["task_checks"]
    if tc:
        head = ("check", "value", "threshold", "unit", "result", "why this threshold")
        rows = []
        for name, c in tc["checks"].items():
            res = "not checked" if c["passed"] is None else "pass" if c["passed"] else "FAIL"
            cls = {"FAIL": "fail", "pass": "pass"}.get(res, "")
            cells = [name, _fmt(c["value"]), _fmt(c["threshold"]), c["unit"]]
            rows.append("<tr>" + "".join(f"<td>{html.escape(str(x))}</td>" for x in cells)
                        + f"<td class='{cls}'>{res}</td><td>{html.escape(c['why'])}</td></tr>")
        verdict = ("the trial is the task" if tc["passed"] else
                   f"<b class='fail'>the trial is NOT the task: {html.escape(tc['message'])}</b>")
        intro += (f"<h3>Task checks ({html.escape(tc['task'])})</h3><p>{verdict}</p><table><tr>"
                  + "".join(f"<th>{h}</th>" for h in head) + "</tr>" + "".join(rows) + "</table>")
    if results["notes"]:
        intro += "<h3>Notes</h3><ul>" + "".join(f"<li>{_note_html(n)}</li>" for n in results["notes"]) + "</ul>"
    sections = []
    ik = results["inverse_kinematics"]
    body = f"<p>{html.escape(getattr(backend, 'kinematics_caption', 'Joint angles from the filtered markers.'))}</p>"
    if "rms_vs_truth_deg" in ik:
        body += "<p>RMS error vs the known truth [deg]: " + ", ".join(
            f"{k} {v:.3g}" for k, v in ik["rms_vs_truth_deg"].items()) + "</p>"
    sections.append(Section("Kinematics", body, [figures.plot_kinematics(t, q, labels=coords, truth=truth.get("q"))],
                            ["Inverse-kinematics coordinates" + (" (dashed: truth)" if truth.get("q") is not None
                                                                 else "")]))
    pred = {m: r.ground_reaction for m, r in ok.items()
            if r.ground_reaction is not None and np.isfinite(r.ground_reaction).any()}
    grf_rows = {m: e.get("grf_rel_rms_pct", {}) for m, e in results["inverse_dynamics"].items() if e["success"]}
    body = (f"<p>{html.escape(getattr(backend, 'ground_reaction_caption', 'Ground reaction'))} measured by the "
            "plate(s) and predicted from the kinematics by each method; relative RMS error [%] of eq. (10′) of Cahouët "
            "et al. (2002):</p>"
            + _dict_table({m: v for m, v in grf_rows.items() if v}, backend.plate_labels, first="method"))
    measured = backend.measured_ground_reaction(prepared)
    sections.append(Section("Ground reactions: measured vs predicted", body,
                            [figures.plot_ground_reactions(t, measured, pred, labels=backend.plate_labels,
                                                           units=backend.plate_units)],
                            ["Measured (black) and predicted ground reactions"]))
    body = ("<p>Net joint moments" + ("; shaded: ±2σ from Monte-Carlo re-runs with the measurement uncertainties"
                                      if sigma else " (no uncertainty bands for this model: see the notes)") + ".</p>")
    stats = {m: {**e["rms_moment_Nm"], **{f"σ̄ {k}": v for k, v in e.get("mean_sigma_Nm", {}).items()}}
             for m, e in results["inverse_dynamics"].items() if e["success"]}
    if stats:
        cols = list(next(iter(stats.values())).keys())
        what = "RMS moment and mean standard uncertainty σ̄" if any(c.startswith("σ̄") for c in cols) else "RMS moment"
        body += f"<p>{what} [N·m]:</p>" + _dict_table(stats, cols, first="method")
    body += _top_down_remark(results, joints)
    vs = {m: e["moment_rms_vs_truth_Nm"] for m, e in results["inverse_dynamics"].items() if
          e.get("moment_rms_vs_truth_Nm")}
    if vs:
        body += "<p>RMS error vs the known truth [N·m]:</p>" + _dict_table(vs, joints, first="method")
    figs = [figures.plot_joint_moments(t, {m: r.moments for m, r in ok.items()}, labels=joints, sigma=sigma,
                                       truth=truth.get("moments"))] if ok else []
    sections.append(Section("Joint moments by method", body, figs,
                            ["Joint moments (±2σ bands)" if sigma else "Joint moments"]))
    ef = results.get("residual_edge_frames", {})
    edge = int(ef.get("frames") or 0)
    edge_text = (f" Peaks and RMS are graded over the frames away from the filter edges: the first and last {edge} "
                 f"frames ({ef['seconds']:.3g} s each, shaded grey; half a period of the "
                 f"{cfg.filter.marker_cutoff_hz:g} Hz cut-off) are left out; the last column gives the statistic "
                 "over all frames." if edge else "")
    body = ("<p>Residual force and moment — the wrench no joint supplies (predicted − measured ground reaction; for "
            "bottom-up the top-segment residual) — graded against OpenSim's simulation checklist (residual "
            "reduction items: peak force ≤ 10–25 N, RMS force ≤ 5–15 N, peak moment ≤ 75 N·m, RMS moment ≤ 50 N·m; "
            "<i>Simulation with OpenSim – Best Practices</i>, OpenSim documentation; Hicks et al. 2015, "
            "doi:10.1115/1.4029304). Pass: at or below the lower bound; marginal: within the range; fail: above."
            + html.escape(edge_text) + "</p>" + _residual_table(results))
    residuals = {m: np.column_stack([r.residual_force, r.residual_moment]) for m, r in ok.items()}
    rlabels = backend.residual_force_labels + backend.residual_moment_labels
    runits = ("N",) * len(backend.residual_force_labels) + ("N·m",) * len(backend.residual_moment_labels)
    figs = [figures.plot_residuals(t, residuals, labels=rlabels, units=runits, edge_frames=edge)] if residuals else []
    sections.append(Section("Residuals (OpenSim checklist)", body, figs, ["Residual force and moment per method"]))
    trk = results["tracking"]
    if trk["drives"]:
        track_rows: list[list] = []
        for d, e in trk["drives"].items():
            if "rms_error_deg" not in e:
                track_rows.append([d, "error", e.get("error", "")] + [""] * len(coords))
                continue
            done = "completed" if e["completed"] else _divergence(e, coords)
            track_rows.append([d, done, _fmt(max(e["max_error_deg"].values()))]
                        + [_fmt(e["rms_error_deg"][c]) for c in coords])
        body = (f"<p>Forward-dynamics tracking of the inverse-kinematics motion, implicit trapezoidal rule, dt = "
                f"{cfg.tracking.dt_s:g} s; reference actuation: {html.escape(str(trk['reference']))}.</p>"
                + table_html(track_rows,
                             header=["drive", "run", "max error [deg]"] + [f"RMS {c} [deg]" for c in coords]))
        errs = {d: (r.time, r.error) for d, r in runs.items() if r.error is not None and len(r.error)}
        figs = [figures.plot_tracking_errors(errs, labels=coords)] if errs else []
        sections.append(Section("Tracking errors per drive", body, figs, ["Simulated − reference coordinates"]))
    sections = _clinical_part(cfg) + sections  # a clinician reads these first
    title = cfg.report.title or f"biodyn — {cfg.subject.name} — {tr['source']}"
    return write_report(path, title=title, sections=sections, intro_html=intro)
