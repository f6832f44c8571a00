"""Every message the page shows, built in one place: outside values as escaped text.

A value that came from outside -- a link's query, a websocket message, an upload's name or
contents, a scenario or sweep file, an exception's text -- never reaches the page as markup.
The page's messages (the alert, the status and note lines, the Allan tab's upload output, the
Explore tab's status) are :class:`MessagePane` s, and what they show is built here:

- sentences stay plain text until they are shown (the engine's and the dashboard's
  :class:`inscore.InscoreValueError`, ``Dashboard.error``); a sentence quotes an outside value
  with :func:`quote` (its ``repr``, at most :data:`QUOTE_LIMIT` characters, and says when it
  was cut) and an outside text with :func:`clip` (at most :data:`TEXT_LIMIT` characters);
- :class:`Markup` is text already safe to put into HTML. Only the builders of this module
  make it: :func:`escape` (``html.escape`` of plain text), the app's own emphasis
  (:func:`strong`, :func:`code`, :func:`pre`) around escaped text, and :func:`html`, which
  joins parts, escaping every part that is not :class:`Markup`;
- a :class:`MessagePane` shows :class:`Markup` as it is and escapes anything else, so a
  plain string set on it by mistake is shown as text, never parsed as HTML. It is an HTML
  pane, not Markdown: ``[x](javascript:...)``, ``![x](...)``, ``*``, backticks and ``$``
  in a value show as typed, and an HTML entity typed in a value (``&lt;``) shows as typed.

Below :mod:`app.page` (which shows the dashboard's messages) and beside the tabs (the Allan
and Explore tabs show theirs): it imports only Panel, ``param`` and the standard library.
"""

from __future__ import annotations

import html as _html
from typing import Any

import panel as pn
import param

from inscore.fields import quote_value

__all__ = ["MESSAGE_CSS", "QUOTE_LIMIT", "TEXT_LIMIT", "Markup", "MessagePane", "alert", "alert_pane",
           "bind_pane", "clip", "code", "escape", "html", "message_pane", "not_allowed", "pre", "quote",
           "strong"]

#: Characters of an outside value a sentence quotes (its ``repr``); a longer one is cut.
QUOTE_LIMIT = 40
#: Characters of an outside text (an exception's message, a file's header) a message shows.
TEXT_LIMIT = 400


class Markup(str):
    """Text that is safe to put into HTML as it is: made only by this module's builders."""

    __slots__ = ()


def quote(value: Any, limit: int = QUOTE_LIMIT) -> str:
    """``value`` as a sentence quotes it (plain text): :func:`inscore.fields.quote_value`, the
    engine's, so a refusal from the engine and one from the page quote alike.

    >>> quote("x" * 100, limit=5)
    "'xxxxx'... (the first 5 of 100 characters)"
    """
    return quote_value(value, limit)


def clip(text: Any, limit: int = TEXT_LIMIT) -> str:
    """An outside text (plain) of at most ``limit`` characters; a longer one is cut and says so."""
    text = str(text)
    if len(text) <= limit:
        return text
    return f"{text[:limit]}... (the first {limit} of {len(text):,} characters)"


def not_allowed(title: str, value: Any, rule: str) -> str:
    """The refusal sentence of a value (plain text): ``"<title> = <quoted value> is not
    allowed: <rule>"``; ``value`` is quoted with :func:`quote`."""
    return f"{title} = {quote(value)} is not allowed: {rule}"


# ---------------------------------------------------------------------------- markup
def escape(text: Any) -> Markup:
    """``text`` as HTML text: ``&``, ``<``, ``>``, ``"`` and ``'`` escaped; :class:`Markup` as it is."""
    if isinstance(text, Markup):
        return text
    return Markup(_html.escape(str(text), quote=True))


def html(*parts: Any, sep: str = "") -> Markup:
    """The parts joined (by ``sep``, the app's own): :class:`Markup` kept, anything else escaped."""
    return Markup(sep.join(escape(p) for p in parts))


def strong(text: Any) -> Markup:
    """The app's bold around ``text`` (escaped)."""
    return Markup(f"<b>{escape(text)}</b>")


def code(text: Any) -> Markup:
    """Inline code (a command, a file format) around ``text`` (escaped)."""
    return Markup(f"<code>{escape(text)}</code>")


def pre(text: Any) -> Markup:
    """A block of preformatted lines (a fit's report) around ``text`` (escaped)."""
    return Markup(f"<pre>{escape(text)}</pre>")


def alert(message: str) -> Markup:
    """The dashboard's alert for sentence ``message`` (plain text: escaped)."""
    return html(message, " The plots show the last valid run.")


# ---------------------------------------------------------------------------- panes
#: The messages' look: the alert's (Panel's alert colours; the variables come with its theme),
#: and preformatted lines that wrap on a phone.
MESSAGE_CSS = """
:host(.alert) { padding: 0.75rem 1.25rem; border: 1px solid transparent; border-radius: 0.25rem; }
:host(.alert-danger) { color: var(--danger-text-color, #721c24);
  background-color: var(--danger-bg-subtle, #f8d7da); border-color: var(--danger-border-subtle, #f5c6cb); }
pre { white-space: pre-wrap; overflow-wrap: anywhere; }
"""


class MessagePane(pn.viewable.Viewer):
    """A pane of messages: shows :attr:`object` as HTML when it is :class:`Markup` (built by
    this module), and as escaped text otherwise (see the module docstring).

    ``visible`` shows or hides it; other keywords go to its ``pn.pane.HTML`` (``name``,
    ``styles``, ``margin``, ``sizing_mode``, ``css_classes``, ``stylesheets``). Its element has
    the classes ``inscore-message`` and ``inscore-<name>``.
    """

    object = param.Parameter(default="", doc="Markup of this module, or text (shown escaped).")
    visible = param.Boolean(default=True, doc="Whether the message is shown.")

    def __init__(self, object: Any = "", visible: bool = True, **kw):
        name = kw.get("name")
        kw.setdefault("sizing_mode", "stretch_width")
        own = ["inscore-message", *([f"inscore-{name}"] if name else [])]
        kw["css_classes"] = [*own, *kw.get("css_classes", [])]
        kw["stylesheets"] = [MESSAGE_CSS, *kw.get("stylesheets", [])]
        self._pane = pn.pane.HTML(escape(object), visible=visible, disable_math=True, **kw)
        super().__init__(object=object, visible=visible, **({"name": name} if name else {}))
        self.param.watch(self._sync, ["object", "visible"])

    def _sync(self, *events) -> None:
        self._pane.param.update(object=escape(self.object), visible=self.visible)

    @property
    def pane(self) -> pn.pane.HTML:
        """The HTML pane that shows the message."""
        return self._pane

    def __panel__(self) -> pn.pane.HTML:
        return self._pane


def message_pane(text: Any = "", **kw) -> MessagePane:
    """A :class:`MessagePane` (a status line, a tab's output), filling the width."""
    return MessagePane(text, **kw)


def alert_pane(text: Any = "", **kw) -> MessagePane:
    """The page's alert: a red :class:`MessagePane` (``alert alert-danger``), hidden until set."""
    kw["css_classes"] = ["alert", "alert-danger", *kw.get("css_classes", [])]
    kw.setdefault("visible", False)
    return MessagePane(text, **kw)


def bind_pane(obj: param.Parameterized, attr: str, **kw) -> MessagePane:
    """A :class:`MessagePane` that shows parameter ``attr`` of ``obj`` (text) and follows it."""
    pane = MessagePane(getattr(obj, attr), **kw)
    obj.param.watch(lambda e: setattr(pane, "object", e.new), attr)
    return pane
