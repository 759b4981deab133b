"""The biodyn pipeline: read → check → filter → IK → inverse dynamics (three methods) → tracking → report.

``biodyn run SETUP.toml`` calls :func:`run_pipeline` on :func:`biodyn.pipeline.load_config` of the file. Every stage
is a plain function of the previous stage's output, so scripts can run any prefix of the chain:

1. :func:`read_trial` — markers (TRC or C3D) and force plates (MOT or the C3D's plates) through :mod:`biodyn.io`
   (units from the file or the set-up's explicit flags; truncated/corrupt files raise
   :class:`~biodyn.errors.InputFileError` naming file and line/byte).
2. :func:`prepare_trial` — time window, marker names the model needs (:class:`~biodyn.errors.UnknownMarkerError`),
   NaN gaps (filled up to ``trial.max_gap_frames`` with a :class:`~biodyn.errors.GapFilledWarning`, longer ones a
   :class:`~biodyn.errors.DataGapError` naming marker and frames), zero-lag low-pass filters, force plates
   resampled onto the marker time base (:class:`~biodyn.errors.ResampledWarning`), missing plate channels noted.
3. the model back end (:class:`~biodyn.pipeline.PlanarBackend` for ``model.kind = "planar"``,
   :class:`~biodyn.pipeline.Gait18Backend` for ``"gait18"``, :func:`get_backend`) — inverse kinematics
   (a :class:`Kinematics`), inverse dynamics by each method (a :class:`MethodResult`), forward-dynamics tracking
   with each drive (a :class:`~biodyn.simulation.TrackingRun`, :func:`biodyn.pipeline.track_motion`).
4. :func:`compute_uncertainty_bands` — Monte-Carlo re-runs of stages 2–3 with the raw measurements perturbed by
   their stated uncertainties.
5. :func:`write_outputs` — ``results.json`` (always, deterministic: same input, same bytes) and ``report.html``.

``biodyn id`` is this pipeline with ``output.layout = "id"`` (:func:`biodyn.pipeline.id_config`): stages 1–3 in
their ``biodyn id`` form, one method, then the back end's ``write_id_files`` (``inverse_dynamics.sto``,
``kinematics_*.sto``, ``id_arrays.npz``, ``results.json``); no task check, bands, tracking or report.

``biodyn track`` is this pipeline with ``output.layout = "track"`` (:func:`biodyn.pipeline.track_config`): the
tracking stage alone, on the model and motion of a ``biodyn id`` output folder (``trial.reference``) reloaded as its
run built them, with the ``[tracking]`` options of the command (:func:`biodyn.pipeline.track_reference`:
``results.json``, ``tracking.npz`` or ``contact_tracking.npz``, ``report.html``).

Warnings raised by any stage are shown to the user *and* listed under ``notes`` in results.json and the report.
"""
from __future__ import annotations

import dataclasses
import importlib
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, Sequence

import numpy as np

from biodyn._version import __version__
from biodyn.errors import (
    BiodynError,
    ConfigError,
    DataGapError,
    InputFileError,
    MissingChannelError,
    ResampledWarning,
    SimulationDivergedError,
    TaskMismatchWarning,
    TimeAxisError,
    UnitsWarning,
    UnknownMarkerError,
)
from biodyn.io.opensim_files import read_mot, read_trc
from biodyn.kinematics.angles import align_angles  # moved to kinematics; kept here (documented API)
from biodyn.pipeline._config import BACKEND_MODULES, PipelineConfig, check_backend_config
from biodyn.pipeline._read import (
    PLATE_ROWS,
    Z_UP_TO_Y_UP,
    ground_reaction_from_force_plates,
    ground_reaction_from_table,
    planar_ground_reaction,
    planar_rows,
    read_truth,
)
from biodyn.progress import progress_bar, status
from biodyn.report.checklist import RESIDUAL_FORCE_LIMIT_BODY_WEIGHTS, check_residual_force, list_failures
from biodyn.results import Result, write_json
from biodyn.timeseries import TimeSeries

# Other subpackages that one branch or stage alone needs are imported in it: `biodyn id` and `biodyn run` load only
# the modules their trial uses.

if TYPE_CHECKING:
    from biodyn.simulation.tracking import TrackingRun

__all__ = [
    "PLATE_ROWS",
    "RawTrial",
    "PreparedTrial",
    "Kinematics",
    "PipelineState",
    "MethodResult",
    "TrackingRun",
    "PipelineResult",
    "ModelBackend",
    "get_backend",
    "align_angles",
    "read_trial",
    "prepare_trial",
    "compute_uncertainty_bands",
    "check_kinematics",
    "list_failures",
    "check_residual_force",
    "RESIDUAL_FORCE_LIMIT_BODY_WEIGHTS",
    "run_pipeline",
    "write_outputs",
]


def __getattr__(name: str) -> Any:
    """Return ``TrackingRun``, the one tracking run (:mod:`biodyn.simulation.tracking`), on first access.

    Re-exported without loading the simulation package until it is asked for (``biodyn id`` runs no tracking stage).
    """
    if name == "TrackingRun":
        from biodyn.simulation.tracking import TrackingRun

        return TrackingRun
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

_BACKENDS = BACKEND_MODULES


@dataclass(frozen=True)
class RawTrial:
    """What the files hold, converted to SI: markers at their rate, the ground reactions at theirs.

    Attributes
    ----------
    markers : TimeSeries
        ``(N, n_markers, 3)`` [m], lab frame, NaN where missing.
    wrenches : tuple of biodyn.trial.Wrench
        The ground reactions as read, each labelled with its body, frame and point (:func:`read_trial`: one wrench,
        the plates summed, ``applied_to`` ``"feet"``, in ground about the lab origin; a component of NaN is a
        channel the file does not have); empty without a force file.
    missing_rows : dict
        Ground-reaction component (:data:`PLATE_ROWS`) -> what is missing in the file for it
        (``{"mz": "ground_torque_z"}``).
    plate_geometry : dict
        The plates' geometry in the y-up lab frame (:attr:`PreparedTrial.plate_geometry`).
    source : str
        File names, for messages and the report.
    files : dict
        ``{"markers": path, "forces": path}`` as resolved from the set-up.
    truth : dict
        Known true values for a synthetic trial (``q`` (N, n) [rad], ``moments`` (N, n) [N·m]); empty otherwise.
    """

    markers: TimeSeries
    wrenches: tuple = ()
    missing_rows: dict = field(default_factory=dict)
    source: str = ""
    truth: dict = field(default_factory=dict)
    files: dict = field(default_factory=dict)
    plate_geometry: dict = field(default_factory=dict)

    @property
    def plate(self) -> TimeSeries | None:
        """Deprecated: the planar rows (f_x, f_y, M_z) of :attr:`wrenches` as a TimeSeries (None without plates)."""
        warnings.warn("RawTrial.plate is deprecated: the ground reactions are RawTrial.wrenches (labelled Wrench "
                      "objects); biodyn.pipeline._read.planar_rows(wrench) gives the planar f_x, f_y, M_z",
                      DeprecationWarning, stacklevel=2)
        if not self.wrenches:
            return None
        w = self.wrenches[0]
        return TimeSeries(w.time, planar_rows(w), labels=PLATE_ROWS, meta=dict(self.plate_geometry))


@dataclass(frozen=True)
class PreparedTrial:
    """Checked, gap-filled, filtered trial on the marker time base (what every back end consumes).

    Attributes
    ----------
    time : (N,) ndarray [s]
    markers : TimeSeries
        Filtered ``(N, n_markers, 3)`` [m], only the markers the model uses, in the model's order.
    available_rows : tuple of str
        Ground-reaction components present in the file, in the back end's ``plate_labels``.
    missing_rows : dict
        Component -> what is missing in the file.
    fs_hz : float
        Marker sampling rate [Hz].
    notes : list of str
        What the preparation changed (gaps filled, resampling, units guessed).
    truth : dict
        Known truth of a synthetic trial at ``time`` (``q`` (N, n) [rad], ``moments`` (N, n) [N·m]); else empty.
    plate_geometry : dict
        What the force file says of the plates' geometry in the y-up lab frame: ``plate_x_range_m`` (min, max)
        [m] and ``plate_surface_y_m`` [m] (a C3D's corners); empty for a .mot, which has none.
    wrenches : tuple of biodyn.trial.Wrench
        The measured ground reactions at ``time`` (filtered), each labelled with the body it acts on
        (``applied_to``), the frame of its components (``expressed_in``) and its point of application (``point``
        in ``point_expressed_in``): planar — one, the plates summed, applied to the feet, in ground about the lab
        origin (NaN components for missing channels; :func:`biodyn.pipeline._read.planar_rows` gives its f_x, f_y,
        M_z); gait18 — one per plate at its COP (``applied_to`` ``""`` until assigned to a foot).
    backend_data : dict
        What the back end's preparation hands to its own later stages (gait18: the 3D stage inputs and the chosen
        analysis window); empty for the planar back end.
    """

    time: np.ndarray
    markers: TimeSeries
    available_rows: tuple
    missing_rows: dict
    fs_hz: float
    notes: list = field(default_factory=list)
    truth: dict = field(default_factory=dict)
    plate_geometry: dict = field(default_factory=dict)
    wrenches: tuple = ()
    backend_data: dict = field(default_factory=dict)

    @property
    def plate(self) -> np.ndarray:
        """Deprecated: the measured ground reaction (N, 3) of :attr:`wrenches`.

        The planar rows f_x, f_y, M_z, or the plates' total force of a 3D back end.
        """
        warnings.warn("PreparedTrial.plate is deprecated: the ground reactions are PreparedTrial.wrenches (labelled "
                      "Wrench objects); the back end's measured_ground_reaction(trial) gives the components it "
                      "compares (planar: f_x, f_y, M_z)", DeprecationWarning, stacklevel=2)
        if not self.wrenches:
            return np.full((self.time.size, 3), np.nan)
        if len(self.wrenches) == 1 and self.wrenches[0].applied_to == "feet":
            return planar_rows(self.wrenches[0])
        return np.asarray(sum(np.asarray(w.force, dtype=float) for w in self.wrenches))


@dataclass(frozen=True)
class Kinematics:
    """Stage 3 (kinematics) of one trial: the coordinates shown and compared, and the model's full kinematics.

    Unpacks as ``q, diagnostics = kinematics`` (the tuple the back ends returned before).

    Attributes
    ----------
    q : (N, n) ndarray
        Coordinates in the order of the back end's ``coordinate_names`` [rad] (planar: the joint angles; gait18:
        the ``rz`` tangent components of :data:`DISPLAY_COORDINATES` from the neutral pose).
    diagnostics : dict
        What results.json reports of the kinematics (marker errors, filters ...).
    model_kinematics : object or None
        The back end's full kinematics, what its dynamics and tracking stages take (gait18:
        :class:`~biodyn.pipeline.IdKinematics`, q (N, nq), v and a (N, nv)); None when ``q`` is all of it
        (planar).
    notes : list of str
        What the kinematics stage did (filters), added to the run's notes.
    """

    q: np.ndarray
    diagnostics: dict = field(default_factory=dict)
    model_kinematics: Any = None
    notes: list = field(default_factory=list)

    def __iter__(self):
        return iter((self.q, self.diagnostics))


def coordinates_of(kinematics, /) -> np.ndarray:
    """The (N, n) coordinate array of a :class:`Kinematics` or of a plain array ``q`` [rad]."""
    return np.asarray(kinematics.q if isinstance(kinematics, Kinematics) else kinematics, dtype=float)


@dataclass(frozen=True)
class MethodResult(Result):
    """One inverse-dynamics method on one trial.

    Attributes
    ----------
    moments : (N, nj) ndarray
        Net joint moments [N·m], columns the back end's ``joint_names`` (planar: about z, ``applied_to`` the
        distal segment of each joint, lab frame; gait18: the generalized forces of its display coordinates).
    ground_reaction : (N, k) ndarray
        Ground reaction predicted by the method, columns the back end's ``plate_labels`` in ``plate_units``
        (planar: φ0 = fx, fy [N], mz [N·m] about the lab origin; gait18: the total force Fx, Fy, Fz [N] in
        ground); NaN when the method takes the plate as input.
    residual_force : (N, k_f) ndarray
        Force no joint supplies [N], components the back end's ``residual_force_labels`` (planar: fx, fy of
        predicted − measured ground reaction, or of the top-segment residual; gait18: Fx, Fy, Fz of the pelvis
        residual in ground).
    residual_moment : (N, k_m) ndarray
        Moment no joint supplies [N·m], components ``residual_moment_labels`` (planar: Mz; gait18: Mx, My, Mz
        about the pelvis origin).
    accelerations : (N, n) ndarray
        The accelerations the method used (planar: joint angular accelerations [rad/s²]; gait18: the model's
        generalized accelerations (N, nv)).
    residual_wrench : biodyn.trial.Wrench or None
        The residual as a labelled wrench (N frames, 3D components): gait18 ``applied_to`` ``"pelvis"``, force and
        moment in ``"ground"`` about the pelvis origin; planar top-down and optimal ``"feet"`` (predicted −
        measured ground reaction about the lab origin), bottom-up the top segment (its residual about its joint
        O_n); z components 0 for the planar model. None for a method that did not run.
    measured_ground_reaction : (N, k) ndarray or None
        The measured ground reaction as the method applied it, columns ``plate_labels`` (gait18: the plates
        assigned to the feet, zero where a plate carries less than 20 N; planar: the rows of the trial's wrench).
    model_run : biodyn.pipeline.IdRun or None
        The 3D models' whole inverse dynamics (q (N, nq), v, a, tau (N, nv), the applied wrenches), what the
        ``output.layout = "id"`` files hold; None for the planar model.
    """

    moments: np.ndarray | None = None
    ground_reaction: np.ndarray | None = None
    residual_force: np.ndarray | None = None
    residual_moment: np.ndarray | None = None
    accelerations: np.ndarray | None = None
    residual_wrench: Any = None
    measured_ground_reaction: np.ndarray | None = None
    model_run: Any = None


@dataclass(frozen=True)
class PipelineState:
    """Everything the stages produced for one trial — what :func:`write_outputs` turns into files.

    Attributes
    ----------
    cfg : PipelineConfig
    backend : ModelBackend
    raw : RawTrial
    prepared : PreparedTrial
    q : (N, n) ndarray
        Inverse-kinematics coordinates [rad].
    ik_diagnostics : dict
    methods : dict
        Method name -> :class:`MethodResult`.
    sigma : dict
        Method name -> (N, nj) Monte-Carlo standard uncertainty of the moments [N·m].
    runs : dict
        Drive name -> :class:`TrackingRun`.
    notes : list of str
        Warnings and what the preparation changed.
    tracking_reference : str
        What the tracking runs were driven by.
    task_checks : dict
        Whether the trial is the task the model assumes (the back end's ``check_task``; empty when it has none):
        ``{"task", "policy", "passed", "checks": {name: {"value", "threshold", "unit", "passed", "why"}}}``.
    """

    cfg: PipelineConfig
    backend: Any
    raw: RawTrial
    prepared: PreparedTrial
    q: np.ndarray
    ik_diagnostics: dict
    methods: dict
    sigma: dict
    runs: dict
    notes: list
    tracking_reference: str = ""
    task_checks: dict = field(default_factory=dict)


class ModelBackend(Protocol):
    """What the pipeline needs from a model (one implementation per ``model.kind``).

    Attributes
    ----------
    coordinate_names, joint_names : tuple of str
        Columns of the IK angles and of the joint moments shown in the report.
    marker_names : tuple of str
        Markers the model needs, in its order (checked by :func:`prepare_trial`).
    plate_labels, plate_units : tuple of str
        Ground-reaction components compared with the measured one (columns of
        :meth:`measured_ground_reaction`).
    residual_force_labels, residual_moment_labels : tuple of str
        Components of ``MethodResult.residual_force`` / ``residual_moment``.

    Notes
    -----
    The back end's module declares ``CONFIG_KEYS`` (the set-up keys it reads, by section), ``UNUSED_KEYS`` (why it
    reads no other) and ``check_config(cfg, source=...)``; :func:`biodyn.pipeline.check_backend_config` refuses a
    set-up that sets any other key. ``inverse_kinematics`` returns a :class:`Kinematics`, which ``inverse_dynamics``
    and ``track`` take (the planar back end also takes the (N, n) array of angles).

    ``read_trial(cfg)`` and ``prepare_trial(raw, cfg, quiet=...)`` are stages 1–2 (the planar chain: the module's
    :func:`read_trial` and :func:`prepare_trial`; the 3D models read the plates as labelled wrenches and choose their
    window), ``check_task(trial)`` says whether the trial is the task the model assumes
    (:attr:`PipelineState.task_checks`, ``{}``: no check), ``supports_bands`` whether the Monte-Carlo bands are
    computed. Optional: ``kinematics_caption`` and ``ground_reaction_caption`` word the report.
    """

    coordinate_names: tuple
    joint_names: tuple
    marker_names: tuple
    plate_labels: tuple
    plate_units: tuple
    residual_force_labels: tuple
    residual_moment_labels: tuple
    supports_bands: bool

    def read_trial(self, cfg: PipelineConfig, /) -> RawTrial:
        """Stage 1: the trial's measurements."""

    def prepare_trial(self, raw: RawTrial, cfg: PipelineConfig, /, *, quiet: bool = True) -> PreparedTrial:
        """Stage 2: the trial on the model's instants and axes."""

    def check_task(self, trial: PreparedTrial, /) -> dict:
        """Whether ``trial`` is the task the model assumes (``{}``: no check; else ``passed``, ``message`` ...)."""

    def measured_ground_reaction(self, trial: PreparedTrial, /) -> np.ndarray:
        """The measured ground reaction (N, k) of ``trial.wrenches``, columns ``plate_labels``."""

    def inverse_kinematics(self, trial: PreparedTrial, /, *, quiet: bool = True) -> "Kinematics":
        """Coordinates (N, n) [rad], diagnostics (marker RMS error ...) and the model's full kinematics."""

    def inverse_dynamics(self, trial: PreparedTrial, kinematics: "Kinematics", /, *, method: str) -> MethodResult:
        """Joint moments by ``method`` (one of ``top_down``, ``bottom_up``, ``optimal``) on ``kinematics``."""

    def track(self, trial: PreparedTrial, kinematics: "Kinematics", /, *, drive: str) -> TrackingRun:
        """Forward-dynamics tracking of ``q`` with the ``drive``.

        The reference actuation is the model's inverse dynamics along a B-spline of ``q``.
        """

    def write_id_files(self, trial: PreparedTrial, kinematics: "Kinematics", result: MethodResult, /, *, out,
                       quiet: bool = True) -> dict:
        """``output.layout = "id"``: ``biodyn id``'s files of ``result`` in ``out``; the results as written.

        With this layout the stages take their ``biodyn id`` form (the back end's ``read_trial`` ...
        ``inverse_dynamics`` read ``cfg.output.layout``): no task check, bands, tracking or report.
        """


def get_backend(cfg: PipelineConfig, /) -> ModelBackend:
    """The model back end of ``cfg.model.kind``, built for ``cfg.subject``.

    The set-up is first checked against the keys the back end reads (:func:`biodyn.pipeline.check_backend_config`:
    a set-up built in Python, not read by :func:`biodyn.pipeline.load_config`, gets the same check).

    Parameters
    ----------
    cfg : PipelineConfig

    Returns
    -------
    ModelBackend

    Raises
    ------
    ConfigError
        An unknown ``model.kind``, or a key the back end does not read set away from its default.
    """
    check_backend_config(cfg, source="set-up")
    module = importlib.import_module(_BACKENDS[cfg.model.kind])
    return module.build_backend(cfg)


# ------------------------------------------------------------------------------------------------ reading
def read_trial(cfg: PipelineConfig, /) -> RawTrial:
    """Stage 1: read the marker and force files named in ``cfg.trial`` (SI, lab frame).

    Parameters
    ----------
    cfg : PipelineConfig
        ``trial.markers`` (.trc/.c3d), ``trial.forces`` (.mot/.sto/.c3d), ``trial.truth`` (optional .mot).

    Returns
    -------
    RawTrial

    Units: ``trial.length_unit`` / ``trial.angle_unit`` are passed to the readers as explicit units
    (``"auto"`` lets them use the file's declaration or guess, with a warning saying how to silence it).

    Raises
    ------
    InputFileError
        Truncated or corrupt file, naming the file and the position.
    TimeAxisError
        Non-increasing or duplicated time, naming the file, row and values.
    MissingChannelError
        A force file without any ground-reaction column, or no force data at all (``trial.forces`` empty and a
        ``.trc`` or a C3D without plates).
    """
    t = cfg.trial
    if not t.markers:
        raise ConfigError("trial.markers is empty: name the marker file (.trc or .c3d) in the set-up "
                          "(`biodyn demo --out DIR` writes a complete example set-up and trial)")
    path = cfg.resolve(t.markers)
    units = None if t.length_unit == "auto" else t.length_unit
    suffix = path.suffix.lower()
    plates = None
    missing: dict = {}
    geometry: dict = {}
    if suffix == ".trc":
        markers = read_trc(path, units=units)
    elif suffix == ".c3d":
        from biodyn.io import c3d

        trial = c3d.read_c3d(path, units=units)
        if trial.markers is None:
            raise InputFileError(path, "the C3D holds no marker trajectories (empty POINT group); export the markers "
                                 "into it")
        markers = trial.markers
        if trial.force_plates and not t.forces:
            plates, geometry = ground_reaction_from_force_plates(trial.force_plates, source=path.name,
                                                                 z_up=t.vertical_axis == "z")
    else:
        raise InputFileError(path, f"unknown marker file type {suffix or '(none)'!r}; expected .trc or .c3d",
                             position="file name")
    if t.forces:
        fpath = cfg.resolve(t.forces)
        fs = fpath.suffix.lower()
        if fs in (".mot", ".sto"):
            plates, missing = ground_reaction_from_table(read_mot(fpath, rotational=()), source=fpath.name)
        elif fs == ".c3d":
            from biodyn.io import c3d

            ftrial = c3d.read_c3d(fpath, units=units)
            if not ftrial.force_plates:
                raise MissingChannelError(f"{fpath}: the C3D has no force platform (FORCE_PLATFORM:USED = 0)")
            plates, geometry = ground_reaction_from_force_plates(ftrial.force_plates, source=fpath.name,
                                                                 z_up=t.vertical_axis == "z")
        else:
            raise InputFileError(fpath, f"unknown force file type {fs or '(none)'!r}; expected .mot, .sto or .c3d",
                                 position="file name")
    if plates is None:
        raise _no_force_data(path)
    if t.vertical_axis == "z":
        markers = markers.with_values(markers.values @ Z_UP_TO_Y_UP.T)
    source = path.name + (f" + {Path(t.forces).name}" if t.forces else "")
    angle = None if t.angle_unit == "auto" else t.angle_unit
    truth = read_truth(cfg.resolve(t.truth), angle_unit=angle) if t.truth else {}
    files = {"markers": str(path), "forces": str(cfg.resolve(t.forces)) if t.forces else str(path)}
    return RawTrial(markers=markers, wrenches=(plates,), missing_rows=missing, source=source, truth=truth, files=files,
                    plate_geometry=geometry)


def _no_force_data(path: Path, /) -> MissingChannelError:
    """The error of a trial without force data (``trial.forces`` empty and a marker file without plates)."""
    held = ("a .trc holds markers only" if path.suffix.lower() == ".trc"
            else "the C3D has no force platform (FORCE_PLATFORM:USED = 0)")
    return MissingChannelError(
        f"{path.name}: no force-plate data: trial.forces is empty and {held}, so no inverse-dynamics method could "
        "be checked against the ground reactions. Name the force file in trial.forces: an OpenSim GRF .mot/.sto "
        "(ground_force_vx, ground_force_vy, ground_force_px, ground_force_py, ground_torque_z) or a .c3d with its "
        "plates")


# ------------------------------------------------------------------------------------------------ preparation
def _check_marker_names(markers: TimeSeries, expected: Sequence[str], /, *, source: str) -> None:
    absent = [m for m in expected if m not in markers.labels]
    if absent:
        unknown = [m for m in markers.labels if m not in expected]
        raise UnknownMarkerError(
            f"{source}: the model needs marker(s) {', '.join(absent)} which the file does not have. "
            f"Markers in the file the model does not know: {', '.join(unknown) or '(none)'}. "
            f"Expected names (model.marker_names): {', '.join(expected)}. "
            "Rename the markers in the file or list the file's names in model.marker_names (ankle upward).")


def _fill_gaps(markers: TimeSeries, /, *, max_gap_frames: int, source: str) -> TimeSeries:
    from biodyn.signal.gaps import fill_gaps

    try:
        return fill_gaps(markers, max_gap_frames=max_gap_frames)
    except DataGapError as exc:
        raise DataGapError(f"{source}: {exc} (frames count from the first analysed frame; the set-up keys are "
                           "trial.max_gap_frames, trial.time_start_s and trial.time_end_s)") from None


def _resample_plate(plate: TimeSeries, time: np.ndarray, /, *, source: str, notes: list) -> np.ndarray:
    """The (filtered) ground-reaction components at the marker instants ``time`` by cubic interpolation."""
    from scipy.interpolate import make_interp_spline

    same = plate.n_samples == time.size and np.allclose(plate.time, time, rtol=0, atol=1e-9)
    if same:
        return plate.values.copy()
    lo, hi = plate.time[0], plate.time[-1]
    tol = 0.5 / plate.rate_hz
    if time[0] < lo - tol or time[-1] > hi + tol:
        raise TimeAxisError(
            f"{source}: the force-plate time [{lo:g}, {hi:g}] s does not cover the marker time [{time[0]:g}, "
            f"{time[-1]:g}] s; crop the trial with trial.time_start_s / trial.time_end_s")
    out = np.full((time.size, plate.values.shape[1]), np.nan)
    tt = np.clip(time, lo, hi)
    for j in range(out.shape[1]):
        col = plate.values[:, j]
        if np.isfinite(col).all():
            out[:, j] = make_interp_spline(plate.time, col, k=3)(tt)
    msg = (f"{source}: force plate at {plate.rate_hz:.6g} Hz resampled to the marker rate "
           f"{(time.size - 1) / (time[-1] - time[0]):.6g} Hz (cubic spline of the filtered signals)")
    notes.append(msg)
    warnings.warn(msg, ResampledWarning, stacklevel=3)
    return out


def prepare_trial(raw: RawTrial, cfg: PipelineConfig, /, *, marker_names: Sequence[str]) -> PreparedTrial:
    """Stage 2: check the trial against the model and bring it onto one filtered time base.

    Parameters
    ----------
    raw : RawTrial
        From :func:`read_trial`.
    cfg : PipelineConfig
    marker_names : sequence of str, keyword-only
        Markers the model needs, in its order.

    Returns
    -------
    PreparedTrial

    Raises
    ------
    UnknownMarkerError
        The file lacks markers the model needs (names the unknown and the expected markers).
    DataGapError
        A marker gap longer than ``trial.max_gap_frames`` (names marker and frames).
    TimeAxisError
        An empty time window, or plates that do not cover the marker time.
    """
    notes: list = []
    src = raw.source or "trial"
    markers = raw.markers
    _check_marker_names(markers, marker_names, source=src)
    markers = markers.select(list(marker_names))
    t0, t1 = cfg.trial.time_start_s, cfg.trial.time_end_s
    if np.isfinite(t0) or np.isfinite(t1):
        markers = markers.slice_time(t0, t1)
        if markers.n_samples < 2:
            raise TimeAxisError(f"{src}: the window trial.time_start_s={t0:g} s .. trial.time_end_s={t1:g} s holds "
                                f"{markers.n_samples} marker frame(s); the file spans [{raw.markers.time[0]:g}, "
                                f"{raw.markers.time[-1]:g}] s")
    if np.isnan(markers.values).any():
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            markers = _fill_gaps(markers, max_gap_frames=cfg.trial.max_gap_frames, source=src)
        for w in caught:
            notes.append(str(w.message))
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    from biodyn.signal.filters import filter_butterworth

    fs = markers.rate_hz
    filt = cfg.filter
    markers_f = filter_butterworth(markers, cutoff_hz=filt.marker_cutoff_hz, order=filt.order)
    time = markers.time
    plate = np.full((time.size, 3), np.nan)
    available: tuple = ()
    missing = dict(raw.missing_rows)
    if len(raw.wrenches) > 1:
        raise ConfigError(f"{src}: the planar preparation takes one ground reaction (the plates summed, "
                          f"biodyn.pipeline.read_trial); got {len(raw.wrenches)} wrenches: sum them first")
    if not raw.wrenches:
        missing.update({r: "no force file" for r in PLATE_ROWS})
    else:
        w = raw.wrenches[0]
        rows = TimeSeries(w.time, planar_rows(w), labels=PLATE_ROWS)
        pv = rows.values
        ok = [j for j in range(3) if np.isfinite(pv[:, j]).all()]
        for j in range(3):
            if j not in ok and PLATE_ROWS[j] not in missing:
                bad = np.flatnonzero(~np.isfinite(pv[:, j]))
                missing[PLATE_ROWS[j]] = f"non-finite samples at plate rows {bad[:5].tolist()}"
        pf = pv.copy()
        if ok:
            pf[:, ok] = filter_butterworth(pv[:, ok], cutoff_hz=filt.force_cutoff_hz, order=filt.order,
                                           fs_hz=rows.rate_hz)
        plate = _resample_plate(rows.with_values(pf), time, source=src, notes=notes)
        available = tuple(PLATE_ROWS[j] for j in ok)
    for row, what in missing.items():
        notes.append(f"{src}: plate row {row} unavailable ({what})")
    name = raw.wrenches[0].name if raw.wrenches else "ground reaction (no force file)"
    return PreparedTrial(time=time, markers=markers_f, available_rows=available, missing_rows=missing,
                         fs_hz=fs, notes=notes, truth=_align_truth(raw.truth, time),
                         plate_geometry=dict(raw.plate_geometry),
                         wrenches=(planar_ground_reaction(time, plate, name=name),))


def _align_truth(truth: dict, time: np.ndarray, /) -> dict:
    """The truth columns at the instants ``time`` (cubic spline; the truth file spans the trial)."""
    if not truth:
        return {}
    from scipy.interpolate import make_interp_spline

    out = {}
    for key in ("q", "moments"):
        v = truth.get(key)
        if v is not None:
            out[key] = make_interp_spline(truth["time"], v, k=3, axis=0)(time)
    return out


# ------------------------------------------------------------------------------------------------ uncertainty
def _perturbed(raw: RawTrial, cfg: PipelineConfig, rng: np.random.Generator) -> RawTrial:
    """``raw`` with every measurement moved by a uniform error of the sensor resolution E (σ = E/(2√3), ISO GUM).

    The markers, then the planar components (f_x, f_y, M_z) of each ground-reaction wrench.
    """
    idc = cfg.inverse_dynamics
    e = idc.marker_resolution_m
    mk = raw.markers
    markers = mk.with_values(mk.values + rng.uniform(-e / 2, e / 2, size=mk.values.shape))
    res = np.array([*idc.force_resolution_n, idc.moment_resolution_nm])
    wrenches = []
    for w in raw.wrenches:
        rows = planar_rows(w)
        wrenches.append(planar_ground_reaction(w.time, rows + rng.uniform(-0.5, 0.5, size=rows.shape) * res,
                                               name=w.name))
    return dataclasses.replace(raw, markers=markers, wrenches=tuple(wrenches))


def compute_uncertainty_bands(raw: RawTrial, cfg: PipelineConfig, backend: ModelBackend, /, *,
                              methods: Sequence[str], quiet: bool = True) -> dict:
    """Standard uncertainty of each method's joint moments by Monte Carlo over the measurement errors.

    Each of ``cfg.inverse_dynamics.band_draws`` draws adds to every raw marker coordinate and plate sample an
    independent error uniform on ``[-E/2, E/2]`` (E = the set-up's resolutions; standard uncertainty E/(2√3), the
    ISO-GUM model of Cahouët et al. 2002, eq. 7) and re-runs preparation (filters), IK and inverse dynamics.
    The band is the sample standard deviation over the draws, per frame and joint.

    Parameters
    ----------
    raw : RawTrial
        The measured trial (before filtering).
    cfg : PipelineConfig
        Resolutions, filters and ``inverse_dynamics.band_draws`` / ``seed``.
    backend : ModelBackend
    methods : sequence of str, keyword-only
        Methods to propagate through.
    quiet : bool, keyword-only
        No progress bar.

    Returns
    -------
    dict
        Method -> (N, nj) ndarray of standard uncertainties [N·m] (methods that failed are left out).
    """
    draws = cfg.inverse_dynamics.band_draws
    if draws < 2:
        return {}
    rng = np.random.default_rng(cfg.inverse_dynamics.seed)
    samples: dict = {m: [] for m in methods}
    for _ in progress_bar(range(draws), description="uncertainty bands", quiet=quiet):
        raw_k = _perturbed(raw, cfg, rng)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            prep = prepare_trial(raw_k, cfg, marker_names=backend.marker_names)
            kin = backend.inverse_kinematics(prep)
            for m in methods:
                try:
                    samples[m].append(backend.inverse_dynamics(prep, kin, method=m).moments)
                except BiodynError:
                    samples[m] = None
    return {m: np.std(np.stack(s), axis=0, ddof=1) for m, s in samples.items() if s}


# ------------------------------------------------------------------------------------------------ the run
@dataclass(frozen=True)
class PipelineResult(Result):
    """Outcome of :func:`run_pipeline`.

    Attributes
    ----------
    results : dict
        What ``results.json`` holds.
    summary : dict
        One row of a batch summary (scalars only).
    results_path, report_path : Path or None
    """

    results: dict = field(default_factory=dict)
    summary: dict = field(default_factory=dict)
    results_path: Path | None = None
    report_path: Path | None = None


_UNITS_HINT = (" In a biodyn set-up the explicit units are trial.length_unit (marker files) and trial.angle_unit "
               "(.mot angles).")


def _record(notes: list, caught) -> None:
    """Keep the warnings in ``notes`` and show them again to the caller (units warnings get the set-up keys)."""
    for w in caught:
        message = w.message
        if issubclass(w.category, UnitsWarning) and _UNITS_HINT not in str(message):
            message = w.category(f"{message}{_UNITS_HINT}")
        w = warnings.WarningMessage(message, w.category, w.filename, w.lineno)
        text = f"{w.category.__name__}: {w.message}"
        if text not in notes:
            notes.append(text)
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)


def check_kinematics(q, /, *, coordinates: Sequence[str], source: str, files: dict | None = None) -> None:
    """Refuse inverse-kinematics angles no one can use: no frame, non-finite values, or every angle constant.

    Parameters
    ----------
    q : (N, n) ndarray
        Inverse-kinematics coordinates [rad].
    coordinates : sequence of str, keyword-only
        Their names (columns of ``q``).
    source : str, keyword-only
        The trial, for the message.
    files : dict, keyword-only
        ``RawTrial.files`` (the marker file is named in the error).

    Raises
    ------
    InputFileError
        Naming the marker file, what was found (frames, the constant values) and what to check.
    """
    q = np.asarray(q, dtype=float)
    where = (files or {}).get("markers") or source or "trial"
    fix = ("check model.marker_names / model.markerset against the file's labels, trial.length_unit and the time "
           "window trial.time_start_s .. trial.time_end_s")
    if q.ndim != 2 or q.shape[0] == 0 or q.shape[1] == 0:
        raise InputFileError(where, f"the inverse kinematics gave no angles (shape {q.shape}); {fix}")
    bad = [c for c, ok in zip(coordinates, np.isfinite(q).all(axis=0)) if not ok]
    if bad:
        raise InputFileError(where, f"the inverse kinematics gave non-finite angles for {', '.join(bad)}; {fix}")
    if q.shape[0] > 1 and np.all(np.ptp(q, axis=0) < 1e-9):
        vals = ", ".join(f"{c} {np.degrees(v):.3g}°" for c, v in zip(coordinates, q[0]))
        raise InputFileError(where, f"every joint angle is constant over the {q.shape[0]} frames ({vals}): the markers "
                             f"did not move the model, so there is no motion to analyse; {fix}")


def _failed(exc: BiodynError) -> MethodResult:
    return MethodResult(success=False, message=f"{type(exc).__name__}: {exc}",
                        diagnostics={"error_type": type(exc).__name__})


def run_pipeline(cfg: PipelineConfig, /, *, out, quiet: bool = False) -> PipelineResult:
    """Run every stage on the trial of ``cfg`` and write ``OUT/results.json`` (and ``OUT/report.html``).

    ``output.layout`` picks the stages: ``"run"`` all of them, ``"id"`` read → kinematics → one method → ``biodyn
    id``'s files, ``"track"`` the tracking stage on a ``biodyn id`` folder (:func:`biodyn.pipeline.track_reference`).

    Parameters
    ----------
    cfg : PipelineConfig
        The set-up (:func:`biodyn.pipeline._config.load_config`).
    out : str or Path, keyword-only
        Output directory (created).
    quiet : bool, keyword-only
        No progress output.

    Returns
    -------
    PipelineResult

    Raises
    ------
    BiodynError
        Bad input found by reading or preparation (see :func:`read_trial`, :func:`prepare_trial`); results.json is
        still written, with ``success: false``, ``error_type`` and ``error`` (not with ``output.layout = "id"`` or
        ``"track"``: ``biodyn id`` and ``biodyn track`` write their files only for a run that completed). A method
        that cannot run on this trial (e.g. bottom-up without a moment channel, a rank-deficient least-squares
        system) does not stop the pipeline: its entry in results.json says ``success: false`` with the error.
    """
    from biodyn.pipeline._config import config_to_dict

    out = Path(out)
    try:
        return _run_stages(cfg, out=out, quiet=quiet)
    except BiodynError as exc:
        if cfg.output.layout in ("id", "track"):  # biodyn id and track write their files for a run that completed
            raise
        out.mkdir(parents=True, exist_ok=True)
        write_json(out / "results.json", {"success": False, "error_type": type(exc).__name__, "error": str(exc),
                                          "biodyn_version": __version__, "config": config_to_dict(cfg)})
        raise


def _run_stages(cfg: PipelineConfig, /, *, out: Path, quiet: bool) -> PipelineResult:
    if cfg.output.layout == "track":  # the tracking stage on the model and motion of a biodyn id run
        from biodyn.pipeline._track_command import track_reference  # loads the simulation package

        check_backend_config(cfg, source="set-up")
        return track_reference(cfg, out=out, quiet=quiet)
    notes: list = []
    backend = get_backend(cfg)
    if cfg.output.layout == "id":
        return _run_id_layout(cfg, backend, out=out, quiet=quiet)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        raw = backend.read_trial(cfg)
        prepared = backend.prepare_trial(raw, cfg, quiet=quiet)
    _record(notes, caught)
    for n in prepared.notes:
        if not any(n in x for x in notes):
            notes.append(n)
    status(f"read {raw.source or 'synthetic trial'}: {prepared.time.size} frames at {prepared.fs_hz:.6g} Hz, "
           f"plate rows {', '.join(prepared.available_rows) or 'none'}", quiet=quiet)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        task_checks = backend.check_task(prepared)
        if task_checks and not task_checks["passed"]:
            warnings.warn(task_checks["message"], TaskMismatchWarning, stacklevel=2)
        kin = backend.inverse_kinematics(prepared, quiet=quiet)
        q, ik_diag = kin
        for n in getattr(kin, "notes", ()):
            if n not in notes:
                notes.append(n)
        check_kinematics(q, coordinates=backend.coordinate_names, source=raw.source, files=raw.files)
        methods: dict = {}
        for m in progress_bar(cfg.inverse_dynamics.methods, description="inverse dynamics", quiet=quiet):
            try:
                methods[m] = backend.inverse_dynamics(prepared, kin, method=m)
            except BiodynError as exc:  # a method that cannot run on this trial: reported, the others go on
                methods[m] = _failed(exc)
                warnings.warn(f"inverse dynamics, method {m!r} did not run: {exc}", stacklevel=2)
    _record(notes, caught)
    ok = [m for m, r in methods.items() if r.success]
    bands = ok and backend.supports_bands
    sigma = compute_uncertainty_bands(raw, cfg, backend, methods=ok, quiet=quiet) if bands else {}
    if ok and not bands and cfg.inverse_dynamics.band_draws:
        notes.append(f"uncertainty bands are not computed for model.kind = {cfg.model.kind!r} (inverse_dynamics."
                     "band_draws is ignored)")
    runs: dict = {}
    reference = "inverse dynamics of the simulation model along a quintic B-spline of the IK coordinates"
    if cfg.tracking.enabled:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            for d in progress_bar(cfg.tracking.drives, description="tracking", quiet=quiet):
                try:
                    runs[d] = backend.track(prepared, kin, drive=d)
                except BiodynError as exc:
                    from biodyn.simulation.tracking import TrackingRun  # loaded with the tracking stage

                    runs[d] = TrackingRun(success=False, message=f"{type(exc).__name__}: {exc}", drive=d)
        _record(notes, caught)
        _check_divergence(runs, cfg, source=raw.source)
    state = PipelineState(cfg=cfg, backend=backend, raw=raw, prepared=prepared, q=q, ik_diagnostics=ik_diag,
                          methods=methods, sigma=sigma, runs=runs, notes=notes, tracking_reference=reference,
                          task_checks=task_checks)
    return write_outputs(state, out=out, quiet=quiet)


def _run_id_layout(cfg: PipelineConfig, backend, /, *, out: Path, quiet: bool) -> PipelineResult:
    """``output.layout = "id"`` (``biodyn id``): read → prepare → kinematics → the one method → the id files.

    The back end's stages in their ``id`` form (the 3D stages of :mod:`biodyn.pipeline._id` with ``biodyn id``'s
    options; no task check, bands, tracking or report); its ``write_id_files`` writes the files. Warnings are
    shown as raised (the files carry no notes).
    """
    raw = backend.read_trial(cfg)
    prepared = backend.prepare_trial(raw, cfg, quiet=quiet)
    prepared = dataclasses.replace(prepared, backend_data={**prepared.backend_data, "out": out})
    kin = backend.inverse_kinematics(prepared, quiet=quiet)
    (method,) = cfg.inverse_dynamics.methods
    result = backend.inverse_dynamics(prepared, kin, method=method)
    results = backend.write_id_files(prepared, kin, result, out=out, quiet=quiet)
    t0, t1 = results["time_range_s"]
    summary = {"n_frames": results["n_frames"], "duration_s": t1 - t0, "methods": method, "residual_method": method,
               "max_residual_force_N": results["residual_peak"]["force_N"],
               "max_residual_moment_Nm": results["residual_peak"]["moment_Nm"]}
    return PipelineResult(success=True, message=result.message, results=results, summary=summary,
                          results_path=out / "results.json")


def _check_divergence(runs: dict, cfg: PipelineConfig, /, *, source: str) -> None:
    """With ``tracking.fail_on_divergence``, a run that did not complete is an error naming drive, time and where."""
    if not cfg.tracking.fail_on_divergence:
        return
    bad = [r for r in runs.values() if not r.completed]
    if bad:
        parts = []
        for r in bad:
            where = r.diagnostics.get("diverged_coordinate") or "unknown coordinate"
            when = f"t = {r.diverged_at_s:.4g} s" if r.diverged_at_s is not None else r.message
            parts.append(f"drive {r.drive!r} diverged at {when} ({where}; threshold "
                         f"{cfg.tracking.divergence_threshold_rad:g} rad)")
        raise SimulationDivergedError(
            f"{source}: tracking did not complete: " + "; ".join(parts)
            + ". Use a feedback drive (pd, ctc), a smaller tracking.dt_s, or set tracking.fail_on_divergence = false "
            "to report divergence without failing")


def write_outputs(state: PipelineState, /, *, out: Path, quiet: bool = True) -> PipelineResult:
    """Stage 5: ``results.json`` (always) and ``report.html`` (when ``report.enabled``).

    Parameters
    ----------
    state : PipelineState
        What the stages produced.
    out : Path, keyword-only
        Output directory (created).
    quiet : bool, keyword-only
        No progress output.

    Returns
    -------
    PipelineResult
        ``success`` is False when a method did not run (its entry in results.json says why), when no method ran, or
        when a task check failed under ``trial.task_checks = "fail"`` (:func:`list_failures`); ``message`` gives
        the reasons on one line.
    """
    from biodyn.report.pipeline_report import build_results, write_pipeline_report

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    results, summary = build_results(state, version=__version__)
    results_path = out / "results.json"
    write_json(results_path, results)
    report_path = None
    if state.cfg.report.enabled:
        report_path = write_pipeline_report(out / "report.html", state, results=results)
    status(f"wrote {results_path}" + (f" and {report_path}" if report_path else ""), quiet=quiet)
    failed = list_failures(state)
    msg = "all stages ran" if not failed else "not a success: " + "; ".join(failed)
    return PipelineResult(success=not failed, message=" ".join(msg.split()), results=results, summary=summary,
                          results_path=results_path, report_path=report_path)
