"""The subject of a ``biodyn id`` trial for the built-in model: stature, mass, segment lengths and marker set.

* :func:`subject_from_trial` — stature and mass from a C3D's subject parameters, else a static trial
  (:func:`estimate_height_from_static`, on the trial's stillest window, :func:`select_stillest_window`);
* :func:`trial_model_arguments` — the motion trial's markers and lab vertical for
  :func:`~biodyn.pipeline.load_model`;
* the marker-defined segment lengths and joint centres of a Plug-in Gait C3D (:func:`_marker_defined_lengths`,
  :func:`_static_joint_centres`), and the marker set chosen from the labels and checked against them
  (:func:`_choose_markerset`, :func:`_check_markerset`).
"""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from biodyn._stats import nanmedian
from biodyn.errors import BiodynError, BiodynWarning, ConfigError, MissingChannelError, UnknownMarkerError
from biodyn.kinematics.lab_frame import detect_lab_up, lab_to_model_rotation
from biodyn.models.markersets import Marker, assess_markerset, detect_markerset, load_markerset
from biodyn.models.segments18 import SEGMENT_NAMES, LegLengths
from biodyn.pipeline._id_read import _read_c3d, _read_markers, read_ground_reactions
from biodyn.timeseries import TimeSeries

if TYPE_CHECKING:  # pragma: no cover
    from biodyn.models.marker_model import SubjectMeasurements

__all__ = [
    "select_stillest_window",
    "estimate_height_from_static",
    "subject_from_trial",
    "trial_model_arguments",
]


def _check_builtin_engine(engine, /) -> None:
    if engine not in (None, "pinocchio"):
        raise ConfigError("the built-in 18seg model runs on --engine pinocchio")


def _check_subject(height_m: float | None, mass_kg: float | None, /) -> tuple[float, float]:
    if height_m is None or mass_kg is None:
        raise ConfigError("the built-in 18seg model is scaled from the subject: give --height (m) and --mass (kg)")
    return float(height_m), float(mass_kg)


def subject_from_trial(markers, grf, /, *, static=None, height_m: float | None = None,
                       mass_kg: float | None = None) -> tuple[float | None, float | None]:
    """The subject's stature and mass for the built-in model, those not given taken from the trial's files.

    A ``.c3d`` (``markers``, else ``grf``) gives its subject parameters; without a stature but with a ``static``
    trial, the stature is estimated from it (:func:`estimate_height_from_static`).

    Parameters
    ----------
    markers, grf : path or None
        The motion trial and its force file.
    static : path or None, keyword-only
    height_m, mass_kg : float or None, keyword-only
        Given values [m], [kg] (kept).

    Returns
    -------
    (float or None, float or None)
        Stature [m] and mass [kg]; None where the files do not say.
    """
    c3d = next((f for f in (markers, grf) if f is not None and str(f).lower().endswith(".c3d")), None)
    if (height_m is None or mass_kg is None) and c3d is not None:
        subj = _read_c3d(c3d).subject
        height_m = subj.height_m if height_m is None and np.isfinite(subj.height_m) else height_m
        mass_kg = subj.mass_kg if mass_kg is None and np.isfinite(subj.mass_kg) else mass_kg
    if height_m is None and static is not None:
        height_m = estimate_height_from_static(static)
    return height_m, mass_kg


def trial_model_arguments(markers, grf, /, *, external_loads=None) -> dict:
    """:func:`load_model`'s ``markers`` and ``lab_rotation`` from the motion trial (``segment_lengths = "trial"``).

    The markers (read, for the marker-defined segment lengths of a Plug-in Gait ``.c3d``) and the lab → model
    rotation of the lab vertical of the markers and the ground reactions (:func:`detect_lab_up`), which the static
    calibration applies.

    Parameters
    ----------
    markers : path or None
        The motion trial (None: a coordinates file; the vertical from the plates).
    grf : path
        The force file.
    external_loads : path or None, keyword-only
        OpenSim ExternalLoads XML of ``grf``.

    Returns
    -------
    dict
        ``{"lab_rotation": (3, 3) ndarray, "markers": TimeSeries or None}``.
    """
    mk = _read_markers(markers) if markers is not None else None
    R = lab_to_model_rotation(detect_lab_up(markers=mk, wrenches=read_ground_reactions(
        grf, external_loads=external_loads)))
    return {"lab_rotation": R, "markers": mk}


_CENTRE_PREFIX = "biodyn_jc_"  # no colon: not a Vicon subject prefix
_CENTRE_BODY = {"HJC": "thigh", "KJC": "shank", "AJC": "hindfoot"}  # each centre is that body's frame origin


def _static_joint_centres(static, markers: TimeSeries, /, *, mass_kg) -> tuple[dict | None, str]:
    """Mean marker-defined hip/knee/ankle centres [m] of the static window ``markers`` (model axes), or (None, why)."""
    if isinstance(static, TimeSeries) or Path(static).suffix.lower() != ".c3d":
        return None, "the static trial is not a C3D"
    from biodyn.models.marker_model import joint_centres  # here: only a C3D static reads it (`biodyn id` loads less)

    try:
        meas = _pig_measurements(_read_c3d(static), Path(static).name, mass_kg=mass_kg)
        jc, _ = joint_centres(markers, meas)
    except BiodynError as exc:
        return None, f"{Path(static).name}: {exc}"
    mean = {k: np.nanmean(v, axis=0) for k, v in jc.items()}
    if not all(np.isfinite(v).all() for v in mean.values()):
        return None, f"{Path(static).name}: a joint centre is never visible in the stillest 0.5 s"
    return mean, (f"{Path(static).name}: the static pose is fitted with the model's hip, knee and ankle centres "
                  "held at the marker-defined ones (mean over the stillest 0.5 s), then the markers are placed")


def _with_centre_markers(ms, /):
    """``ms`` plus a fixed virtual marker per hip/knee/ankle centre at its body's origin, dominating the static fit."""
    w = 10.0 * float(np.max(ms.calibration_weights)) if len(ms) else 1.0
    extra = tuple(Marker(f"{_CENTRE_PREFIX}{s}{j}", f"{b}_{s.lower()}", (0.0, 0.0, 0.0), weight=w, fixed=True,
                         calibration_weight=w) for s in "LR" for j, b in _CENTRE_BODY.items())
    return replace(ms, markers=ms.markers + extra)


def _with_centre_labels(markers: TimeSeries, centres: dict, /) -> TimeSeries:
    """``markers`` plus the centres (constant over the window) labelled as :func:`_with_centre_markers` names them."""
    names = [f"{s}{j}" for s in "LR" for j in _CENTRE_BODY]
    add = np.broadcast_to(np.array([centres[n] for n in names])[None], (markers.values.shape[0], len(names), 3))
    return TimeSeries(markers.time, np.concatenate([markers.values, add], axis=1),
                      labels=tuple(markers.labels) + tuple(_CENTRE_PREFIX + n for n in names), unit=markers.unit,
                      frame=markers.frame, meta=markers.meta)


def _pig_measurements(trial, name: str, /, *, mass_kg) -> SubjectMeasurements:
    """The Plug-in Gait subject measurements of a C3D's ``PROCESSING``, ``mass_kg`` for a missing ``Bodymass``."""
    from biodyn.models.marker_model import SubjectMeasurements  # here: C3D statics only (`biodyn id` loads less)

    values = dict(trial.subject.extra)
    if mass_kg is not None and not values.get("Bodymass"):
        values["Bodymass"] = float(mass_kg)
    return SubjectMeasurements.from_mapping(values, source=f"{name} PROCESSING")


def _marker_defined_lengths(source, /, *, static: bool, mass_kg: float | None = None
                            ) -> tuple[tuple[dict, float] | None, dict | None]:
    """The 18-segment model's thigh/shank lengths and hip width from a Plug-in Gait C3D's joint centres.

    ``source`` (a path, or markers whose ``meta["source"]`` is one) is a ``.c3d`` with the Plug-in Gait lower-body
    markers and the subject measurements in ``PROCESSING``: the joint centres of the marker-defined model
    (:func:`~biodyn.models.marker_model.joint_centre_lengths`) on its stillest 0.5 s (static) or whole trial give
    ``({"r": LegLengths, "l": LegLengths}, hip width [m])`` and the ``segment_lengths`` entry of the model info.
    Any other source: ``(None, None)`` for a non-C3D (nothing said, the height-scaled model as before), or
    ``(None, {"source": "height", "why": …})`` for a C3D the model cannot be built from. ``mass_kg`` stands in
    for a missing ``PROCESSING:Bodymass`` (the lengths do not depend on it).
    """
    if isinstance(source, TimeSeries):
        source = source.meta.get("source")
    if source is None or Path(source).suffix.lower() != ".c3d":
        return None, None
    from biodyn.models.marker_model import joint_centre_lengths  # here: C3D sources only (`biodyn id` loads less)

    name = Path(source).name
    try:
        trial = _read_c3d(source)
        if trial.markers is None:
            raise MissingChannelError(f"{name} holds no marker trajectories")
        meas = _pig_measurements(trial, name, mass_kg=mass_kg)
        mk = _read_markers(source)  # as the IK reads them: Vicon subject prefixes stripped
        mk = select_stillest_window(mk) if static else mk
        got = joint_centre_lengths(mk, meas)
        feet = {s: {k: got[k][s] for k in ("foot_m", "ankle_height_m") if static and np.isfinite(got[k][s])}
                for s in ("L", "R")}  # a standing trial's feet: heel → toe, ankle centre above the floor
        legs = {s.lower(): LegLengths(got["thigh_m"][s], got["shank_m"][s], **feet[s]) for s in ("L", "R")}
        if not 0.05 < got["hip_width_m"] < 0.5:
            raise ConfigError(f"hip centres {got['hip_width_m']:.3f} m apart")
    except BiodynError as exc:
        return None, {"source": "height", "why": f"{name}: no marker-defined segment lengths ({exc}); the thighs, "
                      "shanks and hip width are scaled from the height"}
    return (legs, got["hip_width_m"]), {
        "source": "marker-defined joint centres",
        "why": f"{name} ({'static trial, stillest 0.5 s' if static else 'motion trial'}) has the Plug-in Gait "
               "lower-body markers and PROCESSING measurements: thigh = ‖HJC−KJC‖, shank = ‖KJC−AJC‖ (median), de "
               "Leva's thigh and shank inertia scaled to them and the mass"
               + ("; foot = ‖HEE−TOE‖ − marker radius (Plug-in Gait's FootLength; de Leva's foot scaled to it), "
                  "ankle height = the ankle centre above the floor" if static else ""),
        "thigh_m": {s: got["thigh_m"][s] for s in ("L", "R")}, "shank_m": {s: got["shank_m"][s] for s in ("L", "R")},
        **{k: {s: feet[s][k] for s in ("L", "R")} for k in ("foot_m", "ankle_height_m")
           if all(k in feet[s] for s in ("L", "R"))},
        "hip_width_m": got["hip_width_m"], "methods": got["methods"]}


def select_stillest_window(markers: TimeSeries, /, *, duration_s: float = 0.5) -> TimeSeries:
    """The ``duration_s`` window of a static/calibration trial in which the markers move least.

    Speed = median over the visible markers of the frame-to-frame displacement; the window with the smallest mean
    speed (frames with fewer than half the markers visible excluded) is returned. Functional-calibration trials
    (hip circles, ...) then still give a standing pose.

    Parameters
    ----------
    markers : TimeSeries
        ``(N, M, 3)`` [m].
    duration_s : float, keyword-only
        Window length [s].

    Returns
    -------
    TimeSeries
        The window's frames.
    """
    X = markers.values
    n = X.shape[0]
    w = max(1, min(n, int(round(duration_s * markers.rate_hz)) if n > 1 else 1))
    if n <= w:
        return markers
    vis = np.isfinite(X).all(axis=2)
    step = np.linalg.norm(np.diff(X, axis=0), axis=2)
    with np.errstate(all="ignore"):
        speed = nanmedian(np.where(vis[1:] & vis[:-1], step, np.nan), axis=1)
    enough = vis.sum(axis=1) >= 0.5 * vis.sum(axis=1).max()
    speed = np.where(np.isfinite(speed) & enough[1:], speed, np.inf)
    score = np.convolve(speed, np.ones(w - 1 if w > 1 else 1), mode="valid")
    i0 = int(np.argmin(score))
    return TimeSeries(markers.time[i0:i0 + w], X[i0:i0 + w], labels=markers.labels, unit=markers.unit,
                      frame=markers.frame, meta=markers.meta)


def estimate_height_from_static(static, /) -> float:
    """Stature [m] from a static trial: the highest marker above the floor in the stillest 0.5 s.

    Height = highest mean marker position along the detected vertical (:func:`detect_lab_up`) above the floor —
    the lab's zero when the lowest marker is within 10 cm above it, else the lowest marker. A head-top marker sits
    ~1 cm above the vertex, so the estimate is good to ~1–2 cm when the set has head and foot markers.

    Parameters
    ----------
    static : path or TimeSeries
        The static trial (.trc/.c3d).

    Returns
    -------
    float
        Stature [m].

    Raises
    ------
    ConfigError
        The result is not a plausible adult stature (1.3–2.3 m), e.g. without head markers: pass ``--height``.
    """
    st = _read_markers(static) if not isinstance(static, TimeSeries) else static
    up = detect_lab_up(markers=st)
    st = select_stillest_window(st)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # never-visible markers: all-NaN columns
        h = np.nanmean(st.values @ up, axis=0)  # (M,) mean height of each marker
    h = h[np.isfinite(h)]
    if h.size < 3:
        raise ConfigError("cannot estimate the stature from the static trial (fewer than 3 visible markers)")
    floor = 0.0 if 0.0 <= h.min() < 0.1 else float(h.min())
    height = float(h.max() - floor)
    if not 1.3 <= height <= 2.3:
        raise ConfigError(f"the static trial's markers span {height:.2f} m vertically, not a plausible stature; "
                          "pass --height (m)")
    return height


def _usable_labels(mk: TimeSeries) -> tuple[str, ...]:
    """Labels visible (finite) in at least one frame."""
    vis = np.isfinite(mk.values).all(axis=2).any(axis=0)
    return tuple(lb for lb, v in zip(mk.labels, vis) if v)


def _choose_markerset(markerset, markers):
    """``(MarkerSet, how it was chosen)``.

    ``"auto"`` detects it from the labels of ``markers`` (path or TimeSeries), else the named/TOML set; explicit sets
    that do not fit are refused by :func:`_check_markerset`.
    """
    if markerset != "auto":
        return load_markerset(markerset), "given (--markerset)"
    mk = markers if isinstance(markers, TimeSeries) else _read_markers(markers)
    src = mk.meta.get("source", "the markers") if isinstance(mk.meta, dict) else "the markers"
    ms, fit, fits = detect_markerset(mk.labels, usable=_usable_labels(mk), segments=SEGMENT_NAMES)
    counts = ", ".join(f"{f.markerset} {len(f.matched)}{'' if f.ok else ' (does not fit)'}" for f in fits)
    return ms, f"detected from the labels of {src} (markers matched: {counts})"


def _check_markerset(ms, mk: TimeSeries, *, source="the markers") -> dict:
    """Refuse markers that do not determine every segment the set tracks; the report for results.json.

    Raises :class:`~biodyn.errors.UnknownMarkerError` naming the segments, their missing and found labels and a
    built-in set that fits the labels when there is one. Frames where a tracked segment has fewer than three
    visible points (markers + proximal joint centre) are counted per segment (gaps: the IK holds it by the joint
    prior there).
    """
    usable = _usable_labels(mk)
    fit = assess_markerset(ms, mk.labels, usable=usable, segments=SEGMENT_NAMES)
    if not fit.ok:
        try:
            alt, _, _ = detect_markerset(mk.labels, usable=usable, segments=SEGMENT_NAMES)
            fix = f"Try --markerset {alt.name} (model.markerset = {alt.name!r} in a set-up): it fits these labels"
        except UnknownMarkerError:
            fix = ("Fix: give --markerset FILE.toml (model.markerset in a set-up) mapping your labels onto a built-in "
                   f"set (base = {ms.name!r} with a [labels] table, see biodyn.models.markersets)")
        raise UnknownMarkerError(f"{source}: marker set {ms.name!r} cannot determine every segment: "
                                 f"{fit.describe_failure()}; labels in the file not in the set: {fit.extra_summary()}. "
                                 f"{fix}")
    vis = np.isfinite(mk.values).all(axis=2)
    col = {lb: i for i, lb in enumerate(mk.labels)}
    gaps = {}
    for seg, names in fit.found.items():
        if seg in fit.untracked:
            continue
        n_pts = vis[:, [col[n] for n in names]].sum(axis=1) + (0 if seg == "pelvis" else 1)
        bad = int(np.count_nonzero(n_pts < 3))
        if bad:
            gaps[seg] = bad
    if gaps:
        import warnings

        warnings.warn(f"{source}: in some frames segments have fewer than 3 visible points (held by the IK joint "
                      f"prior there): {', '.join(f'{k} {v} frames' for k, v in gaps.items())}", BiodynWarning,
                      stacklevel=3)
    return {"name": ms.name, "markers_used": list(fit.matched), "extra_labels": list(fit.extra),
            "untracked_segments": {k: v + "; kept in the neutral pose relative to its parent (IK joint prior)"
                                   for k, v in fit.untracked.items()},
            "frames_with_undetermined_segments": gaps,
            "subject_prefix": (mk.meta or {}).get("subject_prefix") if isinstance(mk.meta, dict) else None}
