"""The Lab tab's server side (app/views/lab.py, app/views/names.py): the names a lab file may
use are the dashboard's, a bad one stops the start with its line, the teacher's Markdown is
rendered without anything that could run or fetch, and the tab's questions are checked against
the session's own run."""

from __future__ import annotations

import pathlib

import pytest

import inscore.lab as L
from app.server import serve
from app.views import names
from app.views.lab import lab_model, render_markdown
from app.views.registry import TABS

SHIPPED = L.default_lab()
SHIPPED_TEXT = (pathlib.Path(L.__file__).parent / "labs" / "ttk5-lab2.md").read_text(encoding="utf-8")


# --------------------------------------------------------------------------- names
def test_the_names_table_is_what_the_views_say():
    by_key = {cls().key: cls for cls in TABS}
    for key, title in names.TAB_TITLES.items():
        if key == "lab" and key not in by_key:
            continue
        assert by_key[key].title == title, key
    assert set(by_key) <= set(names.TAB_TITLES)
    for key, figs in names.FIGURES.items():
        assert by_key[key]().figure_names() == figs, key
    offered = {cls().key for cls in TABS if cls().figure_names()}
    assert offered == set(names.FIGURES)


def test_the_shipped_lab_uses_the_dashboards_names():
    tabs, figures = names.lab_names()
    lab = L.default_lab(tabs=tabs, figures=figures)
    used = {f for s in lab.steps for f in s.figures}
    assert used <= set(figures)
    assert {s.tab for s in lab.steps if s.tab} <= set(tabs)


def test_a_lab_file_naming_a_figure_the_dashboard_lacks_stops_the_start(tmp_path, monkeypatch, capsys):
    from app import dashboard

    text = SHIPPED_TEXT.replace('figures = ["truth.fig3_b1", "truth.fig4_a"]',
                                'figures = ["truth.fig3_b1", "truth.fig9_z"]')
    line = SHIPPED_TEXT[:SHIPPED_TEXT.index('figures = ["truth.fig3_b1"')].count("\n") + 1
    bad = tmp_path / "bad.md"
    bad.write_text(text, encoding="utf-8")
    monkeypatch.setattr(serve, "_LAB", [])
    assert dashboard.main(["--lab", str(bad), "--port", "1"]) == 2
    err = capsys.readouterr().err
    assert f"line {line}" in err and "truth.fig9_z" in err, err
    tab = tmp_path / "tab.md"
    tab.write_text(SHIPPED_TEXT.replace('tab = "Model"', 'tab = "Modle"'), encoding="utf-8")
    assert dashboard.main(["--lab", str(tab), "--port", "1"]) == 2
    assert "Modle" in capsys.readouterr().err


# --------------------------------------------------------------------------- the teacher's Markdown
@pytest.mark.parametrize("text, absent, present", [
    ("<script>alert(1)</script>", ["<script"], ["&lt;script&gt;"]),
    ("a <img src=x onerror=alert(1)> b", ["<img"], ["&lt;img"]),
    ("![pic](http://example.com/x.png)", ["<img", "src="], ["pic"]),
    ("[x](javascript:alert(1))", ["href"], ["[x]"]),
    ("[x](JaVa\tScRiPt:alert(1))", ["href"], []),
    ("[x](data:text/html;base64,PHNjcmlwdD4=)", ["href"], []),
    ('[x](https://example.com/a "t\\" onclick=\\"y")', ["onclick=\""], ['href="https://example.com/a"']),
    ("**bold** and `code`", [], ["<strong>bold</strong>", "<code>code</code>"]),
])
def test_the_teachers_markdown_is_rendered_without_markup_from_the_file(text, absent, present):
    out = render_markdown(text)
    for a in absent:
        assert a not in out, out
    for p in present:
        assert p in out, out


def test_a_link_opens_apart_from_the_page():
    out = render_markdown("[course](https://example.com/c)")
    assert 'rel="noopener noreferrer"' in out and 'target="_blank"' in out


def test_the_pages_copy_of_the_lab_renders_every_text_and_hides_which_option_is_right():
    model = lab_model(SHIPPED)
    assert model["id"] == SHIPPED.id and len(model["steps"]) == len(SHIPPED.steps)
    options = [o for s in model["steps"] for q in s["questions"] for o in q["options"]]
    assert options and all(set(o) == {"text", "feedback"} for o in options)  # the session checks
    step = model["steps"][0]
    assert step["text"].startswith("<p>") and "<code>" in step["text"]
    kinds = {q["kind"] for s in model["steps"] for q in s["questions"]}
    assert kinds == {"numeric", "prediction", "choice"}
    assert lab_model(SHIPPED) is model  # made once per lab
