r"""Polytopes in standard form, :math:`P = \{x \in \mathbb{R}^n : A x = b,\ x \ge 0\}`.

The geometry (affine hull, dimension, implicit equalities, Chebyshev centre,
coordinate ranges) is computed by linear programming and one rank-revealing
QR factorisation; nothing here knows about grains.

References
----------
.. [1] Fukuda, "Polyhedral computation", ETH lecture notes (2020), ch. 7
   (implicit equalities and the affine hull of a polyhedron),
   doi:10.3929/ethz-b-000426218.
.. [2] Boyd & Vandenberghe, "Convex Optimization" (2004), sec. 8.5.1
   (Chebyshev centre of a polyhedron by one LP).
.. [3] Businger & Golub, "Linear least squares solutions by Householder
   transformations", Numer. Math. 7, 269 (1965), doi:10.1007/BF01436084
   (QR with column pivoting as a rank-revealing factorisation).
.. [4] Stellato et al., "OSQP: an operator splitting solver for quadratic
   programs", Math. Prog. Comp. 12, 637 (2020), doi:10.1007/s12532-020-00179-2.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg  # noqa: F401  (sp.linalg.norm)

from . import _highs
from .errors import InfeasiblePolytopeError, InvalidPolytopeError, LPError, NumericalWarning
from .lp import LPResult, LPStatus, check_backend, solve_lp
from .qp import project_nonneg

__all__ = ["Polytope", "AffineHull", "ChebyshevResult", "FacetBounds", "ProjectionResult",
           "OptimalFace"]

#: HiGHS tolerances for the LPs that decide the geometry (defaults are 1e-7):
#: a coordinate is declared free when it exceeds ``tol`` (default 1e-7 of the
#: typical coordinate), which must stay well above the feasibility slack.
_GEOM_OPTIONS = {"primal_feasibility_tolerance": 1e-9, "dual_feasibility_tolerance": 1e-9}

#: Relative tolerance on |R_kk| / |R_00| of the pivoted QR, as in
#: ``numpy.linalg.matrix_rank`` (max(shape) * eps), times 10 for safety
#: against the slightly weaker rank revelation of pivoted QR versus SVD.
_RANK_RTOL_FACTOR = 10.0

#: Above this many columns the from-scratch LPs of the reduction (first
#: implicit-equality round, Chebyshev centre) go to HiGHS' interior point
#: solver (IPX) instead of the dual simplex.
_IPM_MIN_COLS = 1000

#: HiGHS simplex_strategy after a cost change (4: primal simplex, the basis
#: being primal feasible).
_WARM_STRATEGY = 4


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class AffineHull:
    r"""The affine hull of a polytope ``P = {x : A x = b, x >= 0}``.

    ``aff P = {x : A x = b, x[~free] = 0} = x0 + range(basis)``.

    Attributes
    ----------
    n : int
        Ambient dimension.
    free : (n,) bool
        False for the implicit equalities: coordinates equal to 0 on all of P.
    x0 : (n,) float
        A point of the relative interior (the Chebyshev centre within the
        hull when it is bounded); ``x0[~free] == 0``. nan if P is empty.
    basis : (n, D) float
        Orthonormal columns spanning ``{d : A d = 0, d[~free] = 0}``; rows of
        implicit zeros are 0.
    rank : int
        Rank of ``A[:, free]``.
    dim : int
        ``D = n_free - rank``; 0 for a single point, -1 if P is empty.
    row_norms : (n,) float
        ``||basis[i, :]||``: the distance, within the hull, from a point x to
        the facet ``x_i = 0`` is ``x_i / row_norms[i]``. 0 on implicit zeros
        (and on coordinates constant over P).
    A_red : scipy.sparse.csr_array (rank, n_free)
        Linearly independent rows of ``A[:, free]``, each scaled to unit
        Euclidean norm, in the pivot order of the QR.
    b_red : (rank,) float
        The matching entries of b, scaled with their rows.
    empty : bool
    scale : float
        Typical size of a positive coordinate of P (median of the positive
        entries of a feasible vertex); the unit of the tolerances.
    rows : (rank,) int
        Indices into the rows of A of the rows kept in ``A_red``.
    n_lp : int
        LPs solved to find the implicit equalities.
    timings : dict
        CPU seconds of the three steps ``"implicit"``, ``"qr"``, ``"x0"``.
    """

    n: int
    free: np.ndarray
    x0: np.ndarray
    basis: np.ndarray
    rank: int
    dim: int
    row_norms: np.ndarray
    A_red: sp.csr_array
    b_red: np.ndarray
    empty: bool
    scale: float
    rows: np.ndarray
    n_lp: int
    # R factor (rank, rank) of the pivoted QR, A_red^T = Q1 R11, so that
    # A_red A_red^T = R11^T R11 (least-squares corrections without Q1).
    _R11: np.ndarray = field(repr=False)
    # Coordinates seen at (numerically) 0 in some feasible LP solution.
    _zero_seen: np.ndarray = field(repr=False)
    #: CPU seconds of the steps ("implicit", "qr", "x0"), for benchmarks.
    timings: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def n_free(self) -> int:
        """Number of free coordinates."""
        return int(self.free.sum())

    @property
    def implicit_zeros(self) -> np.ndarray:
        """(k,) int: indices of the coordinates that are 0 on all of P."""
        return np.flatnonzero(~self.free)

    def resync(self, x) -> np.ndarray:
        """Orthogonal projection of x (n,) onto the affine hull.

        Parameters
        ----------
        x : (n,) float

        Returns
        -------
        (n,) float
            ``x`` moved the least Euclidean distance to satisfy ``A x = b``
            and ``x[~free] = 0`` (to rounding). Non-negativity is not enforced.
        """
        if self.empty:
            raise InfeasiblePolytopeError("the polytope is empty: it has no affine hull")
        x = np.array(x, dtype=np.float64, copy=True)
        out = np.zeros(self.n)
        xf = x[self.free]
        if self.rank:
            # x <- x - A^T (A A^T)^{-1} (A x - b) with A A^T = R^T R; a second
            # pass (iterative refinement) brings the residual to rounding.
            for _ in range(2):
                z = sla.solve_triangular(self._R11, self.A_red @ xf - self.b_red, trans="T",
                                         check_finite=False)
                xf = xf - self.A_red.T @ sla.solve_triangular(self._R11, z, check_finite=False)
        out[self.free] = xf
        return out


@dataclass(frozen=True, eq=False)
class ChebyshevResult:
    """Centre and radius of the largest ball in P within its affine hull.

    Attributes
    ----------
    center : (n,) float
        nan-free whenever status is OPTIMAL.
    radius : float
        Same units as x; 0 for a single point (dim 0); inf if UNBOUNDED.
    status : LPStatus
    message : str
    backend : str
    """

    center: np.ndarray
    radius: float
    status: LPStatus
    message: str
    backend: str


@dataclass(frozen=True, eq=False)
class FacetBounds:
    """Range of every coordinate over P: ``lo[i] = min x_i``, ``hi[i] = max x_i``.

    Attributes
    ----------
    lo, hi : (n,) float
        ``hi`` is inf for a coordinate unbounded above; nan where the LP
        failed (see ``statuses``).
    statuses : (2, n) object array of LPStatus
        ``statuses[0]`` for ``lo``, ``statuses[1]`` for ``hi``; values known
        without an LP (implicit zeros, coordinates seen at 0) count as
        OPTIMAL; None for coordinates not asked for (``indices=``).
    n_lp : int
        LPs actually solved.
    backend : str
    n_pivots : int
        Simplex pivots of all those LPs (backend "highs"; -1 for the others).
    """

    lo: np.ndarray
    hi: np.ndarray
    statuses: np.ndarray
    n_lp: int
    backend: str
    n_pivots: int = -1

    @property
    def width(self) -> np.ndarray:
        """(n,) float: ``hi - lo``."""
        return self.hi - self.lo

    @property
    def ok(self) -> bool:
        """True iff every bound asked for is OPTIMAL."""
        return all(s is LPStatus.OPTIMAL for s in self.statuses.ravel() if s is not None)


@dataclass(frozen=True, eq=False)
class ProjectionResult:
    """Nearest point of P to a given point.

    Attributes
    ----------
    x : (n,) float
        The projection, after the exact clean-up (in P to rounding).
    distance : float
        ``||x - x_in||``.
    eq_residual : float
        ``max|A x - b| / max(1, |b|_inf)`` after clean-up.
    min_x : float
        ``min x`` after clean-up (>= 0).
    status : LPStatus
        OSQP's status mapped (OPTIMAL for "solved").
    message : str
        OSQP's status string ("(polished)" appended if polishing succeeded).
    """

    x: np.ndarray
    distance: float
    eq_residual: float
    min_x: float
    status: LPStatus
    message: str


@dataclass(frozen=True, eq=False)
class OptimalFace:
    """The face of P on which a linear functional attains its optimum.

    Attributes
    ----------
    face : Polytope
        ``{x in P : x_j = 0 for j not in support}``, same n as P (the zeros
        are appended as explicit rows ``x_j = 0``), with P's ``tol``.
    value : float
        The optimum of ``c . x``, evaluated at ``face.hull.x0`` (exact on the
        face to rounding), in the caller's sense.
    support : (n,) bool
        Coordinates positive on the relative interior of the face.
    gap_decades : float
        Separation, in decades, of ``log10(x_j / |d_j|)`` between the support
        (smallest value) and the rest (largest value) at the interior-point
        solution: the margin of the partition. inf if one side is empty.
    resolved : bool
        ``gap_decades >= min_gap`` and the face is non-empty: the partition
        is reliable. If False a NumericalWarning was issued.
    message : str
        The interior-point solver's status.
    """

    face: "Polytope"
    value: float
    support: np.ndarray
    gap_decades: float
    resolved: bool
    message: str


@dataclass(frozen=True, eq=False)
class Polytope:
    r"""The polytope ``P = {x in R^n : A x = b, x >= 0}``.

    Parameters
    ----------
    A : (m, n) scipy.sparse matrix/array or dense array_like
        Equality constraints. Stored as a private read-only
        ``scipy.sparse.csr_array`` float64 copy.
    b : (m,) array_like
        Right-hand side (private read-only float64 copy).
    tol : float, optional
        Relative tolerance of the geometry, in units of the typical positive
        coordinate (``hull.scale``): a coordinate whose largest value over P
        is below ``tol * scale`` counts as an implicit zero. Default 1e-7.

    Raises
    ------
    InvalidPolytopeError
        On wrong shapes, non-finite entries, or n == 0.

    Notes
    -----
    The reduction (:attr:`hull`) runs three steps [1]_:

    1. *Implicit equalities.* With U the undecided coordinates, solve
       ``max sum_{i in U} s_i  s.t.  A x = b, x_i >= s_i, 0 <= s_i <= 1``
       (b scaled so that a typical coordinate is 1); every coordinate with
       ``s_i`` or ``x_i`` above ``tol`` is free (positive somewhere on P).
       Repeat over the rest, warm-started, with the cap on s_i lowered to
       1e-2, 1e-3, ... (down to 100 tol), until no new one is found: those
       are 0 on all of P. Infeasibility here means P is empty. (Force spaces
       at N = 1024 need 2 rounds with the lowered caps, 7-9 with caps of 1.)
    2. *Rank.* QR with column pivoting of ``A[:, free]^T`` (rows of A first
       scaled to unit norm) gives the rank ``r`` [3]_, the independent rows
       (the first r pivots) and an orthonormal null-space basis (the trailing
       columns of the full Q).
    3. *Interior point.* The Chebyshev centre within the hull [2]_,
       ``max r  s.t.  A x = b, x_i >= r * row_norms[i] (i free)``.
    """

    A: sp.csr_array
    b: np.ndarray
    tol: float = 1e-7

    def __post_init__(self):
        A, b = self.A, self.b
        if sp.issparse(A):
            try:
                A = sp.csr_array(A, dtype=np.float64, copy=True)
            except (TypeError, ValueError) as e:
                raise InvalidPolytopeError(f"A must be a real matrix, got A of dtype {A.dtype}") from e
        else:
            try:
                Ad = np.array(A, dtype=np.float64, copy=True)
            except (TypeError, ValueError) as e:
                raise InvalidPolytopeError(f"A must be a real 2-D array, got A={A!r:.80}") from e
            if Ad.ndim != 2:
                raise InvalidPolytopeError(f"A must be 2-D, got A with shape {Ad.shape}")
            A = sp.csr_array(Ad)
        if A.ndim != 2:
            raise InvalidPolytopeError(f"A must be 2-D, got A with shape {A.shape}")
        m, n = A.shape
        if n == 0:
            raise InvalidPolytopeError(f"A must have at least one column, got A with shape {A.shape}")
        A.sum_duplicates()
        A.eliminate_zeros()
        if not np.all(np.isfinite(A.data)):
            k = int(np.flatnonzero(~np.isfinite(A.data))[0])
            row = int(np.searchsorted(A.indptr, k, side="right") - 1)
            raise InvalidPolytopeError(
                f"A must be finite, got A[{row}, {int(A.indices[k])}]={float(A.data[k])}")
        try:
            b = np.array(b, dtype=np.float64, copy=True)
        except (TypeError, ValueError) as e:
            raise InvalidPolytopeError(f"b must be a real 1-D array, got b={b!r:.80}") from e
        if b.ndim != 1 or b.shape[0] != m:
            raise InvalidPolytopeError(
                f"b must have shape ({m},) to match A with shape {A.shape}, got b with shape {b.shape}")
        if not np.all(np.isfinite(b)):
            i = int(np.flatnonzero(~np.isfinite(b))[0])
            raise InvalidPolytopeError(f"b must be finite, got b[{i}]={float(b[i])}")
        tol = self.tol
        if not (isinstance(tol, (int, float, np.floating)) and 0 < float(tol) < 1):
            raise InvalidPolytopeError(f"tol must be a float in (0, 1), got tol={tol!r}")
        A.data.setflags(write=False)
        A.indices.setflags(write=False)
        A.indptr.setflags(write=False)
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "b", _readonly(b))
        object.__setattr__(self, "tol", float(tol))
        object.__setattr__(self, "_cache", {})

    # ------------------------------------------------------------------ basics
    @property
    def n(self) -> int:
        """Ambient dimension (number of coordinates)."""
        return int(self.A.shape[1])

    @property
    def m(self) -> int:
        """Number of equality rows (redundant ones included)."""
        return int(self.A.shape[0])

    @property
    def dim(self) -> int:
        """Dimension of P (-1 if empty)."""
        return self.hull.dim

    @property
    def is_empty(self) -> bool:
        """True iff no x >= 0 satisfies A x = b."""
        return self.hull.empty

    def __repr__(self) -> str:
        return f"Polytope(m={self.m}, n={self.n}, nnz={self.A.nnz})"

    def _vector(self, x, name: str) -> np.ndarray:
        try:
            v = np.array(x, dtype=np.float64, copy=True)
        except (TypeError, ValueError) as e:
            raise InvalidPolytopeError(f"{name} must be a real array of shape ({self.n},), got {name}={x!r:.80}") from e
        if v.shape != (self.n,):
            raise InvalidPolytopeError(f"{name} must have shape ({self.n},), got shape {v.shape}")
        if not np.all(np.isfinite(v)):
            i = int(np.flatnonzero(~np.isfinite(v))[0])
            raise InvalidPolytopeError(f"{name} must be finite, got {name}[{i}]={float(v[i])}")
        return v

    def residuals(self, x) -> tuple[float, float]:
        """Feasibility of a point.

        Parameters
        ----------
        x : (n,) float

        Returns
        -------
        eq_rel : float
            ``max|A x - b| / max(1, |b|_inf)``.
        min_x : float
            ``min_i x_i`` (negative means outside the orthant).
        """
        x = self._vector(x, "x")
        r = self.A @ x - self.b
        eq = float(np.max(np.abs(r))) if r.size else 0.0
        return eq / max(1.0, float(np.max(np.abs(self.b))) if self.b.size else 1.0), float(x.min())

    def contains(self, x, tol: float = 1e-9) -> bool:
        """True iff ``eq_rel <= tol`` and ``min x >= -tol * max(1, |x|_inf)``."""
        if isinstance(tol, bool) or not isinstance(tol, (int, float, np.integer, np.floating)) \
                or not (np.isfinite(tol) and tol >= 0):
            raise InvalidPolytopeError(f"tol must be a finite number >= 0, got tol={tol!r}")
        eq, mn = self.residuals(x)
        x = np.asarray(x, dtype=float)
        return bool(eq <= tol and mn >= -tol * max(1.0, float(np.max(np.abs(x)))))

    # -------------------------------------------------------------- linear obj
    def maximize(self, c, *, backend: str = "highs") -> LPResult:
        """Maximise ``c . x`` over P.

        Parameters
        ----------
        c : (n,) float
        backend : {"highs", "scipy", "cvxpy"}

        Returns
        -------
        LPResult
            ``fun`` is the maximum. Solver failures are statuses, never
            exceptions; use ``.strict()`` to raise.

        Notes
        -----
        Posed on the original (A, b), so that it needs no hull reduction and
        checks the reduction when compared with :meth:`facet_bounds`.
        """
        c = self._vector(c, "c")
        return solve_lp(c, A_eq=self.A, b_eq=self.b, lb=0.0, maximize=True,
                        backend=check_backend(backend))

    def minimize(self, c, *, backend: str = "highs") -> LPResult:
        """Minimise ``c . x`` over P; see :meth:`maximize`."""
        c = self._vector(c, "c")
        return solve_lp(c, A_eq=self.A, b_eq=self.b, lb=0.0, maximize=False,
                        backend=check_backend(backend))

    def optimal_face(self, c, *, sense: str = "max", min_gap: float = 4.0) -> OptimalFace:
        r"""The face of P on which ``c . x`` is optimal, decided by an interior-point solve.

        Parameters
        ----------
        c : (n,) float
            Finite.
        sense : {"max", "min"}
        min_gap : float
            Decades of separation of the partition below which the result is
            flagged unreliable (``resolved=False`` and a NumericalWarning).

        Returns
        -------
        OptimalFace

        Raises
        ------
        InfeasiblePolytopeError
            If P is empty.
        LPError
            If the LP is unbounded or the solver fails.

        Notes
        -----
        An interior-point method without crossover ends near the analytic
        centre of the optimal face, with a nearly strictly complementary pair
        (x, d) (Gueler & Ye, Math. Prog. 60, 215 (1993),
        doi:10.1007/BF01580610): ``x_j >> |d_j|`` on the support of the face,
        ``|d_j| >> x_j`` on the coordinates that vanish on it. HiGHS' IPX,
        presolve off (presolve's postsolve returned d_j = 0 with x_j ~ 1e-11
        for 31 coordinates), crossover off, tolerances 1e-10 / 1e-12.

        Posing instead the equality ``c . x = value`` with the computed
        optimum leaves a sliver whose thickness is the error of ``value``
        (~1e-10 relative), through which coordinates vanishing on the face
        can reach 1e-5 or more: no tolerance on coordinates decides that
        face. Measured at tau_m of the N = 1024, z = 5 force space (seed 1):
        the sliver ``force_space(net, tau_m)`` has a hull of dim 21 and
        Chebyshev radius 8.6e-8 (at its tolerance, warned; CLARABEL: 1.8e-11),
        while ``optimal_face`` of max sigma_xy over F separates the partition
        by 21.7 decades and gives a face of dim 1 with Chebyshev radius 0.3514
        (HiGHS and CLARABEL agree), value = tau_m to 3e-16, containing the
        optimal network of ``yield_stress``; 4.9 CPU s with the face's hull.
        At both end points of all five N = 1024 packings of
        ``benchmarks/bench_polytope.py`` the gap is 17 to 28 decades and the
        face dims are 0 to 11.
        """
        c = self._vector(c, "c")
        if sense not in ("max", "min"):
            raise InvalidPolytopeError(f"sense must be 'max' or 'min', got sense={sense!r}")
        if isinstance(min_gap, bool) or not isinstance(min_gap, (int, float, np.integer, np.floating)) \
                or not (np.isfinite(min_gap) and min_gap >= 0):
            raise InvalidPolytopeError(f"min_gap must be a finite number >= 0, got min_gap={min_gap!r}")
        h = self.hull
        if h.empty:
            raise InfeasiblePolytopeError(
                f"the polytope is empty (A x = b, x >= 0 has no solution; m={self.m}, n={self.n})")
        fidx = np.flatnonzero(h.free)
        n_f = fidx.size
        sgn = 1.0 if sense == "max" else -1.0
        cf = c[fidx]
        cs = float(np.max(np.abs(cf))) if n_f else 0.0
        support = np.zeros(self.n, bool)
        gap, message = float("inf"), "constant objective on P: the face is P"
        if n_f and cs > 0 and h.rank:
            hs = _highs.new_highs(dict(solver="ipm", run_crossover="off", presolve="off",
                                       ipm_optimality_tolerance=1e-12,
                                       primal_feasibility_tolerance=1e-10,
                                       dual_feasibility_tolerance=1e-10))
            b = h.b_red / h.scale
            _highs.pass_lp(hs, sgn * cf / cs, h.A_red, b, b, np.zeros(n_f), np.full(n_f, np.inf),
                           maximize=True)
            hs.run()
            ms = hs.getModelStatus()
            name = _highs.STATUS_MAP.get(ms, "NUMERICAL")
            message = hs.modelStatusToString(ms)
            if name != "OPTIMAL":
                raise LPError(LPStatus[name if name != "AMBIGUOUS" else "UNBOUNDED"],
                              f"optimal_face: interior-point LP ended {message}", "highs")
            sol = hs.getSolution()
            x = np.maximum(np.array(sol.col_value), 1e-300)
            d = np.maximum(np.abs(np.array(sol.col_dual)), 1e-300)
            r = np.log10(x) - np.log10(d)
            on = r > 0
            support[fidx[on]] = True
            if on.any() and (~on).any():
                gap = float(r[on].min() - r[~on].max())
        elif n_f and cs > 0:
            # No equality on the free coordinates: P is their orthant.
            if np.any(sgn * cf > 0):
                raise LPError(LPStatus.UNBOUNDED, "optimal_face: the objective is unbounded "
                              "on P (no equality on the free coordinates)", "highs")
            support[fidx[cf == 0]] = True
            message = "no equality on the free coordinates: optimum 0"
        else:
            support[fidx] = True
        zero = np.flatnonzero(~support)
        E = sp.csr_array((np.ones(zero.size), (np.arange(zero.size), zero)), shape=(zero.size, self.n))
        face = Polytope(sp.vstack([self.A, E], format="csr"), np.r_[self.b, np.zeros(zero.size)],
                        tol=self.tol)
        resolved = gap >= min_gap and not face.is_empty
        value = float(c @ face.hull.x0) if not face.is_empty else float("nan")
        if not resolved:
            warnings.warn(
                f"optimal_face: the partition of the interior-point solution is not reliable "
                f"(log10(x/|d|) gap {gap:.3g} decades, min_gap {min_gap:g}; face empty: "
                f"{face.is_empty})", NumericalWarning, stacklevel=2)
        return OptimalFace(face, value, _readonly(support), gap, bool(resolved), message)

    @cached_property
    def is_bounded(self) -> bool:
        """True iff P is bounded (empty counts as bounded).

        P is bounded iff its recession cone ``{d >= 0 : A d = 0}`` is {0},
        i.e. iff ``max sum d  s.t.  A d = 0, d >= 0, sum d <= 1`` is 0.
        """
        if self.is_empty:
            return True
        h = self.hull
        n_f = h.n_free
        if n_f == 0:
            return True
        ones = np.ones(n_f)
        res = solve_lp(ones, A_eq=h.A_red, b_eq=np.zeros(h.rank),
                       A_ub=ones[None, :], b_ub=np.ones(1), lb=0.0, maximize=True,
                       options=_GEOM_OPTIONS)
        res.strict()
        return bool(res.fun <= 1e-7)

    # ------------------------------------------------------------------- hull
    @cached_property
    def hull(self) -> AffineHull:
        """The affine hull (:class:`AffineHull`), computed once."""
        return _compute_hull(self)

    # -------------------------------------------------------------- chebyshev
    def chebyshev_center(self, *, backend: str = "highs") -> ChebyshevResult:
        """Centre and radius of the largest ball inside P within its affine hull.

        Parameters
        ----------
        backend : {"highs", "scipy", "cvxpy"}

        Returns
        -------
        ChebyshevResult
            For dim 0 the centre is the single point and the radius 0. If the
            ball can be arbitrarily large the status is UNBOUNDED, the radius
            inf and the centre ``hull.x0``.

        Raises
        ------
        InfeasiblePolytopeError
            If P is empty.

        Notes
        -----
        ``max r  s.t.  A_red x_F = b_red,  x_i >= r ||B_i||  (i free),  r >= 0``
        with B = ``hull.basis``: within the hull the distance from x to the
        facet ``x_i = 0`` is ``x_i / ||B_i||`` [2]_. Solved in units where
        the typical coordinate is 1.
        """
        backend = check_backend(backend)
        key = ("cheb", backend)
        if key in self._cache:
            return self._cache[key]
        h = self.hull
        if h.empty:
            raise InfeasiblePolytopeError(
                f"the polytope is empty (A x = b, x >= 0 has no solution; m={self.m}, n={self.n})")
        if h.dim == 0:
            res = ChebyshevResult(_readonly(h.x0.copy()), 0.0, LPStatus.OPTIMAL,
                                  "single point (dim 0): radius 0 by convention", backend)
        else:
            lp = _chebyshev_lp(h, cap=None, backend=backend)
            res = _chebyshev_result(h, lp, backend)
        self._cache[key] = res
        return res

    # ----------------------------------------------------------- facet bounds
    def facet_bounds(self, *, backend: str = "highs", indices=None,
                     time_limit: float | None = None, progress: bool = False,
                     jobs: int = 1) -> FacetBounds:
        """Minimum and maximum of every coordinate over P.

        Parameters
        ----------
        backend : {"highs", "scipy", "cvxpy"}
            ``"highs"`` keeps one HiGHS model of the LP dual and changes two
            row bounds between LPs, so each re-solve starts from the previous
            optimal basis (dual feasible: dual simplex, see Notes);
            ``"scipy"`` and ``"cvxpy"`` solve every LP from scratch (for
            cross-checks on small n).
        indices : sequence of int, optional
            Only these coordinates (the others get nan and status None);
            default all. Each costs up to two LPs.
        time_limit : float, optional
            Wall-clock seconds; bounds not reached by then are nan with status
            LIMIT (and the result is not cached).
        progress : bool
            Show a tqdm bar.
        jobs : int
            Processes (spawned) for the maximisations; results are
            bit-identical to ``jobs=1``. Above 400 maximisations they run as
            two independent warm-start chains whatever ``jobs`` is, so more
            than 2 jobs do not help.

        Returns
        -------
        FacetBounds

        Raises
        ------
        InfeasiblePolytopeError
            If P is empty.

        Notes
        -----
        Each maximum ``max x_j`` is solved as its LP dual,
        ``min b.y  s.t.  A^T y >= e_j``, in one HiGHS model: from j to the
        next coordinate only two row bounds change, the previous optimal
        basis stays dual feasible and the dual simplex re-solves from it
        (:func:`_dual_solver`); the maximiser is the vector of row duals.
        The next coordinate is the one largest, relative to the interior
        point, at the vertex just found. Above 400 maximisations they run as
        two independent chains (``jobs=2``: one per process).

        Cost, measured on force spaces F_0 at N = 1024 (loaded machine, CPU
        s, ``benchmarks/bench_polytope.py --facet-compare 60``): on the same
        60 random coordinates, z = 5 (n = 2558), 0.48 s and 1488 dual simplex
        pivots per LP against 0.76 s and 3377 primal simplex pivots for the
        former primal model with only its cost changed (ratio 1.59); all
        bounds of F_0 (``--facets-only``): z = 5, 739 CPU s, 2582 LPs, 948
        pivots per LP; z = 6 (n = 3076), 1268 CPU s, 3076 LPs, 1333 pivots
        per LP (0.30 ms per pivot; the primal model's pivots are
        cheaper, 0.22 ms, its smaller basis), against ~820 CPU s estimated
        for the former path (0.32 s per LP). The target of seconds is out of
        reach this way: maximisers of different coordinates share few zeros
        (N = 256, z = 6: 283 zeros per maximiser; the zero sets of a
        maximiser and of the nearest other one differ in ~230 coordinates),
        so every LP needs hundreds of basis changes, and a vertex is optimal
        for 1.003 coordinates on average (its own): no maximum can be
        certified by another LP's basis.
        Where the time goes (``--facet-floor 40``, F_0 at N = 1024, z = 4.25
        ... 6, 40 LPs each in this order): 116-2821 dual simplex pivots per
        LP, 2.9-8.5 times the fewest any vertex-to-vertex method could take
        from the previous basis (half the symmetric difference of the
        nonbasic sets: 40-332); 272-299 us per pivot, ~2.5 sparse solves with
        the optimal basis (LU fill 52-63 thousand non-zeros, 107-120 us per
        solve, solution vectors 95-98 % dense: global rigidity leaves no
        hyper-sparsity). Even with the fewest pivots and two solves per
        pivot, all maxima on 2 cores would take 9, 23, 52, 88, 116 s at z =
        4.25, 4.5, 5, 5.5, 6: the target of 30 s is out of reach at z >= 5
        for any such method.
        The minimisations left after pruning (745 of 2104 forces have a
        positive minimum at z = 4.25) run as chains too, from 200 on.
        Use ``indices=`` or ``time_limit=`` for large n.

        Known without an LP: implicit zeros (lo = hi = 0); ``lo = 0`` for any
        coordinate found at 0 (below ``tol * scale``) in an optimal vertex
        met so far, the vertices of the hull reduction included; a vertex of
        a D-dimensional polytope has at least D zero coordinates, so nearly
        all minimisations are pruned.
        """
        backend = check_backend(backend)
        if time_limit is not None and not (isinstance(time_limit, (int, float, np.floating))
                                           and not isinstance(time_limit, bool)
                                           and float(time_limit) > 0):
            raise InvalidPolytopeError(
                f"time_limit must be a number > 0 or None, got time_limit={time_limit!r}")
        if isinstance(jobs, bool) or not isinstance(jobs, (int, np.integer)) or jobs < 1:
            raise InvalidPolytopeError(f"jobs must be an int >= 1, got jobs={jobs!r}")
        if indices is not None:
            try:
                idx = np.unique(np.asarray(indices, dtype=np.int64).ravel())
            except (TypeError, ValueError) as e:
                raise InvalidPolytopeError(f"indices must be integers, got indices={indices!r:.80}") from e
            if idx.size and (idx[0] < 0 or idx[-1] >= self.n):
                raise InvalidPolytopeError(
                    f"indices must lie in [0, {self.n}), got indices with range [{idx[0]}, {idx[-1]}]")
            key = ("bounds", backend, idx.tobytes())
        else:
            idx = None
            key = ("bounds", backend)
        if key in self._cache:
            return self._cache[key]
        h = self.hull
        if h.empty:
            raise InfeasiblePolytopeError(
                f"the polytope is empty (A x = b, x >= 0 has no solution; m={self.m}, n={self.n})")
        res = _facet_bounds(self, h, backend, progress, idx, time_limit, jobs=jobs)
        if all(st is not LPStatus.LIMIT for st in res.statuses.ravel()):
            self._cache[key] = res
        return res

    # ---------------------------------------------------------------- project
    def projection(self, x, *, eps: float = 1e-10, max_iter: int = 20000) -> ProjectionResult:
        """Nearest point of P to x in the Euclidean norm, with diagnostics.

        Parameters
        ----------
        x : (n,) float
            Finite.
        eps : float
            OSQP absolute and relative tolerance (before polishing).
        max_iter : int
            OSQP iteration limit.

        Returns
        -------
        ProjectionResult

        Raises
        ------
        InvalidPolytopeError
            If x has the wrong shape or a non-finite entry.
        InfeasiblePolytopeError
            If P is empty.

        Notes
        -----
        ``min ||y - x||^2  s.t.  A_red y_F = b_red, y_F >= 0, y[~free] = 0``
        by OSQP with solution polishing [4]_ (active-set refinement), then an
        exact clean-up: orthogonal projection onto the affine hull (least
        squares through the QR factor of the hull) and clipping of the tiny
        negatives this creates, twice.
        """
        x = self._vector(x, "x")
        if isinstance(eps, bool) or not isinstance(eps, (int, float, np.integer, np.floating)) \
                or not (np.isfinite(eps) and eps > 0):
            raise InvalidPolytopeError(f"eps must be a finite number > 0, got eps={eps!r}")
        if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)) or max_iter < 1:
            raise InvalidPolytopeError(f"max_iter must be an int >= 1, got max_iter={max_iter!r}")
        h = self.hull
        if h.empty:
            raise InfeasiblePolytopeError("the polytope is empty: nothing to project onto")
        free = h.free
        y = np.zeros(self.n)
        status, message = LPStatus.OPTIMAL, "single point (dim 0): exact"
        if h.dim > 0:
            s = h.scale
            # Scaled so that a typical coordinate is 1 (OSQP tolerances are absolute).
            qp = project_nonneg(h.A_red, h.b_red / s, x[free] / s, eps=eps, max_iter=max_iter)
            status, message = qp.status, qp.message + (" (polished)" if qp.polished else "")
            if qp.x is None:
                raise LPError(qp.status, f"projection QP failed: {qp.message}", "osqp")
            y[free] = qp.x * s
        else:
            y = h.x0.copy()
        for _ in range(2):
            y = h.resync(y)
            y[free] = np.maximum(y[free], 0.0)
        eq, mn = self.residuals(y)
        return ProjectionResult(_readonly(y), float(np.linalg.norm(y - x)), eq, mn, status, message)

    def project(self, x) -> np.ndarray:
        """Nearest point of P to x; ``projection(x).x``. See :meth:`projection`."""
        return self.projection(x).x


# =====================================================================
# Hull reduction
# =====================================================================

def _row_normalise(A: sp.csr_array, b: np.ndarray):
    norms = sp.linalg.norm(A, axis=1) if A.shape[0] else np.zeros(0)
    norms = np.asarray(norms, dtype=float)
    safe = np.where(norms > 0, norms, 1.0)
    D = sp.diags_array(1.0 / safe)
    return sp.csr_array(D @ A), b / safe


def _empty_hull(P: Polytope, n_lp: int) -> AffineHull:
    n = P.n
    return AffineHull(
        n=n, free=_readonly(np.zeros(n, bool)), x0=_readonly(np.full(n, np.nan)),
        basis=_readonly(np.zeros((n, 0))), rank=0, dim=-1,
        row_norms=_readonly(np.zeros(n)), A_red=sp.csr_array((0, 0)),
        b_red=_readonly(np.zeros(0)), empty=True, scale=float("nan"),
        rows=_readonly(np.zeros(0, int)), n_lp=n_lp,
        _R11=np.zeros((0, 0)), _zero_seen=_readonly(np.zeros(n, bool)))


def _compute_hull(P: Polytope) -> AffineHull:
    n, m = P.n, P.m
    An, bn = _row_normalise(P.A, P.b)
    # Rows with A_i = 0: consistent iff b_i = 0 (HiGHS would also say so).
    zero_rows = np.asarray(sp.linalg.norm(P.A, axis=1) == 0) if m else np.zeros(0, bool)
    if np.any(zero_rows & (P.b != 0)):
        return _empty_hull(P, 0)

    tol = P.tol
    # --- phase 1: implicit equalities. Rounds of
    #   max sum_{undecided} s_i  s.t.  A (s + t) = b / s0,  0 <= s_i <= u_i,  t >= 0
    # (x = s + t, so x_i >= s_i without n extra rows), one HiGHS model whose
    # basis carries over between rounds. s0 is the LP unit: the first round
    # measures the typical positive coordinate `scale` (median of the positive
    # entries of its solution) and, if far from the unit, the LP is re-posed
    # with b / scale so that s_i <= 1 means "a typical coordinate".
    t0 = time.process_time()
    big = sp.hstack([An, An], format="csc")
    idx_s = np.arange(n, dtype=np.int32)
    free = np.zeros(n, bool)
    zero_seen = np.zeros(n, bool)
    undecided = np.ones(n, bool)
    s0, scale, n_lp, n_round = 1.0, None, 0, 1
    points = []          # feasible points met (LP units), for x0 at dim 0

    def build(s0):
        opts = dict(_GEOM_OPTIONS)
        if n > _IPM_MIN_COLS:
            # From scratch IPX + crossover beats the dual simplex 2-3x here;
            # later rounds are warm-started simplex from the crossover basis.
            opts["solver"] = "ipm"
        hh = _highs.new_highs(opts)
        u = undecided.astype(float)
        _highs.pass_lp(hh, np.concatenate([u, np.zeros(n)]), big, bn / s0, bn / s0,
                       np.zeros(2 * n), np.concatenate([u, np.full(n, np.inf)]), maximize=True)
        return hh

    h = build(s0)
    while undecided.any():
        name, sol, fun, msg = _highs.run(h)
        n_lp += 1
        if name == "NUMERICAL" and n_lp > 1:
            # A warm-started primal simplex can end "optimal" with a primal
            # infeasibility just above the 1e-9 tolerance after unscaling
            # (measured 2.3e-9 at tau = 0.9999 tau_m, N = 256, z = 6):
            # re-solve this round from scratch with the dual simplex.
            h.clearSolver()
            h.setOptionValue("simplex_strategy", 1)
            name, sol, fun, msg = _highs.run(h)
            n_lp += 1
        if scale is None and name in ("INFEASIBLE", "AMBIGUOUS"):
            # The objective is bounded (s <= 1, t costs 0): "unbounded or
            # infeasible" can only mean infeasible.
            return _empty_hull(P, n_lp)
        if name != "OPTIMAL":
            raise _lp_failure("implicit-equality LP of the hull reduction", name, msg)
        xs = sol[:n] + sol[n:]
        if scale is None:
            pos = xs[xs > 1e-12 * max(1.0, float(np.max(xs)))]
            rel = float(np.median(pos)) if pos.size else 1.0
            scale = s0 * rel
            if not 1e-2 <= rel <= 1e2:
                # Decisions of this round stay valid (x_i > tol*scale proves i free).
                free |= xs > tol * rel
                undecided &= ~free
                zero_seen |= xs <= tol * rel
                points.append(xs * s0)
                s0 = scale
                h = build(s0)
                continue
        thr = tol * scale / s0
        zero_seen |= xs <= thr
        points.append(xs * s0)
        new = undecided & ((sol[:n] > thr) | (xs > thr))
        if not new.any():
            break
        free |= new
        undecided &= ~new
        # The coordinates left are those a vertex with s ~ 1 could not lift: ask
        # for less (u = 1e-2, 1e-3, ... of the typical coordinate, down to
        # 100 tol), so that one interior-ish point lifts them all at once. Only
        # costs and the bounds of undecided s_i (now at 0) change: the basis
        # stays primal feasible, a warm start (decided s_i keep their bounds,
        # harmless as x = s + t).
        n_round += 1
        u_lp = max(10.0 ** (-n_round), 100 * tol) * scale / s0
        und = np.flatnonzero(undecided).astype(np.int32)
        h.changeColsCost(n, idx_s, undecided.astype(float))
        h.changeColsBounds(und.size, und, np.zeros(und.size), np.full(und.size, u_lp))
        h.setOptionValue("solver", "simplex")
        h.setOptionValue("simplex_strategy", _WARM_STRATEGY)
    if scale is None:       # n_free == n decided without any LP: impossible, but be safe
        scale = 1.0
    x = points[-1] if points else np.zeros(n)
    # Anything still undecided is 0 on all of P.

    # --- phase 2: rank and null space of A[:, free]
    t1 = time.process_time()
    fidx = np.flatnonzero(free)
    n_f = fidx.size
    Af = sp.csr_array(An[:, fidx])
    keep_rows = np.flatnonzero(sp.linalg.norm(Af, axis=1) > 0) if m else np.zeros(0, int)
    if n_f == 0 or keep_rows.size == 0:
        rank, rows = 0, np.zeros(0, int)
        R11 = np.zeros((0, 0))
        N = np.eye(n_f)
    else:
        rank, piv, R11, N = _pivoted_qr_null_space(Af[keep_rows].toarray().T)
        rows = keep_rows[piv[:rank]]
    A_red = sp.csr_array(An[rows][:, fidx])
    b_red = bn[rows].copy()
    D = n_f - rank
    basis = np.zeros((n, D))
    basis[fidx] = N
    row_norms = np.linalg.norm(basis, axis=1)

    hull = AffineHull(
        n=n, free=_readonly(free.copy()), x0=np.zeros(n), basis=_readonly(basis), rank=rank,
        dim=D, row_norms=_readonly(row_norms), A_red=A_red, b_red=_readonly(b_red),
        empty=False, scale=scale, rows=_readonly(rows), n_lp=n_lp,
        _R11=_readonly(R11), _zero_seen=_readonly(zero_seen & True))

    # --- phase 3: a relative-interior point
    t2 = time.process_time()
    if D == 0:
        x0 = hull.resync(np.where(free, x, 0.0))
    else:
        lp = _chebyshev_lp(hull, cap=1e4, backend="highs")
        if lp.x is None:
            raise _lp_failure("Chebyshev LP of the hull reduction", lp.status.name, lp.message)
        x0 = np.zeros(n)
        x0[fidx] = lp.x[:n_f] * scale
        x0 = hull.resync(x0)
        r = lp.x[n_f]
        if r <= tol:
            warnings.warn(
                f"the Chebyshev radius within the affine hull is {r * scale:.3g} "
                f"(<= tol * scale = {tol * scale:.3g}): an implicit equality may have been missed",
                NumericalWarning, stacklevel=3)
        # Keep the LP for chebyshev_center(backend="highs") if the cap did not bind.
        if lp.status is LPStatus.OPTIMAL and r < 1e4 * (1 - 1e-9):
            P._cache[("cheb", "highs")] = _chebyshev_result(hull, lp, "highs")
    object.__setattr__(hull, "x0", _readonly(x0))
    hull.timings.update(implicit=t1 - t0, qr=t2 - t1, x0=time.process_time() - t2)
    return hull


def _pivoted_qr_null_space(M: np.ndarray):
    """Rank, row pivots, R11 and an orthonormal null-space basis of ``M^T``.

    Parameters
    ----------
    M : (n_f, k) float
        ``A_free^T`` (rows of A as columns).

    Returns
    -------
    rank : int
    piv : (k,) int
        Column pivots of M (rows of A): the first ``rank`` are independent.
    R11 : (rank, rank) upper triangular
    N : (n_f, n_f - rank)
        Orthonormal basis of ``{d : M^T d = 0}``.

    Notes
    -----
    LAPACK dgeqp3 (QR with column pivoting, ``M P = Q R``) [3]_; the rank is
    the number of ``|R_kk| > rtol |R_00|``. The null space is spanned by the
    trailing columns of ``Q``; only the first ``rank`` Householder reflectors
    matter for them (the others act on the numerically-zero block), so
    ``N = H_1 ... H_rank [0; I]`` by dormqr, about 5x fewer flops than forming
    the full Q.
    """
    from scipy.linalg import lapack

    n_f, k = M.shape
    qr, jpvt, tau, _, info = lapack.dgeqp3(np.asfortranarray(M), overwrite_a=True)
    if info != 0:
        raise RuntimeError(f"LAPACK dgeqp3 failed with info={info}")
    d = np.abs(np.diag(qr))
    rtol = _RANK_RTOL_FACTOR * max(M.shape) * np.finfo(float).eps
    rank = int(np.sum(d > rtol * d[0])) if d.size and d[0] > 0 else 0
    D = n_f - rank
    C = np.zeros((n_f, D), order="F")
    C[rank:] = np.eye(D)
    if rank and D:
        _, work, info = lapack.dormqr("L", "N", qr[:, :rank], tau[:rank], C, lwork=-1)
        cq, _, info = lapack.dormqr("L", "N", qr[:, :rank], tau[:rank], C,
                                    lwork=int(work[0]), overwrite_c=True)
        if info != 0:
            raise RuntimeError(f"LAPACK dormqr failed with info={info}")
        N = np.ascontiguousarray(cq)
    else:
        N = np.ascontiguousarray(C)
    R11 = np.triu(qr[:rank, :rank])
    return rank, jpvt[:k] - 1, R11, N


def _lp_failure(what: str, status: str, message: str):
    return LPError(status, f"{what}: {message}", "highs")


def _chebyshev_lp(h: AffineHull, cap: float | None, backend: str) -> LPResult:
    """Solve the Chebyshev LP in scaled units; the solution is (x_free, r).

    Posed with ``x = t + w r`` (w = row norms on the free coordinates,
    t >= 0), i.e. ``max r  s.t.  A_red t + (A_red w) r = b_red / scale``:
    rank rows instead of rank + n_free.
    """
    n_f = h.n_free
    w = h.row_norms[h.free]
    a = h.A_red @ w
    A_eq = sp.hstack([h.A_red, sp.csr_array(a[:, None])], format="csr")
    c = np.zeros(n_f + 1)
    c[-1] = 1.0
    ub = np.full(n_f + 1, np.inf)
    if cap is not None:
        ub[-1] = cap
    opts = None
    if backend == "highs":
        opts = dict(_GEOM_OPTIONS)
        if n_f > _IPM_MIN_COLS:
            # One dense column (a) slows the simplex; IPX is accurate to ~1e-12 here.
            opts.update(solver="ipm", run_crossover="off")
    lp = solve_lp(c, A_eq=A_eq, b_eq=h.b_red / h.scale, lb=0.0, ub=ub, maximize=True,
                  backend=backend, options=opts)
    if lp.x is None:
        return lp
    xr = np.array(lp.x, copy=True)
    xr[:n_f] += w * xr[n_f]
    return LPResult(lp.status, xr, lp.fun, lp.message, lp.backend)


def _chebyshev_result(h: AffineHull, lp: LPResult, backend: str) -> ChebyshevResult:
    n_f = h.n_free
    if lp.status is LPStatus.UNBOUNDED:
        return ChebyshevResult(_readonly(np.array(h.x0, copy=True)), float("inf"),
                               lp.status, lp.message, backend)
    if lp.x is None:
        return ChebyshevResult(_readonly(np.full(h.n, np.nan)), float("nan"),
                               lp.status, lp.message, backend)
    c = np.zeros(h.n)
    c[h.free] = lp.x[:n_f] * h.scale
    c = h.resync(c)
    return ChebyshevResult(_readonly(c), float(lp.x[n_f] * h.scale), lp.status, lp.message,
                           backend)


# =====================================================================
# Facet bounds
# =====================================================================

#: Above this many maximisations they are split into this many independent
#: warm-start chains (interleaved coordinates), whatever ``jobs`` is, so that
#: ``jobs=2`` gives bit-identical results to ``jobs=1`` (each chain is the same
#: sequence of LPs in either case). Measured cost of the split on one core:
#: +5 % pivots (full F_0, N = 256, z = 6: 298 against 275 per LP).
_FACET_CHAINS = 2
_FACET_CHAIN_MIN = 400
#: Minimisations left after pruning run as chains too from this many on (each
#: extra chain's first LP starts from scratch, ~1 s at N = 1024).
_FACET_MIN_CHAIN_MIN = 200


def _facet_bounds(P: Polytope, h: AffineHull, backend: str, progress: bool,
                  indices: np.ndarray | None, time_limit: float | None = None,
                  _form: str = "dual", jobs: int = 1) -> FacetBounds:
    n = P.n
    want = np.ones(n, bool)
    if indices is not None:
        want[:] = False
        want[indices] = True
    s = h.scale
    tol = P.tol
    fidx = np.flatnonzero(h.free)
    n_f = fidx.size
    lo = np.zeros(n)
    hi = np.zeros(n)
    st = np.full((2, n), LPStatus.OPTIMAL, dtype=object)
    if h.dim == 0:
        lo[:] = hi[:] = h.x0
        res = _masked_bounds(lo, hi, st, 0, backend, want)
        object.__setattr__(res, "n_pivots", 0 if backend == "highs" else -1)
        return res
    lo_k = (h._zero_seen[fidx]).copy()          # lo_j = 0 known
    lo_f = np.zeros(n_f)
    hi_f = np.zeros(n_f)
    st_f = np.full((2, n_f), LPStatus.OPTIMAL, dtype=object)
    b = h.b_red / s
    deadline = None if time_limit is None else time.perf_counter() + float(time_limit)
    wf = want[fidx]

    bar = None
    if progress:
        from tqdm.auto import tqdm
        bar = tqdm(total=2 * int(wf.sum()), desc="facet bounds", initial=int((lo_k & wf).sum()))

    # --- maximisations, in chains of warm-started LPs
    todo = np.flatnonzero(wf)
    k = _FACET_CHAINS if todo.size >= _FACET_CHAIN_MIN else 1
    chains = [todo[c::k] for c in range(k)]
    x0f = np.maximum(h.x0[fidx] / s, 1e-300)
    args = (h.A_red, b, x0f, tol, backend, _form)
    n_lp, pivots = 0, 0
    jobs = max(1, min(int(jobs), _FACET_CHAINS))
    pool = None
    try:
        if jobs > 1 and k > 1:
            pool = _spawn_pool(jobs - 1)
        outs, solver0 = _run_chains(_max_chain, args, chains, deadline, bar, pool)
        for c, (hic, names, zseen, nl, pv) in enumerate(outs):
            hi_f[chains[c]] = hic
            st_f[1, chains[c]] = [LPStatus[x] for x in names]
            newz = zseen & ~lo_k
            lo_k |= zseen
            n_lp += nl
            pivots += pv
            if bar is not None:
                bar.update(int((newz & wf).sum()))

        # --- minimisations: those not pruned by the zeros of the vertices met
        # (near z = 4 many forces have a positive minimum: 745 of 2104 at
        # N = 1024, z = 4.25), in chains like the maximisations; the first
        # continues the warm model of the first maximisation chain
        rest = np.flatnonzero(wf & ~lo_k)
        km = _FACET_CHAINS if rest.size >= _FACET_MIN_CHAIN_MIN else 1
        mchains = [rest[c::km] for c in range(km)]
        if rest.size:
            if pool is None and jobs > 1 and km > 1:
                pool = _spawn_pool(jobs - 1)
            mouts, _ = _run_chains(_min_chain, args, mchains, deadline, bar, pool, solver0)
            for c, (loc, names, zseen, nl, pv) in enumerate(mouts):
                lo_f[mchains[c]] = loc
                st_f[0, mchains[c]] = [LPStatus[x] for x in names]
                n_lp += nl
                pivots += pv      # (the chains counted every coordinate on the bar)
    finally:
        if pool is not None:
            pool.shutdown()
        if bar is not None:
            bar.close()
    lo[fidx] = lo_f * s
    hi[fidx] = hi_f * s
    st[:, fidx] = st_f
    # A NUMERICAL status from HiGHS above did not warn (solve_lp was
    # bypassed): say it once here.
    bad = [x for x in st_f[:, wf].ravel()
           if x not in (LPStatus.OPTIMAL, LPStatus.UNBOUNDED, LPStatus.LIMIT)]
    if bad and backend == "highs":
        warnings.warn(f"facet_bounds: {len(bad)} LPs did not end OPTIMAL/UNBOUNDED "
                      f"(e.g. {bad[0].name}); their bounds are nan", NumericalWarning, stacklevel=3)
    res = _masked_bounds(lo, hi, st, n_lp, backend, want)
    object.__setattr__(res, "n_pivots", int(pivots) if backend == "highs" else -1)
    return res


def _spawn_pool(workers: int):
    import concurrent.futures as cf
    import multiprocessing as mp

    return cf.ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"))


def _run_chains(fn, args, chains, deadline, bar, pool, solver=None):
    """Run ``fn(*args, chain, ...)`` for every chain; chain 0 here, the others in ``pool``.

    Chain 0 runs in this process (live progress, and it returns its warm
    solver, continued by the next phase; ``solver`` is the warm solver it
    starts from, if any); chains 1.. start from fresh models, in ``pool`` if
    given, else here one after the other -- the same LPs either way, so
    ``jobs=2`` is bit-identical to ``jobs=1``.

    Returns
    -------
    (outs, solver0) : list of ``fn``'s results (one per chain), chain 0's solver
    """
    outs = [None] * len(chains)
    futs = {}
    if pool is not None:
        rem = None if deadline is None else deadline - time.perf_counter()
        futs = {c: pool.submit(fn, *args, chains[c], rem, None) for c in range(1, len(chains))}
    outs[0], solver0 = fn(*args, chains[0], deadline, bar, keep=True, absolute=True, solve=solver)
    for c in range(1, len(chains)):
        if c in futs:
            outs[c] = futs[c].result()
            if bar is not None:
                bar.update(len(chains[c]))
        else:
            outs[c] = fn(*args, chains[c], deadline, bar, absolute=True)
    return outs, solver0


def _min_chain(A_red, b, x0f, tol, backend, form, coords, deadline, bar, keep=False,
               absolute=False, solve=None):
    """Minimise each coordinate in ``coords`` not yet seen at 0 in this chain, warm-started.

    Module level so that it pickles (``jobs > 1``); parameters as
    :func:`_max_chain`, plus ``solve``, a warm solver to continue (else a
    new model). A coordinate found at 0 in a vertex met earlier in the chain
    gets ``lo = 0`` without an LP.

    Returns
    -------
    (lo (k,) float, statuses (k,) list of str, zero_seen (n_f,) bool, n_lp, pivots)
        and the solver if ``keep``.
    """
    if deadline is not None and not absolute:
        deadline = time.perf_counter() + deadline
    if solve is None:
        solve = _make_solver(A_red, b, backend, form)
    p0 = solve.pivots[0]
    idx = np.asarray(coords)
    lo = np.zeros(idx.size)
    names = ["OPTIMAL"] * idx.size
    zero_seen = np.zeros(x0f.size, bool)
    n_lp = 0
    for i, j in enumerate(idx):
        if zero_seen[j]:
            if bar is not None:
                bar.update(1)
            continue
        if deadline is not None and time.perf_counter() > deadline:
            lo[i:] = np.where(zero_seen[idx[i:]], 0.0, np.nan)
            for q in range(i, idx.size):
                if not zero_seen[idx[q]]:
                    names[q] = "LIMIT"
            break
        name, x, fun, msg = solve(int(j), -1.0)
        n_lp += 1
        names[i] = name
        if name == "OPTIMAL":
            lo[i] = max(0.0, -fun)
            zero_seen |= x <= tol
        else:
            lo[i] = np.nan
        if bar is not None:
            bar.update(1)
    out = (lo, names, zero_seen, n_lp, int(solve.pivots[0] - p0))
    return (out, solve) if keep else out


def _max_chain(A_red, b, x0f, tol, backend, form, coords, deadline, bar, keep=False,
               absolute=False, solve=None):
    """Maximise each coordinate in ``coords`` over ``{A_red x = b, x >= 0}``, warm-started.

    Module level so that it pickles (``jobs > 1``).

    Parameters
    ----------
    A_red : scipy.sparse (rank, n_f); b : (rank,) float
        The reduced system in LP units.
    x0f : (n_f,) float
        A relative-interior point (LP units), > 0.
    tol : float
        A coordinate at or below ``tol`` in a solution counts as seen at 0.
    backend, form : str
    coords : (k,) int
        Coordinates to maximise.
    deadline : float or None
        ``time.perf_counter()`` value after which the rest get nan / LIMIT
        (if ``absolute``), else seconds from now.
    bar : tqdm or None
    keep : bool
        Also return the solver (warm) for further LPs.

    Returns
    -------
    (hi (k,) float, statuses (k,) list of str, zero_seen (n_f,) bool, n_lp, pivots)
        and the solver if ``keep``.

    Notes
    -----
    Order: next the coordinate that is largest, relative to its value at
    x0f, at the vertex just found -- its maximiser is likely few pivots
    away (measured, N = 1024, z = 5, dual model: 717 pivots per LP against
    1124 in breadth-first order over the contact graph of A and ~1565 in a
    random order; 60 LPs each).
    """
    if deadline is not None and not absolute:
        deadline = time.perf_counter() + deadline
    n_f = x0f.size
    if solve is None:
        solve = _make_solver(A_red, b, backend, form)
    p0 = solve.pivots[0]
    idx = np.asarray(coords)
    hi = np.full(idx.size, np.nan)
    names = ["LIMIT"] * idx.size
    todo = np.zeros(n_f, bool)
    todo[idx] = True
    where = np.full(n_f, -1)
    where[idx] = np.arange(idx.size)
    zero_seen = np.zeros(n_f, bool)
    v = x0f
    n_lp = 0
    while todo.any():
        if deadline is not None and time.perf_counter() > deadline:
            break
        j = int(np.argmax(np.where(todo, v / x0f, -np.inf)))
        name, x, fun, msg = solve(j, +1.0)
        n_lp += 1
        names[where[j]] = name
        if name == "OPTIMAL":
            hi[where[j]] = fun
            zero_seen |= x <= tol
            v = x
        elif name == "UNBOUNDED":
            hi[where[j]] = np.inf
        todo[j] = False
        if bar is not None:
            bar.update(1)
    out = (hi, names, zero_seen, n_lp, int(solve.pivots[0] - p0))
    return (out, solve) if keep else out


def _make_solver(A_red, b, backend, form):
    """``solve(j, sense) -> (status name, x or None, max of sense * x_j, message)``."""
    n_f = A_red.shape[1]
    if A_red.shape[0] == 0:
        # No equality left on the free coordinates: P is their orthant.
        def solve(j, sense):
            if sense > 0:
                return "UNBOUNDED", None, float("inf"), "no equality constraint on the free coordinates"
            return "OPTIMAL", np.zeros(n_f), 0.0, "no equality constraint on the free coordinates"
    elif backend == "highs" and form == "dual":
        return _dual_solver(A_red, b)
    elif backend == "highs":
        # The path before 2026-12-13 (kept for the before/after benchmark):
        # one primal model, only the cost changes, primal simplex re-solves.
        hs = _highs.new_highs(_GEOM_OPTIONS)
        _highs.pass_lp(hs, np.zeros(n_f), A_red, b, b, np.zeros(n_f), np.full(n_f, np.inf),
                       maximize=True)
        prev = [None]

        def solve(j, sense):
            if prev[0] is not None:
                hs.changeColCost(prev[0], 0.0)
            hs.changeColCost(int(j), float(sense))
            first = prev[0] is None
            prev[0] = int(j)
            name, x, fun, msg = _highs.run(hs)
            solve.pivots[0] += int(max(hs.getInfo().simplex_iteration_count, 0))
            if first:
                # From scratch the dual simplex; afterwards the basis stays
                # primal feasible: primal simplex.
                hs.setOptionValue("simplex_strategy", _WARM_STRATEGY)
            if name == "AMBIGUOUS":
                name = "UNBOUNDED"    # P is known to be non-empty
            return name, x, fun, msg
    else:
        def solve(j, sense):
            c = np.zeros(n_f)
            c[j] = sense
            r = solve_lp(c, A_eq=A_red, b_eq=b, lb=0.0, maximize=True, backend=backend)
            return r.status.name, r.x, r.fun, r.message
    solve.pivots = [0]
    return solve


def _dual_solver(A_red, b: np.ndarray):
    r"""A warm-started HiGHS solver of ``max sense * x_j  s.t.  A_red x = b, x >= 0``.

    Solves the LP dual, ``min b.y  s.t.  A_red^T y >= sense * e_j`` (y free),
    in one model: from one coordinate to the next only two row bounds change,
    so the previous optimal basis stays *dual* feasible and HiGHS' dual
    simplex (dual steepest edge, cost perturbation) starts from it. The
    primal maximiser is the vector of row duals.

    Parameters
    ----------
    A_red : scipy.sparse (rank, n_f), rank >= 1
    b : (rank,) float
        In LP units.

    Returns
    -------
    solve : callable ``(j, sense) -> (status name, x (n_f,) or None, max, message)``
        ``sense`` is +1 (maximise x_j) or -1 (maximise -x_j); the returned
        objective is the maximum in that sense. ``solve.pivots`` is a
        one-element list counting simplex pivots; ``solve.highs`` is the
        HiGHS model (its basis after the last solve).

    Notes
    -----
    Measured on F_0, N = 1024, z = 5 (n = 2558, rank 2045), 60 warm-started
    maximisations in the order of :func:`_max_chain`: 720 dual simplex
    pivots and 0.23 CPU-s per LP against 1745 primal simplex pivots and
    0.38 CPU-s for the primal model with only its cost changed (loaded
    machine). Devex or Dantzig pricing, no cost perturbation, no scaling or
    looser tolerances did not help (1642 / 5508 / 721 / 715 / 760 pivots).
    """
    n_f = A_red.shape[1]
    hs = _highs.new_highs(_GEOM_OPTIONS)
    _highs.pass_lp(hs, b, sp.csr_array(A_red.T), np.zeros(n_f), np.full(n_f, np.inf),
                   np.full(A_red.shape[0], -np.inf), np.full(A_red.shape[0], np.inf),
                   maximize=False)
    prev = [None]

    def solve(j, sense):
        if prev[0] is not None:
            hs.changeRowBounds(prev[0], 0.0, _highs.INF)
        hs.changeRowBounds(int(j), float(sense), _highs.INF)
        prev[0] = int(j)
        name, x, fun, msg, piv = _highs.run_for_row_duals(hs)
        solve.pivots[0] += piv
        if name in ("NUMERICAL", "LIMIT"):
            # A warm-started re-solve can end in numerical trouble (measured:
            # 1 of 2582 LPs, F_0 at N = 1024, z = 5): solve this one again
            # from scratch; the next LP warm-starts from the new basis.
            hs.clearSolver()
            name, x, fun, msg2, piv = _highs.run_for_row_duals(hs)
            solve.pivots[0] += piv
            msg = f"{msg2} (re-solved from scratch after: {msg})"
        # The primal is feasible (P is not empty), so the dual cannot be
        # unbounded: an infeasible (or "unbounded or infeasible") dual means an
        # unbounded primal.
        if name in ("INFEASIBLE", "AMBIGUOUS"):
            return "UNBOUNDED", None, float("inf"), msg + " (of the dual LP)"
        if name == "UNBOUNDED":
            return "NUMERICAL", None, float("nan"), msg + " (of the dual LP: impossible for P non-empty)"
        return name, x, fun, msg

    solve.pivots = [0]
    solve.highs = hs       # for diagnostics (benchmarks/bench_polytope.py --facet-floor reads the basis)
    return solve


def _masked_bounds(lo, hi, st, n_lp, backend, want) -> FacetBounds:
    lo[~want] = np.nan
    hi[~want] = np.nan
    st[:, ~want] = None
    return FacetBounds(_readonly(lo), _readonly(hi), st, n_lp, backend)
