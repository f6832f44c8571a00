"""The import graph of a package, read from its source (nothing is imported).

:func:`import_graph` maps every module of a package to the modules of that package it imports,
at module level or inside a function (a ``TYPE_CHECKING`` block too: an annotation that needs
the other module is still a dependency). ``from pkg import name`` counts as an import of
``pkg.name`` when that is a module, else of ``pkg`` (its ``__init__``); the parent packages
that Python initialises on the way are not counted, so a package's ``__init__`` may re-export
a submodule's names without making a cycle by itself. :func:`cycles` lists the strongly
connected components of a graph with more than one node (or a node importing itself),
:func:`cycle_paths` names each by its shortest way round, and
:func:`package_graph` collapses the modules to their sub-packages of the top package.
"""

from __future__ import annotations

import ast
from collections.abc import Iterable
from pathlib import Path

__all__ = ["cycle_paths", "cycles", "import_graph", "module_names", "package_graph"]


def module_names(root: Path, package: str) -> dict[str, Path]:
    """``{module name: file}`` of every module of ``package``, whose directory is ``root``."""
    out = {}
    for path in sorted(root.rglob("*.py")):
        if "__pycache__" in path.parts:
            continue
        parts = [package, *path.relative_to(root).with_suffix("").parts]
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def _imported(node: ast.AST, module: str, is_package: bool, known: set[str]) -> Iterable[str]:
    """The modules of ``known`` that import statement ``node`` of ``module`` loads."""
    if isinstance(node, ast.Import):
        for alias in node.names:
            if alias.name in known:
                yield alias.name
        return
    if not isinstance(node, ast.ImportFrom):
        return
    if node.level:
        base = module.split(".") if is_package else module.split(".")[:-1]
        base = base[:len(base) - (node.level - 1)]
        target = ".".join([*base, node.module] if node.module else base)
    else:
        target = node.module or ""
    for alias in node.names:
        sub = f"{target}.{alias.name}"
        if sub in known:
            yield sub
        elif target in known:
            yield target


def import_graph(root: Path, package: str) -> dict[str, set[str]]:
    """``{module: modules of the package it imports}`` for every module of ``package``."""
    files = module_names(root, package)
    known = set(files)
    graph: dict[str, set[str]] = {}
    for name, path in files.items():
        tree = ast.parse(path.read_text(), filename=str(path))
        is_package = path.name == "__init__.py"
        graph[name] = {t for node in ast.walk(tree) for t in _imported(node, name, is_package, known)}
    return graph


def package_graph(graph: dict[str, set[str]], package: str,
                  exclude: Iterable[str] = ()) -> dict[str, set[str]]:
    """``graph`` with each module replaced by its sub-package of ``package`` (``app.page.tabs``
    -> ``app.page``; a top-level module stays itself); modules in ``exclude`` and edges inside
    one sub-package are left out."""
    skip = set(exclude)

    def group(m: str) -> str:
        parts = m.split(".")
        return ".".join(parts[:2]) if parts[0] == package else m

    out: dict[str, set[str]] = {}
    for m, targets in graph.items():
        if m in skip:
            continue
        g = group(m)
        out.setdefault(g, set()).update(group(t) for t in targets if t not in skip and group(t) != g)
    return out


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Every import cycle of ``graph``: its strongly connected components of two or more nodes,
    and the nodes that import themselves (Tarjan's algorithm), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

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
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1 or v in graph.get(v, ()):
                found.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(found)


def cycle_paths(graph: dict[str, set[str]]) -> list[list[str]]:
    """One cycle ``[a, b, ..., a]`` per component of :func:`cycles`: the shortest way from its
    smallest name back to itself; ``[]`` for an acyclic graph."""
    out = []
    for comp in map(set, cycles(graph)):
        start = min(comp)
        parent: dict[str, str] = {}
        frontier, end = [start], None
        while frontier and end is None:
            nxt = []
            for v in frontier:
                for w in sorted(graph[v] & comp):
                    if w == start:
                        end = v
                        break
                    if w not in parent:
                        parent[w] = v
                        nxt.append(w)
                if end is not None:
                    break
            frontier = nxt
        path = [end]
        while path[-1] != start:
            path.append(parent[path[-1]])
        out.append(path[::-1] + [start])
    return sorted(out)
