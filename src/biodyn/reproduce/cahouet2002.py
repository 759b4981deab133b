"""Cahouët et al. (2002) re-run with known truth: rapid symmetric arm swings from upright stance.

``biodyn reproduce cahouet2002 --out DIR [--seeds 20]`` writes ``DIR/results.json``, ``DIR/report.html`` and
``DIR/fig2_accelerations.png``, ``DIR/fig3_ground_reactions.png``, ``DIR/fig4_joint_moments.png``.

The experiment (§2.3 of the paper, simulated):

- subject 1.82 m / 70 kg, four-segment model (feet; legs with locked knees; HAT without arms; both arms) from
  Winter/Dempster (:func:`biodyn.models.cahouet.build_cahouet_model`);
- true motion: from 0.5 s of quiet stance with the arms in front of the body (20° shoulder flexion), two rapid
  arm swings (shoulder 20° → 150° → 20° in 1 s each, profile ``sin⁴(π t / 1 s)``, smooth to the third
  derivative) with small postural adjustments at hip (+2.5°) and ankle (+1.2°) on the same profile, then 0.5 s
  of stance; angles, velocities and accelerations are analytic. (The feet are static by assumption; the
  centre of pressure of this fast swing leaves the foot, which a real subject would avoid — irrelevant to the
  numerical comparison, reported in ``results.json`` as ``truth_cop_range_m``);
- true ground reactions from the model (eqs. 1–2), exact;
- measurements at 100 Hz: four sagittal markers (ankle, hip, shoulder, wrist) with a uniform error of
  ±E_m/2, E_m = field of view / 2500 = 1 mm (2.5 m field of view; quantisation with random dither);
  plate with uniform errors of width E_fx = 1 N, E_fy = 3 N, E_Mz = 3 N·m;
- processing as the paper: zero-lag 4th-order Butterworth, net 6 Hz on marker coordinates and 9 Hz on the plate,
  angles from the filtered markers, centred differences (θ̇ over ±Δt, δ over ±2Δt), weights of eq. (8) with
  E_θ = 1° (the paper's value), E_fx, E_fy, E_Mz (primary); other weightings in :data:`WEIGHTINGS`.

With the arms hanging vertically (``shoulder_start_deg=0``) the f_y0 row of P is nearly singular (all
``sin α_k ≈ 0``) and the paper's weights, which treat the filtered angles as ±0.5° uncertain, turn plate noise
into shoulder accelerations: the optimal shoulder moment is then worse than PID's. The whole-chain weights
(``chain_*``) do not have this problem. ``results.json`` reports this case under ``sensitivity_arms_hanging``.

``--error-model lab`` adds the errors of a real lab (:class:`LabErrorModel`: body-segment parameters, joint-centre
offsets, soft-tissue artefact, plate gain, COP offset; each switchable, each with its reference) and writes the
sensitivity table (each source alone and all together, :func:`run_lab_sensitivity`) under ``lab`` in
``results.json``, beside the unchanged sensor-only results. Its optimal method weighs the rows with the lab's
standard uncertainties (``--uncertainty lab``, default there: the markers' resolution plus the correlated
soft-tissue, joint-centre, BSP and plate-calibration errors, :mod:`biodyn.estimation.lab_uncertainty`); the table
with the paper's sensor-only weights is kept beside (``--uncertainty sensor`` makes it the primary one).

Metrics are computed over the samples ``trim:-trim`` (edge effects of filters and one-sided differences
excluded; ``trim`` = 10 samples = 0.1 s of quiet stance each end).

References
----------
Cahouët, V., Martin, L., Amarantini, D. (2002). Static optimal estimation of joint accelerations for inverse
dynamics problem solution. J. Biomech. 35, 1507–1513. doi:10.1016/S0021-9290(02)00176-8
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from biodyn.dynamics.planar import (
    compute_inverse_dynamics_bottom_up,
    compute_inverse_dynamics_optimal,
    compute_inverse_dynamics_top_down,
)
from biodyn.errors import ConfigError
from biodyn.estimation.gum import compute_operator_matrix, standard_uncertainty_from_resolution
from biodyn.estimation.lab_uncertainty import UNCERTAINTY_MODELS, LabUncertainty, check_uncertainty
from biodyn.estimation.planar_optimal import (
    MeasurementChain,
    estimate_optimal_accelerations,
    propagate_acceleration_covariance,
)
from biodyn.metrics import compute_relative_rms_error, compute_rms_error
from biodyn.models.cahouet import build_cahouet_model
from biodyn.models.planar import (
    PlanarChainModel,
    compute_absolute_angles,
    compute_ground_reaction,
    compute_segment_kinematics,
)
from biodyn.progress import progress_counter
from biodyn.report.cahouet_figures import write_cahouet_report
from biodyn.results import write_json
from biodyn.signal import filter_butterworth

__all__ = [
    "SEED_FIGURES",
    "CahouetExperiment",
    "design_arm_swing",
    "compute_marker_positions",
    "compute_angles_from_markers",
    "compute_angle_jacobian",
    "simulate_measurements",
    "process_trial",
    "evaluate_trial",
    "compute_gum_monte_carlo",
    "run_experiment",
    "run",
    "LAB_SOURCES",
    "LabErrorModel",
    "draw_lab_errors",
    "apply_lab_errors",
    "run_lab_seeds",
    "run_lab_sensitivity",
    "compute_lab_gum_monte_carlo",
    "format_lab_sensitivity",
    "ERROR_MODELS",
    "run_lab_experiment",
]

JOINTS = ("ankle", "hip", "shoulder")
GRF = ("fx", "fy", "mz")

#: Figures reported by Cahouët, Martin & Amarantini (2002), J. Biomech. 35:1507–1513, §3 (Results) and §4.
SEED_FIGURES: dict[str, Any] = {
    "citation": "Cahouët V, Martin L, Amarantini D (2002) J Biomech 35:1507-1513, doi:10.1016/S0021-9290(02)00176-8, "
                "section 3 and 4",
    "acc_rel_rms_pct_diff_vs_opt": {"ankle": 12.2, "hip": 13.0, "shoulder": 6.2},
    "grf_rel_rms_pct": {"diff": {"fx": 38.8, "fy": 4.5, "mz": 9.2}, "optimal": {"fx": 1.5, "fy": 0.05, "mz": 0.1}},
    "grf_rel_rms_pct_diff_vs_opt": {"fx": 21.6, "fy": 4.7, "mz": 10.1},
    "moment_abs_rms_vs_optimal_Nm": {"pid": {"ankle": 34.0, "hip": 19.9, "shoulder": 12.9},
                                     "bottom_up": {"ankle": 0.04, "hip": 2.6, "shoulder": 14.0}},
    "bottom_up_residual_moment_max_Nm": 58.0,
}


@dataclass(frozen=True)
class CahouetExperiment:
    """Settings of the simulated experiment (defaults = the paper's set-up where it states one).

    Attributes
    ----------
    height_m, mass_kg : float
        Subject (1.82 m, 70 kg).
    fs_hz : float
        Δf_e (100 Hz, cameras and plate).
    field_of_view_m : float
        Camera field of view; marker resolution = field of view / 2500.
    e_force : tuple
        E_fx [N], E_fy [N], E_Mz [N·m] (1, 3, 3).
    e_theta_deg : float
        The paper's E_θ [°] (1°), used by the ``"paper_1deg"`` weighting. The default weighting derives E_θ per
        joint from the marker resolution instead (:func:`compute_angle_resolution`).
    cutoff_position_hz, cutoff_force_hz : float
        Net cut-offs (6, 9 Hz).
    shoulder_amplitude_deg, hip_amplitude_deg, ankle_amplitude_deg : float
        Peak excursions of the swings.
    swing_s, stance_s : float
        Duration of one up-down swing and of the quiet stance before and after.
    n_swings : int
    plate_to_ankle_m : float
        d_0.
    trim : int
        Samples excluded at each end from the metrics.
    n_monte_carlo : int
        Draws for the GUM check (≥ 500).
    """

    height_m: float = 1.82
    mass_kg: float = 70.0
    fs_hz: float = 100.0
    field_of_view_m: float = 2.5
    e_force: tuple = (1.0, 3.0, 3.0)
    e_theta_deg: float = 1.0
    cutoff_position_hz: float = 6.0
    cutoff_force_hz: float = 9.0
    shoulder_start_deg: float = 20.0
    shoulder_amplitude_deg: float = 130.0
    hip_amplitude_deg: float = 2.5
    ankle_amplitude_deg: float = 1.2
    swing_s: float = 1.0
    stance_s: float = 0.5
    n_swings: int = 2
    plate_to_ankle_m: float = 0.10
    trim: int = 10
    n_monte_carlo: int = 500

    @property
    def marker_resolution_m(self) -> float:
        """E_m = field of view / 2500 [m]."""
        return self.field_of_view_m / 2500.0


def _swing_profile(t, t0, T):
    """sin⁴(π(t - t0)/T) on [t0, t0 + T], 0 outside, with its first two time derivatives."""
    u = (t - t0) / T
    inside = (u >= 0) & (u <= 1)
    x = 2 * np.pi * u
    w = np.pi / T
    f = np.where(inside, 3 / 8 - np.cos(x) / 2 + np.cos(2 * x) / 8, 0.0)
    fd = np.where(inside, w * (np.sin(x) - np.sin(2 * x) / 2), 0.0)
    fdd = np.where(inside, w**2 * (2 * np.cos(x) - 2 * np.cos(2 * x)), 0.0)
    return f, fd, fdd


def design_arm_swing(cfg: CahouetExperiment, /):
    """True motion: time (N,), θ, θ̇, θ̈ (N, 3) [rad, rad/s, rad/s²], joints ankle, hip, shoulder.

    Initial posture: θ_1 = -1.5° (slight forward lean), θ_2 = +1.5°, θ_3 = 180° + ``shoulder_start_deg``
    (180° = arms hanging; x points forward, so flexion increases θ_3).
    """
    dur = 2 * cfg.stance_s + cfg.n_swings * cfg.swing_s
    t = np.arange(int(round(dur * cfg.fs_hz)) + 1) / cfg.fs_hz
    f = np.zeros_like(t)
    fd = np.zeros_like(t)
    fdd = np.zeros_like(t)
    for k in range(cfg.n_swings):
        a, b, c = _swing_profile(t, cfg.stance_s + k * cfg.swing_s, cfg.swing_s)
        f, fd, fdd = f + a, fd + b, fdd + c
    amp = np.deg2rad([cfg.ankle_amplitude_deg, cfg.hip_amplitude_deg, cfg.shoulder_amplitude_deg])
    q0 = np.deg2rad([-1.5, 1.5, 180.0 + cfg.shoulder_start_deg])
    return t, q0 + f[:, None] * amp, fd[:, None] * amp, fdd[:, None] * amp


def compute_marker_positions(model: PlanarChainModel, theta, /) -> np.ndarray:
    """Ankle, hip, shoulder and wrist markers in the plate frame [m], shape (N, 4, 2)."""
    z = np.zeros_like(theta)
    kin = compute_segment_kinematics(model, theta, z, z)
    return kin.joints + np.array([model.foot.ankle_x, model.foot.height])


def compute_angles_from_markers(markers, /) -> np.ndarray:
    """Relative angles θ (N, 3) [rad] of Fig. 1 from marker pairs (absolute angles unwrapped in time).

    Segment k points from marker k to marker k+1; ``α_k = atan2(-Δx, Δy)`` (the direction ``(-sin α, cos α)``).
    Angles are continuous in time; at the first sample each θ_j lies in [-π/2, 3π/2).
    """
    d = np.diff(np.asarray(markers, dtype=float), axis=1)        # (N, 3, 2)
    alpha = np.unwrap(np.arctan2(-d[..., 0], d[..., 1]), axis=0)
    theta = np.diff(alpha, axis=1, prepend=0.0)
    # branch: first sample in [-π/2, 3π/2) (a hanging or raised arm is near π, not -π), continuous in time
    first = np.mod(theta[0] + np.pi / 2, 2 * np.pi) - np.pi / 2
    return theta + (first - theta[0])


def compute_angle_jacobian(markers, /) -> np.ndarray:
    """∂θ(t)/∂(marker coordinates at t), shape (N, 3, 8), columns (x, y) of ankle, hip, shoulder, wrist.

    ``dα = (Δx dΔy - Δy dΔx) / |Δ|²`` for ``α = atan2(-Δx, Δy)``; θ = Dα with D the first-difference matrix.
    """
    d = np.diff(np.asarray(markers, dtype=float), axis=1)
    rho2 = (d**2).sum(-1)
    ja = np.zeros(d.shape[:1] + (3, 8))
    for k in range(3):
        gx, gy = -d[:, k, 1] / rho2[:, k], d[:, k, 0] / rho2[:, k]   # ∂α_k/∂Δx, ∂α_k/∂Δy
        ja[:, k, 2 * k + 2], ja[:, k, 2 * k + 3] = gx, gy               # distal marker
        ja[:, k, 2 * k], ja[:, k, 2 * k + 1] = -gx, -gy                 # proximal marker
    jt = ja.copy()
    jt[:, 1:] -= ja[:, :-1]
    return jt


def simulate_measurements(truth_markers, truth_plate, cfg: CahouetExperiment, rng, /):
    """Raw markers (N, 4, 2) [m] and plate (N, 3) with uniform errors of full width E (resolution)."""
    em = cfg.marker_resolution_m
    markers = truth_markers + rng.uniform(-em / 2, em / 2, truth_markers.shape)
    plate = truth_plate + rng.uniform(-0.5, 0.5, truth_plate.shape) * np.asarray(cfg.e_force)
    return markers, plate


#: Weighting variants: name -> (estimator weighting, W from the measurement chain?)
WEIGHTINGS = {"paper_1deg": ("diagonal", "paper"), "resolution_markers": ("diagonal", "markers"),
              "chain_diagonal": ("diagonal", "chain"), "chain_full": ("full", "chain")}


def compute_angle_resolution(markers, cfg: CahouetExperiment, /) -> np.ndarray:
    """Angular resolution E_θ per joint [rad] implied by the marker resolution E_m.

    The resolution is the full width of the interval the angle error can take when every marker coordinate is off
    by at most ±E_m/2: ``E_θj = E_m Σ_c |∂θ_j/∂m_c|`` (first order, averaged over the trial). Eq. (7) then gives
    Δθ = E_θ/(2√3), as the paper does with its E_θ. For 1 mm markers this is about 0.13°, 0.33°, 0.28° (ankle,
    hip, shoulder); the paper's 1° is its own estimate for the real set-up (skin artefacts, calibration), which a
    simulation with 1 mm marker errors does not have.
    """
    H = compute_angle_jacobian(markers)
    return cfg.marker_resolution_m * np.mean(np.abs(H).sum(-1), axis=0)


def build_measurement_chain(filtered_markers, cfg: CahouetExperiment, /) -> MeasurementChain:
    """Raw marker coordinates and plate samples → θ and φ_0, linearised (filters as matrices from impulses)."""
    N = filtered_markers.shape[0]
    F6, F9 = _filter_matrices(N, cfg)
    H = compute_angle_jacobian(filtered_markers)                         # (N, 3, 8)
    S = np.einsum("tjc,ts->tjsc", H, F6).reshape(N, 3, -1)             # ∂θ(t)/∂m(s, c)
    Sp = np.einsum("ts,kl->tksl", F9, np.eye(3)).reshape(N, 3, -1)      # ∂φ0(t)/∂y(s, l)
    var_m = np.full(S.shape[-1], float(standard_uncertainty_from_resolution(cfg.marker_resolution_m)) ** 2)
    var_p = np.tile(standard_uncertainty_from_resolution(np.asarray(cfg.e_force)) ** 2, N)
    return MeasurementChain(S, var_m, Sp, var_p)


_FILTER_CACHE: dict = {}


def _filter_matrices(N, cfg):
    key = (N, cfg.fs_hz, cfg.cutoff_position_hz, cfg.cutoff_force_hz)
    if key not in _FILTER_CACHE:
        _FILTER_CACHE.clear()
        _FILTER_CACHE[key] = tuple(
            compute_operator_matrix(lambda x, fc=fc: filter_butterworth(x, cutoff_hz=fc, fs_hz=cfg.fs_hz), N)
            for fc in (cfg.cutoff_position_hz, cfg.cutoff_force_hz))
    return _FILTER_CACHE[key]


def process_trial(model: PlanarChainModel, markers, plate, cfg: CahouetExperiment, /, *, weighting="paper_1deg",
                  rows=GRF, lab_weights: LabUncertainty | None = None):
    """The paper's processing: filters, angles, differences, optimal accelerations, three inverse dynamics.

    ``weighting`` is a key of :data:`WEIGHTINGS`: ``"resolution_markers"`` = eq. (6)–(8) as in the paper
    (independent θ samples and plate components, diagonal W) with E_θ per joint from the marker resolution
    (:func:`compute_angle_resolution`);
    ``"paper_1deg"`` = the same with the paper's E_θ = 1°; ``"chain_diagonal"`` = eq. (8) with Δs² propagated from
    the raw marker and plate errors through the filters and the angle computation (correlations kept in the
    propagation); ``"chain_full"`` = W = Σ_s⁻¹ from the same propagation. ``lab_weights`` (``--uncertainty lab``)
    adds the lab's correlated errors to the weights
    (:func:`~biodyn.estimation.planar_optimal.lab_row_covariance`); None = the sensors' only.

    Returns
    -------
    dict
        ``theta``, ``theta_dot``, ``acc_diff``, ``plate``, ``markers`` (filtered), ``estimate``
        (:class:`~biodyn.estimation.planar_optimal.OptimalAccelerationResult`), ``pid``, ``bottom_up``,
        ``optimal`` (:class:`~biodyn.dynamics.planar.PlanarInverseDynamicsResult`), ``bottom_up_optimal``
        (bottom-up with the optimal accelerations), ``grf_diff``, ``grf_opt`` (predicted φ_0, eq. 3).
    """
    fs = cfg.fs_hz
    mk = filter_butterworth(markers.reshape(markers.shape[0], -1), cutoff_hz=cfg.cutoff_position_hz, fs_hz=fs)
    mk = mk.reshape(markers.shape)
    pl = filter_butterworth(plate, cutoff_hz=cfg.cutoff_force_hz, fs_hz=fs)
    theta = compute_angles_from_markers(mk)
    w, source = WEIGHTINGS[weighting]
    chain = build_measurement_chain(mk, cfg) if source == "chain" else None
    e_theta = np.deg2rad(cfg.e_theta_deg) if source == "paper" else compute_angle_resolution(mk, cfg)
    est = estimate_optimal_accelerations(model, theta, {k: pl[:, i] for i, k in enumerate(GRF)}, fs_hz=fs,
                                         e_theta_rad=e_theta, e_force=cfg.e_force,
                                         rows=rows, weighting=w, chain=chain, lab=lab_weights)
    td, acc = est.theta_dot, est.theta_ddot_diff
    return {
        "theta": theta, "theta_dot": td, "acc_diff": acc, "plate": pl, "markers": mk, "estimate": est,
        "chain": chain,
        "pid": compute_inverse_dynamics_top_down(model, theta, td, acc),
        "bottom_up": compute_inverse_dynamics_bottom_up(model, theta, td, acc, pl),
        "optimal": compute_inverse_dynamics_optimal(model, theta, td, est),
        "bottom_up_optimal": compute_inverse_dynamics_bottom_up(model, theta, td, est.theta_ddot, pl),
        "grf_diff": compute_ground_reaction(model, theta, td, acc),
        "grf_opt": compute_ground_reaction(model, theta, td, est.theta_ddot),
    }


def evaluate_trial(proc, truth, cfg: CahouetExperiment, /) -> dict:
    """Metrics of one processed trial (see :func:`run` for the keys)."""
    sl = slice(cfg.trim, -cfg.trim)
    mom = {k: proc[k].joint_moment[sl] for k in ("pid", "bottom_up", "optimal")}
    acc_opt = proc["estimate"].theta_ddot[sl]

    def per(names, values):
        return {n: float(v) for n, v in zip(names, values)}
    return {
        "grf_rel_rms_pct": {
            "diff": per(GRF, compute_relative_rms_error(proc["grf_diff"][sl], proc["plate"][sl])),
            "optimal": per(GRF, compute_relative_rms_error(proc["grf_opt"][sl], proc["plate"][sl]))},
        "grf_rel_rms_pct_diff_vs_opt": per(GRF, compute_relative_rms_error(proc["grf_diff"][sl],
                                                                           proc["grf_opt"][sl])),
        "acc_rel_rms_pct_diff_vs_opt": per(JOINTS, compute_relative_rms_error(proc["acc_diff"][sl], acc_opt)),
        "acc_rms_vs_truth": {"diff": per(JOINTS, compute_rms_error(proc["acc_diff"][sl], truth["theta_ddot"][sl])),
                             "optimal": per(JOINTS, compute_rms_error(acc_opt, truth["theta_ddot"][sl]))},
        "moment_rms_vs_truth_Nm": {k: per(JOINTS, compute_rms_error(v, truth["moment"][sl]))
                                   for k, v in mom.items()},
        "moment_abs_rms_vs_optimal_Nm": {k: per(JOINTS, compute_rms_error(mom[k], mom["optimal"]))
                                         for k in ("pid", "bottom_up")},
        "top_residual_moment_rms_Nm": {
            "bottom_up": float(compute_rms_error(proc["bottom_up"].top_residual[sl, 2], 0 * mom["pid"][:, 0])),
            "optimal": float(compute_rms_error(proc["bottom_up_optimal"].top_residual[sl, 2],
                                               0 * mom["pid"][:, 0]))},
        "top_residual_moment_max_Nm": {
            "bottom_up": float(np.abs(proc["bottom_up"].top_residual[sl, 2]).max()),
            "optimal": float(np.abs(proc["bottom_up_optimal"].top_residual[sl, 2]).max())},
    }


def _truth(cfg):
    model, segments = build_cahouet_model(cfg.height_m, cfg.mass_kg, plate_to_ankle_m=cfg.plate_to_ankle_m)
    t, th, td, tdd = design_arm_swing(cfg)
    truth = {"time": t, "theta": th, "theta_dot": td, "theta_ddot": tdd,
             "plate": compute_ground_reaction(model, th, td, tdd),
             "markers": compute_marker_positions(model, th),
             "moment": compute_inverse_dynamics_top_down(model, th, td, tdd).joint_moment}
    return model, segments, truth


def compute_gum_monte_carlo(model, truth, cfg: CahouetExperiment, rng, /, *, weighting="paper_1deg") -> dict:
    """GUM σ of the optimal accelerations through the whole chain vs Monte-Carlo σ over ``n_monte_carlo`` draws.

    The GUM covariance is linearised at one noisy realisation: marker errors (σ = E_m/(2√3)) → 6 Hz filter
    (its matrix from unit impulses) → angle Jacobian → differences → estimator; plate errors → 9 Hz filter →
    estimator (:func:`~biodyn.estimation.planar_optimal.propagate_acceleration_covariance`).

    Returns
    -------
    dict
        ``ratio`` per joint (sqrt(mean σ_GUM²) / sqrt(mean σ_MC²) over the trimmed samples), ``sigma_gum``,
        ``sigma_mc`` (RMS over time) [rad/s²], ``n_draws``; ``_sigma_t`` arrays for the figures.
    """
    fs = cfg.fs_hz
    N = truth["time"].size
    sl = slice(cfg.trim, -cfg.trim)
    markers, plate = simulate_measurements(truth["markers"], truth["plate"], cfg, rng)
    proc = process_trial(model, markers, plate, cfg, weighting=weighting)
    chain = proc["chain"] if proc["chain"] is not None else build_measurement_chain(proc["markers"], cfg)
    cov = propagate_acceleration_covariance(model, proc["estimate"], chain, fs_hz=fs)
    sig_gum = np.sqrt(np.diagonal(cov, axis1=1, axis2=2))
    draws = np.empty((cfg.n_monte_carlo, N, 3))
    for k in range(cfg.n_monte_carlo):
        m_k, p_k = simulate_measurements(truth["markers"], truth["plate"], cfg, rng)
        draws[k] = process_trial(model, m_k, p_k, cfg, weighting=weighting)["estimate"].theta_ddot
    sig_mc = draws.std(axis=0, ddof=1)
    return dict(_gum_mc_ratios(sig_gum, sig_mc, sl), n_draws=cfg.n_monte_carlo,
                _sigma_t={"gum": sig_gum, "mc": sig_mc})


def _gum_mc_ratios(sig_gum, sig_mc, sl, /) -> dict:
    """RMS over the frames ``sl`` of the GUM and Monte-Carlo σ per joint, and their ratio."""
    g = np.sqrt(np.mean(sig_gum[sl] ** 2, axis=0))
    m = np.sqrt(np.mean(sig_mc[sl] ** 2, axis=0))
    return {"ratio": {j: float(a / b) for j, a, b in zip(JOINTS, g, m)},
            "sigma_gum_rms": {j: float(a) for j, a in zip(JOINTS, g)},
            "sigma_mc_rms": {j: float(b) for j, b in zip(JOINTS, m)}}


def _aggregate(per_seed):
    """Mean and std over seeds of nested dicts of floats."""
    first = per_seed[0]
    if isinstance(first, dict):
        return {k: _aggregate([p[k] for p in per_seed]) for k in first}
    v = np.array(per_seed, dtype=float)
    return {"mean": float(v.mean()), "std": float(v.std(ddof=1)) if v.size > 1 else 0.0}


def _pick(agg, stat):
    """The ``"mean"`` or ``"std"`` leaves of an aggregate, same nesting."""
    if "mean" in agg and not isinstance(agg["mean"], dict):
        return agg[stat]
    return {k: _pick(v, stat) for k, v in agg.items()}


def check_floors(means: dict, gum_ratio: dict) -> dict:
    """The acceptance floors of the reproduction (seed's optimal GRF figures; moments; GUM vs MC)."""
    grf_floor = SEED_FIGURES["grf_rel_rms_pct"]["optimal"]
    mom = means["moment_rms_vs_truth_Nm"]
    out = {f"grf_optimal_{k}_le_{grf_floor[k]}pct": means["grf_rel_rms_pct"]["optimal"][k] <= grf_floor[k]
           for k in GRF}
    for j in JOINTS:
        out[f"moment_optimal_{j}_le_1.05_min"] = mom["optimal"][j] <= 1.05 * min(mom["pid"][j], mom["bottom_up"][j])
        out[f"gum_mc_{j}_in_0.9_1.1"] = 0.9 <= gum_ratio[j] <= 1.1
    return out


def _run_seeds(model, truth, cfg, weighting, children, /):
    per_seed, first = [], None
    for k, ch in enumerate(children):
        markers, plate = simulate_measurements(truth["markers"], truth["plate"], cfg, np.random.default_rng(ch))
        proc = process_trial(model, markers, plate, cfg, weighting=weighting)
        per_seed.append(evaluate_trial(proc, truth, cfg))
        first = proc if k == 0 else first
    return _aggregate(per_seed), first


def run_experiment(cfg: CahouetExperiment = CahouetExperiment(), /, *, seeds: int = 20, master_seed: int = 2002,
                   weightings=tuple(WEIGHTINGS), monte_carlo: bool = True, sensitivity: bool = True,
                   progress=None):
    """Run the whole experiment.

    ``progress``: optional ``progress()`` called after each stage (one weighting over the seeds, the Monte-Carlo
    check, one weighting of the sensitivity run): ``len(weightings) * (1 + sensitivity) + monte_carlo`` calls.

    Returns
    -------
    results : dict
        See :func:`run`; the first weighting is the primary one (the headline keys and the floors).
    signals : dict
        ``truth``, ``examples`` (first seed's processed trial per weighting, ``sigma_t``), ``model``, ``segments``.
    """
    if int(seeds) < 1:
        raise ConfigError(f"seeds must be >= 1 (the number of noise draws to average), found {seeds!r}")
    model, segments, truth = _truth(cfg)
    children = np.random.SeedSequence(master_seed).spawn(seeds + 1)
    out: dict[str, Any] = {"config": asdict(cfg), "seeds": seeds, "model": {
        "lengths_m": model.lengths, "masses_kg": model.masses, "com_m": model.com_distances,
        "inertias_kgm2": model.inertias, "foot": asdict(model.foot)},
        "truth_cop_range_m": [float(v) for v in np.percentile(truth["plate"][:, 2] / truth["plate"][:, 1]
                                                             - cfg.plate_to_ankle_m, [0, 100])],
        "e_theta_from_markers_deg": dict(zip(JOINTS, np.rad2deg(
            compute_angle_resolution(truth["markers"], cfg)).tolist()))}
    examples = {}
    step = progress if progress is not None else (lambda: None)
    for w in weightings:
        out[w], examples[w] = _run_seeds(model, truth, cfg, w, children[:seeds])
        step()
    out["primary_weighting"] = weightings[0]
    means, stds = _pick(out[weightings[0]], "mean"), _pick(out[weightings[0]], "std")
    for key in ("grf_rel_rms_pct", "acc_rel_rms_pct_diff_vs_opt", "moment_rms_vs_truth_Nm",
                "moment_abs_rms_vs_optimal_Nm", "top_residual_moment_rms_Nm"):
        out[key] = means[key]
        out[key + "_std"] = stds[key]
    if monte_carlo:
        gm = compute_gum_monte_carlo(model, truth, cfg, np.random.default_rng(children[-1]), weighting=weightings[0])
        examples["sigma_t"] = gm.pop("_sigma_t")
        out["gum_vs_monte_carlo_sigma_ratio"] = gm["ratio"]
        out["gum_monte_carlo"] = gm
        out["floors"] = check_floors(means, gm["ratio"])
        step()
    if sensitivity:
        cfg0 = replace(cfg, shoulder_start_deg=0.0, shoulder_amplitude_deg=150.0)
        model0, _, truth0 = _truth(cfg0)
        out["sensitivity_arms_hanging"] = {}
        for w in weightings:
            out["sensitivity_arms_hanging"][w] = _run_seeds(model0, truth0, cfg0, w, children[:seeds])[0]
            step()
    out["seed_paper"] = SEED_FIGURES
    return out, {"truth": truth, "examples": examples, "model": model, "segments": segments}


# ---------------------------------------------------------------------------------------------------------------
# Error model of a real lab (issue 16, parts 1-2)
# ---------------------------------------------------------------------------------------------------------------

#: The lab error sources, in the order of their RNG streams (see :func:`draw_lab_errors`).
LAB_SOURCES = ("bsp", "joint_centres", "soft_tissue", "plate_gain", "cop")

#: Per source: number of standard-normal draws per seed (3 links × (mass, COM, inertia); 4 markers × (x, y) twice;
#: 3 plate channels; 1 COP offset).
_LAB_SIZES = {"bsp": 9, "joint_centres": 8, "soft_tissue": 8, "plate_gain": 3, "cop": 1}
_LAB_STREAM_OFFSET = 1000  # spawn-key suffix of the lab streams (the sensor stream is the seed's own sequence)
#: Segment carrying each marker (ankle malleolus and greater trochanter on the legs, acromion on the HAT, wrist on
#: the arms) and the joint whose angle drives its soft-tissue artefact.
_MARKER_SEGMENT = (0, 0, 1, 2)
_MARKER_STA_JOINT = (0, 1, 2, 2)


#: the default sizes of the lab's error sources (:class:`biodyn.estimation.lab_uncertainty.LabUncertainty`)
_LAB_DEFAULTS = LabUncertainty()


@dataclass(frozen=True)
class LabErrorModel:
    """Errors of a real gait lab added to the sensor-resolution errors (``--error-model lab``).

    Every random quantity is Gaussian, drawn once per seed (a systematic error of the trial), each source from its
    own RNG stream (:func:`draw_lab_errors`); the sensor-resolution errors of :func:`simulate_measurements` stay
    on top, drawn from the seed's own stream as in ``--error-model sensor``.

    Attributes
    ----------
    sources : tuple of str
        The sources switched on, a subset of :data:`LAB_SOURCES`:

        - ``"bsp"`` — body-segment parameters of the processing model (not of the truth): each link's mass
          ``m(1 + σ_m z)``, COM ``r + σ_r l z`` and inertia ``J(1 + σ_J z)``; σ_m = 5 %, σ_r = 3 % of the segment
          length, σ_J = 10 %, the order of the differences between regression/geometric BSP estimates reviewed by
          Pearsall & Reid (1994) and measured between BSP models by Rao et al. (2006). With ``bsp_keep_body_mass``
          (default) the link masses are then rescaled to the true total, as a lab weighs its subject and
          multiplies mass fractions by the body mass: the errors redistribute mass between segments. The feet
          (segment 0) and the segment lengths are kept.
        - ``"joint_centres"`` — each marker sits on its landmark, off the joint centre it stands for, by a constant
          vector in the frame of the segment carrying it (along, across the segment), σ = 1 cm per axis (offset
          magnitude: median 1.2 cm, 90 % below 2.1 cm); landmark misplacement of 1–2 cm as reviewed by Della Croce
          et al. (2005).
        - ``"soft_tissue"`` — marker k moves on the skin by ``c_k g_j(t)`` with ``c_k`` ~ N(0, σ²I₂) [m] in the
          lab plane, σ = 5 mm, and ``g_j = (θ_j(t) - θ_j(0)) / max|θ_j - θ_j(0)|`` the normalised excursion of the
          joint the marker straddles (ankle → ankle, trochanter → hip, acromion and wrist → shoulder): a displacement
          correlated with the joint angles, with the frequency content of the movement, a few mm to 1 cm at the
          peak (Leardini et al. 2005).
        - ``"plate_gain"`` — calibration gain of each channel f_x0, f_y0, M_z0: ``(1 + σ_g z)``, σ_g = 1 %
          (Collins et al. 2009).
        - ``"cop"`` — centre-of-pressure offset along x: ``M_z0 += Δx f_y0``, Δx ~ N(0, σ_cop²), σ_cop = 3 mm
          (COP errors of a few mm after calibration, Bobbert & Schamhardt 1990; Collins et al. 2009).
    mass_rel_sd, com_len_sd, inertia_rel_sd : float
        σ_m, σ_r (fraction of segment length), σ_J.
    joint_centre_sd_m, soft_tissue_sd_m, cop_sd_m : float
        [m].
    plate_gain_rel_sd : float
    bsp_keep_body_mass : bool
        Rescale the erroneous link masses to the true total (the body mass is weighed).

    References
    ----------
    Pearsall, D.J., Reid, J.G. (1994). The study of human body segment parameters in biomechanics. An historical
    review and current status report. Sports Med. 18, 126–140. doi:10.2165/00007256-199418020-00006
    Rao, G., Amarantini, D., Berton, E., Favier, D. (2006). Influence of body segments' parameters estimation models
    on inverse dynamics solutions during gait. J. Biomech. 39, 1531–1536. doi:10.1016/j.jbiomech.2005.04.014
    Della Croce, U., Leardini, A., Chiari, L., Cappozzo, A. (2005). Human movement analysis using
    stereophotogrammetry. Part 4: assessment of anatomical landmark misplacement and its effects on joint
    kinematics. Gait Posture 21, 226–237. doi:10.1016/j.gaitpost.2004.05.003
    Leardini, A., Chiari, L., Della Croce, U., Cappozzo, A. (2005). Human movement analysis using
    stereophotogrammetry. Part 3: soft tissue artifact assessment and compensation. Gait Posture 21, 212–225.
    doi:10.1016/j.gaitpost.2004.05.002
    Collins, S.H., Adamczyk, P.G., Ferris, D.P., Kuo, A.D. (2009). A simple method for calibrating force plates and
    force treadmills using an instrumented pole. Gait Posture 29, 59–64. doi:10.1016/j.gaitpost.2008.06.010
    Bobbert, M.F., Schamhardt, H.C. (1990). Accuracy of determining the point of force application with
    piezoelectric force plates. J. Biomech. 23, 705–710. doi:10.1016/0021-9290(90)90169-9
    """

    # the sizes are the lab uncertainty model's (one set of numbers: the weights and the simulated errors agree)
    sources: tuple = LAB_SOURCES
    mass_rel_sd: float = _LAB_DEFAULTS.mass_rel_sd
    com_len_sd: float = _LAB_DEFAULTS.com_len_sd
    inertia_rel_sd: float = _LAB_DEFAULTS.inertia_rel_sd
    joint_centre_sd_m: float = _LAB_DEFAULTS.joint_centre_sd_m
    soft_tissue_sd_m: float = _LAB_DEFAULTS.soft_tissue_sd_m
    plate_gain_rel_sd: float = _LAB_DEFAULTS.plate_gain_rel_sd
    cop_sd_m: float = _LAB_DEFAULTS.cop_sd_m
    bsp_keep_body_mass: bool = _LAB_DEFAULTS.keep_body_mass

    def __post_init__(self):
        unknown = [s for s in self.sources if s not in LAB_SOURCES]
        if unknown:
            raise ConfigError(f"LabErrorModel.sources: unknown source(s) {unknown}; known: {', '.join(LAB_SOURCES)}")
        object.__setattr__(self, "sources", tuple(s for s in LAB_SOURCES if s in self.sources))
        for k in ("mass_rel_sd", "com_len_sd", "inertia_rel_sd", "joint_centre_sd_m", "soft_tissue_sd_m",
                  "plate_gain_rel_sd", "cop_sd_m"):
            v = getattr(self, k)
            if not (np.isfinite(v) and v >= 0):
                raise ConfigError(f"LabErrorModel.{k} must be a finite standard deviation >= 0, found {v!r}")


def lab_uncertainty_of(lab: LabErrorModel, /) -> LabUncertainty:
    """The standard uncertainties of ``lab`` as weights (``--uncertainty lab``): every source's σ, whichever are on.

    The lab sets its weights from its error budget before it knows which errors a trial has, so switching a
    source off in the simulation does not change the weights.
    """
    return LabUncertainty(soft_tissue_sd_m=lab.soft_tissue_sd_m, joint_centre_sd_m=lab.joint_centre_sd_m,
                          mass_rel_sd=lab.mass_rel_sd, com_len_sd=lab.com_len_sd, inertia_rel_sd=lab.inertia_rel_sd,
                          keep_body_mass=lab.bsp_keep_body_mass, plate_gain_rel_sd=lab.plate_gain_rel_sd,
                          cop_sd_m=lab.cop_sd_m)


def draw_lab_errors(lab: LabErrorModel, seed_sequence, /) -> dict:
    """Standard-normal draws z of each switched-on source for one seed: ``{source: (size,) ndarray}``.

    Source k of :data:`LAB_SOURCES` is drawn from ``SeedSequence(entropy, spawn_key=seed's key + (1000 + k,))``,
    whatever the other sources: switching a source on or off does not change the draws of the others (nor the
    sensor noise, drawn from ``seed_sequence`` itself). Sources switched off get zeros.
    """
    ss = seed_sequence
    out = {}
    for k, name in enumerate(LAB_SOURCES):
        if name in lab.sources:
            child = np.random.SeedSequence(ss.entropy, spawn_key=tuple(ss.spawn_key) + (_LAB_STREAM_OFFSET + k,))
            out[name] = np.random.default_rng(child).standard_normal(_LAB_SIZES[name])
        else:
            out[name] = np.zeros(_LAB_SIZES[name])
    return out


def apply_lab_errors(model: PlanarChainModel, truth: dict, lab: LabErrorModel, z: dict, /):
    """The lab's view of the trial for draws ``z`` (:func:`draw_lab_errors`).

    Returns
    -------
    model_lab : PlanarChainModel
        The processing model (BSP errors; the truth keeps ``model``).
    markers : (N, 4, 2) ndarray
        Error-free marker trajectories of the lab [m]: joint centres + landmark offsets + soft-tissue artefact
        (the sensor resolution is added by :func:`simulate_measurements`).
    plate : (N, 3) ndarray
        The plate as calibrated: gains on f_x0, f_y0, M_z0, then ``M_z0 += Δx_cop f_y0``.
    """
    zb = z["bsp"].reshape(3, 3)
    L = model.array("lengths")
    m_true = model.array("masses")
    masses = m_true * (1 + lab.mass_rel_sd * zb[:, 0])
    if lab.bsp_keep_body_mass:
        masses = masses * (m_true.sum() / masses.sum())
    model_lab = replace(model, masses=masses,
                        com_distances=model.array("com_distances") + lab.com_len_sd * L * zb[:, 1],
                        inertias=model.array("inertias") * (1 + lab.inertia_rel_sd * zb[:, 2]))
    theta = truth["theta"]
    alpha = compute_absolute_angles(theta)                                   # (N, 3)
    markers = np.array(truth["markers"], dtype=float, copy=True)
    off = lab.joint_centre_sd_m * z["joint_centres"].reshape(4, 2)            # (along, across) the segment
    sta = lab.soft_tissue_sd_m * z["soft_tissue"].reshape(4, 2)               # lab x, y at peak excursion
    exc = theta - theta[:1]
    g = exc / np.maximum(np.abs(exc).max(axis=0), 1e-12)
    for k in range(4):
        a = alpha[:, _MARKER_SEGMENT[k]]
        along = np.stack([-np.sin(a), np.cos(a)], axis=-1)
        across = np.stack([np.cos(a), np.sin(a)], axis=-1)
        markers[:, k] += off[k, 0] * along + off[k, 1] * across
        markers[:, k] += g[:, _MARKER_STA_JOINT[k], None] * sta[k]
    plate = truth["plate"] * (1 + lab.plate_gain_rel_sd * z["plate_gain"])
    plate[:, 2] += lab.cop_sd_m * z["cop"][0] * plate[:, 1]
    return model_lab, markers, plate


def _lab_trial(model, truth, cfg, lab, z, sensor_rng, weighting, lab_weights=None):
    model_lab, markers_lab, plate_lab = apply_lab_errors(model, truth, lab, z)
    markers, plate = simulate_measurements(markers_lab, plate_lab, cfg, sensor_rng)
    return model_lab, process_trial(model_lab, markers, plate, cfg, weighting=weighting, lab_weights=lab_weights)


def run_lab_seeds(model, truth, cfg: CahouetExperiment, lab: LabErrorModel, children, /, *,
                  weighting="paper_1deg", lab_weights: LabUncertainty | None = None) -> dict:
    """Aggregate (mean, std over seeds) of :func:`evaluate_trial` with the lab errors ``lab`` and sensor noise.

    Seed k uses ``children[k]``: sensor noise from its own stream (identical to ``--error-model sensor``), each lab
    source from its stream (:func:`draw_lab_errors`). Errors are against the truth of ``model``.
    """
    per_seed = []
    for ch in children:
        _, proc = _lab_trial(model, truth, cfg, lab, draw_lab_errors(lab, ch), np.random.default_rng(ch), weighting,
                             lab_weights)
        per_seed.append(evaluate_trial(proc, truth, cfg))
    return _aggregate(per_seed)


#: "Order of magnitude" of the paper's differentiated GRF errors: within a factor √10 of them.
ORDER_OF_MAGNITUDE_FACTOR = float(np.sqrt(10.0))


def run_lab_sensitivity(model, truth, cfg: CahouetExperiment, children, /, *, lab: LabErrorModel = LabErrorModel(),
                        weighting="paper_1deg", progress=None, uncertainty: str = "sensor") -> dict:
    """The sensitivity table: sensor only, each source alone (with sensor noise), all sources.

    Returns
    -------
    dict
        ``rows``: ``{case: {"grf_rel_rms_pct": {diff, optimal} × (fx, fy, mz), "moment_rms_vs_truth_Nm":
        {pid, bottom_up, optimal} × joints, "top_residual_moment_rms_Nm", "seeds"}}`` (means; ``*_std`` beside);
        ``paper_order_of_magnitude``: per case and component, whether the differentiated GRF error lies within a
        factor :data:`ORDER_OF_MAGNITUDE_FACTOR` of the paper's 38.8 / 4.5 / 9.2 %, the ratio ours / paper, and
        ``sources_reaching_paper_order`` per component (the single sources that do); ``floors_all_sources``.
    """
    lab_weights = lab_uncertainty_of(lab) if check_uncertainty(uncertainty) == "lab" else None
    cases = {"sensor_only": ()} | {s: (s,) for s in lab.sources} | {"all": lab.sources}
    paper = SEED_FIGURES["grf_rel_rms_pct"]["diff"]
    rows: dict[str, dict[str, Any]] = {}
    order: dict[str, dict[str, Any]] = {}
    step = progress if progress is not None else (lambda: None)
    for name, srcs in cases.items():
        agg = run_lab_seeds(model, truth, cfg, replace(lab, sources=srcs), children, weighting=weighting,
                            lab_weights=lab_weights)
        means, stds = _pick(agg, "mean"), _pick(agg, "std")
        rows[name] = {"sources": list(srcs), "seeds": len(children)}
        for key in ("grf_rel_rms_pct", "moment_rms_vs_truth_Nm", "top_residual_moment_rms_Nm"):
            rows[name][key] = means[key]
            rows[name][key + "_std"] = stds[key]
        ratio = {k: means["grf_rel_rms_pct"]["diff"][k] / paper[k] for k in GRF}
        order[name] = {k: {"ratio_to_paper": ratio[k],
                           "within": bool(1 / ORDER_OF_MAGNITUDE_FACTOR <= ratio[k] <= ORDER_OF_MAGNITUDE_FACTOR)}
                       for k in GRF}
        step()
    reaching = {k: [s for s in lab.sources if order[s][k]["within"]] for k in GRF}
    mom = rows["all"]["moment_rms_vs_truth_Nm"]
    floors = {f"moment_optimal_{j}_le_1.05_min": bool(mom["optimal"][j] <= 1.05 * min(mom["pid"][j],
                                                                                        mom["bottom_up"][j]))
              for j in JOINTS}
    ratio_best = {j: mom["optimal"][j] / min(mom["pid"][j], mom["bottom_up"][j]) for j in JOINTS}
    return {"weighting": weighting, "uncertainty": uncertainty, "lab_error_model": asdict(lab), "rows": rows,
            "paper_diff_grf_rel_rms_pct": paper, "order_of_magnitude_factor": ORDER_OF_MAGNITUDE_FACTOR,
            "paper_order_of_magnitude": order, "sources_reaching_paper_order": reaching,
            "all_sources_reach_paper_order": {k: order["all"][k]["within"] for k in GRF},
            "moment_optimal_over_best_classical_all_sources": ratio_best, "floors_all_sources": floors}


def compute_lab_gum_monte_carlo(model, truth, cfg: CahouetExperiment, seed_sequence, /, *,
                                lab: LabErrorModel = LabErrorModel(), weighting="paper_1deg",
                                step_sd: float = 1e-3, uncertainty: str = "sensor") -> dict:
    """GUM σ of the optimal accelerations under the lab errors plus sensor noise vs Monte Carlo.

    GUM (first order, JCGM 100 §5.1): linearised about the error-free lab draws (z = 0) and one sensor-noise
    realisation: ``Σ = J Jᵀ + Σ_sensor`` with ``J = ∂θ̂̈/∂z`` by central differences of the whole processing
    (step ``step_sd`` standard deviations; the z are independent standard normals, so their covariance is I) and
    ``Σ_sensor`` the whole-chain propagation of the marker and plate resolution
    (:func:`~biodyn.estimation.planar_optimal.propagate_acceleration_covariance`). Monte Carlo: ``n_monte_carlo``
    trials, each with fresh lab draws and sensor noise. The lab sources are Gaussian; the sensor errors are
    uniform (their variance propagates the same way to first order).

    Returns
    -------
    dict
        ``ratio`` per joint (sqrt(mean σ_GUM²) / sqrt(mean σ_MC²) over the trimmed samples), ``sigma_gum_rms``,
        ``sigma_mc_rms`` [rad/s²], ``n_draws``, ``n_parameters``, ``sources``.
    """
    fs = cfg.fs_hz
    sl = slice(cfg.trim, -cfg.trim)
    lab_weights = lab_uncertainty_of(lab) if check_uncertainty(uncertainty) == "lab" else None
    streams = seed_sequence.spawn(2)
    noise_state = np.random.default_rng(streams[0]).bit_generator.state
    z0 = {s: np.zeros(n) for s, n in _LAB_SIZES.items()}

    def solve(z):
        rng = np.random.default_rng(0)
        rng.bit_generator.state = noise_state          # the same sensor noise for every linearisation run
        return _lab_trial(model, truth, cfg, lab, z, rng, weighting, lab_weights)

    model0, proc0 = solve(z0)
    cols = []
    for s in lab.sources:
        for i in range(_LAB_SIZES[s]):
            zp = {k: v.copy() for k, v in z0.items()}
            zm = {k: v.copy() for k, v in z0.items()}
            zp[s][i], zm[s][i] = step_sd, -step_sd
            cols.append((solve(zp)[1]["estimate"].theta_ddot - solve(zm)[1]["estimate"].theta_ddot) / (2 * step_sd))
    J = np.stack(cols, axis=-1) if cols else np.zeros(proc0["estimate"].theta_ddot.shape + (0,))
    var_lab = (J**2).sum(-1)
    chain = proc0["chain"] if proc0["chain"] is not None else build_measurement_chain(proc0["markers"], cfg)
    cov_s = propagate_acceleration_covariance(model0, proc0["estimate"], chain, fs_hz=fs)
    sig_gum = np.sqrt(var_lab + np.diagonal(cov_s, axis1=1, axis2=2))
    draws = np.empty((cfg.n_monte_carlo,) + sig_gum.shape)
    for k, ch in enumerate(streams[1].spawn(cfg.n_monte_carlo)):
        draws[k] = _lab_trial(model, truth, cfg, lab, draw_lab_errors(lab, ch), np.random.default_rng(ch),
                              weighting, lab_weights)[1]["estimate"].theta_ddot
    sig_mc = draws.std(axis=0, ddof=1)
    out = _gum_mc_ratios(sig_gum, sig_mc, sl)
    return dict(out, n_draws=cfg.n_monte_carlo, n_parameters=int(J.shape[-1]), sources=list(lab.sources),
                floors={f"gum_mc_{j}_in_0.9_1.1": bool(0.9 <= r <= 1.1) for j, r in out["ratio"].items()})


def format_lab_sensitivity(sens: dict, /) -> str:
    """Plain-text sensitivity table (means over seeds)."""
    paper = sens["paper_diff_grf_rel_rms_pct"]
    lines = [f"Lab error model: GRF rel RMS vs plate [%] and joint-moment RMS vs truth [N·m] "
             f"({next(iter(sens['rows'].values()))['seeds']} seeds, weighting {sens['weighting']}, "
             f"--uncertainty {sens.get('uncertainty', 'sensor')})",
             f"  {'case':<14s} {'diff fx/fy/mz':>21s} {'opt fx/fy/mz':>21s}   "
             + "  ".join(f"{j} pid/bu/opt".rjust(22) for j in JOINTS),
             f"  {'paper':<14s} {paper['fx']:6.2f} {paper['fy']:6.2f} {paper['mz']:6.2f}"]
    for name, r in sens["rows"].items():
        g, mo = r["grf_rel_rms_pct"], r["moment_rms_vs_truth_Nm"]
        lines.append(f"  {name:<14s} " + " ".join(f"{g['diff'][k]:6.2f}" for k in GRF) + "  "
                     + " ".join(f"{g['optimal'][k]:6.2f}" for k in GRF) + "   "
                     + "  ".join(" ".join(f"{mo[m][j]:6.2f}" for m in ("pid", "bottom_up", "optimal")).rjust(22)
                                 for j in JOINTS))
    lines.append("  sources bringing the differentiated GRF error within a factor √10 of the paper's: "
                 + "; ".join(f"{k}: {', '.join(v) or 'none alone'}" for k, v in sens["sources_reaching_paper_order"]
                             .items())
                 + " | all sources: " + ", ".join(f"{k} {'yes' if v else 'no'}" for k, v in
                                                   sens["all_sources_reach_paper_order"].items()))
    return "\n".join(lines)


#: ``--error-model`` choices: the sensors' resolution only (default), or with the lab's errors (:class:`LabErrorModel`).
ERROR_MODELS = ("sensor", "lab")


def run_lab_experiment(cfg: CahouetExperiment = CahouetExperiment(), /, *, seeds: int = 20, master_seed: int = 2002,
                       lab: LabErrorModel = LabErrorModel(), weighting: str | None = None, monte_carlo: bool = True,
                       progress=None, uncertainty: str = "lab") -> dict:
    """The lab-error part of ``--error-model lab``: sensitivity table over ``seeds`` seeds and the GUM check.

    ``uncertainty`` chooses the optimal method's weights of the table, the floors and the GUM check: ``"lab"``
    (default: the lab's standard uncertainties added to the sensor ones, :func:`lab_uncertainty_of`) or
    ``"sensor"`` (the paper's). ``weighting`` (a key of :data:`WEIGHTINGS`) defaults to ``"resolution_markers"``
    with the lab uncertainty and ``"paper_1deg"`` with the sensor one: the paper's E_θ = 1° is its own allowance
    for the real set-up's errors (skin, calibration) as white noise, which the lab model replaces by the
    correlated errors it describes; counting both would weigh the lab's errors twice. The sensor part of the lab
    weights is then the markers' resolution (:func:`compute_angle_resolution`). ``moment_ratio_by_uncertainty``
    gives the all-sources ratio optimal / best classical per joint for both uncertainties (each with its default
    weighting), ``sensitivity_other_uncertainty`` the other table.

    Uses the seeds of :func:`run_experiment` (same ``master_seed``): the ``sensor_only`` row has the very draws of
    the sensor run. Returns :func:`run_lab_sensitivity`'s dict plus ``gum_monte_carlo`` (all sources,
    :func:`compute_lab_gum_monte_carlo`), ``floors`` (the moment floors and the GUM floors, all sources on),
    ``floors_not_met`` and ``variant_body_mass_not_weighed`` (means of the ``bsp`` and ``all`` cases with
    ``bsp_keep_body_mass=False``: the link masses keep their errors, so the total weight is off too).
    """
    if int(seeds) < 1:
        raise ConfigError(f"seeds must be >= 1 (the number of noise draws to average), found {seeds!r}")
    model, _, truth = _truth(cfg)
    children = np.random.SeedSequence(master_seed).spawn(seeds + 1)
    check_uncertainty(uncertainty)
    other = next(u for u in UNCERTAINTY_MODELS if u != uncertainty)
    default_weighting = {"lab": "resolution_markers", "sensor": "paper_1deg"}
    if weighting is not None and weighting not in WEIGHTINGS:
        raise ConfigError(f"weighting must be one of {', '.join(WEIGHTINGS)}, found {weighting!r}")
    weighting = default_weighting[uncertainty] if weighting is None else weighting
    out = run_lab_sensitivity(model, truth, cfg, children[:seeds], lab=lab, weighting=weighting, progress=progress,
                              uncertainty=uncertainty)
    alt = run_lab_sensitivity(model, truth, cfg, children[:seeds], lab=lab, weighting=default_weighting[other],
                              uncertainty=other)
    out["sensitivity_other_uncertainty"] = alt
    out["moment_ratio_by_uncertainty"] = {uncertainty: out["moment_optimal_over_best_classical_all_sources"],
                                          other: alt["moment_optimal_over_best_classical_all_sources"]}
    out["floors"] = dict(out["floors_all_sources"])
    # variant: the body mass not weighed (BSP mass errors not rescaled to the true total)
    var = {}
    for name, srcs in (("bsp", ("bsp",)), ("all", lab.sources)):
        m = _pick(run_lab_seeds(model, truth, cfg, replace(lab, sources=srcs, bsp_keep_body_mass=False),
                                children[:seeds], weighting=weighting,
                                lab_weights=lab_uncertainty_of(lab) if uncertainty == "lab" else None), "mean")
        var[name] = {"sources": list(srcs), "grf_rel_rms_pct": m["grf_rel_rms_pct"],
                     "moment_rms_vs_truth_Nm": m["moment_rms_vs_truth_Nm"]}
    out["variant_body_mass_not_weighed"] = var
    if monte_carlo:
        gm = compute_lab_gum_monte_carlo(model, truth, cfg, children[-1], lab=lab, weighting=weighting,
                                         uncertainty=uncertainty)
        out["gum_monte_carlo"] = gm
        out["floors"].update(gm["floors"])
        if progress is not None:
            progress()
    out["floors_not_met"] = [k for k, v in out["floors"].items() if not v]
    return out


def run(*, out, data=None, seeds: int = 20, quiet: bool = False, error_model: str = "sensor",
        uncertainty: str | None = None) -> dict:
    """CLI entry: ``biodyn reproduce cahouet2002 --out DIR [--seeds N] [--error-model {sensor,lab}] [--uncertainty]``.

    ``uncertainty`` (``--uncertainty {sensor,lab}``): the optimal method's weights of the lab part; default
    ``sensor`` with ``--error-model sensor`` (only the sensors are simulated; the sensor results never use lab
    weights) and ``lab`` with ``--error-model lab``.

    ``data`` is not used. ``error_model="sensor"`` (default) writes the results described below;
    ``"lab"`` writes the same plus ``error_model`` and ``lab`` (:func:`run_lab_experiment`: the sensitivity table
    of the lab error sources, each alone and all together, which sources bring the differentiated GRF errors to
    the paper's order of magnitude, and the floors with every source on) and a section in the report.

    Writes ``results.json`` with (means over the noise seeds; ``*_std`` = their standard deviation):
    ``grf_rel_rms_pct`` {diff, optimal} × {fx, fy, mz} (predicted vs filtered plate, eq. 10′),
    ``acc_rel_rms_pct_diff_vs_opt`` per joint, ``moment_rms_vs_truth_Nm`` {pid, bottom_up, optimal} × joints,
    ``moment_abs_rms_vs_optimal_Nm`` {pid, bottom_up} × joints, ``top_residual_moment_rms_Nm``
    {bottom_up, optimal (= bottom-up run with the optimal accelerations)}, ``gum_vs_monte_carlo_sigma_ratio`` per
    joint, ``floors`` (pass/fail), the full per-weighting aggregates (mean, std) under each key of
    :data:`WEIGHTINGS`, ``sensitivity_arms_hanging`` (the same with the arms starting vertical), and the paper's
    figures under ``seed_paper``.
    """
    if error_model not in ERROR_MODELS:
        raise ConfigError(f"--error-model must be one of {', '.join(ERROR_MODELS)}, found {error_model!r}")
    lab = error_model == "lab"
    uncertainty = ("lab" if lab else "sensor") if uncertainty is None else check_uncertainty(uncertainty)
    if uncertainty == "lab" and not lab:
        raise ConfigError("--uncertainty lab needs --error-model lab: the sensor-only reproduction simulates no lab "
                          "error for the lab weights to account for; add --error-model lab")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    n_lab = len(LAB_SOURCES) + 3 if lab else 0  # the progress steps of the primary table, the GUM check and the rest
    with progress_counter(description=f"cahouet2002: weightings × {seeds} seeds, Monte Carlo, report (stages)",
                          total=2 * len(WEIGHTINGS) + 2 + n_lab, quiet=quiet) as stage:
        res, signals = run_experiment(CahouetExperiment(), seeds=seeds, progress=stage)
        if lab:
            res["error_model"] = "lab"
            res["lab"] = run_lab_experiment(CahouetExperiment(), seeds=seeds, progress=stage, uncertainty=uncertainty)
        write_json(out / "results.json", res)
        write_cahouet_report(out, res, signals)
        stage()
    if not quiet:
        print(format_comparison(res))
        if lab:
            print(format_lab_sensitivity(res["lab"]))
            print("  lab floors (all sources): " + ", ".join(f"{k}={'PASS' if v else 'FAIL'}"
                                                          for k, v in res["lab"]["floors"].items()))
    return res


def format_comparison(res: dict, /) -> str:
    """Plain-text table: the paper's figures beside ours."""
    seed = SEED_FIGURES
    lines = [f"Cahouet et al. 2002 re-run ({res['seeds']} noise seeds; ours = mean ± std)", ""]

    def row(label, paper, key_path):
        node = res[res["primary_weighting"]]
        for k in key_path:
            node = node[k]
        p = "" if paper is None else f"{paper:g}"
        lines.append(f"  {label:<46s} paper {p:>7s}   ours {node['mean']:9.3f} ± {node['std']:.3f}")
    for j in JOINTS:
        row(f"acc rel RMS diff vs opt [%] {j}", seed["acc_rel_rms_pct_diff_vs_opt"][j],
            ("acc_rel_rms_pct_diff_vs_opt", j))
    for m in ("diff", "optimal"):
        for k in GRF:
            row(f"GRF rel RMS {m} vs plate [%] {k}", seed["grf_rel_rms_pct"][m][k], ("grf_rel_rms_pct", m, k))
    for m in ("pid", "bottom_up"):
        for j in JOINTS:
            row(f"moment abs RMS {m} vs optimal [N·m] {j}", seed["moment_abs_rms_vs_optimal_Nm"][m][j],
                ("moment_abs_rms_vs_optimal_Nm", m, j))
    row("bottom-up top residual max [N·m]", seed["bottom_up_residual_moment_max_Nm"],
        ("top_residual_moment_max_Nm", "bottom_up"))
    row("top residual RMS bottom-up [N·m]", None, ("top_residual_moment_rms_Nm", "bottom_up"))
    row("top residual RMS optimal [N·m]", None, ("top_residual_moment_rms_Nm", "optimal"))
    for m in ("pid", "bottom_up", "optimal"):
        for j in JOINTS:
            row(f"moment RMS vs truth {m} [N·m] {j}", None, ("moment_rms_vs_truth_Nm", m, j))
    if "gum_vs_monte_carlo_sigma_ratio" in res:
        lines.append("  GUM/MC sigma ratio: " + ", ".join(f"{j} {v:.3f}" for j, v in
                                                          res["gum_vs_monte_carlo_sigma_ratio"].items()))
        lines.append("  floors: " + ", ".join(f"{k}={'PASS' if v else 'FAIL'}" for k, v in res["floors"].items()))
    return "\n".join(lines)
