"""The dashboard's Bokeh figures: what each draws (:mod:`~app.figures.specs`), the run figures
made once per session and updated in place (:mod:`~app.figures.plots`), the downsampling of
their series (:mod:`~app.figures.downsample`), and what the tabs that make their own figures
share (:mod:`~app.figures.common`).

Above :mod:`app.server` (it imports only :mod:`app.server.internals`), below :mod:`app.views`
and :mod:`app.page`: it knows no tab, no session and nothing of the engine.
"""
