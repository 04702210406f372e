"""Known-answer tests of analysis.angular: bins, P_phi(f), fbar, Fourier fits, the 2/3 bound."""

from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
import pytest

from analysis import (InvalidInputError, angle_bin_centres, angle_bin_edges, angle_labels, b2_sweep,
                      fabric_moments, fbar_binned, fbar_truncated, fit_b2, force_edges,
                      force_length_covariance, fourier_basis, fourier_coefficients, fourier_names,
                      limit_curve, p_f, p_phi_f, second_order_bound, stress_fourier_identity,
                      tau_bound_given_b2)
from analysis.errors import FitError


# ---------------------------------------------------------------------------
# stand-ins with the contract's fields
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class FakeResult:
    mean: np.ndarray
    mean_stderr: np.ndarray
    observables: dict


def hist_from_samples(F, labels, edges, n_labels):
    """Histogram result (contract fields) from samples F (k, n) via np.histogram."""
    k, n = F.shape
    counts = np.zeros((n_labels, edges.size - 1), dtype=np.int64)
    under = np.zeros(n_labels, dtype=np.int64)
    over = np.zeros(n_labels, dtype=np.int64)
    for lab in range(n_labels):
        v = F[:, labels == lab].ravel()
        counts[lab] = np.histogram(v, bins=edges)[0]
        under[lab] = np.sum(v < edges[0])
        over[lab] = np.sum(v > edges[-1])
    n_per = np.bincount(labels, minlength=n_labels)
    width = np.diff(edges)
    with np.errstate(invalid="ignore", divide="ignore"):
        dens = counts / (k * n_per[:, None] * width)
    return SimpleNamespace(counts=counts, underflow=under, overflow=over, edges=edges,
                           n_per_label=n_per, n_samples=k, density=dens,
                           density_stderr=np.full_like(dens, 0.01))


# ---------------------------------------------------------------------------
# angle bins
# ---------------------------------------------------------------------------

def test_angle_labels_known_bins_and_wrap():
    # 4 bins of width pi/4 centred on 0, pi/4, pi/2, 3pi/4: edges at pi/8 + k pi/4
    phi = np.array([0.0, np.pi / 8 - 1e-12, np.pi / 8, np.pi / 4, np.pi - 1e-15, np.pi, -0.1,
                    3 * np.pi / 4, 7 * np.pi / 8 - 1e-12, 7 * np.pi / 8])
    lab = angle_labels(phi, 4)
    # pi wraps to 0; -0.1 is the direction pi - 0.1, in the bin straddling 0 = pi
    assert lab.tolist() == [3, 3, 0, 0, 3, 3, 3, 2, 2, 3]
    np.testing.assert_allclose(angle_bin_centres(4), np.pi * np.array([1, 2, 3, 0]) / 4)


@pytest.mark.parametrize("n_bins", [1, 2, 3, 5, 6, 10, 12, 16, 17])
def test_angle_bins_are_centred_on_the_principal_axes_and_tile_the_circle(n_bins):
    """pi/4 is a bin centre for every n, 3pi/4 for every even n; each angle lies within half
    a bin width of its bin's centre (modulo pi) and every bin gets its share of uniform angles."""
    c = angle_bin_centres(n_bins)
    w = np.pi / n_bins
    dist = lambda a, b: np.abs(np.mod(a - b + np.pi / 2, np.pi) - np.pi / 2)  # noqa: E731
    assert dist(c, np.pi / 4).min() < 1e-12
    if n_bins % 2 == 0:
        assert dist(c, 3 * np.pi / 4).min() < 1e-12
    phi = np.random.default_rng(3).uniform(0.0, np.pi, 20000)
    lab = angle_labels(phi, n_bins)
    assert lab.min() >= 0 and lab.max() < n_bins
    assert np.all(dist(phi, c[lab]) <= w / 2 + 1e-12)
    # multinomial counts: each bin holds 1/n of the angles within 5 sigma
    cnt = np.bincount(lab, minlength=n_bins)
    p = 1.0 / n_bins
    assert np.all(np.abs(cnt - phi.size * p) <= 5 * np.sqrt(phi.size * p * (1 - p)))
    e = angle_bin_edges(n_bins)
    assert e.shape == (n_bins + 1,) and e[0] >= 0 and e[-1] - e[0] == pytest.approx(np.pi)


def test_fbar_binned_mean_angle_of_the_bin_straddling_zero_is_near_zero():
    # 4 bins: the bin centred on 0 holds angles just above 0 and just below pi
    phi = np.array([0.05, np.pi - 0.05, np.pi / 4, np.pi / 2, 3 * np.pi / 4])
    lab = angle_labels(phi, 4)
    obs = SimpleNamespace(mean=np.ones(4), stderr=np.full(4, 0.1))
    df = fbar_binned(obs, phi)
    row = df[df["label"] == lab[0]].iloc[0]
    assert row["n_contacts"] == 2 and row["phi"] == 0.0
    assert row["phi_mean"] == pytest.approx(0.0, abs=1e-12) or row["phi_mean"] == pytest.approx(np.pi)


@pytest.mark.parametrize("bad", [0, -3, 2.5, True])
def test_angle_labels_bad_n_bins(bad):
    with pytest.raises(InvalidInputError, match="n_bins"):
        angle_labels(np.zeros(3), bad)


def test_angle_labels_rejects_nan():
    with pytest.raises(InvalidInputError, match="phi"):
        angle_labels(np.array([0.1, np.nan]), 4)


# ---------------------------------------------------------------------------
# P_phi(f) and P(f)
# ---------------------------------------------------------------------------

def _synthetic_forces(rng, k=300, n=120, n_labels=6, p_zero=None):
    labels = np.arange(n) % n_labels
    p_zero = np.linspace(0.0, 0.3, n_labels) if p_zero is None else p_zero
    F = rng.exponential(1.0, size=(k, n))
    zero = rng.random((k, n)) < p_zero[labels]
    F[zero] = 0.0
    return F, labels, p_zero


def test_p_phi_f_normalisation_exact():
    rng = np.random.default_rng(1)
    F, labels, _ = _synthetic_forces(rng)
    edges = force_edges(f_max=4.0, n_bins=20, zero_threshold=1e-3)
    h = hist_from_samples(F, labels, edges, 6)
    dens, zero = p_phi_f(h, params=dict(N=64, z=5.0, tau=0.1, seed=3))
    width = dens["f_hi"] - dens["f_lo"]
    integral = (dens["density"] * width).groupby(dens["label"]).sum()
    total = integral.to_numpy() + zero["zero_weight"].to_numpy() + zero["overflow_weight"].to_numpy()
    np.testing.assert_allclose(total, 1.0, rtol=0, atol=1e-13)
    # zero weight is exactly the fraction of values below the threshold
    for lab in range(6):
        v = F[:, labels == lab]
        assert zero.loc[zero.label == lab, "zero_weight"].item() == pytest.approx(np.mean(v < 1e-3), abs=1e-15)
    # the first bin is excluded from the continuous part, errors from the zero bin
    assert dens["f_lo"].min() == pytest.approx(1e-3)
    np.testing.assert_allclose(zero["zero_weight_stderr"], 0.01 * 1e-3)
    assert {"N", "z", "tau", "seed", "phi", "f", "density", "density_stderr"} <= set(dens.columns)


def test_p_phi_f_matches_sampler_density_convention():
    rng = np.random.default_rng(2)
    F, labels, _ = _synthetic_forces(rng)
    edges = force_edges(f_max=8.0, n_bins=16)
    h = hist_from_samples(F, labels, edges, 6)
    dens, _ = p_phi_f(h)
    # with no under/overflow the total count is n_per_label * n_samples, as in the sampler
    expect = h.density[:, 1:].ravel()
    np.testing.assert_allclose(dens["density"].to_numpy(), expect, rtol=1e-13)


def test_p_phi_f_with_the_real_accumulator():
    """Run the sampler's own LabelHistogram accumulator on known samples."""
    from polytope.sampling.observables import LabelHistogram
    rng = np.random.default_rng(3)
    F, labels, p_zero = _synthetic_forces(rng, k=400, n=60, n_labels=4,
                                          p_zero=np.array([0.0, 0.1, 0.2, 0.4]))
    edges = force_edges(f_max=5.0, n_bins=10)
    acc = LabelHistogram(labels, edges, name="h", n_labels=4).bind(np.ones(60, bool), 60)
    acc.update(F)
    res = type(acc).finalize([acc])
    dens, zero = p_phi_f(res)
    width = (dens["f_hi"] - dens["f_lo"]).to_numpy()
    integral = np.bincount(dens["label"], weights=dens["density"].to_numpy() * width)
    np.testing.assert_allclose(integral + zero["zero_weight"] + zero["overflow_weight"], 1.0, atol=1e-12)
    np.testing.assert_allclose(zero["zero_weight"], [np.mean(F[:, labels == i] < 1e-3) for i in range(4)],
                               atol=1e-12)
    assert np.all(zero["zero_weight_stderr"][1:] > 0)


def test_p_f_normalisation_and_average():
    rng = np.random.default_rng(4)
    F, labels, _ = _synthetic_forces(rng)
    edges = force_edges(f_max=4.0, n_bins=20)
    h = hist_from_samples(F, labels, edges, 6)
    dens, zero = p_f(h)
    width = dens["f_hi"] - dens["f_lo"]
    assert (dens["density"] * width).sum() + zero["zero_weight"].item() + zero["overflow_weight"].item() \
        == pytest.approx(1.0, abs=1e-13)
    # equals the histogram of all forces
    all_counts = np.histogram(F.ravel(), bins=edges)[0]
    np.testing.assert_allclose(dens["density"], all_counts[1:] / (F.size * np.diff(edges)[1:]), rtol=1e-12)
    assert zero["zero_weight"].item() == pytest.approx(np.mean(F < 1e-3), abs=1e-15)


def test_p_phi_f_bad_threshold_and_shapes():
    rng = np.random.default_rng(5)
    F, labels, _ = _synthetic_forces(rng, k=20)
    h = hist_from_samples(F, labels, force_edges(f_max=4.0, n_bins=4), 6)
    with pytest.raises(InvalidInputError, match="zero_threshold"):
        p_phi_f(h, zero_threshold=0.37)
    bad = SimpleNamespace(**{**vars(h), "edges": h.edges[:-1]})
    with pytest.raises(InvalidInputError, match="edges"):
        p_phi_f(bad)
    with pytest.raises(InvalidInputError, match="not in the sample result"):
        p_phi_f(FakeResult(np.zeros(1), np.zeros(1), {"x": h}), name="p_phi_f")


def test_force_edges_bad_input():
    with pytest.raises(InvalidInputError, match="zero_threshold"):
        force_edges(zero_threshold=0.0)
    with pytest.raises(InvalidInputError, match="f_max"):
        force_edges(f_max=1e-4)


# ---------------------------------------------------------------------------
# fbar(phi) and Fourier series
# ---------------------------------------------------------------------------

TRUE = dict(a0=1.0, a1=0.5, b1=0.05, a2=-0.03, b2=-0.12)


def _series(phi, coef):
    names = fourier_names(2)
    return fourier_basis(phi, 2) @ np.array([coef[c] for c in names])


def _contacts(rng, n_c=600, sd=0.3):
    phi = rng.uniform(0, np.pi, n_c)
    y = _series(phi, TRUE) + rng.normal(0, sd, n_c)
    return phi, y


def test_fourier_basis_names():
    assert fourier_names(2) == ["a0", "a1", "b1", "a2", "b2"]
    X = fourier_basis(np.array([np.pi / 8]), 2)
    np.testing.assert_allclose(X[0], [1, np.sin(np.pi / 4), np.cos(np.pi / 4), 1.0, 0.0], atol=1e-15)


def test_fourier_exact_series_recovered():
    phi = np.linspace(0, np.pi, 97, endpoint=False)
    y = _series(phi, TRUE)
    df = fourier_coefficients(FakeResult(y, np.zeros_like(y), {}), phi, kmax=2, tau=0.25)
    for c, v in TRUE.items():
        assert df[c].item() == pytest.approx(v, abs=1e-13)
    assert df["da1"].item() == pytest.approx(0.0, abs=1e-13)     # a1 = 2 tau = 0.5
    assert df["db1"].item() == pytest.approx(0.05, abs=1e-13)


def test_fourier_contacts_pulls_are_standard_normal():
    """Regression on contacts: sandwich errors are right (pulls ~ N(0,1) over seeds)."""
    sd, n_seeds = 0.3, 200
    pulls = {c: [] for c in TRUE}
    ratio = []
    for seed in range(n_seeds):
        rng = np.random.default_rng(1000 + seed)
        phi, y = _contacts(rng, sd=sd)
        df = fourier_coefficients(FakeResult(y, np.full_like(y, sd), {}), phi, kmax=2)
        for c, v in TRUE.items():
            pulls[c].append((df[c].item() - v) / df[f"{c}_stderr"].item())
        # the propagated error with the known sd is the exact OLS error
        X = fourier_basis(phi, 2)
        exact = sd * np.sqrt(np.diag(np.linalg.inv(X.T @ X)))
        np.testing.assert_allclose(df[[f"{c}_stderr_sampling" for c in TRUE]].to_numpy()[0], exact,
                                   rtol=1e-10)
        ratio.append(df["a1_stderr"].item() / exact[1])
    for c, p in pulls.items():
        p = np.asarray(p)
        # mean of 200 N(0,1): sd 0.071 -> 4 sigma; sd of the sample sd: 0.05 -> 4 sigma
        assert abs(p.mean()) < 4 / np.sqrt(n_seeds), (c, p.mean())
        assert abs(p.std(ddof=1) - 1.0) < 4 * np.sqrt(1 / (2 * n_seeds)), (c, p.std())
    # sandwich error ~ exact error (relative scatter of an error estimate from 600 points ~ 4 %)
    assert abs(np.mean(ratio) - 1.0) < 0.03


def _label_mean(phi, y, sd, n_bins, rng):
    """LabelMean stand-in: bin means of the true per-contact means plus noise sd/sqrt(n_b)."""
    lab = angle_labels(phi, n_bins)
    n_b = np.bincount(lab, minlength=n_bins)
    mean = np.bincount(lab, weights=y, minlength=n_bins) / n_b
    se = sd / np.sqrt(n_b)
    return SimpleNamespace(mean=mean + rng.normal(0, se), stderr=se, n_per_label=n_b)


def test_fourier_bins_pulls_and_chi2():
    n_seeds, sd, n_bins = 200, 0.05, 24
    pulls, chi2 = [], []
    for seed in range(n_seeds):
        rng = np.random.default_rng(5000 + seed)
        phi = rng.uniform(0, np.pi, 400)
        y = _series(phi, TRUE)                       # exact per-contact means (no structural scatter)
        lm = _label_mean(phi, y, sd, n_bins, rng)
        df = fourier_coefficients(FakeResult(y, np.zeros_like(y), {"fbar": lm}), phi, kmax=2,
                                  method="bins")
        pulls.append([(df[c].item() - v) / df[f"{c}_stderr"].item() for c, v in TRUE.items()])
        chi2.append(df["chi2"].item() / df["dof"].item())
    pulls = np.asarray(pulls)
    assert np.all(np.abs(pulls.mean(axis=0)) < 4 / np.sqrt(n_seeds))
    assert np.all(np.abs(pulls.std(axis=0, ddof=1) - 1) < 4 * np.sqrt(1 / (2 * n_seeds)))
    # mean of chi2/dof (dof = 19) over 200 seeds: sd sqrt(2/19/200) = 0.023
    assert abs(np.mean(chi2) - 1.0) < 4 * np.sqrt(2 / 19 / n_seeds)


def test_fourier_bins_uses_bin_averaged_basis():
    """Wide bins attenuate harmonics; the contact-averaged design matrix removes that bias."""
    rng = np.random.default_rng(7)
    phi = rng.uniform(0, np.pi, 2000)
    y = _series(phi, TRUE)
    lab = angle_labels(phi, 8)
    n_b = np.bincount(lab, minlength=8)
    lm = SimpleNamespace(mean=np.bincount(lab, weights=y, minlength=8) / n_b, stderr=np.full(8, 1e-3))
    df = fourier_coefficients(FakeResult(y, np.zeros_like(y), {"fbar": lm}), phi, kmax=2, method="bins")
    for c, v in TRUE.items():
        assert df[c].item() == pytest.approx(v, abs=1e-12)


def test_fbar_binned_from_the_real_label_mean():
    from polytope.sampling.observables import LabelMean
    rng = np.random.default_rng(8)
    n, k, n_bins = 50, 300, 5
    phi = rng.uniform(0, np.pi, n)
    X = rng.exponential(1.0, size=(k, n))
    labels = angle_labels(phi, n_bins)
    acc = LabelMean(labels, name="fbar", n_labels=n_bins).bind(np.ones(n, bool), n)
    acc.update(X)
    res = type(acc).finalize([acc])
    df = fbar_binned(res, phi)
    for _, row in df.iterrows():
        sel = labels == row["label"]
        assert row["fbar"] == pytest.approx(X[:, sel].mean(), rel=1e-12)
        assert row["n_contacts"] == sel.sum()
        assert row["fbar_stderr"] > 0


def test_fourier_bad_input():
    phi = np.linspace(0, np.pi, 10, endpoint=False)
    r = FakeResult(np.ones(9), np.zeros(9), {})
    with pytest.raises(InvalidInputError, match="result.mean has shape"):
        fourier_coefficients(r, phi)
    r = FakeResult(np.ones(10), np.zeros(10), {})
    with pytest.raises(InvalidInputError, match="method"):
        fourier_coefficients(r, phi, method="moments")
    with pytest.raises(FitError, match="points cannot determine"):
        fourier_coefficients(FakeResult(np.ones(3), np.zeros(3), {}), phi[:3], kmax=2)


# ---------------------------------------------------------------------------
# b2 fit
# ---------------------------------------------------------------------------

def test_fit_b2_pulls():
    tau, b2, sd, n_seeds = 0.3, 0.15, 0.25, 200
    pulls = []
    for seed in range(n_seeds):
        rng = np.random.default_rng(9000 + seed)
        phi = rng.uniform(0, np.pi, 500)
        y = fbar_truncated(phi, tau, b2) + rng.normal(0, sd, phi.size)
        df = fit_b2(FakeResult(y, np.full_like(y, sd), {}), phi, tau)
        pulls.append((df["b2"].item() - b2) / df["b2_stderr"].item())
    pulls = np.asarray(pulls)
    assert abs(pulls.mean()) < 4 / np.sqrt(n_seeds)
    assert abs(pulls.std(ddof=1) - 1) < 4 * np.sqrt(1 / (2 * n_seeds))


def test_b2_sweep_table():
    phi = np.linspace(0, np.pi, 60, endpoint=False)
    items = [(t, FakeResult(fbar_truncated(phi, t, 0.5 * t), np.zeros(60), {})) for t in (0.0, 0.1, 0.2)]
    items.append((0.3, None))                         # exact point: skipped
    df = b2_sweep(items, phi, params=dict(z=5.0, N=64))
    assert df["tau"].tolist() == [0.0, 0.1, 0.2]
    np.testing.assert_allclose(df["b2"], [0.0, 0.05, 0.1], atol=1e-13)
    assert (df["z"] == 5.0).all()


def test_fabric_moments_uniform_angles():
    phi = np.linspace(0, np.pi, 64, endpoint=False)
    net = SimpleNamespace(phi=phi, length=np.ones(64))
    df = fabric_moments(net)
    for c in ("cos2", "sin2", "cos2_w", "sin2_w", "length_cv"):
        assert df[c].item() == pytest.approx(0.0, abs=1e-14)


# ---------------------------------------------------------------------------
# the stress identity of the length-weighted moments
# ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def sampled_bidisperse():
    """Force networks of F_tau of a bidisperse N = 64 packing (chain states, LP vertices)."""
    from polytope.sampling import sample
    from yielding import contact_network, force_space, generate_packing, yield_stress

    net = contact_network(generate_packing(64, z=5.0, rng=1))
    tau = 0.6 * float(yield_stress(net).tau_max)
    P = force_space(net, tau)
    res = sample(P, method="billiard", n_steps=300, chains=8, rng=4)
    rng = np.random.default_rng(0)
    vertices = [P.maximize(rng.normal(size=net.n_contacts)).x for _ in range(4)]
    return net, tau, P, res, np.vstack([np.asarray(res.state.x), vertices])


def test_check_length_weighted_moments_are_the_stress_on_every_sampled_network(sampled_bidisperse):
    """A consistency check (it follows from the stress rows): a0_w, a1_w, b1_w = 1, 2 tau, 0 for
    each network of F_tau, to its own residual of the equality constraints."""
    net, tau, P, res, F = sampled_bidisperse
    assert np.ptp(net.length) / np.mean(net.length) > 0.2          # bidisperse: lengths differ
    df = stress_fourier_identity(F, net, tau=tau)
    assert len(df) == F.shape[0] == 12
    eq = np.array([P.residuals(x)[0] for x in F])
    # a0_w = sigma_xx + sigma_yy, a1_w = 4 sigma_xy, b1_w = 2 (sigma_xx - sigma_yy)
    for c in ("a0", "a1", "b1"):
        assert np.all(np.abs(df[f"{c}_w_residual"]) <= 4 * eq + 1e-13), (c, df[f"{c}_w_residual"].max())
    mean = stress_fourier_identity(res, net, tau=tau).iloc[0]
    assert abs(mean["a1_w_residual"]) <= 4 * P.residuals(res.mean)[0] + 1e-13
    # the plain moment is not the identity on this packing: force and length correlate
    assert np.all(np.abs(df["a1_moment"] - 2 * tau) > 100 * (4 * eq + 1e-13))


def test_plain_a1_is_the_weighted_moment_plus_fabric_minus_correlation(sampled_bidisperse):
    """The decomposition a = a_w + a_fabric - a_corr is exact, and its a is fourier_coefficients'."""
    net, tau, _, res, F = sampled_bidisperse
    df = stress_fourier_identity(F, net, tau=tau)
    for c in ("a0", "a1", "b1"):
        np.testing.assert_allclose(df[c], df[f"{c}_w"] + df[f"{c}_fabric"] - df[f"{c}_corr"], atol=1e-13)
    one = stress_fourier_identity(res, net, tau=tau).iloc[0]
    plain = fourier_coefficients(res, net, kmax=2, tau=tau).iloc[0]
    for c in ("a0", "a1", "b1"):
        assert one[c] == pytest.approx(plain[c], abs=1e-13)
    assert one["a1_over_2tau"] == pytest.approx(plain["a1"] / (2 * tau), rel=1e-12)


def test_plain_a1_differs_from_2tau_when_force_and_length_correlate():
    """Hand-worked: 12 uniform angles (an isotropic fabric to the 4th harmonic), branch lengths
    l = 1 + e sin 2phi and forces f = c (1 + 2 t sin 2phi) normalised so that <f l>/<l> = 1:
    c = 1/(1 + t e), the carried tau = c (t + e/2), the plain a_1 = 2 c t, so
    a_1 / 2 tau = t / (t + e/2) (0.75 at t = 0.3, e = 0.2) while a1_w = 2 tau exactly."""
    t, e = 0.3, 0.2
    phi = np.arange(12) * np.pi / 12
    s = np.sin(2 * phi)
    net = SimpleNamespace(phi=phi, length=1.0 + e * s)
    c = 1.0 / (1.0 + t * e)
    f = c * (1.0 + 2.0 * t * s)
    tau = c * (t + e / 2)
    assert np.sum(f * net.length * s) / np.sum(net.length) == pytest.approx(tau, abs=1e-15)
    r = stress_fourier_identity(f, net, tau=tau).iloc[0]
    assert r["a1_w"] == pytest.approx(2 * tau, abs=1e-14) and r["a0_w"] == pytest.approx(1.0, abs=1e-14)
    assert r["a1_over_2tau"] == pytest.approx(t / (t + e / 2), abs=1e-13)
    assert r["a0"] == pytest.approx(c, abs=1e-13)                     # a_0 = 1 is not an identity either
    assert r["a1_fabric"] == pytest.approx(0.0, abs=1e-13)            # uniform angles: all correlation
    assert r["a1_corr"] == pytest.approx(2 * tau - 2 * c * t, abs=1e-13)
    # without the correlation (equal lengths) the plain a_1 is 2 tau
    eq = SimpleNamespace(phi=phi, length=np.ones(12))
    assert stress_fourier_identity(f, eq, tau=float(np.mean(f * s))).iloc[0]["a1_over_2tau"] == pytest.approx(1.0)


def test_force_length_covariance_by_angle_hand_worked():
    """Two bins of two contacts each: the covariance of f and l/<l>, its correlation, f dl."""
    phi = np.array([np.pi / 4 - 0.1, np.pi / 4 + 0.1, 3 * np.pi / 4 - 0.1, 3 * np.pi / 4 + 0.1])
    length = np.array([1.0, 3.0, 2.0, 2.0])                  # <l> = 2
    f = np.array([1.0, 2.0, 0.5, 0.7])
    d = force_length_covariance(f, SimpleNamespace(phi=phi, length=length), 2).set_index("label")
    major = d.loc[int(angle_labels(np.array([np.pi / 4]), 2)[0])]
    # x = l/<l> = 0.5, 1.5: cov = <f x> - <f><x> = 1.75 - 1.5 = 0.25, corr = 1 (two points)
    assert major["cov_fl"] == pytest.approx(0.25) and major["corr_fl"] == pytest.approx(1.0)
    assert major["f_dl"] == pytest.approx(0.25) and major["lbar"] == pytest.approx(1.0)
    minor = d.loc[int(angle_labels(np.array([3 * np.pi / 4]), 2)[0])]
    assert minor["cov_fl"] == pytest.approx(0.0, abs=1e-15) and np.isnan(minor["corr_fl"])


def test_stress_identity_bad_input():
    net = SimpleNamespace(phi=np.zeros(3), length=np.ones(3))
    with pytest.raises(InvalidInputError, match="forces must have shape"):
        stress_fourier_identity(np.ones(4), net)
    with pytest.raises(InvalidInputError, match="network.length"):
        stress_fourier_identity(np.ones(3), SimpleNamespace(phi=np.zeros(3), length=np.array([1.0, 0.0, 1.0])))
    with pytest.raises(InvalidInputError, match="one force network"):
        force_length_covariance(np.ones((2, 3)), net)


# ---------------------------------------------------------------------------
# the second-order bound
# ---------------------------------------------------------------------------

def test_second_order_bound_is_two_thirds():
    b = second_order_bound()
    assert b.tau_m == pytest.approx(2 / 3, abs=1e-6)
    assert b.b2 == pytest.approx(1 / 3, abs=1e-6)
    assert b.fbar_min >= -1e-9
    # fbar ~ (phi - 3pi/4)^4 there: the location is only found to ~1e-4
    assert b.phi_min == pytest.approx(3 * np.pi / 4, abs=1e-3)
    phi = np.linspace(0, np.pi, 1001)
    np.testing.assert_allclose(b.curve(phi), 1 + 4 / 3 * np.sin(2 * phi) - 1 / 3 * np.cos(4 * phi), atol=3e-6)
    lc = limit_curve(phi)
    assert lc["fbar"].min() >= -1e-9
    assert lc["tau_m"].iloc[0] == pytest.approx(2 / 3, abs=1e-6)


def test_second_order_bound_without_minor_axis_condition():
    """Positivity alone allows 1/sqrt(2) at b2 = 1/2 (two zeros off the minor axis)."""
    b = second_order_bound(require_minor_axis_minimum=False)
    assert b.tau_m == pytest.approx(2 ** -0.5, abs=1e-8)
    # tau_m(b2) is flat at its maximum: b2 is determined only to ~sqrt(tol) = 3e-5
    assert b.b2 == pytest.approx(0.5, abs=1e-4)
    assert b.tau_m > 2 / 3


@pytest.mark.parametrize("b2", [-0.5, 0.0, 0.2, 1 / 3, 0.4, 0.5, 0.8])
def test_tau_bound_given_b2_analytic(b2):
    # min over s = sin 2phi of (1 - b2) + 2 tau s + 2 b2 s^2 on [-1, 1]
    expect_free = (1 + b2) / 2 if b2 <= 1 / 3 else np.sqrt(2 * b2 * (1 - b2))
    assert tau_bound_given_b2(b2, require_minor_axis_minimum=False) == pytest.approx(expect_free, abs=1e-10)
    got = tau_bound_given_b2(b2)
    if b2 <= 1 / 3 + 1e-12:
        assert got == pytest.approx((1 + b2) / 2, abs=1e-10)
    else:
        assert np.isnan(got)


def test_tau_bound_bad_b2():
    with pytest.raises(InvalidInputError, match="b2"):
        tau_bound_given_b2(1.5)


def test_bins_fit_with_unconverged_bins():
    """Infinite bin errors (unconverged run): left out, or an unweighted fit with inf errors."""
    from analysis import AnalysisWarning
    phi = np.linspace(0, np.pi, 240, endpoint=False)
    y = fbar_truncated(phi, 0.2, 0.1)
    lab = angle_labels(phi, 12)
    mean = np.bincount(lab, weights=y) / np.bincount(lab)
    se = np.full(12, 1e-3)
    se[3] = np.inf
    r = FakeResult(y, np.zeros_like(y), {"fbar": SimpleNamespace(mean=mean, stderr=se)})
    with pytest.warns(AnalysisWarning, match="left out"):
        df = fit_b2(r, phi, 0.2, method="bins")
    assert df["b2"].item() == pytest.approx(0.1, abs=1e-12) and np.isfinite(df["b2_stderr"].item())
    r = FakeResult(y, np.zeros_like(y), {"fbar": SimpleNamespace(mean=mean, stderr=np.full(12, np.inf))})
    with pytest.warns(AnalysisWarning, match="unweighted"):
        df = fourier_coefficients(r, phi, method="bins")
    assert df["a1"].item() == pytest.approx(0.4, abs=1e-12)
    assert np.isinf(df["a1_stderr"].item()) and np.isinf(df["a1_stderr_scaled"].item())
    with pytest.warns(AnalysisWarning, match="unweighted"):
        df = fourier_coefficients(r, phi, method="bins", tau=0.2)
    assert np.isnan(df["da1_pull"].item())          # not 0: the comparison is unknown
