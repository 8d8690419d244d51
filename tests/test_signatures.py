"""Typed seams: no ``Any`` in the public signatures of pipeline, harvest, batch and io.

Read from the source (no imports, so optional packages need not be installed): every public
function, every public method of a public class (``__init__`` included) and every annotated field
of a public class (a dataclass's fields are its constructor's signature).
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "p2ag"
CHECKED = [SRC / "pipeline.py", *sorted((SRC / "harvest").rglob("*.py")), *sorted((SRC / "batch").rglob("*.py")),
           *sorted((SRC / "io").rglob("*.py"))]
ANY = re.compile(r"\bAny\b")


def _public(name: str) -> bool:
    return not name.startswith("_") or (name.startswith("__") and name.endswith("__"))


def _function_annotations(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> list[tuple[str, str]]:
    a = fn.args
    out = [(arg.arg, ast.unparse(arg.annotation)) for arg in (*a.posonlyargs, *a.args, *a.kwonlyargs) if arg.annotation is not None]
    for arg in (a.vararg, a.kwarg):
        if arg is not None and arg.annotation is not None:
            out.append((arg.arg, ast.unparse(arg.annotation)))
    if fn.returns is not None:
        out.append(("return", ast.unparse(fn.returns)))
    return out


def any_in_public_signatures(path: Path, label: str | None = None) -> list[str]:
    """``LABEL:LINE name(arg: annotation)`` for every public annotation of ``path`` that holds ``Any``."""
    tree = ast.parse(path.read_text(), str(path))
    label = label or str(path.relative_to(SRC.parent))
    found = []

    def check(where: str, lineno: int, pairs: list[tuple[str, str]]) -> None:
        found.extend(f"{label}:{lineno} {where}({arg}: {ann})" for arg, ann in pairs if ANY.search(ann))

    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and _public(node.name):
            check(node.name, node.lineno, _function_annotations(node))
        elif isinstance(node, ast.ClassDef) and not node.name.startswith("_"):
            for item in node.body:
                if isinstance(item, (ast.FunctionDef, ast.AsyncFunctionDef)) and _public(item.name):
                    check(f"{node.name}.{item.name}", item.lineno, _function_annotations(item))
                elif isinstance(item, ast.AnnAssign) and isinstance(item.target, ast.Name) and not item.target.id.startswith("_"):
                    ann = ast.unparse(item.annotation)
                    if ANY.search(ann):
                        found.append(f"{label}:{item.lineno} {node.name}.{item.target.id}: {ann}")
    return found


def test_no_any_in_the_public_signatures_of_pipeline_harvest_batch_and_io():
    found = [f for path in CHECKED for f in any_in_public_signatures(path)]
    assert not found, f"{len(found)} Any in public signatures:\n" + "\n".join(found)


def test_the_check_sees_functions_methods_and_fields(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("from typing import Any\n"
                 "def f(x: Any) -> int: ...\n"
                 "def _private(x: Any): ...\n"
                 "class C:\n    y: dict[str, Any]\n    def m(self, *a: Any) -> None: ...\n    def __init__(self, z: Any): ...\n"
                 "    def _p(self, z: Any): ...\n"
                 "class _D:\n    def m(self, x: Any): ...\n"
                 "def g(x: AnyStr) -> 'Any': ...\n")
    found = [line.split(" ", 1)[1] for line in any_in_public_signatures(f, "m.py")]
    assert found == ["f(x: Any)", "C.y: dict[str, Any]", "C.m(a: Any)", "C.__init__(z: Any)", "g(return: 'Any')"]
