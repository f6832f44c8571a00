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


# --------------------------------------------------------------------------- the tab in a session
@pytest.fixture(scope="module")
def session():
    """A dashboard (no server) with its Lab tab open; the messages it sends to the page (one for
    the module's tests: each sets up the step it needs)."""
    return _new_session()


def _new_session():
    from app.page.dashboard import Dashboard

    d = Dashboard()
    i = [v.title for v in d.views].index("Lab")
    assert i not in d.tabset._built  # a page that does not open the tab does not build it
    d.open_tab(i)
    view = d.views[i]
    sent: list[dict] = []
    view.panel.send = sent.append
    return d, view, sent


def _answer(view, step_id, question_id, answer, action="check"):
    view._on_msg({"action": action, "step": step_id, "question": question_id, "answer": answer})


def test_set_up_this_step_sets_every_value_of_the_step_in_one_run(session):
    d, view, _ = session
    d.set("q1", 0.05)
    view.panel.step = "task2"
    drawn = d.runs_drawn
    view._on_msg({"action": "setup", "step": "task2"})
    want = L.step_values(SHIPPED.step("task2").scenario)
    assert d.runs_drawn == drawn + 1
    assert d.last.values["h"] == want["h"] == 0.05 and d.last.values["q1"] == want["q1"]
    assert view.panel.run["step"] == "task2" and view.panel.run["changed"] == []
    assert ["h (s)", "0.05 s"] in view.panel.run["params"]
    assert "inscore.simulate" in view.panel.run["snippet"]


def test_a_numeric_answer_is_checked_against_the_sessions_own_run(session):
    d, view, sent = session
    view.panel.step = "task1"
    view._on_msg({"action": "setup", "step": "task1"})
    q = SHIPPED.step("task1").questions[1]  # final x: depends on the seed
    expected = float(L.evaluate(q.answer, d.last))
    _answer(view, "task1", q.id, f"{expected:.6g}")
    assert sent[-1]["correct"] is True and sent[-1]["question"] == q.id
    _answer(view, "task1", q.id, str(expected * 2))
    assert sent[-1]["correct"] is False and "too high" in sent[-1]["message"]
    d.set("seed", 7)  # the student's own run: another seed, another right answer
    other = float(L.evaluate(q.answer, d.last))
    assert other != pytest.approx(expected, rel=q.tolerance)
    _answer(view, "task1", q.id, f"{expected:.6g}")
    assert sent[-1]["correct"] is False
    _answer(view, "task1", q.id, f"{other:.6g}")
    assert sent[-1]["correct"] is True


def test_a_choice_gets_its_options_feedback(session):
    _, view, sent = session
    q = SHIPPED.step("task1").questions[2]
    for k, o in enumerate(q.options):
        _answer(view, "task1", q.id, k)
        assert sent[-1]["correct"] is o.correct and sent[-1]["message"] == o.feedback


def test_a_prediction_makes_its_change_and_is_checked_on_the_run_after_it(session):
    d, view, sent = session
    view.panel.step = "task3"
    view._on_msg({"action": "setup", "step": "task3"})
    assert d.state.T1 == 0.5
    q = SHIPPED.step("task3").questions[2]
    _answer(view, "task3", q.id, q.options.index(next(o for o in q.options if o.text == "narrower")),
            action="predict")
    assert d.state.T1 == 5.0 and d.last.values["T1"] == 5.0
    assert sent[-1]["question"] == q.id and sent[-1]["correct"] is False and sent[-1]["expected"] == "wider"


def test_the_steps_controls_are_the_sessions(session):
    d, view, _ = session
    view.panel.step = "task3"
    controls = view._control_panes["task3"]
    assert controls.css_classes == ["lab-step-task3"]
    assert [f["name"] for f in controls.spec[0]["fields"]] == ["q1", "q2", "T1"] and controls.compact
    controls.send("q2", 0.32)  # as the page sends it: the state, the run and the sidebar follow
    assert d.state.q2 == 0.32 and d.last.values["q2"] == 0.32 and d.controls.q2 == 0.32
    d.set("q2", 0.08)
    assert controls.q2 == 0.08
    controls.send("q2", -1.0)  # refused as the sidebar refuses it
    assert d.state.q2 == 0.08 and "q2" in d.error


def test_a_message_the_page_could_not_have_sent_is_ignored(session):
    d, view, sent = session
    n, drawn = len(sent), d.runs_drawn
    for msg in (None, [], "setup", {"action": "setup", "step": "nope"}, {"action": "check", "step": "task1"},
                {"action": "check", "step": "task1", "question": "peak_a", "answer": {"x": 1}},
                {"action": "check", "step": "task1", "question": "peak_a", "answer": True},
                {"action": "predict", "step": "task1", "question": "peak_a", "answer": 0}):
        view._on_msg(msg)
    assert len(sent) == n and d.runs_drawn == drawn


def test_the_docs_list_the_figure_names():
    doc = (pathlib.Path(__file__).parent.parent / "docs" / "lab.md").read_text(encoding="utf-8")
    assert names.figure_table() in doc  # regenerate the table in docs/lab.md when a figure changes


def test_the_snippet_under_a_step_recreates_the_sessions_run(session):
    import contextlib
    import io

    import numpy as np

    d, view, _ = session
    view.panel.step = "outage"
    view._on_msg({"action": "setup", "step": "outage"})
    d.set("seed", 11)  # the student's own change: the snippet follows the run on screen
    snippet = view.panel.run["snippet"]
    ns: dict = {}
    with contextlib.redirect_stdout(io.StringIO()):
        exec(compile(snippet, "<snippet>", "exec"), ns)  # the test runs the student's snippet
    assert np.array_equal(ns["sim"].y, d.last.sim.y)
    assert np.array_equal(ns["est"].x_hat, d.last.est.x_hat)
    assert np.array_equal(ns["smoothed"].x_s, d.last.smoothed.x_s)  # the step's smoother overlay


def test_the_sessions_messages_reach_the_page_numbered_in_its_inbox():
    from app.views.lab import INBOX, LabPanel

    panel = LabPanel(lab=lab_model(SHIPPED))
    for k in range(INBOX + 3):
        panel.send({"type": "notice", "step": "task1", "question": "", "message": f"m{k}"})
    assert [m["n"] for m in panel.inbox] == list(range(4, INBOX + 4))  # the newest, in order
    assert panel.inbox[-1]["message"] == f"m{INBOX + 2}"


def test_the_next_step_is_made_ahead_with_the_runs_data_and_a_revisit_asks_for_none(monkeypatch):
    from app.views.figures import FigureView

    d, view, _ = _new_session()  # its own: the steps made so far are what it checks
    first, second, third = (s.id for s in SHIPPED.steps[:3])
    assert view.step_id == first
    assert second in view._rows and third not in view._rows  # made ahead, hidden by the CSS rule
    assert view._rows[second].css_classes == [f"lab-step-{second}"]
    assert view._data_serial == {first: d.last.serial, second: d.last.serial}
    made = [id(p) for p in view._rows[second].objects]
    assert len(made) == len(SHIPPED.steps[1].figures)
    prepared: list[FigureView] = []
    real = FigureView.prepare
    monkeypatch.setattr(FigureView, "prepare", lambda self, run: prepared.append(self) or real(self, run))
    view.panel.step = second  # going on: its figures are those made ahead; the next is made
    assert [id(p) for p in view._rows[second].objects] == made
    assert third in view._rows and view._data_serial[third] == d.last.serial
    assert prepared and all(f.endswith(f"@lab-{third}") for v in prepared for f in v.rows[0])  # only its
    prepared.clear()
    view.panel.step = first  # going back: nothing to prepare, nothing made
    view.panel.step = second
    assert prepared == [] and set(view._rows) == {first, second, third}
    d.set("seed", 3)  # a new run: the step shown and the one ahead get it
    assert view._data_serial[second] == view._data_serial[third] == d.last.serial
    assert view._data_serial[first] != d.last.serial
