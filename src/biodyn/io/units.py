"""Units at the file boundary: length (mm/cm/m) and angle (deg/rad) detection and conversion.

biodyn works in SI inside (m, rad). Files declare their units (TRC ``Units``, C3D ``POINT:UNITS``, MOT/STO
``inDegrees``) — when they do, the declaration is used; when they do not, the unit is *guessed* from the
values and a :class:`~biodyn.errors.UnitsWarning` says what was guessed and how to silence the warning
(pass the unit explicitly). An explicit unit always wins and never warns.

Detection rules
---------------
Length
    The median distance of the finite marker positions from the lab origin. Human-movement capture volumes
    are a few metres wide: a median above :data:`MM_THRESHOLD` (10 units) cannot be metres, a median below it
    cannot be millimetres (every marker within 1 cm of the origin).
Angle
    Rotational coordinates expressed in radians stay within a few turns; in degrees any moving joint exceeds
    2π within a trial. A largest magnitude above :data:`DEG_THRESHOLD` (2π + 0.5) means degrees.
"""
from __future__ import annotations

import math
import re
import warnings
from typing import Iterable

import numpy as np

from biodyn._stats import median, nanmedian
from biodyn.errors import UnitsError, UnitsWarning

__all__ = [
    "MM_THRESHOLD",
    "DEG_THRESHOLD",
    "LENGTH_SCALE",
    "length_scale",
    "detect_length_unit",
    "detect_angle_unit",
    "resolve_length_unit",
    "resolve_angle_unit",
    "is_rotational_label",
    "select_rotational",
]

#: Median marker distance from the origin above which positions are taken to be millimetres.
MM_THRESHOLD = 10.0
#: Largest |angle| above which rotational coordinates are taken to be degrees.
DEG_THRESHOLD = 2 * math.pi + 0.5

#: Metres per unit.
LENGTH_SCALE = {"m": 1.0, "dm": 0.1, "cm": 0.01, "mm": 0.001}

_LENGTH_ALIASES = {"meter": "m", "meters": "m", "metre": "m", "metres": "m", "millimeter": "mm",
                   "millimeters": "mm", "millimetre": "mm", "millimetres": "mm", "centimeter": "cm",
                   "centimeters": "cm", "centimetre": "cm", "centimetres": "cm"}


def _normalise_length_unit(unit: str) -> str:
    u = str(unit).strip().lower()
    return _LENGTH_ALIASES.get(u, u)


def length_scale(unit: str, /, *, source: str = "") -> float:
    """Metres per ``unit``.

    Parameters
    ----------
    unit : str
        ``"m"``, ``"dm"``, ``"cm"`` or ``"mm"`` (case-insensitive; ``"meters"`` etc. accepted).
    source : str, keyword-only
        Where the unit came from, for the error message.

    Returns
    -------
    float
        Factor that converts values in ``unit`` to metres.

    Raises
    ------
    UnitsError
        For an unknown unit, listing the known ones.
    """
    u = _normalise_length_unit(unit)
    try:
        return LENGTH_SCALE[u]
    except KeyError:
        where = f" in {source}" if source else ""
        raise UnitsError(
            f"unknown length unit {unit!r}{where}; expected one of {', '.join(LENGTH_SCALE)} "
            "(pass units='mm' or units='m' explicitly)"
        ) from None


def detect_length_unit(positions, /) -> str | None:
    """Guess ``"mm"`` or ``"m"`` from marker positions.

    Parameters
    ----------
    positions : (N, n_markers, 3) array_like
        Marker positions in an unknown length unit (NaN allowed).

    Returns
    -------
    str or None
        ``"mm"`` when the median distance from the origin exceeds :data:`MM_THRESHOLD`, ``"m"`` otherwise;
        ``None`` when there is no finite sample.
    """
    p = np.asarray(positions, dtype=float).reshape(-1, 3)
    r = np.linalg.norm(p, axis=1)
    r = r[np.isfinite(r)]
    if r.size == 0:
        return None
    return "mm" if float(median(r)) > MM_THRESHOLD else "m"


def detect_angle_unit(angles, /) -> str | None:
    """Guess ``"deg"`` or ``"rad"`` from rotational coordinates.

    Parameters
    ----------
    angles : (N, n_rot) array_like
        Rotational coordinates only (NaN allowed).

    Returns
    -------
    str or None
        ``"deg"`` when the largest magnitude exceeds :data:`DEG_THRESHOLD`, ``"rad"`` otherwise; ``None`` for no
        finite sample.
    """
    a = np.asarray(angles, dtype=float)
    a = a[np.isfinite(a)]
    if a.size == 0:
        return None
    return "deg" if float(np.max(np.abs(a))) > DEG_THRESHOLD else "rad"


#: A frame's markers spanning more than this [m] (median over frames) are not one subject in one lab (a unit off
#: by 10³).
MAX_BODY_EXTENT_M = 20.0


def _warn_if_not_one_body(positions, scale: float, /, *, declared: str, source: str) -> None:
    """Warn (UnitsWarning) when, in the declared unit, the markers span more than :data:`MAX_BODY_EXTENT_M`.

    The span is the median over frames of a frame's marker extent: above the limit the file's values and its unit
    disagree (e.g. millimetres written under a 'mm' header after a conversion to mm had already been applied).
    """
    p = np.asarray(positions, dtype=float)
    if p.ndim != 3 or p.shape[1] < 2:
        return
    with np.errstate(all="ignore"):
        extent = np.fmax.reduce(p, axis=1) - np.fmin.reduce(p, axis=1)  # (N, 3): nanmax - nanmin, silently
        size = np.linalg.norm(extent, axis=1)
    if np.isnan(size).any():  # frames without markers: the median of the others
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            span = nanmedian(size) * scale
    else:
        span = median(size) * scale
    if np.isfinite(span) and span > MAX_BODY_EXTENT_M:
        warnings.warn(f"{source}: read in its declared unit {declared!r}, a frame's markers span {span:.3g} m "
                      f"(median over frames), more than one subject in one lab ({MAX_BODY_EXTENT_M:g} m): the values "
                      "and the "
                      "declared unit disagree; check how the file was written, or pass the right units=",
                      UnitsWarning, stacklevel=4)


def resolve_length_unit(positions, /, *, declared: str | None, explicit: str | None, source: str) -> str:
    """Decide the length unit of marker positions read from a file.

    Parameters
    ----------
    positions : (N, n_markers, 3) array_like
        Values as stored in the file.
    declared : str or None, keyword-only
        What the file says (``None`` or ``""`` when it says nothing).
    explicit : str or None, keyword-only
        What the caller passed; wins without warning.
    source : str, keyword-only
        File name for messages.

    Returns
    -------
    str
        A key of :data:`LENGTH_SCALE`.

    Warns
    -----
    UnitsWarning
        When the file declares nothing or an unknown unit (unit guessed), a unit the magnitudes contradict, or a
        unit in which one frame's markers span more than :data:`MAX_BODY_EXTENT_M`.
    """
    if explicit is not None:
        length_scale(explicit, source="the units argument")
        return _normalise_length_unit(explicit)
    guess = detect_length_unit(positions)
    if declared and declared.strip() and _normalise_length_unit(declared) not in LENGTH_SCALE:
        fallback = guess or "m"
        warnings.warn(f"{source}: declares the unknown length unit {declared.strip()!r}; using {fallback!r} "
                      "guessed from "
                      f"the marker magnitudes. Pass units={fallback!r} (or the right unit) to silence this warning.",
                      UnitsWarning, stacklevel=3)
        return fallback
    if declared and declared.strip():
        unit = _normalise_length_unit(declared)
        if guess is None or guess == unit or unit not in ("m", "mm"):  # else the warning below says it already
            _warn_if_not_one_body(positions, LENGTH_SCALE[unit], declared=declared.strip(), source=source)
        if guess is not None and unit in ("m", "mm") and guess != unit:
            warnings.warn(
                f"{source}: declares length unit {declared.strip()!r} but the marker magnitudes look like {guess!r} "
                f"(median distance from origin {'>' if guess == 'mm' else '<'} {MM_THRESHOLD:g}); using the declared "
                f"{unit!r}. Pass units={guess!r} to use the other unit, or units={unit!r} to silence this warning.",
                UnitsWarning, stacklevel=3)
        return unit
    if guess is None:
        warnings.warn(f"{source}: no length unit declared and no finite marker sample; assuming 'm'. "
                      "Pass units='m' or units='mm' to silence this warning.", UnitsWarning, stacklevel=3)
        return "m"
    warnings.warn(f"{source}: no length unit declared; guessed {guess!r} from the marker magnitudes. "
                  f"Pass units={guess!r} explicitly to silence this warning.", UnitsWarning, stacklevel=3)
    return guess


def resolve_angle_unit(angles, /, *, declared: str | None, explicit: str | None, source: str) -> str:
    """Decide the angle unit of rotational coordinates read from a file.

    Parameters
    ----------
    angles : (N, n_rot) array_like
        Rotational columns as stored in the file.
    declared : {"deg", "rad"} or None, keyword-only
        From the header (``inDegrees=yes`` → ``"deg"``); ``None`` when absent.
    explicit : {"deg", "rad"} or None, keyword-only
        What the caller passed; wins without warning.
    source : str, keyword-only
        File name for messages.

    Returns
    -------
    {"deg", "rad"}
        ``explicit``, else ``declared``, else ``"rad"`` (OpenSim's default when ``inDegrees`` is absent).

    Warns
    -----
    UnitsWarning
        When the header says nothing and the ranges look like degrees (the values are then *not* converted:
        the columns might not be angles at all); the message says how to convert or silence.
    """
    for name, val in (("angle_unit", explicit), ("inDegrees", declared)):
        if val is not None and val not in ("deg", "rad"):
            raise UnitsError(f"{source}: {name} must be 'deg' or 'rad', found {val!r}")
    if explicit is not None:
        return explicit
    if declared is not None:
        return declared
    if detect_angle_unit(angles) == "deg":
        warnings.warn(f"{source}: the header has no inDegrees line and some rotational columns exceed "
                      f"{DEG_THRESHOLD:.2f} in magnitude: they look like degrees but are read as radians (OpenSim's "
                      "default). Pass angle_unit='deg' to convert them, or angle_unit='rad' to silence this warning.",
                      UnitsWarning, stacklevel=3)
    return "rad"


# Column names that are not angles even in a file that says inDegrees=yes (OpenSim naming).
_NOT_ROTATIONAL = re.compile(
    r"(^time$)|(_t[xyz]($|[_/]))|(force)|(torque)|(moment)|(_[pv][xyz]$)|(_[XYZ]$)|(^[pvfm]\d+_\d$)|(^[fm][xyz]\d*$)|"
    r"(_length)|(activation)|(excitation)|(fiber)|(tendon)|(power)|(reserve)|(residual)|(_com_)|(^center_of_mass)",
    re.IGNORECASE,
)


def is_rotational_label(label: str, /) -> bool:
    """Whether an OpenSim column name is (by its name) a rotational coordinate.

    Parameters
    ----------
    label : str
        Column name, e.g. ``"hip_flexion_r"`` (True), ``"pelvis_tx"``, ``"ground_force_vx"``,
        ``"knee_angle_r_moment"`` (False).

    Returns
    -------
    bool

    Notes
    -----
    OpenSim itself decides from the model which coordinates are rotational; without a model biodyn decides from
    the name: translations (``_tx``/``_ty``/``_tz``), forces, torques, moments, points (``_px``...), velocities of
    force vectors (``_vx``...), body positions (``_X``) and muscle quantities are not angles. Pass the list of
    rotational columns explicitly (``rotational=``) when the names do not follow OpenSim's conventions.
    """
    return not _NOT_ROTATIONAL.search(label)


def select_rotational(labels: Iterable[str], rotational) -> tuple[bool, ...]:
    """Mask of rotational columns from ``rotational`` (``None`` → by name, or an iterable of labels)."""
    labels = list(labels)
    if rotational is None:
        return tuple(is_rotational_label(s) for s in labels)
    chosen = set(rotational)
    return tuple(s in chosen for s in labels)
