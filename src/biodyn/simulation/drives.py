"""Drives of a forward-dynamics tracking simulation (Cuadrado et al. 2014, Sec. IV).

Every drive gives the 57 actuator efforts — the generalized forces ``tau`` (nv,) conjugate to ``v`` — as a function of
the time index ``k`` on the reference grid and the state ``(q, v)``:

* :class:`OpenLoopDrive` — ``tau = tau_ref(t)`` (method a: the inverse-dynamics reaction and torques as inputs);
* :class:`PDDrive` — ``tau = tau_ref(t) + K_p ⊙ e + K_d ⊙ ė`` (method b, eq. 7), gains :func:`table_i_gains`;
* :class:`ComputedTorqueDrive` — ``tau = ID(q, v, a_ref + c_d ė + c_p e)`` (method c, eqs. 8–10), c_d = 2√c_p.

The tracking error is taken on the manifold: ``e = difference(q, q_ref)`` (the tangent at ``q`` pointing to
``q_ref``; for a vector-space coordinate it is ``z_ref − z`` as in eq. 6) and ``ė = v_ref − v``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

from biodyn.errors import ConfigError, ShapeError

__all__ = [
    "OpenLoopDrive",
    "PDDrive",
    "ComputedTorqueDrive",
    "TableIGains",
    "table_i_gains",
    "coordinate_segments",
]


@dataclass(frozen=True)
class OpenLoopDrive:
    """Inverse-dynamics actuation replayed without feedback: ``tau(t) = tau_ref(t)``."""

    name: str = "open-loop"

    def make_rhs(self, ops, ref, /):
        """``rhs(k, q, v) -> (a, tau, e)`` on the reference grid ``ref`` (a :class:`ReferenceSamples`)."""
        fd, diff, Q, T = ops.fd, ops.difference, ref.q, ref.tau

        def rhs(k, q, v):
            tau = T[k]
            return fd(q, v, tau), tau, diff(q, Q[k])

        return rhs

    def feedback_gains(self, nv: int, /):
        """(g_q, g_v): ∂tau/∂q ≈ −diag(g_q), ∂tau/∂v = −diag(g_v) (zero for the open loop)."""
        return np.zeros(nv), np.zeros(nv)


@dataclass(frozen=True)
class PDDrive:
    """ID actuation plus a PD correction per actuator (Cuadrado et al. 2014, eq. 7).

    Parameters
    ----------
    kp : (nv,) ndarray [N/m or N·m/rad]
    kd : (nv,) ndarray [N·s/m or N·m·s/rad]
    """

    kp: np.ndarray
    kd: np.ndarray
    name: str = "pd"

    def make_rhs(self, ops, ref, /):
        """``rhs(k, q, v) -> (a, tau, e)``."""
        kp, kd = np.asarray(self.kp, float), np.asarray(self.kd, float)
        if kp.shape != (ops.nv,) or kd.shape != (ops.nv,):
            raise ShapeError(f"PD gains must have shape (nv,)=({ops.nv},); got kp {kp.shape}, kd {kd.shape}")
        fd, diff, Q, V, T = ops.fd, ops.difference, ref.q, ref.v, ref.tau

        def rhs(k, q, v):
            e = diff(q, Q[k])
            tau = T[k] + kp * e + kd * (V[k] - v)
            return fd(q, v, tau), tau, e

        return rhs

    def feedback_gains(self, nv: int, /):
        return np.asarray(self.kp, float), np.asarray(self.kd, float)


@dataclass(frozen=True)
class ComputedTorqueDrive:
    """Computed-torque control of every coordinate with one gain (Cuadrado et al. 2014, eqs. 8–10).

    Parameters
    ----------
    cp : float [1/s²]
        Proportional gain, the same for all coordinates.
    cd : float [1/s], optional
        Derivative gain; default ``2 √cp`` (critical damping, eq. 10).

    Notes
    -----
    ``a_cmd = a_ref + c_d (v_ref − v) + c_p difference(q, q_ref)``, ``tau = ID(q, v, a_cmd) = M a_cmd + h``; the
    simulation then computes ``a = FD(q, v, tau)``, which equals ``a_cmd`` up to round-off, so the closed-loop
    error obeys ``ë + c_d ė + c_p e = 0`` and the Newton Jacobian of an implicit step is the scalar
    ``1 + c_d h/2 + c_p h²/4`` (see :func:`biodyn.simulation.integrators.simulate`).
    """

    cp: float
    cd: float | None = None
    name: str = "ctc"
    closed_loop: bool = field(default=True, init=False)

    def __post_init__(self):
        if not (self.cp >= 0 and math.isfinite(self.cp)):
            raise ConfigError(f"computed-torque gain cp must be finite and >= 0 [1/s²]; got {self.cp}")
        if self.cd is None:
            object.__setattr__(self, "cd", 2.0 * math.sqrt(self.cp))

    def make_rhs(self, ops, ref, /):
        """``rhs(k, q, v) -> (a, tau, e)``."""
        fd, idyn, diff = ops.fd, ops.id, ops.difference
        Q, V, A = ref.q, ref.v, ref.a
        cp, cd = float(self.cp), float(self.cd)

        def rhs(k, q, v):
            e = diff(q, Q[k])
            tau = idyn(q, v, A[k] + cd * (V[k] - v) + cp * e)
            return fd(q, v, tau), tau, e

        return rhs

    def feedback_gains(self, nv: int, /):
        """Closed-loop gains: ∂a/∂q ≈ −c_p I, ∂a/∂v = −c_d I."""
        return np.full(nv, float(self.cp)), np.full(nv, float(self.cd))


def coordinate_segments(engine, /) -> tuple[tuple[str, ...], np.ndarray]:
    """Segment of each velocity coordinate and which coordinates are translations.

    Returns
    -------
    segments : tuple of str, length nv
        Body moved by each coordinate (Pinocchio: the body frame attached to the coordinate's joint).
    translational : (nv,) bool ndarray
        True for translations (free-flyer linear part, prismatic/translation joints) [m]; False for rotations [rad].

    Notes
    -----
    Without a Pinocchio model the engine's ``coordinate_names`` are used: the segment is the name up to its last
    ``_``, and a coordinate is translational when its suffix is ``tx``/``ty``/``tz`` or ``x``/``y``/``z``.
    """
    from biodyn.simulation._backend import find_pinocchio_model

    m = find_pinocchio_model(engine)
    nv = int(engine.nv)
    if m is not None:
        segs, trans = [""] * nv, np.zeros(nv, dtype=bool)
        body_of_joint = {}
        for f in m.frames:
            if str(f.type).endswith("BODY") and f.parentJoint not in body_of_joint:
                body_of_joint[f.parentJoint] = f.name
        for j in range(1, m.njoints):
            jm = m.joints[j]
            name = body_of_joint.get(j, m.names[j])
            sn = jm.shortname()
            for i in range(jm.idx_v, jm.idx_v + jm.nv):
                segs[i] = name
            if sn == "JointModelFreeFlyer":
                trans[jm.idx_v:jm.idx_v + 3] = True
            elif "Prismatic" in sn or sn == "JointModelTranslation" or sn.startswith("JointModelP"):
                trans[jm.idx_v:jm.idx_v + jm.nv] = True
        return tuple(segs), trans
    names = tuple(engine.coordinate_names)
    segs = tuple(n.rsplit("_", 1)[0] if "_" in n else n for n in names)
    suffix = [n.rsplit("_", 1)[-1].lower() for n in names]
    trans = np.array([s in ("tx", "ty", "tz", "x", "y", "z") for s in suffix])
    return segs, trans


@dataclass(frozen=True)
class TableIGains:
    """PD gains in the form of Cuadrado et al. (2014), Table I: ``k = ratio × K × m_segment``.

    Attributes
    ----------
    kp_base, kd_base : float
        ``K_p`` [1/s²] and ``K_d`` [1/s] (paper: 350 and 1).
    force_ratios_kp, force_ratios_kd : dict
        Ratios of the 3 root-force actuators by anatomical direction (paper: ap 1/1, ml 6/1, vertical 8/8).
    torque_ratio_kp, torque_ratio_kd : float
        Ratios of every segment-torque actuator (paper: 0.009 and 0.003).
    """

    kp_base: float = 350.0
    kd_base: float = 1.0
    force_ratios_kp: Mapping[str, float] = field(default_factory=lambda: {"ap": 1.0, "ml": 6.0, "vertical": 8.0})
    force_ratios_kd: Mapping[str, float] = field(default_factory=lambda: {"ap": 1.0, "ml": 1.0, "vertical": 8.0})
    torque_ratio_kp: float = 0.009
    torque_ratio_kd: float = 0.003


def table_i_gains(engine, /, *, segment_mass: Mapping[str, float] | None = None,
                  root_axes: Sequence[str] = ("ap", "vertical", "ml"), table: TableIGains = TableIGains(),
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Per-actuator PD gains ``(kp, kd)`` (nv,) in the form of Cuadrado et al. (2014), Table I.

    Parameters
    ----------
    engine : Engine
    segment_mass : dict, optional
        Mass [kg] of each segment; default from the Pinocchio model (mass carried by each joint).
    root_axes : 3 str
        Anatomical direction of the root translation coordinates 0, 1, 2 ("ap", "ml", "vertical"); default for a
        root frame with x forward, y up, z lateral (OpenSim and the 18-segment model).
    table : TableIGains
        Base gains and ratios (configurable; defaults are the paper's).

    Returns
    -------
    kp : (nv,) ndarray [N/m, N·m/rad]
    kd : (nv,) ndarray [N·s/m, N·m·s/rad]

    Notes
    -----
    Root translations use the root (pelvis) segment's mass; every rotational coordinate uses the mass of the segment
    it rotates. The paper's angles are absolute segment orientations; here they are the engine's coordinates (joint
    rotations for a tree model), so the same table acts on relative rotations.
    """
    from biodyn.simulation._backend import find_pinocchio_model

    segs, trans = coordinate_segments(engine)
    if segment_mass is None:
        m = find_pinocchio_model(engine)
        if m is None:
            raise ConfigError("segment_mass is required for an engine without a Pinocchio model: pass "
                              "segment_mass={segment name: mass [kg]}")
        segment_mass = {}
        for i, s in enumerate(segs):
            j = next(jj for jj in range(1, m.njoints) if m.joints[jj].idx_v <= i < m.joints[jj].idx_v + m.joints[jj].nv)
            segment_mass[s] = float(m.inertias[j].mass)
    missing = sorted({s for s in segs if s not in segment_mass})
    if missing:
        raise ConfigError(f"segment_mass lacks segments {missing}; it has {sorted(segment_mass)}")
    if sorted(root_axes) != ["ap", "ml", "vertical"]:
        raise ConfigError(f"root_axes must be a permutation of ('ap', 'ml', 'vertical'); got {tuple(root_axes)}")
    nv = int(engine.nv)
    kp, kd = np.empty(nv), np.empty(nv)
    it = iter(root_axes)
    for i in range(nv):
        mass = segment_mass[segs[i]]
        if trans[i]:
            axis = next(it, None)
            if axis is None:
                raise ConfigError("more than 3 translational coordinates: Table I has 3 root-force actuators")
            kp[i] = table.force_ratios_kp[axis] * table.kp_base * mass
            kd[i] = table.force_ratios_kd[axis] * table.kd_base * mass
        else:
            kp[i] = table.torque_ratio_kp * table.kp_base * mass
            kd[i] = table.torque_ratio_kd * table.kd_base * mass
    return kp, kd
