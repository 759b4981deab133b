"""Stage-1 conversions of :mod:`biodyn.pipeline`.

Force files to the planar ground reaction φ0 as a labelled :class:`~biodyn.trial.Wrench` (summed over the plates,
applied to the feet, components in ground, about the lab origin), and the truth file of a synthetic trial.

Private: :func:`biodyn.pipeline.read_trial` is the public entry point; :data:`PLATE_ROWS` is re-exported there.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

from biodyn.errors import ConfigError, MissingChannelError
from biodyn.io.opensim_files import read_mot
from biodyn.timeseries import TimeSeries
from biodyn.trial import Wrench

__all__ = ["PLATE_ROWS", "ROW_UNITS", "Z_UP_TO_Y_UP", "ground_reaction_from_table",
           "ground_reaction_from_force_plates", "planar_ground_reaction", "planar_rows", "read_truth"]

#: The planar components of the ground reaction of Cahouët et al. (2002): φ0 = (f_x0 [N], f_y0 [N], M_z0 [N·m]) at
#: the lab origin — the force's x and y and the moment's z of the ground-reaction wrench (:func:`planar_rows`), the
#: labels the planar back end reports them by.
PLATE_ROWS = ("fx", "fy", "mz")
#: SI unit of each of :data:`PLATE_ROWS`.
ROW_UNITS = {"fx": "N", "fy": "N", "mz": "N·m"}
#: Rotation about x taking a z-up lab frame to the y-up frame of the planar model: (x, y, z) -> (x, z, -y).
Z_UP_TO_Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def planar_ground_reaction(time, rows, /, *, name: str = "ground reaction (sum of the plates)") -> Wrench:
    """The ground reaction φ0 of components ``rows`` as a labelled wrench.

    Parameters
    ----------
    time : (N,) ndarray [s]
    rows : (N, 3) ndarray
        (f_x [N], f_y [N], M_z [N·m] about the lab origin), NaN for a component the file does not give.
    name : str, keyword-only

    Returns
    -------
    Wrench
        ``applied_to`` ``"feet"``, force (f_x, f_y, 0) and moment (0, 0, M_z) in ``"ground"``, ``point`` the lab
        origin.
    """
    rows = np.asarray(rows, dtype=float)
    n = rows.shape[0]
    zero = np.zeros(n)
    return Wrench(time, np.column_stack([rows[:, 0], rows[:, 1], zero]), np.column_stack([zero, zero, rows[:, 2]]),
                  np.zeros((n, 3)), applied_to="feet", expressed_in="ground", point_expressed_in="ground", name=name)


def planar_rows(wrench: Wrench, /) -> np.ndarray:
    """The planar components (f_x, f_y, M_z about the lab origin) (N, 3) of a ground-reaction wrench in ground.

    Raises
    ------
    ConfigError
        A wrench whose components or point are not in ground.
    """
    if wrench.expressed_in != "ground" or wrench.point_expressed_in != "ground":
        raise ConfigError(f"{wrench.name or 'wrench'}: the planar ground reaction needs components and point in "
                          f"ground; found expressed_in={wrench.expressed_in!r}, "
                          f"point_expressed_in={wrench.point_expressed_in!r}: rotate it into the lab frame first")
    f, p = wrench.force, wrench.point
    mz = wrench.moment[:, 2] if not np.any(p[:, :2]) else wrench.moment_about(np.zeros(3))[:, 2]
    return np.column_stack([f[:, 0], f[:, 1], mz])


def ground_reaction_from_table(table: TimeSeries, /, *, source: str) -> tuple[Wrench, dict]:
    """Sum the OpenSim GRF columns of all plates into φ0 about the lab origin (:func:`planar_ground_reaction`).

    The columns: ``[prefix]ground_force_v{x,y}``, ``_p{x,y}``, ``ground_torque_z``.

    Returns
    -------
    wrench : Wrench
        NaN components where the file lacks a column.
    missing : dict
        Component (:data:`PLATE_ROWS`) -> the file columns it lacks.
    """
    labels = table.labels
    prefixes = sorted({s[: -len("ground_force_vx")] for s in labels if s.endswith("ground_force_vx")}
                      | {s[: -len("ground_force_vy")] for s in labels if s.endswith("ground_force_vy")})
    if not prefixes:
        raise MissingChannelError(
            f"{source}: no ground-reaction columns; expected OpenSim GRF labels such as ground_force_vx, "
            f"ground_force_vy, ground_force_px, ground_force_py, ground_torque_z (found: {', '.join(labels[:12])}"
            f"{' ...' if len(labels) > 12 else ''})")
    n = table.n_samples
    out = np.zeros((n, 3))
    missing: dict = {}

    def col(name):
        return table.get(name) if name in labels else None

    for p in prefixes:
        fx, fy = col(p + "ground_force_vx"), col(p + "ground_force_vy")
        px, py, tz = col(p + "ground_force_px"), col(p + "ground_force_py"), col(p + "ground_torque_z")
        for row, need in (("fx", [("ground_force_vx", fx)]), ("fy", [("ground_force_vy", fy)]),
                          ("mz", [("ground_force_vx", fx), ("ground_force_vy", fy), ("ground_force_px", px),
                                  ("ground_force_py", py), ("ground_torque_z", tz)])):
            absent = [p + name for name, c in need if c is None]
            if absent:
                missing.setdefault(row, []).extend(absent)
        if fx is not None:
            out[:, 0] += fx
        if fy is not None:
            out[:, 1] += fy
        if "mz" not in missing:
            out[:, 2] += tz + px * fy - py * fx
    for row, absent in missing.items():
        out[:, PLATE_ROWS.index(row)] = np.nan
    return (planar_ground_reaction(table.time, out, name=f"ground reaction (sum of the plates of {source})"),
            {r: ", ".join(v) for r, v in missing.items()})


def ground_reaction_from_force_plates(plates: Sequence, /, *, source: str,
                                      z_up: bool = False) -> tuple[Wrench, dict]:
    """φ0 = Σ plates (f_x, f_y, M_z about the lab origin) from :class:`~biodyn.trial.ForcePlate` objects.

    With ``z_up`` the plate vectors are first rotated into the y-up frame (:data:`Z_UP_TO_Y_UP`).

    Returns
    -------
    wrench : Wrench
        :func:`planar_ground_reaction` of the sum.
    geometry : dict
        The plates' extent along x, ``plate_x_range_m`` = (min, max) of the corners [m], and the mean height of their
        corners, ``plate_surface_y_m`` [m] (empty when the file gives no corners).
    """
    t = np.asarray(plates[0].time, dtype=float)
    out = np.zeros((t.size, 3))
    rot = Z_UP_TO_Y_UP if z_up else np.eye(3)
    corners = []
    for fp in plates:
        f, m = np.asarray(fp.force) @ rot.T, np.asarray(fp.moment) @ rot.T
        o = rot @ np.asarray(fp.origin, dtype=float)
        out[:, 0] += f[:, 0]
        out[:, 1] += f[:, 1]
        out[:, 2] += m[:, 2] + o[0] * f[:, 1] - o[1] * f[:, 0]
        c = np.asarray(fp.corners, dtype=float) @ rot.T
        if np.isfinite(c).all():
            corners.append(c)
    geometry: dict[str, Any] = {}
    if corners:
        c = np.concatenate(corners)
        geometry.update(plate_x_range_m=(float(c[:, 0].min()), float(c[:, 0].max())),
                        plate_surface_y_m=float(c[:, 1].mean()))
    return planar_ground_reaction(t, out, name=f"ground reaction (sum of the plates of {source})"), geometry


def read_truth(path: Path, /, *, angle_unit: str | None) -> dict:
    """Known true coordinates (columns ``q_<name>``) and moments (``<name>_moment`` [N·m]) of a synthetic trial.

    The ``q_`` columns are angles in the unit of the file's ``inDegrees`` header, or ``angle_unit`` when given
    (``trial.angle_unit``); without either the unit is guessed from the values with a UnitsWarning.
    """
    table = read_mot(path, angle_unit=angle_unit)  # q_* columns are rotational by their names, *_moment are not
    q = [s for s in table.labels if s.startswith("q_")]
    m = [s for s in table.labels if s.endswith("_moment")]
    return {"time": table.time, "q_labels": tuple(s[2:] for s in q), "q": table.select(q).values if q else None,
            "moment_labels": tuple(s[: -len("_moment")] for s in m), "moments": table.select(m).values if m else None}
