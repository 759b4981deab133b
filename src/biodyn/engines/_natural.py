"""The matrix-R engine.

The seed-1 formulation of the 18-segment model in mixed natural coordinates, projected onto the 57 independent
coordinates (Cuadrado et al., seed 1, section III, eqs. 2–5).

Independent coordinates ``z`` (57,) = lumbar point position in ground [m] + the 18 × 3 absolute orientation angles
[rad] of :mod:`biodyn.models.natural_coordinates` (intrinsic z–x–y, singular at ``cos β = 0``). With the mixed
coordinates ``q(z)`` (228,) and ``q̇ = R ż`` (eq. 2)::

    M̄ = Rᵀ M R,    Q̄ = Rᵀ (Q − M Ṙż),    M̄ z̈ = Q̄ + τ                                            (eqs. 4–5)

``Q`` contains gravity (and external wrenches), ``τ`` (57,) are the generalized actuator forces conjugate to ``ż``:
a force [N] at the lumbar point in ground axes for ``z[0:3]`` and, for each body, the moments [N·m] conjugate to
its three angle rates (``τ_b = E(θ_b)ᵀ m_b`` for a ground-frame moment ``m_b``). The engine's
``bias_forces`` is ``h = −Q̄`` (gravity included), so ``inverse_dynamics = M̄ z̈ + h`` as for every engine.

``R`` comes from the velocity analysis (column ``k``: ``q̇`` for ``ż = e_k``) and ``Ṙż`` from the acceleration
analysis at ``z̈ = 0``, both solving the constraint equations ``Φ_q q̇ = 0`` / ``Φ_q q̈ = −Φ̇_q q̇`` for the dependent
coordinates. The system is block-triangular down the tree: per body a 6 × 6 solve for ``(u̇, v̇)`` (unit, orthogonality
and angle constraints; these depend only on the body's own angle rates because the angles are absolute), then a
3 × 3 solve for ``ḋ = ṙ_j − ṙ_i`` (distance and the two point–vector constraints), then the extra points; the
points accumulate from the lumbar point outwards. :func:`compute_velocity_transform_dense` does the same with one
dense 171 × 171 solve (used to check the structured one).

Because ``z`` are minimal coordinates in a vector space, ``integrate(z, dz) = z + dz`` and
``difference(z0, z1) = z1 − z0``; the chart is valid while every ``|β_b| < π/2``.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np
import scipy.linalg

from biodyn.engines._base import Engine, ExternalWrench, check_vector, wrench_vectors
from biodyn.errors import ConfigError
from biodyn.models.natural_coordinates import (
    NaturalModel,
    build_natural_model,
    compute_angle_constraint_bias,
    compute_angle_constraint_partials,
    compute_constraint_bias,
    compute_constraint_jacobian,
    compute_euler_angles,
    compute_euler_rate_matrix,
    compute_euler_rate_matrix_derivative,
    compute_euler_rotation,
    compute_natural_coordinates,
)
from biodyn.models.segments18 import segments18_spec

__all__ = [
    "MatrixREngine",
    "build_matrix_r_18seg",
    "compute_velocity_transform",
    "compute_velocity_transform_dense",
    "compute_acceleration_term_dense",
    "compute_pinocchio_configuration",
    "compute_pinocchio_velocity_map",
    "compute_independent_coordinates",
]


def _check(x, n: int, what: str) -> np.ndarray:
    hint = " (independent coordinates: lumbar point + 18 × 3 angles)"
    if np.shape(x) == (75,):
        hint += " (a Pinocchio configuration? map it with compute_independent_coordinates)"
    return check_vector(x, n, what, context=hint)


# ---------------------------------------------------------------------------------------------------------
# velocity and acceleration analyses
# ---------------------------------------------------------------------------------------------------------
class _Layout:
    """Index arrays of one NaturalModel, precomputed for the structured analyses."""

    def __init__(self, model: NaturalModel):
        self.model = model
        nb = model.n_bodies
        self.nb = nb
        self.prox = np.array([b.proximal for b in model.bodies])
        self.dist = np.array([b.distal for b in model.bodies])
        self.d_local = np.array([b.d_local for b in model.bodies])
        self.extra = [b.extra for b in model.bodies]
        self.body_idx = np.array([model.body_coordinate_indices(b) for b in range(nb)])  # (nb, 12)
        self.weights = np.array([b.weights for b in model.bodies])  # (nb, 4, 4)
        self.gravity_e = np.array([np.kron(b.first_moment, model.gravity) for b in model.bodies])  # (nb, 12)
        self.p0 = 0
        self.v0 = 3 * model.n_points
        self.a0 = self.v0 + 6 * nb
        # fancy indices of the per-body 3 × 3 blocks: rows i of a body quantity, its own angle columns j
        self.b_ = np.arange(nb)[:, None, None]
        self.i_ = np.arange(3)[None, :, None]
        self.cols = (3 + 3 * np.arange(nb))[:, None, None] + np.arange(3)[None, None, :]
        self.u_rows = self.v0 + 6 * np.arange(nb)[:, None, None] + self.i_


def _orientation_matrices(u, v, th):
    """Per-body 6 × 6 matrices of the (u̇, v̇) block and the diagonal ∂φ_angle/∂θ (nb, 3)."""
    nb = u.shape[0]
    A = np.zeros((nb, 6, 6))
    A[:, 0, 0:3] = 2.0 * u
    A[:, 1, 3:6] = 2.0 * v
    A[:, 2, 0:3] = v
    A[:, 2, 3:6] = u
    du, dv, dth = compute_angle_constraint_partials(u, v, th)
    A[:, 3:6, 0:3] = du
    A[:, 3:6, 3:6] = dv
    return A, dth


def _point_matrices(d, u, v):
    return np.stack([2.0 * d, u, v], axis=1)  # (nb, 3, 3)


def _accumulate_points(lay: _Layout, root, dd, ud, vd, out):
    """Point rows of ``out`` (n_points, ...) from the lumbar row ``root`` and per-body ḋ, u̇, v̇ (nb, 3, ...)."""
    out[0] = root
    for b in range(lay.nb):
        ri = out[lay.prox[b]]
        out[lay.dist[b]] = ri + dd[b]
        for k, c in lay.extra[b]:
            out[k] = ri + c[0] * dd[b] + c[1] * ud[b] + c[2] * vd[b]
    return out


def _velocity_transform(lay: _Layout, z: np.ndarray, *, zd: np.ndarray | None = None):
    """(q, R, Ṙż or None) by the structured velocity/acceleration analyses."""
    model = lay.model
    q = compute_natural_coordinates(model, z)
    nb, nz = lay.nb, model.nz
    th = z[3:].reshape(nb, 3)
    U = q[lay.v0:lay.a0].reshape(nb, 2, 3)
    u, v = U[:, 0], U[:, 1]
    P = q[:3 * model.n_points].reshape(-1, 3)
    d = P[lay.dist] - P[lay.prox]
    A, dth = _orientation_matrices(u, v, th)
    rhs = np.zeros((nb, 6, 3))
    rhs[:, 3, 0], rhs[:, 4, 1], rhs[:, 5, 2] = -dth[:, 0], -dth[:, 1], -dth[:, 2]
    Y = np.linalg.solve(A, rhs)  # (nb, 6, 3): ∂(u, v)/∂θ_b
    Uth, Vth = Y[:, 0:3], Y[:, 3:6]
    D = _point_matrices(d, u, v)
    prhs = np.zeros((nb, 3, 3))
    prhs[:, 1] = -np.einsum("bi,bij->bj", d, Uth)
    prhs[:, 2] = -np.einsum("bi,bij->bj", d, Vth)
    Dth = np.linalg.solve(D, prhs)  # (nb, 3, 3): ∂d/∂θ_b
    R = np.zeros((model.nq, nz))
    R[lay.u_rows, lay.cols] = Uth
    R[lay.u_rows + 3, lay.cols] = Vth
    R[lay.a0:, 3:] = np.eye(3 * nb)
    pts = R[:3 * model.n_points].reshape(model.n_points, 3, nz)  # a view
    full = np.zeros((3, nb, 3, nz))
    for k, blk in enumerate((Dth, Uth, Vth)):
        full[k][lay.b_, lay.i_, lay.cols] = blk
    root = np.zeros((3, nz))
    root[:, 0:3] = np.eye(3)
    _accumulate_points(lay, root, full[0], full[1], full[2], pts)
    if zd is None:
        return q, R, None
    qd = R @ zd
    Ud = qd[lay.v0:lay.a0].reshape(nb, 2, 3)
    ud, vd = Ud[:, 0], Ud[:, 1]
    P = qd[:3 * model.n_points].reshape(-1, 3)
    ddot = P[lay.dist] - P[lay.prox]
    thd = zd[3:].reshape(nb, 3)
    orhs = -np.concatenate([2.0 * np.stack([np.einsum("bi,bi->b", ud, ud), np.einsum("bi,bi->b", vd, vd),
                                            np.einsum("bi,bi->b", ud, vd)], axis=1),
                            compute_angle_constraint_bias(u, v, th, ud, vd, thd)], axis=1)
    Ya = np.linalg.solve(A, orhs[..., None])[..., 0]
    ua, va = Ya[:, 0:3], Ya[:, 3:6]
    prhs = -np.stack([2.0 * np.einsum("bi,bi->b", ddot, ddot),
                      2.0 * np.einsum("bi,bi->b", ddot, ud) + np.einsum("bi,bi->b", d, ua),
                      2.0 * np.einsum("bi,bi->b", ddot, vd) + np.einsum("bi,bi->b", d, va)], axis=1)
    da = np.linalg.solve(D, prhs[..., None])[..., 0]
    acc = np.zeros(model.nq)
    acc[lay.v0:lay.a0] = np.concatenate([ua, va], axis=1).reshape(-1)
    _accumulate_points(lay, np.zeros(3), da, ua, va, acc[:3 * model.n_points].reshape(-1, 3))
    return q, R, acc


def compute_velocity_transform(model: NaturalModel, z, /, *, zd=None):
    """Structured velocity (and acceleration) analysis at ``z``.

    Parameters
    ----------
    model : NaturalModel
    z : (57,) ndarray
    zd : (57,) ndarray, optional
        Independent velocities; given, ``Ṙż`` is computed too.

    Returns
    -------
    q : (228,) ndarray
        Mixed coordinates (closed-form position analysis).
    R : (228, 57) ndarray
        ``q̇ = R ż`` (eq. 2), ``Φ_q R = 0``.
    rdzd : (228,) ndarray or None
        ``Ṙż``: ``q̈`` of the acceleration analysis with ``z̈ = 0`` (eq. 3).

    Notes
    -----
    The rows of ``Φ_q q̇ = 0`` of one body (``d = r_j − r_i``, angles ``θ``, angle constraints ``φ_θ``) solved in
    tree order, the lumbar velocity and the angle rates being prescribed::

        [ 2uᵀ       0       ]            [ 0                    ]
        [ 0         2vᵀ     ] [u̇]        [ 0                    ]
        [ vᵀ        uᵀ      ] [v̇]  =  −  [ 0                    ]        (6 × 6)
        [ ∂φ_θ/∂u   ∂φ_θ/∂v ]            [ diag(∂φ_θ/∂θ) θ̇      ]

        [2dᵀ; uᵀ; vᵀ] ḋ = −[0; dᵀu̇; dᵀv̇]                                  (3 × 3)
        ṙ_j = ṙ_i + ḋ,   ṙ_k = ṙ_i + c₁ ḋ + c₂ u̇ + c₃ v̇   (extra points)

    ``R`` solves them for the 57 unit ``ż`` at once (each body's ``u̇, v̇, ḋ`` depend on its own angle rates only).
    The acceleration analysis uses the same matrices with the right-hand sides
    ``−[2u̇·u̇, 2v̇·v̇, 2u̇·v̇, φ̈_θ(q̈ = 0)]`` and ``−[2ḋ·ḋ, 2ḋ·u̇ + dᵀü, 2ḋ·v̇ + dᵀv̈]``.
    """
    z = _check(z, model.nz, "z")
    zd = None if zd is None else _check(zd, model.nz, "zd")
    return _velocity_transform(_Layout(model), z, zd=zd)


def compute_velocity_transform_dense(model: NaturalModel, z, /) -> np.ndarray:
    """``R`` (228, 57) by one dense solve ``Φ_d R_d = −Φ_z`` (the independent rows of ``R`` are the identity)."""
    z = _check(z, model.nz, "z")
    q = compute_natural_coordinates(model, z)
    J = compute_constraint_jacobian(model, q)
    dep, ind = model.dependent_indices, model.independent_indices
    R = np.zeros((model.nq, model.nz))
    R[ind] = np.eye(model.nz)
    R[dep] = -scipy.linalg.solve(J[:, dep], J[:, ind])
    return R


def compute_acceleration_term_dense(model: NaturalModel, z, zd, /) -> np.ndarray:
    """``Ṙż`` (228,) by one dense solve ``Φ_d q̈_d = −Φ̇_q q̇`` with ``q̇ = R ż`` and ``z̈ = 0``."""
    z = _check(z, model.nz, "z")
    zd = _check(zd, model.nz, "zd")
    q = compute_natural_coordinates(model, z)
    R = compute_velocity_transform_dense(model, z)
    J = compute_constraint_jacobian(model, q)
    dep = model.dependent_indices
    out = np.zeros(model.nq)
    out[dep] = -scipy.linalg.solve(J[:, dep], compute_constraint_bias(model, q, R @ zd))
    return out


# ---------------------------------------------------------------------------------------------------------
# the map to Pinocchio's coordinates (free flyer at the lumbar point + relative quaternions)
# ---------------------------------------------------------------------------------------------------------
def _parents(model: NaturalModel) -> np.ndarray:
    return np.array([b.parent for b in model.bodies])


def compute_pinocchio_configuration(model: NaturalModel, z, /) -> np.ndarray:
    """Pinocchio configuration of ``z``.

    Parameters
    ----------
    model : NaturalModel
    z : (57,) ndarray
        Lumbar point [m] (ground) and the 18 × 3 absolute angles ``α, β, γ`` [rad] (z-x-y sequence).

    Returns
    -------
    (75,) ndarray
        Lumbar point [m], pelvis quaternion, then each joint's quaternion relative to its parent (x, y, z, w).
    """
    from scipy.spatial.transform import Rotation

    z = _check(z, model.nz, "z")
    Rb = compute_euler_rotation(z[3:].reshape(-1, 3))
    par = _parents(model)
    rel = np.array([Rb[b] if par[b] < 0 else Rb[par[b]].T @ Rb[b] for b in range(len(par))])
    quat = Rotation.from_matrix(rel).as_quat()  # (x, y, z, w)
    return np.r_[z[0:3], quat.reshape(-1)]


def compute_independent_coordinates(model: NaturalModel, q_pin, /) -> np.ndarray:
    """Independent coordinates ``z`` of a Pinocchio configuration.

    The inverse of :func:`compute_pinocchio_configuration`.

    Parameters
    ----------
    model : NaturalModel
    q_pin : (75,) ndarray
        Lumbar point [m], pelvis quaternion, relative joint quaternions (x, y, z, w).

    Returns
    -------
    (57,) ndarray
        Lumbar point [m] and absolute angles [rad] on the branch ``|β| < π/2``, ``α, γ`` in (−π, π]. For a
        trajectory, unwrap ``α`` and ``γ`` over time (``np.unwrap``) to keep ``z`` continuous.
    """
    from scipy.spatial.transform import Rotation

    nb = model.n_bodies
    q_pin = check_vector(q_pin, 7 + 4 * (nb - 1), "q_pin", context=" (a Pinocchio configuration)")
    rel = Rotation.from_quat(q_pin[3:].reshape(nb, 4)).as_matrix()
    par = _parents(model)
    Rb = np.empty_like(rel)
    for b in range(nb):
        Rb[b] = rel[b] if par[b] < 0 else Rb[par[b]] @ rel[b]
    return np.r_[q_pin[0:3], compute_euler_angles(Rb).reshape(-1)]


def compute_pinocchio_velocity_map(model: NaturalModel, z, zd=None, /):
    """``G(z)`` (57, 57) with Pinocchio's velocity ``v = G ż``, and ``Ġ ż`` (57,) when ``zd`` is given.

    Rows: free-flyer linear velocity in the pelvis frame ``R_pᵀ ṗ``; pelvis angular velocity in its frame
    ``R_pᵀ E_p θ̇_p``; each spherical joint's relative angular velocity in the child frame
    ``R_cᵀ (E_c θ̇_c − E_p θ̇_p)``. With ``ω`` the ground angular velocities and ``Ė θ̇`` at ``θ̈ = 0``::

        Ġż = (−R_pᵀ (ω_p × ṗ),  R_pᵀ Ė_p θ̇_p,  R_cᵀ (ω_c × ω_p + Ė_c θ̇_c − Ė_p θ̇_p) ...)

    Then ``M̄ = Gᵀ M_pin G`` and ``h̄ = Gᵀ (M_pin Ġż + h_pin)`` (power: ``τ_z = Gᵀ τ_pin``).
    """
    z = _check(z, model.nz, "z")
    nb = model.n_bodies
    th = z[3:].reshape(nb, 3)
    Rb = compute_euler_rotation(th)
    E = compute_euler_rate_matrix(th)
    par = _parents(model)
    G = np.zeros((model.nz, model.nz))
    G[0:3, 0:3] = Rb[0].T
    for b in range(nb):
        rows = slice(3 + 3 * b, 6 + 3 * b)
        G[rows, rows] = Rb[b].T @ E[b]
        if par[b] >= 0:
            G[rows, 3 + 3 * par[b]:6 + 3 * par[b]] = -Rb[b].T @ E[par[b]]
    if zd is None:
        return G
    zd = _check(zd, model.nz, "zd")
    thd = zd[3:].reshape(nb, 3)
    w = np.einsum("bij,bj->bi", E, thd)
    edot = compute_euler_rate_matrix_derivative(th, thd)
    gdz = np.zeros(model.nz)
    gdz[0:3] = -Rb[0].T @ np.cross(w[0], zd[0:3])
    for b in range(nb):
        rows = slice(3 + 3 * b, 6 + 3 * b)
        if par[b] < 0:
            gdz[rows] = Rb[b].T @ edot[b]
        else:
            p = par[b]
            gdz[rows] = Rb[b].T @ (np.cross(w[b], w[p]) + edot[b] - edot[p])
    return G, gdz


# ---------------------------------------------------------------------------------------------------------
# the engine
# ---------------------------------------------------------------------------------------------------------
class MatrixREngine(Engine):
    """Engine (:class:`biodyn.engines.Engine`) on the matrix-R formulation; ``nq = nv = 57`` (``z``).

    Parameters
    ----------
    spec : ModelSpec
        The 18-segment model (:func:`biodyn.models.segments18_spec`); any spherical-joint tree with
        ground-aligned standing frames works.
    name : str, optional
    require : iterable of str, keyword-only
        Capabilities (:data:`biodyn.engines.CAPABILITIES`) checked now.

    Notes
    -----
    The last ``(z, ż)`` evaluation is cached, so ``inverse_dynamics`` followed by ``forward_dynamics`` at the same
    state (the computed-torque drive) does the projection once. Not thread-safe: use :meth:`copy` per thread.

    Examples
    --------
    >>> from biodyn.models import segments18_spec
    >>> eng = MatrixREngine(segments18_spec(height_m=1.82, mass_kg=85.0))
    >>> z = eng.neutral(); zd = np.zeros(eng.nv)
    >>> tau = eng.inverse_dynamics(z, zd, np.zeros(eng.nv))
    >>> bool(np.allclose(eng.forward_dynamics(z, zd, tau), 0.0, atol=1e-9))
    True
    """

    def __init__(self, spec, /, *, name: str | None = None, require=()):
        self.spec = spec
        self.natural_model = build_natural_model(spec)
        self._lay = _Layout(self.natural_model)
        self.name = name or f"matrix-r {spec.name}"
        self.nq = self.nv = self.natural_model.nz
        self._body_names = tuple(s.name for s in spec.segments)
        self._body_index = {n: i for i, n in enumerate(self._body_names)}
        root = self._body_names[0]
        self._coordinate_names = (f"{root}_tx", f"{root}_ty", f"{root}_tz",
                                  *(f"{b}_{ax}" for b in self._body_names for ax in ("rz", "rx", "ry")))
        self._cache_key: bytes | None = None
        self._cache: tuple | None = None
        self._require(require)

    # ------------------------------------------------------------------ description
    @property
    def coordinate_names(self) -> tuple[str, ...]:
        """``<root>_tx, _ty, _tz`` (lumbar point) then ``<segment>_rz, _rx, _ry`` (the angles α, β, γ)."""
        return self._coordinate_names

    @property
    def body_names(self) -> tuple[str, ...]:
        return self._body_names

    @property
    def segment_masses(self) -> dict[str, float]:
        """Mass of each segment [kg] (e.g. for :func:`biodyn.simulation.table_i_gains`)."""
        return {s.name: float(s.mass) for s in self.spec.segments}

    @property
    def body_masses(self) -> dict[str, float]:
        """Mass of each segment [kg] (:attr:`segment_masses`)."""
        return self.segment_masses

    @property
    def total_mass(self) -> float:
        return float(sum(s.mass for s in self.spec.segments))

    @property
    def coordinate_bodies(self) -> tuple[str, ...]:
        """(57) the root for the three lumbar-point translations, then each segment for its three angles."""
        root = self._body_names[0]
        return (root, root, root, *(b for b in self._body_names for _ in range(3)))

    @property
    def base_indices(self) -> np.ndarray:
        """The lumbar-point translations and the root angles, ``arange(6)``."""
        return np.arange(6)

    def body_placement(self, q: np.ndarray, body: str, /) -> tuple[np.ndarray, np.ndarray]:
        """(R (3, 3) segment → ground, p (3,) its proximal point in ground [m]) (the frame of :meth:`body_jacobian`)."""
        z = _check(q, self.nq, "z")
        b = self._body(body)
        model = self.natural_model
        qn = compute_natural_coordinates(model, z)
        return compute_euler_rotation(z[3 + 3 * b:6 + 3 * b]), qn[model.point_slice(model.bodies[b].proximal)].copy()

    @property
    def gravity(self) -> np.ndarray:
        return self.natural_model.gravity.copy()

    def copy(self) -> "MatrixREngine":
        return MatrixREngine(self.spec, name=self.name)

    # ------------------------------------------------------------------ configuration space
    def neutral(self) -> np.ndarray:
        """Standing posture with the lumbar point at the ground origin: ``z = 0`` (57,)."""
        return np.zeros(self.nq)

    def integrate(self, q: np.ndarray, dq: np.ndarray, /) -> np.ndarray:
        """``z + dz`` (minimal coordinates; valid while every ``|β| < π/2``)."""
        return _check(q, self.nq, "z") + _check(dq, self.nv, "dz")

    def difference(self, q0: np.ndarray, q1: np.ndarray, /) -> np.ndarray:
        """``z1 − z0``."""
        return _check(q1, self.nq, "z1") - _check(q0, self.nq, "z0")

    def natural_coordinates(self, q: np.ndarray, /) -> np.ndarray:
        """The 228 mixed coordinates of ``z`` (closed-form position analysis)."""
        return compute_natural_coordinates(self.natural_model, _check(q, self.nq, "z"))

    def body_rotations(self, q: np.ndarray, /) -> np.ndarray:
        """(18, 3, 3) absolute rotations of the bodies (segment frame → ground)."""
        return compute_euler_rotation(_check(q, self.nq, "z")[3:].reshape(-1, 3))

    # ------------------------------------------------------------------ projection
    def project(self, q: np.ndarray, v: np.ndarray, /) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The projected equations at ``(z, ż)`` (seed 1, eqs. 4–5).

        Returns
        -------
        Mbar : (57, 57) ndarray
            ``Rᵀ M R`` [kg, kg·m, kg·m²].
        Qbar : (57,) ndarray
            ``Rᵀ (Q_g − M Ṙż)`` [N, N·m], gravity included.
        R : (228, 57) ndarray
        q : (228,) ndarray
            Mixed coordinates.

        Notes
        -----
        ``M`` is block-diagonal per body (``W_b ⊗ 𝟙₃`` on its 12 coordinates ``(r_i, r_j, u, v)``), so with
        ``R_b`` the body's 12 rows of ``R``: ``M̄ = Σ_b R_bᵀ (W_b ⊗ 𝟙₃) R_b`` and ``Q̄ = Σ_b R_bᵀ (Q_g,b −
        (W_b ⊗ 𝟙₃)(Ṙż)_b)``, one (216 × 57)ᵀ(216 × 57) product. The arrays are the engine's cache of the last
        state: copy them before modifying.
        """
        z, zd = _check(q, self.nq, "z"), _check(v, self.nv, "zd")
        key = z.tobytes() + zd.tobytes()
        if key == self._cache_key and self._cache is not None:
            return self._cache
        lay = self._lay
        qn, R, rdzd = _velocity_transform(lay, z, zd=zd)
        nb, nz = lay.nb, self.nv
        Re = R[lay.body_idx]  # (nb, 12, nz)
        T = np.einsum("bkl,blcn->bkcn", lay.weights, Re.reshape(nb, 4, 3, nz)).reshape(-1, nz)
        Rf = Re.reshape(-1, nz)
        Mbar = Rf.T @ T
        Mbar = 0.5 * (Mbar + Mbar.T)
        mrd = np.einsum("bkl,blc->bkc", lay.weights, rdzd[lay.body_idx].reshape(nb, 4, 3)).reshape(-1)
        Qbar = Rf.T @ (lay.gravity_e.reshape(-1) - mrd)
        self._cache_key, self._cache = key, (Mbar, Qbar, R, qn)
        return self._cache

    def mass_matrix(self, q: np.ndarray, /) -> np.ndarray:
        """``M̄ = Rᵀ M R`` (57, 57) [kg, kg·m, kg·m²]."""
        return self.project(q, np.zeros(self.nv))[0].copy()

    def bias_forces(self, q: np.ndarray, v: np.ndarray, /) -> np.ndarray:
        """``h = −Q̄ = Rᵀ (M Ṙż − Q_g)`` (57,) [N, N·m]: velocity and gravity terms."""
        return -self.project(q, v)[1]

    def gravity_forces(self, q: np.ndarray, /) -> np.ndarray:
        """``−Rᵀ Q_g`` (57,) [N, N·m]."""
        return -self.project(q, np.zeros(self.nv))[1]

    def external_forces(self, q: np.ndarray, external: Sequence[ExternalWrench], /) -> np.ndarray:
        """Generalized forces (57,) [N, N·m] of external wrenches: ``Σ J_pᵀ f + J_ωᵀ m``.

        ``J_p = R_{r_i} − [p − r_i]× E(θ_b)`` (point ``p`` of body ``b`` with proximal point ``r_i``), ``J_ω = E(θ_b)``
        on the body's angle columns (absolute angles: a body's angular velocity depends only on its own angles).
        """
        z = _check(q, self.nq, "z")
        out = np.zeros(self.nv)
        if not external:
            return out
        model = self.natural_model
        qn, R, _ = _velocity_transform(self._lay, z)
        Rb = self.body_rotations(z)
        E = compute_euler_rate_matrix(z[3:].reshape(-1, 3))
        for w in external:
            b = self._body(w.applied_to)
            f, m, p = wrench_vectors(w)
            if w.expressed_in != "ground":
                Rf = Rb[self._body(w.expressed_in)]
                f, m = Rf @ f, Rf @ m
            if w.point_expressed_in != "ground":
                k = self._body(w.point_expressed_in)
                p = qn[model.point_slice(model.bodies[k].proximal)] + Rb[k] @ p
            ri = qn[model.point_slice(model.bodies[b].proximal)]
            cols = slice(3 + 3 * b, 6 + 3 * b)
            out += R[model.point_slice(model.bodies[b].proximal)].T @ f
            out[cols] += E[b].T @ (np.cross(p - ri, f) + m)
        return out

    def body_jacobian(self, q: np.ndarray, body: str, /, *, reference: str = "local_world_aligned") -> np.ndarray:
        """Jacobian (6, 57) of ``body``'s frame (origin at its proximal point), rows [linear; angular].

        ``"local_world_aligned"``: velocity of the origin and angular velocity in ground axes; ``"local"``: both in
        the body frame; ``"world"``: Pinocchio's spatial velocity (the velocity of the body point at the ground
        origin), ground axes. Linear rows: the proximal point's rows of ``R``; angular: ``E(θ_b)`` on the body's
        own angle columns.
        """
        z = _check(q, self.nq, "z")
        if reference not in ("local_world_aligned", "local", "world"):
            raise ConfigError(f"reference must be one of ['world', 'local', 'local_world_aligned']; got {reference!r}")
        b = self._body(body)
        model = self.natural_model
        qn, R, _ = _velocity_transform(self._lay, z)
        ps = model.point_slice(model.bodies[b].proximal)
        J = np.zeros((6, self.nv))
        J[:3] = R[ps]
        J[3:, 3 + 3 * b:6 + 3 * b] = compute_euler_rate_matrix(z[3 + 3 * b:6 + 3 * b])
        if reference == "local":
            Rb = compute_euler_rotation(z[3 + 3 * b:6 + 3 * b])
            J = np.vstack([Rb.T @ J[:3], Rb.T @ J[3:]])
        elif reference == "world":
            p = qn[ps]
            J[:3] -= np.cross(J[3:].T, p).T  # v(O) = v(p) + ω × (O − p) = v(p) − ω × p
        return J

    def _body(self, name: str) -> int:
        try:
            return self._body_index[name]
        except KeyError:
            raise ConfigError(f"body {name!r} is not in model {self.name!r}; "
                              f"bodies: {list(self._body_names)}") from None

    # ------------------------------------------------------------------ dynamics
    def inverse_dynamics(self, q, v, a, /, *, external: Sequence[ExternalWrench] = ()) -> np.ndarray:
        """``τ = M̄ z̈ − Q̄ − Q̄_ext`` (57,) [N, N·m]."""
        Mbar, Qbar, _, _ = self.project(q, v)
        tau = Mbar @ _check(a, self.nv, "a") - Qbar
        if external:
            tau -= self.external_forces(q, external)
        return tau

    def forward_dynamics(self, q, v, tau, /, *, external: Sequence[ExternalWrench] = ()) -> np.ndarray:
        """``z̈ = M̄⁻¹ (Q̄ + Q̄_ext + τ)`` (57,) (Cholesky, ``scipy.linalg.cho_solve``)."""
        Mbar, Qbar, _, _ = self.project(q, v)
        rhs = Qbar + _check(tau, self.nv, "tau")
        if external:
            rhs = rhs + self.external_forces(q, external)
        return scipy.linalg.cho_solve(scipy.linalg.cho_factor(Mbar), rhs)

    def inverse_mass_matrix(self, q: np.ndarray, /) -> np.ndarray:
        """``M̄⁻¹`` (57, 57)."""
        Mbar = self.project(q, np.zeros(self.nv))[0]
        return scipy.linalg.cho_solve(scipy.linalg.cho_factor(Mbar), np.eye(self.nv))


def build_matrix_r_18seg(*, height_m: float, mass_kg: float, **kwargs) -> MatrixREngine:
    """The seed-1 18-segment model on the matrix-R engine (keywords of :func:`biodyn.models.segments18_spec`)."""
    return MatrixREngine(segments18_spec(height_m=height_m, mass_kg=mass_kg, **kwargs))
