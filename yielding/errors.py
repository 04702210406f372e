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


class PackingWarning(YieldingWarning):
    """A doubtful packing or network: a box that may be wrong, most grains rattlers, no contacts."""


class InvalidStressError(YieldingError, ValueError):
    """A requested stress (tau, or a 2x2 stress tensor) is not a finite real
    number / a finite symmetric 2x2 array: the message names the argument and value."""


class InvalidNetworkError(YieldingError, ValueError):
    """An object passed as a contact network lacks a field or has inconsistent
    fields (shapes, indices of removed rattlers, non-unit normals...)."""


class EmptyForceSpaceError(YieldingError, ValueError):
    """No repulsive force network balances every grain and carries the isotropic
    stress sigma_xx = sigma_yy = 1/2 (the force space F itself is empty), so no
    shear stress tau is feasible at all."""


class InvalidOptionError(YieldingError, ValueError):
    """A keyword option (tolerance, backend list...) has a bad value: the
    message names the option and the value."""


class InvalidTypeError(YieldingError, TypeError):
    """An argument has the wrong type (e.g. ``contact_network`` given something
    that is not a :class:`~yielding.Packing`): the message names the argument
    and the type received."""


class InvalidContactsError(InvalidNetworkError):
    """A contact list given by the caller (:meth:`ContactNetwork.from_contacts`)
    is malformed: wrong shapes, non-finite numbers, bad boundary indices. The
    subclasses name the commonest problems of the pairs themselves."""


class ContactIndexError(InvalidContactsError, IndexError):
    """A contact names a grain index outside ``[0, N)``."""


class SelfContactError(InvalidContactsError):
    """A contact joins a grain to itself (``i == j``)."""


class DuplicateContactError(InvalidContactsError):
    """The same contact is listed twice (as ``(i, j)`` twice, or as ``(i, j)`` and ``(j, i)``)."""


class InvalidFileError(InvalidPackingError):
    """A file (packing or force networks) is malformed.

    Parameters
    ----------
    path : str or path-like
        The file.
    line : int or None
        1-based line number of the problem (None when it concerns the whole
        file or a binary archive).
    problem : str
        What is wrong.
    """

    def __init__(self, path, line, problem: str):
        self.path = str(path)
        self.line = None if line is None else int(line)
        self.problem = str(problem)
        where = self.path if self.line is None else f"{self.path}: line {self.line}"
        super().__init__(f"{where}: {self.problem}")

    def __reduce__(self):
        return (type(self), (self.path, self.line, self.problem))


class DEMUnavailableError(YieldingError, ImportError):
    """The optional DEM engine (LAMMPS from the package index, with its MPI runtime) cannot be
    loaded: install the extra with ``pip install -e ".[dem]"``."""
