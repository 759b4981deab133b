"""Planar inverse dynamics of the feet + n-link chain: top-down (PID), bottom-up and "optimal".

Joint wrench convention: ``joint_wrench[:, i] = ⟨f_x, f_y, M_z⟩`` is the load φ_{i+1} *applied to* segment i+1
*by* segment i at joint O_{i+1}, *expressed in* the lab (plate) axes, moment *about the point* O_{i+1}
(Cahouët et al. 2002, Fig. 1). ``joint_wrench[:, 0]`` is the ankle load φ_1.

- **Top-down (PID)**: from the top segment downwards, ``φ_i = Σ_{k≥i} [m_k (a_Gk + g ŷ); J_k α̈_k +
  (G_k - O_i) × m_k (a_Gk + g ŷ)]``. Needs accelerations only; the ground reaction is *predicted*
  (:func:`biodyn.models.planar.compute_plate_from_ankle_wrench`).
- **Bottom-up**: φ_1 = φ_0 + λ_0 from the plate (eq. 1), then segment by segment upward
  ``φ_{i+1} = φ_i - (own dynamics of segment i)``. What is left after the top segment is the *residual* wrench
  (applied to the top segment about O_n) that the measured data fail to balance.
- **Optimal**: top-down with the weighted least-squares accelerations of
  :func:`biodyn.estimation.planar_optimal.estimate_optimal_accelerations`.

References
----------
Cahouët, V., Martin, L., Amarantini, D. (2002). J. Biomech. 35, 1507–1513. doi:10.1016/S0021-9290(02)00176-8
Winter, D.A. (2009). Biomechanics and Motor Control of Human Movement, 4th ed., ch. 5. doi:10.1002/9780470549148
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from biodyn.errors import ShapeError
from biodyn.models.planar import (
    PlanarChainModel,
    compute_ankle_wrench_from_plate,
    compute_segment_kinematics,
)

__all__ = [
    "PlanarInverseDynamicsResult",
    "compute_inverse_dynamics_top_down",
    "compute_inverse_dynamics_bottom_up",
    "compute_inverse_dynamics_optimal",
]


@dataclass(frozen=True)
class PlanarInverseDynamicsResult:
    """Joint loads of one planar inverse-dynamics run.

    Attributes
    ----------
    method : str
        ``"top_down"``, ``"bottom_up"`` or ``"optimal"``.
    joint_wrench : (N, n, 3) ndarray
        φ_1..φ_n [N, N, N·m] applied to segment i by segment i-1, lab axes, about O_i.
    top_residual : (N, 3) ndarray
        Residual wrench on the top segment [N, N, N·m about O_n]: the load the top segment would need from above
        (zero for top-down by construction).
    joint_names : tuple of str
    diagnostics : dict
    """

    method: str
    joint_wrench: np.ndarray
    top_residual: np.ndarray
    joint_names: tuple
    diagnostics: dict = field(default_factory=dict)

    @property
    def joint_moment(self) -> np.ndarray:
        """M_z1..M_zn [N·m], shape (N, n)."""
        return self.joint_wrench[..., 2]


def _cross(a, b):
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _segment_terms(model, theta, theta_dot, theta_ddot):
    kin = compute_segment_kinematics(model, theta, theta_dot, theta_ddot)
    m = model.array("masses")[None, :, None]
    f = m * (kin.com_acc + np.array([0.0, model.gravity]))          # (N, n, 2) = m (a_G + g ŷ)
    h = model.array("inertias") * kin.alpha_ddot + _cross(kin.com, f)  # moment about O_1 (N, n)
    return kin, f, h


def compute_inverse_dynamics_top_down(model: PlanarChainModel, theta, theta_dot, theta_ddot, /,
                                      *, method: str = "top_down") -> PlanarInverseDynamicsResult:
    """Pure inverse dynamics from the top segment down to the ankle (PID).

    Parameters
    ----------
    model : PlanarChainModel
    theta, theta_dot, theta_ddot : (N, n) ndarray
        Joint angles [rad], velocities [rad/s], accelerations [rad/s²] (any source: differentiated or optimal).

    Returns
    -------
    PlanarInverseDynamicsResult
        ``top_residual`` is zero.
    """
    kin, f, h = _segment_terms(model, theta, theta_dot, theta_ddot)
    F = np.cumsum(f[:, ::-1], axis=1)[:, ::-1]      # Σ_{k>=i} f_k
    K = np.cumsum(h[:, ::-1], axis=1)[:, ::-1]      # Σ_{k>=i} h_k about O_1
    M = K - _cross(kin.joints[:, :-1], F)           # about O_i
    w = np.concatenate([F, M[..., None]], axis=-1)
    return PlanarInverseDynamicsResult(method, w, np.zeros((w.shape[0], 3)), model.joint_names)


def compute_inverse_dynamics_bottom_up(model: PlanarChainModel, theta, theta_dot, theta_ddot, plate, /,
                                       ) -> PlanarInverseDynamicsResult:
    """Bottom-up inverse dynamics: plate → feet (eq. 1) → segment 1 → ... → residual at the top segment.

    Parameters
    ----------
    model : PlanarChainModel
    theta, theta_dot, theta_ddot : (N, n) ndarray
        [rad], [rad/s], [rad/s²].
    plate : (N, 3) ndarray
        Ground reaction on the feet φ_0 = ⟨f_x0, f_y0, M_z0⟩ [N, N, N·m about the plate origin O], lab axes.

    Returns
    -------
    PlanarInverseDynamicsResult
        ``top_residual[:, 2]`` is the residual moment about O_n (Cahouët et al. 2002, Fig. 4d).

    Notes
    -----
    With K_i = M_i + O_i × F_i the moment about O_1, Newton–Euler for segment i reads
    ``F_{i+1} = F_i - m_i (a_Gi + g ŷ)`` and ``K_{i+1} = K_i - (J_i α̈_i + G_i × m_i (a_Gi + g ŷ))``;
    the loop starts from φ_1 = φ_0 + λ_0 and the residual is what remains after segment n, moved to O_n.
    """
    plate = np.asarray(plate, dtype=float)
    kin, f, h = _segment_terms(model, theta, theta_dot, theta_ddot)
    if plate.shape != (f.shape[0], 3):
        raise ShapeError(f"plate must have shape ({f.shape[0]}, 3) (fx0, fy0, Mz0), found {plate.shape}")
    phi1 = compute_ankle_wrench_from_plate(model, plate)
    F = phi1[:, None, :2] - np.concatenate([np.zeros_like(f[:, :1]), np.cumsum(f, axis=1)], axis=1)
    K = phi1[:, None, 2] - np.concatenate([np.zeros_like(h[:, :1]), np.cumsum(h, axis=1)], axis=1)
    # F, K: (N, n+1); entry i is the load on segment i (entry n = leftover after the top segment)
    M = K[:, :-1] - _cross(kin.joints[:, :-1], F[:, :-1])
    w = np.concatenate([F[:, :-1], M[..., None]], axis=-1)
    On = kin.joints[:, -2]
    res = np.concatenate([F[:, -1], (K[:, -1] - _cross(On, F[:, -1]))[:, None]], axis=-1)
    return PlanarInverseDynamicsResult("bottom_up", w, res, model.joint_names)


def compute_inverse_dynamics_optimal(model: PlanarChainModel, theta, theta_dot, estimate, /
                                     ) -> PlanarInverseDynamicsResult:
    """Top-down inverse dynamics with the optimal (weighted least-squares) accelerations.

    Parameters
    ----------
    estimate : OptimalAccelerationResult or (N, n) ndarray
        Output of :func:`biodyn.estimation.planar_optimal.estimate_optimal_accelerations` (or its
        ``theta_ddot``).
    """
    tdd = getattr(estimate, "theta_ddot", estimate)
    return compute_inverse_dynamics_top_down(model, theta, theta_dot, tdd, method="optimal")
