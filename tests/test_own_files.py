"""A user's own packing files: every silent loss of physics is now an error or a warning (one test per
case), every format keeps the network through a write-read round trip, readers a user can trust."""

import gzip
import bz2
import lzma
import warnings

import numpy as np
import pytest

import yielding
from yielding import ContactNetwork, contact_network, read_packing, write_packing
from yielding.errors import InvalidFileError, InvalidPackingError, PackingWarning


@pytest.fixture(scope="module")
def own():
    """A 100-disk WCA packing and its network: a user's packing."""
    pk = yielding.generate_packing(100, z=5.0, rng=11)
    return pk, contact_network(pk)


def _bare_xyr(tmp_path, pk, name="own.xyr"):
    """x y r lines only, as another program writes them (no box, no potential)."""
    p = tmp_path / name
    p.write_text("".join(f"{float(x)!r} {float(y)!r} {float(r)!r}\n" for (x, y), r in zip(pk.positions, pk.radii)))
    return p


def test_a_box_too_small_is_refused(tmp_path, own):
    pk, _ = own
    p = _bare_xyr(tmp_path, pk)
    with pytest.raises(InvalidFileError, match="more than one box length outside the box 3 x 3") as e:
        read_packing(p, box=3.0)
    assert "np.float64" not in str(e.value)


def test_a_box_the_disks_would_cover_more_than_twice_is_refused(tmp_path, own):
    pk, _ = own
    side = 0.56 * pk.box                         # the disks reach beyond it, within two lengths
    with pytest.raises(InvalidFileError, match=r"packing fraction 2\.\d+ in the box .* cover it") as e:
        read_packing(_bare_xyr(tmp_path, pk), box=side)
    assert str(e.value).count(str(tmp_path)) == 1


def test_a_box_too_big_warns(tmp_path, own):
    pk, _ = own
    with pytest.warns(PackingWarning, match="span only .*a box too big"):
        q = read_packing(_bare_xyr(tmp_path, pk), box=2.0 * pk.box)
    with pytest.warns(PackingWarning, match="rattlers"):
        contact_network(q, potential="wca")


def test_walls_in_the_file_are_not_made_periodic(tmp_path, own):
    pk, _ = own
    p = write_packing(tmp_path / "w.dump", pk)
    p.write_text(p.read_text().replace("ITEM: BOX BOUNDS pp pp pp", "ITEM: BOX BOUNDS ff ff pp"))
    q = read_packing(p)
    assert q.meta["periodic"] == [False, False]
    with pytest.raises(InvalidPackingError, match="declares walls .*from_contacts"):
        contact_network(q)


@pytest.mark.parametrize("name", ["pk.dump", "pk.lammpstrj", "pk.xyz", "pk.csv", "pk.xyr", "pk.txt", "pk.npz"])
def test_every_round_trip_keeps_the_network(tmp_path, own, name):
    pk, ref = own
    q = read_packing(write_packing(tmp_path / name, pk))
    assert q.meta["potential"] == "wca"
    net = contact_network(q)
    np.testing.assert_array_equal(net.pairs, ref.pairs)
    np.testing.assert_array_equal(net.md_forces, ref.md_forces)
    assert q.positions.tobytes() == pk.positions.tobytes() and q.radii.tobytes() == pk.radii.tobytes()


def test_a_file_without_its_interaction_warns_and_takes_it_as_an_argument(tmp_path, own):
    pk, ref = own
    q = read_packing(_bare_xyr(tmp_path, pk), box=pk.box)
    with pytest.warns(PackingWarning, match="empty: all 100 grains are rattlers .* potential="):
        contact_network(q)
    net = contact_network(q, potential="wca")
    np.testing.assert_array_equal(net.pairs, ref.pairs)
    touching = contact_network(q, potential="disks", range_factor=2 ** (1 / 6))    # the same range by hand
    np.testing.assert_array_equal(touching.pairs, ref.pairs)
    assert touching.md_forces is None
    with pytest.raises(yielding.errors.InvalidOptionError, match="own range"):
        contact_network(q, potential="wca", range_factor=1.1)
    with pytest.raises(yielding.errors.InvalidOptionError, match="potential must be one of"):
        contact_network(q, potential="lj")
    with pytest.warns(PackingWarning) as got:
        contact_network(pk, potential="harmonic")      # and, at its shorter range, no contact left
    assert any("overrides the packing's own meta['potential'] = 'wca'" in str(w.message) for w in got)


def test_walls_placed_off_warn_of_the_rattlers(own):
    pk, ref = own
    # a walled cut of the packing whose 'boundary' grains are the wrong ones: most grains rattle
    pairs = np.array(ref.pairs)
    keep = pairs[(pk.positions[pairs[:, 0], 0] < 3.0) | (pk.positions[pairs[:, 1], 0] < 3.0)]
    with pytest.warns(PackingWarning, match="rattlers .* walls"):
        ContactNetwork.from_contacts(pk.positions, keep, radii=pk.radii, boundary=[0, 1])


def test_bad_values_name_their_data_line(tmp_path):
    d = ("ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n3\nITEM: BOX BOUNDS pp pp pp\n0 4\n0 4\n-1 1\n"
         "ITEM: ATOMS id x y radius\n1 1 1 0.5\n2 2 2 nan\n3 3 3 -0.52\n")
    (tmp_path / "a.dump").write_text(d)
    with pytest.raises(InvalidFileError) as e:
        read_packing(tmp_path / "a.dump")
    assert e.value.line == 11 and "np.float64" not in str(e.value)
    (tmp_path / "b.dump").write_text(d.replace("nan", "0.5"))
    with pytest.raises(InvalidFileError, match="got -0.52") as e:
        read_packing(tmp_path / "b.dump")
    assert e.value.line == 12
    (tmp_path / "c.csv").write_text("# box 4 4\nx,y,r\n1,1,0.5\n\n2,2,oops\n")
    with pytest.raises(InvalidFileError, match="r = 'oops' is not a number") as e:
        read_packing(tmp_path / "c.csv")
    assert e.value.line == 5


def test_quoted_csv_other_delimiters_and_compressed_files(tmp_path, own):
    pk, ref = own
    import pandas as pd

    df = pd.DataFrame(dict(x=pk.positions[:, 0], y=pk.positions[:, 1], radius=pk.radii))
    for sep, name in ((",", "q.csv"), (";", "s.csv"), ("\t", "t.csv")):
        body = df.to_csv(index=False, sep=sep, quoting=1, float_format="%.17g")
        (tmp_path / name).write_text(f"# box {float(pk.box[0])!r} {float(pk.box[1])!r}\n" + body)
        q = read_packing(tmp_path / name)
        assert q.positions.tobytes() == pk.positions.tobytes(), name
    dump = write_packing(tmp_path / "pk.dump", pk)
    for suffix, mod in ((".gz", gzip), (".bz2", bz2), (".xz", lzma)):
        z = tmp_path / f"pk.dump{suffix}"
        z.write_bytes(mod.compress(dump.read_bytes()))
        assert read_packing(z) == read_packing(dump)
    with pytest.raises(yielding.errors.InvalidOptionError, match="compressed"):
        write_packing(tmp_path / "out.dump.gz", pk)


def test_a_dump_without_meta_for_strict_readers(tmp_path, own):
    pk, _ = own
    p = yielding.io.write_lammps_dump(tmp_path / "s.dump", pk, meta=False)
    assert p.read_text().startswith("ITEM: TIMESTEP")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert "potential" not in read_packing(p).meta
