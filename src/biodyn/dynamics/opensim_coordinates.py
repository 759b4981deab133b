"""A coordinates file for an OpenSim model, read as OpenSim 4.6's InverseDynamicsTool reads it.

:func:`read_model_coordinates` turns an IK ``.mot``, a ``.sto`` written by ``STOFileAdapter`` (a
``TimeSeriesTable``), a ``StatesTrajectory`` / ``TableReporter`` / Moco export or biodyn's own ``kinematics_q.sto``
into the model's coordinates (N, nq) in CoordinateSet order, SI (rad for ``Rotational`` coordinates, m for
``Translational`` ones, the model's own unit for ``Coupled`` ones):

* **Units** — an explicit ``angle_unit`` wins; else the header's ``inDegrees``; else OpenSim 4.6's ``Storage`` rule
  (:func:`biodyn.io.opensim_files.declared_angle_unit`: degrees for a ``.mot`` without ``version=``, radians
  otherwise). As in ``SimbodyEngine::convertDegreesToRadians`` only ``Rotational`` coordinates are converted:
  a ``Coupled`` coordinate (e.g. the patella's ``knee_angle_r_beta`` of the Rajagopal models) keeps the file's
  number, whatever the header says.
* **Labels** — a column is a coordinate by its name (``hip_flexion_r``), by its OpenSim 4 state path
  (``/jointset/hip_r/hip_flexion_r/value``; the coordinate is the path's second-to-last element, as in
  ``InverseDynamicsTool::run``) or by its output path (``/jointset/hip_r/hip_flexion_r|value``, a
  ``TableReporter``). ``…/speed`` columns are recognised as the coordinates' speeds
  (:attr:`ModelCoordinates.speeds`); ``biodyn id`` uses them with ``--speeds file``, and by default, like OpenSim's
  tool, the derivatives of the coordinate splines (the file's speeds then only compared with them). Other columns
  (muscle states, ...) are ignored.
* **Missing coordinates** — OpenSim's tool replaces *every* coordinate missing from the file by a constant at its
  default value ("coordinate file does not contain coordinate ... Assuming default value"). biodyn does that only
  for coordinates the model locks (with a :class:`~biodyn.errors.BiodynWarning` and a note in ``info``) and computes
  a missing coupled coordinate from its coupler; a missing free coordinate is an error that lists them (holding a
  free joint at its default pose would be a confident wrong answer).
* **Couplers** (enforced ``CoordinateCouplerConstraint``: ``q_dep = scale_factor · f(q_indep)``) — the file's
  dependent column is compared with the coupler at every sample; a violation above :data:`COUPLER_TOLERANCE`
  warns with the coordinate, the worst violation and its time. ``couplers="model"`` (default) replaces the column by
  the coupler's value at the file's samples (before OpenSim's padding and filtering, so that OpenSim's own tool run
  on a file holding those values gives the same numbers); ``couplers="file"`` keeps the file's values, as OpenSim's
  tool does.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from biodyn.errors import BiodynWarning, ConfigError, MissingChannelError
from biodyn.io.opensim_files import declared_angle_unit, read_mot
from biodyn.io.units import resolve_angle_unit

__all__ = ["ModelCoordinates", "read_model_coordinates", "coordinate_of_label", "COUPLER_TOLERANCE",
           "COUPLER_MODES"]

#: Largest |q_dep − scale·f(q_indep)| [rad or m] in a file before a warning (IK output printed to 8 decimals
#: satisfies its couplers to ~1e-8).
COUPLER_TOLERANCE = 1e-4
#: ``couplers`` values: ``model`` (computed from the coupler), ``file`` (the file's values).
COUPLER_MODES = ("model", "file")


@dataclass(frozen=True)
class ModelCoordinates:
    """Coordinates of an OpenSim model read from a file.

    Parameters
    ----------
    time : (N,) ndarray
        [s], as in the file.
    values : (N, nq) ndarray
        Coordinates in CoordinateSet order [rad, m].
    labels : tuple of str
        The model's coordinate names (CoordinateSet order).
    info : dict
        What was read and how: ``source``, ``angle_unit`` and ``angle_unit_from`` (``argument``, ``inDegrees``,
        ``OpenSim Storage rule``), ``columns`` (``names`` or ``state paths``), ``assumed_default`` ({coordinate:
        value}), ``couplers`` ({dependent: {independent, worst_violation, at_time_s, values}}),
        ``speeds_in_file``, ``ignored_columns`` (count).
    speeds : dict
        ``{coordinate: (N,) speed}`` [rad/s, m/s] of the ``…/speed`` columns (empty when the file has none).
    """

    time: np.ndarray
    values: np.ndarray
    labels: tuple[str, ...]
    info: dict = field(default_factory=dict)
    speeds: dict = field(default_factory=dict)


def coordinate_of_label(label: str, /) -> tuple[str, str]:
    """``(coordinate, kind)`` of a column label.

    ``("hip_flexion_r", "value")`` for ``hip_flexion_r``, for the state path ``/jointset/hip_r/hip_flexion_r/value`` and
    for the output path ``/jointset/hip_r/hip_flexion_r|value`` (a ``TableReporter`` of the coordinate's ``value``
    output); ``kind`` is ``"speed"`` for ``…/speed`` and ``…|speed``, ``""`` for another path (a muscle state, another
    output ...).
    """
    if not label.startswith("/"):
        return label, "value"
    if "|" in label:
        path, _, output = label.rpartition("|")
        parts = [p for p in path.split("/") if p]
        return (parts[-1], output) if parts and output in ("value", "speed") else (label, "")
    parts = [p for p in label.split("/") if p]
    if len(parts) >= 2 and parts[-1] in ("value", "speed"):
        return parts[-2], parts[-1]
    return label, ""


def read_model_coordinates(engine, path, /, *, angle_unit: str | None = None, couplers: str = "model",
                           table=None) -> ModelCoordinates:
    """The coordinates of ``engine``'s model from ``path`` (see the module docstring for the rules).

    Parameters
    ----------
    engine : biodyn.engines.OpenSimEngine
    path : str or Path
        ``.mot`` / ``.sto`` file.
    angle_unit : {"deg", "rad"} or None, keyword-only
        Unit of the file's ``Rotational`` coordinate (and speed) columns; overrides the header. Default None: the
        header's ``inDegrees``, else OpenSim 4.6's ``Storage`` rule.
    couplers : {"model", "file"}, keyword-only
        Dependent coordinates of the model's couplers: computed from the coupler (default) or as in the file.
    table : TimeSeries, keyword-only
        The file already read by ``read_mot(path, rotational=(), angle_unit="rad")`` (values as stored).

    Returns
    -------
    ModelCoordinates

    Raises
    ------
    MissingChannelError
        Free (unlocked, not coupled) coordinates absent from the file, listing them.
    ConfigError
        A bad ``angle_unit`` or ``couplers``.
    """
    if couplers not in COUPLER_MODES:
        raise ConfigError(f"--couplers must be one of {', '.join(COUPLER_MODES)}, found {couplers!r}")
    if angle_unit is not None and angle_unit not in ("deg", "rad"):
        raise ConfigError(f"--angle-unit must be deg or rad, found {angle_unit!r}")
    raw = table if table is not None else read_mot(path, rotational=(), angle_unit="rad")
    names = tuple(engine.coordinate_names)
    rot = np.asarray(engine.rotational)
    value_col: dict[str, int] = {}
    speed_col: dict[str, int] = {}
    state_paths, ignored = False, 0
    for j, lab in enumerate(raw.labels):
        coord, kind = coordinate_of_label(lab)
        state_paths |= lab.startswith("/") and kind != ""
        if coord not in names or kind == "":
            ignored += 1
            continue
        target = value_col if kind == "value" else speed_col
        if coord in target and not lab.startswith("/"):
            target[coord] = j  # a plain name wins over a state path
        target.setdefault(coord, j)
    rot_cols = [value_col[c] for c, r in zip(names, rot) if r and c in value_col]
    declared = declared_angle_unit(raw.meta.get("header", {}), path)
    header_has = "inDegrees" in raw.meta.get("header", {})
    unit = resolve_angle_unit(raw.values[:, rot_cols], declared=declared, explicit=angle_unit, source=str(path))
    unit_from = "argument" if angle_unit is not None else ("inDegrees" if header_has else (
        "OpenSim Storage rule (.mot without version= and inDegrees: degrees)" if declared else
        "OpenSim Storage rule (no inDegrees: radians)"))
    scale = np.where(rot, np.pi / 180.0 if unit == "deg" else 1.0, 1.0)
    n = raw.n_samples
    q = np.full((n, len(names)), np.nan)
    for k, c in enumerate(names):
        if c in value_col:
            q[:, k] = raw.values[:, value_col[c]] * scale[k]
    coupled = {}
    cpl = engine.couplers
    dependents = {d for d, *_ in cpl}
    locked = set(engine.locked_coordinates)
    missing_free = [c for c in names if c not in value_col and c not in locked and c not in dependents]
    if missing_free:
        raise MissingChannelError(
            f"{path}: the model's free coordinates {', '.join(missing_free)} are not columns of the file (found "
            f"{len(value_col)} of the model's {len(names)} coordinates, by name or /jointset/<joint>/<coordinate>/"
            "value); add them (OpenSim's InverseDynamicsTool would silently hold them at their default values), or "
            "lock them in the model")
    defaults = {}
    for k, c in enumerate(names):
        if c not in value_col and c in locked:
            defaults[c] = float(engine.default_values[k])
            q[:, k] = defaults[c]
    if defaults:
        listed = ", ".join(f"{c} = {v:g}" for c, v in defaults.items())
        warnings.warn(f"{path}: coordinates {', '.join(defaults)} are not in the file; they are locked in the model: "
                      f"assuming their default values ({listed} [rad or m]), as OpenSim's InverseDynamicsTool does",
                      BiodynWarning, stacklevel=3)
    for dep, indep, sc in cpl:
        kd = names.index(dep)
        ki = [names.index(c) for c in indep]
        if np.isnan(q[:, ki]).any():
            continue  # an independent coordinate is itself missing (then an error was raised above)
        model_val = engine.evaluate_coupler(dep, q[:, ki])
        entry: dict[str, Any] = {"independent": list(indep), "values": "coupler" if couplers == "model" else "file"}
        if dep in value_col:
            viol = q[:, kd] - model_val
            i = int(np.argmax(np.abs(viol)))
            entry.update(worst_violation=float(viol[i]), at_time_s=float(raw.time[i]))
            if abs(viol[i]) > COUPLER_TOLERANCE:
                ratio = np.median(q[:, kd][np.abs(model_val) > 1e-3] / model_val[np.abs(model_val) > 1e-3]) \
                    if np.any(np.abs(model_val) > 1e-3) else np.nan
                hint = (" (the column is the coupler's value in degrees: OpenSim 3 wrote coupled coordinates in "
                        "degrees and OpenSim 4.6 does not convert them)" if abs(ratio - 180 / np.pi) < 0.5 else "")
                what = ("replaced by the coupler's value (--couplers file keeps the file's)" if couplers == "model"
                        else "kept as in the file (--couplers file)")
                warnings.warn(f"{path}: coupled coordinate {dep} violates its coupler {dep} = {sc:g}·f("
                              f"{', '.join(indep)}) by up to {viol[i]:.6g} at t = {raw.time[i]:.6g} s{hint}; "
                              f"{what}", BiodynWarning, stacklevel=3)
        else:
            entry["values"] = "coupler (not in the file)"
        if couplers == "model" or dep not in value_col:
            q[:, kd] = model_val
        coupled[dep] = entry
    info = {"source": str(path), "angle_unit": unit, "angle_unit_from": unit_from,
            "columns": "state paths" if state_paths else "names", "assumed_default": defaults,
            "couplers": coupled, "ignored_columns": ignored,
            "speeds_in_file": sorted(speed_col) if speed_col else []}
    speeds = {c: raw.values[:, j] * scale[names.index(c)] for c, j in speed_col.items()}
    return ModelCoordinates(np.asarray(raw.time, float), q, names, info, speeds)
