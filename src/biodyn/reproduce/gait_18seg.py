"""``biodyn reproduce gait-18seg``: the OpenSim example walk on biodyn's 18-segment, 57-DOF model, from markers.

Data: ``opensim_subject01_walk1`` (41 markers at 60 Hz, two force channels at 600 Hz, static trial; subject
mass and height read from ``gait2354/subject01_Setup_Scale.xml``: 72.6 kg, 1.8034 m).

Chain:

1. model ``build_18seg(height, mass)`` (de Leva + second scaling, seed 1); marker set ``opensim_gait`` calibrated
   on ``subject01_static.trc``;
2. IK (:func:`biodyn.kinematics.ik.solve_ik`) with OpenSim's IK task set and weights read from
   ``gait2354/subject01_Setup_IK.xml`` (markers OpenSim does not track — arms, temples — weight 0.1; every
   joint weakly held near neutral, λ = 1e-4 m²/rad², so the one-marker forefoot and the hands are determined —
   OpenSim's locked ``mtp_angle`` tasks are not copied: gait2354's mtp joint is not biodyn's hindfoot/forefoot
   split);
   ``ik_marker_rms_m`` / ``ik_marker_max_m`` are over OpenSim's tracked markers (its checklist), the all-marker
   figures are reported too;
3. coordinates low-passed at 6 Hz (the cut-off of OpenSim's ID set-up) in a chart about the middle frame,
   quintic-spline derivatives, OpenSim's ID window 0.4–1.6 s;
4. GRF assigned to hindfoot/forefoot automatically from the COP and foot positions;
5. bottom-up ID (measured GRF, spline accelerations) and the optimal accelerations (seed 0 in 3D) with ISO-GUM
   weights (plate resolution of seed 0, IK-residual covariance of the coordinates through the smoothing chain,
   and its propagation into the base rows through the analytic RNEA derivatives);
6. hip, knee and ankle flexion moments (the medio-lateral ``rz`` component of the spherical joints, in the child
   frame) vs OpenSim's ID output (gait2354 OutputReference) — a comparison across different models, reported.

Floors: ``ik_marker_rms_m`` ≤ 0.02, ``ik_marker_max_m`` ≤ 0.04, optimal residual RMS ≤ 10 % of the ID residual RMS
(force and moment).
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from biodyn.datasets import dataset_path
from biodyn.results import write_json

__all__ = ["run", "compute_gait_18seg", "read_ik_task_weights", "read_subject", "FLOORS"]

DATASET = "opensim_subject01_walk1"
TIME_RANGE = (0.4, 1.6)
FLOORS = {"ik_marker_rms_m": 0.02, "ik_marker_max_m": 0.04, "optimal_over_id_residual": 0.10}
_FLEXION = {"hip_flexion": "hip", "knee_angle": "knee", "ankle_angle": "ankle"}


def read_ik_task_weights(path, /) -> dict:
    """Marker → weight of the applied ``IKMarkerTask`` entries of an OpenSim IK setup file."""
    root = ET.parse(path).getroot()
    return {t.get("name"): float(t.findtext("weight")) for t in root.iter("IKMarkerTask")
            if (t.findtext("apply") or "").strip().lower() == "true"}


def read_subject(path, /) -> tuple[float, float]:
    """(height [m], mass [kg]) from an OpenSim Scale setup (``<height>`` is in mm)."""
    root = ET.parse(path).getroot()
    return float(root.find(".//height").text) / 1000.0, float(root.find(".//mass").text)


def compute_gait_18seg(data=None, /):
    """Run the chain of the module docstring; returns (results dict, IdRun, OpenSim reference TimeSeries)."""
    from biodyn.dynamics.id_pipeline import load_model, run_inverse_dynamics
    from biodyn.dynamics.inverse3d import compute_inverse_dynamics_3d
    from biodyn.io import read_mot

    folder = Path(data) if data is not None else dataset_path(DATASET)
    exp = folder / "experimental"
    height_m, mass_kg = read_subject(folder / "gait2354" / "subject01_Setup_Scale.xml")
    lm = load_model("18seg", height_m=height_m, mass_kg=mass_kg, static=exp / "subject01_static.trc")
    task = read_ik_task_weights(folder / "gait2354" / "subject01_Setup_IK.xml")
    weights = {n: task.get(n, 0.1) for n in lm.markerset.names}
    run = run_inverse_dynamics(lm, grf=exp / "subject01_walk1_grf.mot", method="optimal",
                               markers=exp / "subject01_walk1.trc", filter_method="butterworth", cutoff_hz=6.0,
                               time_range=TIME_RANGE, marker_weights=weights, prior_weight=1e-4)
    bu = compute_inverse_dynamics_3d(lm.engine, run.q, run.v, run.a_measured, wrenches=run.wrenches,
                                     method="bottom-up", time=run.time)
    td = compute_inverse_dynamics_3d(lm.engine, run.q, run.v, run.a_measured, method="top-down", time=run.time)
    corr = compute_inverse_dynamics_3d(lm.engine, run.q, run.v, run.a_measured, wrenches=run.wrenches,
                                       method="corrected", time=run.time)
    ik = run.ik
    tracked = [i for i, n in enumerate(ik.marker_names) if n in task]
    e_tr = ik.marker_errors[:, tracked]
    in_win = (ik.coordinates.time >= TIME_RANGE[0] - 1e-9) & (ik.coordinates.time <= TIME_RANGE[1] + 1e-9)
    e_win = e_tr[in_win]

    def rms_of(res):
        f, m = res.residual_norms()
        return {"force_N": float(np.sqrt(np.mean(f**2))), "moment_Nm": float(np.sqrt(np.mean(m**2)))}

    res_id, res_opt = rms_of(bu), rms_of(run.inverse_dynamics)
    ref = read_mot(folder / "gait2354" / "OutputReference" / "ResultsInverseDynamics" / "inverse_dynamics.sto",
                   rotational=())
    diffs, peaks = {}, {}
    for side in ("r", "l"):
        for osim, joint in _FLEXION.items():
            col = f"{osim}_{side}_moment"
            j = f"{joint}_{side}"
            for label, result in (("optimal", run.inverse_dynamics), ("id", bu)):
                ours = np.interp(ref.time, run.time, result.joint_moments[j][:, 2])
                key = f"{osim}_{side}" if label == "optimal" else f"{osim}_{side}_id"
                diffs[key] = float(np.sqrt(np.mean((ours - ref.get(col)) ** 2)))
            peaks[f"{osim}_{side}"] = float(np.abs(ref.get(col)).max())
    ratio = {k: res_opt[k] / res_id[k] for k in res_id}
    results = {
        "reproduction": "gait-18seg",
        "data": DATASET,
        "model": {"name": "18seg", "nq": int(lm.engine.nq), "nv": int(lm.engine.nv), **lm.info},
        "time_range_s": [float(run.time[0]), float(run.time[-1])],
        "n_frames": int(run.time.size),
        "ik_marker_rms_m": float(np.sqrt(np.nanmean(e_win**2))),
        "ik_marker_max_m": float(np.nanmax(e_win)),
        "ik_markers_tracked": [ik.marker_names[i] for i in tracked],
        "ik_marker_rms_all_markers_m": float(np.sqrt(np.nanmean(ik.marker_errors[in_win] ** 2))),
        "ik_marker_max_all_markers_m": float(np.nanmax(ik.marker_errors[in_win])),
        "ik_marker_rms_whole_trial_m": float(np.sqrt(np.nanmean(e_tr**2))),
        "residual_rms": {"id": res_id, "optimal": res_opt, "top_down": rms_of(td), "corrected_seed1": rms_of(corr)},
        "residual_ratio_optimal_over_id": ratio,
        "moment_rms_diff_vs_opensim_Nm": {k: v for k, v in diffs.items() if not k.endswith("_id")},
        "moment_rms_diff_vs_opensim_bottom_up_Nm": {k[:-3]: v for k, v in diffs.items() if k.endswith("_id")},
        "opensim_peak_abs_moment_Nm": peaks,
        "floors": FLOORS,
        "pass": {"ik_marker_rms_m": bool(np.sqrt(np.nanmean(e_win**2)) <= FLOORS["ik_marker_rms_m"]),
                 "ik_marker_max_m": bool(np.nanmax(e_win) <= FLOORS["ik_marker_max_m"]),
                 "optimal_residual_force": bool(ratio["force_N"] <= FLOORS["optimal_over_id_residual"]),
                 "optimal_residual_moment": bool(ratio["moment_Nm"] <= FLOORS["optimal_over_id_residual"])},
        "filters": run.filters,
        "notes": ["Flexion moments are the rz (medio-lateral) components of biodyn's spherical-joint moments in the "
                  "child segment frame; OpenSim's are generalized forces of gait2354's hinge/Euler coordinates on a "
                  "different skeleton — agreement is indicative, not a floor."],
    }
    return results, run, ref


def run(*, out, data=None, seeds=1, quiet=False):
    """Entry point of ``biodyn reproduce gait-18seg``: writes ``OUT/results.json`` and ``OUT/report.html``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    results, idrun, ref = compute_gait_18seg(data)
    results["seeds_unused"] = int(seeds)
    write_json(out / "results.json", results)
    _write_report(out, results, idrun, ref)
    if not quiet:
        r = results["residual_rms"]
        print(f"gait-18seg: IK RMS {results['ik_marker_rms_m'] * 1000:.1f} mm, max "
              f"{results['ik_marker_max_m'] * 1000:.1f} mm; pelvis residual RMS ID {r['id']['force_N']:.1f} N / "
              f"{r['id']['moment_Nm']:.1f} N·m, optimal {r['optimal']['force_N']:.2f} N / "
              f"{r['optimal']['moment_Nm']:.2f} N·m -> {out / 'results.json'}")
    return results


def _write_report(out, results, idrun, ref):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from biodyn.report.html import Section, table_html, write_report

    fig, axes = plt.subplots(2, 3, figsize=(12, 6), sharex=True)
    for row, side in enumerate(("r", "l")):
        for col, (osim, joint) in enumerate(_FLEXION.items()):
            ax = axes[row, col]
            ax.plot(ref.time, ref.get(f"{osim}_{side}_moment"), "k", label="OpenSim gait2354")
            ax.plot(idrun.time, idrun.inverse_dynamics.joint_moments[f"{joint}_{side}"][:, 2], label="biodyn 18seg optimal")
            ax.set_title(f"{osim}_{side} [N·m]")
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    f, m = idrun.inverse_dynamics.residual_norms()
    fig2, ax2 = plt.subplots(1, 2, figsize=(10, 3))
    ax2[0].plot(idrun.time, np.linalg.norm(idrun.optimal.residual_before[:, :3], axis=1), label="ID")
    ax2[0].plot(idrun.time, f, label="optimal")
    ax2[0].set_title("pelvis residual force [N]")
    ax2[1].plot(idrun.time, np.linalg.norm(idrun.optimal.residual_before[:, 3:], axis=1), label="ID")
    ax2[1].plot(idrun.time, m, label="optimal")
    ax2[1].set_title("pelvis residual moment [N·m]")
    ax2[0].legend()
    fig2.tight_layout()
    rows = [[k, results[k], results["floors"][k], results["pass"][k]] for k in ("ik_marker_rms_m", "ik_marker_max_m")]
    r = results["residual_rms"]
    rows += [["residual force RMS [N] ID / optimal", f"{r['id']['force_N']:.2f} / {r['optimal']['force_N']:.3f}",
              "optimal ≤ 10 % of ID", results["pass"]["optimal_residual_force"]],
             ["residual moment RMS [N·m] ID / optimal", f"{r['id']['moment_Nm']:.2f} / {r['optimal']['moment_Nm']:.3f}",
              "optimal ≤ 10 % of ID", results["pass"]["optimal_residual_moment"]]]
    diffs = [[k, v, results["opensim_peak_abs_moment_Nm"][k]] for k, v in results["moment_rms_diff_vs_opensim_Nm"].items()]
    write_report(out / "report.html", title="gait-18seg: OpenSim walk on the 18-segment model", sections=[
        Section("Floors", table_html(rows, header=["quantity", "value", "floor", "pass"])),
        Section("Pelvis residuals", "", [fig2], ["bottom-up ID vs optimal accelerations"]),
        Section("Flexion moments vs OpenSim", table_html(diffs, header=["coordinate", "RMS diff [N·m]",
                                                                       "OpenSim peak |M| [N·m]"]), [fig],
                ["biodyn 18seg (optimal accelerations) vs OpenSim gait2354 ID"]),
    ])
    plt.close("all")
