"""Unit-quaternion check of trajectories ``q`` (N, nq) on the 3D inverse-dynamics / optimal-accelerations path.

One numpy pass over all frames at the public entry points (``compute_inverse_dynamics_3d``,
``estimate_optimal_accelerations_3d`` on the Python and native paths, ``assign_plates_to_feet``), by the
engine's check (``PinocchioEngine``, ``|‖quat‖ − 1| ≤ 1e-5``), before any per-frame loop.
"""
from __future__ import annotations

import numpy as np
import pytest

from biodyn.dynamics.inverse3d import assign_plates_to_feet, compute_inverse_dynamics_3d
from biodyn.engines import PinocchioEngine
from biodyn.errors import NonUnitQuaternionError, ShapeError
from biodyn.estimation.optimal3d import estimate_optimal_accelerations_3d, plate_wrench_covariance
from biodyn.trial import ForcePlate, Wrench

from _biped3d import build_biped, random_motion
from _biped3d import _quaternions


@pytest.fixture(scope="module")
def gait():
    """The 57-DOF model (free-flyer + 17 spherical joints: the native kernel applies), 12 frames, two plate loads."""
    from biodyn.bench.id import _frames

    eng, t, q, v, a = _frames(12)
    n = t.size
    W = [Wrench(t, np.tile([20.0, 380.0, 5.0], (n, 1)), np.tile([0.0, 2.0, 0.0], (n, 1)),
                np.tile([0.1 * s, 0.0, 0.1 * s], (n, 1)), applied_to=b)
         for s, b in ((1.0, "hindfoot_r"), (-1.0, "forefoot_l"))]
    cov = sum(plate_wrench_covariance(force_sigma_N=[0.29, 0.87, 0.29], moment_sigma_Nm=0.87, origin=w.point[0])
              for w in W)
    return eng, t, q, v, a, W, cov


def _scaled(q, frame, i, factor):
    bad = q.copy()
    bad[frame, i:i + 4] *= factor
    return bad


def _optimal(backend):
    def run(eng, q, v, a, W, cov):
        return estimate_optimal_accelerations_3d(eng, q, v, a, wrenches=W, sigma_a=np.full(eng.nv, 0.5),
                                                 base_covariance=cov, backend=backend)
    return run


def _plates(eng, q, v, a, W, cov):
    plates = [ForcePlate(f"p{i}", w.time, w.force, w.moment + np.cross(w.point, w.force), w.point, w.moment)
              for i, w in enumerate(W)]  # moment about the plate origin (the ground origin) = free moment + p × F
    return assign_plates_to_feet(eng, q, plates)


_ENTRY = {
    "bottom-up": lambda eng, q, v, a, W, cov: compute_inverse_dynamics_3d(eng, q, v, a, wrenches=W),
    "top-down": lambda eng, q, v, a, W, cov: compute_inverse_dynamics_3d(eng, q, v, a, method="top-down"),
    "corrected": lambda eng, q, v, a, W, cov: compute_inverse_dynamics_3d(eng, q, v, a, wrenches=W,
                                                                          method="corrected"),
    "optimal-python": _optimal("python"),
    "optimal-native": _optimal("native"),
    "assign-plates": _plates,
}


@pytest.mark.parametrize("entry", list(_ENTRY))
def test_one_non_unit_frame_is_named_by_every_trajectory_entry_point(entry, gait, rng, request):
    if entry == "optimal-native":
        request.getfixturevalue("native_kernel")
    eng, t, q, v, a, W, cov = gait
    _ENTRY[entry](eng, q, v, a, W, cov)  # the unit trajectory runs
    slots = _quaternions(eng)
    assert len(slots) == 18
    name, i = slots[int(rng.integers(len(slots)))]
    frame = int(rng.integers(1, q.shape[0]))
    factor = float(rng.choice([0.9, 1.001, 1.5]))
    with pytest.raises(NonUnitQuaternionError) as info:
        _ENTRY[entry](eng, _scaled(q, frame, i, factor), v, a, W, cov)
    msg = str(info.value)
    norm = factor * np.linalg.norm(q[frame, i:i + 4])
    assert msg.startswith(f"q at frame {frame} (model 'segments18'): ")
    assert f"joint {name!r}, q[{frame}, {i}:{i + 4}], has norm {norm:.9g};" in msg
    assert f"1 of {q.shape[0]} frames have a non-unit quaternion" in msg


def test_check_runs_before_the_per_frame_passes(gait, monkeypatch):
    """The check is one pass over the trajectory *before* the hot loops: none of them is reached on a bad ``q``."""
    import biodyn.engines._native as native

    eng, t, q, v, a, W, cov = gait
    bad = _scaled(q, 3, 3, 1.01)

    def reached(*args, **kwargs):
        raise AssertionError("a per-frame pass ran on an unchecked trajectory")

    for meth in ("_joint_jacobians", "_rnea_parallel", "_base_rows", "_centroidal_map", "_placements_batch"):
        monkeypatch.setattr(PinocchioEngine, meth, reached)
    monkeypatch.setattr(native, "run_optimal_id", reached)
    for entry, run in _ENTRY.items():
        if entry == "optimal-native":  # the kernel checks in its own frame loop: next test
            continue
        with pytest.raises(NonUnitQuaternionError, match="^q at frame 3 "):
            run(eng, bad, v, a, W, cov)


def test_native_kernel_checks_in_its_frame_loop_and_the_engine_names_the_frame(gait, native_kernel, monkeypatch):
    """On the native path no separate numpy pass runs on a unit trajectory (the kernel tests the squared norms as
    it reads the quaternions); on a bad one the kernel reports the frame and the engine's check builds the error."""
    from biodyn.engines import PinocchioEngine

    eng, t, q, v, a, W, cov = gait
    calls = []
    original = PinocchioEngine._check_quaternions

    def counted(self, Q, what, *args, **kwargs):
        calls.append(np.asarray(Q).shape)
        return original(self, Q, what, *args, **kwargs)

    monkeypatch.setattr(PinocchioEngine, "_check_quaternions", counted)
    run = _ENTRY["optimal-native"]
    res = run(eng, q, v, a, W, cov)
    assert res.diagnostics["kernel"] == "native" and calls == []
    for frame, factor in ((3, 1.01), (q.shape[0] - 1, 0.99), (0, 1 + 1.2e-5)):
        with pytest.raises(NonUnitQuaternionError, match=f"^q at frame {frame} "):
            run(eng, _scaled(q, frame, 3, factor), v, a, W, cov)
    assert len(calls) == 3
    run(eng, _scaled(q, 2, 3, 1 + 0.9e-5), v, a, W, cov)  # inside the engine's tolerance: accepted


def test_first_bad_frame_and_count_over_several(gait):
    eng, t, q, v, a, W, cov = gait
    slots = _quaternions(eng)
    bad = _scaled(_scaled(_scaled(q, 9, slots[5][1], 1.1), 4, slots[2][1], 0.5), 9, slots[0][1], 2.0)
    with pytest.raises(NonUnitQuaternionError) as info:
        compute_inverse_dynamics_3d(eng, bad, v, a, wrenches=W)
    msg = str(info.value)
    i = slots[2][1]
    assert msg.startswith("q at frame 4 ")
    assert f"joint {slots[2][0]!r}, q[4, {i}:{i + 4}], has norm {0.5 * np.linalg.norm(q[4, i:i + 4]):.9g};" in msg
    assert f"2 of {q.shape[0]} frames have a non-unit quaternion" in msg


def test_tolerance_is_the_engine_tolerance(gait):
    """Quaternions rounded to six decimals (a text file) pass; the trajectory result equals the unrounded one's to
    the rounding; a norm 1 + 1.2e-5 in one frame is refused."""
    eng, t, q, v, a, W, cov = gait
    ref = compute_inverse_dynamics_3d(eng, q, v, a, wrenches=W)
    rounded = compute_inverse_dynamics_3d(eng, np.round(q, 6), v, a, wrenches=W)
    scale = np.abs(ref.tau).max()
    assert np.abs(rounded.tau - ref.tau).max() < 1e-3 * scale
    compute_inverse_dynamics_3d(eng, _scaled(q, 2, 3, 1 + 0.9e-5), v, a, wrenches=W)
    with pytest.raises(NonUnitQuaternionError, match=r"^q at frame 2 .*has norm 1\.0000[12]"):
        compute_inverse_dynamics_3d(eng, _scaled(q, 2, 3, 1 + 1.2e-5), v, a, wrenches=W)


def test_bare_pinocchio_model_is_checked_too(rng):
    """A ``pin.Model`` passed without an engine is checked with an engine built on it (named by the model)."""
    model = build_biped()
    t, q, v, a = random_motion(model, rng, n=10)
    compute_inverse_dynamics_3d(model, q, v, a, method="top-down")
    name, i = _quaternions(PinocchioEngine(model))[4]
    with pytest.raises(NonUnitQuaternionError) as info:
        compute_inverse_dynamics_3d(model, _scaled(q, 7, i, 1.2), v, a, method="top-down")
    assert str(info.value).startswith("q at frame 7 (model 'biped3d'): ")
    assert f"joint {name!r}, q[7, {i}:{i + 4}]" in str(info.value)


def test_native_kernel_and_pinocchio_take_a_non_unit_quaternion_silently_and_differently(gait, native_kernel):
    """Why the check sits before the native dispatch: on unit quaternions the kernel's RNEA equals ``pin.rnea``; on
    a non-unit (lumbar) quaternion both return finite moments, off the unit ones and off each other by ~1e-3 of
    the largest — no error, and the Python and native paths would disagree."""
    import pinocchio as pin

    from biodyn.engines._native import native_model_of, run_rnea

    eng, t, q, v, a, W, cov = gait
    m, d = eng.model, eng.model.createData()
    nm, why = native_model_of(m)
    assert nm is not None, why
    i = dict(_quaternions(eng))["lumbar"]
    bad = _scaled(q, 5, i, 1.05)
    unit_kernel, bad_kernel = run_rnea(nm, q, v, a), run_rnea(nm, bad, v, a)
    unit_pin = pin.rnea(m, d, q[5], v[5], a[5]).copy()
    bad_pin = pin.rnea(m, d, bad[5], v[5], a[5]).copy()
    scale = np.abs(unit_pin).max()
    assert np.abs(unit_kernel[5] - unit_pin).max() < 1e-10 * scale
    assert np.isfinite(bad_kernel).all() and np.isfinite(bad_pin).all()
    for x, y in ((bad_kernel[5], unit_pin), (bad_pin, unit_pin), (bad_kernel[5], bad_pin)):
        assert np.abs(x - y).max() > 1e-3 * scale
    np.testing.assert_array_equal(np.delete(bad_kernel, 5, axis=0), np.delete(unit_kernel, 5, axis=0))


def test_shape_is_checked_before_quaternions(gait):
    eng, t, q, v, a, W, cov = gait
    with pytest.raises(ShapeError, match=r"q must have shape \(N, nq\)=\(N, 75\)"):
        eng.check_configurations(q[:, :-1])
    eng.check_configurations(q)
