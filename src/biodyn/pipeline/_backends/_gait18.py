"""Pipeline back end of the 3D 18-segment, 57-DOF gait model (``model.kind = "gait18"``).

The stages call the 3D stages of :mod:`biodyn.pipeline._id`, the same functions as ``biodyn id``:

* the model — :func:`~biodyn.pipeline.load_model` (``18seg``, scaled from the subject's height and mass, marker set
  calibrated on ``model.static`` when given);
* preparation — :func:`~biodyn.pipeline.read_id_inputs` (lab vertical, markers and plates in the model's axes)
  and :func:`~biodyn.pipeline.choose_id_window`, plates resampled at the analysed instants after a
  ``filter.force_cutoff_hz`` low-pass;
* inverse kinematics — :func:`~biodyn.pipeline.compute_id_kinematics` on the prepared markers (global IK,
  coordinate smoothing at ``filter.marker_cutoff_hz``);
* inverse dynamics — :func:`~biodyn.pipeline.compute_id_dynamics` with ``top-down``, ``bottom-up`` and
  ``optimal`` on those kinematics (plates assigned to the feet);
* tracking — :func:`biodyn.pipeline.track_motion` (:func:`biodyn.simulation.run_tracking`) on the same Pinocchio
  engine.

Residuals are the pelvis (root) residual wrench in ground about the pelvis origin, as OpenSim's residual actuators:
for bottom-up and optimal the base rows of the inverse dynamics with the plates applied; for top-down (no plate
used) the wrench the kinematics need minus the measured one. The report shows the sagittal (``rz``) components of
hips, knees and ankles; results.json has those, and the residuals and tracking of the whole model.
"""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from biodyn.errors import BiodynWarning, ConfigError, DataGapError, UnknownMarkerError
from biodyn.io._toml import toml_value
from biodyn.models.markersets import BUILTIN_MARKERSETS, load_markerset
from biodyn.pipeline._config import PipelineConfig, check_track_layout_keys
from biodyn.pipeline._id_dynamics import DEFAULT_FORCE_RESOLUTION_N, compute_id_dynamics, grf_filter_record
from biodyn.pipeline._id_kinematics import IdKinematics, analysis_instants, choose_id_window, compute_id_kinematics
from biodyn.pipeline._id_models import load_model
from biodyn.pipeline._id_read import _read_markers, read_id_inputs, resample_wrenches
from biodyn.pipeline._id_setup import id_layout_files
from biodyn.pipeline._id_subject import trial_model_arguments
from biodyn.pipeline._id_write import print_id_summary, write_id_files
from biodyn.pipeline._stages import Kinematics, MethodResult, PreparedTrial, RawTrial
from biodyn.progress import progress_bar, status
from biodyn.results import write_json
from biodyn.timeseries import TimeSeries
from biodyn.trial import Wrench

# Other subpackages that one branch or stage alone needs are imported in it: `biodyn id` and `biodyn run` load only
# the modules their trial uses.

if TYPE_CHECKING:
    from biodyn.simulation.tracking import TrackingRun

__all__ = ["Gait18Backend", "build_backend", "check_ik_markers", "check_ik_frames", "find_undetermined_segments",
           "DISPLAY_COORDINATES"]

#: Coordinates shown in the report (flexion/extension about the segment z axes).
DISPLAY_COORDINATES = ("hip_r_rz", "knee_r_rz", "ankle_r_rz", "hip_l_rz", "knee_l_rz", "ankle_l_rz")
_METHOD = {"top_down": "top-down", "bottom_up": "bottom-up", "optimal": "optimal", "corrected": "corrected"}

#: The set-up keys this back end reads, by section (:func:`biodyn.pipeline.check_backend_config` refuses any other
#: key set away from its default).
CONFIG_KEYS = {
    "trial": ("markers", "forces", "time_start_s", "time_end_s", "coordinates", "external_loads", "reference"),
    "subject": ("name", "mass_kg", "height_m"),
    "model": ("kind", "static", "markerset", "engine", "segment_lengths"),
    "filter": ("marker_cutoff_hz", "force_cutoff_hz", "coordinate_filter", "smoothing", "rate_hz", "force_filter"),
    "inverse_dynamics": ("methods", "force_resolution_n", "moment_resolution_nm", "uncertainty"),
    "tracking": ("enabled", "drives", "dt_s", "pd_kp", "pd_kd", "pd_coordinates", "ctc_gain",
                 "divergence_threshold_rad", "fail_on_divergence", "integrator", "knot_spacing_s",
                 "reference_kind", "tune_pd_runs", "contact_model", "belt"),
    "report": ("enabled", "title"),
    "clinical": ("conventions", "moment_frame", "inertia", "flat_foot"),
    "output": ("layout", "gen_force_file"),
}
_UNITS = "the 3D stages read the unit the marker file declares (TRC units, C3D POINT:UNITS)"
#: Why the keys this back end does not read are not read (the error of a set-up that sets one).
UNUSED_KEYS = {
    "trial.length_unit": _UNITS,
    "trial.angle_unit": "no angles are read from a file: the coordinates come from the IK",
    "trial.vertical_axis": "it detects the lab's vertical from the markers and the plates (biodyn id's detect_lab_up)",
    "trial.max_gap_frames": "the IK fits the markers visible in each frame; frames with fewer than 3 are refused",
    "trial.truth": "there is no known-truth comparison for the 3D model",
    "trial.task_checks": "the standing-task checks are the planar model's",
    "model.marker_names": "the 18-segment model reads the markers of model.markerset",
    "model.file": "the 18-segment model is built in, scaled from the subject (model.kind = 'osim' reads an .osim "
                  "file)",
    "filter.order": "the coordinates are smoothed by a 4th-order zero-lag Butterworth low-pass at "
                    "filter.marker_cutoff_hz, the plates likewise at filter.force_cutoff_hz",
    "inverse_dynamics.force_rows": "the optimal method weights all six plate-wrench components (ISO GUM)",
    "inverse_dynamics.angle_resolution_deg": "the optimal method's coordinate weights come from the IK residual "
                                             "covariance",
    "inverse_dynamics.marker_resolution_m": "no Monte-Carlo bands are computed for the 3D model",
    "inverse_dynamics.band_draws": "no Monte-Carlo bands are computed for the 3D model (the optimal method's GUM "
                                   "covariance is reported instead)",
    "inverse_dynamics.seed": "no Monte-Carlo bands are computed for the 3D model",
    "trial.couplers": "the built-in model has no coupled coordinates",
    "trial.speeds": "the built-in model's speeds are the derivatives of the smoothed coordinates",
    "model.ik_setup": "OpenSim's IK tool runs for an .osim model only; the built-in model's IK weights every marker "
                      "of its marker set",
}
#: The keys only ``output.layout = "id"`` reads (``biodyn id``'s options), with why the ``run`` layout does not.
_ID_LAYOUT_ONLY = {
    "trial.coordinates": "the run layout's inverse kinematics fits trial.markers",
    "filter.coordinate_filter": "the run layout smooths the coordinates by a Butterworth low-pass",
    "filter.smoothing": "the run layout smooths the coordinates by a Butterworth low-pass",
    "filter.rate_hz": "the run layout analyses the marker frames",
    "filter.force_filter": "the run layout low-passes the plates at filter.force_cutoff_hz",
}
def force_resolution(cfg, /) -> tuple:
    """The plate force resolution (E_x, E_y, E_z) [N] of a gait18 set-up (``inverse_dynamics.force_resolution_n``).

    Its default [1, 3] stands for ``biodyn id``'s (1, 3, 1), Cahouët et al. 2002 §2.3.1.
    """
    r = [float(x) for x in cfg.inverse_dynamics.force_resolution_n]
    return DEFAULT_FORCE_RESOLUTION_N if r == [1.0, 3.0] else tuple(r)


def check_config(cfg, /, *, source: str = "set-up") -> None:
    """The gait18 back end's value checks: a three-component force resolution (or the default); the id layout's keys.

    Parameters
    ----------
    cfg : PipelineConfig
    source : str, keyword-only
        The set-up file, for the message.

    Raises
    ------
    ConfigError
    """
    r = cfg.inverse_dynamics.force_resolution_n
    if len(r) != 3 and [float(x) for x in r] != [1.0, 3.0]:
        raise ConfigError(f"{source}: inverse_dynamics.force_resolution_n = {r} has {len(r)} components; model.kind "
                          "= 'gait18' takes the plate force resolution along the model's three axes: give [E_x, "
                          "E_y, E_z] [N], y up (e.g. [1.0, 3.0, 1.0])")
    check_track_layout_keys(cfg, kind="gait18", source=source)
    check_id_layout_keys(cfg, _ID_LAYOUT_ONLY, kind="gait18", source=source)


def check_id_layout_keys(cfg, keys: dict, /, *, kind: str, source: str) -> None:
    """Refuse a key of ``keys`` (``section.key`` -> why) set away from its default in the ``run`` layout.

    Raises
    ------
    ConfigError
        Naming the key, its value, the back end and why, and the fix (``output.layout = 'id'`` or remove it).
    """
    if cfg.output.layout == "id":
        return
    default = PipelineConfig()
    for key, why in keys.items():
        sec, name = key.split(".")
        value = getattr(getattr(cfg, sec), name)
        if value != getattr(getattr(default, sec), name):
            raise ConfigError(f"{source}: {key} = {toml_value(value)} is not read by the model.kind = {kind!r} back "
                              f"end with output.layout = 'run' ({why}); remove {key} (or set output.layout = 'id', "
                              "biodyn id's stages and files)")


def check_ik_markers(ik, labels, /, *, markerset: str, source: str) -> None:
    """Refuse an inverse kinematics that fitted no marker (every angle would be the neutral pose, 0).

    Parameters
    ----------
    ik : biodyn.kinematics.ik.IKResult or None
        The IK of the run (``None``: no marker IK was solved).
    labels : sequence of str
        Marker labels of the trial file.
    markerset : str, keyword-only
        ``model.markerset`` of the set-up (a built-in name or a TOML file).
    source : str, keyword-only
        The trial, for the message.

    Raises
    ------
    UnknownMarkerError
        No label of the file is in the marker set: names the set, the labels found, the labels the set expects, and
        the built-in set that shares most labels with the file (``model.markerset`` to try).
    """

    def listed(names, n):
        return ", ".join(names[:n]) + (f" and {len(names) - n} more" if len(names) > n else "") if names else "(none)"

    if ik is not None and len(ik.marker_names) > 0:
        return
    labels = list(labels)
    expected = list(load_markerset(markerset).names)  # the set was loaded with the model: it reads
    shared = {name: len(set(load_markerset(name).names) & set(labels)) for name in BUILTIN_MARKERSETS}
    best = max(shared, key=lambda name: shared[name])
    hint = (f"the built-in set {best!r} has {shared[best]} of its markers in the file: set model.markerset = "
            f"{best!r}" if shared[best] and best != markerset else
            "no built-in set matches these labels: write a marker-set TOML for them and name it in model.markerset")
    raise UnknownMarkerError(
        f"{source}: no marker of the marker set {markerset!r} (model.markerset) is in the file, so the inverse "
        f"kinematics has nothing to fit (every joint angle would be 0). Labels in the file: {listed(labels, 20)}. "
        f"The set expects: {listed(expected, 12)}. Fix: {hint}")


def check_ik_frames(ik, time, /, *, source: str, min_markers: int = 3) -> None:
    """Refuse analysed frames where the IK had fewer than ``min_markers`` markers (it keeps the previous pose there).

    Parameters
    ----------
    ik : biodyn.kinematics.ik.IKResult or None
        The IK of the run (``marker_errors`` NaN where a marker is missing); None: nothing to check.
    time : (N,) ndarray
        The analysed instants [s] (the IK may span a padded window around them).
    source : str, keyword-only
        The trial, for the message.
    min_markers : int, keyword-only
        Markers a frame needs (:func:`biodyn.kinematics.ik.solve_ik`'s ``min_markers``).

    Raises
    ------
    DataGapError
        Naming the span and count of such frames and the window where the markers are visible, as the set-up keys
        ``trial.time_start_s`` / ``trial.time_end_s`` to give.
    """
    if ik is None or ik.coordinates is None or not len(ik.marker_names):
        return
    t_ik = np.asarray(ik.coordinates.time, dtype=float)
    visible = np.isfinite(np.asarray(ik.marker_errors, dtype=float)).sum(axis=1) >= min_markers
    time = np.asarray(time, dtype=float)
    half = 0.5 * float(np.median(np.diff(t_ik))) if t_ik.size > 1 else 0.0
    inside = (t_ik >= time[0] - half) & (t_ik <= time[-1] + half)
    bad = inside & ~visible
    if not bad.any():
        return
    from biodyn.signal.gaps import _runs

    runs = list(_runs(bad))
    spans = ", ".join(f"{t_ik[a]:.4g}–{t_ik[b]:.4g}" for a, b in runs[:4]) + (" ..." if len(runs) > 4 else "")
    seen = list(_runs(visible))
    if seen:
        a, b = max(seen, key=lambda r: r[1] - r[0])
        fix = (f"the longest span with the markers visible is t = {t_ik[a]:.4g}–{t_ik[b]:.4g} s: set "
               f"trial.time_start_s = {t_ik[a]:.4g} and trial.time_end_s = {t_ik[b]:.4g}")
    else:
        fix = "no frame has enough markers: check model.markerset"
    raise DataGapError(
        f"{source}: {int(bad.sum())} of the {int(inside.sum())} analysed frames (t = {spans} s) have "
        f"fewer than {min_markers} markers of the set, where the inverse kinematics only repeats the previous pose; "
        f"{fix}")


def find_undetermined_segments(markerset, markers, /, *, root: str = "pelvis") -> dict:
    """Segments of the marker set that the trial's markers leave under-determined.

    A segment is under-determined when the file has fewer of the set's markers on it (a label with at least one
    finite sample) than it needs: three points fix a rigid body, so the ``root`` needs ``min(3, n)`` of the ``n``
    markers the set puts on it and every other segment ``min(2, n)`` (its proximal joint centre is the third point);
    a set that gives a segment fewer markers (a forefoot, a hand) is taken as designed.

    Parameters
    ----------
    markerset : biodyn.models.markersets.MarkerSet
        The (calibrated) set of the model.
    markers : TimeSeries
        The trial's markers ``(N, M, 3)``, labels = file labels.
    root : str, keyword-only
        The model's root segment (the 18-segment model's ``pelvis``).

    Returns
    -------
    dict
        Segment -> ``{"expected": [set labels], "found": [those in the file]}``, in the set's order.
    """
    values = np.asarray(markers.values, dtype=float)
    present = {lab for j, lab in enumerate(markers.labels) if np.isfinite(values[:, j]).all(axis=-1).any()}
    by_segment: dict = {}
    for name, seg in zip(markerset.names, markerset.segments):
        by_segment.setdefault(seg, []).append(name)
    out = {}
    for seg, names in by_segment.items():
        found = [n for n in names if n in present]
        if len(found) < min(3 if seg == root else 2, len(names)):
            out[seg] = {"expected": names, "found": found}
    return out


class Gait18Backend:
    """The 18-segment model's stages for :func:`biodyn.pipeline.run_pipeline` (see the module docstring).

    Each stage works on what it is given: :meth:`prepare_trial` turns the raw trial into the model's axes, chooses
    the window and resamples the plates; :meth:`inverse_kinematics` solves the IK on the prepared trial's markers;
    :meth:`inverse_dynamics` and :meth:`track` run on the kinematics it returned.

    Parameters
    ----------
    cfg : PipelineConfig
    """

    plate_labels = ("Fx", "Fy", "Fz")
    plate_units = ("N", "N", "N")
    residual_force_labels = ("Fx", "Fy", "Fz")
    residual_moment_labels = ("Mx", "My", "Mz")
    kinematics_caption = ("Flexion/extension (rz tangent components from the neutral pose) of hips, knees and ankles "
                          "from the global inverse kinematics of the 18-segment model.")
    ground_reaction_caption = "Total ground-reaction force (sum of the plates, ground frame)"
    #: Monte-Carlo bands would repeat the 3D IK per draw; the optimal method's GUM covariance is reported instead.
    supports_bands = False

    def check_task(self, trial: PreparedTrial, /) -> dict:
        """No task check: any gait-lab trial with markers and plates is this model's task (empty record)."""
        return {}

    def __init__(self, cfg: PipelineConfig, /):
        self.cfg = cfg
        self.id_layout = cfg.output.layout == "id"
        static = cfg.resolve(cfg.model.static) if cfg.model.static else None
        trial: dict = {}
        if cfg.model.segment_lengths == "trial":  # biodyn id's model: the motion trial's lengths and vertical
            files = id_layout_files(cfg)
            trial = trial_model_arguments(files["markers"], files["grf"] or files["markers"],
                                          external_loads=files["external_loads"])
        self.loaded = load_model("18seg", engine=None if cfg.model.engine == "auto" else cfg.model.engine,
                                 height_m=cfg.subject.height_m, mass_kg=cfg.subject.mass_kg, static=static,
                                 markerset=cfg.model.markerset, **trial)
        self.engine = self.loaded.engine
        self.coordinate_names = DISPLAY_COORDINATES
        self.joint_names = DISPLAY_COORDINATES
        self.marker_names = ()

    # ---------------------------------------------------------------- stages 1-2
    def read_trial(self, cfg: PipelineConfig, /) -> RawTrial:
        """Markers (TRC/C3D) as read by the 3D stages; the plates are read by :meth:`prepare_trial`."""
        if self.id_layout:
            return _id_layout_raw(cfg)
        if not cfg.trial.markers:
            raise ConfigError("trial.markers is empty: name the marker file (.trc or .c3d)")
        path = cfg.resolve(cfg.trial.markers)
        if not cfg.trial.forces and path.suffix.lower() == ".trc":
            from biodyn.pipeline._stages import _no_force_data

            raise _no_force_data(path)
        forces = cfg.resolve(cfg.trial.forces) if cfg.trial.forces else path
        return RawTrial(markers=_read_markers(path), source=path.name
                        + (f" + {forces.name}" if forces != path else ""), files={"markers": str(path),
                                                                                   "forces": str(forces)})

    def prepare_trial(self, raw: RawTrial, cfg: PipelineConfig, /, *, quiet: bool = True) -> PreparedTrial:
        """The trial in the model's axes on its analysis instants, with the plates as labelled wrenches.

        Reads the ground reactions of ``raw.files["forces"]``, detects the lab's vertical and turns markers and
        wrenches into the model's axes (y up) (:func:`~biodyn.pipeline.read_id_inputs`); chooses the marker set
        and the window (``trial.time_start_s`` / ``trial.time_end_s``, else the frames where every foot is in
        swing or on a live plate, :func:`~biodyn.pipeline.choose_id_window`); resamples the plates at the
        marker instants of the window after a ``filter.force_cutoff_hz`` low-pass. ``wrenches``: the plates'
        wrenches at the COP, in ground (``applied_to`` assigned to a foot by the dynamics stage).
        """
        if self.id_layout:
            return _id_layout_prepared(self.loaded, raw)
        t0, t1 = cfg.trial.time_start_s, cfg.trial.time_end_s
        window = None if not (np.isfinite(t0) or np.isfinite(t1)) else (t0, t1)
        inputs = read_id_inputs(self.loaded, grf=raw.files["forces"], markers=raw.markers,
                                external_loads=cfg.path(cfg.trial.external_loads))
        inputs, contact, window = choose_id_window(inputs, time_range=window)
        undetermined = find_undetermined_segments(inputs.model.markerset, raw.markers)
        if undetermined:
            import warnings

            unknown = [lab for lab in raw.markers.labels if lab not in inputs.model.markerset]
            parts = "; ".join(f"{seg} (found {', '.join(v['found']) or 'none'} of {', '.join(v['expected'])})"
                              for seg, v in undetermined.items())
            warnings.warn(f"{raw.source}: the markers leave segment(s) under-determined, their pose set by the "
                          f"neighbouring segments and the joint prior only: {parts}. Labels in the file the set "
                          f"({cfg.model.markerset}) does not know: {', '.join(unknown[:20]) or '(none)'}"
                          f"{' ...' if len(unknown) > 20 else ''}. Rename them or map them in a marker-set TOML "
                          "(model.markerset)", BiodynWarning, stacklevel=2)
        assert inputs.markers is not None  # read_id_inputs returns raw.markers in the model axes
        t = analysis_instants(inputs.markers, window)
        wrenches = resample_wrenches(inputs.wrenches, t, cutoff_hz=cfg.filter.force_cutoff_hz, source=inputs.grf)
        # the model's body names, to tell wrenches already applied to a body
        bodies = set(self.engine.body_names)
        assignment = ("ExternalLoads applied_to" if wrenches and all(w.applied_to in bodies for w in wrenches)
                      else "automatic from COP and foot positions")
        notes = [f"plates assigned to the feet: {assignment}"]
        if inputs.rotation is not None:
            notes.append("lab axes rotated into the model's (y up)")
        return PreparedTrial(time=t, markers=inputs.markers, available_rows=self.plate_labels,
                             missing_rows={}, fs_hz=float((t.size - 1) / (t[-1] - t[0])), notes=notes, truth={},
                             wrenches=tuple(wrenches),
                             backend_data={"inputs": inputs, "contact": contact, "window": window,
                                           "undetermined_segments": undetermined, "source": raw.source,
                                           "labels": tuple(raw.markers.labels)})

    def measured_ground_reaction(self, trial: PreparedTrial, /) -> np.ndarray:
        """The plates' total force (N, 3) [N] in ground (sum of ``trial.wrenches``; zero without plates)."""
        return (np.asarray(sum(np.asarray(w.force, dtype=float) for w in trial.wrenches)) if trial.wrenches
                else np.zeros((trial.time.size, 3)))

    # ---------------------------------------------------------------- stage 3
    def _display_index(self):
        names = list(self.engine.coordinate_names)
        return [names.index(c) for c in DISPLAY_COORDINATES]

    def inverse_kinematics(self, trial: PreparedTrial, /, *, quiet: bool = True) -> Kinematics:
        """Global IK of the prepared trial's markers and coordinate smoothing at ``filter.marker_cutoff_hz``.

        Returns
        -------
        Kinematics
            ``q``: display angles (N, 6) [rad], the ``rz`` tangent components from the neutral pose;
            ``model_kinematics``: the full :class:`~biodyn.pipeline.IdKinematics` (q (N, nq), v, a (N, nv));
            ``diagnostics``: marker RMS errors, filters, segments the markers leave under-determined.

        Raises
        ------
        UnknownMarkerError
            No marker of the set in the file (:func:`check_ik_markers`).
        DataGapError
            Analysed frames with fewer than three markers (:func:`check_ik_frames`).
        """
        import time

        data = trial.backend_data
        if "inputs" not in data:
            raise ConfigError("the gait18 inverse kinematics takes a trial prepared by the gait18 back end "
                              "(Gait18Backend.prepare_trial); this one was not")
        if self.id_layout:
            f = self.cfg.filter
            kin = compute_id_kinematics(data["inputs"], filter_method=f.coordinate_filter,
                                        cutoff_hz=f.marker_cutoff_hz, rate_hz=f.rate_hz or None,
                                        time_range=data["time_range"], smoothing=f.smoothing, quiet=quiet)
            return Kinematics(kin.q, {}, model_kinematics=kin)
        source = data["source"]
        status(f"inverse kinematics on the 18-segment model: {trial.markers.n_samples} marker frames ...", quiet=quiet)
        t_start = time.perf_counter()
        inputs = replace(data["inputs"], markers=trial.markers)
        kin = compute_id_kinematics(inputs, filter_method="butterworth", cutoff_hz=self.cfg.filter.marker_cutoff_hz,
                                    time_range=data["window"], window=data["contact"], quiet=quiet)
        check_ik_markers(kin.ik, data["labels"], markerset=self.cfg.model.markerset, source=source)
        check_ik_frames(kin.ik, kin.time, source=source)
        if kin.time.shape != trial.time.shape or not np.allclose(kin.time, trial.time, rtol=0, atol=1e-9):
            raise ConfigError(f"{source}: the inverse kinematics gave {kin.time.size} instants, the prepared trial "
                              f"has {trial.time.size}: prepare the trial again (Gait18Backend.prepare_trial) after "
                              "changing its markers' time axis")
        status(f"inverse kinematics done in {time.perf_counter() - t_start:.1f} s", quiet=quiet)
        q0 = self.engine.neutral()
        idx = self._display_index()
        disp = np.array([self.engine.difference(q0, qk)[idx]
                         for qk in progress_bar(kin.q, description="inverse kinematics (angles)", quiet=quiet)])
        ik = kin.ik
        diag = {"marker_rms_m": float(ik.rms_m) if ik is not None else None,
                "marker_max_m": float(ik.max_m) if ik is not None else None,
                "marker_rms_per_marker_m": dict(zip(ik.marker_names, np.asarray(ik.marker_rms_m).tolist()))
                if ik is not None else {},
                "n_coordinates": int(self.engine.nv),
                "filters": dict(kin.filters, grf=grf_filter_record(self.cfg.filter.force_cutoff_hz)),
                "undetermined_segments": data.get("undetermined_segments", {})}
        return Kinematics(disp, diag, model_kinematics=kin, notes=[f"coordinates: {kin.filters.get('coordinates')}"])

    @staticmethod
    def _model_kinematics(kinematics):
        mk = getattr(kinematics, "model_kinematics", None)
        if not isinstance(mk, IdKinematics):
            raise ConfigError("the gait18 inverse dynamics and tracking take the Kinematics returned by "
                              "Gait18Backend.inverse_kinematics (it carries the 57-DOF configuration); got "
                              f"{type(kinematics).__name__}")
        return mk

    def inverse_dynamics(self, trial: PreparedTrial, kinematics: Kinematics, /, *, method: str) -> MethodResult:
        """Generalized forces of the display coordinates and the pelvis residual wrench (ground, pelvis origin).

        ``method`` ``top_down`` applies no plate: its residual is the wrench the kinematics need minus the
        measured one; ``bottom_up`` and ``optimal`` apply ``trial.wrenches`` (assigned to the feet) and their
        residual is the base rows of the inverse dynamics.
        """
        mk = self._model_kinematics(kinematics)
        idc = self.cfg.inverse_dynamics
        run = compute_id_dynamics(
            mk, method=_METHOD[method], wrenches=None if self.id_layout else trial.wrenches,
            grf_cutoff_hz=grf_cutoff_hz(self.cfg), force_resolution_N=force_resolution(self.cfg),
            moment_resolution_Nm=idc.moment_resolution_nm, uncertainty=idc.uncertainty)
        if self.id_layout:  # biodyn id's files hold the whole run
            return MethodResult(success=True, message=run.message, model_run=run)
        idr = run.inverse_dynamics
        base = self.engine.base_body  # the residual is taken about the base body's origin (the pelvis), in ground
        origin = self.engine.body_positions_batch(run.q, [base])[base]
        # the measured wrench as applied: the plates assigned to the feet (zero where a plate is unloaded)
        measured_f = (np.asarray(sum(np.asarray(w.force, dtype=float) for w in run.wrenches)) if run.wrenches
                      else np.zeros((trial.time.size, 3)))
        measured_m = sum(np.asarray(w.moment) + np.cross(np.asarray(w.point) - origin, np.asarray(w.force))
                         for w in run.wrenches) if run.wrenches else np.zeros_like(measured_f)
        rf, rm = np.asarray(idr.residual_force_ground), np.asarray(idr.residual_moment_ground)
        if method == "top_down":  # no plate applied: the residual is the external wrench the motion needs
            predicted = rf
            rf, rm = rf - measured_f, rm - measured_m
        else:
            predicted = measured_f + rf
        residual = Wrench(run.time, rf, rm, origin, applied_to="pelvis", expressed_in="ground",
                          point_expressed_in="ground", name="pelvis residual")
        return MethodResult(success=True, message=run.message, diagnostics={"n_frames": int(run.time.size)},
                            moments=np.asarray(idr.tau)[:, self._display_index()], ground_reaction=predicted,
                            residual_force=rf, residual_moment=rm, accelerations=np.asarray(run.a),
                            residual_wrench=residual, measured_ground_reaction=measured_f, model_run=run)

    def write_id_files(self, trial: PreparedTrial, kinematics: Kinematics, result: MethodResult, /, *, out,
                       quiet: bool = True) -> dict:
        """``output.layout = "id"``: biodyn id's files of ``result`` in ``out``.

        With a ``.c3d`` ``trial.markers``, also the Plug-in Gait joint angles, moments and powers
        (:mod:`biodyn.pipeline._clinical`).

        Returns
        -------
        dict
            The results, as written to ``OUT/results.json``.
        """
        cfg = self.cfg
        res = write_id_files(result.model_run, cfg, out)
        markers = cfg.path(cfg.trial.markers)
        if markers is not None and markers.lower().endswith(".c3d"):
            from biodyn.pipeline._clinical import write_clinical_outputs  # a .trc trial loads no clinical module

            out = Path(out)
            c = cfg.clinical
            options: dict = {k: v for k, v in (("conventions", c.conventions), ("moment_frame", c.moment_frame),
                                               ("inertia", c.inertia)) if v}
            if c.flat_foot != "auto":
                options["flat_foot"] = c.flat_foot == "on"
            res["clinical_gait"] = write_clinical_outputs(markers, out, static=cfg.path(cfg.model.static), **options)
            res["files"] = sorted(p.name for p in out.iterdir() if p.name != "results.json") + ["results.json"]
            write_json(out / "results.json", res)
            if not quiet:
                cgr = res["clinical_gait"]
                print(f"  Plug-in Gait joint angles/moments/powers ({cgr['model']}, {cgr['conventions']} conventions, "
                      f"moments in the {cgr['moment_frame']} frame): {', '.join(cgr['files'])}" if cgr["computed"]
                      else f"  no Plug-in Gait joint angles/moments/powers: {cgr['why']}")
        if not quiet:
            print_id_summary(res, result.model_run, out)
        return res

    # ---------------------------------------------------------------- stage 4
    def track(self, trial: PreparedTrial, kinematics: Kinematics, /, *, drive: str) -> TrackingRun:
        """Tracking of the IK configurations on the 18-segment engine; errors of the display coordinates."""
        mk = self._model_kinematics(kinematics)
        from biodyn.pipeline._tracking import track_motion  # loads the simulation package

        res = track_motion(self.engine, mk.time, mk.q, drive=drive, cfg=self.cfg.tracking, default_pd="segment")
        err = res.error
        assert err is not None  # track_motion records the coordinate error of every run
        full = {"max_abs_error_translation_m": float(np.max(np.abs(err[:, :3]))) if err.size else None,
                "max_abs_error_rotation_rad": float(np.max(np.abs(err[:, 3:]))) if err.size else None}
        return replace(res, error=err[:, self._display_index()], diagnostics={**res.diagnostics, **full})


def grf_cutoff_hz(cfg, /) -> float | None:
    """The plates' low-pass cut-off [Hz] of a 3D set-up (None for ``filter.force_filter = "none"``)."""
    return None if cfg.filter.force_filter == "none" else cfg.filter.force_cutoff_hz


def _id_layout_raw(cfg, /) -> RawTrial:
    """Stage 1 of ``output.layout = "id"``: the files, read by :func:`~biodyn.pipeline.read_id_inputs`."""
    files = id_layout_files(cfg)
    names = [Path(files[k]).name for k in ("markers", "coordinates", "grf") if files[k]]
    return RawTrial(markers=TimeSeries(np.zeros(0), np.zeros((0, 0, 3))), source=" + ".join(dict.fromkeys(names)),
                    files=files)


def _id_layout_prepared(loaded, raw: RawTrial, /) -> PreparedTrial:
    """Stage 2 of ``output.layout = "id"``: :func:`~biodyn.pipeline.read_id_inputs`, the model's axes.

    The window and the plates' resampling are the kinematics' and the dynamics' (as ``biodyn id``).
    """
    f = raw.files
    inputs = read_id_inputs(loaded, grf=f["grf"], markers=f["markers"], coordinates=f["coordinates"],
                            external_loads=f["external_loads"])
    return PreparedTrial(time=np.zeros(0), markers=raw.markers, available_rows=("Fx", "Fy", "Fz"), missing_rows={},
                         fs_hz=float("nan"), wrenches=tuple(inputs.wrenches),
                         backend_data={"inputs": inputs, "time_range": f["time_range"], "source": raw.source})


def build_backend(cfg: PipelineConfig, /) -> Gait18Backend:
    """The 18-segment back end for ``cfg`` (called by :func:`biodyn.pipeline.get_backend`)."""
    return Gait18Backend(cfg)
