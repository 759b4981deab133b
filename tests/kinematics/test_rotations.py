"""biodyn.kinematics.rotations against scipy.spatial.transform.Rotation (which it replaces) and rotation identities."""
from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from biodyn.kinematics.rotations import (align_point_sets, matrix_to_quaternion, quaternion_to_matrix,
                                         smallest_rotation)
from _tiers import examples

_quat = st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4).filter(lambda q: np.linalg.norm(q) > 1e-3)


@settings(max_examples=examples(80), deadline=None)
@given(q=_quat)
def test_quaternion_to_matrix_is_scipys_bit_for_bit(q):
    q = np.array(q)
    assert np.array_equal(quaternion_to_matrix(q), Rotation.from_quat(q).as_matrix())
    R = quaternion_to_matrix(q)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-14)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-14)


@settings(max_examples=examples(80), deadline=None)
@given(q=_quat, v=st.lists(st.floats(-10.0, 10.0), min_size=3, max_size=3))
def test_matrix_to_quaternion_and_apply_are_scipys_bit_for_bit(q, v):
    R = Rotation.from_quat(np.array(q)).as_matrix()
    ref = Rotation.from_matrix(R)
    got = matrix_to_quaternion(R)
    assert np.array_equal(got, ref.as_quat())
    assert np.array_equal(quaternion_to_matrix(got, normalize=False) @ np.array(v), ref.apply(np.array(v)))


def test_quaternion_to_matrix_batches():
    q = np.random.default_rng(0).normal(size=(5, 7, 4))
    assert quaternion_to_matrix(q).shape == (5, 7, 3, 3)
    np.testing.assert_array_equal(quaternion_to_matrix(q)[2, 3], quaternion_to_matrix(q[2, 3]))


@settings(max_examples=examples(50), deadline=None)
@given(seed=st.integers(0, 2**31), n=st.integers(3, 12), noise=st.floats(0.0, 0.05))
def test_align_point_sets_is_the_kabsch_rotation(seed, n, noise):
    rng = np.random.default_rng(seed)
    b = rng.normal(size=(n, 3))
    R_true = Rotation.random(random_state=seed).as_matrix()
    a = b @ R_true.T + noise * rng.normal(size=(n, 3))
    R = align_point_sets(a, b)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-13)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-13)
    ref = Rotation.align_vectors(a, b)[0].as_matrix()
    np.testing.assert_allclose(R, ref, rtol=0, atol=1e-12)  # the same SVD problem; LAPACK builds may round apart
    if noise == 0.0:
        np.testing.assert_allclose(R, R_true, atol=1e-12)


def test_smallest_rotation_is_scipys_between_coordinate_axes_bit_for_bit():
    axes = [s * np.eye(3)[i] for i in range(3) for s in (1.0, -1.0)]
    for a in axes:
        for b in axes:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # scipy warns that one vector pair leaves a rotation undetermined
                ref = Rotation.align_vectors(b[None], a[None])[0].as_matrix()
            assert np.array_equal(smallest_rotation(a, b), ref), (a, b)


@settings(max_examples=examples(80), deadline=None)
@given(a=st.lists(st.floats(-5, 5), min_size=3, max_size=3).filter(lambda v: np.linalg.norm(v) > 1e-2),
       b=st.lists(st.floats(-5, 5), min_size=3, max_size=3).filter(lambda v: np.linalg.norm(v) > 1e-2))
def test_smallest_rotation_maps_a_onto_b_about_their_normal(a, b):
    a, b = np.array(a), np.array(b)
    R = smallest_rotation(a, b)
    ua, ub = a / np.linalg.norm(a), b / np.linalg.norm(b)
    np.testing.assert_allclose(R @ ua, ub, atol=1e-12)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-13)
    angle = np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))
    assert angle == pytest.approx(np.arccos(np.clip(ua @ ub, -1, 1)), abs=1e-6)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref = Rotation.align_vectors(b[None], a[None])[0].as_matrix()
    if np.linalg.norm(np.cross(ua, ub)) > 1e-6:  # the smallest rotation is unique
        np.testing.assert_allclose(R, ref, rtol=0, atol=1e-9)
