"""Bokeh's MathJax bundle out of the dashboard's first page, loaded by the tabs of equations
(:mod:`app.page.lazymath`; the browser half is tests/browser/test_viewports.py)."""

from __future__ import annotations

import json
from pathlib import Path

import bokeh
from bokeh.document import Document
from bokeh.models import CustomJS
from bokeh.resources import Resources
from panel.io.resources import bundle_resources
from panel.io.state import set_curdoc

from app.page.dashboard import create_app
from app.page.lazymath import bundle_file


def test_bundle_file_names_bokehs_mathjax_with_its_version_tag():
    name, _, version = bundle_file().partition("?v=")
    assert name == "bokeh-mathjax.min.js" and len(version) >= 32
    assert (Path(bokeh.__file__).parent / "server" / "static" / "js" / name).is_file()


def test_the_page_names_no_mathjax_and_the_tabs_of_equations_load_it():
    doc = Document()
    with set_curdoc(doc):
        create_app().__panel__().server_doc(doc)
        scripts = [str(s) for s in bundle_resources(doc.roots, Resources(mode="server")).js_files]
    assert scripts and not [s for s in scripts if "mathjax" in s], scripts
    tabs = next(m for m in doc.models if type(m).__name__ == "Tabs")
    loaders = [cb for cb in tabs.js_property_callbacks.get("change:active", [])
               if isinstance(cb, CustomJS) and bundle_file() in cb.code]
    math = [i for i, t in enumerate(tabs.tabs) if t.title in ("Model", "One step")]
    assert len(math) == 2 and len(loaders) == 1
    assert f"const MATH = {json.dumps(math)}" in loaders[0].code
