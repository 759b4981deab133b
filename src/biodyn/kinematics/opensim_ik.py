"""Inverse kinematics of any OpenSim model with OpenSim's own ``InverseKinematicsTool`` (markers → ``ik.mot``).

For ``biodyn id --model X.osim --markers T.trc|T.c3d [--ik-setup IK.xml]``: the tool's solver
(``InverseKinematicsSolver``: weighted marker least squares with the model's constraints, coordinate tasks) is
OpenSim's, so the result is what an OpenSim user gets from the GUI or ``opensim-cmd run-tool``. biodyn supplies
what users otherwise script by hand:

* a C3D (or a TRC in another lab frame) is turned into OpenSim's ground axes (y up: the lab's vertical found from
  the markers, :func:`~biodyn.kinematics.lab_frame.detect_lab_up`, the smallest rotation onto y) and metres, and
  written as the ``.trc`` the tool reads; a TRC already y-up is used as written;
* the task set: the IK set-up file's ``IKTaskSet`` (marker weights, coordinate tasks) and ``accuracy`` /
  ``constraint_weight`` when ``ik_setup`` is given; otherwise every marker of the model that the file has, weight 1
  (OpenSim's default for markers without a task), accuracy 1e-5;
* the time window (default: the markers' span) and the output ``ik.mot`` (OpenSim's format: degrees,
  ``inDegrees=yes``, unfiltered).

Markers of the model that the file lacks are left out (with a warning naming them); fewer than three matched
markers is refused.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from biodyn.engines._opensim import _import_opensim
from biodyn.errors import BiodynWarning, ConfigError, InputFileError
from biodyn.io import write_trc
from biodyn.signal.gaps import frame_intervals
from biodyn.timeseries import TimeSeries

__all__ = ["OpenSimIKResult", "run_opensim_ik", "markers_in_opensim_ground", "marker_task_set"]


@dataclass(frozen=True)
class OpenSimIKResult:
    """What :func:`run_opensim_ik` wrote and used.

    Attributes
    ----------
    motion_file : Path
        The ``.mot`` OpenSim's tool wrote (coordinates in degrees, ``inDegrees=yes``).
    marker_file : Path
        The ``.trc`` the tool read (OpenSim ground axes, metres).
    markers : tuple of str
        Markers with a task (in the model and the file).
    missing : tuple of str
        Markers of the model not in the file.
    lab_to_ground : (3, 3) ndarray
        Rotation applied to the markers (identity when the file was y-up).
    settings : dict
        Accuracy, constraint weight, time range, set-up file.
    """

    motion_file: Path
    marker_file: Path
    markers: tuple = ()
    missing: tuple = ()
    lab_to_ground: np.ndarray = field(default_factory=lambda: np.eye(3))
    settings: dict = field(default_factory=dict)


def markers_in_opensim_ground(markers: TimeSeries, /, *, wrenches=()) -> tuple[TimeSeries, np.ndarray]:
    """Markers (N, M, 3) [m] turned into OpenSim's ground axes (y up), and the rotation used (3, 3).

    The lab's vertical (:func:`~biodyn.kinematics.lab_frame.detect_lab_up`) is the axis of the largest summed ground
    reaction when ``wrenches`` (the trial's plates, lab frame) are given, else the axis along which the markers of a
    frame spread most; signed so that the markers stand above the floor. The smallest rotation takes it onto +y
    (:func:`~biodyn.kinematics.lab_frame.lab_to_model_rotation`; lab z-up → y-up is −90° about x). Give the plates
    when the file has them: points far from the body (PiG_Motion3_FF's unlabelled ``*1`` ...) spread the markers
    along the walking direction more than along the vertical.
    """
    from biodyn.kinematics.lab_frame import detect_lab_up, lab_to_model_rotation, rotate_markers

    R = lab_to_model_rotation(detect_lab_up(markers=markers, wrenches=tuple(wrenches)), model_up=(0.0, 1.0, 0.0))
    if np.allclose(R, np.eye(3)):
        return markers, np.eye(3)
    return rotate_markers(markers, R), R


class _quiet_stdout:
    """Capture file descriptor 1 (C++ ``std::cout``: OpenSim's console log and ``printBasicInfo``) inside the block.

    After it, OpenSim's ``[warning]``/``[error]`` lines are re-issued as :class:`~biodyn.errors.BiodynWarning` and the
    rest (the model's component counts, progress) is dropped. Python's ``sys.stdout`` is flushed first.
    """

    def __enter__(self):
        import os
        import sys
        import tempfile

        sys.stdout.flush()
        self._saved = None
        try:
            self._saved = os.dup(1)
        except OSError:  # no file descriptor 1 (an embedded interpreter): leave it alone
            return self
        self._file = tempfile.TemporaryFile()
        os.dup2(self._file.fileno(), 1)
        return self

    def __exit__(self, *exc):
        import os

        if self._saved is None:
            return False
        os.dup2(self._saved, 1)
        os.close(self._saved)
        self._file.seek(0)
        text = self._file.read().decode("utf-8", "replace")
        self._file.close()
        for line in text.splitlines():
            if any(tag in line.lower() for tag in ("[warning]", "[error]", "[critical]")):
                warnings.warn(f"OpenSim: {line.strip()}", BiodynWarning, stacklevel=3)
        return False


def marker_task_set(names, /, *, weight: float = 1.0):
    """An ``opensim.IKTaskSet`` with one applied ``IKMarkerTask`` of ``weight`` per marker name."""
    osim = _import_opensim()
    tasks = osim.IKTaskSet()
    for n in names:
        t = osim.IKMarkerTask()
        t.setName(n)
        t.setApply(True)
        t.setWeight(float(weight))
        tasks.cloneAndAppend(t)
    return tasks


def run_opensim_ik(model_file, markers, out_file, /, *, ik_setup=None, time_range=None,
                   wrenches=()) -> OpenSimIKResult:
    """Run OpenSim's ``InverseKinematicsTool`` on ``model_file`` and write ``out_file`` (``.mot``, degrees).

    Parameters
    ----------
    model_file : path
        The ``.osim`` model (its markers define the IK targets).
    markers : path or TimeSeries
        ``.trc`` / ``.c3d`` file, or markers (N, M, 3) [m] in the lab frame.
    out_file : path
        Where the tool writes the motion; the ``.trc`` it reads is written beside it (``<stem>_markers.trc``).
    ik_setup : path, keyword-only
        An OpenSim IK set-up (``InverseKinematicsTool`` XML): its ``IKTaskSet``, ``accuracy`` and
        ``constraint_weight`` are used; its model, marker file, time range and output are replaced by the arguments.
    time_range : (2,) sequence, keyword-only
        [s]; default the markers' span.
    wrenches : sequence of Wrench, keyword-only
        The trial's ground reactions in the lab frame, for the lab's vertical (:func:`markers_in_opensim_ground`).

    Returns
    -------
    OpenSimIKResult
    """
    from biodyn.kinematics.lab_frame import read_markers as _read_markers

    osim = _import_opensim()
    model_file = Path(model_file)
    if not model_file.is_file():
        raise InputFileError(model_file, "model file not found")
    mk = markers if isinstance(markers, TimeSeries) else _read_markers(markers)
    mk, R = markers_in_opensim_ground(mk, wrenches=wrenches)
    out_file = Path(out_file)
    out_file.parent.mkdir(parents=True, exist_ok=True)
    model = osim.Model(str(model_file))
    model_markers = [model.getMarkerSet().get(i).getName() for i in range(model.getMarkerSet().getSize())]
    if ik_setup is not None:
        ik_setup = Path(ik_setup)
        if not ik_setup.is_file():
            raise InputFileError(ik_setup, "IK set-up file not found")
        try:
            tool = osim.InverseKinematicsTool(str(ik_setup), False)
        except Exception as exc:  # OpenSim raises its own exception types
            raise InputFileError(ik_setup, f"OpenSim cannot read this IK set-up: {exc}") from exc
        tasks = tool.getIKTaskSet()
        weighted = {tasks.get(i).getName(): tasks.get(i) for i in range(tasks.getSize())}
        used = [n for n in model_markers if n in mk.labels and
                (n not in weighted or (weighted[n].getApply() and weighted[n].getWeight() > 0))]
    else:
        tool = osim.InverseKinematicsTool()
        used = [n for n in model_markers if n in mk.labels]
        tool.set_IKTaskSet(marker_task_set(used))
        tool.set_accuracy(1e-5)
    missing = tuple(n for n in model_markers if n not in mk.labels)
    if len(used) < 3:
        raise ConfigError(f"{model_file.name}: only {len(used)} of the model's markers are in the marker file "
                          f"(model: {', '.join(model_markers[:12])}{' …' if len(model_markers) > 12 else ''}; "
                          f"file: {', '.join(mk.labels[:12])}{' …' if len(mk.labels) > 12 else ''}): rename the "
                          "markers of the file or of the model")
    if missing:
        warnings.warn(f"{model_file.name}: {len(missing)} model marker(s) not in the marker file, left out of IK: "
                      f"{', '.join(missing)}", BiodynWarning, stacklevel=2)
    trc = out_file.with_name(out_file.stem + "_markers.trc")
    write_trc(trc, mk.select(list(used)), units="m")
    t0, t1 = (float(mk.time[0]), float(mk.time[-1])) if time_range is None else (
        max(float(time_range[0]), float(mk.time[0])), min(float(time_range[1]), float(mk.time[-1])))
    sel = (mk.time >= t0 - 1e-9) & (mk.time <= t1 + 1e-9)
    seen = np.isfinite(mk.select(list(used)).values[sel]).all(axis=2).sum(axis=1)
    if np.any(seen < 3):  # OpenSim's tool fails on such a frame ("please see messages window")
        good = frame_intervals(mk.time[sel], seen >= 3)
        best = max(good, key=lambda ab: ab[1] - ab[0]) if good else None
        raise ConfigError(f"{(mk.meta or {}).get('source', 'the markers')}: {int(np.count_nonzero(seen < 3))} of "
                          f"{int(sel.sum())} frames have fewer than 3 of the model's markers ({', '.join(used)}) "
                          f"visible (times {frame_intervals(mk.time[sel], seen < 3)[:3]} s): OpenSim's IK cannot "
                          "place the model there; " + (f"give --t0 {best[0]:.3f} --t1 {best[1]:.3f} (the longest run "
                                                       "with markers)" if best else "no frame has 3 markers"))
    tool.setModel(model)
    tool.setMarkerDataFileName(str(trc))
    tool.setStartTime(t0)
    tool.setEndTime(t1)
    tool.setResultsDir(str(out_file.parent))
    tool.setOutputMotionFileName(str(out_file))
    tool.set_report_errors(False)
    tool.set_report_marker_locations(False)
    try:
        with _quiet_stdout():  # the tool prints the model's component counts to C++ stdout
            ok = tool.run()
    except RuntimeError as exc:  # OpenSim's own exception, e.g. a marker file it cannot use
        raise ConfigError(f"OpenSim's InverseKinematicsTool failed on {model_file.name} with {trc}: "
                          f"{str(exc).splitlines()[0]}") from None
    if not ok:
        raise ConfigError(f"OpenSim's InverseKinematicsTool failed on {model_file.name} with {trc.name}")
    return OpenSimIKResult(out_file, trc, tuple(used), missing, R,
                           {"accuracy": float(tool.get_accuracy()),
                            "constraint_weight": float(tool.get_constraint_weight()),
                            "time_range_s": [t0, t1], "ik_setup": None if ik_setup is None else str(ik_setup),
                            "solver": "OpenSim InverseKinematicsTool"})
