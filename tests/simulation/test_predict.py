"""Prediction (issue 14 part 2, ``biodyn predict``): the change file's one-line errors, and on subject01_walk1's
right stance (a short window of the tracking OCP, solved to convergence) the sanity checks of the issue: no change
gives the tracking solution, a bound that is never active leaves the motion unchanged, an active bound is met, the
orthosis's step derivatives match central differences, and its outputs (device torque, power, energy) are consistent.
"""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from biodyn.dynamics.contact_fit import fit_contact_model, read_contact_reference
from biodyn.errors import ConfigError
from biodyn.simulation.ocp import OCPOptions, build_tracking_problem, track_gait_cycle
from biodyn.simulation.orthosis import KneeOrthosis, OrthosisSpec
from biodyn.simulation.predict import (
    BOUND_WEIGHTS,
    DEVICE_GAINS,
    DEVICE_RAMP_WEIGHT,
    PredictionChange,
    TorqueBound,
    _stage_schedule,
    predict_gait_cycle,
    read_change_toml,
)

GOOD = """
[tracking]
factor = 0.1
[torque_bound]
coordinate = "knee_r_rz"
fraction_of_id_peak = 0.3
[orthosis]
side = "r"
stiffness_Nm_per_rad = 250
damping_Nms_per_rad = 2.5
lock_angle_deg = -10
mass_kg = 1.2
com_m = [0.0, -0.15, 0.0]
"""


def test_a_change_file_reads_with_its_units(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text(GOOD)
    ch = read_change_toml(p)
    assert ch.tracking_factor == 0.1 and ch.grf_factor == 0.1
    assert ch.bound == TorqueBound("knee_r_rz", None, 0.3)
    o = ch.orthosis
    assert (o.knee, o.stiffness_Nm_per_rad, o.damping_Nms_per_rad, o.lock_angle_deg, o.mass_kg, o.com_m) == \
        ("knee_r", 250.0, 2.5, -10.0, 1.2, (0.0, -0.15, 0.0))
    assert o.lock_trigger == "heel"  # the default
    p.write_text("[tracking]\nfactor = 0.5\n[orthosis]\nlock_trigger = \"foot\"\n")
    assert read_change_toml(p).orthosis.lock_angle_deg is None  # default "strike"
    assert read_change_toml(p).orthosis.lock_trigger == "foot"


@pytest.mark.parametrize("text, match", [
    ("[tracking]\nfactor = 0\n", r"\[tracking\] factor = 0.0; expected > 0.0 \[1\]"),
    ("[tracking]\nfactor = 2\n", r"factor = 2.0; expected <= 1.0"),
    ("[orthosis]\nside = 'r'\n", r"\[tracking\] factor missing; add"),
    ("[tracking]\nfactor = 0.1\n[brace]\n", r"unknown table\(s\) \['brace'\]"),
    ("[tracking]\nfactor = 0.1\n[orthosis]\nstiffnes = 3\n", r"\[orthosis\] unknown key\(s\) \['stiffnes'\]; allowed"),
    ("[tracking]\nfactor = 0.1\n[orthosis]\nmass_kg = 'one'\n", r"\[orthosis\] mass_kg = 'one'; expected a number"),
    ("[tracking]\nfactor = 0.1\n[orthosis]\nmass_kg = -1\n", r"mass_kg = -1.0; expected >= 0.0 \[kg\]"),
    ("[tracking]\nfactor = 0.1\n[orthosis]\nside = 'x'\n", r"side = 'x'; expected \"r\" or \"l\""),
    ("[tracking]\nfactor = 0.1\n[orthosis]\ncom_m = [1, 2]\n", r"com_m = \[1, 2\]; expected 3 numbers \[m\]"),
    ("[tracking]\nfactor = 0.1\n[orthosis]\nlock_angle_deg = 'heel'\n", r"lock_angle_deg = 'heel'.*\"strike\""),
    ("[tracking]\nfactor = 0.1\n[orthosis]\nlock_trigger = 'toe'\n", r"lock_trigger = 'toe'; expected \"heel\""),
    ("[tracking]\nfactor = 0.1\n[torque_bound]\ncoordinate = 'knee_r_rz'\n", r"exactly one of fraction_of_id_peak"),
    ("[tracking]\nfactor = 0.1\n[torque_bound]\nlimit_Nm = 20\n", r"\[torque_bound\] coordinate missing"),
    ("[tracking]\nfactor = 0.1\n[torque_bound]\ncoordinate = 'k'\nlimit_Nm = -2\n", r"limit_Nm = -2.0; expected > 0"),
    ("[tracking\nfactor = 0.1\n", r"not valid TOML"),
])
def test_change_file_errors_are_one_line_naming_the_key(tmp_path, text, match):
    p = tmp_path / "c.toml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=match) as e:
        read_change_toml(p)
    assert "\n" not in str(e.value) and str(p) in str(e.value)


def test_a_missing_change_file_is_refused(tmp_path):
    with pytest.raises(ConfigError, match="cannot read change file .*give a TOML file"):
        read_change_toml(tmp_path / "none.toml")


def test_predict_cli_refuses_a_bad_change_file_in_one_line(tmp_path):
    (tmp_path / "id_arrays.npz").write_bytes(b"")
    (tmp_path / "c.toml").write_text("[tracking]\nfactor = 3\n")
    r = subprocess.run([sys.executable, "-m", "biodyn.cli", "predict", "--reference", str(tmp_path), "--change",
                        str(tmp_path / "c.toml"), "--out", str(tmp_path / "o")], capture_output=True, text=True)
    assert r.returncode != 0
    assert "factor = 3.0; expected <= 1.0" in r.stderr and "Traceback" not in r.stderr


# ---------------------------------------------------------------------------------------------- on the real trial
GAIT = "opensim_subject01_walk1"
T0, T1 = 1.15, 1.25  # right mid-stance to push-off (the knee's ID peak is near 1.34 s; its stance torque acts here)
OPTS = OCPOptions(dt=1.0 / 60.0, max_iter=40, th_stop=1e-10)


def test_the_stage_schedule_ramps_the_device_inside_the_bound_continuation():
    """Bound alone: the barrier weights at gain 1. Bound and orthosis: the weights up to the ramp weight without the
    device, the device's gain raised at that weight, then the remaining weights with the device as specified."""
    assert _stage_schedule(BOUND_WEIGHTS, False, DEVICE_GAINS) == [(w, 1.0) for w in BOUND_WEIGHTS]
    sch = _stage_schedule(BOUND_WEIGHTS, True, DEVICE_GAINS, DEVICE_RAMP_WEIGHT)
    low = [w for w in BOUND_WEIGHTS if w <= DEVICE_RAMP_WEIGHT]
    assert sch[:len(low)] == [(w, DEVICE_GAINS[0]) for w in low]
    assert sch[len(low):len(low) + len(DEVICE_GAINS) - 1] == [(low[-1], g) for g in DEVICE_GAINS[1:]]
    assert sch[-1] == (BOUND_WEIGHTS[-1], 1.0) and len(sch) == len(BOUND_WEIGHTS) + len(DEVICE_GAINS) - 1
    assert [w for w, _ in sch] == sorted(w for w, _ in sch)  # the barrier weight never decreases
    with pytest.raises(ConfigError, match="must end at the device as specified"):
        _stage_schedule(BOUND_WEIGHTS, True, (0.0, 0.5))


@pytest.fixture(scope="module")
def trial(shared_data, tmp_path_factory):
    d = shared_data / GAIT / "experimental"
    out = tmp_path_factory.mktemp("predict_id")
    subprocess.run([sys.executable, "-m", "biodyn.cli", "id", "--model", "18seg", "--markers",
                    str(d / "subject01_walk1.trc"), "--static", str(d / "subject01_static.trc"), "--grf",
                    str(d / "subject01_walk1_grf.mot"), "--height", "1.8034", "--mass", "72.6", "--method",
                    "bottom-up", "--out", str(out), "--quiet"], check=True, capture_output=True)
    ref = read_contact_reference(out)
    contact = fit_contact_model(ref.decimated(3)).contact
    track = track_gait_cycle(ref, contact, t0=T0, t1=T1, options=OPTS, resimulation_substeps=1)
    return ref, contact, track["solution"]


@pytest.mark.data
@pytest.mark.slow
def test_no_change_gives_the_tracking_solution(trial):
    ref, contact, sol = trial
    res = predict_gait_cycle(ref, contact, PredictionChange(), tracking=sol, options=OPTS)
    p = res["solution"]
    assert np.abs(p.q - sol.q).max() < 1e-6 and np.abs(p.v - sol.v).max() < 1e-4
    assert res["prediction"]["knee_angle_rms_change_deg"] < 1e-4
    assert res["prediction"]["feasible"]


@pytest.mark.data
@pytest.mark.slow
def test_a_bound_that_is_never_active_leaves_the_motion_unchanged(trial):
    ref, contact, sol = trial
    i = list(ref.engine.coordinate_names).index("knee_r_rz")
    lim = 2.0 * float(np.abs(sol.tau[:, i]).max())
    res = predict_gait_cycle(ref, contact, PredictionChange(bound=TorqueBound("knee_r_rz", lim)), tracking=sol,
                             options=OPTS)
    p = res["solution"]
    assert np.abs(p.q - sol.q).max() < 1e-6 and np.abs(p.tau - sol.tau).max() < 1e-3
    assert res["prediction"]["bound_violation_Nm"] == 0.0


@pytest.mark.data
@pytest.mark.slow
def test_an_active_bound_is_met_and_changes_the_motion(trial):
    ref, contact, sol = trial
    i = list(ref.engine.coordinate_names).index("knee_r_rz")
    peak = float(np.abs(sol.tau[:, i]).max())
    res = predict_gait_cycle(ref, contact, PredictionChange(0.1, 0.1, TorqueBound("knee_r_rz", 0.4 * peak)),
                             tracking=sol, options=OCPOptions(dt=OPTS.dt, max_iter=8))
    pr = res["prediction"]
    assert pr["feasible"] and pr["bound_respected"]
    assert pr["bounded_peak_torque_Nm"] <= 0.4 * peak * 1.01  # nodes 1..N; node 0 is the fixed initial state
    assert pr["knee_angle_rms_change_deg"] > 0.0
    # one summary per barrier stage, in the continuation's order; the last one is the solution reported
    assert [st["weight"] for st in pr["stages"]] == list(BOUND_WEIGHTS)
    assert pr["stages"][-1]["bounded_peak_torque_Nm"] == pr["bounded_peak_torque_Nm"]


@pytest.mark.data
@pytest.mark.slow
def test_orthosis_step_derivatives_match_central_differences(trial):
    ref, contact, sol = trial
    spec = OrthosisSpec(stiffness_Nm_per_rad=300.0, damping_Nms_per_rad=5.0, contact_threshold_N=600.0,
                        switch_width_N=200.0, lock_trigger="foot")  # the window is after heel-off
    dev = KneeOrthosis(spec, ref.engine, contact, ref.feet["r"], -0.3)
    pb = build_tracking_problem(ref, contact, t0=T0, t1=T1, options=OPTS, extra_force=dev)
    m, st = pb.models[1], pb.state
    x, u = np.concatenate([sol.q[1], sol.v[1], sol.tau[1]]), sol.tau[2].copy()
    assert 0.05 < dev.state(sol.q[1], sol.v[1])["switch"] < 0.95  # in the switch's transition
    d = m.createData()
    m.calc(d, x, u)
    m.calcDiff(d, x, u)
    Fx, Fu = np.array(d.Fx), np.array(d.Fu)
    s = 1e-6
    worst = 0.0
    for j in range(st.ndx):
        dx = np.zeros(st.ndx)
        dx[j] = s
        dp, dm = m.createData(), m.createData()
        m.calc(dp, st.integrate(x, dx), u)
        m.calc(dm, st.integrate(x, -dx), u)
        fd = st.diff(np.array(dm.xnext), np.array(dp.xnext)) / (2 * s)
        worst = max(worst, np.abs(fd - Fx[:, j]).max() / (1 + np.abs(Fx[:, j]).max()))
    for j in range(0, m.nu, 5):
        du = np.zeros(m.nu)
        du[j] = s
        dp, dm = m.createData(), m.createData()
        m.calc(dp, x, u + du)
        m.calc(dm, x, u - du)
        fd = st.diff(np.array(dm.xnext), np.array(dp.xnext)) / (2 * s)
        worst = max(worst, np.abs(fd - Fu[:, j]).max() / (1 + np.abs(Fu[:, j]).max()))
    assert worst < 2e-5


@pytest.mark.data
@pytest.mark.slow
def test_orthosis_prediction_outputs_and_device_energy(trial, tmp_path):
    ref, contact, sol = trial
    spec = OrthosisSpec(stiffness_Nm_per_rad=300.0, damping_Nms_per_rad=3.0, mass_kg=1.0, lock_angle_deg=-15.0,
                        lock_trigger="foot")  # the window (mid-stance to push-off) is after heel-off
    res = predict_gait_cycle(ref, contact, PredictionChange(0.1, 0.1, orthosis=spec), tracking=sol,
                             options=OCPOptions(dt=OPTS.dt, max_iter=10), out=tmp_path)
    pr, dev, p = res["prediction"], res["device"], res["solution"]
    assert pr["feasible"] and pr["orthosis_peak_torque_Nm"] > 1.0  # [N·m] the lock acts in stance
    # the device's generalized force times the velocity is its power T θ̇ at every node
    tau_d = np.array([res["solution"].problem.dynamics.extra.generalized_forces(q, v) for q, v in zip(p.q, p.v)])
    np.testing.assert_allclose(np.sum(tau_d * p.v, axis=1), dev["power"], rtol=1e-9, atol=1e-9)
    en = pr["orthosis_energy"]
    assert en["work_J"] == pytest.approx(float(np.trapezoid(dev["torque"] * dev["theta_dot"], p.time)), rel=1e-12)
    assert en["dissipated_J"] >= 0.0
    # the body carries 1 kg more: the heavier shank is in the prediction's engine
    assert p.problem.engine.total_mass == pytest.approx(ref.engine.total_mass + 1.0)
    js = json.loads((tmp_path / "results.json").read_text())
    for k in ("solve_time_s", "knee_peak_torque_Nm", "knee_angle_rms_change_deg", "orthosis_peak_torque_Nm"):
        assert isinstance(js["prediction"][k], float)
    html = (tmp_path / "report.html").read_text()
    assert html.count("<img") == 3 and 'data-unlabelled-axes="0"' in html
