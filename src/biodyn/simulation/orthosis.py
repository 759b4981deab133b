"""A stance-control knee-ankle-foot orthosis (KAFO) on one leg: its knee torque law, its mass, its energy.

The device acts on the knee's flexion angle ``θ``: the twist angle about the knee joint's flexion axis ``e`` (a unit
axis of the child frame; ``"z"`` in the 18-segment model) of the joint rotation ``Q = (w, p)``,
``θ = 2 atan(p·e / w)`` [rad] (``Q`` and ``−Q`` give the same angle). With the knee's local angular velocity ``ω``
(the joint's three velocity coordinates), ``θ̇ = g(Q)·ω`` with::

    g = (w² e + w (e × p) + (p·e) p) / (w² + (p·e)²)

The torque law: a spring-damper about a lock angle ``θ₀``, engaged by the contact state of the same foot,

    T = −σ(F_n) (K (θ − θ₀) + D θ̇),      σ(F_n) = ½ (1 + tanh((F_n − F_on) / F_w))

``F_n`` [N] the normal component (the floor normal) of the contact model's force on the trigger of that foot, so the
lock is stiff in stance and the knee free in swing, switching smoothly. The trigger (``lock_trigger``) is the heel
(``"heel"``: the foot's contact spheres named ``heel*``) or the whole foot (``"foot"``: all its spheres). A
stance-control KAFO's lock is engaged by the heel or the ankle (heel load, or the ankle's dorsiflexion) and released
in terminal stance, so that the knee can flex in pre-swing while the forefoot is still loaded; keyed on the whole
foot's force, the lock holds the knee until toe-off and the body's knee torque fights it in pre-swing.

``T`` [N·m] is the moment about the flexion axis conjugate to ``θ``; its generalized force on the knee's velocity
coordinates is ``τ_d = T g`` (the other coordinates: 0), so the device's power is ``τ_d·v = T θ̇`` [W].

Energy (:func:`device_energy`): with the stored energy ``E_s = ½ σ K (θ − θ₀)²``,

    ∫ T θ̇ dt = −ΔE_s − ∫ σ D θ̇² dt + ∫ ½ σ̇ K (θ − θ₀)² dt

(the device's work on the body = the spring's release − the damper's dissipation + the energy the switch adds or
removes: a spring engaged while stretched, or released while loaded).

Mass: :func:`add_device_mass` adds the device's mass (point mass at ``com``, optionally with an inertia about it) to
the shank of that leg (parallel-axis theorem), rebuilding the engine from its model spec.

The TOML keys are those of the ``[orthosis]`` table of :func:`biodyn.simulation.predict.read_change_toml`.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from biodyn.dynamics.contact import ContactModel
from biodyn.errors import ConfigError
from biodyn.simulation.ocp import _Dynamics

__all__ = ["OrthosisSpec", "KneeOrthosis", "add_device_mass", "device_energy", "knee_flexion_angle"]

_AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}


@dataclass(frozen=True)
class OrthosisSpec:
    """A knee orthosis (the ``[orthosis]`` table of a change file).

    Attributes
    ----------
    side : str
        ``"r"`` or ``"l"``: the leg (and the foot whose contact engages the lock).
    joint : str
        The knee joint (a spherical joint of the model; default ``knee_<side>``).
    axis : str
        Flexion axis of the joint's child frame: ``"x"``, ``"y"`` or ``"z"``.
    stiffness_Nm_per_rad : float [N·m/rad]
        ``K`` of the stance lock.
    damping_Nms_per_rad : float [N·m·s/rad]
        ``D`` of the stance lock.
    lock_angle_deg : float or None [deg]
        ``θ₀``; ``None``: the measured knee angle at that foot's strike in the window.
    contact_threshold_N : float [N]
        ``F_on``: the trigger's normal contact force at which the lock is half engaged.
    switch_width_N : float [N]
        ``F_w`` of the tanh switch.
    mass_kg : float [kg]
        Added to the shank.
    com_m : (3,) tuple or None [m]
        Device centre of mass in the shank frame; ``None``: the shank's own centre of mass.
    inertia_kg_m2 : (3,) tuple or None [kg·m²]
        Principal inertia of the device about its centre of mass, shank axes; ``None``: a point mass.
    lock_trigger : str
        ``"heel"`` (the foot's spheres named ``heel*``) or ``"foot"`` (all the foot's spheres): whose normal contact
        force engages the lock.
    """

    side: str = "r"
    joint: str = ""
    axis: str = "z"
    stiffness_Nm_per_rad: float = 300.0
    damping_Nms_per_rad: float = 3.0
    lock_angle_deg: float | None = None
    contact_threshold_N: float = 50.0
    switch_width_N: float = 20.0
    mass_kg: float = 0.0
    com_m: tuple | None = None
    inertia_kg_m2: tuple | None = None
    lock_trigger: str = "heel"

    @property
    def knee(self) -> str:
        """The knee joint's name."""
        return self.joint or f"knee_{self.side}"

    def switch(self, fn, /):
        """``(σ, dσ/dF_n)`` of the contact switch at the normal force ``fn`` [N] (scalars or arrays)."""
        t = np.tanh((np.asarray(fn, float) - self.contact_threshold_N) / self.switch_width_N)
        return 0.5 * (1.0 + t), 0.5 * (1.0 - t * t) / self.switch_width_N

    def torque(self, theta, theta_dot, fn, lock_angle_rad: float, /):
        """``T = −σ(F_n) (K (θ − θ₀) + D θ̇)`` [N·m] (scalars or arrays; angles [rad], rates [rad/s], force [N])."""
        s, _ = self.switch(fn)
        return -s * (self.stiffness_Nm_per_rad * (np.asarray(theta) - lock_angle_rad)
                     + self.damping_Nms_per_rad * np.asarray(theta_dot))


def _quat_slice(engine, joint: str) -> np.ndarray:
    labels = list(engine.configuration_labels)
    try:
        return np.array([labels.index(f"{joint}_q{c}") for c in "xyzw"])
    except ValueError:
        raise ConfigError(f"orthosis: joint {joint!r} is not a spherical joint of model {engine.name!r} (no "
                          f"{joint}_qx..qw configuration coordinates); set [orthosis] joint to one of "
                          f"{sorted(engine.joint_groups)}") from None


def knee_flexion_angle(engine, q, /, *, joint: str, axis: str = "z"):
    """``(θ, g, G)``: the twist angle [rad] of ``joint`` about ``axis``, ``∂θ/∂δ`` (3,) and ``∂g/∂δ`` (3, 3).

    ``δ`` is the joint's local rotation increment (``Q ⊕ δ = Q ⊗ exp(δ)``, the engine's tangent convention), so
    ``θ̇ = g·ω`` with ``ω`` the joint's velocity coordinates. See the module docstring for ``g``.
    """
    iq = _quat_slice(engine, joint)
    x, y, z, w = (float(c) for c in np.asarray(q, float)[iq])
    p = np.array([x, y, z])
    if w < 0:  # the same rotation: keep θ in (−π, π)
        p, w = -p, -w
    e = np.array(_AXES[axis])
    s = float(p @ e)
    D = w * w + s * s
    ep = np.cross(e, p)
    N = w * w * e + w * ep + s * p
    g = N / D
    theta = 2.0 * np.arctan2(s, w)
    # dQ for Q ⊗ exp(δ): dw = −½ p·δ, dp = ½ (w δ + p × δ)
    aw = -0.5 * p
    P = 0.5 * (w * np.eye(3) + _skew(p))
    ds = e @ P
    dN = np.outer(2 * w * e + ep, aw) + w * _skew(e) @ P + np.outer(p, ds) + s * P
    dD = 2 * w * aw + 2 * s * ds
    G = (dN - np.outer(g, dD)) / D
    return float(theta), g, G


def _skew(p):
    return np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]])


class KneeOrthosis:
    """The device's generalized force on an engine with a contact model (an ``extra_force`` of the OCP).

    Parameters
    ----------
    spec : OrthosisSpec
    engine : PinocchioEngine
    contact : ContactModel
    foot : tuple of str
        The bodies of the foot of ``spec.side`` (its contact spheres, or its ``heel*`` ones, give ``F_n``).
    lock_angle_rad : float [rad]
        ``θ₀``.
    """

    def __init__(self, spec: OrthosisSpec, engine, contact: ContactModel, foot, lock_angle_rad: float, /):
        if spec.axis not in _AXES:
            raise ConfigError(f"orthosis: axis {spec.axis!r}; expected one of 'x', 'y', 'z' (the flexion axis of the "
                              "knee joint's child frame; 'z' in the 18-segment model)")
        self.spec = spec
        #: multiplies the torque law (1: the device as specified; a prediction's continuation ramps it)
        self.gain = 1.0
        self.engine = engine
        self.nv = int(engine.nv)
        self.lock = float(lock_angle_rad)
        _quat_slice(engine, spec.knee)
        self.vs = np.arange(self.nv)[engine.joint_groups[spec.knee]]
        if spec.lock_trigger not in ("heel", "foot"):
            raise ConfigError(f"orthosis: lock_trigger {spec.lock_trigger!r}; expected \"heel\" or \"foot\"")
        if spec.lock_trigger == "heel":
            heel = tuple(s for s in contact.spheres if s.body in tuple(foot) and s.name.startswith("heel"))
            if not heel:
                raise ConfigError(f"orthosis: lock_trigger = \"heel\" needs a contact sphere named heel* on the "
                                  f"{spec.side!r} foot {tuple(foot)}; the model has "
                                  f"{[s.name for s in contact.spheres]} — name the heel sphere or set lock_trigger "
                                  "= \"foot\"")
            contact = replace(contact, spheres=heel)
        self._foot = _Dynamics(engine, contact, {spec.side: tuple(foot)})
        self._n = np.asarray(contact.floor.normal, float)

    def angle(self, q, /):
        """``(θ, g, G)`` of the knee (:func:`knee_flexion_angle`)."""
        return knee_flexion_angle(self.engine, q, joint=self.spec.knee, axis=self.spec.axis)

    def normal_force(self, q, v, /, derivatives: bool = False):
        """``F_n`` [N] of the foot's contact (floor normal); with ``derivatives`` ``(F_n, ∂/∂q (nv,), ∂/∂v (nv,))``."""
        side = self.spec.side
        cd = self._foot.per_side[side]
        if not derivatives:
            return float(self._n @ self._foot.grf(q, {side: cd.generalized_forces(q, v)})[side])
        t, dq, dv = cd.generalized_force_derivatives(q, v)
        F, Fq, Fv = self._foot.grf_derivatives(q, {side: t}, {side: dq}, {side: dv})[side]
        return float(self._n @ F), self._n @ Fq, self._n @ Fv

    def state(self, q, v, /) -> dict:
        """``theta`` [rad], ``theta_dot`` [rad/s], ``fn`` [N], ``switch`` [1], ``torque`` [N·m], ``power`` [W]."""
        th, g, _ = self.angle(q)
        thd = float(g @ np.asarray(v)[self.vs])
        fn = self.normal_force(q, v)
        s, _ = self.spec.switch(fn)
        T = self.gain * float(self.spec.torque(th, thd, fn, self.lock))
        return {"theta": th, "theta_dot": thd, "fn": fn, "switch": float(s), "torque": T, "power": T * thd}

    def generalized_forces(self, q, v, /) -> np.ndarray:
        """``τ_d`` (nv,) [N·m]: ``T g`` on the knee's velocity coordinates."""
        th, g, _ = self.angle(q)
        thd = float(g @ np.asarray(v)[self.vs])
        T = self.gain * float(self.spec.torque(th, thd, self.normal_force(q, v), self.lock))
        out = np.zeros(self.nv)
        out[self.vs] = T * g
        return out

    def generalized_force_derivatives(self, q, v, /) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(τ_d, ∂τ_d/∂q, ∂τ_d/∂v)``: (nv,), (nv, nv), (nv, nv); ``∂/∂q`` on the manifold."""
        sp, vs, nv = self.spec, self.vs, self.nv
        v = np.asarray(v, float)
        th, g, G = self.angle(q)
        om = v[vs]
        thd = float(g @ om)
        fn, fq, fv = self.normal_force(q, v, derivatives=True)
        s, ds = sp.switch(fn)
        K, D = self.gain * sp.stiffness_Nm_per_rad, self.gain * sp.damping_Nms_per_rad
        inner = K * (th - self.lock) + D * thd
        T = -float(s) * inner
        Tq = -float(ds) * inner * fq
        Tv = -float(ds) * inner * fv
        Tq[vs] += -float(s) * (K * g + D * (G.T @ om))
        Tv[vs] += -float(s) * D * g
        tau = np.zeros(nv)
        tau[vs] = T * g
        dq = np.zeros((nv, nv))
        dv = np.zeros((nv, nv))
        dq[vs] = np.outer(g, Tq)
        dq[np.ix_(vs, vs)] += T * G
        dv[vs] = np.outer(g, Tv)
        return tau, dq, dv


def add_device_mass(engine, spec: OrthosisSpec, /):
    """The engine with the device's mass (and inertia) added to the shank of ``spec.side``.

    The shank is the child body of the knee joint. Combined: ``m' = m + m_d``, ``c' = (m c + m_d c_d) / m'``,
    ``I' = I + m (|c − c'|² 1 − (c − c')(c − c')ᵀ) + I_d + m_d (|c_d − c'|² 1 − (c_d − c')(c_d − c')ᵀ)`` (about
    ``c'``, shank axes). Returns ``engine`` itself when ``mass_kg`` is 0 and no inertia is given.
    """
    if spec.mass_kg == 0 and spec.inertia_kg_m2 is None:
        return engine
    model = getattr(engine, "spec", None)
    if model is None or not hasattr(model, "segments"):
        raise ConfigError(f"orthosis mass: engine {engine.name!r} has no segment model spec to add the device to; use "
                          "the 18-segment model (biodyn id --model 18seg)")
    body = engine.coordinate_bodies[int(np.arange(engine.nv)[engine.joint_groups[spec.knee]][0])]
    seg = model.segment(body)
    m, c, Ic = float(seg.mass), np.array(seg.com, float), np.array(seg.inertia, float)
    md = float(spec.mass_kg)
    cd = c.copy() if spec.com_m is None else np.array(spec.com_m, float)
    Id = np.zeros((3, 3)) if spec.inertia_kg_m2 is None else np.diag(np.array(spec.inertia_kg_m2, float))
    mt = m + md
    cn = (m * c + md * cd) / mt

    def shift(mass, r):
        return mass * (float(r @ r) * np.eye(3) - np.outer(r, r))

    In = Ic + shift(m, c - cn) + Id + shift(md, cd - cn)
    new = replace(seg, mass=mt, com=tuple(float(x) for x in cn), inertia=tuple(tuple(float(x) for x in row)
                                                                                for row in In))
    segments = tuple(new if s.name == body else s for s in model.segments)
    return type(engine).from_spec(replace(model, segments=segments, mass_kg=float(model.mass_kg)),
                                  name=engine.name)


def device_energy(time, theta, theta_dot, fn, spec: OrthosisSpec, lock_angle_rad: float, /) -> dict:
    """The device's energy terms along a trajectory (trapezoidal quadrature on the samples).

    Parameters
    ----------
    time : (K,) ndarray [s]
    theta, theta_dot : (K,) ndarray [rad], [rad/s]
    fn : (K,) ndarray [N]
        The foot's normal contact force.
    spec : OrthosisSpec
    lock_angle_rad : float [rad]

    Returns
    -------
    dict
        ``work_J`` (``∫ T θ̇ dt``, the device's work on the body), ``stored_change_J`` (``ΔE_s``),
        ``dissipated_J`` (``∫ σ D θ̇² dt`` ≥ 0), ``switching_J`` (``∫ ½ σ̇ K (θ − θ₀)² dt``, ``σ̇`` by differences),
        ``closure_J`` (``work + ΔE_s + dissipated − switching``: zero in continuous time; here the quadrature error),
        ``positive_work_J``, ``negative_work_J``, ``peak_torque_Nm``, ``peak_power_W``.
    """
    t = np.asarray(time, float)
    th, thd, f = (np.asarray(a, float) for a in (theta, theta_dot, fn))
    s, _ = spec.switch(f)
    K, D = spec.stiffness_Nm_per_rad, spec.damping_Nms_per_rad
    T = spec.torque(th, thd, f, lock_angle_rad)
    P = T * thd
    e2 = (th - lock_angle_rad) ** 2
    Es = 0.5 * s * K * e2
    sdot = np.gradient(s, t)
    work = float(np.trapezoid(P, t))
    diss = float(np.trapezoid(s * D * thd**2, t))
    sw = float(np.trapezoid(0.5 * sdot * K * e2, t))
    dEs = float(Es[-1] - Es[0])
    return {"work_J": work, "stored_change_J": dEs, "dissipated_J": diss, "switching_J": sw,
            "closure_J": work + dEs + diss - sw, "positive_work_J": float(np.trapezoid(np.maximum(P, 0), t)),
            "negative_work_J": float(np.trapezoid(np.minimum(P, 0), t)), "peak_torque_Nm": float(np.abs(T).max()),
            "peak_power_W": float(np.abs(P).max())}
