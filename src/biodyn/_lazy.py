"""Deferred attribute import for package ``__init__`` modules (one implementation for every package).

A package lists ``name -> private module`` in a ``_LAZY`` map; :func:`lazy_attributes` returns the module-level
``__getattr__`` and ``__dir__`` (PEP 562) that import the module on the first access of one of its names and
cache the value in the package namespace, so importing the package loads none of those modules.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping, MutableMapping, Sequence
from importlib import import_module
from typing import Any

__all__ = ["lazy_attributes"]


def lazy_attributes(
    package: str,
    lazy: Mapping[str, str],
    namespace: MutableMapping[str, Any],
    public: Sequence[str],
    *,
    missing: Callable[[str], Any] | None = None,
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """Return ``(__getattr__, __dir__)`` for a package whose names in ``lazy`` load on first access.

    Parameters
    ----------
    package : str
        The package's dotted name (``"biodyn.io"``); modules are ``f"{package}.{lazy[name]}"``.
    lazy : mapping of str to str
        Public name -> private module (relative to ``package``) that defines it.
    namespace : mutable mapping
        The package's ``globals()``: a loaded value is stored there, so the next access skips ``__getattr__``.
    public : sequence of str
        The package's ``__all__`` (listed by ``__dir__`` with the namespace).
    missing : callable, optional
        Called with a name not in ``lazy`` (e.g. a deprecated alias); default raises :class:`AttributeError`.
    """

    def __getattr__(name: str) -> Any:
        mod = lazy.get(name)
        if mod is None:
            if missing is not None:
                return missing(name)
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(import_module(f"{package}.{mod}"), name)
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted(set(namespace) | set(public))

    return __getattr__, __dir__
