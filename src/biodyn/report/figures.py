"""Report figures: kinematics, ground reactions, joint moments with uncertainty bands, residuals, tracking errors.

Every function takes arrays (time first) and returns a :class:`matplotlib.figure.Figure` built without pyplot
(no global state, no display needed); :func:`biodyn.report.html.figure_to_data_uri` embeds it in the report.
"""
from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

__all__ = [
    "plot_kinematics",
    "plot_ground_reactions",
    "plot_joint_moments",
    "plot_residuals",
    "plot_tracking_errors",
]

_COLOURS = {"measured": "k", "top_down": "tab:blue", "bottom_up": "tab:orange", "optimal": "tab:green",
            "differentiated": "tab:blue", "open_loop": "tab:red", "pd": "tab:purple", "ctc": "tab:green",
            "truth": "0.5"}


def _grid(n: int, /, *, ncols: int = 3, height: float = 2.4):
    from matplotlib.figure import Figure

    ncols = max(1, min(ncols, n))
    nrows = int(np.ceil(n / ncols))
    fig = Figure(figsize=(3.6 * ncols, height * nrows), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False).ravel()
    for ax in axes[n:]:
        ax.set_visible(False)
    return fig, axes[:n]


def _finish(fig, axes, xlabel="time [s]"):
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.set_xlabel(xlabel)
    handles, labels = axes[0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="outside lower center", ncols=min(len(labels), 5), frameon=False)
    return fig


def plot_kinematics(time, q, /, *, labels: Sequence[str], unit: str = "rad", truth=None):
    """Joint coordinates over time, one panel per coordinate.

    Parameters
    ----------
    time : (N,) ndarray [s]
    q : (N, nq) ndarray
        Coordinates from inverse kinematics [``unit``].
    labels : sequence of str, keyword-only
        Coordinate names (nq).
    unit : str, keyword-only
        ``"rad"`` values are drawn in degrees.
    truth : (N, nq) ndarray, keyword-only
        Known true coordinates (synthetic trials), drawn dashed.
    """
    q = np.asarray(q, dtype=float)
    scale, shown = (180.0 / np.pi, "deg") if unit == "rad" else (1.0, unit)
    fig, axes = _grid(len(labels))
    for j, ax in enumerate(axes):
        if truth is not None:
            ax.plot(time, np.asarray(truth)[:, j] * scale, "--", color=_COLOURS["truth"], lw=1, label="truth")
        ax.plot(time, q[:, j] * scale, color="tab:blue", lw=1.2, label="inverse kinematics")
        ax.set_title(labels[j])
        ax.set_ylabel(f"[{shown}]")
    return _finish(fig, axes)


def plot_ground_reactions(time, measured, predicted: Mapping[str, np.ndarray], /, *, labels: Sequence[str],
                          units: Sequence[str]):
    """Ground reactions measured by the plate vs predicted by each method.

    Parameters
    ----------
    time : (N,) ndarray [s]
    measured : (N, k) ndarray
        Plate components (NaN columns = channel missing) [N, N·m].
    predicted : mapping str -> (N, k) ndarray
        Method name -> predicted components.
    labels, units : sequence of str, keyword-only
        Component names and units (k).
    """
    measured = np.asarray(measured, dtype=float)
    fig, axes = _grid(len(labels))
    for j, ax in enumerate(axes):
        if np.isfinite(measured[:, j]).any():
            ax.plot(time, measured[:, j], color=_COLOURS["measured"], lw=1.6, label="measured (plate)")
        else:
            ax.text(0.5, 0.9, "channel missing", transform=ax.transAxes, ha="center", color="tab:red")
        for name, p in predicted.items():
            ax.plot(time, np.asarray(p)[:, j], color=_COLOURS.get(name), lw=1, label=f"predicted: {name}")
        ax.set_title(labels[j])
        ax.set_ylabel(f"[{units[j]}]")
    return _finish(fig, axes)


def plot_joint_moments(time, moments: Mapping[str, np.ndarray], /, *, labels: Sequence[str],
                       sigma: Mapping[str, np.ndarray] | None = None, truth=None, k_sigma: float = 2.0):
    """Joint moments by each method, with ±``k_sigma``·σ uncertainty bands.

    Parameters
    ----------
    time : (N,) ndarray [s]
    moments : mapping str -> (N, nj) ndarray
        Method name -> joint moments [N·m].
    labels : sequence of str, keyword-only
        Joint names (nj).
    sigma : mapping str -> (N, nj) ndarray, keyword-only
        Standard uncertainty of each method's moments [N·m] (drawn as a shaded band).
    truth : (N, nj) ndarray, keyword-only
        Known true moments (synthetic trials), drawn dashed.
    k_sigma : float, keyword-only
        Coverage factor of the bands (2 ≈ 95 %).
    """
    fig, axes = _grid(len(labels))
    for j, ax in enumerate(axes):
        if truth is not None:
            ax.plot(time, np.asarray(truth)[:, j], "--", color=_COLOURS["truth"], lw=1, label="truth")
        for name, m in moments.items():
            m = np.asarray(m, dtype=float)
            c = _COLOURS.get(name)
            if sigma is not None and name in sigma:
                s = np.asarray(sigma[name])[:, j]
                ax.fill_between(time, m[:, j] - k_sigma * s, m[:, j] + k_sigma * s, color=c, alpha=0.2, lw=0)
            ax.plot(time, m[:, j], color=c, lw=1.1, label=name)
        ax.set_title(f"{labels[j]} moment")
        ax.set_ylabel("[N·m]")
    return _finish(fig, axes)


def plot_residuals(time, residuals: Mapping[str, np.ndarray], /, *, labels: Sequence[str], units: Sequence[str]):
    """Residual force/moment components (the wrench no joint can supply) for each method.

    Parameters
    ----------
    time : (N,) ndarray [s]
    residuals : mapping str -> (N, k) ndarray
        Method name -> residual components.
    labels, units : sequence of str, keyword-only
    """
    fig, axes = _grid(len(labels))
    for j, ax in enumerate(axes):
        for name, r in residuals.items():
            ax.plot(time, np.asarray(r)[:, j], color=_COLOURS.get(name), lw=1, label=name)
        ax.axhline(0.0, color="0.6", lw=0.8)
        ax.set_title(f"residual {labels[j]}")
        ax.set_ylabel(f"[{units[j]}]")
    return _finish(fig, axes)


def plot_tracking_errors(errors: Mapping[str, tuple], /, *, labels: Sequence[str], unit: str = "rad"):
    """Tracking error (simulated − reference) per coordinate, one curve per drive.

    Parameters
    ----------
    errors : mapping str -> (time (M,), error (M, nq))
        Drive name -> its own time axis [s] and coordinate errors [``unit``] (a diverged run is shorter).
    labels : sequence of str, keyword-only
        Coordinate names (nq).
    unit : str, keyword-only
        ``"rad"`` errors are drawn in degrees on a symmetric log scale.
    """
    scale, shown = (180.0 / np.pi, "deg") if unit == "rad" else (1.0, unit)
    fig, axes = _grid(len(labels))
    for j, ax in enumerate(axes):
        for name, (t, e) in errors.items():
            ax.plot(t, np.asarray(e)[:, j] * scale, color=_COLOURS.get(name), lw=1, label=name)
        ax.set_yscale("symlog", linthresh=1e-6)
        ax.set_title(f"{labels[j]} error")
        ax.set_ylabel(f"[{shown}]")
    return _finish(fig, axes)
