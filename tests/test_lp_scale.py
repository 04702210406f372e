"""The large-n routes of the hull reduction against the LP rounds they replace.

``compute_hull(implicit="centre")`` decides the free coordinates from the
Chebyshev LP solved on all coordinates, and above ``_IPM_MIN_COLS`` columns
the Chebyshev LP goes to CLARABEL (direct sparse LDL^T) and the first LP
round to HiGHS' IPX without presolve. Each must give what the LP rounds
(``implicit="lp"``) and HiGHS give: the same free set, rank and dimension,
the same Chebyshev radius to 1e-7, a feasible relative-interior point. The
size threshold is lowered in these tests so that the large-n solvers run on
small known cases: generic polytopes with hidden implicit zeros, the
canonical cases of ``test_polytope``, and force spaces of stored packings.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg  # noqa: F401  (sp.linalg.norm)

import yielding
from polytope import hull as hull_mod
from polytope.errors import InvalidPolytopeError
from polytope.hull import chebyshev_lp, row_normalise, compute_hull
from polytope.lp import LPStatus, solve_lp, solve_lp_clarabel

from test_polytope import CASES, EMPTY, _random_polytope

DATA = Path(__file__).parent / "data"


@pytest.fixture(params=["small-n solvers", "large-n solvers"])
def solvers(request, monkeypatch):
    """Run a test with the solvers of small n, and again with those of large n."""
    if request.param == "large-n solvers":
        monkeypatch.setattr(hull_mod, "_IPM_MIN_COLS", 0)
    return request.param


def _hidden_zeros(m, n, k, seed):
    """``{A x = b, x >= 0}`` whose coordinates ``n-k .. n-1`` are implicit zeros.

    ``b = A x*`` with ``x* > 0`` on the first n - k coordinates and 0 on the
    last k; one extra row ``sum_{last k} c_i x_i = 0`` (c > 0) forces them to
    0, and every row is then replaced by a random combination of all rows,
    so no single row shows it. The first n - k coordinates are free (x* is
    positive on them, the rows generic).
    """
    rng = np.random.default_rng(seed)
    A0, _ = _random_polytope(m, n, seed)
    xs = np.r_[rng.uniform(0.5, 1.5, n - k), np.zeros(k)]
    row = np.r_[np.zeros(n - k), rng.uniform(0.5, 1.5, k)]
    A1 = np.vstack([A0.toarray(), row])
    Q = rng.normal(size=(A1.shape[0], A1.shape[0]))
    A = Q @ A1
    return A, A @ xs


def _hull(A, b, implicit):
    return compute_hull(sp.csr_array(np.asarray(A, dtype=float)), np.asarray(b, dtype=float),
                        1e-7, "auto", implicit)


def assert_same_hull(A, b, ref, new, radius_rtol=1e-7):
    (h0, c0), (h1, c1) = ref, new
    assert (h1.empty, h1.dim, h1.rank) == (h0.empty, h0.dim, h0.rank)
    np.testing.assert_array_equal(h1.free, h0.free)
    if h0.empty:
        return
    bscale = max(1.0, float(np.abs(b).max()))
    np.testing.assert_allclose(np.asarray(A) @ h1.x0, b, atol=1e-9 * bscale)
    assert np.all(h1.x0[~h1.free] == 0) and h1.x0.min() >= -1e-12 * h1.scale
    assert (c0 is None) == (c1 is None)
    if c0 is not None:
        assert c1.status is LPStatus.OPTIMAL
        assert c1.radius == pytest.approx(c0.radius, rel=radius_rtol, abs=1e-12)
        # the new centre is a Chebyshev centre: at distance >= r from every facet
        f = h1.free
        assert np.all(h1.x0[f] >= c1.radius * h1.row_norms[f] * (1 - 1e-6) - 1e-12)


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("k", [0, 1, 4])
def test_centre_route_on_hidden_zeros(seed, k, solvers):
    A, b = _hidden_zeros(25, 60, k, seed)
    ref, new = _hull(A, b, "lp"), _hull(A, b, "centre")
    assert tuple(np.flatnonzero(~ref[0].free)) == tuple(range(60 - k, 60))
    assert_same_hull(A, b, ref, new)
    # all free: one LP decides everything; zeros: the rounds certify them
    assert new[0].n_lp == 1 if k == 0 else new[0].n_lp >= 2


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_centre_route_on_canonical_cases(case, solvers):
    new = _hull(case.A, case.b, "centre")
    assert tuple(np.flatnonzero(~new[0].free)) == case.zeros and new[0].dim == case.dim
    assert_same_hull(case.A, case.b, _hull(case.A, case.b, "lp"), new)
    if new[1] is not None and np.isfinite(case.radius):
        assert new[1].radius == pytest.approx(case.radius, rel=1e-7, abs=1e-12)


@pytest.mark.parametrize("name,A,b", EMPTY, ids=[e[0] for e in EMPTY])
def test_centre_route_on_empty(name, A, b, solvers):
    h, c = _hull(A, b, "centre")
    assert h.empty and h.dim == -1 and c is None


def _force_space(fname, tau=0.0):
    net = yielding.contact_network(yielding.load_packing(DATA / fname))
    return yielding.force_space(net, tau, interval=(-1.0, 1.0))


@pytest.mark.parametrize("fname", ["force_packing_N128_z4.50_seed2.npz",
                                   "force_packing_N256_z6.00_seed1.npz"])
def test_centre_route_on_force_spaces(fname, solvers):
    F = _force_space(fname)
    A, b = F.A, F.b
    ref = compute_hull(A, b, F.tol, "sparse", "lp")
    new = compute_hull(A, b, F.tol, "sparse", "centre")
    assert_same_hull(A.toarray(), b, ref, new)
    assert new[0].free.all() and new[0].n_lp == 1
    if solvers == "large-n solvers":
        assert new[1].backend == "clarabel"


def test_centre_route_on_force_space_with_implicit_zeros(solvers):
    # The probe then has r = 0 and the LP rounds must certify the zeros.
    net = yielding.contact_network(yielding.load_packing(DATA / "force_packing_N128_z4.50_seed2.npz"))
    ys = yielding.yield_stress(net)
    F = yielding.force_space(net, 0.5 * ys.tau_max, interval=(ys.tau_min, ys.tau_max))
    # F_tau with the force of contact 0 set to 0 by an extra row: an implicit
    # zero, with those it implies (a grain left with too few contacts)
    A = sp.vstack([F.A, sp.csr_array(([1.0], ([0], [0])), shape=(1, F.n))], format="csr")
    b = np.r_[F.b, 0.0]
    ref = compute_hull(A, b, F.tol, "sparse", "lp")
    new = compute_hull(A, b, F.tol, "sparse", "centre")
    assert not ref[0].free[0] and F.n // 2 < ref[0].free.sum() < F.n
    assert_same_hull(A.toarray(), b, ref, new)


def test_clarabel_chebyshev_lp_matches_highs():
    # The Chebyshev LP of a force space (N = 256, z = 6) in the hull's units:
    # CLARABEL's radius equals the dual simplex's to 1e-7.
    F = _force_space("force_packing_N256_z6.00_seed1.npz")
    h = compute_hull(F.A, F.b, F.tol, "sparse", "lp")[0]
    args = (h.A_red, h.b_red / h.scale, h.row_norms[h.free], None)
    lp_h, lp_c = chebyshev_lp(*args, "highs"), chebyshev_lp(*args, "clarabel")
    assert lp_h.backend == "highs" and lp_c.backend == "clarabel"
    assert lp_c.status is LPStatus.OPTIMAL
    assert lp_c.fun == pytest.approx(lp_h.fun, rel=1e-7)
    n_f = h.n_free
    np.testing.assert_allclose(h.A_red @ lp_c.x[:n_f], h.b_red / h.scale, atol=1e-8)
    # x = t + r w with t >= 0
    assert np.all(lp_c.x[:n_f] >= lp_c.x[n_f] * h.row_norms[h.free] - 1e-8)


def test_solve_lp_clarabel_known_answers():
    # max x0 + 2 x1 on the simplex x0 + x1 + x2 = 1 with x1 <= 0.3: (0.7, 0.3, 0), 1.3
    A = sp.csr_array(np.array([[1.0, 1, 1]]))
    r = solve_lp_clarabel(np.array([1.0, 2, 0]), A_eq=A, b_eq=np.array([1.0]),
                          ub=np.array([np.inf, 0.3, np.inf]), maximize=True)
    assert r.status is LPStatus.OPTIMAL and r.backend == "clarabel"
    np.testing.assert_allclose(r.x, [0.7, 0.3, 0.0], atol=1e-8)
    assert r.fun == pytest.approx(1.3, abs=1e-8)
    # minimisation agrees with HiGHS on a random bounded LP
    A, b = _random_polytope(20, 50, 3)
    c = np.random.default_rng(3).normal(size=50)
    rc = solve_lp_clarabel(c, A_eq=A, b_eq=b)
    rh = solve_lp(c, A_eq=A, b_eq=b)
    assert rc.fun == pytest.approx(rh.fun, rel=1e-7, abs=1e-9)
    # infeasible: x >= 0 with sum x = -1
    bad = solve_lp_clarabel(np.ones(3), A_eq=sp.csr_array(np.ones((1, 3))), b_eq=np.array([-1.0]))
    assert bad.status is LPStatus.INFEASIBLE and bad.x is None


def test_centre_route_row_normalised_scale_invariance():
    # The probe's unit is the least-norm solution: scaling b by 1e4 scales
    # the centre and the radius by 1e4 and leaves the free set alone.
    A, b = _hidden_zeros(20, 45, 2, 7)
    h0, c0 = _hull(A, b, "centre")
    h1, c1 = _hull(A, 1e4 * b, "centre")
    np.testing.assert_array_equal(h0.free, h1.free)
    assert c1.radius == pytest.approx(1e4 * c0.radius, rel=1e-7)
    An, bn = row_normalise(sp.csr_array(A), b)
    assert np.allclose(sp.linalg.norm(An, axis=1), 1.0)


def test_implicit_argument_checked():
    A, b = _random_polytope(10, 20, 0)
    with pytest.raises(InvalidPolytopeError, match="implicit must be one of"):
        compute_hull(A, b, 1e-7, "auto", "simplex")


@pytest.mark.parametrize("fname", ["force_packing_N128_z4.50_seed2.npz",
                                   "force_packing_N256_z6.00_seed1.npz"])
def test_yield_stress_clarabel_crossover_matches_ipx(fname, monkeypatch):
    # The interval LPs of large networks (CLARABEL + HiGHS crossover) on small
    # ones: the same end points as IPX + crossover, at vertices (isostatic).
    lp_mod = __import__("importlib").import_module("yielding.interval_lp")
    net = yielding.contact_network(yielding.load_packing(DATA / fname))
    ref = yielding.yield_stress(net)
    monkeypatch.setattr(lp_mod, "CLARABEL_MIN_COLS", 0)
    new = yielding.yield_stress(net)
    assert new.backend == "clarabel+highs" and ref.backend == "highs"
    assert abs(new.tau_max - ref.tau_max) <= 1e-9 * ref.width
    assert abs(new.tau_min - ref.tau_min) <= 1e-9 * ref.width
    F, _ = yielding.force_space_free_shear(net)
    for f in (new.f_min, new.f_max):
        np.testing.assert_allclose(F.A @ f, F.b, atol=1e-10)
        assert f.min() >= 0 and np.count_nonzero(f) <= F.A.shape[0]
