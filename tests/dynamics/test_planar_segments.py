"""Planar Newton–Euler segment inverse dynamics: analytic cases, identities and invariances."""
from __future__ import annotations

import numpy as np
import pytest

from biodyn.dynamics.planar_segments import (
    PlanarSegment,
    compute_segment_kinematics,
    solve_chain_bottom_up,
    solve_segment_newton_euler,
)
from biodyn.errors import ConfigError, ShapeError

G = 9.81
FS = 2000.0
SEG = PlanarSegment("shank", mass=3.0, inertia=0.05, com_fraction=0.4, proximal_joint="knee")
L = 0.42


def _rotating(theta, pivot=(0.0, 0.0), length=L):
    """End points of a segment of ``length`` hinged at ``pivot`` with angle ``theta`` (N,)."""
    p = np.tile(np.asarray(pivot, float), (theta.size, 1))
    d = p + length * np.column_stack([np.cos(theta), np.sin(theta)])
    return p, d


def _solve_single(p, d, *, seg=SEG, force=None, point=None, moment=None, gravity=(0.0, -G)):
    n = p.shape[0]
    kin = compute_segment_kinematics(p, d, segment=seg, fs_hz=FS)
    return solve_segment_newton_euler(kin, segment=seg, distal_force=np.zeros((n, 2)) if force is None else force,
                                      distal_point=d if point is None else point, distal_moment=moment,
                                      gravity=gravity)


def test_static_horizontal_cantilever():
    n = 50
    p, d = _rotating(np.zeros(n))
    ld = _solve_single(p, d)
    # support carries the weight, and the moment m g d (counterclockwise: weight would turn it clockwise)
    np.testing.assert_allclose(ld.force, np.tile([0.0, SEG.mass * G], (n, 1)), atol=1e-8)
    np.testing.assert_allclose(ld.moment, SEG.mass * G * SEG.com_fraction * L, rtol=1e-12)
    assert ld.applied_to == "shank" and ld.joint == "knee" and ld.expressed_in == "lab"
    np.testing.assert_array_equal(ld.point, p)


def test_static_segment_with_distal_load():
    # hanging vertical segment holding a 10 N horizontal pull at its distal end: moment = 10 N × L
    n = 30
    p, d = _rotating(np.full(n, -np.pi / 2))
    pull = np.tile([10.0, 0.0], (n, 1))
    ld = _solve_single(p, d, force=pull)
    np.testing.assert_allclose(ld.force, np.tile([-10.0, SEG.mass * G], (n, 1)), atol=1e-9)
    # (r_d - r_p) × F_d = (0, -L) × (10, 0) = 10 L; the proximal joint must cancel it
    np.testing.assert_allclose(ld.moment, -10.0 * L, atol=1e-9)


def test_uniform_rotation_is_centripetal_and_torque_free():
    omega = 3.0
    t = np.arange(0, 1.0, 1 / FS)
    p, d = _rotating(omega * t + 0.2)
    ld = _solve_single(p, d, gravity=(0.0, 0.0))
    u = (d - p) / L
    expected = -SEG.mass * omega**2 * SEG.com_fraction * L * u
    np.testing.assert_allclose(ld.force, expected, rtol=0, atol=1e-5 * np.abs(expected).max())
    np.testing.assert_allclose(ld.moment, 0.0, atol=1e-6)


def test_uniform_angular_acceleration_under_gravity():
    # θ(t) = θ0 + α t²/2 about a fixed pivot: M = (I + m d²) α + m g d cos θ (pivot moment of gravity)
    alpha, theta0 = 4.0, -1.2
    t = np.arange(0, 0.8, 1 / FS)
    theta = theta0 + 0.5 * alpha * t**2
    p, d = _rotating(theta)
    ld = _solve_single(p, d)
    dcm = SEG.com_fraction * L
    expected = (SEG.inertia + SEG.mass * dcm**2) * alpha + SEG.mass * G * dcm * np.cos(theta)
    np.testing.assert_allclose(ld.moment, expected, rtol=1e-5, atol=1e-6)


def test_locked_two_segment_chain_equals_one_rigid_body():
    # two collinear segments locked together = one body (mass, CM and inertia combined by the parallel-axis rule)
    lower = PlanarSegment("lower", mass=1.5, inertia=0.02, com_fraction=0.3)
    upper = PlanarSegment("upper", mass=4.0, inertia=0.09, com_fraction=0.45)
    l_up, l_lo = 0.4, 0.35
    t = np.arange(0, 1.0, 1 / FS)
    theta = -np.pi / 2 + 0.6 * np.sin(2 * np.pi * 1.3 * t)
    u = np.column_stack([np.cos(theta), np.sin(theta)])
    hip = np.column_stack([0.3 * t, 0.9 + 0.02 * np.sin(2 * np.pi * 2 * t)])
    knee = hip + l_up * u
    ankle = knee + l_lo * u
    grf = np.column_stack([20 * np.sin(3 * t), 50 + 10 * t])
    cop = ankle + np.array([0.05, -0.02])
    loads = solve_chain_bottom_up([ankle, knee, hip], segments=[lower, upper], fs_hz=FS, external_force=grf,
                                  external_point=cop)
    m = lower.mass + upper.mass
    s_up = upper.com_fraction * l_up
    s_lo = l_up + lower.com_fraction * l_lo
    s = (upper.mass * s_up + lower.mass * s_lo) / m
    inertia = upper.inertia + lower.inertia + upper.mass * (s_up - s) ** 2 + lower.mass * (s_lo - s) ** 2
    whole = PlanarSegment("leg", mass=m, inertia=inertia, com_fraction=s / (l_up + l_lo))
    one = _solve_single(hip, ankle, seg=whole, force=grf, point=cop)
    np.testing.assert_allclose(loads[1].force, one.force, rtol=1e-9, atol=1e-7)
    # forces: the difference stencil is linear, so Σ m_i a_i = m a_c exactly; the moment uses the parallel-axis
    # rule, exact only for exact rigid accelerations — the O(h²) difference error remains (~1e-7 relative here)
    np.testing.assert_allclose(loads[1].moment, one.moment, rtol=0, atol=1e-6 * np.abs(one.moment).max())


def _random_chain(rng, n=400):
    t = np.arange(n) / FS
    pts = []
    base = np.column_stack([0.1 * np.sin(4 * t), 0.05 * np.cos(3 * t)])
    pts.append(base)
    for k in range(3):
        ang = rng.uniform(0, 2 * np.pi) + rng.uniform(-2, 2) * np.sin(rng.uniform(1, 6) * t + rng.uniform(0, 6))
        pts.append(pts[-1] + rng.uniform(0.2, 0.5) * np.column_stack([np.cos(ang), np.sin(ang)]))
    segs = [PlanarSegment(f"s{k}", mass=rng.uniform(1, 7), inertia=rng.uniform(0.01, 0.2),
                          com_fraction=rng.uniform(0.2, 0.8), com_lateral=rng.uniform(-0.1, 0.1)) for k in range(3)]
    force = rng.normal(0, 200, size=(n, 2))
    point = pts[0] + rng.normal(0, 0.05, size=(n, 2))
    free = rng.normal(0, 5, size=n)
    return t, pts, segs, force, point, free


def test_galilean_invariance(rng):
    t, pts, segs, force, point, free = _random_chain(rng)
    shift = np.column_stack([2.5 * t + 1.0, -0.7 * t + 3.0])
    a = solve_chain_bottom_up(pts, segments=segs, fs_hz=FS, external_force=force, external_point=point,
                              external_moment=free)
    b = solve_chain_bottom_up([p + shift for p in pts], segments=segs, fs_hz=FS, external_force=force,
                              external_point=point + shift, external_moment=free)
    for la, lb in zip(a, b):
        np.testing.assert_allclose(lb.force, la.force, rtol=1e-7, atol=1e-6)
        np.testing.assert_allclose(lb.moment, la.moment, rtol=1e-7, atol=1e-6)


def test_rotation_of_the_lab_frame(rng):
    t, pts, segs, force, point, free = _random_chain(rng)
    phi = 0.7
    rot = np.array([[np.cos(phi), -np.sin(phi)], [np.sin(phi), np.cos(phi)]])
    g = np.array([0.0, -G])
    a = solve_chain_bottom_up(pts, segments=segs, fs_hz=FS, external_force=force, external_point=point,
                              external_moment=free, gravity=g)
    b = solve_chain_bottom_up([p @ rot.T for p in pts], segments=segs, fs_hz=FS, external_force=force @ rot.T,
                              external_point=point @ rot.T, external_moment=free, gravity=rot @ g)
    for la, lb in zip(a, b):
        np.testing.assert_allclose(lb.force, la.force @ rot.T, rtol=1e-7, atol=1e-6)
        np.testing.assert_allclose(lb.moment, la.moment, rtol=1e-7, atol=1e-6)


def test_force_at_cop_equals_force_at_origin_plus_its_moment(rng):
    t, pts, segs, force, point, _ = _random_chain(rng)
    a = solve_chain_bottom_up(pts, segments=segs, fs_hz=FS, external_force=force, external_point=point)
    moment_about_origin = point[:, 0] * force[:, 1] - point[:, 1] * force[:, 0]
    b = solve_chain_bottom_up(pts, segments=segs, fs_hz=FS, external_force=force,
                              external_point=np.zeros_like(point), external_moment=moment_about_origin)
    for la, lb in zip(a, b):
        np.testing.assert_allclose(lb.moment, la.moment, rtol=1e-10, atol=1e-8)


def test_bad_input_names_what_and_where():
    p, d = _rotating(np.zeros(10))
    with pytest.raises(ShapeError, match=r"shank distal point must have shape \(10, 2\)"):
        compute_segment_kinematics(p, d[:, :1], segment=SEG, fs_hz=FS)
    with pytest.raises(ShapeError, match="zero or non-finite length at row 0"):
        compute_segment_kinematics(p, p, segment=SEG, fs_hz=FS)
    with pytest.raises(ShapeError, match="need len\\(segments\\) \\+ 1 = 2"):
        solve_chain_bottom_up([p, d, d], segments=[SEG], fs_hz=FS, external_force=np.zeros((10, 2)),
                              external_point=d)
    with pytest.raises(ConfigError, match="mass must be a positive number"):
        PlanarSegment("thigh", mass=0.0, inertia=0.1, com_fraction=0.4)
