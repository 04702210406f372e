"""Known-answer tests of analysis.paper_scalings."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from analysis import (FitError, InvalidInputError, L_m_prediction, fit_proportional, fit_scalings,
                      scaling_table, tau_m_prediction)


def test_predictions_known_values():
    assert L_m_prediction(1024, 5.0) == pytest.approx(32.0)
    assert tau_m_prediction(5.0) == pytest.approx(0.4)
    assert tau_m_prediction(4.0) == 0.0
    assert np.isnan(L_m_prediction(100, 3.5))


def _table(A_L=1.1, A_t=0.9, noise=None, rng=None):
    z = np.array([4.25, 4.5, 5.0, 5.5, 6.0])
    N = np.full(5, 1024)
    L_m = A_L * np.sqrt(N * (z - 4))
    tau = A_t * 2 * (z - 4) / z
    L_se = 0.02 * L_m
    t_se = 0.02 * tau
    if noise is not None:
        L_m = L_m + rng.normal(0, L_se)
        tau = tau + rng.normal(0, t_se)
    return pd.DataFrame(dict(z=z, N=N, L_m=L_m, L_m_stderr=L_se, tau_m_fit=tau, tau_m_fit_stderr=t_se,
                             tau_m_exact=A_t * 2 * (z - 4) / z))


def test_scaling_table_columns_and_ratios():
    tab = scaling_table(_table())
    np.testing.assert_allclose(tab["L_m_pred"], np.sqrt(1024 * (tab["z"] - 4)))
    np.testing.assert_allclose(tab["L_m_ratio"], 1.1)
    np.testing.assert_allclose(tab["tau_m_fit_ratio"], 0.9)
    np.testing.assert_allclose(tab["tau_m_exact_ratio"], 0.9)
    with pytest.raises(InvalidInputError, match="lack column 'z'"):
        scaling_table([dict(N=10)])


def test_scaling_table_uses_non_rattler_count():
    df = _table()
    df["N_particles"] = 900
    tab = scaling_table(df)
    np.testing.assert_allclose(tab["L_m_pred"], np.sqrt(900 * (tab["z"] - 4)))


def test_fit_proportional_exact_and_errors():
    x = np.array([1.0, 2.0, 3.0])
    r = fit_proportional(x, 2.5 * x, np.full(3, 0.1))
    assert r["A"] == pytest.approx(2.5)
    assert r["A_stderr"] == pytest.approx(0.1 / np.sqrt(14.0))     # 1/sqrt(sum x^2/s^2)
    r = fit_proportional(x, 2.5 * x)
    assert r["A"] == pytest.approx(2.5) and r["A_stderr"] == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(FitError, match="x != 0"):
        fit_proportional([0.0, 0.0], [1.0, 1.0])


def test_fit_scalings_pulls():
    """Noise with known errors: pulls of the one-parameter fits ~ N(0, 1) over seeds."""
    n_seeds = 300
    base = scaling_table(_table())
    pulls = []
    for seed in range(n_seeds):
        rng = np.random.default_rng(seed)
        L = base["L_m"] + rng.normal(0, base["L_m_stderr"])
        t = base["tau_m_fit"] + rng.normal(0, base["tau_m_fit_stderr"])
        rl = fit_proportional(base["L_m_pred"], L, base["L_m_stderr"])
        rt = fit_proportional(base["tau_m_pred"], t, base["tau_m_fit_stderr"])
        pulls.append([(rl["A"] - 1.1) / rl["A_stderr"], (rt["A"] - 0.9) / rt["A_stderr"]])
    pulls = np.asarray(pulls)
    assert np.all(np.abs(pulls.mean(axis=0)) < 4 / np.sqrt(n_seeds))
    assert np.all(np.abs(pulls.std(axis=0, ddof=1) - 1) < 4 * np.sqrt(1 / (2 * n_seeds)))
    # one noisy table through the table-level API
    fits = fit_scalings(scaling_table(_table(noise=True, rng=np.random.default_rng(1)))).set_index("law")
    assert set(fits.index) == {"L_m = A sqrt(N(z-4))", "tau_m_fit = A 2(z-4)/z", "tau_m_exact = A 2(z-4)/z"}
    assert abs(fits.loc["L_m = A sqrt(N(z-4))", "A"] - 1.1) < 4 * fits.loc["L_m = A sqrt(N(z-4))", "A_stderr"]
    fits = fit_scalings(scaling_table(_table()))
    exact = fits.set_index("law").loc["tau_m_exact = A 2(z-4)/z"]
    assert exact["A"] == pytest.approx(0.9) and exact["A_stderr"] == pytest.approx(0.0, abs=1e-12)
