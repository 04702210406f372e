"""Named errors and warnings of the :mod:`paper_figs` package."""

from __future__ import annotations


class PaperFigsError(Exception):
    """Base class of every error raised by :mod:`paper_figs`."""


class ConfigError(PaperFigsError, ValueError):
    """A run configuration or command-line option is invalid."""


class CacheError(PaperFigsError, RuntimeError):
    """The cache directory cannot be used (not writable, not a directory...)."""


class TaskError(PaperFigsError, RuntimeError):
    """A task failed; the message names the task and the cause."""


class MissingDependencyError(PaperFigsError, ImportError):
    """A figure needs a function of a lower layer that does not exist yet.

    Parameters
    ----------
    missing : tuple of str
        Dotted names that could not be resolved (``"analysis.ellipse_fit"``).
    """

    def __init__(self, missing):
        self.missing = tuple(missing)
        super().__init__("not built yet: missing " + ", ".join(self.missing))


class PaperFigsWarning(UserWarning):
    """Base warning class of :mod:`paper_figs`."""
