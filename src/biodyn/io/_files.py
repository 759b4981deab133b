"""File access shared by the readers: every failure becomes a biodyn error naming the file."""
from __future__ import annotations

from pathlib import Path

from biodyn.errors import DataNotFoundError, InputFileError, ShapeError, TimeAxisError
from biodyn.timeseries import TimeSeries, check_time

__all__ = ["read_bytes", "read_text_lines", "check_file_time", "write_bytes", "check_table"]


def read_bytes(path, /) -> bytes:
    """All bytes of ``path``; missing → :class:`DataNotFoundError`, unreadable → :class:`InputFileError`."""
    p = Path(path)
    try:
        return p.read_bytes()
    except FileNotFoundError:
        raise DataNotFoundError(f"file not found: {p} (check the path; relative paths are from {Path.cwd()})") from None
    except OSError as exc:
        raise InputFileError(p, f"cannot be read ({exc.strerror or exc}); expected a readable regular file") from None


def write_bytes(path, data: bytes, /) -> Path:
    """Write ``data`` to ``path``, naming the file on failure.

    A missing folder raises :class:`DataNotFoundError`, other failures :class:`InputFileError`.
    """
    p = Path(path)
    try:
        p.write_bytes(data)
    except FileNotFoundError:
        raise DataNotFoundError(f"cannot write {p}: the folder {p.parent} does not exist (create it first)") from None
    except OSError as exc:
        raise InputFileError(p, f"cannot be written ({exc.strerror or exc}); expected a writable path") from None
    return p


def check_table(table, /, *, writer: str) -> None:
    """Raise ShapeError unless ``table`` is a :class:`biodyn.timeseries.TimeSeries` (the writers need its labels)."""
    if not isinstance(table, TimeSeries):
        raise ShapeError(f"{writer} needs a biodyn TimeSeries (time, values, labels); found {type(table).__name__}: "
                         f"wrap the array as TimeSeries(time, values, labels=...)")


def read_text_lines(path, /) -> tuple[list[str], bool]:
    """Lines of a text file (UTF-8; undecodable bytes replaced) without terminators, and whether it ends in one.

    Returns
    -------
    lines : list of str
    ends_with_newline : bool
        False for a non-empty file whose last line was cut (a hint of truncation).
    """
    raw = read_bytes(path)
    if raw.startswith((b"\xff\xfe", b"\xfe\xff")):  # UTF-16 with a byte-order mark (some Windows exporters)
        raw = raw.decode("utf-16", errors="replace").encode("utf-8")
    if b"\x00" in raw:
        i = raw.index(b"\x00")
        line = raw.count(b"\n", 0, i) + 1
        raise InputFileError(path, "contains a NUL byte: this is a binary file, not a text table",
                             position=f"byte {i}, line {line}")
    ends = (not raw) or raw.endswith((b"\n", b"\r"))
    text = raw.decode("utf-8", errors="replace").replace("\r\n", "\n").replace("\r", "\n")
    lines = text.split("\n")
    if lines and lines[-1] == "":
        lines.pop()
    return lines, ends


def check_file_time(time, /, *, path, first_line: int) -> None:
    """:func:`biodyn.timeseries.check_time`, with the file and the line of data row 0 in the message."""
    try:
        check_time(time, name="time column", source=str(path))
    except TimeAxisError as exc:
        raise TimeAxisError(f"{exc} [data row 0 is line {first_line} of the file]") from None
