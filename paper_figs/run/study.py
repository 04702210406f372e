"""What every study of ``python -m paper_figs spread|sweep|scaling`` runs its tasks with.

A study plans :class:`~paper_figs.run.plan.PackingTask` and
:class:`~paper_figs.run.plan.SampleTask` values and runs them here, on the
same cache and executors as a figure build: :func:`run_tasks` raises once
every task has ended if any failed, :func:`default_machinery` fills in what
a library caller left out, and the command lines share
:func:`add_machinery_options`, :func:`machinery_from_args` and
:func:`progress_printer`.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from ..errors import TaskError
from .execute import execute

__all__ = ["run_tasks", "default_machinery", "add_machinery_options", "machinery_from_args",
           "progress_printer"]


def run_tasks(tasks, fn, executor, cache, *, args_for=None, on_done=None, what: str = "tasks") -> dict:
    """``key -> TaskOutcome`` of ``tasks`` run by :func:`~paper_figs.run.execute.execute`.

    Parameters
    ----------
    tasks : iterable of task
        Submitted in this order.
    fn : callable
        Worker function, ``fn(task, *args_for(task)) -> dict``.
    executor : ManagedExecutor
    cache : Cache
    args_for : callable, optional
        Extra arguments of ``fn`` per task (the packing payload of a sample task).
    on_done : callable, optional
        Called with each :class:`~paper_figs.run.execute.TaskOutcome` as it ends.
    what : str
        What the tasks are, in progress bars and messages ("packings", "ensembles").

    Returns
    -------
    dict
        Task key -> :class:`~paper_figs.run.execute.TaskOutcome`, every one ok.

    Raises
    ------
    TaskError
        After every task has ended, naming each one that failed (the others
        are in the cache, so a second run computes only the failed ones).
    """
    out = execute(list(tasks), fn, executor, cache, args_for=args_for, desc=what, on_done=on_done)
    bad = [f"{oc.task.label()}: {oc.error}" for oc in out.values() if not oc.ok]
    if bad:
        raise TaskError(f"{len(bad)} of {len(out)} {what} failed: " + " | ".join(bad))
    return out


def default_machinery(cache=None, executor=None) -> tuple:
    """``(cache, executor)``: those given, else no cache and in-process tasks.

    The serial executor holds no resources, so a default one needs no shutdown.

    Examples
    --------
    >>> cache, ex = default_machinery()
    >>> cache.enabled, ex.kind
    (False, 'serial')
    """
    from .cache import Cache
    from .executors import make_executor

    return (Cache(None) if cache is None else cache), (make_executor(1) if executor is None else executor)


def add_machinery_options(parser) -> None:
    """``--jobs``, ``--scheduler``, ``--cache-dir``, ``--no-cache`` of every study's parser."""
    parser.add_argument("--jobs", type=int, default=None, metavar="J",
                        help="local worker processes (default: number of CPUs); 1 runs in-process")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="run the tasks on a Dask cluster (e.g. tcp://host:8786)")
    parser.add_argument("--cache-dir", type=Path, default=None, metavar="DIR",
                        help="cache of packings and ensembles, shared with the figure builds "
                             "(default: DIR/.cache under --out, else figures/.cache)")
    parser.add_argument("--no-cache", action="store_true", help="neither read nor write the cache")


def machinery_from_args(args) -> tuple:
    """``(cache, executor)`` of parsed :func:`add_machinery_options` and ``--out``.

    Raises
    ------
    PaperFigsError
        The cache directory cannot be used or the scheduler cannot be reached.
    """
    import os

    from .cache import Cache
    from .executors import make_executor

    out = getattr(args, "out", None)
    root = args.cache_dir or (Path(out) / ".cache" if out is not None else Path("figures") / ".cache")
    cache = Cache(root, enabled=not args.no_cache)
    return cache, make_executor(args.jobs or os.cpu_count() or 1, args.scheduler)


def progress_printer(t0: float):
    """``on_done`` that prints a line on stderr per finished task, with the wall time since ``t0``."""
    def show(oc):
        how = ("from cache" if oc.cached else "computed") if oc.ok else f"FAILED: {oc.error}"
        pk = getattr(oc.task, "packing", None)
        of = "" if pk is None else f" (packing seed={pk.seed})"
        print(f"# {oc.task.label()}{of}: {how} ({time.perf_counter() - t0:.0f} s)",
              file=sys.stderr, flush=True)
    return show
