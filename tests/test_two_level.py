"""The two-level (between-packing and sampling) estimator against closed forms, a brute-force
likelihood, and coverage on a synthetic population of known variances."""

import numpy as np
import pytest
from scipy.stats import chi2

from analysis.errors import InvalidInputError
from analysis.two_level import LEVEL, two_level


def test_equal_errors_closed_forms():
    # equal s: REML tau2 = max(0, S^2 - s^2), HKSJ = sd / sqrt(K), Q(tau2) = (K-1) S^2 / (s^2 + tau2)
    x = np.array([10.0, 12.0, 11.0, 13.0, 9.5])
    s = 0.3
    r = two_level(x, np.full(x.size, s))
    S2, K = x.var(ddof=1), x.size
    assert r.tau2 == pytest.approx(S2 - s ** 2, rel=1e-7)
    assert r.mean == pytest.approx(x.mean(), rel=1e-14)
    assert r.mean_stderr_hk == pytest.approx(np.sqrt(S2 / K), rel=1e-12)
    assert r.mean_stderr == pytest.approx(np.sqrt(S2 / K), rel=1e-6)    # the floor is the same here
    q_hi, q_lo = chi2.ppf(0.5 + LEVEL / 2, K - 1), chi2.ppf(0.5 - LEVEL / 2, K - 1)
    assert r.tau2_lo == pytest.approx((K - 1) * S2 / q_hi - s ** 2, rel=1e-7)
    assert r.tau2_hi == pytest.approx((K - 1) * S2 / q_lo - s ** 2, rel=1e-7)


def test_exact_values_give_the_sample_variance_and_its_chi2_interval():
    x = np.array([0.41, 0.44, 0.39, 0.47])
    r = two_level(x)
    S2, K = x.var(ddof=1), x.size
    assert r.tau2 == pytest.approx(S2, rel=1e-14)
    assert r.tau2_lo == pytest.approx((K - 1) * S2 / chi2.ppf(0.5 + LEVEL / 2, K - 1), rel=1e-7)
    assert r.tau2_hi == pytest.approx((K - 1) * S2 / chi2.ppf(0.5 - LEVEL / 2, K - 1), rel=1e-7)
    assert r.mean_stderr == pytest.approx(np.sqrt(S2 / K), rel=1e-12)     # exact: no floor above it


def test_reml_against_brute_force_likelihood():
    rng = np.random.default_rng(3)
    x = 2.0 + rng.normal(0, 0.2, 6) + rng.normal(0, 1, 6) * np.array([0.05, 0.1, 0.3, 0.15, 0.4, 0.08])
    s = np.array([0.05, 0.1, 0.3, 0.15, 0.4, 0.08])
    r = two_level(x, s)

    def ll(t):      # restricted log-likelihood written out independently
        v = s ** 2 + t
        mu = np.sum(x / v) / np.sum(1 / v)
        return -0.5 * (np.sum(np.log(v)) + np.log(np.sum(1 / v)) + np.sum((x - mu) ** 2 / v))

    grid = np.linspace(0, 0.3, 300001)
    best = grid[np.argmax([ll(t) for t in grid[::100]]) * 100]
    fine = grid[max(0, np.searchsorted(grid, best) - 200):np.searchsorted(grid, best) + 200]
    t_star = fine[np.argmax([ll(t) for t in fine])]
    assert r.tau2 == pytest.approx(t_star, abs=2e-6)
    v = s ** 2 + r.tau2
    assert r.mean == pytest.approx(np.sum(x / v) / np.sum(1 / v), rel=1e-12)


def test_no_spread_beyond_noise_gives_tau2_zero_and_a_lower_bound_zero():
    x = np.array([1.0, 1.01, 0.99, 1.0])
    r = two_level(x, np.full(4, 0.5))
    assert r.tau2 == 0.0 and r.tau2_lo == 0.0
    # plain HKSJ is the (small) scatter; the corrected error never falls below the model's own
    assert r.mean_stderr_hk == pytest.approx(x.std(ddof=1) / 2, rel=1e-12)
    assert r.mean_stderr == pytest.approx(0.5 / 2, rel=1e-12)             # 1/sqrt(sum 1/s^2)


def test_one_packing_and_bad_input():
    r = two_level([3.0], [0.1])
    assert r.K == 1 and r.mean == 3.0 and np.isnan(r.mean_stderr) and np.isnan(r.tau2)
    with pytest.raises(InvalidInputError, match="stderrs"):
        two_level([1.0, 2.0], [0.1, -0.1])
    with pytest.raises(InvalidInputError, match="values"):
        two_level([1.0, np.nan])
    with pytest.raises(InvalidInputError, match="level"):
        two_level([1.0, 2.0], level=1.5)
    with pytest.raises(InvalidInputError, match="at least one"):
        two_level([])


@pytest.mark.parametrize("K, ratio", [(3, 3.0), (4, 10.0), (8, 1.0), (4, 0.3)])
def test_coverage_on_a_synthetic_population(K, ratio):
    """Coverage of the one-sigma intervals over 1500 populations with known mu, tau2 and unequal
    s_i. The mean's (HKSJ with the correction) is conservative: never below the nominal 0.6827
    by more than 3.5 binomial errors, and at it (within 3.5) where the packing spread dominates
    (tau >= 3 s); the plain HKSJ interval is at the nominal everywhere; tau2's Q-profile too."""
    from scipy.stats import t as student

    rng = np.random.default_rng(1000 * K + int(10 * ratio))
    R, s, mu = 1500, 0.1, 1.0
    hit = dict(mean=0, hk=0, tau=0)
    for _ in range(R):
        si = s * rng.uniform(0.5, 1.5, K)
        x = mu + rng.normal(0, ratio * s, K) + rng.normal(0, si)
        r = two_level(x, si)
        half_hk = student.ppf(0.5 + LEVEL / 2, K - 1) * r.mean_stderr_hk
        hit["mean"] += r.mean_lo <= mu <= r.mean_hi
        hit["hk"] += abs(r.mean - mu) <= half_hk
        hit["tau"] += r.tau2_lo <= (ratio * s) ** 2 <= r.tau2_hi
    tol = 3.5 * np.sqrt(LEVEL * (1 - LEVEL) / R)
    assert hit["mean"] / R > LEVEL - tol
    if ratio >= 3:
        assert abs(hit["mean"] / R - LEVEL) < tol
    assert abs(hit["hk"] / R - LEVEL) < tol
    assert abs(hit["tau"] / R - LEVEL) < tol
