"""Streaming observables against direct computation on kept samples."""

import numpy as np
import pytest

from polytope.errors import SamplingError
from polytope.polytope import Polytope
from polytope.sampling import LabelHistogram, LabelMean, Threshold, sample
from polytope.sampling.observables import BatchMeans, Moments


def test_moments_chan_merge():
    rng = np.random.default_rng(0)
    X = rng.standard_normal((1001, 5)) * 3 + 7
    m = Moments(5)
    for blk in np.array_split(X, 13):
        m.update(blk)
    assert m.count == 1001
    assert np.allclose(m.mean, X.mean(0), rtol=0, atol=1e-12)
    assert np.allclose(m.var, X.var(0, ddof=1), rtol=1e-12)
    a, b = Moments(5), Moments(5)
    a.update(X[:300])
    b.update(X[300:])
    ab = a.merge(b)
    assert np.allclose(ab.var, X.var(0, ddof=1), rtol=1e-12)


def test_batch_means_doubling_is_exact():
    rng = np.random.default_rng(1)
    Y = rng.standard_normal((1000, 2))
    b = BatchMeans(2, max_batches=4)
    for blk in np.array_split(Y, 7):
        b.update(blk)
    # batches stay within [4, 8) complete ones of a power-of-2 size
    assert 4 <= b.nb < 8 and b.size & (b.size - 1) == 0
    full = b.nb * b.size
    ref = Y[:full].reshape(b.nb, b.size, 2).mean(1)
    assert np.allclose(b.batch_means(), ref)
    assert b.cur_n == 1000 - full


def _triangle_run(obs, method="chr", **kw):
    # a triangle in R^4 with an implicit zero (x3 = 0)
    A = np.array([[1.0, 1.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
    P = Polytope(A, np.array([2.0, 0.0]))
    return P, sample(P, method, n_steps=3000, observables=obs, keep_samples=True, rng=4, **kw)


@pytest.mark.parametrize("method", ["chr", "har", "ball"])
def test_observables_match_kept_samples(method):
    labels = np.array([0, 1, 1, 2])
    edges = np.linspace(0.2, 1.8, 9)  # values below 0.2 and above 1.8 exist
    obs = [LabelHistogram(labels, edges, name="h"), LabelMean(labels, name="lm"),
           Threshold(0.5, name="thr")]
    P, res = _triangle_run(obs, method)
    S = res.samples.reshape(-1, 4)
    n_tot = S.shape[0]
    h = res.observables["h"]
    assert h.n_samples == n_tot
    for lab in range(3):
        v = S[:, labels == lab].ravel()
        cnt, _ = np.histogram(v, edges)
        assert np.array_equal(h.counts[lab], cnt)
        assert h.underflow[lab] == np.sum(v < edges[0])
        assert h.overflow[lab] == np.sum(v > edges[-1])
        dens = cnt / (n_tot * np.sum(labels == lab) * np.diff(edges))
        assert np.allclose(h.density[lab], dens)
    lm = res.observables["lm"]
    direct = np.array([S[:, labels == k].mean(axis=1).mean() for k in range(3)])
    assert np.allclose(lm.mean, direct, rtol=1e-12, atol=1e-12)
    assert lm.stderr[2] == 0 and np.all(lm.stderr[:2] > 0)
    thr = res.observables["thr"]
    assert thr.mean == pytest.approx(np.mean((S < 0.5).sum(axis=1)), rel=1e-12)
    assert np.allclose(res.mean, S.mean(0), atol=1e-12)
    assert np.allclose(res.var, S.var(0, ddof=1), rtol=1e-10, atol=1e-15)


def test_label_mean_error_is_honest():
    # x_0 of the triangle sum x = 2: E x_0 = 2/3; the reported batch-means
    # error should cover the truth at 4 sigma
    labels = np.array([0, 1, 1, 2])
    P, res = _triangle_run([LabelMean(labels, name="lm")], "chr")
    lm = res.observables["lm"]
    assert abs(lm.mean[0] - 2 / 3) <= 4 * lm.stderr[0]
    assert abs(lm.mean[1] - 2 / 3) <= 4 * lm.stderr[1]


def test_observable_validation():
    P = Polytope(np.ones((1, 3)), np.ones(1))
    with pytest.raises(SamplingError, match="length n=3"):
        sample(P, observables=[LabelMean(np.array([0, 1]), name="x")], n_steps=10)
    with pytest.raises(SamplingError, match="edges"):
        sample(P, observables=[LabelHistogram(np.array([0, 1, 1]), np.array([1.0, 0.0]))], n_steps=10)
    with pytest.raises(SamplingError, match="unique"):
        sample(P, observables=[Threshold(0.1), Threshold(0.2)], n_steps=10)
    with pytest.raises(SamplingError, match="observables"):
        sample(P, observables=["nope"], n_steps=10)


def test_memory_of_state_is_bounded():
    # n = 2560 coordinates, 64 labels x 100 bins: accumulator memory per chain
    from polytope.sampling.observables import _HistAcc, _LabelMeanAcc

    n = 2560
    free = np.ones(n, bool)
    labels = np.arange(n) % 64
    h = _HistAcc(LabelHistogram(labels, np.linspace(0, 5, 101)), free, n)
    lm = _LabelMeanAcc(LabelMean(labels), free, n)
    nbytes = h.stream.bm.sums.nbytes + lm.M.nbytes + lm.stream.bm.sums.nbytes
    assert nbytes < 20e6  # well below 1 GB for 4 chains plus moments (O(n))
