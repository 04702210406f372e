"""Execution: de-duplicated tasks through the verified cache and an executor.

:func:`execute` runs tasks through any executor of :mod:`paper_figs.run.executors`
with the verified cache of :mod:`paper_figs.run.cache` in front of it.  It takes
the task function as an argument (:func:`paper_figs.run.workers.run_packing_task`,
:func:`~paper_figs.run.workers.run_sample_task`, or a cheap stand-in in tests).

A task is anything with ``key``, ``inputs()`` and ``label()``; optionally
``observables`` (the cache tag) and, for tasks whose first pass is cached on
its own (``resumable``), ``first_pass_key`` and ``first_pass_inputs()``.
"""

from __future__ import annotations

import concurrent.futures as cf
import time
from dataclasses import dataclass

from ..errors import TaskError

__all__ = ["TaskOutcome", "execute"]


@dataclass
class TaskOutcome:
    """What became of one task: its payload, or the error, and where it came from."""

    task: object
    payload: dict | None = None
    error: str | None = None
    cached: bool = False
    seconds: float = 0.0

    @property
    def ok(self) -> bool:
        return self.payload is not None


def _observables(task) -> frozenset:
    return getattr(task, "observables", frozenset())


def _resumable(task) -> bool:
    return bool(getattr(task, "resumable", False))


def _lookup(tasks: list, cache) -> tuple[dict, list, dict]:
    """Cached outcomes, the tasks to run, and the stored first passes to continue (by key)."""
    from .workers import first_pass_use

    done, todo, resume = {}, [], {}
    for t in tasks:
        hit = cache.load(t.key, t.inputs(), _observables(t))
        if hit is None and _resumable(t):
            # a stored first pass (any cap): final if it converged, else continued
            first = cache.load(t.first_pass_key, t.first_pass_inputs(), _observables(t))
            use = None if first is None else first_pass_use(t, first)
            if use == "final":
                hit = first
            elif use == "resume":
                resume[t.key] = first
        if hit is not None:
            done[t.key] = TaskOutcome(t, hit, cached=True)
        else:
            todo.append(t)
    return done, todo, resume


def _store(t, payload, first, cache, resumed: bool) -> None:
    """Cache a task's payload (and, for a resumable task run from scratch, its first pass)."""
    cache.store(t.key, t.inputs(), payload, _observables(t))
    if _resumable(t) and not resumed:
        # the first pass on its own (the final result when it converged)
        cache.store(t.first_pass_key, t.first_pass_inputs(), payload if first is None else first,
                    _observables(t))


def _show_running(bar, futures: dict, workers: int) -> None:
    """Name on the bar the task that is running (the first one submitted and not finished)."""
    if bar is None:
        return
    pending = [t for f, t in futures.items() if not f.done()]
    if not pending:
        return
    more = min(len(pending), max(1, workers)) - 1
    bar.set_postfix_str(f"running {pending[0].label()[:40]}" + (f" (+{more})" if more else ""))


def _collect(futures: dict, started: dict, cache, resume: dict, on_done, bar, workers: int = 1) -> dict:
    """Outcomes of the submitted tasks, in completion order."""
    out = {}
    _show_running(bar, futures, workers)
    for fut in cf.as_completed(futures):
        t = futures[fut]
        oc = TaskOutcome(t, seconds=time.perf_counter() - started[fut])
        try:
            payload = fut.result()
            if not isinstance(payload, dict):
                raise TaskError(f"task {t.label()} returned {type(payload).__name__}, not dict")
            first = payload.pop("first_pass_payload", None)
            oc.payload = payload
            _store(t, payload, first, cache, t.key in resume)
        except Exception as e:  # one failed ensemble must not sink the others
            oc.error = f"{type(e).__name__}: {e}"
        out[t.key] = oc
        if on_done:
            on_done(oc)
        if bar is not None:
            _show_running(bar, futures, workers)
            bar.update(1)
    return out


def execute(tasks: list, fn, executor, cache, *, args_for=None, progress: bool = False,
            desc: str = "tasks", on_done=None) -> dict:
    """Run ``fn(task, *args_for(task))`` for every task not found in the cache.

    Parameters
    ----------
    tasks : list of PackingTask or SampleTask (see the module docstring)
    fn : callable
        Top-level (picklable) function returning a flat payload dict.  A
        resumable task whose stored first pass is continued gets that payload
        as one more positional argument.
    executor : ManagedExecutor
    cache : Cache
    args_for : callable, optional
        Extra positional arguments for a task (e.g. the packing it samples).
    progress : bool
        tqdm bar on stderr; its postfix names the task that is running.  An
        in-process executor runs the tasks one at a time (each is named
        before it starts, and stored as soon as it ends).
    on_done : callable, optional
        Called with each TaskOutcome as it completes.

    Returns
    -------
    dict key -> TaskOutcome
        In completion order; failed tasks carry ``error`` (the build goes on).
    """
    out, todo, resume = _lookup(tasks, cache)
    if on_done:
        for oc in out.values():
            on_done(oc)
    if not todo:
        return out
    bar = None
    if progress:
        from tqdm.auto import tqdm
        bar = tqdm(total=len(todo), desc=desc, unit="task", leave=True)
    def submit(t):
        extra = tuple(args_for(t)) if args_for else ()
        if t.key in resume:
            extra = extra + (resume[t.key],)
        t0 = time.perf_counter()
        fut = executor.submit(fn, t, *extra)
        started[fut] = t0
        return fut

    started = {}
    workers = int(getattr(executor, "n_workers", 1))
    try:
        if getattr(executor, "kind", None) == "serial":
            # submit runs the task at once: one at a time, so the bar names it first
            for t in todo:
                if bar is not None:
                    bar.set_postfix_str(f"running {t.label()[:40]}")
                out.update(_collect({submit(t): t}, started, cache, resume, on_done, bar))
        else:
            futures = {}
            for t in todo:
                futures[submit(t)] = t
            out.update(_collect(futures, started, cache, resume, on_done, bar, workers))
    finally:
        if bar is not None:
            bar.close()
    return out
