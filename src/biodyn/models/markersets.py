"""Marker sets: marker → segment + local position, read from small TOML files; calibration from a static trial.

Built-in sets (``src/biodyn/data/markersets/*.toml``), on the 18-segment model (:mod:`biodyn.models.segments18`):

* ``"opensim_gait"`` — the labels of OpenSim's example gait trial (subject01_walk1 / subject01_static: R.ASIS,
  V.Sacral, R.Thigh.Upper, …, Top.Head);
* ``"plug_in_gait"`` — Vicon Plug-in Gait full body (LFHD … RTOE, with the medial KNEin/ANKin markers).

TOML format (read with :mod:`tomllib`)::

    name = "my_lab"
    model = "segments18"
    reference_height_m = 1.80          # positions are for this stature; scaled by height / reference
    [markers]
    RASI = { segment = "pelvis", position = [0.091, -0.055, 0.128] }   # [m], segment frame
    RHEE = { segment = "hindfoot_r", position = [-0.065, -0.045, 0.0], weight = 2.0, fixed = true }
    RKNE = { segment = "thigh_r", position = [0.0, -0.437, 0.05], calibration_weight = 1000.0 }

or a *mapping* onto a built-in (or another file's) set::

    name = "my_lab_pig"
    base = "plug_in_gait"              # built-in name or a path relative to this file
    [labels]                           # lab label = base marker name
    "R_ASIS" = "RASI"
    [markers]                          # optional additions / overrides, as above

Positions are in the segment frames of the model: origin at the proximal joint centre, x forward, y up, z right
in the neutral stance. ``weight`` weighs the marker in inverse kinematics; ``calibration_weight`` (default: ``weight``)
in the static-pose fit of :func:`~biodyn.models.calibration.calibrate_markerset` — anatomical landmarks (ASIS,
epicondyles, malleoli) get a high one so that they, not the generic positions of the cluster markers, set the
segment axes of the calibrated pose (OpenSim's marker placer weighs them 1000 : 1 too).
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from biodyn.errors import ConfigError, InputFileError, ShapeError, UnknownMarkerError

__all__ = [
    "Marker",
    "MarkerSet",
    "BUILTIN_MARKERSETS",
    "load_markerset",
    "read_markerset_toml",
    "write_markerset_toml",
    "format_markerset_toml",
]

BUILTIN_MARKERSETS = ("opensim_gait", "plug_in_gait")


@dataclass(frozen=True)
class Marker:
    """One skin marker rigidly attached to a segment.

    Attributes
    ----------
    name : str
        Label as in the motion file.
    segment : str
        Segment (body) name of the model.
    position : (3,) tuple
        Position in the segment frame [m].
    weight : float
        Relative weight in least-squares fits (inverse kinematics, calibration).
    fixed : bool
        Calibration leaves the position unchanged.
    calibration_weight : float or None
        Weight in the static-pose (single-frame) fit of the calibration (``None``: ``weight``).
    """

    name: str
    segment: str
    position: tuple[float, float, float]
    weight: float = 1.0
    fixed: bool = False
    calibration_weight: float | None = None


@dataclass(frozen=True)
class MarkerSet:
    """An ordered, immutable set of markers.

    Attributes
    ----------
    name : str
    markers : tuple of Marker
    model : str
        The model family the positions are for (``"segments18"``).
    reference_height_m : float or None
        Stature the positions are given for (``None``: already for the subject).
    """

    name: str
    markers: tuple[Marker, ...]
    model: str = "segments18"
    reference_height_m: float | None = None

    def __post_init__(self):
        names = [m.name for m in self.markers]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ConfigError(f"marker set {self.name!r}: duplicate marker names {dup}")

    # ---------------------------------------------------------------- access
    @property
    def names(self) -> tuple[str, ...]:
        """Marker names in set order."""
        return tuple(m.name for m in self.markers)

    @property
    def segments(self) -> tuple[str, ...]:
        """Segment of each marker."""
        return tuple(m.segment for m in self.markers)

    @property
    def positions(self) -> np.ndarray:
        """(M, 3) ndarray of local positions [m]."""
        return np.array([m.position for m in self.markers], dtype=float).reshape(-1, 3)

    @property
    def weights(self) -> np.ndarray:
        """(M,) ndarray of weights."""
        return np.array([m.weight for m in self.markers], dtype=float)

    @property
    def calibration_weights(self) -> np.ndarray:
        """(M,) ndarray of the weights of the calibration's static-pose fit (``calibration_weight`` or ``weight``)."""
        return np.array([m.weight if m.calibration_weight is None else m.calibration_weight for m in self.markers],
                        dtype=float)

    def __len__(self) -> int:
        return len(self.markers)

    def __contains__(self, name: object) -> bool:
        return name in self.names

    def marker(self, name: str, /) -> Marker:
        """The marker called ``name`` (:class:`~biodyn.errors.UnknownMarkerError` if absent)."""
        for m in self.markers:
            if m.name == name:
                return m
        raise self._unknown([name])

    def _unknown(self, unknown: Sequence[str], where: str = "") -> UnknownMarkerError:
        return UnknownMarkerError(
            f"marker set {self.name!r}{where}: unknown marker name(s) {list(unknown)}; expected names: "
            f"{list(self.names)}. Fix: rename the labels, map them with a [labels] table in a TOML marker set "
            f"(base = {self.name!r}), or pass ignore_unknown=True")

    # ---------------------------------------------------------------- derived sets
    def subset(self, names: Iterable[str], /) -> "MarkerSet":
        """The markers ``names``, in that order (UnknownMarkerError for names not in the set)."""
        names = list(names)
        unknown = [n for n in names if n not in self]
        if unknown:
            raise self._unknown(unknown)
        by = {m.name: m for m in self.markers}
        return replace(self, markers=tuple(by[n] for n in names))

    def match(self, labels: Sequence[str], /, *, ignore_unknown: bool = False,
              ignore: Iterable[str] = ()) -> tuple["MarkerSet", np.ndarray]:
        """Markers of this set in the order of a file's ``labels``.

        Parameters
        ----------
        labels : sequence of str
            Labels of the motion file (C3D POINT:LABELS, TRC header).
        ignore_unknown : bool
            Skip labels the set does not know (model outputs such as ``LKneeAngles``, unlabelled ``*12``).
        ignore : iterable of str
            Labels to skip even if known.

        Returns
        -------
        markerset : MarkerSet
            The known labels' markers, in file order.
        columns : (K,) ndarray of int
            Their indices in ``labels``.

        Examples
        --------
        >>> ms = load_markerset("plug_in_gait")
        >>> sub, cols = ms.match(["RASI", "LKneeAngles", "LASI"], ignore_unknown=True)
        >>> sub.names, cols.tolist()
        (('RASI', 'LASI'), [0, 2])
        """
        skip = set(ignore)
        unknown = [lb for lb in labels if lb not in self and lb not in skip]
        if unknown and not ignore_unknown:
            raise self._unknown(unknown, " (labels of the motion file)")
        cols = [i for i, lb in enumerate(labels) if lb in self and lb not in skip]
        return self.subset([labels[i] for i in cols]), np.array(cols, dtype=int)

    def scaled(self, factor: float, /) -> "MarkerSet":
        """All positions multiplied by ``factor`` (``reference_height_m`` too)."""
        if not (math.isfinite(factor) and factor > 0):
            raise ConfigError(f"scale factor must be positive and finite; got {factor!r}")
        ref = None if self.reference_height_m is None else self.reference_height_m * factor
        return replace(self, reference_height_m=ref, markers=tuple(
            replace(m, position=tuple(float(x) * factor for x in m.position)) for m in self.markers))

    def for_height(self, height_m: float, /) -> "MarkerSet":
        """Positions scaled to a subject of ``height_m`` (from ``reference_height_m``); ``reference_height_m=None``."""
        if not (math.isfinite(height_m) and 0.5 < height_m < 2.6):
            raise ConfigError(f"marker set {self.name!r}: height_m must be a stature in metres in (0.5, 2.6), found "
                              f"{height_m!r} (a height in cm? divide by 100)")
        if self.reference_height_m is None:
            return self
        return replace(self.scaled(height_m / self.reference_height_m), reference_height_m=None)

    def with_positions(self, positions, /, *, names: Sequence[str] | None = None) -> "MarkerSet":
        """A copy with new positions (M, 3) [m] for ``names`` (default all markers)."""
        names = list(self.names if names is None else names)
        positions = np.asarray(positions, dtype=float)
        if positions.shape != (len(names), 3) or not np.isfinite(positions).all():
            raise ShapeError(f"marker set {self.name!r}: positions must be finite with shape (M, 3)=({len(names)}, 3) "
                             f"[m, segment frames], one row per name; got shape {positions.shape}")
        new = dict(zip(names, positions))
        unknown = [n for n in names if n not in self]
        if unknown:
            raise self._unknown(unknown)
        return replace(self, markers=tuple(
            replace(m, position=tuple(float(x) for x in new[m.name])) if m.name in new else m for m in self.markers))

    def check_segments(self, segment_names: Iterable[str], /) -> None:
        """Raise ConfigError if a marker's segment is not among ``segment_names``."""
        known = set(segment_names)
        bad = sorted({m.segment for m in self.markers} - known)
        if bad:
            raise ConfigError(f"marker set {self.name!r} refers to segments {bad} not in the model; model segments:"
                              f" {sorted(known)}")


# -------------------------------------------------------------------- TOML
def _marker_from_table(name: str, t, /, *, path) -> Marker:
    if not isinstance(t, dict) or "segment" not in t or "position" not in t:
        raise InputFileError(path, f"marker {name!r} must be a table with 'segment' and 'position' (3 numbers, m);"
                                   f" found {t!r}")
    pos = t["position"]
    if not (isinstance(pos, list) and len(pos) == 3 and all(isinstance(x, (int, float)) for x in pos)):
        raise InputFileError(path, f"marker {name!r}: position must be 3 numbers [m]; found {pos!r}")
    extra = set(t) - {"segment", "position", "weight", "fixed", "calibration_weight"}
    if extra:
        raise InputFileError(path, f"marker {name!r}: unknown keys {sorted(extra)} (allowed: segment, position, "
                                   "weight, fixed, calibration_weight)")
    cw = t.get("calibration_weight")
    if cw is not None and not (isinstance(cw, (int, float)) and not isinstance(cw, bool) and math.isfinite(cw)
                               and cw > 0):
        raise InputFileError(path, f"marker {name!r}: calibration_weight must be a positive number; found {cw!r}")
    return Marker(str(name), str(t["segment"]), tuple(float(x) for x in pos), float(t.get("weight", 1.0)),
                  bool(t.get("fixed", False)), None if cw is None else float(cw))


def _builtin_path(name: str) -> Path:
    return Path(str(resources.files("biodyn") / "data" / "markersets" / f"{name}.toml"))


def read_markerset_toml(path, /) -> MarkerSet:
    """Read a marker set TOML file (full set, or a ``base`` + ``[labels]`` mapping; see the module docstring)."""
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputFileError(path, "marker set file not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputFileError(path, f"not valid TOML: {exc}") from None
    allowed = {"name", "model", "reference_height_m", "markers", "base", "labels", "description"}
    extra = set(doc) - allowed
    if extra:
        raise InputFileError(path, f"unknown top-level keys {sorted(extra)}; allowed: {sorted(allowed)}")
    markers = {k: _marker_from_table(k, v, path=path) for k, v in doc.get("markers", {}).items()}
    if "base" in doc:
        base_name = str(doc["base"])
        rel = (path.parent / base_name)
        base = read_markerset_toml(rel) if rel.suffix == ".toml" else load_markerset(base_name)
        labels = doc.get("labels", {})
        out = []
        used = set()
        for lab, bname in labels.items():
            if bname not in base:
                raise base._unknown([bname], f" (the [labels] table of {path})")
            out.append(replace(base.marker(bname), name=str(lab)))
            used.add(bname)
        out += [m for m in base.markers if m.name not in used and m.name not in markers]
        out = [markers.pop(m.name, m) for m in out] + list(markers.values())
        ref = doc.get("reference_height_m", base.reference_height_m)
        model = doc.get("model", base.model)
        name = doc.get("name", path.stem)
        return MarkerSet(str(name), tuple(out), str(model), None if ref is None else float(ref))
    if not markers:
        raise InputFileError(path, "no [markers] table and no 'base': nothing to read")
    ref = doc.get("reference_height_m")
    return MarkerSet(str(doc.get("name", path.stem)), tuple(markers.values()), str(doc.get("model", "segments18")),
                     None if ref is None else float(ref))


def load_markerset(name_or_path, /, *, height_m: float | None = None) -> MarkerSet:
    """A built-in marker set by name (:data:`BUILTIN_MARKERSETS`) or one read from a TOML file.

    Parameters
    ----------
    name_or_path : str or path
    height_m : float, optional
        Scale the positions to this stature [m] (see :meth:`MarkerSet.for_height`).

    Examples
    --------
    >>> ms = load_markerset("plug_in_gait", height_m=1.80)
    >>> ms.marker("RASI").segment
    'pelvis'
    """
    s = str(name_or_path)
    if s in BUILTIN_MARKERSETS:
        ms = read_markerset_toml(_builtin_path(s))
    elif s.endswith(".toml") or Path(s).exists():
        ms = read_markerset_toml(s)
    else:
        raise ConfigError(f"unknown marker set {s!r}: give a built-in name {list(BUILTIN_MARKERSETS)} or the path "
                          "of a .toml file")
    return ms if height_m is None else ms.for_height(height_m)


def _fmt_key(k: str) -> str:
    return k if k.replace("_", "").replace("-", "").isalnum() and k.isascii() else '"' + _esc(k) + '"'


def _esc(s: str) -> str:
    return s.replace("\\", "\\\\").replace('"', '\\"')


def _fmt_num(x: float) -> str:
    return repr(float(x))


def format_markerset_toml(ms: MarkerSet, /) -> str:
    """TOML text of ``ms`` (read back exactly by :func:`read_markerset_toml`)."""
    lines = [f'name = "{_esc(ms.name)}"', f'model = "{_esc(ms.model)}"']
    if ms.reference_height_m is not None:
        lines.append(f"reference_height_m = {_fmt_num(ms.reference_height_m)}")
    lines += ["", "[markers]"]
    for m in ms.markers:
        fields = [f'segment = "{_esc(m.segment)}"', "position = [" + ", ".join(_fmt_num(x) for x in m.position) + "]"]
        if m.weight != 1.0:
            fields.append(f"weight = {_fmt_num(m.weight)}")
        if m.fixed:
            fields.append("fixed = true")
        if m.calibration_weight is not None:
            fields.append(f"calibration_weight = {_fmt_num(m.calibration_weight)}")
        lines.append(f"{_fmt_key(m.name)} = {{ " + ", ".join(fields) + " }")
    return "\n".join(lines) + "\n"


def write_markerset_toml(path, ms: MarkerSet, /) -> Path:
    """Write ``ms`` as TOML to ``path``.

    Parameters
    ----------
    path : str or Path
    ms : MarkerSet
        Positions [m] in the segment frames, weights, fixed flags (:func:`read_markerset_toml` reads it back exactly).

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    DataNotFoundError
        The folder of ``path`` does not exist.
    """
    from biodyn.io._files import write_bytes

    return write_bytes(path, format_markerset_toml(ms).encode("utf-8"))
