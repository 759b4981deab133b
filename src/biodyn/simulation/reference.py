"""Tracking references: B-spline kinematics on the configuration manifold, and the inverse dynamics along them.

A measured trial gives configurations ``q_k`` (N, nq) at the capture rate. Forward-dynamics tracking needs the motion,
its velocity and acceleration, and the inverse-dynamics actuation at every integration instant (and half-instant for
RK4), so the kinematics is approximated by a quintic B-spline, differentiated analytically, and the ID torques are
recomputed *with the simulation model at the integration instants* (Cuadrado et al. 2014, Sec. IV.a). The reference is
then dynamically consistent with the model: ``tau_ref(t) = ID(q_ref(t), v_ref(t), a_ref(t))`` exactly, and a forward
simulation driven by ``tau_ref`` departs from ``q_ref`` only through integration error and instability.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from biodyn.engines import as_engine
from biodyn.errors import ConfigError, ShapeError, TimeAxisError
from biodyn.timeseries import regularize_time

__all__ = ["ReferenceSamples", "TrackingReference", "fit_tracking_reference", "make_trapezoidal_consistent"]


@dataclass(frozen=True)
class ReferenceSamples:
    """The reference motion and its inverse dynamics at given instants.

    Attributes
    ----------
    time : (N,) ndarray [s]
    q : (N, nq) ndarray
        Configurations (free-flyer / spherical parts as in the engine, e.g. quaternions).
    v : (N, nv) ndarray
        Velocities (engine convention, e.g. Pinocchio's body-frame free-flyer velocity).
    a : (N, nv) ndarray
        Accelerations ``dv/dt``.
    tau : (N, nv) ndarray [N, N·m]
        ``ID(q, v, a)``: the 57 actuators of the 18-segment model — 6 at the pelvis (3 forces at the root
        point, 3 moments, in the root frame) and the joint torques (child frame).
    """

    time: np.ndarray
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    tau: np.ndarray

    def __len__(self) -> int:
        return int(self.time.shape[0])


class TrackingReference:
    """Quintic B-spline of a measured motion in the tangent chart at a base configuration.

    ``q(t) = integrate(q_base, δ(t))`` with ``δ(t)`` a vector B-spline (nv channels) fitted to
    ``δ_k = difference(q_base, q_k)``; ``v(t)`` and ``a(t)`` follow from the chain rule (see Notes).
    Build with :func:`fit_tracking_reference`.

    Notes
    -----
    With ``J(δ) = ∂ integrate(q_base, δ)/∂δ`` (the right Jacobian of the exponential, expressed at ``q(t)``)::

        v = J(δ) δ̇,      a = J(δ) δ̈ + (dJ/dt) δ̇,   dJ/dt ≈ [J(δ + s δ̇) - J(δ - s δ̇)] / (2 s)

    ``J(δ) x`` is the engine's :meth:`~biodyn.engines.EngineOps.integrate_jacobian_times` (Pinocchio: the analytic
    ``pinocchio.dIntegrate``; other engines: the central difference of ``difference(q(t), integrate(q_base, δ ± s
    x))``, s = 1e-4, so that the nested difference of ``dJ/dt`` stays ~1e-8 relative). Both are far below the
    tracking errors of interest.
    """

    def __init__(self, engine, q_base: np.ndarray, spline, t_span: tuple[float, float], /):
        self.engine = engine
        self._ops = as_engine(engine).ops()
        self.q_base = np.array(q_base, dtype=float)
        self.spline = spline
        self.t_span = (float(t_span[0]), float(t_span[1]))

    def _jac_times(self, delta, x, s=1e-4):
        """J(δ) x for one δ (nv,) and one x (nv,)."""
        return self._ops.integrate_jacobian_times(self.q_base, delta, x, s=s)

    def sample(self, times, /) -> ReferenceSamples:
        """Evaluate q, v, a and the inverse dynamics ``tau`` at ``times`` (M,) [s]."""
        t = np.asarray(times, dtype=float)
        lo, hi = self.t_span
        tol = 1e-9 * max(1.0, abs(hi))
        if t.ndim != 1 or t.size == 0:
            raise ShapeError(f"times must be a non-empty (M,) array; got shape {t.shape}")
        if t.min() < lo - tol or t.max() > hi + tol:
            raise TimeAxisError(f"reference sampled outside its time span [{lo:.6g}, {hi:.6g}] s: requested "
                                f"[{t.min():.6g}, {t.max():.6g}] s; shorten the simulation or extend the trial")
        d0, d1, d2 = self.spline(t), self.spline(t, 1), self.spline(t, 2)
        ops = self._ops
        nq, nv = ops.nq, ops.nv
        q = np.empty((t.size, nq))
        v = np.empty((t.size, nv))
        a = np.empty((t.size, nv))
        tau = np.empty((t.size, nv))
        s = ops.nested_step  # nested central differences need the larger step
        for i in range(t.size):
            q[i] = ops.integrate(self.q_base, d0[i])
            v[i] = self._jac_times(d0[i], d1[i])
            sc = s / max(1.0, float(np.max(np.abs(d1[i]))))
            djdt = (self._jac_times(d0[i] + sc * d1[i], d1[i]) - self._jac_times(d0[i] - sc * d1[i], d1[i])) / (2 * sc)
            a[i] = self._jac_times(d0[i], d2[i]) + djdt
            tau[i] = ops.id(q[i], v[i], a[i])
        return ReferenceSamples(time=t.copy(), q=q, v=v, a=a, tau=tau)


def fit_tracking_reference(engine, time, q, /, *, knot_spacing_s: float | None = None,
                           q_base: np.ndarray | None = None) -> TrackingReference:
    """Fit the quintic B-spline reference of a measured motion.

    Parameters
    ----------
    engine : Engine
        The simulation model (its ``integrate``/``difference`` define the chart; its ID gives ``tau``).
    time : (N,) ndarray [s]
        Strictly increasing sample times.
    q : (N, nq) ndarray
        Measured (inverse-kinematics) configurations.
    knot_spacing_s : float, optional
        ``None``: interpolating quintic spline (``scipy.interpolate.make_interp_spline``, k = 5) through every
        sample. A value: least-squares quintic B-spline (``make_lsq_spline``) with interior knots every
        ``knot_spacing_s`` seconds — a smoothing approximation as in Cuadrado et al. (2014, Sec. II).
    q_base : (nq,) ndarray, optional
        Base of the tangent chart; default the configuration at mid-trial.

    Returns
    -------
    TrackingReference

    Notes
    -----
    Least squares (``knot_spacing_s`` given): with B-spline basis ``B_j(t)`` of degree 5 on knots ``t_j``,
    the coefficients ``c`` (n_basis, nv) minimise ``Σ_k ‖Σ_j c_j B_j(t_k) - δ_k‖²``, δ_k = difference(q_base, q_k).

    References
    ----------
    Cuadrado J., Lugris U., Pamies-Vila R., Font-Llagunes J.M. (2014), "Forward dynamics for gait analysis as an
    intermediate step to motion prediction", Proc. IEEE/ASME MESA. doi:10.1109/MESA.2014.6935585
    """
    from scipy.interpolate import make_interp_spline, make_lsq_spline

    t = np.asarray(time, dtype=float)
    q = np.asarray(q, dtype=float)
    nq = int(engine.nq)
    if t.ndim != 1 or q.shape != (t.size, nq):
        raise ShapeError(f"q must have shape (N, nq)=({t.size}, {nq}) for engine {getattr(engine, 'name', '?')!r}; "
                         f"got {q.shape} (time {t.shape})")
    if t.size < 8 or not np.all(np.diff(t) > 0) or not np.all(np.isfinite(t)):
        raise TimeAxisError(f"time must be finite, strictly increasing, with at least 8 samples; got {t.size} samples")
    if not np.all(np.isfinite(q)):
        bad = int(np.argwhere(~np.isfinite(q))[0, 0])
        raise ShapeError(f"q contains NaN/Inf at row {bad} (t = {t[bad]:.4f} s); fill gaps before tracking")

    t = regularize_time(t)  # rounded file time stamps (16/17 ms steps at 60 Hz) are timing noise, not data
    ops = as_engine(engine).ops()
    base = q[t.size // 2] if q_base is None else np.asarray(q_base, dtype=float)
    delta = np.array([ops.difference(base, qk) for qk in q])
    if knot_spacing_s is None:
        spline = make_interp_spline(t, delta, k=5)
    else:
        if not knot_spacing_s > 0:
            raise ConfigError(f"knot_spacing_s must be > 0 s; got {knot_spacing_s}")
        n_int = max(1, int(np.floor((t[-1] - t[0]) / knot_spacing_s)) - 1)
        interior = np.linspace(t[0], t[-1], n_int + 2)[1:-1]
        knots = np.r_[[t[0]] * 6, interior, [t[-1]] * 6]
        spline = make_lsq_spline(t, delta, knots, k=5)
    return TrackingReference(engine, base, spline, (t[0], t[-1]))


def make_trapezoidal_consistent(engine, samples: ReferenceSamples, /) -> ReferenceSamples:
    """The reference as an exact solution of the implicit trapezoidal rule on its own grid.

    The B-spline accelerations ``a_k`` are integrated kinematically with the trapezoidal rule from the first
    sample's ``(q_0, v_0)``::

        v_{k+1} = v_k + h/2 (a_k + a_{k+1}),   q_{k+1} = integrate(q_k, h/2 (v_k + v_{k+1}))

    and the ID torques recomputed, ``tau_k = ID(q_k, v_k, a_k)``. Then ``FD(q_k, v_k, tau_k) = a_k`` and the
    trapezoidal rule driven by ``tau`` reproduces ``(q_k, v_k)`` exactly: a forward simulation departs from this
    reference only through round-off, the Newton tolerance and the instability of the motion, not through
    integration error. The kinematics differs from the B-spline by the rule's O(h²) defect (e.g. ~1e-6 rad over a
    gait cycle at h = 1 ms).

    Parameters
    ----------
    engine : Engine
    samples : ReferenceSamples
        On a uniform grid of spacing h (the integration step).

    Returns
    -------
    ReferenceSamples
        Same times and accelerations; trapezoid-consistent ``q``, ``v`` and ``tau``.
    """
    t = samples.time
    h = np.diff(t)
    if len(t) < 2 or not np.allclose(h, h[0], rtol=1e-9, atol=1e-12):
        raise ShapeError("samples must be on a uniform grid (the integration step) to be made trapezoid-consistent")
    dt = float(h[0])
    ops = as_engine(engine).ops()
    q = np.empty_like(samples.q)
    v = np.empty_like(samples.v)
    tau = np.empty_like(samples.tau)
    q[0], v[0] = samples.q[0], samples.v[0]
    a = samples.a
    for k in range(len(t) - 1):
        v[k + 1] = v[k] + 0.5 * dt * (a[k] + a[k + 1])
        q[k + 1] = ops.integrate(q[k], 0.5 * dt * (v[k] + v[k + 1]))
    for k in range(len(t)):
        tau[k] = ops.id(q[k], v[k], a[k])
    return ReferenceSamples(time=t.copy(), q=q, v=v, a=a.copy(), tau=tau)
