"""``biodyn track`` on a ``biodyn id``-style directory, and ``biodyn reproduce cuadrado`` on the shared data (slow)."""
from __future__ import annotations

import json

import numpy as np
import pytest

from _id_directory import write_id_directory
from biodyn.cli import main
from biodyn.engines import build_18seg


@pytest.mark.parametrize("drive, gain, method", [("ctc", "400", None), ("pd", None, "rk4"), ("open-loop", None, None)])
def test_track_command_writes_a_run_record(tmp_path, drive, gain, method):
    ref = write_id_directory(tmp_path / "id")
    out = tmp_path / f"track_{drive}"
    args = ["track", "--reference", str(ref), "--drive", drive, "--dt", "0.005", "--out", str(out), "--quiet"]
    main(args + (["--gain", gain] if gain else []) + (["--method", method] if method else []))
    rec = json.loads((out / "results.json").read_text())
    assert rec["drive"] == drive and rec["dt_s"] == 0.005 and rec["method"] == (method or "trapezoidal")
    for k in ("max_position_error_m", "max_orientation_error_rad", "max_reaction_force_error_N", "max_torque_error_Nm",
              "wall_time_s", "completed", "diverged_at_fraction_of_cycle"):
        assert k in rec
    assert (out / "report.html").stat().st_size > 50_000  # three embedded figures
    arrays = np.load(out / "tracking.npz")
    assert arrays["q"].shape[1] == 75 and arrays["tau"].shape[1] == 57
    if drive == "ctc":
        assert rec["completed"] and rec["gain"] == 400.0 and rec["max_position_error_m"] < 1e-3
        # the torque error is FDA − IDA actuation of the lower-limb joints: recompute it from the saved series
        eng = build_18seg(height_m=1.75, mass_kg=70.0)
        dtau = arrays["tau"] - arrays["tau_ref"]
        idx = [eng.model.joints[eng.model.getJointId(str(j))].idx_v for j in arrays["lower_limb_joints"]]
        assert len(idx) == 8
        assert max(np.linalg.norm(dtau[:, i:i + 3], axis=1).max() for i in idx) == pytest.approx(
            rec["max_torque_error_Nm"], rel=1e-12)
        assert np.linalg.norm(dtau[:, :3], axis=1).max() == pytest.approx(rec["max_reaction_force_error_N"],
                                                                           rel=1e-12)
    if drive == "open-loop":
        assert rec["max_torque_error_Nm"] == 0.0 and rec["max_reaction_force_error_N"] == 0.0


def test_track_command_tunes_the_pd_table_when_asked(tmp_path, capsys):
    ref = write_id_directory(tmp_path / "id", seconds=0.3)
    base = ["track", "--reference", str(ref), "--drive", "pd", "--dt", "0.005", "--quiet"]
    main(base + ["--out", str(tmp_path / "plain")])
    main(base + ["--out", str(tmp_path / "tuned"), "--tune-pd", "12"])
    plain = json.loads((tmp_path / "plain" / "results.json").read_text())
    tuned = json.loads((tmp_path / "tuned" / "results.json").read_text())
    tu = tuned["pd_tuning"]
    assert plain["pd_tuning"] is None and 1 < tu["runs"] <= 12
    # the search starts from Table I: its start is the plain run, and the tuned run is the search's best
    metrics = ("max_position_error_m", "max_orientation_error_rad", "max_reaction_force_error_N", "max_torque_error_Nm")
    start = max(plain[k] / tu["targets"][k] for k in metrics)
    assert tu["start_worst_error_over_target"] == pytest.approx(start, rel=1e-12)
    assert max(tuned[k] / tu["targets"][k] for k in metrics) == pytest.approx(tu["worst_error_over_target"],
                                                                                rel=1e-12)
    assert tu["worst_error_over_target"] <= start
    with pytest.raises(SystemExit) as exc:
        main(["track", "--reference", str(ref), "--drive", "ctc", "--dt", "0.005", "--out", str(tmp_path / "x"),
              "--tune-pd", "5"])
    assert exc.value.code == 2 and "--drive pd" in capsys.readouterr().err


def test_track_command_reports_a_missing_directory(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["track", "--reference", str(tmp_path / "nope"), "--drive", "ctc", "--dt", "0.001",
              "--out", str(tmp_path / "o")])
    assert exc.value.code == 2
    assert "id_arrays.npz" in capsys.readouterr().err


def test_track_command_rejects_an_unknown_drive(tmp_path, capsys):
    ref = write_id_directory(tmp_path / "id", seconds=0.2)
    with pytest.raises(SystemExit) as exc:
        main(["track", "--reference", str(ref), "--drive", "magic", "--dt", "0.001", "--out", str(tmp_path / "o")])
    assert exc.value.code == 2
    assert "open-loop, pd, ctc" in capsys.readouterr().err


@pytest.mark.slow
def test_reproduce_cuadrado_on_subject01_walk1(shared_data, tmp_path):
    """The seed's experiment (Cuadrado et al.): the floors that the measured runs meet, as regression guards."""
    main(["reproduce", "cuadrado", "--data", str(shared_data / "opensim_subject01_walk1"), "--out", str(tmp_path),
          "--quiet"])
    res = json.loads((tmp_path / "results.json").read_text())
    runs = res["runs"]
    assert {(r["reference"], r["drive"], r["dt_s"]) for r in runs} >= {
        (k, d, dt) for k in ("bspline", "trapezoidal") for d in ("open-loop", "pd", "ctc") for dt in (0.01, 0.001)}
    fl = res["floors"]["bspline"]
    assert fl["ctc_10ms_completes"]["met"]
    assert all(v["met"] for v in fl["ctc_1ms_cp1e3"].values() if isinstance(v, dict))
    assert fl["ctc_position_error_falls_1e-1_to_1e3"]["met"]
    assert fl["pd_1ms"]["completed"]
    # the seed's open-loop finding: with the B-spline reference the ID actuation alone drifts away
    ol = [r for r in runs if r["reference"] == "bspline" and r["drive"] == "open-loop"]
    assert all(not r["completed"] and 0 < r["diverged_at_fraction_of_cycle"] < 1.13 for r in ol)
    ft = res["floors"]["trapezoidal"]
    assert all(v["met"] for v in ft["pd_1ms"].values() if isinstance(v, dict))
    # the same Table I PD and B-spline reference at 1 ms with RK4 (O(h⁴)): every error 50× below the trapezoidal
    # rule's (measured 54–286×; position, force and torque within the seed's PD results, the angle at them: the neck)
    fr = res["floors"]["bspline, rk4"]
    assert fr["pd_1ms"]["completed"]
    for k, v in fr["pd_1ms"].items():
        if isinstance(v, dict):
            assert v["measured"] < fl["pd_1ms"][k]["measured"] / 50
            assert v["measured"] <= 1.05 * v["floor"]
    assert all(v["met"] for v in fr["ctc_1ms_cp1e3"].values() if isinstance(v, dict))
    assert fr["ctc_position_error_falls_1e-1_to_1e3"]["met"]
    # with the trapezoidal rule the PD errors are the rule's O(h²) error: observed order 2 for every metric ...
    an = res["pd_floor_analysis"]
    for orders in an["pd_trapezoidal_step_convergence"]["observed_order"].values():
        assert all(1.8 < o < 2.2 for o in orders)
    # ... whose size along this reference at 1 ms exceeds the seed's angle floor, and cancelling it (CTC, c_p = 1e5)
    # costs more actuation than the seed's force/torque floors
    floors = an["floors"]
    assert an["trapezoidal_error_scale_1ms"]["oscillating_rad"] > floors["max_orientation_error_rad"]
    assert an["ctc_trapezoidal_1ms_cp1e5"]["max_torque_error_Nm"] > floors["max_torque_error_Nm"]
    # a damped, neck-stable table of Table I's form removes most of the amplification, not the rule's error
    damped = an["pd_damped_table_trapezoidal_1ms"]
    assert damped["max_orientation_error_rad"] < 0.1 * fl["pd_1ms"]["max_orientation_error_rad"]["measured"]
    assert damped["max_orientation_error_rad"] > floors["max_orientation_error_rad"]
    # Table I's form tuned for this trial: completes, never worse than the search's start, far better than Table I
    tuned = an["pd_tuned_table_trapezoidal_1ms"]
    assert fl["pd_1ms_tuned_table"]["completed"] and tuned["runs_in_this_search"] > 1
    assert tuned["worst_error_over_floor"] <= tuned["search_start_worst_error_over_floor"]
    assert tuned["worst_error_over_floor"] < tuned["table_i_worst_error_over_floor"] / 20
    assert set(tuned["groups"]) == {"trunk", "arms", "thigh", "shank", "hindfoot", "forefoot"}
    tuned_run = [r for r in runs if r.get("gain_table") == "table_i_tuned" and r["dt_s"] == 0.001]
    assert len(tuned_run) == 1 and tuned_run[0]["max_torque_error_Nm"] == tuned["max_torque_error_Nm"]
    # halving the step divides the rule's O(h²) error by 3.4–4 (measured; the force, shaped by the lumbar loop, least)
    # and the same table then meets the seed's PD results
    half = tuned["at_0.5ms"]
    for k in floors:
        assert 1.6 < np.log2(tuned[k] / half[k]) < 2.2
    assert half["met"]
    assert (tmp_path / "report.html").stat().st_size > 100_000


_TIMINGS = ("wall_time_s", "integration_wall_time_s", "realtime_factor")


def test_track_is_run_pipeline_of_track_config_and_of_a_set_up_file(tmp_path):
    """`biodyn track`, run_pipeline(track_config(...)) and `biodyn run` of the same set-up written as TOML: one run."""
    import dataclasses

    from biodyn.pipeline import load_config, run_pipeline, track_config

    ref = write_id_directory(tmp_path / "id", seconds=0.2)
    cfg = track_config(ref, drive="ctc", dt=0.01, gain=400.0, knot_spacing_s=0.04).replace(report={"enabled": False})
    assert cfg.output.layout == "track" and cfg.model.kind == "gait18" and cfg.tracking.drives == ["ctc"]
    assert (cfg.trial.reference, cfg.tracking.ctc_gain, cfg.tracking.knot_spacing_s) == (str(ref), 400.0, 0.04)
    (tmp_path / "track.toml").write_text(
        f'[trial]\nreference = "{ref}"\n[model]\nkind = "gait18"\n[tracking]\ndrives = ["ctc"]\nctc_gain = 400\n'
        'dt_s = 0.01\nknot_spacing_s = 0.04\n[report]\nenabled = false\n[output]\nlayout = "track"\n')
    from_file = load_config(tmp_path / "track.toml")
    assert dataclasses.replace(from_file, base_dir=".") == cfg  # the command's set-up is the file's
    api = run_pipeline(cfg, out=tmp_path / "api", quiet=True)
    main(["run", str(tmp_path / "track.toml"), "--out", str(tmp_path / "run"), "--quiet"])
    rec = json.loads((tmp_path / "run" / "results.json").read_text())
    assert api.success and api.summary == {"tracking_completed": True} and rec["completed"] is True
    assert {k: v for k, v in rec.items() if k not in _TIMINGS} == \
        {k: v for k, v in json.loads(json.dumps(api.results)).items() if k not in _TIMINGS}
    assert rec["gain"] == 400.0 and rec["max_position_error_m"] < 1e-3
    a, b = np.load(tmp_path / "api" / "tracking.npz"), np.load(tmp_path / "run" / "tracking.npz")
    assert sorted(a.files) == sorted(b.files) and all(np.array_equal(a[k], b[k]) for k in a.files)
    assert not (tmp_path / "run" / "report.html").exists()  # report.enabled = false is read by the track layout


def test_track_layout_refuses_a_set_up_of_another_model_than_the_reference(tmp_path):
    from biodyn.errors import ConfigError
    from biodyn.pipeline import run_pipeline, track_config

    ref = write_id_directory(tmp_path / "id", seconds=0.2)
    cfg = track_config(ref, drive="pd", dt=0.01)
    osim = cfg.replace(model={"kind": "osim", "file": "other.osim"})
    with pytest.raises(ConfigError, match=r"model.kind = 'gait18'.*set model.kind = 'gait18'"):
        run_pipeline(osim, out=tmp_path / "o", quiet=True)
    assert not (tmp_path / "o").exists()  # as biodyn id: no files for a run that did not run


def test_track_refuses_a_reference_whose_model_cannot_be_rebuilt(tmp_path, capsys):
    ref = tmp_path / "id_planar"
    ref.mkdir()
    np.savez(ref / "id_arrays.npz", time=np.arange(5) * 0.01, q=np.zeros((5, 3)), tau=np.zeros((5, 3)),
             model=np.array("planar"), engine=np.array("pinocchio"))
    (ref / "results.json").write_text(json.dumps({"info": {}}))
    with pytest.raises(SystemExit) as exc:
        main(["track", "--reference", str(ref), "--drive", "pd", "--dt", "0.01", "--out", str(tmp_path / "o")])
    assert exc.value.code == 2 and "cannot rebuild model 'planar'" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
