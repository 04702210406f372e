"""The sampling driver: :func:`sample`, composed of named phases.

``sample`` runs :func:`validate_options` (one frozen :class:`SampleOptions`)
-> :func:`start_chains` (geometry, rounding, start points, generators, kernel
options resolved) -> :func:`check_memory` -> :func:`run_burn_in` ->
:func:`run_main_rounds` (each round sized by the pure
:func:`next_round_size`) -> :func:`assemble_result`.  Kernels only move one
chain (``kernels/base.py``); :mod:`polytope.sampling.chains` advances chains
in blocks, serially or in processes.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from polytope import memory
from polytope.validation import check_scalar, readonly
from polytope.errors import (
    ConvergenceWarning,
    InfeasiblePolytopeError,
    SamplingError,
    StartPointError,
)

from . import diagnostics as dg
from .chains import Accumulators, Chain, Halving, WalkerState, Runner, add_counters, collect_cap, trace_rows
from .estimates import (ESS_MIN, RHAT_MAX, conservative_se, estimates, finalize_observables,
                        inf_errors, target_rel_error)
from .geometry import SamplerGeometry, build_geometry, check_dense_basis_fits
from .kernels import KERNELS
from .observables import OBSERVABLE_TYPES, BatchMeans, Moments, pooled_batch_stderr
from .result import ChainState, SampleResult
from .rounding import rounding_matrix

__all__ = ["sample", "dispersed_starts", "validate_options", "SampleOptions", "start_chains",
           "run_burn_in", "burn_in_verdict", "run_main_rounds", "sample_cap", "first_round_size",
           "next_round_size", "assemble_result", "kept_bytes", "kept_rows", "check_kept_fits", "check_rng"]

#: flops of kernel work per driver block; blocks are the unit of re-sync,
#: time checks and observable updates.
BLOCK_WORK = 2e8
#: re-sync at least every this many steps: incremental updates drift off the
#: hull by ~1e-16 |x| per step as a random walk, i.e. ~1e-13 after 1e6 steps.
MAX_BLOCK_STEPS = 1 << 20
#: memory of one block's output buffer (doubles)
MAX_BLOCK_DOUBLES = 1 << 21
#: default numbers of kept samples (per chain)
DEFAULT_BURN_SAMPLES = 200
DEFAULT_SAMPLES = 1000
#: default number of chains of a fresh run
DEFAULT_CHAINS = 4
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
#: with a time budget the burn-in ends at this share of the budget left after set-up
BURN_BUDGET_SHARE = 0.5
#: with a time budget the first main round aims at this share of the time
#: left (at the burn-in's rate): a tuned kernel may be slower per step
FIRST_ROUND_SHARE = 0.125
#: with a time budget a main round aims at most at this share of the time left
LAST_ROUND_SHARE = 0.5
#: smallest first main round (kept samples per chain): R-hat and ESS need >= 4
MIN_FIRST_ROUND = 4
BUILTIN_TARGETS = ("mean_sq_distance", "L")


# --------------------------------------------------------------------------
# validation
# --------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class SampleOptions:
    """The arguments of :func:`sample`, validated (see its Parameters).

    ``method`` is resolved (never ``"auto"``) and ``chains`` is a number;
    ``state`` is a :class:`ChainState` to continue (None for a fresh run) and
    ``starts`` the user's start points ``(chains, n)`` (None: dispersed).
    """

    method: str
    chains: int
    dim: int
    n_steps: int | None
    burn_in: int | None
    thin: int | None
    time_budget: float | None
    target_rel_error: float | None
    target: str
    observables: tuple
    rounding: object
    state: ChainState | None
    starts: np.ndarray | None
    keep_samples: bool
    jobs: int
    progress: bool
    options: dict = field(default_factory=dict)
    max_keep: int | None = None

    @property
    def continuing(self) -> bool:
        return self.state is not None

    @property
    def keeps(self) -> bool:
        """Whether kept samples are returned (``keep_samples`` or ``max_keep``)."""
        return self.keep_samples or self.max_keep is not None

    @property
    def rounding_name(self) -> str:
        """How the directions are rounded, as ``counters["rounding"]`` reports it."""
        if self.continuing:
            return "state"
        if self.rounding is None:
            return "none"
        return self.rounding if isinstance(self.rounding, str) else "matrix"


def _check_observables(observables, target: str) -> tuple:
    specs = tuple(observables or ())
    for o in specs:
        if not isinstance(o, OBSERVABLE_TYPES):
            raise SamplingError(f"observables: expected LabelHistogram, LabelMean or Threshold; got {o!r}")
    names = [o.name for o in specs]
    if len(set(names)) != len(names):
        raise SamplingError(f"observables: names must be unique; got {names}")
    if target not in BUILTIN_TARGETS:
        allowed = [o.name for o in specs if not hasattr(o, "edges")]
        if target not in allowed:
            raise SamplingError(
                f"target must be 'mean_sq_distance', 'L' or the name of a LabelMean/Threshold "
                f"observable {allowed}; got {target!r}"
            )
    return specs


def _check_rounding(rounding):
    if isinstance(rounding, str):
        if rounding not in ("pilot", "ellipsoid", "dikin"):
            raise SamplingError(f"rounding must be None, 'pilot', 'ellipsoid', 'dikin' or a (D, D) array; "
                                f"got {rounding!r}")
        return rounding
    if rounding is None:
        return None
    try:
        return readonly(np.array(rounding, dtype=np.float64))
    except (TypeError, ValueError) as e:
        raise SamplingError(f"rounding must be None, 'pilot', 'ellipsoid', 'dikin' or a (D, D) array; "
                            f"got {type(rounding).__name__}") from e


def _check_state(state: ChainState, P, dim: int, method: str, chains, thin) -> None:
    """A continued state must match the polytope and the explicit arguments."""
    if method not in ("auto", state.method):
        raise SamplingError(f"method={method!r} differs from the state's method {state.method!r}")
    if chains is not None and chains != state.chains:
        raise SamplingError(f"chains={chains} differs from the state's {state.chains} chains "
                            "(leave chains=None to continue all of them)")
    if thin is not None and thin != state.thin:
        raise SamplingError(f"thin={thin} differs from the state's thin={state.thin}")
    if state.x.ndim != 2 or state.x.shape[1] != P.n or state.dim != dim:
        raise StartPointError(
            f"state: chain state for n={state.x.shape[-1]}, dim={state.dim} does not match "
            f"the polytope (n={P.n}, dim={dim})"
        )
    per_chain = {"rng_states": state.rng_states, "kernel_params": state.kernel_params,
                 "kernel_states": state.kernel_states}
    for name, v in per_chain.items():
        if len(v) != state.chains:
            raise SamplingError(f"state: {name} holds {len(v)} entries for {state.chains} chains")


def _check_starts(state, n: int, chains: int) -> np.ndarray:
    Xs = np.asarray(state, dtype=np.float64)
    if Xs.ndim == 1:
        Xs = np.broadcast_to(Xs, (chains, Xs.size))
    if Xs.shape != (chains, n):
        raise StartPointError(f"state: start points must have shape ({n},) or ({chains}, {n}); got {Xs.shape}")
    return Xs


def _no_basis(hull) -> bool:
    """Whether the hull has no dense basis (a large polytope: x-space geometry only)."""
    return getattr(hull, "basis", None) is None


def _needs_basis(method: str, rounding, state=None) -> bool:
    """Whether the sampler moves along an orthonormal basis of the hull or uses a rounding map."""
    T = getattr(state, "T", None)
    return bool(KERNELS[method].needs_basis or rounding is not None or T is not None)


def _check_basis_needs(hull, method: str, rounding, state=None) -> None:
    """On a hull without a basis, check that the basis a method or rounding needs fits memory.

    The basis is then computed on demand (:func:`~polytope.sampling.geometry.dense_basis`);
    one that cannot fit is refused here, before any sampling, naming what asked for it.
    """
    if not _no_basis(hull) or hull.dim < 1 or not _needs_basis(method, rounding, state):
        return
    what = f"method={method!r}" if KERNELS[method].needs_basis else "a rounding map"
    check_dense_basis_fits(hull, what)


def check_rng(rng) -> None:
    """Refuse an ``rng`` that cannot seed the chains' generators, naming what to pass.

    The chains' generators are spawned from ``numpy.random.default_rng(rng)``,
    which takes None, an int seed, a ``SeedSequence``, a ``BitGenerator``
    or a ``Generator``; a legacy ``RandomState`` has no spawnable seed.

    Examples
    --------
    >>> check_rng(np.random.RandomState(0))  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    polytope.errors.SamplingError: rng: a legacy numpy.random.RandomState ...; pass numpy.random.default_rng(seed) ...
    """
    if isinstance(rng, np.random.RandomState):
        raise SamplingError("rng: a legacy numpy.random.RandomState cannot seed the chains' generators; "
                            "pass numpy.random.default_rng(seed) or an int seed")
    try:
        np.random.default_rng(rng)
    except (TypeError, ValueError) as e:
        raise SamplingError(f"rng must be None, an int seed >= 0, a numpy.random.SeedSequence or a "
                            f"numpy.random.Generator (numpy.random.default_rng(seed)); got {rng!r}") from e


def validate_options(P, method="auto", *, chains=None, n_steps=None, burn_in=None, thin=None,
                     time_budget=None, target_rel_error=None, target="mean_sq_distance",
                     observables=(), rounding=None, state=None, keep_samples=False, max_keep=None,
                     jobs=1, progress=False, options=None) -> SampleOptions:
    """Check the arguments of :func:`sample` once; return them as a frozen record.

    Computes the affine hull of ``P`` (its dimension, and whether it has a
    dense basis, decide ``"auto"``).

    Raises
    ------
    SamplingError
        A bad argument (named in the message, with what was received), an
        explicit ``chains`` / ``thin`` / ``method`` that disagrees with the
        continued ``state``, or a method or rounding that needs a basis of
        the hull when it has none (large polytopes: use ``"billiard"``).
    StartPointError
        Start points or a chain state of the wrong shape.
    InfeasiblePolytopeError
        ``P`` is empty.
    """
    ints = {name: check_scalar(name, v, kind="int", lo=lo, allow_none=name != "jobs", error=SamplingError)
            for name, v, lo in (("chains", chains, 1), ("n_steps", n_steps, 0), ("burn_in", burn_in, 0),
                                ("thin", thin, 1), ("jobs", jobs, 1), ("max_keep", max_keep, 1))}
    if not (hasattr(P, "hull") and hasattr(P, "A") and hasattr(P, "b")):
        raise SamplingError(f"P must be a polytope.Polytope; got {type(P).__name__}")
    reals = {name: check_scalar(name, v, kind="float", lo=0.0, lo_open=True, allow_none=True,
                                error=SamplingError)
             for name, v in (("time_budget", time_budget), ("target_rel_error", target_rel_error))}
    specs = _check_observables(observables, target)
    rounding = _check_rounding(rounding)
    options = dict(options or {})
    hull = P.hull
    if hull.empty:
        raise InfeasiblePolytopeError(f"the polytope (n={P.n}) is empty: nothing to sample")
    chains, starts = ints["chains"], None
    if isinstance(state, ChainState):
        _check_state(state, P, hull.dim, method, chains, ints["thin"])
        if options:
            raise SamplingError("options cannot be changed when continuing from a ChainState")
        method, chains = state.method, state.chains
    else:
        chains = DEFAULT_CHAINS if chains is None else chains
        if method == "auto":
            method = "billiard" if ((hull.dim > 50 or _no_basis(hull)) and "billiard" in KERNELS) else "chr"
        if state is not None:
            starts = _check_starts(state, P.n, chains)
        state = None
    if method not in KERNELS:
        raise SamplingError(f"method must be 'auto' or one of {sorted(KERNELS)}; got {method!r}")
    _check_basis_needs(hull, method, rounding, state)
    return SampleOptions(
        method=method, chains=chains, dim=int(hull.dim), n_steps=ints["n_steps"], burn_in=ints["burn_in"],
        thin=ints["thin"], time_budget=reals["time_budget"], target_rel_error=reals["target_rel_error"],
        target=target, observables=specs, rounding=rounding, state=state, starts=starts,
        keep_samples=bool(keep_samples), jobs=ints["jobs"], progress=bool(progress), options=options,
        max_keep=ints["max_keep"],
    )


# --------------------------------------------------------------------------
# start points and chains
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
        res = P.maximize(rng.standard_normal(P.n))
        if res.status.name == "OPTIMAL" and res.x is not None:
            v = np.asarray(res.x, dtype=np.float64)[geom.free]
            out[k] = c + START_FRACTION * (v - c)
        else:  # pragma: no cover - LP failure on a polytope with a centre
            out[k] = c
    out, _ = geom.resync(out)
    return np.maximum(out, 0.0)


def _check_inside(P, geom, X, tol=1e-9) -> np.ndarray:
    """Raise ``StartPointError`` unless every row of ``X (chains, n)`` lies in P; return ``X``."""
    X = np.asarray(X, dtype=np.float64)
    if not np.all(np.isfinite(X)):
        raise StartPointError(f"state: start points must be finite; got {X!r}")
    scale = max(1.0, float(np.max(np.abs(geom.x0))) if geom.n_free else 1.0)
    for k, x in enumerate(X):
        eq, mn = P.residuals(x)
        fixed = float(np.max(np.abs(x[~geom.free]))) if (~geom.free).any() else 0.0
        if eq > tol or mn < -tol * scale or fixed > tol * scale:
            raise StartPointError(
                f"state: start point {k} is outside the polytope: relative equality residual "
                f"{eq:.3g} (tol {tol:g}), min coordinate {mn:.3g} (must be >= {-tol * scale:.3g}), "
                f"max |x| on coordinates fixed to 0: {fixed:.3g}"
            )
    return X


def _check_start_points(P, geom, X) -> np.ndarray:
    """Validate the user's start points ``X (chains, n)``; return them in free coordinates,
    re-synced and moved off the facets."""
    X = _check_inside(P, geom, X)
    Xf, _ = geom.resync(np.ascontiguousarray(X[:, geom.free]))
    Xf = np.maximum(Xf, 0.0)
    # a start exactly on a facet is legal, but at a vertex CHR can be stuck for
    # ever (no coordinate direction enters the vertex cone): move a fraction
    # START_NUDGE of the way toward the Chebyshev centre (strictly inside)
    return np.ascontiguousarray(Xf + START_NUDGE * (geom.center - Xf))


@dataclass
class Start:
    """The chains at the start of burn-in and what stays fixed for the run."""

    geom: SamplerGeometry
    chains: list
    thin: int
    block_samples: int
    m: np.ndarray | None        # centre of the trace g (free coordinates); None: set by burn-in
    counter0: int               # the chains' sample counter after burn-in (block alignment)
    burn_steps: int


def _block_samples(kcls, geom: SamplerGeometry, thin: int) -> int:
    """Kept samples per driver block: ~BLOCK_WORK flops, <= MAX_BLOCK_STEPS steps and
    MAX_BLOCK_DOUBLES of output."""
    steps_blk = BLOCK_WORK / max(1.0, kcls.cost_per_step(geom))
    steps_blk = int(min(MAX_BLOCK_STEPS, max(thin, steps_blk)))
    return max(1, min(steps_blk // thin, MAX_BLOCK_DOUBLES // max(1, geom.n_free)))


def _generators(state: ChainState) -> list:
    out = []
    for st in state.rng_states:
        bg = getattr(np.random, state.bit_generator)()
        bg.state = st
        out.append(np.random.Generator(bg))
    return out


def _processes(opts: SampleOptions) -> int:
    """Processes that run chains (:class:`Runner`): each holds its own kernel arrays."""
    return max(1, min(opts.jobs, opts.chains))


def start_chains(P, opts: SampleOptions, rng) -> Start:
    """Geometry (with the initial rounding map), start points and one generator per chain.

    A continued state brings everything back exactly (points, generators,
    kernel parameters and counters, rounding map, pilot mean, thin, block
    length); a fresh run draws dispersed starts (or checks the user's) and
    spawns the chains' generators from ``rng``.  The kernel options are
    resolved against the geometry by ``Kernel.prepare`` (which raises
    ``MemoryLimitError`` for a dense projector that does not fit).
    """
    geom = build_geometry(P, need_basis=_needs_basis(opts.method, opts.rounding, opts.state))
    kcls = KERNELS[opts.method]
    rng = np.random.default_rng(rng)
    st = opts.state
    if st is not None:
        geom = geom.with_rounding(st.T)
        # the stored points are the chain: checked, then kept bit-exact
        X0 = np.ascontiguousarray(_check_inside(P, geom, st.x)[:, geom.free])
        rngs = _generators(st)
        params = [kcls.prepare(geom, p, processes=_processes(opts)) for p in st.kernel_params]
        kstates = [dict(k) for k in st.kernel_states]
        m = np.asarray(st.pilot_mean, dtype=np.float64)[geom.free]
        thin, block_samples, counter0 = st.thin, st.block_samples, st.samples_done
        burn = 0 if opts.burn_in is None else opts.burn_in
    else:
        if isinstance(opts.rounding, str) and opts.rounding in ("ellipsoid", "dikin"):
            geom = geom.with_rounding(rounding_matrix(geom, opts.rounding))
        elif opts.rounding is not None and not isinstance(opts.rounding, str):
            geom = geom.with_rounding(opts.rounding)
        if opts.starts is not None:
            X0 = _check_start_points(P, geom, opts.starts)
        else:
            X0 = dispersed_starts(P, geom, opts.chains, rng)
        thin = opts.thin if opts.thin is not None else kcls.default_thin(geom)
        rngs = rng.spawn(opts.chains)
        # resolved once here (e.g. the billiard's route, checked against the
        # memory limit), so that every chain and worker runs the same kernel
        resolved = kcls.prepare(geom, opts.options, processes=_processes(opts))
        params = [dict(resolved) for _ in range(opts.chains)]
        kstates = [kcls.init_state() for _ in range(opts.chains)]
        m, counter0 = None, 0
        burn = DEFAULT_BURN_SAMPLES * thin if opts.burn_in is None else opts.burn_in
        block_samples = _block_samples(kcls, geom, thin)
    chs = [Chain(WalkerState(x=np.ascontiguousarray(X0[i].copy()), rng=rngs[i], params=params[i],
                             kstate=kstates[i]), Accumulators())
           for i in range(opts.chains)]
    return Start(geom=geom, chains=chs, thin=thin, block_samples=block_samples, m=m,
                 counter0=counter0, burn_steps=burn)


# --------------------------------------------------------------------------
# burn-in
# --------------------------------------------------------------------------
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
# main rounds: sizing decisions are pure functions of measured numbers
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


def _keep_cost(chs) -> tuple[float, float]:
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
    samples into the result is reserved for (:func:`_keep_cost`).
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
            reserve, per_sample = _keep_cost(chs)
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


# --------------------------------------------------------------------------
# assembling the result
# --------------------------------------------------------------------------
def _point_result(P, opts: SampleOptions, t0: float, c0: float) -> SampleResult:
    """dim == 0: the polytope is one point."""
    x = readonly(np.array(P.hull.x0, dtype=np.float64))
    eq, mn = P.residuals(x)
    z = readonly(np.zeros_like(x))
    return SampleResult(
        method=opts.method, chains=opts.chains, dim=0, n_steps=0, n_samples=1,
        mean=x, var=z, mean_stderr=z, mean_sq_distance=0.0, mean_sq_distance_stderr=0.0,
        ess=float("inf"), rhat=1.0, converged=True, stopped_by="n_steps",
        wall_time=time.perf_counter() - t0, cpu_time=time.process_time() - c0,
        max_eq_residual=eq, min_x=mn, observables={}, state=None,
        samples=np.broadcast_to(x, (opts.chains, 1, x.size)) if opts.keeps else None,
        sample_index=readonly(np.zeros((opts.chains, 1), dtype=np.int64)) if opts.keeps else None,
        warnings=("dim == 0: the polytope is a single point; no sampling was done",),
    )


def _run_counters(chs, burn: BurnIn, opts: SampleOptions, thin: int, msd_raw: float, setup: tuple,
                  hull_route: str) -> dict:
    """Kernel counters summed over chains, and the burn-in and set-up record (``sample`` Notes)."""
    counters = {}
    for c in chs:
        add_counters(counters, c.walker.counters)
    counters["hull_route"] = hull_route
    if "p_build_time" in counters or "p_build_time" in burn.counters:
        counters["p_build_time"] = counters.get("p_build_time", 0.0) + burn.counters.get("p_build_time", 0.0)
    counters["max_resync_correction"] = max(c.walker.max_corr for c in chs)
    counters["burn_in"] = burn.counters
    counters["burn_in_steps"] = min(c.walker.burn_samples for c in chs) * thin
    counters["burn_in_steps_planned"] = burn.planned * thin
    counters["burn_in_rhat"] = burn.rhat
    counters["burn_in_stopped_by"] = burn.stopped_by
    counters["burn_in_time"] = burn.wall
    counters["burn_in_cpu_time"] = burn.cpu
    counters["setup_time"] = setup[0]
    counters["rounding"] = opts.rounding_name
    counters["setup_cpu_time"] = setup[1]
    # the estimate before the O(1/ESS) bias correction (2 sum var, ddof=1)
    counters["mean_sq_distance_uncorrected"] = msd_raw
    return counters


def _kept_samples(chs, geom: SamplerGeometry) -> tuple[np.ndarray, np.ndarray]:
    """The kept samples ``(chains, k, n)`` and their main-phase sample numbers ``(chains, k)``."""
    k = chs[0].acc.keeper.k
    out = np.empty((len(chs), k, geom.n))
    for i, c in enumerate(chs):
        c.acc.keeper.copy_into(out[i])
    index = np.broadcast_to(chs[0].acc.keeper.index, (len(chs), k)).copy()
    return readonly(out), readonly(index)


def _traces(chs, specs) -> tuple[dict, int]:
    """The returned traces ``{name: (chains, n_draws[, n_labels])}`` and their stride."""
    D = np.stack([c.acc.draws.rows for c in chs])
    out, col = {"g": readonly(D[:, :, 0].copy())}, 1
    for spec, acc in zip(specs, chs[0].acc.obs):
        w = acc.trace_width
        if w:
            v = D[:, :, col:col + w] if hasattr(spec, "labels") else D[:, :, col]
            out[spec.name] = readonly(np.ascontiguousarray(v))
            col += w
    return out, int(chs[0].acc.draws.stride)


def _chain_state(chs, geom: SamplerGeometry, opts: SampleOptions, m, thin: int, block_samples: int) -> ChainState:
    return ChainState(
        method=opts.method, x=readonly(geom.to_full(np.stack([c.walker.x for c in chs]))),
        rng_states=tuple(c.walker.rng.bit_generator.state for c in chs),
        bit_generator=type(chs[0].walker.rng.bit_generator).__name__,
        kernel_params=tuple(dict(c.walker.params) for c in chs),
        kernel_states=tuple(dict(c.walker.kstate) for c in chs),
        T=geom.T, pilot_mean=readonly(geom.to_full(m)), thin=thin, block_samples=block_samples,
        samples_done=chs[0].walker.counter, dim=opts.dim,
    )


def assemble_result(P, chs, start: Start, burn: BurnIn, opts: SampleOptions, *, stopped_by: str,
                    t0: float, c0: float, setup: tuple) -> SampleResult:
    """The :class:`SampleResult` of the finished chains (errors inf when not converged).

    ``setup`` is ``(wall, cpu)`` seconds of set-up.  A ``ConvergenceWarning``
    message, if any, is the last entry of the result's ``warnings``.
    """
    geom, thin = burn.geom, start.thin
    est = estimates([c.acc for c in chs])
    n_samples = int(est.moments.count // opts.chains)
    if n_samples < 2:
        raise SamplingError(f"n_steps={opts.n_steps} with thin={thin} gives {n_samples} kept sample(s) "
                            "per chain; need >= 2")
    se = est.se
    mean_se = pooled_batch_stderr([c.acc.bm for c in chs])
    obs_res = finalize_observables([c.acc for c in chs], opts.observables)
    msgs = list(burn.warnings)
    if not est.converged:
        msgs.append(
            f"not converged: R-hat {est.rhat:.4f} (need < {RHAT_MAX}), bulk ESS {est.ess:.0f} (need >= "
            f"{ESS_MIN:.0f}) after {n_samples} samples x {opts.chains} chains; every standard error is "
            f"reported as inf (for mean_sq_distance the ESS-based one would be {se:.3g} and the "
            f"between-chain one {conservative_se([c.acc for c in chs]):.3g}, neither trustworthy): run longer")
        se = np.inf
        mean_se = np.full_like(mean_se, np.inf)
        obs_res = {k: inf_errors(v) for k, v in obs_res.items()}
    res_eq = [P.residuals(geom.to_full(c.walker.x)) for c in chs]
    samples, index = _kept_samples(chs, geom) if opts.keeps else (None, None)
    traces, stride = _traces(chs, opts.observables)

    def full(v):
        return readonly(geom.to_full(v))

    return SampleResult(
        method=opts.method, chains=opts.chains, dim=opts.dim, n_steps=n_samples * thin, n_samples=n_samples,
        mean=full(est.moments.mean), var=full(est.moments.var), mean_stderr=full(mean_se),
        mean_sq_distance=est.msd, mean_sq_distance_stderr=float(se), ess=float(est.ess), rhat=float(est.rhat),
        converged=est.converged, stopped_by=stopped_by,
        wall_time=time.perf_counter() - t0, cpu_time=time.process_time() - c0,
        max_eq_residual=float(max(e for e, _ in res_eq)), min_x=float(min(mn for _, mn in res_eq)),
        observables=obs_res, state=_chain_state(chs, geom, opts, burn.m, thin, start.block_samples),
        samples=samples, sample_index=index, traces=traces, trace_stride=stride, warnings=tuple(msgs),
        counters=_run_counters(chs, burn, opts, thin, est.msd_raw, setup, getattr(P.hull, "route", "dense")),
    )


# --------------------------------------------------------------------------
# the public entry point
# --------------------------------------------------------------------------
def _run(P, opts: SampleOptions, rng, t0: float, c0: float) -> SampleResult:
    """The phases of :func:`sample` after validation (``dim >= 1``)."""
    start = start_chains(P, opts, rng)
    check_memory(start, opts)
    runner = Runner(opts.jobs, opts.chains)
    # everything so far (hull, geometry, start points, worker start-up) is
    # set-up that no budget can shorten: measured and reported
    setup = (time.perf_counter() - t0, time.process_time() - c0)
    try:
        chs, burn = run_burn_in(start, opts, runner, t0=t0, setup_time=setup[0])
        chs, stopped_by = run_main_rounds(P, chs, start, burn, opts, runner, t0=t0)
    finally:
        runner.close()
    return assemble_result(P, chs, start, burn, opts, stopped_by=stopped_by, t0=t0, c0=c0, setup=setup)


def sample(P, method: str = "auto", *, chains: int | None = None, n_steps: int | None = None,
           burn_in: int | None = None, thin: int | None = None,
           time_budget: float | None = None, target_rel_error: float | None = None,
           target: str = "mean_sq_distance", observables=(), rounding=None, state=None,
           keep_samples: bool = False, max_keep: int | None = None, jobs: int = 1,
           progress: bool = False, rng=None, options: dict | None = None) -> SampleResult:
    """Sample a bounded polytope ``{x : A x = b, x >= 0}`` uniformly (MCMC).

    Parameters
    ----------
    P : Polytope
    method : {"auto", "chr", "har", "ball", "billiard", ...}
        A key of ``polytope.sampling.KERNELS``; ``"auto"``: ``"billiard"`` if ``dim > 50``
        or ``hull.basis is None`` (the others refuse it), else ``"chr"``.
    chains : int, optional
        Independent chains (generators spawned from ``rng``).  Default: 4, or
        the continued state's (an explicit other number is an error).
    n_steps : int, optional
        Kernel steps per chain after burn-in (rounded up to a multiple of
        ``thin``); a cap with ``time_budget`` / ``target_rel_error``.
        Default without a stopping rule: 1000 kept samples.
    burn_in : int, optional
        Steps per chain discarded first.  Default for a fresh run: ``200 *
        thin`` steps, doubled (up to 8 times) while the chains disagree (split
        R-hat of g >= 1.05); 0 when continuing.  With ``time_budget`` it ends
        at the latest at half of the budget left after set-up.
    thin : int, optional
        Steps per kept sample; default ``Kernel.default_thin`` (``D`` for
        CHR: one sweep).
    time_budget : float, optional, seconds
        Wall time of the whole call.  Set-up (hull, geometry, start-point
        LPs) cannot be shortened (``counters["setup_time"]``); burn-in gets
        at most half of the rest; the main rounds are sized from the measured
        rate to end near the budget (>= 4 samples per chain).
    target_rel_error : float, optional
        Stop once the relative standard error of ``target`` is at most this
        *and* the run has converged.  Give ``time_budget`` or ``n_steps`` as a
        cap: without one a chain that never mixes runs on.
    target : str
        ``"mean_sq_distance"``, ``"L"`` (= sqrt of it) or the name of a
        ``LabelMean`` / ``Threshold`` observable (max relative error over labels).
    observables : sequence of LabelHistogram | LabelMean | Threshold
    rounding : None, "pilot", "ellipsoid", "dikin" or (D, D) array
        Affine rounding of the directions (:mod:`polytope.sampling.rounding`):
        ``"pilot"`` refits the sample covariance's principal axes in burn-in,
        ``"ellipsoid"`` is the maximum-volume inscribed ellipsoid (D <= 50),
        ``"dikin"`` the Dikin ellipsoid at the analytic centre (no samples
        needed; the route for force spaces near the end of their shear
        interval, benchmarks/near_yield.md).
        Estimates stay in the original coordinates; the map is ``state.T``.
    state : ChainState or array_like, optional
        A ``ChainState`` continues a previous run exactly (generators,
        rounding, kernel parameters and counters, pilot mean); an array
        ``(n,)`` or ``(chains, n)`` gives start points (checked).
    keep_samples : bool
        Also return all kept samples ``(chains, n_samples, n)`` (memory checked first).
    max_keep : int, optional
        Keep at most this many samples per chain (implies keeping), evenly
        spread by thinning by halving (:class:`~.chains.Halving`; numbers in
        ``res.sample_index``); ``2 chains max_keep n`` doubles, checked first.
    jobs : int
        Processes (one BLAS thread each); results are identical to ``jobs=1``.
        A script needs an ``if __name__ == "__main__":`` guard (spawned workers).
    progress : bool
        A tqdm bar per main round: seconds against ``time_budget`` (else
        samples), relative error of ``target`` and R-hat of g (measured).
    rng : None, int seed, SeedSequence or Generator (not a legacy RandomState)
    options : dict, optional
        Kernel options (e.g. ``{"delta": 0.1}`` for the ball walk).

    Returns
    -------
    SampleResult
        Its ``counters`` also hold ``hull_route``, ``billiard_route``, ``p_build_time``.

    Raises
    ------
    InfeasiblePolytopeError, UnboundedPolytopeError, StartPointError, SamplingError, MemoryLimitError

    Notes
    -----
    ``mean_sq_distance`` (``L^2`` of a force space) is ``2 sum_c var^_c``
    with variances free of the ``O(L^2 / ESS)`` low bias of MCMC sample
    variances; its error is ``2 MCSE`` of the mean of ``g = |x - m|^2`` with
    Geyer's initial monotone sequence ESS (Vehtari et al. 2021,
    doi:10.1214/20-BA1221); ``converged = rhat < 1.01 and ess >= 400``, else
    every standard error is ``inf`` and a :class:`ConvergenceWarning` is
    issued.  Derivations: :mod:`polytope.sampling.estimates`.  Re-syncs onto
    the hull follow the chain's own sample counter, so N steps then N more
    equals 2N steps with the same seed.

    Examples
    --------
    The triangle ``{x1 + x2 + x3 = 1, x >= 0}``: each coordinate has mean 1/3.

    >>> import numpy as np
    >>> from polytope import Polytope
    >>> P = Polytope(np.ones((1, 3)), np.ones(1))
    >>> res = sample(P, "chr", n_steps=4000, rng=0)
    >>> res.converged, res.chains, res.dim
    (True, 4, 2)
    >>> bool(np.all(np.abs(res.mean - 1 / 3) < 5 * res.mean_stderr))
    True
    >>> more = sample(P, state=res.state, n_steps=2000)
    >>> more.n_samples
    1000
    """
    t0, c0 = time.perf_counter(), time.process_time()
    check_rng(rng)
    opts = validate_options(P, method, chains=chains, n_steps=n_steps, burn_in=burn_in, thin=thin,
                            time_budget=time_budget, target_rel_error=target_rel_error, target=target,
                            observables=observables, rounding=rounding, state=state,
                            keep_samples=keep_samples, max_keep=max_keep, jobs=jobs, progress=progress,
                            options=options)
    res = _point_result(P, opts, t0, c0) if opts.dim == 0 else _run(P, opts, rng, t0, c0)
    if not res.converged:
        warnings.warn(res.warnings[-1], ConvergenceWarning, stacklevel=2)
    return res
