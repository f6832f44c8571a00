"""Scripts that print figures (run each as ``python benchmarks/NAME.py``); :mod:`benchmarks.load`,
the load harness, is imported by the load tests too."""
