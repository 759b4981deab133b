"""Residuals graded against OpenSim's simulation checklist (peak and RMS residual force and moment).

The thresholds are those of the OpenSim documentation's checklist for evaluating a simulation, residual
reduction (RRA) items: "Are the peak residual forces less than 10–25 N? Are the RMS residual forces less than
5–15 N? Are the peak residual moments less than 75 N·m? Are the RMS residual moments less than 50 N·m?"
A value at or below the lower bound of a range is graded ``pass``, within the range ``marginal``, above it
``fail``; a single threshold has no marginal band.

References
----------
OpenSim documentation, "Simulation with OpenSim – Best Practices", section *Evaluating your simulation*
(checklist), https://simtk-confluence.stanford.edu:8443/display/OpenSim/Simulation+with+OpenSim+-+Best+Practices
(also opensimconfluence.atlassian.net/wiki/spaces/OpenSim/pages/53087686).
Hicks, J.L., Uchida, T.K., Seth, A., Rajagopal, A., Delp, S.L. (2015). Is my model good enough? Best practices
for verification and validation of musculoskeletal models and simulations of movement. J. Biomech. Eng. 137,
020905. doi:10.1115/1.4029304
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Threshold", "OPENSIM_RESIDUAL_THRESHOLDS", "grade_value", "grade_residuals"]


@dataclass(frozen=True)
class Threshold:
    """One checklist item: ``value <= good`` passes, ``good < value <= limit`` is marginal, above ``limit`` fails."""

    quantity: str
    statistic: str
    good: float
    limit: float
    unit: str


#: OpenSim checklist, RRA items (see the module docstring for the source).
OPENSIM_RESIDUAL_THRESHOLDS = (
    Threshold("force", "peak", 10.0, 25.0, "N"),
    Threshold("force", "rms", 5.0, 15.0, "N"),
    Threshold("moment", "peak", 75.0, 75.0, "N·m"),
    Threshold("moment", "rms", 50.0, 50.0, "N·m"),
)


def grade_value(value: float, /, *, threshold: Threshold) -> str:
    """``"pass"``, ``"marginal"`` or ``"fail"`` for one statistic (NaN → ``"n/a"``).

    Parameters
    ----------
    value : float
        Peak or RMS residual [N or N·m].
    threshold : Threshold, keyword-only
    """
    if not np.isfinite(value):
        return "n/a"
    if value <= threshold.good:
        return "pass"
    if value <= threshold.limit:
        return "marginal"
    return "fail"


def grade_residuals(force, moment, /, *, force_labels=(), moment_labels=(),
                    thresholds=OPENSIM_RESIDUAL_THRESHOLDS) -> list[dict]:
    """Peak and RMS of each residual component, graded against the checklist.

    Parameters
    ----------
    force : (N, k) ndarray
        Residual force components [N] (e.g. the root/pelvis residual actuator forces, or measured − predicted
        ground reaction), NaN rows ignored.
    moment : (N, m) ndarray
        Residual moment components [N·m].
    force_labels, moment_labels : sequence of str, keyword-only
        Component names (default ``F0, F1 ...`` / ``M0, M1 ...``).
    thresholds : sequence of Threshold, keyword-only

    Returns
    -------
    list of dict
        One row per component and statistic: ``component``, ``quantity``, ``statistic``, ``value``, ``unit``,
        ``good``, ``limit``, ``grade``.
    """
    rows = []
    for quantity, data, labels, prefix in (("force", force, force_labels, "F"), ("moment", moment, moment_labels, "M")):
        x = np.asarray(data, dtype=float)
        if x.size == 0:
            continue
        x = x.reshape(x.shape[0], -1)
        names = list(labels) or [f"{prefix}{i}" for i in range(x.shape[1])]
        for j, name in enumerate(names):
            col = x[:, j][np.isfinite(x[:, j])]
            stats = {"peak": float(np.max(np.abs(col))) if col.size else float("nan"),
                     "rms": float(np.sqrt(np.mean(col**2))) if col.size else float("nan")}
            for th in thresholds:
                if th.quantity != quantity:
                    continue
                v = stats[th.statistic]
                rows.append({"component": name, "quantity": quantity, "statistic": th.statistic, "value": v,
                             "unit": th.unit, "good": th.good, "limit": th.limit,
                             "grade": grade_value(v, threshold=th)})
    return rows
