"""Grood–Suntay joint angles: known rotations, the sign table, left/right mirroring, and PiG's own angles."""
from __future__ import annotations

import warnings

import numpy as np
import pytest
from _tiers import examples
from hypothesis import given, settings
from hypothesis import strategies as st

from biodyn.errors import ConfigError
from biodyn.kinematics.jcs import cardan_angles, jcs_axes, joint_angles


def rot(axis, a):
    c, s = np.cos(a), np.sin(a)
    return {"x": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]), "y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
            "z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])}[axis]


@settings(max_examples=examples(80), deadline=None)
@given(st.floats(-3.0, 3.0), st.floats(-1.4, 1.4), st.floats(-3.0, 3.0))
def test_cardan_round_trip(a, b, g):
    R = rot("y", a) @ rot("x", b) @ rot("z", g)
    np.testing.assert_allclose(cardan_angles(R[None], sequence="yxz")[0], [a, b, g], atol=1e-9)
    R = rot("y", a) @ rot("z", b) @ rot("x", g)
    np.testing.assert_allclose(cardan_angles(R[None], sequence="yzx")[0], [a, g, b], atol=1e-9)


def _pelvis():
    return np.eye(3)[None]


def test_hip_flexion_is_positive_when_the_knee_goes_forward():
    """Femur long axis (Z, knee → hip) tilted back by 30° = the knee 30° forward: hip flexion +30° on both sides."""
    femur = rot("y", -np.radians(30.0))[None]
    assert femur[0] @ np.array([0, 0, -1.0]) @ np.array([1.0, 0, 0]) > 0  # the knee (−Z end) is in front
    for s in "LR":
        np.testing.assert_allclose(joint_angles(_pelvis(), femur, joint="hip", side=s)[0], [30.0, 0, 0], atol=1e-9)


def test_knee_flexion_and_ankle_dorsiflexion_signs():
    tibia = rot("y", np.radians(40.0))[None]  # ankle (−Z end) behind the knee: knee flexed
    assert (tibia[0] @ np.array([0, 0, -1.0]))[0] < 0
    foot = rot("y", -np.radians(15.0))[None]  # toe (+X) up
    assert (foot[0] @ np.array([1.0, 0, 0]))[2] > 0
    for s in "LR":
        assert joint_angles(np.eye(3)[None], tibia, joint="knee", side=s)[0, 0] == pytest.approx(40.0)
        for conv in ("plug-in-gait", "isb"):
            assert joint_angles(np.eye(3)[None], foot, joint="ankle", side=s, conventions=conv)[0, 0] == \
                pytest.approx(15.0)


def test_adduction_and_internal_rotation_signs_right_side():
    """Right femur: knee towards the midline (left, +Y) = adduction; anterior turned to the left = internal."""
    add = rot("x", np.radians(10.0))[None]
    assert (add[0] @ np.array([0, 0, -1.0]))[1] > 0  # the knee end moved to the left (medial for the right leg)
    np.testing.assert_allclose(joint_angles(_pelvis(), add, joint="hip", side="R")[0], [0, 10.0, 0], atol=1e-9)
    internal = rot("z", np.radians(20.0))[None]
    assert (internal[0] @ np.array([1.0, 0, 0]))[1] > 0  # anterior turned left = medially for the right leg
    np.testing.assert_allclose(joint_angles(_pelvis(), internal, joint="hip", side="R")[0], [0, 0, 20.0], atol=1e-9)


@settings(max_examples=examples(40), deadline=None)
@given(st.floats(-1.2, 1.2), st.floats(-0.6, 0.6), st.floats(-0.8, 0.8), st.floats(-0.5, 0.5), st.floats(-0.5, 0.5))
def test_left_right_mirror(a, b, g, pa, pb):
    """A right-side pose mirrored through the sagittal plane (y → −y; frames re-made right-handed with Y still to
    the left: R_L = M R_R M, M = diag(1, −1, 1)) has the same clinical angles on the left."""
    M = np.diag([1.0, -1.0, 1.0])
    prox = rot("z", pa) @ rot("x", pb)
    dist = prox @ rot("y", a) @ rot("x", b) @ rot("z", g)
    for joint in ("hip", "knee", "ankle"):
        for conv in ("plug-in-gait", "isb"):
            right = joint_angles(prox[None], dist[None], joint=joint, side="R", conventions=conv)
            left = joint_angles((M @ prox @ M)[None], (M @ dist @ M)[None], joint=joint, side="L", conventions=conv)
            np.testing.assert_allclose(left, right, atol=1e-9)


def test_ankle_sequences_differ_only_out_of_plane():
    planar = rot("y", 0.3)[None]
    a = joint_angles(np.eye(3)[None], planar, joint="ankle", side="R", conventions="isb")
    b = joint_angles(np.eye(3)[None], planar, joint="ankle", side="R", conventions="plug-in-gait")
    np.testing.assert_allclose(a, b, atol=1e-12)
    combo = (rot("y", 0.3) @ rot("z", 0.4) @ rot("x", 0.2))[None]  # flexion, then rotation, then inversion
    pig = joint_angles(np.eye(3)[None], combo, joint="ankle", side="R", conventions="plug-in-gait")[0]
    np.testing.assert_allclose(pig, np.degrees([-0.3, -0.2, 0.4]), atol=1e-9)  # PiG's ankle Y: eversion +
    isb = joint_angles(np.eye(3)[None], combo, joint="ankle", side="R", conventions="isb")[0]
    assert abs(isb[1] - np.degrees(0.2)) > 0.5  # another sequence, other numbers


def test_jcs_axes_are_the_rotation_axes():
    """For R = R_y(α)R_x(β)R_z(γ): e1 = proximal Y, e3 = distal Z, e2 = the floating axis R_y(α) x̂."""
    a, b, g = 0.4, 0.2, -0.3
    D = rot("y", a) @ rot("x", b) @ rot("z", g)
    E = jcs_axes(np.eye(3)[None], D[None], joint="knee")[0]
    np.testing.assert_allclose(E[:, 0], [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(E[:, 1], rot("y", a) @ [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(E[:, 2], D[:, 2], atol=1e-12)


def test_bad_options():
    with pytest.raises(ConfigError, match="conventions"):
        joint_angles(np.eye(3)[None], np.eye(3)[None], joint="hip", side="R", conventions="vicon")
    with pytest.raises(ConfigError, match="joint"):
        joint_angles(np.eye(3)[None], np.eye(3)[None], joint="elbow", side="R")


@pytest.mark.data
def test_hip_and_knee_angles_are_plug_in_gaits(shared_data):
    """PiG_Motion3_FF.c3d: biodyn's hip and knee angles (raw markers) equal Vicon's LHipAnglesV … to 0.05°; the
    ankle's sagittal angle within 3.5° RMS (the static offsets' application differs)."""
    from biodyn.io.c3d import read_c3d
    from biodyn.models.marker_model import SubjectMeasurements, build_marker_model

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tr = read_c3d(shared_data / "c3d_gait_samples/btk_PiG/PiG_Motion3_FF.c3d")
    out = tr.markers.meta["model_outputs"]
    S = build_marker_model(tr.markers, SubjectMeasurements.from_mapping(tr.subject.extra)).segments
    for s in "LR":
        for j, (p, d) in {"Hip": ("pelvis", f"{s}_femur"), "Knee": (f"{s}_femur", f"{s}_tibia_untorsioned"),
                          "Ankle": (f"{s}_tibia", f"{s}_foot")}.items():
            ang = joint_angles(S[p].rotation, S[d].rotation, joint=j.lower(), side=s)
            ref = out[f"{s}{j}AnglesV"]
            ok = np.isfinite(ang).all(axis=1) & np.isfinite(ref).all(axis=1) & (np.abs(ref).sum(axis=1) > 0)
            assert ok.sum() > 200
            err = np.abs(ang[ok] - ref[ok])
            if j == "Ankle":
                assert np.sqrt(np.mean(err[:, 0] ** 2)) < 3.5
                assert np.corrcoef(ang[ok, 1], ref[ok, 1])[0, 1] > 0.99
            else:
                assert err.max() < 0.05, (s, j, err.max(axis=0))


@pytest.mark.data
def test_ankle_angles_with_the_static_offsets_are_plug_in_gaits(shared_data):
    """With the foot offsets computed from PiG_Calibration3_FF.c3d (flat foot), the ankle angles equal Vicon's:
    right side to 0.05°, left within 0.5° RMS (raw markers)."""
    from biodyn.io.c3d import read_c3d
    from biodyn.models.marker_model import SubjectMeasurements, build_marker_model, calibrate_foot_offsets

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tr = read_c3d(shared_data / "c3d_gait_samples/btk_PiG/PiG_Motion3_FF.c3d")
        st = read_c3d(shared_data / "c3d_gait_samples/btk_PiG/PiG_Calibration3_FF.c3d")
    meas = SubjectMeasurements.from_mapping(tr.subject.extra)
    meas = meas.with_foot_offsets(calibrate_foot_offsets(st.markers, meas, flat_foot=True))
    S = build_marker_model(tr.markers, meas).segments
    out = tr.markers.meta["model_outputs"]
    for s, tol in (("R", 0.05), ("L", 0.5)):
        ang = joint_angles(S[f"{s}_tibia"].rotation, S[f"{s}_foot"].rotation, joint="ankle", side=s)
        ref = out[f"{s}AnkleAnglesV"]
        ok = np.isfinite(ang).all(axis=1) & (np.abs(ref).sum(axis=1) > 0)
        rms = np.sqrt(np.mean((ang[ok] - ref[ok]) ** 2, axis=0))
        assert (rms < tol).all(), (s, rms)
