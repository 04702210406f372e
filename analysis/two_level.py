r"""The two-level error model of a quantity measured on several packings.

A quantity Q (a sampled mean such as L, or an exact one such as tau_m) is
measured on K packings of one state point.  Packing i gives

    x_i = mu + u_i + e_i,      u_i ~ N(0, tau^2),      e_i ~ N(0, s_i^2),

where mu is the mean over *all* packings of the state point (the number a
physical claim is about), u_i the packing's own deviation (its fabric;
tau^2 the between-packing variance) and e_i the sampling noise of the
force-network ensemble on that packing, with known standard error s_i
(0 for an exact value).  This is the random-effects model of
meta-analysis; the estimators below are its standard ones.

:func:`two_level`
    mu, tau^2 and their intervals from one group's ``(x_i, s_i)``.
:class:`TwoLevel`
    the result.

Notes
-----
*Between variance (REML).*  tau^2 maximises the restricted log-likelihood

    l_R(tau^2) = -1/2 [ sum_i ln v_i + ln sum_i 1/v_i + sum_i (x_i - mu_w)^2 / v_i ],
    v_i = s_i^2 + tau^2,   mu_w = sum_i x_i / v_i / sum_i 1/v_i,

on tau^2 >= 0 (Viechtbauer, J. Educ. Behav. Stat. 30, 261 (2005)).  With
every s_i = 0 its maximum is the sample variance (ddof = 1) in closed form.
REML rather than DerSimonian-Laird: it is the likelihood estimate with the
mean profiled out, and less biased for unequal s_i with few packings.

*Its interval (Q-profile).*  The generalised Q statistic

    Q(tau^2) = sum_i (x_i - mu_w)^2 / v_i

is chi^2 with K - 1 degrees of freedom at the true tau^2 and decreases in
tau^2; the interval solves ``Q(tau^2) = chi2_{K-1}`` at the quantiles
``(1 +- level)/2`` (Viechtbauer, Stat. Med. 26, 37 (2007)).  It is exact
under normality for any K >= 2; a bound is 0 when Q(0) is already below its
quantile.  With every s_i = 0 it is the textbook chi^2 interval of a variance.

*Error of the mean (Hartung-Knapp-Sidik-Jonkman, with the ad hoc
variance correction).*  With weights ``w_i = 1/(s_i^2 + tau^2)`` at the
REML tau^2,

    var_HK = sum_i w_i (x_i - mu_w)^2 / ((K - 1) sum_i w_i),
    var    = max(var_HK, 1 / sum_i w_i),

and ``mu_w +- t_{K-1} sqrt(var)`` is the interval (Hartung & Knapp,
Stat. Med. 20, 3875 (2001); Sidik & Jonkman, Stat. Med. 21, 3153 (2002);
the correction ``max(., 1/sum w)``: Knapp & Hartung, Stat. Med. 22, 2693
(2003), Röver, Knapp & Friede, BMC Med. Res. Methodol. 15, 99 (2015)).
For equal s_i, var_HK is ``sd^2 / K``, the sem of the packing values.  Plain
HKSJ has the nominal coverage on average, but with few packings that happen
to lie closer together than their sampling errors it gives an error far
below what either level allows (two packings 1e-5 apart with sampling
errors 1e-3: an error 5e-6), and such a point then dominates any fit it
enters; the correction never lets the error fall below that of the
random-effects model itself.  Its price is over-coverage where the packing
spread is not larger than the sampling noise (measured, with plain HKSJ
and the Wald bar beside it, in ``benchmarks/two_level.md``); where the
spread dominates both agree.  ``TwoLevel.mean_stderr_hk`` keeps the plain
value.

*One packing.*  K = 1 gives ``mu = x_1`` and no tau^2: the error of the
mean is ``sqrt(s_1^2 + tau^2)`` with a tau^2 predicted from other packings
(:func:`analysis.packing_average.packing_mean` does that, and says so);
this module returns tau^2 = NaN.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from polytope.validation import check_array

from .errors import InvalidInputError

__all__ = ["TwoLevel", "two_level", "LEVEL"]

#: Probability content of the intervals: one normal standard deviation.
LEVEL = 0.6826894921370859


@dataclass(frozen=True)
class TwoLevel:
    """The two-level estimate of one group (see the module Notes).

    Attributes
    ----------
    K : int
        Packings.
    mean, mean_stderr : float
        ``mu_w`` and its standard error, HKSJ with the variance correction
        (NaN for K = 1: see :func:`two_level`).
    mean_stderr_hk : float
        The plain HKSJ error (without the correction).
    mean_lo, mean_hi : float
        ``mu_w -+ t_{K-1} mean_stderr`` at :attr:`level`.
    tau2, tau2_lo, tau2_hi : float
        REML between-packing variance and its Q-profile interval.
    sampling_rms : float
        ``sqrt(mean s_i^2)``, the typical sampling error of one packing.
    level : float
    """

    K: int
    mean: float
    mean_stderr: float
    mean_stderr_hk: float
    mean_lo: float
    mean_hi: float
    tau2: float
    tau2_lo: float
    tau2_hi: float
    sampling_rms: float
    level: float

    @property
    def between_sd(self) -> float:
        """sqrt(tau2): the packing-to-packing standard deviation of Q."""
        return float(np.sqrt(self.tau2))


def _weighted(x, s2, tau2):
    w = 1.0 / (s2 + tau2)
    mu = float(np.sum(w * x) / np.sum(w))
    return w, mu


def _q(x, s2, tau2) -> float:
    w, mu = _weighted(x, s2, tau2)
    return float(np.sum(w * (x - mu) ** 2))


def _restricted_loglik(x, s2, tau2) -> float:
    w, mu = _weighted(x, s2, tau2)
    return float(-0.5 * (-np.sum(np.log(w)) + np.log(np.sum(w)) + np.sum(w * (x - mu) ** 2)))


def _scale2(x, s2) -> float:
    """A variance scale of the group, for the search ranges (> 0 unless every value is equal and exact)."""
    return float(np.var(x, ddof=1) + np.mean(s2))


def _reml_tau2(x, s2) -> float:
    from scipy.optimize import minimize_scalar

    if np.all(s2 == 0):
        return float(np.var(x, ddof=1))
    scale = _scale2(x, s2)
    tiny = 1e-14 * scale                         # tau2 = 0 itself is singular if some s_i = 0
    grid = scale * np.logspace(-12, 3, 61)
    w = 1.0 / (s2[None, :] + grid[:, None])                    # all grid points at once
    mu = np.sum(w * x, axis=1, keepdims=True) / np.sum(w, axis=1, keepdims=True)
    ll = -0.5 * (-np.sum(np.log(w), axis=1) + np.log(np.sum(w, axis=1)) + np.sum(w * (x - mu) ** 2, axis=1))
    at_zero = _restricted_loglik(x, s2, 0.0) if np.all(s2 > 0) else -np.inf
    j = int(np.argmax(ll))
    if at_zero >= ll[j] and j == 0:
        return 0.0
    lo, hi = np.log(grid[max(j - 1, 0)]), np.log(grid[min(j + 1, grid.size - 1)])
    r = minimize_scalar(lambda t: -_restricted_loglik(x, s2, np.exp(t)), bounds=(lo, hi), method="bounded",
                        options=dict(xatol=1e-10))
    t = float(np.exp(r.x))
    if at_zero >= _restricted_loglik(x, s2, t):
        return 0.0
    return t if t > tiny else 0.0


def _q_profile(x, s2, level) -> tuple[float, float]:
    from scipy.optimize import brentq
    from scipy.stats import chi2

    k = x.size
    upper_q, lower_q = chi2.ppf(0.5 + level / 2, k - 1), chi2.ppf(0.5 - level / 2, k - 1)
    scale = _scale2(x, s2)
    if scale == 0:
        return 0.0, 0.0
    q0 = _q(x, s2, 0.0) if np.all(s2 > 0) else np.inf

    def root(target):
        if not q0 > target:
            return 0.0
        lo, hi = 1e-14 * scale, scale
        while _q(x, s2, hi) > target:             # Q -> 0 as tau2 -> inf: a bracket exists
            hi *= 10.0
        if _q(x, s2, lo) <= target:
            return lo
        return float(brentq(lambda t: _q(x, s2, t) - target, lo, hi, xtol=1e-14 * scale, rtol=1e-10))

    return root(upper_q), root(lower_q)


def two_level(values, stderrs=None, *, level: float = LEVEL) -> TwoLevel:
    r"""Population mean and between-packing variance of one group of packings.

    Parameters
    ----------
    values : (K,) float
        One estimate per packing, finite.
    stderrs : (K,) float, optional
        Their sampling errors, finite and >= 0 (omitted: exact values).
    level : float
        Probability content of the intervals, in (0, 1); default one sigma.

    Returns
    -------
    TwoLevel
        For K = 1: ``mean = x_1`` and every error and variance NaN (the
        model cannot separate the two levels from one packing).

    Raises
    ------
    InvalidInputError
        Non-finite values or errors, negative errors, or a bad level.

    Examples
    --------
    Equal sampling errors s: the HKSJ error is the sem of the values, the
    random-effects floor ``1/sqrt(sum w)`` equals it (to the REML tolerance),
    and the REML tau^2 is their variance less s^2.

    >>> r = two_level([10.0, 12.0, 11.0, 13.0], [0.1, 0.1, 0.1, 0.1])
    >>> round(r.mean, 12), round(r.mean_stderr, 6), round(r.mean_stderr_hk, 12)
    (11.5, 0.645497, 0.645497224368)
    >>> round(r.between_sd, 4), r.tau2_lo < r.tau2 < r.tau2_hi
    (1.2871, True)
    """
    x = check_array("values", values, ndim=1, error=InvalidInputError)
    if x.size < 1:
        raise InvalidInputError("values must hold at least one estimate; got none")
    s = (np.zeros_like(x) if stderrs is None else
         check_array("stderrs", stderrs, shape=x.shape, lo=0.0, error=InvalidInputError))
    if not 0.0 < level < 1.0:
        raise InvalidInputError(f"level must be in (0, 1); got {level!r}")
    s2 = s ** 2
    k = int(x.size)
    rms = float(np.sqrt(np.mean(s2)))
    if k == 1:
        nan = float("nan")
        return TwoLevel(1, float(x[0]), nan, nan, nan, nan, nan, nan, nan, rms, level)
    return _estimate(x, s2, level, rms)


def _estimate(x, s2, level, rms) -> TwoLevel:
    from scipy.stats import t as student

    k = int(x.size)
    tau2 = _reml_tau2(x, s2)
    if _scale2(x, s2) == 0:                      # equal exact values: no spread at all
        m = float(x[0])
        return TwoLevel(k, m, 0.0, 0.0, m, m, 0.0, 0.0, 0.0, rms, level)
    # tau2 = 0 with an exact value among noisy ones: its weight is infinite; the floor keeps it finite
    floor = 0.0 if np.all(s2 > 0) else 1e-14 * _scale2(x, s2)
    w, mu = _weighted(x, s2, max(tau2, floor))
    var_hk = float(np.sum(w * (x - mu) ** 2) / ((k - 1) * np.sum(w)))
    se = float(np.sqrt(max(var_hk, 1.0 / np.sum(w))))
    half = float(student.ppf(0.5 + level / 2, k - 1)) * se
    lo, hi = _q_profile(x, s2, level)
    return TwoLevel(k, mu, se, float(np.sqrt(var_hk)), mu - half, mu + half, tau2, lo, hi, rms, level)
