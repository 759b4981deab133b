"""No silent success in `biodyn run` / `biodyn batch` (issue 10, part 3): a run whose numbers cannot be used refuses
(exit 2, one line saying what to fix) or is flagged and not a success (exit 1, the reasons on one line, batch row
``failed``); the planar standing pipeline checks that the trial is its task (thresholds in results.json)."""
from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from biodyn.pipeline import PipelineConfig, load_config, write_config
from biodyn.errors import InputFileError, MissingChannelError, TaskMismatchWarning
from biodyn.pipeline import get_backend, prepare_trial, read_trial, run_pipeline
from biodyn.pipeline._read import planar_ground_reaction, planar_rows
from biodyn.pipeline import STANDING_TASK_THRESHOLDS, check_standing_task

from _trials import write_trial
from _tiers import examples


def _cli(*args, timeout=600):
    return subprocess.run([sys.executable, "-m", "biodyn.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout)


def _one_line_error(r, *, code):
    assert r.returncode == code, (r.returncode, r.stderr)
    errors = [ln for ln in r.stderr.splitlines() if ln.startswith("biodyn: error:")]
    assert len(errors) == 1, r.stderr
    assert "Traceback" not in r.stderr
    return errors[0]


def _quiet(fn, *a, **k):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fn(*a, **k)


# ------------------------------------------------------------------------------------------------ gait18 on Gait.c3d
def _gait_c3d_setup(shared_data, d: Path, **model) -> Path:
    cfg = PipelineConfig().replace(
        trial={"markers": str(shared_data / "c3d_gait_samples" / "btk_others" / "Gait.c3d")},
        model={"kind": "gait18", **model}, tracking={"enabled": False}, report={"enabled": False})
    return write_config(cfg, d / "gait18.toml")


@pytest.mark.data
def test_gait18_run_on_gait_c3d_with_no_marker_of_the_set_is_refused(shared_data, tmp_path):
    """eca7565: every joint angle 0.0, exit 0. Now: refused, naming the set, the file's labels and the set to try."""
    setup = _gait_c3d_setup(shared_data, tmp_path)
    line = _one_line_error(_cli("run", setup, "--out", tmp_path / "out", "--quiet"), code=2)
    assert "Gait.c3d" in line and "'opensim_gait'" in line and "model.markerset" in line
    assert "RASI" in line and "cannot determine every segment" in line
    res = json.loads((tmp_path / "out" / "results.json").read_text())
    assert res["success"] is False and res["error_type"] == "UnknownMarkerError"


@pytest.mark.data
def test_batch_reports_the_gait_c3d_trial_failed_with_the_reason(shared_data, tmp_path):
    from biodyn.pipeline import run_batch

    setup = _gait_c3d_setup(shared_data, tmp_path)
    trial = shared_data / "c3d_gait_samples" / "btk_others" / "Gait.c3d"
    res = run_batch(setup, [str(trial)], out=tmp_path / "b", workers=1, quiet=True, report=False)
    row = res.rows[0]
    assert not res.success and row["status"] == "failed"
    assert row["error"].startswith("UnknownMarkerError: ") and "model.markerset" in row["error"]
    assert "cannot determine every segment" in row["error"]


@pytest.mark.data
def test_gait18_on_gait_c3d_with_plug_in_gait_is_refused_naming_the_pelvis(shared_data, tmp_path):
    """With the set closest to its labels (plug_in_gait), Gait.c3d's pelvis has only LASI/RASI (its sacrum is VSAC,
    not SACR/LPSI/RPSI): refused before any IK, naming the segment (eca7565: exit 0, `success: true`)."""
    setup = _gait_c3d_setup(shared_data, tmp_path, markerset="plug_in_gait")
    line = _one_line_error(_cli("run", setup, "--out", tmp_path / "a", "--quiet"), code=2)
    assert "marker set 'plug_in_gait' cannot determine every segment" in line and "segment pelvis missing" in line


def _subject01_gait18(shared_data, tmp_path, *, markers=None, grf=None, methods=("optimal",), **trial):
    d = shared_data / "opensim_subject01_walk1" / "experimental"
    cfg = PipelineConfig(base_dir=str(tmp_path)).replace(
        trial={"markers": str(markers or d / "subject01_walk1.trc"), "forces": str(grf or d / "subject01_walk1_grf.mot"),
               **trial},
        subject={"mass_kg": 72.6, "height_m": 1.8}, model={"kind": "gait18"},
        inverse_dynamics={"methods": list(methods)}, tracking={"enabled": False}, report={"enabled": False})
    return write_config(cfg, tmp_path / "s01.toml")


@pytest.mark.data
def test_gait18_frames_without_markers_are_refused_naming_the_window(shared_data, tmp_path):
    """subject01_walk1 with every marker blanked over 0.5–0.8 s: those frames repeat one pose (eca7565: used as
    measured, exit 0). Now the frames are named in a warning and the run, whose residual reaches the body weight
    there, exits 1."""
    from biodyn.io import read_trc, write_trc

    mk = read_trc(shared_data / "opensim_subject01_walk1" / "experimental" / "subject01_walk1.trc")
    X = mk.values.copy()
    X[(mk.time >= 0.5) & (mk.time <= 0.8)] = np.nan
    write_trc(tmp_path / "gap.trc", mk.with_values(X))
    r = _cli("run", _subject01_gait18(shared_data, tmp_path, markers=tmp_path / "gap.trc"), "--out", tmp_path / "o",
             "--quiet")
    line = _one_line_error(r, code=1)
    assert "fewer than 3 visible points" in r.stderr and "pelvis 14 frames" in r.stderr
    assert "the residual force of method optimal peaks at" in line and "trial.time_start_s" in line


@pytest.mark.data
def test_gait18_residual_of_body_weight_is_not_a_success(shared_data, tmp_path):
    """The plates' forces doubled (a wrong calibration): the top-down residual reaches about the body weight; the run
    completes, exits 1 and results.json says why (eca7565: `success: true`)."""
    from biodyn.io import read_mot, write_mot

    d = shared_data / "opensim_subject01_walk1" / "experimental"
    grf = read_mot(d / "subject01_walk1_grf.mot", rotational=())
    force = [i for i, lb in enumerate(grf.labels) if "force_v" in lb or "torque" in lb]
    V = grf.values.copy()
    V[:, force] *= 2.0
    write_mot(tmp_path / "double.mot", grf.with_values(V))
    setup = _subject01_gait18(shared_data, tmp_path, grf=tmp_path / "double.mot", methods=("top_down",),
                              time_start_s=0.6, time_end_s=1.0)
    line = _one_line_error(_cli("run", setup, "--out", tmp_path / "b", "--quiet"), code=1)
    assert "the residual force of method top_down peaks at" in line and "body weight (712.2 N" in line
    rc = json.loads((tmp_path / "b" / "results.json").read_text())["residual_check"]
    assert rc["method"] == "top_down" and rc["passed"] is False and rc["ratio"] > 0.5
    assert rc["body_weight_N"] == pytest.approx(72.6 * 9.81)


# ------------------------------------------------------------------------------------------------ run without success
def _drop_mz(grf):
    return grf.select([s for s in grf.labels if s != "ground_torque_z"])


def test_a_run_with_a_method_that_did_not_run_exits_1_and_batch_says_failed(tmp_path):
    """No moment channel: bottom-up cannot run. eca7565: exit 0 and batch `ok` although results.json said
    success false. Now exit 1 with the reason on one line; the batch row is `failed` with the same reason."""
    from biodyn.pipeline import run_batch

    write_trial(tmp_path, duration_s=1.5, grf=_drop_mz, inverse_dynamics={"band_draws": 0})
    line = _one_line_error(_cli("run", tmp_path / "setup.toml", "--out", tmp_path / "o", "--quiet"), code=1)
    assert "method bottom_up did not run" in line and "ground_torque_z" in line
    res = json.loads((tmp_path / "o" / "results.json").read_text())
    assert res["success"] is False and res["inverse_dynamics"]["optimal"]["success"] is True
    assert res["failures"] and "bottom_up" in res["failures"][0]
    (tmp_path / "trial.mot").write_bytes((tmp_path / "grf.mot").read_bytes())  # batch finds <stem>.mot beside it
    b = run_batch(tmp_path / "setup.toml", [str(tmp_path / "trial.trc")], out=tmp_path / "b", workers=1, quiet=True,
                  report=False)
    assert b.rows[0]["status"] == "failed" and "method bottom_up did not run" in b.rows[0]["error"]
    assert b.n_failed == 1


def test_the_demo_residual_is_far_below_body_weight(tmp_path):
    cfg = write_trial(tmp_path, duration_s=1.5, inverse_dynamics={"band_draws": 0})
    res = _quiet(run_pipeline, cfg, out=tmp_path / "o", quiet=True)
    rc = res.results["residual_check"]
    assert res.success and rc["passed"] and rc["method"] == "optimal" and rc["peak_residual_force_N"] < 5.0


def test_no_method_run_is_not_a_success(tmp_path):
    cfg = write_trial(tmp_path, duration_s=1.0, inverse_dynamics={"methods": [], "band_draws": 0})
    res = _quiet(run_pipeline, cfg, out=tmp_path / "o", quiet=True)
    assert not res.success and res.results["success"] is False
    assert any("no inverse-dynamics method ran" in f for f in res.results["failures"])


def test_trc_with_empty_forces_is_refused_naming_trial_forces(tmp_path):
    """eca7565: `forces = ""` on a .trc ran top-down and "optimal" against no plate and said success."""
    cfg = write_trial(tmp_path, duration_s=1.0, trial={"forces": ""})
    with pytest.raises(MissingChannelError, match=r"trial\.forces is empty and a \.trc holds markers only"):
        read_trial(cfg)
    line = _one_line_error(_cli("run", tmp_path / "setup.toml", "--out", tmp_path / "o", "--quiet"), code=2)
    assert "trial.forces" in line and "ground_force_vx" in line


def test_constant_ik_angles_are_refused(tmp_path):
    """Markers that never move give constant angles: nothing to analyse, refused naming the marker file."""
    def frozen(mk):
        return mk.with_values(np.broadcast_to(mk.values[:1], mk.values.shape).copy())

    cfg = write_trial(tmp_path, duration_s=1.0, markers=frozen, inverse_dynamics={"band_draws": 0})
    with pytest.raises(InputFileError, match="every joint angle is constant over the 101 frames") as exc:
        _quiet(run_pipeline, cfg, out=tmp_path / "o", quiet=True)
    assert "trial.trc" in str(exc.value) and "model.marker_names" in str(exc.value)


# ------------------------------------------------------------------------------------------------ planar task checks
def _prepared(cfg):
    return _quiet(prepare_trial, read_trial(cfg), cfg, marker_names=cfg.model.marker_names)


def test_standing_task_checks_pass_on_the_demo_trial_and_measure_known_motions(tmp_path):
    """The demo trial passes every check; a lateral sway z = A sin(2π t) of every marker (A = 3 cm, 1 Hz, well
    below the 6 Hz filter) gives an out-of-plane RMS of A/√2 over whole periods; a fore-aft ankle ramp of 5 cm gives
    an excursion of 2.5 cm about the mean; both fail their thresholds."""
    base = write_trial(tmp_path / "a", duration_s=2.0)
    tc = check_standing_task(_prepared(base), mass_kg=base.subject.mass_kg)
    assert tc["passed"] and all(c["passed"] for n, c in tc["checks"].items() if n != "cop_outside_plate_m")
    assert tc["checks"]["cop_outside_plate_m"]["passed"] is None  # a .mot gives no plate corners
    assert tc["checks"]["out_of_plane_rms_m"]["value"] < 1e-3 and tc["checks"]["ankle_excursion_m"]["value"] < 1e-3
    amp = 0.03

    def sway(mk):
        v = mk.values.copy()
        v[..., 2] += amp * np.sin(2 * np.pi * mk.time)[:, None]
        return mk.with_values(v)

    def ankle_ramp(mk):
        v = mk.values.copy()
        v[:, mk.labels.index("ankle"), 0] += 0.05 * (mk.time - mk.time[0]) / (mk.time[-1] - mk.time[0])
        return mk.with_values(v)

    s = write_trial(tmp_path / "b", duration_s=2.0, markers=sway)
    tc = check_standing_task(_prepared(s), mass_kg=s.subject.mass_kg)
    oop = tc["checks"]["out_of_plane_rms_m"]
    assert oop["value"] == pytest.approx(amp / np.sqrt(2), rel=0.03) and oop["passed"] is False
    assert oop["threshold"] == STANDING_TASK_THRESHOLDS["out_of_plane_rms_m"] and not tc["passed"]
    assert f"out-of-plane RMS {oop['value']:.3g} m > 0.02 m" in tc["message"] and "model.kind = 'gait18'" in tc["message"]
    r = write_trial(tmp_path / "c", duration_s=2.0, markers=ankle_ramp)
    tc = check_standing_task(_prepared(r), mass_kg=r.subject.mass_kg)
    assert tc["checks"]["ankle_excursion_m"]["value"] == pytest.approx(0.025, rel=0.05) and not tc["passed"]


def test_vertical_force_and_mass_checks(tmp_path):
    """Metamorphic: the vertical force measured against a mass 10 % too small deviates by 1/0.9 − 1 = 11 % on
    average (fails the 5 % check); a plate unloaded for 0.2 s (a foot lifted) fails the per-frame check."""
    cfg = write_trial(tmp_path, duration_s=2.0)
    prep = _prepared(cfg)
    ok = check_standing_task(prep, mass_kg=cfg.subject.mass_kg)["checks"]
    wrong = check_standing_task(prep, mass_kg=0.9 * cfg.subject.mass_kg)["checks"]
    assert wrong["vertical_force_mean_deviation"]["value"] == pytest.approx(
        (1 + ok["vertical_force_mean_deviation"]["value"]) / 0.9 - 1, rel=1e-9)
    assert wrong["vertical_force_mean_deviation"]["passed"] is False
    plate = planar_rows(prep.wrenches[0]).copy()
    plate[50:70, 1] *= 0.3
    lifted = check_standing_task(dataclasses.replace(prep, wrenches=(planar_ground_reaction(prep.time, plate),)),
                                 mass_kg=cfg.subject.mass_kg)["checks"]
    assert lifted["vertical_force_max_deviation"]["value"] > 0.6 and lifted["vertical_force_max_deviation"]["passed"] is False


def test_cop_outside_the_plate_corners_is_measured(tmp_path):
    """With plate corners (a C3D gives them) the COP check runs: moving the plate by δ along x moves the largest
    COP distance outside it by δ."""
    cfg = write_trial(tmp_path, duration_s=2.0)
    prep = _prepared(cfg)
    fx, fy, mz = planar_rows(prep.wrenches[0]).T
    x = mz[fy > 0.5 * cfg.subject.mass_kg * 9.81] / fy[fy > 0.5 * cfg.subject.mass_kg * 9.81]
    inside = dataclasses.replace(prep, plate_geometry={"plate_x_range_m": (x.min() - 0.1, x.max() + 0.1),
                                                       "plate_surface_y_m": 0.0})
    c = check_standing_task(inside, mass_kg=cfg.subject.mass_kg)["checks"]["cop_outside_plate_m"]
    assert c["value"] == 0.0 and c["passed"] is True
    vals = []
    for delta in (0.2, 0.3):
        g = {"plate_x_range_m": (x.max() + delta, x.max() + delta + 0.6), "plate_surface_y_m": 0.0}
        vals.append(check_standing_task(dataclasses.replace(prep, plate_geometry=g),
                                        mass_kg=cfg.subject.mass_kg)["checks"]["cop_outside_plate_m"])
    assert all(v["passed"] is False for v in vals)
    assert vals[1]["value"] - vals[0]["value"] == pytest.approx(0.1, abs=1e-12)


@pytest.mark.data
def test_planar_pipeline_refuses_a_walking_trial_with_the_numbers_in_results_json(shared_data, tmp_path):
    """OpenSim's subject01_walk1 in the standing pipeline. eca7565: `success: true`, exit 0. Now: exit 1, the
    task checks (out-of-plane RMS, ankle excursion, vertical force) with thresholds in results.json and the report;
    with trial.task_checks = 'warn' the run keeps its numbers, flagged, and fails only on its residual."""
    d = shared_data / "opensim_subject01_walk1" / "experimental"
    cfg = PipelineConfig().replace(
        trial={"markers": str(d / "subject01_walk1.trc"), "forces": str(d / "subject01_walk1_grf.mot")},
        subject={"mass_kg": 72.6, "height_m": 1.8},
        model={"marker_names": ["R.Heel", "R.ASIS", "R.Acromium", "R.Wrist.Lat"]},
        inverse_dynamics={"band_draws": 0}, tracking={"enabled": False})
    setup = write_config(cfg, tmp_path / "walk.toml")
    line = _one_line_error(_cli("run", setup, "--out", tmp_path / "o", "--quiet"), code=1)
    assert "not the standing task" in line and "out-of-plane RMS" in line and "ankle excursion" in line
    res = json.loads((tmp_path / "o" / "results.json").read_text())
    tc = res["task_checks"]
    assert res["success"] is False and tc["passed"] is False and tc["policy"] == "fail"
    oop, ank = tc["checks"]["out_of_plane_rms_m"], tc["checks"]["ankle_excursion_m"]
    assert oop["threshold"] == 0.02 and 0.02 < oop["value"] < 0.03 and oop["passed"] is False and oop["why"]
    assert ank["value"] > 0.3 and ank["passed"] is False
    html = (tmp_path / "o" / "report.html").read_text()
    assert "the trial is NOT the task" in html and "Not a success" in html
    warn = load_config(setup).replace(trial={"task_checks": "warn"}, report={"enabled": False})
    with pytest.warns(TaskMismatchWarning, match="out-of-plane RMS 0.0223 m > 0.02 m"):
        r = run_pipeline(warn, out=tmp_path / "w", quiet=True)
    assert r.results["task_checks"]["passed"] is False and r.results["task_checks"]["policy"] == "warn"
    assert not any("standing task" in f for f in r.results["failures"])
    # what remains is the physics: the optimal residual force, 375 N with the default lab weights (391 N with the
    # sensor-only weights: ratio 0.549), exceeds half the body weight (356 N)
    assert r.results["failures"] == [f for f in r.results["failures"] if "residual force of method optimal" in f]
    assert r.results["residual_check"]["ratio"] == pytest.approx(0.53, abs=0.02)


def test_get_backend_check_task_uses_the_set_up(tmp_path):
    """The planar back end checks against subject.mass_kg and records trial.task_checks as the policy."""
    cfg = write_trial(tmp_path, duration_s=1.0, trial={"task_checks": "warn"})
    tc = get_backend(cfg).check_task(_prepared(cfg))
    assert tc["policy"] == "warn" and tc["passed"]


@pytest.mark.data
def test_cop_check_agrees_with_the_c3d_readers_cop(shared_data):
    """Cross-check on BTK's Gait.c3d (plate 2, Type 4, origin 5.3 cm below the surface): the x_COP the check
    computes from the summed rows (M_z about the lab origin, z-up turned y-up) equals the reader's ForcePlate.cop,
    so a plate edge placed 5 cm inside the reader's most posterior COP gives a distance of exactly 5 cm."""
    from biodyn.pipeline._read import Z_UP_TO_Y_UP, ground_reaction_from_force_plates
    from biodyn.io.c3d import read_c3d
    from biodyn.pipeline import PreparedTrial
    from biodyn.timeseries import TimeSeries

    fp = read_c3d(shared_data / "c3d_gait_samples" / "btk_others" / "Gait.c3d").force_plates[1]
    wrench, geometry = ground_reaction_from_force_plates([fp], source="Gait.c3d", z_up=True)
    assert geometry["plate_surface_y_m"] == pytest.approx(0.0, abs=1e-6)
    assert wrench.applied_to == "feet" and wrench.expressed_in == "ground" and not wrench.point.any()
    mass = 60.0
    loaded = wrench.force[:, 1] > 0.5 * mass * 9.81
    x_reader = (fp.cop @ Z_UP_TO_Y_UP.T)[loaded, 0]
    n = wrench.time.size
    still = TimeSeries(wrench.time, np.zeros((n, 4, 3)), labels=("a", "h", "s", "w"), unit="m")
    geo = {"plate_x_range_m": (x_reader.min() + 0.05, x_reader.max() + 1.0), "plate_surface_y_m": 0.0}
    trial = PreparedTrial(time=wrench.time, markers=still, wrenches=(wrench,), available_rows=("fx", "fy", "mz"),
                          missing_rows={}, fs_hz=(n - 1) / (wrench.time[-1] - wrench.time[0]), plate_geometry=geo)
    c = check_standing_task(trial, mass_kg=mass)["checks"]["cop_outside_plate_m"]
    assert c["value"] == pytest.approx(0.05, abs=1e-9) and c["passed"] is False


def test_undetermined_segments_follow_the_three_point_rule():
    """The root needs 3 of its set markers, other segments 2 (their proximal joint centre is the third point);
    segments the set gives fewer markers keep that number."""
    from biodyn.models.markersets import load_markerset
    from biodyn.pipeline import find_undetermined_segments
    from biodyn.timeseries import TimeSeries

    ms = load_markerset("opensim_gait")
    labels = list(ms.names)
    full = TimeSeries(np.arange(3) / 100, np.zeros((3, len(labels), 3)), labels=tuple(labels), unit="m")
    assert find_undetermined_segments(ms, full) == {}
    drop = {"R.ASIS", "R.Thigh.Upper", "R.Thigh.Front", "R.Thigh.Rear", "R.Knee.Lat"}
    keep = [n for n in labels if n not in drop]
    v = np.zeros((3, len(keep), 3))
    v[:, keep.index("L.ASIS")] = np.nan  # a label present but never measured counts as absent
    part = TimeSeries(np.arange(3) / 100, v, labels=tuple(keep), unit="m")
    out = find_undetermined_segments(ms, part)
    assert set(out) == {"pelvis", "thigh_r"}
    assert out["pelvis"] == {"expected": ["R.ASIS", "L.ASIS", "V.Sacral"], "found": ["V.Sacral"]}
    assert out["thigh_r"]["found"] == ["R.Knee.Med"]


@pytest.mark.data
def test_gait18_run_with_renamed_pelvis_markers_says_so(shared_data, tmp_path):
    """eca7565: a subject01_walk1 TRC with its pelvis markers renamed ran to the end without a word. Now refused,
    naming the pelvis, the labels it expects and the unknown labels."""
    d = shared_data / "opensim_subject01_walk1" / "experimental"
    text = (d / "subject01_walk1.trc").read_text().split("\n")
    text[3] = text[3].replace("R.ASIS", "RASIS_x").replace("L.ASIS", "LASIS_x").replace("V.Sacral", "VSAC_x")
    (tmp_path / "renamed.trc").write_text("\n".join(text))
    cfg = PipelineConfig(base_dir=str(tmp_path)).replace(
        trial={"markers": "renamed.trc", "forces": str(d / "subject01_walk1_grf.mot"), "time_start_s": 0.6,
               "time_end_s": 1.0},
        subject={"mass_kg": 72.6, "height_m": 1.8}, model={"kind": "gait18"},
        inverse_dynamics={"methods": ["top_down"]}, tracking={"enabled": False}, report={"enabled": False})
    from biodyn.errors import UnknownMarkerError

    with pytest.raises(UnknownMarkerError, match=r"segment pelvis missing R\.ASIS, L\.ASIS, V\.Sacral \(found none\)"
                       r".*RASIS_x"):
        _quiet(run_pipeline, cfg, out=tmp_path / "o", quiet=True)


@settings(max_examples=examples(100), deadline=None)
@given(seed=st.integers(0, 2**32 - 1), scale=st.floats(-10.0, 10.0), shift=st.floats(-5.0, 5.0))
def test_out_of_plane_rms_ignores_where_the_plane_is(seed, scale, shift):
    """Invariant under a constant lateral offset of each marker (the plane's place in the lab, a wrist lateral of
    the hip), blind to x and y, and homogeneous of degree 1 in z."""
    from biodyn.pipeline import compute_out_of_plane_rms

    rng = np.random.default_rng(seed)
    x = rng.normal(size=(20, 4, 3))
    moved = x.copy()
    moved[..., 2] += shift * rng.normal(size=4)
    moved[..., :2] += rng.normal(size=(20, 4, 2))
    base = compute_out_of_plane_rms(x)
    assert compute_out_of_plane_rms(moved) == pytest.approx(base, rel=1e-9, abs=1e-12)
    scaled = x.copy()
    scaled[..., 2] *= scale
    assert compute_out_of_plane_rms(scaled) == pytest.approx(abs(scale) * base, rel=1e-9, abs=1e-12)
