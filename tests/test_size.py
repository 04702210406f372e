"""Known-answer tests of analysis.force_space_size, analysis.ellipse and analysis.convergence."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from analysis import (FitError, InvalidInputError, convergence_table, default_taus, ellipse_L,
                      fit_ellipse, fit_sqrt_law, pool_chunks, size_from_l2, size_row, size_sweep)


def fake(L2, se, **kw):
    return SimpleNamespace(mean_sq_distance=L2, mean_sq_distance_stderr=se, ess=1000.0, rhat=1.0,
                           converged=True, n_steps=100, n_samples=100, chains=4, dim=10,
                           method="chr", cpu_time=1.0, wall_time=1.0, **kw)


# ---------------------------------------------------------------------------
# L = sqrt(L^2) and the delta method
# ---------------------------------------------------------------------------

def test_size_from_l2_values_and_exact_zero():
    L, se = size_from_l2([4.0, 0.0, 0.0], [0.4, 0.0, 0.1])
    np.testing.assert_allclose(L, [2.0, 0.0, 0.0])
    assert se[0] == pytest.approx(0.1)
    assert se[1] == 0.0
    assert np.isnan(se[2])


def test_delta_method_matches_monte_carlo():
    """sd of sqrt(X), X ~ N(mu, s^2), s/mu = 2 %: delta method to first order."""
    rng = np.random.default_rng(11)
    mu, s = 50.0, 1.0
    x = rng.normal(mu, s, 400_000)
    sd_mc = np.sqrt(x).std(ddof=1)
    _, se = size_from_l2(mu, s)
    # MC error of a sd from 4e5 draws: 0.11 %; second-order term (s/mu)^2/8 ~ 5e-5
    assert se[0] == pytest.approx(sd_mc, rel=5e-3)


def test_size_row_and_bad_input():
    df = size_row(fake(9.0, 0.6), 0.1, params=dict(N=64, z=5.0, seed=1))
    assert df["L"].item() == pytest.approx(3.0)
    assert df["L_stderr"].item() == pytest.approx(0.1)
    assert df["L_rel_error"].item() == pytest.approx(0.1 / 3)
    assert {"N", "z", "seed", "tau", "L", "L_stderr"} <= set(df.columns)
    with pytest.raises(InvalidInputError, match="L2 must be >= 0"):
        size_row(fake(-1.0, 0.1), 0.1)
    with pytest.raises(InvalidInputError, match="tau must be finite"):
        size_row(fake(1.0, 0.1), np.nan)
    with pytest.raises(InvalidInputError, match="mean_sq_distance"):
        size_row(SimpleNamespace(), 0.0)


def test_size_sweep_adds_no_end_point_and_refuses_beyond():
    items = [(0.0, fake(16.0, 0.2)), (0.2, fake(9.0, 0.2))]
    df = size_sweep(items, tau_m=0.4, params=dict(z=5.0))
    assert df["tau"].tolist() == [0.0, 0.2]          # L(tau_m) is measured, never assumed
    df = size_sweep(items + [(0.4, None)], tau_m=0.4, params=dict(z=5.0))
    last = df.iloc[-1]                                  # None: the caller's single network
    assert df["tau"].tolist() == [0.0, 0.2, 0.4]
    assert last["exact"] and last["L"] == 0.0 and last["L_stderr"] == 0.0
    with pytest.raises(InvalidInputError, match="exceeds tau_m"):
        size_sweep(items + [(0.5, fake(1.0, 0.1))], tau_m=0.4)
    np.testing.assert_allclose(default_taus(0.4, 8), 0.05 * np.arange(8))


# ---------------------------------------------------------------------------
# ellipse fit
# ---------------------------------------------------------------------------

def test_ellipse_exact_recovered():
    L_m, tau_m = 30.0, 0.4
    tau = default_taus(tau_m, 8)
    L2 = ellipse_L(tau, L_m, tau_m) ** 2
    fit = fit_ellipse(tau, L2, np.full_like(L2, 1.0), tau_m_exact=tau_m)
    assert fit.L_m == pytest.approx(L_m, rel=1e-12)
    assert fit.tau_m == pytest.approx(tau_m, rel=1e-12)
    assert fit.chi2 == pytest.approx(0.0, abs=1e-16)
    t = fit.table(params=dict(z=5.0, N=1024))
    assert t["tau_m_diff"].item() == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(fit.residuals["residual"], 0.0, atol=1e-10)


def test_ellipse_from_sweep_table_ignores_exact_point():
    L_m, tau_m = 10.0, 0.3
    taus = default_taus(tau_m, 6)
    items = [(t, fake(float(ellipse_L(t, L_m, tau_m)) ** 2 * 1.0, 0.5)) for t in taus]
    # the exact LP tau_m is a little different from the ellipse's
    df = size_sweep(items + [(0.31, None)], tau_m=0.31)
    fit = fit_ellipse(df)
    assert fit.tau_m_exact == pytest.approx(0.31)
    assert fit.tau_m == pytest.approx(tau_m, rel=1e-12)          # not pinned to 0.31
    assert int(fit.residuals["used"].sum()) == 6
    assert fit.table()["tau_m_diff"].item() == pytest.approx(tau_m - 0.31)


def test_ellipse_pulls_are_standard_normal():
    """Noise with known sd on L^2: pulls of L_m and tau_m ~ N(0, 1) over seeds."""
    L_m, tau_m, n_seeds = 20.0, 0.5, 300
    tau = default_taus(tau_m, 8)
    L2 = ellipse_L(tau, L_m, tau_m) ** 2
    sig = 0.01 * L2 + 2.0                       # ~1-2 % relative, finite at the end
    pl, pt, chi = [], [], []
    for seed in range(n_seeds):
        rng = np.random.default_rng(seed)
        fit = fit_ellipse(tau, L2 + rng.normal(0, sig), sig)
        pl.append((fit.L_m - L_m) / fit.L_m_stderr)
        pt.append((fit.tau_m - tau_m) / fit.tau_m_stderr)
        chi.append(fit.chi2_dof)
    for p in (np.asarray(pl), np.asarray(pt)):
        assert abs(p.mean()) < 4 / np.sqrt(n_seeds)
        assert abs(p.std(ddof=1) - 1) < 4 * np.sqrt(1 / (2 * n_seeds))
    # chi2/dof with dof = 6: mean 1, sd sqrt(2/6/300)
    assert abs(np.mean(chi) - 1) < 4 * np.sqrt(2 / 6 / n_seeds)


def test_ellipse_bad_input():
    with pytest.raises(FitError, match="distinct"):
        fit_ellipse([0.1, 0.1], [1.0, 1.0], [0.1, 0.1])
    with pytest.raises(FitError, match="no ellipse"):
        fit_ellipse([0.0, 0.1, 0.2], [1.0, 2.0, 3.0], [0.1, 0.1, 0.1])
    with pytest.raises(InvalidInputError, match="lacks column"):
        fit_ellipse(pd.DataFrame({"tau": [0.0]}))


# ---------------------------------------------------------------------------
# convergence
# ---------------------------------------------------------------------------

def _chunk(X, t):
    """SampleResult-like summary of samples X (m, n) of one chunk."""
    var = X.var(axis=0, ddof=1)
    L2 = 2 * var.sum()
    return SimpleNamespace(chains=1, n_samples=X.shape[0], mean=X.mean(axis=0), var=var,
                           mean_sq_distance=L2, mean_sq_distance_stderr=L2 / np.sqrt(X.shape[0]),
                           cpu_time=t, wall_time=t, ess=X.shape[0], rhat=1.0)


def test_pool_chunks_equals_one_long_run():
    rng = np.random.default_rng(12)
    X = rng.normal(size=(3000, 7)) * np.arange(1, 8)
    chunks = [_chunk(X[:1000], 1.0), _chunk(X[1000:1500], 0.5), _chunk(X[1500:], 1.5)]
    L2, se, m = pool_chunks(chunks)
    assert m == 3000
    # pool_chunks adds back each chunk's own estimate of the variance of the
    # mean (here i.i.d.: var_i / m_i), where one long run would use var / M:
    # they differ by O(spread of the chunk variances / M), ~1e-5 here
    assert L2 == pytest.approx(2 * X.var(axis=0, ddof=1).sum(), rel=1e-4)
    expect_se = np.sqrt(sum((c.n_samples * c.mean_sq_distance_stderr) ** 2 for c in chunks)) / 3000
    assert se == pytest.approx(expect_se)


def test_convergence_table_and_sqrt_law():
    rng = np.random.default_rng(13)
    X = rng.normal(size=(16 * 500, 5))
    chunks = [_chunk(X[i * 500:(i + 1) * 500], 2.0) for i in range(16)]
    tab = convergence_table(chunks, params=dict(N=64))
    np.testing.assert_allclose(tab["t"], 2.0 * np.arange(1, 17))
    # equal chunks, each with relative error 1/sqrt(500): pooled error falls as 1/sqrt(k)
    fit = fit_sqrt_law(tab)
    assert fit["alpha"].item() == pytest.approx(0.5, abs=0.05)
    with pytest.raises(InvalidInputError, match="must increase"):
        convergence_table([chunks[0], chunks[1]], continued=False)


# ---------------------------------------------------------------------------
# plotting helpers (smoke) and the no-pyplot-at-import rule
# ---------------------------------------------------------------------------

def test_import_does_not_load_pyplot():
    import subprocess
    import sys
    code = "import sys, analysis, analysis.plotting; print('matplotlib.pyplot' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_plot_helpers_return_axes():
    from matplotlib.axes import Axes

    from analysis import plotting
    taus = default_taus(0.4, 4)
    df = size_sweep([(t, fake(float(ellipse_L(t, 5.0, 0.4)) ** 2, 0.1)) for t in taus] + [(0.4, None)],
                    tau_m=0.4)
    fit = fit_ellipse(df)
    assert isinstance(plotting.plot_size(df, fit=fit), Axes)
    conv = pd.DataFrame(dict(t=[1.0, 2.0, 4.0], rel_error=[0.1, 0.07, 0.05]))
    assert isinstance(plotting.plot_convergence(conv, fit=pd.DataFrame(dict(c_half=[0.1]))), Axes)


def test_unknown_sampler_error_is_propagated_not_hidden():
    L, se = size_from_l2([4.0, 4.0], [np.nan, np.inf])
    assert np.isnan(se[0]) and np.isinf(se[1])
    with pytest.raises(InvalidInputError, match="L2_stderr must be >= 0"):
        size_from_l2(4.0, -1.0)


def test_ellipse_leaves_out_unconverged_points_with_a_warning():
    from analysis import AnalysisWarning
    tau = default_taus(0.4, 6)
    L2 = ellipse_L(tau, 10.0, 0.4) ** 2
    s = np.full_like(L2, 0.5)
    s[2] = np.inf                               # a run that did not converge
    L2_bad = L2.copy()
    L2_bad[2] *= 3.0                            # its value must not matter
    with pytest.warns(AnalysisWarning, match="1 point"):
        fit = fit_ellipse(tau, L2_bad, s)
    assert fit.L_m == pytest.approx(10.0, rel=1e-12) and fit.tau_m == pytest.approx(0.4, rel=1e-12)
    assert not fit.residuals["used"].iloc[2]
    with pytest.raises(InvalidInputError, match=r"L2_stderr must be free of nan; entry 1 is nan$"):
        fit_ellipse(tau, L2, np.where(np.arange(6) == 1, np.nan, 0.5))
    with pytest.raises(InvalidInputError, match=r"L2_stderr must be >= 0.0 everywhere; entry 2 is -0.5$"):
        fit_ellipse(tau, L2, np.where(np.arange(6) == 2, -0.5, 0.5))


def test_ellipse_without_any_known_error_is_unweighted_with_inf_errors():
    from analysis import AnalysisWarning
    tau = default_taus(0.4, 5)
    L2 = ellipse_L(tau, 10.0, 0.4) ** 2
    with pytest.warns(AnalysisWarning, match="unweighted fit"):
        fit = fit_ellipse(tau, L2, np.full_like(L2, np.inf), tau_m_exact=0.41)
    assert fit.L_m == pytest.approx(10.0, rel=1e-10) and fit.tau_m == pytest.approx(0.4, rel=1e-10)
    row = fit.table()
    assert np.isinf(row["L_m_stderr"].item()) and np.isinf(row["tau_m_fit_stderr_scaled"].item())
    assert np.isnan(row["tau_m_pull"].item())       # not 0: the comparison is unknown


# ------------------------------------------------------------ approach to yield

def test_approach_exponent_recovers_a_known_power_law_within_its_error():
    """L^2 = L_G^2 + c eps^(2 alpha) with Gaussian noise of known size: alpha within 5 sigma."""
    from analysis import approach_exponent

    rng = np.random.default_rng(3)
    eps = np.array([0.1, 0.05, 0.02, 0.01, 0.005, 0.002, 0.001])
    for alpha, face in ((1.0, 2.0), (0.5, 0.0)):
        L2 = face + 40.0 * eps ** (2 * alpha)
        se = 2e-3 * (L2 - face)
        row = approach_exponent(eps, L2 + se * rng.standard_normal(eps.size), se, L2_face=face,
                                params=dict(z=5.0)).iloc[0]
        assert abs(row["alpha"] - alpha) < 5 * row["alpha_stderr"], row
        assert row["n_points"] == eps.size and row["z"] == 5.0


def test_approach_exponent_leaves_out_far_and_unconverged_points():
    from analysis import approach_exponent

    eps = np.array([1.0, 0.5, 0.1, 0.01, 0.001])
    L2 = 10.0 * eps
    se = np.array([0.01, 0.01, 0.01, np.inf, 1e-4])
    row = approach_exponent(eps, L2, se, eps_max=0.2).iloc[0]
    assert row["n_points"] == 2 and row["eps_min"] == 0.001 and row["eps_max"] == 0.1
    assert row["alpha"] == pytest.approx(0.5, rel=1e-12)


def test_approach_exponent_refuses_bad_input_by_name():
    from analysis import FitError, InvalidInputError, approach_exponent

    with pytest.raises(InvalidInputError, match="eps"):
        approach_exponent([0.0, 0.1], [1.0, 2.0], [0.1, 0.1])
    with pytest.raises(FitError, match="usable"):
        approach_exponent([0.1, 0.01], [1.0, 2.0], [0.1, 0.1], L2_face=5.0)
    with pytest.raises(InvalidInputError, match="same length"):
        approach_exponent([0.1, 0.01], [1.0], [0.1, 0.1])


def test_local_slopes_exact_on_a_known_power_law_and_errors_by_monte_carlo():
    """2 alpha(eps) of L^2 = L_G^2 + c eps^p is p between every pair; its error matches the
    spread of slopes over noisy draws (fixed seed; the tolerance from the 400 draws' own error)."""
    from analysis import local_slopes

    eps = np.array([1e-1, 1e-2, 1e-3, 1e-4])
    face, c, p = 2.0, 50.0, 1.0
    L2 = face + c * eps ** p
    exact = local_slopes(eps, L2, np.full(eps.size, 1e-12), L2_face=face)
    np.testing.assert_allclose(exact["slope"], p, rtol=1e-6)
    assert exact["eps_lo"].is_monotonic_increasing and exact["resolved"].all()
    se = 0.02 * (L2 - face)
    face_se = 1e-4
    rng = np.random.default_rng(5)
    draws = [local_slopes(eps, L2 + se * rng.standard_normal(eps.size), se,
                          L2_face=face + face_se * rng.standard_normal(), L2_face_stderr=face_se)
             for _ in range(400)]
    s = np.array([d["slope"].to_numpy() for d in draws])
    e = np.array([d["slope_stderr"].to_numpy() for d in draws]).mean(axis=0)
    sd = s.std(axis=0, ddof=1)
    # the sd of 400 draws has relative error 1/sqrt(2 x 399) = 3.5 %: 5 of them
    np.testing.assert_allclose(e / sd, 1.0, atol=0.18)
    assert np.all(np.abs(s.mean(axis=0) - p) < 5 * sd / np.sqrt(400))


def test_local_slopes_unresolved_difference_is_nan_not_a_number():
    from analysis import local_slopes

    t = local_slopes([1e-1, 1e-3, 1e-5], [3.0, 2.0001, 2.0], [0.01, 0.01, 0.01], L2_face=2.0,
                     L2_face_stderr=0.01)
    assert t["resolved"].tolist() == [False, False]
    assert t["slope"].isna().all()
    with pytest.raises(Exception, match="distinct"):
        local_slopes([0.1, 0.1], [1.0, 1.0], [0.1, 0.1])
