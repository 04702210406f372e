"""Tests of paper_figs.run.executors: serial, local process pool, and a real Dask LocalCluster."""

import concurrent.futures as cf

import pytest

from paper_figs.run.cache import Cache, task_key
from paper_figs.errors import ConfigError
from paper_figs.run.executors import THREAD_ENV, make_executor, worker_info
from paper_figs.run.execute import execute


def square(x):
    return x * x


def fail(x):
    raise ValueError(f"x = {x} is bad")


class DummyTask:
    def __init__(self, i):
        self.i = i
        self.observables = frozenset()

    def inputs(self):
        return {"kind": "dummy-exec", "i": self.i}

    @property
    def key(self):
        return task_key(self.inputs())

    def label(self):
        return f"dummy {self.i}"


def dummy_fn(task, offset):
    return {"value": task.i + offset}


def test_serial_executor_returns_finished_futures_and_delivers_errors():
    with make_executor(1) as ex:
        assert ex.kind == "serial" and ex.n_workers == 1
        f = ex.submit(square, 7)
        assert f.done() and f.result() == 49
        g = ex.submit(fail, 3)
        with pytest.raises(ValueError, match="x = 3 is bad"):
            g.result()


@pytest.mark.parametrize("jobs", [0, -1, 1.5, True])
def test_bad_jobs_is_a_named_error(jobs):
    with pytest.raises(ConfigError, match="jobs"):
        make_executor(jobs)


def test_process_pool_pins_blas_threads_in_every_worker():
    with make_executor(2) as ex:
        assert ex.kind == "process" and ex.n_workers == 2
        infos = [f.result(timeout=60) for f in [ex.submit(worker_info) for _ in range(4)]]
        assert [f.result(timeout=60) for f in [ex.submit(square, i) for i in range(5)]] == [0, 1, 4, 9, 16]
    for info in infos:
        assert all(info["env"][v] == "1" for v in THREAD_ENV), info
        # the variables were set before numpy was loaded in the worker, so they take effect
        assert info["numpy_preloaded"] is False, info


def test_unreachable_scheduler_is_a_named_error():
    pytest.importorskip("distributed")
    with pytest.raises(ConfigError, match="cannot be reached"):
        make_executor(1, "tcp://127.0.0.1:9", timeout=1.0)


def test_dask_local_cluster_runs_the_tasks(tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        ex = make_executor(1, cluster.scheduler_address, timeout=10)
        try:
            assert ex.kind == "dask" and ex.n_workers == 1
            f = ex.submit(square, 12)
            assert isinstance(f, cf.Future) and f.result(timeout=30) == 144
            tasks = [DummyTask(i) for i in range(5)]
            cache = Cache(tmp_path)
            out = execute(tasks, dummy_fn, ex, cache, args_for=lambda t: (100,))
            assert [out[t.key].payload["value"] for t in tasks] == [100, 101, 102, 103, 104]
            assert cache.stats.written == 5
            err = ex.submit(fail, 1)
            with pytest.raises(ValueError, match="x = 1 is bad"):
                err.result(timeout=30)
        finally:
            ex.shutdown()
