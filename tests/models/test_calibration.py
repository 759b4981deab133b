"""Calibration weights: anatomical landmarks, not the generic positions of cluster markers, set the segment axes of
the calibrated static pose (OpenSim's marker placer weighs them 1000 : 1)."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from biodyn.errors import InputFileError
from biodyn.engines import build_18seg
from biodyn.models.calibration import calibrate_markerset
from biodyn.models.markersets import MarkerSet, load_markerset, read_markerset_toml, write_markerset_toml

LANDMARKS = ("R.ASIS", "L.ASIS", "V.Sacral", "R.Knee.Lat", "R.Knee.Med", "L.Knee.Lat", "L.Knee.Med",
             "R.Ankle.Lat", "R.Ankle.Med", "L.Ankle.Lat", "L.Ankle.Med")
JOINTS = {"hip": ("pelvis", "thigh"), "knee": ("thigh", "shank")}


@pytest.fixture(scope="module")
def subject01():
    return build_18seg(height_m=1.8034, mass_kg=72.6)


def _landmarks_weighted(ms: MarkerSet) -> MarkerSet:
    return dataclasses.replace(ms, markers=tuple(
        dataclasses.replace(m, calibration_weight=1000.0 if m.name in LANDMARKS else None) for m in ms.markers))


def _equal(ms: MarkerSet) -> MarkerSet:
    return dataclasses.replace(ms, markers=tuple(dataclasses.replace(m, calibration_weight=None) for m in ms.markers))


def _relative_rotations_deg(eng, q) -> dict:
    """Rotation vector [deg] of each hip and knee (child relative to parent) at ``q``."""
    out = {}
    for side in "rl":
        for j, (p, c) in JOINTS.items():
            Rp, _ = eng.body_placement(q, p if p == "pelvis" else f"{p}_{side}")
            Rc, _ = eng.body_placement(q, f"{c}_{side}")
            out[f"{j}_{side}"] = np.degrees(Rotation.from_matrix(Rp.T @ Rc).as_rotvec())
    return out


def test_calibration_weight_toml_round_trip_and_errors(tmp_path):
    plain = _equal(load_markerset("opensim_gait"))
    np.testing.assert_array_equal(plain.calibration_weights, plain.weights)  # default: the IK weight
    ms = _landmarks_weighted(plain)
    w = dict(zip(ms.names, ms.calibration_weights))
    assert all(w[n] == 1000.0 for n in LANDMARKS) and all(w[n] == 1.0 for n in ms.names if n not in LANDMARKS)
    np.testing.assert_array_equal(ms.weights, plain.weights)  # inverse-kinematics weights are untouched
    path = write_markerset_toml(tmp_path / "set.toml", ms)
    back = read_markerset_toml(path)
    assert back == ms
    np.testing.assert_array_equal(back.calibration_weights, ms.calibration_weights)
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\n[markers]\nA = { segment = "pelvis", position = [0, 0, 0], calibration_weight = -1 }\n')
    with pytest.raises(InputFileError, match="calibration_weight must be a positive number"):
        read_markerset_toml(bad)


@pytest.mark.slow
def test_landmarks_recover_the_static_pose_despite_misplaced_clusters(subject01, rng):
    """Synthetic static trial: landmarks at their default places, every cluster marker 3 cm (σ) off its default —
    as on a real subject. Weighted landmarks give back the true hip and knee rotations; equal weights do not (the
    fit turns the segments to meet the misplaced clusters)."""
    ms = _landmarks_weighted(load_markerset("opensim_gait")).for_height(1.8034)
    is_cluster = np.array([n not in LANDMARKS for n in ms.names])
    true = ms.with_positions(ms.positions + is_cluster[:, None] * rng.normal(scale=0.03, size=ms.positions.shape))
    d = np.zeros(subject01.nv)
    d[:3] = [0.5, 0.95, 0.1]
    d[6:] = rng.normal(scale=0.05, size=subject01.nv - 6)  # a standing pose, joints within a few degrees
    q_true = subject01.integrate(subject01.neutral(), d)
    static = subject01.point_positions(q_true, list(true.segments), true.positions)
    want = _relative_rotations_deg(subject01, q_true)
    err = {}
    for label, cal_set in (("weighted", ms), ("equal", _equal(load_markerset("opensim_gait")).for_height(1.8034))):
        cal = calibrate_markerset(cal_set, subject01, static, labels=ms.names, height_m=None)
        got = _relative_rotations_deg(subject01, cal.q)
        err[label] = max(np.linalg.norm(got[k] - want[k]) for k in want)
    assert err["weighted"] < 0.5, err
    assert err["equal"] > 4.0 * err["weighted"] and err["equal"] > 2.0, err


@pytest.mark.slow
def test_subject01_static_pose_has_untwisted_knees(shared_data, subject01):
    """OpenSim's subject01 standing trial: with the landmarks weighted the calibrated knees turn ≤ 6° about the shank
    axis (measured 1.1° right, −5.0° left); with equal weights the right shank is turned −27.5° (left +15.2°)."""
    from biodyn.pipeline import select_stillest_window
    from biodyn.io import read_trc

    static = select_stillest_window(read_trc(shared_data / "opensim_subject01_walk1" / "experimental"
                                             / "subject01_static.trc"))
    twist = {}
    for label, ms in (("weighted", _landmarks_weighted(load_markerset("opensim_gait"))),
                      ("equal", _equal(load_markerset("opensim_gait")))):
        cal = calibrate_markerset(ms, subject01, static, ignore_unknown=True)
        for side in "rl":
            Rt, _ = subject01.body_placement(cal.q, f"thigh_{side}")
            Rs, _ = subject01.body_placement(cal.q, f"shank_{side}")
            twist[label, side] = float(np.degrees(Rotation.from_matrix(Rt.T @ Rs).as_euler("ZXY")[2]))
    assert abs(twist["weighted", "r"]) <= 6.0 and abs(twist["weighted", "l"]) <= 6.0, twist
    assert abs(twist["equal", "r"]) >= 20.0, twist  # what equal weights (the set's former default) do


def test_built_in_set_weighs_the_landmarks_as_opensims_marker_placer(shared_data):
    """The opensim_gait TOML's calibration weights are the MarkerPlacer weights of subject01_Setup_Scale.xml (foot
    landmarks left out, see :func:`biodyn.reproduce.gait_18seg.weigh_landmarks`)."""
    from biodyn.reproduce.gait_18seg import read_ik_task_weights, weigh_landmarks

    built_in = load_markerset("opensim_gait")
    placer = read_ik_task_weights(shared_data / "opensim_subject01_walk1" / "gait2354" / "subject01_Setup_Scale.xml")
    assert weigh_landmarks(_equal(built_in), placer) == built_in
    assert built_in == _landmarks_weighted(built_in)


def test_native_pose_fit_equals_the_python_iterations(shared_data, subject01):
    """The native kernel's fit (the default on the 18-segment model) and the Python Levenberg–Marquardt iterations
    minimise the same cost from the same start. OpenSim's subject01 static trial (averaged, the built-in set with its
    calibration weights): the same pose to 1e-5 (rad / m; measured 4.2e-6 rad, on the upper neck, which only the
    1e-4 prior holds: the Python iterations stop there on their step test), the same residuals to 1e-7 m (measured
    2.1e-8 m, on a head marker), and the
    native cost is not above the Python one (measured 8e-15 below), in fewer iterations (26 against 57)."""
    from biodyn.io import read_trc
    from biodyn.models.calibration import _with_calibration_weights, fit_pose_to_markers

    trial = read_trc(shared_data / "opensim_subject01_walk1" / "experimental" / "subject01_static.trc")
    ms = load_markerset("opensim_gait").for_height(1.8034)
    sub, cols = ms.match(trial.labels, ignore_unknown=True)
    meas = np.nanmean(trial.values[:, cols], axis=0)
    keep = np.all(np.isfinite(meas), axis=1)
    sub = _with_calibration_weights(sub.subset([n for n, k in zip(sub.names, keep) if k]))
    meas = meas[keep]
    fits = {b: fit_pose_to_markers(subject01, sub, meas, backend=b) for b in ("native", "python")}
    assert fits["native"].success and fits["python"].success
    assert fits["native"].iterations < fits["python"].iterations  # Newton with the exact Hessian
    dq = subject01.difference(fits["python"].q, fits["native"].q)
    assert np.abs(dq).max() < 1e-5, np.abs(dq).max()
    np.testing.assert_allclose(fits["native"].residuals_m, fits["python"].residuals_m, rtol=0, atol=1e-7)

    def cost(q):
        p = subject01.point_positions(q, list(sub.segments), sub.positions)
        d = subject01.difference(subject01.neutral(), q)[6:]
        return float(np.sum(sub.weights[:, None] * (p - meas) ** 2) + 1e-4 * d @ d)

    assert cost(fits["native"].q) <= cost(fits["python"].q)
    with pytest.raises(Exception, match="backend must be"):
        fit_pose_to_markers(subject01, sub, meas, backend="fortran")


@pytest.mark.slow
def test_native_pose_fit_converges_where_the_python_iterations_stop_at_their_limit(shared_data, monkeypatch,
                                                                                   tmp_path):
    """BTK's FunctionalStatic.c3d as ``biodyn id`` fits it (the 18-segment model with its marker-defined lengths, the
    Plug-in Gait joint centres as fixed markers): the Python iterations stop at their 100-iteration limit above the
    minimum (measured cost 0.0500083 against 0.0500044, the left hip 1° off about its long axis); the native fit
    (the default) reaches the minimum, the pose the Python iterations also reach when let run (1524 iterations)."""
    import biodyn.models.calibration as calibration
    from biodyn.pipeline import run_id

    folder = shared_data / "c3d_gait_samples" / "btk_others"
    seen = []
    fit = calibration.fit_pose_to_markers

    class Seen(Exception):
        pass

    def spy(engine, markerset, positions, **kw):  # the static fit's inputs; the rest of the run is not needed
        seen.append((engine, markerset, np.asarray(positions, float), kw))
        raise Seen

    monkeypatch.setattr(calibration, "fit_pose_to_markers", spy)
    with pytest.raises(Seen):
        run_id(model="18seg", markers=folder / "FunctionalWalk.c3d", static=folder / "FunctionalStatic.c3d",
               method="bottom-up", out=tmp_path, quiet=True)
    assert len(seen) == 1
    eng, ms, meas, kw = seen[0]

    def cost(q):
        p = eng.point_positions(q, list(ms.segments), ms.positions)
        d = eng.difference(eng.neutral(), q)[6:]
        return float(np.sum(ms.weights[:, None] * (p - meas) ** 2) + kw.get("prior_weight", 1e-4) * d @ d)

    native = fit(eng, ms, meas, **kw)
    short = fit(eng, ms, meas, backend="python", **kw)
    long = fit(eng, ms, meas, backend="python", **{**kw, "max_iter": 3000})
    assert native.success and native.iterations < 50
    assert not short.success and short.message == "maximum iterations reached"
    assert long.success
    assert cost(native.q) < cost(short.q) - 1e-6  # measured 3.9e-6 lower
    assert cost(native.q) <= cost(long.q) * (1 + 1e-12)
    assert np.abs(eng.difference(long.q, native.q)).max() < 1e-6  # measured 5e-9
    assert np.abs(eng.difference(short.q, native.q)).max() > 0.01  # measured 0.0172 rad (hip_l_ry)
