"""``biodyn bench trial``: a whole trial, process start-up included, against OpenSim's IK and ID tools; and a batch.

Trial: OpenSim's ``subject01_walk1`` (``BIODYN_DATA``; 41 markers at 60 Hz, 151 frames, two force plates). Each side
is one fresh process, timed from its start to its exit (wall clock, and the child's CPU time user + system; best of
the repeats). The two sides alternate (biodyn, OpenSim, biodyn, …) so that the load of a shared machine falls on
both; the 1-minute load average is recorded before each run. Python bytecode is cached as in an installed package
(``PYTHONDONTWRITEBYTECODE`` removed, ``PYTHONPYCACHEPREFIX`` in the temporary folder) and one untimed run of each
side fills the cache first.

* **biodyn** — ``biodyn id --model 18seg --markers subject01_walk1.trc --static subject01_static.trc --grf
  subject01_walk1_grf.mot --method optimal`` with the subject's stature and mass: read, build and scale the model,
  calibrate the marker set on the static trial, IK over every frame, 6 Hz smoothing, plate-to-foot assignment,
  optimal accelerations + ID, and every output file written. (biodyn does more than the OpenSim side: the
  calibration, the optimal method's weighted least squares, and more files — ``inverse_dynamics.sto``,
  ``kinematics_q/v/a/a_measured.sto``, ``id_arrays.npz``, ``results.json`` — against OpenSim's IK ``.mot`` and ID
  ``.sto``; no report, no figures.)
* **OpenSim** — ``python -c "import opensim; InverseKinematicsTool(ik.xml).run(); InverseDynamicsTool(id.xml).run()"``
  on the same 18-segment model (as calibrated by biodyn, exported with :func:`biodyn.engines.
  build_opensim_model` and its 41 markers, written to ``.osim`` before the clock starts): IK with the markers'
  tasks (weight 1) and ball-joint coordinate tasks of 1e-8 (:mod:`biodyn.bench.ik`), then ID with OpenSim's 6 Hz
  coordinate filter and the two plates applied to the hindfeet (the OpenSim example's ExternalLoads, bodies
  renamed).

``speedup_vs_opensim_tools`` = OpenSim / biodyn wall time (floor ≥ 5); ``speedup_cpu`` = the same ratio of CPU
times (less sensitive to the machine's load).

Batch: ``biodyn batch`` of 8 copies of the trial (the ``gait18`` pipeline: calibration, IK, top-down, bottom-up
and optimal ID, no tracking, no report) on a local Dask cluster of 2 workers; ``frames_per_second_per_core`` =
8 × 151 frames / wall time / 2 cores.
"""
from __future__ import annotations

import csv
import os
import platform
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from biodyn.datasets import data_dir as _data_dir
from biodyn.engines._opensim import _import_opensim
from biodyn.io import read_sto
from biodyn.io.opensim_setup import read_scale_subject as read_subject
from biodyn.results import write_json

__all__ = ["run", "measure_trial_benchmark", "FLOORS"]

FLOORS = {"speedup_vs_opensim_tools": 5.0}
_OPENSIM_SCRIPT = ("import sys, opensim as osim; osim.Logger.setLevelString('warn'); "
                   "assert osim.InverseKinematicsTool(sys.argv[1]).run(); "
                   "assert osim.InverseDynamicsTool(sys.argv[2]).run()")


def _wall(cmd, *, cwd, env=None) -> tuple[float, float]:
    """Wall time and CPU time (user + system) [s] of ``cmd`` as a new process; raises (with its stderr) if it fails."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    p = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, env=env)
    dt = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if p.returncode != 0:
        raise RuntimeError(f"{' '.join(map(str, cmd[:3]))} … failed ({p.returncode}): {p.stderr.strip()[-800:]}")
    return dt, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)


def _child_env(tmp: Path) -> dict:
    """The environment of the timed processes: bytecode cached in ``tmp`` (as an installed package has it)."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env["PYTHONPYCACHEPREFIX"] = str(tmp / "pycache")
    return env


def _opensim_files(data: Path, folder: Path) -> tuple[Path, Path]:
    """The exported model, markers, ExternalLoads and the IK / ID set-ups for the OpenSim process."""
    from biodyn.bench.ik import _opensim_setup, _trial

    osim = _import_opensim()
    engine, sub, mk = _trial(data)
    tool, om, names = _opensim_setup(engine, sub, mk, folder)  # writes folder/trial.trc (model axes, metres)
    model_file = folder / "subject01_18seg.osim"
    om.printToXML(str(model_file))
    walk = data / "opensim_subject01_walk1"
    grf = walk / "experimental" / "subject01_walk1_grf.mot"
    xml = (walk / "gait2354" / "subject01_walk1_grf.xml").read_text()
    xml = xml.replace("calcn_r", "hindfoot_r").replace("calcn_l", "hindfoot_l").replace(
        "subject01_walk1_grf.mot", str(grf))
    (folder / "grf.xml").write_text(xml)
    ik = osim.InverseKinematicsTool()
    ik.setName("bench")
    ik.set_model_file(str(model_file))
    ik.setMarkerDataFileName(str(folder / "trial.trc"))
    ik.set_IKTaskSet(tool.getIKTaskSet())
    ik.setStartTime(float(mk.time[0]))
    ik.setEndTime(float(mk.time[-1]))
    ik.setOutputMotionFileName(str(folder / "ik.mot"))
    ik.setResultsDir(str(folder))
    ik.set_report_errors(False)
    ik.printToXML(str(folder / "ik.xml"))
    idt = osim.InverseDynamicsTool()
    idt.setName("bench")
    idt.setModelFileName(str(model_file))
    idt.setCoordinatesFileName(str(folder / "ik.mot"))
    idt.setExternalLoadsFileName(str(folder / "grf.xml"))
    idt.setLowpassCutoffFrequency(6.0)
    idt.setStartTime(float(mk.time[0]))
    idt.setEndTime(float(mk.time[-1]))
    idt.setResultsDir(str(folder))
    idt.setOutputGenForceFileName("id.sto")
    idt.printToXML(str(folder / "id.xml"))
    return folder / "ik.xml", folder / "id.xml"


def _batch_setup(data: Path, folder: Path, n: int) -> tuple[Path, list[Path]]:
    """A gait18 set-up (no tracking, no report) and ``n`` copies of the trial (links) with their GRF beside them."""
    walk = data / "opensim_subject01_walk1"
    h, m = read_subject(walk / "gait2354" / "subject01_Setup_Scale.xml")
    setup = folder / "batch.toml"
    setup.write_text(f"""[trial]
markers = "trial.trc"
[subject]
mass_kg = {m}
height_m = {h}
[model]
kind = "gait18"
static = "{walk / 'experimental' / 'subject01_static.trc'}"
[tracking]
enabled = false
[report]
enabled = false
""")
    trials = []
    for k in range(n):
        t = folder / f"s01_{k}.trc"
        os.symlink(walk / "experimental" / "subject01_walk1.trc", t)
        os.symlink(walk / "experimental" / "subject01_walk1_grf.mot", folder / f"s01_{k}.mot")
        trials.append(t)
    return setup, trials


def measure_trial_benchmark(*, data_dir=None, repeats: int = 3, batch_trials: int = 8, opensim: bool = True) -> dict:
    """The figures of the module docstring as a dict."""
    data = Path(data_dir if data_dir is not None else _data_dir())
    walk = data / "opensim_subject01_walk1"
    exp = walk / "experimental"
    h, m = read_subject(walk / "gait2354" / "subject01_Setup_Scale.xml")
    biodyn = shutil.which("biodyn", path=str(Path(sys.executable).parent)) or "biodyn"
    out: dict[str, Any] = {"trial": "opensim_subject01_walk1", "n_frames": 151, "floors": FLOORS,
           "load_average_1min_start": os.getloadavg()[0],
           "machine": {"python": platform.python_version(), "processor": platform.machine(), "cpus": os.cpu_count()}}
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        cmd = [biodyn, "id", "--model", "18seg", "--markers", str(exp / "subject01_walk1.trc"), "--static",
               str(exp / "subject01_static.trc"), "--grf", str(exp / "subject01_walk1_grf.mot"), "--height", str(h),
               "--mass", str(m), "--method", "optimal", "--out", str(tmp / "biodyn"), "--quiet"]
        env = _child_env(tmp)
        sides = {"biodyn": cmd}
        if opensim:
            ik_xml, id_xml = _opensim_files(data, tmp)
            sides["opensim_tools"] = [sys.executable, "-c", _OPENSIM_SCRIPT, str(ik_xml), str(id_xml)]
        for side_cmd in sides.values():  # untimed: fills the bytecode cache
            _wall(side_cmd, cwd=tmp, env=env)
        runs: dict[str, list[dict[str, float]]] = {side: [] for side in sides}
        for _ in range(max(1, repeats)):
            for side, side_cmd in sides.items():
                load = os.getloadavg()[0]
                wall, cpu = _wall(side_cmd, cwd=tmp, env=env)
                runs[side].append({"wall_s": wall, "cpu_s": cpu, "load_average_1min": load})
        out["runs"] = runs
        out["biodyn_wall_s"] = min(r["wall_s"] for r in runs["biodyn"])
        out["biodyn_cpu_s"] = min(r["cpu_s"] for r in runs["biodyn"])
        if opensim:
            out["opensim_tools_wall_s"] = min(r["wall_s"] for r in runs["opensim_tools"])
            out["opensim_tools_cpu_s"] = min(r["cpu_s"] for r in runs["opensim_tools"])
            out["speedup_vs_opensim_tools"] = out["opensim_tools_wall_s"] / out["biodyn_wall_s"]
            out["speedup_cpu"] = out["opensim_tools_cpu_s"] / out["biodyn_cpu_s"]
            out["opensim_id_rows"] = int(read_sto(tmp / "id.sto", rotational=()).n_samples)
            out["pass"] = {"speedup_vs_opensim_tools":
                           bool(out["speedup_vs_opensim_tools"] >= FLOORS["speedup_vs_opensim_tools"])}
        if batch_trials:
            bdir = tmp / "batch"
            bdir.mkdir()
            setup, trials = _batch_setup(data, bdir, batch_trials)
            t0 = time.perf_counter()
            load = os.getloadavg()[0]
            p = subprocess.run([biodyn, "batch", str(setup), *map(str, trials), "--workers", "2", "--out",
                                str(bdir / "out"), "--quiet"], cwd=bdir, capture_output=True, text=True, env=env)
            wall = time.perf_counter() - t0
            summary = bdir / "out" / "summary.csv"
            rows = list(csv.DictReader(summary.read_text().splitlines())) if summary.exists() else []
            out["batch"] = {"trials": batch_trials, "workers": 2, "wall_s": wall, "exit_code": p.returncode,
                            "load_average_1min": load,
                            "ok": sum(r.get("status") == "ok" for r in rows),
                            "frames_per_second_per_core": batch_trials * 151 / wall / 2}
    out["load_average_1min_end"] = os.getloadavg()[0]
    return out


def run(*, json_path, quiet: bool = False) -> dict:
    """Entry point of ``biodyn bench trial --json FILE``."""
    res = measure_trial_benchmark()
    Path(json_path).parent.mkdir(parents=True, exist_ok=True)
    write_json(json_path, res)
    if not quiet:
        line = (f"bench trial (subject01_walk1, 151 frames; load {res['load_average_1min_start']:.1f}): biodyn id "
                f"{res['biodyn_wall_s']:.2f} s (CPU {res['biodyn_cpu_s']:.2f} s)")
        if "speedup_vs_opensim_tools" in res:
            line += (f", OpenSim IK + ID tools {res['opensim_tools_wall_s']:.2f} s (CPU "
                     f"{res['opensim_tools_cpu_s']:.2f} s): speedup_vs_opensim_tools "
                     f"{res['speedup_vs_opensim_tools']:.2f} (floor {FLOORS['speedup_vs_opensim_tools']:g}; "
                     f"CPU ratio {res['speedup_cpu']:.2f})")
        if "batch" in res:
            b = res["batch"]
            line += (f"; batch of {b['trials']} on 2 workers {b['wall_s']:.1f} s ({b['ok']} ok): "
                     f"{b['frames_per_second_per_core']:.1f} frames/s/core")
        print(line)
    return res
