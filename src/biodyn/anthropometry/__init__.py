"""biodyn.anthropometry — body-segment parameters from height and mass (Winter/Dempster and de Leva tables) and
from leg measurements (Vaughan et al.'s regressions)."""
from biodyn.anthropometry.deleva import (
    DELEVA_FEMALE,
    DELEVA_MALE,
    DeLevaSegment,
    ScaledSegment,
    deleva_table,
    scale_deleva_segments,
)
from biodyn.anthropometry.vaughan import LowerLimbMeasurements, LowerLimbSegment, estimate_lower_limb_segments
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
    "DELEVA_FEMALE",
    "DELEVA_MALE",
    "DeLevaSegment",
    "ScaledSegment",
    "deleva_table",
    "scale_deleva_segments",
    "LowerLimbMeasurements",
    "LowerLimbSegment",
    "estimate_lower_limb_segments",
]
