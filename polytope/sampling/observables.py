"""Streaming observables of a sampling run.

The driver feeds every chain's kept samples in blocks ``X (k, n_free)`` to
accumulators that hold only summary statistics, so memory does not grow with
the run length (never all samples unless ``keep_samples=True``):

- :class:`Moments` (always on): count, mean and M2 per coordinate, blocks
  merged with Chan et al.'s pairwise update (Chan, Golub & LeVeque 1983,
  doi:10.1080/00031305.1983.10483115).
- :class:`BatchMeans`: batch means with batch doubling (at most
  ``2 * max_batches`` batches per chain, Flegal & Jones 2010,
  doi:10.1214/10-AOS735) for standard errors.
- Optional, passed as ``observables=`` to :func:`polytope.sampling.sample`:
  :class:`LabelHistogram`, :class:`LabelMean`, :class:`Threshold`.

Labels are given on all ``n`` coordinates; coordinates that are zero on the
whole polytope (implicit equalities) count as exact zeros.

Memory: the largest state is the histogram's batch store, ``2 * MAX_BATCHES *
n_labels * (n_bins + 2)`` doubles per chain, whatever the run length.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from polytope.errors import SamplingError
from polytope.validation import check_array

from .diagnostics import batch_means_stderr
from .result import HistogramResult, LabelMeanResult, ThresholdResult

__all__ = ["Moments", "BatchMeans", "LabelHistogram", "LabelMean", "Threshold",
           "pooled_batch_stderr", "unbiased_variance"]

MAX_BATCHES = 64


class Moments:
    """Running count, mean and M2 of vectors (Chan et al. merge per block).

    Parameters
    ----------
    p : int
        Vector length.
    """

    def __init__(self, p: int):
        self.count = 0
        self.mean = np.zeros(p)
        self.M2 = np.zeros(p)

    def update(self, X: np.ndarray) -> None:
        """Add a block ``X (k, p)``."""
        k = X.shape[0]
        if k == 0:
            return
        mb = X.mean(axis=0)
        M2b = ((X - mb) ** 2).sum(axis=0)
        self._merge(k, mb, M2b)

    def _merge(self, k, mb, M2b):
        n = self.count
        tot = n + k
        delta = mb - self.mean
        self.mean = self.mean + delta * (k / tot)
        self.M2 = self.M2 + M2b + delta**2 * (n * k / tot)
        self.count = tot

    def merge(self, other: "Moments") -> "Moments":
        """Return a new accumulator holding both."""
        out = Moments(self.mean.size)
        out.count, out.mean, out.M2 = self.count, self.mean.copy(), self.M2.copy()
        if other.count:
            out._merge(other.count, other.mean, other.M2)
        return out

    @property
    def var(self) -> np.ndarray:
        """Sample variance (ddof=1); nan for fewer than 2 samples."""
        if self.count < 2:
            return np.full_like(self.mean, np.nan)
        return self.M2 / (self.count - 1)


class BatchMeans:
    """Streaming batch sums with batch doubling.

    Holds between ``max_batches`` and ``2 * max_batches`` complete batches of
    equal length ``size`` (a power of 2) plus one partial batch.  Two chains fed
    the same number of rows have identical ``size`` and batch counts.
    """

    def __init__(self, p: int, max_batches: int = MAX_BATCHES):
        self.B = int(max_batches)
        self.size = 1
        self.sums = np.zeros((2 * self.B, p))
        self.nb = 0
        self.cur = np.zeros(p)
        self.cur_n = 0

    def _maybe_double(self):
        if self.nb == 2 * self.B:
            s = self.sums
            s[: self.B] = s[0::2] + s[1::2]
            s[self.B:] = 0.0
            self.nb = self.B
            self.size *= 2
            # the partial batch keeps accumulating towards the doubled size

    def update(self, Y: np.ndarray) -> None:
        """Add rows ``Y (k, p)`` (one row per kept sample)."""
        k = Y.shape[0]
        i = 0
        while i < k:
            if self.cur_n == 0 and k - i >= self.size:
                nfull = min((k - i) // self.size, 2 * self.B - self.nb)
                blk = Y[i: i + nfull * self.size].reshape(nfull, self.size, -1).sum(axis=1)
                self.sums[self.nb: self.nb + nfull] = blk
                self.nb += nfull
                i += nfull * self.size
                self._maybe_double()
                continue
            r = min(self.size - self.cur_n, k - i)
            self.cur += Y[i: i + r].sum(axis=0)
            self.cur_n += r
            i += r
            if self.cur_n == self.size:
                self.sums[self.nb] = self.cur
                self.nb += 1
                self.cur = np.zeros_like(self.cur)
                self.cur_n = 0
                self._maybe_double()

    def batch_means(self) -> np.ndarray:
        """(nb, p) means of the complete batches."""
        return self.sums[: self.nb] / self.size


#: At most this many batches per chain enter a standard error (pairs of the
#: stored 64-128 are merged): batches must be much longer than the
#: autocorrelation time, and at the driver's stop (ESS ~ 100 per chain) the
#: stored ones are only 2-4 samples long.
POOLED_BATCHES_PER_CHAIN = 16


def pooled_batch_stderr(bms: list, max_per_chain: int = POOLED_BATCHES_PER_CHAIN) -> np.ndarray:
    """Standard error of the grand mean from several chains' :class:`BatchMeans`.

    Batches are brought to a common size (merging consecutive pairs) that
    leaves at most ``max_per_chain`` per chain, then pooled over chains:
    ``sd / sqrt(n_batches)``, the sd about the grand mean (so differences
    between the chains' means count too).

    Notes
    -----
    Batch means estimate the variance of the mean consistently only for
    batches much longer than the integrated autocorrelation time (Flegal &
    Jones 2010, doi:10.1214/10-AOS735); too short ones bias it low, and at
    the driver's stop, where a chain has ~100 effective samples, the 64-128
    stored batches per chain are only a few samples long.  8-16 batches per
    chain (lengths n/16 to n/8, >= 6 autocorrelation times when ESS >= 100
    per chain) trade that bias for noise: with 4 chains the pooled error
    has >= 31 degrees of freedom (its own relative noise <= 13 %).
    """
    size = max(b.size for b in bms)
    while max(b.nb * b.size for b in bms) // size > max_per_chain:
        size *= 2
    pooled = []
    for b in bms:
        bm = b.sums[: b.nb].copy()
        s = b.size
        while s < size:
            h = bm.shape[0] // 2
            bm = bm[0: 2 * h: 2] + bm[1: 2 * h: 2]
            s *= 2
        pooled.append(bm / size)
    return batch_means_stderr(np.concatenate(pooled, axis=0))


def unbiased_variance(moments, batch_means=None) -> tuple[np.ndarray, np.ndarray]:
    r"""Per-coordinate variance of the target, free of the O(1/ESS) bias of MCMC.

    Parameters
    ----------
    moments : sequence of Moments
        One accumulator per chain (the chains' kept samples, ``n_k`` each).
    batch_means : sequence of BatchMeans, optional
        The same chains' batch means; used only for a single chain.

    Returns
    -------
    var : (p,) float
        Estimate of ``sigma_c^2 = Var_pi(x_c)``.
    var_of_mean : (p,) float
        The implied estimate of ``Var(xbar_c)``, the variance of the pooled
        mean: ``var = S_c^2 (N - 1) / N + var_of_mean`` with ``S_c^2`` the
        pooled sample variance (ddof=1) of all ``N = sum n_k`` samples.

    Notes
    -----
    For a stationary chain ``sum_t (x_t - xbar)^2 = sum_t (x_t - mu)^2 -
    N (xbar - mu)^2`` gives ``E[S^2 (N - 1) / N] = sigma^2 - Var(xbar)``.
    For i.i.d. samples ``Var(xbar) = sigma^2 / N`` and ddof=1 is exact, but
    for autocorrelated samples ``Var(xbar) = sigma^2 / ESS`` is far larger,
    so ``S^2`` is biased low by ``~sigma^2 / ESS`` (summed over d
    coordinates this is ``~sqrt(ESS d / 2) / ESS`` standard errors of
    ``sum_c S_c^2``, not negligible in high dimension).  The estimate adds
    ``Var(xbar)`` back:

    - ``m >= 2`` chains (independent, stationary): ``var = mean_k V_k +
      s^2(xbar_k)`` with ``V_k = M2_k / n_k`` the chain's biased (ddof=0)
      variance and ``s^2(xbar_k)`` the sample variance (ddof=1) of the m
      chain means.  Since ``E V_k = sigma^2 - Var(xbar_k)`` and ``E
      s^2(xbar_k) = mean_k Var(xbar_k)`` for independent chains, this is
      *exactly* unbiased for any chain length and autocorrelation.  It is the
      ``var^+`` of Gelman & Rubin (1992, doi:10.1214/ss/1177011136) and equals
      the U-statistic ``E|x_k - x_l|^2 / 2`` over pairs of samples from
      *different* chains; with equal ``n_k`` it is ``S^2 (N-1)/N +
      s^2(xbar_k) / m``, i.e. ``Var(xbar)`` estimated by "batch means" with one
      batch per chain.  Its own noise has only ``m - 1`` degrees of freedom
      per coordinate, but it is ``O(sigma^2 / ESS)``: relative to the
      standard error of ``sum_c var_c`` it is ``~sqrt(ESS / (m - 1)) / ESS``
      (~3 % at ESS = 400, m = 4), second order.  When the chains have not
      forgotten dispersed starts it overestimates ``sigma^2`` (conservative).
      Batch means (Flegal & Jones 2010, doi:10.1214/10-AOS735), i.e.
      ``mean_stderr**2``, were not used for ``m >= 2``: they are consistent
      only for batches much longer than the autocorrelation time, and
      recover only part of the correction from chains of the length at
      which the driver stops, while the between-chain estimate is unbiased
      at any length.
    - One chain: ``var = M2 / n + SE^2`` with ``SE`` from
      :func:`pooled_batch_stderr` (consistent when the batches are much
      longer than the autocorrelation time; biased low otherwise).  Without
      ``batch_means`` (or with < 2 batches) the i.i.d. value ``M2 / (n - 1)``
      is returned.

    Coordinates with fewer than 2 samples in total are nan.
    """
    moms = list(moments)
    if not moms:
        raise SamplingError("unbiased_variance: moments must hold at least one chain; got none")
    pooled = moms[0]
    for mo in moms[1:]:
        pooled = pooled.merge(mo)
    N = pooled.count
    p = pooled.mean.size
    if N < 2:
        return np.full(p, np.nan), np.full(p, np.nan)
    biased = pooled.M2 / N
    live = [mo for mo in moms if mo.count > 0]
    if len(live) >= 2:
        V = np.stack([mo.M2 / mo.count for mo in live])
        means = np.stack([mo.mean for mo in live])
        var = V.mean(axis=0) + means.var(axis=0, ddof=1)
        return var, var - biased
    if batch_means is not None:
        bms = [b for b in batch_means if b.nb > 0]
        se = pooled_batch_stderr(bms) if bms else np.full(p, np.nan)
        if np.all(np.isfinite(se)):
            return biased + se**2, se**2
    var = pooled.M2 / (N - 1)
    return var, var - biased


class _Stream:
    """Exact running sum of per-sample vectors plus batch means for errors."""

    def __init__(self, p):
        self.sum = np.zeros(p)
        self.count = 0
        self.bm = BatchMeans(p)

    def update(self, Y):
        self.sum += Y.sum(axis=0)
        self.count += Y.shape[0]
        self.bm.update(Y)


def _pooled(streams):
    tot = sum(s.count for s in streams)
    mean = sum(s.sum for s in streams) / max(tot, 1)
    se = pooled_batch_stderr([s.bm for s in streams])
    return mean, se, tot


def _check_labels(labels, n, what, n_labels=None):
    try:
        lab = np.asarray(labels)
    except Exception as e:  # pragma: no cover
        raise SamplingError(f"{what}: labels could not be converted to an array") from e
    if lab.ndim != 1 or not np.issubdtype(lab.dtype, np.integer):
        raise SamplingError(f"{what}: labels must be a 1-D int array; got shape {lab.shape}, dtype {lab.dtype}")
    if n is not None and lab.shape[0] != n:
        raise SamplingError(f"{what}: labels must have length n={n}; got {lab.shape[0]}")
    if lab.size and lab.min() < 0:
        raise SamplingError(f"{what}: labels must be >= 0; got min {lab.min()}")
    L = int(lab.max()) + 1 if lab.size else 0
    if n_labels is not None:
        if L > n_labels:
            raise SamplingError(f"{what}: labels must be < n_labels={n_labels}; got max {L - 1}")
        L = int(n_labels)
    return lab.astype(np.int64), L


@dataclass(frozen=True, eq=False)
class LabelHistogram:
    """Histogram of coordinate values, per coordinate label (e.g. contact angle bin).

    Parameters
    ----------
    labels : (n,) int in [0, n_labels)
    edges : (n_bins + 1,) float, strictly increasing
        Bins ``[e_i, e_{i+1})``, the last one closed (numpy convention).
    name : str
    n_labels : int, optional
        Default ``labels.max() + 1``.
    """

    labels: np.ndarray
    edges: np.ndarray
    name: str = "histogram"
    n_labels: int | None = None

    def _validate(self, n):
        lab, L = _check_labels(self.labels, n, f"LabelHistogram {self.name!r}", self.n_labels)
        e = check_array(f"LabelHistogram {self.name!r}: edges", self.edges, ndim=1, error=SamplingError)
        if e.size < 2 or np.any(np.diff(e) <= 0):
            raise SamplingError(
                f"LabelHistogram {self.name!r}: edges must be finite, strictly increasing, length >= 2; got {e!r}"
            )
        return lab, L, e

    def bind(self, free, n):
        return _HistAcc(self, free, n)


class _HistAcc:
    #: values per sample in the returned traces (a histogram has none: too wide)
    trace_width = 0

    def __init__(self, spec, free, n):
        lab, L, e = spec._validate(n)
        self.spec, self.L, self.edges = spec, L, e
        self.nb = e.size - 1
        self.w = self.nb + 2  # underflow, bins..., overflow
        self.lab_free = lab[free]
        self.n_per_label = np.bincount(lab, minlength=L)[:L]
        self.n_zero = np.bincount(lab[~free], minlength=L)[:L]
        self.stream = _Stream(L * self.w)

    def _slot(self, v):
        # slot 0 = underflow, 1..nb = bins, nb+1 = overflow
        b = np.searchsorted(self.edges, v, side="right")
        b = np.where(v == self.edges[-1], self.nb, b)
        return b

    def update(self, X):
        """Add samples ``X (k, n_free)``; returns None (no per-sample trace)."""
        k = X.shape[0]
        if k == 0:
            return None
        p = self.L * self.w
        # sub-chunks keep the (rows, p) count matrix below ~4M entries
        step = max(1, (1 << 22) // max(p, 1))
        for s0 in range(0, k, step):
            Xs = X[s0: s0 + step]
            ks = Xs.shape[0]
            flat = self.lab_free[None, :] * self.w + self._slot(Xs)
            flat = flat + (np.arange(ks) * p)[:, None]
            Y = np.bincount(flat.ravel(), minlength=ks * p).reshape(ks, p).astype(np.float64)
            self.stream.update(Y)
        return None

    @staticmethod
    def finalize(accs) -> HistogramResult:
        a0 = accs[0]
        mean, se, tot = _pooled([a.stream for a in accs])
        L, w, nb = a0.L, a0.w, a0.nb
        mean = mean.reshape(L, w).copy()
        se = se.reshape(L, w)
        zslot = int(a0._slot(np.array([0.0]))[0])
        mean[:, zslot] += a0.n_zero  # implicit zeros: exact, no variance
        counts = np.rint(mean * tot).astype(np.int64)
        width = np.diff(a0.edges)
        with np.errstate(invalid="ignore", divide="ignore"):
            norm = a0.n_per_label[:, None] * width[None, :]
            density = mean[:, 1: nb + 1] / norm
            density_se = se[:, 1: nb + 1] / norm
        for arr in (counts, density, density_se):
            arr.setflags(write=False)
        return HistogramResult(
            name=a0.spec.name, edges=a0.edges, counts=counts[:, 1: nb + 1],
            underflow=counts[:, 0], overflow=counts[:, nb + 1],
            n_per_label=a0.n_per_label, n_samples=int(tot),
            density=density, density_stderr=density_se,
        )


@dataclass(frozen=True, eq=False)
class LabelMean:
    """Per-label mean of the coordinates (per sample, then averaged).

    Parameters
    ----------
    labels : (n,) int in [0, n_labels)
    name : str
    n_labels : int, optional
    """

    labels: np.ndarray
    name: str = "label_mean"
    n_labels: int | None = None

    def bind(self, free, n):
        return _LabelMeanAcc(self, free, n)


class _LabelMeanAcc:
    def __init__(self, spec, free, n):
        lab, L = _check_labels(spec.labels, n, f"LabelMean {spec.name!r}", spec.n_labels)
        self.spec, self.L = spec, L
        self.n_per_label = np.bincount(lab, minlength=L)[:L]
        lf = lab[free]
        M = np.zeros((lf.size, L))
        with np.errstate(divide="ignore"):
            inv = np.where(self.n_per_label > 0, 1.0 / np.maximum(self.n_per_label, 1), 0.0)
        M[np.arange(lf.size), lf] = inv[lf]
        self.M = M
        self.stream = _Stream(L)
        self.trace_width = L

    def update(self, X):
        """Add samples ``X (k, n_free)``; returns the per-sample label means ``(k, n_labels)``,
        NaN for a label without coordinates (as the result's mean)."""
        Y = X @ self.M
        if X.shape[0]:
            self.stream.update(Y)
        if np.any(self.n_per_label == 0):
            Y = Y.copy()
            Y[:, self.n_per_label == 0] = np.nan
        return Y

    @staticmethod
    def finalize(accs) -> LabelMeanResult:
        a0 = accs[0]
        mean, se, _ = _pooled([a.stream for a in accs])
        empty = a0.n_per_label == 0
        mean = np.where(empty, np.nan, mean)
        se = np.where(empty, np.nan, se)
        mean.setflags(write=False)
        se.setflags(write=False)
        return LabelMeanResult(name=a0.spec.name, mean=mean, stderr=se, n_per_label=a0.n_per_label)


@dataclass(frozen=True, eq=False)
class Threshold:
    """Number of coordinates strictly below ``threshold`` per sample (e.g. z_eff).

    Parameters
    ----------
    threshold : float
    name : str
    """

    threshold: float
    name: str = "threshold"

    def bind(self, free, n):
        return _ThresholdAcc(self, free, n)


class _ThresholdAcc:
    trace_width = 1

    def __init__(self, spec, free, n):
        thr = float(spec.threshold)
        if not np.isfinite(thr):
            raise SamplingError(f"Threshold {spec.name!r}: threshold must be finite; got {spec.threshold!r}")
        self.spec, self.thr = spec, thr
        self.n_zero_below = int((~np.asarray(free)).sum()) if 0.0 < thr else 0
        self.stream = _Stream(1)

    def update(self, X):
        """Add samples ``X (k, n_free)``; returns the per-sample counts ``(k, 1)``."""
        c = ((X < self.thr).sum(axis=1).astype(np.float64) + self.n_zero_below)[:, None]
        if X.shape[0]:
            self.stream.update(c)
        return c

    @staticmethod
    def finalize(accs) -> ThresholdResult:
        a0 = accs[0]
        mean, se, _ = _pooled([a.stream for a in accs])
        return ThresholdResult(name=a0.spec.name, threshold=a0.thr, mean=float(mean[0]), stderr=float(se[0]))


OBSERVABLE_TYPES = (LabelHistogram, LabelMean, Threshold)
