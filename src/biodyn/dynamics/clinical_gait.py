"""Clinical gait output of one trial: Plug-in Gait model, joint angles, internal moments and powers, gait cycles.

One call from a :class:`~biodyn.trial.Trial` (a C3D with Plug-in Gait markers and force plates) to the curves a gait
lab reads, named as Plug-in Gait names its outputs (``LHipAngles``, ``RKneeMoment``, ``LAnklePower``):

1. the Plug-in Gait markers, interior gaps ≤ ``max_gap_s`` filled, the span where all are visible, low-passed
   (4th-order zero-lag Butterworth, ``cutoff_hz``);
2. the subject measurements: ``measurements`` if given, else the C3D ``PROCESSING`` group; the static foot offsets
   (``foot_offsets="auto"``) from the static trial when one is given, as Plug-in Gait computes them
   (:func:`~biodyn.models.marker_model.calibrate_foot_offsets`, ``flat_foot``), else from the measurements
   (``PROCESSING``'s ``LStaticPlantFlex`` …);
3. :func:`~biodyn.models.marker_model.build_marker_model`, :func:`~biodyn.kinematics.jcs.joint_angles`, the plates
   resampled to the marker times (not filtered), :func:`~biodyn.dynamics.segment_kinetics.foot_ground_wrenches`,
   :func:`~biodyn.dynamics.segment_kinetics.newton_euler_bottom_up`,
   :func:`~biodyn.dynamics.segment_kinetics.clinical_moments`;
4. events (:func:`~biodyn.kinematics.gait_cycles.gait_events`).

Moments and powers are NaN in the frames where that foot's load is not measured (on the ground, on no plate).
"""
from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from biodyn.dynamics.segment_kinetics import clinical_moments, foot_ground_wrenches, newton_euler_bottom_up
from biodyn.errors import BiodynError, BiodynWarning, ConfigError, MissingChannelError, ResampledWarning
from biodyn.io.c3d import read_c3d, resample_force_plate
from biodyn.kinematics.gait_cycles import gait_events, normalise_strides, stride_statistics
from biodyn.kinematics.jcs import joint_angles
from biodyn.models.marker_model import (
    MEDIAL_NAMES,
    SubjectMeasurements,
    build_marker_model,
    calibrate_foot_offsets,
    declared_cgm_model,
    declared_flat_foot,
    isb_foot_offsets,
)
from biodyn.signal import fill_gaps, filter_butterworth

__all__ = ["JOINTS", "PIG_MARKERS", "ClinicalGait", "clinical_gait_of_c3d", "compute_clinical_gait"]

#: Plug-in Gait lower-body marker names without the side letter (``SACR`` is used as is).
PIG_MARKERS = ("ASI", "PSI", "THI", "THI2", "KNE", "TIB", "ANK", "HEE", "TOE")
JOINTS = ("Hip", "Knee", "Ankle")
_PAIRS = {"Hip": ("pelvis", "{s}_femur"), "Knee": ("{s}_femur", "{s}_{knee_tibia}"),
          "Ankle": ("{s}_tibia", "{s}_foot")}


@dataclass(frozen=True)
class ClinicalGait:
    """The clinical curves of one trial.

    Attributes
    ----------
    time : (N,) ndarray [s]
        The analysed frames (markers all visible).
    frames : (N,) ndarray of int
        Their indices in the trial's marker frames.
    angles : dict
        ``"LHipAngles"`` … → (N, 3) [deg], (sagittal, frontal, transverse) (:mod:`biodyn.kinematics.jcs`).
    moments : dict
        ``"LHipMoment"`` … → (N, 3) [N·m/kg], internal, in ``moment_frame``.
    powers : dict
        ``"LHipPower"`` … → (N,) [W/kg].
    loads : dict
        ``"LHip"`` … → :class:`~biodyn.dynamics.segment_kinetics.JointLoads` [N, N·m, W], lab.
    measured : dict side → (N,) bool
        Frames whose load on that foot is known.
    ground : dict side → (force (N, 3) [N], moment about the lab origin (N, 3) [N·m])
    events : dict side → :class:`~biodyn.kinematics.gait_cycles.GaitEvents`
    model : MarkerModel
    conventions, moment_frame : str
    plate_assignment : list of dict
    notes : list of str
        What was chosen and why (measurement sources, static offsets, events).
    """

    time: np.ndarray
    frames: np.ndarray
    angles: dict
    moments: dict
    powers: dict
    loads: dict
    measured: dict
    ground: dict
    events: dict
    model: Any
    conventions: str
    moment_frame: str
    plate_assignment: list = field(default_factory=list)
    notes: list = field(default_factory=list)

    def columns(self) -> dict:
        """Plug-in Gait-named columns.

        ``"LHipAngles_X"`` [deg], ``"LKneeMoment_Y"`` [N·m/kg], ``"RAnklePower_Z"`` [W/kg] (Plug-in Gait writes the
        power in Z) → (N,) arrays.
        """
        out = {}
        for group in (self.angles, self.moments):
            for name, v in group.items():
                for i, c in enumerate("XYZ"):
                    out[f"{name}_{c}"] = v[:, i]
        for name, v in self.powers.items():
            out[f"{name}_Z"] = v
        return out

    def cycle_summary(self) -> dict:
        """Per side: events, the complete strides on 0–100 % of the gait cycle, mean ± SD (for ``results.json``).

        Returns
        -------
        dict
            ``"L"``, ``"R"`` → ``events_source`` (None without events), ``foot_strike_s``, ``foot_off_s``,
            ``stance_pct`` (per stride), and ``angles_deg``, ``moments_N_m_per_kg`` (joint → ``n_strides``, ``mean``,
            ``sd``: 101 × (X, Y, Z) lists), ``powers_W_per_kg`` (joint → 101 values); ``"cycle_pct"`` (101,).
            Strides with a NaN sample (a moment where the foot's load is not measured) are left out of that curve.
        """
        out: dict[str, Any] = {}
        for s in ("L", "R"):
            ev = self.events.get(s)
            if ev is None:
                out[s] = {"events_source": None}
                continue
            entry: dict[str, Any] = {"events_source": ev.source, "foot_strike_s": ev.foot_strike.tolist(),
                                     "foot_off_s": ev.foot_off.tolist(), "angles_deg": {}, "moments_N_m_per_kg": {},
                                     "powers_W_per_kg": {}}
            for key, group, kind in (("angles_deg", self.angles, "Angles"),
                                     ("moments_N_m_per_kg", self.moments, "Moment"),
                                     ("powers_W_per_kg", self.powers, "Power")):
                for j in JOINTS:
                    st = normalise_strides(self.time, group[f"{s}{j}{kind}"], ev)
                    if st["strides"].shape[0] == 0:
                        entry[key][j] = {"n_strides": 0}
                        continue
                    stats = stride_statistics(st["strides"])
                    entry[key][j] = {"n_strides": stats["n_strides"], "mean": np.round(stats["mean"], 4).tolist(),
                                     "sd": np.round(stats["sd"], 4).tolist(), "strides_s": st["strike_s"].tolist()}
                    if kind == "Angles" and j == "Hip":
                        entry["stance_pct"] = [None if not np.isfinite(x) else round(float(x), 2)
                                               for x in st["stance_pct"]]
            out[s] = entry
        out["cycle_pct"] = np.linspace(0.0, 100.0, 101).tolist()
        return out


def _medial_names(markers) -> dict:
    """Joint ("knee", "ankle") → side → the medial marker seen in every frame (epicondyle, malleolus), if any."""
    out: dict = {}
    for joint, names in MEDIAL_NAMES.items():
        for s in ("L", "R"):
            seen = [n.format(s=s) for n in names if n.format(s=s) in markers.labels
                    and np.isfinite(markers.get(n.format(s=s))).all(axis=1).all()]
            if seen:
                out.setdefault(joint, {})[s] = seen[0]
    return out


def _pig_markers(markers, extra=()):
    keep = []
    for lb in markers.labels:
        pig = (lb[:1] in ("L", "R") and lb[1:] in PIG_MARKERS) or lb == "SACR" or lb in extra
        if pig and np.isfinite(markers.get(lb)).all(axis=1).mean() > 0.5:  # seen in fewer frames: not used
            keep.append(lb)
    if not keep:
        raise MissingChannelError(f"{markers.meta.get('source', 'the trial')}: no Plug-in Gait lower-body marker "
                                  "(LASI, RASI, LPSI, RPSI, LTHI, LKNE, LTIB, LANK, LHEE, LTOE …)")
    return markers.select(keep)


def compute_clinical_gait(trial, /, *, static=None, measurements=None, conventions: str = "plug-in-gait",
                          moment_frame: str | None = None, inertia: str | Mapping = "deleva",
                          flat_foot: bool | Mapping = False,
                          foot_offsets: str = "auto", cutoff_hz: float = 6.0, max_gap_s: float = 0.1,
                          up=(0.0, 0.0, 1.0), model: str = "cgm1.0") -> ClinicalGait:
    """Plug-in Gait model, angles, moments and powers of ``trial`` (module docstring for the steps).

    Parameters
    ----------
    trial : Trial
        Markers [m] with the Plug-in Gait lower-body set, force plates, events, subject (``PROCESSING``).
    static : Trial or TimeSeries, optional
        The static trial (markers), for the foot offsets.
    measurements : SubjectMeasurements, optional
        Overrides ``PROCESSING``.
    conventions : {"plug-in-gait", "isb"}
        ``"isb"`` with ``static``: the ankle's distal frame is Wu et al.'s calcaneus frame
        (:func:`~biodyn.models.marker_model.isb_foot_offsets`); with a medial knee (ankle) marker on both sides
        in every frame (``LKNEin`` …, :data:`~biodyn.models.marker_model.MEDIAL_NAMES`), Wu et al.'s femur (tibia):
        the knee (ankle) centre at the epicondyles' (malleoli's) midpoint, the lateral axis along their line.
    moment_frame : {"distal", "proximal", "jcs"}, optional
        Default: the model's (``"jcs"`` for ``"cgm2.1"``, pyCGM2's CGM 2.1 setting; else ``"distal"``, Plug-in
        Gait's).
    inertia : {"deleva", "plug-in-gait"} or Mapping
        For every segment, or per segment (:func:`~biodyn.models.marker_model.build_marker_model`).
    flat_foot : bool or Mapping
        Plug-in Gait's flat-foot option, for offsets computed from ``static``: both feet, or per side
        (``{"L": True, "R": True}``, :func:`~biodyn.models.marker_model.declared_flat_foot`).
    foot_offsets : {"auto", "static", "measurements"}
        Where the static plantar-flexion and rotation offsets come from (``"auto"``: the static trial if given,
        else the measurements).
    cutoff_hz : float
        Marker low-pass cut-off [Hz].
    max_gap_s : float
        Longest marker gap filled [s].
    up : (3,) array_like
        Lab vertical.
    model : {"cgm1.0", "cgm1.1", "cgm2.1"}
        Conventional Gait Model variant (:func:`~biodyn.models.marker_model.build_marker_model`).

    Raises
    ------
    ConfigError
        No body mass / leg lengths / widths (give ``measurements`` or fill ``PROCESSING``), or static foot offsets
        unknown and no static trial.
    MissingChannelError
        A Plug-in Gait marker missing.
    """
    if trial.markers is None:
        raise MissingChannelError(f"{trial.source}: no markers")
    source = trial.source or "the trial"
    notes = []
    # ISB (Wu et al. 2002): the femur from the epicondyles, the tibia from the malleoli, where both sides have them
    medial = _medial_names(trial.markers) if conventions == "isb" else {}
    methods = {f"{j}_method": "medial" if len(medial.get(j, {})) == 2 else "auto" for j in ("knee", "ankle")}
    extra = [n for j in medial for s, n in medial[j].items() if methods[f"{j}_method"] == "medial"]
    mk = fill_gaps(_pig_markers(trial.markers, extra), max_gap_s=max_gap_s, edges="keep", warn=False)
    ok = np.isfinite(mk.values).all(axis=(1, 2))
    idx = np.flatnonzero(ok)
    if idx.size < 10 or not ok[idx[0]:idx[-1] + 1].all():
        raise MissingChannelError(f"{source}: the Plug-in Gait markers are not all visible over one span of ≥ 10 "
                                  f"frames (gaps longer than {max_gap_s:g} s); fill the gaps or trim the trial")
    i0, i1 = int(idx[0]), int(idx[-1])
    if i0 > 0 or i1 < len(ok) - 1:
        notes.append(f"frames {i0}–{i1} of {len(ok)} analysed (all Plug-in Gait markers visible)")
    mk = mk.with_values(mk.values[i0:i1 + 1], time=mk.time[i0:i1 + 1])
    mf = filter_butterworth(mk, cutoff_hz=cutoff_hz)
    if measurements is None:
        measurements = SubjectMeasurements.from_mapping(trial.subject.extra, source=f"{source} PROCESSING")
        notes.append("subject measurements from the C3D PROCESSING group")
    meas = measurements
    if foot_offsets not in ("auto", "static", "measurements"):
        raise ConfigError(f"foot_offsets must be 'auto', 'static' or 'measurements'; found {foot_offsets!r}")
    use_static = foot_offsets == "static" or (foot_offsets == "auto" and static is not None)
    if use_static:
        if static is None:
            raise ConfigError(f"{source}: foot_offsets='static' needs the static trial (static=…)")
        sm = getattr(static, "markers", static)
        offs = calibrate_foot_offsets(sm, meas, flat_foot=flat_foot, up=up)
        meas = meas.with_foot_offsets(offs)
        ff = {k: bool(flat_foot.get(k, False)) for k in ("L", "R")} if isinstance(flat_foot, Mapping) else flat_foot
        notes.append(f"static foot offsets from the static trial (flat foot: {ff}): "
                     + ", ".join(f"{s} plantar flexion {o.plantar_flexion_rad:.4f} rad, rotation "
                                 f"{o.rotation_offset_rad:.4f} rad" for s, o in offs.items()))
    else:
        unknown = [s for s in ("L", "R") if not (math.isfinite(meas.static_plantar_flexion_rad.get(s, math.nan))
                                                 and math.isfinite(meas.static_rotation_offset_rad.get(s, math.nan)))]
        if unknown:
            raise ConfigError(f"{source}: the static foot offsets of {', '.join(unknown)} are unknown: give the static "
                              "trial, or LStaticPlantFlex/LStaticRotOff … in the subject measurements")
        notes.append("static foot offsets from the subject measurements")
    if moment_frame is None:
        moment_frame = "jcs" if model == "cgm2.1" else "distal"
    isb_foot = None
    if conventions == "isb":
        for j, (seg_name, what) in {"knee": ("femur", "epicondyles"), "ankle": ("tibia", "malleoli")}.items():
            if methods[f"{j}_method"] == "medial":
                notes.append(f"ISB {seg_name}: Wu et al. (2002)'s, from the {what} ({', '.join(medial[j].values())} "
                             f"with the lateral markers): the {j} centre is their midpoint")
            else:
                notes.append(f"ISB {seg_name}: no medial {j} marker on both sides in every frame; the {what}' line "
                             f"is Plug-in Gait's chord construction (same axes as Plug-in Gait's)")
        if static is not None:
            st_mk = getattr(static, "markers", static)
            st_medial = _medial_names(st_mk)
            st_ok = all(methods[f"{j}_method"] != "medial" or len(st_medial.get(j, {})) == 2 for j in ("knee", "ankle"))
            isb_foot = isb_foot_offsets(st_mk, meas, hip_method="hara" if model == "cgm2.1" else "davis",
                                        **(methods if st_ok else {}))
            notes.append("ISB ankle: the foot is Wu et al. (2002)'s calcaneus frame, the tibia's frame in the static "
                         "trial (ankle angles 0 in that posture) carried by the foot markers")
        else:
            notes.append("ISB ankle: Wu et al.'s calcaneus frame needs a neutral (static) trial; without one the "
                         "Plug-in Gait anatomical foot (its static offsets) is used with ISB's signs and sequence")
    marker_model = build_marker_model(mf, meas, inertia=inertia, model=model, isb_foot=isb_foot, **methods)
    notes.append(f"model {marker_model.methods['model']}: knee angles and moments in the "
                 f"{marker_model.methods['knee_tibia'].replace('_', ' ')} frame, hip joint centres by "
                 f"{marker_model.methods['hip']}, moments in the {moment_frame} frame")
    fs = float(mf.rate_hz)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ResampledWarning)
        plates = [resample_force_plate(p, mf.time) for p in trial.force_plates]
    if plates:
        notes.append(f"{len(plates)} force plates resampled (linear) to the {fs:g} Hz marker times, not filtered")
    ground, measured, assignment = foot_ground_wrenches(mf, plates, up=up)
    loads = newton_euler_bottom_up(marker_model, ground, fs_hz=fs, up=up)
    seg = marker_model.segments
    angles, moments, powers, events = {}, {}, {}, {}
    for s in ("L", "R"):
        for j in JOINTS:
            p, d = (x.format(s=s, knee_tibia=marker_model.methods["knee_tibia"]) for x in _PAIRS[j])
            if j == "Ankle" and f"{s}_foot_isb" in seg and conventions == "isb":
                d = f"{s}_foot_isb"
            angles[f"{s}{j}Angles"] = joint_angles(seg[p].rotation, seg[d].rotation, joint=j.lower(), side=s,
                                                   conventions=conventions)
            m = clinical_moments(loads[s + j], marker_model, frame=moment_frame, conventions=conventions) / meas.mass_kg
            moments[f"{s}{j}Moment"] = np.where(measured[s][:, None], m, np.nan)
            powers[f"{s}{j}Power"] = np.where(measured[s], loads[s + j].power / meas.mass_kg, np.nan)
        try:
            events[s] = gait_events(trial.events, s, assignment=assignment, markers=mf, up=up)
        except ConfigError as exc:
            notes.append(f"no gait events for side {s}: {exc}")
    return ClinicalGait(time=mf.time, frames=np.arange(i0, i1 + 1), angles=angles, moments=moments, powers=powers,
                        loads=loads, measured=measured, ground=ground, events=events, model=marker_model,
                        conventions=conventions, moment_frame=moment_frame, plate_assignment=assignment, notes=notes)


#: Landmarks :func:`clinical_gait_of_c3d` needs per side (SACR may replace the PSIS pair)
_NEEDED = ("ASI", "THI", "KNE", "TIB", "ANK", "HEE", "TOE")


def _missing_landmarks(labels) -> list[str]:
    have = set(labels)
    miss = [f"{s}{m}" for s in "LR" for m in _NEEDED if f"{s}{m}" not in have]
    if not ({"LPSI", "RPSI"} <= have or "SACR" in have):
        miss.append("LPSI/RPSI or SACR")
    return miss


def clinical_gait_of_c3d(c3d, /, *, static=None, conventions: str = "plug-in-gait", moment_frame: str | None = None,
                         inertia: str = "deleva", flat_foot: bool | None = None) -> tuple[ClinicalGait | None, dict]:
    """The clinical curves of a Plug-in Gait C3D trial, with what was chosen and why; or why not.

    The Conventional Gait Model variant the file declares (:func:`~biodyn.models.marker_model.declared_cgm_model`);
    the flat-foot option: ``flat_foot`` if given, else as the static trial's (else the trial's) ``PROCESSING``
    declares it (:func:`~biodyn.models.marker_model.declared_flat_foot`), else off.

    Parameters
    ----------
    c3d : path
        The trial (Plug-in Gait lower-body markers, force plates, ``PROCESSING`` measurements).
    static : path, optional
        The static trial; used when it is a ``.c3d``.
    conventions, moment_frame, inertia : str
        As for :func:`compute_clinical_gait`.
    flat_foot : bool, optional

    Returns
    -------
    (ClinicalGait or None, dict)
        The curves (None when not computed) and ``computed``, ``why`` (when not) or ``model``, ``model_why``,
        ``conventions``, ``moment_frame``, ``inertia``, ``flat_foot`` (``used``, ``why``).

    Warns
    -----
    BiodynWarning
        The trial has the landmarks but the model cannot be built (e.g. no leg length in ``PROCESSING``).
    """
    trial = read_c3d(c3d)
    if trial.markers is None:
        return None, {"computed": False, "why": "the C3D holds no marker trajectories"}
    missing = _missing_landmarks(trial.markers.labels)
    if missing:
        return None, {"computed": False, "why": "the markers are not the Plug-in Gait lower-body set (missing "
                      f"{', '.join(missing[:6])}{' …' if len(missing) > 6 else ''})"}
    chosen = declared_cgm_model(trial.subject.marker_sets, parameters=trial.subject.extra)
    st_trial = None if static is None or Path(static).suffix.lower() != ".c3d" else read_c3d(static)
    ff_info: dict[str, Any]
    if st_trial is None:
        ff_info = {"used": False, "why": "no static .c3d trial: the foot offsets come from PROCESSING"}
    elif flat_foot is not None:
        ff_info = {"used": {"L": bool(flat_foot), "R": bool(flat_foot)}, "why": "--flat-foot" if flat_foot
                   else "--no-flat-foot"}
    else:
        decl = declared_flat_foot(st_trial.subject.extra, trial.subject.extra,
                                  names=(Path(st_trial.source).name, Path(trial.source).name))
        ff_info = {"used": {s: bool(decl[s]) for s in ("L", "R")},
                   "why": decl["why"] + ("" if decl["L"] is not None and decl["R"] is not None
                                          else " (an undeclared side: off, Plug-in Gait's default; --flat-foot)")}
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", BiodynWarning)  # the ID run already said what the plates do
            cg = compute_clinical_gait(trial, static=None if st_trial is None else st_trial.markers,
                                       model=chosen["model"], conventions=conventions, moment_frame=moment_frame,
                                       inertia=inertia, flat_foot=ff_info["used"] if st_trial is not None else False)
    except BiodynError as exc:
        warnings.warn(f"{Path(trial.source).name}: Plug-in Gait joint angles/moments/powers not computed: "
                      f"{exc}", BiodynWarning, stacklevel=2)
        return None, {"computed": False, "why": str(exc)}
    return cg, {"computed": True, "model": chosen["model"], "model_why": chosen["why"],
                "conventions": cg.conventions, "moment_frame": cg.moment_frame,
                "moment_frame_why": "given" if moment_frame else f"the {chosen['model']} default",
                "inertia": inertia, "flat_foot": ff_info}
