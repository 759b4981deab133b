"""The Plug-in Gait marker-defined model: chord construction, Davis hip centre, measurements, and PiG's own points."""
from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from _tiers import examples
from hypothesis import given, settings
from hypothesis import strategies as st

from biodyn.errors import BiodynWarning, ConfigError
from biodyn.models.marker_model import (
    SubjectMeasurements,
    build_marker_model,
    calibrate_foot_offsets,
    chord_joint_centre,
    hip_joint_centres,
    segment_inertia,
)
from biodyn.timeseries import TimeSeries

PIG = {"Bodymass": 70.0, "Height": 1750.0, "LLegLength": 900.0, "RLegLength": 900.0, "LKneeWidth": 100.0,
       "RKneeWidth": 100.0, "LAnkleWidth": 70.0, "RAnkleWidth": 70.0, "InterAsisDistance": 240.0,
       "LAsisTrocanterDistance": 70.0, "RAsisTrocanterDistance": 70.0, "LStaticPlantFlex": 0.1,
       "RStaticPlantFlex": 0.1, "LStaticRotOff": 0.0, "RStaticRotOff": 0.0}


def test_chord_known_geometry():
    """J at the origin, C lateral at δ, B above J: the construction returns J, on the side opposite the wand."""
    delta = 0.057
    C, B = np.array([0.0, delta, 0.0]), np.array([0.0, 0.0, 0.42])
    A = np.array([0.0, 0.12, 0.25])  # wand lateral of the line BC
    np.testing.assert_allclose(chord_joint_centre(A, B, C, delta), [0.0, 0.0, 0.0], atol=1e-12)


vec = st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3).map(np.array)


@settings(max_examples=examples(60), deadline=None)
@given(vec, vec, vec, st.floats(0.05, 0.95))
def test_chord_properties(a, b, c, frac):
    """|J − C| = δ, angle B J C right, J in the plane (A, B, C), on the other side of line BC than A."""
    bc = np.linalg.norm(b - c)
    n = np.cross(a - c, b - c)
    if bc < 1e-2 or np.linalg.norm(n) < 1e-3 * bc * np.linalg.norm(a - c) or np.linalg.norm(n) < 1e-4:
        return
    delta = frac * bc
    j = chord_joint_centre(a, b, c, delta)
    assert np.linalg.norm(j - c) == pytest.approx(delta, rel=1e-9)
    assert (b - j) @ (c - j) == pytest.approx(0.0, abs=1e-9)
    assert (j - c) @ n / np.linalg.norm(n) == pytest.approx(0.0, abs=1e-9)
    u = (b - c) / bc
    perp = lambda p: (p - c) - ((p - c) @ u) * u
    assert perp(j) @ perp(a) < 0


def _pelvis_markers(n=3):
    lab = {"LASI": [0.0, 0.12, 1.0], "RASI": [0.0, -0.12, 1.0], "LPSI": [-0.16, 0.04, 1.0],
           "RPSI": [-0.16, -0.04, 1.0]}
    v = np.repeat(np.array(list(lab.values()))[None], n, axis=0)
    return TimeSeries(np.arange(n) / 100.0, v, labels=tuple(lab), unit="m", frame="lab")


def test_davis_hip_centre_by_hand():
    """Davis 1991 as Plug-in Gait writes it, pelvis frame = lab axes, origin mid-ASIS at z = 1 m."""
    meas = SubjectMeasurements.from_mapping(PIG)
    hjc = hip_joint_centres(_pelvis_markers(), meas)
    C = 0.115 * 900.0 - 15.3
    th, be, a, r = 0.5, 0.314, 70.0, 7.0
    x = C * math.cos(th) * math.sin(be) - (a + r) * math.cos(be)
    y = 120.0 - C * math.sin(th)
    z = -C * math.cos(th) * math.cos(be) - (a + r) * math.sin(be)
    np.testing.assert_allclose(hjc["L"][0], np.array([x, y, 1000.0 + z]) * 1e-3, atol=1e-12)
    np.testing.assert_allclose(hjc["R"][0], np.array([x, -y, 1000.0 + z]) * 1e-3, atol=1e-12)
    # about 10 cm below, 5 cm behind, 8 cm lateral of mid-ASIS: an adult hip
    assert -0.06 < x * 1e-3 < -0.03 and 0.07 < y * 1e-3 < 0.09 and -0.11 < z * 1e-3 < -0.08


def test_harrington_hip_centre_by_hand():
    meas = SubjectMeasurements.from_mapping(PIG)
    hjc = hip_joint_centres(_pelvis_markers(), meas, method="harrington")
    pd, pw = 160.0, 240.0
    np.testing.assert_allclose(hjc["L"][0], np.array([-0.24 * pd - 9.9, 0.33 * pw + 7.3, 1000.0 - 0.30 * pw - 10.9])
                               * 1e-3, atol=1e-12)


def test_measurements_errors_and_degrees():
    bad = dict(PIG)
    del bad["LKneeWidth"]
    with pytest.raises(ConfigError, match="LKneeWidth"):
        SubjectMeasurements.from_mapping(bad)
    deg = dict(PIG, LStaticPlantFlex=12.0)
    with pytest.warns(BiodynWarning, match="degrees"):
        m = SubjectMeasurements.from_mapping(deg)
    assert m.static_plantar_flexion_rad["L"] == pytest.approx(math.radians(12.0))
    assert m.knee_width_m["R"] == pytest.approx(0.1) and m.marker_diameter_m == pytest.approx(0.014)


def test_inertia_tables():
    m, com, I = segment_inertia(0.4, 70.0, "thigh", table="plug-in-gait")
    assert m == pytest.approx(7.0) and com == pytest.approx(0.433)
    np.testing.assert_allclose(np.diag(I), [7.0 * (0.54 * 0.4) ** 2] * 2 + [0.0])
    m, com, I = segment_inertia(0.4, 70.0, "thigh")
    assert m == pytest.approx(0.1416 * 70.0) and com == pytest.approx(0.4095)
    with pytest.raises(ConfigError, match="inertia"):
        segment_inertia(0.4, 70.0, "thigh", table="winter")


@pytest.fixture(scope="module")
def pig_motion(shared_data):
    from biodyn.io.c3d import read_c3d

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return read_c3d(shared_data / "c3d_gait_samples/btk_PiG/PiG_Motion3_FF.c3d")


@pytest.mark.data
def test_joint_centres_are_plug_in_gaits(pig_motion):
    """On Vicon's own trial (raw markers, PROCESSING measurements) the centres are PiG's LFEP/LFEO/LTIO points."""
    m = pig_motion.markers
    model = build_marker_model(m, SubjectMeasurements.from_mapping(pig_motion.subject.extra))
    for s in "LR":
        for jc, ref in (("HJC", "FEP"), ("KJC", "FEO"), ("AJC", "TIO")):
            d = np.linalg.norm(model.joint_centres[s + jc] - m.get(s + ref), axis=1)
            assert np.nanmax(d) < 1e-4, (s + jc, np.nanmax(d))


@pytest.mark.data
def test_static_flat_foot_plantar_flexion_matches_vicons(shared_data):
    """FunctionalStatic.c3d with the flat-foot option gives the static offsets Vicon wrote: plantar flexion (12.71°,
    12.89°) and rotation (−0.094°, 0.337°; this file writes both in degrees) to 0.02°, its hip centres at its own
    LFEP/RFEP: its SACR is (0, 0, 0) with a positive residual, a gap, not a marker at the lab origin (read as one it
    put the hip centres 118 mm off and the right plantar flexion 0.2° off)."""
    from biodyn.io.c3d import read_c3d

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        walk = read_c3d(shared_data / "c3d_gait_samples/btk_others/FunctionalWalk.c3d")
        static = read_c3d(shared_data / "c3d_gait_samples/btk_others/FunctionalStatic.c3d")
        meas = SubjectMeasurements.from_mapping(walk.subject.extra)
    offs = calibrate_foot_offsets(static.markers, meas, flat_foot=True)
    hjc = hip_joint_centres(static.markers, meas)
    for s in "LR":
        assert offs[s].plantar_flexion_rad == pytest.approx(meas.static_plantar_flexion_rad[s], abs=math.radians(0.02))
        assert math.degrees(offs[s].rotation_offset_rad) == pytest.approx(float(walk.subject.extra[f"{s}StaticRotOff"]),
                                                                          abs=0.02)
        assert np.nanmax(np.linalg.norm(hjc[s] - static.markers.get(f"{s}FEP"), axis=1)) < 1e-4
        # its StaticRotOff is read in degrees as its StaticPlantFlex is: the offsets the static trial gives
        assert meas.static_rotation_offset_rad[s] == pytest.approx(offs[s].rotation_offset_rad, abs=math.radians(0.02))


def test_measurements_from_toml(tmp_path):
    p = tmp_path / "subject.toml"
    p.write_text("[subject]\n" + "\n".join(f"{k} = {v}" for k, v in PIG.items()) + "\nMarkerDiameter = 16\n")
    m = SubjectMeasurements.from_toml(p)
    assert m.mass_kg == 70.0 and m.leg_length_m["L"] == pytest.approx(0.9) and m.marker_diameter_m == pytest.approx(0.016)
    bad = tmp_path / "bad.toml"
    bad.write_text("[subject\nBodymass = 70")
    with pytest.raises(ConfigError, match="bad.toml"):
        SubjectMeasurements.from_toml(bad)


@pytest.mark.data
def test_inertia_table_per_segment(pig_motion):
    """A mapping takes each segment's parameters from its table: the shank's from PiG's, the others' from de Leva's
    (the reproduction's diagnostic of where de Leva's moments leave Vicon's); a wrong mapping is refused."""
    m = pig_motion.markers
    meas = SubjectMeasurements.from_mapping(pig_motion.subject.extra)
    a, b = (build_marker_model(m, meas, inertia=t) for t in ("deleva", "plug-in-gait"))
    mix = build_marker_model(m, meas, inertia={"thigh": "deleva", "shank": "plug-in-gait", "foot": "deleva"})
    for s in "LR":
        np.testing.assert_array_equal(mix.inertia[f"{s}_tibia"]["inertia"], b.inertia[f"{s}_tibia"]["inertia"])
        for seg in ("femur", "foot"):
            np.testing.assert_array_equal(mix.inertia[f"{s}_{seg}"]["inertia"], a.inertia[f"{s}_{seg}"]["inertia"])
        # PiG's shank: Dempster's radius of gyration about the proximal end, used about the CM: 4.8 × de Leva's
        ratio = b.inertia[f"{s}_tibia"]["inertia"][1, 1] / a.inertia[f"{s}_tibia"]["inertia"][1, 1]
        assert 4.0 < ratio < 5.5
    with pytest.raises(ConfigError, match="thigh, shank and foot"):
        build_marker_model(m, meas, inertia={"shank": "plug-in-gait"})


@pytest.mark.data
def test_isb_calcaneus_frame_is_the_tibias_in_the_static_posture(shared_data):
    """Wu et al. (2002): the calcaneus frame coincides with the tibia's in the neutral configuration — ISB ankle
    angles of the static trial are 0 (mean exactly, scatter < 0.2°), and in the motion the frame is carried by the
    foot markers (a fixed rotation from the uncorrected foot)."""
    from biodyn.io.c3d import read_c3d
    from biodyn.kinematics.jcs import joint_angles
    from biodyn.models.marker_model import isb_foot_offsets

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        st = read_c3d(shared_data / "c3d_gait_samples/btk_PiG/PiG_Calibration3_FF.c3d")
    meas = SubjectMeasurements.from_mapping(st.subject.extra)
    off = isb_foot_offsets(st.markers, meas)
    model = build_marker_model(st.markers, meas, isb_foot=off)
    for s in "LR":
        np.testing.assert_allclose(off[s] @ off[s].T, np.eye(3), atol=1e-12)
        a = joint_angles(model.segments[f"{s}_tibia"].rotation, model.segments[f"{s}_foot_isb"].rotation,
                         joint="ankle", side=s, conventions="isb")
        np.testing.assert_allclose(np.nanmean(a, axis=0), 0.0, atol=0.02)
        assert np.nanmax(np.nanstd(a, axis=0)) < 0.2
    # the left foot stands turned out of the tibia's axes by more than the right: a larger offset
    angle = {s: np.degrees(np.arccos((np.trace(off[s]) - 1) / 2)) for s in "LR"}
    assert angle["L"] > angle["R"] > 1.0


@pytest.mark.data
def test_joint_centre_lengths_are_plug_in_gaits(pig_motion):
    """Thigh, shank and hip width from the centres = the distances between the file's own LFEP/LFEO/LTIO points."""
    from biodyn.models.marker_model import joint_centre_lengths

    m = pig_motion.markers
    got = joint_centre_lengths(m, SubjectMeasurements.from_mapping(pig_motion.subject.extra))

    def med(a, b):
        return float(np.nanmedian(np.linalg.norm(m.get(a) - m.get(b), axis=1)))

    for s in "LR":
        assert got["thigh_m"][s] == pytest.approx(med(s + "FEP", s + "FEO"), abs=2e-4)
        assert got["shank_m"][s] == pytest.approx(med(s + "FEO", s + "TIO"), abs=2e-4)
        assert got["methods"][s]["knee"].startswith("chord")
    assert got["hip_width_m"] == pytest.approx(med("LFEP", "RFEP"), abs=2e-4)
    assert 0.38 < got["thigh_m"]["R"] < 0.40 and 0.15 < got["hip_width_m"] < 0.17  # not the 0.427 m of the height


@pytest.mark.data
def test_static_lengths_are_the_ones_plug_in_gait_wrote(shared_data):
    """FunctionalStatic.c3d's PROCESSING holds Vicon's own segment lengths: biodyn's thigh, shank, hip width (its
    PelvisLength) and foot (‖HEE − TOE‖ − marker radius, its FootLength) on the stillest 0.5 s agree to < 0.5 mm;
    the ankle centres stand 55–70 mm above the floor (z = 0, the plates' surface)."""
    from biodyn.io.c3d import read_c3d
    from biodyn.models.marker_model import joint_centre_lengths
    from biodyn.pipeline._id_read import _read_markers
    from biodyn.pipeline._id_subject import select_stillest_window

    path = shared_data / "c3d_gait_samples/btk_others/FunctionalStatic.c3d"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        st = read_c3d(path)
        p = st.subject.extra
        got = joint_centre_lengths(select_stillest_window(_read_markers(path)), SubjectMeasurements.from_mapping(p))
    for s in "LR":
        assert got["thigh_m"][s] * 1e3 == pytest.approx(float(p[f"{s}FemurLength"]), abs=0.5)
        assert got["shank_m"][s] * 1e3 == pytest.approx(float(p[f"{s}TibiaLength"]), abs=0.5)
        assert got["foot_m"][s] * 1e3 == pytest.approx(float(p[f"{s}FootLength"]), abs=0.1)
        assert 0.055 < got["ankle_height_m"][s] < 0.070
    assert got["hip_width_m"] * 1e3 == pytest.approx(float(p["PelvisLength"]), abs=0.5)
    assert all(float(np.max(np.abs(np.asarray(fp.corners)[:, 2]))) < 1e-6 for fp in st.force_plates)


# ----------------------------------------------------------------------------------------- upper body
_UB_LEFT = {"C7": (-0.08, 0.0, 1.45), "T10": (-0.10, 0.0, 1.22), "CLAV": (0.08, 0.0, 1.40), "STRN": (0.10, 0.0, 1.25),
            "LSHO": (0.0, 0.19, 1.42), "LELB": (-0.02, 0.23, 1.12), "LWRA": (0.04, 0.25, 0.88),
            "LWRB": (-0.02, 0.25, 0.88)}


def _upper_body_markers(shift=(0.0, 0.0, 0.0), yaw=0.0):
    """A standing subject's Plug-in Gait upper body (lab x forward, y left, z up); the right side mirrors the left."""
    pts = dict(_UB_LEFT)
    for k, v in _UB_LEFT.items():
        if k.startswith("L"):
            pts["R" + k[1:]] = (v[0], -v[1], v[2])
    c, s = math.cos(yaw), math.sin(yaw)
    Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    v = (np.array(list(pts.values())) @ Rz.T + np.asarray(shift))[None]
    return TimeSeries(np.zeros(1), v, labels=tuple(pts), unit="m", frame="lab")


UB = {"LShoulderOffset": 45.0, "RShoulderOffset": 45.0, "LElbowWidth": 70.0, "RElbowWidth": 70.0,
      "LWristWidth": 40.0, "RWristWidth": 40.0, "LHandThickness": 25.0, "RHandThickness": 25.0}


def test_upper_body_measurements_read_plug_in_gait_and_pycgm2_names_or_say_what_is_missing():
    """PiG (LShoulderOffset) and pyCGM2 (LeftShoulderOffset) names [mm] → m; a missing one: one-line error naming it,
    or with priors=True the template's prior, flagged in ``source``."""
    from biodyn.models.marker_model import UPPER_BODY_PRIORS_MM, upper_body_measurements

    ub = upper_body_measurements({**UB, "MarkerDiameter": 9.5})
    assert ub["L"]["ShoulderOffset"] == pytest.approx(0.045) and ub["R"]["WristWidth"] == pytest.approx(0.040)
    assert ub["marker_diameter_m"] == pytest.approx(0.0095) and set(ub["source"].values()) == {"PROCESSING"}
    py = upper_body_measurements({k.replace("L", "Left", 1) if k.startswith("L") else k.replace("R", "Right", 1): v
                                  for k, v in UB.items()})
    assert py["L"] == ub["L"] and py["R"] == ub["R"]
    with pytest.raises(ConfigError, match="upper-body measurement LElbowWidth is missing"):
        upper_body_measurements({k: v for k, v in UB.items() if k != "LElbowWidth"})
    pr = upper_body_measurements({}, priors=True)
    assert pr["L"]["ElbowWidth"] == pytest.approx(UPPER_BODY_PRIORS_MM["ElbowWidth"] * 1e-3)
    assert set(pr["source"].values()) == {"template prior"} and pr["marker_diameter_m"] == pytest.approx(0.014)


def test_upper_body_centres_satisfy_plug_in_gaits_construction():
    """Shoulder: |SJC − SHO| = ShoulderOffset + r, right angle OT–SJC–SHO, below the marker; elbow: |EJC − ELB| =
    ElbowWidth/2 + r, right angle SJC–EJC–ELB, medial to ELB, ⟂ to the arm's plane (SJC, ELB, MWP); wrist:
    |WJC − MWP| = WristWidth/2 + r, ⟂ to WRB − WRA and EJC − MWP, medial to the dorsal wrist markers."""
    from biodyn.models.marker_model import thorax_frame, upper_body_joint_centres, upper_body_measurements

    mk = _upper_body_markers()
    ub = upper_body_measurements(UB)
    r = 0.007
    jc = upper_body_joint_centres(mk, ub)
    ot, R = thorax_frame(mk)
    np.testing.assert_allclose(ot[0], np.array(_UB_LEFT["CLAV"]) - r * R[0, :, 0], atol=1e-15)
    np.testing.assert_allclose(R[0].T @ R[0], np.eye(3), atol=1e-12)
    assert R[0, 0, 0] > 0.9 and R[0, 1, 1] > 0.9 and R[0, 2, 2] > 0.9  # X forward, Y left, Z up
    for s, S in (("L", 1.0), ("R", -1.0)):
        g = {k: mk.get(k)[0] for k in mk.labels}
        sjc, ejc, wjc, mwp = (jc[s + k][0] for k in ("SJC", "EJC", "WJC", "MWP"))
        sho, elb, wra, wrb = g[s + "SHO"], g[s + "ELB"], g[s + "WRA"], g[s + "WRB"]
        assert np.linalg.norm(sjc - sho) == pytest.approx(0.045 + r, abs=1e-12)
        assert np.dot(ot[0] - sjc, sho - sjc) == pytest.approx(0.0, abs=1e-12)
        assert sjc[2] < sho[2] - 0.04
        assert np.linalg.norm(ejc - elb) == pytest.approx(0.035 + r, abs=1e-12)
        assert np.dot(sjc - ejc, elb - ejc) == pytest.approx(0.0, abs=1e-12)
        assert S * (elb[1] - ejc[1]) > 0.035  # medial: towards the midline
        n = np.cross(mwp - elb, sjc - elb)
        assert abs(np.dot(ejc - elb, n / np.linalg.norm(n))) > 0.9 * (0.035 + r)  # mostly across the arm's plane
        assert np.linalg.norm(wjc - mwp) == pytest.approx(0.020 + r, abs=1e-12)
        assert np.dot(wjc - mwp, wrb - wra) == pytest.approx(0.0, abs=1e-12)
        assert np.dot(wjc - mwp, ejc - mwp) == pytest.approx(0.0, abs=1e-12)
        assert S * (mwp[1] - wjc[1]) > 0.02


@settings(max_examples=examples(25), deadline=None)
@given(st.floats(-3.0, 3.0), st.floats(-2.0, 2.0), st.floats(-2.0, 2.0))
def test_upper_body_centres_mirror_and_move_with_the_subject(yaw, dx, dy):
    """Metamorphic: the same subject turned about the vertical and moved gives the centres turned and moved; the
    mirror image (y → −y, L ↔ R) gives the mirrored centres (the sides' signs S)."""
    from biodyn.models.marker_model import upper_body_joint_centres, upper_body_measurements

    ub = upper_body_measurements(UB)
    base = upper_body_joint_centres(_upper_body_markers(), ub)
    moved = upper_body_joint_centres(_upper_body_markers(shift=(dx, dy, 0.0), yaw=yaw), ub)
    c, s = math.cos(yaw), math.sin(yaw)
    Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    for k in ("LSJC", "REJC", "LWJC", "RSJC"):
        np.testing.assert_allclose(moved[k][0], Rz @ base[k][0] + [dx, dy, 0.0], atol=1e-12)
    for k in ("SJC", "EJC", "WJC"):
        np.testing.assert_allclose(base["R" + k][0], base["L" + k][0] * [1.0, -1.0, 1.0], atol=1e-12)


def test_upper_body_centres_name_a_missing_marker():
    from biodyn.errors import MissingChannelError
    from biodyn.models.marker_model import upper_body_joint_centres, upper_body_measurements

    mk = _upper_body_markers()
    keep = [i for i, n in enumerate(mk.labels) if n != "RWRB"]
    mk2 = TimeSeries(mk.time, mk.values[:, keep], labels=tuple(mk.labels[i] for i in keep), unit="m", frame="lab")
    with pytest.raises(MissingChannelError, match="RWRB"):
        upper_body_joint_centres(mk2, upper_body_measurements(UB))
