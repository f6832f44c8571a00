"""Directives that make documentation pages from the code itself, so the pages cannot drift.

- ``inscore-cli`` [COMMAND]: the ``--help`` of ``inscore`` (:func:`inscore.cli.command.build_parser`)
  or of one of its commands, as a literal block; ``dashboard`` is the class server's own parser
  (:func:`app.server.serve.build_parser`), ``sweep`` the sweep's.
- ``inscore-settings``: every setting of ``inscore dashboard`` as a table
  (:func:`app.server.serve.flag_table`).
- ``inscore-fields``: the parameter table :data:`inscore.fields.FIELDS` (name, unit, default,
  range, what it is).
- ``inscore-tab`` TITLE-WORD: the "what am I looking at?" text of the dashboard's tab whose
  screenshot file name is given (``estimates``, ``one-step``, ...; :mod:`app.views.registry`).
- ``inscore-api``: an autodoc entry for every name of ``inscore.__all__``, grouped by the module
  that defines it.
"""

from __future__ import annotations

import contextlib
import importlib
import inspect
import io
import re

from docutils import nodes
from docutils.statemachine import StringList
from sphinx.util.docutils import SphinxDirective
from sphinx.util.nodes import nested_parse_with_titles


def _help_text(command: str) -> str:
    if command == "dashboard":
        from app.server.serve import build_parser

        return build_parser().format_help()
    if command == "sweep":
        from inscore.cli.sweep import build_parser as sweep_parser

        return sweep_parser().format_help()
    from inscore.cli.command import build_parser

    parser = build_parser()
    if not command:
        return parser.format_help()
    out = io.StringIO()  # a command's --help, as the terminal shows it
    with contextlib.redirect_stdout(out), contextlib.suppress(SystemExit):
        parser.parse_args([command, "--help"])
    if not out.getvalue():
        raise ValueError(f"inscore has no command {command!r}")
    return out.getvalue()


def _tab_file(title: str) -> str:
    words = re.sub(r"\(.*?\)", "", title).strip().lower()
    return re.sub(r"[^a-z0-9]+", "-", words).strip("-")


class _Markdown(SphinxDirective):
    """A directive whose output is Markdown (or reST in a .rst page) parsed in place."""

    def parse(self, text: str) -> list[nodes.Node]:
        container = nodes.section()  # a section may hold the titles of the text (inscore-api)
        container.document = self.state.document
        nested_parse_with_titles(self.state, StringList(text.splitlines(), source=self.get_source_info()[0]),
                                 container, self.content_offset)
        return container.children


class CliDirective(SphinxDirective):
    optional_arguments = 1

    def run(self):
        command = self.arguments[0] if self.arguments else ""
        text = _help_text(command)
        node = nodes.literal_block(text, text)
        node["language"] = "text"
        return [node]


class SettingsDirective(_Markdown):
    def run(self):
        from app.server.serve import flag_table

        return self.parse(flag_table())


class FieldsDirective(_Markdown):
    def run(self):
        from inscore.fields import FIELDS

        def cell(text) -> str:
            return str(text).replace("|", "\\|").replace("\n", " ")

        rows = ["| name | unit | default | range | what |", "| --- | --- | --- | --- | --- |"]
        for f in FIELDS.values():
            rng = f"{f.bounds[0]} .. {f.bounds[1]}" + (" (log)" if f.scale == "log" else "") \
                if f.bounds else ", ".join(map(str, f.choices or ()))
            rows.append(f"| `{f.name}` | {cell(f.unit)} | {cell(f.default)} | {cell(rng)} | {cell(f.help)} |")
        return self.parse("\n".join(rows) + "\n")


class TabDirective(_Markdown):
    required_arguments = 1

    def run(self):
        from app.views.registry import TABS

        for cls in TABS:
            if _tab_file(cls.title) == self.arguments[0]:
                return self.parse(cls.text)
        raise self.error(f"no tab {self.arguments[0]!r} in app.views.registry.TABS")


def _constant_doc(name: str) -> list[str]:
    """The ``#:`` comment above constant ``name`` in the engine module that defines it."""
    import sys

    from sphinx.pycode import ModuleAnalyzer

    import inscore

    obj = getattr(inscore, name)
    for modname in sorted(m for m in sys.modules if m.startswith("inscore.")):
        mod = sys.modules[modname]
        if getattr(mod, name, None) is not obj:
            continue
        try:
            docs = ModuleAnalyzer.for_module(modname).find_attr_docs()
        except Exception:  # a module without source (none in inscore)
            continue
        if ("", name) in docs:
            return [line for line in docs[("", name)] if line is not None]
    raise ValueError(f"inscore.{name} has no '#:' comment where it is defined")


class ApiDirective(_Markdown):
    """reST: one autodoc directive per public name, under a heading per defining package."""

    def run(self):
        import inscore

        groups: dict[str, list[str]] = {}
        for name in inscore.__all__:
            obj = getattr(inscore, name)
            if name == "__version__":
                continue
            if inspect.ismodule(obj):
                groups.setdefault("modules", []).append(name)
                continue
            mod = getattr(obj, "__module__", None) if (inspect.isclass(obj) or callable(obj)) else None
            where = ".".join((mod or "inscore.constants").split(".")[:2])
            groups.setdefault(where, []).append(name)
        out: list[str] = []
        for where in sorted(groups, key=lambda w: (w == "modules", w)):
            title = "Modules re-exported" if where == "modules" else (
                "Constants" if where == "inscore.constants" else f"From ``{where}``")
            out += [title, "-" * len(title), ""]
            if where == "modules":
                for name in groups[where]:
                    mod = getattr(inscore, name)
                    out += [f"``inscore.{name}``", f"    :mod:`{mod.__name__}`: "
                            f"{(inspect.getdoc(mod) or '').splitlines()[0]}", ""]
                continue
            for name in groups[where]:
                obj = getattr(inscore, name)
                if inspect.isclass(obj) or callable(obj):
                    kind = "autoclass" if inspect.isclass(obj) else "autofunction"
                    out += [f".. {kind}:: inscore.{name}", ""]
                else:
                    out += [f".. py:data:: inscore.{name}", ""]
                    out += ["   " + line for line in _constant_doc(name)] + [""]
        return self.parse("\n".join(out))


def setup(app):
    importlib.import_module("inscore")
    app.add_directive("inscore-cli", CliDirective)
    app.add_directive("inscore-settings", SettingsDirective)
    app.add_directive("inscore-fields", FieldsDirective)
    app.add_directive("inscore-tab", TabDirective)
    app.add_directive("inscore-api", ApiDirective)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
