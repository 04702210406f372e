"""The yield surface t_m(theta) = q_m/p by LP against the paper's tau_m (the same LPs posed in a rotated
frame) and against an independent formulation: feasibility of the full stress tensor just below and
just above t_m in every direction."""

import numpy as np
import pytest

import yielding
from yielding import contact_network, deviator_direction, force_space_stress, yield_stress, yield_surface


@pytest.fixture(scope="module")
def net():
    return contact_network(yielding.generate_packing(128, z=5.5, rng=4))


def test_simple_shear_is_the_paper_s_tau_m(net):
    ys = yield_stress(net)
    s = yield_surface(net, [np.pi / 4, 3 * np.pi / 4])
    np.testing.assert_allclose(s.t_max, [ys.tau_max, -ys.tau_min], rtol=1e-8)
    assert s.status == ("OPTIMAL", "OPTIMAL")


def test_every_direction_is_the_edge_of_the_feasible_stresses(net):
    s = yield_surface(net, np.linspace(0, np.pi, 7, endpoint=False))
    assert np.all(np.isfinite(s.t_max)) and np.all(s.t_max > 0)
    for theta, t in zip(s.theta, s.t_max):
        for factor, empty in ((0.999, False), (1.001, True)):
            sigma = 0.5 * (np.eye(2) + factor * t * deviator_direction(theta))
            assert force_space_stress(net, sigma).is_empty is empty, (theta, factor)


def test_one_lp_pair_gives_two_opposite_directions_and_the_table(net):
    s = yield_surface(net, [0.1, 0.1 + np.pi / 2, 0.1 + np.pi])
    assert s.t_max[0] == s.t_max[2]                       # theta is taken modulo pi
    t = s.table()
    assert list(t.columns) == ["theta", "theta_deg", "t_max", "n_support", "status"] and len(t) == 3
    th = np.linspace(0, np.pi, 36, endpoint=False)       # a known second harmonic comes back exactly
    known = yielding.YieldSurface(th, 1.0 + 0.2 * np.cos(2 * (th - 0.3)), np.zeros(36, int), ("OPTIMAL",) * 36)
    np.testing.assert_allclose(known.harmonics(2), (1.0, 0.2, 0.3), atol=1e-12)
    with pytest.raises(yielding.errors.InvalidOptionError, match="at least one"):
        yield_surface(net, [])


def test_the_frictional_surface_holds_the_frictionless_one_and_is_tau_m_at_45_degrees(net):
    from yielding.friction import frictional_yield_stress

    th = np.linspace(0, np.pi, 6, endpoint=False)
    s0, s5 = yield_surface(net, th), yield_surface(net, th, mu=0.5)
    np.testing.assert_allclose(yield_surface(net, th, mu=0.0).t_max, s0.t_max, rtol=1e-8)
    assert np.all(s5.t_max >= s0.t_max * (1 - 1e-9))        # the Coulomb cones contain mu = 0
    ys = frictional_yield_stress(net, 0.5)
    np.testing.assert_allclose(yield_surface(net, [np.pi / 4], mu=0.5).t_max, [ys.tau_max], rtol=1e-7)
    with pytest.raises(yielding.errors.InvalidOptionError, match="finite friction"):
        yield_surface(net, th, mu=np.inf)
