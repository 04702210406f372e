r"""Means over packings of per-packing estimates, with the error bar a figure draws.

A figure sampled on K packings per state point has one estimate ``x_i`` per
packing with its sampling error ``se_i``.  The mean over packings ``xbar``
has two errors, kept apart (:func:`analysis.ensemble.combine_estimates`):

* ``sd``: the packing-to-packing standard deviation of the ``x_i``
  (ddof = 1), and ``sem = sd / sqrt(K)``, the error of ``xbar`` as an
  estimate of the mean over *all* packings;
* ``sampling_stderr = sqrt(sum se_i^2) / K``: the error of ``xbar`` from
  sampling alone, i.e. as an estimate of the mean over *these* K packings.

Each ``x_i`` carries its own sampling noise, so its variance across packings
is the packing variance plus ``se_i^2``: ``sem`` already includes the
sampling noise and is the error bar of a packing mean.  With K = 1 there is
no spread to measure; the bar is then the sampling error alone, and the
packing-to-packing spread is unknown (``sd``, ``sem`` NaN).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd

from .ensemble import combine_estimates
from .errors import InvalidInputError

__all__ = ["packing_mean", "mean_rows", "BAR_SEM", "BAR_SAMPLING"]

#: What the error of a packing mean is, K >= 2.
BAR_SEM = "sem over packings"
#: What the error of the "mean" of one packing is.
BAR_SAMPLING = "sampling error (1 packing)"


def _stderr_column(df, value: str, stderr: Mapping[str, str | None] | None) -> str | None:
    if stderr is not None and value in stderr:
        col = stderr[value]
    else:
        col = f"{value}_stderr" if f"{value}_stderr" in df.columns else None
    if col is not None and col not in df.columns:
        raise InvalidInputError(f"packing_mean: no column {col!r} (the error of {value!r}); "
                                f"has {list(df.columns)}")
    return col


def _one(x, se, ok) -> dict:
    """Mean, sd, sem, sampling error and the error of the mean of one group's values."""
    k = int(x.size)
    if not np.all(np.isfinite(x)):
        # a value that does not exist on some packing (e.g. a ratio at tau = 0): no mean
        return dict(mean=np.nan, sd=np.nan, sem=np.nan, sampling_stderr=np.nan, K=k, converged=False,
                    mean_error=np.nan, mean_error_is="no mean: a value is not finite on some packing")
    c = combine_estimates(x, se)
    finite_se = bool(np.all(np.isfinite(se)))
    conv = bool(np.all(ok)) and finite_se
    sd = c["packing_std"] if k > 1 else np.nan
    sem = c["packing_sem"] if k > 1 else np.nan
    if k > 1:
        # an unconverged packing has no honest estimate: the mean has no error either.  The
        # scatter of the K values contains their sampling noise, so the sem cannot truly be
        # below the sampling error of the mean; with few packings it can come out below it by
        # chance (two packings of nearly equal value), and the larger of the two is the error
        err, holds = (max(sem, c["mean_sampling_stderr"]) if conv else np.inf), BAR_SEM
    else:
        err, holds = (c["mean_sampling_stderr"] if conv else np.inf), BAR_SAMPLING
    return dict(mean=c["mean"], sd=sd, sem=sem, sampling_stderr=c["mean_sampling_stderr"], K=k,
                converged=conv, mean_error=err, mean_error_is=holds)


def packing_mean(df: pd.DataFrame, values: str | Sequence[str], *, by: Sequence[str],
                 stderr: Mapping[str, str | None] | None = None, ok: str | None = None,
                 seed: str = "seed") -> pd.DataFrame:
    r"""Mean over packings of per-packing rows, one row per (group, quantity).

    Parameters
    ----------
    df : DataFrame
        One row per (packing, group): the group columns `by`, a `seed`
        column naming the packing, and the `values` with their errors.
    values : str or sequence of str
        Columns to average.
    by : sequence of str
        Group columns (e.g. ``("z_target", "tau_over_tau_m")``): the rows of a
        group are the packings of one state point, each at most once.
    stderr : mapping value -> column or None, optional
        Sampling error column of each value; default ``<value>_stderr`` if
        present, else the value is exact (error 0).
    ok : str, optional
        Column of per-row booleans (the run converged); the mean is
        ``converged`` only if every packing's is and every error is finite.
    seed : str
        Column naming the packing.

    Returns
    -------
    DataFrame
        The group columns, ``quantity, mean, sd`` (packing spread, ddof = 1),
        ``sem = sd / sqrt(K), sampling_stderr = sqrt(sum se_i^2) / K, K,
        seeds`` (space-separated), ``converged``, ``mean_error`` (the error
        of the mean, the error bar a figure draws for it: the larger of ``sem``
        and ``sampling_stderr`` for K >= 2, ``sampling_stderr`` for K = 1;
        infinite when a packing did not
        converge) and ``mean_error_is`` (which one, :data:`BAR_SEM` or
        :data:`BAR_SAMPLING`).  ``sd`` and ``sem`` are NaN for K = 1.

    Raises
    ------
    InvalidInputError
        A missing column, or a packing twice in one group.

    Examples
    --------
    >>> d = pd.DataFrame(dict(z=[5.0, 5.0], seed=[0, 7], L=[10.0, 12.0], L_stderr=[0.3, 0.4]))
    >>> r = packing_mean(d, "L", by=("z",)).iloc[0]
    >>> float(r["mean"]), round(float(r["sd"]), 4), float(r["sampling_stderr"]), int(r["K"])
    (11.0, 1.4142, 0.25, 2)
    >>> bool(r["mean_error"] == r["sem"]), r["mean_error_is"] == BAR_SEM
    (True, True)
    """
    values = [values] if isinstance(values, str) else list(values)
    by = list(by)
    for c in by + [seed] + values + ([ok] if ok else []):
        if c not in df.columns:
            raise InvalidInputError(f"packing_mean: no column {c!r}; has {list(df.columns)}")
    se_cols = {v: _stderr_column(df, v, stderr) for v in values}
    rows = []
    for key, g in df.groupby(by, sort=True):
        key = key if isinstance(key, tuple) else (key,)
        if g[seed].duplicated().any():
            raise InvalidInputError(f"packing_mean: a packing appears twice in the group {dict(zip(by, key))}: "
                                    f"seeds {g[seed].tolist()}")
        flags = g[ok].fillna(False).astype(bool).to_numpy() if ok else np.ones(len(g), bool)
        for v in values:
            x = g[v].to_numpy(float)
            se = g[se_cols[v]].to_numpy(float) if se_cols[v] else np.zeros(len(g))
            se = np.where(np.isnan(se), np.inf, se)        # an unknown error is no error
            rows.append({**dict(zip(by, key)), "quantity": v, **_one(x, se, flags),
                         "seeds": " ".join(str(int(s)) for s in g[seed])})
    out = pd.DataFrame(rows)
    cols = by + ["quantity", "mean", "sd", "sem", "sampling_stderr", "K", "seeds", "converged",
                 "mean_error", "mean_error_is"]
    return out[cols] if len(out) else pd.DataFrame(columns=cols)


def mean_rows(table: pd.DataFrame, quantity: str) -> pd.DataFrame:
    """The rows of one ``quantity`` of a :func:`packing_mean` table (index reset).

    Raises
    ------
    InvalidInputError
        The table has no such quantity.
    """
    d = table[table["quantity"] == quantity]
    if not len(d):
        raise InvalidInputError(f"no quantity {quantity!r} in the packing-mean table; has "
                                f"{sorted(set(table['quantity']))}")
    return d.reset_index(drop=True)
