"""Native (C++) kernel for the optimal-accelerations + inverse-dynamics pass, loaded with :mod:`ctypes`.

The kernel (``kernel.cpp``, C++ on Eigen, compiled when biodyn is installed — see ``setup.py`` and
:mod:`biodyn.engines._native.build`) runs, for all frames in one call: a Newton–Euler pass with the measured
accelerations (Pinocchio's conventions, in the base frame), the external loads ``Σ Jᵢᵀ fᵢ``, the base rows of
``M`` from composite inertias, the 6×6 Woodbury solve, and ``M Δa`` for the joint moments with the optimal
accelerations (see
:func:`biodyn.estimation.optimal3d.estimate_optimal_accelerations_3d`). It applies to Pinocchio models whose first
joint is a free-flyer and all others spherical (the 18-segment model), copied from the ``pinocchio.Model``
(parents, joint placements, inertias, gravity, armature; ``tests/engines/test_native_kernel.py`` checks its RNEA against
``pin.rnea``); anything else uses the Python path.

Nothing is loaded at import time; :func:`kernel_status` says whether the library is usable and why not.
"""
from __future__ import annotations

import ctypes
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["kernel_status", "native_model_of", "NativeModel", "run_optimal_id", "run_rnea", "run_ik"]

_LIB: dict = {}
_TYPES = {"JointModelFreeFlyer": 0, "JointModelSpherical": 1}


def _load():
    """The loaded library, or ``None`` and the reason (cached)."""
    if "lib" in _LIB:
        return _LIB["lib"], _LIB["why"]
    from biodyn.engines._native.build import KERNEL_LIBRARY, KERNEL_LIBRARY_V3, source_hash

    lib, why = None, ""
    path = KERNEL_LIBRARY_V3 if KERNEL_LIBRARY_V3.is_file() and _has_x86_64_v3() else KERNEL_LIBRARY
    if not path.is_file():
        why = (f"{path.name} not built (no C++ compiler when biodyn was installed? install g++ and reinstall "
               "biodyn, or run `python -m biodyn.engines._native.build`)")
    else:
        try:
            cand = ctypes.CDLL(str(path))
        except OSError as exc:
            why = f"{path.name} cannot be loaded: {exc}"
        else:
            cand.biodyn_kernel_hash.restype = ctypes.c_char_p
            built = cand.biodyn_kernel_hash().decode()
            if built != source_hash():
                why = f"{path.name} was built from another kernel.cpp (rebuild: python -m biodyn.engines._native.build)"
            else:
                lib = cand
                _declare(lib)
    _LIB["lib"], _LIB["why"], _LIB["path"] = lib, why, path
    return lib, why


def _has_x86_64_v3() -> bool:
    """The CPU has the x86-64-v3 instructions (AVX2, FMA, BMI1/2, F16C, LZCNT, MOVBE) — read from /proc/cpuinfo."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return False
    for line in text.splitlines():
        if line.startswith("flags"):
            return {"avx", "avx2", "fma", "bmi1", "bmi2", "f16c", "abm", "movbe"} <= set(line.split(":", 1)[1].split())
    return False


def _declare(lib):
    P = ctypes.c_void_p
    i = ctypes.c_int
    lib.biodyn_model_new.restype = P
    lib.biodyn_model_new.argtypes = [i, P, P, P, P, P, P]
    lib.biodyn_model_free.argtypes = [P]
    lib.biodyn_model_nq.argtypes = lib.biodyn_model_nv.argtypes = [P]
    lib.biodyn_rnea.argtypes = [P, i, P, P, P, P]
    lib.biodyn_ik.restype = None
    lib.biodyn_ik.argtypes = [P, i, i, P, P, P, P, P, P, i, i, ctypes.c_double, i, P, P, P, P, P]
    lib.biodyn_optimal_id.restype = i
    lib.biodyn_optimal_id.argtypes = [P, i, P, P, P, i, P, P, P, i, P, i, P, P, P, P, P, P, P, i, ctypes.c_double]


def kernel_status() -> tuple[bool, str]:
    """``(True, path)`` when the native kernel is built and loadable, else ``(False, reason)``."""
    lib, why = _load()
    return (True, str(_LIB["path"])) if lib is not None else (False, why)


def _ptr(x: np.ndarray) -> int:
    return x.ctypes.data  # the buffer's address (argtypes c_void_p); x must stay alive during the call


def _c(x, dtype=float) -> np.ndarray:
    return np.ascontiguousarray(x, dtype=dtype)


@dataclass(eq=False)
class NativeModel:
    """A copy of a Pinocchio model inside the kernel (free-flyer root + spherical joints); freed with the object."""

    handle: int
    nq: int
    nv: int
    njoints: int
    _lib: ctypes.CDLL

    def __del__(self):
        if self.handle and self._lib is not None:
            self._lib.biodyn_model_free(ctypes.c_void_p(self.handle))
            self.handle = 0


_MODELS: dict = {}


def native_model_of(model, /) -> tuple[NativeModel | None, str]:
    """The kernel's copy of ``model`` (cached per model object), or ``None`` and why the kernel does not apply."""
    lib, why = _load()
    if lib is None:
        return None, why
    hit = _MODELS.get(id(model))
    if hit is not None and hit[0] is model:
        return hit[1], ""
    kinds = [model.joints[j].shortname() for j in range(1, model.njoints)]
    if not kinds or kinds[0] != "JointModelFreeFlyer" or any(k not in _TYPES for k in kinds) \
            or any(k == "JointModelFreeFlyer" for k in kinds[1:]):
        return None, "the kernel handles a free-flyer root with spherical joints only; found " + \
            ", ".join(sorted(set(kinds)))
    if np.any(np.asarray(model.gravity.angular) != 0):
        return None, "the kernel takes a linear gravity only (model.gravity.angular is not zero)"
    if any(model.parents[j] < 1 for j in range(2, model.njoints)):
        return None, "the kernel needs one tree rooted at the free-flyer (another joint hangs from the universe)"
    nj = model.njoints - 1
    # joints must be numbered as the kernel will add them (idx_v in depth-first order)
    parents = _c([model.parents[j] for j in range(1, model.njoints)], np.int32)
    types = _c([_TYPES[k] for k in kinds], np.int32)
    placements = _c([np.concatenate([np.asarray(model.jointPlacements[j].rotation).ravel(),
                                     model.jointPlacements[j].translation]) for j in range(1, model.njoints)])
    inertias = _c([np.concatenate([[model.inertias[j].mass], model.inertias[j].lever,
                                   np.asarray(model.inertias[j].inertia).ravel()]) for j in range(1, model.njoints)])
    gravity = _c(model.gravity.linear)
    armature = _c(model.armature)
    h = lib.biodyn_model_new(nj, _ptr(parents), _ptr(types), _ptr(placements), _ptr(inertias), _ptr(gravity),
                             _ptr(armature))
    if not h:
        return None, "the kernel refused the model"
    nm = NativeModel(int(h), int(lib.biodyn_model_nq(h)), int(lib.biodyn_model_nv(h)), model.njoints, lib)
    idx = [(model.joints[j].idx_q, model.joints[j].idx_v) for j in range(1, model.njoints)]
    if (nm.nq, nm.nv) != (model.nq, model.nv) or idx != sorted(idx):
        return None, "joint numbering differs from the kernel's depth-first numbering"
    if len(_MODELS) > 16:
        _MODELS.clear()
    _MODELS[id(model)] = (model, nm)
    return nm, ""


def _stacked(forces, n) -> np.ndarray:
    """(L, N, 6) C-contiguous: the array the (N, 6) rows are views of, else a stacked copy.

    The array itself when the rows are its consecutive rows (:func:`biodyn.dynamics.inverse3d.wrenches_at_origin`
    returns them so).
    """
    if not forces:
        return np.zeros((0, n, 6))
    b = forces[0].base
    if (isinstance(b, np.ndarray) and b.shape == (len(forces), n, 6) and b.dtype == float and b.flags.c_contiguous
            and all(f.base is b and f.ctypes.data == b.ctypes.data + i * b.strides[0] for i, f in enumerate(forces))):
        return b
    return _c(np.stack(forces))


def run_rnea(nm: NativeModel, q, v, a, /) -> np.ndarray:
    """``M a + h`` (N, nv) with the kernel's model (no external forces), to check the model transfer."""
    q, v, a = _c(q), _c(v), _c(a)
    out = np.empty((q.shape[0], nm.nv))
    nm._lib.biodyn_rnea(ctypes.c_void_p(nm.handle), q.shape[0], _ptr(q), _ptr(v), _ptr(a), _ptr(out))
    return out


def run_optimal_id(nm: NativeModel, q, v, a, loads, sigma2, cov, /, *, num_threads: int = 1,
                   quat_tol: float | None = None):
    r"""One kernel call over all frames.

    Parameters
    ----------
    nm : NativeModel
    q : (N, nq) ndarray
    v, a : (N, nv) ndarray
    loads : list of (joint id, (N, 6) ndarray)
        World spatial forces at the world origin ``[F; M_O]`` on the joints' bodies.
    sigma2 : (N, nv) or (nv,) ndarray
        Variances of the measured accelerations (finite), per frame or for all frames.
    cov : (N, 6, 6) or (6, 6) ndarray
        Base covariance :math:`\Sigma_b`, per frame or for all frames.
    num_threads : int, keyword-only
    quat_tol : float, keyword-only
        A frame whose quaternions are off unit length by more than this (default: the engine's
        ``|‖quat‖ − 1| ≤ 1e-5``) is reported in ``bad_quaternion`` (checked in the frame loop, free).

    Returns
    -------
    a_opt, tau : (N, nv) ndarray
    r_before, r_after : (N, 6) ndarray
        Base residual with the measured / optimal accelerations (generalized base forces).
    ground : (N, 6) ndarray
        Base residual after as a wrench in ground: ``[R₀ τ_b,lin; R₀ τ_b,ang]`` (moment about the base origin).
    torques : (N, njoints-1, 3) ndarray
        Seed-1 absolute segment torques in ground: each joint's moment in ground (angular world Jacobian columns
        times its generalized forces) minus its children's.
    stats : dict
        ``residual_before_force_rms``, ``residual_before_moment_rms`` (generalized), and of the residual after in
        ground ``residual_force_rms_N``, ``residual_moment_rms_Nm``, ``residual_force_peak_N``,
        ``residual_moment_peak_Nm``.
    bad : int
        -1, or the first frame whose 6×6 system is not positive definite.
    bad_quaternion : int
        -1, or the first frame with a quaternion off unit length (the other outputs are then not to be used).
    """
    from biodyn.engines._pinocchio import _QUAT_TOL

    q, v, a, sigma2, cov = _c(q), _c(v), _c(a), _c(sigma2), _c(cov)
    n = q.shape[0]
    if sigma2.shape not in ((n, nm.nv), (nm.nv,)) or cov.shape not in ((n, 6, 6), (6, 6)):
        raise ValueError(f"sigma2 {sigma2.shape} / cov {cov.shape} do not match {n} frames and nv = {nm.nv}")
    joints = _c([j for j, _ in loads], np.int32)
    fO = _stacked([f for _, f in loads], n)  # (L, N, 6)
    a_opt, tau = np.empty((n, nm.nv)), np.empty((n, nm.nv))
    r0, r1, ground = np.empty((n, 6)), np.empty((n, 6)), np.empty((n, 6))
    torques, st6 = np.empty((n, nm.njoints - 1, 3)), np.zeros(6)
    st = nm._lib.biodyn_optimal_id(ctypes.c_void_p(nm.handle), n, _ptr(q), _ptr(v), _ptr(a), len(loads),
                                   _ptr(joints), _ptr(fO), _ptr(sigma2), int(sigma2.ndim == 2), _ptr(cov),
                                   int(cov.ndim == 3), _ptr(a_opt), _ptr(tau), _ptr(r0), _ptr(r1), _ptr(ground),
                                   _ptr(torques), _ptr(st6), int(num_threads),
                                   float(_QUAT_TOL if quat_tol is None else quat_tol))
    s = st6.tolist()
    k = max(n, 1)
    stats = {"residual_before_force_rms": math.sqrt(s[0] / k), "residual_before_moment_rms": math.sqrt(s[1] / k),
             "residual_force_rms_N": math.sqrt(s[2] / k), "residual_moment_rms_Nm": math.sqrt(s[3] / k),
             "residual_force_peak_N": s[4], "residual_moment_peak_Nm": s[5]}
    if st < 0:
        return a_opt, tau, r0, r1, ground, torques, stats, -1, -st - 1
    return a_opt, tau, r0, r1, ground, torques, stats, st - 1, -1


def run_ik(nm: NativeModel, marker_joint, local, weights, y, sqrt_prior, q_start, /, *, max_iter: int,
           max_iter_first: int, tol: float, min_markers: int):
    """Inverse kinematics of all frames in one kernel call (:func:`biodyn.kinematics.ik.solve_ik`'s algorithm).

    Parameters
    ----------
    nm : NativeModel
    marker_joint : (M,) int array
        Pinocchio joint id carrying each marker.
    local : (M, 3) ndarray
        Marker positions in their joint's frame [m].
    weights : (M,) ndarray
    y : (N, M, 3) ndarray
        Measured positions in ground [m], NaN = missing.
    sqrt_prior : (nv,) ndarray
        Square roots of the prior weights (zero on the free-flyer).
    q_start : (nq,) ndarray
        Start of the first frame.
    max_iter, max_iter_first, tol, min_markers : keyword-only
        As :func:`~biodyn.kinematics.ik.solve_ik`.

    Returns
    -------
    Q : (N, nq) ndarray
    iterations : (N,) int ndarray
    errors : (N, M) ndarray
        Marker distances [m] (NaN where missing).
    cost : (N,) ndarray
        Weighted sum of squares at the solution (prior included).
    covariance : (N, nv, nv) ndarray
        ``(JᵀWJ)⁻¹ cost / dof`` at the solution, ``dof`` = 3 × visible markers + prior rows − nv (NaN where
        ``dof <= 0`` or ``JᵀWJ`` is singular: an LDLᵀ pivot at most ``nv ε`` times the largest).
    """
    mj, loc, w = _c(marker_joint, np.int32), _c(local), _c(weights)
    y, sp, q0 = _c(y), _c(sqrt_prior), _c(q_start)
    n, M = y.shape[0], y.shape[1]
    Q = np.empty((n, nm.nq))
    iters = np.zeros(n, np.int32)
    err = np.empty((n, M))
    cost = np.empty(n)
    cov = np.empty((n, nm.nv, nm.nv))
    nm._lib.biodyn_ik(ctypes.c_void_p(nm.handle), n, M, _ptr(mj), _ptr(loc), _ptr(w), _ptr(y), _ptr(sp), _ptr(q0),
                      int(max_iter), int(max_iter_first), float(tol), int(min_markers), _ptr(Q), _ptr(iters),
                      _ptr(err), _ptr(cost), _ptr(cov))
    return Q, iters.astype(int), err, cost, cov
