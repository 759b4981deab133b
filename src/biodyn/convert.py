"""``biodyn convert TRIAL.c3d --out DIR [--model X.osim]``: a C3D trial → the files OpenSim's IK and ID tools read.

Written in ``DIR`` (``<trial>`` = the C3D's stem):

* ``<trial>.trc`` — every marker of the C3D in OpenSim's ground axes (y up) and metres (with ``--model`` the
  model's markers first, in the model's order: OpenSim's IK result depends on the order of the markers, and
  this order makes it equal to ``biodyn id --model X.osim --markers TRIAL.c3d``'s ``ik.mot``). The lab's vertical is the
  axis of the largest summed plate force (the markers' spread without plates), signed so that the markers stand
  above the floor (:func:`biodyn.kinematics.opensim_ik.markers_in_opensim_ground`); the smallest rotation ``R``
  takes it onto +y (lab z-up → y-up: −90° about x). Plates are turned by the same ``R``.
* ``<trial>_grf.mot`` — the ground reaction **on the subject** per foot, in the column convention of OpenSim's
  gait examples (``subject01_walk1_grf.mot``): right foot ``ground_force_vx/vy/vz`` [N], ``ground_force_px/py/pz``
  (centre of pressure [m], ground), ``ground_torque_x/y/z`` (free moment about the COP [N·m]); left foot the same
  with the prefix ``1_``. Each loaded interval of a plate (vertical force above :data:`LOAD_MIN_N` and a COP) goes to
  one foot; a foot on two plates at once gets their sum, ``F = ΣF_k``, at the point ``p`` of the plates' surface
  height ``h`` (force-weighted) where the moment of the sum is vertical: ``p_x = (M_z + h F_x)/F_y``,
  ``p_z = (h F_z − M_x)/F_y`` with ``M = Σ(p_k × F_k + T_k)``, free moment ``T_y = M_y − (p_z F_x − p_x F_z)``
  (one plate: its own COP and free moment). Where a foot carries nothing, force and torque are 0 and the COP holds
  its nearest loaded value (OpenSim's spline of the point then has no jump at contact).
* ``<trial>_grf.xml`` — the ``ExternalLoads`` of the two feet (``calcn_r`` / ``calcn_l``, or the model's hindfoot
  bodies with ``--model``), data file ``<trial>_grf.mot``.
* ``<trial>_setup_ik.xml``, ``<trial>_setup_id.xml`` — OpenSim 4.6 ``InverseKinematicsTool`` and ``InverseDynamicsTool``
  set-ups written by OpenSim itself, with paths relative to ``DIR`` (run them from ``DIR``: the tools of OpenSim 4.6's
  Python API resolve relative paths against the working directory): the trial's time range, every model marker present
  in the ``.trc`` with weight 1 (accuracy 1e-5), IK output ``<trial>_ik.mot``; ID from it with the external loads,
  coordinates low-passed at 6 Hz, muscles excluded, output ``<trial>_id.sto``. Without ``--model`` their ``model_file``
  is ``Unassigned`` (fill it in; ``convert.json`` says so).
* ``convert_ik/`` (with ``--model``) — the OpenSim IK that placed the feet.
* ``convert.json`` — the rotation, the plate → foot assignment (intervals [s] per plate and how each was decided),
  frames with both feet on one plate, frames with a foot on the ground on no plate, the vertical force at
  mid-stance per body weight, the files.

Which foot is on a plate: with ``--model``, OpenSim's IK of the model
(:func:`~biodyn.kinematics.opensim_ik.run_opensim_ik`) places the foot bodies and
:func:`~biodyn.dynamics.inverse3d.assign_plates_to_feet` takes the foot nearest to the COP; without, the feet's markers
of the marker set detected from the labels (or ``foot_markers``) and
:func:`~biodyn.dynamics.plate_contact.detect_foot_contact` (foot markers on the ground inside the plate's outline). Both
feet on one plate at once, or a foot on the ground on no plate, are warned about
(:class:`~biodyn.errors.BiodynWarning`) and reported, never silently passed on.
"""
from __future__ import annotations

import os
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from biodyn.dynamics.inverse3d import _default_feet, assign_plates_to_feet
from biodyn.dynamics.plate_contact import detect_foot_contact, frame_intervals
from biodyn.engines import OpenSimEngine, load_opensim_model
from biodyn.engines._opensim import _import_opensim
from biodyn.errors import BiodynWarning, ConfigError, InputFileError
from biodyn.io import ExternalForceSpec, ExternalLoadsSpec, read_mot, write_external_loads, write_mot, write_trc
from biodyn.kinematics.opensim_ik import markers_in_opensim_ground, run_opensim_ik
from biodyn.models.markersets import load_markerset
from biodyn.pipeline._id_read import (
    _read_c3d,
    _read_markers,
    analysis_window,
    orient_reactions_upward,
    read_ground_reactions,
    resample_wrenches,
    rotate_wrenches,
    wrenches_to_plates,
)
from biodyn.pipeline._id_subject import _choose_markerset, _usable_labels
from biodyn.results import Result, write_json
from biodyn.timeseries import TimeSeries

__all__ = ["ConvertResult", "convert_c3d", "feet_ground_reactions", "LOAD_MIN_N", "FOOT_COLUMNS"]

#: Vertical plate force [N] above which a plate sample is loaded (as
#: :func:`~biodyn.dynamics.inverse3d.assign_plates_to_feet`).
LOAD_MIN_N = 20.0
#: Column prefixes per foot (OpenSim's gait examples): (force, point, torque) identifiers.
FOOT_COLUMNS = {"r": ("ground_force_v", "ground_force_p", "ground_torque_"),
                "l": ("1_ground_force_v", "1_ground_force_p", "1_ground_torque_")}
_DEFAULT_FEET = {"r": "calcn_r", "l": "calcn_l"}


@dataclass(frozen=True)
class ConvertResult(Result):
    """What :func:`convert_c3d` wrote (paths) and the ``convert.json`` report."""

    files: dict = field(default_factory=dict)
    report: dict = field(default_factory=dict)


def _intervals(mask) -> list[tuple[int, int]]:
    idx = np.flatnonzero(np.diff(np.concatenate([[0], np.asarray(mask, int), [0]])))
    return list(zip(idx[::2].tolist(), idx[1::2].tolist()))


def feet_ground_reactions(wrenches: Sequence, sides: Sequence, /) -> dict:
    """Per foot, the sum of the plate samples assigned to it, as force, COP and free moment (module docstring).

    Parameters
    ----------
    wrenches : sequence of Wrench
        Plates (P), force on the subject [N] at the COP [m] with the free moment [N·m], ground axes (y up), one
        common time (N,).
    sides : sequence of (N,) arrays of str
        Per plate and sample the foot (``"r"``, ``"l"``) carrying it, ``""`` for none (unloaded).

    Returns
    -------
    dict
        side → (force (N, 3), point (N, 3), torque (N, 3)).
    """
    out = {}
    for side in ("r", "l"):
        F = np.zeros((wrenches[0].time.size, 3))
        M = np.zeros_like(F)
        hw = np.zeros(F.shape[0])
        for w, s in zip(wrenches, sides):
            on = (np.asarray(s) == side)[:, None]
            f = np.where(on, np.nan_to_num(w.force), 0.0)
            p = np.where(on, np.nan_to_num(w.point), 0.0)
            F += f
            M += np.cross(p, f) + np.where(on, np.nan_to_num(w.moment), 0.0)
            hw += p[:, 1] * f[:, 1]
        loaded = F[:, 1] > 0
        P = np.zeros_like(F)
        with np.errstate(invalid="ignore", divide="ignore"):
            h = np.where(loaded, hw / F[:, 1], 0.0)
            P[:, 0] = np.where(loaded, (M[:, 2] + h * F[:, 0]) / F[:, 1], 0.0)
            P[:, 2] = np.where(loaded, (h * F[:, 2] - M[:, 0]) / F[:, 1], 0.0)
        P[:, 1] = h
        T = np.zeros_like(F)
        T[:, 1] = np.where(loaded, M[:, 1] - (P[:, 2] * F[:, 0] - P[:, 0] * F[:, 2]), 0.0)
        if loaded.any():  # hold the COP where unloaded (nearest loaded sample, earlier first)
            k = np.flatnonzero(loaded)
            idx = np.arange(F.shape[0])
            prev = np.maximum.accumulate(np.where(loaded, idx, -1))
            nxt = k[np.clip(np.searchsorted(k, idx), 0, k.size - 1)]
            src = np.where(prev >= 0, prev, nxt)
            P = P[src]
        out[side] = (F, P, T)
    return out


def _foot_markers(mk, foot_markers):
    """side → labels of the foot's markers: given, else from the marker set detected from the labels."""
    if foot_markers:
        feet = {s: [lb for lb in labels if lb in mk.labels] for s, labels in foot_markers.items()}
        missing = {s: [lb for lb in foot_markers[s] if lb not in mk.labels] for s in foot_markers}
        if any(missing.values()) or set(feet) != {"r", "l"}:
            raise ConfigError(f"--foot-markers: give r=... and l=... with labels of the trial; not in it: {missing}")
        return feet, "given (--foot-markers)"

    try:
        ms, choice = _choose_markerset("auto", mk)
        sets = [(ms, f"marker set {ms.name} {choice}")]
    except Exception:  # labels of no whole set: the feet of a set may still be there (BTK's Gait.c3d)
        sets = [(load_markerset(n), f"the foot markers of {n} (the labels determine no whole marker set)")
                for n in ("plug_in_gait_lower", "plug_in_gait", "opensim_gait")]
    usable = set(_usable_labels(mk))
    for ms, how in sets:
        feet: dict = {}
        for m in ms.markers:
            if m.segment.startswith(("hindfoot_", "forefoot_")) and m.name in usable:
                feet.setdefault(m.segment.rsplit("_", 1)[1], []).append(m.name)
        if set(feet) == {"r", "l"}:
            return feet, how
    raise ConfigError(f"{(mk.meta or {}).get('source', 'the trial')}: cannot tell the feet from the labels (no foot "
                      "markers of plug_in_gait_lower, plug_in_gait or opensim_gait for both feet); give --model X.osim "
                      "(feet from the model along OpenSim's IK) or --foot-markers r=RHEE,RTOE --foot-markers "
                      "l=LHEE,LTOE")


def _fill(labels: np.ndarray) -> np.ndarray:
    """Empty entries take the previous non-empty one (the next one before the first)."""
    out = labels.copy()
    idx = np.flatnonzero(out != "")
    if idx.size == 0:
        return out
    k = np.arange(out.size)
    prev = np.maximum.accumulate(np.where(out != "", k, -1))
    return out[np.where(prev >= 0, prev, idx[0])]


def _sides_from_frames(wrenches, loaded, t_mk, votes, fallback):
    """Per plate and sample, the foot carrying it (``""`` unloaded), and a log of the contacts.

    ``votes``: side → (N_mk, P) bool, the foot on plate k in a marker frame. Within a loaded interval each marker
    frame where one foot alone is on the plate names that foot; frames with both feet (the plate measures their sum)
    or none keep the foot that was on it before (after, at the start). A plate sample takes its nearest marker
    frame's foot, so a plate that one foot leaves as the other arrives is split between them. Without any frame
    naming a foot, ``fallback(k, i0, i1)`` gives ``(side, how)`` for the interval.
    """
    sides, log = [], []
    rv, lv = votes["r"], votes["l"]
    for k, w in enumerate(wrenches):
        s = np.full(w.time.size, "", dtype=object)
        entries = []
        for i0, i1 in _intervals(loaded[k]):
            inside = np.flatnonzero((t_mk >= w.time[i0] - 1e-9) & (t_mk <= w.time[i1 - 1] + 1e-9))
            one = np.where(rv[inside, k] & ~lv[inside, k], "r", np.where(lv[inside, k] & ~rv[inside, k], "l", ""))
            both = rv[inside, k] & lv[inside, k]
            if inside.size == 0 or not (one != "").any():
                side, how = fallback(k, i0, i1)
                s[i0:i1] = side
                entries.append({"foot": side, "t0_s": float(w.time[i0]), "t1_s": float(w.time[i1 - 1]), "how": how,
                                "frames_both_feet": int(both.sum()), "by_nearest_foot": True})
                continue
            frame_side = _fill(one.astype(object))
            tt = w.time[i0:i1]
            near = np.clip(np.searchsorted(t_mk[inside], tt), 0, inside.size - 1)
            before = np.clip(near - 1, 0, inside.size - 1)
            near = np.where(np.abs(t_mk[inside][before] - tt) <= np.abs(t_mk[inside][near] - tt), before, near)
            s[i0:i1] = frame_side[near]
            for a, b in _runs(s[i0:i1]):
                run_frames = (t_mk[inside] >= tt[a] - 1e-9) & (t_mk[inside] <= tt[b - 1] + 1e-9)
                side = s[i0 + a]
                entries.append({"foot": side, "t0_s": float(tt[a]), "t1_s": float(tt[b - 1]),
                                "how": f"foot {side} alone on the plate in "
                                       f"{int(np.count_nonzero(one[run_frames] == side))} of "
                                       f"{int(run_frames.sum())} frames",
                                "frames_both_feet": int(both[run_frames].sum()), "by_nearest_foot": False})
        sides.append(s)
        log.append({"plate": w.name, "contacts": entries})
    return sides, log


def _runs(labels) -> list[tuple[int, int]]:
    """Runs of equal entries: ``[(start, stop), ...]``."""
    labels = np.asarray(labels, dtype=object)
    cut = np.flatnonzero(labels[1:] != labels[:-1]) + 1
    edges = np.concatenate([[0], cut, [labels.size]])
    return list(zip(edges[:-1].tolist(), edges[1:].tolist()))


def _rel(path: Path, start: Path) -> str:
    return os.path.relpath(Path(path).resolve(), Path(start).resolve())


def _write_setups(out: Path, stem: str, *, model, markers_in_trc, t0, t1, half) -> dict:
    osim = _import_opensim()
    model_file = _rel(model, out) if model is not None else "Unassigned"
    ik = osim.InverseKinematicsTool()
    ik.setName(stem)
    ik.set_model_file(model_file)
    ik.setMarkerDataFileName(f"{stem}.trc")
    ik.setStartTime(float(t0))
    ik.setEndTime(float(t1))
    ik.setOutputMotionFileName(f"{stem}_ik.mot")
    ik.setResultsDir(".")
    ik.set_accuracy(1e-5)
    ik.set_report_errors(False)
    ik.set_report_marker_locations(False)
    tasks = osim.IKTaskSet()
    if model is not None:
        m = osim.Model(str(model))
        names = [m.getMarkerSet().get(i).getName() for i in range(m.getMarkerSet().getSize())]
        names = [n for n in names if n in markers_in_trc]
    else:
        names = list(markers_in_trc)
    for n in names:
        t = osim.IKMarkerTask()
        t.setName(n)
        t.setApply(True)
        t.setWeight(1.0)
        tasks.cloneAndAppend(t)
    ik.set_IKTaskSet(tasks)
    ik_path = out / f"{stem}_setup_ik.xml"
    ik.printToXML(str(ik_path))
    idt = osim.InverseDynamicsTool()
    idt.setName(stem)
    idt.setModelFileName(model_file)
    idt.setCoordinatesFileName(f"{stem}_ik.mot")
    idt.setExternalLoadsFileName(f"{stem}_grf.xml")
    idt.setLowpassCutoffFrequency(6.0)
    # OpenSim writes the ID tool's time range to 6 significant digits (7.63333 for 7.633333...) and the tool starts
    # and ends at the last coordinate frame at or before each bound: a quarter sample after the first and the last
    # frame keeps both whatever the rounding (FunctionalWalk, 120 Hz: 7.63333 dropped the last frame)
    idt.setStartTime(float(t0) + 0.5 * half)
    idt.setEndTime(float(t1) + 0.5 * half)
    idt.setOutputGenForceFileName(f"{stem}_id.sto")
    idt.setResultsDir(".")
    excl = osim.ArrayStr()
    excl.append("Muscles")
    idt.setExcludedForces(excl)
    id_path = out / f"{stem}_setup_id.xml"
    idt.printToXML(str(id_path))
    return {"ik_setup": ik_path, "id_setup": id_path, "ik_tasks": names}


def convert_c3d(c3d, /, *, out, model=None, foot_markers: Mapping[str, Sequence[str]] | None = None,
                time_range=None, quiet: bool = True) -> ConvertResult:
    """Write the OpenSim files of a C3D trial into ``out`` (module docstring); returns paths and the report.

    Parameters
    ----------
    c3d : path
        The trial (markers and force plates).
    out : path, keyword-only
        Output directory (created).
    model : path, keyword-only
        An ``.osim`` model: feet from its foot bodies along OpenSim's IK, ExternalLoads on its hindfoot bodies, set-ups
        that run as written.
    foot_markers : mapping, keyword-only
        ``{"r": [labels], "l": [labels]}``: the feet's markers when the labels are not of a known marker set.
    time_range : (2,) sequence, keyword-only
        [s] (``--t0``/``--t1``): only this window of the trial is converted (markers, plates, set-ups); default the
        whole trial.
    quiet : bool, keyword-only
        No summary line on stdout.

    Returns
    -------
    ConvertResult
        ``files`` (kind → path: ``trc``, ``grf_mot``, ``external_loads``, ``ik_setup``, ``id_setup``, ``report``)
        and ``report`` (the contents of ``convert.json``).

    Raises
    ------
    InputFileError
        Not a C3D, or plates not on one time base.
    ConfigError
        No force platforms; fewer than 3 frames; feet that neither the labels, ``foot_markers`` nor the model name;
        frames where OpenSim's IK has fewer than 3 of the model's markers.
    """
    c3d = Path(c3d)
    if c3d.suffix.lower() != ".c3d" or not c3d.is_file():
        raise InputFileError(c3d, "expected an existing .c3d file (markers and force plates)")
    out = Path(out)
    stem = c3d.stem
    trial = _read_c3d(c3d)
    mk = _read_markers(c3d)
    raw = read_ground_reactions(c3d)
    if time_range is not None:
        lo, hi = analysis_window(mk.time, time_range, source=c3d)
        half = 0.5 * float(np.median(np.diff(mk.time)))
        mk = mk.slice_time(lo - 1e-9, hi + 1e-9)
        raw = tuple(replace(w, time=w.time[m], force=w.force[m], moment=w.moment[m], point=w.point[m])
                    for w in raw for m in [(w.time >= lo - half) & (w.time <= hi + half)])
    if not raw:
        raise ConfigError(f"{c3d}: no force platforms: nothing to give OpenSim's ID tool; convert needs a trial "
                          "with plates")
    out.mkdir(parents=True, exist_ok=True)
    mk_g, R = markers_in_opensim_ground(mk, wrenches=raw)
    wr = rotate_wrenches(raw, R) if not np.allclose(R, np.eye(3)) else tuple(raw)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        wr, negated = orient_reactions_upward(wr, (0.0, 1.0, 0.0))
    for c in caught:
        warnings.warn(f"{c3d.name}: {c.message}", BiodynWarning, stacklevel=2)
    if mk.n_samples < 3:
        raise ConfigError(f"{c3d}: {mk.n_samples} marker frame(s): too short a trial to convert (needs 3 or more)")
    tp = wr[0].time
    if any(w.time.size != tp.size or not np.allclose(w.time, tp) for w in wr):
        raise InputFileError(c3d, "the plates are not sampled at one common time")
    loaded = [(np.nan_to_num(w.force[:, 1]) > LOAD_MIN_N) & np.all(np.isfinite(w.point), axis=1) for w in wr]
    if not any(ld.any() for ld in loaded):
        raise ConfigError(f"{c3d}: no plate carries more than {LOAD_MIN_N:g} N vertically in any sample (plates "
                          f"{', '.join(w.name for w in wr)}): no ground reaction to convert; check the plates' "
                          "channels")
    outlines = [np.asarray(fp.corners) @ R.T if np.isfinite(fp.corners).all() else None for fp in trial.force_plates]
    report: dict = {"source": str(c3d), "lab_to_opensim_rotation": np.round(R, 12).tolist(),
                    "reactions_negated": bool(negated), "load_min_N": LOAD_MIN_N,
                    "markers": {"n": len(mk_g.labels), "rate_hz": float(1 / np.median(np.diff(mk_g.time))),
                                "time_range_s": [float(mk_g.time[0]), float(mk_g.time[-1])]},
                    "plates": {"n": len(wr), "rate_hz": float(1 / np.median(np.diff(tp)))}}
    foot_bodies = dict(_DEFAULT_FEET)
    ik_markers = None
    if model is not None:
        model = Path(model)
        if model.suffix.lower() != ".osim" or not model.is_file():
            raise InputFileError(model, "expected an existing OpenSim .osim model")
        eng = OpenSimEngine(load_opensim_model(model))
        feet = _default_feet(eng.body_names)
        if set(feet) != {"r", "l"}:
            raise ConfigError(f"{model.name}: no calcn_r/toes_r and calcn_l/toes_l (or r_hindfoot/r_forefoot) bodies: "
                              "the feet of the ExternalLoads cannot be named")
        foot_bodies = {s: feet[s][0] for s in feet}
        ik_dir = out / "convert_ik"
        ikr = run_opensim_ik(model, mk, ik_dir / "ik.mot", wrenches=raw)
        ik_markers = ikr.markers
        ikm = read_mot(ikr.motion_file, rotational=(), angle_unit="deg")
        rot = np.asarray(eng.rotational)
        q = ikm.select(eng.coordinate_names).values.copy()
        if bool(ikm.meta.get("in_degrees", True)):
            q[:, rot] = np.deg2rad(q[:, rot])
        t_mk = ikm.time
        plates = wrenches_to_plates(resample_wrenches(wr, t_mk, source=c3d))
        assigned = assign_plates_to_feet(eng, q, plates, feet=feet, split=False, threshold_N=LOAD_MIN_N)
        apf = np.full((t_mk.size, len(wr)), "", dtype=object)  # biodyn id's rule: a whole contact, nearest foot
        for w in assigned:
            k = [p.name for p in plates].index(w.name.split(":")[0])
            apf[w.force[:, 1] > LOAD_MIN_N, k] = next(s for s in feet if feet[s][0] == w.applied_to)
        Rb = {s: eng.body_positions_batch(q, list(feet[s])) for s in feet}
        pts = TimeSeries(t_mk, np.stack([Rb[s][b] for s in ("r", "l") for b in feet[s]], axis=1),
                         labels=tuple(f"{b}_origin" for s in ("r", "l") for b in feet[s]))
        contact_feet = {s: [f"{b}_origin" for b in feet[s]] for s in feet}
        how_feet = f"{model.name}: origins of {', '.join(b for s in feet for b in feet[s])} along OpenSim's IK"
        report["ik"] = {"markers": list(ikr.markers), "missing_model_markers": list(ikr.missing),
                        "motion_file": _rel(ikr.motion_file, out)}
    else:
        contact_feet, how_feet = _foot_markers(mk_g, foot_markers)
        pts, t_mk, apf = mk_g, mk_g.time, None
    contact = detect_foot_contact(pts, contact_feet, wr, up=(0.0, 1.0, 0.0), outlines=outlines)
    votes = {s: contact.plate_feet[s] for s in ("r", "l")}

    def nearest(k, i0, i1):
        if apf is not None:
            inside = (t_mk >= tp[i0] - 1e-9) & (t_mk <= tp[i1 - 1] + 1e-9)
            named = [x for x in apf[inside, k] if x]
            if named:
                side = max(("l", "r"), key=named.count)
                return side, "no foot point on the plate; assign_plates_to_feet: the foot nearest the COP"
        sel = (pts.time >= tp[i0] - 0.05) & (pts.time <= tp[i1 - 1] + 0.05)
        cop = np.nanmean(wr[k].point[i0:i1], axis=0)[[0, 2]]
        d = {}
        for s, labels in contact_feet.items():
            X = pts.select(list(labels)).values[sel][..., [0, 2]]
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                d[s] = float(np.nanmean(np.linalg.norm(X - cop, axis=-1))) if X.size else np.inf
        side = min(sorted(d), key=lambda s: d[s] if np.isfinite(d[s]) else np.inf)
        return side, (f"no foot detected on the plate; nearest foot to the mean COP ({d[side]:.3f} m)")

    sides, log = _sides_from_frames(wr, loaded, t_mk, votes, nearest)
    report["feet"] = {"from": how_feet, "bodies": foot_bodies, "plates": log}
    if apf is not None:  # where biodyn id (a whole contact to one foot) will differ from these files
        k_mk = np.clip(np.searchsorted(t_mk, tp), 0, t_mk.size - 1)
        k_mk = np.where(np.abs(t_mk[np.maximum(k_mk - 1, 0)] - tp) <= np.abs(t_mk[k_mk] - tp), np.maximum(k_mk - 1, 0),
                        k_mk)  # nearest marker frame
        diff: list[dict[str, Any]] = []
        for k, w in enumerate(wr):
            bad = loaded[k] & (apf[k_mk, k] != "") & (sides[k] != apf[k_mk, k])
            if bad.any():
                diff.append({"plate": w.name, "samples": int(bad.sum()), "intervals_s": frame_intervals(tp, bad)})
        report["feet"]["differs_from_assign_plates_to_feet"] = diff
        if diff:
            warnings.warn(f"{c3d.name}: on {', '.join(d['plate'] for d in diff)} a contact is split between the feet "
                          f"here ({'; '.join(str(d['intervals_s'][:2]) for d in diff)} s) while biodyn id "
                          "--model gives each whole contact to the foot nearest its COP: the two differ there",
                          BiodynWarning, stacklevel=2)
    # loud flags: two feet on one plate; a foot on the ground on no plate
    shared = contact.shared if contact.shared is not None else np.zeros(contact.time.size, bool)
    unmeasured = ~contact.measured
    fellow = [c for p in log for c in p["contacts"] if c["frames_both_feet"]]
    fallback = [dict(c, plate=p["plate"]) for p in log for c in p["contacts"] if c["by_nearest_foot"]]
    per_foot = {s: int(np.count_nonzero(contact.on_ground[s] & ~contact.on_plate[s])) for s in contact.on_ground}
    report["contact"] = {"thresholds": contact.thresholds,
                         "two_feet_on_one_plate": {"frames": int(shared.sum()),
                                                   "intervals_s": frame_intervals(contact.time, shared)},
                         "foot_on_ground_on_no_plate": {"frames": int(np.count_nonzero(unmeasured)),
                                                        "per_foot": per_foot,
                                                        "intervals_s": frame_intervals(contact.time, unmeasured)},
                         "contacts_assigned_by_nearest_foot": fallback}
    name = c3d.name
    if shared.any() or fellow:
        where = "; ".join(f"{c['frames_both_feet']} frames of the {c['foot']} foot's contact "
                          f"{c['t0_s']:.3f}-{c['t1_s']:.3f} s" for c in fellow)
        margin = contact.thresholds.get("plate_margin_m")
        warnings.warn(f"{name}: both feet on one plate: {int(shared.sum())} frames with both feet inside one plate's "
                      f"outline{f'; both over a plate (outline + {margin} m): ' + where if where else ''}: the plate "
                      "measures their sum and convert gives it to the foot that was on it before (see convert.json "
                      "feet.plates); the moments of both legs there are not measured", BiodynWarning, stacklevel=2)
    if unmeasured.any():
        warnings.warn(f"{name}: {int(unmeasured.sum())} of {contact.time.size} frames have a foot on the ground on no "
                      f"loaded plate or out of sight (per foot {per_foot}; "
                      f"{frame_intervals(contact.time, unmeasured)[:4]} "
                      "s): their reactions are not in the .mot; analyse only the measured frames", BiodynWarning,
                      stacklevel=2)
    if fallback:
        warnings.warn(f"{name}: {len(fallback)} plate contact(s) with no foot detected on the plate, given to the "
                      "nearest foot: check convert.json contacts_assigned_by_nearest_foot", BiodynWarning, stacklevel=2)
    odd = []
    for k, w in enumerate(wr):  # a plate that never unloads, or flickers about the threshold: an offset?
        runs = _intervals(loaded[k])
        short = sum((i1 - i0) / report["plates"]["rate_hz"] < 0.1 for i0, i1 in runs)
        if loaded[k].all():
            odd.append(f"{w.name} carries more than {LOAD_MIN_N:g} N in every sample (a foot on it the whole trial, "
                       "or an offset not zeroed)")
        elif short >= 3:
            odd.append(f"{w.name} has {short} loaded intervals shorter than 0.1 s (its reading at rest is near "
                       f"{LOAD_MIN_N:g} N: an offset not zeroed?)")
    report["plate_checks"] = odd
    if odd:
        warnings.warn(f"{name}: {'; '.join(odd)}: check the plate's zero before using these reactions",
                      BiodynWarning, stacklevel=2)
    # files
    feet_grf = feet_ground_reactions(wr, sides)
    cols, labels = [], []
    for s in ("r", "l"):
        F, P, _ = feet_grf[s]
        fid, pid, _ = FOOT_COLUMNS[s]
        cols += [F, P]
        labels += [f"{fid}{c}" for c in "xyz"] + [f"{pid}{c}" for c in "xyz"]
    for s in ("r", "l"):
        cols.append(feet_grf[s][2])
        labels += [f"{FOOT_COLUMNS[s][2]}{c}" for c in "xyz"]
    grf_path = write_mot(out / f"{stem}_grf.mot", TimeSeries(tp, np.hstack(cols), labels=tuple(labels)),
                         in_degrees=False, rotational=(), name=f"{stem}_grf.mot (biodyn convert)")
    if ik_markers:  # the model's markers first, in the model's order: OpenSim's IK then equals run_opensim_ik's
        mk_g = mk_g.select(list(ik_markers) + [lb for lb in mk_g.labels if lb not in ik_markers])
    trc_path = write_trc(out / f"{stem}.trc", mk_g, units="m")
    xml_path = write_external_loads(out / f"{stem}_grf.xml", ExternalLoadsSpec(
        name=f"{stem}_grf", datafile=grf_path.name,
        forces=tuple(ExternalForceSpec(name={"r": "right", "l": "left"}[s], applied_to_body=foot_bodies[s],
                                       force_identifier=FOOT_COLUMNS[s][0], point_identifier=FOOT_COLUMNS[s][1],
                                       torque_identifier=FOOT_COLUMNS[s][2], data_source_name=grf_path.name)
                     for s in ("r", "l"))))
    t0, t1 = float(mk_g.time[0]), float(mk_g.time[-1])
    setups = _write_setups(out, stem, model=model, markers_in_trc=mk_g.labels, t0=t0, t1=t1,
                           half=0.5 * float(np.median(np.diff(mk_g.time))))
    if model is None:
        report["setups"] = ("model_file is Unassigned: set it to your .osim (relative to this folder), or run "
                            "convert with --model; the IK task set lists every marker of the .trc, weight 1")
    else:
        report["setups"] = f"model {_rel(model, out)}; IK tasks: {len(setups['ik_tasks'])} model markers in the .trc"
    # sign and size: the vertical reaction at mid-stance per body weight
    mass = trial.subject.mass_kg
    stance = []
    for s in ("r", "l"):
        for i0, i1 in _intervals(feet_grf[s][0][:, 1] > LOAD_MIN_N):
            if (i1 - i0) / report["plates"]["rate_hz"] >= 0.2:
                mid = (i0 + i1) // 2
                fy = float(feet_grf[s][0][mid, 1])
                stance.append({"foot": s, "t_s": float(tp[mid]), "vertical_N": fy,
                               "per_body_weight": fy / (mass * 9.81) if np.isfinite(mass) else None})
    report["mid_stance_vertical"] = {"body_mass_kg": float(mass) if np.isfinite(mass) else None, "stances": stance}
    files = {"trc": trc_path, "grf_mot": grf_path, "external_loads": xml_path, "ik_setup": setups["ik_setup"],
             "id_setup": setups["id_setup"]}
    report["files"] = {k: p.name for k, p in files.items()}
    write_json(out / "convert.json", report)
    files["report"] = out / "convert.json"
    n_contacts = sum(len(p["contacts"]) for p in log)
    msg = (f"{name} -> {out}: {len(mk_g.labels)} markers, {len(wr)} plates, {n_contacts} foot contacts "
           f"(r {sum(c['foot'] == 'r' for p in log for c in p['contacts'])}, "
           f"l {sum(c['foot'] == 'l' for p in log for c in p['contacts'])}); feet from {how_feet}")
    if not quiet:
        print(msg)
    return ConvertResult(success=True, message=msg, files=files, report=report)
