"""Small-N end-to-end regression: packing -> contacts -> F_tau -> sampler -> analysis.

N = 64 disks at z = 5 (a few seconds). The stress constraints fix the
branch-length-weighted moments of the mean forces exactly; the regression
estimate of a_1 (fbar's sin 2phi coefficient) must agree with 2 tau within
its error, which includes the contact-to-contact scatter of this packing.
"""

from __future__ import annotations

import numpy as np
import pytest

import analysis as an
from polytope.sampling import LabelHistogram, LabelMean, sample
from yielding import contact_network, force_space, generate_packing, yield_stress

N_BINS = 8


@pytest.fixture(scope="module")
def network():
    return contact_network(generate_packing(64, z=5.0, rng=1))


@pytest.fixture(scope="module")
def tau_m(network):
    return float(yield_stress(network).tau_max)


@pytest.fixture(scope="module")
def run(network, tau_m):
    tau = 0.5 * tau_m
    labels = an.angle_labels(network.phi, N_BINS)
    obs = (LabelHistogram(labels, an.force_edges(), name="p_phi_f", n_labels=N_BINS),
           LabelMean(labels, name="fbar", n_labels=N_BINS), *an.threshold_observables())
    res = sample(force_space(network, tau), observables=obs, method="billiard", n_steps=2_000,
                 chains=4, rng=2)
    assert res.converged, (res.rhat, res.ess)
    return tau, res


def test_mean_forces_satisfy_the_stress_constraints(network, run):
    """Invariant behind a_0 = 1, a_1 = 2 tau, b_1 = 0: exact for the length-weighted moments."""
    tau, res = run
    w = network.length / network.length.sum()
    f = res.mean
    assert w @ f == pytest.approx(1.0, abs=1e-8)
    assert w @ (f * np.sin(2 * network.phi)) == pytest.approx(tau, abs=1e-8)
    assert w @ (f * np.cos(2 * network.phi)) == pytest.approx(0.0, abs=1e-8)


def test_a1_equals_two_tau_within_its_error(network, run):
    tau, res = run
    df = an.fourier_coefficients(res, network, kmax=2, tau=tau, params=dict(N=64, z=network.z))
    # 3 sigma: a fixed seed, so this is a regression; the error is the sandwich error over contacts
    assert abs(df["da1"].item()) < 3 * df["a1_stderr"].item()
    assert abs(df["da0"].item()) < 3 * df["a0_stderr"].item()
    assert abs(df["db1"].item()) < 3 * df["b1_stderr"].item()
    # the sampling part of the error is much smaller than the contact scatter at this run length
    assert df["a1_stderr_sampling"].item() < 0.2 * df["a1_stderr"].item()
    b2 = an.fit_b2(res, network, tau)
    assert np.isfinite(b2["b2"].item()) and b2["b2_stderr"].item() > 0


def test_histogram_and_label_mean_are_consistent(network, run):
    _, res = run
    dens, zero = an.p_phi_f(res)
    width = (dens["f_hi"] - dens["f_lo"]).to_numpy()
    integral = np.bincount(dens["label"], weights=dens["density"].to_numpy() * width, minlength=N_BINS)
    np.testing.assert_allclose(integral[zero["label"]] + zero["zero_weight"] + zero["overflow_weight"],
                               1.0, atol=1e-12)
    fb = an.fbar_binned(res, network)
    lab = an.angle_labels(network, N_BINS)
    per_bin = np.bincount(lab, weights=res.mean, minlength=N_BINS) / np.bincount(lab, minlength=N_BINS)
    np.testing.assert_allclose(fb["fbar"], per_bin[fb["label"]], rtol=1e-10)


def test_size_sweep_ellipse_and_z_eff(network, tau_m):
    ys = yield_stress(network)
    taus = an.default_taus(tau_m, 4)
    # one independent child stream per tau
    children = np.random.default_rng(3).spawn(len(taus))
    items = [(float(t), sample(force_space(network, float(t), interval=ys),
                               observables=an.threshold_observables(), method="billiard",
                               n_steps=1_000, chains=4, rng=c)) for t, c in zip(taus, children)]
    for _, r in items:
        assert r.converged, (r.rhat, r.ess)
    face = force_space(network, tau_m, interval=ys)     # the optimal face at tau_m
    assert face.dim == 0                                  # a vertex for this packing
    df = an.size_sweep(items + [(tau_m, None)], tau_m=tau_m, params=dict(N=64, z=network.z))
    assert df["exact"].tolist() == [False] * 4 + [True]
    assert (df["L_rel_error"].iloc[:4] < 0.05).all()
    assert df["L"].iloc[0] > df["L"].iloc[3] > 0
    fit = an.fit_ellipse(df)
    t = fit.table(params=dict(z=network.z))
    assert t["tau_m_exact"].item() == pytest.approx(tau_m)
    assert np.isfinite(t["tau_m_fit"].item()) and t["tau_m_fit_stderr"].item() > 0
    ze = an.z_eff_sweep(items + [(tau_m, ys.f_max)], network, thresholds=[1e-3])
    assert ze["z_eff"].iloc[0] <= network.z
    # at tau_m a vertex: at most rank(A) <= 2 n_particles + 3 forces are non-zero
    assert ze["z_eff"].iloc[-1] <= (2 * (2 * network.n_particles + 3)) / network.n_particles + 1e-12


@pytest.mark.slow
def test_fourier_errors_are_not_optimistic_over_packings():
    """Over independent packings the deviations (a0 - 1, a1 - 2 tau, b1) scatter
    no more than their sandwich errors say (the errors are conservative, since
    the stress constraints tie the contact-to-contact scatter; the measured
    spread of the pulls is in benchmarks/physics.md)."""
    pulls = []
    for s in range(1, 13):
        net = contact_network(generate_packing(64, z=5.0, rng=100 + s))
        tau = 0.5 * float(yield_stress(net).tau_max)
        res = sample(force_space(net, tau), method="billiard", n_steps=2_000, chains=4, rng=s)
        df = an.fourier_coefficients(res, net, tau=tau)
        pulls.append([df["da0_pull"].item(), df["da1_pull"].item(), df["db1_pull"].item()])
    pulls = np.asarray(pulls)
    # 12 pulls: if the errors were right, sd would be 1 +- 0.21; 1.5 is > 2 sigma above
    assert np.all(pulls.std(axis=0, ddof=1) < 1.5), pulls.std(axis=0, ddof=1)
    assert np.all(np.abs(pulls.mean(axis=0)) < 3 / np.sqrt(12) * 1.5)


def test_continued_chunks_convergence_table(network, tau_m):
    P = force_space(network, 0.25 * tau_m)
    chunks = [sample(P, method="billiard", n_steps=600, chains=4, rng=5)]
    for _ in range(3):                    # each chunk continues the last one's chains
        chunks.append(sample(P, state=chunks[-1].state, method="billiard", n_steps=600, chains=4))
    tab = an.convergence_table(chunks, params=dict(N=64))
    assert (np.diff(tab["t"]) > 0).all()
    assert tab["n_samples_total"].iloc[-1] == 4 * tab["n_samples_total"].iloc[0]
    # pooling 4 equal chunks halves the error (up to the noise of the error estimates)
    ratio = tab["rel_error"].iloc[-1] / tab["rel_error"].iloc[0]
    assert 0.3 < ratio < 0.8, ratio
    # the pooled estimate agrees with each chunk within the chunks' errors
    L2 = tab["L2"].iloc[-1]
    for c in chunks:
        assert abs(c.mean_sq_distance - L2) < 4 * c.mean_sq_distance_stderr
