"""Contact spheres fitted to subject01_walk1 (issue 13 part 2): the floors on GRF and COP, a regression guard, the belt
velocity against the markers, and the fit recovering a known contact model from its own reactions.

The reference kinematics are produced once per module by ``biodyn id --model 18seg`` (the CLI, as a user runs it); the
fit runs on every third frame (50 frames, ≈ 6 s) and is evaluated on the whole trial. Measured on the whole trial with
this fit (right / left): GRF RMS x 8.15 / 6.63, y 6.29 / 8.73, z 3.89 / 4.42 % BW; COP RMS 1.40 / 2.75 cm (measured
F_y ≥ 10 % BW; 1.64 / 4.16 cm over all frames above 20 N). A fit on all 151 frames: x 8.14 / 6.59, y 5.19 / 8.66,
z 3.89 / 4.45 % BW, COP 1.64 / 2.76 cm.
"""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from biodyn.dynamics.contact import ContactModel, ContactParameters, Floor, make_foot_contact_model
from biodyn.dynamics.contact_fit import (COP_LOAD_BW, compute_contact_fit_report, evaluate_contact_model,
                                         fit_contact_model, read_contact_reference)
from biodyn.errors import ConfigError, InputFileError

pytestmark = pytest.mark.data
GAIT = "opensim_subject01_walk1"
FLOORS = {"y": 10.0, "x": 5.0, "z": 5.0, "cop_m": 0.03}
# regression guard: the whole-trial numbers of the decimated fit (module docstring)
MEASURED = {"right": {"x": 8.15, "y": 6.29, "z": 3.89, "cop_m": 0.0140},
            "left": {"x": 6.63, "y": 8.73, "z": 4.42, "cop_m": 0.0275}}


@pytest.fixture(scope="module")
def id_dir(shared_data, tmp_path_factory):
    d = shared_data / GAIT / "experimental"
    out = tmp_path_factory.mktemp("contact_id")
    subprocess.run([sys.executable, "-m", "biodyn.cli", "id", "--model", "18seg", "--markers",
                    str(d / "subject01_walk1.trc"), "--static", str(d / "subject01_static.trc"), "--grf",
                    str(d / "subject01_walk1_grf.mot"), "--height", "1.8034", "--mass", "72.6", "--method",
                    "bottom-up", "--out", str(out), "--quiet"], check=True, capture_output=True)
    return out


@pytest.fixture(scope="module")
def reference(id_dir):
    return read_contact_reference(id_dir)


@pytest.fixture(scope="module")
def fit(reference):
    return evaluate_contact_model(fit_contact_model(reference.decimated(3)).contact, reference)


@pytest.fixture(scope="module")
def report(fit):
    return compute_contact_fit_report(fit)["contact_fit"]


@pytest.mark.slow
def test_fit_meets_the_vertical_mediolateral_and_cop_floors(report):
    for side in ("right", "left"):
        g = report["grf_rms_pct_bw"][side]
        assert g["y"] <= FLOORS["y"]
        assert g["z"] <= FLOORS["z"]
        assert report["cop_rms_m"][side] <= FLOORS["cop_m"]
        assert report["cop_frames"][side] > 80  # two stances per foot, 60 Hz


#: the gait layout of ``biodyn reproduce contact-gait`` (biodyn.pipeline._contact_track.GAIT_FIT_OPTIONS)
GAIT_OPTIONS = {"metatarsal_body": "hindfoot", "toe_sphere": True, "belt_range_m_s": 0.1, "per_sphere_friction": True,
                "dissipation_bounds": (1.5, 5.0), "force_scales_bw": (0.045, 0.10, 0.05)}


@pytest.fixture(scope="module")
def fit_hindfoot(reference):
    """The metatarsal-head spheres on the hindfoot, a toe sphere, the belt speed fitted with the spheres, μ and v_t
    per sphere (:data:`GAIT_OPTIONS`), on every third frame; evaluated on every frame."""
    f = fit_contact_model(reference.decimated(3), **GAIT_OPTIONS)
    return f, compute_contact_fit_report(evaluate_contact_model(f.contact, reference, keep_belt=True))["contact_fit"]


def test_gait_options_are_the_reproductions():
    from biodyn.pipeline._contact_track import GAIT_FIT_OPTIONS

    assert GAIT_FIT_OPTIONS == GAIT_OPTIONS



def test_ocp_and_predict_default_contact_is_the_gait_layout(monkeypatch):
    """``ocp-track``/``predict`` without ``--contact`` fit the gait layout (fit-contact's default, the reproduction's),
    on every third frame: the plain layout gives FDDP no acceptable step in the predictions (issue 14)."""
    from biodyn.dynamics import contact_fit
    from biodyn.simulation import ocp

    calls = []

    class _Ref:
        def decimated(self, step):
            calls.append(("decimated", step))
            return self

    def fake_fit(ref, **options):
        calls.append(("fit", options))
        return type("Fit", (), {"contact": "the fitted model"})()

    monkeypatch.setattr(ocp, "fit_contact_model", fake_fit)
    assert ocp.default_contact_model(_Ref()) == "the fitted model"
    assert calls == [("decimated", 3), ("fit", GAIT_OPTIONS)]
    assert contact_fit.GAIT_FIT_OPTIONS == GAIT_OPTIONS

@pytest.mark.slow
def test_hindfoot_layout_with_fitted_belt_meets_every_floor_on_both_feet(fit_hindfoot, reference):
    """Issue 13 part 2, all floors on both feet. Measured (load ~8): right x 3.23 / y 7.06 / z 4.14 % BW, COP 1.74 cm;
    left x 4.34 / y 9.33 / z 4.56 % BW, COP 2.82 cm; belt −1.172 m/s (the foot-point estimate −1.135). The AP RMS was
    8.15 / 6.63 with the metatarsal spheres on the forefoot (the default layout, ``fit`` above): its loaded sole point
    slides forward on the belt in push-off (the forefoot frame turns about the MTP centre, ~1.8 cm above the sole),
    while the hindfoot rolls about the metatarsal heads; one μ, v_t per foot: 4.34 / 5.39 (the left push-off force,
    up to 138 N at a near-zero apparent slip, and the braking at 2–3 cm/s cannot share one friction curve)."""
    fit, rep = fit_hindfoot
    g = rep["grf_rms_pct_bw"]
    for side in ("right", "left"):
        assert g[side]["x"] <= FLOORS["x"]
        assert g[side]["y"] <= FLOORS["y"] and g[side]["z"] <= FLOORS["z"]
        assert rep["cop_rms_m"][side] <= FLOORS["cop_m"]
        assert rep["cop_frames"][side] > 80
    # one belt for both feet, moved within its bounds, carried by the model and the report
    u0 = reference.floor.velocity[0]
    du = fit.optimizer["joint"]["belt_offset_m_s"]
    assert 0.0 < abs(du) < 0.1
    assert fit.contact.floor.velocity[0] == pytest.approx(rep["belt_velocity_m_s"][0], abs=1e-12)
    assert -1.19 < fit.contact.floor.velocity[0] < u0 - 0.015
    assert {s.body for s in fit.contact.spheres if s.name.startswith("met")} == {"hindfoot_r", "hindfoot_l"}
    # friction per sphere, within its bounds; one dissipation and viscous coefficient per foot
    par = [s.parameters for s in fit.contact.spheres]
    assert len({p.dynamic_friction for p in par}) > 2
    assert all(0.05 <= p.dynamic_friction <= 1.5 and 1e-3 <= p.transition_velocity <= 1.0 for p in par)
    assert all(1.5 <= p.dissipation <= 5.0 for p in par)
    for side in ("_r", "_l"):
        assert len({(p.dissipation, p.viscous_friction) for s, p in zip(fit.contact.spheres, par)
                    if s.name.endswith(side)}) == 1


def test_force_scales_are_checked():
    with pytest.raises(ConfigError, match="force_scales_bw must be three positive fractions"):
        fit_contact_model(None, force_scales_bw=(0.05, 0.1))  # type: ignore[arg-type]


@pytest.mark.slow
def test_fit_regression_guard(report):
    for side, m in MEASURED.items():
        for ax in "xyz":
            assert report["grf_rms_pct_bw"][side][ax] == pytest.approx(m[ax], abs=0.5)
        assert report["cop_rms_m"][side] == pytest.approx(m["cop_m"], abs=0.003)


@pytest.mark.slow
def test_report_is_results_json_ready(fit, report, tmp_path):
    from biodyn.dynamics.contact import read_contact_model_toml
    from biodyn.dynamics.contact_fit import write_contact_fit

    res = write_contact_fit(fit, tmp_path)
    back = json.loads((tmp_path / "results.json").read_text())["contact_fit"]
    assert res["contact_fit"] == back
    assert back["grf_rms_pct_bw"] == report["grf_rms_pct_bw"]
    # the written model reproduces the reported reactions
    again = compute_contact_fit_report(evaluate_contact_model(read_contact_model_toml(tmp_path / "contact_model.toml"),
                                                              fit.reference))["contact_fit"]
    assert again["grf_rms_pct_bw"] == report["grf_rms_pct_bw"]
    assert set(back["grf_rms_pct_bw"]) == {"right", "left"}
    assert all(set(back["grf_rms_pct_bw"][s]) == {"x", "y", "z"} for s in ("right", "left"))
    assert set(back["cop_rms_m"]) == {"right", "left"}
    assert back["cop_load_threshold_bw"] == COP_LOAD_BW
    assert len(back["spheres"]) == 8


@pytest.mark.slow
def test_belt_velocity_agrees_with_the_foot_markers(reference, shared_data):
    """The belt speed from the model's lowest foot sphere in mid-stance vs the slowest foot marker (heel, midfoot,
    toe markers of the loaded foot moving least vertically, central differences of the TRC) in the same frames: within
    2 cm/s."""
    from biodyn.io import read_trc

    mk = read_trc(shared_data / GAIT / "experimental" / "subject01_walk1.trc")
    t = reference.time
    assert np.allclose(mk.time, t, atol=1e-3)
    vel = np.gradient(mk.values, mk.time, axis=0)
    speeds = []
    for side, prefix in (("r", "R."), ("l", "L.")):
        idx = [i for i, n in enumerate(mk.labels) if n.startswith(prefix) and n[2:] in
               ("Heel", "Midfoot.Sup", "Midfoot.Lat", "Toe.Tip", "Toe.Lat", "Toe.Med")]
        mid = reference.force[side][:, 1] > 0.5 * reference.body_weight_N
        v = vel[mid][:, idx]
        planted = np.argmin(np.abs(v[..., 1]), axis=1)  # the marker that moves least vertically
        speeds.append(v[np.arange(v.shape[0]), planted, 0])
    marker_belt = float(np.median(np.concatenate(speeds)))
    assert -1.5 < marker_belt < -0.5  # a treadmill: the stance foot moves backwards
    assert reference.floor.velocity[0] == pytest.approx(marker_belt, abs=0.02)
    assert reference.floor.velocity[1] == 0.0


@pytest.mark.slow
def test_fit_recovers_a_known_contact_model(reference):
    """Reactions generated by a known contact model along the measured kinematics are fitted back from a perturbed
    start to < 0.5 % BW and 2 mm: the fitting machinery, not the data, is what is tested here."""
    from dataclasses import replace

    from biodyn.dynamics.contact import body_motion, compute_center_of_pressure
    from biodyn.dynamics.contact_fit import compute_foot_reactions

    ref = reference.decimated(6)  # 25 frames: four stances
    true = make_foot_contact_model(ref.engine.spec, parameters=ContactParameters(
        stiffness=3e6, dissipation=1.0, static_friction=0.6, dynamic_friction=0.6, viscous_friction=0.2,
        transition_velocity=0.02), floor=ref.floor)
    # lower the spheres so that each touches the floor in stance
    start = fit_contact_model(ref, max_nfev=1)  # only to get spheres shifted onto the floor
    true = ContactModel(tuple(replace(s, parameters=true.spheres[0].parameters) for s in start.contact.spheres),
                        floor=ref.floor)
    motion = body_motion(ref.engine, ref.q, ref.v, true.bodies)
    reac = compute_foot_reactions(true, motion, ref.feet)
    force = {s: reac[s][0] for s in ref.feet}
    cop = {s: compute_center_of_pressure(reac[s][0], reac[s][1], np.zeros(3), floor=ref.floor)[0] for s in ref.feet}
    for s in ref.feet:
        cop[s][~(force[s][:, 1] > 20.0)] = np.nan
        assert force[s][:, 1].max() > 300.0
    synthetic = replace(ref, force=force, cop=cop)
    par0 = ContactParameters(stiffness=1e6, dissipation=0.5, static_friction=0.8, dynamic_friction=0.8,
                             viscous_friction=0.5, transition_velocity=0.05)
    init = ContactModel(tuple(replace(s, center=tuple(np.array(s.center) + [0.01, 0.002, -0.005]),
                                      radius=s.radius * 1.2, parameters=par0) for s in true.spheres), floor=ref.floor)
    # one stiffness per foot, as the truth; 100 evaluations take the cost from ≈ 60 to < 1e-5 (400: < 1e-7)
    fit = fit_contact_model(synthetic, initial=init, per_sphere_stiffness=False, max_nfev=100)
    rep = compute_contact_fit_report(fit)["contact_fit"]
    for side in ("right", "left"):
        assert max(rep["grf_rms_pct_bw"][side].values()) < 0.5
        assert rep["cop_rms_m"][side] < 0.002


@pytest.mark.slow
def test_fit_recovers_a_known_contact_model_with_friction_per_sphere(reference):
    """As above, the truth's Coulomb μ and transition velocity differing between the spheres (heel 0.9 / 1 cm/s to
    toe 0.3 / 10 cm/s), fitted with ``per_sphere_friction``: the reactions come back to < 0.5 % BW."""
    from dataclasses import replace

    from biodyn.dynamics.contact import body_motion, compute_center_of_pressure
    from biodyn.dynamics.contact_fit import compute_foot_reactions

    ref = reference.decimated(6)
    start = fit_contact_model(ref, max_nfev=1)
    mus, vts = [0.9, 0.7, 0.5, 0.3], [0.01, 0.02, 0.05, 0.1]
    base = ContactParameters(stiffness=3e6, dissipation=1.0, viscous_friction=0.2)
    par = [replace(base, static_friction=mus[i % 4], dynamic_friction=mus[i % 4], transition_velocity=vts[i % 4])
           for i in range(len(start.contact.spheres))]
    true = ContactModel(tuple(replace(s, parameters=p) for s, p in zip(start.contact.spheres, par)), floor=ref.floor)
    motion = body_motion(ref.engine, ref.q, ref.v, true.bodies)
    reac = compute_foot_reactions(true, motion, ref.feet)
    force = {s: reac[s][0] for s in ref.feet}
    cop = {s: compute_center_of_pressure(reac[s][0], reac[s][1], np.zeros(3), floor=ref.floor)[0] for s in ref.feet}
    for s in ref.feet:
        cop[s][~(force[s][:, 1] > 20.0)] = np.nan
    synthetic = replace(ref, force=force, cop=cop)
    par0 = ContactParameters(stiffness=1e6, dissipation=0.5, static_friction=0.6, dynamic_friction=0.6,
                             viscous_friction=0.5, transition_velocity=0.05)
    init = ContactModel(tuple(replace(s, center=tuple(np.array(s.center) + [0.01, 0.002, -0.005]), parameters=par0)
                              for s in true.spheres), floor=ref.floor)
    fit = fit_contact_model(synthetic, initial=init, per_sphere_stiffness=False, per_sphere_friction=True,
                            max_nfev=100)
    assert len({s.parameters.dynamic_friction for s in fit.contact.spheres}) == len(true.spheres)
    rep = compute_contact_fit_report(fit)["contact_fit"]
    for side in ("right", "left"):
        assert max(rep["grf_rms_pct_bw"][side].values()) < 0.5


def test_missing_reference_names_the_file(tmp_path):
    with pytest.raises(InputFileError, match="id_arrays.npz: not found"):
        read_contact_reference(tmp_path)


@pytest.mark.slow
def test_floor_from_the_measured_cop(reference):
    """The floor passes through the measured COPs (the plates' surface, y = −7.5 mm in this lab) and is horizontal."""
    assert reference.floor.normal == pytest.approx((0.0, 1.0, 0.0))
    assert reference.floor.point[1] == pytest.approx(-0.0075, abs=1e-6)
    assert isinstance(reference.floor, Floor)
    # an instrumented treadmill measures both feet over the whole trial
    assert all(reference.measured_frames(s).all() for s in ("r", "l"))


@pytest.mark.slow
def test_overground_trial_has_no_belt_and_measures_only_the_plate_steps(shared_data, tmp_path):
    """Vicon PiG overground walk (3 plates: left, right, left): the belt velocity estimated from the feet is ≈ 0
    (measured −0.1 / −1.0 cm/s along x / z), and only the span of each foot's plate contacts counts as measured."""
    d = shared_data / "c3d_gait_samples" / "btk_PiG"
    subprocess.run([sys.executable, "-m", "biodyn.cli", "id", "--model", "18seg", "--markers",
                    str(d / "PiG_Motion3_FF.c3d"), "--grf", str(d / "PiG_Motion3_FF.c3d"), "--static",
                    str(d / "PiG_Calibration3_FF.c3d"), "--markerset", "plug_in_gait_lower", "--method", "bottom-up",
                    "--t0", "7.31", "--t1", "10.14",  # the C3D's events: all three steps (the default is one step)
                    "--out", str(tmp_path), "--quiet"], check=True, capture_output=True)
    ref = read_contact_reference(tmp_path)
    assert np.linalg.norm(ref.floor.velocity) < 0.03
    n = ref.time.size
    right, left = ref.measured_frames("r"), ref.measured_frames("l")
    assert 0 < right.sum() < left.sum() < n  # one right plate step; two left ones with the swing between
    for s, m in (("r", right), ("l", left)):
        loaded = ref.force[s][:, 1] > 20.0
        assert loaded[m].sum() == loaded.sum() and not loaded[~m].any()


@pytest.mark.slow
def test_fit_contact_cli_writes_a_model_that_reads_back(id_dir, reference, tmp_path, capsys):
    """`biodyn fit-contact --reference DIR --out DIR` (issue 13, part 4): contact_model.toml reads back to a model
    that reproduces the written report on the same reference; a folder without id_arrays.npz is one line, exit 2."""
    from biodyn.cli import main
    from biodyn.dynamics.contact import read_contact_model_toml

    for layout in ("gait", "plain"):  # gait (the default) fits the belt: the file carries it, and is read on it
        main(["fit-contact", "--reference", str(id_dir), "--out", str(tmp_path / layout), "--every", "6",
              "--max-evaluations", "30", "--layout", layout, "--quiet"])
        res = json.loads((tmp_path / layout / "results.json").read_text())
        model = read_contact_model_toml(tmp_path / layout / "contact_model.toml")
        again = compute_contact_fit_report(evaluate_contact_model(model, reference, keep_belt=True))["contact_fit"]
        for side in again["grf_rms_pct_bw"]:
            for ax in "xyz":
                assert again["grf_rms_pct_bw"][side][ax] == pytest.approx(
                    res["contact_fit"]["grf_rms_pct_bw"][side][ax], rel=1e-9)
        metatarsals = {s.body for s in model.spheres if s.name.startswith("met")}
        assert metatarsals == ({"hindfoot_r", "hindfoot_l"} if layout == "gait" else {"forefoot_r", "forefoot_l"})
        if layout == "plain":  # the measured belt: the same as the reference's estimate
            assert model.floor.velocity == pytest.approx(reference.floor.velocity, abs=1e-12)
    with pytest.raises(SystemExit) as exc:
        main(["fit-contact", "--reference", str(tmp_path), "--out", str(tmp_path / "d")])
    assert exc.value.code == 2 and "id_arrays.npz" in capsys.readouterr().err
