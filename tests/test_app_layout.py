"""The dashboard's layout (``app/``): no import cycle among its modules, and its packages in
one order, each importing only the ones below it:

    app.server  <-  app.figures  <-  app.views  <-  app.page

``app/__init__.py``, ``app/__main__.py`` and ``app/dashboard.py`` (the composition root, which
ties the server to the page) stand outside the order. Imports are read from the source
(:mod:`support.imports`), at module level and inside functions alike.

A library's private names (``x._name`` of Bokeh, Panel, Tornado, param or CPython) appear only
in ``app/server/internals/``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest
from support.imports import cycles, import_graph, package_graph

import app

ROOT = Path(app.__file__).parent
#: The packages of app, bottom first: each may import only those before it.
LAYERS = ("app.server", "app.figures", "app.views", "app.page")
#: The composition root and the package's own entry points: outside the layers.
ROOTS = ("app", "app.__main__", "app.dashboard")


@pytest.fixture(scope="module")
def graph():
    return import_graph(ROOT, "app")


def test_no_module_of_app_is_in_an_import_cycle(graph):
    assert len(graph) > 40  # (every module was read)
    assert cycles(graph) == []


def test_the_packages_of_app_import_only_the_ones_below_them(graph):
    packages = package_graph(graph, "app", exclude=ROOTS)
    assert set(packages) == set(LAYERS)  # no module of app outside a package but the roots
    assert cycles(packages) == []
    upward = {(p, q) for p, targets in packages.items() for q in targets
              if LAYERS.index(q) > LAYERS.index(p)}
    assert upward == set()
    assert packages["app.page"] >= {"app.views", "app.server"}  # (the page's imports were seen)


def test_the_server_is_given_the_page_not_importing_it(graph):
    server = {m: t for m, t in graph.items() if m.startswith("app.server")}
    assert server and not any(t.startswith(("app.page", "app.views", "app.figures", "app.dashboard"))
                               for targets in server.values() for t in targets)
    assert "app.page.dashboard" in graph["app.dashboard"] and "app.server.serve" in graph["app.dashboard"]


def test_the_walker_finds_cycles_at_module_and_function_level(tmp_path):
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from . import b\n")
    (pkg / "b.py").write_text("def f():\n    from .sub import c\n")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "sub" / "c.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
                                      "    from ..a import name\n")
    (pkg / "d.py").write_text("import pkg.a\nfrom pkg.sub import c\n")
    g = import_graph(pkg, "pkg")
    assert g["pkg.d"] == {"pkg.a", "pkg.sub.c"}
    assert cycles(g) == [["pkg.a", "pkg.b", "pkg.sub.c"]]
    assert cycles(package_graph(g, "pkg")) == [["pkg.a", "pkg.b", "pkg.sub"]]
    (pkg / "sub" / "c.py").write_text("x = 1\n")
    assert cycles(import_graph(pkg, "pkg")) == []


#: Underscored names of the standard library that are its public API.
PUBLIC_UNDERSCORED = {"_exit", "_asdict", "_replace", "_fields", "_make"}


def _private_uses(files: list[Path]) -> list[str]:
    """``file:line: .name`` for each ``x._name`` (and ``from m import _name`` of another
    package) in ``files`` whose name no module of ``files`` defines (a def, a class, an
    assignment's target, a parameter): a private name that can only be a library's."""
    trees = {f: ast.parse(f.read_text()) for f in files}
    defined = set(PUBLIC_UNDERSCORED)
    for tree in trees.values():
        for n in ast.walk(tree):
            if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                defined.add(n.name)
            elif isinstance(n, ast.arg):
                defined.add(n.arg)
            elif isinstance(n, (ast.Assign, ast.AnnAssign, ast.AugAssign)):
                for target in (n.targets if isinstance(n, ast.Assign) else [n.target]):
                    for x in ast.walk(target):
                        if isinstance(x, ast.Name):
                            defined.add(x.id)
                        elif isinstance(x, ast.Attribute):
                            defined.add(x.attr)
            elif isinstance(n, ast.keyword) and n.arg:
                defined.add(n.arg)
            elif isinstance(n, ast.Constant) and isinstance(n.value, str) and n.value.isidentifier():
                defined.add(n.value)  # a class made with type(): its attributes are dict keys
    out = []
    for f, tree in trees.items():
        where = f.relative_to(ROOT.parent) if f.is_relative_to(ROOT.parent) else f.name
        for n in ast.walk(tree):
            if isinstance(n, ast.Attribute) and n.attr.startswith("_") and not n.attr.startswith("__") \
                    and n.attr not in defined:
                out.append(f"{where}:{n.lineno}: .{n.attr}")
            if isinstance(n, ast.ImportFrom) and n.level == 0 and not (n.module or "").startswith("app"):
                out += [f"{where}:{n.lineno}: from {n.module} import {a.name}"
                        for a in n.names if a.name.startswith("_")]
    return out


def test_private_names_of_libraries_appear_only_in_the_internals_package():
    outside = [f for f in ROOT.rglob("*.py") if "internals" not in f.relative_to(ROOT).parts]
    assert len(outside) > 40
    assert _private_uses(outside) == []


def test_the_private_name_finder_finds_a_librarys_private_name(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("import bokeh\nclass A:\n    _mine = 1\n\n    def f(self):\n        self._mine += 1\n"
                 "        return bokeh.document._theirs, self._mine\n"
                 "from panel.io.document import _WRITE_BLOCK\n")
    found = sorted(x.split(": ", 1)[1] for x in _private_uses([f]))
    assert found == ["._theirs", "from panel.io.document import _WRITE_BLOCK"]
