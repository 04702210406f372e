"""One front end for the linear programs of :mod:`polytope`.

Every LP in the package goes through :func:`solve_lp`, which poses

    min (or max)  c . x
    s.t.          A_eq x == b_eq,   A_ub x <= b_ub,   lb <= x <= ub

on one of three backends and returns an :class:`LPResult` whose status is one
:class:`LPStatus` whatever the backend said:

``"highs"``
    HiGHS called directly through :mod:`highspy` (dual simplex by default).
    Huangfu & Hall, Math. Prog. Comp. 10, 119 (2018),
    doi:10.1007/s12532-017-0130-5.
``"scipy"``
    :func:`scipy.optimize.linprog` with ``method="highs"`` (the copy of HiGHS
    bundled with SciPy, through SciPy's own status mapping).
``"cvxpy"``
    cvxpy with the interior-point solver CLARABEL (Goulart & Chen 2024,
    arXiv:2405.12762), i.e. an algorithm and code base independent of HiGHS,
    so that agreement is a real cross-check. Diamond & Boyd, JMLR 17, 1
    (2016).
"""

from __future__ import annotations

import enum
import warnings
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from . import highs
from .validation import check_array, readonly
from .errors import InvalidPolytopeError, LPError, NumericalWarning

__all__ = ["LPStatus", "LPResult", "BACKENDS", "solve_lp", "check_backend", "solve_lp_clarabel", "solve_highs"]

#: The LP backends understood by every function taking ``backend=``.
BACKENDS = ("highs", "scipy", "cvxpy")


class LPStatus(enum.Enum):
    """How an LP ended, whatever the backend."""

    OPTIMAL = "optimal"
    INFEASIBLE = "infeasible"
    UNBOUNDED = "unbounded"
    LIMIT = "limit"          # time / iteration limit reached
    NUMERICAL = "numerical"  # solver error, "inaccurate" or "unknown" answer


@dataclass(frozen=True, eq=False)
class LPResult:
    """Outcome of one LP.

    Attributes
    ----------
    status : LPStatus
    x : (n,) float or None
        Primal solution (read-only). Given when ``status`` is OPTIMAL, and also for LIMIT
        or NUMERICAL when the backend returned a (possibly inaccurate) point;
        None otherwise.
    fun : float
        Objective value in the caller's sense (the maximum for a
        maximisation); nan if there is no point, +inf (max) or -inf (min)
        when UNBOUNDED.
    message : str
        The backend's own message.
    backend : str
        ``"highs"``, ``"scipy"`` or ``"cvxpy"``.
    """

    status: LPStatus
    x: np.ndarray | None
    fun: float
    message: str
    backend: str

    @property
    def ok(self) -> bool:
        """True iff the status is OPTIMAL."""
        return self.status is LPStatus.OPTIMAL

    def strict(self) -> "LPResult":
        """Return ``self`` if OPTIMAL, else raise :class:`~polytope.errors.LPError`."""
        if self.status is not LPStatus.OPTIMAL:
            raise LPError(self.status, self.message, self.backend)
        return self


def check_backend(backend) -> str:
    """Validate a ``backend=`` argument; return it."""
    if backend not in BACKENDS:
        raise InvalidPolytopeError(
            f"backend must be one of {BACKENDS}, got backend={backend!r}")
    return backend


def _vec(v, name: str, n: int | None, *, allow_inf=False) -> np.ndarray:
    """``v`` as a private float64 vector of length ``n`` (a scalar is broadcast); nan refused,
    inf too unless ``allow_inf`` (bounds)."""
    arr = check_array(name, v, copy=True, allow_inf=allow_inf, error=InvalidPolytopeError)
    if arr.ndim == 0 and n is not None:
        arr = np.full(n, float(arr))
    return check_array(name, arr, ndim=1, shape=None if n is None else (n,), allow_inf=allow_inf,
                       error=InvalidPolytopeError)


def _mat(A, name: str, n: int) -> sp.csr_array:
    try:
        M = sp.csr_array(A, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise InvalidPolytopeError(f"{name} must be a 2-D float matrix, got {type(A).__name__}") from e
    if M.ndim != 2 or M.shape[1] != n:
        raise InvalidPolytopeError(f"{name} must have shape (k, {n}), got shape {M.shape}")
    if not np.all(np.isfinite(M.data)):
        raise InvalidPolytopeError(f"{name} must be finite, got a non-finite entry")
    return M


def _rows(A, b, kind: str, n: int):
    """The constraint rows ``A_kind``, ``b_kind`` checked; (0, n) and (0,) if both are None."""
    if A is None and b is None:
        return sp.csr_array((0, n)), np.zeros(0)
    if A is None or b is None:
        raise InvalidPolytopeError(f"A_{kind} and b_{kind} must be given together")
    A = _mat(A, f"A_{kind}", n)
    return A, _vec(b, f"b_{kind}", A.shape[0])


def solve_lp(c, *, A_eq=None, b_eq=None, A_ub=None, b_ub=None, lb=0.0, ub=np.inf,
             maximize: bool = False, backend: str = "highs",
             options: dict | None = None) -> LPResult:
    """Solve ``min/max c.x s.t. A_eq x = b_eq, A_ub x <= b_ub, lb <= x <= ub``.

    Parameters
    ----------
    c : (n,) float
        Objective.
    A_eq : (m_eq, n) sparse or dense, optional
    b_eq : (m_eq,) float, optional
    A_ub : (m_ub, n) sparse or dense, optional
    b_ub : (m_ub,) float, optional
    lb, ub : float or (n,) float
        Bounds on x; ``-inf`` / ``inf`` allowed. Default ``x >= 0``.
    maximize : bool
        Maximise instead of minimise; ``fun`` is then the maximum.
    backend : {"highs", "scipy", "cvxpy"}
    options : dict, optional
        Backend options: HiGHS option names for ``"highs"`` (e.g.
        ``{"primal_feasibility_tolerance": 1e-9}``), ``linprog`` options for
        ``"scipy"`` (and ``"method"``: ``"highs"`` (default), ``"highs-ds"``
        or ``"highs-ipm"``), solver keyword arguments for ``"cvxpy"``.

    Returns
    -------
    LPResult
        Never raises because of the solver: failures are statuses. A status
        NUMERICAL also emits a :class:`~polytope.errors.NumericalWarning`.

    Notes
    -----
    When a backend can only say "infeasible or unbounded" (HiGHS after
    presolve), or says "unbounded" from a dual certificate only (cvxpy), the
    same backend is asked the feasibility problem (c = 0) to decide.
    """
    backend = check_backend(backend)
    c = _vec(c, "c", None)
    n = c.shape[0]
    A_eq, b_eq = _rows(A_eq, b_eq, "eq", n)
    A_ub, b_ub = _rows(A_ub, b_ub, "ub", n)
    lb = _vec(lb, "lb", n, allow_inf=True)
    ub = _vec(ub, "ub", n, allow_inf=True)
    if np.any(lb == np.inf) or np.any(ub == -np.inf):
        raise InvalidPolytopeError("lb must be < inf and ub > -inf")

    res = _dispatch(backend, c, A_eq, b_eq, A_ub, b_ub, lb, ub, maximize, options)
    if res.status == "UNBOUNDED" and backend == "cvxpy":
        # A conic solver's "unbounded" is a dual-infeasibility certificate,
        # which does not prove that a feasible point exists: check.
        res = _Raw("AMBIGUOUS", None, np.nan, res.message)
    if res.status == "AMBIGUOUS":
        feas = _dispatch(backend, np.zeros(n), A_eq, b_eq, A_ub, b_ub, lb, ub, False, options)
        if feas.status == "OPTIMAL":
            res = _Raw("UNBOUNDED", None, np.nan, res.message + "; feasible, so unbounded")
        elif feas.status == "INFEASIBLE":
            res = _Raw("INFEASIBLE", None, np.nan, res.message + "; feasibility LP infeasible")
        else:
            res = _Raw("NUMERICAL", None, np.nan,
                       res.message + f"; feasibility LP ended {feas.status}: {feas.message}")
    status = LPStatus[res.status]
    fun = res.fun
    x = res.x
    if status in (LPStatus.INFEASIBLE, LPStatus.UNBOUNDED):
        x = None     # HiGHS may return a feasible point with "unbounded": drop it
    if status is LPStatus.UNBOUNDED:
        fun = np.inf if maximize else -np.inf
    elif x is None:
        fun = np.nan
    elif not np.isfinite(fun):
        fun = float(c @ x)
    if status is LPStatus.NUMERICAL:
        warnings.warn(f"{backend}: LP ended with a numerical problem: {res.message}",
                      NumericalWarning, stacklevel=2)
    return LPResult(status, None if x is None else readonly(np.array(x, dtype=np.float64)),
                    float(fun), res.message, backend)


@dataclass
class _Raw:
    status: str    # LPStatus member name or "AMBIGUOUS"
    x: np.ndarray | None
    fun: float
    message: str


def _dispatch(backend, c, A_eq, b_eq, A_ub, b_ub, lb, ub, maximize, options) -> _Raw:
    if c.shape[0] == 0:
        return _empty_problem(b_eq, b_ub)
    if backend == "highs":
        return solve_highs(c, A_eq, b_eq, A_ub, b_ub, lb, ub, maximize, options)
    if backend == "scipy":
        return _solve_scipy(c, A_eq, b_eq, A_ub, b_ub, lb, ub, maximize, options)
    return _solve_cvxpy(c, A_eq, b_eq, A_ub, b_ub, lb, ub, maximize, options)


def _empty_problem(b_eq, b_ub) -> _Raw:
    # No variables: feasible iff 0 == b_eq and 0 <= b_ub.
    if np.all(b_eq == 0) and np.all(b_ub >= 0):
        return _Raw("OPTIMAL", np.zeros(0), 0.0, "no variables; constraints hold at x = []")
    return _Raw("INFEASIBLE", None, np.nan, "no variables; constraints violated at x = []")


def solve_highs(c, A_eq, b_eq, A_ub, b_ub, lb, ub, maximize, options) -> _Raw:
    h = highs.new_highs(options)
    A = sp.vstack([A_eq, A_ub], format="csc")
    row_lo = np.concatenate([b_eq, np.full(b_ub.shape[0], -np.inf)])
    row_hi = np.concatenate([b_eq, b_ub])
    highs.pass_lp(h, c, A, row_lo, row_hi, lb, ub, maximize=maximize)
    name, x, fun, message = highs.run(h)
    return _Raw(name, x, fun, message)


def _solve_scipy(c, A_eq, b_eq, A_ub, b_ub, lb, ub, maximize, options) -> _Raw:
    from scipy.optimize import linprog

    sign = -1.0 if maximize else 1.0
    bounds = np.column_stack([np.where(np.isinf(lb), None, lb),
                              np.where(np.isinf(ub), None, ub)])
    kw = {}
    if A_eq.shape[0]:
        kw.update(A_eq=A_eq, b_eq=b_eq)
    if A_ub.shape[0]:
        kw.update(A_ub=A_ub, b_ub=b_ub)
    try:
        opts = dict(options or {})
        # "method" picks linprog's HiGHS solver ("highs", "highs-ds", "highs-ipm");
        # everything else goes to linprog's options
        method = opts.pop("method", "highs")
        r = linprog(sign * c, bounds=bounds, method=method, options=opts, **kw)
    except (ValueError, RuntimeError) as e:  # SciPy's own input/solver errors
        return _Raw("NUMERICAL", None, np.nan, f"linprog raised {type(e).__name__}: {e}")
    message = str(r.message)
    if r.status == 0:
        return _Raw("OPTIMAL", np.asarray(r.x, dtype=float), sign * float(r.fun), message)
    if r.status == 1:
        x = None if r.x is None else np.asarray(r.x, dtype=float)
        return _Raw("LIMIT", x, np.nan, message)
    if r.status == 2:
        return _Raw("INFEASIBLE", None, np.nan, message)
    if r.status == 3:
        return _Raw("UNBOUNDED", None, np.nan, message)
    if "unbounded or infeasible" in message.lower():
        return _Raw("AMBIGUOUS", None, np.nan, message)
    x = None if getattr(r, "x", None) is None else np.asarray(r.x, dtype=float)
    return _Raw("NUMERICAL", x, np.nan, message)


#: Tolerances asked of CLARABEL (its defaults are 1e-8): the cross-check is
#: meant to agree with simplex answers to about 1e-7 relative.
CLARABEL_OPTIONS = {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10,
                    "max_iter": 400}


def _solve_cvxpy(c, A_eq, b_eq, A_ub, b_ub, lb, ub, maximize, options) -> _Raw:
    import cvxpy as cp

    n = c.shape[0]
    x = cp.Variable(n)
    cons = []
    if A_eq.shape[0]:
        cons.append(sp.csr_matrix(A_eq) @ x == b_eq)
    if A_ub.shape[0]:
        cons.append(sp.csr_matrix(A_ub) @ x <= b_ub)
    fl = np.flatnonzero(np.isfinite(lb))
    fu = np.flatnonzero(np.isfinite(ub))
    if fl.size == n:
        cons.append(x >= lb)
    elif fl.size:
        cons.append(x[fl] >= lb[fl])
    if fu.size == n:
        cons.append(x <= ub)
    elif fu.size:
        cons.append(x[fu] <= ub[fu])
    obj = cp.Maximize(c @ x) if maximize else cp.Minimize(c @ x)
    prob = cp.Problem(obj, cons)
    opts = dict(CLARABEL_OPTIONS)
    opts.update(options or {})
    solver = opts.pop("solver", "CLARABEL")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            prob.solve(solver=solver, **opts)
        except cp.error.SolverError as e:
            return _Raw("NUMERICAL", None, np.nan, f"cvxpy/{solver} SolverError: {e}")
    status = prob.status
    message = f"cvxpy/{solver}: {status}"
    if caught:
        message += " [" + "; ".join(str(w.message) for w in caught) + "]"
    xv = None if x.value is None else np.asarray(x.value, dtype=float).reshape(n)
    val = np.nan if prob.value is None else float(prob.value)
    if status == cp.OPTIMAL:
        return _Raw("OPTIMAL", xv, val, message)
    if status == cp.INFEASIBLE:
        return _Raw("INFEASIBLE", None, np.nan, message)
    if status == cp.UNBOUNDED:
        return _Raw("UNBOUNDED", None, np.nan, message)
    if status == getattr(cp, "INFEASIBLE_OR_UNBOUNDED", "infeasible_or_unbounded"):
        return _Raw("AMBIGUOUS", None, np.nan, message)
    if status == cp.USER_LIMIT:
        return _Raw("LIMIT", xv, val, message)
    # optimal_inaccurate, infeasible_inaccurate, unbounded_inaccurate, solver_error
    return _Raw("NUMERICAL", xv, val if xv is not None else np.nan, message)


#: CLARABEL status name -> :class:`LPStatus` member name ("AMBIGUOUS": a dual
#: infeasibility certificate, which does not prove that a point exists).
_CLARABEL_STATUS = {"Solved": "OPTIMAL", "PrimalInfeasible": "INFEASIBLE",
                    "DualInfeasible": "AMBIGUOUS", "MaxIterations": "LIMIT", "MaxTime": "LIMIT"}


def solve_lp_clarabel(c, *, A_eq, b_eq, ub=None, maximize: bool = False,
                      options: dict | None = None, crossover: bool = False) -> LPResult:
    """``min/max c.x  s.t.  A_eq x = b_eq,  0 <= x <= ub`` by CLARABEL called directly.

    The interior point method of the large LPs of the hull reduction and of
    the yield stress: it factorises the sparse KKT system (LDL^T), so a few
    dense rows or columns cost little, and its answer lies in the relative
    interior of the optimal face.

    Parameters
    ----------
    c : (n,) float
    A_eq : scipy.sparse (m, n)
    b_eq : (m,) float
    ub : (n,) float or None
        Upper bounds (``inf`` for none).
    maximize : bool
    options : dict, optional
        CLARABEL settings (names of ``clarabel.DefaultSettings``) over
        :data:`CLARABEL_OPTIONS` and one thread (deterministic).
    crossover : bool
        Move the interior solution (primal and dual) to an optimal vertex
        by HiGHS' crossover, confirmed by its simplex (tolerances
        :data:`polytope.highs.GEOM_OPTIONS`); the result is that vertex.

    Returns
    -------
    LPResult
        backend ``"clarabel"`` (``"clarabel+highs"`` after a crossover);
        never raises because of the solver. A status NUMERICAL (CLARABEL's
        "almost solved", "insufficient progress", numerical errors, a
        crossover that did not end optimal) carries the inaccurate point,
        if any, and emits no warning: callers fall back to another solver.

    Notes
    -----
    Goulart & Chen, "Clarabel: an interior-point solver for conic programs
    with quadratic objectives" (2024), arXiv:2405.12762. Conic form:
    ``A_eq x + s = b_eq`` (zero cone), ``-x + s = 0`` and ``x + s = ub``
    (non-negative cone), with duals ``z``; the row duals handed to HiGHS
    are ``y = -/+ z_eq`` (minimise / maximise), the reduced costs
    ``c - A_eq^T y``.
    """
    c = np.asarray(c, dtype=np.float64)
    A_eq = sp.csc_array(A_eq, dtype=np.float64)
    b_eq = np.asarray(b_eq, dtype=np.float64)
    name, x, z, message = _clarabel(c, A_eq, b_eq, ub, maximize, options)
    backend = "clarabel"
    if crossover and name == "OPTIMAL":
        name, x, message = _crossover(c, A_eq, b_eq, ub, maximize, x, z, message)
        backend = "clarabel+highs"
    fun = float(c @ x) if x is not None else float("nan")
    return LPResult(LPStatus[name], None if x is None else readonly(x), fun, message, backend)


def _clarabel(c, A_eq, b_eq, ub, maximize, options):
    """(status name, x or None, equality duals z_eq or None, message) of CLARABEL."""
    import clarabel

    n = c.size
    fu = np.zeros(0, int) if ub is None else np.flatnonzero(np.isfinite(ub))
    blocks = [A_eq, -sp.eye_array(n, format="csc")]
    rhs = [b_eq, np.zeros(n)]
    if fu.size:
        blocks.append(sp.csc_array((np.ones(fu.size), (np.arange(fu.size), fu)), shape=(fu.size, n)))
        rhs.append(np.asarray(ub, dtype=np.float64)[fu])
    Acl = sp.csc_matrix(sp.vstack(blocks, format="csc"))
    cones = [clarabel.ZeroConeT(A_eq.shape[0]), clarabel.NonnegativeConeT(n + fu.size)]
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.max_threads = 1
    for key, value in {**CLARABEL_OPTIONS, **(options or {})}.items():
        setattr(settings, key, value)
    sign = -1.0 if maximize else 1.0
    solver = clarabel.DefaultSolver(sp.csc_matrix((n, n)), sign * c, Acl, np.concatenate(rhs),
                                    cones, settings)
    sol = solver.solve()
    name = _CLARABEL_STATUS.get(str(sol.status), "NUMERICAL")
    message = f"clarabel: {sol.status} after {sol.iterations} iterations"
    x = z = None
    if name in ("OPTIMAL", "LIMIT", "NUMERICAL"):
        x = np.asarray(sol.x, dtype=np.float64)
        # HiGHS' row duals y: c - A^T y are the reduced costs (either sense)
        z = -sign * np.asarray(sol.z, dtype=np.float64)[:A_eq.shape[0]]
        if x.shape != (n,) or not np.all(np.isfinite(x)):
            x, z, name = None, None, ("NUMERICAL" if name == "OPTIMAL" else name)
    if name == "AMBIGUOUS":
        name, message = "NUMERICAL", message + " (dual infeasible: unbounded or infeasible)"
    return name, x, z, message


def _crossover(c, A_eq, b_eq, ub, maximize, x, z, message):
    """HiGHS' crossover from an interior primal-dual pair, then its simplex: (name, vertex, message)."""
    import highspy

    n = c.size
    h = highs.new_highs(highs.GEOM_OPTIONS)
    highs.pass_lp(h, c, A_eq, b_eq, b_eq, np.zeros(n),
                   np.full(n, np.inf) if ub is None else ub, maximize=maximize)
    xp = np.clip(x, 0.0, ub) if ub is not None else np.maximum(x, 0.0)
    sol = highspy.HighsSolution()
    sol.col_value = xp
    sol.row_value = A_eq @ xp
    sol.value_valid = True
    sol.row_dual = z
    sol.col_dual = c - A_eq.T @ z
    sol.dual_valid = True
    h.crossover(sol)
    # The simplex from the crossover basis confirms optimality to the
    # tolerances (usually without a pivot).
    h.setOptionValue("solver", "simplex")
    name, xv, _, msg = highs.run(h)
    return name, xv, f"{message}; highs crossover + simplex: {msg}"
