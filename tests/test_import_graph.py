"""The import graph of ``src/biodyn`` between subpackages, read from the source (AST, nothing imported).

Nodes are the subpackages (``io``, ``dynamics``, ...) and the top-level modules (``cli``, ``config``, ...) of
biodyn; an edge ``a -> b`` is any ``import biodyn.b...`` / ``from biodyn.b... import`` / relative import resolving
into ``b`` from a file of ``a``, at module level or inside a function. Checked: no cycle between nodes (the
strongly connected components are all single nodes), and the leaves ``bench`` and ``reproduce`` never import each
other. The count of function-level biodyn imports is printed (``pytest -s``) and held by a ratchet.

Deprecation aliases: an old module path kept for user code sets ``__getattr__ = moved(__name__, {name:
"biodyn.new.module"})`` (:func:`biodyn._deprecation.moved`), which imports the new module by name only when an old
name is accessed. The graph reads every string ``"biodyn...."`` inside a ``moved(...)`` call as an edge with
``alias=True``: such edges are in the graph (and listed) but left out of the cycle check, because no biodyn module
depends on them — they exist for old user imports (``biodyn.models.build_18seg`` → ``biodyn.engines``) and go away
with the alias. Every other import, including ``moved``'s own ``from biodyn._deprecation import moved``, counts.
"""
from __future__ import annotations

import ast
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"

#: function-level imports of another biodyn node: 256 on main before issue 12 (292 counting the imports inside a
#: node), 251 after the lint helper's moves, 271 after the later merges; 203 measured after biodyn.errors,
#: biodyn.progress and biodyn.results (no biodyn import of their own, stdlib/numpy only) are imported at module level
#: everywhere; 204 with biodyn.results imported inside `biodyn inspect` again (it loads NumPy, and `import biodyn.cli`
#: must not, so that `main` can set OPENBLAS_NUM_THREADS first); 190 after the 2026-12-23 merges (the contact,
#: clinical and speed work moved imports to module level), 191 with `biodyn ocp-track`'s import of
#: biodyn.simulation.ocp inside the command (it loads Crocoddyl and Pinocchio; `biodyn --help` must not), 192 with
#: `biodyn predict`'s import of biodyn.simulation.predict (the same reason), 191 after the speed work moved one to
#: module level, 184 after the track, start-up and _id split work; 58 after the imports work moved to module level
#: those of the leaves (convert, bench, reproduce, synthetic, demo, simulation.engine_comparison, _walk_reference) and
#: those of library modules whose target every command loading the module loads anyway (same sys.modules at the end of
#: `biodyn id`/`run`/`track`/`inspect`). Left: cli.py's commands (`biodyn --help` loads no heavy module, `import
#: biodyn.cli` no NumPy), the branches and stages of `biodyn id`/`run`/`track` (pipeline/_id*.py, _stages.py,
#: _backends, _tracking's Pinocchio, and what they call in estimation, engines, models), bench.batch's Dask warm-up,
#: bench.id's Pinocchio (after OMP_WAIT_POLICY is set) and a deprecation shim. May only go down.
FUNCTION_LEVEL_RATCHET = 58


@dataclass(frozen=True)
class Edge:
    source: str
    target: str
    file: str
    line: int
    function_level: bool
    alias: bool = False  # a deprecation alias: a target named in a ``moved(...)`` call (see the module docstring)


def _nodes(package: Path) -> set[str]:
    out = {p.stem for p in package.glob("*.py") if p.name != "__init__.py"}
    out |= {p.name for p in package.iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    return out


def build_import_graph(src: Path, package: str = "biodyn") -> list[Edge]:
    """Every import of ``package`` modules in ``src/package`` as an edge between top-level nodes (self-edges dropped).

    The root ``__init__.py`` is the node ``"__init__"``, as is ``from package import name`` when ``name`` is no
    submodule.
    """
    root = src / package
    nodes = _nodes(root)
    edges: list[Edge] = []

    def node_of(dotted: str) -> str:
        parts = dotted.split(".")
        return parts[1] if len(parts) > 1 else "__init__"

    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(src).with_suffix("")
        parts = list(rel.parts)
        is_init = parts[-1] == "__init__"
        module_parts = parts[:-1] if is_init else parts
        source = module_parts[1] if len(module_parts) > 1 else "__init__"
        name = str(path.relative_to(root))

        def add(targets, node, function_level, alias=False):
            for t in targets:
                if t != source:
                    edges.append(Edge(source, t, name, node.lineno, function_level, alias))

        def is_moved_call(node) -> bool:
            f = node.func if isinstance(node, ast.Call) else None
            return (isinstance(f, ast.Name) and f.id == "moved") or (isinstance(f, ast.Attribute) and f.attr == "moved")

        def visit(tree, function_level):
            for child in ast.iter_child_nodes(tree):
                if skip_expressions and isinstance(child, ast.expr):
                    continue  # an expression holds no import statement (nor, in this file, a moved(...) call)
                inner = function_level or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
                if isinstance(child, ast.ImportFrom):
                    if child.level:
                        base = module_parts if is_init else module_parts[:-1]
                        base = base[: len(base) - (child.level - 1)]
                        dotted = ".".join(base + ([child.module] if child.module else []))
                    else:
                        dotted = child.module or ""
                    if dotted.split(".")[0] == package:
                        if dotted == package:
                            targets = [a.name if a.name in nodes else "__init__" for a in child.names]
                        else:
                            targets = [node_of(dotted)]
                        add(targets, child, inner)
                elif isinstance(child, ast.Import):
                    add([node_of(a.name) for a in child.names if a.name.split(".")[0] == package], child, inner)
                elif is_moved_call(child):
                    named = {c.value for c in ast.walk(child) if isinstance(c, ast.Constant) and isinstance(c.value, str)
                             and c.value.split(".")[0] == package and "." in c.value}
                    add(sorted({node_of(d) for d in named}), child, inner, alias=True)
                visit(child, inner)

        text = path.read_text(encoding="utf-8")
        skip_expressions = "moved" not in text  # only a moved(...) call makes an edge inside an expression
        visit(ast.parse(text, filename=str(path)), False)
    return edges


def strongly_connected_components(edges: list[Edge]) -> list[list[str]]:
    """Tarjan's algorithm on the node graph; components with more than one node, each sorted."""
    graph: dict[str, set[str]] = defaultdict(set)
    for e in edges:
        graph[e.source].add(e.target)
        graph.setdefault(e.target, set())
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(out)


def _describe(edges: list[Edge], component: list[str]) -> str:
    """The component, then the edges of its two-node cycles (``a -> b`` and ``b -> a``) with file:line."""
    inside = [e for e in edges if e.source in component and e.target in component]
    pairs = {(e.source, e.target) for e in inside}
    mutual = [e for e in inside if (e.target, e.source) in pairs]
    lines = [f"  {e.source} -> {e.target}  {e.file}:{e.line}{' (in a function)' if e.function_level else ''}"
             for e in sorted(mutual, key=lambda e: (min(e.source, e.target), e.source, e.file, e.line))]
    rest = len(inside) - len(mutual)
    return (f"cycle through {', '.join(component)}; two-node cycles:\n" + "\n".join(lines)
            + (f"\n  ... and {rest} more imports inside the component" if rest else ""))


# --- the checker itself, on a package written here ------------------------------------------------------------


def _write(root: Path, files: dict[str, str]) -> None:
    for rel, text in files.items():
        p = root / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)


def test_checker_finds_module_function_and_relative_imports(tmp_path):
    _write(tmp_path, {
        "pkg/__init__.py": "from pkg.a import x\n",
        "pkg/a/__init__.py": "x = 1\n",
        "pkg/a/m.py": "from ..b import y\n",                       # relative, module level: a -> b
        "pkg/b.py": "def f():\n    from pkg.c.deep import z\n",   # function level: b -> c
        "pkg/c/__init__.py": "",
        "pkg/c/deep.py": "import pkg.a.m\nfrom . import other\n",  # c -> a; the relative one stays in c
        "pkg/c/other.py": "from pkg import b\n",                     # c -> b (a submodule named in the root)
    })
    edges = {(e.source, e.target, e.function_level) for e in build_import_graph(tmp_path, "pkg")}
    assert edges == {("__init__", "a", False), ("a", "b", False), ("b", "c", True), ("c", "a", False),
                     ("c", "b", False)}
    assert strongly_connected_components(build_import_graph(tmp_path, "pkg")) == [["a", "b", "c"]]


def test_checker_reads_deprecation_aliases_as_alias_edges(tmp_path):
    _write(tmp_path, {
        "pkg/__init__.py": "",
        "pkg/_deprecation.py": "def moved(old, names):\n    pass\n",
        "pkg/a.py": "from pkg.b import y\n",
        "pkg/b.py": ("from pkg._deprecation import moved\ny = 1\n"
                     "__getattr__ = moved(__name__, {n: 'pkg.a' for n in ('x',)})\n"),
    })
    edges = build_import_graph(tmp_path, "pkg")
    assert {(e.source, e.target, e.alias) for e in edges} == {("a", "b", False), ("b", "_deprecation", False),
                                                               ("b", "a", True)}
    assert strongly_connected_components(edges) == [["a", "b"]]  # the alias is an edge of the graph
    assert strongly_connected_components([e for e in edges if not e.alias]) == []


def test_checker_passes_an_acyclic_package(tmp_path):
    _write(tmp_path, {"pkg/__init__.py": "", "pkg/a.py": "from pkg.b import y\n", "pkg/b.py": "y = 2\n"})
    assert strongly_connected_components(build_import_graph(tmp_path, "pkg")) == []


# --- biodyn ---------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def biodyn_edges() -> list[Edge]:
    """The import graph of src/biodyn, read once for the three checks below."""
    return build_import_graph(SRC)


def test_no_import_cycle_between_subpackages(biodyn_edges):
    all_edges = biodyn_edges
    assert {e.source for e in all_edges} >= {"io", "dynamics", "cli"}  # the graph was read
    aliases = {(e.source, e.target) for e in all_edges if e.alias}
    assert ("models", "engines") in aliases  # the deprecation aliases were read (biodyn.models.build_18seg, ...)
    print("\ndeprecation-alias edges (not checked for cycles): " + ", ".join(f"{a} -> {b}" for a, b in sorted(aliases)))
    edges = [e for e in all_edges if not e.alias]
    cycles = strongly_connected_components(edges)
    assert not cycles, "import cycles in src/biodyn:\n" + "\n".join(_describe(edges, c) for c in cycles)


def test_bench_and_reproduce_do_not_import_each_other(biodyn_edges):
    edges = [e for e in biodyn_edges if {e.source, e.target} == {"bench", "reproduce"}]
    assert not edges, "bench and reproduce are leaves:\n" + "\n".join(
        f"  {e.source} -> {e.target}  {e.file}:{e.line}" for e in edges)


def test_function_level_biodyn_imports_do_not_grow(biodyn_edges):
    edges = biodyn_edges
    n = sum(e.function_level for e in edges)
    by_file: dict[str, int] = defaultdict(int)
    for e in edges:
        by_file[e.file] += e.function_level
    top = ", ".join(f"{f} {k}" for f, k in sorted(by_file.items(), key=lambda kv: -kv[1])[:8] if k)
    print(f"\nfunction-level biodyn imports between subpackages: {n} (largest: {top})")
    assert n <= FUNCTION_LEVEL_RATCHET, (
        f"{n} function-level imports of other biodyn subpackages, more than the {FUNCTION_LEVEL_RATCHET} of the "
        "ratchet: import at module level (function level only for modules that load OpenSim, matplotlib or Dask)")
