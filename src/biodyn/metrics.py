"""Error metrics between signals (Cahouët et al. 2002, eq. 10′), time on the first axis.

References
----------
Cahouët, V., Martin, L., Amarantini, D. (2002). J. Biomech. 35, 1507–1513. doi:10.1016/S0021-9290(02)00176-8
"""
from __future__ import annotations

import numpy as np

from biodyn.errors import DataGapError, ShapeError

__all__ = ["compute_rms_error", "compute_relative_rms_error"]


def _pair(s1, s2):
    a = np.asarray(s1, dtype=float)
    b = np.asarray(s2, dtype=float)
    if a.shape != b.shape or a.ndim == 0 or a.shape[0] < 1:
        raise ShapeError(f"signals must have the same shape (N, ...), found {a.shape} and {b.shape}")
    for name, x in (("s1", a), ("s2", b)):
        bad = ~np.isfinite(x)
        if bad.any():
            raise DataGapError(f"{name} is not finite at sample {int(np.argwhere(bad)[0][0])} "
                               f"({int(bad.reshape(bad.shape[0], -1).any(axis=1).sum())} samples); compare only the "
                               "finite samples, e.g. m = np.isfinite(s1).all(1) & np.isfinite(s2).all(1)")
    return a, b


def compute_rms_error(s1, s2, /) -> np.ndarray:
    """Absolute RMS error ``sqrt(mean_t (s1 - s2)²)`` per channel.

    Parameters
    ----------
    s1, s2 : (N, ...) ndarray
        Signals on the same (uniform) time base; the time average of eq. (10′) is the sample mean.

    Returns
    -------
    (...) ndarray or float
        Same unit as the signals.

    Raises
    ------
    ShapeError
        Different shapes, or no samples.
    DataGapError
        NaN or infinite samples.
    """
    a, b = _pair(s1, s2)
    return np.sqrt(np.mean((a - b) ** 2, axis=0))


def compute_relative_rms_error(s1, s2, /) -> np.ndarray:
    """Relative RMS error of eq. (10′) [%] per channel.

    ``100 · sqrt(mean_t (s1 - s2)²) / (½ Σ_i (max s_i - min s_i))``: the RMS difference normalised by the mean of
    the two signals' peak-to-peak amplitudes.

    Parameters
    ----------
    s1, s2 : (N, ...) ndarray

    Returns
    -------
    (...) ndarray or float
        [%]; ``inf`` where both signals are constant and differ, ``nan`` where they are constant and equal.
    """
    a, b = _pair(s1, s2)
    ptp = 0.5 * (np.ptp(a, axis=0) + np.ptp(b, axis=0))
    with np.errstate(divide="ignore", invalid="ignore"):
        return 100.0 * compute_rms_error(a, b) / ptp
