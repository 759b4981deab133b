"""The layout of tests/: it mirrors src/biodyn/ (tests/<sub>/test_<module>.py tests src/biodyn/<sub>/<module>.py), and
the top level holds only the tests of top-level modules and the cross-cutting ones listed here."""
from __future__ import annotations

import re
from pathlib import Path

from _tiers import SLOW_ELSEWHERE

TESTS = Path(__file__).resolve().parent
SRC = TESTS.parent / "src" / "biodyn"

# subpackages whose test files are named after their modules (test_<module>[_<aspect>].py, or test_<sub>_<aspect>.py
# for a test across the subpackage's modules)
STABLE = ("io", "signal", "anthropometry", "models", "kinematics", "estimation", "report", "reproduce", "bench",
          "simulation", "pipeline")

# top-level tests of behaviour that belongs to no one module
CROSS_CUTTING = {
    "test_bad_input.py": "bad input through the whole pipeline, one-line errors",
    "test_core.py": "TimeSeries with the filters and differences every stage uses",
    "test_docs.py": "docstrings, docs/api.md and the README",
    "test_examples.py": "every script of examples/",
    "test_import_graph.py": "the import graph of src/biodyn: no cycle between subpackages, bench and reproduce leaves",
    "test_layout.py": "this file",
    "test_packaging.py": "the wheel built by the build backend, installed in a fresh venv, runs the demo",
    "test_no_silent_success.py": "no silent success across `biodyn run`, `id` and `batch`",
    "test_readme_tutorials.py": "the README's tutorials as written",
}

# top-level tests still to move into the folder of the module they test (the pipeline's are in tests/pipeline/);
# listed so that this check passes before that move and names what is still to move
PENDING: set[str] = set()


def _module_names(package: Path) -> set[str]:
    """Module and subpackage names of a package folder, without leading underscores (``_cuadrado_reference``)."""
    return {p.stem.lstrip("_") for p in package.glob("*.py") if p.stem != "__init__"} | \
           {p.name.lstrip("_") for p in package.iterdir() if (p / "__init__.py").is_file()}


def _names_a_module(stem: str, modules: set[str]) -> bool:
    return any(stem == m or stem.startswith(m + "_") for m in modules)


def _test_folders():
    return [p for p in TESTS.rglob("*") if p.is_dir() and not p.name.startswith((".", "_"))
            and not any(part.startswith((".", "_")) for part in p.relative_to(TESTS).parts)]


def test_every_test_folder_is_a_subpackage_of_biodyn():
    folders = _test_folders()
    assert {f.name for f in folders} >= {"io", "models", "kinematics", "reproduce"}  # the walk sees the folders
    for folder in folders:
        rel = folder.relative_to(TESTS)
        assert (SRC / rel / "__init__.py").is_file(), \
            f"tests/{rel}/ has no src/biodyn/{rel}/ package: move its tests to the folder of the module they test"


def test_test_files_of_the_stable_subpackages_are_named_after_a_module():
    checked = 0
    for sub in STABLE:
        folder = TESTS / sub
        if not folder.is_dir():
            continue
        modules = _module_names(SRC / sub) | {sub}
        for f in folder.glob("test_*.py"):
            checked += 1
            assert _names_a_module(f.stem[len("test_"):], modules), \
                f"tests/{sub}/{f.name} names no module of src/biodyn/{sub}/ ({sorted(modules)}): rename it " \
                f"test_<module>[_<aspect>].py"
    assert checked >= 38


def test_top_level_tests_are_of_top_level_modules_or_listed_as_cross_cutting():
    modules = {p.stem.lstrip("_") for p in SRC.glob("*.py") if p.stem != "__init__"}
    for f in sorted(TESTS.glob("test_*.py")):
        if f.name in CROSS_CUTTING or f.name in PENDING:
            continue
        assert _names_a_module(f.stem[len("test_"):], modules), \
            f"tests/{f.name} tests no top-level module of src/biodyn/: move it to tests/<subpackage>/ (or list it in " \
            f"CROSS_CUTTING of tests/test_layout.py with the behaviour it checks)"


def test_the_pending_list_names_top_level_files():
    """A file moved to its folder leaves PENDING (the list names only what is still to move)."""
    stale = sorted(name for name in PENDING if not (TESTS / name).is_file())
    assert not stale, f"tests/test_layout.py PENDING names {stale}, which are no longer top-level files: remove them"


def test_the_slow_list_of_conftest_names_existing_tests():
    files = {p.name: p for p in TESTS.rglob("test_*.py")}
    for name, tests in SLOW_ELSEWHERE.items():
        assert name in files, f"tests/_tiers.py SLOW_ELSEWHERE names {name}, which is no file of tests/: update it"
        text = files[name].read_text(encoding="utf-8")
        for t in tests - {"*"}:
            func = re.sub(r"\[.*\]$", "", t)
            assert re.search(rf"^def {func}\(", text, re.M), \
                f"tests/_tiers.py SLOW_ELSEWHERE names {t} in {name}, which has no such test: update it"


def test_names_a_module_rule():
    mods = {"c3d", "opensim_files", "cuadrado_reference"}
    assert _names_a_module("c3d", mods) and _names_a_module("opensim_files_missing_markers", mods)
    assert not _names_a_module("c3dx", mods) and not _names_a_module("fuzz", mods)


def test_test_files_named_in_the_sources_and_docs_exist():
    """A test path quoted in a docstring, the README or docs/ (``tests/models/test_calibration.py``) is a file."""
    root = TESTS.parent
    texts = [*SRC.rglob("*.py"), root / "README.md", *(root / "docs").rglob("*.md"), *(root / "examples").rglob("*.py")]
    quoted = {(p, m) for p in texts if p.is_file()
              for m in re.findall(r"tests/[A-Za-z0-9_/]+\.py", p.read_text(encoding="utf-8"))}
    assert len(quoted) >= 5
    stale = sorted(f"{p.relative_to(root)} quotes {m}" for p, m in quoted if not (root / m).is_file())
    assert not stale, f"{stale}: the test moved; quote its path under tests/ as it is now"
