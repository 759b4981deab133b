"""A synthetic trial made by biodyn itself: arm swings on the planar model, with markers and plate data.

What ``biodyn demo`` and the batch benchmark analyse — no external data. The true motion is prescribed
analytically on the four-segment model of Cahouët et al. (2002) (feet static on one plate; legs, head-arms-trunk
and arms; joints ankle, hip, shoulder): rapid symmetric arm swings with small postural adjustments at hip and
ankle. Everything else follows from the model:

* joint-centre markers by forward kinematics (plus a fixed toe marker), written to a ``.trc`` in millimetres;
* the exact ground reaction φ0 from the model's inverse dynamics (eq. 2 and eq. 1 of the paper), written to an
  OpenSim GRF ``.mot`` (force, centre of pressure, free moment);
* the true joint angles and joint moments (top-down inverse dynamics of the exact motion) to a truth ``.mot``.

Measurement errors are added as the paper models them: each marker coordinate and each plate sample is off
by an independent error uniform on ``[-E/2, E/2]`` (resolution E; standard uncertainty E/(2√3), ISO GUM).

References
----------
Cahouët, V., Martin, L., Amarantini, D. (2002). J. Biomech. 35, 1507–1513. doi:10.1016/S0021-9290(02)00176-8
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from biodyn.dynamics.planar import compute_inverse_dynamics_top_down
from biodyn.errors import ConfigError
from biodyn.io.opensim_files import write_mot, write_trc
from biodyn.models.cahouet import build_cahouet_model
from biodyn.models.planar import compute_plate_from_ankle_wrench, compute_segment_kinematics
from biodyn.timeseries import TimeSeries

__all__ = ["SyntheticTrial", "simulate_arm_swing_trial", "write_synthetic_trial", "GRF_LABELS"]

#: Columns of the GRF file (OpenSim ExternalLoads naming).
GRF_LABELS = ("ground_force_vx", "ground_force_vy", "ground_force_vz", "ground_force_px", "ground_force_py",
              "ground_force_pz", "ground_torque_x", "ground_torque_y", "ground_torque_z")
MARKER_NAMES = ("toe", "ankle", "hip", "shoulder", "wrist")


@dataclass(frozen=True)
class SyntheticTrial:
    """Measured-like signals and the truth they came from.

    Attributes
    ----------
    markers : TimeSeries
        ``(N, 5, 3)`` [m], lab frame (x forward, y up, z = x × y), with measurement errors.
    grf : TimeSeries
        ``(N_p, 9)`` OpenSim GRF columns :data:`GRF_LABELS` at the plate rate, with measurement errors.
    truth : TimeSeries
        ``(N, 6)`` ``q_<joint>`` [rad] and ``<joint>_moment`` [N·m] at the marker instants.
    """

    markers: TimeSeries
    grf: TimeSeries
    truth: TimeSeries


def _motion(t, f_hz):
    """True joint angles, velocities and accelerations (N, 3): c + a (1 - cos 2πft)/2 + b sin(4πft)/2."""
    c = np.array([0.02, -0.04, 1.5 * np.pi])           # ankle, hip [rad] ; shoulder: arms horizontal, forward
    a = np.array([0.035, -0.09, 1.4])                  # main swing amplitudes [rad]
    b = np.array([0.01, 0.03, 0.0])                    # small second harmonic at hip and ankle
    w, w2 = 2 * np.pi * f_hz, 4 * np.pi * f_hz
    tt = t[:, None]
    q = c + a * (1 - np.cos(w * tt)) / 2 + b * np.sin(w2 * tt) / 2
    qd = a * w * np.sin(w * tt) / 2 + b * w2 * np.cos(w2 * tt) / 2
    qdd = a * w**2 * np.cos(w * tt) / 2 - b * w2**2 * np.sin(w2 * tt) / 2
    return q, qd, qdd


def simulate_arm_swing_trial(*, height_m: float = 1.82, mass_kg: float = 70.0, duration_s: float = 3.0,
                             marker_rate_hz: float = 100.0, plate_rate_hz: float = 500.0, swing_hz: float = 1.0,
                             marker_resolution_m: float = 0.0008, force_resolution=(1.0, 3.0, 3.0),
                             seed: int = 20021) -> SyntheticTrial:
    """Simulate arm swings on the planar model and measure them with markers and a force plate.

    Parameters
    ----------
    height_m, mass_kg : float, keyword-only
        Subject [m], [kg] (anthropometry of :func:`biodyn.models.cahouet.build_cahouet_model`).
    duration_s : float, keyword-only
        Trial length [s].
    marker_rate_hz, plate_rate_hz : float, keyword-only
        Sampling rates [Hz] (different rates exercise the resampling stage).
    swing_hz : float, keyword-only
        Arm-swing frequency [Hz] (one up-and-down swing per period).
    marker_resolution_m : float, keyword-only
        Marker resolution E [m] (Cahouët 2002: 1/2500 of a 2 m field of view = 0.8 mm).
    force_resolution : (3,) sequence, keyword-only
        E_fx [N], E_fy [N], E_Mz [N·m] (Cahouët 2002: 1, 3, 3).
    seed : int, keyword-only
        Seed of the measurement errors.

    Returns
    -------
    SyntheticTrial
    """
    if not (duration_s > 0 and marker_rate_hz > 0 and plate_rate_hz > 0):
        raise ConfigError(f"duration and rates must be > 0, found {duration_s}, {marker_rate_hz}, {plate_rate_hz}")
    model, _ = build_cahouet_model(height_m, mass_kg)
    rng = np.random.default_rng(seed)
    ankle = np.array([model.foot.ankle_x, model.foot.height])
    # markers
    t = np.arange(int(round(duration_s * marker_rate_hz)) + 1) / marker_rate_hz
    q, qd, qdd = _motion(t, swing_hz)
    kin = compute_segment_kinematics(model, q, qd, qdd)
    pts = np.zeros((t.size, len(MARKER_NAMES), 3))
    pts[:, 0, :2] = ankle + np.array([0.15, -model.foot.height + 0.02])
    pts[:, 1:, :2] = ankle + kin.joints
    pts += rng.uniform(-marker_resolution_m / 2, marker_resolution_m / 2, size=pts.shape)
    markers = TimeSeries(t, pts, labels=MARKER_NAMES, unit="m", frame="lab")
    truth_id = compute_inverse_dynamics_top_down(model, q, qd, qdd)
    truth = TimeSeries(t, np.column_stack([q, truth_id.joint_moment]),
                       labels=tuple(f"q_{j}" for j in model.joint_names)
                       + tuple(f"{j}_moment" for j in model.joint_names),
                       unit=("rad",) * model.n + ("",) * model.n)
    # plate: exact φ0 at the plate rate, then resolution errors
    tp = np.arange(int(round(duration_s * plate_rate_hz)) + 1) / plate_rate_hz
    qp, qdp, qddp = _motion(tp, swing_hz)
    phi1 = compute_inverse_dynamics_top_down(model, qp, qdp, qddp).joint_wrench[:, 0]
    phi0 = compute_plate_from_ankle_wrench(model, phi1)
    phi0 = phi0 + rng.uniform(-0.5, 0.5, size=phi0.shape) * np.asarray(force_resolution, dtype=float)
    grf = np.zeros((tp.size, len(GRF_LABELS)))
    grf[:, 0], grf[:, 1] = phi0[:, 0], phi0[:, 1]
    grf[:, 3] = phi0[:, 2] / phi0[:, 1]           # COP on the plate surface (y = 0): M_z0 = x_cop f_y0
    grf_ts = TimeSeries(tp, grf, labels=GRF_LABELS, unit=("N",) * 3 + ("m",) * 3 + ("N·m",) * 3)
    return SyntheticTrial(markers=markers, grf=grf_ts, truth=truth)


def write_synthetic_trial(directory, /, *, name: str = "arm_swing", **options) -> dict:
    """Simulate (:func:`simulate_arm_swing_trial` with ``options``) and write the trial files.

    Parameters
    ----------
    directory : str or Path
        Where to write (created).
    name : str, keyword-only
        Stem of the file names.
    **options : dict
        Keyword arguments of :func:`simulate_arm_swing_trial`.

    Returns
    -------
    dict
        ``{"markers": <name>.trc, "forces": <name>_grf.mot, "truth": <name>_truth.mot}`` (Paths).
    """
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    trial = simulate_arm_swing_trial(**options)
    paths = {"markers": d / f"{name}.trc", "forces": d / f"{name}_grf.mot", "truth": d / f"{name}_truth.mot"}
    write_trc(paths["markers"], trial.markers, units="mm")
    write_mot(paths["forces"], trial.grf, in_degrees=False, rotational=())
    write_mot(paths["truth"], trial.truth, in_degrees=False)
    return paths
