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


class MemoryLimitError(PolytopeError, MemoryError):
    """A computation would need more memory than the limit allows.

    Raised before anything large is allocated; the message names the
    computation, the estimated bytes and the limit (see
    :func:`polytope.memory.limit_bytes`).

    Parameters
    ----------
    what : str
        The computation or array that would not fit.
    needed : float
        Estimated bytes.
    limit : float
        The limit in force (bytes).
    """

    def __init__(self, what: str, needed: float, limit: float, hint: str = ""):
        self.what = what
        self.needed = float(needed)
        self.limit = float(limit)
        self.hint = hint
        msg = (f"{what}: needs an estimated {format_bytes(needed)}, more than the memory "
               f"limit of {format_bytes(limit)}")
        if hint:
            msg += f"; {hint}"
        super().__init__(msg)

    def __reduce__(self):
        # picklable (raised in a worker process, re-raised in the caller)
        return type(self), (self.what, self.needed, self.limit, self.hint)


def format_bytes(n: float) -> str:
    """``1.5e9 -> '1.50 GB'`` (decimal units, as the limits are stated)."""
    n = float(n)
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if abs(n) >= size:
            return f"{n / size:.2f} {unit}"
    return f"{n:.0f} B"
