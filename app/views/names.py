"""The tabs' titles and the figures a lab step may name, as a plain table (no Panel, no Bokeh).

A lab file names a step's full tab by its title and its figures as ``"<tab key>.<figure>"``
(``"estimates.est_x"``, ``"allan.gyro"``): the tab key is the view's module
(:attr:`app.views.TabView.key`), the figure a key of :mod:`app.figures.specs` for the tabs of
run figures, or the name the tab gives its own figures (:meth:`app.views.TabView.figure_names`).
The server checks a lab file against this table at start (:func:`lab_names`, given to
:func:`app.server.serve.main`), before any page exists, so it must not import the views;
``tests/test_app_lab.py`` keeps it equal to what the views say.
"""

from __future__ import annotations

__all__ = ["FIGURES", "TAB_TITLES", "figure_names", "figure_table", "lab_names"]

#: Tab key -> title, in the dashboard's order (:data:`app.views.registry.TABS`).
TAB_TITLES = {
    "estimates": "Estimates (Fig. 6-9)",
    "lab": "Lab",
    "truth": "Truth and sensors (Fig. 1-5)",
    "errors": "Errors and consistency",
    "ins": "INS drift and outages",
    "smoother": "Smoother",
    "compare": "Compare filters",
    "model": "Model",
    "step": "One step",
    "gain": "Gain and covariance",
    "innovations": "Innovations",
    "consistency": "Consistency",
    "allan": "Allan deviation",
    "explore": "Explore",
}

#: Tab key -> the figures of that tab a lab step may show.
FIGURES = {
    "estimates": ("est_x", "est_v", "est_theta", "est_b1", "est_b2"),
    "truth": ("fig1_a", "fig1_omega", "fig2_x", "fig2_v", "fig2_theta", "fig3_b1", "fig3_b2", "fig4_a",
              "fig4_x", "fig5_omega", "fig5_theta"),
    "errors": ("err_x", "err_v", "err_theta", "err_b1", "err_b2", "nees", "nis"),
    "ins": ("ins_x", "ins_theta"),
    "smoother": ("estimate", "error"),
    "compare": ("cmp_direct", "cmp_indirect", "cmp_diff"),
    "consistency": ("nees", "nis", "rmse"),
    "allan": ("accel", "gyro"),
}


def figure_names() -> tuple[str, ...]:
    """Every figure name a lab step may use, ``"<tab key>.<figure>"``."""
    return tuple(f"{key}.{name}" for key, names in FIGURES.items() for name in names)


def lab_names() -> tuple[tuple[str, ...], tuple[str, ...]]:
    """``(tab titles, figure names)`` to check a lab file against (:func:`inscore.lab.parse_lab`'s
    ``tabs`` and ``figures``; the Lab tab itself is no step's full tab)."""
    return tuple(t for k, t in TAB_TITLES.items() if k != "lab"), figure_names()


def figure_table() -> str:
    """The figure names as a Markdown table, one row per tab (docs/lab.md holds it; a test keeps
    it equal)."""
    rows = ["| tab | `tab` as written in a step | figures (`\"<key>.<figure>\"`) |", "|---|---|---|"]
    for key, figs in FIGURES.items():
        title = TAB_TITLES[key]
        rows.append(f"| {key} | {title} | {', '.join(f'`{key}.{f}`' for f in figs)} |")
    return "\n".join(rows)
