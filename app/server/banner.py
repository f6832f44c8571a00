"""The page's connection-lost banner: when the server stops or restarts, or the network goes,
the page says so in a red banner instead of freezing silently (a document-level JS callback on
Bokeh's ``connection_lost`` event; no Panel notification area, see :mod:`app.server.serve`)."""

from __future__ import annotations

from collections.abc import Callable

__all__ = ["DISCONNECT_MESSAGE", "session_app"]

DISCONNECT_MESSAGE = ("Lost the connection to the server: your changes are no longer computed. "
                      "Reload the page when the server is back.")

_BANNER_JS = """
if (!document.getElementById('inscore-connection-lost')) {
  const d = document.createElement('div')
  d.id = 'inscore-connection-lost'
  d.setAttribute('role', 'alert')
  d.textContent = message
  d.style.cssText = 'position:fixed;top:0;left:0;right:0;z-index:100000;padding:14px 18px;' +
    'background:#b00020;color:#fff;font:600 16px system-ui,sans-serif;text-align:center;' +
    'box-shadow:0 2px 8px rgba(0,0,0,.35)'
  document.body.appendChild(d)
}
"""


def session_app(create_app: Callable[[], object]) -> Callable[[], object]:
    """``create_app`` for one session, plus a banner that says so when the connection is lost
    (server stopped or restarted, network gone): the page never just freezes silently."""
    from bokeh.models import CustomJS

    def app():
        view = create_app()
        import panel as pn

        doc = pn.state.curdoc
        if doc is not None:
            banner = CustomJS(args={"message": DISCONNECT_MESSAGE}, code=_BANNER_JS)
            doc.js_on_event("connection_lost", banner)
        return view

    app.__doc__ = create_app.__doc__
    return app
