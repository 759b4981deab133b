"""The tracking stage of the pipeline: forward dynamics of the measured motion with :mod:`biodyn.simulation`.

The inverse-kinematics coordinates become a quintic B-spline reference
(:func:`biodyn.simulation.fit_tracking_reference`); the reference actuation is the inverse dynamics of the simulation
model along it (dynamically consistent, as in Cuadrado & Lugrís, seed 001, Sec. IV.a); each drive of the set-up is
tracked by :func:`biodyn.simulation.run_tracking` (the implicit trapezoidal rule of
:func:`biodyn.simulation.simulate`), stopped — not blown up — when the error crosses
``tracking.divergence_threshold_rad``; the errors are simulated − reference (:mod:`biodyn.simulation.tracking`).

References
----------
Cuadrado, J., Lugrís, U. Forward dynamics for gait analysis as an intermediate step to motion prediction
(seed 001 of this project, ``shared/seeds/001_*.txt``): drives a–c and the implicit trapezoidal rule.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from biodyn._deprecation import moved
from biodyn.errors import ConfigError
from biodyn.pipeline._config import TrackingConfig
from biodyn.pipeline._stages import PreparedTrial
from biodyn.simulation import ComputedTorqueDrive, OpenLoopDrive, PDDrive, TableIGains, table_i_gains
from biodyn.simulation.drives import absolute_coordinate_map
from biodyn.simulation.integrators import DivergenceCriterion
from biodyn.simulation.reference import fit_tracking_reference
from biodyn.simulation.tracking import TrackingRun
from biodyn.simulation.tracking import run_tracking as _run_tracking  # the old name here is track_motion

__all__ = ["make_drive", "drive_from_config", "track_motion", "track_planar"]

#: ``run_tracking(engine, time, q, drive=..., cfg=...)`` of this module was renamed :func:`track_motion` (same
#: arguments); the one ``run_tracking`` is :func:`biodyn.simulation.run_tracking`.
__getattr__ = moved(__name__, {"run_tracking": "biodyn.pipeline._tracking:track_motion"}, public="biodyn.pipeline")

def _segment_masses(engine, /):
    """Segment masses [kg] for Table I's gains: the engine's ``body_masses``."""
    return engine.body_masses


def _pd_coordinates(engine, /) -> str:
    """``"segment"`` when the engine has the absolute-coordinate map of Cuadrado et al., else ``"joint"``."""
    try:
        absolute_coordinate_map(engine, engine.neutral())
        return "segment"
    except ConfigError:
        return "joint"


def make_drive(engine, drive: str, /, *, pd_kp: float = 350.0, pd_kd: float = 1.0, pd_coordinates: str = "auto",
               ctc_gain: float = 1000.0):
    """The :mod:`biodyn.simulation` drive object for a drive name.

    The one used by ``biodyn run``, ``batch`` and ``biodyn track``.

    Parameters
    ----------
    engine : Engine
        The simulation model (its segment masses scale the PD gains, Cuadrado et al. Table I).
    drive : {"open_loop", "pd", "ctc"}
        The drive (the command line's ``open-loop`` is the same name, :func:`biodyn.pipeline._config.canonical_name`).
    pd_kp, pd_kd : float, keyword-only
        Table I's base gains K_p [1/s²] and K_d [1/s]; each actuator's gain is ratio × K × m_segment
        (:func:`biodyn.simulation.table_i_gains`).
    pd_coordinates : {"auto", "joint", "segment"}, keyword-only
        What the PD gains act on; ``"auto"``: the absolute segment orientations (Cuadrado's z) when the engine has
        their map, else the joint coordinates.
    ctc_gain : float, keyword-only
        Computed-torque gain c_p [1/s²] (c_d = 2√c_p).

    Returns
    -------
    OpenLoopDrive, PDDrive or ComputedTorqueDrive

    Raises
    ------
    ConfigError
        An unknown drive name.
    """
    from biodyn.pipeline._config import DRIVES, canonical_name

    name = canonical_name(drive, choices=DRIVES, where="drive")
    if name == "open_loop":
        return OpenLoopDrive()
    if name == "pd":
        kp, kd = table_i_gains(engine, segment_mass=_segment_masses(engine),
                               table=TableIGains(kp_base=float(pd_kp), kd_base=float(pd_kd)))
        coords = _pd_coordinates(engine) if pd_coordinates == "auto" else pd_coordinates
        return PDDrive(kp, kd, coordinates=coords)
    return ComputedTorqueDrive(float(ctc_gain))


def drive_from_config(engine, drive: str, /, *, cfg: TrackingConfig, default_pd: str = "joint"):
    """:func:`make_drive` with the gains of a set-up's ``[tracking]``.

    ``tracking.pd_coordinates = "auto"`` means ``default_pd`` (the back end's choice: ``joint`` for the standing planar
    chain, ``segment`` for gait18).

    Parameters
    ----------
    engine : Engine
    drive : {"open_loop", "pd", "ctc"}
    cfg : TrackingConfig, keyword-only
        ``pd_kp``, ``pd_kd``, ``pd_coordinates``, ``ctc_gain``.
    default_pd : {"joint", "segment"}, keyword-only

    Returns
    -------
    OpenLoopDrive, PDDrive or ComputedTorqueDrive
    """
    coords = default_pd if cfg.pd_coordinates == "auto" else cfg.pd_coordinates
    return make_drive(engine, drive, pd_kp=cfg.pd_kp, pd_kd=cfg.pd_kd, pd_coordinates=coords, ctc_gain=cfg.ctc_gain)


def track_motion(engine, time, q, /, *, drive: str, cfg: TrackingConfig, default_pd: str = "joint") -> TrackingRun:
    """The tracking stage: track ``q`` (N, nq) sampled at ``time`` (N,) [s] on ``engine`` with one drive.

    Fits the quintic B-spline reference to ``q`` (:func:`biodyn.simulation.fit_tracking_reference`) and runs
    :func:`biodyn.simulation.run_tracking` (implicit trapezoidal rule, step ``cfg.dt_s``, stopped when the feedback
    error crosses ``cfg.divergence_threshold_rad``) on it, with the coordinate error only (no segment errors).

    Parameters
    ----------
    engine : Engine
        The simulation model.
    time : (N,) ndarray [s]
    q : (N, nq) ndarray
        Coordinates to track.
    drive : {"open_loop", "pd", "ctc"}, keyword-only
    cfg : TrackingConfig, keyword-only
        Step, gains, divergence threshold.
    default_pd : {"joint", "segment"}, keyword-only
        What ``tracking.pd_coordinates = "auto"`` means for this model.

    Returns
    -------
    TrackingRun
        :class:`biodyn.simulation.TrackingRun` with ``drive`` the set-up's name; ``error`` = simulated − reference
        coordinates (K, nv) [rad] at the integration instants; ``success`` True (the stage ran: a run that
        diverged is a result, ``completed`` False with ``diverged_at_s``; ``tracking.fail_on_divergence`` makes it
        an error); ``diagnostics``: ``diverged_coordinate``, ``dt_s``, ``integrator``, ``n_steps``.
    """
    ref = fit_tracking_reference(engine, np.asarray(time, dtype=float), np.asarray(q, dtype=float))
    run = _run_tracking(engine, ref, drive_from_config(engine, drive, cfg=cfg, default_pd=default_pd),
                        dt=cfg.dt_s, method="trapezoidal",
                        divergence=DivergenceCriterion(rotation_rad=cfg.divergence_threshold_rad),
                        segment_errors=False)
    sim = run.simulation
    assert sim is not None  # run_tracking always simulates
    return replace(run, success=True, drive=drive,
                   diagnostics={"diverged_coordinate": sim.diverged_coordinate, "dt_s": sim.dt_s,
                                "integrator": sim.method, "n_steps": int(max(len(sim.time) - 1, 0))})


def track_planar(model, trial: PreparedTrial, q: np.ndarray, /, *, drive: str, cfg: TrackingConfig) -> TrackingRun:
    """Tracking on the planar chain (:func:`biodyn.engines.build_pinocchio_planar_model`, ankle fixed).

    Parameters
    ----------
    model : PlanarChainModel
    trial : PreparedTrial
        Supplies the time axis.
    q : (N, n) ndarray
        Joint angles to track [rad].
    drive : {"open_loop", "pd", "ctc"}, keyword-only
    cfg : TrackingConfig, keyword-only

    Returns
    -------
    TrackingRun
    """
    # here: it loads Pinocchio, which tracking on an .osim model (OpenSim engine) never loads
    from biodyn.engines import PinocchioEngine, build_pinocchio_planar_model

    engine = PinocchioEngine(build_pinocchio_planar_model(model), name="planar chain")
    return track_motion(engine, trial.time, q, drive=drive, cfg=cfg)
