"""biodyn.kinematics.angles.align_angles: the 2π branch of one angle set matched to another."""
import numpy as np
from _tiers import examples
from hypothesis import given, settings
from hypothesis import strategies as st

from biodyn.kinematics.angles import align_angles


@settings(max_examples=examples(50), deadline=None)
@given(st.integers(-3, 3), st.integers(-3, 3), st.floats(-3.0, 3.0), st.integers(0, 2**32 - 1))
def test_whole_turns_are_removed(k0, k1, offset, seed):
    rng = np.random.default_rng(seed)
    ref = np.cumsum(rng.normal(scale=0.05, size=(40, 2)), axis=0) + offset
    q = ref + 2 * np.pi * np.array([k0, k1]) + rng.normal(scale=0.1, size=ref.shape)
    out = align_angles(q, ref)
    turns = (out - q) / (2 * np.pi)
    np.testing.assert_allclose(turns, np.round(turns), atol=1e-12)  # moved by whole turns only
    np.testing.assert_allclose(turns[0], [-k0, -k1], atol=1e-12)
    assert np.all(np.abs(np.mean(out - ref, axis=0)) < np.pi)


def test_the_pipeline_name_is_the_same_function():
    import biodyn.pipeline

    assert biodyn.pipeline.align_angles is align_angles
