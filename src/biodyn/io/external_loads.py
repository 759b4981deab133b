"""OpenSim ``ExternalLoads`` XML: which columns of a GRF table act on which body, in which frames.

An ``ExternalLoads`` file lists ``ExternalForce`` objects (OpenSim's words, kept here): each names the body the
force is ``applied_to_body``, the frames the force and its point are expressed in
(``force_expressed_in_body``, ``point_expressed_in_body``), and the column prefixes of the force, point and
torque in the data file (``force_identifier`` + ``x``/``y``/``z`` ...). :func:`build_external_wrenches` turns
the specification plus its ``.mot`` into :class:`biodyn.trial.Wrench` time series.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from biodyn.errors import DataNotFoundError, InputFileError, MissingChannelError
from biodyn.io._files import read_bytes, write_bytes
from biodyn.timeseries import TimeSeries
from biodyn.trial import Wrench

__all__ = ["ExternalForceSpec", "ExternalLoadsSpec", "read_external_loads", "write_external_loads",
           "build_external_wrenches"]

_FORCE_FIELDS = ("applied_to_body", "force_expressed_in_body", "point_expressed_in_body", "force_identifier",
                 "point_identifier", "torque_identifier", "data_source_name")
_DESCRIPTIONS = {
    "appliesForce": "Flag indicating whether the force is applied or not. If true the force is applied to the "
                    "MultibodySystem otherwise the force is not applied.",
    "applied_to_body": "Name of the body the force is applied to.",
    "force_expressed_in_body": "Name of the body the force is expressed in (default is ground).",
    "point_expressed_in_body": "Name of the body the point is expressed in (default is ground).",
    "force_identifier": "Identifier (string) to locate the force to be applied in the data source.",
    "point_identifier": "Identifier (string) to locate the point to be applied in the data source.",
    "torque_identifier": "Identifier (string) to locate the torque to be applied in the data source.",
    "data_source_name": "Name of the data source (Storage) that will supply the force data.",
}


@dataclass(frozen=True)
class ExternalForceSpec:
    """One OpenSim ``ExternalForce``.

    Parameters
    ----------
    name : str
    applied_to_body : str
        Body the force acts on (e.g. ``"calcn_r"``).
    force_expressed_in_body, point_expressed_in_body : str
        Frames of the force/torque components and of the point (``"ground"`` = lab).
    force_identifier, point_identifier, torque_identifier : str
        Column prefixes: the columns are ``<identifier>x``, ``<identifier>y``, ``<identifier>z``. An empty point
        identifier means the body origin; an empty torque identifier means no torque.
    data_source_name : str
        Name of the data source (overridden by :attr:`ExternalLoadsSpec.datafile` when that is set).
    is_disabled : bool
    """

    name: str
    applied_to_body: str
    force_expressed_in_body: str = "ground"
    point_expressed_in_body: str = "ground"
    force_identifier: str = ""
    point_identifier: str = ""
    torque_identifier: str = ""
    data_source_name: str = ""
    is_disabled: bool = False


@dataclass(frozen=True)
class ExternalLoadsSpec:
    """An OpenSim ``ExternalLoads`` file.

    Parameters
    ----------
    name : str
    forces : tuple of ExternalForceSpec
    datafile : str
        The ``.mot``/``.sto`` with the columns, as written in the XML (relative to the XML's folder).
    source : str
        The XML file read (``""`` when built in code); relative data files resolve against its folder.
    extra : dict
        Other top-level properties (e.g. ``external_loads_model_kinematics_file``), as text.
    """

    name: str
    forces: tuple[ExternalForceSpec, ...]
    datafile: str = ""
    source: str = ""
    extra: dict = field(default_factory=dict)

    def datafile_path(self) -> Path:
        """The data file resolved against the XML's folder (not checked for existence)."""
        p = Path(self.datafile)
        return p if p.is_absolute() or not self.source else Path(self.source).parent / p


def _text(elem, tag: str) -> str | None:
    child = elem.find(tag)
    return None if child is None else (child.text or "").strip()


def read_external_loads(path, /) -> ExternalLoadsSpec:
    """Read an OpenSim ``ExternalLoads`` XML file.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    ExternalLoadsSpec

    Raises
    ------
    InputFileError
        Malformed XML (with line and column), no ``ExternalLoads`` element, or an ``ExternalForce`` without
        ``applied_to_body``.
    """
    raw = read_bytes(path)
    try:
        root = ET.fromstring(raw)
    except ET.ParseError as exc:
        line, col = getattr(exc, "position", (0, 0))
        raise InputFileError(path, f"malformed XML ({exc})", position=f"line {line}, column {col}") from None
    loads = root if root.tag == "ExternalLoads" else root.find(".//ExternalLoads")
    if loads is None:
        raise InputFileError(path, f"no <ExternalLoads> element (root is <{root.tag}>): not an OpenSim "
                             "ExternalLoads file")
    forces = []
    for k, ef in enumerate(loads.iter("ExternalForce")):
        name = ef.get("name") or f"force_{k}"
        vals = {f: _text(ef, f) for f in _FORCE_FIELDS}
        if not vals["applied_to_body"]:
            raise InputFileError(path, f"ExternalForce {name!r} has no applied_to_body; name the body it acts on")
        # OpenSim < 4: <isDisabled>true</isDisabled>; OpenSim 4: <appliesForce>false</appliesForce>.
        is_disabled = ((_text(ef, "isDisabled") or "").lower() == "true"
                       or (_text(ef, "appliesForce") or "").lower() == "false")
        forces.append(ExternalForceSpec(
            name=name, applied_to_body=vals["applied_to_body"],
            force_expressed_in_body=vals["force_expressed_in_body"] or "ground",
            point_expressed_in_body=vals["point_expressed_in_body"] or "ground",
            force_identifier=vals["force_identifier"] or "", point_identifier=vals["point_identifier"] or "",
            torque_identifier=vals["torque_identifier"] or "", data_source_name=vals["data_source_name"] or "",
            is_disabled=is_disabled))
    extra = {c.tag: (c.text or "").strip() for c in loads
             if isinstance(c.tag, str) and c.tag not in ("objects", "groups", "datafile") and len(c) == 0}
    return ExternalLoadsSpec(name=loads.get("name", ""), forces=tuple(forces), datafile=_text(loads, "datafile") or "",
                             source=str(path), extra=extra)


def write_external_loads(path, loads: ExternalLoadsSpec, /) -> Path:
    """Write an OpenSim ``ExternalLoads`` XML file (OpenSim 4 document version 40000).

    Parameters
    ----------
    path : str or Path
    loads : ExternalLoadsSpec

    Returns
    -------
    Path
        ``path``; ``opensim.ExternalLoads(path, True)`` reads it (tested).
    """
    doc = ET.Element("OpenSimDocument", Version="40000")
    el = ET.SubElement(doc, "ExternalLoads", name=loads.name or "externalloads")
    objects = ET.SubElement(el, "objects")
    for f in loads.forces:
        ef = ET.SubElement(objects, "ExternalForce", name=f.name)
        for tag in ("appliesForce",) + _FORCE_FIELDS:
            ef.append(ET.Comment(_DESCRIPTIONS[tag]))
            value = ("false" if f.is_disabled else "true") if tag == "appliesForce" else getattr(f, tag)
            ET.SubElement(ef, tag).text = value
    ET.SubElement(el, "groups")
    for k, v in loads.extra.items():
        ET.SubElement(el, k).text = str(v)
    ET.SubElement(el, "datafile").text = loads.datafile
    ET.indent(doc, space="\t")
    return write_bytes(path, b'<?xml version="1.0" encoding="UTF-8" ?>\n' + ET.tostring(doc, encoding="utf-8") + b"\n")


def _columns(table: TimeSeries, identifier: str, /, *, force: ExternalForceSpec, what: str) -> np.ndarray:
    names = [f"{identifier}{c}" for c in "xyz"]
    missing = [n for n in names if n not in table.labels]
    if missing:
        known = ", ".join(table.labels[:24]) + (" ..." if len(table.labels) > 24 else "")
        raise MissingChannelError(
            f"ExternalForce {force.name!r} ({what} identifier {identifier!r}) needs columns {', '.join(names)}; "
            f"{', '.join(missing)} not in {table.meta.get('source', 'the data table')} (columns: {known})")
    return np.column_stack([table.get(n) for n in names])


def build_external_wrenches(loads: ExternalLoadsSpec, /, *, data: TimeSeries | str | Path | None = None
                            ) -> tuple[Wrench, ...]:
    """Wrench time series of the enabled forces of an ``ExternalLoads`` specification.

    Parameters
    ----------
    loads : ExternalLoadsSpec
    data : TimeSeries, str, Path or None, keyword-only
        Optional. The table with the columns (SI, as OpenSim writes GRF files), or its path. Default is None:
        :meth:`ExternalLoadsSpec.datafile_path`.

    Returns
    -------
    tuple of Wrench
        One per enabled force, in file order: ``force`` (N, 3) [N] and ``moment`` (N, 3) [N·m] (the torque
        columns, zero without a torque identifier) in ``force_expressed_in_body``; ``point`` (N, 3) [m] in
        ``point_expressed_in_body`` (zero in the applied body — its origin — without a point identifier);
        ``applied_to`` the body, ``name`` the force name.

    Raises
    ------
    DataNotFoundError
        The data file does not exist (pass ``data=``).
    MissingChannelError
        An identifier's ``x``/``y``/``z`` columns are absent, naming the force and the columns.
    """
    if data is None:
        if not loads.datafile:
            raise DataNotFoundError(f"ExternalLoads {loads.name!r} ({loads.source or 'built in code'}) has no "
                                    "datafile; pass data= (the GRF table or its path)")
        data = loads.datafile_path()
        if not data.exists():
            raise DataNotFoundError(f"ExternalLoads datafile {loads.datafile!r} not found at {data} (resolved against "
                                    f"the folder of {loads.source}); pass data= with the GRF table or its path")
    if not isinstance(data, TimeSeries):
        from biodyn.io.opensim_files import read_mot

        data = read_mot(data, rotational=())  # force/point/torque columns are never angles
    n = data.n_samples
    out = []
    for f in loads.forces:
        if f.is_disabled:
            continue
        force = _columns(data, f.force_identifier, force=f, what="force")
        point = (_columns(data, f.point_identifier, force=f, what="point") if f.point_identifier
                 else np.zeros((n, 3)))
        torque = (_columns(data, f.torque_identifier, force=f, what="torque") if f.torque_identifier
                  else np.zeros((n, 3)))
        out.append(Wrench(data.time, force, torque, point, applied_to=f.applied_to_body,
                          expressed_in=f.force_expressed_in_body,
                          point_expressed_in=f.point_expressed_in_body if f.point_identifier else f.applied_to_body,
                          name=f.name))
    return tuple(out)
