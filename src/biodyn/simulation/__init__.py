"""Forward-dynamics tracking of measured motion (Cuadrado et al. 2014): integrators on the configuration manifold
(implicit trapezoidal rule with Newton, semi-implicit Euler, RK4), drives (open-loop ID, PD + ID, computed torque),
B-spline references and divergence reporting."""
from biodyn.simulation.drives import (
    ComputedTorqueDrive,
    OpenLoopDrive,
    PDDrive,
    TableIGains,
    coordinate_segments,
    table_i_gains,
)
from biodyn.simulation.integrators import (
    METHODS,
    DivergenceCriterion,
    NewtonOptions,
    SimulationResult,
    closed_loop_jacobian_from_derivatives,
    simulate,
)
from biodyn.simulation.reference import ReferenceSamples, TrackingReference, fit_tracking_reference

__all__ = [
    "METHODS",
    "ComputedTorqueDrive",
    "DivergenceCriterion",
    "NewtonOptions",
    "OpenLoopDrive",
    "PDDrive",
    "ReferenceSamples",
    "SimulationResult",
    "TableIGains",
    "TrackingReference",
    "closed_loop_jacobian_from_derivatives",
    "coordinate_segments",
    "fit_tracking_reference",
    "simulate",
    "table_i_gains",
]
