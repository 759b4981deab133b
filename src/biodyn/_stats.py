"""Medians with NumPy's numbers, without loading ``numpy.ma`` (a base module: no biodyn import).

``np.median`` checks its result for NaN through ``np.ma.isMaskedArray``, ``np.nanmedian`` along an axis of fewer
than 600 samples goes through ``np.ma.median``, and ``np.percentile`` partitions at ``np.unique`` indices, which asks
``np.ma.is_masked``: the first call of any imports ``numpy.ma`` (≈ 12 ms, a fixed cost of every ``biodyn``
command that reads a file). :func:`median`, :func:`nanmedian` and :func:`nanpercentile` compute the same numbers
(bit for bit: the same order statistics and the same arithmetic on them) for plain arrays.
"""
from __future__ import annotations

import warnings

import numpy as np

__all__ = ["median", "nanmedian", "nanpercentile"]


def median(a, /, *, axis: int | None = None):
    """``np.median(a, axis=axis)``: the middle value, or the mean of the two middle values; NaN where a NaN is.

    Parameters
    ----------
    a : array_like
        Values (any real dtype; integers give a float median).
    axis : int or None, keyword-only
        The axis along which the median is taken; ``None``: of all the values.

    Returns
    -------
    float64 scalar or ndarray
        ``a``'s shape without ``axis`` (a NumPy scalar for ``axis=None``); NaN for an empty input, as NumPy's.

    Notes
    -----
    NumPy's own algorithm (``numpy.lib._function_base_impl._median``): ``np.partition`` at the middle index (or the
    two middle ones) and at the last index, the mean of the middle slice, then NaN wherever the last partitioned
    value (the largest, or a NaN) is NaN. Only the masked-array test of NumPy's NaN check is left out: ``a`` is
    never a masked array here.
    """
    a = np.asarray(a)
    if a.size == 0:  # NumPy's own path: the mean of an empty slice (NaN and its RuntimeWarning)
        return np.median(a, axis=axis)
    sz = a.size if axis is None else a.shape[axis]
    kth = [sz // 2 - 1, sz // 2] if sz % 2 == 0 else [(sz - 1) // 2]
    supports_nans = np.issubdtype(a.dtype, np.inexact) or a.dtype.kind in "Mm"
    if supports_nans:
        kth.append(-1)
    part = np.partition(a, kth, axis=axis)
    if part.shape == ():
        return part.item()
    ax = 0 if axis is None else axis
    index = part.shape[ax] // 2
    indexer: list[slice] = [slice(None)] * part.ndim
    indexer[ax] = slice(index, index + 1) if part.shape[ax] % 2 == 1 else slice(index - 1, index + 1)
    result = np.mean(part[tuple(indexer)], axis=ax)
    if supports_nans:
        potential_nans = part.take(-1, axis=ax)
        n = np.isnan(potential_nans)
        if n.any():
            if isinstance(result, np.generic):
                return potential_nans
            np.copyto(result, potential_nans, where=n)
    return result


def nanmedian(a, /, *, axis: int | None = None):
    """``np.nanmedian(a, axis=axis)`` of a float array: the median of the values that are not NaN.

    Parameters
    ----------
    a : array_like
        Float values, NaN where missing.
    axis : int or None, keyword-only
        The axis along which the median is taken; ``None``: of all the values.

    Returns
    -------
    float64 scalar or ndarray
        ``a``'s shape without ``axis``; NaN (with NumPy's ``RuntimeWarning: All-NaN slice encountered``) where
        every value is NaN.

    Notes
    -----
    NumPy's two paths: of all the values (or of a 1-D array), the NaNs are moved to the end as
    ``numpy.lib._nanfunctions_impl._remove_nan_1d`` moves them and :func:`median` is taken of the rest; along an
    axis, the values are sorted with the NaNs last and the low and high middle values of each slice's ``count``
    are averaged, ``(low + high) / 2`` (one value twice for an odd count), as ``np.ma.median`` does for NumPy's
    ``_nanmedian_small``; along an axis of 600 samples or more, the 1-D median of each slice
    (``np.apply_along_axis``, as NumPy). Other dtypes (integers, which have no NaN) go to ``np.nanmedian`` itself.
    """
    a = np.asarray(a)
    if a.dtype.kind != "f" or a.size == 0:
        return np.nanmedian(a, axis=axis)
    if axis is None or a.ndim == 1:
        x = a.ravel()
        c = np.isnan(x)
        s = np.nonzero(c)[0]
        if s.size == x.size:
            warnings.warn("All-NaN slice encountered", RuntimeWarning, stacklevel=2)
            return np.float64(np.nan) if x.dtype == np.float64 else x.dtype.type(np.nan)
        if s.size:
            x = x.copy()
            enonan = x[-s.size:][~c[-s.size:]]
            x[s[:enonan.size]] = enonan
            x = x[:-s.size]
        return median(x)
    if a.shape[axis] >= 600:
        return np.apply_along_axis(nanmedian, axis, a)
    ax = axis % a.ndim
    asorted = np.sort(a, axis=ax)  # NaNs last, as np.ma.sort puts the masked values (filled with inf) last
    counts = np.sum(~np.isnan(a), axis=ax, keepdims=True)
    h = counts // 2
    lo = np.where(counts % 2 == 1, h, h - 1)
    empty = counts == 0
    low_high = np.take_along_axis(asorted, np.concatenate([np.where(empty, 0, lo), np.where(empty, 0, h)], axis=ax),
                                  axis=ax)
    out = np.sum(low_high, axis=ax) / 2.0
    if empty.any():
        for _ in range(int(np.count_nonzero(empty))):
            warnings.warn("All-NaN slice encountered", RuntimeWarning, stacklevel=2)
        out = np.where(np.squeeze(empty, axis=ax), np.nan, out)
    return out


def _nan_removed(x: np.ndarray) -> np.ndarray:
    """A 1-D float array without its NaNs, the last values moved into their places (NumPy's ``_remove_nan_1d``)."""
    c = np.isnan(x)
    s = np.nonzero(c)[0]
    if s.size == 0:
        return x
    x = x.copy()
    enonan = x[-s.size:][~c[-s.size:]]
    x[s[:enonan.size]] = enonan
    return x[:-s.size]


def _percentile_1d(x: np.ndarray, p) -> float:
    """The linear-method quantile ``p`` (0 … 1) of a 1-D float array without NaN, as NumPy's ``_quantile``."""
    n = x.shape[0]
    v = np.asanyarray((n - 1) * p)
    prev = np.floor(v)
    nxt = np.add(prev, 1)
    if v >= n - 1:
        prev, nxt = np.asanyarray(-1.0), np.asanyarray(-1.0)
    elif v < 0:
        prev, nxt = np.asanyarray(0.0), np.asanyarray(0.0)
    i_prev, i_next = prev.astype(np.intp), nxt.astype(np.intp)
    x = x.copy()
    x.partition(np.array(sorted({0, -1, int(i_prev), int(i_next)}), dtype=np.intp), axis=0)  # np.unique's kth
    lo, hi = x[i_prev], x[i_next]
    gamma = float(np.asanyarray(v - i_prev, dtype=v.dtype))
    diff = hi - lo
    out = np.add(lo, diff * gamma, out=...)
    np.subtract(hi, diff * (1 - gamma), out=out, where=gamma >= 0.5, casting="unsafe", dtype=type(out.dtype))
    return out[()]


def nanpercentile(a, q: float, /, *, axis: int | None = None):
    """``np.nanpercentile(a, q, axis=axis)`` (``method="linear"``) of a float array, for one percentile ``q``.

    Parameters
    ----------
    a : array_like
        Float values, NaN where missing.
    q : float
        Percentile, 0 … 100.
    axis : int or None, keyword-only
        The axis along which it is taken; ``None``: of all the values.

    Returns
    -------
    float64 scalar or ndarray
        ``a``'s shape without ``axis``; NaN where every value is NaN.

    Notes
    -----
    NumPy's path, one slice at a time: the NaNs removed (as ``_remove_nan_1d``), then of the ``n`` values left the
    virtual index ``v = (n − 1)·p`` with ``p = q / 100`` (Hyndman and Fan's 7th method), ``i = ⌊v⌋`` (0 below the
    first value, the last from ``n − 1`` on), the same ``np.partition``, ``g = v − i``, and ``x_i + (x_{i+1} −
    x_i)·g``, or ``x_{i+1} − (x_{i+1} − x_i)·(1 − g)`` for ``g ≥ 0.5`` (NumPy's ``_lerp``). Other dtypes, several
    percentiles, a ``q`` that is not a Python number or is outside 0 … 100 go to ``np.nanpercentile`` itself.
    """
    a = np.asarray(a)
    if a.dtype != np.float64 or a.size == 0 or type(q) not in (int, float) or not 0 <= q <= 100:
        return np.nanpercentile(a, q, axis=axis)
    p = np.true_divide(q, 100)
    if axis is None or a.ndim == 1:
        x = _nan_removed(a.ravel())
        return _percentile_1d(x, p) if x.size else np.float64(np.nan)
    x = np.moveaxis(a, axis, -1)
    out = np.empty(x.shape[:-1])
    for idx in np.ndindex(out.shape):
        xi = _nan_removed(x[idx])
        out[idx] = _percentile_1d(xi, p) if xi.size else np.nan
    return out
