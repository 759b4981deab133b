"""Prediction: the gait-cycle OCP re-solved with a change to the body or a device (issue 14 part 2, ``biodyn predict``).

The tracking problem of :mod:`biodyn.simulation.ocp` is rebuilt with

* a weakened tracking cost (``[tracking] factor`` multiplies the weights of the measured coordinates, velocities
  and ground reactions), so that the motion may change;
* optionally a bound on one coordinate's actuation ``|τ_i| ≤ τ_max`` (``[torque_bound]``: a weak muscle group);
* optionally a knee orthosis (``[orthosis]``, :mod:`biodyn.simulation.orthosis`): its torque law enters the
  dynamics and their derivatives as an extra generalized force, its mass the shank.

**The bound.** A hard clip of the actuation at the bound (Box-FDDP from the inverse-dynamics warm start, an earlier
version) makes steps of the warm start whose implicit equation has no root: at push-off the knee needs 67 N·m and
gets 20, the Newton iteration fails, the step's state is NaN, and its linearization fails (``DataGapError`` at node
42 of 75, cost 1e30). Here instead:

1. the prediction starts from the tracking solution (every step solved, no gap), its actuation recomputed for the
   changed dynamics by the inverse dynamics of the step (:func:`warm_start_from_solution`);
2. the bound is a quadratic barrier on the controls (``u_k = τ_{k+1}``, so every node but the fixed initial one):
   the residual ``√w (max(0, τ_i − τ_max) + min(0, τ_i + τ_max)) / (1 N·m)`` (Crocoddyl's
   ``ActivationModelQuadraticBarrier`` form), scaled to a time mean like every other term;
3. its weight is ramped (continuation, ``BOUND_WEIGHTS``), each stage warm-started from the last. Every trial of
   the line search is a rollout of the dynamics with some actuation, so no step is forced to a torque it cannot
   solve with; a trial whose step has no root is rejected by its cost, not by an error;
4. FDDP is regularized (:data:`PREDICTION_SOLVER`): with Crocoddyl's defaults the regularization never rose, each
   Gauss–Newton step was cut by the line search to 1/64–1/16 of its length, and on subject01_walk1's gait cycle
   the weak knee ended 10 % over its bound (17.48 N·m against 15.85) after the 9 × 10 iterations;
5. with an orthosis too, the device's torque law is ramped inside the continuation (:data:`DEVICE_GAINS` at the
   barrier weight :data:`DEVICE_RAMP_WEIGHT`, :func:`_stage_schedule`): the bound is first met without the device,
   then its gain is raised in steps, each warm start the last stage's motion with the actuation recomputed for the
   new gain. The device at full gain from the start (the knee locked at the strike angle while the tracked knee
   flexes 24° in loading response: the body's knee first pushes 103 N·m against the lock) left the body's knee at
   41.5 N·m; a ramp at the weight 1e3 stalled at gain 0.45.

The bound is then met to the barrier's residual violation (reported as ``bound_violation_Nm``). Enforcing it by
construction instead — the applied torque ``τ_max tanh(u/τ_max)`` of an unbounded control inside the step, plain
FDDP — needs a warm start inside the bound, and none is a trajectory of the dynamics: measured on subject01_walk1's
gait cycle, the steps of the tracking solution with the knee torque clipped into the bound have no root at 7
stance nodes (a homotopy from the tracking root in the clipped torque folds at 70–96 % of the clip: the motion has
to change before those nodes, which the continuation does), so FDDP accepts no trial. When no trial step can be
solved (the implicit contact step's Newton iteration fails for every line-search trial, counted in
``newton_failures``), the solver stays at the tracking solution and the result says so: ``bound_respected`` false,
and ``biodyn predict`` exits 1.

Outputs (:func:`write_prediction_results`): ``results.json`` (the ``prediction`` keys: ``solve_time_s``,
``knee_peak_torque_Nm``, ``knee_angle_rms_change_deg``, ``orthosis_peak_torque_Nm``, the device's energy, the change
of the other joints' torques), ``prediction_arrays.npz`` and ``report.html``.

Change file (TOML), every table optional but at least the ``[tracking]`` one::

    [tracking]
    factor = 0.1                 # [1] multiplies the coordinate, velocity and GRF tracking weights (0 < factor ≤ 1)
    grf_factor = 0.1             # [1] optional: another factor for the GRF tracking (default: factor)

    [torque_bound]               # a weak joint
    coordinate = "knee_r_rz"     # a coordinate of the model (not a pelvis residual)
    fraction_of_id_peak = 0.3    # [1] of the peak |τ| of the inverse dynamics over the cycle; or:
    # limit_Nm = 20.0            # [N·m]

    [orthosis]                   # a stance-control KAFO (see biodyn.simulation.orthosis)
    side = "r"                   # the leg: "r" or "l"
    joint = "knee_r"             # optional: the knee joint (default knee_<side>)
    axis = "z"                   # optional: flexion axis of the joint's child frame
    stiffness_Nm_per_rad = 300.0 # [N·m/rad] stance lock
    damping_Nms_per_rad = 3.0    # [N·m·s/rad]
    lock_angle_deg = "strike"    # "strike": the measured knee angle at that foot's strike; or a number [deg]
    lock_trigger = "heel"        # "heel": the foot's heel* spheres' normal force engages the lock; "foot": all its
    contact_threshold_N = 50.0   # [N] normal force of the trigger at which the lock is half engaged
    switch_width_N = 20.0        # [N] width of the tanh switch
    mass_kg = 1.0                # [kg] added to the shank
    com_m = [0.0, -0.15, 0.0]    # [m] optional, shank frame (default: the shank's centre of mass)
    inertia_kg_m2 = [0.01, 0.001, 0.01]  # [kg·m²] optional principal inertia about the device's centre of mass
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import crocoddyl  # type: ignore[import-untyped]
import numpy as np
from matplotlib.figure import Figure

from biodyn.dynamics.contact import ContactModel, read_contact_model_toml
from biodyn.dynamics.contact_fit import STANCE_N, ContactReference, read_contact_reference
from biodyn.errors import ConfigError
from biodyn.io._toml import read_toml
from biodyn.report.html import Section, table_html, write_report
from biodyn.results import write_json
from biodyn.simulation.ocp import (
    OCPOptions,
    OCPProblem,
    OCPSolution,
    OCPWeights,
    TrapezoidalContactModel,
    _single_threaded_blas,
    build_tracking_problem,
    compute_ocp_metrics,
    default_contact_model,
    solve_tracking_problem,
    track_gait_cycle,
)
from biodyn.simulation.orthosis import KneeOrthosis, OrthosisSpec, add_device_mass, device_energy, knee_flexion_angle

__all__ = ["TorqueBound", "PredictionChange", "read_change_toml", "warm_start_from_solution", "predict_gait_cycle",
           "predict_from_folder", "write_prediction_results", "BOUND_WEIGHTS",
           "PREDICTION_SOLVER", "DEVICE_GAINS", "DEVICE_RAMP_WEIGHT"]

#: Continuation of the bound's barrier weight ``w`` (per (N·m)², time mean), one solve per stage. It starts small:
#: on the gait cycle from the tracking solution (knee torque 158 N·m at heel strike against a 20 N·m bound) a first
#: weight of 10 gave Gauss–Newton steps the stiff contact's rollouts rejected (step length 2e-3 for 10 iterations).
#: It ends high: the barrier's violation at a stage's optimum scales as 1/w (the bound's multiplier over w).
BOUND_WEIGHTS = (1e-1, 1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7)
#: FDDP's regularization for the predictions when :class:`~biodyn.simulation.ocp.OCPOptions` leaves it ``None``:
#: initial 0.1, multiplied by 10 after every accepted step shorter than 0.3 (divided by 10 above 0.5). With
#: Crocoddyl's defaults (1e-9, raised only below 0.01) the regularization never rose: every iteration took a
#: Gauss–Newton step the stiff contact's rollouts cut to 1/64–1/16, and the weak knee's continuation ended 10 %
#: over the bound (17.48 N·m against 15.85) after 385 s. With these, on the same tracking solution, the steps
#: are mostly 1/4–1 and the bound holds to 7e-10 relative after 143–188 s (two runs).
PREDICTION_SOLVER = {"reg_init": 0.1, "th_step_inc": 0.3}
#: With a bound and an orthosis: the device's torque-law gain, ramped at the barrier weight
#: :data:`DEVICE_RAMP_WEIGHT` after the bound's continuation reached it without the device (gain 0). Measured on
#: subject01_walk1's cycle with the weak knee and the heel-locked orthosis: ramped at the weight 10 the bound holds
#: at the end (9e-9 relative); ramped at 1e3 the continuation stalled from gain 0.45 on (the cost rising 2.3e4 →
#: 2.2e5 over the next stages); with the device at full gain from the start the body's knee stayed at 41.5 N·m.
DEVICE_GAINS = (0.0, 0.1, 0.2, 0.3, 0.45, 0.6, 0.8, 1.0)
DEVICE_RAMP_WEIGHT = 10.0
_DEG = np.pi / 180.0


@dataclass(frozen=True)
class TorqueBound:
    """``|τ_coordinate| ≤ limit`` [N·m]: ``limit_Nm``, or ``fraction_of_id_peak`` of the ID's peak over the cycle."""

    coordinate: str
    limit_Nm: float | None = None
    fraction_of_id_peak: float | None = None


@dataclass(frozen=True)
class PredictionChange:
    """What changes from the tracking problem (a change file, :func:`read_change_toml`).

    Attributes
    ----------
    tracking_factor : float [1]
        Multiplies the coordinate and velocity tracking weights.
    grf_factor : float [1]
        Multiplies the ground-reaction tracking weight.
    bound : TorqueBound or None
    orthosis : OrthosisSpec or None
    source : str
    """

    tracking_factor: float = 1.0
    grf_factor: float = 1.0
    bound: TorqueBound | None = None
    orthosis: OrthosisSpec | None = None
    source: str = ""


_TABLES = {"tracking": {"factor", "grf_factor"},
           "torque_bound": {"coordinate", "fraction_of_id_peak", "limit_Nm"},
           "orthosis": {"side", "joint", "axis", "stiffness_Nm_per_rad", "damping_Nms_per_rad", "lock_angle_deg",
                        "contact_threshold_N", "switch_width_N", "mass_kg", "com_m", "inertia_kg_m2",
                        "lock_trigger"}}


def _number(p, table, key, value, *, lo=None, lo_open=False, hi=None, unit=""):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
        raise ConfigError(f"{p}: [{table}] {key} = {value!r}; expected a number{unit} — write e.g. {key} = 1.0")
    v = float(value)
    if lo is not None and (v <= lo if lo_open else v < lo):
        raise ConfigError(f"{p}: [{table}] {key} = {v}; expected {'>' if lo_open else '>='} {lo}{unit} — fix the value")
    if hi is not None and v > hi:
        raise ConfigError(f"{p}: [{table}] {key} = {v}; expected <= {hi}{unit} — fix the value")
    return v


def _vector(p, table, key, value, unit):
    if (not isinstance(value, list) or len(value) != 3
            or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in value)):
        raise ConfigError(f"{p}: [{table}] {key} = {value!r}; expected 3 numbers {unit} — write e.g. {key} = "
                          "[0.0, -0.15, 0.0]")
    return tuple(float(x) for x in value)


def read_change_toml(path, /) -> PredictionChange:
    """Read a change file (the keys in the module docstring).

    Raises
    ------
    ConfigError
        A missing or unreadable file, invalid TOML, an unknown table or key, a missing key, or a value of the wrong
        type or range: one line naming the file, the table and key, what was expected and the fix.
    """
    p, data = read_toml(path, what="change file",
                        fix="give a TOML file with a [tracking] table (see `biodyn predict --help`)")
    unknown = set(data) - set(_TABLES)
    if unknown:
        raise ConfigError(f"{p}: unknown table(s) {sorted(unknown)}; expected [tracking], [torque_bound], [orthosis]")
    for t, d in data.items():
        if not isinstance(d, dict):
            raise ConfigError(f"{p}: {t} must be a table ([{t}]); found {type(d).__name__}")
        bad = set(d) - _TABLES[t]
        if bad:
            raise ConfigError(f"{p}: [{t}] unknown key(s) {sorted(bad)}; allowed: {sorted(_TABLES[t])}")
    if "tracking" not in data or "factor" not in data["tracking"]:
        raise ConfigError(f"{p}: [tracking] factor missing; add e.g. `[tracking]` `factor = 0.1` (the weakened "
                          "tracking cost, 1 keeps it)")
    tr = data["tracking"]
    factor = _number(p, "tracking", "factor", tr["factor"], lo=0.0, lo_open=True, hi=1.0, unit=" [1]")
    grf = _number(p, "tracking", "grf_factor", tr.get("grf_factor", factor), lo=0.0, lo_open=True, hi=1.0,
                  unit=" [1]")
    bound = None
    if "torque_bound" in data:
        b = data["torque_bound"]
        if not isinstance(b.get("coordinate"), str):
            raise ConfigError(f"{p}: [torque_bound] coordinate missing or not a string; write e.g. coordinate = "
                              "\"knee_r_rz\"")
        has = [k for k in ("fraction_of_id_peak", "limit_Nm") if k in b]
        if len(has) != 1:
            raise ConfigError(f"{p}: [torque_bound] needs exactly one of fraction_of_id_peak, limit_Nm; found "
                              f"{has or 'neither'}")
        lim = frac = None
        if has[0] == "limit_Nm":
            lim = _number(p, "torque_bound", "limit_Nm", b["limit_Nm"], lo=0.0, lo_open=True, unit=" [N·m]")
        else:
            frac = _number(p, "torque_bound", "fraction_of_id_peak", b["fraction_of_id_peak"], lo=0.0, lo_open=True,
                           unit=" [1]")
        bound = TorqueBound(b["coordinate"], lim, frac)
    orth = None
    if "orthosis" in data:
        o = data["orthosis"]
        side = o.get("side", "r")
        if side not in ("r", "l"):
            raise ConfigError(f"{p}: [orthosis] side = {side!r}; expected \"r\" or \"l\"")
        kw: dict = {"side": side}
        for key in ("joint", "axis", "lock_trigger"):
            if key in o:
                if not isinstance(o[key], str):
                    raise ConfigError(f"{p}: [orthosis] {key} = {o[key]!r}; expected a string")
                kw[key] = o[key]
        if kw.get("axis", "z") not in ("x", "y", "z"):
            raise ConfigError(f"{p}: [orthosis] axis = {kw['axis']!r}; expected \"x\", \"y\" or \"z\" (the knee's "
                              "flexion axis; \"z\" in the 18-segment model)")
        if kw.get("lock_trigger", "heel") not in ("heel", "foot"):
            raise ConfigError(f"{p}: [orthosis] lock_trigger = {kw['lock_trigger']!r}; expected \"heel\" (the "
                              "heel's contact force engages the lock) or \"foot\" (the whole foot's)")
        units = {"stiffness_Nm_per_rad": " [N·m/rad]", "damping_Nms_per_rad": " [N·m·s/rad]",
                 "contact_threshold_N": " [N]", "mass_kg": " [kg]"}
        for key, unit in units.items():
            if key in o:
                kw[key] = _number(p, "orthosis", key, o[key], lo=0.0, unit=unit)
        if "switch_width_N" in o:
            kw["switch_width_N"] = _number(p, "orthosis", "switch_width_N", o["switch_width_N"], lo=0.0, lo_open=True,
                                           unit=" [N]")
        lock = o.get("lock_angle_deg", "strike")
        if lock != "strike":
            kw["lock_angle_deg"] = _number(p, "orthosis", "lock_angle_deg", lock, lo=-180.0, hi=180.0,
                                           unit=" [deg] or \"strike\"")
        if "com_m" in o:
            kw["com_m"] = _vector(p, "orthosis", "com_m", o["com_m"], "[m]")
        if "inertia_kg_m2" in o:
            kw["inertia_kg_m2"] = _vector(p, "orthosis", "inertia_kg_m2", o["inertia_kg_m2"], "[kg·m²]")
            if min(kw["inertia_kg_m2"]) < 0:
                raise ConfigError(f"{p}: [orthosis] inertia_kg_m2 = {list(kw['inertia_kg_m2'])}; expected 3 "
                                  "numbers >= 0 [kg·m²]")
        orth = OrthosisSpec(**kw)
    return PredictionChange(factor, grf, bound, orth, str(p))


class _BoundedStep(TrapezoidalContactModel):
    """The OCP step with a quadratic barrier on one coordinate's control (see the module docstring)."""

    def __init__(self, base: TrapezoidalContactModel, index: int | None, limit: float, /):
        super().__init__(base.st, base.dyn, base.tg, base.h, base.opt)
        self.v_guess = base.v_guess
        self.index, self.limit = index, float(limit)
        self.sqrt_weight = 0.0

    def residuals(self, q, v, tau, u, derivatives=False, contact=None):
        """The tracking residuals and the barrier's (one row, zero when the bound holds)."""
        out = super().residuals(q, v, tau, u, derivatives=derivatives, contact=contact)
        if self.terminal or self.index is None:
            return out
        x = float(u[self.index])
        ex = max(0.0, x - self.limit) + min(0.0, x + self.limit)
        w = self.sqrt_weight
        if not derivatives:
            return np.append(out, w * ex)
        r, Rx, Ru = out
        ru = np.zeros((1, self.nu))
        ru[0, self.index] = w if ex != 0.0 else 0.0
        return np.append(r, w * ex), np.vstack([Rx, np.zeros((1, Rx.shape[1]))]), np.vstack([Ru, ru])


def warm_start_from_solution(pb: OCPProblem, sol: OCPSolution, /, *, bound: tuple | None = None,
                             same_dynamics: bool = False, a0: np.ndarray | None = None):
    """The motion of ``sol`` with the actuation that produces it under ``pb``'s dynamics: ``(x0, xs, us)``.

    With ``same_dynamics`` (no device, no added mass): ``sol``'s own states and controls. Otherwise node by node
    from ``x_0`` (``τ_0 = ID(q_0, v_0, a_0) − τ_c − τ_e`` with ``sol``'s ``a_0``): the end velocity is ``sol``'s
    ``v_{k+1}``, the end configuration the step's own ``q_{k+1} = integrate(q_k, h/2 (v_k + v_{k+1}))``, the end
    acceleration ``a_{k+1} = 2 (v_{k+1} − v_k)/h − f(x_k)`` with ``f`` the changed dynamics at the node's actual
    state, and ``τ_{k+1} = ID(q_{k+1}, v_{k+1}, a_{k+1}) − τ_c − τ_e`` on ``pb``'s engine. Each step of the result
    then solves ``pb``'s transcription to round-off at the intended root (every Newton iteration starts on it: a
    perturbation of the actuation by 1e-7 N·m was measured to make the stiff contact step of node 15 of the gait
    cycle fail from that start). ``bound`` ``(index, limit)`` clips ``τ_0`` (the fixed initial node), the one
    actuation the barrier does not reach. ``a0``: ``sol``'s acceleration at node 0 when ``sol.problem``'s dynamics
    have changed since it was solved (default: recomputed from them).
    """
    eng = pb.engine
    ops = eng.ops()
    h = pb.h
    allf = pb.dynamics.all
    src = sol.problem.dynamics.all
    Q, V = sol.q, sol.v
    if len(Q) != len(pb.time):
        raise ConfigError(f"the tracking solution has {len(Q)} nodes, the prediction problem {len(pb.time)}; solve "
                          "both with the same window and dt")
    with _single_threaded_blas():
        if same_dynamics:
            xs = [np.concatenate([q, v, t]) for q, v, t in zip(Q, V, sol.tau)]
            us = [t.copy() for t in sol.tau[1:]]
            if bound is not None:
                xs[0][eng.nq + eng.nv + bound[0]] = np.clip(xs[0][eng.nq + eng.nv + bound[0]], -bound[1], bound[1])
            for k in range(len(Q) - 1):
                pb.models[k].v_guess = V[k + 1].copy()
            return xs[0], xs, us
        a = src.forward_dynamics(Q[0], V[0], sol.tau[0]) if a0 is None else np.asarray(a0, float)
        t0 = eng.inverse_dynamics(Q[0], V[0], a) - allf.generalized_forces(Q[0], V[0])
        if bound is not None:
            t0[bound[0]] = np.clip(t0[bound[0]], -bound[1], bound[1])
        xs = [np.concatenate([Q[0], V[0], t0])]
        us = []
        q, tau = Q[0], t0
        for k in range(len(Q) - 1):
            f0 = allf.forward_dynamics(q, V[k], tau)
            q1 = ops.integrate(q, 0.5 * h * (V[k] + V[k + 1]))
            a1 = 2.0 * (V[k + 1] - V[k]) / h - f0
            u = eng.inverse_dynamics(q1, V[k + 1], a1) - allf.generalized_forces(q1, V[k + 1])
            us.append(u)
            xs.append(np.concatenate([q1, V[k + 1], u]))
            pb.models[k].v_guess = V[k + 1].copy()
            q, tau = q1, u
    return xs[0], xs, us


def _lock_angle(ref: ContactReference, spec: OrthosisSpec, engine, t0: float, t1: float) -> tuple[float, float]:
    """``(θ₀ [rad], t_strike [s])``: the spec's angle, or the measured knee angle at that foot's strike.

    The strike (vertical GRF rising through ``STANCE_N``) that starts the foot's first stance in the window: the last
    one before ``t0`` when the foot is loaded at ``t0``, else the first one in ``[t0, t1]``.
    """
    if spec.lock_angle_deg is not None:
        return float(spec.lock_angle_deg) * _DEG, float("nan")
    fy = ref.force[spec.side] @ np.asarray(ref.floor.normal)
    t = ref.time
    rising = [k for k in range(1, t.size) if fy[k - 1] <= STANCE_N < fy[k]]
    loaded = float(np.interp(t0, t, fy)) > STANCE_N
    pick = [k for k in rising if t[k] <= t0 + 1e-9] if loaded else [k for k in rising if t0 - 1e-9 <= t[k] <= t1]
    if not pick:
        raise ConfigError(f"orthosis lock_angle_deg = \"strike\": no strike of foot {spec.side!r} (vertical GRF "
                          f"rising through {STANCE_N} N) for the window [{t0:.3f}, {t1:.3f}] s; give "
                          "lock_angle_deg as a number [deg]")
    k = pick[-1] if loaded else pick[0]
    th = knee_flexion_angle(engine, ref.q[k], joint=spec.knee, axis=spec.axis)[0]
    return th, float(t[k])


def _flexion(engine, Q, joint, axis="z"):
    return np.array([knee_flexion_angle(engine, q, joint=joint, axis=axis)[0] for q in Q])


def predict_gait_cycle(ref: ContactReference, contact: ContactModel, change: PredictionChange, /, *,
                       tracking: OCPSolution, weights: OCPWeights = OCPWeights(),
                       options: OCPOptions | None = None, progress=None, out=None,
                       bound_weights: tuple = BOUND_WEIGHTS, device_gains: tuple = DEVICE_GAINS,
                       device_ramp_weight: float = DEVICE_RAMP_WEIGHT) -> dict:
    """Solve the changed problem from the tracking solution; the figures of the prediction.

    Parameters
    ----------
    ref : ContactReference
    contact : ContactModel
    change : PredictionChange
    tracking : OCPSolution, keyword-only
        The tracking solution (:func:`biodyn.simulation.ocp.track_gait_cycle`): the warm start and the baseline.
    weights : OCPWeights, keyword-only
        The tracking problem's weights (the change's factors multiply them).
    options : OCPOptions, keyword-only
        Default: the tracking problem's. ``max_iter`` is per stage of the bound's continuation; a ``reg_init`` or
        ``th_step_inc`` left ``None`` is taken from :data:`PREDICTION_SOLVER`.
    progress : callable, keyword-only
        ``progress(row)`` per solver iteration (``row`` as :func:`~biodyn.simulation.ocp.solve_tracking_problem`'s,
        with ``stage``).
    out : path, keyword-only, optional
        Folder for :func:`write_prediction_results`.
    bound_weights : tuple of float, keyword-only
        The barrier weight's continuation.
    device_gains : tuple of float, keyword-only
        With a bound and an orthosis: the device's torque-law gain continuation (:data:`DEVICE_GAINS`, see
        :func:`_stage_schedule`); the last must be 1.
    device_ramp_weight : float, keyword-only
        The barrier weight at which the device's gain is ramped (:data:`DEVICE_RAMP_WEIGHT`).

    Returns
    -------
    dict
        ``prediction``: ``solve_time_s`` (wall clock of all stages), ``knee_coordinate`` (the bound's coordinate, or
        the orthosis knee's flexion coordinate), ``knee_peak_torque_Nm`` (peak ``|τ|`` of the body's actuation on it
        over the nodes), ``tracking_knee_peak_torque_Nm``, ``knee_angle_rms_change_deg`` and
        ``knee_angle_max_change_deg`` (the knee's flexion angle, prediction − tracking solution),
        ``other_joint_torque_rms_change_Nm`` (per joint, RMS over the nodes of ``|Δτ|`` of its coordinates),
        ``feasible`` (finite, gaps ≤ 1e-6), ``converged``, ``max_gap``; with a bound ``bound_Nm``,
        ``bounded_peak_torque_Nm`` (nodes 1..N), ``bound_violation_Nm``, ``bound_respected`` (≤ 1 % of the bound);
        with an orthosis ``orthosis_peak_torque_Nm``, ``orthosis_peak_power_W``, ``orthosis_energy``
        (:func:`~biodyn.simulation.orthosis.device_energy`), ``orthosis_lock_angle_deg``; ``stages`` (per solver
        stage: ``kind`` (barrier), ``weight``, ``iterations``, ``converged``, ``cost``, ``max_gap``, FDDP's
        ``stop`` and last ``step`` length, ``bounded_peak_torque_Nm``). ``ocp``
        (:func:`~biodyn.simulation.ocp.compute_ocp_metrics` of the prediction: its tracking of the measured motion),
        ``info``, ``solution`` (:class:`OCPSolution`),
        ``tracking`` (the baseline), ``device`` (per-node arrays or None).
    """
    tp = tracking.problem
    opts = options or tp.options
    opts = replace(opts, **{k: v for k, v in PREDICTION_SOLVER.items() if getattr(opts, k) is None})
    t0, t1 = float(tp.time[0]), float(tp.time[-1])
    engine: Any = ref.engine
    names = list(engine.coordinate_names)
    orth = change.orthosis
    device = None
    lock = strike = float("nan")
    if orth is not None:
        if orth.side not in ref.feet:
            raise ConfigError(f"{change.source}: [orthosis] side {orth.side!r}; the reference has feet "
                              f"{sorted(ref.feet)}")
        if orth.knee not in engine.joint_groups:
            raise ConfigError(f"{change.source}: [orthosis] joint {orth.knee!r} is not a joint of the model; "
                              f"joints: {sorted(engine.joint_groups)}")
        engine = add_device_mass(engine, orth)
        ref = replace(ref, engine=engine)
        lock, strike = _lock_angle(ref, orth, engine, t0, t1)
        device = KneeOrthosis(orth, engine, contact, ref.feet[orth.side], lock)
    w = replace(weights, joint=weights.joint * change.tracking_factor, pelvis=weights.pelvis * change.tracking_factor,
                velocity=weights.velocity * change.tracking_factor, grf=weights.grf * change.grf_factor)
    pb = build_tracking_problem(ref, contact, t0=t0, t1=t1, weights=w, options=replace(opts, torque_bounds=None),
                                extra_force=device)
    idx, limit, peak_id = None, float("inf"), float("nan")
    if change.bound is not None:
        b = change.bound
        if b.coordinate not in names:
            raise ConfigError(f"{change.source}: [torque_bound] coordinate {b.coordinate!r} is not a coordinate of "
                              f"the model; e.g. knee_r_rz (coordinates: {names})")
        idx = names.index(b.coordinate)
        if idx in set(np.asarray(engine.base_indices).tolist()):
            raise ConfigError(f"{change.source}: [torque_bound] coordinate {b.coordinate!r} is a pelvis residual "
                              "actuator; bound a joint coordinate")
        peak_id = float(np.abs(tp.reference.tau[:, idx]).max())
        limit = float(b.limit_Nm) if b.limit_Nm is not None else float(b.fraction_of_id_peak or 0.0) * peak_id
    models = [_BoundedStep(m, idx, limit) if not m.terminal else m for m in pb.models]
    stages = _stage_schedule(tuple(bound_weights) if idx is not None else (0.0,), device is not None and
                             idx is not None, tuple(device_gains), float(device_ramp_weight))
    if device is not None:
        device.gain = stages[0][1]
    x0, xs, us = warm_start_from_solution(pb, tracking, bound=None if idx is None else (idx, limit),
                                          same_dynamics=orth is None)
    for m, mo in zip(models, pb.models):
        m.v_guess = mo.v_guess
    pb.models = models
    pb.problem = crocoddyl.ShootingProblem(x0, models[:-1], models[-1])
    pb.xs_init, pb.us_init = xs, us
    T = t1 - t0
    history: list = []
    stage_log: list = []
    wall = cpu = 0.0
    sol = None
    total = len(stages)
    for j, (wgt, gain) in enumerate(stages):
        for m in models[:-1]:
            m.sqrt_weight = float(np.sqrt(wgt) * np.sqrt(pb.h / T))
        if device is not None and gain != device.gain:
            device.gain = gain  # the same motion with the actuation of the new device (no step has a gap)
            assert sol is not None
            x0, xs, us = warm_start_from_solution(pb, sol, bound=(idx, limit), same_dynamics=False, a0=sol.a[0])
            pb.problem.x0 = x0  # τ₀ of the fixed initial node, for the new device
            for d in pb.problem.runningDatas:
                d.cache = d.nominal = None  # each step's first Newton guess: its intended root (v_guess)

        def stage_progress(row, j=j):
            row = dict(row, stage=j + 1, stages=total)
            history.append(row)
            if progress is not None:
                progress(row)

        sol = solve_tracking_problem(pb, progress=stage_progress, xs_init=xs, us_init=us)
        wall += sol.solve_time_s
        cpu += float(sol.diagnostics.get("solve_cpu_s", 0.0))
        stage_log.append(dict(_stage_summary(sol, "barrier", wgt, idx, limit),
                              **({"device_gain": gain} if device is not None else {})))
        xs = [np.concatenate([q, v, t]) for q, v, t in zip(sol.q, sol.v, sol.tau)]
        us = [t.copy() for t in sol.tau[1:]]
    assert sol is not None
    sol = replace(sol, solve_time_s=wall, history=history, diagnostics=dict(sol.diagnostics, solve_cpu_s=cpu))
    met = compute_ocp_metrics(sol)
    res = _prediction_figures(sol, tracking, change, device, idx, limit, peak_id, lock, strike)
    res["prediction"]["solve_time_s"] = wall
    res["prediction"]["solve_cpu_s"] = cpu
    res["ocp"] = met
    res["prediction"]["stages"] = stage_log
    res["info"] = {"solver": "crocoddyl FDDP", "stages": len(stage_log),
                   "bound_weights": [w for w, _ in stages] if idx is not None else [],
                   "device_gains": [g for _, g in stages] if device is not None else [],
                   "message": sol.message, "source": ref.source, "change": change.source,
                   "weights": w, "options": opts,
                   "bound_method": "quadratic barrier on the control, weight continuation from the tracking solution",
                   "axes": "ground: x antero-posterior, y vertical, z medio-lateral"}
    res["solution"] = sol
    res["tracking"] = tracking
    if out is not None:
        write_prediction_results(res, out)
    return res


def _stage_schedule(weights: tuple, ramp_device: bool, gains: tuple,
                    ramp_weight: float = DEVICE_RAMP_WEIGHT) -> list:
    """The solver's stages ``[(barrier weight, device gain), ...]``.

    Without a device ramp every stage has gain 1. With one (a bound and an orthosis), the bound's continuation
    runs first without the device's torque (gain ``gains[0]``) up to the weight ``ramp_weight``, the gain is then
    raised through ``gains[1:]`` at that weight, and the continuation goes on at gain 1.
    """
    if not ramp_device:
        return [(float(w), 1.0) for w in weights]
    if not gains or float(gains[-1]) != 1.0:
        raise ConfigError(f"device_gains {gains}: the continuation must end at the device as specified (gain 1)")
    low = [float(w) for w in weights if w <= ramp_weight]
    high = [float(w) for w in weights if w > ramp_weight]
    at = low[-1] if low else float(weights[0])
    return ([(w, float(gains[0])) for w in low] + [(at, float(g)) for g in gains[1:]] + [(w, 1.0) for w in high])


def _stage_summary(sol: OCPSolution, kind: str, weight: float, idx, limit: float) -> dict:
    """One stage of the bound's solve: where the solver stopped (cost, FDDP's ``stop``, last step, bound peak)."""
    last = sol.history[-1] if sol.history else {}
    row = {"kind": kind, "weight": float(weight), "iterations": int(sol.iterations), "converged": bool(sol.converged),
           "cost": float(sol.diagnostics["cost"]), "max_gap": float(sol.diagnostics["ffeas"]),
           "stop": float(last.get("stop", float("nan"))), "step": float(last.get("step", float("nan"))),
           "solve_time_s": float(sol.solve_time_s)}
    if idx is not None:
        row["bounded_peak_torque_Nm"] = float(np.abs(sol.tau[1:, idx]).max())
        row["bound_Nm"] = float(limit)
    return row


def _prediction_figures(sol, tracking, change, device, idx, limit, peak_id, lock, strike) -> dict:
    pb = sol.problem
    eng = pb.engine
    names = list(eng.coordinate_names)
    orth = change.orthosis
    knee_joint = orth.knee if orth is not None else (names[idx].rsplit("_", 1)[0] if idx is not None else "knee_r")
    axis = orth.axis if orth is not None else (names[idx][-1] if idx is not None and names[idx][-2] == "r" else "z")
    kc = names.index(f"{knee_joint}_r{axis}") if f"{knee_joint}_r{axis}" in names else None
    th_p = _flexion(eng, sol.q, knee_joint, axis)
    th_t = _flexion(tracking.problem.engine, tracking.q, knee_joint, axis)
    dtau = sol.tau - tracking.tau
    base = set(np.asarray(eng.base_indices).tolist())
    other = {}
    for j, sl in eng.joint_groups.items():
        ii = [i for i in np.arange(eng.nv)[sl] if i not in base and i != kc]
        if ii:
            other[j] = float(np.sqrt(np.mean(np.sum(dtau[:, ii] ** 2, axis=1))))
    pred = {"knee_coordinate": names[kc] if kc is not None else None,
            "knee_peak_torque_Nm": float(np.abs(sol.tau[:, kc]).max()) if kc is not None else None,
            "tracking_knee_peak_torque_Nm": float(np.abs(tracking.tau[:, kc]).max()) if kc is not None else None,
            "knee_angle_rms_change_deg": float(np.sqrt(np.mean((th_p - th_t) ** 2)) / _DEG),
            "knee_angle_max_change_deg": float(np.abs(th_p - th_t).max() / _DEG),
            "other_joint_torque_rms_change_Nm": other,
            "converged": bool(sol.converged), "iterations": int(sol.iterations),
            "max_gap": float(sol.diagnostics["ffeas"]), "cost": float(sol.diagnostics["cost"]),
            "newton_failures": int(sol.diagnostics.get("newton_failures", 0)),
            "cost_history": [float(r["cost"]) for r in sol.history],
            "tracking_factor": change.tracking_factor, "grf_factor": change.grf_factor}
    feasible = bool(sol.success and sol.diagnostics["cost"] < 1e29 and sol.diagnostics["ffeas"] <= 1e-6)
    if idx is not None:
        viol = float(max(0.0, np.abs(sol.tau[1:, idx]).max() - limit))
        pred.update({"bound_coordinate": names[idx], "bound_Nm": limit, "id_peak_torque_Nm": peak_id,
                     "bound_violation_Nm": viol,
                     "bounded_peak_torque_Nm": float(np.abs(sol.tau[1:, idx]).max()),
                     "initial_node_torque_Nm": float(sol.tau[0, idx]),
                     "bound_respected": bool(viol <= 0.01 * limit)})
    pred["feasible"] = feasible
    dev = None
    if device is not None:
        st = [device.state(q, v) for q, v in zip(sol.q, sol.v)]
        dev = {k: np.array([s[k] for s in st]) for k in st[0]}
        en = device_energy(sol.time, dev["theta"], dev["theta_dot"], dev["fn"], orth, lock)
        pred.update({"orthosis_peak_torque_Nm": float(np.abs(dev["torque"]).max()),
                     "orthosis_peak_power_W": float(np.abs(dev["power"]).max()),
                     "orthosis_energy": en, "orthosis_lock_angle_deg": lock / _DEG,
                     "orthosis_lock_from_strike_s": strike if np.isfinite(strike) else None,
                     "orthosis_mass_kg": orth.mass_kg,
                     "orthosis": {k: getattr(orth, k) for k in orth.__dataclass_fields__}})
    else:
        pred["orthosis_peak_torque_Nm"] = None
    return {"prediction": pred, "device": dev, "knee_angle": {"predicted": th_p, "tracking": th_t,
                                                              "measured": _flexion(eng, pb.reference.q, knee_joint,
                                                                                   axis)}}


def predict_from_folder(reference, change, /, *, contact=None, out=None, options: OCPOptions = OCPOptions(),
                        weights: OCPWeights = OCPWeights(), progress=None, t0=None, t1=None) -> dict:
    """``biodyn predict``: the tracking OCP of the ``biodyn id`` folder ``reference``, then the change file's.

    Parameters
    ----------
    reference : path
        Output folder of ``biodyn id --model 18seg`` (as ``biodyn ocp-track``).
    change : path
        The change file (:func:`read_change_toml`).
    contact : path, keyword-only, optional
        A contact model TOML; default :func:`~biodyn.simulation.ocp.default_contact_model` (as ``ocp-track``).
    out : path, keyword-only, optional
        ``OUT/tracking`` (the tracking solution), ``OUT/results.json``, ``prediction_arrays.npz``, ``report.html``.
    options, weights, progress, t0, t1
        As for :func:`biodyn.simulation.ocp.track_gait_cycle`.
    """
    ch = read_change_toml(change)
    ref = read_contact_reference(reference)
    model = read_contact_model_toml(contact) if contact is not None else default_contact_model(ref)
    track = track_gait_cycle(ref, model, out=None if out is None else Path(out) / "tracking", t0=t0, t1=t1,
                             weights=weights, options=options,
                             progress=None if progress is None else (lambda r: progress(dict(r, stage=0, stages=0))))
    res = predict_gait_cycle(ref, model, ch, tracking=track["solution"], weights=weights, options=options,
                             progress=progress)
    res["tracking_ocp"] = track["ocp"]
    if out is not None:
        write_prediction_results(res, out)
    return res


def write_prediction_results(res: dict, out, /) -> Path:
    """``OUT/results.json``, ``OUT/prediction_arrays.npz`` and ``OUT/report.html`` of a prediction; returns OUT."""
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    sol, trk = res["solution"], res["tracking"]
    pb = sol.problem
    names = np.array(pb.engine.coordinate_names)
    js = {k: res[k] for k in ("prediction", "ocp", "info") if k in res}
    if "tracking_ocp" in res:
        js["tracking_ocp"] = res["tracking_ocp"]
    write_json(folder / "results.json", js)
    arrays = {"time": sol.time, "q": sol.q, "v": sol.v, "tau": sol.tau, "q_tracking": trk.q, "tau_tracking": trk.tau,
              "q_ref": pb.reference.q, "coordinate_names": names,
              "knee_angle_predicted": res["knee_angle"]["predicted"],
              "knee_angle_tracking": res["knee_angle"]["tracking"],
              "knee_angle_measured": res["knee_angle"]["measured"]}
    for s in pb.feet:
        arrays[f"grf_{s}"] = sol.grf[s]
    if res.get("device") is not None:
        for k, v in res["device"].items():
            arrays[f"device_{k}"] = v
    np.savez_compressed(folder / "prediction_arrays.npz", **arrays)
    _write_report(folder / "report.html", res)
    return folder


def _write_report(path: Path, res: dict) -> None:
    sol, trk = res["solution"], res["tracking"]
    pb = sol.problem
    eng = pb.engine
    t = sol.time
    pr = res["prediction"]
    joints = [j for j in ("hip_r", "knee_r", "ankle_r", "hip_l", "knee_l", "ankle_l") if j in eng.joint_groups]
    fig = Figure(figsize=(11, 6), layout="constrained")
    axes = fig.subplots(2, 3).ravel()
    for ax, j in zip(axes, joints):
        ax.plot(t, _flexion(eng, pb.reference.q, j) / _DEG, "k:", label="measured")
        ax.plot(t, _flexion(trk.problem.engine, trk.q, j) / _DEG, color="0.5", label="tracking")
        ax.plot(t, _flexion(eng, sol.q, j) / _DEG, "C3", label="predicted")
        ax.set_title(f"{j} (twist about z)")
        ax.set_xlabel("time [s]")
        ax.set_ylabel("angle [deg]")
    axes[0].legend(fontsize=8)
    figs = [fig]
    caps = ["Joint angles: measured, tracking solution, prediction (twist angle about the joint's z axis)."]
    fig2 = Figure(figsize=(11, 3.5), layout="constrained")
    a1, a2 = fig2.subplots(1, 2)
    names = list(eng.coordinate_names)
    kc = pr.get("knee_coordinate")
    if kc is not None:
        i = names.index(kc)
        a1.plot(t, trk.tau[:, i], color="0.5", label="tracking")
        a1.plot(t, sol.tau[:, i], "C3", label="predicted (body)")
        if "bound_Nm" in pr:
            for s in (-1, 1):
                a1.axhline(s * pr["bound_Nm"], color="C1", ls="--", lw=0.8)
    dev = res.get("device")
    if dev is not None:
        a1.plot(t, dev["torque"], "C0", label="orthosis")
        a2.plot(t, dev["power"], "C0")
    else:
        a2.text(0.5, 0.5, "no device", ha="center", va="center", transform=a2.transAxes)
    a1.set_title(f"{kc} torque")
    a1.set_xlabel("time [s]")
    a1.set_ylabel("torque [N·m]")
    a1.legend(fontsize=8)
    a2.set_title("orthosis power (T·θ̇)")
    a2.set_xlabel("time [s]")
    a2.set_ylabel("power [W]")
    figs.append(fig2)
    caps.append("Knee torque (body and device; dashed: the bound) and the device's power.")
    fig3 = Figure(figsize=(11, 6), layout="constrained")
    axes3 = fig3.subplots(2, 3).ravel()
    for ax, j in zip(axes3, joints):
        i = names.index(f"{j}_rz")
        ax.plot(t, trk.tau[:, i], color="0.5", label="tracking")
        ax.plot(t, sol.tau[:, i], "C3", label="predicted")
        ax.set_title(f"{j}_rz torque")
        ax.set_xlabel("time [s]")
        ax.set_ylabel("torque [N·m]")
    axes3[0].legend(fontsize=8)
    figs.append(fig3)
    caps.append("Joint torques (flexion axis) of the tracking solution and of the prediction.")
    rows = [[k, v] for k, v in pr.items() if isinstance(v, (int, float)) and not isinstance(v, bool)]
    rows += [[k, str(v)] for k, v in pr.items() if isinstance(v, bool)]
    other = pr["other_joint_torque_rms_change_Nm"]
    body = table_html(rows, header=["quantity", "value"])
    body += "<p>RMS change of the other joints' torques (all three axes, prediction − tracking) [N·m]:</p>"
    body += table_html([[j, v] for j, v in other.items()], header=["joint", "RMS change [N·m]"])
    if "orthosis_energy" in pr:
        body += "<p>Device energy over the cycle [J] (closure: the quadrature error of the balance):</p>"
        body += table_html([[k, v] for k, v in pr["orthosis_energy"].items()], header=["term", "value"])
    write_report(path, title="biodyn predict", sections=[
        Section("Summary", body), Section("Joint angles", "", figs[:1], caps[:1]),
        Section("Knee torque and device", "", figs[1:2], caps[1:2]),
        Section("Other joints' torques", "", figs[2:], caps[2:])],
        intro_html=f"<p>{res['info']['message']}; change file {res['info']['change']}.</p>")
