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


def test_gsd_frames_of_hoomd(tmp_path, own):
    gsd_hoomd = pytest.importorskip("gsd.hoomd")
    pk, ref = own
    p = tmp_path / "run.gsd"
    with gsd_hoomd.open(str(p), "w") as traj:
        for step in (0, 1000):
            f = gsd_hoomd.Frame()
            f.configuration.step = step
            f.configuration.dimensions = 2
            f.configuration.box = [pk.box[0], pk.box[1], 0, 0, 0, 0]
            f.particles.N = pk.n
            f.particles.position = np.column_stack([pk.positions - 0.5 * pk.box, np.zeros(pk.n)])
            f.particles.diameter = 2 * pk.radii
            traj.append(f)
    q = read_packing(p)
    assert q.meta == {"timestep": 1000, "periodic": [True, True]}
    f32 = np.float32
    np.testing.assert_allclose(q.positions, pk.positions, atol=4 * np.finfo(f32).eps * pk.box.max())
    np.testing.assert_array_equal(q.radii, (2 * pk.radii).astype(f32).astype(float) / 2)
    net = contact_network(q, potential="wca", tol=1e-6)
    np.testing.assert_array_equal(net.pairs, ref.pairs)
    assert read_packing(p, frame=0).meta["timestep"] == 0
    with pytest.raises(yielding.errors.InvalidOptionError, match="has 2 frame"):
        read_packing(p, frame=5)
    with pytest.raises(yielding.errors.InvalidOptionError, match="read only"):
        write_packing(tmp_path / "x.gsd", pk)


# --------------------------------------------------------------------- results a user keeps

@pytest.fixture(scope="module")
def small_run():
    import analysis
    from polytope import LabelMean, sample

    pk = yielding.generate_packing(64, z=5.0, rng=1)
    net = contact_network(pk)
    lab = analysis.angle_labels(net.phi, 4)
    lab[lab == 3] = 2                                 # the fourth angle bin left empty
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = sample(yielding.force_space(net, 0.0), n_steps=3000, rng=0, max_keep=5,
                     observables=(LabelMean(lab, name="fbar", n_labels=4),))
    return net, res


def test_empty_bins_are_nan_in_traces_and_observables_and_left_out_of_arviz(small_run):
    import analysis

    net, res = small_run
    assert np.isnan(res.traces["fbar"][:, :, 3]).all() and np.isfinite(res.traces["fbar"][:, :, :3]).all()
    assert np.isnan(res.observables["fbar"].mean[3])
    pytest.importorskip("arviz")
    idata = analysis.to_arviz(res)
    np.testing.assert_allclose(idata.posterior["fbar"].coords["fbar_label"].values,
                               analysis.angle_bin_centres(4)[:3])
    assert idata.posterior["fbar"].shape[2] == 3
    with pytest.raises(Exception, match="not label traces"):
        res.to_arviz(label_coords={"g": [0.0]})


def test_written_networks_carry_the_sample_index(tmp_path, small_run):
    net, res = small_run
    for name in ("n.csv", "n.npz"):
        back = yielding.read_networks(yielding.write_networks(tmp_path / name, net, res))
        np.testing.assert_array_equal(back.sample, np.asarray(res.sample_index).reshape(-1))
        np.testing.assert_array_equal(back.forces, res.samples.reshape(-1, net.n_contacts))
    assert np.asarray(res.sample_index).max() > res.samples.shape[1]      # not 0..k-1


def test_a_result_saved_and_loaded_continues_exactly(tmp_path, small_run):
    from polytope import SampleResult, sample

    net, res = small_run
    back = SampleResult.load(res.save(tmp_path / "r.npz"))
    assert back.counters == res.counters and np.array_equal(back.mean, res.mean)
    np.testing.assert_array_equal(back.traces["fbar"], res.traces["fbar"])
    P = yielding.force_space(net, 0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        a = sample(P, n_steps=500, state=res.state)
        b = sample(P, n_steps=500, state=back.state)
    np.testing.assert_array_equal(a.mean, b.mean)
    with pytest.raises(Exception, match=r"\.npz"):
        res.save(tmp_path / "r.bin")


@pytest.mark.parametrize("argv, msg", [(["f.dump", "--tau-frac", "1.0"], "--tau-frac entries must lie in"),
                                       (["f.dump", "--budget", "0"], "--budget must be > 0"),
                                       (["f.dump", "--bins", "3"], "--bins must be an even number"),
                                       (["f.dump", "--box", "1", "2", "3"], "--box takes Lx or Lx Ly")])
def test_the_analyse_command_refuses_bad_options(argv, msg, capsys):
    from paper_figs.own_file import parse_args

    with pytest.raises(SystemExit) as e:
        parse_args(argv)
    assert e.value.code == 2 and msg in capsys.readouterr().err


def test_python_m_yielding_lists_its_commands_and_names_a_missing_file(tmp_path, capsys):
    from yielding.__main__ import main

    assert main(["--help"]) == 0 and "analyse" in capsys.readouterr().out
    assert main(["nonsense"]) == 2
    with pytest.raises(SystemExit, match="nowhere.dump"):
        main(["analyse", str(tmp_path / "nowhere.dump")])
