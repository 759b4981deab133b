"""Marker sets: marker → segment + local position, read from small TOML files; calibration from a static trial.

Built-in sets (``src/biodyn/data/markersets/*.toml``), on the 18-segment model (:mod:`biodyn.models.segments18`):

* ``"opensim_gait"`` — the labels of OpenSim's example gait trial (subject01_walk1 / subject01_static: R.ASIS,
  V.Sacral, R.Thigh.Upper, …, Top.Head);
* ``"plug_in_gait"`` — Vicon Plug-in Gait full body (LFHD … RTOE, with the medial KNEin/ANKin markers);
* ``"plug_in_gait_lower"`` — its lower-body markers (LASI … RTOE): the upper body keeps the neutral posture
  relative to the pelvis.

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
    segments = ["pelvis", "thigh_r"]   # optional: keep only the base markers on these segments
    [labels]                           # lab label = base marker name
    "R_ASIS" = "RASI"
    [markers]                          # optional additions / overrides, as above

An optional ``[landmarks]`` table names, for a joint centre, the labels that must all be present for the set to
place it (a trial without them is refused by :func:`assess_markerset`, as Vicon's Plug-in Gait refuses a pelvis
without both ASIS markers)::

    [landmarks]
    hip = ["LASI", "RASI"]
    knee_r = ["RKNE"]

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
from functools import cached_property
from pathlib import Path
from typing import Iterable, Sequence, cast

import numpy as np

from biodyn.errors import ConfigError, InputFileError, ShapeError, UnknownMarkerError
from biodyn.io._files import write_bytes

__all__ = [
    "Marker",
    "MarkerSet",
    "BUILTIN_MARKERSETS",
    "load_markerset",
    "read_markerset_toml",
    "write_markerset_toml",
    "format_markerset_toml",
    "MarkerSetFit",
    "assess_markerset",
    "detect_markerset",
    "strip_subject_prefix",
    "MIN_TRIANGLE_WIDTH_M",
]

BUILTIN_MARKERSETS = ("opensim_gait", "plug_in_gait", "plug_in_gait_lower")
#: Smallest width [m] (second singular value of the centred points / sqrt(n)) of the points that fix a segment's
#: orientation: below it the points are taken as collinear (rotation about their line undetermined).
MIN_TRIANGLE_WIDTH_M = 0.005


def _xyz(values) -> tuple[float, float, float]:
    """The position tuple a :class:`Marker` holds (its length is checked where it is read)."""
    return cast("tuple[float, float, float]", tuple(values))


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
    landmarks : tuple of (str, tuple of str)
        Joint centre → the labels that must all be present to place it (the TOML ``[landmarks]`` table).
    """

    name: str
    markers: tuple[Marker, ...]
    model: str = "segments18"
    reference_height_m: float | None = None
    landmarks: tuple[tuple[str, tuple[str, ...]], ...] = ()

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
        try:
            return name in self._name_set
        except TypeError:  # an unhashable name is no marker's
            return False

    @cached_property
    def _name_set(self) -> frozenset[str]:
        """The marker names as a set (built on first use: ``in`` is asked once per label of a trial)."""
        return frozenset(m.name for m in self.markers)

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
            replace(m, position=_xyz(float(x) * factor for x in m.position)) for m in self.markers))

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
            replace(m, position=_xyz(float(x) for x in new[m.name])) if m.name in new else m for m in self.markers))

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
    return Marker(str(name), str(t["segment"]), _xyz(float(x) for x in pos), float(t.get("weight", 1.0)),
                  bool(t.get("fixed", False)), None if cw is None else float(cw))


def _builtin_path(name: str) -> Path:
    # the package folder of biodyn (what importlib.resources.files("biodyn") gives, without loading its zip readers)
    return Path(__file__).parent.parent / "data" / "markersets" / f"{name}.toml"


#: The parsed built-in marker set files (package data), read once per process: :func:`detect_markerset` reads
#: ``plug_in_gait`` as a candidate and as the base of ``plug_in_gait_lower``. Only read, never changed.
_BUILTIN_DOCS: dict[str, dict] = {}


def _read_doc(path: Path, /) -> dict:
    """The TOML document of ``path``, parsed once per process for the built-in files (:func:`_builtin_path`)."""
    builtin = path.parent == _builtin_path("").parent and path.stem in BUILTIN_MARKERSETS
    doc = _BUILTIN_DOCS.get(path.stem) if builtin else None
    if doc is None:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
        if builtin:
            _BUILTIN_DOCS[path.stem] = doc
    return doc


def read_markerset_toml(path, /) -> MarkerSet:
    """Read a marker set TOML file (full set, or a ``base`` + ``[labels]`` mapping; see the module docstring)."""
    path = Path(path)
    try:
        doc = _read_doc(path)
    except FileNotFoundError:
        raise InputFileError(path, "marker set file not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputFileError(path, f"not valid TOML: {exc}") from None
    allowed = {"name", "model", "reference_height_m", "markers", "base", "labels", "description", "landmarks",
               "segments"}
    extra = set(doc) - allowed
    if extra:
        raise InputFileError(path, f"unknown top-level keys {sorted(extra)}; allowed: {sorted(allowed)}")
    markers = {k: _marker_from_table(k, v, path=path) for k, v in doc.get("markers", {}).items()}
    landmarks = _landmarks_from_table(doc.get("landmarks", {}), path=path)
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
        keep = doc.get("segments")
        if keep is not None:  # a sub-set of the base: only the markers on these segments
            if not (isinstance(keep, list) and all(isinstance(x, str) for x in keep)):
                raise InputFileError(path, f"'segments' must be a list of segment names; found {keep!r}")
            out = [m for m in out if m.segment in keep]
        ref = doc.get("reference_height_m", base.reference_height_m)
        model = doc.get("model", base.model)
        name = doc.get("name", path.stem)
        rename = {bname: str(lab) for lab, bname in labels.items()}
        base_lm = tuple((j, tuple(rename.get(n, n) for n in names)) for j, names in base.landmarks)
        lm = dict(base_lm, **dict(landmarks)) if "landmarks" in doc else dict(base_lm)
        kept = {m.name for m in out}
        lm = {j: names for j, names in lm.items() if set(names) <= kept or j in dict(landmarks)}
        return MarkerSet(str(name), tuple(out), str(model), None if ref is None else float(ref),
                         _checked_landmarks(tuple(lm.items()), [m.name for m in out], path))
    if not markers:
        raise InputFileError(path, "no [markers] table and no 'base': nothing to read")
    ref = doc.get("reference_height_m")
    return MarkerSet(str(doc.get("name", path.stem)), tuple(markers.values()), str(doc.get("model", "segments18")),
                     None if ref is None else float(ref), _checked_landmarks(landmarks, list(markers), path))


def _landmarks_from_table(t, /, *, path) -> tuple[tuple[str, tuple[str, ...]], ...]:
    if not isinstance(t, dict) or not all(isinstance(v, list) and v and all(isinstance(x, str) for x in v)
                                          for v in t.values()):
        raise InputFileError(path, f"[landmarks] must map a joint centre to a non-empty list of marker labels, "
                                   f"e.g. knee_r = [\"RKNE\"]; found {t!r}")
    return tuple((str(k), tuple(v)) for k, v in t.items())


def _checked_landmarks(landmarks, names, path):
    unknown = sorted({n for _, labels in landmarks for n in labels} - set(names))
    if unknown:
        raise InputFileError(path, f"[landmarks] names markers {unknown} that the set does not have")
    return tuple(landmarks)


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
    if ms.landmarks:
        lines += ["", "[landmarks]"]
        lines += [f"{_fmt_key(j)} = [" + ", ".join(f'"{_esc(n)}"' for n in names) + "]" for j, names in ms.landmarks]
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
    return write_bytes(path, format_markerset_toml(ms).encode("utf-8"))


# -------------------------------------------------------------------- which set fits a trial
def strip_subject_prefix(labels: Sequence[str], /) -> tuple[tuple[str, ...], str | None]:
    """Labels without the Vicon subject prefix (``"Subject:LASI"`` → ``"LASI"``), and the prefix.

    Vicon Nexus writes ``<subject>:<marker>`` into POINT:LABELS (SUBJECTS:LABEL_PREFIXES) and matches the part after
    the colon to the subject's labelling skeleton; biodyn does the same. Labels without a colon are kept. Raises
    :class:`~biodyn.errors.ConfigError` when the labels carry several subjects' prefixes (one subject per run).
    """
    prefixes = sorted({lb.split(":", 1)[0] for lb in labels if ":" in lb})
    if not prefixes:
        return tuple(labels), None
    if len(prefixes) > 1:
        shown = ", ".join(p + ":" for p in prefixes)
        raise ConfigError(f"the markers belong to several subjects (label prefixes {shown}): biodyn analyses one "
                          "subject per run; export one subject's markers")
    out = tuple(lb.split(":", 1)[1] if ":" in lb else lb for lb in labels)
    dup = sorted({lb for lb in out if out.count(lb) > 1})
    if dup:
        raise ConfigError(f"labels {dup} occur with and without the subject prefix {prefixes[0]}:; rename one of them")
    return out, prefixes[0]


@dataclass(frozen=True)
class MarkerSetFit:
    """How far a trial's labels determine the segments of a marker set (:func:`assess_markerset`).

    Attributes
    ----------
    markerset : str
        Name of the set.
    ok : bool
        Every segment the set tracks is determined and every landmark present.
    matched : tuple of str
        Set markers found (usable) in the trial.
    extra : tuple of str
        Trial labels the set does not know (model outputs, unlabelled points, other markers).
    missing : dict
        Segment (or ``"landmark <joint>"``) → set labels absent or never visible there.
    found : dict
        Segment → its set labels that are usable in the trial.
    untracked : dict
        Segment → why the set itself does not fix it (no / too few markers): such segments keep the neutral pose
        relative to their parent (the IK joint prior).
    """

    markerset: str
    ok: bool
    matched: tuple[str, ...]
    extra: tuple[str, ...]
    missing: dict
    found: dict
    untracked: dict

    def extra_summary(self, *, max_items: int = 25) -> str:
        """The extra labels, the first ``max_items`` of them (``"none"`` when there are none)."""
        more = len(self.extra) - max_items
        return ", ".join(self.extra[:max_items]) + (f" … and {more} more" if more > 0 else "") or "none"

    def describe_failure(self, *, max_items: int = 8) -> str:
        """One sentence: each undetermined segment with its missing and found labels (the first ``max_items``)."""
        parts = []
        for seg, miss in self.missing.items():
            if seg.startswith("landmark "):
                parts.append(f"joint centre {seg[9:]} needs {', '.join(miss)} (missing)")
            else:
                got = self.found.get(seg, ())
                parts.append(f"segment {seg} missing {', '.join(miss)} (found {', '.join(got) if got else 'none'})")
        more = len(parts) - max_items
        return "; ".join(parts[:max_items]) + (f"; … and {more} more" if more > 0 else "")


def _width(points: np.ndarray) -> float:
    if len(points) < 3:
        return 0.0
    s = np.linalg.svd(points - points.mean(axis=0), compute_uv=False)
    return float(s[1] / math.sqrt(len(points)))


def assess_markerset(ms: MarkerSet, labels: Sequence[str], /, *, usable: Sequence[str] | None = None,
                     root: str = "pelvis", segments: Sequence[str] = ()) -> MarkerSetFit:
    """Which segments of ``ms`` the trial's markers determine, counting what the inverse kinematics needs.

    A segment's orientation is fixed by three non-collinear points (width ≥ :data:`MIN_TRIANGLE_WIDTH_M`, from the
    set's local positions): its usable markers, plus, for every segment but ``root``, its proximal joint centre
    (a spherical joint: the centre is placed by the parent). The set *tracks* a segment when all of its markers
    would fix it; a tracked segment the trial does not fix, or a ``[landmarks]`` joint centre with a label absent,
    makes ``ok`` False.

    Parameters
    ----------
    ms : MarkerSet
    labels : sequence of str
        Labels of the trial (subject prefix already removed, :func:`strip_subject_prefix`).
    usable : sequence of str, keyword-only
        The labels visible in at least one frame (default: all ``labels``).
    root : str, keyword-only
        The floating-base segment (no joint centre from a parent).
    segments : sequence of str, keyword-only
        All segments of the model: those the set does not track are reported in ``untracked``.
    """
    have = set(labels if usable is None else usable) & set(labels)
    by_seg: dict[str, list[Marker]] = {}
    for m in ms.markers:
        by_seg.setdefault(m.segment, []).append(m)
    missing, found, untracked = {}, {}, {}

    def points(ms_: list, seg: str) -> np.ndarray:
        p = [m.position for m in ms_] + ([] if seg == root else [(0.0, 0.0, 0.0)])
        return np.array(p, float).reshape(-1, 3)

    for seg, mks in by_seg.items():
        use = [m for m in mks if m.name in have]
        found[seg] = tuple(m.name for m in use)
        if _width(points(mks, seg)) < MIN_TRIANGLE_WIDTH_M:
            untracked[seg] = f"{len(mks)} marker{'s' if len(mks) != 1 else ''} in set {ms.name!r}: not enough to fix it"
            continue
        if _width(points(use, seg)) < MIN_TRIANGLE_WIDTH_M:
            missing[seg] = tuple(m.name for m in mks if m.name not in have)
    for seg in segments:
        if seg not in by_seg:
            untracked[seg] = f"no markers in set {ms.name!r}"
    for joint, names in ms.landmarks:
        absent = tuple(n for n in names if n not in have)
        if absent:
            missing[f"landmark {joint}"] = absent
    matched = tuple(n for n in ms.names if n in have)
    extra = tuple(lb for lb in labels if lb not in ms)
    return MarkerSetFit(ms.name, not missing, matched, extra, missing, found, untracked)


def detect_markerset(labels: Sequence[str], /, *, usable: Sequence[str] | None = None,
                     candidates: Sequence[str] = BUILTIN_MARKERSETS, root: str = "pelvis",
                     segments: Sequence[str] = ()) -> tuple[MarkerSet, MarkerSetFit, tuple[MarkerSetFit, ...]]:
    """The marker set whose segments a trial's labels determine (:func:`assess_markerset`).

    Among the ``candidates`` (built-in names or TOML paths) that fit (``ok``), the one with the most matched
    markers (ties: fewer untracked segments, then candidate order). Returns ``(set, its fit, all fits)``. Raises
    :class:`~biodyn.errors.UnknownMarkerError` when none fits, naming for the closest set the segments, their
    missing and found labels, the trial's other labels and the fix.
    """
    sets = [load_markerset(c) for c in candidates]
    fits = tuple(assess_markerset(s, labels, usable=usable, root=root, segments=segments) for s in sets)
    good = [k for k, f in enumerate(fits) if f.ok]
    if good:
        k = max(good, key=lambda i: (len(fits[i].matched), -len(fits[i].untracked), -i))
        return sets[k], fits[k], fits
    k = max(range(len(fits)), key=lambda i: (len(fits[i].matched), -len(fits[i].missing), -i))
    best = fits[k]
    shown = best.extra_summary()
    if not best.matched:
        raise UnknownMarkerError(
            f"none of the labels of the marker sets {[s.name for s in sets]} are in the trial (its labels: {shown}). "
            f"Fix: give --markerset FILE.toml mapping your labels onto a built-in set (base = 'plug_in_gait' with a "
            f"[labels] table, see biodyn.models.markersets)")
    raise UnknownMarkerError(
        f"no marker set of {[s.name for s in sets]} determines every segment from the trial's labels; closest "
        f"{best.markerset!r} ({len(best.matched)} of {len(sets[k])} markers): {best.describe_failure()}; other labels "
        f"in the trial: {shown}. Fix: give --markerset FILE.toml mapping your labels onto a built-in set "
        f"(base = {best.markerset!r} with a [labels] table, see biodyn.models.markersets)")
