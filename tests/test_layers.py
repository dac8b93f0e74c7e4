"""The architecture's rules, checked on every import statement of the package (README, Development).

1. Lower layers never import higher ones: every ``import``/``from ... import`` of a glso module counts,
   at module level, under ``TYPE_CHECKING`` or inside a function. A module's layer is its
   subpackage's; there are no exceptions.
2. No two modules import each other, directly or through others (no import cycles).
3. Outside ``glso.cli`` (whose commands import what they run), a module imports at module level. An
   import inside a function is allowed only of a module that is slow to load or not everywhere
   available (``LAZY``), or of a glso module that loads one at import, and it says why in a comment
   on its line or the line above.

The method registry's ``importlib`` loading of the built-in methods by name (``glso.search.base``)
and the package's lazily loaded public names (``glso/__init__.py``) are not statements and are not
seen.
"""

from __future__ import annotations

import ast
import typing
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import glso

PACKAGE = Path(glso.__file__).parent

#: Lowest first; a module may import its own layer and those below it.
LAYERS = [
    "glso.errors",
    "glso.plugins",
    "glso.limits",
    "glso.output",
    "glso.gymnasium_registration",
    "glso.grammar",
    "glso.design",
    "glso.sim",
    "glso.control",
    "glso.view",
    "glso.data",
    "glso.model",
    "glso.exec",
    "glso.records",
    "glso.search",
    "glso.study",
    "glso.report",
    "glso.cli",
    "glso.__main__",
]

#: Modules that may be imported inside a function: slow to load (seconds: torch and what builds on
#: it, scipy, matplotlib, imageio's video writer), or not available everywhere (an OpenGL context,
#: POSIX file locks).
LAZY = (
    "torch", "botorch", "gpytorch", "scipy", "matplotlib", "imageio", "mujoco.rendering", "fcntl",
    # optional extras (glso[ray], glso[gpu], glso[view]) and the browser viewer
    "ray", "jax", "warp", "mujoco_warp", "mujoco.mjx", "mujoco.studio", "gymnasium",
    "numba",  # the compiled walk (glso.grammar.walk_jit), collections only
)  # fmt: skip


def layer(module: str) -> int:
    """The index in LAYERS of the longest entry that ``module`` is or lies in."""
    best, depth = -1, -1
    for i, name in enumerate(LAYERS):
        if (module == name or module.startswith(name + ".")) and name.count(".") > depth:
            best, depth = i, name.count(".")
    return best


def module_name(path: Path) -> str:
    parts = ["glso", *path.relative_to(PACKAGE).with_suffix("").parts]
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


@dataclass(frozen=True)
class Import:
    line: int
    target: str  # a module, or a module's name (``from glso.x import y`` gives ``glso.x.y``)
    where: str  # "module", "typing" (under TYPE_CHECKING) or "function"
    comment: bool = False  # a comment ends its line or stands on the line above


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _targets(node: ast.Import | ast.ImportFrom, package: list[str]) -> list[str]:
    if isinstance(node, ast.Import):
        return [a.name for a in node.names]
    if node.level:
        base = package[: len(package) - node.level + 1]
        module = ".".join(base + ([node.module] if node.module else []))
    else:
        module = node.module or ""
    if module.split(".")[0] != "glso":
        return [module]
    return [f"{module}.{a.name}" for a in node.names]  # each name, as it may be a module of the package


def all_imports(source: str, name: str, is_package: bool = False) -> list[Import]:
    """Every import statement of module ``name``'s ``source``, relative imports resolved."""
    package = name.split(".") if is_package else name.split(".")[:-1]
    lines = source.splitlines()

    def commented(line: int) -> bool:
        here = lines[line - 1]
        above = lines[line - 2].strip() if line > 1 else ""
        return "#" in here or above.startswith("#")

    found: list[Import] = []

    def visit(node: ast.AST, where: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.Import | ast.ImportFrom):
                found.extend(
                    Import(child.lineno, t, where, commented(child.lineno)) for t in _targets(child, package)
                )
            elif isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda):
                visit(child, "function")
            elif isinstance(child, ast.If) and _is_type_checking(child) and where == "module":
                for stmt in child.body:
                    visit(ast.Module(body=[stmt], type_ignores=[]), "typing")
                for stmt in child.orelse:
                    visit(ast.Module(body=[stmt], type_ignores=[]), "module")
            else:
                visit(child, where)

    visit(ast.parse(source), "module")
    return found


def imports(source: str, name: str, is_package: bool = False) -> list[tuple[int, str]]:
    """(line, target) for every glso module or name that ``source`` imports, wherever it stands."""
    return [(i.line, i.target) for i in all_imports(source, name, is_package) if i.target.startswith("glso.")]


def upward(source: str, name: str, is_package: bool = False) -> list[tuple[int, str]]:
    """The imports of ``source`` (module ``name``) that reach a higher layer than its own."""
    return [(line, t) for line, t in imports(source, name, is_package) if layer(t) > layer(name)]


@cache
def sources() -> dict[str, tuple[str, bool, Path]]:
    """Module name -> (source, is a package, path), for every module of glso."""
    return {
        module_name(p): (p.read_text(), p.name == "__init__.py", p) for p in sorted(PACKAGE.rglob("*.py"))
    }


def resolve(target: str) -> str | None:
    """The glso module that an import target names (``glso.x.y``: module y, or module x's name y)."""
    modules = sources()
    while target and target not in modules:
        target = target.rpartition(".")[0]
    return target or None


def loaded(target: str) -> list[str]:
    """The modules that importing ``target`` loads first: its packages, then the module."""
    parts = target.split(".")
    return [".".join(parts[: i + 1]) for i in range(1, len(parts))]


def graph(kinds: tuple[str, ...]) -> dict[str, set[str]]:
    """Module -> the glso modules that its imports of the given kinds load."""
    edges: dict[str, set[str]] = {}
    for name, (source, is_package, _) in sources().items():
        targets = set()
        for i in all_imports(source, name, is_package):
            module = resolve(i.target) if i.where in kinds and i.target.startswith("glso.") else None
            if module is not None:
                targets.update(m for m in loaded(module) if m != name and not name.startswith(m + "."))
        edges[name] = targets
    return edges


@cache
def heavy() -> dict[str, str]:
    """The glso modules that load a ``LAZY`` module when they are imported -> that module."""
    edges = graph(("module",))
    direct = {}
    for name, (source, is_package, _) in sources().items():
        for i in all_imports(source, name, is_package):
            if i.where == "module" and lazy_module(i.target):
                direct[name] = i.target
    found = dict(direct)
    changed = True
    while changed:
        changed = False
        for name, targets in edges.items():
            if name not in found:
                for t in targets:
                    if t in found:
                        found[name], changed = found[t], True
                        break
    return found


def lazy_module(target: str) -> bool:
    return any(target == m or target.startswith(m + ".") for m in LAZY)


def cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The import cycles of ``edges``: for each module on one, the shortest way back to it."""
    found = []
    for start in sorted(edges):
        paths, seen = [[start]], {start}
        while paths and not any(p[-1] == start and len(p) > 1 for p in paths):
            paths = [
                [*p, t]
                for p in paths
                for t in sorted(edges.get(p[-1], ()))
                if t == start or (t not in seen and not seen.add(t))
            ]
        loop = next((p for p in paths if p[-1] == start and len(p) > 1), None)
        if loop is not None and sorted(loop[:-1]) not in [sorted(c[:-1]) for c in found]:
            found.append(loop)
    return found


def test_every_module_has_a_layer():
    unplaced = [name for name in sources() if layer(name) < 0]
    assert unplaced == ["glso"]  # the package itself: the lazily loaded public names, above them all


def test_no_module_imports_a_higher_layer():
    found = []
    for name, (source, is_package, path) in sources().items():
        if name != "glso":
            for line, target in upward(source, name, is_package):
                found.append(f"{path.relative_to(PACKAGE)}:{line}: {name} imports {target}")
    assert found == []


def test_no_import_cycles():
    # runtime imports only: a ``TYPE_CHECKING`` import is for types (and is how a type crosses back)
    assert [" -> ".join(c) for c in cycles(graph(("module", "function")))] == []


def test_imports_inside_functions_are_of_slow_or_optional_modules_and_say_why():
    found = []
    for name, (source, is_package, path) in sources().items():
        if layer(name) >= layer("glso.cli"):
            continue
        for i in all_imports(source, name, is_package):
            if i.where != "function":
                continue
            module = resolve(i.target) if i.target.startswith("glso.") else None
            if not (lazy_module(i.target) or (module is not None and module in heavy())):
                found.append(f"{path.relative_to(PACKAGE)}:{i.line}: {i.target} belongs at module level")
            elif not i.comment:
                found.append(f"{path.relative_to(PACKAGE)}:{i.line}: {i.target}: say why it is imported here")
    assert found == []


def test_the_package_imports_stay_light():
    """What most commands import loads no ``LAZY`` module (torch alone takes seconds)."""
    light = ["glso.records.store", "glso.search", "glso.search.runner", "glso.study", "glso.control.evaluate"]
    assert {m: heavy()[m] for m in light if m in heavy()} == {}


def test_the_seams_name_their_types():
    """The store's records and the runner's store, decoder and grammar are typed, not ``Any``."""
    from glso.grammar.grammar import Grammar
    from glso.records.record import Record
    from glso.records.store import Store
    from glso.search.base import LatentDecoder
    from glso.search.runner import Runner, RunResult

    assert typing.get_type_hints(Store.records)["return"] == list[Record]
    hints = typing.get_type_hints(Runner.__init__)
    assert hints["store"] == Store | None
    assert hints["decoder"] == LatentDecoder | None
    assert hints["grammar"] == Grammar | None
    assert typing.Any not in typing.get_type_hints(RunResult).values()


def test_the_checks_can_fail():
    """Absolute, relative, typing-only and lazy imports of a higher layer are reported; a cycle, an
    unexplained import inside a function and one of a light module are found."""
    source = "from glso.design import robot\nfrom ..search import runner\n\n"
    source += "def f():\n    import glso.report.report\n"
    assert upward(source, "glso.sim.terrain") == [(2, "glso.search.runner"), (5, "glso.report.report")]
    typing_only = "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from glso.study import plan\n"
    assert upward(typing_only, "glso.search.runner") == [(3, "glso.study.plan")]
    assert [i.where for i in all_imports(typing_only, "glso.search.runner")] == ["module", "typing"]
    assert upward("from .model import x\n", "glso.sim", is_package=True) == []
    assert upward("from ..study import plan\n", "glso.search.runner") == [(1, "glso.study.plan")]
    # a module imported from its package, by name
    assert upward("from .. import study\n", "glso.search.runner") == [(1, "glso.study")]
    assert upward("from glso import cli\n", "glso.sim.terrain") == [(1, "glso.cli")]
    assert upward("from glso.records import store\n", "glso.search.runner") == []  # the store: below
    assert layer("glso.records.record") < layer("glso.search.base") < layer("glso.study.archive")
    assert layer("glso.report.report") > layer("glso.study.execute") > layer("glso.records.store")
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c", "a"]]
    assert cycles({"a": {"b"}, "b": set()}) == []
    lazy = "def f():\n    import torch\n\n\ndef g():\n    import torch  # slow\n    import json  # cheap\n"
    found = [(i.target, i.comment) for i in all_imports(lazy, "glso.sim.x") if i.where == "function"]
    assert found == [("torch", False), ("torch", True), ("json", True)]
    assert lazy_module("torch.nn") and lazy_module("scipy.optimize") and not lazy_module("json")
    assert heavy()["glso.model.checkpoint"] == "torch"  # loads torch when imported
