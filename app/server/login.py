"""The class password is asked for only over an encrypted connection.

Panel's login page (``INSCORE_PASSWORD``: Panel's basic-auth provider) sends the password as
form data and every later request carries the login cookie: over plain HTTP anyone on the
same network can read both. So the login page, and the form it posts to, answer a request that
did not come over HTTPS (:func:`app.server.proxy.password_allowed`: to this server, or to a
proxy named by ``--trusted-proxy`` that says so with ``X-Forwarded-Proto: https``) with one
sentence instead (HTTP 403), unless ``--plain-http-password`` allows it: ``loopback`` (the
default) allows a browser on this machine, ``allow`` any, ``refuse`` none. The page itself
redirects to the login page without the cookie, so a student who opens the ``http://`` address
reads the sentence; the teacher's log says, once a minute, why and what to set.

:func:`login_pattern` is the route, given to Panel's server before its own login route (Tornado
takes the first route that matches): a subclass of Panel's ``BasicLoginHandler`` that checks
the request before Panel's handler runs. A request from a trusted proxy that came over HTTPS is
marked ``https`` for the handler (Tornado's ``request.protocol``), so that Panel sets its login
cookies ``Secure`` where its version does that.
"""

from __future__ import annotations

import html
import logging
import re
import time

from .proxy import TrustedProxies, client_address, is_encrypted, lower_headers, password_allowed

__all__ = ["LOGIN_PATH", "REFUSAL", "login_pattern", "refusal_page"]

log = logging.getLogger(__name__)

#: Panel's login route (its basic-auth provider's default ``login_endpoint``).
LOGIN_PATH = "/login"
#: What a student reads instead of the login page over plain HTTP (``{where}``: the address to open).
REFUSAL = ("This server asks for the class password, but this connection is not encrypted: "
           "open {where} or ask the teacher.")
#: s between two log lines about refused login pages.
LOG_EVERY = 60.0
_HOST_RE = re.compile(r"^[A-Za-z0-9.-]{1,253}$|^\[[0-9A-Fa-f:.]{2,45}\]$")


def refusal_page(host: str, prefix: str = "") -> str:
    """The page that replaces the login page over plain HTTP: one sentence, in a page that reads
    on a phone; ``host`` (the request's host name, without its port) is put in the address to
    open only if it is a plain host name or address, and escaped."""
    where = (f"https://{host}{prefix}/" if host and _HOST_RE.match(host)
             else "this page's address with https://")
    text = html.escape(REFUSAL.format(where=where))
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
            "<title>inscore: use https</title></head>"
            f"<body><main><p style=\"font: 1.1rem/1.5 sans-serif; max-width: 40rem; margin: 2rem auto; "
            f"padding: 0 1rem\">{text}</p></main></body></html>\n")


def login_pattern(mode: str, trusted: TrustedProxies, prefix: str = "") -> tuple:
    """The Tornado route ``(LOGIN_PATH, handler)`` of the login page under ``--plain-http-password``
    ``mode`` and ``--trusted-proxy`` ``trusted`` (Bokeh's server adds ``prefix`` to the path
    itself; ``prefix`` here is for the address in the sentence)."""
    from panel.auth import BasicLoginHandler

    last_log = [-LOG_EVERY]

    class LoginHandler(BasicLoginHandler):
        """Panel's login page and form, over an encrypted connection only (see the module)."""

        def prepare(self):
            req = self.request
            peer = str(req.remote_ip or "")
            headers = lower_headers(req.headers)
            if is_encrypted(peer, req.protocol, headers, trusted):
                req.protocol = "https"  # (what Tornado's xheaders would set, from a trusted peer only)
            if password_allowed(mode, peer, req.protocol, headers, trusted):
                return super().prepare()
            now = time.monotonic()
            if now - last_log[0] >= LOG_EVERY:
                last_log[0] = now
                client = client_address(peer, headers, trusted)
                relayed = "" if client == peer else f" through {peer}"
                log.warning("refused the login page to %s%s over plain HTTP (--plain-http-password %s, "
                            "--trusted-proxy %s): serve it through TLS (deploy/nginx.conf) and name the "
                            "proxy with --trusted-proxy", client, relayed, mode, trusted or "none")
            self.set_status(403)
            self.set_header("Content-Type", "text/html; charset=utf-8")
            self.set_header("Cache-Control", "no-store")
            self.finish(refusal_page(req.host_name, prefix))

    return (LOGIN_PATH, LoginHandler)
