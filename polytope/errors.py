"""Named errors and warnings of the :mod:`polytope` package."""

from __future__ import annotations


class PolytopeError(Exception):
    """Base class of every error raised by :mod:`polytope`."""


class InvalidPolytopeError(PolytopeError, ValueError):
    """The arrays given to build a polytope are malformed (shape, NaN, inf)."""


class InfeasiblePolytopeError(PolytopeError, ValueError):
    """The polytope is empty: no x >= 0 satisfies A x = b."""


class UnboundedPolytopeError(PolytopeError, ValueError):
    """The polytope is unbounded, so it has no uniform distribution."""


class LPError(PolytopeError, RuntimeError):
    """A linear or quadratic program did not end at an optimal solution.

    Parameters
    ----------
    status : LPStatus
        The status the solver ended with.
    message : str
        The solver's own message.
    backend : str
        The backend that was used.
    """

    def __init__(self, status, message: str, backend: str):
        self.status = status
        self.message = message
        self.backend = backend
        super().__init__(f"{backend}: LP ended with status {getattr(status, 'name', status)}: {message}")


class SamplingError(PolytopeError, ValueError):
    """A sampler cannot run on this input (bad options, unbounded polytope...)."""


class StartPointError(SamplingError):
    """A starting point given to a sampler is not inside the polytope."""


class PolytopeWarning(UserWarning):
    """Base warning class of :mod:`polytope`."""


class ConvergenceWarning(PolytopeWarning):
    """A sampler run did not converge (R-hat too large or ESS too small)."""


class NumericalWarning(PolytopeWarning):
    """A solver ended with an inaccurate or uncertain answer."""
