"""Tests of paper_figs.run.cache: content keys, verified atomic files, corruption handling."""

import os

import numpy as np
import pytest

from paper_figs.run.cache import Cache, CorruptEntry, decode, encode, package_version, task_key
from paper_figs.errors import CacheError
from paper_figs.run.executors import make_executor
from paper_figs.run.execute import execute

INPUTS = {"kind": "sample", "z": 5.0, "tau": 0.2, "N": 64, "nested": {"a": [1, 2.5, "x"]}}


def payload():
    return {"L2": 12.5, "n": 7, "ok": True, "name": "billiard", "none": None,
            "vec": np.arange(5, dtype=float) / 3, "ints": np.array([1, 2, 3], dtype=np.int64),
            "mat": np.eye(3)[:2], "empty": np.zeros(0)}


def test_encode_decode_round_trip_is_exact():
    back, inputs = decode(encode(payload(), INPUTS))
    want = payload()
    assert set(back) == set(want)
    for k, v in want.items():
        if isinstance(v, np.ndarray):
            assert back[k].dtype == v.dtype and back[k].shape == v.shape
            np.testing.assert_array_equal(back[k], v)
        else:
            assert back[k] == v and type(back[k]) is type(v)
    assert inputs["z"] == repr(5.0) and inputs["nested"]["a"][2] == "x"


def test_task_key_depends_on_inputs_and_version():
    k = task_key(INPUTS)
    assert k == task_key(dict(INPUTS))                       # deterministic, order-free
    assert k == task_key(dict(reversed(list(INPUTS.items()))))
    assert k != task_key({**INPUTS, "tau": 0.2000000001})
    assert k != task_key(INPUTS, version=package_version() + ".post1")
    with pytest.raises(TypeError, match="JSON-like"):
        task_key({"x": object()})


def test_store_load_round_trip(tmp_path):
    c = Cache(tmp_path / "c")
    key = task_key(INPUTS)
    assert c.load(key, INPUTS) is None
    path = c.store(key, INPUTS, payload(), frozenset({"fbar"}))
    assert path.name == f"{key}.fbar.sfn" and path.exists()
    back = c.load(key, INPUTS, frozenset({"fbar"}))
    np.testing.assert_array_equal(back["vec"], payload()["vec"])
    assert back["L2"] == 12.5 and back["none"] is None
    assert (c.stats.hits, c.stats.misses, c.stats.written, c.stats.corrupt) == (1, 1, 1, 0)
    assert not [p for p in (tmp_path / "c").iterdir() if p.name.endswith(".tmp")]


def test_superset_of_observables_satisfies_a_smaller_request(tmp_path):
    c = Cache(tmp_path)
    key = task_key(INPUTS)
    c.store(key, INPUTS, payload(), frozenset({"fbar", "zeff"}))
    assert c.load(key, INPUTS, frozenset({"zeff"})) is not None
    assert c.load(key, INPUTS, frozenset()) is not None
    assert c.load(key, INPUTS, frozenset({"hist"})) is None


@pytest.mark.parametrize("damage", ["flip", "truncate", "empty", "append", "magic"])
def test_corrupt_or_partial_file_is_detected_and_deleted(tmp_path, damage):
    c = Cache(tmp_path)
    key = task_key(INPUTS)
    p = c.store(key, INPUTS, payload())
    blob = bytearray(p.read_bytes())
    if damage == "flip":
        blob[len(blob) // 2] ^= 0xFF
    elif damage == "truncate":
        blob = blob[: len(blob) - 20]
    elif damage == "empty":
        blob = bytearray()
    elif damage == "append":
        blob += b"junk"
    else:
        blob[0:4] = b"XXXX"
    p.write_bytes(bytes(blob))
    with pytest.raises(CorruptEntry):
        decode(bytes(blob))
    assert c.load(key, INPUTS) is None
    assert c.stats.corrupt == 1 and not p.exists()


def test_file_under_the_wrong_key_is_not_trusted(tmp_path):
    c = Cache(tmp_path)
    other = {**INPUTS, "tau": 0.3}
    p = c.store(task_key(other), other, payload())
    key = task_key(INPUTS)
    os.replace(p, c.path(key, "base"))   # a valid file whose stored inputs differ
    assert c.load(key, INPUTS) is None and c.stats.corrupt == 1


def test_failed_write_leaves_no_partial_file(tmp_path, monkeypatch):
    c = Cache(tmp_path)
    key = task_key(INPUTS)

    def boom(src, dst):
        raise OSError("disk full")
    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError, match="disk full"):
        c.store(key, INPUTS, payload())
    assert list(tmp_path.iterdir()) == []


def test_disabled_cache_never_reads_or_writes(tmp_path):
    c = Cache(tmp_path / "x", enabled=False)
    key = task_key(INPUTS)
    assert c.store(key, INPUTS, payload()) is None
    assert c.load(key, INPUTS) is None
    assert not (tmp_path / "x").exists()


def test_cache_dir_that_is_a_file_is_a_named_error(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(CacheError, match="cache_dir"):
        Cache(f)


class _T:
    """A minimal task: anything with key, inputs(), observables and label()."""

    def __init__(self, i):
        self.i = i
        self.observables = frozenset()

    def inputs(self):
        return {"kind": "dummy", "i": self.i}

    @property
    def key(self):
        return task_key(self.inputs())

    def label(self):
        return f"dummy {self.i}"


def test_execute_recomputes_a_corrupted_entry_and_reuses_the_others(tmp_path):
    calls = []

    def fn(t):
        calls.append(t.i)
        return {"value": float(t.i) ** 2}

    c = Cache(tmp_path)
    tasks = [_T(i) for i in range(4)]
    with make_executor(1) as ex:
        out = execute(tasks, fn, ex, c)
        assert sorted(calls) == [0, 1, 2, 3]
        p = next(tmp_path.glob(f"{tasks[2].key}.*.sfn"))
        b = bytearray(p.read_bytes())
        b[-12] ^= 0x01          # damage the archive body: checksum no longer matches
        p.write_bytes(bytes(b))
        calls.clear()
        out = execute(tasks, fn, ex, c)
    assert calls == [2]
    assert c.stats.corrupt == 1
    assert [out[t.key].payload["value"] for t in tasks] == [0.0, 1.0, 4.0, 9.0]
    assert [out[t.key].cached for t in tasks] == [True, True, False, True]


def test_execute_reports_a_failed_task_and_goes_on(tmp_path):
    def fn(t):
        if t.i == 1:
            raise ValueError("bad input i=1")
        return {"value": t.i}

    with make_executor(1) as ex:
        out = execute([_T(0), _T(1), _T(2)], fn, ex, Cache(tmp_path))
    assert out[_T(1).key].error == "ValueError: bad input i=1"
    assert out[_T(0).key].ok and out[_T(2).key].ok
    assert len(list(tmp_path.glob("*.sfn"))) == 2     # a failure is never cached
