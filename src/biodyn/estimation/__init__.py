"""biodyn.estimation — optimal (weighted least-squares) accelerations and ISO-GUM uncertainty propagation.

Each name is imported from its module on first access.
"""
from __future__ import annotations

from biodyn._lazy import lazy_attributes

__all__ = [
    "MeasurementChain",
    "OptimalAccelerationResult",
    "estimate_optimal_accelerations",
    "propagate_acceleration_covariance",
]

#: name -> module defining it (imported on first access)
_LAZY = {
    "MeasurementChain": "planar_optimal",
    "OptimalAccelerationResult": "planar_optimal",
    "estimate_optimal_accelerations": "planar_optimal",
    "propagate_acceleration_covariance": "planar_optimal",
}


__getattr__, __dir__ = lazy_attributes(__name__, _LAZY, globals(), __all__)
