r"""Means over packings of per-packing estimates, with the error bar a figure draws.

The paper shows one packing per z.  Here a state point sampled on K packings
has one estimate ``x_i`` per packing with its sampling error ``se_i`` (zero
for an exact value such as the LP tau_m), and the mean over packings
``xbar`` has two errors, kept apart:

* ``sd``: the packing-to-packing standard deviation of the ``x_i``
  (ddof = 1), and ``sem = sd / sqrt(K)``, the error of ``xbar`` as an
  estimate of the mean over *all* packings;
* ``sampling_stderr = sqrt(sum se_i^2) / K``: the error of ``xbar`` from
  sampling alone, i.e. as an estimate of the mean over *these* K packings.

Each ``x_i`` carries its own sampling noise, so its variance across packings
is the packing variance plus ``se_i^2``: ``sem`` already includes the
sampling noise and is the error bar of a packing mean.  With few packings
the sem can come out below ``sampling_stderr`` by chance (two packings of
nearly equal value); since the scatter contains the sampling noise, the
error of the mean is the larger of the two.  With K = 1 there is no spread
to measure; the bar is then the sampling error alone, and the
packing-to-packing spread is unknown (``sd``, ``sem`` NaN).  When ``sem``
exceeds ``sampling_stderr`` the error of the mean is dominated by the
disorder of the packings: longer runs do not help, more packings do.

:func:`combine_estimates`
    the reduction of one group's values (every field it has).
:func:`packing_mean`
    the mean over packings of a tidy table, one row per (group, quantity):
    the one reduction every figure and study uses.
:func:`packing_mean_wide`
    the same, one column set per quantity (closing tables).

*The error of a standard deviation.*  For K values drawn from a normal
population the sample sd has relative standard error ``1/sqrt(2 (K - 1))``
(e.g. Ahn & Fessler 2003, "Standard errors of mean, variance, and standard
deviation estimators"); :func:`packing_mean_wide` reports it as ``sd_stderr``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd

from polytope.validation import check_array

from .errors import InvalidInputError

__all__ = ["combine_estimates", "packing_mean", "packing_mean_wide", "mean_rows", "BAR_SEM",
           "BAR_SAMPLING"]

#: What the error of a packing mean is, K >= 2.
BAR_SEM = "sem over packings"
#: What the error of the "mean" of one packing is.
BAR_SAMPLING = "sampling error (1 packing)"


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
    x = check_array("values", values, ndim=1, error=InvalidInputError)
    if x.size < 1:
        raise InvalidInputError("values must hold at least one estimate; got none")
    s = (np.zeros_like(x) if stderrs is None else
         check_array("stderrs", stderrs, shape=x.shape, allow_inf=True, lo=0.0, error=InvalidInputError))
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


def packing_mean_wide(per: pd.DataFrame, values: Sequence[str], *, by: Sequence[str] = ("N", "z_target"),
                  seed: str = "seed") -> pd.DataFrame:
    r"""Per group, the mean of each quantity over packings with both of its errors (wide form).

    :func:`packing_mean` per value, on the rows where the value was
    measured, one column set per value (the form of a closing table).

    Parameters
    ----------
    per : DataFrame
        One row per packing (and parameters), e.g. the per-packing table of
        the scaling study, with a ``seed`` column naming the packing.  Rows
        where a value is nan (not measured for that packing, e.g. L on a
        packing that was not sampled) are left out of that value's mean; an
        infinite error (a run that did not converge) makes its mean's error
        infinite.
    values : sequence of str
        Columns to average; ``v + "_stderr"`` is the sampling error of ``v``
        when present (else the values are exact).
    by : sequence of str
        Grouping columns.
    seed : str
        Column naming the packing.

    Returns
    -------
    DataFrame
        One row per group: the keys and, per value ``v``: ``v_K`` (packings),
        ``v_mean``, ``v_sd`` (packing spread, ddof = 1), ``v_sd_stderr``
        (``sd / sqrt(2 (K - 1))``), ``v_sem`` (``sd / sqrt(K)``), ``v_sampling_stderr``
        (``sqrt(sum se^2) / K``), ``v_error`` (the error to fit with: the
        larger of the sem and the sampling error, or the sampling error when
        K = 1) and ``v_error_kind`` (``"packings"``, ``"sampling only"`` or
        ``"not measured"``).

    Examples
    --------
    >>> per = pd.DataFrame(dict(N=64, z_target=5.0, seed=[1, 2, 3], x=[1.0, 2.0, 3.0],
    ...                         x_stderr=[0.1, 0.1, 0.1]))
    >>> r = packing_mean_wide(per, ["x"]).iloc[0]
    >>> float(r.x_mean), float(r.x_sd), round(float(r.x_sem), 6), round(float(r.x_sampling_stderr), 6)
    (2.0, 1.0, 0.57735, 0.057735)
    """
    by = list(by)
    for col in by + [seed] + list(values):
        if col not in per.columns:
            raise InvalidInputError(f"packing_mean_wide: no column {col!r}; has {list(per.columns)}")
    out = per[by].drop_duplicates().sort_values(by, ignore_index=True)
    for v in values:
        sub = per[np.isfinite(per[v].to_numpy(float))]
        stderr = {v: v + "_stderr" if v + "_stderr" in per.columns else None}
        m = packing_mean(sub, v, by=by, stderr=stderr, seed=seed)   # no rows: an empty table of its columns
        m = m.rename(columns={"K": f"{v}_K", "mean": f"{v}_mean", "sd": f"{v}_sd", "sem": f"{v}_sem",
                              "sampling_stderr": f"{v}_sampling_stderr", "mean_error": f"{v}_error"})
        m[f"{v}_sd_stderr"] = m[f"{v}_sd"] / np.sqrt(2.0 * (m[f"{v}_K"].astype(float) - 1.0).clip(lower=1.0))
        m[f"{v}_error_kind"] = np.where(m[f"{v}_K"].astype(float) >= 2, "packings", "sampling only")
        keep = by + [f"{v}_{k}" for k in ("K", "mean", "sd", "sd_stderr", "sem", "sampling_stderr", "error",
                                          "error_kind")]
        out = out.merge(m[keep], on=by, how="left")
        for k in ("mean", "sd", "sd_stderr", "sem", "sampling_stderr", "error"):   # float even when empty
            out[f"{v}_{k}"] = pd.to_numeric(out[f"{v}_{k}"]).astype(float)
        out[f"{v}_K"] = pd.to_numeric(out[f"{v}_K"]).fillna(0).astype(int)
        out[f"{v}_error_kind"] = out[f"{v}_error_kind"].fillna("not measured")
    return out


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
