"""Batch runs on Dask distributed: per-trial results, one summary table, a failing trial does not stop the others."""
from __future__ import annotations

import csv
import json
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

from biodyn.pipeline import run_batch, trial_files
from biodyn.pipeline import load_config
from biodyn.demo import write_demo_setup
from biodyn.pipeline import run_pipeline


@pytest.fixture(scope="module")
def trials(tmp_path_factory):
    root = tmp_path_factory.mktemp("batch")
    fast = {"inverse_dynamics": {"band_draws": 2}, "tracking": {"enabled": False}}
    setup = write_demo_setup(root / "a", duration_s=1.5, seed=1, **fast)
    write_demo_setup(root / "b", duration_s=1.5, seed=2, **fast)
    bad = root / "c" / "trial" / "broken.trc"
    bad.parent.mkdir(parents=True)
    text = (root / "a" / "trial" / "arm_swing.trc").read_text()
    bad.write_text(text[: len(text) // 2 - 7])  # cut in the middle of a row
    good = [root / "a" / "trial" / "arm_swing.trc", root / "b" / "trial" / "arm_swing.trc"]
    return root, setup, good, bad


def test_trial_files_are_found_beside_the_markers(trials):
    _, _, good, bad = trials
    f = trial_files(str(good[0]))
    assert Path(f["forces"]).name == "arm_swing_grf.mot" and Path(f["truth"]).name == "arm_swing_truth.mot"
    assert trial_files(str(bad)) == {"markers": str(bad), "forces": "", "truth": ""}


def test_batch_reports_a_failed_trial_and_runs_the_others(trials):
    root, setup, good, bad = trials
    res = run_batch(setup, [str(good[0]), str(bad), str(good[1])], out=root / "out", workers=2, quiet=True)
    assert not res.success and res.n_failed == 1
    assert [r["trial"] for r in res.rows] == ["arm_swing", "broken", "arm_swing_2"]
    assert [r["status"] for r in res.rows] == ["ok", "failed", "ok"]
    err = res.rows[1]["error"]
    assert err.startswith("InputFileError: ") and "broken.trc (line" in err
    assert "failed: broken" in res.message
    with open(res.summary_csv, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["status"] for r in rows] == ["ok", "failed", "ok"] and rows[1]["error"] == err
    summary = json.loads(res.summary_json.read_text())
    assert summary["n_trials"] == 3 and summary["n_failed"] == 1
    # each good trial's results are exactly those of a direct run of the same set-up on that trial
    for row, marker in ((res.rows[0], good[0]), (res.rows[2], good[1])):
        out_dir = Path(row["out_dir"])
        cfg = load_config(setup).replace(trial=trial_files(str(marker)))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            direct = run_pipeline(cfg, out=root / f"direct_{row['trial']}", quiet=True)
        batch_res = json.loads((out_dir / "results.json").read_text())
        assert batch_res["inverse_dynamics"] == json.loads(direct.results_path.read_text())["inverse_dynamics"]
        assert (out_dir / "report.html").exists()
        assert row["n_frames"] == 151 and row["methods"] == "top_down bottom_up optimal"


def test_batch_cli_exit_code_and_summary(trials):
    root, setup, good, bad = trials
    out = root / "cli_out"
    r = subprocess.run([sys.executable, "-m", "biodyn.cli", "batch", str(setup), str(good[0]), str(bad), "--workers",
                        "1", "--out", str(out), "--quiet"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 1, r.stderr
    rows = json.loads((out / "summary.json").read_text())["trials"]
    assert [x["status"] for x in rows] == ["ok", "failed"]


def test_batch_on_an_existing_scheduler_address(trials):
    """``--scheduler ADDRESS`` submits the same tasks to a cluster that outlives the batch."""
    from distributed import Client, LocalCluster

    root, setup, good, _ = trials
    with LocalCluster(n_workers=1, processes=True, threads_per_worker=1, dashboard_address=None) as cluster:
        res = run_batch(setup, [str(good[1])], out=root / "sched_out", scheduler=cluster.scheduler_address, quiet=True)
        assert res.success and res.rows[0]["status"] == "ok"
        with Client(cluster.scheduler_address) as c:  # the cluster is still there after the batch
            assert c.submit(lambda x: x + 1, 1).result() == 2


def test_a_batch_trial_of_the_track_layout_is_a_biodyn_id_folder(tmp_path):
    """run_trial_safely (what each Dask worker runs) with output.layout = "track": the trial is trial.reference."""
    from _id_directory import write_id_directory
    from biodyn.pipeline import config_to_dict, run_trial_safely, track_config

    ref = write_id_directory(tmp_path / "id", seconds=0.2)
    cfg = track_config(ref, drive="pd", dt=0.01)
    direct = run_pipeline(cfg.replace(report={"enabled": False}), out=tmp_path / "direct", quiet=True)
    other = track_config(write_id_directory(tmp_path / "other", seconds=0.1), drive="pd", dt=0.01)
    row = run_trial_safely(config_to_dict(other), str(ref), str(tmp_path / "batch"), base_dir=".", name="id",
                           report=False)
    assert row["status"] == "ok" and row["tracking_completed"] is True and row["error"] is None
    rec = json.loads((tmp_path / "batch" / "results.json").read_text())
    timings = ("wall_time_s", "integration_wall_time_s", "realtime_factor")
    assert rec["reference_directory"] == str(ref)  # the batch trial replaced the set-up's reference
    assert {k: v for k, v in rec.items() if k not in timings} == \
        {k: v for k, v in json.loads(json.dumps(direct.results)).items() if k not in timings}
