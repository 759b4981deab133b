"""``biodyn reproduce ocp-gait``: optimal-control tracking of a gait cycle of subject01_walk1 with foot–ground contact.

Data: ``opensim_subject01_walk1`` (markers at 60 Hz, one force channel per foot of the instrumented treadmill;
72.6 kg, 1.8034 m).

Chain:

1. ``biodyn id --model 18seg`` (bottom-up) on the trial: the measured kinematics and per-foot ground reactions;
2. the contact spheres fitted to the trial in the gait layout of ``biodyn fit-contact`` and ``biodyn reproduce
   contact-gait`` (:data:`~biodyn.pipeline._contact_track.GAIT_FIT_OPTIONS`: metatarsal spheres on the hindfoot, a toe
   sphere, friction per sphere, the belt speed fitted; every third frame, as ``fit-contact --every 3``) — written as
   ``OUT/contact_model.toml``;
3. the tracking OCP (:mod:`biodyn.simulation.ocp`) of the first right-foot cycle (strike to strike), nodes at the
   capture interval, warm-started from the inverse dynamics of the trapezoidal step, solved by Crocoddyl's FDDP;
4. the checks: tracking and GRF RMS, residual force RMS, the dynamics defect recomputed from the solution, and the
   optimal actuation re-simulated open loop with biodyn's trapezoidal rule on the OCP grid and on a 4× finer grid
   (``resimulation.own_grid``, ``fine_grid``: the open-loop motion amplifies a perturbation by up to e^59 over the
   cycle, ``resimulation.open_loop_growth``), and the optimal policy — the optimal torques plus FDDP's feedback gains —
   replayed through the same integrator on the OCP grid (``resimulation.policy``, whose error is
   ``ocp.resimulation_max_error_rad``; ``resimulation.policy_growth`` the closed loop's growth);
5. prediction (issue 14 part 2, :mod:`biodyn.simulation.predict`), each warm-started from the tracking solution with
   the tracking weights × 0.1: (a) ``weak_knee``, the right knee's flexion torque (``knee_r_rz``) bounded at 30 % of
   its ID peak (a quadratic barrier, weight continuation); (b) ``orthosis``, the KAFO of ``ORTHOSIS_TOML`` (written
   to ``OUT/orthosis_change.toml`` and read back); (c) ``weak_knee_with_orthosis``, both. Each writes its folder
   (``results.json``, ``prediction_arrays.npz``, ``report.html``).

Floors (part 1): ``ocp.tracking_rms_deg_max`` ≤ 3, ``ocp.pelvis_rms_m`` ≤ 0.02, ``ocp.grf_rms_pct_bw.y`` ≤ 10,
``ocp.residual_force_rms_pct_bw`` ≤ 2, ``ocp.dynamics_defect_max`` ≤ 1e-6, ``ocp.solve_time_s`` ≤ 600; each is
reported in ``floors`` with its verdict. Axes as OpenSim's ground (x antero-posterior, y vertical, z medio-lateral).
"""
from __future__ import annotations

import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

from biodyn.datasets import dataset_path
from biodyn.dynamics.contact import write_contact_model_toml
from biodyn.dynamics.contact_fit import fit_contact_model, read_contact_reference
from biodyn.errors import BiodynError, SimulationDivergedError
from biodyn.pipeline._contact_track import GAIT_FIT_OPTIONS
from biodyn.results import write_json
from biodyn.simulation.ocp import OCPOptions, track_gait_cycle
from biodyn.simulation.predict import PredictionChange, TorqueBound, predict_gait_cycle, read_change_toml

DATASET = "opensim_subject01_walk1"
FIT_EVERY = 3  # the contact fit uses every third frame (as `biodyn reproduce contact-gait`)
HEIGHT_M, MASS_KG = 1.8034, 72.6
FLOORS = {"tracking_rms_deg_max": 3.0, "pelvis_rms_m": 0.02, "grf_rms_pct_bw.y": 10.0,
          "residual_force_rms_pct_bw": 2.0, "dynamics_defect_max": 1e-6, "solve_time_s": 600.0}
WEAK_KNEE = "knee_r_rz"
WEAK_FRACTION = 0.3
WEAK_TRACKING = 0.1  # the weakened tracking cost of the predictions (coordinate, velocity and GRF weights × 0.1)
PREDICT_ITER = 10  # FDDP iterations per stage of a bounded prediction (the bound's continuation: BOUND_WEIGHTS)
ORTHOSIS_ITER = 60  # FDDP iterations of the orthosis prediction (no bound: one stage)
#: The KAFO of part 2b, on the right leg: a stance lock at the knee angle of the right foot strike, engaged by the
#: right heel's contact force (a stance-control KAFO's heel-triggered lock), 1 kg on the shank.
ORTHOSIS_TOML = """# biodyn predict change file: a stance-control knee-ankle-foot orthosis on the right leg
[tracking]
factor = 0.1                  # [1] the weakened tracking cost

[orthosis]
side = "r"
stiffness_Nm_per_rad = 300.0  # [N·m/rad] stance lock
damping_Nms_per_rad = 3.0     # [N·m·s/rad]
lock_angle_deg = "strike"     # the measured right knee angle at the right foot strike
lock_trigger = "heel"         # the right heel's contact force engages the lock (released at heel-off)
contact_threshold_N = 50.0    # [N] right-heel normal contact force at half engagement
switch_width_N = 20.0         # [N]
mass_kg = 1.0                 # [kg] added to the right shank at its centre of mass
"""


def _reference(folder: Path, out: Path):
    exp = folder / "experimental"
    cmd = [sys.executable, "-m", "biodyn.cli", "id", "--model", "18seg", "--markers", str(exp / "subject01_walk1.trc"),
           "--static", str(exp / "subject01_static.trc"), "--grf", str(exp / "subject01_walk1_grf.mot"), "--height",
           str(HEIGHT_M), "--mass", str(MASS_KG), "--method", "bottom-up", "--out", str(out), "--quiet"]
    run = subprocess.run(cmd, capture_output=True, text=True)
    if run.returncode != 0:
        raise BiodynError(f"ocp-gait: `biodyn id` failed on {exp}: {run.stderr.strip().splitlines()[-1:]}")
    return read_contact_reference(out)


def _floors(m: dict) -> dict:
    vals = {"tracking_rms_deg_max": m["tracking_rms_deg_max"], "pelvis_rms_m": m["pelvis_rms_m"],
            "grf_rms_pct_bw.y": m["grf_rms_pct_bw"]["y"], "residual_force_rms_pct_bw": m["residual_force_rms_pct_bw"],
            "dynamics_defect_max": m["dynamics_defect_max"], "solve_time_s": m["solve_time_s"]}
    return {k: {"value": vals[k], "floor": f, "met": bool(vals[k] <= f)} for k, f in FLOORS.items()}


def compute_ocp_gait(data=None, /, *, out: Path, progress=None, max_iter: int = 60) -> dict:
    """Run the chain of the module docstring; returns the ``results.json`` content (and writes the sub-folders)."""
    folder = Path(data) / DATASET if data is not None else dataset_path(DATASET)
    ref = _reference(folder, out / "id")
    contact = fit_contact_model(ref.decimated(FIT_EVERY), **GAIT_FIT_OPTIONS).contact
    write_contact_model_toml(out / "contact_model.toml", contact)
    opts = OCPOptions(dt=1.0 / 60.0, max_iter=max_iter)
    track = track_gait_cycle(ref, contact, out=out / "tracking", options=opts, progress=progress)
    m = track["ocp"]
    results = {"ocp": m, "resimulation": track["resimulation"], "floors": _floors(m), "info": track["info"]}
    results["prediction"] = _predictions(ref, contact, track["solution"], out, opts, progress)
    return results


def _predictions(ref, contact, sol, out: Path, opts: OCPOptions, progress) -> dict:
    """Part 2: (a) the weak knee, (b) the orthosis (from its TOML file, written to OUT), (c) both."""
    (out / "orthosis_change.toml").write_text(ORTHOSIS_TOML)
    orth = read_change_toml(out / "orthosis_change.toml").orthosis
    weak = TorqueBound(WEAK_KNEE, fraction_of_id_peak=WEAK_FRACTION)
    cases = {"orthosis": PredictionChange(WEAK_TRACKING, WEAK_TRACKING, orthosis=orth,
                                          source=str(out / "orthosis_change.toml")),
             "weak_knee": PredictionChange(WEAK_TRACKING, WEAK_TRACKING, bound=weak, source="weak knee"),
             "weak_knee_with_orthosis": PredictionChange(WEAK_TRACKING, WEAK_TRACKING, bound=weak, orthosis=orth,
                                                         source="weak knee + " + str(out / "orthosis_change.toml"))}
    res = {}
    for name, change in cases.items():
        t = time.perf_counter()
        try:
            n = PREDICT_ITER if change.bound is not None else ORTHOSIS_ITER
            p = predict_gait_cycle(ref, contact, change, tracking=sol, options=replace(opts, max_iter=n),
                                   progress=progress, out=out / name)
        except SimulationDivergedError as exc:  # a prediction that fails is reported with the reason, not hidden
            res[name] = {"solve_time_s": time.perf_counter() - t, "feasible": False, "converged": False,
                         "knee_peak_torque_Nm": None, "knee_angle_rms_change_deg": None,
                         "orthosis_peak_torque_Nm": None, "failure": str(exc)}
            continue
        res[name] = dict(p["prediction"], ocp=p["ocp"])
    return res


def run(*, out, data=None, seeds=1, quiet=False):
    """Entry point of ``biodyn reproduce ocp-gait``: writes ``OUT/results.json`` (and the per-solve folders)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)

    def report(row):
        if not quiet:
            stage = f"prediction stage {row['stage']}/{row['stages']}: " if row.get("stages") else ""
            print(f"{stage}iter {row['iter']:3d}  cost {row['cost']:.5e}  max gap {row['ffeas']:.2e}  step "
                  f"{row['step']:.3f}  {row['time_s']:.1f} s", flush=True)

    results = compute_ocp_gait(data, out=out, progress=report)
    results["seeds_unused"] = int(seeds)
    write_json(out / "results.json", results)
    if not quiet:
        m = results["ocp"]
        bad = [k for k, f in results["floors"].items() if not f["met"]]
        print(f"ocp-gait: {m['iterations']} iterations, {m['solve_time_s']:.0f} s; tracking RMS max "
              f"{m['tracking_rms_deg_max']:.2f} deg, pelvis {100 * m['pelvis_rms_m']:.2f} cm, GRF y "
              f"{m['grf_rms_pct_bw']['y']:.1f} % BW, residual force {m['residual_force_rms_pct_bw']:.2f} % BW, defect "
              f"{m['dynamics_defect_max']:.1e}; floors not met: {bad or 'none'} -> {out / 'results.json'}")
        for name, p in results["prediction"].items():
            if p.get("knee_peak_torque_Nm") is None:
                print(f"ocp-gait prediction {name}: FAILED ({p.get('failure')})")
                continue
            orth = p.get("orthosis_peak_torque_Nm")
            print(f"ocp-gait prediction {name}: {p['solve_time_s']:.0f} s, feasible {p['feasible']}, knee peak torque "
                  f"{p['knee_peak_torque_Nm']:.1f} N·m (tracking {p['tracking_knee_peak_torque_Nm']:.1f}), knee angle "
                  f"RMS change {p['knee_angle_rms_change_deg']:.2f} deg"
                  + (f", orthosis peak torque {orth:.1f} N·m" if orth is not None else ""))
    return results
