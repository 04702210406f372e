"""Billiard walk kernel: exact answers, feasibility, continuation, rounding.

Tolerances are 4 batch-means standard errors (40 batches) of the estimate.
The geometry is built directly from a standard form ``{A x = b, x >= 0}``
with full-row-rank ``A`` (all coordinates free), so these tests do not depend
on the LP/hull modules.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse as sp
from scipy.optimize import linprog

from polytope.errors import SamplingError
from polytope.sampling.geometry import SamplerGeometry
from polytope.sampling.kernels import billiard as bmod
from polytope.sampling.kernels.billiard import TUNE_GRID, BilliardKernel


def geom_from_standard_form(A, b, T=None):
    """SamplerGeometry of ``{A x = b, x >= 0}`` (A full row rank, P full-dimensional in its hull)."""
    A = np.asarray(A, float)
    b = np.asarray(b, float)
    m, n = A.shape
    Q = sla.null_space(A)
    rn = np.linalg.norm(Q, axis=1)
    c = np.zeros(n + 1)
    c[-1] = -1.0
    res = linprog(c, A_ub=np.hstack([-np.eye(n), rn[:, None]]), b_ub=np.zeros(n),
                  A_eq=np.hstack([A, np.zeros((m, 1))]), b_eq=b,
                  bounds=[(None, None)] * n + [(0, None)], method="highs")
    assert res.status == 0
    center, r = res.x[:n], res.x[-1]
    return SamplerGeometry(n=n, free=np.ones(n, bool), Q=Q, x0=center.copy(), T=T,
                           r_cheb=float(r), center=center, A_red=sp.csr_array(A), b_red=b)


def cube(D):
    """Unit cube [0,1]^D as {x + s = 1, (x, s) >= 0}: x_i ~ U(0, 1)."""
    return np.hstack([np.eye(D), np.eye(D)]), np.ones(D)


def simplex(k):
    """Standard simplex {x >= 0, sum x = 1} in R^k (dim k - 1): Dirichlet(1,...,1)."""
    return np.ones((1, k)), np.ones(1)


def random_polytope(n=30, m=8, seed=3):
    r = np.random.default_rng(seed)
    A = r.standard_normal((m, n))
    A[0] = 1.0  # sum x fixed: bounded
    xf = r.uniform(0.5, 1.5, n)
    return A, A @ xf


def run_chain(geom, n, *, seed=0, thin=1, x=None, **opts):
    opts.setdefault("tune", False)
    k = BilliardKernel(geom, **opts)
    x = geom.center.copy() if x is None else x
    out = np.empty((n, geom.n_free))
    cnt = k.run(x, n, thin, np.random.default_rng(seed), out)
    return out, cnt, x


def batch_se(v, nb=40):
    """Batch-means standard error of the mean of v (along axis 0)."""
    v = np.asarray(v, float)
    k = v.shape[0] // nb
    bm = v[: k * nb].reshape((nb, k) + v.shape[1:]).mean(axis=1)
    return bm.std(axis=0, ddof=1) / np.sqrt(nb)


def assert_within(est_samples, exact, k=4.0):
    est = est_samples.mean(axis=0)
    se = batch_se(est_samples)
    z = np.abs(est - exact) / se
    assert np.all(z < k), f"max |z| = {z.max():.2f}; est {est}, exact {exact}, se {se}"


# ------------------------------------------------------------ exact answers
@pytest.mark.parametrize("D", [1, 2, 6])
def test_cube_moments(D):
    A, b = cube(D)
    out, cnt, _ = run_chain(geom_from_standard_form(A, b), 20000, seed=D)
    X = out[:, :D]
    assert_within(X, np.full(D, 0.5))
    assert_within((X - 0.5) ** 2, np.full(D, 1 / 12))
    assert cnt["steps"] == 20000 and cnt["capped"] == 0


@pytest.mark.parametrize("k", [2, 3, 5])
def test_simplex_moments(k):
    """Dirichlet(1^k): E x_i = 1/k, E x_i^2 = 2/(k(k+1)), E x_0 x_1 = 1/(k(k+1))."""
    A, b = simplex(k)
    out, _, _ = run_chain(geom_from_standard_form(A, b), 20000, seed=10 + k)
    assert_within(out, np.full(k, 1 / k))
    assert_within(out ** 2, np.full(k, 2 / (k * (k + 1))))
    assert_within(out[:, :1] * out[:, 1:2], np.array([1 / (k * (k + 1))]))


def test_triangle_histogram_chi_square():
    """2D triangle {x in R^3_+, sum x = 1}: (x0, x1) uniform on the half unit square.

    On a 5 x 5 grid the cells are inside (p = 2/25), cut in half by the
    diagonal (p = 1/25) or outside (p = 0).  Samples are thinned by 4
    trajectories (each ~10 bounces), effectively independent; the Pearson
    statistic on the 15 non-empty cells must be below the chi2(14) mean plus
    4 of its standard deviations, and no sample may fall outside.
    """
    A, b = simplex(3)
    n = 6000
    out, _, _ = run_chain(geom_from_standard_form(A, b), n, seed=7, thin=4)
    i = np.minimum((out[:, 0] * 5).astype(int), 4)
    j = np.minimum((out[:, 1] * 5).astype(int), 4)
    counts = np.zeros((5, 5))
    np.add.at(counts, (i, j), 1)
    I, J = np.meshgrid(np.arange(5), np.arange(5), indexing="ij")
    p = np.where(I + J < 4, 2 / 25, np.where(I + J == 4, 1 / 25, 0.0))
    assert counts[p == 0].sum() == 0
    e = n * p[p > 0]
    chi2 = float(((counts[p > 0] - e) ** 2 / e).sum())
    dof = p[p > 0].size - 1
    assert chi2 < dof + 4 * np.sqrt(2 * dof), chi2
    # and the test has power: a chain stuck near the centre fails it
    biased = np.where(I + J == 4, 0.0, p)
    biased = biased / biased.sum()
    eb = n * biased[p > 0]
    chi2_b = float(((e - eb) ** 2 / np.maximum(eb, 1e-300)).sum())
    assert chi2_b > dof + 4 * np.sqrt(2 * dof)


def test_dim0_refused():
    geom = geom_from_standard_form(*cube(1))
    import dataclasses

    g0 = dataclasses.replace(geom, Q=np.zeros((2, 0)))
    with pytest.raises(SamplingError, match="dim"):
        BilliardKernel(g0)


# ------------------------------------------------------------ feasibility
def test_every_iterate_feasible_random_polytope():
    A, b = random_polytope()
    geom = geom_from_standard_form(A, b)
    out, cnt, x = run_chain(geom, 3000, seed=5)
    assert out.min() >= 0.0
    rel = np.abs(out @ A.T - b).max() / np.abs(b).max()
    assert rel < 1e-12
    assert cnt["bounces"] > 10 * cnt["steps"]  # the reflections were exercised
    assert cnt["max_clip"] < 1e-12 and cnt["max_resync"] < 1e-12


def test_feasible_at_corners_of_a_thin_sliver():
    """A very flat simplex-like body: many near-simultaneous hits."""
    D = 8
    A, b = cube(D)
    A = A.copy()
    A[0, :D] = 1.0  # x_0 + ... + x_7 + s_0 = 1, the others x_i + s_i = 1
    geom = geom_from_standard_form(A, b)
    out, cnt, _ = run_chain(geom, 2000, seed=9)
    assert out.min() >= 0.0
    assert np.abs(out @ A.T - b).max() < 1e-12


# ------------------------------------------------------------ continuation
def test_continuation_exact():
    A, b = random_polytope()
    geom = geom_from_standard_form(A, b)
    k = BilliardKernel(geom, tune=False)
    rng1 = np.random.default_rng(42)
    x1 = geom.center.copy()
    o1 = np.empty((300, geom.n_free))
    k.run(x1, 150, 2, rng1, o1[:150])
    k.run(x1, 150, 2, rng1, o1[150:])
    rng2 = np.random.default_rng(42)
    x2 = geom.center.copy()
    o2 = np.empty((300, geom.n_free))
    k.run(x2, 300, 2, rng2, o2)
    assert np.array_equal(o1, o2) and np.array_equal(x1, x2)
    assert rng1.standard_normal() == rng2.standard_normal()


def test_block_size_invariant(monkeypatch):
    A, b = random_polytope()
    geom = geom_from_standard_form(A, b)
    ref, _, _ = run_chain(geom, 200, seed=1)
    monkeypatch.setattr(bmod, "_BLOCK_DOUBLES", 100)  # ~3 trajectories per block
    small, _, _ = run_chain(geom, 200, seed=1)
    assert np.array_equal(ref, small)


# ------------------------------------------------------------ rounding, cap, float32
def test_rounding_keeps_uniform_cube():
    """A linear map changes only the facet normals: cube moments unchanged."""
    D = 4
    A, b = cube(D)
    r = np.random.default_rng(0)
    T = np.eye(D) + 0.3 * r.standard_normal((D, D))
    geom = geom_from_standard_form(A, b, T=T)
    k = BilliardKernel(geom, tune=False)
    assert k.radius < geom.r_cheb * np.linalg.norm(T, 2) + 1e-12
    out, _, _ = run_chain(geom, 8000, seed=3)
    X = out[:, :D]
    assert out.min() >= 0
    assert_within(X, np.full(D, 0.5))
    assert_within((X - 0.5) ** 2, np.full(D, 1 / 12))


def test_capped_trajectories_stay_uniform():
    """A cap of 2 bounces rejects most trajectories (chain stays) yet the
    rejection is symmetric: the cube is still sampled uniformly."""
    D = 3
    A, b = cube(D)
    out, cnt, _ = run_chain(geom_from_standard_form(A, b), 12000, seed=4, max_bounces=2)
    assert cnt["capped"] > 0.2 * cnt["steps"]
    X = out[:, :D]
    assert_within(X, np.full(D, 0.5))
    assert_within((X - 0.5) ** 2, np.full(D, 1 / 12))


def test_float32_projector_agrees():
    """float32 normals: every kept iterate is re-projected in float64 (feasible as with
    float64), and the moments agree with the cube's within their errors."""
    D = 6
    A, b = cube(D)
    out, cnt, _ = run_chain(geom_from_standard_form(A, b), 8000, seed=2, p_dtype="float32")
    X = out[:, :D]
    assert out.min() >= 0
    assert cnt["resyncs"] == cnt["steps"]
    assert np.abs(out @ A.T - b).max() < 1e-12
    assert_within((X - 0.5) ** 2, np.full(D, 1 / 12))


# ------------------------------------------------------------ tuning, params, errors
def test_tuning_and_params_rebuild():
    A, b = random_polytope()
    geom = geom_from_standard_form(A, b)
    k = BilliardKernel(geom)
    x = geom.center.copy()
    rng = np.random.default_rng(0)
    out = np.empty((50, geom.n_free))
    seen = []
    for blk in range(10):
        seen.append(k.m)
        cnt = k.run(x, 50, 1, rng, out)
        k.adapt(cnt, (blk + 1) / 10)
    assert set(seen[:len(TUNE_GRID)]) == set(TUNE_GRID)
    assert k.m in TUNE_GRID and not k._tuning
    m_frozen = k.m
    k.adapt(cnt, 1.0)
    assert k.m == m_frozen
    k2 = BilliardKernel(geom, **k.params)
    xa, xb = x.copy(), x.copy()
    oa, ob = np.empty((40, geom.n_free)), np.empty((40, geom.n_free))
    k.run(xa, 40, 1, np.random.default_rng(9), oa)
    k2.run(xb, 40, 1, np.random.default_rng(9), ob)
    assert np.array_equal(oa, ob)


@pytest.mark.parametrize("opt, val", [("m", -1.0), ("m", "x"), ("route", "gpu"),
                                      ("p_dtype", "float16"), ("direction", "diag"),
                                      ("max_bounces", 0), ("resync_every", -2)])
def test_bad_options_named(opt, val):
    geom = geom_from_standard_form(*cube(2))
    with pytest.raises(SamplingError, match=opt):
        BilliardKernel(geom, **{opt: val})


def test_unknown_option():
    geom = geom_from_standard_form(*cube(2))
    with pytest.raises(TypeError, match="speed"):
        BilliardKernel(geom, speed=2)


def test_bad_shapes_named():
    geom = geom_from_standard_form(*cube(2))
    k = BilliardKernel(geom, tune=False)
    with pytest.raises(SamplingError, match="x must be"):
        k.run(np.zeros(3), 1, 1, np.random.default_rng(0), np.empty((1, 4)))


# ------------------------------------------------------------ through the driver
def test_driver_cube_and_continuation():
    """polytope.sample(..., "billiard") on the 3-cube in standard form:
    L^2 = 2 sum Var = 2 * 6 / 12 = 1 (x and slacks), within 4 reported errors;
    N then N more trajectories equals 2N with the same seed."""
    import warnings

    from polytope.polytope import Polytope
    from polytope.sampling import sample

    A, b = cube(3)
    P = Polytope(A, b)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # short runs may warn about R-hat
        r = sample(P, "billiard", chains=4, n_steps=1500, rng=3)
        # a non-converged run reports an infinite error: require convergence
        assert r.converged and np.isfinite(r.mean_sq_distance_stderr)
        assert abs(r.mean_sq_distance - 1.0) < 4 * r.mean_sq_distance_stderr
        assert r.min_x >= 0 and r.max_eq_residual < 1e-12
        r1 = sample(P, "billiard", chains=2, n_steps=100, rng=5)
        r2 = sample(P, "billiard", state=r1.state, n_steps=100)
        r12 = sample(P, "billiard", chains=2, n_steps=200, rng=5)
    assert np.array_equal(r2.state.x, r12.state.x)


def test_driver_auto_is_billiard_above_dim_50():
    from polytope.polytope import Polytope
    from polytope.sampling import sample

    import warnings

    A, b = cube(51)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = sample(Polytope(A, b), chains=2, n_steps=20, burn_in=20, rng=0)
    assert r.method == "billiard"


def test_short_burn_in_phase_keeps_tuning_on():
    """A phase too short to measure every candidate: default m, tuning stays on."""
    A, b = random_polytope()
    geom = geom_from_standard_form(A, b)
    k = BilliardKernel(geom, m=4.0)
    x = geom.center.copy()
    rng = np.random.default_rng(0)
    out = np.empty((5, geom.n_free))
    for f in (0.3, 0.6, 1.0):
        k.adapt(k.run(x, 5, 1, rng, out), f)
    assert k.m == 4.0 and k.params["tune"] is True and k.params["m"] == 4.0


@pytest.mark.parametrize("rounding", [None, "pilot"])
def test_driver_budget_cuts_burn_in_and_state_continues(rounding):
    """A burn-in cut by the budget leaves a valid chain state: the kernel's
    tuning is closed (m a grid value with tuning off, or the default with
    tuning on), the rounding map travels in the state, and continuing twice
    from that state gives the same chain (continuation contract)."""
    import warnings

    from polytope.polytope import Polytope
    from polytope.sampling import sample

    A, b = cube(60)
    P = Polytope(A, b)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r1 = sample(P, "billiard", chains=2, time_budget=0.3, burn_in=10**7, rounding=rounding, rng=2)
        assert r1.counters["burn_in_stopped_by"] == "time_budget"
        assert r1.counters["burn_in_steps"] < 10**7
        for p in r1.state.kernel_params:
            assert (p["tune"] is False and p["m"] in TUNE_GRID) or (p["tune"] is True and p["m"] == 4.0)
        assert (r1.state.T is None) == (rounding is None)
        ra = sample(P, "billiard", state=r1.state, n_steps=40, keep_samples=True)
        rb = sample(P, "billiard", state=r1.state, n_steps=40, keep_samples=True)
    assert np.array_equal(ra.samples, rb.samples)
    assert ra.min_x >= 0 and ra.max_eq_residual < 1e-12
