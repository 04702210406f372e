"""ESS, R-hat and batch means against analytic answers.

AR(1) ``x_t = rho x_{t-1} + sqrt(1 - rho^2) e_t`` has unit variance and
integrated autocorrelation time ``(1 + rho) / (1 - rho)``, so the ESS of its
mean is ``n (1 - rho) / (1 + rho)`` and ``Var(mean) = (1 + rho) / ((1 - rho) n)``.
"""

import numpy as np
import pytest

from polytope.sampling import diagnostics as dg
from polytope.sampling.observables import BatchMeans, pooled_batch_stderr


def ar1(chains, n, rho, rng):
    rng = np.random.default_rng(rng)
    e = rng.standard_normal((chains, n))
    x = np.empty((chains, n))
    x[:, 0] = e[:, 0]  # stationary start
    s = np.sqrt(1 - rho**2)
    for t in range(1, n):
        x[:, t] = rho * x[:, t - 1] + s * e[:, t]
    return x


@pytest.mark.parametrize("rho", [0.0, 0.5, 0.9])
def test_ess_ar1(rho):
    chains, n = 4, 25000
    x = ar1(chains, n, rho, rng=1)
    exact = chains * n * (1 - rho) / (1 + rho)
    # relative sd of the tau estimate ~ sqrt(2 (2M + 1) / N) with a window M of a
    # few tau: ~2 % at rho = 0.5, ~5 % at 0.9; 15 % is > 3 sd in every case
    assert dg.ess_mean(x) == pytest.approx(exact, rel=0.15)
    assert dg.ess_bulk(x) == pytest.approx(exact, rel=0.15)


def test_ess_iid_and_antithetic_cap():
    rng = np.random.default_rng(0)
    x = rng.standard_normal((4, 5000))
    assert dg.ess_bulk(x) == pytest.approx(20000, rel=0.1)
    # antithetic chain: ESS > N is allowed but capped at N log10 N
    a = np.tile([1.0, -1.0], (2, 500)) + 1e-3 * rng.standard_normal((2, 1000))
    assert dg.ess_mean(a) <= 2000 * np.log10(2000) * (1 + 1e-12)


def test_rhat_iid_close_to_one():
    rng = np.random.default_rng(2)
    x = rng.standard_normal((4, 2000))
    r = dg.rhat(x)
    # sd of split R-hat - 1 for iid draws is ~ 1/(n sqrt(m)) scale; 1.01 is far
    assert 0.995 < r < 1.01


def test_rhat_detects_disagreeing_chains():
    rng = np.random.default_rng(3)
    x = rng.standard_normal((4, 2000))
    x[0] += 0.5
    assert dg.rhat(x) > 1.02
    # a chain with a different scale only: caught by the folded R-hat
    y = rng.standard_normal((4, 2000))
    y[0] *= 3.0
    assert dg.rhat(y) > 1.05
    # non-stationary (drifting) chains: caught by splitting
    z = rng.standard_normal((4, 2000)) + np.linspace(0, 2, 2000)
    assert dg.rhat(z) > 1.05


def test_mcse_and_batch_means_ar1():
    rho, chains, n = 0.8, 4, 2**15
    x = ar1(chains, n, rho, rng=5)
    exact = np.sqrt((1 + rho) / ((1 - rho) * chains * n))
    assert dg.mcse_mean(x) == pytest.approx(exact, rel=0.15)
    bms = []
    for c in x:
        b = BatchMeans(1)
        for blk in np.array_split(c, 37):  # odd block sizes: streaming
            b.update(blk[:, None])
        bms.append(b)
    assert all(b.size == bms[0].size for b in bms)
    # 4 x (64..128) batches: relative sd of the sd estimate ~ 1/sqrt(2 * 256) ~ 4.5 %
    se = pooled_batch_stderr(bms)[0]
    assert se == pytest.approx(exact, rel=0.2)


def test_autocovariance_matches_direct():
    rng = np.random.default_rng(1)
    x = rng.standard_normal(100)
    ac = dg.autocovariance(x)[0]
    c = x - x.mean()
    for k in (0, 1, 7, 50):
        assert ac[k] == pytest.approx(np.dot(c[: 100 - k], c[k:]) / 100)


def test_rank_normalize_and_split():
    a = np.arange(12.0).reshape(2, 6)
    s = dg.split_chains(a)
    assert s.shape == (4, 3)
    z = dg.rank_normalize(a)
    assert np.all(np.diff(z.ravel()) > 0) and abs(z.mean()) < 1e-12


def test_bad_shapes():
    with pytest.raises(ValueError, match="shape"):
        dg.ess(np.zeros((2, 2, 2)))
    with pytest.raises(ValueError, match="method"):
        dg.ess(np.zeros((2, 10)), method="nope")
