"""Sparse projector route: factorised P = I - M^T (M M^T)^{-1} M.

The sparse and dense routes consume the random stream identically (dense with
``direction="projector"`` or ``"sparse"``, with or without a hull basis), so
for the same seed they must give the same chain to round-off; polytope billiards have zero Lyapunov exponent (flat
walls), so round-off differences grow only slowly along a chain.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from polytope.errors import SamplingError
from polytope.sampling.kernels import billiard as bmod
from polytope.sampling.kernels.billiard import BilliardKernel
from polytope.sparse_factor import SparseProjector

from test_billiard import assert_within, cube, geom_from_standard_form, random_polytope


def sparse_polytope(n=60, m=20, seed=1):
    """Force-space-like: 3 non-zeros per column plus one dense (sum) row."""
    r = np.random.default_rng(seed)
    rows = np.concatenate([r.choice(m - 1, 3, replace=False) + 1 for _ in range(n)])
    cols = np.repeat(np.arange(n), 3)
    A = sp.coo_array((r.standard_normal(3 * n), (rows, cols)), shape=(m, n)).toarray()
    A[0] = r.uniform(0.5, 1.5, n)
    xf = r.uniform(0.5, 1.5, n)
    return A, A @ xf


def test_projector_matches_dense():
    A, b = sparse_polytope()
    spj = SparseProjector(sp.csr_array(A), b)
    Q = sla.null_space(A)
    P = Q @ Q.T
    v = np.random.default_rng(0).standard_normal(A.shape[1])
    assert np.allclose(spj.project(v), P @ v, atol=1e-12, rtol=0)
    for i in (0, 7, A.shape[1] - 1):
        assert np.allclose(spj.column(i), P[:, i], atol=1e-12, rtol=0)
    r = np.random.default_rng(1).standard_normal(A.shape[0])
    MMT = sp.csc_array(A @ A.T)
    assert np.allclose(spj.solve(r), spla.spsolve(MMT, r), rtol=1e-10, atol=1e-12)
    assert spj.solve_residual < 1e-12
    x = np.random.default_rng(2).uniform(size=A.shape[1])
    xs, corr = spj.resync(x)
    assert np.abs(A @ xs - b).max() < 1e-12 * max(1, np.abs(b).max())
    assert corr > 0


def xspace(geom):
    """The same polytope without its basis (what a sparse hull gives the sampler)."""
    return dataclasses.replace(geom, Q=None, dim=geom.D)


#: (label, geometry without basis?, options): every billiard route that draws
#: P g / |P g| directions, which consume the random stream as the sparse route
ROUTES = [
    ("dense-projector", False, dict(route="dense", direction="projector")),
    ("hybrid", False, dict(route="dense", direction="sparse")),
    ("x-space hybrid", True, dict(route="dense")),
    ("x-space dense-projector", True, dict(route="dense", direction="projector")),
    ("x-space sparse", True, dict(route="sparse")),
]


@pytest.mark.parametrize("maker", [sparse_polytope, random_polytope])
@pytest.mark.parametrize("label, no_basis, opts", ROUTES, ids=[r[0] for r in ROUTES])
def test_same_chain_as_sparse(maker, label, no_basis, opts):
    """Dense, hybrid-dense and sparse billiards: the same chain to round-off for a seed."""
    A, b = maker()
    geom = geom_from_standard_form(A, b)
    ks = BilliardKernel(geom, tune=False, route="sparse")
    kd = BilliardKernel(xspace(geom) if no_basis else geom, tune=False, **opts)
    assert ks.route == "sparse" and kd.route == opts["route"]
    n = geom.n_free
    xd, xs = geom.center.copy(), geom.center.copy()
    od, os_ = np.empty((300, n)), np.empty((300, n))
    cd = kd.run(xd, 300, 1, np.random.default_rng(5), od)
    cs = ks.run(xs, 300, 1, np.random.default_rng(5), os_)
    assert cd["bounces"] == cs["bounces"] and cd["bounces"] > 1000
    scale = np.abs(od).max()
    assert np.abs(od - os_).max() < 1e-9 * scale
    for o in (od, os_):
        assert o.min() >= 0 and np.abs(o @ A.T - b).max() < 1e-11 * np.abs(b).max()


def test_route_labels():
    geom = geom_from_standard_form(*sparse_polytope())
    labels = {(False, "auto"): "dense", (True, "auto"): "hybrid", (False, "sparse"): "sparse",
              (True, "sparse"): "sparse"}
    for (no_basis, route), want in labels.items():
        k = BilliardKernel(xspace(geom) if no_basis else geom, tune=False, route=route)
        assert k.route_label == want
        x = geom.center.copy()
        info = k.run(x, 2, 1, np.random.default_rng(0), np.empty((2, geom.n_free)))
        assert info["billiard_route"] == want


def test_projector_from_factor_matches_basis():
    """Without a basis the dense P is built from the factor: equal to Q Q^T."""
    A, b = sparse_polytope()
    geom = geom_from_standard_form(A, b)
    _, P, pdiag, _ = bmod.dense_route_arrays(xspace(geom), "float64")
    Q = np.asarray(geom.Q)
    assert np.abs(P - Q @ Q.T).max() < 1e-12
    assert np.array_equal(pdiag, np.diagonal(P))


def test_projector_blocks_invariant(monkeypatch):
    """Blocks of a few columns (several solve_many calls) give the same P."""
    geom = xspace(geom_from_standard_form(*sparse_polytope()))
    _, P1, _, _ = bmod.dense_route_arrays(geom, "float64")
    monkeypatch.setattr(bmod, "P_BLOCK_DOUBLES", 7 * 2 * (geom.n_free + geom.A_red.shape[0]))
    assert bmod.p_block(geom.n_free, geom.A_red.shape[0]) == 7
    g2 = xspace(geom_from_standard_form(*sparse_polytope()))
    _, P2, _, _ = bmod.dense_route_arrays(g2, "float64")
    assert np.abs(P1 - P2).max() < 1e-14


def test_direction_basis_needs_a_basis():
    geom = xspace(geom_from_standard_form(*cube(3)))
    with pytest.raises(SamplingError, match="direction='basis'.*billiard"):
        BilliardKernel(geom, route="dense", direction="basis")


def test_sparse_route_cube_moments():
    D = 4
    A, b = cube(D)
    geom = geom_from_standard_form(A, b)
    k = BilliardKernel(geom, tune=False, route="sparse")
    x = geom.center.copy()
    out = np.empty((10000, 2 * D))
    k.run(x, 10000, 1, np.random.default_rng(3), out)
    X = out[:, :D]
    assert_within(X, np.full(D, 0.5))
    assert_within((X - 0.5) ** 2, np.full(D, 1 / 12))


def test_auto_route_by_size(monkeypatch):
    """float64 up to DENSE_MAX_BYTES, float32 above it, sparse when float32 does not fit."""
    from polytope import memory

    A, b = sparse_polytope()
    geom = geom_from_standard_form(A, b)

    def chosen():
        k = BilliardKernel(geom, tune=False)
        return k.route, k.options["p_dtype"]

    assert chosen() == ("dense", "float64")
    n = A.shape[1]
    monkeypatch.setattr(bmod, "DENSE_MAX_BYTES", 8.0 * n * n - 1)
    assert chosen() == ("dense", "float32")
    need32 = bmod.dense_bytes(geom, "float32")[1]
    try:
        memory.set_limit(need32 - 1)
        assert chosen() == ("sparse", "float64")
        memory.set_limit(need32)
        assert chosen() == ("dense", "float32")
    finally:
        memory.set_limit(None)
    monkeypatch.setattr(bmod, "DENSE_MAX_BYTES", 8.0 * n * n)
    assert chosen() == ("dense", "float64")


def test_rank_deficient_named():
    A, b = sparse_polytope()
    A2 = np.vstack([A, A[1] + A[2]])
    with pytest.raises(SamplingError, match="full row rank"):
        SparseProjector(sp.csr_array(A2), np.append(b, b[1] + b[2]))


def test_bad_b_named():
    A, b = sparse_polytope()
    with pytest.raises(SamplingError, match=r"b must have shape \(\d+,\); got"):
        SparseProjector(sp.csr_array(A), b[:-1])


def test_sparse_refuses_rounding():
    A, b = cube(3)
    geom = dataclasses.replace(geom_from_standard_form(A, b), T=np.eye(3))
    with pytest.raises(SamplingError, match="rounding"):
        BilliardKernel(geom, route="sparse")
