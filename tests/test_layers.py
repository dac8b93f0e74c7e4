"""The architecture's one rule, checked: lower layers never import higher ones (README, Development).

Every ``import``/``from ... import`` statement of a glso module counts, at module level or inside a
function (the lazy ones too); the method registry's ``importlib`` loading of the built-in methods by
name (``glso.search.base``) is not a statement and is not seen. A module's layer is its subpackage's,
except for the two modules that the search and the results store share: ``glso.search.base`` (the
searcher interface and ``Record``) sits below the store, and ``glso.results.store`` below the runner
that writes to it.
"""

from __future__ import annotations

import ast
from pathlib import Path

import glso

PACKAGE = Path(glso.__file__).parent

#: Lowest first; a module may import its own layer and those below it.
LAYERS = [
    "glso.errors",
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
    "glso.search.base",
    "glso.results.store",
    "glso.search",
    "glso.study",
    "glso.results",
    "glso.cli",
    "glso.__main__",
]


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


def imports(source: str, name: str, is_package: bool = False) -> list[tuple[int, str]]:
    """(line, module) for every glso module that module ``name``'s ``source`` imports, relative
    imports resolved."""
    package = name.split(".") if is_package else name.split(".")[:-1]
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names if a.name.split(".")[0] == "glso"]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] == "glso":  # each name, as it may be a module of the package
                found += [(node.lineno, f"{target}.{a.name}") for a in node.names]
    return found


def upward(source: str, name: str, is_package: bool = False) -> list[tuple[int, str]]:
    """The imports of ``source`` (module ``name``) that reach a higher layer than its own."""
    return [(line, t) for line, t in imports(source, name, is_package) if layer(t) > layer(name)]


def test_every_module_has_a_layer():
    unplaced = [module_name(p) for p in PACKAGE.rglob("*.py") if layer(module_name(p)) < 0]
    assert unplaced == ["glso"]  # the package itself: the lazily loaded public names, above them all


def test_no_module_imports_a_higher_layer():
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        name = module_name(path)
        if name != "glso":
            for line, target in upward(path.read_text(), name, path.name == "__init__.py"):
                found.append(f"{path.relative_to(PACKAGE)}:{line}: {name} imports {target}")
    assert found == []


def test_the_check_sees_upward_imports():
    """The test above can fail: absolute, relative and lazy imports of a higher layer are reported."""
    source = "from glso.design import robot\nfrom ..search import runner\n\n"
    source += "def f():\n    import glso.results.report\n"
    assert upward(source, "glso.sim.terrain") == [(2, "glso.search.runner"), (5, "glso.results.report")]
    assert upward("from .model import x\n", "glso.sim", is_package=True) == []
    assert upward("from ..study import plan\n", "glso.search.runner") == [(1, "glso.study.plan")]
    # a module imported from its package, by name
    assert upward("from .. import study\n", "glso.search.runner") == [(1, "glso.study")]
    assert upward("from glso import cli\n", "glso.sim.terrain") == [(1, "glso.cli")]
    assert upward("from glso.results import store\n", "glso.search.runner") == []  # the store: below
    assert layer("glso.search.base") < layer("glso.results.store") < layer("glso.search.runner")
    assert layer("glso.results.report") > layer("glso.study.execute") > layer("glso.results.store")
