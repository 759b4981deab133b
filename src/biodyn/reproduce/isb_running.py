"""Known-answer check: bottom-up 2D inverse dynamics of van den Bogert's simulated running (ISB test data).

The data (``isb_vandenbogert_simulated_running_invdyn``, see its PROVENANCE.md) are the output of a computer
simulation of one running stride half (swing, then stance from sample 3001), 6001 samples at 10 kHz: hip, knee,
ankle and toe positions (m, x forward, y up), the ground reaction force (Fx, Fy) and the x of the centre of pressure
(on the ground, y = 0), and the *true* hip, knee and ankle moments. Nobody in this project made them.

Two cases are run through :func:`biodyn.dynamics.planar_segments.solve_chain_bottom_up` (foot → shank → thigh,
segment parameters from the provenance):

* **clean** — the noise-free 10 kHz data, no filter, 3-point centred second differences. Floor: RMS error ≤ 1 % of
  the peak |true moment| at each joint.
* **noisy 200 Hz** — a realistic lab case: every 50th sample (camera and plate sampled at 200 Hz), Gaussian noise of
  σ = 1 mm added to every marker coordinate (``numpy.random.default_rng(seed)``, seeds 0 … ``seeds``-1). The filter
  is chosen **without looking at the true moments**, by a rule fixed in advance:

  - a 4th-order zero-lag Butterworth (:func:`biodyn.signal.filter_butterworth`) whose net cut-off is chosen from the
    noisy markers of each trial by Winter's residual analysis (:func:`biodyn.signal.select_cutoff_residual`, the
    median of the eight per-coordinate cut-offs) — the marker data decide, as in a lab;
  - the *same* filter applied to the ground reaction force and to its moment about the lab origin (then the COP is
    implied), because filtering kinematics and forces with different cut-offs creates artefacts in the joint
    moments around impacts (van den Bogert & de Koning 1996; Kristianslund, Krosshaug & van den Bogert 2012).

  The reported figure is the mean over the seeds (spread and per-seed values are in the JSON). A sensitivity table
  over fixed cut-offs is computed afterwards *for information only*; it is not used to choose the filter.

Sign convention of the moments (checked against the true moments): the moment the distal segment receives from
the proximal one, about z = x × y, counterclockwise positive — hip flexor, knee extensor, ankle dorsiflexor
positive.

References
----------
van den Bogert, A.J., de Koning, J.J. (1996). On optimal filtering for inverse dynamic analysis. Proc. 9th Biennial
    Conf. Canadian Soc. Biomech., 214–215.
Kristianslund, E., Krosshaug, T., van den Bogert, A.J. (2012). Effect of low pass filtering on joint moments from
    inverse dynamics: implications for injury prevention. J. Biomech. 45, 666–671. doi:10.1016/j.jbiomech.2011.12.011
Winter, D.A. (2009). Biomechanics and Motor Control of Human Movement, 4th ed. Wiley. doi:10.1002/9780470549148
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from biodyn.datasets import dataset_path
from biodyn.dynamics.planar_segments import PlanarSegment, solve_chain_bottom_up
from biodyn.errors import ConfigError, DataNotFoundError, InputFileError, MissingChannelError
from biodyn.progress import progress_bar
from biodyn.report.figures import plot_joint_moments
from biodyn.report.html import Section, table_html, write_report
from biodyn.results import write_json
from biodyn.signal import filter_butterworth, select_cutoff_residual

__all__ = [
    "DATASET",
    "JOINTS",
    "FS_HZ",
    "ISB_SEGMENTS",
    "IsbRunningData",
    "load_isb_running",
    "compute_isb_moments",
    "compute_error_pct_of_peak",
    "downsample_with_noise",
    "process_noisy_trial",
    "run",
]

DATASET = "isb_vandenbogert_simulated_running_invdyn"
JOINTS = ("hip", "knee", "ankle")
FS_HZ = 10_000.0
_POINTS = ("hip", "knee", "ankle", "toe")

ISB_SEGMENTS = (
    PlanarSegment("foot", mass=1.00, inertia=0.0200, com_fraction=0.0, proximal_joint="ankle"),
    PlanarSegment("shank", mass=2.86, inertia=0.042996389, com_fraction=0.4334975, proximal_joint="knee"),
    PlanarSegment("thigh", mass=6.85, inertia=0.145361267, com_fraction=0.4323725, proximal_joint="hip"),
)
"""Foot (ankle → toe), shank (knee → ankle), thigh (hip → knee): mass [kg], inertia about the CM [kg·m²], CM
fraction from the proximal joint — the values of the data's PROVENANCE.md (BMC notebook GaitAnalysis2D)."""

FLOOR_PCT = 1.0
NOISE_SD_M = 1e-3
LAB_RATE_HZ = 200.0
_SENSITIVITY_CUTOFFS_HZ = (4.0, 6.0, 8.0, 10.0, 12.0, 15.0, 20.0)


@dataclass(frozen=True)
class IsbRunningData:
    """The ISB simulated-running trial.

    Attributes
    ----------
    time : (N,) ndarray
        [s], from 0.
    points : dict str -> (N, 2) ndarray
        ``hip, knee, ankle, toe`` positions [m], lab frame (x forward, y up).
    grf : (N, 2) ndarray
        Ground reaction force on the foot [N].
    cop_x : (N,) ndarray
        x of the centre of pressure [m] (y = 0); 0 in flight.
    true_moments : (N, 3) ndarray
        True hip, knee, ankle moments [N·m].
    true_force_magnitudes : (N, 3) ndarray
        True hip, knee, ankle joint-force magnitudes [N].
    fs_hz : float
    """

    time: np.ndarray
    points: dict
    grf: np.ndarray
    cop_x: np.ndarray
    true_moments: np.ndarray
    true_force_magnitudes: np.ndarray
    fs_hz: float


def _load_table(path: Path, ncols: int) -> np.ndarray:
    if not path.is_file():
        raise DataNotFoundError(f"{path} not found: the ISB running data set needs all.kin, all.frc, all.mom, "
                                f"all.fmg (pass --data DIR pointing at the {DATASET} folder)")
    a = np.loadtxt(path, ndmin=2)
    if a.shape[1] != ncols:
        raise InputFileError(path, f"expected {ncols} whitespace-separated columns, found {a.shape[1]}")
    if not np.all(np.isfinite(a)):
        row = int(np.argwhere(~np.isfinite(a))[0][0])
        raise InputFileError(path, "non-finite value", position=f"row {row}")
    return a


def load_isb_running(data=None, /) -> IsbRunningData:
    """Read the four files of the ISB simulated-running data set.

    Parameters
    ----------
    data : path-like, optional
        The data set folder; default ``biodyn.datasets.dataset_path("isb_vandenbogert_simulated_running_invdyn")``.

    Returns
    -------
    IsbRunningData
    """
    folder = Path(data) if data is not None else dataset_path(DATASET)
    kin = _load_table(folder / "all.kin", 8)
    frc = _load_table(folder / "all.frc", 3)
    mom = _load_table(folder / "all.mom", 3)
    fmg = _load_table(folder / "all.fmg", 3)
    n = kin.shape[0]
    for name, a in (("all.frc", frc), ("all.mom", mom), ("all.fmg", fmg)):
        if a.shape[0] != n:
            raise InputFileError(folder / name, f"expected {n} rows (as all.kin), found {a.shape[0]}")
    return IsbRunningData(
        time=np.arange(n) / FS_HZ,
        points={p: kin[:, 2 * i:2 * i + 2] for i, p in enumerate(_POINTS)},
        grf=frc[:, :2],
        cop_x=frc[:, 2],
        true_moments=mom,
        true_force_magnitudes=fmg,
        fs_hz=FS_HZ,
    )


def compute_isb_moments(points: dict, grf, /, *, cop_x=None, grf_moment=None, fs_hz: float):
    """Hip, knee and ankle moments and forces by bottom-up inverse dynamics.

    Parameters
    ----------
    points : dict str -> (N, 2) ndarray
        ``hip, knee, ankle, toe`` positions [m].
    grf : (N, 2) ndarray
        Ground reaction force on the foot [N].
    cop_x : (N,) ndarray, keyword-only
        x of the COP on the ground (y = 0) [m]; or give ``grf_moment`` instead.
    grf_moment : (N,) ndarray, keyword-only
        Moment of the ground reaction about the lab origin [N·m] (``cop_x · Fy`` for a force at ``(cop_x, 0)``).
    fs_hz : float, keyword-only

    Returns
    -------
    moments : (N, 3) ndarray
        Hip, knee, ankle moments [N·m] (on the distal segment, counterclockwise positive).
    forces : (N, 3, 2) ndarray
        Hip, knee, ankle joint forces on the distal segment [N], lab frame.
    """
    grf = np.asarray(grf, dtype=float)
    n = grf.shape[0]
    if (cop_x is None) == (grf_moment is None):
        raise ConfigError("compute_isb_moments: give exactly one of cop_x (force at the COP) or grf_moment (force at "
                          "the lab origin)")
    missing = [p for p in _POINTS if p not in points]
    if missing:
        raise MissingChannelError(f"compute_isb_moments: points needs the joint positions {', '.join(_POINTS)} "
                                  f"((N, 2) [m] each); missing {', '.join(missing)}")
    if cop_x is not None:
        point, free = np.column_stack([np.asarray(cop_x, dtype=float), np.zeros(n)]), None
    else:
        point, free = np.zeros((n, 2)), np.asarray(grf_moment, dtype=float)
    loads = solve_chain_bottom_up([points[p] for p in reversed(_POINTS)], segments=ISB_SEGMENTS, fs_hz=fs_hz,
                                  external_force=grf, external_point=point, external_moment=free)
    by_joint = {ld.joint: ld for ld in loads}
    moments = np.column_stack([by_joint[j].moment for j in JOINTS])
    forces = np.stack([by_joint[j].force for j in JOINTS], axis=1)
    return moments, forces


def compute_error_pct_of_peak(estimate, truth, /) -> dict:
    r"""RMS error of each joint's moment as a percentage of the peak |true moment| of that joint.

    Parameters
    ----------
    estimate, truth : (N, 3) ndarray
        Hip, knee, ankle moments [N·m].

    Returns
    -------
    dict
        ``{"hip", "knee", "ankle"}`` → :math:`100\,\sqrt{\overline{(M-M^*)^2}} / \max|M^*|` [%].
    """
    e = np.asarray(estimate) - np.asarray(truth)
    rms = np.sqrt(np.mean(e**2, axis=0))
    peak = np.max(np.abs(truth), axis=0)
    return {j: float(100.0 * rms[i] / peak[i]) for i, j in enumerate(JOINTS)}


def downsample_with_noise(data: IsbRunningData, /, *, rate_hz: float = LAB_RATE_HZ, noise_sd_m: float = NOISE_SD_M,
                          seed: int = 0):
    """Sample the trial at ``rate_hz`` (every k-th sample, as a camera would) and add Gaussian marker noise.

    Returns
    -------
    idx : (M,) ndarray of int
        Indices of the kept 10 kHz samples.
    points : dict str -> (M, 2) ndarray
        Noisy marker positions [m] (σ = ``noise_sd_m`` on every coordinate).
    """
    k = int(round(data.fs_hz / rate_hz))
    if k < 1 or abs(data.fs_hz / k - rate_hz) > 1e-9 * rate_hz:
        raise ValueError(f"rate_hz={rate_hz} must divide the data rate {data.fs_hz} Hz")
    idx = np.arange(0, data.time.size, k)
    rng = np.random.default_rng(seed)
    noisy = {p: data.points[p][idx] + rng.normal(0.0, noise_sd_m, size=(idx.size, 2)) for p in _POINTS}
    return idx, noisy


def process_noisy_trial(data: IsbRunningData, /, *, seed: int, rate_hz: float = LAB_RATE_HZ,
                        noise_sd_m: float = NOISE_SD_M, cutoff_hz: float | None = None) -> dict:
    """One noisy 200 Hz trial through the lab pipeline (residual-analysis cut-off unless ``cutoff_hz`` is given).

    Returns
    -------
    dict
        ``moments`` (M, 3), ``truth`` (M, 3), ``time`` (M,), ``cutoff_hz``, ``error_pct`` (per joint).
    """
    idx, noisy = downsample_with_noise(data, rate_hz=rate_hz, noise_sd_m=noise_sd_m, seed=seed)
    raw = np.column_stack([noisy[p] for p in _POINTS])
    if cutoff_hz is None:
        cutoff_hz = select_cutoff_residual(raw, fs_hz=rate_hz).cutoff_hz
    filt = filter_butterworth(raw, cutoff_hz=cutoff_hz, fs_hz=rate_hz)
    points = {p: filt[:, 2 * i:2 * i + 2] for i, p in enumerate(_POINTS)}
    grf = data.grf[idx]
    wrench = np.column_stack([grf, data.cop_x[idx] * grf[:, 1]])
    wrench_f = filter_butterworth(wrench, cutoff_hz=cutoff_hz, fs_hz=rate_hz)
    moments, _ = compute_isb_moments(points, wrench_f[:, :2], grf_moment=wrench_f[:, 2], fs_hz=rate_hz)
    truth = data.true_moments[idx]
    return {"moments": moments, "truth": truth, "time": data.time[idx], "cutoff_hz": float(cutoff_hz),
            "error_pct": compute_error_pct_of_peak(moments, truth)}


def _summarise(trials: list) -> dict:
    per = {j: [t["error_pct"][j] for t in trials] for j in JOINTS}
    return {"mean": {j: float(np.mean(v)) for j, v in per.items()},
            "std": {j: float(np.std(v, ddof=1)) if len(v) > 1 else 0.0 for j, v in per.items()},
            "per_seed": per}


def _write_report(out: Path, data: IsbRunningData, clean_moments, noisy_trials, results) -> Path:
    labels = list(JOINTS)
    fig_clean = plot_joint_moments(data.time, {"bottom_up": clean_moments}, labels=labels, truth=data.true_moments)
    stack = np.stack([t["moments"] for t in noisy_trials])
    mean = stack.mean(axis=0)
    sd = stack.std(axis=0, ddof=1) if len(noisy_trials) > 1 else None
    fig_noisy = plot_joint_moments(noisy_trials[0]["time"], {"bottom_up": mean}, labels=labels,
                                   sigma=None if sd is None else {"bottom_up": sd}, truth=noisy_trials[0]["truth"])
    clean = results["moment_rms_error_pct_of_peak"]
    noisy = results["noisy_200hz"]
    spread = results["noisy_200hz_spread"]["std"]
    rows = [[j, results["peak_true_moment_Nm"][j], clean[j], noisy[j], spread[j]] for j in JOINTS]
    table = table_html(rows, header=["joint", "peak |true| [N·m]", "clean 10 kHz error [% of peak]",
                                     "noisy 200 Hz error [% of peak] (mean)", "sd over seeds"])
    floor = "".join(
        f'<li>{j}: {clean[j]:.3f} % ≤ {FLOOR_PCT} % <span class="{"pass" if clean[j] <= FLOOR_PCT else "fail"}">'
        f'{"met" if clean[j] <= FLOOR_PCT else "NOT met"}</span></li>' for j in JOINTS)
    sens = results["noisy_200hz_sensitivity_for_information"]
    sens_rows = [[f"{fc:g}", *(sens[f"{fc:g}"][j] for j in JOINTS)] for fc in _SENSITIVITY_CUTOFFS_HZ]
    sections = [
        Section("Results", table + f"<p>Floor (clean data):</p><ul>{floor}</ul>"
                f"<p>Noisy case: {results['noisy_200hz_filter']['description']}</p>"),
        Section("Clean 10 kHz data: true vs bottom-up", figures=[fig_clean],
                captions=["Joint moments, true (dashed) and bottom-up inverse dynamics (no filter)."]),
        Section("Noisy 200 Hz data (1 mm marker noise)", figures=[fig_noisy],
                captions=[f"Mean over {len(noisy_trials)} noise seeds, band ±2 sd; true moments dashed."]),
        Section("Sensitivity to the cut-off (for information; not used to choose the filter)",
                table_html(sens_rows, header=["cut-off [Hz] (markers and GRF)", *[f"{j} [% of peak]" for j in JOINTS]])
                + f"<p>Mean over {results['noisy_200hz_filter']['n_seeds']} seeds. Without noise, at 200 Hz and the "
                f"mean chosen cut-off, the errors are "
                + ", ".join(f"{j} {results['noise_free_200hz_same_filter'][j]:.2f} %" for j in JOINTS)
                + ": the part of the error due to sampling and filter distortion (impact) rather than noise.</p>"),
    ]
    intro = ("<p>Known-answer check on van den Bogert's simulated running (ISB inverse-dynamics test data, via "
             "demotu/BMC): bottom-up 2D Newton–Euler inverse dynamics foot → shank → thigh with the ground "
             "reaction at the centre of pressure, compared with the simulation's true joint moments.</p>")
    return write_report(out / "report.html", title="ISB simulated running: inverse dynamics vs truth",
                        sections=sections, intro_html=intro)


def run(*, out, data=None, seeds: int = 20, quiet: bool = False) -> dict:
    """Run both cases, write ``OUT/results.json`` and ``OUT/report.html``, and return the results.

    Parameters
    ----------
    out : path-like
        Output directory (created).
    data : path-like, optional
        Data set folder (default: the shared ``isb_vandenbogert_simulated_running_invdyn``).
    seeds : int
        Number of noise seeds of the 200 Hz case (seeds 0 … seeds-1). Default 20.
    quiet : bool
        No printed summary.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    seeds = max(1, int(seeds))
    d = load_isb_running(data)
    clean_moments, clean_forces = compute_isb_moments(d.points, d.grf, cop_x=d.cop_x, fs_hz=d.fs_hz)
    clean = compute_error_pct_of_peak(clean_moments, d.true_moments)
    force_err = np.sqrt(np.mean((np.linalg.norm(clean_forces, axis=2) - d.true_force_magnitudes) ** 2, axis=0))
    trials = [process_noisy_trial(d, seed=s) for s in progress_bar(range(seeds), description="isb-running: noisy "
                                                                   "trials (seeds)", quiet=quiet)]
    summary = _summarise(trials)
    cutoffs = [t["cutoff_hz"] for t in trials]
    sensitivity = {}
    for fc in progress_bar(_SENSITIVITY_CUTOFFS_HZ, description="isb-running: cut-off sensitivity", quiet=quiet):
        errs = [process_noisy_trial(d, seed=s, cutoff_hz=fc)["error_pct"] for s in range(seeds)]
        sensitivity[f"{fc:g}"] = {j: float(np.mean([e[j] for e in errs])) for j in JOINTS}
    bias = process_noisy_trial(d, seed=0, noise_sd_m=0.0, cutoff_hz=float(np.mean(cutoffs)))["error_pct"]
    results = {
        "dataset": DATASET,
        "n_samples": int(d.time.size),
        "fs_hz": d.fs_hz,
        "segments": [{"name": s.name, "mass_kg": s.mass, "inertia_kgm2": s.inertia, "com_fraction": s.com_fraction}
                     for s in ISB_SEGMENTS],
        "sign_convention": "moment on the distal segment about z = x × y (x forward, y up), counterclockwise "
                           "positive: hip flexor, knee extensor, ankle dorsiflexor positive",
        "peak_true_moment_Nm": {j: float(np.max(np.abs(d.true_moments[:, i]))) for i, j in enumerate(JOINTS)},
        "moment_rms_error_pct_of_peak": clean,
        "moment_rms_error_Nm": {j: float(np.sqrt(np.mean((clean_moments[:, i] - d.true_moments[:, i]) ** 2)))
                                for i, j in enumerate(JOINTS)},
        "joint_force_magnitude_rms_error_N": {j: float(force_err[i]) for i, j in enumerate(JOINTS)},
        "clean_processing": "no filter; 3-point centred second differences at 10 kHz, one-sided at the ends",
        "floor_pct": FLOOR_PCT,
        "floor_met": {j: bool(clean[j] <= FLOOR_PCT) for j in JOINTS},
        "noisy_200hz": summary["mean"],
        "noisy_200hz_spread": {"std": summary["std"], "per_seed": summary["per_seed"]},
        "noisy_200hz_filter": {
            "description": ("4th-order zero-lag Butterworth; net cut-off chosen per trial from the noisy markers by "
                            "Winter's residual analysis (median of the 8 per-coordinate cut-offs), chosen without "
                            "the true moments; the same cut-off applied to Fx, Fy and the GRF moment about the lab "
                            "origin (Kristianslund et al. 2012, doi:10.1016/j.jbiomech.2011.12.011); 3-point "
                            "centred second differences"),
            "cutoff_hz_mean": float(np.mean(cutoffs)),
            "cutoff_hz_range": [float(np.min(cutoffs)), float(np.max(cutoffs))],
            "rate_hz": LAB_RATE_HZ,
            "marker_noise_sd_m": NOISE_SD_M,
            "n_seeds": seeds,
            "seeds": list(range(seeds)),
        },
        "noisy_200hz_sensitivity_for_information": sensitivity,
        "noise_free_200hz_same_filter": bias,
    }
    write_json(out / "results.json", results)
    _write_report(out, d, clean_moments, trials, results)
    if not quiet:
        print(f"ISB simulated running ({d.time.size} samples at {d.fs_hz:g} Hz) -> {out}")
        print(f"{'joint':6s} {'clean [%peak]':>14s} {'noisy 200 Hz [%peak]':>22s}")
        for j in JOINTS:
            print(f"{j:6s} {clean[j]:14.3f} {summary['mean'][j]:15.2f} ± {summary['std'][j]:.2f}")
        print(f"floor ≤ {FLOOR_PCT} % (clean): {'met' if all(results['floor_met'].values()) else 'NOT met'}; "
              f"noisy cut-off {np.mean(cutoffs):.1f} Hz (residual analysis)")
    return results
