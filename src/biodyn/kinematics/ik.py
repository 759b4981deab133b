r"""Global weighted least-squares inverse kinematics from markers, and smoothing of the coordinates.

Inverse kinematics
------------------
For each frame, with visible markers ``m`` (measured ``y_m`` [m], model ``p_m(q)`` on body ``b_m`` at local
position ``l_m``) and weights ``w_m``,

.. math:: \min_q \sum_m w_m \lVert p_m(q) - y_m \rVert^2 .

Levenberg–Marquardt on the tangent space: with the stacked point Jacobian ``J = ∂p/∂v`` (from Pinocchio's world
joint Jacobians, ``J_p = J_lin − [p]× J_ang`` on the support of ``b_m``), ``W = diag(w)`` and residual ``e``,

.. math:: (J^T W J + \lambda\, \mathrm{diag}(J^T W J))\, \delta = -J^T W e,\qquad q \leftarrow q \oplus \delta

(``pin.integrate``; never ``q + δ``). Markers that are NaN in a frame are dropped in that frame. Each frame starts
from the previous solution (warm start); the first from a per-segment Kabsch fit of the markers. The covariance of
``q`` (tangent space) is estimated from the IK residual, :math:`\Sigma_q = (J^T W J)^{-1} \hat\sigma^2` with
:math:`\hat\sigma^2 = e^T W e / (3 M_{vis} - n_v)`.

Smoothing
---------
:func:`smooth_coordinates` maps the configurations to a chart ``d(t) = q_ref ⊖ q(t)`` about the middle frame,
smooths ``d`` (B-spline, SSA or Butterworth, :mod:`biodyn.signal`), differentiates the spline analytically and
maps back: ``q = q_ref ⊕ d``, ``v = J_⊕(d) ḋ``, ``a = J_⊕(d) d̈ + (∂J_⊕/∂d · ḋ) ḋ`` with ``J_⊕`` Pinocchio's
``dIntegrate`` (the directional derivative by a central difference along ``ḋ``), at any output rate.

References
----------
Lu, T.-W., O'Connor, J.J. (1999). Bone position estimation from skin marker co-ordinates using global optimisation
with joint constraints. J. Biomech. 32, 129–134. doi:10.1016/S0021-9290(98)00158-4
Madsen, K., Nielsen, H.B., Tingleff, O. (2004). Methods for Non-Linear Least Squares Problems, 2nd ed., §3.2 (LM).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from biodyn._stats import median
from biodyn.engines import as_engine
from biodyn.errors import ConfigError, ShapeError, UnknownMarkerError
from biodyn.progress import progress_bar
from biodyn.results import Result
from biodyn.signal import filter_butterworth, filter_ssa, fit_bspline
from biodyn.timeseries import TimeSeries, regularize_time

__all__ = ["IKResult", "CoordinateKinematics", "solve_ik", "smooth_coordinates", "marker_table",
           "configuration_labels", "propagate_smoothing_uncertainty"]


def marker_table(marker_set, /) -> dict:
    """Marker name → (body name, local position (3,) [m]) from a mapping or a marker-set object.

    Accepted: ``{name: (body, xyz)}``; or an object with ``markers`` (mapping or sequence) whose entries have
    ``body``/``segment`` and ``position``/``local``/``offset`` attributes (:mod:`biodyn.models.markersets`).
    """
    src = getattr(marker_set, "markers", marker_set)
    out = {}
    items = src.items() if isinstance(src, Mapping) else ((getattr(m, "name"), m) for m in src)
    for name, m in items:
        if isinstance(m, (tuple, list)) and len(m) == 2:
            body, pos = m
        else:
            body = next((getattr(m, k) for k in ("body", "segment") if hasattr(m, k)), None)
            pos = next((getattr(m, k) for k in ("position", "local", "offset", "location") if hasattr(m, k)), None)
            if body is None or pos is None:
                raise ConfigError(f"marker {name!r}: cannot read its body and local position from {m!r}")
        p = np.asarray(pos, float).reshape(3)
        out[str(name)] = (str(body), p)
    return out


def configuration_labels(model, /) -> tuple[str, ...]:
    """Names of the ``nq`` configuration entries of an engine (or ``pinocchio.Model``).

    Free-flyer ``_x,_y,_z,_qx,_qy,_qz,_qw``; spherical ``_qx..._qw``
    (:attr:`~biodyn.engines.Engine.configuration_labels`).
    """
    return as_engine(model).configuration_labels


@dataclass(frozen=True)
class IKResult(Result):
    r"""Result of :func:`solve_ik`.

    Attributes
    ----------
    coordinates : TimeSeries
        ``q`` (N, nq), labels :func:`configuration_labels`.
    marker_names : tuple of str
    marker_errors : (N, M) ndarray
        Distance model–measured marker [m] (NaN where the marker is missing).
    marker_rms_m, marker_max_m : (M,) ndarray
        Per-marker RMS and maximum over the frames [m].
    rms_m, max_m : float
        RMS over all visible marker-frames and the largest error [m].
    sigma_q : (N, nv) ndarray
        Standard uncertainty of ``q`` in the tangent space, from the IK residual (NaN if unobservable).
    covariance : (N, nv, nv) ndarray
        :math:`(J^T W J)^{-1} \hat\sigma^2`.
    iterations : (N,) ndarray of int
    """

    coordinates: TimeSeries | None = None
    marker_names: tuple = ()
    marker_errors: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    marker_rms_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    marker_max_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    rms_m: float = float("nan")
    max_m: float = float("nan")
    sigma_q: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    covariance: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 0)))
    iterations: np.ndarray = field(default_factory=lambda: np.zeros(0, int))

    @property
    def q(self) -> np.ndarray:
        """The solved configurations (N, nq) (``coordinates.values``)."""
        if self.coordinates is None:
            raise AttributeError("IKResult.q: this result has no coordinates (the IK did not run)")
        return self.coordinates.values


def _MarkerKinematics(model, table: dict, names):
    """The engine's marker kinematics (positions, point Jacobians, Hessian term) for ``names`` of ``table``."""
    return as_engine(model).marker_kinematics(table, names)


def _solve_frame(mk, y, w, q, *, max_iter, tol, prior):
    """One frame of the module docstring's least squares.

    Newton steps (exact Hessian ``JᵀWJ + S``) damped Levenberg–Marquardt style, Gauss–Newton's ``JᵀWJ`` where the Newton
    matrix is not positive definite.

    Returns ``(q, iterations, marker errors (M,) [m], J (weighted residual Jacobian, rows 3·M_vis (+ nv prior)),
    cost)``; the iterations stop when the step's largest component is below ``tol`` [rad or m].
    """
    from scipy.linalg import cho_factor, cho_solve

    vis = np.all(np.isfinite(y), axis=1)
    if vis.sum() == 0:
        return q, 0, np.full(len(y), np.nan), None, np.nan
    sw = np.sqrt(w[vis])
    yv = y[vis]
    q_id = mk.neutral()
    sp = np.sqrt(prior)
    has_prior = bool(np.any(prior > 0))

    def evaluate(qq, jac):
        p, Jp, A = mk.positions(qq, jac)
        r = (p[vis] - yv) * sw[:, None]
        e = r.ravel()
        if has_prior:
            e = np.concatenate([e, sp * mk.difference(q_id, qq)])
        if not jac:
            return e, None, None
        Jv = Jp[vis]
        J = (Jv * sw[:, None, None]).reshape(-1, Jv.shape[2])
        if has_prior:
            J = np.vstack([J, sp[:, None] * mk.difference_jacobian(q_id, qq)])
        return e, J, mk.residual_hessian(Jv, A[vis], r * sw[:, None])

    e, J, S = evaluate(q, True)
    cost = float(e @ e)
    eye = np.eye(mk.nv)
    lam = 0.0
    it = 0
    for it in range(1, max_iter + 1):
        G = J.T @ J
        g = J.T @ e
        H = G + S
        try:
            fac = cho_factor(H + lam * eye, check_finite=False)
        except np.linalg.LinAlgError:
            H = G
            lam = max(lam, 1e-12 * float(G.diagonal().max()))
            try:
                fac = cho_factor(H + lam * eye, check_finite=False)
            except np.linalg.LinAlgError:
                break
        step = -cho_solve(fac, g, check_finite=False)
        q_new = mk.integrate(q, step)
        e_new, _, _ = evaluate(q_new, False)
        c_new = float(e_new @ e_new)
        predicted = -2.0 * float(step @ g) - float(step @ H @ step)
        rho = (cost - c_new) / predicted if predicted > 0 else -1.0
        small = float(np.abs(step).max()) < tol
        if rho > 0.0:
            q, cost = q_new, c_new
            lam *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
            e, J, S = evaluate(q, True)
        elif not small:
            lam = 8.0 * max(lam, 1e-6 * float(G.diagonal().max()))
        if small:  # converged (a step below tol that does not lower the cost is round-off)
            break
    p, _, _ = mk.positions(q, False)
    err = np.where(vis, np.linalg.norm(p - y, axis=1), np.nan)
    return q, it, err, J, cost


def _covariance(G, cost, dof):
    """``(JᵀWJ)⁻¹ ê²`` per frame (N, nv, nv), ``ê² = cost / dof``.

    NaN where ``dof <= 0`` or ``JᵀWJ`` is rank-deficient (or the frame was not solved).
    """
    n, nv = G.shape[0], G.shape[1]
    cov = np.full((n, nv, nv), np.nan)
    ok = np.all(np.isfinite(G), axis=(1, 2)) & (dof > 0) & np.isfinite(cost)
    if ok.any():
        idx = np.flatnonzero(ok)
        full = idx[np.linalg.matrix_rank(G[idx]) == nv]
        if full.size:
            cov[full] = np.linalg.inv(G[full]) * (cost[full] / dof[full])[:, None, None]
    return cov


def solve_ik(engine, markers: TimeSeries, marker_set, /, *, weights: Mapping | None = None, q0=None,
             max_iter: int = 50, max_iter_first: int = 200, tol: float = 1e-7,
             min_markers: int = 3, prior_weight: float = 0.0, joint_prior: Mapping | None = None,
             backend: str = "auto", quiet: bool = True) -> IKResult:
    """Weighted least-squares inverse kinematics, frame by frame with warm start (see the module docstring).

    Parameters
    ----------
    engine : PinocchioEngine or pinocchio.Model
    markers : TimeSeries
        ``(N, M, 3)`` [m] in ground, labels = marker names; NaN = missing.
    marker_set : mapping or marker-set object
        Marker → (body, local position); see :func:`marker_table`. Markers of ``markers`` not in the set are
        ignored; markers of the set not measured raise :class:`~biodyn.errors.UnknownMarkerError`.
    weights : mapping, keyword-only
        Marker name → weight (default: the marker set's ``weight``, else 1).
    q0 : (nq,) ndarray, keyword-only
        Start of the first frame (default: neutral, then per-segment Kabsch fits).
    max_iter, max_iter_first : int, keyword-only
        LM iterations per frame (first frame).
    tol : float, keyword-only
        The iterations of a frame end when the largest component of the step is below ``tol`` [rad or m].
    min_markers : int, keyword-only
        Frames with fewer visible markers keep the previous configuration (and NaN uncertainty).
    prior_weight : float, keyword-only
        λ [m²/rad²]: adds ``λ ‖q_j ⊖ identity‖²`` for every non-root joint, so joints the markers do not
        determine (a forefoot with one marker) stay near the neutral stance; 0 = none.
    joint_prior : mapping, keyword-only
        Joint name → λ overriding ``prior_weight`` (e.g. ``{"mtp_r": 1000}``, OpenSim's locked-coordinate task).
    backend : {"auto", "native", "python"}, keyword-only
        ``"auto"``: the native kernel (:mod:`biodyn.engines._native`, the same algorithm in C++, all frames in one call)
        for models it handles (a free-flyer root with spherical joints, no prior on the root), else Python;
        ``"native"`` raises :class:`~biodyn.errors.ConfigError` when the kernel does not apply.
    quiet : bool, keyword-only
        No progress bar (the default for library calls; the CLI shows one unless ``--quiet``; the native path
        needs none).

    Returns
    -------
    IKResult
    """
    engine = as_engine(engine)
    table = marker_table(marker_set)
    if markers.values.ndim != 3 or markers.values.shape[2] != 3:
        raise ShapeError(f"markers must be (N, M, 3), found {markers.values.shape}")
    missing = [nm for nm in table if nm not in markers.labels]
    if missing:
        raise UnknownMarkerError(f"the marker set needs markers the trial does not have: {', '.join(missing)}; "
                                 f"trial markers: {', '.join(markers.labels)}")
    names = tuple(nm for nm in markers.labels if nm in table)
    Y = markers.values[:, [markers.labels.index(nm) for nm in names]]
    default_w = {str(getattr(m, "name", "")): float(m.weight) for m in getattr(marker_set, "markers", ())
                 if hasattr(m, "weight")}
    w = np.array([float((weights or {}).get(nm, default_w.get(nm, 1.0))) for nm in names])
    if np.any(w < 0) or not np.all(np.isfinite(w)):
        raise ConfigError("marker weights must be finite and >= 0")
    mk = engine.marker_kinematics(table, names)
    n, nv = Y.shape[0], engine.nv
    prior = np.zeros(nv)
    groups = list(engine.joint_groups.items())
    for name, cols in groups[1:] if engine.has("free_flyer_base") else groups:  # no prior on a free root
        prior[cols] = float((joint_prior or {}).get(name, prior_weight))
    unknown = sorted(set(joint_prior or {}) - set(engine.joint_groups) - {"universe"})
    if unknown:
        raise ConfigError(f"joint_prior names joints {unknown} that model {engine.name!r} does not have")
    Q = np.empty((n, engine.nq))
    errs = np.full((n, len(names)), np.nan)
    iters = np.zeros(n, int)
    costs = np.full(n, np.nan)
    G = np.full((n, nv, nv), np.nan)
    q = engine.neutral() if q0 is None else np.asarray(q0, float).copy()
    nvis = np.all(np.isfinite(Y), axis=2).sum(axis=1)
    solvable = np.flatnonzero(nvis >= min_markers)
    k0 = int(solvable[0]) if solvable.size else n
    nm = mk.native_model(prior, backend)
    if nm is not None and k0 < n:
        Q[:k0] = q
        q_start = mk.initial_guess(Y[k0], q) if q0 is None else q
        cov = np.full((n, nv, nv), np.nan)
        Q[k0:], iters[k0:], errs[k0:], costs[k0:], cov[k0:] = mk.solve_native(
            nm, Y[k0:], w, prior, q_start, max_iter=max_iter, max_iter_first=max_iter_first, tol=tol,
            min_markers=max(int(min_markers), 1))
    else:
        first = True
        for k in progress_bar(range(n), description="inverse kinematics", quiet=quiet):
            if nvis[k] < min_markers:
                Q[k] = q
                continue
            if first and q0 is None:
                q = mk.initial_guess(Y[k], q)
            q, it, err, J, cost = _solve_frame(mk, Y[k], w, q, max_iter=max_iter_first if first else max_iter,
                                               tol=tol, prior=prior)
            first = False
            Q[k], errs[k], iters[k], costs[k] = q, err, it, cost
            if J is not None:
                G[k] = J.T @ J
        cov = _covariance(G, costs, 3 * nvis + int(np.count_nonzero(prior)) - nv)
    sig = np.sqrt(np.diagonal(cov, axis1=1, axis2=2))
    n_seen = np.isfinite(errs).sum(axis=0)  # a marker never visible: RMS NaN (np.nanmean would warn "empty slice")
    with np.errstate(invalid="ignore"):
        m_rms = np.sqrt(np.where(n_seen > 0, np.nansum(errs**2, axis=0), np.nan) / np.maximum(n_seen, 1))
        m_max = np.nanmax(np.where(np.isfinite(errs), errs, -np.inf), axis=0)
    m_max = np.where(np.isfinite(m_max), m_max, np.nan)
    fin = errs[np.isfinite(errs)]
    ts = TimeSeries(markers.time, Q, labels=engine.configuration_labels, unit="", frame="ground",
                    meta={"kind": "pinocchio configuration", "model": engine.model_name})
    rms = float(np.sqrt(np.mean(fin**2))) if fin.size else float("nan")
    mx = float(fin.max()) if fin.size else float("nan")
    return IKResult(success=bool(fin.size),
                    message=f"IK over {n} frames, {len(names)} markers: RMS {rms * 1000:.1f} mm, "
                    f"max {mx * 1000:.1f} mm", diagnostics={"rms_m": rms, "max_m": mx,
                                                             "mean_iterations": float(iters.mean())},
                    coordinates=ts, marker_names=names, marker_errors=errs, marker_rms_m=m_rms, marker_max_m=m_max,
                    rms_m=rms, max_m=mx, sigma_q=sig, covariance=cov, iterations=iters)


@dataclass(frozen=True)
class CoordinateKinematics:
    """Smoothed configurations and their tangent-space derivatives on one time grid.

    Attributes
    ----------
    time : (N,) ndarray [s]
    q : (N, nq) ndarray
    v, a : (N, nv) ndarray
        Velocity and acceleration (Pinocchio tangent space: free-flyer in the base frame).
    method : str
    settings : dict
    """

    time: np.ndarray
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    method: str
    settings: dict = field(default_factory=dict)


def smooth_coordinates(engine, coordinates: TimeSeries, /, *, method: str = "bspline", rate_hz: float | None = None,
                       smoothing=0.0, cutoff_hz: float = 6.0, ssa_window: int | None = None,
                       ssa_components: int | None = None, ssa_variance: float | None = None,
                       degree: int = 5, trim: int = 0) -> CoordinateKinematics:
    """Smooth configurations in a chart about the middle frame and differentiate analytically.

    Parameters
    ----------
    engine : PinocchioEngine or pinocchio.Model
    coordinates : TimeSeries
        ``q`` (N, nq), e.g. :attr:`IKResult.coordinates`.
    method : {"bspline", "butterworth", "ssa", "none"}, keyword-only
        ``bspline``: smoothing B-spline (``smoothing`` = noise standard deviation of the chart coordinates, 0 =
        interpolation); ``butterworth``: zero-lag low-pass at ``cutoff_hz`` then an interpolating spline;
        ``ssa``: singular spectrum analysis (seed 1) then an interpolating spline; ``none``: interpolating spline.
    rate_hz : float, keyword-only
        Output rate (default: the input rate; resampled on the spline).
    trim : int, keyword-only
        Output samples dropped at each end (filter edge effects).

    Returns
    -------
    CoordinateKinematics
    """
    engine = as_engine(engine)
    ops = engine.ops()
    Q = np.asarray(coordinates.values, float)
    t = coordinates.time
    if Q.ndim != 2 or Q.shape[1] != engine.nq:
        raise ShapeError(f"coordinates must be (N, nq={engine.nq}), found {Q.shape}")
    q_ref = Q[Q.shape[0] // 2].copy()
    D = np.array([ops.difference(q_ref, qk) for qk in Q])
    opts = dict(method=method, smoothing=smoothing, cutoff_hz=cutoff_hz, ssa_window=ssa_window,
                ssa_components=ssa_components, ssa_variance=ssa_variance, degree=degree)
    fit, settings = _fit_chart(D, t, **opts)
    settings["chart"] = "q_ref ⊕ d, q_ref = middle frame"
    t_out = _output_grid(t, rate_hz, trim)
    settings.update(rate_hz=float(1.0 / np.mean(np.diff(t_out))) if t_out.size > 1 else float("nan"), trim=trim)
    d = fit.evaluate(t_out)
    dd = fit.evaluate(t_out, derivative=1)
    ddd = fit.evaluate(t_out, derivative=2)
    n = t_out.size
    q = np.empty((n, engine.nq))
    v = np.empty((n, engine.nv))
    a = np.empty((n, engine.nv))
    for k in range(n):
        q[k] = ops.integrate(q_ref, d[k])
        Jk = ops.integrate_jacobian(q_ref, d[k])
        h = 1e-6 / max(1.0, float(np.linalg.norm(dd[k])))
        dJ = (ops.integrate_jacobian(q_ref, d[k] + h * dd[k])
              - ops.integrate_jacobian(q_ref, d[k] - h * dd[k])) / (2 * h)
        v[k] = Jk @ dd[k]
        a[k] = Jk @ ddd[k] + dJ @ dd[k]
    return CoordinateKinematics(time=t_out, q=q, v=v, a=a, method=method, settings=settings)


def _fit_chart(D, t, *, method, smoothing, cutoff_hz, ssa_window, ssa_components, ssa_variance, degree):
    """The smoothing chain on chart coordinates ``D`` (N, C): filter, then a B-spline for the derivatives."""
    fs = float((t.size - 1) / (t[-1] - t[0]))
    t_rounded = np.asarray(t, float)
    t = regularize_time(t_rounded)  # rounded stamps (TRC files): fit on the exact grid, not on the jitter
    settings: dict = {"method": method, "degree": degree,
                      "time_regularized_max_s": float(np.max(np.abs(t - t_rounded)))}
    if method == "butterworth":
        D = filter_butterworth(D, cutoff_hz=cutoff_hz, fs_hz=fs)
        settings["cutoff_hz"] = cutoff_hz
        fit = fit_bspline(D, time=t, degree=degree)
    elif method == "ssa":
        window = ssa_window or max(2, int(round(fs / 10.0)))
        if ssa_components is None and ssa_variance is None:
            ssa_components = 2
        D = filter_ssa(D, window=window, n_components=ssa_components, variance=ssa_variance, time=t)
        settings.update(ssa_window=window, ssa_components=ssa_components, ssa_variance=ssa_variance)
        fit = fit_bspline(D, time=t, degree=degree)
    elif method == "bspline":
        fit = fit_bspline(D, time=t, degree=degree, smoothing=smoothing)
        settings["smoothing"] = smoothing
    elif method == "none":
        fit = fit_bspline(D, time=t, degree=degree)
    else:
        raise ConfigError(f"method must be 'bspline', 'butterworth', 'ssa' or 'none', found {method!r}")
    return fit, settings


def _output_grid(t, rate_hz, trim):
    rate = float((t.size - 1) / (t[-1] - t[0])) if rate_hz is None else float(rate_hz)
    t_out = t[0] + np.arange(int(np.floor((t[-1] - t[0]) * rate * (1 + 1e-9))) + 1) / rate
    return t_out[trim:t_out.size - trim] if trim else t_out


def propagate_smoothing_uncertainty(time, sigma, /, *, rate_hz: float | None = None, trim: int = 0,
                                    method: str = "bspline", smoothing=0.0, cutoff_hz: float = 6.0,
                                    ssa_window: int | None = None, ssa_components: int | None = None,
                                    ssa_variance: float | None = None, degree: int = 5):
    """Standard uncertainties of the smoothed values, first and second derivatives (ISO-GUM, linear chain).

    For a linear smoothing chain (Butterworth then interpolating spline, or interpolating spline) the output is
    ``A_d x``; with independent input errors of standard uncertainty ``σ_j`` per sample,
    ``u(y_k)² = Σ_j A_d[k, j]² σ_j²``. ``A_d`` is obtained by passing the identity (unit impulses) through the
    same chain. SSA and smoothing splines are data-dependent (not linear in ``x``): for them the interpolating
    spline alone is used, which over-states the uncertainty (conservative weights). The padding of the filters
    pins the derivatives at the ends of the record (a deterministic, biased value, not a precise one), so the
    derivative uncertainties are floored at their median over the frames.

    Parameters
    ----------
    time : (N,) ndarray [s]
    sigma : (N, C) ndarray
        Input standard uncertainties (e.g. :attr:`IKResult.sigma_q`); NaN treated as the largest finite value.
    (other parameters as :func:`smooth_coordinates`)

    Returns
    -------
    (3,) tuple of (M, C) ndarray
        Uncertainties of ``d``, ``ḋ``, ``d̈`` on the output grid.
    """
    t = np.asarray(time, float)
    sig = np.asarray(sigma, float)
    finite = sig[np.isfinite(sig)]
    sig = np.where(np.isfinite(sig), sig, finite.max() if finite.size else 0.0)
    n = t.size
    method_lin = "butterworth" if method == "butterworth" else "none"
    fit, _ = _fit_chart(np.eye(n), t, method=method_lin, smoothing=smoothing, cutoff_hz=cutoff_hz,
                        ssa_window=ssa_window, ssa_components=ssa_components, ssa_variance=ssa_variance,
                        degree=degree)
    t_out = _output_grid(t, rate_hz, trim)
    out = []
    for d in (0, 1, 2):
        u = np.sqrt(fit.evaluate(t_out, derivative=d) ** 2 @ sig**2)
        out.append(np.maximum(u, median(u, axis=0)) if d else u)
    return tuple(out)
