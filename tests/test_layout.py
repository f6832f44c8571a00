"""The layout's rules: no import cycle between modules or between packages, ``__init__`` files
that only re-export, and a public API (``inscore.__all__``) that imports and is documented.

The import graph is read from the source (``ast``), not by importing: every ``import`` and
``from ... import`` statement counts, at module level, inside functions and under
``if TYPE_CHECKING:`` alike. Relative imports are resolved; ``from pkg import name`` is an edge
to ``pkg.name`` when that is a module of the package, else to ``pkg``; the implicit import of a
module's parent packages is not an edge (it cannot close a cycle that the parent's own imports
do not already show).
"""

from __future__ import annotations

import ast
import inspect
import pathlib

import pytest
from support import imports

import inscore

#: The packages whose layout is checked (the dashboard adds ``"app"`` when its layout is cut).
PACKAGES = ["inscore"]

REPO = pathlib.Path(inscore.__file__).resolve().parent.parent


def _modules(package: str) -> dict[str, pathlib.Path]:
    """Every module of ``package`` by dotted name (a package's ``__init__`` under the package's name)."""
    return imports.module_names(REPO / package.replace(".", "/"), package)


def import_graph(package: str) -> dict[str, set[str]]:
    """``{module: {modules of the package it imports}}`` for every module of ``package``."""
    graph = imports.import_graph(REPO / package.replace(".", "/"), package)
    return {m: edges - {m} for m, edges in graph.items()}


def package_graph(package: str) -> dict[str, set[str]]:
    """The import graph with each module collapsed to its direct sub-package or top-level module
    of ``package``; the root ``__init__`` (which only re-exports) is left out."""
    return imports.package_graph(import_graph(package), package, exclude=[package])


find_cycles = imports.cycle_paths


def test_the_cycle_finder_finds_and_names_cycles():
    assert find_cycles({"a": {"b"}, "b": {"c"}, "c": set()}) == []
    assert find_cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c", "a"]]
    assert find_cycles({"x": {"y"}, "y": {"x"}, "p": {"q"}, "q": {"p"}}) == [["p", "q", "p"],
                                                                                ["x", "y", "x"]]
    assert find_cycles({"a": {"b", "c"}, "b": {"c"}, "c": {"a"}}) == [["a", "c", "a"]]  # the shortest


def test_the_import_graph_resolves_relative_and_from_imports():
    g = import_graph("inscore")
    assert "inscore.kalman.sequence" in g["inscore.kalman.modes"]  # from .sequence import ...
    assert "inscore.model.scenario" in g["inscore.kalman.modes"]  # from ..model.scenario import ...
    assert "inscore.sensors" in g["inscore"]  # from . import sensors: the sub-package
    assert "inscore.sensors.fit" in g["inscore"]  # from .sensors import fit: its module
    p = package_graph("inscore")
    assert "inscore" not in p and "inscore.model" in p["inscore.kalman"]


@pytest.mark.parametrize("package", PACKAGES)
def test_no_module_import_cycle(package):
    cycles = find_cycles(import_graph(package))
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c) for c in cycles)


@pytest.mark.parametrize("package", PACKAGES)
def test_no_package_import_cycle(package):
    cycles = find_cycles(package_graph(package))
    assert not cycles, "package cycles: " + "; ".join(" -> ".join(c) for c in cycles)


#: The engine's layers, bottom to top: a package or top-level module imports only from its own
#: layer's others (without a cycle, checked above) or from the layers below.
LAYERS = (
    ("inscore.arrays", "inscore.caches"),
    ("inscore.model",),
    ("inscore.discretize", "inscore.simulate", "inscore.io"),
    ("inscore.kalman",),
    ("inscore.evaluate", "inscore.warmup"),
    ("inscore.sensors",),
    ("inscore.fields",),
    ("inscore.lab",),
    ("inscore.sweep",),
    ("inscore.cli", "inscore.__main__"),
)


def test_each_engine_package_imports_only_the_layers_below():
    layer = {name: i for i, names in enumerate(LAYERS) for name in names}
    graph = package_graph("inscore")
    assert set(graph) == set(layer), "a package is missing from LAYERS (or gone)"
    upward = sorted(f"{a} -> {b}" for a, edges in graph.items() for b in edges if layer[b] > layer[a])
    assert not upward, upward


@pytest.mark.parametrize("package", PACKAGES)
def test_init_files_only_re_export(package):
    """An ``__init__.py`` holds a docstring, imports and ``__all__`` (and the root its
    ``__version__``): code lives in the modules, so importing a package runs nothing of its own."""
    bad = []
    for name, path in _modules(package).items():
        if path.name != "__init__.py":
            continue
        body = ast.parse(path.read_text(encoding="utf-8")).body
        if not (body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant)
                and isinstance(body[0].value.value, str) and body[0].value.value.strip()):
            bad.append(f"{name}: no docstring")
        for node in body[1:]:
            if isinstance(node, ast.Import | ast.ImportFrom):
                continue
            targets = [t.id for t in getattr(node, "targets", ()) if isinstance(t, ast.Name)]
            if isinstance(node, ast.Assign) and targets in (["__all__"], ["__version__"]):
                if targets == ["__all__"] or name == package:
                    continue
            bad.append(f"{name}: line {node.lineno} is a {type(node).__name__}")
    assert not bad, bad


def test_every_engine_module_has_a_docstring():
    missing = [name for name, path in _modules("inscore").items()
               if not ast.get_docstring(ast.parse(path.read_text(encoding="utf-8")))]
    assert not missing, missing


def test_no_private_name_is_imported_across_modules():
    bad = []
    for name, path in _modules("inscore").items():
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom):
                bad += [f"{name}: from {node.module} import {a.name}" for a in node.names
                        if a.name.startswith("_")]
    assert not bad, bad


def _own_doc(obj) -> str:
    """``obj``'s own docstring (not an inherited one, nor the signature a dataclass makes up)."""
    doc = obj.__dict__.get("__doc__") if inspect.isclass(obj) else getattr(obj, "__doc__", None)
    doc = (doc or "").strip()
    if inspect.isclass(obj) and doc.startswith(f"{obj.__name__}("):
        return ""
    return doc


def test_every_public_name_imports_and_is_documented():
    """``inscore.__all__`` is the public API: every name in it exists, and every function, class
    and module in it has a docstring of its own."""
    assert len(set(inscore.__all__)) == len(inscore.__all__)
    undocumented = []
    for name in inscore.__all__:
        obj = getattr(inscore, name)  # AttributeError: a name of __all__ that does not exist
        if inspect.ismodule(obj) or inspect.isclass(obj) or callable(obj):
            if not _own_doc(obj):
                undocumented.append(name)
    assert not undocumented, undocumented
