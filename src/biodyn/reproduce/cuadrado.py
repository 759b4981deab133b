"""Reproduction of Cuadrado et al. (2014): forward-dynamics tracking of one measured gait cycle with three drives.

Trial ``opensim_subject01_walk1`` (72.6 kg, 1.803 m, treadmill walking) on the seed's 18-segment 57-DOF model
(:func:`biodyn.models.segments18.build_18seg`); reference kinematics from OpenSim's IK mapped onto the model
(:mod:`biodyn.reproduce._cuadrado_reference`), a quintic least-squares B-spline of it, and the model's own inverse
dynamics at every integration instant. One gait cycle (right heel strike to right heel strike) plus the span to the
next left toe-off (≈ 113 %) is simulated with the implicit trapezoidal rule:

* open-loop ID actuation, dt = 10 ms and 1 ms (seed: unstable at 10 ms, drifts at 90 % with 1 ms);
* PD + ID actuation with Table I gains (K_p = 350, K_d = 1) on the seed's coordinates, 10 ms and 1 ms;
* computed-torque control, c_d = 2√c_p, c_p ∈ {1e-1 … 1e5}, 10 ms and 1 ms.

Two references are run (field ``reference`` of every run):

``"bspline"``
    The B-spline motion and its ID at the step instants — what the seed did. The integrator's O(h²) error is part
    of the result: it is what makes the open loop drift and what the controllers must reject.
``"trapezoidal"``
    The same accelerations integrated kinematically by the trapezoidal rule on the step grid
    (:func:`biodyn.simulation.make_trapezoidal_consistent`): an exact discrete solution of the simulation with
    the ID actuation, so the errors measure only what instability and round-off leave to the drive.

Errors (:func:`biodyn.simulation.tracking.compute_tracking_errors`) are taken against the reference at the same
instants: lumbar-point position, geodesic orientation angle of every segment, lumbar (pelvis) reaction force and
lower-limb joint torques (FDA actuation − IDA actuation, as in the seed's Figs. 5–8).
"""
from __future__ import annotations

import time as _time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from biodyn.datasets import dataset_path
from biodyn.errors import DataNotFoundError
from biodyn.results import write_json

__all__ = ["DATASET", "CTC_GAINS", "FLOORS", "KNOT_SPACING_S", "build_reference", "run_experiment", "check_floors",
           "neck_stability", "run"]

DATASET = "opensim_subject01_walk1"
CTC_GAINS = (1e-1, 1.0, 1e1, 1e2, 1e3, 1e4, 1e5)
STEPS = (0.01, 0.001)
KNOT_SPACING_S = 0.05
FLOORS = {
    "pd_1ms": {"max_position_error_m": 1e-7, "max_orientation_error_rad": 1e-5,
               "max_reaction_force_error_N": 1e-2, "max_torque_error_Nm": 1e-4},
    "ctc_1ms_cp1e3": {"max_position_error_m": 1e-6, "max_orientation_error_rad": 1e-4,
                      "max_reaction_force_error_N": 1.0, "max_torque_error_Nm": 0.1},
}
_METRICS = ("max_position_error_m", "max_orientation_error_rad", "max_reaction_force_error_N", "max_torque_error_Nm")


def _subject(folder: Path) -> tuple[float, float]:
    """(mass [kg], height [m]) from the trial's Scale set-up."""
    setup = folder / "gait2354" / "subject01_Setup_Scale.xml"
    if not setup.exists():
        raise DataNotFoundError(f"{setup} is missing (needed for the subject's mass and height)")
    root = ET.parse(setup).getroot()
    mass = float(root.find(".//mass").text)
    height = float(root.find(".//height").text) / 1000.0
    return mass, height


def _id_helper_kinematics(folder: Path, *, mass: float, height: float):
    """IK (markers → 18-segment model, static-calibrated marker set) and bottom-up ID of ``biodyn id``."""
    from biodyn.dynamics.id_pipeline import load_model, run_inverse_dynamics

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
    (:func:`biodyn.reproduce._cuadrado_reference.opensim_ik_on_18seg`).
    """
    from biodyn.models.segments18 import build_18seg
    from biodyn.reproduce._cuadrado_reference import detect_gait_cycle, opensim_ik_on_18seg
    from biodyn.simulation import fit_tracking_reference

    mass, height = _subject(folder)
    cycle = detect_gait_cycle(folder / "experimental" / "subject01_walk1_grf.mot")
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


def _run_record(run, *, drive, dt, gain, reference_kind, wall, method="trapezoidal"):
    e = run.errors
    rec = {"drive": drive, "dt_s": dt, "gain": gain, "reference": reference_kind, "method": method,
           "completed": bool(run.simulation.completed),
           "diverged_at_fraction_of_cycle": run.diverged_at_fraction_of_cycle,
           "diverged_where": run.simulation.diverged_coordinate,
           "simulated_until_fraction_of_cycle": float(run.fraction_of_cycle[-1]),
           "wall_time_s": float(wall), "integration_wall_time_s": float(run.simulation.wall_time_s),
           "newton": {k: v for k, v in run.diagnostics.items()}}
    for k in _METRICS:
        rec[k] = float(getattr(e, k))
    return rec


def run_experiment(engine, cycle, reference, /, *, quiet: bool = True, references=("bspline", "trapezoidal")):
    """All runs of the experiment: ``(records, runs)`` with ``runs[(reference, drive, dt, gain)] = TrackingRun``."""
    from biodyn.progress import progress_bar
    from biodyn.simulation import ComputedTorqueDrive, OpenLoopDrive, PDDrive, table_i_gains
    from biodyn.simulation.tracking import run_tracking

    kp, kd = table_i_gains(engine)
    plan = []
    for ref_kind in references:
        for dt in STEPS:
            plan.append((ref_kind, "open-loop", dt, None, OpenLoopDrive(), "trapezoidal"))
            plan.append((ref_kind, "pd", dt, 350.0, PDDrive(kp, kd), "trapezoidal"))
            plan += [(ref_kind, "ctc", dt, cp, ComputedTorqueDrive(cp), "trapezoidal") for cp in CTC_GAINS]
    # the explicit integrators, for comparison (B-spline reference; the trapezoid-consistent one is rule-specific)
    plan += [("bspline", "ctc", dt, 1e3, ComputedTorqueDrive(1e3), m) for m in ("semi-implicit-euler", "rk4")
             for dt in STEPS]
    t_end = cycle.start_s + max(cycle.left_toe_off_s - cycle.start_s, 1.0 * cycle.duration_s)
    records, runs = [], {}
    for ref_kind, name, dt, gain, drive, method in progress_bar(plan, description="tracking runs", quiet=quiet):
        t0 = _time.perf_counter()
        r = run_tracking(engine, reference, drive, dt=dt, method=method, t_start=cycle.start_s, t_end=t_end,
                         cycle=(cycle.start_s, cycle.end_s), consistency=ref_kind)
        wall = _time.perf_counter() - t0
        records.append(_run_record(r, drive=name, dt=dt, gain=gain, reference_kind=ref_kind, wall=wall,
                                   method=method))
        if method == "trapezoidal":
            runs[(ref_kind, name, dt, gain)] = r
    return records, runs


def _find(records, **kw):
    return [r for r in records if all(r[k] == v for k, v in kw.items())]


def check_floors(records, /) -> dict:
    """The issue's floors, per reference kind: met (True/False) with the measured values."""
    out = {}
    records = [r for r in records if r["method"] == "trapezoidal"]
    for ref_kind in sorted({r["reference"] for r in records}):
        pd1 = _find(records, reference=ref_kind, drive="pd", dt_s=0.001)[0]
        ctc1 = _find(records, reference=ref_kind, drive="ctc", dt_s=0.001, gain=1e3)[0]
        ctc10 = _find(records, reference=ref_kind, drive="ctc", dt_s=0.01)
        sweep = sorted(_find(records, reference=ref_kind, drive="ctc", dt_s=0.001), key=lambda r: r["gain"])
        sweep = [r for r in sweep if r["gain"] <= 1e3]
        pos = [r["max_position_error_m"] for r in sweep]
        out[ref_kind] = {
            "pd_1ms": {"completed": pd1["completed"],
                       **{k: {"measured": pd1[k], "floor": f, "met": bool(pd1[k] <= f)}
                          for k, f in FLOORS["pd_1ms"].items()}},
            "ctc_10ms_completes": {"met": all(r["completed"] for r in ctc10),
                                   "completed_gains": [r["gain"] for r in ctc10 if r["completed"]]},
            "ctc_1ms_cp1e3": {"completed": ctc1["completed"],
                              **{k: {"measured": ctc1[k], "floor": f, "met": bool(ctc1[k] <= f)}
                                 for k, f in FLOORS["ctc_1ms_cp1e3"].items()}},
            "ctc_position_error_falls_1e-1_to_1e3": {"met": bool(np.all(np.diff(pos) < 0)), "values": pos,
                                                     "gains": [r["gain"] for r in sweep]},
        }
    return out


def neck_stability(engine, /) -> dict:
    """Table I's neck gain against the gravitational negative stiffness of the neck's absolute angle.

    Rotating the neck with the head's absolute orientation fixed lifts the head sideways: the moment of gravity is
    ``(m_neck c_neck + m_head L_neck) g`` per radian near upright. When it exceeds ``0.009 K_p m_neck`` the PD alone
    cannot hold the neck and its small errors grow (slowly: the ID actuation carries the load).
    """
    spec = engine.spec
    neck, head = spec.segment("neck"), spec.segment("head")
    g = float(np.linalg.norm(spec.gravity))
    length = float(np.linalg.norm(head.joint_offset))
    negative = (neck.mass * float(np.linalg.norm(neck.com)) + head.mass * length) * g
    return {"kp_neck_Nm_per_rad": 0.009 * 350.0 * neck.mass, "gravity_negative_stiffness_Nm_per_rad": negative,
            "neck_mass_kg": neck.mass, "head_mass_kg": head.mass, "neck_length_m": length,
            "stable": bool(0.009 * 350.0 * neck.mass > negative)}


def run(*, out, data=None, seeds=1, quiet=False):
    """``biodyn reproduce cuadrado``: write ``OUT/results.json`` and ``OUT/report.html``; return the results.

    ``seeds`` is accepted for the common CLI and unused (the experiment is deterministic).
    """
    from biodyn.reproduce._cuadrado_report import write_cuadrado_report

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    folder = Path(data) if data is not None else dataset_path(DATASET)
    t0 = _time.perf_counter()
    engine, cycle, reference, notes = build_reference(folder, workdir=out / "work")
    records, runs = run_experiment(engine, cycle, reference, quiet=quiet)
    floors = check_floors(records)
    results = {
        "reproduction": "cuadrado",
        "paper": "Cuadrado, Lugris, Pamies-Vila, Font-Llagunes: Forward dynamics for gait analysis as an intermediate "
                 "step to motion prediction (seed 001)",
        "model": {"name": "segments18", "nq": engine.nq, "nv": engine.nv, "actuators": engine.nv,
                  "mass_kg": float(engine.total_mass)},
        "reference_source": notes,
        "gait_cycle": {"start_s": cycle.start_s, "end_s": cycle.end_s, "left_toe_off_s": cycle.left_toe_off_s,
                       "simulated_end_fraction": float((cycle.left_toe_off_s - cycle.start_s) / cycle.duration_s)},
        "integrator": "implicit trapezoidal rule on the configuration manifold, Newton (see biodyn.simulation)",
        "pd_gains": "Cuadrado et al. Table I: K_p = 350, K_d = 1; lumbar force antero-posterior K_p/K_d, "
                    "medio-lateral 6K_p/K_d, vertical 8K_p/8K_d; segment torques 0.009 K_p/0.003 K_d; times the "
                    "segment mass (lumbar forces: whole-body mass); applied to absolute segment orientations",
        "divergence_threshold": {"translation_m": 0.1, "rotation_rad": 0.5},
        "pd_neck_stability": neck_stability(engine),
        "runs": records,
        "floors": floors,
        "total_wall_time_s": float(_time.perf_counter() - t0),
    }
    write_json(out / "results.json", results)
    write_cuadrado_report(out / "report.html", results, runs, cycle, engine)
    if not quiet:
        _print_table(records)
    return results


def _print_table(records):
    print(f"{'reference':<12}{'method':<20}{'drive':<10}{'dt':>7}{'gain':>9}  {'done':<5}{'div@':>6}  "
          f"{'pos [m]':>9}{'ori [rad]':>10}{'F [N]':>9}{'T [Nm]':>9}{'wall [s]':>9}")
    for r in records:
        div = "" if r["diverged_at_fraction_of_cycle"] is None else f"{100 * r['diverged_at_fraction_of_cycle']:.0f}%"
        gain = "" if r["gain"] is None else f"{r['gain']:g}"
        print(f"{r['reference']:<12}{r['method']:<20}{r['drive']:<10}{r['dt_s']:>7g}{gain:>9}  "
              f"{str(r['completed']):<5}{div:>6}  "
              f"{r['max_position_error_m']:9.2e}{r['max_orientation_error_rad']:10.2e}"
              f"{r['max_reaction_force_error_N']:9.2e}{r['max_torque_error_Nm']:9.2e}{r['wall_time_s']:9.3f}")
