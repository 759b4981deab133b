"""biodyn.dynamics — inverse dynamics (planar top-down / bottom-up / optimal) and engines.

Each name below is imported from its module on first access (the 3D modules do not load the planar one).
"""
from importlib import import_module

__all__ = [
    "PlanarInverseDynamicsResult",
    "compute_inverse_dynamics_bottom_up",
    "compute_inverse_dynamics_optimal",
    "compute_inverse_dynamics_top_down",
]

#: name -> module defining it (imported on first access)
_LAZY = {name: "planar" for name in __all__}


def __getattr__(name: str):
    mod = _LAZY.get(name)
    if mod is None:
        raise AttributeError(f"module 'biodyn.dynamics' has no attribute {name!r}")
    value = getattr(import_module(f"biodyn.dynamics.{mod}"), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
