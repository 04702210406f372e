r"""Range of every coordinate over a polytope: ``min x_j`` and ``max x_j`` by warm-started LPs.

:func:`compute_facet_bounds` is the engine of :meth:`polytope.Polytope.facet_bounds`.
It works on the reduced system of the affine hull (``A_red x_F = b_red``,
``x_F >= 0``, in units of the typical coordinate) and runs

* the maximisations, as chains of warm-started LPs (:func:`_max_chain`),
  each the LP dual of ``max x_j`` in one HiGHS model (:func:`dual_solver`);
* the minimisations that the zeros of the vertices met leave open
  (:func:`_min_chain`), as chains too.

Above a threshold the LPs are split into two independent chains of
interleaved coordinates whatever the number of processes, so that
``jobs=2`` (one chain per process) gives the same LPs, hence bit-identical
results, as ``jobs=1``.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from . import highs
from .validation import readonly
from .errors import NumericalWarning
from .hull import AffineHull
from .lp import LPStatus, solve_lp

__all__ = ["FacetBounds", "compute_facet_bounds", "dual_solver"]

#: Above this many maximisations they are split into this many independent
#: warm-start chains (interleaved coordinates), whatever ``jobs`` is, so that
#: ``jobs=2`` gives bit-identical results to ``jobs=1`` (each chain is the same
#: sequence of LPs in either case). The split costs a few per cent more pivots
#: on one core.
_FACET_CHAINS = 2
_FACET_CHAIN_MIN = 400
#: Minimisations left after pruning run as chains too from this many on (each
#: extra chain's first LP starts from scratch).
_FACET_MIN_CHAIN_MIN = 200


@dataclass(frozen=True, eq=False)
class FacetBounds:
    """Range of every coordinate over P: ``lo[i] = min x_i``, ``hi[i] = max x_i``.

    Attributes
    ----------
    lo, hi : (n,) float
        ``hi`` is inf for a coordinate unbounded above; nan where the LP
        failed (see ``statuses``).
    statuses : (2, n) object array of LPStatus
        ``statuses[0]`` for ``lo``, ``statuses[1]`` for ``hi``; values known
        without an LP (implicit zeros, coordinates seen at 0) count as
        OPTIMAL; None for coordinates not asked for (``indices=``).
    n_lp : int
        LPs actually solved.
    backend : str
    n_pivots : int
        Simplex pivots of all those LPs (backend "highs"; -1 for the others).
    """

    lo: np.ndarray
    hi: np.ndarray
    statuses: np.ndarray
    n_lp: int
    backend: str
    n_pivots: int = -1

    @property
    def width(self) -> np.ndarray:
        """(n,) float: ``hi - lo``."""
        return self.hi - self.lo

    @property
    def ok(self) -> bool:
        """True iff every bound asked for is OPTIMAL."""
        return all(s is LPStatus.OPTIMAL for s in self.statuses.ravel() if s is not None)


def compute_facet_bounds(h: AffineHull, tol: float, backend: str, progress: bool,
                  indices: np.ndarray | None, time_limit: float | None = None,
                  jobs: int = 1) -> FacetBounds:
    """Bounds of the coordinates ``indices`` (default all) of the non-empty polytope of `h`.

    Parameters as :meth:`polytope.Polytope.facet_bounds`; `tol` is the
    polytope's relative tolerance (a coordinate at or below ``tol * scale``
    in a vertex counts as seen at 0, so its minimum is 0).
    """
    n = h.n
    want = np.ones(n, bool)
    if indices is not None:
        want[:] = False
        want[indices] = True
    st = np.full((2, n), LPStatus.OPTIMAL, dtype=object)
    no_pivots = -1 if backend != "highs" else 0
    if h.dim == 0:
        return _masked_bounds(h.x0.copy(), h.x0.copy(), st, 0, backend, want, no_pivots)
    s = h.scale
    fidx = np.flatnonzero(h.free)
    wf = want[fidx]
    deadline = None if time_limit is None else time.perf_counter() + float(time_limit)
    lo_known = h._zero_seen[fidx].copy()          # lo_j = 0 known
    args = (h.A_red, h.b_red / s, np.maximum(h.x0[fidx] / s, 1e-300), tol, backend)
    bar = _progress_bar(2 * int(wf.sum()), int((lo_known & wf).sum())) if progress else None
    pool = _LazyPool(max(1, min(int(jobs), _FACET_CHAINS)) - 1)
    try:
        hi_f, st_hi, n_max, piv_max, solver0 = _maximise(args, np.flatnonzero(wf), lo_known,
                                                         wf, deadline, bar, pool)
        lo_f, st_lo, n_min, piv_min = _minimise(args, np.flatnonzero(wf & ~lo_known), deadline,
                                                bar, pool, solver0)
    finally:
        pool.shutdown()
        if bar is not None:
            bar.close()
    lo, hi = np.zeros(n), np.zeros(n)
    lo[fidx] = lo_f * s
    hi[fidx] = hi_f * s
    st[0, fidx] = st_lo
    st[1, fidx] = st_hi
    # A NUMERICAL status from HiGHS above did not warn (solve_lp was
    # bypassed): say it once here.
    bad = [x for x in st[:, fidx][:, wf].ravel()
           if x not in (LPStatus.OPTIMAL, LPStatus.UNBOUNDED, LPStatus.LIMIT)]
    if bad and backend == "highs":
        warnings.warn(f"facet_bounds: {len(bad)} LPs did not end OPTIMAL/UNBOUNDED "
                      f"(e.g. {bad[0].name}); their bounds are nan", NumericalWarning, stacklevel=3)
    pivots = piv_max + piv_min if backend == "highs" else -1
    return _masked_bounds(lo, hi, st, n_max + n_min, backend, want, pivots)


def _maximise(args, todo, lo_known, wf, deadline, bar, pool):
    """All maximisations, as chains; ``lo_known`` gains the zeros of the vertices met.

    Returns
    -------
    (hi (n_f,) float, statuses (n_f,) object, n_lp, pivots, chain 0's warm solver)
    """
    n_f = wf.size
    hi = np.zeros(n_f)
    st = np.full(n_f, LPStatus.OPTIMAL, dtype=object)
    k = _FACET_CHAINS if todo.size >= _FACET_CHAIN_MIN else 1
    chains = [todo[c::k] for c in range(k)]
    outs, solver0 = _run_chains(_max_chain, args, chains, deadline, bar, pool.get(k))
    n_lp = pivots = 0
    for chain, (hic, names, zseen, nl, pv) in zip(chains, outs):
        hi[chain] = hic
        st[chain] = [LPStatus[x] for x in names]
        newz = zseen & ~lo_known
        lo_known |= zseen
        n_lp += nl
        pivots += pv
        if bar is not None:
            bar.update(int((newz & wf).sum()))
    return hi, st, n_lp, pivots, solver0


def _minimise(args, rest, deadline, bar, pool, solver0):
    """The minimisations not pruned by the zeros of the vertices met, as chains.

    The first chain continues the warm model of the first maximisation chain.

    Returns
    -------
    (lo (n_f,) float, statuses (n_f,) object, n_lp, pivots)
    """
    n_f = args[2].size
    lo = np.zeros(n_f)
    st = np.full(n_f, LPStatus.OPTIMAL, dtype=object)
    if not rest.size:
        return lo, st, 0, 0
    k = _FACET_CHAINS if rest.size >= _FACET_MIN_CHAIN_MIN else 1
    chains = [rest[c::k] for c in range(k)]
    outs, _ = _run_chains(_min_chain, args, chains, deadline, bar, pool.get(k), solver0)
    n_lp = pivots = 0
    for chain, (loc, names, _, nl, pv) in zip(chains, outs):
        lo[chain] = loc
        st[chain] = [LPStatus[x] for x in names]
        n_lp += nl
        pivots += pv      # (the chains counted every coordinate on the bar)
    return lo, st, n_lp, pivots


def _progress_bar(total: int, initial: int):
    from tqdm.auto import tqdm

    return tqdm(total=total, desc="facet bounds", initial=initial)


class _LazyPool:
    """Process pool for the chains after the first, started on the first call that needs one."""

    def __init__(self, workers: int):
        self.workers = workers
        self.executor = None

    def get(self, n_chains: int):
        """The executor (started now if needed) when ``n_chains > 1`` and workers exist."""
        if self.executor is None and self.workers > 0 and n_chains > 1:
            import concurrent.futures as cf
            import multiprocessing as mp

            self.executor = cf.ProcessPoolExecutor(self.workers, mp_context=mp.get_context("spawn"))
        return self.executor

    def shutdown(self) -> None:
        if self.executor is not None:
            self.executor.shutdown()


def _run_chains(fn, args, chains, deadline, bar, pool, solver=None):
    """Run ``fn(*args, chain, ...)`` for every chain; chain 0 here, the others in ``pool``.

    Chain 0 runs in this process (live progress, and it returns its warm
    solver, continued by the next phase; ``solver`` is the warm solver it
    starts from, if any); chains 1.. start from fresh models, in ``pool`` if
    given, else here one after the other -- the same LPs either way, so
    ``jobs=2`` is bit-identical to ``jobs=1``.

    Returns
    -------
    (outs, solver0) : list of ``fn``'s results (one per chain), chain 0's solver
    """
    outs = [None] * len(chains)
    futs = {}
    if pool is not None:
        rem = None if deadline is None else deadline - time.perf_counter()
        futs = {c: pool.submit(fn, *args, chains[c], rem, None) for c in range(1, len(chains))}
    outs[0], solver0 = fn(*args, chains[0], deadline, bar, keep=True, absolute=True, solve=solver)
    for c in range(1, len(chains)):
        if c in futs:
            outs[c] = futs[c].result()
            if bar is not None:
                bar.update(len(chains[c]))
        else:
            outs[c] = fn(*args, chains[c], deadline, bar, absolute=True)
    return outs, solver0


def _min_chain(A_red, b, x0f, tol, backend, coords, deadline, bar, keep=False,
               absolute=False, solve=None):
    """Minimise each coordinate in ``coords`` not yet seen at 0 in this chain, warm-started.

    Module level so that it pickles (``jobs > 1``); parameters as
    :func:`_max_chain`, plus ``solve``, a warm solver to continue (else a
    new model). A coordinate found at 0 in a vertex met earlier in the chain
    gets ``lo = 0`` without an LP.

    Returns
    -------
    (lo (k,) float, statuses (k,) list of str, zero_seen (n_f,) bool, n_lp, pivots)
        and the solver if ``keep``.
    """
    if deadline is not None and not absolute:
        deadline = time.perf_counter() + deadline
    if solve is None:
        solve = _make_solver(A_red, b, backend)
    p0 = solve.pivots[0]
    idx = np.asarray(coords)
    lo = np.zeros(idx.size)
    names = ["OPTIMAL"] * idx.size
    zero_seen = np.zeros(x0f.size, bool)
    n_lp = 0
    for i, j in enumerate(idx):
        if zero_seen[j]:
            if bar is not None:
                bar.update(1)
            continue
        if deadline is not None and time.perf_counter() > deadline:
            lo[i:] = np.where(zero_seen[idx[i:]], 0.0, np.nan)
            for q in range(i, idx.size):
                if not zero_seen[idx[q]]:
                    names[q] = "LIMIT"
            break
        name, x, fun, msg = solve(int(j), -1.0)
        n_lp += 1
        names[i] = name
        if name == "OPTIMAL":
            lo[i] = max(0.0, -fun)
            zero_seen |= x <= tol
        else:
            lo[i] = np.nan
        if bar is not None:
            bar.update(1)
    out = (lo, names, zero_seen, n_lp, int(solve.pivots[0] - p0))
    return (out, solve) if keep else out


def _max_chain(A_red, b, x0f, tol, backend, coords, deadline, bar, keep=False,
               absolute=False, solve=None):
    """Maximise each coordinate in ``coords`` over ``{A_red x = b, x >= 0}``, warm-started.

    Module level so that it pickles (``jobs > 1``).

    Parameters
    ----------
    A_red : scipy.sparse (rank, n_f); b : (rank,) float
        The reduced system in LP units.
    x0f : (n_f,) float
        A relative-interior point (LP units), > 0.
    tol : float
        A coordinate at or below ``tol`` in a solution counts as seen at 0.
    backend : str
    coords : (k,) int
        Coordinates to maximise.
    deadline : float or None
        ``time.perf_counter()`` value after which the rest get nan / LIMIT
        (if ``absolute``), else seconds from now.
    bar : tqdm or None
    keep : bool
        Also return the solver (warm) for further LPs.
    solve : callable, optional
        A warm solver to continue (else a new model).

    Returns
    -------
    (hi (k,) float, statuses (k,) list of str, zero_seen (n_f,) bool, n_lp, pivots)
        and the solver if ``keep``.

    Notes
    -----
    Order: next the coordinate that is largest, relative to its value at
    x0f, at the vertex just found -- its maximiser is likely few pivots
    away (fewer than in a breadth-first order over the contact graph of A or
    in a random order).
    """
    if deadline is not None and not absolute:
        deadline = time.perf_counter() + deadline
    n_f = x0f.size
    if solve is None:
        solve = _make_solver(A_red, b, backend)
    p0 = solve.pivots[0]
    idx = np.asarray(coords)
    hi = np.full(idx.size, np.nan)
    names = ["LIMIT"] * idx.size
    todo = np.zeros(n_f, bool)
    todo[idx] = True
    where = np.full(n_f, -1)
    where[idx] = np.arange(idx.size)
    zero_seen = np.zeros(n_f, bool)
    v = x0f
    n_lp = 0
    while todo.any():
        if deadline is not None and time.perf_counter() > deadline:
            break
        j = int(np.argmax(np.where(todo, v / x0f, -np.inf)))
        name, x, fun, msg = solve(j, +1.0)
        n_lp += 1
        names[where[j]] = name
        if name == "OPTIMAL":
            hi[where[j]] = fun
            zero_seen |= x <= tol
            v = x
        elif name == "UNBOUNDED":
            hi[where[j]] = np.inf
        todo[j] = False
        if bar is not None:
            bar.update(1)
    out = (hi, names, zero_seen, n_lp, int(solve.pivots[0] - p0))
    return (out, solve) if keep else out


def _make_solver(A_red, b, backend):
    """``solve(j, sense) -> (status name, x or None, max of sense * x_j, message)``.

    Backend ``"highs"``: the warm-started dual model (:func:`dual_solver`);
    ``"scipy"`` and ``"cvxpy"``: an independent LP from scratch per call,
    through :func:`polytope.lp.solve_lp` (a cross-check of the warm path).
    """
    n_f = A_red.shape[1]
    if A_red.shape[0] == 0:
        # No equality left on the free coordinates: P is their orthant.
        def solve(j, sense):
            if sense > 0:
                return "UNBOUNDED", None, float("inf"), "no equality constraint on the free coordinates"
            return "OPTIMAL", np.zeros(n_f), 0.0, "no equality constraint on the free coordinates"
    elif backend == "highs":
        return dual_solver(A_red, b)
    else:
        def solve(j, sense):
            c = np.zeros(n_f)
            c[j] = sense
            r = solve_lp(c, A_eq=A_red, b_eq=b, lb=0.0, maximize=True, backend=backend)
            return r.status.name, r.x, r.fun, r.message
    solve.pivots = [0]
    return solve


def dual_solver(A_red, b: np.ndarray):
    r"""A warm-started HiGHS solver of ``max sense * x_j  s.t.  A_red x = b, x >= 0``.

    Solves the LP dual, ``min b.y  s.t.  A_red^T y >= sense * e_j`` (y free),
    in one model: from one coordinate to the next only two row bounds change,
    so the previous optimal basis stays *dual* feasible and HiGHS' dual
    simplex (dual steepest edge, cost perturbation) starts from it. The
    primal maximiser is the vector of row duals.

    Parameters
    ----------
    A_red : scipy.sparse (rank, n_f), rank >= 1
    b : (rank,) float
        In LP units.

    Returns
    -------
    solve : callable ``(j, sense) -> (status name, x (n_f,) or None, max, message)``
        ``sense`` is +1 (maximise x_j) or -1 (maximise -x_j); the returned
        objective is the maximum in that sense. ``solve.pivots`` is a
        one-element list counting simplex pivots; ``solve.highs`` is the
        HiGHS model (its basis after the last solve).

    Notes
    -----
    Changing only the cost of a primal model keeps the basis primal feasible
    instead (primal simplex re-solves); on force spaces the dual model needs
    fewer pivots per LP.
    """
    n_f = A_red.shape[1]
    hs = highs.new_highs(highs.GEOM_OPTIONS)
    highs.pass_lp(hs, b, sp.csr_array(A_red.T), np.zeros(n_f), np.full(n_f, np.inf),
                   np.full(A_red.shape[0], -np.inf), np.full(A_red.shape[0], np.inf),
                   maximize=False)
    prev = [None]

    def solve(j, sense):
        if prev[0] is not None:
            hs.changeRowBounds(prev[0], 0.0, highs.INF)
        hs.changeRowBounds(int(j), float(sense), highs.INF)
        prev[0] = int(j)
        name, x, fun, msg, piv = highs.run_for_row_duals(hs)
        solve.pivots[0] += piv
        if name in ("NUMERICAL", "LIMIT"):
            # A warm-started re-solve can end in numerical trouble (rarely):
            # solve this one again from scratch; the next LP warm-starts
            # from the new basis.
            hs.clearSolver()
            name, x, fun, msg2, piv = highs.run_for_row_duals(hs)
            solve.pivots[0] += piv
            msg = f"{msg2} (re-solved from scratch after: {msg})"
        # The primal is feasible (P is not empty), so the dual cannot be
        # unbounded: an infeasible (or "unbounded or infeasible") dual means an
        # unbounded primal.
        if name in ("INFEASIBLE", "AMBIGUOUS"):
            return "UNBOUNDED", None, float("inf"), msg + " (of the dual LP)"
        if name == "UNBOUNDED":
            return "NUMERICAL", None, float("nan"), msg + " (of the dual LP: impossible for P non-empty)"
        return name, x, fun, msg

    solve.pivots = [0]
    solve.highs = hs       # the model, for diagnostics of its basis
    return solve


def _masked_bounds(lo, hi, st, n_lp, backend, want, n_pivots) -> FacetBounds:
    lo[~want] = np.nan
    hi[~want] = np.nan
    st[:, ~want] = None
    return FacetBounds(readonly(lo), readonly(hi), readonly(st), n_lp, backend, n_pivots)
