"""`biodyn reproduce ocp-gait` on subject01_walk1 (issue 14): the floors of part 1, the predictions of part 2.

One full run (the gait cycle's OCP, then the weak-knee, orthosis and combined predictions): tens of minutes on 2
cores, hence `slow`.
"""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

from biodyn.reproduce.ocp_gait import FLOORS

pytestmark = [pytest.mark.data, pytest.mark.slow]


@pytest.fixture(scope="module")
def results(shared_data, tmp_path_factory):
    """The reproduction as users run it: ``biodyn reproduce ocp-gait`` in its own process (the CLI runs NumPy's BLAS
    on one thread; inside the test process, with more BLAS threads beside Crocoddyl's solver, one run aborted)."""
    out = tmp_path_factory.mktemp("ocp_gait")
    proc = subprocess.run([sys.executable, "-m", "biodyn.cli", "reproduce", "ocp-gait", "--out", str(out),
                           "--data", str(shared_data), "--quiet"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads((out / "results.json").read_text())


def test_results_have_the_issue_keys(results):
    o = results["ocp"]
    for k in ("solve_time_s", "iterations", "tracking_rms_deg_max", "pelvis_rms_m", "residual_force_rms_pct_bw",
              "dynamics_defect_max"):
        assert isinstance(o[k], (int, float))
    # the open-loop re-simulation's error is a number when it completed, null when it stopped (it stops: the growth)
    r = o["resimulation_open_loop_max_error_rad"]
    assert isinstance(r, float) or (r is None and not o["resimulation_open_loop_completed"])
    assert o["resimulation_open_loop_completed"] == results["resimulation"]["own_grid"]["completed"]
    growth = results["resimulation"]["open_loop_growth"]  # why it stops: the open-loop amplification
    assert len(growth["ln_growth_from_node"]) == o["nodes"] and growth["ln_growth_max"] > 0.0
    assert set(o["grf_rms_pct_bw"]) == {"x", "y", "z"}


@pytest.mark.parametrize("case", ["weak_knee", "orthosis", "weak_knee_with_orthosis"])
def test_predictions_have_the_issue_keys(results, case):
    w = results["prediction"][case]
    assert isinstance(w["solve_time_s"], float) and isinstance(w["feasible"], bool)
    if not w["feasible"] and w.get("failure"):  # a failed prediction says why, and reports no torques of its own
        assert w["knee_peak_torque_Nm"] is None
        return
    for k in ("knee_peak_torque_Nm", "knee_angle_rms_change_deg"):
        assert isinstance(w[k], float)
    orth = w["orthosis_peak_torque_Nm"]
    assert (orth is None) == (case == "weak_knee")


@pytest.mark.parametrize("key", ["tracking_rms_deg_max", "pelvis_rms_m", "grf_rms_pct_bw.y", "dynamics_defect_max"])
def test_part_1_floors(results, key):
    assert key in FLOORS
    assert results["floors"][key]["met"], (key, results["floors"][key])


def test_residual_force_floor(results):
    assert results["floors"]["residual_force_rms_pct_bw"]["met"], results["floors"]["residual_force_rms_pct_bw"]


def test_solve_time_floor(results):
    """The floor is on 2 cores: the process's CPU time (wall time depends on the machine's other load)."""
    assert results["ocp"]["solve_cpu_s"] <= FLOORS["solve_time_s"]


def test_the_optimal_policy_replay_reproduces_the_optimum_on_its_grid(results):
    """The optimal policy — the optimal torques plus FDDP's feedback gains, ``τ_{k+1} = τ*_{k+1} − K_k (x_k ⊖ x*_k)``
    — through biodyn's trapezoidal rule reproduces the optimum, and the torques it applies are the optimal ones.

    The open-loop replay of the torques alone cannot (``resimulation.own_grid`` stops before the cycle's end): every
    one of the 74 intervals alone, started from the optimum's node state, is reproduced to 1.2e-9 rad/s, but the
    open-loop motion amplifies a perturbation over the cycle by up to exp(58.9) (``resimulation.open_loop_growth``;
    fastest rate 96 1/s at mtp_l_rz, contact stiffness on the 3-dof spherical mtp and ankle joints), beyond double
    precision; with the feedback the closed loop amplifies the steps' Newton and round-off errors by e^10
    (``resimulation.policy_growth``).
    """
    o = results["ocp"]
    p = results["resimulation"]["policy"]
    assert o["resimulation_kind"] == p["kind"] == "optimal policy (feedforward torques + FDDP feedback gains)"
    assert p["completed"], p["stopped_at"]
    assert o["resimulation_max_error_rad"] == p["max_error_rad"] < 1e-6
    assert o["resimulation_max_error_m"] < 1e-6
    # the feedback term vanishes on the optimum: |τ − τ*| is the gains times the replay's departure
    assert o["resimulation_max_torque_deviation_rel"] < 1e-6
    assert p["max_joint_torque_deviation_Nm"] < 1e-3
    growth = results["resimulation"]["policy_growth"]
    assert growth["loop"] == "closed (optimal policy)"
    assert growth["ln_growth_max"] < results["resimulation"]["open_loop_growth"]["ln_growth_max"]


def test_the_optimum_satisfies_the_transcription(results):
    assert results["ocp"]["dynamics_defect_max"] <= 1e-6


@pytest.mark.parametrize("case", ["weak_knee", "weak_knee_with_orthosis"])
def test_weak_knee_bound_is_respected(results, case):
    """Part 2a: the bound (30 % of the ID peak) holds at every node the solver sets, it is active, and the solve that
    meets it is dynamically consistent (no gap)."""
    w = results["prediction"][case]
    assert w["feasible"], (case, w.get("failure"), w.get("max_gap"))
    assert w["bound_respected"] and w["bounded_peak_torque_Nm"] <= w["bound_Nm"] * 1.01
    assert w["tracking_knee_peak_torque_Nm"] > 2.0 * w["bound_Nm"]  # the tracking solution exceeds it (47 vs 16 N·m)
    assert w["max_gap"] <= 1e-6 and w["ocp"]["dynamics_defect_max"] <= 1e-6
    # the continuation's stages in order: the barrier weight never decreases, and the last stage is the result
    assert [s["weight"] for s in w["stages"]] == sorted(s["weight"] for s in w["stages"])
    assert w["stages"][-1]["bounded_peak_torque_Nm"] == w["bounded_peak_torque_Nm"]


def test_the_weak_knee_with_the_orthosis_lets_the_device_carry_the_stance_knee(results):
    """Part 2c: with the bound and the stance lock together the motion changes (the knee no longer flexes against the
    lock in loading response), more than with the bound alone, and the device's torque exceeds the body's bound."""
    both, weak = results["prediction"]["weak_knee_with_orthosis"], results["prediction"]["weak_knee"]
    assert both["knee_angle_rms_change_deg"] > 2.0 * weak["knee_angle_rms_change_deg"]
    assert both["orthosis_peak_torque_Nm"] > both["bound_Nm"]
    assert both["stages"][-1]["device_gain"] == 1.0  # the device as specified in the change file


def test_orthosis_locks_the_knee_in_stance(results):
    """Part 2b: the device carries a knee torque in stance, its energy terms are consistent (dissipation >= 0)."""
    for case in ("orthosis", "weak_knee_with_orthosis"):
        w = results["prediction"][case]
        assert w["feasible"], (case, w.get("failure"), w.get("max_gap"))
        assert w["orthosis_peak_torque_Nm"] > 5.0  # [N·m]
        e = w["orthosis_energy"]
        assert e["dissipated_J"] >= 0.0 and e["positive_work_J"] >= 0.0 >= e["negative_work_J"]
        assert e["work_J"] == pytest.approx(e["positive_work_J"] + e["negative_work_J"], rel=1e-9, abs=1e-12)
