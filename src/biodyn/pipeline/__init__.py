"""The biodyn pipeline: read → prepare → kinematics → dynamics/estimation → tracking → report, one trial at a time.

One pipeline serves every command: ``biodyn run`` (:func:`run_pipeline` on a set-up), ``biodyn batch``
(:func:`run_batch`, the same run per trial on Dask), ``biodyn id`` (:func:`run_id`: its options resolved into an
:class:`IdSetup` by :func:`id_setup`, run by :func:`run_id_setup` — :func:`run_pipeline` on :func:`id_config` of
the set-up, ``output.layout = "id"``: the read, kinematics and dynamics stages of :func:`run_inverse_dynamics`,
written by :func:`write_id_outputs`) and ``biodyn track`` (:func:`run_pipeline` on :func:`track_config` of its
options, ``output.layout = "track"``: the tracking stage, :func:`track_reference`, on a ``biodyn id`` directory).
The stages are plain functions of the previous stage's output; a model back end (``model.kind``: ``planar`` — the
sagittal chain of Cahouët et al. 2002, ``gait18`` — the 18-segment 3D model, ``osim`` — any OpenSim model, on the
OpenSim engine) implements kinematics, dynamics and tracking for its model, and declares the set-up keys it reads
(:data:`BACKEND_CONFIG_KEYS`; any other key in a set-up is refused naming the back end).

Module map (private implementation modules; import the names from ``biodyn.pipeline``):

* ``_config`` — the set-up (:class:`PipelineConfig`, :func:`load_config`, per-back-end key validation);
* ``_read`` — stage 1 conversions (the planar ground reaction as a labelled wrench, truth file); ``_stages`` — the
  stage functions and data types;
* ``_backends/_planar``, ``_backends/_gait18``, ``_backends/_osim`` — the model back ends;
* ``_id`` — ``biodyn id`` (:func:`run_id`, :func:`run_id_setup`, :func:`id_config`) on the 3D stages shared with the
  gait18 and osim back ends, each module importing only those before it: ``_id_read`` (the trial's files in the
  model's axes, :func:`read_id_inputs`), ``_id_subject`` (stature, mass, segment lengths and marker set from the
  trial), ``_id_kinematics`` (:func:`choose_id_window`, :func:`compute_id_kinematics`), ``_id_dynamics``
  (:func:`compute_id_dynamics`), ``_id_write`` (:func:`write_id_outputs`), ``_id_setup`` (:class:`IdSetup`),
  ``_id_models`` (:func:`load_model` and what each kind of model does at each stage);
* ``_tracking`` — the tracking stage (:func:`track_motion` on :func:`biodyn.simulation.run_tracking`, one drive
  vocabulary, :func:`make_drive`); ``_track_command`` —
  the stages of ``output.layout = "track"`` (``biodyn track``), ``_contact_track`` its contact-model tracking;
  ``_batch`` — many trials on Dask.

Each name is imported from its module on first access (``biodyn id`` loads ``_id`` and what it needs, not the
set-up, batch, tracking and back-end modules).
"""
from biodyn._deprecation import moved
from biodyn._lazy import lazy_attributes

#: name -> private module defining it (imported on first access)
_LAZY = {
    "DISPLAY_COORDINATES": "_backends._gait18",
    "Gait18Backend": "_backends._gait18",
    "OsimBackend": "_backends._osim",
    "check_ik_frames": "_backends._gait18",
    "check_ik_markers": "_backends._gait18",
    "find_undetermined_segments": "_backends._gait18",
    "STANDING_TASK_THRESHOLDS": "_backends._planar",
    "PlanarBackend": "_backends._planar",
    "check_standing_task": "_backends._planar",
    "compute_out_of_plane_rms": "_backends._planar",
    "compute_planar_angles": "_backends._planar",
    "SUMMARY_COLUMNS": "_batch",
    "BatchResult": "_batch",
    "run_batch": "_batch",
    "run_trial_safely": "_batch",
    "trial_files": "_batch",
    "FilterConfig": "_config",
    "InverseDynamicsConfig": "_config",
    "ModelConfig": "_config",
    "PipelineConfig": "_config",
    "ReportConfig": "_config",
    "ClinicalConfig": "_config",
    "OutputConfig": "_config",
    "SubjectConfig": "_config",
    "TrackingConfig": "_config",
    "TrialConfig": "_config",
    "check_backend_config": "_config",
    "config_to_dict": "_config",
    "format_config": "_config",
    "load_config": "_config",
    "parse_config": "_config",
    "write_config": "_config",
    "DEFAULT_FORCE_RESOLUTION_N": "_id_dynamics",
    "DEFAULT_MOMENT_RESOLUTION_NM": "_id_dynamics",
    "IK_RMS_WARN_M": "_id_kinematics",
    "IdInputs": "_id_read",
    "IdKinematics": "_id_kinematics",
    "IdRun": "_id_dynamics",
    "LoadedModel": "_id_models",
    "analysis_instants": "_id_kinematics",
    "analysis_window": "_id_read",
    "choose_id_window": "_id_kinematics",
    "compute_id_dynamics": "_id_dynamics",
    "compute_id_kinematics": "_id_kinematics",
    "detect_lab_up": "_id_read",
    "estimate_height_from_static": "_id_subject",
    "lab_to_model_rotation": "_id_read",
    "load_model": "_id_models",
    "orient_reactions_upward": "_id_read",
    "read_ground_reactions": "_id_read",
    "read_id_inputs": "_id_read",
    "resample_wrenches": "_id_read",
    "rotate_markers": "_id_read",
    "rotate_wrenches": "_id_read",
    "run_id": "_id",
    "IdSetup": "_id_setup",
    "id_setup": "_id_setup",
    "id_config": "_id",
    "run_id_setup": "_id",
    "reload_model": "_id_models",
    "run_inverse_dynamics": "_id_dynamics",
    "run_planar_id": "_id",
    "select_stillest_window": "_id_subject",
    "wrenches_to_plates": "_id_read",
    "write_id_outputs": "_id_write",
    "PLATE_ROWS": "_stages",
    "RESIDUAL_FORCE_LIMIT_BODY_WEIGHTS": "_stages",
    "Kinematics": "_stages",
    "MethodResult": "_stages",
    "ModelBackend": "_stages",
    "PipelineResult": "_stages",
    "PipelineState": "_stages",
    "PreparedTrial": "_stages",
    "RawTrial": "_stages",
    "TrackingRun": "_stages",
    "align_angles": "_stages",
    "check_kinematics": "_stages",
    "check_residual_force": "_stages",
    "compute_uncertainty_bands": "_stages",
    "get_backend": "_stages",
    "list_failures": "_stages",
    "prepare_trial": "_stages",
    "read_trial": "_stages",
    "run_pipeline": "_stages",
    "write_outputs": "_stages",
    "IdReference": "_track_command",
    "read_id_reference": "_track_command",
    "track_id_reference": "_track_command",
    "track_config": "_track_command",
    "track_reference": "_track_command",
    "drive_from_config": "_tracking",
    "make_drive": "_tracking",
    "track_motion": "_tracking",
    "track_planar": "_tracking",
}

#: the pipeline's ``run_tracking(engine, time, q, drive=..., cfg=...)`` is :func:`track_motion` (same arguments); the
#: one ``run_tracking`` is :func:`biodyn.simulation.run_tracking`
_moved = moved(__name__, {"run_tracking": "biodyn.pipeline._tracking:track_motion"}, stacklevel=3,
               public="biodyn.pipeline")

__all__ = [
    # set-up
    "TrialConfig", "SubjectConfig", "ModelConfig", "FilterConfig", "InverseDynamicsConfig", "TrackingConfig",
    "ReportConfig", "ClinicalConfig", "OutputConfig", "PipelineConfig", "load_config", "parse_config",
    "format_config", "write_config",
    "config_to_dict", "check_backend_config",
    # stages and data types
    "PLATE_ROWS", "RawTrial", "PreparedTrial", "Kinematics", "PipelineState", "MethodResult", "TrackingRun",
    "PipelineResult",
    "ModelBackend", "get_backend", "align_angles", "read_trial", "prepare_trial", "compute_uncertainty_bands",
    "check_kinematics", "list_failures", "check_residual_force", "RESIDUAL_FORCE_LIMIT_BODY_WEIGHTS", "run_pipeline",
    "write_outputs",
    # back ends
    "PlanarBackend", "compute_planar_angles", "check_standing_task", "STANDING_TASK_THRESHOLDS",
    "compute_out_of_plane_rms", "Gait18Backend", "check_ik_markers", "check_ik_frames", "find_undetermined_segments",
    "DISPLAY_COORDINATES", "OsimBackend",
    # tracking
    "make_drive", "drive_from_config", "track_motion", "track_planar",
    # the 3D stages of biodyn id (and of the gait18 back end), biodyn track
    "LoadedModel", "IdInputs", "IdKinematics", "IdRun", "load_model", "read_id_inputs", "choose_id_window",
    "analysis_instants", "compute_id_kinematics", "compute_id_dynamics", "run_inverse_dynamics", "write_id_outputs",
    "run_id", "IdSetup", "id_setup", "id_config", "run_id_setup", "reload_model", "run_planar_id",
    "select_stillest_window", "estimate_height_from_static", "read_ground_reactions",
    "lab_to_model_rotation", "detect_lab_up", "orient_reactions_upward", "rotate_markers", "rotate_wrenches",
    "resample_wrenches", "analysis_window", "wrenches_to_plates", "DEFAULT_FORCE_RESOLUTION_N",
    "DEFAULT_MOMENT_RESOLUTION_NM", "IK_RMS_WARN_M", "IdReference", "read_id_reference", "track_id_reference",
    "track_config", "track_reference",
    # batch
    "BatchResult", "run_batch", "run_trial_safely", "trial_files", "SUMMARY_COLUMNS",
]


__getattr__, __dir__ = lazy_attributes(__name__, _LAZY, globals(), __all__, missing=_moved)
