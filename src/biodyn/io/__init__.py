"""File input/output: C3D (through ezc3d), OpenSim .trc/.mot/.sto and ExternalLoads XML, units.

All readers return SI values (m, rad, N, N·m) and raise :class:`biodyn.errors.InputFileError` naming the file
and the position for truncated or corrupt input. ezc3d and OpenSim are imported inside the functions that need
them, never at ``import biodyn.io`` time; each name below is imported from its module on first access (reading a
``.trc`` loads neither the C3D nor the XML modules).
"""
from __future__ import annotations

from biodyn._lazy import lazy_attributes

__all__ = [
    "read_c3d",
    "resample_force_plate",
    "read_trc",
    "write_trc",
    "read_mot",
    "write_mot",
    "read_sto",
    "write_sto",
    "ExternalForceSpec",
    "ExternalLoadsSpec",
    "read_external_loads",
    "write_external_loads",
    "build_external_wrenches",
    "detect_length_unit",
    "detect_angle_unit",
    "is_rotational_label",
]

#: name -> module defining it (imported on first access)
_LAZY = {
    "read_c3d": "c3d",
    "resample_force_plate": "c3d",
    "ExternalForceSpec": "external_loads",
    "ExternalLoadsSpec": "external_loads",
    "build_external_wrenches": "external_loads",
    "read_external_loads": "external_loads",
    "write_external_loads": "external_loads",
    "read_mot": "opensim_files",
    "read_sto": "opensim_files",
    "read_trc": "opensim_files",
    "write_mot": "opensim_files",
    "write_sto": "opensim_files",
    "write_trc": "opensim_files",
    "detect_angle_unit": "units",
    "detect_length_unit": "units",
    "is_rotational_label": "units",
}


__getattr__, __dir__ = lazy_attributes(__name__, _LAZY, globals(), __all__)
