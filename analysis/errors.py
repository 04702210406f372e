"""Named errors and warnings of the :mod:`analysis` package."""

from __future__ import annotations


class AnalysisError(Exception):
    """Base class of every error raised by :mod:`analysis`."""


class InvalidInputError(AnalysisError, ValueError):
    """An input to an analysis function is malformed."""


class FitError(AnalysisError, RuntimeError):
    """A fit could not be performed (too few points, singular design...)."""


class AnalysisWarning(UserWarning):
    """Base warning class of :mod:`analysis`."""
