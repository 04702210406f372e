"""Packing validation and the two file formats (yielding.packing)."""

from __future__ import annotations

import numpy as np
import pytest

import yielding

from yielding import Packing, load_packing, write_packing
from yielding.errors import InvalidPackingError


def _random_packing(seed=0, n=20, meta=None):
    rng = np.random.default_rng(seed)
    box = np.array([7.3, 5.1])
    pos = rng.uniform(0, 1, size=(n, 2)) * box
    radii = rng.uniform(0.2, 0.6, size=n)
    return Packing(pos, radii, box, meta if meta is not None else {"potential": "wca", "phi": 0.5, "seed": seed})


def test_wrapping_and_private_read_only_copies():
    pos = np.array([[-0.25, 3.0], [10.5, -7.0], [-1e-17, 0.0]])
    radii = np.array([0.5, 0.5, 0.5])
    p = Packing(pos, radii, [10.0, 4.0])
    np.testing.assert_array_equal(p.positions, [[9.75, 3.0], [0.5, 1.0], [0.0, 0.0]])
    assert np.all(p.positions >= 0) and np.all(p.positions < p.box)
    assert pos[0, 0] == -0.25  # caller's array untouched
    for a in (p.positions, p.radii, p.box):
        assert not a.flags.writeable
    with pytest.raises(AttributeError):
        p.radii = radii  # frozen
    with pytest.raises(TypeError):
        p.meta["x"] = 1  # read-only mapping
    assert p.n == 3
    assert p.phi == pytest.approx(3 * np.pi * 0.25 / 40.0, rel=1e-15)


def test_scalar_box_is_square():
    p = Packing([[0, 0], [1, 1]], [0.5, 0.5], 3.0)
    np.testing.assert_array_equal(p.box, [3.0, 3.0])


@pytest.mark.parametrize("kwargs, match", [
    (dict(positions=[[np.nan, 0], [1, 1]]), "positions must be finite"),
    (dict(positions=[[np.inf, 0], [1, 1]]), "positions must be finite"),
    (dict(radii=[0.5, np.nan]), "radii must be finite; entry 1 is nan"),
    (dict(radii=[0.5, np.inf]), "radii must be finite; entry 1 is inf"),
    (dict(radii=[0.5, 0.0]), r"radii must be > 0.0 everywhere; entry 1 is 0.0"),
    (dict(radii=[-0.1, 0.5]), r"radii must be > 0.0 everywhere; entry 0 is -0.1"),
    (dict(positions=[[0, 0]], radii=[0.5]), "N >= 2"),
    (dict(box=[0.0, 3.0]), "box must be > 0.0 everywhere; entry 0 is 0.0"),
    (dict(box=[-1.0, 3.0]), "box must be > 0.0 everywhere; entry 0 is -1.0"),
    (dict(box=[np.nan, 3.0]), "box must be finite; entry 0 is nan"),
    (dict(box=[1.0, 2.0, 3.0]), r"box must have shape \(2,\)"),
    (dict(positions=[[0, 0, 0], [1, 1, 1]]), r"positions must have shape \(any, 2\); got \(2, 3\)"),
    (dict(radii=[0.5, 0.5, 0.5]), r"radii must have shape"),
    (dict(positions="abc"), "positions must be an array of float64 numbers; got str .*'abc'"),
    (dict(meta={"f": object()}), "is not a JSON value"),
])
def test_bad_input_named_errors(kwargs, match):
    args = dict(positions=[[0.0, 0.0], [1.0, 1.0]], radii=[0.5, 0.5], box=[3.0, 3.0])
    args.update(kwargs)
    with pytest.raises(InvalidPackingError, match=match) as info:
        Packing(**args)
    assert isinstance(info.value, ValueError)


@pytest.mark.parametrize("suffix", [".npz", ".txt", ".dat"])
def test_round_trip_is_exact(tmp_path, suffix):
    p = _random_packing(meta={"potential": "harmonic", "phi": 1 / 3, "trials": [[0.1, 4.0]],
                              "seed": None, "nested": {"a": np.float64(0.1)}, "n": np.int64(3)})
    path = write_packing(tmp_path / f"pk{suffix}", p)
    if suffix == ".npz":
        q = load_packing(path)
    else:       # a dilute random packing: the text reader says its box is doubtful
        with pytest.warns(yielding.errors.PackingWarning, match="packing fraction 0.261"):
            q = load_packing(path)
    assert q == p
    # bitwise, not approximately
    assert q.positions.tobytes() == p.positions.tobytes()
    assert q.radii.tobytes() == p.radii.tobytes()
    assert q.box.tobytes() == p.box.tobytes()
    assert dict(q.meta) == {"potential": "harmonic", "phi": 1 / 3, "trials": [[0.1, 4.0]],
                            "seed": None, "nested": {"a": 0.1}, "n": 3}


def test_text_format_by_hand(tmp_path):
    f = tmp_path / "hand.txt"
    f.write_text("# my packing\n\n# box 10 8\n1.25 3.5 0.5\n  11.0 -1 0.7  \n# trailing comment\n")
    p = load_packing(f)
    np.testing.assert_array_equal(p.positions, [[1.25, 3.5], [1.0, 7.0]])
    np.testing.assert_array_equal(p.radii, [0.5, 0.7])
    np.testing.assert_array_equal(p.box, [10.0, 8.0])
    assert dict(p.meta) == {}


@pytest.mark.parametrize("text, line, match", [
    ("# box 10 10\n1 2 0.5\n1 2\n", 3, "expected 3 numbers 'x y r', got 2 field"),
    ("# box 10 10\n1 2 0.5\n1 2 0.5 4\n", 3, "got 4 field"),
    ("# box 10 10\n1 2 0.5\n1 abc 0.5\n", 3, "y = 'abc' is not a number"),
    ("# box 10 10\n1 2 0.5\n1 2 -0.5\n", 3, "radius must be finite and > 0"),
    ("# box 10 10\n1 2 0.5\n1 2 0\n", 3, "radius must be finite and > 0"),
    ("# box 10 10\n1 2 0.5\nnan 2 0.5\n", 3, "position must be finite"),
    ("# box 10 10\n1 2 0.5\n1 inf 0.5\n", 3, "position must be finite"),
    ("# box 10 10\n1 2 0.5\n1 2 nan\n", 3, "radius must be finite"),
    ("# box 10\n1 2 0.5\n1 2 0.5\n", 1, "'# box' needs two numbers"),
    ("# box 10 x\n1 2 0.5\n1 2 0.5\n", 1, "box = 'x' is not a number"),
    ("# box 10 -1\n1 2 0.5\n1 2 0.5\n", 1, "box must be finite and > 0"),
    ("# box 10 10\n# box 10 10\n1 2 0.5\n", 2, "second '# box' line"),
    ("# box 10 10\n# meta {bad json\n1 2 0.5\n1 2 0.5\n", 2, "not valid JSON"),
    ("# box 10 10\n# meta [1, 2]\n1 2 0.5\n1 2 0.5\n", 2, "must be a JSON object"),
])
def test_malformed_text_names_file_and_line(tmp_path, text, line, match):
    f = tmp_path / "bad.txt"
    f.write_text(text)
    with pytest.raises(InvalidPackingError, match=match) as info:
        load_packing(f)
    assert isinstance(info.value, ValueError)
    assert f"{f}: line {line}:" in str(info.value)


@pytest.mark.parametrize("text, match", [
    ("1 2 0.5\n3 4 0.5\n", "no '# box Lx Ly' header line"),
    ("# box 10 10\n1 2 0.5\n", "N >= 2 disks, found 1"),
    ("# box 10 10\n", "found 0"),
])
def test_malformed_text_whole_file(tmp_path, text, match):
    f = tmp_path / "bad.txt"
    f.write_text(text)
    with pytest.raises(InvalidPackingError, match=match) as info:
        load_packing(f)
    assert str(f) in str(info.value)


def test_malformed_npz(tmp_path):
    f = tmp_path / "bad.npz"
    np.savez(f, positions=np.zeros((3, 2)), radii=np.ones(3))
    with pytest.raises(InvalidPackingError, match="lacks the array") as info:
        load_packing(f)
    assert str(f) in str(info.value)
    g = tmp_path / "bad2.npz"
    np.savez(g, positions=np.zeros((3, 2)), radii=-np.ones(3), box=np.ones(2) * 5)
    with pytest.raises(InvalidPackingError, match="bad2.npz: radii must be > 0.0 everywhere; entry 0 is -1.0"):
        load_packing(g)
    h = tmp_path / "notzip.npz"
    h.write_text("hello")
    with pytest.raises(InvalidPackingError, match="not a readable npz"):
        load_packing(h)


def test_stored_example_file_loads():
    # regression data: a hand-made file in the documented text format
    from pathlib import Path
    p = load_packing(Path(__file__).parent / "data" / "packing_square4.txt")
    assert p.n == 16
    np.testing.assert_array_equal(p.box, [4.0, 4.0])
    assert p.meta["note"] == "square lattice of touching disks"


def test_pickle_round_trip():
    import pickle
    p = _random_packing(meta={"potential": "wca", "trials": [[0.9, 5.0]]})
    q = pickle.loads(pickle.dumps(p))
    assert q == p and not q.positions.flags.writeable
