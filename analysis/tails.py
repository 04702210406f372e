r"""The tail of the force distribution P(f) over all contacts, from windowed marginals.

:func:`polytope.sampling.windowed.windowed_marginal` gives the density of one
contact force ``p_j(f)`` down to 1e-30 and below.  The distribution of all
contact forces is their average, ``P(f) = (1/n) sum_j p_j(f)``; this module
chooses which contacts to measure and how deep (:func:`design_tail`),
combines them into an unbiased estimate of ``P(f)`` with its covariance
(:func:`ensemble_tail`), checks it against a direct histogram of all
contacts (:func:`overlap_check`), fits ``ln P = k - c f^a`` and ``ln P = k - c (f -
f_0)^2`` over the tail (:func:`fit_tail`), and gives the local exponent
``a(f) = d ln(-ln P) / d ln f`` with its errors (:func:`local_exponent`).

Notes
-----
*Why a design.*  Windows on every contact would cost n times the windows of
one (n = 2560 at N = 1024).  Which contacts carry ``P`` changes with depth:
at the end of the direct histogram tens of contacts share it, deep in the
tail a handful.  A take-all stratum of the largest proxy plus a few
uniformly drawn contacts misses the intermediate carriers (most uniform
draws carry nothing there; the few that do are rarely drawn) and its
between-contact error rests on one degree of freedom.

*Probability-proportional-to-size draws by depth level.*  The range of f is
cut at depths ``b_1 < b_2 < ...`` (where the proxy average reaches given
levels of P).  Level l draws ``m_l`` contacts with replacement with
probabilities ``pi^l_j`` proportional to a size: contact j's largest share
``w_j(f) / sum_k w_k(f)`` over the level's range of depths, ``w_j`` the
Gaussian extrapolation ``N(f; m_j, s_j)`` of its direct-sample mean and
standard deviation (then no contact's share of P in the range is much
larger than its draw probability), mixed with a uniform share ``epsilon``
(defensive mixture, Hesterberg, Technometrics 37, 185 (1995)): ``pi^l =
(1 - epsilon) w / sum w + epsilon / n``.  A contact drawn at level l is
measured down to ``b_{l+1}`` (the last level: to the floor).  A bin of
level l (``b_l <= f < b_{l+1}``) is measured by every draw of the levels
``k >= l``, which together are draws from the mixture ``pi_mix^l = sum_{k
>= l} m_k pi^k / M_l``: the Hansen-Hurwitz estimator with the balance
heuristic (Hansen & Hurwitz, Ann. Math. Stat. 14, 333 (1943); Veach &
Guibas, SIGGRAPH 1995)

    P(f) = (1 / M_l) sum_{draws i of levels >= l} p_{J_i}(f) / (n pi_mix^l(J_i))

is unbiased for any sizes with ``pi > 0`` (the defensive share guarantees
it and bounds every term).  The levels' draws are independent, so its
variance is ``sum_{k >= l} (m_k / M_l)^2 Var_k(y) / m_k``, estimated from
the spread of the terms ``y`` within each level (``m_k >= 2``): an honest
between-contact error whatever the proxy's quality, which affects only its
size.  Each distinct contact is measured once (a contact drawn twice is
reused); its stitching covariance enters by the delta method on top of the
spread, which already holds part of it (conservative).

*The LP maximum of each contact.*  A contact's force is bounded on the
force space by its LP maximum ``f_max_j = max x_j`` over F_tau, and the
Gaussian extrapolation knows nothing of it: deep in the tail it gives
weight to contacts that cannot reach that far and misranks those that
reach farthest.  With the maxima (``f_max=``), the proxy is zero at ``f >=
f_max_j`` (the levels' depths follow the truncated average), and a share
``rho`` of each level goes uniformly to the contacts whose maximum lies in
the level's deeper half.  At N <= 256 every contact's maximum is solved;
at larger N those of the contacts the Gaussian proxy ranks highest plus a
uniform random share of the rest (:func:`lp_candidates`), the others
stay untruncated with no reach share.  The estimator stays unbiased
either way (every ``pi > 0``): the maxima only move draws to where P is.

*How deep each contact goes.*  A contact drawn at level l goes to ``b_{l+1}``
(``t_stop``) or until its density falls below ``eta min_{k <= l} n
pi_mix^k_j P_k``, ``P_k`` the lowest P of level k; beyond its last window
its density counts as 0.  ``p_j`` is log-concave (a marginal of a uniform
point of a convex body), so beyond the last window it stays below that
floor: each such term is below ``eta P_k <= eta P(f)`` in a bin of level k,
and the bias is downward and at most ``eta`` relative.  The cost goes with
the decades of its own density a contact is followed through, one window
per ``ln(1/q)``: most draws are cheap (they stop at the first levels'
depths, or at their floor), only the deep levels' few go to the floor.
Following every draw as deep as it matters against a proxy of P(f)
instead (a stopping curve, bounded by the tangent of the log-concave
density) was measured to cost more windows for the same floor: the
exponential bound of a concave ``ln p_j`` is loose far beyond the last
window.

*Anchoring at the census.*  Where a direct histogram of all contacts is
precise (relative error <= ``census_rel``) it is ``P``: no contact is left
out there.  The windowed estimate is kept alongside (``P_windowed``) for
the overlap check, and ``P_measured = (1/n) sum_{measured j} p_j`` over the
distinct measured contacts, divided by the census, says how much of ``P``
the measured set carries (column ``carried``).

*Fit range.*  ``ln P = k - c f^a`` is fitted by generalised least squares,
with the full covariance of ``ln P`` over the bins (stitching errors are
shared along each contact's chain of windows, between-contact errors along
the draws), over the bins with ``f >= f_fit`` (default 2: twice the mean
force, past the peak and the bulk) and ``P`` at least the floor.  Standard
errors of ``a, c, k`` from the inverse of the GLS normal matrix, also given
scaled by ``sqrt(max(1, chi2/dof))``.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np
import pandas as pd

from ._common import add_params
from .errors import FitError, InvalidInputError

__all__ = ["check_levels", "tail_depth", "proxy_log_size", "pps_probabilities", "design_tail", "TailDesign",
           "lp_candidates", "proxy_order", "ensemble_tail", "overlap_check", "fit_tail", "local_exponent"]


def tail_depth(mean, sd, floor: float, f_max=None) -> float:
    r"""The force ``f*`` where the (truncated) Gaussian extrapolation of the contacts' average reaches ``floor``.

    Parameters
    ----------
    mean, sd : (n,) float
        Per-contact mean and standard deviation of the force (direct sample).
    floor : float in (0, 1)
    f_max : (n,) float, optional
        Each contact's largest force on the force space (its LP maximum; inf
        where not known): its proxy is zero beyond (:func:`proxy_log_size`).

    Returns
    -------
    float
        Root of ``(1/n) sum_j w_j(f) = floor`` above ``max m_j``; with
        ``f_max`` the average can jump below the floor where a contact's
        reach ends, and the root is that jump.

    Examples
    --------
    >>> round(tail_depth([1.0], [1.0], 0.05 / np.sqrt(2 * np.pi)), 4)
    3.4477
    >>> round(tail_depth([1.0], [1.0], 0.05 / np.sqrt(2 * np.pi), f_max=[3.0]), 4)
    3.0
    """
    from scipy.optimize import brentq

    m, s = _moments(mean, sd)
    fm = _reach(f_max, m.size)
    lf = np.log(floor)

    def g(f):
        lw = proxy_log_size(m, s, f, fm)
        top = lw.max()
        if not np.isfinite(top):
            return -1e6                    # beyond every contact's reach: far below any floor
        return top + np.log(np.mean(np.exp(lw - top))) - lf

    lo = float(m.max())
    hi = lo + 1.0
    while g(hi) > 0:
        hi = lo + 2.0 * (hi - lo)
    return float(brentq(g, lo, hi, xtol=1e-10)) if g(lo) > 0 else lo


def proxy_log_size(mean, sd, f: float, f_max=None) -> np.ndarray:
    r"""``ln N(f; m_j, s_j)``: the Gaussian extrapolation of each contact's density at f, -inf beyond its reach.

    Parameters
    ----------
    mean, sd : (n,) float
    f : float
    f_max : (n,) float, optional
        The contacts' LP maxima: a contact's force never exceeds it, so its
        density is zero at ``f >= f_max`` (inf: not known, no truncation).

    Examples
    --------
    >>> proxy_log_size([0.0], [1.0], 0.0).round(4).tolist()
    [-0.9189]
    >>> proxy_log_size([0.0, 0.0], [1.0, 1.0], 2.0, f_max=[1.5, np.inf]).round(4).tolist()
    [-inf, -2.9189]
    """
    m, s = _moments(mean, sd)
    lw = -0.5 * ((f - m) / s) ** 2 - np.log(s * np.sqrt(2 * np.pi))
    return lw if f_max is None else np.where(f < _reach(f_max, m.size), lw, -np.inf)


def _reach(f_max, n: int) -> np.ndarray:
    """The LP maxima as a (n,) float array (inf: not known), checked."""
    if f_max is None:
        return np.full(n, np.inf)
    fm = np.asarray(f_max, dtype=np.float64)
    if fm.shape != (n,) or np.any(np.isnan(fm)) or np.any(fm <= 0):
        raise InvalidInputError(f"f_max must be ({n},), > 0 and not nan (inf where not known); got shape "
                                f"{fm.shape}" + (f", smallest {np.nanmin(fm):.3g}" if fm.size else ""))
    return fm


def _moments(mean, sd):
    m = np.asarray(mean, dtype=np.float64)
    s = np.asarray(sd, dtype=np.float64)
    if m.ndim != 1 or m.shape != s.shape or m.size == 0:
        raise InvalidInputError(f"mean and sd must be 1-D of one length >= 1; got shapes {m.shape}, {s.shape}")
    if not (np.all(np.isfinite(m)) and np.all(np.isfinite(s)) and np.all(s > 0)):
        raise InvalidInputError("mean and sd must be finite and sd > 0 (give only contacts that carry a force)")
    return m, s


def pps_probabilities(log_size, defensive: float) -> np.ndarray:
    r"""Draw probabilities proportional to ``exp(log_size)``, mixed with a uniform share.

    Parameters
    ----------
    log_size : (n,) float
    defensive : float in (0, 1]
        ``pi = (1 - defensive) w / sum w + defensive / n``: every contact can
        be drawn, and ``p_j / (n pi_j) <= p_j / defensive``.

    Examples
    --------
    >>> pps_probabilities(np.log([3.0, 1.0]), 0.5).tolist()
    [0.625, 0.375]
    """
    lw = np.asarray(log_size, dtype=np.float64)
    if lw.ndim != 1 or lw.size == 0 or np.any(np.isnan(lw)):
        raise InvalidInputError(f"log_size must be 1-D, non-empty, not nan; got shape {lw.shape}")
    if not 0.0 < defensive <= 1.0:
        raise InvalidInputError(f"defensive must be in (0, 1]; got {defensive!r}")
    w = np.exp(lw - lw.max())
    return (1.0 - defensive) * w / w.sum() + defensive / lw.size


class TailDesign(dict):
    r"""The depth-graded draws of contacts (a dict).

    Keys: ``n`` (candidates), ``bounds`` ((L + 1,) depths ``b_0 = 0 < b_1 < ... < b_L = inf`` of the
    levels' ranges of f), ``depth`` ((L, 2) the proxy's depths of each level's range of sizes), ``p_levels``
    ((L,) the lowest P of each level), ``m`` ((L,) draws per level), ``pi`` ((L, n) draw probabilities),
    ``draws`` (list of L int arrays: the contacts drawn, with replacement), ``contacts`` (sorted distinct
    drawn contacts), ``deepest`` (per distinct contact: the deepest level it was drawn in), ``t_stop`` (per
    distinct contact: ``b_{l+1}`` of that level, inf for the last), ``floor`` (per distinct contact: the
    density below which its terms are negligible, ``eta min_l n pi_mix^l P_l`` over its levels), ``pi_mix``
    ((n,) the pooled draws' probabilities of all levels), ``f_max`` ((n,) the LP maxima the design used,
    inf where not known).
    """


def design_tail(mean, sd, *, floor: float, levels=((1e-8, 16), (None, 6)), p_start: float = 1e-2,
                defensive: float = 0.2, eta: float = 0.01, rng=None, f_max=None, reach: float = 0.2) -> TailDesign:
    r"""Which contacts to measure, and how deep: probability-proportional-to-size draws by depth level.

    Parameters
    ----------
    mean, sd : (n,) float
        Direct-sample mean and standard deviation of each candidate contact's
        force (from a sample independent of the measurements).
    floor : float in (0, 1)
        The lowest P of the tail.
    levels : sequence of (P_level or None, m)
        Per level, the lowest P of its range (None: the floor; only the last)
        and its number of draws (>= 2).  Level l's sizes are taken over the
        depths between the proxy's depths of the previous level's P and of
        its own.
    p_start : float
        The P where the first level's range of sizes starts.
    defensive : float in (0, 1]
        Uniform share of the draw probabilities (:func:`pps_probabilities`).
    eta : float in (0, 1)
        A contact's term below ``eta`` times P is negligible.
    rng : None, int, SeedSequence or Generator
    f_max : (n,) float, optional
        Each contact's LP maximum force on the force space (inf where not
        solved, e.g. :func:`lp_candidates` at large N): the proxy is zero
        beyond it, and the contacts that reach into a level get a share.
    reach : float in [0, 1 - defensive)
        Share of each level's probabilities spread uniformly over the
        contacts whose LP maximum lies beyond the middle of the level's range
        of depths (if none, beyond its start; with no such contact, or no
        ``f_max``, the share goes to the proxy).

    Returns
    -------
    TailDesign

    Raises
    ------
    InvalidInputError
        Bad moments, levels, LP maxima or settings.

    Notes
    -----
    Level l's probabilities are ``pi^l = (1 - epsilon - rho) w / sum w +
    rho 1[j in R_l] / |R_l| + epsilon / n``, ``w`` the largest share of the
    truncated Gaussian proxy over the level's depths, ``R_l`` the contacts
    that can reach the level's deeper half.  A contact's force cannot exceed
    its LP maximum, so its proxy is zero there; the proxy's depths (and so
    the levels' ranges) follow the truncated average.  The Hansen-Hurwitz
    estimator of :func:`ensemble_tail` is unbiased for any ``pi > 0``; the
    reach share only lowers its variance where the Gaussian proxy misranks
    the contacts that carry the deepest decades (a contact whose density
    falls slower than a Gaussian and reaches far).

    Examples
    --------
    >>> d = design_tail([1.0, 1.0, 1.0, 1.2], [0.4, 0.4, 0.9, 0.5], floor=1e-12,
    ...                 levels=((1e-4, 3), (None, 2)), rng=0)
    >>> len(d["draws"][0]), len(d["draws"][1]), bool(np.all(np.diff(d["bounds"]) > 0))
    (3, 2, True)

    A contact that cannot reach the deep level gets only the defensive share there:

    >>> d = design_tail([1.0, 1.0], [0.5, 0.5], floor=1e-12, levels=((1e-4, 2), (None, 2)),
    ...                 f_max=[2.5, 9.0], rng=0)
    >>> d["pi"][1].round(3).tolist()
    [0.1, 0.9]
    """
    m, s = _moments(mean, sd)
    n = m.size
    fm = _reach(f_max, n)
    lv = check_levels(levels, floor, p_start=p_start, defensive=defensive, eta=eta, reach=reach)
    p_lev = np.array([floor if p is None else p for p, _ in lv])
    cuts = np.array([tail_depth(m, s, p, fm) for p in p_lev])
    if np.any(np.diff(cuts) <= 0):
        raise InvalidInputError(f"the levels' depths must increase; got {cuts.round(3).tolist()} for P levels "
                                f"{p_lev.tolist()}")
    starts = np.r_[tail_depth(m, s, p_start, fm), cuts[:-1]]
    depth = np.column_stack([starts, cuts])
    pi = np.array([_level_probabilities(m, s, fm, a, b, defensive, reach) for a, b in depth])
    g = np.random.default_rng(rng)
    ms = np.array([k for _, k in lv], dtype=np.int64)
    draws = [np.sort(g.choice(n, size=int(k), replace=True, p=p)) for k, p in zip(ms, pi)]
    contacts = np.unique(np.concatenate(draws))
    deepest = np.array([max(l for l, d in enumerate(draws) if j in d) for j in contacts], dtype=np.int64)
    bounds = np.r_[0.0, cuts[:-1], np.inf]
    mix = np.array([_mixture(pi, ms, l) for l in range(ms.size)])       # (L, n): draws of levels >= l
    fl = np.array([min(eta * n * mix[k, j] * p_lev[k] for k in range(l + 1)) for j, l in zip(contacts, deepest)])
    return TailDesign(n=n, bounds=bounds, depth=depth, p_levels=p_lev, m=ms, pi=pi, draws=draws,
                      contacts=contacts, deepest=deepest, t_stop=bounds[deepest + 1], floor=np.minimum(fl, 1e-2),
                      pi_mix=mix[0], f_max=fm)


def _level_probabilities(m, s, fm, a, b, defensive: float, reach: float) -> np.ndarray:
    """One level's draw probabilities: proxy share, reach share and the defensive uniform share."""
    n = m.size
    lw = _level_log_size(m, s, a, b, fm)
    known = np.isfinite(fm)
    R = known & (fm > 0.5 * (a + b))
    R = R if R.any() else known & (fm > a)
    w = np.exp(lw - lw.max()) if np.isfinite(lw).any() else np.ones(n)
    share = w / w.sum()
    rho = reach if R.any() else 0.0
    r = R / max(R.sum(), 1)
    return (1.0 - defensive - rho) * share + rho * r + defensive / n


def lp_candidates(mean, sd, *, floor: float, k_top: int, k_random: int, p_start: float = 1e-2,
                  rng=None) -> np.ndarray:
    r"""The contacts whose LP maximum a design of a large packing solves: the proxy's top ranks and a random share.

    Parameters
    ----------
    mean, sd : (n,) float
        Direct-sample moments of the candidates (as :func:`design_tail`).
    floor : float in (0, 1)
    k_top : int >= 0
        The contacts of the largest Gaussian-proxy share of P anywhere
        between the depths of ``p_start`` and of ``floor``.
    k_random : int >= 0
        And this many drawn uniformly without replacement from the rest, so
        that a contact the proxy misranks can still be found.
    p_start : float
    rng : None, int, SeedSequence or Generator

    Returns
    -------
    (k,) int
        Sorted positions among the candidates, ``k = min(n, k_top + k_random)``.

    Examples
    --------
    >>> lp_candidates([1.0, 1.0, 1.0, 1.0], [0.3, 0.9, 0.4, 0.5], floor=1e-10, k_top=1, k_random=0).tolist()
    [1]
    """
    if int(k_top) < 0 or int(k_random) < 0:
        raise InvalidInputError(f"k_top and k_random must be >= 0; got {k_top!r}, {k_random!r}")
    order = proxy_order(mean, sd, floor=floor, p_start=p_start)
    top = order[:int(k_top)]
    rest = np.setdiff1d(np.arange(order.size), top)
    extra = np.random.default_rng(rng).choice(rest, size=min(int(k_random), rest.size), replace=False)
    return np.sort(np.r_[top, extra]).astype(np.int64)


def proxy_order(mean, sd, *, floor: float, p_start: float = 1e-2) -> np.ndarray:
    r"""The contacts by the Gaussian proxy's largest share of P anywhere between the depths of ``p_start``
    and ``floor`` (17 depths), largest first.

    Examples
    --------
    >>> proxy_order([1.0, 1.0, 1.0], [0.3, 0.9, 0.5], floor=1e-10).tolist()
    [1, 2, 0]
    """
    m, s = _moments(mean, sd)
    size = _level_log_size(m, s, tail_depth(m, s, p_start), tail_depth(m, s, floor), None, k=17)
    return np.argsort(-size, kind="stable")


def check_levels(levels, floor: float, *, p_start: float = 1e-2, defensive: float = 0.2,
                 eta: float = 0.01, reach: float = 0.0) -> list:
    """The depth levels of :func:`design_tail`, checked: ``[(P_level or None, m), ...]``.

    Raises
    ------
    InvalidInputError
        Levels that are not pairs, a None that is not last (or no None), P
        levels that do not decrease from ``p_start`` to ``floor``, a level
        with fewer than 2 draws, or ``defensive`` / ``eta`` / ``reach`` out of
        range.

    Examples
    --------
    >>> check_levels(((1e-5, 8), (None, 3)), 1e-10)
    [(1e-05, 8), (None, 3)]
    """
    try:
        lv = [(None if p is None else float(p), int(k)) for p, k in levels]
    except (TypeError, ValueError) as e:
        raise InvalidInputError(f"levels must be a sequence of (P_level or None, m); got {levels!r:.80}") from e
    if not lv or lv[-1][0] is not None or any(p is None for p, _ in lv[:-1]):
        raise InvalidInputError(f"levels: only the last level (and it must) reaches the floor (None); got {lv}")
    ps = [p_start] + [p for p, _ in lv[:-1]] + [floor]
    if not (0 < floor < 1 and all(a > b for a, b in zip(ps, ps[1:]))):
        raise InvalidInputError(f"levels: P levels must decrease from p_start to the floor in (0, 1); got {ps}")
    if any(k < 2 for _, k in lv):
        raise InvalidInputError(f"levels: every level needs m >= 2 draws (their spread is the error); got {lv}")
    if not (0.0 < defensive <= 1.0 and 0.0 < eta < 1.0):
        raise InvalidInputError(f"defensive must be in (0, 1] and eta in (0, 1); got {defensive!r}, {eta!r}")
    if not 0.0 <= reach < 1.0 - defensive:
        raise InvalidInputError(f"reach must be in [0, 1 - defensive) = [0, {1.0 - defensive:g}); got {reach!r}")
    return lv


def _level_log_size(m, s, a, b, fm, k: int = 9) -> np.ndarray:
    """ln of each contact's largest proxy share of the average over the depths [a, b] (k points); -inf for a
    contact whose proxy is zero at every one of them."""
    L = np.array([proxy_log_size(m, s, f, fm) for f in np.linspace(a, b, k)])      # (k, n)
    L = L[np.isfinite(L).any(axis=1)]
    if L.size == 0:
        return np.full(m.size, -np.inf)
    top = L.max(axis=1, keepdims=True)
    share = L - top - np.log(np.exp(L - top).sum(axis=1, keepdims=True))
    return share.max(axis=0)


def _mixture(pi, ms, level: int = 0) -> np.ndarray:
    """Draw probabilities of the pooled draws of the levels >= ``level``."""
    ms = np.asarray(ms)[level:]
    return (ms / ms.sum()) @ np.asarray(pi)[level:]


def _bin_levels(e, bounds) -> np.ndarray:
    """Level of each bin: the level whose range of f holds the bin's upper edge."""
    return np.clip(np.searchsorted(bounds, e[1:], side="left") - 1, 0, bounds.size - 2)


def ensemble_tail(edges, design: Mapping, measured: Mapping, *, floor: float = 0.0, census=None,
                  census_rel: float = 0.1, params: Mapping[str, Any] | None = None
                  ) -> tuple[pd.DataFrame, np.ndarray]:
    r"""P(f) over all n contacts from the drawn ones (Hansen-Hurwitz by depth level), with its covariance.

    Parameters
    ----------
    edges : (m + 1,) float
        Common bins of every contact's density.
    design : TailDesign
        From :func:`design_tail` (keys ``n, bounds, m, pi, draws``).
    measured : mapping contact -> (density (m,), cov (m, m))
        Every distinct drawn contact: its density (nan where not measured:
        counted as 0, see the module Notes) and the covariance of its ``ln``
        density.
    floor : float
        Bins where P is below it are dropped.
    census : (P (m,), stderr (m,)), optional
        A direct histogram of all n contacts; where its relative error is at
        most ``census_rel`` it is P.
    census_rel : float
    params : mapping, optional

    Returns
    -------
    table : DataFrame
        ``f, f_lo, f_hi, level, P, P_stderr, lnP, lnP_stderr, P_windowed, P_windowed_stderr,
        between_stderr, P_measured, census, census_stderr, carried, source`` ("direct" or
        "windowed"); one row per kept bin.
    lnP_cov : (k, k) float
        Covariance of ``lnP`` over the rows of the table.

    Examples
    --------
    Two contacts of n = 2, each drawn once per level with certainty-like sizes, measured exactly:

    >>> import numpy as np
    >>> e = np.array([0.0, 1.0, 2.0])
    >>> d = dict(n=2, bounds=np.array([0.0, np.inf]), m=np.array([2]), pi=np.array([[0.5, 0.5]]),
    ...          draws=[np.array([0, 1])])
    >>> z = np.zeros((2, 2))
    >>> t, C = ensemble_tail(e, d, {0: (np.array([0.6, 0.4]), z), 1: (np.array([0.8, 0.2]), z)})
    >>> t["P"].round(3).tolist()
    [0.7, 0.3]
    """
    e = np.asarray(edges, dtype=np.float64)
    nb = e.size - 1
    n, ms, pi = int(design["n"]), np.asarray(design["m"]), np.asarray(design["pi"], dtype=np.float64)
    draws = [np.asarray(d, dtype=np.int64) for d in design["draws"]]
    if len(draws) != ms.size or pi.shape != (ms.size, n) or any(len(d) != k for d, k in zip(draws, ms)):
        raise InvalidInputError(f"design: draws, m and pi disagree (levels {len(draws)}, m {ms.tolist()}, "
                                f"pi {pi.shape}, n = {n})")
    dens, lcov = _measured_arrays(measured, draws, nb)
    lev = _bin_levels(e, np.asarray(design["bounds"], dtype=np.float64))
    mix = np.array([_mixture(pi, ms, l) for l in range(ms.size)])       # (L, n)
    M = np.array([ms[l:].sum() for l in range(ms.size)])
    P = np.zeros(nb)
    C_between = np.zeros((nb, nb))
    coef = {}
    for k, dk in enumerate(draws):
        # the term of a draw of j in a bin of level l <= k: p_j / (M_l n pi_mix^l_j), scaled so that
        # P = sum over levels of the mean of Y
        W = np.where(k >= lev[None, :], 1.0 / (M[lev][None, :] * n * mix[lev][:, dk].T), 0.0)   # (m_k, nb)
        Y = ms[k] * W * np.array([dens[int(j)] for j in dk])
        P += Y.mean(axis=0)
        C_between += np.cov(Y, rowvar=False, ddof=1).reshape(nb, nb) / ms[k]
        for r, j in enumerate(dk):
            coef[int(j)] = coef.get(int(j), 0.0) + W[r]
    C_meas = np.zeros((nb, nb))
    for j, a in coef.items():
        ap = a * dens[j]
        C_meas += ap[:, None] * lcov[j] * ap[None, :]
    P_meas = np.sum([dens[j] for j in coef], axis=0) / n
    return _census_table(e, lev, P, C_between + C_meas, C_between, P_meas, floor, census, census_rel, params)


def _measured_arrays(measured, draws, nb):
    dens, lcov = {}, {}
    for j in np.unique(np.concatenate(draws)):
        if int(j) not in measured:
            raise InvalidInputError(f"contact {int(j)} was drawn but is not among the measured ones")
        d, cv = measured[int(j)]
        d = np.nan_to_num(np.asarray(d, dtype=np.float64), nan=0.0)
        cv = np.nan_to_num(np.asarray(cv, dtype=np.float64), nan=0.0)
        if d.shape != (nb,) or cv.shape != (nb, nb):
            raise InvalidInputError(f"contact {int(j)}: density must have shape ({nb},) and cov ({nb}, {nb}); "
                                    f"got {d.shape}, {cv.shape}")
        dens[int(j)], lcov[int(j)] = d, cv
    return dens, lcov


def _census_table(e, lev, P, C, C_between, P_meas, floor, census, census_rel, params):
    """P from the census where it is precise, the windowed estimate beyond; the tidy table."""
    nb = e.size - 1
    Pw, sew = P.copy(), np.sqrt(np.diag(C))
    src = np.full(nb, "windowed", dtype=object)
    cP = cse = np.full(nb, np.nan)
    if census is not None:
        cP, cse = (np.asarray(v, dtype=np.float64) for v in census)
        if cP.shape != (nb,) or cse.shape != (nb,):
            raise InvalidInputError(f"census must be two arrays of shape ({nb},); got {cP.shape}, {cse.shape}")
        with np.errstate(divide="ignore", invalid="ignore"):
            # a bin of one or two counts can have a zero batch-means error: never trusted
            use = (cP > 0) & np.isfinite(cse) & (cse > 0) & (cse / cP <= census_rel)
        P = np.where(use, cP, P)
        C = C.copy()
        C[use, :] = 0.0
        C[:, use] = 0.0
        C[use, use] = cse[use] ** 2
        src[use] = "direct"
    keep = np.flatnonzero((P > 0) & (P >= floor))
    se = np.sqrt(np.diag(C))
    with np.errstate(divide="ignore", invalid="ignore"):
        lnC = C / np.outer(P, P)
        carried = np.where(cP > 0, P_meas / cP, np.nan)
        rel = se / P
    table = pd.DataFrame({
        "f": 0.5 * (e[:-1] + e[1:])[keep], "f_lo": e[:-1][keep], "f_hi": e[1:][keep], "level": lev[keep],
        "P": P[keep], "P_stderr": se[keep], "lnP": np.log(P[keep]), "lnP_stderr": rel[keep],
        "P_windowed": Pw[keep], "P_windowed_stderr": sew[keep],
        "between_stderr": np.sqrt(np.clip(np.diag(C_between), 0, None))[keep], "P_measured": P_meas[keep],
        "census": cP[keep], "census_stderr": cse[keep], "carried": carried[keep], "source": src[keep]})
    return add_params(table, params), lnC[np.ix_(keep, keep)]


def overlap_check(table: pd.DataFrame, *, census_rel: float = 0.3, min_rel: float = 0.0,
                  f_from: float = -np.inf) -> dict:
    r"""The windowed P(f) against the census where both exist: z-scores and chi2.

    Parameters
    ----------
    table : DataFrame
        From :func:`ensemble_tail` (columns ``f, P_windowed, P_windowed_stderr, census, census_stderr``).
    census_rel : float
        Bins whose census has a relative error at most this (and > 0).
    min_rel : float
        And whose windowed estimate has a relative error above this (0: all).
    f_from : float
        And ``f >= f_from`` (e.g. where the design's first level starts: in the
        bulk the draws' sizes are not matched to the contacts' shares, the
        census stands alone there).

    Returns
    -------
    dict
        ``bins, chi2, max_abs_z, mean_z, f_min, f_max`` (bins = 0: nan elsewhere).  The
        census and the windowed estimate come from independent samples; the bins'
        correlations are ignored (the chi2 is per bin).

    Examples
    --------
    >>> import pandas as pd
    >>> t = pd.DataFrame(dict(f=[1.0, 2.0], P_windowed=[1.1, 0.5], P_windowed_stderr=[0.1, 0.1],
    ...                       census=[1.0, 0.5], census_stderr=[0.0001, 0.1]))
    >>> overlap_check(t, census_rel=0.3)["bins"]
    2
    """
    c, cs = table["census"].to_numpy(float), table["census_stderr"].to_numpy(float)
    w, ws = table["P_windowed"].to_numpy(float), table["P_windowed_stderr"].to_numpy(float)
    with np.errstate(divide="ignore", invalid="ignore"):
        ok = ((c > 0) & (cs > 0) & (cs / c <= census_rel) & (w > 0) & np.isfinite(ws) & (ws / w > min_rel)
              & (table["f"].to_numpy(float) >= f_from))
        z = (w - c) / np.hypot(ws, cs)
    if not ok.any():
        return dict(bins=0, chi2=np.nan, max_abs_z=np.nan, mean_z=np.nan, f_min=np.nan, f_max=np.nan)
    f = table["f"].to_numpy(float)[ok]
    return dict(bins=int(ok.sum()), chi2=float(np.sum(z[ok] ** 2)), max_abs_z=float(np.max(np.abs(z[ok]))),
                mean_z=float(np.mean(z[ok])), f_min=float(f.min()), f_max=float(f.max()))


#: the functional forms of :func:`fit_tail`
TAIL_FORMS = ("stretched", "shifted_gaussian")


def fit_tail(f, lnP, cov, *, f_fit: float = 2.0, floor: float = 0.0, a0: float = 2.0, p_max: float = np.inf,
             form: str = "stretched", params: Mapping[str, Any] | None = None) -> pd.DataFrame:
    r"""Fit ``ln P = k - c f^a`` (or ``ln P = k - c (f - f_0)^2``) over the tail by generalised least squares.

    Parameters
    ----------
    f, lnP : (m,) float
    cov : (m, m) or (m,) float
        Covariance of ``lnP`` (a vector: the standard errors, independent bins).
    f_fit : float
        The tail: bins with ``f >= f_fit`` (and ``lnP >= ln floor``).
    floor : float
    a0 : float
        Start of the exponent (stretched form).
    p_max : float
        And only bins with ``P <= p_max`` (e.g. the deep tail beyond a direct
        histogram, whose small errors would otherwise dominate the fit).
    form : {"stretched", "shifted_gaussian"}
        ``k - c f^a`` (three parameters, nonlinear) or ``k - c (f - f_0)^2``
        (three parameters, a quadratic in f: linear GLS, then the delta
        method for ``c, f_0, k``).
    params : mapping, optional

    Returns
    -------
    DataFrame
        One row: ``form, a, a_stderr, a_stderr_scaled, c, c_stderr, k, k_stderr, f0, f0_stderr, chi2, dof,
        f_min, f_max, lnP_min, n_points``; the stretched form has ``f0 = 0`` (stderr nan), the shifted
        Gaussian ``a = 2`` (stderr nan).  Errors from the inverse GLS normal matrix; ``a_stderr_scaled`` and
        ``f0_stderr`` also come scaled by ``sqrt(max(1, chi2/dof))`` (``*_scaled``), a chi2/dof far above
        1 says the form does not describe the range.

    Raises
    ------
    FitError
        Fewer than 4 bins in the range, or the fit fails.

    Examples
    --------
    >>> import numpy as np
    >>> f = np.linspace(2, 8, 25)
    >>> r = fit_tail(f, 1.0 - 0.5 * f ** 2.0, np.full(25, 0.1))
    >>> round(float(r["a"].iloc[0]), 6), round(float(r["c"].iloc[0]), 6)
    (2.0, 0.5)
    >>> r = fit_tail(f, 1.0 - 0.5 * (f - 1.5) ** 2, np.full(25, 0.1), form="shifted_gaussian")
    >>> round(float(r["f0"].iloc[0]), 6), round(float(r["c"].iloc[0]), 6), round(float(r["k"].iloc[0]), 6)
    (1.5, 0.5, 1.0)
    """
    if form not in TAIL_FORMS:
        raise InvalidInputError(f"form must be one of {TAIL_FORMS}; got {form!r}")
    fs, ys, L = _tail_rows(f, lnP, cov, f_fit, floor, p_max)
    fit = _fit_stretched(fs, ys, L, a0) if form == "stretched" else _fit_shifted(fs, ys, L)
    dof = fs.size - 3
    scale = np.sqrt(max(1.0, fit["chi2"] / dof)) if dof > 0 else np.nan
    row = dict(form=form, **fit, dof=dof, f_min=fs.min(), f_max=fs.max(), lnP_min=ys.min(), n_points=int(fs.size))
    row.update(a_stderr_scaled=row["a_stderr"] * scale, f0_stderr_scaled=row["f0_stderr"] * scale)
    return add_params(pd.DataFrame([row]), params)


def _tail_rows(f, lnP, cov, f_fit, floor, p_max):
    """The bins of the fit range and the Cholesky factor of their covariance of ln P."""
    f = np.asarray(f, dtype=np.float64)
    y = np.asarray(lnP, dtype=np.float64)
    C = np.asarray(cov, dtype=np.float64)
    C = np.diag(C ** 2) if C.ndim == 1 else C
    sel = np.flatnonzero((f >= f_fit) & np.isfinite(y) & (y >= (np.log(floor) if floor > 0 else -np.inf))
                         & (y <= np.log(p_max)) & np.isfinite(np.diag(C)))
    if sel.size < 4:
        raise FitError(f"fit_tail: {sel.size} bins with f >= {f_fit:g} and P <= {p_max:g} (need >= 4)")
    return f[sel], y[sel], _cholesky(C[np.ix_(sel, sel)], "fit_tail")


def _cholesky(C, who: str):
    try:
        return np.linalg.cholesky(C + 1e-12 * np.diag(np.diag(C)))
    except np.linalg.LinAlgError as e:
        raise FitError(f"{who}: the covariance of ln P is not positive definite") from e


def _fit_stretched(fs, ys, L, a0) -> dict:
    """``k - c f^a`` by Levenberg-Marquardt on the whitened residuals."""
    from scipy.optimize import least_squares

    def resid(p):
        k, lc, a = p
        return np.linalg.solve(L, ys - (k - np.exp(lc) * fs ** a))

    slope = np.polyfit(fs ** a0, ys, 1)
    sol = least_squares(resid, [slope[1], np.log(max(-slope[0], 1e-6)), a0], method="lm")
    if not sol.success:
        raise FitError(f"fit_tail: least squares failed ({sol.message})")
    k, lc, a = sol.x
    c = np.exp(lc)
    Jm = np.column_stack([np.ones_like(fs), -fs ** a, -c * fs ** a * np.log(fs)])   # d model / d (k, c, a)
    Jw = np.linalg.solve(L, Jm)
    se = np.sqrt(np.diag(np.linalg.inv(Jw.T @ Jw)))
    return dict(a=a, a_stderr=se[2], c=c, c_stderr=se[1], k=k, k_stderr=se[0], f0=0.0, f0_stderr=np.nan,
                chi2=float(sol.fun @ sol.fun))


def _fit_shifted(fs, ys, L) -> dict:
    """``k - c (f - f_0)^2 = A + B f + C f^2`` by linear GLS; ``c = -C``, ``f_0 = -B / 2C``, ``k = A - B^2 / 4C``."""
    beta, V, chi2 = _gls(np.column_stack([np.ones_like(fs), fs, fs ** 2]), ys, L)
    A, B, Cq = beta
    c, f0, k = -Cq, -B / (2 * Cq), A - B ** 2 / (4 * Cq)
    J = np.array([[0.0, 0.0, -1.0],                                    # d (c, f0, k) / d (A, B, C)
                  [0.0, -1.0 / (2 * Cq), B / (2 * Cq ** 2)],
                  [1.0, -B / (2 * Cq), B ** 2 / (4 * Cq ** 2)]])
    se = np.sqrt(np.diag(J @ V @ J.T))
    return dict(a=2.0, a_stderr=np.nan, c=c, c_stderr=se[0], k=k, k_stderr=se[2], f0=f0, f0_stderr=se[1],
                chi2=chi2)


def _gls(X, y, L):
    """Generalised least squares with ``cov = L L^T``: coefficients, their covariance, chi2."""
    Xw, yw = np.linalg.solve(L, X), np.linalg.solve(L, y)
    V = np.linalg.inv(Xw.T @ Xw)
    beta = V @ Xw.T @ yw
    r = yw - Xw @ beta
    return beta, V, float(r @ r)


def local_exponent(f, lnP, cov, *, window: int = 7, f_from: float = 2.0, floor: float = 0.0,
                   params: Mapping[str, Any] | None = None) -> pd.DataFrame:
    r"""The local exponent ``a(f) = d ln(-ln P) / d ln f`` and slope ``c_2(f) = -d ln P / d f^2``, with errors.

    Parameters
    ----------
    f, lnP : (m,) float
        Bin centres and ``ln P`` (e.g. the table of :func:`ensemble_tail`).
    cov : (m, m) or (m,) float
        Covariance of ``lnP`` (a vector: standard errors, independent bins).
    window : int >= 3
        Consecutive kept bins of each local straight-line fit (sliding by one bin).
    f_from : float
        Only bins with ``f >= f_from``, ``P < 1`` and ``P >= floor``.
    floor : float
    params : mapping, optional

    Returns
    -------
    DataFrame
        One row per window: ``f`` (geometric mean of its bins' f), ``f_lo, f_hi``, ``lnP`` (mean over the
        window), ``log10P``, ``a, a_stderr, a_chi2`` (GLS slope of ``ln(-ln P)`` on ``ln f``), ``c2, c2_stderr,
        c2_chi2`` (minus the GLS slope of ``ln P`` on ``f^2``), ``g, g_stderr`` (GLS slope of ``ln P`` on ``ln
        f``), ``a_free, a_free_stderr`` (``d ln(-g) / d ln f`` between the windows ``h = ceil(window / 2)`` rows
        before and after, which share no bin; nan within ``h`` rows of the ends), ``dof`` (window - 2),
        ``n_points``.

    Raises
    ------
    InvalidInputError
        ``window`` below 3 or bad shapes.
    FitError
        Fewer bins than one window in the range, or a covariance that is not positive definite.

    Notes
    -----
    The errors propagate the full covariance ``C`` of ``ln P`` over each window:
    ``y = ln(-ln P)`` has ``dy = d ln P / ln P``, so ``cov(y) = D C D`` with ``D =
    diag(1 / ln P)``; each slope's variance is the GLS one, ``(X^T cov^-1 X)^-1``.  Neighbouring
    windows share bins, so their slopes are correlated.  For ``ln P = k - c f^a`` exactly,
    ``a(f) = a (1 - k / ln P)``: the local exponent tends to ``a`` as ``ln P -> -inf`` and is
    biased by the normalisation ``k`` at moderate depths (read it against ``-log10 P``); ``c_2`` is
    constant for a Gaussian tail of any shift only far beyond the shift (``c_2(f) = c (1 - f_0 / f)``
    for ``k - c (f - f_0)^2``), and grows like ``f^(a - 2)`` for ``a > 2``.  The normalisation drops out of
    ``g = d ln P / d ln f = -a c f^a``: ``a_free = d ln(-g) / d ln f`` equals ``a`` at every depth, at the
    price of a second difference (larger errors; the two windows' errors are combined as independent).

    Examples
    --------
    >>> import numpy as np
    >>> f = np.linspace(2, 8, 30)
    >>> t = local_exponent(f, -0.4 * f ** 2.5, np.full(30, 0.05), window=5)
    >>> bool(np.allclose(t["a"], 2.5)), bool(np.all(np.diff(t["c2"]) > 0))
    (True, True)
    >>> t = local_exponent(f, 3.0 - 0.4 * f ** 2.5, np.full(30, 0.05), window=5)     # k = 3: a(f) biased
    >>> bool(np.allclose(t["a_free"].dropna(), 2.5, atol=0.01)), bool(np.all(t["a"] > 2.6))
    (True, True)
    """
    window = int(window)
    if window < 3:
        raise InvalidInputError(f"window must be >= 3 bins; got {window}")
    f = np.asarray(f, dtype=np.float64)
    y = np.asarray(lnP, dtype=np.float64)
    C = np.asarray(cov, dtype=np.float64)
    C = np.diag(C ** 2) if C.ndim == 1 else C
    if f.ndim != 1 or y.shape != f.shape or C.shape != (f.size, f.size):
        raise InvalidInputError(f"f, lnP must be (m,) and cov (m, m) or (m,); got {f.shape}, {y.shape}, {C.shape}")
    lf = np.log(floor) if floor > 0 else -np.inf
    sel = np.flatnonzero((f >= f_from) & np.isfinite(y) & (y < 0) & (y >= lf) & np.isfinite(np.diag(C)))
    if sel.size < window:
        raise FitError(f"local_exponent: {sel.size} bins with f >= {f_from:g} (need one window of {window})")
    rows = [_local_row(f[w], y[w], C[np.ix_(w, w)]) for w in (sel[i:i + window] for i in range(sel.size - window + 1))]
    return add_params(_free_exponent(pd.DataFrame(rows), (window + 1) // 2), params)


def _free_exponent(t: pd.DataFrame, h: int) -> pd.DataFrame:
    """``a_free`` at row i from the log slopes ``g`` of the windows ``i - h`` and ``i + h`` (no bin shared)."""
    lg = np.log(-t["g"].to_numpy())
    se = t["g_stderr"].to_numpy() / np.abs(t["g"].to_numpy())
    lf = np.log(t["f"].to_numpy())
    a, e = np.full(len(t), np.nan), np.full(len(t), np.nan)
    if len(t) > 2 * h:
        d = lf[2 * h:] - lf[:-2 * h]
        a[h:-h] = (lg[2 * h:] - lg[:-2 * h]) / d
        e[h:-h] = np.hypot(se[2 * h:], se[:-2 * h]) / d
    return t.assign(a_free=a, a_free_stderr=e)


def _local_row(f, y, C) -> dict:
    """The two local slopes over one window of bins."""
    X1 = np.column_stack([np.ones_like(f), np.log(f)])
    D = np.diag(1.0 / y)
    b1, V1, chi1 = _gls(X1, np.log(-y), _cholesky(D @ C @ D, "local_exponent"))
    L = _cholesky(C, "local_exponent")
    b2, V2, chi2 = _gls(np.column_stack([np.ones_like(f), f ** 2]), y, L)
    b3, V3, _ = _gls(X1, y, L)
    return dict(f=float(np.exp(np.mean(np.log(f)))), f_lo=float(f.min()), f_hi=float(f.max()),
                lnP=float(y.mean()), log10P=float(y.mean() / np.log(10)), a=b1[1], a_stderr=np.sqrt(V1[1, 1]),
                a_chi2=chi1, c2=-b2[1], c2_stderr=np.sqrt(V2[1, 1]), c2_chi2=chi2, g=b3[1], g_stderr=np.sqrt(V3[1, 1]),
                dof=f.size - 2, n_points=int(f.size))
