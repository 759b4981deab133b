"""ISO-GUM uncertainty propagation helpers: resolution → standard uncertainty, exact Jacobians, operator matrices.

References
----------
JCGM 100:2008 (ISO GUM 1993/1995). Evaluation of measurement data — Guide to the expression of uncertainty in
measurement, §4.3.7 (rectangular distribution) and §5 (law of propagation). doi:10.59161/JCGM100-2008E
Martins, J.R.R.A., Sturdza, P., Alonso, J.J. (2003). The complex-step derivative approximation. ACM TOMS 29,
245–262. doi:10.1145/838250.838251
"""
from __future__ import annotations

import numpy as np

from biodyn.errors import ConfigError

__all__ = [
    "standard_uncertainty_from_resolution",
    "differentiate_complex_step",
    "compute_operator_matrix",
    "compute_operator_bands",
    "propagate_covariance",
]


def standard_uncertainty_from_resolution(resolution, /):
    """Δx = E / (2√3): standard deviation of a rectangular error of full width E (Cahouët 2002, eq. 7).

    Parameters
    ----------
    resolution : float or ndarray
        E, the width of the interval the error lies in (sensor resolution), any unit.
    """
    e = np.asarray(resolution, dtype=float)
    if (e < 0).any() or not np.isfinite(e).all():
        raise ConfigError(f"resolution must be finite and >= 0, found {resolution!r}")
    return e / (2.0 * np.sqrt(3.0))


def differentiate_complex_step(fn, x, /, *, h: float = 1e-30) -> np.ndarray:
    """Jacobian of a row-wise function by the complex step ``Im f(x + i h e_j) / h`` (exact to rounding).

    Parameters
    ----------
    fn : callable
        Maps (N, n) → (N, m) (or (N,)) row by row, written with complex-safe numpy operations.
    x : (N, n) ndarray
        Evaluation points, time first.
    h : float, keyword-only
        Step; no subtractive cancellation, so it can be tiny.

    Returns
    -------
    (N, m, n) ndarray
        ``J[t, i, j] = ∂f_i/∂x_j`` at row t.
    """
    x = np.asarray(x, dtype=float)
    cols = []
    for j in range(x.shape[1]):
        xc = x.astype(complex)
        xc[:, j] += 1j * h
        f = np.asarray(fn(xc))
        cols.append(f.imag.reshape(f.shape[0], -1) / h)
    return np.stack(cols, axis=-1)


def compute_operator_matrix(op, n: int, /) -> np.ndarray:
    """Dense matrix (n, n) of a linear operator on time series by applying it to unit impulses.

    ``A[:, j] = op(e_j)``; ``op`` maps an (n, k) array to (n, k) along axis 0 (e.g. a zero-lag filter).
    """
    return np.asarray(op(np.eye(n)), dtype=float)


def compute_operator_bands(op, n: int, /, *, reach: int) -> np.ndarray:
    """Band form of a *local* linear operator: ``B[t, o + reach] = A[t, t + o]`` for |o| ≤ reach.

    Parameters
    ----------
    op : callable
        Linear operator along axis 0 of an (n, k) array, whose output at t depends only on inputs
        within ±``reach`` samples (centred differences and their edge stencils).
    n : int
        Number of samples.
    reach : int, keyword-only

    Returns
    -------
    (n, 2 reach + 1) ndarray
        Zero where t + o falls outside [0, n).

    Notes
    -----
    Comb trick: with stride s = 2 reach + 1, input comb c (ones at samples ≡ c mod s) reaches each output t from
    exactly one input, so ``n`` impulse responses are obtained from ``s`` operator calls.
    """
    s = 2 * reach + 1
    combs = np.zeros((n, s))
    idx = np.arange(n)
    combs[idx, idx % s] = 1.0
    out = np.asarray(op(combs), dtype=float)            # (n, s)
    bands = np.zeros((n, s))
    for o in range(-reach, reach + 1):
        src = idx + o
        ok = (src >= 0) & (src < n)
        bands[ok, o + reach] = out[idx[ok], src[ok] % s]
    return bands


def propagate_covariance(jacobian, variances, /) -> np.ndarray:
    """Law of propagation with independent inputs: ``Σ_y = J diag(σ²) Jᵀ`` on the last two axes.

    Parameters
    ----------
    jacobian : (..., m, k) ndarray
    variances : (k,) or (..., k) ndarray
        Input variances σ².

    Returns
    -------
    (..., m, m) ndarray
    """
    J = np.asarray(jacobian)
    v = np.asarray(variances, dtype=float)
    return np.einsum("...ik,...k,...jk->...ij", J, np.broadcast_to(v, J.shape[:-2] + J.shape[-1:]), J)
