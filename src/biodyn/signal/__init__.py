"""Signal processing: zero-lag Butterworth, centred differences (more in submodules).

Each name is imported from its module on first access.
"""
from __future__ import annotations

from biodyn._lazy import lazy_attributes

__all__ = [
    "filter_butterworth",
    "butterworth_design_cutoff",
    "differentiate_centred",
    "differentiate_centred_second",
    "ResidualAnalysis",
    "select_cutoff_residual",
    "BSplineFit",
    "fit_bspline",
    "compute_ssa_spectrum",
    "filter_ssa",
    "Gap",
    "find_gaps",
    "fill_gaps",
    "resample",
]

#: name -> module defining it (imported on first access)
_LAZY = {
    "BSplineFit": "bspline",
    "fit_bspline": "bspline",
    "differentiate_centred": "differentiate",
    "differentiate_centred_second": "differentiate",
    "butterworth_design_cutoff": "filters",
    "filter_butterworth": "filters",
    "Gap": "gaps",
    "fill_gaps": "gaps",
    "find_gaps": "gaps",
    "resample": "resampling",
    "ResidualAnalysis": "residual",
    "select_cutoff_residual": "residual",
    "compute_ssa_spectrum": "ssa",
    "filter_ssa": "ssa",
}


__getattr__, __dir__ = lazy_attributes(__name__, _LAZY, globals(), __all__)
