"""Burn-in: discard the first samples, doubling while the chains disagree.

:func:`run_burn_in` runs phases of burn-in, each ending with the split R-hat
of the trace ``g = |x - m|^2`` over the phase's later half; whether to double
and run on is the pure :func:`burn_in_verdict` of what the phase measured.
With ``rounding="pilot"`` the first half of every phase refits the rounding
map (:func:`_pilot_phases`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from . import diagnostics as dg
from .chains import Runner, add_counters, collect_cap
from .geometry import SamplerGeometry
from .options import SampleOptions
from .rounding import rounding_matrix
from .starts import Start

__all__ = ["BurnIn", "run_burn_in", "burn_in_verdict", "PILOT_ROUNDS", "BURN_RHAT", "MAX_BURN_DOUBLINGS",
           "BURN_BUDGET_SHARE"]

#: phases of the first half of burn-in with rounding="pilot" (map refitted after each)
PILOT_ROUNDS = 3
#: adaptive default burn-in: double while the R-hat of g over the last burn-in
#: phase is at least BURN_RHAT, at most MAX_BURN_DOUBLINGS times (<= 2^8 x 200 sweeps)
BURN_RHAT = 1.05
MAX_BURN_DOUBLINGS = 8
#: with a time budget the burn-in ends at this share of the budget left after set-up
BURN_BUDGET_SHARE = 0.5


@dataclass
class BurnIn:
    """What burn-in did: the rounding map and pilot mean it fitted, and its record."""

    geom: SamplerGeometry
    m: np.ndarray               # centre of the trace g (free coordinates)
    stopped_by: str             # "rhat", "burn_in", "max_doublings", "time_budget" or "none"
    rhat: float                 # R-hat of g over the last burn-in phase
    planned: int                # kept samples per chain planned (all phases)
    wall: float
    cpu: float
    counters: dict              # kernel counters of burn-in, summed over chains
    rate: float                 # kept samples per wall second, all chains
    warnings: list = field(default_factory=list)


def burn_in_verdict(*, cut: bool, adaptive: bool, agreed: bool, late: bool, doublings: int) -> str | None:
    """Why burn-in ends after a phase, or None to double it and run on.

    ``cut``: the time budget interrupted the phase; ``adaptive``: the default
    burn-in (doubles until the chains agree, ``agreed``: R-hat of g over the
    phase below ``BURN_RHAT``); ``late``: the burn-in deadline has passed;
    ``doublings``: doublings done so far.

    Examples
    --------
    >>> burn_in_verdict(cut=False, adaptive=True, agreed=False, late=False, doublings=2) is None
    True
    >>> burn_in_verdict(cut=False, adaptive=True, agreed=True, late=False, doublings=2)
    'rhat'
    """
    if cut or (adaptive and not agreed and late):
        return "time_budget"
    if not adaptive:
        return "burn_in"
    if agreed:
        return "rhat"
    if doublings >= MAX_BURN_DOUBLINGS:
        return "max_doublings"
    return None


def _pool_append(parts: list, X: np.ndarray) -> None:
    """Add one phase's samples to a chain's pilot pool, halving it (every 2nd row) beyond the cap."""
    parts.append(X)
    rows = sum(p.shape[0] for p in parts)
    if rows > collect_cap(X.shape[1]):
        parts[:] = [np.concatenate(parts)[::2].copy()]


def _later_half(parts):
    """The later half of the rows of a list of ``(k_i, n)`` arrays."""
    X = np.concatenate(parts)
    return X[X.shape[0] // 2:]


def _pilot_phases(chs, geom, n, pool, phase, late):
    """``PILOT_ROUNDS`` short phases of ``n`` samples in all, refitting the pilot map after each.

    Each phase moves in the map fitted to the previous one, so a chain that
    first crawled along a needle-like polytope gets better-aligned directions
    each time; each fit uses the later half of all burn-in samples so far
    (per chain, ``pool``).  Returns ``(chains, geom, cut)``.
    """
    sizes = [n // PILOT_ROUNDS + (1 if i < n % PILOT_ROUNDS else 0) for i in range(PILOT_ROUNDS)]
    cut = False
    for ik, nk in enumerate(s for s in sizes if s > 0):
        if ik and late():
            cut = True
            break
        chs = phase(chs, nk, geom)
        cut = cut or any(c.walker.interrupted for c in chs)
        Ys = [c.acc.take_collected() for c in chs]
        for pl, Yc in zip(pool, Ys):
            _pool_append(pl, Yc)
        Y = np.concatenate([_later_half(pl) for pl in pool])
        if Y.shape[0] >= 2:
            geom = geom.with_rounding(rounding_matrix(geom, "pilot", samples=Y))
        for c, Yc in zip(chs, Ys):
            c.walker.counter = 0
            # tail fallback if the budget ends burn-in right here
            c.acc.last_collected = Yc
    return chs, geom, cut


def _close_phase(chs, pool, geom) -> list:
    """End a burn-in phase: the later half of every chain's samples, chains re-synced."""
    tails = []
    for ic, c in enumerate(chs):
        Xc = c.acc.take_collected()
        if Xc is not None:
            if pool is not None:
                _pool_append(pool[ic], Xc)
        elif c.acc.last_collected is not None and c.acc.last_collected.shape[0]:
            Xc = c.acc.last_collected
        else:
            Xc = c.walker.x[None]
        c.acc.last_collected = None
        tails.append(Xc[Xc.shape[0] // 2:])
        c.walker.counter = 0
        c.walker.resync(geom)
    return tails


def _tails_rhat(tails, m) -> float:
    """R-hat of g = |x - m|^2 over the equal-length ends of the chains' tails (nan below 4)."""
    k = min(t.shape[0] for t in tails)
    if k < 4:
        return float("nan")
    G = np.array([((t[-k:] - m) ** 2).sum(axis=1) for t in tails])
    with np.errstate(invalid="ignore", divide="ignore"):
        return dg.rhat(G)


def _burn_in_warning(verdict, chs, *, adaptive, agreed, rhat, planned, thin, time_budget, setup_time):
    done = min(c.walker.burn_samples for c in chs) * thin
    if verdict == "time_budget" and adaptive and not agreed:
        return (f"burn-in stopped by the time budget after {done} "
                f"steps per chain (share {BURN_BUDGET_SHARE:g} of the {time_budget:g} s budget after "
                f"{setup_time:.3g} s of set-up) with the chains still disagreeing (R-hat of g over "
                f"its last phase {rhat:.3f}, need < {BURN_RHAT})")
    if verdict == "time_budget":
        return f"burn-in cut short by the time budget: {done} of {planned * thin} planned steps per chain"
    if verdict == "max_doublings":
        return (f"burn-in stopped after {planned * thin} steps per chain with the chains still "
                f"disagreeing (R-hat of g over its last phase {rhat:.3f} >= {BURN_RHAT})")
    return None


def run_burn_in(start: Start, opts: SampleOptions, runner: Runner, *, t0: float,
                setup_time: float) -> tuple[list, BurnIn]:
    """Discard ``start.burn_steps`` steps per chain (doubled while the chains disagree).

    The default burn-in adapts: it doubles until the chains agree on the
    trace g over its last phase (split R-hat < ``BURN_RHAT``), within
    ``MAX_BURN_DOUBLINGS``; with ``rounding="pilot"`` the first half of every
    phase refits the rounding map (:func:`_pilot_phases`).  A ``deadline``
    (``BURN_BUDGET_SHARE`` of the time budget left after set-up, the call
    having started at ``t0``) ends it, each chain at its share of the time
    left and at a block boundary.  The kernels adapt after every burn-in block.

    Returns the chains and the :class:`BurnIn` record.
    """
    chs, geom, m, thin = start.chains, start.geom, start.m, start.thin
    deadline = None
    if opts.time_budget is not None:
        deadline = t0 + setup_time + BURN_BUDGET_SHARE * max(0.0, opts.time_budget - setup_time)
    adaptive = opts.burn_in is None and not opts.continuing
    pilot = isinstance(opts.rounding, str) and opts.rounding == "pilot" and not opts.continuing
    nb = math.ceil(start.burn_steps / thin) if start.burn_steps else 0
    tb0, cb0 = time.perf_counter(), time.process_time()
    planned, rhat, doublings = 0, float("nan"), 0
    verdict = "burn_in" if nb else "none"
    msgs = []
    pool = [[] for _ in chs]  # burn-in samples per chain (pilot fits)

    def phase(chs_, n_, geom_):
        return runner.run(chs_, geom_, opts.method, n_, thin, start.block_samples, None, burn=True,
                          deadline=deadline)

    def late():
        return deadline is not None and time.perf_counter() >= deadline

    while nb:
        cut, n_rest = False, nb
        if pilot:
            chs, geom, cut = _pilot_phases(chs, geom, max(1, nb // 2), pool, phase, late)
            n_rest = nb - max(1, nb // 2)
        if n_rest and not (cut and late()):
            chs = phase(chs, n_rest, geom)
            cut = cut or any(c.walker.interrupted for c in chs)
        planned += nb
        tails = _close_phase(chs, pool if pilot else None, geom)
        if not opts.continuing:
            m = np.concatenate(tails).mean(axis=0)
        rhat = _tails_rhat(tails, m)
        agreed = rhat < BURN_RHAT
        verdict = burn_in_verdict(cut=cut, adaptive=adaptive, agreed=agreed,
                                  late=adaptive and not agreed and late(), doublings=doublings)
        if verdict is not None:
            msg = _burn_in_warning(verdict, chs, adaptive=adaptive, agreed=agreed, rhat=rhat, planned=planned,
                                   thin=thin, time_budget=opts.time_budget, setup_time=setup_time)
            msgs += [msg] if msg else []
            break
        doublings += 1
        nb = 2 * nb
    wall, cpu = time.perf_counter() - tb0, time.process_time() - cb0
    counters = {}
    for c in chs:
        add_counters(counters, c.walker.counters)
        c.walker.counters = {}
    rate = sum(c.walker.burn_samples for c in chs) / wall if wall > 0 else 0.0
    m = np.asarray(geom.center, dtype=np.float64) if m is None else m
    return chs, BurnIn(geom=geom, m=m, stopped_by=verdict, rhat=rhat, planned=planned, wall=wall, cpu=cpu,
                       counters=counters, rate=rate, warnings=msgs)
