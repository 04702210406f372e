"""Tests of polytope.Polytope: canonical cases with exact answers on every backend."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
import scipy.sparse as sp

from polytope import BACKENDS, LPStatus, Polytope
from polytope.errors import InfeasiblePolytopeError, InvalidPolytopeError, LPError

# Simplex answers are exact to ~1e-12; CLARABEL (interior point, tolerances
# 1e-10) to ~1e-8 relative. The bounds below are ~100x those.
TOL = {"highs": 1e-9, "scipy": 1e-9, "cvxpy": 1e-6}

INF = np.inf


@dataclass
class Case:
    name: str
    A: np.ndarray
    b: np.ndarray
    dim: int
    zeros: tuple            # implicit zeros
    radius: float           # Chebyshev radius within the affine hull (inf: unbounded)
    center: np.ndarray | None
    lo: np.ndarray | None
    hi: np.ndarray | None
    c: np.ndarray           # a functional to maximise ...
    cmax: float             # ... and its maximum (inf: unbounded)


def _cube(k):
    # [0, 1]^k as {x + s = 1, (x, s) >= 0} in R^{2k}. The hull directions are
    # (e_i, -e_i)/sqrt 2, so the facet x_i = 0 is at distance x_i * sqrt 2
    # within the hull: radius 0.5 * sqrt 2.
    A = np.hstack([np.eye(k), np.eye(k)])
    c = np.r_[np.arange(1.0, k + 1), np.zeros(k)]
    return Case(f"cube{k}", A, np.ones(k), k, (), np.sqrt(2) / 2, np.full(2 * k, 0.5),
                np.zeros(2 * k), np.ones(2 * k), c, k * (k + 1) / 2)


def _simplex(n):
    # sum x = 1: centroid 1/n, row norm of the hull basis sqrt(1 - 1/n),
    # radius (1/n) / sqrt(1 - 1/n) = 1 / sqrt(n (n - 1)).
    c = np.arange(1.0, n + 1)
    return Case(f"simplex{n}", np.ones((1, n)), np.ones(1), n - 1, (), 1 / np.sqrt(n * (n - 1)),
                np.full(n, 1 / n), np.zeros(n), np.ones(n), c, float(n))


CASES = [
    _cube(1),
    _cube(3),
    _simplex(2),
    _simplex(4),
    # Flat: two rows force x3 = 0 although neither says so (difference of rows);
    # what is left is the 2-simplex in (x0, x1, x2).
    Case("flat", np.array([[1.0, 1, 1, 0], [1, 1, 1, 1]]), np.array([1.0, 1]), 2, (3,),
         1 / np.sqrt(6), np.r_[np.full(3, 1 / 3), 0], np.zeros(4), np.r_[1.0, 1, 1, 0],
         np.array([1.0, 2, 3, 4]), 3.0),
    # Flat with the implicit zeros hidden behind a sign: x0 + x1 = 1, x0 - x2 = 1
    # gives x1 = -x2, so x1 = x2 = 0: a single point (1, 0, 0) of dimension 0
    # although n - rank = 1.
    Case("point-implicit", np.array([[1.0, 1, 0], [1, 0, -1]]), np.array([1.0, 1]), 0, (1, 2),
         0.0, np.array([1.0, 0, 0]), np.array([1.0, 0, 0]), np.array([1.0, 0, 0]),
         np.array([1.0, 5, 7]), 1.0),
    Case("point", np.array([[2.0, 0], [0, 4]]), np.array([1.0, 2]), 0, (), 0.0,
         np.array([0.5, 0.5]), np.array([0.5, 0.5]), np.array([0.5, 0.5]),
         np.array([1.0, 1]), 1.0),
    Case("origin", np.array([[1.0, 1]]), np.array([0.0]), 0, (0, 1), 0.0, np.zeros(2),
         np.zeros(2), np.zeros(2), np.array([1.0, -1]), 0.0),
    # Unbounded: x0 = 1 + x1, a ray; the ball can be as large as wanted? No:
    # the ray is 1-D, its "ball" is a segment, unbounded.
    Case("ray", np.array([[1.0, -1]]), np.array([1.0]), 1, (), INF, None,
         np.array([1.0, 0]), np.array([INF, INF]), np.array([1.0, 0]), INF),
    # Unbounded with a finite Chebyshev radius: the half-strip
    # {x0 + x1 = 1, x2 free >= 0}: radius 1/sqrt 2 (half the width sqrt 2).
    Case("half-strip", np.array([[1.0, 1, 0]]), np.array([1.0]), 2, (), np.sqrt(2) / 2, None,
         np.zeros(3), np.array([1.0, 1, INF]), np.array([1.0, 0, 0]), 1.0),
]
EMPTY = [
    ("negative", np.array([[1.0, 1]]), np.array([-1.0])),
    ("contradiction", np.array([[1.0, 1, 0], [1, 1, 0]]), np.array([1.0, 2])),
    ("zero-row", np.array([[0.0, 0], [1, 1]]), np.array([1.0, 1])),
]


def _ids(cases):
    return [c.name for c in cases]


@pytest.mark.parametrize("case", CASES, ids=_ids(CASES))
def test_hull_exact(case):
    P = Polytope(case.A, case.b)
    h = P.hull
    assert P.dim == h.dim == case.dim
    assert tuple(h.implicit_zeros) == case.zeros
    assert h.basis.shape == (P.n, case.dim)
    np.testing.assert_allclose(h.basis.T @ h.basis, np.eye(case.dim), atol=1e-12)
    np.testing.assert_allclose(case.A @ h.basis, 0, atol=1e-12)
    np.testing.assert_allclose(h.basis[~h.free], 0, atol=0)
    np.testing.assert_allclose(h.row_norms, np.linalg.norm(h.basis, axis=1))
    assert h.rank == h.n_free - h.dim
    assert not P.is_empty
    # x0 in the relative interior: feasible, and positive on the free coordinates
    # that are not constant over P.
    eq, mn = P.residuals(h.x0)
    assert eq < 1e-12 and mn >= 0
    assert np.all(h.x0[~h.free] == 0)
    moving = h.free & (h.row_norms > 0)
    assert np.all(h.x0[moving] > 1e-3)
    assert P.is_bounded == bool(np.isfinite(case.cmax) and np.all(np.isfinite(case.hi)))


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("case", CASES, ids=_ids(CASES))
def test_chebyshev_exact(case, backend):
    P = Polytope(case.A, case.b)
    res = P.chebyshev_center(backend=backend)
    assert res.backend == backend
    if np.isinf(case.radius):
        assert res.status is LPStatus.UNBOUNDED and res.radius == INF
        return
    assert res.status is LPStatus.OPTIMAL
    tol = TOL[backend]
    assert res.radius == pytest.approx(case.radius, rel=tol, abs=tol)
    if case.center is not None:
        np.testing.assert_allclose(res.center, case.center, atol=10 * tol)
    # The ball of that radius around the centre lies in P within the hull.
    h = P.hull
    assert np.all(res.center[h.free] >= res.radius * h.row_norms[h.free] * (1 - 10 * tol) - tol)
    assert P.residuals(res.center)[0] < 1e-12


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("case", CASES, ids=_ids(CASES))
def test_facet_bounds_exact(case, backend):
    P = Polytope(case.A, case.b)
    fb = P.facet_bounds(backend=backend)
    tol = TOL[backend]
    st_hi = np.array([s is LPStatus.UNBOUNDED for s in fb.statuses[1]])
    np.testing.assert_array_equal(st_hi, np.isinf(case.hi))
    np.testing.assert_allclose(fb.lo, case.lo, atol=tol)
    np.testing.assert_allclose(fb.hi, case.hi, atol=tol, rtol=tol)
    assert all(s in (LPStatus.OPTIMAL, LPStatus.UNBOUNDED) for s in fb.statuses.ravel())


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("case", CASES, ids=_ids(CASES))
def test_maximize_exact(case, backend):
    P = Polytope(case.A, case.b)
    r = P.maximize(case.c, backend=backend)
    assert r.backend == backend
    if np.isinf(case.cmax):
        assert r.status is LPStatus.UNBOUNDED and r.fun == INF and r.x is None
        with pytest.raises(LPError):
            r.strict()
        return
    r.strict()
    tol = TOL[backend]
    assert r.fun == pytest.approx(case.cmax, rel=tol, abs=tol)
    assert P.contains(r.x, tol=10 * tol)
    # minimize(c) == -maximize(-c)
    r2 = P.minimize(-case.c, backend=backend).strict()
    assert r2.fun == pytest.approx(-case.cmax, rel=tol, abs=tol)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("case", CASES, ids=_ids(CASES))
def test_implicit_zeros_on_backend(case, backend):
    # Independent check of the hull's implicit zeros with each backend: the
    # maximum of x_i is 0 exactly on the implicit zeros.
    P = Polytope(case.A, case.b)
    for i in range(P.n):
        e = np.zeros(P.n)
        e[i] = 1.0
        r = P.maximize(e, backend=backend)
        if i in case.zeros:
            assert r.status is LPStatus.OPTIMAL and abs(r.fun) <= TOL[backend]
        else:
            assert r.status is LPStatus.UNBOUNDED or r.fun > 1e-3


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name,A,b", EMPTY, ids=[e[0] for e in EMPTY])
def test_empty(name, A, b, backend):
    P = Polytope(A, b)
    assert P.is_empty and P.dim == -1
    h = P.hull
    assert h.empty and h.basis.shape == (2 if name != "contradiction" else 3, 0)
    assert np.all(np.isnan(h.x0)) and not h.free.any()
    with pytest.raises(InfeasiblePolytopeError):
        P.chebyshev_center(backend=backend)
    with pytest.raises(InfeasiblePolytopeError):
        P.facet_bounds(backend=backend)
    with pytest.raises(InfeasiblePolytopeError):
        P.project(np.zeros(P.n))
    r = P.maximize(np.ones(P.n), backend=backend)
    assert r.status is LPStatus.INFEASIBLE and r.x is None and np.isnan(r.fun)
    with pytest.raises(LPError) as ei:
        r.strict()
    assert ei.value.backend == backend


# ---------------------------------------------------------------- invariance

def _random_polytope(m, n, seed, nnz_per_col=3):
    """Sparse A (m, n) with O(1) entries and a dense positive row; b = A x*, x* > 0."""
    rng = np.random.default_rng(seed)
    rows = np.stack([rng.choice(m - 1, size=nnz_per_col, replace=False) for _ in range(n)])
    A = sp.coo_array((rng.normal(size=n * nnz_per_col),
                      (rows.ravel(), np.repeat(np.arange(n), nnz_per_col))), shape=(m - 1, n))
    A = sp.vstack([A, sp.csr_array(rng.uniform(0.5, 1.5, size=(1, n)))], format="csr")
    return A, A @ rng.uniform(0.5, 1.5, size=n)


@pytest.mark.parametrize("seed", range(4))
def test_random_generic_dim_is_n_minus_rank(seed):
    m, n = 30 + 5 * seed, 60
    A, b = _random_polytope(m, n, seed)
    P = Polytope(A, b)
    rank = np.linalg.matrix_rank(A.toarray())
    assert P.hull.rank == rank
    assert P.dim == n - rank
    assert P.hull.free.all()
    assert P.is_bounded
    np.testing.assert_allclose(A @ P.hull.basis, 0, atol=1e-12)
    assert P.hull.x0.min() > 0
    # Chebyshev radius agrees across backends.
    r = [P.chebyshev_center(backend=be).radius for be in BACKENDS]
    assert r[1] == pytest.approx(r[0], rel=1e-9)
    assert r[2] == pytest.approx(r[0], rel=1e-6)


def test_redundant_rows_same_hull():
    A, b = _random_polytope(20, 40, 11)
    Ad = A.toarray()
    rng = np.random.default_rng(3)
    combo = rng.normal(size=(5, 20))
    A2 = np.vstack([Ad, Ad[:4], combo @ Ad])          # duplicates and combinations
    b2 = np.concatenate([b, b[:4], combo @ b])
    P1, P2 = Polytope(A, b), Polytope(A2, b2)
    assert P2.m == P1.m + 9
    assert P2.hull.rank == P1.hull.rank and P2.dim == P1.dim
    # Same subspace: projectors agree.
    B1, B2 = P1.hull.basis, P2.hull.basis
    np.testing.assert_allclose(B1 @ B1.T, B2 @ B2.T, atol=1e-10)
    assert P2.chebyshev_center().radius == pytest.approx(P1.chebyshev_center().radius, rel=1e-9)
    np.testing.assert_allclose(P2.facet_bounds().hi, P1.facet_bounds().hi, rtol=1e-9)


@pytest.mark.parametrize("factor", [1e-6, 1e6])
def test_scaled_rows_and_rhs(factor):
    A, b = _random_polytope(20, 40, 5)
    rng = np.random.default_rng(1)
    d = factor * rng.uniform(0.1, 10, size=A.shape[0])     # row scaling: same P
    P1, P2 = Polytope(A, b), Polytope(sp.diags_array(d) @ A, d * b)
    assert P2.dim == P1.dim
    assert P2.chebyshev_center().radius == pytest.approx(P1.chebyshev_center().radius, rel=1e-9)
    # Scaling b scales P: radius and bounds scale, dimension does not.
    P3 = Polytope(A, factor * b)
    assert P3.dim == P1.dim
    assert P3.chebyshev_center().radius == pytest.approx(factor * P1.chebyshev_center().radius,
                                                         rel=1e-8)
    np.testing.assert_allclose(P3.facet_bounds().hi, factor * P1.facet_bounds().hi, rtol=1e-8)


def test_facet_bounds_warm_start_matches_independent_lps():
    A, b = _random_polytope(25, 50, 7)
    P = Polytope(A, b)
    fb = P.facet_bounds(backend="highs")
    assert fb.ok and fb.n_lp < 2 * P.n       # pruning did something
    fs = P.facet_bounds(backend="scipy")
    np.testing.assert_allclose(fb.lo, fs.lo, atol=1e-9)
    np.testing.assert_allclose(fb.hi, fs.hi, rtol=1e-9)
    for i in (0, 17, 49):
        e = np.zeros(P.n)
        e[i] = 1
        assert P.maximize(e).fun == pytest.approx(fb.hi[i], rel=1e-9)
        assert P.minimize(e).fun == pytest.approx(fb.lo[i], abs=1e-9)
    assert np.all(fb.lo <= P.hull.x0) and np.all(P.hull.x0 <= fb.hi)
    np.testing.assert_allclose(fb.width, fb.hi - fb.lo)


def test_facet_bounds_progress_bar(capsys):
    P = Polytope(*_random_polytope(10, 20, 2))
    fb = P.facet_bounds(progress=True)
    assert fb.ok
    assert "facet bounds" in capsys.readouterr().err


# ---------------------------------------------------- phases of the reduction

def _normalised(A, b):
    from polytope.hull import row_normalise
    return row_normalise(sp.csr_array(np.asarray(A, dtype=float)), np.asarray(b, dtype=float))


@pytest.mark.parametrize("case", CASES, ids=_ids(CASES))
def test_phase_implicit_equalities(case):
    # Phase 1 alone: the free coordinates are exactly the non-implicit zeros,
    # and the point it returns is feasible for the original rows.
    from polytope.hull import implicit_equalities
    An, bn = _normalised(case.A, case.b)
    imp = implicit_equalities(An, bn, 1e-7)
    assert not imp.empty and imp.n_lp >= 1 and imp.scale > 0
    assert tuple(np.flatnonzero(~imp.free)) == case.zeros
    np.testing.assert_allclose(case.A @ imp.point, case.b, atol=1e-9)
    assert imp.point.min() >= -1e-12
    # zero_seen collects the zeros of every point met, the last one included.
    assert np.all(imp.zero_seen[imp.point <= 1e-7 * imp.scale]) and np.all(imp.zero_seen[~imp.free])


@pytest.mark.parametrize("name,A,b", EMPTY[:2], ids=[e[0] for e in EMPTY[:2]])
def test_phase_implicit_equalities_empty(name, A, b):
    from polytope.hull import implicit_equalities
    imp = implicit_equalities(*_normalised(A, b), 1e-7)
    assert imp.empty and imp.n_lp >= 1 and not imp.free.any()


def test_phase_rank_and_basis_redundant_rows():
    # Phase 2 alone: duplicated and combined rows are dropped; the rows kept
    # are independent, the basis orthonormal and in the null space.
    from polytope.hull import rank_and_basis
    A, b = _random_polytope(12, 30, 4)
    Ad = A.toarray()
    A2 = np.vstack([Ad, Ad[:3], Ad[:2].sum(axis=0)])
    b2 = np.r_[b, b[:3], b[:2].sum()]
    An, bn = _normalised(A2, b2)
    free = np.ones(30, bool)
    free[[4, 9]] = False
    sub = rank_and_basis(An, bn, free)
    rank = np.linalg.matrix_rank(Ad[:, free])
    assert sub.rank == rank == sub.rows.size == sub.A_red.shape[0]
    assert np.linalg.matrix_rank(A2[sub.rows][:, free]) == rank
    assert sub.basis.shape == (30, free.sum() - rank)
    np.testing.assert_allclose(sub.basis.T @ sub.basis, np.eye(sub.basis.shape[1]), atol=1e-12)
    np.testing.assert_allclose(A2 @ sub.basis, 0, atol=1e-12)
    assert np.all(sub.basis[~free] == 0)
    np.testing.assert_allclose(sub.R11.T @ sub.R11, (sub.A_red @ sub.A_red.T).toarray(), atol=1e-12)


@pytest.mark.parametrize("n", [3, 5])
def test_phase_interior_point_simplex(n):
    # Phase 3 alone: the interior point of the simplex is its centroid, the
    # Chebyshev centre, with radius 1 / sqrt(n (n - 1)).
    from polytope.hull import implicit_equalities, interior_point, rank_and_basis
    An, bn = _normalised(np.ones((1, n)), np.ones(1))
    imp = implicit_equalities(An, bn, 1e-7)
    x0, radius, lp = interior_point(rank_and_basis(An, bn, imp.free), imp, 1e-7)
    np.testing.assert_allclose(x0, 1 / n, atol=1e-12)
    assert radius == pytest.approx(1 / np.sqrt(n * (n - 1)), rel=1e-12)
    assert lp.status is LPStatus.OPTIMAL


def test_phase_interior_point_single_point():
    # dim 0: the point comes from phase 1, no Chebyshev LP.
    from polytope.hull import implicit_equalities, interior_point, rank_and_basis
    A, b = np.array([[1.0, 1, 0], [1, 0, -1]]), np.array([1.0, 1])
    An, bn = _normalised(A, b)
    imp = implicit_equalities(An, bn, 1e-7)
    x0, radius, lp = interior_point(rank_and_basis(An, bn, imp.free), imp, 1e-7)
    np.testing.assert_allclose(x0, [1.0, 0, 0], atol=1e-14)
    assert lp is None and np.isnan(radius)


def test_chebyshev_center_kept_from_the_reduction():
    # The reduction's interior point is the Chebyshev LP: chebyshev_center()
    # returns that result (computed once) and a fresh LP agrees with it.
    from polytope.hull import solve_chebyshev
    P = Polytope(*_random_polytope(15, 30, 3))
    c = P.chebyshev_center()
    assert c is P.chebyshev_center()
    np.testing.assert_array_equal(c.center, P.hull.x0)
    assert not c.center.flags.writeable and not P.hull.x0.flags.writeable
    fresh = solve_chebyshev(P.hull, "highs")
    assert fresh.radius == pytest.approx(c.radius, rel=1e-12)
    np.testing.assert_allclose(fresh.center, c.center, atol=1e-12)
    assert set(P.hull.timings) == {"implicit", "rank", "x0"}


# ----------------------------------------------------------------- project

def test_project_cube_exact():
    P = Polytope(*[(np.hstack([np.eye(3), np.eye(3)]), np.ones(3))][0])
    x = np.array([2.0, -1.0, 0.5, 0, 0, 0])
    # Per pair (x_i, s_i): nearest point of the segment x + s = 1, x, s >= 0.
    expect = np.array([1.0, 0.0, 0.75, 0.0, 1.0, 0.25])
    r = P.projection(x)
    np.testing.assert_allclose(r.x, expect, atol=1e-9)
    assert r.eq_residual < 1e-14 and r.min_x >= 0
    assert r.distance == pytest.approx(np.linalg.norm(expect - x), rel=1e-9)
    np.testing.assert_allclose(P.project(expect), expect, atol=1e-12)


def test_project_random_matches_cvxpy():
    import cvxpy as cp

    A, b = _random_polytope(15, 30, 4)
    P = Polytope(A, b)
    rng = np.random.default_rng(0)
    x = P.hull.x0 + rng.normal(size=P.n)
    y = P.project(x)
    assert P.contains(y, tol=1e-12)
    z = cp.Variable(P.n)
    cp.Problem(cp.Minimize(cp.sum_squares(z - x)), [sp.csr_matrix(A) @ z == b, z >= 0]).solve(
        solver="CLARABEL", tol_gap_abs=1e-11, tol_gap_rel=1e-11, tol_feas=1e-11)
    np.testing.assert_allclose(y, z.value, atol=1e-6)
    # Implicit zeros are projected to exactly 0.
    Pf = Polytope(np.array([[1.0, 1, 1, 0], [1, 1, 1, 1]]), np.array([1.0, 1]))
    yf = Pf.project(np.array([0.2, 0.3, 0.1, 5.0]))
    assert yf[3] == 0.0 and Pf.contains(yf, tol=1e-12)


def test_project_dim0():
    P = Polytope(np.array([[1.0, 1, 0], [1, 0, -1]]), np.array([1.0, 1]))
    np.testing.assert_allclose(P.project(np.array([3.0, 3, 3])), [1.0, 0, 0], atol=1e-14)


def test_project_rejects_nan():
    P = Polytope(np.ones((1, 3)), np.ones(1))
    with pytest.raises(InvalidPolytopeError, match=r"x must be finite; entry 1 is nan"):
        P.project(np.array([0.0, np.nan, 1.0]))
    with pytest.raises(InvalidPolytopeError, match="shape"):
        P.project(np.zeros(4))


# ---------------------------------------------------------- inputs & errors

def test_inputs_not_modified_and_readonly():
    A = np.array([[1.0, 1, 1, 0], [1, 1, 1, 1]])
    b = np.array([1.0, 1])
    A0, b0 = A.copy(), b.copy()
    As = sp.csr_array(A)
    P = Polytope(A, b)
    Ps = Polytope(As, b)
    for Q in (P, Ps):
        Q.hull, Q.chebyshev_center(), Q.facet_bounds(), Q.project(np.ones(4))
    np.testing.assert_array_equal(A, A0)
    np.testing.assert_array_equal(b, b0)
    np.testing.assert_array_equal(As.toarray(), A0)
    A[0, 0] = 99.0
    b[0] = 99.0
    assert P.A[0, 0] == 1.0 and P.b[0] == 1.0       # private copies
    assert Ps.A is not As
    with pytest.raises(ValueError):
        P.b[0] = 2.0
    with pytest.raises(ValueError):
        P.A.data[0] = 2.0
    with pytest.raises(ValueError):
        P.hull.basis[0, 0] = 2.0
    with pytest.raises(AttributeError):
        P.b = np.zeros(2)
    assert isinstance(P.A, sp.csr_array) and P.A.dtype == np.float64
    assert P.n == 4 and P.m == 2


@pytest.mark.parametrize("A,b,match", [
    (np.array([[1.0, np.nan]]), [1.0], r"A must be finite, got A\[0, 1\]=nan"),
    (sp.csr_array(np.array([[1.0, np.inf]])), [1.0], r"A\[0, 1\]=inf"),
    (np.array([[1.0, 1.0]]), [np.inf], r"b must be finite; entry 0 is inf"),
    (np.array([[1.0, 1.0]]), [1.0, 2.0], r"b must have shape \(1,\)"),
    (np.array([1.0, 1.0]), [1.0], r"A must be 2-dimensional; got shape \(2,\)"),
    (np.zeros((1, 0)), [1.0], "at least one column"),
    ([["a", "b"]], [1.0], "A must be an array of float64 numbers; got list"),
    (np.ones((1, 2)), [[1.0]], r"b must be 1-dimensional; got shape \(1, 1\)"),
])
def test_bad_inputs(A, b, match):
    with pytest.raises(InvalidPolytopeError, match=match):
        Polytope(A, b)


def test_bad_arguments():
    P = Polytope(np.ones((1, 3)), np.ones(1))
    with pytest.raises(InvalidPolytopeError, match="backend"):
        P.maximize(np.ones(3), backend="gurobi")
    with pytest.raises(InvalidPolytopeError, match=r"c must have shape \(3,\)"):
        P.maximize(np.ones(2))
    with pytest.raises(InvalidPolytopeError, match=r"c must be finite; entry 0 is nan"):
        P.minimize(np.array([np.nan, 0, 0]))
    with pytest.raises(InvalidPolytopeError, match="tol"):
        Polytope(np.ones((1, 3)), np.ones(1), tol=-1.0)
    with pytest.raises(InvalidPolytopeError, match="backend"):
        P.chebyshev_center(backend="nope")


@pytest.mark.parametrize("call, match", [
    (lambda P: Polytope(P.A, P.b, tol=1.0), r"tol must be a finite real number > 0.0 and < 1.0; got 1.0"),
    (lambda P: Polytope(P.A, P.b, tol=True), r"tol must be .*; got True"),
    (lambda P: P.contains(np.ones(3), tol=-1e-3), r"tol must be a finite real number >= 0.0; got -0.001"),
    (lambda P: P.projection(np.ones(3), eps=0.0), r"eps must be a finite real number > 0.0; got 0.0"),
    (lambda P: P.projection(np.ones(3), max_iter=2.5), r"max_iter must be an integer >= 1; got 2.5"),
    (lambda P: P.optimal_face(np.ones(3), min_gap=np.nan), r"min_gap must be .*; got nan"),
    (lambda P: P.facet_bounds(time_limit=0), r"time_limit must be .* > 0.0 or None; got 0"),
    (lambda P: P.facet_bounds(jobs=1.0), r"jobs must be an integer >= 1; got 1.0"),
    (lambda P: __import__("polytope").project_nonneg(P.A, P.b, np.ones(3), eps=-1.0), r"eps must be"),
    (lambda P: __import__("polytope").project_nonneg(P.A, P.b, np.ones(3), max_iter=0), r"max_iter must be"),
])
def test_scalar_arguments_are_checked(call, match):
    P = Polytope(np.ones((1, 3)), np.ones(1))
    with pytest.raises(InvalidPolytopeError, match=match):
        call(P)


def test_residuals_and_contains():
    P = Polytope(np.ones((1, 3)), np.array([2.0]))
    eq, mn = P.residuals(np.array([1.0, 1.0, 0.0]))
    assert eq == 0.0 and mn == 0.0
    assert P.contains(np.array([1.0, 1.0, 0.0]))
    eq, mn = P.residuals(np.array([1.0, 1.5, -0.5]))
    assert eq == 0.0 and mn == -0.5
    assert not P.contains(np.array([1.0, 1.5, -0.5]))
    eq, _ = P.residuals(np.array([1.0, 1.0, 1.0]))
    assert eq == pytest.approx(0.5)      # |3 - 2| / max(1, 2)
    assert not P.contains(np.array([1.0, 1.0, 1.0]))


def test_resync_projects_onto_hull():
    A, b = _random_polytope(10, 20, 9)
    P = Polytope(A, b)
    rng = np.random.default_rng(0)
    x = P.hull.x0 + rng.normal(size=20)
    y = P.hull.resync(x)
    assert P.residuals(y)[0] < 1e-13
    # Orthogonal: the correction is normal to the hull.
    np.testing.assert_allclose(P.hull.basis.T @ (x - y), 0, atol=1e-12)


def test_facet_bounds_subset():
    P = Polytope(*_random_polytope(12, 24, 8))
    full = P.facet_bounds()
    sub = P.facet_bounds(indices=[3, 5, 5, 20])
    want = np.zeros(24, bool)
    want[[3, 5, 20]] = True
    np.testing.assert_allclose(sub.hi[want], full.hi[want], rtol=1e-12)
    np.testing.assert_allclose(sub.lo[want], full.lo[want], atol=1e-12)
    assert np.all(np.isnan(sub.hi[~want])) and all(s is None for s in sub.statuses[1, ~want])
    assert sub.ok and sub.n_lp <= 6
    with pytest.raises(InvalidPolytopeError, match="indices"):
        P.facet_bounds(indices=[24])


@pytest.mark.parametrize("seed", range(3))
def test_hidden_implicit_zeros(seed):
    # b = A x* with x*_S = 0 and x* > 0 elsewhere, plus the row sum_S x = 0:
    # exactly S are implicit zeros (x* shows that the others are free) and
    # dim = (n - |S|) - rank A[:, ~S]. Rows are mixed so that no single row
    # reveals S.
    rng = np.random.default_rng(seed)
    m, n = 20, 50
    A, _ = _random_polytope(m, n, 100 + seed)
    S = np.sort(rng.choice(n, size=8, replace=False))
    xs = rng.uniform(0.5, 1.5, size=n)
    xs[S] = 0.0
    rowS = np.zeros(n)
    rowS[S] = 1.0
    A2 = np.vstack([A.toarray(), rowS])
    mix = rng.normal(size=(m + 1, m + 1))
    A3, b3 = mix @ A2, mix @ (A2 @ xs)
    P = Polytope(A3, b3)
    assert tuple(P.hull.implicit_zeros) == tuple(S)
    keep = np.setdiff1d(np.arange(n), S)
    assert P.dim == n - S.size - np.linalg.matrix_rank(A.toarray()[:, keep])
    assert P.contains(P.hull.x0, tol=1e-10) and P.hull.x0[keep].min() > 1e-3
    fb = P.facet_bounds()
    assert np.all(fb.hi[S] == 0) and np.all(fb.hi[keep] > 1e-3)


@pytest.mark.parametrize("seed", range(3))
def test_optimal_face_is_a_point(seed):
    # The optimal face of a generic objective is one vertex v: adding the row
    # c.x = min c.x leaves {v}, of dimension 0, whose zeros (at least D of
    # them) are all implicit equalities found by the LP rounds.
    A, b = _random_polytope(20, 45, 200 + seed)
    c = np.random.default_rng(seed).uniform(0.5, 1.5, size=45)
    v = Polytope(A, b).minimize(c).strict()
    P = Polytope(sp.vstack([A, sp.csr_array(c[None, :])]), np.r_[b, v.fun])
    assert P.dim == 0
    np.testing.assert_allclose(P.hull.x0, v.x, atol=1e-8)
    assert set(P.hull.implicit_zeros) == set(np.flatnonzero(v.x <= 1e-9))
    # A sliver just above the optimum is full-dimensional again (within P).
    Q = Polytope(sp.vstack([A, sp.csr_array(c[None, :])]), np.r_[b, v.fun * (1 + 1e-3)])
    assert Q.dim == Polytope(A, b).dim - 1 and Q.hull.free.all()


def test_facet_bounds_time_limit():
    P = Polytope(*_random_polytope(12, 24, 8))
    fb = P.facet_bounds(time_limit=1e-9)       # expires before the first LP
    assert not fb.ok
    hit = np.array([s is LPStatus.LIMIT for s in fb.statuses[1]])
    assert hit.any() and np.all(np.isnan(fb.hi[hit]))
    full = P.facet_bounds()                    # the truncated result was not cached
    assert full.ok and not np.isnan(full.hi).any()
    with pytest.raises(InvalidPolytopeError, match="time_limit"):
        P.facet_bounds(time_limit=-1)


# ------------------------------------------------ facet bounds: dual model

def _force_space_small():
    import yielding
    from pathlib import Path
    p = yielding.load_packing(Path(__file__).parent / "data" / "force_packing_N128_z4.50_seed2.npz")
    return yielding.force_space(yielding.contact_network(p), 0.0)


def test_facet_bounds_dual_model_matches_scipy_on_force_space():
    # The default path solves the LP dual (row bounds change, dual simplex);
    # scipy's cold, independent LPs must give the same bounds. Simplex
    # vertices are exact to ~1e-12 relative; 1e-9 leaves room for the
    # unscaling, still far below any physical difference.
    P = _force_space_small()
    h = P.hull
    new = P.facet_bounds()
    assert new.ok and new.n_pivots > 0
    idx = np.arange(0, P.n, 7)
    ref = P.facet_bounds(backend="scipy", indices=idx)
    assert ref.ok and ref.n_pivots == -1
    np.testing.assert_allclose(new.hi[idx], ref.hi[idx], rtol=1e-9)
    np.testing.assert_allclose(new.lo[idx], ref.lo[idx], atol=1e-9 * h.scale)
    # The bounds bracket the interior point and are attained: hi is positive
    # on every free contact, lo = 0 for all (a vertex has D zeros, and no
    # contact keeps a positive force on all of F at tau = 0 here).
    assert np.all(new.lo <= h.x0) and np.all(h.x0 <= new.hi)
    assert np.all(new.hi[h.free] > 1e-3 * h.scale)


def test_facet_bounds_dual_model_unbounded_and_point():
    # Unbounded coordinates come from an infeasible dual: hi = inf, UNBOUNDED.
    # A = [1 -1 0; 0 0 1], b = (0, 1): x1 = x2 free ray, x3 = 1.
    P = Polytope(np.array([[1.0, -1.0, 0.0], [0.0, 0.0, 1.0]]), np.array([0.0, 1.0]))
    fb = P.facet_bounds()
    np.testing.assert_array_equal(fb.hi, [INF, INF, 1.0])
    np.testing.assert_allclose(fb.lo, [0.0, 0.0, 1.0], atol=1e-12)
    assert [s.name for s in fb.statuses[1]] == ["UNBOUNDED", "UNBOUNDED", "OPTIMAL"]
    # No equality left on the free coordinates: the orthant.
    Q = Polytope(sp.csr_array((0, 3)), np.zeros(0))
    fq = Q.facet_bounds()
    assert np.all(fq.hi == INF) and np.all(fq.lo == 0)
    # dim 0: no LP, no pivot.
    R = Polytope(np.eye(2), np.array([1.0, 2.0]))
    fr = R.facet_bounds()
    assert fr.n_lp == 0 and fr.n_pivots == 0
    np.testing.assert_allclose(fr.hi, [1.0, 2.0])


def test_facet_bounds_chains_and_jobs_bit_identical(monkeypatch):
    # Many maximisations (> _FACET_CHAIN_MIN, lowered here so that a small
    # polytope has them) run as two warm-start chains; jobs=2 runs the second
    # in a spawned process and must give exactly the same numbers.
    from polytope import facets as pp
    monkeypatch.setattr(pp, "_FACET_CHAIN_MIN", 20)
    A, b = _random_polytope(40, 90, 11)
    P1, P2 = Polytope(A, b), Polytope(A, b)
    f1 = P1.facet_bounds(jobs=1)
    f2 = P2.facet_bounds(jobs=2)
    assert f1.ok and f2.ok and f1.n_lp == f2.n_lp >= 90 and f1.n_pivots == f2.n_pivots
    np.testing.assert_array_equal(f1.hi, f2.hi)
    np.testing.assert_array_equal(f1.lo, f2.lo)
    # One chain (the order of a single warm start) and scipy's independent
    # LPs agree to simplex accuracy.
    monkeypatch.setattr(pp, "_FACET_CHAIN_MIN", 10 ** 9)
    one = pp.compute_facet_bounds(P1.hull, P1.tol, "highs", False, None, None)
    fs = P1.facet_bounds(backend="scipy")
    np.testing.assert_allclose(f1.hi, one.hi, rtol=1e-9)
    np.testing.assert_allclose(f1.hi, fs.hi, rtol=1e-9)
    np.testing.assert_allclose(f1.lo, fs.lo, atol=1e-9)
    with pytest.raises(InvalidPolytopeError, match="jobs"):
        P1.facet_bounds(jobs=0)


def test_facet_bounds_min_chains_jobs_bit_identical_and_exact(monkeypatch):
    # A flat polytope (dim 17 in R^90) where 36 coordinates have a positive
    # minimum: the minimisations left after pruning run as two chains too
    # (threshold lowered); jobs=2 must give the same numbers as jobs=1, and
    # both the bounds of scipy's independent cold LPs.
    from polytope import facets as pp
    monkeypatch.setattr(pp, "_FACET_CHAIN_MIN", 20)
    monkeypatch.setattr(pp, "_FACET_MIN_CHAIN_MIN", 10)
    A, b = _random_polytope(75, 90, 2)
    f1 = Polytope(A, b).facet_bounds(jobs=1)
    f2 = Polytope(A, b).facet_bounds(jobs=2)
    n_min_lps = f1.n_lp - 90
    assert f1.ok and f2.ok and n_min_lps >= 36 and int(np.sum(f1.lo > 1e-9)) == 36
    assert f1.n_lp == f2.n_lp and f1.n_pivots == f2.n_pivots
    np.testing.assert_array_equal(f1.lo, f2.lo)
    np.testing.assert_array_equal(f1.hi, f2.hi)
    fs = Polytope(A, b).facet_bounds(backend="scipy")
    np.testing.assert_allclose(f1.lo, fs.lo, atol=1e-9)
    np.testing.assert_allclose(f1.hi, fs.hi, rtol=1e-9)
    # A time limit reached during the minimisations (a clock that ticks once
    # per reading): the bounds not reached are nan with status LIMIT, those
    # reached are the exact ones -- never a wrong number.
    import itertools
    P = Polytope(A, b)
    _ = P.hull
    tick = itertools.count()
    monkeypatch.setattr(pp.time, "perf_counter", lambda: float(next(tick)))
    fl = pp.compute_facet_bounds(P.hull, P.tol, "highs", False, None, 110.0)
    for row, ref in ((0, f1.lo), (1, f1.hi)):
        lim = np.array([st is LPStatus.LIMIT for st in fl.statuses[row]])
        val = fl.lo if row == 0 else fl.hi
        assert np.all(np.isnan(val[lim])) and np.array_equal(val[~lim], ref[~lim])
    n_lim_lo = sum(st is LPStatus.LIMIT for st in fl.statuses[0])
    assert not fl.ok and 0 < n_lim_lo < 36


# ------------------------------------------------------------ optimal face

def test_optimal_face_cube_and_simplex():
    # [0, 1]^3 as {x + s = 1}: max x_0 + x_1 is attained on the edge
    # x_0 = x_1 = 1 (s_0 = s_1 = 0), x_2 free: dim 1, support {x_2, s_2, x_0, x_1}.
    A = np.hstack([np.eye(3), np.eye(3)])
    P = Polytope(A, np.ones(3))
    c = np.array([1.0, 1.0, 0, 0, 0, 0])
    of = P.optimal_face(c)
    assert of.resolved and of.gap_decades > 6
    np.testing.assert_array_equal(of.support, [True, True, True, False, False, True])
    assert of.face.dim == 1 and of.value == pytest.approx(2.0, abs=1e-12)
    # Minimising gives the opposite edge; a generic objective a vertex.
    mf = P.optimal_face(c, sense="min")
    np.testing.assert_array_equal(mf.support, [False, False, True, True, True, True])
    vf = P.optimal_face(np.array([1.0, 2.0, 3.0, 0, 0, 0]))
    assert vf.face.dim == 0 and vf.value == pytest.approx(6.0, abs=1e-12)
    # A constant objective: the face is P.
    cf = P.optimal_face(np.array([1.0, 0, 0, 1.0, 0, 0]))
    assert cf.face.dim == P.dim == 3 and cf.support.all()
    with pytest.raises(InvalidPolytopeError, match="sense"):
        P.optimal_face(c, sense="up")
    with pytest.raises(LPError):
        Polytope(np.array([[1.0, -1.0]]), np.zeros(1)).optimal_face(np.array([1.0, 0.0]))


def test_optimal_face_matches_end_point_of_force_space():
    # The face of max sigma_xy over F (sigma_xy free) at the stored N = 128
    # packing: its value is tau_m / 2 (stored regression value, tests/data)
    # and the optimal network of yield_stress lies in it.
    import json
    from pathlib import Path
    import yielding
    data = Path(__file__).parent / "data"
    net = yielding.contact_network(yielding.load_packing(data / "tau_m_N128_z4.50.npz"))
    F, cxy = yielding.force_space_free_shear(net)
    of = F.optimal_face(2 * np.asarray(cxy))
    tau_m = json.loads((data / "tau_m_N128_z4.50.json").read_text())["tau_max"]
    assert of.resolved and of.gap_decades > 6
    assert of.value == pytest.approx(tau_m, rel=1e-9)
    ys = yielding.yield_stress(net)
    assert of.face.contains(np.asarray(ys.f_max), tol=1e-8)
    assert np.all(np.asarray(ys.f_max)[~of.support] <= 1e-9)


def test_facet_bounds_dual_model_retries_numerical(monkeypatch):
    # A warm re-solve that ends NUMERICAL (rare on large force spaces) is
    # solved again from scratch: same bounds, all OPTIMAL, no warning.
    from polytope import highs as hmod
    A, b = _random_polytope(15, 30, 5)
    ref = Polytope(A, b).facet_bounds()
    real = hmod.run_for_row_duals
    calls = [0]

    def flaky(h):
        calls[0] += 1
        if calls[0] == 3:
            h.run()
            return "NUMERICAL", None, float("nan"), "injected failure", 0
        return real(h)

    monkeypatch.setattr(hmod, "run_for_row_duals", flaky)
    fb = Polytope(A, b).facet_bounds()
    assert calls[0] > 3 and fb.ok
    np.testing.assert_allclose(fb.hi, ref.hi, rtol=1e-9)
    np.testing.assert_allclose(fb.lo, ref.lo, atol=1e-9)
