"""``biodyn reproduce matrix-r``: the seed-1 matrix-R formulation against Pinocchio on the same 18-segment model.

Writes ``OUT/results.json`` and ``OUT/report.html``.

Checks (all computed here, nothing hard-coded):

* ``mass_matrix_rel_diff``, ``bias_rel_diff`` — on random states ``(z, ż)``, ``M̄`` and ``Q̄`` of the
  :class:`~biodyn.engines.MatrixREngine` against Pinocchio's through the map ``v = G(z) ż``:
  ``Gᵀ M_pin G`` and ``−Gᵀ (h_pin + M_pin Ġż)`` (both include gravity). Relative = ``max|Δ| / max|ref|``, maximum
  over the states.
* ``constraint_drift_max`` — along a computed-torque tracking of a gait-like motion simulated on the matrix-R
  engine, ``max_k max(‖Φ(q_k)‖∞, ‖Φ_q q̇_k‖∞, ‖Φ_q q̈_k + Φ̇_q q̇_k‖∞)`` with the dependent coordinates recomputed from
  ``z_k`` at every step (``q_k`` by the closed-form position analysis, ``q̇ = R ż``, ``q̈ = R z̈ + Ṙż``): the
  position, velocity and acceleration constraints (units m², m/s, m/s² and 1, 1/s, 1/s²). The Newton–Raphson
  position analysis warm-started from the previous step is run too, and its distance to the closed form reported.
* ``ctc_motion_max_diff_rad`` — the same reference (defined in ``z``, mapped to Pinocchio's ``(q, v, a)``) tracked
  by the computed-torque drive on both engines with the implicit trapezoidal rule from the same initial state: the
  largest geodesic angle between the two simulations' orientations of any segment at any instant.
* ``open_loop_motion_max_diff_rad`` — the same with the open-loop drive (each engine replays its own inverse
  dynamics of the reference, a short run as the open loop is unstable): this one depends on the dynamics, not only
  on the kinematics. Both are repeated at half the step: the difference falls as dt² (``*_observed_order`` ≈ 2),
  i.e. it is the integration error of the two coordinate sets, not a model difference.
* ``cost_ratio_vs_pinocchio`` — wall time per tracking step, matrix-R / Pinocchio
  (:func:`biodyn.simulation.engine_comparison.measure_cost_ratio`).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from biodyn.engines import compute_pinocchio_configuration, compute_pinocchio_velocity_map, compute_velocity_transform
from biodyn.models.natural_coordinates import (
    compute_constraint_bias,
    compute_constraint_jacobian,
    compute_constraints,
    solve_positions,
)
from biodyn.progress import progress_bar, progress_counter
from biodyn.report.html import Section, table_html, write_report
from biodyn.results import write_json
from biodyn.simulation import ComputedTorqueDrive, OpenLoopDrive, ReferenceSamples, simulate
from biodyn.simulation.engine_comparison import (  # the pieces shared with biodyn.bench.matrix_r
    CTC_CP,
    HEIGHT_M,
    MASS_KG,
    build_engines,
    compute_reference_samples,
    make_gait_like_reference,
    measure_cost_ratio,
    sample_random_state,
)

__all__ = [
    "run",
    "build_engines",
    "sample_random_state",
    "compare_projection",
    "make_gait_like_reference",
    "compute_reference_samples",
    "compare_tracking",
    "measure_constraint_drift",
]


def compare_projection(engine, pin_engine, z, zd, /) -> tuple[float, float]:
    """Relative differences (mass matrix, bias) between the matrix-R projection and Pinocchio mapped by ``G``.

    Returns ``(max|M̄ − Gᵀ M_pin G| / max|Gᵀ M_pin G|, max|Q̄ − Q̄_pin| / max|Q̄_pin|)`` with
    ``Q̄_pin = −Gᵀ (h_pin(q, G ż) + M_pin Ġż)``.
    """
    model = engine.natural_model
    Mbar, Qbar, _, _ = engine.project(z, zd)
    qp = compute_pinocchio_configuration(model, z)
    G, gdz = compute_pinocchio_velocity_map(model, z, zd)
    Mp = pin_engine.mass_matrix(qp)
    hp = pin_engine.bias_forces(qp, G @ zd)
    Mref = G.T @ Mp @ G
    Qref = -G.T @ (hp + Mp @ gdz)
    return (float(np.max(np.abs(Mbar - Mref)) / np.max(np.abs(Mref))),
            float(np.max(np.abs(Qbar - Qref)) / np.max(np.abs(Qref))))


def _orientation_difference(engine, pin_engine, z_traj, q_traj) -> tuple[np.ndarray, np.ndarray]:
    """Per instant: (max geodesic angle [rad] between the segment orientations, lumbar-point distance [m])."""
    from scipy.spatial.transform import Rotation

    ang = np.empty(len(z_traj))
    pos = np.empty(len(z_traj))
    for k, (zk, qk) in enumerate(zip(z_traj, q_traj)):
        Ra = engine.body_rotations(zk)
        Rb, _ = pin_engine.body_placements(qk)
        rel = Rotation.from_matrix(np.einsum("bji,bjk->bik", Ra, Rb))
        ang[k] = np.max(np.linalg.norm(rel.as_rotvec(), axis=1))
        pos[k] = np.linalg.norm(zk[0:3] - qk[0:3])
    return ang, pos


def compare_tracking(engine, pin_engine, ref_z, ref_p, drive, /, *, dt: float, method: str = "trapezoidal"):
    """Simulate both engines on their (mapped) references with ``drive`` and compare the motions.

    Returns a dict with the simulations (``sim_matrix_r``, ``sim_pinocchio``), ``motion_max_diff_rad``,
    ``position_max_diff_m``, ``steps``, and the per-instant ``motion_diff_rad`` (K,) with its ``time`` (K,).
    """
    sim_z = simulate(engine, ref_z, drive, method=method, dt=dt)
    sim_p = simulate(pin_engine, ref_p, drive, method=method, dt=dt)
    n = min(len(sim_z.time), len(sim_p.time))
    ang, pos = _orientation_difference(engine, pin_engine, sim_z.q[:n], sim_p.q[:n])
    return {"sim_matrix_r": sim_z, "sim_pinocchio": sim_p, "motion_max_diff_rad": float(ang.max()),
            "position_max_diff_m": float(pos.max()), "motion_diff_rad": ang, "time": sim_z.time[:n], "steps": n - 1}


def measure_constraint_drift(engine, z_traj, zd_traj, zdd_traj, /) -> dict:
    """Constraint residuals along a trajectory with the dependent coordinates recomputed from ``z`` at each step.

    Returns
    -------
    dict
        ``position_max`` = max ‖Φ(q_k)‖∞, ``velocity_max`` = max ‖Φ_q R ż_k‖∞, ``acceleration_max`` =
        max ‖Φ_q (R z̈_k + Ṙż_k) + Φ̇_q q̇_k‖∞, ``max`` of the three, and ``newton_vs_closed_form_max`` [m or 1]: the
        largest difference between the Newton–Raphson position analysis (warm-started from the previous step) and
        the closed form.
    """
    model = engine.natural_model
    pos = vel = acc = newton = 0.0
    q_prev = None
    for zk, zdk, zddk in zip(z_traj, zd_traj, zdd_traj):
        q, R, rdzd = compute_velocity_transform(model, zk, zd=zdk)
        J = compute_constraint_jacobian(model, q)
        qd = R @ zdk
        pos = max(pos, float(np.max(np.abs(compute_constraints(model, q)))))
        vel = max(vel, float(np.max(np.abs(J @ qd))))
        acc = max(acc, float(np.max(np.abs(J @ (R @ zddk + rdzd) + compute_constraint_bias(model, q, qd)))))
        qn = solve_positions(model, zk, q_guess=q if q_prev is None else q_prev)
        newton = max(newton, float(np.max(np.abs(qn - q))))
        q_prev = qn
    return {"position_max": pos, "velocity_max": vel, "acceleration_max": acc, "max": max(pos, vel, acc),
            "newton_vs_closed_form_max": newton}


def _write_report(path, results: dict, ctc, ol) -> None:
    from matplotlib.figure import Figure

    rows = [(k, results[k]) for k in ("mass_matrix_rel_diff", "bias_rel_diff", "constraint_drift_max",
                                      "ctc_motion_max_diff_rad", "ctc_motion_diff_observed_order",
                                      "open_loop_motion_max_diff_rad", "open_loop_motion_diff_observed_order",
                                      "cost_ratio_vs_pinocchio")]
    fig = Figure(figsize=(9, 3.4))
    for ax, runs, title in zip(fig.subplots(1, 2), (ctc, ol), ("computed torque", "open loop")):
        for m, row in enumerate(runs):
            for r, style in zip(row, ("-", "--")):
                ax.semilogy(r["time"][1:], np.maximum(r["motion_diff_rad"][1:], 1e-16), style, color=f"C{m}",
                            label=f"motion {m}, dt = {r['sim_matrix_r'].dt_s:g} s")
        ax.set(title=title, xlabel="time [s]", ylabel="max segment angle difference [rad]")
        ax.legend(fontsize=7)
    fig.tight_layout()
    write_report(path, title="Matrix-R formulation vs Pinocchio (18-segment model, seed 1)", sections=[
        Section("Agreement and cost", table_html(rows, header=("figure", "value"), fmt="{:.3g}")),
        Section("Tracking: matrix-R vs Pinocchio", "Largest angle between the two engines' orientations of any "
                "segment; dashed: half the step (the difference falls as dt²).", [fig],
                ["Same reference mapped between the coordinate sets, implicit trapezoidal rule."]),
    ])


def _head(ref, n: int):
    return ReferenceSamples(*(getattr(ref, f)[:n] for f in ("time", "q", "v", "a", "tau")))


def _order(rows) -> float:
    """Observed order of the engine-to-engine motion difference: log2(diff(dt) / diff(dt/2)), worst motion."""
    return float(min(np.log2(r[0]["motion_max_diff_rad"] / r[1]["motion_max_diff_rad"]) for r in rows))


def run(*, out, data=None, seeds: int = 20, quiet: bool = False, n_states: int = 100, duration_s: float = 0.5,
        open_loop_s: float = 0.15, dt: float = 0.005) -> dict:
    """Run the cross-checks and write ``OUT/results.json``; returns the results.

    Parameters
    ----------
    out : path-like
        Output directory (created).
    data : ignored
        No data set is needed (the model and the motions are generated).
    seeds : int
        Number of gait-like reference motions (seeds 0 … min(seeds, 3) − 1) tracked by each drive.
    quiet : bool
    n_states : int
        Random states of the projection comparison (≥ 100 for the issue's figure).
    duration_s, open_loop_s, dt : float [s]
        Lengths of the computed-torque and open-loop runs (the open loop is unstable: keep it short), and the step;
        every run is repeated at ``dt / 2`` to show the difference between the engines is integration error.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    engine, pin_engine = build_engines()
    rng = np.random.default_rng(20140)
    diffs = np.array([compare_projection(engine, pin_engine, *sample_random_state(rng, engine.nv))
                      for _ in progress_bar(range(max(1, int(n_states))), description="matrix-r: random states",
                                            quiet=quiet)])
    ctc, ol, drift = [], [], []
    for seed in progress_bar(range(max(1, min(int(seeds), 3))), description="matrix-r: tracked motions",
                             quiet=quiet):
        motion = make_gait_like_reference(engine.nv, seed=seed)
        row_c, row_o = [], []
        for h in (dt, dt / 2):
            ref_z, ref_p = compute_reference_samples(engine, pin_engine, motion,
                                                     np.arange(int(round(duration_s / h)) + 1) * h)
            row_c.append(compare_tracking(engine, pin_engine, ref_z, ref_p, ComputedTorqueDrive(cp=CTC_CP), dt=h))
            n_ol = int(round(open_loop_s / h)) + 1
            row_o.append(compare_tracking(engine, pin_engine, _head(ref_z, n_ol), _head(ref_p, n_ol),
                                          OpenLoopDrive(), dt=h))
        s = row_c[0]["sim_matrix_r"]
        drift.append(measure_constraint_drift(engine, s.q, s.v, s.a))
        ctc.append(row_c)
        ol.append(row_o)
    with progress_counter(description="matrix-r: cost against Pinocchio", total=1, quiet=quiet) as stage:
        cost = measure_cost_ratio(engine, pin_engine, duration_s=duration_s, dt=dt)
        stage()
    results = {
        "model": {"name": engine.spec.name, "height_m": HEIGHT_M, "mass_kg": MASS_KG, "n_mixed_coordinates":
                  engine.natural_model.nq, "n_constraints": engine.natural_model.n_constraints,
                  "n_independent": engine.nv, "euler_sequence": "intrinsic z-x-y (singular at cos(beta) = 0)"},
        "n_random_states": int(diffs.shape[0]),
        "mass_matrix_rel_diff": float(diffs[:, 0].max()),
        "bias_rel_diff": float(diffs[:, 1].max()),
        "constraint_drift_max": float(max(d["max"] for d in drift)),
        "constraint_drift": {k: float(max(d[k] for d in drift)) for k in drift[0]},
        "ctc_motion_max_diff_rad": float(max(c[0]["motion_max_diff_rad"] for c in ctc)),
        "ctc_position_max_diff_m": float(max(c[0]["position_max_diff_m"] for c in ctc)),
        "ctc_tracking_error_max_rad": float(max(np.max(np.abs(c[0]["sim_matrix_r"].error[:, 3:])) for c in ctc)),
        "ctc_motion_max_diff_half_step_rad": float(max(c[1]["motion_max_diff_rad"] for c in ctc)),
        "ctc_motion_diff_observed_order": _order(ctc),
        "open_loop_motion_max_diff_rad": float(max(o[0]["motion_max_diff_rad"] for o in ol)),
        "open_loop_position_max_diff_m": float(max(o[0]["position_max_diff_m"] for o in ol)),
        "open_loop_motion_max_diff_half_step_rad": float(max(o[1]["motion_max_diff_rad"] for o in ol)),
        "open_loop_motion_diff_observed_order": _order(ol),
        "open_loop_completed": bool(all(r["sim_matrix_r"].completed and r["sim_pinocchio"].completed
                                        for o in ol for r in o)),
        "tracking": {"method": "trapezoidal", "dt_s": dt, "half_step_dt_s": dt / 2, "duration_s": duration_s,
                     "open_loop_duration_s": open_loop_s, "ctc_cp": CTC_CP, "n_motions": len(ctc)},
        "cost_ratio_vs_pinocchio": cost["cost_ratio_vs_pinocchio"],
        "cost": cost,
    }
    write_json(out / "results.json", results)
    _write_report(out / "report.html", results, ctc, ol)
    if not quiet:
        print(f"matrix-R vs Pinocchio ({results['n_random_states']} random states): mass matrix rel diff "
              f"{results['mass_matrix_rel_diff']:.2e}, bias rel diff {results['bias_rel_diff']:.2e}; constraint "
              f"drift {results['constraint_drift_max']:.2e}; CTC motion diff {results['ctc_motion_max_diff_rad']:.2e}"
              f" rad (order {results['ctc_motion_diff_observed_order']:.2f}); open-loop motion diff "
              f"{results['open_loop_motion_max_diff_rad']:.2e} rad; cost ratio "
              f"{results['cost_ratio_vs_pinocchio']:.1f}x -> {out / 'results.json'}")
    return results
