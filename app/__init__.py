"""The inscore dashboard (Panel + Bokeh): :func:`app.dashboard.create_app` makes one session's page."""
