"""Pipeline back end of the planar model (``model.kind = "planar"``): Cahouët et al. (2002).

The model is the feet + legs + head-arms-trunk + arms chain of :func:`biodyn.models.cahouet.build_cahouet_model`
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
import json
from pathlib import Path

import numpy as np

from biodyn.dynamics import planar as pid
from biodyn.errors import ConfigError, MissingChannelError
from biodyn.estimation.lab_uncertainty import LabUncertainty
from biodyn.io import write_sto
from biodyn.models.cahouet import build_cahouet_model
from biodyn.models.planar import compute_plate_from_ankle_wrench, compute_segment_kinematics
from biodyn.pipeline._config import PipelineConfig
from biodyn.pipeline._read import planar_rows
from biodyn.pipeline._stages import (
    PLATE_ROWS,
    Kinematics,
    MethodResult,
    PreparedTrial,
    RawTrial,
    TrackingRun,
    coordinates_of,
    prepare_trial,
    read_trial,
)
from biodyn.progress import status
from biodyn.results import write_json
from biodyn.signal import differentiate_centred, differentiate_centred_second
from biodyn.timeseries import TimeSeries
from biodyn.trial import Wrench

__all__ = ["PlanarBackend", "build_backend", "compute_planar_angles", "check_standing_task", "STANDING_TASK_THRESHOLDS",
           "compute_out_of_plane_rms"]

#: The set-up keys this back end reads, by section (:func:`biodyn.pipeline.check_backend_config` refuses any other
#: key set away from its default).
CONFIG_KEYS = {
    "trial": ("markers", "forces", "length_unit", "angle_unit", "vertical_axis", "max_gap_frames", "truth",
              "time_start_s", "time_end_s", "task_checks"),
    "subject": ("name", "mass_kg", "height_m"),
    "model": ("kind", "marker_names"),
    "filter": ("marker_cutoff_hz", "force_cutoff_hz", "order"),
    "inverse_dynamics": ("methods", "force_rows", "angle_resolution_deg", "marker_resolution_m", "force_resolution_n",
                         "moment_resolution_nm", "band_draws", "seed", "uncertainty"),
    "tracking": ("enabled", "drives", "dt_s", "pd_kp", "pd_kd", "pd_coordinates", "ctc_gain",
                 "divergence_threshold_rad", "fail_on_divergence"),
    "report": ("enabled", "title"),
    "output": ("layout", "gen_force_file"),
}
_NO_TRACK_LAYOUT = ("output.layout = 'track' (`biodyn track`) tracks a gait18 or osim `biodyn id` run; the planar "
                    "chain tracks its own IK in the run layout (tracking.enabled)")
#: Why the keys this back end does not read are not read (the error of a set-up that sets one).
UNUSED_KEYS = {
    "model.static": "the planar chain is scaled from subject.height_m and subject.mass_kg; no marker set to calibrate",
    "model.markerset": "the planar chain reads the joint-centre markers named in model.marker_names",
    "model.file": "the planar chain is built in, scaled from the subject (model.kind = 'osim' reads an .osim file)",
    "trial.coordinates": "the planar chain's angles come from its joint-centre markers (trial.markers)",
    "trial.external_loads": "the planar chain stands with its feet on the plate, whose wrench trial.forces gives",
    "trial.couplers": "the planar chain has no coupled coordinates",
    "trial.speeds": "the planar chain's speeds are centred differences of its angles",
    "model.engine": "the planar chain is built in",
    "model.segment_lengths": "the planar chain is scaled from subject.height_m (Cahouët et al.)",
    "model.ik_setup": "OpenSim's IK tool runs for model.kind = 'osim' only",
    "filter.coordinate_filter": "the planar back end low-passes the markers (filter.marker_cutoff_hz, filter.order)",
    "filter.smoothing": "the planar back end low-passes the markers (filter.marker_cutoff_hz, filter.order)",
    "filter.rate_hz": "the planar chain is analysed at the markers' rate",
    "filter.force_filter": "the planar back end low-passes the plates at filter.force_cutoff_hz",
    "clinical.conventions": "the Plug-in Gait outputs are the built-in gait18 model's",
    "clinical.moment_frame": "the Plug-in Gait outputs are the built-in gait18 model's",
    "clinical.inertia": "the Plug-in Gait outputs are the built-in gait18 model's",
    "clinical.flat_foot": "the Plug-in Gait outputs are the built-in gait18 model's",
    "trial.reference": _NO_TRACK_LAYOUT,
    "tracking.integrator": "the planar chain's tracking stage integrates with the implicit trapezoidal rule",
    "tracking.knot_spacing_s": "the planar chain's tracking stage fits the quintic spline through every IK frame",
    "tracking.reference_kind": "the planar chain's tracking stage takes the inverse dynamics of its spline at each "
                               "step",
    "tracking.tune_pd_runs": "the planar chain's PD drive takes the gains of tracking.pd_kp and tracking.pd_kd",
    "tracking.contact_model": "the planar chain stands with its feet on the plate (no contact model)",
    "tracking.belt": "the planar chain stands with its feet on the plate (no contact model)",
}


def check_config(cfg, /, *, source: str = "set-up") -> None:
    """The planar back end's value checks: four joint-centre markers, a two-component force resolution.

    Parameters
    ----------
    cfg : PipelineConfig
    source : str, keyword-only
        The set-up file, for the message.

    Raises
    ------
    ConfigError
    """
    m = cfg.model
    if len(m.marker_names) != 4:
        raise ConfigError(f"{source}: model.marker_names must list the 4 joint-centre markers of the planar model "
                          f"(ankle, hip, shoulder, wrist), found {len(m.marker_names)}: {m.marker_names}")
    if "corrected" in cfg.inverse_dynamics.methods:
        raise ConfigError(f"{source}: inverse_dynamics.methods 'corrected' is not a method of the model.kind = "
                          "'planar' back end (the double-support correction is the 3D models'); use top_down, "
                          "bottom_up or optimal")
    if cfg.output.layout == "track":
        raise ConfigError(f"{source}: output.layout = 'track' is not a layout of the model.kind = 'planar' back end "
                          f"({_NO_TRACK_LAYOUT}); set model.kind = 'gait18' or 'osim' as the reference's run")
    if len(cfg.inverse_dynamics.force_resolution_n) != 2:
        raise ConfigError(f"{source}: inverse_dynamics.force_resolution_n must be [E_fx, E_fy] for model.kind = "
                          f"'planar', found {cfg.inverse_dynamics.force_resolution_n}")


#: Thresholds of :func:`check_standing_task` (SI units) — why each value, in :data:`_WHY`.
STANDING_TASK_THRESHOLDS = {
    "out_of_plane_rms_m": 0.02,
    "ankle_excursion_m": 0.01,
    "vertical_force_mean_deviation": 0.05,
    "vertical_force_max_deviation": 0.25,
    "cop_outside_plate_m": 0.01,
}
_WHY = {
    "out_of_plane_rms_m": "motion out of the sagittal plane the planar model cannot represent (RMS over frames and "
                          "markers of z about each marker's mean z): 2 cm turns a 0.6 m arm asin(0.02/0.6) = 1.9° out "
                          "of the plane, twice the 1° angle resolution of Cahouët et al. (2002). Measured: the demo "
                          "trial 0.1 mm (marker noise); walking 2.0-2.2 cm (OpenSim's subject01_walk1, BTK Gait.c3d)",
    "ankle_excursion_m": "feet at rest: largest distance of the filtered ankle marker from its mean position, where "
                         "the model fixes the ankle; a displacement d moves the weight's moment arm by d (m·g·d = "
                         "7 N·m at 70 kg for 1 cm). Measured: the demo 0.4 mm; walking 0.4-1.5 m",
    "vertical_force_mean_deviation": "the whole body on the plate(s), subject.mass_kg right: |mean vertical force / "
                                     "(m·g) − 1| (the mean vertical COM acceleration is ~0 over a trial; 5 % covers "
                                     "the scale and the plate calibration). Measured: the demo 0.0003; walking over "
                                     "one plate at a time (Gait.c3d) 0.48",
    "vertical_force_max_deviation": "feet on the plate throughout: max over frames of |vertical force / (m·g) − 1| "
                                    "= |vertical COM acceleration| / g. Measured: the demo's 1.4 rad arm swings at "
                                    "1 Hz 0.08; walking 0.27 (treadmill, both feet on plates) to 1.05 (a foot off "
                                    "the plates)",
    "cop_outside_plate_m": "COP within the plate(s): largest distance along x of the centre of pressure outside the "
                           "plates' corners, over the frames loaded with more than half the body weight (1 cm for "
                           "COP noise); needs the corners, which a C3D has and a .mot does not",
}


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


def compute_out_of_plane_rms(markers, /) -> float:
    """RMS motion out of the sagittal (x, y) plane: z about each marker's own mean, over frames and markers [m].

    Parameters
    ----------
    markers : (N, M, 3) ndarray
        Marker positions [m], y up, x forward, z lateral (the planar model's frame).

    Returns
    -------
    float
        ``sqrt(mean_{t,m} (z_{t,m} − mean_t z_m)²)``; a constant lateral offset of a marker (the plane's position in the
        lab, a wrist lateral of the hip) does not count.
    """
    z = np.asarray(markers, dtype=float)[..., 2]
    return float(np.sqrt(np.mean((z - z.mean(axis=0)) ** 2)))


def check_standing_task(trial: PreparedTrial, /, *, mass_kg: float, gravity: float = 9.81,
                        policy: str = "fail") -> dict:
    """Whether ``trial`` is the task of the planar model: standing, feet at rest on the plate(s), sagittal motion.

    Checks (thresholds :data:`STANDING_TASK_THRESHOLDS`, each with its reason in the result):

    * ``out_of_plane_rms_m`` — :func:`compute_out_of_plane_rms` of the model's markers;
    * ``ankle_excursion_m`` — max_t ‖p_ankle(t) − mean_t p_ankle‖ in the sagittal plane (marker 0 = ankle);
    * ``vertical_force_mean_deviation`` — |mean_t f_y / (m g) − 1|;
    * ``vertical_force_max_deviation`` — max_t |f_y / (m g) − 1|;
    * ``cop_outside_plate_m`` — max_t of the distance of x_COP = (M_z + y_s f_x) / f_y outside the plates' x range
      (y_s = plate surface height), over the frames with f_y > m g / 2; only with plate corners (a C3D).

    Parameters
    ----------
    trial : PreparedTrial
        The prepared (filtered) trial; markers in the model's order, ankle first.
    mass_kg : float, keyword-only
        Body mass m [kg] (``subject.mass_kg``).
    gravity : float, keyword-only
        g [m/s²].
    policy : {"fail", "warn"}, keyword-only
        ``trial.task_checks``, recorded in the result (:func:`biodyn.pipeline.list_failures` reads it).

    Returns
    -------
    dict
        ``{"task", "policy", "passed", "message", "checks": {name: {"value", "threshold", "unit", "passed", "why"}}}``;
        ``passed`` of a check is None when the trial lacks what it needs (no f_y row, no plate corners).
    """
    lim = STANDING_TASK_THRESHOLDS
    xyz = np.asarray(trial.markers.values, dtype=float)
    ankle = xyz[:, 0, :2]
    values = {"out_of_plane_rms_m": compute_out_of_plane_rms(xyz),
              "ankle_excursion_m": float(np.max(np.linalg.norm(ankle - ankle.mean(axis=0), axis=1)))}
    units = {"out_of_plane_rms_m": "m", "ankle_excursion_m": "m", "vertical_force_mean_deviation": "1",
             "vertical_force_max_deviation": "1", "cop_outside_plate_m": "m"}
    missing = {}
    weight = mass_kg * gravity
    plate = measured_rows(trial)
    if "fy" in trial.available_rows:
        fy = plate[:, PLATE_ROWS.index("fy")]
        values["vertical_force_mean_deviation"] = float(abs(np.mean(fy) / weight - 1.0))
        values["vertical_force_max_deviation"] = float(np.max(np.abs(fy / weight - 1.0)))
    else:
        missing["vertical_force_mean_deviation"] = missing["vertical_force_max_deviation"] = "no vertical-force row"
        fy = None
    geo = trial.plate_geometry
    if fy is None or "plate_x_range_m" not in geo or not {"fx", "mz"} <= set(trial.available_rows):
        missing["cop_outside_plate_m"] = ("the force file gives no plate corners (a .mot has none)"
                                          if "plate_x_range_m" not in geo else "no fx/mz row")
    else:
        loaded = fy > 0.5 * weight
        fx, mz = plate[:, 0], plate[:, 2]
        lo, hi = geo["plate_x_range_m"]
        out = np.zeros(1)
        if loaded.any():
            x = (mz[loaded] + geo.get("plate_surface_y_m", 0.0) * fx[loaded]) / fy[loaded]
            out = np.maximum(lo - x, 0.0) + np.maximum(x - hi, 0.0)
        values["cop_outside_plate_m"] = float(np.max(out)) if loaded.any() else float("inf")
    checks = {}
    for name, threshold in lim.items():
        v = values.get(name)
        checks[name] = {"value": v, "threshold": threshold, "unit": units[name],
                        "passed": None if v is None else bool(v <= threshold),
                        "why": _WHY[name] + (f" — not checked: {missing[name]}" if name in missing else "")}
    failed = [n for n, c in checks.items() if c["passed"] is False]
    label = {"out_of_plane_rms_m": "out-of-plane RMS", "ankle_excursion_m": "ankle excursion (feet not at rest)",
             "vertical_force_mean_deviation": "mean vertical force vs body weight",
             "vertical_force_max_deviation": "vertical force vs body weight (feet on the plate)",
             "cop_outside_plate_m": "COP outside the plate"}
    u = {n: "" if units[n] == "1" else f" {units[n]}" for n in units}
    parts = [f"{label[n]} {checks[n]['value']:.3g}{u[n]} > {checks[n]['threshold']:g}{u[n]}" for n in failed]
    message = ("" if not failed else
               "the trial is not the standing task of the planar model (feet at rest on the plate(s), sagittal motion; "
               "Cahouët et al. 2002): " + "; ".join(parts) + " (task_checks in results.json). Analyse gait with "
               "model.kind = 'gait18'; check subject.mass_kg, trial.vertical_axis and the time window; "
               "trial.task_checks = 'warn' keeps these numbers without failing")
    return {"task": "standing, feet at rest on the plate(s), sagittal motion (Cahouët et al. 2002)",
            "policy": policy, "passed": not failed, "message": message, "checks": checks}


def measured_rows(trial: PreparedTrial, /) -> np.ndarray:
    """The planar ground reaction φ0 = (f_x [N], f_y [N], M_z [N·m] about the lab origin) (N, 3) of a prepared trial.

    The components of its one ground-reaction wrench (:func:`biodyn.pipeline._read.planar_rows`); NaN columns for
    the channels the file lacks (all NaN without a force file).

    Raises
    ------
    ConfigError
        A trial with more than one wrench (prepared by another back end).
    """
    if not trial.wrenches:
        return np.full((trial.time.size, 3), np.nan)
    if len(trial.wrenches) != 1:
        raise ConfigError(f"the planar model takes one ground reaction (the plates summed, "
                          f"biodyn.pipeline.prepare_trial); this trial has {len(trial.wrenches)} wrenches")
    return planar_rows(trial.wrenches[0])


class PlanarBackend:
    """The planar model's stages for :func:`biodyn.pipeline.run_pipeline` (see the module docstring).

    Parameters
    ----------
    cfg : PipelineConfig
    """

    def __init__(self, cfg: PipelineConfig, /):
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
    #: Monte-Carlo bands: stages 2-3 re-run on perturbed measurements (:func:`compute_uncertainty_bands`)
    supports_bands = True

    # ---------------------------------------------------------------- stages 1-2
    def read_trial(self, cfg: PipelineConfig, /) -> RawTrial:
        """Markers and force plates through :func:`biodyn.pipeline.read_trial`."""
        return read_trial(cfg)

    def prepare_trial(self, raw: RawTrial, cfg: PipelineConfig, /, *, quiet: bool = True) -> PreparedTrial:
        """:func:`biodyn.pipeline.prepare_trial` of ``raw`` with the markers the chain needs (``marker_names``)."""
        return prepare_trial(raw, cfg, marker_names=self.marker_names)

    def measured_ground_reaction(self, trial: PreparedTrial, /) -> np.ndarray:
        """φ0 = (f_x [N], f_y [N], M_z [N·m] about the lab origin) (N, 3) of the trial's wrench."""
        return measured_rows(trial)

    def check_task(self, trial: PreparedTrial, /) -> dict:
        """:func:`check_standing_task` of ``trial`` for this subject (``trial.task_checks`` as the policy)."""
        return check_standing_task(trial, mass_kg=self.cfg.subject.mass_kg, gravity=self.base_model.gravity,
                                   policy=self.cfg.trial.task_checks)

    def model_for(self, trial: PreparedTrial, /):
        """The chain with the feet where the trial's ankle marker stands (d_0, l_0 = mean ankle position)."""
        ankle = np.mean(trial.markers.values[:, 0, :2], axis=0)
        foot = dataclasses.replace(self.base_model.foot, ankle_x=float(ankle[0]), height=float(ankle[1]))
        return dataclasses.replace(self.base_model, foot=foot)

    def inverse_kinematics(self, trial: PreparedTrial, /, *, quiet: bool = True) -> Kinematics:
        """Joint angles (N, n) [rad] and diagnostics: the marker-to-marker segment lengths vs the model's."""
        xy = trial.markers.values[:, :, :2]
        q = compute_planar_angles(xy)
        seg = np.linalg.norm(np.diff(xy, axis=1), axis=2)
        names = self.base_model.segment_names
        diag = {"segment_length_mean_m": dict(zip(names, np.mean(seg, axis=0).tolist())),
                "segment_length_sd_m": dict(zip(names, np.std(seg, axis=0).tolist())),
                "model_segment_length_m": dict(zip(names, self.base_model.lengths)),
                "out_of_plane_rms_m": compute_out_of_plane_rms(trial.markers.values)}
        status(f"inverse kinematics: {q.shape[0]} frames, {q.shape[1]} joint angles", quiet=quiet)
        return Kinematics(q, diag)

    def _derivatives(self, trial, q):
        fs = trial.fs_hz
        return differentiate_centred(q, fs_hz=fs), differentiate_centred_second(q, fs_hz=fs, step=2)

    def inverse_dynamics(self, trial: PreparedTrial, kinematics, /, *, method: str) -> MethodResult:
        """Joint moments by ``top_down``, ``bottom_up`` or ``optimal`` (see the module docstring).

        On the joint angles of ``kinematics`` (a :class:`~biodyn.pipeline.Kinematics` or the (N, n) array [rad]).

        ``bottom_up`` or ``optimal`` (see the module docstring) on the joint angles of ``kinematics`` (a
        :class:`~biodyn.pipeline.Kinematics` or the (N, n) array [rad]).

        Raises
        ------
        MissingChannelError
            ``bottom_up`` without all three plate rows (naming the rows and the missing file columns).
        RankDeficientError
            ``optimal`` when the weighted system loses rank (e.g. a zero angle resolution).
        """
        q = coordinates_of(kinematics)
        model = self.model_for(trial)
        qd, qdd = self._derivatives(trial, q)
        measured = measured_rows(trial)
        diag: dict = {}
        if method == "top_down":
            res = pid.compute_inverse_dynamics_top_down(model, q, qd, qdd)
        elif method == "bottom_up":
            absent = [r for r in PLATE_ROWS if r not in trial.available_rows]
            if absent:
                what = "; ".join(f"{r}: {trial.missing_rows.get(r, 'missing')}" for r in absent)
                raise MissingChannelError(
                    f"bottom-up inverse dynamics needs all plate rows fx, fy, mz; missing {', '.join(absent)} "
                    f"({what}). "
                    "The optimal method runs on the rows present; top-down needs no plate")
            res = pid.compute_inverse_dynamics_bottom_up(model, q, qd, qdd, measured)
        elif method == "optimal":
            from biodyn.estimation.planar_optimal import estimate_optimal_accelerations  # here: loaded when it runs

            idc = self.cfg.inverse_dynamics
            rows = tuple(r for r in idc.force_rows if r in trial.available_rows)
            dropped = [r for r in idc.force_rows if r not in rows]
            plate = {r: measured[:, PLATE_ROWS.index(r)] for r in trial.available_rows}
            est = estimate_optimal_accelerations(
                model, q, plate, fs_hz=trial.fs_hz, e_theta_rad=np.deg2rad(idc.angle_resolution_deg),
                e_force=(*idc.force_resolution_n, idc.moment_resolution_nm), rows=rows,
                lab=LabUncertainty() if idc.uncertainty == "lab" else None)
            res = pid.compute_inverse_dynamics_optimal(model, q, qd, est)
            qdd = est.theta_ddot
            diag = {"force_rows_used": list(rows), "force_rows_missing": dropped, **est.diagnostics}
        else:
            raise ValueError(f"unknown method {method!r}")
        n = q.shape[0]
        if method == "bottom_up":
            predicted = np.full_like(measured, np.nan)
            rf, rm = res.top_residual[:, :2], res.top_residual[:, 2:]
            diag["residual"] = "top-segment residual wrench (about the shoulder)"
            # O_n, the top segment's joint, in the lab: the kinematics give it from the ankle O_1 = (d_0, l_0)
            on = compute_segment_kinematics(model, q, qd, qdd).joints[:, -2] + (model.foot.ankle_x, model.foot.height)
            body, point, name = model.segment_names[-1], np.column_stack([on, np.zeros(n)]), "top-segment residual"
        else:
            predicted = compute_plate_from_ankle_wrench(model, res.joint_wrench[:, 0])
            r = predicted - measured
            rf, rm = r[:, :2], r[:, 2:]
            diag["residual"] = "predicted − measured ground reaction (NaN for missing plate rows)"
            body, point, name = "feet", np.zeros((n, 3)), "ground-reaction residual (predicted − measured)"
        residual = Wrench(trial.time, np.column_stack([rf, np.zeros(n)]),
                          np.column_stack([np.zeros((n, 2)), rm[:, 0]]), point, applied_to=body,
                          expressed_in="ground", point_expressed_in="ground", name=name)
        return MethodResult(success=True, message=f"{method}: {q.shape[0]} frames", diagnostics=diag,
                            moments=res.joint_moment, ground_reaction=predicted, residual_force=rf,
                            residual_moment=rm, accelerations=qdd, residual_wrench=residual,
                            measured_ground_reaction=measured)

    def write_id_files(self, trial: PreparedTrial, kinematics, result: MethodResult, /, *, out,
                       quiet: bool = True) -> dict:
        """``output.layout = "id"`` (``biodyn id --model planar``): the files of the 3D command for the chain.

        ``output.gen_force_file`` (``<joint>_moment`` [N·m]), ``kinematics_q/v/a.sto`` (the joint angles [rad], their
        centred-difference velocities and the accelerations the method used), ``id_arrays.npz`` (``q`` = joint
        angles (N, n) [rad]) and ``results.json`` (residual norms: the method's planar residual force (fx, fy) [N]
        and moment (Mz) [N·m], Cahouët's "residual at the top-most segment").

        Returns
        -------
        dict
            The results, as written to ``OUT/results.json``.
        """
        cfg = self.cfg
        method = cfg.inverse_dynamics.methods[0].replace("_", "-")
        q = coordinates_of(kinematics)
        v, a_meas = self._derivatives(trial, q)
        mr = result
        outp = Path(out)
        outp.mkdir(parents=True, exist_ok=True)
        names = tuple(self.coordinate_names)
        a = mr.accelerations if mr.accelerations is not None else a_meas
        # a method that ran (inverse_dynamics raises otherwise) has its moments and residuals
        assert mr.moments is not None and mr.residual_force is not None and mr.residual_moment is not None
        write_sto(outp / cfg.output.gen_force_file,
                  TimeSeries(trial.time, mr.moments, labels=tuple(f"{n}_moment" for n in names)),
                  in_degrees=False, rotational=(), name="Inverse Dynamics Generalized Forces")
        for nm, x in (("q", q), ("v", v), ("a", a)):
            write_sto(outp / f"kinematics_{nm}.sto", TimeSeries(trial.time, x, labels=names), in_degrees=False,
                      rotational=(), name=f"biodyn id: {nm}")
        np.savez(outp / "id_arrays.npz", time=trial.time, q=q, v=v, a=a, a_measured=a_meas, tau=mr.moments,
                 coordinate_names=np.array(names), q_labels=np.array(names),
                 residual=np.column_stack([mr.residual_force, mr.residual_moment]), engine=np.array("planar"),
                 model=np.array("planar"), method=np.array(method))
        fn = np.linalg.norm(np.nan_to_num(mr.residual_force), axis=1)
        mn = np.abs(np.nan_to_num(mr.residual_moment[:, 0]))
        res = {"method": method, "engine": "planar", "model": "planar", "n_frames": int(trial.time.size),
               "time_range_s": [float(trial.time[0]), float(trial.time[-1])],
               "filters": {"markers_cutoff_hz": cfg.filter.marker_cutoff_hz,
                           "forces_cutoff_hz": cfg.filter.force_cutoff_hz,
                           "differentiation": "centred differences (accelerations ±2Δt, Cahouët eq. 4)"},
               "residual_rms": {"force_N": float(np.sqrt(np.mean(fn**2))),
                                "moment_Nm": float(np.sqrt(np.mean(mn**2)))},
               "residual_peak": {"force_N": float(fn.max()), "moment_Nm": float(mn.max())},
               "info": {"height_m": float(cfg.subject.height_m), "mass_kg": float(cfg.subject.mass_kg),
                        "diagnostics": mr.diagnostics}}
        res["files"] = sorted(p.name for p in outp.iterdir() if p.name != "results.json") + ["results.json"]
        write_json(outp / "results.json", res)
        if not quiet:
            print(f"biodyn id: {method} on the planar model, {trial.time.size} frames -> {out}")
        return json.loads((outp / "results.json").read_text())

    def track(self, trial: PreparedTrial, kinematics, /, *, drive: str) -> TrackingRun:
        """Forward-dynamics tracking of the joint angles of ``kinematics`` with ``drive``.

        ``drive``: ``open_loop``, ``pd`` or ``ctc``, on the chain with the ankle fixed
        (:func:`biodyn.pipeline.track_planar`).
        """
        from biodyn.pipeline._tracking import track_planar

        return track_planar(self.model_for(trial), trial, coordinates_of(kinematics), drive=drive,
                            cfg=self.cfg.tracking)


def build_backend(cfg: PipelineConfig, /) -> PlanarBackend:
    """The planar back end for ``cfg`` (called by :func:`biodyn.pipeline.get_backend`)."""
    return PlanarBackend(cfg)
