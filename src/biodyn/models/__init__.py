"""biodyn.models — built-in multibody models as engine-neutral specs, and marker sets.

The engines built from them (``build_18seg``, ``build_pinocchio_model``, ``build_pinocchio_planar_model``) live in
:mod:`biodyn.engines`; their old names here are deprecated. Each name below is imported from its module on first
access (``biodyn id`` on the 18-segment model loads neither the planar chain nor its tables).
"""
from importlib import import_module

from biodyn._deprecation import moved

__all__ = [
    "FootSegment",
    "PlanarChainModel",
    "compute_ankle_matrices",
    "compute_ankle_wrench",
    "compute_ground_reaction",
    "Geometry",
    "ModelSpec",
    "Segment",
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

#: name -> module defining it (imported on first access)
_LAZY = {
    "CalibrationResult": "calibration",
    "PoseFit": "calibration",
    "calibrate_markerset": "calibration",
    "fit_pose_to_markers": "calibration",
    "BUILTIN_MARKERSETS": "markersets",
    "Marker": "markersets",
    "MarkerSet": "markersets",
    "load_markerset": "markersets",
    "read_markerset_toml": "markersets",
    "write_markerset_toml": "markersets",
    "FootSegment": "planar",
    "PlanarChainModel": "planar",
    "compute_ankle_matrices": "planar",
    "compute_ankle_wrench": "planar",
    "compute_ground_reaction": "planar",
    "Geometry": "segments18",
    "ModelSpec": "segments18",
    "Segment": "segments18",
    "segments18_spec": "segments18",
    "standing_configuration": "segments18",
}

# the Pinocchio builders moved to biodyn.engines (deprecated paths)
_moved = moved(__name__, {n: "biodyn.engines._pinocchio_build" for n in
                          ("build_18seg", "build_pinocchio_model", "build_pinocchio_planar_model")}, stacklevel=3)


def __getattr__(name: str):
    mod = _LAZY.get(name)
    if mod is None:
        return _moved(name)
    value = getattr(import_module(f"biodyn.models.{mod}"), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
