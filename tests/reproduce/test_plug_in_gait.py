"""biodyn reproduce plug-in-gait: biodyn's Plug-in Gait model against Vicon's/pyCGM2's outputs in the same files."""
from __future__ import annotations

import json

import pytest

pytestmark = [pytest.mark.data, pytest.mark.slow]  # the whole reproduction (three trials, ≈ 25 s)


@pytest.fixture(scope="module")
def results(shared_data, tmp_path_factory):
    from biodyn.cli import main

    out = tmp_path_factory.mktemp("pig")
    main(["reproduce", "plug-in-gait", "--data", str(shared_data), "--out", str(out), "--quiet"])
    return json.loads((out / "results.json").read_text()), (out / "table.txt").read_text()


def _floor(res, file, side, joint, quantity):
    rows = [f for f in res["floors"] if f["file"] == file and f["side"] == side and f["joint"] == joint
            and f["quantity"].startswith(quantity)]
    assert len(rows) == 1, (file, side, joint, quantity)
    return rows[0]


@pytest.mark.parametrize("file", ["PiG_Motion3_FF", "FunctionalWalk"])
def test_vicon_files_meet_every_floor(results, file):
    res, _ = results
    rows = [f for f in res["floors"] if f["file"] == file]
    assert len(rows) == (18 if file == "PiG_Motion3_FF" else 12)
    assert all(f["met"] for f in rows), [f for f in rows if not f["met"]]


def test_vicon_files_numbers(results):
    res, _ = results
    pig = res["files"]["PiG_Motion3_FF"]
    for s in "LR":
        for j in ("Hip", "Knee", "Ankle"):
            m = pig["moments"][s][j]["X"]
            assert m["rms_pct_peak"] < 5.0 and m["r"] > 0.99, (s, j, m)
            assert res["files"]["FunctionalWalk"]["moments_vs_pig_lowpass"][s][j]["X"]["r"] > 0.95
        for jc in ("HJC", "KJC", "AJC"):  # the 6 Hz filter moves the centres by < 1 mm
            assert pig["joint_centre_distance_mm"][s + jc]["median_mm"] < 1.0
            assert res["files"]["FunctionalWalk"]["joint_centre_distance_mm"][s + jc]["median_mm"] < 1.0


def test_walk_is_read_as_plug_in_gait_and_its_named_cgm21_beside(results):
    """walk.c3d names pyCGM2's CGM2.1 marker set, but its PROCESSING carries Plug-in Gait's measurement names: the
    floors are on CGM 1.0 (Davis HJC, knee in the untorsioned tibia, distal-axes moments), whose centres and tibia
    are the file's own and which meets every floor; the CGM 2.1 the marker set names is reported beside it (Hara
    HJC 15-30 mm off the file's LFEP, the ankle-axis tibia > 15 deg off its LTIO/A/L/P), and results.json says why."""
    res, table = results
    w = res["files"]["walk"]
    assert w["model"]["model"] == "cgm1.0" and res["floors_model"]["walk"] == "cgm1.0"
    assert w["model"]["named"] == "cgm2.1" and "LLegLength" in w["model"]["why"]
    alt = w["other_model"]
    assert alt["model"]["model"] == "cgm2.1"
    for s in "LR":
        assert 15.0 < alt["joint_centre_distance_mm"][s + "HJC"]["median_mm"] < 30.0  # Hara, not the file's
        for jc in ("HJC", "KJC", "AJC"):
            assert w["joint_centre_distance_mm"][s + jc]["median_mm"] < 0.5
        assert w["segment_frames_vs_file_deg"][s + "_knee_tibia"]["median_deg"] < 1.0
        assert alt["segment_frames_vs_file_deg"][s + "_knee_tibia"]["median_deg"] > 15.0
        for j in ("Hip", "Knee", "Ankle"):
            assert w["moments"][s][j]["X"]["rms_pct_peak"] < 3.0 and w["moments"][s][j]["X"]["r"] > 0.99
            assert w["angles"][s][j]["X"]["rms"] < 0.5
    for s in "LR":  # the file's knee force is in the untorsioned tibia's axes, not the ankle-axis tibia's or JCS
        kf = w["knee_force_axes_vs_file"][s]
        assert max(kf["tibia_untorsioned"][c]["rms_pct_peak"] for c in "XYZ") < 2.0
        assert kf["tibia_ankle_axis"]["Y"]["rms_pct_peak"] > 20.0 and kf["jcs_pycgm2"]["Y"]["rms_pct_peak"] > 15.0
    assert "the file's knee force vs biodyn's on" in table
    rows = [f for f in res["floors"] if f["file"] == "walk"]
    assert len(rows) == 18 and all(f["met"] for f in rows)
    other = res["floors_with_the_other_model"]
    assert len(other) == 18 and {f["model"] for f in other} == {"cgm2.1"}
    assert res["floors_with_the_other_model_met"] == sum(f["met"] for f in other)
    assert w["measurements_override"]["values"] == {"MarkerDiameter": 9.5}
    n_bad = res["floors_total"] - res["floors_met"]
    assert n_bad == sum(not f["met"] for f in res["floors"]) and f"floors met: {res['floors_met']} of" in table
    assert table.count("NOT met") == n_bad and "walk cgm2.1" in table


def test_upper_body_is_said_not_validated(results):
    """No file has Plug-in Gait's upper-body outputs: results.json and the table say so, naming the files that
    have the upper-body markers."""
    res, table = results
    ub = res["upper_body"]
    assert ub["validated"] is False and "FunctionalWalk.c3d" in ub["why"]
    fw = ub["files"]["btk_others/FunctionalWalk.c3d"]
    assert len(fw["markers"]) == 12 and not fw["pig_outputs"]
    assert fw["markers_with_data"] == [] and "hold no data for them" in ub["why"]  # labelled, never seen
    assert "synthetic geometry only" in ub["why"]
    assert "upper body (shoulder/elbow/wrist centres): NOT validated" in table
