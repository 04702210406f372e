"""The sampling driver: :func:`sample`.

Responsibilities (kernels only move one chain, see ``kernels/base.py``):
validation, geometry, dispersed start points, burn-in (with optional pilot
rounding and kernel adaptation), thinning, re-synchronisation on a fixed
schedule, streaming observables, diagnostics, stopping rules and
continuation.
"""

from __future__ import annotations

import math
import os
import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from polytope.errors import (
    ConvergenceWarning,
    InfeasiblePolytopeError,
    SamplingError,
    StartPointError,
)

from . import diagnostics as dg
from .geometry import SamplerGeometry, build_geometry
from .kernels import KERNELS
from .observables import OBSERVABLE_TYPES, BatchMeans, Moments, pooled_batch_stderr, unbiased_variance
from .result import ChainState, SampleResult
from .rounding import rounding_matrix

__all__ = ["sample", "dispersed_starts"]

#: flops of kernel work per driver block (~0.1 s); blocks are the unit of
#: re-sync, time checks and observable updates.
BLOCK_WORK = 2e8
#: re-sync at least every this many steps: incremental updates drift off the
#: hull by ~1e-16 |x| per step as a random walk, i.e. ~1e-13 after 1e6 steps.
MAX_BLOCK_STEPS = 1 << 20
#: memory of one block's output buffer (doubles)
MAX_BLOCK_DOUBLES = 1 << 21
#: default numbers of kept samples (per chain)
DEFAULT_BURN_SAMPLES = 200
DEFAULT_SAMPLES = 1000
#: a kept trace longer than this (per chain) is decimated by 2 (memory bound)
TRACE_CAP = 1 << 22
#: fraction of the way from the Chebyshev centre to a random vertex for the
#: dispersed starts: stays at distance >= (1 - START_FRACTION) r_cheb from
#: every facet.
START_FRACTION = 0.5
#: phases of the first half of burn-in with rounding="pilot" (map refitted after each)
PILOT_ROUNDS = 3
#: user start points are moved this fraction of the way to the Chebyshev centre
START_NUDGE = 1e-9
#: adaptive default burn-in: double while the R-hat of g over the last burn-in
#: phase is at least BURN_RHAT, at most MAX_BURN_DOUBLINGS times (<= 2^8 x 200 sweeps)
BURN_RHAT = 1.05
MAX_BURN_DOUBLINGS = 8
RHAT_MAX = 1.01
ESS_MIN = 400.0
#: with a time budget the burn-in ends at this share of the budget left after set-up
BURN_BUDGET_SHARE = 0.5
#: with a time budget the first main round aims at this share of the time
#: left (at the burn-in's rate): a tuned kernel may be slower per step
FIRST_ROUND_SHARE = 0.125
#: with a time budget a main round aims at most at this share of the time left
LAST_ROUND_SHARE = 0.5
#: smallest first main round (kept samples per chain): R-hat and ESS need >= 4
MIN_FIRST_ROUND = 4
_TARGETS_BUILTIN = ("mean_sq_distance", "L")


# --------------------------------------------------------------------------
# per-chain work (module level so that it pickles for jobs > 1)
# --------------------------------------------------------------------------
@dataclass
class _Chain:
    x: np.ndarray                  # (n_free,)
    rng: np.random.Generator
    params: dict
    counter: int = 0               # kept samples in the current phase (block alignment)
    moments: Moments | None = None
    bm: BatchMeans | None = None
    obs: list = field(default_factory=list)
    trace: list = field(default_factory=list)
    trace_len: int = 0
    trace_stride: int = 1
    trace_seen: int = 0
    kept: list = field(default_factory=list)
    collected: list = field(default_factory=list)
    counters: dict = field(default_factory=dict)
    max_corr: float = 0.0
    burn_samples: int = 0          # burn-in samples done (all phases)
    interrupted: bool = False      # the last call stopped at its deadline
    last_collected: np.ndarray | None = None


def _later_half(parts):
    """The later half of the rows of a list of ``(k_i, n)`` arrays."""
    X = np.concatenate(parts)
    return X[X.shape[0] // 2:]


def _add_counters(acc: dict, c: dict) -> None:
    """Sum counters; keys starting with ``max_`` are maxima, ``min_`` minima."""
    for k, v in c.items():
        if isinstance(v, (int, float, np.integer, np.floating)):
            if k.startswith("max_"):
                acc[k] = max(acc.get(k, -np.inf), v)
            elif k.startswith("min_"):
                acc[k] = min(acc.get(k, np.inf), v)
            else:
                acc[k] = acc.get(k, 0) + v


def _advance(ch: _Chain, geom: SamplerGeometry, method: str, n_samples: int, thin: int,
             block_samples: int, m: np.ndarray | None, *, burn: bool = False,
             collect: bool = False, keep: bool = False, deadline: float | None = None) -> _Chain:
    """Advance one chain by ``n_samples`` kept samples (``n_samples * thin`` steps).

    ``deadline`` (a ``time.perf_counter`` value; burn-in only): blocks are
    run in pieces sized from the measured rate, and the call stops at the
    first piece that ends after it (``ch.interrupted`` says so); at least
    one piece (1/16 of a block) is always run.  The kernel's adaptation is then closed as
    at the end of a phase (``adapt(.., fraction=1)``).
    """
    kernel = KERNELS[method](geom, **ch.params)
    ch.interrupted = False
    if burn:
        # short blocks during burn-in so that adaptive kernels get ~20 updates
        blk = max(1, min(block_samples, math.ceil(n_samples / 20)))
    else:
        blk = block_samples
    out = np.empty((max(1, min(blk, n_samples)), geom.n_free))
    done = 0
    blockc: dict = {}
    sec_per = None  # measured seconds per kept sample (deadline runs only)
    while done < n_samples:
        pos = ch.counter % blk
        r = min(n_samples - done, blk - pos)
        if deadline is not None:
            # a block can be far slower than modelled: probe with 1/16 of
            # one, then size the pieces to end at the deadline.  Pieces
            # only split blocks; re-syncs and adaptation stay per block.
            if sec_per is None:
                r = min(r, max(1, -(-blk // 16)))
            else:
                r = min(r, max(1, int((deadline - time.perf_counter()) / sec_per)))
            ts = time.perf_counter()
        c = kernel.run(ch.x, r, thin, ch.rng, out)
        if deadline is not None:
            sec_per = max(1e-12, (time.perf_counter() - ts) / r)
        _add_counters(ch.counters, c)
        X = out[:r]
        if burn:
            if collect:
                ch.collected.append(X.copy())
            _add_counters(blockc, c)
        else:
            ch.moments.update(X)
            ch.bm.update(X)
            for a in ch.obs:
                a.update(X)
            g = ((X - m) ** 2).sum(axis=1)
            idx = ch.trace_seen + np.arange(r)
            ch.trace.append(g[idx % ch.trace_stride == 0])
            ch.trace_len += ch.trace[-1].size
            ch.trace_seen += r
            if ch.trace_len > TRACE_CAP:
                t = np.concatenate(ch.trace)[::2]
                ch.trace, ch.trace_len, ch.trace_stride = [t], t.size, 2 * ch.trace_stride
            if keep:
                ch.kept.append(X.copy())
        ch.counter += r
        done += r
        if burn:
            ch.burn_samples += r
        at_end = ch.counter % blk == 0
        if burn and (at_end or done == n_samples):
            kernel.adapt(blockc, done / n_samples)
            blockc = {}
        if at_end:
            xn, corr = geom.resync(ch.x)
            ch.x = np.ascontiguousarray(xn)
            ch.max_corr = max(ch.max_corr, corr)
        if deadline is not None and done < n_samples and time.perf_counter() >= deadline:
            ch.interrupted = True
            if burn:
                # close the adaptation as at the end of a phase
                kernel.adapt(blockc, 1.0)
            break
    ch.params = kernel.params
    return ch


def _advance_group(chs, geom, method, n_samples, thin, block_samples, m, burn, collect, keep,
                   deadline=None):
    """Advance the chains ``chs`` one after the other.

    With a ``deadline`` the time left is shared equally: chain ``j`` of ``k``
    stops at ``start + (j + 1) / k * (deadline - start)`` (a chain that ends
    early leaves its time to the next), so that an interrupted burn-in phase
    leaves every chain with a similar number of samples.
    """
    out = []
    start = time.perf_counter()
    k = len(chs)
    for j, c in enumerate(chs):
        dl = None if deadline is None else start + (j + 1) / k * (deadline - start)
        out.append(_advance(c, geom, method, n_samples, thin, block_samples, m,
                            burn=burn, collect=collect, keep=keep, deadline=dl))
    return out


class _Runner:
    """Runs all chains for a number of samples, serially or in processes."""

    def __init__(self, jobs: int, chains: int):
        self.jobs = max(1, min(int(jobs), chains))
        self.pool = None
        if self.jobs > 1:
            import concurrent.futures as cf
            import multiprocessing as mp

            # one BLAS thread per worker: set before the spawned interpreters
            # import numpy (they copy os.environ at start-up)
            keys = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")
            old = {k: os.environ.get(k) for k in keys}
            try:
                for k in keys:
                    os.environ[k] = "1"
                self.pool = cf.ProcessPoolExecutor(self.jobs, mp_context=mp.get_context("spawn"))
                # start the workers now, while the environment is set
                list(self.pool.map(_noop, range(self.jobs)))
            finally:
                for k, v in old.items():
                    if v is None:
                        os.environ.pop(k, None)
                    else:
                        os.environ[k] = v

    def run(self, chs, *args):
        if self.pool is None:
            return _advance_group(chs, *args)
        groups = [list(range(i, len(chs), self.jobs)) for i in range(self.jobs)]
        futs = [self.pool.submit(_advance_group, [chs[i] for i in g], *args) for g in groups]
        out = list(chs)
        for g, f in zip(groups, futs):
            for i, c in zip(g, f.result()):
                out[i] = c
        return out

    def close(self):
        if self.pool is not None:
            self.pool.shutdown()


def _noop(i):
    return i


# --------------------------------------------------------------------------
# start points
# --------------------------------------------------------------------------
def dispersed_starts(P, geom: SamplerGeometry, chains: int, rng) -> np.ndarray:
    """Start points ``(chains, n_free)`` strictly inside ``P``.

    Chain 0 starts at the Chebyshev centre ``c``; chain k > 0 at
    ``c + START_FRACTION (v_k - c)`` with ``v_k`` the vertex maximising a
    random Gaussian linear functional (one LP each).  By convexity these lie at
    distance >= ``(1 - START_FRACTION) r_cheb`` from every facet.
    """
    rng = np.random.default_rng(rng)
    c = np.asarray(geom.center, dtype=np.float64)
    out = np.empty((chains, geom.n_free))
    out[0] = c
    for k in range(1, chains):
        g = rng.standard_normal(P.n)
        res = P.maximize(g)
        ok = getattr(getattr(res, "status", None), "name", "") == "OPTIMAL" and res.x is not None
        if ok:
            v = np.asarray(res.x, dtype=np.float64)[geom.free]
            out[k] = c + START_FRACTION * (v - c)
        else:  # pragma: no cover - LP failure on a polytope with a centre
            out[k] = c
    out, _ = geom.resync(out)
    return np.maximum(out, 0.0)


def _residuals(P, geom, x_full):
    if hasattr(P, "residuals"):
        eq, mn = P.residuals(x_full)
        return float(eq), float(mn)
    r = P.A @ x_full - P.b
    return float(np.max(np.abs(r)) / max(1.0, np.max(np.abs(P.b)))), float(np.min(x_full))


def _check_start_points(P, geom, X, tol=1e-9) -> np.ndarray:
    """Validate user start points ``X (chains, n)``; return them in free coordinates."""
    X = np.asarray(X, dtype=np.float64)
    if not np.all(np.isfinite(X)):
        raise StartPointError(f"state: start points must be finite; got {X!r}")
    out = []
    scale = max(1.0, float(np.max(np.abs(geom.x0))) if geom.n_free else 1.0)
    for k, x in enumerate(X):
        eq, mn = _residuals(P, geom, x)
        fixed = float(np.max(np.abs(x[~geom.free]))) if (~geom.free).any() else 0.0
        if eq > tol or mn < -tol * scale or fixed > tol * scale:
            raise StartPointError(
                f"state: start point {k} is outside the polytope: relative equality residual "
                f"{eq:.3g} (tol {tol:g}), min coordinate {mn:.3g} (must be >= {-tol * scale:.3g}), "
                f"max |x| on coordinates fixed to 0: {fixed:.3g}"
            )
        out.append(x[geom.free])
    Xf, _ = geom.resync(np.array(out))
    Xf = np.maximum(Xf, 0.0)
    # a start exactly on a facet is legal, but at a vertex CHR can be stuck for
    # ever (no coordinate direction enters the vertex cone): move a fraction
    # START_NUDGE of the way toward the Chebyshev centre (strictly inside)
    return np.ascontiguousarray(Xf + START_NUDGE * (geom.center - Xf))


# --------------------------------------------------------------------------
# assembling results
# --------------------------------------------------------------------------
def _conservative_se(chs):
    """Between-chain standard error of 2 sum Var (used when not converged)."""
    if len(chs) < 2:
        return np.inf
    per = np.array([2.0 * np.nansum(c.moments.var) for c in chs])
    return float(per.std(ddof=1) / np.sqrt(len(chs)))


def _estimates(chs):
    """Pooled moments and the estimate of L^2 with its diagnostics.

    Returns ``(mom, msd, se, ess, rhat, converged, msd_raw)``: the pooled
    :class:`Moments`, ``msd = 2 sum_c var_c`` with the bias-corrected
    variances of :func:`unbiased_variance` (see ``sample`` Notes), its
    first-order standard error ``se = 2 MCSE(mean g)``, bulk ESS and R-hat
    of the trace g, the convergence flag, and ``msd_raw = 2 sum_c S_c^2``
    (pooled sample variances, ddof=1: the estimate before the correction).
    """
    mom = chs[0].moments
    for c in chs[1:]:
        mom = mom.merge(c.moments)
    msd_raw = float(2.0 * mom.var.sum())
    var_hat, _ = unbiased_variance([c.moments for c in chs], [c.bm for c in chs])
    msd = float(2.0 * var_hat.sum())
    traces = np.array([np.concatenate(c.trace) if c.trace else np.zeros(0) for c in chs])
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
    return mom, msd, se, ess, rh, converged, msd_raw


def _target_rel(target, msd, se, obs_results):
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


def _finalize_obs(chs, specs):
    out = {}
    for i, s in enumerate(specs):
        accs = [c.obs[i] for c in chs]
        out[s.name] = type(accs[0]).finalize(accs)
    return out


def _inf_errors(r):
    """Copy of an observable result with every standard error set to inf."""
    import dataclasses

    out = {}
    for f in dataclasses.fields(r):
        if f.name.endswith("stderr"):
            v = getattr(r, f.name)
            out[f.name] = np.full_like(np.asarray(v, dtype=float), np.inf) if np.ndim(v) else float("inf")
    return dataclasses.replace(r, **out)


def _point_result(P, hull, method, chains, keep_samples, t0, c0):
    """dim == 0: the polytope is one point."""
    x = np.array(hull.x0, dtype=np.float64)
    eq, mn = _residuals(P, None, x) if hasattr(P, "residuals") else (0.0, float(x.min()))
    z = np.zeros_like(x)
    for a in (x, z):
        a.setflags(write=False)
    return SampleResult(
        method=method, chains=chains, dim=0, n_steps=0, n_samples=1,
        mean=x, var=z, mean_stderr=z, mean_sq_distance=0.0, mean_sq_distance_stderr=0.0,
        ess=float("inf"), rhat=1.0, converged=True, stopped_by="n_steps",
        wall_time=time.perf_counter() - t0, cpu_time=time.process_time() - c0,
        max_eq_residual=eq, min_x=mn, observables={}, state=None,
        samples=np.broadcast_to(x, (chains, 1, x.size)) if keep_samples else None,
        warnings=("dim == 0: the polytope is a single point; no sampling was done",),
    )


def _check_int(name, v, lo):
    if v is None:
        return None
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)) or v < lo:
        raise SamplingError(f"{name} must be an int >= {lo} or None; got {v!r}")
    return int(v)


# --------------------------------------------------------------------------
# the public entry point
# --------------------------------------------------------------------------
def sample(P, method: str = "auto", *, chains: int = 4, n_steps: int | None = None,
           burn_in: int | None = None, thin: int | None = None,
           time_budget: float | None = None, target_rel_error: float | None = None,
           target: str = "mean_sq_distance", observables=(), rounding=None, state=None,
           keep_samples: bool = False, jobs: int = 1, progress: bool = False, rng=None,
           options: dict | None = None) -> SampleResult:
    """Sample a bounded polytope ``{x : A x = b, x >= 0}`` uniformly (MCMC).

    Parameters
    ----------
    P : Polytope
    method : {"auto", "chr", "har", "ball", "billiard", ...}
        A key of ``polytope.sampling.KERNELS``; ``"auto"`` is ``"billiard"``
        when ``dim > 50`` and that kernel is registered, else ``"chr"``.
    chains : int
        Independent chains (each with its own generator spawned from ``rng``).
    n_steps : int, optional
        Kernel steps per chain after burn-in (rounded up to a multiple of
        ``thin``).  With ``time_budget`` / ``target_rel_error`` it is a cap.
        Default, when no stopping rule is given: 1000 kept samples.
    burn_in : int, optional
        Steps per chain discarded first.  Default for a fresh run: adaptive,
        ``200 * thin`` steps doubled (up to 8 times) while the chains disagree
        over the last burn-in phase (rank-normalised split R-hat of g >=
        1.05); 0 when continuing from a :class:`ChainState`.  With
        ``time_budget`` every burn-in (default or given) ends at the latest
        at ``BURN_BUDGET_SHARE`` (1/2) of the budget left after set-up, at a
        block boundary (``counters["burn_in_stopped_by"] == "time_budget"``,
        and a warning in ``warnings``).
    thin : int, optional
        Steps per kept sample; default ``Kernel.default_thin`` (``D`` for
        CHR: one sweep).
    time_budget : float, optional, seconds
        Wall time of the whole call (burn-in included).  Set-up (the affine
        hull if not yet computed, the geometry, the start-point LPs, worker
        start-up) cannot be shortened and is measured in
        ``counters["setup_time"]``; burn-in then gets at most half of the
        rest (see ``burn_in``), and the main rounds are sized from the
        measured rate so that the call ends near ``time_budget`` (it may
        overrun by one burn-in block per chain and by the error of the last
        round's rate estimate, and it always keeps >= 4 samples per chain).
    target_rel_error : float, optional
        Stop once the relative standard error of ``target`` is at most this
        *and* the run has converged.  Rounds are sized from the missing
        error / ESS (growing 1.25x to 4x).  Give ``time_budget`` or
        ``n_steps`` as a cap: without one a chain that never mixes runs on.
    target : str
        ``"mean_sq_distance"``, ``"L"`` (= sqrt of it) or the name of a
        ``LabelMean`` / ``Threshold`` observable (max relative error over labels).
    observables : sequence of LabelHistogram | LabelMean | Threshold
    rounding : None, "pilot", "ellipsoid" or (D, D) array
        Affine rounding of the directions: ``"pilot"`` = principal axes (and
        scales) of the sample covariance (shrunk toward a multiple of the
        identity), refitted after each of ``PILOT_ROUNDS`` = 3 phases of the
        first half of every burn-in phase, each phase moving in the map of
        the previous one and each fit using the later half of all burn-in
        samples so far (per chain); ``"ellipsoid"`` =
        maximum-volume inscribed ellipsoid (cvxpy, D <= 50).  Default None:
        pilot whitening of the billiard was measured not to pay reliably
        near tau_m (see Notes).  Estimates are always in the
        original coordinates; the map in use is ``state.T`` and
        ``counters["rounding"]`` names it.
    state : ChainState or array_like, optional
        A ``ChainState`` continues a previous run exactly (rng streams,
        rounding, kernel options, pilot mean); an array ``(n,)`` or
        ``(chains, n)`` gives start points (checked: ``StartPointError``).
    keep_samples : bool
        Also return all kept samples ``(chains, n_samples, n)``.
    jobs : int
        Processes (chains are split into groups; one BLAS thread each).
        Results are identical to ``jobs=1``.
    progress : bool
        Show a tqdm bar over rounds.
    rng : seed or Generator
    options : dict, optional
        Kernel options (e.g. ``{"delta": 0.1}`` for the ball walk).

    Returns
    -------
    SampleResult

    Raises
    ------
    InfeasiblePolytopeError, UnboundedPolytopeError, StartPointError, SamplingError

    Notes
    -----
    **Estimate of L^2.**  ``mean_sq_distance = 2 sum_c var^_c`` with the
    bias-corrected per-coordinate variances of
    :func:`polytope.sampling.observables.unbiased_variance`, from exact
    streaming moments of every chain.  The pooled sample variance
    ``S_c^2`` (ddof=1, the reported ``var``) of ``N`` autocorrelated samples
    has ``E S_c^2 (N - 1) / N = sigma_c^2 - Var(xbar_c)`` (from
    ``sum_t (x_t - xbar)^2 = sum_t (x_t - mu)^2 - N (xbar - mu)^2``) with
    ``Var(xbar_c) = sigma_c^2 / ESS_c``, not ``sigma_c^2 / N``: ``2 sum S_c^2``
    is low by ``~L^2 / ESS``, i.e. by ``~sqrt(ESS_g d_eff / 2) / ESS`` of its
    own standard error, which is not small in high dimension: measured
    on the N = 1024 seed-1 force spaces (billiard, 4 chains, stopped at 1 %
    on L^2, converged, one run each) the correction is 1.09 (z = 6) and
    0.56 (z = 5) standard errors at tau = 0, 0.28 and 0.38 at 0.9 tau_m
    (``benchmarks/msd_bias.py --cases 6:0 5:0 6:0.9 5:0.9``).  Hence
    ``var^_c = S_c^2 (N - 1) / N + Var^(xbar_c)`` with ``Var^(xbar_c) =
    s^2(chain means) / chains`` (Gelman & Rubin's ``var^+``, exactly unbiased
    for independent stationary chains of any length; one chain: batch
    means, Flegal & Jones 2010, doi:10.1214/10-AOS735).  Equivalently,
    ``mean_sq_distance`` is the mean of ``|x - x'|^2`` over all pairs of
    kept samples from *different* chains.  The correction is applied whether
    or not the run converged (it only grows the estimate when the chains
    still disagree, the conservative direction; the errors are inf then
    anyway), and ``counters["mean_sq_distance_uncorrected"] = 2 sum var``
    keeps the old value.  ``var`` itself stays the pooled sample variance
    (ddof=1), so that consecutive results can still be pooled exactly from
    ``(n, mean, var)``; hence ``mean_sq_distance != 2 sum var``.

    **Error of L^2.**  Its influence function is
    ``2 |x - mu|^2`` up to a constant, so to first order its Monte Carlo
    error is ``2 MCSE(mean of g)`` with the scalar trace
    ``g_t = |x_t - m|^2`` stored per kept sample, ``m`` the mean at the end of
    burn-in.  ``E g = sum Var + |m - mu|^2``; only fluctuations of g matter
    and the term from ``m != mu`` changes them by ``2 (m - mu).(x - mu)``,
    negligible when the burn-in mean is close to mu.  MCSE(mean g) =
    ``sd(g) / sqrt(ESS_mean(g))``, ESS from Geyer's initial monotone
    sequence over split chains (Vehtari et al. 2021, doi:10.1214/20-BA1221;
    Geyer 1992, doi:10.1214/ss/1177011137).  The bias correction does not
    change this error to first order: ``Var^(xbar)`` is ``O(L^2 / ESS)`` and
    its fluctuations are smaller still (``m - 1`` degrees of freedom per
    coordinate, averaged over coordinates), so it adds ``O(1/ESS)`` to an
    error of relative size ``O(1/sqrt(ESS))``.

    **Convergence.**  ``converged = rhat < 1.01 and ess >= 400`` with the
    rank-normalised split R-hat and bulk ESS of g.  When not converged a
    :class:`ConvergenceWarning` is issued, ``converged=False`` and every
    standard error (``mean_sq_distance_stderr``, ``mean_stderr``, the
    observables' ``*stderr``) is ``inf``: chains that have not mixed can agree
    with each other and still be far from the answer (seen at
    tau = 0.999 tau_m: the ESS-based error was 8x too small), so no finite
    error bar is offered; the warning quotes the ESS-based and between-chain
    values.

    **Pilot whitening of the billiard near tau_m** (issue 5; measured, not
    adopted as a default).  N = 1024, z = 6 force space (seed-1 packing,
    n = 3076, D = 1027), billiard, 4 chains, one core of a loaded machine,
    stop at R-hat < 1.01, ESS >= 400 and 1 % on L; ESS of g per CPU-second
    of the main phase, rounding None vs "pilot" (pooled fits):
    tau = 0: 52.5 vs 32.8 (converged in 21 vs 34 CPU-s);
    0.9 tau_m: 5.6 vs 16.8 (converged in 139 vs 91 CPU-s);
    0.95 tau_m: 3.5 vs 0.39 (neither converged in 170 s wall; R-hat 1.0096
    vs 1.19: the pilot map fitted from chains that have not mixed yet
    slows the walk down).  One seed each: a gain at 0.9 tau_m, losses at
    0 and 0.95 tau_m, so no rounding is the default.

    **Counters.**  Besides the kernel counters (summed over chains):
    ``setup_time`` / ``setup_cpu_time`` (s, before the first kernel step),
    ``burn_in_time`` / ``burn_in_cpu_time`` (s), ``burn_in_steps`` (steps per
    chain actually done, minimum over chains), ``burn_in_steps_planned``,
    ``burn_in_rhat``, ``burn_in_stopped_by`` (``"rhat"``: chains agreed;
    ``"burn_in"``: a fixed ``burn_in`` done; ``"max_doublings"``;
    ``"time_budget"``; ``"none"``: no burn-in), ``burn_in`` (the kernel
    counters of burn-in), ``max_resync_correction``.  CPU times are of this
    process only (not of workers when ``jobs > 1``).

    **Numerics.**  Chains are re-synchronised onto the affine hull
    (``x <- x0 + Q Q^T (x - x0)``) at the end of every driver block
    (<= 2^20 steps), on the chain's own sample counter, so that continuation
    is exact.  ``max_eq_residual`` and ``min_x`` are measured on the final
    points.
    """
    t0 = time.perf_counter()
    c0 = time.process_time()
    # ---- validation -------------------------------------------------------
    chains = _check_int("chains", chains, 1)
    n_steps = _check_int("n_steps", n_steps, 0)
    burn_in = _check_int("burn_in", burn_in, 0)
    thin = _check_int("thin", thin, 1)
    jobs = _check_int("jobs", jobs, 1)
    if not (hasattr(P, "hull") and hasattr(P, "A") and hasattr(P, "b")):
        raise SamplingError(f"P must be a polytope.Polytope; got {type(P).__name__}")
    for _name, _v in (("time_budget", time_budget), ("target_rel_error", target_rel_error)):
        if _v is not None and (isinstance(_v, (bool, np.bool_))
                               or not isinstance(_v, (int, float, np.integer, np.floating))):
            raise SamplingError(f"{_name} must be a positive real number or None; got {_v!r} "
                                f"({type(_v).__name__})")
    if time_budget is not None and not (np.isfinite(time_budget) and time_budget > 0):
        raise SamplingError(f"time_budget must be a positive number of seconds or None; got {time_budget!r}")
    if target_rel_error is not None and not (np.isfinite(target_rel_error) and target_rel_error > 0):
        raise SamplingError(f"target_rel_error must be positive or None; got {target_rel_error!r}")
    obs_specs = tuple(observables or ())
    for o in obs_specs:
        if not isinstance(o, OBSERVABLE_TYPES):
            raise SamplingError(f"observables: expected LabelHistogram, LabelMean or Threshold; got {o!r}")
    names = [o.name for o in obs_specs]
    if len(set(names)) != len(names):
        raise SamplingError(f"observables: names must be unique; got {names}")
    if target not in _TARGETS_BUILTIN:
        allowed = [o.name for o in obs_specs if not hasattr(o, "edges")]
        if target not in allowed:
            raise SamplingError(
                f"target must be 'mean_sq_distance', 'L' or the name of a LabelMean/Threshold "
                f"observable {allowed}; got {target!r}"
            )
    options = dict(options or {})

    hull = P.hull
    if getattr(hull, "empty", False) or hull.dim < 0:
        raise InfeasiblePolytopeError(f"the polytope (n={P.n}) is empty: nothing to sample")
    continuing = isinstance(state, ChainState)
    if continuing:
        if method not in ("auto", state.method):
            raise SamplingError(f"method={method!r} differs from the state's method {state.method!r}")
        method = state.method
        chains = state.chains if chains in (None, 4) else chains
        if chains != state.chains:
            raise SamplingError(f"chains={chains} differs from the state's {state.chains} chains")
    elif method == "auto":
        method = "billiard" if (hull.dim > 50 and "billiard" in KERNELS) else "chr"
    if method not in KERNELS:
        raise SamplingError(f"method must be 'auto' or one of {sorted(KERNELS)}; got {method!r}")
    if hull.dim == 0:
        return _point_result(P, hull, method, chains, keep_samples, t0, c0)

    geom = build_geometry(P)
    kcls = KERNELS[method]
    rng = np.random.default_rng(rng)

    # ---- chains -----------------------------------------------------------
    if continuing:
        if state.x.shape[1] != P.n or state.dim != hull.dim:
            raise StartPointError(
                f"state: chain state for n={state.x.shape[1]}, dim={state.dim} does not match "
                f"the polytope (n={P.n}, dim={hull.dim})"
            )
        geom = geom.with_rounding(state.T)
        thin_ = state.thin
        if thin is not None and thin != thin_:
            raise SamplingError(f"thin={thin} differs from the state's thin={thin_}")
        thin = thin_
        X0 = _check_start_points(P, geom, state.x)
        # the stored points are the chain: keep them bit-exact (checked above)
        X0 = np.ascontiguousarray(np.asarray(state.x, dtype=np.float64)[:, geom.free])
        rngs = []
        for st in state.rng_states:
            bg = getattr(np.random, state.bit_generator)()
            bg.state = st
            rngs.append(np.random.Generator(bg))
        params = [dict(p) for p in state.kernel_params]
        m = np.asarray(state.pilot_mean, dtype=np.float64)[geom.free]
        block_samples = state.block_samples
        counter0 = state.samples_done
        burn = 0 if burn_in is None else burn_in
    else:
        if isinstance(rounding, str) and rounding not in ("pilot", "ellipsoid"):
            raise SamplingError(f"rounding must be None, 'pilot', 'ellipsoid' or a (D, D) array; got {rounding!r}")
        if rounding is not None and not isinstance(rounding, str):
            geom = geom.with_rounding(np.asarray(rounding, dtype=np.float64))
        elif rounding == "ellipsoid":
            geom = geom.with_rounding(rounding_matrix(geom, "ellipsoid"))
        if state is not None:
            Xs = np.asarray(state, dtype=np.float64)
            if Xs.ndim == 1:
                Xs = np.broadcast_to(Xs, (chains, Xs.size))
            if Xs.shape != (chains, P.n):
                raise StartPointError(f"state: start points must have shape ({P.n},) or ({chains}, {P.n}); got {Xs.shape}")
            X0 = _check_start_points(P, geom, Xs)
        else:
            X0 = dispersed_starts(P, geom, chains, rng)
        thin = thin if thin is not None else kcls.default_thin(geom)
        rngs = rng.spawn(chains)
        params = [dict(options) for _ in range(chains)]
        m = None
        counter0 = 0
        burn = DEFAULT_BURN_SAMPLES * thin if burn_in is None else burn_in
        steps_blk = BLOCK_WORK / max(1.0, kcls.cost_per_step(geom))
        steps_blk = int(min(MAX_BLOCK_STEPS, max(thin, steps_blk)))
        block_samples = max(1, min(steps_blk // thin, MAX_BLOCK_DOUBLES // max(1, geom.n_free)))
    if continuing and options:
        raise SamplingError("options cannot be changed when continuing from a ChainState")

    chs = [_Chain(x=np.ascontiguousarray(X0[i].copy()), rng=rngs[i], params=params[i]) for i in range(chains)]
    runner = _Runner(jobs, chains)
    warn_msgs = []
    # everything so far (hull, geometry, start points, worker start-up) is
    # set-up that no budget can shorten: measured and reported
    setup_time = time.perf_counter() - t0
    setup_cpu = time.process_time() - c0
    try:
        # ---- burn-in -----------------------------------------------------
        burn_samples = math.ceil(burn / thin) if burn else 0
        # default burn-in adapts: it doubles until the chains agree on the
        # trace g over its last phase (split R-hat < BURN_RHAT), within
        # MAX_BURN_DOUBLINGS.  With a time budget the burn-in (fixed or
        # adaptive) ends at BURN_BUDGET_SHARE of the budget left after set-up
        # (each chain at its share of it, at a block boundary).
        adaptive_burn = burn_in is None and not continuing
        burn_deadline = None
        if time_budget is not None:
            burn_deadline = t0 + setup_time + BURN_BUDGET_SHARE * max(0.0, time_budget - setup_time)
        tb0 = time.perf_counter()
        cb0 = time.process_time()
        burn_done = 0
        burn_rhat = float("nan")
        burn_stop = "burn_in" if burn_samples else "none"
        nb = burn_samples
        doublings = 0
        pool = [[] for _ in chs]  # burn-in samples per chain (pilot fits)

        def _phase(chs_, n_):
            return runner.run(chs_, geom, method, n_, thin, block_samples, None, True, True, False,
                              burn_deadline)

        def _late():
            return burn_deadline is not None and time.perf_counter() >= burn_deadline

        while nb:
            cut = False
            if isinstance(rounding, str) and rounding == "pilot" and not continuing:
                # iterated pilot rounding: each phase moves in the map fitted to
                # the previous phase, so a chain that first crawled along a
                # needle-like polytope gets better-aligned directions each time
                nA = max(1, nb // 2)
                sizes = [nA // PILOT_ROUNDS + (1 if i < nA % PILOT_ROUNDS else 0) for i in range(PILOT_ROUNDS)]
                for ik, nk in enumerate(s_ for s_ in sizes if s_ > 0):
                    if ik and _late():
                        cut = True
                        break
                    chs = _phase(chs, nk)
                    cut = cut or any(c.interrupted for c in chs)
                    Ys = [np.concatenate(c.collected) for c in chs]
                    # each fit uses the later half of all burn-in samples so far
                    # (per chain), not the last short phase only: measured 2.3x
                    # the ESS per CPU-s of the billiard at 0.9 tau_m
                    for pl, Yc in zip(pool, Ys):
                        pl.append(Yc)
                    Y = np.concatenate([_later_half(pl) for pl in pool])
                    if Y.shape[0] >= 2:
                        geom = geom.with_rounding(rounding_matrix(geom, "pilot", samples=Y))
                    for c, Yc in zip(chs, Ys):
                        c.collected = []
                        c.counter = 0
                        # tail fallback if the budget ends burn-in right here
                        c.last_collected = Yc
                nB = nb - nA
            else:
                nB = nb
            if nB and not (cut and _late()):
                chs = _phase(chs, nB)
                cut = cut or any(c.interrupted for c in chs)
            burn_done += nb
            tails = []
            for ic, c in enumerate(chs):
                if c.collected:
                    Xc = np.concatenate(c.collected)
                    pool[ic].append(Xc)
                elif c.last_collected is not None and c.last_collected.shape[0]:
                    Xc = c.last_collected
                else:
                    Xc = c.x[None]
                c.last_collected = None
                tails.append(Xc[Xc.shape[0] // 2:])
                c.collected = []
                c.counter = 0
                xn, corr = geom.resync(c.x)
                c.x = np.ascontiguousarray(xn)
                c.max_corr = max(c.max_corr, corr)
            if not continuing:
                m = np.concatenate(tails).mean(axis=0)
            k = min(t.shape[0] for t in tails)
            if k >= 4:
                G = np.array([((t[-k:] - m) ** 2).sum(axis=1) for t in tails])
                with np.errstate(invalid="ignore", divide="ignore"):
                    burn_rhat = dg.rhat(G)
            else:
                burn_rhat = float("nan")
            agreed = burn_rhat < BURN_RHAT
            if cut or (adaptive_burn and not agreed and _late()):
                burn_stop = "time_budget"
                if adaptive_burn and not agreed:
                    warn_msgs.append(
                        f"burn-in stopped by the time budget after {min(c.burn_samples for c in chs) * thin} "
                        f"steps per chain (share {BURN_BUDGET_SHARE:g} of the {time_budget:g} s budget after "
                        f"{setup_time:.3g} s of set-up) with the chains still disagreeing (R-hat of g over "
                        f"its last phase {burn_rhat:.3f}, need < {BURN_RHAT})")
                elif cut:
                    warn_msgs.append(
                        f"burn-in cut short by the time budget: {min(c.burn_samples for c in chs) * thin} of "
                        f"{burn_done * thin} planned steps per chain")
                break
            if not adaptive_burn:
                break
            if agreed:
                burn_stop = "rhat"
                break
            if doublings >= MAX_BURN_DOUBLINGS:
                burn_stop = "max_doublings"
                warn_msgs.append(
                    f"burn-in stopped after {burn_done * thin} steps per chain with the chains still "
                    f"disagreeing (R-hat of g over its last phase {burn_rhat:.3f} >= {BURN_RHAT})")
                break
            doublings += 1
            nb = 2 * nb
        burn_wall = time.perf_counter() - tb0
        burn_cpu = time.process_time() - cb0
        if m is None:
            m = np.asarray(geom.center, dtype=np.float64)
        burn_counters = {}
        for c in chs:
            _add_counters(burn_counters, c.counters)
            c.counters = {}
            c.counter = counter0
            c.moments = Moments(geom.n_free)
            c.bm = BatchMeans(geom.n_free)
            c.obs = [o.bind(geom.free, P.n) for o in obs_specs]
        burn_rate = sum(c.burn_samples for c in chs) / burn_wall if burn_wall > 0 else 0.0

        # ---- main rounds -------------------------------------------------
        if n_steps is not None:
            max_samples = math.ceil(n_steps / thin) if n_steps else 0
        elif time_budget is None and target_rel_error is None:
            max_samples = DEFAULT_SAMPLES
        else:
            max_samples = None
        adaptive = time_budget is not None or target_rel_error is not None
        if max_samples is not None and not adaptive:
            first = max_samples
        else:
            first = max(8, min(block_samples, 256))
            if time_budget is not None and burn_rate > 0:
                # a round is not interruptible (chains must stay equally
                # long): size the first one from the burn-in's rate
                left = time_budget - (time.perf_counter() - t0)
                first = min(first, max(MIN_FIRST_ROUND, int(FIRST_ROUND_SHARE * left * burn_rate)))
            if max_samples is not None:
                first = min(first, max_samples)
        done = 0
        r = first
        ess, rh = 0.0, float("nan")
        stopped_by = "n_steps"
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=max_samples, unit="sample", desc=f"sample[{method}]")
        while True:
            if r > 0:
                ts = time.perf_counter()
                chs = runner.run(chs, geom, method, r, thin, block_samples, m, False, False, keep_samples)
                dt = time.perf_counter() - ts
                done += r
                if bar is not None:
                    bar.update(r)
            if max_samples is not None and done >= max_samples:
                stopped_by = "n_steps"
                if not adaptive:
                    break
            if target_rel_error is not None and done >= 4:
                _, msd, se, ess, rh, conv, _ = _estimates(chs)
                obs_res = _finalize_obs(chs, obs_specs) if target not in _TARGETS_BUILTIN else {}
                rel = _target_rel(target, msd, se, obs_res)
                if conv and rel <= target_rel_error:
                    stopped_by = "target_rel_error"
                    break
            else:
                rel = np.inf
            if max_samples is not None and done >= max_samples:
                stopped_by = "n_steps"
                break
            elapsed = time.perf_counter() - t0
            if time_budget is not None and elapsed >= time_budget:
                stopped_by = "time_budget"
                break
            rate = r / max(dt, 1e-9) if r > 0 else 1.0
            nxt = max(done, 8)  # geometric growth by default
            if target_rel_error is not None:
                # size the next round from what is missing (error ~ 1/sqrt(n),
                # ESS ~ n), growing by at least 25 % and at most 4x per round
                need = []
                if np.isfinite(rel) and rel > target_rel_error:
                    need.append(done * ((rel / target_rel_error) ** 2 - 1) * 1.1)
                if ess < ESS_MIN:
                    need.append(done * (ESS_MIN / max(ess, 1.0) - 1) * 1.1)
                if not (rh < RHAT_MAX):
                    need.append(done * 0.5)
                if need:
                    nxt = int(min(4 * done, max(max(need), done / 4, 8)))
            if time_budget is not None:
                left = (time_budget - elapsed) * rate
                if left < 1:
                    stopped_by = "time_budget"
                    break
                # a round cannot be interrupted: aim at LAST_ROUND_SHARE of
                # the time left, so that a machine slowing down by up to
                # 1 / LAST_ROUND_SHARE during the round still ends in time
                # (rounds too small to matter use all of it)
                cap = left if left <= 2 * MIN_FIRST_ROUND else LAST_ROUND_SHARE * left
                nxt = min(nxt, max(1, int(cap)))
            if max_samples is not None:
                nxt = min(nxt, max_samples - done)
            r = max(1, nxt)
        if bar is not None:
            bar.close()
    finally:
        runner.close()

    # ---- results ----------------------------------------------------------
    mom, msd, se, ess, rh, converged, msd_raw = _estimates(chs)
    n_samples = int(mom.count // chains)
    if n_samples < 2:
        raise SamplingError(f"n_steps={n_steps} with thin={thin} gives {n_samples} kept sample(s) per chain; need >= 2")
    mean_se = pooled_batch_stderr([c.bm for c in chs])
    obs_res = _finalize_obs(chs, obs_specs)
    if not converged:
        se_ess = se
        se_between = _conservative_se(chs)
        msg = (f"not converged: R-hat {rh:.4f} (need < {RHAT_MAX}), bulk ESS {ess:.0f} (need >= {ESS_MIN:.0f}) "
               f"after {n_samples} samples x {chains} chains; every standard error is reported as inf "
               f"(for mean_sq_distance the ESS-based one would be {se_ess:.3g} and the between-chain one "
               f"{se_between:.3g}, neither trustworthy): run longer")
        se = np.inf
        mean_se = np.full_like(mean_se, np.inf)
        obs_res = {k: _inf_errors(v) for k, v in obs_res.items()}
        warn_msgs.append(msg)
        warnings.warn(msg, ConvergenceWarning, stacklevel=2)
    eqs, mins = [], []
    for c in chs:
        eq, mn = _residuals(P, geom, geom.to_full(c.x))
        eqs.append(eq)
        mins.append(mn)
    counters = {}
    for c in chs:
        _add_counters(counters, c.counters)
    counters["max_resync_correction"] = max(c.max_corr for c in chs)
    counters["burn_in"] = burn_counters
    counters["burn_in_steps"] = min(c.burn_samples for c in chs) * thin
    counters["burn_in_steps_planned"] = burn_done * thin
    counters["burn_in_rhat"] = burn_rhat
    counters["burn_in_stopped_by"] = burn_stop
    counters["burn_in_time"] = burn_wall
    counters["burn_in_cpu_time"] = burn_cpu
    counters["setup_time"] = setup_time
    counters["rounding"] = ("state" if continuing else "none" if rounding is None
                            else rounding if isinstance(rounding, str) else "matrix")
    counters["setup_cpu_time"] = setup_cpu
    # the estimate before the O(1/ESS) bias correction (2 sum var, ddof=1)
    counters["mean_sq_distance_uncorrected"] = msd_raw
    full = lambda v: _ro(geom.to_full(v))  # noqa: E731
    samples = None
    if keep_samples:
        samples = geom.to_full(np.stack([np.concatenate(c.kept) for c in chs]))
        samples.setflags(write=False)
    st = ChainState(
        method=method, x=_ro(geom.to_full(np.stack([c.x for c in chs]))),
        rng_states=tuple(c.rng.bit_generator.state for c in chs),
        bit_generator=type(chs[0].rng.bit_generator).__name__,
        kernel_params=tuple(dict(c.params) for c in chs),
        T=geom.T, pilot_mean=_ro(geom.to_full(m)), thin=thin, block_samples=block_samples,
        samples_done=chs[0].counter, dim=hull.dim,
    )
    return SampleResult(
        method=method, chains=chains, dim=hull.dim, n_steps=n_samples * thin, n_samples=n_samples,
        mean=full(mom.mean), var=full(mom.var), mean_stderr=full(mean_se),
        mean_sq_distance=msd, mean_sq_distance_stderr=float(se), ess=float(ess), rhat=float(rh),
        converged=converged, stopped_by=stopped_by,
        wall_time=time.perf_counter() - t0, cpu_time=time.process_time() - c0,
        max_eq_residual=float(max(eqs)), min_x=float(min(mins)), observables=obs_res, state=st,
        samples=samples, warnings=tuple(warn_msgs), counters=counters,
    )


def _ro(a):
    a = np.array(a, dtype=np.float64, copy=True)
    a.setflags(write=False)
    return a
