r"""Means over packings of per-packing estimates, with the two-level error a figure draws.

The paper shows one packing per z.  Here a state point sampled on K packings
has one estimate ``x_i`` per packing with its sampling error ``se_i`` (zero
for an exact value such as the LP tau_m).  The mean over packings and its
error come from the two-level model of :mod:`analysis.two_level`,
``x_i = mu + u_i + e_i``: the between-packing variance tau^2 (REML, with a
Q-profile interval) and the sampling variances ``se_i^2`` weight the mean,
and its error (Hartung-Knapp-Sidik-Jonkman, never below the random-effects
model's own ``1/sqrt(sum w)``) is that of the mean over *all*
packings of the state point, the number a physical claim is about.  The
tables also keep the descriptive parts apart:

* ``sd``, ``sem = sd / sqrt(K)``: the scatter of the packing values (it
  contains their sampling noise);
* ``between_sd``: the packings' own spread, the sampling noise taken out;
* ``sampling_stderr = sqrt(sum se_i^2) / K``: the error from sampling alone,
  i.e. of the mean over *these* K packings.

When ``between_sd`` exceeds the per-packing sampling errors, the error of the
mean is dominated by the disorder of the packings: longer runs do not help,
more packings do.  One packing measures no spread: its error is
``sqrt(se_1^2 + tau^2)`` with a tau^2 predicted from the packings that do
exist (``sd ~ N^b`` over other sizes, or pooled over a neighbouring key),
and the table says which; with nothing to predict from, the error is NaN
(unknown), never the sampling error alone.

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

from .errors import FitError, InvalidInputError
from .two_level import LEVEL, two_level

__all__ = ["combine_estimates", "packing_mean", "packing_mean_wide", "mean_rows", "BAR_TWO_LEVEL",
           "BAR_FROM_SIZES", "BAR_POOLED", "BAR_UNKNOWN", "BAR_UNCONVERGED"]

#: The error of a mean over K >= 2 packings: the two-level (HKSJ) error.
BAR_TWO_LEVEL = "two-level (packings and sampling)"
#: One packing: its sampling error and a between-packing sd predicted by sd ~ N^b (start of the label).
BAR_FROM_SIZES = "1 packing; packing spread from sd ~ N^b"
#: One packing: its sampling error and the between-packing variance pooled over a neighbouring key.
BAR_POOLED = "1 packing; packing spread pooled over"
#: One packing and nothing to predict its spread from: the error of the mean is unknown (NaN).
BAR_UNKNOWN = "1 packing; packing spread not measured: error unknown"
#: A packing did not converge: the mean has no error (inf).
BAR_UNCONVERGED = "not converged"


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


_NAN = float("nan")


def _one(x, se, ok, level) -> dict:
    """The two-level estimate of one group's values (K = 1 is completed by :func:`_predict_single`)."""
    k = int(x.size)
    base = dict(K=k, sd=float(x.std(ddof=1)) if k > 1 else _NAN)
    base["sem"] = base["sd"] / np.sqrt(k) if k > 1 else _NAN
    blank = dict(between_sd=_NAN, between_sd_lo=_NAN, between_sd_hi=_NAN, mean_lo=_NAN, mean_hi=_NAN)
    if not np.all(np.isfinite(x)):
        # a value that does not exist on some packing (e.g. a ratio at tau = 0): no mean
        return dict(base, mean=_NAN, sampling_stderr=_NAN, converged=False, mean_error=_NAN, **blank,
                    mean_error_is="no mean: a value is not finite on some packing")
    samp = float(np.sqrt(np.sum(se ** 2)) / k)
    if not (np.all(ok) and np.all(np.isfinite(se))):
        # an unconverged packing has no honest estimate: the mean has no error either
        return dict(base, mean=float(x.mean()), sampling_stderr=samp, converged=False, mean_error=np.inf,
                    **blank, mean_error_is=BAR_UNCONVERGED)
    r = two_level(x, se, level=level)
    if k == 1:
        return dict(base, mean=r.mean, sampling_stderr=samp, converged=True, mean_error=_NAN, **blank,
                    mean_error_is=BAR_UNKNOWN, _s1=float(se[0]))
    return dict(base, mean=r.mean, sampling_stderr=samp, converged=True, mean_error=r.mean_stderr,
                between_sd=r.between_sd, between_sd_lo=float(np.sqrt(r.tau2_lo)),
                between_sd_hi=float(np.sqrt(r.tau2_hi)), mean_lo=r.mean_lo, mean_hi=r.mean_hi,
                mean_error_is=BAR_TWO_LEVEL)


def _neighbours(t: pd.DataFrame, row, keys: list[str], free: str):
    """Rows of `t` measured on K >= 2 packings with the same quantity and keys as `row` but `free`."""
    same = (t["quantity"] == row["quantity"]) & (t["K"] >= 2) & np.isfinite(t["between_sd"])
    for c in keys:
        if c != free:
            same &= t[c] == row[c]
    return t[same & (t[free] != row[free])]


def _from_sizes(t, row, keys, size) -> tuple[float, str] | None:
    """sd ~ N^b over the other sizes (b = -1/2, independent regions, when only one size has K >= 2)."""
    from .finite_size import power_law

    nb = _neighbours(t, row, keys, size)
    nb = nb[nb["between_sd"] > 0]
    if not len(nb):
        return None
    n = nb[size].to_numpy(float)
    sd = nb["between_sd"].to_numpy(float)
    sizes = " ".join(f"{v:g}" for v in sorted(set(n)))
    if len(set(n)) >= 2:
        try:
            f = power_law(n, sd, sd / np.sqrt(2.0 * (nb["K"].to_numpy(float) - 1.0)), what="packing spread")
        except FitError:
            return None
        return f["A"] * float(row[size]) ** f["b"], f"{BAR_FROM_SIZES} (b = {f['b']:.2f}, {size} = {sizes})"
    return (float(sd[0]) * (float(row[size]) / n[0]) ** -0.5,
            f"{BAR_FROM_SIZES} (b = -1/2 assumed, {size} = {sizes})")


def _pooled(t, row, keys, borrow) -> tuple[float, str] | None:
    """The between-packing variance pooled (weights K - 1) over the other values of `borrow`."""
    nb = _neighbours(t, row, keys, borrow)
    if not len(nb):
        return None
    w = nb["K"].to_numpy(float) - 1.0
    tau2 = float(np.sum(w * nb["between_sd"].to_numpy(float) ** 2) / np.sum(w))
    vals = " ".join(f"{v:g}" if isinstance(v, float) else str(v) for v in sorted(set(nb[borrow])))
    return float(np.sqrt(tau2)), f"{BAR_POOLED} {borrow} = {vals}"


def _predict_single(t: pd.DataFrame, keys: list[str], size: str | None, borrow: str | None, level: float):
    """Complete the K = 1 rows: error sqrt(s^2 + tau2) with a tau2 predicted from other packings."""
    from scipy.stats import norm

    z = float(norm.ppf(0.5 + level / 2))
    for i in t.index[t["mean_error_is"] == BAR_UNKNOWN]:
        row = t.loc[i]
        pred = (_from_sizes(t, row, keys, size) if size else None) or (
            _pooled(t, row, keys, borrow) if borrow else None)
        if pred is None:
            continue
        sd, how = pred
        err = float(np.hypot(row["_s1"], sd))
        t.loc[i, ["between_sd", "mean_error", "mean_lo", "mean_hi", "mean_error_is"]] = [
            sd, err, row["mean"] - z * err, row["mean"] + z * err, how]
    return t


def packing_mean(df: pd.DataFrame, values: str | Sequence[str], *, by: Sequence[str],
                 stderr: Mapping[str, str | None] | None = None, ok: str | None = None,
                 seed: str = "seed", size: str | None = None, borrow: str | None = None,
                 level: float = LEVEL) -> pd.DataFrame:
    r"""Mean over packings of per-packing rows with the two-level error, one row per (group, quantity).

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
    size : str, optional
        A group column holding the number of grains: a group of one packing
        takes its between-packing sd from ``sd ~ N^b`` fitted over the other
        sizes of the same quantity and keys (b = -1/2 when only one other
        size has K >= 2).
    borrow : str, optional
        A group column over which the between-packing variance may be
        pooled for a group of one packing (e.g. ``"tau_frac"``: the same
        packings at another stress); used when `size` gives nothing.
    level : float
        Probability content of ``mean_lo, mean_hi`` and the sd interval.

    Returns
    -------
    DataFrame
        The group columns and ``quantity``; ``mean`` (the two-level mean
        ``mu_w``, :mod:`analysis.two_level`); ``sd`` (the sample sd of the
        packing values, ddof = 1) and ``sem = sd / sqrt(K)``;
        ``sampling_stderr = sqrt(sum se_i^2) / K``; ``between_sd`` (REML) with
        its Q-profile interval ``between_sd_lo, between_sd_hi``; ``K,
        seeds, converged``; ``mean_error`` (the error bar of the mean: the
        HKSJ error for K >= 2; for K = 1 ``sqrt(se_1^2 + between_sd^2)`` with
        a predicted ``between_sd``, NaN when nothing predicts it; infinite
        when a packing did not converge), ``mean_lo, mean_hi`` (the
        interval: ``t_{K-1}`` for K >= 2, normal for K = 1) and
        ``mean_error_is`` (:data:`BAR_TWO_LEVEL`, a label starting with
        :data:`BAR_FROM_SIZES` or :data:`BAR_POOLED` that says from what,
        :data:`BAR_UNKNOWN` or :data:`BAR_UNCONVERGED`).

    Raises
    ------
    InvalidInputError
        A missing column, or a packing twice in one group.

    Examples
    --------
    >>> d = pd.DataFrame(dict(z=[5.0, 5.0], seed=[0, 7], L=[10.0, 12.0], L_stderr=[0.3, 0.3]))
    >>> r = packing_mean(d, "L", by=("z",)).iloc[0]
    >>> float(r["mean"]), round(float(r["sd"]), 4), round(float(r["sampling_stderr"]), 4), int(r["K"])
    (11.0, 1.4142, 0.2121, 2)
    >>> round(float(r["mean_error"]), 6), r["mean_error_is"] == BAR_TWO_LEVEL
    (1.0, True)
    """
    values = [values] if isinstance(values, str) else list(values)
    by = list(by)
    for c in by + [seed] + values + ([ok] if ok else []):
        if c not in df.columns:
            raise InvalidInputError(f"packing_mean: no column {c!r}; has {list(df.columns)}")
    for name, c in (("size", size), ("borrow", borrow)):
        if c is not None and c not in by:
            raise InvalidInputError(f"packing_mean: {name}={c!r} must be one of the group columns {by}")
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
            rows.append({**dict(zip(by, key)), "quantity": v, **_one(x, se, flags, level),
                         "seeds": " ".join(str(int(s)) for s in g[seed])})
    cols = by + ["quantity", "mean", "sd", "sem", "sampling_stderr", "between_sd", "between_sd_lo",
                 "between_sd_hi", "K", "seeds", "converged", "mean_error", "mean_lo", "mean_hi", "mean_error_is"]
    if not rows:
        return pd.DataFrame(columns=cols)
    out = pd.DataFrame(rows)
    if "_s1" not in out.columns:
        out["_s1"] = np.nan
    out = _predict_single(out, by, size, borrow, level)
    return out[cols]


#: ``v_error_kind`` of :func:`packing_mean_wide` from the start of ``mean_error_is``.
_KINDS = ((BAR_TWO_LEVEL, "packings"), (BAR_FROM_SIZES, "1 packing, spread from other N"),
          (BAR_POOLED, "1 packing, spread pooled"), (BAR_UNKNOWN, "1 packing, error unknown"),
          (BAR_UNCONVERGED, "not converged"))


def _kind(label) -> str:
    for start, kind in _KINDS:
        if isinstance(label, str) and label.startswith(start):
            return kind
    return "no mean"


def packing_mean_wide(per: pd.DataFrame, values: Sequence[str], *, by: Sequence[str] = ("N", "z_target"),
                      seed: str = "seed", size: str | None = "N", borrow: str | None = None) -> pd.DataFrame:
    r"""Per group, the two-level mean of each quantity over packings (wide form).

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
    size, borrow : str, optional
        As in :func:`packing_mean` (`size` is used only if it is in `by`).

    Returns
    -------
    DataFrame
        One row per group: the keys and, per value ``v``: ``v_K`` (packings),
        ``v_mean``, ``v_sd`` (sample sd of the packing values, ddof = 1),
        ``v_sd_stderr`` (``sd / sqrt(2 (K - 1))``), ``v_sem`` (``sd /
        sqrt(K)``), ``v_sampling_stderr`` (``sqrt(sum se^2) / K``),
        ``v_between_sd`` with ``v_between_sd_lo, v_between_sd_hi``, ``v_error``
        (the two-level error of the mean, the one to fit with) and
        ``v_error_kind`` (``"packings"``, ``"1 packing, spread from other
        N"``, ``"1 packing, spread pooled"``, ``"1 packing, error unknown"``,
        ``"not converged"`` or ``"not measured"``).

    Examples
    --------
    >>> per = pd.DataFrame(dict(N=64, z_target=5.0, seed=[1, 2, 3], x=[1.0, 2.0, 3.0],
    ...                         x_stderr=[0.1, 0.1, 0.1]))
    >>> r = packing_mean_wide(per, ["x"]).iloc[0]
    >>> float(r.x_mean), float(r.x_sd), round(float(r.x_error), 6), round(float(r.x_sampling_stderr), 6)
    (2.0, 1.0, 0.57735, 0.057735)
    """
    by = list(by)
    for col in by + [seed] + list(values):
        if col not in per.columns:
            raise InvalidInputError(f"packing_mean_wide: no column {col!r}; has {list(per.columns)}")
    size = size if size in by else None
    out = per[by].drop_duplicates().sort_values(by, ignore_index=True)
    fields = ("mean", "sd", "sd_stderr", "sem", "sampling_stderr", "between_sd", "between_sd_lo",
              "between_sd_hi", "error")
    for v in values:
        sub = per[np.isfinite(per[v].to_numpy(float))]
        stderr = {v: v + "_stderr" if v + "_stderr" in per.columns else None}
        m = packing_mean(sub, v, by=by, stderr=stderr, seed=seed, size=size, borrow=borrow)
        m = m.rename(columns={"mean_error": "error"})
        m["sd_stderr"] = m["sd"] / np.sqrt(2.0 * (m["K"].astype(float) - 1.0).clip(lower=1.0))
        m["error_kind"] = [_kind(lab) for lab in m["mean_error_is"]]
        own = ("K", *fields, "error_kind")
        m = m[by + list(own)].rename(columns={k: f"{v}_{k}" for k in own})
        out = out.merge(m, on=by, how="left")
        for k in fields:                                            # float even when empty
            out[f"{v}_{k}"] = pd.to_numeric(out[f"{v}_{k}"]).astype(float)
        out[f"{v}_K"] = pd.to_numeric(out[f"{v}_K"]).fillna(0).astype(int)
        out[f"{v}_error_kind"] = out[f"{v}_error_kind"].astype(object).fillna("not measured")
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
