"""The RTS smoother overlay on the Estimates, Errors and INS tabs: one switch
(``smooth``, a field of the parameter table), computed only when on, drawn lazily."""

from __future__ import annotations

import numpy as np
import pytest
from bokeh.document import Document
from bokeh.models import GlyphRenderer
from panel.io.location import Location
from panel.io.state import set_curdoc

import inscore
from app.figures import plots
from app.page.dashboard import Dashboard
from inscore.fields import FIELDS

OVERLAY_TABS = ("Estimates", "Errors", "INS drift")


def view(d: Dashboard, title: str):
    return next(v for v in d.views if v.title.startswith(title))


def open_view(d: Dashboard, title: str):
    v = view(d, title)
    d.open_tab(d.views.index(v))
    return v


def overlay_renderers(d: Dashboard) -> list[GlyphRenderer]:
    labels = {g.label for sp in d.figs.specs for g in sp.overlay}
    return [r for f in d.figs.figures.values() for r in f.renderers if r.name in labels]


def spec(d: Dashboard, key: str):
    return next(sp for sp in d.figs.specs if sp.key == key)


def at_url(search: str) -> Dashboard:
    d = Dashboard()
    d.link.location = Location(search=search)
    return d


def test_smooth_is_a_view_switch_of_the_parameter_table():
    f = FIELDS["smooth"]
    assert (f.kind, f.target, f.default, f.flag) == ("bool", "view", False, "smooth")
    assert f.help.endswith(".") and "smoother" in f.help


def test_inscore_run_smooth_is_the_tables_switch_and_keeps_its_name():
    from inscore.cli import RUN_FLAGS, build_parser

    assert RUN_FLAGS["smooth"] is FIELDS["smooth"]
    p = build_parser()
    assert p.parse_args(["run", "--smooth"]).smooth is True and p.parse_args(["run"]).smooth is False
    run = p._subparsers._group_actions[0].choices["run"]
    action = next(a for a in run._actions if "--smooth" in a.option_strings)
    assert FIELDS["smooth"].help in action.help and "default off" in action.help


@pytest.mark.parametrize("title", OVERLAY_TABS)
def test_off_the_payload_has_no_smoothed_series_and_the_smoother_does_not_run(title):
    d = Dashboard()
    v = open_view(d, title)
    payload = v.prepare(d.last)
    overlay = d.figs.overlay_sources(v.figure_keys())
    assert overlay and payload["smooth"] is False
    assert not set(overlay) & set(payload["data"]) and not set(overlay) & set(d.last.data)
    assert "smoothed" not in d.last.texts or title == "Errors"  # the Errors table has a smoothed column
    assert overlay_renderers(d) == []  # no model of the overlay was made
    for key in v.figure_keys():
        assert "smooth" not in d.figs.figures[key].html_attributes["aria-label"].lower()


@pytest.mark.parametrize("title", OVERLAY_TABS)
def test_on_the_payload_carries_the_smoothers_arrays_and_the_figures_draw_them(title):
    d = Dashboard()
    v = open_view(d, title)
    serial = d.last.serial
    d.set("smooth", True)
    assert d.state.smooth is True and d.last.serial == serial  # only a view setting changed: nothing resent
    payload = v.prepare(d.last)
    assert payload["smooth"] is True
    sim, sm = d.last.sim, inscore.smooth(d.last.est)
    assert np.array_equal(d.last.smoothed.x_s, sm.x_s)
    for key in d.figs.overlay_sources(v.figure_keys()):
        kind, _, s = key.partition("_")
        i = inscore.STATE_NAMES.index(s)
        got = payload["data"][key]
        xs, var = sm.x_s[:, i], sm.P_s[:, i, i]
        if kind in ("smooth", "smerr"):
            y = xs if kind == "smooth" else xs - getattr(sim, s)
            want = plots.line(sim.t, y, uniform=True)
            k = np.rint(got["t"].astype(float) / d.last.scenario.h).astype(int)  # samples of the run
            assert np.array_equal(got["y"], y[k].astype(np.float32)), key
        else:
            want = plots.band(sim.t, xs if kind == "smband" else None, var)
        for col, arr in want.items():
            assert np.array_equal(got[col], arr), (key, col)
        assert np.array_equal(d.figs.sources[key].data["t"], want["t"]), key  # shown, too
    with_overlay = [k for k in v.figure_keys() if spec(d, k).overlay]  # not NEES, NIS
    assert len(with_overlay) == {"Estimates": 5, "Errors": 5, "INS drift": 2}[title]
    made = overlay_renderers(d)  # the open tab's only
    assert len(made) == 2 * len(with_overlay) and all(r.visible for r in made)
    for key in with_overlay:
        fig = d.figs.figures[key]
        assert [i.label.value for i in fig.legend[0].items][-2:] == ["smoothed +-2 sigma",
                                                                    spec(d, key).overlay[1].label]
        assert "long-dashed vermillion line" in fig.html_attributes["aria-label"]
        assert fig.renderers[-1].glyph.line_dash == [10, 4]


def test_switching_off_hides_the_overlay_and_on_again_reuses_it():
    d = Dashboard()
    v = open_view(d, "INS drift")
    d.set("smooth", True)
    made = overlay_renderers(d)
    n_models = len(d.figs.figures["ins_x"].references())
    d.set("smooth", False)
    assert overlay_renderers(d) == made and not any(r.visible for r in made)
    fig = d.figs.figures["ins_x"]
    assert not any(i.visible for i in fig.legend[0].items[-2:])
    assert "smooth" not in fig.html_attributes["aria-label"].lower()
    assert v.prepare(d.last)["smooth"] is False
    d.set("smooth", True)
    assert overlay_renderers(d) == made and all(r.visible for r in made)
    assert len(d.figs.figures["ins_x"].references()) == n_models  # not a second set


def test_the_smoother_runs_once_per_run_for_every_tab_and_the_table():
    d = Dashboard()
    d.set("smooth", True)
    sm = d.last.smoothed
    for title in OVERLAY_TABS:
        open_view(d, title)
    smoother = open_view(d, "Smoother")
    assert smoother.prepare(d.last)["smoothed"] is sm and d.last.smoothed is sm
    assert "smoothed RMSE" in d.last.table
    d.set("T1", 2.0)
    assert d.last.smoothed is not sm  # a new run: a new smoother pass


def test_a_tab_opened_with_the_switch_on_gets_the_overlay_at_once():
    d = Dashboard()
    d.set("smooth", True)
    assert overlay_renderers(d) != []  # the first tab (Estimates) is open
    open_view(d, "Errors")
    err = [r for r in overlay_renderers(d) if r.data_source.name.startswith("src_smerr")]
    assert len(err) == 5 and all(len(r.data_source.data["t"]) > 0 for r in err)


def test_url_round_trip_of_smooth():
    d = at_url("?smooth=1&outage=true")
    assert d.read_url() == [] and d.state.smooth is True and d.state.outage is True
    q = d.state.query()
    assert q["smooth"] == "true"
    again = at_url(f"?smooth={q['smooth']}")
    assert again.read_url() == [] and again.state.smooth is True
    off = at_url("?smooth=0")
    assert off.read_url() == [] and off.state.smooth is False
    bad = at_url("?smooth=maybe")
    errors = bad.read_url()
    assert len(errors) == 1 and FIELDS["smooth"].label in errors[0] and bad.state.smooth is False


def test_a_new_page_without_the_switch_has_no_overlay_model():
    doc = Document()
    with set_curdoc(doc):
        d = Dashboard()
        d.__panel__().server_doc(doc)
    names = {getattr(m, "name", None) for m in doc.models}
    assert not {g.label for sp in d.figs.specs for g in sp.overlay} & names
    assert not any(str(n).startswith(("src_smooth", "src_smband", "src_smerr", "src_smeband")) for n in names)


def test_downloads_carry_the_smoothed_arrays_when_the_switch_is_on():
    d = Dashboard()
    assert "x_s" not in np.load(d.download("npz"))
    d.set("smooth", True)
    npz = np.load(d.download("npz"))
    sm = inscore.smooth(d.last.est)
    assert np.array_equal(npz["x_s"], sm.x_s) and np.array_equal(npz["P_s"], sm.P_s)
    assert "xs_b1" in d.download("csv").read().decode().splitlines()[0]
