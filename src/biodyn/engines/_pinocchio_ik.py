"""Marker kinematics of a Pinocchio model for inverse kinematics (:mod:`biodyn.kinematics.ik`).

:class:`MarkerKinematics` holds the markers' joints and local positions, computes their positions and point
Jacobians in one ``pin.computeJointJacobians`` per evaluation, the second-order term of the least-squares Hessian,
the per-joint Kabsch initial guess and the configuration-space moves of the IK iterations. Built by
:meth:`biodyn.engines.PinocchioEngine.marker_kinematics`.
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin

from biodyn.errors import ConfigError, UnknownMarkerError

__all__ = ["MarkerKinematics", "configuration_labels"]


def _frame_id(model, name: str) -> int:
    """Frame id of ``name``, the BODY frame when a joint frame has the same name (-1 if none)."""
    if model.existFrame(name, pin.FrameType.BODY):
        return int(model.getFrameId(name, pin.FrameType.BODY))
    if model.existFrame(name):
        return int(model.getFrameId(name))
    return -1


def configuration_labels(model, /) -> tuple[str, ...]:
    """Names of the ``nq`` configuration entries (free-flyer ``_x,_y,_z,_qx,_qy,_qz,_qw``; spherical ``_qx..._qw``)."""
    labels = []
    for j in range(1, model.njoints):
        jn, jm = model.names[j], model.joints[j]
        short = jm.shortname()
        if short == "JointModelFreeFlyer":
            labels += [f"{jn}_{s}" for s in ("x", "y", "z", "qx", "qy", "qz", "qw")]
        elif short == "JointModelSpherical":
            labels += [f"{jn}_{s}" for s in ("qx", "qy", "qz", "qw")]
        elif jm.nq == 1:
            labels.append(jn)
        else:
            labels += [f"{jn}_{i}" for i in range(jm.nq)]
    return tuple(labels)


def _kabsch(local, obs):
    cl, co = local.mean(0), obs.mean(0)
    H = (local - cl).T @ (obs - co)
    U, _, Vt = np.linalg.svd(H)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    R = Vt.T @ D @ U.T
    return R, co - R @ cl


class MarkerKinematics:
    """Marker positions and point Jacobians for one model (workspace owned here)."""

    def __init__(self, model, table: dict, names):
        self.pin, self.model, self.data = pin, model, model.createData()
        self.nq, self.nv = int(model.nq), int(model.nv)
        joints, local = [], []
        for nm in names:
            body, p = table[nm]
            if model.existFrame(body):
                fr = model.frames[_frame_id(model, body)]
                j, pl = int(fr.parentJoint), fr.placement
            elif model.existJointName(body):
                j, pl = int(model.getJointId(body)), pin.SE3.Identity()
            else:
                raise UnknownMarkerError(f"marker {nm!r} is on body {body!r}, which model {model.name!r} does not have")
            joints.append(j)
            local.append(pl.act(p))
        self.joint = np.array(joints)
        self.local = np.array(local)
        self.ujoints = np.array(sorted(set(joints)), dtype=self.joint.dtype)  # np.unique's values, without numpy.ma
        # the velocity span of each joint, and each marker joint's support path, read from Pinocchio once
        # (model.joints[s] and model.supports[j] copy Pinocchio objects at every access)
        spans = [(0, 0)] + [(int(js.idx_v), int(js.idx_v) + int(js.nv)) for js in list(model.joints)[1:]]
        self.mask = np.zeros((len(names), model.nv), bool)
        support_mask = {}
        for j in self.ujoints.tolist():
            row = np.zeros(model.nv, bool)
            for s in model.supports[j]:
                if s > 0:
                    row[spans[s][0]:spans[s][1]] = True
            support_mask[j] = row
        for i, j in enumerate(joints):
            self.mask[i] = support_mask[j]

        self.joint_of_v = np.zeros(model.nv, int)
        for j in range(1, model.njoints):
            self.joint_of_v[spans[j][0]:spans[j][1]] = j
        # dof a is on a joint before (an ancestor of, within one support path) dof b's joint
        self.before = self.joint_of_v[:, None] < self.joint_of_v[None, :]

    def positions(self, q, with_jacobian: bool):
        """Marker positions (M, 3) [m] in ground and, with ``with_jacobian``, their Jacobians.

        The point Jacobians ``∂p/∂v`` (M, 3, nv) and the world angular columns of the markers' support paths (M, 3, nv).
        """
        pin, m, d = self.pin, self.model, self.data
        if with_jacobian:
            J = pin.computeJointJacobians(m, d, q)
        else:
            pin.forwardKinematics(m, d, q)
        R = np.empty((m.njoints, 3, 3))
        t = np.empty((m.njoints, 3))
        for j in self.ujoints:
            M = d.oMi[int(j)]
            R[j], t[j] = M.rotation, M.translation
        p = t[self.joint] + np.einsum("mij,mj->mi", R[self.joint], self.local)
        if not with_jacobian:
            return p, None, None
        Jl, Ja = J[:3], J[3:]
        Jp = Jl[None] - np.cross(p[:, None, :], Ja.T[None]).transpose(0, 2, 1)
        mask = self.mask[:, None, :]
        return p, Jp * mask, Ja[None] * mask

    def residual_hessian(self, Jp, A, r):
        """Second-order term ``S = Σ_m r_m · ∂²p_m/∂v²`` (nv, nv) of the Hessian of ``½ Σ w‖p − y‖²``.

        ``r`` (M, 3) are the weighted residuals ``w_m (p_m − y_m)``. With ``q ⊕ δ`` a product of exponentials along
        each support path, ``∂²p/∂δ_a∂δ_b = ω_a × ∂p/∂δ_b`` for a dof ``a`` of a joint before ``b``'s, and the
        symmetric part of it within one joint, so ``S_ab = K_ab`` (a before b), ``K_ba`` (b before a),
        ``(K_ab + K_ba)/2`` (same joint), with ``K = Σ_m A_mᵀ (∂p_m/∂δ × r_m)``.
        """
        C = np.cross(Jp.transpose(0, 2, 1), r[:, None, :]).transpose(0, 2, 1)
        nv = Jp.shape[2]
        K = A.reshape(-1, nv).T @ C.reshape(-1, nv)
        return np.where(self.before, K, np.where(self.before.T, K.T, 0.5 * (K + K.T)))

    def initial_guess(self, y, q_start):
        """Per-joint Kabsch fits of the markers carried by each joint (≥ 3 visible), root first."""
        m, d = self.model, self.data
        q = q_start.copy()
        vis = np.all(np.isfinite(y), axis=1)
        for j in range(1, m.njoints):
            sel = (self.joint == j) & vis
            jm = m.joints[j]
            if sel.sum() < 3 or jm.shortname() not in ("JointModelFreeFlyer", "JointModelSpherical"):
                if j == 1 and jm.shortname() == "JointModelFreeFlyer" and vis.any():
                    p = self.positions(q, False)[0]
                    q[:3] += y[vis].mean(0) - p[vis].mean(0)
                continue
            R, tr = _kabsch(self.local[sel], y[sel])
            if jm.shortname() == "JointModelFreeFlyer":
                q[jm.idx_q:jm.idx_q + 7] = pin.SE3ToXYZQUAT(pin.SE3(R, tr))
            else:
                pin.forwardKinematics(m, d, q)
                parent = d.oMi[int(m.parents[j])] * m.jointPlacements[j]
                Rrel = parent.rotation.T @ R
                q[jm.idx_q:jm.idx_q + 4] = pin.Quaternion(Rrel).coeffs()
        return q

    def native_model(self, prior, backend):
        """The native kernel's copy of ``model`` when ``backend`` allows it and the kernel applies, else None."""
        if backend not in ("auto", "native", "python"):
            raise ConfigError(f"backend must be 'auto', 'native' or 'python', found {backend!r}")
        if backend == "python":
            return None
        from biodyn.engines._native import native_model_of

        nm, why = native_model_of(self.model)
        root = self.model.joints[1]
        if nm is not None and np.any(prior[root.idx_v:root.idx_v + root.nv] != 0):
            nm, why = None, "a prior on the free-flyer"
        if nm is not None and max(len(self.model.supports[int(j)]) for j in self.ujoints) > 21:
            nm, why = None, "a support path of more than 20 joints"
        if nm is None and backend == "native":
            raise ConfigError(f"backend='native': the native kernel does not apply ({why}); use backend='auto'")
        return nm

    def solve_native(self, nm, Y, weights, prior, q_start, /, *, max_iter: int, max_iter_first: int, tol: float,
                     min_markers: int):
        """Inverse kinematics of all frames ``Y`` (N, M, 3) [m] by the native kernel ``nm`` (:meth:`native_model`).

        See :func:`biodyn.engines._native.run_ik`; ``prior`` (nv,) holds the prior weights λ (their square roots go to
        the kernel).

        Returns
        -------
        Q, iterations, errors, cost, covariance
            As :func:`~biodyn.engines._native.run_ik`.
        """
        from biodyn.engines._native import run_ik

        return run_ik(nm, self.joint, self.local, weights, Y, np.sqrt(prior), q_start, max_iter=max_iter,
                      max_iter_first=max_iter_first, tol=tol, min_markers=min_markers)

    # configuration space of the model, unchecked (inner loop)
    def neutral(self) -> np.ndarray:
        return pin.neutral(self.model)

    def integrate(self, q, dq, /) -> np.ndarray:
        return pin.integrate(self.model, q, dq)

    def difference(self, q0, q1, /) -> np.ndarray:
        return pin.difference(self.model, q0, q1)

    def difference_jacobian(self, q0, q1, /) -> np.ndarray:
        """∂ difference(q0, q1) / ∂q1 (nv, nv) (``pin.dDifference``, ARG1)."""
        return pin.dDifference(self.model, q0, q1, pin.ArgumentPosition.ARG1)
