"""Optimal-control tracking of a gait cycle with foot–ground contact (multiple shooting, Crocoddyl's FDDP).

Transcription
-------------
The state of node ``k`` is ``x_k = (q_k, v_k, τ_k)``: configuration (nq,), velocity (nv,) and the actuation (nv,) —
the generalized forces conjugate to ``v`` (for the 18-segment model: 6 pelvis residual actuators, forces at the root
point and moments in the root frame, then the joint torques in the child frames) — and the control ``u_k = τ_{k+1}``.
One interval of length ``h`` is one step of biodyn's implicit trapezoidal rule
(:func:`biodyn.simulation.integrators.simulate`) with the actuation linear in time between the nodes::

    q_{k+1} = integrate(q_k, h/2 (v_k + v_{k+1})),   v_{k+1} = v_k + h/2 (f(q_k, v_k, τ_k) + f(q_{k+1}, v_{k+1}, u_k))

with ``f(q, v, τ) = FD(q, v, τ + τ_c(q, v))`` and ``τ_c`` the generalized contact force
(:class:`~biodyn.dynamics.contact.ContactDynamics`), solved for ``v_{k+1}`` by Newton's method. With
``OCPOptions.passive`` (:class:`PassiveJoints`: joint damping, joint springs) ``τ_c`` includes the passive joint
torques ``τ_p(q, v)``, in the transcription, its derivatives and the re-simulation alike. The contact makes the
dynamics stiff (eigenvalues of ``∂f/∂v`` down to ``≈ −3·10⁴ 1/s`` in stance on subject01_walk1's fitted model): an
explicit rule would need steps below 0.1 ms; the A-stable trapezoidal rule takes the capture interval. Because the
transcription *is* the integrator's step, re-simulating the optimal actuation with
:func:`~biodyn.simulation.integrators.simulate` on the same grid reproduces the optimal trajectory up to the Newton
tolerance and the growth of round-off through the (open-loop unstable) motion (:func:`resimulate`); over a whole gait
cycle that growth exceeds what double precision can follow (:func:`open_loop_growth`), and the well-conditioned
check replays the optimal *policy* — the optimal actuation plus FDDP's feedback gains — through the same integrator
(:func:`replay_policy`).

Derivatives of the step follow from the implicit function theorem on ``R(v₁) = v₁ − v − h/2 (f₀ + f₁) = 0``, with
``∂f/∂x`` the analytic ABA derivatives plus ``M⁻¹ ∂τ_c/∂x`` (the contact module's analytic derivatives) and the Lie
Jacobians of ``integrate`` (:mod:`biodyn.engines._tangent`).

Cost (Gauss–Newton, ``½ Σ_k ‖r_k‖²``; every term scaled by its unit and by ``h / T`` so that it is a time mean)
--------------------------------------------------------------------------------------------------------------------
* tracking of the measured coordinates: ``difference(q_ref, q)`` per coordinate in units of ``1°`` (rotations) and
  ``1 cm`` (the pelvis translation), and of the velocities;
* tracking of the measured ground reaction of each foot (ground axes) in units of ``5 % BW``;
* effort: the pelvis residual actuators in units of ``1 % BW`` (forces) and ``1 % BW·m`` (moments), the joint torques
  in units of ``10 % BW·m``;
* smoothness: the rate of the actuation ``(τ_{k+1} − τ_k)/h``;
* optionally periodicity: a terminal penalty on ``x_N ⊖ x_0`` (all coordinates but the pelvis's horizontal
  translation, the velocities and the actuation).

The weights (:class:`OCPWeights`) multiply these squared, unit-scaled terms. The initial state ``x_0`` is the measured
state at the first node (DDP fixes it) with the inverse-dynamics actuation.

Solver
------
Crocoddyl's FDDP (feasibility-driven DDP, Mastalli et al. 2020) with the action model written here in Python on
biodyn's engine and contact API: a Riccati sweep per iteration, linear in the number of nodes; the gaps of the
warm start (the inverse-dynamics solution, not a trajectory of the discrete dynamics) close as the steps reach 1.

Units: SI; angles in reports in degrees; ground axes as OpenSim's (x antero-posterior, y vertical, z medio-lateral).
"""
from __future__ import annotations

import contextlib
import ctypes
import glob
import os
import time as _time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import crocoddyl  # type: ignore[import-untyped]
import numpy as np

from biodyn.dynamics.contact import ContactDynamics, ContactModel, read_contact_model_toml
from biodyn.dynamics.contact_fit import (
    GAIT_FIT_OPTIONS,
    STANCE_N,
    ContactReference,
    fit_contact_model,
    read_contact_reference,
)
from biodyn.engines._tangent import difference_jacobians, integrate_jacobians
from biodyn.errors import ConfigError, DataGapError, ShapeError, SimulationDivergedError
from biodyn.results import Result, write_json
from biodyn.simulation.integrators import NewtonOptions, simulate
from biodyn.simulation.reference import ReferenceSamples, fit_tracking_reference

__all__ = ["OCPWeights", "OCPOptions", "TRACKING_SOLVER", "OCPProblem", "OCPSolution", "TrapezoidalContactModel",
           "TangentState",
           "ContactOpenLoopDrive", "find_gait_cycle", "build_tracking_problem", "solve_tracking_problem",
           "compute_ocp_metrics", "default_contact_model", "dynamics_defect", "resimulate", "rollout_warm_start",
           "policy_gains", "replay_policy",
           "track_gait_cycle", "track_gait_cycle_from_folder", "write_ocp_results",
           "PassiveJoints", "PassiveJointElements", "open_loop_growth"]

_DEG = np.pi / 180.0


@dataclass(frozen=True)
class OCPWeights:
    """Weights of the squared, unit-scaled cost terms (see the module docstring).

    Attributes
    ----------
    joint : float
        Coordinate tracking, rotations in units of ``joint_unit_deg``.
    joint_unit_deg : float
    pelvis : float
        Pelvis translation tracking, in units of ``pelvis_unit_m``.
    pelvis_unit_m : float
    velocity : float
        Velocity tracking, in units of ``velocity_unit`` [rad/s, m/s].
    velocity_unit : float
    grf : float
        Ground reaction tracking per foot and component, in units of ``grf_unit_bw`` body weights.
    grf_unit_bw : float
    residual : float
        Pelvis residual actuators: forces in units of ``residual_unit_bw`` BW, moments in ``residual_unit_bw`` BW·m.
    residual_unit_bw : float
    torque : float
        Joint torques in units of ``torque_unit_bw_m`` BW·m.
    torque_unit_bw_m : float
    smoothness : float
        Actuation rate in units of ``smoothness_unit_bw_m_s`` BW·m/s (BW/s for the residual forces).
    smoothness_unit_bw_m_s : float
    periodic : float
        Terminal periodicity penalty (0: off), in the tracking units (velocities in ``velocity_unit``, actuation in
        the effort units).
    terminal : float
        Terminal state tracking, relative to one node's running tracking weight.
    """

    joint: float = 1.0
    joint_unit_deg: float = 1.0
    pelvis: float = 1.0
    pelvis_unit_m: float = 0.01
    velocity: float = 0.01
    velocity_unit: float = 0.1
    grf: float = 1.0
    grf_unit_bw: float = 0.05
    residual: float = 2.0
    residual_unit_bw: float = 0.01
    torque: float = 1e-3
    torque_unit_bw_m: float = 0.1
    smoothness: float = 1e-3
    smoothness_unit_bw_m_s: float = 1.0
    periodic: float = 0.0
    terminal: float = 1.0


@dataclass(frozen=True)
class PassiveJoints:
    """Passive joint elements: a linear viscous damper on every joint and linear springs on chosen joints.

    On each joint ``j`` of the model (every joint but the free-flyer root, whose coordinates are the pelvis residual
    actuators) the passive generalized force on its velocity coordinates ``ω_j`` (the joint's local angular velocity
    for a spherical joint) is::

        τ_p,j = −d ω_j − K_j log(R_rest,j⁻¹ R_j)

    with ``log(R_rest⁻¹ R)`` the rotation vector from the rest orientation (the engine's ``difference(q_rest, q)`` on
    the joint's coordinates). ``τ_p`` adds to the contact's generalized force: the actuation ``τ`` of the OCP is the
    active part only, and the inverse-dynamics reference actuation is ``ID − τ_c − τ_p``.

    Falisse et al. (2019, J R Soc Interface 16:20190402, doi:10.1098/rsif.2019.0402) put a linear damping of
    0.1 N·m·s/rad on every joint of their predictive 3D gait model (with exponential limit torques, not modelled
    here); OpenSim's gait models lock the metatarsophalangeal joint (gait2392) or hold it with a passive spring
    (Rajagopal, Hamner: ``CoordinateLimitForce``).

    Attributes
    ----------
    damping_Nms_per_rad : float [N·m·s/rad]
        ``d``, on every velocity coordinate of every joint (``≥ 0``).
    stiffness_Nm_per_rad : dict joint name -> float or (nv_j,) sequence [N·m/rad]
        ``K_j`` (``≥ 0``) of a spring on that joint about its rest orientation: one value for all its coordinates
        or one per coordinate (e.g. ``{"mtp_r": 25.0, "knee_r": (200.0, 200.0, 0.0)}``).
    rest : dict joint name -> (nv_j,) sequence [rad], optional
        Rest orientation of a sprung joint as the rotation vector from the model's neutral configuration; a joint
        not given here rests at its mean measured orientation over the OCP window (the tangent mean about the
        first node).
    """

    damping_Nms_per_rad: float = 0.1
    stiffness_Nm_per_rad: dict = field(default_factory=dict)
    rest: dict = field(default_factory=dict)

    def __post_init__(self):
        if not (np.isfinite(self.damping_Nms_per_rad) and self.damping_Nms_per_rad >= 0):
            raise ConfigError(f"PassiveJoints.damping_Nms_per_rad must be a number >= 0 [N·m·s/rad]; got "
                              f"{self.damping_Nms_per_rad!r}")
        for name, k in self.stiffness_Nm_per_rad.items():
            k = np.asarray(k, float)
            if k.ndim > 1 or not (np.all(np.isfinite(k)) and np.all(k >= 0)):
                raise ConfigError(f"PassiveJoints.stiffness_Nm_per_rad[{name!r}] must be a number >= 0 [N·m/rad]; "
                                  f"got {k!r}")

    def on(self, engine, q_window, /) -> PassiveJointElements:
        """The elements on ``engine``, the springs resting where :attr:`rest` says or at the mean of ``q_window``.

        Parameters
        ----------
        engine : Engine
        q_window : (K, nq) ndarray
            Measured configurations (the OCP's nodes) for the mean rest orientation.

        Raises
        ------
        ConfigError
            A joint name that is not a joint of the model, or a rest vector of the wrong length.
        """
        groups = dict(engine.joint_groups)
        base = set(np.asarray(engine.base_indices).tolist())
        nv = int(engine.nv)
        joint_idx = np.array([i for i in range(nv) if i not in base], dtype=int)
        d = np.zeros(nv)
        d[joint_idx] = float(self.damping_Nms_per_rad)
        K = np.zeros(nv)
        ops = engine.ops()
        Qw = np.asarray(q_window, float)
        q0 = Qw[0]
        mean_dq = np.mean([ops.difference(q0, q) for q in Qw], axis=0)
        rest_dq = np.zeros(nv)  # the rest configuration as a tangent vector at q0, joint by joint
        for name in set(self.stiffness_Nm_per_rad) | set(self.rest):
            if name not in groups or set(np.arange(nv)[groups[name]].tolist()) & base:
                raise ConfigError(f"PassiveJoints: {name!r} is not a joint of model {getattr(engine, 'name', '?')!r}; "
                                  f"joints: {sorted(j for j in groups if not set(np.arange(nv)[groups[j]]) & base)}")
        for name, k in self.stiffness_Nm_per_rad.items():
            idx = np.arange(nv)[groups[name]]
            k = np.asarray(k, float)
            if k.ndim == 1 and k.shape != (idx.size,):
                raise ConfigError(f"PassiveJoints.stiffness_Nm_per_rad[{name!r}] must be one number or {idx.size} "
                                  f"(one per coordinate of the joint) [N·m/rad]; got {k.size}")
            K[idx] = k
            rest_dq[idx] = mean_dq[idx]
        for name, r in self.rest.items():  # given as a rotation from the neutral configuration
            idx = np.arange(nv)[groups[name]]
            r = np.asarray(r, float)
            if r.shape != (idx.size,):
                raise ConfigError(f"PassiveJoints.rest[{name!r}] must have {idx.size} entries (a rotation vector "
                                  f"[rad]); got shape {r.shape}")
            step = np.zeros(nv)
            step[idx] = r
            q_set = ops.integrate(engine.neutral(), step)
            rest_dq[idx] = ops.difference(q0, q_set)[idx]
        return PassiveJointElements(engine, d, K, ops.integrate(q0, rest_dq))


class PassiveJointElements:
    """``τ_p(q, v) = −d ⊙ v − K ⊙ difference(q_rest, q)`` (nv,) [N·m] and its derivatives (see :class:`PassiveJoints`).

    An extra generalized force of the OCP's dynamics (``generalized_forces``, ``generalized_force_derivatives`` as
    :class:`~biodyn.dynamics.contact.ContactDynamics`).

    Parameters
    ----------
    engine : Engine
    damping : (nv,) ndarray [N·m·s/rad]
        ``d`` per velocity coordinate (0 on the root's).
    stiffness : (nv,) ndarray [N·m/rad]
        ``K`` per velocity coordinate.
    q_rest : (nq,) ndarray
        The springs' rest configuration (only the sprung joints' coordinates matter).
    """

    def __init__(self, engine, damping, stiffness, q_rest, /):
        self.engine = engine
        self.nv = int(engine.nv)
        self.damping = np.asarray(damping, float)
        self.stiffness = np.asarray(stiffness, float)
        self.q_rest = np.asarray(q_rest, float)
        if self.damping.shape != (self.nv,) or self.stiffness.shape != (self.nv,):
            raise ConfigError(f"passive damping and stiffness must be (nv,) = ({self.nv},); got "
                              f"{self.damping.shape}, {self.stiffness.shape}")
        self._ops = engine.ops()
        self._sprung = bool(np.any(self.stiffness))

    def generalized_forces(self, q, v, /) -> np.ndarray:
        """``τ_p`` (nv,) [N·m]."""
        tau = -self.damping * np.asarray(v, float)
        if self._sprung:
            tau -= self.stiffness * self._ops.difference(self.q_rest, q)
        return tau

    def generalized_force_derivatives(self, q, v, /) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(τ_p, ∂τ_p/∂q, ∂τ_p/∂v)``; ``∂/∂q`` on the manifold (along ``integrate(q, ε e_k)``): ``−K ⊙ ∂d/∂q``."""
        tau = self.generalized_forces(q, v)
        dq = np.zeros((self.nv, self.nv))
        if self._sprung:
            _, J1 = difference_jacobians(self.engine, self.q_rest, q)
            dq = -self.stiffness[:, None] * J1
        return tau, dq, np.diag(-self.damping)


class _SumOfForces:
    """``τ_a(q, v) + τ_b(q, v)`` and its derivatives: the passive elements and a device together."""

    def __init__(self, a, b, /):
        self.a, self.b = a, b

    def generalized_forces(self, q, v, /) -> np.ndarray:
        """``τ_a + τ_b`` (nv,)."""
        return self.a.generalized_forces(q, v) + self.b.generalized_forces(q, v)

    def generalized_force_derivatives(self, q, v, /) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(τ, ∂τ/∂q, ∂τ/∂v)`` of the sum."""
        ta, qa, va = self.a.generalized_force_derivatives(q, v)
        tb, qb, vb = self.b.generalized_force_derivatives(q, v)
        return ta + tb, qa + qb, va + vb


#: FDDP's regularization for the tracking problem when :class:`OCPOptions` leaves it ``None``: Crocoddyl's own
#: defaults (initial 1e-9, raised only after steps shorter than 0.01), with which the tracking floors were measured.
#: The predictions' setting (:data:`biodyn.simulation.predict.PREDICTION_SOLVER`), tried on subject01_walk1's
#: tracking solve, held its cost at 81.468 from iteration 33 on, the regularization at 1e4–1e5.
TRACKING_SOLVER = {"reg_init": 1e-9, "th_step_inc": 0.01}


@dataclass(frozen=True)
class OCPOptions:
    """Transcription and solver options.

    Attributes
    ----------
    dt : float [s]
        Target node spacing; the cycle is divided into ``round(T / dt)`` equal intervals.
    max_iter : int
        FDDP iterations.
    newton_tol : float
        Newton tolerance of each step on ``max|Δv₁|`` [rad/s, m/s] (relative to ``1 + max|v|``).
    newton_max_iter : int
    th_stop : float
        FDDP stopping threshold on the squared gradient of the cost.
    torque_bounds : dict or None
        ``{coordinate name: (lower, upper)}`` [N·m] for a box-constrained solve (BoxFDDP); ``None``: unconstrained.
    passive : PassiveJoints or None
        Passive joint elements (:class:`PassiveJoints`) acting in the dynamics of the transcription and of the
        re-simulation, with the contact; ``None``: none.
    reg_init : float or None
        FDDP's initial regularization of the backward pass (added to ``Q_uu`` and ``V_xx``). ``None``: the
        problem's default (:data:`TRACKING_SOLVER` for the tracking problem; the predictions of
        :mod:`biodyn.simulation.predict` use their own).
    th_step_inc : float or None
        FDDP multiplies its regularization by 10 after an accepted step shorter than this, and divides it by 10
        after one longer than 0.5 (Crocoddyl's ``th_stepInc``). ``None``: the problem's default.
    """

    dt: float = 1.0 / 120.0
    max_iter: int = 100
    newton_tol: float = 1e-10
    newton_max_iter: int = 25
    th_stop: float = 1e-6
    torque_bounds: dict | None = None
    passive: PassiveJoints | None = None
    reg_init: float | None = None
    th_step_inc: float | None = None


class TangentState(crocoddyl.StateAbstract):
    """Crocoddyl state ``x = (q, v, τ)`` on an engine: ``nx = nq + 2 nv``, ``ndx = 3 nv``.

    ``diff(x₀, x₁) = (difference(q₀, q₁), v₁ − v₀, τ₁ − τ₀)``, ``integrate(x, dx) = (integrate(q, dq), v + dv,
    τ + dτ)``; Jacobians in the engine's tangent convention (:mod:`biodyn.engines._tangent`).
    """

    def __init__(self, engine, /):
        self.engine = engine
        self.nq_, self.nv_ = int(engine.nq), int(engine.nv)
        crocoddyl.StateAbstract.__init__(self, self.nq_ + 2 * self.nv_, 3 * self.nv_)
        self._ops = engine.ops()

    def split(self, x):
        """``(q, v, τ)`` views of a state vector."""
        nq, nv = self.nq_, self.nv_
        return x[:nq], x[nq:nq + nv], x[nq + nv:]

    def zero(self):
        """The neutral configuration at rest, no actuation."""
        return np.concatenate([self.engine.neutral(), np.zeros(2 * self.nv_)])

    def rand(self):
        """Crocoddyl's random state: the neutral one (a random posture is meaningless for a body)."""
        return self.zero()

    def diff(self, x0, x1):
        """``x₁ ⊖ x₀`` (3nv,)."""
        q0, v0, t0 = self.split(x0)
        q1, v1, t1 = self.split(x1)
        return np.concatenate([self._ops.difference(q0, q1), v1 - v0, t1 - t0])

    def integrate(self, x, dx):
        """``x ⊕ dx`` (nx,)."""
        q, v, t = self.split(x)
        nv = self.nv_
        return np.concatenate([self._ops.integrate(q, dx[:nv]), v + dx[nv:2 * nv], t + dx[2 * nv:]])

    def _blocks(self, Jq):
        J = np.eye(3 * self.nv_)
        J[:self.nv_, :self.nv_] = Jq
        return J

    def Jdiff(self, x0, x1, firstsecond=crocoddyl.Jcomponent.both):  # noqa: N802 (crocoddyl's name)
        """Jacobians of :meth:`diff` (list of (3nv, 3nv))."""
        J0, J1 = difference_jacobians(self.engine, self.split(x0)[0], self.split(x1)[0])
        A, B = self._blocks(J0), self._blocks(J1)
        A[self.nv_:, self.nv_:] *= -1.0
        if firstsecond == crocoddyl.Jcomponent.first:
            return [A]
        if firstsecond == crocoddyl.Jcomponent.second:
            return [B]
        return [A, B]

    def Jintegrate(self, x, dx, firstsecond=crocoddyl.Jcomponent.both):  # noqa: N802
        """Jacobians of :meth:`integrate` (list of (3nv, 3nv))."""
        J0, J1 = integrate_jacobians(self.engine, self.split(x)[0], dx[:self.nv_])
        A, B = self._blocks(J0), self._blocks(J1)
        if firstsecond == crocoddyl.Jcomponent.first:
            return [A]
        if firstsecond == crocoddyl.Jcomponent.second:
            return [B]
        return [A, B]

    def JintegrateTransport(self, x, dx, Jin, firstsecond):  # noqa: N802
        """Transport of ``Jin``'s rows from the tangent at ``x ⊕ dx`` to that at ``x``."""
        J0, J1 = integrate_jacobians(self.engine, self.split(x)[0], dx[:self.nv_])
        T = J0 if firstsecond == crocoddyl.Jcomponent.first else J1
        out = np.array(Jin, float)
        out[:self.nv_] = np.linalg.solve(T, out[:self.nv_])
        return out


class _Dynamics:
    """``f(q, v, τ) = FD(q, v, τ + τ_c)`` with per-foot contact, and the feet's ground reactions (ground axes)."""

    def __init__(self, engine, contact: ContactModel, feet: dict, /, *, extra=None):
        self.engine = engine
        self.nv = int(engine.nv)
        #: an extra generalized force ``τ_e(q, v)`` (a device; ``generalized_forces`` and
        #: ``generalized_force_derivatives`` as :class:`ContactDynamics`), included in :attr:`all`; ``None``: none
        self.extra = extra
        self.all = ContactDynamics(contact, engine) if extra is None else _ContactWithExtra(contact, engine, extra)
        self.sides = tuple(feet)
        self.per_side = {}
        for side, bodies in feet.items():
            sph = tuple(s for s in contact.spheres if s.body in bodies)
            if not sph:
                raise ConfigError(f"contact model has no sphere on the {side!r} foot bodies {tuple(bodies)}; "
                                  f"spheres are on {contact.bodies}")
            self.per_side[side] = ContactDynamics(replace(contact, spheres=sph), engine)
        base = engine.base_indices
        trans = np.asarray(engine.translational, dtype=bool)
        if base is None or len(base) != 6 or not trans[:3].all() or trans[3:6].any():
            raise ConfigError(f"the tracking OCP needs a model with a free-flyer root (3 translations, 3 rotations "
                              f"first); engine {getattr(engine, 'name', '?')!r} has base {base}")
        self.root = engine.coordinate_bodies[0]

    def root_rotation(self, q):
        """Rotation of the root frame: the free-flyer's local linear velocity maps to ground through it."""
        return self.engine.body_jacobian(q, self.root, reference="world")[:3, :3]

    def grf(self, q, taus: dict):
        """Ground reaction on each foot (ground axes) [N] from its generalized contact force: ``R τ_c[:3]``."""
        R = self.root_rotation(q)
        return {s: R @ taus[s][:3] for s in self.sides}

    def grf_derivatives(self, q, taus: dict, dq: dict, dv: dict):
        """``(F, ∂F/∂q, ∂F/∂v)`` per foot; ``∂(R t)/∂q_rot = −R [t]×`` along the root's rotation coordinates."""
        R = self.root_rotation(q)
        out = {}
        for s in self.sides:
            t = taus[s][:3]
            Fq = R @ dq[s][:3]
            Fq[:, 3:6] += -R @ _skew(t)
            out[s] = (R @ t, Fq, R @ dv[s][:3])
        return out


class _ContactWithExtra(ContactDynamics):
    """The contact's generalized force plus an extra one, ``τ_c(q, v) + τ_e(q, v)`` [N, N·m], and their derivatives."""

    def __init__(self, contact: ContactModel, engine, extra, /):
        super().__init__(contact, engine)
        self.extra = extra

    def generalized_forces(self, q, v, /) -> np.ndarray:
        """``τ_c + τ_e`` (nv,)."""
        return super().generalized_forces(q, v) + self.extra.generalized_forces(q, v)

    def generalized_force_derivatives(self, q, v, /) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(τ_c + τ_e, ∂/∂q, ∂/∂v)`` (``∂/∂q`` on the manifold)."""
        t, dq, dv = super().generalized_force_derivatives(q, v)
        te, eq, ev = self.extra.generalized_force_derivatives(q, v)
        return t + te, dq + eq, dv + ev


def _skew(p):
    return np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]])


@dataclass
class _NodeTarget:
    """What node k tracks, and the square-root weights of its residuals."""

    q_ref: np.ndarray
    v_ref: np.ndarray
    grf_ref: dict
    wq: np.ndarray
    wv: np.ndarray
    wt: np.ndarray
    ws: np.ndarray
    wg: float
    periodic: tuple | None = None  # (x0, wq, wv, wt) for the terminal node
    v_ref_next: np.ndarray | None = None  # measured velocity at the next node (the step's first Newton guess)


class _StepData(crocoddyl.ActionDataAbstract):
    def __init__(self, model):
        crocoddyl.ActionDataAbstract.__init__(self, model)
        self.cache = None
        self.nominal = None


class TrapezoidalContactModel(crocoddyl.ActionModelAbstract):
    """One implicit-trapezoidal step with contact and the node's tracking cost (see the module docstring).

    Parameters
    ----------
    state : TangentState
    dynamics : _Dynamics
    target : _NodeTarget
    h : float or None [s]
        Step; ``None`` for the terminal node (no control, no dynamics).
    options : OCPOptions
    """

    def __init__(self, state: TangentState, dynamics: _Dynamics, target: _NodeTarget, h: float | None,
                 options: OCPOptions, /):
        nv = state.nv_
        self.terminal = h is None
        nu = 0 if self.terminal else nv
        crocoddyl.ActionModelAbstract.__init__(self, state, nu, 0)
        self.st, self.dyn, self.tg, self.h, self.opt = state, dynamics, target, h, options
        self.nv = nv
        self.engine = dynamics.engine
        self._ops = dynamics.engine.ops()
        self.newton_iterations = 0
        self.newton_failures = 0
        #: the first exception raised inside calc/calcDiff (an exception must not reach Crocoddyl's C++ caller: it
        #: aborts the process); re-raised by :func:`solve_tracking_problem` after the solve
        self.error: BaseException | None = None
        #: First Newton guess of ``v₁`` before the node is linearized (the measured end velocity, or the warm
        #: start's): with stiff contact and large steps the implicit step can have several roots; starting near the
        #: intended one keeps the warm start's trajectory a solution.
        self.v_guess = None if self.terminal else np.array(target.v_ref_next, float)

    def createData(self):  # noqa: N802
        """Data with the node's Newton cache."""
        return _StepData(self)

    # ------------------------------------------------------------------ dynamics
    def step(self, q, v, tau, u, guess=None, jacobian=None):
        """``(q₁, v₁, δ, a₀, a₁, converged)`` of the trapezoidal step from ``(q, v, τ)`` with end actuation ``u``.

        Newton's method on ``R(v₁)`` from ``guess`` (default the explicit Euler predictor ``v + h a₀``) with the
        Jacobian ``jacobian`` ``∂R/∂v₁`` (default: built at the first iterate), rebuilt when an iteration contracts
        by less than 4.
        """
        h = self.h
        a0 = self.dyn.all.forward_dynamics(q, v, tau)
        out = None
        with np.errstate(all="ignore"):
            starts = ((guess, jacobian), (None, None), (v, None)) if guess is not None else ((None, None), (v, None))
            for g, J in starts:
                try:
                    out = self._newton(q, v, u, a0, v + h * a0 if g is None else np.array(g, float), J)
                except (DataGapError, np.linalg.LinAlgError):  # a trial far off: non-finite state, singular Newton
                    out = None  # (an exception must not reach Crocoddyl's C++ caller: it aborts the process)
                if out is not None and out[-1]:
                    break
        if out is None or not out[-1]:
            self.newton_failures += 1
            if out is None:
                return q, np.full(self.nv, np.nan), np.zeros(self.nv), a0, np.full(self.nv, np.nan), False
        q1, v1, delta, a1, ok = out
        return q1, v1, delta, a0, a1, ok

    def _residual(self, q, v, u, a0, v1):
        delta = 0.5 * self.h * (v + v1)
        q1 = self._ops.integrate(q, delta)
        a1 = self.dyn.all.forward_dynamics(q1, v1, u)
        return v1 - v - 0.5 * self.h * (a0 + a1), q1, delta, a1

    def _newton(self, q, v, u, a0, v1, lu):
        """Newton on ``R(v₁)`` with backtracking on ``|R|²``.

        The Jacobian ``lu`` (built at the first iterate when ``None``) is kept while the increments contract by at
        least 2 (modified Newton), else rebuilt.
        """
        h, nv, eng = self.h, self.nv, self.engine
        tol = self.opt.newton_tol * (1.0 + np.abs(v).max())
        r, q1, delta, a1 = self._residual(q, v, u, a0, v1)
        rn = float(r @ r)
        prev = np.inf
        fresh = False
        for _ in range(self.opt.newton_max_iter):
            if lu is None:
                _, fq, fv, _ = self.dyn.all.forward_dynamics_derivatives(q1, v1, u)
                _, Jb = integrate_jacobians(eng, q, delta)
                lu = np.eye(nv) - 0.5 * h * (fv + 0.5 * h * fq @ Jb)
                fresh = True
            dv = np.linalg.solve(lu, r)
            nrm = float(np.abs(dv).max())
            self.newton_iterations += 1
            if not nrm < 1e4:  # NaN or runaway
                return None
            if nrm <= tol:
                return q1, v1, delta, a1, True
            step = 1.0
            for _ls in range(10):
                v_try = v1 - step * dv
                r_try, q_try, d_try, a_try = self._residual(q, v, u, a0, v_try)
                rn_try = float(r_try @ r_try)
                if rn_try < rn or nrm < 1e-6:
                    break
                step *= 0.5
            else:
                if fresh:
                    return None
                lu = None  # no decrease along a stale Jacobian's direction: rebuild it here and retry
                continue
            v1, r, q1, delta, a1, rn = v_try, r_try, q_try, d_try, a_try, rn_try
            fresh = False
            if step < 1.0 or nrm > 0.5 * prev:
                lu = None  # slow contraction or a damped step: rebuild the Jacobian at the new iterate
            prev = nrm
        return q1, v1, delta, a1, False

    def step_derivatives(self, q, v, tau, u, q1, v1, delta, f0=None):
        """``(Fx (3nv, 3nv), Fu (3nv, nv), ∂R/∂v₁ (nv, nv))`` of the step (implicit function theorem)."""
        h, nv, eng = self.h, self.nv, self.engine
        f0q, f0v, m0 = self.dyn.all.forward_dynamics_derivatives(q, v, tau)[1:] if f0 is None else f0
        _, f1q, f1v, m1 = self.dyn.all.forward_dynamics_derivatives(q1, v1, u)
        Ja, Jb = integrate_jacobians(eng, q, delta)
        hh = 0.5 * h
        f1qJb = f1q @ Jb
        A = np.eye(nv) - hh * (f1v + hh * f1qJb)
        Rq = -hh * (f0q + f1q @ Ja)
        Rv = -np.eye(nv) - hh * (f0v + hh * f1qJb)
        Rt = -hh * m0
        Ru = -hh * m1
        sol = -np.linalg.solve(A, np.hstack([Rq, Rv, Rt, Ru]))
        dv1 = sol[:, :3 * nv]
        dv1u = sol[:, 3 * nv:]
        Fx = np.zeros((3 * nv, 3 * nv))
        Fx[nv:2 * nv] = dv1
        Fx[:nv] = hh * Jb @ dv1
        Fx[:nv, :nv] += Ja
        Fx[:nv, nv:2 * nv] += hh * Jb
        Fu = np.zeros((3 * nv, nv))
        Fu[:nv] = hh * Jb @ dv1u
        Fu[nv:2 * nv] = dv1u
        Fu[2 * nv:] = np.eye(nv)
        return Fx, Fu, A

    # ------------------------------------------------------------------ cost
    def residuals(self, q, v, tau, u, derivatives=False, contact=None):
        """Residual vector ``r`` and, with ``derivatives``, ``(r, R_x (nr, 3nv), R_u (nr, nu))``.

        ``contact``: the per-foot ``(τ_c, ∂τ_c/∂q, ∂τ_c/∂v)`` at ``(q, v)`` when already computed.
        """
        tg, nv, dyn = self.tg, self.nv, self.dyn
        parts = []
        jac_x = []
        jac_u = []
        eq = self._ops.difference(tg.q_ref, q)
        parts.append(tg.wq * eq)
        parts.append(tg.wv * (v - tg.v_ref))
        parts.append(tg.wt * tau)
        if derivatives:
            _, D1 = difference_jacobians(self.engine, tg.q_ref, q)
            Jx = np.zeros((3 * nv, 3 * nv))
            Jx[:nv, :nv] = tg.wq[:, None] * D1
            Jx[nv:2 * nv, nv:2 * nv] = np.diag(tg.wv)
            Jx[2 * nv:, 2 * nv:] = np.diag(tg.wt)
            jac_x.append(Jx)
            jac_u.append(np.zeros((3 * nv, self.nu)))
        if not self.terminal:
            parts.append(tg.ws * (u - tau))
            if derivatives:
                Jx = np.zeros((nv, 3 * nv))
                Jx[:, 2 * nv:] = -np.diag(tg.ws)
                jac_x.append(Jx)
                jac_u.append(np.diag(tg.ws))
            if tg.wg > 0:
                if derivatives:
                    if contact is None:
                        contact = {s: cd.generalized_force_derivatives(q, v) for s, cd in dyn.per_side.items()}
                    taus = {s: c[0] for s, c in contact.items()}
                    dqs = {s: c[1] for s, c in contact.items()}
                    dvs = {s: c[2] for s, c in contact.items()}
                    g = dyn.grf_derivatives(q, taus, dqs, dvs)
                    for s in dyn.sides:
                        F, Fq, Fv = g[s]
                        parts.append(tg.wg * (F - tg.grf_ref[s]))
                        Jx = np.zeros((3, 3 * nv))
                        Jx[:, :nv] = tg.wg * Fq
                        Jx[:, nv:2 * nv] = tg.wg * Fv
                        jac_x.append(Jx)
                        jac_u.append(np.zeros((3, self.nu)))
                else:
                    taus = {s: cd.generalized_forces(q, v) for s, cd in dyn.per_side.items()}
                    F = dyn.grf(q, taus)
                    for s in dyn.sides:
                        parts.append(tg.wg * (F[s] - tg.grf_ref[s]))
        if tg.periodic is not None:
            x0, pq, pv, pt = tg.periodic
            q0, v0, t0 = self.st.split(x0)
            parts += [pq * self._ops.difference(q0, q), pv * (v - v0), pt * (tau - t0)]
            if derivatives:
                _, D1 = difference_jacobians(self.engine, q0, q)
                Jx = np.zeros((3 * nv, 3 * nv))
                Jx[:nv, :nv] = pq[:, None] * D1
                Jx[nv:2 * nv, nv:2 * nv] = np.diag(pv)
                Jx[2 * nv:, 2 * nv:] = np.diag(pt)
                jac_x.append(Jx)
                jac_u.append(np.zeros((3 * nv, self.nu)))
        r = np.concatenate(parts)
        if not derivatives:
            return r
        return r, np.vstack(jac_x), np.vstack(jac_u)

    # ------------------------------------------------------------------ crocoddyl interface
    def calc(self, data, x, u=None):
        """The step ``xnext`` and the cost at ``(x, u)`` (terminal node: ``u`` is None)."""
        try:
            self._calc(data, x, u)
        except Exception as exc:  # recorded, never raised into Crocoddyl (it would abort the process)
            self.error = self.error or exc
            data.cost = 1e30
            data.xnext[:] = x
            data.cache = None

    def calcDiff(self, data, x, u=None):  # noqa: N802
        """``Fx``, ``Fu`` (implicit function theorem) and the Gauss–Newton cost derivatives at ``(x, u)``."""
        try:
            self._calc_diff(data, x, u)
        except Exception as exc:  # recorded, never raised into Crocoddyl (it would abort the process)
            self.error = self.error or exc

    def _calc(self, data, x, u=None):
        q, v, tau = self.st.split(np.asarray(x))
        if self.terminal or u is None:
            r = self.residuals(q, v, tau, None)
            data.cost = 0.5 * float(r @ r)
            data.xnext[:] = x
            data.cache = None
            return
        u = np.asarray(u)
        c = data.cache
        if c is not None and np.array_equal(c[0], x) and np.array_equal(c[1], u):
            # the same input: the same root (the stiff step can have several; keep the one found, never solve it
            # again), and the cost again (its weights may have changed since, e.g. a continuation's next stage)
            r = self.residuals(q, v, tau, u)
            data.cost = 0.5 * float(r @ r) if c[7] and np.all(np.isfinite(c[3])) else 1e30
            return
        guess, jac = self.v_guess, None
        nom = data.nominal
        if nom is not None:  # first-order prediction from the last linearization of this node, and its ∂R/∂v₁
            x_n, u_n, v1_n, Fv_x, Fv_u, jac = nom
            guess = v1_n + Fv_x @ self.st.diff(x_n, np.asarray(x)) + Fv_u @ (u - u_n)
        q1, v1, delta, a0, a1, ok = self.step(q, v, tau, u, guess, jac)
        r = self.residuals(q, v, tau, u)
        data.cost = 0.5 * float(r @ r) if ok and np.all(np.isfinite(v1)) else 1e30
        data.xnext[:] = np.concatenate([q1, v1, u]) if np.all(np.isfinite(v1)) else x
        data.cache = (np.array(x), np.array(u), q1, v1, delta, a0, a1, ok)

    def _calc_diff(self, data, x, u=None):
        x = np.asarray(x)
        q, v, tau = self.st.split(x)
        if self.terminal or u is None:
            r, Rx, _ = self.residuals(q, v, tau, None, derivatives=True)
            data.Lx = Rx.T @ r
            data.Lxx = Rx.T @ Rx
            return
        u = np.asarray(u)
        c = data.cache
        if c is None or not (np.array_equal(c[0], x) and np.array_equal(c[1], u)):
            self._calc(data, x, u)
            c = data.cache
        _, _, q1, v1, delta = c[:5]
        contact = {s: cd.generalized_force_derivatives(q, v) for s, cd in self.dyn.per_side.items()}
        tc = sum(c[0] for c in contact.values())
        tcq = sum(c[1] for c in contact.values())
        tcv = sum(c[2] for c in contact.values())
        if self.dyn.extra is not None:  # a device's generalized force (prediction)
            te, teq, tev = self.dyn.extra.generalized_force_derivatives(q, v)
            tc, tcq, tcv = tc + te, tcq + teq, tcv + tev
        aq, av, minv = self.engine.aba_derivatives(q, v, tau + tc)
        f0 = (aq + minv @ tcq, av + minv @ tcv, minv)
        try:
            data.Fx, data.Fu, jac = self.step_derivatives(q, v, tau, u, q1, v1, delta, f0)
        except np.linalg.LinAlgError:  # a singular step Jacobian (a failed step's state): no linearization
            data.Fx, data.Fu, jac = np.eye(3 * self.nv), np.zeros((3 * self.nv, self.nv)), None
        nv = self.nv
        data.nominal = (x.copy(), u.copy(), v1.copy(), np.array(data.Fx)[nv:2 * nv], np.array(data.Fu)[nv:2 * nv], jac)
        r, Rx, Ru = self.residuals(q, v, tau, u, derivatives=True, contact=contact)
        data.Lx = Rx.T @ r
        data.Lu = Ru.T @ r
        data.Lxx = Rx.T @ Rx
        data.Lxu = Rx.T @ Ru
        data.Luu = Ru.T @ Ru


# ---------------------------------------------------------------------------------------------- problem
@dataclass
class OCPProblem:
    """A built tracking problem: the nodes, their targets, the warm start and the Crocoddyl shooting problem.

    Attributes
    ----------
    engine : Engine
    contact : ContactModel
    time : (N + 1,) ndarray [s]
        Node instants.
    h : float [s]
    reference : ReferenceSamples
        Measured motion at the nodes (``tau``: inverse dynamics *with the contact model*, ``ID − τ_c``).
    grf_ref : dict side -> (N + 1, 3) ndarray [N]
        Measured ground reaction per foot at the nodes.
    body_weight_N : float
    weights : OCPWeights
    options : OCPOptions
    state : TangentState
    models : list of TrapezoidalContactModel
        N running models and the terminal model.
    problem : crocoddyl.ShootingProblem
    xs_init, us_init : lists of ndarray
        Warm start: the measured states with the ID actuation, ``u_k = τ_ID(t_{k+1})``.
    feet : dict side -> (bodies)
    """

    engine: Any
    contact: ContactModel
    time: np.ndarray
    h: float
    reference: ReferenceSamples
    grf_ref: dict
    body_weight_N: float
    weights: OCPWeights
    options: OCPOptions
    state: TangentState
    dynamics: _Dynamics
    models: list
    problem: Any
    xs_init: list
    us_init: list
    feet: dict


def find_gait_cycle(ref: ContactReference, /, *, side: str = "r") -> tuple[float, float]:
    """``(t0, t1)`` [s]: two consecutive foot strikes of ``side`` (vertical GRF rising through ``STANCE_N``).

    The crossing instants are interpolated linearly between frames.

    Raises
    ------
    ConfigError
        Fewer than two strikes of that foot in the trial.
    """
    if side not in ref.force:
        raise ConfigError(f"no measured ground reaction for side {side!r}; the reference has {sorted(ref.force)}")
    up = np.asarray(ref.floor.normal)
    fy = ref.force[side] @ up
    t = ref.time
    strikes = []
    for k in range(1, fy.size):
        if fy[k - 1] <= STANCE_N < fy[k]:
            s = (STANCE_N - fy[k - 1]) / (fy[k] - fy[k - 1])
            strikes.append(float(t[k - 1] + s * (t[k] - t[k - 1])))
    if len(strikes) < 2:
        raise ConfigError(f"{ref.source or 'reference'}: {len(strikes)} foot strike(s) of side {side!r} (vertical GRF "
                          f"rising through {STANCE_N} N); a gait cycle needs two — give the window with t0/t1")
    return strikes[0], strikes[1]


def _effort_units(engine, weights: OCPWeights, bw: float) -> np.ndarray:
    """1 / unit of each actuator (nv,): residuals in ``residual_unit_bw`` BW (BW·m), joint torques in BW·m units."""
    out = np.full(int(engine.nv), 1.0 / (weights.torque_unit_bw_m * bw))
    out[np.asarray(engine.base_indices)] = 1.0 / (weights.residual_unit_bw * bw)
    return out


def _sqrt_weights(engine, weights: OCPWeights, bw: float, h: float, T: float):
    nv = int(engine.nv)
    trans = np.asarray(engine.translational, dtype=bool)
    base = np.asarray(engine.base_indices)
    s = np.sqrt(h / T)
    wq = np.where(trans, np.sqrt(weights.pelvis) / weights.pelvis_unit_m,
                  np.sqrt(weights.joint) / (weights.joint_unit_deg * _DEG)) * s
    wv = np.full(nv, np.sqrt(weights.velocity) / weights.velocity_unit) * s
    units = _effort_units(engine, weights, bw)
    wt = units * np.where(np.isin(np.arange(nv), base), np.sqrt(weights.residual), np.sqrt(weights.torque)) * s
    ws = np.full(nv, np.sqrt(weights.smoothness) / (weights.smoothness_unit_bw_m_s * bw)) * s / h  # (u − τ)/h
    wg = np.sqrt(weights.grf) / (weights.grf_unit_bw * bw) * s
    return wq, wv, wt, ws, wg


def build_tracking_problem(ref: ContactReference, contact: ContactModel, /, *, t0: float | None = None,
                           t1: float | None = None, weights: OCPWeights = OCPWeights(),
                           options: OCPOptions = OCPOptions(), extra_force=None) -> OCPProblem:
    """Build the tracking OCP of the window ``[t0, t1]`` (default: the first gait cycle of the right foot).

    Parameters
    ----------
    ref : ContactReference
        Measured kinematics and ground reactions (:func:`biodyn.dynamics.contact_fit.read_contact_reference`).
    contact : ContactModel
        Foot–ground contact (e.g. fitted by :func:`biodyn.dynamics.contact_fit.fit_contact_model`).
    t0, t1 : float [s], keyword-only
    weights : OCPWeights, keyword-only
    options : OCPOptions, keyword-only
    extra_force : object, keyword-only, optional
        An extra generalized force ``τ_e(q, v)`` acting with the contact (a device, :mod:`biodyn.simulation.orthosis`):
        ``generalized_forces(q, v)`` (nv,) [N, N·m] and ``generalized_force_derivatives(q, v)`` ``(τ_e, ∂τ_e/∂q,
        ∂τ_e/∂v)``. It enters the dynamics, their derivatives and the reference actuation (``ID − τ_c − τ_e``).

    Returns
    -------
    OCPProblem
    """
    engine: Any = ref.engine
    if t0 is None or t1 is None:
        c0, c1 = find_gait_cycle(ref)
        t0 = c0 if t0 is None else t0
        t1 = c1 if t1 is None else t1
    lo, hi = float(ref.time[0]), float(ref.time[-1])
    if not (lo <= t0 < t1 <= hi):
        raise ConfigError(f"OCP window [{t0}, {t1}] s must lie inside the reference [{lo}, {hi}] s with t0 < t1")
    if not options.dt > 0:
        raise ConfigError(f"OCPOptions.dt must be > 0 s; got {options.dt}")
    T = float(t1 - t0)
    N = max(2, int(round(T / options.dt)))
    h = T / N
    time = t0 + h * np.arange(N + 1)
    spline = fit_tracking_reference(engine, ref.time, ref.q)
    smp = spline.sample(time)
    if options.passive is not None:  # the passive joint elements act with the contact (and a device)
        passive = options.passive.on(engine, smp.q)
        extra_force = passive if extra_force is None else _SumOfForces(passive, extra_force)
    dyn = _Dynamics(engine, contact, ref.feet, extra=extra_force)
    tau_c = np.array([dyn.all.generalized_forces(q, v) for q, v in zip(smp.q, smp.v)])
    smp = ReferenceSamples(time=smp.time, q=smp.q, v=smp.v, a=smp.a, tau=smp.tau - tau_c)
    grf_ref = {s: np.column_stack([np.interp(time, ref.time, ref.force[s][:, i]) for i in range(3)])
               for s in ref.feet}
    bw = float(ref.body_weight_N)
    wq, wv, wt, ws, wg = _sqrt_weights(engine, weights, bw, h, T)
    state = TangentState(engine)
    models = []
    for k in range(N):
        tg = _NodeTarget(smp.q[k], smp.v[k], {s: grf_ref[s][k] for s in ref.feet}, wq, wv, wt, ws, wg,
                         v_ref_next=smp.v[k + 1])
        models.append(TrapezoidalContactModel(state, dyn, tg, h, options))
    wterm = np.sqrt(weights.terminal)
    x0 = np.concatenate([smp.q[0], smp.v[0], smp.tau[0]])
    periodic = None
    if weights.periodic > 0:  # one terminal term, in the units of the running terms (without their h/T weight)
        sp = np.sqrt(weights.periodic)
        trans = np.asarray(engine.translational, dtype=bool)
        pq = np.where(trans, sp / weights.pelvis_unit_m, sp / (weights.joint_unit_deg * _DEG))
        up = np.abs(np.asarray(ref.floor.normal))
        base = np.asarray(engine.base_indices)
        for i in range(3):  # the pelvis translation along the floor is not periodic (overground walking progresses)
            if up[i] < 0.5:
                pq[base[i]] = 0.0
        periodic = (x0, pq, np.full(engine.nv, sp / weights.velocity_unit), sp * _effort_units(engine, weights, bw))
    tg = _NodeTarget(smp.q[N], smp.v[N], {s: grf_ref[s][N] for s in ref.feet}, wq * wterm, wv * wterm,
                     wt * wterm, ws, 0.0, periodic)
    models.append(TrapezoidalContactModel(state, dyn, tg, None, options))
    if options.torque_bounds:
        names = list(engine.coordinate_names)
        for name, (lb, ub) in options.torque_bounds.items():
            if name not in names:
                raise ConfigError(f"torque bound on unknown coordinate {name!r}; coordinates: {names}")
        lb_v = np.full(engine.nv, -np.inf)
        ub_v = np.full(engine.nv, np.inf)
        for name, (lb, ub) in options.torque_bounds.items():
            lb_v[names.index(name)], ub_v[names.index(name)] = float(lb), float(ub)
        lb_v[~np.isfinite(lb_v)] = -1e12
        ub_v[~np.isfinite(ub_v)] = 1e12
        for m in models[:-1]:
            m.u_lb, m.u_ub = lb_v, ub_v
        x0 = x0.copy()
        x0[engine.nq + engine.nv:] = np.clip(x0[engine.nq + engine.nv:], lb_v, ub_v)
    problem = crocoddyl.ShootingProblem(x0, models[:-1], models[-1])
    xs = [np.concatenate([smp.q[k], smp.v[k], smp.tau[k]]) for k in range(N + 1)]
    xs[0] = x0
    us = [smp.tau[k + 1].copy() for k in range(N)]
    if options.torque_bounds:
        us = [np.clip(u, models[0].u_lb, models[0].u_ub) for u in us]
        xs = [np.concatenate([x[:engine.nq + engine.nv], np.clip(x[engine.nq + engine.nv:], models[0].u_lb,
                                                                 models[0].u_ub)]) for x in xs]
    return OCPProblem(engine, contact, time, h, smp, grf_ref, bw, weights, options, state, dyn, models, problem, xs,
                      us, dict(ref.feet))


@contextlib.contextmanager
def _single_threaded_blas():
    """Run numpy's OpenBLAS and the OpenMP runtime on one thread inside the block (restored after).

    The step's matrices are small (nv = 57, ndx = 171): threads cost more than they save — measured on the shared
    2-core machine, Crocoddyl's backward pass took 104 ms per node with 2 OpenMP threads and 6 ms with one. A no-op
    for a library that is not found.
    """
    lib = get = put = None
    try:
        for path in glob.glob(os.path.join(os.path.dirname(np.__file__), os.pardir, "numpy.libs", "*openblas*")):
            lib = ctypes.CDLL(path)
            for suffix in ("64_", ""):
                get = getattr(lib, f"scipy_openblas_get_num_threads{suffix}", None)
                put = getattr(lib, f"scipy_openblas_set_num_threads{suffix}", None)
                if get is not None and put is not None:
                    break
            if get is not None and put is not None:
                break
    except OSError:
        get = put = None
    try:  # Crocoddyl's and Pinocchio's OpenMP (GNU): its threads spin against the other processes on 2 cores
        gomp = ctypes.CDLL("libgomp.so.1")
        n_omp = int(gomp.omp_get_max_threads())
        gomp.omp_set_num_threads(1)
    except (OSError, AttributeError):
        gomp = None
    n = None
    if get is not None and put is not None:
        n = int(get())
        put(1)
    try:
        yield
    finally:
        if n is not None and put is not None:
            put(n)
        if gomp is not None:
            gomp.omp_set_num_threads(n_omp)


def rollout_warm_start(pb: OCPProblem, /, *, gain: float = 0.5) -> tuple[list, list]:
    """A dynamically feasible warm start from the inverse dynamics *of the transcription's step*.

    Node by node from ``x_0``: the end velocity is the measured one corrected towards the measured configuration,
    ``v₁ = v_ref,k+1 + (2 g / h) difference(q̂, q_ref,k+1)`` with ``q̂ = integrate(q_k, h/2 (v_k + v_ref,k+1))``
    (the position error shrinks by the factor ``1 − g`` per step), ``q₁ = integrate(q_k, h/2 (v_k + v₁))``; the
    end acceleration the trapezoidal rule needs is ``a₁ = 2 (v₁ − v_k)/h − a_k`` and the actuation that produces
    it is the inverse dynamics with the contact model, ``u_k = ID(q₁, v₁, a₁) − τ_c(q₁, v₁)`` (pelvis residuals
    included). Every step of the result solves the transcription exactly: FDDP starts without gaps (each node's
    first Newton guess is set to the rollout's ``v₁``, :attr:`TrapezoidalContactModel.v_guess`).

    Parameters
    ----------
    pb : OCPProblem
    gain : float, keyword-only
        ``g`` in (0, 1].

    Returns
    -------
    xs, us : lists of ndarray
    """
    if not 0 < gain <= 1:
        raise ConfigError(f"gain must be in (0, 1]; got {gain}")
    eng = pb.engine
    ops = eng.ops()
    ref = pb.reference
    h = pb.h
    hh = 0.5 * h
    xs = [np.array(pb.problem.x0)]
    us: list = []
    with _single_threaded_blas():
        q, v, tau = (np.array(z) for z in pb.state.split(xs[0]))
        a = pb.dynamics.all.forward_dynamics(q, v, tau)
        for k in range(len(pb.models) - 1):
            q_hat = ops.integrate(q, hh * (v + ref.v[k + 1]))
            v1 = ref.v[k + 1] + (gain / hh) * ops.difference(q_hat, ref.q[k + 1])
            q1 = ops.integrate(q, hh * (v + v1))
            a1 = 2.0 * (v1 - v) / h - a
            u = eng.inverse_dynamics(q1, v1, a1) - pb.dynamics.all.generalized_forces(q1, v1)
            m = pb.models[k]
            if pb.options.torque_bounds:
                # a bounded actuator is clipped: where the bound is active the warm start is no longer a solution
                # of the step (a gap FDDP closes); the measured motion stays the state guess
                u = np.clip(u, m.u_lb, m.u_ub)
            us.append(u)
            xs.append(np.concatenate([q1, v1, u]))
            m.v_guess = v1.copy()
            q, v, a = q1, v1, a1
    return xs, us


# ---------------------------------------------------------------------------------------------- solution
@dataclass(frozen=True)
class OCPSolution(Result):
    """The optimal trajectory at the nodes.

    Attributes
    ----------
    time : (N + 1,) ndarray [s]
    q : (N + 1, nq) ndarray
    v, a, tau : (N + 1, nv) ndarray
        Velocity, acceleration ``f(q, v, τ)`` and actuation [N, N·m] (pelvis residuals first).
    grf : dict side -> (N + 1, 3) ndarray [N]
        Contact force on each foot, ground axes.
    iterations : int
    solve_time_s : float
    converged : bool
        FDDP's stopping test met (else the iteration limit was reached).
    history : list of dict
        Per iteration: ``iter``, ``cost``, ``ffeas`` (max gap), ``step``, ``time_s``.
    problem : OCPProblem
    feedback_gains : (N, nv, 3 nv) ndarray or None
        FDDP's feedback gains at the trajectory (the optimal policy ``u_k = τ*_{k+1} − K_k (x_k ⊖ x*_k)``,
        :func:`replay_policy`); ``None`` unless the solve was asked for them.
    """

    time: np.ndarray = field(default_factory=lambda: np.zeros(0))
    q: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    v: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    a: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    tau: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    grf: dict = field(default_factory=dict)
    iterations: int = 0
    solve_time_s: float = 0.0
    converged: bool = False
    history: list = field(default_factory=list)
    problem: Any = None
    #: ``(N, nv, 3 nv)`` FDDP's feedback gains ``K_k`` at the returned trajectory (:func:`policy_gains`); ``None``
    #: when not computed (``solve_tracking_problem(feedback_gains=False)``, a solution read back from arrays)
    feedback_gains: np.ndarray | None = None


class _Progress(crocoddyl.CallbackAbstract):
    def __init__(self, report, t0, history):
        crocoddyl.CallbackAbstract.__init__(self)
        self.report, self.t0, self.history = report, t0, history

    def __call__(self, solver):
        row = {"iter": int(solver.iter), "cost": float(solver.cost), "ffeas": float(solver.ffeas),
               "step": float(solver.stepLength), "stop": float(solver.stop), "reg": float(solver.preg),
               "time_s": _time.perf_counter() - self.t0}
        self.history.append(row)
        if self.report is not None:
            self.report(row)


def solve_tracking_problem(pb: OCPProblem, /, *, progress=None, xs_init=None, us_init=None,
                           feedback_gains: bool = False) -> OCPSolution:
    """Solve ``pb`` with FDDP (BoxFDDP when torque bounds are set), warm-started from its ID solution.

    Parameters
    ----------
    pb : OCPProblem
    progress : callable, optional
        ``progress(row)`` after every iteration, ``row`` a dict ``iter, cost, ffeas, step, time_s``.
    xs_init, us_init : lists of ndarray, optional
        Another warm start (default ``pb.xs_init``, ``pb.us_init``).
    feedback_gains : bool, keyword-only
        Also store FDDP's feedback gains at the returned trajectory (``OCPSolution.feedback_gains``, one more
        linearization and backward pass; :func:`policy_gains` computes them later otherwise).

    Returns
    -------
    OCPSolution
    """
    bounded = bool(pb.options.torque_bounds)
    solver = crocoddyl.SolverBoxFDDP(pb.problem) if bounded else crocoddyl.SolverFDDP(pb.problem)
    solver.th_stop = pb.options.th_stop
    reg = TRACKING_SOLVER["reg_init"] if pb.options.reg_init is None else float(pb.options.reg_init)
    inc = pb.options.th_step_inc
    solver.th_stepInc = TRACKING_SOLVER["th_step_inc"] if inc is None else float(inc)
    history: list = []
    t0 = _time.perf_counter()
    c0 = _time.process_time()
    solver.setCallbacks([_Progress(progress, t0, history)])
    xs = list(pb.xs_init if xs_init is None else xs_init)
    us = list(pb.us_init if us_init is None else us_init)
    with _single_threaded_blas():
        converged = bool(solver.solve(xs, us, int(pb.options.max_iter), False, reg))
    wall = _time.perf_counter() - t0
    cpu = _time.process_time() - c0
    failed = [(k, m.error) for k, m in enumerate(pb.models) if m.error is not None]
    if failed:
        k, exc = failed[0]
        raise SimulationDivergedError(f"optimal control: node {k} of {len(pb.models)} raised "
                                      f"{type(exc).__name__}: {exc} during the solve ({len(failed)} node(s) failed); "
                                      "the problem is not solved — try a finer --dt or a closer warm start") from exc
    nq, nv = pb.engine.nq, pb.engine.nv
    gains = None
    if feedback_gains:
        with _single_threaded_blas():  # at the returned (xs, us): the solver's last backward pass was a step before
            solver.computeDirection(True)
        gains = np.array(solver.K, dtype=float)
    X = np.array(solver.xs)
    Q, V, TAU = X[:, :nq], X[:, nq:nq + nv], X[:, nq + nv:]
    dyn = pb.dynamics
    A = np.array([dyn.all.forward_dynamics(q, v, t) for q, v, t in zip(Q, V, TAU)])
    grf = _grf_along(dyn, Q, V)
    newton_fail = sum(m.newton_failures for m in pb.models)
    msg = (f"FDDP {'converged' if converged else 'stopped at the iteration limit'} after {solver.iter} iterations "
           f"in {wall:.1f} s; cost {solver.cost:.4g}, max gap {solver.ffeas:.2e}")
    return OCPSolution(success=bool(np.all(np.isfinite(X))), message=msg,
                       diagnostics={"cost": float(solver.cost), "ffeas": float(solver.ffeas),
                                    "newton_failures": int(newton_fail), "nodes": len(pb.models) - 1,
                                    "solve_cpu_s": float(cpu),
                                    "dt_s": float(pb.h)},
                       time=pb.time.copy(), q=Q, v=V, a=A, tau=TAU, grf=grf, iterations=int(solver.iter),
                       solve_time_s=wall, converged=converged, history=history, problem=pb, feedback_gains=gains)


def _grf_along(dyn: _Dynamics, Q, V) -> dict:
    out = {s: np.empty((len(Q), 3)) for s in dyn.sides}
    for k, (q, v) in enumerate(zip(Q, V)):
        F = dyn.grf(q, {s: cd.generalized_forces(q, v) for s, cd in dyn.per_side.items()})
        for s in dyn.sides:
            out[s][k] = F[s]
    return out


def dynamics_defect(pb: OCPProblem, Q, V, TAU, /) -> np.ndarray:
    """Residual of the transcription per interval (N,).

    ``max`` over the coordinates of ``|q_{k+1} ⊖ integrate(q_k, h/2 (v_k + v_{k+1}))|`` [rad, m] and
    ``|v_{k+1} − v_k − h/2 (f(x_k) + f(x_{k+1}))|`` [rad/s, m/s].

    Evaluated on the trajectory itself (not by re-solving the implicit step, which with stiff contact can have more
    than one root for large steps).
    """
    ops = pb.engine.ops()
    f = [pb.dynamics.all.forward_dynamics(q, v, t) for q, v, t in zip(Q, V, TAU)]
    h = pb.h
    out = np.empty(len(Q) - 1)
    for k in range(len(Q) - 1):
        eq = ops.difference(ops.integrate(Q[k], 0.5 * h * (V[k] + V[k + 1])), Q[k + 1])
        ev = V[k + 1] - V[k] - 0.5 * h * (f[k] + f[k + 1])
        out[k] = max(float(np.abs(eq).max()), float(np.abs(ev).max()))
    return out


def compute_ocp_metrics(sol: OCPSolution, /) -> dict:
    """Tracking, ground reaction, residual and defect figures of a solution (the issue's ``ocp.*`` keys).

    Returns
    -------
    dict
        ``tracking_rms_deg`` (per joint: RMS over the nodes of the rotation angle of ``difference(q_ref, q)`` on
        its coordinates), ``tracking_rms_deg_max``, ``pelvis_rms_m`` (RMS distance of the root origin),
        ``grf_rms_pct_bw.{x,y,z}`` (both feet summed, vs measured), ``grf_rms_pct_bw_per_foot``,
        ``residual_force_rms_pct_bw`` (RMS of ``|F_res|``), ``residual_moment_rms_Nm``, ``dynamics_defect_max``,
        ``solve_time_s`` (wall clock), ``solve_cpu_s`` (CPU time of the process: the figure that does not depend on
        the other load of the machine), ``iterations``.
    """
    pb = sol.problem
    eng = pb.engine
    ops = eng.ops()
    ref = pb.reference
    E = np.array([ops.difference(a, b) for a, b in zip(ref.q, sol.q)])
    trans = np.asarray(eng.translational, bool)
    per_joint = {}
    for name, sl in eng.joint_groups.items():
        idx = np.arange(eng.nv)[sl]
        rot = idx[~trans[idx]]
        if rot.size:
            ang = np.linalg.norm(E[:, rot], axis=1)
            per_joint[name] = float(np.sqrt(np.mean(ang**2)) / _DEG)
    root = pb.dynamics.root
    p_ref = np.array([eng.body_placement(q, root)[1] for q in ref.q])
    p_sol = np.array([eng.body_placement(q, root)[1] for q in sol.q])
    pelvis = float(np.sqrt(np.mean(np.sum((p_sol - p_ref) ** 2, axis=1))))
    bw = pb.body_weight_N
    tot_m = np.sum([sol.grf[s] for s in pb.feet], axis=0)
    tot_r = np.sum([pb.grf_ref[s] for s in pb.feet], axis=0)
    grf = {ax: float(np.sqrt(np.mean((tot_m[:, i] - tot_r[:, i]) ** 2)) / bw * 100) for i, ax in enumerate("xyz")}
    per_foot = {s: {ax: float(np.sqrt(np.mean((sol.grf[s][:, i] - pb.grf_ref[s][:, i]) ** 2)) / bw * 100)
                    for i, ax in enumerate("xyz")} for s in pb.feet}
    base = np.asarray(eng.base_indices)
    fres = np.linalg.norm(sol.tau[:, base[:3]], axis=1)
    mres = np.linalg.norm(sol.tau[:, base[3:]], axis=1)
    defect = dynamics_defect(pb, sol.q, sol.v, sol.tau)
    return {"solve_time_s": sol.solve_time_s, "solve_cpu_s": sol.diagnostics.get("solve_cpu_s"),
            "iterations": sol.iterations, "converged": sol.converged,
            "nodes": len(pb.models) - 1, "dt_s": pb.h, "cycle_s": [float(pb.time[0]), float(pb.time[-1])],
            "tracking_rms_deg": per_joint, "tracking_rms_deg_max": max(per_joint.values()),
            "tracking_rms_deg_worst_joint": max(per_joint, key=lambda j: per_joint[j]),
            "pelvis_rms_m": pelvis, "grf_rms_pct_bw": grf, "grf_rms_pct_bw_per_foot": per_foot,
            "residual_force_rms_pct_bw": float(np.sqrt(np.mean(fres**2)) / bw * 100),
            "residual_moment_rms_Nm": float(np.sqrt(np.mean(mres**2))),
            "dynamics_defect_max": float(defect.max())}


# ---------------------------------------------------------------------------------------------- re-simulation
@dataclass(frozen=True)
class ContactOpenLoopDrive:
    """Replay of an actuation with the contact model acting: ``a = FD(q, v, τ_ref(t) + τ_c(q, v))``.

    For :func:`biodyn.simulation.integrators.simulate`. The recorded ``tau`` is the total generalized force
    ``τ_ref + τ_c`` [N, N·m]. The Newton Jacobian sees the contact as a state feedback: ``rhs.gains`` returns
    ``(−∂τ_c/∂q, −∂τ_c/∂v)`` at the last state the right-hand side was evaluated at.

    Parameters
    ----------
    contact : ContactDynamics
    """

    contact: ContactDynamics
    name: str = "open-loop+contact"

    def make_rhs(self, ops, ref, /):
        """``rhs(k, q, v) -> (a, tau, e)`` on the grid of ``ref`` (a :class:`ReferenceSamples`)."""
        fd, diff, Q, T = ops.fd, ops.difference, ref.q, ref.tau
        cd = self.contact
        last = {}

        def rhs(k, q, v):
            tau = T[k] + cd.generalized_forces(q, v)
            last["qv"] = (q, v)
            return fd(q, v, tau), tau, diff(q, Q[k])

        def gains(k):
            q, v = last["qv"]
            _, dq, dv = cd.generalized_force_derivatives(q, v)
            return -dq, -dv

        rhs.gains = gains
        return rhs


def resimulate(sol: OCPSolution, /, *, substeps: int = 1, newton: NewtonOptions = NewtonOptions(tol=1e-12)):
    """Integrate the optimal actuation forward with biodyn's implicit trapezoidal rule and compare.

    Parameters
    ----------
    sol : OCPSolution
    substeps : int, keyword-only
        Steps per OCP interval (1: the OCP's own grid, where the transcription is the integrator's step; more: a
        finer grid with the actuation interpolated linearly, whose difference is the transcription's integration
        error grown through the open-loop motion).
    newton : NewtonOptions, keyword-only

    Returns
    -------
    dict
        ``max_error_rad`` (rotational coordinates of ``difference(q_ocp, q_sim)`` at the nodes, NaN unless the
        simulation completed the cycle), ``max_error_m`` (translations), ``completed``, ``reached_s``,
        ``stopped_at`` (the integrator's message when it stopped), ``max_error_rad_reached_span``,
        ``newton_failures``, ``simulation`` (the :class:`SimulationResult`).
    """
    pb = sol.problem
    eng = pb.engine
    ops = eng.ops()
    n = int(substeps)
    if n < 1:
        raise ConfigError(f"substeps must be >= 1; got {substeps}")
    N = len(sol.time) - 1
    h = pb.h / n
    t = pb.time[0] + h * np.arange(N * n + 1)
    if n == 1:
        Q, V, TAU = sol.q, sol.v, sol.tau
    else:
        s = (np.arange(N * n + 1) % n) / n
        k = np.minimum(np.arange(N * n + 1) // n, N - 1)
        s[-1] = 1.0
        TAU = sol.tau[k] * (1 - s)[:, None] + sol.tau[k + 1] * s[:, None]
        V = sol.v[k] * (1 - s)[:, None] + sol.v[k + 1] * s[:, None]
        Q = np.array([ops.integrate(sol.q[kk], ss * ops.difference(sol.q[kk], sol.q[kk + 1])) for kk, ss in zip(k, s)])
    samples = ReferenceSamples(time=t, q=Q, v=V, a=np.zeros_like(V), tau=TAU)
    try:
        sim = simulate(eng, samples, ContactOpenLoopDrive(pb.dynamics.all), method="trapezoidal", dt=h,
                       q0=sol.q[0], v0=sol.v[0], newton=newton)
    except (np.linalg.LinAlgError, DataGapError) as exc:  # the integrator's Newton met a singular or non-finite state
        nan = float("nan")
        return {"completed": False, "reached_s": nan, "stopped_at": f"{type(exc).__name__}: {exc}",
                "max_error_rad": nan, "max_error_m": nan, "max_error_rad_reached_span": nan, "newton_failures": -1,
                "substeps": n, "dt_s": h, "simulation": None}
    K = min(len(sim.time), N * n + 1)
    idx = np.arange(0, K, n)
    E = np.array([ops.difference(sol.q[i // n], sim.q[i]) for i in idx])
    trans = np.asarray(eng.translational, dtype=bool)
    done = bool(sim.completed)
    return {"completed": done, "reached_s": float(sim.time[-1]) if len(sim.time) else float(pb.time[0]),
            "stopped_at": None if done else sim.message,
            # over the whole cycle only when the simulation completed (else NaN: a partial span says nothing)
            "max_error_rad": float(np.abs(E[:, ~trans]).max()) if done else float("nan"),
            "max_error_m": float(np.abs(E[:, trans]).max()) if done else float("nan"),
            "max_error_rad_reached_span": float(np.abs(E[:, ~trans]).max()),
            "newton_failures": int(sim.diagnostics.get("newton_failures", 0)),
            "substeps": n, "dt_s": h, "simulation": sim}


def policy_gains(sol: OCPSolution, /) -> np.ndarray:
    """FDDP's feedback gains ``K_k`` at the trajectory of ``sol``: one backward pass of the solver there.

    ``sol.feedback_gains`` when present (:func:`solve_tracking_problem` stores them); else the problem's solver
    (BoxFDDP with torque bounds, else FDDP) is set on ``x_k = (q_k, v_k, τ_k)``, ``u_k = τ_{k+1}`` and one
    ``computeDirection`` (``calcDiff`` + backward pass) is run. Crocoddyl's policy is
    ``u_k = u*_k − k_k − K_k (x_k ⊖ x*_k)`` (its forward pass); at an optimum the feed-forward ``k_k`` vanishes.

    Returns
    -------
    (N, nv, 3 nv) ndarray
        ``K_k = Quu⁻¹ Qux`` [N·m per unit of the state's tangent coordinates: rad, m, rad/s, m/s, N·m].
    """
    if sol.feedback_gains is not None:
        return np.asarray(sol.feedback_gains, dtype=float)
    pb = sol.problem
    solver = crocoddyl.SolverBoxFDDP(pb.problem) if pb.options.torque_bounds else crocoddyl.SolverFDDP(pb.problem)
    xs = [np.concatenate([q, v, t]) for q, v, t in zip(sol.q, sol.v, sol.tau)]
    us = [np.array(t) for t in sol.tau[1:]]
    with _single_threaded_blas():
        solver.setCandidate(xs, us, False)
        solver.computeDirection(True)
    failed = [(k, m.error) for k, m in enumerate(pb.models) if m.error is not None]
    if failed:
        k, exc = failed[0]
        raise SimulationDivergedError(f"feedback gains: node {k} raised {type(exc).__name__}: {exc} in the backward "
                                      "pass's linearization; the solution is not one of this problem — pass the "
                                      "problem it was solved on") from exc
    return np.array(solver.K, dtype=float)


def replay_policy(sol: OCPSolution, /, *, substeps: int = 1, newton: NewtonOptions = NewtonOptions(tol=1e-12),
                  gains: np.ndarray | None = None, q0: np.ndarray | None = None,
                  v0: np.ndarray | None = None) -> dict:
    """Integrate the optimal *policy* forward with biodyn's implicit trapezoidal rule and compare with the optimum.

    The policy is the optimal actuation plus FDDP's feedback on the state's departure from the optimum,

        ``τ_{k+1} = u_k = τ*_{k+1} − K_k (x_k ⊖ x*_k)``,  ``x_k = (q_k, v_k, τ_k)``

    (Crocoddyl's convention, :func:`policy_gains`), and each interval ``[t_k, t_{k+1}]`` is integrated by
    :func:`~biodyn.simulation.integrators.simulate` (trapezoidal, the contact and any passive joint element acting,
    the actuation linear in time from ``τ_k`` to ``u_k``: the step of :func:`resimulate`) from the state the
    replay reached at ``t_k``. On the optimum the feedback term vanishes, so the replay is the trajectory's own
    re-simulation; unlike the open-loop one (:func:`resimulate`), whose motion amplifies a perturbation over a
    gait cycle by up to ``exp(open_loop_growth(sol)["ln_growth_max"])`` (≈ e⁵⁹ on the 18-segment gait optimum,
    beyond what double precision can follow), the closed loop amplifies the steps' Newton and round-off errors only
    by ``exp(open_loop_growth(sol, gains=K)["ln_growth_max"])`` (maps ``Fx − Fu K``), and the applied actuation
    departs from ``τ*`` only by ``K δx``. The policy is linear in ``δx``: far from the optimum (or across a fold of
    the stiff contact step, where the implicit step has several roots) it is no longer the optimal one.

    Parameters
    ----------
    sol : OCPSolution
    substeps : int, keyword-only
        Integrator steps per OCP interval; the feedback is computed once per interval, at its start ``t_k`` (the
        OCP's sampling of the control), and the actuation interpolated linearly inside it.
    newton : NewtonOptions, keyword-only
    gains : (N, nv, 3 nv) ndarray, keyword-only, optional
        Default :func:`policy_gains`.
    q0, v0 : ndarray, keyword-only, optional
        Initial state (default the optimum's ``q_0``, ``v_0``; ``τ_0`` is the optimum's).

    Returns
    -------
    dict
        As :func:`resimulate` (``max_error_rad``, ``max_error_m`` at the nodes, NaN unless completed;
        ``completed``, ``reached_s``, ``stopped_at``, ``max_error_rad_reached_span``, ``newton_failures``,
        ``substeps``, ``dt_s``), plus ``kind``, ``max_torque_deviation`` ``max |τ − τ*|`` over the nodes and
        coordinates [N, N·m], ``max_torque_deviation_rel`` (over ``max |τ*|``), ``max_joint_torque_deviation_Nm``
        and ``_rel`` (joint coordinates only, NaN without joints), ``q``, ``v``, ``tau`` the replayed nodes
        ``(M, nq)``, ``(M, nv)``, ``(M, nv)`` (``M − 1`` intervals completed).
    """
    pb = sol.problem
    eng = pb.engine
    ops = eng.ops()
    n = int(substeps)
    if n < 1:
        raise ConfigError(f"substeps must be >= 1; got {substeps}")
    N = len(sol.time) - 1
    K = policy_gains(sol) if gains is None else np.asarray(gains, dtype=float)
    if K.shape != (N, eng.nv, 3 * eng.nv):
        raise ShapeError(f"gains must be (N, nv, 3 nv) = ({N}, {eng.nv}, {3 * eng.nv}); got {K.shape}")
    h = pb.h / n
    s = np.arange(n + 1) / n
    drive = ContactOpenLoopDrive(pb.dynamics.all)
    q = np.array(sol.q[0] if q0 is None else q0, dtype=float)
    v = np.array(sol.v[0] if v0 is None else v0, dtype=float)
    tau = np.array(sol.tau[0], dtype=float)
    Qs, Vs, Ts = [q], [v], [tau]
    stopped, failures = None, 0
    for k in range(N):
        x = np.concatenate([q, v, tau])
        x_opt = np.concatenate([sol.q[k], sol.v[k], sol.tau[k]])
        u = sol.tau[k + 1] - K[k] @ pb.state.diff(x_opt, x)
        dq = ops.difference(sol.q[k], sol.q[k + 1])
        Qk = np.array([ops.integrate(sol.q[k], si * dq) for si in s])
        Vk = sol.v[k][None, :] * (1 - s)[:, None] + sol.v[k + 1][None, :] * s[:, None]
        Tk = tau[None, :] * (1 - s)[:, None] + u[None, :] * s[:, None]
        samples = ReferenceSamples(time=pb.time[k] + h * np.arange(n + 1), q=Qk, v=Vk, a=np.zeros_like(Vk), tau=Tk)
        try:
            sim = simulate(eng, samples, drive, method="trapezoidal", dt=h, q0=q, v0=v, newton=newton)
        except (np.linalg.LinAlgError, DataGapError) as exc:  # Newton met a singular or non-finite state
            stopped = f"interval {k}: {type(exc).__name__}: {exc}"
            break
        failures += int(sim.diagnostics.get("newton_failures", 0))
        if not sim.completed:
            stopped = f"interval {k}: {sim.message}"
            break
        q, v, tau = np.array(sim.q[-1]), np.array(sim.v[-1]), u
        Qs.append(q)
        Vs.append(v)
        Ts.append(tau)
    M = len(Qs)
    done = stopped is None
    E = np.array([ops.difference(sol.q[i], Qs[i]) for i in range(M)])
    dT = np.abs(np.array(Ts) - sol.tau[:M])
    trans = np.asarray(eng.translational, dtype=bool)
    joints = np.ones(eng.nv, dtype=bool)
    if eng.base_indices is not None:
        joints[np.asarray(eng.base_indices)] = False
    peak = float(np.abs(sol.tau).max())
    nan = float("nan")
    dev = float(dT.max())
    jdev = float(dT[:, joints].max()) if joints.any() else nan
    jpeak = float(np.abs(sol.tau[:, joints]).max()) if joints.any() else nan
    kind = ("optimal policy (feedforward torques + FDDP feedback gains)" if K.any() else
            "open loop (feedforward torques only: zero gains)")
    return {"kind": kind, "completed": done,
            "reached_s": float(pb.time[M - 1]), "stopped_at": stopped,
            "max_error_rad": float(np.abs(E[:, ~trans]).max()) if done else nan,
            "max_error_m": float(np.abs(E[:, trans]).max()) if done else nan,
            "max_error_rad_reached_span": float(np.abs(E[:, ~trans]).max()),
            "max_torque_deviation": dev, "max_torque_deviation_rel": dev / peak if peak > 0 else nan,
            "max_joint_torque_deviation_Nm": jdev,
            "max_joint_torque_deviation_rel": jdev / jpeak if jpeak > 0 else nan,
            "newton_failures": failures, "substeps": n, "dt_s": h,
            "q": np.array(Qs), "v": np.array(Vs), "tau": np.array(Ts)}


def open_loop_growth(sol: OCPSolution, /, *, gains: np.ndarray | None = None) -> dict:
    """How the open-loop motion along the optimum amplifies a perturbation of the state (the re-simulation's limit).

    With the actuation held at the optimum, a perturbation ``δx_k = (δq_k, δv_k)`` at node ``k`` reaches the end of
    the cycle as ``Φ_{N−1} ⋯ Φ_k δx_k``, ``Φ_k = ∂(q_{k+1}, v_{k+1})/∂(q_k, v_k)`` the ``(q, v)`` block of the
    step's Jacobian ``Fx`` (implicit function theorem, :meth:`TrapezoidalContactModel.step_derivatives`). An
    open-loop re-simulation whose steps are solved to a tolerance ``ε`` departs from the optimum by up to about
    ``ε exp(ln_growth_max)``. The continuous-time rates are the eigenvalues of ``[[0, I], [∂f/∂q, ∂f/∂v]]`` at
    each node (``f`` the forward dynamics with the contact and any extra force).

    With ``gains`` the maps are the closed loop's of the policy ``u_k = u*_k − K_k δx_k`` (:func:`replay_policy`),
    ``Φ_k = Fx_k − Fu_k K_k`` on the whole state ``(δq, δv, δτ)`` (3 nv): the growth :func:`replay_policy`'s
    departure from the optimum meets. The continuous-time rates stay the open-loop motion's.

    Parameters
    ----------
    sol : OCPSolution
    gains : (N, nv, 3 nv) ndarray, keyword-only, optional
        The policy's ``K_k`` (:func:`policy_gains`); default none (open loop).

    Returns
    -------
    dict
        ``loop`` (``"open"`` or ``"closed (optimal policy)"``); ``ln_growth_from_node`` (N,)
        ``ln ‖Φ_{N−1} ⋯ Φ_k‖₂`` [1]; ``ln_growth_max`` its maximum;
        ``ln_spectral_radius_sum`` ``Σ_k ln ρ(Φ_k)``; ``rate_max_per_s`` (N,) the largest real part of the
        continuous-time eigenvalues per node [1/s]; ``rate_max_coordinate`` (N,) the coordinate with the largest
        displacement in that mode; ``fastest_rate_per_s``, ``fastest_node``, ``fastest_coordinate``;
        ``mean_rate_per_s`` (the mean over the nodes of ``rate_max_per_s``).
    """
    pb = sol.problem
    nv = int(pb.engine.nv)
    names = list(pb.engine.coordinate_names)
    Q, V, TAU = sol.q, sol.v, sol.tau
    N = len(Q) - 1
    if gains is not None and np.shape(gains) != (N, nv, 3 * nv):
        raise ShapeError(f"gains must be (N, nv, 3 nv) = ({N}, {nv}, {3 * nv}); got {np.shape(gains)}")
    phis, rates, coords = [], np.empty(N), []
    with _single_threaded_blas():
        for k in range(N):
            delta = 0.5 * pb.h * (V[k] + V[k + 1])
            Fx, Fu, _ = pb.models[k].step_derivatives(Q[k], V[k], TAU[k], TAU[k + 1], Q[k + 1], V[k + 1], delta)
            phis.append(Fx[:2 * nv, :2 * nv] if gains is None else Fx - Fu @ np.asarray(gains[k], dtype=float))
            _, fq, fv, _ = pb.dynamics.all.forward_dynamics_derivatives(Q[k], V[k], TAU[k])
            lam, vec = np.linalg.eig(np.block([[np.zeros((nv, nv)), np.eye(nv)], [fq, fv]]))
            i = int(np.argmax(lam.real))
            rates[k] = float(lam[i].real)
            coords.append(names[int(np.argmax(np.abs(vec[:nv, i])))])
        P = np.eye(phis[0].shape[0])
        log_norm = 0.0
        back = np.empty(N)
        for k in range(N - 1, -1, -1):  # Φ_{N−1} ⋯ Φ_k, renormalized at each product
            P = P @ phis[k]
            nrm = float(np.linalg.norm(P, 2))
            P /= nrm
            log_norm += np.log(nrm)
            back[k] = log_norm
        rho = float(sum(np.log(np.abs(np.linalg.eigvals(F)).max()) for F in phis))
    j = int(np.argmax(rates))
    return {"loop": "open" if gains is None else "closed (optimal policy)",
            "ln_growth_from_node": back, "ln_growth_max": float(back.max()), "ln_spectral_radius_sum": rho,
            "rate_max_per_s": rates, "rate_max_coordinate": coords, "fastest_rate_per_s": float(rates[j]),
            "fastest_node": j, "fastest_coordinate": coords[j], "mean_rate_per_s": float(rates.mean())}


# ---------------------------------------------------------------------------------------------- one call
def track_gait_cycle(ref: ContactReference, contact: ContactModel, /, *, out=None, t0: float | None = None,
                     t1: float | None = None, weights: OCPWeights = OCPWeights(), options: OCPOptions = OCPOptions(),
                     progress=None, resimulation_substeps: int = 4) -> dict:
    """Build, warm-start, solve and check the tracking OCP of one gait cycle; optionally write the results.

    Parameters
    ----------
    ref : ContactReference
    contact : ContactModel
    out : path, keyword-only, optional
        Folder (created) for ``results.json`` (``ocp`` and ``resimulation`` keys) and ``ocp_arrays.npz`` (time,
        q, v, a, tau, the reference and the ground reactions per foot).
    t0, t1, weights, options : see :func:`build_tracking_problem`
    progress : callable, optional
        Per solver iteration (see :func:`solve_tracking_problem`).
    resimulation_substeps : int, keyword-only
        The finer re-simulation grid (steps per OCP interval); the OCP's own grid is always checked.

    Returns
    -------
    dict
        ``{"ocp": compute_ocp_metrics(...), "resimulation": {...}, "solution": OCPSolution}``. ``resimulation``
        has ``own_grid`` and ``fine_grid`` (the open-loop replay of the optimal torques, :func:`resimulate`),
        ``policy`` (the replay of the optimal *policy* on the OCP grid: the optimal torques plus FDDP's feedback
        gains, ``τ_{k+1} = τ*_{k+1} − K_k (x_k ⊖ x*_k)``, :func:`replay_policy`) and ``open_loop_growth``
        (:func:`open_loop_growth`; ``policy_growth`` the same with the policy's gains, the closed loop's growth).
        ``ocp.resimulation_max_error_rad`` is the *policy* replay's error (the
        well-conditioned check that the optimum is a trajectory of biodyn's own integrator: the open-loop motion of
        a gait cycle amplifies a perturbation by up to ``exp(ln_growth_max)``, ≈ e⁵⁹ on the 18-segment optimum, so
        that no open-loop replay in double precision follows it), ``ocp.resimulation_kind`` says so,
        ``ocp.resimulation_max_torque_deviation_Nm`` is the replay's ``max |τ − τ*|`` and
        ``ocp.resimulation_open_loop_max_error_rad``/``ocp.resimulation_open_loop_completed`` are the open-loop
        replay's figures on the OCP grid.
    """
    pb = build_tracking_problem(ref, contact, t0=t0, t1=t1, weights=weights, options=options)
    xs, us = rollout_warm_start(pb)
    sol = solve_tracking_problem(pb, progress=progress, xs_init=xs, us_init=us, feedback_gains=True)
    met = compute_ocp_metrics(sol)
    checks, resim = _resimulation_checks(sol, resimulation_substeps)
    met.update(checks)
    res = {"ocp": met, "resimulation": resim,
           "info": {"solver": "crocoddyl FDDP" + (" (box)" if options.torque_bounds else ""),
                    "transcription": "implicit trapezoidal rule, actuation linear between nodes (in the state)",
                    "warm_start": "inverse dynamics of the trapezoidal step along the measured motion",
                    "message": sol.message, "source": ref.source, "weights": weights, "options": options,
                    "axes": "ground: x antero-posterior, y vertical, z medio-lateral"},
           "solution": sol}
    if out is not None:
        write_ocp_results(res, out)
    return res


def _resimulation_checks(sol: OCPSolution, substeps: int, /) -> tuple[dict, dict]:
    """``(ocp keys, resimulation dict)`` of :func:`track_gait_cycle` (see its Returns)."""
    own = resimulate(sol)
    fine = resimulate(sol, substeps=substeps)
    gains = policy_gains(sol)
    policy = replay_policy(sol, gains=gains)
    checks = {"resimulation_kind": policy["kind"], "resimulation_max_error_rad": policy["max_error_rad"],
              "resimulation_max_error_m": policy["max_error_m"],
              "resimulation_max_torque_deviation_Nm": policy["max_torque_deviation"],
              "resimulation_max_torque_deviation_rel": policy["max_torque_deviation_rel"],
              "resimulation_open_loop_max_error_rad": own["max_error_rad"],
              "resimulation_open_loop_completed": own["completed"]}
    resim = {"own_grid": {k: v for k, v in own.items() if k != "simulation"},
             "fine_grid": {k: v for k, v in fine.items() if k != "simulation"},
             "policy": {k: v for k, v in policy.items() if k not in ("q", "v", "tau")},
             "open_loop_growth": open_loop_growth(sol),
             "policy_growth": open_loop_growth(sol, gains=gains)}
    return checks, resim


def default_contact_model(ref: ContactReference, /) -> ContactModel:
    """The contact model of ``ocp-track``/``predict`` without ``--contact``: fitted to every third frame of ``ref``.

    :func:`~biodyn.dynamics.contact_fit.fit_contact_model` in the gait layout
    (:data:`~biodyn.dynamics.contact_fit.GAIT_FIT_OPTIONS`), as ``biodyn fit-contact``'s default and ``biodyn
    reproduce ocp-gait``.
    """
    return fit_contact_model(ref.decimated(3), **GAIT_FIT_OPTIONS).contact


def track_gait_cycle_from_folder(reference, /, *, contact=None, **kwargs) -> dict:
    """:func:`track_gait_cycle` on the output folder of ``biodyn id --model 18seg`` (``biodyn ocp-track``).

    Parameters
    ----------
    reference : path
        The ``biodyn id`` folder (:func:`~biodyn.dynamics.contact_fit.read_contact_reference`).
    contact : path, optional
        A contact model TOML (:func:`~biodyn.dynamics.contact.read_contact_model_toml`); default: fitted to the
        reference first (:func:`default_contact_model`).
    **kwargs
        Passed to :func:`track_gait_cycle`.
    """
    ref = read_contact_reference(reference)
    model = read_contact_model_toml(contact) if contact is not None else default_contact_model(ref)
    return track_gait_cycle(ref, model, **kwargs)


def write_ocp_results(res: dict, out, /) -> None:
    """Write ``OUT/results.json`` and ``OUT/ocp_arrays.npz`` of :func:`track_gait_cycle`'s result."""
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    sol = res["solution"]
    pb = sol.problem
    write_json(folder / "results.json", {k: v for k, v in res.items() if k != "solution"})
    arrays = {"time": sol.time, "q": sol.q, "v": sol.v, "a": sol.a, "tau": sol.tau, "q_ref": pb.reference.q,
              "v_ref": pb.reference.v, "tau_id": pb.reference.tau,
              "coordinate_names": np.array(pb.engine.coordinate_names)}
    for s in pb.feet:
        arrays[f"grf_{s}"] = sol.grf[s]
        arrays[f"grf_measured_{s}"] = pb.grf_ref[s]
    np.savez_compressed(folder / "ocp_arrays.npz", **arrays)
