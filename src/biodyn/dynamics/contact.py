"""Foot–ground contact: smooth Hunt–Crossley spheres fixed in body frames against a (possibly moving) floor plane.

Each :class:`ContactSphere` (centre ``r_c`` in its body's frame, radius ``R``) meets the floor plane (unit normal
``n`` pointing up, through ``floor.point``; the plane's surface moves at ``floor.velocity``, a treadmill belt). The
force law is that of OpenSim's ``SmoothSphereHalfSpaceForce`` (Serrancolí et al. 2019, Falisse et al. 2019; the
parameters have its names and units), written here from its equations:

* indentation ``δ = R − n·(c − p₀)`` of the sphere centre ``c`` (ground), its rate ``δ̇ = −n·ċ``;
* Hertz force with a smooth onset, ``f_H = K (δ² + c_f)^{3/4} · ½(1 + tanh(b_d δ))``,
  ``K = 4/3 k √(R k)``, ``k = ½ E^{2/3}`` (``E`` = ``stiffness`` [N/m²], ``c_f`` = ``constant_contact_force``,
  ``b_d`` = ``hertz_smoothing`` [1/m]);
* Hunt–Crossley damping, kept non-negative smoothly:
  ``f_n = f_H (1 + 3/2 c δ̇) · ½(1 + tanh(b_v (δ̇ + 2/(3c))))`` (``c`` = ``dissipation`` [s/m],
  ``b_v`` = ``hunt_crossley_smoothing`` [s/m]);
* contact point midway between the sphere surface and the plane, ``p = c − (R − δ/2) n``; slip velocity
  ``s = P_t (v_p − u)`` of the body point at ``p`` relative to the floor surface (``P_t = I − n nᵀ``, ``u`` the
  floor velocity);
* friction ``f_t = −f_n μ(|s|) s / |s|``. ``friction_law="smooth"`` (default): the continuous Coulomb–Stribeck–
  viscous law of Brown & McPhee (2016), ``μ(w) = μ_d tanh(4 w/v_t) + (μ_s − μ_d) (w/v_t) / (¼(w/v_t)² + ¾)²
  + μ_v w``, infinitely differentiable in ``s`` (``μ(w)/w`` is an even analytic function), ``μ < μ_s + μ_v w``,
  peak ``≈ μ_s`` at ``w = v_t``; ``friction_law="opensim"``: OpenSim's own law,
  ``w = √(|s|² + c_f)``, ``μ = min(w/v_t, 1)(μ_d + 2(μ_s − μ_d)/(1 + (w/v_t)²)) + μ_v w`` (its derivative jumps at
  ``w = v_t``).

The force ``f = f_n n + f_t`` (ground axes) acts on the sphere's body at ``p``; its generalized force is
``τ = J_pᵀ f`` (``J_p`` the linear Jacobian of the body point at ``p``). :func:`compute_contact_generalized_forces`
returns ``τ`` (nv,) and, with ``derivatives=True``, ``∂τ/∂q`` and ``∂τ/∂v`` (nv, nv) — analytic, ``∂/∂q`` on the
configuration manifold (column k: ``d τ(integrate(q, ε e_k), v)/dε``, the engine's convention) through the world
joint Jacobians ``S`` of the engine and the Lie-bracket rule ``∂S_k/∂q_j = S_j × S_k`` (``j`` a dof of a joint on the
path from the root to ``k``'s joint, ``k``'s own joint included: free-flyer, spherical and one-dof joints).

Use in a forward simulation (the implicit trapezoidal rule of :mod:`biodyn.simulation.integrators`)
---------------------------------------------------------------------------------------------------
Bind once, ``cd = ContactDynamics(contact, engine)``, then at every right-hand-side evaluation
``a = FD(q, v, τ + cd.generalized_forces(q, v))`` (0.3 ms on the 57-DOF model with 8 spheres) — the contact is a
generalized force like the actuation, no ``ExternalWrench`` round trip is needed (``cd.forces(q, v).wrenches`` gives
the per-body wrenches for reports and for :meth:`PinocchioEngine.inverse_dynamics`). For the Newton Jacobian
``J = I − h/2 ∂f/∂v − h²/4 ∂f/∂q``::

    a, a_q, a_v, minv = cd.forward_dynamics_derivatives(q, v, tau)      # 3 ms; = ∂ABA/∂x + M⁻¹ ∂τ_c/∂x
    f_q = a_q - minv @ G_q;  f_v = a_v - minv @ G_v                     # G: the drive's feedback gains

(``tests/dynamics/test_contact.py``: these Jacobians against central differences, and full Newton on the trapezoidal
residual converging quadratically). Contact makes the Jacobian dense and state dependent: the scalar shortcut of the
computed-torque drive holds only while the controller cancels ``τ_c`` exactly; with reuse (modified Newton) the
contraction is linear, so refresh ``J`` when an iteration contracts slowly (the integrators' ``slow_ratio`` rule).

Units: SI (m, s, N); frames: ground unless stated.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Sequence

import numpy as np

from biodyn.engines import ExternalWrench, as_engine
from biodyn.errors import ConfigError, ShapeError
from biodyn.io._files import write_bytes
from biodyn.io._toml import read_toml
from biodyn.io._toml import toml_value as _toml_value

__all__ = ["ContactParameters", "ContactSphere", "Floor", "ContactModel", "ContactForces", "ContactDynamics",
           "FRICTION_LAWS",
           "compute_sphere_forces", "compute_contact_forces", "compute_contact_generalized_forces",
           "compute_contact_forces_batch", "body_motion", "compute_center_of_pressure", "estimate_belt_velocity",
           "make_foot_contact_model", "restitution_of_hunt_crossley", "format_contact_model_toml",
           "write_contact_model_toml", "read_contact_model_toml"]

FRICTION_LAWS = ("smooth", "opensim")


@dataclass(frozen=True)
class ContactParameters:
    """Material of one sphere–floor contact (OpenSim ``SmoothSphereHalfSpaceForce`` names, units and defaults).

    Attributes
    ----------
    stiffness : float
        ``E`` [N/m²] (Hertz: ``k = ½ E^{2/3}``).
    dissipation : float
        Hunt–Crossley ``c`` [s/m].
    static_friction, dynamic_friction : float
        ``μ_s``, ``μ_d`` [-].
    viscous_friction : float
        ``μ_v`` [s/m].
    transition_velocity : float
        ``v_t`` [m/s].
    constant_contact_force : float
        ``c_f`` (added to ``δ²`` [m²], and to ``|s|²`` [m²/s²] by the ``"opensim"`` friction law).
    hertz_smoothing : float
        ``b_d`` [1/m].
    hunt_crossley_smoothing : float
        ``b_v`` [s/m].
    """

    stiffness: float = 1e6
    dissipation: float = 2.0
    static_friction: float = 0.8
    dynamic_friction: float = 0.8
    viscous_friction: float = 0.5
    transition_velocity: float = 0.2
    constant_contact_force: float = 1e-5
    hertz_smoothing: float = 300.0
    hunt_crossley_smoothing: float = 50.0

    def __post_init__(self):
        for k in ("stiffness", "dissipation", "transition_velocity", "hertz_smoothing", "hunt_crossley_smoothing"):
            x = getattr(self, k)
            if not (isinstance(x, (int, float, np.floating)) and math.isfinite(x) and x > 0):
                raise ConfigError(f"ContactParameters.{k} must be a positive number; got {x!r}")
        for k in ("static_friction", "dynamic_friction", "viscous_friction", "constant_contact_force"):
            x = getattr(self, k)
            if not (isinstance(x, (int, float, np.floating)) and math.isfinite(x) and x >= 0):
                raise ConfigError(f"ContactParameters.{k} must be a non-negative number; got {x!r}")
        if self.static_friction < self.dynamic_friction:
            raise ConfigError(f"ContactParameters: static_friction {self.static_friction!r} < dynamic_friction "
                              f"{self.dynamic_friction!r}; a Stribeck law needs μ_s ≥ μ_d (below, the friction pushes "
                              "along the slip at small speeds); set static_friction = dynamic_friction for Coulomb")


@dataclass(frozen=True)
class ContactSphere:
    """A sphere fixed in a body frame.

    Attributes
    ----------
    name : str
    body : str
        Body (engine frame name) carrying the sphere.
    center : (3,) tuple [m]
        Centre in the body frame.
    radius : float [m]
    parameters : ContactParameters
    """

    name: str
    body: str
    center: tuple
    radius: float
    parameters: ContactParameters = field(default_factory=ContactParameters)

    def __post_init__(self):
        c = np.asarray(self.center, dtype=float)
        if c.shape != (3,) or not np.isfinite(c).all():
            raise ShapeError(f"ContactSphere {self.name!r}: center must be 3 finite numbers [m, body frame]; "
                             f"got {self.center!r}")
        object.__setattr__(self, "center", tuple(float(x) for x in c))
        if not (math.isfinite(self.radius) and self.radius > 0):
            raise ConfigError(f"ContactSphere {self.name!r}: radius must be a positive number of metres; "
                              f"got {self.radius!r}")


@dataclass(frozen=True)
class Floor:
    """The floor plane and the velocity of its surface.

    Attributes
    ----------
    normal : (3,) tuple
        Unit normal pointing out of the floor (up), ground axes. Default ``(0, 1, 0)`` (OpenSim's ground: y up).
    point : (3,) tuple [m]
        A point of the plane.
    velocity : (3,) tuple [m/s]
        Velocity of the floor surface in ground (a treadmill belt: along x, negative when walking towards +x).
        Must be tangential (``n·u = 0``): the plane itself does not move.
    """

    normal: tuple = (0.0, 1.0, 0.0)
    point: tuple = (0.0, 0.0, 0.0)
    velocity: tuple = (0.0, 0.0, 0.0)

    def __post_init__(self):
        n = np.asarray(self.normal, dtype=float)
        p = np.asarray(self.point, dtype=float)
        u = np.asarray(self.velocity, dtype=float)
        for what, x in (("normal", n), ("point", p), ("velocity", u)):
            if x.shape != (3,) or not np.isfinite(x).all():
                raise ShapeError(f"Floor.{what} must be 3 finite numbers; got {getattr(self, what)!r}")
        nn = float(np.linalg.norm(n))
        if nn < 1e-12:
            raise ConfigError(f"Floor.normal must be a non-zero vector; got {self.normal!r}")
        n = n / nn
        if abs(float(n @ u)) > 1e-9 * max(1.0, float(np.linalg.norm(u))):
            raise ConfigError(f"Floor.velocity {self.velocity!r} has a component {float(n @ u):.3g} m/s along the "
                              f"normal {tuple(n)}: a belt moves in the plane; remove the normal component")
        object.__setattr__(self, "normal", tuple(float(x) for x in n))
        object.__setattr__(self, "point", tuple(float(x) for x in p))
        object.__setattr__(self, "velocity", tuple(float(x) for x in u))


@dataclass(frozen=True)
class ContactModel:
    """Spheres on bodies against one floor.

    Attributes
    ----------
    spheres : tuple of ContactSphere
    floor : Floor
    friction_law : {"smooth", "opensim"}
        See the module docstring.
    """

    spheres: tuple
    floor: Floor = field(default_factory=Floor)
    friction_law: str = "smooth"

    def __post_init__(self):
        object.__setattr__(self, "spheres", tuple(self.spheres))
        if not self.spheres:
            raise ConfigError("ContactModel needs at least one ContactSphere")
        names = [s.name for s in self.spheres]
        if len(set(names)) != len(names):
            raise ConfigError(f"ContactModel: sphere names must be unique; got {names}")
        if self.friction_law not in FRICTION_LAWS:
            raise ConfigError(f"friction_law must be one of {FRICTION_LAWS}; got {self.friction_law!r}")

    @property
    def bodies(self) -> tuple[str, ...]:
        """The bodies carrying spheres, in first-appearance order."""
        return tuple(dict.fromkeys(s.body for s in self.spheres))

    def with_floor(self, floor: Floor, /) -> "ContactModel":
        """The same spheres against ``floor``."""
        return replace(self, floor=floor)


def _param_arrays(spheres: Sequence[ContactSphere]) -> dict:
    """Per-sphere parameters as (M,) arrays."""
    keys = ("stiffness", "dissipation", "static_friction", "dynamic_friction", "viscous_friction",
            "transition_velocity", "constant_contact_force", "hertz_smoothing", "hunt_crossley_smoothing")
    out = {k: np.array([getattr(s.parameters, k) for s in spheres], dtype=float) for k in keys}
    out["radius"] = np.array([s.radius for s in spheres], dtype=float)
    return out


def _tanh_over_x(x):
    """(tanh(x)/x, (d/dx (tanh(x)/x)) / (2x)) for x ≥ 0, series below 1e-2."""
    small = x < 1e-2
    xs = np.where(small, 1.0, x)
    th = np.tanh(xs)
    sech2 = 1.0 - th * th
    h = np.where(small, 1.0 - x * x / 3.0 + 2.0 * x**4 / 15.0, th / xs)
    dh = np.where(small, -1.0 / 3.0 + 4.0 * x * x / 15.0 - 51.0 * x**4 / 315.0,
                  (xs * sech2 - th) / (2.0 * xs**3))
    return h, dh


def _friction_gain(sigma, P, law):
    """``G(σ) = μ(w)/w`` and ``dG/dσ`` of the friction law at ``σ = |s|²`` (arrays (...,))."""
    vt, us, ud, uv = P["transition_velocity"], P["static_friction"], P["dynamic_friction"], P["viscous_friction"]
    if law == "smooth":
        w = np.sqrt(sigma)
        a = 4.0 / vt
        h, dh = _tanh_over_x(a * w)
        x2 = sigma / (vt * vt)
        den = 0.25 * x2 + 0.75
        G = ud * a * h + (us - ud) / (vt * den**2) + uv
        dG = ud * a**3 * dh - (us - ud) / (2.0 * vt**3 * den**3)
        return G, dG
    cf = P["constant_contact_force"]
    w = np.sqrt(sigma + cf)
    vrel = w / vt
    B = ud + 2.0 * (us - ud) / (1.0 + vrel**2)
    dB = -4.0 * vrel * (us - ud) / (1.0 + vrel**2) ** 2  # dB/dvrel
    below = vrel < 1.0
    mu = np.where(below, vrel * B, B) + uv * w
    dmu_dw = np.where(below, (B + vrel * dB) / vt, dB / vt) + uv
    G = mu / w
    dG = (dmu_dw / w - mu / (w * w)) / (2.0 * w)
    return G, dG


def compute_sphere_forces(center, center_velocity, angular_velocity, /, *, parameters, floor: Floor,
                          friction_law: str = "smooth", derivatives: bool = False) -> dict:
    """The contact force on spheres from their centres' motion (vectorized over leading axes).

    Parameters
    ----------
    center, center_velocity, angular_velocity : (..., 3) ndarray
        Sphere centre ``c`` [m], its velocity ``ċ`` [m/s] and the body's angular velocity ``ω`` [rad/s], ground.
    parameters : dict of (...,) arrays
        ``radius`` and the :class:`ContactParameters` fields (broadcast against the leading axes).
    floor : Floor
    friction_law : {"smooth", "opensim"}
    derivatives : bool
        Also return the partials of the force with respect to ``δ``, ``δ̇`` and the slip ``s``.

    Returns
    -------
    dict
        ``force`` (..., 3) [N] on the sphere's body, ``point`` (..., 3) [m] (contact point),
        ``normal_force`` (...,) [N], ``indentation`` ``δ`` (...,) [m], ``indentation_rate`` ``δ̇`` (...,) [m/s],
        ``slip`` ``s`` (..., 3) [m/s]; with ``derivatives``: ``df_ddelta``, ``df_ddeltadot`` (..., 3) and
        ``df_dslip`` (..., 3, 3).
    """
    P = parameters
    c = np.asarray(center, dtype=float)
    cd = np.asarray(center_velocity, dtype=float)
    w = np.asarray(angular_velocity, dtype=float)
    n = np.asarray(floor.normal)
    p0 = np.asarray(floor.point)
    u = np.asarray(floor.velocity)
    R = P["radius"]
    E, cdis, cf = P["stiffness"], P["dissipation"], P["constant_contact_force"]
    bd, bv = P["hertz_smoothing"], P["hunt_crossley_smoothing"]
    delta = R - (c - p0) @ n
    ddelta = -(cd @ n)
    k = 0.5 * E ** (2.0 / 3.0)
    K = (4.0 / 3.0) * k * np.sqrt(R * k)
    base = delta * delta + cf
    th_d = np.tanh(bd * delta)
    step_d = 0.5 * (1.0 + th_d)
    fH = K * base**0.75 * step_d
    damp = 1.0 + 1.5 * cdis * ddelta
    th_v = np.tanh(bv * (ddelta + 2.0 / (3.0 * cdis)))
    step_v = 0.5 * (1.0 + th_v)
    fn = fH * damp * step_v
    rho = R - 0.5 * delta
    point = c - rho[..., None] * n
    vp = cd - rho[..., None] * _cross(w, np.broadcast_to(n, w.shape))
    rel = vp - u
    s = rel - (rel @ n)[..., None] * n
    sigma = np.einsum("...i,...i->...", s, s)
    G, dG = _friction_gain(sigma, P, friction_law)
    dirn = n - G[..., None] * s  # f = fn (n − G s)
    force = fn[..., None] * dirn
    out = {"force": force, "point": point, "normal_force": fn, "indentation": delta, "indentation_rate": ddelta,
           "slip": s}
    if derivatives:
        dfH = K * (1.5 * delta * base ** (-0.25) * step_d + base**0.75 * 0.5 * bd * (1.0 - th_d**2))
        dfn_dd = dfH * damp * step_v
        dfn_dv = fH * (1.5 * cdis * step_v + damp * 0.5 * bv * (1.0 - th_v**2))
        out["df_ddelta"] = dfn_dd[..., None] * dirn
        out["df_ddeltadot"] = dfn_dv[..., None] * dirn
        eye = np.eye(3)
        out["df_dslip"] = -fn[..., None, None] * (G[..., None, None] * eye
                                                  + 2.0 * dG[..., None, None] * s[..., :, None] * s[..., None, :])
    return out


def _skew(p):
    return np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]])


def _cross(a, b):
    """a × b over the last axis (broadcast); cheaper than np.cross on small arrays."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


class _EngineKinematics:
    """World Jacobians and placements of the contact bodies, and the dof support mask, of one engine."""

    def __init__(self, engine):
        engine = as_engine(engine)
        self.engine = engine
        self.nv = int(engine.nv)
        m = engine.dof_support_mask
        self.mask = None if m is None else np.asarray(m, float)

    def body_state(self, q, v, body):
        """(R, o, J_w (6, nv), V_w (6,)) of ``body``: world (spatial) Jacobian rows [linear; angular]."""
        Rb, o = self.engine.body_placement(q, body)
        J = self.engine.body_jacobian(q, body, reference="world")
        return Rb, o, J, J @ v


@dataclass(frozen=True)
class ContactForces:
    """Contact forces at one state.

    Attributes
    ----------
    sphere_names : tuple of str
    force : (M, 3) ndarray [N]
        On each sphere's body, ground axes.
    point : (M, 3) ndarray [m]
        Contact points, ground.
    normal_force, indentation : (M,) ndarray [N], [m]
    slip : (M, 3) ndarray [m/s]
        Slip velocity of the body points at the contact points relative to the floor surface.
    wrenches : tuple of ExternalWrench
        One per body carrying spheres: ``applied_to`` the body, force and moment ``expressed_in="ground"``, moment
        about ``point`` (ground) = the normal-force-weighted mean of its spheres' contact points.
    """

    sphere_names: tuple
    force: np.ndarray
    point: np.ndarray
    normal_force: np.ndarray
    indentation: np.ndarray
    slip: np.ndarray
    wrenches: tuple


def _wrenches_per_body(contact: ContactModel, force, point, fn) -> tuple:
    out = []
    bodies = np.array([s.body for s in contact.spheres])
    for b in contact.bodies:
        sel = bodies == b
        wgt = fn[sel]
        tot = wgt.sum()
        P = (wgt @ point[sel]) / tot if tot > 0 and np.isfinite(tot) else point[sel].mean(axis=0)
        F = force[sel].sum(axis=0)
        M = _cross(point[sel] - P, force[sel]).sum(axis=0)
        out.append(ExternalWrench(b, force=F, moment=M, point=P, expressed_in="ground", point_expressed_in="ground"))
    return tuple(out)


class ContactDynamics:
    """A contact model bound to one engine: forces, generalized forces and their derivatives at ``(q, v)``.

    Caches what does not change between calls (the dof support mask, per-sphere parameter arrays) — the object to
    keep across the steps and Newton iterations of a simulation. Not thread-safe (the engine is not).

    Parameters
    ----------
    contact : ContactModel
    engine : PinocchioEngine
        Needs ``body_placement`` and ``body_jacobian`` (world reference); derivatives need the wrapped
        ``pinocchio.Model`` (joint supports).
    """

    def __init__(self, contact: ContactModel, engine, /):
        self.contact = contact
        self.engine = engine
        self._kin = _EngineKinematics(engine)
        self._params = _param_arrays(contact.spheres)
        self._centres = np.array([s.center for s in contact.spheres], dtype=float)
        self._body_of = [contact.bodies.index(s.body) for s in contact.spheres]
        self._n = np.asarray(contact.floor.normal)
        self.nv = self._kin.nv

    def _evaluate(self, q, v, derivatives):
        kin = self._kin
        states = [kin.body_state(q, v, b) for b in self.contact.bodies]
        Rb = np.array([states[i][0] for i in self._body_of])
        o = np.array([states[i][1] for i in self._body_of])
        V = np.array([states[i][3] for i in self._body_of])
        c = o + np.einsum("mij,mj->mi", Rb, self._centres)
        om = V[:, 3:]
        cd = V[:, :3] + _cross(om, c)
        res = compute_sphere_forces(c, cd, om, parameters=self._params, floor=self.contact.floor,
                                    friction_law=self.contact.friction_law, derivatives=derivatives)
        return states, c, om, res

    def forces(self, q, v, /) -> ContactForces:
        """The contact forces at ``(q, v)`` (see :func:`compute_contact_forces`)."""
        _, _, _, r = self._evaluate(np.asarray(q, float), np.asarray(v, float), False)
        return ContactForces(tuple(s.name for s in self.contact.spheres), r["force"], r["point"], r["normal_force"],
                             r["indentation"], r["slip"],
                             _wrenches_per_body(self.contact, r["force"], r["point"], r["normal_force"]))

    def generalized_forces(self, q, v, /) -> np.ndarray:
        """``τ_c = Σ_i J_{p_i}ᵀ f_i`` (nv,) [N, N·m] at ``(q, v)``."""
        states, _, _, r = self._evaluate(np.asarray(q, float), np.asarray(v, float), False)
        f, p = r["force"], r["point"]
        F = np.zeros((len(states), 6))  # spatial force at the ground origin per body: (f, p × f)
        np.add.at(F, self._body_of, np.hstack([f, _cross(p, f)]))
        tau = np.zeros(self.nv)
        for i, st in enumerate(states):
            tau += st[2].T @ F[i]
        return tau

    def generalized_force_derivatives(self, q, v, /) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(τ_c, ∂τ_c/∂q, ∂τ_c/∂v)``: (nv,), (nv, nv), (nv, nv).

        ``∂/∂q`` on the manifold (see :func:`compute_contact_generalized_forces`, Notes).
        """
        kin = self._kin
        if kin.mask is None:
            raise ConfigError(f"contact derivatives need a Pinocchio model (joint supports); engine "
                              f"{getattr(self.engine, 'name', '?')!r} wraps none")
        q = np.asarray(q, float)
        v = np.asarray(v, float)
        states, c, om, r = self._evaluate(q, v, True)
        nv = self.nv
        n = self._n
        tau = np.zeros(nv)
        dq = np.zeros((nv, nv))
        dv = np.zeros((nv, nv))
        Pt = np.eye(3) - np.outer(n, n)
        nx = _skew(n)
        per_body = {}
        nb = len(states)
        F_b = np.zeros((nb, 6))  # per body: Σ spatial force at the ground origin, its q- and v-derivatives
        dF_b = np.zeros((nb, 6, nv))
        dFv_b = np.zeros((nb, 6, nv))
        for i, s in enumerate(self.contact.spheres):
            bi = self._body_of[i]
            J = states[bi][2]
            f, p = r["force"][i], r["point"][i]
            Jl, Ja = J[:3], J[3:]
            px = _skew(p)
            Jp = Jl - px @ Ja
            Jc = Jl - _skew(c[i]) @ Ja
            fd, fdd, Fs = r["df_ddelta"][i], r["df_ddeltadot"][i], r["df_dslip"][i]
            rho = s.radius - 0.5 * r["indentation"][i]
            FsPt = Fs @ Pt
            # v: ∂f/∂v = −∂f/∂δ̇ nᵀ J_c + ∂f/∂s P_t J_p, moved to the origin: (g, p × g)
            dfv = np.outer(-fdd, n @ Jc) + FsPt @ Jp
            dFv_b[bi, :3] += dfv
            dFv_b[bi, 3:] += px @ dfv
            # q: ∂V/∂q_j = S_j × W_j, W_j = Σ_k mask_kj S_k v_k
            if bi not in per_body:
                W = (J * v[None, :]) @ kin.mask
                ja, jb = J[:3].T, J[3:].T  # (nv, 3)
                dVl = (_cross(jb, W[:3].T) + _cross(ja, W[3:].T)).T
                dVa = _cross(jb, W[3:].T).T
                per_body[bi] = (dVl, dVa)
            dVl, dVa = per_body[bi]
            w = om[i]
            ddelta = -(n @ Jc)
            dcdot = dVl - _skew(c[i]) @ dVa + _skew(w) @ Jc
            dddelta = -(n @ dcdot)
            dvp = dcdot + rho * (nx @ dVa) + 0.5 * np.outer(_cross(w, n), ddelta)
            df = np.outer(fd, ddelta) + np.outer(fdd, dddelta) + FsPt @ dvp
            dp = Jc + 0.5 * np.outer(n, ddelta)
            dF_b[bi, :3] += df
            dF_b[bi, 3:] += px @ df - _skew(f) @ dp
            F_b[bi, :3] += f
            F_b[bi, 3:] += _cross(p, f)
        for bi, st in enumerate(states):
            J = states[bi][2]
            ja, jb = J[:3].T, J[3:].T
            f, m = F_b[bi, :3], F_b[bi, 3:]
            C1 = _cross(f[None, :], jb)
            C2 = _cross(f[None, :], ja) + _cross(m[None, :], jb)
            tau += J.T @ F_b[bi]
            dq += (ja @ C1.T + jb @ C2.T) * kin.mask + J.T @ dF_b[bi]
            dv += J.T @ dFv_b[bi]
        return tau, dq, dv

    def forward_dynamics(self, q, v, tau, /) -> np.ndarray:
        """``a = FD(q, v, τ + τ_c(q, v))`` (nv,): the engine's forward dynamics with the contact acting."""
        return self.engine.forward_dynamics(q, v, np.asarray(tau, float) + self.generalized_forces(q, v))

    def forward_dynamics_derivatives(self, q, v, tau, /) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(a, ∂a/∂q, ∂a/∂v, M⁻¹)`` of :meth:`forward_dynamics` at fixed ``tau``.

        ``∂a/∂x = ∂ABA/∂x (at τ + τ_c) + M⁻¹ ∂τ_c/∂x``, ``∂/∂q`` on the manifold (the engine's
        :meth:`~biodyn.engines.PinocchioEngine.aba_derivatives` convention). A drive with feedback
        gains ``G_q``, ``G_v`` subtracts ``M⁻¹ G_x`` as without contact.

        Parameters
        ----------
        q : (nq,) ndarray
        v : (nv,) ndarray
        tau : (nv,) ndarray
            Actuation [N, N·m] (held fixed).
        """
        tau = np.asarray(tau, float)
        tc, dq, dv = self.generalized_force_derivatives(q, v)
        aq, av, minv = self.engine.aba_derivatives(q, v, tau + tc)
        a = self.engine.forward_dynamics(q, v, tau + tc)
        return a, aq + minv @ dq, av + minv @ dv, minv


def compute_contact_forces(contact: ContactModel, engine, q, v, /) -> ContactForces:
    """The contact forces of ``contact`` at the state ``(q, v)`` of ``engine`` (see the module docstring).

    Parameters
    ----------
    contact : ContactModel
    engine : KinematicsEngine with ``body_jacobian`` (PinocchioEngine)
    q : (nq,) ndarray
    v : (nv,) ndarray

    Returns
    -------
    ContactForces

    See Also
    --------
    ContactDynamics : the same, bound to the engine once (for repeated calls).
    """
    return ContactDynamics(contact, engine).forces(q, v)


def compute_contact_generalized_forces(contact: ContactModel, engine, q, v, /, *, derivatives: bool = False):
    """Generalized contact forces ``τ_c = Σ_i J_{p_i}ᵀ f_i`` (nv,) [N, N·m] and, optionally, their derivatives.

    Parameters
    ----------
    contact : ContactModel
    engine : PinocchioEngine
        (derivatives need the wrapped ``pinocchio.Model`` for the joint supports)
    q : (nq,) ndarray
    v : (nv,) ndarray
    derivatives : bool, keyword-only

    Returns
    -------
    tau : (nv,) ndarray
        Conjugate to ``v``: add it to the actuation in ``a = M⁻¹ (τ + τ_c − h)``.
    dtau_dq, dtau_dv : (nv, nv) ndarray
        Only with ``derivatives=True``. ``∂/∂q`` on the manifold (the engine's convention, as
        :meth:`PinocchioEngine.aba_derivatives`).

    Notes
    -----
    With ``F = (f, p × f)`` the spatial force at the ground origin and ``S`` the world Jacobian of the body,
    ``τ = Sᵀ F``; ``∂τ_k/∂q_j = mask_kj F·(S_j × S_k) + S_kᵀ ∂F/∂q_j``, where ``∂F/∂q`` follows from
    ``∂δ/∂q = −nᵀ J_c``, ``∂ċ/∂q = ∂V_lin/∂q − [c]× ∂ω/∂q + [ω]× J_c``, ``∂V/∂q_j = S_j × W_j``
    (``W_j = Σ_k mask_kj S_k v_k``), ``∂v_p/∂q = ∂ċ/∂q + ρ [n]× ∂ω/∂q + ½ (ω × n) ∂δ/∂q`` and
    ``∂p/∂q = J_c + ½ n ∂δ/∂q``; ``∂τ/∂v = J_pᵀ (−∂f/∂δ̇ nᵀ J_c + ∂f/∂s P_t J_p)``.

    See Also
    --------
    ContactDynamics : bound once to the engine, for the steps of a simulation.
    """
    cd = ContactDynamics(contact, engine)
    return cd.generalized_force_derivatives(q, v) if derivatives else cd.generalized_forces(q, v)


def compute_contact_forces_batch(contact: ContactModel, body_states: dict, /) -> dict:
    """Forces of every sphere over N frames from precomputed body motion (no engine call; used by the fit).

    Parameters
    ----------
    contact : ContactModel
    body_states : dict
        ``body -> (R (N, 3, 3), o (N, 3), V (N, 6))``: orientation, origin and world spatial velocity
        ``[v at the ground origin; ω]`` of each body carrying spheres (e.g. from :func:`body_motion`).

    Returns
    -------
    dict
        :func:`compute_sphere_forces` output with a leading frame axis and a sphere axis (N, M, ...).
    """
    M = len(contact.spheres)
    N = next(iter(body_states.values()))[0].shape[0]
    c = np.empty((N, M, 3))
    cd = np.empty((N, M, 3))
    om = np.empty((N, M, 3))
    for i, s in enumerate(contact.spheres):
        Rb, o, V = body_states[s.body]
        c[:, i] = o + Rb @ np.asarray(s.center)
        om[:, i] = V[:, 3:]
        cd[:, i] = V[:, :3] + _cross(V[:, 3:], c[:, i])
    P = _param_arrays(contact.spheres)
    return compute_sphere_forces(c, cd, om, parameters=P, floor=contact.floor, friction_law=contact.friction_law)


def body_motion(engine, Q, V, bodies: Sequence[str], /) -> dict:
    """``body -> (R (N, 3, 3), o (N, 3), V_w (N, 6))`` along a trajectory.

    Orientation, origin and world spatial velocity ``[v at the ground origin; ω]`` of each body (the input of
    :func:`compute_contact_forces_batch`).

    Parameters
    ----------
    engine : PinocchioEngine
    Q : (N, nq) ndarray
    V : (N, nv) ndarray
    bodies : sequence of str
    """
    Q = np.asarray(Q, float)
    V = np.asarray(V, float)
    out = {}
    for b in bodies:
        R = np.empty((len(Q), 3, 3))
        o = np.empty((len(Q), 3))
        Vw = np.empty((len(Q), 6))
        for k in range(len(Q)):
            R[k], o[k] = engine.body_placement(Q[k], b)
            Vw[k] = engine.body_jacobian(Q[k], b, reference="world") @ V[k]
        out[b] = (R, o, Vw)
    return out


def compute_center_of_pressure(force, moment, point, /, *, floor: Floor = Floor()) -> tuple[np.ndarray, np.ndarray]:
    """Centre of pressure on the floor plane and free moment of wrenches (vectorized over leading axes).

    Parameters
    ----------
    force, moment, point : (..., 3) ndarray
        Force [N], moment [N·m] about ``point`` [m], ground.
    floor : Floor

    Returns
    -------
    cop : (..., 3) ndarray [m]
        ``p₀ + n × M₀ / (n·F)`` (``M₀`` the moment about the plane point ``p₀``); NaN where ``n·F = 0``.
    free_moment : (..., 3) ndarray [N·m]
        The moment about the COP (along ``n``).
    """
    n = np.asarray(floor.normal)
    p0 = np.asarray(floor.point)
    F = np.asarray(force, float)
    M0 = np.asarray(moment, float) + np.cross(np.asarray(point, float) - p0, F)
    fn = F @ n
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.cross(n, M0) / np.where(fn == 0, np.nan, fn)[..., None]
    cop = p0 + d
    return cop, M0 - np.cross(d, F)


def estimate_belt_velocity(points_velocity, loaded, /, *, floor: Floor = Floor()) -> tuple[np.ndarray, dict]:
    """Belt (floor surface) velocity from the velocities of the loaded foot points.

    Parameters
    ----------
    points_velocity : (N, M, 3) ndarray [m/s]
        Ground velocities of M foot points (markers, or the model's foot points) over N frames.
    loaded : (N, M) bool ndarray
        Frames where a point is on the belt (e.g. the foot's vertical GRF above 20 % BW and the point the lowest of
        its foot).
    floor : Floor, keyword-only
        Its normal: the velocity is taken in the plane.

    Returns
    -------
    velocity : (3,) ndarray [m/s]
        Median of the tangential velocities of the loaded points (per axis).
    info : dict
        ``n_samples``, ``mad_m_s`` (median absolute deviation per axis).

    Raises
    ------
    ConfigError
        No loaded sample.
    """
    Vp = np.asarray(points_velocity, float)
    L = np.asarray(loaded, bool)
    if Vp.ndim != 3 or Vp.shape[-1] != 3 or L.shape != Vp.shape[:2]:
        raise ShapeError(f"points_velocity must be (N, M, 3) and loaded (N, M); got {Vp.shape}, {L.shape}")
    x = Vp[L & np.isfinite(Vp).all(axis=-1)]
    if x.shape[0] == 0:
        raise ConfigError("estimate_belt_velocity: no loaded foot point (check the stance threshold and the GRF)")
    n = np.asarray(floor.normal)
    x = x - np.outer(x @ n, n)
    med = np.median(x, axis=0)
    med = med - (med @ n) * n
    return med, {"n_samples": int(x.shape[0]), "mad_m_s": np.median(np.abs(x - med), axis=0).tolist()}


def make_foot_contact_model(spec, /, *, sides=("r", "l"), radius_m: float = 0.03,
                            parameters: ContactParameters = ContactParameters(), floor: Floor = Floor(),
                            friction_law: str = "smooth", metatarsal_body: str = "forefoot",
                            toe_sphere: bool = False) -> ContactModel:
    """Initial spheres on the 18-segment model's feet (two on each hindfoot, two on each forefoot).

    From the model's foot geometry (``spec.points``: ``hindfoot_<s>["heel"]``, ``forefoot_<s>["toe_tip"]``, the
    forefoot origin = MTP): hindfoot spheres behind the heel's front and under the mid-foot (lateral), forefoot
    spheres under the first and fifth metatarsal heads (± 2.5 cm medio-laterally) — all tangent to the sole line
    heel–toe tip. A starting point for :func:`biodyn.dynamics.contact_fit.fit_contact_model`.

    Parameters
    ----------
    spec : ModelSpec
        The 18-segment model's spec (``engine.spec``).
    sides : sequence of {"r", "l"}, keyword-only
    radius_m : float, keyword-only
    parameters : ContactParameters, keyword-only
        Material of every sphere.
    floor : Floor, keyword-only
    friction_law : {"smooth", "opensim"}, keyword-only
    metatarsal_body : {"forefoot", "hindfoot"}, keyword-only
        Body carrying the two metatarsal-head spheres. ``"forefoot"`` (default): at the forefoot origin (the MTP);
        ``"hindfoot"``: at the hindfoot's distal point (the same place in the neutral pose), fixed to the segment
        that holds the metatarsals — in heel rise the hindfoot rolls about the metatarsal heads while the forefoot
        (the toes) turns about the MTP joint centre above them, so the two bodies give the sole point there
        different velocities.
    toe_sphere : bool, keyword-only
        Add a sphere under the toes (forefoot, half way from the MTP to the toe tip, on the sole line, radius
        ``radius_m``).

    Returns
    -------
    ContactModel
    """
    if metatarsal_body not in ("forefoot", "hindfoot"):
        raise ConfigError(f"make_foot_contact_model: metatarsal_body must be 'forefoot' or 'hindfoot'; got "
                          f"{metatarsal_body!r}")
    spheres = []
    for side in sides:
        sg = 1.0 if side == "r" else -1.0  # lateral is +z on the right, −z on the left
        heel = np.asarray(spec.points[f"hindfoot_{side}"]["heel"], float)
        toe = np.asarray(spec.points[f"forefoot_{side}"]["toe_tip"], float)
        mtp = np.asarray(spec.points[f"hindfoot_{side}"]["distal"], float)
        r = radius_m
        hf = [("heel", heel + np.array([r, r, 0.0])),
              ("midfoot", np.array([heel[0] + 0.6 * (mtp[0] - heel[0]), heel[1] + r, sg * 0.02]))]
        ff_y = toe[1] + r  # forefoot frame: origin at the MTP
        met = [("met1", np.array([0.0, ff_y, -sg * 0.025])), ("met5", np.array([0.0, ff_y, sg * 0.025]))]
        if metatarsal_body == "hindfoot":  # the same points in the hindfoot frame (neutral MTP)
            hf += [(nm, mtp + cc) for nm, cc in met]
            ff = []
        else:
            ff = met
        if toe_sphere:
            ff = ff + [("toe", np.array([0.5 * toe[0], ff_y, 0.0]))]
        for nm, cc in hf:
            spheres.append(ContactSphere(f"{nm}_{side}", f"hindfoot_{side}", tuple(cc), r, parameters))
        for nm, cc in ff:
            spheres.append(ContactSphere(f"{nm}_{side}", f"forefoot_{side}", tuple(cc), r, parameters))
    return ContactModel(tuple(spheres), floor=floor, friction_law=friction_law)


def restitution_of_hunt_crossley(dissipation: float, impact_speed: float, /) -> float:
    """Coefficient of restitution of the Hunt–Crossley law ``f = K δⁿ (1 + α δ̇)``, ``α = 3/2 c``, without gravity.

    Dividing ``m δ̇ dδ̇/dδ = −K δⁿ (1 + α δ̇)`` by ``(1 + α δ̇)`` and integrating over the impact (``δ`` from 0 back
    to 0) gives ``α v_in − ln(1 + α v_in) = −α v_out − ln(1 − α v_out)``, for any ``K`` and ``n``; returns
    ``e = v_out / v_in`` (``≈ 1 − c v_in`` for small ``c v_in``).

    Parameters
    ----------
    dissipation : float
        ``c`` [s/m].
    impact_speed : float
        ``v_in`` [m/s].
    """
    from scipy.optimize import brentq

    alpha = 1.5 * float(dissipation)
    v = float(impact_speed)
    if not (alpha > 0 and v > 0):
        raise ConfigError(f"dissipation and impact_speed must be positive; got {dissipation!r}, {impact_speed!r}")
    target = alpha * v - math.log1p(alpha * v)
    g = lambda x: -x - math.log1p(-x) - target  # noqa: E731  x = α v_out in (0, 1)
    x = brentq(g, 1e-15, 1.0 - 1e-15)
    return x / (alpha * v)


_PARAM_FIELDS = ("stiffness", "dissipation", "static_friction", "dynamic_friction", "viscous_friction",
                 "transition_velocity", "constant_contact_force", "hertz_smoothing", "hunt_crossley_smoothing")


def format_contact_model_toml(contact: ContactModel, /) -> str:
    """``contact`` as TOML text.

    Floats are written by ``repr``, so :func:`read_contact_model_toml` reads it back exactly.
    """
    lines = ["# biodyn contact model: spheres fixed in body frames against a floor plane (biodyn.dynamics.contact).",
             "# SI units: m, s, N. Material parameters as OpenSim's SmoothSphereHalfSpaceForce (stiffness [N/m^2],",
             "# dissipation [s/m], friction coefficients, viscous_friction [s/m], transition_velocity [m/s]).",
             f"friction_law = {_toml_value(contact.friction_law)}", "", "[floor]",
             "# unit normal (up), a point of the plane [m], velocity of its surface (a treadmill belt) [m/s], ground",
             f"normal = {_toml_value(list(contact.floor.normal))}", f"point = {_toml_value(list(contact.floor.point))}",
             f"velocity = {_toml_value(list(contact.floor.velocity))}"]
    for s in contact.spheres:
        lines += ["", "[[sphere]]", f"name = {_toml_value(s.name)}", f"body = {_toml_value(s.body)}",
                  f"center = {_toml_value(list(s.center))}", f"radius = {_toml_value(float(s.radius))}"]
        lines += [f"{k} = {_toml_value(float(getattr(s.parameters, k)))}" for k in _PARAM_FIELDS]
    return "\n".join(lines) + "\n"


def write_contact_model_toml(path, contact: ContactModel, /):
    """Write ``contact`` as TOML to ``path`` and return the path (:func:`format_contact_model_toml`).

    Parameters
    ----------
    path : str or Path
    contact : ContactModel
    """
    return write_bytes(path, format_contact_model_toml(contact).encode("utf-8"))


def read_contact_model_toml(path, /) -> ContactModel:
    """Read a contact model written by :func:`write_contact_model_toml`.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    ContactModel

    Raises
    ------
    ConfigError
        Missing file, invalid TOML, or a missing/unknown/invalid key (named with the file and the sphere).
    """
    p, data = read_toml(path, what="contact model",
                        fix="write one with biodyn.dynamics.contact.write_contact_model_toml")
    unknown = set(data) - {"friction_law", "floor", "sphere"}
    if unknown:
        raise ConfigError(f"{p}: unknown top-level keys {sorted(unknown)}; expected friction_law, [floor], [[sphere]]")
    spheres = data.get("sphere")
    if not spheres:
        raise ConfigError(f"{p}: no [[sphere]] table; a contact model needs at least one sphere")
    allowed = {"name", "body", "center", "radius", *_PARAM_FIELDS}
    out = []
    for i, d in enumerate(spheres):
        where = f"{p}: sphere {i + 1} ({d.get('name', '?')!r})"
        missing = {"name", "body", "center", "radius"} - set(d)
        if missing or set(d) - allowed:
            raise ConfigError(f"{where}: missing keys {sorted(missing)}, unknown keys {sorted(set(d) - allowed)}; "
                              f"allowed: {sorted(allowed)}")
        try:
            par = ContactParameters(**{k: float(d[k]) for k in _PARAM_FIELDS if k in d})
            out.append(ContactSphere(str(d["name"]), str(d["body"]), tuple(d["center"]), float(d["radius"]), par))
        except (ConfigError, ShapeError, TypeError, ValueError) as exc:
            raise ConfigError(f"{where}: {exc}") from None
    try:
        floor = Floor(**{k: tuple(v) for k, v in data.get("floor", {}).items()})
        return ContactModel(tuple(out), floor=floor, friction_law=str(data.get("friction_law", "smooth")))
    except (ConfigError, ShapeError, TypeError) as exc:
        raise ConfigError(f"{p}: {exc}") from None
