"""The pipeline package (issue 12 part 2): one package, the old module paths forward with a DeprecationWarning."""
from __future__ import annotations

import importlib

import pytest

import biodyn.pipeline as pipeline

OLD_PATHS = {
    "biodyn.config": ("load_config", "biodyn.pipeline._config"),
    "biodyn.batch": ("run_batch", "biodyn.pipeline._batch"),
    "biodyn.pipeline_planar": ("check_standing_task", "biodyn.pipeline._backends._planar"),
    "biodyn.pipeline_gait18": ("find_undetermined_segments", "biodyn.pipeline._backends._gait18"),
    "biodyn.pipeline_tracking": ("make_drive", "biodyn.pipeline._tracking"),
    "biodyn._pipeline_read": ("PLATE_ROWS", "biodyn.pipeline._read"),
    "biodyn.dynamics.id_pipeline": ("run_inverse_dynamics", "biodyn.pipeline._id_dynamics"),
    "biodyn.simulation.command": ("track_id_reference", "biodyn.pipeline._track_command"),
}


@pytest.mark.parametrize("old", sorted(OLD_PATHS))
def test_old_module_path_forwards_the_same_object_with_a_deprecation_warning(old):
    name, new = OLD_PATHS[old]
    mod = importlib.import_module(old)
    with pytest.warns(DeprecationWarning, match=rf"{old} is deprecated: import {name} from biodyn\.pipeline"):
        obj = getattr(mod, name)
    assert obj is getattr(importlib.import_module(new), name)


def test_every_public_name_of_the_package_is_importable_and_listed_once():
    assert len(pipeline.__all__) == len(set(pipeline.__all__))
    for name in pipeline.__all__:
        assert getattr(pipeline, name) is not None
    # the names the old biodyn.pipeline module exported are all still there
    for name in ("PLATE_ROWS", "RawTrial", "PreparedTrial", "PipelineState", "MethodResult", "TrackingRun",
                 "PipelineResult", "ModelBackend", "get_backend", "align_angles", "read_trial", "prepare_trial",
                 "compute_uncertainty_bands", "check_kinematics", "list_failures", "check_residual_force",
                 "RESIDUAL_FORCE_LIMIT_BODY_WEIGHTS", "run_pipeline", "write_outputs"):
        assert name in pipeline.__all__


@pytest.mark.parametrize("old", ["biodyn.pipeline", "biodyn.pipeline._tracking"])
def test_the_pipelines_run_tracking_is_track_motion_with_a_deprecation_warning(old):
    """One run_tracking (biodyn.simulation's): the pipeline's, of the same arguments, is now track_motion."""
    from biodyn.pipeline._tracking import track_motion
    from biodyn.simulation import TrackingRun, run_tracking

    mod = importlib.import_module(old)
    with pytest.warns(DeprecationWarning, match=rf"{old}\.run_tracking moved to biodyn\.pipeline\.track_motion"):
        obj = mod.run_tracking
    assert obj is track_motion and obj is not run_tracking
    assert pipeline.TrackingRun is TrackingRun  # one TrackingRun
    with pytest.raises(AttributeError, match="has no attribute 'no_such_name'"):
        mod.no_such_name
