"""The gap below an optimal vertex over which a polytope is its tangent cone (polytope.vertex_cone).

Known answer: on small random polytopes ``{x >= 0 : A x = b}`` every vertex is a basic
feasible solution, so enumerating all bases gives every vertex and the objective value of
the second best one; the gap must equal the best minus the second best.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from polytope import Polytope
from polytope.vertex_cone import vertex_cone_gap


def _vertices(A, b, tol=1e-10):
    m, n = A.shape
    out = []
    for B in itertools.combinations(range(n), m):
        AB = A[:, B]
        if abs(np.linalg.det(AB)) < 1e-10:
            continue
        xB = np.linalg.solve(AB, b)
        if np.all(xB >= -tol):
            x = np.zeros(n)
            x[list(B)] = np.maximum(xB, 0.0)
            if not any(np.allclose(x, y, atol=1e-9) for y in out):
                out.append(x)
    return out


@pytest.mark.parametrize("seed", range(6))
def test_gap_is_the_objective_drop_to_the_second_best_vertex(seed):
    rng = np.random.default_rng(seed)
    m, n = 3, 8
    A = rng.uniform(0.2, 1.5, size=(m, n))          # positive rows: bounded
    b = A @ rng.uniform(0.5, 1.5, size=n)
    c = rng.standard_normal(n)
    V = _vertices(A, b)
    vals = np.array([c @ v for v in V])
    o = np.argsort(-vals)
    best, second = V[o[0]], vals[o[1]]
    assert vals[o[0]] - second > 1e-6                 # a unique maximiser
    g = vertex_cone_gap(A, b, c, best)
    assert g.gap == pytest.approx(vals[o[0]] - second, rel=1e-7, abs=1e-10)
    # below the gap the slice is the scaled cone slice: its largest coordinate range scales
    P_lo = Polytope(np.vstack([A, c]), np.r_[b, c @ best - 0.3 * g.gap])
    P_hi = Polytope(np.vstack([A, c]), np.r_[b, c @ best - 0.6 * g.gap])
    lo, hi = P_lo.facet_bounds(), P_hi.facet_bounds()
    w_lo, w_hi = np.asarray(lo.hi) - np.asarray(lo.lo), np.asarray(hi.hi) - np.asarray(hi.lo)
    np.testing.assert_allclose(w_hi, 2.0 * w_lo, rtol=1e-6, atol=1e-9)
    # and beyond it not: at 1.5 gap some coordinate's range is no longer 1.5 / 0.3 times
    P_far = Polytope(np.vstack([A, c]), np.r_[b, c @ best - 1.5 * g.gap])
    far = P_far.facet_bounds()
    w_far = np.asarray(far.hi) - np.asarray(far.lo)
    assert np.abs(w_far - 5.0 * w_lo).max() > 1e-6


def test_refuses_a_negative_point():
    with pytest.raises(ValueError, match="negative"):
        vertex_cone_gap(np.ones((1, 2)), [1.0], [1.0, 0.0], [1.5, -0.5])
