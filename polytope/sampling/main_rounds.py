"""Main rounds: kept samples in rounds until a stopping rule holds.

Each round's length, and whether the run stops, is the pure
:func:`next_round_size` of measured numbers (samples done, relative error,
ESS, R-hat, elapsed time, rate); :func:`first_round_size` and
:func:`sample_cap` size the start.  The memory of the kept samples is known
in advance and checked before it is taken (:func:`check_memory`,
:func:`check_kept_fits`).
"""

from __future__ import annotations

import math
import time

import numpy as np

from polytope import memory

from .burn_in import BurnIn
from .chains import Halving, Runner, trace_rows
from .estimates import ESS_MIN, RHAT_MAX, estimates, finalize_observables, target_rel_error
from .geometry import SamplerGeometry
from .observables import BatchMeans, Moments
from .options import BUILTIN_TARGETS, SampleOptions
from .starts import Start

__all__ = ["run_main_rounds", "sample_cap", "first_round_size", "next_round_size", "keep_cost",
           "kept_bytes", "kept_rows", "check_kept_fits", "check_memory", "DEFAULT_SAMPLES",
           "FIRST_ROUND_SHARE", "LAST_ROUND_SHARE", "MIN_FIRST_ROUND"]

#: default number of kept samples (per chain)
DEFAULT_SAMPLES = 1000
#: with a time budget the first main round aims at this share of the time
#: left (at the burn-in's rate): a tuned kernel may be slower per step
FIRST_ROUND_SHARE = 0.125
#: with a time budget a main round aims at most at this share of the time left
LAST_ROUND_SHARE = 0.5
#: smallest first main round (kept samples per chain): R-hat and ESS need >= 4
MIN_FIRST_ROUND = 4


# --------------------------------------------------------------------------
# memory known in advance
# --------------------------------------------------------------------------
def kept_bytes(chains: int, n_samples: int, n_free: int, n: int) -> float:
    """Bytes that keeping ``n_samples`` samples per chain needs.

    Every chain's store of full-length rows (``n`` doubles per sample) plus
    the result's ``(chains, n_samples, n)`` array, which is copied from
    them.  ``n_free`` (the coordinates that move) does not change it.

    Examples
    --------
    >>> kept_bytes(4, 1000, 2500, 2600) / 1e6
    166.4
    """
    return 16.0 * chains * n_samples * n


def kept_rows(opts: SampleOptions, max_samples: int | None) -> int | None:
    """Rows a chain's store of kept samples holds at most (None: all, length not known).

    Examples
    --------
    >>> o = SampleOptions("chr", 4, 2, None, None, None, None, None, "L", (), None, None, None, False, 1,
    ...                   False, max_keep=500)
    >>> kept_rows(o, 300), kept_rows(o, None), kept_rows(o, 10**6)
    (300, 500, 500)
    """
    if opts.max_keep is None:
        return max_samples
    return opts.max_keep if max_samples is None else min(opts.max_keep, max_samples)


def check_kept_fits(opts: SampleOptions, geom: SamplerGeometry, n_samples: int, when: str) -> None:
    """Raise ``MemoryLimitError`` before keeping ``n_samples`` per chain that would not fit."""
    if not opts.keeps:
        return
    how = "keep_samples=True" if opts.max_keep is None else f"max_keep={opts.max_keep}"
    memory.check_fits(
        f"kept samples ({how}: {opts.chains} chains x {n_samples} samples x n = {geom.n}, {when})",
        kept_bytes(opts.chains, n_samples, geom.n_free, geom.n),
        hint="keep_samples=False streams every estimate and observable in O(chains x n) memory; "
             "or keep a bounded, evenly spread subset (max_keep), or fewer samples (n_steps, thin)")


def check_memory(start: Start, opts: SampleOptions) -> None:
    """What is known before burn-in: the kept samples of a run of known length or ``max_keep``.

    Streaming estimates, observables and diagnostics take ``O(chains x n)``
    memory (bounded traces and burn-in collections, :mod:`.chains`); the
    dense projector of the billiard walk is checked by its ``prepare``.
    Runs sized by ``time_budget`` / ``target_rel_error`` that keep every
    sample are checked before each round instead (:func:`run_main_rounds`).
    """
    adaptive = opts.time_budget is not None or opts.target_rel_error is not None
    if adaptive and opts.max_keep is None:
        return
    rows = kept_rows(opts, sample_cap(opts.n_steps, start.thin, opts.time_budget, opts.target_rel_error))
    check_kept_fits(opts, start.geom, rows, "at most, whatever the run length" if adaptive else "the whole run")


# --------------------------------------------------------------------------
# sizing decisions: pure functions of measured numbers
# --------------------------------------------------------------------------
def sample_cap(n_steps: int | None, thin: int, time_budget: float | None,
               target_rel_error: float | None) -> int | None:
    """Kept samples per chain the main phase may take at most (None: no cap).

    Examples
    --------
    >>> sample_cap(1000, 3, None, None), sample_cap(None, 3, None, None), sample_cap(None, 3, 5.0, None)
    (334, 1000, None)
    """
    if n_steps is not None:
        return math.ceil(n_steps / thin) if n_steps else 0
    if time_budget is None and target_rel_error is None:
        return DEFAULT_SAMPLES
    return None


def first_round_size(*, block_samples: int, max_samples: int | None, adaptive: bool,
                     time_left: float | None = None, burn_rate: float = 0.0) -> int:
    """Kept samples per chain of the first main round.

    Without a stopping rule (``adaptive`` False) it is the whole cap.  Else
    a short round (8 to 256 samples, at most one block); with a time budget
    at most ``FIRST_ROUND_SHARE`` of ``time_left`` (seconds) at the
    burn-in's ``burn_rate`` (samples per second), since a round cannot be
    interrupted, and never fewer than ``MIN_FIRST_ROUND``.

    Examples
    --------
    >>> first_round_size(block_samples=1000, max_samples=500, adaptive=False)
    500
    >>> first_round_size(block_samples=1000, max_samples=None, adaptive=True, time_left=1.0, burn_rate=100.0)
    12
    """
    if max_samples is not None and not adaptive:
        return max_samples
    first = max(8, min(block_samples, 256))
    if time_left is not None and burn_rate > 0:
        first = min(first, max(MIN_FIRST_ROUND, int(FIRST_ROUND_SHARE * time_left * burn_rate)))
    if max_samples is not None:
        first = min(first, max_samples)
    return first


def next_round_size(done: int, *, rel: float = np.inf, ess: float = 0.0, rhat: float = np.nan,
                    converged: bool = False, elapsed: float = 0.0, rate: float = 1.0,
                    max_samples: int | None = None, time_budget: float | None = None,
                    target_rel_error: float | None = None) -> tuple[int, str | None]:
    """Kept samples per chain of the next main round, or 0 and why the run stops.

    Parameters
    ----------
    done : int
        Kept samples per chain so far.
    rel : float
        Relative standard error of the target (inf when not measured).
    ess, rhat : float
        Bulk ESS and R-hat of the trace g (0 and nan when not measured).
    converged : bool
        ``rhat < RHAT_MAX and ess >= ESS_MIN``.
    elapsed : float
        Seconds since the call started.
    rate : float
        Kept samples per chain and second of the last round.
    max_samples : int, optional
        Cap on ``done`` (:func:`sample_cap`).
    time_budget, target_rel_error : float, optional
        The stopping rules of :func:`sample`.

    Returns
    -------
    size : int
        ``>= 1``, or 0 when the run stops.
    stopped_by : str or None
        ``"n_steps"``, ``"target_rel_error"`` or ``"time_budget"`` when it stops.

    Notes
    -----
    Without a rule the run stops at the cap.  With ``target_rel_error`` the
    next round is sized from what is missing (error ~ 1/sqrt(n), ESS ~ n),
    growing by at least 25 % and at most 4x per round; otherwise it doubles
    the run.  With ``time_budget`` a round, which cannot be interrupted, aims
    at ``LAST_ROUND_SHARE`` of the time left, so that a machine slowing down
    by up to ``1 / LAST_ROUND_SHARE`` during the round still ends in time
    (rounds too small to matter use all of it).

    Examples
    --------
    >>> next_round_size(1000, max_samples=1000)
    (0, 'n_steps')
    >>> next_round_size(100, rel=0.04, ess=500.0, rhat=1.001, converged=True, target_rel_error=0.02)
    (330, None)
    >>> next_round_size(100, elapsed=9.0, rate=50.0, time_budget=10.0)
    (25, None)
    """
    adaptive = time_budget is not None or target_rel_error is not None
    reached = max_samples is not None and done >= max_samples
    if reached and not adaptive:
        return 0, "n_steps"
    if target_rel_error is not None and converged and rel <= target_rel_error:
        return 0, "target_rel_error"
    if reached:
        return 0, "n_steps"
    if time_budget is not None and elapsed >= time_budget:
        return 0, "time_budget"
    nxt = max(done, 8)  # geometric growth by default
    if target_rel_error is not None:
        need = []
        if np.isfinite(rel) and rel > target_rel_error:
            need.append(done * ((rel / target_rel_error) ** 2 - 1) * 1.1)
        if ess < ESS_MIN:
            need.append(done * (ESS_MIN / max(ess, 1.0) - 1) * 1.1)
        if not (rhat < RHAT_MAX):
            need.append(done * 0.5)
        if need:
            nxt = int(min(4 * done, max(max(need), done / 4, 8)))
    if time_budget is not None:
        left = (time_budget - elapsed) * rate
        if left < 1:
            return 0, "time_budget"
        cap = left if left <= 2 * MIN_FIRST_ROUND else LAST_ROUND_SHARE * left
        nxt = min(nxt, max(1, int(cap)))
    if max_samples is not None:
        nxt = min(nxt, max_samples - done)
    return max(1, nxt), None


def _prepare_main(chs, geom: SamplerGeometry, P, opts: SampleOptions, counter0: int,
                  max_samples: int | None) -> None:
    """Fresh accumulators and stores on every chain, its sample counter back to the run's own."""
    cols = None if geom.free.all() else np.flatnonzero(geom.free)
    for c in chs:
        c.walker.counter = counter0
        c.acc.moments = Moments(geom.n_free)
        c.acc.bm = BatchMeans(geom.n_free)
        c.acc.obs = [o.bind(geom.free, P.n) for o in opts.observables]
        width = 1 + sum(a.trace_width for a in c.acc.obs)
        c.acc.draws = Halving(trace_rows(width), width)
        c.acc.keeper = Halving(kept_rows(opts, max_samples), geom.n) if opts.keeps else None
        c.acc.keep_cols = cols


def keep_cost(chs) -> tuple[float, float]:
    """Seconds that copying the kept samples into the result will take: now, and per further sample.

    Modelled as the time storing them took per row (both write the same
    rows to fresh memory), for every row the result will hold; per further
    sample per chain, a row per chain every ``stride`` samples.
    """
    ks = [c.acc.keeper for c in chs if c.acc.keeper is not None]
    written = sum(k.written for k in ks)
    if not written:
        return 0.0, 0.0
    per_row = sum(k.seconds for k in ks) / written
    full = ks[0].cap is not None and ks[0].k >= ks[0].cap
    return per_row * sum(k.k for k in ks), 0.0 if full else per_row * len(ks) / ks[0].stride


class _Progress:
    """A tqdm bar over the main rounds: seconds against the time budget, else samples
    against the cap; the relative error of the target and R-hat of g as postfix."""

    def __init__(self, opts: SampleOptions, max_samples: int | None, t0: float):
        from tqdm.auto import tqdm

        self.t0, self.timed = t0, opts.time_budget is not None
        if self.timed:
            self.bar = tqdm(total=opts.time_budget, desc=f"sample[{opts.method}]", unit="s",
                            bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} s{postfix}")
        else:
            self.bar = tqdm(total=max_samples, desc=f"sample[{opts.method}]", unit="sample")

    def update(self, done: int, rel: float, rhat: float) -> None:
        now = time.perf_counter() - self.t0
        self.bar.n = min(now, self.bar.total) if self.timed else done
        self.bar.set_postfix_str(f"rel err {rel:.3g}, R-hat {rhat:.4f}", refresh=False)
        self.bar.refresh()

    def close(self) -> None:
        self.bar.close()


def _measure(chs, opts: SampleOptions, done: int):
    """``(rel, ess, rhat, converged)`` of the chains so far (inf, 0, nan, False below 4 samples)."""
    if done < 4:
        return np.inf, 0.0, float("nan"), False
    est = estimates([c.acc for c in chs])
    obs_res = finalize_observables([c.acc for c in chs], opts.observables) if opts.target not in BUILTIN_TARGETS else {}
    return target_rel_error(opts.target, est.msd, est.se, obs_res), est.ess, est.rhat, est.converged


def run_main_rounds(P, chs, start: Start, burn: BurnIn, opts: SampleOptions, runner: Runner, *,
                    t0: float) -> tuple[list, str]:
    """Run rounds of kept samples until a stopping rule holds; returns ``(chains, stopped_by)``.

    The estimates use only these samples (fresh accumulators on every chain).
    With ``keep_samples`` (and no ``max_keep``) every round is first
    checked against the memory limit (``MemoryLimitError`` before it runs,
    naming the estimate).  Within a time budget the copy of the kept
    samples into the result is reserved for (:func:`keep_cost`).
    """
    thin, block_samples = start.thin, start.block_samples
    max_samples = sample_cap(opts.n_steps, thin, opts.time_budget, opts.target_rel_error)
    _prepare_main(chs, burn.geom, P, opts, start.counter0, max_samples)
    left = None if opts.time_budget is None else opts.time_budget - (time.perf_counter() - t0)
    r = first_round_size(block_samples=block_samples, max_samples=max_samples,
                         adaptive=opts.time_budget is not None or opts.target_rel_error is not None,
                         time_left=left, burn_rate=burn.rate)
    done = 0
    bar = _Progress(opts, max_samples, t0) if opts.progress else None
    try:
        while True:
            if r > 0:
                if opts.max_keep is None:
                    check_kept_fits(opts, burn.geom, done + r, f"after the next round of {r}")
                ts = time.perf_counter()
                chs = runner.run(chs, burn.geom, opts.method, r, thin, block_samples, burn.m,
                                 keep=opts.keeps)
                dt = time.perf_counter() - ts
                done += r
            rel, ess, rh, conv = np.inf, 0.0, float("nan"), False
            if opts.target_rel_error is not None or bar is not None:
                rel, ess, rh, conv = _measure(chs, opts, done)
            if bar is not None:
                bar.update(done, rel, rh)
            reserve, per_sample = keep_cost(chs)
            sec_per = dt / r if r > 0 else 1.0
            r, stopped_by = next_round_size(
                done, rel=rel, ess=ess, rhat=rh, converged=conv,
                elapsed=time.perf_counter() - t0 + reserve, rate=1.0 / max(sec_per + per_sample, 1e-9),
                max_samples=max_samples, time_budget=opts.time_budget, target_rel_error=opts.target_rel_error)
            if stopped_by is not None:
                break
    finally:
        if bar is not None:
            bar.close()
    return chs, stopped_by
