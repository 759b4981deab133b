"""``biodyn bench batch --json FILE``: speed-up of a Dask batch with 2 workers over 1 worker.

All runs happen in this process, on the same trials, interleaved (1 worker, 2 workers, repeated): eight synthetic
arm-swing trials (:mod:`biodyn.synthetic`, different noise seeds, 8 s each) through the full pipeline (IK, three
inverse-dynamics methods with Monte-Carlo bands, three tracking drives at 1 ms, results.json and report.html) —
CPU-bound work of a few seconds per trial, so scheduling overhead is small. Each cluster (``processes=True,
threads_per_worker=1``) is started and its workers warmed up (imports) before the clock starts; only the batch
itself is timed.

Writes ``{"speedup_2_workers": t1 / t2, "floor": 1.7, ...}``.
"""
from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

from biodyn.demo import write_demo_setup
from biodyn.errors import ConfigError
from biodyn.pipeline import run_batch
from biodyn.results import write_json

__all__ = ["run", "measure_batch_speedup", "FLOOR"]

#: Required speed-up of 2 workers over 1 (issue 5).
FLOOR = 1.7


def _warm_up() -> bool:
    # run in each Dask worker before the clock starts: these imports are the warm-up, so they stay here
    import matplotlib.figure  # noqa: F401
    import pinocchio  # noqa: F401
    import scipy.interpolate  # noqa: F401

    import biodyn.pipeline  # noqa: F401
    import biodyn.report.pipeline_report  # noqa: F401
    import biodyn.simulation  # noqa: F401

    return True


def _time_batch(setup: Path, trials: list, out: Path, workers: int) -> float:
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=workers, processes=True, threads_per_worker=1, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        client.run(_warm_up)
        t0 = time.perf_counter()
        res = run_batch(setup, trials, out=out, client=client, quiet=True)
        wall = time.perf_counter() - t0
    if not res.success:
        raise RuntimeError(f"benchmark batch failed: {res.message}: {[r['error'] for r in res.rows if r['error']]}")
    return wall


def measure_batch_speedup(*, n_trials: int = 8, duration_s: float = 8.0, repeats: int = 2, workdir=None) -> dict:
    """Time the same batch on a 1-worker and a 2-worker local cluster.

    Parameters
    ----------
    n_trials : int, keyword-only
        Number of trials (>= 8 for the issue's figure).
    duration_s : float, keyword-only
        Length of each synthetic trial [s] (sets the work per trial).
    repeats : int, keyword-only
        Timings per worker count, interleaved (1, 2, 1, 2 ...); the fastest of each is kept, which filters out
        bursts of load from other processes on the machine.
    workdir : str or Path, keyword-only
        Where to write the trials and outputs (default: a temporary directory).

    Returns
    -------
    dict
        ``speedup_2_workers``, ``wall_1_worker_s``, ``wall_2_workers_s``, ``n_trials``, ``mean_trial_s``, ``floor``.
    """
    import json

    if n_trials < 1:
        raise ConfigError(f"n_trials must be >= 1, found {n_trials!r}")

    with tempfile.TemporaryDirectory(prefix="biodyn-bench-batch-") as tmp:
        root = Path(workdir) if workdir else Path(tmp)
        trials = []
        setup = None
        for k in range(n_trials):
            s = write_demo_setup(root / f"t{k}", duration_s=duration_s, seed=1000 + k)
            setup = setup or s
            trials.append(str(root / f"t{k}" / "trial" / "arm_swing.trc"))
        # each trial named arm_swing.trc: run_batch makes the names unique (arm_swing, arm_swing_2, ...)
        assert setup is not None  # n_trials >= 1
        load_before = os.getloadavg()[0]
        times: dict = {1: [], 2: []}
        for _ in range(max(1, repeats)):
            for w in (1, 2):
                times[w].append(_time_batch(setup, trials, root / f"out{w}", w))
        t1, t2 = min(times[1]), min(times[2])
        load_after = os.getloadavg()[0]
        rows = json.loads((root / "out2" / "summary.json").read_text())["trials"]
        rows1 = json.loads((root / "out1" / "summary.json").read_text())["trials"]
    # busy fraction of the workers in the last run of each: Σ trial wall time / (workers × batch wall time); near 1
    # means the scheduler adds nothing and a speed-up below 2 comes from the CPUs being shared with other processes
    busy1 = sum(r["wall_time_s"] for r in rows1) / times[1][-1]
    busy2 = sum(r["wall_time_s"] for r in rows) / (2 * times[2][-1])
    return {"speedup_2_workers": t1 / t2, "wall_1_worker_s": t1, "wall_2_workers_s": t2, "n_trials": n_trials,
            "all_walls_s": {"1": times[1], "2": times[2]}, "worker_busy_fraction": {"1": busy1, "2": busy2},
            "trial_duration_s": duration_s, "mean_trial_s": sum(r["wall_time_s"] for r in rows) / len(rows),
            "floor": FLOOR, "meets_floor": t1 / t2 >= FLOOR, "cpu_count": os.cpu_count(),
            # other processes on the machine compete with the workers: the 1-minute load average is recorded so a
            # low ratio on a busy machine can be told from a scheduling problem
            "load_average_1min_before": load_before, "load_average_1min_after": load_after}


def run(*, json_path, quiet: bool = False) -> dict:
    """Entry point of ``biodyn bench batch``: measure, print and write the ratios to ``json_path``.

    Parameters
    ----------
    json_path : str or Path, keyword-only
        Where to write the figures (JSON).
    quiet : bool, keyword-only
        Do not print the summary line.

    Returns
    -------
    dict
        What :func:`measure_batch_speedup` measured.
    """
    res = measure_batch_speedup()
    write_json(json_path, res)
    if not quiet:
        print(f"batch of {res['n_trials']} trials: 1 worker {res['wall_1_worker_s']:.2f} s, 2 workers "
              f"{res['wall_2_workers_s']:.2f} s -> speedup_2_workers = {res['speedup_2_workers']:.3f} "
              f"(floor {FLOOR}; {'met' if res['meets_floor'] else 'NOT met'}); mean trial of the last 2-worker run "
              f"{res['mean_trial_s']:.2f} s; "
              f"workers busy {res['worker_busy_fraction']['1']:.2f} / {res['worker_busy_fraction']['2']:.2f}; "
              f"load average {res['load_average_1min_before']:.2f} -> {res['load_average_1min_after']:.2f} on "
              f"{res['cpu_count']} CPUs")
    return res
