"""Rows of a thin slab kept well conditioned in the walk's metric (polytope.sparse_factor.conditioned_rows).

A slab ``{x >= 0 : sum_face x = 1, sum_face x + w . y = 1 + delta}`` is the product of a
simplex of size one (the "face") and a simplex of size ``delta`` (the transversal part):
written with these two rows, whose difference vanishes on the face, the Gram matrix of
the rows in the metric of the centre has an eigenvalue ``O(delta^2)``, as the slice of a
force space near its optimal face has through LP duality. Its moments are known exactly.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from polytope import Polytope, sample
from polytope.sparse_factor import SparseProjector, conditioned_rows


def _slab(k: int, w: np.ndarray, delta: float):
    """The slab of the module docstring; ``k`` face coordinates, ``len(w)`` transversal ones."""
    m = len(w)
    A = np.zeros((2, k + m))
    A[0, :k] = 1.0
    A[1, :k] = 1.0
    A[1, k:] = w
    return A, np.array([1.0, 1.0 + delta])


def _dirichlet_var(m: int) -> float:
    """Variance of one coordinate of the uniform distribution on ``{y >= 0, sum y = 1}`` (m coordinates)."""
    return (m - 1) / (m * m * (m + 1))


def _gram_cond(A, s) -> float:
    As = sp.csr_array(A) @ sp.diags_array(s)
    As = As.toarray()
    As /= np.linalg.norm(As, axis=1)[:, None]
    lam = np.linalg.eigvalsh(As @ As.T)
    return float(lam[-1] / lam[0])


def test_conditioned_rows_same_solution_set_and_well_conditioned():
    k, w, delta = 5, np.array([1.0, 2.0, 0.5, 3.0]), 1e-7
    A, b = _slab(k, w, delta)
    s = np.r_[np.full(k, 1.0 / k), delta / (w * len(w))]       # the centre's coordinates
    assert _gram_cond(A, s) > 1e10
    A2, b2, n_modes = conditioned_rows(A, b, s)
    assert n_modes == 1
    A2 = A2.toarray()
    # the same solution set: the same row space, and the slab's centre solves both. The
    # replaced row is normalised to unit norm in the metric (slab thickness O(1) in its
    # units); b holds delta to 1e-16 absolutely, so to 1e-16 / delta in those units
    assert np.linalg.matrix_rank(np.vstack([A, A2]), tol=1e-12) == 2
    np.testing.assert_allclose(A2 @ s, b2, rtol=0, atol=100 * np.finfo(float).eps / delta)
    As2 = A2 * s[None, :]
    lam = np.linalg.eigvalsh(As2 @ As2.T)
    assert lam[-1] / lam[0] < 10.0
    # rows already well conditioned are only scaled to unit norm
    A3, b3, n3 = conditioned_rows(A, b)
    assert n3 == 0
    np.testing.assert_allclose(np.linalg.norm(A3.toarray(), axis=1), 1.0)


def test_projector_of_conditioned_rows_is_solvable_where_the_raw_rows_fail():
    k, w, delta = 5, np.array([1.0, 2.0, 0.5, 3.0]), 1e-7
    A, b = _slab(k, w, delta)
    s = np.r_[np.full(k, 1.0 / k), delta / (w * len(w))]
    with pytest.raises(Exception, match="numerically singular"):
        SparseProjector(sp.csr_array(A) @ sp.diags_array(s), b)
    A2, b2, _ = conditioned_rows(A, b, s)
    P = SparseProjector(sp.csr_array(A2) @ sp.diags_array(s), b2)
    assert P.solve_residual < 1e-12


@pytest.mark.parametrize("delta", [1e-3, 1e-6])
def test_thin_slab_moments_exact(delta):
    """The Dikin-rounded walk on the slab reproduces the product of simplices' variances."""
    k, w = 6, np.array([1.0, 2.0, 0.5, 3.0, 1.5])
    A, b = _slab(k, w, delta)
    r = sample(Polytope(A, b), method="billiard", rounding="dikin", n_steps=4000, chains=4, rng=11)
    assert r.converged
    m = len(w)
    var = np.r_[np.full(k, _dirichlet_var(k)), (delta / w) ** 2 * _dirichlet_var(m)]
    L2 = 2.0 * var.sum()            # E|X - X'|^2 of two independent points
    # the face's part dominates L^2; the transversal part is checked on its own coordinates
    assert abs(r.mean_sq_distance - L2) < 5 * r.mean_sq_distance_stderr
    # and the transversal coordinates on their own, within 5 standard errors at the run's ESS:
    # a variance to sqrt(2 / ESS) relatively, a mean to sqrt(var / ESS)
    assert r.var is not None
    np.testing.assert_allclose(r.var[k:] / var[k:], 1.0, atol=5 * np.sqrt(2.0 / r.ess))
    assert np.all(np.abs(r.mean[k:] - delta / (m * w)) < 5 * np.sqrt(var[k:] / r.ess))


def test_near_yield_slab_of_a_packing_has_a_solvable_metric_projector():
    """N = 256 at 1 - tau/tau_m = 1e-5: in the centre's metric the raw rows' Gram matrix is
    singular to working precision (the reduced-cost row of the yield LP); the walk's rows are not."""
    from polytope.sampling import build_geometry
    from polytope.sampling.rounding import dikin_metric
    from yielding import contact_network, force_space, generate_packing, yield_stress

    net = contact_network(generate_packing(256, z=5.0, rng=1))
    F = force_space(net, (1.0 - 1e-5) * yield_stress(net).tau_max)
    geom = build_geometry(F)
    xc, _ = dikin_metric(geom, spread=False)
    raw = sp.csr_array(geom.A_red) @ sp.diags_array(np.asarray(xc))
    with pytest.raises(Exception, match="numerically singular"):
        SparseProjector(raw, geom.b_red)
    g = geom.with_metric(xc).scaled
    P = SparseProjector(g.A_red, g.b_red)
    assert P.solve_residual < 1e-10
    # the scaled rows describe the same hull: the centre (y = 1) solves them
    np.testing.assert_allclose(g.A_red @ np.ones(g.n_free), g.b_red, rtol=0, atol=1e-8)


def test_continued_state_is_checked_against_the_walk_drift_not_a_start_tolerance():
    """A chain's stored last point carries the drift since its last re-sync: a continuation
    accepts it up to ``STATE_TOL`` and refuses a state that is really off the polytope."""
    import dataclasses

    from polytope.errors import StartPointError
    from polytope.sampling.starts import STATE_TOL

    A, b = _slab(4, np.array([1.0, 2.0, 3.0]), 0.1)
    P = Polytope(A, b)
    quiet = pytest.warns(Warning)               # short runs: not converged, and say so
    with quiet:
        r = sample(P, method="billiard", n_steps=50, chains=2, rng=3)
    off = np.zeros(P.n)
    off[0] = 1.0                                   # moves row 0 and row 1 by the same amount
    for shift, ok in ((0.1 * STATE_TOL, True), (100 * STATE_TOL, False)):
        st = dataclasses.replace(r.state, x=np.asarray(r.state.x) + shift * off)
        if ok:
            with pytest.warns(Warning):
                assert sample(P, method="billiard", n_steps=20, state=st).n_steps == 20
        else:
            with pytest.raises(StartPointError, match="outside the polytope"):
                sample(P, method="billiard", n_steps=20, state=st)
