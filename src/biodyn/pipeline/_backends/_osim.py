"""Pipeline back end of any OpenSim model (``model.kind = "osim"``, ``model.file = "model.osim"``).

The stages call the 3D stages of :mod:`biodyn.pipeline._id` on the OpenSim engine, the path of
``biodyn id --model X.osim --markers M.trc --grf G.mot``:

* the model — :func:`~biodyn.pipeline.load_model` of ``model.file`` (:class:`~biodyn.engines.OpenSimEngine`: the
  model's own bodies, masses and coordinates, no scaling);
* preparation — :func:`~biodyn.pipeline.read_id_inputs` (markers and plates taken in the model's ground, as
  OpenSim does), the analysed instants the marker frames of ``trial.time_start_s`` .. ``trial.time_end_s``, the plates
  resampled there after a ``filter.force_cutoff_hz`` low-pass;
* inverse kinematics — :func:`~biodyn.pipeline.compute_id_kinematics`: OpenSim's IK tool on the marker file
  (the model's markers, default weights), then OpenSim's ID processing of the coordinates (its low-pass at
  ``filter.marker_cutoff_hz``);
* inverse dynamics — :func:`~biodyn.pipeline.compute_id_dynamics` with ``top-down``, ``bottom-up`` and
  ``optimal`` (plates assigned to the feet by their COP);
* tracking — :func:`biodyn.pipeline.track_motion` on the same OpenSim engine (PD gains on the joint coordinates).

Residuals are the base body's (pelvis') residual wrench in ground about its origin, as for ``gait18``: the world
wrench ``f_O`` on the base body whose generalized forces are the base rows of the inverse dynamics
(``J_bᵀ f_O = tau_base``, :meth:`~biodyn.engines.Engine.base_wrench_batch`), its moment moved from the ground
origin to the body origin; for top-down (no plate applied) the wrench the kinematics need minus the measured one.
The report shows the hip, knee and ankle flexion coordinates (``hip_flexion_r``, ``knee_angle_r``,
``ankle_angle_r`` and left) when the model has them, else every rotational coordinate off the base.
"""
from __future__ import annotations

import tempfile
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from biodyn.errors import ConfigError
from biodyn.pipeline._backends._gait18 import _id_layout_prepared, _id_layout_raw, check_id_layout_keys, grf_cutoff_hz
from biodyn.pipeline._config import PipelineConfig, check_track_layout_keys
from biodyn.pipeline._id_dynamics import DEFAULT_FORCE_RESOLUTION_N, compute_id_dynamics, grf_filter_record
from biodyn.pipeline._id_kinematics import IdKinematics, compute_id_kinematics
from biodyn.pipeline._id_models import load_model
from biodyn.pipeline._id_read import _in_window, _read_markers, analysis_window, read_id_inputs, resample_wrenches
from biodyn.pipeline._id_write import print_id_summary, write_id_files
from biodyn.pipeline._stages import Kinematics, MethodResult, PreparedTrial, RawTrial, _no_force_data
from biodyn.progress import status
from biodyn.signal.opensim_processing import process_coordinates_like_opensim_id
from biodyn.trial import Wrench

if TYPE_CHECKING:
    from biodyn.simulation.tracking import TrackingRun

__all__ = ["OsimBackend", "build_backend", "display_coordinates", "FLEXION_COORDINATES"]

#: The coordinates shown in the report when the model has them (OpenSim's gait models' names).
FLEXION_COORDINATES = ("hip_flexion_r", "knee_angle_r", "ankle_angle_r", "hip_flexion_l", "knee_angle_l",
                       "ankle_angle_l")
_METHOD = {"top_down": "top-down", "bottom_up": "bottom-up", "optimal": "optimal", "corrected": "corrected"}

#: The set-up keys this back end reads, by section (:func:`biodyn.pipeline.check_backend_config` refuses any other
#: key set away from its default).
CONFIG_KEYS = {
    "trial": ("markers", "forces", "time_start_s", "time_end_s", "coordinates", "external_loads", "reference",
              "angle_unit", "couplers", "speeds"),
    "subject": ("name", "mass_kg"),
    "model": ("kind", "file", "engine", "ik_setup"),
    "filter": ("marker_cutoff_hz", "force_cutoff_hz", "coordinate_filter", "force_filter"),
    "inverse_dynamics": ("methods", "force_resolution_n", "moment_resolution_nm", "uncertainty"),
    "tracking": ("enabled", "drives", "dt_s", "pd_kp", "pd_kd", "pd_coordinates", "ctc_gain",
                 "divergence_threshold_rad", "fail_on_divergence", "integrator", "knot_spacing_s",
                 "reference_kind", "tune_pd_runs"),
    "report": ("enabled", "title"),
    "output": ("layout", "gen_force_file"),
}
_OWN = "the OpenSim model carries its own segments, masses and markers"
#: Why the keys this back end does not read are not read (the error of a set-up that sets one).
UNUSED_KEYS = {
    "trial.length_unit": "OpenSim's IK reads the unit the marker file declares (TRC units)",
    "trial.vertical_axis": "the markers and plates are taken in the model's ground, as OpenSim takes them",
    "trial.max_gap_frames": "OpenSim's IK fits the markers visible in each frame",
    "trial.truth": "there is no known-truth comparison for an OpenSim model",
    "trial.task_checks": "the standing-task checks are the planar model's",
    "subject.height_m": _OWN,
    "model.marker_names": _OWN,
    "model.static": f"{_OWN} (scale it with OpenSim's Scale tool first)",
    "model.markerset": _OWN,
    "filter.order": "the coordinates go through OpenSim's ID processing (its low-pass at filter.marker_cutoff_hz), "
                    "the plates through a 4th-order zero-lag Butterworth low-pass at filter.force_cutoff_hz",
    "inverse_dynamics.force_rows": "the optimal method weights all six plate-wrench components (ISO GUM)",
    "inverse_dynamics.angle_resolution_deg": "the optimal method's coordinate weights are OpenSim's 1° resolution",
    "inverse_dynamics.marker_resolution_m": "no Monte-Carlo bands are computed for an OpenSim model",
    "inverse_dynamics.band_draws": "no Monte-Carlo bands are computed for an OpenSim model",
    "inverse_dynamics.seed": "no Monte-Carlo bands are computed for an OpenSim model",
    "model.segment_lengths": f"{_OWN} (scale it with OpenSim's Scale tool first)",
    "filter.smoothing": "the coordinates go through OpenSim's ID processing (filter.coordinate_filter butterworth "
                        "or none)",
    "filter.rate_hz": "OpenSim's ID processing keeps the coordinates' own instants",
    "clinical.conventions": "the Plug-in Gait outputs are the built-in gait18 model's",
    "clinical.moment_frame": "the Plug-in Gait outputs are the built-in gait18 model's",
    "clinical.inertia": "the Plug-in Gait outputs are the built-in gait18 model's",
    "clinical.flat_foot": "the Plug-in Gait outputs are the built-in gait18 model's",
    "tracking.contact_model": "tracking with a contact model needs the feet of the built-in gait18 model (`biodyn "
                              "fit-contact` fits its spheres)",
    "tracking.belt": "tracking with a contact model needs the feet of the built-in gait18 model",
}
#: The keys only ``output.layout = "id"`` reads (``biodyn id``'s options), with why the ``run`` layout does not.
_ID_LAYOUT_ONLY = {
    "trial.coordinates": "the run layout runs OpenSim's IK on trial.markers",
    "trial.angle_unit": "the run layout's coordinates come from OpenSim's IK, no angles are read from a file",
    "trial.couplers": "the run layout's coordinates come from OpenSim's IK",
    "trial.speeds": "the run layout's coordinates come from OpenSim's IK",
    "model.ik_setup": "the run layout runs OpenSim's IK with the model's markers at their default weights",
    "filter.coordinate_filter": "the run layout low-passes the coordinates at filter.marker_cutoff_hz",
    "filter.force_filter": "the run layout low-passes the plates at filter.force_cutoff_hz",
}


def check_config(cfg, /, *, source: str = "set-up") -> None:
    """The osim back end's value checks: ``model.file`` an ``.osim`` file, a three-component force resolution.

    Parameters
    ----------
    cfg : PipelineConfig
    source : str, keyword-only
        The set-up file, for the message.

    Raises
    ------
    ConfigError
    """
    if not str(cfg.model.file).lower().endswith(".osim"):
        raise ConfigError(f"{source}: model.kind = 'osim' needs model.file = the OpenSim model (.osim); found "
                          f"model.file = {cfg.model.file!r}")
    r = cfg.inverse_dynamics.force_resolution_n
    if len(r) != 3 and [float(x) for x in r] != [1.0, 3.0]:
        raise ConfigError(f"{source}: inverse_dynamics.force_resolution_n = {r} has {len(r)} components; model.kind "
                          "= 'osim' takes the plate force resolution along the model's three ground axes: give "
                          "[E_x, E_y, E_z] [N] (e.g. [1.0, 3.0, 1.0])")
    check_track_layout_keys(cfg, kind="osim", source=source)
    check_id_layout_keys(cfg, _ID_LAYOUT_ONLY, kind="osim", source=source)


def force_resolution(cfg, /) -> tuple:
    """The plate force resolution (E_x, E_y, E_z) [N] (the default [1, 3] stands for ``biodyn id``'s (1, 3, 1))."""
    r = [float(x) for x in cfg.inverse_dynamics.force_resolution_n]
    return DEFAULT_FORCE_RESOLUTION_N if r == [1.0, 3.0] else tuple(r)


def display_coordinates(engine, /) -> tuple:
    """The coordinates the report shows.

    :data:`FLEXION_COORDINATES` when the model has all of them, else every rotational coordinate off the base.
    """
    names = tuple(engine.coordinate_names)
    if all(c in names for c in FLEXION_COORDINATES):
        return FLEXION_COORDINATES
    base = set() if engine.base_indices is None else {int(i) for i in engine.base_indices}
    rot = np.asarray(engine.rotational, dtype=bool)
    return tuple(n for i, n in enumerate(names) if rot[i] and i not in base)


def base_residual_wrench(engine, q, tau, /) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The base body's residual wrench in ground about its origin from the base rows of ``tau``.

    Parameters
    ----------
    engine : Engine
        With a floating base (:attr:`~biodyn.engines.Engine.base_indices`).
    q : (N, nq) ndarray
    tau : (N, nv) ndarray [N, N·m]
        Generalized forces of the inverse dynamics.

    Returns
    -------
    force : (N, 3) ndarray [N]
        In ground.
    moment : (N, 3) ndarray [N·m]
        In ground, about the base body's origin p: ``M_p = M_O − p × F``.
    origin : (N, 3) ndarray [m]
        p, in ground.
    """
    f_o = engine.base_wrench_batch(q, np.asarray(tau, dtype=float)[:, engine.base_indices])
    base = engine.base_body
    origin = engine.body_positions_batch(q, [base])[base]
    force = f_o[:, :3]
    return force, f_o[:, 3:] - np.cross(origin, force), origin


def _without_temporary_paths(x, tmp: Path, text: str, /):
    """``x`` (nested dicts and lists) with every string naming a file under ``tmp`` replaced by ``text``."""
    if isinstance(x, dict):
        return {k: _without_temporary_paths(v, tmp, text) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return type(x)(_without_temporary_paths(v, tmp, text) for v in x)
    if isinstance(x, (str, Path)) and str(x).startswith(str(tmp)):
        return text
    return x


class OsimBackend:
    """An OpenSim model's stages for :func:`biodyn.pipeline.run_pipeline` (see the module docstring).

    Parameters
    ----------
    cfg : PipelineConfig
    """

    plate_labels = ("Fx", "Fy", "Fz")
    plate_units = ("N", "N", "N")
    residual_force_labels = ("Fx", "Fy", "Fz")
    residual_moment_labels = ("Mx", "My", "Mz")
    ground_reaction_caption = "Total ground-reaction force (sum of the plates, ground frame)"
    #: Monte-Carlo bands would repeat OpenSim's IK per draw; the optimal method's GUM covariance is reported instead.
    supports_bands = False

    def check_task(self, trial: PreparedTrial, /) -> dict:
        """No task check: any gait-lab trial with markers and plates is this model's task (empty record)."""
        return {}

    def __init__(self, cfg: PipelineConfig, /):
        self.cfg = cfg
        self.id_layout = cfg.output.layout == "id"
        self.loaded = load_model(str(cfg.path(cfg.model.file)), engine=None if cfg.model.engine == "auto" else
                                 cfg.model.engine)
        self.engine = self.loaded.engine
        if self.engine.base_indices is None and not self.id_layout:
            raise ConfigError(f"{cfg.model.file}: the model has no floating base (fewer than six coordinates "
                              "before its joints), so there is no pelvis residual to grade; model.kind = 'osim' "
                              "takes a whole-body gait model (gait2354, gait2392, Rajagopal)")
        self.coordinate_names = display_coordinates(self.engine)
        self.joint_names = self.coordinate_names
        self.marker_names = ()
        self.kinematics_caption = (f"{', '.join(self.coordinate_names)} of {Path(cfg.model.file).name} from "
                                   "OpenSim's inverse kinematics.")

    def _display_index(self):
        names = list(self.engine.coordinate_names)
        return [names.index(c) for c in self.coordinate_names]

    # ---------------------------------------------------------------- stages 1-2
    def read_trial(self, cfg: PipelineConfig, /) -> RawTrial:
        """The marker file (.trc or .c3d, which OpenSim's IK reads).

        The plates (``trial.forces``, else the C3D's own) are read by :meth:`prepare_trial`.
        """
        if self.id_layout:
            return _id_layout_raw(cfg)
        if not cfg.trial.markers:
            raise ConfigError("trial.markers is empty: name the marker file (.trc or .c3d)")
        path = cfg.resolve(cfg.trial.markers)
        if not cfg.trial.forces and path.suffix.lower() == ".trc":
            raise _no_force_data(path)
        forces = cfg.resolve(cfg.trial.forces) if cfg.trial.forces else path
        return RawTrial(markers=_read_markers(path), source=path.name + (f" + {forces.name}" if forces != path else ""),
                        files={"markers": str(path), "forces": str(forces)})

    def prepare_trial(self, raw: RawTrial, cfg: PipelineConfig, /, *, quiet: bool = True) -> PreparedTrial:
        """The plates as labelled wrenches in the model's ground at the kinematic instants of the window.

        The window is ``trial.time_start_s`` .. ``trial.time_end_s`` (default: the whole marker file,
        :func:`~biodyn.pipeline.analysis_window`); the instants are those of OpenSim's ID processing of the
        IK coordinates (a uniform grid of the marker frames' span at their smallest interval,
        :func:`~biodyn.signal.opensim_processing.process_coordinates_like_opensim_id`) within it; the plates are
        low-passed at ``filter.force_cutoff_hz`` and resampled there (:func:`~biodyn.pipeline.resample_wrenches`).
        """
        if self.id_layout:
            return _id_layout_prepared(self.loaded, raw)
        t0, t1 = cfg.trial.time_start_s, cfg.trial.time_end_s
        window = None if not (np.isfinite(t0) or np.isfinite(t1)) else (t0, t1)
        inputs = read_id_inputs(self.loaded, grf=raw.files["forces"], markers=raw.files["markers"],
                                external_loads=cfg.path(cfg.trial.external_loads))
        tm = np.asarray(raw.markers.time, dtype=float)
        win = analysis_window(tm, window, source=raw.files["markers"])
        grid = process_coordinates_like_opensim_id(tm, np.zeros((tm.size, 1)), labels=("t",),
                                                   rotational=np.zeros(1, dtype=bool), in_degrees=False,
                                                   cutoff_hz=cfg.filter.marker_cutoff_hz).time
        t = grid[_in_window(grid, win)]
        if t.size < 2:
            raise ConfigError(f"{raw.source}: the window {win[0]:g} .. {win[1]:g} s holds {t.size} marker frame(s); "
                              "widen trial.time_start_s .. trial.time_end_s")
        wrenches = resample_wrenches(inputs.wrenches, t, cutoff_hz=cfg.filter.force_cutoff_hz, source=inputs.grf)
        return PreparedTrial(time=t, markers=raw.markers, available_rows=self.plate_labels, missing_rows={},
                             fs_hz=float((t.size - 1) / (t[-1] - t[0])), truth={}, wrenches=tuple(wrenches),
                             notes=["plates assigned to the feet: automatic from COP and foot positions"],
                             backend_data={"inputs": inputs, "window": (float(win[0]), float(win[1])),
                                           "source": raw.source})

    def measured_ground_reaction(self, trial: PreparedTrial, /) -> np.ndarray:
        """The plates' total force (N, 3) [N] in ground (sum of ``trial.wrenches``; zero without plates)."""
        return (np.asarray(sum(np.asarray(w.force, dtype=float) for w in trial.wrenches)) if trial.wrenches
                else np.zeros((trial.time.size, 3)))

    # ---------------------------------------------------------------- stage 3
    def inverse_kinematics(self, trial: PreparedTrial, /, *, quiet: bool = True) -> Kinematics:
        """OpenSim's IK of the marker file, and OpenSim's ID processing of the coordinates.

        Returns
        -------
        Kinematics
            ``q``: the display coordinates (N, k) [rad]; ``model_kinematics``: the full
            :class:`~biodyn.pipeline.IdKinematics` (q, v, a (N, nv)); ``diagnostics``: IK settings, markers
            used and missing, filters.
        """
        data = trial.backend_data
        if "inputs" not in data:
            raise ConfigError("the osim inverse kinematics takes a trial prepared by the osim back end "
                              "(OsimBackend.prepare_trial); this one was not")
        if self.id_layout:  # biodyn id: OpenSim's IK result kept as OUT/ik.mot
            cfg, inputs = self.cfg, data["inputs"]
            kin = compute_id_kinematics(
                inputs, filter_method=cfg.filter.coordinate_filter, cutoff_hz=cfg.filter.marker_cutoff_hz,
                time_range=data["time_range"], ik_setup=cfg.path(cfg.model.ik_setup),
                ik_output=self.loaded.ops.ik_output(data["out"], inputs.markers), quiet=quiet,
                angle_unit=None if cfg.trial.angle_unit == "auto" else cfg.trial.angle_unit,
                couplers=cfg.trial.couplers, speeds=cfg.trial.speeds)
            return Kinematics(kin.q, {}, model_kinematics=kin)
        status(f"OpenSim inverse kinematics on {self.loaded.name}: {trial.time.size} frames ...", quiet=quiet)
        with tempfile.TemporaryDirectory(prefix="biodyn_ik_") as tmp:  # the tool's files; q, v, a are kept
            kin = compute_id_kinematics(data["inputs"], filter_method="butterworth",
                                        cutoff_hz=self.cfg.filter.marker_cutoff_hz, time_range=data["window"],
                                        ik_output=Path(tmp) / "ik.mot", quiet=quiet)
        kin = replace(kin, filters=_without_temporary_paths(kin.filters, Path(tmp),
                                                            "OpenSim IK of the marker file (not kept)"))
        if kin.time.shape != trial.time.shape or not np.allclose(kin.time, trial.time, rtol=0, atol=1e-6):
            raise ConfigError(f"{data['source']}: OpenSim's inverse kinematics gave {kin.time.size} instants "
                              f"[{kin.time[0]:.4g}, {kin.time[-1]:.4g}] s, the prepared trial has {trial.time.size} "
                              f"[{trial.time[0]:.4g}, {trial.time[-1]:.4g}] s: prepare the trial again "
                              "(OsimBackend.prepare_trial)")
        kin = replace(kin, time=trial.time)
        ik = dict(kin.filters.get("ik", {}))
        diag = {"n_coordinates": int(self.engine.nv), "ik_markers": list(ik.get("markers", [])),
                "ik_markers_missing": list(ik.get("missing", [])),
                "filters": dict(kin.filters, grf=grf_filter_record(self.cfg.filter.force_cutoff_hz))}
        return Kinematics(np.asarray(kin.q)[:, self._display_index()], diag, model_kinematics=kin,
                          notes=[f"coordinates: {kin.filters.get('coordinates')}"])

    @staticmethod
    def _model_kinematics(kinematics):
        mk = getattr(kinematics, "model_kinematics", None)
        if not isinstance(mk, IdKinematics):
            raise ConfigError("the osim inverse dynamics and tracking take the Kinematics returned by "
                              f"OsimBackend.inverse_kinematics; got {type(kinematics).__name__}")
        return mk

    def inverse_dynamics(self, trial: PreparedTrial, kinematics: Kinematics, /, *, method: str) -> MethodResult:
        """Generalized forces of the display coordinates and the pelvis residual wrench (ground, pelvis origin).

        ``top_down`` applies no plate: its residual is the wrench the kinematics need minus the measured one;
        ``bottom_up`` and ``optimal`` apply ``trial.wrenches`` (assigned to the feet) and their residual is the
        wrench of the base rows of the inverse dynamics (:func:`base_residual_wrench`).
        """
        mk = self._model_kinematics(kinematics)
        run = compute_id_dynamics(
            mk, method=_METHOD[method], wrenches=None if self.id_layout else trial.wrenches,
            grf_cutoff_hz=grf_cutoff_hz(self.cfg), force_resolution_N=force_resolution(self.cfg),
            moment_resolution_Nm=self.cfg.inverse_dynamics.moment_resolution_nm,
            uncertainty=self.cfg.inverse_dynamics.uncertainty)
        if self.id_layout:  # biodyn id's files hold the whole run
            return MethodResult(success=True, message=run.message, model_run=run)
        idr = run.inverse_dynamics
        rf, rm, origin = base_residual_wrench(self.engine, run.q, idr.tau)
        measured_f = self.measured_ground_reaction(trial)
        measured_m = sum(np.asarray(w.moment) + np.cross(np.asarray(w.point) - origin, np.asarray(w.force))
                         for w in run.wrenches) if run.wrenches else np.zeros_like(measured_f)
        if method == "top_down":  # no plate applied: the residual is the external wrench the motion needs
            predicted = rf
            rf, rm = rf - measured_f, rm - measured_m
        else:
            predicted = measured_f + rf
        base = self.engine.base_body
        residual = Wrench(run.time, rf, rm, origin, applied_to=base, expressed_in="ground",
                          point_expressed_in="ground", name=f"{base} residual")
        return MethodResult(success=True, message=run.message,
                            diagnostics={"n_frames": int(run.time.size),
                                         "plate_assignment": run.info.get("plate_assignment"),
                                         "wrenches_applied_to": [w.applied_to for w in run.wrenches]},
                            moments=np.asarray(idr.tau)[:, self._display_index()], ground_reaction=predicted,
                            residual_force=rf, residual_moment=rm, accelerations=np.asarray(run.a),
                            residual_wrench=residual, measured_ground_reaction=measured_f, model_run=run)

    def write_id_files(self, trial: PreparedTrial, kinematics: Kinematics, result: MethodResult, /, *, out,
                       quiet: bool = True) -> dict:
        """``output.layout = "id"``: biodyn id's files of ``result`` in ``out``; the results, as written."""
        res = write_id_files(result.model_run, self.cfg, out)
        if not quiet:
            print_id_summary(res, result.model_run, out)
        return res

    # ---------------------------------------------------------------- stage 4
    def track(self, trial: PreparedTrial, kinematics: Kinematics, /, *, drive: str) -> TrackingRun:
        """Tracking of the IK coordinates on the OpenSim engine; errors of the display coordinates."""
        mk = self._model_kinematics(kinematics)
        from biodyn.pipeline._tracking import track_motion  # loads the simulation package

        res = track_motion(self.engine, mk.time, mk.q, drive=drive, cfg=self.cfg.tracking, default_pd="joint")
        err = res.error
        assert err is not None  # track_motion records the coordinate error of every run
        trans = np.asarray(self.engine.translational, dtype=bool)
        full = {"max_abs_error_translation_m": float(np.max(np.abs(err[:, trans]))) if err.size else None,
                "max_abs_error_rotation_rad": float(np.max(np.abs(err[:, ~trans]))) if err.size else None}
        return replace(res, error=err[:, self._display_index()], diagnostics={**res.diagnostics, **full})


def build_backend(cfg: PipelineConfig, /) -> OsimBackend:
    """The OpenSim back end for ``cfg`` (called by :func:`biodyn.pipeline.get_backend`)."""
    return OsimBackend(cfg)
