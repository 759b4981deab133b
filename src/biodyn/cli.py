"""Command-line interface: ``biodyn --help``.

Each command parses options and delegates to a library function; the heavy imports happen inside the
commands so that ``biodyn --help`` is instant.

No ``from __future__ import annotations`` here: typer reads every command's parameter annotations when it builds
the command group (all commands, at each call); evaluated at definition they are objects, not strings that
``typing.get_type_hints`` compiles one by one (≈ 3 ms of each ``biodyn`` call). Annotate with names imported at
module level only.
"""

import gc
import importlib
import os
import re
import sys
from pathlib import Path
from typing import Any, List, Optional

import typer
from typer.core import TyperGroup

from biodyn.errors import BiodynError, ConfigError, DataNotFoundError, InputFileError
from biodyn.progress import show_progress

try:  # typer ≥ 0.20 coerces every option through a pydantic TypeAdapter, built (pydantic imported) on first use
    from typer._coercion import build_runtime_param as _typer_runtime_param
    from typer.core import _TyperParameter
except ImportError:  # pragma: no cover  # an older typer: click's own light types, nothing to replace
    _typer_runtime_param = None  # type: ignore[assignment]
    _TyperParameter = None  # type: ignore[assignment,misc]

#: Young-generation threshold of the cyclic garbage collector while a command runs (:func:`main`; Python's is 700).
_GC_YOUNG_THRESHOLD = 100_000

#: Command-line values converted without typer's pydantic path (:class:`_PlainValues`): an integer, a decimal number.
_PLAIN_INT = re.compile(r"-?[0-9]{1,18}")
_PLAIN_FLOAT = re.compile(r"-?[0-9]{1,30}(\.[0-9]{1,30})?([eE][-+]?[0-9]{1,3})?")


class _PlainValues:
    """typer's coercion of one ``str``, ``Path``, ``int``, ``float`` or ``bool`` option; plain values skip pydantic.

    typer (≥ 0.20) converts each value with a pydantic ``TypeAdapter`` (≈ 0.15 s of imports and schema building per
    ``biodyn`` call). A plain value gives the same result without it: ``None`` stays ``None``, a value of the
    option's type (a default, a flag) is itself; a ``str`` is itself;
    a ``Path`` option is ``Path(value)`` (a non-empty name that does not exist or is readable: typer's own checks
    with its default flags); an ``int`` / ``float`` option is ``int(value)`` / ``float(value)`` of a string of
    digits (``-?[0-9]+``, ``-?[0-9]+(.[0-9]+)?(e±[0-9]+)?``, correctly rounded like pydantic). Anything else (an
    unreadable file, ``1_000``, `` 5``, ``inf``, a value that is not a number ...) goes to typer's own coercion,
    which converts it or raises its usual error; ``tests/test_cli_behaviour.py`` checks both ways agree.
    """

    def __init__(self, descriptor, kind: type):
        self.descriptor, self.kind = descriptor, kind

    def coerce(self, value: Any, *, param, ctx) -> Any:
        if value is None:
            return None
        if isinstance(value, str):
            kind = self.kind
            if kind is str:
                return value
            if kind is Path:
                if value and (not os.path.exists(value) or os.access(value, os.R_OK)):
                    return Path(value)
            elif kind is int and _PLAIN_INT.fullmatch(value):
                return int(value)
            elif kind is float and _PLAIN_FLOAT.fullmatch(value):
                return float(value)
        elif type(value) is self.kind and self.kind is not Path:  # a default or a flag of the option's own type
            return value
        assert _typer_runtime_param is not None  # _PlainValues is only installed with typer's coercion present
        return _typer_runtime_param(self.descriptor).coerce(value, param=param, ctx=ctx)


def _plain_values(command, ctx) -> None:
    """Give each single-valued ``str``/``Path``/``int``/``float``/``bool`` option a :class:`_PlainValues`.

    The options of ``command`` (its ``--help`` included) with typer's default checks only: no parser, bounds,
    ``exists``, ``resolve_path``, ``allow_dash``, ``path_type``, file modes; ``file_okay``, ``dir_okay``,
    ``readable`` on, ``writable`` off. The others keep typer's coercion.
    """
    if _TyperParameter is None:  # pragma: no cover
        return
    for param in command.get_params(ctx) if command is not None else ():
        if not isinstance(param, _TyperParameter) or param._runtime_param is not None:
            continue
        d = param.type_descriptor
        info = d.parameter_info
        plain = (d.annotation is d.validation_annotation and d.annotation in (str, Path, int, float, bool)
                 and d.file_annotation is None and not param.multiple and param.nargs == 1
                 and info.parser is None and info.min is None and info.max is None
                 and not getattr(info, "exists", False) and not getattr(info, "resolve_path", False)
                 and not getattr(info, "allow_dash", False) and getattr(info, "path_type", None) is None
                 and getattr(info, "file_okay", True) and getattr(info, "dir_okay", True)
                 and getattr(info, "readable", True) and not getattr(info, "writable", False))
        if plain:
            param._runtime_param = _PlainValues(d, d.annotation)  # type: ignore[assignment]  # typer calls .coerce


class _Commands(TyperGroup):
    """biodyn's command group: it and the command about to run convert their plain values without pydantic."""

    def parse_args(self, ctx, args):
        _plain_values(self, ctx)
        return super().parse_args(ctx, args)

    def resolve_command(self, ctx, args):
        name, command, rest = super().resolve_command(ctx, args)
        _plain_values(command, ctx)
        return name, command, rest


app = typer.Typer(
    cls=_Commands,
    name="biodyn",
    help="Dynamics of measured human movement: optimal accelerations, inverse dynamics, forward-dynamics tracking.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # help texts are plain: "[m]", "[kg]" are units, not rich markup
)


def _check_files(*options) -> None:
    """Each ``(option, path, what)`` with a path: the file exists, is a file and is readable (else a one-line error)."""
    for option, path, what in options:
        if path is None:
            continue
        p = Path(path)
        if not p.exists():
            raise InputFileError(p, f"not found (given as {option}: {what})")
        if p.is_dir():
            raise InputFileError(p, f"is a folder, not a file (given as {option}: {what})")
        if not os.access(p, os.R_OK):
            raise InputFileError(p, f"not readable (given as {option}); check its permissions")


def _check_choice(option: str, value, choices) -> None:
    if value is not None and value not in choices:
        raise ConfigError(f"{option} must be one of {', '.join(choices)}; found {value!r}")


def _check_positive(option: str, value, unit: str, *, zero_ok: bool = False) -> None:
    if value is not None and not (value >= 0 if zero_ok else value > 0):
        raise ConfigError(f"{option} must be {'>= 0' if zero_ok else '> 0'} {unit}; found {value}")


def _reproductions(package: str = "biodyn.reproduce") -> dict[str, str]:
    """``{command name: module}`` of the public modules of ``package`` (the reproductions, or the benchmarks)."""
    import pkgutil  # here: only `biodyn reproduce` and `biodyn bench` list their modules

    pkg = importlib.import_module(package)
    names = {}
    for m in pkgutil.iter_modules(pkg.__path__):
        if not m.name.startswith("_"):
            names[m.name.replace("_", "-")] = f"{package}.{m.name}"
    return names


@app.command()
def reproduce(
    name: str = typer.Argument(..., help="Which reproduction: cahouet2002, isb-running, opensim-gait2354, gait-18seg, "
                                         "cuadrado, matrix-r, plug-in-gait, synthetic-gait."),
    out: Path = typer.Option(..., "--out", help="Output folder (created): results.json and a report."),
    data: Optional[Path] = typer.Option(None, "--data", help="Folder of the public data sets (default: the "
                                                             "BIODYN_DATA environment variable)."),
    seeds: int = typer.Option(20, "--seeds", help="Number of noise draws (count; where the reproduction adds "
                                                  "measurement noise)."),
    quiet: bool = typer.Option(False, "--quiet", help="No progress bars or messages."),
    error_model: str = typer.Option("sensor", "--error-model", help="cahouet2002: measurement errors simulated: "
                                                                    "'sensor' (resolution only) or 'lab' (adds BSP, "
                                                                    "joint-centre, soft-tissue, plate gain and COP "
                                                                    "errors)."),
    uncertainty: Optional[str] = typer.Option(None, "--uncertainty", help="cahouet2002 --error-model lab and "
                                                                          "synthetic-gait: weights of the optimal "
                                                                          "method, 'lab' (default) or 'sensor' (the "
                                                                          "paper's); the other one is reported "
                                                                          "beside."),
):
    """Re-run a paper's experiment or a known-answer check; writes OUT/results.json (and a report)."""
    known = _reproductions()
    if name not in known:
        raise BiodynError(f"unknown reproduction {name!r}; known: {', '.join(sorted(known))}")
    if data is not None and not data.is_dir():
        raise DataNotFoundError(f"{data}: no such folder (given as --data: the folder of the public data sets)")
    _check_positive("--seeds", seeds, "(a count)")
    mod = importlib.import_module(known[name])
    _check_choice("--error-model", error_model, ["sensor", "lab"])
    if error_model != "sensor" and name != "cahouet2002":
        raise BiodynError(f"--error-model {error_model} is only for cahouet2002, not {name}; drop the option")
    if uncertainty is not None:
        _check_choice("--uncertainty", uncertainty, ["sensor", "lab"])
        if name not in ("cahouet2002", "synthetic-gait"):
            raise BiodynError(f"--uncertainty is only for cahouet2002 and synthetic-gait, not {name}; drop the option")
    extra: dict = {"error_model": error_model, "uncertainty": uncertainty} if name == "cahouet2002" else {}
    if name == "synthetic-gait":
        extra["uncertainty"] = uncertainty
    mod.run(out=out, data=data, seeds=seeds, quiet=quiet, **extra)


@app.command()
def bench(
    name: str = typer.Argument(..., help="Which benchmark: id, track, batch, matrix-r, engine."),
    json_path: Path = typer.Option(..., "--json", help="Where to write the timings and speed ratios (a JSON file)."),
    quiet: bool = typer.Option(False, "--quiet", help="No progress bars or messages."),
):
    """Run a benchmark; prints and writes ratios against a baseline run in the same process."""
    known = _reproductions("biodyn.bench")
    _check_choice("the benchmark name", name, sorted(known))
    mod = importlib.import_module(known[name])
    mod.run(json_path=json_path, quiet=quiet)


@app.command()
def run(
    setup: Path = typer.Argument(..., help="Set-up file (TOML; units stated in it); `biodyn print-config` prints a "
                                           "commented template."),
    out: Optional[Path] = typer.Option(None, "--out", help="Output folder (default: <setup name>_results beside the "
                                                           "set-up file)."),
    quiet: bool = typer.Option(False, "--quiet", help="No progress bars or messages."),
):
    """Run the pipeline: read → filter → IK → inverse dynamics (3 methods) → tracking → results.json + report.html."""
    _check_files(("the set-up file", setup, "a TOML set-up"))
    from biodyn.pipeline import load_config, run_pipeline

    cfg = load_config(setup)
    target = out if out is not None else setup.resolve().parent / f"{setup.stem}_results"
    res = run_pipeline(cfg, out=target, quiet=quiet)
    if not res.success:  # the run completed but its numbers are not usable as they are: say why, exit 1
        typer.echo(f"biodyn: error: {res.message} (results: {res.results_path})", err=True)
        sys.exit(1)
    if not quiet:
        typer.echo(f"{res.message}; results: {res.results_path}" + (f", report: {res.report_path}" if res.report_path
                                                                      else ""))


@app.command("print-config")
def print_config(
    setup: Optional[Path] = typer.Argument(None, help="Print this set-up (TOML) with every default filled in "
                                                      "(default: the template)."),
):
    """Print a commented set-up template (units and defaults stated); redirect it to a .toml file and edit."""
    _check_files(("the set-up file", setup, "a TOML set-up"))
    from biodyn.pipeline import format_config, load_config

    typer.echo(format_config(load_config(setup) if setup else None), nl=False)


@app.command()
def demo(
    out: Path = typer.Option(Path("demo"), "--out", help="Output folder (created): report.html and results.json."),
    quiet: bool = typer.Option(False, "--quiet", help="No progress bars or messages."),
):
    """The whole pipeline on a synthetic trial biodyn generates itself; writes OUT/report.html and OUT/results.json."""
    from biodyn.demo import run_demo

    res = run_demo(out=out, quiet=quiet)
    if not res.success:
        typer.echo(f"biodyn: error: {res.message} (results: {res.results_path})", err=True)
        sys.exit(1)
    if not quiet:
        typer.echo(f"{res.message}; open {res.report_path}")


@app.command()
def batch(
    setup: Path = typer.Argument(..., help="Set-up file (TOML; units stated in it) applied to every trial."),
    trials: List[Path] = typer.Argument(..., help="Marker files: .trc (markers; forces in <stem>.mot beside it) or "
                                                  ".c3d (markers and force plates); `biodyn id` output folders "
                                                  "with output.layout = 'track'."),
    out: Path = typer.Option(Path("batch_results"), "--out", help="Output folder: one folder per trial, summary.csv "
                                                                  "and summary.json."),
    workers: int = typer.Option(2, "--workers", help="Number of worker processes run in parallel on this machine "
                                                     "(count)."),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", help="Address (host:port) of an existing Dask "
                                                                      "scheduler, instead of local workers."),
    quiet: bool = typer.Option(False, "--quiet", help="No progress bars or messages."),
):
    """Run many trials through one set-up on Dask distributed; writes OUT/summary.csv and OUT/summary.json."""
    _check_files(("the set-up file", setup, "a TOML set-up"),  # a folder: a biodyn id run (output.layout = "track")
                 *(("a trial", t, "a .trc or .c3d marker file") for t in trials if not t.is_dir()))
    _check_positive("--workers", workers, "(a count)")
    from biodyn.pipeline import run_batch

    res = run_batch(setup, [str(t) for t in trials], out=out, workers=workers, scheduler=scheduler, quiet=quiet)
    if not quiet:
        typer.echo(f"{res.message}; summary: {res.summary_csv}")
    if not res.success:
        sys.exit(1)


@app.command()
def track(
    reference: Path = typer.Option(..., "--reference", help="Output folder of a `biodyn id` run (holds id_arrays.npz "
                                                            "and results.json)."),
    drive: Optional[str] = typer.Option(None, "--drive", help="Joint drive: open-loop (the ID torques alone), pd "
                                                   "(proportional-derivative gains scaled by segment mass, Cuadrado "
                                                   "et al. Table I) or ctc (computed torque)."),
    dt: float = typer.Option(..., "--dt", help="Integration step [s]."),
    gain: Optional[float] = typer.Option(None, "--gain", help="ctc: position gain [1/s²] (default 1e3; velocity gain "
                                                              "2√gain [1/s]); pd: stiffness per kg of segment [1/s²] "
                                                              "(default 350)."),
    out: Path = typer.Option(..., "--out", help="Output folder (created): results.json, tracking.npz."),
    knot_spacing: float = typer.Option(0.05, "--knot-spacing", help="Knot spacing of the B-spline fitted to the "
                                                                    "measured motion [s]; 0 = spline through every "
                                                                    "sample."),
    consistency: str = typer.Option("bspline", "--reference-kind",
                                    help="Reference torques: bspline (inverse dynamics of the fitted spline at each "
                                         "step) or trapezoidal (the exact discrete torques of the trapezoidal rule)."),
    method: str = typer.Option("trapezoidal", "--method",
                               help="Integrator: trapezoidal (implicit, as Cuadrado et al.), rk4 or "
                                    "semi-implicit-euler."),
    tune_pd: int = typer.Option(0, "--tune-pd", help="--drive pd: first tune the gain ratios for this trial, with at "
                                                     "most this many tracking runs (count; 0 = no tuning)."),
    contact: Optional[Path] = typer.Option(None, "--contact", help="Contact model (.toml of `biodyn fit-contact`): "
                                                                   "the ground reactions come from it, the joint "
                                                                   "torques from a per-step QP, the pelvis "
                                                                   "actuators are penalised residuals (replaces "
                                                                   "--drive)."),
    belt: str = typer.Option("contact", "--belt", help="--contact on a treadmill: the belt velocity of the contact "
                                                        "file (contact: the one `biodyn fit-contact` fitted on this "
                                                        "trial) or the reference's foot-point estimate (reference)."),
    quiet: bool = typer.Option(False, "--quiet", help="No progress bars or messages."),
):
    """Forward-dynamics tracking of a measured motion (Cuadrado et al.): errors against the ID reference."""
    if not (reference / "id_arrays.npz").is_file():
        raise InputFileError(reference,
                             "not a `biodyn id` output folder (no id_arrays.npz in it); given as --reference")
    if contact is not None:
        _check_files(("--contact", contact, "a contact model .toml written by `biodyn fit-contact`"))
        if drive is not None or method != "trapezoidal" or tune_pd:
            raise ConfigError("--contact runs its own QP controller with the trapezoidal rule: drop --drive, "
                              "--method and --tune-pd")
        _check_choice("--belt", belt, ("contact", "reference"))
    elif drive is None:
        raise ConfigError("biodyn track needs --drive (open-loop, pd or ctc), or --contact FILE (a contact model)")
    else:
        drive = drive.replace("_", "-")  # one vocabulary: the set-up's open_loop is the command line's open-loop
        _check_choice("--drive", drive, ("open-loop", "pd", "ctc"))
        _check_positive("--gain", gain, "(1/s²)")
        _check_positive("--knot-spacing", knot_spacing, "s", zero_ok=True)
        _check_choice("--reference-kind", consistency, ("bspline", "trapezoidal"))
        _check_choice("--method", method, ("trapezoidal", "rk4", "semi-implicit-euler"))
        _check_positive("--tune-pd", tune_pd, "(a number of runs)", zero_ok=True)
        if tune_pd and drive != "pd":
            raise ConfigError(f"--tune-pd tunes the PD drive's gains: use it with --drive pd (got --drive {drive})")
    _check_positive("--dt", dt, "s")
    from biodyn.pipeline import run_pipeline, track_config  # the pipeline with output.layout = "track"

    cfg = track_config(reference, drive=drive, dt=dt, gain=gain, knot_spacing_s=knot_spacing, consistency=consistency,
                       method=method, tune_pd_runs=tune_pd, contact=contact, belt=belt)
    run_pipeline(cfg, out=out, quiet=quiet)


@app.command("id")
def inverse_dynamics(
    model: Optional[str] = typer.Option(None, "--model", help="An OpenSim model (.osim file), or a built-in model: "
                                                              "18seg (18 segments scaled from --height/--mass), "
                                                              "planar (sagittal chain, feet on one plate). Default: "
                                                              "the --setup's model_file."),
    grf: Optional[Path] = typer.Option(None, "--grf", help="Ground reactions: OpenSim .mot/.sto (forces [N], points "
                                                           "[m], torques [N·m]; with --external-loads) or .c3d (its "
                                                           "force plates). Default: the force plates of a .c3d "
                                                           "--markers file, or the --setup's external loads."),
    method: str = typer.Option("bottom-up", "--method", help="top-down (from the head), bottom-up (from the feet), "
                                                             "optimal (accelerations adjusted to the plates, weighted "
                                                             "by their uncertainty), or corrected (bottom-up after "
                                                             "correcting the double-support forces)."),
    out: Optional[Path] = typer.Option(None, "--out", help="Output folder (created): inverse_dynamics.sto, "
                                                           "kinematics_*.sto, results.json. Default: the --setup's "
                                                           "results_directory."),
    setup: Optional[Path] = typer.Option(None, "--setup", help="An OpenSim InverseDynamicsTool setup (.xml), run as "
                                                               "written (model, coordinates, external loads, cut-off "
                                                               "[Hz], time range [s], output); the options given here "
                                                               "override it."),
    markers: Optional[Path] = typer.Option(None, "--markers", help="Marker file (.trc or .c3d; units from its "
                                                                   "header): inverse kinematics on the model (an "
                                                                   ".osim model: OpenSim's IK tool, written as "
                                                                   "DIR/ik.mot)."),
    coordinates: Optional[Path] = typer.Option(None, "--coordinates", help="Coordinates file: an OpenSim IK .mot/.sto "
                                                                           "(angles in the unit its inDegrees header "
                                                                           "says, translations [m]; OpenSim 4 state "
                                                                           "paths accepted) or biodyn's "
                                                                           "kinematics_q.sto."),
    external_loads: Optional[Path] = typer.Option(None, "--external-loads", help="OpenSim ExternalLoads XML that "
                                                                                 "tells which body each force in the "
                                                                                 "--grf .mot acts on."),
    engine: Optional[str] = typer.Option(None, "--engine", help="Dynamics engine: pinocchio or opensim (default: "
                                                                "opensim for an .osim model, else pinocchio)."),
    height: Optional[float] = typer.Option(None, "--height", help="Subject stature [m] (built-in models; default: the "
                                                                  "C3D's subject parameters or the --static trial)."),
    mass: Optional[float] = typer.Option(None, "--mass", help="Subject mass [kg] (built-in models; default: the C3D's "
                                                              "subject parameters)."),
    static: Optional[Path] = typer.Option(None, "--static", help="Static standing trial (.trc or .c3d) to place the "
                                                                 "markers on the built-in model."),
    markerset: str = typer.Option("auto", "--markerset", help="Marker names and placement: auto (detected from the "
                                                              "file's labels), opensim_gait, plug_in_gait, "
                                                              "plug_in_gait_lower (Vicon Plug-in Gait), or a .toml "
                                                              "file."),
    filter_method: Optional[str] = typer.Option(None, "--filter", help="Smoothing of the joint coordinates: "
                                                                       "butterworth (low-pass at --cutoff; the "
                                                                       "default), bspline (smoothing spline, "
                                                                       "--smoothing), ssa (singular spectrum "
                                                                       "analysis), none; an .osim model: butterworth "
                                                                       "(OpenSim's ID low-pass) or none."),
    cutoff: Optional[float] = typer.Option(None, "--cutoff", help="Low-pass cut-off of the joint coordinates [Hz] "
                                                                  "(default 6, or the --setup's)."),
    angle_unit: Optional[str] = typer.Option(None, "--angle-unit", help="deg or rad: unit of the --coordinates file's "
                                                                        "angles (default: its inDegrees header, read "
                                                                        "as OpenSim 4.6 reads it)."),
    couplers: str = typer.Option("model", "--couplers", help="Coupled coordinates (e.g. knee_angle_r_beta): model "
                                                             "(computed from the coupler function) or file (the "
                                                             "file's values)."),
    speeds: str = typer.Option("spline", "--speeds", help="Coordinate speeds: spline (derivatives of the coordinates, "
                                                          "as OpenSim's ID tool) or file (the file's /speed columns)."),
    smoothing: float = typer.Option(0.0, "--smoothing", help="--filter bspline: noise standard deviation of the "
                                                             "coordinates [rad for angles, m for translations] (0 = "
                                                             "spline through every sample)."),
    grf_cutoff: Optional[float] = typer.Option(None, "--grf-cutoff", help="Low-pass cut-off of the ground reactions "
                                                                          "before resampling [Hz] (default: not "
                                                                          "filtered)."),
    rate: Optional[float] = typer.Option(None, "--rate", help="Output sample rate [Hz] (default: the "
                                                            "kinematics' rate)."),
    t0: Optional[float] = typer.Option(None, "--t0", help="First time analysed [s] (default: the start of the "
                                                          "kinematics)."),
    t1: Optional[float] = typer.Option(None, "--t1", help="Last time analysed [s] (default: the end of "
                                                          "the kinematics)."),
    ik_setup: Optional[Path] = typer.Option(None, "--ik-setup", help="OpenSim IK setup (.xml) for an .osim model with "
                                                                     "--markers: its marker weights and coordinate "
                                                                     "tasks."),
    uncertainty: str = typer.Option("lab", "--uncertainty", help="Weights of --method optimal: lab (default: the "
                                                                 "sensor resolution plus soft-tissue, joint-centre, "
                                                                 "segment-mass and plate-calibration errors) or "
                                                                 "sensor (ISO-GUM resolution only)."),
    conventions: Optional[str] = typer.Option(None, "--conventions", help="Plug-in Gait outputs (18seg, .c3d "
                                                                          "--markers): sign conventions of the joint "
                                                                          "angles, plug-in-gait (pig; the default) or "
                                                                          "isb (Wu et al. 2002)."),
    moment_frame: Optional[str] = typer.Option(None, "--moment-frame", help="Plug-in Gait outputs: joint moments in "
                                                                            "the distal segment's axes, the "
                                                                            "proximal's, or on the joint coordinate "
                                                                            "system axes (distal, proximal, jcs; "
                                                                            "default: the model's, CGM 1.0 distal, "
                                                                            "CGM 2.1 jcs)."),
    inertia: Optional[str] = typer.Option(None, "--inertia", help="Plug-in Gait outputs: segment inertia, deleva (de "
                                                                  "Leva 1996; the default) or plug-in-gait (PiG's "
                                                                  "table)."),
    flat_foot: Optional[bool] = typer.Option(None, "--flat-foot/--no-flat-foot", help="Plug-in Gait outputs: the "
                                                                                      "flat-foot option of the "
                                                                                      "--static calibration (default: "
                                                                                      "as its PROCESSING declares "
                                                                                      "it, else off)."),
    quiet: bool = typer.Option(False, "--quiet", help="No progress bars or messages."),
):
    """Inverse dynamics of a trial.

    Writes DIR/inverse_dynamics.sto, the kinematics used, id_arrays.npz, results.json (and DIR/ik.mot, OpenSim's IK, for
    an .osim model with --markers).
    """
    _check_files(("--setup", setup, "an OpenSim InverseDynamicsTool setup .xml"),
                 ("--grf", grf, "ground reactions, .mot/.sto or .c3d"), ("--markers", markers, "a .trc or .c3d marker "
                                                                                               "file"),
                 ("--coordinates", coordinates, "a .mot/.sto coordinates file"),
                 ("--external-loads", external_loads, "an OpenSim ExternalLoads .xml"),
                 ("--static", static, "a .trc or .c3d static trial"),
                 ("--ik-setup", ik_setup, "an OpenSim IK setup .xml"),
                 ("--model", model if model is not None and model.lower().endswith(".osim") else None,
                  "an OpenSim .osim model"),
                 ("--markerset", markerset if markerset.lower().endswith(".toml") else None, "a marker-set .toml"))
    from biodyn.pipeline._id import run_id
    from biodyn.pipeline._id_dynamics import _METHODS

    method = method.replace("_", "-")  # one vocabulary: the set-up's top_down is the command line's top-down
    _check_choice("--method", method, _METHODS)
    if engine is not None:
        _check_choice("--engine", engine, ("pinocchio", "opensim"))
    if filter_method is not None:
        _check_choice("--filter", filter_method, ("butterworth", "bspline", "ssa", "none"))
    if angle_unit is not None:
        _check_choice("--angle-unit", angle_unit, ("deg", "rad"))
    _check_choice("--couplers", couplers, ("model", "file"))
    _check_choice("--speeds", speeds, ("spline", "file"))
    _check_choice("--uncertainty", uncertainty, ("sensor", "lab"))
    for option, value, unit in (("--height", height, "m"), ("--mass", mass, "kg"), ("--cutoff", cutoff, "Hz"),
                                ("--grf-cutoff", grf_cutoff, "Hz"), ("--rate", rate, "Hz")):
        _check_positive(option, value, unit)
    _check_positive("--smoothing", smoothing, "(rad or m)", zero_ok=True)
    if t0 is not None and t1 is not None and not t0 < t1:
        raise ConfigError(f"--t0 ({t0} s) must be before --t1 ({t1} s)")

    clinical_given = [o for o, v in (("--conventions", conventions), ("--moment-frame", moment_frame),
                                     ("--inertia", inertia), ("--flat-foot", flat_foot)) if v is not None]
    if clinical_given and not (model == "18seg" and markers is not None and markers.suffix.lower() == ".c3d"):
        raise ConfigError(f"{', '.join(clinical_given)} set the Plug-in Gait joint angles/moments of --model 18seg "
                          "--markers TRIAL.c3d; give those, or drop the option")
    if flat_foot is not None and (static is None or static.suffix.lower() != ".c3d"):
        raise ConfigError("--flat-foot/--no-flat-foot is an option of the static calibration: give --static "
                          "STATIC.c3d, or drop it")
    clinical = None  # no option given: the defaults (and no import of the clinical modules on a .trc trial)
    if clinical_given:
        from biodyn.pipeline._clinical import clinical_options

        clinical = clinical_options(conventions=conventions, moment_frame=moment_frame, inertia=inertia,
                                    flat_foot=flat_foot)
    time_range = None if t0 is None and t1 is None else (float("-inf") if t0 is None else t0,
                                                          float("inf") if t1 is None else t1)
    run_id(model=model, grf=grf, method=method, out=out, markers=markers, coordinates=coordinates,
           external_loads=external_loads, engine=engine, height_m=height, mass_kg=mass, static=static,
           markerset=markerset, filter_method=filter_method, cutoff_hz=cutoff, rate_hz=rate, time_range=time_range,
           grf_cutoff_hz=grf_cutoff, smoothing=smoothing, ik_setup=ik_setup, quiet=quiet, setup=setup,
           angle_unit=angle_unit, couplers=couplers, speeds=speeds, uncertainty=uncertainty, clinical=clinical)


@app.command()
def inspect(
    file: Path = typer.Argument(..., help="A .c3d, .trc, .mot or .sto file."),
    as_json: bool = typer.Option(False, "--json", help="Print the description as JSON (lengths in m, times in s, "
                                                       "forces in N) for scripts."),
):
    """Print what a motion file holds.

    Markers (labels, units, rate, gaps), analog channels, force plates (type, corners), events, subject parameters, time
    span.
    """
    _check_files(("the file to inspect", file, "a .c3d, .trc, .mot or .sto file"))
    from biodyn.io.describe import describe_file, format_description
    from biodyn.results import to_jsonable

    d = describe_file(file)
    if as_json:
        import json

        typer.echo(json.dumps(to_jsonable(d), indent=2, allow_nan=False))
    else:
        typer.echo(format_description(d), nl=False)


def _one_line(text: object) -> str:
    return " ".join(str(text).split())


class _WarningPrinter:
    """``warnings.showwarning`` of the CLI: each warning text printed once (on stderr, one line), counted."""

    def __init__(self):
        self.counts: dict[str, int] = {}

    def __call__(self, message, category, filename, lineno, file=None, line=None):
        text = _one_line(f"{category.__name__}: {message}")
        self.counts[text] = self.counts.get(text, 0) + 1
        if self.counts[text] == 1:
            print(f"biodyn: warning: {text}", file=sys.stderr)

    def summary(self) -> None:
        for text, n in self.counts.items():
            if n > 1:
                print(f"biodyn: warning: {text[:120]}{'…' if len(text) > 120 else ''} — given {n} times in this run",
                      file=sys.stderr)


def _usage_message(exc) -> str:
    """One line for a click usage error: what is wrong, the option's help, and where to look."""
    msg = _one_line(exc.format_message())
    param = getattr(exc, "param", None)
    hint = _one_line(getattr(param, "help", None) or "")
    if hint and type(exc).__name__ == "MissingParameter":
        msg = f"{msg.rstrip('.')} ({hint.rstrip('.')})."
    ctx = getattr(exc, "ctx", None)
    path = ctx.command_path if ctx is not None else "biodyn"
    return f"{path}: error: {msg} See '{path} --help'."


@app.command("fit-contact")
def fit_contact(
    reference: Path = typer.Option(..., "--reference", help="Output folder of `biodyn id --model 18seg` "
                                                            "(id_arrays.npz: the measured kinematics and ground "
                                                            "reactions)."),
    out: Path = typer.Option(..., "--out", help="Output folder (created): contact_model.toml, results.json."),
    every: int = typer.Option(1, "--every", help="Fit on every n-th frame (count; the report covers all frames)."),
    max_evaluations: int = typer.Option(400, "--max-evaluations", help="Least-squares evaluations per foot (count)."),
    min_dissipation: float = typer.Option(1.5, "--min-dissipation", help="Lower bound of the Hunt–Crossley "
                                                                         "dissipation [s/m] (1.5: a foot that does not "
                                                                         "bounce in `biodyn track --contact`; 0.05 for "
                                                                         "the fit alone)."),
    layout: str = typer.Option("gait", "--layout", help="gait: metatarsal-head spheres on the hindfoot, a toe "
                                                         "sphere, the belt speed and per-sphere friction fitted (the "
                                                         "layout of `biodyn reproduce contact-gait`); plain: heel, "
                                                         "hindfoot and forefoot spheres on the measured belt."),
    quiet: bool = typer.Option(False, "--quiet", help="No messages."),
):
    """Fit the foot–ground contact spheres (positions, radii, stiffness, damping, friction) to a trial.

    Fitted to the trial's measured ground reactions along its measured kinematics; writes OUT/contact_model.toml and
    OUT/results.json (GRF RMS in % body weight per foot and axis, COP RMS).
    """
    _check_files(("--reference", Path(reference) / "id_arrays.npz", "the id_arrays.npz of a `biodyn id` output folder"))
    for option, value in (("--every", every), ("--max-evaluations", max_evaluations)):
        if value < 1:
            raise ConfigError(f"{option} must be a count >= 1; found {value}")
    from biodyn.dynamics.contact_fit import (
        evaluate_contact_model,
        fit_contact_model,
        read_contact_reference,
        write_contact_fit,
    )
    from biodyn.pipeline._contact_track import GAIT_FIT_OPTIONS

    if not (0.0 < min_dissipation < 5.0):
        raise ConfigError(f"--min-dissipation must be in (0, 5) s/m (the upper bound of the fit is 5); found "
                          f"{min_dissipation}")
    _check_choice("--layout", layout, ("gait", "plain"))
    options: dict = dict(GAIT_FIT_OPTIONS) if layout == "gait" else {}
    options["dissipation_bounds"] = (min_dissipation, 5.0)
    ref = read_contact_reference(reference)
    fitted = fit_contact_model(ref.decimated(every) if every > 1 else ref, max_nfev=max_evaluations, **options)
    res = write_contact_fit(evaluate_contact_model(fitted.contact, ref,
                                                   keep_belt=options.get("belt_range_m_s", 0.0) > 0), out)
    if not quiet:
        g = res["contact_fit"]["grf_rms_pct_bw"]
        c = res["contact_fit"]["cop_rms_m"]
        typer.echo("biodyn fit-contact: GRF RMS [% body weight] " + "; ".join(
            f"{side} x {g[side]['x']:.1f} y {g[side]['y']:.1f} z {g[side]['z']:.1f}, COP {100 * c[side]:.1f} cm"
            for side in g) + f" -> {out}")


def _resimulation_note(r: dict) -> str:
    if r["completed"]:
        return f"re-simulated (biodyn's trapezoidal rule, the OCP grid): max error {r['max_error_rad']:.1e} rad"
    return (f"WARNING: the re-simulation with biodyn's trapezoidal rule stopped at {r['reached_s']:.3f} s "
            f"({r['newton_failures']} Newton failures)")


def _policy_note(r: dict) -> str:
    if r["completed"]:
        return (f"optimal policy (torques + FDDP feedback) replayed: max error {r['max_error_rad']:.1e} rad, "
                f"max |tau - tau*| {r['max_torque_deviation']:.1e} N·m")
    return f"WARNING: the replay of the optimal policy stopped at {r['reached_s']:.3f} s ({r['stopped_at']})"


@app.command("ocp-track")
def ocp_track(
    reference: Path = typer.Option(..., "--reference", help="Output folder of `biodyn id --model 18seg` "
                                                            "(id_arrays.npz: the measured kinematics and ground "
                                                            "reactions)."),
    out: Path = typer.Option(..., "--out", help="Output folder (created): results.json, ocp_arrays.npz."),
    contact: Optional[Path] = typer.Option(None, "--contact", help="Contact model (TOML of `biodyn fit-contact`); "
                                                                   "default: fitted to the reference first (the gait "
                                                                   "layout of fit-contact)."),
    t0: Optional[float] = typer.Option(None, "--t0", help="Start of the window [s] (default: the first right foot "
                                                          "strike)."),
    t1: Optional[float] = typer.Option(None, "--t1", help="End of the window [s] (default: the next right foot "
                                                          "strike)."),
    dt: float = typer.Option(1.0 / 60.0, "--dt", help="Node spacing [s] (the cycle is divided evenly)."),
    max_iter: int = typer.Option(60, "--max-iter", help="Solver iterations (count)."),
    periodic: float = typer.Option(0.0, "--periodic", help="Weight of the cycle's periodicity "
                                                        "[1] (relative to the tracking cost; 0: off)."),
    quiet: bool = typer.Option(False, "--quiet", help="No progress or messages."),
):
    """Optimal-control tracking of a gait cycle with foot–ground contact.

    Joint torques are the controls, the pelvis residual actuators are penalised; prints the cost and the dynamic
    gap at every solver iteration; writes OUT/results.json and OUT/ocp_arrays.npz.
    """
    _check_files(("--reference", Path(reference) / "id_arrays.npz", "the id_arrays.npz of a `biodyn id` output "
                                                                      "folder"),
                 ("--contact", contact, "a contact model TOML of `biodyn fit-contact`"))
    _check_positive("--dt", dt, "s")
    _check_positive("--periodic", periodic, "(a weight)", zero_ok=True)
    if max_iter < 1:
        raise ConfigError(f"--max-iter must be a count >= 1; found {max_iter}")
    from biodyn.simulation.ocp import OCPOptions, OCPWeights, track_gait_cycle_from_folder

    def report(row):
        if not quiet:
            typer.echo(f"iter {row['iter']:3d}  cost {row['cost']:.5e}  max gap {row['ffeas']:.2e}  step "
                       f"{row['step']:.3f}  {row['time_s']:.1f} s")

    res = track_gait_cycle_from_folder(reference, contact=contact, out=out, t0=t0, t1=t1,
                                       weights=OCPWeights(periodic=periodic),
                                       options=OCPOptions(dt=dt, max_iter=max_iter), progress=report)
    m = res["ocp"]
    if not quiet:
        typer.echo(f"biodyn ocp-track: {res['info']['message']}; tracking RMS max {m['tracking_rms_deg_max']:.2f} deg "
                   f"({m['tracking_rms_deg_worst_joint']}), pelvis {100 * m['pelvis_rms_m']:.2f} cm, GRF RMS x/y/z "
                   + "/".join(f"{m['grf_rms_pct_bw'][a]:.1f}" for a in "xyz")
                   + f" % BW, residual force {m['residual_force_rms_pct_bw']:.2f} % BW, defect "
                   f"{m['dynamics_defect_max']:.1e}; " + _resimulation_note(res['resimulation']['own_grid'])
                   + "; " + _policy_note(res['resimulation']['policy'])
                   + f" -> {out}")
    if not res["solution"].success:
        raise BiodynError(f"the OCP solution is not finite ({res['info']['message']}); try a smaller --dt")


@app.command("predict")
def predict(
    reference: Path = typer.Option(..., "--reference", help="Output folder of `biodyn id --model 18seg` "
                                                            "(as for `biodyn ocp-track`)."),
    change: Path = typer.Option(..., "--change", help="Change file (TOML): [tracking] factor, and a [torque_bound] "
                                                      "and/or an [orthosis] table (keys: biodyn.simulation.predict)."),
    out: Path = typer.Option(..., "--out", help="Output folder (created): results.json, prediction_arrays.npz, "
                                                "report.html, tracking/."),
    contact: Optional[Path] = typer.Option(None, "--contact", help="Contact model (TOML of `biodyn fit-contact`); "
                                                                   "default: fitted to the reference first (the gait "
                                                                   "layout of fit-contact)."),
    t0: Optional[float] = typer.Option(None, "--t0", help="Start of the window [s] (default: the first right foot "
                                                          "strike)."),
    t1: Optional[float] = typer.Option(None, "--t1", help="End of the window [s] (default: the next right foot "
                                                          "strike)."),
    dt: float = typer.Option(1.0 / 60.0, "--dt", help="Node spacing [s] (the cycle is divided evenly)."),
    max_iter: int = typer.Option(60, "--max-iter", help="Solver iterations (count) of the tracking solve and of "
                                                        "each stage of the prediction."),
    quiet: bool = typer.Option(False, "--quiet", help="No progress or messages."),
):
    """Predict the gait cycle with a change: a bounded joint torque (a weak muscle group) and/or a knee orthosis.

    Solves the tracking OCP of the reference's first right-foot cycle, then the same problem with the change and
    the weakened tracking cost, warm-started from the tracking solution; prints the cost and the dynamic gap at
    every solver iteration; writes the predicted motion, torques, the device's torque and power, and a report.
    """
    _check_files(("--reference", Path(reference) / "id_arrays.npz", "the id_arrays.npz of a `biodyn id` output "
                                                                      "folder"),
                 ("--change", change, "a change TOML ([tracking] factor = 0.1, ...)"),
                 ("--contact", contact, "a contact model TOML of `biodyn fit-contact`"))
    _check_positive("--dt", dt, "s")
    if max_iter < 1:
        raise ConfigError(f"--max-iter must be a count >= 1; found {max_iter}")
    from biodyn.simulation import predict as _predict  # loads Crocoddyl and Pinocchio (the OCP's OCPOptions too)

    def report(row):
        if not quiet:
            stage = "tracking" if not row.get("stages") else f"prediction {row['stage']}/{row['stages']}"
            typer.echo(f"{stage}: iter {row['iter']:3d}  cost {row['cost']:.5e}  max gap {row['ffeas']:.2e}  step "
                       f"{row['step']:.3f}  {row['time_s']:.1f} s")

    res = _predict.predict_from_folder(reference, change, contact=contact, out=out,
                                       options=_predict.OCPOptions(dt=dt, max_iter=max_iter), progress=report,
                                       t0=t0, t1=t1)
    p = res["prediction"]
    if not quiet:
        parts = [f"{res['info']['message']}", f"knee ({p['knee_coordinate']}) peak torque "
                 f"{p['knee_peak_torque_Nm']:.1f} N·m (tracking {p['tracking_knee_peak_torque_Nm']:.1f})",
                 f"knee angle RMS change {p['knee_angle_rms_change_deg']:.2f} deg"]
        if "bound_Nm" in p:
            parts.append(f"bound {p['bound_Nm']:.1f} N·m, violation {p['bound_violation_Nm']:.2g} N·m")
        if p.get("orthosis_peak_torque_Nm") is not None:
            parts.append(f"orthosis peak torque {p['orthosis_peak_torque_Nm']:.1f} N·m, work "
                         f"{p['orthosis_energy']['work_J']:.2f} J")
        typer.echo("biodyn predict: " + "; ".join(parts) + f" -> {out}")
    if not p["feasible"]:
        raise BiodynError(f"the prediction is not a solution (max gap {p['max_gap']:.1e}, cost {p['cost']:.3g}); "
                          f"results written to {out} for inspection — try more --max-iter or a milder change")
    if "bound_respected" in p and not p["bound_respected"]:
        raise BiodynError(f"the prediction exceeds the torque bound by {p['bound_violation_Nm']:.2g} N·m (more than 1 "
                          f"%); results written to {out} — try more --max-iter")


@app.command("convert")
def convert(
    c3d: Path = typer.Argument(..., help="The C3D trial (markers and force plates)."),
    out: Path = typer.Option(..., "--out", help="Output directory (created)."),
    model: Optional[Path] = typer.Option(None, "--model", help="OpenSim .osim model: feet from its foot bodies along "
                                                               "OpenSim's IK; set-ups that run as written."),
    foot_markers: Optional[List[str]] = typer.Option(None, "--foot-markers", help="A foot's markers when the labels "
                                                                                  "are of no known marker set: "
                                                                                  "r=RHEE,RTOE (repeat for l=...)."),
    t0: Optional[float] = typer.Option(None, "--t0", help="First time [s] converted (default: the trial's)."),
    t1: Optional[float] = typer.Option(None, "--t1", help="Last time [s] converted (default: the trial's)."),
    quiet: bool = typer.Option(False, "--quiet", help="No progress output."),
):
    """C3D -> OpenSim: the trial, its ground reactions per foot and the OpenSim set-ups, written to DIR.

    DIR/<trial>.trc (y up, m), <trial>_grf.mot per foot (reaction on the subject at the COP), <trial>_grf.xml
    (ExternalLoads), IK and ID set-ups, convert.json (plate -> foot, flagged frames).
    """
    from biodyn.convert import convert_c3d

    feet = None
    if foot_markers:
        feet = {}
        for item in foot_markers:
            side, _, labels = item.partition("=")
            if side not in ("r", "l") or not labels:
                raise BiodynError(f"--foot-markers {item!r}: expected r=LABEL,LABEL or l=LABEL,LABEL")
            feet[side] = [lb.strip() for lb in labels.split(",") if lb.strip()]
    time_range = None if t0 is None and t1 is None else (float("-inf") if t0 is None else t0,
                                                          float("inf") if t1 is None else t1)
    convert_c3d(c3d, out=out, model=model, foot_markers=feet, time_range=time_range, quiet=quiet)


def main(argv: List[str] | None = None) -> None:
    """Entry point; errors are printed as one clear line (exit code 2), not a traceback; each warning text once.

    Unless ``OPENBLAS_NUM_THREADS`` is set, the command runs with one OpenBLAS thread: its matrices are small
    (nv ≤ 57), where BLAS threads spin instead of working (set the variable to override; NumPy reads it when it
    loads, which ``import biodyn.cli`` does not do).

    While the command runs (restored after), the cyclic garbage collector's young generation is collected every
    :data:`_GC_YOUNG_THRESHOLD` net new container objects instead of Python's 700: a command's imports and arrays
    make few reference cycles, so the frequent passes cost start-up time and free almost nothing; long commands
    still collect. Called as the program (``argv`` None: the process ends after the command), the objects left at
    the end are frozen (:func:`gc.freeze`): the interpreter's exit then skips its full collections of every module,
    array and class, which free nothing a process that ends needs freed (every file biodyn writes is closed by then).
    After a command that succeeded, the program ends at once (:func:`_end_program`: the standard streams flushed,
    the ``atexit`` functions run, then :func:`os._exit` with 0), skipping the interpreter's teardown of every
    module, which frees nothing that outlives the process.
    """
    import warnings

    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    gc_thresholds = gc.get_threshold()
    gc.set_threshold(_GC_YOUNG_THRESHOLD, *gc_thresholds[1:])

    printer = _WarningPrinter()
    succeeded = False
    try:
        with warnings.catch_warnings(), show_progress():  # both restored after the command (in-process callers)
            warnings.showwarning = printer
            for category in (UserWarning, RuntimeWarning):  # count repeats (the default filter would hide them)
                warnings.filterwarnings("always", category=category)
            app(args=argv, prog_name="biodyn", standalone_mode=False)  # progress bars unless --quiet
        succeeded = True
    except BiodynError as exc:
        typer.echo(f"biodyn: error: {_one_line(exc)}", err=True)
        sys.exit(2)
    except typer.Exit as exc:  # pragma: no cover
        sys.exit(exc.exit_code)
    except typer.Abort:
        sys.exit(1)
    except typer.TyperException as exc:  # click usage errors (typer vendors click: not `click.ClickException`)
        if type(exc).__name__ == "NoArgsIsHelpError":
            exc.show(file=sys.stdout)  # type: ignore[attr-defined]  # click's show(), absent from typer's stubs
            sys.exit(0)
        if hasattr(exc, "ctx"):
            typer.echo(_usage_message(exc), err=True)
        else:
            typer.echo(f"biodyn: error: {_one_line(exc.format_message())}", err=True)
        sys.exit(getattr(exc, "exit_code", 2))
    except OSError as exc:  # a file or folder the system refuses: permissions, a file where a folder is needed, ...
        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        typer.echo(f"biodyn: error: {where}{_one_line(exc.strerror or exc)}", err=True)
        sys.exit(2)
    except KeyboardInterrupt:
        typer.echo("biodyn: interrupted", err=True)
        sys.exit(130)
    except Exception as exc:  # a bug, not bad input: one line, the traceback on request
        if os.environ.get("BIODYN_TRACEBACK"):
            raise
        typer.echo(f"biodyn: internal error: {type(exc).__name__}: {_one_line(exc)} (please report it; "
                   "BIODYN_TRACEBACK=1 prints the traceback)", err=True)
        sys.exit(1)
    finally:
        if argv is None:  # the program's own command line: the process ends now
            gc.freeze()  # first: Python's threshold restored, the next allocation would collect every young object
        gc.set_threshold(*gc_thresholds)
        printer.summary()
    if argv is None and succeeded:
        _end_program()


def _end_program() -> None:
    """End the process with exit code 0 without the interpreter's teardown, once nothing is left to do.

    Only from the main thread with no other thread alive (the interpreter would join them): the standard streams
    are flushed and the ``atexit`` functions run (as at a normal exit), then :func:`os._exit` skips the teardown,
    the clearing of every module and the destruction of every object still alive, which only frees memory.
    Where a stream cannot be flushed (a closed pipe), it returns and the interpreter ends the usual way.
    """
    import atexit
    import threading

    if threading.active_count() > 1 or threading.current_thread() is not threading.main_thread():
        return
    try:
        sys.stdout.flush()
        sys.stderr.flush()
    except (OSError, ValueError):
        return
    atexit._run_exitfuncs()
    try:
        sys.stdout.flush()
        sys.stderr.flush()
    except (OSError, ValueError):
        pass
    os._exit(0)


if __name__ == "__main__":  # pragma: no cover
    main()
