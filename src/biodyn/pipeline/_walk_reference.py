"""The measured-gait reference of the Cuadrado et al. reproduction: subject01_walk1 on the 18-segment model.

Used by :mod:`biodyn.reproduce.cuadrado` and :mod:`biodyn.bench.track` (two leaves that never import each other).

Kinematics: OpenSim's own inverse kinematics (``InverseKinematicsTool`` with the trial's ``subject01_Setup_IK.xml``
marker weights, on the scaled Gait2354 model ``OutputReference/subject01_simbody.osim``) over the gait cycle, mapped
onto the 18-segment model segment by segment: every OpenSim body's rotation from its default pose,
``S_i(t) = R_i(t) R_i(0)ᵀ``, gives the 18-segment relative rotations ``S_parentᵀ S_child`` (pelvis ← pelvis,
thigh ← femur, shank ← tibia, hindfoot ← calcn (talus + subtalar), forefoot ← toes, torso ← torso); the neck, head
and arms, which Gait2354 does not have, keep their neutral pose relative to the torso. The lumbar point is placed so
that the model's mid-hip point coincides with the mid-point of OpenSim's hip joint centres.

Gait events come from the vertical ground reaction force of each foot (20 N threshold): the cycle runs from a right
heel strike to the next one; the simulated span continues to the following left toe-off (≈ 113 % here, 116 % in the
seed), as in Cuadrado et al. (2014), Sec. IV.
"""
from __future__ import annotations

import contextlib
import os
import sys
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from biodyn.engines import build_18seg
from biodyn.errors import DataNotFoundError
from biodyn.io.opensim_files import read_mot
from biodyn.simulation import fit_tracking_reference

__all__ = ["DATASET", "KNOT_SPACING_S", "GaitCycle", "build_reference", "detect_gait_cycle", "opensim_ik_on_18seg"]

#: the trial (:func:`biodyn.datasets.dataset_path` name)
DATASET = "opensim_subject01_walk1"
#: interior knot spacing of the reference B-spline [s]
KNOT_SPACING_S = 0.05

_OSIM_BODY = {"pelvis": "pelvis", "thigh_r": "femur_r", "shank_r": "tibia_r", "hindfoot_r": "calcn_r",
              "forefoot_r": "toes_r", "thigh_l": "femur_l", "shank_l": "tibia_l", "hindfoot_l": "calcn_l",
              "forefoot_l": "toes_l", "torso": "torso"}


@dataclass(frozen=True)
class GaitCycle:
    """Events of one gait cycle [s]: right heel strike, next right heel strike, and the following left toe-off."""

    start_s: float
    end_s: float
    left_toe_off_s: float

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s


def detect_gait_cycle(grf_path, /, *, threshold_n: float = 20.0) -> GaitCycle:
    """Right heel strike → right heel strike → left toe-off from an OpenSim ``*_grf.mot``.

    Right: ``ground_force_vy``, left: ``1_ground_force_vy``.
    """
    g = read_mot(grf_path)
    labels = list(g.labels)
    t = np.asarray(g.time)

    def crossings(col):
        on = (g.values[:, labels.index(col)] > threshold_n).astype(int)
        d = np.diff(on)
        return t[1:][d == 1], t[1:][d == -1]

    r_on, _ = crossings("ground_force_vy")
    _, l_off = crossings("1_ground_force_vy")
    if len(r_on) < 2:
        raise DataNotFoundError(f"{grf_path}: fewer than two right heel strikes (vertical force > {threshold_n} N)")
    start, end = float(r_on[0]), float(r_on[1])
    after = l_off[l_off > end]
    toe_off = float(after[0]) if after.size else float(end + 0.16 * (end - start))
    return GaitCycle(start, end, toe_off)


@contextlib.contextmanager
def _quiet_native_output():
    """Send what OpenSim's C++ code prints on stdout/stderr (model summaries, per-frame IK lines) to /dev/null."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 1)
        os.dup2(null, 2)
        yield
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, null):
            os.close(fd)


def _run_ik(data: Path, t0: float, t1: float, workdir: Path) -> Path:
    import opensim as osim

    setup = data / "gait2354" / "subject01_Setup_IK.xml"
    model_path = data / "gait2354" / "OutputReference" / "subject01_simbody.osim"
    trc = data / "experimental" / "subject01_walk1.trc"
    for p in (setup, model_path, trc):
        if not p.exists():
            raise DataNotFoundError(f"{p} is missing from the subject01_walk1 data set")
    out = workdir / "subject01_walk1_ik_cycle.mot"
    osim.Logger.setLevelString("error")
    with _quiet_native_output():
        tool = osim.InverseKinematicsTool(str(setup))
        model = osim.Model(str(model_path))
        model.initSystem()
    tool.setModel(model)
    tool.setMarkerDataFileName(str(trc))
    tool.setStartTime(t0)
    tool.setEndTime(t1)
    tool.setOutputMotionFileName(str(out))
    tool.setResultsDir(str(workdir))
    with _quiet_native_output():
        ok = tool.run()
    if not ok:
        raise DataNotFoundError(f"OpenSim InverseKinematicsTool failed on {trc}")
    return out


def opensim_ik_on_18seg(engine, data, /, *, t0: float, t1: float, workdir=None):
    """OpenSim IK of subject01_walk1 over [t0, t1] s mapped onto the 18-segment ``engine``.

    Returns
    -------
    time : (N,) ndarray [s]
    q : (N, nq) ndarray
        18-segment configurations (Pinocchio convention).
    ik_path : Path
        The OpenSim IK motion file written in ``workdir``.
    """
    import opensim as osim

    data = Path(data)
    own_tmp = workdir is None
    workdir = Path(tempfile.mkdtemp(prefix="biodyn_ik_")) if own_tmp else Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    ik_path = _run_ik(data, t0, t1, workdir)
    ik = read_mot(ik_path)
    with _quiet_native_output():
        model = osim.Model(str(data / "gait2354" / "OutputReference" / "subject01_simbody.osim"))
        state = model.initSystem()
    coords = {model.getCoordinateSet().get(i).getName(): model.getCoordinateSet().get(i)
              for i in range(model.getCoordinateSet().getSize())}
    bodies = {n: model.getBodySet().get(n) for n in set(_OSIM_BODY.values())}

    def placements():
        model.realizePosition(state)
        out = {}
        for n, b in bodies.items():
            X = b.getTransformInGround(state)
            R = np.array([[X.R().get(i, j) for j in range(3)] for i in range(3)])
            p = np.array([X.p().get(i) for i in range(3)])
            out[n] = (R, p)
        return out

    for c in coords.values():
        c.setValue(state, 0.0, False)
    default = placements()
    spec = engine.spec
    hip_mid = 0.5 * (np.asarray(spec.segment("thigh_r").joint_offset)
                     + np.asarray(spec.segment("thigh_l").joint_offset))
    labels = list(ik.labels)
    q_all = np.empty((len(ik.time), engine.nq))
    for k in range(len(ik.time)):
        for name, c in coords.items():
            if name in labels:
                c.setValue(state, float(ik.values[k, labels.index(name)]), False)
        P = placements()
        S = {seg: P[b][0] @ default[b][0].T for seg, b in _OSIM_BODY.items()}
        hip_osim = 0.5 * (P["femur_r"][1] + P["femur_l"][1])
        q = engine.configuration_from_rotations(hip_osim - S["pelvis"] @ hip_mid, S)
        q_all[k] = q
    if own_tmp:
        for f in workdir.iterdir():
            if f.suffix == ".mot":
                continue
            os.remove(f)
    return np.asarray(ik.time, dtype=float), q_all, ik_path


def _subject(folder: Path) -> tuple[float, float]:
    """(mass [kg], height [m]) from the trial's Scale set-up."""
    setup = folder / "gait2354" / "subject01_Setup_Scale.xml"
    if not setup.exists():
        raise DataNotFoundError(f"{setup} is missing (needed for the subject's mass and height)")
    root = ET.parse(setup).getroot()

    def value(tag: str) -> float:
        el = root.find(f".//{tag}")
        if el is None or el.text is None:
            raise DataNotFoundError(f"{setup} has no <{tag}> (needed for the subject's mass and height)")
        return float(el.text)

    mass = value("mass")
    height = value("height") / 1000.0
    return mass, height


def _id_helper_kinematics(folder: Path, *, mass: float, height: float):
    """IK (markers → 18-segment model, static-calibrated marker set) and bottom-up ID of ``biodyn id``."""
    from biodyn.pipeline._id_dynamics import run_inverse_dynamics
    from biodyn.pipeline._id_models import load_model

    exp = folder / "experimental"
    lm = load_model("18seg", height_m=height, mass_kg=mass, static=exp / "subject01_static.trc")
    run = run_inverse_dynamics(lm, grf=exp / "subject01_walk1_grf.mot",
                               external_loads=folder / "gait2354" / "subject01_walk1_grf.xml",
                               markers=exp / "subject01_walk1.trc", method="bottom-up")
    return lm.engine, run


def build_reference(folder: Path, /, *, workdir: Path, knot_spacing_s: float = KNOT_SPACING_S,
                    source: str = "biodyn-id"):
    """Engine, gait cycle, B-spline reference and provenance notes for the experiment.

    ``source``: ``"biodyn-id"`` — the 18-segment IK of ``biodyn id`` (markers, static-calibrated marker set,
    6 Hz Butterworth); ``"opensim-ik"`` — OpenSim's IK on Gait2354 mapped onto the 18-segment model
    (:func:`opensim_ik_on_18seg`).
    """
    mass, height = _subject(folder)
    cycle = detect_gait_cycle(folder / "experimental" / "subject01_walk1_grf.mot")
    notes: dict[str, object]
    if source == "biodyn-id":
        engine, idrun = _id_helper_kinematics(folder, mass=mass, height=height)
        t, q = idrun.time, idrun.q
        notes = {"source": "biodyn id (3D-ID helper): IK of the 41 markers on the 18-segment model with the marker "
                           "set calibrated on subject01_static.trc, coordinates smoothed by "
                           f"{idrun.filters.get('coordinates', idrun.filters)}. As in the seed, the simulation has "
                           "no ground contact: the 6 pelvis actuators carry the reaction, so the reference actuation "
                           "is the model's own ID without external loads.",
                 "ik_marker_rms_m": float(idrun.ik.rms_m) if idrun.ik is not None else None}
    elif source == "opensim-ik":
        engine = build_18seg(height_m=height, mass_kg=mass)
        t_ik0 = max(0.0, cycle.start_s - 0.15)
        t_ik1 = min(2.45, cycle.left_toe_off_s + 0.15)
        t, q, ik_path = opensim_ik_on_18seg(engine, folder, t0=t_ik0, t1=t_ik1, workdir=workdir)
        notes = {"source": "OpenSim 4 InverseKinematicsTool (subject01_Setup_IK.xml weights, scaled Gait2354 model) "
                           "mapped onto the 18-segment model segment by segment; neck, head and arms (absent in "
                           "Gait2354) in their neutral pose relative to the torso.", "ik_file": ik_path.name}
    else:
        raise DataNotFoundError(f"unknown reference source {source!r}: 'biodyn-id' or 'opensim-ik'")
    reference = fit_tracking_reference(engine, t, q, knot_spacing_s=knot_spacing_s)
    notes.update({
        "ik_time_range_s": [float(t[0]), float(t[-1])], "ik_frames": int(len(t)),
        "bspline": f"least-squares quintic B-spline, interior knots every {knot_spacing_s} s, in the tangent chart "
                   f"at mid-trial; v and a by analytic differentiation; ID torques recomputed with the model at "
                   f"every integration instant",
        "subject": {"mass_kg": mass, "height_m": height}})
    return engine, cycle, reference, notes
