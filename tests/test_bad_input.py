"""Bad input through the whole pipeline: each case raises (or warns with) a biodyn type whose message says what
is wrong and where (file, line, row, marker, frames, channel) — checked on the real code paths of the readers,
gap filling, estimator and simulation, called by :func:`biodyn.pipeline.run_pipeline`."""
from __future__ import annotations

import warnings

import numpy as np
import pytest

from _trials import edit_lines, with_nan, write_trial
from biodyn.errors import (DataGapError, GapFilledWarning, InputFileError, MissingChannelError, RankDeficientError,
                           ResampledWarning, SimulationDivergedError, TimeAxisError, UnitsWarning, UnknownMarkerError)
from biodyn.pipeline import get_backend, prepare_trial, read_trial, run_pipeline


def _run(cfg, tmp_path):
    return run_pipeline(cfg, out=tmp_path / "out", quiet=True)


def _stages_before_id(cfg):
    """The back end, the prepared trial and the IK angles: the inputs of an inverse-dynamics method."""
    backend = get_backend(cfg)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        prep = prepare_trial(read_trial(cfg), cfg, marker_names=backend.marker_names)
    q, _ = backend.inverse_kinematics(prep)
    return backend, prep, q


def _quiet_run(cfg, tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return _run(cfg, tmp_path)


def _trial_without_bands(directory, /, **changes):
    """``write_trial`` without the Monte-Carlo uncertainty bands (``band_draws = 0``), for the tests of a reader's
    warnings, the units, the plate rate, the marker names and the tracking: the bands repeat the whole filter → IK
    → ID chain ``band_draws`` times and none of these tests reads them (they are checked in
    tests/pipeline/test_pipeline.py; the gap, missing-channel and rank-deficient tests keep them)."""
    changes["inverse_dynamics"] = {"band_draws": 0, **changes.get("inverse_dynamics", {})}
    return write_trial(directory, **changes)


# ------------------------------------------------------------------------------------------------ NaN gaps
def test_short_marker_gap_is_filled_with_a_warning_naming_marker_and_frames(tmp_path):
    cfg = write_trial(tmp_path, markers=lambda m: with_nan(m, "hip", slice(60, 64)))
    with pytest.warns(GapFilledWarning, match=r"hip: frames 60–63 \(4 frames"):
        res = _run(cfg, tmp_path)
    assert any("GapFilledWarning" in n and "hip: frames 60–63" in n for n in res.results["notes"])
    # the filled trial still gives the true angles (cubic spline through a 40 ms gap of a smooth motion)
    assert max(res.results["inverse_kinematics"]["rms_vs_truth_deg"].values()) < 0.1


def test_long_marker_gap_is_an_error_naming_marker_frames_and_the_limit(tmp_path):
    cfg = write_trial(tmp_path, markers=lambda m: with_nan(m, "shoulder", slice(40, 71)), trial={"max_gap_frames": 10})
    with pytest.raises(DataGapError, match=r"trial\.trc.*fill limit of 10 frames: shoulder: frames 40–70 \(31 frames"):
        _run(cfg, tmp_path)
    # results.json is written even when the run stops: scripts read the error from it
    import json

    doc = json.loads((tmp_path / "out" / "results.json").read_text())
    assert doc["success"] is False and doc["error_type"] == "DataGapError" and "shoulder: frames 40–70" in doc["error"]


# ------------------------------------------------------------------------------------------------ plate channels
def test_missing_moment_channel_optimal_runs_on_the_rows_it_has_others_say_what_is_missing(tmp_path):
    labels = lambda g: [s for s in g.labels if s != "ground_torque_z"]  # noqa: E731
    cfg = write_trial(tmp_path, grf=lambda g: g.select(labels(g)))
    res = _quiet_run(cfg, tmp_path)
    idr = res.results["inverse_dynamics"]
    assert res.results["trial"]["plate_rows_available"] == ["fx", "fy"]
    assert res.results["trial"]["plate_rows_missing"] == {"mz": "ground_torque_z"}
    assert idr["optimal"]["success"] and idr["optimal"]["diagnostics"]["force_rows_used"] == ["fx", "fy"]
    assert idr["optimal"]["diagnostics"]["force_rows_missing"] == ["mz"]
    assert idr["top_down"]["success"]
    assert not idr["bottom_up"]["success"] and idr["bottom_up"]["error_type"] == "MissingChannelError"
    assert "missing mz (mz: ground_torque_z)" in idr["bottom_up"]["error"]
    # the residual moment cannot be graded without the measured moment: n/a, not a false pass
    mz = [r["grade"] for r in idr["top_down"]["residuals"] if r["component"] == "Mz"]
    assert mz == ["n/a", "n/a"]
    # the same error is raised by the stage itself
    backend, prep, q = _stages_before_id(cfg)
    with pytest.raises(MissingChannelError, match=r"bottom-up .* needs all plate rows fx, fy, mz; missing mz"):
        backend.inverse_dynamics(prep, q, method="bottom_up")


def test_force_file_without_ground_reaction_columns_names_the_expected_labels(tmp_path):
    cfg = write_trial(tmp_path, grf=lambda g: g.with_values(g.values, labels=tuple(f"c{i}" for i in range(9))))
    with pytest.raises(MissingChannelError, match=r"grf\.mot: no ground-reaction columns; expected OpenSim GRF labels "
                                                  r"such as ground_force_vx.*found: c0, c1"):
        _run(cfg, tmp_path)


# ------------------------------------------------------------------------------------------------ time axis
def _set_time(lines, row, value):
    """TRC data row ``row`` (0-based; data start on line 7 of a file written by write_trc) gets time ``value``."""
    i = 6 + row
    f = lines[i].split("\t")
    f[1] = value
    lines[i] = "\t".join(f)
    return lines


def test_duplicated_time_names_file_row_and_values(tmp_path):
    cfg = write_trial(tmp_path)
    edit_lines(tmp_path / "trial.trc", lambda ls: _set_time(ls, 20, ls[6 + 19].split("\t")[1]))
    with pytest.raises(TimeAxisError, match=r"trial\.trc is duplicated: row 20 has value 0\.19, which is not greater "
                                            r"than row 19 with value 0\.19"):
        _run(cfg, tmp_path)


def test_decreasing_time_names_file_row_and_values(tmp_path):
    cfg = write_trial(tmp_path)
    edit_lines(tmp_path / "grf.mot", lambda ls: ls[:60] + [ls[61], ls[60]] + ls[62:])
    with pytest.raises(TimeAxisError, match=r"grf\.mot is decreasing: row \d+ has value [\d.]+, which is not greater "
                                            r"than row \d+ with value"):
        _run(cfg, tmp_path)


# ------------------------------------------------------------------------------------------------ units
def test_mm_file_declared_as_metres_warns_and_explicit_unit_silences(tmp_path):
    cfg = _trial_without_bands(tmp_path)  # values in mm
    edit_lines(tmp_path / "trial.trc", lambda ls: ls[:2] + [ls[2].replace("\tmm\t", "\tm\t")] + ls[3:])
    with pytest.warns(UnitsWarning, match=r"trial\.trc: declares length unit 'm' but the marker magnitudes look like "
                                          r"'mm'.*to silence this warning.*trial\.length_unit"):
        _run(cfg, tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UnitsWarning)
        warnings.simplefilter("ignore", ResampledWarning)
        res = _run(cfg.replace(trial={"length_unit": "mm"}), tmp_path)
    assert max(res.results["inverse_kinematics"]["rms_vs_truth_deg"].values()) < 0.1
    np.testing.assert_allclose(res.results["inverse_dynamics"]["optimal"]["rms_moment_Nm"]["ankle"],
                               _quiet_run(_trial_without_bands(tmp_path / "m", trc_units="m"), tmp_path / "m")
                               .results["inverse_dynamics"]["optimal"]["rms_moment_Nm"]["ankle"], rtol=1e-6)


def test_undeclared_length_unit_is_guessed_with_a_warning(tmp_path):
    cfg = _trial_without_bands(tmp_path)
    edit_lines(tmp_path / "trial.trc", lambda ls: ls[:2] + [ls[2].replace("\tmm\t", "\t\t")] + ls[3:])
    with pytest.warns(UnitsWarning, match=r"trial\.trc: no length unit declared; guessed 'mm'.*silence"):
        res = _run(cfg, tmp_path)
    assert max(res.results["inverse_kinematics"]["rms_vs_truth_deg"].values()) < 0.1


def test_degrees_without_header_are_detected_and_explicit_flag_converts(tmp_path):
    def in_degrees(t):
        return t.with_values(np.where([s.startswith("q_") for s in t.labels], np.degrees(t.values), t.values))

    cfg = _trial_without_bands(tmp_path, truth=in_degrees)
    edit_lines(tmp_path / "truth.mot", lambda ls: [x for x in ls if not x.startswith("inDegrees")])
    with pytest.warns(UnitsWarning, match=r"truth\.mot: the header has no inDegrees line.*look like degrees.*"
                                          r"angle_unit='deg'.*trial\.angle_unit"):
        _run(cfg, tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UnitsWarning)
        warnings.simplefilter("ignore", ResampledWarning)
        res = _run(cfg.replace(trial={"angle_unit": "deg"}), tmp_path)
    assert max(res.results["inverse_kinematics"]["rms_vs_truth_deg"].values()) < 0.1


# ------------------------------------------------------------------------------------------------ rates
def test_plates_at_another_rate_are_resampled_and_reported(tmp_path):
    cfg = _trial_without_bands(tmp_path / "a", plate_rate_hz=1000.0)
    with pytest.warns(ResampledWarning, match=r"force plate at 1000 Hz resampled to the marker rate 100 Hz"):
        res = _run(cfg, tmp_path / "a")
    assert any("1000 Hz resampled" in n for n in res.results["notes"])
    # metamorphic: the same motion with the plate at the marker rate gives the same optimal moments (to < 0.5 N·m)
    same = _trial_without_bands(tmp_path / "b", plate_rate_hz=100.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error", ResampledWarning)
        res_b = _run(same, tmp_path / "b")
    a = np.array(res.results["series"]["moments_Nm"]["optimal"])
    b = np.array(res_b.results["series"]["moments_Nm"]["optimal"])
    assert np.sqrt(np.mean((a - b)[5:-5] ** 2)) < 0.5


def test_plate_not_covering_the_marker_time_is_an_error(tmp_path):
    cfg = write_trial(tmp_path, grf=lambda g: g.slice_time(0.0, 1.0))
    with pytest.raises(TimeAxisError, match=r"force-plate time \[0, 1\] s does not cover the marker time \[0, 2\] s"):
        _quiet_run(cfg, tmp_path)


# ------------------------------------------------------------------------------------------------ corrupt files
def test_truncated_trc_names_file_and_line(tmp_path):
    cfg = write_trial(tmp_path)
    p = tmp_path / "trial.trc"
    text = p.read_text()
    p.write_text(text[: len(text) - 40])  # cut inside the last row, no final newline
    n_lines = text[: len(text) - 40].count("\n") + 1
    with pytest.raises(InputFileError, match=rf"trial\.trc \(line {n_lines}\): the last row is cut"):
        _run(cfg, tmp_path)


def test_corrupt_value_in_trc_names_file_line_and_column(tmp_path):
    cfg = write_trial(tmp_path)

    def corrupt(ls):
        f = ls[30].split("\t")
        f[3] = "1.2.3x"
        ls[30] = "\t".join(f)
        return ls

    edit_lines(tmp_path / "trial.trc", corrupt)
    with pytest.raises(InputFileError, match=r"trial\.trc \(line 31\): toe\.Y: expected a number, found '1\.2\.3x'"):
        _run(cfg, tmp_path)


def test_truncated_mot_names_file_and_position(tmp_path):
    cfg = write_trial(tmp_path)
    edit_lines(tmp_path / "grf.mot", lambda ls: ls[:500])
    with pytest.raises(InputFileError, match=r"grf\.mot \(line \d+ \(end of file\)\): header nRows=1001 but the file "
                                             r"has \d+ data rows \(truncated\?\)"):
        _run(cfg, tmp_path)


def test_binary_garbage_as_trc_names_the_byte(tmp_path):
    cfg = write_trial(tmp_path)
    (tmp_path / "trial.trc").write_bytes(b"PathFileType\t4\n\x00\x01\x02garbage")
    with pytest.raises(InputFileError, match=r"trial\.trc \(byte 15, line 2\): contains a NUL byte"):
        _run(cfg, tmp_path)


# ------------------------------------------------------------------------------------------------ marker names
def test_marker_names_the_model_does_not_know(tmp_path):
    cfg = _trial_without_bands(tmp_path, markers=lambda m: m.with_values(m.values, labels=tuple(
        "RGTR" if s == "hip" else s for s in m.labels)))
    with pytest.raises(UnknownMarkerError, match=r"needs marker\(s\) hip which the file does not have\. Markers in the "
                                                 r"file the model does not know: toe, RGTR\. Expected names "
                                                 r"\(model\.marker_names\): ankle, hip, shoulder, wrist"):
        _run(cfg, tmp_path)
    # the fix the message suggests works
    res = _quiet_run(cfg.replace(model={"marker_names": ["ankle", "RGTR", "shoulder", "wrist"]}), tmp_path)
    assert res.success


# ------------------------------------------------------------------------------------------------ estimator
def test_rank_deficient_least_squares_is_reported_and_other_methods_run(tmp_path):
    cfg = write_trial(tmp_path, inverse_dynamics={"angle_resolution_deg": 0.0})
    res = _quiet_run(cfg, tmp_path)
    opt = res.results["inverse_dynamics"]["optimal"]
    assert not opt["success"] and opt["error_type"] == "RankDeficientError"
    assert "e_theta_rad must be > 0" in opt["error"]
    assert res.results["inverse_dynamics"]["top_down"]["success"]
    assert not res.success and "optimal" in res.message
    backend, prep, q = _stages_before_id(cfg)
    with pytest.raises(RankDeficientError, match=r"e_theta_rad must be > 0 \(weights are 1/Δs²\)"):
        backend.inverse_dynamics(prep, q, method="optimal")


# ------------------------------------------------------------------------------------------------ simulation
def test_diverging_simulation_is_reported_with_time_and_coordinate(tmp_path):
    tracking = {"enabled": True, "drives": ["open_loop"], "divergence_threshold_rad": 0.002, "dt_s": 0.002}
    cfg = _trial_without_bands(tmp_path, tracking=tracking)
    res = _quiet_run(cfg, tmp_path)
    run = res.results["tracking"]["drives"]["open_loop"]
    assert run["completed"] is False and 0.0 < run["diverged_at_s"] < 2.0
    assert run["diagnostics"]["diverged_coordinate"].split(": ")[1] in ("ankle", "hip", "shoulder")
    with pytest.raises(SimulationDivergedError, match=r"drive 'open_loop' diverged at t = [\d.]+ s \(\w+: \w+; "
                                                      r"threshold 0\.002 rad\)"):
        _quiet_run(cfg.replace(tracking={"fail_on_divergence": True}), tmp_path)


# ------------------------------------------------------------------------------------------------ C3D
_GAIT = ("c3d_gait_samples", "btk_others", "Gait.c3d")


def _c3d_setup(tmp_path, c3d, **trial):
    from biodyn.pipeline import PipelineConfig

    return PipelineConfig(base_dir=str(tmp_path)).replace(
        trial={"markers": str(c3d), "vertical_axis": "z", "time_start_s": 1.4, "time_end_s": 3.2, **trial},
        inverse_dynamics={"band_draws": 0}, tracking={"enabled": False}, report={"enabled": False})


@pytest.mark.data
def test_c3d_marker_names_the_model_does_not_know(shared_data, tmp_path):
    cfg = _c3d_setup(tmp_path, shared_data.joinpath(*_GAIT))
    with pytest.raises(UnknownMarkerError, match=r"Gait\.c3d: the model needs marker\(s\) ankle, hip, shoulder, "
                                                 r"wrist .*does not know: RSHO, ROFF, RELB, RWRI"):
        _quiet_run(cfg, tmp_path)
    # mapped onto the file's names the pipeline runs on the real C3D: two plates at 1000 Hz summed and resampled
    cfg = cfg.replace(model={"marker_names": ["RANK", "RASI", "RSHO", "RWRI"]})
    with pytest.warns(ResampledWarning, match=r"Gait\.c3d: force plate at 1000 Hz resampled to the marker rate 100 Hz"):
        res = _run(cfg, tmp_path)
    assert res.results["trial"]["plate_rows_available"] == ["fx", "fy", "mz"]
    assert res.results["trial"]["n_frames"] == 181


@pytest.mark.data
def test_c3d_edge_gap_names_marker_frames_and_the_set_up_keys(shared_data, tmp_path):
    cfg = _c3d_setup(tmp_path, shared_data.joinpath(*_GAIT), time_start_s=-np.inf, time_end_s=np.inf)
    cfg = cfg.replace(model={"marker_names": ["RANK", "RASI", "RSHO", "RWRI"]})
    with pytest.raises(DataGapError, match=r"Gait\.c3d: gap at the start/end of the trial.*RANK: frames 0–132 "
                                           r"\(133 frames.*trial\.time_start_s"):
        _quiet_run(cfg, tmp_path)


@pytest.mark.data
def test_truncated_c3d_names_file_and_byte(shared_data, tmp_path):
    data = shared_data.joinpath(*_GAIT).read_bytes()
    cut = tmp_path / "cut.c3d"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(InputFileError, match=r"cut\.c3d \(frame \d+, byte \d+\): data block truncated"):
        _quiet_run(_c3d_setup(tmp_path, cut), tmp_path)
