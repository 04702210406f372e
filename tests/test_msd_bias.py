"""The L^2 estimate of the sampler is free of the O(1/ESS) bias of MCMC variances.

For autocorrelated samples the pooled sample variance has
``E S^2 = N / (N - 1) (sigma^2 - Var(xbar))`` with ``Var(xbar) = sigma^2 / ESS``
(not ``sigma^2 / N``); ``mean_sq_distance`` adds the estimated ``Var(xbar)``
back (:func:`polytope.sampling.observables.unbiased_variance`).  These tests
use data with known ``sigma^2`` and ``Var(xbar)``: i.i.d. AR(1) coordinates
fed to the driver's own moment / batch-means / trace code, and the simplex
(Dirichlet(1, ..., 1) moments) end to end.
"""

import warnings

import numpy as np
import pytest

from polytope.errors import SamplingError
from polytope.polytope import Polytope
from polytope.sampling.chains import Accumulators
from polytope.sampling.estimates import estimates
from polytope.sampling import sample
from polytope.sampling.observables import BatchMeans, Moments, pooled_batch_stderr, unbiased_variance


def ar1_chains(rng, m, n, d, rho):
    """m independent stationary AR(1) chains ``(m, n, d)``, unit variance, i.i.d. coordinates."""
    X = np.empty((m, n, d))
    x = rng.standard_normal((m, d))
    s = np.sqrt(1.0 - rho**2)
    for t in range(n):
        X[:, t] = x
        x = rho * x + s * rng.standard_normal((m, d))
    return X


def var_chain_mean(n, rho):
    """Exact ``Var(xbar)`` of a stationary unit-variance AR(1) chain of length n."""
    k = np.arange(1, n)
    return (1.0 + 2.0 * np.sum((1.0 - k / n) * rho**k)) / n


def fake_chains(X, mean):
    """The driver's own accumulators, fed with the samples X (m, n, d) of m chains."""
    chs = []
    for Xk in X:
        c = Accumulators()
        c.moments = Moments(X.shape[2])
        c.bm = BatchMeans(X.shape[2])
        # fed in blocks, as the driver does
        for blk in np.array_split(Xk, 7):
            c.moments.update(blk)
            c.bm.update(blk)
            c.trace.append(((blk - mean) ** 2).sum(axis=1))
        chs.append(c)
    return chs


def test_ar1_corrected_estimate_is_unbiased_and_old_one_is_not():
    # d = 3000 i.i.d. AR(1) coordinates, rho = 0.95 (integrated autocorrelation
    # time 39), 4 chains of 500: Var(xbar) = 37.5 sigma^2 / N, and the old
    # estimate 2 sum S^2 is low by 2 d (Var(xbar) - sigma^2 / N) ~ 110, about
    # 7.5 of its standard errors (2 sqrt(2 d tau_2 / N) ~ 15, tau_2 = 19.5 the
    # autocorrelation time of x^2).
    m, n, d, rho = 4, 500, 3000, 0.95
    X = ar1_chains(np.random.default_rng(2024), m, n, d, rho)
    chs = fake_chains(X, np.zeros(d))
    mom, msd, se, ess, rh, conv, msd_raw = estimates(chs)
    exact = 2.0 * d
    # the reported first-order error agrees with the exact asymptotic one
    tau2 = (1 + rho**2) / (1 - rho**2)
    se_exact = 2.0 * np.sqrt(2.0 * d * tau2 / (m * n))
    assert se == pytest.approx(se_exact, rel=0.3)
    assert abs(msd - exact) <= 3.0 * se
    assert (exact - msd_raw) > 5.0 * se
    assert msd_raw == pytest.approx(2.0 * mom.var.sum(), rel=1e-12)
    # the correction itself: 2 sum var_of_mean against the exact 2 d Var(xbar)
    _, vom = unbiased_variance([c.moments for c in chs], [c.bm for c in chs])
    exact_corr = 2.0 * d * var_chain_mean(n, rho) / m
    # its noise: m - 1 = 3 dof per coordinate, d coordinates
    assert 2.0 * vom.sum() == pytest.approx(exact_corr, rel=4.0 * np.sqrt(2.0 / (3 * d)))


def test_ar1_unbiased_over_repeats():
    # exact unbiasedness (not only to first order): the mean over 200 repeats
    # of short, strongly correlated chains (rho = 0.9, 100 samples, ESS ~ 6
    # per chain) is within 3 standard errors of the mean of 2 d sigma^2, while
    # the old estimator is low by 2 d (Var(xbar) - 1/N) ~ 4 % (~19 of those
    # standard errors) and a batch-means correction (mean_stderr**2, 100
    # batches of 1 sample here) recovers only 1/N of it.
    m, n, d, rho, R = 4, 100, 50, 0.9, 200
    rng = np.random.default_rng(7)
    new, old, bm = [], [], []
    for _ in range(R):
        X = ar1_chains(rng, m, n, d, rho)
        moms, bms = [], []
        for Xk in X:
            mo, b = Moments(d), BatchMeans(d)
            mo.update(Xk)
            b.update(Xk)
            moms.append(mo)
            bms.append(b)
        v, _ = unbiased_variance(moms, bms)
        pooled = moms[0].merge(moms[1]).merge(moms[2]).merge(moms[3])
        new.append(2 * v.sum())
        old.append(2 * pooled.var.sum())
        bm.append(2 * (pooled.M2 / (m * n) + pooled_batch_stderr(bms) ** 2).sum())
    new, old, bm = map(np.asarray, (new, old, bm))
    exact = 2.0 * d
    sem = new.std(ddof=1) / np.sqrt(R)
    assert abs(new.mean() - exact) <= 3.0 * sem
    # measured: new +2.0, old -17.0, batch means -17.0 standard errors of the mean
    assert exact - old.mean() > 10.0 * sem
    assert exact - bm.mean() > 10.0 * sem


def test_unbiased_variance_identities():
    rng = np.random.default_rng(3)
    X = rng.normal(size=(3, 40, 5)) * np.arange(1, 6) + 2.0
    moms = []
    for Xk in X:
        mo = Moments(5)
        mo.update(Xk)
        moms.append(mo)
    var, vom = unbiased_variance(moms)
    flat = X.reshape(-1, 5)
    N = flat.shape[0]
    # equal chain lengths: S^2 (N-1)/N + s^2(chain means) / m
    expect = flat.var(axis=0, ddof=0) + X.mean(axis=1).var(axis=0, ddof=1) / 3
    np.testing.assert_allclose(var, expect, rtol=1e-12)
    np.testing.assert_allclose(vom, X.mean(axis=1).var(axis=0, ddof=1) / 3, rtol=1e-10)
    # ... = the mean over pairs of samples from different chains of (x - x')^2 / 2
    pair = np.mean([((X[k][:, None] - X[l][None]) ** 2).mean(axis=(0, 1)) / 2
                    for k in range(3) for l in range(3) if k != l], axis=0)
    np.testing.assert_allclose(var, pair, rtol=1e-12)
    # one chain: M2/n + batch-means SE^2; without batch means: ddof=1
    b = BatchMeans(5)
    b.update(X[0])
    v1, vom1 = unbiased_variance(moms[:1], [b])
    np.testing.assert_allclose(v1, X[0].var(axis=0) + pooled_batch_stderr([b]) ** 2, rtol=1e-12)
    np.testing.assert_allclose(unbiased_variance(moms[:1])[0], X[0].var(axis=0, ddof=1), rtol=1e-12)
    # a constant coordinate has variance exactly 0; fewer than 2 samples: nan
    c = Moments(1)
    c.update(np.full((10, 1), 0.25))
    assert unbiased_variance([c, c.merge(Moments(1)), c.merge(Moments(1)), c.merge(Moments(1))])[0][0] == 0.0
    one = Moments(2)
    one.update(np.ones((1, 2)))
    assert np.all(np.isnan(unbiased_variance([one])[0]))
    with pytest.raises(SamplingError, match="at least one chain"):
        unbiased_variance([])


def test_simplex_end_to_end_mean_of_repeats():
    # {x >= 0, sum x = 1} in R^101 (dim 100): x ~ Dirichlet(1, ..., 1),
    # Var x_i = d / ((d + 1)^2 (d + 2)), L^2 = 2 d / ((d + 1)(d + 2)).
    # 40 short CHR runs (thin = 10 steps, a tenth of a sweep, so successive
    # samples are strongly correlated; ESS ~ 420 of 16000 samples).  All runs
    # enter the mean, converged or not (selecting on a diagnostic of the same
    # samples could bias it); its error is the scatter over runs.  Measured:
    # corrected z = +0.1, old (counters["mean_sq_distance_uncorrected"]) z = -1.8.
    d, R = 100, 40
    P = Polytope(np.ones((1, d + 1)), np.ones(1))
    exact = 2.0 * d / ((d + 1) * (d + 2))
    new, old = [], []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # ConvergenceWarning of the shortest runs
        for r in range(R):
            res = sample(P, "chr", n_steps=40000, thin=10, rng=100 + r)
            new.append(res.mean_sq_distance)
            old.append(res.counters["mean_sq_distance_uncorrected"])
            assert res.mean_sq_distance > old[-1]
    new = np.asarray(new)
    sem = new.std(ddof=1) / np.sqrt(R)
    assert abs(new.mean() - exact) <= 3.0 * sem
    # the reported var keeps its meaning: pooled sample variance (ddof=1)
    assert old[-1] == pytest.approx(2.0 * np.sum(res.var), rel=1e-12)


def test_cache_key_of_sampled_ensembles_depends_on_the_estimator_version(monkeypatch):
    # a stored ensemble of the old (biased) estimator must not be reused
    from paper_figs.run import cache

    sample_inputs = {"kind": "sample", "tau": 0.1, "packing": {"kind": "packing", "N": 64}}
    packing_inputs = {"kind": "packing", "N": 64}
    k_s, k_p = cache.task_key(sample_inputs), cache.task_key(packing_inputs)
    monkeypatch.setattr(cache, "SAMPLE_ESTIMATOR", cache.SAMPLE_ESTIMATOR + 1)
    assert cache.task_key(sample_inputs) != k_s
    assert cache.task_key(packing_inputs) == k_p  # packings do not depend on it


def test_pooled_batch_stderr_uses_batches_long_enough():
    # The standard error of the mean (mean_stderr, and every observable's
    # stderr) from batch means: 4 stationary AR(1) chains of 4000 samples,
    # rho = 0.95 (integrated autocorrelation time 39; pooled ESS ~ 410, the
    # regime where the driver stops), d = 2000 i.i.d. coordinates with the
    # exact Var(xbar) known.  With at most 16 batches per chain (length 256)
    # the mean of se^2 / Var(xbar) over coordinates is within a few % of 1
    # (measured 0.969; the expected low bias of batch means of 6.6
    # autocorrelation times is ~3 %, the noise of the mean ratio ~0.4 %);
    # the 64-128 stored batches of 32 gave half of it (measured 0.510).
    m, n, d, rho = 4, 4000, 2000, 0.95
    X = ar1_chains(np.random.default_rng(7), m, n, d, rho)
    bms = []
    for Xk in X:
        b = BatchMeans(d)
        for blk in np.array_split(Xk, 9):
            b.update(blk)
        bms.append(b)
    exact = var_chain_mean(n, rho) / m
    ratio = np.mean(pooled_batch_stderr(bms) ** 2) / exact
    assert 0.93 < ratio < 1.03
    stored = np.mean(pooled_batch_stderr(bms, max_per_chain=10 ** 9) ** 2) / exact
    assert stored < 0.6
