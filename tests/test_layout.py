"""The import rule of the wings (DESIGN.md, issue 7), read from the source with ``ast``.

Each wing imports only the wings below it; small shared top-level modules (``errors``,
``data``, ``_signal``, ``_files``, ``_heap``) are open to every wing and import no wing; no
two modules import each other, directly or round a longer circle.
``torchtexture/__init__.py`` is the public facade and may import any wing.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = "torchtexture"
SRC = Path(__file__).resolve().parent.parent / PACKAGE

# wing -> wings it may import (besides itself and the shared modules)
ALLOWED: dict[str, frozenset[str]] = {
    "motion": frozenset(),
    "analysis": frozenset({"motion"}),
    "style": frozenset({"motion", "analysis"}),
    "physics": frozenset({"motion", "analysis"}),
    "crowd": frozenset({"motion", "analysis", "style", "physics"}),
    "cli": frozenset({"motion", "analysis", "style", "physics", "crowd"}),
}
SHARED = frozenset({"errors", "data", "_signal", "_files", "_heap"})
FACADE = "__init__"


def module_name(path: Path, root: Path = SRC) -> str:
    """``torchtexture/physics/checks.py`` -> ``torchtexture.physics.checks`` (a package's
    ``__init__.py`` is the package)."""
    parts = [root.name, *path.relative_to(root).with_suffix("").parts]
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports_of(source: str, name: str, is_package: bool, known: set[str]) -> set[str]:
    """Modules of ``known`` that the module ``name`` imports anywhere in ``source``
    (functions included), relative imports resolved; ``from pkg import sub`` counts as
    importing ``pkg.sub`` when that is a module."""
    package = name if is_package else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - (node.level - 1)]
                stem = ".".join(base + ([node.module] if node.module else []))
            else:
                stem = node.module or ""
            targets = [f"{stem}.{a.name}" if f"{stem}.{a.name}" in known else stem
                       for a in node.names]
        else:
            continue
        for t in targets:
            while t and t not in known:  # import a.b.c of a known a.b
                t = t.rpartition(".")[0]
            if t and t != name:
                found.add(t)
    return found


def import_graph(root: Path = SRC) -> dict[str, set[str]]:
    """Module -> the package's modules it imports, for every ``.py`` below ``root``."""
    files = {module_name(p, root): p for p in sorted(root.rglob("*.py"))}
    known = set(files)
    return {n: imports_of(p.read_text(), n, p.name == "__init__.py", known)
            for n, p in files.items()}


def wing_of(module: str) -> str:
    """``'motion'`` … ``'cli'`` for a module in a wing, ``'shared'`` for a shared top-level
    module, ``'facade'`` for the package itself; ``'?'`` for an undeclared top-level one."""
    parts = module.split(".")
    if len(parts) == 1:
        return "facade"
    if parts[1] in ALLOWED:
        return parts[1]
    return "shared" if len(parts) == 2 and parts[1] in SHARED else "?"


def rule_violations(graph: dict[str, set[str]]) -> list[str]:
    """Imports that break the wing rule, as ``'a imports b (wing x may not import wing y)'``."""
    out = []
    for mod, deps in sorted(graph.items()):
        w = wing_of(mod)
        if w == "?":
            out.append(f"{mod} is in no wing and not a declared shared module")
            continue
        for dep in sorted(deps):
            d = wing_of(dep)
            if w == "facade" or d == "shared" or d == w:
                continue
            if d == "facade" or w == "shared" or d not in ALLOWED.get(w, ()):
                out.append(f"{mod} imports {dep} (wing {w} may not import {d})")
    return out


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Import circles: strongly connected groups of two or more modules, or a module that
    imports itself (Tarjan's algorithm)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1 or v in graph.get(v, ()):
                out.append(sorted(group))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


# ------------------------------------------------------------------------- the tree
def test_the_package_keeps_the_wing_rule():
    graph = import_graph()
    assert "torchtexture.physics.checks" in graph and "torchtexture.cli.check" in graph
    assert rule_violations(graph) == []


def test_no_module_imports_another_that_imports_it_back():
    assert cycles(import_graph()) == []


def test_physics_never_reaches_style():
    graph = import_graph()
    physics = [m for m in graph if wing_of(m) == "physics"]
    assert physics and not any(wing_of(d) == "style" for m in physics for d in graph[m])


# -------------------------------------------------------- the rule can fail (fabricated)
def test_rule_flags_a_wing_reaching_up_or_sideways():
    graph = {
        "torchtexture.analysis.phases": {"torchtexture.physics.metrics"},  # reaching up
        "torchtexture.physics.check": {"torchtexture.style.model"},  # physics -> style
        "torchtexture.motion.bvh": {"torchtexture.analysis.phases", "torchtexture.errors"},
        "torchtexture.errors": {"torchtexture.motion.skeleton"},  # shared importing a wing
        "torchtexture.helpers": set(),  # undeclared top-level module
        "torchtexture.cli.check": {"torchtexture.style.model", "torchtexture.physics"},
        "torchtexture.crowd.scene": {"torchtexture.style.model", "torchtexture.physics"},
        "torchtexture": {"torchtexture.style.model"},
        "torchtexture.physics": {"torchtexture.physics.check"},
    }
    bad = rule_violations(graph)
    assert len(bad) == 5, bad
    assert any("analysis.phases imports torchtexture.physics.metrics" in b for b in bad)
    assert any("wing physics may not import style" in b for b in bad)
    assert any("wing motion may not import analysis" in b for b in bad)
    assert any("wing shared may not import motion" in b for b in bad)
    assert any("torchtexture.helpers is in no wing" in b for b in bad)


def test_cycles_are_found_direct_and_round_a_circle():
    assert cycles({"a": {"b"}, "b": {"a"}}) == [["a", "b"]]
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"a"}}) == [["a"]]
    assert cycles({"a": {"b"}, "b": set(), "c": {"b"}}) == []


@pytest.mark.parametrize("source, name, is_pkg, expected", [
    ("from . import metrics", "torchtexture.physics.checks", False,
     {"torchtexture.physics.metrics"}),
    ("from ..motion.skeleton import Skeleton", "torchtexture.physics.humanoid", False,
     {"torchtexture.motion.skeleton"}),
    ("from .checks import check", "torchtexture.physics", True, {"torchtexture.physics.checks"}),
    ("def f():\n    from ..style.model import StyleModel\n", "torchtexture.physics.checks",
     False, {"torchtexture.style.model"}),
    ("import torchtexture.style.model as m\nimport numpy", "torchtexture.analysis.stats", False,
     {"torchtexture.style.model"}),
    ("from torchtexture.physics import check", "torchtexture.cli.check", False,
     {"torchtexture.physics"}),
])
def test_imports_are_resolved(source, name, is_pkg, expected):
    known = {"torchtexture.physics", "torchtexture.physics.checks",
             "torchtexture.physics.metrics", "torchtexture.motion.skeleton",
             "torchtexture.style.model", "torchtexture.analysis.stats", "torchtexture.cli.check",
             "torchtexture.physics.humanoid"}
    assert imports_of(source, name, is_pkg, known) == expected


def test_a_bad_tree_on_disk_fails(tmp_path):
    root = tmp_path / PACKAGE
    for rel, text in {"__init__.py": "", "motion/__init__.py": "",
                      "motion/bvh.py": "from ..analysis.phases import find_feet\n",
                      "analysis/__init__.py": "",
                      "analysis/phases.py": "from ..motion import bvh\n"}.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(text)
    graph = import_graph(root)
    assert rule_violations(graph) == [
        "torchtexture.motion.bvh imports torchtexture.analysis.phases "
        "(wing motion may not import analysis)"]
    assert cycles(graph) == [["torchtexture.analysis.phases", "torchtexture.motion.bvh"]]
