"""Coordinates files for .osim models read as OpenSim 4.6 reads them (issue 10, part 1), against OpenSim's own tools.

OpenSim (InverseDynamicsTool, STOFileAdapter, StatesTrajectory, Storage) runs in a fresh interpreter: once ezc3d
(another SWIG module) is loaded in this process SWIG's shared type table breaks some OpenSim calls, and the tool changes the
working directory.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from biodyn.cli import main
from biodyn.errors import BiodynWarning
from biodyn.io import read_sto, write_mot

pytestmark = pytest.mark.data  # every test reads ../shared/data (the shared_data fixture fails under CI=true)

WALK = "opensim_subject01_walk1"
RUN = "bmc_duarte_gait_and_running/opensim_running_ModSim2018"
LEGS = ("hip_flexion", "hip_adduction", "hip_rotation", "knee_angle", "ankle_angle", "subtalar_angle", "mtp_angle")

_ID_TOOL = r"""
import sys, opensim as osim
osim.Logger.setLevelString("error")
assert osim.InverseDynamicsTool(sys.argv[1]).run()
"""


def _setup_xml(path, *, model, coordinates, external_loads, cutoff, t0, t1, results, out_name="id.sto"):
    path.write_text(f"""<?xml version="1.0" encoding="UTF-8"?>
<OpenSimDocument Version="40000"><InverseDynamicsTool name="test">
<results_directory>{results}</results_directory><model_file>{model}</model_file>
<time_range>{t0} {t1}</time_range><forces_to_exclude>Muscles</forces_to_exclude>
<external_loads_file>{external_loads or 'Unassigned'}</external_loads_file>
<coordinates_file>{coordinates}</coordinates_file>
<lowpass_cutoff_frequency_for_coordinates>{cutoff}</lowpass_cutoff_frequency_for_coordinates>
<output_gen_force_file>{out_name}</output_gen_force_file>
</InverseDynamicsTool></OpenSimDocument>
""")
    return path


def opensim_id(tmp, name, *, model, coordinates, external_loads, cutoff=6.0, t0=0.0, t1=10.0):
    """OpenSim 4.6's InverseDynamicsTool on these files; its generalized forces as read by read_sto."""
    d = tmp / f"osim_{name}"
    d.mkdir()
    setup = _setup_xml(d / "setup.xml", model=model, coordinates=coordinates, external_loads=external_loads,
                       cutoff=cutoff, t0=t0, t1=t1, results=d)
    subprocess.run([sys.executable, "-c", _ID_TOOL, str(setup)], check=True, cwd=d, capture_output=True)
    return read_sto(d / "id.sto", rotational=())


def loads_with_absolute_datafile(tmp, xml, datafile):
    """A copy of an ExternalLoads XML whose <datafile> is the given file (the shipped ones point elsewhere)."""
    import re

    text = Path(xml).read_text()
    out = tmp / f"loads_{Path(xml).stem}.xml"
    out.write_text(re.sub(r"<datafile>.*?</datafile>", f"<datafile>{datafile}</datafile>", text, flags=re.S))
    return out


def biodyn_id(tmp, name, *args):
    out = tmp / f"biodyn_{name}"
    main(["id", *map(str, args), "--out", str(out), "--quiet"])
    return read_sto(out / "inverse_dynamics.sto", rotational=()), json.loads((out / "results.json").read_text())


def worst_of_peak(a, b, columns=None):
    """max over columns of max|a − b| / max|b| (columns: default all of b's)."""
    cols = columns or b.labels
    assert a.n_samples == b.n_samples and np.abs(a.time - b.time).max() < 1e-9
    return max(np.abs(a.get(c) - b.get(c)).max() / max(np.abs(b.get(c)).max(), 1e-9) for c in cols)


def _opensim_py(code, *args, cwd):
    return subprocess.run([sys.executable, "-c", code, *map(str, args)], check=True, cwd=cwd, capture_output=True,
                          text=True).stdout


# ------------------------------------------------------------------------------------------------ units rule
def test_no_indegrees_line_is_read_as_opensim_storage_reads_it(tmp_path, shared_data):
    """Without inDegrees, OpenSim 4.6's Storage takes a .mot without version= as degrees, anything else as radians."""
    from biodyn.io.opensim_files import storage_angle_unit

    body = "nRows=2\nnColumns=2\nendheader\ntime\thip\n0\t10\n1\t20\n"
    files = {"simm.mot": "trial\n" + body, "v1.mot": "trial\nversion=1\n" + body, "plain.sto": "trial\n" + body,
             "yes.sto": "trial\ninDegrees=yes\n" + body, "no.mot": "trial\ninDegrees=no\n" + body}
    for n, text in files.items():
        (tmp_path / n).write_text(text)
    paths = [tmp_path / n for n in files] + [shared_data / WALK / "gait2392/OutputReference/subject01_walk1_ik.mot",
                                             shared_data / WALK / "gait2354/OutputReference/subject01_walk1_ik.mot"]
    code = ("import sys, opensim as o\no.Logger.setLevelString('error')\n"
            "for p in sys.argv[1:]: print('inDegrees', o.Storage(p).isInDegrees())")
    osim = [ln.split()[1] for ln in _opensim_py(code, *paths, cwd=tmp_path).splitlines() if ln.startswith("inDeg")]
    ours = [storage_angle_unit(read_sto(p, rotational=(), angle_unit="rad").meta["header"], p) == "deg"
            for p in paths]
    assert ours == [s == "True" for s in osim]
    assert ours == [True, False, False, True, True, True, True]  # a SIMM .mot is degrees even with inDegrees=no
    from biodyn.errors import UnitsWarning

    with pytest.warns(UnitsWarning, match="OpenSim 4.6 reads a .mot without a version= line as degrees"):
        t = read_sto(tmp_path / "no.mot")
    assert t.meta["in_degrees"] is False and t.get("hip")[0] == 10.0  # biodyn follows the header it states


# ------------------------------------------------------------------------------------------------ gait2354 spellings
_WRITERS = r"""
import sys, numpy as np, opensim as osim
model_path, npz, out_table, out_states, out_reporter = sys.argv[1:6]
d = np.load(npz)
t, q, names = d["time"], d["q"], list(d["names"])
table = osim.TimeSeriesTable()
table.setColumnLabels(names)
for i in range(t.size):
    table.appendRow(float(t[i]), osim.RowVector.createFromMat(q[i]))
osim.STOFileAdapter.write(table, out_table)
m = osim.Model(model_path)
s = m.initSystem()
cs = m.getCoordinateSet()
traj = osim.StatesTrajectory()
for i in range(t.size):
    s.setTime(float(t[i]))
    for k, n in enumerate(names):
        cs.get(n).setValue(s, float(q[i, k]), False)
    traj.append(s)
osim.STOFileAdapter.write(traj.exportToTable(m), out_states)
m = osim.Model(model_path)
reporter = osim.TableReporter()
reporter.setName("coordinates")
for n in names:
    reporter.addToReport(m.getCoordinateSet().get(n).getOutput("value"))
m.addComponent(reporter)
s = m.initSystem()
cs = m.getCoordinateSet()
for i in range(t.size):
    s.setTime(float(t[i]))
    for k, n in enumerate(names):
        cs.get(n).setValue(s, float(q[i, k]), False)
    m.realizeReport(s)
osim.STOFileAdapter.write(reporter.getTable(), out_reporter)
"""


@pytest.fixture(scope="module")
def gait2354_spellings(shared_data, tmp_path_factory):
    """The shipped IK (degrees) rewritten: radians, state paths (with zero speeds), STOFileAdapter, StatesTrajectory."""
    tmp = tmp_path_factory.mktemp("spellings")
    d = shared_data / WALK / "gait2354"
    model = d / "OutputReference/subject01_simbody.osim"
    deg = d / "OutputReference/subject01_walk1_ik.mot"
    from biodyn.timeseries import TimeSeries

    ik = read_sto(deg, rotational=(), angle_unit="rad")
    rot = np.array([n not in ("pelvis_tx", "pelvis_ty", "pelvis_tz") for n in ik.labels])
    q = np.where(rot, np.deg2rad(ik.values), ik.values)
    files = {"deg": deg, "rad": tmp / "rad.sto"}
    write_mot(files["rad"], TimeSeries(ik.time, q, labels=ik.labels), in_degrees=False, rotational=())
    code = ("import sys, opensim as o\no.Logger.setLevelString('error')\nm = o.Model(sys.argv[1])\n"
            "for c in sys.argv[2:]: print('joint', m.getCoordinateSet().get(c).getJoint().getName())")
    joints = [ln.split()[1] for ln in _opensim_py(code, model, *ik.labels, cwd=tmp).splitlines()
              if ln.startswith("joint ")]
    labels = [f"/jointset/{j}/{c}/{kind}" for j, c in zip(joints, ik.labels) for kind in ("value", "speed")]
    vals = np.column_stack([x for k in range(q.shape[1]) for x in (q[:, k], np.zeros(ik.n_samples))])
    files["state paths"] = tmp / "state_paths.sto"
    write_mot(files["state paths"], TimeSeries(ik.time, vals, labels=tuple(labels)), in_degrees=False, rotational=())
    np.savez(tmp / "q.npz", time=ik.time, q=q, names=np.array(ik.labels))
    files["STOFileAdapter"], files["StatesTrajectory"] = tmp / "table.sto", tmp / "states.sto"
    files["TableReporter"] = tmp / "reporter.sto"
    _opensim_py(_WRITERS, model, tmp / "q.npz", files["STOFileAdapter"], files["StatesTrajectory"],
                files["TableReporter"], cwd=tmp)
    grf = shared_data / WALK / "experimental/subject01_walk1_grf.mot"
    loads = loads_with_absolute_datafile(tmp, d / "subject01_walk1_grf.xml", grf)
    return tmp, model, files, grf, loads


def test_same_motion_in_every_spelling_gives_the_same_id_and_equals_opensim(gait2354_spellings):
    tmp, model, files, grf, loads = gait2354_spellings
    runs = {k: biodyn_id(tmp, k.replace(" ", "_"), "--model", model, "--coordinates", f, "--grf", grf,
                         "--external-loads", loads, "--t0", 0.4, "--t1", 1.6) for k, f in files.items()}
    ref, _ = runs["deg"]
    for k, (sto, res) in runs.items():
        assert sto.n_samples == 73
        assert np.abs(sto.values - ref.values).max() <= 1e-9 * max(1.0, np.abs(ref.values).max()), k
    info = {k: r["filters"]["coordinates_file"] for k, (_, r) in runs.items()}
    assert info["deg"]["angle_unit"] == "deg" and info["deg"]["angle_unit_from"] == "inDegrees"
    assert info["rad"]["angle_unit"] == "rad"
    assert info["STOFileAdapter"]["angle_unit_from"].startswith("OpenSim Storage rule")  # no inDegrees line
    assert info["state paths"]["columns"] == "state paths" and info["StatesTrajectory"]["columns"] == "state paths"
    assert info["StatesTrajectory"]["ignored_columns"] > 100  # muscle activations and fibre lengths
    assert info["TableReporter"]["columns"] == "state paths" and info["TableReporter"]["ignored_columns"] == 0
    sp = info["state paths"]["speeds_in_file"]
    assert sp["used"] is False and sp["max_abs_diff_from_spline_derivative"]["hip_flexion_r"] > 0.5  # zeros written
    # OpenSim's own tool on the same files (it reads degrees, radians and STOFileAdapter's file alike)
    for k in ("deg", "rad", "STOFileAdapter"):
        osim = opensim_id(tmp, k, model=model, coordinates=files[k], external_loads=loads, t0=0.4, t1=1.6)
        assert worst_of_peak(runs[k][0], osim) <= 1e-6, k


def test_state_path_files_fool_opensims_own_tool(gait2354_spellings):
    """OpenSim 4.6's InverseDynamicsTool matches columns by coordinate name only: a StatesTrajectory file is read as
    'Assuming default value' for every coordinate (a static default pose), silently. biodyn reads the motion."""
    tmp, model, files, grf, loads = gait2354_spellings
    osim = opensim_id(tmp, "states", model=model, coordinates=files["StatesTrajectory"], external_loads=loads,
                      t0=0.4, t1=1.6)
    ours, _ = biodyn_id(tmp, "states_again", "--model", model, "--coordinates", files["StatesTrajectory"], "--grf",
                        grf, "--external-loads", loads, "--t0", 0.4, "--t1", 1.6)
    assert worst_of_peak(ours, osim) > 0.5


def test_own_kinematics_q_sto_reads_back_as_radians(gait2354_spellings):
    """kinematics_q.sto (inDegrees=no) as --coordinates: the same q, not q·π/180 (eca7565 read it as degrees)."""
    tmp, model, files, grf, loads = gait2354_spellings
    biodyn_id(tmp, "first", "--model", model, "--coordinates", files["deg"], "--grf", grf, "--external-loads", loads,
              "--t0", 0.4, "--t1", 1.6)
    first = np.load(tmp / "biodyn_first/id_arrays.npz")
    _, res = biodyn_id(tmp, "second", "--model", model, "--coordinates", tmp / "biodyn_first/kinematics_q.sto",
                       "--grf", grf, "--external-loads", loads, "--filter", "none")
    second = np.load(tmp / "biodyn_second/id_arrays.npz")
    assert res["filters"]["coordinates_file"]["angle_unit"] == "rad"
    np.testing.assert_allclose(second["q"], first["q"], rtol=0, atol=1e-12)


def test_speeds_from_the_file_on_request(gait2354_spellings):
    """--speeds file: q̇ is the file's /speed columns (at the samples, exactly), q̈ their spline's derivative."""
    from biodyn.signal.opensim_processing import fit_natural_spline
    from biodyn.timeseries import TimeSeries

    tmp, model, files, grf, loads = gait2354_spellings
    biodyn_id(tmp, "for_speeds", "--model", model, "--coordinates", files["deg"], "--grf", grf, "--external-loads",
              loads, "--t0", 0.4, "--t1", 1.6)
    arr = np.load(tmp / "biodyn_for_speeds/id_arrays.npz")
    t, q, v = arr["time"], arr["q"], 1.01 * arr["v"]  # speeds that are not the derivative of q
    paths = read_sto(files["state paths"], rotational=(), angle_unit="rad").labels[::2]
    labels = [x for p in paths for x in (p, p.replace("/value", "/speed"))]
    vals = np.column_stack([x for k in range(q.shape[1]) for x in (q[:, k], v[:, k])])
    f = write_mot(tmp / "with_speeds.sto", TimeSeries(t, vals, labels=tuple(labels)), in_degrees=False, rotational=())
    common = ("--model", model, "--coordinates", f, "--grf", grf, "--external-loads", loads, "--filter", "none")
    used, res = biodyn_id(tmp, "speeds_file", *common, "--speeds", "file")
    fromq, res_q = biodyn_id(tmp, "speeds_spline", *common)
    got = np.load(tmp / "biodyn_speeds_file/id_arrays.npz")
    np.testing.assert_allclose(got["v"], v, rtol=0, atol=1e-12)
    np.testing.assert_allclose(got["a"], fit_natural_spline(t, v, degree=5)(t, 1), rtol=0, atol=1e-8)
    assert res["filters"]["coordinates_file"]["speeds_in_file"]["used"] is True
    assert res_q["filters"]["coordinates_file"]["speeds_in_file"]["used"] is False
    assert np.abs(np.load(tmp / "biodyn_speeds_spline/id_arrays.npz")["v"] - v).max() > 1e-3
    assert np.abs(used.values - fromq.values).max() > 1.0


def test_angle_unit_option_overrides_the_header(gait2354_spellings):
    tmp, model, files, grf, loads = gait2354_spellings
    common = ("--model", model, "--grf", grf, "--external-loads", loads, "--t0", 0.4, "--t1", 1.6)
    a, res = biodyn_id(tmp, "forced_rad", "--coordinates", files["deg"], "--angle-unit", "rad", *common)
    assert res["filters"]["coordinates_file"]["angle_unit_from"] == "argument"
    q = np.load(tmp / "biodyn_forced_rad/id_arrays.npz")["q"]
    assert np.abs(q[:, 6]).max() > 10  # hip flexion degrees taken as radians, as asked
    with pytest.raises(SystemExit) as exc:
        main(["id", "--coordinates", str(files["deg"]), "--angle-unit", "grad", *map(str, common), "--out",
              str(tmp / "bad")])
    assert exc.value.code == 2


def test_filter_is_honoured_or_refused_and_engine_inferred(gait2354_spellings, capsys):
    tmp, model, files, grf, loads = gait2354_spellings
    common = ("--model", model, "--coordinates", files["deg"], "--grf", grf, "--external-loads", loads, "--t0", 0.4,
              "--t1", 1.6)
    filtered, _ = biodyn_id(tmp, "f6", *common)
    raw, res = biodyn_id(tmp, "fnone", *common, "--filter", "none")
    assert res["engine"] == "opensim"  # no --engine given
    assert np.abs(raw.values - filtered.values).max() > 10.0
    osim = opensim_id(tmp, "nofilter", model=model, coordinates=files["deg"], external_loads=loads, cutoff=-1,
                      t0=0.4, t1=1.6)
    assert worst_of_peak(raw, osim) <= 1e-6
    for bad, what in ((("--filter", "ssa"), "--filter ssa is not available for an .osim model"),
                      (("--engine", "pinocchio"), "use --engine opensim")):
        with pytest.raises(SystemExit) as exc:
            main(["id", *map(str, common), *bad, "--out", str(tmp / "refused")])
        err = capsys.readouterr().err
        assert exc.value.code == 2 and what in err and len(err.strip().splitlines()) == 1


def test_header_count_mismatch_is_one_line(gait2354_spellings, capsys):
    tmp, model, files, grf, loads = gait2354_spellings
    bad = tmp / "bad_rows.sto"
    bad.write_text(Path(files["rad"]).read_text().replace("nRows=73", "nRows=80"))
    with pytest.raises(SystemExit) as exc:
        main(["id", "--model", str(model), "--coordinates", str(bad), "--grf", str(grf), "--external-loads",
              str(loads), "--out", str(tmp / "bad_out")])
    err = capsys.readouterr().err.strip()
    assert exc.value.code == 2 and len(err.splitlines()) == 1
    assert "nRows=80 but the file has 73 data rows" in err and "bad_rows.sto" in err


# ------------------------------------------------------------------------------------------------ gait2392
def test_gait2392_simm_mot_without_indegrees_equals_opensim(shared_data, tmp_path):
    """gait2392's IK file: SIMM header, no inDegrees, 165 columns (markers, GRF) — degrees, as OpenSim reads it."""
    d = shared_data / WALK / "gait2392"
    model, ik = d / "OutputReference/subject01_simbody.osim", d / "OutputReference/subject01_walk1_ik.mot"
    grf = shared_data / WALK / "experimental/subject01_walk1_grf.mot"
    loads = loads_with_absolute_datafile(tmp_path, d / "subject01_walk1_grf.xml", grf)
    ours, res = biodyn_id(tmp_path, "g2392", "--model", model, "--coordinates", ik, "--grf", grf,
                          "--external-loads", loads, "--t0", 0.5, "--t1", 1.6)
    info = res["filters"]["coordinates_file"]
    assert info["angle_unit"] == "deg" and "without version" in info["angle_unit_from"]
    assert info["ignored_columns"] == 164 - 23
    osim = opensim_id(tmp_path, "g2392", model=model, coordinates=ik, external_loads=loads, t0=0.5, t1=1.6)
    assert worst_of_peak(ours, osim) <= 1e-6


# ------------------------------------------------------------------------------------------------ Rajagopal running
@pytest.fixture(scope="module")
def running(shared_data, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("running")
    d = shared_data / RUN
    grf = d / "ExpData/grf_run.mot"
    loads = loads_with_absolute_datafile(tmp, d / "ID/grf_setup.xml", grf)
    return tmp, d / "Scale/Rajagopal2015_scaled.osim", d / "IK/results/ik_output_run.mot", grf, loads


def test_running_trial_as_shipped_matches_the_opensim3_reference(running, capsys):
    """Patella coordinates in degrees (OpenSim 3): warned, computed from the coupler; leg moments vs the folder's ID."""
    tmp, model, ik, grf, loads = running
    capsys.readouterr()
    ours, res = biodyn_id(tmp, "shipped", "--model", model, "--coordinates", ik, "--grf", grf,
                          "--external-loads", loads, "--t0", 0, "--t1", 0.72)
    msgs = capsys.readouterr().err.splitlines()  # biodyn's CLI prints each warning on one line
    beta = [m for m in msgs if "BiodynWarning" in m and "knee_angle_r_beta violates its coupler" in m]
    assert len(beta) == 1 and "by up to 91.4" in beta[0] and "in degrees" in beta[0]
    cp = res["filters"]["coordinates_file"]["couplers"]["knee_angle_r_beta"]
    assert cp["independent"] == ["knee_angle_r"] and cp["values"] == "coupler"
    assert cp["worst_violation"] == pytest.approx(91.4043, abs=1e-3)
    ref = read_sto(model.parent.parent / "ID/results/inverse_dynamics.sto", rotational=())
    np.testing.assert_allclose(ours.time, ref.time, atol=5e-9)  # the reference's first row is at -4.1e-7 s
    for col in [f"{c}_{s}_moment" for c in LEGS for s in "rl"]:
        x, y = ours.get(col), ref.get(col)
        rms = np.sqrt(np.mean((x - y) ** 2))
        assert rms <= 0.01 * np.abs(y).max(), (col, rms / np.abs(y).max())


def test_running_trial_equals_opensims_tool_with_couplers_from_file_and_from_model(running):
    tmp, model, ik, grf, loads = running
    common = ("--model", model, "--grf", grf, "--external-loads", loads, "--t0", 0, "--t1", 0.72)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BiodynWarning)
        as_file, _ = biodyn_id(tmp, "cfile", "--coordinates", ik, "--couplers", "file", *common)
        as_model, _ = biodyn_id(tmp, "cmodel", "--coordinates", ik, *common)
    # OpenSim on the shipped file: its patella "radians" are degrees, like biodyn --couplers file
    osim_file = opensim_id(tmp, "shipped", model=model, coordinates=ik, external_loads=loads, t0=0.0, t1=0.72)
    assert worst_of_peak(as_file, osim_file) <= 1e-6
    assert worst_of_peak(as_model, osim_file, ["hip_flexion_r_moment"]) > 0.5  # the OpenSim 3 quirk's size
    # OpenSim on the file with the coupler's values written in radians: biodyn's default
    from biodyn.dynamics.opensim_coordinates import read_model_coordinates
    from biodyn.engines import OpenSimEngine
    from biodyn.timeseries import TimeSeries

    eng = OpenSimEngine(model)
    assert eng.couplers == (("knee_angle_r_beta", ("knee_angle_r",), 1.0),
                            ("knee_angle_l_beta", ("knee_angle_l",), 1.0))
    x = np.linspace(-2.0, 0.1, 7)
    np.testing.assert_allclose(eng.evaluate_coupler("knee_angle_r_beta", x), x, rtol=0, atol=1e-15)  # LinearFunction
    from biodyn.errors import ModelError

    with pytest.raises(ModelError, match="'knee_angle_r' is not the dependent coordinate"):
        eng.evaluate_coupler("knee_angle_r", x)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BiodynWarning)
        mc = read_model_coordinates(eng, ik)
    beta = mc.labels.index("knee_angle_r_beta")
    np.testing.assert_array_equal(mc.values[:, beta], mc.values[:, mc.labels.index("knee_angle_r")])
    fixed = write_mot(tmp / "coupled_rad.sto", TimeSeries(mc.time, mc.values, labels=mc.labels), in_degrees=False,
                      rotational=())
    osim_fixed = opensim_id(tmp, "fixed", model=model, coordinates=fixed, external_loads=loads, t0=0.0, t1=0.72)
    assert worst_of_peak(as_model, osim_fixed) <= 1e-6


def test_missing_locked_coordinates_take_their_default_and_free_ones_are_refused(running, capsys):
    tmp, model, ik, grf, loads = running
    from biodyn.timeseries import TimeSeries

    tab = read_sto(ik, rotational=(), angle_unit="rad")
    n = slice(30, 70)  # a few dozen frames keep the 80-muscle model quick (their padding stays inside the GRF)
    drop = {"mtp_angle_r", "mtp_angle_l", "subtalar_angle_r", "wrist_flex_r", "knee_angle_r_beta"}
    keep = [k for k, c in enumerate(tab.labels) if c not in drop]
    part = TimeSeries(tab.time[n], tab.values[n][:, keep], labels=tuple(tab.labels[k] for k in keep))
    short = write_mot(tmp / "short_full.mot", TimeSeries(tab.time[n], tab.values[n], labels=tab.labels),
                      in_degrees=True, rotational=())
    missing = write_mot(tmp / "short_missing.mot", part, in_degrees=True, rotational=())
    common = ("--model", model, "--grf", grf, "--external-loads", loads)
    full, _ = biodyn_id(tmp, "short_full", "--coordinates", short, *common)
    capsys.readouterr()
    less, res = biodyn_id(tmp, "short_missing", "--coordinates", missing, *common)
    msgs = [m for m in capsys.readouterr().err.splitlines() if "assuming their default values" in m]
    assert len(msgs) == 1 and "subtalar_angle_r, mtp_angle_r, mtp_angle_l, wrist_flex_r are not in" in msgs[0]
    assert "(subtalar_angle_r = 0, mtp_angle_r = 0" in msgs[0]
    info = res["filters"]["coordinates_file"]
    assert info["assumed_default"] == {"subtalar_angle_r": 0.0, "mtp_angle_r": 0.0, "mtp_angle_l": 0.0,
                                       "wrist_flex_r": 0.0}
    assert info["couplers"]["knee_angle_r_beta"]["values"] == "coupler (not in the file)"
    assert np.abs(tab.get("mtp_angle_r")).max() == 0.0  # the file held the default: the same ID
    np.testing.assert_allclose(less.values, full.values, rtol=0, atol=1e-9 * np.abs(full.values).max())
    # a free coordinate missing: one line that lists them
    free = write_mot(tmp / "short_free.mot", TimeSeries(part.time, part.values[:, 2:], labels=part.labels[2:]),
                     in_degrees=True, rotational=())
    with pytest.raises(SystemExit) as exc:
        main(["id", "--coordinates", str(free), *map(str, common), "--out", str(tmp / "free")])
    err = capsys.readouterr().err.strip()
    assert exc.value.code == 2 and len(err.splitlines()) == 1
    assert "free coordinates pelvis_tilt, pelvis_list are not columns" in err


# ------------------------------------------------------------------------------------------------ --setup
def _setup_folder(tmp, src_dir, setup_name, files):
    """The setup beside links to the files it names (the shared folder keeps them in OutputReference/)."""
    d = tmp / src_dir.name
    d.mkdir()
    os.symlink(src_dir / setup_name, d / setup_name)
    for name, target in files.items():
        os.symlink(target, d / name)
    return d / setup_name


@pytest.mark.parametrize("model_dir, ref_name", [("gait2354", "inverse_dynamics.sto"),
                                                 ("gait2392", "InverseDynamicsOutput.sto")])
def test_setup_runs_as_written_like_opensim(shared_data, tmp_path, model_dir, ref_name, monkeypatch, capsys):
    """The shipped setup, its files beside it, run from its folder (OpenSim loads model_file from the working
    directory, the rest from the setup's folder): biodyn --setup equals OpenSim's tool on it."""
    import shutil

    src = shared_data / WALK / model_dir
    d = tmp_path / model_dir
    d.mkdir()
    setup = Path(shutil.copy(src / "subject01_Setup_InverseDynamics.xml", d))
    for name, target in {"subject01_simbody.osim": src / "OutputReference/subject01_simbody.osim",
                         "subject01_walk1_ik.mot": src / "OutputReference/subject01_walk1_ik.mot",
                         "subject01_walk1_grf.xml": src / "subject01_walk1_grf.xml",
                         "subject01_walk1_grf.mot": shared_data / WALK / "experimental/subject01_walk1_grf.mot",
                         }.items():
        os.symlink(target, d / name)
    subprocess.run([sys.executable, "-c", _ID_TOOL, setup.name], check=True, cwd=d, capture_output=True)
    out = d / "ResultsInverseDynamics"
    osim = read_sto(out / ref_name, rotational=())
    (out / ref_name).unlink()
    monkeypatch.chdir(d)
    capsys.readouterr()
    main(["id", "--setup", setup.name, "--quiet"])
    err = capsys.readouterr().err
    ours = read_sto(out / ref_name, rotational=())
    res = json.loads((out / "results.json").read_text())
    assert res["engine"] == "opensim" and "6.0 Hz" in res["filters"]["coordinates"]
    assert res["info"]["setup"]["time_range_s"] == [0.4, 1.6] and res["info"]["setup"]["cutoff_hz"] == 6.0
    assert res["info"]["setup"]["forces_to_exclude"] in (["Muscles"], ["muscles"])
    if model_dir == "gait2392":
        # its IK starts at 0.5 s: OpenSim's tool solves from 0.398 s on the padding (extrapolated data); biodyn
        # clips the window to the recording, says so, and equals OpenSim on the measured frames
        assert "--t0 0.4 s outside the recording [0.5000, 4.0000] s" in err
        assert osim.time[0] < 0.4 and ours.time[0] >= 0.5 - 0.5 * np.median(np.diff(ours.time)) - 1e-9
        from biodyn.timeseries import TimeSeries

        rows = np.flatnonzero(osim.time >= ours.time[0] - 1e-9)[:ours.n_samples]
        osim = TimeSeries(osim.time[rows], osim.values[rows], labels=osim.labels)
    assert worst_of_peak(ours, osim) <= 1e-6
    if model_dir == "gait2354":  # the shipped reference came from the same IK file
        ref = read_sto(src / "OutputReference/ResultsInverseDynamics" / ref_name, rotational=())
        for col in [f"{c}_{s}_moment" for c in LEGS[:5] for s in "rl"]:
            rms = np.sqrt(np.mean((ours.get(col) - ref.get(col)) ** 2))
            assert rms <= 0.03 * np.abs(ref.get(col)).max(), col
    # from another folder: OpenSim's tool cannot find the model; biodyn takes the one beside the setup and says so
    monkeypatch.chdir(tmp_path)
    capsys.readouterr()
    main(["id", "--setup", str(setup), "--out", str(tmp_path / "elsewhere"), "--quiet"])
    assert "is not in the working directory (where OpenSim 4.6's InverseDynamicsTool looks" in capsys.readouterr().err
    again = read_sto(tmp_path / "elsewhere" / ref_name, rotational=())
    np.testing.assert_array_equal(again.values, ours.values)


def test_setup_with_unassigned_model_asks_for_model(shared_data, tmp_path, capsys):
    setup = shared_data / RUN / "ID/id_setup.xml"
    with pytest.raises(SystemExit) as exc:
        main(["id", "--setup", str(setup), "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err.strip()
    assert exc.value.code == 2 and len(err.splitlines()) == 1
    assert "<model_file> is Unassigned" in err and "pass --model MODEL.osim" in err
    with pytest.raises(SystemExit):
        main(["id", "--setup", str(setup), "--model", str(shared_data / RUN / "Scale/Rajagopal2015_scaled.osim")])
    assert "is not a folder on this machine; pass --out DIR" in capsys.readouterr().err


def test_rajagopal_setup_with_model_and_loads_given_reproduces_the_reference(running, capsys):
    """id_setup.xml as shipped (model and external loads Unassigned, a Windows results folder): with --model and --out
    it runs as written — no external loads, said so; with the loads given, the leg moments are the reference's."""
    tmp, model, ik, grf, loads = running
    setup = model.parent.parent / "ID/id_setup.xml"
    capsys.readouterr()
    main(["id", "--setup", str(setup), "--model", str(model), "--out", str(tmp / "noloads"), "--quiet"])
    err = capsys.readouterr().err
    assert "no ground reactions" in err and "pelvis residuals carry the whole ground reaction" in err
    assert "give --grf" in err and "--external-loads LOADS.xml" in err  # the fix, in the same line
    res = json.loads((tmp / "noloads/results.json").read_text())
    assert res["residual_peak"]["force_N"] > 1000  # the ground reaction of running, now a pelvis residual
    ours, _ = biodyn_id(tmp, "setup_loads", "--setup", setup, "--model", model, "--grf", grf, "--external-loads",
                        loads)
    ref = read_sto(model.parent.parent / "ID/results/inverse_dynamics.sto", rotational=())
    np.testing.assert_allclose(ours.time, ref.time, atol=5e-9)  # the setup's 0-0.72 s, first frame at -4.1e-7 s
    for col in [f"{c}_{s}_moment" for c in LEGS for s in "rl"]:
        x, y = ours.get(col), ref.get(col)
        assert np.sqrt(np.mean((x - y) ** 2)) <= 0.01 * np.abs(y).max(), col


def test_gait10dof18musc_setup_in_its_pipeline_layout(shared_data, tmp_path, monkeypatch):
    """walk_Setup_ID.xml names ../subject01.osim (from the working directory, OpenSim's rule), ../IK and
    ../ExperimentalData (from its folder): the original pipeline folders rebuilt with links, run from ID/."""
    import shutil

    src = shared_data / WALK / "gait10dof18musc"
    for sub in ("ID", "IK", "ExperimentalData"):
        (tmp_path / sub).mkdir()
    setup = Path(shutil.copy(src / "ID/walk_Setup_ID.xml", tmp_path / "ID"))
    for link, target in {"subject01.osim": src / "OutputReference/subject01.osim",
                         "IK/subject01_walk_IK.mot": src / "OutputReference/IK/subject01_walk_IK.mot",
                         "ExperimentalData/subject01_walk_grf.xml": src / "subject01_walk_grf.xml",
                         "ExperimentalData/subject01_walk_grf.mot": shared_data / WALK / "experimental/"
                                                                    "subject01_walk1_grf.mot"}.items():
        os.symlink(target, tmp_path / link)
    out = tmp_path / "ID/Results"
    subprocess.run([sys.executable, "-c", _ID_TOOL, setup.name], check=True, cwd=setup.parent, capture_output=True)
    osim = read_sto(out / "subject01_walk_ID.sto", rotational=())
    (out / "subject01_walk_ID.sto").unlink()
    monkeypatch.chdir(setup.parent)
    # the resampled grid's first frame is at -4e-7 s, before the GRF: the window is trimmed to the rows inside it
    main(["id", "--setup", setup.name, "--t0", "0.02", "--t1", "2.49", "--quiet"])
    ours = read_sto(out / "subject01_walk_ID.sto", rotational=())
    rows = np.searchsorted(osim.time, ours.time[0] - 1e-9) + np.arange(ours.n_samples)
    from biodyn.timeseries import TimeSeries

    osim = TimeSeries(osim.time[rows], osim.values[rows], labels=osim.labels)
    assert ours.n_samples > 140 and worst_of_peak(ours, osim) <= 1e-6
    ref = read_sto(src / "OutputReference/ID/Results/subject01_walk_ID.sto", rotational=())
    ref = TimeSeries(ref.time[rows], ref.values[rows], labels=ref.labels)
    np.testing.assert_allclose(ref.time, ours.time, rtol=0, atol=1e-6)
    for col in ("hip_flexion_r_moment", "knee_angle_r_moment", "ankle_angle_r_moment", "hip_flexion_l_moment",
                "knee_angle_l_moment", "ankle_angle_l_moment"):
        rms = np.sqrt(np.mean((ours.get(col) - ref.get(col)) ** 2))
        assert rms <= 0.03 * np.abs(ref.get(col)).max(), (col, rms / np.abs(ref.get(col)).max())
