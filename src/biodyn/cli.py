"""Command-line interface: ``biodyn --help``.

Each command parses options and delegates to a library function; the heavy imports happen inside the
commands so that ``biodyn --help`` is instant.
"""
from __future__ import annotations

import importlib
import pkgutil
import sys
from pathlib import Path
from typing import List, Optional

import typer

from biodyn.errors import BiodynError

app = typer.Typer(
    name="biodyn",
    help="Dynamics of measured human movement: optimal accelerations, inverse dynamics, forward-dynamics tracking.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def _reproductions() -> dict[str, str]:
    import biodyn.reproduce as pkg

    names = {}
    for m in pkgutil.iter_modules(pkg.__path__):
        if not m.name.startswith("_"):
            names[m.name.replace("_", "-")] = f"biodyn.reproduce.{m.name}"
    return names


@app.command()
def reproduce(
    name: str = typer.Argument(..., help="Which reproduction: cahouet2002, isb-running, opensim-gait2354, gait-18seg, cuadrado, matrix-r."),
    out: Path = typer.Option(..., "--out", help="Output directory (created)."),
    data: Optional[Path] = typer.Option(None, "--data", help="Data set directory (default: from BIODYN_DATA)."),
    seeds: int = typer.Option(20, "--seeds", help="Number of noise seeds (where the reproduction uses noise)."),
    quiet: bool = typer.Option(False, "--quiet", help="No progress output."),
):
    """Re-run a paper's experiment or a known-answer check; writes OUT/results.json (and a report)."""
    known = _reproductions()
    if name not in known:
        raise BiodynError(f"unknown reproduction {name!r}; known: {', '.join(sorted(known))}")
    mod = importlib.import_module(known[name])
    mod.run(out=out, data=data, seeds=seeds, quiet=quiet)


@app.command()
def bench(
    name: str = typer.Argument(..., help="Which benchmark: id, track, batch, matrix-r."),
    json_path: Path = typer.Option(..., "--json", help="Where to write the ratios (JSON)."),
    quiet: bool = typer.Option(False, "--quiet"),
):
    """Run a benchmark; prints and writes ratios against a baseline run in the same process."""
    mod = importlib.import_module(f"biodyn.bench.{name.replace('-', '_')}")
    mod.run(json_path=json_path, quiet=quiet)


@app.command()
def run(
    setup: Path = typer.Argument(..., help="Set-up file (TOML); `biodyn print-config` prints a commented template."),
    out: Optional[Path] = typer.Option(None, "--out", help="Output directory (default: <setup name>_results beside it)."),
    quiet: bool = typer.Option(False, "--quiet", help="No progress output."),
):
    """Run the pipeline: read → filter → IK → inverse dynamics (3 methods) → tracking → results.json + report.html."""
    from biodyn.config import load_config
    from biodyn.pipeline import run_pipeline

    cfg = load_config(setup)
    target = out if out is not None else setup.resolve().parent / f"{setup.stem}_results"
    res = run_pipeline(cfg, out=target, quiet=quiet)
    if not quiet:
        typer.echo(f"{res.message}; results: {res.results_path}" + (f", report: {res.report_path}" if res.report_path
                                                                      else ""))


@app.command("print-config")
def print_config(
    setup: Optional[Path] = typer.Argument(None, help="Print this set-up with every default filled in (default: the template)."),
):
    """Print a commented set-up template (units and defaults stated); redirect it to a .toml file and edit."""
    from biodyn.config import format_config, load_config

    typer.echo(format_config(load_config(setup) if setup else None), nl=False)


@app.command()
def demo(
    out: Path = typer.Option(Path("demo"), "--out", help="Output directory (created)."),
    quiet: bool = typer.Option(False, "--quiet", help="No progress output."),
):
    """The whole pipeline on a synthetic trial biodyn generates itself; writes OUT/report.html and OUT/results.json."""
    from biodyn.demo import run_demo

    res = run_demo(out=out, quiet=quiet)
    if not quiet:
        typer.echo(f"{res.message}; open {res.report_path}")


@app.command()
def batch(
    setup: Path = typer.Argument(..., help="Set-up file (TOML) applied to every trial."),
    trials: List[Path] = typer.Argument(..., help="Marker files (.trc with <stem>.mot forces beside it, or .c3d)."),
    out: Path = typer.Option(Path("batch_results"), "--out", help="Output directory: one folder per trial + summary."),
    workers: int = typer.Option(2, "--workers", help="Worker processes of the local Dask cluster."),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", help="Address of an existing Dask scheduler."),
    quiet: bool = typer.Option(False, "--quiet", help="No progress output."),
):
    """Run many trials through one set-up on Dask distributed; writes OUT/summary.csv and OUT/summary.json."""
    from biodyn.batch import run_batch

    res = run_batch(setup, [str(t) for t in trials], out=out, workers=workers, scheduler=scheduler, quiet=quiet)
    if not quiet:
        typer.echo(f"{res.message}; summary: {res.summary_csv}")
    if not res.success:
        sys.exit(1)


def main(argv: List[str] | None = None) -> None:
    """Entry point; biodyn errors are printed as one clear line (exit code 2), not a traceback."""
    import warnings

    def _show(message, category, filename, lineno, file=None, line=None):
        print(f"biodyn: warning: {category.__name__}: {message}", file=sys.stderr)

    warnings.showwarning = _show
    try:
        app(args=argv, standalone_mode=False)
    except BiodynError as exc:
        typer.echo(f"biodyn: error: {exc}", err=True)
        sys.exit(2)
    except typer.Exit as exc:  # pragma: no cover
        sys.exit(exc.exit_code)
    except Exception as exc:  # click usage errors
        import click

        if isinstance(exc, click.exceptions.ClickException):
            exc.show()
            sys.exit(exc.exit_code)
        if isinstance(exc, click.exceptions.Abort):
            sys.exit(1)
        raise


if __name__ == "__main__":  # pragma: no cover
    main()
