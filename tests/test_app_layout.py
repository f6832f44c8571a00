"""The dashboard's layout (``app/``): no import cycle among its modules, and its packages in
one order, each importing only the ones below it:

    app.server  <-  app.figures  <-  app.views  <-  app.page

``app/__init__.py``, ``app/__main__.py`` and ``app/dashboard.py`` (the composition root, which
ties the server to the page) stand outside the order. Imports are read from the source
(:mod:`support.imports`), at module level and inside functions alike.
"""

from __future__ import annotations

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
