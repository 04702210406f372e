"""The 3D slice of the force space F (yielding.force_space_slice): known answers and invariants."""

import math

import numpy as np
import pytest

import yielding
from yielding.errors import InvalidOptionError, InvalidStressError
from yielding.slice import fixed_stress_directions, polygon_rms_radius, slice_polygon


@pytest.fixture(scope="module")
def net():
    return yielding.contact_network(yielding.generate_packing(64, z=5.0, rng=1))


@pytest.fixture(scope="module")
def ys(net):
    return yielding.yield_stress(net)


@pytest.fixture(scope="module")
def sl(net, ys):
    return yielding.force_space_slice(net, ys, 7, rng=3)


def test_every_vertex_of_every_cut_is_a_network_of_its_f_tau(net, sl):
    """Repulsive, balanced, sigma_xx = sigma_yy = 1/2 and 2 sigma_xy = tau of its cut."""
    B = yielding.force_balance_matrix(net)
    assert sl.residual < 1e-9
    for k in range(sl.n_cuts):
        for f in sl.networks(k):
            assert f.min() >= -1e-7
            assert np.abs(B @ f).max() < 1e-8
            s = yielding.stress_tensor(net, f)
            assert s[0, 0] == pytest.approx(0.5, abs=1e-8) and s[1, 1] == pytest.approx(0.5, abs=1e-8)
            assert 2 * s[0, 1] == pytest.approx(sl.tau[k], abs=1e-8)


def test_the_slice_collapses_to_the_vertex_at_tau_m(sl, ys):
    assert sl.tau[0] == sl.tau_0 == 0.0 and sl.tau[-1] == pytest.approx(ys.tau_max, rel=1e-14)
    assert len(sl.polygons[-1]) == 1 and sl.rms_radius[-1] == 0.0
    np.testing.assert_allclose(sl.networks(sl.n_cuts - 1)[0], ys.f_max, rtol=0, atol=1e-12)
    r = sl.rms_radius
    assert r[0] > 0 and r[-2] < r[0]
    # every intermediate cut is a real polygon, its vertices on the boundary x >= 0 of F_tau
    for k in range(sl.n_cuts - 1):
        assert len(sl.polygons[k]) >= 3
        assert np.all(sl.networks(k).min(axis=1) < 1e-7)


def test_the_directions_keep_balance_and_stress_and_are_orthonormal(net, sl):
    D = sl.directions
    np.testing.assert_allclose(D.T @ D, np.eye(2), atol=1e-12)
    M = np.vstack([yielding.force_balance_matrix(net).toarray(), yielding.stress_rows(net).toarray()])
    assert np.abs(M @ D).max() < 1e-9


def test_equals_the_construction_of_fig4_on_a_small_packing(net, ys):
    """Known answer: the slice is reproduced bit for bit from a pair interval and the vertex,
    and from the same seed (the RNG only picks the two directions)."""
    a = yielding.force_space_slice(net, ys, 5, rng=7)
    b = yielding.force_space_slice(net, (ys.tau_min, ys.tau_max), 5, vertex=ys.f_max,
                                   rng=np.random.default_rng(7))
    for x, y in ((a.tau, b.tau), (a.vertices, b.vertices), (a.rms_radius, b.rms_radius),
                 (a.offsets, b.offsets), (a.directions, b.directions)):
        np.testing.assert_array_equal(x, y)
    hull = yielding.force_space(net, a.tau_0, interval=ys).hull
    D, res = fixed_stress_directions(net, np.asarray(hull.free, bool), np.random.default_rng(7))
    np.testing.assert_array_equal(D, a.directions)
    assert res == a.residual
    # the numbers of the polygon construction as it stood in paper_figs.fig4 (its
    # force_space_slice on this packing, 5 cuts, rng 7), which this one replaced
    assert a.offsets.tolist() == [0, 11, 19, 27, 35, 36]
    np.testing.assert_allclose(a.rms_radius, [2.479152947687399, 2.08226566298639, 1.4427326770401865,
                                              0.7213663385200935, 0.0], rtol=1e-10)
    np.testing.assert_allclose(a.tau, [0.0, 0.08761910401020592, 0.17523820802041185,
                                       0.2628573120306178, 0.3504764160408237], rtol=1e-12)


def test_tau_0_is_the_middle_when_zero_is_outside(net, ys):
    lo, hi = 0.25 * ys.tau_max, ys.tau_max
    # an interval that excludes 0 (trusted as given): tau_0 is its middle
    s = yielding.force_space_slice(net, (lo, hi), 3, vertex=ys.f_max, rng=0)
    assert s.tau_0 == 0.5 * (lo + hi) and s.tau[1] == pytest.approx(0.5 * (s.tau_0 + hi))


@pytest.mark.parametrize("kwargs, error, match", [
    (dict(interval=(0.0, 0.3)), InvalidStressError, "needs the optimal network at tau_max"),
    (dict(interval=(0.3, 0.3), vertex="ones"), InvalidStressError, "is a single point"),
    (dict(vertex=np.ones(3)), InvalidStressError, r"vertex must have shape \(\d+,\); got \(3,\)"),
    (dict(n_cuts=1), InvalidOptionError, r"n_cuts must be an integer >= 2; got 1"),
    (dict(n_cuts=2.5), InvalidOptionError, r"n_cuts must be an integer >= 2; got 2.5"),
])
def test_bad_input_is_named(net, ys, kwargs, error, match):
    args = dict(interval=ys, n_cuts=3)
    args.update(kwargs)
    if isinstance(args.get("vertex"), str):
        args["vertex"] = ys.f_max
    with pytest.raises(error, match=match):
        yielding.force_space_slice(net, **args)


def test_polygon_of_a_square_and_an_empty_set():
    a = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
    sq = slice_polygon(a, np.ones(4))
    assert sorted(map(tuple, np.round(sq, 12).tolist())) == [(-1, -1), (-1, 1), (1, -1), (1, 1)]
    assert slice_polygon(a, np.array([1.0, -2.0, 1.0, 1.0])).shape == (0, 2)   # x >= 2 and x <= 1


def test_rms_radius_of_a_square_and_a_point():
    sq = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    # square of side 2: the second moment about the centre is (a^2 + a^2)/12 with a = 2
    assert polygon_rms_radius(sq) == pytest.approx(math.sqrt(8 / 12))
    assert polygon_rms_radius(np.zeros((1, 2))) == 0.0
