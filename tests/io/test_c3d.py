"""C3D reader: force plates (types 2, 3, 4 from the shared files; type 1 and type 4 built from them) against
ezc3d's own platform module, the two OpenSim C3D files against OpenSim's exported .trc/.sto, markers, analogs,
events, subject, units, and bad input."""
from __future__ import annotations

import functools
import warnings
import zipfile

import ezc3d
import numpy as np
import pytest

from biodyn.errors import BiodynWarning, InputFileError, ResampledWarning, TimeAxisError, UnitsWarning
from biodyn.io import read_c3d, read_mot, read_trc, resample_force_plate

GAIT = "c3d_gait_samples"
OSIM = "opensim_core_c3d_walking2_walking5"
PLATE_FILES = [f"{GAIT}/btk_PiG/PiG_Motion3_FF.c3d", f"{GAIT}/btk_others/FunctionalWalk.c3d",
               f"{GAIT}/btk_others/Gait.c3d", f"{GAIT}/c3dorg_sample01/Eb015pi.c3d",
               f"{GAIT}/ezc3d_testfiles_via_kineticstoolkit/FP_Type3.c3d",
               f"{GAIT}/ezc3d_testfiles_via_kineticstoolkit/Qualisys.c3d", f"{OSIM}/walking2.c3d", f"{OSIM}/walking5.c3d"]


def _read_quiet(path, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnitsWarning)  # some vendor files label plate channels 'V'
        return read_c3d(path, **kw)


@functools.cache
def _read_shared(path):
    """``path`` read once for the module with the default options (UnitsWarning ignored, as by ``_read_quiet``):
    several tests check different properties of the same shared files (a trial is not modified by a test)."""
    return _read_quiet(path)


def _ezc3d_platforms(path):
    """ezc3d's platforms as (load ON the subject, SI): force, moment about the surface centre, COP, free moment."""
    c = ezc3d.c3d(str(path), extract_forceplat_data=True)
    out = []
    for p in c["data"]["platform"]:
        ls = {"mm": 1e-3, "m": 1.0}[p["unit_position"]]
        ms = {"Nmm": 1e-3, "Nm": 1.0}[p["unit_moment"]]
        out.append(dict(force=-p["force"].T, moment_centre=-p["moment"].T * ms, cop=p["center_of_pressure"].T * ls,
                        free=-p["Tz"].T * ms, centre=p["corners"].T.mean(axis=0) * ls))
    return out


@pytest.mark.parametrize("name", PLATE_FILES)
def test_force_plates_match_ezc3d_platform_module(shared_data, name):
    path = shared_data / name
    trial = _read_shared(path)
    refs = _ezc3d_platforms(path)
    assert len(trial.force_plates) == len(refs) > 0
    for fp, ref in zip(trial.force_plates, refs):
        loaded = np.abs(fp.force[:, 2]) > 50.0
        # ezc3d's platform module gives the load the subject applies TO the plate; ForcePlate holds the reaction
        # ON the subject (upward in a z-up lab), the opposite
        np.testing.assert_allclose(fp.force, -ref["force"], rtol=0, atol=1e-9)
        if np.nanmax(np.abs(fp.force[:, 2])) > 200.0:  # a loaded plate; all these labs are z-up:
            assert np.nanmax(fp.force[:, 2]) > 200.0  # the ground pushes the subject up
        moment_centre = fp.moment + np.cross(fp.origin - ref["centre"], fp.force)  # from the origin, not the COP
        np.testing.assert_allclose(moment_centre, -ref["moment_centre"], rtol=0, atol=1e-9)
        np.testing.assert_allclose(fp.cop[loaded], ref["cop"][loaded], rtol=0, atol=1e-10)
        normal = np.cross(fp.corners[0] - fp.corners[1], fp.corners[0] - fp.corners[3])
        normal /= np.linalg.norm(normal)
        free_ref = np.outer(ref["free"] @ normal, normal)  # ezc3d keeps the (tiny) tangential part
        np.testing.assert_allclose(fp.free_moment[loaded], -free_ref[loaded], rtol=0, atol=1e-9)
        tangential = fp.free_moment - np.outer(fp.free_moment @ normal, normal)
        assert np.nanmax(np.abs(tangential), initial=0.0) < 1e-12
        if fp.plate_type != 3:  # Kistler COP correction (FPCOPPOLY) moves the COP off the moment's line
            # the moment about the transducer origin and the wrench at the COP describe the same load
            np.testing.assert_allclose(fp.as_wrench().moment_about(fp.origin)[loaded], fp.moment[loaded], atol=1e-9)
            np.testing.assert_allclose(ref["free"][loaded], free_ref[loaded], atol=1e-9)
        assert fp.plate_type in (2, 3, 4)


def test_plate_types_present_in_the_shared_files(shared_data):
    kinds = {fp.plate_type for name in PLATE_FILES for fp in _read_shared(shared_data / name).force_plates}
    assert kinds == {2, 3, 4}


@pytest.mark.parametrize("walk", ["walking2", "walking5"])
def test_opensim_c3d_files_match_opensim_exports(shared_data, walk):
    folder = shared_data / OSIM
    trial = read_c3d(folder / f"{walk}.c3d", cop_threshold_n=0.0)
    ref = read_trc(folder / "opensim_reference" / f"std_{walk}_markers.trc")
    idx = np.rint(ref.time * 250).astype(int)  # every 10th frame (PROVENANCE.md)
    np.testing.assert_allclose(trial.markers.time[idx], ref.time, atol=1e-12)
    ours = trial.markers.select(list(ref.labels)).values[idx]
    np.testing.assert_array_equal(np.isnan(ours), np.isnan(ref.values))
    np.testing.assert_allclose(ours, ref.values, rtol=0, atol=5.1e-5, equal_nan=True)  # std rounded to 0.1 mm
    at_origin = read_mot(folder / "opensim_reference" / f"std_{walk}_grfs.sto")
    at_cop = read_mot(folder / "opensim_reference" / f"std_cop_{walk}_grfs.sto")
    for k, fp in enumerate(trial.force_plates, start=1):
        rows = np.rint((at_origin.time - fp.time[0]) * 2000).astype(int)  # every 100th analog sample

        def cols(table, letter, scale=1.0):
            return np.column_stack([table.get(f"{letter}{k}_{j}") for j in (1, 2, 3)]) * scale

        # OpenSim's C3DFileAdapter exports the ground reaction on the subject, as ForcePlate holds it
        np.testing.assert_allclose(fp.force[rows], cols(at_origin, "f"), rtol=0, atol=1e-8)
        centre = cols(at_origin, "p", 1e-3)
        np.testing.assert_allclose(centre, np.broadcast_to(fp.corners.mean(axis=0), centre.shape), atol=1e-9)
        moment_centre = fp.moment[rows] + np.cross(fp.origin - centre, fp.force[rows])
        np.testing.assert_allclose(moment_centre, cols(at_origin, "m", 1e-3), rtol=0, atol=1e-8)
        np.testing.assert_allclose(fp.cop[rows], cols(at_cop, "p", 1e-3), rtol=0, atol=1e-9)
        np.testing.assert_allclose(fp.free_moment[rows], cols(at_cop, "m", 1e-3), rtol=0, atol=1e-8)


def test_markers_analogs_rates_and_units(shared_data):
    path = shared_data / OSIM / "walking2.c3d"
    trial = _read_shared(path)
    c = ezc3d.c3d(str(path))
    raw = c["data"]["points"][:3].transpose(2, 1, 0)
    assert trial.markers.meta["rate_hz"] == 250.0 and trial.analogs.meta["rate_hz"] == 2000.0
    assert trial.markers.values.shape == (1249, 44, 3) and trial.analogs.values.shape == (9992, 12)
    np.testing.assert_allclose(trial.markers.values, raw * 1e-3, rtol=1e-15, equal_nan=True)
    assert 0.4 < np.isnan(trial.markers.values[..., 0]).mean() < 0.6  # ≈50 % gaps (PROVENANCE.md)
    np.testing.assert_array_equal(trial.analogs.values, c["data"]["analogs"][0].T)
    assert trial.analogs.unit[3] == "Nmm" and trial.analogs.labels[:3] == ("Fx1", "Fy1", "Fz1")
    np.testing.assert_allclose(np.diff(trial.analogs.time), 1 / 2000, rtol=1e-9)
    assert trial.force_plates[0].time is trial.analogs.time or np.array_equal(trial.force_plates[0].time,
                                                                                trial.analogs.time)
    assert trial.subject.name == "Treadmill"


def test_cop_threshold(shared_data):
    trial = read_c3d(shared_data / OSIM / "walking2.c3d", cop_threshold_n=100.0)
    for fp in trial.force_plates:
        low = np.abs(fp.force[:, 2]) < 100.0
        assert low.any() and (~low).any()
        assert np.isnan(fp.cop[low]).all() and np.isnan(fp.free_moment[low]).all()
        assert np.isfinite(fp.cop[~low]).all() and np.isfinite(fp.moment).all()
        cop = fp.cop[~low][:, :2]
        lo, hi = fp.corners[:, :2].min(axis=0), fp.corners[:, :2].max(axis=0)
        on_plate = np.all((cop > lo) & (cop < hi), axis=1)
        assert on_plate.mean() > 0.9 and np.all((cop > lo - 0.05) & (cop < hi + 0.05))  # loaded COP on the plate


def test_events_subject_and_model_outputs(shared_data):
    path = shared_data / GAIT / "btk_PiG" / "PiG_Motion3_FF.c3d"
    trial = _read_shared(path)
    c = ezc3d.c3d(str(path))
    ev = c["parameters"]["EVENT"]
    times = 60 * ev["TIMES"]["value"][0] + ev["TIMES"]["value"][1]
    for key, context, label in (("left_foot_strike", "Left", "Foot Strike"), ("right_foot_off", "Right", "Foot Off")):
        sel = [t for t, cx, lb in zip(times, ev["CONTEXTS"]["value"], ev["LABELS"]["value"]) if cx == context and
               lb == label]
        assert trial.events[key] == tuple(sorted(sel)) and len(sel) == 3
    t0, t1 = trial.markers.time[0], trial.markers.time[-1]
    assert all(t0 <= t <= t1 for v in trial.events.values() for t in v)
    assert trial.subject.mass_kg == 74.0 and trial.subject.height_m == pytest.approx(1.76)
    outputs = trial.markers.meta["model_outputs"]
    assert "RKneeMoment" in outputs and "LHipAnglesV" in outputs and "RKneeMoment" not in trial.markers.labels
    assert {"LASI", "RASI", "LTOE", "RTOE"} <= set(trial.markers.labels)
    assert len(trial.markers.labels) + len(outputs) == c["parameters"]["POINT"]["USED"]["value"][0]


def test_flattened_event_times_and_duplicate_labels(shared_data):
    with pytest.warns(UnitsWarning, match=r"units \['V'\].*assumed N·mm.*ANALOG:UNITS to silence"):
        fw = read_c3d(shared_data / GAIT / "btk_others" / "FunctionalWalk.c3d")
    assert len(fw.events["left_foot_strike"]) == 3 and fw.events["right_foot_off"][0] > 4.0
    gait = read_c3d(shared_data / GAIT / "btk_others" / "Gait.c3d")  # BTK notes duplicate labels RKNE, RANK ...
    assert len(set(gait.markers.labels)) == len(gait.markers.labels) and "RKNE_2" in gait.markers.labels


def _rewrite(src, dst, edit):
    c = ezc3d.c3d(str(src))
    edit(c)
    c.write(str(dst))
    return dst


def _with_point_units(src, dst, unit: str):
    """``src`` rewritten by ezc3d with POINT:UNITS = ``unit`` (the values untouched)."""
    return _rewrite(src, dst, lambda c: c["parameters"]["POINT"]["UNITS"].__setitem__("value", [unit]))


def test_point_units_declared_missing_or_contradicted(tmp_path, shared_data):
    src = shared_data / OSIM / "walking5.c3d"
    ref = _read_shared(src)
    wrong = _with_point_units(src, tmp_path / "wrong.c3d", "m")
    with pytest.warns(UnitsWarning, match=r"declares length unit 'm'.*look like 'mm'.*units='mm'"):
        as_declared = read_c3d(wrong)
    np.testing.assert_allclose(as_declared.markers.values, ref.markers.values * 1e3, rtol=1e-6, equal_nan=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UnitsWarning)
        explicit = read_c3d(wrong, units="mm")
    np.testing.assert_allclose(explicit.markers.values, ref.markers.values, rtol=1e-6, equal_nan=True)
    for fp, fq in zip(explicit.force_plates, ref.force_plates):
        np.testing.assert_allclose(fp.cop, fq.cop, rtol=1e-6, equal_nan=True)


def test_type1_and_type4_plates_built_from_a_type2_plate(tmp_path, shared_data):
    """Metamorphic: the same load stored as type 1 (COP, Tz channels) and type 4 (calibration matrix) reads the same."""
    src = shared_data / OSIM / "walking2.c3d"
    ref = read_c3d(src, cop_threshold_n=0.0)
    c = ezc3d.c3d(str(src))
    an = c["data"]["analogs"]
    origin = c["parameters"]["FORCE_PLATFORM"]["ORIGIN"]["value"].copy()
    # type 4: store raw = CAL^-1 [F; M] for plate 1 with a well-conditioned calibration matrix
    rng = np.random.default_rng(7)
    cal = np.eye(6) + 0.05 * rng.standard_normal((6, 6))
    rows = slice(0, 6)
    raw4 = np.linalg.solve(cal, an[0, rows, :])
    c4 = ezc3d.c3d(str(src))
    c4["data"]["analogs"][0, rows, :] = raw4
    c4["parameters"]["FORCE_PLATFORM"]["TYPE"]["value"] = np.array([4, 2])
    c4["parameters"]["FORCE_PLATFORM"]["CAL_MATRIX"]["value"] = np.stack([cal, np.eye(6)], axis=2)
    c4.write(str(tmp_path / "t4.c3d"))
    t4 = read_c3d(tmp_path / "t4.c3d", cop_threshold_n=0.0)
    # type 1: channels Fx Fy Fz COPx COPy Tz in plate axes, COP relative to the surface centre [mm, N·mm]
    fp = ref.force_plates[0]
    R = np.column_stack([fp.corners[0] - fp.corners[1], np.zeros(3), np.zeros(3)])
    x = R[:, 0] / np.linalg.norm(R[:, 0])
    z = np.cross(x, fp.corners[0] - fp.corners[3])
    z /= np.linalg.norm(z)
    R = np.column_stack([x, np.cross(z, x), z])
    f_plate = fp.force @ R  # the channels, in the plate axes of the reader
    cop_plate = (fp.cop - fp.corners.mean(axis=0)) @ R * 1e3
    tz_plate = (fp.free_moment @ R)[:, 2] * 1e3
    c1 = ezc3d.c3d(str(src))
    c1["data"]["analogs"][0, rows, :] = np.column_stack([f_plate, cop_plate[:, :2], tz_plate]).T
    c1["parameters"]["FORCE_PLATFORM"]["TYPE"]["value"] = np.array([1, 2])
    origin[:2, 0] = 0.0
    c1["parameters"]["FORCE_PLATFORM"]["ORIGIN"]["value"] = origin
    c1.write(str(tmp_path / "t1.c3d"))
    t1 = read_c3d(tmp_path / "t1.c3d", cop_threshold_n=0.0)
    # ezc3d writes float32 (channels, corners, calibration): agreement to float32 precision
    loaded = np.abs(fp.force[:, 2]) > 20.0  # the COP of an unloaded plate is ill-conditioned
    for other in (t4.force_plates[0], t1.force_plates[0]):
        assert other.plate_type in (1, 4)
        np.testing.assert_allclose(other.force, fp.force, rtol=1e-5, atol=1e-3)
        np.testing.assert_allclose(other.cop[loaded], fp.cop[loaded], rtol=0, atol=2e-6)
        np.testing.assert_allclose(other.free_moment[loaded], fp.free_moment[loaded], rtol=1e-5, atol=1e-4)
        np.testing.assert_allclose(other.moment, fp.moment, rtol=1e-5, atol=1e-3)


def test_resample_force_plate_to_marker_rate_is_reported(shared_data):
    trial = _read_shared(shared_data / OSIM / "walking2.c3d")
    fp = trial.force_plates[0]
    with pytest.warns(ResampledWarning, match=r"resampled from 2000 Hz to 250 Hz"):
        low = resample_force_plate(fp, trial.markers.time)
    # marker frame i coincides with analog sample 8 i: interpolation returns the samples themselves
    np.testing.assert_allclose(low.force, fp.force[::8][:trial.markers.n_samples], rtol=0, atol=1e-9)
    np.testing.assert_allclose(low.cop, fp.cop[::8][:trial.markers.n_samples], rtol=0, atol=1e-12, equal_nan=True)
    with pytest.raises(TimeAxisError, match=r"time spans 4.*5 s but force plate FP1 covers 0.*4\.9955 s.*no "
                                            r"extrapolation"):
        resample_force_plate(fp, np.array([4.0, 5.0]))


def test_zipped_kineticstoolkit_walk_four_plates(tmp_path, shared_data):
    with zipfile.ZipFile(shared_data / GAIT / "kineticstoolkit" / "walk.c3d.zip") as z:
        z.extract("walk.c3d", tmp_path)
    trial = read_c3d(tmp_path / "walk.c3d")
    peaks = [np.max(np.abs(fp.force[:, 2])) for fp in trial.force_plates]
    assert len(peaks) == 4 and peaks[2] < 20 and min(peaks[0], peaks[1], peaks[3]) > 800  # PROVENANCE.md
    assert trial.subject.mass_kg == pytest.approx(73.4) and trial.subject.height_m == pytest.approx(1.639)
    refs = _ezc3d_platforms(tmp_path / "walk.c3d")
    for fp, ref in zip(trial.force_plates, refs):
        loaded = np.abs(fp.force[:, 2]) > 50.0
        np.testing.assert_allclose(fp.cop[loaded], ref["cop"][loaded], rtol=0, atol=1e-10)


# ------------------------------------------------------------------------------------------------ bad input
def test_truncated_data_block_names_frame_and_byte(tmp_path, shared_data):
    raw = (shared_data / GAIT / "ezc3d_testfiles_via_kineticstoolkit" / "FP_Type3.c3d").read_bytes()
    cut = tmp_path / "cut.c3d"
    cut.write_bytes(raw[:8700])
    with pytest.raises(InputFileError, match=r"cut\.c3d \(frame 1, byte \d+\): data block truncated"):
        read_c3d(cut)
    cut.write_bytes(raw[:3000])  # inside the parameter section
    with pytest.raises(InputFileError, match=r"cut\.c3d \(byte \d+\): .*(past the end|cut by the end)"):
        read_c3d(cut)


def test_corrupt_parameter_offset_and_not_a_c3d(tmp_path, shared_data):
    raw = bytearray((shared_data / GAIT / "ezc3d_testfiles_via_kineticstoolkit" / "FP_Type3.c3d").read_bytes())
    pstart = (raw[0] - 1) * 512
    nchar = raw[pstart + 4]
    raw[pstart + 6 + nchar] ^= 0x10  # the first group's offset to the next entry
    bad = tmp_path / "bad.c3d"
    bad.write_bytes(bytes(raw))
    with pytest.raises(InputFileError, match=r"bad\.c3d \(byte \d+\):"):
        read_c3d(bad)
    text = tmp_path / "text.c3d"
    text.write_text("time\tx\n" * 100)
    with pytest.raises(InputFileError, match=r"text\.c3d \(byte \d\): .*not a C3D file"):
        read_c3d(text)


def test_unknown_point_unit_is_guessed_and_plates_without_analogs_warn(tmp_path, shared_data):
    src = shared_data / OSIM / "walking5.c3d"
    ref = _read_shared(src)
    odd = _with_point_units(src, tmp_path / "odd.c3d", "mete")
    with pytest.warns(UnitsWarning, match=r"unknown length unit 'mete'; using 'mm' guessed.*Pass units='mm'"):
        guessed = read_c3d(odd)
    np.testing.assert_allclose(guessed.markers.values, ref.markers.values, rtol=1e-6, equal_nan=True)

    def drop_analogs(c):
        c["data"]["analogs"] = np.zeros((1, 0, 0))
        for name, value in (("USED", np.array([0])), ("RATE", np.array([0.0])), ("LABELS", [])):
            c["parameters"]["ANALOG"][name]["value"] = value

    bare = _rewrite(src, tmp_path / "bare.c3d", drop_analogs)
    with pytest.warns(BiodynWarning, match=r"FORCE_PLATFORM:USED=2 but the file has no analog data.*markers are usable"):
        trial = read_c3d(bare)
    assert trial.force_plates == () and trial.analogs is None
    np.testing.assert_allclose(trial.markers.values, ref.markers.values, rtol=1e-6, equal_nan=True)
