"""The pipeline end to end: set-up TOML, stages, results against the known truth, demo, report in a real browser."""
from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import tomllib
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from _trials import write_trial
from biodyn.pipeline import PipelineConfig, format_config, load_config, parse_config
from biodyn.errors import ConfigError
from biodyn.pipeline import compute_uncertainty_bands, get_backend, read_trial, run_pipeline
from biodyn.progress import progress_bar
from _tiers import examples


# ------------------------------------------------------------------------------------------------ set-up TOML
def test_template_parses_to_the_defaults():
    assert parse_config(tomllib.loads(format_config())) == PipelineConfig()


_text = st.text(alphabet=st.characters(blacklist_categories=("Cs",)), max_size=20)


@settings(max_examples=examples(60), deadline=None)
@given(markers=_text, title=_text, cutoff=st.floats(0.1, 40.0), t0=st.floats(allow_nan=False),
       draws=st.integers(0, 50), enabled=st.booleans(),
       drives=st.lists(st.sampled_from(["open_loop", "pd", "ctc"]), max_size=3),
       names=st.lists(st.text(min_size=1, max_size=8), min_size=4, max_size=4, unique=True))
def test_toml_round_trip_any_values(markers, title, cutoff, t0, draws, enabled, drives, names):
    cfg = PipelineConfig().replace(trial={"markers": markers, "time_start_s": t0}, report={"title": title},
                                   filter={"marker_cutoff_hz": cutoff}, inverse_dynamics={"band_draws": draws},
                                   tracking={"enabled": enabled, "drives": drives}, model={"marker_names": names})
    for comments in (True, False):
        back = parse_config(tomllib.loads(format_config(cfg, comments=comments)))
        assert back == cfg


def test_config_errors_name_section_key_and_choices(tmp_path):
    with pytest.raises(ConfigError, match=r"unknown key\(s\) cutof_hz in \[filter\]; known keys: marker_cutoff_hz"):
        parse_config({"filter": {"cutof_hz": 6}})
    with pytest.raises(ConfigError, match=r"filter\.order must be int, found str '4'"):
        parse_config({"filter": {"order": "4"}})
    with pytest.raises(ConfigError, match=r"inverse_dynamics\.methods: unknown value\(s\) 'pid'; expected one of"):
        parse_config({"inverse_dynamics": {"methods": ["pid"]}})
    with pytest.raises(ConfigError, match=r"unknown section\(s\) filters; known sections: trial"):
        parse_config({"filters": {}})
    bad = tmp_path / "bad.toml"
    bad.write_text("[trial\nmarkers = 1\n")
    with pytest.raises(ConfigError, match=r"bad\.toml: not valid TOML: .*line 1"):
        load_config(bad)


def test_print_config_cli_prints_the_commented_template():
    out = subprocess.run([sys.executable, "-m", "biodyn.cli", "print-config"], capture_output=True, text=True,
                         check=True).stdout
    assert "# net cut-off for marker positions (Cahouët 2002: 6 Hz) [Hz]. Default: 6.0" in out
    assert parse_config(tomllib.loads(out)) == PipelineConfig()


def test_progress_bar_yields_the_items_quiet_or_not():
    items = list(range(7))
    assert list(progress_bar(items, description="x", quiet=True)) == items
    assert list(progress_bar(iter(items), description="x", quiet=False, total=7)) == items


# ------------------------------------------------------------------------------------------------ stages vs truth
@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("small")
    cfg = write_trial(d, duration_s=2.5, seed=11, inverse_dynamics={"band_draws": 4})
    with pytest.warns(Warning):
        res = run_pipeline(cfg, out=d / "out", quiet=True)
    return cfg, res


def test_inverse_kinematics_recovers_the_true_angles(small_run):
    _, res = small_run
    rms = res.results["inverse_kinematics"]["rms_vs_truth_deg"]
    # markers at 0.8 mm resolution on segments of 0.3-0.9 m, filtered at 6 Hz: errors well below E_θ = 1°
    assert set(rms) == {"ankle", "hip", "shoulder"}
    assert max(rms.values()) < 0.1


def test_optimal_method_is_most_consistent_with_the_plate(small_run):
    """Cahouët et al. (2002), §3: the optimal accelerations predict the measured ground reactions far better than
    the double-differentiated ones, and give joint moments at least as accurate as PID and bottom-up."""
    _, res = small_run
    idr = res.results["inverse_dynamics"]
    for row in ("fx", "fy", "mz"):
        assert idr["optimal"]["grf_rel_rms_pct"][row] < 0.2 * idr["top_down"]["grf_rel_rms_pct"][row]
    for j in ("ankle", "hip", "shoulder"):
        best_classic = min(idr["top_down"]["moment_rms_vs_truth_Nm"][j], idr["bottom_up"]["moment_rms_vs_truth_Nm"][j])
        assert idr["optimal"]["moment_rms_vs_truth_Nm"][j] <= 1.05 * best_classic


def test_residuals_are_graded_against_the_checklist(small_run):
    _, res = small_run
    idr = res.results["inverse_dynamics"]
    rows = idr["optimal"]["residuals"]
    assert {(r["component"], r["statistic"]) for r in rows} == {(c, s) for c in ("Fx", "Fy", "Mz")
                                                                for s in ("peak", "rms")}
    for r in rows:  # the grade follows from the value and the OpenSim thresholds
        expect = "pass" if r["value"] <= r["good"] else "marginal" if r["value"] <= r["limit"] else "fail"
        assert r["grade"] == expect
    assert idr["optimal"]["worst_residual_grade"] == "pass"
    # bottom-up: the residual force at the top equals the top-down (predicted − measured) ground-reaction force
    td = [r["value"] for r in idr["top_down"]["residuals"] if r["component"] == "Fy"]
    bu = [r["value"] for r in idr["bottom_up"]["residuals"] if r["component"] == "Fy"]
    np.testing.assert_allclose(td, bu, rtol=1e-9)


def test_uncertainty_bands_scale_with_the_resolutions(small_run):
    """Metamorphic: doubling every measurement resolution doubles the Monte-Carlo σ (small-noise linear regime)."""
    cfg, res = small_run
    backend = get_backend(cfg)
    raw = read_trial(cfg)
    idc = cfg.inverse_dynamics
    s1 = compute_uncertainty_bands(raw, cfg, backend, methods=["top_down", "optimal"])
    cfg2 = cfg.replace(inverse_dynamics={"marker_resolution_m": 2 * idc.marker_resolution_m,
                                         "force_resolution_n": [2 * x for x in idc.force_resolution_n],
                                         "moment_resolution_nm": 2 * idc.moment_resolution_nm})
    s2 = compute_uncertainty_bands(raw, cfg2, backend, methods=["top_down", "optimal"])
    for m in ("top_down", "optimal"):
        ratio = np.mean(s2[m], axis=0) / np.mean(s1[m], axis=0)
        np.testing.assert_allclose(ratio, 2.0, rtol=0.03)
    # and the stored bands are the ones of the set-up
    np.testing.assert_allclose(np.mean(s1["optimal"], axis=0),
                               list(res.results["inverse_dynamics"]["optimal"]["mean_sigma_Nm"].values()), rtol=1e-12)


def test_run_cli_writes_results_and_reports_bad_setup_in_one_line(tmp_path):
    cfg = write_trial(tmp_path, duration_s=1.5)
    r = subprocess.run([sys.executable, "-m", "biodyn.cli", "run", str(tmp_path / "setup.toml"), "--out",
                        str(tmp_path / "o"), "--quiet"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    data = json.loads((tmp_path / "o" / "results.json").read_text())
    assert data["trial"]["n_frames"] == 151 and data["config"]["trial"]["markers"] == cfg.trial.markers
    (tmp_path / "bad.toml").write_text('[trial]\nmarkers = "nope.trc"\n')
    r = subprocess.run([sys.executable, "-m", "biodyn.cli", "run", str(tmp_path / "bad.toml"), "--quiet"],
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert r.stderr.startswith("biodyn: error: file not found:") and "nope.trc" in r.stderr
    assert "Traceback" not in r.stderr


# ------------------------------------------------------------------------------------------------ the demo
@pytest.fixture(scope="module")
def demo_runs(tmp_path_factory):
    from biodyn.demo import run_demo

    a, b = tmp_path_factory.mktemp("demo_a"), tmp_path_factory.mktemp("demo_b")
    with pytest.warns(Warning):
        ra = run_demo(out=a, quiet=True)
        rb = run_demo(out=b, quiet=True)
    return a, b, ra, rb


def test_demo_is_bit_identical_across_runs(demo_runs):
    a, b, _, _ = demo_runs
    assert (a / "results.json").read_bytes() == (b / "results.json").read_bytes()
    assert (a / "setup.toml").read_bytes() == (b / "setup.toml").read_bytes()


def test_demo_runs_every_stage(demo_runs):
    a, _, ra, _ = demo_runs
    res = json.loads((a / "results.json").read_text())
    assert set(res["inverse_dynamics"]) == {"top_down", "bottom_up", "optimal"}
    assert all(e["success"] for e in res["inverse_dynamics"].values())
    drives = res["tracking"]["drives"]
    assert set(drives) == {"open_loop", "pd", "ctc"}
    # computed torque with c_p = 1e3 holds the reference within a thousandth of a degree; PD completes
    assert drives["ctc"]["completed"] and max(drives["ctc"]["max_error_deg"].values()) < 1e-2
    assert drives["pd"]["completed"]
    assert drives["ctc"]["max_error_deg"]["shoulder"] < drives["pd"]["max_error_deg"]["shoulder"]
    # the plate (500 Hz) was resampled onto the markers (100 Hz), and the report says so
    assert any("resampled to the marker rate 100 Hz" in n for n in res["notes"])
    assert ra.report_path.exists()


def _chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.mark.browser
def test_report_renders_in_headless_chromium(demo_runs):
    a, _, _, _ = demo_runs
    exe = _chromium()
    if exe is None:
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail("CI=true and chromium is missing: install it (apt-get install -y chromium, see .ci/run)")
        pytest.skip("chromium not installed (apt-get install -y chromium)")
    html = (a / "report.html").read_text()
    n_img = html.count("<img ")
    assert n_img >= 5 and 'src="http' not in html and "<link" not in html  # self-contained
    with tempfile.TemporaryDirectory() as profile:
        dom = subprocess.run([exe, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                              "--disable-background-networking", "--disable-component-update", "--disable-sync",
                              f"--user-data-dir={profile}", "--virtual-time-budget=10000", "--dump-dom",
                              (a / "report.html").resolve().as_uri()],
                             capture_output=True, text=True, timeout=120).stdout
    assert 'data-figures="ok"' in dom, dom[:500]
    assert f'data-figures-count="{n_img}"' in dom and 'data-figures-failed="0"' in dom


def test_results_json_is_strict_json(demo_runs):
    a, _, _, _ = demo_runs
    text = (a / "results.json").read_text()
    data = json.loads(text, parse_constant=lambda c: pytest.fail(f"non-standard JSON constant {c}"))
    assert data["biodyn_version"] and math.isfinite(data["trial"]["duration_s"])
    assert Path(data["config"]["trial"]["markers"]).as_posix() == "trial/arm_swing.trc"


# ------------------------------------------------------------------------------------------------ 3D back end
@pytest.mark.data
def test_gait18_pipeline_on_opensim_subject01(shared_data, tmp_path):
    """The 18-segment back end on a measured walking trial: every method and drive runs; the optimal accelerations
    bring the pelvis residuals within OpenSim's checklist while top-down and bottom-up (same kinematics, the
    inconsistency moved to the pelvis) share one residual."""
    d = shared_data / "opensim_subject01_walk1" / "experimental"
    cfg = PipelineConfig(base_dir=str(tmp_path)).replace(
        trial={"markers": str(d / "subject01_walk1.trc"), "forces": str(d / "subject01_walk1_grf.mot"),
               "time_start_s": 0.6, "time_end_s": 1.4},
        subject={"mass_kg": 72.6, "height_m": 1.8}, model={"kind": "gait18", "static": str(d / "subject01_static.trc")},
        # the sensor-resolution weights: the lab ones (default) leave the residual the plates' calibration and the
        # segment masses allow (Fx peak 11 N, "marginal"; tests/estimation/test_lab_uncertainty.py)
        inverse_dynamics={"uncertainty": "sensor"}, tracking={"drives": ["ctc"]}, report={"enabled": False})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = run_pipeline(cfg, out=tmp_path / "out", quiet=True)
    idr = res.results["inverse_dynamics"]
    assert all(e["success"] for e in idr.values())
    assert idr["optimal"]["worst_residual_grade"] == "pass"
    td = {(x["component"], x["statistic"]): x["value"] for x in idr["top_down"]["residuals"]}
    bu = {(x["component"], x["statistic"]): x["value"] for x in idr["bottom_up"]["residuals"]}
    assert td.keys() == bu.keys() and len(td) == 12
    np.testing.assert_allclose(list(td.values()), list(bu.values()), rtol=1e-6)
    ctc = res.results["tracking"]["drives"]["ctc"]
    assert ctc["completed"] and ctc["diagnostics"]["max_abs_error_rotation_rad"] < 1e-3
    assert res.results["inverse_kinematics"]["diagnostics"]["marker_rms_m"] < 0.03


@settings(max_examples=examples(200), deadline=None)
@given(values=st.lists(st.floats(-1e4, 1e4), min_size=1, max_size=40), scale=st.floats(1.0, 10.0))
def test_checklist_grades_are_monotonic_in_the_residual(values, scale):
    """Scaling a residual up never improves its grade; the grade follows the OpenSim thresholds exactly."""
    from biodyn.report.checklist import grade_residuals

    order = {"pass": 0, "marginal": 1, "fail": 2}
    f = np.array(values)[:, None]
    a = grade_residuals(f, f, force_labels=("F",), moment_labels=("M",))
    b = grade_residuals(scale * f, scale * f, force_labels=("F",), moment_labels=("M",))
    for ra, rb in zip(a, b):
        assert order[rb["grade"]] >= order[ra["grade"]]
        peak, rms = np.max(np.abs(f)), np.sqrt(np.mean(f**2))
        v = peak if ra["statistic"] == "peak" else rms
        assert ra["value"] == pytest.approx(v)
