"""Calibration of a marker set from a static trial, and the single-pose marker fit it uses.

Method (:func:`calibrate_markerset`)
------------------------------------
1. The model is built from the subject's height and mass (no marker-based segment scaling); the marker set's
   default positions are scaled to the height (:meth:`MarkerSet.for_height`).
2. The static trial is averaged over time (NaN samples ignored) and the pose ``q`` of the model is fitted to the
   averaged positions by :func:`fit_pose_to_markers` (weighted least squares, Levenberg–Marquardt on the manifold)
   with each marker's ``calibration_weight`` (default its ``weight``). Weighting the anatomical landmarks of pelvis,
   knees and ankles 1000 : 1 against the cluster markers, as OpenSim's marker placer does
   (``subject01_Setup_Scale.xml``), keeps the generic cluster positions from turning the segment axes: with equal
   weights the calibrated standing pose of OpenSim's subject01 has the shank turned −28° / +15° (right / left) about
   its long axis relative to the thigh, with the landmarks weighted +1° / −5° (``tests/models/test_calibration.py``;
   the built-in sets do not set calibration weights yet, ``biodyn reproduce gait-18seg`` reports both).
   Several frames (step 4) are fitted with the ``weight`` of each marker instead.
3. Every marker not flagged ``fixed`` is moved to its measured position expressed in its fitted segment frame,
   ``r_k ← R_b(k)ᵀ (m_k − o_b(k))`` — OpenSim Scale's "move markers to match the static pose" step. The fitted pose
   with the calibrated markers then reproduces the static trial exactly for the moved markers; the residuals before
   calibration are reported.
4. Optionally (``frames=...``) several frames of any trial are used jointly: poses and local positions are found by
   alternating least squares. Useful when the static pose is unrepresentative of the motion — on OpenSim's
   subject01 the T-pose static trial moves the shoulder markers several centimetres away from where the walking
   trial sees them (see ``tests/models/test_markersets.py``).
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, replace

import numpy as np

from biodyn._rotations import align_point_sets, matrix_to_quaternion, quaternion_to_matrix
from biodyn.errors import BiodynWarning, ConfigError, ModelError, ShapeError, UnitsError
from biodyn.io.units import detect_length_unit
from biodyn.models.markersets import MarkerSet

__all__ = ["PoseFit", "CalibrationResult", "fit_pose_to_markers", "calibrate_markerset"]


@dataclass(frozen=True)
class PoseFit:
    """Result of :func:`fit_pose_to_markers`.

    Attributes
    ----------
    q : (nq,) ndarray
    residuals_m : (M,) ndarray
        Distance between model and measured marker [m].
    rms_m : float
    iterations : int
    success : bool
    message : str
    """

    q: np.ndarray
    residuals_m: np.ndarray
    rms_m: float
    iterations: int
    success: bool
    message: str


@dataclass(frozen=True)
class CalibrationResult:
    """Result of :func:`calibrate_markerset`.

    Attributes
    ----------
    markerset : MarkerSet
        Calibrated (subject-specific) marker set, ``reference_height_m = None``.
    q : (nq,) ndarray
        Fitted static pose.
    residuals_before_m, residuals_after_m : (M,) ndarray
        Marker distances [m] at ``q`` with the default and with the calibrated positions.
    rms_before_m, rms_after_m : float
    fit : PoseFit
    """

    markerset: MarkerSet
    q: np.ndarray
    residuals_before_m: np.ndarray
    residuals_after_m: np.ndarray
    rms_before_m: float
    rms_after_m: float
    fit: PoseFit


def _initial_root(engine, ms: MarkerSet, meas: np.ndarray) -> np.ndarray:
    """Neutral pose with the root placed by a Kabsch fit of the root segment's markers (or of all markers)."""
    q = engine.neutral()
    root = engine.body_names[0]
    sel = [i for i, s in enumerate(ms.segments) if s == root]
    if len(sel) < 3:
        sel = list(range(len(ms)))
    model_pts = engine.point_positions(q, [ms.segments[i] for i in sel], ms.positions[sel])
    a = meas[sel] - meas[sel].mean(axis=0)
    b = model_pts - model_pts.mean(axis=0)
    R = align_point_sets(a, b) if len(sel) >= 3 and np.linalg.matrix_rank(b, tol=1e-6) >= 2 else np.eye(3)
    q[3:7] = matrix_to_quaternion(R)
    q[:3] = meas[sel].mean(axis=0) - quaternion_to_matrix(q[3:7], normalize=False) @ model_pts.mean(axis=0)
    return q


def fit_pose_to_markers(engine, markerset: MarkerSet, positions, /, *, q0=None, prior_weight: float = 1e-4,
                        max_iter: int = 100, tol: float = 1e-10, backend: str = "auto") -> PoseFit:
    """Configuration of ``engine`` whose markers best match measured ``positions`` (one frame).

    Parameters
    ----------
    engine : PinocchioEngine
        Free-flyer root first.
    markerset : MarkerSet
        Positions for this subject (already :meth:`~MarkerSet.for_height`).
    positions : (M, 3) ndarray
        Measured positions [m], ground frame, in ``markerset`` order.
    q0 : (nq,) ndarray, optional
        Start (default: neutral, root from a Kabsch fit).
    prior_weight : float
        λ [m²/rad²] of the prior that keeps each joint rotation near identity where the markers do not
        determine it (a hand without markers).
    max_iter : int
    tol : float
        Stop when the step norm is below ``tol``.
    backend : {"auto", "native", "python"}, keyword-only
        ``"auto"``: the native kernel's Newton iterations (:func:`_fit_native`) for the models it handles (a
        free-flyer root and spherical joints: the 18-segment model), else the Python iterations of the Notes;
        ``"native"`` raises :class:`~biodyn.errors.ConfigError` where the kernel does not apply; ``"python"``: the
        Notes' iterations always. Both minimise the same cost from the same start.

    Returns
    -------
    PoseFit

    Notes
    -----
    The Python iterations (``backend="python"``, and ``"auto"`` where the native kernel does not apply): with
    ``r(q) = W^{1/2} (p(q) − m)`` (3M,), ``J = W^{1/2} ∂p/∂v`` from the point Jacobians and ``d`` the rotation
    vectors of the joints (relative to identity), each iteration solves

    ``(Jᵀ J + λ P + μ I) δ = −(Jᵀ r + λ Pᵀ d)``,  ``q ← integrate(q, δ)``,

    with ``P`` selecting the joint (non-root) coordinates and μ the Levenberg–Marquardt damping (×10 on a rejected
    step, ×0.3 on an accepted one).
    """
    meas = np.asarray(positions, dtype=float)
    if meas.shape != (len(markerset), 3):
        raise ShapeError(f"positions must have shape (M, 3)=({len(markerset)}, 3) for marker set "
                         f"{markerset.name!r}; got {meas.shape}")
    if not np.all(np.isfinite(meas)):
        bad = [markerset.names[i] for i in np.flatnonzero(~np.isfinite(meas).all(axis=1))]
        raise ConfigError(f"positions contain NaN/Inf for marker(s) {bad[:8]}: drop those markers "
                          "(MarkerSet.subset) before fitting")
    if detect_length_unit(meas[None]) == "mm":
        raise UnitsError(f"positions of marker set {markerset.name!r} look like millimetres (median distance "
                         f"{np.median(np.linalg.norm(meas, axis=1)):.0f} from the origin); pass metres (× 1e-3)")
    markerset.check_segments(engine.body_names)
    bodies, local = list(markerset.segments), markerset.positions
    sw = np.sqrt(np.repeat(markerset.weights, 3))
    nv = engine.nv
    P = np.ones(nv)
    P[:6] = 0.0
    q_id = engine.neutral()
    q = _initial_root(engine, markerset, meas) if q0 is None else np.asarray(q0, dtype=float).copy()
    if backend not in ("auto", "native", "python"):
        raise ConfigError(f"backend must be 'auto', 'native' or 'python', found {backend!r}")
    if backend != "python":
        native = _fit_native(engine, markerset, meas, q, prior_weight * P, max_iter=max_iter, tol=tol,
                             backend=backend)
        if native is not None:
            return native

    def cost_of(qq):
        p = engine.point_positions(qq, bodies, local)
        r = sw * (p - meas).ravel()
        d = engine.difference(q_id, qq) * P
        return 0.5 * (r @ r + prior_weight * d @ d), r, d

    cost, r, d = cost_of(q)
    mu, it, success, msg = 1e-3, 0, False, "maximum iterations reached"
    for it in range(1, max_iter + 1):
        _, J = engine.point_jacobians(q, bodies, local)
        J = sw[:, None] * J.reshape(-1, nv)
        A = J.T @ J + np.diag(prior_weight * P)
        g = J.T @ r + prior_weight * P * d
        while True:
            step = -np.linalg.solve(A + mu * np.eye(nv), g)
            q_new = engine.integrate(q, step)
            c_new, r_new, d_new = cost_of(q_new)
            if c_new <= cost or mu > 1e12:
                break
            mu *= 10.0
        if c_new > cost:
            # no decrease even for tiny steps: converged to rounding (or a stall if the gradient is not small)
            success = bool(np.linalg.norm(g) <= 1e-8 * max(1.0, np.sqrt(2.0 * cost)))
            msg = "converged (no further decrease)" if success else "no descent step found"
            break
        q, cost, r, d = q_new, c_new, r_new, d_new
        mu = max(mu * 0.3, 1e-12)
        if np.linalg.norm(step) < tol:
            success, msg = True, "step below tolerance"
            break
    res = np.linalg.norm(engine.point_positions(q, bodies, local) - meas, axis=1)
    return PoseFit(q, res, float(np.sqrt(np.mean(res ** 2))), it, success, msg)


def _fit_native(engine, markerset: MarkerSet, meas: np.ndarray, q: np.ndarray, prior: np.ndarray, /, *,
                max_iter: int, tol: float, backend: str) -> PoseFit | None:
    """:func:`fit_pose_to_markers` by the native kernel's inverse kinematics, or None where it does not apply.

    The same cost ``Σ w_k ‖p_k(q) − m_k‖² + λ ‖P d‖²`` (the kernel's prior rows ``√λ d`` on the joints), minimised
    by the kernel's Newton iterations with the exact Hessian (:func:`biodyn.kinematics.ik.solve_ik`'s algorithm, in
    C++) from the same start, until the largest step component is below ``tol / √nv`` (so the step norm is below
    ``tol``). Applies to the models the kernel handles (:meth:`MarkerKinematics.native_model
    <biodyn.engines._pinocchio_ik.MarkerKinematics.native_model>`: a free-flyer root and spherical joints).
    """
    table = {nm: (seg, pos) for nm, seg, pos in zip(markerset.names, markerset.segments, markerset.positions)}
    try:
        mk = engine.marker_kinematics(table, markerset.names)
    except ModelError:  # an engine without biodyn's marker kinematics: the Python iterations
        if backend == "native":
            raise ConfigError(f"backend='native': engine {engine.name!r} has no marker kinematics for the native "
                              "kernel; use backend='auto'") from None
        return None
    nm = mk.native_model(prior, backend)  # raises for backend="native" where the kernel does not apply
    if nm is None:
        return None
    Q, iters, err, _, _ = mk.solve_native(nm, meas[None], np.asarray(markerset.weights, float), prior, q,
                                          max_iter=max_iter, max_iter_first=max_iter,
                                          tol=tol / math.sqrt(engine.nv), min_markers=1)
    it = int(iters[0])
    success = it < max_iter
    res = err[0]
    return PoseFit(Q[0], res, float(np.sqrt(np.mean(res ** 2))), it, success,
                   "step below tolerance" if success else "maximum iterations reached")


def _trial_frames(trial, labels, frames):
    if hasattr(trial, "values") and hasattr(trial, "labels"):
        labels = trial.labels if labels is None else labels
        values = trial.values
    else:
        values = trial
    if labels is None:
        raise ConfigError("labels are required when the trial is an array (or pass a TimeSeries)")
    values = np.asarray(values, dtype=float)
    if values.ndim == 2:
        values = values[None]
    if values.ndim != 3 or values.shape[1:] != (len(labels), 3):
        raise ShapeError(f"the trial must have shape (N, M, 3) or (M, 3) with M={len(labels)} labels; "
                         f"got {values.shape}")
    if frames is None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns: handled by the caller
            return np.nanmean(values, axis=0)[None], list(labels)
    idx = np.asarray(frames, dtype=int).ravel()
    if idx.size == 0 or idx.min() < -values.shape[0] or idx.max() >= values.shape[0]:
        raise ConfigError(f"frames must be indices into the {values.shape[0]} frames of the trial; got {frames!r}")
    return values[idx], list(labels)


def _with_calibration_weights(ms: MarkerSet, /) -> MarkerSet:
    """``ms`` with each marker's ``weight`` replaced by its calibration weight (for the static-pose fits)."""
    return replace(ms, markers=tuple(replace(m, weight=float(w)) for m, w in zip(ms.markers, ms.calibration_weights)))


def calibrate_markerset(markerset: MarkerSet, engine, trial, /, *, labels=None, frames=None,
                        height_m: float | None = None, ignore_unknown: bool = False, prior_weight: float = 1e-4,
                        max_rounds: int = 20, tol_m: float = 1e-6) -> CalibrationResult:
    """Subject-specific marker positions from a static trial (or from frames of any trial).

    Parameters
    ----------
    markerset : MarkerSet
        Default set (e.g. ``load_markerset("opensim_gait")``).
    engine : PinocchioEngine
        The subject's model (e.g. :func:`~biodyn.models.build_18seg`).
    trial : TimeSeries or (N, M, 3) / (M, 3) ndarray
        Marker positions [m], ground frame.
    labels : sequence of str, optional
        Marker labels of ``trial`` (taken from the TimeSeries if omitted).
    frames : sequence of int, optional
        ``None`` (default): a static trial, averaged over time (NaN ignored), one pose. Otherwise the frames to use
        jointly, one pose each (e.g. a few frames of a walking trial when the static pose is unrepresentative).
    height_m : float, optional
        Stature used to scale the default positions (default: ``engine.spec.height_m``).
    ignore_unknown : bool
        Skip labels the marker set does not know (else :class:`~biodyn.errors.UnknownMarkerError`).
    prior_weight : float
        See :func:`fit_pose_to_markers`.
    max_rounds, tol_m : int, float
        Multi-frame alternation: stop when no local position moves more than ``tol_m`` [m].

    Returns
    -------
    CalibrationResult
        ``q`` is the pose of the first frame used; residuals are over all frames used (visible samples).
        Markers of the set never visible in the trial keep their default positions.

    Notes
    -----
    With K frames, poses ``q_k`` and local positions ``r_i`` minimise ``Σ_k Σ_i w_i ‖p_i(q_k; r_i) − m_ik‖²`` (plus
    the joint prior; ``w_i`` the markers' calibration weights for K = 1, their weights otherwise) by alternation:
    poses by :func:`fit_pose_to_markers` for fixed ``r``; then, for fixed poses, the least-squares
    ``r_i = mean_k R_b(q_k)ᵀ (m_ik − o_b(q_k))`` (closed form). Each half-step cannot increase the cost. For K = 1
    one round is exact (the moved markers then fit with zero residual).
    """
    data, labels = _trial_frames(trial, labels, frames)
    if height_m is None:
        height_m = getattr(getattr(engine, "spec", None), "height_m", None)
    ms = markerset if height_m is None else markerset.for_height(height_m)
    sub, cols = ms.match(labels, ignore_unknown=ignore_unknown)
    data = data[:, cols]
    vis = np.all(np.isfinite(data), axis=2)  # (K, M)
    seen_any = vis.any(axis=0)
    if seen_any.sum() < 3:
        raise ConfigError(f"only {int(seen_any.sum())} markers of the trial are known and visible; need at least 3")
    if not seen_any.all():
        warnings.warn(f"markers {[sub.names[i] for i in np.flatnonzero(~seen_any)]} are never visible in the "
                      "calibration frames: they keep their default positions", BiodynWarning, stacklevel=2)
    names = [n for n, k in zip(sub.names, seen_any) if k]
    data, vis = data[:, seen_any], vis[:, seen_any]
    cur = sub.subset(names)
    movable = np.array([not m.fixed for m in cur.markers])
    qs: list = [None] * data.shape[0]
    if max_rounds < 1:
        raise ConfigError(f"max_rounds must be an int >= 1, found {max_rounds!r}")
    before: np.ndarray | None = None
    fits: list[tuple[np.ndarray, PoseFit]] = []
    for _ in range(max_rounds):
        fits = []
        # one pose (a static trial): the calibration weights set the segment axes; several poses: the joint fit
        # of poses and positions uses the inverse-kinematics weights (its block alternation stalls on 1000 : 1)
        fit_set = _with_calibration_weights(cur) if data.shape[0] == 1 else cur
        for k in range(data.shape[0]):
            cols_k = np.flatnonzero(vis[k])
            fit = fit_pose_to_markers(engine, fit_set.subset([names[i] for i in cols_k]), data[k, cols_k], q0=qs[k],
                                      prior_weight=prior_weight)
            qs[k] = fit.q
            fits.append((cols_k, fit))
        if before is None:
            before = np.concatenate([f.residuals_m for _, f in fits])
        acc = np.zeros((len(names), 3))
        cnt = np.zeros(len(names))
        for k, (cols_k, _) in enumerate(fits):
            for i in cols_k:
                R, o = engine.body_placement(qs[k], cur.segments[i])
                acc[i] += R.T @ (data[k, i] - o)
                cnt[i] += 1
        new_local = np.where(movable[:, None], acc / cnt[:, None], cur.positions)
        change = float(np.abs(new_local - cur.positions).max())
        cur = cur.with_positions(new_local)
        if data.shape[0] == 1 or change < tol_m:
            break
    assert before is not None  # set in the first round (max_rounds >= 1)
    after = np.concatenate([np.linalg.norm(engine.point_positions(qs[k], [cur.segments[i] for i in cols_k],
                                                                  cur.positions[cols_k]) - data[k, cols_k], axis=1)
                            for k, (cols_k, _) in enumerate(fits)])
    calibrated = ms.with_positions(cur.positions, names=names)
    calibrated = replace(calibrated, reference_height_m=None)  # keeps the landmarks table
    return CalibrationResult(calibrated, qs[0], before, after, float(np.sqrt(np.mean(before ** 2))),
                             float(np.sqrt(np.mean(after ** 2))), fits[0][1])
