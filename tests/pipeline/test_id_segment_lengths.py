"""`load_model("18seg", ...)` on a Plug-in Gait C3D: thighs, shanks and hip width from the marker-defined joint
centres (issue 11 part 1), said in ``info["segment_lengths"]``; a non-C3D trial keeps the height-scaled model."""
from __future__ import annotations

import warnings

import numpy as np
import pytest

from biodyn.io import read_c3d
from biodyn.pipeline._id_models import load_model

PIG = "c3d_gait_samples/btk_PiG"
WALK = "opensim_subject01_walk1/experimental"


def _lengths(spec, side):
    return -spec.segment(f"shank_{side}").joint_offset[1], -spec.segment(f"hindfoot_{side}").joint_offset[1]


@pytest.mark.data
@pytest.mark.slow
def test_plug_in_gait_trial_gives_the_model_its_joint_centre_lengths(shared_data):
    """The 57-DOF model's thigh/shank = the median distances of the file's own PiG centres (LFEP/LFEO/LTIO)."""
    trial = shared_data / PIG / "PiG_Motion3_FF.c3d"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        lm = load_model("18seg", height_m=1.76, mass_kg=74.0, markers=trial,
                        static=shared_data / PIG / "PiG_Calibration3_FF.c3d")
        m = read_c3d(trial).markers
    sl = lm.info["segment_lengths"]
    assert sl["source"] == "marker-defined joint centres" and "PiG_Motion3_FF.c3d (motion trial" in sl["why"]

    def med(a, b):
        return float(np.nanmedian(np.linalg.norm(m.get(a) - m.get(b), axis=1)))

    spec = lm.engine.spec
    for s in "LR":
        thigh, shank = _lengths(spec, s.lower())
        assert thigh == pytest.approx(med(s + "FEP", s + "FEO"), abs=5e-4)
        assert shank == pytest.approx(med(s + "FEO", s + "TIO"), abs=5e-4)
    hip = 2 * spec.segment("thigh_r").joint_offset[2]
    assert hip == pytest.approx(med("LFEP", "RFEP"), abs=5e-4)
    # the feet from the static trial: heel → toe markers less a radius, the ankle centres above the floor
    assert "the feet from the static trial (PiG_Calibration3_FF.c3d)" in sl["why"]
    for s, foot, ankle in (("L", 0.2263, 0.0609), ("R", 0.2330, 0.0661)):  # measured on PiG_Calibration3_FF.c3d
        assert sl["foot_m"][s] == pytest.approx(foot, abs=1e-3) and sl["ankle_height_m"][s] == pytest.approx(
            ankle, abs=1e-3)
        side = s.lower()
        assert -spec.points[f"hindfoot_{side}"]["heel"][1] == pytest.approx(sl["ankle_height_m"][s], abs=1e-12)
    assert spec.total_mass == pytest.approx(74.0, abs=1e-9)
    # the static calibration is placed on that model, its hip/knee/ankle centres held at the marker-defined ones
    # of the static trial (the model's fixed lengths and the static's centres agree to a few mm on this subject)
    cj = lm.info["calibration_joint_centres"]
    assert "PiG_Calibration3_FF.c3d" in cj["why"] and set(cj["distance_after_m"]) == {
        f"{s}{j}" for s in "LR" for j in ("HJC", "KJC", "AJC")}
    assert max(cj["distance_after_m"].values()) < 0.015
    assert lm.info["calibration_rms_after_m"] < 0.01 and lm.info["markerset"] == "plug_in_gait_lower"
    assert not [n for n in lm.markerset.names if n.startswith("biodyn_jc_")]  # the virtual centres stay out of IK


@pytest.mark.data
def test_a_trc_trial_keeps_the_height_scaled_model_and_says_nothing_new(shared_data):
    """No PiG C3D: the de Leva lengths of the stature and no ``segment_lengths`` key (results.json unchanged)."""
    from biodyn.models.segments18 import segments18_spec

    lm = load_model("18seg", height_m=1.8034, mass_kg=72.6, static=shared_data / WALK / "subject01_static.trc")
    assert "segment_lengths" not in lm.info and "calibration_joint_centres" not in lm.info
    ref = segments18_spec(height_m=1.8034, mass_kg=72.6)
    assert lm.engine.spec.segments == ref.segments


@pytest.mark.data
def test_a_c3d_without_the_plug_in_gait_set_says_the_lengths_come_from_the_height(shared_data):
    """A C3D without the Plug-in Gait landmarks/measurements: the height model, and why, in ``segment_lengths``."""
    from biodyn.pipeline._id_subject import _marker_defined_lengths

    lengths, info = _marker_defined_lengths(shared_data / "c3d_gait_samples/c3dorg_sample01/Eb015pi.c3d",
                                            static=False)
    assert lengths is None and info["source"] == "height" and "Eb015pi.c3d: no marker-defined" in info["why"]
