"""``biodyn id``: a gait-lab trial → joint moments and pelvis residuals, by top-down, bottom-up or optimal ID.

Stages (each a function, so scripts can run any prefix):

1. :func:`load_model` — an ``.osim`` file (OpenSim engine) or a built-in ``18seg`` (Pinocchio; scaled from height
   and mass, marker set calibrated from a static trial when one is given).
2. :func:`read_id_inputs` — the ground reactions (:func:`read_ground_reactions`: ``.mot`` GRF with an ExternalLoads
   XML (OpenSim), a ``.mot`` with OpenSim's ``ground_force_v/p`` / ``ground_torque_`` columns, or a C3D's force
   platforms; labelled wrenches at the COP in ground) and the markers, turned into the model's axes (y up).
3. :func:`compute_id_kinematics` — from markers (IK, :func:`biodyn.kinematics.ik.solve_ik`, then
   :func:`~biodyn.kinematics.ik.smooth_coordinates`, in the window of :func:`choose_id_window`) or from a
   coordinates file (OpenSim: the ID tool's own processing,
   :func:`~biodyn.signal.opensim_processing.process_coordinates_like_opensim_id`).
4. :func:`compute_id_dynamics` — the method: :func:`~biodyn.dynamics.inverse3d.compute_inverse_dynamics_3d`
   (``top-down``, ``bottom-up``, ``corrected`` = seed 1's double-support correction then bottom-up; Pinocchio models)
   or :func:`~biodyn.estimation.optimal3d.estimate_optimal_accelerations_3d` (``optimal``, ISO-GUM weights).
   :func:`run_inverse_dynamics` runs stages 2–4; the ``gait18`` back end of ``biodyn run`` calls the same three.
5. :func:`write_id_outputs` — in ``DIR`` (:func:`run_id` = :func:`run_id_setup` of :func:`id_setup`: the options
   resolved into an :class:`IdSetup`, then load → stages 2–4 → outputs, each step done by the model's kind):

   * ``inverse_dynamics.sto`` — generalized forces, OpenSim's column names ``<coordinate>_moment`` /
     ``<coordinate>_force`` (SI, ``inDegrees=no``);
   * ``kinematics_q.sto``, ``kinematics_v.sto``, ``kinematics_a.sto`` — the kinematics used (for the optimal
     method ``kinematics_a.sto`` holds the optimal accelerations and ``kinematics_a_measured.sto`` the input);
   * ``results.json`` — ``residual_rms`` and ``residual_peak``, each ``{"force_N", "moment_Nm"}`` (norms of the
     pelvis residual force and moment over the frames), ``method``, ``engine``, ``filters``, files; for markers on
     the built-in model, ``info.markerset`` / ``markerset_choice`` / ``markerset_fit`` (markers used, extra labels,
     segments left to the joint prior, subject prefix), ``info.window`` (how the window was chosen, excluded
     intervals), ``info.contact`` (thresholds, frames with a foot on the ground on no plate, both feet on one
     plate) and ``info.residual_rms_force_per_body_weight``;
   * ``id_arrays.npz`` — for the forward-dynamics helpers: ``time`` (N,) [s], ``q`` (N, nq), ``v`` (N, nv),
     ``a`` (N, nv) (the accelerations the moments were computed with), ``a_measured`` (N, nv), ``tau`` (N, nv)
     [N, N·m], ``coordinate_names`` (nv,), ``q_labels`` (nq,), ``residual`` (N, 6) (base generalized forces),
     ``residual_force_ground`` / ``residual_moment_ground`` (N, 3) (the residual as a wrench in ground, moment
     about the pelvis origin; NaN for engines without a free-flyer),
     ``wrench_applied_to`` (W,), ``wrench_force`` / ``wrench_moment`` / ``wrench_point`` (W, N, 3) in ground
     (moment about the point), and the strings ``engine``, ``model``, ``method``. ``q``/``v`` follow the engine's
     convention (Pinocchio: free-flyer position + quaternion xyzw, velocity in the pelvis frame; OpenSim:
     coordinates in CoordinateSet order, radians).
"""
from __future__ import annotations

import copy
import json
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Iterator, Sequence

import numpy as np

import biodyn.io as _io
from biodyn._stats import median, nanmedian
from biodyn.errors import (
    BiodynError,
    BiodynWarning,
    ConfigError,
    InputFileError,
    MissingChannelError,
    UnknownMarkerError,
)
from biodyn.estimation.lab_uncertainty import LabUncertainty, check_uncertainty, compute_lab_terms_3d
from biodyn.kinematics.lab_frame import (
    detect_lab_up,
    lab_to_model_rotation,
    orient_reactions_upward,
    rotate_markers,
    rotate_wrenches,
)
from biodyn.kinematics.lab_frame import read_markers as _read_markers_file
from biodyn.models.markersets import Marker
from biodyn.models.segments18 import LegLengths, lengths_from_info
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
from biodyn.results import Result, write_json
from biodyn.timeseries import TimeSeries
from biodyn.trial import ForcePlate, Wrench

if TYPE_CHECKING:  # pragma: no cover
    from biodyn.models.marker_model import SubjectMeasurements

__all__ = [
    "LoadedModel",
    "IdRun",
    "load_model",
    "select_stillest_window",
    "estimate_height_from_static",
    "read_ground_reactions",
    "lab_to_model_rotation",
    "detect_lab_up",
    "orient_reactions_upward",
    "rotate_markers",
    "rotate_wrenches",
    "resample_wrenches",
    "analysis_window",
    "wrenches_to_plates",
    "IdInputs",
    "IdKinematics",
    "read_id_inputs",
    "choose_id_window",
    "analysis_instants",
    "compute_id_kinematics",
    "compute_id_dynamics",
    "run_inverse_dynamics",
    "write_id_outputs",
    "run_id",
    "IdSetup",
    "id_setup",
    "id_config",
    "id_layout_files",
    "write_id_files",
    "subject_from_trial",
    "trial_model_arguments",
    "print_id_summary",
    "run_id_setup",
    "reload_model",
    "run_planar_id",
    "planar_id_config",
    "DEFAULT_FORCE_RESOLUTION_N",
    "DEFAULT_MOMENT_RESOLUTION_NM",
    "IK_RMS_WARN_M",
]

#: Plate resolutions of Cahouët et al. (2002) §2.3.1 (AMTI): 1 N horizontal, 3 N vertical, 3 N·m.
DEFAULT_FORCE_RESOLUTION_N = (1.0, 3.0, 1.0)
DEFAULT_MOMENT_RESOLUTION_NM = 3.0
#: IK marker RMS error [m] above which ``biodyn id`` warns (OpenSim's IK guideline: RMS under 1-2 cm).
IK_RMS_WARN_M = 0.02
_METHODS = ("top-down", "bottom-up", "optimal", "corrected")
#: ``--filter`` values for an ``.osim`` model: OpenSim's ID processing with or without its low-pass.
_OSIM_FILTERS = ("butterworth", "none")


@dataclass(frozen=True)
class LoadedModel:
    """A model ready for ID: the engine, its kind and (built-ins) the calibrated marker set."""

    engine: Any
    kind: str
    name: str
    markerset: Any = None
    info: dict = field(default_factory=dict)

    @property
    def ops(self) -> "_ModelOps":
        """What the ID stages do for this kind of model (:class:`_ModelOps`): the stages never ask for ``kind``."""
        try:
            return _MODEL_OPS[self.kind]
        except KeyError:
            raise ConfigError(f"LoadedModel kind {self.kind!r} has no ID stages; known kinds: "
                              f"{', '.join(_MODEL_OPS)} (build it with load_model)") from None


def load_model(model: str, /, *, engine: str | None = None, height_m: float | None = None,
               mass_kg: float | None = None, static=None, markerset: str = "auto",
               lab_rotation="auto", markers=None) -> LoadedModel:
    """The engine for ``model``: an ``.osim`` path (OpenSim engine) or ``"18seg"`` (Pinocchio).

    The ``18seg`` model is scaled from ``height_m`` and ``mass_kg`` (de Leva), except its thighs, shanks and hip
    width when the motion trial (else the static trial) is a ``.c3d`` with the Plug-in Gait lower-body markers and
    ``PROCESSING`` measurements: then they are the marker-defined joint centres' distances
    (:func:`~biodyn.models.marker_model.joint_centre_lengths`), with de Leva's thigh and shank inertia scaled to
    them; with such a static ``.c3d``, also the feet (``‖HEE−TOE‖`` − marker radius, de Leva's foot scaled to it)
    and the ankle heights (the ankle centres above the floor); ``info["segment_lengths"]`` says which, and why
    (absent for a non-C3D trial). The static calibration
    places the markers on that model; with such a model and a Plug-in Gait ``.c3d`` static, its static pose is
    fitted with the model's hip, knee and ankle centres held at the static's marker-defined ones (fixed virtual
    markers, not used by the IK), ``info["calibration_joint_centres"]`` giving the remaining distances [m].

    Parameters
    ----------
    model : str
        ``.osim`` file, or the built-in name ``18seg``.
    engine : {"pinocchio", "opensim"} or None, keyword-only
        Default None: inferred from ``model`` (``.osim`` → ``opensim``, a built-in name → ``pinocchio``).
    height_m, mass_kg : float, keyword-only
        Subject stature [m] and mass [kg] for a built-in model.
    static : path or TimeSeries, keyword-only
        Static trial (TRC/C3D) to calibrate the marker set on the built-in model (and, a Plug-in Gait C3D, the
        segment lengths when ``markers`` cannot give them).
    markerset : str, keyword-only
        Built-in marker set name or TOML path (``opensim_gait``, ``plug_in_gait``, ``plug_in_gait_lower``), or
        ``"auto"`` (default): the set whose segments the labels of ``markers`` (else of ``static``) determine
        (:func:`~biodyn.models.markersets.detect_markerset`); without either it is chosen when the markers come,
        in :func:`run_inverse_dynamics`.
    markers : path or TimeSeries, keyword-only
        The motion trial, for ``markerset="auto"`` and the marker-defined segment lengths (a ``.c3d`` path, or
        markers read from one: ``meta["source"]``).
    lab_rotation : (3, 3) array_like, "auto" or None, keyword-only
        Lab → model axes (:func:`lab_to_model_rotation`) applied to the static trial; ``"auto"`` (default): from
        the static's own markers (:func:`detect_lab_up`); None: none.
    """
    if engine is None:
        engine = "opensim" if str(model).endswith(".osim") else "pinocchio"
    if str(model).endswith(".osim"):
        if engine != "opensim":
            raise ConfigError(f"model {model} is an OpenSim model: use --engine opensim (Pinocchio cannot read .osim)")
        from biodyn.engines import OpenSimEngine

        if not Path(model).exists():
            raise InputFileError(model, "model file not found")
        return LoadedModel(OpenSimEngine(Path(model)), "osim", Path(model).stem, info={"file": str(model)})
    if model == "planar":
        raise ConfigError("load_model loads a 3D model ('18seg' or an .osim file); the planar chain of Cahouët et al. "
                          "runs as a whole: run_id(model='planar', ...) or `biodyn id --model planar`")
    if model != "18seg":
        raise ConfigError(f"unknown model {model!r}: give an .osim file or a built-in name ('18seg'; the planar "
                          "chain runs through run_id(model='planar', ...))")
    _check_builtin_engine(engine)
    height_m, mass_kg = _check_subject(height_m, mass_kg)
    from biodyn.engines import build_18seg

    lengths, lengths_info = _marker_defined_lengths(markers, static=False, mass_kg=mass_kg)
    if static is not None:  # the feet (and, without the motion trial's, the legs) from the standing trial
        st_lengths, static_info = _marker_defined_lengths(static, static=True, mass_kg=mass_kg)
        if lengths is None:
            lengths, lengths_info = st_lengths, static_info if static_info is not None else lengths_info
        elif st_lengths is not None and lengths_info is not None and static_info is not None:
            lengths = ({k: replace(v, foot_m=st_lengths[0][k].foot_m, ankle_height_m=st_lengths[0][k].ankle_height_m)
                        for k, v in lengths[0].items()}, lengths[1])
            lengths_info.update({k: static_info[k] for k in ("foot_m", "ankle_height_m") if k in static_info})
            st_name = Path(str(getattr(static, "meta", {}).get("source", static))).name
            lengths_info["why"] += f"; the feet from the static trial ({st_name}): " + (
                "foot = ‖HEE−TOE‖ − marker radius (Plug-in Gait's FootLength; de Leva's foot scaled to it), ankle "
                "height = the ankle centre above the floor")
    eng = build_18seg(height_m=float(height_m), mass_kg=float(mass_kg),
                      **({} if lengths is None else {"leg_lengths": lengths[0], "hip_width_m": lengths[1]}))
    info: dict[str, Any] = {"height_m": float(height_m), "mass_kg": float(mass_kg)}
    if lengths_info is not None:
        info["segment_lengths"] = lengths_info
    if markerset == "auto" and markers is None and static is None:
        return LoadedModel(eng, "18seg", "18seg", markerset=None, info=dict(info, markerset="auto"))
    ms, choice = _choose_markerset(markerset, markers if markers is not None else static)
    info["markerset"] = ms.name
    info["markerset_choice"] = choice
    if static is not None:
        from biodyn.models.calibration import calibrate_markerset

        st = _read_markers(static) if not isinstance(static, TimeSeries) else static
        if isinstance(lab_rotation, str) and lab_rotation == "auto":  # the model's up axis: against gravity
            lab_rotation = lab_to_model_rotation(detect_lab_up(markers=st),
                                                 model_up=-np.asarray(eng.gravity))
        if lab_rotation is not None and not np.allclose(lab_rotation, np.eye(3)):
            st = rotate_markers(st, lab_rotation)
        st = select_stillest_window(st)
        centres, why = (None, "") if lengths is None else _static_joint_centres(static, st, mass_kg=mass_kg)
        if centres is None:
            cal = calibrate_markerset(ms, eng, st, ignore_unknown=True)
            ms = cal.markerset
        else:  # the model's hip, knee and ankle centres held at the marker-defined ones in the static pose
            cal = calibrate_markerset(_with_centre_markers(ms), eng, _with_centre_labels(st, centres),
                                      ignore_unknown=True)
            ms = cal.markerset.subset([n for n in cal.markerset.names if not n.startswith(_CENTRE_PREFIX)])
            got = eng.point_positions(cal.q, [f"{b}_{s.lower()}" for s in "LR" for b in _CENTRE_BODY.values()],
                                      np.zeros((6, 3)))
            want = np.array([centres[f"{s}{j}"] for s in "LR" for j in _CENTRE_BODY])
            info["calibration_joint_centres"] = {
                "why": why, "distance_after_m": {f"{s}{j}": float(np.linalg.norm(g - w)) for (s, j), g, w in
                                                 zip([(s, j) for s in "LR" for j in _CENTRE_BODY], got, want)}}
        info.update(static=str(static), calibration_rms_before_m=cal.rms_before_m,
                    calibration_rms_after_m=cal.rms_after_m)
    else:
        ms = ms.for_height(float(height_m))
    return LoadedModel(eng, "18seg", "18seg", markerset=ms, info=info)


def _check_builtin_engine(engine, /) -> None:
    if engine not in (None, "pinocchio"):
        raise ConfigError("the built-in 18seg model runs on --engine pinocchio")


def _check_subject(height_m: float | None, mass_kg: float | None, /) -> tuple[float, float]:
    if height_m is None or mass_kg is None:
        raise ConfigError("the built-in 18seg model is scaled from the subject: give --height (m) and --mass (kg)")
    return float(height_m), float(mass_kg)


def subject_from_trial(markers, grf, /, *, static=None, height_m: float | None = None,
                       mass_kg: float | None = None) -> tuple[float | None, float | None]:
    """The subject's stature and mass for the built-in model, those not given taken from the trial's files.

    A ``.c3d`` (``markers``, else ``grf``) gives its subject parameters; without a stature but with a ``static``
    trial, the stature is estimated from it (:func:`estimate_height_from_static`).

    Parameters
    ----------
    markers, grf : path or None
        The motion trial and its force file.
    static : path or None, keyword-only
    height_m, mass_kg : float or None, keyword-only
        Given values [m], [kg] (kept).

    Returns
    -------
    (float or None, float or None)
        Stature [m] and mass [kg]; None where the files do not say.
    """
    c3d = next((f for f in (markers, grf) if f is not None and str(f).lower().endswith(".c3d")), None)
    if (height_m is None or mass_kg is None) and c3d is not None:
        subj = _read_c3d(c3d).subject
        height_m = subj.height_m if height_m is None and np.isfinite(subj.height_m) else height_m
        mass_kg = subj.mass_kg if mass_kg is None and np.isfinite(subj.mass_kg) else mass_kg
    if height_m is None and static is not None:
        height_m = estimate_height_from_static(static)
    return height_m, mass_kg


def trial_model_arguments(markers, grf, /, *, external_loads=None) -> dict:
    """:func:`load_model`'s ``markers`` and ``lab_rotation`` from the motion trial (``segment_lengths = "trial"``).

    The markers (read, for the marker-defined segment lengths of a Plug-in Gait ``.c3d``) and the lab → model
    rotation of the lab vertical of the markers and the ground reactions (:func:`detect_lab_up`), which the static
    calibration applies.

    Parameters
    ----------
    markers : path or None
        The motion trial (None: a coordinates file; the vertical from the plates).
    grf : path
        The force file.
    external_loads : path or None, keyword-only
        OpenSim ExternalLoads XML of ``grf``.

    Returns
    -------
    dict
        ``{"lab_rotation": (3, 3) ndarray, "markers": TimeSeries or None}``.
    """
    mk = _read_markers(markers) if markers is not None else None
    R = lab_to_model_rotation(detect_lab_up(markers=mk, wrenches=read_ground_reactions(
        grf, external_loads=external_loads)))
    return {"lab_rotation": R, "markers": mk}


_CENTRE_PREFIX = "biodyn_jc_"  # no colon: not a Vicon subject prefix
_CENTRE_BODY = {"HJC": "thigh", "KJC": "shank", "AJC": "hindfoot"}  # each centre is that body's frame origin


def _static_joint_centres(static, markers: TimeSeries, /, *, mass_kg) -> tuple[dict | None, str]:
    """Mean marker-defined hip/knee/ankle centres [m] of the static window ``markers`` (model axes), or (None, why)."""
    if isinstance(static, TimeSeries) or Path(static).suffix.lower() != ".c3d":
        return None, "the static trial is not a C3D"
    from biodyn.models.marker_model import joint_centres  # here: only a C3D static reads it (`biodyn id` loads less)

    try:
        meas = _pig_measurements(_read_c3d(static), Path(static).name, mass_kg=mass_kg)
        jc, _ = joint_centres(markers, meas)
    except BiodynError as exc:
        return None, f"{Path(static).name}: {exc}"
    mean = {k: np.nanmean(v, axis=0) for k, v in jc.items()}
    if not all(np.isfinite(v).all() for v in mean.values()):
        return None, f"{Path(static).name}: a joint centre is never visible in the stillest 0.5 s"
    return mean, (f"{Path(static).name}: the static pose is fitted with the model's hip, knee and ankle centres "
                  "held at the marker-defined ones (mean over the stillest 0.5 s), then the markers are placed")


def _with_centre_markers(ms, /):
    """``ms`` plus a fixed virtual marker per hip/knee/ankle centre at its body's origin, dominating the static fit."""
    w = 10.0 * float(np.max(ms.calibration_weights)) if len(ms) else 1.0
    extra = tuple(Marker(f"{_CENTRE_PREFIX}{s}{j}", f"{b}_{s.lower()}", (0.0, 0.0, 0.0), weight=w, fixed=True,
                         calibration_weight=w) for s in "LR" for j, b in _CENTRE_BODY.items())
    return replace(ms, markers=ms.markers + extra)


def _with_centre_labels(markers: TimeSeries, centres: dict, /) -> TimeSeries:
    """``markers`` plus the centres (constant over the window) labelled as :func:`_with_centre_markers` names them."""
    names = [f"{s}{j}" for s in "LR" for j in _CENTRE_BODY]
    add = np.broadcast_to(np.array([centres[n] for n in names])[None], (markers.values.shape[0], len(names), 3))
    return TimeSeries(markers.time, np.concatenate([markers.values, add], axis=1),
                      labels=tuple(markers.labels) + tuple(_CENTRE_PREFIX + n for n in names), unit=markers.unit,
                      frame=markers.frame, meta=markers.meta)


def _pig_measurements(trial, name: str, /, *, mass_kg) -> SubjectMeasurements:
    """The Plug-in Gait subject measurements of a C3D's ``PROCESSING``, ``mass_kg`` for a missing ``Bodymass``."""
    from biodyn.models.marker_model import SubjectMeasurements  # here: C3D statics only (`biodyn id` loads less)

    values = dict(trial.subject.extra)
    if mass_kg is not None and not values.get("Bodymass"):
        values["Bodymass"] = float(mass_kg)
    return SubjectMeasurements.from_mapping(values, source=f"{name} PROCESSING")


def _marker_defined_lengths(source, /, *, static: bool, mass_kg: float | None = None
                            ) -> tuple[tuple[dict, float] | None, dict | None]:
    """The 18-segment model's thigh/shank lengths and hip width from a Plug-in Gait C3D's joint centres.

    ``source`` (a path, or markers whose ``meta["source"]`` is one) is a ``.c3d`` with the Plug-in Gait lower-body
    markers and the subject measurements in ``PROCESSING``: the joint centres of the marker-defined model
    (:func:`~biodyn.models.marker_model.joint_centre_lengths`) on its stillest 0.5 s (static) or whole trial give
    ``({"r": LegLengths, "l": LegLengths}, hip width [m])`` and the ``segment_lengths`` entry of the model info.
    Any other source: ``(None, None)`` for a non-C3D (nothing said, the height-scaled model as before), or
    ``(None, {"source": "height", "why": …})`` for a C3D the model cannot be built from. ``mass_kg`` stands in
    for a missing ``PROCESSING:Bodymass`` (the lengths do not depend on it).
    """
    if isinstance(source, TimeSeries):
        source = source.meta.get("source")
    if source is None or Path(source).suffix.lower() != ".c3d":
        return None, None
    from biodyn.models.marker_model import joint_centre_lengths  # here: C3D sources only (`biodyn id` loads less)

    name = Path(source).name
    try:
        trial = _read_c3d(source)
        if trial.markers is None:
            raise MissingChannelError(f"{name} holds no marker trajectories")
        meas = _pig_measurements(trial, name, mass_kg=mass_kg)
        mk = _read_markers(source)  # as the IK reads them: Vicon subject prefixes stripped
        mk = select_stillest_window(mk) if static else mk
        got = joint_centre_lengths(mk, meas)
        feet = {s: {k: got[k][s] for k in ("foot_m", "ankle_height_m") if static and np.isfinite(got[k][s])}
                for s in ("L", "R")}  # a standing trial's feet: heel → toe, ankle centre above the floor
        legs = {s.lower(): LegLengths(got["thigh_m"][s], got["shank_m"][s], **feet[s]) for s in ("L", "R")}
        if not 0.05 < got["hip_width_m"] < 0.5:
            raise ConfigError(f"hip centres {got['hip_width_m']:.3f} m apart")
    except BiodynError as exc:
        return None, {"source": "height", "why": f"{name}: no marker-defined segment lengths ({exc}); the thighs, "
                      "shanks and hip width are scaled from the height"}
    return (legs, got["hip_width_m"]), {
        "source": "marker-defined joint centres",
        "why": f"{name} ({'static trial, stillest 0.5 s' if static else 'motion trial'}) has the Plug-in Gait "
               "lower-body markers and PROCESSING measurements: thigh = ‖HJC−KJC‖, shank = ‖KJC−AJC‖ (median), de "
               "Leva's thigh and shank inertia scaled to them and the mass"
               + ("; foot = ‖HEE−TOE‖ − marker radius (Plug-in Gait's FootLength; de Leva's foot scaled to it), "
                  "ankle height = the ankle centre above the floor" if static else ""),
        "thigh_m": {s: got["thigh_m"][s] for s in ("L", "R")}, "shank_m": {s: got["shank_m"][s] for s in ("L", "R")},
        **{k: {s: feet[s][k] for s in ("L", "R")} for k in ("foot_m", "ankle_height_m")
           if all(k in feet[s] for s in ("L", "R"))},
        "hip_width_m": got["hip_width_m"], "methods": got["methods"]}


def select_stillest_window(markers: TimeSeries, /, *, duration_s: float = 0.5) -> TimeSeries:
    """The ``duration_s`` window of a static/calibration trial in which the markers move least.

    Speed = median over the visible markers of the frame-to-frame displacement; the window with the smallest mean
    speed (frames with fewer than half the markers visible excluded) is returned. Functional-calibration trials
    (hip circles, ...) then still give a standing pose.

    Parameters
    ----------
    markers : TimeSeries
        ``(N, M, 3)`` [m].
    duration_s : float, keyword-only
        Window length [s].

    Returns
    -------
    TimeSeries
        The window's frames.
    """
    X = markers.values
    n = X.shape[0]
    w = max(1, min(n, int(round(duration_s * markers.rate_hz)) if n > 1 else 1))
    if n <= w:
        return markers
    vis = np.isfinite(X).all(axis=2)
    step = np.linalg.norm(np.diff(X, axis=0), axis=2)
    with np.errstate(all="ignore"):
        speed = nanmedian(np.where(vis[1:] & vis[:-1], step, np.nan), axis=1)
    enough = vis.sum(axis=1) >= 0.5 * vis.sum(axis=1).max()
    speed = np.where(np.isfinite(speed) & enough[1:], speed, np.inf)
    score = np.convolve(speed, np.ones(w - 1 if w > 1 else 1), mode="valid")
    i0 = int(np.argmin(score))
    return TimeSeries(markers.time[i0:i0 + w], X[i0:i0 + w], labels=markers.labels, unit=markers.unit,
                      frame=markers.frame, meta=markers.meta)


def estimate_height_from_static(static, /) -> float:
    """Stature [m] from a static trial: the highest marker above the floor in the stillest 0.5 s.

    Height = highest mean marker position along the detected vertical (:func:`detect_lab_up`) above the floor —
    the lab's zero when the lowest marker is within 10 cm above it, else the lowest marker. A head-top marker sits
    ~1 cm above the vertex, so the estimate is good to ~1–2 cm when the set has head and foot markers.

    Parameters
    ----------
    static : path or TimeSeries
        The static trial (.trc/.c3d).

    Returns
    -------
    float
        Stature [m].

    Raises
    ------
    ConfigError
        The result is not a plausible adult stature (1.3–2.3 m), e.g. without head markers: pass ``--height``.
    """
    st = _read_markers(static) if not isinstance(static, TimeSeries) else static
    up = detect_lab_up(markers=st)
    st = select_stillest_window(st)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # never-visible markers: all-NaN columns
        h = np.nanmean(st.values @ up, axis=0)  # (M,) mean height of each marker
    h = h[np.isfinite(h)]
    if h.size < 3:
        raise ConfigError("cannot estimate the stature from the static trial (fewer than 3 visible markers)")
    floor = 0.0 if 0.0 <= h.min() < 0.1 else float(h.min())
    height = float(h.max() - floor)
    if not 1.3 <= height <= 2.3:
        raise ConfigError(f"the static trial's markers span {height:.2f} m vertically, not a plausible stature; "
                          "pass --height (m)")
    return height


def _usable_labels(mk: TimeSeries) -> tuple[str, ...]:
    """Labels visible (finite) in at least one frame."""
    vis = np.isfinite(mk.values).all(axis=2).any(axis=0)
    return tuple(lb for lb, v in zip(mk.labels, vis) if v)


def _choose_markerset(markerset, markers):
    """``(MarkerSet, how it was chosen)``.

    ``"auto"`` detects it from the labels of ``markers`` (path or TimeSeries), else the named/TOML set; explicit sets
    that do not fit are refused by :func:`_check_markerset`.
    """
    from biodyn.models.markersets import detect_markerset, load_markerset
    from biodyn.models.segments18 import SEGMENT_NAMES

    if markerset != "auto":
        return load_markerset(markerset), "given (--markerset)"
    mk = markers if isinstance(markers, TimeSeries) else _read_markers(markers)
    src = mk.meta.get("source", "the markers") if isinstance(mk.meta, dict) else "the markers"
    ms, fit, fits = detect_markerset(mk.labels, usable=_usable_labels(mk), segments=SEGMENT_NAMES)
    counts = ", ".join(f"{f.markerset} {len(f.matched)}{'' if f.ok else ' (does not fit)'}" for f in fits)
    return ms, f"detected from the labels of {src} (markers matched: {counts})"


def _check_markerset(ms, mk: TimeSeries, *, source="the markers") -> dict:
    """Refuse markers that do not determine every segment the set tracks; the report for results.json.

    Raises :class:`~biodyn.errors.UnknownMarkerError` naming the segments, their missing and found labels and a
    built-in set that fits the labels when there is one. Frames where a tracked segment has fewer than three
    visible points (markers + proximal joint centre) are counted per segment (gaps: the IK holds it by the joint
    prior there).
    """
    from biodyn.models.markersets import assess_markerset, detect_markerset
    from biodyn.models.segments18 import SEGMENT_NAMES

    usable = _usable_labels(mk)
    fit = assess_markerset(ms, mk.labels, usable=usable, segments=SEGMENT_NAMES)
    if not fit.ok:
        try:
            alt, _, _ = detect_markerset(mk.labels, usable=usable, segments=SEGMENT_NAMES)
            fix = f"Try --markerset {alt.name} (model.markerset = {alt.name!r} in a set-up): it fits these labels"
        except UnknownMarkerError:
            fix = ("Fix: give --markerset FILE.toml (model.markerset in a set-up) mapping your labels onto a built-in "
                   f"set (base = {ms.name!r} with a [labels] table, see biodyn.models.markersets)")
        raise UnknownMarkerError(f"{source}: marker set {ms.name!r} cannot determine every segment: "
                                 f"{fit.describe_failure()}; labels in the file not in the set: {fit.extra_summary()}. "
                                 f"{fix}")
    vis = np.isfinite(mk.values).all(axis=2)
    col = {lb: i for i, lb in enumerate(mk.labels)}
    gaps = {}
    for seg, names in fit.found.items():
        if seg in fit.untracked:
            continue
        n_pts = vis[:, [col[n] for n in names]].sum(axis=1) + (0 if seg == "pelvis" else 1)
        bad = int(np.count_nonzero(n_pts < 3))
        if bad:
            gaps[seg] = bad
    if gaps:
        import warnings

        warnings.warn(f"{source}: in some frames segments have fewer than 3 visible points (held by the IK joint "
                      f"prior there): {', '.join(f'{k} {v} frames' for k, v in gaps.items())}", BiodynWarning,
                      stacklevel=3)
    return {"name": ms.name, "markers_used": list(fit.matched), "extra_labels": list(fit.extra),
            "untracked_segments": {k: v + "; kept in the neutral pose relative to its parent (IK joint prior)"
                                   for k, v in fit.untracked.items()},
            "frames_with_undetermined_segments": gaps,
            "subject_prefix": (mk.meta or {}).get("subject_prefix") if isinstance(mk.meta, dict) else None}


#: The files read so far by the :func:`run_id` call of this context (:func:`_reading_each_file_once`); None outside.
_READ: ContextVar[dict | None] = ContextVar("biodyn_id_files_read", default=None)


@contextmanager
def _reading_each_file_once() -> Iterator[None]:
    """Within the block (or the decorated call), :func:`_read_once` reads each input file once.

    ``biodyn id`` reads the markers and the ground reactions both to find the lab's vertical and as the inputs of
    the stages.
    """
    token = _READ.set({})
    try:
        yield
    finally:
        _READ.reset(token)


def _read_once(what: str, read: Callable[[], Any], *paths) -> Any:
    """``read()``, or (inside :func:`_reading_each_file_once`) a deep copy of what it returned for the same files.

    The files are named by ``paths`` (None entries ignored), each keyed by its resolved path, size and modification
    time; every caller gets its own copy, so a caller changing what it got cannot change another's input.
    """
    done = _READ.get()
    if done is None:
        return read()
    try:
        key = (what,) + tuple((str(Path(f).resolve()), Path(f).stat().st_size, Path(f).stat().st_mtime_ns)
                              for f in paths if f is not None)
    except OSError:  # a missing file: the reader's own error
        return read()
    if key not in done:
        done[key] = read()
    return copy.deepcopy(done[key])


def _read_markers(path, /) -> TimeSeries:
    """:func:`biodyn.kinematics.lab_frame.read_markers` (once per file in a :func:`run_id` call)."""
    return _read_once("markers", lambda: _read_markers_file(path), path)


def _read_c3d(path):
    return _read_once("c3d", lambda: _io.read_c3d(path), path)  # ezc3d, imported by the reader


def read_ground_reactions(path, /, *, external_loads=None) -> tuple[Wrench, ...]:
    """Ground reactions as wrenches in ground (force [N], moment [N·m] about ``point`` [m]).

    Parameters
    ----------
    path : path
        ``.mot``/``.sto`` (OpenSim GRF) or ``.c3d`` (force platforms: force and free moment at the COP).
    external_loads : path, keyword-only
        OpenSim ExternalLoads XML for a ``.mot`` (gives ``applied_to``). Without it the ``<prefix>ground_force_v``,
        ``_p`` and ``<prefix>ground_torque_`` column triples are found by name and left unassigned.
    """
    return _read_once("ground reactions", lambda: _read_ground_reactions(path, external_loads=external_loads), path,
                      external_loads)


def _read_ground_reactions(path, /, *, external_loads=None) -> tuple[Wrench, ...]:
    p = Path(path)
    if p.suffix.lower() == ".c3d":
        trial = _read_c3d(p)
        return tuple(fp.as_wrench() for fp in trial.force_plates)
    if external_loads is not None:
        return _io.build_external_wrenches(_io.read_external_loads(external_loads), data=p)
    table = _io.read_mot(p, rotational=())
    prefixes = sorted({lab[: -len("ground_force_vx")] for lab in table.labels if lab.endswith("ground_force_vx")})
    if not prefixes:
        raise MissingChannelError(f"{p}: no '<prefix>ground_force_vx' columns; give --external-loads XML")
    out = []
    for pre in prefixes:
        cols = {k: [f"{pre}{k}{c}" for c in "xyz"] for k in ("ground_force_v", "ground_force_p", "ground_torque_")}
        got = {k: np.column_stack([table.get(c) for c in v]) if all(c in table.labels for c in v) else
               np.zeros((table.n_samples, 3)) for k, v in cols.items()}
        out.append(Wrench(table.time, got["ground_force_v"], got["ground_torque_"], got["ground_force_p"],
                          name=f"{pre}ground_force"))
    return tuple(out)


def resample_wrenches(wrenches: Sequence[Wrench], time, /, *, cutoff_hz: float | None = None,
                      source="the ground reactions") -> tuple[Wrench, ...]:
    """Wrenches at the kinematic ``time``, optionally low-passed.

    Interpolated by natural cubic splines, as OpenSim's ``ExternalForce``.

    A point with NaN samples (a C3D plate's COP where unloaded) is interpolated linearly and stays NaN next to them.
    The wrenches must cover ``time``: a kinematic sample within half a kinematic sample of a wrench's first or
    last sample counts as inside and takes the value at that end (e.g. OpenSim's resampled first frame at
    −4.1e-7 s against a force file starting at 0); beyond that, :class:`~biodyn.errors.ConfigError` names the
    spans and the ``--t0``/``--t1`` that fit both.

    Parameters
    ----------
    wrenches : sequence of Wrench
    time : (N,) ndarray [s]
    cutoff_hz : float, keyword-only
        Zero-lag Butterworth (4th order, net cut-off) of force and moment before resampling; the point is not filtered.
    source : str or path, keyword-only
        The force file, for messages.
    """
    from biodyn.signal import filter_butterworth
    from biodyn.signal.opensim_processing import fit_natural_spline

    t = np.asarray(time, float)
    half = _half_sample(t) + 1e-9
    out = []
    for w in wrenches:
        if t.min() < w.time[0] - half or t.max() > w.time[-1] + half:
            lo, hi = max(t.min(), w.time[0]), min(t.max(), w.time[-1])
            fix = (f"pass --t0 {lo:.4f} --t1 {hi:.4f} (time_range=({lo:.4f}, {hi:.4f}) in Python)" if lo < hi
                   else "give a force file recorded with the motion")
            raise ConfigError(f"{source}: {w.name or 'a wrench'} covers [{w.time[0]:.4f}, {w.time[-1]:.4f}] s but "
                              f"the kinematics window is [{t.min():.4f}, {t.max():.4f}] s; {fix}")
    for w in wrenches:
        te = np.clip(t, w.time[0], w.time[-1])  # evaluation times: within half a sample of an end -> that end
        F, M, P = (np.nan_to_num(x) for x in (w.force, w.moment, w.point))
        if cutoff_hz is not None:
            fs = (w.time.size - 1) / (w.time[-1] - w.time[0])
            F = filter_butterworth(F, cutoff_hz=cutoff_hz, fs_hz=fs)
            M = filter_butterworth(M, cutoff_hz=cutoff_hz, fs_hz=fs)
        vals = [fit_natural_spline(w.time, X, degree=3)(te) for X in (F, M)]
        if np.all(np.isfinite(w.point)):
            pt = fit_natural_spline(w.time, P, degree=3)(te)
        else:  # C3D plates: COP undefined (NaN) when unloaded -> linear, NaN where a neighbour is NaN
            pt = np.column_stack([np.interp(te, w.time, w.point[:, i]) for i in range(3)])
        out.append(replace(w, time=t, force=vals[0], moment=vals[1], point=pt))
    return tuple(out)


def wrenches_to_plates(wrenches: Sequence[Wrench], /) -> tuple[ForcePlate, ...]:
    """Ground-frame wrenches at the COP as :class:`~biodyn.trial.ForcePlate` (for automatic foot assignment)."""
    out = []
    for w in wrenches:
        if w.expressed_in != "ground" or w.point_expressed_in != "ground":
            raise ConfigError(f"wrench {w.name}: automatic assignment needs force and point in ground")
        out.append(ForcePlate(w.name, w.time, w.force, w.moment + np.cross(w.point, w.force), w.point, w.moment))
    return tuple(out)


@dataclass(frozen=True)
class IdRun(Result):
    """Everything one ``biodyn id`` run computed (see the module docstring for the files)."""

    method: str = ""
    engine: str = ""
    model: str = ""
    time: np.ndarray = field(default_factory=lambda: np.zeros(0))
    q: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    v: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    a: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    a_measured: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    q_labels: tuple = ()
    coordinate_names: tuple = ()
    force_labels: tuple = ()
    inverse_dynamics: Any = None
    optimal: Any = None
    ik: Any = None
    wrenches: tuple = ()
    filters: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)

    def summary(self) -> dict:
        """``residual_rms`` / ``residual_peak`` {"force_N", "moment_Nm"} and the run description."""
        fn, mn = self.inverse_dynamics.residual_norms()
        return {"method": self.method, "engine": self.engine, "model": self.model, "filters": self.filters,
                "n_frames": int(self.time.size), "time_range_s": [float(self.time[0]), float(self.time[-1])],
                "residual_rms": {"force_N": float(np.sqrt(np.mean(fn**2))),
                                 "moment_Nm": float(np.sqrt(np.mean(mn**2)))},
                "residual_peak": {"force_N": float(fn.max()), "moment_Nm": float(mn.max())},
                "info": self.info}


def _force_labels(engine, names):
    labels = getattr(engine, "generalized_force_labels", None)
    if labels:
        return tuple(labels)
    return tuple(n + ("_force" if n.split("_")[-1] in ("tx", "ty", "tz") else "_moment") for n in names)


def _opensim_base(engine) -> list[int]:
    names = list(engine.coordinate_names)
    want = ["pelvis_tx", "pelvis_ty", "pelvis_tz", "pelvis_tilt", "pelvis_list", "pelvis_rotation"]
    if all(w in names for w in want):
        return [names.index(w) for w in want]
    rot = np.asarray(engine.rotational)
    first6 = list(range(6))
    return [i for i in first6 if not rot[i]] + [i for i in first6 if rot[i]]


def _opensim_kinematics(engine, path, *, cutoff_hz, time_range, angle_unit=None, couplers="model", speeds="spline"):
    """q, q̇, q̈ of an ``.osim`` model from a coordinates file, as OpenSim's InverseDynamicsTool computes them.

    The file is read by :func:`biodyn.dynamics.opensim_coordinates.read_model_coordinates` (inDegrees or
    ``angle_unit``, state-path labels, locked coordinates at their defaults, couplers), then processed by
    :func:`~biodyn.signal.opensim_processing.process_coordinates_like_opensim_id` (``cutoff_hz`` None: no padding
    or filtering). ``speeds``: ``"spline"`` — q̇ and q̈ are the first and second derivatives of the coordinate
    splines, as OpenSim's tool (a file's ``…/speed`` columns are only compared with them); ``"file"`` — q̇ is the
    file's speed columns through the same processing and q̈ their spline's derivative (every coordinate with a
    speed column; the others keep the coordinate spline's derivatives). Returns ``t, q, v, a, (sig_q, sig_v,
    sig_a), filters`` with ``filters["coordinates_file"]`` the reader's ``info``.
    """
    from biodyn.dynamics.opensim_coordinates import read_model_coordinates
    from biodyn.signal.opensim_processing import process_coordinates_like_opensim_id

    mc = read_model_coordinates(engine, path, angle_unit=angle_unit, couplers=couplers)
    raw = TimeSeries(mc.time, mc.values, labels=mc.labels)
    rot = np.asarray(engine.rotational)
    window = analysis_window(raw.time, time_range, source=path)
    pc = process_coordinates_like_opensim_id(raw.time, raw.values, labels=raw.labels, rotational=rot,
                                             in_degrees=False, cutoff_hz=cutoff_hz, time_range=None)
    keep = _in_window(pc.time, window)
    info = dict(mc.info)
    qd, qdd = pc.qd, pc.qdd
    if speeds not in ("spline", "file"):
        raise ConfigError(f"--speeds must be spline or file, found {speeds!r}")
    if speeds == "file" and not mc.speeds:
        raise ConfigError(f"--speeds file: {path} has no speed columns (/jointset/<joint>/<coordinate>/speed); use "
                          "--speeds spline (the derivatives of the coordinates, as OpenSim's InverseDynamicsTool)")
    if mc.speeds:
        ps = process_coordinates_like_opensim_id(raw.time, np.column_stack(list(mc.speeds.values())),
                                                 labels=tuple(mc.speeds), rotational=np.zeros(len(mc.speeds), bool),
                                                 in_degrees=False, cutoff_hz=cutoff_hz, time_range=None)
        cols = [mc.labels.index(c) for c in mc.speeds]
        dv = {c: float(np.max(np.abs(ps.q[keep, k] - pc.qd[keep, j]))) for k, (c, j) in enumerate(zip(mc.speeds, cols))}
        if speeds == "file":
            qd, qdd = pc.qd.copy(), pc.qdd.copy()
            qd[:, cols], qdd[:, cols] = ps.q, ps.qd
        info["speeds_in_file"] = {
            "used": speeds == "file",
            "note": ("q̇ = the file's speeds, q̈ = their spline's derivative (--speeds file)" if speeds == "file" else
                     "ID uses the derivatives of the coordinate splines, as OpenSim's InverseDynamicsTool "
                     "(--speeds file uses the file's)"),
            "max_abs_diff_from_spline_derivative": dv}
    # ISO-GUM: 1° / 1 mm resolution of the coordinates (seed 0 §2.3.1) through the same linear processing
    res = np.where(rot, np.deg2rad(1.0), 1e-3) / (2 * np.sqrt(3.0))
    n = raw.time.size
    eye = process_coordinates_like_opensim_id(raw.time, np.eye(n), labels=[str(i) for i in range(n)],
                                              rotational=np.zeros(n, bool), in_degrees=False, cutoff_hz=cutoff_hz,
                                              time_range=None)
    # the odd-reflection padding pins the derivatives at the ends: floor the end frames at the median gain
    gains = [np.sqrt(x[keep] ** 2 @ np.ones(n)) for x in (eye.q, eye.qd, eye.qdd)]
    sig_q, sig_v, sig_a = (np.maximum(g, median(g))[:, None] * res[None] for g in gains)
    filt = {"coordinates": f"OpenSim ID processing (pad, 3rd-order IIR {cutoff_hz} Hz fwd+bwd, quintic natural spline)"
            if cutoff_hz is not None else "none (quintic natural spline)", "coordinates_file": info}
    filt["window_s"] = [float(window[0]), float(window[1])]
    return pc.time[keep], pc.q[keep], qd[keep], qdd[keep], (sig_q, sig_v, sig_a), filt


def _half_sample(t) -> float:
    """Half the median sample interval of ``t`` [s] (0 for a single sample)."""
    t = np.asarray(t, float)
    return 0.5 * float(median(np.diff(t))) if t.size > 1 else 0.0


def _opensim_marker_ik(lm: LoadedModel, markers, *, ik_output=None, ik_setup=None, wrenches=()):
    """OpenSim's IK tool on the loaded ``.osim`` model (:func:`biodyn.kinematics.opensim_ik.run_opensim_ik`).

    ``wrenches``: the trial's plates (lab frame), for the lab's vertical.
    """
    import tempfile

    from biodyn.kinematics.opensim_ik import run_opensim_ik

    out = Path(ik_output) if ik_output is not None else Path(tempfile.mkdtemp(prefix="biodyn_ik_")) / "ik.mot"
    return run_opensim_ik(lm.info["file"], markers, out, ik_setup=ik_setup, wrenches=wrenches)


def _in_window(t, time_range):
    """Samples within ``time_range`` widened by half a sample (sample times printed to ms are not exact)."""
    half = _half_sample(t)
    return (t >= time_range[0] - half) & (t <= time_range[1] + half)


def analysis_window(time, time_range=None, /, *, source="the kinematics") -> tuple[float, float]:
    """The analysis window [s] of a recording sampled at ``time``, before any padding or filtering.

    Default (``time_range`` None, or infinite bounds): the recording's own span ``[time[0], time[-1]]``. A bound
    outside the recording by more than half a sample is clipped to it with a
    :class:`~biodyn.errors.BiodynWarning` that names the option (``--t0``/``--t1``). A window holding no sample
    (within half a sample of its bounds) raises :class:`~biodyn.errors.ConfigError` naming the recording's span.

    Parameters
    ----------
    time : (N,) array_like
        Sample times [s] of the coordinates or markers, as read from the file.
    time_range : (2,) sequence of float or None
        Requested window [s] (``--t0``, ``--t1``).
    source : str or path, keyword-only
        The file, for messages.

    Returns
    -------
    (float, float)
        ``(t0, t1)`` [s], inside the recording.
    """
    import warnings

    t = np.asarray(time, float)
    span = (float(t[0]), float(t[-1]))
    if time_range is None:
        return span
    lo, hi = (float(x) for x in time_range)
    half = _half_sample(t)
    if lo > hi:
        raise ConfigError(f"--t0 {lo:g} s is after --t1 {hi:g} s: give --t0 < --t1")
    outside = [f"{opt} {val:g} s" for opt, val, bad in (("--t0", lo, np.isfinite(lo) and lo < span[0] - half),
                                                          ("--t1", hi, np.isfinite(hi) and hi > span[1] + half)) if bad]
    if outside:
        warnings.warn(f"{source}: {' and '.join(outside)} outside the recording [{span[0]:.4f}, {span[1]:.4f}] s; "
                      "the window is clipped to it", BiodynWarning, stacklevel=2)
    window = (max(lo, span[0]), min(hi, span[1]))
    if not np.any((t >= window[0] - half) & (t <= window[1] + half)):
        raise ConfigError(f"{source}: no sample in the window --t0 {lo:g} --t1 {hi:g} s; the recording spans "
                          f"[{span[0]:.4f}, {span[1]:.4f}] s: choose --t0/--t1 inside it")
    return window


def _marker_kinematics(lm: LoadedModel, markers, *, filter_method, cutoff_hz, rate_hz, time_range, weights,
                       prior_weight, joint_prior, smoothing=0.0, quiet=True, report=None):
    from biodyn.kinematics.ik import propagate_smoothing_uncertainty, smooth_coordinates, solve_ik

    mk = _read_markers(markers) if not isinstance(markers, TimeSeries) else markers
    mk, window = _ik_window(mk, time_range, source=markers if not isinstance(markers, TimeSeries)
                            else "the markers")
    ms = lm.markerset
    checked = _check_markerset(ms, mk, source=(mk.meta or {}).get("source", "--markers"))
    if report is not None:
        report.update(checked)
    sub = ms.subset(checked["markers_used"])
    ik = solve_ik(lm.engine, mk, sub, weights=weights, prior_weight=prior_weight, joint_prior=joint_prior,
                  quiet=quiet)
    kw = dict(method=filter_method, cutoff_hz=cutoff_hz, rate_hz=rate_hz, smoothing=smoothing)
    assert ik.coordinates is not None  # solve_ik always returns the coordinates
    kin = smooth_coordinates(lm.engine, ik.coordinates, **kw)
    sig = propagate_smoothing_uncertainty(ik.coordinates.time, ik.sigma_q, **kw)
    sel = _in_window(kin.time, window)
    filt = {"coordinates": kin.settings, "window_s": [float(window[0]), float(window[1])]}
    return (kin.time[sel], kin.q[sel], kin.v[sel], kin.a[sel], tuple(s[sel] for s in sig), filt, ik)


def _contact_window(lm: LoadedModel, markers: TimeSeries, wrenches, *, grf, R, time_range) -> dict:
    """Foot contact against the plates (:mod:`biodyn.dynamics.plate_contact`) and the default window.

    ``markers`` and ``wrenches`` are in the model axes (y up); C3D plates' corners are rotated by ``R`` the same
    way. Without ``time_range``: the window is the longest run of measured frames within the C3D's events (the
    whole trial when every frame is measured and there are no events: no window is imposed then). Returns
    ``{"window": {...}, "contact": FootContact}``.
    """
    from biodyn.dynamics.plate_contact import choose_window, detect_foot_contact

    feet: dict = {}
    for m in lm.markerset.markers:
        if m.segment.startswith(("hindfoot_", "forefoot_")) and m.name in markers.labels:
            feet.setdefault(m.segment.rsplit("_", 1)[1], []).append(m.name)
    if not feet:
        return {"window": {"chosen": "no foot markers: contact not checked"}, "contact": None}
    outlines = _plate_outlines(grf, R, len(wrenches))
    contact = detect_foot_contact(markers, feet, wrenches, up=(0.0, 1.0, 0.0), outlines=outlines)
    events = (markers.meta or {}).get("events") if isinstance(markers.meta, dict) else None
    if time_range is not None:
        win = {"t0_s": None, "t1_s": None, "chosen": "given (--t0/--t1)"}
    elif contact.measured.all() and not events:
        win = {"t0_s": None, "t1_s": None, "chosen": "the whole trial: every foot in swing or on a loaded plate in "
                                                     "every frame"}
    else:
        _, win = choose_window(contact, events=events)
    return {"window": win, "contact": contact}


#: Pelvis residual force RMS, as a fraction of body weight, above which ``biodyn id`` warns.
RESIDUAL_WARN_BODY_WEIGHT = 0.5


def _residual_against_weight(idr, weight_n: float, info: dict) -> None:
    """Record the residual force RMS / body weight in ``info``; warn above :data:`RESIDUAL_WARN_BODY_WEIGHT`."""
    fn, _ = idr.residual_norms()
    ratio = float(np.sqrt(np.mean(fn**2)) / weight_n)
    info["body_weight_N"] = weight_n
    info["residual_rms_force_per_body_weight"] = ratio
    if ratio > RESIDUAL_WARN_BODY_WEIGHT:
        import warnings

        warnings.warn(f"the pelvis residual force is {ratio:.2f} body weight (RMS): a load the plates did not measure, "
                      "or kinematics that do not fit the trial; see info.contact and ik in results.json",
                      BiodynWarning, stacklevel=3)


def _model_foot_contact(eng, t, q, wrenches, *, grf, R) -> dict:
    """:func:`_flag_unmeasured` for coordinates on the built-in model.

    The feet's ankle, MTP and toe-tip points (forward kinematics of ``q``) stand for the foot markers of
    :mod:`biodyn.dynamics.plate_contact`.
    """
    from biodyn.dynamics.plate_contact import detect_foot_contact

    Rb, pb = eng.body_placements_batch(q)
    names = list(eng.body_names)
    spec = {sg.name: sg for sg in eng.spec.segments}
    cols, labels, feet = [], [], {}
    for side in ("r", "l"):
        hf, ff = names.index(f"hindfoot_{side}"), names.index(f"forefoot_{side}")
        toe = pb[:, ff] + Rb[:, ff] @ np.asarray(spec[f"forefoot_{side}"].distal_point)
        cols += [pb[:, hf], pb[:, ff], toe]
        labels += [f"ankle_{side}", f"mtp_{side}", f"toe_{side}"]
        feet[side] = labels[-3:]
    pts = TimeSeries(np.asarray(t, float), np.stack(cols, axis=1), labels=tuple(labels))
    outlines = _plate_outlines(grf, R, len(wrenches))
    contact = detect_foot_contact(pts, feet, wrenches, up=(0.0, 1.0, 0.0), outlines=outlines)
    win = {"t0_s": None, "t1_s": None, "chosen": "the coordinates' span (--t0/--t1 when given); feet from the "
                                                 "model's ankle, MTP and toe-tip points"}
    return _flag_unmeasured({"window": win, "contact": contact}, t)


def _plate_outlines(grf, R, n):
    """The C3D plates' corners (4, 3) rotated into the model axes, one per wrench (None: not a C3D)."""
    if not str(grf).lower().endswith(".c3d"):
        return None
    Rm = np.eye(3) if R is None else np.asarray(R)
    outlines = [np.asarray(fp.corners) @ Rm.T if np.isfinite(fp.corners).all() else None
                for fp in _read_c3d(grf).force_plates]
    return outlines if len(outlines) == n else None


def _flag_unmeasured(window: dict, t) -> dict:
    """results.json entries for the analysed frames ``t``.

    The window, and frames with a foot on the ground on no plate (a :class:`~biodyn.errors.BiodynWarning` when there are
    any).
    """
    contact = window["contact"]
    if contact is None:
        return {"window": window["window"]}
    from biodyn.dynamics.plate_contact import frame_intervals

    k = np.clip(np.searchsorted(contact.time, t), 0, contact.time.size - 1)
    k0 = np.clip(k - 1, 0, contact.time.size - 1)
    k = np.where(np.abs(contact.time[k0] - t) < np.abs(contact.time[k] - t), k0, k)  # nearest marker frame
    bad = ~contact.measured[k]
    feet = {s: int(np.count_nonzero((contact.on_ground[s] & ~contact.on_plate[s])[k])) for s in contact.on_ground}
    unseen = {s: int(np.count_nonzero(u[k])) for s, u in contact.unseen.items()}
    if bad.any():
        import warnings

        what = [f"foot {s} on the ground on no live plate {c} frames" for s, c in feet.items() if c]
        what += [f"foot {s} not visible {c} frames" for s, c in unseen.items() if c]
        warnings.warn(f"{int(bad.sum())} of {t.size} frames have a foot on the ground on no loaded plate or out of "
                      f"sight ({'; '.join(what)}; times {frame_intervals(t, bad)[:5]} s): their reactions are not "
                      "measured and their residuals include that load", BiodynWarning, stacklevel=3)
    shared = contact.shared[k] if contact.shared is not None else np.zeros(t.size, bool)
    if shared.any():
        import warnings

        warnings.warn(f"{int(shared.sum())} of {t.size} frames have both feet on one plate (times "
                      f"{frame_intervals(t, shared)[:5]} s): the plate measures their sum, its split between the "
                      "feet (and the leg moments there) is assigned, not measured", BiodynWarning, stacklevel=3)
    return {"window": window["window"],
            "contact": {"thresholds": contact.thresholds,
                        "two_feet_on_one_plate_frames": {"count": int(shared.sum()),
                                                         "intervals_s": frame_intervals(t, shared)},
                        "unmeasured_frames": {"count": int(bad.sum()), "intervals_s": frame_intervals(t, bad),
                                              "per_foot": feet, "per_foot_not_visible": unseen},
                        "frames_on_plate": {s: int(np.count_nonzero(contact.on_plate[s][k])) for s in contact.on_plate},
                        "frames_on_ground": {s: int(np.count_nonzero(contact.on_ground[s][k]))
                                             for s in contact.on_ground}}}


@dataclass(frozen=True)
class IdInputs:
    """Stage 1 of the 3D pipeline: the model and the measured trial, in the model's axes.

    Attributes
    ----------
    model : LoadedModel
        The model (its ``info`` grows with the later stages' records).
    markers : TimeSeries or None
        ``(N, M, 3)`` [m], rotated into the model's axes (y up) for a built-in model; OpenSim data as in the file.
    coordinates : path or None
        A coordinates file (``--coordinates``) instead of markers.
    wrenches : tuple of biodyn.trial.Wrench
        The ground reactions at the force file's rate, labelled (``applied_to``, ``expressed_in``, ``point``), in
        the model's axes, oriented so that their summed vertical force pushes up.
    grf : path or None
        The force file (C3D plates' corners are read from it again for contact detection).
    rotation : (3, 3) ndarray or None
        Lab → model axes applied to markers and wrenches (None: none).
    negated : bool
        The file's reactions were negated to push up (:func:`orient_reactions_upward`).
    """

    model: LoadedModel
    markers: TimeSeries | None = None
    coordinates: Any = None
    wrenches: tuple = ()
    grf: Any = None
    rotation: np.ndarray | None = None
    negated: bool = False


def read_id_inputs(lm: LoadedModel, /, *, grf, markers=None, coordinates=None, external_loads=None,
                   lab_up="auto") -> IdInputs:
    """Read the ground reactions (and markers) of a trial and turn them into the model's axes.

    Parameters
    ----------
    lm : LoadedModel
        From :func:`load_model`.
    grf : path or None, keyword-only
        Ground reactions (:func:`read_ground_reactions`); None: no external loads (a
        :class:`~biodyn.errors.BiodynWarning` says so).
    markers : path or TimeSeries, keyword-only
        Marker trial (.trc/.c3d); exactly one of ``markers`` and ``coordinates``.
    coordinates : path, keyword-only
        Coordinates file (OpenSim .mot/.sto, or a built-in model's ``kinematics_q.sto``).
    external_loads : path, keyword-only
        OpenSim ExternalLoads XML naming the bodies the ``grf`` columns act on.
    lab_up : (3,) array_like, (3, 3) array_like or "auto", keyword-only
        The lab's vertical (``"auto"``: from the markers, else the ground reactions, :func:`detect_lab_up`); used
        for a built-in model only (OpenSim data are taken in the model's ground).

    Returns
    -------
    IdInputs
    """
    if (markers is None) == (coordinates is None):
        raise ConfigError("give exactly one of --markers FILE or --coordinates FILE")
    if grf is None:
        import warnings

        warnings.warn("no ground reactions (--grf not given): the ID has no external loads, so the pelvis residuals "
                      "carry the whole ground reaction; give --grf FORCES.mot|.c3d (with --external-loads LOADS.xml "
                      "when an OpenSim setup's external_loads_file is Unassigned)", BiodynWarning, stacklevel=3)
        raw: tuple[Wrench, ...] = ()
    else:
        raw = read_ground_reactions(grf, external_loads=external_loads)
    markers, raw, R, negated = lm.ops.to_model_axes(lm, markers, raw, lab_up=lab_up)
    return IdInputs(model=lm, markers=markers, coordinates=coordinates, wrenches=tuple(raw), grf=grf, rotation=R,
                    negated=negated)


def choose_id_window(inputs: IdInputs, /, *, time_range=None) -> tuple[IdInputs, dict, tuple[float, float] | None]:
    """The marker set and analysis window of markers on a built-in model (before any inverse kinematics).

    The marker set is chosen from the labels when the model has none (``markerset="auto"``); without
    ``time_range`` the window is the longest run of frames, within the C3D's events, where every foot is in swing
    or on a live plate (:mod:`biodyn.dynamics.plate_contact`).

    Parameters
    ----------
    inputs : IdInputs
        From :func:`read_id_inputs`, with markers, on a built-in model.
    time_range : (2,) sequence of float or None, keyword-only
        The requested window [s] (``--t0``, ``--t1``); None: chosen from the foot contact.

    Returns
    -------
    (IdInputs, dict, tuple or None)
        The inputs with the chosen marker set, the contact record (``{"window": {...}, "contact": FootContact}``)
        and the window to analyse ``(t0, t1)`` [s] (None: the whole trial).
    """
    lm = inputs.model
    if inputs.markers is None:
        raise ConfigError("the ID window is chosen from the foot markers: give the trial's markers (--markers)")
    if lm.markerset is None:  # markerset="auto" without markers at load time: choose it now
        ms, choice = _choose_markerset("auto", inputs.markers)
        lm = replace(lm, markerset=ms.for_height(lm.info["height_m"]),
                     info=dict(lm.info, markerset=ms.name, markerset_choice=choice))
    window = _contact_window(lm, inputs.markers, inputs.wrenches, grf=inputs.grf, R=inputs.rotation,
                             time_range=time_range)
    if time_range is None and window["window"].get("t0_s") is not None:
        time_range = (window["window"]["t0_s"], window["window"]["t1_s"])
    return replace(inputs, model=lm), window, time_range


#: Margin [s] the marker IK and the coordinate filter run beyond the analysis window (cut out after smoothing).
_IK_PAD_S = 0.25


def _ik_window(markers: TimeSeries, time_range, /, *, source="the markers") -> tuple[TimeSeries, tuple]:
    """The markers the IK solves (the window padded by :data:`_IK_PAD_S`) and the analysis window [s]."""
    window = analysis_window(markers.time, time_range, source=source)
    if time_range is not None:
        markers = markers.slice_time(window[0] - _IK_PAD_S, window[1] + _IK_PAD_S)
    return markers, window


def analysis_instants(markers: TimeSeries, time_range=None, /) -> np.ndarray:
    """The instants [s] at which :func:`compute_id_kinematics` returns the kinematics of markers (N,).

    The IK solves the markers of the window padded by 0.25 s; the smoothed coordinates are evaluated on the
    uniform grid of that span at the marker rate (:func:`biodyn.kinematics.ik.smooth_coordinates`,
    ``t_0 + k / f``, f = (n − 1) / (t_{n−1} − t_0)), and the grid points within half a sample of the window kept.

    Parameters
    ----------
    markers : TimeSeries
        The marker trial.
    time_range : (2,) sequence of float or None
        The window [s] (:func:`analysis_window`).

    Returns
    -------
    (N,) ndarray
    """
    from biodyn.kinematics.ik import _output_grid

    mk, window = _ik_window(markers, time_range)
    t = _output_grid(np.asarray(mk.time, dtype=float), None, 0)
    return t[_in_window(t, window)]


@dataclass(frozen=True)
class IdKinematics:
    """Stage 2 of the 3D pipeline: the model's kinematics at the analysed instants.

    Attributes
    ----------
    inputs : IdInputs
        The stage-1 inputs (model ``info`` completed by this stage; an ``.osim`` IK may have rotated the wrenches
        into OpenSim's ground).
    time : (N,) ndarray [s]
    q : (N, nq) ndarray
        Configurations (Pinocchio: free-flyer position + quaternion xyzw; OpenSim: coordinates [rad, m]).
    v, a : (N, nv) ndarray
        Generalized velocities and accelerations.
    sigma : tuple of three (N, nv) ndarray
        Standard uncertainties of q, v, a (ISO GUM), for the optimal method's weights.
    filters : dict
        How the coordinates were obtained (results.json ``filters``).
    ik : biodyn.kinematics.ik.IKResult or None
        The marker IK on a built-in model.
    q_labels : tuple of str
        Columns of ``q``.
    base : list of int or None
        Indices of the base coordinates of an ``.osim`` model (translations first); None for a free flyer.
    """

    inputs: IdInputs
    time: np.ndarray
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    sigma: tuple
    filters: dict
    ik: Any = None
    q_labels: tuple = ()
    base: list | None = None



class _ModelOps:
    """What the 3D ID stages do for one kind of :class:`LoadedModel` (:attr:`LoadedModel.ops`).

    The stage functions (:func:`read_id_inputs`, :func:`compute_id_kinematics`, :func:`compute_id_dynamics`,
    :func:`run_id_setup`, :func:`reload_model`) call these methods instead of asking which model they have:
    :class:`_BuiltinModelOps` for the built-in ``18seg`` (Pinocchio, markers through
    :func:`biodyn.kinematics.ik.solve_ik`), :class:`_OsimModelOps` for an ``.osim`` file (OpenSim engine, OpenSim's
    own IK and ID processing), :class:`_PlanarModelOps` for ``planar`` (:func:`run_planar_id`, no 3D stages).
    """

    #: ``engine`` of results.json and id_arrays.npz.
    engine_name = ""
    #: The :class:`IdSetup` fields this kind reads; :meth:`check_setup` refuses any other set away from its default.
    reads: frozenset = frozenset()
    #: Why this kind does not read a field (the message of :meth:`check_setup`).
    unread_because: dict = {}
    #: The optimal method may add the q, v uncertainty propagated through the dynamics to its weights.
    propagates_kinematic_uncertainty = False

    def to_model_axes(self, lm: LoadedModel, markers, wrenches, /, *, lab_up):
        """``(markers, wrenches, R, negated)`` of stage 1 in the model's axes (R: lab → model, None: none)."""
        raise NotImplementedError(f"{type(self).__name__} has no stage 1 (to_model_axes): a 3D model kind defines it")

    def kinematics(self, inputs: IdInputs, /, *, filter_method: str, cutoff_hz: float, rate_hz, time_range,
                   window, marker_weights, prior_weight: float, joint_prior, smoothing: float, ik_setup, ik_output,
                   quiet: bool, angle_unit, couplers: str, speeds: str) -> IdKinematics:
        """Stage 2 (:func:`compute_id_kinematics`, whose keywords these are) on this kind of model."""
        raise NotImplementedError(f"{type(self).__name__} has no stage 2 (kinematics): a 3D model kind defines it")

    def optimal_covariances(self, engine, q, t, wrenches, sF, sM, /, *, lab):
        """``(base_covariance, plate_covariances, plate_loaded)`` of the optimal method's plate weights.

        ``sF`` (3,) [N], ``sM`` (3,) [N·m]: the plates' standard uncertainties; ``lab``: the lab's correlated terms
        (:func:`~biodyn.estimation.lab_uncertainty.compute_lab_terms_3d`) or None.
        """
        raise NotImplementedError(f"{type(self).__name__} has no optimal-method plate weights (optimal_covariances): "
                                  "a 3D model kind defines them")

    def check_residual(self, lm: LoadedModel, idr, info: dict, /) -> None:
        """Grade the pelvis residual of ``idr`` (records in ``info``); default: nothing to grade."""

    def ik_output(self, out, markers, /):
        """Where :func:`run_id` keeps the IK result of ``markers`` in ``out`` (None: not written)."""
        return None

    def check_setup(self, setup: "IdSetup", /) -> None:
        """Refuse an option of ``setup`` this kind does not read (it would be silently ignored), naming the fix."""
        default = IdSetup(model=setup.model, grf=None, out=Path("."))
        for name in _ID_OPTIONS:
            value = getattr(setup, name)
            if name in self.reads or value == getattr(default, name):
                continue
            why = self.unread_because.get(name, "it does not use it")
            given = _ID_OPTIONS[name] + ("" if isinstance(value, dict) else f" {value}")
            raise ConfigError(f"{given} is not read by --model {setup.model} ({why}): drop {_ID_OPTIONS[name]}")

    def config(self, setup: "IdSetup", /) -> PipelineConfig:
        """The :class:`~biodyn.pipeline.PipelineConfig` of ``setup`` (:func:`id_config`) for this kind."""
        raise ConfigError(f"--model {setup.model}: no pipeline set-up for this model kind")

    def run_id(self, setup: "IdSetup", /, *, quiet: bool) -> dict:
        """:func:`run_id_setup` for this kind: :func:`~biodyn.pipeline.run_pipeline` of :meth:`config`; the results.

        The 3D stages and ``biodyn id``'s files (``output.layout = "id"``).
        """
        from biodyn.pipeline._stages import run_pipeline  # the stages, not loaded by `biodyn id --help` or refusals

        return run_pipeline(self.config(setup), out=setup.out, quiet=quiet).results

    def rebuild(self, model: str, info: dict, /, *, source) -> LoadedModel:
        """The model of a ``biodyn id`` run, from ``id_arrays.npz``'s ``model`` and ``results.json``'s ``info``."""
        raise InputFileError(source, f"cannot rebuild model {model!r}: expected the built-in '18seg' or info.file = "
                                     "an .osim path")


class _BuiltinModelOps(_ModelOps):
    """A built-in model (``18seg``) on Pinocchio: lab vertical detected, marker IK and smoothing by biodyn."""

    engine_name = "pinocchio"
    propagates_kinematic_uncertainty = True
    reads = frozenset({"markers", "coordinates", "external_loads", "engine", "height_m", "mass_kg", "static",
                       "markerset", "filter_method", "cutoff_hz", "rate_hz", "grf_cutoff_hz", "smoothing",
                       "angle_unit", "clinical"})
    unread_because = {
        "ik_setup": "OpenSim's IK tool runs for an .osim model only; the built-in model's IK weights every marker "
                    "of its marker set",
        "couplers": "the built-in model has no coupled coordinates",
        "speeds": "the built-in model's speeds are the derivatives of the smoothed coordinates",
    }

    def to_model_axes(self, lm, markers, raw, /, *, lab_up):
        if markers is not None and not isinstance(markers, TimeSeries):
            markers = _read_markers(markers)
        if isinstance(lab_up, str) and lab_up == "auto":
            up = detect_lab_up(markers=markers, wrenches=raw)
        else:
            up = lab_to_model_rotation(lab_up).T @ np.array([0.0, 1.0, 0.0])
        raw, negated = orient_reactions_upward(raw, up)
        R = lab_to_model_rotation(up, model_up=-np.asarray(lm.engine.gravity))  # the model's up: against gravity
        if np.allclose(R, np.eye(3)):
            R = None
        else:
            raw = rotate_wrenches(raw, R)
            markers = rotate_markers(markers, R) if markers is not None else None
        return markers, raw, R, negated

    def kinematics(self, inputs: IdInputs, /, *, filter_method: str, cutoff_hz: float, rate_hz, time_range,
                   window, marker_weights, prior_weight: float, joint_prior, smoothing: float, ik_setup, ik_output,
                   quiet: bool, angle_unit, couplers: str, speeds: str) -> IdKinematics:
        lm, markers, coordinates, raw = inputs.model, inputs.markers, inputs.coordinates, inputs.wrenches
        eng, grf, R = lm.engine, inputs.grf, inputs.rotation
        ik = None
        if angle_unit is not None:
            raise ConfigError("--angle-unit is for an .osim model's coordinates file; the built-in models' "
                              "configurations (kinematics_q.sto) hold positions [m] and unit quaternions, no angles")
        if markers is None:
            from biodyn.kinematics.ik import propagate_smoothing_uncertainty, smooth_coordinates

            cq = _io.read_sto(coordinates, rotational=()).select(eng.configuration_labels)
            kin = smooth_coordinates(eng, cq, method=filter_method, cutoff_hz=cutoff_hz, rate_hz=rate_hz,
                                     smoothing=smoothing)
            t, q, v, a = kin.time, kin.q, kin.v, kin.a
            sig0 = np.full((cq.n_samples, eng.nv), np.deg2rad(1.0) / (2 * np.sqrt(3)))
            sig = propagate_smoothing_uncertainty(cq.time, sig0, method=filter_method, cutoff_hz=cutoff_hz,
                                                  rate_hz=rate_hz)
            win = analysis_window(cq.time, time_range, source=coordinates)
            filt = {"coordinates": kin.settings, "window_s": [float(win[0]), float(win[1])]}
            sel = _in_window(t, win)
            t, q, v, a, sig = t[sel], q[sel], v[sel], a[sel], tuple(s[sel] for s in sig)
            lm = replace(lm, info=dict(lm.info, **_model_foot_contact(eng, t, q, raw, grf=grf, R=R)))
        else:
            if window is None:
                inputs, window, time_range = choose_id_window(inputs, time_range=time_range)
                lm = inputs.model
            ms_report: dict = {}
            t, q, v, a, sig, filt, ik = _marker_kinematics(
                lm, markers, filter_method=filter_method, cutoff_hz=cutoff_hz, rate_hz=rate_hz,
                time_range=time_range, weights=marker_weights, prior_weight=prior_weight, joint_prior=joint_prior,
                smoothing=smoothing, quiet=quiet, report=ms_report)
            lm = replace(lm, info=dict(lm.info, markerset_fit=ms_report, **_flag_unmeasured(window, t)))
            if not (ik.rms_m <= IK_RMS_WARN_M):
                import warnings

                warnings.warn(f"inverse kinematics: marker RMS error {ik.rms_m * 1000:.1f} mm (above "
                              f"{IK_RMS_WARN_M * 1000:.0f} mm): the marker set's positions do not fit this subject"
                              f"{'; give --static to calibrate them' if 'static' not in lm.info else ''}",
                              BiodynWarning, stacklevel=4)  # the caller of compute_id_kinematics
        base = None
        q_labels = eng.configuration_labels
        return IdKinematics(inputs=replace(inputs, model=lm, wrenches=tuple(raw)), time=t, q=q, v=v, a=a, sigma=sig,
                            filters=filt, ik=ik, q_labels=q_labels, base=base)

    def optimal_covariances(self, engine, q, t, wr, sF, sM, /, *, lab):
        from biodyn.estimation.optimal3d import plate_wrench_covariance

        covs = tuple(plate_wrench_covariance(force_sigma_N=sF, moment_sigma_Nm=sM, origin=w.point)
                     + (0.0 if lab is None else lab.plate_covariances[i]) for i, w in enumerate(wr))
        loaded = np.array([np.any(w.force != 0, axis=1) for w in wr]) if wr else None
        if lab is not None:  # the segment-mass term applies in every frame
            covs = covs + (lab.segment_covariance,)
            loaded = np.ones((1, t.size), bool) if loaded is None else np.vstack([loaded, np.ones(t.size, bool)])
        return None, covs, loaded

    def check_residual(self, lm, idr, info, /):
        if idr.residual_force_ground is not None:
            _residual_against_weight(idr, lm.info["mass_kg"] * float(np.linalg.norm(lm.engine.gravity)), info)

    def config(self, setup, /):
        s = setup
        if s.angle_unit is not None:
            raise ConfigError("--angle-unit is for an .osim model's coordinates file; the built-in models' "
                              "configurations (kinematics_q.sto) hold positions [m] and unit quaternions, no angles")
        _check_builtin_engine(s.engine)
        height_m, mass_kg = subject_from_trial(s.markers, s.grf, static=s.static, height_m=s.height_m,
                                               mass_kg=s.mass_kg)
        height_m, mass_kg = _check_subject(height_m, mass_kg)
        cl = s.clinical or {}
        flat = cl.get("flat_foot")
        return _common_config(
            s, kind="gait18", subject=SubjectConfig(height_m=float(height_m), mass_kg=float(mass_kg)),
            model={"static": _str(s.static), "markerset": s.markerset, "segment_lengths": "trial"},
            filters={"smoothing": float(s.smoothing), "rate_hz": 0.0 if s.rate_hz is None else float(s.rate_hz)},
            clinical=ClinicalConfig(conventions=cl.get("conventions", ""), moment_frame=cl.get("moment_frame", ""),
                                    inertia=cl.get("inertia", ""),
                                    flat_foot="auto" if flat is None else ("on" if flat else "off")))

    def rebuild(self, model, info, /, *, source):
        if "height_m" not in info or "mass_kg" not in info:
            raise InputFileError(source, "info lacks height_m/mass_kg needed to rebuild the 18-segment model")
        from biodyn.engines import build_18seg

        eng = build_18seg(height_m=float(info["height_m"]), mass_kg=float(info["mass_kg"]),
                          **lengths_from_info(info.get("segment_lengths")))  # the run's thighs/shanks
        return LoadedModel(eng, "18seg", "18seg", info=dict(info))


class _OsimModelOps(_ModelOps):
    """An ``.osim`` model on the OpenSim engine: data in OpenSim's ground, OpenSim's IK tool and ID processing."""

    engine_name = "opensim"
    reads = frozenset({"markers", "coordinates", "external_loads", "engine", "filter_method", "cutoff_hz",
                       "grf_cutoff_hz", "ik_setup", "angle_unit", "couplers", "speeds"})
    unread_because = {
        "height_m": "an .osim model is used as scaled (scale it in OpenSim first)",
        "mass_kg": "an .osim model is used as scaled (scale it in OpenSim first)",
        "static": "an .osim model's markers are its own (place them with OpenSim's Scale tool)",
        "markerset": "an .osim model's markers are its own MarkerSet",
        "rate_hz": "OpenSim's ID processing keeps the coordinates' own instants",
        "smoothing": "it is the bspline filter's, and an .osim model is filtered by OpenSim's ID processing",
        "clinical": "the Plug-in Gait outputs are the built-in 18seg model's",
    }

    def to_model_axes(self, lm, markers, raw, /, *, lab_up):
        return markers, raw, None, False  # OpenSim data are taken in the model's ground

    def kinematics(self, inputs: IdInputs, /, *, filter_method: str, cutoff_hz: float, rate_hz, time_range,
                   window, marker_weights, prior_weight: float, joint_prior, smoothing: float, ik_setup, ik_output,
                   quiet: bool, angle_unit, couplers: str, speeds: str) -> IdKinematics:
        lm, markers, coordinates, raw = inputs.model, inputs.markers, inputs.coordinates, inputs.wrenches
        eng = lm.engine
        ik = None
        osim_ik = None
        if markers is not None:
            osim_ik = _opensim_marker_ik(lm, markers, ik_output=ik_output, ik_setup=ik_setup, wrenches=raw)
            coordinates = osim_ik.motion_file
            if not np.allclose(osim_ik.lab_to_ground, np.eye(3)):  # the plates of the same lab, same rotation
                raw = rotate_wrenches(raw, osim_ik.lab_to_ground)
        if filter_method not in _OSIM_FILTERS:
            raise ConfigError(f"--filter {filter_method} is not available for an .osim model: use "
                              f"{' or '.join(_OSIM_FILTERS)} (OpenSim's ID processing: its 3rd-order IIR low-pass at "
                              "--cutoff, or no filter)")
        t, q, v, a, sig, filt = _opensim_kinematics(eng, coordinates, time_range=time_range, angle_unit=angle_unit,
                                                    cutoff_hz=cutoff_hz if filter_method == "butterworth" else None,
                                                    couplers=couplers, speeds=speeds)
        if osim_ik is not None:
            filt["ik"] = dict(osim_ik.settings, markers=list(osim_ik.markers), missing=list(osim_ik.missing),
                              output=str(osim_ik.motion_file))
        base = _opensim_base(eng)
        q_labels = tuple(eng.coordinate_names)
        return IdKinematics(inputs=replace(inputs, model=lm, wrenches=tuple(raw)), time=t, q=q, v=v, a=a, sigma=sig,
                            filters=filt, ik=ik, q_labels=q_labels, base=base)

    def optimal_covariances(self, engine, q, t, wr, sF, sM, /, *, lab):
        return _engine_plate_covariance(engine, q, wr, sF, sM, lab=lab), (), None

    def config(self, setup, /):
        s = setup
        return _common_config(
            s, kind="osim", subject=SubjectConfig(),
            model={"file": str(s.model), "ik_setup": _str(s.ik_setup)},
            trial={"angle_unit": "auto" if s.angle_unit is None else s.angle_unit, "couplers": s.couplers,
                   "speeds": s.speeds}, filters={}, clinical=ClinicalConfig())

    def check_residual(self, lm, idr, info, /):
        # the residual is the base coordinates' generalized force (OpenSim's pelvis_tx/ty/tz forces in ground)
        if idr.residual_generalized.shape[1:] == (6,) and idr.residual_generalized.shape[0]:
            _residual_against_weight(idr, lm.engine.total_mass * float(np.linalg.norm(lm.engine.gravity)), info)

    def ik_output(self, out, markers, /):
        return Path(out) / "ik.mot" if markers is not None else None

    def rebuild(self, model, info, /, *, source):
        if not str(info.get("file", "")).endswith(".osim"):
            return super().rebuild(model, info, source=source)
        return load_model(str(info["file"]), engine="opensim")


class _PlanarModelOps(_ModelOps):
    """``--model planar``: the sagittal chain of the planar back end (:func:`run_planar_id`), no 3D stages."""

    engine_name = "planar"
    reads = frozenset({"markers", "height_m", "mass_kg"})
    unread_because = {
        "coordinates": "the planar chain's angles come from its ankle, hip, shoulder and wrist markers (--markers)",
        "filter_method": "the planar back end low-passes markers at 6 Hz and forces at 9 Hz (Cahouët et al.)",
        "cutoff_hz": "the planar back end low-passes markers at 6 Hz and forces at 9 Hz (Cahouët et al.)",
        "grf_cutoff_hz": "the planar back end low-passes the forces at 9 Hz (Cahouët et al.)",
        "rate_hz": "the planar chain is analysed at the markers' rate",
        "smoothing": "the planar back end low-passes markers at 6 Hz (Cahouët et al.)",
        "external_loads": "the planar chain stands with its feet on the plate, whose wrench the --grf file gives",
        "engine": "the planar chain is built in",
        "static": "the planar chain is scaled from --height and --mass",
        "markerset": "the planar chain reads the ankle, hip, shoulder and wrist markers",
        "ik_setup": "OpenSim's IK tool runs for an .osim model only",
        "angle_unit": "it is the unit of an .osim model's coordinates file",
        "couplers": "the planar chain has no coupled coordinates",
        "speeds": "the planar chain's speeds are centred differences of its angles",
        "clinical": "the Plug-in Gait outputs are the built-in 18seg model's",
    }

    def config(self, setup, /):
        s = setup
        return planar_id_config(grf=s.grf, method=s.method, markers=s.markers, height_m=s.height_m,
                                mass_kg=s.mass_kg, time_range=s.time_range, uncertainty=s.uncertainty)


#: :attr:`LoadedModel.kind` -> what the stages do for it.
_MODEL_OPS: dict[str, _ModelOps] = {"18seg": _BuiltinModelOps(), "osim": _OsimModelOps()}
#: ``--model planar`` (:func:`run_id` only: no :class:`LoadedModel` of this kind).
_PLANAR_OPS = _PlanarModelOps()


def _model_ops_for(model: str, /) -> _ModelOps:
    """What the stages do for the model a ``--model`` value names: an ``.osim`` file, ``18seg`` or ``planar``."""
    ops = _MODEL_OPS["osim"] if str(model).endswith(".osim") else (
        _PLANAR_OPS if str(model) == "planar" else _MODEL_OPS.get(str(model)))
    if ops is None:
        raise ConfigError(f"unknown model {model!r}: give an .osim file or a built-in name ('18seg', 'planar')")
    return ops


#: :class:`IdSetup` field -> the ``biodyn id`` option that sets it (the ones a model kind may not read).
_ID_OPTIONS = {"markers": "--markers", "coordinates": "--coordinates", "external_loads": "--external-loads",
               "engine": "--engine", "height_m": "--height", "mass_kg": "--mass", "static": "--static",
               "markerset": "--markerset", "filter_method": "--filter", "cutoff_hz": "--cutoff", "rate_hz": "--rate",
               "grf_cutoff_hz": "--grf-cutoff", "smoothing": "--smoothing", "ik_setup": "--ik-setup",
               "angle_unit": "--angle-unit", "couplers": "--couplers", "speeds": "--speeds",
               "clinical": "the Plug-in Gait options (--conventions, --moment-frame, --inertia, --flat-foot)"}


def reload_model(model: str, info: dict, /, *, source="results.json") -> LoadedModel:
    """The model of a ``biodyn id`` run, rebuilt as the run built it.

    Parameters
    ----------
    model : str
        ``id_arrays.npz``'s ``model``: ``18seg``, or the ``.osim`` file's stem.
    info : dict
        ``results.json``'s ``info``: the built-in model's ``height_m`` [m], ``mass_kg`` [kg] and
        ``segment_lengths``; an ``.osim`` model's ``file``.
    source : path or str, keyword-only
        The file ``info`` comes from, for the messages.

    Returns
    -------
    LoadedModel
        Without a marker set (tracking and contact fits need the engine only).

    Raises
    ------
    InputFileError
        ``info`` lacks what the model needs (naming it), or the run's model cannot be rebuilt (``planar``).
    """
    kind = "osim" if str(info.get("file", "")).endswith(".osim") else model
    ops = _MODEL_OPS.get(kind, _ModelOps())
    return ops.rebuild(model, info, source=source)


def compute_id_kinematics(inputs: IdInputs, /, *, filter_method: str = "butterworth", cutoff_hz: float = 6.0,
                          rate_hz: float | None = None, time_range=None, window: dict | None = None,
                          marker_weights=None, prior_weight: float = 1e-4, joint_prior=None, smoothing: float = 0.0,
                          ik_setup=None, ik_output=None, quiet: bool = True, angle_unit: str | None = None,
                          couplers: str = "model", speeds: str = "spline") -> IdKinematics:
    """Stage 2: inverse kinematics (markers) or the coordinates file's processing, at the analysed instants.

    Parameters
    ----------
    inputs : IdInputs
        From :func:`read_id_inputs` (or :func:`choose_id_window`).
    filter_method : str, keyword-only
        ``butterworth`` (``cutoff_hz``), ``bspline`` (smoothing spline, ``smoothing``), ``ssa`` or ``none``; an
        ``.osim`` model takes ``butterworth`` (OpenSim's ID processing at ``cutoff_hz``) or ``none``.
    cutoff_hz : float, keyword-only
        Low-pass cut-off of the coordinates [Hz].
    rate_hz : float or None, keyword-only
        Resampling rate of the smoothed coordinates [Hz] (None: the marker rate).
    time_range : (2,) sequence of float or None, keyword-only
        Analysis window [s]; markers on a built-in model without it: chosen by :func:`choose_id_window`.
    window : dict or None, keyword-only
        The contact record of :func:`choose_id_window` when it already ran (then ``time_range`` is its window).
    marker_weights, prior_weight, joint_prior : keyword-only
        Marker IK weights (:func:`biodyn.kinematics.ik.solve_ik`).
    smoothing : float, keyword-only
        Noise standard deviation of the ``bspline`` smoothing [rad or m].
    ik_setup, ik_output : path, keyword-only
        An ``.osim`` model with markers: OpenSim's IK set-up (task weights) and where its ``.mot`` goes.
    quiet : bool, keyword-only
        No progress output.
    angle_unit, couplers, speeds : keyword-only
        An ``.osim`` model's coordinates file (:func:`biodyn.dynamics.opensim_coordinates.read_model_coordinates`).

    Returns
    -------
    IdKinematics
    """
    return inputs.model.ops.kinematics(
        inputs, filter_method=filter_method, cutoff_hz=cutoff_hz, rate_hz=rate_hz, time_range=time_range,
        window=window, marker_weights=marker_weights, prior_weight=prior_weight, joint_prior=joint_prior,
        smoothing=smoothing, ik_setup=ik_setup, ik_output=ik_output, quiet=quiet, angle_unit=angle_unit,
        couplers=couplers, speeds=speeds)


def grf_filter_record(cutoff_hz, /) -> dict:
    """How the ground reactions were brought onto the kinematic instants (results.json ``filters.grf``).

    Parameters
    ----------
    cutoff_hz : float or None
        Low-pass cut-off of the plates [Hz] (None: none).

    Returns
    -------
    dict
    """
    return {"resampling": "natural cubic spline at the kinematic times", "cutoff_hz": cutoff_hz}


def compute_id_dynamics(kin: IdKinematics, /, *, method: str, wrenches=None, grf_cutoff_hz: float | None = None,
                        force_resolution_N=DEFAULT_FORCE_RESOLUTION_N,
                        moment_resolution_Nm=DEFAULT_MOMENT_RESOLUTION_NM, plate_override=None,
                        propagate_kinematic_uncertainty: bool = True, uncertainty: str = "lab") -> IdRun:
    """Stage 3: joint moments and pelvis residuals by one method on the kinematics of stage 2.

    Parameters
    ----------
    kin : IdKinematics
        From :func:`compute_id_kinematics`.
    method : {"top-down", "bottom-up", "optimal", "corrected"}, keyword-only
        :func:`~biodyn.dynamics.inverse3d.compute_inverse_dynamics_3d` (top-down: no plate applied) or
        :func:`~biodyn.estimation.optimal3d.estimate_optimal_accelerations_3d` (optimal, ISO-GUM weights).
    wrenches : sequence of biodyn.trial.Wrench or None, keyword-only
        The ground reactions at ``kin.time`` (model axes); None: ``kin.inputs.wrenches`` resampled there
        (:func:`resample_wrenches`, natural cubic spline after a ``grf_cutoff_hz`` low-pass).
    grf_cutoff_hz : float or None, keyword-only
        Low-pass cut-off of the ground reactions [Hz] (None: none).
    force_resolution_N : (3,) sequence of float, keyword-only
        Plate force resolution E [N] (σ = E/(2√3)), for the optimal method's weights.
    moment_resolution_Nm : float, keyword-only
        Plate moment resolution E [N·m].
    plate_override : dict or None, keyword-only
        Plate → foot assignment replacing the automatic one (:func:`~biodyn.dynamics.inverse3d.assign_plates_to_feet`).
    propagate_kinematic_uncertainty : bool, keyword-only
        Optimal method on a built-in model: weights include the q, v uncertainty propagated through the dynamics.
    uncertainty : {"lab", "sensor"}, keyword-only
        Optimal method's weights: ISO-GUM sensor resolution only (``sensor``), or with the lab's correlated errors
        added (``lab``, default: soft-tissue artefact, joint-centre, segment-mass and plate-calibration errors,
        :mod:`biodyn.estimation.lab_uncertainty`).

    Returns
    -------
    IdRun
    """
    from biodyn.dynamics.inverse3d import assign_plates_to_feet, compute_inverse_dynamics_3d
    from biodyn.estimation.optimal3d import estimate_optimal_accelerations_3d, standard_uncertainty_from_resolution

    if method not in _METHODS:
        raise ConfigError(f"--method must be one of {', '.join(_METHODS)}, found {method!r}")
    check_uncertainty(uncertainty)
    inputs = kin.inputs
    lm, grf, R = inputs.model, inputs.grf, inputs.rotation
    eng = lm.engine
    t, q, v, a, sig, ik = kin.time, kin.q, kin.v, kin.a, kin.sigma, kin.ik
    filt = dict(kin.filters)
    wr = (resample_wrenches(inputs.wrenches, t, cutoff_hz=grf_cutoff_hz, source=grf) if wrenches is None
          else tuple(wrenches))
    if any(np.shape(w.force)[0] != t.size for w in wr):
        raise ConfigError(f"the ground reactions have {[np.shape(w.force)[0] for w in wr]} samples; the kinematics "
                          f"{t.size}: resample them at the kinematic instants (resample_wrenches)")
    filt["grf"] = grf_filter_record(grf_cutoff_hz)
    body_names = set(eng.body_names)
    if not all(w.applied_to in body_names for w in wr) or plate_override:
        plates = wrenches_to_plates(wr)
        wr = assign_plates_to_feet(eng, q, plates, override=plate_override)
        assignment = ("automatic from COP and foot positions"
                      + (f", override {plate_override}" if plate_override else ""))
    else:
        assignment = "ExternalLoads applied_to"
    info = dict(lm.info, plate_assignment=assignment, wrenches=[w.name for w in wr],
                lab_to_model_rotation=None if R is None else np.round(R, 12).tolist(), grf_negated=inputs.negated)
    a_meas = a
    opt = None
    if method == "optimal":
        sig_q, sig_v, sig_a = sig
        sF = standard_uncertainty_from_resolution(np.asarray(force_resolution_N, float))
        sM = standard_uncertainty_from_resolution(np.broadcast_to(moment_resolution_Nm, 3).astype(float))
        kinematic = propagate_kinematic_uncertainty and lm.ops.propagates_kinematic_uncertainty
        lab = compute_lab_terms_3d(eng, t, q, v, a, wr) if uncertainty == "lab" else None
        if lab is not None:  # correlated lab errors beside the sensor resolution (independent: variances add)
            sig_q, sig_v, sig_a = (np.sqrt(s**2 + x**2) for s, x in zip(sig, (lab.sigma_q, lab.sigma_v, lab.sigma_a)))
        cov, covs, loaded = lm.ops.optimal_covariances(eng, q, t, wr, sF, sM, lab=lab)
        opt = estimate_optimal_accelerations_3d(
            eng, q, v, a, wrenches=wr, sigma_a=sig_a, base_covariance=cov, plate_covariances=covs,
            plate_loaded=loaded, sigma_q=sig_q if kinematic else None, sigma_v=sig_v if kinematic else None,
            time=t, base=kin.base)
        idr = opt.inverse_dynamics
        assert idr is not None  # estimate_optimal_accelerations_3d always runs the inverse dynamics
        a = opt.a_optimal
        filt["weights"] = {"plates": f"ISO-GUM E/(2√3), force {list(force_resolution_N)} N, moment "
                                     f"{moment_resolution_Nm} N·m", "coordinates": "IK residual covariance"
                           if ik is not None else "1° resolution", "kinematic_propagation": kinematic,
                           "uncertainty": uncertainty}
        if lab is not None:
            filt["weights"]["lab"] = {"model": asdict(LabUncertainty()), "sigma_a_lab_median": float(
                median(lab.sigma_a)), "sigma_a_sensor_median": float(median(sig[2]))}
    else:
        idr = compute_inverse_dynamics_3d(eng, q, v, a, wrenches=wr if method != "top-down" else (),
                                          method=method, time=t, base=kin.base)
    lm.ops.check_residual(lm, idr, info)
    names = tuple(eng.coordinate_names)
    return IdRun(success=True, message=f"{method} ID over {t.size} frames", method=method,
                 engine=lm.ops.engine_name, model=lm.name, time=t, q=q, v=v, a=a,
                 a_measured=a_meas, q_labels=kin.q_labels, coordinate_names=names,
                 force_labels=_force_labels(eng, names), inverse_dynamics=idr, optimal=opt, ik=ik, wrenches=tuple(wr),
                 filters=filt, info=info)


def run_inverse_dynamics(lm: LoadedModel, /, *, grf, method: str, markers=None, coordinates=None,
                         external_loads=None, filter_method: str = "butterworth", cutoff_hz: float = 6.0,
                         rate_hz: float | None = None, time_range=None, grf_cutoff_hz: float | None = None,
                         force_resolution_N=DEFAULT_FORCE_RESOLUTION_N,
                         moment_resolution_Nm=DEFAULT_MOMENT_RESOLUTION_NM, marker_weights=None,
                         prior_weight: float = 1e-4, joint_prior=None, plate_override=None,
                         propagate_kinematic_uncertainty: bool = True, lab_up="auto", uncertainty: str = "lab",
                         smoothing: float = 0.0, ik_setup=None, ik_output=None, quiet: bool = True,
                         angle_unit: str | None = None, couplers: str = "model", speeds: str = "spline") -> IdRun:
    """The three 3D stages in a row.

    :func:`read_id_inputs` → :func:`compute_id_kinematics` → :func:`compute_id_dynamics` — on a loaded model; returns an
    :class:`IdRun` (nothing written but, for an ``.osim`` model with ``markers``, OpenSim's IK result ``ik_output``).

    The keywords are those of the three stages. An ``.osim`` model with ``markers``: OpenSim's own
    InverseKinematicsTool (:mod:`biodyn.kinematics.opensim_ik`; task weights from ``ik_setup`` when given) writes
    ``ik_output`` (``.mot``, degrees; default a temporary file), which then goes through OpenSim's ID processing like
    a ``--coordinates`` file; markers and plates of a lab whose vertical is not y are turned into OpenSim's ground by
    the same rotation. Markers on the built-in model: the marker set is chosen from the labels when ``lm`` has none
    (``markerset="auto"``), and markers that do not fix every segment the set tracks are refused
    (:class:`~biodyn.errors.UnknownMarkerError`). Without ``time_range`` the window is the longest run of frames,
    within the C3D's events, where every foot is in swing or on a live plate (:mod:`biodyn.dynamics.plate_contact`);
    with it, frames with a foot on the ground on no plate are flagged (warning, ``info["contact"]``).

    Parameters
    ----------
    lm : LoadedModel
        From :func:`load_model`.
    grf, markers, coordinates, external_loads, lab_up : keyword-only
        Stage 1, :func:`read_id_inputs`.
    method : {"top-down", "bottom-up", "optimal", "corrected"}, keyword-only
        Stage 3, :func:`compute_id_dynamics`.
    filter_method, cutoff_hz, rate_hz, time_range, smoothing : keyword-only
        Stage 2, :func:`compute_id_kinematics`.
    marker_weights, prior_weight, joint_prior, ik_setup, ik_output, quiet : keyword-only
        Stage 2, :func:`compute_id_kinematics`.
    angle_unit, couplers, speeds : keyword-only
        Stage 2, :func:`compute_id_kinematics`.
    grf_cutoff_hz, force_resolution_N, moment_resolution_Nm, plate_override : keyword-only
        Stage 3, :func:`compute_id_dynamics`.
    propagate_kinematic_uncertainty, uncertainty : keyword-only
        Stage 3, :func:`compute_id_dynamics`.

    Returns
    -------
    IdRun
    """
    if method not in _METHODS:
        raise ConfigError(f"--method must be one of {', '.join(_METHODS)}, found {method!r}")
    inputs = read_id_inputs(lm, grf=grf, markers=markers, coordinates=coordinates, external_loads=external_loads,
                            lab_up=lab_up)
    kin = compute_id_kinematics(inputs, filter_method=filter_method, cutoff_hz=cutoff_hz, rate_hz=rate_hz,
                                time_range=time_range, marker_weights=marker_weights, prior_weight=prior_weight,
                                joint_prior=joint_prior, smoothing=smoothing, ik_setup=ik_setup, ik_output=ik_output,
                                quiet=quiet, angle_unit=angle_unit, couplers=couplers, speeds=speeds)
    return compute_id_dynamics(kin, method=method, grf_cutoff_hz=grf_cutoff_hz, force_resolution_N=force_resolution_N,
                               moment_resolution_Nm=moment_resolution_Nm, plate_override=plate_override,
                               propagate_kinematic_uncertainty=propagate_kinematic_uncertainty,
                               uncertainty=uncertainty)


def _engine_plate_covariance(engine, q, wrenches, sF, sM, *, lab=None):
    """Σ_b through an engine's base rows: G (6×6 per frame) from unit wrenches on the base body.

    ``lab`` (:class:`~biodyn.estimation.lab_uncertainty.LabTerms3D`): its plate-calibration and segment-mass
    covariances at the ground origin are added through the same G.
    """
    from biodyn.estimation.optimal3d import plate_wrench_covariance

    n = q.shape[0]
    base_body = next((b for b in ("pelvis",) if b in engine.body_names), engine.body_names[0])
    G = np.zeros((n, 6, 6))
    for i in range(6):
        e = np.zeros((n, 6))
        e[:, i] = 1.0
        G[:, :, i] = engine.generalized_loads_batch(q, [(base_body, e)])[:, engine.base_indices]
    cov = np.zeros((n, 6, 6))
    extra: list = []
    for w in wrenches:
        loaded = np.any(w.force != 0, axis=1)[:, None, None]
        S = plate_wrench_covariance(force_sigma_N=sF, moment_sigma_Nm=sM, origin=w.point)
        if lab is not None:
            S = S + lab.plate_covariances[len(extra)]
        extra.append(S)
        cov += loaded * np.einsum("nij,njk,nlk->nil", G, S, G)
    if lab is not None:
        cov += np.einsum("nij,njk,nlk->nil", G, lab.segment_covariance, G)
    return cov


def _or_nan(x, n):
    return np.full((n, 3), np.nan) if x is None else x


def write_id_outputs(run: IdRun, out, /, *, gen_force_file: str = "inverse_dynamics.sto") -> dict:
    """Write the files of the module docstring into ``out``.

    Parameters
    ----------
    run : IdRun
        From :func:`run_inverse_dynamics` or :func:`compute_id_dynamics`.
    out : path
        Output directory (created).
    gen_force_file : str, keyword-only
        Name of the generalized-force file (an OpenSim setup's ``output_gen_force_file``).

    Returns
    -------
    dict
        The results, as written to ``OUT/results.json``.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tau = run.inverse_dynamics.tau
    _io.write_sto(out / gen_force_file, TimeSeries(run.time, tau, labels=run.force_labels), in_degrees=False,
              rotational=(), name="Inverse Dynamics Generalized Forces")
    _io.write_sto(out / "kinematics_q.sto", TimeSeries(run.time, run.q, labels=run.q_labels), in_degrees=False,
              rotational=(), name="biodyn id: configurations q")
    for nm, x in (("v", run.v), ("a", run.a)) + ((("a_measured", run.a_measured),) if run.method == "optimal" else ()):
        _io.write_sto(out / f"kinematics_{nm}.sto", TimeSeries(run.time, x, labels=run.coordinate_names),
                  in_degrees=False, rotational=(), name=f"biodyn id: {nm}")
    W = run.inverse_dynamics.wrenches
    n = run.time.size

    def stack(attr):
        return np.array([getattr(w, attr) for w in W]).reshape(len(W), n, 3)

    np.savez(out / "id_arrays.npz", time=run.time, q=run.q, v=run.v, a=run.a, a_measured=run.a_measured, tau=tau,
             coordinate_names=np.array(run.coordinate_names), q_labels=np.array(run.q_labels),
             residual=run.inverse_dynamics.residual_generalized,
             residual_force_ground=_or_nan(run.inverse_dynamics.residual_force_ground, n),
             residual_moment_ground=_or_nan(run.inverse_dynamics.residual_moment_ground, n),
             wrench_applied_to=np.array([w.applied_to for w in W]),
             wrench_force=stack("force"), wrench_moment=stack("moment"), wrench_point=stack("point"),
             engine=np.array(run.engine), model=np.array(run.model), method=np.array(run.method))
    res = run.summary()
    if run.optimal is not None:
        rb = run.optimal.residual_before
        res["residual_before_optimal_rms_generalized"] = {
            "force": float(np.sqrt(np.mean(np.sum(rb[:, :3] ** 2, axis=1)))),
            "moment": float(np.sqrt(np.mean(np.sum(rb[:, 3:] ** 2, axis=1))))}
    if run.ik is not None:
        res["ik"] = {"marker_rms_m": run.ik.rms_m, "marker_max_m": run.ik.max_m,
                     "markers": list(run.ik.marker_names)}
    res["files"] = sorted(p.name for p in out.iterdir() if p.name != "results.json") + ["results.json"]
    write_json(out / "results.json", res)
    return json.loads((out / "results.json").read_text())


def run_id(*, model: str | None = None, grf=None, method: str = "bottom-up", out=None, markers=None,
           coordinates=None, external_loads=None, engine: str | None = None, height_m: float | None = None,
           mass_kg: float | None = None, static=None, markerset: str = "auto",
           filter_method: str | None = "butterworth", cutoff_hz: float | None = 6.0, rate_hz: float | None = None,
           time_range=None, grf_cutoff_hz: float | None = None, smoothing: float = 0.0, quiet: bool = False,
           setup=None, angle_unit: str | None = None, couplers: str = "model", speeds: str = "spline",
           ik_setup=None, uncertainty: str = "lab", clinical: dict | None = None) -> dict:
    """The ``biodyn id`` command: load, compute, write; returns the results dict.

    A built-in model without ``height_m``/``mass_kg`` takes them from the C3D's subject parameters (the markers',
    else the GRF's); without ``height_m`` but with a static trial, the stature is estimated from it
    (:func:`estimate_height_from_static`). Without ``grf`` (and no ``setup``), a ``.c3d`` ``markers`` file supplies
    the ground reactions (its force plates). ``engine`` None: inferred from the model (:func:`load_model`).
    ``filter_method`` / ``cutoff_hz`` None: ``butterworth`` at 6 Hz, or what ``setup`` says. ``ik_setup``: an
    OpenSim IK set-up for an ``.osim`` model with ``markers`` (OpenSim's IK result is written as ``out/ik.mot``).

    ``setup``: an OpenSim InverseDynamicsTool setup (:func:`biodyn.io.opensim_setup.read_id_setup`) run as
    written — ``model_file``, ``coordinates_file``, ``external_loads_file`` (its ``datafile`` is the GRF),
    ``lowpass_cutoff_frequency_for_coordinates`` (−1: ``--filter none``), ``time_range``, ``results_directory``
    and ``output_gen_force_file``; every argument given here overrides the setup's value.

    Parameters
    ----------
    model : str, keyword-only
        An ``.osim`` file, ``18seg`` or ``planar`` (``--model``).
    grf : path, keyword-only
        Ground reactions (``--grf``; default: the plates of a ``.c3d`` ``markers``).
    method : {"top-down", "bottom-up", "optimal", "corrected"}, keyword-only
        Inverse-dynamics method (:func:`compute_id_dynamics`).
    out : path, keyword-only
        Output directory (created).
    markers, coordinates : path, keyword-only
        The kinematics: a marker trial or a coordinates file (exactly one).
    external_loads : path, keyword-only
        OpenSim ExternalLoads XML (the bodies the ``grf`` columns act on).
    engine : {"pinocchio", "opensim"} or None, keyword-only
        Default: inferred from the model.
    height_m, mass_kg : float, keyword-only
        Subject stature [m] and mass [kg] for a built-in model.
    static : path, keyword-only
        Static trial calibrating the marker set of the built-in model.
    markerset : str, keyword-only
        Built-in marker set, TOML file or ``"auto"``.
    filter_method, cutoff_hz, rate_hz, smoothing : keyword-only
        Coordinate processing (:func:`compute_id_kinematics`).
    time_range : (2,) sequence of float or None, keyword-only
        Analysis window [s] (``--t0``, ``--t1``).
    grf_cutoff_hz : float or None, keyword-only
        Low-pass cut-off of the ground reactions [Hz].
    quiet : bool, keyword-only
        No progress output and no summary lines.
    setup : path, keyword-only
        An OpenSim InverseDynamicsTool setup (see above).
    angle_unit, couplers, speeds : keyword-only
        An ``.osim`` model's coordinates file (:func:`compute_id_kinematics`).
    ik_setup : path, keyword-only
        OpenSim IK set-up for an ``.osim`` model with ``markers``.
    uncertainty : {"lab", "sensor"}, keyword-only
        ``--uncertainty``: the optimal method's weights (:func:`compute_id_dynamics`).
    clinical : dict, keyword-only, optional
        Options of the Plug-in Gait outputs (``18seg`` with a ``.c3d`` ``markers``):
        :func:`biodyn.pipeline._clinical.clinical_options`.

    Returns
    -------
    dict
        The results, as written to ``OUT/results.json``.
    """
    return run_id_setup(id_setup(model=model, grf=grf, method=method, out=out, markers=markers,
                                 coordinates=coordinates, external_loads=external_loads, engine=engine,
                                 height_m=height_m, mass_kg=mass_kg, static=static, markerset=markerset,
                                 filter_method=filter_method, cutoff_hz=cutoff_hz, rate_hz=rate_hz,
                                 time_range=time_range, grf_cutoff_hz=grf_cutoff_hz, smoothing=smoothing, setup=setup,
                                 angle_unit=angle_unit, couplers=couplers, speeds=speeds, ik_setup=ik_setup,
                                 uncertainty=uncertainty, clinical=clinical), quiet=quiet)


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


def write_id_files(run: IdRun, cfg: PipelineConfig, out, /) -> dict:
    """The writing stage of ``output.layout = "id"``: :func:`write_id_outputs` of ``run`` in ``out``.

    With the record of an OpenSim ID setup (``cfg.provenance["setup"]``) as ``info.setup``, and the generalized
    forces in ``output.gen_force_file``; returns the results, as written.
    """
    if cfg.provenance.get("setup") is not None:
        run = replace(run, info=dict(run.info, setup=cfg.provenance["setup"]))
    return write_id_outputs(run, out, gen_force_file=cfg.output.gen_force_file)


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


def id_config(setup: IdSetup, /) -> PipelineConfig:
    """The :class:`~biodyn.pipeline.PipelineConfig` that runs ``setup`` (``biodyn id``) through the pipeline.

    :func:`~biodyn.pipeline.run_pipeline` with ``output.layout = "id"``, tracking and report off.

    The options map onto set-up keys as follows (options at their default leave the key at its own): ``--model``
    → ``model.kind`` (``gait18`` for ``18seg``, ``osim`` and ``model.file`` for an ``.osim``), ``--grf`` →
    ``trial.forces``, ``--markers`` / ``--coordinates`` / ``--external-loads`` → ``trial.markers`` /
    ``trial.coordinates`` / ``trial.external_loads``, ``--method`` → ``inverse_dynamics.methods`` (one),
    ``--engine`` → ``model.engine``, ``--height`` / ``--mass`` → ``subject.height_m`` / ``mass_kg`` (a built-in
    model: those not given read from the trial, :func:`subject_from_trial`), ``--static`` / ``--markerset`` →
    ``model.static`` / ``model.markerset`` (and ``model.segment_lengths = "trial"``), ``--filter`` / ``--cutoff``
    / ``--smoothing`` / ``--rate`` → ``filter.coordinate_filter`` / ``marker_cutoff_hz`` / ``smoothing`` /
    ``rate_hz`` (0: none), ``--grf-cutoff`` → ``filter.force_cutoff_hz`` (not given: ``filter.force_filter =
    "none"``), ``--t0`` / ``--t1`` → ``trial.time_start_s`` / ``time_end_s``, ``--ik-setup`` → ``model.ik_setup``,
    ``--angle-unit`` / ``--couplers`` / ``--speeds`` → ``trial.angle_unit`` / ``couplers`` / ``speeds``,
    ``--uncertainty`` → ``inverse_dynamics.uncertainty``, the Plug-in Gait options → ``[clinical]``, an OpenSim
    setup's ``output_gen_force_file`` → ``output.gen_force_file`` (and its record → ``provenance``).

    Parameters
    ----------
    setup : IdSetup
        From :func:`id_setup`.

    Returns
    -------
    PipelineConfig

    Raises
    ------
    ConfigError
        An option the model kind does not read, given away from its default (naming the option, the model and
        why); a built-in model without a stature or mass the files can give (``--model planar``:
        :func:`planar_id_config`'s refusals).
    """
    ops = _model_ops_for(setup.model)
    ops.check_setup(setup)
    return ops.config(setup)


@_reading_each_file_once()  # the markers and ground reactions serve the subject, the lab vertical and the stages
def run_id_setup(setup: IdSetup, /, *, quiet: bool = False) -> dict:
    """Run one ``biodyn id`` set-up: the stages of its model's kind, outputs written; returns the results dict.

    The model's kind (:func:`_model_ops_for`: an ``.osim`` file, ``18seg``, ``planar``) declares the options it
    reads and refuses any other given away from its default (which it would ignore); every kind runs
    :func:`~biodyn.pipeline.run_pipeline` on :func:`id_config` of the set-up (``output.layout = "id"``: read →
    kinematics → dynamics → ``biodyn id``'s files, the Plug-in Gait outputs of ``18seg`` on a ``.c3d``; ``planar``:
    :func:`planar_id_config`, as :func:`run_planar_id`); no stage asks which model it has.

    Parameters
    ----------
    setup : IdSetup
        From :func:`id_setup`.
    quiet : bool, keyword-only
        No progress output and no summary lines.

    Returns
    -------
    dict
        The results, as written to ``OUT/results.json``.
    """
    ops = _model_ops_for(setup.model)
    ops.check_setup(setup)
    return ops.run_id(setup, quiet=quiet)


def print_id_summary(res: dict, run: IdRun, out, /) -> None:
    """The summary lines of ``biodyn id`` (marker set, segment lengths, window, residuals) for ``res``."""
    r, p = res["residual_rms"], res["residual_peak"]
    info = res.get("info", {})
    if info.get("markerset_choice"):
        print(f"  marker set {info['markerset']}: {info['markerset_choice']}")
    if info.get("segment_lengths"):
        print(f"  segment lengths: {info['segment_lengths']['source']}: {info['segment_lengths']['why']}")
    if isinstance(info.get("window"), dict) and info["window"].get("chosen"):
        print(f"  window {res['time_range_s'][0]:.3f}-{res['time_range_s'][1]:.3f} s: {info['window']['chosen']}")
    print(f"biodyn id: {run.method} on {run.model} ({run.engine}), {run.time.size} frames -> {out}\n"
          f"  pelvis residual RMS {r['force_N']:.1f} N, {r['moment_Nm']:.1f} N·m; "
          f"peak {p['force_N']:.1f} N, {p['moment_Nm']:.1f} N·m"
          + (f" (RMS {100 * info['residual_rms_force_per_body_weight']:.1f} % body weight)"
             if "residual_rms_force_per_body_weight" in info else ""))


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


def run_planar_id(*, grf, method: str, out, markers, height_m=None, mass_kg=None, time_range=None,
                  quiet: bool = False, uncertainty: str = "lab") -> dict:
    """``biodyn id --model planar``: the sagittal chain of Cahouët et al. (2002), feet at rest on one plate.

    :func:`~biodyn.pipeline.run_pipeline` on :func:`planar_id_config` (``output.layout = "id"``): the planar back
    end of the pipeline (:mod:`biodyn.pipeline._backends._planar`: joint angles from the ankle, hip, shoulder and
    wrist markers, 6 Hz / 9 Hz filters, centred differences, top-down / bottom-up / optimal) writes the same files as
    the 3D command: ``inverse_dynamics.sto`` (``<joint>_moment``), ``kinematics_*.sto``, ``id_arrays.npz`` (``q`` =
    joint angles (N, n) [rad]) and ``results.json`` (residual norms: the planar residual force (fx, fy) [N] and
    moment (Mz) [N·m] of the method, Cahouët's "residual at the top-most segment").

    Parameters
    ----------
    grf : path, keyword-only
        Force file (.mot/.sto with OpenSim GRF columns, or .c3d).
    method : {"top-down", "bottom-up", "optimal"}, keyword-only
        Inverse-dynamics method (``top_down`` ... accepted too).
    out : path, keyword-only
        Output directory (created).
    markers : path, keyword-only
        Marker file (.trc/.c3d) with the ankle, hip, shoulder and wrist markers.
    height_m, mass_kg : float, keyword-only
        Subject stature [m] and mass [kg] (the chain is scaled from them).
    time_range : (2,) sequence of float or None, keyword-only
        Analysis window [s].
    quiet : bool, keyword-only
        No summary line.
    uncertainty : {"lab", "sensor"}, keyword-only
        The optimal method's weights (``inverse_dynamics.uncertainty`` of the planar back end).

    Returns
    -------
    dict
        The results, as written to ``OUT/results.json``.
    """
    from biodyn.pipeline._stages import run_pipeline

    cfg = planar_id_config(grf=grf, method=method, markers=markers, height_m=height_m, mass_kg=mass_kg,
                           time_range=time_range, uncertainty=uncertainty)
    return run_pipeline(cfg, out=out, quiet=quiet).results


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
