"""Many trials through one set-up, in parallel on Dask distributed (``biodyn batch SETUP.toml TRIAL...``).

Each trial runs the whole pipeline (:func:`biodyn.pipeline.run_pipeline`) in its own worker process and writes
``OUT/<trial>/results.json`` (and ``report.html``); the batch writes one summary table, ``OUT/summary.csv`` and
``OUT/summary.json``, with a row per trial. A failing trial is caught *in the worker*: its row says
``status = "failed"`` with the error type and message (or, for a run that completed without success — a method
that did not run, a failed task check — the reasons of :func:`biodyn.pipeline.list_failures`), and the other
trials go on.

By default a :class:`distributed.LocalCluster` with ``processes=True, threads_per_worker=1`` is started for the
batch and closed afterwards (the pipeline is CPU-bound numpy/Pinocchio code: one process per core); with
``scheduler="tcp://host:8786"`` the same tasks are submitted to an existing cluster.
"""
from __future__ import annotations

import csv
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

from biodyn.errors import ConfigError
from biodyn.pipeline._config import PipelineConfig, config_to_dict, load_config, parse_config
from biodyn.progress import progress_bar
from biodyn.results import Result, write_json

__all__ = ["BatchResult", "run_batch", "run_trial_safely", "trial_files", "SUMMARY_COLUMNS"]

#: Columns of ``summary.csv`` (the JSON rows carry the same keys).
SUMMARY_COLUMNS = ("trial", "status", "error", "wall_time_s", "n_frames", "duration_s", "methods",
                   "residual_grades", "residual_method", "max_residual_force_N", "max_residual_moment_Nm",
                   "tracking_completed", "out_dir")


@dataclass(frozen=True)
class BatchResult(Result):
    """Outcome of a batch.

    Attributes
    ----------
    rows : list of dict
        One summary row per trial, in the order given (keys: :data:`SUMMARY_COLUMNS`).
    n_failed : int
    wall_time_s : float
        Time of the whole batch, cluster start excluded [s].
    summary_csv, summary_json : Path
    """

    rows: list = field(default_factory=list)
    n_failed: int = 0
    wall_time_s: float = float("nan")
    summary_csv: Path | None = None
    summary_json: Path | None = None


def _trial_name(trial: str, index: int, used: set) -> str:
    stem = Path(trial).stem or f"trial{index}"
    name = stem
    k = 2
    while name in used:
        name = f"{stem}_{k}"
        k += 1
    used.add(name)
    return name


def trial_files(markers: str, /) -> dict:
    """The files of one batch trial: the marker file and the force/truth files found beside it.

    Parameters
    ----------
    markers : str
        The trial's marker file (.trc or .c3d).

    Returns
    -------
    dict
        ``{"markers", "forces", "truth"}`` for :meth:`PipelineConfig.replace` (``""`` when absent).

    Notes
    -----
    For ``DIR/<stem>.trc`` the forces are ``DIR/<stem>.mot`` or ``DIR/<stem>_grf.mot`` (first found), the truth
    (synthetic trials) ``DIR/<stem>_truth.mot``; a ``.c3d`` carries its own plates. The set-up's ``trial.markers``,
    ``forces`` and ``truth`` are replaced by these; every other key of the set-up applies to all trials.
    """
    p = Path(markers)
    out = {"markers": str(p), "forces": "", "truth": ""}
    if p.suffix.lower() != ".c3d":
        for cand in (p.with_suffix(".mot"), p.with_name(p.stem + "_grf.mot")):
            if cand.exists():
                out["forces"] = str(cand)
                break
    truth = p.with_name(p.stem + "_truth.mot")
    if truth.exists():
        out["truth"] = str(truth)
    return out


def run_trial_safely(config: dict, trial: str, out_dir: str, /, *, base_dir: str, name: str,
                     report: bool = True) -> dict:
    """Run one trial of a batch and return its summary row; never raises (the error goes into the row).

    Parameters
    ----------
    config : dict
        The set-up as plain data (:func:`biodyn.pipeline._config.config_to_dict`), cheap to send to a worker.
    trial : str
        Marker file of the trial, absolute (its force and truth files are found beside it, :func:`trial_files`); with
        ``output.layout = "track"`` a ``biodyn id`` output folder (``trial.reference``).
    out_dir : str
        Directory of this trial's outputs.
    base_dir : str, keyword-only
        Directory the set-up's relative paths resolve against.
    name : str, keyword-only
        Trial name in the summary.
    report : bool, keyword-only
        Write the HTML report (results.json is always written).

    Returns
    -------
    dict
        A row with the keys of :data:`SUMMARY_COLUMNS`.
    """
    import warnings

    from biodyn.pipeline._stages import run_pipeline

    t0 = time.perf_counter()
    row: dict[str, Any] = {k: None for k in SUMMARY_COLUMNS}
    row.update(trial=name, out_dir=str(out_dir))
    try:
        cfg = parse_config(config, base_dir=base_dir)
        files = {"reference": trial} if cfg.output.layout == "track" else trial_files(trial)  # a biodyn id folder
        cfg = cfg.replace(trial=files, report={"enabled": report and cfg.report.enabled})
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = run_pipeline(cfg, out=Path(out_dir), quiet=True)
        row.update(res.summary)
        row["status"] = "ok" if res.success else "failed"
        if not res.success:
            row["error"] = res.message
    except Exception as exc:  # a failing trial must not stop the batch: report it in its row
        row["status"] = "failed"
        row["error"] = f"{type(exc).__name__}: {exc}"
    row["wall_time_s"] = time.perf_counter() - t0
    return row


def _write_summary(rows: list, out: Path) -> tuple[Path, Path]:
    csv_path, json_path = out / "summary.csv", out / "summary.json"
    with open(csv_path, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=SUMMARY_COLUMNS, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in SUMMARY_COLUMNS})
    write_json(json_path, {"trials": rows, "n_trials": len(rows),
                           "n_failed": sum(r["status"] != "ok" for r in rows)})
    return csv_path, json_path


def run_batch(setup, trials: Sequence[str], /, *, out, workers: int = 2, scheduler: str | None = None,
              quiet: bool = False, report: bool = True, client=None) -> BatchResult:
    """Run every trial through the set-up on Dask distributed.

    Parameters
    ----------
    setup : str, Path or PipelineConfig
        The set-up file (or an already loaded set-up).
    trials : sequence of str
        Marker files (paths relative to the current directory or absolute); forces and truth are found beside each
        (:func:`trial_files`). With ``output.layout = "track"``: ``biodyn id`` output folders, each tracked as
        ``biodyn track --reference`` tracks it.
    out : str or Path, keyword-only
        Output directory: one sub-directory per trial plus ``summary.csv`` / ``summary.json``.
    workers : int, keyword-only
        Worker processes of the local cluster (ignored with ``scheduler`` or ``client``).
    scheduler : str, keyword-only
        Address of an existing Dask scheduler (``"tcp://10.0.0.5:8786"``); default: start a LocalCluster.
    quiet : bool, keyword-only
        No progress bar.
    report : bool, keyword-only
        Write each trial's HTML report.
    client : distributed.Client, keyword-only
        Use this client (and leave it open), e.g. to time several batches on one cluster.

    Returns
    -------
    BatchResult
        ``success`` is False when any trial failed; ``message`` names them.
    """
    from distributed import Client, LocalCluster, as_completed

    cfg = setup if isinstance(setup, PipelineConfig) else load_config(setup)
    if not trials:
        raise ConfigError("biodyn batch needs at least one trial file after the set-up file")
    if workers < 1:
        raise ConfigError(f"--workers must be >= 1, found {workers}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    used: set = set()
    names = [_trial_name(t, i, used) for i, t in enumerate(trials)]
    data = config_to_dict(cfg)
    cluster = None
    own_client = client is None
    if own_client:
        if scheduler:
            client = Client(scheduler)
        else:
            cluster = LocalCluster(n_workers=workers, processes=True, threads_per_worker=1, dashboard_address=None)
            client = Client(cluster)
    try:
        t0 = time.perf_counter()
        futures = [client.submit(run_trial_safely, data, str(Path(t).resolve()), str(out / n),
                                 base_dir=cfg.base_dir, name=n, report=report, pure=False, key=f"biodyn-trial-{n}-{i}")
                   for i, (t, n) in enumerate(zip(trials, names))]
        by_key = {}
        for fut in progress_bar(as_completed(futures), description="batch", quiet=quiet, total=len(futures)):
            by_key[fut.key] = fut.result()
        rows = [by_key[f.key] for f in futures]
        wall = time.perf_counter() - t0
    finally:
        if own_client:
            client.close()
            if cluster is not None:
                cluster.close()
    csv_path, json_path = _write_summary(rows, out)
    failed = [r["trial"] for r in rows if r["status"] != "ok"]
    msg = (f"{len(rows) - len(failed)} of {len(rows)} trials succeeded"
           + (f"; failed: {', '.join(failed)} (see {json_path})" if failed else ""))
    return BatchResult(success=not failed, message=msg, rows=rows, n_failed=len(failed), wall_time_s=wall,
                       summary_csv=csv_path, summary_json=json_path)
