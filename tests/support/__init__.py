"""Code the tests share that is not a test, imported as ``support.<module>``:

- :mod:`support.server`: the one way to start a test server and wait for it
  (:class:`~support.server.ServerProcess`), and HTTP helpers;
- :mod:`support.client`: a Bokeh-protocol client that does what a browser tab does
  (:class:`~support.client.BokehClient`), addressing the sidebar's fields by name;
- :mod:`support.imports`: the import graph read from the source, for the layout tests.
- :mod:`support.workers`: a stand-in for the router's worker process (the router tests without processes).

The load harness the benchmarks share with the load tests is :mod:`benchmarks.load`.
"""
