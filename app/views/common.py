"""What the tabs' texts share: Markdown panes with readable inline code, and equations:
matrices as LaTeX and as HTML grids, each equation with a text alternative (the figures the
mathematics tabs share are :mod:`app.figures.common`).

Math is rendered by the MathJax that Bokeh bundles (``bokeh-mathjax``, served by the
dashboard's own server): a :class:`bokeh.models.Div` whose text holds ``$$...$$`` or
``\\(...\\)`` is typeset in the browser, no external host involved. The matrices of numbers
in an equation are HTML grids beside the typeset symbols (:func:`equation_html`).
"""

from __future__ import annotations

import re

import numpy as np

__all__ = ["CODE_CSS", "MATRIX_CSS", "equation", "equation_html", "markdown", "matrix_html", "matrix_tex",
           "tex_alt", "vector_tex"]


def _fmt(v: float, digits: int) -> str:
    if v == 0.0:
        return "0"
    s = f"{v:.{digits}g}"
    if "e" in s:
        mant, exp = s.split("e")
        return rf"{mant}\cdot 10^{{{int(exp)}}}"
    return s


def matrix_tex(A: np.ndarray, digits: int = 4) -> str:
    r"""``A`` as a LaTeX ``bmatrix`` with ``digits`` significant digits (no ``$$``); entries below
    ``1e-12`` of the largest are shown as 0."""
    A = np.atleast_2d(np.asarray(A, dtype=float))
    big = float(np.max(np.abs(A))) if A.size else 0.0
    A = np.where(np.abs(A) <= 1e-12 * big, 0.0, A)  # rounding residue shows as 0
    rows = [" & ".join(_fmt(float(v), digits) for v in row) for row in A]
    return r"\begin{bmatrix}" + r" \\ ".join(rows) + r"\end{bmatrix}"


def vector_tex(v: np.ndarray, digits: int = 4) -> str:
    """A vector as a LaTeX column."""
    return matrix_tex(np.asarray(v, dtype=float).reshape(-1, 1), digits)


#: Panel's theme sets inline ``code`` to #82aaff (2.3:1 on white, under WCAG's 4.5:1); a dark
#: blue instead (8.6:1). The variable is set per shadow root, so each pane gets the sheet.
#: A table wider than a phone scrolls inside its pane instead of widening the page.
CODE_CSS = (":host { --code-text-color: #1f4e79; }\n"
            "table { display: block; max-width: 100%; overflow-x: auto; }")  # a wide table scrolls

#: Visually hidden but read by screen readers (the usual "sr-only" rules, inline).
_SR_ONLY = ("position:absolute;width:1px;height:1px;margin:-1px;padding:0;overflow:hidden;"
            "clip:rect(0 0 0 0);white-space:nowrap;border:0")


def markdown(text: str, **kw):
    """A Markdown pane whose inline code has WCAG AA contrast (:data:`CODE_CSS`)."""
    import panel as pn

    return pn.pane.Markdown(text, stylesheets=[CODE_CSS, *kw.pop("stylesheets", [])], **kw)


def tex_alt(tex: str) -> str:
    r"""A plain-text reading of a LaTeX equation for screen readers: a ``bmatrix`` becomes
    ``[a, b; c, d]``, ``\Phi`` becomes ``Phi``, spacing and ``\text`` markup go."""
    t = tex.replace(r"\begin{bmatrix}", "[").replace(r"\end{bmatrix}", "]")
    t = t.replace("\\\\", ";").replace("&", ",").replace(r"\cdot 10^", "e")
    t = re.sub(r"\\(?:quad|qquad|,|;|!)", " ", t)
    t = re.sub(r"\\(?:mathbf|mathrm)\s*", "", t)
    t = re.sub(r"\\(text|dot|bar|hat)\{([^{}]*)\}", lambda m: m[2] + {"dot": " dot", "bar": " bar",
                                                                      "hat": " hat"}.get(m[1], ""), t)
    t = re.sub(r"\\([A-Za-z]+)", r"\1", t)
    t = t.replace("{", "").replace("}", "").replace("_", " ").replace("^T", " transposed")
    return re.sub(r"\s+", " ", t).strip()


#: The stylesheet of a Div that shows :func:`equation` s: a matrix of numbers is a grid with
#: square brackets drawn by its borders, centred on the math axis like MathJax's ``bmatrix``.
MATRIX_CSS = """
.mx { display: inline-grid; position: relative; vertical-align: middle; margin: 0.2em 0.3em;
      padding: 0.1em 0.5em; column-gap: 1em; row-gap: 0.1em; text-align: center;
      white-space: nowrap; font-family: "Latin Modern Roman", "CMU Serif", "Times New Roman",
      "Liberation Serif", "DejaVu Serif", serif; font-size: 115%; line-height: 1.3; }
.mx::before, .mx::after { content: ""; position: absolute; top: 0; bottom: 0; width: 0.3em;
      border: 0.08em solid currentColor; }
.mx::before { left: 0; border-right: none; }
.mx::after { right: 0; border-left: none; }
.mx sup { font-size: 70%; line-height: 0; }
.eq { display: inline-block; white-space: nowrap; margin-right: 1em; }
"""

#: A ``bmatrix`` as :func:`matrix_tex` writes it (no nesting).
_BMATRIX = re.compile(r"\\begin\{bmatrix\}(.*?)\\end\{bmatrix\}", re.S)
#: A cell written as ``a\cdot 10^{b}``.
_SCI = re.compile(r"(-?[0-9.]+)\\cdot 10\^\{(-?[0-9]+)\}")


def _cell_html(cell: str) -> str:
    cell = _SCI.sub("\\1\u2009·\u200910<sup>\\2</sup>", cell.strip())
    return cell.replace("-", "\u2212")  # the minus sign, as typeset


def matrix_html(body: str) -> str:
    """The HTML grid (class ``mx``, :data:`MATRIX_CSS`) of a ``bmatrix`` body written by
    :func:`matrix_tex`: rows split at ``\\\\``, cells at ``&``."""
    rows = [row.split("&") for row in body.split("\\\\")]
    cols = max(len(row) for row in rows)
    cells = "".join(f"<span>{_cell_html(c)}</span>" for row in rows for c in row)
    return f'<span class="mx" style="grid-template-columns:repeat({cols},auto)">{cells}</span>'


def _balanced(tex: str) -> bool:
    depth = 0
    for ch in tex:
        depth += {"{": 1, "}": -1}.get(ch, 0)
        if depth < 0:
            return False
    return depth == 0 and r"\left" not in tex and r"\right" not in tex


#: Where an equation may wrap on a narrow screen: after the comma between two of its parts.
_PART = re.compile(r"(?<=,)\s*\\(?:quad|qquad|;)\s*")


def equation_html(tex: str) -> str:
    """The visible HTML of an equation: each ``bmatrix`` of numbers as an HTML grid
    (:func:`matrix_html`) and the TeX between them as inline math for MathJax (``\\(...\\)``).

    The numbers change with every slider move and the symbols do not: converting TeX to SVG
    costs the browser time on every change, a grid of numbers costs it nothing, and the
    symbols' SVG is kept (``app/server/internals/bokehjs.js``). The equation's parts
    (``a = ..., \\quad b = ...``) are each kept on one line (class ``eq``) and wrap as wholes on
    a narrow screen. TeX whose parts between the matrices are not whole (braces open across a
    matrix, ``\\left``/``\\right``) is left to MathJax whole (``$$...$$``).
    """
    parts, last = [], 0
    for m in _BMATRIX.finditer(tex):
        parts += [tex[last:m.start()], m[1]]
        last = m.end()
    parts.append(tex[last:])
    if len(parts) == 1 or not all(_balanced(t) for t in parts[0::2]):
        return f"$$ {tex} $$"
    groups: list[list[str]] = [[]]
    for i, part in enumerate(parts):
        if i % 2:
            groups[-1].append(matrix_html(part))
            continue
        for j, piece in enumerate(_PART.split(part)):
            if j:
                groups.append([])
            if piece.strip():
                groups[-1].append(rf"\({piece}\)")
    return " ".join(f'<span class="eq">{"".join(g)}</span>' for g in groups if g)


def equation(tex: str, style: str = "") -> str:
    """HTML of one displayed equation (:func:`equation_html`: matrices of numbers as grids, the
    symbols for MathJax to typeset), and beside it the :func:`tex_alt` text, visually hidden, as
    the equation's text alternative: the visible part is ``aria-hidden`` (and the page marks
    MathJax's SVG so too, see ``app.page.layout``). Show it in a Div with :data:`MATRIX_CSS`."""
    attr = f' style="{style}"' if style else ""
    return (f'<div{attr}><span aria-hidden="true">{equation_html(tex)}</span>'
            f'<span style="{_SR_ONLY}">{tex_alt(tex)}</span></div>')
