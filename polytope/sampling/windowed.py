r"""Marginal density of a linear functional of a uniform point of a polytope, by windows.

For ``P = {x : A x = b, x >= 0}`` and a functional ``t = c . x`` the density
``p(t)`` of ``t`` under the uniform distribution on P falls by many decades
towards the end of its range, where a direct sample has no points.  Windowed
(umbrella) sampling restricts the sampler to slabs ``W_k = P ∩ {lo_k <= c . x
<= hi_k}``, each again a polytope in standard form, samples each uniformly
with :func:`polytope.sampling.sample`, and stitches the slabs by their
overlaps into ``p(t)`` down to a requested floor (1e-30 and below), with
propagated errors.

:func:`window_polytope` builds one slab; :func:`windowed_marginal` places,
samples and stitches them and returns a :class:`WindowedMarginal`.  Nothing
here knows what the coordinates mean.

Notes
-----
Window 0 of :func:`windowed_marginal` is a direct sample of P; window
``k + 1`` is the slab ``[lo_{k+1}, hi_{k+1}]`` with ``lo_{k+1}`` the
``1 - overlap`` quantile of window k's draws and ``hi_{k+1}`` from the local
decay length (:func:`next_window`), started from window k's kept samples
inside it.  Each slab is a polytope
(:func:`window_polytope`) sampled uniformly by :func:`sample` with the
slack ``u = c . x - lo`` traced, so every window's fractions come with
an MCSE from the ESS of their indicators [3]_.  To first order, the
sampling error of the fraction above a quantile of the same draws moves
into the quantile's position and has the variance ``q(1 - q)/ESS`` that
the MCSE of the indicator estimates.

The windows are stitched by their overlaps, ``Z_{k+1}/Z_k = U_k /
L_{k+1}`` (:func:`stitch_windows`) [1]_ [2]_; the log-density's error
grows like the square root of the number of windows, about
``sqrt(K (1 - q) / (q ESS))`` after K windows of ``ESS`` each.  The
gain per window is ``ln(1/q)`` of ``ln p``.

``p`` is log-concave [4]_, so beyond the last window it stays below its
value there: bins above the last window's draws are nan, never zero.

References
----------
.. [1] Torrie & Valleau, "Nonphysical sampling distributions in Monte Carlo
   free-energy estimation: umbrella sampling", J. Comput. Phys. 23, 187
   (1977), doi:10.1016/0021-9991(77)90121-8.
.. [2] van Eerd, Ellenbroek, van Hecke, Snoeijer & Vlugt, "Tail of the contact
   force distribution in static granular materials", Phys. Rev. E 75, 060302
   (2007), doi:10.1103/PhysRevE.75.060302.
.. [3] Vehtari, Gelman, Simpson, Carpenter & Buerkner, "Rank-normalization,
   folding, and localization: an improved R-hat", Bayesian Anal. 16, 667
   (2021), doi:10.1214/20-BA1221 (ESS and MCSE of the overlap fractions).
.. [4] Prekopa, "On logarithmic concave measures and functions", Acta Sci.
   Math. 34, 335 (1973) (the marginal of a uniform point of a convex body is
   log-concave).
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np
import scipy.sparse as sp

from polytope.validation import check_array, check_scalar, readonly
from polytope.errors import ConvergenceWarning, InvalidPolytopeError, SamplingError

from . import diagnostics as dg
from .driver import sample
from .options import check_rng, validate_options
from .kernels import KERNELS
from .observables import LabelMean

__all__ = ["window_polytope", "windowed_marginal", "WindowedMarginal", "next_window", "decay_length",
           "stitch_windows", "bin_windows", "log_density_cov"]

#: name of the observable that traces ``u = c . x - lo`` in every window
_TRACE = "window_t"
#: kept samples per chain of a window: the next window's start points are drawn from them
_KEEP = 64


# --------------------------------------------------------------------------
# one window
# --------------------------------------------------------------------------
def _check_functional(P, c) -> np.ndarray:
    v = check_array("c", c, shape=(P.n,), copy=True, error=InvalidPolytopeError)
    if not np.any(v):
        raise InvalidPolytopeError("c must not be zero: the functional c . x would be constant")
    return v


def window_polytope(P, c, lo: float, hi: float | None = None):
    r"""The slab ``{x in P : lo <= c . x <= hi}`` as a polytope in standard form.

    Parameters
    ----------
    P : Polytope
        ``{x in R^n : A x = b, x >= 0}``.
    c : (n,) float
        The functional (finite, not zero).
    lo : float
    hi : float, optional
        None: no upper bound (one slack column only).

    Returns
    -------
    Polytope
        In ``R^(n+2)`` (``R^(n+1)`` without ``hi``): columns ``(x, u, v)``
        with ``c . x - u = lo`` and ``c . x + v = hi``, so ``u = c . x - lo``
        and ``v = hi - c . x`` are non-negative slacks.  The map ``x -> (x,
        u, v)`` is affine and injective, so a uniform point of the slab
        polytope is a uniform point of the slab.

    Raises
    ------
    InvalidPolytopeError
        Bad ``c``, non-finite bounds, or ``hi <= lo``.

    Examples
    --------
    The triangle ``{x1 + x2 + x3 = 1}`` cut to ``x1 in [0.2, 0.5]``:

    >>> import numpy as np
    >>> from polytope import Polytope
    >>> from polytope.sampling.windowed import window_polytope
    >>> W = window_polytope(Polytope(np.ones((1, 3)), [1.0]), [1.0, 0, 0], 0.2, 0.5)
    >>> W.n, W.dim, round(W.maximize([1.0, 0, 0, 0, 0]).fun, 9)
    (5, 2, 0.5)
    """
    from polytope import Polytope

    cv = _check_functional(P, c)
    lo = check_scalar("lo", lo, error=InvalidPolytopeError)
    hi = check_scalar("hi", hi, allow_none=True, error=InvalidPolytopeError)
    if hi is not None and hi <= lo:
        raise InvalidPolytopeError(f"hi must exceed lo; got lo={lo!r}, hi={hi!r}")
    m, k = P.m, 1 if hi is None else 2
    crow = sp.csr_array(cv[None, :])
    rows = [sp.hstack([P.A, sp.csr_array((m, k))]),
            sp.hstack([crow, sp.csr_array(np.array([[-1.0] + [0.0] * (k - 1)]))])]
    rhs = [P.b, [lo]]
    if hi is not None:
        rows.append(sp.hstack([crow, sp.csr_array(np.array([[0.0, 1.0]]))]))
        rhs.append([hi])
    return Polytope(sp.vstack(rows, format="csr"), np.concatenate(rhs), tol=P.tol, hull_route=P.hull_route)


@dataclass(frozen=True, eq=False)
class _Window:
    """One sampled window: its bounds, the draws of t per chain, kept points, diagnostics."""

    lo: float
    hi: float
    t: np.ndarray          # (chains, draws)
    kept: np.ndarray       # (chains * k, n): the x part of kept samples
    kept_t: np.ndarray     # (chains * k,)
    diag: dict


def _sample_window(P, c, lo, hi, starts, settings, rng) -> _Window:
    """Sample the slab ``[lo, hi]`` (``hi = None``: the whole polytope above lo)."""
    W = window_polytope(P, c, lo, hi)
    n = P.n
    lab = np.zeros(W.n, np.int64)
    lab[n] = 1
    t0, c0 = time.perf_counter(), time.process_time()
    method = validate_options(W, settings["method"]).method
    thin = KERNELS[method].default_thin(SimpleNamespace(D=W.dim))
    b = settings["burn_in"] if starts is None else settings["window_burn_in"]
    burn = None if b is None else b * thin
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ConvergenceWarning)
        res = sample(W, method, chains=settings["chains"], n_steps=settings["n_samples"] * thin, thin=thin,
                     burn_in=burn, observables=(LabelMean(lab, name=_TRACE, n_labels=2),),
                     state=starts, max_keep=_KEEP, rng=rng, options=settings["options"],
                     rounding=None)   # a window is a slab on purpose: its walk is measured unrounded
    for w in caught:   # anything but the convergence verdict (recorded below) goes on to the caller
        if not issubclass(w.category, ConvergenceWarning):
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    t = lo + np.asarray(res.traces[_TRACE][:, :, 1], dtype=np.float64)
    S = np.asarray(res.samples).reshape(-1, W.n)
    diag = dict(dim=int(res.dim), n_samples=int(res.n_samples), draws=int(t.shape[1]),
                ess=float(res.ess), rhat=float(res.rhat), rhat_t=float(dg.rhat(t)),
                ess_t=float(dg.ess_bulk(t)), converged=bool(res.converged),
                wall=time.perf_counter() - t0, cpu=time.process_time() - c0)
    return _Window(float(lo), float(np.inf if hi is None else hi), t, S[:, :n], S[:, n] + lo, diag)


def _direct_window(res, cv, t_min) -> _Window:
    """Window 0 from a given uniform sample of P (a ``SampleResult`` with kept samples)."""
    S = getattr(res, "samples", None)
    if S is None or np.ndim(S) != 3 or np.shape(S)[2] != cv.size or np.shape(S)[1] < 8:
        raise SamplingError("windowed_marginal: direct must be a SampleResult of P with kept samples "
                            f"(max_keep >= 8 or keep_samples=True) of length n = {cv.size}")
    S = np.asarray(S, dtype=np.float64)
    t = S @ cv
    flat = S.reshape(-1, cv.size)
    diag = dict(dim=int(res.dim), n_samples=int(res.n_samples), draws=int(t.shape[1]), ess=float(res.ess),
                rhat=float(res.rhat), rhat_t=float(dg.rhat(t)), ess_t=float(dg.ess_bulk(t)),
                converged=bool(res.converged), wall=0.0, cpu=0.0)
    return _Window(float(t_min), np.inf, t, flat, flat @ cv, diag)


def _fraction(t: np.ndarray, a: float, b: float) -> tuple[float, float]:
    """Fraction of the draws ``t (chains, d)`` in ``[a, b]`` and its MCSE (ESS of the indicator)."""
    ind = ((t >= a) & (t <= b)).astype(np.float64)
    f = float(ind.mean())
    if f in (0.0, 1.0):
        return f, 0.0
    return f, float(dg.mcse_mean(ind))


def _starts(win: _Window, lo: float, hi: float, chains: int, rng) -> np.ndarray | None:
    """Start points of the next window ``[lo, hi]`` from this window's kept samples inside it."""
    ok = np.flatnonzero((win.kept_t >= lo) & (win.kept_t <= hi))
    if ok.size == 0:
        return None
    pick = rng.choice(ok, size=chains, replace=ok.size < chains)
    t = win.kept_t[pick]
    return np.column_stack([win.kept[pick], t - lo, hi - t])


# --------------------------------------------------------------------------
# placement and stitching: pure functions of the draws
# --------------------------------------------------------------------------
def decay_length(t: np.ndarray, lo: float, hi: float) -> float:
    r"""Decay length ``1/lambda`` of ``p(t) ~ exp(-lambda t)`` fitted to draws in ``[lo, hi]``.

    Maximum likelihood of the exponential truncated to the window: the mean
    of ``(t - lo) / (hi - lo)`` equals ``1/x - 1/(e^x - 1)``, ``x = lambda
    (hi - lo)``.  inf when the draws do not decrease across the window (mean
    at or above the middle).

    Examples
    --------
    >>> import numpy as np
    >>> u = np.random.default_rng(0).exponential(0.5, 200_000)
    >>> round(decay_length(u[u < 2.0], 0.0, 2.0), 2)
    0.5
    """
    from scipy.optimize import brentq

    w = float(hi - lo)
    m = float(np.mean((np.asarray(t, dtype=np.float64) - lo) / w))
    if not 0.0 < m < 0.5 - 1e-9:
        return np.inf if m >= 0.5 - 1e-9 else 0.0
    g = (lambda x: 1.0 / x - np.exp(-x) / -np.expm1(-x) - m)
    return w / brentq(g, 1e-9, 1e4) if g(1e4) < 0 else w / 1e4


def next_window(t: np.ndarray, lo: float, hi: float, t_max: float, *, overlap: float,
                growth: float = 1.25) -> tuple[float, float, float]:
    r"""Where the window after ``[lo, hi]`` goes, from that window's draws.

    Parameters
    ----------
    t : (chains, d) float
        Draws of ``c . x`` in the window ``[lo, hi]`` (``hi = inf`` for the
        direct sample of the whole polytope).
    lo, hi : float
    t_max : float
        Upper end of the range of ``c . x`` over P.
    overlap : float
        Target fraction of this window's draws that fall in the next one.
    growth : float
        The next window extends at least ``growth (hi - lo_next)`` above its
        lower edge.

    Returns
    -------
    lo_next : float
        The ``1 - overlap`` quantile of ``t``.
    hi_next : float
        ``lo_next + max(growth (hi - lo_next), min(3 ln(1/overlap) ell, 2 (hi -
        lo)))``, at most ``t_max``; ``ell`` is the local decay length of ``p(t)``: the mean
        excess ``E[t - lo_next | t >= lo_next]`` for the direct sample, the
        truncated-exponential fit over the window (:func:`decay_length`)
        otherwise; a window whose draws barely decrease is followed by one
        twice as wide.
    density_next : float
        Density of ``t`` within this window at ``lo_next`` (the fraction in
        ``[lo_next, lo_next + d]`` over ``d``, ``d`` the smaller of ``ell`` and
        ``hi - lo_next``), which the stopping rule compares with the floor.

    Notes
    -----
    For a locally exponential ``p(t) ~ exp(-t / ell)`` the next window's own
    ``1 - overlap`` quantile lies ``ln(1/overlap) ell`` above its lower edge,
    a third of the way up: the window reaches far enough for the next step
    while most of its draws stay where the density is measured.

    Examples
    --------
    >>> import numpy as np
    >>> u = np.random.default_rng(0).exponential(1.0, 100_000)
    >>> lo, hi, _ = next_window(u[None, u < 4.0], 0.0, 4.0, 50.0, overlap=0.1)
    >>> round(lo, 1), round(hi, 1)
    (2.1, 9.0)
    """
    overlap = check_scalar("overlap", overlap, lo=0.0, hi=1.0, lo_open=True, hi_open=True,
                           error=SamplingError)
    flat = np.asarray(t, dtype=np.float64).ravel()
    a = float(np.quantile(flat, 1.0 - overlap))
    if np.isfinite(hi):
        ell = decay_length(flat, lo, hi)
        w = max(min(3.0 * np.log(1.0 / overlap) * ell, 2.0 * (hi - lo)), growth * (hi - a))
        d = min(ell, hi - a)
    else:
        above = flat[flat >= a]
        ell = float(np.mean(above - a)) if above.size else 0.0
        w = d = 3.0 * np.log(1.0 / overlap) * ell
        d = ell
    b = float(min(a + w, float(t_max)))
    dens = float(np.mean((flat >= a) & (flat <= a + d)) / d) if d > 0 else 0.0
    return a, b, dens


def stitch_windows(fracs_up, fracs_up_se, fracs_low, fracs_low_se) -> tuple[np.ndarray, np.ndarray]:
    r"""Log-masses of the windows relative to the whole polytope, and their errors.

    Parameters
    ----------
    fracs_up, fracs_up_se : (K - 1,) float
        ``U_k``: fraction of window k's draws in the overlap ``O_k = W_k ∩
        W_{k+1}``, and its standard error.
    fracs_low, fracs_low_se : (K - 1,) float
        ``L_{k+1}``: fraction of window k+1's draws in ``O_k``, and its error.

    Returns
    -------
    log_Z : (K,) float
        ``ln Z_k``, ``Z_k`` the mass of ``W_k`` under the uniform distribution
        of P; window 0 is P itself (``ln Z_0 = 0``).
    log_Z_stderr : (K,) float

    Notes
    -----
    ``Z_{k+1} / Z_k = U_k / L_{k+1}``: both fractions measure the mass of
    ``O_k``, in units of ``Z_k`` and of ``Z_{k+1}``.  The windows are
    independent runs, so the variances of the log-ratios add,
    ``v_k = (se(U_k)/U_k)^2 + (se(L_{k+1})/L_{k+1})^2`` and ``Var ln Z_K =
    sum_k v_k``: the error of the log-density grows like the square root of
    the number of windows, and ``cov(ln Z_k, ln Z_l) = Var ln Z_min(k, l)``.
    Each log-ratio carries the second-order bias of a logarithm of a noisy
    fraction, ``E ln X^ = ln X - Var X^ / (2 X^2)``; for ``U_k``, measured
    above a quantile of the same draws, the sign is reversed (the fraction
    is ``q`` by construction and the true mass above the quantile scatters
    about it): both are removed, the step is ``ln U_k - ln L_{k+1} - v_k/2``.
    Left in, they add ``K (1 - q)/(2 q ESS)`` to ``ln Z_K``, half a standard
    error.

    Examples
    --------
    >>> lz, se = stitch_windows([0.1, 0.1], [0.01, 0.01], [1.0, 0.5], [0.0, 0.05])
    >>> lz.round(4), se.round(4)
    (array([ 0.    , -2.3076, -3.927 ]), array([0.    , 0.1   , 0.1732]))
    """
    U, Us, L, Ls = (np.asarray(v, dtype=np.float64) for v in (fracs_up, fracs_up_se, fracs_low, fracs_low_se))
    with np.errstate(divide="ignore", invalid="ignore"):
        var = (Us / U) ** 2 + (Ls / L) ** 2
        step = np.log(U) - np.log(L) - 0.5 * var
    return np.r_[0.0, np.cumsum(step)], np.sqrt(np.r_[0.0, np.cumsum(var)])


def bin_windows(windows, log_Z, log_Z_stderr, edges) -> dict:
    r"""Density of ``t`` on the bins ``edges``, each bin from the window that measures it best.

    Parameters
    ----------
    windows : sequence of objects with ``lo``, ``hi`` and draws ``t (chains, d)``
    log_Z, log_Z_stderr : (K,) float
        From :func:`stitch_windows`.
    edges : (m + 1,) float, increasing

    Returns
    -------
    dict
        ``density (m,)``, ``log_density (m,)``, ``log_density_stderr (m,)``,
        ``window (m,) int`` (-1: no window holds the bin or it has no draws;
        density nan), ``bin_stderr (m,)`` (the bin's own relative error, the
        part not shared with other bins).

    Notes
    -----
    A bin is measured by a window that contains it entirely; among those,
    the one with the most draws in it.  ``ln p = ln Z_k + ln(n_bin / (n_k
    width)) + r^2/2`` with ``r`` the relative error of the bin's fraction
    (MCSE of its indicator; the last term removes the bias of the
    logarithm, as in :func:`stitch_windows`); its error is ``r`` and the
    stitching error of ``ln Z_k`` in quadrature.
    """
    e = np.asarray(edges, dtype=np.float64)
    m = e.size - 1
    best = np.full(m, -1)
    frac = np.zeros(m)
    for k, w in enumerate(windows):
        inside = (e[:-1] >= w.lo - 1e-12 * max(1.0, abs(w.lo))) & (e[1:] <= w.hi + 1e-12 * max(1.0, abs(w.hi)))
        counts = np.histogram(np.asarray(w.t).ravel(), bins=e)[0] / np.asarray(w.t).size
        better = inside & (counts > frac)
        best[better], frac[better] = k, counts[better]
    dens = np.full(m, np.nan)
    rel = np.full(m, np.nan)
    for i in np.flatnonzero(best >= 0):
        f, se = _fraction(windows[best[i]].t, e[i], e[i + 1])
        rel[i] = se / f
        # ln of the bin's fraction, corrected for the second-order bias of a logarithm
        dens[i] = np.exp(log_Z[best[i]] + 0.5 * rel[i] ** 2) * f / (e[i + 1] - e[i])
    sz = np.where(best >= 0, np.asarray(log_Z_stderr)[np.maximum(best, 0)], np.nan)
    with np.errstate(divide="ignore"):
        logd = np.log(dens)
    return dict(density=dens, log_density=logd, log_density_stderr=np.sqrt(rel ** 2 + sz ** 2),
                window=best, bin_stderr=rel)


# --------------------------------------------------------------------------
# the result
# --------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class WindowedMarginal:
    r"""The density of ``t = c . x`` under the uniform distribution of P, by windows.

    Attributes
    ----------
    edges : (m + 1,) float
        Bins of ``t``.
    density : (m,) float
        ``p(t)`` per bin (per unit of t; nan where no window holds the bin).
    log_density, log_density_stderr : (m,) float
        ``ln p`` and its standard error (stitching and bin errors in quadrature).
    window : (m,) int
        The window that measured each bin (0: the direct sample of P).
    bin_stderr : (m,) float
        The bin's own relative error (the part not shared with other bins).
    lo, hi : (K,) float
        The windows (window 0: ``[t_min, t_max]``, the whole polytope).
    log_Z, log_Z_stderr : (K,) float
        Log-mass of each window under the uniform distribution of P.
    frac_up, frac_up_stderr : (K,) float
        Fraction of window k's draws in its overlap with window k+1 (nan for the last).
    frac_low, frac_low_stderr : (K,) float
        Fraction of window k's draws in its overlap with window k-1 (nan for window 0).
    diagnostics : dict of (K,) arrays
        Per window: ``dim``, ``n_samples``, ``draws``, ``ess`` and ``rhat`` (the
        sampler's, of ``g``), ``rhat_t`` and ``ess_t`` (of the draws of t),
        ``converged``, ``wall``, ``cpu`` (s).
    t_min, t_max : float
        Range of ``c . x`` over P (by LP).
    floor : float
        The requested floor of the density.
    reached : str
        ``"floor"`` (the last window's density fell below ``floor``), ``"t_max"``
        (the windows reached the end of the range, or slabs within 1e-7 of the
        range's length of it), ``"max_windows"`` or
        ``"no_overlap"`` (the last window shares no draws with the one before:
        its bins are not stitched and stay nan) or ``"t_stop"`` (the windows
        reached beyond the requested ``t_stop``).
    wall_time, cpu_time : float
        Seconds of the whole call (cpu of this process).
    """

    edges: np.ndarray
    density: np.ndarray
    log_density: np.ndarray
    log_density_stderr: np.ndarray
    window: np.ndarray
    bin_stderr: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    log_Z: np.ndarray
    log_Z_stderr: np.ndarray
    frac_up: np.ndarray
    frac_up_stderr: np.ndarray
    frac_low: np.ndarray
    frac_low_stderr: np.ndarray
    diagnostics: dict = field(default_factory=dict)
    t_min: float = np.nan
    t_max: float = np.nan
    floor: float = np.nan
    reached: str = ""
    wall_time: float = 0.0
    cpu_time: float = 0.0

    @property
    def centres(self) -> np.ndarray:
        """Bin centres ``(m,)``."""
        return 0.5 * (self.edges[1:] + self.edges[:-1])

    @property
    def n_windows(self) -> int:
        return int(self.lo.size)

    @property
    def converged(self) -> bool:
        """Every window's sampler converged."""
        return bool(np.all(self.diagnostics.get("converged", [False])))

    def log_density_cov(self) -> np.ndarray:
        r"""Covariance ``(m, m)`` of ``ln p`` over the bins (:func:`log_density_cov`)."""
        return log_density_cov(self.window, self.log_Z_stderr, self.bin_stderr)


def log_density_cov(window, log_Z_stderr, bin_stderr) -> np.ndarray:
    r"""Covariance ``(m, m)`` of ``ln p`` over the bins of a windowed marginal.

    Parameters
    ----------
    window : (m,) int
        The window that measured each bin (-1: none).
    log_Z_stderr : (K,) float
        Stitching errors of the windows (trailing nan allowed beyond K).
    bin_stderr : (m,) float
        Each bin's own relative error.

    Returns
    -------
    (m, m) float
        Bins measured by windows k and l share the stitching error of the
        chain up to ``min(k, l)``: ``cov = Var ln Z_min(k, l)``, plus the
        bin's own variance on the diagonal (the small negative covariance of
        bins of one window, which share its draws, is neglected).  Rows of
        bins without a measurement are nan.

    Examples
    --------
    >>> log_density_cov([0, 1, -1], [0.0, 0.1], [0.1, 0.1, np.nan]).round(3)[:2, :2].tolist()
    [[0.01, 0.0], [0.0, 0.02]]
    """
    w = np.asarray(window, dtype=np.int64)
    ok = w >= 0
    vz = np.asarray(log_Z_stderr, dtype=np.float64) ** 2
    be = np.asarray(bin_stderr, dtype=np.float64)
    C = np.full((w.size, w.size), np.nan)
    ww = np.minimum.outer(np.maximum(w, 0), np.maximum(w, 0))
    C[np.ix_(ok, ok)] = vz[ww[np.ix_(ok, ok)]]
    idx = np.flatnonzero(ok)
    C[idx, idx] += be[idx] ** 2
    return C


# --------------------------------------------------------------------------
# the procedure: validate -> range -> windows -> stitch -> bin
# --------------------------------------------------------------------------
def _settings(floor, overlap, n_samples, burn_in, chains, method, max_windows, bins_per_window, options,
              window_burn_in=None, t_stop=None) -> dict:
    e = SamplingError
    s = dict(floor=check_scalar("floor", floor, lo=0.0, hi=1.0, lo_open=True, hi_open=True, error=e),
             overlap=check_scalar("overlap", overlap, lo=0.01, hi=0.5, error=e),
             n_samples=check_scalar("n_samples", n_samples, kind="int", lo=8, error=e),
             burn_in=check_scalar("burn_in", burn_in, kind="int", lo=0, allow_none=True, error=e),
             chains=check_scalar("chains", chains, kind="int", lo=2, error=e),
             max_windows=check_scalar("max_windows", max_windows, kind="int", lo=1, error=e),
             bins_per_window=check_scalar("bins_per_window", bins_per_window, kind="int", lo=1, error=e),
             method=str(method), options=dict(options or {}),
             window_burn_in=check_scalar("window_burn_in", window_burn_in, kind="int", lo=0, allow_none=True,
                                         error=e),
             t_stop=check_scalar("t_stop", t_stop, allow_none=True, error=e))
    if s["window_burn_in"] is None:
        s["window_burn_in"] = s["burn_in"]
    return s


def _range(P, c) -> tuple[float, float]:
    lo, hi = P.minimize(c), P.maximize(c)
    for what, r in (("min", lo), ("max", hi)):
        if r.fun is None or not np.isfinite(r.fun):
            raise SamplingError(f"windowed_marginal: {what} of c . x over P failed ({r.status.name}: {r.message}); "
                                "P must be non-empty and bounded")
    if hi.fun - lo.fun <= 1e-12 * max(1.0, abs(hi.fun)):
        raise SamplingError(f"windowed_marginal: c . x is constant on P ({lo.fun!r}); it has no density")
    return float(lo.fun), float(hi.fun)


def _run_windows(P, c, t_min, t_max, s, rng, direct=None) -> tuple[list, str]:
    """Sample window 0 (all of P; or take ``direct``), then step outwards until the floor, t_stop,
    t_max or max_windows (or, should two windows share no draws, ``"no_overlap"``)."""
    g0 = rng.spawn(1)[0]
    wins = [_sample_window(P, c, t_min, None, None, s, g0) if direct is None else _direct_window(direct, c, t_min)]
    log_z = 0.0    # ln Z of the last window
    while True:
        w = wins[-1]
        if len(wins) > 1:
            prev = wins[-2]
            a, b = w.lo, min(prev.hi, w.hi)
            up, low = _fraction(prev.t, a, b)[0], _fraction(w.t, a, b)[0]
            if not (up > 0 and low > 0):
                return wins, "no_overlap"
            log_z += np.log(up) - np.log(low)
            if w.hi >= t_max and not np.isfinite(decay_length(w.t, w.lo, w.hi)):
                return wins, "t_max"     # the draws fill the window up to the end of the range
        if len(wins) > s["max_windows"]:
            return wins, "max_windows"
        lo, hi, dens = next_window(w.t, w.lo, w.hi, t_max, overlap=s["overlap"])
        if log_z + np.log(max(dens, 1e-300)) < np.log(s["floor"]):
            return wins, "floor"
        if s["t_stop"] is not None and lo >= s["t_stop"]:
            return wins, "t_stop"     # this window's draws reach beyond t_stop: its bins are measured
        # slabs thinner than ~1e-7 of the range are at the LPs' tolerances: the end of the range
        if not (lo > w.lo and hi > lo) or t_max - lo <= 1e-7 * max(1.0, abs(t_max), t_max - t_min):
            return wins, "t_max"
        g = rng.spawn(1)[0]
        wins.append(_sample_window(P, c, lo, hi, _starts(w, lo, hi, s["chains"], g), s, g))


def _overlaps(wins) -> dict:
    """The overlap fractions ``U_k``, ``L_{k+1}`` and their errors (arrays of length K, nan-padded)."""
    K = len(wins)
    out = {k: np.full(K, np.nan) for k in ("frac_up", "frac_up_stderr", "frac_low", "frac_low_stderr")}
    for k in range(K - 1):
        a, b = wins[k + 1].lo, min(wins[k].hi, wins[k + 1].hi)
        out["frac_up"][k], out["frac_up_stderr"][k] = _fraction(wins[k].t, a, b)
        out["frac_low"][k + 1], out["frac_low_stderr"][k + 1] = _fraction(wins[k + 1].t, a, b)
    return out


def _default_edges(wins, t_min, t_max, per_window: int) -> np.ndarray:
    """Each window's own part (up to the next window's lower edge; the last: up to its largest draw)
    in equal bins."""
    tops = [w.lo for w in wins[1:]] + [min(wins[-1].hi, t_max, float(np.max(wins[-1].t)))]
    parts = [np.linspace(w.lo, top, per_window + 1)[:-1] for w, top in zip(wins, tops) if top > w.lo]
    return np.r_[np.concatenate(parts), tops[-1]]


def windowed_marginal(P, c, *, floor: float = 1e-30, overlap: float = 0.1, n_samples: int = 1000,
                      burn_in: int | None = None, chains: int = 4, method: str = "auto",
                      max_windows: int = 60, bins_per_window: int = 4, edges=None, rng=None,
                      options: dict | None = None, window_burn_in: int | None = None,
                      t_stop: float | None = None, direct=None) -> WindowedMarginal:
    r"""Density of ``t = c . x`` for x uniform on P, from its bulk down to ``floor``.

    Parameters
    ----------
    P : Polytope
        Non-empty and bounded.
    c : (n,) float
        The functional (e.g. a unit vector: one coordinate's marginal).
    floor : float in (0, 1)
        Stop once the density at the next window's lower edge is below this.
    overlap : float in [0.01, 0.5]
        Fraction of each window's draws that falls in the next window (the
        next lower edge is that quantile of the draws).
    n_samples : int
        Kept samples per chain and window after burn-in, each ``thin`` kernel
        steps with the kernel's default ``thin`` (one trajectory of the
        billiard walk, one sweep of D steps of the others); fixed, so the
        result is a function of ``rng`` alone.
    burn_in : int, optional
        Per window, in the same units; default the sampler's adaptive burn-in.
    chains : int >= 2
    method : str
        The sampler's kernel (:func:`polytope.sampling.sample`).
    max_windows : int
        Windows beyond the direct sample at most.
    bins_per_window : int
        Bins per window of the default grid (each window's own part,
        between its lower edge and the next one's).
    edges : (m + 1,) float, optional
        A grid of your own (e.g. common to several functionals); each bin is
        measured by a window that holds it entirely.
    rng : None, int, SeedSequence or Generator
        One generator per window is spawned from it.
    options : dict, optional
        Kernel options.
    window_burn_in : int, optional
        Burn-in of the windows after the first (default ``burn_in``): they
        start from the previous window's draws in the overlap, already
        distributed as the overlap's part of the window.
    t_stop : float, optional
        Stop before a window whose lower edge is at or above ``t_stop``
        (``reached = "t_stop"``): every bin below ``t_stop`` is measured.
    direct : SampleResult, optional
        A uniform sample of P with kept samples (``max_keep``) as window 0,
        e.g. shared by many functionals (its ``wall``, ``cpu`` are 0 here).

    Returns
    -------
    WindowedMarginal

    Raises
    ------
    InvalidPolytopeError
        Bad ``c`` or ``edges``.
    SamplingError
        Bad settings, an empty or unbounded P, a constant functional.

    Notes
    -----
    The method (windows, their placement and stitching, the errors) is in
    the module docstring's Notes.

    Examples
    --------
    One coordinate of the simplex ``{sum x = 6, x >= 0}`` in R^6 has density
    ``(5/6)(1 - f/6)^4``:

    >>> import numpy as np
    >>> from polytope import Polytope
    >>> from polytope.sampling.windowed import windowed_marginal
    >>> P = Polytope(np.ones((1, 6)), [6.0])
    >>> wm = windowed_marginal(P, np.eye(6)[0], floor=1e-6, n_samples=1000, method="billiard", rng=1)
    >>> wm.reached, wm.n_windows > 2, bool(np.nanmin(wm.density) < 1e-5)
    ('floor', True, True)
    >>> exact = (5 / 6) * (1 - wm.centres / 6) ** 4
    >>> z = (wm.log_density - np.log(exact)) / wm.log_density_stderr
    >>> bool(np.nanmax(np.abs(z)) < 5)
    True
    """
    t0, c0 = time.perf_counter(), time.process_time()
    check_rng(rng)
    cv = _check_functional(P, c)
    s = _settings(floor, overlap, n_samples, burn_in, chains, method, max_windows, bins_per_window, options,
                  window_burn_in, t_stop)
    e = None if edges is None else _check_edges(edges)
    rng = np.random.default_rng(rng)
    t_min, t_max = _range(P, cv)
    wins, reached = _run_windows(P, cv, t_min, t_max, s, rng, direct)
    e = _default_edges(wins, t_min, t_max, s["bins_per_window"]) if e is None else e
    return _result(wins, reached, e, t_min, t_max, s, t0, c0)


def _result(wins, reached, e, t_min, t_max, s, t0, c0) -> WindowedMarginal:
    """Stitch the windows, bin them on ``e``, warn if a window's sampler did not converge."""
    ov = _overlaps(wins)
    log_Z, log_Z_se = stitch_windows(ov["frac_up"][:-1], ov["frac_up_stderr"][:-1], ov["frac_low"][1:],
                                     ov["frac_low_stderr"][1:])
    b = bin_windows(wins, log_Z, log_Z_se, e)
    diag = {k: np.array([w.diag[k] for w in wins]) for k in wins[0].diag}
    if not diag["converged"].all():
        bad = np.flatnonzero(~diag["converged"]).tolist()
        warnings.warn(f"windowed_marginal: the sampler did not converge in window(s) {bad} of {len(wins)} "
                      f"(largest R-hat {np.nanmax(diag['rhat']):.4g}); their errors may be too small",
                      ConvergenceWarning, stacklevel=3)
    arrays = dict(edges=e, lo=np.array([w.lo for w in wins]), hi=np.array([min(w.hi, t_max) for w in wins]),
                  log_Z=log_Z, log_Z_stderr=log_Z_se, **ov, **b)
    return WindowedMarginal(**{k: readonly(np.asarray(v)) for k, v in arrays.items()},
                            diagnostics={k: readonly(v) for k, v in diag.items()}, t_min=t_min, t_max=t_max,
                            floor=s["floor"], reached=reached, wall_time=time.perf_counter() - t0,
                            cpu_time=time.process_time() - c0)


def _check_edges(edges) -> np.ndarray:
    e = check_array("edges", edges, ndim=1, copy=True, error=InvalidPolytopeError)
    if e.size < 2 or np.any(np.diff(e) <= 0):
        raise InvalidPolytopeError(f"edges must be strictly increasing, of length >= 2; got {e!r:.80}")
    return e
