"""``biodyn reproduce contact-gait`` on subject01_walk1 (issue 13 parts 2–4): the results.json keys of the issue and
every floor of parts 2 and 3.

One module-scoped run (≈ 60 s CPU: ``biodyn id``, the contact fit on every third frame with the gait layout —
metatarsal spheres on the hindfoot, a toe sphere, the belt speed fitted, friction per sphere — and 1233 trapezoidal
steps on the fitted belt). Measured (load ~11): fit GRF RMS right x 3.23 / y 7.06 / z 4.14, left 4.34 / 9.33 / 4.56
% BW, COP 1.74 / 2.82 cm; tracking completed, lumbar point 1.77 cm, largest segment angle 2.01° (head), residual force
1.52 % BW RMS, residual moment 4.70 N·m RMS, GRF vs measured (both feet) x 5.7 / y 9.2 / z 2.9 % BW RMS.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from biodyn.reproduce import contact_gait

pytestmark = [pytest.mark.data, pytest.mark.slow]


@pytest.fixture(scope="module")
def results(shared_data, tmp_path_factory):
    out = tmp_path_factory.mktemp("contact_gait")
    contact_gait.run(out=out, data=shared_data, quiet=True)
    assert (out / "report.html").stat().st_size > 50_000  # four figures embedded
    assert (out / "contact_model.toml").is_file()
    return json.loads((out / "results.json").read_text())


def test_results_have_the_keys_of_the_issue(results):
    cf = results["contact_fit"]
    assert set(cf) == {"grf_rms_pct_bw", "cop_rms_m"}
    assert set(cf["grf_rms_pct_bw"]) == {"right", "left"} == set(cf["cop_rms_m"])
    assert all(set(cf["grf_rms_pct_bw"][s]) == {"x", "y", "z"} for s in ("right", "left"))
    tr = results["tracking"]
    assert set(tr) == {"completed", "max_position_error_m", "max_orientation_error_rad", "residual_force_rms_pct_bw",
                       "residual_moment_rms_Nm", "grf_rms_pct_bw", "realtime_factor"}
    assert set(tr["grf_rms_pct_bw"]) == {"x", "y", "z"}
    assert tr["realtime_factor"] > 0


def test_contact_fit_meets_the_vertical_mediolateral_and_cop_floors(results):
    cf = results["contact_fit"]
    for side in ("right", "left"):
        assert cf["grf_rms_pct_bw"][side]["y"] <= 10.0
        assert cf["grf_rms_pct_bw"][side]["z"] <= 5.0
        assert cf["cop_rms_m"][side] <= 0.03


def test_tracking_with_contact_meets_the_kinematic_and_residual_floors(results):
    tr = results["tracking"]
    assert tr["completed"] is True
    assert tr["max_position_error_m"] <= 0.02
    assert tr["max_orientation_error_rad"] <= np.radians(3.0)
    assert tr["residual_force_rms_pct_bw"] <= 5.0
    assert tr["residual_moment_rms_Nm"] <= 10.0
    assert tr["grf_rms_pct_bw"]["x"] <= 10.0 and tr["grf_rms_pct_bw"]["z"] <= 5.0


def test_tracking_with_contact_meets_the_vertical_grf_floor(results):
    assert results["tracking"]["grf_rms_pct_bw"]["y"] <= 10.0


def test_contact_fit_meets_the_anteroposterior_floor(results):
    cf = results["contact_fit"]
    for side in ("right", "left"):
        assert cf["grf_rms_pct_bw"][side]["x"] <= 5.0


def test_floors_record_says_every_floor_is_met(results):
    floors = results["floors"]
    assert len(floors) == 8 + 6  # per foot x, y, z, COP; tracking: completed, 4 kinematic/residual, vertical GRF
    assert all(f["met"] is True for f in floors.values())
    assert results["floors_met"] is True
    # the recorded values are the reported ones
    left_x = results["contact_fit"]["grf_rms_pct_bw"]["left"]["x"]
    assert floors["contact_fit.grf_rms_pct_bw.x (left)"]["value"] == left_x
    assert floors["tracking.grf_rms_pct_bw.y"]["value"] == results["tracking"]["grf_rms_pct_bw"]["y"]


def test_tracking_runs_on_the_fitted_belt(results):
    belt = results["tracking_details"]["floor"]["belt_velocity_m_s"]
    assert belt == results["contact_fit_details"]["belt_velocity_m_s"]
    assert -1.19 < belt[0] < -1.15  # fitted; the foot-point estimate is −1.135 m/s
