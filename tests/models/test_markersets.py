"""Marker sets (built-in OpenSim-gait and Plug-in Gait, TOML files, label matching) and their calibration."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from biodyn.errors import ConfigError, InputFileError, ShapeError, UnitsError, UnknownMarkerError
from biodyn.engines import build_18seg
from biodyn.models.calibration import calibrate_markerset, fit_pose_to_markers
from biodyn.models.markersets import (
    BUILTIN_MARKERSETS,
    MarkerSet,
    format_markerset_toml,
    load_markerset,
    read_markerset_toml,
    write_markerset_toml,
)
from biodyn.models.segments18 import SEGMENT_NAMES

WALK = "opensim_subject01_walk1/experimental"


@pytest.fixture(scope="module")
def subject01():
    # OpenSim's subject01 (subject01_Setup_Scale.xml): 72.6 kg, 1803.4 mm
    return build_18seg(height_m=1.8034, mass_kg=72.6)


@pytest.mark.parametrize("name", BUILTIN_MARKERSETS)
def test_builtin_sets_refer_to_model_segments(name):
    ms = load_markerset(name)
    assert ms.reference_height_m == pytest.approx(1.80)
    ms.check_segments(SEGMENT_NAMES)
    assert len(ms) == len(set(ms.names)) >= (21 if name.endswith("_lower") else 39)  # lower body: LASI … RTOE + medial
    # left markers mirror right ones in z
    for m in ms.markers:
        other = {"R": "L", "L": "R"}.get(m.name[0])
        twin = other + m.name[1:] if other else None
        if twin in ms and m.segment.endswith(("_r", "_l")):
            assert np.allclose(ms.marker(twin).position, np.array(m.position) * [1, 1, -1]), m.name


def test_opensim_set_knows_every_label_of_the_example_trials(shared_data):
    from biodyn.io import read_trc

    ms = load_markerset("opensim_gait")
    for f in ("subject01_static.trc", "subject01_walk1.trc"):
        ts = read_trc(shared_data / WALK / f)
        sub, cols = ms.match(ts.labels)
        assert sub.names == ts.labels and np.array_equal(cols, np.arange(len(ts.labels)))


def _c3d_labels(path):
    import ezc3d

    return list(ezc3d.c3d(str(path))["parameters"]["POINT"]["LABELS"]["value"])


def test_plug_in_gait_set_matches_vicon_files(shared_data):
    ms = load_markerset("plug_in_gait")
    full = _c3d_labels(shared_data / "c3d_gait_samples/btk_others/FunctionalStatic.c3d")
    sub, cols = ms.match(full, ignore_unknown=True)
    assert set(sub.names) == set(ms.names)  # every full-body PiG marker (45) is in the file, and known
    lower = _c3d_labels(shared_data / "c3d_gait_samples/btk_PiG/PiG_Motion3_FF.c3d")
    sub, cols = ms.match(lower, ignore_unknown=True)
    assert sorted(sub.names) == sorted(f"{s}{m}" for s in "LR" for m in ("ASI", "PSI", "THI", "KNE", "TIB", "ANK",
                                                                         "HEE", "TOE"))
    assert [lower[i] for i in cols] == list(sub.names)
    with pytest.raises(UnknownMarkerError) as exc:
        ms.match(lower)
    text = str(exc.value)
    assert "LFEO" in text and "LKneeAnglesV" in text and "expected names" in text and "RASI" in text


def test_unknown_marker_error_lists_unknown_and_expected():
    ms = load_markerset("opensim_gait")
    with pytest.raises(UnknownMarkerError, match=r"unknown marker name\(s\) \['R.ASIS2'\].*expected names.*V.Sacral"):
        ms.subset(["R.ASIS", "R.ASIS2"])
    with pytest.raises(ConfigError, match="unknown marker set"):
        load_markerset("helen_hayes")


def test_toml_round_trip(tmp_path):
    ms = load_markerset("plug_in_gait", height_m=1.67)
    ms = replace(ms, markers=(replace(ms.markers[0], weight=2.5, fixed=True),) + ms.markers[1:])
    p = write_markerset_toml(tmp_path / "pig.toml", ms)
    back = read_markerset_toml(p)
    assert back == ms  # exact floats (repr), weights, fixed flags, order
    assert format_markerset_toml(back) == p.read_text()


def test_mapping_file_renames_labels_of_a_builtin_set(tmp_path):
    p = tmp_path / "lab.toml"
    p.write_text('name = "lab"\nbase = "plug_in_gait"\n[labels]\n"R_ASIS" = "RASI"\n"L_ASIS" = "LASI"\n'
                 '[markers]\nEXTRA = { segment = "torso", position = [0.1, 0.2, 0.0], weight = 0.5 }\n')
    lab = load_markerset(p)
    base = load_markerset("plug_in_gait")
    assert lab.marker("R_ASIS").position == base.marker("RASI").position
    assert "RASI" not in lab and "RTOE" in lab and lab.marker("EXTRA").weight == 0.5
    assert len(lab) == len(base) + 1
    bad = tmp_path / "bad.toml"
    bad.write_text('base = "plug_in_gait"\n[labels]\n"X" = "NOPE"\n')
    with pytest.raises(UnknownMarkerError, match="NOPE"):
        read_markerset_toml(bad)
    broken = tmp_path / "broken.toml"
    broken.write_text('[markers]\nA = { segment = "torso", position = [0.1, 0.2] }\n')
    with pytest.raises(InputFileError, match="position must be 3 numbers"):
        read_markerset_toml(broken)


def test_for_height_scales_positions():
    ms = load_markerset("opensim_gait")
    tall = ms.for_height(2.0)
    assert tall.reference_height_m is None
    assert np.allclose(tall.positions, ms.positions * 2.0 / 1.8, rtol=1e-14)


def _synthetic(eng, rng, ms, offsets_m):
    true = ms.with_positions(ms.positions + rng.normal(scale=offsets_m, size=ms.positions.shape))
    qs = []
    for _ in range(6):
        d = np.zeros(eng.nv)
        d[:3] = [1.0, 0.9, 0.2]
        d[3:] = rng.normal(scale=0.25, size=eng.nv - 3)
        qs.append(eng.integrate(eng.neutral(), d))
    frames = np.array([eng.point_positions(q, list(true.segments), true.positions) for q in qs])
    return true, qs, frames


def test_fit_recovers_the_pose_when_markers_are_exact(subject01, rng):
    ms = load_markerset("opensim_gait").for_height(1.8034)
    _, qs, frames = _synthetic(subject01, rng, ms, 0.0)
    fit = fit_pose_to_markers(subject01, ms, frames[0], prior_weight=0.0)
    assert fit.success and fit.rms_m < 1e-9
    # hands (no marker) and forefeet (one marker) have free rotations: compare the bodies with >= 3 markers
    R_fit, p_fit = subject01.body_placements(fit.q)
    R_true, p_true = subject01.body_placements(qs[0])
    for i, b in enumerate(subject01.body_names):
        if ms.segments.count(b) >= 3:
            assert np.allclose(R_fit[i], R_true[i], atol=1e-6) and np.allclose(p_fit[i], p_true[i], atol=1e-7), b
    cal = calibrate_markerset(ms, subject01, frames[0], labels=ms.names, height_m=None, prior_weight=1e-10)
    assert np.allclose(cal.markerset.positions, ms.positions, atol=1e-6)  # nothing to move


@pytest.mark.slow
def test_multi_frame_calibration_generalises_to_new_poses(subject01, rng):
    """Markers 2 cm off their defaults: calibrating on 6 poses leaves sub-mm residuals there, and on 3 *new* poses
    the calibrated set fits far better than the defaults (local positions are not all identifiable — e.g. the
    axial rotation of a segment whose markers are nearly collinear — but the fit is what matters)."""
    ms = load_markerset("opensim_gait").for_height(1.8034)
    true, _, frames = _synthetic(subject01, rng, ms, 0.02)
    cal = calibrate_markerset(ms, subject01, frames, labels=ms.names, frames=range(6), height_m=None,
                              prior_weight=1e-8)
    assert cal.rms_before_m > 0.01 and cal.rms_after_m < 2e-3
    _, _, new = _synthetic(subject01, rng, true, 0.0)
    for k in range(3):
        with_default = fit_pose_to_markers(subject01, ms, new[k]).rms_m
        with_cal = fit_pose_to_markers(subject01, cal.markerset, new[k]).rms_m
        assert with_cal < 0.25 * with_default, (k, with_cal, with_default)


@pytest.mark.slow
def test_static_calibration_of_opensim_subject01(shared_data, subject01):
    """Static trial: the defaults are within 4 cm rms, the moved markers fit exactly. The T-pose static moves the
    upper-limb markers away from where walking sees them; calibrating on five walking frames instead tracks the
    rest of the walk to well under 1 cm rms (measured: 2.0 cm static vs 0.4 cm walking-frame calibration)."""
    from biodyn.io import read_trc

    static = read_trc(shared_data / WALK / "subject01_static.trc")
    walk = read_trc(shared_data / WALK / "subject01_walk1.trc")
    ms = load_markerset("opensim_gait")
    res = calibrate_markerset(ms, subject01, static)
    assert res.fit.success and res.rms_before_m < 0.04 and res.rms_after_m < 1e-9
    assert res.markerset.reference_height_m is None
    dyn = calibrate_markerset(ms, subject01, walk, frames=[0, 30, 60, 90, 120])

    def walk_rms(cal, q0):
        sub, cols = cal.match(walk.labels)
        q, sq = q0, []
        for k in range(15, 151, 30):  # frames not used for the walking calibration
            f = fit_pose_to_markers(subject01, sub, walk.values[k][cols], q0=q)
            q = f.q
            sq.append(f.rms_m ** 2)
        return float(np.sqrt(np.mean(sq)))

    static_rms, dyn_rms = walk_rms(res.markerset, res.q), walk_rms(dyn.markerset, dyn.q)
    assert dyn_rms < 0.01 and dyn_rms < 0.5 * static_rms


def test_calibration_input_errors(subject01):
    ms = load_markerset("opensim_gait")
    with pytest.raises(ConfigError, match="labels are required"):
        calibrate_markerset(ms, subject01, np.zeros((3, 3)))
    with pytest.raises(UnknownMarkerError, match="R.Foo"):
        calibrate_markerset(ms, subject01, np.zeros((3, 3)), labels=["R.ASIS", "L.ASIS", "R.Foo"])
    with pytest.raises(UnitsError, match=r"look like millimetres.*pass metres"):
        fit_pose_to_markers(subject01, ms, 1e3 * subject01.point_positions(subject01.neutral(), list(ms.segments),
                                                                            ms.positions))
    with pytest.raises(ConfigError, match=r"NaN/Inf for marker\(s\) \['L.ASIS'\]"):
        fit_pose_to_markers(subject01, ms, np.where(np.arange(len(ms))[:, None] == 1, np.nan, 0.0) + np.zeros((1, 3)))
    with pytest.raises(ConfigError, match=r"height_m must be a stature in metres.*found 180\.0"):
        ms.for_height(180.0)
    with pytest.raises(ShapeError, match=r"positions must be finite with shape \(M, 3\)=\(49, 3\)"):
        ms.with_positions(np.zeros((3, 3)))
    with pytest.raises(ConfigError, match="refers to segments"):
        MarkerSet("x", (replace(ms.markers[0], segment="femur_r"),)).check_segments(SEGMENT_NAMES)


def test_plug_in_gait_static_calibration_tracks_the_walk(shared_data):
    """Vicon lower-body PiG (subject "flatFoot", 74 kg, 1.76 m): calibrate on the static file, then fit frames of
    the walking file. Vicon's lab is z-up; the model is y-up: (x, y, z)_model = (x, z, −y)_Vicon."""
    import warnings

    import ezc3d

    R_lab = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])

    def load(name):
        c = ezc3d.c3d(str(shared_data / "c3d_gait_samples/btk_PiG" / name))
        labels = list(c["parameters"]["POINT"]["LABELS"]["value"])
        pts = c["data"]["points"][:3].transpose(2, 1, 0) / 1000.0  # mm -> m
        pts[np.all(pts == 0, axis=2)] = np.nan  # ezc3d: occluded samples are zeros
        return labels, pts @ R_lab.T

    eng = build_18seg(height_m=1.76, mass_kg=74.0)
    ms = load_markerset("plug_in_gait")
    labels, static = load("PiG_Calibration3_FF.c3d")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        res = calibrate_markerset(ms, eng, static, labels=labels, ignore_unknown=True)
    assert len(res.residuals_before_m) == 16 and res.rms_before_m < 0.06 and res.rms_after_m < 1e-9
    labels, walk = load("PiG_Motion3_FF.c3d")
    sub, cols = res.markerset.match(labels, ignore_unknown=True)
    q, rms = res.q, []
    for k in range(0, walk.shape[0], 30):
        x = walk[k, cols]
        ok = np.all(np.isfinite(x), axis=1)
        f = fit_pose_to_markers(eng, sub.subset([n for n, o in zip(sub.names, ok) if o]), x[ok], q0=q)
        q = f.q
        rms.append(f.rms_m)
    assert len(rms) >= 9 and max(rms) < 0.015, rms  # measured 0.7–1.0 cm


def test_a_builtin_set_read_again_is_the_same_and_a_user_copy_is_read_from_its_own_file(tmp_path):
    """The built-in files are parsed once per process (plug_in_gait is also plug_in_gait_lower's base); reading
    them again gives the same sets, and a user's edited copy of a built-in file is read from that copy."""
    from biodyn.models import markersets as msm

    first = load_markerset("plug_in_gait")
    lower = load_markerset("plug_in_gait_lower")  # its base, plug_in_gait, from the parsed document
    assert load_markerset("plug_in_gait") == first and load_markerset("plug_in_gait_lower") == lower
    assert "plug_in_gait" in msm._BUILTIN_DOCS
    x0 = first.marker("RASI").position
    src = msm._builtin_path("plug_in_gait")
    text = src.read_text(encoding="utf-8")
    mine = tmp_path / "plug_in_gait.toml"  # same file name as the built-in one, another folder
    mine.write_text(text.replace("[markers]", "[markers]\nRXTRA = { segment = \"pelvis\", position = [0.01, 0.02, "
                                 "0.03] }", 1), encoding="utf-8")
    got = read_markerset_toml(mine)
    assert got.marker("RXTRA").position == pytest.approx((0.01, 0.02, 0.03))
    assert "RXTRA" not in load_markerset("plug_in_gait")  # the built-in set is unchanged
    assert got.marker("RASI").position == pytest.approx(x0)
