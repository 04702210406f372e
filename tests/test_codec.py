"""Codec of sampling results: SampleResult / ChainState <-> flat dicts of numpy arrays.

Round trips go through ``np.savez(..., allow_pickle=False)`` and ``np.load``
and are compared bit for bit (``tobytes``), so a float that changed in its
last bit, a nan that became a number or an int that became a float fails.
"""

from __future__ import annotations

import dataclasses
import io
import math
import warnings

import numpy as np
import pytest

from polytope.errors import SamplingError
from polytope.polytope import Polytope
from polytope.sampling import (ChainState, HistogramResult, LabelHistogram, LabelMean, LabelMeanResult,
                               SampleResult, Threshold, ThresholdResult, decode_result, decode_state,
                               encode_result, encode_state, sample)

METHODS = ("chr", "har", "ball", "billiard")


def simplex4():
    return Polytope(np.ones((1, 4)), np.ones(1))


def observables():
    lab = np.array([0, 0, 1, 1])
    return (LabelHistogram(lab, np.linspace(0.0, 1.0, 6), name="hist"), LabelMean(lab, name="fbar"),
            Threshold(0.2, name="zeff_0.2"))


def run(P, method, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # short runs may not converge: irrelevant here
        return sample(P, method, **kw)


def through_npz(arrays):
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    buf.seek(0)
    with np.load(buf, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def assert_same(a, b, where):
    """Equal to the bit: arrays by dtype, shape and bytes; floats by bytes; containers recursively."""
    if isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray), where
        assert a.dtype == b.dtype and a.shape == b.shape, where
        assert np.ascontiguousarray(a).tobytes() == np.ascontiguousarray(b).tobytes(), where
    elif isinstance(a, (float, np.floating)):
        assert isinstance(b, float), where
        assert np.float64(a).tobytes() == np.float64(b).tobytes(), where
    elif isinstance(a, dict):
        assert isinstance(b, dict) and list(a) == list(b), where
        for k in a:
            assert_same(a[k], b[k], f"{where}[{k!r}]")
    elif isinstance(a, (tuple, list)):
        assert type(a) is type(b) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same(x, y, f"{where}[{i}]")
    elif dataclasses.is_dataclass(a):
        assert type(a) is type(b), where
        for f in dataclasses.fields(a):
            assert_same(getattr(a, f.name), getattr(b, f.name), f"{where}.{f.name}")
    else:
        same_int = (isinstance(a, (int, np.integer)) and not isinstance(a, (bool, np.bool_))
                    and type(b) is int and int(a) == b)
        assert (a == b and type(a) is type(b)) or same_int, where


@pytest.mark.parametrize("keep", [False, True])
@pytest.mark.parametrize("method", METHODS)
def test_round_trip_every_field(method, keep):
    res = run(simplex4(), method, n_steps=300, burn_in=60, chains=3, rng=4, observables=observables(),
              keep_samples=keep)
    arrays = encode_result(res)
    assert all(isinstance(v, np.ndarray) and v.dtype != object for v in arrays.values())
    assert ("samples" in arrays) == keep
    assert str(arrays["obs.zeff_0.2.type"]) == "ThresholdResult"
    back = decode_result(through_npz(arrays))
    assert_same(res, back, "result")
    assert isinstance(back.observables["hist"], HistogramResult)
    assert isinstance(back.observables["fbar"], LabelMeanResult)
    assert isinstance(back.observables["zeff_0.2"], ThresholdResult)
    assert isinstance(back.state, ChainState) and isinstance(back.warnings, tuple)
    # the counters hold a nan-free nested dict and a float that may be nan
    assert isinstance(back.counters["burn_in"], dict)
    assert math.isnan(back.counters["burn_in_rhat"]) == math.isnan(res.counters["burn_in_rhat"])
    for name in ("mean", "var", "mean_stderr"):
        assert not getattr(back, name).flags.writeable


def test_round_trip_not_converged_keeps_inf_errors():
    res = run(simplex4(), "chr", n_steps=30, burn_in=30, rng=0, observables=observables())
    assert not res.converged
    back = decode_result(through_npz(encode_result(res)))
    assert back.mean_sq_distance_stderr == np.inf
    assert back.observables["zeff_0.2"].stderr == np.inf
    assert_same(res, back, "result")


@pytest.mark.parametrize("keep", [False, True])
def test_dim0_result_round_trip(keep):
    P = Polytope(np.array([[1.0, 1.0], [1.0, -1.0]]), np.array([1.0, 0.0]))
    res = sample(P, rng=0, keep_samples=keep)
    assert res.state is None
    arrays = encode_result(res)
    assert not any(k.startswith("state.") for k in arrays)
    assert encode_state(None) == {} and decode_state(arrays) is None
    back = decode_result(through_npz(arrays))
    assert back.state is None and back.observables == {}
    if keep:
        assert np.array_equal(back.samples, res.samples) and back.samples.shape == (4, 1, 2)
        back = dataclasses.replace(back, samples=res.samples)
    assert_same(res, back, "result")


@pytest.mark.parametrize("method", METHODS)
def test_continuation_from_decoded_state_is_bit_identical(method):
    P = simplex4()
    r1 = run(P, method, n_steps=200, chains=2, rng=7, rounding="pilot" if method == "har" else None)
    arrays = encode_state(r1.state)
    assert set(arrays) == {"state." + f.name for f in dataclasses.fields(ChainState)
                           if getattr(r1.state, f.name) is not None}
    decoded = decode_state(through_npz(arrays))
    assert_same(r1.state, decoded, "state")
    a = run(P, method, state=r1.state, n_steps=150, keep_samples=True, observables=observables())
    b = run(P, method, state=decoded, n_steps=150, keep_samples=True, observables=observables())
    assert np.array_equal(a.samples, b.samples)
    assert_same(a.state, b.state, "continued state")
    assert a.mean_sq_distance == b.mean_sq_distance


def test_state_keys_compose_with_result_keys():
    res = run(simplex4(), "har", n_steps=100, chains=2, rng=1)
    full = encode_result(res)
    st = encode_state(res.state)
    assert all(full[k].tobytes() == v.tobytes() for k, v in st.items())
    assert_same(decode_state(full), res.state, "state")


def test_decode_ignores_foreign_keys_and_names_missing_ones():
    res = run(simplex4(), "chr", n_steps=100, chains=2, rng=1)
    arrays = encode_result(res)
    arrays["tau"] = np.array(0.3)  # a payload's own entry
    assert decode_result(arrays).rhat == res.rhat
    del arrays["ess"]
    with pytest.raises(SamplingError, match="'ess'"):
        decode_result(arrays)
    st = encode_state(res.state)
    del st["state.kernel_states"]
    with pytest.raises(SamplingError, match="state.kernel_states"):
        decode_state(st)


def test_unknown_observable_type_named():
    res = run(simplex4(), "chr", n_steps=100, chains=2, rng=1, observables=observables())
    arrays = encode_result(res)
    arrays["obs.fbar.type"] = np.array("Nope")
    with pytest.raises(SamplingError, match="Nope"):
        decode_result(arrays)


def test_every_result_type_is_covered():
    # a new observable result type must be added to the codec's registry
    from polytope.sampling import result as rmod

    types = {c for c in vars(rmod).values() if isinstance(c, type) and dataclasses.is_dataclass(c)}
    assert types - {SampleResult, ChainState} == set(rmod._OBSERVABLE_RESULTS.values())
