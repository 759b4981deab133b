"""biodyn.anthropometry — body-segment parameters from height and mass (Winter/Dempster tables)."""
from biodyn.anthropometry.winter import (
    DEMPSTER_WINTER,
    WINTER_HEIGHT_FRACTIONS,
    SegmentParameters,
    build_cahouet_model,
    combine_segments,
    compute_segment_parameters,
)

__all__ = [
    "DEMPSTER_WINTER",
    "WINTER_HEIGHT_FRACTIONS",
    "SegmentParameters",
    "build_cahouet_model",
    "combine_segments",
    "compute_segment_parameters",
]
