"""The version of inscore, written once: ``pyproject.toml`` reads it (``[tool.setuptools.dynamic]``),
``inscore.__version__`` re-exports it and ``inscore --version`` prints it."""

__version__ = "0.1.0"
