"""The modules of ``biodyn id`` (``src/biodyn/pipeline/_id*.py``) import each other one way, in the data flow's order.

Read from the source (AST, nothing imported): every import of another ``_id`` module, at module level or inside a
function, names one earlier in :data:`ORDER`; an import under ``if TYPE_CHECKING:`` (annotations only: the stages
name :class:`~biodyn.pipeline.LoadedModel`, whose kinds reach them through ``lm.ops``) is left out.
"""
from __future__ import annotations

import ast
from pathlib import Path

PIPELINE = Path(__file__).resolve().parents[2] / "src" / "biodyn" / "pipeline"

#: read → subject → kinematics → dynamics → write, the set-up, the model kinds (each stage's per-kind part), the command
ORDER = ("_id_read", "_id_subject", "_id_kinematics", "_id_dynamics", "_id_write", "_id_setup", "_id_models", "_id")


def _runtime_id_imports(path: Path) -> list[tuple[str, int]]:
    """``(module, line)`` of each import of a ``biodyn.pipeline._id*`` module in ``path``, outside TYPE_CHECKING."""
    out: list[tuple[str, int]] = []

    def visit(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and isinstance(child.test, ast.Name) and child.test.id == "TYPE_CHECKING":
                for orelse in child.orelse:
                    visit(orelse)
                continue
            if isinstance(child, ast.ImportFrom) and (child.module or "").startswith("biodyn.pipeline._id"):
                out.append((child.module.rsplit(".", 1)[1], child.lineno))
            elif isinstance(child, ast.Import):
                out.extend((a.name.rsplit(".", 1)[1], child.lineno) for a in child.names
                           if a.name.startswith("biodyn.pipeline._id"))
            visit(child)

    visit(ast.parse(path.read_text(encoding="utf-8")))
    return out


def test_the_id_modules_are_the_ones_of_the_order():
    assert {p.stem for p in PIPELINE.glob("_id*.py")} == set(ORDER)


def test_each_id_module_imports_only_the_ones_before_it():
    for i, name in enumerate(ORDER):
        for target, line in _runtime_id_imports(PIPELINE / f"{name}.py"):
            assert target in ORDER[:i], (f"src/biodyn/pipeline/{name}.py:{line} imports {target}, which is not before "
                                         f"it in {ORDER}: move the code, or import it for annotations only "
                                         "(if TYPE_CHECKING)")


def test_the_checker_sees_imports_at_module_and_function_level_and_skips_type_checking(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("from typing import TYPE_CHECKING\nfrom biodyn.pipeline._id_read import x\n"
                 "if TYPE_CHECKING:\n    from biodyn.pipeline._id_models import LoadedModel\n"
                 "def g():\n    import biodyn.pipeline._id_write\n")
    assert _runtime_id_imports(f) == [("_id_read", 2), ("_id_write", 6)]
