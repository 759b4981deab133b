"""The 18-segment, 57-DOF whole-body model of Cuadrado et al. (seed 1), as pure data and as a Pinocchio model.

Segments (parent → child): pelvis (root, free) → torso → neck → head; pelvis → thigh → shank → hindfoot →
forefoot (each side); torso → arm → forearm → hand (each side). All 17 joints are spherical: 6 + 17 × 3 = 57 DOF.

Frames and conventions
----------------------
* Every segment frame has its origin at the segment's **proximal joint centre** and, in the neutral stance
  (all joint rotations identity), is aligned with the ground frame: **x forward, y up, z right** (OpenSim's
  ground convention). Gravity is (0, −9.81, 0) m/s².
* The **free-flyer origin is the lumbar joint centre** (the torso–pelvis joint, at the level of the omphalion,
  top of de Leva's lower trunk). The free-flyer configuration is Pinocchio's: position of the lumbar point in
  ground [m] + unit quaternion (x, y, z, w) of the pelvis; its velocity is (linear, angular) in the pelvis frame.
* Spherical joints: quaternion configuration; velocity = angular velocity of the child relative to the parent,
  in the child frame. Coordinate names ``<joint>_rx, _ry, _rz`` label those three components.
* Each segment has a proximal point (its frame origin) and a distal point (the child joint, or for the head,
  hands and forefeet the vertex, 3rd metacarpale and toe tip; for the pelvis the mid-hip point), as the
  natural-coordinates formulation of the seed needs them.

Parameters (``segments18_spec``)
--------------------------------
Without measurements every segment comes from de Leva (1996) scaled to height and mass. With
:class:`~biodyn.anthropometry.vaughan.LowerLimbMeasurements` the thighs, shanks and feet come from Vaughan et al.'s
regressions (seed 1: "for the lower limbs, by applying correlation equations from a reduced set of measurements");
the upper body (pelvis, torso, neck, head, arms) from the scaled de Leva tables; then a **second scaling**
multiplies the masses and inertias of the upper body so that the total equals the body mass (seed 1, section II).

Model choices not given by de Leva (documented, overridable through :class:`Geometry`): the neck is the de Leva
head segment's lower part (``neck_mass_fraction`` of its mass) between the suprasternale level and the head joint,
its length closing the stature, a uniform cylinder (the head keeps de Leva's radii of gyration); hip joint centres
``hip_width_ratio × height`` apart; shoulder joint centres
``shoulder_width_ratio × height`` apart and ``shoulder_drop_ratio × height`` below the suprasternale; ankle joint
``ankle_height_ratio × height`` above the floor; the foot (heel → toe tip) is split at the metatarsophalangeal
joint into hindfoot and forefoot keeping the foot's CM and its principal moments about the CM.

References
----------
J. Cuadrado, U. Lugris, R. Pàmies-Vilà, J.M. Font-Llagunes, "Forward dynamics for gait analysis as an intermediate
step to motion prediction" (seed 1).
P. de Leva, J. Biomech. 29(9):1223–1230, 1996. https://doi.org/10.1016/0021-9290(95)00178-6
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from biodyn._deprecation import moved
from biodyn.anthropometry.deleva import ScaledSegment, scale_deleva_segments
from biodyn.errors import ConfigError

if TYPE_CHECKING:  # pragma: no cover
    from biodyn.anthropometry.vaughan import LowerLimbMeasurements

__all__ = [
    "Segment",
    "ModelSpec",
    "Geometry",
    "SEGMENT_NAMES",
    "JOINT_NAMES",
    "UPPER_BODY",
    "LOWER_LIMBS",
    "LegLengths",
    "lengths_from_info",
    "segments18_spec",
    "standing_configuration",
]

SIDES = ("r", "l")
# depth-first order (Pinocchio's algorithms need every subtree contiguous in v)
SEGMENT_NAMES = ("pelvis", "torso", "neck", "head",
                 *(f"{s}_{side}" for side in SIDES for s in ("arm", "forearm", "hand")),
                 *(f"{s}_{side}" for side in SIDES for s in ("thigh", "shank", "hindfoot", "forefoot")))
_JOINT_OF = {"pelvis": "pelvis", "torso": "lumbar", "neck": "lower_neck", "head": "upper_neck",
             **{f"{s}_{side}": f"{j}_{side}" for side in SIDES for s, j in
                (("thigh", "hip"), ("shank", "knee"), ("hindfoot", "ankle"), ("forefoot", "mtp"),
                 ("arm", "shoulder"), ("forearm", "elbow"), ("hand", "wrist"))}}
JOINT_NAMES = tuple(_JOINT_OF[s] for s in SEGMENT_NAMES)
LOWER_LIMBS = tuple(f"{s}_{side}" for side in SIDES for s in ("thigh", "shank", "hindfoot", "forefoot"))
UPPER_BODY = tuple(s for s in SEGMENT_NAMES if s not in LOWER_LIMBS)

_V3 = tuple[float, float, float]
_M33 = tuple[_V3, _V3, _V3]


def _t3(x) -> _V3:
    a = np.asarray(x, dtype=float).reshape(3)
    return (float(a[0]), float(a[1]), float(a[2]))


def _t33(x) -> _M33:
    a = np.asarray(x, dtype=float).reshape(3, 3)
    return tuple(_t3(r) for r in a)  # type: ignore[return-value]


@dataclass(frozen=True)
class Segment:
    """One rigid segment (all vectors in the segment frame, [m]; see the module docstring for the frames).

    Attributes
    ----------
    name : str
    parent : str or None
    joint : str
        Name of the joint between ``parent`` and this segment (``"pelvis"`` for the free-flyer: coordinates ``pelvis_tx
        … pelvis_rz``).
    joint_offset : (3,) tuple
        Position of this segment's proximal joint centre in the *parent* frame [m] (neutral orientation:
        identity).
    mass : float
        [kg].
    com : (3,) tuple
        Centre of mass [m].
    inertia : (3, 3) tuple
        Inertia tensor about the CM, segment axes [kg·m²].
    distal_point : (3,) tuple
        [m]; the proximal point is the origin.
    """

    name: str
    parent: str | None
    joint: str
    joint_offset: _V3
    mass: float
    com: _V3
    inertia: _M33
    distal_point: _V3

    @property
    def proximal_point(self) -> np.ndarray:
        """(3,) ndarray, the origin [m]."""
        return np.zeros(3)

    @property
    def inertia_matrix(self) -> np.ndarray:
        """(3, 3) ndarray [kg·m²] about the CM."""
        return np.array(self.inertia)


@dataclass(frozen=True)
class Geometry:
    """Geometric model choices, as ratios of the stature (see the module docstring)."""

    hip_width_ratio: float = 0.095
    shoulder_width_ratio: float = 0.20
    shoulder_drop_ratio: float = 0.02
    ankle_height_ratio: float = 0.039
    heel_to_ankle_ratio_of_foot: float = 0.20
    mtp_ratio_of_foot: float = 0.72
    mtp_height_ratio_of_ankle: float = 0.35
    toe_height_ratio_of_ankle: float = 0.10
    neck_mass_fraction: float = 0.20


@dataclass(frozen=True)
class ModelSpec:
    """Immutable description of a tree of rigid segments joined by spherical joints (free-flyer root).

    Attributes
    ----------
    name : str
    segments : tuple of Segment
        Parents come before children.
    height_m, mass_kg : float
        The subject.
    gravity : (3,) tuple
        [m/s²], ground frame.
    method : str
        How the parameters were obtained.
    points : dict
        Named anatomical points per segment frame [m]: ``{segment: {point: (x, y, z)}}``.
    """

    name: str
    segments: tuple[Segment, ...]
    height_m: float
    mass_kg: float
    gravity: _V3 = (0.0, -9.81, 0.0)
    method: str = ""
    points: dict = field(default_factory=dict, compare=False)

    def __post_init__(self):
        seen = set()
        open_chain: list[str] = []  # the current root-to-leaf path of the depth-first traversal
        for s in self.segments:
            if s.parent is not None and s.parent not in seen:
                raise ConfigError(f"segment {s.name!r}: parent {s.parent!r} must come before it in the list")
            while open_chain and open_chain[-1] != s.parent:
                open_chain.pop()
            if s.parent is not None and not open_chain:
                raise ConfigError(f"segments must be in depth-first order (each subtree contiguous, as Pinocchio"
                                  f" requires): {s.name!r} comes after its parent {s.parent!r}'s subtree was closed")
            open_chain.append(s.name)
            if s.name in seen:
                raise ConfigError(f"duplicate segment name {s.name!r}")
            seen.add(s.name)
            if not s.mass > 0:
                raise ConfigError(f"segment {s.name!r}: mass must be > 0 kg, got {s.mass}")
            ev = np.linalg.eigvalsh(s.inertia_matrix)
            if ev.min() <= 0 or ev.max() > ev.sum() - ev.max() + 1e-12 * ev.sum():
                raise ConfigError(f"segment {s.name!r}: inertia about the CM must be positive definite and satisfy"
                                  f" the triangle inequality; principal moments {ev}")

    @property
    def names(self) -> tuple[str, ...]:
        """Segment names in model order."""
        return tuple(s.name for s in self.segments)

    @property
    def total_mass(self) -> float:
        """Sum of the segment masses [kg]."""
        return float(sum(s.mass for s in self.segments))

    def segment(self, name: str, /) -> Segment:
        """The segment called ``name``."""
        for s in self.segments:
            if s.name == name:
                return s
        raise ConfigError(f"no segment {name!r} in model {self.name!r}; segments: {list(self.names)}")

    def neutral_positions(self) -> dict[str, np.ndarray]:
        """Ground position [m] of each segment origin (proximal joint) in the neutral stance, lumbar point at 0."""
        out: dict[str, np.ndarray] = {}
        for s in self.segments:
            base = np.zeros(3) if s.parent is None else out[s.parent]
            out[s.name] = base + np.asarray(s.joint_offset)
        return out

    @property
    def lumbar_height_m(self) -> float:
        """Height of the lumbar point above the floor in the neutral stance [m] (floor under the heels)."""
        return float(-self.points["hindfoot_r"]["heel"][1] - self.neutral_positions()["hindfoot_r"][1])


# ---------------------------------------------------------------------------------------------------------
# inertia helpers
# ---------------------------------------------------------------------------------------------------------
def _inertia_from_moments(moments_xyz) -> np.ndarray:
    return np.diag(np.asarray(moments_xyz, dtype=float))


def _parallel_axis(m: float, d) -> np.ndarray:
    d = np.asarray(d, dtype=float)
    return m * (d @ d * np.eye(3) - np.outer(d, d))


def _combine(parts) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass, CM and inertia about the CM of rigidly joined parts [(m, com (3,), I about own CM (3,3)), ...]."""
    m: float = sum(p[0] for p in parts)
    c = np.asarray(sum(p[0] * np.asarray(p[1]) for p in parts)) / m
    inertia = np.asarray(sum(p[2] + _parallel_axis(p[0], np.asarray(p[1]) - c) for p in parts))
    return m, c, inertia


def _cylinder(m: float, length: float, axis: int, density: float = 1050.0) -> np.ndarray:
    """Inertia about the CM of a uniform solid cylinder of mass m [kg], length [m] along ``axis``."""
    r2 = m / (density * math.pi * length)
    d = np.full(3, m * (3.0 * r2 + length * length) / 12.0)
    d[axis] = 0.5 * m * r2
    return np.diag(d)


def _split_off(m: float, c, inertia, *, small_com, small_length: float, axis: int, small_fraction=None,
               big_com=None, keep_radii: bool = False):
    """Split a segment (mass m, CM c, inertia about c) into a big part and a small uniform cylinder.

    The small part (mass ``small_fraction·m``, CM ``small_com``, a uniform cylinder of ``small_length`` along
    ``axis`` at 1050 kg/m³) is removed; the big part keeps the rest, so that mass, CM and inertia of the whole are
    unchanged. Without ``small_fraction`` the mass split is the one that puts the whole CM on the line from
    ``big_com`` to ``small_com`` (lever rule). With ``keep_radii`` the big part instead keeps the whole's radii
    of gyration about its own CM (inertia × mb/m): the whole's inertia is then not exactly preserved, but the big
    part's stays physically valid when the small part sits far from the CM (the neck below the head).
    """
    c = np.asarray(c, float)
    cs = np.asarray(small_com, float)
    if small_fraction is None:
        u = cs - np.asarray(big_com, float)
        small_fraction = float((c - np.asarray(big_com, float)) @ u / (u @ u))
    if not 0.0 < small_fraction < 0.5:
        raise ConfigError(f"segment split: the small part's mass fraction {small_fraction:.3f} is outside (0, 0.5);"
                          " check the geometry ratios")
    ms = m * small_fraction
    mb = m - ms
    cb = (m * c - ms * cs) / mb
    Is = _cylinder(ms, small_length, axis)
    if keep_radii:
        Ib = np.asarray(inertia, float) * (mb / m)
    else:
        Ib = np.asarray(inertia, float) - Is - _parallel_axis(ms, cs - c) - _parallel_axis(mb, cb - c)
    return (mb, cb, Ib), (ms, cs, Is)


# ---------------------------------------------------------------------------------------------------------
# the 18-segment spec
# ---------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class LegLengths:
    """Segment lengths of one leg measured between joint centres (e.g. the marker-defined model's).

    Attributes
    ----------
    thigh_m : float
        Hip joint centre → knee joint centre [m].
    shank_m : float
        Knee joint centre → ankle joint centre [m].
    foot_m : float or None
        Foot length (heel → toe markers of a static trial) [m]: de Leva's foot scaled to it; None: from the stature.
    ankle_height_m : float or None
        Ankle joint centre above the floor (static trial) [m]; None: ``Geometry.ankle_height_ratio`` × stature.
    """

    thigh_m: float
    shank_m: float
    foot_m: float | None = None
    ankle_height_m: float | None = None

    def __post_init__(self):
        for name, v, lo, hi, what in (("thigh_m", self.thigh_m, 0.1, 0.8, "a joint-centre distance"),
                                      ("shank_m", self.shank_m, 0.1, 0.8, "a joint-centre distance"),
                                      ("foot_m", self.foot_m, 0.08, 0.4, "a foot length"),
                                      ("ankle_height_m", self.ankle_height_m, 0.02, 0.2, "an ankle height")):
            if v is not None and not (math.isfinite(v) and lo < v < hi):
                raise ConfigError(f"LegLengths.{name} must be {what} in metres in ({lo:g}, {hi:g}); got {v!r}")


def lengths_from_info(segment_lengths: Mapping | None, /) -> dict:
    """The :func:`segments18_spec` keywords of a ``biodyn id`` run's ``results.json`` ``info.segment_lengths``.

    Parameters
    ----------
    segment_lengths : Mapping or None
        ``{"source", "thigh_m": {"L", "R"}, "shank_m": {"L", "R"}, "hip_width_m", …}`` [m] as ``load_model``
        writes it; None (a run without it) or ``source = "height"``: the height-scaled model.

    Returns
    -------
    dict
        ``{"leg_lengths": {"r": LegLengths, "l": LegLengths}, "hip_width_m": float}``, or ``{}``: pass it to
        :func:`segments18_spec` / ``build_18seg`` with the run's height and mass to rebuild the run's model.
    """
    if not segment_lengths or segment_lengths.get("source") == "height":
        return {}
    try:
        extra = {k: segment_lengths[k] for k in ("foot_m", "ankle_height_m") if segment_lengths.get(k)}
        return {"leg_lengths": {s.lower(): LegLengths(float(segment_lengths["thigh_m"][s]),
                                                      float(segment_lengths["shank_m"][s]),
                                                      **{k: float(v[s]) for k, v in extra.items()}) for s in "LR"},
                "hip_width_m": float(segment_lengths["hip_width_m"])}
    except (KeyError, TypeError) as exc:
        raise ConfigError(f"info.segment_lengths must hold thigh_m and shank_m per side (L, R) and hip_width_m [m]; "
                          f"{exc!r} is missing or malformed in {dict(segment_lengths)!r}") from None


def segments18_spec(*, height_m: float, mass_kg: float, sex: str = "male",
                    measurements: LowerLimbMeasurements | tuple[LowerLimbMeasurements, LowerLimbMeasurements]
                    | None = None,
                    leg_lengths: Mapping[str, LegLengths] | None = None,
                    hip_width_m: float | None = None,
                    geometry: Geometry = Geometry(),
                    gravity=(0.0, -9.81, 0.0)) -> ModelSpec:
    """Parameters of the seed-1 18-segment model for one subject.

    Parameters
    ----------
    height_m : float
        Stature [m].
    mass_kg : float
        Body mass [kg].
    sex : {"male", "female"}
        Which de Leva table.
    measurements : LowerLimbMeasurements or (right, left) pair, optional
        Vaughan et al.'s leg measurements. Given: lower limbs from the regressions, upper body from de Leva, then
        the upper body rescaled to the total mass (seed 1). Omitted: de Leva everywhere (the same second scaling
        makes the total exact).
    leg_lengths : mapping ``{"r": LegLengths, "l": LegLengths}``, optional
        Thigh (hip → knee centre) and shank (knee → ankle centre) lengths per leg, e.g. measured from the
        marker-defined joint centres (:func:`biodyn.models.marker_model.joint_centre_lengths`). Given: those
        lengths, and de Leva's thigh and shank scaled to them and to the body mass (mass = fraction × ``mass_kg``,
        CM = fraction × length, principal moments ∝ length²); likewise the foot and the ankle height where a leg
        gives ``foot_m`` / ``ankle_height_m`` (else from the stature); the neck still closes the stature (with the
        right leg). Not with ``measurements``.
    hip_width_m : float, optional
        Distance between the hip joint centres [m]; default ``geometry.hip_width_ratio × height_m``.
    geometry : Geometry
        Model choices (ratios of the stature).
    gravity : (3,) array_like
        [m/s²] in ground.

    Returns
    -------
    ModelSpec

    Examples
    --------
    >>> spec = segments18_spec(height_m=1.82, mass_kg=85.0)
    >>> len(spec.segments), round(spec.total_mass, 9)
    (18, 85.0)
    """
    if not (math.isfinite(height_m) and 0.5 < height_m < 2.6):
        raise ConfigError(f"height_m must be a stature in metres in (0.5, 2.6); got {height_m!r}")
    if not (math.isfinite(mass_kg) and 5.0 < mass_kg < 400.0):
        raise ConfigError(f"mass_kg must be a body mass in kg in (5, 400); got {mass_kg!r}")
    g = geometry
    H = height_m
    dl = scale_deleva_segments(height_m=H, mass_kg=mass_kg, sex=sex,
                               names=("head", "head_2", "upper_trunk", "middle_trunk", "lower_trunk", "upper_arm",
                                      "forearm", "hand", "thigh", "shank_2", "foot"))
    if measurements is not None:  # Vaughan's regressions, loaded only when measurements are given
        from biodyn.anthropometry.vaughan import LowerLimbMeasurements, estimate_lower_limb_segments

        if isinstance(measurements, LowerLimbMeasurements):
            measurements = (measurements, measurements)
    if leg_lengths is not None:
        if measurements is not None:
            raise ConfigError("segments18_spec: give leg_lengths (joint-centre lengths) or measurements (Vaughan's "
                              "regressions), not both")
        if set(leg_lengths) != set(SIDES) or not all(isinstance(v, LegLengths) for v in leg_lengths.values()):
            raise ConfigError("leg_lengths must map 'r' and 'l' to LegLengths(thigh_m, shank_m); found "
                              f"{dict(leg_lengths)!r}")
    if hip_width_m is not None and not (math.isfinite(hip_width_m) and 0.05 < hip_width_m < 0.5):
        raise ConfigError(f"hip_width_m must be the hip-centre distance in metres in (0.05, 0.5); got {hip_width_m!r}")

    # ---- lengths [m]
    L_p = dl["lower_trunk"].length_m
    L_ut, L_mt = dl["upper_trunk"].length_m, dl["middle_trunk"].length_m
    L_t = L_ut + L_mt
    L_h = dl["head"].length_m
    legs = {}
    for i, side in enumerate(SIDES):
        if leg_lengths is not None:
            ll = leg_lengths[side]
            legs[side] = dict(L_th=float(ll.thigh_m), L_sh=float(ll.shank_m),
                              L_f=dl["foot"].length_m if ll.foot_m is None else float(ll.foot_m),
                              h_a=g.ankle_height_ratio * H if ll.ankle_height_m is None else float(ll.ankle_height_m))
        elif measurements is None:
            legs[side] = dict(L_th=dl["thigh"].length_m, L_sh=dl["shank_2"].length_m, L_f=dl["foot"].length_m,
                              h_a=g.ankle_height_ratio * H)
        else:
            mm = measurements[i]
            legs[side] = dict(L_th=mm.thigh_length_m, L_sh=mm.calf_length_m, L_f=mm.foot_length_m,
                              h_a=mm.malleolus_height_m)
    leg_r = legs["r"]
    L_n = H - (leg_r["h_a"] + leg_r["L_sh"] + leg_r["L_th"] + L_p + L_t + L_h)
    if L_n <= 0.02 * H:
        raise ConfigError(f"the segment lengths add up to more than the stature ({H} m): neck length {L_n:.3f} m;"
                          " check height_m and the leg measurements")
    hw = g.hip_width_ratio * H if hip_width_m is None else float(hip_width_m)
    sw, sd = g.shoulder_width_ratio * H, g.shoulder_drop_ratio * H

    segs: list[Segment] = []
    points: dict[str, dict[str, _V3]] = {}

    def add(name, parent, offset, m, com, inertia, distal, pts=None):
        segs.append(Segment(name, parent, _JOINT_OF[name], _t3(offset), float(m), _t3(com), _t33(inertia),
                            _t3(distal)))
        points[name] = {"proximal": (0.0, 0.0, 0.0), "distal": _t3(distal), **{k: _t3(v) for k, v in
                                                                              (pts or {}).items()}}

    def along_y(s, down=True) -> tuple[float, np.ndarray, np.ndarray]:
        """De Leva segment hanging along ∓y: CM and inertia (sag → x, long → y, trans → z)."""
        sign = -1.0 if down else 1.0
        return (s.mass_kg, np.array([0.0, sign * s.com_m, 0.0]),
                _inertia_from_moments([s.moments_kgm2[0], s.moments_kgm2[2], s.moments_kgm2[1]]))

    # pelvis = de Leva lower trunk (OMPH → MIDH), origin at the lumbar point (OMPH level)
    m, c, inertia = along_y(dl["lower_trunk"])
    add("pelvis", None, (0, 0, 0), m, c, inertia, (0, -L_p, 0),
        {"hip_r": (0, -L_p, hw / 2), "hip_l": (0, -L_p, -hw / 2), "mid_hip": (0, -L_p, 0)})
    # torso = upper trunk (SUPR → XYPH) + middle trunk (XYPH → OMPH), origin at the lumbar point
    ut, mt = dl["upper_trunk"], dl["middle_trunk"]
    m, c, inertia = _combine([
        (ut.mass_kg, np.array([0, L_t - ut.com_m, 0]),
         _inertia_from_moments([ut.moments_kgm2[0], ut.moments_kgm2[2], ut.moments_kgm2[1]])),
        (mt.mass_kg, np.array([0, L_mt - mt.com_m, 0]),
         _inertia_from_moments([mt.moments_kgm2[0], mt.moments_kgm2[2], mt.moments_kgm2[1]])),
    ])
    add("torso", "pelvis", (0, 0, 0), m, c, inertia, (0, L_t, 0),
        {"suprasternale": (0, L_t, 0), "xiphion": (0, L_mt, 0),
         "shoulder_r": (0, L_t - sd, sw / 2), "shoulder_l": (0, L_t - sd, -sw / 2)})
    # neck + head = de Leva head (VERT → MIDG; the mass includes the neck), split at the head joint
    hd = dl["head"]
    c_hn = np.array([0.0, L_n + L_h - hd.com_m, 0.0])  # in the neck frame
    I_hn = _inertia_from_moments([hd.moments_kgm2[0], hd.moments_kgm2[2], hd.moments_kgm2[1]])
    (m_h, c_h, I_h), (m_n, c_n, I_n) = _split_off(
        hd.mass_kg, c_hn, I_hn, small_com=np.array([0, L_n / 2, 0]), small_length=L_n, axis=1,
        small_fraction=g.neck_mass_fraction, keep_radii=True)
    add("neck", "torso", (0, L_t, 0), m_n, c_n, I_n, (0, L_n, 0))
    add("head", "neck", (0, L_n, 0), m_h, c_h - np.array([0, L_n, 0]), I_h, (0, L_h, 0), {"vertex": (0, L_h, 0)})

    lower_params = None
    for i, side in enumerate(SIDES):
        sg = 1.0 if side == "r" else -1.0
        lg = legs[side]
        L_th, L_sh, L_f, h_a = lg["L_th"], lg["L_sh"], lg["L_f"], lg["h_a"]
        if measurements is None:
            th, sh, ft = dl["thigh"], dl["shank_2"], dl["foot"]
            if leg_lengths is not None:  # de Leva's fractions applied to the measured lengths
                th, sh = _at_length(th, L_th), _at_length(sh, L_sh)
                ft = ft if leg_lengths[side].foot_m is None else _at_length(ft, L_f)
            thigh = along_y(th)
            shank = along_y(sh)
            # foot: long axis x; sag → y, trans → z, long → x
            foot_m, foot_c = ft.mass_kg, ft.com_m
            foot_I = [ft.moments_kgm2[2], ft.moments_kgm2[0], ft.moments_kgm2[1]]
        else:
            lower_params = estimate_lower_limb_segments(measurements[i], mass_kg=mass_kg)
            vth, vsh, vft = lower_params["thigh"], lower_params["shank"], lower_params["foot"]
            # Vaughan moments: (flex → z, abd → x, rot → y) for thigh/shank; foot (flex → z, abd → y, rot → x)
            thigh = (vth.mass_kg, np.array([0, -vth.com_fraction * L_th, 0]),
                     _inertia_from_moments([vth.moments_kgm2[1], vth.moments_kgm2[2], vth.moments_kgm2[0]]))
            shank = (vsh.mass_kg, np.array([0, -vsh.com_fraction * L_sh, 0]),
                     _inertia_from_moments([vsh.moments_kgm2[1], vsh.moments_kgm2[2], vsh.moments_kgm2[0]]))
            foot_m, foot_c = vft.mass_kg, vft.com_fraction * L_f
            foot_I = [vft.moments_kgm2[2], vft.moments_kgm2[1], vft.moments_kgm2[0]]
        add(f"thigh_{side}", "pelvis", (0, -L_p, sg * hw / 2), *thigh, (0, -L_th, 0))
        add(f"shank_{side}", f"thigh_{side}", (0, -L_th, 0), *shank, (0, -L_sh, 0))
        # foot geometry in the hindfoot frame (origin: ankle joint centre)
        x_heel = -g.heel_to_ankle_ratio_of_foot * L_f
        x_mtp = x_heel + g.mtp_ratio_of_foot * L_f
        x_toe = x_heel + L_f
        y_mtp = -h_a + g.mtp_height_ratio_of_ankle * h_a
        y_toe = -h_a + g.toe_height_ratio_of_ankle * h_a
        heel, mtp, toe = np.array([x_heel, -h_a, 0]), np.array([x_mtp, y_mtp, 0]), np.array([x_toe, y_toe, 0])
        c_foot = np.array([x_heel + foot_c, -h_a / 2, 0.0])
        (m_hf, c_hf, I_hf), (m_ff, c_ff, I_ff) = _split_off(
            foot_m, c_foot, _inertia_from_moments(foot_I), small_com=(mtp + toe) / 2, small_length=x_toe - x_mtp,
            axis=0, big_com=np.array([(x_heel + x_mtp) / 2, -h_a / 2, 0]))
        add(f"hindfoot_{side}", f"shank_{side}", (0, -L_sh, 0), m_hf, c_hf, I_hf, mtp, {"heel": heel})
        add(f"forefoot_{side}", f"hindfoot_{side}", mtp, m_ff, c_ff - mtp, I_ff, toe - mtp, {"toe_tip": toe - mtp})
    for side in SIDES:
        sg = 1.0 if side == "r" else -1.0
        ua, fa, hn = dl["upper_arm"], dl["forearm"], dl["hand"]
        add(f"arm_{side}", "torso", (0, L_t - sd, sg * sw / 2), *along_y(ua), (0, -ua.length_m, 0))
        add(f"forearm_{side}", f"arm_{side}", (0, -ua.length_m, 0), *along_y(fa), (0, -fa.length_m, 0))
        add(f"hand_{side}", f"forearm_{side}", (0, -fa.length_m, 0), *along_y(hn), (0, -hn.length_m, 0),
            {"met3": (0, -hn.length_m, 0)})

    # second scaling (seed 1): upper-body masses and inertias so that the total equals the body mass
    m_lower = sum(s.mass for s in segs if s.name in LOWER_LIMBS)
    m_upper = sum(s.mass for s in segs if s.name in UPPER_BODY)
    k = (mass_kg - m_lower) / m_upper
    if not 0.5 < k < 1.5:
        raise ConfigError(f"the lower limbs from the measurements weigh {m_lower:.2f} kg of {mass_kg} kg: the upper"
                          f" body would be rescaled by {k:.3f}; check the measurements")
    segs = [replace(s, mass=s.mass * k, inertia=_t33(np.array(s.inertia) * k)) if s.name in UPPER_BODY else s
            for s in segs]
    order = {n: i for i, n in enumerate(SEGMENT_NAMES)}
    segs.sort(key=lambda s: order[s.name])
    if leg_lengths is not None:
        method = ("thighs and shanks: de Leva (1996) scaled to the given joint-centre lengths ("
                  + ", ".join(f"{sd_} thigh {leg_lengths[sd_].thigh_m:.4f} m, shank {leg_lengths[sd_].shank_m:.4f} m"
                              for sd_ in SIDES)
                  + ") and the mass; the rest: de Leva scaled to height and mass")
    else:
        method = ("de Leva (1996) scaled to height and mass" if measurements is None else
                  "lower limbs: Vaughan et al. (1999) regressions; upper body: de Leva (1996) scaled")
    if hip_width_m is not None:
        method += f"; hip centres {hw:.4f} m apart (given)"
    method += f"; upper body rescaled by {k:.6f} to the total mass (Cuadrado et al., seed 1)"
    return ModelSpec("segments18", tuple(segs), float(H), float(mass_kg), _t3(gravity), method, points)


def _at_length(s: ScaledSegment, length_m: float, /) -> ScaledSegment:
    """A height-scaled de Leva segment rescaled to ``length_m``: same mass, CM and radii of gyration ∝ length."""
    k = float(length_m) / s.length_m
    r, i = s.radii_m, s.moments_kgm2
    return replace(s, length_m=float(length_m), com_m=s.com_m * k, radii_m=(r[0] * k, r[1] * k, r[2] * k),
                   moments_kgm2=(i[0] * k * k, i[1] * k * k, i[2] * k * k))


def standing_configuration(spec: ModelSpec, /) -> np.ndarray:
    """Neutral stance (nq,) with the heels on the floor y = 0: lumbar point at (0, lumbar height, 0)."""
    n = len(spec.segments)
    q = np.zeros(7 + 4 * (n - 1))
    q[1] = spec.lumbar_height_m
    q[6] = 1.0
    q[10::4] = 1.0
    return q


# the Pinocchio builders moved to biodyn.engines (deprecated paths)
__getattr__ = moved(__name__, {n: "biodyn.engines._pinocchio_build" for n in ("build_pinocchio_model", "build_18seg")})
