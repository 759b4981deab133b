"""Pinocchio models built from biodyn's engine-neutral specs (:mod:`biodyn.models`).

* :func:`build_pinocchio_model` — a :class:`~biodyn.models.segments18.ModelSpec` tree (free-flyer root, spherical
  joints, one BODY frame per segment); :func:`build_18seg` the seed-1 18-segment engine.
* :func:`build_pinocchio_planar_model` — a :class:`~biodyn.models.planar.PlanarChainModel` (revolute-Z chain fixed at
  the ankle).

:meth:`PinocchioEngine.from_spec <biodyn.engines.PinocchioEngine.from_spec>` picks the builder for a spec.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from biodyn.models.segments18 import Geometry, ModelSpec, segments18_spec

if TYPE_CHECKING:  # pragma: no cover
    from biodyn.anthropometry.vaughan import LowerLimbMeasurements
    from biodyn.engines._pinocchio import PinocchioEngine
    from biodyn.models.planar import PlanarChainModel

__all__ = ["build_pinocchio_model", "build_18seg", "build_pinocchio_planar_model"]


def build_pinocchio_model(spec: ModelSpec, /, *, gravity=None) -> "pin.Model":
    """A Pinocchio model of ``spec``: free-flyer root, spherical joints, one BODY frame per segment.

    Parameters
    ----------
    spec : ModelSpec
    gravity : (3,) array_like, optional
        Overrides ``spec.gravity`` [m/s²].

    Returns
    -------
    pinocchio.Model
        Joint names ``spec.segments[i].joint``; body frames named after the segments; nq = 7 + 4·(n−1),
        nv = 6 + 3·(n−1).
    """
    model = pin.Model()
    model.name = spec.name
    jid: dict[str, int] = {}
    fid: dict[str, int] = {}
    for s in spec.segments:
        if s.parent is None:
            jm = pin.JointModelFreeFlyer()
            parent_j, parent_f = 0, 0
        else:
            jm = pin.JointModelSpherical()
            parent_j, parent_f = jid[s.parent], fid[s.parent]
        j = model.addJoint(parent_j, jm, pin.SE3(np.eye(3), np.asarray(s.joint_offset)), s.joint)
        jfid = model.addJointFrame(j, parent_f)
        model.appendBodyToJoint(j, pin.Inertia(s.mass, np.asarray(s.com), s.inertia_matrix), pin.SE3.Identity())
        fid[s.name] = model.addBodyFrame(s.name, j, pin.SE3.Identity(), jfid)
        jid[s.name] = j
    g = spec.gravity if gravity is None else gravity
    model.gravity = pin.Motion(np.asarray(g, dtype=float), np.zeros(3))
    return model


def build_18seg(*, height_m: float, mass_kg: float, sex: str = "male",
                measurements: LowerLimbMeasurements | None = None, leg_lengths=None, hip_width_m: float | None = None,
                geometry: Geometry = Geometry(), gravity=(0.0, -9.81, 0.0)) -> "PinocchioEngine":
    """The seed-1 18-segment, 57-DOF model as a :class:`~biodyn.engines.PinocchioEngine`.

    Parameters are those of :func:`segments18_spec`; the engine keeps the spec in ``engine.spec``.

    Examples
    --------
    >>> eng = build_18seg(height_m=1.82, mass_kg=85.0)
    >>> eng.nq, eng.nv, round(eng.total_mass, 9)
    (75, 57, 85.0)
    """
    from biodyn.engines._pinocchio import PinocchioEngine

    spec = segments18_spec(height_m=height_m, mass_kg=mass_kg, sex=sex, measurements=measurements,
                           leg_lengths=leg_lengths, hip_width_m=hip_width_m, geometry=geometry, gravity=gravity)
    return PinocchioEngine(build_pinocchio_model(spec), spec=spec)



def build_pinocchio_planar_model(model: "PlanarChainModel", /) -> "pin.Model":
    """The same n-link chain as a Pinocchio model (revolute-Z joints, base fixed at the ankle O_1).

    Segment frames: joint i at O_i, y along the segment, z out of the plane; gravity ``(0, -g, 0)``.
    ``pin.rnea(pm, data, θ, θ̇, θ̈)`` returns the joint moments M_z1..M_zn and ``data.f[1]`` the ankle wrench
    (joint-1 frame).
    """
    pm = pin.Model()
    pm.gravity.linear = np.array([0.0, -model.gravity, 0.0])
    parent = 0
    for i in range(model.n):
        place = pin.SE3(np.eye(3), np.array([0.0, model.lengths[i - 1] if i else 0.0, 0.0]))
        jid = pm.addJoint(parent, pin.JointModelRZ(), place, model.joint_names[i])
        inertia = pin.Inertia(model.masses[i], np.array([0.0, model.com_distances[i], 0.0]),
                              np.diag([1.0, 1.0, model.inertias[i]]))
        pm.appendBodyToJoint(jid, inertia, pin.SE3.Identity())
        parent = jid
    return pm
