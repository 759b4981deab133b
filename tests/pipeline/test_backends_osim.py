"""The OpenSim back end of the pipeline (model.kind = "osim"): the `biodyn id --model X.osim` path as pipeline stages.

Checked against `biodyn id` on the same files (the same stage functions give the same numbers), against the
identity of its residual (the base rows of the inverse dynamics), against OpenSim's own ID output of the same trial,
and its set-up keys against the back ends that refuse them.
"""
from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from biodyn.cli import main
from biodyn.errors import ConfigError
from biodyn.io import read_sto
from biodyn.pipeline import PipelineConfig, get_backend, run_pipeline
from biodyn.pipeline._id_dynamics import compute_id_dynamics

WALK = "opensim_subject01_walk1"
MODEL = "gait2354/OutputReference/subject01_simbody.osim"
DISPLAY = ("hip_flexion_r", "knee_angle_r", "ankle_angle_r", "hip_flexion_l", "knee_angle_l", "ankle_angle_l")


def _cfg(shared_data, **changes):
    d = shared_data / WALK / "experimental"
    cfg = PipelineConfig(base_dir=str(shared_data / WALK)).replace(
        trial={"markers": str(d / "subject01_walk1.trc"), "forces": str(d / "subject01_walk1_grf.mot"),
               "time_start_s": 0.6, "time_end_s": 1.4},
        subject={"mass_kg": 72.6}, model={"kind": "osim", "file": MODEL}, tracking={"enabled": False},
        report={"enabled": False})
    return cfg.replace(**changes) if changes else cfg


@pytest.fixture(scope="module")
def osim_stages(shared_data):
    cfg = _cfg(shared_data)
    backend = get_backend(cfg)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        raw = backend.read_trial(cfg)
        prepared = backend.prepare_trial(raw, cfg)
        kin = backend.inverse_kinematics(prepared)
        methods = {m: backend.inverse_dynamics(prepared, kin, method=m) for m in ("top_down", "bottom_up", "optimal")}
    return cfg, backend, prepared, kin, methods


@pytest.mark.data
@pytest.mark.slow
def test_osim_back_end_computes_what_biodyn_id_computes_on_the_same_files(osim_stages, shared_data, tmp_path):
    cfg, backend, prepared, kin, methods = osim_stages
    assert backend.coordinate_names == DISPLAY
    np.testing.assert_array_equal(kin.model_kinematics.time, prepared.time)
    d = shared_data / WALK
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        main(["id", "--model", str(d / MODEL), "--markers", str(d / "experimental" / "subject01_walk1.trc"),
              "--grf", str(d / "experimental" / "subject01_walk1_grf.mot"), "--method", "bottom-up",
              "--grf-cutoff", "9", "--cutoff", "6", "--t0", "0.6", "--t1", "1.4", "--out", str(tmp_path / "id"),
              "--quiet"])
    ours = read_sto(tmp_path / "id" / "inverse_dynamics.sto", rotational=())
    np.testing.assert_allclose(ours.time, prepared.time, atol=1e-9)
    mom = methods["bottom_up"].moments
    for j, c in enumerate(DISPLAY):
        np.testing.assert_allclose(mom[:, j], ours.get(f"{c}_moment"), rtol=1e-9, atol=1e-9)


@pytest.mark.data
@pytest.mark.slow
def test_osim_residual_is_the_wrench_of_the_base_rows(osim_stages):
    """gait2354's pelvis translations are along the ground axes: the residual force is the pelvis_t* generalized
    forces, and the residual wrench's base generalized forces J_bᵀ f are the base rows of the inverse dynamics."""
    _, backend, prepared, kin, methods = osim_stages
    eng = backend.engine
    run = compute_id_dynamics(kin.model_kinematics, method="bottom-up", wrenches=prepared.wrenches,
                              grf_cutoff_hz=9.0)
    tau = run.inverse_dynamics.tau
    names = list(eng.coordinate_names)
    mr = methods["bottom_up"]
    np.testing.assert_allclose(mr.residual_force, tau[:, [names.index(f"pelvis_t{c}") for c in "xyz"]],
                               rtol=1e-9, atol=1e-9)
    w = mr.residual_wrench
    assert (w.applied_to, w.expressed_in, w.point_expressed_in) == ("pelvis", "ground", "ground")
    f_o = np.column_stack([w.force, w.moment + np.cross(w.point, w.force)])  # back to the ground origin
    Jb = eng.base_jacobian_batch(run.q[::10])
    np.testing.assert_allclose(np.einsum("kij,kj->ki", Jb.transpose(0, 2, 1), f_o[::10]),
                               tau[::10][:, eng.base_indices], rtol=1e-7, atol=1e-6)
    # the optimal accelerations bring the residuals within OpenSim's checklist; top-down's is the whole reaction
    assert np.linalg.norm(methods["optimal"].residual_force, axis=1).max() < \
        np.linalg.norm(mr.residual_force, axis=1).max()


@pytest.mark.data
@pytest.mark.slow
def test_osim_bottom_up_moments_agree_with_opensims_own_id(osim_stages, shared_data):
    """OpenSim's InverseDynamicsTool output of the same trial differs in its inputs: its IK used the setup's marker
    weights (ours the IK tool's defaults) and its ExternalLoads XML put each plate on a calcaneus (ours: assigned
    by the COP, to calcn or toes). Measured RMS differences over 0.6–1.4 s as a fraction of the peak moment: ankles
    1.3 % and 2.5 %, knees 3.7 % and 13 %, hips 6.8 % and 8.6 %; the bounds hold those with a margin."""
    _, _, prepared, _, methods = osim_stages
    ref = read_sto(shared_data / WALK / "gait2354" / "OutputReference" / "ResultsInverseDynamics" /
                   "inverse_dynamics.sto", rotational=())
    t = prepared.time
    bound = {"ankle": 0.04, "knee": 0.16, "hip": 0.11}
    for j, c in enumerate(DISPLAY):
        r = np.interp(t, ref.time, ref.get(f"{c}_moment"))
        rms = np.sqrt(np.mean((methods["bottom_up"].moments[:, j] - r) ** 2))
        assert rms < bound[c.split("_")[0]] * np.abs(r).max(), (c, rms, np.abs(r).max())


@pytest.mark.data
@pytest.mark.slow
def test_biodyn_run_on_an_osim_model_with_tracking(shared_data, tmp_path):
    cfg = _cfg(shared_data, inverse_dynamics={"methods": ["optimal"]}, tracking={"enabled": True, "drives": ["ctc"]})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = run_pipeline(cfg, out=tmp_path / "o", quiet=True)
    text = (tmp_path / "o" / "results.json").read_text()
    r = json.loads(text)
    assert r["success"] is True and res.success
    assert "biodyn_ik_" not in text  # no temporary path: the same input gives the same bytes
    assert r["inverse_dynamics"]["optimal"]["worst_residual_grade"] == "pass"
    ctc = r["tracking"]["drives"]["ctc"]
    assert ctc["completed"] and ctc["diagnostics"]["max_abs_error_rotation_rad"] < 1e-4
    assert set(ctc["max_error_deg"]) == set(DISPLAY)


def test_osim_set_up_keys_are_checked_by_the_back_end_that_reads_them(tmp_path):
    base = PipelineConfig(base_dir=str(tmp_path))
    with pytest.raises(ConfigError, match=r"model.kind = 'osim' needs model.file = the OpenSim model \(.osim\)"):
        get_backend(base.replace(model={"kind": "osim"}))
    with pytest.raises(ConfigError, match=r"model.static = .* is not read by the model.kind = 'osim' back end "
                                          r"\(the OpenSim model carries its own"):
        get_backend(base.replace(model={"kind": "osim", "file": "m.osim", "static": "s.trc"}))
    with pytest.raises(ConfigError, match=r"model.file = .* is not read by the model.kind = 'gait18' back end"):
        get_backend(base.replace(model={"kind": "gait18", "file": "m.osim"}))
    with pytest.raises(ConfigError, match=r"force_resolution_n = \[1.0, 2.0\] has 2 components"):
        get_backend(base.replace(model={"kind": "osim", "file": "m.osim"},
                                 inverse_dynamics={"force_resolution_n": [1.0, 2.0]}))
    from biodyn.errors import InputFileError

    with pytest.raises(InputFileError, match="m.osim.*model file not found"):
        get_backend(base.replace(model={"kind": "osim", "file": "m.osim"}))
