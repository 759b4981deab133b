"""The lab error model's standard uncertainties: Monte Carlo checks of each propagation, reduction to the sensor
weights when they are zero, and the 1 kHz residual floor of the optimal method on the Rajagopal running trial."""
from __future__ import annotations

import re
import warnings
from dataclasses import replace

import numpy as np
import pytest

from biodyn.errors import ConfigError
from biodyn.estimation.lab_uncertainty import (
    LabUncertainty,
    check_uncertainty,
    coordinate_lab_sigma,
    correlated_coordinate_sigma,
    plate_calibration_covariance,
    segment_mass_covariance,
)
from biodyn.estimation.planar_optimal import estimate_optimal_accelerations, lab_row_covariance
from biodyn.models.cahouet import build_cahouet_model
from biodyn.models.planar import compute_ankle_wrench, compute_ground_reaction
from biodyn.signal import differentiate_centred, differentiate_centred_second, filter_butterworth


def _movement(fs, T=4.0):
    """A periodic movement over [0, T): three harmonics of 1 Hz [rad]."""
    t = np.arange(int(round(T * fs))) / fs
    q = 0.5 * np.sin(2 * np.pi * t) + 0.2 * np.sin(2 * np.pi * 2 * t + 0.7) + 0.05 * np.cos(2 * np.pi * 3 * t)
    return t, q


def _process(x, fs):
    """The planar processing: 6 Hz zero-lag Butterworth, centred differences (±Δt velocity, ±2Δt acceleration)."""
    f = filter_butterworth(x, cutoff_hz=6.0, fs_hz=fs)
    return differentiate_centred(f, fs_hz=fs), differentiate_centred_second(f, fs_hz=fs, step=2)


def _surrogate(q, rng, k):
    """k random-phase surrogates of q − mean (same power spectrum), unit variance, shape (N, k)."""
    Q = np.fft.rfft(q - q.mean())
    ph = np.exp(2j * np.pi * rng.uniform(size=(Q.size, k)))
    ph[0] = 1.0
    x = np.fft.irfft(Q[:, None] * ph, n=q.size, axis=0)
    return x / np.sqrt(np.mean((q - q.mean()) ** 2))


@pytest.mark.parametrize("fs", [100.0, 1000.0])
def test_correlated_sigma_matches_monte_carlo_through_the_processing(fs):
    t, q = _movement(fs)
    v, a = _process(q[:, None], fs)
    sl = slice(int(0.5 * fs), -int(0.5 * fs))  # filter and stencil edges out
    sq = 0.02
    sv, sa = correlated_coordinate_sigma([sq], t[sl], v[sl], a[sl])
    xi = _surrogate(q, np.random.default_rng(1), 400)
    ev, ea = _process(sq * xi, fs)
    mc_v = np.sqrt(np.mean(ev[sl] ** 2))
    mc_a = np.sqrt(np.mean(ea[sl] ** 2))
    assert sv[0] == pytest.approx(mc_v, rel=0.1)
    assert sa[0] == pytest.approx(mc_a, rel=0.1)


def test_lab_sigma_does_not_shrink_with_the_sampling_rate_but_the_sensor_sigma_does():
    out = {}
    for fs in (250.0, 1000.0):
        t, q = _movement(fs)
        v, a = _process(q[:, None], fs)
        sl = slice(int(0.5 * fs), -int(0.5 * fs))
        lab = correlated_coordinate_sigma([0.02], t[sl], v[sl], a[sl])[1][0]
        sensor = _process(np.random.default_rng(3).standard_normal((q.size, 100)) * 0.02, fs)[1][sl].std()
        out[fs] = (lab, sensor)
    assert out[1000.0][0] == pytest.approx(out[250.0][0], rel=0.02)
    # white errors: variance of the 6 Hz-filtered second difference ∝ 1/fs (the ±2Δt stencil's own low-pass
    # lowers it a little more at the lower rate)
    assert out[1000.0][1] / out[250.0][1] == pytest.approx(0.5, rel=0.1)


def test_coordinate_sigma_formula_and_bad_values():
    lab = LabUncertainty()
    s = coordinate_lab_sigma(lab, [False, True], lever_m=[0.4, 1.0])
    assert s[0] == pytest.approx(np.sqrt(2) * np.hypot(0.005, 0.01) / 0.4)
    assert s[1] == pytest.approx(0.005)
    with pytest.raises(ConfigError, match="soft_tissue_sd_m must be a finite standard deviation"):
        LabUncertainty(soft_tissue_sd_m=-1.0)
    with pytest.raises(ConfigError, match="--uncertainty must be one of sensor, lab, found 'gum'"):
        check_uncertainty("gum")


def test_plate_calibration_covariance_matches_monte_carlo():
    rng = np.random.default_rng(4)
    F = np.array([[30.0, 700.0, -20.0], [-80.0, 1500.0, 40.0]])
    o = np.array([[0.3, 0.0, 0.1], [1.2, 0.0, -0.2]])
    lab = LabUncertainty()
    S = plate_calibration_covariance(F, o, [0.0, 1.0, 0.0], lab)
    n = 100_000
    g = 1 + lab.plate_gain_rel_sd * rng.standard_normal((n, 1, 3))
    do = lab.cop_sd_m * rng.standard_normal((n, 1, 2))
    # COP offsets in the two horizontal axes of the function (orthogonal to y): z and x, whichever order
    dpt = np.zeros((n, 1, 3))
    dpt[..., 0], dpt[..., 2] = do[..., 0], do[..., 1]
    Fm = F * g
    w = np.concatenate([Fm, np.cross(o + dpt, Fm)], axis=-1)
    w0 = np.concatenate([F, np.cross(o, F)], axis=-1)
    d = w - w0
    mc = np.einsum("nti,ntj->tij", d, d) / n
    scale = np.sqrt(np.einsum("tii->ti", S))
    np.testing.assert_allclose(mc / (scale[:, :, None] * scale[:, None, :]),
                               S / (scale[:, :, None] * scale[:, None, :]), atol=0.02)


def test_segment_masses_redistributed_cancel_under_a_common_acceleration():
    t = np.linspace(0, 1, 101)
    p = np.zeros((101, 3, 3))
    p[:, :, 1] = (0.5 * 9.81 * t**2)[:, None] + np.array([0.1, 0.5, 1.0])  # all free-falling upwards alike
    S = segment_mass_covariance(t, p, [10.0, 30.0, 20.0], [0.0, -9.81, 0.0], LabUncertainty())
    assert np.abs(S[5:-5, :3, :3]).max() < 1e-9   # Σ δm = 0: no force error from a common acceleration
    S2 = segment_mass_covariance(t, p, [10.0, 30.0, 20.0], [0.0, -9.81, 0.0],
                                 LabUncertainty(keep_body_mass=False))
    # not weighed: σ_F,y² = Σ (σ_m m_i)² (a − g)²
    assert S2[50, 1, 1] == pytest.approx(sum((0.05 * m * 2 * 9.81) ** 2 for m in (10.0, 30.0, 20.0)), rel=1e-3)


def _planar_trial(fs=100.0):
    model, _ = build_cahouet_model(1.82, 70.0, plate_to_ankle_m=0.1)
    t = np.arange(int(2 * fs)) / fs
    w = 2 * np.pi
    amp = np.array([0.02, 0.04, 1.0])
    th = np.array([-0.03, 0.03, np.pi + 0.35]) + amp * (1 - np.cos(w * t))[:, None] / 2
    td = amp * (w * np.sin(w * t))[:, None] / 2
    tdd = amp * (w**2 * np.cos(w * t))[:, None] / 2
    return model, t, th, td, tdd, compute_ground_reaction(model, th, td, tdd)


def test_planar_bsp_rows_match_monte_carlo():
    model, t, th, td, tdd, plate = _planar_trial()
    lab = replace(LabUncertainty.zero(), mass_rel_sd=0.05, com_len_sd=0.03, inertia_rel_sd=0.10)
    C = lab_row_covariance(model, th, td, tdd, plate, fs_hz=100.0, lab=lab)[:, :3, :3]
    rng = np.random.default_rng(5)
    m, c, J, L = (model.array(k) for k in ("masses", "com_distances", "inertias", "lengths"))
    w0 = compute_ankle_wrench(model, th, td, tdd)
    d = []
    for _ in range(400):
        z = rng.standard_normal((3, 3))
        mm = m * (1 + 0.05 * z[0])
        mm = mm * m.sum() / mm.sum()
        pert = replace(model, masses=tuple(mm), com_distances=tuple(c + 0.03 * L * z[1]),
                       inertias=tuple(J * (1 + 0.1 * z[2])))
        d.append(compute_ankle_wrench(pert, th, td, tdd) - w0)
    d = np.array(d)
    mc = np.sqrt(np.mean(d**2, axis=(0, 1)))
    gum = np.sqrt(np.mean(np.einsum("tii->ti", C), axis=0))
    np.testing.assert_allclose(gum, mc, rtol=0.1)


def test_planar_weights_reduce_to_the_sensor_ones_when_the_lab_sigma_are_zero():
    model, t, th, td, tdd, plate = _planar_trial()
    rng = np.random.default_rng(6)
    th_m = th + 1e-3 * rng.standard_normal(th.shape)
    kw = dict(fs_hz=100.0, e_theta_rad=np.deg2rad(1.0), e_force=(1.0, 3.0, 3.0))
    a = estimate_optimal_accelerations(model, th_m, plate, **kw)
    b = estimate_optimal_accelerations(model, th_m, plate, lab=LabUncertainty.zero(), **kw)
    np.testing.assert_array_equal(a.weights, b.weights)
    np.testing.assert_array_equal(a.theta_ddot, b.theta_ddot)
    c = estimate_optimal_accelerations(model, th_m, plate, lab=LabUncertainty(), **kw)
    assert np.all(c.weights <= a.weights)  # variances only add
    # the force rows lose most of their weight to the plate gain, COP, BSP and correlated angle errors (measured
    # medians 0.26, 0.24, 0.12 of the sensor weights); the kinematic rows less (1° white errors dominate at 100 Hz)
    assert np.all(np.median(c.weights[:, :3] / a.weights[:, :3], axis=0) < 0.3)


# ------------------------------------------------------------------------------------------ 1 kHz data floor
RUN = "bmc_duarte_gait_and_running/opensim_running_ModSim2018"


@pytest.mark.data
@pytest.mark.slow
def test_rajagopal_running_at_1khz_optimal_residual_within_10_percent_of_bottom_up(shared_data, tmp_path):
    """Issue 16 part 4: the sensor-only weights leave 17 % / 25 %; the lab weights bring both under 10 %."""
    from scipy.interpolate import CubicSpline

    from biodyn.io import read_sto, write_mot
    from biodyn.pipeline._id_dynamics import compute_id_dynamics
    from biodyn.pipeline._id_kinematics import compute_id_kinematics
    from biodyn.pipeline._id_models import load_model
    from biodyn.pipeline._id_read import read_id_inputs
    from biodyn.timeseries import TimeSeries

    d = shared_data / RUN
    grf = d / "ExpData/grf_run.mot"
    loads = tmp_path / "loads.xml"
    loads.write_text(re.sub(r"<datafile>.*?</datafile>", f"<datafile>{grf}</datafile>",
                            (d / "ID/grf_setup.xml").read_text(), flags=re.S))
    ik = read_sto(d / "IK/results/ik_output_run.mot")
    t = np.arange(ik.time[0], ik.time[-1] + 1e-9, 1e-3)
    coords = write_mot(tmp_path / "ik_1khz.mot", TimeSeries(t, CubicSpline(ik.time, ik.values, axis=0)(t),
                                                            labels=ik.labels, meta=ik.meta), in_degrees=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        lm = load_model(str(d / "Scale/Rajagopal2015_scaled.osim"))
        kin = compute_id_kinematics(read_id_inputs(lm, grf=grf, coordinates=coords, external_loads=loads),
                                    time_range=(0.0, 0.72))
        bu = compute_id_dynamics(kin, method="bottom-up").inverse_dynamics.diagnostics
        ratio = {}
        for u in ("sensor", "lab"):
            dg = compute_id_dynamics(kin, method="optimal", uncertainty=u).inverse_dynamics.diagnostics
            ratio[u] = (dg["residual_force_rms_N"] / bu["residual_force_rms_N"],
                        dg["residual_moment_rms_Nm"] / bu["residual_moment_rms_Nm"])
    assert ratio["lab"][0] <= 0.10 and ratio["lab"][1] <= 0.10, ratio
    assert ratio["sensor"][0] > 0.10 and ratio["sensor"][1] > 0.10, ratio  # the finding, kept visible


@pytest.mark.data
@pytest.mark.slow
def test_gait18_subject01_lab_weights_keep_the_residual_small_and_the_moments(shared_data):
    """60 Hz walking on the 18-segment model: lab weights leave 3.1 % / 1.3 % of bottom-up's residual (sensor:
    1.6 % / 1.1 %) — the plates' calibration and the segment masses now share the inconsistency — and move the
    joint moments by less than 0.3 N·m RMS from the sensor-weighted ones."""
    from biodyn.pipeline._id_dynamics import compute_id_dynamics
    from biodyn.pipeline._id_kinematics import compute_id_kinematics
    from biodyn.pipeline._id_models import load_model
    from biodyn.pipeline._id_read import read_id_inputs

    d = shared_data / "opensim_subject01_walk1" / "experimental"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        lm = load_model("18seg", height_m=1.8, mass_kg=72.6, static=d / "subject01_static.trc",
                        markerset="opensim_gait")
        kin = compute_id_kinematics(read_id_inputs(lm, grf=d / "subject01_walk1_grf.mot",
                                                   markers=d / "subject01_walk1.trc"))
        bu = compute_id_dynamics(kin, method="bottom-up").inverse_dynamics
        runs = {u: compute_id_dynamics(kin, method="optimal", uncertainty=u) for u in ("sensor", "lab")}
    for u, r in runs.items():
        dg = r.inverse_dynamics.diagnostics
        assert dg["residual_force_rms_N"] <= 0.10 * bu.diagnostics["residual_force_rms_N"], u
        assert dg["residual_moment_rms_Nm"] <= 0.10 * bu.diagnostics["residual_moment_rms_Nm"], u
    assert runs["lab"].filters["weights"]["uncertainty"] == "lab"
    names = bu.coordinate_names
    legs = [names.index(c) for c in names if c.startswith(("hip_", "knee_", "ankle_"))]
    dtau = runs["lab"].inverse_dynamics.tau[:, legs] - runs["sensor"].inverse_dynamics.tau[:, legs]
    assert np.sqrt(np.mean(dtau**2, axis=0)).max() < 0.3


def test_3d_terms_vanish_with_zero_lab_sigma_and_scale_with_them():
    from biodyn.engines import build_18seg
    from biodyn.estimation.lab_uncertainty import compute_lab_terms_3d
    from biodyn.trial import Wrench

    eng = build_18seg(height_m=1.8, mass_kg=72.6)
    n = 60
    t = np.arange(n) / 100.0
    rng = np.random.default_rng(7)
    v = 0.3 * np.sin(2 * np.pi * t[:, None] + rng.uniform(0, 6, eng.nv))
    a = 0.3 * 2 * np.pi * np.cos(2 * np.pi * t[:, None] + rng.uniform(0, 6, eng.nv))
    q = np.array([eng.integrate(eng.neutral(), 0.01 * k * np.ones(eng.nv)) for k in range(n)])
    F = np.tile([20.0, 700.0, 5.0], (n, 1))
    w = Wrench(t, F, np.zeros((n, 3)), np.tile([0.2, 0.0, 0.1], (n, 1)), applied_to="hindfoot_r")
    zero = compute_lab_terms_3d(eng, t, q, v, a, [w], lab=LabUncertainty.zero())
    assert not np.any(zero.sigma_a) and not np.any(zero.sigma_v) and not np.any(zero.sigma_q)
    assert not np.any(zero.plate_covariances[0]) and not np.any(zero.segment_covariance)
    one = compute_lab_terms_3d(eng, t, q, v, a, [w], lab=LabUncertainty())
    two = compute_lab_terms_3d(eng, t, q, v, a, [w], lab=LabUncertainty(
        soft_tissue_sd_m=0.01, joint_centre_sd_m=0.02, mass_rel_sd=0.1, plate_gain_rel_sd=0.02, cop_sd_m=0.006))
    np.testing.assert_allclose(two.sigma_a, 2 * one.sigma_a, rtol=1e-12)       # linear in the σ
    np.testing.assert_allclose(two.segment_covariance, 4 * one.segment_covariance, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(two.plate_covariances[0], 4 * one.plate_covariances[0], rtol=1e-12)
    # the vertical force's gain term: σ_g F_y
    assert np.sqrt(one.plate_covariances[0][0, 1, 1]) == pytest.approx(0.01 * 700.0)
