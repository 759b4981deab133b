"""``biodyn id``'s files: :func:`write_id_outputs` of an :class:`~biodyn.pipeline.IdRun` in ``DIR``.

* ``inverse_dynamics.sto`` — generalized forces, OpenSim's column names ``<coordinate>_moment`` /
  ``<coordinate>_force`` (SI, ``inDegrees=no``);
* ``kinematics_q.sto``, ``kinematics_v.sto``, ``kinematics_a.sto`` — the kinematics used (for the optimal
  method ``kinematics_a.sto`` holds the optimal accelerations and ``kinematics_a_measured.sto`` the input);
* ``results.json`` — ``residual_rms`` and ``residual_peak``, each ``{"force_N", "moment_Nm"}`` (norms of the
  pelvis residual force and moment over the frames), ``method``, ``engine``, ``filters``, files; for markers on
  the built-in model, ``info.markerset`` / ``markerset_choice`` / ``markerset_fit`` (markers used, extra labels,
  segments left to the joint prior, subject prefix), ``info.window`` (how the window was chosen, excluded
  intervals), ``info.contact`` (thresholds, frames with a foot on the ground on no plate, both feet on one
  plate) and ``info.residual_rms_force_per_body_weight``;
* ``id_arrays.npz`` — for the forward-dynamics helpers: ``time`` (N,) [s], ``q`` (N, nq), ``v`` (N, nv),
  ``a`` (N, nv) (the accelerations the moments were computed with), ``a_measured`` (N, nv), ``tau`` (N, nv)
  [N, N·m], ``coordinate_names`` (nv,), ``q_labels`` (nq,), ``residual`` (N, 6) (base generalized forces),
  ``residual_force_ground`` / ``residual_moment_ground`` (N, 3) (the residual as a wrench in ground, moment
  about the pelvis origin; NaN for engines without a free-flyer),
  ``wrench_applied_to`` (W,), ``wrench_force`` / ``wrench_moment`` / ``wrench_point`` (W, N, 3) in ground
  (moment about the point), and the strings ``engine``, ``model``, ``method``. ``q``/``v`` follow the engine's
  convention (Pinocchio: free-flyer position + quaternion xyzw, velocity in the pelvis frame; OpenSim:
  coordinates in CoordinateSet order, radians).

:func:`write_id_files` is the writing stage of ``output.layout = "id"``; :func:`print_id_summary` the command's
summary lines.
"""
from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np

import biodyn.io as _io
from biodyn.pipeline._config import PipelineConfig
from biodyn.pipeline._id_dynamics import IdRun
from biodyn.results import write_json
from biodyn.timeseries import TimeSeries

__all__ = [
    "write_id_outputs",
    "write_id_files",
    "print_id_summary",
]


def _or_nan(x, n):
    return np.full((n, 3), np.nan) if x is None else x


def write_id_outputs(run: IdRun, out, /, *, gen_force_file: str = "inverse_dynamics.sto") -> dict:
    """Write the files of the module docstring into ``out``.

    Parameters
    ----------
    run : IdRun
        From :func:`run_inverse_dynamics` or :func:`compute_id_dynamics`.
    out : path
        Output directory (created).
    gen_force_file : str, keyword-only
        Name of the generalized-force file (an OpenSim setup's ``output_gen_force_file``).

    Returns
    -------
    dict
        The results, as written to ``OUT/results.json``.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tau = run.inverse_dynamics.tau
    _io.write_sto(out / gen_force_file, TimeSeries(run.time, tau, labels=run.force_labels), in_degrees=False,
              rotational=(), name="Inverse Dynamics Generalized Forces")
    _io.write_sto(out / "kinematics_q.sto", TimeSeries(run.time, run.q, labels=run.q_labels), in_degrees=False,
              rotational=(), name="biodyn id: configurations q")
    for nm, x in (("v", run.v), ("a", run.a)) + ((("a_measured", run.a_measured),) if run.method == "optimal" else ()):
        _io.write_sto(out / f"kinematics_{nm}.sto", TimeSeries(run.time, x, labels=run.coordinate_names),
                  in_degrees=False, rotational=(), name=f"biodyn id: {nm}")
    W = run.inverse_dynamics.wrenches
    n = run.time.size

    def stack(attr):
        return np.array([getattr(w, attr) for w in W]).reshape(len(W), n, 3)

    np.savez(out / "id_arrays.npz", time=run.time, q=run.q, v=run.v, a=run.a, a_measured=run.a_measured, tau=tau,
             coordinate_names=np.array(run.coordinate_names), q_labels=np.array(run.q_labels),
             residual=run.inverse_dynamics.residual_generalized,
             residual_force_ground=_or_nan(run.inverse_dynamics.residual_force_ground, n),
             residual_moment_ground=_or_nan(run.inverse_dynamics.residual_moment_ground, n),
             wrench_applied_to=np.array([w.applied_to for w in W]),
             wrench_force=stack("force"), wrench_moment=stack("moment"), wrench_point=stack("point"),
             engine=np.array(run.engine), model=np.array(run.model), method=np.array(run.method))
    res = run.summary()
    if run.optimal is not None:
        rb = run.optimal.residual_before
        res["residual_before_optimal_rms_generalized"] = {
            "force": float(np.sqrt(np.mean(np.sum(rb[:, :3] ** 2, axis=1)))),
            "moment": float(np.sqrt(np.mean(np.sum(rb[:, 3:] ** 2, axis=1))))}
    if run.ik is not None:
        res["ik"] = {"marker_rms_m": run.ik.rms_m, "marker_max_m": run.ik.max_m,
                     "markers": list(run.ik.marker_names)}
    res["files"] = sorted(p.name for p in out.iterdir() if p.name != "results.json") + ["results.json"]
    write_json(out / "results.json", res)
    return json.loads((out / "results.json").read_text())


def write_id_files(run: IdRun, cfg: PipelineConfig, out, /) -> dict:
    """The writing stage of ``output.layout = "id"``: :func:`write_id_outputs` of ``run`` in ``out``.

    With the record of an OpenSim ID setup (``cfg.provenance["setup"]``) as ``info.setup``, and the generalized
    forces in ``output.gen_force_file``; returns the results, as written.
    """
    if cfg.provenance.get("setup") is not None:
        run = replace(run, info=dict(run.info, setup=cfg.provenance["setup"]))
    return write_id_outputs(run, out, gen_force_file=cfg.output.gen_force_file)


def print_id_summary(res: dict, run: IdRun, out, /) -> None:
    """The summary lines of ``biodyn id`` (marker set, segment lengths, window, residuals) for ``res``."""
    r, p = res["residual_rms"], res["residual_peak"]
    info = res.get("info", {})
    if info.get("markerset_choice"):
        print(f"  marker set {info['markerset']}: {info['markerset_choice']}")
    if info.get("segment_lengths"):
        print(f"  segment lengths: {info['segment_lengths']['source']}: {info['segment_lengths']['why']}")
    if isinstance(info.get("window"), dict) and info["window"].get("chosen"):
        print(f"  window {res['time_range_s'][0]:.3f}-{res['time_range_s'][1]:.3f} s: {info['window']['chosen']}")
    print(f"biodyn id: {run.method} on {run.model} ({run.engine}), {run.time.size} frames -> {out}\n"
          f"  pelvis residual RMS {r['force_N']:.1f} N, {r['moment_Nm']:.1f} N·m; "
          f"peak {p['force_N']:.1f} N, {p['moment_Nm']:.1f} N·m"
          + (f" (RMS {100 * info['residual_rms_force_per_body_weight']:.1f} % body weight)"
             if "residual_rms_force_per_body_weight" in info else ""))
