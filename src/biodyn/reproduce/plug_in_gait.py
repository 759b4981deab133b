"""Validation against Vicon Plug-in Gait.

Joint centres, angles and moments of biodyn's marker-defined model compared with the Plug-in Gait outputs stored in the
same C3D files.

Data: ``c3d_gait_samples`` (see its PROVENANCE.md): ``btk_PiG/PiG_Motion3_FF.c3d`` (Vicon Nexus, static
``PiG_Calibration3_FF.c3d``), ``kineticstoolkit/walk.c3d.zip`` (Vicon Nexus 2.12; labelled with a pyCGM2 CGM 2.1
template, processed by Plug-in Gait, see step 3) and
``btk_others/FunctionalWalk.c3d`` (Vicon Workstation, static ``FunctionalStatic.c3d``). Their Plug-in Gait outputs
are points: ``LHipAngles`` (PiG_Motion3_FF: ``LHipAnglesV``) [deg], ``LHipMoment`` [N·mm/kg], ``LHipPower`` [W/kg];
the joint centres ``LFEP`` (hip: the femur's proximal point), ``LFEO`` (knee: the femur origin), ``LTIO`` (ankle),
and ``LKJC``/``LAJC`` where written.

Processing, the same for every file and fixed before looking at the PiG curves:

1. Plug-in Gait lower-body markers, interior gaps ≤ 0.1 s filled (cubic spline), the frames where all are visible;
   4th-order zero-lag Butterworth at 6 Hz (Winter's usual cut-off for walking).
2. Subject measurements from the file's ``PROCESSING`` group (:meth:`SubjectMeasurements.from_mapping`); the
   static foot offsets from the static trial where there is one (:func:`calibrate_foot_offsets`, as Plug-in Gait
   computes them; flat-foot option as the files declare it, see ``TRIALS``), else (walk.c3d) from ``PROCESSING``.
   Both flat-foot variants of the static offsets are reported.
3. The Conventional Gait Model variant that processed the file (:func:`declared_model`: the pyCGM2 variant
   ``SUBJECTS:MARKER_SETS`` names when the subject's measurements carry pyCGM2's names, ``LeftLegLength`` …; CGM 1.0
   = Plug-in Gait otherwise — walk.c3d names pyCGM2's CGM 2.1 template but its ``PROCESSING`` holds Plug-in Gait's
   ``LLegLength``, ``LTibialTorsion`` … and no pyCGM2 name), with the VSK offsets of ``PROCESSING``
   (:func:`build_marker_model`: Davis or Hara HJC, offset chord KJC/AJC, PiG frames; the other variant — the one
   the marker set names, or CGM 1.0 where another is declared — is reported beside it, ``other_model``, with its
   own floors); Plug-in Gait's own
   segment inertia table, ``inertia="plug-in-gait"``, for the floors — the moments with biodyn's default de Leva
   inertia are reported beside them, ``moments_deleva_inertia``),
   Grood–Suntay angles in Plug-in Gait conventions (:func:`joint_angles`), bottom-up Newton–Euler with the plates
   resampled (linear) to the marker times and not filtered, as Plug-in Gait does
   (:func:`newton_euler_bottom_up`); internal moments per kg in the variant's frame (CGM 1.0: the distal segment's
   axes; CGM 2.1: JCS) (:func:`clinical_moments`).
4. Per side, joint and component: RMS difference [% of PiG's peak |value|] and Pearson r over the frames where both
   exist, the foot's load is measured and Plug-in Gait loaded the foot as biodyn did (its ``{s}GroundReactionForce``
   point non-zero exactly when biodyn's ground reaction on that foot exceeds 20 N; walk.c3d's pyCGM2 left the last
   plate off the right foot, and wrote moments without it); also against PiG low-passed at 6 Hz (same filter) —
   the floor for FunctionalWalk, whose PiG kinetics are unfiltered.

Floors (sagittal only): moments RMS ≤ 10 % of PiG's peak and r ≥ 0.95 on PiG_Motion3_FF and walk.c3d; r ≥ 0.85 on
FunctionalWalk against PiG low-passed at 6 Hz; angles RMS ≤ 5°.
"""
from __future__ import annotations

import math
import tempfile
import warnings
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from biodyn.datasets import dataset_path
from biodyn.dynamics.clinical_gait import compute_clinical_gait
from biodyn.errors import DataNotFoundError, ResampledWarning
from biodyn.io.c3d import read_c3d
from biodyn.kinematics.jcs import jcs_axes
from biodyn.models.marker_model import (
    UPPER_BODY_MARKERS,
    UPPER_BODY_PRIORS_MM,
    SubjectMeasurements,
    calibrate_foot_offsets,
    declared_cgm_model,
)
from biodyn.report.clinical_figures import write_clinical_figures
from biodyn.results import write_json
from biodyn.signal import filter_butterworth

__all__ = ["CUTOFF_HZ", "FLOORS", "TRIALS", "analyse_trial", "run"]

DATASET = "c3d_gait_samples"
CUTOFF_HZ = 6.0
TRIALS: dict[str, dict[str, Any]] = {
    "PiG_Motion3_FF": {"path": "btk_PiG/PiG_Motion3_FF.c3d", "static": "btk_PiG/PiG_Calibration3_FF.c3d",
                       "flat_foot": True, "flat_foot_reason": "BTK's Plug-in Gait flat-foot test data: file "
                       "(…_FF) and subject (SUBJECTS:NAMES = flatFoot) say so",
                       "angle_suffix": "V", "moment_reference": "raw", "moment_r_floor": 0.95},
    "walk": {"path": "kineticstoolkit/walk.c3d.zip", "static": None, "angle_suffix": "", "moment_reference": "raw",
             "moment_r_floor": 0.95,
             "measurements_override": {"MarkerDiameter": 9.5},
             "measurements_override_reason": "PROCESSING has no MarkerDiameter; the file's own LKJC/RKJC points lie "
             "KneeWidth/2 + 4.75 mm from LKNE/RKNE and LAJC/RAJC AnkleWidth/2 + 4.75 mm from LANK/RANK in every "
             "frame (all four joints): 9.5 mm markers, not the 14 mm default (results with 14 mm: "
             "marker_diameter_14mm)"},
    "FunctionalWalk": {"path": "btk_others/FunctionalWalk.c3d", "static": "btk_others/FunctionalStatic.c3d",
                       "flat_foot": True, "flat_foot_reason": "its PROCESSING StaticPlantFlex (12.71°, 12.89°) is "
                       "the flat-foot static offset (12.70°, 12.88°), not the other (11.85°, 10.10°)",
                       "angle_suffix": "", "moment_reference": "lowpass", "moment_r_floor": 0.85},
}
FLOORS = {"moment_rms_pct_peak": 10.0, "angle_rms_deg": 5.0}
_DELEVA_PIG_SHANK = {"thigh": "deleva", "shank": "plug-in-gait", "foot": "deleva"}
_JOINTS = ("Hip", "Knee", "Ankle")
_COMPONENTS = ("X", "Y", "Z")


def _read(path: Path, *, with_model: bool = False):
    if path.suffix == ".zip":
        with zipfile.ZipFile(path) as z, tempfile.TemporaryDirectory() as tmp:
            names = [n for n in z.namelist() if n.lower().endswith(".c3d")]
            if not names:
                raise DataNotFoundError(f"{path}: no .c3d inside the zip")
            z.extract(names[0], tmp)
            trial = read_c3d(Path(tmp) / names[0])
            declared = declared_model(Path(tmp) / names[0])
        return (trial, declared) if with_model else trial
    trial = read_c3d(path)
    return (trial, declared_model(path)) if with_model else trial


def declared_model(path, /) -> dict:
    """The Conventional Gait Model variant the C3D at ``path`` names.

    See :func:`~biodyn.models.marker_model.declared_cgm_model`.
    """
    subject = read_c3d(path).subject
    return declared_cgm_model(subject.marker_sets, parameters=subject.extra)


def _stats(est: np.ndarray, ref: np.ndarray, mask: np.ndarray) -> list[dict]:
    out: list[dict[str, Any]] = []
    for i in range(est.shape[1]):
        m = mask & np.isfinite(est[:, i]) & np.isfinite(ref[:, i])
        if m.sum() < 10 or np.std(ref[m, i]) == 0:
            out.append({"n_frames": int(m.sum()), "rms": None, "rms_pct_peak": None, "r": None, "peak_ref": None})
            continue
        d = est[m, i] - ref[m, i]
        peak = float(np.max(np.abs(ref[m, i])))
        rms = float(np.sqrt(np.mean(d ** 2)))
        out.append({"n_frames": int(m.sum()), "rms": rms, "rms_pct_peak": 100.0 * rms / peak,
                    "r": float(np.corrcoef(est[m, i], ref[m, i])[0, 1]), "peak_ref": peak,
                    "mean_difference": float(np.mean(d))})
    return out


def analyse_trial(path, /, *, static=None, flat_foot: bool = False, angle_suffix: str = "",
                  cutoff_hz: float = CUTOFF_HZ, inertia: str | dict = "plug-in-gait", model: str = "declared",
                  measurements_override: dict | None = None, figures_dir=None, name: str = "") -> dict:
    """Run biodyn's Plug-in Gait model on one C3D and compare with the PiG outputs stored in it.

    Parameters
    ----------
    path : path-like
        C3D (or a .zip holding one) with Plug-in Gait markers, plates, ``PROCESSING`` and PiG output points.
    static : path-like, optional
        Its static trial: the foot offsets come from it (both flat-foot options are reported).
    flat_foot : bool
        Plug-in Gait's flat-foot option for the static trial.
    angle_suffix : str
        Suffix of the PiG angle points (``"V"`` for ``LHipAnglesV``).
    inertia : {"plug-in-gait", "deleva"} or Mapping
        Segment inertial parameters (:func:`build_marker_model`), for every segment or per segment.
    model : {"declared", "cgm1.0", "cgm1.1", "cgm2.1"}
        Conventional Gait Model variant; ``"declared"``: the one the file names (:func:`declared_model`).
    measurements_override : dict, optional
        Plug-in Gait subject measurements (PROCESSING names, mm/rad) replacing or completing the file's.
    figures_dir : path-like, optional
        Write the clinician's figures there (:func:`biodyn.report.clinical_figures.write_clinical_figures`,
        ``{name}_angles.png`` …) with the file's PiG curves overlaid; listed in ``figures``.
    name : str
        The trial's name in the figures' file names and titles.

    Returns
    -------
    dict
        ``joint_centre_distance_mm``, ``angles``, ``moments``, ``moments_vs_pig_lowpass``, ``powers`` (side →
        joint → component stats), the measurements and methods used, the plate assignment, ``gait_cycles``.
    """
    path = Path(path)
    trial_name = name or path.stem
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ResampledWarning)
        trial, declared = _read(path, with_model=True)
    chosen = declared if model == "declared" else {"model": model, "why": "given"}
    measurements = None
    if measurements_override:
        measurements = SubjectMeasurements.from_mapping({**trial.subject.extra, **measurements_override},
                                                        source=f"{path.name} PROCESSING + override")
    st = None
    if static is not None:
        st = read_c3d(static).markers
    cg = compute_clinical_gait(trial, static=st, flat_foot=flat_foot, inertia=inertia, cutoff_hz=cutoff_hz,
                               model=chosen["model"], measurements=measurements)
    raw = trial.markers
    outputs = raw.meta.get("model_outputs", {})
    sel = cg.frames
    marker_model, meas = cg.model, cg.model.measurements
    fs = float(raw.rate_hz)
    static_info = {}
    if st is not None:
        for ff in (False, True):
            offs = calibrate_foot_offsets(st, meas, flat_foot=ff)
            static_info["flat_foot" if ff else "not_flat_foot"] = {
                s: {"plantar_flexion_rad": o.plantar_flexion_rad, "rotation_offset_rad": o.rotation_offset_rad}
                for s, o in offs.items()}
    # joint centres against PiG's own points
    jc = {}
    for s in ("L", "R"):
        for j, refs in (("HJC", (f"{s}HJC", f"{s}FEP")), ("KJC", (f"{s}KJC", f"{s}FEO")),
                        ("AJC", (f"{s}AJC", f"{s}TIO"))):
            for r in refs:
                if r in raw.labels:
                    d = np.linalg.norm(marker_model.joint_centres[s + j] - raw.get(r)[sel], axis=1) * 1e3
                    if np.isfinite(d).any():
                        jc[s + j] = {"reference_point": r, "median_mm": float(np.nanmedian(d)),
                                     "max_mm": float(np.nanmax(d))}
                        break
    first = int(raw.meta.get("first_frame", 0))
    # the model's segment frames against the file's own (PiG's FEO/FEA/FEL/FEP … points): rotation angle [deg]
    seg_diff = {}
    for s in ("L", "R"):
        for key, pref in (("femur", "FE"), ("knee_tibia", "TI"), ("tibia_untorsioned", "TI"), ("tibia", "TI")):
            pts = [f"{s}{pref}{c}" for c in "OALP"]
            if not all(p in raw.labels for p in pts):
                continue
            o, a, lft, prx = (raw.get(p)[sel] for p in pts)
            R_file = np.stack([(v - o) / np.linalg.norm(v - o, axis=1, keepdims=True) for v in (a, lft, prx)], axis=-1)
            name = marker_model.methods["knee_tibia"] if key == "knee_tibia" else key
            rel = np.einsum("nji,njk->nik", marker_model.segments[f"{s}_{name}"].rotation, R_file)
            ang = np.degrees(np.arccos(np.clip((np.trace(rel, axis1=1, axis2=2) - 1) / 2, -1, 1)))
            if np.isfinite(ang).any():
                seg_diff[f"{s}_{key}"] = {"segment": name, "file_points": f"{s}{pref}O/A/L/P",
                                          "median_deg": float(np.nanmedian(ang)), "max_deg": float(np.nanmax(ang))}
    res = {"file": str(path), "model": {**chosen, "knee_tibia": marker_model.methods["knee_tibia"]},
           "segment_frames_vs_file_deg": seg_diff, "frames": [first + int(sel[0]), first + int(sel[-1])],
           "rate_hz": fs, "mass_kg": meas.mass_kg,
           "measurements": {"leg_length_m": meas.leg_length_m, "knee_width_m": meas.knee_width_m,
                            "ankle_width_m": meas.ankle_width_m, "inter_asis_m": meas.inter_asis_m,
                            "marker_diameter_m": meas.marker_diameter_m,
                            "static_plantar_flexion_rad": meas.static_plantar_flexion_rad,
                            "static_rotation_offset_rad": meas.static_rotation_offset_rad,
                            "tibial_torsion_rad": meas.tibial_torsion_rad,
                            "thigh_rotation_rad": meas.thigh_rotation_rad,
                            "shank_rotation_rad": meas.shank_rotation_rad, "source": meas.source},
           "static_trial_offsets_for_information": static_info, "methods": marker_model.methods, "notes": cg.notes,
           "plate_assignment": cg.plate_assignment, "joint_centre_distance_mm": jc,
           "angles": {}, "moments": {}, "moments_vs_pig_lowpass": {}, "powers": {}, "powers_vs_pig_lowpass": {}}
    # frames where Plug-in Gait loaded the foot as biodyn did (its {s}GroundReactionForce point, N/kg): PiG may
    # have left a plate off a foot (then its moments there are swing moments) or the converse
    same_load = {}
    for s in ("L", "R"):
        mine = np.linalg.norm(cg.ground[s][0], axis=1) > 20.0
        name = f"{s}GroundReactionForce"
        if name in outputs:
            g = np.nan_to_num(outputs[name][sel])
            same_load[s] = mine == (np.linalg.norm(g, axis=1) * meas.mass_kg > 20.0)
        else:
            same_load[s] = np.ones(mine.shape, bool)
    res["knee_force_axes_vs_file"] = _knee_force_axes(cg, outputs, sel, same_load)
    for s in ("L", "R"):
        for key in ("angles", "moments", "moments_vs_pig_lowpass", "powers", "powers_vs_pig_lowpass"):
            res[key][s] = {}
        for j in _JOINTS:
            ang = cg.angles[f"{s}{j}Angles"]
            name = f"{s}{j}Angles{angle_suffix}"
            if name in outputs:
                ref = outputs[name][sel]
                valid = np.isfinite(ref).all(axis=1) & (np.abs(ref).sum(axis=1) > 0)
                res["angles"][s][j] = dict(zip(_COMPONENTS, _stats(ang, ref, valid)))
            mom = cg.moments[f"{s}{j}Moment"]
            pw = cg.powers[f"{s}{j}Power"]
            name = f"{s}{j}Moment"
            if name in outputs:
                ref = outputs[name][sel] / 1000.0  # N·mm/kg → N·m/kg
                valid = np.isfinite(ref).all(axis=1) & (np.abs(ref).sum(axis=1) > 0) & same_load[s]
                res["moments"][s][j] = dict(zip(_COMPONENTS, _stats(mom, ref, valid)))
                ref_f = filter_butterworth(np.nan_to_num(ref), cutoff_hz=cutoff_hz, fs_hz=fs)
                res["moments_vs_pig_lowpass"][s][j] = dict(zip(_COMPONENTS, _stats(mom, ref_f, valid)))
            name = f"{s}{j}Power"
            if name in outputs:
                ref = outputs[name][sel]
                comp = int(np.argmax(np.nanstd(ref, axis=0)))  # PiG writes the power in one component (Z)
                valid = np.isfinite(ref[:, comp]) & same_load[s]
                res["powers"][s][j] = _stats(pw[:, None], ref[:, comp:comp + 1], valid)[0]
                ref_f = filter_butterworth(np.nan_to_num(ref[:, comp:comp + 1]), cutoff_hz=cutoff_hz, fs_hz=fs)
                res["powers_vs_pig_lowpass"][s][j] = _stats(pw[:, None], ref_f, valid)[0]
    res["gait_cycles"] = cg.cycle_summary()
    if figures_dir is not None:
        res["figures"] = [p.name for p in _figures(cg, outputs, sel, same_load, angle_suffix, figures_dir,
                                                   trial_name, res["model"])]
    res["segment_inertia"] = {k: {"mass_kg": v["mass_kg"], "length_m": v["length_m"],
                                  "com_from_proximal_m": float(np.nanmedian(np.linalg.norm(
                                      v["com"] - marker_model.segments[k].proximal, axis=1))),
                                  "inertia_about_com_kg_m2": np.diag(v["inertia"]).tolist()}
                              for k, v in marker_model.inertia.items()}
    res["measured_frames"] = {s: int(cg.measured[s].sum()) for s in cg.measured}
    res["frames_plate_assignment_differs_from_pig"] = {s: int((~same_load[s]).sum()) for s in same_load}
    return res


def _knee_force_axes(cg, outputs, sel, same_load) -> dict:
    """In which axes the file's tool wrote its knee force (``{s}KneeForce`` [N/kg]).

    biodyn's knee force per kg (the force on the tibia at the knee, lab) on three candidate axes: the untorsioned
    tibia (Plug-in Gait, pyCGM2's CGM 1.0: the knee's distal segment ``Shank Proximal``), the ankle-axis tibia
    (pyCGM2 from CGM 1.1 on: ``Shank``) and pyCGM2's JCS projection (CGM 2.1's default; X = −F·e2 with its
    ``e2 = e3 × e1``, Y = F·e1, Z = F·e3): per side, axes and component (X, Y, Z), the RMS difference [% of the
    file's peak] and r over the frames both load the foot with more than 1 N/kg.
    """
    seg = cg.model.segments
    mass = cg.model.measurements.mass_kg
    out: dict[str, Any] = {}
    for s in ("L", "R"):
        name = f"{s}KneeForce"
        if name not in outputs:
            continue
        ref = outputs[name][sel]
        f = cg.loads[s + "Knee"].force / mass
        ok = (cg.measured[s] & same_load[s] & np.isfinite(ref).all(axis=1) & (np.linalg.norm(ref, axis=1) > 1.0)
              & (np.linalg.norm(f, axis=1) > 1.0))
        e = np.einsum("nji,nj->ni", jcs_axes(seg[f"{s}_femur"].rotation, seg[f"{s}_tibia"].rotation, joint="knee"),
                      f)
        cands = {"tibia_untorsioned": np.einsum("nji,nj->ni", seg[f"{s}_tibia_untorsioned"].rotation, f),
                 "tibia_ankle_axis": np.einsum("nji,nj->ni", seg[f"{s}_tibia"].rotation, f),
                 "jcs_pycgm2": np.stack([e[:, 1], e[:, 0], e[:, 2]], axis=1)}
        out[s] = {k: dict(zip(_COMPONENTS, ({"rms_pct_peak": st["rms_pct_peak"], "r": st["r"]}
                                            for st in _stats(v, ref, ok)))) for k, v in cands.items()}
    return out


def _figures(cg, outputs, sel, same_load, angle_suffix, directory, name, model) -> list:
    """The clinician's figures with PiG's curves overlaid.

    Same frames, N·m/kg, W/kg; moments and powers NaN where PiG loaded the foot differently.
    """
    ref = {}
    for s in ("L", "R"):
        for j in _JOINTS:
            a = outputs.get(f"{s}{j}Angles{angle_suffix}")
            if a is not None:
                ref[f"{s}{j}Angles"] = np.where(np.abs(a[sel]).sum(axis=1, keepdims=True) > 0, a[sel], np.nan)
            m = outputs.get(f"{s}{j}Moment")
            if m is not None:
                ref[f"{s}{j}Moment"] = np.where(same_load[s][:, None], m[sel] / 1000.0, np.nan)
            p = outputs.get(f"{s}{j}Power")
            if p is not None:
                comp = int(np.argmax(np.nanstd(p[sel], axis=0)))
                ref[f"{s}{j}Power"] = np.where(same_load[s], p[sel][:, comp], np.nan)
    title = f"{name} (biodyn {model['model']}; dashed: the file's PiG/CGM outputs)"
    return write_clinical_figures(cg, directory, stem=name, reference=ref,
                                  reference_label="the file's Plug-in Gait / pyCGM2 outputs", title=title)


def _floors(name: str, spec: dict, r: dict) -> list[dict]:
    rows = []
    mkey = "moments_vs_pig_lowpass" if spec["moment_reference"] == "lowpass" else "moments"
    for s in ("L", "R"):
        for j in _JOINTS:
            st = r[mkey].get(s, {}).get(j, {}).get("X")
            if st is not None:
                if spec["moment_reference"] == "raw":
                    v = st["rms_pct_peak"]
                    rows.append({"file": name, "side": s, "joint": j, "quantity": "sagittal moment RMS [% PiG peak]",
                                 "value": v, "floor": f"<= {FLOORS['moment_rms_pct_peak']:g}",
                                 "met": v is not None and v <= FLOORS["moment_rms_pct_peak"]})
                v = st["r"]
                rows.append({"file": name, "side": s, "joint": j,
                             "quantity": "sagittal moment r" + (" (PiG low-passed 6 Hz)" if mkey != "moments" else ""),
                             "value": v, "floor": f">= {spec['moment_r_floor']:g}",
                             "met": v is not None and v >= spec["moment_r_floor"]})
            st = r["angles"].get(s, {}).get(j, {}).get("X")
            if st is not None:
                v = st["rms"]
                rows.append({"file": name, "side": s, "joint": j, "quantity": "sagittal angle RMS [deg]", "value": v,
                             "floor": f"<= {FLOORS['angle_rms_deg']:g}",
                             "met": v is not None and v <= FLOORS["angle_rms_deg"]})
    return rows


_UB_MARKERS = tuple(m.format(s=s) for m in UPPER_BODY_MARKERS for s in ("L", "R") if "{s}" in m or s == "L")
_UB_OUTPUTS = ("LShoulderAngles", "RShoulderAngles", "LElbowAngles", "RElbowAngles", "LWristAngles", "RWristAngles",
               "LHUO", "RHUO", "LRAO", "RRAO", "LHNO", "RHNO", "LSJC", "RSJC", "LEJC", "REJC", "LWJC", "RWJC")
_UB_PROCESSING = tuple(f"{s}{k}" for k in UPPER_BODY_PRIORS_MM for s in ("L", "R"))


def _upper_body_inventory(root: Path) -> dict:
    """Which C3D of the data set has Plug-in Gait's upper-body markers with data, its outputs and measurements.

    Per file: the upper-body labels (``markers``), those seen in more than half of the frames (``markers_with_data``),
    its upper-body outputs (shoulder/elbow/wrist angles or centres, humerus/radius/hand origins) and subject
    measurements. The centres (:func:`~biodyn.models.marker_model.upper_body_joint_centres`) are validated against a
    file only when it has the whole marker set with data and Plug-in Gait's outputs.
    """
    import ezc3d

    files: dict[str, dict[str, Any]] = {}
    for f in sorted(root.rglob("*.c3d")):
        try:
            c = ezc3d.c3d(str(f))
        except RuntimeError:
            continue
        p = c["parameters"]
        labels = [str(x).strip() for x in p["POINT"]["LABELS"]["value"]]
        proc = [k.replace(" ", "") for k in p.get("PROCESSING", {}) if k != "__METADATA__"]
        pts, res = c["data"]["points"], c["data"]["meta_points"]["residuals"]
        seen = {m: float(np.mean((res[0, labels.index(m)] >= 0) & np.any(pts[:3, labels.index(m)] != 0, axis=0)))
                for m in _UB_MARKERS if m in labels}
        files[str(f.relative_to(root))] = {"markers": list(seen), "markers_seen_fraction": seen,
                                           "markers_with_data": [m for m, v in seen.items() if v > 0.5],
                                           "pig_outputs": [o for o in _UB_OUTPUTS if o in labels],
                                           "measurements": [m for m in _UB_PROCESSING if m in proc]}
    usable = [k for k, v in files.items() if len(v["markers_with_data"]) == len(_UB_MARKERS) and v["pig_outputs"]]
    labelled = [k for k, v in files.items() if v["markers"] and not any(v["markers_seen_fraction"].values())]
    partial = [f"{k} ({', '.join(v['markers'])} in {100 * min(v['markers_seen_fraction'].values()):.0f}–"
               f"{100 * max(v['markers_seen_fraction'].values()):.0f} % of the frames)"
               for k, v in files.items() if any(v["markers_seen_fraction"].values()) and k not in usable]
    why = "" if usable else (
        "no C3D in the data set has Plug-in Gait's upper-body markers (" + " ".join(_UB_MARKERS) + ") with data "
        "together with its upper-body outputs (shoulder, elbow, wrist angles or centres, humerus/radius/hand "
        "origins)" + (f"; {', '.join(labelled)} label them but hold no data for them (seen in 0 % of the frames)"
                      if labelled else "")
        + (f"; {'; '.join(partial)} have only part of the set" if partial else "")
        + ": the upper-body joint centres (biodyn.models.marker_model.upper_body_joint_centres) are checked on "
          "synthetic geometry only (tests/models/test_marker_model.py)")
    return {"validated": bool(usable), "files": files, "why": why}


def _fmt(x, nd=1):
    return "—" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{nd}f}"


def run(*, out, data=None, seeds: int = 20, quiet: bool = False) -> dict:
    """Analyse the three Plug-in Gait trials; write ``OUT/results.json`` and ``OUT/table.txt``.

    Parameters
    ----------
    out : path-like
        Output folder (created).
    data : path-like, optional
        The shared data folder (default: ``BIODYN_DATA``).
    seeds : int
        Unused (no noise is simulated).
    quiet : bool
        No printed table.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    root = Path(data) / DATASET if data is not None else dataset_path(DATASET)
    if not root.is_dir():
        raise DataNotFoundError(f"{root}: the c3d_gait_samples data set is missing (set BIODYN_DATA or --data)")
    files, floors, other_floors = {}, [], []
    for name, spec in TRIALS.items():
        p = root / spec["path"]
        if not p.is_file():
            raise DataNotFoundError(f"{p}: missing from the c3d_gait_samples data set")
        static = root / spec["static"] if spec["static"] else None
        ff = spec.get("flat_foot", False)
        over = spec.get("measurements_override")
        r = analyse_trial(p, static=static, flat_foot=ff, angle_suffix=spec["angle_suffix"], measurements_override=over,
                          figures_dir=out, name=name)
        r["flat_foot"] = {"used": ff, "why": spec.get("flat_foot_reason", "")}
        if over:
            r["measurements_override"] = {"values": over, "why": spec["measurements_override_reason"]}
            d14 = analyse_trial(p, static=static, flat_foot=ff, angle_suffix=spec["angle_suffix"])
            r["marker_diameter_14mm"] = {"moments": d14["moments"], "angles": d14["angles"],
                                         "joint_centre_distance_mm": d14["joint_centre_distance_mm"]}
        # the other variant, for comparison: the one the marker set names where the file was processed by another,
        # else CGM 1.0 where another is declared
        alt_model = r["model"].get("named") or ("cgm1.0" if r["model"]["model"] != "cgm1.0" else None)
        if alt_model is not None:
            alt = analyse_trial(p, static=static, flat_foot=ff, angle_suffix=spec["angle_suffix"], model=alt_model,
                                measurements_override=over)
            r["other_model"] = {"moments": alt["moments"], "angles": alt["angles"],
                                "moments_vs_pig_lowpass": alt["moments_vs_pig_lowpass"], "model": alt["model"],
                                "joint_centre_distance_mm": alt["joint_centre_distance_mm"],
                                "segment_frames_vs_file_deg": alt["segment_frames_vs_file_deg"]}
            other_floors += [{**f, "model": alt_model} for f in _floors(name, spec, r["other_model"])]
        dl = analyse_trial(p, static=static, flat_foot=ff, angle_suffix=spec["angle_suffix"], inertia="deleva",
                           measurements_override=over)
        r["moments_deleva_inertia"] = dl["moments"]
        r["moments_deleva_inertia_vs_pig_lowpass"] = dl["moments_vs_pig_lowpass"]
        r["segment_inertia_deleva"] = dl["segment_inertia"]
        # where de Leva's moments leave Plug-in Gait's: de Leva everywhere but PiG's shank (its transverse inertia)
        sh = analyse_trial(p, static=static, flat_foot=ff, angle_suffix=spec["angle_suffix"],
                           inertia=_DELEVA_PIG_SHANK, measurements_override=over)
        r["moments_deleva_with_pig_shank_inertia"] = sh["moments"]
        files[name] = r
        floors += _floors(name, spec, r)
    results: dict[str, Any] = {
        "dataset": DATASET,
        "processing": {"marker_filter": f"4th-order zero-lag Butterworth, {CUTOFF_HZ:g} Hz, gaps <= 0.1 s filled",
                       "plates": "linear interpolation to the marker times, not filtered",
                       "model": "biodyn.models.marker_model, the variant that processed each file (files.*.model; "
                                "CGM 1.0 = Plug-in Gait lower body: Davis HJC, offset chord KJC/AJC; CGM 2.1: Hara "
                                "HJC, knee in the ankle-axis tibia, JCS moments); Plug-in Gait's inertia table; de "
                                "Leva's in moments_deleva_inertia",
                       "angles": "biodyn.kinematics.jcs, conventions plug-in-gait",
                       "moments": "biodyn.dynamics.segment_kinetics, internal, the variant's frame (CGM 1.0 "
                                  "distal segment axes, CGM 2.1 JCS), N·m/kg; "
                                  "X sagittal (+ hip/knee extensor, ankle plantar flexor)",
                       "statistics": "RMS difference as % of PiG's peak |value| and Pearson r over frames with both "
                                     "values and the foot load measured"},
        "floors": floors,
        "floors_met": int(sum(f["met"] for f in floors)),
        "floors_total": len(floors),
        "floors_model": {n: f["model"]["model"] for n, f in files.items()},
        "floors_with_the_other_model": other_floors,
        "floors_with_the_other_model_met": int(sum(f["met"] for f in other_floors)),
        "files": files,
        "upper_body": _upper_body_inventory(root),
    }
    write_json(out / "results.json", results)
    lines = ["sagittal components; moments with Plug-in Gait's inertia table (de Leva's: 'deLeva %pk'; de Leva's "
             "with PiG's shank: 'dL+PiGsh')",
             (f"{'file':16s} {'side':4s} {'joint':6s} {'mom RMS %pk':>11s} {'mom r':>6s} {'r vs 6Hz':>8s} "
              f"{'ang RMS deg':>11s} {'ang r':>6s} {'deLeva %pk':>10s} {'dL+PiGsh':>8s}")]
    for name, r in files.items():
        for s in ("L", "R"):
            for j in _JOINTS:
                m = r["moments"].get(s, {}).get(j, {}).get("X", {})
                ml = r["moments_vs_pig_lowpass"].get(s, {}).get(j, {}).get("X", {})
                a = r["angles"].get(s, {}).get(j, {}).get("X", {})
                dl = r["moments_deleva_inertia"].get(s, {}).get(j, {}).get("X", {})
                dsh = r["moments_deleva_with_pig_shank_inertia"].get(s, {}).get(j, {}).get("X", {})
                lines.append(f"{name:16s} {s:4s} {j:6s} {_fmt(m.get('rms_pct_peak')):>11s} {_fmt(m.get('r'), 3):>6s} "
                             f"{_fmt(ml.get('r'), 3):>8s} {_fmt(a.get('rms'), 2):>11s} {_fmt(a.get('r'), 3):>6s} "
                             f"{_fmt(dl.get('rms_pct_peak')):>10s} {_fmt(dsh.get('rms_pct_peak')):>8s}")
        lines.append(f"  model {r['model']['model']} ({r['model']['why']}); knee in the "
                     f"{r['model']['knee_tibia'].replace('_', ' ')} frame")
        if "other_model" in r:
            alt = r["other_model"]
            tag = f"{name} {alt['model']['model']}"
            for s in ("L", "R"):
                for j in _JOINTS:
                    m = alt["moments"].get(s, {}).get(j, {}).get("X", {})
                    a = alt["angles"].get(s, {}).get(j, {}).get("X", {})
                    lines.append(f"{tag:16s} {s:4s} {j:6s} {_fmt(m.get('rms_pct_peak')):>11s} "
                                 f"{_fmt(m.get('r'), 3):>6s} {'':>8s} {_fmt(a.get('rms'), 2):>11s} "
                                 f"{_fmt(a.get('r'), 3):>6s}")
            lines.append(f"  {alt['model']['model']} joint centres vs PiG [median mm]: " + ", ".join(
                f"{k} {_fmt(v['median_mm'])}" for k, v in alt["joint_centre_distance_mm"].items()))
        kf = r.get("knee_force_axes_vs_file", {})
        if kf:
            lines.append("  the file's knee force vs biodyn's on [RMS % peak, X/Y/Z]: " + "; ".join(
                f"{s} " + ", ".join(f"{k} " + "/".join(_fmt(v[c]["rms_pct_peak"]) for c in _COMPONENTS)
                                    for k, v in kf[s].items()) for s in kf))
        lines.append("  segment axes vs the file's [median deg]: " + ", ".join(
            f"{k} {_fmt(v['median_deg'], 2)}" for k, v in r["segment_frames_vs_file_deg"].items()))
        lines.append("  joint centres vs PiG [median mm]: " + ", ".join(
            f"{k} {_fmt(v['median_mm'])} ({v['reference_point']})" for k, v in r["joint_centre_distance_mm"].items()))
    ub = results["upper_body"]
    lines.append("upper body (shoulder/elbow/wrist centres): " + ("validated" if ub["validated"] else
                                                                   "NOT validated: " + ub["why"]))
    failed = [f for f in floors if not f["met"]]
    lines.append(f"floors met: {results['floors_met']} of {results['floors_total']} (models: "
                 + ", ".join(f"{n} {m}" for n, m in results["floors_model"].items()) + ")")
    if other_floors:
        lines.append(f"with the other variant (files.*.other_model): {results['floors_with_the_other_model_met']} of "
                     f"{len(other_floors)} of those files' floors met")
    for f in failed:
        lines.append(f"  NOT met: {f['file']} {f['side']} {f['joint']} {f['quantity']} = {_fmt(f['value'], 3)} "
                     f"(floor {f['floor']})")
    (out / "table.txt").write_text("\n".join(lines) + "\n", encoding="utf-8")
    if not quiet:
        print("\n".join(lines))
        print(f"results: {out / 'results.json'}")
    return results
