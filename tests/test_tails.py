"""The tail of P(f): the depth-graded design, the Hansen-Hurwitz estimator, the fit, and the windowed
P(f) of all contacts against the direct histogram of all contacts."""

import numpy as np
import pytest
from scipy import stats

from analysis.errors import FitError, InvalidInputError
from analysis.tails import (design_tail, ensemble_tail, fit_tail, local_exponent, lp_candidates, overlap_check,
                            pps_probabilities, proxy_log_size, proxy_order, tail_depth)


def test_fit_recovers_a_and_c_within_errors():
    rng = np.random.default_rng(4)
    f = np.linspace(1.0, 9.0, 60)
    se = np.full(f.size, 0.3)
    y = 0.7 - 0.45 * f ** 1.8 + rng.normal(0.0, se)
    r = fit_tail(f, y, se, f_fit=2.0).iloc[0]
    assert abs(r["a"] - 1.8) < 5 * r["a_stderr"]
    assert abs(r["c"] - 0.45) < 5 * r["c_stderr"]
    assert r["f_min"] >= 2.0 and r["dof"] == r["n_points"] - 3
    assert 0.3 < r["chi2"] / r["dof"] < 2.0


def test_fit_with_shared_errors_uses_the_covariance():
    # an error common to all points (a shift of ln P) must not bias a or c, and its size enters k only
    f = np.linspace(2.0, 8.0, 30)
    y = 1.0 - 0.5 * f ** 2 + 3.0
    C = 0.01 * np.eye(f.size) + 4.0
    r = fit_tail(f, y, C).iloc[0]
    assert r["a"] == pytest.approx(2.0, abs=1e-6)
    assert r["k_stderr"] > 1.9 and r["a_stderr"] < 0.05


def test_fit_over_the_deep_tail_only():
    f = np.linspace(2.0, 8.0, 30)
    y = -0.5 * f ** 2
    y[f < 4] = -0.2 * f[f < 4] ** 2.6         # another law where P is large
    r = fit_tail(f, y, np.full(30, 0.1), p_max=np.exp(-0.5 * 4.0 ** 2)).iloc[0]
    assert r["a"] == pytest.approx(2.0, abs=1e-6) and r["f_min"] >= 4.0


def test_fit_needs_points():
    with pytest.raises(FitError, match="need >= 4"):
        fit_tail([2.0, 3.0, 4.0], [-1.0, -2.0, -3.0], [0.1, 0.1, 0.1])


def _design(n, bounds, m, pi, draws):
    return dict(n=n, bounds=np.asarray(bounds, float), m=np.asarray(m), pi=np.asarray(pi, float),
                draws=[np.asarray(d) for d in draws])


def test_hansen_hurwitz_by_hand():
    # 3 contacts, one level, 2 draws with pi = (0.5, 0.25, 0.25): contacts 0 and 2 drawn
    e = np.array([0.0, 1.0, 2.0])
    d = _design(3, [0.0, np.inf], [2], [[0.5, 0.25, 0.25]], [[0, 2]])
    zero = np.zeros((2, 2))
    p0, p2 = np.array([0.6, 0.4]), np.array([0.9, 0.1])
    t, C = ensemble_tail(e, d, {0: (p0, zero), 2: (p2, zero)})
    y = np.array([p0 / (3 * 0.5), p2 / (3 * 0.25)])          # the terms p_J / (n pi_J)
    assert t["P"].tolist() == pytest.approx(y.mean(axis=0).tolist())
    var = y.var(axis=0, ddof=1) / 2
    assert t["P_stderr"].tolist() == pytest.approx(np.sqrt(var).tolist())
    cov01 = np.cov(y, rowvar=False, ddof=1)[0, 1] / 2
    assert C[0, 1] == pytest.approx(cov01 / (t["P"][0] * t["P"][1]))
    assert t["P_measured"].tolist() == pytest.approx(((p0 + p2) / 3).tolist())


def test_levels_pool_the_deeper_draws():
    # bin 0 is level 0 (draws of both levels, mixture probabilities, variance stratified by level), bin 1
    # level 1 (its own draws only)
    e = np.array([0.0, 1.0, 2.0])
    pi = np.array([[0.5, 0.5], [0.2, 0.8]])
    d = _design(2, [0.0, 1.0, np.inf], [2, 2], pi, [[0, 1], [1, 1]])
    zero = np.zeros((2, 2))
    p = {0: (np.array([0.6, np.nan]), zero), 1: (np.array([0.8, 0.3]), zero)}
    t, _ = ensemble_tail(e, d, p)
    mix = 0.5 * pi[0] + 0.5 * pi[1]
    y0 = np.array([0.6 / (2 * mix[0]), 0.8 / (2 * mix[1])])       # level 0's terms in bin 0
    y1 = 0.8 / (2 * mix[1])                                      # level 1's (twice contact 1)
    assert t["P"][0] == pytest.approx((y0.sum() + 2 * y1) / 4)
    assert t["P"][1] == pytest.approx(0.3 / (2 * 0.8))
    assert t["between_stderr"][0] == pytest.approx((2 / 4) * np.sqrt(y0.var(ddof=1) / 2))
    assert t["level"].tolist() == [0, 1]
    with pytest.raises(InvalidInputError, match="not among the measured"):
        ensemble_tail(e, d, {0: p[0]})
    with pytest.raises(InvalidInputError, match="disagree"):
        ensemble_tail(e, _design(2, [0.0, 1.0, np.inf], [3, 2], pi, [[0, 1], [1, 1]]), p)


def test_stitching_errors_propagate():
    e = np.array([0.0, 1.0, 2.0])
    cov = np.array([[0.01, 0.01], [0.01, 0.04]])
    d = _design(1, [0.0, np.inf], [2], [[1.0]], [[0, 0]])
    t, C = ensemble_tail(e, d, {0: (np.array([0.8, 0.2]), cov)})
    # both draws are the one contact: no spread; its measurement counts twice with weight 1/2 each
    assert t["lnP_stderr"].tolist() == pytest.approx([0.1, 0.2])
    assert C == pytest.approx(cov)


def _stopped(p, edges, floor, t_stop, start):
    """A density followed as windowed_marginal follows it: from ``start`` (the direct sample's upper
    decile) on, up to ``t_stop`` or until it falls below ``floor``; nan beyond."""
    out = p.copy()
    up = edges[1:]
    out[up > t_stop] = np.nan
    below = np.flatnonzero((up > start) & (p < floor))
    if below.size:
        out[below[0] + 1:] = np.nan
    return out


def test_estimator_unbiased_on_a_synthetic_population():
    """300 Gaussian 'contacts' with a heavy spread of scales, the proxy perturbed, each drawn contact
    followed only as deep as the design says (its level's depth, its floor): over repeated designs the estimate's mean equals the
    known P(f) within its standard error plus the stated bias bound (eta = 1 % of P), and the mean of the
    estimated variance matches the spread of the estimates (the between-contact error is honest)."""
    rng = np.random.default_rng(11)
    n, reps = 300, 150
    m = rng.normal(1.0, 0.15, n).clip(0.3)
    s = 0.3 * np.exp(rng.normal(0.0, 0.35, n))
    edges = np.linspace(0.0, 6.0, 49)
    D = np.diff(stats.norm.cdf(edges[None, :], m[:, None], s[:, None]), axis=1) / np.diff(edges)
    P_true = D.mean(axis=0)
    pm, ps = m * (1 + 0.05 * rng.normal(size=n)), s * (1 + 0.1 * rng.normal(size=n))
    est, var = np.zeros((reps, 48)), np.zeros((reps, 48))
    for r in range(reps):
        d = design_tail(pm, ps, floor=1e-12, levels=((1e-4, 8), (None, 4)), rng=r)
        meas = {int(j): (_stopped(D[j], edges, fl, ts, m[j] + 1.3 * s[j]), np.zeros((48, 48)))
                for j, fl, ts in zip(d["contacts"], d["floor"], d["t_stop"])}
        t, _ = ensemble_tail(edges, d, meas)
        idx = np.searchsorted(0.5 * (edges[1:] + edges[:-1]), t["f"].to_numpy())
        est[r, idx], var[r, idx] = t["P_windowed"], t["P_windowed_stderr"] ** 2
    assert P_true.min() < 1e-7                            # the population's tail is deep
    sem = est.std(axis=0, ddof=1) / np.sqrt(reps)
    bias = 0.01 * P_true                                  # eta P: the bound of the terms not followed
    assert np.all(np.abs(est.mean(axis=0) - P_true) < 5.0 * sem + bias)
    ratio = var.mean(axis=0) / est.var(axis=0, ddof=1)
    # the variance of a sample variance of `reps` heavy-tailed terms: a factor 2 either way is far outside
    assert np.all((ratio > 0.5) & (ratio < 2.0)), ratio.round(2)


def test_design_levels_and_depths():
    rng = np.random.default_rng(3)
    m, s = rng.normal(1.0, 0.1, 50), 0.3 * np.exp(rng.normal(0, 0.3, 50))
    d = design_tail(m, s, floor=1e-20, levels=((1e-6, 6), (1e-12, 3), (None, 3)), rng=1)
    assert d["bounds"][0] == 0 and np.isinf(d["bounds"][-1]) and np.all(np.diff(d["bounds"]) > 0)
    assert d["bounds"][1] == pytest.approx(tail_depth(m, s, 1e-6))
    assert [len(x) for x in d["draws"]] == [6, 3, 3]
    assert np.allclose(d["pi"].sum(axis=1), 1.0) and np.all(d["pi"] >= 0.2 / 50 - 1e-15)
    for j, l, ts, fl in zip(d["contacts"], d["deepest"], d["t_stop"], d["floor"]):
        assert j in d["draws"][l] and all(j not in x for x in d["draws"][l + 1:])
        assert ts == d["bounds"][l + 1]
        mix_l = (d["m"][l:] / d["m"][l:].sum()) @ d["pi"][l:]
        assert fl <= 0.01 * 50 * mix_l[j] * d["p_levels"][l] * (1 + 1e-12)
    assert d["pi_mix"] == pytest.approx((6 * d["pi"][0] + 3 * d["pi"][1] + 3 * d["pi"][2]) / 12)
    # the deepest level favours the contact of the largest proxy share at the floor's depth
    from analysis.tails import proxy_log_size
    assert np.argmax(d["pi"][2]) == np.argmax(proxy_log_size(m, s, tail_depth(m, s, 1e-20)))
    assert pps_probabilities(np.array([0.0, -np.inf]), 0.5).tolist() == [0.75, 0.25]
    with pytest.raises(InvalidInputError, match="m >= 2"):
        design_tail(m, s, floor=1e-20, levels=((1e-6, 1), (None, 3)))
    with pytest.raises(InvalidInputError, match="only the last level"):
        design_tail(m, s, floor=1e-20, levels=((1e-6, 4), (1e-9, 3)))
    with pytest.raises(InvalidInputError, match="decrease"):
        design_tail(m, s, floor=1e-20, levels=((1e-1, 4), (None, 3)))


def test_overlap_check_by_hand():
    import pandas as pd
    t = pd.DataFrame(dict(f=[1.0, 2.0, 3.0], P_windowed=[1.2, 0.5, 0.1], P_windowed_stderr=[0.1, 0.1, 0.1],
                          census=[1.0, 0.5, 0.1], census_stderr=[0.0, 0.1, 0.02]))
    r = overlap_check(t, f_from=1.5)
    assert r["bins"] == 2 and r["chi2"] == pytest.approx(0.0) and r["f_min"] == 2.0


def test_tail_depth_and_its_bad_input():
    m = np.array([1.0, 1.0, 1.0, 1.2, 0.8, 1.0])
    s = np.array([0.4, 0.4, 0.9, 0.5, 0.4, 0.4])
    f = tail_depth(m, s, 1e-20)
    lw = -0.5 * ((f - m) / s) ** 2 - np.log(s * np.sqrt(2 * np.pi))
    assert f > m.max() and np.log(np.mean(np.exp(lw))) == pytest.approx(np.log(1e-20), abs=1e-8)
    with pytest.raises(InvalidInputError, match="sd > 0"):
        tail_depth(m, np.zeros(6), 1e-20)


@pytest.mark.slow
def test_windowed_matches_direct_on_a_force_space():
    """One contact of a small packing: the windowed density equals a direct histogram in the bulk."""
    import yielding
    from polytope import LabelHistogram, sample
    from polytope.sampling.windowed import windowed_marginal

    net = yielding.contact_network(yielding.generate_packing(32, z=5.0, rng=2))
    P = yielding.force_space(net, 0.0)
    j = int(np.argmax(P.hull.x0))
    edges = np.arange(0.0, 12.0, 0.25)
    wm = windowed_marginal(P, np.eye(P.n)[j], floor=1e-6, n_samples=1500, method="billiard", edges=edges, rng=3)
    lab = np.zeros(P.n, np.int64)
    lab[j] = 1
    res = sample(P, "billiard", n_steps=4000, rng=9, observables=(LabelHistogram(lab, edges, name="h", n_labels=2),))
    h = res.observables["h"]
    d, se = h.density[1], h.density_stderr[1]
    ok = (d > 0) & np.isfinite(wm.density) & (h.counts[1] >= 50)
    assert ok.sum() >= 5
    z = (wm.density[ok] - d[ok]) / np.hypot(wm.density[ok] * wm.log_density_stderr[ok], se[ok])
    assert np.max(np.abs(z)) < 5.0
    assert np.nanmin(wm.density) < 1e-5 < d[d > 0].min()   # and it goes far below the direct sample


def _all_contacts_check(N, seed, levels, floor, n_samples=400, census=4000):
    """The windowed P(f) of all contacts of a packing against an independent census, over the overlap."""
    import warnings

    import yielding
    from polytope import sample
    from polytope.errors import ConvergenceWarning
    from polytope.sampling import LabelHistogram
    from polytope.sampling.windowed import windowed_marginal

    net = yielding.contact_network(yielding.generate_packing(N, z=5.0, rng=seed))
    P = yielding.force_space(net, 0.0)
    edges = np.arange(0.0, 9.0, 0.2)
    warnings.simplefilter("ignore", ConvergenceWarning)
    cen = sample(P, "billiard", n_steps=census, rng=seed + 1,
                 observables=(LabelHistogram(np.ones(P.n, np.int64), edges, name="c", n_labels=2),))
    sd = np.sqrt(cen.var)
    live = np.flatnonzero(sd > 0)
    d = design_tail(cen.mean[live], sd[live], floor=floor, levels=levels, rng=seed + 2)
    direct = sample(P, "billiard", n_steps=800, max_keep=800, rng=seed + 3)
    meas = {}
    for j, fl, ts in zip(d["contacts"], d["floor"], d["t_stop"]):
        wm = windowed_marginal(P, np.eye(P.n)[live[j]], floor=float(fl), n_samples=n_samples, window_burn_in=40,
                               t_stop=None if np.isinf(ts) else float(ts), direct=direct, method="billiard",
                               edges=edges, rng=seed + 10 + int(j))
        meas[int(j)] = (wm.density, wm.log_density_cov())
    h = cen.observables["c"]
    t, _ = ensemble_tail(edges, d, meas, census=(h.density[1], h.density_stderr[1]))
    return t, overlap_check(t, f_from=float(d["depth"][0, 0])), d


def test_all_contacts_windowed_matches_census_small():
    """N = 64: where the windowed P(f) of all contacts and the census overlap, they agree within errors
    (chi2 below its 5-sigma quantile, every |z| < 5), and the windowed P(f) reaches far below the census."""
    t, chk, d = _all_contacts_check(64, 5, ((1e-4, 8), (None, 3)), 1e-6, n_samples=200, census=2000)
    assert chk["bins"] >= 5
    assert chk["chi2"] < stats.chi2.ppf(1.0 - 3e-7, chk["bins"])
    assert chk["max_abs_z"] < 5.0
    assert t["P"].min() < 1e-5 and set(t["source"]) == {"direct", "windowed"}


@pytest.mark.slow
def test_all_contacts_windowed_matches_census_N128():
    t, chk, d = _all_contacts_check(128, 7, ((1e-5, 16), (None, 4)), 1e-12)
    assert chk["bins"] >= 5
    assert chk["chi2"] < stats.chi2.ppf(1.0 - 3e-7, chk["bins"])
    assert chk["max_abs_z"] < 5.0
    assert t["P"].min() < 1e-11


# --------------------------------------------------------------------------
# the LP maximum in the proxy, the two fit forms, the local exponent
# --------------------------------------------------------------------------
def test_proxy_is_zero_beyond_the_lp_maximum_by_hand():
    """Three contacts of equal moments whose LP maxima are 2, 3.5 and 9: by hand, the first gets only the
    defensive share where it cannot reach, the deep level's reach share goes to those that reach its deeper
    half, and the truncated proxy's depths lie where the truncated average reaches each level."""
    m, s = np.ones(3), np.full(3, 0.5)
    fm = np.array([2.0, 3.5, 9.0])
    lw = proxy_log_size(m, s, 3.0, fm)
    assert lw[0] == -np.inf and lw[1] == lw[2] == pytest.approx(stats.norm.logpdf(3.0, 1.0, 0.5))
    d = design_tail(m, s, floor=1e-12, levels=((1e-4, 2), (None, 2)), f_max=fm, reach=0.3, defensive=0.2, rng=0)
    a1, b1 = d["depth"][1]
    # depth of 1e-4: the truncated average (1/3) sum_j N(f; 1, 0.5) 1[f < f_max_j]
    avg = lambda f: np.mean(np.exp(proxy_log_size(m, s, f, fm)))      # noqa: E731
    assert avg(d["depth"][0, 1]) == pytest.approx(1e-4, rel=1e-6)
    assert a1 > 2.0                                      # contact 0 cannot reach level 1
    assert d["pi"][1][0] == pytest.approx(0.2 / 3)       # the defensive share alone
    if 3.5 > 0.5 * (a1 + b1):                            # both reach the deeper half: equal shares
        assert d["pi"][1][1] == pytest.approx(d["pi"][1][2])
    else:                                                # only contact 2 gets the reach share
        assert d["pi"][1][2] >= 0.3 + 0.2 / 3
    assert d["f_max"].tolist() == fm.tolist()
    with pytest.raises(InvalidInputError, match="f_max"):
        design_tail(m, s, floor=1e-12, f_max=[1.0, np.nan, 2.0])
    with pytest.raises(InvalidInputError, match="reach"):
        design_tail(m, s, floor=1e-12, reach=0.9)


def test_estimator_unbiased_with_lp_maxima():
    """Truncated Gaussian 'contacts' (each density zero beyond its own maximum, a spread of maxima) drawn by
    the design with the maxima: the estimate's mean over designs equals the known P(f) within 5 standard
    errors plus the eta bound, down to P ~ 1e-10 (the maxima move draws, never the expectation)."""
    rng = np.random.default_rng(5)
    n, reps = 200, 150
    m = rng.normal(1.0, 0.15, n).clip(0.3)
    s = 0.3 * np.exp(rng.normal(0.0, 0.35, n))
    fm = m + s * rng.uniform(2.0, 7.0, n)
    edges = np.linspace(0.0, 6.0, 49)
    cdf = stats.norm.cdf(np.minimum(edges[None, :], fm[:, None]), m[:, None], s[:, None])
    D = np.diff(cdf, axis=1) / np.diff(edges) / stats.norm.cdf(fm, m, s)[:, None]
    P_true = D.mean(axis=0)
    est = np.zeros((reps, 48))
    for r in range(reps):
        d = design_tail(m * (1 + 0.05 * rng.normal(size=n)), s * (1 + 0.1 * rng.normal(size=n)), floor=1e-12,
                        levels=((1e-4, 8), (None, 4)), f_max=fm, rng=r)
        meas = {int(j): (_stopped(D[j], edges, fl, ts, m[j] + 1.3 * s[j]), np.zeros((48, 48)))
                for j, fl, ts in zip(d["contacts"], d["floor"], d["t_stop"])}
        t, _ = ensemble_tail(edges, d, meas)
        idx = np.searchsorted(0.5 * (edges[1:] + edges[:-1]), t["f"].to_numpy())
        est[r, idx] = t["P_windowed"]
    live = P_true > 0
    assert P_true[live].min() < 1e-9
    sem = est.std(axis=0, ddof=1) / np.sqrt(reps)
    assert np.all(np.abs(est.mean(axis=0) - P_true)[live] < 5.0 * sem[live] + 0.01 * P_true[live])
    assert np.all(est[:, ~live] == 0)                    # nothing beyond the largest maximum


def test_lp_candidates_top_and_random():
    m, s = np.ones(10), np.linspace(0.1, 1.0, 10)
    c = lp_candidates(m, s, floor=1e-10, k_top=3, k_random=2, rng=1)
    assert c.size == 5 and {7, 8, 9} <= set(c.tolist()) and np.all(np.diff(c) > 0)
    assert proxy_order(m, s, floor=1e-10)[:3].tolist() == [9, 8, 7]
    assert lp_candidates(m, s, floor=1e-10, k_top=8, k_random=8).size == 10
    with pytest.raises(InvalidInputError, match=">= 0"):
        lp_candidates(m, s, floor=1e-10, k_top=-1, k_random=0)


def test_shifted_gaussian_fit_recovers_its_parameters():
    rng = np.random.default_rng(8)
    f = np.linspace(2.0, 9.0, 50)
    se = np.full(f.size, 0.2)
    y = 1.2 - 0.7 * (f - 0.6) ** 2 + rng.normal(0.0, se)
    r = fit_tail(f, y, se, form="shifted_gaussian").iloc[0]
    assert r["form"] == "shifted_gaussian" and r["a"] == 2.0
    for k, v in (("c", 0.7), ("f0", 0.6), ("k", 1.2)):
        assert abs(r[k] - v) < 5 * r[f"{k}_stderr"]
    assert stats.chi2.ppf(3e-7, r["dof"]) < r["chi2"] < stats.chi2.ppf(1 - 3e-7, r["dof"])
    # the stretched form over the same shifted Gaussian has a > 2 (a shift reads as a steeper exponent)
    q = fit_tail(f, y, se).iloc[0]
    assert q["a"] > 2.0 + 5 * q["a_stderr"]
    with pytest.raises(InvalidInputError, match="form"):
        fit_tail(f, y, se, form="gauss")


def test_local_exponent_errors_match_the_spread():
    """ln P = k - c f^a with correlated noise of known covariance: over repeated draws the local exponents'
    mean is a (1 - k / ln P) within 5 standard errors of the mean, and the spread of each window's estimate
    equals its propagated standard error (ratio within 1 +- 5 sigma of a sample sd over the repeats)."""
    rng = np.random.default_rng(2)
    f = np.linspace(2.0, 7.0, 26)
    k, c, a = 0.5, 0.8, 2.3
    y0 = k - c * f ** a
    idx = np.arange(f.size)
    C = 0.05 ** 2 * (0.5 ** np.abs(idx[:, None] - idx[None, :]))         # neighbouring bins correlated
    Lc = np.linalg.cholesky(C)
    reps = 200
    T = [local_exponent(f, y0 + Lc @ rng.normal(size=f.size), C, window=7) for _ in range(reps)]
    A = np.array([t["a"].to_numpy() for t in T])
    A_free = np.array([t["a_free"].to_numpy() for t in T])
    t0 = local_exponent(f, y0, C, window=7)
    lnP_c = np.array([y0[i:i + 7].mean() for i in range(f.size - 6)])
    # independent bins: the weighted straight line of ln(-ln P) on ln f, weights |ln P| / sigma
    td = local_exponent(f, y0, np.full(f.size, 0.05), window=7)
    expect = [np.polyfit(np.log(f[i:i + 7]), np.log(-y0[i:i + 7]), 1, w=-y0[i:i + 7] / 0.05)[0]
              for i in range(f.size - 6)]
    assert td["a"].to_numpy() == pytest.approx(expect, rel=1e-9)
    assert np.all(np.abs(t0["a"] - a * (1 - k / lnP_c)) < 0.02)               # a (1 - k / ln P)
    sd = A.std(axis=0, ddof=1)
    assert np.all(np.abs(A.mean(axis=0) - t0["a"]) < 5 * sd / np.sqrt(reps))
    # the normalisation-free exponent: a itself (to the windows' discretisation) whatever k
    free = t0["a_free"].dropna()
    assert len(free) >= 10 and np.all(np.abs(free - a) < 0.02) and np.all(t0["a_free_stderr"].dropna() > 0)
    ok = np.isfinite(t0["a_free"].to_numpy())
    ratio_free = A_free[:, ok].std(axis=0, ddof=1) / t0["a_free_stderr"].to_numpy()[ok]
    assert np.all(np.abs(ratio_free - 1) < 5 / np.sqrt(2 * (reps - 1))), ratio_free.round(3)
    ratio = sd / t0["a_stderr"].to_numpy()
    assert np.all(np.abs(ratio - 1) < 5 / np.sqrt(2 * (reps - 1))), ratio.round(3)
    with pytest.raises(InvalidInputError, match="window"):
        local_exponent(f, y0, C, window=2)
    with pytest.raises(FitError, match="one window"):
        local_exponent(f[:5], y0[:5], C[:5, :5], window=7)


def _deep_census(N, seed, levels, floor, n_samples=100):
    """The design's P(f) of all contacts (LP maxima in the proxy) against windows on every contact down to
    its negligible density (the full census of the deep tail), with independent windows and direct samples."""
    import warnings

    import yielding
    from polytope import sample
    from polytope.errors import ConvergenceWarning
    from polytope.sampling.windowed import windowed_marginal

    net = yielding.contact_network(yielding.generate_packing(N, z=5.0, rng=seed))
    P = yielding.force_space(net, 0.0)
    edges = np.arange(0.0, 9.0, 0.2)
    warnings.simplefilter("ignore", ConvergenceWarning)
    cen = sample(P, "billiard", n_steps=2000, rng=seed + 1)
    sd = np.sqrt(cen.var)
    live = np.flatnonzero(sd > 0)
    n = live.size
    f_max = P.facet_bounds(indices=live).hi[live]
    d = design_tail(cen.mean[live], sd[live], floor=floor, levels=levels, f_max=f_max, rng=seed + 2)

    def windows(j, fl, ts, direct, r):
        wm = windowed_marginal(P, np.eye(P.n)[live[j]], floor=float(fl), n_samples=n_samples, window_burn_in=40,
                               t_stop=None if np.isinf(ts) else float(ts), direct=direct, method="billiard",
                               edges=edges, rng=r)
        return np.nan_to_num(wm.density, nan=0.0), np.nan_to_num(wm.log_density_cov(), nan=0.0)

    direct = sample(P, "billiard", n_steps=800, max_keep=800, rng=seed + 3)
    # every contact followed until its term (1/n) p_j is below eta = 1 % of the floor
    every = [windows(j, 0.01 * n * floor, np.inf, direct, seed + 100 + j) for j in range(n)]
    dens = np.array([p for p, _ in every])
    Pc = dens.mean(axis=0)
    Cc = sum(np.outer(p, p) * c for p, c in every) / n ** 2
    direct2 = sample(P, "billiard", n_steps=800, max_keep=800, rng=seed + 4)
    meas = {int(j): windows(j, fl, ts, direct2, seed + 5000 + int(j))
            for j, fl, ts in zip(d["contacts"], d["floor"], d["t_stop"])}
    t, lnC = ensemble_tail(edges, d, meas, floor=floor)
    return t, lnC, Pc, Cc, dens, d, f_max, edges


@pytest.mark.slow
def test_design_matches_the_full_census_of_the_deep_tail_N64():
    """N = 64 to 1e-30: the design's estimate (LP maxima in the proxy, 8 + 4 + 3 draws) against windows on
    every one of the packing's contacts (P = (1/n) sum_j p_j with no sampling of contacts, its error the
    stitching of each), over every bin from the first level's depth to the floor: the full-covariance chi2 of
    ln P_design - ln P_census below its 5-sigma quantile, every |z| < 5, the compared bins reach below 1e-25
    (the cutoff f_max = 6.9 ends the tail within a few bins of that), and no bin where the census is above 10x
    the floor lacks a design estimate."""
    floor = 1e-30
    t, lnC, Pc, Cc, dens, d, f_max, edges = _deep_census(64, 5, ((1e-5, 8), (1e-14, 4), (None, 3)), floor)
    centres = 0.5 * (edges[1:] + edges[:-1])
    idx = np.searchsorted(centres, t["f"].to_numpy())
    ok = (t["f"].to_numpy() >= d["depth"][0, 0]) & (Pc[idx] >= floor) & (t["P_windowed"].to_numpy() > 0)
    i, k = idx[ok], np.flatnonzero(ok)
    r = np.log(t["P_windowed"].to_numpy()[k]) - np.log(Pc[i])
    C = lnC[np.ix_(k, k)] + Cc[np.ix_(i, i)] / np.outer(Pc[i], Pc[i])
    chi2 = float(r @ np.linalg.solve(C, r))
    z = r / np.sqrt(np.diag(C))
    deep = i[-1]
    carriers = np.argsort(-dens[:, deep])[:3]
    print(f"\nbins {k.size} (f = {centres[i[0]]:.2f}-{centres[deep]:.2f}), chi2 {chi2:.1f}, max |z| "
          f"{np.abs(z).max():.2f}, mean z {z.mean():+.2f}; deepest census P {Pc[deep]:.3g}; its carriers "
          f"{carriers.tolist()} (shares {(dens[carriers, deep] / dens[:, deep].sum()).round(3).tolist()}, f_max "
          f"{f_max[carriers].round(3).tolist()}), drawn: {sorted(set(carriers) & set(d['contacts'].tolist()))}; "
          f"design contacts {d['contacts'].tolist()}")
    # no miss: every bin of the first level's depth on where the census is above 10x the floor has a design
    # estimate (the estimate of a bin that no measured contact reaches is 0, and its row is dropped)
    need = np.flatnonzero((centres >= d["depth"][0, 0]) & (Pc >= 10 * floor))
    have = set(idx[t["P_windowed"].to_numpy() > 0].tolist())
    print(f"census bins >= 10 x floor: f up to {centres[need[-1]]:.2f} (P {Pc[need[-1]]:.3g}); without a design "
          f"estimate: {[round(float(centres[b]), 2) for b in need if b not in have]}")
    assert set(need.tolist()) <= have
    assert k.size >= 15 and Pc[deep] < 1e-25          # the comparison covers the deep tail
    assert chi2 < stats.chi2.ppf(1.0 - 3e-7, k.size)
    assert np.max(np.abs(z)) < 5.0
