"""The sampler at scale: polytopes without a dense hull basis, billiard routes, memory.

A large polytope's hull has no dense basis (``hull.basis is None``); the
sampler then works in x-space from the sparse factor of the equality rows.
Small polytopes are given such a hull here by hiding their basis
(:func:`without_basis`), so that every x-space answer can be checked against
a closed form or against the same polytope with its basis.
"""

from __future__ import annotations

import pickle
import warnings

import numpy as np
import pytest

from polytope.errors import MemoryLimitError, SamplingError
from polytope.polytope import Polytope
from polytope.sampling import driver, main_rounds, sample
from polytope.sampling.geometry import build_geometry
from polytope.sampling.kernels import KERNELS

from test_billiard import cube, simplex
from test_sparse_route import sparse_polytope


class _HullWithoutBasis:
    """A hull as a sparse reduction reports it: the same, without ``basis``."""

    basis = None
    route = "sparse"

    def __init__(self, hull):
        self._hull = hull

    def __getattr__(self, name):
        return getattr(self._hull, name)


def without_basis(A, b) -> Polytope:
    """``Polytope(A, b)`` whose hull has no dense basis (an x-space geometry)."""
    P = Polytope(A, b)
    P.__dict__["hull"] = _HullWithoutBasis(P.hull)  # the cached_property's slot
    return P


# ------------------------------------------------------------ x-space geometry
def test_xspace_geometry_matches_basis_geometry():
    A, b = sparse_polytope()
    g = build_geometry(Polytope(A, b))
    gx = build_geometry(without_basis(A, b))
    assert g.has_basis and not gx.has_basis and gx.Q is None
    assert (gx.n_free, gx.D) == (g.n_free, g.D)
    r = np.random.default_rng(0)
    X = g.center + 0.1 * r.standard_normal((3, g.n_free))
    (xa, ca), (xb, cb) = g.resync(X), gx.resync(X)
    assert np.abs(xa - xb).max() < 1e-12 and abs(ca - cb) < 1e-12
    assert np.abs(g.resync(X[0])[0] - gx.resync(X[0])[0]).max() < 1e-12
    v = r.standard_normal(g.n_free)
    assert np.abs(g.project_direction(v) - gx.project_direction(v)).max() < 1e-12
    with pytest.raises(SamplingError, match="to_hull.*billiard"):
        gx.to_hull(X)
    with pytest.raises(SamplingError, match="direction matrix"):
        gx.W  # noqa: B018
    with pytest.raises(SamplingError, match="rounding map"):
        gx.with_rounding(np.eye(gx.D))


def test_xspace_geometry_reuses_the_hull_factor():
    A, b = sparse_polytope()
    P = without_basis(A, b)
    fac = build_geometry(P).projector
    P.__dict__["hull"].factor = fac  # a hull that carries its factor
    g = build_geometry(P)
    assert g.factor is fac and g.projector is fac


def test_geometry_pickles_once_per_process():
    """A worker receiving the same geometry again gets the same object (its caches
    survive), with the factor it was sent (no second factorisation)."""
    g = build_geometry(without_basis(*sparse_polytope()))
    fac = g.projector
    g1 = pickle.loads(pickle.dumps(g))
    g2 = pickle.loads(pickle.dumps(g))
    assert g1 is g2 and g1 is not g and g1.token == g.token
    assert "projector" not in g1.__dict__ and g1.factor is not None and g1.factor is not fac
    assert np.array_equal(g1.factor.Lx, fac.Lx) and np.array_equal(g1.center, g.center)


# ------------------------------------------------------------ sampling without a basis
def test_xspace_simplex_mean_within_5_sigma():
    """Dirichlet(1^k) on the simplex: E x_i = 1/k; auto picks the billiard (hybrid route)."""
    k = 12
    P = without_basis(*simplex(k))
    res = sample(P, chains=4, n_steps=3000, rng=11)
    assert res.method == "billiard" and res.converged
    assert res.counters["hull_route"] == "sparse" and res.counters["billiard_route"] == "hybrid"
    assert res.counters["p_build_time"] > 0
    z = np.abs(res.mean - 1 / k) / res.mean_stderr
    assert np.all(z < 5), z.max()
    # L^2 = 2 sum Var x_i = 2 k (k - 1) / (k^2 (k + 1)) within 5 reported errors
    msd = 2 * (k - 1) / (k * (k + 1))
    assert abs(res.mean_sq_distance - msd) < 5 * res.mean_sq_distance_stderr
    assert res.min_x >= 0 and res.max_eq_residual < 1e-12


def test_xspace_sparse_route_same_chain_as_hybrid():
    """Through the driver: sparse and x-space hybrid give the same chain to round-off."""
    P = without_basis(*sparse_polytope())
    kw = dict(chains=2, n_steps=60, burn_in=20, rng=4, keep_samples=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # short runs may warn about R-hat
        rs = sample(P, "billiard", options={"route": "sparse", "tune": False}, **kw)
        rh = sample(P, "billiard", options={"tune": False}, **kw)
    assert rs.counters["billiard_route"] == "sparse" and rh.counters["billiard_route"] == "hybrid"
    assert np.abs(rs.samples - rh.samples).max() < 1e-9 * np.abs(rs.samples).max()


@pytest.mark.parametrize("method", ["chr", "har", "ball"])
def test_methods_needing_a_basis_get_one_on_demand(method):
    """On a hull without a basis, CHR / HAR / ball compute one (same chain as with the hull's)."""
    A, b = cube(3)
    r = sample(without_basis(A, b), method, chains=4, n_steps=4000, rng=3)
    # x_i ~ U(0, 1) on the unit cube: the exact mean within 5 standard errors
    assert r.converged and r.dim == 3
    assert np.all(np.abs(r.mean - 0.5) < 5 * r.mean_stderr)
    # the basis spans the hull's directions: the same projector as the dense hull's
    g0, g1 = build_geometry(Polytope(A, b)), build_geometry(without_basis(A, b), need_basis=True)
    np.testing.assert_allclose(g0.Q @ g0.Q.T, g1.Q @ g1.Q.T, atol=1e-12)
    with pytest.raises(SamplingError, match=f"method='{method}'.*billiard"):
        KERNELS[method](build_geometry(without_basis(A, b)))


@pytest.mark.parametrize("method", ["chr", "har"])
def test_basis_on_demand_that_does_not_fit_is_refused(method, limit):
    P = without_basis(*cube(3))
    limit("100B")
    with pytest.raises(MemoryLimitError, match=f"method='{method}'.*dense orthonormal basis.*billiard"):
        sample(P, method, n_steps=10, rng=0)


@pytest.mark.parametrize("rounding", ["pilot", "ellipsoid", np.eye(3)])
def test_rounding_without_basis_gets_one_on_demand(rounding, limit):
    P = without_basis(*cube(3))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = sample(P, "billiard", chains=2, n_steps=40, burn_in=20, rounding=rounding, rng=0)
    assert r.state.T is not None and r.state.T.shape == (3, 3)
    limit("100B")
    with pytest.raises(MemoryLimitError, match="rounding map.*dense orthonormal basis"):
        sample(P, "billiard", n_steps=10, rounding=rounding, rng=0)


# ------------------------------------------------------------ routes and their counters
def test_default_counters_carry_the_routes():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = sample(Polytope(*cube(3)), "billiard", chains=2, n_steps=20, burn_in=10, rng=0)
    c = res.counters
    assert c["hull_route"] == "dense" and c["billiard_route"] == "dense"
    assert c["p_build_time"] > 0 and c["burn_in"]["billiard_route"] == "dense"
    assert all(p["route"] == "dense" and p["direction"] == "basis" for p in res.state.kernel_params)


def test_dense_route_that_does_not_fit(limit):
    """route='dense' raises before burn-in, naming estimate and limit; 'auto' falls back."""
    A, b = sparse_polytope()   # n = 60: P takes 28.8 kB
    limit("20kB")
    for P in (Polytope(A, b), without_basis(A, b)):
        with pytest.raises(MemoryLimitError, match=r"route 'dense'.*estimated .* kB.*limit of 20.00 kB"):
            sample(P, "billiard", n_steps=10, options={"route": "dense"}, rng=0)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = sample(P, "billiard", chains=2, n_steps=10, burn_in=5, rng=0)
        assert res.counters["billiard_route"] == "sparse"


def test_auto_route_counts_one_projector_per_process(limit):
    """Two worker processes hold two copies of P: 'auto' falls back when they do not fit."""
    from polytope.sampling.kernels.billiard import BilliardKernel, dense_bytes, resolve_route

    g = build_geometry(Polytope(*sparse_polytope()))
    p_bytes, need = dense_bytes(g)
    assert p_bytes == 8.0 * g.n_free ** 2
    limit(need + 0.5 * p_bytes)
    assert resolve_route(g, p_dtype="float64") == ("dense", "basis", "float64")
    assert resolve_route(g, p_dtype="float64", copies=2) == ("sparse", "sparse", "float64")
    assert BilliardKernel.prepare(g, {"p_dtype": "float64"}, processes=2)["route"] == "sparse"
    with pytest.raises(MemoryLimitError, match="one per process x 2"):
        resolve_route(g, "dense", p_dtype="float64", copies=2)


# ------------------------------------------------------------ memory known in advance
def test_keep_samples_too_big_refused_before_burn_in(limit, monkeypatch):
    def no_burn_in(*a, **k):
        raise AssertionError("burn-in started")

    monkeypatch.setattr(driver, "run_burn_in", no_burn_in)
    limit("10MB")
    P = Polytope(*cube(3))
    # 4 chains x 10^6 samples x (6 + 6) doubles = 384 MB
    with pytest.raises(MemoryLimitError, match=r"kept samples.*384.00 MB.*limit of 10.00 MB.*keep_samples=False"):
        sample(P, "billiard", chains=4, n_steps=10**6, keep_samples=True, rng=0)
    assert main_rounds.kept_bytes(4, 10**6, 6, 6) == 384e6


def test_keep_samples_checked_before_each_round(limit, monkeypatch):
    """With a time budget the rounds are checked as they come, before they run."""
    rounds = []
    run = driver.Runner.run

    def counting(self, chs, *a, **k):
        if not k.get("burn"):
            rounds.append(a[3])
        return run(self, chs, *a, **k)

    monkeypatch.setattr(driver.Runner, "run", counting)
    P = Polytope(*cube(3))
    per_sample = main_rounds.kept_bytes(4, 1, 6, 6)
    limit(per_sample * 3)   # no round of >= 4 samples per chain can be kept
    with pytest.raises(MemoryLimitError, match="kept samples.*after the next round"):
        sample(P, "billiard", chains=4, time_budget=2.0, burn_in=10, keep_samples=True, rng=0)
    assert rounds == []
    # the same run without kept samples needs no such memory
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = sample(P, "billiard", chains=4, time_budget=0.5, burn_in=10, rng=0)
    assert res.samples is None and len(rounds) >= 1


def test_kept_samples_assembled_as_before():
    """The kept samples are the chains' iterates embedded in all n coordinates."""
    A = np.zeros((3, 5))
    A[:2, :4] = np.hstack([np.eye(2), np.eye(2)])
    A[2, 4] = 1.0
    b = np.array([1.0, 1.0, 0.0])
    P = Polytope(A, b)                   # the last coordinate is fixed to 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = sample(P, "billiard", chains=2, n_steps=30, burn_in=5, keep_samples=True, rng=1)
    assert r.samples.shape == (2, 30, 5) and not r.samples.flags.writeable
    assert np.all(r.samples[:, :, 4] == 0) and np.all(r.samples[:, -1] == r.state.x)
    assert np.abs(r.samples @ A.T - b).max() < 1e-12


@pytest.mark.slow
def test_xspace_jobs_identical_to_serial():
    """Worker processes receive the geometry with its factor: same chains as jobs=1."""
    P = without_basis(*sparse_polytope())
    kw = dict(chains=2, n_steps=40, burn_in=20, rng=8)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r1 = sample(P, "billiard", jobs=1, **kw)
        r2 = sample(P, "billiard", jobs=2, **kw)
    assert np.array_equal(r1.state.x, r2.state.x) and r2.counters["billiard_route"] == "hybrid"


# ------------------------------------------------------------ Dikin rounding without a basis
def _slab(u):
    """The box ``0 <= x_i <= u_i`` in standard form (``x + s = u``): a slab for unequal ``u``."""
    D = len(u)
    return np.hstack([np.eye(D), np.eye(D)]), np.asarray(u, dtype=float)


def test_dikin_metric_spread_matches_the_basis_dikin_spread():
    from polytope.sampling.rounding import dikin_metric, dikin_spread

    A, b = _slab([1.0, 1.0, 30.0, 0.05, 2.0])
    spread_basis = dikin_spread(build_geometry(Polytope(A, b)))
    xc, spread = dikin_metric(build_geometry(without_basis(A, b)), tol=1e-6)
    assert spread == pytest.approx(spread_basis, rel=1e-4)
    assert np.allclose(xc[:5], b / 2, rtol=1e-6)           # the box's analytic centre


def test_dikin_rounding_without_a_basis_is_a_diagonal_metric_and_uniform():
    """rounding='dikin' on a hull without a basis: no basis is built, the walk runs in
    y = x / x_c, and the box's moments (mean u/2, variance u^2/12) come out within their errors."""
    import polytope.sampling.geometry as gmod

    u = np.array([1.0, 40.0, 0.02, 3.0])
    A, b = _slab(u)
    P = without_basis(A, b)

    def no_basis(*a, **k):
        raise AssertionError("a dense basis was built")

    mp = pytest.MonkeyPatch()
    mp.setattr(gmod, "dense_basis", no_basis)
    try:
        res = sample(P, "billiard", rounding="dikin", chains=4, n_steps=3000, rng=5)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")      # 10 more samples: not converged on their own
            again = sample(P, "billiard", state=res.state, n_steps=10, rng=5)
    finally:
        mp.undo()
    assert "diagonal metric" in res.counters["rounding"]
    assert res.state.metric is not None and again.state.metric is not None
    z = (res.mean[:4] - u / 2) / res.mean_stderr[:4]
    assert np.all(np.abs(z) < 4.5), z
    assert np.abs(A @ res.mean - b).max() < 1e-9 * b.max()


def test_dikin_without_a_basis_needs_no_memory_for_one(limit):
    """The diagonal metric needs no dense basis: a limit that refuses one does not refuse it."""
    P = without_basis(*cube(3))
    limit("100B")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = sample(P, "billiard", chains=2, n_steps=40, burn_in=20, rounding="dikin", rng=0,
                   options={"route": "sparse"})
    assert r.state.T is None and r.state.metric is not None


def test_large_dispersed_starts_need_no_lp(monkeypatch):
    """Above START_LP_MAX free coordinates the starts come from random directions: no LP,
    each strictly inside at half the way to the boundary."""
    from polytope.sampling import starts as st

    A, b = sparse_polytope()
    P = without_basis(A, b)
    g = build_geometry(P)
    monkeypatch.setattr(st, "START_LP_MAX", 0)
    monkeypatch.setattr(type(P), "maximize", lambda *a, **k: (_ for _ in ()).throw(AssertionError("an LP")))
    X = st.dispersed_starts(P, g, 4, np.random.default_rng(1))
    assert np.allclose(X[0], g.center)
    assert np.abs(X @ np.asarray(g.A_red.todense()).T - g.b_red).max() < 1e-10
    M = np.asarray(g.A_red.todense())
    pnorm = np.sqrt(np.diag(np.eye(M.shape[1]) - np.linalg.pinv(M) @ M))   # |P e_i|
    dist = (X / pnorm).min(axis=1)                 # distance to the nearest facet within the hull
    assert dist.min() >= (1 - st.START_FRACTION) * g.r_cheb * (1 - 1e-9)
    assert np.all(np.abs(X[1:] - g.center).max(axis=1) > 0)
