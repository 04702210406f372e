r"""Allocation of sampling CPU between packings and sampling: the two-stage design.

A packing mean over K packings, each sampled for t CPU-seconds after a fixed
cost c_0 (its packing, LPs, hull, burn-in), has the variance of the
two-level model (:mod:`analysis.two_level`)

    Var(t, K) = (tau^2 + v / t) / K ,      cost C = K (c_0 + t) ,

with tau^2 the between-packing variance and ``v = s^2 t`` the sampling
variance times CPU (a sampler's error falls as 1/sqrt(t) once converged).
At fixed cost the variance is smallest at

    t* = sqrt(v c_0 / tau^2) ,

whatever C (Cochran, *Sampling Techniques*, 3rd ed. (Wiley 1977), §10.6,
two-stage sampling with equal units; here a "unit" is a packing and the
"sub-sample" its sampling time). :func:`allocation` returns t*, bounded
below by the time a packing's chains need to pass the convergence rule, and
the packings K that a budget or a target error then needs.
:func:`variance_components` estimates tau^2 and v from a build's per-packing
estimates, errors and CPU.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from ._common import as_finite_real, as_float_array
from .errors import InvalidInputError
from .two_level import two_level

__all__ = ["allocation", "variance_components"]


def variance_components(values, stderrs, cpu_seconds) -> dict:
    """tau^2 (REML, with its interval) and ``v = mean(s_i^2 t_i)`` from K packings.

    Parameters
    ----------
    values, stderrs : (K,) float
        Per-packing estimates and their sampling errors (K >= 2).
    cpu_seconds : (K,) float > 0
        Sampling CPU each estimate cost.

    Returns
    -------
    dict
        ``tau2, tau2_lo, tau2_hi`` (:func:`analysis.two_level.two_level`),
        ``v`` (variance x CPU-s) and ``K``.

    Raises
    ------
    InvalidInputError
        Fewer than two packings, lengths that differ, non-positive CPU or
        non-finite errors.
    """
    x = as_float_array(values, "values")
    s = as_float_array(stderrs, "stderrs", nonneg=True)
    t = as_float_array(cpu_seconds, "cpu_seconds")
    if not (x.shape == s.shape == t.shape) or x.size < 2:
        raise InvalidInputError(f"variance_components: need K >= 2 values, errors and CPU of one length; "
                                f"got {x.size}, {s.size}, {t.size}")
    if np.any(t <= 0):
        raise InvalidInputError(f"variance_components: cpu_seconds must be > 0, got {t.tolist()}")
    tl = two_level(x, s)
    return dict(K=int(x.size), tau2=float(tl.tau2), tau2_lo=float(tl.tau2_lo), tau2_hi=float(tl.tau2_hi),
                v=float(np.mean(s ** 2 * t)))


def allocation(tau2: float, v: float, overhead: float, *, t_min: float = 0.0, budget: float | None = None,
               target_stderr: float | None = None, compare: Sequence[tuple[int, float]] = ()) -> pd.DataFrame:
    r"""The sampling time per packing and the number of packings that minimise the error of the mean.

    Parameters
    ----------
    tau2 : float >= 0
        Between-packing variance.
    v : float > 0
        Sampling variance x CPU-seconds of one packing.
    overhead : float > 0
        CPU a packing costs before its sampling counts (packing, LPs, hull,
        burn-in): c_0.
    t_min : float >= 0
        Least sampling CPU per packing (the convergence rule's).
    budget : float, optional
        Total CPU: then ``K = floor(budget / (overhead + t))`` (at least 1).
    target_stderr : float, optional
        Error of the mean wanted: then ``K = ceil(Var_1 / target^2)``.
        Exactly one of ``budget`` and ``target_stderr``.
    compare : sequence of (K, t)
        Designs to set beside the optimum (e.g. the build's own).

    Returns
    -------
    DataFrame
        One row for the optimum (``design = "optimal"``) and one per
        ``compare`` entry: ``K, t, cost, stderr`` (of the mean),
        ``sampling_share`` (``(v/t) / (tau^2 + v/t)``: the part of a
        packing's variance the sampler adds) and, for the compared
        designs, ``stderr_ratio`` (their error over the optimum's at their
        own cost).

    Raises
    ------
    InvalidInputError
        Bad numbers, or not exactly one of ``budget`` and ``target_stderr``.

    Notes
    -----
    With ``tau^2 = 0`` no packing-to-packing spread is left to average out:
    t* is unbounded and a single packing sampled for the whole budget is
    best (``K = 1``). The comparison at equal cost: a design (K, t) of cost
    C against the optimum's error at that same C,
    ``sqrt((tau^2 + v/t*) (c_0 + t*) / C)`` (K not rounded there).

    Examples
    --------
    Spread 0.01^2, one packing's sampler error 0.01 after 10 CPU-s, 20 CPU-s
    of overhead: sample each packing sqrt(v c_0 / tau^2) = 14.1 CPU-s.

    >>> t = allocation(1e-4, 1e-3, 20.0, budget=600.0)
    >>> round(float(t["t"].iloc[0]), 1), int(t["K"].iloc[0])
    (14.1, 17)
    """
    tau2 = as_finite_real(tau2, "tau2", lo=0.0, must="finite and >= 0")
    v = as_finite_real(v, "v", lo=0.0, lo_open=True, must="> 0")
    c0 = as_finite_real(overhead, "overhead", lo=0.0, lo_open=True, must="> 0")
    t_min = as_finite_real(t_min, "t_min", lo=0.0, must="finite and >= 0")
    if (budget is None) == (target_stderr is None):
        raise InvalidInputError("allocation: give exactly one of budget and target_stderr")
    t_opt = np.sqrt(v * c0 / tau2) if tau2 > 0 else np.inf
    t = max(float(t_opt), t_min)
    if budget is not None:
        C = as_finite_real(budget, "budget", lo=0.0, lo_open=True, must="> 0")
        if not np.isfinite(t):
            K, t = 1, C - c0
        else:
            K = max(1, int(np.floor(C / (c0 + t))))
    else:
        se = as_finite_real(target_stderr, "target_stderr", lo=0.0, lo_open=True, must="> 0")
        if not np.isfinite(t):
            raise InvalidInputError("allocation: with tau2 = 0 a target error sets the sampling time of one "
                                    "packing, not a number of packings: give a budget")
        K = max(1, int(np.ceil((tau2 + v / t) / se ** 2)))
    rows = [_row("optimal", K, t, tau2, v, c0)]
    for Kc, tc in compare:
        r = _row("given", int(Kc), float(tc), tau2, v, c0)
        best = np.sqrt((tau2 + v / t) * (c0 + t) / r["cost"]) if np.isfinite(t) else np.sqrt(v / (r["cost"] - c0))
        r["stderr_ratio"] = r["stderr"] / best
        rows.append(r)
    return pd.DataFrame(rows)


def _row(design: str, K: int, t: float, tau2: float, v: float, c0: float) -> dict:
    if K < 1 or not t > 0:
        raise InvalidInputError(f"allocation: a design needs K >= 1 and t > 0, got K = {K}, t = {t}")
    var1 = tau2 + v / t
    return dict(design=design, K=int(K), t=float(t), cost=float(K * (c0 + t)), stderr=float(np.sqrt(var1 / K)),
                sampling_share=float((v / t) / var1), stderr_ratio=1.0)
