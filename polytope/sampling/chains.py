"""Per-chain work of the driver: advancing chains in blocks, serially or in processes.

A :class:`Chain` is everything that moves with one chain between driver
phases, in two parts kept apart as the kernels keep parameters, state and
info apart (:mod:`.kernels.base`): the :class:`WalkerState` a kernel steps
(point, generator, kernel parameters and counters) and the
:class:`Accumulators` the driver sums (running moments, observables, traces,
kept and burn-in samples).
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from polytope import memory

from .geometry import SamplerGeometry
from .kernels import KERNELS
from .observables import BatchMeans, Moments

__all__ = ["Chain", "WalkerState", "Accumulators", "Runner", "Halving", "advance", "add_counters",
           "collect_cap", "trace_rows", "main_unguarded", "explain_broken_start", "TRACE_CAP", "TRACE_ROWS"]

#: a kept trace longer than this (per chain) is decimated by 2 (memory bound)
TRACE_CAP = 1 << 22
#: the traces returned with a result hold at most this many draws per chain
#: (thinned by halving beyond), and at most TRACE_DOUBLES doubles per chain
#: (wide traces, e.g. a LabelMean of many labels), but never fewer than
#: TRACE_MIN_ROWS draws
TRACE_ROWS = 1 << 16
TRACE_DOUBLES = 1 << 22
TRACE_MIN_ROWS = 1 << 10

#: burn-in samples kept per chain and phase (for the pilot fit and the phase
#: tail) are decimated by 2 beyond this many doubles, but never below
#: COLLECT_MIN_ROWS rows, and never above COLLECT_MAX_BYTES (down to
#: COLLECT_FLOOR_ROWS rows): memory O(chains x n), whatever the burn-in length
COLLECT_CAP_DOUBLES = 1 << 22
COLLECT_MIN_ROWS = 2048
#: bytes of burn-in samples kept per chain (and as many again for a pilot pool)
COLLECT_MAX_BYTES = 1 << 27
#: fewest rows kept per chain and phase (the R-hat of a phase needs >= 4 per half)
COLLECT_FLOOR_ROWS = 64


def collect_cap(n_free: int) -> int:
    """Rows of ``n_free`` doubles kept per chain and phase before halving (the caps above).

    Examples
    --------
    >>> collect_cap(100), collect_cap(3000), collect_cap(49000)
    (41943, 2048, 342)
    """
    rows = max(COLLECT_MIN_ROWS, COLLECT_CAP_DOUBLES // max(1, n_free))
    return max(COLLECT_FLOOR_ROWS, min(rows, COLLECT_MAX_BYTES // (8 * max(1, n_free))))


def trace_rows(width: int) -> int:
    """Draws per chain of a returned trace of ``width`` values per draw before halving.

    Examples
    --------
    >>> trace_rows(1), trace_rows(64), trace_rows(1000), trace_rows(10**6)
    (65536, 65536, 4194, 1024)
    """
    return max(TRACE_MIN_ROWS, min(TRACE_ROWS, TRACE_DOUBLES // max(1, width)))


class Halving:
    """Every ``stride``-th of the rows fed, at most ``cap`` of them (thinning by halving).

    Row ``i`` (counted from 0 over all rows fed) is held when ``i % stride
    == 0``.  When a new block would exceed ``cap`` rows, every other held
    row is dropped (in place) and ``stride`` doubles, so the held rows stay
    evenly spread over everything fed, in ``cap * width`` doubles at most;
    after ``n`` rows ``stride`` is the smallest power of 2 with
    ``ceil(n / stride) <= cap``.  ``cap=None`` holds every row.

    The buffer of ``cap`` rows is allocated at the first row (``cap=None``:
    a list of the blocks, no copies); ``seconds`` is the wall time spent storing
    and ``written`` the rows stored (the driver reserves as much time again
    per row for the result's copy within a time budget).

    Examples
    --------
    >>> h = Halving(4, 1)
    >>> h.add(np.arange(10.0)[:, None])
    >>> h.rows[:, 0], h.stride, h.index
    (array([0., 4., 8.]), 4, array([0, 4, 8]))
    """

    def __init__(self, cap: int | None, width: int):
        self.cap = None if cap is None else int(cap)
        self.width = int(width)
        self.buf = np.empty((0, self.width))
        self.blocks: list = []   # cap None: the rows held, block by block
        self.k = 0               # rows held
        self.stride = 1
        self.seen = 0            # rows fed
        self.written = 0         # rows stored (some dropped since by halving)
        self.seconds = 0.0

    @property
    def rows(self) -> np.ndarray:
        """The rows held, ``(k, width)`` (a view; a new array with ``cap=None``)."""
        if self.cap is None:
            return np.concatenate(self.blocks) if self.blocks else np.empty((0, self.width))
        return self.buf[: self.k]

    def copy_into(self, out: np.ndarray) -> None:
        """Write the rows held into ``out (k, width)`` (no intermediate copy)."""
        if self.cap is not None:
            out[:] = self.buf[: self.k]
            return
        r0 = 0
        for b in self.blocks:
            out[r0: r0 + b.shape[0]] = b
            r0 += b.shape[0]

    @property
    def index(self) -> np.ndarray:
        """Position of every held row among the rows fed, ``(k,)`` int64."""
        return np.arange(self.k, dtype=np.int64) * self.stride

    def _halve(self) -> None:
        # row j <- row 2j, in doubling chunks so that no source row is
        # overwritten before it is read (chunk [a, a + s) reads [2a, 2a + 2s))
        k, a = self.k, 1
        while 2 * a < k:
            s = min(a, (k - 1) // 2 - a + 1)
            self.buf[a: a + s] = self.buf[2 * a: 2 * (a + s): 2]
            a += s
        self.k = (k + 1) // 2
        self.stride *= 2

    def _reserve(self, k: int) -> None:
        # all cap rows at once: the memory was checked for them, and pages
        # never written are never touched
        if k > self.buf.shape[0]:
            buf = np.empty((self.cap, self.width))
            buf[: self.k] = self.buf[: self.k]
            self.buf = buf

    def __getstate__(self):
        # processes exchange the rows held, not the unused rows of the buffer
        st = dict(self.__dict__)
        st["buf"] = self.buf[: self.k].copy()
        return st

    def add(self, Y: np.ndarray, cols=None) -> None:
        """Feed rows ``Y (r, p)``; ``cols``: the columns of a row they fill (others 0)."""
        ts = time.perf_counter()
        r = Y.shape[0]
        first = -self.seen % self.stride   # first new row held
        take = np.arange(first, r, self.stride)
        while self.cap is not None and self.k + take.size > self.cap:
            self._halve()
            take = take[(self.seen + take) % self.stride == 0]
        if self.cap is None:
            self.blocks.append(np.empty((take.size, self.width)))
            dst = self.blocks[-1]
        else:
            self._reserve(self.k + take.size)
            dst = self.buf[self.k: self.k + take.size]
        if cols is None:
            dst[:] = Y[take]
        else:
            dst[:] = 0.0
            dst[:, cols] = Y[take]
        self.k += take.size
        self.seen += r
        self.written += take.size
        self.seconds += time.perf_counter() - ts


@dataclass
class WalkerState:
    """What a kernel steps, for one chain (free coordinates).

    The point, the generator, the kernel's parameters (tuned in burn-in, then
    frozen) and per-chain counters (:meth:`Kernel.init_state`), and the
    counters of the walk itself.  A :class:`~.result.ChainState` stores these
    between calls.
    """

    x: np.ndarray                  # (n_free,)
    rng: np.random.Generator
    params: dict                   # kernel parameters (tuned in burn-in, then frozen)
    kstate: dict = field(default_factory=dict)  # kernel counters (Kernel.init_state)
    counter: int = 0               # kept samples in the current phase (block alignment)
    counters: dict = field(default_factory=dict)  # the kernel's info, summed over its calls
    max_corr: float = 0.0          # largest re-sync correction
    burn_samples: int = 0          # burn-in samples done (all phases)
    interrupted: bool = False      # the last call stopped at its deadline

    def resync(self, geom: SamplerGeometry) -> None:
        """Re-project the point onto the affine hull (float64), recording the correction."""
        xn, corr = geom.resync(self.x)
        self.x = np.ascontiguousarray(xn)
        self.max_corr = max(self.max_corr, corr)


@dataclass
class Accumulators:
    """What the driver sums over one chain's samples (free coordinates).

    In the main phase: the running moments and batch means, the observables'
    accumulators, the trace of ``g = |x - m|^2`` (decimated by 2 beyond
    ``TRACE_CAP``), the returned traces (``draws``) and the kept samples
    (``keeper``).  In burn-in: the samples of the current phase, decimated so
    that memory stays bounded (:meth:`collect`).
    """

    moments: Moments | None = None
    bm: BatchMeans | None = None
    obs: list = field(default_factory=list)
    trace: list = field(default_factory=list)
    trace_len: int = 0
    trace_stride: int = 1
    trace_seen: int = 0
    draws: Halving | None = None   # returned traces: g and the scalar observables per sample
    keeper: Halving | None = None  # kept samples, full length (keep_samples / max_keep)
    keep_cols: np.ndarray | None = None  # where the free coordinates go in a kept row (None: all)
    collected: list = field(default_factory=list)
    collect_stride: int = 1        # every collect_stride-th burn-in sample is collected
    collect_seen: int = 0
    collect_rows: int = 0
    last_collected: np.ndarray | None = None

    def feed(self, X: np.ndarray, m: np.ndarray, keep: bool) -> None:
        """Add kept samples ``X (r, n_free)`` to the accumulators and the trace ``|x - m|^2``.

        With ``draws`` the per-sample values of g and of the scalar
        observables are stored too, and with ``keep`` (and a ``keeper``) the
        samples themselves, as full-length rows.
        """
        self.moments.update(X)
        self.bm.update(X)
        vals = [a.update(X) for a in self.obs]
        g = ((X - m) ** 2).sum(axis=1)
        if self.draws is not None:
            self.draws.add(np.column_stack([g] + [v for v in vals if v is not None]))
        if keep and self.keeper is not None:
            self.keeper.add(X, cols=self.keep_cols)
        r = X.shape[0]
        idx = self.trace_seen + np.arange(r)
        self.trace.append(g[idx % self.trace_stride == 0])
        self.trace_len += self.trace[-1].size
        self.trace_seen += r
        if self.trace_len > TRACE_CAP:
            t = np.concatenate(self.trace)[::2]
            self.trace, self.trace_len, self.trace_stride = [t], t.size, 2 * self.trace_stride

    def collect(self, X: np.ndarray) -> None:
        """Keep burn-in samples ``X (r, n_free)``, decimated so that memory stays bounded."""
        idx = self.collect_seen + np.arange(X.shape[0])
        self.collected.append(X[idx % self.collect_stride == 0].copy())
        self.collect_seen += X.shape[0]
        self.collect_rows += self.collected[-1].shape[0]
        if self.collect_rows > collect_cap(X.shape[1]):
            kept = np.concatenate(self.collected)[::2].copy()
            self.collected, self.collect_rows = [kept], kept.shape[0]
            self.collect_stride *= 2

    def take_collected(self) -> np.ndarray | None:
        """The burn-in samples of the phase so far (None if none), and start a new phase."""
        X = np.concatenate(self.collected) if self.collected else None
        self.collected, self.collect_stride, self.collect_seen, self.collect_rows = [], 1, 0, 0
        return X


class Chain(NamedTuple):
    """One chain between driver phases: the walker's state and the driver's accumulators.

    A pair of plain dataclasses at module level, so that it pickles for ``jobs > 1``.
    """

    walker: WalkerState
    acc: Accumulators


# the API reference resolves the field annotations through the constructor's module
Chain.__new__.__module__ = __name__


def add_counters(acc: dict, c: dict) -> None:
    """Sum counters; keys starting with ``max_`` are maxima, ``min_`` minima; strings
    (labels such as the billiard's route) are kept as given."""
    for k, v in c.items():
        if isinstance(v, str):
            acc[k] = v
        elif isinstance(v, (int, float, np.integer, np.floating)):
            if k.startswith("max_"):
                acc[k] = max(acc.get(k, -np.inf), v)
            elif k.startswith("min_"):
                acc[k] = min(acc.get(k, np.inf), v)
            else:
                acc[k] = acc.get(k, 0) + v


def advance(ch: Chain, geom: SamplerGeometry, method: str, n_samples: int, thin: int,
            block_samples: int, m: np.ndarray | None, *, burn: bool = False,
            keep: bool = False, deadline: float | None = None) -> Chain:
    """Advance one chain by ``n_samples`` kept samples (``n_samples * thin`` steps).

    Blocks of ``block_samples`` kept samples are aligned to the chain's own
    counter ``walker.counter``: the chain is re-synchronised onto the hull at
    the end of each.  During burn-in (``burn``) the kernel adapts after each
    block and the samples are collected (:meth:`Accumulators.collect`);
    otherwise they are fed to the accumulators (:meth:`Accumulators.feed`;
    ``keep``: also stored whole).

    ``deadline`` (a ``time.perf_counter`` value; burn-in only): blocks are
    run in pieces sized from the measured rate, and the call stops at the
    first piece that ends after it (``walker.interrupted`` says so); at least
    one piece (1/16 of a block) is always run.  The kernel's adaptation is
    then closed as at the end of a phase (``adapt(.., fraction=1)``).
    """
    w, acc = ch
    kernel = KERNELS[method](geom, **w.params)
    w.interrupted = False
    # short blocks during burn-in so that adaptive kernels get ~20 updates
    blk = max(1, min(block_samples, math.ceil(n_samples / 20))) if burn else block_samples
    out = np.empty((max(1, min(blk, n_samples)), geom.n_free))
    done = 0
    blockc: dict = {}
    sec_per = None  # measured seconds per kept sample (deadline runs only)
    while done < n_samples:
        r = min(n_samples - done, blk - w.counter % blk)
        if deadline is not None:
            # a block can be far slower than modelled: probe with 1/16 of
            # one, then size the pieces to end at the deadline.  Pieces
            # only split blocks; re-syncs and adaptation stay per block.
            if sec_per is None:
                r = min(r, max(1, -(-blk // 16)))
            else:
                r = min(r, max(1, int((deadline - time.perf_counter()) / sec_per)))
            ts = time.perf_counter()
        c = kernel.run(w.x, r, thin, w.rng, out, w.kstate)
        if deadline is not None:
            sec_per = max(1e-12, (time.perf_counter() - ts) / r)
        add_counters(w.counters, c)
        if burn:
            acc.collect(out[:r])
            add_counters(blockc, c)
            w.burn_samples += r
        else:
            acc.feed(out[:r], m, keep)
        w.counter += r
        done += r
        at_end = w.counter % blk == 0
        if burn and (at_end or done == n_samples):
            kernel.adapt(blockc, done / n_samples, w.kstate)
            blockc = {}
        if at_end:
            w.resync(geom)
        if deadline is not None and done < n_samples and time.perf_counter() >= deadline:
            w.interrupted = True
            if burn:
                # close the adaptation as at the end of a phase
                kernel.adapt(blockc, 1.0, w.kstate)
            break
    w.params = kernel.params
    return ch


def advance_group(chs, geom, method, n_samples, thin, block_samples, m, *, burn=False, keep=False,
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
        out.append(advance(c, geom, method, n_samples, thin, block_samples, m,
                           burn=burn, keep=keep, deadline=dl))
    return out


class Runner:
    """Runs all chains for a number of samples: serially, in threads or in processes.

    Results are identical for any ``jobs`` and either kind of worker: each
    chain has its own generator and is advanced by the same code whichever
    worker runs it.  ``threads`` (kernels whose compiled loop releases the
    GIL, :attr:`Kernel.threads`): the workers are threads of this process,
    sharing the geometry and the kernel's arrays (one dense projector for
    all chains); otherwise spawned processes with one BLAS thread each.
    """

    #: thread-count variables set to 1 in the workers (one BLAS thread each)
    THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")
    #: the memory limit passed to the workers (:mod:`polytope.memory`)
    LIMIT_VAR = "POLYTOPE_MEMORY_LIMIT"

    def __init__(self, jobs: int, chains: int, threads: bool = False):
        self.jobs = max(1, min(int(jobs), chains))
        self.pool = None
        if self.jobs > 1 and threads:
            import concurrent.futures as cf

            self.pool = cf.ThreadPoolExecutor(self.jobs, thread_name_prefix="polytope-chain")
        elif self.jobs > 1:
            self.pool = self._process_pool()

    def _process_pool(self):
        """Spawned worker processes, started now with one BLAS thread each and this limit."""
        import concurrent.futures as cf
        import multiprocessing as mp

        # set before the spawned interpreters import numpy (they copy
        # os.environ at start-up); the memory limit in force here
        # (memory.set_limit included) becomes the workers' limit
        names = self.THREAD_VARS + (self.LIMIT_VAR,)
        old = {k: os.environ.get(k) for k in names}
        try:
            for k in self.THREAD_VARS:
                os.environ[k] = "1"
            os.environ[self.LIMIT_VAR] = repr(memory.limit_bytes())
            pool = cf.ProcessPoolExecutor(self.jobs, mp_context=mp.get_context("spawn"))
            # start the workers now, while the environment is set
            try:
                list(pool.map(_noop, range(self.jobs)))
            except cf.process.BrokenProcessPool as e:
                pool.shutdown(wait=False, cancel_futures=True)
                explain_broken_start(e, self.jobs)
                raise
            return pool
        finally:
            for k, v in old.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v

    def run(self, chs, *args, **kwargs):
        """``advance_group(chs, *args, **kwargs)``, the chains split over the workers."""
        if self.pool is None:
            return advance_group(chs, *args, **kwargs)
        groups = [list(range(i, len(chs), self.jobs)) for i in range(self.jobs)]
        futs = [self.pool.submit(advance_group, [chs[i] for i in g], *args, **kwargs) for g in groups]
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


def main_unguarded() -> str | None:
    """The path of the main script if its top level runs code without an
    ``if __name__ == "__main__":`` guard (None: guarded, or no script file)."""
    import ast
    import sys

    path = getattr(sys.modules.get("__main__"), "__file__", None)
    if not path or not os.path.isfile(path):
        return None
    try:
        with open(path, encoding="utf-8") as fh:
            tree = ast.parse(fh.read())
    except (OSError, SyntaxError, UnicodeDecodeError, ValueError):
        return None
    for node in tree.body:
        if isinstance(node, ast.If) and "__main__" in ast.unparse(node.test) and "__name__" in ast.unparse(node.test):
            return None
    return path


def explain_broken_start(e: Exception, jobs: int) -> None:
    """Raise ``SamplingError`` (from ``e``) when the workers died because the main
    script has no ``__main__`` guard; return otherwise (the caller re-raises ``e``)."""
    from polytope.errors import SamplingError

    path = main_unguarded()
    if path is None:
        return
    raise SamplingError(
        f"jobs={jobs}: the worker processes failed at start-up. They are spawned and import the main "
        f"script {path!r}, which has no `if __name__ == \"__main__\":` guard, so every worker ran the "
        f"script again and tried to start workers of its own. Put the script's code (the call of "
        f"sample) under `if __name__ == \"__main__\":`, or use jobs=1") from e
