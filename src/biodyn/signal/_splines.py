"""Interpolating B-splines (numpy only): not-a-knot or end-derivative conditions, values and derivatives.

:func:`interpolating_spline` builds the same spline as ``scipy.interpolate.make_interp_spline`` (1.17) — the same
knots (``_not_a_knot`` / ``_augknt``), the same collocation and end-derivative equations — and solves the banded
system by block elimination (a dense solve for short records); :class:`Spline` evaluates it by de Boor's
recurrences like ``BSpline.__call__`` (extrapolating with the end pieces). The coefficients are the solution of
the same linear system, so they agree with scipy's to rounding (the test suite checks ≤ 1e-12 relative to the
data). Importing this module does not import SciPy.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from biodyn.errors import ConfigError

__all__ = ["Spline", "interpolating_spline"]

#: Rows per block of the block-tridiagonal elimination (records up to twice this are solved densely).
_BLOCK = 32


def _interval(t: np.ndarray, k: int, x: np.ndarray) -> np.ndarray:
    """Index ``l`` with ``t[l] <= x < t[l+1]``, clipped to ``[k, nt - 1]`` (the last interval is closed)."""
    nt = t.shape[0] - k - 1
    return np.clip(np.searchsorted(t, x, side="right") - 1, k, nt - 1)


def _basis(t: np.ndarray, k: int, x: np.ndarray, ell: np.ndarray, nu: int) -> np.ndarray:
    r"""``(M, k + 1)``: the ``nu``-th derivatives of the B-splines ``ell - k … ell`` of degree ``k`` at ``x``.

    Cox–de Boor recurrence up to degree ``k − nu``, then the derivative recurrence
    :math:`B'_{j,d} = d\,(B_{j,d-1}/(t_{j+d}-t_j) - B_{j+1,d-1}/(t_{j+d+1}-t_{j+1}))` (scipy's ``_deBoor_D``).
    """
    m = x.shape[0]
    h = np.zeros((m, k + 1))
    h[:, 0] = 1.0
    for j in range(1, k - nu + 1):
        hh = h[:, :j].copy()
        h[:, 0] = 0.0
        for n in range(1, j + 1):
            xb = t[ell + n]
            xa = t[ell + n - j]
            w = hh[:, n - 1] / (xb - xa)
            h[:, n - 1] += w * (xb - x)
            h[:, n] = w * (x - xa)
    for j in range(k - nu + 1, k + 1):
        hh = h[:, :j].copy()
        h[:, 0] = 0.0
        for n in range(1, j + 1):
            xb = t[ell + n]
            xa = t[ell + n - j]
            w = j * hh[:, n - 1] / (xb - xa)
            h[:, n - 1] -= w
            h[:, n] = w
    return h


@dataclass(frozen=True)
class Spline:
    r"""A spline of degree ``k`` in B-spline form: :math:`s(x) = \sum_j c_j B_{j,k}(x)`.

    Attributes
    ----------
    t : (nt + k + 1,) ndarray
        Knots.
    c : (nt, ...) ndarray
        Coefficients (the data's trailing shape).
    k : int
        Degree.
    """

    t: np.ndarray
    c: np.ndarray
    k: int

    def __call__(self, x, nu: int = 0) -> np.ndarray:
        """Values (``nu = 0``) or ``nu``-th derivatives at ``x``: ``x.shape + c.shape[1:]``; zero for ``nu > k``.

        Outside ``[t[k], t[nt]]`` the end pieces are continued (as ``scipy.interpolate.BSpline``, extrapolate=True).
        """
        x = np.asarray(x, dtype=float)
        shape = x.shape
        xf = x.reshape(-1)
        tail = self.c.shape[1:]
        if nu > self.k:
            return np.zeros(shape + tail)
        ell = _interval(self.t, self.k, xf)
        B = _basis(self.t, self.k, xf, ell, nu)  # (M, k+1)
        c = self.c.reshape(self.c.shape[0], -1)
        idx = ell[:, None] - self.k + np.arange(self.k + 1)
        out = np.einsum("mj,mjc->mc", B, c[idx])
        return out.reshape(shape + tail)


def _knots(x: np.ndarray, k: int, natural: bool) -> np.ndarray:
    if natural:  # scipy's _augknt
        return np.r_[(x[0],) * k, x, (x[-1],) * k]
    if k % 2 == 1:  # scipy's _not_a_knot
        k2 = (k + 1) // 2
        inner = x.copy()
    else:
        k2 = k // 2
        inner = (x[1:] + x[:-1]) / 2
    inner = inner[k2:-k2]
    return np.r_[(x[0],) * (k + 1), inner, (x[-1],) * (k + 1)]


#: Recent block eliminations (:func:`_solve_banded`) and collocation systems (:func:`interpolating_spline`), by
#: their exact inputs: the force plates' three wrench parts (and both plates of one file) share their knots.
_PLANS: dict = {}
_SYSTEMS: dict = {}
_CACHE_SIZE = 8


def _remember(cache: dict, key, value):
    if len(cache) >= _CACHE_SIZE:
        cache.pop(next(iter(cache)))
    cache[key] = value
    return value


def _solve_banded(start: np.ndarray, vals: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Solve ``A c = rhs`` where row ``r`` of ``A`` is ``vals[r]`` at columns ``start[r] … start[r] + w − 1``.

    Short systems: dense LU with partial pivoting. Long ones: block-tridiagonal elimination (blocks of
    :data:`_BLOCK` rows, the last one holding all the end conditions; LU with partial pivoting inside each block),
    checked by its residual: a singular block, or an equation whose residual exceeds 1e-10 of the sum of its
    terms' magnitudes, sends the system to the dense solve.

    The part of the elimination that depends on ``A`` alone (each block's reduced diagonal ``D_i`` and
    ``D_i⁻¹ U_i``) is kept for the next right-hand side of the same ``A`` and column count (:data:`_PLANS`): the
    same operations on the same operands, so the same numbers; each block's ``D_i⁻¹ [U_i | r_i]`` is still one
    solve, as LAPACK's result for a column depends on that column and the column count only.
    """
    nt, w = vals.shape
    cols: np.ndarray = start[:, None] + np.arange(w)

    def dense():
        A = np.zeros((nt, nt))
        A[np.arange(nt)[:, None], cols] = vals
        return np.linalg.solve(A, rhs)

    band = int(np.max(np.abs(cols - np.arange(nt)[:, None])))
    m = max(_BLOCK, 2 * band + 2)
    if nt <= 2 * m:
        return dense()
    key = (start.tobytes(), vals.tobytes(), vals.shape, rhs.shape[1])
    plan = _PLANS.get(key)
    edges = list(range(0, nt - m, m)) + [nt]  # the last block has m … 2m − 1 rows (all the end conditions)
    p = len(edges) - 1
    # block i: D_i⁻¹ [U_i | r_i], U_i = the first `band` columns of block i + 1 (the rest are 0)
    Xu: list[np.ndarray] = []
    Xr: list[np.ndarray] = []
    if plan is None:
        blocks = []
        for i in range(p):
            r0, r1 = edges[i], edges[i + 1]
            hi = min(r1 + band, nt)
            W = np.zeros((r1 - r0, hi - r0 + band))  # columns r0 - band … hi - 1
            W[np.arange(r1 - r0)[:, None], cols[r0:r1] - r0 + band] = vals[r0:r1]
            D = W[:, band:band + r1 - r0]
            r = rhs[r0:r1]
            L = W[:, :band]
            if i:  # minus L_i X_{i-1}: L_i's non-zeros are in the last `band` columns of block i - 1
                D = D.copy()
                D[:, :Xu[-1].shape[1]] -= L @ Xu[-1][-band:]
                r = r - L @ Xr[-1][-band:]
            U = W[:, band + r1 - r0:]
            try:
                sol = np.linalg.solve(D, np.concatenate((U, r), axis=1))
            except np.linalg.LinAlgError:  # a singular diagonal block: the whole system at once
                _remember(_PLANS, key, "dense")
                return dense()
            Xu.append(sol[:, :U.shape[1]])
            Xr.append(sol[:, U.shape[1]:])
            blocks.append((D, U, L))
        _remember(_PLANS, key, (blocks, Xu))
    elif plan == "dense":
        return dense()
    else:
        blocks, Xu = plan
        for i, (D, U, L) in enumerate(blocks):
            r = rhs[edges[i]:edges[i + 1]]
            if i:
                r = r - L @ Xr[-1][-band:]
            Xr.append(np.linalg.solve(D, np.concatenate((U, r), axis=1))[:, U.shape[1]:])
    c = np.empty_like(rhs)
    for i in range(p - 1, -1, -1):
        r0, r1 = edges[i], edges[i + 1]
        c[r0:r1] = Xr[i] - Xu[i] @ c[r1:r1 + Xu[i].shape[1]] if i < p - 1 else Xr[i]
    terms = vals[:, :, None] * c[cols]
    scale = np.abs(terms).sum(axis=1) + np.abs(rhs)  # per equation: the size of what is summed
    if np.any(np.abs(terms.sum(axis=1) - rhs) > 1e-10 * scale):
        return dense()
    return c


def interpolating_spline(x, y, /, *, k: int, end_derivatives=()) -> Spline:
    r"""The degree-``k`` spline through ``(x, y)``: not-a-knot, or with zero end derivatives of given orders.

    Parameters
    ----------
    x : (N,) ndarray
        Strictly increasing abscissae.
    y : (N, ...) ndarray
        Values, first axis along ``x``.
    k : int, keyword-only
        Degree, ``1 <= k < N`` (not-a-knot) or odd (``end_derivatives``).
    end_derivatives : sequence of int, keyword-only
        Orders whose derivatives are zero at both ends, ``(k − 1) / 2`` of them (natural cubic: ``(2,)``;
        natural quintic: ``(3, 4)``). Empty: not-a-knot knots (``scipy.interpolate.make_interp_spline`` with
        ``bc_type=None``).

    Returns
    -------
    Spline
        ``s(x_i) = y_i``.

    Notes
    -----
    Knots: not-a-knot — ``k + 1`` copies of each end and the interior samples without the first and last
    ``(k + 1) // 2`` (odd ``k``; midpoints for even ``k``); with end derivatives — ``k`` extra copies of each end
    (scipy's ``_augknt``). Equations: the end-derivative rows at ``x[0]``, the ``N`` collocation rows
    :math:`\sum_j c_j B_{j,k}(x_i) = y_i`, the end-derivative rows at ``x[-1]``.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    n = x.shape[0]
    if x.ndim != 1 or y.shape[:1] != (n,):
        raise ConfigError(f"interpolating_spline needs x (N,) and y (N, ...), found {x.shape} and {y.shape}")
    if n < 2 or np.any(np.diff(x) <= 0):
        raise ConfigError("interpolating_spline needs at least 2 strictly increasing abscissae")
    ords = tuple(int(o) for o in end_derivatives)
    nside = len(ords)
    if k == 1 and not nside:
        return Spline(np.r_[x[0], x, x[-1]], np.ascontiguousarray(y), 1)
    t = _knots(x, k, bool(nside))
    nt = t.shape[0] - k - 1
    if nt - n != 2 * nside or not 1 <= k < n + 2 * nside:
        raise ConfigError(f"a degree-{k} spline through {n} samples needs {nt - n} end conditions, given {2 * nside}")
    tail = y.shape[1:]
    yf = y.reshape(n, -1)
    key = (x.tobytes(), k, ords)
    system = _SYSTEMS.get(key)
    if system is None:
        ends = np.array([x[0]] * nside + [x[-1]] * nside)
        nus = list(ords) + list(ords)
        start = np.empty(nt, dtype=int)
        vals = np.empty((nt, k + 1))
        ell = _interval(t, k, x)
        vals[nside:nside + n] = _basis(t, k, x, ell, 0)
        start[nside:nside + n] = ell - k
        for r, (xe, nu) in enumerate(zip(ends, nus)):
            row = r if r < nside else nt - 2 * nside + r
            le = _interval(t, k, np.array([xe]))
            vals[row] = _basis(t, k, np.array([xe]), le, nu)[0]
            start[row] = le[0] - k
        start.flags.writeable = vals.flags.writeable = False  # shared by the next splines on these samples
        system = _remember(_SYSTEMS, key, (start, vals))
    start, vals = system
    rhs = np.zeros((nt, yf.shape[1]))
    rhs[nside:nside + n] = yf
    c = _solve_banded(start, vals, rhs)
    return Spline(t, np.ascontiguousarray(c.reshape((nt,) + tail)), k)
