r"""Optimal (weighted least-squares) accelerations for any floating-base model: Cahouët et al. (2002) in 3D.

The 2D method of seed 0 stacks the three equilibrium equations of the whole body (ground reaction = rate of
change of momentum) on top of the identity relating the accelerations to their finite-difference estimates. For a
tree whose base (pelvis) is a free body the whole-body equations are exactly the six **base rows** of the equations
of motion, so for any model

.. math::

    U = \begin{bmatrix} B \\ I_{nv} \end{bmatrix},\qquad
    s = \begin{bmatrix} F_b - h_b \\ \tilde a \end{bmatrix},\qquad
    B = M(q)_{b,:}\ (6 \times nv),\ F_b = \textstyle\sum_i (J_i^T f_i)_b,\ h_b = h(q, v)_b,

with :math:`\tilde a` the spline or finite-difference accelerations and the weights the inverse variances
(ISO-GUM propagation, seed 0 eqs. 6–8).

Notes
-----
With :math:`\Sigma_b` (6×6) the covariance of the base rows of ``s`` and :math:`D = \mathrm{diag}(\sigma_a^2)`
(nv×nv) the covariance of :math:`\tilde a`, the weighted least-squares problem (seed 0 eq. 9)

.. math:: \min_a\ (B a - s_b)^T \Sigma_b^{-1} (B a - s_b) + (a - \tilde a)^T D^{-1} (a - \tilde a)

has the normal equations (seed 0 eq. 10) :math:`(B^T \Sigma_b^{-1} B + D^{-1})\, a = B^T \Sigma_b^{-1} s_b +
D^{-1} \tilde a`. The normal matrix is a diagonal plus a rank-6 update, so by the Woodbury identity

.. math::

    \hat a = \tilde a - D B^T S^{-1} r,\qquad S = \Sigma_b + B D B^T\ (6\times 6),\qquad
    r = B \tilde a - s_b = \tau_b(q, v, \tilde a),

where ``r`` is the base residual of bottom-up inverse dynamics with the measured accelerations. One 6×6 Cholesky
solve per frame; the base residual after is :math:`\hat r = \Sigma_b S^{-1} r` (→ 0 as the plate/kinematic
variance ratio → 0). When some :math:`\sigma_a` are infinite (accelerations not measured) the dense normal
equations are used; a singular normal matrix raises :class:`~biodyn.errors.RankDeficientError`.

The lab's correlated errors (``--uncertainty lab``, :func:`~biodyn.estimation.lab_uncertainty.compute_lab_terms_3d`)
enter through the same inputs: :math:`D = \mathrm{diag}(\sigma_{a,\text{sensor}}^2 + \sigma_{a,\text{lab}}^2)`,
the q, v uncertainties propagated to :math:`\Sigma_b` likewise summed, and the plate-calibration and segment-mass
covariances of the wrench at the ground origin added to the plates' (they map to the base rows by the same
:math:`J_b^T`).

References
----------
Cahouët, V., Martin, L., Amarantini, D. (2002). Static optimal estimation of joint accelerations for inverse
dynamics problem solution. J. Biomech. 35, 1507–1513. doi:10.1016/S0021-9290(02)00176-8
ISO (1993). Guide to the expression of uncertainty in measurement (GUM), Geneva.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from biodyn.dynamics.inverse3d import InverseDynamics3DResult, _check_kin, _floating, _package, wrenches_at_origin
from biodyn.engines import as_engine
from biodyn.errors import ConfigError, NonUnitQuaternionError, RankDeficientError, ShapeError
from biodyn.estimation.gum import standard_uncertainty_from_resolution  # noqa: F401  (one GUM helper; re-exported)
from biodyn.results import Result
from biodyn.trial import Wrench

__all__ = [
    "OptimalAccelerations3DResult",
    "estimate_optimal_accelerations_3d",
    "solve_optimal_accelerations",
    "compute_base_covariance",
    "plate_wrench_covariance",
    "acceleration_sigma_from_coordinates",
    "standard_uncertainty_from_resolution",
]


@dataclass(frozen=True)
class OptimalAccelerations3DResult(Result):
    r"""Result of :func:`estimate_optimal_accelerations_3d`.

    Attributes
    ----------
    a_measured, a_optimal : (N, nv) ndarray
        Input and optimal accelerations.
    residual_before, residual_after : (N, 6) ndarray
        Base rows of bottom-up ID with the measured / optimal accelerations (generalized base forces).
    base_covariance : (N, 6, 6) ndarray
        :math:`\Sigma_b` used (a read-only broadcast when one matrix was given for all frames).
    sigma_a : (N, nv) ndarray
        Standard uncertainties of the measured accelerations used (read-only broadcast when given as (nv,)).
    inverse_dynamics : InverseDynamics3DResult
        Bottom-up ID with the optimal accelerations (joint moments, residual after).
    """

    a_measured: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    a_optimal: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    residual_before: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))
    residual_after: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))
    base_covariance: np.ndarray = field(default_factory=lambda: np.zeros((0, 6, 6)))
    sigma_a: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    inverse_dynamics: InverseDynamics3DResult | None = None


def acceleration_sigma_from_coordinates(sigma_q, /, *, fs_hz: float, step: int = 2) -> np.ndarray:
    """Standard uncertainty of centred second differences over ±``step`` samples of independent coordinates.

    ``δ = (θ[t−s] − 2θ[t] + θ[t+s]) (fs/s)²`` has variance ``6 σ_q² (fs/s)⁴`` — for ``step = 2`` seed 0's
    ``Δs_k² = (3 Δf_e⁴ / 8) Δθ²`` (Appendix B).

    Parameters
    ----------
    sigma_q : array_like
        Coordinate standard uncertainties [rad or m], any shape.
    fs_hz : float, keyword-only
        Sampling rate [Hz].
    step : int, keyword-only

    Returns
    -------
    ndarray
        Same shape as ``sigma_q`` [rad/s² or m/s²].
    """
    if fs_hz <= 0 or step < 1:
        raise ConfigError(f"fs_hz must be > 0 and step >= 1, found fs_hz={fs_hz!r}, step={step!r}")
    return np.sqrt(6.0) * np.asarray(sigma_q, float) * (fs_hz / step) ** 2


def plate_wrench_covariance(*, force_sigma_N, moment_sigma_Nm, origin) -> np.ndarray:
    """Covariance of a plate's wrench at the world origin ``[F; M_O]`` from its channel uncertainties.

    The plate measures ``F`` and the moment ``M_p`` about a point ``o`` (its origin, or the COP for files that
    give the wrench at the COP); ``M_O = M_p + o × F``, so ``Σ_O = X diag(σ_F², σ_M²) Xᵀ`` with
    ``X = [[I, 0], [[o]×, I]]`` (uncorrelated channels, seed 0 eq. 6).

    Parameters
    ----------
    force_sigma_N, moment_sigma_Nm : (3,) array_like, keyword-only
        Standard uncertainties of the force and moment channels, ground axes.
    origin : (3,) or (N, 3) array_like, keyword-only
        The point ``o`` [m] in ground (per frame when 2-D).

    Returns
    -------
    (6, 6) or (N, 6, 6) ndarray
    """
    o = np.asarray(origin, float)
    single = o.ndim == 1
    o = np.atleast_2d(o)
    n = o.shape[0]
    X = np.tile(np.eye(6), (n, 1, 1))
    zero = np.zeros(n)
    X[:, 3:, :3] = np.stack([np.stack([zero, -o[:, 2], o[:, 1]], -1), np.stack([o[:, 2], zero, -o[:, 0]], -1),
                             np.stack([-o[:, 1], o[:, 0], zero], -1)], 1)  # [o]×
    sig = np.concatenate([np.broadcast_to(force_sigma_N, 3), np.broadcast_to(moment_sigma_Nm, 3)]).astype(float)
    out = np.einsum("nij,j,nkj->nik", X, sig**2, X)
    return out[0] if single else out


def compute_base_covariance(engine, q, v, a, /, *, J=None, plate_covariances=(), sigma_q=None, sigma_v=None,
                            loaded=None) -> np.ndarray:
    r""":math:`\Sigma_b` (N, 6, 6): covariance of the base rows of ``s`` from plates and coordinates.

    Parameters
    ----------
    engine : Engine or pinocchio.Model
        A model with a floating base (capability ``"floating_base"``).
    q, v, a : (N, nq), (N, nv), (N, nv) ndarray
    J : (N, 6, ≥6) ndarray, keyword-only
        World Jacobian whose first six columns are the base's, ``J_b`` (a plate wrench ``f_O`` at the ground origin
        gives the base rows ``J_bᵀ f_O``); default :meth:`~biodyn.engines.Engine.base_jacobian_batch`.
    plate_covariances : sequence of (6, 6) or (N, 6, 6) ndarray, keyword-only
        Per plate, :func:`plate_wrench_covariance`.
    sigma_q, sigma_v : (N, nv) or (nv,) ndarray, keyword-only
        Coordinate and velocity standard uncertainties (tangent space); propagated through the RNEA derivatives of
        the base rows (:meth:`~biodyn.engines.Engine.rnea_derivatives`; Pinocchio: analytic):
        ``Σ += ∂τ_b/∂q diag(σ_q²) ∂τ_b/∂qᵀ + ∂τ_b/∂v diag(σ_v²) ∂τ_b/∂vᵀ`` (seed 0 Appendix B, all first-order terms).
    loaded : (P, N) bool ndarray, keyword-only
        Frames where each plate carries the subject (its uncertainty counts only there); default all frames.
    """
    engine = as_engine(engine)
    q = np.atleast_2d(q)
    n = q.shape[0]
    cov = np.zeros((n, 6, 6))
    if plate_covariances:
        J0 = engine.base_jacobian_batch(q) if J is None else J[:, :, :6]
        for i, S in enumerate(plate_covariances):
            S = np.broadcast_to(np.asarray(S, float), (n, 6, 6))
            c = np.einsum("nji,njk,nkl->nil", J0, S, J0)
            if loaded is not None:
                c = c * np.asarray(loaded[i], float)[:, None, None]
            cov += c
    if sigma_q is not None or sigma_v is not None:
        base = engine.require("floating_base").base_indices
        sq = np.broadcast_to(np.zeros(engine.nv) if sigma_q is None else sigma_q, (n, engine.nv))
        sv = np.broadcast_to(np.zeros(engine.nv) if sigma_v is None else sigma_v, (n, engine.nv))
        for k in range(n):
            dq, dv, _ = engine.rnea_derivatives(q[k], v[k], a[k])
            gq, gv = dq[base], dv[base]
            cov[k] += (gq * sq[k] ** 2) @ gq.T + (gv * sv[k] ** 2) @ gv.T
    return cov


def solve_optimal_accelerations(B, r, a_measured, sigma_a, base_covariance, /):
    r"""Weighted least-squares accelerations of the stacked system, all frames at once (see module Notes).

    Parameters
    ----------
    B : (N, 6, nv) ndarray
        Base rows of the joint-space inertia matrix.
    r : (N, 6) ndarray
        Base residual with the measured accelerations, ``B ã − s_b``.
    a_measured : (N, nv) ndarray
    sigma_a : (N, nv) ndarray
        Standard uncertainties of ``ã`` (``inf`` = not measured; 0 = exact).
    base_covariance : (N, 6, 6) ndarray
        :math:`\Sigma_b`.

    Returns
    -------
    a_opt : (N, nv) ndarray
    residual_after : (N, 6) ndarray
        ``B â − s_b``.

    Raises
    ------
    RankDeficientError
        The normal matrix (or ``S``) is singular at some frame (named).
    """
    n, _, nv = B.shape
    D = np.asarray(sigma_a, float) ** 2
    if np.all(np.isfinite(D)):
        BD = B * D[:, None, :]
        S = base_covariance + np.matmul(BD, B.transpose(0, 2, 1))
        try:
            np.linalg.cholesky(S)  # S is symmetric positive semi-definite; definite <=> solvable
            mu = np.linalg.solve(S, r[..., None])
        except np.linalg.LinAlgError:
            raise _singular_6x6(_first_bad_frame(S)) from None
        a_opt = a_measured - np.matmul(mu.transpose(0, 2, 1), BD)[:, 0]
        return a_opt, np.matmul(base_covariance, mu)[..., 0]
    # dense path: some accelerations unweighted
    Wa = np.where(np.isfinite(D), 1.0 / np.where(D > 0, D, 1.0), 0.0)
    if np.any(D == 0):
        raise ConfigError("sigma_a mixes exact (0) and unmeasured (inf) accelerations; use tiny positive values")
    a_opt = np.empty_like(a_measured)
    res = np.empty_like(r)
    s_b = np.einsum("nij,nj->ni", B, a_measured) - r
    for k in range(n):
        try:
            Wb = np.linalg.inv(base_covariance[k])
        except np.linalg.LinAlgError:
            raise RankDeficientError(f"base covariance singular at frame {k} while some sigma_a are infinite") from None
        N = B[k].T @ Wb @ B[k] + np.diag(Wa[k])
        rank = np.linalg.matrix_rank(N)
        if rank < nv:
            raise RankDeficientError(
                f"normal matrix of the optimal-acceleration system has rank {rank} < nv = {nv} at frame {k}: "
                f"{int(np.sum(Wa[k] == 0))} accelerations are unweighted (sigma_a = inf) and the 6 base rows cannot "
                "determine them; give finite sigma_a for at least nv - 6 of them")
        a_opt[k] = np.linalg.solve(N, B[k].T @ Wb @ s_b[k] + Wa[k] * a_measured[k])
        res[k] = B[k] @ a_opt[k] - s_b[k]
    return a_opt, res


def _singular_6x6(frame: int) -> RankDeficientError:
    return RankDeficientError(
        f"the 6×6 system Σ_b + B D Bᵀ is singular at frame {frame}: the base equations cannot be weighed "
        "(zero plate/kinematic covariance and fewer than 6 independent uncertain accelerations); give "
        "non-zero sigma_a or a positive base covariance")


def _base_jacobian(q, /) -> np.ndarray:
    """World Jacobian of a free-flyer base (N, 6, 6) = its action matrix ``[[R, [p]× R], [0, R]]`` from ``q``."""
    from biodyn.kinematics.rotations import quaternion_to_matrix  # here: `biodyn id` on an .osim model does not load it

    R = quaternion_to_matrix(q[:, 3:7])  # Pinocchio's (x, y, z, w) order
    p = q[:, :3]
    z = np.zeros(q.shape[0])
    px = np.stack([np.stack([z, -p[:, 2], p[:, 1]], -1), np.stack([p[:, 2], z, -p[:, 0]], -1),
                   np.stack([-p[:, 1], p[:, 0], z], -1)], 1)
    X = np.zeros((q.shape[0], 6, 6))
    X[:, :3, :3] = X[:, 3:, 3:] = R
    X[:, :3, 3:] = np.matmul(px, R)
    return X


def _native_model(engine, sig, backend: str):
    """The kernel's model when the native path applies (else None) and why not."""
    if backend == "python":
        return None, "backend='python'"
    nm, why = engine.native_model()
    if nm is not None and not np.all(np.isfinite(sig)):
        nm, why = None, "some sigma_a are infinite (dense normal equations)"
    if nm is not None:
        return nm, ""
    if backend == "native":
        raise ConfigError(f"backend='native' is not available here: {why}; use backend='auto' or 'python'")
    return None, why


def _first_bad_frame(S):
    for k in range(S.shape[0]):
        try:
            np.linalg.cholesky(S[k])
        except np.linalg.LinAlgError:
            return k
    return -1


def estimate_optimal_accelerations_3d(engine, q, v, a, /, *, wrenches: Sequence[Wrench] = (), sigma_a,
                                      base_covariance=None, plate_covariances=(), plate_loaded=None,
                                      sigma_q=None, sigma_v=None, time=None, base=None, num_threads: int = 1,
                                      backend: str = "auto") -> OptimalAccelerations3DResult:
    r"""Optimal accelerations and the joint moments they give (bottom-up ID), over a trial.

    Parameters
    ----------
    engine : Engine or pinocchio.Model
        Floating-base model (Pinocchio: first joint a free-flyer).
    q : (N, nq) ndarray
        Configurations (Pinocchio: unit quaternions in every frame, checked once over the trajectory before the
        Python pass, or in the native kernel's frame loop; :class:`~biodyn.errors.NonUnitQuaternionError` names the
        first bad frame and joint).
    v, a : (N, nv) ndarray
        Velocities and *measured* accelerations ``ã`` (splines or finite differences).
    wrenches : sequence of Wrench, keyword-only
        Measured external wrenches with ``applied_to`` set (N samples).
    sigma_a : (nv,) or (N, nv) array_like, keyword-only
        Standard uncertainties of ``ã`` (e.g. :func:`acceleration_sigma_from_coordinates`).
    base_covariance : (6, 6) or (N, 6, 6) array_like, keyword-only
        :math:`\Sigma_b`; when omitted, built by :func:`compute_base_covariance` from ``plate_covariances``
        (:func:`plate_wrench_covariance`), ``sigma_q`` and ``sigma_v``.
    plate_loaded : (P, N) bool ndarray, keyword-only
        Frames where each plate covariance applies.
    time : (N,) ndarray, keyword-only
    base : sequence of int, keyword-only
        Deprecated check: the engine's :attr:`~biodyn.engines.Engine.base_indices` (a different value raises
        :class:`~biodyn.errors.ConfigError`).
    num_threads : int, keyword-only
        Threads of the two batched RNEA passes (Pinocchio back end: ``pin.rneaInParallel``); the results do not
        depend on it. (Pinocchio's threads are OpenMP: on a machine with busy cores set ``OMP_WAIT_POLICY=PASSIVE``
        before Python starts, or a spin-waiting thread makes two threads slower than one.) With the native kernel,
        its OpenMP threads over the frames.
    backend : {"auto", "native", "python"}, keyword-only
        ``auto`` uses the native kernel (:mod:`biodyn.engines._native`) if built and it applies (Pinocchio model, free-
        flyer root and spherical joints, all ``sigma_a`` finite), else the Python path; ``native`` requires it.
        ``diagnostics["kernel"]`` says which ran (and why not native). Both compute the same quantities (equal to
        rounding).

    Returns
    -------
    OptimalAccelerations3DResult

    Notes
    -----
    Pinocchio back end, per trial: one ``pin.computeCentroidalMap`` per frame (world Jacobians and the base rows
    ``B``), the external generalized forces ``Σ Jᵢᵀ fᵢ`` in numpy, one ``pin.rneaInParallel`` over all frames with
    ``ã`` (its base rows give ``r``), the Woodbury solve batched over frames (6×6 systems), and one more
    ``pin.rneaInParallel`` with ``â`` for the joint moments and the residual after.

    Native kernel, per frame in C++ (one call for all frames, in the base frame): Newton–Euler with ``ã`` minus
    ``Σ Jᵢᵀ fᵢ`` (→ ``r``), ``B`` from the composite inertias, the 6×6 Cholesky solve, and ``τ = τ(ã) + M Δa``
    (``τ`` is affine in ``a``) by one zero-velocity pass over the tree.
    """
    if num_threads < 1:
        raise ConfigError(f"num_threads must be >= 1, found {num_threads!r}")
    if backend not in ("auto", "native", "python"):
        raise ConfigError(f"backend must be 'auto', 'native' or 'python', found {backend!r}")
    eng = _floating(engine, base)
    q, v, a = _check_kin(eng, q, v, a, quaternions=False)
    n = q.shape[0]
    time = np.arange(n, dtype=float) if time is None else np.asarray(time, float)
    sig0 = np.array(sigma_a, dtype=float)  # a private copy; one (nv,) row is broadcast (read-only) over the frames
    sig = np.broadcast_to(sig0, (n, eng.nv))
    native, why = _native_model(eng, sig0, backend)
    if native is None:
        q = eng.check_configurations(q, what="q")  # the native kernel checks the quaternions in its frame loop
    loads = wrenches_at_origin(eng, q, wrenches)
    if native is not None:
        return _estimate_native(native, eng, q, v, a, loads, sig, sigma_a=sigma_a, time=time,
                                wrenches=tuple(wrenches), base_covariance=base_covariance,
                                plate_covariances=plate_covariances, plate_loaded=plate_loaded, sigma_q=sigma_q,
                                sigma_v=sigma_v, num_threads=num_threads)
    base = eng.base_indices
    B = eng.base_mass_rows_batch(q)
    F = eng.generalized_loads_batch(q, loads) if loads else np.zeros((n, eng.nv))
    tau_m = eng.inverse_dynamics_batch(q, v, a, num_threads=num_threads) - F
    r = tau_m[:, base]
    cov = _covariance(eng, q, v, a, None, base_covariance, plate_covariances, plate_loaded, sigma_q, sigma_v)
    if B.shape[1] != 6:
        raise ShapeError(f"base rows must be 6, found {B.shape[1]}")
    a_opt, r_after = solve_optimal_accelerations(B, r, a, sig, cov)
    tau = eng.inverse_dynamics_batch(q, v, a_opt, num_threads=num_threads) - F
    idr = _package(eng, q, tau, time=time, method="optimal", wrenches=tuple(wrenches),
                   diagnostics=_diagnostics(r, f"python ({why})"))
    return _result(idr, a, a_opt, r, tau[:, base], cov, sig)


def _covariance(engine, q, v, a, J, base_covariance, plate_covariances, plate_loaded, sigma_q, sigma_v):
    if base_covariance is None:
        if not plate_covariances and sigma_q is None and sigma_v is None:
            raise ConfigError("give base_covariance=, or plate_covariances= / sigma_q= to build it (ISO-GUM)")
        return compute_base_covariance(engine, q, v, a, J=J, plate_covariances=plate_covariances, sigma_q=sigma_q,
                                       sigma_v=sigma_v, loaded=plate_loaded)
    return np.broadcast_to(np.array(base_covariance, dtype=float), (q.shape[0], 6, 6))  # private, read-only


def _diagnostics(r, kernel: str) -> dict:
    return {"residual_before_force_rms": float(np.sqrt(np.mean(np.sum(r[:, :3] ** 2, axis=1)))),
            "residual_before_moment_rms": float(np.sqrt(np.mean(np.sum(r[:, 3:] ** 2, axis=1)))), "kernel": kernel}


def _result(idr, a, a_opt, r, r_after, cov, sig) -> OptimalAccelerations3DResult:
    return OptimalAccelerations3DResult(
        success=True, message=f"optimal accelerations over {a.shape[0]} frames", diagnostics=idr.diagnostics,
        a_measured=a, a_optimal=a_opt, residual_before=r, residual_after=r_after, base_covariance=cov,
        sigma_a=sig, inverse_dynamics=idr)


def _estimate_native(native, engine, q, v, a, loads, sig, /, *, sigma_a, time, wrenches, base_covariance,
                     plate_covariances, plate_loaded, sigma_q, sigma_v, num_threads) -> OptimalAccelerations3DResult:
    """:func:`estimate_optimal_accelerations_3d` through the native kernel (one C++ call over all frames)."""
    from biodyn.engines._native import run_optimal_id  # looked up per call (tests replace it on the module)

    J0 = _base_jacobian(q) if base_covariance is None and plate_covariances else None
    cov = _covariance(engine, q, v, a, J0, base_covariance, plate_covariances, plate_loaded, sigma_q, sigma_v)
    # one (nv,) / (6, 6) for all frames when they are the same (the kernel then reads them once)
    s2 = sig[0] ** 2 if np.ndim(sigma_a) == 1 else sig**2
    c = cov[0] if base_covariance is not None and np.ndim(base_covariance) == 2 else cov
    a_opt, tau, r, r_after, ground, torques, stats, bad, bad_quat = run_optimal_id(
        native, q, v, a, engine.native_loads(loads), s2, c, num_threads=num_threads)
    if bad_quat >= 0:  # the engine's check names frame, joint and norm (same tolerance)
        engine.check_configurations(q, what="q")
        raise NonUnitQuaternionError(f"q at frame {bad_quat}: a quaternion is off unit length (native kernel)")
    if bad >= 0:
        raise _singular_6x6(bad)
    before = {k: stats.pop(k) for k in ("residual_before_force_rms", "residual_before_moment_rms")}
    pre = {"residual_generalized": r_after, "residual_ground": ground, "absolute_torques": torques,
           "residual_stats": stats}
    idr = _package(engine, q, tau, time=time, method="optimal", wrenches=wrenches,
                   diagnostics={**before, "kernel": "native"}, precomputed=pre)
    return _result(idr, a, a_opt, r, r_after, cov, sig)
