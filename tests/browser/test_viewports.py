"""The dashboard on a laptop, a tablet and a phone, and from the keyboard (Playwright + chromium).

At every size: no horizontal scrolling, every tab header inside the screen's width (they wrap
into rows, no sideways strip; on a touch screen each at least 24 px high), every tab draws its
figures with data, and each figure is readable (on a tablet or phone: full width, one per row).
A screenshot of the first tab at every size, and of any tab found wrong, goes to
``artifacts/`` (look at them; ``scripts/screenshots.py`` takes every tab). The page may reach
nothing but the server. On the laptop (1440x900), every tab is also checked by axe-core
(WCAG 2.1 AA: no serious or critical violation, and every figure has its text alternative;
:func:`offline.axe_problems`): one walk through the tabs serves both checks.
"""

from __future__ import annotations

import pytest
from offline import (
    DEEP_JS,
    MATH_TABS,
    PLOTS_JS,
    Offline,
    axe_problems,
    axe_source,
    is_local,
    open_tab,
    tab_titles,
    typeset,
)

pytestmark = pytest.mark.browser

#: name: (width, height, a touch device with a mobile viewport).
VIEWPORTS = {"laptop": (1440, 900, False), "tablet": (768, 1024, True), "phone": (390, 844, True)}
#: The size at which every tab is also checked by axe-core.
AXE_DEVICE = "laptop"
#: Narrowest readable figure on a wide screen (px); on a tablet or phone a figure is full width.
MIN_FIGURE = 300
FULL_WIDTH = 0.85

#: JavaScript: every tab header's text and box.
_TAB_BOXES_JS = ("() => {" + DEEP_JS + """
  const out = [];
  for (const el of deep(document)) if (el.classList.contains('bk-tab')) {
    const b = el.getBoundingClientRect();
    out.push({title: el.innerText.trim(), left: b.left, right: b.right, width: b.width, height: b.height});
  }
  return out; }""")
#: Smallest touch target (px) of a tab header on a touch screen (WCAG 2.5.8: 24 px).
MIN_TARGET = 24

_FOCUSED_JS = "() => {" + DEEP_JS + """
  let a = document.activeElement;
  while (a && a.shadowRoot && a.shadowRoot.activeElement) a = a.shadowRoot.activeElement;
  if (!a || a === document.body) return null;
  const slider = a.matches('input[type=range], [role=slider]');
  const disabled = !!(a.disabled || a.closest('[disabled]') || a.getAttribute('aria-disabled') === 'true');
  const name = a.getAttribute('aria-label') || (a.labels && a.labels[0] ? a.labels[0].innerText : '');
  return {tag: a.tagName.toLowerCase(), type: a.type || '', role: a.getAttribute('role') || '', slider,
          disabled, name, value: slider ? (a.getAttribute('aria-valuenow') ?? a.value) : null}; }"""


def _header_problems(boxes: list[dict], width: int, touch: bool) -> list[str]:
    """Tab headers outside the viewport's width (a sideways strip hides them) or too small to touch."""
    out = [] if boxes else ["no tab header found"]
    for b in boxes:
        if b["width"] <= 0 or b["left"] < -1 or b["right"] > width + 1:
            out.append(f"tab header {b['title']!r} spans x = {b['left']:.0f}..{b['right']:.0f}, "
                       f"outside 0..{width}")
        if touch and b["height"] < MIN_TARGET:
            out.append(f"tab header {b['title']!r} is {b['height']:.0f} px high (< {MIN_TARGET})")
    return out


def _problems(title: str, plots: list[dict], width: int, wide: bool, math: int = 0) -> list[str]:
    out = []
    if title in MATH_TABS:
        if math < 3:
            out.append(f"{title}: {math} typeset equations (MathJax did not render the matrices)")
    elif not plots:
        out.append(f"{title}: no figure drawn")
    for p in plots:
        name = p["name"] or "(unnamed plot)"
        if p["name"].startswith("fig_") and min(p["points"], default=0) == 0:
            out.append(f"{title}: {name} is empty (points per glyph {p['points']})")
        least = MIN_FIGURE if wide else FULL_WIDTH * width
        if p["width"] < least:
            out.append(f"{title}: {name} is {p['width']:.0f} px wide (< {least:.0f})")
        if p["left"] < -1 or p["right"] > width + 1:
            out.append(f"{title}: {name} spans x = {p['left']:.0f}..{p['right']:.0f}, outside 0..{width}")
    return out


@pytest.mark.parametrize("device", list(VIEWPORTS))
def test_every_tab_fits_the_screen_and_is_filled(browser, server_url, artifacts, device):
    w, h, mobile = VIEWPORTS[device]
    net = Offline(browser, viewport={"width": w, "height": h}, is_mobile=mobile, has_touch=mobile)
    try:
        page = net.open(server_url)
        axe = device == AXE_DEVICE
        if axe:
            page.pg.add_script_tag(content=axe_source())
            assert page.pg.evaluate("() => typeof axe.run") == "function"
        problems = []
        inner = page.pg.evaluate("() => innerWidth")
        if inner != w:  # a phone lays a page without <meta name=viewport> out 980 px wide
            problems.append(f"the layout viewport is {inner} px wide on a {w} px screen "
                            "(no <meta name='viewport' content='width=device-width'>)")
        problems += _header_problems(_tab_boxes(page), inner, touch=mobile)
        titles = tab_titles(page)
        assert len(titles) >= 6, titles  # five figure tabs and Explore
        for i, title in enumerate(titles):
            plots = open_tab(page, title)  # (a tab of equations: once they are typeset)
            math = typeset(page) if title in MATH_TABS else 0
            found = len(problems)
            scroll = page.pg.evaluate("() => document.documentElement.scrollWidth")
            if scroll > inner:
                problems.append(f"{title}: the page is {scroll} px wide on a {inner} px viewport")
            problems += _problems(title, plots, w, wide=not mobile, math=math)
            if axe:
                problems += axe_problems(page, title, plots)
            if i == 0 or len(problems) > found:  # the first tab to look at, and any tab found wrong
                page.pg.screenshot(path=str(artifacts / f"viewport_{device}_{w}x{h}_tab{i}.png"),
                                   full_page=True)
        print("\n".join([f"{device} {w}x{h}:", *problems]))
        assert net.blocked == [], f"requests to other hosts: {net.blocked}"
        assert problems == []
        assert page.errors == []
    finally:
        net.close()


def _tab_boxes(page) -> list[dict]:
    """The tab headers' boxes once they are laid out (the first figures can be drawn a moment
    before the header row; bounded: 10 s)."""
    boxes: list[dict] = []
    for _ in range(50):
        boxes = page.pg.evaluate(_TAB_BOXES_JS)
        if boxes and all(b["width"] > 0 for b in boxes):
            break
        page.pg.wait_for_timeout(200)
    return boxes


def test_mathjax_comes_with_the_first_tab_of_equations_only(browser, server_url):
    """Bokeh's MathJax bundle (1.8 MB) is no part of a first visit: opening a tab of equations
    loads it, once, from this server, and the equations are typeset (app.page.lazymath)."""
    net = Offline(browser, viewport={"width": 1440, "height": 900})
    asked: list[str] = []
    net.ctx.on("request", lambda r: asked.append(r.url))
    try:
        page = net.open(server_url)
        page.pg.wait_for_timeout(500)
        assert [u for u in asked if "mathjax" in u] == [], "MathJax came with the first page"
        assert typeset(page) == 0
        open_tab(page, MATH_TABS[0])
        assert typeset(page) >= 3, f"{MATH_TABS[0]}: MathJax did not typeset the equations"
        bundle = [u for u in asked if "mathjax" in u]
        assert len(bundle) == 1 and "bokeh-mathjax" in bundle[0] and is_local(bundle[0]), bundle
        open_tab(page, MATH_TABS[1])  # (a dynamic tab: the other's content goes)
        assert typeset(page) >= 3, f"{MATH_TABS[1]}: MathJax did not typeset the equations"
        assert [u for u in asked if "mathjax" in u] == bundle  # loaded once
        assert net.blocked == [], f"requests to other hosts: {net.blocked}"
        assert page.errors == []
    finally:
        net.close()


#: JavaScript: the text of the focused tab header (None when the focus is elsewhere) and of the open one.
_TAB_FOCUS_JS = "() => {" + DEEP_JS + """
  let a = document.activeElement;
  while (a && a.shadowRoot && a.shadowRoot.activeElement) a = a.shadowRoot.activeElement;
  let open = null;
  for (const el of deep(document)) if (el.classList.contains('bk-tab') && el.classList.contains('bk-active'))
    open = el.innerText.trim();
  return {focused: a && a.classList.contains('bk-tab') ? a.innerText.trim() : null, open}; }"""


def _after_keys(page, open_title: str) -> dict:
    """The focused and open tab headers once ``open_title`` is open and its content has come
    (no click: a click would move the focus itself)."""
    for _ in range(75):
        state = page.pg.evaluate(_TAB_FOCUS_JS)
        if state["open"] == open_title and page.pg.evaluate(PLOTS_JS):
            break
        page.pg.wait_for_timeout(200)
    page.pg.wait_for_timeout(1000)  # Panel redraws the headers when a dynamic tab's content comes
    return page.pg.evaluate(_TAB_FOCUS_JS)


def test_tab_headers_open_from_the_keyboard(browser, server_url):
    """Arrow keys move between the tab headers, Enter or Space opens the focused one, and the
    focus stays on it while Panel redraws the headers (app.page.layout.PAGE_TEMPLATE)."""
    net = Offline(browser, viewport={"width": 390, "height": 844}, is_mobile=True, has_touch=True)
    try:
        page = net.open(server_url)
        titles = tab_titles(page)
        page.pg.locator(".bk-tab", has_text=titles[0]).first.focus()
        page.pg.keyboard.press("ArrowRight")
        assert page.pg.evaluate(_TAB_FOCUS_JS) == {"focused": titles[1], "open": titles[0]}
        page.pg.keyboard.press("Enter")
        assert _after_keys(page, titles[1]) == {"focused": titles[1], "open": titles[1]}
        page.pg.keyboard.press("ArrowRight")
        page.pg.keyboard.press(" ")
        assert _after_keys(page, titles[2]) == {"focused": titles[2], "open": titles[2]}
        page.pg.keyboard.press("ArrowLeft")
        assert page.pg.evaluate(_TAB_FOCUS_JS)["focused"] == titles[1]
        assert page.errors == []
    finally:
        net.close()


def _kind(f: dict) -> str:
    if f["slider"]:
        return "slider"
    return {"select": "select", "button": "button"}.get(f["tag"], f["role"] or f"{f['tag']}:{f['type']}")


def test_tab_reaches_the_controls_and_arrow_keys_move_every_enabled_slider(browser, server_url):
    net = Offline(browser, viewport={"width": 1440, "height": 900})
    try:
        page = net.open(server_url)
        page.pg.locator("body").click(position={"x": 1, "y": 1})
        kinds: set[str] = set()
        moved, stuck = [], []
        first = page.sources()
        for _ in range(60):  # Tab through the controls (the sidebar comes first)
            page.pg.keyboard.press("Tab")
            f = page.pg.evaluate(_FOCUSED_JS)
            if f is None:
                continue
            kinds.add(_kind(f))
            if f["slider"] and not f["disabled"]:
                page.pg.keyboard.press("ArrowRight")
                page.pg.wait_for_timeout(150)
                after = page.pg.evaluate(_FOCUSED_JS)
                ok = after is not None and after["slider"] and after["value"] != f["value"]
                (moved if ok else stuck).append((f["name"] or f"slider #{len(moved) + len(stuck)}",
                                                 f["value"], after and after["value"]))
        print(f"reached {sorted(kinds)}; moved by ArrowRight {moved}; did not move {stuck}")
        assert {"slider", "select", "button"} <= kinds, f"Tab reached only {sorted(kinds)}"
        assert moved, "no slider moved with ArrowRight"
        page.wait_sources(lambda s: s != first)  # and the figures follow
        assert stuck == [], f"enabled sliders that ArrowRight did not move: {stuck}"
        assert net.blocked == [], f"requests to other hosts: {net.blocked}"
        assert page.errors == []
    finally:
        net.close()
