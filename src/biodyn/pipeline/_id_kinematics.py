"""``biodyn id`` stage 2: the model's kinematics at the analysed instants, and the feet's contact with the plates.

* :func:`choose_id_window` — markers on the built-in model: the marker set (from the labels) and the window where
  every foot is in swing or on a live plate (:mod:`biodyn.dynamics.plate_contact`, :func:`_contact_window`);
  :func:`_flag_unmeasured` records (and warns about) analysed frames with a foot on the ground on no plate;
* :func:`compute_id_kinematics` — the model's kind computes them (:attr:`~biodyn.pipeline.LoadedModel.ops`): from
  markers by biodyn's IK (:func:`_marker_kinematics`: :func:`biodyn.kinematics.ik.solve_ik` then
  :func:`~biodyn.kinematics.ik.smooth_coordinates`) or OpenSim's (:func:`_opensim_marker_ik`), or from a
  coordinates file (an ``.osim`` model: OpenSim's ID processing, :func:`_opensim_kinematics`); an
  :class:`IdKinematics` at the instants of :func:`analysis_instants` (markers).
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from biodyn._stats import median
from biodyn.errors import BiodynWarning, ConfigError
from biodyn.pipeline._id_read import IdInputs, _in_window, _read_c3d, _read_markers, analysis_window
from biodyn.pipeline._id_subject import _check_markerset, _choose_markerset
from biodyn.timeseries import TimeSeries

# Other subpackages that one branch or stage alone needs are imported in it: `biodyn id` and `biodyn run` load only
# the modules their trial uses.

if TYPE_CHECKING:  # the model kinds (biodyn.pipeline._id_models) build on these stages
    from biodyn.pipeline._id_models import LoadedModel

__all__ = [
    "IdKinematics",
    "choose_id_window",
    "analysis_instants",
    "compute_id_kinematics",
    "IK_RMS_WARN_M",
]


#: IK marker RMS error [m] above which ``biodyn id`` warns (OpenSim's IK guideline: RMS under 1-2 cm).
IK_RMS_WARN_M = 0.02
#: ``--filter`` values for an ``.osim`` model: OpenSim's ID processing with or without its low-pass.
_OSIM_FILTERS = ("butterworth", "none")


def _opensim_base(engine) -> list[int]:
    names = list(engine.coordinate_names)
    want = ["pelvis_tx", "pelvis_ty", "pelvis_tz", "pelvis_tilt", "pelvis_list", "pelvis_rotation"]
    if all(w in names for w in want):
        return [names.index(w) for w in want]
    rot = np.asarray(engine.rotational)
    first6 = list(range(6))
    return [i for i in first6 if not rot[i]] + [i for i in first6 if rot[i]]


def _opensim_kinematics(engine, path, *, cutoff_hz, time_range, angle_unit=None, couplers="model", speeds="spline"):
    """q, q̇, q̈ of an ``.osim`` model from a coordinates file, as OpenSim's InverseDynamicsTool computes them.

    The file is read by :func:`biodyn.dynamics.opensim_coordinates.read_model_coordinates` (inDegrees or
    ``angle_unit``, state-path labels, locked coordinates at their defaults, couplers), then processed by
    :func:`~biodyn.signal.opensim_processing.process_coordinates_like_opensim_id` (``cutoff_hz`` None: no padding
    or filtering). ``speeds``: ``"spline"`` — q̇ and q̈ are the first and second derivatives of the coordinate
    splines, as OpenSim's tool (a file's ``…/speed`` columns are only compared with them); ``"file"`` — q̇ is the
    file's speed columns through the same processing and q̈ their spline's derivative (every coordinate with a
    speed column; the others keep the coordinate spline's derivatives). Returns ``t, q, v, a, (sig_q, sig_v,
    sig_a), filters`` with ``filters["coordinates_file"]`` the reader's ``info``.
    """
    from biodyn.dynamics.opensim_coordinates import read_model_coordinates
    from biodyn.signal.opensim_processing import process_coordinates_like_opensim_id

    mc = read_model_coordinates(engine, path, angle_unit=angle_unit, couplers=couplers)
    raw = TimeSeries(mc.time, mc.values, labels=mc.labels)
    rot = np.asarray(engine.rotational)
    window = analysis_window(raw.time, time_range, source=path)
    pc = process_coordinates_like_opensim_id(raw.time, raw.values, labels=raw.labels, rotational=rot,
                                             in_degrees=False, cutoff_hz=cutoff_hz, time_range=None)
    keep = _in_window(pc.time, window)
    info = dict(mc.info)
    qd, qdd = pc.qd, pc.qdd
    if speeds not in ("spline", "file"):
        raise ConfigError(f"--speeds must be spline or file, found {speeds!r}")
    if speeds == "file" and not mc.speeds:
        raise ConfigError(f"--speeds file: {path} has no speed columns (/jointset/<joint>/<coordinate>/speed); use "
                          "--speeds spline (the derivatives of the coordinates, as OpenSim's InverseDynamicsTool)")
    if mc.speeds:
        ps = process_coordinates_like_opensim_id(raw.time, np.column_stack(list(mc.speeds.values())),
                                                 labels=tuple(mc.speeds), rotational=np.zeros(len(mc.speeds), bool),
                                                 in_degrees=False, cutoff_hz=cutoff_hz, time_range=None)
        cols = [mc.labels.index(c) for c in mc.speeds]
        dv = {c: float(np.max(np.abs(ps.q[keep, k] - pc.qd[keep, j]))) for k, (c, j) in enumerate(zip(mc.speeds, cols))}
        if speeds == "file":
            qd, qdd = pc.qd.copy(), pc.qdd.copy()
            qd[:, cols], qdd[:, cols] = ps.q, ps.qd
        info["speeds_in_file"] = {
            "used": speeds == "file",
            "note": ("q̇ = the file's speeds, q̈ = their spline's derivative (--speeds file)" if speeds == "file" else
                     "ID uses the derivatives of the coordinate splines, as OpenSim's InverseDynamicsTool "
                     "(--speeds file uses the file's)"),
            "max_abs_diff_from_spline_derivative": dv}
    # ISO-GUM: 1° / 1 mm resolution of the coordinates (seed 0 §2.3.1) through the same linear processing
    res = np.where(rot, np.deg2rad(1.0), 1e-3) / (2 * np.sqrt(3.0))
    n = raw.time.size
    eye = process_coordinates_like_opensim_id(raw.time, np.eye(n), labels=[str(i) for i in range(n)],
                                              rotational=np.zeros(n, bool), in_degrees=False, cutoff_hz=cutoff_hz,
                                              time_range=None)
    # the odd-reflection padding pins the derivatives at the ends: floor the end frames at the median gain
    gains = [np.sqrt(x[keep] ** 2 @ np.ones(n)) for x in (eye.q, eye.qd, eye.qdd)]
    sig_q, sig_v, sig_a = (np.maximum(g, median(g))[:, None] * res[None] for g in gains)
    filt = {"coordinates": f"OpenSim ID processing (pad, 3rd-order IIR {cutoff_hz} Hz fwd+bwd, quintic natural spline)"
            if cutoff_hz is not None else "none (quintic natural spline)", "coordinates_file": info}
    filt["window_s"] = [float(window[0]), float(window[1])]
    return pc.time[keep], pc.q[keep], qd[keep], qdd[keep], (sig_q, sig_v, sig_a), filt


def _opensim_marker_ik(lm: LoadedModel, markers, *, ik_output=None, ik_setup=None, wrenches=()):
    """OpenSim's IK tool on the loaded ``.osim`` model (:func:`biodyn.kinematics.opensim_ik.run_opensim_ik`).

    ``wrenches``: the trial's plates (lab frame), for the lab's vertical.
    """
    import tempfile

    from biodyn.kinematics.opensim_ik import run_opensim_ik

    out = Path(ik_output) if ik_output is not None else Path(tempfile.mkdtemp(prefix="biodyn_ik_")) / "ik.mot"
    return run_opensim_ik(lm.info["file"], markers, out, ik_setup=ik_setup, wrenches=wrenches)


def _marker_kinematics(lm: LoadedModel, markers, *, filter_method, cutoff_hz, rate_hz, time_range, weights,
                       prior_weight, joint_prior, smoothing=0.0, quiet=True, report=None):
    from biodyn.kinematics.ik import propagate_smoothing_uncertainty, smooth_coordinates, solve_ik

    mk = _read_markers(markers) if not isinstance(markers, TimeSeries) else markers
    mk, window = _ik_window(mk, time_range, source=markers if not isinstance(markers, TimeSeries)
                            else "the markers")
    ms = lm.markerset
    checked = _check_markerset(ms, mk, source=(mk.meta or {}).get("source", "--markers"))
    if report is not None:
        report.update(checked)
    sub = ms.subset(checked["markers_used"])
    ik = solve_ik(lm.engine, mk, sub, weights=weights, prior_weight=prior_weight, joint_prior=joint_prior,
                  quiet=quiet)
    kw = dict(method=filter_method, cutoff_hz=cutoff_hz, rate_hz=rate_hz, smoothing=smoothing)
    assert ik.coordinates is not None  # solve_ik always returns the coordinates
    kin = smooth_coordinates(lm.engine, ik.coordinates, **kw)
    sig = propagate_smoothing_uncertainty(ik.coordinates.time, ik.sigma_q, **kw)
    sel = _in_window(kin.time, window)
    filt = {"coordinates": kin.settings, "window_s": [float(window[0]), float(window[1])]}
    return (kin.time[sel], kin.q[sel], kin.v[sel], kin.a[sel], tuple(s[sel] for s in sig), filt, ik)


def _contact_window(lm: LoadedModel, markers: TimeSeries, wrenches, *, grf, R, time_range) -> dict:
    """Foot contact against the plates (:mod:`biodyn.dynamics.plate_contact`) and the default window.

    ``markers`` and ``wrenches`` are in the model axes (y up); C3D plates' corners are rotated by ``R`` the same
    way. Without ``time_range``: the window is the longest run of measured frames within the C3D's events (the
    whole trial when every frame is measured and there are no events: no window is imposed then). Returns
    ``{"window": {...}, "contact": FootContact}``.
    """
    from biodyn.dynamics.plate_contact import choose_window, detect_foot_contact

    feet: dict = {}
    for m in lm.markerset.markers:
        if m.segment.startswith(("hindfoot_", "forefoot_")) and m.name in markers.labels:
            feet.setdefault(m.segment.rsplit("_", 1)[1], []).append(m.name)
    if not feet:
        return {"window": {"chosen": "no foot markers: contact not checked"}, "contact": None}
    outlines = _plate_outlines(grf, R, len(wrenches))
    contact = detect_foot_contact(markers, feet, wrenches, up=(0.0, 1.0, 0.0), outlines=outlines)
    events = (markers.meta or {}).get("events") if isinstance(markers.meta, dict) else None
    if time_range is not None:
        win = {"t0_s": None, "t1_s": None, "chosen": "given (--t0/--t1)"}
    elif contact.measured.all() and not events:
        win = {"t0_s": None, "t1_s": None, "chosen": "the whole trial: every foot in swing or on a loaded plate in "
                                                     "every frame"}
    else:
        _, win = choose_window(contact, events=events)
    return {"window": win, "contact": contact}


def _model_foot_contact(eng, t, q, wrenches, *, grf, R) -> dict:
    """:func:`_flag_unmeasured` for coordinates on the built-in model.

    The feet's ankle, MTP and toe-tip points (forward kinematics of ``q``) stand for the foot markers of
    :mod:`biodyn.dynamics.plate_contact`.
    """
    from biodyn.dynamics.plate_contact import detect_foot_contact

    Rb, pb = eng.body_placements_batch(q)
    names = list(eng.body_names)
    spec = {sg.name: sg for sg in eng.spec.segments}
    cols, labels, feet = [], [], {}
    for side in ("r", "l"):
        hf, ff = names.index(f"hindfoot_{side}"), names.index(f"forefoot_{side}")
        toe = pb[:, ff] + Rb[:, ff] @ np.asarray(spec[f"forefoot_{side}"].distal_point)
        cols += [pb[:, hf], pb[:, ff], toe]
        labels += [f"ankle_{side}", f"mtp_{side}", f"toe_{side}"]
        feet[side] = labels[-3:]
    pts = TimeSeries(np.asarray(t, float), np.stack(cols, axis=1), labels=tuple(labels))
    outlines = _plate_outlines(grf, R, len(wrenches))
    contact = detect_foot_contact(pts, feet, wrenches, up=(0.0, 1.0, 0.0), outlines=outlines)
    win = {"t0_s": None, "t1_s": None, "chosen": "the coordinates' span (--t0/--t1 when given); feet from the "
                                                 "model's ankle, MTP and toe-tip points"}
    return _flag_unmeasured({"window": win, "contact": contact}, t)


def _plate_outlines(grf, R, n):
    """The C3D plates' corners (4, 3) rotated into the model axes, one per wrench (None: not a C3D)."""
    if not str(grf).lower().endswith(".c3d"):
        return None
    Rm = np.eye(3) if R is None else np.asarray(R)
    outlines = [np.asarray(fp.corners) @ Rm.T if np.isfinite(fp.corners).all() else None
                for fp in _read_c3d(grf).force_plates]
    return outlines if len(outlines) == n else None


def _flag_unmeasured(window: dict, t) -> dict:
    """results.json entries for the analysed frames ``t``.

    The window, and frames with a foot on the ground on no plate (a :class:`~biodyn.errors.BiodynWarning` when there are
    any).
    """
    contact = window["contact"]
    if contact is None:
        return {"window": window["window"]}
    from biodyn.dynamics.plate_contact import frame_intervals

    k = np.clip(np.searchsorted(contact.time, t), 0, contact.time.size - 1)
    k0 = np.clip(k - 1, 0, contact.time.size - 1)
    k = np.where(np.abs(contact.time[k0] - t) < np.abs(contact.time[k] - t), k0, k)  # nearest marker frame
    bad = ~contact.measured[k]
    feet = {s: int(np.count_nonzero((contact.on_ground[s] & ~contact.on_plate[s])[k])) for s in contact.on_ground}
    unseen = {s: int(np.count_nonzero(u[k])) for s, u in contact.unseen.items()}
    if bad.any():
        import warnings

        what = [f"foot {s} on the ground on no live plate {c} frames" for s, c in feet.items() if c]
        what += [f"foot {s} not visible {c} frames" for s, c in unseen.items() if c]
        warnings.warn(f"{int(bad.sum())} of {t.size} frames have a foot on the ground on no loaded plate or out of "
                      f"sight ({'; '.join(what)}; times {frame_intervals(t, bad)[:5]} s): their reactions are not "
                      "measured and their residuals include that load", BiodynWarning, stacklevel=3)
    shared = contact.shared[k] if contact.shared is not None else np.zeros(t.size, bool)
    if shared.any():
        import warnings

        warnings.warn(f"{int(shared.sum())} of {t.size} frames have both feet on one plate (times "
                      f"{frame_intervals(t, shared)[:5]} s): the plate measures their sum, its split between the "
                      "feet (and the leg moments there) is assigned, not measured", BiodynWarning, stacklevel=3)
    return {"window": window["window"],
            "contact": {"thresholds": contact.thresholds,
                        "two_feet_on_one_plate_frames": {"count": int(shared.sum()),
                                                         "intervals_s": frame_intervals(t, shared)},
                        "unmeasured_frames": {"count": int(bad.sum()), "intervals_s": frame_intervals(t, bad),
                                              "per_foot": feet, "per_foot_not_visible": unseen},
                        "frames_on_plate": {s: int(np.count_nonzero(contact.on_plate[s][k])) for s in contact.on_plate},
                        "frames_on_ground": {s: int(np.count_nonzero(contact.on_ground[s][k]))
                                             for s in contact.on_ground}}}


def choose_id_window(inputs: IdInputs, /, *, time_range=None) -> tuple[IdInputs, dict, tuple[float, float] | None]:
    """The marker set and analysis window of markers on a built-in model (before any inverse kinematics).

    The marker set is chosen from the labels when the model has none (``markerset="auto"``); without
    ``time_range`` the window is the longest run of frames, within the C3D's events, where every foot is in swing
    or on a live plate (:mod:`biodyn.dynamics.plate_contact`).

    Parameters
    ----------
    inputs : IdInputs
        From :func:`read_id_inputs`, with markers, on a built-in model.
    time_range : (2,) sequence of float or None, keyword-only
        The requested window [s] (``--t0``, ``--t1``); None: chosen from the foot contact.

    Returns
    -------
    (IdInputs, dict, tuple or None)
        The inputs with the chosen marker set, the contact record (``{"window": {...}, "contact": FootContact}``)
        and the window to analyse ``(t0, t1)`` [s] (None: the whole trial).
    """
    lm = inputs.model
    if inputs.markers is None:
        raise ConfigError("the ID window is chosen from the foot markers: give the trial's markers (--markers)")
    if lm.markerset is None:  # markerset="auto" without markers at load time: choose it now
        ms, choice = _choose_markerset("auto", inputs.markers)
        lm = replace(lm, markerset=ms.for_height(lm.info["height_m"]),
                     info=dict(lm.info, markerset=ms.name, markerset_choice=choice))
    window = _contact_window(lm, inputs.markers, inputs.wrenches, grf=inputs.grf, R=inputs.rotation,
                             time_range=time_range)
    if time_range is None and window["window"].get("t0_s") is not None:
        time_range = (window["window"]["t0_s"], window["window"]["t1_s"])
    return replace(inputs, model=lm), window, time_range


#: Margin [s] the marker IK and the coordinate filter run beyond the analysis window (cut out after smoothing).
_IK_PAD_S = 0.25


def _ik_window(markers: TimeSeries, time_range, /, *, source="the markers") -> tuple[TimeSeries, tuple]:
    """The markers the IK solves (the window padded by :data:`_IK_PAD_S`) and the analysis window [s]."""
    window = analysis_window(markers.time, time_range, source=source)
    if time_range is not None:
        markers = markers.slice_time(window[0] - _IK_PAD_S, window[1] + _IK_PAD_S)
    return markers, window


def analysis_instants(markers: TimeSeries, time_range=None, /) -> np.ndarray:
    """The instants [s] at which :func:`compute_id_kinematics` returns the kinematics of markers (N,).

    The IK solves the markers of the window padded by 0.25 s; the smoothed coordinates are evaluated on the
    uniform grid of that span at the marker rate (:func:`biodyn.kinematics.ik.smooth_coordinates`,
    ``t_0 + k / f``, f = (n − 1) / (t_{n−1} − t_0)), and the grid points within half a sample of the window kept.

    Parameters
    ----------
    markers : TimeSeries
        The marker trial.
    time_range : (2,) sequence of float or None
        The window [s] (:func:`analysis_window`).

    Returns
    -------
    (N,) ndarray
    """
    from biodyn.kinematics.ik import _output_grid

    mk, window = _ik_window(markers, time_range)
    t = _output_grid(np.asarray(mk.time, dtype=float), None, 0)
    return t[_in_window(t, window)]


@dataclass(frozen=True)
class IdKinematics:
    """Stage 2 of the 3D pipeline: the model's kinematics at the analysed instants.

    Attributes
    ----------
    inputs : IdInputs
        The stage-1 inputs (model ``info`` completed by this stage; an ``.osim`` IK may have rotated the wrenches
        into OpenSim's ground).
    time : (N,) ndarray [s]
    q : (N, nq) ndarray
        Configurations (Pinocchio: free-flyer position + quaternion xyzw; OpenSim: coordinates [rad, m]).
    v, a : (N, nv) ndarray
        Generalized velocities and accelerations.
    sigma : tuple of three (N, nv) ndarray
        Standard uncertainties of q, v, a (ISO GUM), for the optimal method's weights.
    filters : dict
        How the coordinates were obtained (results.json ``filters``).
    ik : biodyn.kinematics.ik.IKResult or None
        The marker IK on a built-in model.
    q_labels : tuple of str
        Columns of ``q``.
    base : list of int or None
        Indices of the base coordinates of an ``.osim`` model (translations first); None for a free flyer.
    """

    inputs: IdInputs
    time: np.ndarray
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    sigma: tuple
    filters: dict
    ik: Any = None
    q_labels: tuple = ()
    base: list | None = None


def compute_id_kinematics(inputs: IdInputs, /, *, filter_method: str = "butterworth", cutoff_hz: float = 6.0,
                          rate_hz: float | None = None, time_range=None, window: dict | None = None,
                          marker_weights=None, prior_weight: float = 1e-4, joint_prior=None, smoothing: float = 0.0,
                          ik_setup=None, ik_output=None, quiet: bool = True, angle_unit: str | None = None,
                          couplers: str = "model", speeds: str = "spline") -> IdKinematics:
    """Stage 2: inverse kinematics (markers) or the coordinates file's processing, at the analysed instants.

    Parameters
    ----------
    inputs : IdInputs
        From :func:`read_id_inputs` (or :func:`choose_id_window`).
    filter_method : str, keyword-only
        ``butterworth`` (``cutoff_hz``), ``bspline`` (smoothing spline, ``smoothing``), ``ssa`` or ``none``; an
        ``.osim`` model takes ``butterworth`` (OpenSim's ID processing at ``cutoff_hz``) or ``none``.
    cutoff_hz : float, keyword-only
        Low-pass cut-off of the coordinates [Hz].
    rate_hz : float or None, keyword-only
        Resampling rate of the smoothed coordinates [Hz] (None: the marker rate).
    time_range : (2,) sequence of float or None, keyword-only
        Analysis window [s]; markers on a built-in model without it: chosen by :func:`choose_id_window`.
    window : dict or None, keyword-only
        The contact record of :func:`choose_id_window` when it already ran (then ``time_range`` is its window).
    marker_weights, prior_weight, joint_prior : keyword-only
        Marker IK weights (:func:`biodyn.kinematics.ik.solve_ik`).
    smoothing : float, keyword-only
        Noise standard deviation of the ``bspline`` smoothing [rad or m].
    ik_setup, ik_output : path, keyword-only
        An ``.osim`` model with markers: OpenSim's IK set-up (task weights) and where its ``.mot`` goes.
    quiet : bool, keyword-only
        No progress output.
    angle_unit, couplers, speeds : keyword-only
        An ``.osim`` model's coordinates file (:func:`biodyn.dynamics.opensim_coordinates.read_model_coordinates`).

    Returns
    -------
    IdKinematics
    """
    return inputs.model.ops.kinematics(
        inputs, filter_method=filter_method, cutoff_hz=cutoff_hz, rate_hz=rate_hz, time_range=time_range,
        window=window, marker_weights=marker_weights, prior_weight=prior_weight, joint_prior=joint_prior,
        smoothing=smoothing, ik_setup=ik_setup, ik_output=ik_output, quiet=quiet, angle_unit=angle_unit,
        couplers=couplers, speeds=speeds)
