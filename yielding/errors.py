"""Named errors and warnings of the :mod:`yielding` package."""

from __future__ import annotations


class YieldingError(Exception):
    """Base class of every error raised by :mod:`yielding`."""


class InvalidPackingError(YieldingError, ValueError):
    """A packing (arrays or file) is malformed: the message names what and where."""


class DegenerateGeometryError(YieldingError, ValueError):
    """Two centres coincide, or a contact has zero length."""


class PackingGenerationError(YieldingError, RuntimeError):
    """The packing generator could not reach the requested target."""


class EmptyNetworkError(YieldingError, ValueError):
    """A contact network has no contacts (or no non-rattler particles)."""


class InfeasibleStressError(YieldingError, ValueError):
    """No repulsive force network carries the requested stress.

    Parameters
    ----------
    tau : float
        The requested dimensionless shear stress.
    tau_min, tau_max : float
        The feasible interval of tau for this contact network.
    """

    def __init__(self, tau: float, tau_min: float, tau_max: float, detail: str = ""):
        self.tau = tau
        self.tau_min = tau_min
        self.tau_max = tau_max
        msg = (f"tau = {tau!r} is outside the feasible interval "
               f"[{tau_min:.12g}, {tau_max:.12g}] of this contact network")
        if detail:
            msg += f" ({detail})"
        super().__init__(msg)


class YieldingWarning(UserWarning):
    """Base warning class of :mod:`yielding`."""
