import numpy as np
import pytest

from biodyn import TimeSeries
from biodyn.errors import MissingChannelError, ShapeError, TimeAxisError
from biodyn.signal import (butterworth_design_cutoff, differentiate_centred, differentiate_centred_second,
                           filter_butterworth)


def test_timeseries_rejects_duplicated_time_with_row_and_values():
    with pytest.raises(TimeAxisError, match=r"row 2 has value 0\.1.*row 1 with value 0\.1"):
        TimeSeries(np.array([0.0, 0.1, 0.1]), np.zeros((3, 1)), labels=("a",))


def test_timeseries_time_first_shape_and_labels():
    with pytest.raises(ShapeError):
        TimeSeries(np.arange(3.0), np.zeros((2, 3)))
    ts = TimeSeries(np.arange(4) / 100, np.arange(8.0).reshape(4, 2), labels=("x", "y"), unit="m")
    assert ts.rate_hz == pytest.approx(100.0)
    np.testing.assert_array_equal(ts.get("y"), [1, 3, 5, 7])
    with pytest.raises(MissingChannelError, match="known labels: x, y"):
        ts.get("z")


@pytest.mark.parametrize("fc,fs", [(6.0, 100.0), (9.0, 100.0), (6.0, 60.0), (15.0, 1000.0)])
def test_butterworth_net_cutoff_is_minus_3db_after_two_passes(fc, fs):
    from scipy import signal

    fd = butterworth_design_cutoff(fc, fs_hz=fs, order=4)
    b, a = signal.butter(2, fd, fs=fs)
    _, h = signal.freqz(b, a, worN=[fc], fs=fs)
    assert abs(h[0]) ** 2 == pytest.approx(1 / np.sqrt(2), rel=1e-9)  # two passes: |H|^4 = 1/2


def test_butterworth_passes_low_and_removes_high_frequencies():
    fs = 100.0
    t = np.arange(0, 10, 1 / fs)
    low = np.sin(2 * np.pi * 0.5 * t)
    high = 0.3 * np.sin(2 * np.pi * 30 * t)
    y = filter_butterworth(low + high, cutoff_hz=6.0, fs_hz=fs)
    assert np.max(np.abs(y[50:-50] - low[50:-50])) < 2e-3


def test_centred_differences_exact_on_quadratics():
    fs = 100.0
    t = np.arange(50) / fs
    x = 3 * t**2 - 2 * t + 1
    np.testing.assert_allclose(differentiate_centred(x, fs_hz=fs), 6 * t - 2, atol=1e-10)
    np.testing.assert_allclose(differentiate_centred_second(x, fs_hz=fs), 6.0, atol=1e-7)
    np.testing.assert_allclose(differentiate_centred_second(x, fs_hz=fs, step=1), 6.0, atol=1e-7)


def test_regularize_time_recovers_the_grid_behind_rounded_stamps_and_keeps_real_irregularity():
    from biodyn.timeseries import regularize_time

    t = 0.2 + np.arange(73) / 60.0
    rounded = np.round(t, 3)  # what TRC files print: steps of 16 and 17 ms
    assert set(np.round(np.diff(rounded), 3)) == {0.016, 0.017}
    np.testing.assert_allclose(regularize_time(rounded), np.linspace(rounded[0], rounded[-1], 73), atol=1e-15)
    assert np.max(np.abs(regularize_time(rounded) - t)) < 1e-3
    gappy = np.concatenate([t[:30], t[40:]])  # a real gap: left alone
    np.testing.assert_array_equal(regularize_time(gappy), gappy)


def test_smoothed_accelerations_do_not_feel_rounded_time_stamps():
    """Metamorphic: printing the times with 3 decimals must not change the spline accelerations (it did: ±50 %)."""
    import pinocchio as pin

    from biodyn.kinematics.ik import smooth_coordinates

    model = pin.Model()
    jid = model.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "hinge")
    model.appendBodyToJoint(jid, pin.Inertia.FromCylinder(1.0, 0.05, 0.4), pin.SE3.Identity())
    t = 0.2 + np.arange(120) / 60.0
    q = (0.4 * np.sin(2 * np.pi * 1.1 * t) + 0.1 * np.cos(2 * np.pi * 2.3 * t))[:, None]
    exact = smooth_coordinates(model, TimeSeries(t, q), method="butterworth", cutoff_hz=6.0)
    rounded = smooth_coordinates(model, TimeSeries(np.round(t, 3), q), method="butterworth", cutoff_hz=6.0)
    inner = slice(10, -10)
    a_true = -(0.4 * (2 * np.pi * 1.1) ** 2 * np.sin(2 * np.pi * 1.1 * exact.time)
               + 0.1 * (2 * np.pi * 2.3) ** 2 * np.cos(2 * np.pi * 2.3 * exact.time))
    scale = np.max(np.abs(a_true))
    assert np.max(np.abs(rounded.a[inner, 0] - exact.a[inner, 0])) < 0.02 * scale
    assert np.max(np.abs(exact.a[inner, 0] - a_true[inner])) < 0.05 * scale
