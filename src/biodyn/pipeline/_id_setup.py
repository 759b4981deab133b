"""The set-up of one ``biodyn id`` run: :class:`IdSetup`, the options resolved, and the pieces of its set-up.

:func:`id_setup` resolves :func:`~biodyn.pipeline.run_id`'s keywords (the command line's options), filling what is
not given from an OpenSim InverseDynamicsTool setup (:func:`_from_setup`); :func:`_common_config` builds the
:class:`~biodyn.pipeline.PipelineConfig` keys every 3D model kind reads (each kind adds its own,
:meth:`~biodyn.pipeline._id_models._ModelOps.config`), :func:`planar_id_config` the planar chain's;
:func:`id_layout_files` gives back the files of an ``output.layout = "id"`` set-up.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from biodyn.errors import BiodynWarning, ConfigError
from biodyn.estimation.lab_uncertainty import check_uncertainty
from biodyn.pipeline._config import (
    ClinicalConfig,
    FilterConfig,
    InverseDynamicsConfig,
    ModelConfig,
    OutputConfig,
    PipelineConfig,
    ReportConfig,
    SubjectConfig,
    TrackingConfig,
    TrialConfig,
)
from biodyn.pipeline._id_dynamics import _METHODS

# Other subpackages that one branch or stage alone needs are imported in it: `biodyn id` and `biodyn run` load only
# the modules their trial uses.

__all__ = [
    "IdSetup",
    "id_setup",
    "id_layout_files",
    "planar_id_config",
]


#: :class:`IdSetup` field -> the ``biodyn id`` option that sets it (the ones a model kind may not read).
_ID_OPTIONS = {"markers": "--markers", "coordinates": "--coordinates", "external_loads": "--external-loads",
               "engine": "--engine", "height_m": "--height", "mass_kg": "--mass", "static": "--static",
               "markerset": "--markerset", "filter_method": "--filter", "cutoff_hz": "--cutoff", "rate_hz": "--rate",
               "grf_cutoff_hz": "--grf-cutoff", "smoothing": "--smoothing", "ik_setup": "--ik-setup",
               "angle_unit": "--angle-unit", "couplers": "--couplers", "speeds": "--speeds",
               "clinical": "the Plug-in Gait options (--conventions, --moment-frame, --inertia, --flat-foot)"}


@dataclass(frozen=True)
class IdSetup:
    """The set-up of one ``biodyn id`` run: every option resolved (given, from an OpenSim ID setup, or defaulted).

    Built by :func:`id_setup` from :func:`run_id`'s keywords (the command line's options) and run by
    :func:`run_id_setup`; the fields are :func:`run_id`'s keywords of the same names, after resolution.

    Attributes
    ----------
    model : str
        An ``.osim`` file, ``18seg`` or ``planar``.
    grf : path
        Ground reactions (a ``.c3d`` ``markers`` file when none was given).
    out : Path
        Output directory.
    method : str
        ``top-down``, ``bottom-up``, ``optimal`` or ``corrected``.
    filter_method : str
        Coordinate processing, ``butterworth`` (default), ``bspline``, ``ssa`` or ``none``.
    cutoff_hz : float
        Coordinate low-pass cut-off [Hz] (default 6, or an OpenSim setup's; unused when ``filter_method`` is
        ``none``).
    gen_force_file : str
        Name of the generalized-force file (an OpenSim setup's ``output_gen_force_file``).
    opensim_setup : dict or None
        What was read from an OpenSim ID setup (``results.json`` ``info.setup``); None without one.
    markers, coordinates, external_loads, engine, height_m, mass_kg, static, markerset, rate_hz : optional
        As given to :func:`run_id`.
    time_range, grf_cutoff_hz, smoothing, ik_setup, angle_unit, couplers, speeds, uncertainty, clinical : optional
        As given to :func:`run_id`.
    """

    model: str
    grf: Any
    out: Path
    method: str = "bottom-up"
    markers: Any = None
    coordinates: Any = None
    external_loads: Any = None
    engine: str | None = None
    height_m: float | None = None
    mass_kg: float | None = None
    static: Any = None
    markerset: str = "auto"
    filter_method: str = "butterworth"
    cutoff_hz: float = 6.0
    rate_hz: float | None = None
    time_range: Any = None
    grf_cutoff_hz: float | None = None
    smoothing: float = 0.0
    ik_setup: Any = None
    angle_unit: str | None = None
    couplers: str = "model"
    speeds: str = "spline"
    uncertainty: str = "lab"
    clinical: dict | None = None
    gen_force_file: str = "inverse_dynamics.sto"
    opensim_setup: dict | None = None


def id_setup(*, model: str | None = None, grf=None, method: str = "bottom-up", out=None, markers=None,
             coordinates=None, external_loads=None, engine: str | None = None, height_m: float | None = None,
             mass_kg: float | None = None, static=None, markerset: str = "auto",
             filter_method: str | None = "butterworth", cutoff_hz: float | None = 6.0, rate_hz: float | None = None,
             time_range=None, grf_cutoff_hz: float | None = None, smoothing: float = 0.0, setup=None,
             angle_unit: str | None = None, couplers: str = "model", speeds: str = "spline", ik_setup=None,
             uncertainty: str = "lab", clinical: dict | None = None) -> IdSetup:
    """The :class:`IdSetup` of :func:`run_id`'s keywords (same names and meaning; ``quiet`` is not part of it).

    ``setup`` (an OpenSim InverseDynamicsTool setup) fills what is not given; without it ``model`` and ``out`` are
    required, and ``grf`` defaults to a ``.c3d`` ``markers`` file (its force plates). ``filter_method`` /
    ``cutoff_hz`` None: ``butterworth`` at 6 Hz, or what ``setup`` says.

    Parameters
    ----------
    model, grf, method, out, markers, coordinates, external_loads, engine, height_m, mass_kg : keyword-only
        As in :func:`run_id`.
    static, markerset, filter_method, cutoff_hz, rate_hz, time_range, grf_cutoff_hz, smoothing : keyword-only
        As in :func:`run_id`.
    setup, angle_unit, couplers, speeds, ik_setup, uncertainty, clinical : keyword-only
        As in :func:`run_id`.

    Returns
    -------
    IdSetup

    Raises
    ------
    ConfigError
        A required option is missing (naming it), or ``setup`` leaves one unassigned.
    """
    gen_force_file, setup_info = "inverse_dynamics.sto", None
    if setup is not None:
        model, grf, out, coordinates, external_loads, filter_method, cutoff_hz, time_range, gen_force_file, \
            setup_info = _from_setup(setup, model=model, grf=grf, out=out, coordinates=coordinates, markers=markers,
                                     external_loads=external_loads, filter_method=filter_method,
                                     cutoff_hz=cutoff_hz, time_range=time_range)
    else:
        if model is None or out is None:
            missing = " and ".join(o for o, v in (("--model", model), ("--out", out)) if v is None)
            raise ConfigError(f"missing option {missing}: biodyn id needs --model (an .osim file, 18seg or planar) and "
                              "--out DIR, or --setup SETUP.xml (an OpenSim InverseDynamicsTool setup). See "
                              "'biodyn id --help'.")
        if grf is None:
            if markers is None or Path(markers).suffix.lower() != ".c3d":
                raise ConfigError("--grf is required when --markers is not a .c3d (a .trc holds no forces): give the "
                                  "ground reactions, a .mot/.sto with --external-loads or a .c3d with force plates")
            grf = markers
    assert model is not None and out is not None  # required above, or given by the setup (_from_setup)
    return IdSetup(model=str(model), grf=grf, out=out, method=method, markers=markers, coordinates=coordinates,
                   external_loads=external_loads, engine=engine, height_m=height_m, mass_kg=mass_kg, static=static,
                   markerset=markerset, filter_method="butterworth" if filter_method is None else filter_method,
                   cutoff_hz=6.0 if cutoff_hz is None else cutoff_hz, rate_hz=rate_hz, time_range=time_range,
                   grf_cutoff_hz=grf_cutoff_hz, smoothing=smoothing, ik_setup=ik_setup, angle_unit=angle_unit,
                   couplers=couplers, speeds=speeds, uncertainty=uncertainty, clinical=clinical,
                   gen_force_file=gen_force_file, opensim_setup=setup_info)


def id_layout_files(cfg: PipelineConfig, /) -> dict:
    """The files of an ``output.layout = "id"`` set-up, as :func:`read_id_inputs` takes them.

    Returns
    -------
    dict
        ``grf`` (``trial.forces``, else a ``.c3d`` ``trial.markers``: its plates), ``markers``, ``coordinates``,
        ``external_loads``: paths (str) or None; ``time_range``: the window
        ``(t0, t1)`` [s] or None when ``trial.time_start_s`` and ``time_end_s`` are both infinite.
    """
    t = cfg.trial
    window = None if not (np.isfinite(t.time_start_s) or np.isfinite(t.time_end_s)) else (t.time_start_s,
                                                                                         t.time_end_s)
    markers = cfg.path(t.markers)
    grf = cfg.path(t.forces) or (markers if markers is not None and markers.lower().endswith(".c3d") else None)
    return {"grf": grf, "markers": markers, "coordinates": cfg.path(t.coordinates),
            "external_loads": cfg.path(t.external_loads), "time_range": window}


def _str(path, /) -> str:
    """A path option as a set-up string ("" for None)."""
    return "" if path is None else str(path)


def _common_config(s: IdSetup, /, *, kind: str, subject: SubjectConfig, model: dict, filters: dict,
                   clinical: ClinicalConfig, trial: dict | None = None) -> PipelineConfig:
    """The :class:`~biodyn.pipeline.PipelineConfig` of ``s``: the keys every 3D kind reads, and the kind's own."""
    t0, t1 = s.time_range if s.time_range is not None else (-np.inf, np.inf)
    grf_cutoff = s.grf_cutoff_hz
    return PipelineConfig(
        trial=TrialConfig(markers=_str(s.markers), forces=_str(s.grf), coordinates=_str(s.coordinates),
                          external_loads=_str(s.external_loads), time_start_s=float(t0), time_end_s=float(t1),
                          **(trial or {})),
        subject=subject,
        model=ModelConfig(kind=kind, engine="auto" if s.engine is None else s.engine, **model),
        filter=FilterConfig(marker_cutoff_hz=float(s.cutoff_hz), coordinate_filter=s.filter_method,
                            force_filter="none" if grf_cutoff is None else "butterworth",
                            force_cutoff_hz=FilterConfig.force_cutoff_hz if grf_cutoff is None else float(grf_cutoff),
                            **filters),
        inverse_dynamics=InverseDynamicsConfig(methods=[s.method.replace("-", "_")], uncertainty=s.uncertainty),
        tracking=TrackingConfig(enabled=False), report=ReportConfig(enabled=False), clinical=clinical,
        output=OutputConfig(layout="id", gen_force_file=s.gen_force_file),
        provenance={} if s.opensim_setup is None else {"setup": s.opensim_setup})


def _from_setup(setup, *, model, grf, out, coordinates, markers, external_loads, filter_method, cutoff_hz,
                time_range):
    """The arguments of :func:`run_id` from an OpenSim ID setup, the given (not None) ones winning."""
    from biodyn.io.external_loads import read_external_loads
    from biodyn.io.opensim_setup import _windows_absolute, read_id_setup

    st = read_id_setup(setup)
    if model is None:
        if st.model_file is None:
            raise ConfigError(f"{setup}: <model_file> is Unassigned (the model was chosen in the OpenSim GUI); pass "
                              "--model MODEL.osim")
        model = str(st.model_file)
    if markers is not None:
        raise ConfigError(f"--setup {setup} is an OpenSim ID setup (coordinates from its <coordinates_file>); "
                          "drop --markers")
    if coordinates is None:
        if st.coordinates_file is None:
            raise ConfigError(f"{setup}: <coordinates_file> is Unassigned; pass --coordinates FILE.mot")
        coordinates = st.coordinates_file
    if external_loads is None:
        external_loads = st.external_loads_file
    if grf is None and external_loads is not None:
        grf = read_external_loads(external_loads).datafile_path()
        if not Path(grf).exists():
            raise ConfigError(f"{external_loads}: its <datafile> {grf} does not exist (resolved against the "
                              "ExternalLoads file's folder, as OpenSim does); pass --grf FILE.mot")
    if out is None:
        out = st.results_directory
        if out is None or _windows_absolute(str(out)):
            raise ConfigError(f"{setup}: <results_directory> {out} is not a folder on this machine; pass --out DIR")
    if cutoff_hz is None:
        cutoff_hz = st.cutoff_hz
    if filter_method is None:
        filter_method = "butterworth" if cutoff_hz is not None else "none"
    if time_range is None:
        time_range = st.time_range
    elif st.time_range is not None:  # --t0 alone keeps the setup's end, --t1 alone its start
        time_range = tuple(given if np.isfinite(given) else own for given, own in zip(time_range, st.time_range))
    ignored = {k: v for k, v in st.ignored.items() if v}
    if ignored:
        import warnings

        warnings.warn(f"{setup}: OpenSim 4.6's InverseDynamicsTool does not read <{'>, <'.join(ignored)}>; ignored "
                      "like OpenSim (angle units come from the coordinates file's inDegrees, or --angle-unit)",
                      BiodynWarning, stacklevel=3)
    excluded = {f.lower() for f in st.forces_to_exclude}
    if not excluded & {"all", "muscles", "actuators"}:
        import warnings

        warnings.warn(f"{setup}: <forces_to_exclude> is {' '.join(st.forces_to_exclude) or 'empty'}: OpenSim would "
                      "keep "
                      "the model's muscles and other forces in the ID; biodyn excludes every force of the model "
                      "(rigid-body dynamics under gravity and the external loads)", BiodynWarning, stacklevel=3)
    info = {"file": str(setup), "name": st.name, "model_file": str(model), "coordinates_file": str(coordinates),
            "external_loads_file": None if external_loads is None else str(external_loads),
            "grf": None if grf is None else str(grf), "cutoff_hz": cutoff_hz,
            "time_range_s": None if time_range is None else [float(x) if np.isfinite(x) else None for x in time_range],
            "forces_to_exclude": list(st.forces_to_exclude),
            "model_forces": "all excluded (biodyn's OpenSim engine disables the model's ForceSet)"}
    return (model, grf, out, coordinates, external_loads, filter_method, cutoff_hz, time_range,
            st.output_gen_force_file, info)


def planar_id_config(*, grf, method: str, markers, height_m=None, mass_kg=None, time_range=None,
                     uncertainty: str = "lab") -> PipelineConfig:
    """The :class:`~biodyn.pipeline.PipelineConfig` of ``biodyn id --model planar`` (``output.layout = "id"``).

    Parameters
    ----------
    grf, method, markers, height_m, mass_kg, time_range, uncertainty : keyword-only
        As in :func:`run_planar_id`.

    Returns
    -------
    PipelineConfig
        ``model.kind = "planar"``, the one method, no bands, tracking or report.

    Raises
    ------
    ConfigError
        No markers, no stature or mass, or an unknown method.
    """
    if markers is None:
        raise ConfigError("--model planar takes --markers (ankle, hip, shoulder, wrist joint-centre markers)")
    if height_m is None or mass_kg is None:
        raise ConfigError("the built-in planar model is scaled from the subject: give --height (m) and --mass (kg)")
    if method not in _METHODS:
        raise ConfigError(f"--method must be one of {', '.join(_METHODS)}, found {method!r}")
    t0, t1 = time_range if time_range is not None else (-np.inf, np.inf)
    return PipelineConfig(trial=TrialConfig(markers=str(markers), forces=str(grf), time_start_s=float(t0),
                                            time_end_s=float(t1)),
                          subject=SubjectConfig(mass_kg=float(mass_kg), height_m=float(height_m)),
                          inverse_dynamics=InverseDynamicsConfig(methods=[method.replace("-", "_")], band_draws=0,
                                                                 uncertainty=check_uncertainty(uncertainty)),
                          tracking=TrackingConfig(enabled=False), report=ReportConfig(enabled=False),
                          output=OutputConfig(layout="id"))
