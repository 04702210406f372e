"""Known-answer tests of the packing-mean reduction (packing spread vs sampling error)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from analysis import InvalidInputError, combine_estimates, packing_mean


def test_combine_estimates_known_values():
    x = np.array([1.0, 2.0, 3.0, 4.0])
    s = np.array([0.1, 0.1, 0.2, 0.2])
    r = combine_estimates(x, s)
    w = 1 / s**2
    assert r["weighted_mean"] == pytest.approx(np.sum(w * x) / w.sum())
    assert r["weighted_mean_stderr"] == pytest.approx(1 / np.sqrt(w.sum()))
    assert r["mean"] == 2.5
    assert r["mean_sampling_stderr"] == pytest.approx(np.sqrt(np.sum(s**2)) / 4)
    assert r["packing_std"] == pytest.approx(np.std(x, ddof=1))
    assert r["packing_sem"] == pytest.approx(np.std(x, ddof=1) / 2)
    assert r["dominant"] == "packings"


def test_exact_values_have_zero_sampling_error():
    r = combine_estimates([0.40, 0.42, 0.39])           # e.g. LP tau_m
    assert r["mean_sampling_stderr"] == 0.0 and r["weighted_mean_stderr"] == 0.0
    assert r["dominant"] == "packings"
    r1 = combine_estimates([0.4])
    assert np.isnan(r1["packing_std"]) and r1["dominant"] == "n/a"


def test_spread_decomposition_monte_carlo():
    """packing_std^2 ~ spread^2 + sampling^2; excess_std recovers the spread."""
    rng = np.random.default_rng(2)
    s_pack, s_samp, n = 0.3, 0.1, 20000
    x = 5.0 + rng.normal(0, s_pack, n) + rng.normal(0, s_samp, n)
    r = combine_estimates(x, np.full(n, s_samp))
    # sd of a sample sd from n draws: sd / sqrt(2 n) = 0.0016
    assert r["packing_std"] == pytest.approx(np.hypot(s_pack, s_samp), abs=5 * 0.0016)
    assert r["excess_std"] == pytest.approx(s_pack, abs=0.01)


def test_packing_mean_groups_and_which_error_dominates():
    df = pd.DataFrame(dict(N=[64] * 4 + [256] * 4, z=5.0, tau=0.0, seed=list(range(8)),
                           L=[1.0, 1.1, 0.9, 1.0, 2.0, 2.02, 1.98, 2.0], L_stderr=0.05,
                           tau_m=[0.4, 0.41, 0.39, 0.40, 0.4, 0.4, 0.4, 0.4]))
    out = packing_mean(df, ["L", "tau_m"], by=("N", "z", "tau"))
    assert len(out) == 4
    lm = out[(out.N == 64) & (out.quantity == "L")].iloc[0]
    assert lm["mean"] == pytest.approx(1.0) and lm["K"] == 4
    # equal sampling errors: the two-level (HKSJ) error is the sem whatever tau2 is
    assert lm["sem"] > lm["sampling_stderr"] and lm["mean_error"] == pytest.approx(lm["sem"], rel=1e-12)
    assert lm["between_sd"] == pytest.approx(np.sqrt(lm["sd"] ** 2 - 0.05 ** 2), rel=1e-6)   # the packings dominate
    l2 = out[(out.N == 256) & (out.quantity == "L")].iloc[0]
    # spread 0.016 below the noise 0.05: no between-packing variance is seen (tau2 = 0, lower bound 0);
    # the plain HKSJ error would be the small scatter, the corrected one is the model's 0.05/2
    assert l2["between_sd"] == 0.0 and l2["between_sd_lo"] == 0.0
    assert l2["sem"] < l2["sampling_stderr"] == pytest.approx(0.025)
    assert l2["mean_error"] == pytest.approx(0.025, rel=1e-12)
    tm = out[(out.N == 256) & (out.quantity == "tau_m")].iloc[0]
    assert tm["sampling_stderr"] == 0.0 and tm["sd"] == 0.0                # exact values: no error column
    with pytest.raises(InvalidInputError, match="no column"):
        packing_mean(df, "nope", by=("N",))
    with pytest.raises(InvalidInputError, match="stderrs"):
        combine_estimates([1.0, 2.0], [0.1, -0.1])


def test_unconverged_packings_get_no_weight():
    r = combine_estimates([1.0, 2.0, 5.0], [0.1, 0.1, np.inf])
    assert r["weighted_mean"] == pytest.approx(1.5)
    assert r["weighted_mean_stderr"] == pytest.approx(0.1 / np.sqrt(2))
    assert np.isinf(r["mean_sampling_stderr"])          # the plain mean includes the unknown one
    r = combine_estimates([1.0, 2.0], [np.inf, np.inf])
    assert np.isnan(r["weighted_mean"]) and np.isinf(r["weighted_mean_stderr"])
