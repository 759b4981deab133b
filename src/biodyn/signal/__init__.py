"""Signal processing: zero-lag Butterworth, centred differences (more in submodules)."""
from biodyn.signal.filters import butterworth_design_cutoff, filter_butterworth
from biodyn.signal.differentiate import differentiate_centred, differentiate_centred_second
from biodyn.signal.residual import ResidualAnalysis, select_cutoff_residual

__all__ = [
    "filter_butterworth",
    "butterworth_design_cutoff",
    "differentiate_centred",
    "differentiate_centred_second",
    "ResidualAnalysis",
    "select_cutoff_residual",
]
