"""Uniform samplers: exact answers, continuation, invariants, edge cases.

Statistical tolerances are 4 reported standard errors (two-sided probability
of a false failure ~6e-5 per check for a correct sampler with correct errors).
"""

import warnings

import numpy as np
import pytest
from scipy import stats

from polytope.errors import (
    ConvergenceWarning,
    InfeasiblePolytopeError,
    SamplingError,
    StartPointError,
    UnboundedPolytopeError,
)
from polytope.polytope import Polytope
from polytope.sampling import KERNELS, LabelHistogram, LabelMean, sample
from polytope.sampling import burn_in, main_rounds, starts

METHODS = ("chr", "har", "ball")
Z = 4.0


def cube(d=3):
    """[0, 1]^d in standard form: x_i + s_i = 1 (n = 2d, dim d)."""
    return Polytope(np.hstack([np.eye(d), np.eye(d)]), np.ones(d))


def simplex(k, a=None):
    """{x >= 0 : sum x_i / a_i = 1} (dim k - 1)."""
    a = np.ones(k) if a is None else np.asarray(a, float)
    return Polytope((1.0 / a)[None, :], np.ones(1))


def dirichlet_var(k):
    return (k - 1) / (k * k * (k + 1.0))


def check_invariants(P, res):
    assert res.max_eq_residual < 1e-9
    assert res.min_x > -1e-12
    if res.samples is not None:
        S = res.samples.reshape(-1, P.n)
        r = np.abs(S @ P.A.T - P.b).max()
        assert r < 1e-9 * max(1.0, np.abs(P.b).max())
        assert S.min() > -1e-12


@pytest.mark.parametrize("method", METHODS)
def test_cube_exact_variances(method):
    P = cube(3)
    res = sample(P, method, n_steps=24000, rng=11)
    check_invariants(P, res)
    assert res.converged
    # E|X - X'|^2 = 2 * 6 * (1/12) = 1 (x and slack coordinates)
    assert abs(res.mean_sq_distance - 1.0) <= Z * res.mean_sq_distance_stderr
    assert np.all(np.abs(res.mean - 0.5) <= Z * res.mean_stderr)
    assert res.mean_sq_distance_stderr < 0.02  # an informative error bar


@pytest.mark.parametrize("method", METHODS)
def test_simplex_dirichlet_moments(method):
    k = 4
    P = simplex(k)
    res = sample(P, method, n_steps=20000, rng=5)
    check_invariants(P, res)
    assert res.converged
    assert abs(res.mean_sq_distance - 2 * k * dirichlet_var(k)) <= Z * res.mean_sq_distance_stderr
    assert np.all(np.abs(res.mean - 1.0 / k) <= Z * res.mean_stderr)


@pytest.mark.parametrize("method", METHODS)
def test_elongated_simplex_with_pilot_rounding(method):
    # x_i = a_i y_i with y ~ Dirichlet(1,...,1): Var x_i = a_i^2 Var y
    a = np.array([1.0, 3.0, 10.0, 30.0])
    P = simplex(4, a)
    res = sample(P, method, n_steps=20000, rounding="pilot", rng=2)
    check_invariants(P, res)
    assert res.converged
    exact = 2 * dirichlet_var(4) * np.sum(a**2)
    assert abs(res.mean_sq_distance - exact) <= Z * res.mean_sq_distance_stderr
    assert np.all(np.abs(res.mean - a / 4) <= Z * res.mean_stderr)
    assert res.state.T is not None


@pytest.mark.parametrize("method", METHODS)
def test_triangle_histogram_chisquare(method):
    # x_0 of the uniform triangle {x >= 0, sum x = 1} has density 2 (1 - x)
    P = simplex(3)
    edges = np.linspace(0.0, 1.0, 11)
    h = LabelHistogram(labels=np.array([0, 1, 1]), edges=edges, name="h")
    # thin 20 steps in dim 2 makes kept samples practically independent
    # (checked: bulk ESS close to the sample count), as chisquare assumes
    res = sample(P, method, n_steps=20 * 1000, thin=20, observables=[h], rng=7)
    check_invariants(P, res)
    hr = res.observables["h"]
    n_tot = res.chains * res.n_samples
    assert res.ess > 0.7 * n_tot
    F = 1 - (1 - edges) ** 2
    expected = n_tot * np.diff(F)
    obs = hr.counts[0]
    assert obs.sum() == n_tot
    p = stats.chisquare(obs, expected).pvalue
    assert p > 1e-3


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("rounding", [None, "pilot"])
def test_continuation_is_exact(method, rounding, monkeypatch):
    # small blocks so that re-syncs (and a partial block) happen inside the runs
    monkeypatch.setattr(starts, "MAX_BLOCK_STEPS", 64)
    P = simplex(4, [1.0, 2.0, 3.0, 4.0])
    N = 50 * 3  # 50 kept samples of thin 3: not a multiple of the 21-sample block
    kw = dict(thin=3, burn_in=300, rounding=rounding, keep_samples=True)
    with pytest.warns(ConvergenceWarning):
        r1 = sample(P, method, n_steps=N, rng=3, **kw)
    with pytest.warns(ConvergenceWarning):
        r2 = sample(P, method, n_steps=N, state=r1.state, keep_samples=True)
    with pytest.warns(ConvergenceWarning):
        r3 = sample(P, method, n_steps=2 * N, rng=3, **kw)
    assert r1.state.block_samples == 21
    both = np.concatenate([r1.samples, r2.samples], axis=1)
    assert np.array_equal(both, r3.samples)
    assert np.array_equal(r2.state.x, r3.state.x)
    assert r2.state.rng_states == r3.state.rng_states
    assert r2.state.kernel_params == r3.state.kernel_params
    assert r2.state.kernel_states == r3.state.kernel_states
    for r in (r1, r2, r3):
        check_invariants(P, r)


def test_jobs_2_identical_to_jobs_1():
    P = simplex(4)
    kw = dict(n_steps=3000, keep_samples=True, rng=9, chains=3)
    r1 = sample(P, "chr", jobs=1, **kw)
    r2 = sample(P, "chr", jobs=2, **kw)
    assert np.array_equal(r1.samples, r2.samples)
    assert r1.mean_sq_distance == r2.mean_sq_distance


def test_billiard_jobs_run_as_threads_identical_to_jobs_1(monkeypatch):
    """The billiard's chains run as threads of one process (one projector for all):
    the same samples as one after the other, and no worker process is started."""
    import concurrent.futures as cf

    def no_processes(*a, **k):
        raise AssertionError("a worker process was started")

    P = simplex(4)
    kw = dict(n_steps=400, keep_samples=True, rng=9, chains=3)
    r1 = sample(P, "billiard", jobs=1, **kw)
    monkeypatch.setattr(cf, "ProcessPoolExecutor", no_processes)
    r2 = sample(P, "billiard", jobs=2, **kw)
    assert np.array_equal(r1.samples, r2.samples)
    assert r1.mean_sq_distance == r2.mean_sq_distance
    assert r1.state.kernel_params == r2.state.kernel_params


def test_dim0_single_point():
    P = Polytope(np.array([[1.0, 1.0], [1.0, -1.0]]), np.array([1.0, 0.0]))
    assert P.hull.dim == 0
    res = sample(P, rng=0)
    assert np.allclose(res.mean, [0.5, 0.5])
    assert np.all(res.var == 0) and res.mean_sq_distance == 0.0
    assert res.dim == 0 and res.converged


@pytest.mark.parametrize("method", METHODS)
def test_dim1_segment(method):
    P = Polytope(np.array([[1.0, 1.0]]), np.array([1.0]))
    res = sample(P, method, n_steps=8000, rng=1)
    check_invariants(P, res)
    assert res.dim == 1
    # uniform on [0, 1]: 2 (1/12 + 1/12)
    assert abs(res.mean_sq_distance - 1 / 3) <= Z * res.mean_sq_distance_stderr


def test_implicit_zeros_are_exact():
    # x2 + x3 = 0 forces x2 = x3 = 0: a triangle in R^4
    A = np.array([[1.0, 1.0, 1.0, 0.0], [0.0, 0.0, 1.0, 1.0]])
    P = Polytope(A, np.array([1.0, 0.0]))
    assert P.hull.dim == 1 and not P.hull.free[2]
    h = LabelHistogram(labels=np.array([0, 0, 1, 1]), edges=np.linspace(0, 1, 5), name="h")
    res = sample(P, "chr", n_steps=4000, observables=[h], rng=0)
    check_invariants(P, res)
    assert np.all(res.mean[2:] == 0) and np.all(res.var[2:] == 0)
    hr = res.observables["h"]
    n_tot = res.chains * res.n_samples
    assert hr.counts[1, 0] == 2 * n_tot  # both zeros in the first bin every sample
    assert abs(res.mean_sq_distance - 1 / 3) <= Z * res.mean_sq_distance_stderr


def test_bad_start_point_rejected():
    P = simplex(3)
    with pytest.raises(StartPointError, match=r"min coordinate -1"):
        sample(P, "chr", state=np.array([2.0, -1.0, 0.0]), n_steps=100)
    with pytest.raises(StartPointError, match=r"equality residual"):
        sample(P, "chr", state=np.array([0.5, 0.5, 0.5]), n_steps=100)


def test_good_start_point_accepted():
    P = simplex(3)
    res = sample(P, "chr", state=np.array([0.2, 0.3, 0.5]), n_steps=3000, burn_in=0, rng=1,
                 keep_samples=True)
    check_invariants(P, res)


def test_unbounded_and_empty():
    with pytest.raises(UnboundedPolytopeError):
        sample(Polytope(np.array([[1.0, -1.0]]), np.array([0.0])), n_steps=10)
    with pytest.raises(InfeasiblePolytopeError):
        sample(Polytope(np.array([[1.0, 1.0]]), np.array([-1.0])), n_steps=10)


def test_bad_arguments_named():
    P = simplex(3)
    with pytest.raises(SamplingError, match="method"):
        sample(P, "nope")
    with pytest.raises(SamplingError, match="chains"):
        sample(P, chains=0)
    with pytest.raises(SamplingError, match="time_budget"):
        sample(P, time_budget=-1.0)
    with pytest.raises(SamplingError, match="target"):
        sample(P, target="nope")
    with pytest.raises(SamplingError, match="rounding"):
        sample(P, rounding="nope")


def test_auto_is_chr_in_low_dim():
    P = simplex(3)
    res = sample(P, n_steps=2000, rng=0)
    assert res.method == "chr"


def test_not_converged_warns_and_reports_no_finite_error():
    P = cube(3)
    lm = LabelMean(np.array([0, 0, 0, 1, 1, 1]), name="lm")
    with pytest.warns(ConvergenceWarning, match="not converged"):
        res = sample(P, "chr", n_steps=30, burn_in=30, rng=0, observables=[lm])
    assert not res.converged
    assert res.warnings and "not converged" in res.warnings[-1]
    assert res.mean_sq_distance_stderr == np.inf
    assert np.all(res.mean_stderr[res.var > 0] == np.inf)
    assert np.all(res.observables["lm"].stderr == np.inf)
    assert np.isfinite(res.mean_sq_distance)


def test_default_burn_in_adapts_and_is_reported():
    P = simplex(4)
    res = sample(P, "chr", n_steps=3000, rng=1)
    assert res.counters["burn_in_steps"] >= 200 * 3
    assert res.counters["burn_in_rhat"] < 1.05
    assert res.counters["burn_in_stopped_by"] == "rhat"


def test_target_rel_error_and_time_budget():
    P = simplex(4)
    # no time budget here: under CPU load a budget could end the run first
    res = sample(P, "chr", target_rel_error=0.02, rng=4)
    assert res.stopped_by == "target_rel_error"
    assert res.converged
    assert res.mean_sq_distance_stderr / res.mean_sq_distance <= 0.02
    # a target no short run can reach: the budget must be what stops it (no
    # timed assertion on wall_time, which depends on the machine's load)
    res = sample(P, "har", time_budget=1.0, target_rel_error=1e-9, rng=4)
    assert res.stopped_by == "time_budget"
    assert res.wall_time >= 1.0


def test_time_budget_counts_burn_in():
    """A fixed burn-in far longer than the budget is cut by the budget.

    Without the budget this burn-in (4 x 1e8 CHR steps) would take far
    longer than the budget; with a 1 s budget the call must end within the
    budget plus the measured set-up plus a generous 5 s (a few driver blocks
    on a loaded machine): loose, but it fails if burn-in ignores the budget.
    The structure is asserted exactly: burn-in stopped by the budget, fewer
    steps than planned, a main phase of >= 4 samples.
    """
    P = simplex(30)
    with warnings.catch_warnings():
        # converged or not depends on how far the chains got: either is fine here
        warnings.simplefilter("ignore", ConvergenceWarning)
        res = sample(P, "chr", time_budget=1.0, burn_in=10**8, target_rel_error=1e-12, rng=5)
    c = res.counters
    assert c["burn_in_stopped_by"] == "time_budget"
    assert 0 < c["burn_in_steps"] < c["burn_in_steps_planned"] == 10**8 + 29 - 10**8 % 29
    assert any("cut short by the time budget" in w for w in res.warnings)
    assert res.stopped_by == "time_budget" and res.n_samples >= 4
    assert 0 <= c["setup_time"] < res.wall_time
    assert c["burn_in_time"] < res.wall_time - c["setup_time"]
    assert res.wall_time < 1.0 + c["setup_time"] + 5.0
    check_invariants(P, res)


def test_time_budget_stops_adaptive_burn_in(monkeypatch):
    # chains that never "agree" (threshold 0) and unlimited doublings: only
    # the budget can end the default burn-in
    monkeypatch.setattr(burn_in, "BURN_RHAT", 0.0)
    monkeypatch.setattr(burn_in, "MAX_BURN_DOUBLINGS", 60)
    P = simplex(30)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        res = sample(P, "chr", time_budget=0.5, target_rel_error=1e-12, rng=6)
    c = res.counters
    assert c["burn_in_stopped_by"] == "time_budget"
    assert any("still disagreeing" in w for w in res.warnings)
    assert res.stopped_by == "time_budget" and res.n_samples >= 4
    assert res.wall_time < 0.5 + c["setup_time"] + 5.0


@pytest.mark.parametrize("rounding", [None, "pilot"])
def test_budget_shorter_than_setup_keeps_a_minimal_valid_run(rounding):
    """A budget already spent by the set-up: one burn-in block per chain,
    then exactly the minimal first round of 4 samples; flagged not converged."""
    P = simplex(30)
    with pytest.warns(ConvergenceWarning):
        res = sample(P, "chr", time_budget=1e-6, rounding=rounding, rng=7, keep_samples=True)
    c = res.counters
    assert c["burn_in_stopped_by"] == "time_budget"
    assert 0 < c["burn_in_steps"] < c["burn_in_steps_planned"]
    assert res.n_samples == main_rounds.MIN_FIRST_ROUND
    assert not res.converged and res.mean_sq_distance_stderr == np.inf
    check_invariants(P, res)


def test_burn_in_counters_without_budget():
    P = simplex(4)
    res = sample(P, "chr", n_steps=3000, burn_in=300, rng=1)
    c = res.counters
    assert c["burn_in_stopped_by"] == "burn_in"
    assert c["burn_in_steps"] == c["burn_in_steps_planned"] == 300
    res = sample(P, "chr", n_steps=3000, burn_in=0, rng=1)
    assert res.counters["burn_in_stopped_by"] == "none" and res.counters["burn_in_steps"] == 0


def test_ellipsoid_rounding_runs():
    a = np.array([1.0, 5.0, 25.0])
    P = simplex(3, a)
    res = sample(P, "har", n_steps=12000, rounding="ellipsoid", rng=3)
    check_invariants(P, res)
    exact = 2 * dirichlet_var(3) * np.sum(a**2)
    assert abs(res.mean_sq_distance - exact) <= Z * res.mean_sq_distance_stderr


def test_registered_kernels():
    assert {"chr", "har", "ball"} <= set(KERNELS)


@pytest.mark.parametrize("method", METHODS)
def test_start_on_a_vertex_leaves_it(method):
    # x at exactly +0 on two facets: the chord code must read the sign of q
    # (a wrong side would step outside and break A x = b after clipping)
    P = simplex(3)
    res = sample(P, method, state=np.array([1.0, 0.0, 0.0]), n_steps=6000, rng=2,
                 keep_samples=True)
    check_invariants(P, res)
    assert abs(res.mean_sq_distance - 2 * 3 * dirichlet_var(3)) <= Z * res.mean_sq_distance_stderr


def test_chr_chord_matches_reference():
    from polytope.sampling.kernels.chr import chord

    rng = np.random.default_rng(0)
    x = rng.random(50)
    x[:5] = 0.0
    q = rng.standard_normal(50)
    lo, hi = chord(x, q)
    r = -x / q
    assert lo == np.max(r[q > 0]) and hi == np.min(r[q < 0])


@pytest.mark.parametrize("method", METHODS)
def test_continuation_exact_in_higher_dim(method):
    # D = 29: BLAS products of different shapes differ in the last bits, so
    # this checks the block-aligned direction products of har/ball
    P = simplex(30)
    kw = dict(thin=7, burn_in=70, chains=2)
    with pytest.warns(ConvergenceWarning):
        r1 = sample(P, method, n_steps=7 * 11, rng=8, keep_samples=True, **kw)
    with pytest.warns(ConvergenceWarning):
        r2 = sample(P, method, n_steps=7 * 13, state=r1.state, keep_samples=True)
    with pytest.warns(ConvergenceWarning):
        r3 = sample(P, method, n_steps=7 * 24, rng=8, keep_samples=True, **kw)
    assert np.array_equal(np.concatenate([r1.samples, r2.samples], axis=1), r3.samples)


def test_blocked_directions_chunk_invariant():
    # plain BLAS products Z[a:b] @ W.T differ from Z @ W.T in the last bits on
    # OpenBLAS at this size; the block-aligned products must not
    from polytope.sampling.kernels.base import blocked_directions

    rng = np.random.default_rng(0)
    W = rng.standard_normal((637, 124))
    Zm = rng.standard_normal((700, 124))
    full = blocked_directions(W, Zm, 5)
    for cuts in ([0, 1, 64, 77, 300, 700], [0, 13, 700], [0, 699, 700]):
        parts = np.concatenate([blocked_directions(W, Zm[a:b], 5 + a) for a, b in zip(cuts[:-1], cuts[1:])])
        assert np.array_equal(parts, full)
    assert np.allclose(full, Zm @ W.T, rtol=0, atol=1e-12)
