"""Choice of a low-pass cut-off by Winter's residual analysis."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from biodyn._stats import median
from biodyn.errors import ConfigError, ShapeError
from biodyn.signal.filters import filter_butterworth

__all__ = ["ResidualAnalysis", "select_cutoff_residual"]


@dataclass(frozen=True)
class ResidualAnalysis:
    """Outcome of :func:`select_cutoff_residual`.

    Attributes
    ----------
    cutoff_hz : float
        The chosen net cut-off [Hz] (for multi-channel input: the median of the per-channel cut-offs).
    per_channel_hz : (C,) ndarray
        Cut-off chosen for each channel [Hz].
    noise_rms : (C,) ndarray
        Intercept of the fitted noise line: estimated RMS of the noise per channel (signal units).
    candidates_hz : (K,) ndarray
        Cut-offs tried [Hz].
    residual_rms : (K, C) ndarray
        RMS difference between raw and filtered signal at each candidate.
    """

    cutoff_hz: float
    per_channel_hz: np.ndarray
    noise_rms: np.ndarray
    candidates_hz: np.ndarray
    residual_rms: np.ndarray


def select_cutoff_residual(x, /, *, fs_hz: float, order: int = 4, f_min_hz: float = 1.0,
                           f_max_fraction: float = 0.4, fit_from_fraction: float = 0.2,
                           step_hz: float = 0.5) -> ResidualAnalysis:
    r"""Pick the Butterworth cut-off where the signal distortion balances the noise passed (Winter's residual analysis).

    Parameters
    ----------
    x : (N,) or (N, C) array_like
        Raw (noisy) signals, time first, no NaN.
    fs_hz : float, keyword-only
        Sampling rate [Hz].
    order : int, keyword-only
        Order of the zero-lag filter used (:func:`biodyn.signal.filter_butterworth`). Default 4.
    f_min_hz : float, keyword-only
        Lowest candidate cut-off [Hz]. Default 1.
    f_max_fraction : float, keyword-only
        Highest candidate cut-off as a fraction of ``fs_hz``. Default 0.4.
    fit_from_fraction : float, keyword-only
        The noise line is fitted to the residuals of candidates from ``fit_from_fraction · fs_hz`` to the highest
        candidate, where the residual is dominated by the (assumed white) noise. Default 0.2.
    step_hz : float, keyword-only
        Spacing of the candidates [Hz]. Default 0.5.

    Returns
    -------
    ResidualAnalysis

    Notes
    -----
    For each candidate :math:`f_c`, :math:`R(f_c) = \sqrt{\tfrac1N\sum_i (x_i - \hat x_i(f_c))^2}`. At high
    :math:`f_c` the residual is almost only noise and falls linearly with :math:`f_c`; the straight line
    :math:`R \approx a + b f_c` fitted there (least squares) extrapolates to :math:`a`, the RMS of the noise. The
    chosen cut-off is the lowest candidate with :math:`R(f_c) \le a`: the filter then removes about as much signal
    as the noise it lets through (Winter 2009, §3.4.4.4). With several channels the median of the per-channel
    cut-offs is returned, so that one filter can be applied to all of them (rigid-segment consistency).

    References
    ----------
    Winter, D.A. (2009). Biomechanics and Motor Control of Human Movement, 4th ed., §3.4.4.4. Wiley.
    doi:10.1002/9780470549148
    """
    a = np.asarray(x, dtype=float)
    if a.ndim == 1:
        a = a[:, None]
    if a.ndim != 2:
        raise ShapeError(f"residual analysis needs (N,) or (N, C) signals, found shape {a.shape}")
    if not 0 < fit_from_fraction < f_max_fraction < 0.5:
        raise ConfigError("need 0 < fit_from_fraction < f_max_fraction < 0.5, found "
                          f"fit_from_fraction={fit_from_fraction!r}, f_max_fraction={f_max_fraction!r}")
    cands = np.arange(f_min_hz, f_max_fraction * fs_hz + 1e-9, step_hz)
    fit = cands >= fit_from_fraction * fs_hz
    if fit.sum() < 3 or cands.size < 5:
        raise ConfigError(f"too few candidate cut-offs ({cands.size}, {fit.sum()} in the fit range); "
                          "lower step_hz or f_min_hz")
    res = np.empty((cands.size, a.shape[1]))
    for k, fc in enumerate(cands):
        res[k] = np.sqrt(np.mean((a - filter_butterworth(a, cutoff_hz=float(fc), order=order, fs_hz=fs_hz)) ** 2,
                                 axis=0))
    design = np.column_stack([np.ones(fit.sum()), cands[fit]])
    coef, *_ = np.linalg.lstsq(design, res[fit], rcond=None)
    noise = coef[0]
    per = np.empty(a.shape[1])
    for c in range(a.shape[1]):
        below = np.flatnonzero(res[:, c] <= noise[c])
        per[c] = cands[below[0]] if below.size else cands[-1]
    return ResidualAnalysis(cutoff_hz=float(median(per)), per_channel_hz=per, noise_rms=noise,
                            candidates_hz=cands, residual_rms=res)
