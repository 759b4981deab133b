"""Centred finite differences (Cahouët et al. 2002, eq. 4 and §2.3.2)."""
from __future__ import annotations

import numpy as np

from biodyn.errors import ConfigError

__all__ = ["differentiate_centred", "differentiate_centred_second"]


def _check(x, fs_hz, need):
    x = np.asarray(x, dtype=float)
    if fs_hz is None or fs_hz <= 0:
        raise ConfigError(f"fs_hz must be a positive sampling rate [Hz], found {fs_hz!r}")
    if x.shape[0] < need:
        raise ConfigError(f"need at least {need} samples to differentiate, found {x.shape[0]}")
    return x


def differentiate_centred(x, /, *, fs_hz: float, edge: str = "one-sided") -> np.ndarray:
    """First derivative by the centred difference ``(x[t+1] - x[t-1]) * fs / 2``.

    Parameters
    ----------
    x : (N, ...) ndarray
        Samples, time first.
    fs_hz : float, keyword-only
        Sampling rate Δf_e [Hz].
    edge : {"one-sided", "nan"}, keyword-only
        First and last sample: second-order one-sided differences
        ``(-3x0 + 4x1 - x2) fs/2`` (and mirror), or NaN.

    Returns
    -------
    (N, ...) ndarray
    """
    x = _check(x, fs_hz, 3)
    d = np.empty_like(x)
    d[1:-1] = (x[2:] - x[:-2]) * fs_hz / 2.0
    if edge == "one-sided":
        d[0] = (-3 * x[0] + 4 * x[1] - x[2]) * fs_hz / 2.0
        d[-1] = (3 * x[-1] - 4 * x[-2] + x[-3]) * fs_hz / 2.0
    elif edge == "nan":
        d[0] = d[-1] = np.nan
    else:
        raise ConfigError(f"edge must be 'one-sided' or 'nan', found {edge!r}")
    return d


def differentiate_centred_second(x, /, *, fs_hz: float, step: int = 2, edge: str = "one-sided") -> np.ndarray:
    """Second derivative by the centred difference over ±``step`` samples.

    With the default ``step=2`` this is eq. (4) of Cahouët et al. (2002):
    ``δ(θ) = Δf_e²/4 · (θ[t-2] - 2θ[t] + θ[t+2])``. ``step=1`` gives the usual 3-point formula.

    Parameters
    ----------
    x : (N, ...) ndarray
        Samples, time first.
    fs_hz : float, keyword-only
        Sampling rate Δf_e [Hz].
    step : int, keyword-only
        Half-width of the stencil in samples.
    edge : {"one-sided", "nan"}, keyword-only
        The first and last ``step`` samples: the same stencil shifted inward (second derivative of the nearest
        centred point is *not* used; instead the one-sided 4-point formula ``(2x0 - 5x1 + 4x2 - x3) fs²`` on the
        samples at spacing 1), or NaN.

    Returns
    -------
    (N, ...) ndarray

    References
    ----------
    Cahouët, V., Martin, L., Amarantini, D. (2002). J. Biomech. 35, 1507–1513. doi:10.1016/S0021-9290(02)00176-8
    """
    x = _check(x, fs_hz, 2 * step + 1)
    h2 = (step / fs_hz) ** 2
    d = np.empty_like(x)
    d[step:-step] = (x[: -2 * step] - 2 * x[step:-step] + x[2 * step:]) / h2
    if edge == "one-sided":
        if x.shape[0] < step + 4:
            raise ConfigError("too few samples for one-sided edges; use edge='nan'")
        f2 = fs_hz**2
        for i in range(step):
            d[i] = (2 * x[i] - 5 * x[i + 1] + 4 * x[i + 2] - x[i + 3]) * f2
            j = -1 - i
            d[j] = (2 * x[j] - 5 * x[j - 1] + 4 * x[j - 2] - x[j - 3]) * f2
    elif edge == "nan":
        d[:step] = np.nan
        d[-step:] = np.nan
    else:
        raise ConfigError(f"edge must be 'one-sided' or 'nan', found {edge!r}")
    return d
