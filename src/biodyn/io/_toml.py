"""TOML text for the few value types biodyn writes (set-ups, contact models): scalars, lists, inline tables.

Private: :func:`biodyn.pipeline.format_config` and :mod:`biodyn.dynamics.contact` write TOML with these; the
standard library reads it (:mod:`tomllib`). :func:`config_to_dict` turns a set-up (a tree of dataclasses, one per
TOML table) into the plain data the TOML holds; :mod:`biodyn.pipeline` and :mod:`biodyn.report` both use it.
"""
from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path
from typing import Any

from biodyn.errors import ConfigError

__all__ = ["toml_string", "toml_value", "table_fields", "config_to_dict", "read_toml"]


def toml_string(s: str, /) -> str:
    """``s`` as a TOML basic string (quotes, escapes)."""
    out = ['"']
    for ch in s:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ch == "\n":
            out.append("\\n")
        elif ch == "\t":
            out.append("\\t")
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    out.append('"')
    return "".join(out)


def toml_value(v: Any, /) -> str:
    """A scalar, list or string-to-scalar dict as TOML text (inf/nan as TOML writes them)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        if math.isnan(v):
            return "nan"
        return repr(v)
    if isinstance(v, str):
        return toml_string(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{toml_string(str(k))} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise ConfigError(f"cannot write {type(v).__name__} {v!r} to TOML")


def table_fields(cls: type, /) -> list[dataclasses.Field]:
    """The fields of the dataclass ``cls`` a TOML table holds (those without ``metadata["internal"]``)."""
    return [f for f in dataclasses.fields(cls) if not f.metadata.get("internal")]


def config_to_dict(cfg: Any, /) -> dict:
    """The set-up as plain dicts/lists/scalars (what the TOML holds)."""
    out: dict[str, Any] = {}
    for f in table_fields(type(cfg)):
        v = getattr(cfg, f.name)
        if dataclasses.is_dataclass(v):
            out[f.name] = config_to_dict(v)
        else:
            out[f.name] = list(v) if isinstance(v, (list, tuple)) else dict(v) if isinstance(v, dict) else v
    return out


def read_toml(path, /, *, what: str, fix: str) -> tuple[Path, dict]:
    """``(path, data)`` of the TOML file ``path``, read as UTF-8 (:mod:`tomllib`).

    ``what`` names the file in the error (``"contact model"``), ``fix`` says how to get one.

    Raises
    ------
    ConfigError
        The file cannot be read (``cannot read {what} {path}: {reason}; {fix}``) or is not valid TOML (the
        parser's line and column).
    """
    p = Path(path)
    try:
        text = p.read_bytes()
    except OSError as exc:
        raise ConfigError(f"cannot read {what} {p}: {exc.strerror}; {fix}") from None
    try:
        return p, tomllib.loads(text.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{p}: not valid TOML: {exc}") from None
