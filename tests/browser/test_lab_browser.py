"""The Lab tab in chromium: a student walks the whole shipped lab.

Every step: open it, press "Set up this step", answer its questions as the student's own run
says (the expected values computed here by the engine, :func:`inscore.lab.run_values`, on the
same values: the dashboard's run is the engine's). A few answers are wrong first: their
feedback shows, and the hint with the second wrong one. Then the progress survives a reload
and exports as JSON, the report downloads with its answers, each step's parameter table,
figures (PNG data) and the Python snippet and opens offline, the cleared progress comes back
from its file (another lab's is refused), and axe-core finds nothing serious on the tab.
"""

from __future__ import annotations

import json
import pathlib
import re

import pytest
from offline import PLOTS_JS, Offline, axe_problems, axe_source

import inscore.lab as L

pytestmark = pytest.mark.browser

LAB = L.default_lab()
#: Questions answered wrong first (twice: the hint shows), and a choice answered wrong once.
WRONG_TWICE = {("task1", "peak_a"), ("task4", "sigma_x")}
WRONG_CHOICE = {("task1", "why_v_flat")}
#: Verdict text of lab.js
RIGHT, NOT_YET = "✓ Right.", "✗ Not yet."


def _expected(step: L.Step) -> dict[str, tuple[object, dict]]:
    """question id -> (the right answer as the page takes it, the values of the run it is on)."""
    values = L.step_values(step.scenario)
    run = L.run_values(values)
    out = {}
    for q in step.questions:
        if q.kind == "numeric":
            out[q.id] = (float(L.evaluate(q.answer, run)), values)
        elif q.kind == "choice":
            out[q.id] = (next(i for i, o in enumerate(q.options) if o.correct), values)
        else:  # a prediction: the run after its change decides; the next questions are on it
            after_values = L.step_values(step.scenario, q.change)
            after = L.run_values(after_values)
            said = L.evaluate(q.answer, after, run)
            out[q.id] = ([o.text for o in q.options].index(said), after_values)
            values, run = after_values, after
    return out


def _verdict(q_box, timeout: float = 20000) -> str:
    fb = q_box.locator(".q-feedback")
    fb.filter(has_text=re.compile("Right|Not yet")).wait_for(timeout=timeout)
    return fb.inner_text()


def _answer(q_box, q: L.Question, answer) -> None:
    if q.kind == "numeric":
        q_box.locator("input[type=text]").fill(f"{answer:.6g}" if isinstance(answer, float) else str(answer))
        q_box.get_by_role("button", name="Check").click()
    else:
        q_box.locator("input[type=radio]").nth(answer).check()
        q_box.locator("button.primary").click()


#: The page tops of the figures drawn (px from the top of the page).
FIGURE_TOPS_JS = """() => { const out = [];
  const walk = (v) => {
    const m = v.model;
    if (m && Array.isArray(m.renderers) && m.x_range !== undefined && v.el.isConnected) {
      const b = v.el.getBoundingClientRect();
      if (b.width > 0) out.push(b.top + window.scrollY);
    }
    if (typeof v.children === 'function') for (const c of v.children()) walk(c);
  };
  for (const r of Bokeh.index.roots) walk(r);
  return out; }"""


def _wrong_number(q: L.Question, expected: float) -> float:
    return expected * (1 + 5 * q.tolerance) + (5 * q.tolerance if q.tolerance_kind == "absolute" else 1.0)


def test_a_student_walks_the_whole_lab(browser, server_url, artifacts, tmp_path):
    net = Offline(browser, viewport={"width": 1440, "height": 900}, accept_downloads=True)
    try:
        page = net.open(server_url)
        pg = page.pg
        page.tab("Lab")
        lab = pg.locator(".lab")
        lab.wait_for()
        right = 0
        for i, step in enumerate(LAB.steps):
            pg.locator(".lab-steps button").nth(i).click()
            pg.get_by_text(f"Step {i + 1} of {len(LAB.steps)}: {step.title}").wait_for()
            pg.get_by_role("button", name="Set up this step").click()
            pg.locator(".lab-run").filter(has_text="Your run: this step's setup.").wait_for(timeout=20000)
            expected = _expected(step)
            boxes = pg.locator(".lab-questions .q")
            assert boxes.count() == len(step.questions), step.id
            for j, q in enumerate(step.questions):
                box = boxes.nth(j)
                want, _ = expected[q.id]
                if (step.id, q.id) in WRONG_TWICE:
                    for n in (1, 2):
                        _answer(box, q, _wrong_number(q, want))
                        text = _verdict(box)
                        assert NOT_YET in text and ("too high" in text or "too low" in text), text
                        box.locator(".q-feedback").evaluate("e => e.textContent = ''")
                        assert box.locator(".q-hint").is_visible() == (n == 2), (step.id, q.id, n)
                if (step.id, q.id) in WRONG_CHOICE:
                    wrong = next(k for k, o in enumerate(q.options) if not o.correct)
                    _answer(box, q, wrong)
                    text = _verdict(box)
                    assert NOT_YET in text and q.options[wrong].feedback[:30] in text, text
                    box.locator(".q-feedback").evaluate("e => e.textContent = ''")
                _answer(box, q, want)
                text = _verdict(box, timeout=30000)
                assert RIGHT in text, (step.id, q.id, want, text)
                right += 1
            # the worked answer on request (of the step's first question)
            first = boxes.nth(0)
            first.get_by_role("button", name="Show the worked answer").click()
            assert first.locator(".q-worked").is_visible()
        assert pg.locator(".lab-score").inner_text() == f"{right} of {right} questions right"

        # the progress survives a reload (a lost connection reloads the page too)
        pg.reload()
        pg.wait_for_function("() => window.Bokeh && Bokeh.documents.length > 0", timeout=30000)
        page.tab("Lab")
        pg.locator(".lab-score").filter(has_text=f"{right} of {right} questions right").wait_for()
        last = LAB.steps[-1]
        pg.get_by_text(f"Step {len(LAB.steps)} of {len(LAB.steps)}: {last.title}").wait_for()

        # export: a small JSON file of this lab's answers
        with pg.expect_download() as got:
            pg.get_by_role("button", name="Export progress (JSON)").click()
        progress = json.loads(pathlib.Path(got.value.path()).read_text(encoding="utf-8"))
        assert progress["lab"] == LAB.id and progress["format"] == "inscore-lab-progress"
        assert sum(a["correct"] is True for s in progress["steps"].values() for a in s["q"].values()) == right
        saved = pathlib.Path(got.value.path())

        # the report: one HTML file with the answers, parameter tables, figures and snippets
        pg.get_by_label("Name on the report").fill("A. <b>Student</b>")
        pg.get_by_label("Name on the report").press("Tab")
        with pg.expect_download(timeout=30000) as got:
            pg.get_by_role("button", name="Download the report (HTML)").click()
        report = pathlib.Path(got.value.path()).read_text(encoding="utf-8")
        (artifacts / "lab_report.html").write_text(report, encoding="utf-8")  # to look at
        assert f"{right} of {right} questions right" in report
        assert "A. &lt;b&gt;Student&lt;/b&gt;" in report and "<b>Student</b>" not in report
        for step in LAB.steps:
            assert f'id="step-{step.id}"' in report, step.id
        assert report.count("<h3>Parameters of the run</h3>") == len(LAB.steps)
        figures = re.findall(r'<img src="data:image/png;base64,', report)
        assert len(figures) >= len(LAB.steps), len(figures)
        assert report.count("import inscore") == len(LAB.steps)
        assert "http://" not in report.replace("http://www.w3.org", "") and "<script" not in report

        # the report opens offline: nothing in it is fetched (this context aborts any request)
        view = net.new_page()
        view.set_content(report)
        assert view.locator("img").count() == len(figures)
        assert view.evaluate("() => [...document.images].every(i => i.complete && i.naturalWidth > 0)")

        # cleared, then imported back from the exported file (the figures kept for a report go too)
        pg.once("dialog", lambda d: d.accept())
        pg.get_by_role("button", name="Clear my answers").click()
        pg.locator(".lab-score").filter(has_text=f"0 of {right} questions right").wait_for()
        pg.locator("input#lab-import").set_input_files(str(saved))
        pg.locator(".lab-score").filter(has_text=f"{right} of {right} questions right").wait_for()
        assert "Progress imported" in pg.locator(".lab-msg").inner_text()
        bad = tmp_path / "other.json"
        bad.write_text(json.dumps({**progress, "lab": "another-lab"}), encoding="utf-8")
        pg.locator("input#lab-import").set_input_files(str(bad))
        pg.locator(".lab-msg").filter(has_text="it belongs to another lab").wait_for()

        pg.add_script_tag(content=axe_source())
        shown = [p for p in pg.evaluate(PLOTS_JS) if p["width"] > 0]
        assert len(shown) == len(last.figures)  # the last step's, the other steps' hidden
        assert axe_problems(page, "Lab", shown) == []  # every figure has its text alternative too
        assert net.blocked == [] and page.errors == []
        assert view.evaluate("() => performance.getEntriesByType('resource').length") == 0
    finally:
        net.close()


def test_on_a_phone_the_lab_step_comes_first_and_axe_finds_nothing_serious(browser, server_url):
    """At 390 x 844: the step's title, text and figures come before its controls, the sidebar's
    controls are one closed section, the figures are full width, and axe-core finds no serious or
    critical violation on the tab (every figure with its text alternative)."""
    net = Offline(browser, viewport={"width": 390, "height": 844})
    try:
        page = net.open(server_url)
        pg = page.pg
        page.tab("Lab")
        step = LAB.step("task3")  # figures and controls of its own
        pg.locator(".lab-steps button").nth(LAB.steps.index(step)).click()
        title = pg.get_by_text(f"Step 3 of {len(LAB.steps)}: {step.title}")
        title.wait_for()
        for _ in range(50):
            shown = [p for p in pg.evaluate(PLOTS_JS) if p["width"] > 0]
            if len(shown) == len(step.figures):
                break
            pg.wait_for_timeout(200)
        assert len(shown) == len(step.figures), shown
        tops = pg.evaluate(FIGURE_TOPS_JS)
        controls = pg.get_by_role("heading", name="This step's controls")
        top = lambda loc: loc.evaluate("e => e.getBoundingClientRect().top + window.scrollY")  # noqa: E731
        assert top(title) < min(tops) < top(controls), (top(title), tops, top(controls))
        assert all(p["width"] >= 0.85 * 390 - 40 for p in shown), shown  # full width
        sidebar = pg.locator("details", has_text="All controls").first
        assert sidebar.count() == 1 and sidebar.get_attribute("open") is None
        pg.add_script_tag(content=axe_source())
        assert axe_problems(page, "Lab (390 px)", shown) == []
        assert net.blocked == [] and page.errors == []
    finally:
        net.close()
