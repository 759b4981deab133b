"""Gait events and cycles: foot strikes and foot offs, strides normalised to 0–100 % of the gait cycle.

Events, per side, from the first source that has them:

1. the C3D ``EVENT`` group (``left_foot_strike``, ``right_foot_off`` … as :func:`biodyn.io.c3d.read_c3d` names
   them);
2. the force plates: a foot strike where a plate's load given to that foot starts, a foot off where it ends
   (:func:`biodyn.dynamics.segment_kinetics.foot_ground_wrenches` assignment);
3. the markers, Zeni et al. (2008): along the walking direction (the pelvis' mean horizontal velocity), a foot
   strike at each maximum of ``HEE − pelvis`` (the heel furthest ahead) and a foot off at each minimum of
   ``TOE − pelvis`` (the toe furthest behind); an extremum counts when its prominence is at least 30 % of the
   signal's range and it is ``min_stride_s`` from the previous one (so one cut short by the trial's start or end,
   without a rise before or after it, is not reported).

A stride runs from one foot strike to the next of the same side; its samples are linearly interpolated onto
``n_points`` equally spaced instants (0 … 100 %); stance is the part before that side's foot off in the stride.

References
----------
Zeni, J.A., Richards, J.G., Higginson, J.S. (2008). Two simple methods for determining gait events during treadmill
    and overground walking using kinematic data. Gait Posture 27, 710–714. doi:10.1016/j.gaitpost.2007.07.007
"""
from __future__ import annotations

from dataclasses import dataclass, field
from itertools import pairwise

import numpy as np

from biodyn._stats import median
from biodyn.errors import ConfigError

__all__ = [
    "GaitEvents",
    "events_from_c3d",
    "events_from_plates",
    "gait_events",
    "normalise_strides",
    "stride_statistics",
    "zeni_events",
]

_SIDE_NAMES = {"L": "left", "R": "right"}


@dataclass(frozen=True)
class GaitEvents:
    """Foot strikes and foot offs of one side [s], and where they came from."""

    foot_strike: np.ndarray
    foot_off: np.ndarray
    source: str
    notes: list = field(default_factory=list)


def events_from_c3d(events: dict, side: str, /) -> GaitEvents | None:
    """The C3D EVENT group's foot strikes/offs of ``side`` (``"L"``/``"R"``), or None when it has no strikes."""
    name = _SIDE_NAMES[side]
    fs = np.sort(np.asarray(events.get(f"{name}_foot_strike", ()), float))
    fo = np.sort(np.asarray(events.get(f"{name}_foot_off", ()), float))
    if fs.size == 0:
        return None
    return GaitEvents(fs, fo, "c3d EVENT group")


def events_from_plates(assignment, side: str, /) -> GaitEvents | None:
    """Foot strike/off at the start/end of every plate load given to ``side``, or None.

    The loads are ``foot_ground_wrenches``'s assignment list. A load starting at the first analysed frame is not a
    strike (the foot was already down), one ending at the last is not an off.
    """
    rows = [a for a in assignment if a.get("side") == side]
    if not rows:
        return None
    starts = np.array([a["start_s"] for a in rows if not a.get("starts_at_edge")])
    ends = np.array([a["end_s"] for a in rows if not a.get("ends_at_edge")])
    return GaitEvents(np.sort(starts), np.sort(ends), "force plates")


def _extrema(x: np.ndarray, kind: str, min_gap: int) -> np.ndarray:
    from scipy.signal import find_peaks

    y = x if kind == "max" else -x
    ok = np.isfinite(y)
    if ok.sum() < 3:
        return np.zeros(0, int)
    y = np.where(ok, y, np.nanmin(y))
    peaks, _ = find_peaks(y, distance=max(1, min_gap), prominence=0.3 * (np.nanmax(y) - np.nanmin(y)))
    return peaks


def zeni_events(markers, side: str, /, *, up=(0.0, 0.0, 1.0), pelvis=("LASI", "RASI", "LPSI", "RPSI"),
                min_stride_s: float = 0.6) -> GaitEvents:
    """Zeni et al. (2008) events from ``{side}HEE``, ``{side}TOE`` and the pelvis markers (module docstring).

    Parameters
    ----------
    markers : TimeSeries
        (N, M, 3) [m], lab.
    side : {"L", "R"}
    up : (3,) array_like
        Lab vertical.
    min_stride_s : float
        Shortest time between two strikes (or two offs) of one side [s].
    """
    up = np.asarray(up, float) / np.linalg.norm(up)
    lab = [p for p in pelvis if p in markers.labels]
    for need in (f"{side}HEE", f"{side}TOE"):
        if need not in markers.labels:
            raise ConfigError(f"Zeni gait events need the marker {need}; found none (give events in the C3D)")
    if not lab:
        raise ConfigError("Zeni gait events need pelvis markers (LASI, RASI, LPSI, RPSI)")
    pel = np.nanmean(np.stack([markers.get(p) for p in lab]), axis=0)
    t = np.asarray(markers.time, float)
    v = np.gradient(pel, t, axis=0)
    v_h = np.nanmean(v - np.outer(v @ up, up), axis=0)
    if np.linalg.norm(v_h) < 0.1:
        raise ConfigError(f"the pelvis moves at {np.linalg.norm(v_h):.2f} m/s: no walking direction for Zeni events "
                          "(treadmill trials need the events in the C3D)")
    d = v_h / np.linalg.norm(v_h)
    gap = int(min_stride_s / median(np.diff(t)))
    heel = (markers.get(f"{side}HEE") - pel) @ d
    toe = (markers.get(f"{side}TOE") - pel) @ d
    return GaitEvents(t[_extrema(heel, "max", gap)], t[_extrema(toe, "min", gap)], "Zeni 2008 (markers)")


def gait_events(trial_events: dict, side: str, /, *, assignment=None, markers=None, **zeni) -> GaitEvents:
    """Events of ``side`` from the C3D, else the plates, else Zeni (module docstring)."""
    ev = events_from_c3d(trial_events or {}, side)
    if ev is not None:
        return ev
    if assignment is not None:
        ev = events_from_plates(assignment, side)
        if ev is not None and ev.foot_strike.size >= 2:
            return ev
    if markers is None:
        raise ConfigError(f"no gait events for side {side}: none in the C3D, fewer than two plate strikes, and no "
                          "markers for Zeni's method")
    return zeni_events(markers, side, **zeni)


def normalise_strides(time, values, events: GaitEvents, /, *, n_points: int = 101) -> dict:
    """Every complete stride of ``values`` on 0 … 100 % of the gait cycle.

    Parameters
    ----------
    time : (N,) array_like [s]
    values : (N, ...) array_like
    events : GaitEvents
    n_points : int
        Samples per stride (101: every 1 %).

    Returns
    -------
    dict
        ``strides`` (n_strides, n_points, ...) array; ``cycle_pct`` (n_points,); ``strike_s`` (n_strides, 2)
        start/end [s]; ``stance_pct`` (n_strides,) the foot off's place in the stride (NaN when none in it).
        Strides whose span leaves ``time`` or has NaN samples are left out.
    """
    t = np.asarray(time, float)
    v = np.asarray(values, float)
    fs = np.asarray(events.foot_strike, float)
    pct = np.linspace(0.0, 100.0, n_points)
    strides, spans, stance = [], [], []
    for a, b in pairwise(fs):
        if a < t[0] - 1e-9 or b > t[-1] + 1e-9 or b <= a:
            continue
        tt = a + (b - a) * pct / 100.0
        flat = v.reshape(len(t), -1)
        res = np.stack([np.interp(tt, t, flat[:, k], left=np.nan, right=np.nan) for k in range(flat.shape[1])],
                       axis=1).reshape((n_points,) + v.shape[1:])
        i0, i1 = np.searchsorted(t, a), np.searchsorted(t, b)
        if not np.isfinite(flat[max(i0 - 1, 0):i1 + 1]).all():
            continue
        strides.append(res)
        spans.append((a, b))
        off = [o for o in np.asarray(events.foot_off, float) if a < o < b]
        stance.append(100.0 * (off[0] - a) / (b - a) if off else np.nan)
    shape = (0, n_points) + v.shape[1:]
    return {"strides": np.array(strides) if strides else np.zeros(shape), "cycle_pct": pct,
            "strike_s": np.array(spans).reshape(-1, 2), "stance_pct": np.array(stance, float)}


def stride_statistics(strides: np.ndarray, /) -> dict:
    """Mean and SD (ddof = 1; NaN with one stride) over strides of an (n_strides, n_points, ...) array."""
    s = np.asarray(strides, float)
    if s.shape[0] == 0:
        raise ConfigError("no complete stride (foot strike to foot strike) in the analysed frames")
    sd = np.std(s, axis=0, ddof=1) if s.shape[0] > 1 else np.full(s.shape[1:], np.nan)
    return {"n_strides": int(s.shape[0]), "mean": np.mean(s, axis=0), "sd": sd}
