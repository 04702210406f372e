"""``concurrent.futures``-style executors for the independent tasks of a build.

- ``jobs == 1`` and no scheduler: :class:`SerialExecutor`, in-process (tests,
  debugging; no start-up cost).
- ``jobs > 1``: a local :class:`concurrent.futures.ProcessPoolExecutor` with the
  ``spawn`` start method (forking a process that runs HiGHS or numba threads
  is unsafe) and an initializer that pins every BLAS/OpenMP/numba pool to one
  thread, so ``jobs`` workers use ``jobs`` cores and not ``jobs x cores``.
  This module and ``paper_figs/__init__`` import no numpy at module level, so
  in a spawned worker the initializer runs before numpy is loaded and the
  variables take effect (:func:`worker_info` reports it).
- ``scheduler="tcp://host:port"``: a Dask cluster through
  ``distributed.Client(address).get_executor()`` (install the ``dask`` extra).
  Dask workers are started by their own command, so pin their BLAS threads
  there (``OMP_NUM_THREADS=1 dask worker ...``); :func:`pin_threads` is applied
  before each task but cannot re-size a pool numpy has already started.

Every executor returned here yields :class:`concurrent.futures.Future` objects,
so the runner uses :func:`concurrent.futures.as_completed` for all of them.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
import sys

from ..errors import ConfigError

__all__ = ["make_executor", "SerialExecutor", "ManagedExecutor", "pin_threads", "worker_info",
           "THREAD_ENV"]

#: Environment variables that size the thread pools of BLAS, OpenMP and numba.
THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
              "NUMEXPR_NUM_THREADS", "VECLIB_MAXIMUM_THREADS", "NUMBA_NUM_THREADS")

# Set by the pool initializer in a worker: was numpy already imported when the
# thread variables were set (then they come too late)?
_NUMPY_PRELOADED = None


def pin_threads(n: int = 1) -> None:
    """Set every thread-pool variable of :data:`THREAD_ENV` to ``n`` in this process."""
    global _NUMPY_PRELOADED
    _NUMPY_PRELOADED = "numpy" in sys.modules
    for v in THREAD_ENV:
        os.environ[v] = str(int(n))


def worker_info() -> dict:
    """Process id, thread variables and whether numpy preceded them (for tests and the report)."""
    return {"pid": os.getpid(), "env": {v: os.environ.get(v) for v in THREAD_ENV},
            "numpy_preloaded": _NUMPY_PRELOADED}


class SerialExecutor(cf.Executor):
    """Run each submitted call immediately in this process; return a finished Future."""

    n_workers = 1

    def submit(self, fn, /, *args, **kwargs):
        fut = cf.Future()
        try:
            fut.set_result(fn(*args, **kwargs))
        except BaseException as e:  # delivered through the future, as a pool would
            if isinstance(e, (KeyboardInterrupt, SystemExit)):
                raise
            fut.set_exception(e)
        return fut


def _pinned_call(fn, *args, **kwargs):
    """Dask side: pin thread variables (best effort) and call ``fn``."""
    pin_threads(1)
    return fn(*args, **kwargs)


class ManagedExecutor:
    """An executor plus what it is, how many workers it has and how to close it.

    Attributes
    ----------
    executor : concurrent.futures.Executor
    kind : str
        ``"serial"``, ``"process"`` or ``"dask"``.
    n_workers : int
    description : str
    """

    def __init__(self, executor, kind: str, n_workers: int, description: str, client=None):
        self.executor = executor
        self.kind = kind
        self.n_workers = int(n_workers)
        self.description = description
        self._client = client

    def submit(self, fn, /, *args, **kwargs) -> cf.Future:
        """Submit ``fn(*args, **kwargs)``; returns a :class:`concurrent.futures.Future`."""
        if self.kind == "dask":
            return self.executor.submit(_pinned_call, fn, *args, **kwargs)
        return self.executor.submit(fn, *args, **kwargs)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        """Shut the executor down (and close the Dask client it opened)."""
        if self.kind == "process":
            self.executor.shutdown(wait=wait, cancel_futures=cancel_futures)
        else:
            self.executor.shutdown(wait=wait)
        if self._client is not None:
            self._client.close()
            self._client = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.shutdown(wait=exc[0] is None, cancel_futures=exc[0] is not None)
        return False


def make_executor(jobs: int = 1, scheduler: str | None = None, *, timeout: float = 30.0) -> ManagedExecutor:
    """Executor for a build.

    Parameters
    ----------
    jobs : int
        Local worker processes (ignored with ``scheduler``); 1 runs in-process.
    scheduler : str, optional
        Address of a Dask scheduler (``"tcp://127.0.0.1:8786"``), or a
        ``distributed.Client`` / ``LocalCluster`` object (tests).
    timeout : float
        Seconds to wait for the Dask scheduler.

    Returns
    -------
    ManagedExecutor

    Raises
    ------
    ConfigError
        ``jobs`` is not a positive integer, or ``scheduler`` is given and
        ``distributed`` is not installed or the scheduler cannot be reached.
    """
    if scheduler is not None:
        try:
            import distributed
        except ImportError as e:
            raise ConfigError(
                f"--scheduler {scheduler!r} needs dask.distributed: pip install "
                f"'sheared-force-networks[dask]'") from e
        client = None
        own = False
        if isinstance(scheduler, distributed.Client):
            client = scheduler
        else:
            target = scheduler
            try:
                client = distributed.Client(target, timeout=timeout, set_as_default=False)
            except (OSError, TimeoutError, ValueError) as e:
                raise ConfigError(f"scheduler {scheduler!r} cannot be reached: {e}") from e
            own = True
        n = max(1, sum(w.get("nthreads", 1) for w in client.scheduler_info().get("workers", {}).values()))
        return ManagedExecutor(client.get_executor(pure=False), "dask", n,
                               f"dask scheduler {client.scheduler.address} ({n} worker threads)",
                               client=client if own else None)
    from polytope.validation import check_scalar

    jobs = check_scalar("jobs", jobs, kind="int", integral_float=True, lo=1, error=ConfigError)
    if jobs == 1:
        return ManagedExecutor(SerialExecutor(), "serial", 1, "in-process (jobs = 1)")
    ctx = multiprocessing.get_context("spawn")
    pool = cf.ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=pin_threads,
                                  initargs=(1,))
    return ManagedExecutor(pool, "process", jobs,
                           f"local process pool ({jobs} spawned workers, 1 BLAS thread each)")
