"""The one exception (and the one warning) the engine raises for bad input."""

from __future__ import annotations

__all__ = ["InscoreValueError", "InscoreWarning"]


class InscoreValueError(ValueError):
    """A parameter is outside its allowed range.

    The message always names the parameter, the value given and the allowed
    range, in a sentence a student can act on. ``param`` holds the parameter's
    name (``None`` when the problem is a combination of several).
    """

    def __init__(self, message: str, param: str | None = None):
        super().__init__(message)
        self.param = param


class InscoreWarning(UserWarning):
    """The run is valid but a modelling choice distorts it (e.g. Euler's variance inflation)."""
