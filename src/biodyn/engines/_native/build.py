"""Compile the native kernel ``kernel.cpp`` into the shared libraries the loader (:mod:`biodyn.engines._native`) opens.

``pip install`` does it: the build backend (``setup.py``'s ``build_ext``, which loads this file by path, so it
imports nothing but the standard library) calls :func:`compile_kernel` into the wheel, or into ``src/`` for an
editable install. ``python -m biodyn.engines._native.build`` rebuilds next to this file after an edit of
``kernel.cpp`` (the loader refuses a library built from another source).

The kernel needs only Eigen's headers (the ``cmeel-eigen`` wheel installs them in ``site-packages/cmeel.prefix/
include/eigen3``, next to Pinocchio's): nothing is linked but the C++ runtime and OpenMP. On x86-64, two builds,
``-O3 -fopenmp`` and ``-march=x86-64-v2`` (``_kernel.so``, any x86-64 of the last fifteen years) or
``-march=x86-64-v3`` (``_kernel_v3.so``, AVX2 + FMA, about 10 % faster); the loader takes the second when the CPU
has those instructions. On other machines, one portable ``_kernel.so``. The source's SHA-256 is compiled in.

Exit status of the command: 0 when built (or up to date); on failure 1 under ``CI=true`` or with ``--strict``, else
0 with a warning (the library then uses its Python path).
"""
from __future__ import annotations

import ctypes
import os
import platform
import shutil
import subprocess
import sys
from pathlib import Path

try:  # CPython's built-in SHA-256: the same digest as hashlib's, without loading OpenSSL (≈ 4 ms at every start)
    from _sha256 import sha256 as _sha256  # type: ignore[import-not-found]  # no stub: a private CPython module
except ImportError:  # pragma: no cover  # another interpreter, or a CPython built without it
    from hashlib import sha256 as _sha256

__all__ = ["build_kernel", "compile_kernel", "eigen_include_dir", "find_compiler", "kernel_variants", "main",
           "source_hash", "KERNEL_SOURCE", "KERNEL_LIBRARY", "KERNEL_LIBRARY_V3"]

HERE = Path(__file__).resolve().parent
KERNEL_SOURCE = HERE / "kernel.cpp"
KERNEL_LIBRARY = HERE / "_kernel.so"
KERNEL_LIBRARY_V3 = HERE / "_kernel_v3.so"
_DEFINES = ("NDEBUG", "EIGEN_NO_DEBUG")


def source_hash(source: Path = KERNEL_SOURCE) -> str:
    """SHA-256 (hex, 16 characters) of ``kernel.cpp``."""
    return _sha256(Path(source).read_bytes()).hexdigest()[:16]


def kernel_variants() -> list[tuple[str | None, str]]:
    """``(march, file name)`` of the libraries built on this machine.

    x86-64-v2 and -v3 on x86-64, else one portable build (``march`` ``None``).
    """
    if platform.machine().lower() in ("x86_64", "amd64"):
        return [("x86-64-v2", KERNEL_LIBRARY.name), ("x86-64-v3", KERNEL_LIBRARY_V3.name)]
    return [(None, KERNEL_LIBRARY.name)]


def find_compiler() -> str | None:
    """``$CXX``, else ``g++``, else ``c++`` on ``PATH``; ``None`` when there is none."""
    return os.environ.get("CXX") or shutil.which("g++") or shutil.which("c++")


def eigen_include_dir() -> Path:
    """``…/site-packages/cmeel.prefix/include/eigen3`` (the ``cmeel-eigen`` wheel).

    Searched on ``sys.path`` (pip's isolated build environment included).
    """
    import sysconfig  # here: the loader imports this module at every start, and only a build needs these

    for base in (*sys.path, sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]):
        inc = Path(base or ".") / "cmeel.prefix" / "include" / "eigen3"
        if (inc / "Eigen" / "Core").is_file():
            return inc
    raise FileNotFoundError("Eigen headers (cmeel.prefix/include/eigen3) not found: pip install cmeel-eigen")


def compile_kernel(out_dir, /, *, source: Path = KERNEL_SOURCE, cxx: str | None = None, quiet: bool = False
                   ) -> list[Path]:
    """Compile ``source`` into every library of :func:`kernel_variants` in ``out_dir``.

    Both compilations run at once; each library replaces the old one atomically.

    Parameters
    ----------
    out_dir : str or Path
        Folder of the libraries (created).
    source : Path, keyword-only
        The kernel's C++ source (its SHA-256 is compiled in).
    cxx : str, keyword-only
        The compiler (default: :func:`find_compiler`).
    quiet : bool, keyword-only
        No message on stderr.

    Returns
    -------
    list of Path
        The libraries written.

    Raises
    ------
    FileNotFoundError
        No C++ compiler, or no Eigen headers.
    subprocess.CalledProcessError
        A compilation failed (its output is on stderr).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    cxx = cxx or find_compiler()
    if cxx is None:
        raise FileNotFoundError("no C++ compiler (g++, c++ or $CXX) on PATH")
    eigen = eigen_include_dir()
    h = source_hash(source)
    if not quiet:
        print(f"biodyn: compiling the native kernel with {cxx} (about 15 s) …", file=sys.stderr, flush=True)
    import tempfile

    written = []
    with tempfile.TemporaryDirectory(dir=out_dir) as tmp:
        jobs = []
        for march, name in kernel_variants():
            cmd = [cxx, "-std=c++17", "-O3", *([f"-march={march}"] if march else []), "-fopenmp", "-shared",
                   "-fPIC", "-w", *(f"-D{d}" for d in _DEFINES), f'-DBIODYN_KERNEL_HASH="{h}"', f"-I{eigen}",
                   str(source), "-o", str(Path(tmp) / name)]
            jobs.append((cmd, name, subprocess.Popen(cmd)))
        codes = [(cmd, p.wait()) for cmd, _, p in jobs]
        for cmd, rc in codes:
            if rc != 0:
                raise subprocess.CalledProcessError(rc, cmd)
        for _, name, _ in jobs:
            os.replace(Path(tmp) / name, out_dir / name)
            written.append(out_dir / name)
    return written


def _built_hash(path: Path) -> str | None:
    try:
        lib = ctypes.CDLL(str(path))
        lib.biodyn_kernel_hash.restype = ctypes.c_char_p
        return lib.biodyn_kernel_hash().decode()
    except (OSError, AttributeError):
        return None


def build_kernel(*, force: bool = False, quiet: bool = False) -> Path:
    """Compile ``kernel.cpp`` next to this file unless the libraries there were built from it.

    Returns the path of ``_kernel.so``.
    """
    libs = [HERE / name for _, name in kernel_variants()]
    if not force and all(p.is_file() and _built_hash(p) == source_hash() for p in libs):
        return KERNEL_LIBRARY
    compile_kernel(HERE, quiet=quiet)
    return KERNEL_LIBRARY


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    strict = "--strict" in argv or os.environ.get("CI", "").lower() == "true"
    try:
        path = build_kernel(force="--force" in argv)
    except (OSError, subprocess.CalledProcessError) as exc:
        print(f"biodyn: the native kernel was not built ({exc}); the Python path will be used", file=sys.stderr)
        return 1 if strict else 0
    print(f"biodyn: native kernel {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
