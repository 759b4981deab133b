"""The matrix-R engine against Pinocchio on one 18-segment model: the engines, states, reference motions, cost.

What the reproduction ``biodyn reproduce matrix-r`` and the benchmark ``biodyn bench matrix-r`` share (both import
it from here; neither imports the other):

* :func:`build_engines` — a :class:`~biodyn.engines.MatrixREngine` and a
  :class:`~biodyn.engines.PinocchioEngine` on the same :func:`~biodyn.models.segments18_spec`;
* :func:`sample_random_state` — a random state ``(z, ż)`` in the matrix-R engine's independent coordinates;
* :func:`make_gait_like_reference` — an analytic motion ``z(t)`` with its derivatives;
* :func:`compute_reference_samples` — that motion as tracking references of both engines (``z`` and Pinocchio's
  ``(q, v, a) = (q(z), G ż, G z̈ + Ġż)``, each with its own engine's inverse dynamics);
* :func:`measure_cost_ratio` — wall time per computed-torque tracking step (implicit trapezoidal rule) and per
  forward-dynamics call, matrix-R / Pinocchio.
"""
from __future__ import annotations

from time import perf_counter

import numpy as np

from biodyn.engines import (
    MatrixREngine,
    PinocchioEngine,
    compute_pinocchio_configuration,
    compute_pinocchio_velocity_map,
)
from biodyn.models.segments18 import segments18_spec
from biodyn.simulation.drives import ComputedTorqueDrive
from biodyn.simulation.integrators import simulate
from biodyn.simulation.reference import ReferenceSamples

__all__ = [
    "HEIGHT_M",
    "MASS_KG",
    "CTC_CP",
    "build_engines",
    "sample_random_state",
    "make_gait_like_reference",
    "compute_reference_samples",
    "measure_cost_ratio",
]

HEIGHT_M, MASS_KG = 1.82, 85.0  # seed 1's subject (section II)
CTC_CP = 400.0  # computed-torque gain [1/s²] (c_d = 2√c_p = 40 1/s)


def build_engines(*, height_m: float = HEIGHT_M, mass_kg: float = MASS_KG):
    """A MatrixREngine and a PinocchioEngine on the same :func:`~biodyn.models.segments18_spec` (H [m], M [kg])."""
    spec = segments18_spec(height_m=height_m, mass_kg=mass_kg)
    return MatrixREngine(spec), PinocchioEngine.from_spec(spec)


def sample_random_state(rng: np.random.Generator, nz: int = 57, /, *, beta_max: float = 1.2):
    """A random state ``(z, ż)`` of the matrix-R engine's independent coordinates.

    Lumbar point uniform in ±1 m, ``α, γ`` uniform in ±π, ``β`` uniform in ±``beta_max`` [rad] (off the Euler
    singularity); lumbar velocity N(0, 1) [m/s], angle rates N(0, 3²) [rad/s].

    Parameters
    ----------
    rng : numpy.random.Generator
    nz : int
        Number of independent coordinates (3 + 3 per segment).
    beta_max : float, keyword-only
        [rad], < π/2.

    Returns
    -------
    z, zd : (nz,) ndarray
    """
    z = np.empty(nz)
    z[0:3] = rng.uniform(-1.0, 1.0, 3)
    th = rng.uniform(-np.pi, np.pi, (nz - 3) // 3 * 3).reshape(-1, 3)
    th[:, 1] = rng.uniform(-beta_max, beta_max, th.shape[0])
    z[3:] = th.reshape(-1)
    zd = np.r_[rng.normal(size=3), 3.0 * rng.normal(size=nz - 3)]
    return z, zd


def make_gait_like_reference(nz: int = 57, /, *, seed: int = 0, lumbar_height_m: float = 1.0,
                             speed_m_s: float = 1.2, cycle_s: float = 1.0):
    """An analytic gait-like motion ``z(t)`` of the independent coordinates, with its derivatives.

    Forward walking speed, vertical bounce, and per-segment sagittal swings (α up to 0.5 rad) with small
    frontal/axial ones (β, γ up to 0.12 rad): two harmonics of the gait cycle, ``Σ_h A_h sin(h ω t + φ_h)`` with
    ``ω = 2π / cycle_s``, amplitudes and phases drawn from ``seed``.

    Parameters
    ----------
    nz : int
        Number of independent coordinates.
    seed : int, keyword-only
    lumbar_height_m, speed_m_s, cycle_s : float, keyword-only
        Mean lumbar height [m], forward speed [m/s], cycle duration [s].

    Returns
    -------
    callable
        ``f(t) -> (z, ż, z̈)`` for ``t`` (N,) [s], each (N, nz) [m, rad; /s; /s²].
    """
    rng = np.random.default_rng(seed)
    nb = (nz - 3) // 3
    amp = np.zeros((2, nz))
    amp[:, 3::3] = rng.uniform(0.05, 0.5, (2, nb)) * np.array([[1.0], [0.3]])
    amp[:, 4::3] = rng.uniform(0.01, 0.12, (2, nb))
    amp[:, 5::3] = rng.uniform(0.01, 0.12, (2, nb))
    amp[:, 1] = (0.02, 0.005)
    amp[:, 2] = (0.01, 0.003)
    phase = rng.uniform(0.0, 2.0 * np.pi, (2, nz))
    base = np.zeros(nz)
    base[1] = lumbar_height_m
    w = 2.0 * np.pi / cycle_s * np.array([1.0, 2.0])[:, None]

    def evaluate(t):
        t = np.asarray(t, dtype=float)[:, None, None]
        arg = w * t + phase
        z = base + np.sum(amp * np.sin(arg), axis=1)
        zd = np.sum(amp * w * np.cos(arg), axis=1)
        zdd = -np.sum(amp * w * w * np.sin(arg), axis=1)
        z[:, 0] += speed_m_s * t[:, 0, 0]
        zd[:, 0] += speed_m_s
        return z, zd, zdd

    return evaluate


def compute_reference_samples(engine, pin_engine, motion, time, /):
    """A motion ``z(t)`` as tracking references of both engines.

    The matrix-R reference is ``(z, ż, z̈)``; Pinocchio's is ``(q(z), G ż, G z̈ + Ġż)`` by
    :func:`~biodyn.engines.compute_pinocchio_velocity_map`; each carries its own engine's
    inverse dynamics as ``tau``.

    Parameters
    ----------
    engine, pin_engine : MatrixREngine, PinocchioEngine
    motion : callable
        ``f(t) -> (z, ż, z̈)`` (:func:`make_gait_like_reference`).
    time : (N,) ndarray
        [s].

    Returns
    -------
    ref_matrix_r, ref_pinocchio : ReferenceSamples
    """
    model = engine.natural_model
    z, zd, zdd = motion(time)
    tau_z = np.array([engine.inverse_dynamics(z[k], zd[k], zdd[k]) for k in range(len(time))])
    qp = np.array([compute_pinocchio_configuration(model, zk) for zk in z])
    vp = np.empty_like(zd)
    ap = np.empty_like(zd)
    for k in range(len(time)):
        G, gdz = compute_pinocchio_velocity_map(model, z[k], zd[k])
        vp[k], ap[k] = G @ zd[k], G @ zdd[k] + gdz
    tau_p = pin_engine.inverse_dynamics_batch(qp, vp, ap)
    return (ReferenceSamples(time=np.asarray(time, float).copy(), q=z, v=zd, a=zdd, tau=tau_z),
            ReferenceSamples(time=np.asarray(time, float).copy(), q=qp, v=vp, a=ap, tau=tau_p))


def _best_step_time(engine, ref, drive, dt: float, repeats: int) -> tuple[float, int]:
    best, steps = np.inf, 0
    for _ in range(repeats):
        sim = simulate(engine, ref, drive, method="trapezoidal", dt=dt)
        steps = len(sim.time) - 1
        best = min(best, sim.wall_time_s / max(1, steps))
    return float(best), steps


def _best_fd_time(engine, states, repeats: int) -> float:
    best = np.inf
    for _ in range(repeats):
        t0 = perf_counter()
        for q, v, tau in states:
            engine.forward_dynamics(q, v, tau)
        best = min(best, (perf_counter() - t0) / len(states))
    return float(best)


def measure_cost_ratio(engine=None, pin_engine=None, /, *, duration_s: float = 0.5, dt: float = 0.005,
                       repeats: int = 3, n_calls: int = 50) -> dict:
    """Wall time per tracking step and per forward-dynamics call on both engines.

    Parameters
    ----------
    engine, pin_engine : MatrixREngine, PinocchioEngine, optional
        Default: :func:`build_engines` (seed-1 subject).
    duration_s, dt : float [s]
        The tracking run (computed torque, c_p = 400 s⁻², trapezoidal).
    repeats : int
        Best of this many runs.
    n_calls : int
        Forward-dynamics calls per timing (distinct states, so no cache helps).

    Returns
    -------
    dict
        ``cost_ratio_vs_pinocchio`` (per step), ``step_time_s`` per engine, ``fd_call_ratio``, ``fd_call_time_s``
        per engine, ``steps``.
    """
    if engine is None or pin_engine is None:
        engine, pin_engine = build_engines()
    t = np.arange(int(round(duration_s / dt)) + 1) * dt
    ref_z, ref_p = compute_reference_samples(engine, pin_engine, make_gait_like_reference(engine.nv, seed=0), t)
    drive = ComputedTorqueDrive(cp=CTC_CP)
    step_z, steps = _best_step_time(engine, ref_z, drive, dt, repeats)
    step_p, _ = _best_step_time(pin_engine, ref_p, drive, dt, repeats)
    rng = np.random.default_rng(7)
    sz, sp = [], []
    for _ in range(n_calls):
        z, zd = sample_random_state(rng, engine.nv)
        tau = rng.normal(size=engine.nv)
        G = compute_pinocchio_velocity_map(engine.natural_model, z)
        sz.append((z, zd, tau))
        sp.append((compute_pinocchio_configuration(engine.natural_model, z), G @ zd, tau))
    fd_z = _best_fd_time(engine, sz, repeats)
    fd_p = _best_fd_time(pin_engine, sp, repeats)
    return {"cost_ratio_vs_pinocchio": step_z / step_p, "step_time_s": {"matrix_r": step_z, "pinocchio": step_p},
            "fd_call_ratio": fd_z / fd_p, "fd_call_time_s": {"matrix_r": fd_z, "pinocchio": fd_p}, "steps": steps,
            "dt_s": dt, "drive": "ctc", "method": "trapezoidal"}
