"""The two-stage allocation of sampling CPU (analysis.design) against brute force and simulation."""

from __future__ import annotations

import numpy as np
import pytest

from analysis.design import allocation, variance_components
from analysis.errors import InvalidInputError


def test_optimum_is_the_minimum_over_sampling_times_at_fixed_cost():
    tau2, v, c0, C = 4e-4, 2e-3, 30.0, 1e4
    t_opt = float(allocation(tau2, v, c0, budget=C)["t"].iloc[0])
    t = np.geomspace(0.1, 1e4, 20001)
    var = (tau2 + v / t) * (c0 + t) / C           # K = C / (c0 + t), not rounded
    assert t_opt == pytest.approx(t[np.argmin(var)], rel=1e-3)
    assert t_opt == pytest.approx(np.sqrt(v * c0 / tau2))


def test_error_of_the_mean_matches_a_simulated_population():
    """Packing effects N(0, tau^2) and sampling noise N(0, v/t): the sd of 4000 simulated means is
    the design's stderr within the sd's own error (1/sqrt(2 x 3999) = 1.1 %, 5 of them)."""
    tau2, v, c0 = 1e-4, 1e-3, 20.0
    row = allocation(tau2, v, c0, budget=600.0).iloc[0]
    K, t = int(row["K"]), float(row["t"])
    rng = np.random.default_rng(7)
    means = (rng.normal(0, np.sqrt(tau2), (4000, K)) + rng.normal(0, np.sqrt(v / t), (4000, K))).mean(axis=1)
    assert means.std(ddof=1) / row["stderr"] == pytest.approx(1.0, abs=5 * 0.011)


def test_compared_design_is_never_better_than_the_optimum_at_its_own_cost():
    t = allocation(1e-4, 1e-3, 20.0, budget=600.0, compare=[(4, 130.0), (30, 0.5), (17, 14.1)])
    given = t[t["design"] == "given"]
    assert np.all(given["stderr_ratio"] >= 1.0 - 1e-9)
    assert given["stderr_ratio"].iloc[0] > 1.2 and given["stderr_ratio"].iloc[2] < 1.01


def test_target_error_and_convergence_floor():
    t = allocation(1e-4, 1e-3, 20.0, target_stderr=1e-3).iloc[0]
    assert t["stderr"] <= 1e-3 and allocation(1e-4, 1e-3, 20.0, target_stderr=1e-3, t_min=50.0)["t"].iloc[0] == 50.0
    # no spread: one packing, the whole budget
    one = allocation(0.0, 1e-3, 20.0, budget=600.0).iloc[0]
    assert one["K"] == 1 and one["t"] == pytest.approx(580.0)


def test_variance_components_recover_a_known_population():
    rng = np.random.default_rng(3)
    K, tau2, v = 400, 2.5e-4, 4e-3
    t = rng.uniform(5.0, 50.0, K)
    s = np.sqrt(v / t)
    x = 1.0 + rng.normal(0, np.sqrt(tau2), K) + rng.normal(0, s)
    vc = variance_components(x, s, t)
    # the interval is the two-level model's 95 % one: its half width / 1.96 is a standard error
    se = (vc["tau2_hi"] - vc["tau2_lo"]) / (2 * 1.96)
    assert abs(vc["tau2"] - tau2) < 4 * se
    assert vc["v"] == pytest.approx(v)


@pytest.mark.parametrize("kw, match", [(dict(budget=None), "exactly one"), (dict(budget=1.0, target_stderr=1.0), "exactly one")])
def test_bad_designs_are_refused(kw, match):
    with pytest.raises(InvalidInputError, match=match):
        allocation(1e-4, 1e-3, 20.0, **kw)
    with pytest.raises(InvalidInputError, match="v"):
        allocation(1e-4, 0.0, 20.0, budget=10.0)
    with pytest.raises(InvalidInputError, match="K >= 2"):
        variance_components([1.0], [0.1], [1.0])
