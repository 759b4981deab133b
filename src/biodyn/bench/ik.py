"""``biodyn bench ik``: global inverse kinematics of a measured trial on the 57-DOF model, against OpenSim's IK tool.

The trial is OpenSim's ``subject01_walk1`` (``BIODYN_DATA``; 41 markers, 60 Hz, 151 frames, treadmill) on the
18-segment model scaled from the subject's Scale set-up and calibrated on ``subject01_static.trc``
(:func:`~biodyn.pipeline.load_model`), markers turned into the model's axes. Both sides solve the same
problem on the same frames, in this process:

* **biodyn** — :func:`biodyn.kinematics.ik.solve_ik` with equal marker weights and a joint prior of
  ``λ = 1e-8`` m²/rad² (the whole library call: initial Kabsch fit, every frame, marker errors, covariances).
  ``kernel`` in the JSON says whether the native path ran. The prior only fixes what the markers leave free (the
  split of the head's rotation between the two neck joints, which carry no marker of their own); at this weight it
  is the same problem on both sides. ``ms_per_frame_default_prior`` times ``biodyn id``'s own ``λ = 1e-4`` too.
* **OpenSim** — ``InverseKinematicsTool.run()`` (OpenSim 4.6) on the same model exported to OpenSim
  (:func:`biodyn.engines.build_opensim_model`: FreeJoint + BallJoints) with the same markers on the same
  bodies, the same markers as a ``.trc`` in metres, an ``IKMarkerTask`` of weight 1 per marker and an
  ``IKCoordinateTask`` of weight 1e-8 towards 0 per ball-joint coordinate (the prior's counterpart on OpenSim's
  Euler angles, equal to it to second order), the tool's default accuracy 1e-5. The ``.trc`` and the set-up are
  written before the clock starts; the tool reads the ``.trc`` inside ``run()``.

Reported: ``ms_per_frame`` (biodyn, wall, best of the repeats), ``iterations_per_frame``, ``opensim_ms_per_frame``
and ``speedup_vs_opensim_ik`` = OpenSim / biodyn (floor ≥ 10); the marker RMS of each solution (each side's own
model markers against the measured ones) and the median and largest difference of the two solutions' model marker
positions (the largest is on the head, where the neck split is nearly free).
"""
from __future__ import annotations

import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from biodyn.datasets import data_dir as _data_dir
from biodyn.engines import build_opensim_model
from biodyn.engines._native import kernel_status
from biodyn.engines._opensim import _import_opensim
from biodyn.io import write_trc
from biodyn.io.opensim_setup import read_scale_subject as read_subject
from biodyn.kinematics.ik import _MarkerKinematics, marker_table, solve_ik
from biodyn.kinematics.lab_frame import detect_lab_up, lab_to_model_rotation, rotate_markers
from biodyn.kinematics.lab_frame import read_markers as _read_markers
from biodyn.kinematics.opensim_ik import marker_task_set
from biodyn.pipeline._id_models import load_model
from biodyn.results import write_json

__all__ = ["run", "measure_ik_benchmark", "FLOORS", "PRIOR_WEIGHT"]

FLOORS = {"speedup_vs_opensim_ik": 10.0}
PRIOR_WEIGHT = 1e-8
DEFAULT_PRIOR_WEIGHT = 1e-4  # biodyn id's


def _trial(data_dir):
    """(engine, marker subset, markers in model axes) of subject01_walk1 on the calibrated 18-segment model."""
    folder = Path(data_dir) / "opensim_subject01_walk1"
    exp = folder / "experimental"
    h, m = read_subject(folder / "gait2354" / "subject01_Setup_Scale.xml")
    lm = load_model("18seg", height_m=h, mass_kg=m, static=exp / "subject01_static.trc")
    mk = _read_markers(exp / "subject01_walk1.trc")
    up = detect_lab_up(markers=mk)
    mk = rotate_markers(mk, lab_to_model_rotation(up, model_up=-np.asarray(lm.engine.model.gravity.linear)))
    sub = lm.markerset.subset([n for n in lm.markerset.names if n in mk.labels])
    return lm.engine, sub, mk


def _opensim_setup(engine, marker_set, markers, folder: Path):
    """The OpenSim model with the markers, the ``.trc`` and the IK tool ready to ``run()``; (tool, model)."""
    osim = _import_opensim()
    model = engine.model
    spec = engine.spec
    om = build_opensim_model(spec)
    body_of_joint = {s.joint: s.name for s in spec.segments}
    names = tuple(n for n in markers.labels if n in marker_table(marker_set))
    mk = _MarkerKinematics(model, marker_table(marker_set), names)
    bodies = om.getBodySet()
    for nm, j, loc in zip(names, mk.joint, mk.local):
        body = bodies.get(body_of_joint[model.names[int(j)]])
        om.addMarker(osim.Marker(nm, body, osim.Vec3(*loc)))
    om.finalizeConnections()
    trc = folder / "trial.trc"
    write_trc(trc, markers.select(list(names)), units="m")
    tasks = marker_task_set(names)
    root = spec.segments[0].joint
    for c in range(om.getCoordinateSet().getSize()):
        name = om.getCoordinateSet().get(c).getName()
        if name.startswith(root + "_"):
            continue
        t = osim.IKCoordinateTask()
        t.setName(name)
        t.setApply(True)
        t.setWeight(PRIOR_WEIGHT)
        t.setValueType(osim.IKCoordinateTask.ManualValue)
        t.setValue(0.0)
        tasks.cloneAndAppend(t)
    om.initSystem()
    tool = osim.InverseKinematicsTool()
    tool.setModel(om)
    tool.setMarkerDataFileName(str(trc))
    tool.set_IKTaskSet(tasks)
    tool.setStartTime(float(markers.time[0]))
    tool.setEndTime(float(markers.time[-1]))
    tool.set_report_errors(False)
    tool.set_report_marker_locations(False)
    tool.setResultsDir(str(folder))
    tool.setOutputMotionFileName(str(folder / "opensim_ik.mot"))
    return tool, om, names


def _opensim_marker_rms(om, motion_file, markers, names) -> tuple[float, np.ndarray]:
    """Marker RMS [m] of OpenSim's IK solution and its model marker positions (N, M, 3)."""
    osim = _import_opensim()
    table = osim.TimeSeriesTable(str(motion_file))
    labels = list(table.getColumnLabels())
    vals = table.getMatrix().to_numpy()
    state = om.initSystem()
    coords = om.getCoordinateSet()
    rot = [coords.get(c).getMotionType() == 1 for c in range(coords.getSize())]
    P = np.empty((vals.shape[0], len(names), 3))
    for k in range(vals.shape[0]):
        for c in range(coords.getSize()):
            co = coords.get(c)
            x = vals[k, labels.index(co.getName())]
            co.setValue(state, np.deg2rad(x) if rot[c] else x, False)
        om.realizePosition(state)
        ms = om.getMarkerSet()
        for i, nm in enumerate(names):
            P[k, i] = ms.get(nm).getLocationInGround(state).to_numpy()
    Y = markers.select(list(names)).values
    n = min(P.shape[0], Y.shape[0])
    err = np.linalg.norm(P[:n] - Y[:n], axis=2)
    return float(np.sqrt(np.nanmean(err**2))), P[:n]


def measure_ik_benchmark(*, data_dir=None, repeats: int = 3, opensim: bool = True) -> dict:
    """The figures of the module docstring as a dict."""
    engine, sub, mk = _trial(data_dir if data_dir is not None else _data_dir())
    n = mk.n_samples
    best, best_default, res = np.inf, np.inf, None
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        res = solve_ik(engine, mk, sub, prior_weight=PRIOR_WEIGHT)
        t1 = time.perf_counter()
        res_default = solve_ik(engine, mk, sub, prior_weight=DEFAULT_PRIOR_WEIGHT)
        best = min(best, t1 - t0)
        best_default = min(best_default, time.perf_counter() - t1)
    assert res is not None  # at least one repeat ran
    ok, why = kernel_status()
    out = {"trial": "opensim_subject01_walk1", "n_frames": int(n), "n_markers": len(res.marker_names),
           "nv": int(engine.model.nv), "kernel": why if ok else f"python ({why})",
           "ms_per_frame": 1000.0 * best / n, "iterations_per_frame": float(res.iterations.mean()),
           "iterations_max": int(res.iterations.max()), "marker_rms_m": float(res.rms_m),
           "ms_per_frame_default_prior": 1000.0 * best_default / n,
           "iterations_per_frame_default_prior": float(res_default.iterations.mean()),
           "floors": FLOORS, "load_average_1min": os.getloadavg()[0],
           "machine": {"python": platform.python_version(), "processor": platform.machine(),
                       "cpus": os.cpu_count()}}
    if opensim:
        _import_opensim().Logger.setLevelString("warn")
        with tempfile.TemporaryDirectory() as tmp:
            tool, om, names = _opensim_setup(engine, sub, mk, Path(tmp))
            ob = np.inf
            for _ in range(max(1, repeats)):
                t0 = time.perf_counter()
                tool.run()
                ob = min(ob, time.perf_counter() - t0)
            rms_os, P = _opensim_marker_rms(om, Path(tmp) / "opensim_ik.mot", mk, names)

        kin = _MarkerKinematics(engine.model, marker_table(sub), res.marker_names)
        Pb = np.array([kin.positions(q, False)[0] for q in res.q])
        order = [res.marker_names.index(nm) for nm in names]
        D = np.linalg.norm(Pb[:P.shape[0], order] - P, axis=2)
        out.update(opensim_ms_per_frame=1000.0 * ob / n, speedup_vs_opensim_ik=float(ob / best),
                   opensim_marker_rms_m=rms_os, median_model_marker_difference_m=float(np.nanmedian(D)),
                   max_model_marker_difference_m=float(np.nanmax(D)))
        out["pass"] = {"speedup_vs_opensim_ik": bool(out["speedup_vs_opensim_ik"] >= FLOORS["speedup_vs_opensim_ik"])}
    return out


def run(*, json_path, quiet: bool = False) -> dict:
    """Entry point of ``biodyn bench ik --json FILE``."""
    res = measure_ik_benchmark()
    Path(json_path).parent.mkdir(parents=True, exist_ok=True)
    write_json(json_path, res)
    if not quiet:
        line = (f"bench ik ({res['n_frames']} frames, {res['n_markers']} markers, {res['nv']} DOF): "
                f"{res['ms_per_frame']:.3f} ms/frame, {res['iterations_per_frame']:.1f} iterations/frame, "
                f"marker RMS {1000 * res['marker_rms_m']:.2f} mm")
        if "speedup_vs_opensim_ik" in res:
            line += (f"; OpenSim IK tool {res['opensim_ms_per_frame']:.2f} ms/frame (marker RMS "
                     f"{1000 * res['opensim_marker_rms_m']:.2f} mm): speedup_vs_opensim_ik "
                     f"{res['speedup_vs_opensim_ik']:.1f} (floor {FLOORS['speedup_vs_opensim_ik']:g})")
        print(line)
    return res
