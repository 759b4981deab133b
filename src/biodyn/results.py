"""Base of result objects: frozen dataclasses that carry success, message and diagnostics."""
from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["Result", "to_jsonable", "write_json"]


@dataclass(frozen=True)
class Result:
    """Common fields of every result.

    Attributes
    ----------
    success : bool
    message : str
        Human-readable account of what happened (never empty on failure).
    diagnostics : dict
        Residual norms, condition numbers, counts — JSON-serialisable scalars or small lists.
    """

    success: bool = True
    message: str = ""
    diagnostics: dict = field(default_factory=dict)


def to_jsonable(obj: Any) -> Any:
    """Convert numpy scalars/arrays, dataclasses, tuples and paths to plain JSON types (NaN -> None)."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_jsonable(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        x = float(obj)
        return x if np.isfinite(x) else None
    if hasattr(obj, "__fspath__"):
        return str(obj)
    return obj


def write_json(path, obj, /) -> None:
    """Write ``obj`` as deterministic JSON (sorted keys, fixed float repr) to ``path``."""
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(to_jsonable(obj), fh, indent=2, sort_keys=True, allow_nan=False)
        fh.write("\n")
