"""`biodyn id --model 18seg --markers`: no silent success (issue 10 part 3).

The marker set is detected from the labels and said so; markers that do not fix every segment are refused naming
segment and labels; the default window of an overground C3D comes from its events and the feet's contact with the
plates, frames with a foot on the ground on no plate are flagged; a treadmill trial keeps its whole window.
"""
from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from biodyn.cli import main
from biodyn.dynamics.plate_contact import choose_window, detect_foot_contact, frame_intervals
from biodyn.errors import ConfigError, UnknownMarkerError
from biodyn.models.markersets import (BUILTIN_MARKERSETS, assess_markerset, detect_markerset, format_markerset_toml,
                                      load_markerset, read_markerset_toml, strip_subject_prefix)
from biodyn.models.segments18 import SEGMENT_NAMES
from biodyn.timeseries import TimeSeries
from biodyn.trial import Wrench
from _tiers import examples

PIG = "c3d_gait_samples/btk_PiG/PiG_Motion3_FF.c3d"
WALK = "opensim_subject01_walk1/experimental"
PIG_LOWER = ["LASI", "RASI", "LPSI", "RPSI", "LTHI", "LKNE", "LTIB", "LANK", "LHEE", "LTOE", "RTHI", "RKNE", "RTIB",
             "RANK", "RHEE", "RTOE"]


def _results(out):
    return json.loads((out / "results.json").read_text())


# ------------------------------------------------------------------------------------------- marker sets
def test_detection_picks_the_set_whose_segments_the_labels_fix():
    ms, fit, fits = detect_markerset(PIG_LOWER + ["LKneeAngles", "*1"], segments=SEGMENT_NAMES)
    assert ms.name == "plug_in_gait_lower" and fit.ok and set(fit.matched) == set(PIG_LOWER)
    assert fit.extra == ("LKneeAngles", "*1")
    assert {"torso", "head", "arm_r", "forefoot_l"} <= set(fit.untracked)  # no markers in the lower-body set
    full = dict(zip([f.markerset for f in fits], fits))["plug_in_gait"]
    assert not full.ok and "torso" in full.missing  # the full-body set needs the trunk markers
    # the full-body labels: the full set wins (more markers matched)
    ms_full, fit_full, _ = detect_markerset(load_markerset("plug_in_gait").names, segments=SEGMENT_NAMES)
    assert ms_full.name == "plug_in_gait" and fit_full.ok and "neck" in fit_full.untracked
    assert "hand_r" in fit_full.untracked  # one marker (RFIN) + the wrist centre do not fix the hand
    ms_os, _, _ = detect_markerset(load_markerset("opensim_gait").names, segments=SEGMENT_NAMES)
    assert ms_os.name == "opensim_gait"


def test_counting_what_the_ik_needs():
    ms = load_markerset("plug_in_gait_lower")
    # a shank with 2 markers (RANK, RANKin) + the knee centre: fixed; with 1 marker (+ the centre) it is not
    labels = [n for n in PIG_LOWER if n != "RTIB"] + ["RANKin"]
    assert assess_markerset(ms, labels).ok
    assert not assess_markerset(ms, [n for n in PIG_LOWER if n != "RTIB"]).ok
    fit = assess_markerset(ms, [n for n in labels if n != "RANK"])
    assert not fit.ok and fit.missing["shank_r"] == ("RTIB", "RANK") and fit.found["shank_r"] == ("RANKin",)
    assert fit.missing["landmark ankle_r"] == ("RANK",)
    # the pelvis (the root: no joint centre from a parent) needs three markers; Plug-in Gait needs both ASIS
    fit = assess_markerset(ms, [n for n in PIG_LOWER if n not in ("LPSI", "RPSI")])
    assert not fit.ok and fit.found["pelvis"] == ("LASI", "RASI")
    fit = assess_markerset(ms, [n for n in PIG_LOWER if n != "LASI"])
    assert "pelvis" not in fit.missing and fit.missing["landmark hip"] == ("LASI",)
    # a label present but never visible is not usable
    assert not assess_markerset(ms, PIG_LOWER, usable=[n for n in PIG_LOWER if n != "LHEE"]).ok


def test_subject_prefix_and_landmarks_round_trip(tmp_path):
    labels, prefix = strip_subject_prefix(["Bob:LASI", "Bob:RASI", "*3"])
    assert labels == ("LASI", "RASI", "*3") and prefix == "Bob"
    assert strip_subject_prefix(["LASI"]) == (("LASI",), None)
    with pytest.raises(ConfigError, match="several subjects"):
        strip_subject_prefix(["Bob:LASI", "Ann:LASI"])
    ms = load_markerset("plug_in_gait")
    back = tmp_path / "pig.toml"
    back.write_text(format_markerset_toml(ms))
    assert read_markerset_toml(back).landmarks == ms.landmarks
    # a lab mapping renames the landmarks too
    lab = tmp_path / "lab.toml"
    lab.write_text('name = "lab"\nbase = "plug_in_gait_lower"\n[labels]\n"VSAC" = "SACR"\n"R_ASIS" = "RASI"\n')
    m = read_markerset_toml(lab)
    assert dict(m.landmarks)["hip"] == ("LASI", "R_ASIS") and "R_ASIS" in m and "RASI" not in m
    assert set(BUILTIN_MARKERSETS) >= {"opensim_gait", "plug_in_gait", "plug_in_gait_lower"}


def test_no_set_fits_unknown_labels():
    with pytest.raises(UnknownMarkerError, match="none of the labels"):
        detect_markerset(["L_IAS", "R_IAS", "L_FCC"], segments=SEGMENT_NAMES)


# ------------------------------------------------------------------------------------------- foot contact
def _walker(n=200, rate=100.0):
    """One foot marker: stance (still, 2 cm high) for frames 0-59 and 120-179, swing (moving 3 m/s, up to 15 cm)."""
    t = np.arange(n) / rate
    X = np.zeros((n, 1, 3))
    x = 0.0
    for k in range(n):
        swing = not (k < 60 or 120 <= k < 180)
        if swing and k > 0:
            x += 3.0 / rate
        X[k, 0] = [x, 0.02 + (0.15 * np.sin(np.pi * ((k % 60) / 60)) if swing else 0.0), 0.0]
    return t, TimeSeries(t, X, labels=("RHEE",))


def test_foot_contact_and_window_on_a_synthetic_walk():
    t, mk = _walker()
    x_second = mk.values[120, 0, 0]
    plate = np.array([[x_second + 0.3, 0, 0.3], [x_second - 0.3, 0, 0.3], [x_second - 0.3, 0, -0.3],
                      [x_second + 0.3, 0, -0.3]])  # only under the second stance
    F = np.zeros((t.size, 3))
    F[122:178, 1] = 700.0  # the force rises 2 frames after the marker lands (within the 0.05 s onset tolerance)
    w = Wrench(t, F, np.zeros((t.size, 3)), np.zeros((t.size, 3)), name="FP1")
    c = detect_foot_contact(mk, {"r": ["RHEE"]}, [w], outlines=[plate])
    # the marker is low and still in stance (central differences: the last stance frame before a swing moves)
    assert frame_intervals(t, c.on_ground["r"]) == [[0.0, 0.58], [1.2, 1.78]]
    assert frame_intervals(t, c.on_plate["r"]) == [[1.2, 1.78]]
    assert frame_intervals(t, ~c.measured) == [[0.0, 0.58]]  # first stance on the floor: reaction not measured
    dead = detect_foot_contact(mk, {"r": ["RHEE"]}, [Wrench(t, 0 * F, 0 * F, 0 * F)], outlines=[plate])
    assert not dead.on_plate["r"].any()  # a plate that never loads under the foot does not measure it
    gap = mk.with_values(np.where((np.arange(t.size) == 150)[:, None, None], np.nan, mk.values))
    assert frame_intervals(t, ~detect_foot_contact(gap, {"r": ["RHEE"]}, [w], outlines=[plate]).measured) == [
        [0.0, 0.58], [1.49, 1.51]]  # the marker unseen (and its neighbours' central differences): contact unknown
    (t0, t1), rep = choose_window(c, events={"right_foot_strike": (0.1, 1.2), "right_foot_off": (1.8,)})
    assert (t0, t1) == (0.59, 1.8)  # from the swing before the plate to the last event
    assert rep["excluded_unmeasured_intervals_s"] == [[0.1, 0.58]] and "events" in rep["chosen"]
    with pytest.raises(ConfigError, match="--t0/--t1"):
        choose_window(c, events={"a": (0.0, 0.5)})
    # a treadmill: the stance foot moves with the belt (ground velocity) and is still on the ground
    belt = mk.with_values(mk.values - np.array([1.2, 0, 0]) * t[:, None, None])
    cb = detect_foot_contact(belt, {"r": ["RHEE"]}, [])
    assert frame_intervals(t, cb.on_ground["r"]) == frame_intervals(t, c.on_ground["r"])
    assert cb.thresholds["ground_velocity_m_s"][0] == pytest.approx(-1.2, abs=1e-9)


@pytest.mark.data
def test_foot_contact_agrees_with_the_vicon_events(shared_data):
    """Foot-on-ground from the PiG heel/toe markers vs the foot-strike / foot-off events Vicon Nexus stored."""
    import biodyn.pipeline._id_read as ip

    mk = ip._read_markers(shared_data / PIG)
    ev = mk.meta["events"]
    up = ip.detect_lab_up(markers=mk, wrenches=ip.read_ground_reactions(shared_data / PIG))
    mk = ip.rotate_markers(mk, ip.lab_to_model_rotation(up))
    c = detect_foot_contact(mk, {"r": ["RHEE", "RTOE"], "l": ["LHEE", "LTOE"]}, [])
    inner = lambda x: c.time[0] + 0.1 < x < c.time[-1] - 0.1  # noqa: E731 (contacts cut by the file's ends)
    for side, name in (("r", "right"), ("l", "left")):
        runs = frame_intervals(c.time, c.on_ground[side])
        for ts in filter(inner, ev[f"{name}_foot_strike"]):
            starts = [a for a, _ in runs if abs(a - ts) < 0.2]
            assert starts and abs(starts[0] - ts) <= 0.035, (side, ts, runs)  # within 3 frames at 100 Hz
        for to in filter(inner, ev[f"{name}_foot_off"]):
            ends = [b for _, b in runs if abs(b - to) < 0.2]
            assert ends and abs(ends[0] - to) <= 0.045, (side, to, runs)  # 4 frames


# ------------------------------------------------------------------------------------------- biodyn id
@pytest.mark.slow
@pytest.mark.data
def test_pig_c3d_with_default_options(shared_data, tmp_path):
    """A Vicon lower-body Plug-in Gait C3D, no options but the files: set detected, window from events and
    plates; on eca7565 this ran an empty IK (``ik.markers: []``) over the whole file, 487 N RMS residual."""
    f = str(shared_data / PIG)
    out = tmp_path / "pig"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        main(["id", "--model", "18seg", "--markers", f, "--grf", f, "--out", str(out), "--quiet"])
    res = _results(out)
    info = res["info"]
    assert info["markerset"] == "plug_in_gait_lower" and info["markerset_choice"].startswith("detected")
    assert sorted(res["ik"]["markers"]) == sorted(PIG_LOWER) and res["ik"]["marker_rms_m"] < 0.06
    fit = info["markerset_fit"]
    assert {"LFEO", "PELO", "*1"} <= set(fit["extra_labels"]) and "torso" in fit["untracked_segments"]
    win = info["window"]
    ev0, ev1 = win["events_span_s"]
    assert (ev0, ev1) == pytest.approx((7.31, 10.14), abs=1e-6)  # first right foot strike, last right foot off
    assert res["time_range_s"] == pytest.approx([win["t0_s"], win["t1_s"]])
    assert ev0 < win["t0_s"] < win["t1_s"] < ev1
    # left out: the start (right foot on the floor before the plates) and the end (right foot past them)
    assert win["excluded_unmeasured_intervals_s"][0][0] == pytest.approx(ev0)
    assert win["excluded_unmeasured_intervals_s"][-1][1] == pytest.approx(ev1)
    assert info["contact"]["unmeasured_frames"]["count"] == 0
    assert info["contact"]["thresholds"]["foot_speed_max_m_s"] == 0.5
    bw = 74.0 * 9.81  # PROCESSING:Bodymass
    assert res["residual_rms"]["force_N"] < 0.25 * bw and info["residual_rms_force_per_body_weight"] < 0.25


@pytest.mark.slow
@pytest.mark.data
def test_frames_off_the_plates_are_flagged(shared_data, tmp_path, capsys):
    """An explicit window with the right foot on the floor (before the plates): every frame flagged, with a
    warning; those frames' residual is of body weight, which is what the flag says."""
    f = str(shared_data / PIG)
    out = tmp_path / "off"
    main(["id", "--model", "18seg", "--markers", f, "--grf", f, "--out", str(out), "--t0", "7.45", "--t1", "7.75",
          "--quiet"])
    err = capsys.readouterr().err
    assert "31 of 31 frames have a foot on the ground on no loaded plate" in err
    assert "foot r on the ground on no live plate 31 frames" in err
    assert "the pelvis residual force is 0.92 body weight" in err
    res = _results(out)
    flag = res["info"]["contact"]["unmeasured_frames"]
    assert flag["count"] == res["n_frames"] == flag["per_foot"]["r"]
    assert res["info"]["window"]["chosen"].startswith("given")
    assert res["residual_rms"]["force_N"] > 0.5 * 74.0 * 9.81
    # the same flags from the model's feet (biodyn's own kinematics_q.sto as --coordinates; subject from the C3D)
    main(["id", "--model", "18seg", "--coordinates", str(out / "kinematics_q.sto"), "--grf", f, "--out",
          str(tmp_path / "q"), "--quiet"])
    flag_q = _results(tmp_path / "q")["info"]["contact"]["unmeasured_frames"]
    assert flag_q["count"] == flag_q["per_foot"]["r"] == flag["count"]
    assert res["info"]["residual_rms_force_per_body_weight"] == pytest.approx(
        res["residual_rms"]["force_N"] / res["info"]["body_weight_N"]) and res["info"]["body_weight_N"] == \
        pytest.approx(74.0 * 9.81)


@pytest.mark.data
def test_renamed_pelvis_markers_are_refused(shared_data, tmp_path, capsys):
    from biodyn.io import read_trc, write_trc

    mk = read_trc(shared_data / WALK / "subject01_walk1.trc")
    ren = {"R.ASIS": "RASIS", "L.ASIS": "LASIS", "V.Sacral": "SACRUM"}
    mk = TimeSeries(mk.time[:12], mk.values[:12], labels=tuple(ren.get(s, s) for s in mk.labels))
    trc = write_trc(tmp_path / "renamed.trc", mk, units="mm")
    grf = str(shared_data / WALK / "subject01_walk1_grf.mot")
    for extra in ([], ["--markerset", "opensim_gait"]):
        with pytest.raises(SystemExit) as exc:
            main(["id", "--model", "18seg", "--height", "1.8034", "--mass", "72.6", "--markers", str(trc), "--grf",
                  grf, "--out", str(tmp_path / "o"), "--quiet", *extra])
        assert exc.value.code == 2
        err = capsys.readouterr().err
        assert "segment pelvis missing R.ASIS, L.ASIS, V.Sacral (found none)" in err, err
        assert "RASIS" in err and "SACRUM" in err and "Traceback" not in err
    assert not (tmp_path / "o" / "results.json").exists()


@pytest.mark.data
def test_treadmill_trial_keeps_its_whole_window(shared_data, tmp_path):
    """subject01_walk1 (instrumented treadmill, one force channel per foot): every frame measured."""
    d = shared_data / WALK
    out = tmp_path / "s01"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        main(["id", "--model", "18seg", "--height", "1.8034", "--mass", "72.6", "--markers",
              str(d / "subject01_walk1.trc"), "--grf", str(d / "subject01_walk1_grf.mot"), "--out", str(out),
              "--quiet"])
    res = _results(out)
    assert res["time_range_s"] == [0.0, 2.5] and res["n_frames"] == 151
    assert res["info"]["markerset"] == "opensim_gait" and len(res["ik"]["markers"]) == 41
    c = res["info"]["contact"]
    assert c["unmeasured_frames"]["count"] == 0 and res["info"]["window"]["chosen"].startswith("the whole trial")
    # each foot on the ground 55-70 % of the time (walking stance), always over its belt's COP
    for side in ("r", "l"):
        assert 0.55 * 151 < c["frames_on_ground"][side] < 0.70 * 151
        assert c["frames_on_plate"][side] == c["frames_on_ground"][side]


@pytest.mark.data
def test_vicon_subject_prefix_is_stripped(shared_data, tmp_path):
    """Labels written as Nexus does for a named subject ("subject01:R.ASIS") match the set as Nexus matches them."""
    from biodyn.io import read_trc, write_trc

    mk = read_trc(shared_data / WALK / "subject01_walk1.trc")
    mk = TimeSeries(mk.time[:31], mk.values[:31], labels=tuple(f"subject01:{s}" for s in mk.labels))
    trc = write_trc(tmp_path / "prefixed.trc", mk, units="mm")
    out = tmp_path / "o"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        main(["id", "--model", "18seg", "--height", "1.8034", "--mass", "72.6", "--markers", str(trc), "--grf",
              str(shared_data / WALK / "subject01_walk1_grf.mot"), "--out", str(out), "--t0", "0.1", "--t1", "0.4",
              "--quiet"])
    res = _results(out)
    assert res["info"]["markerset"] == "opensim_gait" and res["info"]["markerset_fit"]["subject_prefix"] == "subject01"
    assert len(res["ik"]["markers"]) == 41 and res["ik"]["marker_rms_m"] < 0.05


@pytest.mark.slow
@pytest.mark.data
def test_an_explicit_set_that_does_not_fit_names_the_one_that_does(shared_data, capsys):
    """FunctionalWalk.c3d lists the full-body Plug-in Gait labels but its trunk and arm markers are never visible."""
    f = str(shared_data / "c3d_gait_samples/btk_others/FunctionalWalk.c3d")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(SystemExit):
            main(["id", "--model", "18seg", "--markers", f, "--grf", f, "--markerset", "plug_in_gait", "--out",
                  "/nonexistent/never-written", "--t0", "5.2", "--t1", "5.3", "--quiet"])
    err = capsys.readouterr().err
    assert "segment torso missing C7, T10, CLAV, STRN, RBAK, LBAK (found none)" in err
    assert "Try --markerset plug_in_gait_lower" in err


@settings(max_examples=examples(25), deadline=None)
@given(yaw=st.floats(-np.pi, np.pi), dx=st.floats(-5.0, 5.0), dz=st.floats(-5.0, 5.0), lift=st.floats(-0.5, 2.0))
def test_foot_contact_is_invariant_to_the_lab_placement(yaw, dx, dz, lift):
    """Metamorphic: turning the lab about the vertical, moving its origin, or raising its floor (markers and plate
    together) leaves foot contact and the measured frames unchanged."""
    t, mk = _walker()
    x2 = mk.values[120, 0, 0]
    plate = np.array([[x2 + 0.3, 0, 0.3], [x2 - 0.3, 0, 0.3], [x2 - 0.3, 0, -0.3], [x2 + 0.3, 0, -0.3]])
    F = np.zeros((t.size, 3))
    F[122:178, 1] = 700.0
    c0 = detect_foot_contact(mk, {"r": ["RHEE"]}, [Wrench(t, F, 0 * F, 0 * F)], outlines=[plate])
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    off = np.array([dx, lift, dz])
    mk1 = mk.with_values(mk.values @ R.T + off)
    c1 = detect_foot_contact(mk1, {"r": ["RHEE"]}, [Wrench(t, F @ R.T, 0 * F, 0 * F)], outlines=[plate @ R.T + off])
    assert np.array_equal(c0.on_ground["r"], c1.on_ground["r"]) and np.array_equal(c0.measured, c1.measured)
