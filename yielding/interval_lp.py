"""The two LPs of a feasible stress interval: solve, re-solve, polish the vertex, classify.

The feasible interval of a linear functional ``tau = c . x`` over a force
space ``F = {x : A x = b, x >= 0}`` is ``[min c . x, max c . x]``: two linear
programs. :func:`yielding.yield_stress` (frictionless, ``x = f``) and
:func:`yielding.frictional_yield_stress` (Coulomb coordinates) both pose
them through :func:`solve_interval`, which

1. solves each end with the options below (:func:`solve_end`):
   interior point with crossover, so that the answer is a vertex;
2. optionally re-solves an end that came back INFEASIBLE or NUMERICAL
   (``resolve``): a caller that knows F is not empty asks another method;
3. re-solves the equalities on the support of each optimal vertex
   (:func:`polish_vertex`), so that the end point is feasible to rounding;
4. classifies each end (:class:`IntervalEnd`): the value ``c . x`` at the
   polished vertex when OPTIMAL, ``+-inf`` when UNBOUNDED, ``nan`` otherwise,
   with the solver's status and message kept.

Objective scaling
-----------------
The stress rows have entries O(1 / n_contacts): the solvers' absolute dual
and gap tolerances are then loose relative to the objective. The LP is posed
with the objective multiplied by ``scale`` (entries O(1)); the optimum is the
same vertex and the value is recomputed from it with the unscaled objective.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as sla

from polytope.lp import LPResult, LPStatus, check_backend, solve_lp, solve_lp_clarabel

__all__ = ["IntervalEnd", "IntervalLP", "solve_interval", "solve_end", "resolve_by_simplex",
           "polish_vertex", "LP_OPTIONS", "CLARABEL_MIN_COLS", "SIMPLEX_OPTIONS"]

#: Solver options of the interval LPs per backend. HiGHS: interior point +
#: crossover ends at a vertex like the simplex, with the same optimum, and is
#: faster than the default dual simplex on large networks; scipy: the same
#: through ``linprog(method="highs-ipm")`` (which runs crossover).
LP_OPTIONS = {"highs": {"solver": "ipm", "run_crossover": "on"},
              "scipy": {"method": "highs-ipm"}}

#: Above this many columns the "highs" backend first solves an interval LP
#: by CLARABEL's interior point method (a direct LDL^T of the KKT system,
#: which the dense stress rows do not fill) and moves its primal-dual
#: solution to an optimal vertex by HiGHS' crossover and simplex; IPX if that
#: does not end optimal.
CLARABEL_MIN_COLS = 5000

#: HiGHS options of the re-solve of :func:`resolve_by_simplex`.
SIMPLEX_OPTIONS = {"solver": "simplex", "presolve": "off"}


def solve_end(F, c, sense: int, backend: str = "highs") -> LPResult:
    """One end of the interval: ``min`` (``sense < 0``) or ``max`` (``sense > 0``) of ``c . x`` over F.

    Parameters
    ----------
    F : polytope.Polytope
        ``{x : A x = b, x >= 0}``.
    c : (n,) float
        Objective as posed to the solver (already scaled).
    sense : int
        -1 for the minimum, +1 for the maximum.
    backend : {"highs", "scipy", "cvxpy"}
        With ``"highs"`` and more than :data:`CLARABEL_MIN_COLS` columns,
        CLARABEL with HiGHS' crossover first (backend ``"clarabel+highs"``),
        interior point + crossover (:data:`LP_OPTIONS`) otherwise.

    Returns
    -------
    polytope.LPResult
        The raw answer (not polished).
    """
    # lp.solve_lp is the front end behind Polytope.maximize; called directly
    # only to pass the options above (Polytope.maximize takes none).
    check_backend(backend)
    if backend == "highs" and c.size > CLARABEL_MIN_COLS:
        r = solve_lp_clarabel(c, A_eq=F.A, b_eq=F.b, maximize=sense > 0, crossover=True)
        if r.status is LPStatus.OPTIMAL:
            return r
    return solve_lp(c, A_eq=F.A, b_eq=F.b, lb=0.0, maximize=sense > 0, backend=backend,
                    options=LP_OPTIONS.get(backend))


def resolve_by_simplex(c, A, b, sense: int, *, lb=0.0) -> LPResult:
    """Re-solve ``{A x = b, x >= lb}`` by HiGHS' dual simplex without presolve.

    The simplex tells an unbounded LP from an infeasible one where an
    interior-point answer may not (:data:`SIMPLEX_OPTIONS`).
    """
    return solve_lp(c, A_eq=A, b_eq=b, lb=lb, maximize=sense > 0, backend="highs",
                    options=SIMPLEX_OPTIONS)


def polish_vertex(F, x: np.ndarray) -> np.ndarray:
    """Re-solve the equalities on the support of a vertex (basic solution).

    Parameters
    ----------
    F : polytope.Polytope
    x : (n,) float
        An LP vertex of F.

    Returns
    -------
    (n,) float
        The vertex with ``A x = b`` to rounding, or `x` itself when it cannot
        be improved (see Notes).

    Notes
    -----
    An LP vertex satisfies ``A x = b`` only to the solver's primal tolerance.
    At the end points of the tau interval F_tau is a single point (or a thin
    face), so a residual at that tolerance can decide whether
    ``force_space(network, tau_max)`` is empty. With ``S = {x > 0}``
    (non-zero basic variables: linearly independent columns) the
    least-squares correction ``d`` of ``A_S d = b - A x`` is computed from the
    sparse augmented system ``[[I, A_S], [A_S^T, 0]] [r; d] = [b - A x; 0]``
    (one sparse LU; the two dense stress rows make ``A_S^T A_S`` dense, the
    augmented system avoids that), with one step of iterative refinement:
    the residual drops to rounding level. Interior-point answers (no exact
    zeros, more support columns than rows) and failures are returned
    unchanged.

    Examples
    --------
    >>> import numpy as np
    >>> from polytope import Polytope
    >>> F = Polytope(np.array([[1.0, 1.0, 1.0]]), np.array([1.0]))
    >>> polish_vertex(F, np.array([1.0 + 1e-9, 0.0, 0.0])).tolist()
    [1.0, 0.0, 0.0]
    """
    S = np.flatnonzero(x > 0)
    if S.size == 0 or S.size > F.m:
        return x
    A = F.A.tocsc()[:, S]
    m, k = A.shape
    g = np.array(x, dtype=np.float64)
    r0 = float(np.abs(F.b - F.A @ g).max())
    K = sp.block_array([[sp.eye_array(m), A], [A.T, None]], format="csc")
    try:
        with warnings.catch_warnings():
            # a singular system (dependent support) is detected below
            warnings.simplefilter("ignore", sla.MatrixRankWarning)
            lu = sla.splu(K)
            for _ in range(2):
                sol = lu.solve(np.concatenate([F.b - F.A @ g, np.zeros(k)]))
                if not np.all(np.isfinite(sol)):
                    return x
                g[S] += sol[m:]
    except RuntimeError:        # "Factor is exactly singular"
        return x
    r1 = float(np.abs(F.b - F.A @ g).max())
    if not (r1 <= r0 and np.all(g[S] >= 0)):
        return x
    return g


@dataclass(frozen=True, eq=False)
class IntervalEnd:
    """One end of a feasible interval: the LP's answer, classified.

    Attributes
    ----------
    sense : int
        -1 (the minimum) or +1 (the maximum).
    value : float
        ``objective @ x`` at the polished vertex when the LP ended OPTIMAL;
        ``sense * inf`` when UNBOUNDED; ``nan`` otherwise.
    x : (n,) float or None
        The polished optimal vertex (:func:`polish_vertex`); None unless OPTIMAL.
    lp : polytope.LPResult
        The solver's answer (status, message, backend; its point unpolished).
    """

    sense: int
    value: float
    x: np.ndarray | None = field(repr=False)
    lp: LPResult = field(repr=False)

    @property
    def status(self) -> LPStatus:
        return self.lp.status

    @property
    def message(self) -> str:
        return self.lp.message

    @property
    def backend(self) -> str:
        return self.lp.backend


@dataclass(frozen=True, eq=False)
class IntervalLP:
    """Both ends of a feasible interval (:func:`solve_interval`).

    Attributes
    ----------
    lower, upper : IntervalEnd
        The minimum and the maximum.
    """

    lower: IntervalEnd
    upper: IntervalEnd

    @property
    def bounds(self) -> tuple[float, float]:
        """``(lo, hi)``; where F is a single point the two polished vertices can
        differ by rounding in either order, and ``lo`` is then set to ``hi``."""
        lo, hi = self.lower.value, self.upper.value
        if lo > hi and lo - hi <= 1e-12 * max(1.0, abs(hi)):
            # an interval with lo > hi would be refused as malformed downstream
            # instead of deciding feasibility
            lo = hi
        return lo, hi


def _classified(F, objective, r: LPResult, sense: int) -> IntervalEnd:
    if r.status is LPStatus.OPTIMAL and r.x is not None:
        x = polish_vertex(F, r.x)
        return IntervalEnd(sense, float(objective @ x), x, r)
    if r.status is LPStatus.UNBOUNDED:
        return IntervalEnd(sense, sense * math.inf, None, r)
    return IntervalEnd(sense, math.nan, None, r)


def solve_interval(F, objective, *, scale: float = 1.0, backend: str = "highs", resolve=None,
                quiet: bool = False) -> IntervalLP:
    """The feasible interval ``[min, max]`` of ``objective . x`` over F by two LPs.

    Parameters
    ----------
    F : polytope.Polytope
        ``{x : A x = b, x >= 0}``.
    objective : (n,) float
        The functional whose range is wanted (e.g. ``2 c_xy``: tau).
    scale : float
        The LP is posed with ``objective * scale`` (module docstring); the
        values are recomputed with `objective`.
    backend : {"highs", "scipy", "cvxpy"}
        Backend of :func:`solve_end`.
    resolve : callable, optional
        ``resolve(c, sense, r) -> LPResult`` called with the posed objective
        when an end came back INFEASIBLE or NUMERICAL; its answer replaces
        ``r`` (return ``r`` to keep it).
    quiet : bool
        Silence the solvers' warnings while solving (the statuses carry them).

    Returns
    -------
    IntervalLP
        Each end solved, polished and classified (:class:`IntervalEnd`).

    Examples
    --------
    The range of ``x_0 - x_1`` over the simplex ``x_0 + x_1 + x_2 = 1``:

    >>> import numpy as np
    >>> from polytope import Polytope
    >>> F = Polytope(np.ones((1, 3)), np.ones(1))
    >>> iv = solve_interval(F, np.array([1.0, -1.0, 0.0]))
    >>> iv.bounds, iv.upper.x.tolist(), iv.upper.status.name
    ((-1.0, 1.0), [1.0, 0.0, 0.0], 'OPTIMAL')
    """
    c = objective * scale
    answers = []
    with warnings.catch_warnings():
        if quiet:
            warnings.simplefilter("ignore")
        for sense in (-1, +1):
            r = solve_end(F, c, sense, backend)
            if resolve is not None and r.status in (LPStatus.INFEASIBLE, LPStatus.NUMERICAL):
                r = resolve(c, sense, r)
            answers.append(r)
    lower, upper = (_classified(F, objective, r, s) for r, s in zip(answers, (-1, +1)))
    return IntervalLP(lower, upper)
