r"""Polytopes in standard form, :math:`P = \{x \in \mathbb{R}^n : A x = b,\ x \ge 0\}`.

The geometry (affine hull, dimension, implicit equalities, Chebyshev centre,
coordinate ranges, optimal faces) is computed by linear programming and one
rank-revealing factorisation (a dense pivoted QR, or a sparse factorisation
of ``A A^T`` for large sparse A); nothing here knows about grains.
:class:`Polytope` holds the data and the cached results; the hull reduction
lives in :mod:`polytope.hull`, the coordinate ranges in :mod:`polytope.facets`.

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
.. [5] Gueler & Ye, "Convergence behavior of interior-point algorithms",
   Math. Prog. 60, 215 (1993), doi:10.1007/BF01580610.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from functools import cached_property
from types import MappingProxyType

import numpy as np
import scipy.sparse as sp

from . import highs
from .validation import check_array, check_scalar, readonly
from .errors import InfeasiblePolytopeError, InvalidPolytopeError, LPError, NumericalWarning
from .facets import FacetBounds, compute_facet_bounds
from .hull import AffineHull, ChebyshevResult, check_route, compute_hull, solve_chebyshev
from .lp import LPResult, LPStatus, check_backend, solve_lp
from .qp import project_nonneg

__all__ = ["Polytope", "OptimalFace", "ProjectionResult"]

#: HiGHS' interior point solver for :meth:`Polytope.optimal_face`: no
#: crossover (it would move to a vertex), no presolve (its postsolve can
#: return zero duals for coordinates that are tiny but positive, which
#: blurs the partition), tight tolerances.
_FACE_IPM_OPTIONS = MappingProxyType(dict(
    solver="ipm", run_crossover="off", presolve="off", ipm_optimality_tolerance=1e-12,
    primal_feasibility_tolerance=1e-10, dual_feasibility_tolerance=1e-10))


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
    hull_route : {"auto", "dense", "sparse"}, optional
        Route of the rank phase of :attr:`hull` (see
        :func:`polytope.hull.compute_hull`): "dense" (pivoted QR, an
        orthonormal ``hull.basis``), "sparse" (sparse factorisation,
        ``hull.basis`` None, ``hull.factor`` set), "auto" (default: dense for
        small problems that fit memory, sparse otherwise).

    Raises
    ------
    InvalidPolytopeError
        On wrong shapes, non-finite entries, n == 0, or an unknown ``hull_route``.

    Notes
    -----
    The reduction (:attr:`hull`, :func:`polytope.hull.compute_hull`) runs
    three phases [1]_:

    1. *Implicit equalities.* With U the undecided coordinates, solve
       ``max sum_{i in U} s_i  s.t.  A x = b, x_i >= s_i, 0 <= s_i <= 1``
       (b scaled so that a typical coordinate is 1); every coordinate with
       ``s_i`` or ``x_i`` above ``tol`` is free (positive somewhere on P).
       Repeat over the rest, warm-started, with the cap on s_i lowered to
       1e-2, 1e-3, ... (down to 100 tol), until no new one is found: those
       are 0 on all of P. Infeasibility here means P is empty. The lowered
       caps let one interior-ish point lift many coordinates at once.
    2. *Rank.* QR with column pivoting of ``A[:, free]^T`` (rows of A first
       scaled to unit norm) gives the rank ``r`` [3]_, the independent rows
       (the first r pivots) and an orthonormal null-space basis (the trailing
       columns of the full Q). The sparse route instead factorises
       ``A_F A_F^T`` without pivoting: dependent rows have pivots at the
       rounding level, and are verified to lie in the span of the others;
       ``row_norms`` come from the diagonal of the projector, by selected
       inversion (:mod:`polytope.sparse_factor`).
    3. *Interior point.* The Chebyshev centre within the hull [2]_,
       ``max r  s.t.  A x = b, x_i >= r * row_norms[i] (i free)``.

    Examples
    --------
    The unit square ``[0, 1]^2`` as ``{x + s = 1, (x, s) >= 0}`` in R^4:

    >>> import numpy as np
    >>> from polytope import Polytope
    >>> P = Polytope(np.hstack([np.eye(2), np.eye(2)]), np.ones(2))
    >>> P
    Polytope(m=2, n=4, nnz=4)
    >>> P.dim, P.hull.rank, P.is_bounded
    (2, 2, True)
    >>> P.hull.x0.round(9)
    array([0.5, 0.5, 0.5, 0.5])
    >>> round(P.maximize([1.0, 2.0, 0.0, 0.0]).fun, 9)
    3.0
    >>> P.contains([1.0, 0.0, 0.0, 1.0])
    True

    A hidden implicit equality: the rows force ``x_3 = 0`` although neither
    says so, and what is left is the unit simplex in R^3:

    >>> Q = Polytope([[1.0, 1, 1, 0], [1, 1, 1, 1]], [1.0, 1])
    >>> Q.dim, Q.hull.implicit_zeros
    (2, array([3]))

    The same hull by the sparse route (no basis; the factor of ``A A^T``):

    >>> S = Polytope([[1.0, 1, 1, 0], [1, 1, 1, 1]], [1.0, 1], hull_route="sparse")
    >>> S.dim, S.hull.route, S.hull.basis is None, S.hull.row_norms.round(6)
    (2, 'sparse', True, array([0.816497, 0.816497, 0.816497, 0.      ]))
    """

    A: sp.csr_array
    b: np.ndarray
    tol: float = 1e-7
    hull_route: str = "auto"

    def __post_init__(self):
        # Normalise the constructor's own arguments (private read-only
        # copies); a frozen dataclass can set them only this way.
        A = _checked_matrix(self.A)
        b = _checked_rhs(self.b, A.shape)
        tol = check_scalar("tol", self.tol, lo=0.0, hi=1.0, lo_open=True, hi_open=True,
                           error=InvalidPolytopeError)
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "b", readonly(b))
        object.__setattr__(self, "tol", tol)
        check_route(self.hull_route)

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
        return check_array(name, x, shape=(self.n,), copy=True, error=InvalidPolytopeError)

    def _nonempty_hull(self) -> AffineHull:
        h = self.hull
        if h.empty:
            raise InfeasiblePolytopeError(
                f"the polytope is empty (A x = b, x >= 0 has no solution; m={self.m}, n={self.n})")
        return h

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
        tol = check_scalar("tol", tol, lo=0.0, error=InvalidPolytopeError)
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
        (x, d) [5]_: ``x_j >> |d_j|`` on the support of the face,
        ``|d_j| >> x_j`` on the coordinates that vanish on it. HiGHS' IPX,
        presolve off, crossover off, tolerances 1e-10 / 1e-12.

        Posing instead the equality ``c . x = value`` with the computed
        optimum leaves a sliver whose thickness is the error of ``value``,
        through which coordinates vanishing on the face can stay far above
        any tolerance: no tolerance on coordinates decides that face, while
        the partition of (x, d) does.

        Examples
        --------
        On the unit square ``{x + s = 1}``, ``x_0 + x_1`` is largest at the
        vertex (1, 1); ``x_0`` alone on the edge ``x_0 = 1``:

        >>> import numpy as np
        >>> from polytope import Polytope
        >>> P = Polytope(np.hstack([np.eye(2), np.eye(2)]), np.ones(2))
        >>> of = P.optimal_face([1.0, 1.0, 0.0, 0.0])
        >>> of.face.dim, round(of.value, 9), of.support, of.resolved
        (0, 2.0, array([ True,  True, False, False]), True)
        >>> P.optimal_face([1.0, 0.0, 0.0, 0.0]).face.dim
        1
        """
        c = self._vector(c, "c")
        if sense not in ("max", "min"):
            raise InvalidPolytopeError(f"sense must be 'max' or 'min', got sense={sense!r}")
        min_gap = check_scalar("min_gap", min_gap, lo=0.0, error=InvalidPolytopeError)
        support, gap, message = _optimal_support(self._nonempty_hull(), c, sense)
        face = self._with_zeros(np.flatnonzero(~support))
        resolved = gap >= min_gap and not face.is_empty
        value = float(c @ face.hull.x0) if not face.is_empty else float("nan")
        if not resolved:
            warnings.warn(
                f"optimal_face: the partition of the interior-point solution is not reliable "
                f"(log10(x/|d|) gap {gap:.3g} decades, min_gap {min_gap:g}; face empty: "
                f"{face.is_empty})", NumericalWarning, stacklevel=2)
        return OptimalFace(face, value, readonly(support), gap, bool(resolved), message)

    def _with_zeros(self, zero: np.ndarray) -> "Polytope":
        """P with the rows ``x_j = 0`` (j in `zero`) appended."""
        E = sp.csr_array((np.ones(zero.size), (np.arange(zero.size), zero)), shape=(zero.size, self.n))
        return Polytope(sp.vstack([self.A, E], format="csr"), np.r_[self.b, np.zeros(zero.size)],
                        tol=self.tol, hull_route=self.hull_route)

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
                       options=highs.GEOM_OPTIONS)
        res.strict()
        return bool(res.fun <= 1e-7)

    # ------------------------------------------------------------------- hull
    @cached_property
    def _reduction(self) -> tuple[AffineHull, ChebyshevResult | None]:
        # The reduction's interior point is the Chebyshev centre (HiGHS): kept
        # for chebyshev_center() when that LP was the exact one.
        return compute_hull(self.A, self.b, self.tol, self.hull_route)

    @cached_property
    def hull(self) -> AffineHull:
        """The affine hull (:class:`AffineHull`), computed once."""
        return self._reduction[0]

    # -------------------------------------------------------------- chebyshev
    def chebyshev_center(self, *, backend: str = "highs") -> ChebyshevResult:
        """Centre and radius of the largest ball inside P within its affine hull.

        Parameters
        ----------
        backend : {"highs", "scipy", "cvxpy"}
            The default's result is computed once (usually by the hull
            reduction itself); the others solve their LP on every call.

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
        with ``||B_i|| = hull.row_norms[i]`` (B an orthonormal basis of the
        hull's directions): within the hull the distance from x to the
        facet ``x_i = 0`` is ``x_i / ||B_i||`` [2]_. Solved in units where
        the typical coordinate is 1.

        Examples
        --------
        The unit simplex in R^3 has its centre at the centroid and radius
        ``1 / sqrt(n (n - 1)) = 1 / sqrt(6)``; the unit square
        ``{x + s = 1}`` has radius ``1 / sqrt(2)`` in R^4 (each facet
        ``x_i = 0`` is at distance ``x_i sqrt(2)`` within the hull):

        >>> import numpy as np
        >>> from polytope import Polytope
        >>> S = Polytope(np.ones((1, 3)), [1.0])
        >>> cc = S.chebyshev_center()
        >>> cc.center.round(6), round(cc.radius ** -2, 9), cc.status.name
        (array([0.333333, 0.333333, 0.333333]), 6.0, 'OPTIMAL')
        >>> sq = Polytope(np.hstack([np.eye(2), np.eye(2)]), np.ones(2)).chebyshev_center()
        >>> sq.center.round(9), round(sq.radius ** -2, 9)
        (array([0.5, 0.5, 0.5, 0.5]), 2.0)
        """
        backend = check_backend(backend)
        h = self._nonempty_hull()
        if backend == "highs":
            return self._chebyshev_highs
        return solve_chebyshev(h, backend)

    @cached_property
    def _chebyshev_highs(self) -> ChebyshevResult:
        h, center = self._reduction
        return center if center is not None else solve_chebyshev(h, "highs")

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
            LIMIT.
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
            Computed on every call (the LPs are costly for large n: keep
            the result).

        Raises
        ------
        InfeasiblePolytopeError
            If P is empty.

        Notes
        -----
        Each maximum ``max x_j`` is solved as its LP dual,
        ``min b.y  s.t.  A^T y >= e_j``, in one HiGHS model: from j to the
        next coordinate only two row bounds change, the previous optimal
        basis stays dual feasible and the dual simplex re-solves from it;
        the maximiser is the vector of row duals. The next coordinate is the
        one largest, relative to the interior point, at the vertex just
        found. Above 400 maximisations they run as two independent chains
        (``jobs=2``: one per process); the minimisations left after pruning
        run as chains too, from 200 on. Maximisers of different coordinates
        share few zeros, so every LP needs many basis changes: for large n
        use ``indices=`` or ``time_limit=``.

        Known without an LP: implicit zeros (lo = hi = 0); ``lo = 0`` for any
        coordinate found at 0 (below ``tol * scale``) in an optimal vertex
        met so far, the vertices of the hull reduction included; a vertex of
        a D-dimensional polytope has at least D zero coordinates, so nearly
        all minimisations are pruned.

        Examples
        --------
        >>> import numpy as np
        >>> from polytope import Polytope
        >>> P = Polytope(np.hstack([np.eye(2), np.eye(2)]), np.ones(2))
        >>> fb = P.facet_bounds()
        >>> fb.lo.round(9) + 0.0, fb.hi.round(9), fb.ok
        (array([0., 0., 0., 0.]), array([1., 1., 1., 1.]), True)
        >>> P.facet_bounds(indices=[1]).hi.round(9)
        array([nan,  1., nan, nan])
        """
        backend = check_backend(backend)
        time_limit = check_scalar("time_limit", time_limit, lo=0.0, lo_open=True, allow_none=True,
                                  error=InvalidPolytopeError)
        jobs = check_scalar("jobs", jobs, kind="int", lo=1, error=InvalidPolytopeError)
        idx = None if indices is None else self._indices(indices)
        return compute_facet_bounds(self._nonempty_hull(), self.tol, backend, progress, idx,
                             time_limit, jobs=jobs)

    def _indices(self, indices) -> np.ndarray:
        try:
            idx = np.unique(np.asarray(indices, dtype=np.int64).ravel())
        except (TypeError, ValueError) as e:
            raise InvalidPolytopeError(f"indices must be integers, got indices={indices!r:.80}") from e
        if idx.size and (idx[0] < 0 or idx[-1] >= self.n):
            raise InvalidPolytopeError(
                f"indices must lie in [0, {self.n}), got indices with range [{idx[0]}, {idx[-1]}]")
        return idx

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
        squares through the factor of the hull) and clipping of the tiny
        negatives this creates, twice.
        """
        x = self._vector(x, "x")
        eps = check_scalar("eps", eps, lo=0.0, lo_open=True, error=InvalidPolytopeError)
        max_iter = check_scalar("max_iter", max_iter, kind="int", lo=1, error=InvalidPolytopeError)
        h = self._nonempty_hull()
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
        return ProjectionResult(readonly(y), float(np.linalg.norm(y - x)), eq, mn, status, message)

    def project(self, x) -> np.ndarray:
        """Nearest point of P to x; ``projection(x).x``. See :meth:`projection`."""
        return self.projection(x).x


# =====================================================================
# Input checks of the constructor
# =====================================================================

def _checked_matrix(A) -> sp.csr_array:
    """A as a private read-only float64 csr_array with at least one column, finite."""
    if sp.issparse(A):
        try:
            A = sp.csr_array(A, dtype=np.float64, copy=True)
        except (TypeError, ValueError) as e:
            raise InvalidPolytopeError(f"A must be a real matrix, got A of dtype {A.dtype}") from e
    else:
        # finiteness is checked below, on the sparse entries (naming row and column)
        A = sp.csr_array(check_array("A", A, ndim=2, copy=True, finite=False, error=InvalidPolytopeError))
    if A.ndim != 2:
        raise InvalidPolytopeError(f"A must be 2-D, got A with shape {A.shape}")
    if A.shape[1] == 0:
        raise InvalidPolytopeError(f"A must have at least one column, got A with shape {A.shape}")
    A.sum_duplicates()
    A.eliminate_zeros()
    if not np.all(np.isfinite(A.data)):
        k = int(np.flatnonzero(~np.isfinite(A.data))[0])
        row = int(np.searchsorted(A.indptr, k, side="right") - 1)
        raise InvalidPolytopeError(
            f"A must be finite, got A[{row}, {int(A.indices[k])}]={float(A.data[k])}")
    for part in (A.data, A.indices, A.indptr):
        part.setflags(write=False)
    return A


def _checked_rhs(b, shape: tuple[int, int]) -> np.ndarray:
    """b as a private float64 copy of shape (m,), finite."""
    b = check_array("b", b, ndim=1, copy=True, error=InvalidPolytopeError)
    if b.shape[0] != shape[0]:
        raise InvalidPolytopeError(
            f"b must have shape ({shape[0]},) to match A with shape {shape}, got b with shape {b.shape}")
    return b


# =====================================================================
# Optimal face
# =====================================================================

def _optimal_support(h: AffineHull, c: np.ndarray, sense: str):
    """The support of the optimal face of ``sense c . x`` over the non-empty hull `h`.

    Returns
    -------
    support : (n,) bool
        Coordinates positive on the relative interior of the optimal face.
    gap : float
        Decades between the two sides of the partition (inf if one is empty).
    message : str
        The interior-point solver's status, or why none was needed.
    """
    fidx = np.flatnonzero(h.free)
    n_f = fidx.size
    sgn = 1.0 if sense == "max" else -1.0
    cf = c[fidx]
    cs = float(np.max(np.abs(cf))) if n_f else 0.0
    support = np.zeros(h.n, bool)
    gap, message = float("inf"), "constant objective on P: the face is P"
    if n_f and cs > 0 and h.rank:
        hs = highs.new_highs(_FACE_IPM_OPTIONS)
        b = h.b_red / h.scale
        highs.pass_lp(hs, sgn * cf / cs, h.A_red, b, b, np.zeros(n_f), np.full(n_f, np.inf),
                       maximize=True)
        hs.run()
        ms = hs.getModelStatus()
        name = highs.STATUS_MAP.get(ms, "NUMERICAL")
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
    return support, gap, message
