"""`biodyn id` time windows: the default window is the recording's own span (before any padding), sample times
within half a sample of a bound count as inside, and every message names options that exist (issue 10, part 2)."""
from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from biodyn.cli import main
from biodyn.pipeline import analysis_window, resample_wrenches
from biodyn.errors import BiodynWarning, ConfigError
from biodyn.io import read_sto
from biodyn.trial import Wrench

WALK = "opensim_subject01_walk1"
RUN = "bmc_duarte_gait_and_running/opensim_running_ModSim2018"


def _wrench(t0=0.0, t1=1.0, n=301):
    t = np.linspace(t0, t1, n)
    f = np.column_stack([np.sin(3 * t), 700 + 100 * np.cos(2 * t), 0 * t])
    return Wrench(t, f, np.zeros((n, 3)), np.column_stack([t, 0 * t, 0 * t]), name="right")


def _gait2354_args(d, walk, out):
    return ["id", "--model", str(d / "OutputReference" / "subject01_simbody.osim"), "--engine", "opensim",
            "--coordinates", str(d / "OutputReference" / "subject01_walk1_ik.mot"),
            "--grf", str(walk / "experimental" / "subject01_walk1_grf.mot"),
            "--external-loads", str(d / "subject01_walk1_grf.xml"), "--out", str(out), "--quiet"]


@pytest.mark.slow  # `biodyn id` on the whole padded subject01 trial through OpenSim's processing (≈ 8 s)
def test_default_window_is_the_coordinates_span_not_the_padded_one(shared_data, tmp_path):
    """OpenSim's own example IK (0.4–1.6 s) with no --t0/--t1: failed on eca7565 ("kinematics [-0.2000, 2.2000] s
    extend beyond wrench"); now it runs over the file's span, equal to the explicit window."""
    walk = shared_data / WALK
    d = walk / "gait2354"
    main(_gait2354_args(d, walk, tmp_path / "default"))
    main(_gait2354_args(d, walk, tmp_path / "explicit") + ["--t0", "0.4", "--t1", "1.6"])
    res = json.loads((tmp_path / "default" / "results.json").read_text())
    ik = read_sto(d / "OutputReference" / "subject01_walk1_ik.mot", rotational=())
    assert res["n_frames"] == ik.n_samples == 73
    assert res["time_range_s"] == pytest.approx([ik.time[0], ik.time[-1]], abs=1e-6)
    assert res["filters"]["window_s"] == pytest.approx([0.4, 1.6], abs=1e-9)
    a = read_sto(tmp_path / "default" / "inverse_dynamics.sto", rotational=())
    b = read_sto(tmp_path / "explicit" / "inverse_dynamics.sto", rotational=())
    np.testing.assert_array_equal(a.values, b.values)
    # and it is OpenSim's own result (the reference ID of the same setup, 0.4–1.6 s)
    ref = read_sto(d / "OutputReference" / "ResultsInverseDynamics" / "inverse_dynamics.sto", rotational=())
    assert a.n_samples == ref.n_samples
    knee = ref.get("knee_angle_r_moment")
    assert np.max(np.abs(a.get("knee_angle_r_moment") - knee)) < 0.03 * np.abs(knee).max()


@pytest.mark.slow  # `biodyn id` on subject01 through OpenSim's processing (≈ 2 s)
def test_window_beyond_the_recording_is_clipped_with_a_warning(shared_data, tmp_path, capsys):
    walk = shared_data / WALK
    d = walk / "gait2354"
    main(_gait2354_args(d, walk, tmp_path / "o") + ["--t0", "0", "--t1", "1.0"])
    err = capsys.readouterr().err
    assert "warning: BiodynWarning:" in err and "--t0 0 s outside the recording [0.4000, 1.6000] s" in err
    res = json.loads((tmp_path / "o" / "results.json").read_text())
    assert res["time_range_s"][0] == pytest.approx(0.4, abs=1e-6)
    assert res["time_range_s"][1] == pytest.approx(1.0, abs=1e-6)


def test_grf_not_covering_the_window_names_existing_options(shared_data, tmp_path, capsys):
    """The GRF is cut to 0.5–1.2 s: the error names the spans and --t0/--t1 that fit both, never --time-range."""
    from biodyn.io import read_mot, write_mot

    walk = shared_data / WALK
    d = walk / "gait2354"
    grf = read_mot(walk / "experimental" / "subject01_walk1_grf.mot", rotational=())
    cut = tmp_path / "subject01_walk1_grf.mot"
    write_mot(cut, grf.slice_time(0.5, 1.2))
    args = _gait2354_args(d, walk, tmp_path / "o")
    args[args.index("--grf") + 1] = str(cut)
    with pytest.raises(SystemExit) as exc:
        main(args)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert "--time-range" not in err and "--t0 0.5000 --t1 1.2000" in err
    assert str(cut) in err and "[0.4000, 1.6000] s" in err


def test_half_a_sample_of_a_bound_counts_as_inside():
    """OpenSim resamples IK on its smallest step: the first frame is at −4.1e-7 s against a force file from 0 s."""
    w = _wrench()
    t = np.linspace(-4.1e-7, 0.72 - 4.1e-7, 109)
    (r,) = resample_wrenches([w], t)
    assert r.time[0] == t[0]
    np.testing.assert_allclose(r.force[0], w.force[0], atol=1e-9)  # the value at the file's end
    inside = (t > 0)
    np.testing.assert_allclose(r.force[inside, 1], 700 + 100 * np.cos(2 * t[inside]), atol=1e-6)
    # more than half a sample outside: refused with the fix
    late = np.linspace(-0.01, 0.5, 50)
    with pytest.raises(ConfigError, match=r"--t0 0.0000 --t1 0.5000"):
        resample_wrenches([w], late)


def test_analysis_window_defaults_clipping_and_empty():
    t = np.arange(0.4, 1.6 + 1e-9, 1 / 60)
    assert analysis_window(t) == (t[0], t[-1])
    assert analysis_window(t, (-np.inf, np.inf)) == (t[0], t[-1])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert analysis_window(t, (0.4 - 0.004, 1.0)) == (t[0], 1.0)  # within half a sample: no warning
    with pytest.warns(BiodynWarning, match="--t1 3 s outside"):
        assert analysis_window(t, (0.5, 3.0)) == (0.5, t[-1])
    with pytest.raises(ConfigError, match="no sample in the window"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", BiodynWarning)
            analysis_window(t, (2.0, 3.0))
    with pytest.raises(ConfigError, match="--t0 1 s is after --t1 0.5 s"):
        analysis_window(t, (1.0, 0.5))


@pytest.mark.slow
def test_opensim_first_frame_at_minus_4e7_is_included(shared_data, tmp_path):
    """The BMC running trial's reference ID starts at −4.1e-7 s (OpenSim's resampled grid); its GRF at 0 s. With the
    reference's own window (id_setup.xml: 0–0.72 s) biodyn gives the same 109 frames at the same times."""
    d = shared_data / RUN
    ref = read_sto(d / "ID" / "results" / "inverse_dynamics.sto", rotational=())
    from biodyn.pipeline._id_kinematics import _opensim_kinematics
    from biodyn.pipeline._id_models import load_model

    lm = load_model(str(d / "Scale" / "Rajagopal2015_scaled.osim"), engine="opensim")
    t, q, *_ = _opensim_kinematics(lm.engine, d / "IK" / "results" / "ik_output_run.mot", cutoff_hz=6.0,
                                   time_range=(0.0, 0.72))
    assert t.size == ref.n_samples == 109
    np.testing.assert_allclose(t, ref.time, atol=5e-9)  # the file prints 8 decimals
    assert t[0] < 0
    (r,) = resample_wrenches([_wrench(0.0, 0.8167, 246)], t)
    assert np.all(np.isfinite(r.force))
