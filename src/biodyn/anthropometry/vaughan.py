"""Lower-limb inertial parameters from subject measurements: the regression equations of Vaughan et al.

Cuadrado et al. (seed 1, section II) obtain the lower-limb parameters "by applying correlation equations from a
reduced set of measurements taken on the subject, following the procedures described in" Vaughan, Davis &
O'Connor, *Dynamics of Human Gait* (2nd ed., 1999), chapter 2. Those equations (regressions on the cadaver data of
Chandler et al., 1975) give segment masses and the principal moments of inertia about the CM from the body mass
and eight anthropometric measurements per leg; the CM lies at fixed fractions of the segment lengths.

Coefficients (mass [kg], lengths [m], moments [kg·m²]; ``M`` body mass)::

    thigh  m = 0.1032 M + 12.76 L_t C_t² − 1.023
    calf   m = 0.0226 M + 31.33 L_c C_c² + 0.016
    foot   m = 0.0083 M + 254.5 L_f H_m W_m − 0.065
    thigh  I_flex = 0.00762 M (L_t² + 0.076 C_t²) + 0.01153   I_abd = 0.00726 M (L_t² + 0.076 C_t²) + 0.01186
           I_rot  = 0.00151 M C_t² + 0.00305
    calf   I_flex = 0.00347 M (L_c² + 0.076 C_c²) + 0.00511   I_abd = 0.00387 M (L_c² + 0.076 C_c²) + 0.00138
           I_rot  = 0.00041 M C_c² + 0.00012
    foot   I_flex = 0.00023 M (4 H_m² + 3 L_f²) + 0.00022     I_abd = 0.00021 M (4 B_f² + 3 L_f²) + 0.00067
           I_rot  = 0.00141 M (H_m² + B_f²) − 0.00008
    CM: thigh 0.39 of hip→knee, calf 0.42 of knee→ankle, foot 0.44 of heel→toe.

``flex`` is about the medio-lateral axis, ``abd`` about the antero-posterior axis (for the foot: about the
vertical axis), ``rot`` about the segment's long axis.

References
----------
C.L. Vaughan, B.L. Davis, J.C. O'Connor, *Dynamics of Human Gait*, 2nd ed., Kiboho, Cape Town, 1999, ch. 2.
R.F. Chandler, C.E. Clauser, J.T. McConville, H.M. Reynolds, J.W. Young, "Investigation of inertial properties
of the human body", AMRL-TR-74-137, Wright-Patterson AFB, 1975.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

from biodyn.errors import ConfigError

__all__ = ["LowerLimbMeasurements", "LowerLimbSegment", "estimate_lower_limb_segments"]


@dataclass(frozen=True)
class LowerLimbMeasurements:
    """The eight per-leg measurements of Vaughan et al. (all [m]).

    Attributes
    ----------
    thigh_length_m : float
        Greater trochanter to lateral femoral epicondyle (≈ hip–knee joint centres).
    mid_thigh_circumference_m : float
    calf_length_m : float
        Lateral femoral epicondyle to lateral malleolus (≈ knee–ankle joint centres).
    calf_circumference_m : float
    foot_length_m : float
        Heel to tip of the longest toe.
    malleolus_height_m : float
        Floor to lateral malleolus.
    malleolus_width_m : float
    foot_breadth_m : float
    """

    thigh_length_m: float
    mid_thigh_circumference_m: float
    calf_length_m: float
    calf_circumference_m: float
    foot_length_m: float
    malleolus_height_m: float
    malleolus_width_m: float
    foot_breadth_m: float

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and 0.0 < v < 2.0):
                raise ConfigError(f"LowerLimbMeasurements.{f.name} must be a length in metres in (0, 2); got {v!r}"
                                  " (if you measured in cm or mm, divide by 100 or 1000)")


@dataclass(frozen=True)
class LowerLimbSegment:
    """Inertial parameters of one lower-limb segment from the regressions.

    Attributes
    ----------
    name : {"thigh", "shank", "foot"}
    mass_kg : float
    length_m : float
    com_fraction : float
        CM from the proximal end (heel for the foot) / length.
    moments_kgm2 : tuple of 3 float
        (flexion/extension, abduction/adduction, internal/external rotation) principal moments about the CM.
    """

    name: str
    mass_kg: float
    length_m: float
    com_fraction: float
    moments_kgm2: tuple[float, float, float]


def estimate_lower_limb_segments(measurements: LowerLimbMeasurements, /, *,
                                 mass_kg: float) -> dict[str, LowerLimbSegment]:
    """Thigh, shank and foot parameters of one leg from Vaughan et al.'s regression equations.

    Parameters
    ----------
    measurements : LowerLimbMeasurements
    mass_kg : float
        Body mass [kg].

    Returns
    -------
    dict with keys ``"thigh"``, ``"shank"``, ``"foot"``.

    Examples
    --------
    >>> m = LowerLimbMeasurements(0.46, 0.52, 0.43, 0.38, 0.27, 0.075, 0.07, 0.10)
    >>> round(estimate_lower_limb_segments(m, mass_kg=85.0)["thigh"].mass_kg, 3)
    9.336
    """
    if not (math.isfinite(mass_kg) and mass_kg > 0):
        raise ConfigError(f"mass_kg must be positive and finite; got {mass_kg!r}")
    M = mass_kg
    s = measurements
    Lt, Ct = s.thigh_length_m, s.mid_thigh_circumference_m
    Lc, Cc = s.calf_length_m, s.calf_circumference_m
    Lf, Hm, Wm, Bf = s.foot_length_m, s.malleolus_height_m, s.malleolus_width_m, s.foot_breadth_m
    thigh_k = Lt ** 2 + 0.076 * Ct ** 2
    calf_k = Lc ** 2 + 0.076 * Cc ** 2
    out = {
        "thigh": LowerLimbSegment(
            "thigh", 0.1032 * M + 12.76 * Lt * Ct ** 2 - 1.023, Lt, 0.39,
            (0.00762 * M * thigh_k + 0.01153, 0.00726 * M * thigh_k + 0.01186, 0.00151 * M * Ct ** 2 + 0.00305)),
        "shank": LowerLimbSegment(
            "shank", 0.0226 * M + 31.33 * Lc * Cc ** 2 + 0.016, Lc, 0.42,
            (0.00347 * M * calf_k + 0.00511, 0.00387 * M * calf_k + 0.00138, 0.00041 * M * Cc ** 2 + 0.00012)),
        "foot": LowerLimbSegment(
            "foot", 0.0083 * M + 254.5 * Lf * Hm * Wm - 0.065, Lf, 0.44,
            (0.00023 * M * (4 * Hm ** 2 + 3 * Lf ** 2) + 0.00022,
             0.00021 * M * (4 * Bf ** 2 + 3 * Lf ** 2) + 0.00067,
             0.00141 * M * (Hm ** 2 + Bf ** 2) - 0.00008)),
    }
    for seg in out.values():
        if seg.mass_kg <= 0 or min(seg.moments_kgm2) <= 0:
            raise ConfigError(f"the regression gave a non-positive {seg.name} mass/inertia ({seg.mass_kg:.3g} kg, "
                              f"{seg.moments_kgm2}) for these measurements; check units (metres) and values")
    return out
