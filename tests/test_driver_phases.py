"""The phases of ``sample`` on their own: validation, round sizing, burn-in verdicts, chain state.

The round-sizing and burn-in decisions are pure functions of measured
numbers, so they are tested here without running chains.
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest

from polytope.errors import SamplingError
from polytope.polytope import Polytope
from polytope.sampling import KERNELS, sample
from polytope.sampling import burn_in, main_rounds, options
from polytope.sampling.burn_in import burn_in_verdict
from polytope.sampling.main_rounds import first_round_size, next_round_size, sample_cap
from polytope.sampling.options import validate_options


def simplex(k=4):
    return Polytope(np.ones((1, k)), np.ones(1))


def quiet(P, method, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return sample(P, method, **kw)


# ------------------------------------------------------------ round sizing (pure)
def test_fixed_n_steps_stops_at_the_cap():
    assert next_round_size(1000, max_samples=1000) == (0, "n_steps")
    assert next_round_size(1200, max_samples=1000) == (0, "n_steps")


def test_target_reached_only_when_converged():
    kw = dict(rel=0.01, ess=500.0, rhat=1.001, target_rel_error=0.02)
    assert next_round_size(500, converged=True, **kw) == (0, "target_rel_error")
    size, why = next_round_size(500, converged=False, **kw)
    assert why is None and size >= 1
    # the target is checked before the cap: a run that meets both says "target_rel_error"
    assert next_round_size(500, converged=True, max_samples=500, **kw) == (0, "target_rel_error")
    assert next_round_size(500, converged=False, max_samples=500, **kw) == (0, "n_steps")


def test_default_growth_doubles_the_run():
    # time budget far away, no target: the next round is as long as the run so far (>= 8)
    assert next_round_size(300, elapsed=0.0, rate=1e9, time_budget=1e6) == (300, None)
    assert next_round_size(3, elapsed=0.0, rate=1e9, time_budget=1e6) == (8, None)


@pytest.mark.parametrize("rel, expect", [
    (0.04, int(100 * (2.0 ** 2 - 1) * 1.1)),   # missing error: (rel / target)^2 - 1 more, 10 % margin
    (0.021, 25),                               # nearly there: at least done / 4
    (1.0, 400),                                # far off: at most 4 done
])
def test_target_sizing_from_missing_error(rel, expect):
    size, why = next_round_size(100, rel=rel, ess=1000.0, rhat=1.0, converged=True, target_rel_error=0.02)
    assert why is None and size == expect


def test_target_sizing_from_missing_ess_and_rhat():
    # ESS 100 of 400: 3 times the run (with 10 % margin); R-hat not below 1.01: half the run
    size, _ = next_round_size(100, rel=0.001, ess=100.0, rhat=1.0, target_rel_error=0.02)
    assert size == int(100 * 3 * 1.1)
    size, _ = next_round_size(100, rel=0.001, ess=1000.0, rhat=1.2, target_rel_error=0.02)
    assert size == 50
    # unmeasured (nan) R-hat counts as not converged
    size, _ = next_round_size(100, rel=np.inf, ess=1000.0, rhat=np.nan, target_rel_error=0.02)
    assert size == 50


def test_time_budget_sizing_and_stop():
    # 1 s left at 50 samples/s: half of the 50 samples that fit
    assert next_round_size(100, elapsed=9.0, rate=50.0, time_budget=10.0) == (25, None)
    # a few samples left: all of them (a round too small to matter)
    assert next_round_size(100, elapsed=9.875, rate=48.0, time_budget=10.0) == (6, None)
    # less than one sample fits, or the budget is spent
    assert next_round_size(100, elapsed=9.99, rate=50.0, time_budget=10.0) == (0, "time_budget")
    assert next_round_size(100, elapsed=10.0, rate=1e9, time_budget=10.0) == (0, "time_budget")
    # the cap still applies
    assert next_round_size(100, elapsed=0.0, rate=1e9, time_budget=10.0, max_samples=130) == (30, None)


def test_round_sizes_are_positive_whatever_the_numbers():
    rng = np.random.default_rng(0)
    for _ in range(500):
        done = int(rng.integers(1, 10**6))
        size, why = next_round_size(
            done, rel=float(rng.uniform(0, 1)), ess=float(rng.uniform(0, 2000)),
            rhat=float(rng.uniform(0.99, 1.5)), converged=bool(rng.integers(2)),
            elapsed=float(rng.uniform(0, 20)), rate=float(rng.uniform(0.1, 1e4)),
            max_samples=int(done + rng.integers(0, 10**5)), time_budget=10.0, target_rel_error=0.01)
        assert (why is None and size >= 1) or (why is not None and size == 0)


def test_first_round_and_cap():
    assert sample_cap(1000, 3, None, None) == 334 and sample_cap(0, 3, None, None) == 0
    assert sample_cap(None, 3, None, None) == main_rounds.DEFAULT_SAMPLES
    assert sample_cap(None, 3, 1.0, None) is None
    assert first_round_size(block_samples=64, max_samples=500, adaptive=False) == 500
    assert first_round_size(block_samples=64, max_samples=None, adaptive=True) == 64
    assert first_round_size(block_samples=10**6, max_samples=100, adaptive=True) == 100
    # little time left: never below MIN_FIRST_ROUND
    assert first_round_size(block_samples=64, max_samples=None, adaptive=True, time_left=1e-6,
                            burn_rate=10.0) == main_rounds.MIN_FIRST_ROUND


@pytest.mark.parametrize("kw, expect", [
    (dict(cut=True, adaptive=False, agreed=True, late=False, doublings=0), "time_budget"),
    (dict(cut=False, adaptive=True, agreed=False, late=True, doublings=0), "time_budget"),
    (dict(cut=False, adaptive=False, agreed=False, late=False, doublings=0), "burn_in"),
    (dict(cut=False, adaptive=True, agreed=True, late=False, doublings=3), "rhat"),
    (dict(cut=False, adaptive=True, agreed=False, late=False, doublings=burn_in.MAX_BURN_DOUBLINGS),
     "max_doublings"),
    (dict(cut=False, adaptive=True, agreed=False, late=False, doublings=0), None),
])
def test_burn_in_verdict(kw, expect):
    assert burn_in_verdict(**kw) == expect


# ------------------------------------------------------------ validation and continuation
def test_validate_options_is_frozen_and_resolves_method():
    opts = validate_options(simplex(), "auto", n_steps=10)
    assert opts.method == "chr" and opts.chains == options.DEFAULT_CHAINS and not opts.continuing
    with pytest.raises(dataclasses.FrozenInstanceError):
        opts.chains = 2


def test_start_chains_give_walker_states_and_empty_accumulators():
    """A chain is the state its kernel steps plus the driver's accumulators, kept apart;
    the walkers hold what a ChainState stores, and the pair pickles (jobs > 1)."""
    import pickle

    from polytope.sampling.chains import Accumulators, Chain, WalkerState
    from polytope.sampling.starts import start_chains

    P = simplex()
    start = start_chains(P, validate_options(P, "har", chains=3, n_steps=10), 0)
    assert len(start.chains) == 3
    for c in start.chains:
        assert isinstance(c, Chain) and isinstance(c.walker, WalkerState) and isinstance(c.acc, Accumulators)
        assert c.walker.counter == 0 and c.walker.counters == {} and c.walker.kstate == KERNELS["har"].init_state()
        assert c.acc.moments is None and c.acc.trace == [] and c.acc.collected == []
        back = pickle.loads(pickle.dumps(c))
        assert np.array_equal(back.walker.x, c.walker.x)
        assert back.walker.rng.bit_generator.state == c.walker.rng.bit_generator.state
    # distinct generators, one per chain
    assert len({str(c.walker.rng.bit_generator.state) for c in start.chains}) == 3


def test_explicit_chains_differing_from_state_is_an_error():
    P = simplex()
    r = quiet(P, "chr", n_steps=100, chains=2, rng=0)
    with pytest.raises(SamplingError, match=r"chains=4 differs from the state's 2 chains"):
        sample(P, state=r.state, chains=4, n_steps=100)
    with pytest.raises(SamplingError, match=r"chains=3 differs from the state's 2 chains"):
        sample(P, state=r.state, chains=3, n_steps=100)
    # the default (None) and the state's own number both continue
    assert quiet(P, "chr", state=r.state, n_steps=100).chains == 2
    assert quiet(P, "chr", state=r.state, chains=2, n_steps=100).chains == 2
    with pytest.raises(SamplingError, match="thin=5 differs"):
        sample(P, state=r.state, thin=5, n_steps=100)


def test_kernel_counters_live_in_the_state_not_in_the_parameters():
    P = simplex()
    r = quiet(P, "ball", n_steps=120, burn_in=60, chains=2, thin=3, rng=2)
    for p, k in zip(r.state.kernel_params, r.state.kernel_states):
        assert set(p) == set(KERNELS["ball"].option_defaults)
        assert k["steps_done"] == 60 + 120 and k["adapt_steps"] > 0
    r2 = quiet(P, "ball", state=r.state, n_steps=30)
    assert [k["steps_done"] for k in r2.state.kernel_states] == [210, 210]
    assert r2.state.kernel_params == r.state.kernel_params  # frozen after burn-in


def test_har_run_split_by_its_state_equals_one_run():
    # the step counter travels in the state: two calls equal one, bit for bit
    from polytope.sampling.geometry import build_geometry

    P = simplex(30)
    geom = build_geometry(P)
    k = KERNELS["har"](geom)
    st = k.init_state()
    x1, x2 = geom.center.copy(), geom.center.copy()
    o1, o2 = np.empty((70, geom.n_free)), np.empty((70, geom.n_free))
    r1, r2 = np.random.default_rng(3), np.random.default_rng(3)
    k.run(x1, 13, 1, r1, o1[:13], st)
    k.run(x1, 57, 1, r1, o1[13:], st)
    k.run(x2, 70, 1, r2, o2, k.init_state())
    assert st == {"steps_done": 70}
    assert np.array_equal(o1, o2)


def test_burn_in_collection_is_bounded_and_keeps_every_stride_th_sample(monkeypatch):
    """Burn-in samples kept for the pilot fit and the phase tail stay under the cap
    (rows of n doubles), halving by stride; the rows kept are samples 0, s, 2s, ..."""
    from polytope.sampling import chains as ch_mod

    monkeypatch.setattr(ch_mod, "COLLECT_CAP_DOUBLES", 300)
    monkeypatch.setattr(ch_mod, "COLLECT_MIN_ROWS", 40)
    c = ch_mod.Accumulators()
    seq = np.arange(1000.0)[:, None] * np.ones(3)
    for lo in range(0, 1000, 37):                 # uneven blocks, as the driver feeds them
        c.collect(seq[lo:lo + 37])
        assert c.collect_rows <= 100              # max(40, 300 // 3)
    assert c.collect_stride == 16                 # 1000 / 8 rows > 100 >= 1000 / 16
    X = c.take_collected()
    np.testing.assert_array_equal(X[:, 0], np.arange(0, 1000, 16))
    assert c.collected == [] and c.collect_stride == 1 and c.collect_seen == 0


def test_burn_in_collection_below_the_cap_keeps_everything():
    from polytope.sampling.chains import Accumulators

    c = Accumulators()
    X = np.random.default_rng(1).random((500, 2))
    c.collect(X[:200])
    c.collect(X[200:])
    np.testing.assert_array_equal(c.take_collected(), X)
    assert c.take_collected() is None
