"""A corpus of hostile values for the page's messages (tests/test_messages.py and the browser's
tests/browser/test_payloads_browser.py).

Each :class:`Payload` would, if it ever ran as markup, set the canary global
``window.__pwned`` to its number, and every element it would inject carries the attribute
``data-pwn`` (or a ``javascript:`` / ``pwn.invalid`` target): :data:`FIND_INJECTED_JS` finds
them in the document and in every shadow root. ``visible`` is a piece of the value that the
page must show as text where it quotes the value (within the first characters a message
quotes, free of quote characters and backslashes, which a ``repr`` may change).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["BIG", "CANARY", "CANARY_INIT_JS", "FIND_INJECTED_JS", "PAGE_TEXT_JS", "PAYLOADS", "TEXT_OF_JS",
           "Payload", "file_name_payloads", "long_payload"]

#: The global a payload sets when it runs.
CANARY = "__pwned"


@dataclass(frozen=True)
class Payload:
    """One hostile value: ``value`` as sent, ``visible`` a piece the page must show as text."""

    id: int
    kind: str
    value: str
    visible: str


PAYLOADS = (
    Payload(1, "script tag", "<script data-pwn>window.__pwned=1</script>", "<script data-pwn>"),
    Payload(2, "img onerror", '<img src=x onerror="window.__pwned=2" data-pwn>', "<img src=x onerror="),
    Payload(3, "svg onload", '<svg onload="window.__pwned=3" data-pwn>', "<svg onload="),
    Payload(4, "javascript: link", '<a href="javascript:window.__pwned=4" data-pwn>click</a>', "<a href="),
    Payload(5, "markdown javascript: link", "[click](javascript:window.__pwned=5)", "click](javascript:"),
    Payload(6, "markdown javascript: image", "![x](javascript:window.__pwned=6)", "![x](javascript:"),
    Payload(7, "markdown outside link", "[site](http://pwn.invalid/7)", "site](http://pwn.invalid"),
    Payload(8, "named entities", "&lt;script&gt;window.__pwned=8&lt;/script&gt;", "&lt;script&gt;"),
    Payload(9, "numeric entities", '&#x3C;img src=x onerror="window.__pwned=9" data-pwn&#x3E;',
            "&#x3C;img src=x"),
    Payload(10, "closes quotes and attributes", """"'><img src=x onerror="window.__pwned=10" data-pwn>""",
            "><img src=x onerror="),
    Payload(11, "iframe srcdoc", '<iframe srcdoc="<script>parent.__pwned=11</script>" data-pwn>',
            "<iframe srcdoc="),
    Payload(12, "markdown, math and an auto-firing handler",
            '**bold** `code` $x$ <details open ontoggle="window.__pwned=12" data-pwn>', "**bold** `code`"),
)

#: 100 kB: a message quotes a short prefix of it and says it was cut.
BIG = Payload(13, "100 kB", '<img src=x onerror="window.__pwned=13" data-pwn>' + "A" * 100_000,
              "<img src=x onerror=")


def long_payload(n: int, id: int = 14) -> Payload:
    """A payload of ``n`` characters (a link holds up to some 60 kB: the server's header limit)."""
    head = f'<img src=x onerror="window.__pwned={id}" data-pwn>'
    return Payload(id, f"{n // 1000} kB", head + "A" * (n - len(head)), "<img src=x onerror=")


def file_name_payloads() -> tuple[Payload, ...]:
    """The payloads that can be a file's name (no ``/``)."""
    return tuple(p for p in PAYLOADS if "/" not in p.value)


#: JavaScript run before the page's own scripts (``add_init_script``): every value a payload
#: sets the canary to is kept, in order (the canary reads as that list, ``undefined`` when none
#: ran); ``window.__pwnedReset()`` forgets them. An ``iframe`` payload sets it on its parent.
CANARY_INIT_JS = """(() => {
  const ran = [];
  Object.defineProperty(window, '__pwned', {configurable: true,
    get: () => (ran.length ? ran.slice() : undefined), set: (v) => { ran.push(v); }});
  window.__pwnedReset = () => { ran.length = 0; };
})();"""

#: JavaScript: the elements a payload injected, as short HTML, in the document and in every
#: shadow root: an element with the attribute ``data-pwn``, an event handler (``on...``) naming
#: the canary, or a target (``href``, ``src``, ``srcdoc``, ``action``, ...) that is a
#: ``javascript:`` URL, names the canary or points to ``pwn.invalid``. (An attribute that holds
#: a payload as text, such as an input's ``aria-valuetext`` set by script, injects nothing.)
FIND_INJECTED_JS = """() => {
  const found = [];
  const targets = ['href', 'src', 'srcdoc', 'action', 'formaction', 'xlink:href', 'data', 'poster'];
  const walk = (root) => {
    for (const e of root.querySelectorAll('*')) {
      for (const a of e.attributes) {
        const v = (a.value || '').toLowerCase();
        const handler = a.name.startsWith('on') && v.includes('__pwned');
        const bad = v.trim().startsWith('javascript:') || v.includes('__pwned') || v.includes('pwn.invalid');
        const target = targets.includes(a.name) && bad;
        if (a.name === 'data-pwn' || handler || target) {
          found.push(e.outerHTML.slice(0, 160));
          break;
        }
      }
      if (e.shadowRoot) walk(e.shadowRoot);
    }
  };
  walk(document);
  return found;
}"""

_TEXT = """
  const text = (n) => {
    let s = '';
    for (const c of (n.shadowRoot || n).childNodes) {
      if (c.nodeType === 3) s += c.textContent;
      else if (c.nodeType === 1 && !['STYLE', 'SCRIPT', 'LINK'].includes(c.tagName)) s += text(c);
    }
    return s;
  };"""

#: JavaScript: the visible text of the whole page, shadow roots included (no style sheets).
PAGE_TEXT_JS = "() => {" + _TEXT + "\n  return text(document.body);\n}"

#: JavaScript: the visible text (no style sheets) of every element with class ``cls`` (its
#: shadow root's, when it has one), in the document and in every shadow root.
TEXT_OF_JS = "(cls) => {" + _TEXT + """
  const out = [];
  const walk = (root) => {
    for (const e of root.querySelectorAll('*')) {
      if (e.classList.contains(cls)) out.push(text(e));
      if (e.shadowRoot) walk(e.shadowRoot);
    }
  };
  walk(document);
  return out;
}"""
