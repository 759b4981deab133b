"""``biodyn track --contact FILE`` (``tracking.contact_model``): the ground reactions from a contact model.

The ground reactions come from the contact model, not from the pelvis actuators (six penalised residuals).

The trial is a ``biodyn id --model 18seg`` folder; the controller is :mod:`biodyn.simulation.contact_tracking`'s.

Reads the reference folder (:func:`~biodyn.dynamics.contact_fit.read_contact_reference`: kinematics, measured
reactions per foot, floor and belt), the contact model (:func:`~biodyn.dynamics.contact.read_contact_model_toml`;
its floor is replaced by the reference's), fits the B-spline reference (knots every 50 ms), simulates the gait cycle
from the first right heel strike to the next one (measured right vertical force rising above 20 N) with the implicit
trapezoidal rule and the QP controller, and writes ``OUT/results.json`` (the ``tracking`` numbers of
:func:`~biodyn.simulation.contact_tracking.summarize_contact_tracking`), ``OUT/contact_tracking.npz`` and
``OUT/report.html`` (simulated vs measured GRF per foot, the residuals, the tracking errors).
"""
from __future__ import annotations

import time as _time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from biodyn.dynamics.contact import ContactModel, read_contact_model_toml
from biodyn.dynamics.contact_fit import GAIT_FIT_OPTIONS, SIMULATION_DISSIPATION_BOUNDS, read_contact_reference
from biodyn.errors import ConfigError
from biodyn.progress import progress_counter
from biodyn.report.html import Section, table_html, write_report
from biodyn.results import write_json
from biodyn.simulation.contact_tracking import (
    ContactQPDrive,
    ContactTrackingResult,
    detect_right_cycle,
    run_contact_tracking,
    with_friction,
)
from biodyn.simulation.reference import fit_tracking_reference

__all__ = ["TRACKING_FRICTION", "DRIVE_DEFAULTS", "SIMULATION_DISSIPATION_BOUNDS", "GAIT_FIT_OPTIONS",
           "simulate_contact_gait", "track_contact_reference", "contact_tracking_figures"]

#: Friction of the forward simulation (OpenSim/Falisse et al. 2019 values, a transition velocity of 5 cm/s): the
#: friction fitted along the measured kinematics regresses the horizontal force on the *apparent* slip of the sole
#: points (a few cm/s of marker and soft-tissue error on a foot that is stuck to the belt), and its fitted values
#: (μ down to 0.05 with a viscous term, v_t up to 1 m/s on some spheres) would let a simulated foot skate: the
#: forward simulation uses a real shoe–floor friction instead.
TRACKING_FRICTION = {"static": 0.8, "dynamic": 0.8, "viscous": 0.5, "transition_velocity": 0.05}
#: Controller settings of ``biodyn track --contact`` and ``biodyn reproduce contact-gait``.
#: Chosen on subject01_walk1 with the :data:`GAIT_FIT_OPTIONS` model (fitted belt kept) by a one-at-a-time search
#: against issue 13's part-3 floors, each setting varied around the previous one, 1 ms trapezoidal, whole cycle:
#:
#: - the residual scales set the residuals' price: σ_F 18 → 14 → 12 → 10 → 8 → 6 N (σ_M 2.5; 2.0 at 10 N,
#:   1.5 at 6 N) took the residual force RMS from 5.2 to 3.4, 2.6, 2.0, 1.2, 0.9 % BW while the lumbar point
#:   (1.7–1.8 cm) and the largest segment angle (2.9 → 1.9–2.0°) did not degrade — the ground carries the body once
#:   the residuals cost more than the tracking error; σ_M 2.5 → 2.0 → 1.5 N·m (σ_F 8): residual moment RMS
#:   9.1 → 6.9 → 4.7 N·m. σ_F 8 (not 6): 6 gains no floor margin and raises the vertical GRF error (9.21 → 9.38 %
#:   BW) and the lumbar error;
#: - ``base_cp`` 100 / 150 / 200 / 400 [1/s²]: lumbar 2.18 / 1.81 / 1.77 / 1.95 cm, vertical GRF 9.46 / 9.25 / 9.21
#:   / 10.98 % BW; ``cp`` 600 instead of 400: lumbar 2.24 cm, vertical GRF 9.63 % BW;
#: - ``foot_weight`` 0 (no feet task, σ_F 18): vertical GRF 20.6 % BW (the load does not pass from foot to foot
#:   as measured);
#:   150 / 200 instead of 100: vertical GRF 9.11 / 9.09 instead of 9.21 % BW, but the segment angle 2.30 / 2.53°
#:   instead of 2.01° (lumbar 1.77 / 1.91 cm);
#:   ``foot_compliance_m_per_N`` 2e-5 / 4e-5 / 5e-5 / 8e-5: vertical GRF 11.9 / 9.7 / 9.4 / 9.7 (at σ_F 18 or 14)
#:   with larger kinematic errors at 5e-5 and 8e-5.
#:
#: (The previous settings, σ 18 N / 2.5 N·m, had been chosen the same way for the default layout: metatarsal
#: spheres on the forefoot, measured belt.) The reproduction's own numbers are in its results.json.
DRIVE_DEFAULTS: dict[str, Any] = {"cp": 400.0, "base_cp": 200.0, "residual_scale_N": 8.0, "residual_scale_Nm": 1.5,
                                  "foot_weight": 100.0, "foot_compliance_m_per_N": 4e-5}


def simulate_contact_gait(reference_dir, contact: ContactModel, /, *, dt: float = 1e-3, friction=None,
                          drive_options=None, t_start=None, t_end=None, progress=None, keep_belt: bool = False
                          ) -> tuple[ContactTrackingResult, Any, dict]:
    """Track the gait cycle of a ``biodyn id --model 18seg`` folder with ``contact`` supplying the ground reactions.

    Parameters
    ----------
    reference_dir : path
    contact : ContactModel
        Its floor is replaced by the reference's (height from the measured COP, belt velocity).
    dt : float [s]
    keep_belt : bool
        Keep the belt velocity of ``contact``'s floor (a model fitted with ``belt_range_m_s`` on this trial) instead of
        the reference's foot-point estimate; the floor's height and normal are still the reference's.
    friction : dict, optional
        :func:`~biodyn.simulation.contact_tracking.with_friction` arguments; default :data:`TRACKING_FRICTION`;
        ``{}`` keeps the model's own friction.
    drive_options : dict, optional
        :class:`~biodyn.simulation.contact_tracking.ContactQPDrive` options; default :data:`DRIVE_DEFAULTS`.
    t_start, t_end : float [s], optional
        Default: the first right gait cycle of the measured forces.
    progress : callable, optional

    Returns
    -------
    result : ContactTrackingResult
    reference : ContactReference
    info : dict
        ``cycle_s``, ``friction``, ``drive`` (the settings used).
    """
    ref = read_contact_reference(reference_dir)
    fr = dict(TRACKING_FRICTION if friction is None else friction)
    floor = replace(ref.floor, velocity=tuple(contact.floor.velocity)) if keep_belt else ref.floor
    cm = contact.with_floor(floor)
    if fr:
        cm = with_friction(cm, **fr)
    opts = dict(DRIVE_DEFAULTS if drive_options is None else drive_options)
    drive = ContactQPDrive(cm, **opts)
    up = np.asarray(ref.floor.normal)
    try:
        c0, c1 = detect_right_cycle(ref.time, ref.force["r"], up=up)
        span_note = "the first right gait cycle of the measured forces"
    except ConfigError:  # an overground window with one right heel strike: the whole window
        c0, c1 = float(ref.time[0]), float(ref.time[-1])
        span_note = "fewer than two right heel strikes in the measured forces: the whole window of the reference"
    t0 = c0 if t_start is None else float(t_start)
    t1 = c1 if t_end is None else float(t_end)
    tr = fit_tracking_reference(ref.engine, ref.time, ref.q, knot_spacing_s=0.05)
    res = run_contact_tracking(ref.engine, tr, drive, dt=dt, t_start=t0, t_end=t1, feet=ref.feet,
                               measured=(ref.time, ref.force, {sd: ref.measured_frames(sd) for sd in ref.feet}),
                               body_weight_N=ref.body_weight_N, progress=progress)
    info = {"cycle_s": [c0, c1], "simulated_span_s": [t0, t1], "span": span_note, "friction": fr or "the model's own",
            "drive": {"cp": drive.cp, "cd": drive.cd, "base_cp": drive.base_cp, "base_cd": drive.base_cd,
                      "base_weight": drive.base_weight, "residual_scale_N": drive.residual_scale_N,
                      "residual_scale_Nm": drive.residual_scale_Nm, "torque_scale_Nm": drive.torque_scale_Nm,
                      "residual_bounds": drive.residual_bounds, "foot_weight": drive.foot_weight,
                      "foot_compliance_m_per_N": drive.foot_compliance_m_per_N},
            "floor": {"point_m": list(cm.floor.point), "belt_velocity_m_s": list(cm.floor.velocity)}}
    return res, ref, info


def _residual_peaks(res: ContactTrackingResult) -> dict:
    """Where the residuals are largest: the instants, the fraction of the cycle and which foot is loaded."""
    sim = res.run.simulation
    assert sim is not None  # a contact-tracking run always carries its simulation
    t = sim.time
    out = {}
    for name, x in (("force", res.residual_force), ("moment", res.residual_moment)):
        nrm = np.linalg.norm(x, axis=1)
        i = int(np.argmax(nrm))
        loads = {s: float(g[i] @ np.array([0.0, 1.0, 0.0])) for s, g in res.grf.items()}
        out[name] = {"peak": float(nrm[i]), "at_s": float(t[i]),
                     "at_fraction_of_span": float((t[i] - t[0]) / (t[-1] - t[0])) if t[-1] > t[0] else 0.0,
                     "components_pelvis_frame": x[i].tolist(), "vertical_load_N": loads}
    return out


def contact_tracking_figures(res: ContactTrackingResult, /, *, title: str = "") -> list:
    """Figures: simulated vs measured GRF per foot (x, y, z), the pelvis residuals, the tracking errors."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    assert res.run.simulation is not None
    t = res.run.simulation.time
    figs = []
    names = {"r": "right", "l": "left"}
    for s in res.grf:
        fig, ax = plt.subplots(3, 1, figsize=(8, 6.5), sharex=True)
        for j, axn in enumerate(("x (antero-posterior)", "y (vertical)", "z (medio-lateral)")):
            ax[j].plot(t, res.grf[s][:, j], label="simulated (contact model)")
            if res.grf_measured is not None:
                ax[j].plot(t, res.grf_measured[s][:, j], "--", label="measured")
            ax[j].set_ylabel(f"{axn} [N]")
        ax[0].legend(loc="best", fontsize=8)
        ax[-1].set_xlabel("time [s]")
        fig.suptitle(f"{title}{names.get(s, s)} foot: ground reaction, simulated vs measured")
        figs.append(fig)
    fig, ax = plt.subplots(3, 1, figsize=(8, 6.5), sharex=True)
    for j, c in enumerate("xyz"):
        ax[0].plot(t, res.residual_force[:, j], label=f"F{c}")
        ax[1].plot(t, res.residual_moment[:, j], label=f"M{c}")
    ax[0].set_ylabel("residual force [N]")
    ax[1].set_ylabel("residual moment [N·m]")
    ax[0].legend(fontsize=8, ncol=3)
    ax[1].legend(fontsize=8, ncol=3)
    e = res.run.errors
    assert e is not None
    ax[2].plot(t, 100 * np.linalg.norm(e.position_error, axis=1), label="lumbar point [cm]")
    ax[2].plot(t, np.degrees(e.orientation_error.max(axis=1)), label="largest segment angle [deg]")
    ax[2].legend(fontsize=8)
    ax[2].set_xlabel("time [s]")
    fig.suptitle(f"{title}pelvis residual actuators (pelvis frame) and tracking errors")
    figs.append(fig)
    return figs


def track_contact_reference(reference, contact_file, /, *, out, dt: float = 1e-3, quiet: bool = False,
                            keep_belt: bool = False, report: bool = True) -> dict:
    """The stages of ``output.layout = "track"`` with ``tracking.contact_model`` (``biodyn track --contact FILE``).

    Parameters
    ----------
    reference : path
        A ``biodyn id --model 18seg`` folder (``trial.reference``).
    contact_file : path
        The contact model (``tracking.contact_model``).
    out : path, keyword-only
    dt : float [s], keyword-only
        ``tracking.dt_s``.
    quiet : bool, keyword-only
        No progress output and no summary line.
    keep_belt : bool, keyword-only
        ``tracking.belt = "contact"``: track on the contact file's belt velocity (a model fitted with its belt on this
        trial, as ``biodyn reproduce contact-gait`` writes it) instead of the reference's foot-point estimate
        (:func:`simulate_contact_gait`).
    report : bool, keyword-only
        Write ``OUT/report.html`` (``report.enabled``).

    Returns
    -------
    dict
        The record written to ``OUT/results.json``.
    """
    contact = read_contact_model_toml(contact_file)
    w0 = _time.perf_counter()
    with progress_counter(description="integration with contact, trapezoidal (steps)", total=None,
                          quiet=quiet) as update:
        res, ref, info = simulate_contact_gait(reference, contact, dt=dt, progress=update, keep_belt=keep_belt)
    s = res.summary
    record = {"drive": "contact-qp", "dt_s": float(dt), "method": "trapezoidal", "reference_directory": str(reference),
              "contact_model": str(contact_file), "belt": "the contact file's" if keep_belt else "the reference's",
              **info, "tracking": s, "residual_peaks": _residual_peaks(res),
              "wall_time_s": float(_time.perf_counter() - w0)}
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "results.json", record)
    sim, ref = res.run.simulation, res.run.reference
    assert sim is not None and ref is not None
    np.savez(out / "contact_tracking.npz", time=sim.time, q=sim.q, v=sim.v, tau=sim.tau,
             q_ref=ref.q[:len(sim.time)], residual_force=res.residual_force,
             residual_moment=res.residual_moment, **{f"grf_{k}": g for k, g in res.grf.items()},
             **{f"grf_measured_{k}": g for k, g in (res.grf_measured or {}).items()})
    if report:
        keys = ("completed", "max_position_error_m", "max_orientation_error_rad", "residual_force_rms_pct_bw",
                "residual_moment_rms_Nm", "grf_rms_pct_bw", "realtime_factor")
        table = table_html([[k, s.get(k)] for k in keys], header=["quantity", "value"])
        write_report(out / "report.html", title="biodyn track --contact", sections=[
            Section("Run", table), Section("Figures", "", contact_tracking_figures(res),
                                           ["Right foot GRF.", "Left foot GRF.", "Residuals and tracking errors."])])
    if not quiet:
        g = s.get("grf_rms_pct_bw", {})
        print(f"biodyn track --contact: {'completed' if s['completed'] else 'stopped at ' + str(s['stopped_at_s'])}; "
              f"lumbar {100 * s['max_position_error_m']:.2f} cm, angle {np.degrees(s['max_orientation_error_rad']):.2f}"
              f" deg, residual force {s['residual_force_rms_pct_bw']:.2f} % BW RMS, moment "
              f"{s['residual_moment_rms_Nm']:.2f} N·m RMS, GRF vertical {g.get('y', float('nan')):.2f} % BW RMS "
              f"-> {out}")
    return record


