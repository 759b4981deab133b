"""biodyn — dynamics of measured human movement.

Re-exports only; importing biodyn performs no I/O and loads neither Pinocchio nor OpenSim.
Conventions (stated once): time is the first axis of every array; SI units inside the package
(m, s, kg, N, N·m, rad); unit conversion happens only in :mod:`biodyn.io`.
"""
from biodyn._version import __version__
from biodyn.errors import BiodynError, BiodynWarning
from biodyn.timeseries import TimeSeries
from biodyn.trial import ForcePlate, SubjectData, Trial, Wrench

__all__ = [
    "__version__",
    "BiodynError",
    "BiodynWarning",
    "TimeSeries",
    "Trial",
    "ForcePlate",
    "SubjectData",
    "Wrench",
]
