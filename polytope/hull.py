r"""The affine hull of a polytope ``P = {x : A x = b, x >= 0}`` and its Chebyshev centre.

:func:`compute_hull` is the reduction behind :attr:`polytope.Polytope.hull`.
It runs three phases, each a function of its own:

1. :func:`implicit_equalities`: LPs decide which coordinates are positive
   somewhere on P; the others are the implicit equalities ``x_i = 0`` [1]_.
2. The rank, the independent rows and the directions of the hull, by one of
   two routes:

   * dense (:func:`rank_and_basis`): a QR with column pivoting of the free
     columns gives an orthonormal basis of the directions [3]_;
   * sparse (:func:`_rank_sparse`): the pivots of an unpivoted sparse
     factorisation of ``A A^T`` give the dependent rows, verified on a
     factorisation of the kept rows (:func:`polytope.sparse_factor.independent_rows`),
     and a selected inversion gives the diagonal of the projector onto the
     directions (:meth:`polytope.sparse_factor.SparseProjector.projector_diag`)
     [4]_; memory O(nnz of the factor), no basis.

3. :func:`interior_point`: the Chebyshev centre within the hull [2]_, a
   point of the relative interior.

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
.. [4] Erisman & Tinney, "On computing certain elements of the inverse of a
   sparse matrix", Commun. ACM 18, 177 (1975), doi:10.1145/360680.360704.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg  # noqa: F401  (sp.linalg.norm)

from . import highs
from .validation import readonly
from .errors import InfeasiblePolytopeError, InvalidPolytopeError, LPError, NumericalWarning
from .lp import LPResult, LPStatus, solve_lp, solve_lp_clarabel
from .memory import check_fits, fits
from .sparse_factor import SparseProjector, independent_rows

__all__ = ["AffineHull", "ChebyshevResult", "HULL_ROUTES", "IMPLICIT_ROUTES", "compute_hull",
           "solve_chebyshev", "check_route", "check_implicit", "chebyshev_lp",
           "pivoted_qr_null_space", "row_normalise", "implicit_equalities", "rank_and_basis", "interior_point"]

#: Routes of the rank phase: "auto" chooses (see :func:`compute_hull`).
HULL_ROUTES = ("auto", "dense", "sparse")

#: Routes of the implicit-equality phase (see :func:`compute_hull`).
IMPLICIT_ROUTES = ("auto", "lp", "centre")

#: Relative tolerance on |R_kk| / |R_00| of the pivoted QR, as in
#: ``numpy.linalg.matrix_rank`` (max(shape) * eps), times 10 for safety
#: against the slightly weaker rank revelation of pivoted QR versus SVD.
_RANK_RTOL_FACTOR = 10.0

#: ``route="auto"`` takes the dense route up to this many free coordinates
#: (where it fits memory): above it the sparse route is faster on force
#: spaces (rank phase alone, measured from N = 32 to 512 disks: even at
#: n_free ~ 380).
_AUTO_DENSE_MAX_FREE = 400

#: Above this many columns the from-scratch LPs of the reduction (first
#: implicit-equality round, Chebyshev centre) go to HiGHS' interior point
#: solver (IPX) instead of the dual simplex.
_IPM_MIN_COLS = 1000

#: HiGHS simplex_strategy after a cost change (4: primal simplex, the basis
#: being primal feasible).
_WARM_STRATEGY = 4

#: Cap on the radius (LP units) of the Chebyshev LP that gives the interior
#: point, so that an unbounded P still yields a point.
_X0_RADIUS_CAP = 1e4


@dataclass(frozen=True, eq=False)
class AffineHull:
    r"""The affine hull of a polytope ``P = {x : A x = b, x >= 0}``.

    ``aff P = {x : A x = b, x[~free] = 0} = x0 + {d : A_red d_F = 0, d[~free] = 0}``.

    Attributes
    ----------
    n : int
        Ambient dimension.
    free : (n,) bool
        False for the implicit equalities: coordinates equal to 0 on all of P.
    x0 : (n,) float
        A point of the relative interior (the Chebyshev centre within the
        hull when it is bounded); ``x0[~free] == 0``. nan if P is empty.
    basis : (n, D) float or None
        Orthonormal columns spanning ``{d : A d = 0, d[~free] = 0}``; rows of
        implicit zeros are 0. None on the sparse route: use ``factor``.
    rank : int
        Rank of ``A[:, free]``.
    dim : int
        ``D = n_free - rank``; 0 for a single point, -1 if P is empty.
    row_norms : (n,) float
        ``||basis[i, :]|| = sqrt(P_ii)``, P the orthogonal projector onto the
        directions of the hull: the distance, within the hull, from a point x
        to the facet ``x_i = 0`` is ``x_i / row_norms[i]``. 0 on implicit
        zeros (and on coordinates constant over P).
    A_red : scipy.sparse.csr_array (rank, n_free)
        Linearly independent rows of ``A[:, free]``, each scaled to unit
        Euclidean norm (over all of A's columns): in the pivot order of the
        QR on the dense route, in increasing row order on the sparse route.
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
    route : str
        ``"dense"`` or ``"sparse"``: how the rank phase ran.
    factor : polytope.sparse_factor.SparseProjector or None
        The factorisation of ``A_red A_red^T`` (projector, solves, re-sync)
        on the sparse route; None on the dense route (where the QR factor
        serves) and when ``rank == 0``.
    pivot_gap : float
        Evidence of the rank: the smallest kept pivot over the largest
        dropped one, pivots of the Gram matrix ``A A^T`` (squared distances
        of rows from the span of the rows before them): from the factor on
        the sparse route, ``(|R_kk| / |R_k+1,k+1|)^2`` at the cut of the QR
        on the dense route; inf if no row was dropped.
    nnz_factor : int
        Stored entries of the factor that serves :meth:`resync`: L and U on
        the sparse route, the triangle of R on the dense route.
    timings : dict
        CPU seconds of the three phases ``"implicit"``, ``"rank"``, ``"x0"``.
    """

    n: int
    free: np.ndarray
    x0: np.ndarray
    basis: np.ndarray | None
    rank: int
    dim: int
    row_norms: np.ndarray
    A_red: sp.csr_array
    b_red: np.ndarray
    empty: bool
    scale: float
    rows: np.ndarray
    n_lp: int
    route: str
    factor: SparseProjector | None
    pivot_gap: float
    nnz_factor: int
    # R factor (rank, rank) of the pivoted QR, A_red^T = Q1 R11, so that
    # A_red A_red^T = R11^T R11 (least-squares corrections without Q1); None
    # on the sparse route.
    _R11: np.ndarray | None = field(repr=False)
    # Coordinates seen at (numerically) 0 in some feasible LP solution.
    _zero_seen: np.ndarray = field(repr=False)
    #: CPU seconds of the phases ("implicit", "rank", "x0"), for benchmarks.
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
        return _project_affine(x, self.free, self.A_red, self.b_red, self._R11, self.factor)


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
class _Implicit:
    """What phase 1 found: the free coordinates and the LP unit."""

    empty: bool
    free: np.ndarray        # (n,) bool
    zero_seen: np.ndarray   # (n,) bool: at 0 in some LP solution met
    scale: float            # typical positive coordinate
    point: np.ndarray       # (n,) the last feasible point met
    n_lp: int


@dataclass(frozen=True, eq=False)
class _Subspace:
    """What phase 2 found: the independent rows and the directions of the hull."""

    rank: int
    dim: int
    rows: np.ndarray        # (rank,) int
    A_red: sp.csr_array     # (rank, n_free)
    b_red: np.ndarray       # (rank,)
    R11: np.ndarray | None  # (rank, rank); None on the sparse route
    basis: np.ndarray | None  # (n, D); None on the sparse route
    row_norms: np.ndarray   # (n,)
    route: str = "dense"
    factor: SparseProjector | None = None
    pivot_gap: float = float("inf")
    nnz_factor: int = 0
    consistent: bool = True   # False: a dropped row contradicts the kept ones (P empty)


def check_implicit(implicit) -> str:
    """``implicit`` if it is one of :data:`IMPLICIT_ROUTES`, else InvalidPolytopeError."""
    if not isinstance(implicit, str) or implicit not in IMPLICIT_ROUTES:
        raise InvalidPolytopeError(
            f"implicit must be one of {', '.join(map(repr, IMPLICIT_ROUTES))}; got {implicit!r}")
    return implicit


def check_route(route) -> str:
    """``route`` if it is one of :data:`HULL_ROUTES`, else InvalidPolytopeError."""
    if not isinstance(route, str) or route not in HULL_ROUTES:
        raise InvalidPolytopeError(
            f"hull_route must be one of {', '.join(map(repr, HULL_ROUTES))}; got {route!r}")
    return route


def compute_hull(A: sp.csr_array, b: np.ndarray, tol: float, route: str = "auto",
                 implicit: str = "auto") -> tuple[AffineHull, ChebyshevResult | None]:
    """The affine hull of ``{x : A x = b, x >= 0}``, and its Chebyshev centre if found on the way.

    Parameters
    ----------
    A : scipy.sparse.csr_array (m, n) float
    b : (m,) float
    tol : float
        Relative tolerance of the implicit zeros (see :class:`polytope.Polytope`).
    route : {"auto", "dense", "sparse"}
        Rank phase. "dense": pivoted QR and an orthonormal basis (memory
        O(n_free (m + D))); "sparse": sparse factorisation, no basis (memory
        O(nnz of the factor)); "auto": dense up to a few hundred free
        coordinates (where it is the faster) if it fits the memory limit,
        else sparse. The sparse route falls back to the dense one, with a
        NumericalWarning, when its rank is not established (pivot gap below
        :data:`polytope.sparse_factor.PIVOT_GAP_MIN` or a dropped row off the
        span of the kept ones).
    implicit : {"auto", "lp", "centre"}
        Phase 1. "lp": rounds of LPs from the start
        (:func:`implicit_equalities`); "centre": first the rank phase and
        the Chebyshev LP as if every coordinate were free
        (:func:`_centre_probe`): a point of that LP positive on every
        coordinate proves them all free, and phases 1 and 3 are then that
        one LP; otherwise the LP rounds decide the coordinates it left at 0
        (and the hull is reduced again). "auto": "centre" above
        :data:`_IPM_MIN_COLS` columns, else "lp". Both give the same free
        set: a coordinate is free only at a feasible point where it is
        positive, an implicit zero only by an LP round with optimum 0.

    Returns
    -------
    hull : AffineHull
    center : ChebyshevResult or None
        The Chebyshev centre when the LP of the interior point already is
        the Chebyshev LP (dim > 0, the radius cap not reached); None
        otherwise. Its backend is ``"highs"``, or ``"clarabel"`` for the
        interior point method of the large LPs (:data:`_IPM_MIN_COLS`).

    Raises
    ------
    InvalidPolytopeError
        If ``route`` is not one of :data:`HULL_ROUTES` or ``implicit`` not
        one of :data:`IMPLICIT_ROUTES`.
    MemoryLimitError
        If the dense route is needed (``route="dense"``, or a fallback) and
        its arrays do not fit the memory limit; raised before allocating.
    """
    route = check_route(route)
    n = A.shape[1]
    An, bn = row_normalise(A, b)
    # Rows with A_i = 0: consistent iff b_i = 0 (HiGHS would also say so).
    zero_rows = np.asarray(sp.linalg.norm(A, axis=1) == 0) if A.shape[0] else np.zeros(0, bool)
    if np.any(zero_rows & (b != 0)):
        return _empty_hull(n, 0), None
    implicit = check_implicit(implicit)
    if implicit == "auto":
        implicit = "centre" if n > _IPM_MIN_COLS else "lp"
    probe = _centre_probe(An, bn, tol, route) if implicit == "centre" else None
    if probe is not None and probe.imp.free.all():
        imp, sub, (x0, radius, lp) = probe.imp, probe.sub, probe.interior
        timings = dict(implicit=probe.t_lp, rank=probe.t_rank, x0=0.0)
    else:
        t0 = time.process_time()
        imp = implicit_equalities(An, bn, tol, None if probe is None else probe.imp)
        if imp.empty:
            return _empty_hull(n, imp.n_lp), None
        t1 = time.process_time()
        sub = _rank_phase(An, bn, imp.free, route)
        if not sub.consistent:
            return _empty_hull(n, imp.n_lp), None
        t2 = time.process_time()
        x0, radius, lp = interior_point(sub, imp, tol)
        timings = dict(implicit=t1 - t0, rank=t2 - t1, x0=time.process_time() - t2)
        if probe is not None:
            timings.update(implicit=t1 - t0 + probe.t_lp, rank=t2 - t1 + probe.t_rank)
    hull = AffineHull(
        n=n, free=readonly(imp.free.copy()), x0=readonly(x0), basis=sub.basis, rank=sub.rank,
        dim=sub.dim, row_norms=sub.row_norms, A_red=sub.A_red, b_red=sub.b_red,
        empty=False, scale=imp.scale, rows=sub.rows, n_lp=imp.n_lp, route=sub.route,
        factor=sub.factor, pivot_gap=sub.pivot_gap, nnz_factor=sub.nnz_factor, _R11=sub.R11,
        _zero_seen=readonly(imp.zero_seen.copy()), timings=timings)
    center = None
    if lp is not None:
        center = ChebyshevResult(hull.x0, radius, lp.status, lp.message, lp.backend)
    return hull, center


def row_normalise(A: sp.csr_array, b: np.ndarray):
    norms = sp.linalg.norm(A, axis=1) if A.shape[0] else np.zeros(0)
    norms = np.asarray(norms, dtype=float)
    safe = np.where(norms > 0, norms, 1.0)
    D = sp.diags_array(1.0 / safe)
    return sp.csr_array(D @ A), b / safe


def _empty_hull(n: int, n_lp: int) -> AffineHull:
    return AffineHull(
        n=n, free=readonly(np.zeros(n, bool)), x0=readonly(np.full(n, np.nan)),
        basis=readonly(np.zeros((n, 0))), rank=0, dim=-1,
        row_norms=readonly(np.zeros(n)), A_red=sp.csr_array((0, 0)),
        b_red=readonly(np.zeros(0)), empty=True, scale=float("nan"),
        rows=readonly(np.zeros(0, int)), n_lp=n_lp, route="dense", factor=None,
        pivot_gap=float("inf"), nnz_factor=0,
        _R11=readonly(np.zeros((0, 0))), _zero_seen=readonly(np.zeros(n, bool)))


def _project_affine(x, free, A_red, b_red, R11, factor=None) -> np.ndarray:
    """``x`` projected orthogonally onto ``{A_red x_F = b_red, x[~free] = 0}``.

    ``x <- x - A^T (A A^T)^{-1} (A x - b)`` with ``A A^T = R^T R`` (dense
    route) or the sparse factor; a second pass (iterative refinement)
    brings the residual to rounding.
    """
    x = np.array(x, dtype=np.float64, copy=True)
    out = np.zeros(free.size)
    xf = x[free]
    if A_red.shape[0]:
        for _ in range(2):
            if factor is not None:
                xf, _ = factor.resync(xf)
            else:
                z = sla.solve_triangular(R11, A_red @ xf - b_red, trans="T", check_finite=False)
                xf = xf - A_red.T @ sla.solve_triangular(R11, z, check_finite=False)
    out[free] = xf
    return out


# ----------------------------------------------------------------- phase 1

def implicit_equalities(An: sp.csr_array, bn: np.ndarray, tol: float,
                         known: _Implicit | None = None) -> _Implicit:
    """Phase 1: the coordinates positive somewhere on P, by rounds of one warm LP.

    Each round solves
    ``max sum_{undecided} s_i  s.t.  A (s + t) = b / s0,  0 <= s_i <= u_i,  t >= 0``
    (``x = s + t``, so ``x_i >= s_i`` without n extra rows) in one HiGHS
    model whose basis carries over between rounds; every coordinate with
    ``s_i`` or ``x_i`` above ``tol`` (in units of the typical coordinate) is
    free. ``s0`` is the LP unit: the first round measures the typical
    positive coordinate ``scale`` (median of the positive entries of its
    solution) and, if far from the unit, the LP is re-posed with
    ``b / scale`` so that ``s_i <= 1`` means "a typical coordinate". When a
    round finds no new free coordinate the rest are 0 on all of P.
    Infeasibility in the first round means that P is empty. ``known``: the
    decisions of a feasible point met before (:func:`_centre_probe`), whose
    free coordinates need no round and whose LPs are counted in ``n_lp``.
    """
    n = An.shape[1]
    big = sp.hstack([An, An], format="csc")
    free = np.zeros(n, bool) if known is None else known.free.copy()
    zero_seen = np.zeros(n, bool) if known is None else known.zero_seen.copy()
    undecided = ~free
    s0, scale, n_lp, n_round = 1.0, None, 0 if known is None else known.n_lp, 1
    point = np.zeros(n) if known is None else known.point.copy()
    h = _implicit_model(big, bn / s0, undecided)
    while undecided.any():
        name, sol, msg, n_lp = _implicit_round(h, n_lp)
        if scale is None and name in ("INFEASIBLE", "AMBIGUOUS"):
            # The objective is bounded (s <= 1, t costs 0): "unbounded or
            # infeasible" can only mean infeasible.
            return _Implicit(True, free, zero_seen, float("nan"), point, n_lp)
        if name != "OPTIMAL":
            raise _lp_failure("implicit-equality LP of the hull reduction", name, msg)
        xs = sol[:n] + sol[n:]
        if scale is None:
            rel = _typical(xs)
            scale = s0 * rel
            if not 1e-2 <= rel <= 1e2:
                # Decisions of this round stay valid (x_i > tol*scale proves i free).
                free |= xs > tol * rel
                undecided &= ~free
                zero_seen |= xs <= tol * rel
                point = xs * s0
                s0 = scale
                h = _implicit_model(big, bn / s0, undecided)
                continue
        thr = tol * scale / s0
        zero_seen |= xs <= thr
        point = xs * s0
        new = undecided & ((sol[:n] > thr) | (xs > thr))
        if not new.any():
            break
        free |= new
        undecided &= ~new
        n_round += 1
        _lower_caps(h, undecided, max(10.0 ** (-n_round), 100 * tol) * scale / s0)
    return _Implicit(False, free, zero_seen, scale, point, n_lp)


def _typical(xs: np.ndarray) -> float:
    """Median of the positive entries of an LP solution (1 if there are none)."""
    pos = xs[xs > 1e-12 * max(1.0, float(np.max(xs)))]
    return float(np.median(pos)) if pos.size else 1.0


def _implicit_model(big: sp.csc_array, b: np.ndarray, undecided: np.ndarray):
    """A new HiGHS model of the implicit-equality LP with caps ``s_i <= 1`` on the undecided."""
    n = undecided.size
    opts = dict(highs.GEOM_OPTIONS)
    if n > _IPM_MIN_COLS:
        # From scratch IPX + crossover beats the dual simplex here; later
        # rounds are warm-started simplex from the crossover basis. HiGHS'
        # presolve reduces nothing here (no singleton or fixed column) and its
        # search for dependent equations, on rows made dense by the stress
        # constraints, costs more than the LP.
        opts.update(solver="ipm", presolve="off")
    hh = highs.new_highs(opts)
    u = undecided.astype(float)
    highs.pass_lp(hh, np.concatenate([u, np.zeros(n)]), big, b, b,
                   np.zeros(2 * n), np.concatenate([u, np.full(n, np.inf)]), maximize=True)
    return hh


def _implicit_round(h, n_lp: int):
    """Solve one round; return (status name, solution, message, LPs solved so far)."""
    name, sol, _, msg = highs.run(h)
    n_lp += 1
    if name == "NUMERICAL" and n_lp > 1:
        # A warm-started primal simplex can end "optimal" with a primal
        # infeasibility just above the tolerance after unscaling: re-solve
        # this round from scratch with the dual simplex.
        h.clearSolver()
        h.setOptionValue("simplex_strategy", 1)
        name, sol, _, msg = highs.run(h)
        n_lp += 1
    return name, sol, msg, n_lp


def _lower_caps(h, undecided: np.ndarray, u_lp: float) -> None:
    """Prepare the next round: costs on the undecided only, their caps lowered to ``u_lp``.

    The coordinates left are those a vertex with ``s ~ 1`` could not lift:
    asking for less (``u = 1e-2, 1e-3, ...`` of the typical coordinate, down
    to 100 tol) lets one interior-ish point lift them all at once. Only costs
    and the bounds of undecided ``s_i`` (now at 0) change, so the basis stays
    primal feasible: a warm start (decided ``s_i`` keep their bounds,
    harmless as ``x = s + t``).
    """
    n = undecided.size
    und = np.flatnonzero(undecided).astype(np.int32)
    h.changeColsCost(n, np.arange(n, dtype=np.int32), undecided.astype(float))
    h.changeColsBounds(und.size, und, np.zeros(und.size), np.full(und.size, u_lp))
    h.setOptionValue("solver", "simplex")
    h.setOptionValue("simplex_strategy", _WARM_STRATEGY)


@dataclass(frozen=True, eq=False)
class _Probe:
    """The Chebyshev LP solved as if every coordinate were free (:func:`_centre_probe`)."""

    imp: _Implicit          # free: positive at the LP's point; n_lp 1
    sub: _Subspace          # the rank phase on all coordinates
    interior: tuple         # (x0, radius, lp) as :func:`interior_point` returns them
    t_rank: float           # CPU seconds of the rank phase
    t_lp: float             # CPU seconds of the LP


def _centre_probe(An: sp.csr_array, bn: np.ndarray, tol: float, route: str) -> _Probe | None:
    """Phases 2 and 3 on all coordinates: a point that may prove every coordinate free.

    The rank phase runs on all columns and the Chebyshev LP within that
    affine hull ``max r  s.t.  x = t + r w,  t >= 0`` is solved (in the unit
    of the least-norm solution of ``A x = b``). Its point, projected onto
    ``{A x = b}``, is feasible; every coordinate above ``tol`` times its
    typical coordinate is free. If that is every coordinate, the hull on the
    free set is the one just computed and the LP is its Chebyshev LP. If not
    (implicit zeros force ``r = 0``; an interior point method then ends
    inside P, positive on most free coordinates), the LP rounds decide the
    rest (:func:`implicit_equalities` with ``known``).

    Returns None (nothing decided) when the probe cannot tell: a rank not
    established on all columns, an inconsistent or single-point system, or
    no point from the LP; the LP rounds then decide everything, as for
    ``implicit="lp"``.
    """
    n = An.shape[1]
    free = np.ones(n, bool)
    t0 = time.process_time()
    if route == "dense" or (route == "auto" and n <= _AUTO_DENSE_MAX_FREE
                            and fits(_dense_bytes(n, n, An.shape[0]))):
        sub = rank_and_basis(An, bn, free)
    else:
        with warnings.catch_warnings():
            # Inconclusive on all columns: return None and let the rounds decide.
            warnings.simplefilter("ignore", NumericalWarning)
            sub = _rank_sparse(An, bn, free)
    t1 = time.process_time()
    if sub is None or not sub.consistent or sub.dim <= 0:
        return None
    s0 = _typical(np.abs(_project_affine(np.zeros(n), free, sub.A_red, sub.b_red, sub.R11,
                                         sub.factor)))
    lp = chebyshev_lp(sub.A_red, sub.b_red / s0, sub.row_norms, _X0_RADIUS_CAP,
                       _large_lp_backend(n))
    t2 = time.process_time()
    if lp.x is None:
        return None
    x = _project_affine(lp.x[:n] * s0, free, sub.A_red, sub.b_red, sub.R11, sub.factor)
    scale = _typical(x)
    pos = x > tol * scale
    # A certificate only if feasible: every row of A (the dense route keeps
    # no record of the dropped rows' consistency), x >= 0 to the tolerance.
    res = np.abs(An @ x - bn)
    if np.any(res > 1e-9 * (abs(An) @ np.abs(x) + np.abs(bn))) or x.min() < -tol * scale:
        return None
    imp = _Implicit(False, pos, ~pos, scale, x, 1)
    r = lp.x[n]
    radius, center = float("nan"), None
    if lp.status is LPStatus.OPTIMAL and r < _X0_RADIUS_CAP * (1 - 1e-9):
        radius, center = float(r * s0), lp
    if pos.all() and r * s0 <= tol * scale:
        _warn_small_radius(r * s0, tol * scale, 4)
    return _Probe(imp, sub, (x, radius, center), t1 - t0, t2 - t1)


def _large_lp_backend(n_free: int) -> str:
    """Solver of the Chebyshev LP: CLARABEL above :data:`_IPM_MIN_COLS` columns, else HiGHS."""
    return "clarabel" if n_free > _IPM_MIN_COLS else "highs"


# ----------------------------------------------------------------- phase 2

def _rank_phase(An: sp.csr_array, bn: np.ndarray, free: np.ndarray, route: str) -> _Subspace:
    """Phase 2 on the route asked for ("auto" resolved here, see :func:`compute_hull`)."""
    n_f, k = int(free.sum()), An.shape[0]
    nbytes = _dense_bytes(free.size, n_f, k)
    if route == "auto":
        route = "dense" if n_f <= _AUTO_DENSE_MAX_FREE and fits(nbytes) else "sparse"
    if route == "dense":
        return rank_and_basis(An, bn, free)
    sub = _rank_sparse(An, bn, free)
    if sub is not None:
        return sub
    return rank_and_basis(An, bn, free, hint="the sparse rank test was inconclusive (see the "
                           "NumericalWarning): no route can establish the rank within the limit")


def _dense_bytes(n: int, n_f: int, k: int) -> float:
    """Bytes of the dense route: ``A_F^T`` (n_f x k) and its QR copy, the null-space
    block and its copy (n_f x D each), the basis (n x D)."""
    D = max(n_f - min(n_f, k), 0)
    return 8.0 * (2.0 * n_f * k + 2.0 * n_f * D + float(n) * D)


def rank_and_basis(An: sp.csr_array, bn: np.ndarray, free: np.ndarray,
                    hint: str = 'use hull_route="sparse" (no dense basis)') -> _Subspace:
    """Phase 2, dense route: rank, independent rows and null-space basis of ``A[:, free]``.

    Raises
    ------
    MemoryLimitError
        If the dense arrays (:func:`_dense_bytes`) exceed the memory limit.
    """
    n, m = free.size, An.shape[0]
    fidx = np.flatnonzero(free)
    n_f = fidx.size
    check_fits(f"the dense rank phase of the hull (QR of {n_f} x {m}, basis of {n} x "
               f"{max(n_f - min(n_f, m), 0)})", _dense_bytes(n, n_f, m), hint=hint)
    Af = sp.csr_array(An[:, fidx])
    keep_rows = np.flatnonzero(sp.linalg.norm(Af, axis=1) > 0) if m else np.zeros(0, int)
    gap = float("inf")
    if n_f == 0 or keep_rows.size == 0:
        rank, rows = 0, np.zeros(0, int)
        R11 = np.zeros((0, 0))
        N = np.eye(n_f)
    else:
        rank, piv, R11, N, gap = pivoted_qr_null_space(Af[keep_rows].toarray().T)
        rows = keep_rows[piv[:rank]]
    basis = np.zeros((n, n_f - rank))
    basis[fidx] = N
    return _Subspace(rank=rank, dim=n_f - rank, rows=readonly(rows),
                     A_red=sp.csr_array(An[rows][:, fidx]), b_red=readonly(bn[rows].copy()),
                     R11=readonly(R11), basis=readonly(basis),
                     row_norms=readonly(np.linalg.norm(basis, axis=1)), route="dense",
                     pivot_gap=gap, nnz_factor=rank * (rank + 1) // 2)


def _rank_sparse(An: sp.csr_array, bn: np.ndarray, free: np.ndarray) -> _Subspace | None:
    """Phase 2, sparse route: rank and independent rows by the pivots of ``A_F A_F^T``.

    Returns None (after a NumericalWarning) when the rank is not established
    (:attr:`polytope.sparse_factor.RowRank.clear`): the caller then takes
    the dense route. ``consistent=False`` when a dropped row's b contradicts
    the kept rows: P is empty. ``row_norms = sqrt(P_ii)`` from the factor's
    selected inverse.
    """
    n = free.size
    fidx = np.flatnonzero(free)
    n_f = fidx.size
    Af = sp.csr_array(An[:, fidx])
    nz = np.flatnonzero(sp.linalg.norm(Af, axis=1) > 0) if An.shape[0] else np.zeros(0, int)
    row_norms = np.zeros(n)
    if n_f == 0 or nz.size == 0:
        row_norms[fidx] = 1.0
        return _Subspace(rank=0, dim=n_f, rows=readonly(np.zeros(0, int)),
                         A_red=sp.csr_array((0, n_f)), b_red=readonly(np.zeros(0)), R11=None,
                         basis=None, row_norms=readonly(row_norms), route="sparse")
    rr = independent_rows(Af[nz], bn[nz])
    if not rr.clear:
        warnings.warn(
            f"hull: the sparse rank test is inconclusive (pivot gap {rr.pivot_gap:.3g}, "
            f"span residual of the dropped rows {rr.span_residual:.3g}); using the dense route",
            NumericalWarning, stacklevel=4)
        return None
    rows = nz[rr.kept]
    if not rr.consistent:
        return _Subspace(rank=rows.size, dim=-1, rows=readonly(rows), A_red=sp.csr_array((0, n_f)),
                         b_red=readonly(np.zeros(0)), R11=None, basis=None,
                         row_norms=readonly(row_norms), route="sparse", consistent=False)
    factor = rr.factor
    row_norms[fidx] = np.sqrt(factor.projector_diag())
    return _Subspace(rank=rows.size, dim=n_f - rows.size, rows=readonly(rows),
                     A_red=sp.csr_array(An[rows][:, fidx]), b_red=readonly(bn[rows].copy()),
                     R11=None, basis=None, row_norms=readonly(row_norms), route="sparse",
                     factor=factor, pivot_gap=rr.pivot_gap, nnz_factor=factor.nnz_factor)


def pivoted_qr_null_space(M: np.ndarray):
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
    gap : float
        ``(|R_kk| / |R_k+1,k+1|)^2`` at the cut k = rank (inf without a
        dropped column): the gap in the units of Gram-matrix pivots.

    Notes
    -----
    LAPACK dgeqp3 (QR with column pivoting, ``M P = Q R``) [3]_; the rank is
    the number of ``|R_kk| > rtol |R_00|``. The null space is spanned by the
    trailing columns of ``Q``; only the first ``rank`` Householder reflectors
    matter for them (the others act on the numerically-zero block), so
    ``N = H_1 ... H_rank [0; I]`` by dormqr, without forming the full Q.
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
    gap = float((d[rank - 1] / d[rank]) ** 2) if 0 < rank < d.size and d[rank] > 0 else float("inf")
    return rank, jpvt[:k] - 1, R11, N, gap


# ----------------------------------------------------------------- phase 3

def interior_point(sub: _Subspace, imp: _Implicit, tol: float):
    """Phase 3: a point of the relative interior, the Chebyshev centre within the hull.

    Returns
    -------
    x0 : (n,) float
    radius : float
        The Chebyshev radius (units of x); nan unless ``lp`` is given.
    lp : LPResult or None
        The Chebyshev LP, if it is the exact one (OPTIMAL, cap not reached);
        None for dim 0 (x0 is then the single point, from phase 1).
    """
    free, scale = imp.free, imp.scale
    if sub.dim == 0:
        x0 = _project_affine(np.where(free, imp.point, 0.0), free, sub.A_red, sub.b_red, sub.R11,
                             sub.factor)
        return x0, float("nan"), None
    n_f = int(free.sum())
    lp = chebyshev_lp(sub.A_red, sub.b_red / scale, sub.row_norms[free], _X0_RADIUS_CAP,
                       _large_lp_backend(n_f))
    if lp.x is None:
        raise _lp_failure("Chebyshev LP of the hull reduction", lp.status.name, lp.message)
    x0 = np.zeros(free.size)
    x0[free] = lp.x[:n_f] * scale
    x0 = _project_affine(x0, free, sub.A_red, sub.b_red, sub.R11, sub.factor)
    r = lp.x[n_f]
    if r <= tol:
        _warn_small_radius(r * scale, tol * scale, 4)
    if lp.status is LPStatus.OPTIMAL and r < _X0_RADIUS_CAP * (1 - 1e-9):
        return x0, float(r * scale), lp
    return x0, float("nan"), None


def _warn_small_radius(radius: float, floor: float, stacklevel: int) -> None:
    warnings.warn(
        f"the Chebyshev radius within the affine hull is {radius:.3g} "
        f"(<= tol * scale = {floor:.3g}): an implicit equality may have been missed",
        NumericalWarning, stacklevel=stacklevel)


def _lp_failure(what: str, status: str, message: str):
    return LPError(status, f"{what}: {message}", "highs")


def chebyshev_lp(A_red, b: np.ndarray, w: np.ndarray, cap: float | None,
                  backend: str) -> LPResult:
    """Solve the Chebyshev LP in LP units; the solution is (x_free, r).

    Parameters
    ----------
    A_red : scipy.sparse (rank, n_free)
    b : (rank,) float
        ``b_red / scale``.
    w : (n_free,) float
        Row norms of the hull basis on the free coordinates.
    cap : float or None
        Upper bound on r.
    backend : str
        A backend of :func:`polytope.lp.solve_lp`, or ``"clarabel"``:
        CLARABEL's interior point method (:func:`polytope.lp.solve_lp_clarabel`),
        HiGHS' (IPX, no crossover) if it does not end OPTIMAL.

    Notes
    -----
    Posed with ``x = t + w r`` (t >= 0), i.e.
    ``max r  s.t.  A_red t + (A_red w) r = b``: rank rows instead of
    rank + n_free.
    """
    n_f = w.size
    a = A_red @ w
    A_eq = sp.hstack([A_red, sp.csr_array(a[:, None])], format="csr")
    c = np.zeros(n_f + 1)
    c[-1] = 1.0
    ub = np.full(n_f + 1, np.inf)
    if cap is not None:
        ub[-1] = cap
    lp = None
    if backend == "clarabel":
        # A direct LDL^T of the KKT system: the dense column a and the dense
        # rows of A_red cost it little, unlike IPX's preconditioned normal
        # equations.
        lp = solve_lp_clarabel(c, A_eq=A_eq, b_eq=b, ub=ub, maximize=True)
        if lp.status is not LPStatus.OPTIMAL:
            lp, backend = None, "highs"
    if lp is None:
        opts = None
        if backend == "highs":
            opts = dict(highs.GEOM_OPTIONS)
            if n_f > _IPM_MIN_COLS:
                # One dense column (a) slows the simplex; IPX is accurate enough here.
                opts.update(solver="ipm", run_crossover="off")
        lp = solve_lp(c, A_eq=A_eq, b_eq=b, lb=0.0, ub=ub, maximize=True,
                      backend=backend, options=opts)
    if lp.x is None:
        return lp
    xr = np.array(lp.x, copy=True)
    xr[:n_f] += w * xr[n_f]
    return LPResult(lp.status, readonly(xr), lp.fun, lp.message, lp.backend)


def solve_chebyshev(h: AffineHull, backend: str) -> ChebyshevResult:
    """The Chebyshev centre within a non-empty hull, by a new LP on `backend`.

    ``max r  s.t.  A_red x_F = b_red,  x_i >= r ||B_i||  (i free),  r >= 0``
    with ``||B_i|| = h.row_norms[i]`` [2]_ (B any orthonormal basis of the
    directions), solved in units where the typical coordinate is 1. dim 0:
    the single point, radius 0.
    """
    if h.dim == 0:
        return ChebyshevResult(readonly(h.x0.copy()), 0.0, LPStatus.OPTIMAL,
                               "single point (dim 0): radius 0 by convention", backend)
    lp = chebyshev_lp(h.A_red, h.b_red / h.scale, h.row_norms[h.free], None, backend)
    if lp.status is LPStatus.UNBOUNDED:
        return ChebyshevResult(readonly(np.array(h.x0, copy=True)), float("inf"),
                               lp.status, lp.message, backend)
    if lp.x is None:
        return ChebyshevResult(readonly(np.full(h.n, np.nan)), float("nan"),
                               lp.status, lp.message, backend)
    n_f = h.n_free
    c = np.zeros(h.n)
    c[h.free] = lp.x[:n_f] * h.scale
    c = h.resync(c)
    return ChebyshevResult(readonly(c), float(lp.x[n_f] * h.scale), lp.status, lp.message,
                           backend)
