"""Windowed (umbrella) sampling of the marginal density of a linear functional."""

import numpy as np
import pytest
from scipy import stats

from polytope import Polytope
from polytope.errors import InvalidPolytopeError, SamplingError
from polytope.sampling.windowed import (decay_length, next_window, stitch_windows, window_polytope,
                                        windowed_marginal)


def simplex(n):
    return Polytope(np.ones((1, n)), [float(n)])


def simplex_density(n, f):
    """Closed-form marginal of one coordinate of {sum x = n, x >= 0} in R^n."""
    return ((n - 1) / n) * (1.0 - f / n) ** (n - 2)


def chi2_full(wm, exact):
    ok = np.isfinite(wm.log_density)
    r = (wm.log_density - np.log(exact))[ok]
    C = wm.log_density_cov()[np.ix_(ok, ok)]
    return float(r @ np.linalg.solve(C, r)), int(ok.sum())


def check_against_simplex(wm, n, floor):
    exact = simplex_density(n, wm.centres)
    ok = np.isfinite(wm.log_density)
    z = (wm.log_density - np.log(exact))[ok] / wm.log_density_stderr[ok]
    assert wm.reached == "floor"
    assert np.nanmin(wm.density) < floor          # the tail really reaches the floor
    assert ok.mean() > 0.9
    assert np.max(np.abs(z)) < 5.0
    chi2, dof = chi2_full(wm, exact)
    assert chi2 < stats.chi2.ppf(1.0 - 3e-7, dof)   # the 5-sigma quantile of chi2(dof)
    assert chi2 > stats.chi2.ppf(3e-7, dof)         # errors not grossly overestimated either


def test_simplex_marginal_small():
    n = 10
    wm = windowed_marginal(simplex(n), np.eye(n)[0], floor=1e-8, n_samples=1500, method="billiard", rng=3)
    check_against_simplex(wm, n, 1e-8)
    assert wm.lo[0] == wm.t_min == pytest.approx(0.0, abs=1e-9)
    assert wm.t_max == pytest.approx(n)
    # stitching errors grow along the chain of windows
    assert np.all(np.diff(wm.log_Z_stderr) >= 0)
    assert wm.log_Z_stderr[-1] > wm.log_Z_stderr[1]


def test_simplex_marginal_to_1e20():
    n = 20    # (19/20)(1 - f/20)^18 = 1e-20 at f = 18.4 < n
    wm = windowed_marginal(simplex(n), np.eye(n)[0], floor=1e-20, n_samples=1500, method="billiard", rng=2)
    check_against_simplex(wm, n, 1e-20)


@pytest.mark.slow
def test_simplex_marginal_to_1e20_billiard():
    n = 30    # (29/30)(1 - f/30)^28 = 1e-20 at f = 24.2 < n
    wm = windowed_marginal(simplex(n), np.eye(n)[0], floor=1e-20, n_samples=1500, method="billiard", rng=2)
    check_against_simplex(wm, n, 1e-20)


def test_general_functional_matches_coordinate():
    # c . x = x_0 + x_1 on the simplex in R^8: the sum of two coordinates is Beta(2, 6) scaled by 8
    n = 8
    c = np.zeros(n)
    c[:2] = 1.0
    wm = windowed_marginal(simplex(n), c, floor=1e-6, n_samples=1500, method="billiard", rng=5)
    exact = stats.beta(2, n - 2, scale=n).pdf(wm.centres)
    ok = np.isfinite(wm.log_density)
    z = (wm.log_density - np.log(exact))[ok] / wm.log_density_stderr[ok]
    assert np.max(np.abs(z)) < 5.0
    chi2, dof = chi2_full(wm, exact)
    assert chi2 < stats.chi2.ppf(1.0 - 3e-7, dof)


def test_common_edges_and_reproducible():
    n = 6
    e = np.linspace(0.0, 5.0, 11)
    a = windowed_marginal(simplex(n), np.eye(n)[0], floor=1e-4, n_samples=1000, edges=e, method="billiard", rng=7)
    b = windowed_marginal(simplex(n), np.eye(n)[0], floor=1e-4, n_samples=1000, edges=e, method="billiard", rng=7)
    np.testing.assert_array_equal(a.density, b.density)
    assert a.edges.tolist() == e.tolist()
    assert np.all(a.window[np.isfinite(a.density)] >= 0)


def test_window_polytope_is_the_slab():
    P = simplex(3)
    W = window_polytope(P, [1.0, 0, 0], 0.5, 2.0)
    assert (W.n, W.dim) == (5, 2)
    assert W.maximize([1.0, 0, 0, 0, 0]).fun == pytest.approx(2.0)
    assert W.minimize([1.0, 0, 0, 0, 0]).fun == pytest.approx(0.5)
    assert window_polytope(P, [1.0, 0, 0], 0.5).n == 4


def test_stitch_by_hand():
    lz, se = stitch_windows([0.2], [0.02], [0.5], [0.05])
    v = 0.1 ** 2 + 0.1 ** 2
    assert lz[1] == pytest.approx(np.log(0.2 / 0.5) - v / 2)
    assert se[1] == pytest.approx(np.sqrt(v))


def test_decay_length_and_placement():
    rng = np.random.default_rng(0)
    u = rng.exponential(0.5, 400_000)
    assert decay_length(u[u < 3.0], 0.0, 3.0) == pytest.approx(0.5, rel=0.02)
    assert decay_length(rng.uniform(0, 1, 1000), 0.0, 1.0) > 5.0      # flat: far longer than the window
    assert decay_length(np.linspace(0.5, 1.0, 100), 0.0, 1.0) == np.inf   # increasing
    flat = rng.uniform(0.0, 1.0, (4, 1000))
    lo, hi, _ = next_window(flat, 0.0, 1.0, 10.0, overlap=0.1)
    assert lo == pytest.approx(0.9, abs=0.02)
    assert hi == pytest.approx(2.9, abs=0.05)     # a flat window is followed by one twice as wide
    lo, hi, _ = next_window(flat, 0.0, 1.0, 1.5, overlap=0.1)
    assert hi == 1.5                               # never beyond the end of the range


@pytest.mark.parametrize("kw, match", [
    (dict(c=np.zeros(3)), "must not be zero"),
    (dict(c=np.ones(2)), "shape"),
    (dict(c=[1.0, np.nan, 0.0]), "finite"),
    (dict(floor=0.0), "floor"),
    (dict(overlap=0.9), "overlap"),
    (dict(chains=1), "chains"),
])
def test_bad_input(kw, match):
    args = dict(c=np.eye(3)[0])
    args.update(kw)
    c = args.pop("c")
    with pytest.raises((InvalidPolytopeError, SamplingError), match=match):
        windowed_marginal(simplex(3), c, **args)


def test_bad_window_and_constant_functional():
    with pytest.raises(InvalidPolytopeError, match="hi must exceed lo"):
        window_polytope(simplex(3), [1.0, 0, 0], 1.0, 1.0)
    with pytest.raises(SamplingError, match="constant"):
        windowed_marginal(simplex(3), [1.0, 1.0, 1.0])
    with pytest.raises(InvalidPolytopeError, match="edges"):
        windowed_marginal(simplex(3), [1.0, 0, 0], edges=[0.0, 0.0])   # refused before any sampling


def test_density_vanishing_at_the_end_of_the_range():
    # x_1 on {x1 + x2 + x3 = 3}: p = (2/3)(1 - f/3) reaches 0 only at f = 3, linearly; a floor of
    # 1e-30 cannot be reached before the slabs are as thin as the LP tolerances
    wm = windowed_marginal(simplex(3), [1.0, 0, 0], floor=1e-30, n_samples=1000, method="billiard",
                           max_windows=200, rng=0)
    assert wm.reached == "t_max" and wm.n_windows < 200
    assert 3.0 - wm.lo[-1] <= 1e-6


def test_simplex_with_a_given_direct_sample_and_short_burn_in():
    """Window 0 from a sample of P made elsewhere, the later windows with a short fixed burn-in: still the
    closed form to 1e-20."""
    from polytope import sample

    n = 20
    P = simplex(n)
    direct = sample(P, "billiard", n_steps=1500, max_keep=1500, rng=11)
    wm = windowed_marginal(P, np.eye(n)[0], floor=1e-20, n_samples=1500, method="billiard", window_burn_in=40,
                           direct=direct, rng=4)
    check_against_simplex(wm, n, 1e-20)
    assert wm.diagnostics["cpu"][0] == 0.0 and wm.diagnostics["draws"][0] == 1500
    with pytest.raises(SamplingError, match="kept samples"):
        windowed_marginal(P, np.eye(n)[0], direct=sample(P, "billiard", n_steps=600, rng=1))


def test_t_stop():
    n = 10
    P = simplex(n)
    kw = dict(n_samples=600, method="billiard", rng=8)
    wm = windowed_marginal(P, np.eye(n)[0], floor=1e-12, t_stop=4.0, **kw)
    assert wm.reached == "t_stop" and wm.lo[-1] < 4.0
    ok = wm.centres < 4.0
    assert np.all(np.isfinite(wm.density[ok]))
    # the same draws as without t_stop up to where it stopped
    b = windowed_marginal(P, np.eye(n)[0], floor=1e-12, **kw)
    assert b.n_windows > wm.n_windows
    np.testing.assert_array_equal(b.lo[:wm.n_windows], wm.lo)
    with pytest.raises(SamplingError, match="t_stop"):
        windowed_marginal(P, np.eye(n)[0], t_stop=np.nan)
