r"""Error against run time: the ``1/sqrt(t)`` law of Markov-chain Monte Carlo.

From a sequence of continued runs (``sample(P, ..., state=res.state)``, each
result summarising the samples of its own call) pooled into cumulative
estimates, the relative error of ``L`` should fall as ``c / sqrt(t)`` once
the chains are in equilibrium.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from ._common import add_params, get_attr, linear_fit
from .errors import FitError, InvalidInputError
from .force_space_size import size_from_l2

__all__ = ["pool_chunks", "convergence_table", "fit_sqrt_law"]


def pool_chunks(results: Sequence[Any]) -> tuple[float, float, int]:
    r"""``L^2`` and its error from consecutive chunks of one continued run.

    Each :class:`SampleResult` of a continued run summarises only its own
    samples (``chains * n_samples`` of them). Per-coordinate sample variances
    are pooled exactly from the chunks' means and variances,
    ``S^2 = (sum_i (m_i - 1) var_i + sum_i m_i (mean_i - mean)^2) / (m - 1)``,
    and, as in ``sample`` (whose ``mean_sq_distance`` is bias-corrected),
    ``L^2 = 2 sum_c (S_c^2 (m - 1) / m + Var^(mean_c))``: the O(1/ESS) low
    bias of ``2 sum S^2`` removed with the variance of the pooled mean,
    ``sum_c Var^(mean_c) = sum_i (m_i / m)^2 k_i`` with each chunk's own
    ``k_i = mean_sq_distance_i / 2 - sum_c var_ic (m_i - 1) / m_i``.  The
    error and this correction treat the chunks as independent,
    ``se = sqrt(sum_i m_i^2 se_i^2) / m``, good when a chunk is much longer
    than the autocorrelation time (consecutive chunks are positively
    correlated, so otherwise both are somewhat low).

    Returns
    -------
    (L2, L2_stderr, n_total_samples)
    """
    if len(results) == 0:
        raise InvalidInputError("pool_chunks needs at least one result; got none")
    m = np.array([int(get_attr(r, "chains", "result")) * int(get_attr(r, "n_samples", "result"))
                  for r in results], dtype=np.float64)
    means = np.stack([np.asarray(get_attr(r, "mean", "result"), dtype=np.float64) for r in results])
    var = np.stack([np.asarray(get_attr(r, "var", "result"), dtype=np.float64) for r in results])
    if np.any(m < 2):
        raise InvalidInputError(f"every chunk needs >= 2 samples; got {m.tolist()}")
    M = m.sum()
    grand = (m[:, None] * means).sum(axis=0) / M
    pooled = (((m - 1)[:, None] * var).sum(axis=0)
              + (m[:, None] * (means - grand) ** 2).sum(axis=0)) / (M - 1)
    se = np.array([float(get_attr(r, "mean_sq_distance_stderr", "result")) for r in results])
    msd = np.array([float(get_attr(r, "mean_sq_distance", "result")) for r in results])
    # each chunk's estimate of sum_c Var(mean_c): its bias correction
    k = msd / 2.0 - var.sum(axis=1) * (m - 1) / m
    L2 = 2.0 * (pooled.sum() * (M - 1) / M + np.sum((m / M) ** 2 * k))
    return float(L2), float(np.sqrt(np.sum(m**2 * se**2)) / M), int(M)


def convergence_table(results: Sequence[Any], *, continued: bool = True, time: str = "cpu_time",
                      params: Mapping[str, Any] | None = None) -> pd.DataFrame:
    """Relative error of ``L`` against run time.

    Parameters
    ----------
    results : sequence of SampleResult
        ``continued=True``: consecutive chunks of one run
        (``sample(P, ..., state=previous.state)``); row k is the estimate
        from chunks 0..k pooled (:func:`pool_chunks`) at the summed time.
        ``continued=False``: independent runs of increasing length; row k is
        run k as it stands.
    time : {"cpu_time", "wall_time"}
        Which clock (seconds).

    Returns
    -------
    DataFrame
        ``step, t, n_samples_total, L2, L2_stderr, L, L_stderr, rel_error``
        (+ ``ess, rhat`` of the last chunk / the run).
    """
    if time not in ("cpu_time", "wall_time"):
        raise InvalidInputError(f"time must be 'cpu_time' or 'wall_time'; got {time!r}")
    if len(results) == 0:
        raise InvalidInputError("convergence_table needs at least one result")
    rows = []
    t_cum = 0.0
    for i, r in enumerate(results):
        t_i = float(get_attr(r, time, "result"))
        if continued:
            t_cum += t_i
            L2, se, n_tot = pool_chunks(results[: i + 1])
            t = t_cum
        else:
            L2 = float(get_attr(r, "mean_sq_distance", "result"))
            se = float(get_attr(r, "mean_sq_distance_stderr", "result"))
            n_tot = int(getattr(r, "chains", 1)) * int(getattr(r, "n_samples", 0))
            t = t_i
        L, Lse = size_from_l2(L2, se)
        rows.append(dict(step=i, t=t, n_samples_total=n_tot, L2=L2, L2_stderr=se, L=L[0],
                         L_stderr=Lse[0], rel_error=Lse[0] / L[0] if L[0] > 0 else np.nan,
                         ess=getattr(r, "ess", np.nan), rhat=getattr(r, "rhat", np.nan)))
    df = pd.DataFrame(rows)
    if np.any(np.diff(df["t"].to_numpy()) <= 0):
        raise InvalidInputError(f"{time} must increase along the results; got {df['t'].tolist()}")
    return add_params(df, params)


def fit_sqrt_law(table: pd.DataFrame, *, params: Mapping[str, Any] | None = None) -> pd.DataFrame:
    r"""Fit ``rel_error = c t^{-alpha}``: free alpha, and c at alpha = 1/2.

    Least squares on ``log rel_error = log c - alpha log t`` (unweighted:
    each point's log error is itself uncertain by ~``1/sqrt(2 ESS)``).

    Returns
    -------
    DataFrame
        One row: ``alpha, alpha_stderr, c_free, c_half, c_half_stderr,
        rms_log_dev_half, n_points``. ``alpha_stderr`` is from the residual
        scatter; the points of a continued run share samples, so their
        errors are positively correlated and this error is optimistic.
    """
    ok = table["rel_error"].notna() & (table["rel_error"] > 0) & (table["t"] > 0)
    t = table.loc[ok, "t"].to_numpy(float)
    e = table.loc[ok, "rel_error"].to_numpy(float)
    if t.size < 3:
        raise FitError(f"fit_sqrt_law needs >= 3 points with a positive error; got {t.size}")
    X = np.stack([np.ones_like(t), -np.log(t)], axis=1)
    fit = linear_fit(X, np.log(e), what="1/sqrt(t) fit")
    s2 = float(fit.residuals @ fit.residuals) / fit.dof
    cov = s2 * np.linalg.inv(X.T @ X)
    # fixed exponent 1/2: log c = mean(log e + log t / 2)
    lc = np.log(e) + 0.5 * np.log(t)
    row = dict(alpha=fit.coef[1], alpha_stderr=float(np.sqrt(cov[1, 1])), c_free=float(np.exp(fit.coef[0])),
               c_half=float(np.exp(lc.mean())),
               c_half_stderr=float(np.exp(lc.mean()) * lc.std(ddof=1) / np.sqrt(lc.size)),
               rms_log_dev_half=float(lc.std(ddof=0)), n_points=int(t.size))
    return add_params(pd.DataFrame([row]), params)
