"""Pipeline set-up: a dataclass that round-trips to TOML (``biodyn run SETUP.toml``, ``biodyn print-config``).

The set-up is a tree of frozen dataclasses, one per TOML table. Every field carries its unit and a one-line
description in its metadata; :func:`format_config` writes them as comments, so the template printed by
``biodyn print-config`` documents itself (the pattern of ``opensim-cmd print-xml``). TOML is read with the
standard-library :mod:`tomllib` and written by the small formatter :func:`format_config` (scalars, lists of
scalars and string-to-string inline tables are all a set-up needs).
"""
from __future__ import annotations

import dataclasses
import functools
import importlib
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import get_origin, get_type_hints

from biodyn.errors import ConfigError
from biodyn.io._toml import config_to_dict, read_toml, table_fields
from biodyn.io._toml import toml_value as _toml_value

__all__ = [
    "TrialConfig",
    "SubjectConfig",
    "ModelConfig",
    "FilterConfig",
    "InverseDynamicsConfig",
    "TrackingConfig",
    "ReportConfig",
    "ClinicalConfig",
    "OutputConfig",
    "PipelineConfig",
    "load_config",
    "parse_config",
    "format_config",
    "write_config",
    "config_to_dict",
    "check_backend_config",
    "check_track_layout_keys",
    "canonical_name",
    "BACKEND_MODULES",
]

#: Inverse-dynamics methods and tracking drives, spelled as in the API and the set-up (Python identifiers). The
#: command line spells them with hyphens (``--method top-down``, ``--drive open-loop``); :func:`canonical_name`
#: maps one spelling onto the other, so both are accepted everywhere.
ID_METHODS = ("top_down", "bottom_up", "optimal")
#: ``inverse_dynamics.methods`` values: :data:`ID_METHODS` and the 3D models' ``corrected`` (seed 1's double-support
#: correction, then bottom-up; ``biodyn id --method corrected``).
METHOD_CHOICES = ID_METHODS + ("corrected",)
DRIVES = ("open_loop", "pd", "ctc")
DEFAULT_DRIVES = list(DRIVES)
#: ``model.kind`` -> module of its back end; each declares ``CONFIG_KEYS`` (the set-up keys it reads, by section),
#: ``UNUSED_KEYS`` (why it reads no other) and ``check_config(cfg, source=...)`` (its own value checks).
BACKEND_MODULES = {"planar": "biodyn.pipeline._backends._planar", "gait18": "biodyn.pipeline._backends._gait18",
                   "osim": "biodyn.pipeline._backends._osim"}


def canonical_name(name: str, /, *, choices, where: str) -> str:
    """``name`` in the API / set-up spelling: ``top-down`` → ``top_down``, ``open-loop`` → ``open_loop``.

    Parameters
    ----------
    name : str
        A method or drive name, with hyphens (command line) or underscores (API, set-up).
    choices : sequence of str, keyword-only
        The names in API spelling.
    where : str, keyword-only
        The option or key, for the message.

    Returns
    -------
    str

    Raises
    ------
    ConfigError
        ``name`` is neither spelling of a choice: names the option, the value and the choices.
    """
    c = str(name).strip().replace("-", "_")
    if c not in choices:
        raise ConfigError(f"{where}: unknown value {name!r}; expected one of "
                          f"{', '.join(repr(x) for x in choices)} (or with hyphens: "
                          f"{', '.join(repr(x.replace('_', '-')) for x in choices)})")
    return c


def _f(default, doc: str, unit: str = "", choices: tuple = ()):
    """A dataclass field with documentation metadata (``doc``, ``unit``, ``choices``)."""
    meta = {"doc": doc, "unit": unit, "choices": choices}
    if isinstance(default, (list, dict)):
        return field(default_factory=lambda: type(default)(default), metadata=meta)
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class TrialConfig:
    """Where the measured trial is and how to read it."""

    markers: str = _f("", "marker file (.c3d or .trc), relative to the set-up file (required)")
    forces: str = _f("", "force-plate file (.c3d or .mot); empty = the plates of the marker file when it is a C3D")
    length_unit: str = _f("auto", "unit of marker coordinates in the file; 'auto' guesses from the values and warns",
                          choices=("auto", "m", "cm", "mm"))
    angle_unit: str = _f("auto", "unit of angles in .mot coordinate files; 'auto' trusts the inDegrees header, "
                         "else guesses and warns", choices=("auto", "rad", "deg"))
    vertical_axis: str = _f("y", "lab axis pointing up in the marker/plate file; 'z' (common in C3D) is turned into "
                                 "y-up "
                            "by a rotation about x (x stays forward)", choices=("y", "z"))
    max_gap_frames: int = _f(10, "longest marker gap (run of NaN frames) filled by cubic interpolation; longer gaps "
                                 "are "
                             "an error", "frames")
    truth: str = _f("", "optional .mot of known true coordinates and joint moments (synthetic trials), for validation")
    time_start_s: float = _f(-math.inf, "first time analysed (-inf = start of the file)", "s")
    time_end_s: float = _f(math.inf, "last time analysed (inf = end of the file)", "s")
    task_checks: str = _f("fail", "when the trial is not the task the model assumes (planar: standing with the feet "
                          "at rest on the plate(s), sagittal motion; thresholds in results.json task_checks): 'fail' = "
                          "results and report are written, flagged, and the run is not a success (exit 1); 'warn' = "
                          "flagged only", choices=("fail", "warn"))
    coordinates: str = _f("", "3D models: a coordinates file (.mot/.sto: OpenSim's IK result, or biodyn's "
                          "kinematics_q.sto) analysed instead of trial.markers (`biodyn id --coordinates`)")
    external_loads: str = _f("", "3D models: OpenSim ExternalLoads XML naming the body each force of trial.forces "
                             "acts on (`biodyn id --external-loads`)")
    couplers: str = _f("model", "osim, trial.coordinates: coupled coordinates computed from the model's coupler "
                       "functions ('model') or read from the file ('file')", choices=("model", "file"))
    speeds: str = _f("spline", "osim, trial.coordinates: coordinate speeds as derivatives of the coordinates' spline "
                     "('spline', OpenSim's ID tool) or the file's /speed columns ('file')", choices=("spline", "file"))
    reference: str = _f("", "output.layout = 'track': the output folder of a `biodyn id` run (id_arrays.npz and "
                        "results.json) whose motion is tracked, on the model that run built (`biodyn track "
                        "--reference`)")


@dataclass(frozen=True)
class SubjectConfig:
    """Subject data used to scale the model."""

    name: str = _f("subject", "subject identifier written to the report")
    mass_kg: float = _f(70.0, "body mass", "kg")
    height_m: float = _f(1.82, "standing height", "m")


@dataclass(frozen=True)
class ModelConfig:
    """Which multibody model the trial is analysed with."""

    kind: str = _f("planar", "model: 'planar' = the sagittal chain of Cahouët et al. (2002) with the feet at rest on "
                   "the plate (feet, legs, head-arms-trunk, arms; joints ankle, hip, shoulder); 'gait18' = the 3D "
                   "18-segment 57-DOF gait model (the engine of `biodyn id`); 'osim' = the OpenSim model of "
                   "model.file (OpenSim's IK and the OpenSim engine, as `biodyn id --model X.osim`)",
                   choices=("planar", "gait18", "osim"))
    marker_names: list = _f(["ankle", "hip", "shoulder", "wrist"],
                            "names of the joint-centre markers in the file, from the ankle upward (ankle, hip, "
                            "shoulder, "
                            "wrist for the planar model)")
    static: str = _f("", "gait18: static trial (.trc/.c3d) to calibrate the marker set on the model; empty = the "
                         "marker "
                     "set scaled from the height")
    markerset: str = _f("opensim_gait", "gait18: built-in marker set ('opensim_gait', 'plug_in_gait') or a TOML file")
    file: str = _f("", "osim: the OpenSim model (.osim), relative to the set-up file; its own markers, masses and "
                       "coordinates (scale it first)")
    engine: str = _f("auto", "3D models: the dynamics engine; 'auto' = opensim for model.kind = 'osim', pinocchio for "
                     "'gait18' (`biodyn id --engine`)", choices=("auto", "pinocchio", "opensim"))
    segment_lengths: str = _f("static", "gait18: where the marker-defined segment lengths come from: 'static' = a "
                              "Plug-in Gait .c3d model.static only (else de Leva's segments scaled from "
                              "subject.height_m), the static calibrated in its own vertical; 'trial' = as `biodyn id` "
                              "builds the model: the thighs, shanks and hip width of a Plug-in Gait .c3d motion trial "
                              "first (the feet from the static), the static calibrated in the lab vertical of the "
                              "trial's markers and plates", choices=("static", "trial"))
    ik_setup: str = _f("", "osim with trial.markers: OpenSim IK set-up (.xml) giving the marker weights and "
                       "coordinate tasks (`biodyn id --ik-setup`)")


@dataclass(frozen=True)
class FilterConfig:
    """Zero-lag Butterworth low-pass filters (net cut-off of the two passes)."""

    marker_cutoff_hz: float = _f(6.0, "net cut-off for marker positions (Cahouët 2002: 6 Hz)", "Hz")
    force_cutoff_hz: float = _f(9.0, "net cut-off for force-plate signals (Cahouët 2002: 9 Hz)", "Hz")
    order: int = _f(4, "order of the zero-lag filter (two passes of order/2)")
    coordinate_filter: str = _f("butterworth", "3D models: smoothing of the joint coordinates: 'butterworth' "
                                "(low-pass at filter.marker_cutoff_hz), 'bspline' (smoothing spline, "
                                "filter.smoothing), 'ssa' (singular spectrum analysis), 'none'; osim: 'butterworth' "
                                "(OpenSim's ID processing) or 'none' (`biodyn id --filter`)",
                                choices=("butterworth", "bspline", "ssa", "none"))
    smoothing: float = _f(0.0, "gait18, filter.coordinate_filter = 'bspline': noise standard deviation of the "
                          "coordinates (0 = the spline through every sample)", "rad or m")
    rate_hz: float = _f(0.0, "gait18: sample rate of the smoothed coordinates (0 = the kinematics' own rate)", "Hz")
    force_filter: str = _f("butterworth", "3D models: the ground reactions low-passed at filter.force_cutoff_hz "
                           "before resampling at the kinematic instants ('butterworth'), or resampled unfiltered "
                           "('none', `biodyn id` without --grf-cutoff)", choices=("butterworth", "none"))


@dataclass(frozen=True)
class InverseDynamicsConfig:
    """Inverse dynamics by the top-down, bottom-up and optimal-acceleration methods."""

    methods: list = _f(list(ID_METHODS), "methods to run ('corrected': the 3D models only)", choices=METHOD_CHOICES)
    force_rows: list = _f(["fx", "fy", "mz"], "plate rows the optimal method uses (it runs on any subset)",
                          choices=("fx", "fy", "mz"))
    angle_resolution_deg: float = _f(1.0, "joint-angle resolution E_θ for the optimal method's ISO-GUM weights "
                                     "(Cahouët 2002: 1°); must be > 0", "deg")
    marker_resolution_m: float = _f(0.0008, "marker-coordinate resolution E (Cahouët 2002: 1/2500 of the field of "
                                    "view); drives the Monte-Carlo bands", "m")
    force_resolution_n: list = _f([1.0, 3.0], "force resolution of the plates: planar [E_fx, E_fy] (Cahouët 2002: 1 N, "
                                  "3 N); gait18 [E_x, E_y, E_z] in the model's axes, y up (the default stands for "
                                  "[1, 3, 1])", "N")
    moment_resolution_nm: float = _f(3.0, "moment resolution E_Mz (Cahouët 2002: 3 N·m)", "N·m")
    uncertainty: str = _f("lab", "optimal method's weights: sensor (ISO-GUM resolution only) or lab (adds "
                          "soft-tissue, joint-centre, BSP and plate-calibration errors, which do not shrink with "
                          "the sampling rate)", choices=("sensor", "lab"))
    band_draws: int = _f(16, "Monte-Carlo re-runs of filter → IK → ID for the uncertainty bands (0 = no bands)")
    seed: int = _f(20021, "seed of the Monte-Carlo draws (same seed, same results)")


@dataclass(frozen=True)
class TrackingConfig:
    """Forward-dynamics tracking of the inverse-dynamics result."""

    enabled: bool = _f(True, "run the forward-dynamics tracking stage")
    drives: list = _f(DEFAULT_DRIVES, "drives to run: open-loop ID torques, PD + ID torques, computed torque",
                      choices=DRIVES)
    dt_s: float = _f(0.001, "integration step of the implicit trapezoidal rule", "s")
    pd_kp: float = _f(350.0, "base proportional gain K_p of Cuadrado et al.'s Table I (paper: 350 1/s²); each "
                      "actuator's gain is k_P = ratio × K_p × m_segment, the ratio and segment mass m of Table I",
                      "1/s²")
    pd_kd: float = _f(1.0, "base derivative gain K_d of Table I (paper: 1 1/s); each actuator's k_D = ratio × K_d × "
                      "m_segment", "1/s")
    pd_coordinates: str = _f("auto", "what the PD gains act on: 'joint' = the model's joint coordinates, 'segment' = "
                             "absolute segment orientations (Cuadrado's z); 'auto' = joint for the standing planar "
                             "chain, segment for gait18", choices=("auto", "joint", "segment"))
    ctc_gain: float = _f(1000.0, "computed-torque gain c_p (c_d = 2√c_p)", "1/s²")
    divergence_threshold_rad: float = _f(0.5, "tracking error at which a run is stopped and declared diverged",
                                         "rad")
    fail_on_divergence: bool = _f(False, "a diverged run is an error (SimulationDivergedError) instead of a "
                                  "reported result")
    integrator: str = _f("trapezoidal", "output.layout = 'track': the integrator (implicit trapezoidal rule as "
                         "Cuadrado et al., rk4 or semi-implicit Euler; `biodyn track --method`)",
                         choices=("trapezoidal", "rk4", "semi-implicit-euler"))
    knot_spacing_s: float = _f(0.05, "output.layout = 'track': knot spacing of the B-spline fitted to the reference "
                               "motion (0 = the quintic spline through every sample; `biodyn track --knot-spacing`)",
                               "s")
    reference_kind: str = _f("bspline", "output.layout = 'track': the reference torques, the inverse dynamics of the "
                             "fitted spline at each step ('bspline') or the exact discrete torques of the trapezoidal "
                             "rule ('trapezoidal'; `biodyn track --reference-kind`)",
                             choices=("bspline", "trapezoidal"))
    tune_pd_runs: int = _f(0, "output.layout = 'track', drive pd: first tune the ratios of Table I's gains for this "
                           "trial with at most this many tracking runs (0 = no tuning; `biodyn track --tune-pd`)",
                           "count")
    contact_model: str = _f("", "output.layout = 'track': a contact model (.toml of `biodyn fit-contact`) supplying "
                            "the ground reactions, the joint torques from a per-step QP, the pelvis actuators as "
                            "penalised residuals, instead of tracking.drives (`biodyn track --contact`)")
    belt: str = _f("contact", "tracking.contact_model on a treadmill: the belt velocity of the contact file "
                   "('contact') or the reference's foot-point estimate ('reference'; `biodyn track --belt`)",
                   choices=("contact", "reference"))


@dataclass(frozen=True)
class ReportConfig:
    """Outputs."""

    enabled: bool = _f(True, "write report.html (results.json is always written)")
    title: str = _f("", "report title; empty = 'biodyn — <subject> — <trial>'")


@dataclass(frozen=True)
class ClinicalConfig:
    """Plug-in Gait joint angles, moments and powers (gait18, output.layout = 'id', a .c3d trial.markers)."""

    conventions: str = _f("", "sign conventions of the joint angles: 'plug-in-gait' or 'isb' (Wu et al. 2002); "
                          "empty = Plug-in Gait's (`biodyn id --conventions`)", choices=("", "plug-in-gait", "isb"))
    moment_frame: str = _f("", "joint moments in the distal segment's axes, the proximal's or on the joint coordinate "
                           "system; empty = the model variant's (`biodyn id --moment-frame`)",
                           choices=("", "distal", "proximal", "jcs"))
    inertia: str = _f("", "segment inertia table: 'deleva' (de Leva 1996) or 'plug-in-gait'; empty = de Leva "
                      "(`biodyn id --inertia`)", choices=("", "deleva", "plug-in-gait"))
    flat_foot: str = _f("auto", "flat-foot option of the static calibration; 'auto' = as the static's PROCESSING "
                        "declares it, else off (`biodyn id --flat-foot/--no-flat-foot`)", choices=("auto", "on", "off"))


@dataclass(frozen=True)
class OutputConfig:
    """What the run writes: biodyn run's results and report, biodyn id's files or biodyn track's."""

    layout: str = _f("run", "'run' = results.json (and report.html) of `biodyn run`; 'id' = the files of `biodyn id`: "
                     "the generalized forces (.sto), kinematics_q/v/a.sto, id_arrays.npz and its results.json, of "
                     "the one method of inverse_dynamics.methods (3D models; no tracking, no report); 'track' = "
                     "the files of `biodyn track`: forward-dynamics tracking of the motion of trial.reference "
                     "(results.json, tracking.npz or contact_tracking.npz, report.html)",
                     choices=("run", "id", "track"))
    gen_force_file: str = _f("inverse_dynamics.sto", "output.layout = 'id': name of the generalized-force file (an "
                             "OpenSim ID setup's output_gen_force_file)")


@dataclass(frozen=True)
class PipelineConfig:
    """The whole set-up of ``biodyn run``: read → filter → IK → inverse dynamics → tracking → report.

    ``biodyn id`` is the same pipeline with ``output.layout = "id"`` (:func:`biodyn.pipeline.id_config`): read →
    kinematics → dynamics → its files, tracking and report off.
    ``biodyn track`` is ``output.layout = "track"`` (:func:`biodyn.pipeline.track_config`): the tracking stage on the
    model and motion of ``trial.reference`` (a ``biodyn id`` folder), with the ``[tracking]`` options.
    """

    trial: TrialConfig = field(default_factory=TrialConfig)
    subject: SubjectConfig = field(default_factory=SubjectConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    filter: FilterConfig = field(default_factory=FilterConfig)
    inverse_dynamics: InverseDynamicsConfig = field(default_factory=InverseDynamicsConfig)
    tracking: TrackingConfig = field(default_factory=TrackingConfig)
    report: ReportConfig = field(default_factory=ReportConfig)
    clinical: ClinicalConfig = field(default_factory=ClinicalConfig)
    output: OutputConfig = field(default_factory=OutputConfig)
    base_dir: str = field(default=".", metadata={"doc": "", "internal": True})
    #: What an OpenSim ID setup (``biodyn id --setup``) said, written as results.json ``info.setup``; {} otherwise.
    provenance: dict = field(default_factory=dict, metadata={"doc": "", "internal": True})

    def resolve(self, path: str, /) -> Path:
        """A path of the set-up, relative to the set-up file's directory."""
        p = Path(path).expanduser()
        return p if p.is_absolute() else Path(self.base_dir) / p

    def path(self, path: str, /) -> str | None:
        """A path of the set-up as a string (None for ``""``, no file).

        As written when the set-up is relative to ``"."`` (one built in Python, as :func:`biodyn.pipeline.id_config`'s),
        else :meth:`resolve`'d.
        """
        if not path:
            return None
        return str(path) if self.base_dir == "." and not str(path).startswith("~") else str(self.resolve(path))

    def replace(self, **sections) -> "PipelineConfig":
        """Copy with some fields changed: ``cfg.replace(tracking={"enabled": False})`` merges into a section."""
        changes = {}
        for name, value in sections.items():
            current = getattr(self, name)
            if dataclasses.is_dataclass(current) and isinstance(value, dict):
                value = _build(type(current), {**config_to_dict(current), **value}, name)
            changes[name] = value
        return dataclasses.replace(self, **changes)


def _sections(cls=PipelineConfig):
    return table_fields(cls)


@functools.cache
def _type_hints(cls) -> dict:
    """The resolved annotations of a config dataclass, once per class (they are strings under the future import)."""
    return get_type_hints(cls)


def _check_value(cls, f, value, where: str):
    hint = _type_hints(cls)[f.name]
    base = get_origin(hint) or hint
    if base is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if base is bool and not isinstance(value, bool) or base is not bool and isinstance(value, bool):
        raise ConfigError(f"{where} must be {base.__name__}, found {value!r}")
    if not isinstance(value, base):
        raise ConfigError(f"{where} must be {base.__name__}, found {type(value).__name__} {value!r}")
    choices = f.metadata.get("choices", ())
    if choices in (ID_METHODS, METHOD_CHOICES, DRIVES) and isinstance(value, list):  # "top-down" is "top_down"
        value = [x.replace("-", "_") if isinstance(x, str) and x.replace("-", "_") in choices else x for x in value]
    items = value if isinstance(value, list) else [value]
    if choices:
        bad = [x for x in items if x not in choices]
        if bad:
            hyphens = (f" (or with hyphens: {', '.join(repr(x.replace('_', '-')) for x in choices)})"
                       if choices in (ID_METHODS, METHOD_CHOICES, DRIVES) else "")
            raise ConfigError(f"{where}: unknown value(s) {', '.join(map(repr, bad))}; expected one of "
                              f"{', '.join(map(repr, choices))}{hyphens}")
    if isinstance(value, list):
        kinds = {type(x) for x in value}
        if len(kinds) > 1 and kinds != {int, float}:
            raise ConfigError(f"{where} mixes types {sorted(k.__name__ for k in kinds)}; use one type in the list")
        value = [float(x) if kinds == {int, float} else x for x in value]
    if isinstance(value, float) and math.isnan(value):
        raise ConfigError(f"{where} is nan; give a number")
    return value


def _build(cls, data: dict, where: str):
    if not isinstance(data, dict):
        raise ConfigError(f"[{where}] must be a table, found {type(data).__name__} {data!r}")
    fields = {f.name: f for f in _sections(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ConfigError(f"unknown key(s) {', '.join(unknown)} in [{where}]; known keys: {', '.join(fields)}")
    kwargs = {}
    for name, value in data.items():
        f = fields[name]
        kwargs[name] = _check_value(cls, f, value, f"{where}.{name}")
    return cls(**kwargs)


def parse_config(data: dict, /, *, base_dir: str | Path = ".", source: str = "set-up") -> PipelineConfig:
    """Build a :class:`PipelineConfig` from a dict (as read from TOML), validating every key and value.

    Parameters
    ----------
    data : dict
        ``{section: {key: value}}``; missing sections and keys take their defaults.
    base_dir : str or Path, keyword-only
        Directory relative paths are resolved against (the set-up file's directory).
    source : str, keyword-only
        Name used in error messages (the file).

    Returns
    -------
    PipelineConfig

    Raises
    ------
    ConfigError
        Naming ``section.key``, what was expected and what was found (and the known keys for a typo).
    """
    sections = {f.name: f for f in _sections()}
    unknown = sorted(set(data) - set(sections))
    if unknown:
        raise ConfigError(f"{source}: unknown section(s) {', '.join(unknown)}; known sections: {', '.join(sections)}")
    kwargs = {}
    hints = get_type_hints(PipelineConfig)
    for name, value in data.items():
        try:
            kwargs[name] = _build(hints[name], value, name)
        except ConfigError as exc:
            raise ConfigError(f"{source}: {exc}") from None
    cfg = PipelineConfig(**kwargs, base_dir=str(base_dir))
    _check_consistency(cfg, source)
    return cfg


def _check_consistency(cfg: PipelineConfig, source: str) -> None:
    m = cfg.model
    if len(set(m.marker_names)) != len(m.marker_names):
        raise ConfigError(f"{source}: model.marker_names has duplicates: {m.marker_names}")
    for key in ("mass_kg", "height_m"):
        if not getattr(cfg.subject, key) > 0:
            raise ConfigError(f"{source}: subject.{key} must be > 0, found {getattr(cfg.subject, key)!r}")
    idc = cfg.inverse_dynamics
    check_backend_config(cfg, source=source)
    for key in ("marker_resolution_m", "moment_resolution_nm", "angle_resolution_deg"):
        if getattr(idc, key) < 0:
            raise ConfigError(f"{source}: inverse_dynamics.{key} must be >= 0, found {getattr(idc, key)!r}")
    if not cfg.tracking.dt_s > 0:
        raise ConfigError(f"{source}: tracking.dt_s must be > 0 s, found {cfg.tracking.dt_s!r}")
    if cfg.trial.max_gap_frames < 0:
        raise ConfigError(f"{source}: trial.max_gap_frames must be >= 0, found {cfg.trial.max_gap_frames}")
    for key in ("smoothing", "rate_hz"):
        if getattr(cfg.filter, key) < 0:
            raise ConfigError(f"{source}: filter.{key} must be >= 0, found {getattr(cfg.filter, key)!r}")
    _check_layout(cfg, source)


def _check_layout(cfg: PipelineConfig, source: str) -> None:
    """The layout's own rules.

    ``output.layout = "id"``: one method, no tracking or report; the id layout's keys need it. ``"track"``:
    ``trial.reference``, one drive or ``tracking.contact_model`` (:func:`_check_track_layout`).
    """
    default = PipelineConfig()
    if cfg.output.layout != "id":
        given = [f"{sec}.{f.name} = {_toml_value(getattr(getattr(cfg, sec), f.name))}"
                 for sec in ("clinical", "output") for f in _sections(type(getattr(cfg, sec)))
                 if f.name != "layout" and getattr(getattr(cfg, sec), f.name) != getattr(getattr(default, sec), f.name)]
        if given:
            raise ConfigError(f"{source}: {', '.join(given)}: a key of the files of output.layout = 'id' (biodyn "
                              f"id's), which output.layout = {cfg.output.layout!r} does not write; set output.layout "
                              "= 'id' or remove it")
        if cfg.output.layout == "track":
            _check_track_layout(cfg, source)
        return
    if len(cfg.inverse_dynamics.methods) != 1:
        raise ConfigError(f"{source}: output.layout = 'id' writes the files of one method; inverse_dynamics.methods "
                          f"lists {len(cfg.inverse_dynamics.methods)}: {cfg.inverse_dynamics.methods}; give one")
    on = [k for k, v in (("tracking.enabled", cfg.tracking.enabled), ("report.enabled", cfg.report.enabled)) if v]
    if on:
        raise ConfigError(f"{source}: output.layout = 'id' runs no {' and no '.join(k.split('.')[0] for k in on)} "
                          f"stage: set {' and '.join(f'{k} = false' for k in on)}")


def _check_track_layout(cfg: PipelineConfig, source: str) -> None:
    """``output.layout = "track"``: a reference folder, the tracking stage on, one drive or a contact model."""
    t = cfg.tracking
    if not cfg.trial.reference:
        raise ConfigError(f"{source}: output.layout = 'track' tracks the motion of a `biodyn id` output folder: set "
                          "trial.reference = 'DIR' (it holds id_arrays.npz and results.json)")
    if not t.enabled:
        raise ConfigError(f"{source}: output.layout = 'track' is the tracking stage: set tracking.enabled = true "
                          "(or output.layout = 'run' without tracking)")
    dt = TrackingConfig()
    if t.contact_model:  # the contact controller's own gains, spline and divergence test
        given = [f"tracking.{k}" for k in ("drives", "integrator", "tune_pd_runs", "knot_spacing_s", "reference_kind",
                                           "pd_kp", "pd_kd", "pd_coordinates", "ctc_gain", "divergence_threshold_rad")
                 if getattr(t, k) != getattr(dt, k)]
        if given:
            raise ConfigError(f"{source}: tracking.contact_model runs its own QP controller with the trapezoidal rule "
                              f"on a B-spline with 50 ms knots (`biodyn track --contact`): remove {', '.join(given)}")
        return
    if t.belt != dt.belt:
        raise ConfigError(f"{source}: tracking.belt = {t.belt!r} is read with tracking.contact_model only (the belt of "
                          "the contact model's floor): remove tracking.belt or set tracking.contact_model")
    if len(t.drives) != 1:
        raise ConfigError(f"{source}: output.layout = 'track' runs one drive; tracking.drives lists {len(t.drives)}: "
                          f"{t.drives}; give one (e.g. tracking.drives = ['pd']) or set tracking.contact_model")
    if t.tune_pd_runs < 0:
        raise ConfigError(f"{source}: tracking.tune_pd_runs must be a number of runs >= 0; found {t.tune_pd_runs}")
    if t.tune_pd_runs and t.drives != ["pd"]:
        raise ConfigError(f"{source}: tracking.tune_pd_runs (--tune-pd) tunes the PD drive's gains: use it with "
                          f"tracking.drives = ['pd'] (--drive pd); found {t.drives}")
    if not t.knot_spacing_s >= 0:
        raise ConfigError(f"{source}: tracking.knot_spacing_s must be >= 0 s (0: the spline through every sample); "
                          f"found {t.knot_spacing_s!r}")


#: The keys ``output.layout = "track"`` reads, by section: the reference folder (whose ``biodyn id`` run names the
#: model and its subject), the model's kind (and an ``.osim`` reference's file), the tracking options.
TRACK_LAYOUT_KEYS = {"trial": ("reference",), "model": ("kind", "file"),
                     "tracking": tuple(f.name for f in dataclasses.fields(TrackingConfig)),
                     "report": ("enabled",), "output": ("layout",)}
#: The keys only ``output.layout = "track"`` reads, with why the other layouts do not.
TRACK_ONLY_KEYS = {
    "trial.reference": "the run and id layouts analyse trial.markers (or trial.coordinates)",
    "tracking.integrator": "the run layout's tracking stage integrates with the implicit trapezoidal rule",
    "tracking.knot_spacing_s": "the run layout's tracking stage fits the quintic spline through every IK frame",
    "tracking.reference_kind": "the run layout's tracking stage takes the inverse dynamics of its spline at each "
                               "step",
    "tracking.tune_pd_runs": "the run layout's PD drive takes the gains of tracking.pd_kp and tracking.pd_kd",
    "tracking.contact_model": "the run layout's tracking stage actuates the pelvis, without ground contact",
    "tracking.belt": "the run layout's tracking stage has no ground contact",
}


def check_track_layout_keys(cfg: PipelineConfig, /, *, kind: str, source: str) -> None:
    """Refuse a key set away from its default that the ``kind`` back end does not read in ``cfg``'s layout.

    With ``output.layout = "track"`` the back end reads :data:`TRACK_LAYOUT_KEYS` only (the model and the motion
    come from ``trial.reference``); with the other layouts it reads none of :data:`TRACK_ONLY_KEYS`.

    Parameters
    ----------
    cfg : PipelineConfig
    kind : str, keyword-only
        The back end's ``model.kind``, for the message.
    source : str, keyword-only
        The set-up file, for the message.

    Raises
    ------
    ConfigError
        Naming the key, its value, the back end, why, and the fix.
    """
    default = PipelineConfig()
    track = cfg.output.layout == "track"
    for sec in _sections():
        obj, dobj = getattr(cfg, sec.name), getattr(default, sec.name)
        for f in _sections(type(obj)):
            key, value = f"{sec.name}.{f.name}", getattr(obj, f.name)
            if value == getattr(dobj, f.name):
                continue
            if track and f.name not in TRACK_LAYOUT_KEYS.get(sec.name, ()):
                raise ConfigError(f"{source}: {key} = {_toml_value(value)} is not read by the model.kind = {kind!r} "
                                  "back end with output.layout = 'track' (it tracks the motion of trial.reference on "
                                  f"the model its `biodyn id` run built); remove {key}")
            if not track and key in TRACK_ONLY_KEYS:
                raise ConfigError(f"{source}: {key} = {_toml_value(value)} is not read by the model.kind = {kind!r} "
                                  f"back end with output.layout = {cfg.output.layout!r} ({TRACK_ONLY_KEYS[key]}); "
                                  f"remove {key} (or set output.layout = 'track', `biodyn track`)")


def check_backend_config(cfg: PipelineConfig, /, *, source: str = "set-up") -> None:
    """Refuse what the back end of ``cfg.model.kind`` would not do.

    A key it does not read set away from its default, or a value it cannot take.

    Each back end declares the keys it reads (``CONFIG_KEYS`` of its module, :data:`BACKEND_MODULES`); a key
    left at its default says nothing and is accepted (the commented template of ``biodyn print-config`` lists every
    key), any other value of a key the back end does not read would be silently ignored and is refused.

    Parameters
    ----------
    cfg : PipelineConfig
    source : str, keyword-only
        The set-up file, for the message.

    Raises
    ------
    ConfigError
        One line naming ``section.key``, the value, the back end that refuses it, why, and the fix.
    """
    kind = cfg.model.kind
    if kind not in BACKEND_MODULES:
        raise ConfigError(f"{source}: model.kind = {kind!r} has no pipeline back end; available: "
                          f"{', '.join(sorted(BACKEND_MODULES))}")
    backend = importlib.import_module(BACKEND_MODULES[kind])
    default = PipelineConfig()
    for sec in _sections():
        obj, dobj = getattr(cfg, sec.name), getattr(default, sec.name)
        read = backend.CONFIG_KEYS.get(sec.name, ())
        for f in _sections(type(obj)):
            value, dvalue = getattr(obj, f.name), getattr(dobj, f.name)
            if f.name in read or value == dvalue:
                continue
            key = f"{sec.name}.{f.name}"
            why = backend.UNUSED_KEYS.get(key, "it does not use this key")
            raise ConfigError(f"{source}: {key} = {_toml_value(value)} is not read by the model.kind = {kind!r} back "
                              f"end ({why}); remove {key} from the set-up (or set model.kind to a back end that "
                              "reads it)")
    backend.check_config(cfg, source=source)


def load_config(path, /) -> PipelineConfig:
    """Read a set-up TOML file (relative paths inside resolve against its directory).

    Parameters
    ----------
    path : str or Path
        The set-up file.

    Returns
    -------
    PipelineConfig

    Raises
    ------
    ConfigError
        If the file is missing, is not valid TOML (with line and column) or holds an invalid value.
    """
    p = Path(path)
    p, data = read_toml(p, what="set-up file", fix=f"create one with `biodyn print-config > {p.name}`")
    return parse_config(data, base_dir=p.resolve().parent, source=str(p))


def format_config(cfg: PipelineConfig | None = None, /, *, comments: bool = True) -> str:
    """The set-up as TOML text; with ``comments`` every key is preceded by its description, unit and default.

    Parameters
    ----------
    cfg : PipelineConfig, optional
        The set-up; default: the defaults (the template of ``biodyn print-config``).
    comments : bool, keyword-only
        Write the self-documenting comments.

    Returns
    -------
    str
        ``parse_config(tomllib.loads(format_config(cfg)))`` equals ``cfg`` (apart from ``base_dir``). A set-up of
        another ``model.kind`` than the template's (``planar``) lists only the keys its back end reads (the others
        are at their defaults, :func:`check_backend_config`).
    """
    cfg = PipelineConfig() if cfg is None else cfg
    default = PipelineConfig()
    lines = []
    if comments:
        lines += ["# biodyn pipeline set-up — run with `biodyn run THIS_FILE.toml`.",
                  "# SI units throughout (m, s, kg, N, N·m, rad) unless a comment says otherwise.",
                  "# Paths are relative to this file. Every key is optional: a missing key takes the default shown.",
                  ""]
    read = importlib.import_module(BACKEND_MODULES[cfg.model.kind]).CONFIG_KEYS if cfg.model.kind in \
        BACKEND_MODULES else {}
    for sec in _sections():
        obj, dobj = getattr(cfg, sec.name), getattr(default, sec.name)
        doc = type(obj).__doc__
        if comments and doc:
            lines.append(f"# {doc.strip().splitlines()[0]}")
        lines.append(f"[{sec.name}]")
        for f in _sections(type(obj)):
            if cfg.model.kind != default.model.kind and f.name not in read.get(sec.name, ()):
                continue  # a key this back end does not read (at its default: check_backend_config)
            v = getattr(obj, f.name)
            if comments:
                unit = f" [{f.metadata['unit']}]" if f.metadata.get("unit") else ""
                ch = f.metadata.get("choices") or ()
                chs = f"; one of {', '.join(map(repr, ch))}" if ch else ""
                lines.append(f"# {f.metadata.get('doc', '')}{unit}{chs}. Default: {_toml_value(getattr(dobj, f.name))}")
            lines.append(f"{f.name} = {_toml_value(v)}")
        lines.append("")
    return "\n".join(lines)


def write_config(cfg: PipelineConfig, path, /, *, comments: bool = True) -> Path:
    """Write the set-up to a TOML file and return its path.

    Parameters
    ----------
    cfg : PipelineConfig
    path : str or Path
    comments : bool, keyword-only
        Write the self-documenting comments (:func:`format_config`).
    """
    p = Path(path)
    p.write_text(format_config(cfg, comments=comments), encoding="utf-8")
    return p
