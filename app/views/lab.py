"""The Lab tab: the lab file's steps (:mod:`inscore.lab`), one at a time, beside their figures.

The lab is the one this process serves (:func:`app.server.serve.current_lab`: ``--lab FILE`` /
``INSCORE_LAB``, else the shipped TTK5 lab 2). Nothing of it is built until the tab opens:
the tab's header and its paragraph are all a page that never opens it pays.

What a step shows, in one component (:class:`LabPanel`, ``lab.js``) with two children:

* its text and questions (Markdown of the lab file, rendered here by :func:`render_markdown`:
  no raw HTML, no images, links only to ``http(s)``, ``mailto`` or the page itself), a button
  that sets up its scenario (every field at :func:`inscore.lab.step_values`, through the
  session's own path: one change, one run) and one that opens its full tab;
* ``figures``: a row of the step's figures per step visited, drawn as the full tabs draw
  them -- a copy per step of each figure of :mod:`app.figures.plots` on the session's own
  sources (``figs.figure(key, copy="lab-<step>")``, filled by a private
  :class:`app.views.figures.FigureView` of the step's figure ids), and a private instance of
  a tab with its own figures (:meth:`app.views.TabView.lab_build`; such a figure is one pane,
  in the row of the step that showed it last);
* ``controls``: each visited step's few controls, the session's own (``ctx.controls(names)``:
  the same values, validation and side texts as the sidebar).

A visited step's row and controls stay in the page; the page shows those of the step it
shows by a CSS rule (:func:`_shown_css`, the ``data-step`` attribute ``lab.js`` sets on the
click), so going back to a step shows its figures at once, without a message to the server.
The other steps' rows and controls are made too, hidden, one at a time from the next one on,
each :data:`AHEAD_MS` after the step shown got its data, and filled with the run once all are
made and the run stays on screen that long: a student going on, or jumping to a step, finds
its figures drawn. The next step gets each run's data with the step shown; a step's figures
are filled once per run (a revisit asks for nothing).

The questions are checked here against the run on screen (:func:`inscore.lab.check`): the
browser sends an answer (``model.send_msg``), the view asks for a rerun (``ctx.rerun()``),
:meth:`LabView.prepare` computes the verdict on the worker thread with the figures' data, and
:meth:`LabView.show` sends it back (:meth:`LabPanel.send`). A prediction locks the student's choice,
keeps the run on screen as ``before``, applies the question's ``change`` to the session's
values, and is checked on the first run that has them. Answers go nowhere but this page's
session, which keeps none of them: the browser keeps the progress (local storage), exports
and imports it, and assembles the report (``lab.js``).
"""

from __future__ import annotations

import itertools
import logging
import re
import threading
from pathlib import Path
from typing import Any

import panel as pn
import param
from panel.custom import Child
from panel.io.state import set_curdoc

from inscore.fields import FIELDS
from inscore.lab import Lab, Step, check, format_value, reproduce_snippet, step_values

from ..figures.common import ROW_CSS, figure_pane
from . import RunLike, TabContext, TabView
from .allan import AllanView
from .compare import CompareView
from .consistency import ConsistencyView
from .errors import ErrorsView
from .estimates import EstimatesView
from .figures import FigureView
from .ins import InsView
from .names import FIGURES
from .smoother import SmootherView
from .truth import TruthView

__all__ = ["TEXT", "LabPanel", "LabView", "lab_model", "render_markdown"]

log = logging.getLogger(__name__)

TEXT = (
    "**What am I looking at?** The lab, one step at a time: what to do, the figures it is about "
    "and the few controls it needs, and one to three questions checked against *your own run*. "
    "**Set up this step** sets its values (the sidebar follows); a prediction is locked in before "
    "its change runs. Your answers stay in this browser (export them to move to another one) and "
    "go into the report you download at the end.")

#: The tabs whose figures a step may show, by tab key (the figure names of :mod:`app.views.names`).
FIGURE_VIEWS: dict[str, type[TabView]] = {
    "estimates": EstimatesView, "truth": TruthView, "errors": ErrorsView, "ins": InsView,
    "compare": CompareView, "smoother": SmootherView, "consistency": ConsistencyView, "allan": AllanView}

#: ms after a step's data went out before the next step's figures are made, hidden.
AHEAD_MS = 400

#: The copy name of the lab's figures (:meth:`app.figures.plots.Figures.figure`), one copy per step.
COPY = "lab"


def _step_class(step_id: str) -> str:
    """The CSS class of a step's row of figures and of its controls (step ids are letters,
    digits, ``-`` and ``_``: :mod:`inscore.lab.format`)."""
    return f"lab-step-{step_id}"


def _shown_css(lab: Lab) -> str:
    """The stylesheet of the steps' figures and controls: a step's row shows only while the page
    shows that step (``data-step`` on the column, set by ``lab.js`` at once on a click), so going
    back to a step shows its figures without a message to the server."""
    rule = ':host(:not([data-step="{0}"])) > .{1} {{ display: none !important; }}'
    return "\n".join(rule.format(s.id, _step_class(s.id)) for s in lab.steps
                      if re.fullmatch(r"[A-Za-z0-9_-]+", s.id))


def _copy(step: Step) -> str:
    """The copy name of step ``step``'s run figures (its own: a step's figures stay in the page
    while another step is shown)."""
    return f"{COPY}-{step.id}"
#: Longest answer text the view reads from the browser (a number or an option's text).
ANSWER_LIMIT = 200
#: Checks waiting for their verdict at once (a page that floods is cut to the newest).
PENDING_LIMIT = 16
#: Messages kept in the page's inbox (:attr:`LabPanel.inbox`): more than one show sends.
INBOX = PENDING_LIMIT + 4


# ---------------------------------------------------------------------------- Markdown
_SCHEME = re.compile(r"^([a-z][a-z0-9+.-]*):", re.IGNORECASE)
_ALLOWED_SCHEMES = ("http", "https", "mailto")


def _safe_link(url: str) -> bool:
    """Whether a link may be rendered: ``http(s)``, ``mailto``, or one without a scheme (``#x``,
    ``page.html``); never ``javascript:``, ``data:``, ``vbscript:``, ``file:``."""
    bare = re.sub(r"[\x00-\x20\x7f]", "", url)  # "java\tscript:" is javascript: to a browser
    m = _SCHEME.match(bare)
    return m is None or m.group(1).lower() in _ALLOWED_SCHEMES


def _markdown_it():
    from markdown_it import MarkdownIt

    md = MarkdownIt("commonmark", {"html": False, "linkify": False, "typographer": False})
    md.disable("image")  # nothing is fetched: an image is shown as its text
    md.validateLink = _safe_link

    def link_open(renderer, tokens, idx, options, env):
        tokens[idx].attrSet("rel", "noopener noreferrer")
        tokens[idx].attrSet("target", "_blank")
        return renderer.renderToken(tokens, idx, options, env)

    md.add_render_rule("link_open", link_open)
    return md


_MD: list = []
_MD_LOCK = threading.Lock()


def render_markdown(text: str, inline: bool = False) -> str:
    """HTML of Markdown ``text`` from a lab file (the teacher's, shown to a student): CommonMark
    without raw HTML (``<script>`` shows as text), without images, and with links only to
    ``http(s)``, ``mailto`` or the page (a ``javascript:`` link stays text); links open a new
    tab. ``inline``: one paragraph's content, without the ``<p>``."""
    with _MD_LOCK:
        if not _MD:
            _MD.append(_markdown_it())
        md = _MD[0]
    out = md.renderInline(text) if inline else md.render(text)
    return out.strip()


# ---------------------------------------------------------------------------- the page's copy
def _question_model(q) -> dict:
    out = {"id": q.id, "kind": q.kind, "ask": render_markdown(q.ask), "hint": render_markdown(q.hint),
           "worked": render_markdown(q.worked),
           "options": [{"text": render_markdown(o.text, inline=True),
                        "feedback": render_markdown(o.feedback) if q.kind == "choice" else ""}
                       for o in q.options]}
    if q.kind == "numeric" or (q.kind == "prediction" and not q.options):
        out["tolerance"] = (f"within {100 * q.tolerance:g} %" if q.tolerance_kind == "relative"
                            else f"within ±{q.tolerance:g}")
    return out


def _step_model(s: Step) -> dict:
    return {"id": s.id, "title": s.title, "text": render_markdown(s.text), "tab": s.tab or "",
            "figures": list(s.figures), "controls": list(s.controls),
            "questions": [_question_model(q) for q in s.questions]}


_MODELS: dict[int, tuple[Lab, dict]] = {}


def lab_model(lab: Lab) -> dict:
    """The page's copy of ``lab``: plain JSON, every text rendered (:func:`render_markdown`); a
    choice's options without which is right (the session checks), the hints and worked answers
    with it (the page shows them when asked). Made once per lab of the process."""
    hit = _MODELS.get(id(lab))
    if hit is not None and hit[0] is lab:
        return hit[1]
    model = {"id": lab.id, "title": lab.title, "text": render_markdown(lab.text),
             "steps": [_step_model(s) for s in lab.steps]}
    if len(_MODELS) > 8:
        _MODELS.clear()
    _MODELS[id(lab)] = (lab, model)
    return model


# ---------------------------------------------------------------------------- the component
_CSS = (Path(__file__).with_name("lab.css")).read_text()


class LabPanel(pn.custom.JSComponent):
    """The Lab tab's component (``lab.js``): the steps, their questions, progress, the report.

    Messages from the browser (``model.send_msg``) go to :attr:`receiver`; the session answers
    with :meth:`send` (a verdict, a notice)."""

    lab = param.Dict(default={}, doc="The page's copy of the lab (lab_model).")
    step = param.String(default="", doc="The step shown: the browser's (its local storage), or the first.")
    run = param.Dict(default={}, doc=(
        "The run on screen: serial, the step it was prepared for, changed (the fields that differ from "
        "the step's values, as labels), params (the step's parameter table), snippet (reproduce in "
        "Python), figures (the step's figures: name, model id, title)."))
    inbox = param.List(default=[], doc=(
        "The session's last messages to the page (verdicts, notices), each numbered 'n' in the order "
        "sent: the page handles those newer than the last it handled (several sent in one hold arrive "
        "as one change)."))
    figures = Child(doc="The step's figures (a wrapping row).")
    controls = Child(doc="The step's controls (the session's).")

    _esm = Path(__file__).with_name("lab.js")
    _stylesheets = [_CSS]

    def __init__(self, receiver=None, **params):
        super().__init__(**params)
        self.receiver = receiver
        self._sent = 0

    def _handle_msg(self, data: Any) -> None:
        if self.receiver is not None:
            self.receiver(data)

    def send(self, data: dict) -> None:
        """A message to the browser: the newest of :attr:`inbox` (document thread)."""
        self._sent += 1
        self.inbox = [*self.inbox[-(INBOX - 1):], {**data, "n": self._sent}]


# ---------------------------------------------------------------------------- the tab
def _value_text(name: str, v: Any) -> str:
    f = FIELDS[name]
    if isinstance(v, bool):
        text = "on" if v else "off"
    elif isinstance(v, float):
        text = f"{v:.6g}"
    elif isinstance(v, tuple | list):
        text = " to ".join(f"{float(x):g}" for x in v)
    else:
        text = str(v)
    return f"{text} {f.unit}".strip() if f.unit and not isinstance(v, bool | str) else text


class LabView(TabView):
    """The Lab tab (see the module docstring). ``lab``: the :class:`inscore.lab.Lab` to show
    (default: :func:`app.server.serve.current_lab`, read when the tab is built).

    The context must offer, beyond :class:`app.views.TabContext`: ``figs``, ``push``,
    ``change(values, reset=False) -> list[str]`` (set the session's values as a step's button
    does; the refused ones' sentences), ``controls(names)`` (the session's controls of those
    fields) and ``open(title)`` (open a tab)."""

    title = "Lab"
    text = TEXT

    def __init__(self, lab: Lab | None = None) -> None:
        self._lab = lab
        self.ctx: TabContext | None = None
        self.panel: LabPanel | None = None
        self.step_id = ""                    # the step shown (read by prepare on the worker)
        self._lock = threading.Lock()
        self._ids = itertools.count(1)
        self._pending: dict[int, dict] = {}  # check id -> {step, question, answer[, before, target]}
        self._run = None                     # the run last shown (a prediction's "before")
        self._data_serial: dict[str, int] = {}  # step id -> the run serial its figures show
        self._doc = None                     # the session's document (None: a page in a script)
        self._fill_all = False               # the next prepare fills every step made (_ahead_later)

    @property
    def lab(self) -> Lab:
        """The lab shown."""
        if self._lab is None:
            from ..server.serve import current_lab

            self._lab = current_lab()
        return self._lab

    # ------------------------------------------------------------------ build (document thread)
    def build(self, ctx: TabContext):
        self.ctx = ctx
        doc = pn.state.curdoc
        self._doc = doc if getattr(doc, "session_context", None) is not None else None
        lab = self.lab
        self._subs: dict[str, TabView] = {}          # tab key -> its private instance (own figures)
        self._figviews: dict[tuple[str, str], FigureView] = {}  # (step, tab key) -> filler of its copies
        self._panes: dict[tuple[str, str], Any] = {}  # (step id, figure name) -> its pane
        self._rows: dict[str, Any] = {}              # step id -> the row of its figures
        self._owner: dict[int, str] = {}             # id(pane) of a tab's own figure -> the step holding it
        self._control_panes: dict[str, Any] = {}     # step id -> the session's controls
        shown = _shown_css(lab)  # the page shows the step it shows (lab.js): no message, no wait
        self.figure_row = pn.Column(sizing_mode="stretch_width", margin=0, stylesheets=[shown])
        self.control_box = pn.Column(sizing_mode="stretch_width", margin=0, stylesheets=[shown])
        first = lab.steps[0].id if lab.steps else ""
        self.panel = LabPanel(receiver=self._on_msg, lab=lab_model(lab), step=first, figures=self.figure_row,
                              controls=self.control_box, sizing_mode="stretch_width", margin=0)
        self.panel.param.watch(self._on_step, "step")
        self._show_step(first)
        return self.panel

    def _step(self, step_id: str) -> Step | None:
        for s in self.lab.steps:
            if s.id == step_id:
                return s
        return None

    def _on_step(self, event) -> None:
        """The browser shows another step: its figures and controls, then its data."""
        if self._step(event.new) is None:  # not a step of this lab: back to the one shown
            self.panel.step = self.step_id
            return
        with pn.io.hold():  # the rows and controls shown and hidden: one message, one layout
            self._show_step(event.new)
        self.ctx.rerun()

    def _show_step(self, step_id: str) -> None:
        """Show step ``step_id``'s figures and controls, made on its first visit (or ahead of it:
        :meth:`_build_ahead`); the other steps' stay in the page, hidden, so going back to a step
        draws nothing anew."""
        step = self._step(step_id)
        self.step_id = step_id
        if step is not None:
            self._build_step(step, take=True)

    def _build_step(self, step: Step, take: bool) -> None:
        """Make step ``step``'s row of figures and its controls if missing. ``take``: a tab's own
        figure shown by another step moves here (the step is shown); otherwise it stays where it
        is (the step is made ahead, hidden) and moves on the visit."""
        step_id = step.id
        row = self._rows.get(step_id)
        panes = [p for p in (self._pane(step, name) for name in step.figures) if p is not None]
        moved = [p for p in panes if self._owner.get(id(p), step_id) != step_id]
        if take:
            for p in moved:  # a tab's own figure shown by another step before: it comes here
                other = self._rows[self._owner[id(p)]]
                other.objects = [q for q in other.objects if q is not p]
            for p in panes:
                if id(p) in self._owner:
                    self._owner[id(p)] = step_id
        else:
            panes = [p for p in panes if p not in moved]
        if row is None:
            row = self._rows[step_id] = pn.Row(*panes, sizing_mode="stretch_width", margin=0,
                                              stylesheets=[ROW_CSS], css_classes=[_step_class(step_id)])
            self.figure_row.append(row)
        elif moved and take:
            row.objects = panes
        if step_id not in self._control_panes and step.controls:
            controls = self._control_panes[step_id] = self.ctx.controls(list(step.controls))
            controls.css_classes = [_step_class(step_id)]
            self.control_box.append(controls)

    def _next_step(self, step_id: str) -> Step | None:
        """The step after ``step_id`` in the lab (None after the last)."""
        ids = [s.id for s in self.lab.steps]
        i = ids.index(step_id) + 1 if step_id in ids else len(ids)
        return self.lab.steps[i] if i < len(ids) else None

    def _unmade_step(self) -> Step | None:
        """The first step after the one shown (going round) whose figures are not made yet."""
        steps = self.lab.steps
        ids = [s.id for s in steps]
        i = ids.index(self.step_id) if self.step_id in ids else -1
        for s in steps[i + 1:] + steps[:max(i, 0)]:
            if s.id not in self._rows:
                return s
        return None

    def _build_ahead(self) -> bool:
        """Make the figures and controls of the next step not made yet (:meth:`_unmade_step`),
        hidden, while the student reads this one (document thread, after this step's data is
        shown): a student going on, or jumping to a step, finds them drawn. The next step's data
        comes with each run (:meth:`prepare`); another step's when it is shown. True when
        something was made."""
        ahead = self._unmade_step()
        if ahead is None:
            return False
        with pn.io.hold():
            self._build_step(ahead, take=False)
        return True

    def _pane(self, step: Step, name: str):
        """The pane of figure ``name`` (``"<tab key>.<figure>"``) in step ``step``, made on first
        use (a copy of a run figure per step; a tab's own figure is one pane, in the step shown
        last); None for a name no tab offers (a lab file not checked against the dashboard's
        names)."""
        pane = self._panes.get((step.id, name))
        if pane is not None:
            return pane
        key, _, fig = name.partition(".")
        cls = FIGURE_VIEWS.get(key)
        if cls is None:
            log.warning("lab: step %r names figure %r, which no tab offers", step.id, name)
            return None
        if issubclass(cls, FigureView):
            if fig not in FIGURES.get(key, ()):
                log.warning("lab: step %r names figure %r, which the tab does not draw", step.id, name)
                return None
            pane = figure_pane(self.ctx.figs.figure(fig, copy=_copy(step)))
        else:
            sub = self._subs.get(key)
            if sub is None:
                sub = self._subs[key] = cls()
                sub.lab_build(self.ctx)
            if fig not in sub.figure_names():
                log.warning("lab: step %r names figure %r, which the tab does not draw", step.id, name)
                return None
            pane = sub.figure_pane(fig)
            self._owner.setdefault(id(pane), step.id)
        self._panes[(step.id, name)] = pane
        return pane

    def _fillers(self, step: Step) -> list[TabView]:
        """The views that prepare and show the step's figures: a private FigureView per tab of
        run figures (its rows: the step's copies of that tab), the private instance of a tab with
        its own figures."""
        out: list[TabView] = []
        by_key: dict[str, list[str]] = {}
        for name in step.figures:
            if (step.id, name) in self._panes:
                key, _, fig = name.partition(".")
                by_key.setdefault(key, []).append(fig)
        for key, figs in by_key.items():
            cls = FIGURE_VIEWS[key]
            if not issubclass(cls, FigureView):
                out.append(self._subs[key])
                continue
            view = self._figviews.get((step.id, key))
            if view is None:
                view = self._figviews[(step.id, key)] = cls()
                view.rows = (tuple(self.ctx.figs.figure_id(f, _copy(step)) for f in figs),)
                view.ctx = self.ctx
            out.append(view)
        return out

    # ------------------------------------------------------------------ the browser's messages
    def _on_msg(self, data: Any) -> None:
        """A message from the browser (Panel's thread for the page's events). Anything not
        understood is ignored: the page sends only what ``lab.js`` builds."""
        try:
            if not isinstance(data, dict):
                return
            action = data.get("action")
            step = self._step(data.get("step")) if isinstance(data.get("step"), str) else None
            if step is None:
                return
            if action == "setup":
                self._setup(step)
            elif action == "open":
                if step.tab:
                    self.ctx.open(step.tab)
            elif action in ("check", "predict"):
                q = next((q for q in step.questions if q.id == data.get("question")), None)
                if q is None:
                    return
                answer = data.get("answer")
                if isinstance(answer, str):
                    answer = answer[:ANSWER_LIMIT]
                elif not (isinstance(answer, int) and not isinstance(answer, bool)):
                    return
                if action == "predict" and q.kind == "prediction":
                    self._predict(step, q, answer)
                elif action == "check" and q.kind != "prediction":
                    self._queue({"step": step.id, "question": q.id, "answer": answer})
                    self.ctx.rerun()
        except Exception:  # a message never takes the page down
            log.exception("lab: a message from the page failed")

    def _notice(self, step: str, question: str, message: str) -> None:
        self.panel.send({"type": "notice", "step": step, "question": question, "message": message})

    def _queue(self, check: dict) -> int:
        with self._lock:
            cid = next(self._ids)
            self._pending[cid] = check
            while len(self._pending) > PENDING_LIMIT:
                self._pending.pop(min(self._pending))
        return cid

    def _setup(self, step: Step) -> None:
        """Set every field to the step's values (the session's own path: one run)."""
        errors = self.ctx.change(step_values(step.scenario), reset=True)
        if errors:
            self._notice(step.id, "", "The step's values were not all usable: " + " ".join(errors))

    def _predict(self, step: Step, q, answer) -> None:
        """Lock the prediction: the run on screen is ``before``; apply the change to the values."""
        before = self._run
        if before is None:
            self._notice(step.id, q.id, "The run is not ready yet: try again in a moment.")
            return
        now = {k: before.values[k] for k in FIELDS if k in before.values}
        target = {k: v for k, v in step_values(now, q.change).items() if now.get(k) != v}
        if not target:
            self._notice(step.id, q.id, "Your run already has this change: press “Set up this step” to "
                                        "start from the step's run, then predict again.")
            return
        with self._lock:  # one prediction at a time: a newer one replaces a waiting one
            for cid in [c for c, p in self._pending.items() if "before" in p]:
                del self._pending[cid]
        self._queue({"step": step.id, "question": q.id, "answer": answer, "before": before,
                     "target": target})
        errors = self.ctx.change(target)
        if errors:
            self._notice(step.id, q.id, "The change could not be made: " + " ".join(errors))

    # ------------------------------------------------------------------ prepare (worker thread)
    def prepare(self, run: RunLike) -> dict:
        step = self._step(self.step_id)
        subs: list = []
        done: set[int] = set()
        shown = [step] if step is not None else []
        ahead = self._next_step(self.step_id) if step is not None else None
        if ahead is not None and ahead.id in self._rows:
            shown.append(ahead)
        if self._fill_all:  # (the last rerun of a quiet moment: every step made)
            self._fill_all = False
            shown += [s for s in self.lab.steps if s.id in self._rows and s not in shown]
        steps = []
        for s in shown:  # each step's figures once per run: a revisit (or a step made ahead) has them
            if self._data_serial.get(s.id) == run.serial:
                continue
            steps.append(s.id)
            for v in self._fillers(s):
                if id(v) not in done:
                    done.add(id(v))
                    subs.append((v, v.prepare(run)))
        return {"step": self.step_id, "steps": steps, "run": run, "subs": subs,
                "info": self._run_info(run, step) if step is not None else {},
                "verdicts": self._verdicts(run)}

    def _run_info(self, run: RunLike, step: Step) -> dict:
        values = run.values or {}
        want = step_values(step.scenario)
        changed = [FIELDS[k].label for k in FIELDS if k in values and _differs(values[k], want[k])]
        shown = [k for k in FIELDS if k in values and (k in step.scenario or k in step.controls
                                                       or _differs(values[k], _default(k)))]
        params = [[FIELDS[k].label, _value_text(k, values[k])] for k in shown]
        seed = values.get("seed", getattr(run.sim, "seed", 0))
        snippet = reproduce_snippet(run.scenario, run.tuning, run.mode, seed,
                                    smooth=bool(values.get("smooth")))
        figures = []
        for name in step.figures:
            pane = self._panes.get((step.id, name))
            if pane is not None:
                fig = pane.object
                figures.append({"name": name, "id": fig.id, "title": getattr(fig.title, "text", "") or name})
        return {"serial": run.serial, "step": step.id, "changed": changed, "params": params,
                "snippet": snippet, "figures": figures}

    def _verdicts(self, run: RunLike) -> list[dict]:
        with self._lock:
            pending = dict(self._pending)
        out = []
        for cid, p in pending.items():
            step = self._step(p["step"])
            q = next((q for q in step.questions if q.id == p["question"]), None) if step else None
            if q is None:
                continue
            before = p.get("before")
            if before is not None:  # a prediction: on the first run that has its change
                if run.serial == before.serial or any(_differs(run.values.get(k), v) for k, v in
                                                      p["target"].items()):
                    continue
            try:
                v = check(q, p["answer"], run, before)
                expected = None if v.expected is None else format_value(v.expected)
                out.append({"id": cid, "type": "verdict", "step": p["step"], "question": q.id,
                            "correct": bool(v.correct), "message": v.message, "expected": expected,
                            "serial": run.serial})
            except Exception as exc:  # a lab file's expression that fails on this run
                log.exception("lab: checking %s/%s failed", p["step"], q.id)
                out.append({"id": cid, "type": "verdict", "step": p["step"], "question": q.id,
                            "correct": False, "expected": None, "serial": run.serial,
                            "message": ("This answer could not be checked on this run "
                                        f"({type(exc).__name__}).")})
        return out

    # ------------------------------------------------------------------ show (document thread)
    def show(self, payload: dict) -> None:
        run = payload["run"]
        for view, p in payload["subs"]:  # the run on screen: right for any step, shown or not
            view.show(p)
        for sid in payload["steps"]:
            self._data_serial[sid] = run.serial
        if payload["step"] == self.step_id and payload["info"]:
            self.panel.run = payload["info"]
        self._run = run
        for v in payload["verdicts"]:
            with self._lock:
                if self._pending.pop(v["id"], None) is None:
                    continue  # delivered already
            self.panel.send(v)
        if payload["step"] == self.step_id:
            self._ahead_later()

    def _ahead_later(self) -> None:
        """:data:`AHEAD_MS` after this step's data went out (so the browser paints this step
        first), and only if the run and the step shown are still the same: make a step ahead
        (:meth:`_build_ahead`) and rerun; the next step gets the run's data with it (this step's
        is there already), and the rerun's show makes the following one, until every step is
        made. Then once more: the steps made but not filled for this run get its data (a step
        jumped to shows it at once). Without a served document (a page in a script), only the
        next step, at once."""
        unmade = self._unmade_step() is not None
        serial = getattr(self._run, "serial", None)
        if not unmade and all(self._data_serial.get(sid) == serial for sid in self._rows):
            return
        step_id = self.step_id

        def make() -> None:
            if self.step_id != step_id or getattr(self._run, "serial", None) != serial:
                return  # the student moved on, or a new run came: its show schedules again
            if self._build_ahead():
                self.ctx.rerun()
            elif not unmade:
                self._fill_all = True  # read by the rerun's prepare
                self.ctx.rerun()

        if self._doc is None:  # (a page in a script or a notebook: only the next step, at once)
            nxt = self._next_step(step_id)
            if nxt is not None and nxt.id not in self._rows:
                make()
            return

        async def later() -> None:  # a coroutine: Bokeh 3.10 runs a plain function off the loop
            with set_curdoc(self._doc):
                make()

        try:
            self._doc.add_timeout_callback(later, AHEAD_MS)
        except Exception:  # the session closed meanwhile: nothing to make
            log.debug("lab: the step ahead was not made (session closed)", exc_info=True)


def _default(name: str) -> Any:
    f = FIELDS[name]
    return tuple(f.default) if f.kind == "range" else f.default


def _differs(a: Any, b: Any) -> bool:
    """Whether two field values differ (a range as a tuple or a list; numbers by value)."""
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        return len(a) != len(b) or any(float(x) != float(y) for x, y in zip(a, b, strict=False))
    if isinstance(a, bool) or isinstance(b, bool):
        return a is not b and a != b
    if isinstance(a, int | float) and isinstance(b, int | float):
        return float(a) != float(b)
    return a != b
