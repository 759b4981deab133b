"""`biodyn id` end to end (OpenSim gait2354 trial, a Vicon C3D trial with plates) and its building blocks."""
from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from biodyn.cli import main
from biodyn.pipeline import (detect_lab_up, lab_to_model_rotation, orient_reactions_upward,
                                         read_ground_reactions, select_stillest_window)
from biodyn.errors import BiodynWarning, ConfigError
from biodyn.io import read_sto
from biodyn.timeseries import TimeSeries
from biodyn.trial import Wrench

WALK = "opensim_subject01_walk1"
C3D = "c3d_gait_samples/btk_others"


def test_lab_rotation_detection_and_plate_sign(rng):
    R = lab_to_model_rotation("z")
    np.testing.assert_allclose(R @ [0, 0, 1], [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(lab_to_model_rotation("y"), np.eye(3), atol=1e-12)
    with pytest.raises(ConfigError, match="lab_up"):
        lab_to_model_rotation("w")
    # a standing body 1.7 m tall along +z, 0.4 m wide: z is up
    X = np.zeros((5, 30, 3))
    X[:, :, 2] = np.linspace(0.0, 1.7, 30)
    X[:, :, 0] = rng.uniform(-0.2, 0.2, size=(5, 30))
    mk = TimeSeries(np.arange(5) / 100, X)
    np.testing.assert_array_equal(detect_lab_up(markers=mk), [0, 0, 1])
    # with plates the axis comes from the reaction (even if it points down: load on the plate), the sign from markers
    t5 = np.arange(5) / 100
    plate = Wrench(t5, np.tile([30.0, 60.0, -700.0], (5, 1)), np.zeros((5, 3)), np.zeros((5, 3)))
    X2 = X.copy()
    X2[:, :, 0] = rng.uniform(-1.5, 1.5, size=(5, 30))  # a long stride along x spreads more than the height
    np.testing.assert_array_equal(detect_lab_up(markers=TimeSeries(t5, X2), wrenches=[plate]), [0, 0, 1])
    t = np.arange(4.0)
    down = Wrench(t, np.tile([0, 0, -700.0], (4, 1)), np.ones((4, 3)), np.zeros((4, 3)), name="p")
    with pytest.warns(BiodynWarning, match="negated"):
        (w,), neg = orient_reactions_upward([down], [0, 0, 1])
    assert neg and np.all(w.force[:, 2] == 700.0) and np.all(w.moment == -1.0)


def test_stillest_window_finds_the_quiet_part():
    t = np.arange(300) / 100.0
    X = np.zeros((300, 4, 3))
    X[:150, :, 0] = 0.3 * np.sin(2 * np.pi * t[:150])[:, None]  # moving, then still
    X[150:, :, 0] = 1.0
    st = select_stillest_window(TimeSeries(t, X), duration_s=0.5)
    assert st.time[0] >= 1.5 and st.n_samples == 50


def test_stature_from_the_static_trial(shared_data):
    from biodyn.pipeline import estimate_height_from_static

    h = estimate_height_from_static(shared_data / WALK / "experimental" / "subject01_static.trc")
    assert h == pytest.approx(1.8034, abs=0.02)  # subject01_Setup_Scale.xml: 1803.4 mm
    with pytest.raises(ConfigError, match="pass --height"):  # lower-body markers only
        estimate_height_from_static(shared_data / C3D / "FunctionalStatic.c3d")


def test_grf_columns_found_without_external_loads(shared_data):
    ws = read_ground_reactions(shared_data / WALK / "experimental" / "subject01_walk1_grf.mot")
    by = {w.name: w for w in ws}
    assert set(by) == {"1_ground_force", "ground_force"}
    table = read_sto(shared_data / WALK / "experimental" / "subject01_walk1_grf.mot", rotational=())
    np.testing.assert_array_equal(by["ground_force"].force[:, 1], table.get("ground_force_vy"))
    np.testing.assert_array_equal(by["1_ground_force"].point[:, 0], table.get("1_ground_force_px"))
    np.testing.assert_array_equal(by["1_ground_force"].moment[:, 2], table.get("1_ground_torque_z"))


def test_id_cli_opensim_engine_reproduces_opensim_id(shared_data, tmp_path):
    """bottom-up through `biodyn id --engine opensim` vs OpenSim's own ID output (same model, IK, GRF, 6 Hz)."""
    d = shared_data / WALK / "gait2354"
    out = tmp_path / "os"
    main(["id", "--model", str(d / "OutputReference" / "subject01_simbody.osim"), "--engine", "opensim",
          "--coordinates", str(d / "OutputReference" / "subject01_walk1_ik.mot"),
          "--grf", str(shared_data / WALK / "experimental" / "subject01_walk1_grf.mot"),
          "--external-loads", str(d / "subject01_walk1_grf.xml"), "--method", "bottom-up", "--out", str(out),
          "--t0", "0.4", "--t1", "1.6", "--quiet"])
    ours = read_sto(out / "inverse_dynamics.sto", rotational=())
    ref = read_sto(d / "OutputReference" / "ResultsInverseDynamics" / "inverse_dynamics.sto", rotational=())
    assert ours.n_samples == ref.n_samples
    for col in ("hip_flexion_r_moment", "knee_angle_r_moment", "ankle_angle_l_moment", "pelvis_ty_force"):
        diff = np.sqrt(np.mean((ours.get(col) - ref.get(col)) ** 2))
        assert diff < 0.03 * np.abs(ref.get(col)).max(), col
    res = json.loads((out / "results.json").read_text())
    assert res["method"] == "bottom-up" and res["engine"] == "opensim"
    # the residual norms are those of OpenSim's own pelvis residuals
    f = np.linalg.norm(np.column_stack([ref.get(f"pelvis_t{c}_force") for c in "xyz"]), axis=1)
    assert res["residual_rms"]["force_N"] == pytest.approx(np.sqrt(np.mean(f**2)), rel=0.03)
    assert set(res["residual_peak"]) == {"force_N", "moment_Nm"}
    # graded against the model's weight, as the built-in models' residuals are (OpenSim's own mass and gravity)
    import opensim

    m = opensim.Model(str(d / "OutputReference" / "subject01_simbody.osim"))
    s = m.initSystem()
    weight = m.getTotalMass(s) * abs(m.getGravity().get(1))
    assert res["info"]["body_weight_N"] == pytest.approx(weight, rel=1e-9)
    assert res["info"]["residual_rms_force_per_body_weight"] == pytest.approx(
        np.sqrt(np.mean(f**2)) / weight, rel=0.03)
    arr = np.load(out / "id_arrays.npz")
    assert arr["tau"].shape == (ref.n_samples, 23) and str(arr["engine"]) == "opensim"


def test_id_cli_c3d_trial_end_to_end(shared_data, tmp_path):
    """A Vicon C3D walking trial with three plates through `biodyn id` on the 18-segment model (optimal)."""
    d = shared_data / C3D
    out = tmp_path / "c3d"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        main(["id", "--model", "18seg", "--static", str(d / "FunctionalStatic.c3d"), "--markers",
              str(d / "FunctionalWalk.c3d"), "--grf", str(d / "FunctionalWalk.c3d"),
              "--method", "optimal", "--out", str(out), "--t0", "5.15", "--t1", "6.65", "--quiet"])
    res = json.loads((out / "results.json").read_text())
    assert {"inverse_dynamics.sto", "kinematics_q.sto", "kinematics_a.sto", "id_arrays.npz"} <= set(res["files"])
    assert res["info"]["height_m"] == 1.68 and res["info"]["mass_kg"] == 60.0  # from the C3D subject
    assert res["info"]["grf_negated"] is False  # read_c3d returns the ground reaction on the subject (upward)
    assert res["ik"]["marker_rms_m"] < 0.02
    arr = np.load(out / "id_arrays.npz")
    n = arr["time"].size
    assert arr["q"].shape == (n, 75) and arr["tau"].shape == (n, 57)
    # recompute bottom-up ID from the stored arrays: its residual is the one the optimal accelerations reduce
    from biodyn.dynamics.inverse3d import compute_inverse_dynamics_3d
    from biodyn.engines import build_18seg
    from biodyn.models.segments18 import lengths_from_info

    sl = res["info"]["segment_lengths"]  # a Plug-in Gait C3D: the thighs/shanks of its marker-defined centres
    assert sl["source"] == "marker-defined joint centres"
    eng = build_18seg(height_m=1.68, mass_kg=60.0, **lengths_from_info(sl))
    W = [Wrench(arr["time"], f, m, p, applied_to=str(b)) for b, f, m, p in
         zip(arr["wrench_applied_to"], arr["wrench_force"], arr["wrench_moment"], arr["wrench_point"])]
    assert {w.applied_to for w in W} <= {"hindfoot_r", "forefoot_r", "hindfoot_l", "forefoot_l"}
    opt = compute_inverse_dynamics_3d(eng, arr["q"], arr["v"], arr["a"], wrenches=W)
    np.testing.assert_allclose(opt.tau, arr["tau"], atol=1e-6)
    bu = compute_inverse_dynamics_3d(eng, arr["q"], arr["v"], arr["a_measured"], wrenches=W)
    f_bu, m_bu = bu.residual_norms()
    assert res["residual_rms"]["force_N"] < 0.5 * np.sqrt(np.mean(f_bu**2))
    assert res["residual_rms"]["moment_Nm"] < 0.5 * np.sqrt(np.mean(m_bu**2))
    sto = read_sto(out / "inverse_dynamics.sto", rotational=())
    assert "knee_r_rz_moment" in sto.labels and "pelvis_tx_force" in sto.labels


def test_id_cli_rejects_bad_combinations(tmp_path, shared_data, capsys):
    grf = str(shared_data / WALK / "experimental" / "subject01_walk1_grf.mot")
    trc = str(shared_data / WALK / "experimental" / "subject01_walk1.trc")
    with pytest.raises(SystemExit) as exc:
        main(["id", "--model", "spider", "--grf", grf, "--markers", trc, "--out", str(tmp_path)])
    assert exc.value.code == 2
    assert "unknown model 'spider'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["id", "--model", "18seg", "--grf", grf, "--markers", trc, "--out", str(tmp_path)])
    assert "--height" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:  # files are checked first
        main(["id", "--model", "spider", "--grf", "x.mot", "--markers", trc, "--out", str(tmp_path)])
    assert exc.value.code == 2 and "x.mot: not found" in capsys.readouterr().err


def test_id_cli_planar_model_on_a_synthetic_trial(tmp_path):
    """`biodyn id --model planar` (Cahouët's chain): optimal beats top-down and bottom-up against the known truth."""
    from biodyn.synthetic import write_synthetic_trial

    paths = write_synthetic_trial(tmp_path / "trial", duration_s=2.0)
    truth = read_sto(paths["truth"], rotational=())
    err = {}
    for method in ("top-down", "bottom-up", "optimal"):
        out = tmp_path / method
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            main(["id", "--model", "planar", "--height", "1.82", "--mass", "70", "--markers", str(paths["markers"]),
                  "--grf", str(paths["forces"]), "--method", method, "--out", str(out), "--quiet"])
        sto = read_sto(out / "inverse_dynamics.sto", rotational=())
        assert sto.labels == ("ankle_moment", "hip_moment", "shoulder_moment")
        err[method] = max(np.sqrt(np.mean((np.interp(sto.time, truth.time, truth.get(c)) - sto.get(c)) ** 2))
                          for c in sto.labels)
        err[method + "_res"] = json.loads((out / "results.json").read_text())["residual_rms"]
    assert err["optimal"] < err["bottom-up"] < err["top-down"]
    for k in ("force_N", "moment_Nm"):
        assert err["optimal_res"][k] < 0.1 * err["bottom-up_res"][k]


def test_id_reads_each_input_file_once_and_hands_out_copies(shared_data, tmp_path, monkeypatch):
    """`biodyn id` with markers, a static trial and a GRF .mot reads each file once (the lab vertical and the stages
    share the reading); each reader of a file gets its own copy, so changing one changes no other."""
    import biodyn.io
    from biodyn.pipeline._id import run_id
    from biodyn.pipeline._id_read import _read_markers, _reading_each_file_once

    exp = shared_data / WALK / "experimental"
    reads: list[str] = []
    for name in ("read_trc", "read_mot"):
        reader = getattr(biodyn.io, name)
        monkeypatch.setattr(biodyn.io, name, lambda p, *a, _r=reader, **k: reads.append(Path(p).name) or _r(p, *a, **k))
    res = run_id(model="18seg", markers=exp / "subject01_walk1.trc", static=exp / "subject01_static.trc",
                 grf=exp / "subject01_walk1_grf.mot", height_m=1.8034, mass_kg=72.6, method="optimal",
                 out=tmp_path / "id", quiet=True)
    assert sorted(reads) == ["subject01_static.trc", "subject01_walk1.trc", "subject01_walk1_grf.mot"]
    assert res["n_frames"] > 100 and np.isfinite(res["residual_rms"]["force_N"])
    with _reading_each_file_once():
        first = _read_markers(exp / "subject01_walk1.trc")
        first.values[:] = 0.0
        second = _read_markers(exp / "subject01_walk1.trc")
    np.testing.assert_array_equal(second.values, biodyn.io.read_trc(exp / "subject01_walk1.trc").values)
    assert reads.count("subject01_walk1.trc") == 3  # run_id once, the block above once, the check once


def test_model_ops_turn_the_lab_into_the_model_axes_per_kind():
    """LoadedModel.ops: the built-in model's stage 1 rotates a z-up lab into y up; an .osim's keeps OpenSim's ground."""
    from biodyn.pipeline import LoadedModel, load_model

    lm = load_model("18seg", height_m=1.75, mass_kg=70.0)
    n = 5
    t = np.linspace(0.0, 0.04, n)
    f = np.tile([10.0, 20.0, 700.0], (n, 1))  # lab z up: the vertical reaction on z
    w = Wrench(t, f, np.zeros((n, 3)), np.tile([0.3, 0.2, 0.0], (n, 1)), applied_to="ground",
               expressed_in="ground", name="plate1")
    _, (wr,), R, negated = lm.ops.to_model_axes(lm, None, (w,), lab_up="z")
    np.testing.assert_allclose(R @ [0.0, 0.0, 1.0], [0.0, 1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(wr.force, f @ R.T, atol=1e-12)
    assert wr.force[0, 1] == pytest.approx(700.0) and negated is False
    assert lm.ops.engine_name == "pinocchio" and lm.ops.propagates_kinematic_uncertainty
    osim = LoadedModel(None, "osim", "m", info={"file": "m.osim"})
    mk, (wo,), Ro, neg_o = osim.ops.to_model_axes(osim, "walk.trc", (w,), lab_up="z")
    assert (mk, Ro, neg_o) == ("walk.trc", None, False) and wo is w
    assert osim.ops.engine_name == "opensim" and not osim.ops.propagates_kinematic_uncertainty
    assert osim.ops.ik_output("OUT", "walk.trc") == Path("OUT") / "ik.mot" and lm.ops.ik_output("OUT", "x") is None
    with pytest.raises(ConfigError, match=r"kind 'planar' has no ID stages; known kinds: 18seg, osim"):
        LoadedModel(None, "planar", "p").ops


def test_id_setup_resolves_the_options_of_run_id(tmp_path):
    """The set-up of `biodyn id`: a .c3d trial is its own force file, the coordinate filter defaults to a 6 Hz
    Butterworth, and a missing --model/--out or a .trc without --grf is refused naming the option."""
    from biodyn.pipeline import IdSetup, id_setup

    s = id_setup(model="18seg", markers="walk.c3d", out=tmp_path, filter_method=None, cutoff_hz=None,
                 time_range=(0.5, 1.5), method="optimal")
    assert isinstance(s, IdSetup)
    assert (s.grf, s.filter_method, s.cutoff_hz, s.time_range, s.method) == ("walk.c3d", "butterworth", 6.0,
                                                                             (0.5, 1.5), "optimal")
    assert s.gen_force_file == "inverse_dynamics.sto" and s.opensim_setup is None
    grf = id_setup(model="18seg", markers="walk.c3d", grf="plates.mot", out=tmp_path).grf
    assert grf == "plates.mot"
    with pytest.raises(ConfigError, match="missing option --model and --out"):
        id_setup(markers="walk.c3d")
    with pytest.raises(ConfigError, match="--grf is required"):
        id_setup(model="18seg", markers="walk.trc", out=tmp_path)


def test_the_model_kind_comes_from_the_model_name_in_one_place(tmp_path):
    """`--model` names its kind once (`_model_ops_for`): an .osim file, 18seg, planar; anything else is refused with
    the known names, before any file is read."""
    from biodyn.pipeline import id_setup, run_id_setup
    from biodyn.pipeline._id_models import _model_ops_for

    assert [_model_ops_for(m).engine_name for m in ("x.osim", "18seg", "planar")] == ["opensim", "pinocchio",
                                                                                      "planar"]
    with pytest.raises(ConfigError, match=r"unknown model 'spider': give an \.osim file or a built-in name"):
        run_id_setup(id_setup(model="spider", grf=tmp_path / "none.mot", out=tmp_path))
    # the planar chain has no 3D stages: load_model says where it runs instead of calling it unknown
    from biodyn.pipeline import load_model

    with pytest.raises(ConfigError, match=r"load_model loads a 3D model .*run_id\(model='planar'"):
        load_model("planar", height_m=1.8, mass_kg=70.0)


def test_reload_model_rebuilds_the_run_model_from_its_record(tmp_path):
    """A run's model from its results.json info: the 18-segment model with the run's mass and thigh/shank lengths
    (the marker-defined ones when the run had them); what cannot be rebuilt is refused naming the file."""
    from biodyn.engines import build_18seg
    from biodyn.errors import InputFileError
    from biodyn.pipeline import reload_model

    lengths = {"source": "marker-defined joint centres", "thigh_m": {"L": 0.41, "R": 0.42},
               "shank_m": {"L": 0.39, "R": 0.395}, "hip_width_m": 0.17}
    lm = reload_model("18seg", {"height_m": 1.76, "mass_kg": 74.0, "segment_lengths": lengths})
    assert lm.kind == "18seg" and lm.engine.spec.total_mass == pytest.approx(74.0, abs=1e-9)
    assert -lm.engine.spec.segment("shank_r").joint_offset[1] == pytest.approx(0.42, abs=1e-12)
    assert -lm.engine.spec.segment("hindfoot_l").joint_offset[1] == pytest.approx(0.39, abs=1e-12)
    plain = build_18seg(height_m=1.76, mass_kg=74.0)
    same = reload_model("18seg", {"height_m": 1.76, "mass_kg": 74.0}).engine
    q = plain.neutral()
    np.testing.assert_array_equal(same.inverse_dynamics(q, np.zeros(plain.nv), np.zeros(plain.nv)),
                                  plain.inverse_dynamics(q, np.zeros(plain.nv), np.zeros(plain.nv)))
    res = tmp_path / "results.json"
    with pytest.raises(InputFileError, match="results.json.*lacks height_m/mass_kg"):
        reload_model("18seg", {"height_m": 1.76}, source=res)
    with pytest.raises(InputFileError, match="cannot rebuild model 'planar'"):
        reload_model("planar", {"height_m": 1.76, "mass_kg": 74.0}, source=res)
    with pytest.raises(InputFileError, match="gone.osim.*model file not found"):
        reload_model("gone", {"file": str(tmp_path / "gone.osim")}, source=res)


def test_each_model_kind_refuses_the_options_it_would_ignore(tmp_path):
    """An option the model does not read, given away from its default, is refused naming the option, the model and
    why, before any file is read; the same option at its default says nothing."""
    from biodyn.pipeline import id_setup, run_id_setup
    from biodyn.pipeline._id_models import _model_ops_for

    common = {"markers": tmp_path / "walk.trc", "grf": tmp_path / "walk.mot", "out": tmp_path / "out"}
    refused = [("18seg", {"ik_setup": "ik.xml"}, r"--ik-setup ik\.xml is not read by --model 18seg \(OpenSim's IK"),
               ("18seg", {"couplers": "file"}, r"--couplers file is not read by --model 18seg"),
               ("m.osim", {"height_m": 1.8}, r"--height 1\.8 is not read by --model m\.osim \(an \.osim model is "
                                             r"used as scaled.*\): drop --height"),
               ("m.osim", {"rate_hz": 100.0}, r"--rate 100\.0 is not read by --model m\.osim"),
               ("planar", {"cutoff_hz": 9.0}, r"--cutoff 9\.0 is not read by --model planar \(the planar back end "
                                              r"low-passes"),
               ("planar", {"static": "static.trc"}, r"--static static\.trc is not read by --model planar"),
               ("planar", {"clinical": {"conventions": "isb"}}, r"the Plug-in Gait options .* not read by --model "
                                                                r"planar")]
    for model, option, message in refused:
        with pytest.raises(ConfigError, match=message):
            run_id_setup(id_setup(model=model, **common, **option))
    for model in ("18seg", "m.osim", "planar"):  # every option at its default: accepted
        _model_ops_for(model).check_setup(id_setup(model=model, **common, cutoff_hz=6.0, couplers="model",
                                                   speeds="spline", smoothing=0.0, markerset="auto"))
    _model_ops_for("planar").check_setup(id_setup(model="planar", **common, height_m=1.8, mass_kg=70.0))
