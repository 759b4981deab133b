"""Reproduction of Cuadrado et al. (2014): forward-dynamics tracking of one measured gait cycle with three drives.

Trial ``opensim_subject01_walk1`` (72.6 kg, 1.803 m, treadmill walking) on the seed's 18-segment 57-DOF model
(:func:`biodyn.models.segments18.build_18seg`); reference kinematics from OpenSim's IK mapped onto the model
(:mod:`biodyn.pipeline._walk_reference`), a quintic least-squares B-spline of it, and the model's own inverse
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

Every drive is also run with classical RK4 (field ``method``) on the B-spline reference at both steps, and the PD
drive with the trapezoidal rule at 0.5 and 0.25 ms (observed order of its error). With the B-spline reference the
trapezoidal rule's own global error, ``h²/6 (a(t) − a(t₀)) − h²/12 ȧ(t₀)(t − t₀)`` for a prescribed acceleration
``a``, is at 1 ms above the seed's PD floors for this trial (:func:`trapezoidal_error_scale`); Table I's weak,
lightly damped PD neither removes it nor — for the neck and the lumbar/yaw modes — keeps it from growing. The
floors are therefore reported per integrator (``floors[reference]`` for the trapezoidal rule,
``floors["<reference>, rk4"]`` for RK4), with the analysis in ``pd_floor_analysis``.

The seed tuned Table I by trial and error for its own model. Beside Table I verbatim, the PD drive is also run with
Table I's *form* tuned for this model and trial (:func:`tune_pd_table`, gain table ``"table_i_tuned"``, at 1 ms and
0.5 ms; ``floors["bspline"]["pd_1ms_tuned_table"]`` and ``pd_floor_analysis["pd_tuned_table_trapezoidal_1ms"]``).
The best tables found trade the rule's error between motion and actuation and stay about 2× above the seed's PD
results at 1 ms; at 0.5 ms they meet them.
"""
from __future__ import annotations

import time as _time
from pathlib import Path

import numpy as np

from biodyn.datasets import dataset_path
from biodyn.pipeline._walk_reference import DATASET, KNOT_SPACING_S, build_reference
from biodyn.progress import progress_bar, progress_counter
from biodyn.results import write_json
from biodyn.simulation import (
    ComputedTorqueDrive,
    OpenLoopDrive,
    PDDrive,
    TableIGains,
    table_i_gains,
    tune_table_i_gains,
)
from biodyn.simulation.tracking import run_tracking
from biodyn.simulation.tuning import SEED_PD_TARGETS

__all__ = ["DATASET", "CTC_GAINS", "FLOORS", "KNOT_SPACING_S", "PD_CONVERGENCE_STEPS", "DAMPED_TABLE_DESCRIPTION",
           "TUNING_GROUPS", "TUNING_START_LOG10", "TUNING_RUNS", "build_reference", "tune_pd_table",
           "run_experiment", "check_floors", "neck_stability", "trapezoidal_error_scale", "pd_floor_analysis", "run"]

CTC_GAINS = (1e-1, 1.0, 1e1, 1e2, 1e3, 1e4, 1e5)
STEPS = (0.01, 0.001)
PD_CONVERGENCE_STEPS = (0.0005, 0.00025)
FLOORS = {
    "pd_1ms": dict(SEED_PD_TARGETS),
    "ctc_1ms_cp1e3": {"max_position_error_m": 1e-6, "max_orientation_error_rad": 1e-4,
                      "max_reaction_force_error_N": 1.0, "max_torque_error_Nm": 0.1},
}
# Table I's form, two ratios changed (a comparison run, not the seed's table): K_d = 2√K_p — critical damping of the
# antero-posterior lumbar actuator (k_d/k_p = 2/√K_p, the seed's eq. 10 relation), the others scaled alike — and the
# neck's K_p ratio 3 × 0.009, above the head's gravity load on the neck (:func:`neck_stability`)
DAMPED_TABLE_DESCRIPTION = ("Table I form, K_p = 350, K_d = 2√K_p ≈ 37.4 (all K_d ratios as in Table I), neck torque "
                            "ratios 0.027 K_p / 0.003 K_d; other ratios as in Table I")
_METRICS = ("max_position_error_m", "max_orientation_error_rad", "max_reaction_force_error_N", "max_torque_error_Nm")


# Gain tuning in Table I's form (:func:`biodyn.simulation.tune_table_i_gains`): torque-ratio groups, and the start
# of the search — the best table of offline searches (Nelder–Mead from Table I and from a damped variant; 4-, 8- and
# 14-parameter groupings, 1 150 runs, plateauing at a worst error/floor ratio of 2.1–2.3; then 400 runs of
# ``tune_pd_table(max_runs=400)`` on the reference of the landmark-weighted calibration: 2.41 → 2.28).
# The reproduction re-runs the search from it for TUNING_RUNS runs on the run's own reference.
TUNING_GROUPS = {"trunk": ("pelvis", "torso", "neck", "head"),
                 "arms": tuple(f"{s}_{x}" for x in "rl" for s in ("arm", "forearm", "hand")),
                 **{s: (f"{s}_r", f"{s}_l") for s in ("thigh", "shank", "hindfoot", "forefoot")}}
TUNING_START_LOG10 = {"lumbar_kp_multiplier": 0.5776, "lumbar_kd_multiplier": 1.9149,
                      "trunk": (-2.4695, 0.5456), "arms": (-2.3744, 0.0579), "thigh": (-3.7271, -0.4677),
                      "shank": (-3.3334, -0.5339), "hindfoot": (-3.4102, -0.5734), "forefoot": (-3.5157, -0.4753)}
TUNING_RUNS = 40


def _tuning_start():
    base, x = TableIGains(), TUNING_START_LOG10
    fp, fd = 10.0 ** x["lumbar_kp_multiplier"], 10.0 ** x["lumbar_kd_multiplier"]
    return TableIGains(force_ratios_kp={k: v * fp for k, v in base.force_ratios_kp.items()},
                       force_ratios_kd={k: v * fd for k, v in base.force_ratios_kd.items()},
                       segment_ratios={s: (10.0 ** x[g][0], 10.0 ** x[g][1])
                                       for g, segs in TUNING_GROUPS.items() for s in segs})


def tune_pd_table(engine, cycle, reference, /, *, max_runs: int = TUNING_RUNS):
    """Table I's form tuned for this model and trial (trapezoidal rule, 1 ms, the seed's PD results as targets).

    The seed tuned Table I by trial and error for its model; its values, verbatim, leave the neck of this model
    below its gravity load (:func:`neck_stability`) and every PD mode almost undamped. This is the same tuning done
    systematically (:func:`biodyn.simulation.tune_table_i_gains`, groups :data:`TUNING_GROUPS`), from the best
    table of an offline search (:data:`TUNING_START_LOG10`). It is tuned on the run it is evaluated on.
    """
    return tune_table_i_gains(engine, reference, dt=0.001, t_start=cycle.start_s, t_end=_simulated_end(cycle),
                              cycle=(cycle.start_s, cycle.end_s), targets=FLOORS["pd_1ms"], groups=TUNING_GROUPS,
                              start=_tuning_start(), max_runs=max_runs, step_decades=0.1)


def _damped_table():
    return TableIGains(kd_base=2.0 * float(np.sqrt(350.0)), segment_ratios={"neck": (0.027, 0.003)})


def _run_record(run, *, drive, dt, gain, reference_kind, wall, method="trapezoidal", gain_table=None):
    e = run.errors
    rec = {"drive": drive, "dt_s": dt, "gain": gain, "gain_table": gain_table, "reference": reference_kind,
           "method": method, "completed": bool(run.simulation.completed),
           "diverged_at_fraction_of_cycle": run.diverged_at_fraction_of_cycle,
           "diverged_where": run.simulation.diverged_coordinate,
           "simulated_until_fraction_of_cycle": float(run.fraction_of_cycle[-1]),
           "wall_time_s": float(wall), "integration_wall_time_s": float(run.simulation.wall_time_s),
           "newton": {k: v for k, v in run.diagnostics.items()}}
    for k in _METRICS:
        rec[k] = float(getattr(e, k))
    return rec


def run_experiment(engine, cycle, reference, /, *, quiet: bool = True, references=("bspline", "trapezoidal"),
                   tuned_table=None):
    """All runs of the experiment: ``(records, runs)``.

    ``runs[(reference, drive, dt, gain, method)] = TrackingRun`` for every run with the seed's gains; the PD run
    with the damped variant of Table I (:data:`DAMPED_TABLE_DESCRIPTION`, ``gain_table = "table_i_damped"``) and the
    one with ``tuned_table`` (a ``TableIGains``, ``gain_table = "table_i_tuned"``; :func:`tune_pd_table`) are in
    ``records`` only.
    """
    kp, kd = table_i_gains(engine)
    pd = PDDrive(kp, kd)
    plan: list[tuple] = []  # (reference, drive name, dt, gain, drive, method, gain table)
    for ref_kind in references:
        for dt in STEPS:
            plan.append((ref_kind, "open-loop", dt, None, OpenLoopDrive(), "trapezoidal", None))
            plan.append((ref_kind, "pd", dt, 350.0, pd, "trapezoidal", "table_i"))
            plan += [(ref_kind, "ctc", dt, cp, ComputedTorqueDrive(cp), "trapezoidal", None) for cp in CTC_GAINS]
    # step convergence of the PD run (trapezoidal rule, B-spline reference): the observed order of its error
    plan += [("bspline", "pd", dt, 350.0, pd, "trapezoidal", "table_i") for dt in PD_CONVERGENCE_STEPS]
    # Table I's form with critical damping of the lumbar antero-posterior actuator and a neck above its gravity load
    plan.append(("bspline", "pd", 0.001, 350.0, PDDrive(*table_i_gains(engine, table=_damped_table())), "trapezoidal",
                 "table_i_damped"))
    if tuned_table is not None:  # at the seed's 1 ms, and at 0.5 ms (the rule's error / 4)
        tuned_pd = PDDrive(*table_i_gains(engine, table=tuned_table))
        plan += [("bspline", "pd", dt, 350.0, tuned_pd, "trapezoidal", "table_i_tuned") for dt in (0.001, 0.0005)]
    # the explicit integrators, for comparison (B-spline reference; the trapezoid-consistent one is rule-specific):
    # RK4 with every drive and the whole sweep, semi-implicit Euler with each drive once
    for dt in STEPS:
        plan.append(("bspline", "open-loop", dt, None, OpenLoopDrive(), "rk4", None))
        plan.append(("bspline", "pd", dt, 350.0, pd, "rk4", "table_i"))
        plan += [("bspline", "ctc", dt, cp, ComputedTorqueDrive(cp), "rk4", None) for cp in CTC_GAINS]
    plan += [("bspline", name, dt, gain, drive, "semi-implicit-euler", table) for dt in STEPS
             for name, gain, drive, table in (("open-loop", None, OpenLoopDrive(), None), ("pd", 350.0, pd, "table_i"),
                                              ("ctc", 1e3, ComputedTorqueDrive(1e3), None))]
    t_end = _simulated_end(cycle)
    records, runs = [], {}
    for ref_kind, name, dt, gain, drive, method, table in progress_bar(plan, description="tracking runs",
                                                                       quiet=quiet):
        t0 = _time.perf_counter()
        r = run_tracking(engine, reference, drive, dt=dt, method=method, t_start=cycle.start_s, t_end=t_end,
                         cycle=(cycle.start_s, cycle.end_s), consistency=ref_kind)
        wall = _time.perf_counter() - t0
        records.append(_run_record(r, drive=name, dt=dt, gain=gain, reference_kind=ref_kind, wall=wall,
                                   method=method, gain_table=table))
        if table in (None, "table_i"):
            runs[(ref_kind, name, dt, gain, method)] = r
    return records, runs


def _simulated_end(cycle) -> float:
    """End of the simulated span [s]: the left toe-off after the cycle (at least one whole cycle)."""
    return cycle.start_s + max(cycle.left_toe_off_s - cycle.start_s, 1.0 * cycle.duration_s)


def _find(records, **kw):
    return [r for r in records if all(r[k] == v for k, v in kw.items())]


def check_floors(records, /) -> dict:
    """The issue's floors, per reference kind and integrator: met (True/False) with the measured values.

    Keys: the reference kind (``"bspline"``, ``"trapezoidal"``) for the trapezoidal rule (the seed's integrator);
    ``"<reference>, <method>"`` for another integrator that ran every drive and the CTC sweep.
    """
    out = {}
    kinds = sorted({(r["reference"], r["method"]) for r in records}, key=lambda x: (x[1] != "trapezoidal", x))
    for ref_kind, method in kinds:
        sel = _find(records, reference=ref_kind, method=method)
        pd1 = _find(sel, drive="pd", dt_s=0.001, gain_table="table_i")
        tuned = _find(sel, drive="pd", dt_s=0.001, gain_table="table_i_tuned")
        ctc1 = _find(sel, drive="ctc", dt_s=0.001, gain=1e3)
        ctc10 = _find(sel, drive="ctc", dt_s=0.01)
        sweep = sorted(_find(sel, drive="ctc", dt_s=0.001), key=lambda r: r["gain"])
        if not (pd1 and ctc1 and ctc10) or len(sweep) < 2:
            continue
        pd1, ctc1 = pd1[0], ctc1[0]
        sweep = [r for r in sweep if r["gain"] <= 1e3]
        pos = [r["max_position_error_m"] for r in sweep]
        out[ref_kind if method == "trapezoidal" else f"{ref_kind}, {method}"] = {
            "pd_1ms": {"completed": pd1["completed"],
                       **{k: {"measured": pd1[k], "floor": f, "met": bool(pd1[k] <= f)}
                          for k, f in FLOORS["pd_1ms"].items()}},
            **({"pd_1ms_tuned_table": {"completed": tuned[0]["completed"],
                                       **{k: {"measured": tuned[0][k], "floor": f, "met": bool(tuned[0][k] <= f)}
                                          for k, f in FLOORS["pd_1ms"].items()}}} if tuned else {}),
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


def trapezoidal_error_scale(engine, reference, /, *, dt: float, t_start: float, t_end: float,
                            lumbar_frame: str = "torso") -> dict:
    """Size of the trapezoidal rule's own global error along a prescribed motion, per segment and at the lumbar point.

    Parameters
    ----------
    engine : Engine
        Its frame accelerations (:meth:`~biodyn.engines.Engine.frame_accelerations`).
    reference : TrackingReference
        The B-spline reference.
    dt : float [s]
        Step ``h``.
    t_start, t_end : float [s]
        Simulated span.
    lumbar_frame : str
        Body frame whose origin is the lumbar point.

    Returns
    -------
    dict
        ``oscillating_rad`` / ``oscillating_m``: ``h²/6 max_t |α(t) − α(t₀)|`` for every segment's absolute angular
        acceleration α (ground frame) and ``h²/6 max_t |a_L(t) − a_L(t₀)|`` for the lumbar point's acceleration;
        ``drift_rad`` / ``drift_m``: ``h²/12 |α̇(t₀)| (t_end − t₀)`` and the same for the lumbar point; the worst
        segments.

    Notes
    -----
    For ``q̈ = a(t)`` prescribed, the trapezoidal rule (``v₁ = v₀ + h/2 (a₀ + a₁)``, ``q₁ = q₀ + h/2 (v₀ + v₁)``)
    started on the exact state has the global error ``e(t) = h²/6 (a(t) − a(t₀)) − h²/12 ȧ(t₀)(t − t₀) + O(h⁴)``
    (sum of the local defects ``−h³/12 q⃛`` and ``−h³/12 v⃛``). A tracking controller slower than the gait's harmonics
    leaves the oscillating part in the motion; one faster than them removes it by spending the actuation
    ``M h²/6 ä`` (the computed-torque runs at high c_p show that limit). The jerk ``ȧ(t₀)`` is the difference of
    the sampled accelerations over the first two steps.
    """
    n = int(np.floor((t_end - t_start) / dt + 1e-9))
    samples = reference.sample(t_start + np.arange(n + 1) * dt)
    names = tuple(engine.body_names)
    alpha = np.empty((n + 1, len(names), 3))
    acc = np.empty((n + 1, 3))
    for k in range(n + 1):
        alpha[k], acc[k] = engine.frame_accelerations(samples.q[k], samples.v[k], samples.a[k], names, lumbar_frame)
    c6, c12, span = dt * dt / 6.0, dt * dt / 12.0, float(samples.time[-1] - samples.time[0])
    osc = c6 * np.linalg.norm(alpha - alpha[0], axis=2).max(axis=0)
    drift = c12 * span * np.linalg.norm(alpha[2] - alpha[0], axis=1) / (2 * dt)
    order = np.argsort(-osc)
    return {"dt_s": float(dt), "oscillating_rad": float(osc.max()), "oscillating_segment": names[order[0]],
            "oscillating_rad_by_segment": {names[i]: float(osc[i]) for i in order},
            "drift_rad": float(drift.max()), "drift_segment": names[int(np.argmax(drift))],
            "oscillating_m": float(c6 * np.linalg.norm(acc - acc[0], axis=1).max()),
            "drift_m": float(c12 * span * np.linalg.norm(acc[2] - acc[0]) / (2 * dt))}


def pd_floor_analysis(engine, reference, cycle, records, /, *, tuning=None) -> dict:
    """Why the PD floors are (not) met with the trapezoidal rule at 1 ms, from the runs and the reference.

    Returns the rule's error scale at 1 ms (:func:`trapezoidal_error_scale`), the PD errors at 1, 0.5 and 0.25 ms with
    their observed order ``log2(e(h) / e(h/2))``, the actuation errors of computed-torque control at c_p = 1e5 (the
    price of cancelling the rule's error at 1 ms), the PD errors with RK4 at 1 ms and with the damped variant of
    Table I (trapezoidal rule, 1 ms), all beside the floors; with ``tuning`` (:func:`tune_pd_table`), the best table
    of Table I's form found for this trial and its errors.
    """
    metrics = tuple(FLOORS["pd_1ms"])
    scale = trapezoidal_error_scale(engine, reference, dt=0.001, t_start=cycle.start_s, t_end=_simulated_end(cycle))
    conv = sorted(_find(records, reference="bspline", method="trapezoidal", drive="pd", gain_table="table_i"),
                  key=lambda r: -r["dt_s"])
    conv = [r for r in conv if r["dt_s"] <= 0.001]
    order = {k: [float(np.log2(a[k] / b[k])) if a[k] > 0 and b[k] > 0 else None for a, b in zip(conv, conv[1:])]
             for k in metrics}
    ctc = _find(records, reference="bspline", method="trapezoidal", drive="ctc", dt_s=0.001, gain=1e5)
    rk4 = _find(records, reference="bspline", method="rk4", drive="pd", dt_s=0.001)
    damped = _find(records, reference="bspline", method="trapezoidal", drive="pd", dt_s=0.001,
                   gain_table="table_i_damped")
    tuned_half = _find(records, reference="bspline", method="trapezoidal", drive="pd", dt_s=0.0005,
                       gain_table="table_i_tuned")
    return {
        "floors": dict(FLOORS["pd_1ms"]),
        "trapezoidal_error_scale_1ms": scale,
        "pd_trapezoidal_step_convergence": {"dt_s": [r["dt_s"] for r in conv],
                                            **{k: [r[k] for r in conv] for k in metrics},
                                            "observed_order": order},
        "ctc_trapezoidal_1ms_cp1e5": {k: ctc[0][k] for k in metrics} if ctc else None,
        "pd_rk4_1ms": {k: rk4[0][k] for k in metrics} if rk4 else None,
        "pd_damped_table_trapezoidal_1ms": {"table": DAMPED_TABLE_DESCRIPTION, **{k: damped[0][k] for k in metrics}}
        if damped else None,
        "pd_tuned_table_trapezoidal_1ms": None if tuning is None else {
            "met": bool(tuning.success), "message": tuning.message,
            "worst_error_over_floor": float(10.0 ** tuning.objective),
            "table_i_worst_error_over_floor": max(conv[0][k] / f for k, f in FLOORS["pd_1ms"].items())
            if conv else None,
            "search_start_worst_error_over_floor": float(10.0 ** tuning.start_objective),
            "runs_in_this_search": tuning.evaluations, "groups": tuning.groups, "table": tuning.table,
            **tuning.errors,
            "at_0.5ms": {**{k: tuned_half[0][k] for k in metrics},
                         "met": bool(tuned_half[0]["completed"] and all(tuned_half[0][k] <= f
                                                                        for k, f in FLOORS["pd_1ms"].items()))}
            if tuned_half else None},
    }


def run(*, out, data=None, seeds=1, quiet=False):
    """``biodyn reproduce cuadrado``: write ``OUT/results.json`` and ``OUT/report.html``; return the results.

    ``seeds`` is accepted for the common CLI and unused (the experiment is deterministic).
    """
    from biodyn.reproduce._cuadrado_report import write_cuadrado_report

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    folder = Path(data) if data is not None else dataset_path(DATASET)
    t0 = _time.perf_counter()
    with progress_counter(description="cuadrado: reference, PD tuning (stages)", total=2, quiet=quiet) as stage:
        engine, cycle, reference, notes = build_reference(folder, workdir=out / "work")
        stage()
        tuning = tune_pd_table(engine, cycle, reference)
        stage()
    records, runs = run_experiment(engine, cycle, reference, quiet=quiet, tuned_table=tuning.table)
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
        "integrator": "implicit trapezoidal rule on the configuration manifold, Newton (see biodyn.simulation); "
                      "RK4 and semi-implicit Euler for comparison (field method of each run)",
        "pd_gains": "Cuadrado et al. Table I: K_p = 350, K_d = 1; lumbar force antero-posterior K_p/K_d, "
                    "medio-lateral 6K_p/K_d, vertical 8K_p/8K_d; segment torques 0.009 K_p/0.003 K_d; times the "
                    "segment mass (lumbar forces: whole-body mass); applied to absolute segment orientations "
                    "(runs with gain_table 'table_i'); one comparison run with gain_table 'table_i_damped': "
                    + DAMPED_TABLE_DESCRIPTION + "; one with gain_table 'table_i_tuned': Table I's form (K_p = 350, "
                    "K_d = 1, lumbar ratios in Table I's proportions, torque ratios per segment group) tuned for this "
                    "trial by biodyn.simulation.tune_table_i_gains (pd_floor_analysis.pd_tuned_table_trapezoidal_1ms)",
        "divergence_threshold": {"translation_m": 0.1, "rotation_rad": 0.5},
        "pd_neck_stability": neck_stability(engine),
        "pd_floor_analysis": pd_floor_analysis(engine, reference, cycle, records, tuning=tuning),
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
        drive = r["drive"] + {"table_i_damped": "*", "table_i_tuned": "+"}.get(r.get("gain_table"), "")
        print(f"{r['reference']:<12}{r['method']:<20}{drive:<10}{r['dt_s']:>7g}{gain:>9}  "
              f"{str(r['completed']):<5}{div:>6}  "
              f"{r['max_position_error_m']:9.2e}{r['max_orientation_error_rad']:10.2e}"
              f"{r['max_reaction_force_error_N']:9.2e}{r['max_torque_error_Nm']:9.2e}{r['wall_time_s']:9.3f}")
    if any(r.get("gain_table") == "table_i_damped" for r in records):
        print(f"pd*: {DAMPED_TABLE_DESCRIPTION}")
    if any(r.get("gain_table") == "table_i_tuned" for r in records):
        print("pd+: Table I's form tuned for this trial (pd_floor_analysis.pd_tuned_table_trapezoidal_1ms)")
