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


def main(argv: List[str] | None = None) -> None:
    """Entry point; biodyn errors are printed as one clear line (exit code 2), not a traceback."""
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
