"""The Pinocchio engine: rigid-body dynamics of one immutable ``pin.Model`` with a private ``pin.Data``.

Conventions (those of :mod:`biodyn.engines`, made concrete for Pinocchio)
----------------------------------------------------------------------
* ``q`` (nq,) is Pinocchio's configuration (free-flyer: position + quaternion xyzw; spherical: quaternion);
  ``v`` (nv,) its tangent vector (free-flyer: [linear, angular] velocity in the *root body frame*; spherical:
  relative angular velocity in the *child* frame). ``q`` is moved only with :meth:`PinocchioEngine.integrate`.
* Every method taking ``q`` (or ``Q`` (N, nq) over frames) checks that its quaternions are of unit length,
  ``|‖quat‖ − 1| ≤ 1e-5`` (a non-unit quaternion gives wrong dynamics without any error; 1e-5 admits quaternions
  rounded to six decimals in a text file), and raises :class:`~biodyn.errors.NonUnitQuaternionError` naming the
  parameter, the frame, the joint and the norm. Single calls use ``pin.isNormalized`` (≈ 0.2 µs on the 57-DOF
  model), batches one numpy pass over all frames; internal calls on already checked arrays skip the check.
* Generalized forces ``tau`` (nv,) are conjugate to ``v``: for the free-flyer, the force [N] and moment [N·m]
  acting on the root body at its origin, in the root frame (the "pelvis residuals"); for a spherical joint the
  moment [N·m] exerted by the parent on the child, in the child frame.
* External wrenches (:class:`~biodyn.engines.ExternalWrench`) are converted to spatial forces in the
  local frame of the joint that carries ``applied_to``: with ``f``, ``m`` (about ``p``) in the ground frame,
  the wrench about the ground origin is ``(f, m + p × f)`` and the local one ``ⁱX₀* (f, m + p × f)``.
* Jacobians are (6, nv) with rows [linear; angular]. ``reference="world"`` is Pinocchio's WORLD (spatial
  velocity at the ground origin), ``"local"`` the body frame, ``"local_world_aligned"`` the velocity of the body
  origin in ground axes.

The engine is not thread-safe: use :meth:`PinocchioEngine.copy` per thread.
"""
from __future__ import annotations

import math
from functools import partial
from typing import Any, Iterable, Sequence

import numpy as np
import pinocchio as pin

from biodyn.engines._base import Engine, EngineOps, ExternalWrench, wrench_vectors
from biodyn.errors import ConfigError, DataGapError, ModelError, NonUnitQuaternionError, ShapeError
from biodyn.models.segments18 import ModelSpec

__all__ = ["PinocchioEngine"]

#: Largest accepted |‖quat‖ − 1| of a configuration's quaternions.
_QUAT_TOL = 1e-5
#: The same bounds on ‖quat‖² (the batch check compares squared norms: one pass less over the frames).
_QUAT_SQ_BOUNDS = ((1.0 - _QUAT_TOL) ** 2, (1.0 + _QUAT_TOL) ** 2)

_REFERENCE = {"world": pin.ReferenceFrame.WORLD, "local": pin.ReferenceFrame.LOCAL,
              "local_world_aligned": pin.ReferenceFrame.LOCAL_WORLD_ALIGNED}


def _coordinate_suffixes(joint: Any) -> tuple[str, ...]:
    short = joint.shortname()
    if short == "JointModelFreeFlyer":
        return ("tx", "ty", "tz", "rx", "ry", "rz")
    if short in ("JointModelSpherical", "JointModelSphericalZYX"):
        return ("rx", "ry", "rz")
    if short == "JointModelTranslation":
        return ("tx", "ty", "tz")
    if joint.nv == 1:
        return ("",)
    return tuple(f"{k}" for k in range(joint.nv))


class PinocchioEngine(Engine):
    """Engine on a Pinocchio model (see the module docstring for frames and sign conventions).

    Parameters
    ----------
    model : pinocchio.Model
        Treated as immutable; the engine never modifies it.
    name : str, optional
        Default ``model.name``.
    spec : object, optional
        The pure-data description the model was built from (e.g. a
        :class:`~biodyn.models.segments18.ModelSpec`), kept as ``engine.spec``.
    require : iterable of str, keyword-only
        Capabilities (:data:`biodyn.engines.CAPABILITIES`) checked now: :class:`~biodyn.errors.ModelError` if the
        model lacks one (e.g. ``"floating_base"`` without a free-flyer root).

    Examples
    --------
    >>> from biodyn.engines import build_18seg
    >>> eng = build_18seg(height_m=1.75, mass_kg=70.0)
    >>> q = eng.neutral(); v = np.zeros(eng.nv)
    >>> tau = eng.inverse_dynamics(q, v, np.zeros(eng.nv))
    >>> bool(np.allclose(eng.forward_dynamics(q, v, tau), 0.0, atol=1e-9))
    True
    """

    def __init__(self, model: "pin.Model", /, *, name: str | None = None, spec: Any = None,
                 require: Iterable[str] = ()):
        self._model = model
        self._data = model.createData()
        self.name = name or model.name or "pinocchio"
        self.nq = int(model.nq)
        self.nv = int(model.nv)
        self.spec = spec
        names: list[str] = []
        for j in range(1, model.njoints):
            jn = model.names[j]
            names += [f"{jn}_{s}" if s else jn for s in _coordinate_suffixes(model.joints[j])]
        self._coordinate_names = tuple(names)
        # frames by name: (parent joint, placement in it); a BODY frame wins over a joint frame of the same name
        self._frames: dict[str, tuple[int, Any]] = {}
        bodies: dict[str, int] = {}
        for fr in model.frames:
            if fr.name not in self._frames or fr.type == pin.FrameType.BODY:
                self._frames[fr.name] = (int(fr.parentJoint), fr.placement)
            if fr.type == pin.FrameType.BODY:
                bodies[fr.name] = int(fr.parentJoint)
        if not bodies:  # a model without body frames: each joint's body is named after the joint
            for j in range(1, model.njoints):
                bodies[model.names[j]] = j
                self._frames.setdefault(model.names[j], (j, pin.SE3.Identity()))
        self._body_joint = bodies
        self._body_names = tuple(bodies)
        self._zero_fext = pin.StdVec_Force()
        for _ in range(model.njoints):
            self._zero_fext.append(pin.Force.Zero())
        self._identity_placement = [bool(np.array_equal(X.rotation, np.eye(3))) for X in model.jointPlacements]
        # q indices (k, 4) of the quaternions (x, y, z, w) of the free-flyer and spherical joints, and their joints
        quats = [(j, model.joints[j].idx_q + (3 if model.joints[j].nq == 7 else 0)) for j in range(1, model.njoints)
                 if model.joints[j].shortname() in ("JointModelFreeFlyer", "JointModelSpherical")]
        self._quat_q = np.array([np.arange(i, i + 4) for _, i in quats], dtype=np.intp).reshape(-1, 4)
        self._quat_joint = tuple(model.names[j] for j, _ in quats)
        self._init_trial_terms()
        self._require(require)

    def _init_trial_terms(self) -> None:
        """Index tables of the tree used by the trajectory methods (the model is immutable: built once)."""
        m = self._model
        self._free_flyer = (m.njoints >= 2 and m.joints[1].shortname() == "JointModelFreeFlyer"
                            and m.joints[1].idx_v == 0)
        self._pools: dict[int, Any] = {}
        self._memo: dict[str, tuple] = {}
        joint_cols = {j: np.arange(m.joints[j].idx_v, m.joints[j].idx_v + m.joints[j].nv) for j in range(1, m.njoints)}
        self._support_mask = np.zeros((m.njoints, m.nv), dtype=bool)  # v-columns of the path root -> joint
        for j in range(1, m.njoints):
            for s in m.supports[j]:
                if s > 0:
                    self._support_mask[j, joint_cols[s]] = True
        self._joint_names = tuple(m.names[j] for j in range(1, m.njoints))
        self._joint_slices = {j: slice(int(c[0]), int(c[-1]) + 1) for j, c in joint_cols.items()}
        self._col_to_joint = np.zeros((m.nv, m.njoints - 1))
        for j, cols in joint_cols.items():
            self._col_to_joint[cols, j - 1] = 1.0
        self._minus_children = np.eye(m.njoints - 1)  # T = w (I − C): column p minus its children's columns
        for j in range(1, m.njoints):
            p = int(m.parents[j])
            if p > 0:
                self._minus_children[j - 1, p - 1] = -1.0
        body_of_joint: dict[int, str] = {}
        for f in m.frames:
            if f.type == pin.FrameType.BODY and int(f.parentJoint) not in body_of_joint:
                body_of_joint[int(f.parentJoint)] = f.name
        segs, trans = [""] * m.nv, np.zeros(m.nv, dtype=bool)
        for j in range(1, m.njoints):
            jm = m.joints[j]
            sn = jm.shortname()
            for i in range(jm.idx_v, jm.idx_v + jm.nv):
                segs[i] = body_of_joint.get(j, m.names[j])
            if sn == "JointModelFreeFlyer":
                trans[jm.idx_v:jm.idx_v + 3] = True
            elif "Prismatic" in sn or sn == "JointModelTranslation" or sn.startswith("JointModelP"):
                trans[jm.idx_v:jm.idx_v + jm.nv] = True
        self._coordinate_bodies = tuple(segs)
        self._translational = trans
        self._segment_masses = {body_of_joint.get(j, m.names[j]): float(m.inertias[j].mass)
                                for j in range(1, m.njoints)}

    @classmethod
    def from_spec(cls, spec: Any, /, *, gravity=None, name: str | None = None,
                  require: Iterable[str] = ()) -> "PinocchioEngine":
        """The engine of an engine-neutral model spec (:mod:`biodyn.models`).

        Parameters
        ----------
        spec : ModelSpec or PlanarChainModel
            A segment tree (:func:`biodyn.models.segments18_spec`: free-flyer root, spherical joints) or a planar
            n-link chain (revolute-Z joints fixed at the ankle).
        gravity : (3,) array_like, keyword-only
            Overrides the spec's gravity [m/s²] (segment trees only).
        name, require
            As for the constructor.
        """
        from biodyn.engines._pinocchio_build import build_pinocchio_model, build_pinocchio_planar_model
        from biodyn.models.planar import PlanarChainModel  # here: the 18-segment path does not load it

        if isinstance(spec, ModelSpec):
            return cls(build_pinocchio_model(spec, gravity=gravity), name=name, spec=spec, require=require)
        if isinstance(spec, PlanarChainModel):
            if gravity is not None:
                raise ConfigError("gravity= is not accepted for a PlanarChainModel (its gravity is model.gravity "
                                  "[m/s²] along -y); set it in the model")
            return cls(build_pinocchio_planar_model(spec), name=name, spec=spec, require=require)
        raise ConfigError(f"PinocchioEngine.from_spec needs a ModelSpec or a PlanarChainModel, found "
                          f"{type(spec).__name__}")

    # ------------------------------------------------------------------ description
    @property
    def model(self) -> "pin.Model":
        """The (immutable) Pinocchio model."""
        return self._model

    @property
    def data(self) -> "pin.Data":
        """The private workspace (read results of the last call; do not share across threads)."""
        return self._data

    @property
    def coordinate_names(self) -> tuple[str, ...]:
        """Names of the nv velocity coordinates, ``<joint>_<tx|ty|tz|rx|ry|rz>``."""
        return self._coordinate_names

    @property
    def body_names(self) -> tuple[str, ...]:
        """Names of the bodies (Pinocchio BODY frames), in model order."""
        return self._body_names

    @property
    def total_mass(self) -> float:
        """Total mass [kg]."""
        return float(pin.computeTotalMass(self._model))

    @property
    def gravity(self) -> np.ndarray:
        """(3,) gravity acceleration in ground [m/s²]."""
        return np.array(self._model.gravity.linear)

    @property
    def body_masses(self) -> dict[str, float]:
        """Mass [kg] carried by each joint, keyed by the first body frame on it (the segment its coordinates move)."""
        return dict(self._segment_masses)

    @property
    def coordinate_bodies(self) -> tuple[str, ...]:
        """(nv) body moved by each coordinate: the first body frame attached to the coordinate's joint."""
        return self._coordinate_bodies

    @property
    def translational(self) -> np.ndarray:
        """(nv,) bool: free-flyer linear part, prismatic and translation joints."""
        return self._translational.copy()

    @property
    def base_indices(self) -> np.ndarray | None:
        """``arange(6)`` when the first joint is a free-flyer (the base), else ``None``."""
        return np.arange(6) if self._free_flyer else None

    @property
    def up(self) -> np.ndarray:
        """(3,) unit vertical opposite to gravity (``z`` when gravity is zero)."""
        g = np.asarray(self._model.gravity.linear, float)
        return -g / np.linalg.norm(g) if np.linalg.norm(g) > 0 else np.array([0.0, 0.0, 1.0])

    @property
    def dof_support_mask(self) -> np.ndarray:
        """(nv, nv): ``mask[k, j] = 1`` when dof ``j``'s joint is on the path root → dof ``k``'s joint (included)."""
        m = self._model
        joint_of = np.empty(self.nv, dtype=int)
        for j in range(1, m.njoints):
            jm = m.joints[j]
            joint_of[jm.idx_v:jm.idx_v + jm.nv] = j
        sup = np.zeros((m.njoints, m.njoints), dtype=bool)  # sup[a, b]: joint b on the path root → a
        for a in range(m.njoints):
            sup[a, [int(i) for i in m.supports[a]]] = True
        return sup[joint_of[:, None], joint_of[None, :]].astype(float)

    @property
    def joint_groups(self) -> dict[str, slice | np.ndarray]:
        """Joint name → slice of its velocity coordinates (three for a spherical joint, six for the free-flyer)."""
        return {self._joint_names[j - 1]: sl for j, sl in self._joint_slices.items()}

    def has(self, capability: str, /) -> bool:
        if capability in ("floating_base", "free_flyer_base"):
            return self._free_flyer
        return super().has(capability)

    def _missing_hint(self, cap: str, /) -> str:
        if cap in ("floating_base", "free_flyer_base"):
            m = self._model
            return (f"model {m.name!r}: 3D inverse dynamics with a base needs a free-flyer as the first joint (found "
                    f"{m.joints[1].shortname() if m.njoints > 1 else 'no joint'}); build the model with the pelvis on "
                    "pin.JointModelFreeFlyer()")
        return super()._missing_hint(cap)

    def copy(self) -> "PinocchioEngine":
        """An engine on the same (shared, immutable) model with its own workspace."""
        return PinocchioEngine(self._model, name=self.name, spec=self.spec)

    def with_gravity(self, gravity, /) -> "PinocchioEngine":
        """A new engine on a copy of the model with ``gravity`` (3,) [m/s²] (e.g. a rotated lab frame)."""
        g = _as_float(gravity, "gravity", "(3,) [m/s²]")
        if g.shape != (3,) or not np.isfinite(g).all():
            raise ShapeError(f"gravity must be 3 finite numbers (3,) [m/s²] in ground axes; got {gravity!r}")
        m = self._model.copy()
        m.gravity = pin.Motion(g, np.zeros(3))
        return PinocchioEngine(m, name=self.name, spec=self.spec)

    def body_index(self, name: str, /) -> int:
        """Pinocchio joint index carrying body ``name``."""
        try:
            return self._body_joint[name]
        except KeyError:
            raise ConfigError(f"body {name!r} is not in model {self.name!r}; bodies: {list(self._body_names)}"
                              ) from None

    def _frame(self, name: str, /) -> tuple[int, Any]:
        """(parent joint, placement) of frame ``name`` (bodies, joints and operational frames)."""
        try:
            return self._frames[name]
        except KeyError:
            raise ConfigError(f"frame {name!r} is not in model {self.name!r}; bodies: {list(self._body_names)}"
                              ) from None

    # ------------------------------------------------------------------ checks
    def _q(self, q, what: str = "q", *, unit: bool = True) -> np.ndarray:
        q = _as_float(q, what, f"(nq,)=({self.nq},)")
        if q.shape != (self.nq,):
            hint = " (did you pass v?)" if q.shape == (self.nv,) else ""
            raise ShapeError(f"{what} must have shape (nq,)=({self.nq},) for model {self.name!r}; got {q.shape}{hint}")
        if unit and self._quat_q.size and not pin.isNormalized(self._model, q, _QUAT_TOL):
            self._check_quaternions(q, what)
        return q

    def _Q(self, Q, /) -> np.ndarray:
        """``Q`` (N, nq) checked: shape and unit quaternions in every frame."""
        Q = _as_float(Q, "Q", f"(N, nq)=(N, {self.nq})")
        if Q.ndim != 2 or Q.shape[1] != self.nq:
            raise ShapeError(f"Q must have shape (N, nq)=(N, {self.nq}) for model {self.name!r}; got {Q.shape}")
        self._check_quaternions(Q, "Q")
        return Q

    def _check_quaternions(self, Q: np.ndarray, what: str, /) -> None:
        """Raise NonUnitQuaternionError at the first quaternion of ``Q`` ((nq,) or (N, nq)) off unit length.

        Non-finite quaternions pass here: the dynamics name NaN/Inf inputs themselves (DataGapError).
        """
        if not self._quat_q.size:
            return
        X = Q[..., self._quat_q]  # (..., k, 4)
        sq = np.einsum("...i,...i->...", X, X)  # squared norms: |norm - 1| > tol  <=>  norm² outside the bounds
        bad = (sq < _QUAT_SQ_BOUNDS[0]) | (sq > _QUAT_SQ_BOUNDS[1])
        if not bad.any():
            return
        norm = np.sqrt(sq)
        if Q.ndim == 1:
            k = int(np.flatnonzero(bad)[0])
            where, found, rest = "", norm[k], ""
            fix = f"normalize it first (engine.normalize({what}))"
        else:
            frames = np.flatnonzero(bad.any(axis=1))
            f = int(frames[0])
            k = int(np.flatnonzero(bad[f])[0])
            where, found = f" at frame {f}", norm[f, k]
            rest = f"; {frames.size} of {Q.shape[0]} frames have a non-unit quaternion"
            fix = f"normalize every frame first (np.array([engine.normalize(q) for q in {what}]))"
        i = int(self._quat_q[k, 0])
        index = f"{what}[{i}:{i + 4}]" if Q.ndim == 1 else f"{what}[{f}, {i}:{i + 4}]"
        raise NonUnitQuaternionError(
            f"{what}{where} (model {self.name!r}): the quaternion (x, y, z, w) of joint {self._quat_joint[k]!r}, "
            f"{index}, has norm {found:.9g}{rest}; expected 1 (|norm - 1| <= {_QUAT_TOL:g}). A non-unit quaternion "
            f"gives wrong dynamics without any error: {fix}, and move configurations with engine.integrate(q, dq), "
            "never q + dq")

    def _v(self, v, what: str = "v") -> np.ndarray:
        v = _as_float(v, what, f"(nv,)=({self.nv},)")
        if v.shape != (self.nv,):
            raise ShapeError(f"{what} must have shape (nv,)=({self.nv},) for model {self.name!r}; got {v.shape}")
        return v

    @staticmethod
    def _points(bodies, points) -> np.ndarray:
        p = _as_float(points, "points", "(M, 3) [m]")
        if p.size != 3 * len(bodies):
            raise ShapeError(f"points must have shape (M, 3) with M = len(bodies) = {len(bodies)} (one body-frame "
                             f"point [m] per body); got {p.shape}")
        return p.reshape(len(bodies), 3)

    # ------------------------------------------------------------------ configuration space
    def neutral(self) -> np.ndarray:
        """Neutral configuration (nq,): root at the ground origin, all rotations identity."""
        return pin.neutral(self._model)

    def integrate(self, q: np.ndarray, dq: np.ndarray, /) -> np.ndarray:
        """Configuration reached from ``q`` by the displacement ``dq`` (nv,) (``pin.integrate``)."""
        return pin.integrate(self._model, self._q(q), self._v(dq, "dq"))

    def difference(self, q0: np.ndarray, q1: np.ndarray, /) -> np.ndarray:
        """Displacement (nv,) with ``integrate(q0, difference(q0, q1)) == q1`` (``pin.difference``)."""
        return pin.difference(self._model, self._q(q0, "q0"), self._q(q1, "q1"))

    def normalize(self, q: np.ndarray, /) -> np.ndarray:
        """``q`` with unit quaternions (any non-zero norm accepted)."""
        return pin.normalize(self._model, self._q(q, unit=False).copy())

    def random_configuration(self, rng: np.random.Generator, /, *, position_range_m: float = 1.0) -> np.ndarray:
        """A configuration with uniformly random rotations and root position in ±``position_range_m``."""
        q = np.zeros(self.nq)
        for j in range(1, self._model.njoints):
            jm = self._model.joints[j]
            i, n = jm.idx_q, jm.nq
            if n == 7:
                q[i:i + 3] = rng.uniform(-position_range_m, position_range_m, 3)
                quat = rng.normal(size=4)
                q[i + 3:i + 7] = quat / np.linalg.norm(quat)
            elif n == 4:
                quat = rng.normal(size=4)
                q[i:i + 4] = quat / np.linalg.norm(quat)
            else:
                lo = np.maximum(self._model.lowerPositionLimit[i:i + n], -np.pi)
                hi = np.minimum(self._model.upperPositionLimit[i:i + n], np.pi)
                q[i:i + n] = rng.uniform(lo, hi)
        return q

    # ------------------------------------------------------------------ dynamics
    def mass_matrix(self, q: np.ndarray, /) -> np.ndarray:
        """Joint-space inertia matrix M(q), (nv, nv), symmetric (``pin.crba``)."""
        return self._mass_matrix(self._q(q))

    def _mass_matrix(self, q: np.ndarray, /) -> np.ndarray:
        M = pin.crba(self._model, self._data, q)
        return np.triu(M) + np.triu(M, 1).T

    def bias_forces(self, q: np.ndarray, v: np.ndarray, /) -> np.ndarray:
        """h(q, v) = C(q, v) v + g(q) (nv,) [N, N·m] (``pin.nonLinearEffects``)."""
        return pin.nonLinearEffects(self._model, self._data, self._q(q), self._v(v)).copy()

    def gravity_forces(self, q: np.ndarray, /) -> np.ndarray:
        """g(q) (nv,) [N, N·m] (``pin.computeGeneralizedGravity``)."""
        return pin.computeGeneralizedGravity(self._model, self._data, self._q(q)).copy()

    def external_forces(self, q: np.ndarray, external: Sequence[ExternalWrench], /, *,
                        kinematics_done: bool = False) -> "pin.StdVec_Force":
        """Pinocchio ``fext`` (one ``pin.Force`` per joint, joint-local frames) for ``external`` at ``q``.

        Parameters
        ----------
        q : (nq,) ndarray
        external : sequence of ExternalWrench
        kinematics_done : bool
            Set when ``forwardKinematics(q)`` was just run on :attr:`data` (skips it).

        Notes
        -----
        All frame changes are Pinocchio SE3 actions (C++): ``(f, m)`` about ``p`` → about the ground origin by
        ``SE3(I, p)``, then into the joint frame by ``oMiⱼ⁻¹``.
        """
        return self._fext(q if kinematics_done else self._q(q), external, kinematics_done=kinematics_done)

    def _fext(self, q: np.ndarray, external: Sequence[ExternalWrench], /, *,
              kinematics_done: bool) -> "pin.StdVec_Force":
        """:meth:`external_forces` on a checked ``q``."""
        model, data = self._model, self._data
        if not kinematics_done:
            pin.forwardKinematics(model, data, q)
        fext = pin.StdVec_Force(self._zero_fext)
        for w in external:
            j = self.body_index(w.applied_to)
            fext[j] = fext[j] + data.oMi[j].actInv(self._wrench_at_origin(w))
        return fext

    def _frame_placement_current(self, name: str) -> "pin.SE3":
        """Placement of frame ``name`` from the joint placements currently in :attr:`data`."""
        j, X = self._frame(name)
        return self._data.oMi[j] * X

    def _wrench_at_origin(self, w: ExternalWrench) -> "pin.Force":
        """Spatial force of ``w`` at the ground origin in ground axes (joint placements in :attr:`data`)."""
        f, m, p = wrench_vectors(w)
        F = pin.Force(f, m)
        if w.expressed_in != "ground":
            F = pin.SE3(self._frame_placement_current(w.expressed_in).rotation, np.zeros(3)).act(F)
        if w.point_expressed_in != "ground":
            p = self._frame_placement_current(w.point_expressed_in).act(p)
        return pin.SE3(np.eye(3), p).act(F)

    def inverse_dynamics(self, q, v, a, /, *, external: Sequence[ExternalWrench] = ()) -> np.ndarray:
        """tau = M(q) a + h(q, v) − Σ J_iᵀ f_ext,i (nv,) [N, N·m] (``pin.rnea``)."""
        return self._call(pin.rnea, self._q(q), self._v(v), self._v(a, "a"), external).copy()

    def forward_dynamics(self, q, v, tau, /, *, external: Sequence[ExternalWrench] = ()) -> np.ndarray:
        """a = M(q)⁻¹ (tau + Σ J_iᵀ f_ext,i − h(q, v)) (nv,) [m/s², rad/s²] (``pin.aba``)."""
        return self._call(pin.aba, self._q(q), self._v(v), self._v(tau, "tau"), external).copy()

    def _call(self, fun, q, v, x, external):
        """``fun(model, data, q, v, x[, fext])`` on checked arrays.

        For the Pinocchio algorithms that take optional external forces.
        """
        if not external:
            out = fun(self._model, self._data, q, v, x)
        else:
            out = fun(self._model, self._data, q, v, x, self._fext(q, external, kinematics_done=False))
        if isinstance(out, np.ndarray) and not math.isfinite(out @ out):
            # one dot product per call: the inputs are only searched when the output is not finite
            _raise_non_finite(self.name, q=q, v=v, **{"a" if fun is pin.rnea else "tau": x})
        return out

    def inverse_mass_matrix(self, q: np.ndarray, /) -> np.ndarray:
        """M(q)⁻¹ (nv, nv), symmetric (``pin.computeMinverse``)."""
        Mi = pin.computeMinverse(self._model, self._data, self._q(q))
        return np.triu(Mi) + np.triu(Mi, 1).T

    def rnea_derivatives(self, q, v, a, /, *, external: Sequence[ExternalWrench] = ()
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(∂tau/∂q, ∂tau/∂v, ∂tau/∂a = M), each (nv, nv) (``pin.computeRNEADerivatives``).

        ∂/∂q is taken on the manifold: column k is d tau(integrate(q, ε e_k)) / dε at 0. External wrenches are
        held fixed *in the joint-local frames* (Pinocchio's convention); for ground-fixed loads the exact
        q-derivative also contains the rotation of the load into the moving frame, which this omits.
        """
        dq, dv, M = self._call(pin.computeRNEADerivatives, self._q(q), self._v(v), self._v(a, "a"), external)
        return dq.copy(), dv.copy(), np.triu(M) + np.triu(M, 1).T

    def aba_derivatives(self, q, v, tau, /, *, external: Sequence[ExternalWrench] = ()
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(∂a/∂q, ∂a/∂v, ∂a/∂tau = M⁻¹), each (nv, nv) (``pin.computeABADerivatives``).

        Same manifold and external-load conventions as :meth:`rnea_derivatives`.
        """
        dq, dv, Mi = self._call(pin.computeABADerivatives, self._q(q), self._v(v), self._v(tau, "tau"), external)
        return dq.copy(), dv.copy(), np.triu(Mi) + np.triu(Mi, 1).T

    def integrate_jacobian(self, q: np.ndarray, dq: np.ndarray, /) -> np.ndarray:
        """∂ integrate(q, dq) / ∂dq (nv, nv) in the tangent space at the result (``pin.dIntegrate``, ARG1)."""
        return pin.dIntegrate(self._model, self._q(q), self._v(dq, "dq"), pin.ArgumentPosition.ARG1)

    # ------------------------------------------------------------------ kinematics
    def body_placement(self, q: np.ndarray, body: str, /) -> tuple[np.ndarray, np.ndarray]:
        """(R (3, 3), p (3,)): orientation and origin of ``body`` (any frame name) in ground [m]."""
        pin.forwardKinematics(self._model, self._data, self._q(q))
        X = self._frame_placement_current(body)
        return X.rotation.copy(), X.translation.copy()

    frame_placement = body_placement

    def body_placements(self, q: np.ndarray, /) -> tuple[np.ndarray, np.ndarray]:
        """Placements of all bodies: R (nb, 3, 3), p (nb, 3) in ground, in :attr:`body_names` order."""
        pin.forwardKinematics(self._model, self._data, self._q(q))
        Xs = [self._frame_placement_current(b) for b in self._body_names]
        return np.array([X.rotation for X in Xs]), np.array([X.translation for X in Xs])

    def body_jacobian(self, q: np.ndarray, body: str, /, *, reference: str = "local_world_aligned") -> np.ndarray:
        """Jacobian (6, nv) of ``body`` (any frame name), rows [linear; angular]; see the module docstring."""
        if reference not in _REFERENCE:
            raise ConfigError(f"reference must be one of {list(_REFERENCE)}; got {reference!r}")
        pin.computeJointJacobians(self._model, self._data, self._q(q))
        pin.updateFramePlacements(self._model, self._data)
        j, X = self._frame(body)
        return pin.getFrameJacobian(self._model, self._data, j, X, _REFERENCE[reference]).copy()

    frame_jacobian = body_jacobian

    def point_positions(self, q: np.ndarray, bodies: Sequence[str], points, /) -> np.ndarray:
        """Ground positions (M, 3) [m] of body-fixed points ``points`` (M, 3) [m, body frames] on ``bodies``."""
        points = self._points(bodies, points)
        pin.forwardKinematics(self._model, self._data, self._q(q))
        out = np.empty_like(points)
        placed: dict[str, pin.SE3] = {}  # one placement per body, however many points it carries
        for k, b in enumerate(bodies):
            X = placed.get(b)
            if X is None:
                X = placed[b] = self._frame_placement_current(b)
            out[k] = X.act(points[k])
        return out

    def point_jacobians(self, q: np.ndarray, bodies: Sequence[str], points, /) -> tuple[np.ndarray, np.ndarray]:
        """Positions (M, 3) and linear-velocity Jacobians (M, 3, nv) in ground of body-fixed points.

        ``ṗ_k = J_k v``, with ``J_k = J_lin(o_b) − [R_b r_k]× J_ang`` from one ``computeJointJacobians``.
        """
        points = self._points(bodies, points)
        model, data = self._model, self._data
        pin.computeJointJacobians(model, data, self._q(q))
        pos = np.empty_like(points)
        J = np.empty((len(bodies), 3, self.nv))
        cache: dict[str, tuple[pin.SE3, np.ndarray, np.ndarray]] = {}  # placement and Jacobian, once per body
        S = np.zeros((3, 3))  # [p]×, refilled per point (the diagonal stays 0)
        for k, b in enumerate(bodies):
            if b not in cache:
                Jw = pin.getJointJacobian(model, data, self._frame(b)[0], pin.ReferenceFrame.WORLD)
                cache[b] = (self._frame_placement_current(b), Jw[:3], Jw[3:])
            X, J_lin, J_ang = cache[b]  # spatial (WORLD) Jacobian: v(point p) = v_O + ω × p
            p = X.act(points[k])
            pos[k] = p
            S[0, 1], S[0, 2], S[1, 0], S[1, 2], S[2, 0], S[2, 1] = -p[2], p[1], p[2], -p[0], -p[1], p[0]
            np.subtract(J_lin, S @ J_ang, out=J[k])
        return pos, J

    def centre_of_mass(self, q: np.ndarray, /) -> np.ndarray:
        """Whole-body centre of mass (3,) in ground [m]."""
        return pin.centerOfMass(self._model, self._data, self._q(q), False).copy()

    center_of_mass = centre_of_mass

    def centre_of_mass_jacobian(self, q: np.ndarray, /) -> np.ndarray:
        """Jacobian (3, nv) of the centre of mass in ground."""
        return pin.jacobianCenterOfMass(self._model, self._data, self._q(q), False).copy()

    # ------------------------------------------------------------------ batches over time (first axis)
    def _batch(self, Q, V, A) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        Q = np.asarray(Q, dtype=float)
        V = np.asarray(V, dtype=float)
        A = np.asarray(A, dtype=float)
        n = Q.shape[0] if Q.ndim == 2 else -1
        for nm, X, w in (("Q", Q, self.nq), ("V", V, self.nv), ("A", A, self.nv)):
            if X.ndim != 2 or X.shape != (n, w):
                raise ShapeError(f"{nm} must have shape (N, {w}) with the same N for Q, V, A (model "
                                 f"{self.name!r}); got Q {Q.shape}, V {V.shape}, A {A.shape}")
        self._check_quaternions(Q, "Q")
        return Q, V, A

    def joint_placements_batch(self, Q, /, *, joints: Sequence[int] | None = None
                               ) -> tuple[np.ndarray, np.ndarray]:
        """Placements of the joint frames over N frames: R (N, njoints, 3, 3), p (N, njoints, 3) in ground.

        Index 0 is the universe (identity). Free-flyer and spherical joints are composed in numpy over all frames at
        once (quaternion → matrix, then down the tree); other joint types fall back to ``pin.forwardKinematics``
        per frame. With ``joints`` only those joints and their ancestors are computed (the others are left
        unspecified).
        """
        return self._joint_placements(self._Q(Q), joints)

    def _joint_placements(self, Q: np.ndarray, joints, /) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`joint_placements_batch` on a checked ``Q``."""
        model = self._model
        N, nj = Q.shape[0], model.njoints
        R = np.empty((N, nj, 3, 3))
        p = np.empty((N, nj, 3))
        R[:, 0] = np.eye(3)
        p[:, 0] = 0.0
        if not self._numpy_fk_ok():
            for n in range(N):
                pin.forwardKinematics(model, self._data, Q[n])
                for j in range(1, nj):
                    R[n, j] = self._data.oMi[j].rotation
                    p[n, j] = self._data.oMi[j].translation
            return R, p
        need = range(1, nj) if joints is None else sorted(self._ancestors(joints))
        for j in need:
            jm, par, X = model.joints[j], model.parents[j], model.jointPlacements[j]
            i = jm.idx_q
            if jm.nq == 7:
                t_q, quat = Q[:, i:i + 3], Q[:, i + 3:i + 7]
            else:
                t_q, quat = None, Q[:, i:i + 4]
            Rq = _quat_to_matrix(quat)
            Rp = R[:, par] if self._identity_placement[j] else R[:, par] @ X.rotation  # parent ∘ placement
            R[:, j] = Rp @ Rq
            p[:, j] = p[:, par] + R[:, par] @ X.translation
            if t_q is not None:
                p[:, j] += np.einsum("nij,nj->ni", Rp, t_q)
        return R, p

    def _ancestors(self, joints) -> set[int]:
        out: set[int] = set()
        for j in joints:
            while j > 0 and j not in out:
                out.add(int(j))
                j = self._model.parents[j]
        return out

    def _numpy_fk_ok(self) -> bool:
        return all(self._model.joints[j].shortname() in ("JointModelFreeFlyer", "JointModelSpherical")
                   for j in range(1, self._model.njoints))

    def body_placements_batch(self, Q, /) -> tuple[np.ndarray, np.ndarray]:
        """Placements of all bodies over N frames: R (N, nb, 3, 3), p (N, nb, 3), :attr:`body_names` order."""
        Rj, pj = self.joint_placements_batch(Q)
        Rs, ps = [], []
        for b in self._body_names:
            j, X = self._frame(b)
            Rs.append(Rj[:, j] @ X.rotation)
            ps.append(pj[:, j] + Rj[:, j] @ X.translation)
        return np.stack(Rs, axis=1), np.stack(ps, axis=1)

    def point_positions_batch(self, Q, bodies: Sequence[str], points, /) -> np.ndarray:
        """Ground positions (N, M, 3) [m] over N frames of body-fixed points (M, 3) on ``bodies``."""
        points = self._points(bodies, points)
        R, p = self.body_placements_batch(Q)
        idx = [self._body_names.index(self._check_body(b)) for b in bodies]
        return p[:, idx] + np.einsum("nmij,mj->nmi", R[:, idx], points)

    def _check_body(self, b: str) -> str:
        self.body_index(b)
        return b

    def external_generalized_forces_batch(self, Q, external, /) -> np.ndarray:
        """Σ J_iᵀ f_ext,i over N frames (N, nv) [N, N·m] for time series of wrenches.

        See :meth:`inverse_dynamics_batch`; ``inverse_dynamics_batch(..., external=w) = ID − this``.
        """
        return self._external_generalized(self._Q(Q), external)

    def _external_generalized(self, Q: np.ndarray, external, /) -> np.ndarray:
        """:meth:`external_generalized_forces_batch` on a checked ``Q``."""
        N = Q.shape[0]
        loads = self._batch_loads(external, N)
        model = self._model
        used = [ld[0] for ld in loads] + [self._frame(f)[0] for ld in loads
                                           for f in ld[1:3] if f is not None]
        Rj, pj = self._joint_placements(Q, used)
        out = np.zeros((N, self.nv))
        for j_body, frame_f, frame_p, F, Mo, P in loads:
            if frame_f is not None:
                Rf, _ = self._frame_batch(Rj, pj, frame_f)
                F, Mo = np.einsum("nij,nj->ni", Rf, F), np.einsum("nij,nj->ni", Rf, Mo)
            if frame_p is not None:
                Rf, pf = self._frame_batch(Rj, pj, frame_p)
                P = pf + np.einsum("nij,nj->ni", Rf, P)
            m_O = Mo + _cross(P, F)  # moment about the ground origin
            j = j_body
            while j > 0:
                jm = model.joints[j]
                iv = jm.idx_v
                m_j = np.einsum("nji,nj->ni", Rj[:, j], m_O - _cross(pj[:, j], F))  # local, about joint origin
                if jm.nv == 6:
                    out[:, iv:iv + 3] += np.einsum("nji,nj->ni", Rj[:, j], F)
                    out[:, iv + 3:iv + 6] += m_j
                else:  # spherical: motion subspace [0; I] in the joint frame
                    out[:, iv:iv + 3] += m_j
                j = model.parents[j]
        return out

    def _frame_batch(self, Rj, pj, name: str):
        j, X = self._frame(name)
        return Rj[:, j] @ X.rotation, pj[:, j] + Rj[:, j] @ X.translation

    def inverse_dynamics_batch(self, Q, V, A, /, *, external=(), num_threads: int = 1) -> np.ndarray:
        """Inverse dynamics over N frames: tau (N, nv) for Q (N, nq), V (N, nv), A (N, nv).

        Parameters
        ----------
        external : sequence of biodyn.trial.Wrench
            Time series of wrenches (each (N, 3) force, moment about ``point``, point) with ``applied_to`` a body and
            ``expressed_in`` / ``point_expressed_in`` ``"ground"`` or a frame name. Rows with non-finite values are
            treated as zero wrench.

        Notes
        -----
        ``pin.rneaInParallel`` (C++ loop, ``num_threads`` threads; the result does not depend on them) gives
        M a + h for all frames; the external wrenches are
        subtracted as generalized forces ``Σ_j S_jᵀ ʲX₀* f_O`` over the joints supporting each loaded body, with the
        joint placements composed in numpy over all frames (:meth:`joint_placements_batch`).
        """
        Q, V, A = self._batch(Q, V, A)
        tau = self._rnea_parallel(Q, V, A, num_threads)
        if external:
            if not self._numpy_fk_ok():
                return self._inverse_dynamics_loop(Q, V, A, external)
            tau -= self._external_generalized(Q, external)
        return tau

    def _inverse_dynamics_loop(self, Q, V, A, external) -> np.ndarray:
        N = Q.shape[0]
        series = self._batch_loads(external, N)
        names = [w.applied_to for w in external]
        out = np.empty((N, self.nv))
        for n in range(N):
            ws = [ExternalWrench(body, F[n], Mo[n], P[n],
                                 expressed_in=fe or "ground", point_expressed_in=fp or "ground")
                  for body, (_, fe, fp, F, Mo, P) in zip(names, series)]
            out[n] = self._call(pin.rnea, Q[n], V[n], A[n], ws)
        return out

    def _batch_loads(self, external, N: int) -> list:
        loads = []
        for w in external:
            arrs = []
            for k in ("force", "moment", "point"):
                x = np.asarray(getattr(w, k), dtype=float)
                if x.shape != (N, 3):
                    raise ShapeError(f"external wrench {getattr(w, 'name', '') or w.applied_to!r}: {k} must have "
                                     f"shape (N, 3)=({N}, 3); got {x.shape}")
                arrs.append(x)
            bad = ~np.all(np.isfinite(np.hstack(arrs)), axis=1)
            arrs = [np.where(bad[:, None], 0.0, x) for x in arrs]
            fe = None if w.expressed_in == "ground" else w.expressed_in
            pe = None if w.point_expressed_in == "ground" else w.point_expressed_in
            for fr in (fe, pe):
                if fr is not None:
                    self._frame(fr)
            loads.append((self.body_index(w.applied_to), fe, pe, *arrs))
        return loads

    def _rnea_parallel(self, Q, V, A, num_threads: int = 1) -> np.ndarray:
        if num_threads < 1:
            raise ConfigError(f"num_threads must be >= 1, found {num_threads!r}")
        pool = self._pools.get(num_threads)
        if pool is None:
            pool = self._pools[num_threads] = pin.ModelPool(self._model, num_threads)
        tau = np.zeros((self.nv, Q.shape[0]), order="F")
        pin.rneaInParallel(num_threads, pool, np.asfortranarray(Q.T), np.asfortranarray(V.T), np.asfortranarray(A.T),
                           tau)
        return np.ascontiguousarray(tau.T)

    def forward_dynamics_batch(self, Q, V, T, /) -> np.ndarray:
        """Forward dynamics over N frames: a (N, nv) for Q (N, nq), V (N, nv), tau T (N, nv)."""
        Q, V, T = self._batch(Q, V, T)
        pool = self._pools.get(1)
        if pool is None:
            pool = self._pools[1] = pin.ModelPool(self._model, 1)
        a = np.zeros((self.nv, Q.shape[0]), order="F")
        pin.abaInParallel(1, pool, np.asfortranarray(Q.T), np.asfortranarray(V.T), np.asfortranarray(T.T), a)
        return np.ascontiguousarray(a.T)

    def mass_matrix_batch(self, Q, /) -> np.ndarray:
        """M(q) for N frames: (N, nv, nv)."""
        return np.array([self._mass_matrix(q) for q in self._Q(Q)])


    # ------------------------------------------------------------------ trial terms (first axis = frames)
    def check_configurations(self, Q, /, *, what: str = "q") -> np.ndarray:
        """``Q`` (N, nq) as a float array, its shape and unit quaternions checked.

        Its shape, and unit quaternions in every frame (one numpy pass, ``|‖quat‖ − 1| ≤ 1e-5``);
        :class:`~biodyn.errors.NonUnitQuaternionError` names ``what``, the first frame and joint off unit length, its
        norm and the count of such frames.
        """
        Q = _as_float(Q, what, f"(N, nq)=(N, {self.nq})")
        if Q.ndim != 2 or Q.shape[1] != self.nq:
            raise ShapeError(f"{what} must have shape (N, nq)=(N, {self.nq}) for model {self._model.name!r}; "
                             f"got {Q.shape}")
        self._check_quaternions(Q, what)
        return Q

    def _memoized(self, kind: str, Q: np.ndarray, compute):
        """Workspace memo of the last trajectory terms of ``kind`` (the same ``Q`` values give the stored result)."""
        hit = self._memo.get(kind)
        if hit is not None and hit[0].shape == Q.shape and np.array_equal(hit[0], Q):
            return hit[1]
        out = compute(Q)
        self._memo[kind] = (Q.copy(), out)
        return out

    def _world_jacobians(self, Q: np.ndarray, /) -> np.ndarray:
        """World joint Jacobian columns ``J`` (N, 6, nv).

        Those of the last :meth:`base_mass_rows_batch` on the same ``Q`` (``pin.computeCentroidalMap`` fills them), else
        one ``pin.computeJointJacobians`` per frame.
        """
        hit = self._memo.get("centroidal")
        if hit is not None and hit[0].shape == Q.shape and np.array_equal(hit[0], Q):
            return hit[1][0]
        return self._memoized("jacobians", Q, self._joint_jacobians)

    def _joint_jacobians(self, Q: np.ndarray, /) -> np.ndarray:
        m, d = self._model, self._data
        J = np.empty((Q.shape[0], 6, self.nv))
        for k in range(Q.shape[0]):
            J[k] = pin.computeJointJacobians(m, d, Q[k])
        return J

    def _centroidal_map(self, Q: np.ndarray, /):
        """World joint Jacobians ``J`` (N, 6, nv), centroidal map ``Ag`` (N, 6, nv) and COM ``c`` (N, 3).

        One ``pin.computeCentroidalMap`` per frame; ``c`` is read off the free-flyer columns
        (``Ag,lin[:, 3:6] = −m [c − p₀]× R₀``), which is cheaper than fetching ``data.com``.
        """
        m, d = self._model, self._data
        n = Q.shape[0]
        J = np.empty((n, 6, self.nv))
        A = np.empty((n, 6, self.nv))
        cmap = pin.computeCentroidalMap
        for k, qk in enumerate(Q):
            A[k] = cmap(m, d, qk)
            J[k] = d.J  # data.J is filled by computeCentroidalMap (a view: copied here)
        total = float(sum(m.inertias[j].mass for j in range(1, m.njoints)))
        R0 = J[:, 3:, 3:6]
        S = np.matmul(A[:, :3, 3:6], R0.transpose(0, 2, 1)) * (-1.0 / total)
        c = Q[:, :3] + 0.5 * np.stack([S[:, 2, 1] - S[:, 1, 2], S[:, 0, 2] - S[:, 2, 0], S[:, 1, 0] - S[:, 0, 1]],
                                      axis=1)
        return J, A, c

    def _base_rows(self, Q: np.ndarray, /):
        """``(J, B)``: world joint Jacobians (N, 6, nv) and the base rows ``B`` (N, 6, nv) of the mass matrix.

        World Jacobians and ``B = M[:6, :] = (J₀ᵀ X_c) Ag`` (N, 6, nv), ``X_c = [[I, 0], [[c]×, I]]`` the shift of the
        centroidal map to the world origin folded into the 6×6 factor.
        """
        J, A, c = self._centroidal_map(Q)
        J0t = J[:, :, :6].transpose(0, 2, 1)  # (N, 6 base, 6 spatial [lin; ang])
        z = np.zeros(c.shape[0])
        cx = np.stack([np.stack([z, -c[:, 2], c[:, 1]], -1), np.stack([c[:, 2], z, -c[:, 0]], -1),
                       np.stack([-c[:, 1], c[:, 0], z], -1)], 1)  # [c]×
        T = np.concatenate([J0t[:, :, :3] + np.matmul(J0t[:, :, 3:], cx), J0t[:, :, 3:]], axis=2)
        return J, np.matmul(T, A)

    def base_mass_rows_batch(self, Q, /) -> np.ndarray:
        """Base rows of the joint-space inertia ``B = M[:6, :]`` (N, 6, nv) from the centroidal map (free-flyer).

        The base rows of ``M a`` are the base components of the rate of change of the whole body's momentum:
        ``B = J₀ᵀ A_O`` with ``A_O`` the momentum matrix about the ground origin; one ``pin.computeCentroidalMap``
        per frame.
        """
        self._base()
        Q = np.asarray(Q, float)
        return self._memoized("centroidal", Q, self._base_rows)[1]

    def _joint_of(self, name: str, /) -> int:
        """Joint id carrying ``name`` (a body or any frame, or a joint name)."""
        hit = self._frames.get(name)
        if hit is not None:
            return hit[0]
        if self._model.existJointName(name):
            return int(self._model.getJointId(name))
        raise ModelError(f"no body {name!r} in model {self._model.name!r}; known bodies: {', '.join(self._body_names)}")

    def check_body(self, body: str, /) -> str:
        self._joint_of(body)
        return body

    def generalized_loads_batch(self, Q, loads, /) -> np.ndarray:
        """``Σ Jᵢᵀ fᵢ`` (N, nv) for ``loads`` = [(body, f_O (N, 6))].

        The world Jacobian columns of each loaded body's support path times its world spatial force at the ground
        origin.
        """
        Q = np.asarray(Q, float)
        if not loads:
            return np.zeros((Q.shape[0], self.nv))
        joints = [self._joint_of(b) for b, _ in loads]
        J = self._world_jacobians(Q)
        f = np.stack([fO for _, fO in loads], axis=1)  # (N, L, 6)
        mask = self._support_mask[joints]  # (L, nv)
        return np.einsum("nlk,lk->nk", np.matmul(f, J), mask)

    def base_jacobian_batch(self, Q, /) -> np.ndarray:
        """The free-flyer columns ``J₀`` (N, 6, 6) of the world Jacobian (``tau_base = J₀ᵀ f_O``)."""
        self._base()
        return self._world_jacobians(np.asarray(Q, float))[:, :, :6]

    def base_wrench_batch(self, Q, tau_base, /) -> np.ndarray:
        """World spatial force at the origin ``f_O`` (N, 6) whose free-flyer generalized force is ``tau_base``."""
        J = self._world_jacobians(np.asarray(Q, float))
        return np.linalg.solve(J[:, :, :6].transpose(0, 2, 1), np.asarray(tau_base, float)[..., None])[..., 0]

    def base_rotation_batch(self, Q, /) -> np.ndarray:
        """Base rotation (N, 3, 3) pelvis → ground: the angular block of the free-flyer's world Jacobian."""
        self._base()
        return self._world_jacobians(np.asarray(Q, float))[:, 3:, 3:6]

    def absolute_torques_batch(self, Q, tau, /) -> dict[str, np.ndarray]:
        """Seed-1 absolute segment torques in ground, joint name → (N, 3) [N·m]: own joint moment minus children's.

        With absolute angular velocities ``ωᵢ`` as coordinates, power ``Σ τⱼ·(ωⱼ − ω_parent(j))`` equals
        ``Σ ωᵢ·(τᵢ − Σ_children τ_c)``, so ``Tᵢ = τᵢ − Σ_c τ_c`` (all in ground) is the torque conjugate to ``ωᵢ``.
        """
        J = self._world_jacobians(np.asarray(Q, float))
        w = np.matmul(J[:, 3:, :] * np.asarray(tau, float)[:, None, :], self._col_to_joint)  # (N, 3, njoints-1)
        T = np.matmul(w, self._minus_children).transpose(0, 2, 1)
        return {nm: T[:, i] for i, nm in enumerate(self._joint_names)}

    def body_positions_batch(self, Q, bodies: Sequence[str], /) -> dict[str, np.ndarray]:
        """Origins (N, 3) in ground of the named bodies (any frame or joint name), one forward kinematics per frame."""
        return self._placements_batch(Q, bodies, "translation")

    def body_rotations_batch(self, Q, bodies: Sequence[str], /) -> dict[str, np.ndarray]:
        """Rotations (N, 3, 3) body → ground of the named bodies."""
        return self._placements_batch(Q, bodies, "rotation")

    def _placements_batch(self, Q, bodies, attr: str) -> dict[str, np.ndarray]:
        m, d = self._model, self._data
        Q = np.asarray(Q, float)
        where = {}
        for b in bodies:
            if m.existFrame(b, pin.FrameType.BODY):
                where[b] = ("frame", int(m.getFrameId(b, pin.FrameType.BODY)))
            elif m.existFrame(b):
                where[b] = ("frame", int(m.getFrameId(b)))
            else:
                where[b] = ("joint", self._joint_of(b))
        shape = (3,) if attr == "translation" else (3, 3)
        out = {b: np.empty((Q.shape[0], *shape)) for b in bodies}
        for k in range(Q.shape[0]):
            pin.forwardKinematics(m, d, Q[k])
            for b, (kind, i) in where.items():
                X = pin.updateFramePlacement(m, d, i) if kind == "frame" else d.oMi[i]
                out[b][k] = getattr(X, attr)
        return out

    def native_model(self):
        """``(kernel model, "")`` when the native C++ kernel applies to the model, else ``(None, why)``.

        The kernel (``biodyn.engines._native``) must be built and the model must have a free-flyer root and spherical
        joints.
        """
        from biodyn.engines._native import native_model_of

        return native_model_of(self._model)

    def native_loads(self, loads, /) -> list:
        """``loads`` = [(body, f_O (N, 6))] as [(joint id, f_O)] (the native kernel's load targets)."""
        return [(self._joint_of(b), fO) for b, fO in loads]

    # ------------------------------------------------------------------ inner loops
    def ops(self) -> EngineOps:
        """:class:`~biodyn.engines.EngineOps` calling Pinocchio directly on a private ``Data``.

        ``pin.aba``/``pin.rnea``/``pin.integrate``/``pin.difference`` and the analytic derivatives, no checks: the
        per-step
        hot path.
        """
        return _PinocchioOps(self)

    def absolute_coordinate_map(self, q: np.ndarray, /, *, data: Any = None) -> np.ndarray:
        """``Z(q)`` (nv, nv) with ``ż = Z v`` (see :meth:`Engine.absolute_coordinate_map`).

        LOCAL joint Jacobians (angular rows) of every joint and the LOCAL_WORLD_ALIGNED linear rows of a free-flyer
        root (the velocity of its origin in ground); ``data``: a workspace to reuse (one allocation less per call).
        """
        m = self._model
        nv = self.nv
        Z = np.zeros((nv, nv))
        d = m.createData() if data is None else data
        pin.computeJointJacobians(m, d, np.asarray(q, dtype=float))
        for j in range(1, m.njoints):
            jm = m.joints[j]
            i0 = jm.idx_v
            local = pin.getJointJacobian(m, d, j, pin.ReferenceFrame.LOCAL)
            if jm.shortname() == "JointModelFreeFlyer":
                Z[i0:i0 + 3] = pin.getJointJacobian(m, d, j, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3]
                Z[i0 + 3:i0 + 6] = local[3:]
            elif jm.nv == 3:
                Z[i0:i0 + 3] = local[3:]
            elif jm.shortname() in ("JointModelRX", "JointModelRY", "JointModelRZ"):
                Z[i0] = local[3 + "XYZ".index(jm.shortname()[-1])]
            else:
                Z[i0:i0 + jm.nv] = np.eye(nv)[i0:i0 + jm.nv]
        return Z

    def configuration_from_rotations(self, origin, rotations, /) -> np.ndarray:
        """The configuration (nq,) with the free-flyer root at ``origin`` (3,) [m] and the bodies at ``rotations``.

        ``rotations``: body → (3, 3) absolute rotation, body → ground. Root quaternion of ``R_root``, each spherical
        joint
        the (normalized) quaternion of ``R_parentᵀ R_body``; other joints stay neutral.
        """
        m = self._model
        if not self._free_flyer:
            raise ModelError(f"model {m.name!r}: {self._missing_hint('free_flyer_base')}")
        q = pin.neutral(m)
        root = self._body_names[0]
        q[0:3] = np.asarray(origin, float)
        q[3:7] = pin.Quaternion(np.asarray(rotations[root], float)).coeffs()
        body_of = {j: b for b, j in reversed(list(self._body_joint.items()))}
        for b, R in rotations.items():
            if b == root:
                continue
            j = self.body_index(b)
            parent = body_of[int(m.parents[j])]
            iq = m.joints[j].idx_q
            q[iq:iq + 4] = pin.Quaternion(np.asarray(rotations[parent], float).T @ np.asarray(R, float)
                                          ).normalized().coeffs()
        return q

    def marker_kinematics(self, table: dict, names, /):
        """:class:`~biodyn.engines._pinocchio_ik.MarkerKinematics` of the markers ``names`` of ``table``."""
        from biodyn.engines._pinocchio_ik import MarkerKinematics

        return MarkerKinematics(self._model, table, names)

    @property
    def model_name(self) -> str:
        """``model.name``."""
        return self._model.name

    @property
    def configuration_labels(self) -> tuple[str, ...]:
        """Names of the ``nq`` configuration entries.

        Free-flyer ``_x,_y,_z,_qx,_qy,_qz,_qw``; spherical ``_qx..._qw``.
        """
        from biodyn.engines._pinocchio_ik import configuration_labels

        return configuration_labels(self._model)

    def new_workspace(self) -> "pin.Data":
        """A fresh Pinocchio ``Data`` for :meth:`absolute_coordinate_map` (``data=``) in a loop."""
        return self._model.createData()

    def frame_accelerations(self, q, v, a, bodies: Sequence[str], point_frame: str, /
                            ) -> tuple[np.ndarray, np.ndarray]:
        """Angular accelerations (M, 3) of ``bodies`` and classical linear acceleration (3,) of ``point_frame``.

        The latter at the frame's origin, all in ground axes [rad/s², m/s²] (``pin.getFrameAcceleration`` /
        ``getFrameClassicalAcceleration``, LOCAL_WORLD_ALIGNED).
        """
        m, d = self._model, self._data
        pin.forwardKinematics(m, d, self._q(q), self._v(v), self._v(a, "a"))
        pin.updateFramePlacements(m, d)
        world = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        alpha = np.array([pin.getFrameAcceleration(m, d, m.getFrameId(b, pin.FrameType.BODY), world).angular
                          for b in bodies]).reshape(len(bodies), 3)
        acc = pin.getFrameClassicalAcceleration(m, d, m.getFrameId(point_frame, pin.FrameType.BODY), world).linear
        return alpha, np.array(acc)


class _PinocchioOps(EngineOps):
    """:class:`EngineOps` binding the Pinocchio algorithms on a private ``Data``."""

    nested_step = 1e-6

    def __init__(self, engine: PinocchioEngine, /):
        self.engine = engine
        self.nq, self.nv = engine.nq, engine.nv
        m = self._model = engine.model
        d = self._data = m.createData()
        # partial objects call the bindings without an extra Python frame (this is the per-step hot path)
        self.fd = partial(pin.aba, m, d)
        self.id = partial(pin.rnea, m, d)
        self.integrate = partial(pin.integrate, m)
        self.difference = partial(pin.difference, m)

    def aba_derivatives(self, q, v, tau, /):
        da_dq, da_dv, minv = pin.computeABADerivatives(self._model, self._data, q, v, tau)
        minv = np.triu(minv) + np.triu(minv, 1).T  # symmetric: fill from the upper triangle
        return np.array(da_dq), np.array(da_dv), minv

    def rnea_derivatives(self, q, v, a, /):
        dq, dv, da = pin.computeRNEADerivatives(self._model, self._data, q, v, a)
        da = np.triu(da) + np.triu(da, 1).T
        return np.array(dq), np.array(dv), da

    def integrate_jacobian(self, q, dq, /, *, s: float = 1e-6) -> np.ndarray:
        """``pin.dIntegrate(q, dq, ARG1)`` (analytic)."""
        return pin.dIntegrate(self._model, q, dq, pin.ArgumentPosition.ARG1)

    def integrate_jacobian_times(self, q, dq, x, /, *, s: float = 1e-4) -> np.ndarray:
        """``pin.dIntegrate(q, dq, ARG1) @ x`` (analytic)."""
        return pin.dIntegrate(self._model, q, dq, pin.ARG1) @ x


def _as_float(x, what: str, shape: str) -> np.ndarray:
    try:
        return np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"{what} must be a numeric array of shape {shape}; could not convert it: {exc}") from None


def _raise_non_finite(model_name: str, **arrays) -> None:
    """Name the first input with NaN/Inf entries (raise DataGapError); return if all are finite."""
    for what, x in arrays.items():
        bad = np.flatnonzero(~np.isfinite(x))
        if bad.size:
            raise DataGapError(f"{what} has NaN/Inf at index {bad[:5].tolist()} (model {model_name!r}); fill or trim "
                               "the gaps before the dynamics (biodyn.signal.fill_gaps)")


def _quat_to_matrix(quat: np.ndarray) -> np.ndarray:
    """(N, 4) quaternions (x, y, z, w), normalised here, → (N, 3, 3) rotation matrices."""
    q = quat * (1.0 / np.sqrt(np.einsum("ij,ij->i", quat, quat)))[:, None]
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    xx, yy, zz, xy, xz, yz, wx, wy, wz = x * x, y * y, z * z, x * y, x * z, y * z, w * x, w * y, w * z
    R = np.empty((quat.shape[0], 3, 3))
    R[:, 0, 0] = 1 - 2 * (yy + zz)
    R[:, 0, 1] = 2 * (xy - wz)
    R[:, 0, 2] = 2 * (xz + wy)
    R[:, 1, 0] = 2 * (xy + wz)
    R[:, 1, 1] = 1 - 2 * (xx + zz)
    R[:, 1, 2] = 2 * (yz - wx)
    R[:, 2, 0] = 2 * (xz - wy)
    R[:, 2, 1] = 2 * (yz + wx)
    R[:, 2, 2] = 1 - 2 * (xx + yy)
    return R


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise a × b for (..., 3) arrays (numpy's ``cross`` has a large fixed overhead)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def _skew(p: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]])
