"""Euclidean projection onto ``{x : A x = b, x >= 0}`` by OSQP.

Stellato, Banjac, Goulart, Bemporad & Boyd, "OSQP: an operator splitting
solver for quadratic programs", Math. Prog. Comp. 12, 637 (2020),
doi:10.1007/s12532-020-00179-2. Solution polishing (an active-set refinement
that turns the ADMM iterate into a high-accuracy KKT point) is switched on.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .validation import check_array, check_scalar, readonly
from .errors import InvalidPolytopeError, LPError, NumericalWarning
from .lp import LPStatus

__all__ = ["QPResult", "project_nonneg"]

#: OSQP status strings -> LPStatus.
_OSQP_STATUS = {
    "solved": LPStatus.OPTIMAL,
    "solved inaccurate": LPStatus.NUMERICAL,
    "primal infeasible": LPStatus.INFEASIBLE,
    "primal infeasible inaccurate": LPStatus.INFEASIBLE,
    "dual infeasible": LPStatus.UNBOUNDED,
    "dual infeasible inaccurate": LPStatus.UNBOUNDED,
    "maximum iterations reached": LPStatus.LIMIT,
    "run time limit reached": LPStatus.LIMIT,
    "interrupted": LPStatus.LIMIT,
}


@dataclass(frozen=True, eq=False)
class QPResult:
    """Outcome of the projection QP.

    Attributes
    ----------
    status : LPStatus
    x : (n,) float or None
        OSQP's (polished) point, read-only; None if it returned none.
    polished : bool
        True if OSQP's polishing step succeeded.
    iterations : int
        ADMM iterations.
    message : str
        OSQP's status string.
    backend : str
        ``"osqp"``.

    Methods
    -------
    strict() : raise LPError unless OPTIMAL.
    """

    status: LPStatus
    x: np.ndarray | None
    polished: bool
    iterations: int
    message: str
    backend: str = "osqp"

    def strict(self) -> "QPResult":
        """Return ``self`` if OPTIMAL, else raise :class:`~polytope.errors.LPError`."""
        if self.status is not LPStatus.OPTIMAL:
            raise LPError(self.status, self.message, self.backend)
        return self


def project_nonneg(A, b, x, *, eps: float = 1e-10, max_iter: int = 20000) -> QPResult:
    """Nearest point of ``{y : A y = b, y >= 0}`` to ``x``.

    Solves ``min 1/2 ||y - x||^2  s.t.  A y = b,  y >= 0`` with OSQP.

    Parameters
    ----------
    A : (m, n) sparse or dense
    b : (m,) float
    x : (n,) float, finite
    eps : float
        OSQP ``eps_abs`` and ``eps_rel``.
    max_iter : int
        OSQP iteration limit.

    Returns
    -------
    QPResult
        A status other than OPTIMAL comes with a
        :class:`~polytope.errors.NumericalWarning` if it is NUMERICAL; the
        solver itself never raises.

    Raises
    ------
    InvalidPolytopeError
        On shapes that do not match, non-finite input, ``eps <= 0`` or
        ``max_iter < 1``.
    """
    import osqp

    eps = check_scalar("eps", eps, lo=0.0, lo_open=True, error=InvalidPolytopeError)
    max_iter = check_scalar("max_iter", max_iter, kind="int", lo=1, error=InvalidPolytopeError)
    A = sp.csr_array(A, dtype=np.float64)
    m, n = A.shape
    b = check_array("b", b, shape=(m,), error=InvalidPolytopeError)
    x = check_array("x", x, shape=(n,), error=InvalidPolytopeError)
    if not np.all(np.isfinite(A.data)):
        raise InvalidPolytopeError("A must be finite, got a non-finite entry")
    # OSQP wants scipy.sparse csc_matrix (it re-converts arrays, with a warning).
    Acon = sp.csc_matrix(sp.vstack([A, sp.identity(n, format="csr")], format="csc"))
    lo = np.concatenate([b, np.zeros(n)])
    hi = np.concatenate([b, np.full(n, np.inf)])
    solver = osqp.OSQP()
    solver.setup(sp.csc_matrix(sp.identity(n, format="csc")), -x, Acon, lo, hi,
                 verbose=False, polishing=True, eps_abs=eps, eps_rel=eps,
                 max_iter=max_iter, polish_refine_iter=10)
    out = solver.solve(raise_error=False)
    message = str(out.info.status)
    status = _OSQP_STATUS.get(message, LPStatus.NUMERICAL)
    y = None
    if out.x is not None and np.all(np.isfinite(out.x)) and status not in (
            LPStatus.INFEASIBLE, LPStatus.UNBOUNDED):
        y = readonly(np.array(out.x, dtype=np.float64))
    polished = int(getattr(out.info, "status_polish", 0)) == 1
    if status is LPStatus.NUMERICAL:
        warnings.warn(f"osqp: projection QP ended {message!r}", NumericalWarning, stacklevel=2)
    return QPResult(status, y, polished, int(out.info.iter), message)
