"""Engines: the only package that knows a multibody library (Pinocchio, OpenSim, natural coordinates).

Every other package talks to a model through :class:`Engine` methods only — sizes and names, configuration
moves (``integrate``/``difference``/``neutral``), inverse and forward dynamics with :class:`ExternalWrench` loads,
derivatives, body placements and Jacobians, and the trajectory methods (``*_batch``) — and never asks which
engine it has. :class:`Engine`'s default methods are slow but correct (central differences through
``integrate``, loops over frames); :class:`PinocchioEngine` overrides them with Pinocchio's analytic algorithms.

The engine classes are imported on first use (``biodyn.engines.PinocchioEngine`` loads Pinocchio then), so
importing this package loads neither Pinocchio nor OpenSim.
"""
from __future__ import annotations

from biodyn._lazy import lazy_attributes
from biodyn.engines._base import (
    CAPABILITIES,
    Engine,
    EngineOps,
    ExternalWrench,
    as_engine,
    check_vector,
    spatial_force_at_origin,
    wrench_vectors,
)

__all__ = [
    "CAPABILITIES",
    "Engine",
    "EngineOps",
    "ExternalWrench",
    "MatrixREngine",
    "OpenSimEngine",
    "PinocchioEngine",
    "as_engine",
    "build_18seg",
    "build_matrix_r_18seg",
    "build_pinocchio_model",
    "build_opensim_model",
    "build_pinocchio_planar_model",
    "check_vector",
    "compute_acceleration_term_dense",
    "compute_independent_coordinates",
    "compute_opensim_velocity_map",
    "compute_pinocchio_configuration",
    "compute_pinocchio_velocity_map",
    "compute_velocity_transform",
    "compute_velocity_transform_dense",
    "convert_pinocchio_state_to_opensim",
    "load_opensim_model",
    "name_opensim_coordinates",
    "spatial_force_at_origin",
    "wrench_vectors",
]

#: name -> private module defining it (imported on first access)
_LAZY = {
    "PinocchioEngine": "_pinocchio",
    "OpenSimEngine": "_opensim",
    "load_opensim_model": "_opensim",
    "MatrixREngine": "_natural",
    "build_matrix_r_18seg": "_natural",
    "build_pinocchio_model": "_pinocchio_build",
    "build_18seg": "_pinocchio_build",
    "build_pinocchio_planar_model": "_pinocchio_build",
    "build_opensim_model": "_opensim_build",
    "name_opensim_coordinates": "_opensim_build",
    "compute_opensim_velocity_map": "_opensim_build",
    "convert_pinocchio_state_to_opensim": "_opensim_build",
    "compute_velocity_transform": "_natural",
    "compute_velocity_transform_dense": "_natural",
    "compute_acceleration_term_dense": "_natural",
    "compute_pinocchio_configuration": "_natural",
    "compute_independent_coordinates": "_natural",
    "compute_pinocchio_velocity_map": "_natural",
}


__getattr__, __dir__ = lazy_attributes(__name__, _LAZY, globals(), __all__)
