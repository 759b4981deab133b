"""The lab's axes and the model's.

The lab vertical from markers and plates, the rotation onto the model's y-up axes, and markers read as the 3D stages
read them.

Used by the 3D stages of :mod:`biodyn.pipeline` (``biodyn id``, the gait18 back end) and by OpenSim's IK through
biodyn (:mod:`biodyn.kinematics.opensim_ik`).
"""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Sequence

import numpy as np

import biodyn.io
from biodyn._stats import nanmedian
from biodyn.errors import BiodynWarning, ConfigError, InputFileError
from biodyn.models.markersets import strip_subject_prefix
from biodyn.timeseries import TimeSeries
from biodyn.trial import Wrench

__all__ = ["read_markers", "lab_to_model_rotation", "detect_lab_up", "orient_reactions_upward", "rotate_markers",
           "rotate_wrenches"]


def read_markers(path, /) -> TimeSeries:
    """Markers [m] from a .trc or .c3d, as the 3D stages read them.

    Points stored exactly at (0, 0, 0) (the C3D convention for an invalid sample in many exporters) are set to NaN;
    a subject prefix on every label (``S01:LASI``) is stripped (``meta["subject_prefix"]``); a C3D's events are
    kept in ``meta["events"]``.

    Parameters
    ----------
    path : path
        A .trc or .c3d file.

    Returns
    -------
    TimeSeries
        ``(N, M, 3)`` [m], lab frame.

    Raises
    ------
    InputFileError
        Another file type, or a C3D without marker trajectories.
    """
    p = Path(path)
    # the readers are looked up in biodyn.io at call time: its reader modules load only when a file is read
    if p.suffix.lower() == ".trc":
        mk = biodyn.io.read_trc(p)
    elif p.suffix.lower() == ".c3d":
        trial = biodyn.io.read_c3d(p)  # through ezc3d
        if trial.markers is None:
            raise InputFileError(p, "the C3D holds no marker trajectories (empty POINT group); export the markers "
                                 "into it")
        mk = replace(trial.markers, meta=dict(trial.markers.meta, events=dict(trial.events)))
    else:
        raise InputFileError(p, "markers must be a .trc or .c3d file")
    X = mk.values
    zero = np.all(X == 0.0, axis=2)
    if zero.any():
        X = np.where(zero[..., None], np.nan, X)
        mk = mk.with_values(X)

    labels, prefix = strip_subject_prefix(mk.labels)
    if prefix is not None:
        mk = replace(mk, labels=labels, meta=dict(mk.meta or {}, subject_prefix=prefix))
    return mk


def lab_to_model_rotation(lab_up, /, *, model_up=(0.0, 1.0, 0.0)) -> np.ndarray:
    """Rotation (3, 3) taking lab vectors to model axes so that the lab's vertical ``lab_up`` becomes ``model_up``.

    The smallest rotation is used (Rodrigues); lab z-up to model y-up is the rotation of −90° about x (x stays x,
    y becomes −z).

    Parameters
    ----------
    lab_up : (3,) array_like or str
        The lab's vertical, a vector or an axis name (``"x"``, ``"y"``, ``"z"``, ``"-z"`` ...).
    model_up : (3,) array_like, keyword-only
        The model's vertical (default y).

    Returns
    -------
    (3, 3) ndarray
        R with ``R @ lab_up`` along ``model_up``.
    """
    if isinstance(lab_up, str):
        sign = -1.0 if lab_up.startswith("-") else 1.0
        axis = lab_up.lstrip("+-")
        if axis not in ("x", "y", "z"):
            raise ConfigError(f"lab_up must be x, y, z (optionally signed) or a vector, found {lab_up!r}")
        lab_up = sign * np.eye(3)["xyz".index(axis)]
    a = np.asarray(lab_up, float) / np.linalg.norm(lab_up)
    b = np.asarray(model_up, float) / np.linalg.norm(model_up)
    from biodyn.kinematics.rotations import smallest_rotation

    return smallest_rotation(a, b)


def detect_lab_up(*, markers: TimeSeries | None = None, wrenches: Sequence[Wrench] = ()) -> np.ndarray:
    """The lab's vertical as a signed axis (3,).

    The axis: that of the largest component of the summed ground reactions when there are any (the weight is
    carried vertically; horizontal forces are a fraction of it), else the axis along which the markers of a frame
    spread most (the body's height). The sign: the markers' coordinates along it are positive (gait labs put the
    floor at 0); without markers, the direction of the summed force.

    Parameters
    ----------
    markers : TimeSeries or None, keyword-only
        ``(N, M, 3)`` [m], lab frame.
    wrenches : sequence of biodyn.trial.Wrench, keyword-only
        Ground reactions, lab frame.

    Returns
    -------
    (3,) ndarray
        A signed unit lab axis.
    """
    total = (np.asarray(sum(np.nansum(np.asarray(w.force, float), axis=0) for w in wrenches)) if wrenches
             else np.zeros(3))
    with np.errstate(all="ignore"):
        if np.any(total):
            k = int(np.argmax(np.abs(total)))
        elif markers is not None:
            X = markers.values
            k = int(np.nanargmax(nanmedian(np.nanmax(X, axis=1) - np.nanmin(X, axis=1), axis=0)))
        else:
            raise ConfigError("cannot detect the vertical (no markers, no ground reaction): pass lab_up=")
        sign = np.sign(nanmedian(markers.values[:, :, k])) if markers is not None else np.sign(total[k])
    return (sign if sign != 0 else 1.0) * np.eye(3)[k]


def orient_reactions_upward(wrenches: Sequence[Wrench], up, /) -> tuple[tuple[Wrench, ...], bool]:
    """Negate force and moment when the summed vertical force points down (a file giving the load *on* the plate).

    Parameters
    ----------
    wrenches : sequence of biodyn.trial.Wrench
        Ground reactions, force (N, 3) [N] and moment (N, 3) [N·m].
    up : (3,) array_like
        The lab's vertical (:func:`detect_lab_up`).

    Returns
    -------
    (tuple of Wrench, bool)
        The wrenches on the subject and whether they were negated (a :class:`~biodyn.errors.BiodynWarning` says
        so).
    """
    import warnings

    up = np.asarray(up, float)
    total = sum(float(np.nansum(w.force @ up)) for w in wrenches)
    if total >= 0:
        return tuple(wrenches), False
    warnings.warn("the plate forces point down: read as the load on the plates, negated to get the ground reaction "
                  "on the subject", BiodynWarning, stacklevel=2)
    return tuple(replace(w, force=-w.force, moment=-w.moment) for w in wrenches), True


def rotate_markers(markers: TimeSeries, R, /) -> TimeSeries:
    """Markers (N, M, 3) [m] rotated into the model axes, ``x' = R x``.

    Parameters
    ----------
    markers : TimeSeries
        ``(N, M, 3)`` [m], lab frame.
    R : (3, 3) array_like
        Lab → model rotation (:func:`lab_to_model_rotation`).

    Returns
    -------
    TimeSeries
    """
    return markers.with_values(markers.values @ np.asarray(R).T)


def rotate_wrenches(wrenches: Sequence[Wrench], R, /) -> tuple[Wrench, ...]:
    """Ground-frame wrenches rotated into the model axes (force, moment and point).

    Parameters
    ----------
    wrenches : sequence of biodyn.trial.Wrench
        Force [N], moment [N·m] and point [m] in the lab frame.
    R : (3, 3) array_like
        Lab → model rotation (:func:`lab_to_model_rotation`).

    Returns
    -------
    tuple of biodyn.trial.Wrench
    """
    R = np.asarray(R)
    return tuple(replace(w, force=w.force @ R.T, moment=w.moment @ R.T, point=w.point @ R.T) for w in wrenches)
