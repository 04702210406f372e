r"""The analytic centre of a polytope ``{A x = b, x >= 0}`` and its Dikin ellipsoid.

The analytic centre maximises ``sum_i log x_i`` over the relative interior
(free coordinates only; the others are zero on the whole polytope).  At the
centre ``x_c`` the Dikin ellipsoid ``{x_c + d : A d = 0, sum_i (d_i /
x_c,i)^2 <= 1}`` lies inside the polytope, and the polytope lies inside the
same ellipsoid scaled by ``m`` (the number of free coordinates) [1]_, [2]_.
Unlike the Chebyshev ball, whose radius is set by the thinnest direction
alone, the ellipsoid has one axis per direction with the extent of that
direction: on a slab of aspect ratio ``1 / delta`` it is a slab too.  Its
shape matrix is the rounding map of :func:`polytope.sampling.rounding.dikin_rounding`.

References
----------
.. [1] Sonnevend, "An 'analytical centre' for polyhedrons and new classes of
   global algorithms for linear (smooth, convex) programming", Lecture Notes
   in Control and Information Sciences 84, 866 (1986).
.. [2] Boyd & Vandenberghe, Convex Optimization (Cambridge 2004), sec. 8.5.3
   and 9.5 (Newton's method with equality constraints, backtracking line
   search, the Newton decrement).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .errors import NumericalWarning, StartPointError

__all__ = ["AnalyticCentre", "analytic_centre", "centre_of"]

#: below this many free coordinates the normal equations are solved dense
DENSE_MAX = 400
#: stop when the Newton decrement (the barrier's local norm of the step) is below this
DECREMENT_TOL = 1e-8
MAX_ITER = 200
#: line search: fraction of the step to the boundary, Armijo slope, backtracking factor
TO_BOUNDARY = 0.99
ARMIJO = 0.25
BACKTRACK = 0.5


@dataclass(frozen=True)
class AnalyticCentre:
    """Result of :func:`analytic_centre`.

    Attributes
    ----------
    x : (n,) float
        The centre (zero off the free coordinates).
    iterations : int
        Newton steps taken.
    decrement : float
        Newton decrement at ``x``: the barrier's local norm of the last step
        (below :data:`DECREMENT_TOL` when converged).
    converged : bool
    """

    x: np.ndarray
    iterations: int
    decrement: float
    converged: bool


def _normal_solver(A, w):
    """Solver of ``(A diag(w) A^T) y = r`` (sparse LU of an SPD matrix, or dense Cholesky)."""
    M = A @ sp.diags(w) @ A.T
    if A.shape[1] <= DENSE_MAX:
        import scipy.linalg as sla

        c = sla.cho_factor(M.toarray() if sp.issparse(M) else M)
        return lambda r: sla.cho_solve(c, r)
    import scipy.sparse.linalg as spla

    lu = spla.splu(sp.csc_matrix(M), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                   options=dict(SymmetricMode=True))
    return lu.solve


def _newton_step(A, x):
    """Newton direction of ``-sum log x`` on ``A d = 0`` and its decrement.

    ``d = x - x^2 A^T y`` with ``(A X^2 A^T) y = A x`` (the KKT system of the
    equality-constrained Newton step, eliminated; ``X = diag(x)``).
    """
    w = x * x
    solve = _normal_solver(A, w)
    r = A @ x
    y = solve(r)
    # one step of iterative refinement: the normal matrix is ill-conditioned
    # when x spans decades (a slab), and A d = 0 must hold to rounding error
    y += solve(r - A @ (w * (A.T @ y)))
    d = x - w * (A.T @ y)
    return d, float(np.sqrt(np.sum((d / x) ** 2)))


def _line_search(x, d, dec):
    """Step length: backtracking on the barrier from the largest step that keeps ``x > 0``.

    Within the region of quadratic convergence (decrement below 1/4) the full
    step is taken: it stays inside (``|d_i| <= dec x_i``) and the barrier's
    decrease there, ``dec^2 / 2``, can be below the rounding error of its value.
    """
    if dec < 0.25:
        return 1.0
    neg = d < 0
    t = 1.0 if not neg.any() else min(1.0, TO_BOUNDARY * float(np.min(-x[neg] / d[neg])))
    f0 = -np.sum(np.log(x))
    slope = -dec * dec                       # directional derivative of the barrier along d
    while t > 1e-12:
        xt = x + t * d
        if np.all(xt > 0) and -np.sum(np.log(xt)) <= f0 + ARMIJO * t * slope:
            return t
        t *= BACKTRACK
    return 0.0


def analytic_centre(hull, start, *, tol: float = DECREMENT_TOL, max_iter: int = MAX_ITER) -> AnalyticCentre:
    """Analytic centre of the polytope of ``hull`` by Newton's method from an interior point.

    Parameters
    ----------
    hull : AffineHull
        The polytope's hull (:attr:`polytope.Polytope.hull`): ``A_red``
        (independent rows over the free coordinates) and ``free``.
    start : (n,) float
        A point of the polytope, strictly positive on the free coordinates
        (e.g. the Chebyshev centre).
    tol, max_iter : float, int
        Stop when the Newton decrement falls below ``tol``, or after
        ``max_iter`` steps (then ``converged`` is False and a
        :class:`~polytope.errors.NumericalWarning` says so).

    Returns
    -------
    AnalyticCentre

    Raises
    ------
    StartPointError
        If ``start`` is not strictly positive on the free coordinates (the
        barrier is undefined there).

    Notes
    -----
    Each step solves the normal equations ``A X^2 A^T y = A x`` (sparse LU,
    same pattern as the hull's own factor) and takes a backtracking line
    search on ``-sum log x`` [2]_; the iterate stays on ``A x = b`` because
    ``A d = 0``.  Convergence is quadratic once the decrement is below about
    1/4; far from the centre each damped step lowers the barrier by a fixed
    amount.

    Examples
    --------
    The simplex ``{x1 + x2 + x3 = 3}`` has its centre at the centroid; the
    square ``{x + s = 1}`` at its middle:

    >>> import numpy as np
    >>> from polytope import Polytope
    >>> S = Polytope(np.ones((1, 3)), [3.0])
    >>> analytic_centre(S.hull, [2.0, 0.5, 0.5]).x.round(9)
    array([1., 1., 1.])
    >>> sq = Polytope(np.hstack([np.eye(2), np.eye(2)]), np.ones(2))
    >>> analytic_centre(sq.hull, [0.1, 0.9, 0.9, 0.1]).x.round(9)
    array([0.5, 0.5, 0.5, 0.5])
    """
    free = np.asarray(hull.free)
    xc, it, dec = centre_of(hull.A_red, np.asarray(start, dtype=np.float64)[free], tol=tol, max_iter=max_iter)
    out = np.zeros(np.asarray(start).shape[0])
    out[free] = xc
    return AnalyticCentre(out, it, dec, dec < tol)


def centre_of(A_red, x_free, *, tol: float = DECREMENT_TOL, max_iter: int = MAX_ITER) -> tuple:
    """``(x_c, iterations, decrement)`` over the free coordinates: the loop of :func:`analytic_centre`.

    ``A_red`` (rank, n_free) has independent rows; ``x_free`` is a strictly
    positive point of ``{A_red x = b_red}``.
    """
    x = np.array(x_free, dtype=np.float64)
    if not np.all(x > 0):
        raise StartPointError("analytic_centre: the start point is not strictly positive on the "
                              f"free coordinates (min {float(np.min(x)) if x.size else 0.0:.3g})")
    from .sparse_factor import conditioned_rows

    # rows well conditioned in the start's metric: the same constraint set, but a slab whose
    # coordinates span decades keeps A X^2 A^T solvable to working precision
    A = sp.csr_matrix(conditioned_rows(A_red, np.zeros(A_red.shape[0]), x)[0])
    dec, it = float("inf"), 0
    for it in range(1, max_iter + 1):
        d, dec = _newton_step(A, x)
        if dec < tol:
            x = x + d        # inside (|d_i| < x_i): the last, quadratically convergent step
            break
        t = _line_search(x, d, dec)
        if t == 0.0:
            break
        x = x + t * d
    if not dec < tol:
        import warnings

        warnings.warn(f"analytic_centre: Newton decrement {dec:.3g} after {it} steps (tol {tol:g})",
                      NumericalWarning, stacklevel=3)
    return x, it, dec
