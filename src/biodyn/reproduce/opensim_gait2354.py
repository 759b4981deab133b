"""Reproduction: OpenSim's inverse dynamics of the gait2354 example trial, through biodyn's own pipeline.

Data: ``opensim_subject01_walk1`` (see its PROVENANCE.md) — OpenSim's IK result
``gait2354/OutputReference/subject01_walk1_ik.mot``, the scaled, marker-registered model
``gait2354/OutputReference/subject01_simbody.osim``, the ground reactions ``experimental/subject01_walk1_grf.mot``
mapped to the feet by ``gait2354/subject01_walk1_grf.xml``, and the ID set-up
``gait2354/subject01_Setup_InverseDynamics.xml`` (time range 0.4–1.6 s, coordinates low-passed at 6 Hz,
muscles excluded). The reference is OpenSim's output ``OutputReference/ResultsInverseDynamics/inverse_dynamics.sto``.

biodyn's pipeline (:func:`biodyn.dynamics.opensim_id.solve_inverse_dynamics_like_opensim`), not OpenSim's
``InverseDynamicsTool``:

* coordinates: :func:`biodyn.signal.opensim_processing.process_coordinates_like_opensim_id` — the tool's padding,
  resampling at the smallest time step, 3rd-order Butterworth passes with its start-up rule, and natural quintic
  interpolating splines for q, q̇, q̈, rebuilt with numpy/scipy;
* loads: the set-up's ExternalLoads read by :mod:`biodyn.io.external_loads`; each force, point and torque column
  interpolated at the solve times by natural cubic splines (what OpenSim's ``ExternalForce`` does with
  ``GCVSpline(3, …)``), applied by :class:`~biodyn.engines.OpenSimEngine` as Simbody body forces
  (force at the centre of pressure plus the free torque);
* dynamics: :meth:`OpenSimEngine.inverse_dynamics` (gravity and the loads as body forces, residual of the tree
  equations, constraints ignored — the model has none).

Figure: ``rms_diff_pct_of_peak`` per generalized force, 100 · RMS(biodyn − OpenSim) / max |OpenSim| over the
73 frames. Floors: ≤ 3 % for every leg coordinate, ≤ 5 % for the six pelvis residuals. For contrast the same
pipeline is run without the 6 Hz low-pass (``unfiltered_*``) and with biodyn's usual 4th-order zero-lag Butterworth
at 6 Hz in place of OpenSim's filter (``butterworth4_*``): close is not equivalent. A second, independent case —
the same trial on the 2D ``gait10dof18musc`` model of the same data set (its own OpenSim 4 set-up, IK and ID output,
0–2.5 s, 151 frames) — is reported under ``gait10dof18musc``.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from biodyn.datasets import dataset_path
from biodyn.dynamics.opensim_id import solve_inverse_dynamics_like_opensim
from biodyn.engines import OpenSimEngine
from biodyn.errors import ConfigError, DataNotFoundError, InputFileError
from biodyn.io.external_loads import build_external_wrenches, read_external_loads
from biodyn.io.opensim_files import read_mot
from biodyn.progress import progress_counter
from biodyn.report.html import Section, table_html, write_report
from biodyn.results import write_json
from biodyn.signal import filter_butterworth

__all__ = ["DATASET", "CASES", "FLOOR_LEGS_PCT", "FLOOR_PELVIS_PCT", "IdSetup", "read_id_setup",
           "compute_inverse_dynamics", "compare_with_reference", "run"]

DATASET = "opensim_subject01_walk1"
FLOOR_LEGS_PCT = 3.0
FLOOR_PELVIS_PCT = 5.0


@dataclass(frozen=True)
class _Case:
    """Files of one OpenSim ID run, relative to the data set folder."""

    model: str
    coordinates: str
    setup: str
    external_loads: str
    grf: str
    reference: str


CASES = {
    "gait2354": _Case(model="gait2354/OutputReference/subject01_simbody.osim",
                      coordinates="gait2354/OutputReference/subject01_walk1_ik.mot",
                      setup="gait2354/subject01_Setup_InverseDynamics.xml",
                      external_loads="gait2354/subject01_walk1_grf.xml",
                      grf="experimental/subject01_walk1_grf.mot",
                      reference="gait2354/OutputReference/ResultsInverseDynamics/inverse_dynamics.sto"),
    # the same trial on the 2D model of the same pipeline (OpenSim 4 set-up, whole 0-2.5 s): a second check
    "gait10dof18musc": _Case(model="gait10dof18musc/OutputReference/subject01.osim",
                             coordinates="gait10dof18musc/OutputReference/IK/subject01_walk_IK.mot",
                             setup="gait10dof18musc/ID/walk_Setup_ID.xml",
                             external_loads="gait10dof18musc/subject01_walk_grf.xml",
                             grf="experimental/subject01_walk1_grf.mot",
                             reference="gait10dof18musc/OutputReference/ID/Results/subject01_walk_ID.sto"),
}
"""The ID runs reproduced; ``gait2354`` carries the floors. The set-ups' relative paths point into the original
pipeline folders, so the ExternalLoads and GRF files are given here (see the data set's PROVENANCE.md)."""
_LEG_SUFFIXES = ("_r", "_l")


@dataclass(frozen=True)
class IdSetup:
    """The parts of an OpenSim ``InverseDynamicsTool`` set-up biodyn uses.

    Parameters
    ----------
    time_range : (float, float)
        [s].
    cutoff_hz : float or None
        ``lowpass_cutoff_frequency_for_coordinates`` (None when negative: no filtering).
    external_loads_file : str
        As written (relative to the set-up's folder).
    forces_to_exclude : tuple of str
    source : str
        The XML file.
    """

    time_range: tuple[float, float]
    cutoff_hz: float | None
    external_loads_file: str
    forces_to_exclude: tuple[str, ...]
    source: str


def read_id_setup(path, /) -> IdSetup:
    """Read an OpenSim ``InverseDynamicsTool`` set-up XML.

    Raises
    ------
    InputFileError
        Not an InverseDynamicsTool document, or a field that is not a number.
    """
    path = Path(path)
    if not path.is_file():
        raise DataNotFoundError(f"ID set-up {path} not found")
    try:
        tool = ET.parse(path).getroot().find(".//InverseDynamicsTool")
    except ET.ParseError as exc:
        raise InputFileError(path, f"not valid XML: {exc}") from exc
    if tool is None:
        raise InputFileError(path, "no <InverseDynamicsTool> element; expected an OpenSim ID set-up file")

    def text(tag, default=""):
        el = tool.find(tag)
        return default if el is None or el.text is None else el.text.strip()

    try:
        t0, t1 = (float(x) for x in text("time_range", "-inf inf").split())
        cutoff = float(text("lowpass_cutoff_frequency_for_coordinates", "-1"))
    except ValueError as exc:
        raise InputFileError(path, f"time_range must be two numbers and the cut-off one number ({exc})") from exc
    return IdSetup((t0, t1), cutoff if cutoff >= 0 else None, text("external_loads_file"),
                   tuple(text("forces_to_exclude").split()), str(path))


def compute_inverse_dynamics(data=None, /, *, case: str = "gait2354", cutoff_hz="setup",
                             processing: str = "opensim"):
    """biodyn's inverse dynamics of the example trial on one of the :data:`CASES`.

    Parameters
    ----------
    data : path-like, optional
        The ``opensim_subject01_walk1`` folder. Default: ``dataset_path("opensim_subject01_walk1")``.
    case : {"gait2354", "gait10dof18musc"}, keyword-only
        Which model, coordinates, set-up and reference (:data:`CASES`).
    cutoff_hz : float, None or "setup", keyword-only
        Coordinate low-pass [Hz]; ``"setup"`` (default) takes the set-up's value (6 Hz); None disables it.
    processing : {"opensim", "butterworth4"}, keyword-only
        ``"opensim"`` (default): the ID tool's own processing. ``"butterworth4"``: for comparison, biodyn's usual
        zero-lag 4th-order Butterworth (:func:`biodyn.signal.filter_butterworth`, net cut-off ``cutoff_hz``) on the
        60 Hz samples, then the same natural quintic splines — close, but not OpenSim's filter.

    Returns
    -------
    time : (N,) ndarray
        Solve times [s].
    tau : (N, nv) ndarray
        Generalized forces [N·m or N], columns ``labels``.
    labels : tuple of str
        OpenSim column names (``<coordinate>_moment`` / ``<coordinate>_force``), model coordinate order.
    """
    if case not in CASES:
        raise ConfigError(f"case must be one of {', '.join(CASES)}, found {case!r}")
    files = CASES[case]
    folder = Path(data) if data is not None else dataset_path(DATASET)
    setup = read_id_setup(folder / files.setup)
    engine = OpenSimEngine(folder / files.model)
    rotational = [n for n, r in zip(engine.coordinate_names, engine.rotational) if r]
    ik = read_mot(folder / files.coordinates, rotational=rotational)  # the model decides which columns are angles
    wrenches = build_external_wrenches(read_external_loads(folder / files.external_loads), data=folder / files.grf)
    cut = setup.cutoff_hz if cutoff_hz == "setup" else cutoff_hz
    if processing not in ("opensim", "butterworth4"):
        raise ConfigError(f"processing must be 'opensim' or 'butterworth4', found {processing!r}")
    if processing == "butterworth4" and cut is not None:
        ik = ik.with_values(filter_butterworth(ik.values, cutoff_hz=cut, fs_hz=ik.rate_hz, order=4))
        cut = None
    out = solve_inverse_dynamics_like_opensim(engine, ik, wrenches=wrenches, cutoff_hz=cut,
                                              time_range=setup.time_range)
    return out.time, out.values, out.labels


def _group(label):
    if label.startswith("pelvis_"):
        return "pelvis"
    name = label.rsplit("_", 1)[0]
    return "legs" if name.endswith(_LEG_SUFFIXES) else "trunk"


def compare_with_reference(time, tau, labels, reference, /):
    """Per-column ``rms_diff_pct_of_peak`` of ``tau`` against an OpenSim ID ``.sto`` table.

    Parameters
    ----------
    time : (N,) ndarray
    tau : (N, n) ndarray
    labels : sequence of str
    reference : TimeSeries
        OpenSim's ID output (same times to 1e-6 s).

    Returns
    -------
    dict
        label -> {"rms_diff_pct_of_peak", "rms_diff", "peak_abs_opensim", "group"}.
    """
    if reference.n_samples != time.shape[0] or np.max(np.abs(reference.time - time)) > 1e-6:
        raise InputFileError(reference.meta.get("source", "reference"),
                             f"reference times ({reference.n_samples} rows, {reference.time[0]:.8f}–"
                             f"{reference.time[-1]:.8f} s) differ from the solve times ({time.shape[0]} rows, "
                             f"{time[0]:.8f}–{time[-1]:.8f} s)")
    out = {}
    for k, lab in enumerate(labels):
        ref = reference.get(lab)
        rms = float(np.sqrt(np.mean((tau[:, k] - ref) ** 2)))
        peak = float(np.max(np.abs(ref)))
        out[lab] = {"rms_diff": rms, "peak_abs_opensim": peak, "group": _group(lab),
                    "rms_diff_pct_of_peak": 100.0 * rms / peak if peak > 0 else (0.0 if rms == 0 else float("inf"))}
    return out


def _max_pct(per, group):
    vals = [v["rms_diff_pct_of_peak"] for v in per.values() if v["group"] == group and v["peak_abs_opensim"] > 1e-3]
    return max(vals) if vals else 0.0


def run(*, out, data=None, seeds=1, quiet=False):
    """``biodyn reproduce opensim-gait2354``: write ``OUT/results.json`` (and ``report.html``); return the results.

    ``seeds`` is accepted for the common CLI and unused (the pipeline is deterministic).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    folder = Path(data) if data is not None else dataset_path(DATASET)
    missing = [f for case in CASES.values() for f in (case.model, case.coordinates, case.reference)
               if not (folder / f).is_file()]
    if missing:
        raise DataNotFoundError(f"{folder} is not the {DATASET} data set: {missing[0]} (and {len(missing) - 1} more "
                                f"file(s)) not found; pass --data DIR pointing at the {DATASET} folder of the shared "
                                "data (or set BIODYN_DATA)")
    main = CASES["gait2354"]
    reference = read_mot(folder / main.reference, rotational=())
    with progress_counter(description="opensim-gait2354: 4 inverse dynamics runs (stages)", total=4,
                          quiet=quiet) as stage:
        time, tau, labels = compute_inverse_dynamics(folder)
        per = compare_with_reference(time, tau, labels, reference)
        stage()
        _, tau_raw, _ = compute_inverse_dynamics(folder, cutoff_hz=None)
        per_raw = compare_with_reference(time, tau_raw, labels, reference)
        stage()
        _, tau_bw, _ = compute_inverse_dynamics(folder, processing="butterworth4")
        per_bw = compare_with_reference(time, tau_bw, labels, reference)
        stage()
        t2, tau2, labels2 = compute_inverse_dynamics(folder, case="gait10dof18musc")
        per2 = compare_with_reference(t2, tau2, labels2,
                                      read_mot(folder / CASES["gait10dof18musc"].reference, rotational=()))
        stage()
    legs, pelvis = _max_pct(per, "legs"), _max_pct(per, "pelvis")
    results = {
        "reproduction": "opensim-gait2354",
        "data": {k: getattr(main, k) for k in ("model", "coordinates", "setup", "external_loads", "grf", "reference")},
        "n_frames": int(time.shape[0]),
        "time_range_s": [float(time[0]), float(time[-1])],
        "rms_diff_pct_of_peak": {k: v["rms_diff_pct_of_peak"] for k, v in per.items()},
        "rms_diff": {k: v["rms_diff"] for k, v in per.items()},
        "peak_abs_opensim": {k: v["peak_abs_opensim"] for k, v in per.items()},
        "max_rms_diff_pct_of_peak": {"legs": legs, "pelvis": pelvis, "trunk": _max_pct(per, "trunk")},
        "floors": {"legs_pct": FLOOR_LEGS_PCT, "pelvis_pct": FLOOR_PELVIS_PCT},
        "pass": {"legs": bool(legs <= FLOOR_LEGS_PCT), "pelvis": bool(pelvis <= FLOOR_PELVIS_PCT)},
        "unfiltered_max_rms_diff_pct_of_peak": {"legs": _max_pct(per_raw, "legs"),
                                                "pelvis": _max_pct(per_raw, "pelvis")},
        "butterworth4_max_rms_diff_pct_of_peak": {"legs": _max_pct(per_bw, "legs"),
                                                  "pelvis": _max_pct(per_bw, "pelvis")},
        "gait10dof18musc": {"n_frames": int(t2.shape[0]),
                            "rms_diff_pct_of_peak": {k: v["rms_diff_pct_of_peak"] for k, v in per2.items()},
                            "max_rms_diff_pct_of_peak": {"legs": _max_pct(per2, "legs"),
                                                         "pelvis": _max_pct(per2, "pelvis")}},
        "processing": {"coordinates": "OpenSim ID-tool equivalent: odd-reflection pad n/2, quintic-spline "
                                      "resample at min dt, 3rd-order Butterworth fwd+bwd (first 3 samples kept), "
                                      "natural quintic interpolating spline derivatives",
                       "cutoff_hz": read_id_setup(folder / main.setup).cutoff_hz,
                       "loads": "natural cubic spline interpolation of force, COP and torque; body forces",
                       "engine": "opensim"},
        "seeds_unused": int(seeds),
    }
    write_json(out / "results.json", results)
    _write_report(out, results, time, tau, labels, reference)
    if not quiet:
        print(f"opensim-gait2354: max rms_diff_pct_of_peak legs {legs:.2e} % (floor {FLOOR_LEGS_PCT} %), "
              f"pelvis {pelvis:.2e} % (floor {FLOOR_PELVIS_PCT} %); without the 6 Hz low-pass: legs "
              f"{results['unfiltered_max_rms_diff_pct_of_peak']['legs']:.1f} %, pelvis "
              f"{results['unfiltered_max_rms_diff_pct_of_peak']['pelvis']:.1f} %; with a 4th-order Butterworth "
              f"instead: legs {results['butterworth4_max_rms_diff_pct_of_peak']['legs']:.1f} %, pelvis "
              f"{results['butterworth4_max_rms_diff_pct_of_peak']['pelvis']:.1f} %  -> {out / 'results.json'}")
    return results


def _write_report(out, results, time, tau, labels, reference):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [[lab, results["rms_diff_pct_of_peak"][lab], results["peak_abs_opensim"][lab]] for lab in labels]
    show = [lab for lab in labels if lab.endswith(("flexion_r_moment", "knee_angle_r_moment", "ankle_angle_r_moment",
                                                   "pelvis_ty_force"))]
    fig, axes = plt.subplots(1, len(show), figsize=(4 * len(show), 3.2))
    for ax, lab in zip(np.atleast_1d(axes), show):
        k = labels.index(lab)
        ax.plot(reference.time, reference.get(lab), "k-", lw=2, label="OpenSim ID tool")
        ax.plot(time, tau[:, k], "r--", lw=1.2, label="biodyn (OpenSimEngine)")
        ax.set_title(lab)
        ax.set_xlabel("time [s]")
    np.atleast_1d(axes)[0].legend(fontsize=8)
    fig.tight_layout()
    mx = results["max_rms_diff_pct_of_peak"]
    body = (f"<p>Max rms_diff_pct_of_peak: legs {mx['legs']:.3g} % (floor {FLOOR_LEGS_PCT} %), pelvis "
            f"{mx['pelvis']:.3g} % (floor {FLOOR_PELVIS_PCT} %). Without the 6 Hz low-pass: legs "
            f"{results['unfiltered_max_rms_diff_pct_of_peak']['legs']:.1f} %, pelvis "
            f"{results['unfiltered_max_rms_diff_pct_of_peak']['pelvis']:.1f} %; with biodyn's 4th-order "
            f"Butterworth instead of OpenSim's filter: legs "
            f"{results['butterworth4_max_rms_diff_pct_of_peak']['legs']:.1f} %, pelvis "
            f"{results['butterworth4_max_rms_diff_pct_of_peak']['pelvis']:.1f} %.</p>"
            + table_html(rows, header=["generalized force", "rms diff [% of peak]", "peak |OpenSim|"]))
    write_report(out / "report.html", title="OpenSim gait2354 inverse dynamics, reproduced by biodyn",
                 sections=[Section("Generalized forces vs OpenSim", body, [fig], ["right leg and pelvis_ty"])])
    plt.close(fig)
