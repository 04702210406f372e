"""Estimates of a run from its chains' accumulators: L^2, its error, ESS, R-hat.

Estimate of L^2
---------------
``mean_sq_distance = 2 sum_c var^_c`` with the bias-corrected
per-coordinate variances of
:func:`polytope.sampling.observables.unbiased_variance`, from exact
streaming moments of every chain.  The pooled sample variance ``S_c^2``
(ddof=1, the reported ``var``) of ``N`` autocorrelated samples has
``E S_c^2 (N - 1) / N = sigma_c^2 - Var(xbar_c)`` (from ``sum_t (x_t -
xbar)^2 = sum_t (x_t - mu)^2 - N (xbar - mu)^2``) with ``Var(xbar_c) =
sigma_c^2 / ESS_c``, not ``sigma_c^2 / N``: ``2 sum S_c^2`` is low by
``~L^2 / ESS``, i.e. by ``~sqrt(ESS_g d_eff / 2) / ESS`` of its own standard
error, which is not small in high dimension.  Hence ``var^_c = S_c^2 (N -
1) / N + Var^(xbar_c)`` with ``Var^(xbar_c) = s^2(chain means) / chains``
(Gelman & Rubin's ``var^+``, exactly unbiased for independent stationary
chains of any length; one chain: batch means, Flegal & Jones 2010,
doi:10.1214/10-AOS735).  Equivalently, ``mean_sq_distance`` is the mean of
``|x - x'|^2`` over all pairs of kept samples from *different* chains.  The
correction is applied whether or not the run converged (it only grows the
estimate when the chains still disagree, the conservative direction), and
``counters["mean_sq_distance_uncorrected"] = 2 sum var`` keeps the
uncorrected value.  ``var`` itself stays the pooled sample variance
(ddof=1), so that consecutive results can still be pooled exactly from
``(n, mean, var)``; hence ``mean_sq_distance != 2 sum var``.

Error of L^2
------------
Its influence function is ``2 |x - mu|^2`` up to a constant, so to first
order its Monte Carlo error is ``2 MCSE(mean of g)`` with the scalar trace
``g_t = |x_t - m|^2`` stored per kept sample, ``m`` the mean at the end of
burn-in.  ``E g = sum Var + |m - mu|^2``; only fluctuations of g matter and
the term from ``m != mu`` changes them by ``2 (m - mu).(x - mu)``, negligible
when the burn-in mean is close to mu.  ``MCSE(mean g) = sd(g) /
sqrt(ESS_mean(g))``, ESS from Geyer's initial monotone sequence over split
chains (Vehtari et al. 2021, doi:10.1214/20-BA1221; Geyer 1992,
doi:10.1214/ss/1177011137).  The bias correction does not change this error
to first order: ``Var^(xbar)`` is ``O(L^2 / ESS)`` and its fluctuations are
smaller still (``m - 1`` degrees of freedom per coordinate, averaged over
coordinates), so it adds ``O(1/ESS)`` to an error of relative size
``O(1/sqrt(ESS))``.

Convergence
-----------
``converged = rhat < RHAT_MAX and ess >= ESS_MIN`` (1.01 and 400) with the
rank-normalised split R-hat and bulk ESS of g.  When not converged the
driver issues a :class:`polytope.errors.ConvergenceWarning` and reports
every standard error (``mean_sq_distance_stderr``, ``mean_stderr``, the
observables' ``*stderr``) as ``inf``: chains that have not mixed can agree
with each other and still be far from the answer, so no finite error bar is
offered; the warning quotes the ESS-based and between-chain values.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np

from . import diagnostics as dg
from .observables import Moments, unbiased_variance

__all__ = ["Estimates", "estimates", "conservative_se", "target_rel_error", "finalize_observables",
           "inf_errors", "RHAT_MAX", "ESS_MIN"]

#: convergence rule: R-hat of g below this and bulk ESS of g at least ESS_MIN
RHAT_MAX = 1.01
ESS_MIN = 400.0


class Estimates(NamedTuple):
    """Pooled moments and the estimate of L^2 with its diagnostics (see :func:`estimates`)."""

    moments: Moments
    msd: float
    se: float
    ess: float
    rhat: float
    converged: bool
    msd_raw: float


# the API reference resolves the field annotations through the constructor's module
Estimates.__new__.__module__ = __name__


def estimates(accs) -> Estimates:
    """Pooled moments and the estimate of L^2 with its diagnostics, from the chains'
    :class:`~.chains.Accumulators` ``accs``.

    Returns the pooled :class:`Moments`, ``msd = 2 sum_c var_c`` with the
    bias-corrected variances of :func:`unbiased_variance`, its first-order
    standard error ``se = 2 MCSE(mean g)``, bulk ESS and R-hat of the trace
    g, the convergence flag, and ``msd_raw = 2 sum_c S_c^2`` (pooled sample
    variances, ddof=1: the estimate before the correction).
    """
    mom = accs[0].moments
    for c in accs[1:]:
        mom = mom.merge(c.moments)
    msd_raw = float(2.0 * mom.var.sum())
    var_hat, _ = unbiased_variance([c.moments for c in accs], [c.bm for c in accs])
    msd = float(2.0 * var_hat.sum())
    traces = np.array([np.concatenate(c.trace) if c.trace else np.zeros(0) for c in accs])
    n = traces.shape[1]
    if n >= 4:
        with np.errstate(invalid="ignore", divide="ignore"):
            ess = dg.ess_bulk(traces)
            rh = dg.rhat(traces)
            se = 2.0 * dg.mcse_mean(traces)
    else:
        ess, rh, se = float("nan"), float("nan"), float("nan")
    if not np.isfinite(ess):
        ess = 0.0
    if traces.size and np.all(traces == traces.flat[0]):
        rh, se = 1.0, 0.0  # a constant trace (dim-0-like chain): nothing to mix
    converged = bool(np.isfinite(rh) and rh < RHAT_MAX and ess >= ESS_MIN)
    return Estimates(mom, msd, se, ess, rh, converged, msd_raw)


def conservative_se(accs) -> float:
    """Between-chain standard error of ``2 sum Var`` (quoted when not converged)."""
    if len(accs) < 2:
        return np.inf
    per = np.array([2.0 * np.nansum(c.moments.var) for c in accs])
    return float(per.std(ddof=1) / np.sqrt(len(accs)))


def target_rel_error(target: str, msd: float, se: float, obs_results: dict) -> float:
    """Relative standard error of the stopping target.

    ``"mean_sq_distance"``: ``se / msd``; ``"L"``: half of it (delta method);
    an observable's name: the largest relative error over its labels.
    """
    if target == "mean_sq_distance":
        return se / msd if msd > 0 else np.inf
    if target == "L":
        return 0.5 * se / msd if msd > 0 else np.inf
    r = obs_results[target]
    mean = np.atleast_1d(np.asarray(r.mean, dtype=float))
    err = np.atleast_1d(np.asarray(r.stderr, dtype=float))
    ok = np.isfinite(mean) & (mean != 0)
    if not ok.any():
        return np.inf
    return float(np.nanmax(err[ok] / np.abs(mean[ok])))


def finalize_observables(accs, specs) -> dict:
    """``{name: result}`` of every observable, pooled over the chains."""
    out = {}
    for i, s in enumerate(specs):
        parts = [c.obs[i] for c in accs]
        out[s.name] = type(parts[0]).finalize(parts)
    return out


def inf_errors(r):
    """Copy of an observable result with every standard error set to inf."""
    out = {}
    for f in dataclasses.fields(r):
        if f.name.endswith("stderr"):
            v = getattr(r, f.name)
            out[f.name] = np.full_like(np.asarray(v, dtype=float), np.inf) if np.ndim(v) else float("inf")
    return dataclasses.replace(r, **out)
