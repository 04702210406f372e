"""What a run hands back beyond its estimates: bounded kept samples, traces, ArviZ, progress, errors.

Kept samples and traces are compared with an independent route: the same
seed with every sample kept (``keep_samples=True``) gives the full chain, from
which the bounded subset, its sample numbers and the statistic ``g = |x -
m|^2`` are recomputed.  Keeping never changes the chain, so these comparisons
are exact.
"""

from __future__ import annotations

import pickle
import subprocess
import sys
import textwrap
import warnings

import numpy as np
import pytest

from polytope.errors import MemoryLimitError, SamplingError
from polytope.polytope import Polytope
from polytope.sampling import LabelHistogram, LabelMean, Threshold, decode_result, encode_result, sample
from polytope.sampling import chains as ch_mod
from polytope.sampling import diagnostics as dg
from polytope.sampling import driver, main_rounds, options
from polytope.sampling.chains import Halving


def simplex(k=4):
    return Polytope(np.ones((1, k)), np.ones(1))


def flat_polytope():
    """A simplex with one coordinate fixed to 0 (not free): kept rows must carry the zero."""
    A = np.array([[1.0, 1.0, 1.0, 1.0, 1.0], [0.0, 0.0, 0.0, 0.0, 1.0]])
    return Polytope(A, np.array([1.0, 0.0]))


def quiet(P, method="chr", **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # short runs may not converge: irrelevant here
        return sample(P, method, **kw)


def import_arviz():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # ArviZ announces its refactor with a FutureWarning
        return pytest.importorskip("arviz")


# ------------------------------------------------------------ thinning by halving (the store)
def test_halving_keeps_every_stride_th_row_under_the_cap():
    h = Halving(100, 3)
    seq = np.arange(1000.0)[:, None] * np.ones(3)
    for lo in range(0, 1000, 37):                 # uneven blocks, as the driver feeds them
        h.add(seq[lo:lo + 37])
        assert h.k <= 100 and h.buf.shape[0] <= 100
    # ceil(1000 / 8) = 125 > 100 >= ceil(1000 / 16) = 63: stride 16
    assert h.stride == 16 and h.seen == 1000
    np.testing.assert_array_equal(h.rows[:, 0], np.arange(0, 1000, 16))
    np.testing.assert_array_equal(h.index, np.arange(0, 1000, 16))


@pytest.mark.parametrize("n, cap", [(1, 1), (2, 1), (7, 3), (64, 8), (65, 8), (1000, 999), (4097, 5)])
def test_halving_stride_is_the_smallest_power_of_two_that_fits(n, cap):
    h = Halving(cap, 1)
    rng = np.random.default_rng(n)
    lo = 0
    while lo < n:                                  # random block lengths, including one row
        r = int(rng.integers(1, 2 * cap + 2))
        h.add(np.arange(lo, min(n, lo + r), dtype=float)[:, None])
        lo += r
    s = 1
    while -(-n // s) > cap:
        s *= 2
    assert h.stride == s
    np.testing.assert_array_equal(h.rows[:, 0], np.arange(0, n, s))


def test_halving_without_cap_keeps_all_and_scatters_columns():
    h = Halving(None, 5)
    X = np.random.default_rng(0).random((50, 3))
    cols = np.array([0, 2, 4])
    h.add(X[:20], cols=cols)
    h.add(X[20:], cols=cols)
    out = np.full((50, 5), np.nan)
    h.copy_into(out)
    np.testing.assert_array_equal(out[:, cols], X)
    np.testing.assert_array_equal(out[:, [1, 3]], 0.0)
    np.testing.assert_array_equal(h.rows, out)
    assert h.stride == 1 and h.written == 50


def test_halving_pickles_the_rows_held_and_continues_identically():
    a = Halving(40, 2)
    X = np.random.default_rng(1).random((300, 2))
    a.add(X[:90])
    b = pickle.loads(pickle.dumps(a))
    assert b.buf.shape[0] == a.k                  # the unused rows do not travel
    a.add(X[90:])
    b.add(X[90:])
    np.testing.assert_array_equal(a.rows, b.rows)
    assert (a.stride, a.k, a.seen) == (b.stride, b.k, b.seen)


def test_trace_rows_bounds_the_doubles_of_wide_traces():
    assert ch_mod.trace_rows(1) == ch_mod.TRACE_ROWS
    assert ch_mod.trace_rows(10**7) == ch_mod.TRACE_MIN_ROWS
    for w in (1, 100, 5000):
        assert ch_mod.trace_rows(w) * w <= max(ch_mod.TRACE_DOUBLES, ch_mod.TRACE_MIN_ROWS * w)


# ------------------------------------------------------------ bounded kept samples
@pytest.mark.parametrize("method", ["chr", "billiard"])
def test_max_keep_is_the_evenly_spread_subset_of_all_samples(method):
    P = flat_polytope()
    kw = dict(n_steps=3000, burn_in=100, rng=11)
    full = quiet(P, method, keep_samples=True, **kw)
    part = quiet(P, method, max_keep=100, **kw)
    n = full.n_samples
    np.testing.assert_array_equal(full.sample_index, np.broadcast_to(np.arange(n), (4, n)))
    k = part.samples.shape[1]
    assert 50 < k <= 100 and part.samples.shape == (4, k, P.n)
    idx = part.sample_index[0]
    stride = int(idx[1] - idx[0])
    assert stride & (stride - 1) == 0 and -(-n // stride) <= 100 < -(-n // (stride // 2))
    np.testing.assert_array_equal(idx, np.arange(0, n, stride))
    np.testing.assert_array_equal(part.sample_index, np.broadcast_to(idx, (4, k)))
    np.testing.assert_array_equal(part.samples, full.samples[:, idx])   # bit for bit
    assert np.all(part.samples[:, :, 4] == 0.0)                         # the fixed coordinate
    # keeping changes nothing else
    assert part.mean_sq_distance == full.mean_sq_distance and np.array_equal(part.mean, full.mean)


def test_max_keep_larger_than_the_run_keeps_everything():
    kw = dict(n_steps=900, rng=3)
    full = quiet(simplex(), keep_samples=True, **kw)
    part = quiet(simplex(), max_keep=10**6, **kw)
    np.testing.assert_array_equal(part.samples, full.samples)
    np.testing.assert_array_equal(part.sample_index, full.sample_index)


def test_max_keep_memory_checked_before_burn_in(limit, monkeypatch):
    def no_burn_in(*a, **k):
        raise AssertionError("burn-in started")

    monkeypatch.setattr(driver, "run_burn_in", no_burn_in)
    P = Polytope(np.ones((1, 6)), np.ones(1))
    limit(main_rounds.kept_bytes(4, 1000, 5, 6) * 0.99)
    # a time budget leaves the run length open; max_keep bounds it: checked up front
    with pytest.raises(MemoryLimitError, match=r"kept samples \(max_keep=1000: 4 chains x 1000 samples"):
        sample(P, "chr", time_budget=60.0, max_keep=1000, rng=0)
    # a fixed run shorter than max_keep needs only its own length
    with pytest.raises(AssertionError, match="burn-in started"):
        sample(P, "chr", n_steps=5 * 900, max_keep=1000, rng=0)   # thin 5: 900 samples


@pytest.mark.parametrize("bad", [0, -3, 2.5, "10", True])
def test_max_keep_must_be_a_positive_int(bad):
    with pytest.raises(SamplingError, match="max_keep"):
        sample(simplex(), "chr", n_steps=100, max_keep=bad, rng=0)


def test_keep_cost_reserves_the_copy_of_the_rows_held():
    chs = [ch_mod.Chain(ch_mod.WalkerState(x=np.zeros(2), rng=np.random.default_rng(0), params={}),
                        ch_mod.Accumulators()) for _ in range(3)]
    for c in chs:
        c.acc.keeper = Halving(8, 2)
        c.acc.keeper.add(np.zeros((6, 2)))
        c.acc.keeper.seconds = 0.6              # 0.1 s per row written
    reserve, per_sample = main_rounds.keep_cost(chs)
    assert reserve == pytest.approx(3 * 6 * 0.1) and per_sample == pytest.approx(3 * 0.1)
    for c in chs:
        c.acc.keeper.add(np.zeros((10, 2)))    # 16 fed > 8: stride 2, 3 + 5 rows held: full
        c.acc.keeper.seconds = 1.1             # 11 rows written
    reserve, per_sample = main_rounds.keep_cost(chs)
    assert chs[0].acc.keeper.k == 8 and reserve == pytest.approx(3 * 8 * 0.1) and per_sample == 0.0
    for c in chs:
        c.acc.keeper = None
    assert main_rounds.keep_cost(chs) == (0.0, 0.0)


# ------------------------------------------------------------ traces
def observables(n):
    lab = np.arange(n) % 2
    return [Threshold(0.1, name="small"), LabelHistogram(lab, np.linspace(0, 1, 5), name="h"),
            LabelMean(lab, name="fbar")]


def test_traces_are_the_monitored_g_and_the_scalar_observables():
    P = flat_polytope()
    res = quiet(P, n_steps=4000, rng=5, keep_samples=True, observables=observables(P.n))
    n, X = res.n_samples, res.samples
    assert set(res.traces) == {"g", "small", "fbar"} and res.trace_stride == 1
    g = res.traces["g"]
    assert g.shape == (4, n) and not g.flags.writeable
    # independent route: g from the kept samples and the centre of the trace
    np.testing.assert_allclose(g, ((X - res.state.pilot_mean) ** 2).sum(axis=2), rtol=1e-12)
    # the reported diagnostics are these traces' diagnostics, exactly
    assert res.ess == dg.ess_bulk(g) and res.rhat == dg.rhat(g)
    assert res.mean_sq_distance_stderr in (2 * dg.mcse_mean(g), np.inf)
    np.testing.assert_array_equal(res.traces["small"], (X < 0.1).sum(axis=2))
    lm = res.traces["fbar"]
    assert lm.shape == (4, n, 2)
    np.testing.assert_allclose(lm, np.stack([X[:, :, 0::2].mean(axis=2), X[:, :, 1::2].mean(axis=2)], axis=2),
                               rtol=1e-12)
    assert res.observables["small"].mean == pytest.approx(res.traces["small"].mean(), rel=1e-12)
    np.testing.assert_allclose(res.observables["fbar"].mean, lm.reshape(-1, 2).mean(axis=0), rtol=1e-12)


def test_long_traces_are_thinned_by_halving(monkeypatch):
    monkeypatch.setattr(ch_mod, "TRACE_ROWS", 100)
    monkeypatch.setattr(ch_mod, "TRACE_MIN_ROWS", 10)
    res = quiet(simplex(), n_steps=3 * 1000, rng=2, keep_samples=True, observables=[Threshold(0.2, name="t")])
    s = res.trace_stride
    assert res.n_samples == 1000 and s == 16                  # ceil(1000 / 16) = 63 <= 100 < 125
    full = ((res.samples - res.state.pilot_mean) ** 2).sum(axis=2)
    np.testing.assert_allclose(res.traces["g"], full[:, ::s], rtol=1e-12)
    np.testing.assert_array_equal(res.traces["t"], (res.samples[:, ::s] < 0.2).sum(axis=2))


def test_continued_run_traces_its_own_main_phase():
    a = quiet(simplex(), n_steps=3000, rng=4)
    b = quiet(simplex(), state=a.state, n_steps=1500)
    assert b.traces["g"].shape == (4, b.n_samples)
    assert b.ess == dg.ess_bulk(b.traces["g"])


def test_traces_and_sample_index_round_trip_and_old_encodings_still_decode():
    res = quiet(simplex(), n_steps=3000, rng=6, max_keep=64, observables=observables(4))
    arrays = encode_result(res)
    back = decode_result(arrays)
    assert list(back.traces) == list(res.traces)
    for k, v in res.traces.items():
        assert back.traces[k].dtype == v.dtype and back.traces[k].tobytes() == v.tobytes()
        assert not back.traces[k].flags.writeable
    assert back.sample_index.tobytes() == res.sample_index.tobytes() and back.trace_stride == res.trace_stride
    old = {k: v for k, v in arrays.items()
           if not k.startswith("traces.") and k not in ("sample_index", "trace_stride")}
    was = decode_result(old)
    assert was.traces == {} and was.trace_stride == 1 and was.sample_index is None
    assert was.mean_sq_distance == res.mean_sq_distance


def test_point_polytope_has_no_traces():
    P = Polytope(np.array([[1.0, 1.0], [1.0, -1.0]]), np.array([1.0, 0.0]))
    res = sample(P, "chr", max_keep=5, rng=0)
    assert res.traces == {} and res.sample_index.shape == (4, 1)
    with pytest.raises(SamplingError, match="no traces"):
        res.to_arviz()


# ------------------------------------------------------------ ArviZ
def test_arviz_agrees_with_the_package_diagnostics_of_g():
    az = import_arviz()
    res = quiet(Polytope(np.ones((1, 8)), np.ones(1)), n_steps=7 * 2000, rng=9, observables=observables(8))
    idata = res.to_arviz()
    post = idata.posterior
    assert post["g"].shape == (4, res.n_samples) and post["fbar"].shape == (4, res.n_samples, 2)
    assert "h" not in post and post.attrs["trace_stride"] == 1
    g = res.traces["g"]
    np.testing.assert_array_equal(post["g"].values, g)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ess = float(az.ess(idata, var_names=["g"], method="bulk")["g"])
        rhat = float(az.rhat(idata, var_names=["g"], method="rank")["g"])
        mcse = float(az.mcse(idata, var_names=["g"], method="mean")["g"])
        ess_tail = float(az.ess(idata, var_names=["g"], method="tail")["g"])
    # same algorithms (Vehtari et al. 2021); the package agrees to round-off
    assert abs(dg.ess_bulk(g) - ess) <= 1e-12 * ess and abs(res.ess - ess) <= 1e-12 * ess
    assert abs(dg.rhat(g) - rhat) <= 1e-12 * rhat and abs(res.rhat - rhat) <= 1e-12 * rhat
    assert abs(dg.mcse_mean(g) - mcse) <= 1e-12 * mcse
    assert abs(dg.ess_tail(g) - ess_tail) <= 1e-12 * ess_tail
    assert res.converged and abs(res.mean_sq_distance_stderr - 2 * mcse) <= 1e-12 * mcse


def test_to_arviz_without_arviz_names_the_install(monkeypatch):
    res = quiet(simplex(), n_steps=600, rng=0)
    monkeypatch.setitem(sys.modules, "arviz", None)   # import arviz -> ImportError
    with pytest.raises(ImportError, match="pip install arviz"):
        res.to_arviz()


# ------------------------------------------------------------ progress
def test_progress_bar_shows_budget_error_and_rhat(capsys):
    pytest.importorskip("tqdm")
    res = quiet(simplex(), time_budget=0.5, rng=0, progress=True)
    err = capsys.readouterr().err
    assert "sample[chr]" in err and "/0.5 s" in err and "R-hat" in err and "rel err" in err
    assert res.n_samples >= 4


def test_progress_changes_no_sample(capsys):
    kw = dict(n_steps=4000, rng=8, observables=[Threshold(0.2, name="t")])
    a = quiet(simplex(), **kw)
    b = quiet(simplex(), progress=True, **kw)
    err = capsys.readouterr().err
    assert "sample" in err and "R-hat" in err
    assert a.mean.tobytes() == b.mean.tobytes() and a.mean_sq_distance == b.mean_sq_distance
    assert a.traces["g"].tobytes() == b.traces["g"].tobytes()


def test_execute_bar_names_the_running_task(monkeypatch):
    """The bar's postfix, set before a task runs, names that task (not the last one finished)."""
    pytest.importorskip("tqdm")
    from paper_figs.run import execute as ex_mod
    from paper_figs.run.cache import Cache
    from paper_figs.run.executors import make_executor

    class Task:
        def __init__(self, i):
            self.key, self.i = f"k{i}", i

        def inputs(self):
            return {"i": self.i}

        def label(self):
            return f"task {self.i}"

    seen = []
    import tqdm.auto

    real = tqdm.auto.tqdm

    class Spy(real):
        def set_postfix_str(self, s="", refresh=True):
            seen.append(("postfix", s))
            return super().set_postfix_str(s, refresh)

    monkeypatch.setattr(tqdm.auto, "tqdm", Spy)

    def fn(task):
        seen.append(("run", task.label()))
        return {"v": np.array(task.i)}

    with make_executor(1) as ex:
        out = ex_mod.execute([Task(0), Task(1), Task(2)], fn, ex, Cache(None, enabled=False), progress=True)
    assert all(o.ok for o in out.values())
    for i in range(3):
        run = seen.index(("run", f"task {i}"))
        posts = [s for kind, s in seen[:run] if kind == "postfix"]
        assert posts and f"task {i}" in posts[-1] and "running" in posts[-1]


# ------------------------------------------------------------ clear errors
def test_legacy_random_state_is_refused_naming_what_to_pass():
    with pytest.raises(SamplingError, match=r"rng: a legacy numpy.random.RandomState.*default_rng\(seed\)"):
        sample(simplex(), "chr", n_steps=100, rng=np.random.RandomState(0))


@pytest.mark.parametrize("bad", ["seed", -1, 1.5])
def test_bad_rng_is_refused(bad):
    with pytest.raises(SamplingError, match="rng must be"):
        sample(simplex(), "chr", n_steps=100, rng=bad)


@pytest.mark.parametrize("ok", [None, 3, np.random.SeedSequence(3), np.random.default_rng(3)])
def test_good_rngs_pass(ok):
    options.check_rng(ok)


def _script(tmp_path, body):
    path = tmp_path / "script.py"
    path.write_text(textwrap.dedent(body))
    return path


def test_unguarded_main_script_is_recognised(tmp_path, monkeypatch):
    import types

    main = types.ModuleType("__main__")
    monkeypatch.setitem(sys.modules, "__main__", main)
    main.__file__ = str(_script(tmp_path, "import polytope\nres = polytope.sample(P, jobs=2)\n"))
    assert ch_mod.main_unguarded() == main.__file__
    with pytest.raises(SamplingError, match=r'jobs=2.*if __name__ == "__main__":'):
        ch_mod.explain_broken_start(RuntimeError("broken"), 2)
    main.__file__ = str(_script(tmp_path, "def f():\n    pass\n\nif __name__ == '__main__':\n    f()\n"))
    assert ch_mod.main_unguarded() is None
    assert ch_mod.explain_broken_start(RuntimeError("broken"), 2) is None   # the caller re-raises
    del main.__file__                                                       # interactive
    assert ch_mod.main_unguarded() is None


@pytest.mark.slow
def test_jobs_in_a_script_without_guard_raises_sampling_error(tmp_path):
    path = _script(tmp_path, """
        import numpy as np
        from polytope import Polytope
        from polytope.sampling import sample
        sample(Polytope(np.ones((1, 4)), np.ones(1)), "chr", n_steps=400, jobs=2, rng=0)
    """)
    p = subprocess.run([sys.executable, str(path)], capture_output=True, text=True, timeout=300,
                       env={**__import__("os").environ, "OMP_NUM_THREADS": "1"})
    assert p.returncode != 0
    last = p.stderr.strip().splitlines()[-1]
    assert last.startswith("polytope.errors.SamplingError: jobs=2") and "__main__" in last


@pytest.mark.slow
def test_bounded_keeping_and_traces_identical_with_jobs():
    kw = dict(n_steps=3000, rng=12, max_keep=50, observables=[Threshold(0.2, name="t")])
    a = quiet(simplex(), **kw)
    b = quiet(simplex(), jobs=2, **kw)
    assert a.samples.tobytes() == b.samples.tobytes()
    assert a.sample_index.tobytes() == b.sample_index.tobytes()
    for k in a.traces:
        assert a.traces[k].tobytes() == b.traces[k].tobytes()
