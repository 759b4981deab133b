"""biodyn.dynamics — inverse dynamics (planar top-down / bottom-up / optimal) and engines."""
from biodyn.dynamics.planar import (
    PlanarInverseDynamicsResult,
    compute_inverse_dynamics_bottom_up,
    compute_inverse_dynamics_optimal,
    compute_inverse_dynamics_top_down,
)

__all__ = [
    "PlanarInverseDynamicsResult",
    "compute_inverse_dynamics_bottom_up",
    "compute_inverse_dynamics_optimal",
    "compute_inverse_dynamics_top_down",
]
