r"""Packing-to-packing spread versus sampling error.

The paper shows one packing per z. Here every per-packing estimate (a value
with its *sampling* error, from the uniform ensemble on that packing's force
space) is combined over independent packings at the same parameters, and two
errors are kept apart:

* the sampling error: how well the ensemble average of *these* packings is
  known (``weighted_mean_stderr``, ``mean_sampling_stderr``);
* the packing-to-packing spread: how much the quantity varies between
  packings (``packing_std``) and how well the mean over packings is known
  because of it (``packing_sem = packing_std / sqrt(n)``).

When ``packing_sem`` exceeds ``mean_sampling_stderr`` the error on the
population mean is dominated by the disorder of the packings, and longer
sampling runs do not help; more packings do.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from .errors import InvalidInputError

__all__ = ["combine_estimates", "combine_packings"]


def combine_estimates(values, stderrs=None) -> dict[str, float]:
    """Combine per-packing estimates of one quantity.

    Parameters
    ----------
    values : (n,) float
        One estimate per packing.
    stderrs : (n,) float, optional
        Their sampling errors (0 for exact values such as the LP tau_m;
        omitted = 0).

    Returns
    -------
    dict
        ``n_packings``;
        ``mean`` (plain mean over packings) and ``mean_sampling_stderr =
        sqrt(sum se_i^2) / n`` (its error from sampling alone);
        ``weighted_mean = sum w_i x_i / sum w_i``, ``w_i = 1/se_i^2``, and
        ``weighted_mean_stderr = 1/sqrt(sum w_i)`` (nan if any se_i = 0);
        ``packing_std`` (sample std, ddof=1), ``packing_sem = packing_std /
        sqrt(n)``; ``sampling_rms = sqrt(mean se_i^2)`` (typical per-packing
        sampling error, to compare with ``packing_std``); ``excess_std =
        sqrt(max(0, packing_std^2 - sampling_rms^2))`` (spread not explained
        by sampling noise); ``dominant`` in ``{"packings", "sampling",
        "neither"}`` comparing ``packing_sem`` with ``mean_sampling_stderr``
        (``"neither"`` when they are equal, e.g. both 0; ``"n/a"`` for n = 1).
    """
    x = np.asarray(values, dtype=np.float64)
    if x.ndim != 1 or x.size < 1 or not np.all(np.isfinite(x)):
        raise InvalidInputError(f"values must be a non-empty finite 1-d array; got {values!r:.80}")
    s = np.zeros_like(x) if stderrs is None else np.asarray(stderrs, dtype=np.float64)
    if s.shape != x.shape or np.any(~(s >= 0)):
        raise InvalidInputError(f"stderrs must be >= 0 with shape {x.shape}; got {stderrs!r:.80}")
    n = x.size
    out: dict[str, float] = dict(n_packings=n, mean=float(x.mean()),
                                 mean_sampling_stderr=float(np.sqrt(np.sum(s**2)) / n))
    if np.all(s > 0):
        w = 1.0 / s**2                     # inf errors (unconverged runs) get weight 0
        if np.sum(w) > 0:
            out["weighted_mean"] = float(np.sum(w * x) / np.sum(w))
            out["weighted_mean_stderr"] = float(1.0 / np.sqrt(np.sum(w)))
        else:
            out["weighted_mean"], out["weighted_mean_stderr"] = np.nan, np.inf
    else:
        out["weighted_mean"] = out["mean"] if np.all(s == 0) else np.nan
        out["weighted_mean_stderr"] = 0.0 if np.all(s == 0) else np.nan
    std = float(x.std(ddof=1)) if n > 1 else np.nan
    rms = float(np.sqrt(np.mean(s**2)))
    out.update(packing_std=std, packing_sem=std / np.sqrt(n) if n > 1 else np.nan,
               sampling_rms=rms,
               excess_std=float(np.sqrt(max(0.0, std**2 - rms**2))) if n > 1 else np.nan)
    if n > 1:
        a, b = out["packing_sem"], out["mean_sampling_stderr"]
        out["dominant"] = "packings" if a > b else ("sampling" if b > a else "neither")
    else:
        out["dominant"] = "n/a"
    return out


def combine_packings(df: pd.DataFrame, value: str | Sequence[str], *,
                     by: Sequence[str] = ("N", "z", "tau"), stderr_suffix: str = "_stderr"
                     ) -> pd.DataFrame:
    """Combine per-packing rows of a tidy table over packings (seeds).

    Parameters
    ----------
    df : DataFrame
        One row per (packing, parameters), e.g. the concatenated
        :func:`size_sweep` tables of several seeds.
    value : str or sequence of str
        Columns to combine; the error of ``v`` is column ``v + stderr_suffix``
        if present (else the values count as exact).
    by : sequence of str
        Grouping columns that are present in `df` (missing ones are ignored;
        a ``tau`` is matched exactly, so sweeps must share their taus, e.g.
        as fractions of each packing's tau_m).

    Returns
    -------
    DataFrame
        One row per (group, quantity): the group keys, ``quantity`` and the
        fields of :func:`combine_estimates`.
    """
    values = [value] if isinstance(value, str) else list(value)
    for v in values:
        if v not in df.columns:
            raise InvalidInputError(f"combine_packings: no column {v!r}; has {list(df.columns)}")
    keys = [k for k in by if k in df.columns]
    groups = df.groupby(keys, sort=True) if keys else [((), df)]
    rows = []
    for key, g in groups:
        key = key if isinstance(key, tuple) else (key,)
        for v in values:
            se_col = v + stderr_suffix
            se = g[se_col].to_numpy(float) if se_col in g.columns else None
            r = combine_estimates(g[v].to_numpy(float), se)
            rows.append({**dict(zip(keys, key)), "quantity": v, **r})
    return pd.DataFrame(rows)
