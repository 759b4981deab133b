"""Pipeline back end of the planar model (``model.kind = "planar"``): Cahouët et al. (2002).

The model is the feet + legs + head-arms-trunk + arms chain of :func:`biodyn.anthropometry.winter.build_cahouet_model`
(from the subject's height and mass), with the feet placed where the ankle marker stands: the plate origin O is the
lab origin, so d_0 and l_0 are the mean ankle-marker coordinates. The stages call the modules that implement them:

* inverse kinematics — joint angles from the joint-centre markers (θ_1 from the vertical, then relative angles, the
  convention of Fig. 1);
* inverse dynamics — :mod:`biodyn.dynamics.planar` top-down (PID) and bottom-up with centred-difference
  accelerations (eq. 4, ±2Δt), and "optimal": top-down with the weighted least-squares accelerations of
  :func:`biodyn.estimation.planar_optimal.estimate_optimal_accelerations` on the plate rows present;
* tracking — forward dynamics of the chain (:mod:`biodyn.simulation`) driven by the inverse-dynamics moments.

References
----------
Cahouët, V., Martin, L., Amarantini, D. (2002). J. Biomech. 35, 1507–1513. doi:10.1016/S0021-9290(02)00176-8
"""
from __future__ import annotations

import dataclasses

import numpy as np

from biodyn.config import PipelineConfig
from biodyn.errors import MissingChannelError
from biodyn.pipeline import PLATE_ROWS, MethodResult, PreparedTrial, TrackingRun

__all__ = ["PlanarBackend", "build_backend", "compute_planar_angles"]


def compute_planar_angles(joints, /) -> np.ndarray:
    """Joint angles of the planar chain from joint-centre positions (Cahouët et al. 2002, Fig. 1).

    Parameters
    ----------
    joints : (N, n+1, 2) ndarray
        Sagittal-plane positions [m] of O_1 (ankle) ... O_{n+1} (distal end of the top segment), lab frame.

    Returns
    -------
    (N, n) ndarray
        θ [rad]: θ_1 = absolute angle of segment 1 from the vertical, θ_k = α_k − α_{k−1}; counter-clockwise
        positive about z; unwrapped along time.

    Notes
    -----
    Segment k points along ``e_k = (−sin α_k, cos α_k)`` (the model's convention), so
    ``α_k = atan2(−Δx_k, Δy_k)`` with Δ = O_{k+1} − O_k.
    """
    p = np.asarray(joints, dtype=float)
    d = np.diff(p, axis=1)
    alpha = np.unwrap(np.arctan2(-d[..., 0], d[..., 1]), axis=0)
    return np.diff(alpha, axis=1, prepend=0.0)


class PlanarBackend:
    """The planar model's stages for :func:`biodyn.pipeline.run_pipeline` (see the module docstring).

    Parameters
    ----------
    cfg : PipelineConfig
    """

    def __init__(self, cfg: PipelineConfig, /):
        from biodyn.anthropometry.winter import build_cahouet_model

        self.cfg = cfg
        self.base_model, _ = build_cahouet_model(cfg.subject.height_m, cfg.subject.mass_kg)
        self.joint_names = tuple(self.base_model.joint_names)
        self.coordinate_names = self.joint_names
        self.marker_names = tuple(cfg.model.marker_names)

    #: Ground-reaction rows compared with the plate, their units, and the residual components.
    plate_labels = PLATE_ROWS
    plate_units = ("N", "N", "N·m")
    residual_force_labels = ("Fx", "Fy")
    residual_moment_labels = ("Mz",)
    kinematics_caption = "Joint angles (θ of Cahouët et al. 2002, Fig. 1) from the filtered joint-centre markers."
    ground_reaction_caption = "Ground reaction φ0 = (fx, fy, Mz about the lab origin)"

    def model_for(self, trial: PreparedTrial, /):
        """The chain with the feet where the trial's ankle marker stands (d_0, l_0 = mean ankle position)."""
        ankle = np.mean(trial.markers.values[:, 0, :2], axis=0)
        foot = dataclasses.replace(self.base_model.foot, ankle_x=float(ankle[0]), height=float(ankle[1]))
        return dataclasses.replace(self.base_model, foot=foot)

    def inverse_kinematics(self, trial: PreparedTrial, /, *, quiet: bool = True) -> tuple[np.ndarray, dict]:
        """Joint angles (N, n) [rad] and diagnostics: the marker-to-marker segment lengths vs the model's."""
        from biodyn.progress import status

        xy = trial.markers.values[:, :, :2]
        q = compute_planar_angles(xy)
        seg = np.linalg.norm(np.diff(xy, axis=1), axis=2)
        names = self.base_model.segment_names
        diag = {"segment_length_mean_m": dict(zip(names, np.mean(seg, axis=0).tolist())),
                "segment_length_sd_m": dict(zip(names, np.std(seg, axis=0).tolist())),
                "model_segment_length_m": dict(zip(names, self.base_model.lengths)),
                "out_of_plane_rms_m": float(np.sqrt(np.mean(trial.markers.values[:, :, 2] ** 2)))}
        status(f"inverse kinematics: {q.shape[0]} frames, {q.shape[1]} joint angles", quiet=quiet)
        return q, diag

    def _derivatives(self, trial, q):
        from biodyn.signal import differentiate_centred, differentiate_centred_second

        fs = trial.fs_hz
        return differentiate_centred(q, fs_hz=fs), differentiate_centred_second(q, fs_hz=fs, step=2)

    def inverse_dynamics(self, trial: PreparedTrial, q: np.ndarray, /, *, method: str) -> MethodResult:
        """Joint moments by ``top_down``, ``bottom_up`` or ``optimal`` (see the module docstring).

        Raises
        ------
        MissingChannelError
            ``bottom_up`` without all three plate rows (naming the rows and the missing file columns).
        RankDeficientError
            ``optimal`` when the weighted system loses rank (e.g. a zero angle resolution).
        """
        from biodyn.dynamics import planar as pid
        from biodyn.models.planar import compute_plate_from_ankle_wrench

        model = self.model_for(trial)
        qd, qdd = self._derivatives(trial, q)
        measured = trial.plate
        diag: dict = {}
        if method == "top_down":
            res = pid.compute_inverse_dynamics_top_down(model, q, qd, qdd)
        elif method == "bottom_up":
            absent = [r for r in PLATE_ROWS if r not in trial.available_rows]
            if absent:
                what = "; ".join(f"{r}: {trial.missing_rows.get(r, 'missing')}" for r in absent)
                raise MissingChannelError(
                    f"bottom-up inverse dynamics needs all plate rows fx, fy, mz; missing {', '.join(absent)} ({what}). "
                    "The optimal method runs on the rows present; top-down needs no plate")
            res = pid.compute_inverse_dynamics_bottom_up(model, q, qd, qdd, measured)
        elif method == "optimal":
            from biodyn.estimation.planar_optimal import estimate_optimal_accelerations

            idc = self.cfg.inverse_dynamics
            rows = tuple(r for r in idc.force_rows if r in trial.available_rows)
            dropped = [r for r in idc.force_rows if r not in rows]
            plate = {r: measured[:, PLATE_ROWS.index(r)] for r in trial.available_rows}
            est = estimate_optimal_accelerations(
                model, q, plate, fs_hz=trial.fs_hz, e_theta_rad=np.deg2rad(idc.angle_resolution_deg),
                e_force=(*idc.force_resolution_n, idc.moment_resolution_nm), rows=rows)
            res = pid.compute_inverse_dynamics_optimal(model, q, qd, est)
            qdd = est.theta_ddot
            diag = {"force_rows_used": list(rows), "force_rows_missing": dropped, **est.diagnostics}
        else:
            raise ValueError(f"unknown method {method!r}")
        if method == "bottom_up":
            predicted = np.full_like(measured, np.nan)
            rf, rm = res.top_residual[:, :2], res.top_residual[:, 2:]
            diag["residual"] = "top-segment residual wrench (about the shoulder)"
        else:
            predicted = compute_plate_from_ankle_wrench(model, res.joint_wrench[:, 0])
            r = predicted - measured
            rf, rm = r[:, :2], r[:, 2:]
            diag["residual"] = "predicted − measured ground reaction (NaN for missing plate rows)"
        return MethodResult(success=True, message=f"{method}: {q.shape[0]} frames", diagnostics=diag,
                            moments=res.joint_moment, ground_reaction=predicted, residual_force=rf,
                            residual_moment=rm, accelerations=qdd)

    def track(self, trial: PreparedTrial, q: np.ndarray, /, *, drive: str) -> TrackingRun:
        """Forward-dynamics tracking of ``q`` with ``drive`` (``open_loop``, ``pd``, ``ctc``) on the chain with the
        ankle fixed (:mod:`biodyn.pipeline_tracking`)."""
        from biodyn.pipeline_tracking import track_planar

        return track_planar(self.model_for(trial), trial, q, drive=drive, cfg=self.cfg.tracking)


def build_backend(cfg: PipelineConfig, /) -> PlanarBackend:
    """The planar back end for ``cfg`` (called by :func:`biodyn.pipeline.get_backend`)."""
    return PlanarBackend(cfg)
