"""Face rounding near the end of a functional's range, and its use near yield."""

import warnings

import numpy as np
import pytest

from polytope import Polytope, sample
from polytope.errors import SamplingError
from polytope.sampling import build_geometry
from polytope.sampling.face_rounding import (face_directions, face_rounding, face_starts,
                                             transversal_scale)


def thin_prism(delta):
    """{(x1, s1, x2, x3) >= 0 : x1 + s1 = 1, x2 + x3 = delta}: a 1 x (delta sqrt 2) rectangle.

    It is the slice at ``t = 1 - delta`` of ``x2 + x3 + w = 1`` by the
    functional ``w``; at ``t = 1`` the slice is the face ``x2 = x3 = 0``
    (direction: x1 against s1).
    """
    A = np.array([[1.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 1.0]])
    return Polytope(A, np.array([1.0, delta]))


FACE_SUPPORT = np.array([True, True, False, False])


def test_face_directions_support_and_basis_agree():
    g = build_geometry(thin_prism(1e-3))
    U = face_directions(g, support=FACE_SUPPORT)
    assert U.shape == (2, 1)
    d = g.Q @ U[:, 0]
    assert np.allclose(np.abs(d), [2 ** -0.5, 2 ** -0.5, 0, 0], atol=1e-12)
    Ub = face_directions(g, basis=np.array([[1.0], [-1.0], [0.0], [0.0]]))
    assert np.allclose(np.abs(U.T @ Ub), 1.0)


def test_face_directions_bad_input():
    g = build_geometry(thin_prism(1e-3))
    with pytest.raises(SamplingError, match="exactly one"):
        face_directions(g)
    with pytest.raises(SamplingError, match="bool array"):
        face_directions(g, support=np.ones(3, bool))
    with pytest.raises(SamplingError, match="leaves the slice"):
        face_directions(g, basis=np.array([[1.0], [1.0], [0.0], [0.0]]))


def test_face_rounding_is_well_formed():
    rng = np.random.default_rng(0)
    D, k = 7, 3
    U, _ = np.linalg.qr(rng.standard_normal((D, k)))
    A = rng.standard_normal((k, k))
    S = A @ A.T + np.eye(k)
    T = face_rounding(type("G", (), {"D": D})(), U, 0.01, S)
    assert T.shape == (D, D) and np.all(np.isfinite(T))
    assert np.allclose(T, T.T)
    ev = np.sort(np.linalg.eigvalsh(T))
    scale = np.abs(U @ S @ U.T + 0.01 * (np.eye(D) - U @ U.T)).max()
    # D - k eigenvalues eps, k those of S, all divided by the same scale
    assert np.allclose(ev[:D - k], 0.01 / scale)
    assert np.allclose(ev[D - k:], np.sort(np.linalg.eigvalsh(S)) / scale)
    # directions in the face's span are mapped into it
    assert np.allclose((np.eye(D) - U @ U.T) @ T @ U, 0, atol=1e-12)


def test_face_rounding_bad_input():
    g = type("G", (), {"D": 3})()
    U = np.eye(3)[:, :1]
    with pytest.raises(SamplingError, match="eps"):
        face_rounding(g, U, 0.0, 1.0)
    with pytest.raises(SamplingError, match="orthonormal"):
        face_rounding(g, 2 * U, 0.1, 1.0)
    with pytest.raises(SamplingError, match="extent"):
        face_rounding(g, U, 0.1, np.ones((2, 2)))
    with pytest.raises(SamplingError, match="shape"):
        face_rounding(g, np.eye(2)[:, :1], 0.1, 1.0)


def test_face_starts_inside_and_dispersed():
    P = thin_prism(1e-4)
    g = build_geometry(P)
    U = face_directions(g, support=FACE_SUPPORT)
    X = face_starts(P, g, U, 6, rng=1)
    assert X.shape == (6, 4)
    assert all(P.contains(x) for x in X)
    assert np.ptp(X[:, 0]) > 0.2           # spread along the face (length 1) ...
    assert np.ptp(X[:, 2]) < 1e-3          # ... not across it (width 1e-4)


def test_transversal_scale_of_uniform_segment():
    # uniform points of the transversal segment x2 + x3 = delta: sd delta / sqrt(6) per coordinate,
    # i.e. delta sqrt(2) / sqrt(12) along the segment
    delta = 1e-3
    P = thin_prism(delta)
    g = build_geometry(P)
    U = face_directions(g, support=FACE_SUPPORT)
    rng = np.random.default_rng(0)
    u = rng.uniform(0, delta, 20000)
    X = np.column_stack([np.full_like(u, 0.5), np.full_like(u, 0.5), u, delta - u])
    eps = transversal_scale(g, U, X[:, g.free])
    assert eps == pytest.approx(delta * np.sqrt(2 / 12), rel=0.03)


def thin_rhombus(delta):
    """The rhombus |y| <= delta (1 - |x|) as {A z = b, z >= 0}, z = (x + 1, y + delta, 4 slacks).

    Its Chebyshev centre is unique (the origin) and, as delta -> 0, it
    collapses onto the segment y = 0 (the face, direction x).
    """
    # rows: +-y +- delta x <= delta, in z = (u, w, s1..s4), x = u - 1, y = w - delta
    A, b = [], []
    for i, (sy, sx) in enumerate(((1, 1), (1, -1), (-1, 1), (-1, -1))):
        row = np.zeros(6)
        row[0], row[1], row[2 + i] = sx * delta, sy, 1.0
        A.append(row)
        b.append(delta + sx * delta + sy * delta)
    return Polytope(np.array(A), np.array(b))


@pytest.mark.parametrize("method", ["billiard", "chr"])
def test_rounded_sampler_exact_mean_on_thin_rhombus(method):
    # exact: mean (x, y) = 0 by symmetry, var x = 1/6, var y = delta^2/6, cov 0; the four
    # slacks delta -+ y -+ delta x have variance delta^2/3 each
    delta = 1e-4
    P = thin_rhombus(delta)
    g = build_geometry(P)
    d = np.array([1.0, 0.0, -delta, delta, -delta, delta])      # the face's direction (x)
    U = face_directions(g, basis=d[:, None])
    T = face_rounding(g, U, delta / 6 ** 0.5, 1 / 6 ** 0.5)
    X = face_starts(P, g, U, 4, rng=2)
    res = sample(P, method, rounding=T, state=X, n_steps=4000, burn_in=200, rng=3)
    assert res.converged
    exact = np.array([1.0, delta, delta, delta, delta, delta])
    assert np.all(np.abs(res.mean - exact) <= 5 * res.mean_stderr)
    msd = 2 * (1 / 6 + delta ** 2 / 6 + 4 * delta ** 2 / 3)
    assert abs(res.mean_sq_distance - msd) <= 5 * res.mean_sq_distance_stderr


def test_rounded_billiard_on_a_slab_whose_centre_is_not_unique():
    """[0, 1] x [0, delta]: every (x, delta/2) with delta/2 <= x <= 1 - delta/2 is a Chebyshev
    centre; the trajectories are scaled by the inradius of the *rounded* body, not by the
    distance of whichever centre the LP returned (near an end: far too short)."""
    delta = 1e-4
    P = Polytope(np.array([[1.0, 1, 0, 0], [0, 0, 1, 1]]), np.array([1.0, delta]))
    g = build_geometry(P)
    U = face_directions(g, basis=np.array([[1.0], [-1.0], [0.0], [0.0]]))
    T = face_rounding(g, U, delta / 12 ** 0.5, 1 / 12 ** 0.5)
    X = face_starts(P, g, U, 4, rng=2)
    res = sample(P, "billiard", rounding=T, state=X, n_steps=4000, burn_in=200, rng=3)
    assert res.converged
    exact = np.array([0.5, 0.5, delta / 2, delta / 2])
    assert np.all(np.abs(res.mean - exact) <= 5 * res.mean_stderr)
    msd = 2 * (2 / 12 + 2 * delta ** 2 / 12)
    assert abs(res.mean_sq_distance - msd) <= 5 * res.mean_sq_distance_stderr


def test_unrounded_walk_fails_on_thin_rhombus():
    # the same run without the map: the face direction does not mix (the test above is not trivial)
    delta = 1e-4
    P = thin_rhombus(delta)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = sample(P, "billiard", n_steps=4000, burn_in=200, rng=3, rounding=None)
    assert not res.converged


def test_the_default_rounding_chooses_the_dikin_map_on_a_slab_and_none_on_a_square():
    # rounding="auto" (the default): the thin rhombus is a slab (Dikin axes spread ~1e4): rounded,
    # and the same run as rounding="dikin" exactly; a square is round: the run of rounding=None
    P = thin_rhombus(1e-4)
    auto = sample(P, "billiard", n_steps=4000, burn_in=200, rng=3)
    dikin = sample(P, "billiard", n_steps=4000, burn_in=200, rng=3, rounding="dikin")
    assert auto.counters["rounding"].startswith("auto: dikin") and auto.converged
    np.testing.assert_array_equal(auto.mean, dikin.mean)
    sq = Polytope(np.array([[1.0, 0.0, 1.0, 0.0], [0.0, 1.0, 0.0, 1.0]]), np.ones(2))   # [0, 1]^2 with slacks
    a = sample(sq, "billiard", n_steps=2000, rng=4)
    b = sample(sq, "billiard", n_steps=2000, rng=4, rounding=None)
    assert a.counters["rounding"].startswith("auto: none (axis spread 1")
    np.testing.assert_array_equal(a.mean, b.mean)


@pytest.mark.slow
def test_near_yield_setup_agrees_with_default_walk_on_small_packing():
    import yielding
    from yielding.near_yield import face_at_yield, near_yield_setup

    net = yielding.contact_network(yielding.generate_packing(64, z=5.5, rng=1))
    ys = yielding.yield_stress(net)
    face = face_at_yield(net)
    assert face.face.dim > 0          # the case the rounding is for
    tau = 0.99 * ys.tau_max
    setup = near_yield_setup(net, tau, interval=ys, face=face, rng=0)
    P = setup["P"]
    assert setup["rounding"].shape == (P.dim, P.dim)
    assert all(P.contains(x) for x in setup["state"])
    face_run = sample(**setup, n_steps=3000, rng=1)
    default = sample(yielding.force_space(net, tau, interval=ys), "billiard", n_steps=3000, rng=1)
    assert face_run.converged and default.converged
    diff = face_run.mean_sq_distance - default.mean_sq_distance
    assert abs(diff) <= 5 * np.hypot(face_run.mean_sq_distance_stderr, default.mean_sq_distance_stderr)


def test_near_yield_setup_bad_input():
    import yielding
    from yielding.errors import InfeasibleStressError, InvalidOptionError
    from yielding.near_yield import near_yield_setup

    net = yielding.contact_network(yielding.generate_packing(64, z=5.0, rng=1))
    ys = (-0.3, 0.35)
    with pytest.raises(InvalidOptionError, match="chains"):
        near_yield_setup(net, 0.1, interval=ys, chains=0)
    with pytest.raises(InfeasibleStressError, match="end point"):
        near_yield_setup(net, 0.35, interval=ys)


def test_below_the_vertex_gap_L_is_linear_in_eps_and_beyond_it_not():
    """N = 64, z = 4.5: the yield vertex's cone gap (LP) predicts where L / eps stops being
    constant; sampled L at 0.1 and 0.9 of the gap agree within 4 sigma, at 3 gaps L / eps is
    more than 5 sigma lower (the slice has met the next vertex)."""
    import numpy as np
    from polytope import sample
    from yielding import contact_network, force_space, generate_packing, yield_stress
    from yielding.near_yield import vertex_gap

    net = contact_network(generate_packing(64, z=4.5, rng=1))
    ys = yield_stress(net)
    g = vertex_gap(net, interval=ys)
    assert 0.0 < g.eps_gap < 0.1
    ratio = {}
    for f in (0.1, 0.9, 3.0):
        eps = f * g.eps_gap
        r = sample(force_space(net, (1 - eps) * ys.tau_max), rounding="dikin", target_rel_error=0.01,
                   time_budget=120, rng=2)
        assert r.converged
        ratio[f] = (r.L / eps, r.L_stderr / eps)
    (a, sa), (b, sb), (c, sc) = ratio[0.1], ratio[0.9], ratio[3.0]
    assert abs(a - b) < 4 * np.hypot(sa, sb)
    assert b - c > 5 * np.hypot(sb, sc)


def test_vertex_gap_refuses_a_face_that_is_not_a_vertex():
    from polytope.errors import LPError
    from yielding import contact_network, generate_packing, yield_stress
    from yielding.near_yield import face_at_yield, vertex_gap

    net = contact_network(generate_packing(64, z=6.0, rng=2))
    assert face_at_yield(net).face.dim > 0
    with pytest.raises(LPError, match="UNBOUNDED"):
        vertex_gap(net, interval=yield_stress(net))
