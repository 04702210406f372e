"""Named errors of the :mod:`paper_figs` package."""

from __future__ import annotations


class PaperFigsError(Exception):
    """Base class of every error raised by :mod:`paper_figs`."""


class ConfigError(PaperFigsError, ValueError):
    """A run configuration or command-line option is invalid."""


class CacheError(PaperFigsError, RuntimeError):
    """The cache directory cannot be used (not writable, not a directory...)."""


class TaskError(PaperFigsError, RuntimeError):
    """A task failed; the message names the task and the cause."""
