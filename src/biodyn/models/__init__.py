"""biodyn.models — built-in multibody models (pure-data specs + builders) and marker sets.

Importing this package does not import Pinocchio; the builders import it when called.
"""
from biodyn.models.calibration import CalibrationResult, PoseFit, calibrate_markerset, fit_pose_to_markers
from biodyn.models.markersets import (
    BUILTIN_MARKERSETS,
    Marker,
    MarkerSet,
    load_markerset,
    read_markerset_toml,
    write_markerset_toml,
)
from biodyn.models.planar import (
    FootSegment,
    PlanarChainModel,
    build_pinocchio_planar_model,
    compute_ankle_matrices,
    compute_ankle_wrench,
    compute_ground_reaction,
)
from biodyn.models.segments18 import (
    Geometry,
    ModelSpec,
    Segment,
    build_18seg,
    build_pinocchio_model,
    segments18_spec,
    standing_configuration,
)

__all__ = [
    "FootSegment",
    "PlanarChainModel",
    "build_pinocchio_planar_model",
    "compute_ankle_matrices",
    "compute_ankle_wrench",
    "compute_ground_reaction",
    "Geometry",
    "ModelSpec",
    "Segment",
    "build_18seg",
    "build_pinocchio_model",
    "segments18_spec",
    "standing_configuration",
    "BUILTIN_MARKERSETS",
    "Marker",
    "MarkerSet",
    "load_markerset",
    "read_markerset_toml",
    "write_markerset_toml",
    "CalibrationResult",
    "PoseFit",
    "calibrate_markerset",
    "fit_pose_to_markers",
]
