"""A lower-limb subject model defined by its markers, as Plug-in Gait / the Conventional Gait Model 1.0 builds it.

Every joint centre and anatomical frame is computed per frame from the markers and the subject measurements
(no optimisation, no scaled template): this is how a gait lab's clinicians know their angles and moments.

Marker set (Plug-in Gait lower body): ``LASI RASI LPSI RPSI`` (or ``SACR``), ``LTHI LKNE LTIB LANK LHEE LTOE`` and
the right-side ones; optional medial markers ``LKNEin/LMKN/LKNM``, ``LANKin/LMMA/LANM`` (see :data:`MEDIAL_NAMES`).

Frames (all right-handed, columns of a (3, 3) rotation from segment to lab, lengths in metres): for **every**
segment of both sides ``X`` points anterior, ``Y`` to the subject's **left**, ``Z`` proximal (up), as in Plug-in
Gait except the foot, whose PiG axes are re-ordered here to the same anatomical naming (``X`` along the foot
towards the toe, ``Z`` dorsal); :mod:`biodyn.kinematics.jcs` accounts for it.

=========  =================================================================================================
pelvis     origin mid-ASIS; ``Y`` = LASI − RASI; ``Z`` = ``X'`` × ``Y`` with ``X'`` = mid-ASIS − mid-PSIS (SACR);
           ``X`` = ``Y`` × ``Z``
hip JC     Davis et al. (1991) as Plug-in Gait applies it (pelvis frame, mm): ``C = 0.115 L̄ − 15.3`` (``L̄`` mean
           leg length), ``θ = 0.5``, ``β = 0.314`` rad, ``a`` = ASIS–trochanter distance (``0.1288 L − 48.56``
           when not measured), ``r`` = marker radius, ``S`` = ±1 (left/right), ``d`` = inter-ASIS distance:
           ``x = C cosθ sinβ − (a + r) cosβ``, ``y = S (d/2 − C sinθ)``, ``z = −C cosθ cosβ − (a + r) sinβ``.
           Option: Harrington et al. (2007), ``x = −0.24 PD − 9.9``, ``y = S (0.33 PW + 7.3)``,
           ``z = −0.30 PW − 10.9`` (``PW`` inter-ASIS, ``PD`` mid-ASIS to mid-PSIS distance, mm)
knee JC    the chord construction (:func:`chord_joint_centre`) from THI, HJC, KNE with ``δ = knee width/2 + r``;
           with a ``ThighRotation`` offset, the wand at that azimuth (:func:`offset_chord_joint_centre`);
           or the midpoint of KNE and the medial knee marker
ankle JC   the chord construction from TIB, KJC, ANK with ``δ = ankle width/2 + r`` (``ShankRotation``: offset
           wand), turned by ``AnkleAbAdd`` in the frontal plane about ANK; or mid-malleoli
femur      origin KJC, ``Z`` = HJC − KJC, ``Y`` ⊥ ``Z`` in the plane (HJC, KJC, KNE), pointing left
tibia      origin AJC, ``Z`` = KJC − AJC, ``Y`` ⊥ ``Z`` in the plane (KJC, AJC, ANK) (the unturned AJC), pointing
           left: the *torsioned* tibia (ankle flexion axis); the *untorsioned* tibia (CGM 1.0's knee angles and
           moments) is it turned about ``Z`` by ``S·TibialTorsion`` (``S`` = +1 left, −1 right; pyCGM2's "Shank
           Proximal"; walk.c3d's exported tibia segment is this frame with its PROCESSING values)
foot       uncorrected: ``X`` = TOE − AJC, ``Z`` = ``X`` × ``Y_tibia``, ``Y`` = ``Z`` × ``X``; the anatomical foot is
           the uncorrected one turned by the static offsets ``R_off = R_y(−p) R_z(S ρ)`` (``p`` = static plantar
           flexion, ``ρ`` = static rotation offset, ``S`` = −1 left, +1 right; the reading of Plug-in Gait's
           ``StaticPlantFlex``/``StaticRotOff`` that reproduces its ankle angles on PiG_Motion3_FF.c3d to
           0.1–1° in the frontal and transverse planes); in the static trial the anatomical foot has
           ``X`` = TOE − HEE (flat-foot option: HEE raised/lowered to TOE's height along the lab vertical)
=========  =================================================================================================

Inertia (``inertia=``):

* ``"deleva"`` (default): de Leva (1996) mass fractions, centre-of-mass fractions and radii of gyration
  (:mod:`biodyn.anthropometry.deleva`) applied to the lengths of *this* subject's segments: thigh HJC→KJC, shank
  KJC→AJC, foot HEE→TOE (de Leva's heel→toe-tip row; the TOE marker sits on the 2nd metatarsal head, so the foot
  length is underestimated by the toes);
* ``"plug-in-gait"``: Plug-in Gait's table (Dempster via Winter) as Vicon documents and applies it — mass
  fractions femur 0.100, tibia 0.0465, foot 0.0145 of body mass; centre of mass at 0.567 (femur, tibia) and 0.5
  (foot: AJC→TOE) of the segment from the **distal** joint centre; radii of gyration 0.540, 0.528, 0.690 of the
  segment length (Dempster's values about the proximal end, used by Plug-in Gait about the centre of mass) for
  the two transverse axes, zero about the long axis.

References
----------
Davis, R.B., Õunpuu, S., Tyburski, D., Gage, J.R. (1991). A gait analysis data collection and reduction technique.
    Hum. Mov. Sci. 10, 575–587.
Hara, R., McGinley, J., Briggs, C., Baker, R., Sangeux, M. (2016). Predicting the location of the hip joint
    centres, impact of age group and sex. Sci. Rep. 6, 37707.
Harrington, M.E., Zavatsky, A.B., Lawson, S.E.M., Yuan, Z., Theologis, T.N. (2007). Prediction of the hip joint
    centre in adults, children, and patients with cerebral palsy based on magnetic resonance imaging.
    J. Biomech. 40, 595–602.
Vicon Motion Systems, *Plug-in Gait Reference Guide* (Nexus 2.x): lower-body model, joint centres, static offsets.
Baker, R. (2013). *Measuring Walking: A Handbook of Clinical Gait Analysis*. Mac Keith Press (CGM 1.0).
de Leva, P. (1996). Adjustments to Zatsiorsky–Seluyanov's segment inertia parameters. J. Biomech. 29, 1223–1230.
"""
from __future__ import annotations

import math
import re
import tomllib
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from biodyn.anthropometry.deleva import deleva_table
from biodyn.errors import BiodynWarning, ConfigError, MissingChannelError

__all__ = [
    "FootOffsets",
    "INERTIA_TABLES",
    "MEDIAL_NAMES",
    "MODELS",
    "MarkerModel",
    "PIG_INERTIA",
    "SIDES",
    "SegmentFrames",
    "SubjectMeasurements",
    "UPPER_BODY_MARKERS",
    "UPPER_BODY_PRIORS_MM",
    "build_marker_model",
    "calibrate_foot_offsets",
    "chord_joint_centre",
    "declared_cgm_model",
    "declared_flat_foot",
    "hip_joint_centres",
    "isb_foot_offsets",
    "joint_centre_lengths",
    "joint_centres",
    "offset_chord_joint_centre",
    "pelvis_frame",
    "segment_inertia",
    "thorax_frame",
    "upper_body_joint_centres",
    "upper_body_measurements",
]

SIDES = ("L", "R")
#: Accepted names of the medial knee / ankle markers (``{s}`` = L or R).
MEDIAL_NAMES = {"knee": ("{s}KNEin", "{s}MKN", "{s}KNM", "{s}MFE", "{s}KNE_MED"),
                "ankle": ("{s}ANKin", "{s}MMA", "{s}ANM", "{s}MMAL", "{s}ANK_MED")}
DEFAULT_MARKER_DIAMETER_M = 0.014
_DAVIS_THETA, _DAVIS_BETA = 0.5, 0.314
_BASE_PLATE_MM = 2.0  # marker base plate, subtracted with the marker radius from Hara's x (as pyCGM2 applies it)


# ----------------------------------------------------------------------------------------- measurements
# per-side keys as Plug-in Gait writes them in PROCESSING / the VSK (mm, rad), without the L/R prefix
_PIG_KEYS = {"leg_length_m": "LegLength", "knee_width_m": "KneeWidth", "ankle_width_m": "AnkleWidth",
             "asis_trochanter_m": "AsisTrocanterDistance", "static_plantar_flexion_rad": "StaticPlantFlex",
             "static_rotation_offset_rad": "StaticRotOff", "tibial_torsion_rad": "TibialTorsion",
             "thigh_rotation_rad": "ThighRotation", "shank_rotation_rad": "ShankRotation",
             "ankle_abadd_rad": "AnkleAbAdd"}
# angles that default to 0 when absent (Plug-in Gait's VSK defaults)
_ZERO_DEFAULT = ("tibial_torsion_rad", "thigh_rotation_rad", "shank_rotation_rad", "ankle_abadd_rad")


@dataclass(frozen=True)
class SubjectMeasurements:
    """The Plug-in Gait subject measurements [SI: kg, m, rad].

    Attributes
    ----------
    mass_kg, height_m : float
    leg_length_m, knee_width_m, ankle_width_m, asis_trochanter_m : dict side → float
        ``asis_trochanter_m`` NaN → Davis' regression ``0.1288 L − 48.56`` mm.
    inter_asis_m : float
        NaN → measured from the ASIS markers (mean over the trial).
    marker_diameter_m : float
    static_plantar_flexion_rad, static_rotation_offset_rad, tibial_torsion_rad : dict side → float or NaN
        Foot offsets from the static trial (NaN: compute them with :func:`calibrate_foot_offsets`).
    thigh_rotation_rad, shank_rotation_rad : dict side → float
        Plug-in Gait's ``ThighRotation`` / ``ShankRotation`` (0 when absent): the azimuth of the thigh (tibia)
        wand about the femur's (tibia's) long axis, from the knee (ankle) flexion axis, as the static
        calibration found it (:func:`offset_chord_joint_centre`).
    ankle_abadd_rad : dict side → float
        Plug-in Gait's ``AnkleAbAdd`` (0 when absent): the ankle centre turned in the frontal plane about the
        tibia's anterior axis through the lateral malleolus by ``−S·AnkleAbAdd`` (S = +1 left, −1 right); the
        tibia's axes stay those of the unturned centre.
    source : dict
        Where each value came from (``"PROCESSING:LLegLength"``, ``"toml"``, ``"default"`` ...).
    """

    mass_kg: float
    height_m: float = math.nan
    leg_length_m: dict = field(default_factory=dict)
    knee_width_m: dict = field(default_factory=dict)
    ankle_width_m: dict = field(default_factory=dict)
    asis_trochanter_m: dict = field(default_factory=lambda: {"L": math.nan, "R": math.nan})
    inter_asis_m: float = math.nan
    marker_diameter_m: float = DEFAULT_MARKER_DIAMETER_M
    static_plantar_flexion_rad: dict = field(default_factory=lambda: {"L": math.nan, "R": math.nan})
    static_rotation_offset_rad: dict = field(default_factory=lambda: {"L": math.nan, "R": math.nan})
    tibial_torsion_rad: dict = field(default_factory=lambda: {"L": 0.0, "R": 0.0})
    thigh_rotation_rad: dict = field(default_factory=lambda: {"L": 0.0, "R": 0.0})
    shank_rotation_rad: dict = field(default_factory=lambda: {"L": 0.0, "R": 0.0})
    ankle_abadd_rad: dict = field(default_factory=lambda: {"L": 0.0, "R": 0.0})
    source: dict = field(default_factory=dict)

    @classmethod
    def from_mapping(cls, values: Mapping, /, *, source: str = "mapping") -> SubjectMeasurements:
        """From Plug-in Gait subject measurements, as in the C3D ``PROCESSING`` group or a VSK.

        Plug-in Gait names: ``Bodymass`` [kg], ``Height``, ``LLegLength``, ``RKneeWidth`` ... [mm],
        ``LStaticPlantFlex``, ``LStaticRotOff``, ``LTibialTorsion``, ``LThighRotation``, ``LShankRotation`` [rad],
        ``MarkerDiameter`` [mm].

        Angles: Plug-in Gait stores radians; a value with ``|x| > π`` cannot be a radian offset of a foot and is
        read as degrees (FunctionalWalk.c3d stores ``LStaticPlantFlex = 12.7``), with a warning; that side's
        ``StaticRotOff`` is then read as degrees too (FunctionalWalk.c3d's −0.094, 0.337 are the degrees its
        static trial gives).

        Raises
        ------
        ConfigError
            ``Bodymass`` or a leg length, knee or ankle width missing or not positive, naming the key.
        """
        v = {str(k).replace(" ", ""): val for k, val in values.items()}
        src: dict = {}

        def num(key, *, required=True, positive=True):
            x = v.get(key)
            try:
                x = float(x) if x is not None else math.nan
            except (TypeError, ValueError):
                raise ConfigError(f"{source}: {key} should be a number; found {v.get(key)!r}") from None
            if required and not (math.isfinite(x) and (x > 0 or not positive)):
                raise ConfigError(f"{source}: the Plug-in Gait subject measurement {key} is missing or not positive "
                                  f"(found {v.get(key)!r}); give it in the C3D PROCESSING group or the subject TOML "
                                  "(mm)")
            if math.isfinite(x):
                src[key] = source
            return x

        mass = num("Bodymass")
        height = num("Height", required=False)
        kw: dict = {"mass_kg": mass, "height_m": height * 1e-3 if height > 3 else height}
        degrees_sides = set()  # sides whose StaticPlantFlex is in degrees: their StaticRotOff is too
        for attr, key in _PIG_KEYS.items():
            d = {}
            for s in SIDES:
                angle = attr.endswith("_rad")
                required = attr in ("leg_length_m", "knee_width_m", "ankle_width_m")
                x = num(s + key, required=required, positive=not angle)
                if angle and math.isfinite(x) and abs(x) > math.pi:
                    warnings.warn(f"{source}: {s}{key} = {x:g} is not a plausible angle in radians; read as degrees",
                                  BiodynWarning, stacklevel=2)
                    x = math.radians(x)
                    if key == "StaticPlantFlex":
                        degrees_sides.add(s)
                elif key == "StaticRotOff" and s in degrees_sides and math.isfinite(x):
                    warnings.warn(f"{source}: {s}StaticRotOff = {x:g} read as degrees, as {s}StaticPlantFlex is "
                                  "(the two static offsets are written together)", BiodynWarning, stacklevel=2)
                    x = math.radians(x)
                d[s] = x if angle else x * 1e-3
            kw[attr] = d
        for attr in _ZERO_DEFAULT:
            kw[attr] = {s: (0.0 if not math.isfinite(x) else x) for s, x in kw[attr].items()}
        ia = num("InterAsisDistance", required=False)
        kw["inter_asis_m"] = ia * 1e-3 if ia > 0 else math.nan
        md = num("MarkerDiameter", required=False)
        kw["marker_diameter_m"] = md * 1e-3 if md > 0 else DEFAULT_MARKER_DIAMETER_M
        src.setdefault("MarkerDiameter", "default 14 mm")
        return cls(**kw, source=src)

    @classmethod
    def from_toml(cls, path, /) -> SubjectMeasurements:
        """From a TOML file with a ``[subject]`` table of Plug-in Gait names (see :meth:`from_mapping`)."""
        p = Path(path)
        try:
            doc = tomllib.loads(p.read_text(encoding="utf-8"))
        except (OSError, tomllib.TOMLDecodeError) as exc:
            raise ConfigError(f"{p}: cannot read the subject TOML ({exc}); expected a [subject] table with Bodymass, "
                              "LLegLength, RLegLength, LKneeWidth ... in mm") from None
        return cls.from_mapping(doc.get("subject", doc), source=str(p))

    def with_foot_offsets(self, offsets: Mapping[str, FootOffsets], /) -> SubjectMeasurements:
        """Copy with the static plantar flexion and rotation offsets of ``offsets`` (side → FootOffsets)."""
        src = dict(self.source)
        for s in offsets:
            src[f"{s}StaticPlantFlex"] = src[f"{s}StaticRotOff"] = "static trial"
        return replace(self, static_plantar_flexion_rad={s: o.plantar_flexion_rad for s, o in offsets.items()},
                       static_rotation_offset_rad={s: o.rotation_offset_rad for s, o in offsets.items()}, source=src)


# ----------------------------------------------------------------------------------------- geometry
def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return v / n


def _frame_zy(z: np.ndarray, y_hint: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotation with ``Z`` along ``z`` and ``Y`` ⊥ ``Z`` in the plane of (z, y_hint); X = Y × Z."""
    Z = _unit(z)
    X = _unit(np.cross(y_hint, Z))
    Y = np.cross(Z, X)
    return np.stack([X, Y, Z], axis=-1)


def _frame_xy(x: np.ndarray, y_hint: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotation with ``X`` along ``x``; ``Z`` = X × y_hint, ``Y`` = Z × X."""
    X = _unit(x)
    Z = _unit(np.cross(X, y_hint))
    Y = np.cross(Z, X)
    return np.stack([X, Y, Z], axis=-1)


def _rot(axis: str, a) -> np.ndarray:
    a = np.asarray(a, float)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    m = {"x": [[o, z, z], [z, c, -s], [z, s, c]], "y": [[c, z, s], [z, o, z], [-s, z, c]],
         "z": [[c, -s, z], [s, c, z], [z, z, o]]}[axis]
    return np.moveaxis(np.array(m, float), (0, 1), (-2, -1))


def chord_joint_centre(wand, proximal, lateral, delta: float, /) -> np.ndarray:
    """Plug-in Gait's chord construction of a knee or ankle joint centre.

    The joint centre ``J`` lies in the plane of the wand marker ``A``, the proximal joint centre ``B`` and the
    lateral marker ``C``, at the distance ``δ`` from ``C``, with the angle ``B J C`` right, on the side of the line
    ``B C`` opposite to the wand: with ``u = (B − C)/|B − C|``, ``w`` the unit component of ``A − C`` normal to
    ``u`` and ``cos φ = δ/|B − C|``: ``J = C + δ (cos φ u − sin φ w)``.

    Parameters
    ----------
    wand, proximal, lateral : (N, 3) or (3,) array_like
        THI (TIB), HJC (KJC), KNE (ANK) [m].
    delta : float
        Joint width / 2 + marker radius [m].

    Returns
    -------
    (N, 3) or (3,) ndarray
        The joint centre [m], NaN where a marker is missing.
    """
    a, b, c = (np.asarray(x, float) for x in (wand, proximal, lateral))
    bc = b - c
    L = np.linalg.norm(bc, axis=-1, keepdims=True)
    u = bc / L
    ac = a - c
    w = _unit(ac - np.sum(ac * u, axis=-1, keepdims=True) * u)
    with np.errstate(invalid="ignore"):
        cphi = np.clip(delta / L, -1.0, 1.0)
    return c + delta * (cphi * u - np.sqrt(1.0 - cphi ** 2) * w)


def _wand_azimuth(jc, wand, proximal, lateral, side):
    """Azimuth [rad] of ``wand`` about the axis ``jc → proximal``.

    From the direction ``jc → lateral``, positive towards posterior: ``atan2(−w·X, w·L)`` with ``L`` the unit component
    of ``lateral − jc`` normal to the axis and ``X = S L × axis`` the segment's anterior axis (``S`` = +1 left, −1
    right).
    """
    S = 1.0 if side == "L" else -1.0
    z = _unit(proximal - jc)
    lat = lateral - jc
    lat = _unit(lat - np.sum(lat * z, axis=-1, keepdims=True) * z)
    w = wand - jc
    return np.arctan2(-S * np.sum(w * np.cross(lat, z), axis=-1), np.sum(w * lat, axis=-1))


def offset_chord_joint_centre(wand, proximal, lateral, delta: float, offset_rad: float, side: str, /) -> np.ndarray:
    """The chord construction with the wand rotated about the segment's long axis by a static offset.

    Plug-in Gait's ``ThighRotation``/``ShankRotation`` (Vicon Clinical Manager's offset angle, Kadaba et al. 1990;
    pyCGM2's ``VCMJointCentre``): the joint centre ``J`` is on the circle of the plain construction
    (:func:`chord_joint_centre`: ``|J − C| = δ``, angle ``B J C`` right) where the wand ``A`` sits at the azimuth
    ``offset_rad`` about ``J → B`` from the flexion axis ``J → C``, measured as the segment's frame measures it
    (``X`` anterior, ``Y`` left, ``Z`` = ``B − J``): ``atan2(−x, S·y) = offset`` with ``S`` = +1 left, −1 right
    (the PROCESSING values' sign: a wand on the front of the thigh has ≈ −π/2 on both sides). ``offset_rad = 0``
    is the plain construction. Solved per frame on the circle (scan at 1°, then refined to < 1e-6 rad).

    Parameters
    ----------
    wand, proximal, lateral : (N, 3) array_like
        THI (TIB), HJC (KJC), KNE (ANK) [m].
    delta : float
        Joint width / 2 + marker radius [m].
    offset_rad : float
        ``ThighRotation`` (``ShankRotation``) [rad].
    side : {"L", "R"}

    Returns
    -------
    (N, 3) ndarray
        The joint centre [m], NaN where a marker is missing.
    """
    a, b, c = (np.atleast_2d(np.asarray(x, float)) for x in (wand, proximal, lateral))
    if offset_rad == 0.0:
        return chord_joint_centre(a, b, c, delta)
    u = _unit(b - c)
    L = np.linalg.norm(b - c, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore"):
        cphi = np.clip(delta / L, -1.0, 1.0)
    sphi = np.sqrt(1.0 - cphi ** 2)
    ac = a - c
    e1 = _unit(ac - np.sum(ac * u, axis=-1, keepdims=True) * u)
    e2 = np.cross(u, e1)

    def centre(psi):  # psi (K, N) → (K, N, 3); psi = π is the plain chord
        return c + delta * (cphi * u + sphi * (np.cos(psi)[..., None] * e1 + np.sin(psi)[..., None] * e2))

    def error(psi):
        return np.angle(np.exp(1j * (_wand_azimuth(centre(psi), a, b, c, side) - offset_rad)))

    n = a.shape[0]
    grid = np.linspace(0.0, 2 * np.pi, 360, endpoint=False)[:, None] * np.ones((1, n))
    with np.errstate(invalid="ignore"):
        err = np.abs(error(grid))
        best = grid[np.nanargmin(np.where(np.isfinite(err), err, np.inf), axis=0), np.arange(n)]
        step = np.radians(1.0)
        for _ in range(4):  # refine: ±1 step on a 41-point grid, 20× finer each round
            g = best[None, :] + np.linspace(-step, step, 41)[:, None]
            e = np.abs(error(g))
            best = g[np.nanargmin(np.where(np.isfinite(e), e, np.inf), axis=0), np.arange(n)]
            step /= 20.0
    out = centre(best[None, :])[0]
    out[~np.isfinite(a).all(axis=1) | ~np.isfinite(b).all(axis=1) | ~np.isfinite(c).all(axis=1)] = np.nan
    return out


def _marker(markers, name: str) -> np.ndarray:
    """(N, 3) samples of a marker [m], NaN where it is exactly at the lab origin.

    A gap as Vicon writes one in some files (FunctionalStatic.c3d's SACR: (0, 0, 0) with a positive residual);
    :func:`biodyn.kinematics.lab_frame.read_markers` reads it so too.
    """
    x = np.asarray(markers.get(name), float)
    zero = np.all(x == 0.0, axis=-1)
    return np.where(zero[..., None], np.nan, x) if zero.any() else x


def _get(markers, names, *, what: str) -> np.ndarray:
    for n in names:
        if n in markers.labels:
            return _marker(markers, n)
    raise MissingChannelError(f"{markers.meta.get('source', 'the trial')}: no marker {' / '.join(names)} ({what}); "
                              "the Plug-in Gait lower-body marker set is needed (rename the markers or use the "
                              "height-scaled model)")


def _maybe(markers, names) -> np.ndarray | None:
    for n in names:
        if n in markers.labels:
            x = _marker(markers, n)
            return x if np.isfinite(x).all(axis=1).mean() > 0.9 else None
    return None


def pelvis_frame(markers, /) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Plug-in Gait pelvis: origin mid-ASIS (N, 3) [m], rotation (N, 3, 3) (module table), sacrum point (N, 3) [m]."""
    lasi, rasi = _get(markers, ["LASI"], what="left ASIS"), _get(markers, ["RASI"], what="right ASIS")
    sacr = _maybe(markers, ["SACR"])
    if sacr is None:
        sacr = 0.5 * (_get(markers, ["LPSI"], what="left PSIS") + _get(markers, ["RPSI"], what="right PSIS"))
    o = 0.5 * (lasi + rasi)
    Y = _unit(lasi - rasi)
    Z = _unit(np.cross(o - sacr, Y))
    X = np.cross(Y, Z)
    return o, np.stack([X, Y, Z], axis=-1), sacr


def hip_joint_centres(markers, meas: SubjectMeasurements, /, *, method: str = "davis") -> dict:
    """Hip joint centres (side → (N, 3) [m], lab) by Davis 1991 (Plug-in Gait), Hara 2016 or Harrington 2007.

    Hara et al. (2016), as pyCGM2's CGM 2.1 applies it (pelvis frame, mm, ``L`` the side's leg length):
    ``x = 11 − 0.063 L − r − 2`` (``r`` marker radius, 2 mm base plate), ``y = S (8 + 0.086 L)``,
    ``z = −9 − 0.078 L``.

    Parameters
    ----------
    markers : TimeSeries
        (N, M, 3) [m] with LASI, RASI and LPSI/RPSI or SACR.
    meas : SubjectMeasurements
    method : {"davis", "hara", "harrington"}
    """
    o, R, sacr = pelvis_frame(markers)
    asis = _marker(markers, "LASI") - _marker(markers, "RASI")
    inter_asis_mm = (meas.inter_asis_m if math.isfinite(meas.inter_asis_m)
                     else float(np.nanmean(np.linalg.norm(asis, axis=1)))) * 1e3
    out = {}
    for s, S in (("L", 1.0), ("R", -1.0)):
        if method == "davis":
            mean_leg = 0.5 * (meas.leg_length_m["L"] + meas.leg_length_m["R"]) * 1e3
            C = 0.115 * mean_leg - 15.3
            a = meas.asis_trochanter_m.get(s, math.nan) * 1e3
            if not math.isfinite(a) or a <= 0:
                a = 0.1288 * meas.leg_length_m[s] * 1e3 - 48.56
            r = 0.5 * meas.marker_diameter_m * 1e3
            th, be = _DAVIS_THETA, _DAVIS_BETA
            local = np.array([C * math.cos(th) * math.sin(be) - (a + r) * math.cos(be),
                              S * (0.5 * inter_asis_mm - C * math.sin(th)),
                              -C * math.cos(th) * math.cos(be) - (a + r) * math.sin(be)]) * 1e-3
            out[s] = o + np.einsum("nij,j->ni", R, local)
        elif method == "hara":
            L = meas.leg_length_m[s] * 1e3
            r = 0.5 * meas.marker_diameter_m * 1e3
            local = np.array([11.0 - 0.063 * L - r - _BASE_PLATE_MM, S * (8.0 + 0.086 * L), -9.0 - 0.078 * L]) * 1e-3
            out[s] = o + np.einsum("nij,j->ni", R, local)
        elif method == "harrington":
            pd = np.linalg.norm(o - sacr, axis=1) * 1e3
            pw = inter_asis_mm
            local = np.stack([-0.24 * pd - 9.9, np.full_like(pd, S * (0.33 * pw + 7.3)),
                              np.full_like(pd, -0.30 * pw - 10.9)], axis=1) * 1e-3
            out[s] = o + np.einsum("nij,nj->ni", R, local)
        else:
            raise ConfigError(f"hip joint centre method must be 'davis', 'hara' or 'harrington'; found {method!r}")
    return out


# ----------------------------------------------------------------------------------------- frames
@dataclass(frozen=True)
class SegmentFrames:
    """One segment's pose per frame.

    Attributes
    ----------
    name : str
        ``"pelvis"``, ``"L_femur"``, ``"R_tibia"``, ``"L_foot"`` ...
    origin : (N, 3) ndarray [m], lab
    rotation : (N, 3, 3) ndarray
        Columns = the segment's X, Y, Z axes in the lab frame (segment → lab).
    proximal, distal : (N, 3) ndarray [m] or None
        Proximal and distal joint centres (foot: AJC and TOE).
    """

    name: str
    origin: np.ndarray
    rotation: np.ndarray
    proximal: np.ndarray | None = None
    distal: np.ndarray | None = None


@dataclass(frozen=True)
class FootOffsets:
    """Static foot offsets of one side [rad] and the mean rotation uncorrected → anatomical foot."""

    plantar_flexion_rad: float
    rotation_offset_rad: float
    rotation: np.ndarray


def _wand_ok(wand, proximal, lateral, jc, y_pelvis, side) -> tuple[bool, float, float]:
    """Whether ``wand`` can define the chord plane.

    Its median position along lateral → proximal (10–95 %) and the constructed centre medial to the lateral marker
    (> 0 m).
    """
    u = _unit(proximal - lateral)
    with np.errstate(invalid="ignore"):
        frac = np.sum((wand - lateral) * u, axis=1) / np.linalg.norm(proximal - lateral, axis=1)
        medial = np.sum((lateral - jc) * y_pelvis, axis=1) * (1.0 if side == "L" else -1.0)
    ok = np.isfinite(frac) & np.isfinite(medial)
    if not ok.any():
        return True, math.nan, math.nan
    f, m = float(np.median(frac[ok])), float(np.median(medial[ok]))
    return (0.1 < f < 0.95 and m > 0), f, m


def _check_wand(markers, wand, proximal, lateral, jc, y_pelvis, side, names, what):
    """Warn when a wand cannot define the chord plane.

    Not between the joint and the proximal centre, or the constructed centre not medial to the lateral marker (most
    frames).
    """
    u = _unit(proximal - lateral)
    with np.errstate(invalid="ignore"):
        frac = np.sum((wand - lateral) * u, axis=1) / np.linalg.norm(proximal - lateral, axis=1)
        lat = 1.0 if side == "L" else -1.0
        medial = np.sum((lateral - jc) * y_pelvis, axis=1) * lat
    ok = np.isfinite(frac) & np.isfinite(medial)
    if not ok.any():
        return
    f, m = float(np.median(frac[ok])), float(np.median(medial[ok]))
    if not (0.1 < f < 0.95) or m <= 0:
        warnings.warn(f"{markers.meta.get('source', 'the trial')}: {names[0]} does not look like Plug-in Gait's "
                      f"{what} wand (it sits at {100 * f:.0f} % of the way from {names[1]} to the proximal joint "
                      f"centre, the constructed centre is {1e3 * m:.0f} mm medial to {names[1]}; expected 10–95 % and "
                      "> 0): the chord joint centre is unreliable; give the lateral wand marker (thigh_wand=/"
                      "tibia_wand=) or medial markers (knee_method='medial')", BiodynWarning, stacklevel=4)


def _knee_ankle(markers, meas, hjc, side, knee_method, ankle_method, thigh_wand=("{s}THI", "{s}THI2"),
                tibia_wand="{s}TIB"):
    s = side
    y_pelvis = pelvis_frame(markers)[1][..., 1]
    kne = _get(markers, [f"{s}KNE"], what=f"{s} lateral knee")
    med_k = _maybe(markers, [n.format(s=s) for n in MEDIAL_NAMES["knee"]])
    km = knee_method if knee_method != "auto" else ("chord" if math.isfinite(meas.knee_width_m.get(s, math.nan))
                                                    or med_k is None else "medial")
    if km == "medial":
        if med_k is None:
            raise MissingChannelError(f"knee_method='medial' needs a medial knee marker ({s}KNEin ...)")
        kjc = 0.5 * (kne + med_k)
    elif km == "chord" and meas.thigh_rotation_rad.get(s, 0.0) != 0.0:
        # the static calibration says where the thigh wand sits (ThighRotation): no lateral-wand search
        name = (thigh_wand if isinstance(thigh_wand, str) else thigh_wand[0]).format(s=s)
        thi = _get(markers, [name], what=f"{s} thigh wand")
        delta = 0.5 * meas.knee_width_m[s] + 0.5 * meas.marker_diameter_m
        kjc = offset_chord_joint_centre(thi, hjc, kne, delta, meas.thigh_rotation_rad[s], s)
        km = f"chord ({name}, {s}ThighRotation {math.degrees(meas.thigh_rotation_rad[s]):.2f} deg)"
    elif km == "chord":
        delta = 0.5 * meas.knee_width_m[s] + 0.5 * meas.marker_diameter_m
        cands = [thigh_wand] if isinstance(thigh_wand, str) else list(thigh_wand)
        names = [c.format(s=s) for c in cands if c.format(s=s) in markers.labels] or [cands[0].format(s=s)]
        for name in names:  # the first candidate that can be a lateral thigh wand
            thi = _get(markers, [name], what=f"{s} thigh wand")
            kjc = chord_joint_centre(thi, hjc, kne, delta)
            if _wand_ok(thi, hjc, kne, kjc, y_pelvis, s)[0]:
                break
        else:
            name = names[0]
            thi = _get(markers, [name], what=f"{s} thigh wand")
            kjc = chord_joint_centre(thi, hjc, kne, delta)
        km = f"chord ({name})"
        _check_wand(markers, thi, hjc, kne, kjc, y_pelvis, s, (name, f"{s}KNE"), "thigh")
    else:
        raise ConfigError(f"knee_method must be 'auto', 'chord' or 'medial'; found {knee_method!r}")
    ank = _get(markers, [f"{s}ANK"], what=f"{s} lateral malleolus")
    med_a = _maybe(markers, [n.format(s=s) for n in MEDIAL_NAMES["ankle"]])
    am = ankle_method if ankle_method != "auto" else ("chord" if math.isfinite(meas.ankle_width_m.get(s, math.nan))
                                                      or med_a is None else "medial")
    if am == "medial":
        if med_a is None:
            raise MissingChannelError(f"ankle_method='medial' needs a medial ankle marker ({s}ANKin ...)")
        ajc = 0.5 * (ank + med_a)
    elif am == "chord":
        name = tibia_wand.format(s=s)
        tib = _get(markers, [name], what=f"{s} tibia wand")
        delta = 0.5 * meas.ankle_width_m[s] + 0.5 * meas.marker_diameter_m
        rot = meas.shank_rotation_rad.get(s, 0.0)
        if rot != 0.0:
            ajc = offset_chord_joint_centre(tib, kjc, ank, delta, rot, s)
            am = f"chord ({name}, {s}ShankRotation {math.degrees(rot):.2f} deg)"
        else:
            ajc = chord_joint_centre(tib, kjc, ank, delta)
            _check_wand(markers, tib, kjc, ank, ajc, y_pelvis, s, (name, f"{s}ANK"), "tibia")
            am = f"chord ({name})"
    else:
        raise ConfigError(f"ankle_method must be 'auto', 'chord' or 'medial'; found {ankle_method!r}")
    return kne, kjc, ank, ajc, km, am


def _leg_frames(markers, meas, hjc, side, knee_method, ankle_method, thigh_wand=("{s}THI", "{s}THI2"),
               tibia_wand="{s}TIB"):
    s = side
    lat = 1.0 if s == "L" else -1.0  # the lateral marker is to the left of the joint centre on the left side
    kne, kjc, ank, ajc, km, am = _knee_ankle(markers, meas, hjc, s, knee_method, ankle_method, thigh_wand,
                                             tibia_wand)
    femur = _frame_zy(hjc - kjc, lat * (kne - kjc))
    tib_t = _frame_zy(kjc - ajc, lat * (ank - ajc))
    abadd = meas.ankle_abadd_rad.get(s, 0.0)
    if abadd != 0.0:  # AnkleAbAdd: the centre turned about the tibia's X through ANK (Rodrigues), axes kept
        x, v, a = tib_t[..., 0], ajc - ank, -lat * abadd
        ajc = ank + (v * math.cos(a) + np.cross(x, v) * math.sin(a)
                     + x * np.sum(x * v, axis=-1, keepdims=True) * (1.0 - math.cos(a)))
        am = f"{am}, {s}AnkleAbAdd {math.degrees(abadd):.2f} deg"
    # untorsioned (proximal) tibia: the ankle-axis tibia turned about its Z by S·TibialTorsion (S = +1 left, −1
    # right), as pyCGM2's CGM 1.0 clone turns its "Shank Proximal"; walk.c3d's exported tibia (LTIO/LTIA/LTIL/LTIP)
    # is this frame to 0.00° with its PROCESSING TibialTorsion (−17.5°, −33.3°)
    torsion = meas.tibial_torsion_rad.get(s, 0.0)
    tib_u = tib_t @ _rot("z", lat * torsion)
    toe = _get(markers, [f"{s}TOE"], what=f"{s} toe")
    foot_u = _frame_xy(toe - ajc, tib_t[..., 1])
    return kjc, ajc, toe, femur, tib_t, tib_u, foot_u, km, am


def _offset_rotation(plantar_flexion: float, rotation_offset: float, side: str) -> np.ndarray:
    """Uncorrected → anatomical foot.

    ``R_y(−p) R_z(S ρ)`` (S = −1 left, +1 right: PiG's rotation offset is positive for the same anatomical rotation on
    both sides).
    """
    S = -1.0 if side == "L" else 1.0
    return _rot("y", -plantar_flexion) @ _rot("z", S * rotation_offset)


#: PROCESSING names under which Vicon writes its flat-foot option, per side (spaces removed; Vicon Workstation writes
#: ``Left Foot Flat`` / ``Right Foot Flat`` in the static trial, e.g. FunctionalStatic.c3d)
_FLAT_FOOT_KEYS = {"L": ("LeftFootFlat", "LFootFlat", "LFlatFoot"), "R": ("RightFootFlat", "RFootFlat", "RFlatFoot")}


def declared_flat_foot(*mappings: Mapping, names=()) -> dict:
    """Plug-in Gait's flat-foot option as a C3D's ``PROCESSING`` group declares it: ``{"L", "R", "why"}``.

    Parameters
    ----------
    *mappings : Mapping
        ``PROCESSING`` groups (:attr:`biodyn.trial.SubjectData.extra`) in order of precedence (the static trial's
        first: the option belongs to its calibration).
    names : sequence of str, optional
        A name for each mapping, used in ``why``.

    Returns
    -------
    dict
        ``"L"``, ``"R"``: bool, or None where no mapping declares that side (``Left Foot Flat`` = 1 → True);
        ``"why"``: where each value came from.
    """
    out: dict[str, Any] = {"L": None, "R": None}
    why = []
    for k, mp in enumerate(mappings):
        v = {str(key).replace(" ", ""): val for key, val in mp.items()}
        label = names[k] if k < len(names) else f"mapping {k}"
        for s in SIDES:
            if out[s] is not None:
                continue
            key = next((x for x in _FLAT_FOOT_KEYS[s] if x in v), None)
            if key is None:
                continue
            try:
                out[s] = bool(float(np.ravel(v[key])[0]))
            except (TypeError, ValueError, IndexError):
                continue
            why.append(f"{label} PROCESSING {key} = {int(out[s])}")
    out["why"] = "; ".join(why) if why else "no flat-foot option in PROCESSING"
    return out


def calibrate_foot_offsets(static_markers, meas: SubjectMeasurements, /, *, flat_foot: bool | Mapping = False,
                           up=(0.0, 0.0, 1.0), hip_method: str = "davis", knee_method: str = "auto",
                           ankle_method: str = "auto") -> dict:
    """Plug-in Gait's static foot offsets from a static trial (side → :class:`FootOffsets`).

    The anatomical foot of the static trial has ``X`` = TOE − HEE (``flat_foot``: HEE moved along ``up`` to
    TOE's height, i.e. the sole is taken as parallel to the floor), with the tibia's ``Y`` as for the
    uncorrected foot. ``R_off = R_u⁻¹ R_a`` per frame, averaged (chordal mean); ``p`` and ``ρ`` from
    ``R_off = R_y(−p) R_z(S ρ)`` (:func:`_offset_rotation`).

    Parameters
    ----------
    static_markers : TimeSeries
        (N, M, 3) [m] of the static trial.
    meas : SubjectMeasurements
    flat_foot : bool or Mapping
        Plug-in Gait's flat-foot option, for both feet or per side (``{"L": True, "R": False}``).
    up : (3,) array_like
        Lab vertical (C3D from Vicon: +Z).
    """
    up = _unit(np.asarray(up, float))
    hjc = hip_joint_centres(static_markers, meas, method=hip_method)
    out = {}
    for s in SIDES:
        _, _, toe, _, tib_t, _, foot_u, _, _ = _leg_frames(static_markers, meas, hjc[s], s, knee_method,
                                                            ankle_method)
        hee = _get(static_markers, [f"{s}HEE"], what=f"{s} heel")
        if (bool(flat_foot.get(s, False)) if isinstance(flat_foot, Mapping) else flat_foot):
            hee = hee + np.outer(((toe - hee) @ up), up)
        foot_a = _frame_xy(toe - hee, tib_t[..., 1])
        rel = np.einsum("nji,njk->nik", foot_u, foot_a)
        ok = np.isfinite(rel).all(axis=(1, 2))
        if not ok.any():
            raise MissingChannelError(f"{static_markers.meta.get('source', 'static trial')}: no frame with all of "
                                      f"{s}HEE, {s}TOE, {s}ANK, {s}TIB, {s}KNE, {s}THI visible")
        u, _, vt = np.linalg.svd(rel[ok].mean(axis=0))
        m = u @ np.diag([1.0, 1.0, np.linalg.det(u @ vt)]) @ vt
        S = -1.0 if s == "L" else 1.0
        # R_y(q) R_z(g) = [[c_q c_g, −c_q s_g, s_q], [s_g, c_g, 0], [−s_q c_g, s_q s_g, c_q]] with q = −p, g = Sρ
        p = -math.asin(float(np.clip(m[0, 2], -1, 1)))
        r = S * math.atan2(float(m[1, 0]), float(m[1, 1]))
        out[s] = FootOffsets(plantar_flexion_rad=p, rotation_offset_rad=r, rotation=m)
    return out


def isb_foot_offsets(static_markers, meas: SubjectMeasurements, /, *, hip_method: str = "davis",
                     knee_method: str = "auto", ankle_method: str = "auto") -> dict:
    """Wu et al. (2002)'s calcaneus frame from a static (neutral) trial: side → (3, 3) rotation.

    ISB's calcaneus coordinate system "coincides with the tibia/fibula coordinate system in the neutral
    configuration": the rotation ``R`` with ``R_isb_foot = R_foot_u R`` is the mean over the static frames of
    ``R_foot_u⁻¹ R_tibia`` (chordal mean, projected on SO(3)), ``R_foot_u`` the uncorrected foot (TOE − AJC with the
    tibia's flexion axis) and ``R_tibia`` the ankle-axis (torsioned) tibia. The ISB ankle angles are zero in the
    static posture; the foot markers carry the frame in the motion (:func:`build_marker_model` ``isb_foot``).

    Parameters
    ----------
    static_markers : TimeSeries
        (N, M, 3) [m] of the static standing trial (the neutral posture).
    meas : SubjectMeasurements
    hip_method, knee_method, ankle_method : str
        As for :func:`build_marker_model`.

    Raises
    ------
    MissingChannelError
        No static frame with the leg's markers.
    """
    hjc = hip_joint_centres(static_markers, meas, method=hip_method)
    out = {}
    for s in SIDES:
        _, _, _, _, tib_t, _, foot_u, _, _ = _leg_frames(static_markers, meas, hjc[s], s, knee_method, ankle_method)
        rel = np.einsum("nji,njk->nik", foot_u, tib_t)
        ok = np.isfinite(rel).all(axis=(1, 2))
        if not ok.any():
            raise MissingChannelError(f"{static_markers.meta.get('source', 'static trial')}: no frame with all of "
                                      f"{s}TOE, {s}ANK, {s}TIB, {s}KNE, {s}THI visible")
        u, _, vt = np.linalg.svd(rel[ok].mean(axis=0))
        out[s] = u @ np.diag([1.0, 1.0, np.linalg.det(u @ vt)]) @ vt
    return out


# ----------------------------------------------------------------------------------------- inertia
#: Plug-in Gait's segment table: mass fraction, CM fraction from the distal joint, radius of gyration / length.
PIG_INERTIA = {"thigh": (0.100, 0.567, 0.540), "shank": (0.0465, 0.567, 0.528), "foot": (0.0145, 0.5, 0.690)}
INERTIA_TABLES = ("deleva", "plug-in-gait")
#: Conventional Gait Model variants (:func:`build_marker_model`): the knee's distal segment.
MODELS = {"cgm1.0": "untorsioned", "cgm1.1": "torsioned", "cgm2.1": "torsioned"}


def segment_inertia(length_m, mass_kg: float, segment: str, /, *, sex: str = "male",
                    table: str = "deleva") -> tuple[float, float, np.ndarray]:
    """Segment mass [kg], CM fraction from the proximal end and (3, 3) inertia [kg·m²] about the CM.

    The inertia is in the segment frame (X anterior, Y left, Z long axis; the foot's long axis is X), for a segment of
    ``length_m``.

    And (3, 3) inertia [kg·m²] about the CM in the segment frame (X anterior, Y left, Z long axis; the foot's long axis
    is X) for a segment of ``length_m``.

    ``segment``: ``"thigh"``, ``"shank"`` or ``"foot"``; ``table``: ``"deleva"`` (de Leva 1996, ``sex``) or
    ``"plug-in-gait"`` (module docstring).
    """
    if table == "plug-in-gait":
        frac, com_distal, rg = PIG_INERTIA[segment]
        m = frac * mass_kg
        i_t = m * (rg * float(length_m)) ** 2
        inertia = np.diag([0.0, i_t, i_t]) if segment == "foot" else np.diag([i_t, i_t, 0.0])
        return m, 1.0 - com_distal, inertia
    if table != "deleva":
        raise ConfigError(f"inertia must be one of {', '.join(INERTIA_TABLES)}; found {table!r}")
    row = deleva_table(sex)[segment]
    m = row.mass * mass_kg
    L = float(length_m)
    i_sag, i_tr, i_long = (m * (row.rg_sagittal * L) ** 2, m * (row.rg_transverse * L) ** 2,
                           m * (row.rg_longitudinal * L) ** 2)
    if segment == "foot":  # the foot's long axis is its X (heel → toe), its vertical Z
        inertia = np.diag([i_long, i_tr, i_sag])
    else:
        inertia = np.diag([i_sag, i_tr, i_long])
    return m, row.com, inertia


def joint_centres(markers, meas: SubjectMeasurements, /, *, hip_method: str = "davis", knee_method: str = "auto",
                  ankle_method: str = "auto") -> tuple[dict, dict]:
    """The marker-defined hip, knee and ankle centres, without the foot offsets (:func:`build_marker_model`'s).

    Parameters
    ----------
    markers : TimeSeries
        (N, M, 3) [m] with the Plug-in Gait lower-body markers, any frame (the constructions are rotation
        equivariant).
    meas : SubjectMeasurements
    hip_method, knee_method, ankle_method : str
        As for :func:`build_marker_model`.

    Returns
    -------
    (dict, dict)
        ``"LHJC"``, ``"LKJC"``, ``"LAJC"``, ``"RHJC"`` … → (N, 3) [m], the frame of ``markers``; and the methods
        used (``"hip"``, and side → ``knee``, ``ankle``).
    """
    hjc = hip_joint_centres(markers, meas, method=hip_method)
    jc: dict[str, np.ndarray] = {}
    methods: dict[str, Any] = {"hip": hip_method}
    for s in SIDES:
        _, kjc, _, ajc, km, am = _knee_ankle(markers, meas, hjc[s], s, knee_method, ankle_method)
        jc.update({f"{s}HJC": hjc[s], f"{s}KJC": kjc, f"{s}AJC": ajc})
        methods[s] = {"knee": km, "ankle": am}
    return jc, methods


def joint_centre_lengths(markers, meas: SubjectMeasurements, /, *, hip_method: str = "davis",
                         knee_method: str = "auto", ankle_method: str = "auto", up=None,
                         floor_m: float = 0.0) -> dict:
    """Thigh, shank and foot lengths, ankle heights and hip width from the marker-defined model (medians over frames).

    The centres are those of :func:`build_marker_model` (hip: :func:`hip_joint_centres`; knee and ankle: the chord
    construction or the medial-marker midpoints); the static foot offsets are not needed. The foot length is
    ‖HEE − TOE‖ less the marker radius (the heel marker's centre lies a radius behind the heel), as Plug-in Gait
    computes its ``FootLength`` (the TOE marker on the 2nd metatarsal head leaves out the toes); the ankle height is
    the ankle centre's height above the floor, ``(AJC · up) − floor_m``, meaningful in a standing (static) trial.

    Parameters
    ----------
    markers : TimeSeries
        (N, M, 3) [m], lab frame, with the Plug-in Gait lower-body markers (usually the static trial's stillest
        window).
    meas : SubjectMeasurements
    hip_method, knee_method, ankle_method : str
        As for :func:`build_marker_model`.
    up : (3,) array_like, optional
        The lab's vertical. Default: the signed lab axis nearest the pelvis' mean ``Z`` (:func:`pelvis_frame`).
    floor_m : float
        The floor's height along ``up`` [m] (0: gait labs calibrate their origin on the floor).

    Returns
    -------
    dict
        ``thigh_m``, ``shank_m``, ``foot_m``, ``ankle_height_m``: side (``"L"``, ``"R"``) → median ‖HJC − KJC‖,
        ‖KJC − AJC‖, ‖HEE − TOE‖ − radius (NaN without the heel or toe marker), AJC height [m]; ``hip_width_m``: median
        ‖LHJC − RHJC‖ [m]; ``methods``: side → knee and ankle method names.
    """
    jc, methods = joint_centres(markers, meas, hip_method=hip_method, knee_method=knee_method,
                                ankle_method=ankle_method)
    if up is None:
        z = np.nanmean(pelvis_frame(markers)[1][..., 2], axis=0)
        up = np.where(np.arange(3) == np.argmax(np.abs(z)), np.sign(z), 0.0)
    u = np.asarray(up, float) / np.linalg.norm(up)

    def med(a: str, b: str) -> float:
        return float(np.nanmedian(np.linalg.norm(jc[a] - jc[b], axis=1)))

    def foot(s: str) -> float:
        hee, toe = _maybe(markers, [f"{s}HEE"]), _maybe(markers, [f"{s}TOE"])
        if hee is None or toe is None or not np.isfinite(hee - toe).all(axis=1).any():
            return math.nan
        return float(np.nanmedian(np.linalg.norm(toe - hee, axis=1))) - meas.marker_diameter_m / 2

    return {"thigh_m": {s: med(f"{s}HJC", f"{s}KJC") for s in SIDES},
            "shank_m": {s: med(f"{s}KJC", f"{s}AJC") for s in SIDES},
            "foot_m": {s: foot(s) for s in SIDES},
            "ankle_height_m": {s: float(np.nanmedian(jc[f"{s}AJC"] @ u)) - floor_m for s in SIDES},
            "hip_width_m": med("LHJC", "RHJC"), "methods": methods}


# ----------------------------------------------------------------------------------------- upper body
#: Plug-in Gait's upper-body markers used for the shoulder, elbow and wrist centres (``{s}`` = L or R).
UPPER_BODY_MARKERS = ("C7", "T10", "CLAV", "STRN", "{s}SHO", "{s}ELB", "{s}WRA", "{s}WRB")
#: Plug-in Gait's upper-body subject measurements (``PROCESSING``/VSK names without the side letter, mm) → the
#: priors of pyCGM2's full-body CGM 1 VST template (``pyCGM2-FullBody_CGM1_medial.vst``: ``LeftShoulderOffset``
#: 50, ``LeftElbowWidth`` 80, ``LeftWristWidth`` 40, ``LeftHandThickness`` 30 mm), used only when asked for.
UPPER_BODY_PRIORS_MM = {"ShoulderOffset": 50.0, "ElbowWidth": 80.0, "WristWidth": 40.0, "HandThickness": 30.0}


def upper_body_measurements(values: Mapping, /, *, priors: bool = False) -> dict:
    """Plug-in Gait's upper-body measurements [m] per side, from ``PROCESSING``/VSK names, and where they came from.

    Parameters
    ----------
    values : Mapping
        ``LShoulderOffset``, ``RElbowWidth``, ``LWristWidth``, ``RHandThickness`` … [mm] (pyCGM2's
        ``LeftShoulderOffset`` … accepted), ``MarkerDiameter`` [mm].
    priors : bool
        A missing value takes the template prior (:data:`UPPER_BODY_PRIORS_MM`) instead of raising.

    Returns
    -------
    dict
        ``"L"``, ``"R"`` → ``{"ShoulderOffset": m, "ElbowWidth": m, "WristWidth": m, "HandThickness": m}``;
        ``"marker_diameter_m"``; ``"source"``: name → ``"PROCESSING"`` or ``"template prior"``.

    Raises
    ------
    ConfigError
        A measurement missing or not positive (and ``priors`` false), naming it.
    """
    v = {str(k).replace(" ", ""): x for k, x in values.items()}
    out: dict[str, Any] = {"source": {}}
    for s, side in (("L", "Left"), ("R", "Right")):
        out[s] = {}
        for key, prior in UPPER_BODY_PRIORS_MM.items():
            x = v.get(s + key, v.get(side + key))
            try:
                x = float(np.asarray(x, float).ravel()[0]) if x is not None else math.nan
            except (TypeError, ValueError, IndexError):
                x = math.nan
            if not (math.isfinite(x) and x > 0):
                if not priors:
                    raise ConfigError(f"the Plug-in Gait upper-body measurement {s}{key} is missing or not positive "
                                      f"(found {v.get(s + key)!r}); give it in PROCESSING or the subject TOML (mm)")
                x, src = prior, "template prior"
            else:
                src = "PROCESSING"
            out[s][key] = x * 1e-3
            out["source"][s + key] = src
    md = v.get("MarkerDiameter")
    md = float(np.asarray(md, float).ravel()[0]) if md is not None else math.nan
    out["marker_diameter_m"] = md * 1e-3 if math.isfinite(md) and md > 0 else DEFAULT_MARKER_DIAMETER_M
    return out


def thorax_frame(markers, /, *, marker_diameter_m: float = DEFAULT_MARKER_DIAMETER_M
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Plug-in Gait's thorax: origin ``OT`` (N, 3) [m] and rotation (N, 3, 3), in this module's axes.

    As Plug-in Gait (pyCGM2's CGM 1.0) builds it: ``midTop = (CLAV + C7)/2``, ``midBottom = (STRN + T10)/2``,
    ``midFront = (STRN + CLAV)/2``; PiG's ``Z = unit(midBottom − midTop)`` (down), ``Y = unit(Z × (midFront −
    midTop))`` (right), ``X = Y × Z`` (anterior); ``OT = CLAV − (marker radius) X``. Returned with ``X`` anterior,
    ``Y`` left, ``Z`` up (``Y``, ``Z`` of PiG negated), as the other segments of this module.
    """
    clav, c7 = _get(markers, ["CLAV"], what="clavicle"), _get(markers, ["C7"], what="7th cervical vertebra")
    strn, t10 = _get(markers, ["STRN"], what="sternum"), _get(markers, ["T10"], what="10th thoracic vertebra")
    top, bottom, front = 0.5 * (clav + c7), 0.5 * (strn + t10), 0.5 * (strn + clav)
    z_pig = _unit(bottom - top)
    y_pig = _unit(np.cross(z_pig, front - top))
    x = np.cross(y_pig, z_pig)
    return clav - 0.5 * marker_diameter_m * x, np.stack([x, -y_pig, -z_pig], axis=-1)


def upper_body_joint_centres(markers, ub: Mapping, /) -> dict:
    """Plug-in Gait's shoulder, elbow and wrist joint centres (``"LSJC"``, ``"REJC"``, ``"LWJC"`` … → (N, 3) [m]).

    As Plug-in Gait (pyCGM2's CGM 1.0, Vicon's chord construction) computes them, ``r`` the marker radius, ``S`` =
    −1 left, +1 right, ``X`` the thorax's anterior axis (:func:`thorax_frame`, origin ``OT``):

    * shoulder: the chord construction (:func:`chord_joint_centre`) from ``SHO`` towards ``OT`` at ``ShoulderOffset
      + r`` from ``SHO``, in the plane of ``OT − SHO`` and ``(SHO − OT) × X`` (the centre below the marker);
    * elbow: the virtual wand ``CVM = ELB + 50 mm · S · unit((MWP − ELB) × (SJC − ELB))`` (``MWP = (WRA + WRB)/2``),
      the chord from ``ELB`` towards ``SJC`` at ``(ElbowWidth + 2r)/2``, opposite the wand;
    * wrist: ``WJC = MWP + S (WristWidth + 2r)/2 · unit((WRB − WRA) × (EJC − MWP))``.

    Also ``"OT"`` (the thorax origin) and ``"LMWP"``/``"RMWP"``.

    Parameters
    ----------
    markers : TimeSeries
        (N, M, 3) [m], lab frame, with :data:`UPPER_BODY_MARKERS`.
    ub : Mapping
        :func:`upper_body_measurements`.

    Raises
    ------
    MissingChannelError
        An upper-body marker missing, naming it.
    """
    r = 0.5 * float(ub["marker_diameter_m"])
    ot, R = thorax_frame(markers, marker_diameter_m=2 * r)
    x = R[..., 0]
    out = {"OT": ot}
    for s, S in (("L", -1.0), ("R", 1.0)):
        sho = _get(markers, [f"{s}SHO"], what=f"{s} shoulder")
        elb = _get(markers, [f"{s}ELB"], what=f"{s} elbow")
        wra = _get(markers, [f"{s}WRA"], what=f"{s} wrist (radial)")
        wrb = _get(markers, [f"{s}WRB"], what=f"{s} wrist (ulnar)")
        wand = np.cross(sho - ot, x)  # pyCGM2's VWM − SHO; the left centre lies on its side, the right opposite
        sjc = chord_joint_centre(sho + S * wand, ot, sho, ub[s]["ShoulderOffset"] + r)
        mwp = 0.5 * (wra + wrb)
        cvm = elb + 0.05 * S * _unit(np.cross(mwp - elb, sjc - elb))
        ejc = chord_joint_centre(cvm, sjc, elb, 0.5 * ub[s]["ElbowWidth"] + r)
        wjc = mwp + S * (0.5 * ub[s]["WristWidth"] + r) * _unit(np.cross(wrb - wra, ejc - mwp))
        out.update({f"{s}SJC": sjc, f"{s}EJC": ejc, f"{s}WJC": wjc, f"{s}MWP": mwp})
    return out


# ----------------------------------------------------------------------------------------- the model
@dataclass(frozen=True)
class MarkerModel:
    """A marker-defined lower-limb model evaluated on a trial.

    Attributes
    ----------
    time : (N,) ndarray [s]
    joint_centres : dict
        ``"LHJC"``, ``"LKJC"``, ``"LAJC"``, ``"RHJC"`` ... → (N, 3) [m], lab.
    segments : dict
        ``"pelvis"``, ``"L_femur"``, ``"L_tibia"`` (torsioned), ``"L_tibia_untorsioned"``, ``"L_foot"`` ... →
        :class:`SegmentFrames`.
    inertia : dict
        ``"L_femur"``, ``"L_tibia"``, ``"L_foot"`` ... → dict(mass_kg, com (N, 3) [m] lab, inertia (3, 3)
        [kg·m²] in the segment frame, length_m).
    measurements : SubjectMeasurements
    methods : dict
        The hip/knee/ankle methods used per side and where the foot offsets came from.
    """

    time: np.ndarray
    joint_centres: dict
    segments: dict
    inertia: dict
    measurements: SubjectMeasurements
    methods: dict


def build_marker_model(markers, meas: SubjectMeasurements, /, *, hip_method: str | None = None,
                       knee_method: str = "auto", ankle_method: str = "auto", sex: str = "male",
                       inertia: str | Mapping = "deleva", thigh_wand=("{s}THI", "{s}THI2"),
                       tibia_wand: str = "{s}TIB", model: str = "cgm1.0",
                       isb_foot: Mapping | None = None) -> MarkerModel:
    """Evaluate the Plug-in Gait lower-limb model on ``markers`` (module docstring for the definitions).

    Parameters
    ----------
    markers : TimeSeries
        (N, M, 3) [m], lab frame, filtered as wanted.
    meas : SubjectMeasurements
        With the static foot offsets (from PROCESSING or :meth:`SubjectMeasurements.with_foot_offsets`).
    hip_method : {"davis", "hara", "harrington"}, optional
        Default: the model's (``"hara"`` for ``"cgm2.1"``, as pyCGM2's CGM 2.1 settings; else ``"davis"``).
    knee_method, ankle_method : {"auto", "chord", "medial"}
        ``"auto"``: the chord construction when the width is known, else the medial-marker midpoint.
    sex : {"male", "female"}
        De Leva table.
    inertia : {"deleva", "plug-in-gait"} or Mapping
        Segment inertial parameters (module docstring), for every segment or per segment
        (``{"thigh": "deleva", "shank": "plug-in-gait", "foot": "deleva"}``).
    model : {"cgm1.0", "cgm1.1", "cgm2.1"}
        The Conventional Gait Model variant (pyCGM2's names; CGM 1.0 = Plug-in Gait). They share the joint
        centres and frames above (including the ``ThighRotation``/``ShankRotation`` offsets and the tibial
        torsion) and differ in the knee's distal segment: ``"cgm1.0"`` the untorsioned (proximal) tibia;
        ``"cgm1.1"`` and ``"cgm2.1"`` (CGM 1.1 with Hara's hip regression by default) the
        torsioned (ankle-axis) tibia, as pyCGM2 defines its knee joint ("version 1.1 compute knee angles with
        distal tibia"). ``methods["knee_tibia"]`` names the segment used (:mod:`biodyn.dynamics.clinical_gait`,
        :func:`biodyn.dynamics.segment_kinetics.clinical_moments`).
    isb_foot : Mapping, optional
        Side → (3, 3) rotation from :func:`isb_foot_offsets`: adds the segments ``"L_foot_isb"``, ``"R_foot_isb"``,
        Wu et al.'s calcaneus frame (the tibia's frame in the static posture, carried by the foot markers), for the
        ISB ankle angles and moments; the dynamics keep ``"L_foot"``.
    thigh_wand, tibia_wand : str or sequence of str
        Names of the lateral thigh and tibia markers of the chord construction, ``{s}`` = L or R. Of several
        thigh candidates the first present that can be a lateral wand is used (default ``{s}THI``, else
        ``{s}THI2``: marker sets such as pyCGM2's CGM 2.1 put ``THI`` on the front of the knee); "can be": its
        median position 10–95 % of the way from KNE to the HJC and the knee centre it gives medial to KNE (along
        the pelvis' left axis). A :class:`~biodyn.errors.BiodynWarning` says when the marker used cannot.

    Warns
    -----
    BiodynWarning
        A wand marker not between the joint and the proximal joint centre, or a constructed centre lateral to the
        lateral marker.

    Raises
    ------
    ConfigError
        A static foot offset is unknown (NaN): give the static trial (:func:`calibrate_foot_offsets`).
    MissingChannelError
        A Plug-in Gait marker is missing.
    """
    tables = dict(inertia) if isinstance(inertia, Mapping) else {k: inertia for k in ("thigh", "shank", "foot")}
    if set(tables) != {"thigh", "shank", "foot"} or any(v not in INERTIA_TABLES for v in tables.values()):
        raise ConfigError(f"inertia must be one of {', '.join(INERTIA_TABLES)}, or a mapping of thigh, shank and "
                          f"foot to one of them; found {inertia!r}")
    if model not in MODELS:
        raise ConfigError(f"model must be one of {', '.join(MODELS)}; found {model!r}")
    if hip_method is None:
        hip_method = "hara" if model == "cgm2.1" else "davis"
    hjc = hip_joint_centres(markers, meas, method=hip_method)
    o, Rp, _ = pelvis_frame(markers)
    jc: dict[str, np.ndarray] = {}
    seg = {"pelvis": SegmentFrames("pelvis", o, Rp)}
    inert: dict[str, dict[str, Any]] = {}
    methods: dict[str, Any] = {"model": model, "hip": hip_method,
               "inertia": inertia if isinstance(inertia, str) else tables,
               "knee_tibia": "tibia_untorsioned" if MODELS[model] == "untorsioned" else "tibia"}
    for s in SIDES:
        kjc, ajc, toe, femur, tib_t, tib_u, foot_u, km, am = _leg_frames(markers, meas, hjc[s], s, knee_method,
                                                                          ankle_method, thigh_wand, tibia_wand)
        p, r = meas.static_plantar_flexion_rad.get(s, math.nan), meas.static_rotation_offset_rad.get(s, math.nan)
        if not (math.isfinite(p) and math.isfinite(r)):
            raise ConfigError(f"the {s} static foot offsets ({s}StaticPlantFlex, {s}StaticRotOff) are unknown: give "
                              "the "
                              "static trial (--static) or the values from the subject's PROCESSING/VSK")
        foot = foot_u @ _offset_rotation(p, r, s)
        jc.update({f"{s}HJC": hjc[s], f"{s}KJC": kjc, f"{s}AJC": ajc})
        seg[f"{s}_femur"] = SegmentFrames(f"{s}_femur", kjc, femur, hjc[s], kjc)
        seg[f"{s}_tibia"] = SegmentFrames(f"{s}_tibia", ajc, tib_t, kjc, ajc)
        seg[f"{s}_tibia_untorsioned"] = SegmentFrames(f"{s}_tibia_untorsioned", ajc, tib_u, kjc, ajc)
        seg[f"{s}_foot"] = SegmentFrames(f"{s}_foot", ajc, foot, ajc, toe)
        if isb_foot is not None and s in isb_foot:
            seg[f"{s}_foot_isb"] = SegmentFrames(f"{s}_foot_isb", ajc, foot_u @ np.asarray(isb_foot[s], float), ajc,
                                                 toe)
        hee = _maybe(markers, [f"{s}HEE"])
        for name, prox, dist, row, start, end in (
                ("femur", hjc[s], kjc, "thigh", hjc[s], kjc), ("tibia", kjc, ajc, "shank", kjc, ajc),
                ("foot", ajc, toe, "foot", hee if (hee is not None and tables["foot"] == "deleva") else ajc, toe)):
            L = float(np.nanmedian(np.linalg.norm(end - start, axis=1)))
            m, com_frac, inertia_cm = segment_inertia(L, meas.mass_kg, row, sex=sex, table=tables[row])
            inert[f"{s}_{name}"] = {"mass_kg": m, "com": start + com_frac * (end - start), "inertia": inertia_cm,
                                    "length_m": L}
        methods[s] = {"knee": km, "ankle": am}
    return MarkerModel(time=markers.time, joint_centres=jc, segments=seg, inertia=inert, measurements=meas,
                       methods=methods)


#: Subject measurements as pyCGM2 reads and writes them in Vicon Nexus (``pyCGM2.Nexus.nexusUtils``, its VSTs), and
#: as Plug-in Gait names them (``PROCESSING`` of a Plug-in Gait trial, :attr:`SubjectMeasurements`).
_PYCGM2_PARAMETERS = ("LeftLegLength", "RightLegLength", "LeftKneeWidth", "RightKneeWidth")
_PIG_PARAMETERS = ("LLegLength", "RLegLength", "LKneeWidth", "RKneeWidth")


def declared_cgm_model(marker_sets, /, *, parameters: Mapping | None = None) -> dict:
    """The Conventional Gait Model variant that processed a trial: ``{"model", "why"}`` (and ``"named"``).

    Parameters
    ----------
    marker_sets : sequence of str
        The C3D's ``SUBJECTS:MARKER_SETS`` (:attr:`biodyn.trial.SubjectData.marker_sets`). A pyCGM2 marker set
        (``pyCGM2-LowerLimb_CGM21_…`` → ``"cgm2.1"``, ``…CGM11…`` → ``"cgm1.1"``, ``…CGM1_…`` → ``"cgm1.0"``) names
        its model; anything else is Plug-in Gait, ``"cgm1.0"``.
    parameters : Mapping, optional
        The subject parameters (the C3D's ``PROCESSING``, :attr:`biodyn.trial.SubjectData.extra`). pyCGM2 reads its
        measurements from ``LeftLegLength``, ``LeftKneeWidth`` … and writes ``LeftTibialTorsion`` … back; Plug-in
        Gait's are ``LLegLength``, ``LKneeWidth``, ``LTibialTorsion``. A pyCGM2 marker set whose subject carries
        only Plug-in Gait's names was not processed by pyCGM2 (it finds no leg length there) but by Plug-in Gait,
        with the pyCGM2 template for labelling: ``"cgm1.0"``, and ``"named"`` is the variant the marker set names.
    """
    sets = [str(x) for x in marker_sets]
    keys = {str(k).replace(" ", "") for k in (parameters or {})}
    for text in sets:
        m = re.search(r"(?<!py)CGM[ _.-]?(\d)[ _.-]?(\d)?", text, flags=re.IGNORECASE)
        if m:
            major, minor = m.group(1), m.group(2) or "0"
            name = f"cgm{major}.{minor}"
            if name not in MODELS:
                return {"model": "cgm1.0", "why": f"SUBJECTS:MARKER_SETS = {text!r} names {name.upper()}, which "
                        "biodyn does not implement; its CGM 1.0 (Plug-in Gait) is used"}
            pig = sorted(keys.intersection(_PIG_PARAMETERS))
            if name != "cgm1.0" and pig and not keys.intersection(_PYCGM2_PARAMETERS):
                return {"model": "cgm1.0", "named": name,
                        "why": f"SUBJECTS:MARKER_SETS = {text!r} names pyCGM2's {name.upper()}, but the subject's "
                        f"measurements carry Plug-in Gait's names ({', '.join(pig)}; pyCGM2 reads LeftLegLength, "
                        "LeftKneeWidth …, which are absent): processed by Plug-in Gait (CGM 1.0), the marker set "
                        "being its labelling template"}
            return {"model": name, "why": f"SUBJECTS:MARKER_SETS = {text!r}"}
    return {"model": "cgm1.0", "why": "no pyCGM2 marker set in SUBJECTS:MARKER_SETS"
            + (f" ({', '.join(map(repr, sets))})" if sets else "") + ": Plug-in Gait (CGM 1.0)"}
