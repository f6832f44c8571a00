"""Shared fixtures and helpers of the test suite."""

from __future__ import annotations

import warnings

import pytest

import inscore


@pytest.fixture(autouse=True)
def _engine_warnings_are_errors():
    """An unexpected InscoreWarning fails the test (tests that expect one use pytest.warns)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", inscore.InscoreWarning)
        yield
