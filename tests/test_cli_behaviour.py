"""The command line as a user meets it: one-line errors (exit 2, no traceback), files checked first, a C3D's own
plates, help texts with units, `biodyn inspect` against ezc3d's own reading, de-duplicated warnings."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

C3D_DIR = "c3d_gait_samples"
WALK = "opensim_subject01_walk1/experimental"
SRC = str(Path(__file__).resolve().parents[1] / "src")


def _cli(*args, cwd=None):
    env = {**os.environ, "PYTHONPATH": SRC + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return subprocess.run([sys.executable, "-m", "biodyn.cli", *map(str, args)], capture_output=True, text=True,
                          env=env, cwd=cwd)


def _one_line_error(r, *needles):
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = [s for s in r.stderr.splitlines() if s.strip()]
    assert len(lines) == 1, r.stderr
    assert "Traceback" not in r.stderr and "error" in lines[0]
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


# ------------------------------------------------------------------------------------ usage errors
def test_missing_required_option_is_one_line_exit_2(tmp_path):
    # --model may come from --setup, so biodyn id itself says it is missing
    line = _one_line_error(_cli("id", "--method", "bottom-up", "--out", tmp_path), "--model", "biodyn id --help")
    assert "missing option --model" in line
    line = _one_line_error(_cli("track", "--drive", "pd", "--dt", "0.001"), "--reference", "biodyn track --help")
    assert "Missing option" in line
    _one_line_error(_cli("id", "--model", "18seg", "--out", tmp_path, "--cutoff", "six"), "--cutoff")
    _one_line_error(_cli("no-such-command"), "no-such-command")


def test_trc_markers_without_grf_one_line_naming_grf(shared_data, tmp_path):
    trc = shared_data / WALK / "subject01_walk1.trc"
    _one_line_error(_cli("id", "--model", "18seg", "--markers", trc, "--height", "1.8", "--mass", "72", "--out",
                         tmp_path), "--grf", ".trc")


def test_files_are_checked_before_option_values(shared_data, tmp_path, capsys):
    """A missing file is reported first, even when an option value is also wrong; then the values, before any
    model is built or file read (neither the IK nor Pinocchio is even imported)."""
    line = _one_line_error(_cli("id", "--model", "18seg", "--markers", tmp_path / "nope.trc", "--method", "sideways",
                                "--out", tmp_path), "nope.trc", "--markers")
    assert "sideways" not in line
    grf = shared_data / WALK / "subject01_walk1_grf.mot"
    trc = shared_data / WALK / "subject01_walk1.trc"
    args = ["id", "--model", "18seg", "--markers", str(trc), "--grf", str(grf), "--height", "1.8", "--mass", "72",
            "--out", str(tmp_path)]
    code = ("import sys\nfrom biodyn.cli import main\n"
            "try:\n    main(sys.argv[1:])\nexcept SystemExit as e:\n"
            "    print(e.code, 'biodyn.kinematics.ik' in sys.modules, 'pinocchio' in sys.modules)")
    r = subprocess.run([sys.executable, "-c", code, *args, "--method", "sideways"], capture_output=True, text=True,
                       env={**os.environ, "PYTHONPATH": SRC})
    assert r.stdout.split() == ["2", "False", "False"], (r.stdout, r.stderr)
    assert "--method" in r.stderr and "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
    from biodyn.cli import main

    for bad, needle in ((["--filter", "kalman"], "--filter"), (["--cutoff", "-3"], "--cutoff"),
                        (["--t0", "2", "--t1", "1"], "--t0")):
        with pytest.raises(SystemExit) as exc:
            main(args + bad)
        err = capsys.readouterr().err
        assert exc.value.code == 2 and needle in err and len(err.strip().splitlines()) == 1, (bad, err)
        assert not (tmp_path / "results.json").exists()


def test_missing_input_file_named_for_every_command(tmp_path):
    _one_line_error(_cli("run", tmp_path / "setup.toml"), "setup.toml", "not found")
    _one_line_error(_cli("batch", tmp_path / "setup.toml", tmp_path / "a.trc"), "setup.toml")
    _one_line_error(_cli("inspect", tmp_path / "walk.c3d"), "walk.c3d", "not found")
    _one_line_error(_cli("track", "--reference", tmp_path, "--drive", "pd", "--dt", "0.001", "--out", tmp_path),
                    "id_arrays.npz")
    _one_line_error(_cli("track", "--reference", tmp_path, "--drive", "pd", "--dt", "0.001", "--out", tmp_path),
                    "--reference")


def test_system_refusals_and_bugs_are_one_line(tmp_path, monkeypatch, capsys):
    """An output folder the system refuses: one line naming it, exit 2; a bug: one line, exit 1, the traceback only
    with BIODYN_TRACEBACK=1."""
    _one_line_error(_cli("demo", "--out", "/dev/null/demo", "--quiet"), "/dev/null/demo", "Not a directory")
    import biodyn.io.describe as describe
    from biodyn.cli import main

    def broken(path):
        raise ValueError("a bug")

    monkeypatch.setattr(describe, "describe_file", broken)
    f = tmp_path / "a.trc"
    f.write_text("x")
    with pytest.raises(SystemExit) as exc:
        main(["inspect", str(f)])
    err = capsys.readouterr().err
    assert exc.value.code == 1 and err.count("\n") == 1 and "internal error: ValueError: a bug" in err
    monkeypatch.setenv("BIODYN_TRACEBACK", "1")
    with pytest.raises(ValueError, match="a bug"):
        main(["inspect", str(f)])


# ------------------------------------------------------------------------------------ C3D plates
@pytest.mark.data
def test_c3d_markers_supply_their_plates_without_grf(shared_data, tmp_path):
    """`--markers walk.c3d` without `--grf` uses the C3D's own plates: the same moments as `--grf walk.c3d`; each
    warning text is printed once, with a count when repeated."""
    d = shared_data / C3D_DIR / "btk_others"
    common = ["id", "--model", "18seg", "--markers", d / "FunctionalWalk.c3d", "--markerset", "plug_in_gait_lower",
              "--t0", "5.15", "--t1", "5.45"]
    r = _cli(*common, "--out", tmp_path / "own", "--quiet")
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr
    lines = r.stderr.splitlines()
    unit_warnings = [s for s in lines if "force-plate moment channels have units" in s]
    assert 1 <= len(unit_warnings) <= 2, r.stderr  # the warning once (then its count, if the file is read again)
    assert all(s.rstrip().endswith("times in this run") for s in unit_warnings[1:])
    assert all("RuntimeWarning" not in s for s in lines), r.stderr
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from biodyn.pipeline import run_id

        ref = run_id(model="18seg", grf=d / "FunctionalWalk.c3d", markers=d / "FunctionalWalk.c3d",
                     markerset="plug_in_gait_lower", method="bottom-up", out=tmp_path / "grf", time_range=(5.15, 5.45),
                     quiet=True)
    own = json.loads((tmp_path / "own" / "results.json").read_text())
    assert own["n_frames"] == ref["n_frames"] > 30
    a, b = np.load(tmp_path / "own" / "id_arrays.npz"), np.load(tmp_path / "grf" / "id_arrays.npz")
    np.testing.assert_array_equal(a["tau"], b["tau"])
    assert np.abs(a["wrench_force"]).max() > 300.0  # the plates were applied (the subject weighs 60 kg)


# ------------------------------------------------------------------------------------ help texts
def _commands():
    import typer

    from biodyn.cli import app

    group = typer.main.get_command(app)
    return {name: group.get_command(None, name) for name in group.list_commands(None)}


_UNITS = ("[s]", "[s/m]", "[Hz]", "[m]", "[kg]", "[1/s²]", "[N", "[rad", "(count", "[1]")  # [1]: dimensionless
_JARGON = ("seed's", "seed 1", "c_p", "K_p", "Table I's", "restrict --time-range", "_opensim_", "npz)")


def test_every_option_has_help_with_unit_and_no_jargon():
    """Every option and argument of every command has a help text without internal jargon; every number (float or
    int option) names its unit or says it is a count."""
    import typing

    from biodyn.cli import app

    cmds = _commands()
    assert {"id", "run", "track", "batch", "bench", "reproduce", "print-config", "demo", "inspect"} <= set(cmds)
    hints = {(c.name or c.callback.__name__.replace("_", "-")): typing.get_type_hints(c.callback)
             for c in app.registered_commands}
    n_numbers = 0
    for name, cmd in cmds.items():
        for p in cmd.params:
            if p.name == "help":
                continue
            text = p.help or ""
            assert len(text) > 10, (name, p.name)
            for j in _JARGON:
                assert j not in text, (name, p.name, j, text)
            hint = hints[name][p.name]
            if hint in (int, float) or set(typing.get_args(hint)) in ({int, type(None)}, {float, type(None)}):
                n_numbers += 1
                assert any(u in text for u in _UNITS), (name, p.name, text)
    assert n_numbers == 28  # id: height, mass, cutoff, smoothing, grf-cutoff, rate, t0, t1; track: dt, gain,
    # knot-spacing, tune-pd; reproduce: seeds; batch: workers; convert: t0, t1; fit-contact: every, max-evaluations,
    # min-dissipation; ocp-track: t0, t1, dt, max-iter, periodic; predict: t0, t1, dt, max-iter


def test_help_of_id_names_units():
    r = _cli("id", "--help")
    assert r.returncode == 0
    out = " ".join(r.stdout.split())
    for needle in ("[Hz]", "[m]", "[kg]", "[s]", "[N·m]"):
        assert needle in out, needle


# ------------------------------------------------------------------------------------ inspect
_C3D_FILES = ["c3dorg_sample01/Eb015pi.c3d", "btk_PiG/PiG_Motion3_FF.c3d", "btk_others/FunctionalWalk.c3d",
              "btk_others/Gait.c3d", "ezc3d_testfiles_via_kineticstoolkit/Qualisys.c3d",
              "ezc3d_testfiles_via_kineticstoolkit/FP_Type3.c3d"]


@pytest.mark.data
@pytest.mark.parametrize("name", _C3D_FILES)
def test_inspect_c3d_matches_ezc3d(shared_data, name):
    """Plate count, types and corners, event count, analog count, point count and the PROCESSING / SUBJECTS
    parameters, as ezc3d reads them directly here."""
    import ezc3d

    from biodyn.io.describe import describe_file

    path = shared_data / C3D_DIR / name
    d = describe_file(path)
    P = ezc3d.c3d(str(path))["parameters"]
    val = lambda g, k: P[g][k]["value"]  # noqa: E731
    n_plates = int(np.asarray(val("FORCE_PLATFORM", "USED")).reshape(-1)[0])
    assert d["force_plates"]["count"] == n_plates > 0
    scale = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}[val("POINT", "UNITS")[0].strip()]
    corners = np.asarray(val("FORCE_PLATFORM", "CORNERS"), float).reshape(3, 4, -1)
    types = np.asarray(val("FORCE_PLATFORM", "TYPE")).reshape(-1)
    for k, plate in enumerate(d["force_plates"]["plates"]):
        assert plate["type"] == int(types[k])
        np.testing.assert_allclose(plate["corners_m"], corners[:, :, k].T * scale, rtol=0, atol=1e-12)
    ev = int(np.asarray(val("EVENT", "USED")).reshape(-1)[0]) if "EVENT" in P and "USED" in P["EVENT"] else 0
    assert d["events"]["count"] == ev
    assert sum(len(v) for v in d["events"]["by_kind"].values()) == ev
    n_points = int(np.asarray(val("POINT", "USED")).reshape(-1)[0])
    assert d["markers"]["count"] + d.get("model_outputs", {}).get("count", 0) == n_points
    assert d["markers"]["rate_hz"] == pytest.approx(float(np.asarray(val("POINT", "RATE")).reshape(-1)[0]))
    assert d["analogs"]["count"] == int(np.asarray(val("ANALOG", "USED")).reshape(-1)[0])
    for group in ("PROCESSING", "SUBJECTS"):
        got = d["subject"][group]
        want = {k: v["value"] for k, v in P.get(group, {}).items() if k != "__METADATA__"}
        assert set(got) == set(want)
        for k, v in want.items():
            if isinstance(v, list):
                texts = [s.strip() for s in v]
                assert got[k] == (texts[0] if len(texts) == 1 else texts), (group, k)
            else:
                np.testing.assert_allclose(got[k], np.asarray(v, float).reshape(-1)[0] if np.size(v) == 1 else v)


@pytest.mark.data
def test_inspect_cli_text_and_json(shared_data):
    path = shared_data / C3D_DIR / "btk_PiG" / "PiG_Motion3_FF.c3d"
    r = _cli("inspect", path)
    assert r.returncode == 0, r.stderr
    assert "force plates: 3" in r.stdout and "type 2" in r.stdout and "events: 12" in r.stdout
    assert "flatFoot" in r.stdout and "74.0 kg" in r.stdout and "1.760 m" in r.stdout
    j = _cli("inspect", "--json", path)
    d = json.loads(j.stdout)
    assert d["subject"]["mass_kg"] == 74.0 and d["subject"]["PROCESSING"]["Height"] == 1760.0
    assert d["force_plates"]["count"] == 3 and d["events"]["count"] == 12


@pytest.mark.data
def test_inspect_text_files(shared_data):
    from biodyn.io.describe import describe_file

    trc = describe_file(shared_data / WALK / "subject01_walk1.trc")
    assert trc["markers"]["count"] == 41 and trc["markers"]["frames"] == 151
    assert trc["markers"]["rate_hz"] == pytest.approx(60.0, rel=1e-9) and trc["warnings"] == []
    assert trc["markers"]["units_in_file"] == "mm" and trc["markers"]["time_span_s"] == [0.0, 2.5]
    mot = describe_file(shared_data / WALK / "subject01_walk1_grf.mot")
    assert mot["rows"] == 1501 and mot["columns"]["count"] == 18 and mot["angles_in"] == "degrees"
    assert mot["force_columns"]["count"] == 2
    walk2 = describe_file(shared_data / "bmc_duarte_gait_and_running" / "gait_lab_trials" / "walk2.trc")
    assert walk2["markers"]["count"] == 55  # PROVENANCE: header NumMarkers 28, the file lists and holds 55
    assert any("NumMarkers=28" in w for w in walk2["warnings"])
    gait = describe_file(shared_data / C3D_DIR / "btk_others" / "Gait.c3d")
    assert any("duplicate point labels" in w and "RKNE" in w for w in gait["warnings"])


def test_inspect_refuses_unknown_format(tmp_path):
    f = tmp_path / "walk1.forces"
    f.write_text("[Force Data]\n")
    _one_line_error(_cli("inspect", f), "walk1.forces", ".c3d")


# ------------------------------------------------------------------------------------ warnings
def test_warning_printer_once_per_text_with_count(capsys):
    from biodyn.cli import _WarningPrinter
    from biodyn.errors import UnitsWarning

    pr = _WarningPrinter()
    for _ in range(3):
        pr(UnitsWarning("plate moments in V"), UnitsWarning, "x.py", 1)
    pr(UnitsWarning("another"), UnitsWarning, "y.py", 2)
    pr.summary()
    err = capsys.readouterr().err.splitlines()
    assert err == ["biodyn: warning: UnitsWarning: plate moments in V", "biodyn: warning: UnitsWarning: another",
                   "biodyn: warning: UnitsWarning: plate moments in V — given 3 times in this run"]


# ------------------------------------------------------------------------------------ progress
def test_progress_only_inside_show_progress_and_never_when_quiet(monkeypatch, capsys):
    """Library calls are quiet by default; the CLI's show_progress shows the bars, --quiet hides them."""
    from biodyn.progress import progress_bar, progress_counter, show_progress, status

    monkeypatch.setenv("FORCE_COLOR", "1")  # rich draws as on a terminal

    def run(quiet=False):
        assert list(progress_bar(range(4), description="frames-bar", quiet=quiet)) == [0, 1, 2, 3]
        with progress_counter(description="steps-bar", total=None, quiet=quiet) as update:
            for k in range(0, 100, 8):
                update(k, 100)
            update(100, 100)
        status("stage-line", quiet=quiet)

    run()
    assert capsys.readouterr().err == ""
    with show_progress():
        run(quiet=True)
        assert capsys.readouterr().err == ""
        run()
    err = capsys.readouterr().err
    assert "frames-bar" in err and "4/4" in err and "steps-bar" in err and "100/100" in err and "stage-line" in err
    run()  # the state is restored after the block
    assert capsys.readouterr().err == ""


def test_track_shows_integration_and_tuning_progress(tmp_path, capsys):
    from _id_directory import write_id_directory

    ref = write_id_directory(tmp_path / "id", seconds=0.2)
    env = {**os.environ, "FORCE_COLOR": "1", "PYTHONPATH": SRC}
    args = [sys.executable, "-m", "biodyn.cli", "track", "--reference", str(ref), "--drive", "pd", "--dt", "0.005",
            "--tune-pd", "2"]
    r = subprocess.run(args + ["--out", str(tmp_path / "a")], capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr
    assert "integration, trapezoidal (steps)" in r.stderr and "40/40" in r.stderr
    assert "PD gain tuning (tracking runs)" in r.stderr and "2/2" in r.stderr
    from biodyn.cli import main

    main(args[3:] + ["--out", str(tmp_path / "b"), "--quiet"])
    assert capsys.readouterr() == ("", "")
    a, b = (json.loads((tmp_path / d / "results.json").read_text()) for d in "ab")
    assert a["max_torque_error_Nm"] == b["max_torque_error_Nm"]  # the bar changes nothing


@pytest.mark.data
def test_inspect_flags_a_header_rate_the_time_column_contradicts(shared_data):
    """OpenSim's down-sampled reference files keep DataRate=250 / 2000 Hz in the header (PROVENANCE: every 10th
    frame / 1000th sample): the time column's rate is reported, and the header's flagged."""
    from biodyn.io.describe import describe_file

    ref = shared_data / "opensim_core_c3d_walking2_walking5" / "opensim_reference"
    trc = describe_file(ref / "std_walking2_markers.trc")
    t = np.loadtxt(ref / "std_walking2_markers.trc", skiprows=6, usecols=1)
    assert trc["markers"]["rate_hz"] == pytest.approx((t.size - 1) / (t[-1] - t[0]), rel=1e-12)
    assert abs(trc["markers"]["rate_hz"] - 25.0) < 0.25  # every 10th frame of 250 Hz
    assert any("DataRate=250 Hz" in w for w in trc["warnings"])
    sto = describe_file(ref / "std_walking2_analog.sto")
    assert sto["rows"] == 11 and any("DataRate=2000 Hz" in w for w in sto["warnings"])


def test_help_loads_no_heavy_dependency():
    """`biodyn --help` and `biodyn id --help` import none of OpenSim, Pinocchio, SciPy, matplotlib, Dask, ezc3d."""
    code = ("import sys\nfrom biodyn.cli import main\n"
            "for argv in (['--help'], ['id', '--help'], ['inspect', '--help']):\n"
            "    try:\n        main(argv)\n    except SystemExit:\n        pass\n"
            "print('LOADED', sorted(m for m in ('opensim', 'pinocchio', 'scipy', 'matplotlib', 'dask', 'ezc3d') "
            "if m in sys.modules))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       env={**os.environ, "PYTHONPATH": SRC + os.pathsep + os.environ.get("PYTHONPATH", "")})
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1] == "LOADED []"


def test_the_command_line_runs_with_one_openblas_thread_unless_told_otherwise():
    """`import biodyn.cli` loads no NumPy, so `main` can set OPENBLAS_NUM_THREADS=1 before NumPy reads it; a value the
    user set is kept."""
    code = ("import os, sys\nfrom biodyn.cli import main\n"
            "before = 'numpy' in sys.modules\n"
            "try:\n    main(['inspect', '--help'])\nexcept SystemExit:\n    pass\n"
            "print('RESULT', before, os.environ.get('OPENBLAS_NUM_THREADS'))")
    base = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    base["PYTHONPATH"] = SRC + os.pathsep + os.environ.get("PYTHONPATH", "")
    for env, expected in ((base, "RESULT False 1"), ({**base, "OPENBLAS_NUM_THREADS": "4"}, "RESULT False 4")):
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
        assert r.returncode == 0, r.stderr
        assert r.stdout.strip().splitlines()[-1] == expected


def test_plain_option_values_convert_as_typer_converts_them(tmp_path):
    """`biodyn`'s light conversion of plain option values (no pydantic) gives typer's own result for every option of
    every command: the same value and type, or the same refusal (the values it does not handle go to typer)."""
    import typer.main
    from typer._coercion import build_runtime_param
    from typer._click import Context
    from typer._click.exceptions import BadParameter

    from biodyn.cli import _PlainValues, _plain_values, app

    readable = tmp_path / "trial.trc"
    readable.write_text("x")
    unreadable = tmp_path / "locked.trc"
    unreadable.write_text("x")
    unreadable.chmod(0)
    values = [None, True, False, 0, 3, 2.5, "", "x", "18seg", "bottom-up", "1.8034", "72.6", "6", "-3", "007", "+4",
              "1e-8", "2.5E3", "1.", ".5", "1_000", " 5", "5 ", "inf", "nan", "-0", "0x10", "abc", "١٢", "1" * 40,
              str(readable), str(unreadable), str(tmp_path), str(tmp_path / "absent.osim")]

    def outcome(rp, value, param, ctx):
        try:
            v = rp.coerce(value, param=param, ctx=ctx)
        except BadParameter as exc:
            return ("refused", exc.format_message())
        return (type(v), repr(v))  # repr: NaN equals NaN

    group = typer.main.get_command(app)
    ctx = Context(group, info_name="biodyn")
    checked = set()
    for name, command in sorted(group.commands.items()):
        _plain_values(command, ctx)  # as the group does before the command parses its options
        sub = Context(command, info_name=name, parent=ctx)
        for param in command.get_params(sub):
            rp = param._runtime_param
            if not isinstance(rp, _PlainValues):
                continue
            typer_rp = build_runtime_param(param.type_descriptor)
            for value in values:
                assert outcome(rp, value, param, sub) == outcome(typer_rp, value, param, sub), (name, param.name, value)
            checked.add(rp.kind)
    assert checked == {str, Path, int, float, bool}


def test_the_program_ends_after_a_command_with_its_output_flushed_and_atexit_run(shared_data):
    """`main()` as the program ends the process at once after a command that succeeded.

    Exit 0, nothing after `main` runs, stdout flushed and the atexit functions run; with another thread alive `main`
    returns and the interpreter ends the usual way.
    """
    trc = shared_data / WALK / "subject01_walk1.trc"
    code = ("import atexit, sys, threading, time\n"
            "atexit.register(lambda: print('ATEXIT', flush=True))\n"
            "def wait():  # alive until the interpreter's shutdown marks the main thread stopped\n"
            "    while threading.main_thread().is_alive():\n"
            "        time.sleep(0.01)\n"
            "if sys.argv[1] == 'thread':\n"
            "    threading.Thread(target=wait).start()\n"
            "sys.argv = ['biodyn', 'inspect', sys.argv[2]]\n"
            "from biodyn.cli import main\n"
            "main()\n"
            "print('AFTER MAIN')\n")
    env = {**os.environ, "PYTHONPATH": SRC + os.pathsep + os.environ.get("PYTHONPATH", "")}
    ends = {}
    for mode in ("alone", "thread"):
        r = subprocess.run([sys.executable, "-c", code, mode, str(trc)], capture_output=True, text=True, env=env)
        assert r.returncode == 0, r.stderr
        assert "41" in r.stdout and "subject01_walk1.trc" in r.stdout  # the command's own output, flushed
        ends[mode] = [s for s in r.stdout.splitlines() if s in ("ATEXIT", "AFTER MAIN")]
    assert ends["alone"] == ["ATEXIT"]  # os._exit after the atexit functions: nothing after main()
    assert ends["thread"] == ["AFTER MAIN", "ATEXIT"]  # another thread alive: the interpreter ends the usual way
