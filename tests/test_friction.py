"""Frictional force networks: rows, identities with the frictionless space, hand-worked cases,
counting, sampled invariants, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

import yielding
from polytope import sample
from yielding import ContactNetwork, contact_network, force_space, generate_packing, yield_stress
from yielding.errors import InvalidNetworkError, InvalidOptionError
from yielding.friction import (contact_levers, friction_dimension, frictional_force_space,
                               frictional_stress_rows, frictional_stress_tensor, frictional_yield_stress,
                               tangential_balance_matrix, torque_balance_matrix)


@pytest.fixture(scope="module")
def net64():
    return contact_network(generate_packing(64, z=5.0, rng=1))


def _torques_direct(net, f_t):
    """Net torque per non-rattler from cross products at the contact points (independent route)."""
    pos = np.asarray(net.positions)
    out = np.zeros(net.n_total)
    for c, (i, j) in enumerate(net.pairs):
        n = net.normal[c]
        t = np.array([-n[1], n[0]])
        d, Ri, Rj = net.length[c], net.radii[i], net.radii[j]
        # contact point at the midpoint of the overlap along the branch from j to i
        p_rel_i = -n * (d + Ri - Rj) / 2
        p_rel_j = n * (d + Rj - Ri) / 2
        F = f_t[c] * t
        out[i] += p_rel_i[0] * F[1] - p_rel_i[1] * F[0]
        out[j] += p_rel_j[0] * (-F[1]) - p_rel_j[1] * (-F[0])
    return out[net.particles], pos


# ------------------------------------------------------------------ rows and identities

def test_torque_rows_match_cross_products(net64):
    rng = np.random.default_rng(0)
    f_t = rng.normal(size=net64.n_contacts)
    direct, _ = _torques_direct(net64, f_t)
    np.testing.assert_allclose(torque_balance_matrix(net64) @ f_t, direct, atol=1e-13)


def test_tangential_balance_and_stress_match_vector_sums(net64):
    rng = np.random.default_rng(1)
    f_n, f_t = rng.random(net64.n_contacts), rng.normal(size=net64.n_contacts)
    n = net64.normal
    t = np.column_stack([-n[:, 1], n[:, 0]])
    F = f_n[:, None] * n + f_t[:, None] * t
    net_force = np.zeros((net64.n_total, 2))
    np.add.at(net_force, net64.pairs[:, 0], F)
    np.add.at(net_force, net64.pairs[:, 1], -F)
    got = yielding.force_balance_matrix(net64) @ f_n + tangential_balance_matrix(net64) @ f_t
    np.testing.assert_allclose(got, net_force[net64.particles].ravel(), atol=1e-13)
    V = net64.length.sum()
    sigma = np.einsum("ca,cb->ab", F, net64.branch) / V
    np.testing.assert_allclose(frictional_stress_tensor(net64, f_n, f_t), sigma, atol=1e-14)
    S_n, S_t = frictional_stress_rows(net64)
    assert np.allclose(S_t[0] + S_t[1], 0.0)          # the trace involves f_n only


def test_total_torque_is_V_times_the_antisymmetric_stress(net64):
    f_t = np.random.default_rng(2).normal(size=net64.n_contacts)
    tot = (torque_balance_matrix(net64) @ f_t).sum()
    s = frictional_stress_tensor(net64, np.zeros(net64.n_contacts), f_t)
    assert tot == pytest.approx(net64.length.sum() * (s[0, 1] - s[1, 0]), abs=1e-12)


def test_mu_zero_is_the_frictionless_space(net64):
    ys0 = yield_stress(net64)
    ysf = frictional_yield_stress(net64, 0.0)
    assert abs(ysf.tau_max - ys0.tau_max) <= 1e-12 and abs(ysf.tau_min - ys0.tau_min) <= 1e-12
    tau = 0.4 * ys0.tau_max
    S = frictional_force_space(net64, tau, 0.0, interval=ysf)
    P0 = force_space(net64, tau, interval=ys0)
    assert S.representation == "normal" and S.P.dim == P0.dim
    assert abs((S.P.A - P0.A)).max() == 0 and np.array_equal(S.P.b, P0.b)


def test_small_mu_is_continuous_and_tau_m_grows_with_mu(net64):
    t0 = frictional_yield_stress(net64, 0.0).tau_max
    assert frictional_yield_stress(net64, 1e-8).tau_max == pytest.approx(t0, abs=1e-6)
    taus = [frictional_yield_stress(net64, mu).tau_max for mu in (0.0, 0.1, 0.3, 1.0, math.inf)]
    assert all(b >= a - 1e-9 for a, b in zip(taus, taus[1:]))
    assert taus[1] > taus[0] + 1e-3


# ------------------------------------------------------------------ hand-worked cases

def _hexagon(radius_ratio=1.0):
    """One grain held by six boundary grains at 60 degree steps (all touching)."""
    ang = np.arange(6) * np.pi / 3
    R0, R = 0.5, 0.5 * radius_ratio
    d = R0 + R
    xy = np.vstack([[0.0, 0.0], d * np.column_stack([np.cos(ang), np.sin(ang)])])
    return ContactNetwork.from_contacts(xy, [(0, k) for k in range(1, 7)], radii=[R0] + [R] * 6,
                                        boundary=range(1, 7))


def _star(n_arms):
    """One grain held by n_arms equal boundary grains at equal angular steps (all touching)."""
    ang = np.arange(n_arms) * 2 * np.pi / n_arms
    xy = np.vstack([[0.0, 0.0], np.column_stack([np.cos(ang), np.sin(ang)])])
    return ContactNetwork.from_contacts(xy, [(0, k) for k in range(1, n_arms + 1)],
                                        radii=[0.5] * (n_arms + 1), boundary=range(1, n_arms + 1))


@pytest.mark.parametrize("mu", [0.0, 0.3, 1.0, 2.5])
def test_square_star_tau_m_is_mu(mu):
    # Four contacts along +-x, +-y around one balanced grain, equal levers, V = 4 d. With f_n, f_t
    # per contact: tau = (1/4)[f_t(x contacts) - f_t(y contacts)], sigma_xx = sigma_yy gives
    # sum_x f_n = sum_y f_n = 2, torque balance sum f_t = 0, so with S = f_t sum over the x
    # contacts, tau = S / 2 and Coulomb bounds S <= 2 mu: tau_m = mu, reached by f_n = 1,
    # f_t = +mu (x contacts) and -mu (y contacts), which balances the grain. Frictionless: tau = 0.
    ys = frictional_yield_stress(_star(4), mu)
    assert ys.tau_max == pytest.approx(mu, abs=1e-12) and ys.tau_min == pytest.approx(-mu, abs=1e-12)
    if mu > 0:
        # equality in S <= mu sum_x f_n and in -S <= mu sum_y f_n: every carrying contact slides
        assert ys.n_mobilised_max == ys.n_carrying_max >= 2


def test_square_star_at_infinite_friction_never_yields():
    from polytope.lp import LPStatus

    ys = frictional_yield_stress(_star(4), math.inf)
    assert ys.status_max is LPStatus.UNBOUNDED and ys.tau_max == math.inf


@pytest.mark.parametrize("mu", [0.0, 0.2, 1.0, 2.0])
def test_hexagon_cluster_against_a_dense_lp(mu):
    # the six-arm star by an independent dense LP in (f_n, f_t) (scipy's simplex, Coulomb as
    # inequalities, f_t free): the engine's coordinates and rows against a direct statement
    ys = frictional_yield_stress(_hexagon(), mu)
    ref = _hexagon_reference(mu)
    assert ys.tau_max == pytest.approx(ref, rel=1e-9, abs=1e-12)
    assert ys.tau_min == pytest.approx(-ref, rel=1e-9, abs=1e-12)


def _hexagon_reference(mu):
    """tau_m of the hexagon by an independent dense LP in (f_n, f_t) with scipy's simplex."""
    from scipy.optimize import linprog

    phi = np.arange(6) * np.pi / 3
    n = np.column_stack([np.cos(phi), np.sin(phi)])      # from boundary grain k to the centre? sign below
    # contact (0, k): branch r_0 - r_k = -d n_k, normal from k to 0 is -n_k
    nn = -n
    t = np.column_stack([-nn[:, 1], nn[:, 0]])
    r = nn                                                # branch direction (length cancels in V)
    V = 6.0
    A, b = [], []
    A.append(np.r_[nn[:, 0], t[:, 0]]); b.append(0.0)    # force x on grain 0
    A.append(np.r_[nn[:, 1], t[:, 1]]); b.append(0.0)    # force y
    A.append(np.r_[np.zeros(6), np.ones(6)]); b.append(0.0)   # torque (equal levers)
    A.append(np.r_[nn[:, 0] * r[:, 0], t[:, 0] * r[:, 0]] / V); b.append(0.5)
    A.append(np.r_[nn[:, 1] * r[:, 1], t[:, 1] * r[:, 1]] / V); b.append(0.5)
    c = np.r_[nn[:, 0] * r[:, 1] + nn[:, 1] * r[:, 0], t[:, 0] * r[:, 1] + t[:, 1] * r[:, 0]] / V
    A_ub, b_ub = [], []
    if math.isfinite(mu):
        for k in range(6):
            row = np.zeros(12); row[6 + k] = 1; row[k] = -mu; A_ub.append(row); b_ub.append(0.0)
            row = np.zeros(12); row[6 + k] = -1; row[k] = -mu; A_ub.append(row); b_ub.append(0.0)
    bounds = [(0, None)] * 6 + [(None, None)] * 6
    res = linprog(-c, A_eq=np.array(A), b_eq=b, A_ub=np.array(A_ub) if A_ub else None,
                  b_ub=b_ub if b_ub else None, bounds=bounds, method="highs-ds")
    assert res.status == 0
    return -res.fun


def test_hexagon_frictionless_closed_form():
    assert frictional_yield_stress(_hexagon(), 0.0).tau_max == pytest.approx(1 / np.sqrt(3), rel=1e-12)


def _triangular_lattice(n=4):
    """Periodic triangular crystal of touching equal disks (z = 6), n x n cells of 2 grains."""
    a = 1.0
    xy = []
    for i in range(n):
        for j in range(2 * n):
            xy.append(((i + 0.5 * (j % 2)) * a, j * a * np.sqrt(3) / 2))
    box = (n * a, n * a * np.sqrt(3))
    from yielding import Packing
    return contact_network(Packing(np.array(xy), np.full(len(xy), 0.5), np.array(box)))


def test_triangular_lattice_with_friction():
    net = _triangular_lattice()
    assert net.z == pytest.approx(6.0)
    # The lattice and the six-arm star have the same tau_m: averaging a lattice network over
    # all grains gives a feasible star network with the same stress (each grain's balance,
    # torque and Coulomb cones are linear and convex); conversely the star optimum symmetrised
    # under inversion, copied onto every bond family, balances every grain of the lattice.
    for mu in (0.0, 0.5, 2.0):
        ys = frictional_yield_stress(net, mu)
        ref = _hexagon_reference(mu)
        assert ys.tau_max == pytest.approx(ref, rel=1e-9)


# ------------------------------------------------------------------ counting

def test_dimension_formula_on_a_packing(net64):
    for mu in (0.0, 0.3, math.inf):
        d = friction_dimension(net64, mu)
        assert d.measured == d.formula
    d1 = friction_dimension(net64, 1.0)
    assert d1.formula == 2 * net64.n_contacts - 3 * net64.n_particles - 1
    assert d1.z_c == pytest.approx(3 + 1 / net64.n_particles)
    assert friction_dimension(net64, 0.0).z_c == pytest.approx(4 + 2 / net64.n_particles)


@pytest.mark.slow
@pytest.mark.parametrize("N,z", [(256, 4.5), (256, 6.0), (1024, 5.0)])
def test_dimension_formula_on_larger_packings(N, z):
    net = contact_network(generate_packing(N, z=z, rng=3))
    for mu in (0.0, 1.0):
        d = friction_dimension(net, mu)
        assert d.measured == d.formula, d


def test_dimension_with_boundary_grains():
    d = friction_dimension(_hexagon(), 0.5)
    # 12 unknowns, 3 rows for the one balanced grain + 3 stress rows, none dependent
    assert d.n_dependent == 0 and d.formula == 12 - 3 - 3 and d.measured == d.formula


# ------------------------------------------------------------------ sampled invariants

def test_samples_balance_torques_and_obey_coulomb(net64):
    mu = 0.3
    ys = frictional_yield_stress(net64, mu)
    S = frictional_force_space(net64, 0.5 * ys.tau_max, mu, interval=ys)
    import warnings

    from polytope.errors import ConvergenceWarning
    with warnings.catch_warnings():
        # an invariant of every point, not an estimate: a short run suffices
        warnings.simplefilter("ignore", ConvergenceWarning)
        res = sample(S.P, chains=2, n_steps=300, burn_in=100, rng=4, keep_samples=True)
    f_n, f_t = S.forces(res.samples)
    f_n, f_t = f_n.reshape(-1, net64.n_contacts), f_t.reshape(-1, net64.n_contacts)
    assert np.all(np.abs(f_t) <= mu * f_n + 1e-9)
    T = torque_balance_matrix(net64)
    B = yielding.force_balance_matrix(net64)
    Bt = tangential_balance_matrix(net64)
    for a, b in zip(f_n[::50], f_t[::50]):
        direct, _ = _torques_direct(net64, b)
        assert np.abs(direct).max() <= 1e-9 and np.abs(T @ b).max() <= 1e-9
        assert np.abs(B @ a + Bt @ b).max() <= 1e-9
        s = frictional_stress_tensor(net64, a, b)
        # imposed: s_xx = s_yy = 1/2, symmetric shear tau/2; checked: s_xy = s_yx
        assert s[0, 0] == pytest.approx(0.5, abs=1e-9) and s[1, 1] == pytest.approx(0.5, abs=1e-9)
        assert s[0, 1] == pytest.approx(s[1, 0], abs=1e-9)
        assert s[0, 1] == pytest.approx(S.tau / 2, abs=1e-9)


def test_forces_and_coordinates_round_trip(net64):
    for mu in (0.0, 0.7, math.inf):
        ys = frictional_yield_stress(net64, mu)
        S = frictional_force_space(net64, 0.2 * ys.tau_max, mu, interval=ys)
        x = S.P.hull.x0
        f_n, f_t = S.forces(x)
        np.testing.assert_allclose(S.forces(S.coordinates(f_n, f_t))[1], f_t, atol=1e-12)
        assert S.flat == (not math.isinf(mu))


@pytest.mark.slow
def test_mu_zero_L_agrees_with_the_frictionless_sampler(net64):
    from analysis.friction import friction_observables, friction_summary

    ys0 = yield_stress(net64)
    tau = 0.3 * ys0.tau_max
    r0 = sample(force_space(net64, tau, interval=ys0), chains=4, n_steps=250000, rng=5)
    S = frictional_force_space(net64, tau, 0.0)
    r1 = sample(S.P, chains=4, n_steps=250000, rng=6, max_keep=64, observables=friction_observables(S, net64.phi, 6))
    row = friction_summary(S, r1)
    assert r0.converged and row["converged"]
    assert abs(row["L2"] - r0.mean_sq_distance) <= 5 * math.hypot(row["L2_stderr"], r0.mean_sq_distance_stderr)


@pytest.mark.slow
def test_kept_sample_L_agrees_with_the_sampler_at_mu_one(net64):
    from analysis.friction import friction_summary

    ys = frictional_yield_stress(net64, 1.0)
    S = frictional_force_space(net64, 0.3 * ys.tau_max, 1.0, interval=ys)
    res = sample(S.P, "billiard", chains=4, n_steps=2000, rng=7, max_keep=128)
    row = friction_summary(S, res)
    assert row["L_method"] == "sampler" and row["converged"]
    # |f|^2 = 2 |x|^2 at mu = 1: the sampler's L^2 (x metric) doubled, against the kept-sample route
    assert abs(row["L2_kept"] - row["L2"]) <= 5 * math.hypot(row["L2_kept_stderr"], row["L2_stderr"])


# ------------------------------------------------------------------ one network against its ensemble

@pytest.fixture(scope="module")
def ensemble64(net64):
    """F_tau(0.5) at 0.3 tau_m(0.5), sampled (fixed seed, converged), and an independent run's network."""
    mu = 0.5
    ys = frictional_yield_stress(net64, mu)
    S = frictional_force_space(net64, 0.3 * ys.tau_max, mu, interval=ys)
    res = sample(S.P, chains=4, n_steps=1500, rng=11, max_keep=200)
    import warnings

    from polytope.errors import ConvergenceWarning
    with warnings.catch_warnings():
        # one draw after the burn-in, from a chain of its own: its estimates are not used
        warnings.simplefilter("ignore", ConvergenceWarning)
        other = sample(S.P, chains=1, n_steps=300, rng=12, max_keep=4)
    return S, res, np.asarray(other.samples)[0, -1]


EDGES_FN, EDGES_MOB = np.linspace(0.0, 4.0, 21), np.linspace(0.0, 1.0, 11)


def test_histograms_of_a_network_and_the_ensemble_are_densities(ensemble64):
    """Check: P(|f_t|/mu f_n) integrates to 1 over [0, 1]; P(f_n) to the fraction of f_n below 4."""
    from analysis.friction import network_histograms

    S, res, x = ensemble64
    h = network_histograms(S, res, x, EDGES_FN, EDGES_MOB)
    mob, fn = h[h["quantity"] == "mobilisation"], h[h["quantity"] == "f_n"]
    w = (mob["hi"] - mob["lo"]).to_numpy()
    assert float((mob["p"] * w).sum()) == pytest.approx(1.0, abs=1e-12)
    assert float((mob["p_network"] * w).sum()) == pytest.approx(1.0, abs=1e-12)
    f_n, _ = S.forces(x)
    inside = float((f_n <= 4.0).mean())
    assert float((fn["p_network"] * (fn["hi"] - fn["lo"])).sum()) == pytest.approx(inside, abs=1e-12)
    assert np.all(h["p_sd"] >= 0) and np.all(np.isfinite(h["p_stderr"]))


def test_an_independent_member_is_typical_and_a_vertex_is_not(ensemble64):
    """Criterion: a network drawn independently from the flat measure is typical at level 0.01 in
    every statistic (each fails with probability 0.01); an LP vertex of the space, where at least
    half of the 2 N_c coordinates vanish (contacts at the Coulomb cap or open), lies farther from the
    centre than the ensemble and has more contacts at the cap than it."""
    from analysis.friction import network_typicality

    S, res, x = ensemble64
    assert res.converged
    member = network_typicality(S, res, x, EDGES_FN, EDGES_MOB).set_index("statistic")
    assert member["typical"].eq(1.0).all(), member
    rng = np.random.default_rng(3)
    from polytope.lp import solve_lp

    v = solve_lp(rng.normal(size=S.P.n), A_eq=S.P.A, b_eq=S.P.b, lb=0.0, backend="highs").x
    vertex = network_typicality(S, res, v, EDGES_FN, EDGES_MOB).set_index("statistic")
    for st in ("dist2", "near_cap"):
        assert vertex.loc[st, "pct"] == 1.0 and vertex.loc[st, "typical"] == 0.0


def test_a_network_against_its_ensemble_needs_a_coulomb_point(ensemble64, net64):
    from analysis.errors import InvalidInputError
    from analysis.friction import network_typicality

    S, res, x = ensemble64
    with pytest.raises(InvalidInputError, match="x must be one point"):
        network_typicality(S, res, x[:-1], EDGES_FN, EDGES_MOB)
    S0 = frictional_force_space(net64, 0.0, 0.0)
    with pytest.raises(InvalidInputError, match="Coulomb"):
        network_typicality(S0, res, x, EDGES_FN, EDGES_MOB)


# ------------------------------------------------------------------ bad input

@pytest.mark.parametrize("mu", [-0.1, float("nan"), "1", True, 1j])
def test_bad_mu_is_named(net64, mu):
    with pytest.raises(InvalidOptionError, match="mu"):
        frictional_yield_stress(net64, mu)


def test_network_without_radii_is_named():
    net = ContactNetwork.from_contacts(_hexagon().positions, [(0, k) for k in range(1, 7)], boundary=range(1, 7))
    with pytest.raises(InvalidNetworkError, match="radii"):
        frictional_yield_stress(net, 0.5)
    # frictionless needs no radii
    assert frictional_yield_stress(net, 0.0).tau_max == pytest.approx(1 / np.sqrt(3))


def test_contact_point_outside_the_centres_is_named():
    net = ContactNetwork.from_contacts([[0.0, 0.0], [0.1, 0.0]], [(0, 1)], radii=[0.5, 0.7],
                                       remove_rattlers=False)
    with pytest.raises(InvalidNetworkError, match="contact point"):
        contact_levers(net)


def test_infeasible_tau_names_the_interval(net64):
    from yielding.errors import InfeasibleStressError

    ys = frictional_yield_stress(net64, 0.3)
    with pytest.raises(InfeasibleStressError, match="mu = 0.3"):
        frictional_force_space(net64, ys.tau_max + 0.1, 0.3, interval=ys)


def test_mu_inf_beyond_z6_can_be_unbounded():
    from polytope.lp import LPStatus

    net = _triangular_lattice()
    # z = 6 exactly: 2 N_c = 6 N' > 3 N' + 1, tangential self-stresses exist; one shears the lattice
    ys = frictional_yield_stress(net, math.inf)
    assert ys.status_max in (LPStatus.OPTIMAL, LPStatus.UNBOUNDED)
    if ys.status_max is LPStatus.UNBOUNDED:
        assert math.isinf(ys.tau_max)


# --------------------------------------------------------------------- mu = inf: certified answers

@pytest.mark.parametrize("z, seed", [(5.5, 1), (5.9, 4), (6.0, 1), (6.0, 2)])
def test_unbounded_shear_at_infinite_friction_only_with_a_certificate(z, seed):
    import numpy as np

    import yielding
    from yielding.friction import frictional_stress_rows, frictional_yield_stress, shear_ray
    from yielding.friction import tangential_balance_matrix, torque_balance_matrix

    net = yielding.contact_network(yielding.generate_packing(128, z=z, rng=seed))
    excess = net.n_contacts - 3 * net.n_particles
    up = shear_ray(net, +1)
    assert up.unbounded == (excess >= 0), excess            # the counting, on these networks
    fy = frictional_yield_stress(net, np.inf)
    if up.unbounded:
        # the certificate: no normal force, a tangential self-stress that keeps sigma_xx = sigma_yy and shears
        assert fy.tau_max == np.inf and fy.ray_max.unbounded
        np.testing.assert_allclose(up.f_n, 0.0, atol=1e-9)
        B_n = yielding.force_balance_matrix(net)
        res = B_n @ up.f_n + tangential_balance_matrix(net) @ up.f_t
        np.testing.assert_allclose(res, 0.0, atol=1e-8)
        np.testing.assert_allclose(torque_balance_matrix(net) @ up.f_t, 0.0, atol=1e-8)
        S_n, S_t = frictional_stress_rows(net)
        sig = S_n @ up.f_n + S_t @ up.f_t
        np.testing.assert_allclose(sig[:2], 0.0, atol=1e-10)
        assert (sig[2] + sig[3]) == pytest.approx(1.0, rel=1e-8)      # tau = 2 sigma_xy = 1
    else:
        assert np.isfinite(fy.tau_max) and fy.tau_max > frictional_yield_stress(net, 1.0).tau_max


def test_an_unbounded_answer_without_a_certificate_is_a_solver_failure():
    import types

    import numpy as np

    from polytope.errors import LPError
    from polytope.lp import LPStatus
    from yielding.friction import ShearRay, _certified

    bounded = ShearRay(False, None, None, 0.0, "OPTIMAL")
    end = types.SimpleNamespace(status=LPStatus.UNBOUNDED, message="unbounded")
    with pytest.raises(LPError, match="no tangential self-stress"):
        _certified(np.inf, bounded, +1, end, strict=True)
    assert np.isnan(_certified(np.inf, bounded, +1, end, strict=False))
    infeasible = types.SimpleNamespace(status=LPStatus.INFEASIBLE, message="infeasible")
    assert np.isnan(_certified(np.nan, bounded, +1, infeasible, strict=False))
    assert _certified(np.nan, ShearRay(True, None, None, 0.0, "OPTIMAL"), -1, infeasible, strict=True) == -np.inf


def test_a_tensile_yield_point_is_flagged():
    import numpy as np

    import yielding
    from yielding.friction import frictional_yield_stress

    net = yielding.contact_network(yielding.generate_packing(128, z=5.5, rng=1))
    assert not frictional_yield_stress(net, 0.0).tensile_at_yield
    big = frictional_yield_stress(net, np.inf)              # tau_m(inf) = 5.05 here: sigma_2 < 0
    assert big.tau_max > 1 and big.tensile_at_yield
