"""Every figure's downloads: the image as PNG or SVG, and the data it draws as CSV.

A figure's toolbar holds one "Download" action (:func:`download_tool`, a Bokeh ``CustomAction``
in place of Bokeh's ``SaveTool``): its callback opens a small menu of three buttons in the
browser (``download.js``, in every page through :data:`DOWNLOAD_SCRIPT`), which makes the file
there -- the image by BokehJS's own export of the plot (as the SaveTool does; SVG through its
SVG canvas context), the CSV from the columns of the figure's sources as the browser has them
(after the downsampling for the screen; the file's header says so). The server computes
nothing for a download and sends nothing: the figure is already in the page.

Costs per figure: one tool model, first in the toolbar (always in view); the callback (a
``CustomJS``) is shared by the figures of a session (:class:`app.figures.plots.Figures`) or made
per figure (:func:`app.figures.common.figure_for`).
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["DOWNLOAD_JS", "DOWNLOAD_SCRIPT", "DOWNLOAD_TOOLTIP", "download_callback", "download_tool",
           "with_download"]

#: The browser's side (``download.js``): ``window.inscoreFigures``.
DOWNLOAD_JS = Path(__file__).with_name("download.js").read_text()
#: The page template's ``<script>`` of :data:`DOWNLOAD_JS`.
DOWNLOAD_SCRIPT = "<script>\n" + DOWNLOAD_JS + "</script>"
#: The action's tooltip (its accessible name: Bokeh puts it in the button's ``title``).
DOWNLOAD_TOOLTIP = "Download: the figure as PNG or SVG, or the data drawn as CSV"

_CODE = "if (window.inscoreFigures) window.inscoreFigures.menu(cb_obj);"


def download_callback():
    """The ``CustomJS`` that opens the download menu of the figure whose tool calls it (shareable
    by every figure of one document)."""
    from bokeh.models import CustomJS

    return CustomJS(code=_CODE)


def download_tool(callback=None):
    """The toolbar's download action (``callback``: a :func:`download_callback` to share; a new
    one by default)."""
    from bokeh.models import CustomAction

    return CustomAction(icon="save", description=DOWNLOAD_TOOLTIP,
                        callback=callback if callback is not None else download_callback())


def with_download(fig, callback=None):
    """``fig`` (a ``bokeh.plotting`` figure) without a SaveTool and with :func:`download_tool`
    first in its toolbar (a short figure's toolbar folds its last tools behind "..."); returns
    ``fig``."""
    from bokeh.models import SaveTool

    tools = [t for t in fig.toolbar.tools if not isinstance(t, SaveTool)]
    fig.toolbar.tools = [download_tool(callback), *tools]
    return fig
