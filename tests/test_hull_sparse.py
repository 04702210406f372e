"""The sparse route of the hull reduction against the dense one, and its factor.

Both routes must agree on everything the hull is: free coordinates, rank,
dimension, the row space of A_red (compared through its projector, since
the routes may keep different but equivalent rows), row_norms, resync and
the Chebyshev radius. The factor's own answers (projector diagonal,
multi-rhs solves, independent rows) are checked against dense linear algebra.
"""

from __future__ import annotations

import pickle
import tracemalloc

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse as sp

from polytope import Polytope, memory
from polytope.errors import InvalidPolytopeError, MemoryLimitError, NumericalWarning
from polytope.sparse_factor import SparseProjector, independent_rows

from test_polytope import CASES, EMPTY, _random_polytope


def _row_projector(h) -> np.ndarray:
    """Orthogonal projector (n_free, n_free) onto the row space of ``h.A_red``."""
    M = h.A_red.toarray()
    if M.shape[0] == 0:
        return np.zeros((M.shape[1], M.shape[1]))
    return M.T @ np.linalg.solve(M @ M.T, M)


def _both(A, b):
    d = Polytope(A, b, hull_route="dense")
    s = Polytope(A, b, hull_route="sparse")
    assert d.hull.route == "dense" and s.hull.route == "sparse"
    return d, s


def assert_same_hull(d, s, *, radius_rtol=1e-9):
    hd, hs = d.hull, s.hull
    assert hs.basis is None and hd.basis is not None
    assert (hd.dim, hd.rank, hd.empty) == (hs.dim, hs.rank, hs.empty)
    np.testing.assert_array_equal(hd.free, hs.free)
    np.testing.assert_allclose(_row_projector(hs), _row_projector(hd), atol=1e-10, rtol=0)
    np.testing.assert_allclose(hs.row_norms, hd.row_norms, atol=1e-10, rtol=0)
    x = np.random.default_rng(0).uniform(0.0, 2.0, d.n)
    np.testing.assert_allclose(hs.resync(x), hd.resync(x), atol=1e-10, rtol=0)
    np.testing.assert_allclose(d.A @ hs.x0, d.b, atol=1e-10 * max(1.0, np.abs(d.b).max()))
    cd, cs = d.chebyshev_center(), s.chebyshev_center()
    assert cd.status is cs.status
    if np.isfinite(cd.radius):
        assert cs.radius == pytest.approx(cd.radius, rel=radius_rtol, abs=1e-12)
        # the sparse centre is a Chebyshev centre: at distance >= r from every facet
        free = hs.free
        assert np.all(cs.center[free] >= cs.radius * hs.row_norms[free] * (1 - 1e-7) - 1e-12)


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_canonical_cases_agree(case):
    d, s = _both(case.A, case.b)
    assert s.dim == case.dim and tuple(s.hull.implicit_zeros) == case.zeros
    assert_same_hull(d, s)


@pytest.mark.parametrize("name,A,b", EMPTY, ids=[e[0] for e in EMPTY])
def test_empty_cases_agree(name, A, b):
    d, s = (Polytope(A, b, hull_route=r) for r in ("dense", "sparse"))
    assert d.is_empty and s.is_empty and s.dim == -1


def _dependent(seed):
    """Random sparse rows, plus a duplicate, a combination and a hidden implicit zero."""
    A, b = _random_polytope(20, 50, seed)
    Ad = A.toarray()
    # x_49 is forced to 0: row u - row w with u = w on every other column
    u = np.zeros(50)
    u[:10] = 1.0
    w = u.copy()
    w[49] = 1.0
    A2 = np.vstack([Ad, Ad[2], Ad[3] - 2 * Ad[5], u, w])
    xs = np.linalg.lstsq(Ad, b, rcond=None)[0]
    return A2, np.r_[b, b[2], b[3] - 2 * b[5], u @ xs, u @ xs]


@pytest.mark.parametrize("seed", range(3))
def test_dependent_rows_and_hidden_zero(seed):
    A, b = _dependent(seed)
    d, s = _both(A, b)
    if d.is_empty:
        assert s.is_empty
        return
    assert 49 in s.hull.implicit_zeros
    assert s.hull.rank == np.linalg.matrix_rank(A[:, s.hull.free])
    assert s.hull.pivot_gap > 1e6
    assert_same_hull(d, s)


def test_inconsistent_duplicate_is_empty():
    A, b = _random_polytope(10, 30, 1)
    Ad = A.toarray()
    for route in ("dense", "sparse"):
        P = Polytope(np.vstack([Ad, Ad[4]]), np.r_[b, b[4] + 0.5], hull_route=route)
        assert P.is_empty and P.dim == -1


def test_docstring_example_sparse():
    Q = Polytope([[1.0, 1, 1, 0], [1, 1, 1, 1]], [1.0, 1], hull_route="sparse")
    assert Q.dim == 2 and list(Q.hull.implicit_zeros) == [3]
    np.testing.assert_allclose(Q.hull.row_norms, np.r_[np.full(3, np.sqrt(2 / 3)), 0], atol=1e-14)
    assert Q.chebyshev_center().radius == pytest.approx(1 / np.sqrt(6), rel=1e-12)


@pytest.fixture(scope="module")
def force_spaces():
    import yielding
    out = []
    for N, z, frac in ((64, 5.0, 0.3), (128, 6.0, 0.0), (256, 5.0, 0.5)):
        net = yielding.contact_network(yielding.generate_packing(N, z=z, rng=N))
        ys = yielding.yield_stress(net)
        F = yielding.force_space(net, frac * ys.tau_max, interval=ys)
        out.append((N, net, F))
    return out


def test_force_spaces_agree(force_spaces):
    for N, net, F in force_spaces:
        d, s = _both(F.A, F.b)
        # the two periodic translations are the dependent rows of a force space
        assert s.hull.rank == F.m - 2
        assert_same_hull(d, s, radius_rtol=1e-7)


def test_resync_after_pickle(force_spaces):
    _, _, F = force_spaces[0]
    P = Polytope(F.A, F.b, hull_route="sparse")
    h = P.hull
    h2 = pickle.loads(pickle.dumps(h))
    assert h2.route == "sparse" and h2.nnz_factor == h.nnz_factor > 0
    x = np.random.default_rng(1).uniform(0.0, 2.0, P.n)
    np.testing.assert_array_equal(h2.resync(x), h.resync(x))
    np.testing.assert_array_equal(h2.factor.projector_diag(), h.factor.projector_diag())


# ------------------------------------------------------------------ the factor

def _sparse_system(n=80, m=25, seed=3):
    r = np.random.default_rng(seed)
    rows = np.concatenate([r.choice(m - 1, 3, replace=False) + 1 for _ in range(n)])
    A = sp.coo_array((r.standard_normal(3 * n), (rows, np.repeat(np.arange(n), 3))),
                     shape=(m, n)).toarray()
    A[0] = r.uniform(0.5, 1.5, n)
    A[1] = 0.0
    A[1, 7] = 1.0     # a row x_7 = const: P_77 = 0 exactly (a constant coordinate)
    return A, A @ r.uniform(0.5, 1.5, n)


def test_projector_diag_equals_dense():
    A, b = _sparse_system()
    F = SparseProjector(sp.csr_array(A), b)
    Q = sla.null_space(A)
    dense = np.sum(Q ** 2, axis=1)
    diag = F.projector_diag()
    np.testing.assert_allclose(diag, dense, atol=1e-12, rtol=0)
    assert diag[7] < 1e-20
    # and the entries of P e_i agree
    np.testing.assert_allclose([F.column(i)[i] for i in range(A.shape[1])], dense, atol=1e-12)


def test_projector_diag_forward_route_agrees():
    A, b = _sparse_system(seed=5)
    F = SparseProjector(sp.csr_array(A), b)
    np.testing.assert_allclose(F._quad_forms("forward"), F._quad_forms("selinv"), atol=1e-13)


def test_solve_many_equals_solve():
    A, b = _sparse_system()
    F = SparseProjector(sp.csr_array(A), b)
    R = np.random.default_rng(2).standard_normal((A.shape[0], 7))
    Y = F.solve_many(R)
    np.testing.assert_allclose(Y, np.column_stack([F.solve(R[:, k]) for k in range(7)]),
                               atol=1e-13, rtol=0)
    np.testing.assert_allclose((A @ A.T) @ Y, R, atol=1e-10)
    assert F.solve_many(R[:, :1]).shape == (A.shape[0], 1)
    assert F.solve_many(R[:, :0]).shape == (A.shape[0], 0)


def test_independent_rows_duplicates_and_combinations():
    A, b = _sparse_system()
    A2 = np.vstack([A, A[3], A[4] + 0.5 * A[9]])
    b2 = np.r_[b, b[3], b[4] + 0.5 * b[9]]
    rr = independent_rows(A2, b2)
    assert rr.kept.size == np.linalg.matrix_rank(A2) == A.shape[0]
    assert rr.clear and rr.consistent and rr.pivot_gap > 1e6 and rr.span_residual < 1e-12
    assert np.linalg.matrix_rank(A2[rr.kept]) == rr.kept.size
    # the same rows with an inconsistent right-hand side
    rr = independent_rows(A2, np.r_[b, b[3] + 1.0, b2[-1]])
    assert rr.clear and not rr.consistent


def test_nearly_dependent_row_is_not_dropped_silently():
    # a row at distance 1e-6 from the span of the others: its pivot (1e-12)
    # is below the threshold, but the verification sees it is not in the span
    A, b = _sparse_system()
    e = np.zeros(A.shape[1])
    e[11] = 1e-6
    row = A[2] + A[5] + e
    A2, b2 = np.vstack([A, row]), np.r_[b, row @ np.linalg.lstsq(A, b, rcond=None)[0]]
    rr = independent_rows(A2, b2)
    assert not rr.clear and rr.span_residual > 1e-7
    with pytest.warns(NumericalWarning, match="inconclusive"):
        h = Polytope(A2, b2, hull_route="sparse").hull
    assert h.route == "dense" and h.rank == A2.shape[0]


def test_factor_pickles():
    A, b = _sparse_system()
    F = SparseProjector(sp.csr_array(A), b)
    G = pickle.loads(pickle.dumps(F))
    v = np.random.default_rng(0).standard_normal(A.shape[1])
    np.testing.assert_array_equal(G.project(v), F.project(v))
    assert (G.m, G.n, G.nnz_factor, G.solve_residual) == (F.m, F.n, F.nnz_factor, F.solve_residual)


# ------------------------------------------------------------------ route choice

def test_bad_hull_route_named():
    A, b = _sparse_system()
    for bad in ("qr", 3, None):
        with pytest.raises(InvalidPolytopeError, match="hull_route"):
            Polytope(A, b, hull_route=bad)


def test_dense_too_large_raises_before_allocating():
    A, b = _random_polytope(1500, 3000, 0)
    memory.set_limit("10MB")
    try:
        P = Polytope(A, b, hull_route="dense")
        tracemalloc.start()
        with pytest.raises(MemoryLimitError, match="dense rank phase"):
            P.hull  # noqa: B018
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        assert peak < 10e6
    finally:
        memory.set_limit(None)
        if tracemalloc.is_tracing():
            tracemalloc.stop()


def test_auto_route_by_size_and_memory():
    A, b = _random_polytope(120, 300, 1)
    assert Polytope(A, b).hull.route == "dense"          # small: the dense route is the faster
    memory.set_limit("1MB")
    try:
        h = Polytope(A, b).hull                         # the dense arrays need ~3 MB
        assert h.route == "sparse" and h.basis is None and h.factor is not None
    finally:
        memory.set_limit(None)
