"""The gait-18seg reproduction (issue 3 part 7): floors on IK error and on the optimal/ID residual ratio."""
from __future__ import annotations

import json

import pytest

from biodyn.reproduce import gait_18seg


@pytest.mark.slow
def test_gait_18seg_floors(shared_data, tmp_path):
    res = gait_18seg.run(out=tmp_path, data=shared_data / "opensim_subject01_walk1", quiet=True)
    on_disk = json.loads((tmp_path / "results.json").read_text())
    assert on_disk["ik_marker_rms_m"] == pytest.approx(res["ik_marker_rms_m"])
    assert res["ik_marker_rms_m"] <= gait_18seg.FLOORS["ik_marker_rms_m"]
    assert res["ik_marker_max_m"] <= gait_18seg.FLOORS["ik_marker_max_m"]
    r = res["residual_rms"]
    for k in ("force_N", "moment_Nm"):
        assert r["optimal"][k] <= 0.10 * r["id"][k]
    # top-down residual force is the whole ground reaction: about body weight (72.6 kg) on average
    assert 600.0 < r["top_down"]["force_N"] < 850.0
    for k in ("hip_flexion_r", "knee_angle_r", "ankle_angle_r"):
        assert res["moment_rms_diff_vs_opensim_Nm"][k] < res["opensim_peak_abs_moment_Nm"][k]
    assert (tmp_path / "report.html").exists()
