"""Known-answer tests of analysis.coordination (z_eff)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from analysis import (InvalidInputError, threshold_name, threshold_observables, z_eff,
                      z_eff_from_counts, z_eff_from_forces, z_eff_sensitivity, z_eff_sweep)

NET = SimpleNamespace(n_contacts=250, n_particles=100, z=5.0)


def _result(counts):
    """SampleResult stand-in with Threshold results {threshold: (mean, stderr)}."""
    obs = {threshold_name(t): SimpleNamespace(mean=m, stderr=s, threshold=t) for t, (m, s) in counts.items()}
    return SimpleNamespace(observables=obs)


def test_z_eff_from_counts_formula():
    ze, se = z_eff_from_counts(25.0, 1.5, 250, 100)
    assert ze == pytest.approx(4.5) and se == pytest.approx(0.03)
    with pytest.raises(InvalidInputError, match="n_broken"):
        z_eff_from_counts(300.0, 0.0, 250, 100)


def test_z_eff_table_per_threshold():
    res = _result({1e-3: (10.0, 0.5), 1e-2: (20.0, 0.7)})
    df = z_eff(res, NET, thresholds=[1e-3, 1e-2], tau=0.2, params=dict(N=100, seed=4))
    np.testing.assert_allclose(df["z_eff"], [2 * 240 / 100, 2 * 230 / 100])
    np.testing.assert_allclose(df["z_eff_stderr"], [0.01, 0.014])
    assert (df["tau"] == 0.2).all() and (df["seed"] == 4).all()
    with pytest.raises(InvalidInputError, match="below_0.0001"):
        z_eff(res, NET, thresholds=[1e-4])


def test_z_eff_from_forces_counts_exactly():
    f = np.ones(250)
    f[:50] = 0.0
    f[50:60] = 5e-4          # broken at 1e-3, kept at 1e-4
    df = z_eff_from_forces(f, NET, thresholds=[1e-4, 1e-3])
    np.testing.assert_allclose(df["n_broken"], [50, 60])
    np.testing.assert_allclose(df["z_eff"], [4.0, 3.8])
    assert (df["z_eff_stderr"] == 0).all() and df["exact"].all()
    with pytest.raises(InvalidInputError, match="shape"):
        z_eff_from_forces(np.ones(3), NET)


def test_z_eff_sweep_and_sensitivity():
    items = [(0.0, _result({1e-3: (0.0, 0.0), 1e-2: (1.0, 0.1)})),
             (0.3, _result({1e-3: (5.0, 0.4), 1e-2: (9.0, 0.3)}))]
    f = np.ones(250)
    f[:48] = 0.0
    items.append((0.4, f))
    df = z_eff_sweep(items, NET, thresholds=[1e-3, 1e-2])
    assert len(df) == 6
    sens = z_eff_sensitivity(df, reference=1e-3)
    row = sens[(sens.tau == 0.3) & np.isclose(sens.threshold, 1e-2)].iloc[0]
    assert row["dz_eff"] == pytest.approx(-2 * 4.0 / 100)
    assert row["dz_eff_stderr"] == pytest.approx(np.hypot(0.006, 0.008))
    with pytest.raises(InvalidInputError, match="reference threshold"):
        z_eff_sensitivity(df, reference=0.5)


def test_threshold_observables_with_the_real_accumulator():
    """The sampler's Threshold counts what z_eff assumes (coordinates strictly below)."""
    obs = threshold_observables([1e-3, 0.5])
    assert [o.name for o in obs] == ["below_0.001", "below_0.5"]
    rng = np.random.default_rng(3)
    X = rng.random((200, 250))
    acc = obs[1].bind(np.ones(250, bool), 250)
    acc.update(X)
    r = type(acc).finalize([acc])
    assert r.mean == pytest.approx(np.mean((X < 0.5).sum(axis=1)))
    with pytest.raises(InvalidInputError, match="thresholds"):
        threshold_observables([-1.0])
