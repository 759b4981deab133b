"""``biodyn id`` stage 1: the trial's files, read once per run, in the model's axes; the analysis window.

* :func:`read_ground_reactions` — a ``.mot`` GRF with an ExternalLoads XML (OpenSim), a ``.mot`` with OpenSim's
  ``ground_force_v/p`` / ``ground_torque_`` columns, or a C3D's force platforms: labelled wrenches at the COP in
  ground; :func:`resample_wrenches` brings them onto the kinematic instants, :func:`wrenches_to_plates` turns them
  into plates for the automatic foot assignment.
* :func:`read_id_inputs` — the ground reactions and the markers turned into the model's axes (y up) by the model's
  kind (:attr:`~biodyn.pipeline.LoadedModel.ops`; the lab vertical of
  :func:`~biodyn.kinematics.lab_frame.detect_lab_up`), as an :class:`IdInputs`.
* :func:`analysis_window` — the window [s] of a recording (``--t0``/``--t1`` checked against it).

Within :func:`_reading_each_file_once` (a ``biodyn id`` run) each input file is read once (:func:`_read_once`).
"""
from __future__ import annotations

import copy
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Iterator, Sequence

import numpy as np

import biodyn.io as _io
from biodyn._stats import median
from biodyn.errors import BiodynWarning, ConfigError, MissingChannelError
from biodyn.kinematics.lab_frame import (
    detect_lab_up,
    lab_to_model_rotation,
    orient_reactions_upward,
    rotate_markers,
    rotate_wrenches,
)
from biodyn.kinematics.lab_frame import read_markers as _read_markers_file
from biodyn.timeseries import TimeSeries
from biodyn.trial import ForcePlate, Wrench

# Other subpackages that one branch or stage alone needs are imported in it: `biodyn id` and `biodyn run` load only
# the modules their trial uses.

if TYPE_CHECKING:  # the model kinds (biodyn.pipeline._id_models) build on these stages
    from biodyn.pipeline._id_models import LoadedModel

__all__ = [
    "read_ground_reactions",
    "lab_to_model_rotation",
    "detect_lab_up",
    "orient_reactions_upward",
    "rotate_markers",
    "rotate_wrenches",
    "resample_wrenches",
    "analysis_window",
    "wrenches_to_plates",
    "IdInputs",
    "read_id_inputs",
]


#: The files read so far by the :func:`run_id` call of this context (:func:`_reading_each_file_once`); None outside.
_READ: ContextVar[dict | None] = ContextVar("biodyn_id_files_read", default=None)


@contextmanager
def _reading_each_file_once() -> Iterator[None]:
    """Within the block (or the decorated call), :func:`_read_once` reads each input file once.

    ``biodyn id`` reads the markers and the ground reactions both to find the lab's vertical and as the inputs of
    the stages.
    """
    token = _READ.set({})
    try:
        yield
    finally:
        _READ.reset(token)


def _read_once(what: str, read: Callable[[], Any], *paths) -> Any:
    """``read()``, or (inside :func:`_reading_each_file_once`) a deep copy of what it returned for the same files.

    The files are named by ``paths`` (None entries ignored), each keyed by its resolved path, size and modification
    time; every caller gets its own copy, so a caller changing what it got cannot change another's input.
    """
    done = _READ.get()
    if done is None:
        return read()
    try:
        key = (what,) + tuple((str(Path(f).resolve()), Path(f).stat().st_size, Path(f).stat().st_mtime_ns)
                              for f in paths if f is not None)
    except OSError:  # a missing file: the reader's own error
        return read()
    if key not in done:
        done[key] = read()
    return copy.deepcopy(done[key])


def _read_markers(path, /) -> TimeSeries:
    """:func:`biodyn.kinematics.lab_frame.read_markers` (once per file in a :func:`run_id` call)."""
    return _read_once("markers", lambda: _read_markers_file(path), path)


def _read_c3d(path):
    return _read_once("c3d", lambda: _io.read_c3d(path), path)  # ezc3d, imported by the reader


def read_ground_reactions(path, /, *, external_loads=None) -> tuple[Wrench, ...]:
    """Ground reactions as wrenches in ground (force [N], moment [N·m] about ``point`` [m]).

    Parameters
    ----------
    path : path
        ``.mot``/``.sto`` (OpenSim GRF) or ``.c3d`` (force platforms: force and free moment at the COP).
    external_loads : path, keyword-only
        OpenSim ExternalLoads XML for a ``.mot`` (gives ``applied_to``). Without it the ``<prefix>ground_force_v``,
        ``_p`` and ``<prefix>ground_torque_`` column triples are found by name and left unassigned.
    """
    return _read_once("ground reactions", lambda: _read_ground_reactions(path, external_loads=external_loads), path,
                      external_loads)


def _read_ground_reactions(path, /, *, external_loads=None) -> tuple[Wrench, ...]:
    p = Path(path)
    if p.suffix.lower() == ".c3d":
        trial = _read_c3d(p)
        return tuple(fp.as_wrench() for fp in trial.force_plates)
    if external_loads is not None:
        return _io.build_external_wrenches(_io.read_external_loads(external_loads), data=p)
    table = _io.read_mot(p, rotational=())
    prefixes = sorted({lab[: -len("ground_force_vx")] for lab in table.labels if lab.endswith("ground_force_vx")})
    if not prefixes:
        raise MissingChannelError(f"{p}: no '<prefix>ground_force_vx' columns; give --external-loads XML")
    out = []
    for pre in prefixes:
        cols = {k: [f"{pre}{k}{c}" for c in "xyz"] for k in ("ground_force_v", "ground_force_p", "ground_torque_")}
        got = {k: np.column_stack([table.get(c) for c in v]) if all(c in table.labels for c in v) else
               np.zeros((table.n_samples, 3)) for k, v in cols.items()}
        out.append(Wrench(table.time, got["ground_force_v"], got["ground_torque_"], got["ground_force_p"],
                          name=f"{pre}ground_force"))
    return tuple(out)


def resample_wrenches(wrenches: Sequence[Wrench], time, /, *, cutoff_hz: float | None = None,
                      source="the ground reactions") -> tuple[Wrench, ...]:
    """Wrenches at the kinematic ``time``, optionally low-passed.

    Interpolated by natural cubic splines, as OpenSim's ``ExternalForce``.

    A point with NaN samples (a C3D plate's COP where unloaded) is interpolated linearly and stays NaN next to them.
    The wrenches must cover ``time``: a kinematic sample within half a kinematic sample of a wrench's first or
    last sample counts as inside and takes the value at that end (e.g. OpenSim's resampled first frame at
    −4.1e-7 s against a force file starting at 0); beyond that, :class:`~biodyn.errors.ConfigError` names the
    spans and the ``--t0``/``--t1`` that fit both.

    Parameters
    ----------
    wrenches : sequence of Wrench
    time : (N,) ndarray [s]
    cutoff_hz : float, keyword-only
        Zero-lag Butterworth (4th order, net cut-off) of force and moment before resampling; the point is not filtered.
    source : str or path, keyword-only
        The force file, for messages.
    """
    from biodyn.signal import filter_butterworth
    from biodyn.signal.opensim_processing import fit_natural_spline

    t = np.asarray(time, float)
    half = _half_sample(t) + 1e-9
    out = []
    for w in wrenches:
        if t.min() < w.time[0] - half or t.max() > w.time[-1] + half:
            lo, hi = max(t.min(), w.time[0]), min(t.max(), w.time[-1])
            fix = (f"pass --t0 {lo:.4f} --t1 {hi:.4f} (time_range=({lo:.4f}, {hi:.4f}) in Python)" if lo < hi
                   else "give a force file recorded with the motion")
            raise ConfigError(f"{source}: {w.name or 'a wrench'} covers [{w.time[0]:.4f}, {w.time[-1]:.4f}] s but "
                              f"the kinematics window is [{t.min():.4f}, {t.max():.4f}] s; {fix}")
    for w in wrenches:
        te = np.clip(t, w.time[0], w.time[-1])  # evaluation times: within half a sample of an end -> that end
        F, M, P = (np.nan_to_num(x) for x in (w.force, w.moment, w.point))
        if cutoff_hz is not None:
            fs = (w.time.size - 1) / (w.time[-1] - w.time[0])
            F = filter_butterworth(F, cutoff_hz=cutoff_hz, fs_hz=fs)
            M = filter_butterworth(M, cutoff_hz=cutoff_hz, fs_hz=fs)
        vals = [fit_natural_spline(w.time, X, degree=3)(te) for X in (F, M)]
        if np.all(np.isfinite(w.point)):
            pt = fit_natural_spline(w.time, P, degree=3)(te)
        else:  # C3D plates: COP undefined (NaN) when unloaded -> linear, NaN where a neighbour is NaN
            pt = np.column_stack([np.interp(te, w.time, w.point[:, i]) for i in range(3)])
        out.append(replace(w, time=t, force=vals[0], moment=vals[1], point=pt))
    return tuple(out)


def wrenches_to_plates(wrenches: Sequence[Wrench], /) -> tuple[ForcePlate, ...]:
    """Ground-frame wrenches at the COP as :class:`~biodyn.trial.ForcePlate` (for automatic foot assignment)."""
    out = []
    for w in wrenches:
        if w.expressed_in != "ground" or w.point_expressed_in != "ground":
            raise ConfigError(f"wrench {w.name}: automatic assignment needs force and point in ground")
        out.append(ForcePlate(w.name, w.time, w.force, w.moment + np.cross(w.point, w.force), w.point, w.moment))
    return tuple(out)


def _half_sample(t) -> float:
    """Half the median sample interval of ``t`` [s] (0 for a single sample)."""
    t = np.asarray(t, float)
    return 0.5 * float(median(np.diff(t))) if t.size > 1 else 0.0


def _in_window(t, time_range):
    """Samples within ``time_range`` widened by half a sample (sample times printed to ms are not exact)."""
    half = _half_sample(t)
    return (t >= time_range[0] - half) & (t <= time_range[1] + half)


def analysis_window(time, time_range=None, /, *, source="the kinematics") -> tuple[float, float]:
    """The analysis window [s] of a recording sampled at ``time``, before any padding or filtering.

    Default (``time_range`` None, or infinite bounds): the recording's own span ``[time[0], time[-1]]``. A bound
    outside the recording by more than half a sample is clipped to it with a
    :class:`~biodyn.errors.BiodynWarning` that names the option (``--t0``/``--t1``). A window holding no sample
    (within half a sample of its bounds) raises :class:`~biodyn.errors.ConfigError` naming the recording's span.

    Parameters
    ----------
    time : (N,) array_like
        Sample times [s] of the coordinates or markers, as read from the file.
    time_range : (2,) sequence of float or None
        Requested window [s] (``--t0``, ``--t1``).
    source : str or path, keyword-only
        The file, for messages.

    Returns
    -------
    (float, float)
        ``(t0, t1)`` [s], inside the recording.
    """
    import warnings

    t = np.asarray(time, float)
    span = (float(t[0]), float(t[-1]))
    if time_range is None:
        return span
    lo, hi = (float(x) for x in time_range)
    half = _half_sample(t)
    if lo > hi:
        raise ConfigError(f"--t0 {lo:g} s is after --t1 {hi:g} s: give --t0 < --t1")
    outside = [f"{opt} {val:g} s" for opt, val, bad in (("--t0", lo, np.isfinite(lo) and lo < span[0] - half),
                                                          ("--t1", hi, np.isfinite(hi) and hi > span[1] + half)) if bad]
    if outside:
        warnings.warn(f"{source}: {' and '.join(outside)} outside the recording [{span[0]:.4f}, {span[1]:.4f}] s; "
                      "the window is clipped to it", BiodynWarning, stacklevel=2)
    window = (max(lo, span[0]), min(hi, span[1]))
    if not np.any((t >= window[0] - half) & (t <= window[1] + half)):
        raise ConfigError(f"{source}: no sample in the window --t0 {lo:g} --t1 {hi:g} s; the recording spans "
                          f"[{span[0]:.4f}, {span[1]:.4f}] s: choose --t0/--t1 inside it")
    return window


@dataclass(frozen=True)
class IdInputs:
    """Stage 1 of the 3D pipeline: the model and the measured trial, in the model's axes.

    Attributes
    ----------
    model : LoadedModel
        The model (its ``info`` grows with the later stages' records).
    markers : TimeSeries or None
        ``(N, M, 3)`` [m], rotated into the model's axes (y up) for a built-in model; OpenSim data as in the file.
    coordinates : path or None
        A coordinates file (``--coordinates``) instead of markers.
    wrenches : tuple of biodyn.trial.Wrench
        The ground reactions at the force file's rate, labelled (``applied_to``, ``expressed_in``, ``point``), in
        the model's axes, oriented so that their summed vertical force pushes up.
    grf : path or None
        The force file (C3D plates' corners are read from it again for contact detection).
    rotation : (3, 3) ndarray or None
        Lab → model axes applied to markers and wrenches (None: none).
    negated : bool
        The file's reactions were negated to push up (:func:`orient_reactions_upward`).
    """

    model: LoadedModel
    markers: TimeSeries | None = None
    coordinates: Any = None
    wrenches: tuple = ()
    grf: Any = None
    rotation: np.ndarray | None = None
    negated: bool = False


def read_id_inputs(lm: LoadedModel, /, *, grf, markers=None, coordinates=None, external_loads=None,
                   lab_up="auto") -> IdInputs:
    """Read the ground reactions (and markers) of a trial and turn them into the model's axes.

    Parameters
    ----------
    lm : LoadedModel
        From :func:`load_model`.
    grf : path or None, keyword-only
        Ground reactions (:func:`read_ground_reactions`); None: no external loads (a
        :class:`~biodyn.errors.BiodynWarning` says so).
    markers : path or TimeSeries, keyword-only
        Marker trial (.trc/.c3d); exactly one of ``markers`` and ``coordinates``.
    coordinates : path, keyword-only
        Coordinates file (OpenSim .mot/.sto, or a built-in model's ``kinematics_q.sto``).
    external_loads : path, keyword-only
        OpenSim ExternalLoads XML naming the bodies the ``grf`` columns act on.
    lab_up : (3,) array_like, (3, 3) array_like or "auto", keyword-only
        The lab's vertical (``"auto"``: from the markers, else the ground reactions, :func:`detect_lab_up`); used
        for a built-in model only (OpenSim data are taken in the model's ground).

    Returns
    -------
    IdInputs
    """
    if (markers is None) == (coordinates is None):
        raise ConfigError("give exactly one of --markers FILE or --coordinates FILE")
    if grf is None:
        import warnings

        warnings.warn("no ground reactions (--grf not given): the ID has no external loads, so the pelvis residuals "
                      "carry the whole ground reaction; give --grf FORCES.mot|.c3d (with --external-loads LOADS.xml "
                      "when an OpenSim setup's external_loads_file is Unassigned)", BiodynWarning, stacklevel=3)
        raw: tuple[Wrench, ...] = ()
    else:
        raw = read_ground_reactions(grf, external_loads=external_loads)
    markers, raw, R, negated = lm.ops.to_model_axes(lm, markers, raw, lab_up=lab_up)
    return IdInputs(model=lm, markers=markers, coordinates=coordinates, wrenches=tuple(raw), grf=grf, rotation=R,
                    negated=negated)
