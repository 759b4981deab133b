"""``biodyn reproduce contact-gait``: forward dynamics of subject01_walk1 with foot–ground contact (issue 13).

Chain (all on ``opensim_subject01_walk1``, 72.6 kg, 1.8034 m):

1. ``biodyn id --model 18seg`` (markers, static calibration, bottom-up ID) → the reference folder;
2. the contact spheres fitted to its measured ground reactions (:func:`~biodyn.dynamics.contact_fit.fit_contact_model`
   on every third frame with :data:`~biodyn.pipeline._contact_track.GAIT_FIT_OPTIONS`: heel and mid-foot spheres and
   the metatarsal-head spheres on the hindfoot, a toe sphere on the forefoot, one belt speed fitted for both feet,
   Coulomb μ and transition velocity per sphere, dissipation bounded to 1.5–5 s/m so that the simulation does not
   bounce) and evaluated on every frame with the fitted belt → ``contact_fit`` (GRF RMS in % BW per foot and axis,
   COP RMS);
3. forward simulation of the right gait cycle (heel strike to heel strike), implicit trapezoidal rule at 1 ms, the
   contact model supplying the ground reactions on the fitted belt (friction
   :data:`~biodyn.pipeline._contact_track.TRACKING_FRICTION`),
   the joint torques and the penalised pelvis residuals from the per-step QP of
   :class:`~biodyn.simulation.contact_tracking.ContactQPDrive` → ``tracking``.

Axes as OpenSim's ground: x antero-posterior, y vertical, z medio-lateral. ``floors`` states each of the issue's
floors with its measured value and whether it is met; the run exits 0 either way (the numbers are the result), with
``floors_met`` false when one is not.
"""
from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from biodyn.datasets import dataset_path
from biodyn.dynamics.contact import write_contact_model_toml
from biodyn.dynamics.contact_fit import (
    compute_contact_fit_report,
    evaluate_contact_model,
    fit_contact_model,
    read_contact_reference,
)
from biodyn.pipeline._contact_track import (
    GAIT_FIT_OPTIONS,
    _residual_peaks,
    contact_tracking_figures,
    simulate_contact_gait,
)
from biodyn.pipeline._id import run_id
from biodyn.progress import progress_counter
from biodyn.report.html import Section, table_html, write_report
from biodyn.results import write_json

__all__ = ["DATASET", "FLOORS", "compute_contact_gait", "run"]

DATASET = "opensim_subject01_walk1"
#: issue 13's floors (parts 2 and 3)
FLOORS = {"contact_fit.grf_rms_pct_bw.y": 10.0, "contact_fit.grf_rms_pct_bw.x": 5.0,
          "contact_fit.grf_rms_pct_bw.z": 5.0, "contact_fit.cop_rms_m": 0.03,
          "tracking.max_position_error_m": 0.02, "tracking.max_orientation_error_rad": float(np.radians(3.0)),
          "tracking.residual_force_rms_pct_bw": 5.0, "tracking.residual_moment_rms_Nm": 10.0,
          "tracking.grf_rms_pct_bw.y": 10.0}
#: the contact fit's options (:data:`~biodyn.pipeline._contact_track.GAIT_FIT_OPTIONS`)
FIT_OPTIONS = GAIT_FIT_OPTIONS


def _floors(cf, tr) -> dict:
    out = {}
    for side in ("right", "left"):
        for ax in "xyz":
            k = f"contact_fit.grf_rms_pct_bw.{ax}"
            v = cf["grf_rms_pct_bw"][side][ax]
            out[f"{k} ({side})"] = {"value": v, "floor": FLOORS[k], "met": v <= FLOORS[k]}
        v = cf["cop_rms_m"][side]
        out[f"contact_fit.cop_rms_m ({side})"] = {"value": v, "floor": FLOORS["contact_fit.cop_rms_m"],
                                                  "met": v <= FLOORS["contact_fit.cop_rms_m"]}
    out["tracking.completed"] = {"value": tr["completed"], "floor": True, "met": bool(tr["completed"])}
    for k in ("max_position_error_m", "max_orientation_error_rad", "residual_force_rms_pct_bw",
              "residual_moment_rms_Nm"):
        v = tr[k]
        out[f"tracking.{k}"] = {"value": v, "floor": FLOORS[f"tracking.{k}"], "met": v <= FLOORS[f"tracking.{k}"]}
    v = tr["grf_rms_pct_bw"]["y"]
    out["tracking.grf_rms_pct_bw.y"] = {"value": v, "floor": 10.0, "met": v <= 10.0}
    return out


def compute_contact_gait(data=None, /, *, workdir, every: int = 3, quiet: bool = True):
    """Run the chain (module docstring) with its files in ``workdir``; returns ``(results, tracking result)``."""
    folder = Path(data) / DATASET if data is not None else dataset_path(DATASET)
    exp = folder / "experimental"
    idd = Path(workdir) / "id"
    run_id(model="18seg", markers=exp / "subject01_walk1.trc", static=exp / "subject01_static.trc",
           grf=exp / "subject01_walk1_grf.mot", height_m=1.8034, mass_kg=72.6, method="bottom-up", out=idd,
           quiet=True)
    ref = read_contact_reference(idd)
    fitted = fit_contact_model(ref.decimated(every), **FIT_OPTIONS)
    keep_belt = FIT_OPTIONS.get("belt_range_m_s", 0.0) > 0
    fit = evaluate_contact_model(fitted.contact, ref, keep_belt=keep_belt)
    cf = compute_contact_fit_report(fit)["contact_fit"]
    write_contact_model_toml(Path(workdir) / "contact_model.toml", fitted.contact)
    res, _, info = simulate_contact_gait(idd, fitted.contact, dt=1e-3, keep_belt=keep_belt)
    s = res.summary
    tracking = {k: s[k] for k in ("completed", "max_position_error_m", "max_orientation_error_rad",
                                  "residual_force_rms_pct_bw", "residual_moment_rms_Nm", "grf_rms_pct_bw",
                                  "realtime_factor")}
    results: dict[str, Any] = {
        "dataset": DATASET, "axes": "OpenSim ground: x antero-posterior, y vertical, z medio-lateral",
        "contact_fit": {"grf_rms_pct_bw": cf["grf_rms_pct_bw"], "cop_rms_m": cf["cop_rms_m"]},
        "tracking": tracking,
        "contact_fit_details": {k: v for k, v in cf.items() if k not in ("grf_rms_pct_bw", "cop_rms_m")}
        | {"fitted_on_every_nth_frame": every,
           "fit_options": {k: list(v) if isinstance(v, tuple) else v for k, v in FIT_OPTIONS.items()}},
        "tracking_details": {k: v for k, v in s.items() if k not in tracking} | info
        | {"residual_peaks": _residual_peaks(res)},
    }
    results["floors"] = _floors(results["contact_fit"], tracking)
    results["floors_met"] = all(f["met"] for f in results["floors"].values())
    return results, res


def run(*, out, data=None, seeds=1, quiet=False):
    """Entry point of ``biodyn reproduce contact-gait``.

    Writes ``OUT/results.json``, ``OUT/contact_model.toml`` and ``OUT/report.html``.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with progress_counter(description="contact-gait: id, contact fit, tracking (stages)", total=1,
                          quiet=quiet) as stage:
        with tempfile.TemporaryDirectory() as work:
            results, res = compute_contact_gait(data, workdir=work)
            (out / "contact_model.toml").write_bytes((Path(work) / "contact_model.toml").read_bytes())
        stage()
    results["seeds_unused"] = int(seeds)
    write_json(out / "results.json", results)
    rows = [[k, f["value"], f["floor"], "yes" if f["met"] else "NO"] for k, f in results["floors"].items()]
    write_report(out / "report.html", title="biodyn reproduce contact-gait", sections=[
        Section("Floors of issue 13", table_html(rows, header=["quantity", "measured", "floor", "met"])),
        Section("Simulated vs measured ground reactions, residuals", "", contact_tracking_figures(res),
                ["Right foot.", "Left foot.", "Pelvis residuals and tracking errors."])])
    if not quiet:
        t = results["tracking"]
        print(f"contact-gait: fit GRF y {results['contact_fit']['grf_rms_pct_bw']['right']['y']:.1f} / "
              f"{results['contact_fit']['grf_rms_pct_bw']['left']['y']:.1f} % BW; tracking "
              f"{'completed' if t['completed'] else 'stopped'}, lumbar {100 * t['max_position_error_m']:.2f} cm, "
              f"residual {t['residual_force_rms_pct_bw']:.2f} % BW / {t['residual_moment_rms_Nm']:.2f} N·m, GRF y "
              f"{t['grf_rms_pct_bw']['y']:.1f} % BW; floors met: {results['floors_met']} -> {out / 'results.json'}")
    return results
