"""Progress bars (rich, on stderr) that every long loop of biodyn can share; ``quiet=True`` turns them off.

Use :func:`progress_bar` around an iterable::

    for frame in progress_bar(range(n), description="inverse kinematics", quiet=quiet):
        ...

Output goes to stderr so that stdout stays machine-readable; when stderr is not a terminal rich prints nothing
but the final state, so logs of scripts and CI stay short.
"""
from __future__ import annotations

from typing import Iterable, Iterator, TypeVar

__all__ = ["progress_bar", "status"]

T = TypeVar("T")


def progress_bar(iterable: Iterable[T], /, *, description: str, quiet: bool = False,
                 total: int | None = None) -> Iterator[T]:
    """Iterate over ``iterable`` while showing a progress bar.

    Parameters
    ----------
    iterable : iterable
        What to loop over.
    description : str, keyword-only
        Label of the bar (e.g. ``"inverse dynamics"``).
    quiet : bool, keyword-only
        No output at all (for scripts; the CLI's ``--quiet``).
    total : int, keyword-only
        Number of items when ``len(iterable)`` is not defined.

    Yields
    ------
    The items of ``iterable``, unchanged and in order.
    """
    if quiet:
        yield from iterable
        return
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    if total is None and hasattr(iterable, "__len__"):
        total = len(iterable)  # type: ignore[arg-type]
    console = Console(stderr=True)
    with Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  console=console, transient=False, disable=not console.is_terminal) as bar:
        task = bar.add_task(description, total=total)
        for item in iterable:
            yield item
            bar.advance(task)


def status(message: str, /, *, quiet: bool = False) -> None:
    """Print one line of progress (a finished stage) to stderr unless ``quiet``.

    Parameters
    ----------
    message : str
    quiet : bool, keyword-only
        Print nothing.
    """
    if quiet:
        return
    from rich.console import Console

    Console(stderr=True, highlight=False, soft_wrap=True).print(message)
