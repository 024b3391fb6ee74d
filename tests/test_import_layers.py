"""No import circle inside ``av_mpc_env``: its modules form layers (README "Development").

Every ``import`` / ``from ... import`` statement of every module counts, wherever it is:
at top level, inside a function (lazy imports) or under ``if TYPE_CHECKING:`` (a type-only
import is still a dependency a reader must follow). Relative imports are resolved against
the importing module's package. ``from av_mpc_env.pkg import name`` is an edge to the
submodule ``av_mpc_env.pkg.name`` when that module exists, else to ``av_mpc_env.pkg``.
The implicit import of a parent package's ``__init__`` is not an edge (every submodule
would otherwise close a circle with the package that re-exports it).

    python tests/test_import_layers.py      # prints the graph's circles, or "no circle"
"""

from __future__ import annotations

import ast
import graphlib
import itertools
import sys
from pathlib import Path

PACKAGE = "av_mpc_env"
ROOT = Path(__file__).resolve().parents[1] / PACKAGE


def module_names(root: Path = ROOT, package: str = PACKAGE) -> dict[str, Path]:
    """Dotted module name -> file, for every ``*.py`` under ``root`` (packages by their ``__init__``)."""
    names = {}
    for path in sorted(root.rglob("*.py")):
        parts = [package, *path.relative_to(root).with_suffix("").parts]
        if parts[-1] == "__init__":
            parts.pop()
        names[".".join(parts)] = path
    return names


def _imported(node: ast.Import | ast.ImportFrom, module: str, is_package: bool) -> list[str]:
    """Absolute names ``node`` imports (modules, or ``module.attribute`` for ``from`` imports)."""
    if isinstance(node, ast.Import):
        return [alias.name for alias in node.names]
    if node.level:  # relative: strip one component per dot beyond the current package
        base = module.split(".") if is_package else module.split(".")[:-1]
        base = base[: len(base) - (node.level - 1)]
        prefix = ".".join(base + ([node.module] if node.module else []))
    else:
        prefix = node.module or ""
    return [prefix] + [f"{prefix}.{alias.name}" for alias in node.names]


#: importing module -> {imported module: line of the first such import}
Graph = dict[str, dict[str, int]]


def import_graph(root: Path = ROOT, package: str = PACKAGE) -> Graph:
    """Module -> modules of the package it imports (every import statement, see the module docstring)."""
    modules = module_names(root, package)
    graph: Graph = {m: {} for m in modules}
    for module, path in modules.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for node in ast.walk(tree):
            if not isinstance(node, (ast.Import, ast.ImportFrom)):
                continue
            names = _imported(node, module, path.name == "__init__.py")
            if isinstance(node, ast.ImportFrom):  # a submodule if it is one, else the module itself
                prefix, attrs = names[0], names[1:]
                targets = {a if a in modules else prefix for a in attrs}
            else:
                targets = set(names)
            for target in targets:
                if target in modules and target != module:
                    graph[module].setdefault(target, node.lineno)
    return graph


def circles(graph: Graph) -> list[list[str]]:
    """Circles ``[a, b, ..., a]`` until none is left: each found by :mod:`graphlib`, then one
    of its imports set aside so that the next search finds another (every import that takes
    part in a circle is in at least one of them)."""
    edges = {m: set(targets) for m, targets in graph.items()}
    found = []
    while True:
        try:  # TopologicalSorter wants predecessors: a module comes after what it imports
            graphlib.TopologicalSorter(edges).prepare()
        except graphlib.CycleError as exc:
            circle = list(reversed(exc.args[1]))  # graphlib lists it against the import direction
            found.append(circle)
            edges[circle[0]].discard(circle[1])
        else:
            return found


def describe(graph: Graph, circle: list[str]) -> str:
    """``a (line 3) -> b (line 9) -> a``: the line of each import that closes the circle."""
    steps = [f"{a} (line {graph[a][b]})" for a, b in itertools.pairwise(circle)]
    return " -> ".join([*steps, circle[-1]])


def test_graph_sees_relative_and_lazy_imports(tmp_path) -> None:
    """The graph builder finds a circle made of a relative import and a function-level one."""
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("", encoding="utf-8")
    (pkg / "sub" / "__init__.py").write_text("from . import b\n", encoding="utf-8")
    (pkg / "a.py").write_text("def f():\n    from pkg.sub.b import g\n", encoding="utf-8")
    (pkg / "sub" / "b.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
                                      "    from ..a import f\n", encoding="utf-8")
    graph = import_graph(pkg, "pkg")
    assert graph == {"pkg": {}, "pkg.a": {"pkg.sub.b": 2}, "pkg.sub": {"pkg.sub.b": 1}, "pkg.sub.b": {"pkg.a": 3}}
    assert [sorted(c[:-1]) for c in circles(graph)] == [["pkg.a", "pkg.sub.b"]]


def test_no_import_circle_in_av_mpc_env() -> None:
    graph = import_graph()
    assert sum(map(len, graph.values())) > 10, "the graph builder found (almost) no import"
    found = circles(graph)
    assert not found, f"{len(found)} import circle(s) in {PACKAGE}:\n" + "\n".join(describe(graph, c) for c in found)


def test_env_imports_nothing_from_agents() -> None:
    """``av_mpc_env`` stands alone: no import of ``agents`` anywhere in it (README "Layout")."""
    found = []
    for module, path in module_names().items():
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                names = _imported(node, module, path.name == "__init__.py")
                heads = names if isinstance(node, ast.Import) else names[:1]  # a from-import: its module
                found += [f"{module} (line {node.lineno})" for n in heads if n.split(".")[0] == "agents"]
    assert not found, f"av_mpc_env imports agents: {found}"


if __name__ == "__main__":
    g = import_graph()
    cs = circles(g)
    print("\n".join(describe(g, c) for c in cs) if cs else f"no circle in {PACKAGE} ({sum(map(len, g.values()))} imports)")
    sys.exit(1 if cs else 0)
