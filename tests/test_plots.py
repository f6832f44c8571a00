"""The dashboard's figures (app.figures.plots): outage shading, colours, contrast, text alternatives,
weight."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from bokeh import colors
from bokeh.document import Document
from bokeh.models import BoxAnnotation, Column, GlyphRenderer, WheelZoomTool

from app.figures import plots

BOUNDS = ((0.83, 12.8), (0.05, 7.38))
KEYS = [sp.key for sp in plots.specs(*BOUNDS)]
FIRST_TAB = ("est_x", "est_v", "est_theta", "est_b1", "est_b2")


def _luminance(color: str) -> float:
    hexa = color if color.startswith("#") else getattr(colors.named, color).to_hex()
    rgb = [int(hexa[i:i + 2], 16) / 255 for i in (1, 3, 5)]
    lin = [c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4 for c in rgb]
    return 0.2126 * lin[0] + 0.7152 * lin[1] + 0.0722 * lin[2]


def contrast(a: str, b: str = "#ffffff") -> float:
    """WCAG 2.1 contrast ratio of two colours."""
    la, lb = sorted((_luminance(a), _luminance(b)), reverse=True)
    return (la + 0.05) / (lb + 0.05)


def shaded(fig) -> list[tuple[float, float]]:
    return [(b.left, b.right) for b in fig.center if isinstance(b, BoxAnnotation) and b.visible]


@pytest.fixture
def figs():
    return plots.Figures(*BOUNDS)


def test_every_outage_window_is_shaded_in_every_figure(figs):
    doc = Document()
    early = [figs.figure(k) for k in FIRST_TAB]  # made and shown before the outages arrive
    doc.add_root(Column(children=early))
    windows = [(10.0, 20.0), (40.0, 60.0), (70.0, 75.5)]
    figs.update({}, windows)
    late = [figs.figure(k) for k in KEYS]         # made afterwards: they get the windows too
    assert all(shaded(f) == windows for f in late)
    boxes = [b for f in early for b in f.center if isinstance(b, BoxAnnotation)]
    assert len(boxes) == 3 * len(early) and all(b.document is doc for b in boxes)  # in the live document
    figs.update({"x": plots.line(np.arange(3.0), np.ones(3))})  # data only: the shading stays
    assert all(shaded(f) == windows for f in late)
    figs.update({}, [(5, 6)])
    assert all(shaded(f) == [(5.0, 6.0)] for f in late)
    figs.update({}, ())
    assert all(shaded(f) == [] for f in late)


def test_colours_are_okabe_ito_and_no_two_series_differ_by_colour_alone(figs):
    palette = {c.upper() for c in plots.OKABE_ITO.values()}
    assert len(palette) == 8 and "#0072B2" in palette and "#D55E00" in palette
    for key in KEYS:
        fig = figs.figure(key)
        looks = []
        for r in fig.renderers:
            g = r.glyph
            color = g.fill_color if type(g).__name__ == "VArea" else g.line_color
            assert color.upper() in palette, (key, color)
            if type(g).__name__ != "VArea":
                assert contrast(color) >= 3.0, (key, color)  # WCAG 1.4.11: graphics >= 3:1
                looks.append((type(g).__name__, tuple(g.line_dash) if hasattr(g, "line_dash") else ()))
        for a, b in itertools.combinations(looks, 2):
            assert a != b, (key, looks)  # style (marker or dash) tells them apart, not only colour


def test_truth_measurement_and_estimate_keep_one_style_each(figs):
    def dash(key, label):
        r = next(r for r in figs.figure(key).renderers if r.name == label)
        return r.glyph.line_color, tuple(r.glyph.line_dash)

    truth, estimate = dash("est_x", "true"), dash("est_x", "estimate")
    assert truth != estimate and truth[1] == () and estimate[1] != ()
    assert dash("fig4_a", "true a") == truth and dash("est_b2", "estimate") == estimate
    measured = dash("fig4_a", "IMU a_m")
    assert measured[1] not in (truth[1], estimate[1])


def test_every_text_drawn_has_a_contrast_of_at_least_4_5(figs):
    for key in KEYS:
        fig = figs.figure(key)
        assert fig.background_fill_color == fig.border_fill_color == "#ffffff"
        for model in fig.references():
            for name in model.properties():
                if name.endswith("text_color"):
                    value = getattr(model, name)
                    if isinstance(value, str):
                        assert contrast(value) >= 4.5, (key, type(model).__name__, name, value)


def test_every_figure_has_a_title_and_a_text_alternative_that_follows_the_run(figs):
    for sp in figs.specs:
        fig = figs.figure(sp.key)
        text = figs.summary(sp.key)
        assert fig.title.text == sp.title and text.startswith(sp.title + ".")
        assert all(g.label in text for g in sp.glyphs) and "No data yet." in text
        assert fig.html_attributes == {"role": "figure", "aria-label": text}
    t = np.linspace(0.0, 100.0, 1001)
    figs.update({"x": plots.line(t, 2 * t), "est_x": plots.line(t, 2 * t + 1),
                 "band_x": plots.band(t, 2 * t, np.full(t.size, 0.25))}, [(40, 60)])
    text = figs.summary("est_x")
    assert "Time 0 to 100 s." in text and "true: 0 to 200 m." in text and "estimate: 1 to 201 m." in text
    assert "dashed blue line: estimate" in text and "no aiding from 40 to 60 s" in text
    assert figs.figure("est_x").html_attributes["aria-label"] == text
    assert "no aiding from 40 to 60 s" in figs.figure("nees").html_attributes["aria-label"]
    assert "chi-square band" in figs.summary("nees") and "logarithmic" in figs.summary("nees")


def test_the_first_tab_is_light(figs):
    doc = Document()
    doc.add_root(Column(children=[figs.figure(k) for k in FIRST_TAB]))
    assert len(doc.models) <= 200  # 307 with bokeh.plotting.figure and every source made at once
    for fig in figs.figures.values():
        assert not fig.select({"type": WheelZoomTool})
        assert fig.toolbar.active_drag is None  # a finger on a figure scrolls the page
        for r in fig.select({"type": GlyphRenderer}):
            assert r.selection_glyph is None and r.nonselection_glyph is None and r.muted_glyph is None


def test_sources_list_every_key_and_are_made_once(figs):
    every = set(figs.sources_of(KEYS)) | set(figs.overlay_sources(KEYS))  # with the smoother overlay's
    assert set(figs.sources) == every and len(figs.sources) == len(set(figs.sources))
    src = figs.sources["band_x"]
    assert src is figs.sources["band_x"] and src.name == "src_band_x" and set(src.data) == {"t", "lo", "hi"}
    assert figs.sources.get("no such key") is None
    assert set(figs.empty("x")) == {"t", "y"} and set(plots.empty_columns("band")) == {"t", "lo", "hi"}


def test_an_update_sends_only_the_sources_and_columns_that_changed(figs):
    """A source whose columns equal the new ones gets no event; of the others, only the columns
    that differ travel (one ColumnDataChanged naming them); other names or every column new:
    the whole data is set. NaN counts as equal to NaN (a diverged estimate stays diverged)."""
    from bokeh.document.events import ColumnDataChangedEvent

    doc = Document()
    doc.add_root(Column(children=[figs.figure(k) for k in FIRST_TAB]))
    t = np.linspace(0.0, 100.0, 1001)
    first = {"x": plots.line(t, 2 * t), "band_x": plots.band(t, 2 * t, np.full(t.size, 0.25)),
             "est_x": plots.line(t, np.where(t > 50, np.nan, t))}
    figs.update(first)
    events = []  # the sources' events (a figure's text alternative follows its data)
    doc.on_change(lambda e: events.append(e) if getattr(e, "model", None) in figs.sources.values() else None)
    again = {k: {c: v.copy() for c, v in cols.items()} for k, cols in first.items()}  # equal, not the same
    figs.update(again)
    assert events == []
    wider = plots.band(t, 2 * t, np.full(t.size, 1.0))
    assert np.array_equal(wider["t"], first["band_x"]["t"])  # a band's bin times never change
    figs.update({**again, "band_x": wider})
    [e] = events
    assert isinstance(e, ColumnDataChangedEvent) and e.model is figs.sources["band_x"]
    assert set(e.cols) == {"lo", "hi"}
    assert all(np.array_equal(figs.sources["band_x"].data[c], wider[c]) for c in wider)
    events.clear()
    figs.update({"x": plots.line(t, 3 * t + 1)})  # the same times: y alone
    [e] = events
    assert e.model is figs.sources["x"] and e.cols == ["y"]
    events.clear()
    figs.update({"x": plots.line(t / 2, t)})  # every column new: the data is set
    [e] = events
    assert e.model is figs.sources["x"] and e.attr == "data" and e.cols is None
    assert plots.changed_columns({"t": t}, {"t": t, "y": t}) is None  # other names
    assert plots.changed_columns({"t": [1.0]}, {"t": [1.0]}) is None  # not arrays: set again
    assert plots.same_array(np.array([1.0, np.nan]), np.array([1.0, np.nan]))
    assert not plots.same_array(np.zeros(2, np.float32), np.zeros(2))
