"""MCMC diagnostics: effective sample size, split R-hat, batch means.

Follows Vehtari, Gelman, Simpson, Carpenter & Buerkner (2021), "Rank-
normalization, folding, and localization: an improved R-hat for assessing
convergence of MCMC", Bayesian Analysis 16, 667, doi:10.1214/20-BA1221 (the
algorithms used by Stan and ArviZ), and Geyer (1992), "Practical Markov chain
Monte Carlo", Stat. Sci. 7, 473, doi:10.1214/ss/1177011137 (initial monotone
sequence estimator).

All functions take ``draws`` of shape ``(chains, n)`` (a 1-D array is one
chain).
"""

from __future__ import annotations

import numpy as np
from scipy import special, stats

__all__ = [
    "autocovariance",
    "ess",
    "ess_bulk",
    "ess_tail",
    "ess_mean",
    "rhat",
    "split_rhat",
    "mcse_mean",
    "rank_normalize",
    "split_chains",
    "batch_means_stderr",
]


def _as_chains(draws) -> np.ndarray:
    a = np.asarray(draws, dtype=np.float64)
    if a.ndim == 1:
        a = a[None, :]
    if a.ndim != 2:
        raise ValueError(f"draws must have shape (chains, n); got {a.shape}")
    return a


def autocovariance(x) -> np.ndarray:
    """Biased autocovariance ``(1/n) sum_t (x_t - xbar)(x_{t+k} - xbar)`` per chain.

    Parameters
    ----------
    x : (chains, n) or (n,)

    Returns
    -------
    (chains, n) array, lag k in column k (FFT, zero padded: O(n log n)).
    """
    a = _as_chains(x)
    n = a.shape[1]
    c = a - a.mean(axis=1, keepdims=True)
    m = 1 << int(np.ceil(np.log2(max(2, 2 * n))))
    f = np.fft.rfft(c, n=m, axis=1)
    acov = np.fft.irfft(f * np.conj(f), n=m, axis=1)[:, :n] / n
    return acov


def split_chains(draws) -> np.ndarray:
    """Split every chain in two halves: ``(m, n) -> (2m, n // 2)`` (middle draw dropped if odd)."""
    a = _as_chains(draws)
    half = a.shape[1] // 2
    return np.concatenate([a[:, :half], a[:, a.shape[1] - half:]], axis=0)


def rank_normalize(draws) -> np.ndarray:
    """Normal scores of the pooled ranks: ``Phi^-1((r - 3/8) / (S + 1/4))`` (Vehtari eq. 14)."""
    a = _as_chains(draws)
    r = stats.rankdata(a, method="average").reshape(a.shape)
    return special.ndtri((r - 0.375) / (a.size + 0.25))


def _ess_raw(a: np.ndarray) -> float:
    """Multi-chain ESS with Geyer's initial monotone sequence (Vehtari et al. eqs. 10-13)."""
    m, n = a.shape
    if n < 4:
        return float("nan")
    acov = autocovariance(a)
    chain_mean = a.mean(axis=1)
    mean_var = acov[:, 0].mean() * n / (n - 1.0)  # W: mean within-chain variance
    var_plus = mean_var * (n - 1.0) / n
    if m > 1:
        var_plus += np.var(chain_mean, ddof=1)
    if not var_plus > 0:
        return float("nan")
    rho = np.zeros(n)
    mean_acov = acov.mean(axis=0)
    rho_even = 1.0
    rho[0] = 1.0
    rho_odd = 1.0 - (mean_var - mean_acov[1]) / var_plus
    rho[1] = rho_odd
    # initial positive sequence: sums of adjacent pairs stay positive
    t = 1
    while t < n - 3 and rho_even + rho_odd > 0.0:
        rho_even = 1.0 - (mean_var - mean_acov[t + 1]) / var_plus
        rho_odd = 1.0 - (mean_var - mean_acov[t + 2]) / var_plus
        if rho_even + rho_odd >= 0.0:
            rho[t + 1] = rho_even
            rho[t + 2] = rho_odd
        t += 2
    max_t = t - 2
    if rho_even > 0.0:
        rho[max_t + 1] = rho_even
    # initial monotone sequence: pair sums non-increasing
    t = 1
    while t <= max_t - 2:
        if rho[t + 1] + rho[t + 2] > rho[t - 1] + rho[t]:
            rho[t + 1] = (rho[t - 1] + rho[t]) / 2.0
            rho[t + 2] = rho[t + 1]
        t += 2
    total = m * n
    tau = -1.0 + 2.0 * rho[: max_t + 1].sum() + rho[max_t + 1: max_t + 2].sum()
    # antithetic chains can give tau < 1; Stan caps ESS at S log10(S)
    tau = max(tau, 1.0 / np.log10(total))
    return float(total / tau)


def ess_mean(draws) -> float:
    """ESS for the mean of the raw draws (split chains, no rank normalisation)."""
    return _ess_raw(split_chains(draws))


def ess_bulk(draws) -> float:
    """Bulk ESS: ESS of the rank-normalised split chains (Vehtari et al. 2021, sec. 4.2)."""
    return _ess_raw(rank_normalize(split_chains(draws)))


def ess_tail(draws, prob=(0.05, 0.95)) -> float:
    """Tail ESS: min ESS of the indicator of the 5 % and 95 % quantiles."""
    a = split_chains(draws)
    out = []
    for p in prob:
        q = np.quantile(a, p)
        out.append(_ess_raw((a <= q).astype(np.float64)))
    return float(np.nanmin(out))


def ess(draws, method: str = "bulk") -> float:
    """Effective sample size; ``method`` in ``{"bulk", "mean", "tail"}``."""
    if method == "bulk":
        return ess_bulk(draws)
    if method == "mean":
        return ess_mean(draws)
    if method == "tail":
        return ess_tail(draws)
    raise ValueError(f"method must be 'bulk', 'mean' or 'tail'; got {method!r}")


def _rhat_raw(a: np.ndarray) -> float:
    m, n = a.shape
    if n < 2 or m < 2:
        return float("nan")
    chain_mean = a.mean(axis=1)
    W = a.var(axis=1, ddof=1).mean()
    B = n * np.var(chain_mean, ddof=1)
    if not W > 0:
        return float("nan")
    return float(np.sqrt(((n - 1.0) / n * W + B / n) / W))


def split_rhat(draws) -> float:
    """Classic split R-hat (no rank normalisation)."""
    return _rhat_raw(split_chains(draws))


def rhat(draws) -> float:
    """Rank-normalised split R-hat, max of bulk and folded (Vehtari et al. 2021, eq. 17).

    Returns nan for fewer than 4 draws per chain.
    """
    a = split_chains(draws)
    if a.shape[1] < 2:
        return float("nan")
    bulk = _rhat_raw(rank_normalize(a))
    folded = np.abs(a - np.median(a))
    tail = _rhat_raw(rank_normalize(folded))
    return float(np.nanmax([bulk, tail])) if np.isfinite([bulk, tail]).any() else float("nan")


def mcse_mean(draws) -> float:
    """Monte Carlo standard error of the mean: ``sd / sqrt(ESS_mean)``."""
    a = _as_chains(draws)
    e = ess_mean(a)
    sd = a.std(ddof=1) if a.size > 1 else np.nan
    if sd == 0:
        return 0.0
    return float(sd / np.sqrt(e))


def batch_means_stderr(batch_means) -> np.ndarray:
    """Standard error of the grand mean from equal-size batch means.

    Parameters
    ----------
    batch_means : (n_batches, ...) array
        Means of non-overlapping equal-length batches (pooled over chains).

    Returns
    -------
    (...) array: ``sd(batch means, ddof=1) / sqrt(n_batches)``; nan if fewer
    than 2 batches.

    Notes
    -----
    Consistent when the batch length is much longer than the integrated
    autocorrelation time (Flegal & Jones 2010, doi:10.1214/10-AOS735).
    """
    bm = np.asarray(batch_means, dtype=np.float64)
    k = bm.shape[0]
    if k < 2:
        return np.full(bm.shape[1:], np.nan)
    return bm.std(axis=0, ddof=1) / np.sqrt(k)
