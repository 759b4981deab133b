"""Conventional Gait Model variants: the offset chord (ThighRotation/ShankRotation), Hara's hip centre, AnkleAbAdd,
the tibial torsion's sign, and walk.c3d's own pyCGM2 joint centres and segment axes."""
from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from _tiers import examples
from hypothesis import given, settings
from hypothesis import strategies as st

from biodyn.errors import ConfigError
from biodyn.models.marker_model import (
    MODELS,
    SubjectMeasurements,
    build_marker_model,
    chord_joint_centre,
    declared_cgm_model,
    hip_joint_centres,
    offset_chord_joint_centre,
)
from biodyn.models.marker_model import _wand_azimuth as wand_azimuth
from biodyn.timeseries import TimeSeries

PIG = {"Bodymass": 70.0, "Height": 1750.0, "LLegLength": 900.0, "RLegLength": 880.0, "LKneeWidth": 100.0,
       "RKneeWidth": 100.0, "LAnkleWidth": 70.0, "RAnkleWidth": 70.0, "InterAsisDistance": 240.0,
       "LStaticPlantFlex": 0.1, "RStaticPlantFlex": 0.1, "LStaticRotOff": 0.0, "RStaticRotOff": 0.0}


def _pelvis_markers(n=3):
    lab = {"LASI": [0.0, 0.12, 1.0], "RASI": [0.0, -0.12, 1.0], "LPSI": [-0.16, 0.04, 1.0],
           "RPSI": [-0.16, -0.04, 1.0]}
    v = np.repeat(np.array(list(lab.values()))[None], n, axis=0)
    return TimeSeries(np.arange(n) / 100.0, v, labels=tuple(lab), unit="m", frame="lab")


def _leg(side):
    """A left/right knee: HJC above, KNE lateral (±Y), a thigh wand on the lateral side, 1 frame."""
    S = 1.0 if side == "L" else -1.0
    hjc = np.array([[0.0, 0.0, 0.42]])
    kne = np.array([[0.0, S * 0.057, 0.0]])
    thi = np.array([[0.0, S * 0.10, 0.22]])
    return thi, hjc, kne


@settings(max_examples=examples(40), deadline=None)
@given(st.floats(-2.5, 2.5), st.sampled_from("LR"))
def test_offset_chord_puts_the_wand_at_the_offset(offset, side):
    """|J − KNE| = δ, the angle HJC–J–KNE right, and the wand's azimuth about J→HJC from J→KNE = the offset."""
    thi, hjc, kne = _leg(side)
    delta = 0.057
    j = offset_chord_joint_centre(thi, hjc, kne, delta, offset, side)
    assert np.linalg.norm(j - kne) == pytest.approx(delta, abs=1e-9)
    assert float(np.dot((hjc - j)[0], (kne - j)[0])) == pytest.approx(0.0, abs=1e-9)
    az = float(wand_azimuth(j, thi, hjc, kne, side)[0])
    assert math.remainder(az - offset, 2 * math.pi) == pytest.approx(0.0, abs=1e-5)


def test_offset_zero_is_the_plain_chord_and_the_sign_is_side_symmetric():
    for side in "LR":
        thi, hjc, kne = _leg(side)
        np.testing.assert_array_equal(offset_chord_joint_centre(thi, hjc, kne, 0.057, 0.0, side),
                                      chord_joint_centre(thi, hjc, kne, 0.057))
    # a wand on the front of the thigh (azimuth −90°, pyCGM2's patella sets): the same offset on both sides
    # gives mirror-image centres
    jl = offset_chord_joint_centre(*_leg("L"), 0.057, -math.pi / 2, "L")
    jr = offset_chord_joint_centre(*_leg("R"), 0.057, -math.pi / 2, "R")
    np.testing.assert_allclose(jl * [1, -1, 1], jr, atol=1e-9)
    assert float(wand_azimuth(jl, *_leg("L"), "L")[0]) == pytest.approx(-math.pi / 2, abs=1e-5)
    assert np.linalg.norm(jl - chord_joint_centre(*_leg("L"), 0.057)) > 0.05  # a quarter turn on the circle


def test_hara_hip_centre_by_hand():
    """Hara et al. 2016 as pyCGM2 applies it (mm, pelvis frame = lab axes, mid-ASIS at z = 1 m)."""
    meas = SubjectMeasurements.from_mapping(PIG)
    hjc = hip_joint_centres(_pelvis_markers(), meas, method="hara")
    for s, S, L in (("L", 1.0, 900.0), ("R", -1.0, 880.0)):
        x, y, z = 11.0 - 0.063 * L - 7.0 - 2.0, S * (8.0 + 0.086 * L), -9.0 - 0.078 * L
        np.testing.assert_allclose(hjc[s][0], np.array([x, y, 1000.0 + z]) * 1e-3, atol=1e-12)


def test_measurements_read_the_offsets_and_unknown_model_is_a_one_line_error():
    m = SubjectMeasurements.from_mapping({**PIG, "LThighRotation": -1.74, "RShankRotation": -0.16,
                                          "LAnkleAbAdd": 0.2})
    assert m.thigh_rotation_rad == {"L": -1.74, "R": 0.0}
    assert m.shank_rotation_rad == {"L": 0.0, "R": -0.16} and m.ankle_abadd_rad["L"] == 0.2
    assert set(MODELS) == {"cgm1.0", "cgm1.1", "cgm2.1"}
    with pytest.raises(ConfigError, match="model must be one of cgm1.0, cgm1.1, cgm2.1; found 'pig'"):
        build_marker_model(_pelvis_markers(), m, model="pig")


@pytest.fixture(scope="module")
def walk(shared_data):
    from biodyn.reproduce.plug_in_gait import _read

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return _read(shared_data / "c3d_gait_samples/kineticstoolkit/walk.c3d.zip", with_model=True)


@pytest.mark.data
def test_walk_names_cgm21_and_its_centres_and_tibia_are_the_offset_construction(walk):
    """walk.c3d (labelled with pyCGM2's CGM 2.1 template, processed by Plug-in Gait): its LKJC/LAJC points and its tibia segment (LTIO/LTIA/LTIL/LTIP) are the offset chord
    with its PROCESSING ThighRotation/ShankRotation/AnkleAbAdd, 9.5 mm markers, and the ankle-axis tibia turned
    by S·TibialTorsion; with the 14 mm default or no offsets the centres are millimetres to centimetres off."""
    from biodyn.dynamics.clinical_gait import compute_clinical_gait

    trial, declared = walk
    assert declared["model"] == "cgm1.0" and declared["named"] == "cgm2.1" and "CGM21" in declared["why"]
    raw = trial.markers
    meas = SubjectMeasurements.from_mapping({**trial.subject.extra, "MarkerDiameter": 9.5})
    cg = compute_clinical_gait(trial, measurements=meas, model="cgm1.0", inertia="plug-in-gait")
    sel = cg.frames
    for s in "LR":
        for j in ("KJC", "AJC"):
            d = np.linalg.norm(cg.model.joint_centres[s + j] - raw.get(s + j)[sel], axis=1)
            assert np.nanmedian(d) < 0.5e-3, (s, j, np.nanmedian(d))
        o, a, lft, prx = (raw.get(f"{s}TI{c}")[sel] for c in "OALP")
        R_file = np.stack([(v - o) / np.linalg.norm(v - o, axis=1, keepdims=True) for v in (a, lft, prx)], axis=-1)
        for name, expect in (("tibia_untorsioned", 1.0), ("tibia", None)):
            rel = np.einsum("nji,njk->nik", cg.model.segments[f"{s}_{name}"].rotation, R_file)
            ang = np.degrees(np.arccos(np.clip((np.trace(rel, axis1=1, axis2=2) - 1) / 2, -1, 1)))
            if expect is not None:
                assert np.nanmedian(ang) < expect, (s, name, np.nanmedian(ang))
            else:  # the ankle-axis tibia differs by the file's tibial torsion
                tt = abs(math.degrees(trial.subject.extra[s + "TibialTorsion"]))
                assert np.nanmedian(ang) == pytest.approx(tt, abs=1.0)
    plain = compute_clinical_gait(trial, model="cgm1.0", inertia="plug-in-gait")  # 14 mm markers
    d = np.linalg.norm(plain.model.joint_centres["LKJC"] - raw.get("LKJC")[sel], axis=1)
    assert 1.5e-3 < np.nanmedian(d) < 5e-3


def test_the_processing_model_is_read_from_the_marker_set_and_the_parameter_names():
    """A pyCGM2 marker set names the variant when the subject carries pyCGM2's measurement names (LeftLegLength …);
    with only Plug-in Gait's (LLegLength …) pyCGM2 could not have read them: Plug-in Gait (CGM 1.0) processed it."""
    cgm21 = ["pyCGM2-LowerLimb_CGM21"]
    pycgm2 = {"Bodymass": 70.0, "LeftLegLength": 900.0, "RightLegLength": 900.0, "LeftKneeWidth": 100.0}
    assert declared_cgm_model(cgm21) == {"model": "cgm2.1", "why": "SUBJECTS:MARKER_SETS = 'pyCGM2-LowerLimb_CGM21'"}
    assert declared_cgm_model(cgm21, parameters=pycgm2)["model"] == "cgm2.1"
    assert declared_cgm_model(cgm21, parameters={**PIG, **pycgm2})["model"] == "cgm2.1"  # both: pyCGM2 wrote it
    pig = declared_cgm_model(cgm21, parameters=PIG)
    assert pig["model"] == "cgm1.0" and pig["named"] == "cgm2.1"
    assert "LKneeWidth, LLegLength, RKneeWidth, RLegLength" in pig["why"] and "Plug-in Gait" in pig["why"]
    assert declared_cgm_model(["PlugInGait"], parameters=PIG) == {
        "model": "cgm1.0", "why": "no pyCGM2 marker set in SUBJECTS:MARKER_SETS ('PlugInGait'): Plug-in Gait (CGM 1.0)"}
    assert "named" not in declared_cgm_model(["pyCGM2-LowerLimb_CGM1_medial"], parameters=PIG)


@pytest.mark.data
def test_walk_knee_kinetics_are_in_the_untorsioned_tibia_as_plug_in_gait_writes_them(walk):
    """What wrote walk.c3d's knee outputs: its LKneeForce is the knee force per kg in the untorsioned tibia's axes
    (Plug-in Gait, pyCGM2's CGM 1.0: distal = its "Shank Proximal"), not in the ankle-axis tibia (pyCGM2 CGM ≥ 1.1's
    distal "Shank") nor on the JCS axes (its CGM 2.1 default, e1 = the femur's flexion axis); the hip centre is
    Davis', 0.1 mm from its LFEP, not Hara's. The declared model reproduces its knee moment to < 2 % of its peak."""
    from biodyn.dynamics.clinical_gait import compute_clinical_gait
    from biodyn.kinematics.jcs import jcs_axes

    trial, declared = walk
    meas = SubjectMeasurements.from_mapping({**trial.subject.extra, "MarkerDiameter": 9.5})
    cg = compute_clinical_gait(trial, measurements=meas, model=declared["model"], inertia="plug-in-gait")
    hara = compute_clinical_gait(trial, measurements=meas, model=declared["named"], inertia="plug-in-gait")
    out, sel, seg = trial.markers.meta["model_outputs"], cg.frames, cg.model.segments
    for s in "LR":
        ref = out[f"{s}KneeForce"][sel]
        loads = cg.loads[s + "Knee"]
        f = loads.force / meas.mass_kg
        ok = cg.measured[s] & (np.abs(ref).sum(axis=1) > 0)
        ok &= np.linalg.norm(f, axis=1) > 1.0  # loaded by biodyn (the file leaves a plate off the right foot)
        ok &= np.linalg.norm(ref, axis=1) > 1.0
        peak = np.abs(ref[ok]).max(axis=0)

        def rms_pct(est):
            return 100 * np.sqrt(np.mean((est[ok] - ref[ok]) ** 2, axis=0)) / peak

        untors = np.einsum("nji,nj->ni", seg[f"{s}_tibia_untorsioned"].rotation, f)
        ankle_axis = np.einsum("nji,nj->ni", seg[f"{s}_tibia"].rotation, f)
        e = np.einsum("nji,nj->ni", jcs_axes(seg[f"{s}_femur"].rotation, seg[f"{s}_tibia"].rotation, joint="knee"), f)
        # pyCGM2's knee force on the JCS (its e2 = e3 × e1 = −biodyn's): X = −F·e2 (pyCGM2), Y = F·e1, Z = F·e3
        jcs = np.stack([e[:, 1], e[:, 0], e[:, 2]], axis=1)
        assert rms_pct(untors).max() < 2.0, (s, rms_pct(untors))  # measured 1.2 % (L), 0.7 % (R)
        # the medio-lateral component (Y) tells the frames apart: measured 54/84 % (ankle axis), 49/26 % (JCS)
        assert rms_pct(ankle_axis)[1] > 20.0 and rms_pct(jcs)[1] > 15.0, (rms_pct(ankle_axis), rms_pct(jcs))
        fep = trial.markers.get(f"{s}FEP")[sel]
        assert np.nanmedian(np.linalg.norm(cg.model.joint_centres[s + "HJC"] - fep, axis=1)) < 0.5e-3
        assert np.nanmedian(np.linalg.norm(hara.model.joint_centres[s + "HJC"] - fep, axis=1)) > 15e-3
        mom, refm = cg.moments[f"{s}KneeMoment"][:, 0], out[f"{s}KneeMoment"][sel, 0] / 1000.0
        assert 100 * np.sqrt(np.mean((mom[ok] - refm[ok]) ** 2)) / np.abs(refm[ok]).max() < 2.0
