"""The engine interface used by estimation, dynamics and simulation.

An engine wraps one immutable multibody model (Pinocchio, OpenSim, natural coordinates ...) and answers
rigid-body dynamics queries for a configuration ``q`` (nq,), velocity ``v`` (nv,), acceleration ``a`` (nv,).
Engines own a private workspace (Pinocchio ``Data``, OpenSim ``State``); they are *not* thread-safe —
make one engine per thread/process (``engine.copy()``).

Conventions
-----------
* ``q`` is moved with :meth:`Engine.integrate` / :meth:`Engine.difference` (never ``q + dq`` for a free-flyer).
* Generalized forces ``tau`` (nv,) [N or N·m] are conjugate to ``v``.
* External loads are :class:`ExternalWrench` objects (OpenSim words): ``applied_to`` a body, force and moment
  ``expressed_in`` a frame (``"ground"`` or a body name), moment taken about ``point`` (in ``point_expressed_in``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol, Sequence, runtime_checkable

import numpy as np

__all__ = ["ExternalWrench", "Engine", "DifferentiableEngine", "KinematicsEngine", "wrench_vectors", "check_vector"]


@dataclass(frozen=True)
class ExternalWrench:
    """A wrench at one instant acting on one body.

    Parameters
    ----------
    applied_to : str
        Body name in the engine's model.
    force : (3,) ndarray [N]
    moment : (3,) ndarray [N·m], about ``point``.
    point : (3,) ndarray [m]
    expressed_in : str
        Frame of ``force`` and ``moment`` (``"ground"`` or a body name).
    point_expressed_in : str
        Frame of ``point``.
    """

    applied_to: str
    force: np.ndarray
    moment: np.ndarray = field(default_factory=lambda: np.zeros(3))
    point: np.ndarray = field(default_factory=lambda: np.zeros(3))
    expressed_in: str = "ground"
    point_expressed_in: str = "ground"


def check_vector(x, n: int, what: str, /, *, context: str = "") -> np.ndarray:
    """``x`` as a finite float (n,) array for an engine query.

    Parameters
    ----------
    x : array_like
    n : int
        Expected length (nq or nv).
    what : str
        The argument's name in messages (``"q"``, ``"v"``, ``"tau"`` ...).
    context : str, keyword-only
        Appended after the expected shape (e.g. the model, or what the coordinates are).

    Raises
    ------
    ShapeError
        Not numeric, or not of shape (n,).
    DataGapError
        NaN or infinite entries (their indices are named).
    """
    from biodyn.errors import DataGapError, ShapeError

    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"{what} must be a numeric array of shape ({n},){context}; could not convert it: {exc}"
                         ) from None
    if a.shape != (n,):
        raise ShapeError(f"{what} must have shape ({n},){context}; got {a.shape}")
    bad = np.flatnonzero(~np.isfinite(a))
    if bad.size:
        raise DataGapError(f"{what} has NaN/Inf at index {bad[:5].tolist()}{context}; fill or trim the gaps first "
                           "(biodyn.signal.fill_gaps)")
    return a


def wrench_vectors(w: ExternalWrench, /) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(force, moment, point)`` of ``w`` as finite float (3,) arrays, in their own frames.

    Raises
    ------
    ShapeError
        A vector is not 3 numbers.
    DataGapError
        A vector has NaN or infinite entries.
    """
    try:  # one array for the three vectors: this runs once per wrench and frame
        x = np.array((w.force, w.moment, w.point), dtype=float)
    except (TypeError, ValueError):
        x = None
    if x is None or x.shape != (3, 3) or not math.isfinite(x.sum()):
        return _check_wrench_vectors(w)
    return x[0], x[1], x[2]


def _check_wrench_vectors(w: ExternalWrench) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The vectors one by one (any shape with 3 entries), or the error naming the bad one."""
    from biodyn.errors import DataGapError, ShapeError

    out = []
    for what, unit in (("force", "N"), ("moment", "N·m"), ("point", "m")):
        try:
            x = np.asarray(getattr(w, what), dtype=float).reshape(3)
        except (TypeError, ValueError):
            raise ShapeError(f"ExternalWrench on {w.applied_to!r}: {what} must be 3 numbers (x, y, z) [{unit}], "
                             f"found {getattr(w, what)!r}") from None
        if not np.isfinite(x).all():
            raise DataGapError(f"ExternalWrench on {w.applied_to!r}: {what} is not finite ({x}); pass a zero wrench "
                               "(or leave it out) for frames without a measured load")
        out.append(x)
    return out[0], out[1], out[2]


@runtime_checkable
class Engine(Protocol):
    """Rigid-body dynamics of one model. See the module docstring for conventions."""

    name: str
    nq: int
    nv: int

    @property
    def coordinate_names(self) -> tuple[str, ...]:
        """Names of the nv velocity coordinates (in the order of ``v``)."""

    @property
    def body_names(self) -> tuple[str, ...]: ...

    def neutral(self) -> np.ndarray:
        """Neutral configuration (nq,)."""

    def integrate(self, q: np.ndarray, dq: np.ndarray, /) -> np.ndarray:
        """Configuration reached from ``q`` by the displacement ``dq`` (nv,) (``pin.integrate``)."""

    def difference(self, q0: np.ndarray, q1: np.ndarray, /) -> np.ndarray:
        """Displacement (nv,) from ``q0`` to ``q1`` (``pin.difference``)."""

    def mass_matrix(self, q: np.ndarray, /) -> np.ndarray:
        """Joint-space inertia matrix M(q), (nv, nv), symmetric."""

    def bias_forces(self, q: np.ndarray, v: np.ndarray, /) -> np.ndarray:
        """Nonlinear effects h(q, v) = C(q, v) v + g(q), (nv,) — the ID torques at zero acceleration."""

    def inverse_dynamics(self, q, v, a, /, *, external: Sequence[ExternalWrench] = ()) -> np.ndarray:
        """tau = M(q) a + h(q, v) - Σ J_iᵀ f_ext,i  (nv,)."""

    def forward_dynamics(self, q, v, tau, /, *, external: Sequence[ExternalWrench] = ()) -> np.ndarray:
        """a = M(q)⁻¹ (tau + Σ J_iᵀ f_ext,i - h(q, v))  (nv,)."""


@runtime_checkable
class DifferentiableEngine(Engine, Protocol):
    """An engine with analytic derivatives (the Pinocchio engine). Optional capability: check with ``isinstance``.

    Derivatives with respect to ``q`` are taken on the configuration manifold: column k is
    d f(integrate(q, ε e_k)) / dε at ε = 0.
    """

    def rnea_derivatives(self, q, v, a, /, *, external: Sequence[ExternalWrench] = ()
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(∂tau/∂q, ∂tau/∂v, M), each (nv, nv)."""

    def aba_derivatives(self, q, v, tau, /, *, external: Sequence[ExternalWrench] = ()
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(∂a/∂q, ∂a/∂v, ∂a/∂tau = M⁻¹), each (nv, nv)."""


@runtime_checkable
class KinematicsEngine(Engine, Protocol):
    """An engine that exposes body placements and point Jacobians (used by inverse kinematics, marker fits)."""

    @property
    def total_mass(self) -> float:
        """[kg]."""

    def body_placement(self, q: np.ndarray, body: str, /) -> tuple[np.ndarray, np.ndarray]:
        """(R (3, 3), p (3,)) of ``body`` in ground [m]."""

    def point_positions(self, q: np.ndarray, bodies: Sequence[str], points, /) -> np.ndarray:
        """Ground positions (M, 3) [m] of body-fixed points (M, 3) [m, body frames]."""

    def point_jacobians(self, q: np.ndarray, bodies: Sequence[str], points, /) -> tuple[np.ndarray, np.ndarray]:
        """Positions (M, 3) and linear-velocity Jacobians (M, 3, nv) in ground of body-fixed points."""

    def centre_of_mass(self, q: np.ndarray, /) -> np.ndarray:
        """Whole-body centre of mass (3,) in ground [m]."""
