"""The dependency rule of docs/DESIGN.md, read from the source: imports run one way."""

from __future__ import annotations

import ast
import functools
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "p2ag"
ROBOT_AGNOSTIC = ("harvest", "decision", "mapping")
ABOVE_THEM = ("p2ag.sim", "p2ag.evaluation", "p2ag.batch", "p2ag.cli", "p2ag.commands")

# The layers of docs/DESIGN.md, bottom first: a module imports only from its own group or from lower
# layers; within a layer, only the pairs in SIDEWAYS.
LAYERS: list[tuple[str, ...]] = [
    ("p2ag.errors", "p2ag.choices"),
    ("p2ag.types", "p2ag.jsontypes", "p2ag.extras", "p2ag.models", "p2ag.colour"),
    ("p2ag", "p2ag.geometry", "p2ag.metrics"),
    ("p2ag.io", "p2ag.synthetic"),
    ("p2ag.segmentation", "p2ag.classification"),  # the stages
    ("p2ag.pipeline", "p2ag.mapping", "p2ag.decision"),
    ("p2ag.harvest", "p2ag.stream"),  # stream: p2ag run on a live or played-back camera, above the pipeline
    ("p2ag.sim", "p2ag.batch", "p2ag.evaluation"),
    ("p2ag.commands",),  # what the CLI orchestrates: one module per command
    ("p2ag.cli",),
]
SIDEWAYS = {("p2ag.evaluation", "p2ag.sim")}  # evaluation scores simulated trials; sim never imports evaluation
# every package below sim/batch/evaluation: none of them may import evaluation
BELOW_EVALUATION = tuple(g for layer in LAYERS[:LAYERS.index(("p2ag.sim", "p2ag.batch", "p2ag.evaluation"))] for g in layer)


def group(module: str) -> str:
    """The layer group of a module: ``p2ag.io.rosbag`` -> ``p2ag.io``; ``p2ag`` itself is ``p2ag``."""
    return ".".join(module.split(".")[:2])


def rank(g: str) -> int:
    return next(i for i, layer in enumerate(LAYERS) if g in layer)


def module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING")


def imports_of(path: Path, me: str | None = None, type_checking: bool = True) -> set[str]:
    """Every p2ag module this file imports, anywhere in it (function bodies too, and under
    ``if TYPE_CHECKING:``, which is a dependency all the same; ``type_checking=False`` leaves those out)."""
    tree = ast.parse(path.read_text(), str(path))
    me = me or module_name(path)
    package = me if path.name == "__init__.py" else me.rsplit(".", 1)[0]
    found: set[str] = set()

    def visit(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _is_type_checking(child) and not type_checking:
                for sub in child.orelse:
                    visit(sub)
                continue
            if isinstance(child, ast.Import):
                found.update(a.name for a in child.names if a.name.startswith("p2ag"))
            elif isinstance(child, ast.ImportFrom):
                if child.level:
                    base = package.split(".")
                    base = base[: len(base) - (child.level - 1)]
                    mod = ".".join(base + ([child.module] if child.module else []))
                else:
                    mod = child.module or ""
                if mod.startswith("p2ag"):
                    found.add(mod)
                    found.update(f"{mod}.{a.name}" for a in child.names)
            visit(child)

    visit(tree)
    return found


@functools.lru_cache(maxsize=1)
def graph() -> dict[str, set[str]]:
    files = {module_name(p): p for p in SRC.rglob("*.py")}
    g = {}
    for name, path in files.items():
        g[name] = {m for m in imports_of(path) if m in files and m != name}
    return g


def test_robot_agnostic_layers_do_not_import_the_simulator_or_evaluation():
    g = graph()
    bad = {m: sorted(d for d in deps if d.startswith(ABOVE_THEM)) for m, deps in g.items()
           if m.split(".")[1:2] and m.split(".")[1] in ROBOT_AGNOSTIC}
    bad = {m: d for m, d in bad.items() if d}
    assert not bad, f"these modules reach up: {bad}"


def test_the_simulator_does_not_import_evaluation():
    g = graph()
    bad = {m: sorted(d for d in deps if d.startswith("p2ag.evaluation")) for m, deps in g.items() if m.startswith("p2ag.sim")}
    assert not {m: d for m, d in bad.items() if d}


def test_no_import_cycle():
    g = graph()
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    cycles: list[list[str]] = []
    counter = [0]

    def strong(v: str) -> None:  # Tarjan
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in g[v]:
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in sorted(g):
        if v not in index:
            strong(v)
    assert not cycles, f"import cycles: {cycles}"


def test_the_reader_sees_function_local_relative_and_type_checking_imports(tmp_path):
    f = tmp_path / "mod.py"
    f.write_text("import typing\nfrom typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from p2ag.evaluation import harvest\n"
                 "if typing.TYPE_CHECKING:\n    import p2ag.sim.ik\n"
                 "def f():\n    from p2ag.sim.scene import SimWorld\n    from .policy import MapPolicy\n")
    found = imports_of(f, me="p2ag.harvest.mod")
    assert {"p2ag.sim.scene", "p2ag.harvest.policy", "p2ag.evaluation", "p2ag.sim.ik"} <= found
    assert not any(m.startswith("p2ag.evaluation") for m in imports_of(f, me="p2ag.harvest.mod", type_checking=False))


def test_every_module_has_a_layer():
    assert not [m for m in graph() if not any(group(m) in layer for layer in LAYERS)]


def test_imports_run_one_way_down_the_layers():
    bad = []
    for m, deps in graph().items():
        for d in deps:
            a, b = group(m), group(d)
            if a != b and (rank(b) > rank(a) or (rank(b) == rank(a) and (a, b) not in SIDEWAYS)):
                bad.append(f"{m} -> {d}")
    assert not bad, f"imports that go up or sideways: {sorted(bad)}"


def test_no_stage_imports_evaluation():
    g = graph()
    bad = sorted(f"{m} -> {d}" for m, deps in g.items() if group(m) in BELOW_EVALUATION for d in deps
                 if d.startswith("p2ag.evaluation"))
    assert not bad, f"below evaluation, these import it: {bad}"


def test_the_layer_check_can_fail(monkeypatch):
    """A planted upward import (a stage that imports evaluation, as yolact's training once did) is caught."""
    real = graph()
    planted = {**real, "p2ag.segmentation.yolact.train": real["p2ag.segmentation.yolact.train"] | {"p2ag.evaluation.segmentation_eval"}}
    monkeypatch.setattr(sys.modules[__name__], "graph", lambda: planted)
    with pytest.raises(AssertionError):
        test_no_stage_imports_evaluation()
    with pytest.raises(AssertionError):
        test_imports_run_one_way_down_the_layers()


# ----------------------------------------------------------------------------- one home for each setting
def _literal_tuples(path: Path) -> list[tuple[str, ...]]:
    """Every tuple or list literal of two or more strings in a file."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, (ast.Tuple, ast.List)) and len(node.elts) >= 2 and all(
                isinstance(e, ast.Constant) and isinstance(e.value, str) for e in node.elts):
            out.append(tuple(e.value for e in node.elts))
    return out


def test_every_choice_list_is_defined_once():
    """The choice lists (ripeness labels, depth modes, perceptions, segmenters, viewpoint sources, engines)
    are spelled out in p2ag.choices only; everything else imports them."""
    from p2ag import choices

    lists = {name: tuple(v) for name, v in vars(choices).items() if name.isupper() and isinstance(v, tuple)}
    assert len(lists) >= 8
    found = []
    for path in SRC.rglob("*.py"):
        if path.name == "choices.py" and path.parent == SRC:
            continue
        for t in _literal_tuples(path):
            for name, choice in lists.items():
                if set(t) == set(choice):
                    found.append(f"{path.relative_to(SRC)}: {t} spells out choices.{name}")
    assert not found, "\n".join(found)


def test_mujoco_gl_is_set_in_one_place():
    """MuJoCo's OpenGL back end is chosen in p2ag.sim.gl only (before mujoco is imported)."""
    setters = []
    for path in SRC.rglob("*.py"):
        text = path.read_text()
        for node in ast.walk(ast.parse(text, str(path))):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else (
                [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            if any(n == "mujoco" or n.startswith("mujoco.") for n in names) and path.relative_to(SRC).as_posix() != "sim/gl.py":
                setters.append(f"{path.relative_to(SRC)} imports mujoco itself")
        if 'environ.setdefault("MUJOCO_GL"' in text or "environ['MUJOCO_GL']" in text or 'environ["MUJOCO_GL"] =' in text:
            setters.append(str(path.relative_to(SRC)))
    assert setters == ["sim/gl.py"]


#: modules below the command layer that are allowed a flag in a string: their own ``python -m`` command
#: lines (argparse), and the pick model card, which quotes the command that trained the model
OWN_COMMAND_LINES = {"segmentation/yolact/export.py", "segmentation/yolact/quantize.py", "decision/train.py"}


def test_domain_packages_name_no_flag():
    """Only p2ag.cli and p2ag.commands spell command-line flags: a domain error names the parameter at
    fault (InputError ``option`` / ``mentions``), and the CLI spells it as the flag."""
    import re

    flag_re = re.compile(r"(?<![\w-])--[a-z][a-z0-9-]+")
    found = []
    for path in sorted(SRC.rglob("*.py")):
        rel = path.relative_to(SRC).as_posix()
        if rel == "cli.py" or rel.startswith("commands/") or rel in OWN_COMMAND_LINES:
            continue
        tree = ast.parse(path.read_text(), str(path))
        docstrings = {id(n.value) for n in ast.walk(tree) if isinstance(n, ast.Expr) and isinstance(n.value, ast.Constant)}
        for node in ast.walk(tree):
            if (isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docstrings
                    and flag_re.search(node.value)):
                found.append(f"{rel}:{node.lineno}: {flag_re.findall(node.value)}")
    assert not found, "\n".join(found)


def test_the_cli_spells_a_domain_parameter_as_its_flag():
    from p2ag.cli import flag
    from p2ag.errors import InputError

    exc = InputError("must be at least 1, got 0", option="max_views")
    assert str(exc) == "`max_views` must be at least 1, got 0"
    assert exc.render(flag) == "--max-views must be at least 1, got 0"
    exc = InputError("already exists; pass `overwrite`", "out/x", mentions=("overwrite",))
    assert exc.render(flag) == "out/x: already exists; pass --overwrite"
    assert InputError("no pairs", option="max_dt_s").render(flag) == "--max-dt no pairs"
