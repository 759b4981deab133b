"""biodyn.estimation — optimal (weighted least-squares) accelerations and ISO-GUM uncertainty propagation."""
from biodyn.estimation.planar_optimal import (
    MeasurementChain,
    OptimalAccelerationResult,
    estimate_optimal_accelerations,
    propagate_acceleration_covariance,
)

__all__ = [
    "MeasurementChain",
    "OptimalAccelerationResult",
    "estimate_optimal_accelerations",
    "propagate_acceleration_covariance",
]
