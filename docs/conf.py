"""Sphinx configuration of inscore's documentation (``docs/``).

Built by ``.ci/run`` (and by hand) with warnings as errors, offline::

    .venv/bin/sphinx-build -W --keep-going -b html docs docs/_build/html

Pages are Markdown (MyST); the API reference (``api.rst``) is autodoc + numpydoc over
``inscore.__all__``; the command-line and settings pages are made from the parsers themselves
by the directives of ``docs/_ext/inscore_docs.py``.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))

import inscore  # noqa: E402

project = "inscore"
author = "The inscore authors"
copyright = "2026, the inscore authors"
release = version = inscore.__version__

extensions = [
    "myst_parser",
    "numpydoc",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "inscore_docs",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build", "Thumbs.db", ".DS_Store"]
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist"]
myst_heading_anchors = 3

# The API reference: docstrings in numpydoc style, members in source order, no stub pages.
autodoc_member_order = "bysource"
autodoc_typehints = "none"          # numpydoc's Parameters sections say the types
autosummary_generate = False
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

# Offline: MathJax from the copy scripts/install.sh --test puts in .venv/node, copied into the
# build beside the pages, so a page fetches nothing from outside (without that copy, Sphinx's
# default: MathJax from its CDN).
_MATHJAX = HERE.parent / ".venv" / "node" / "node_modules" / "mathjax" / "es5"
html_static_path = ["_static"]
if (_MATHJAX / "tex-chtml.js").exists():
    _copy = HERE / "_build" / "mathjax-static"
    shutil.rmtree(_copy, ignore_errors=True)
    (_copy / "mathjax" / "output" / "chtml").mkdir(parents=True)
    shutil.copy2(_MATHJAX / "tex-chtml.js", _copy / "mathjax" / "tex-chtml.js")
    shutil.copytree(_MATHJAX / "output" / "chtml" / "fonts", _copy / "mathjax" / "output" / "chtml" / "fonts")
    html_static_path.append(str(_copy))
    mathjax_path = "mathjax/tex-chtml.js"

html_theme = "pydata_sphinx_theme"
html_title = f"inscore {release}"
html_theme_options = {
    "navigation_with_keys": True,
    "header_links_before_dropdown": 4,
    "show_toc_level": 2,
    "footer_start": ["copyright"],
    "footer_end": [],
}
html_show_sourcelink = False
