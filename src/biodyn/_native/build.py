"""Compile the native kernel ``kernel.cpp`` → ``_kernel.so`` next to it (``python -m biodyn._native.build``).

The kernel needs only Eigen's headers (the ``cmeel-eigen`` wheel installs them in ``site-packages/cmeel.prefix/
include/eigen3``, next to Pinocchio's): nothing is linked but the C++ runtime and OpenMP. Flags: ``-O3
-march=x86-64-v2`` (portable to any x86-64 of the last decade), ``-fopenmp``. The source's SHA-256 is compiled in;
the loader (:mod:`biodyn._native`) refuses a library built from another source. Takes about 10 s.

Exit status: 0 when built (or up to date); on failure 1 under ``CI=true`` or with ``--strict``, else 0 with a
warning (the library then uses its Python path).
"""
from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

__all__ = ["build_kernel", "eigen_include_dir", "main", "source_hash", "KERNEL_SOURCE", "KERNEL_LIBRARY"]

HERE = Path(__file__).resolve().parent
KERNEL_SOURCE = HERE / "kernel.cpp"
KERNEL_LIBRARY = HERE / "_kernel.so"
_DEFINES = ("NDEBUG", "EIGEN_NO_DEBUG")


def source_hash() -> str:
    """SHA-256 (hex, 16 characters) of ``kernel.cpp``."""
    return hashlib.sha256(KERNEL_SOURCE.read_bytes()).hexdigest()[:16]


def eigen_include_dir() -> Path:
    """``…/site-packages/cmeel.prefix/include/eigen3`` (the ``cmeel-eigen`` wheel)."""
    for base in {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"], *sys.path}:
        inc = Path(base) / "cmeel.prefix" / "include" / "eigen3"
        if (inc / "Eigen" / "Core").is_file():
            return inc
    raise FileNotFoundError("Eigen headers (cmeel.prefix/include/eigen3) not found: pip install cmeel-eigen")


def build_kernel(*, force: bool = False, quiet: bool = False) -> Path:
    """Compile ``kernel.cpp`` to ``_kernel.so`` (atomically) unless an up-to-date build exists; returns its path."""
    h = source_hash()
    stamp = KERNEL_LIBRARY.with_suffix(".hash")
    if not force and KERNEL_LIBRARY.is_file() and stamp.is_file() and stamp.read_text().strip() == h:
        return KERNEL_LIBRARY
    eigen = eigen_include_dir()
    cxx = os.environ.get("CXX") or shutil.which("g++") or shutil.which("c++")
    if cxx is None:
        raise FileNotFoundError("no C++ compiler (g++) on PATH")
    with tempfile.TemporaryDirectory(dir=HERE) as tmp:
        out = Path(tmp) / KERNEL_LIBRARY.name
        cmd = [cxx, "-std=c++17", "-O3", "-march=x86-64-v2", "-fopenmp", "-shared", "-fPIC", "-w",
               *(f"-D{d}" for d in _DEFINES), f'-DBIODYN_KERNEL_HASH="{h}"', f"-I{eigen}",
               str(KERNEL_SOURCE), "-o", str(out)]
        if not quiet:
            print("biodyn: compiling the native kernel (about 10 s) …", flush=True)
        subprocess.run(cmd, check=True)
        os.replace(out, KERNEL_LIBRARY)
    stamp.write_text(h + "\n")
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
