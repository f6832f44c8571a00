"""The class server: what runs the dashboard for a class, whatever the page is.

- :mod:`~app.server.serve`: the settings (flags, environment, defaults), the health check and
  the start of Panel's server with a page factory it is given;
- :mod:`~app.server.router` and :mod:`~app.server.worker`: one server process per core
  behind one port, a session's websocket on the process that built its page;
- :mod:`~app.server.pool`: pages built ahead while the server is quiet
  (:mod:`~app.server.activity`: when it last was not);
- :mod:`~app.server.scheduler`: the process's compute pool, sized by one setting, and each
  session's latest-wins runs;
- :mod:`~app.server.compression`, :mod:`~app.server.banner`, :mod:`~app.server.hooks` (metrics,
  the test fault hook), :mod:`~app.server.session` (per-session hooks, the document -> page
  registry);
- :mod:`~app.server.upload`: a recording's streamed HTTP upload, authorised by the page's
  session and handed to what that session's page registered (the document -> receiver registry);
- :mod:`~app.server.proxy` (who the client is behind a trusted reverse proxy, and whether it came
  over HTTPS) and :mod:`~app.server.login` (the class password asked for over HTTPS only);
- :mod:`~app.server.internals`: every use of a library's private names.

The bottom layer of :mod:`app`: it imports nothing of :mod:`app.figures`, :mod:`app.views` or
:mod:`app.page` (the page factory is passed in by :mod:`app.dashboard`); everything above may
import it.
"""
