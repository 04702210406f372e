"""Tests of paper_figs's task layer: complete needs, the observable registry, the optimal
face at tau_m, and the sample payload through the cache."""

import numpy as np
import pytest

from paper_figs.run import observables as obs
from paper_figs.run.cache import Cache
from paper_figs.cli import SampleView
from paper_figs.run.codecs import decode_sample, network_from_payload
from paper_figs.run.config import tiny_config
from paper_figs.errors import ConfigError
from paper_figs.run.plan import Need, PackingTask, Tau, plan_samples
from paper_figs.run.workers import run_packing_task, run_sample_task

ALL = frozenset(obs.NAMES)


def test_a_need_is_validated_not_patched_and_built_from_loose_values_by_of():
    with pytest.raises(ConfigError, match="frozenset"):
        Need(5.0, Tau.frac(0.5), {"zeff"})
    with pytest.raises(ConfigError, match="ladder"):
        Need(5.0, Tau.frac(0.5), ladder=(1, 2))
    with pytest.raises(ConfigError, match="ladder"):
        Need(5.0, Tau.frac(0.5), ladder=(0.5, -1.0))
    n = Need.of(5, Tau.frac(0.5), ["zeff", "hist"], replicate=1, ladder=[1, 2])
    assert n == Need(5.0, Tau.frac(0.5), frozenset({"zeff", "hist"}), 1, 1.0, True, (1.0, 2.0))
    assert isinstance(n.observables, frozenset) and all(isinstance(b, float) for b in n.ladder)


def test_point_observables_bin_exactly_as_the_streaming_observables():
    """A single network through the registry's at_point equals the polytope accumulators fed
    that one sample, edges and out-of-range values included; the errors are exactly 0."""
    cfg = tiny_config()
    task = type("T", (), dict(n_f_bins=cfg.n_f_bins, f_hist_max=cfg.f_hist_max,
                              zero_threshold=cfg.zero_threshold, observables=ALL))()
    e = obs.force_edges(cfg.n_f_bins, cfg.f_hist_max, cfg.zero_threshold)
    x = np.array([0.0, 5e-4, e[1], e[-1], 5.0, -1e-17, 0.7, 1.3, 2e-4, 3.9, 1.0, 0.05])
    labels = np.array([0, 0, 1, 1, 2, 2, 0, 1, 2, 0, 3, 3])
    point = obs.at_point(task, x, labels)
    free = np.ones(x.size, bool)
    for spec in obs.specs_for(task, labels):
        acc = spec.bind(free, x.size)
        acc.update(x[None, :])
        want = acc.finalize([acc])
        got = point[spec.name]
        assert type(got) is type(want)
        if spec.name == "hist":
            for f in ("edges", "counts", "underflow", "overflow", "n_per_label", "density"):
                np.testing.assert_array_equal(getattr(got, f), getattr(want, f), err_msg=f)
            assert got.n_samples == want.n_samples == 1 and np.all(got.density_stderr == 0)
        elif spec.name == "fbar":
            np.testing.assert_allclose(got.mean, want.mean, rtol=1e-14)
            np.testing.assert_array_equal(got.n_per_label, want.n_per_label)
            assert np.all(got.stderr == 0)
        else:
            assert got.mean == want.mean and got.threshold == want.threshold and got.stderr == 0.0
    assert set(point) == {s.name for s in obs.specs_for(task, labels)}


def _endpoint_task(pk, z):
    cfg = tiny_config(z_values=(z,))
    tasks, _, _ = plan_samples(cfg, [Need(z, Tau.frac(1.0), ALL)], {z: float(pk["tau_max"])})
    (t,) = tasks
    assert t.endpoint and t.tau == pk["tau_max"]
    return t


def test_at_tau_m_the_optimal_face_is_a_single_network_when_it_is_a_vertex():
    pk = run_packing_task(PackingTask(64, 5.0, 0))
    t = _endpoint_task(pk, 5.0)
    pay = run_sample_task(t, pk)
    res = decode_sample(pay)
    assert res.dim == 0 and res.mean_sq_distance == 0.0 and res.mean_sq_distance_stderr == 0.0
    # the face's point is the LP vertex that carries tau_m
    np.testing.assert_allclose(res.mean, pk["f_at_tau_max"], atol=1e-9)
    v = SampleView(t, pay, cached=False)
    assert v.exact and v.L == 0.0 and v.rel_err_L is None and v.uncertain == ""
    from analysis.coordination import threshold_name
    for th in obs.zeff_thresholds():
        r = res.observables[threshold_name(th)]
        assert r.mean == np.count_nonzero(res.mean < th) and r.stderr == 0.0
    h = res.observables["hist"]
    assert np.all(h.counts.sum(axis=1) + h.overflow + h.underflow == h.n_per_label)
    np.testing.assert_array_equal(v.observable("snapshot"), res.mean)


def test_at_tau_m_an_optimal_face_of_positive_dimension_is_sampled():
    """N = 64, z = 6, seed 2: the face at tau_m has dim 3; L there is its own size."""
    pk = run_packing_task(PackingTask(64, 6.0, 2))
    t = _endpoint_task(pk, 6.0)
    pay = run_sample_task(t, pk)
    res = decode_sample(pay)
    assert res.dim == 3 and res.converged
    assert 0 < res.mean_sq_distance and 0 < res.mean_sq_distance_stderr < 0.1 * res.mean_sq_distance
    assert set(res.observables) >= {"hist", "fbar"}
    # the snapshot is a network of the face: balanced, carrying tau_m, non-negative
    import yielding
    net = network_from_payload(pk)
    f = SampleView(t, pay, cached=False).observable("snapshot")
    assert f.min() >= -1e-12
    sigma = yielding.stress_tensor(net, f)
    np.testing.assert_allclose([sigma[0, 0], sigma[1, 1], 2 * sigma[0, 1]], [0.5, 0.5, pk["tau_max"]],
                               atol=1e-9)
    assert np.abs(yielding.force_balance_matrix(net) @ f).max() < 1e-9


def test_a_sample_payload_reads_back_bit_identically_from_the_cache(tmp_path):
    pk = run_packing_task(PackingTask(64, 5.0, 0))
    cfg = tiny_config()
    tasks, _, _ = plan_samples(cfg, [Need(5.0, Tau.frac(0.5), ALL)], {5.0: float(pk["tau_max"])})
    (t,) = tasks
    pay = run_sample_task(t, pk)
    pay.pop("first_pass_payload", None)
    cache = Cache(tmp_path)
    cache.store(t.key, t.inputs(), pay, t.observables)
    back = cache.load(t.key, t.inputs(), t.observables)
    a, b = decode_sample(pay), decode_sample(back)
    for f in ("mean", "var", "mean_stderr"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
    for f in ("mean_sq_distance", "mean_sq_distance_stderr", "rhat", "ess", "converged", "dim",
              "n_samples", "method", "warnings", "counters"):
        assert getattr(a, f) == getattr(b, f), f
    assert set(a.observables) == set(b.observables)
    np.testing.assert_array_equal(a.observables["hist"].counts, b.observables["hist"].counts)
    np.testing.assert_array_equal(a.state.x, b.state.x)
    assert a.state.rng_states == b.state.rng_states
    va, vb = SampleView(t, pay, False), SampleView(t, back, True)
    assert (va.L, va.L_stderr, va.uncertain) == (vb.L, vb.L_stderr, vb.uncertain)
    np.testing.assert_array_equal(va.observable("snapshot"), vb.observable("snapshot"))
