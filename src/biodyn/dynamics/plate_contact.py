"""Which frames of a trial have their ground reactions measured: feet on the ground, on a loaded plate, or in swing.

A foot is **on the ground** in a frame when at least one of its markers is

* low: less than ``height_tol_m`` (:data:`FOOT_HEIGHT_TOL_M`, 0.03 m) above that marker's own stance height (its
  5th-percentile height over the trial, i.e. floor + marker offset), and
* still on the ground: its horizontal speed relative to the ground is below ``speed_max_m_s``
  (:data:`FOOT_SPEED_MAX_M_S`, 0.5 m/s). The ground's velocity is the median horizontal velocity of all low marker
  samples: zero overground, the belt's on a treadmill (a stance foot on a belt moves with it).

Speeds are central differences of the marker positions [m/s]. A foot on the ground is **on a plate** when every
grounded marker of the foot lies inside the outline, widened by ``margin_m`` (:data:`PLATE_MARGIN_M`, 0.05 m), of
a plate with known corners (C3D) that carries more than ``load_min_n`` (:data:`PLATE_LOAD_MIN_N`, 20 N) vertical
force within ``onset_tol_s`` (:data:`ONSET_TOL_S`, 0.05 s) of the frame (markers see a contact a few frames before
the force rises; a plate that never loads under a foot is dead, not measuring). Without corners (a ``.mot`` per
foot or belt): a wrench carrying more than ``load_min_n`` has its centre of pressure within ``cop_radius_m``
(:data:`COP_RADIUS_M`, 0.25 m) of a grounded marker, horizontally. A frame is **measured** when every foot is in
swing or on a plate, and at least one marker of each foot is visible; a frame with a foot on the ground on no plate
has an unmeasured load (the inverse dynamics sees it as a residual of up to body weight).

:func:`choose_window` takes the longest run of measured frames within the C3D's events (first to last event; the
whole trial without events).
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

from biodyn._stats import median, nanpercentile
from biodyn.errors import ConfigError
from biodyn.signal.gaps import frame_intervals

__all__ = ["FootContact", "detect_foot_contact", "choose_window", "frame_intervals", "FOOT_HEIGHT_TOL_M",
           "FOOT_SPEED_MAX_M_S", "PLATE_LOAD_MIN_N", "PLATE_MARGIN_M", "COP_RADIUS_M", "ONSET_TOL_S",
           "MIN_WINDOW_FRAMES"]

FOOT_HEIGHT_TOL_M = 0.03
FOOT_SPEED_MAX_M_S = 0.5
PLATE_LOAD_MIN_N = 20.0
PLATE_MARGIN_M = 0.05
COP_RADIUS_M = 0.25
ONSET_TOL_S = 0.05
#: Fewest measured frames :func:`choose_window` accepts as an analysis window.
MIN_WINDOW_FRAMES = 10


@dataclass(frozen=True)
class FootContact:
    """Per frame and foot: on the ground, on a loaded plate; and whether the frame's reactions are measured.

    Attributes
    ----------
    time : (N,) ndarray [s]
    on_ground, on_plate : dict side → (N,) bool ndarray
    measured : (N,) bool ndarray
        Every foot in swing or on a loaded plate (False where none of a foot's markers is visible).
    thresholds : dict
        The values used (for results.json).
    shared : (N,) bool ndarray or None
        Both feet over one live plate (plates with corners): the reaction is measured as their sum, its split
        between the feet is not.
    unseen : dict side → (N,) bool ndarray
        No marker of the foot visible (with its speed): contact unknown, the frame is not measured.
    plate_feet : dict side → (N, P) bool ndarray
        Which plates the foot stands on: a grounded marker of the foot inside plate ``k``'s outline widened by
        the margin while the plate is live (plates without corners: within the COP radius of a loaded wrench).
    """

    time: np.ndarray
    on_ground: dict
    on_plate: dict
    measured: np.ndarray
    thresholds: dict = field(default_factory=dict)
    shared: np.ndarray | None = None
    unseen: dict = field(default_factory=dict)
    plate_feet: dict = field(default_factory=dict)

    def unmeasured_feet(self, mask=None) -> dict:
        """Side → number of frames (within ``mask``) with that foot on the ground on no plate."""
        m = np.ones(self.time.size, bool) if mask is None else np.asarray(mask, bool)
        return {s: int(np.count_nonzero(self.on_ground[s] & ~self.on_plate[s] & m)) for s in self.on_ground}


def _inside(points_h: np.ndarray, outline_h: np.ndarray, margin: float) -> np.ndarray:
    """(K,) bool: horizontal points (K, 2) inside the convex outline (4, 2) widened by ``margin``."""
    c = outline_h.mean(axis=0)
    ok = np.ones(len(points_h), bool)
    for i in range(len(outline_h)):
        a, b = outline_h[i], outline_h[(i + 1) % len(outline_h)]
        e = b - a
        n = np.array([e[1], -e[0]]) / np.linalg.norm(e)
        if n @ (c - a) > 0:
            n = -n  # outward normal
        ok &= (points_h - a) @ n <= margin
    return ok


def detect_foot_contact(markers, foot_markers: Mapping[str, Sequence[str]], wrenches: Sequence, /, *,
                        up=(0.0, 1.0, 0.0), outlines: Sequence | None = None,
                        height_tol_m: float = FOOT_HEIGHT_TOL_M, speed_max_m_s: float = FOOT_SPEED_MAX_M_S,
                        load_min_n: float = PLATE_LOAD_MIN_N, margin_m: float = PLATE_MARGIN_M,
                        cop_radius_m: float = COP_RADIUS_M, onset_tol_s: float = ONSET_TOL_S) -> FootContact:
    """Foot-on-ground and foot-on-plate per frame (module docstring).

    Parameters
    ----------
    markers : TimeSeries
        (N, M, 3) [m], in the frame of the wrenches.
    foot_markers : mapping
        Side (``"r"``, ``"l"``) → labels of that foot's markers.
    wrenches : sequence of Wrench
        Ground reactions on the subject, point = centre of pressure [m] (NaN where unloaded allowed); sampled at
        any rate (linearly interpolated to the marker times; outside their span: unloaded).
    up : (3,) array_like, keyword-only
        The vertical.
    outlines : sequence, keyword-only
        Per wrench, its plate's corners (4, 3) [m] in the same frame, or None (COP criterion).
    """
    up = np.asarray(up, float) / np.linalg.norm(up)
    t = np.asarray(markers.time, float)
    n = t.size
    if n < 3:
        raise ConfigError(f"foot contact needs at least 3 marker frames, found {n}")
    basis = np.linalg.svd(np.eye(3) - np.outer(up, up))[0][:, :2]  # horizontal axes
    low, vel_h, pos, unseen = {}, {}, {}, {}
    for side, labels in foot_markers.items():
        idx = [markers.labels.index(lb) for lb in labels if lb in markers.labels]
        if not idx:
            raise ConfigError(f"foot {side}: none of its markers {list(labels)} are in the trial")
        X = markers.values[:, idx]  # (N, K, 3)
        h = X @ up
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # a never-visible marker: all-NaN column
            h0 = nanpercentile(h, 5, axis=0)
        low[side] = h - h0 < height_tol_m
        V = np.gradient(X, t, axis=0)
        vel_h[side] = V @ basis  # (N, K, 2)
        # no marker of the foot with a position and a speed (a gap and its neighbours): contact unknown
        unseen[side] = ~(np.isfinite(X).all(axis=2) & np.isfinite(V).all(axis=2)).any(axis=1)
        pos[side] = X @ basis
    samples = np.concatenate([vel_h[s][low[s]] for s in low]) if low else np.zeros((0, 2))
    samples = samples[np.isfinite(samples).all(axis=1)]
    v_ground = median(samples, axis=0) if samples.size else np.zeros(2)
    grounded = {s: low[s] & (np.linalg.norm(vel_h[s] - v_ground, axis=2) < speed_max_m_s) for s in low}
    on_ground = {s: grounded[s].any(axis=1) for s in grounded}
    # plates loaded at the marker times, COP interpolated
    loads, cops = [], []
    for w in wrenches:
        fz = np.interp(t, w.time, np.nan_to_num(np.asarray(w.force, float) @ up), left=0.0, right=0.0)
        P = np.asarray(w.point, float) @ basis
        cop = np.column_stack([np.interp(t, w.time, P[:, i], left=np.nan, right=np.nan) for i in range(2)])
        loads.append(fz > load_min_n)
        cops.append(cop)
    outlines = list(outlines) if outlines is not None else [None] * len(wrenches)
    # over a plate: its load is measured, however small, if the plate is live (loaded within onset_tol_s)
    r = int(np.ceil(onset_tol_s / float(median(np.diff(t)))))
    near_load = [np.convolve(ld.astype(float), np.ones(2 * r + 1), mode="same") > 0 for ld in loads]
    on_plate, sides_on, plate_feet = {}, [np.zeros(n, int) for _ in wrenches], {}
    for side in grounded:
        g = grounded[side]
        covered = np.zeros(g.shape, bool)  # grounded marker over a live plate
        hit = np.zeros(n, bool)
        any_outline = False
        plate_feet[side] = np.zeros((n, len(wrenches)), bool)
        for k, (loaded, cop, outline) in enumerate(zip(loads, cops, outlines)):
            if outline is not None:
                any_outline = True
                oh = np.asarray(outline, float) @ basis
                inside = _inside(pos[side].reshape(-1, 2), oh, margin_m).reshape(g.shape) & g
                covered |= inside & near_load[k][:, None]
                plate_feet[side][:, k] = (inside & near_load[k][:, None]).any(axis=1)
                strict = _inside(pos[side].reshape(-1, 2), oh, 0.0).reshape(g.shape) & g  # no margin: shared
                sides_on[k] += (strict.any(axis=1) & near_load[k]).astype(int)
            else:
                d = np.linalg.norm(pos[side] - cop[:, None, :], axis=2)
                with np.errstate(invalid="ignore"):
                    plate_feet[side][:, k] = loaded & (g & (d < cop_radius_m)).any(axis=1)
                hit |= plate_feet[side][:, k]
        if any_outline:  # every grounded marker over a live plate (a foot half off a plate is not measured)
            hit |= g.any(axis=1) & (covered | ~g).all(axis=1)
        on_plate[side] = hit & on_ground[side]
    shared = np.zeros(n, bool)
    for c in sides_on:
        shared |= c > 1
    measured = np.ones(n, bool)
    for side in on_ground:
        measured &= (~on_ground[side] | on_plate[side]) & ~unseen[side]
    thresholds = {"foot_height_above_stance_m": height_tol_m, "foot_speed_max_m_s": speed_max_m_s,
                  "plate_load_min_N": load_min_n, "plate_margin_m": margin_m, "cop_radius_m": cop_radius_m,
                  "load_onset_tolerance_s": onset_tol_s,
                  "ground_velocity_m_s": [float(x) for x in basis @ v_ground],  # (3,), in the markers' axes
                  "rule": "foot on the ground: a foot marker within foot_height_above_stance_m of its 5th-percentile "
                          "height and slower than foot_speed_max_m_s relative to the ground; on a plate: every "
                          "grounded marker inside a plate's outline + plate_margin_m, the plate loading > "
                          "plate_load_min_N within load_onset_tolerance_s (plates without corners: within "
                          "cop_radius_m of the COP of a wrench "
                          "loading > plate_load_min_N)"}
    return FootContact(t, on_ground, on_plate, measured, thresholds, shared, unseen, plate_feet)



def choose_window(contact: FootContact, /, *, events: Mapping[str, Sequence[float]] | None = None,
                  min_frames: int = MIN_WINDOW_FRAMES) -> tuple[tuple[float, float], dict]:
    """The default analysis window: the longest run of measured frames within the events' span.

    Returns ``((t0, t1), report)``; the report says how it was chosen, the events' span and the frames left out
    (intervals [s], with the foot on the ground on no plate). Raises :class:`~biodyn.errors.ConfigError` when no
    run of ``min_frames`` measured frames exists.
    """
    t = contact.time
    ev = sorted(x for v in (events or {}).values() for x in v)
    span = (ev[0], ev[-1]) if len(ev) >= 2 and ev[-1] > ev[0] else None
    half = 0.5 * float(median(np.diff(t)))
    cand = np.ones(t.size, bool) if span is None else (t >= span[0] - half) & (t <= span[1] + half)
    if span is not None and not cand.any():
        span, cand = None, np.ones(t.size, bool)
    runs = frame_intervals(t, contact.measured & cand)
    lengths = [int(np.count_nonzero((t >= a) & (t <= b))) for a, b in runs]
    source = (f"the C3D events ({span[0]:.3f}-{span[1]:.3f} s)" if span is not None else "the whole trial (no events)")
    if not lengths or max(lengths) < min_frames:
        bad = contact.unmeasured_feet(cand)
        raise ConfigError(
            f"no {min_frames} consecutive frames of {source} have every foot in swing or on a loaded plate (frames "
            f"with a foot on the ground on no plate: {', '.join(f'{s} {c}' for s, c in bad.items())}); the ground "
            "reactions are not measured there. Give --t0/--t1 to analyse a window anyway (those frames are flagged)")
    a, b = runs[int(np.argmax(lengths))]
    inside = (t >= a) & (t <= b)
    left_out = cand & ~inside
    report = {"t0_s": a, "t1_s": b, "events_span_s": None if span is None else [float(span[0]), float(span[1])],
              "chosen": f"longest run of frames with every foot in swing or on a loaded plate, within {source}",
              "excluded_intervals_s": frame_intervals(t, left_out),
              "excluded_unmeasured_intervals_s": frame_intervals(t, left_out & ~contact.measured)}
    return (a, b), report
