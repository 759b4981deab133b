"""Deprecated module path: ``biodyn.dynamics.id_pipeline`` moved into :mod:`biodyn.pipeline` (issue 12, one pipeline).

Import the names from ``biodyn.pipeline`` instead; this module forwards every attribute to the new place with a
:class:`DeprecationWarning` and will be removed.
"""
import importlib as _importlib
import warnings as _warnings

#: the modules of biodyn.pipeline that hold the old module's names now (``biodyn id`` split by stage)
_NEW = tuple(f"biodyn.pipeline._id{m}" for m in ("", "_models", "_setup", "_write", "_dynamics", "_kinematics",
                                                  "_subject", "_read"))


def __getattr__(name):
    if name.startswith("__"):
        raise AttributeError(name)
    _warnings.warn(
        f"biodyn.dynamics.id_pipeline is deprecated: import {name} from biodyn.pipeline (run_id, "
        f"run_inverse_dynamics, load_model, ...) instead",
        DeprecationWarning, stacklevel=2)
    for module in map(_importlib.import_module, _NEW):
        if hasattr(module, name):
            return getattr(module, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
