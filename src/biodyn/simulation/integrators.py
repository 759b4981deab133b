"""Fixed-step integrators on the configuration manifold: implicit trapezoidal rule (Newton), semi-implicit Euler, RK4.

The state is ``(q, v)``: ``q`` (nq,) moves with ``integrate``/``difference`` (free-flyer root, quaternions), ``v`` (nv,)
is a vector with ``dv/dt = a``. The right-hand side ``a = FD(q, v, tau(t, q, v))`` comes from a drive
(:mod:`biodyn.simulation.drives`). Runs never blow up: a tracking-error threshold or a NaN/Inf stops the run and the
result keeps what was computed until then.
"""
from __future__ import annotations

import time as _time
from dataclasses import dataclass, field

import numpy as np

from biodyn.engines import as_engine
from biodyn.errors import ConfigError, ShapeError
from biodyn.results import Result
from biodyn.simulation.drives import coordinate_segments
from biodyn.simulation.reference import ReferenceSamples

__all__ = ["METHODS", "NewtonOptions", "DivergenceCriterion", "SimulationResult", "simulate",
           "closed_loop_jacobian_from_derivatives"]

METHODS = ("trapezoidal", "semi-implicit-euler", "rk4")


@dataclass(frozen=True)
class NewtonOptions:
    """Newton iteration of the implicit trapezoidal rule.

    Attributes
    ----------
    tol : float
        Convergence when ``max|Δv| ≤ tol (1 + max|v|)`` [m/s, rad/s].
    max_iter : int
        Iterations per attempt; a step that does not converge is retried once with a fresh Jacobian.
    reuse : bool
        Modified Newton: keep the factorized Jacobian across steps (see :func:`simulate`, Notes).
    max_age : int
        Steps after which a reused Jacobian is refreshed anyway.
    slow_ratio : float
        Refresh the Jacobian when the contraction ``|Δv_k| / |Δv_{k-1}|`` exceeds this.
    damped_max_iter : int
        Iterations of the damped Newton method that takes over a step the modified Newton iteration did not solve
        (see :func:`simulate`, Notes), per predictor.
    max_halvings : int
        Halvings of a step whose implicit equation the damped Newton method does not solve either: the step is
        retried as 2, 4, …, ``2**max_halvings`` sub-steps; beyond, the run stops (``completed`` False).
    """

    tol: float = 1e-10
    max_iter: int = 8
    reuse: bool = True
    max_age: int = 200
    slow_ratio: float = 0.25
    damped_max_iter: int = 40
    max_halvings: int = 6

    def __post_init__(self):
        if not (self.tol > 0 and np.isfinite(self.tol)):
            raise ConfigError(f"NewtonOptions.tol must be a positive number; got {self.tol}")
        for k in ("max_iter", "damped_max_iter"):
            if not (isinstance(getattr(self, k), int) and getattr(self, k) >= 1):
                raise ConfigError(f"NewtonOptions.{k} must be an integer >= 1; got {getattr(self, k)!r}")
        if not (isinstance(self.max_halvings, int) and 0 <= self.max_halvings <= 20):
            raise ConfigError(f"NewtonOptions.max_halvings must be an integer in [0, 20]; got {self.max_halvings!r}")


@dataclass(frozen=True)
class DivergenceCriterion:
    """When a tracking run is declared diverged.

    Attributes
    ----------
    translation_m : float
        Threshold on ``|e_i|`` of a translational coordinate [m].
    rotation_rad : float
        Threshold on ``|e_i|`` of a rotational coordinate [rad].
    """

    translation_m: float = 0.1
    rotation_rad: float = 0.5


@dataclass(frozen=True)
class SimulationResult(Result):
    """A forward simulation on a fixed grid (possibly stopped early).

    Attributes
    ----------
    method, drive : str
    dt_s : float
    time : (K,) ndarray [s]
        Instants reached (K − 1 steps completed).
    q : (K, nq) ndarray
    v, a, tau, error : (K, nv) ndarray
        Velocity, acceleration, actuation [N, N·m] and tracking error ``difference(q, q_ref)`` at each instant.
    completed : bool
        True when the whole requested span was simulated.
    diverged_at_s : float or None
        Time at which the tracking error crossed the threshold or the state became non-finite.
    diverged_coordinate : str or None
        ``"<segment>: <coordinate name>"`` where the threshold was crossed (or the first non-finite coordinate).
    wall_time_s : float
        Wall-clock time of the integration loop.
    """

    method: str = ""
    drive: str = ""
    dt_s: float = 0.0
    time: np.ndarray = field(default_factory=lambda: np.zeros(0))
    q: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    v: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    a: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    tau: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    error: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    completed: bool = False
    diverged_at_s: float | None = None
    diverged_coordinate: str | None = None
    wall_time_s: float = 0.0


def closed_loop_jacobian_from_derivatives(ops, q, v, a_cmd, dacmd_dq, dacmd_dv, /):
    """Jacobians (∂a/∂q, ∂a/∂v) of ``a = FD(q, v, ID(q, v, a_cmd(q, v)))`` from the ABA and RNEA derivatives.

    ``∂a/∂x = ∂ABA/∂x + M⁻¹ (∂RNEA/∂x + M ∂a_cmd/∂x)``. For an exact model ``∂ABA/∂x = −M⁻¹ ∂RNEA/∂x`` and this
    collapses to ``∂a_cmd/∂x`` — for the computed-torque drive (−c_p ∂difference/∂q ≈ −c_p I, −c_d I), the
    structured Jacobian :func:`simulate` uses. The function exists to check that identity.

    Parameters
    ----------
    dacmd_dq, dacmd_dv : (nv, nv) ndarray
        Derivatives of the commanded acceleration.

    Returns
    -------
    da_dq, da_dv : (nv, nv) ndarray
    """
    tau = ops.id(q, v, a_cmd)
    aq, av, minv = ops.aba_derivatives(q, v, tau)
    rq, rv, mass = ops.rnea_derivatives(q, v, a_cmd)
    return aq + minv @ (rq + mass @ dacmd_dq), av + minv @ (rv + mass @ dacmd_dv)


class _Recorder:
    """Preallocated trajectory arrays."""

    def __init__(self, n, nq, nv):
        self.q = np.full((n, nq), np.nan)
        self.v = np.full((n, nv), np.nan)
        self.a = np.full((n, nv), np.nan)
        self.tau = np.full((n, nv), np.nan)
        self.e = np.full((n, nv), np.nan)


def simulate(engine, reference, drive, /, *, method: str = "trapezoidal", dt: float, t_end: float | None = None,
             q0: np.ndarray | None = None, v0: np.ndarray | None = None,
             divergence: DivergenceCriterion = DivergenceCriterion(), newton: NewtonOptions = NewtonOptions(),
             progress=None) -> SimulationResult:
    """Integrate ``a = FD(q, v, tau_drive(t, q, v))`` on a fixed grid from the reference's first instant.

    Parameters
    ----------
    engine : Engine
        Any engine of the protocol (Pinocchio fast paths when it wraps a ``pinocchio.Model``).
    reference : TrackingReference or ReferenceSamples
        The motion to track; sampled at ``t0 + k dt`` (and ``t0 + (k + ½) dt`` for RK4). A
        :class:`ReferenceSamples` must already be on that grid.
    drive : OpenLoopDrive, PDDrive or ComputedTorqueDrive
    method : {"trapezoidal", "semi-implicit-euler", "rk4"}
    dt : float [s]
    t_end : float [s], optional
        Default: the end of the reference.
    q0, v0 : optional
        Initial state; default the reference at ``t0``.
    divergence : DivergenceCriterion
    newton : NewtonOptions
    progress : callable, optional
        ``progress(steps_done, n_steps)``, called every few steps (a progress bar,
        :func:`biodyn.progress.progress_counter`); default none.

    Returns
    -------
    SimulationResult
        Never raises on divergence: ``completed`` is False and ``diverged_at_s``/``diverged_coordinate`` say when
        and where.

    Notes
    -----
    *Implicit trapezoidal rule* (Cuadrado et al. 2014, Sec. III), unknown ``v₁ = v_{n+1}``::

        q₁ = integrate(q_n, h/2 (v_n + v₁)),   R(v₁) = v₁ − v_n − h/2 (a_n + f(t_{n+1}, q₁, v₁)) = 0

    solved by Newton from the Adams–Bashforth-2 predictor. Jacobian ``J = I − h/2 ∂f/∂v − h²/4 ∂f/∂q``
    (``∂q₁/∂v₁ ≈ h/2 I``):

    * computed-torque drive (closed loop): ``∂f/∂q = −c_p I``, ``∂f/∂v = −c_d I`` exactly for an exact model
      (:func:`closed_loop_jacobian_from_derivatives`), so ``J`` is the scalar ``1 + c_d h/2 + c_p h²/4`` — no
      factorization at all;
    * a drive whose ``rhs`` has ``jacobian(k, q, v) -> (∂f/∂q, ∂f/∂v)`` (the contact-tracking QP controller of
      :mod:`biodyn.simulation.contact_tracking`): that Jacobian, with the same reuse rules as below;
    * other drives: ``∂f/∂x = ∂ABA/∂x − M⁻¹ G_x`` from ``computeABADerivatives`` (M⁻¹ comes with it) and the drive's
      feedback gains ``G_q = diag(K_p)``, ``G_v = diag(K_d)``; ``J⁻¹`` is formed once and applied as a matrix-vector
      product. *Reuse* (modified Newton): ``J⁻¹`` is kept across steps and refreshed only when an iteration
      contracts by less than ``slow_ratio``, a step needs more than 3 iterations or fails, or after ``max_age`` steps.

    *Semi-implicit Euler*: ``v_{n+1} = v_n + h f(t_n, q_n, v_n)``, ``q_{n+1} = integrate(q_n, h v_{n+1})``.
    *RK4*: classical RK4 in the tangent chart at ``q_n`` (RKMK): stage displacements ``δ`` with
    ``dδ/dt = J_exp(δ)⁻¹ v`` (by a central difference of ``difference``), ``q_{n+1} = integrate(q_n, δ)``.
    """
    if method not in METHODS:
        raise ConfigError(f"method must be one of {METHODS}; got {method!r}")
    if not (dt > 0 and np.isfinite(dt)):
        raise ConfigError(f"dt must be a positive number of seconds; got {dt}")
    engine = as_engine(engine)
    ops = engine.ops()
    sub = 2 if method == "rk4" else 1
    ref = _reference_on_grid(reference, dt, t_end, sub)
    n_steps = (len(ref) - 1) // sub
    if n_steps < 1:
        raise ConfigError(f"the span is shorter than one step dt = {dt} s")
    q = np.array(ref.q[0] if q0 is None else q0, dtype=float)
    v = np.array(ref.v[0] if v0 is None else v0, dtype=float)
    if q.shape != (ops.nq,) or v.shape != (ops.nv,):
        raise ShapeError(f"q0 must be (nq,)=({ops.nq},) and v0 (nv,)=({ops.nv},); got {q.shape}, {v.shape}")
    segs, trans = coordinate_segments(engine)
    inv_thr = np.where(trans, 1.0 / divergence.translation_m, 1.0 / divergence.rotation_rad)
    rhs = drive.make_rhs(ops, ref)
    rec = _Recorder(n_steps + 1, ops.nq, ops.nv)
    stepper = {"trapezoidal": _run_trapezoidal, "semi-implicit-euler": _run_semi_implicit, "rk4": _run_rk4}[method]
    extra = {"refine": _refiner(ops, drive, reference, ref)} if method == "trapezoidal" else {}
    t0 = _time.perf_counter()
    k_last, stats = stepper(ops, rhs, drive, rec, q, v, float(dt), n_steps, inv_thr, newton, progress, **extra)
    wall = _time.perf_counter() - t0
    n_ok = k_last + 1
    times = ref.time[::sub][:n_ok]
    completed = k_last == n_steps and bool(np.all(np.isfinite(rec.q[n_steps])))
    div_t = div_c = None
    if not completed:
        e = rec.e[n_ok] if n_ok < rec.e.shape[0] else rec.e[-1]
        bad = ~np.isfinite(e)
        i = int(np.argmax(bad)) if bad.any() else int(np.argmax(np.abs(e) * inv_thr))
        names = tuple(getattr(engine, "coordinate_names", ())) or tuple(f"v{j}" for j in range(ops.nv))
        div_t = float(ref.time[::sub][min(n_ok, n_steps)])
        div_c = f"{segs[i]}: {names[i]}"
    why = ""
    if not completed and "unsolved_step_at" in stats:
        why = (f"; the implicit step to t={div_t:.4f} s has no solution the damped Newton method finds, down to "
               f"dt/{2 ** newton.max_halvings:d}")
        div_c = None
    msg = (f"{method}/{drive.name} dt={dt:g} s: " + ("completed" if completed else
                                                       f"stopped at t={div_t:.4f} s ({div_c or 'Newton'}){why}"))
    return SimulationResult(
        success=completed, message=msg, diagnostics=stats, method=method, drive=drive.name, dt_s=float(dt),
        time=times.copy(), q=rec.q[:n_ok].copy(), v=rec.v[:n_ok].copy(), a=rec.a[:n_ok].copy(),
        tau=rec.tau[:n_ok].copy(), error=rec.e[:n_ok].copy(), completed=completed, diverged_at_s=div_t,
        diverged_coordinate=div_c, wall_time_s=wall)


def _refiner(ops, drive, reference, ref):
    """``refine(k, n)``: the drive's right-hand side on ``n`` equal sub-intervals of ``[t_k, t_{k+1}]``.

    The reference there is the spline's own samples (a :class:`TrackingReference`) or, for
    :class:`ReferenceSamples`, interpolated between the grid samples ``k`` and ``k + 1`` (``q`` along
    ``integrate(q_k, s difference(q_k, q_{k+1}))``, ``v``, ``a`` and ``tau`` linearly). A drive's ``stats`` dict,
    reset by ``make_rhs``, is restored so that the sub-steps' counts add to the run's.
    """
    def refine(k, n):
        s = np.arange(n + 1) / n
        t = ref.time[k] + s * (ref.time[k + 1] - ref.time[k])
        if isinstance(reference, ReferenceSamples):
            q0, q1 = ref.q[k], ref.q[k + 1]
            dq = ops.difference(q0, q1)
            Q = np.array([q0] + [ops.integrate(q0, si * dq) for si in s[1:-1]] + [q1])

            def lin(X):
                return X[k][None, :] * (1.0 - s)[:, None] + X[k + 1][None, :] * s[:, None]

            sub = ReferenceSamples(t, Q, lin(ref.v), lin(ref.a), lin(ref.tau))
        else:
            sub = reference.sample(t)
        stats = getattr(drive, "stats", None)
        saved = dict(stats) if isinstance(stats, dict) else None
        f = drive.make_rhs(ops, sub)
        if saved is not None:
            stats.update(saved)
        return f

    return refine


def _reference_on_grid(reference, dt, t_end, sub) -> ReferenceSamples:
    if isinstance(reference, ReferenceSamples):
        t = reference.time
        h = dt / sub
        if len(t) < 2 or not np.allclose(np.diff(t), h, rtol=1e-9, atol=1e-12):
            raise ShapeError(f"ReferenceSamples must be on the integration grid of spacing dt/{sub} = {h:g} s; "
                             f"pass a TrackingReference to have it resampled")
        if t_end is not None:
            n = int(np.floor((t_end - t[0]) / h + 1e-9)) + 1
            t_slice = slice(0, min(n, len(t)))
            return ReferenceSamples(*(getattr(reference, f)[t_slice] for f in ("time", "q", "v", "a", "tau")))
        return reference
    lo, hi = reference.t_span
    hi = hi if t_end is None else min(hi, float(t_end))
    n_steps = int(np.floor((hi - lo) / dt + 1e-9))
    return reference.sample(lo + np.arange(n_steps * sub + 1) * (dt / sub))


_CHECK_EVERY = 8  # steps between divergence checks; the first offending step is then located exactly


def _first_bad(E, lo, hi, inv_thr):
    """Index of the first row of E[lo:hi] beyond the threshold (or non-finite), or -1."""
    bad = ~(np.abs(E[lo:hi]) * inv_thr <= 1.0).all(axis=1)
    return lo + int(np.argmax(bad)) if bad.any() else -1


def _run_semi_implicit(ops, rhs, drive, rec, q, v, h, n_steps, inv_thr, newton, progress=None):
    integrate = ops.integrate
    Q, V, A, T, E = rec.q, rec.v, rec.a, rec.tau, rec.e
    Q[0], V[0] = q, v
    checked = 0
    for k in range(n_steps + 1):
        a, tau, e = rhs(k, q, v)
        A[k], T[k], E[k] = a, tau, e
        if k - checked >= _CHECK_EVERY or k == n_steps:
            bad = _first_bad(E, checked, k + 1, inv_thr)
            if bad >= 0:
                return bad - 1, {"rhs_evals": k + 1}
            checked = k + 1
            if progress is not None:
                progress(k, n_steps)
        if k == n_steps:
            break
        v = v + h * a
        q = integrate(q, h * v)
        Q[k + 1], V[k + 1] = q, v
    return n_steps, {"rhs_evals": n_steps + 1}


def _chart_rate(ops, q_base, q_stage, vel):
    """dδ/dt such that d/dt integrate(q_base, δ) = vel at q_stage = integrate(q_base, δ)."""
    s = 1e-5 / max(1.0, float(np.max(np.abs(vel))))
    return (ops.difference(q_base, ops.integrate(q_stage, s * vel))
            - ops.difference(q_base, ops.integrate(q_stage, -s * vel))) / (2 * s)


def _run_rk4(ops, rhs, drive, rec, q, v, h, n_steps, inv_thr, newton, progress=None):
    integrate = ops.integrate
    Q, V, A, T, E = rec.q, rec.v, rec.a, rec.tau, rec.e
    Q[0], V[0] = q, v
    evals = 0
    for k in range(n_steps):
        a1, tau, e = rhs(2 * k, q, v)
        A[k], T[k], E[k] = a1, tau, e
        evals += 4
        if not np.max(np.abs(e) * inv_thr) <= 1.0:
            return k - 1, {"rhs_evals": evals}
        if progress is not None and k % _CHECK_EVERY == 0:
            progress(k, n_steps)
        d1 = v
        v2 = v + 0.5 * h * a1
        q2 = integrate(q, 0.5 * h * d1)
        a2 = rhs(2 * k + 1, q2, v2)[0]
        d2 = _chart_rate(ops, q, q2, v2)
        v3 = v + 0.5 * h * a2
        q3 = integrate(q, 0.5 * h * d2)
        a3 = rhs(2 * k + 1, q3, v3)[0]
        d3 = _chart_rate(ops, q, q3, v3)
        v4 = v + h * a3
        q4 = integrate(q, h * d3)
        a4 = rhs(2 * k + 2, q4, v4)[0]
        d4 = _chart_rate(ops, q, q4, v4)
        q = integrate(q, (h / 6.0) * (d1 + 2 * d2 + 2 * d3 + d4))
        v = v + (h / 6.0) * (a1 + 2 * a2 + 2 * a3 + a4)
        Q[k + 1], V[k + 1] = q, v
    a, tau, e = rhs(2 * n_steps, q, v)
    A[n_steps], T[n_steps], E[n_steps] = a, tau, e
    if not np.max(np.abs(e) * inv_thr) <= 1.0:
        return n_steps - 1, {"rhs_evals": evals + 1}
    if progress is not None:
        progress(n_steps, n_steps)
    return n_steps, {"rhs_evals": evals + 1}


class _NewtonJacobian:
    """``J⁻¹`` of the trapezoidal step: a scalar for a closed-loop drive, else a dense inverse kept across steps."""

    def __init__(self, ops, drive, rhs, h, newton):
        self.ops, self.h, self.newton = ops, h, newton
        self.gains = rhs.gains
        self.jacobian = getattr(rhs, "jacobian", None)  # optional rhs.jacobian(k, q, v) -> (∂f/∂q, ∂f/∂v)
        self.closed_loop = bool(getattr(drive, "closed_loop", False))
        self.scalar = None
        self.inv = None
        self.age = 0
        self.builds = 0
        if self.closed_loop:
            gq, gv = rhs.gains(0)
            cp, cd = float(gq[0]), float(gv[0])
            self.scalar = 1.0 / (1.0 + 0.5 * h * cd + 0.25 * h * h * cp)

    def refresh(self, k, q, v, tau):
        if self.scalar is not None:
            return
        h = self.h
        if self.jacobian is not None:  # the drive knows its closed-loop Jacobian (e.g. contact + QP controller)
            fq, fv = self.jacobian(k, q, v)
        else:
            aq, av, minv = self.ops.aba_derivatives(q, v, tau)
            gq, gv = self.gains(k)
            fq = aq - (minv @ gq if gq.ndim == 2 else minv * gq[None, :])
            fv = av - (minv @ gv if gv.ndim == 2 else minv * gv[None, :])
        jac = np.eye(self.ops.nv) - 0.5 * h * fv - 0.25 * h * h * fq
        self.inv = np.linalg.inv(jac)
        self.age = 0
        self.builds += 1

    def apply(self, r):
        """``J⁻¹ r``."""
        return r * self.scalar if self.scalar is not None else self.inv @ r

    @property
    def needs_build(self):
        return self.scalar is None and (self.inv is None or not self.newton.reuse or self.age >= self.newton.max_age)


class _StepFailed(Exception):
    """The implicit equation of a step has no solution the damped Newton method finds (at the finest sub-step)."""


def _damped_newton(ops, rhs, jac, k1, q, v, a, h, v1, vtol, max_iter, counter):
    """Newton's method with a backtracking line search on ``|R(v₁)|²`` and a fresh Jacobian at every iterate.

    Solves ``R(v₁) = v₁ − v − h/2 (a + f(k1, q₁, v₁)) = 0``, ``q₁ = integrate(q, h/2 (v + v₁))``, from ``v1``.
    A step ``v₁ − s J⁻¹ R`` is taken with the largest ``s ∈ {1, ½, …, 2⁻¹⁰}`` that decreases ``|R|²`` by the
    Armijo factor ``1 − 10⁻⁴ s``. Converged when the full Newton increment satisfies ``max|Δv| ≤ vtol`` (the
    modified iteration's test). Returns ``(q₁, v₁, a₁, τ₁, e₁)`` or None (non-finite, no decrease, no convergence
    in ``max_iter`` iterations).
    """
    integrate, hh = ops.integrate, 0.5 * h
    base = v + hh * a

    def residual(v_try):
        q_try = integrate(q, hh * (v + v_try))
        a_try, tau_try, e_try = rhs(k1, q_try, v_try)
        counter[0] += 1
        return v_try - base - hh * a_try, q_try, a_try, tau_try, e_try

    with np.errstate(all="ignore"):
        try:
            r, q1, a1, tau1, e1 = residual(v1)
            phi = float(r @ r)
            for _ in range(max_iter):
                if not np.isfinite(phi):
                    return None
                jac.refresh(k1, q1, v1, tau1)
                dv = jac.apply(r)
                nrm = float(np.abs(dv).max())
                if not np.isfinite(nrm):
                    return None
                if nrm <= vtol:
                    v1 = v1 - dv
                    return integrate(q, hh * (v + v1)), v1, a1, tau1, e1
                s = 1.0
                while True:
                    trial = residual(v1 - s * dv)
                    phi_t = float(trial[0] @ trial[0])
                    if np.isfinite(phi_t) and phi_t <= (1.0 - 1e-4 * s) * phi:
                        break
                    s *= 0.5
                    if s < 2.0 ** -10:
                        return None  # no descent along the exact Newton direction: a local minimum of |R|²
                v1 = v1 - s * dv
                (r, q1, a1, tau1, e1), phi = trial, phi_t
        except (np.linalg.LinAlgError, FloatingPointError):  # a singular Jacobian at a trial far off
            return None
    return None


def _continued_root(ops, drive, f, k1, q, v, a, h, vtol, newton, counter):
    """The root of the step equation that is connected to ``v₁ = v`` at a vanishing step (step-size homotopy).

    ``R(v₁; s) = v₁ − v − s h/2 (a + f(k1, integrate(q, s h/2 (v + v₁)), v₁))`` is solved for ``s`` rising from 0
    to 1 by increments ``Δs`` (first 1/8, doubled after a solved level, halved after a failed one, down to
    ``2⁻¹²``), each level by :func:`_damped_newton` from the secant prediction ``v + (s'/s) (v₁(s) − v)``
    (``v + s' h a`` from ``s = 0``). It picks, among the several roots a stiff step can have, the one on the branch
    through the current state; returns ``(q₁, v₁, a₁, τ₁, e₁)`` at ``s = 1`` or None when that branch turns back
    before ``s = 1`` (the step is then too large for the rule: :func:`_rescue_step` halves it).
    """
    s, v_s, ds, out = 0.0, v, 0.125, None
    while s < 1.0:
        s_new = min(1.0, s + ds)
        guess = v + h * s_new * a if s == 0.0 else v + (s_new / s) * (v_s - v)
        res = _damped_newton(ops, f, _NewtonJacobian(ops, drive, f, s_new * h, newton), k1, q, v, a, s_new * h,
                             guess, vtol, newton.damped_max_iter, counter)
        if res is None:
            ds *= 0.5
            if ds < 2.0 ** -12:
                return None
            continue
        s, v_s, out, ds = s_new, res[1], res, 2.0 * ds
    return out


def _rescue_step(ops, drive, rhs, refine, k, q, v, a, h, vtol, newton, counter):
    """Solve step ``k`` (``t_k → t_{k+1}``) when the modified Newton iteration failed on it.

    First the root continued from the current state (:func:`_continued_root`) on the whole step; then the step split
    into ``2^m`` equal sub-steps (``m = 1 … max_halvings``), each solved the same way, the drive evaluated on the
    sub-grid (``refine(k, n)``: its right-hand side on ``n`` sub-intervals of ``[t_k, t_{k+1}]``). Returns
    ``(q₁, v₁, n_sub)`` or raises :class:`_StepFailed`.
    """
    for m in range(newton.max_halvings + 1):
        n = 2 ** m
        f, off = (rhs, k) if n == 1 else (refine(k, n), 0)  # the grid's rhs at k + 1, or the sub-grid's at j + 1
        hs = h / n
        qs, vs, as_ = q, v, a
        for j in range(n):
            out = _continued_root(ops, drive, f, off + j + 1, qs, vs, as_, hs, vtol, newton, counter)
            if out is None:
                break
            qs, vs, as_ = out[0], out[1], out[2]
        else:
            return qs, vs, n
    raise _StepFailed(k)


def _run_trapezoidal(ops, rhs, drive, rec, q, v, h, n_steps, inv_thr, newton, progress=None, refine=None):
    integrate = ops.integrate
    Q, V, A, T, E = rec.q, rec.v, rec.a, rec.tau, rec.e
    jac = _NewtonJacobian(ops, drive, rhs, h, newton)
    stats = {"rhs_evals": 1, "newton_max_iter": 0, "newton_failures": 0, "jacobian_builds": 0, "damped_steps": 0,
             "halved_steps": 0, "max_substeps": 1}

    def stop(k_last):
        stats["jacobian_builds"] = jac.builds
        return k_last, stats

    a, tau, e = rhs(0, q, v)
    Q[0], V[0], A[0], T[0], E[0] = q, v, a, tau, e
    if not (np.abs(e) * inv_thr).max() <= 1.0:
        return stop(-1)
    a_prev = a
    tol, max_iter, slow, hh = newton.tol, newton.max_iter, newton.slow_ratio, 0.5 * h
    checked, evals, iters_max, failures = 1, 1, 0, 0
    for k in range(n_steps):
        base = v + hh * a  # R(v1) = v1 − v − h/2 (a + a1) = v1 − base − h/2 a1
        v_pred = v + h * (1.5 * a - 0.5 * a_prev)
        vtol = tol * (1.0 + np.abs(v).max())
        converged = False
        for _attempt in range(2):
            it, scalar = 0, jac.scalar
            try:
                if jac.needs_build:
                    jac.refresh(k + 1, integrate(q, hh * (v + v_pred)), v_pred, tau)
                scalar, v1, prev = jac.scalar, v_pred, np.inf
                for it in range(max_iter):
                    q1 = integrate(q, hh * (v + v1))
                    a1, tau1, e1 = rhs(k + 1, q1, v1)
                    r = v1 - base - hh * a1
                    dv = r * scalar if scalar is not None else jac.inv @ r
                    v1 = v1 - dv
                    nrm = np.abs(dv).max()
                    if not nrm == nrm:  # NaN
                        break
                    if nrm <= vtol:
                        converged = True
                        break
                    if it >= 1 and nrm > slow * prev and scalar is None:
                        jac.refresh(k + 1, q1, v1, tau1)
                    prev = nrm
            except np.linalg.LinAlgError:  # a singular Jacobian at an iterate far off: this attempt failed
                converged = False
            evals += it + 1
            iters_max = max(iters_max, it + 1)
            if converged:
                if it + 1 > 3 and scalar is None:
                    jac.age = newton.max_age  # slow: rebuild before the next step
                break
            failures += 1
            if scalar is not None:
                break
            jac.inv = None
        jac.age += 1
        if converged:
            q1 = integrate(q, hh * (v + v1))
        else:  # the modified iteration failed: damped Newton, then halved steps (see simulate, Notes)
            counter = [0]
            try:
                q1, v1, n_sub = _rescue_step(ops, drive, rhs, refine, k, q, v, a, h, vtol, newton, counter)
            except _StepFailed:
                evals += counter[0]
                stats.update(rhs_evals=evals, newton_max_iter=iters_max, newton_failures=failures,
                             unsolved_step_at=k + 1)
                E[k + 1] = np.nan
                return stop(_first_bad(E, checked, k + 2, inv_thr) - 1)
            a1, tau1, e1 = rhs(k + 1, q1, v1)  # the grid's own right-hand side at the end of the step
            evals += counter[0] + 1
            stats["damped_steps"] += 1
            if n_sub > 1:
                stats["halved_steps"] += 1
                stats["max_substeps"] = max(stats["max_substeps"], n_sub)
            jac.inv = None  # the state moved away from the modified iteration's Jacobian
        stats.update(rhs_evals=evals, newton_max_iter=iters_max, newton_failures=failures)
        a_prev, a, tau, q, v = a, a1, tau1, q1, v1
        Q[k + 1], V[k + 1], A[k + 1], T[k + 1], E[k + 1] = q, v, a, tau, e1
        if k + 2 - checked >= _CHECK_EVERY or k + 1 == n_steps:
            bad = _first_bad(E, checked, k + 2, inv_thr)
            if bad >= 0:
                return stop(bad - 1)
            checked = k + 2
            if progress is not None:
                progress(k + 1, n_steps)
    stats["steps"] = n_steps
    return stop(n_steps)
