"""biodyn.anthropometry — body-segment parameters.

From height and mass (Winter/Dempster and de Leva tables) and from leg measurements (Vaughan et al.'s regressions).
Each name below is imported from its module on first access.
"""
from importlib import import_module

__all__ = [
    "DEMPSTER_WINTER",
    "WINTER_HEIGHT_FRACTIONS",
    "SegmentParameters",
    "compute_cahouet_segments",
    "combine_segments",
    "compute_segment_parameters",
    "DELEVA_FEMALE",
    "DELEVA_MALE",
    "DeLevaSegment",
    "ScaledSegment",
    "deleva_table",
    "scale_deleva_segments",
    "LowerLimbMeasurements",
    "LowerLimbSegment",
    "estimate_lower_limb_segments",
]


#: name -> module defining it (imported on first access: the 18-segment model needs de Leva's table only)
_LAZY = {
    "DEMPSTER_WINTER": "winter",
    "WINTER_HEIGHT_FRACTIONS": "winter",
    "SegmentParameters": "winter",
    "combine_segments": "winter",
    "compute_cahouet_segments": "winter",
    "compute_segment_parameters": "winter",
    "DELEVA_FEMALE": "deleva",
    "DELEVA_MALE": "deleva",
    "DeLevaSegment": "deleva",
    "ScaledSegment": "deleva",
    "deleva_table": "deleva",
    "scale_deleva_segments": "deleva",
    "LowerLimbMeasurements": "vaughan",
    "LowerLimbSegment": "vaughan",
    "estimate_lower_limb_segments": "vaughan",
}


def __getattr__(name: str):
    mod = _LAZY.get(name)
    if mod is not None:
        value = getattr(import_module(f"biodyn.anthropometry.{mod}"), name)
        globals()[name] = value
        return value
    # deprecation path of build_cahouet_model (now biodyn.models.cahouet.build_cahouet_model); lazy, so that
    # importing biodyn.anthropometry does not import biodyn.models (which builds on it)
    if name == "build_cahouet_model":
        import warnings

        warnings.warn("biodyn.anthropometry.build_cahouet_model moved to biodyn.models.cahouet.build_cahouet_model; "
                      "import it from there", DeprecationWarning, stacklevel=2)
        return import_module("biodyn.models.cahouet").build_cahouet_model
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
