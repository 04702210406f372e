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


# -- crystals, computed by hand, and rotation covariance --------------------------------------------
#
# A perfect crystal's force space and stress are invariant under its lattice translations, so
# averaging an optimal network over them gives an optimal network that is uniform per bond
# direction phi_k.  Such a network carries t e^{2i theta} = sum_k f_k e^{2i phi_k} / sum_k f_k
# (sigma = p (I + t D(theta))): the yield surface is the boundary of the convex hull of the points
# e^{2i phi_k}, read in direction 2 theta.

def _crystal(kind: str, n: int = 6):
    if kind == "square":
        pos, box = [(i + 0.5, j + 0.5) for j in range(n) for i in range(n)], [n, n]
    else:
        pos, box = [(i + 0.5 * (j % 2), j * np.sqrt(3) / 2) for j in range(n) for i in range(n)], \
            [n, n * np.sqrt(3) / 2]
    pos = np.array(pos, dtype=float)
    return contact_network(yielding.Packing(pos, np.full(len(pos), 0.5), box))


LP_TOL = 1e-8      # HiGHS's tolerances (1e-9 of the scaled problem) on an O(1) objective


def test_square_lattice_carries_deviators_only_along_its_bonds():
    """Bonds at 0 and 90 degrees: the hull is the segment [-1, 1], t_m = 1 along the bonds, 0 elsewhere."""
    th = np.arange(16) * np.pi / 16
    s = yield_surface(_crystal("square"), th)
    expect = np.where(np.isclose(np.mod(th, np.pi / 2), 0.0), 1.0, 0.0)
    np.testing.assert_allclose(s.t_max, expect, atol=LP_TOL)


def test_triangular_lattice_is_six_fold_with_the_paper_s_one_over_root_three():
    """Bonds at 0, 60, 120 degrees: the hull is the triangle of e^{0, 2pi/3, 4pi/3}, whose edges lie at
    distance 1/2 with normals at 60, 180, 300 degrees: t_m(theta) = 1 / (2 cos(2 theta - psi_n)) with
    psi_n the nearest normal; 1 along the bonds, 1/2 between them, 1/sqrt 3 at 45 degrees."""
    th = np.arange(24) * np.pi / 24
    net = _crystal("triangular")
    s = yield_surface(net, th)
    normals = np.radians([60.0, 180.0, 300.0])
    gap = np.abs(np.angle(np.exp(1j * (2 * th[:, None] - normals[None, :])))).min(axis=1)
    np.testing.assert_allclose(s.t_max, 1 / (2 * np.cos(gap)), atol=LP_TOL)
    np.testing.assert_allclose(s.t_max[:8], s.t_max[8:16], atol=LP_TOL)          # period pi/3
    np.testing.assert_allclose(s.t_max[6], 1 / np.sqrt(3), atol=LP_TOL)           # 45 degrees
    ys = yield_stress(net)
    np.testing.assert_allclose([ys.tau_max, -ys.tau_min], [1 / np.sqrt(3)] * 2, atol=LP_TOL)


def test_rotating_the_network_rotates_its_yield_surface(net):
    import dataclasses

    alpha = 0.37
    R = np.array([[np.cos(alpha), -np.sin(alpha)], [np.sin(alpha), np.cos(alpha)]])
    rot = dataclasses.replace(net, branch=net.branch @ R.T, normal=net.normal @ R.T,
                              phi=np.mod(net.phi + alpha, np.pi), positions=net.positions @ R.T, box=None)
    th = np.linspace(0, np.pi, 6, endpoint=False)
    a, b = yield_surface(net, th), yield_surface(rot, th + alpha)
    np.testing.assert_allclose(b.t_max, a.t_max, rtol=1e-8)     # as the rotated frame of the 45-degree test
    assert not np.allclose(yield_surface(rot, th).t_max, a.t_max, rtol=1e-3)   # the rotation matters
