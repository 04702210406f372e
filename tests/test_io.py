"""Contact networks you bring (walls, boundary grains), packing files of other
programs, force-network files, and source-keyed cache entries."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

import yielding
from yielding import ContactNetwork, contact_network, contact_pairs, force_space, yield_stress
from yielding.balance import force_balance_matrix, stress_rows_dense, stress_tensor
from yielding.errors import (ContactIndexError, DegenerateGeometryError, DuplicateContactError,
                             EmptyForceSpaceError, InvalidContactsError, InvalidFileError,
                             InvalidNetworkError, InvalidOptionError, InvalidPackingError,
                             SelfContactError)
from yielding.io import (read_csv, read_extxyz, read_lammps_dump, read_networks, read_packing,
                         read_xyr, write_networks, write_packing)

SQRT3 = np.sqrt(3.0)


# ---------------------------------------------------------------- hand-built networks

def hexagon(ring: bool = False):
    """Grain 0 at the origin held by six boundary grains at unit distance, 60 degrees apart.

    Closed form (derived in the test below): with sigma_xx = sigma_yy = 1/2
    the feasible tau is [-1/sqrt(3), 1/sqrt(3)]; with the six ring contacts
    between neighbouring boundary grains (the same three directions) too.
    """
    ang = np.arange(6) * np.pi / 3
    xy = np.vstack([[0.0, 0.0], np.column_stack([np.cos(ang), np.sin(ang)])])
    pairs = [(0, k) for k in range(1, 7)]
    if ring:
        pairs += [(k, k % 6 + 1) for k in range(1, 7)]
    return ContactNetwork.from_contacts(xy, pairs, radii=np.full(7, 0.5), boundary=range(1, 7))


def test_hexagon_closed_form():
    # Contact k (to the grain at angle 60k deg) has n_k = r_k = -e_k, |r_k| = 1, V = 6:
    # sigma = (1/6) sum f_k e_k e_k^T. With s_k = f_k + f_{k+3} (opposite contacts):
    # sigma_xx = (s0 + s1/4 + s2/4)/6, sigma_yy = (s1 + s2)/8, sigma_xy = sqrt(3)(s1 - s2)/24.
    # sigma_xx = sigma_yy = 1/2 gives s1 + s2 = 4, s0 = 2; tau = 2 sigma_xy in [-1/sqrt3, 1/sqrt3].
    # Balance of grain 0 leaves one free direction t: f = ((s0+t), (s1-t), (s2+t), (s0-t), (s1+t),
    # (s2-t)) / 2, |t| <= min(s_k): at tau = 0 every f_k ranges over [0, 2]; at tau_max, f_max is
    # the point (1, 2, 0, 1, 2, 0).
    net = hexagon()
    assert net.n_contacts == 6 and net.n_boundary == 6 and net.balanced.tolist() == [0]
    assert not net.periodic and net.n_rattlers == 0
    B = force_balance_matrix(net)
    assert B.shape == (2, 6)
    ys = yield_stress(net)
    assert ys.tau_max == pytest.approx(1 / SQRT3, abs=1e-12)
    assert ys.tau_min == pytest.approx(-1 / SQRT3, abs=1e-12)
    np.testing.assert_allclose(ys.f_max, [1, 2, 0, 1, 2, 0], atol=1e-12)
    np.testing.assert_allclose(ys.f_min, [1, 0, 2, 1, 0, 2], atol=1e-12)
    P = force_space(net, 0.0, interval=ys)
    assert P.dim == 1
    fb = P.facet_bounds()
    np.testing.assert_allclose(fb.lo, 0.0, atol=1e-9)
    np.testing.assert_allclose(fb.hi, 2.0, atol=1e-9)
    assert force_space(net, ys.tau_max, interval=ys).dim == 0


def test_hexagon_with_ring_contacts_between_boundary_grains():
    # The ring edges point along the same three directions and are free (no balance row):
    # with V = 12, S_k = s_k + ring_k obeys S_0 = 4, S_1 + S_2 = 8, tau = sqrt(3)(S_1 - S_2)/24:
    # the interval is again [-1/sqrt3, 1/sqrt3]; 12 contacts, 2 + 3 rows: dim 7 inside.
    net = hexagon(ring=True)
    assert net.n_contacts == 12
    ys = yield_stress(net)
    assert ys.tau_max == pytest.approx(1 / SQRT3, abs=1e-12)
    assert ys.tau_min == pytest.approx(-1 / SQRT3, abs=1e-12)
    P = force_space(net, 0.3, interval=ys)
    assert P.dim == 7
    x = P.chebyshev_center().center
    np.testing.assert_allclose(stress_tensor(net, x), [[0.5, 0.15], [0.15, 0.5]], atol=1e-10)
    np.testing.assert_allclose(net.net_forces(x)[0], 0.0, atol=1e-10)   # grain 0 balances


def test_free_cluster_without_boundary_carries_no_stress():
    # Virial theorem: a balanced free cluster has sum_c f_c n_c r_c^T = 0.
    # (the outer grains' contacts lie in half-planes: kept, they are not rattlers here)
    net = ContactNetwork.from_contacts(hexagon(ring=True).positions,
                                       np.asarray(hexagon(ring=True).pairs), remove_rattlers=False)
    assert net.n_boundary == 0
    with pytest.raises(EmptyForceSpaceError):
        yield_stress(net)


def disks_in_a_box(nx=6, ny=6, seed=3):
    """Disks of radius 0.5 on a jittered triangular lattice (spacing 0.97) in a box with walls.

    Each wall is 0.03 inside the outer disks it faces (jitter +-0.01), so those
    overlap it; contacts by overlap; boundary = grains that overlap a wall.
    """
    rng = np.random.default_rng(seed)
    a, h = 0.97, 0.97 * np.sqrt(3) / 2
    xy = np.array([(0.47 + a * i + 0.5 * a * (j % 2), 0.47 + h * j)
                   for j in range(ny) for i in range(nx)], dtype=float)
    xy += rng.uniform(-0.01, 0.01, xy.shape)
    r = np.full(len(xy), 0.5)
    L = np.array([a * (nx - 1) + 0.5 * a + 0.94, h * (ny - 1) + 0.94])
    touching = ((xy - r[:, None] <= 0) | (xy + r[:, None] >= L)).any(axis=1)
    return xy, r, L, touching


def test_disks_in_a_box_walls():
    xy, r, L, touching = disks_in_a_box()
    pairs = contact_pairs(xy, r)                     # no periodicity
    net = ContactNetwork.from_contacts(xy, pairs, radii=r, boundary=np.flatnonzero(touching))
    # bottom and top rows, the first disk of every even row, the last of every odd row
    assert net.n_boundary == int(touching.sum()) == 2 * 6 + 2 + 2
    assert net.n_rattlers == 0
    B = force_balance_matrix(net)
    assert B.shape == (2 * (net.n_particles - net.n_boundary), net.n_contacts)
    ys = yield_stress(net)
    assert ys.tau_min < 0 < ys.tau_max
    tau = 0.5 * ys.tau_max
    P = force_space(net, tau, interval=ys)
    # the dimension from an independent rank computation of the equality rows
    A = np.vstack([B.toarray(), stress_rows_dense(net)])
    assert P.dim == net.n_contacts - np.linalg.matrix_rank(A)
    x = P.chebyshev_center().center
    assert x.min() > 0
    # balance of every interior grain by an independent route (ContactNetwork.net_forces)
    fn = net.net_forces(x)
    np.testing.assert_allclose(fn[net.balanced], 0.0, atol=1e-9)
    assert np.abs(fn[net.boundary]).max() > 1e-3      # the walls push on the boundary grains
    np.testing.assert_allclose(stress_tensor(net, x), [[0.5, tau / 2], [tau / 2, 0.5]], atol=1e-10)


def test_from_contacts_matches_contact_network_in_a_periodic_box():
    pk = yielding.generate_packing(32, z=5.0, rng=2)
    ref = contact_network(pk)
    rng = np.random.default_rng(0)
    pairs = np.array(ref.pairs)[rng.permutation(ref.n_contacts)]
    flip = rng.random(len(pairs)) < 0.5
    pairs[flip] = pairs[flip][:, ::-1]
    # the rattlers' contacts are left out of ref.pairs: their grains are rattlers here too
    net = ContactNetwork.from_contacts(pk.positions, pairs, radii=pk.radii, box=pk.box)
    for name in ("pairs", "branch", "length", "normal", "phi", "particles", "rattlers"):
        np.testing.assert_array_equal(getattr(net, name), getattr(ref, name), err_msg=name)
    a, b = yield_stress(net), yield_stress(ref)
    assert a.tau_max == b.tau_max and a.tau_min == b.tau_min
    # without its potential a WCA packing has no touching disks: an empty network, and a warning
    with pytest.warns(yielding.errors.PackingWarning, match="empty"):
        bare = contact_network(yielding.Packing(pk.positions, pk.radii, pk.box), remove_rattlers=False)
    np.testing.assert_array_equal(contact_pairs(pk.positions, pk.radii, box=pk.box), bare.pairs)


def test_rattlers_and_boundary_grains():
    # grain 0 is held by boundary grains 1, 2, 4 at 0, 120, 240 degrees; grain 3 (not boundary)
    # has two contacts: a rattler; boundary grain 1 has one contact: kept; grain 5 has one
    # contact: a rattler, which leaves boundary grain 6 without contacts: a rattler too
    c, s = np.cos(2 * np.pi / 3), np.sin(2 * np.pi / 3)
    xy = np.array([[0, 0], [1, 0], [c, s], [-1, 0], [c, -s], [5, 5], [6, 5]], dtype=float)
    pairs = [(0, 1), (0, 2), (0, 4), (3, 2), (3, 4), (5, 6)]
    net = ContactNetwork.from_contacts(xy, pairs, boundary=[1, 2, 4, 6])
    assert net.rattlers.tolist() == [3, 5, 6]
    assert net.boundary.tolist() == [1, 2, 4]
    assert net.pairs.tolist() == [[0, 1], [0, 2], [0, 4]]
    keep = ContactNetwork.from_contacts(xy, pairs, boundary=[1, 2, 4, 6], remove_rattlers=False)
    assert keep.n_contacts == 6 and keep.n_rattlers == 0


@pytest.mark.parametrize("kwargs, error, match", [
    (dict(pairs=[(0, 7)]), ContactIndexError, r"pairs\[0\] = \[0, 7\] names a grain outside"),
    (dict(pairs=[(-1, 2)]), ContactIndexError, r"outside \[0, N = 7\)"),
    (dict(pairs=[(0, 1), (2, 2)]), SelfContactError, r"pairs\[1\] = \[2, 2\] joins grain 2"),
    (dict(pairs=[(0, 1), (0, 2), (1, 0)]), DuplicateContactError, r"pairs\[0\].*pairs\[2\] = \[1, 0\]"),
    (dict(pairs=[(0, 1), (0, 1)]), DuplicateContactError, "same contact"),
    (dict(pairs=[(0, 1, 2)]), InvalidContactsError, r"pairs must have shape \(P, 2\)"),
    (dict(pairs=[(0.5, 1)]), InvalidContactsError, "integer grain indices"),
    (dict(positions=np.zeros((7, 3))), InvalidContactsError, r"positions must have shape \(any, 2\); got \(7, 3\)"),
    (dict(positions=np.full((7, 2), np.nan)), InvalidContactsError, r"positions must be finite"),
    (dict(radii=np.ones(6)), InvalidContactsError, r"radii must have shape \(7,\)"),
    (dict(radii=np.r_[np.ones(6), np.inf]), InvalidContactsError, "radii must be finite"),
    (dict(radii=np.r_[np.ones(6), 0.0]), InvalidContactsError, r"radii must be > 0"),
    (dict(box=[1.0, np.nan]), InvalidContactsError, "box must be finite"),
    (dict(box=[1.0, -1.0]), InvalidContactsError, "box must be > 0"),
    (dict(boundary=[1, 1]), InvalidContactsError, "boundary lists a grain more than once"),
    (dict(boundary=[9]), ContactIndexError, r"boundary\[0\] = 9"),
])
def test_from_contacts_bad_input(kwargs, error, match):
    ang = np.arange(6) * np.pi / 3
    args = dict(positions=np.vstack([[0, 0], np.column_stack([np.cos(ang), np.sin(ang)])]),
                pairs=[(0, k) for k in range(1, 7)], radii=None, box=None, boundary=range(1, 7))
    args.update(kwargs)
    pos, pairs = args.pop("positions"), args.pop("pairs")
    with pytest.raises(error, match=match):
        ContactNetwork.from_contacts(pos, pairs, **args)


def test_zero_length_branch_vector():
    xy = np.array([[0, 0], [1, 0], [1, 0]], dtype=float)
    with pytest.raises(DegenerateGeometryError, match=r"contact \(1, 2\)"):
        ContactNetwork.from_contacts(xy, [(0, 1), (1, 2)])
    with pytest.raises(DegenerateGeometryError):   # coincident only under the periodic image
        ContactNetwork.from_contacts([[0.0, 0.0], [3.0, 0.0]], [(0, 1)], box=3.0)
    assert issubclass(InvalidContactsError, InvalidNetworkError)


def test_new_fields_of_contact_network():
    pk = yielding.generate_packing(32, z=5.0, rng=1)
    net = contact_network(pk)
    assert net.positions is pk.positions and net.radii is pk.radii
    assert net.periodic and net.n_boundary == 0
    np.testing.assert_array_equal(net.balanced, net.particles)
    assert not net.balanced.flags.writeable


# ---------------------------------------------------------------- packing files

@pytest.fixture(scope="module")
def packing():
    return yielding.generate_packing(32, z=5.0, rng=1)


def _same(a, b):
    return (np.array_equal(a.positions, b.positions) and np.array_equal(a.radii, b.radii)
            and np.array_equal(a.box, b.box))


@pytest.mark.parametrize("name, kwargs", [("p.dump", {}), ("p.lammpstrj", {}), ("p.xyz", {}),
                                          ("p.extxyz", {}), ("p.csv", {}), ("p.xyr", {"box": True}),
                                          ("p.txt", {}), ("p.npz", {})])
def test_round_trips_are_exact(tmp_path, packing, name, kwargs):
    path = write_packing(tmp_path / name, packing)
    kw = {"box": packing.box} if kwargs.get("box") else {}
    back = read_packing(path, **kw)
    assert _same(back, packing)
    if name.endswith((".dump", ".xyz", ".csv")):
        assert _same(yielding.load_packing(path), packing)   # load_packing hands them on


def test_extxyz_with_and_without_ase(tmp_path, packing):
    path = write_packing(tmp_path / "p.xyz", packing)
    assert _same(read_extxyz(path, use_ase=False), packing)
    ase_io = pytest.importorskip("ase.io")
    assert _same(read_extxyz(path, use_ase=True), packing)
    # a file ase itself wrote (8 decimals): equal to its printed digits
    import ase

    atoms = ase.Atoms("H" * packing.n, positions=np.column_stack([packing.positions, np.zeros(packing.n)]),
                      cell=[packing.box[0], packing.box[1], 3.0], pbc=[True, True, False])
    atoms.new_array("radius", np.array(packing.radii))
    ase_io.write(tmp_path / "ase.xyz", atoms, format="extxyz")
    for use_ase in (True, False):
        back = read_extxyz(tmp_path / "ase.xyz", use_ase=use_ase)
        np.testing.assert_allclose(back.positions, packing.positions, rtol=0, atol=5e-9)
        np.testing.assert_allclose(back.radii, packing.radii, rtol=0, atol=5e-9)
        assert back.meta["periodic"] == [True, True]


DUMP = """ITEM: TIMESTEP
{t}
ITEM: NUMBER OF ATOMS
3
ITEM: BOX BOUNDS {flags}
1 5
-2 2
-0.5 0.5
ITEM: ATOMS {cols}
{rows}
"""


def test_lammps_variants(tmp_path):
    p = tmp_path / "a.dump"
    rows = "3 1 0.5 0.25 1.0\n1 1 0.125 0.5 0.8\n2 2 0.75 0.875 1.4"      # unsorted ids, diameters
    p.write_text(DUMP.format(t=7, flags="ff ff pp", cols="id type xs ys diameter", rows=rows)
                 + DUMP.format(t=9, flags="pp pp pp", cols="x y radius",
                               rows="2 0 0.5\n3 1 0.5\n4 -1 0.5"))
    first = read_lammps_dump(p, frame=0)
    # sorted by id: scaled coordinates times the box (4, 4), radius = diameter / 2
    np.testing.assert_array_equal(first.positions, [[0.5, 2.0], [3.0, 3.5], [2.0, 1.0]])
    np.testing.assert_array_equal(first.radii, [0.4, 0.7, 0.5])
    assert first.meta["periodic"] == [False, False] and first.meta["timestep"] == 7
    last = read_lammps_dump(p)                    # default: the last frame; positions from xlo, ylo
    np.testing.assert_array_equal(last.positions, [[1.0, 2.0], [2.0, 3.0], [3.0, 1.0]])
    assert last.meta["origin"] == [1.0, -2.0] and last.meta["timestep"] == 9
    with pytest.raises(InvalidOptionError, match="2 frame"):
        read_lammps_dump(p, frame=5)


def test_csv_variants(tmp_path):
    p = tmp_path / "a.csv"
    p.write_text("Diameter, Y ,x,id,colour\n1.0,0.5,0.25,2,red\n1.4,1.5,2.0,0,blue\n1.0,3,3,1,red\n")
    with pytest.raises(InvalidFileError, match="pass box=") as e:
        read_csv(p)
    assert e.value.line is None and e.value.path == str(p)
    pk = read_csv(p, box=(4, 4))
    np.testing.assert_array_equal(pk.positions, [[2.0, 1.5], [3, 3], [0.25, 0.5]])
    np.testing.assert_array_equal(pk.radii, [0.7, 0.5, 0.5])
    with pytest.raises(InvalidOptionError, match="only for the csv and xyr"):
        read_packing(tmp_path / "x.dump", box=(1, 1))


def test_header_less_text(tmp_path, packing):
    # write_xyr keeps the box and meta as comment lines: read back whole, with or without box=
    p = write_packing(tmp_path / "p.xyr", packing)
    assert read_packing(p) == packing and read_xyr(p, box=packing.box) == packing
    # a plain x y r file of another program: the box must be given
    bare = tmp_path / "bare.dat"
    bare.write_text("\n".join(l for l in p.read_text().splitlines() if not l.startswith("#")) + "\n")
    with pytest.raises(InvalidFileError, match="pass box="):
        read_packing(bare, format="xyr")
    assert _same(read_xyr(bare, box=packing.box), packing)
    assert _same(read_packing(bare, format="xyr", box=packing.box), packing)
    with pytest.raises(InvalidPackingError, match="read_packing"):
        yielding.load_packing(bare)


@pytest.mark.parametrize("name, text, line, problem", [
    ("a.dump", "ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\ntwo\n", 4, "'two' is not a number"),
    ("a.dump", DUMP.format(t=0, flags="pp pp pp", cols="x y radius", rows="1 1 0.5\n2 2\n3 3 0.5"),
     11, "expected 3 fields, got 2"),
    ("a.dump", DUMP.format(t=0, flags="pp pp pp", cols="x y", rows="1 1\n2 2\n3 3"), 9,
     "radius or diameter column"),
    ("a.dump", DUMP.format(t=0, flags="pp pp pp", cols="x y radius", rows="1 1 0.5\n2 2 0.5"), 11,
     "ends inside ITEM: ATOMS"),
    ("a.dump", "ITEM: BOX BOUNDS xy xz yz pp pp pp\n0 1 0\n0 1 0\n0 1 0\n", 1, "triclinic"),
    ("a.dump", "hello\n", 1, "expected an 'ITEM:' line"),
    ("a.dump", DUMP.format(t=0, flags="pp pp pp", cols="x y radius", rows="1 1 0.5\n2 2 -1\n3 3 .5"),
     11, "radius of disk 1 must be finite and > 0, got -1.0"),
    ("a.xyz", "2\nProperties=species:S:1:pos:R:3:radius:R:1\nX 0 0 0 .5\nX 1 1 0 .5\n", 2, "Lattice"),
    ("a.xyz", '2\nLattice="3 0 0 0 3 0 0 0 1" Properties=species:S:1:pos:R:3:radius:R:1\n'
              "X 0 0 0 .5\nX 1 y 0 .5\n", 4, "'y' is not a number"),
    ("a.xyz", '2\nLattice="3 0 0 0 3 0 0 0 1" Properties=species:S:1:pos:R:3\nX 0 0 0\nX 1 1 0\n',
     2, "no radius, radii or diameter column"),
    ("a.xyz", '3\nLattice="3 0 0 0 3 0 0 0 1" Properties=species:S:1:pos:R:3:radius:R:1\n'
              "X 0 0 0 .5\n", 3, "ends inside a frame"),
    ("a.csv", "# box 4 4\nx,y\n1,1\n", 2, "r, radius or diameter column"),
    ("a.csv", "# box 4 4\nx,y,r\n1,1,0.5\n2,2,big\n", 4, "r = 'big' is not a number"),
    ("a.csv", "# box 4\nx,y,r\n1,1,0.5\n2,2,0.5\n", 1, "'# box' needs two numbers"),
    ("a.csv", "# box 4 4\nid,x,y,r\n1,1,1,0.5\n1,2,2,0.5\n", 2, "repeated id"),
    ("a.xyr", "1 1 0.5\n2 2 0.5 7\n", 2, "expected 3 fields, got 4"),
])
def test_malformed_files_name_file_line_problem(tmp_path, name, text, line, problem):
    p = tmp_path / name
    p.write_text(text)
    kw = {"box": (4, 4)} if name.endswith(".xyr") else {}
    with pytest.raises(InvalidFileError) as e:
        read_packing(p, **kw)
    assert e.value.path == str(p)
    assert e.value.line == line, str(e.value)
    assert problem in e.value.problem
    assert str(e.value).startswith(f"{p}: line {line}: ")
    if name.endswith(".xyz"):      # the package's own parser names the same line and problem
        with pytest.raises(InvalidFileError) as e2:
            read_extxyz(p, use_ase=False)
        assert e2.value.line == line and problem in e2.value.problem


def test_invalid_file_error_pickles():
    import pickle

    e = pickle.loads(pickle.dumps(InvalidFileError("a.csv", 3, "bad")))
    assert (e.path, e.line, e.problem, str(e)) == ("a.csv", 3, "bad", "a.csv: line 3: bad")


# ---------------------------------------------------------------- force-network files

@pytest.fixture(scope="module")
def network(packing):
    return contact_network(packing)


@pytest.mark.parametrize("suffix", [".npz", ".csv"])
@pytest.mark.parametrize("shape", [(2, 3), (4,), ()])
def test_networks_round_trip_exactly(tmp_path, network, suffix, shape):
    rng = np.random.default_rng(1)
    f = rng.exponential(size=shape + (network.n_contacts,))
    f[..., 0] = 0.0
    back = read_networks(write_networks(tmp_path / f"n{suffix}", network, f))
    K = int(np.prod(shape)) if shape else 1
    np.testing.assert_array_equal(back.forces, f.reshape(K, -1))
    np.testing.assert_array_equal(back.pairs, network.pairs)
    np.testing.assert_array_equal(back.phi, network.phi)
    chains, k = shape if len(shape) == 2 else (1, shape[0] if shape else 1)
    np.testing.assert_array_equal(back.chain, np.repeat(np.arange(chains), k))
    np.testing.assert_array_equal(back.sample, np.tile(np.arange(k), chains))
    assert back.n_networks == K and back.n_contacts == network.n_contacts
    if suffix == ".npz":
        np.testing.assert_array_equal(back.positions, network.positions)
        np.testing.assert_array_equal(back.radii, network.radii)
        np.testing.assert_array_equal(back.box, network.box)
    else:
        assert back.positions is None and back.box is None


def test_networks_csv_is_tidy_and_labels_given(tmp_path, network):
    import pandas as pd

    f = np.random.default_rng(2).random((2, 2, network.n_contacts))
    p = write_networks(tmp_path / "n.csv", network, f, sample=[[10, 20], [30, 40]], chain=[5, 5, 6, 6])
    df = pd.read_csv(p)
    assert list(df.columns) == ["i", "j", "phi", "force", "sample", "chain"]
    assert len(df) == 4 * network.n_contacts
    first = df[(df["sample"] == 30) & (df["chain"] == 6)]
    np.testing.assert_array_equal(first["force"].to_numpy(), f[1, 0])
    np.testing.assert_array_equal(first[["i", "j"]].to_numpy(), network.pairs)
    back = read_networks(p)
    assert back.sample.tolist() == [10, 20, 30, 40] and back.chain.tolist() == [5, 5, 6, 6]


def test_networks_of_a_walled_network(tmp_path):
    net = hexagon()
    f = yield_stress(net).f_max
    back = read_networks(write_networks(tmp_path / "h.npz", net, f))
    assert back.box is None
    np.testing.assert_array_equal(back.boundary, net.boundary)
    np.testing.assert_array_equal(back.forces[0], f)


def test_networks_bad_input(tmp_path, network):
    n = network.n_contacts
    with pytest.raises(InvalidNetworkError, match=rf"shape \(chains, k, {n}\).*got shape \(3, {n + 1}\)"):
        write_networks(tmp_path / "a.npz", network, np.ones((3, n + 1)))
    with pytest.raises(InvalidNetworkError, match="finite"):
        write_networks(tmp_path / "a.npz", network, np.full(n, np.nan))
    with pytest.raises(InvalidNetworkError, match="sample must be 3 integers"):
        write_networks(tmp_path / "a.npz", network, np.ones((3, n)), sample=[1, 2])
    with pytest.raises(InvalidOptionError, match=r"\.npz or \.csv"):
        write_networks(tmp_path / "a.txt", network, np.ones(n))
    p = tmp_path / "b.csv"
    p.write_text("i,j,phi,force,sample,chain\n0,1,0.5,1.0,0,0\n0,2,0.5,x,0,0\n")
    with pytest.raises(InvalidFileError, match="line 3: field 4 = 'x'"):
        read_networks(p)
    p.write_text("i,j,phi,force,sample,chain\n0,1,0.5,1.0,0,0\n0,2,0.5,1.0,0,0\n0,1,0.5,2.0,1,0\n"
                 "0,3,0.5,1.0,1,0\n")
    with pytest.raises(InvalidFileError, match="line 4: network 1"):
        read_networks(p)
    p.write_text("i,j,f\n")
    with pytest.raises(InvalidFileError, match="line 1: the header must be"):
        read_networks(p)
    q = tmp_path / "c.npz"
    np.savez(q, pairs=np.zeros((2, 2), int), phi=np.zeros(2))
    with pytest.raises(InvalidFileError, match="lacks the array"):
        read_networks(q)


# ---------------------------------------------------------------- cache keys of edited sources

@pytest.fixture
def fresh_source_hash():
    from paper_figs.run import cache

    cache.source_hash.cache_clear()
    yield cache
    cache.source_hash.cache_clear()


def test_cache_key_changes_when_a_source_file_is_edited(tmp_path, monkeypatch, fresh_source_hash):
    cache = fresh_source_hash
    real = cache._source_roots()
    assert set(real) == set(cache.SOURCE_PACKAGES)
    copies = {}
    for name, root in real.items():
        copies[name] = tmp_path / name
        shutil.copytree(root, copies[name], ignore=shutil.ignore_patterns("__pycache__"))
    assert cache.source_digest(copies) == cache.source_digest(real)
    monkeypatch.setattr(cache, "_source_roots", lambda: copies)
    inputs = {"kind": "packing", "N": 64, "z": 5.0, "seed": 1}
    k0 = cache.task_key(inputs)
    assert cache.task_key(inputs) == k0
    edited = copies["yielding"] / "balance.py"
    edited.write_text(edited.read_text() + "\n# edited\n")
    assert cache.task_key(inputs) == k0            # computed once per process
    cache.source_hash.cache_clear()
    k1 = cache.task_key(inputs)
    assert k1 != k0
    assert cache.task_key(inputs, source=cache.source_digest(real)) == k0
    (copies["analysis"] / "new_module.py").write_text("")      # a new file changes it too
    cache.source_hash.cache_clear()
    assert cache.task_key(inputs) not in (k0, k1)
    assert cache.task_key(inputs, version="0.1.0.post1") != cache.task_key(inputs)


# ---------------------------------------------------------------- Fig. 1 writes what it draws

def test_fig1_writes_the_drawn_networks(tmp_path, packing, network):
    from paper_figs import fig1

    rng = np.random.default_rng(4)
    nets = [dict(z=z, z_reached=float(network.z), tau=t, tau_frac=0.5, f=rng.random(network.n_contacts),
                 net=network, positions=np.asarray(packing.positions), box=np.asarray(packing.box))
            for z, t in ((4.5, 0.1), (5.0, 0.2), (6.0, 0.3))]
    notes = []
    files = fig1.write_drawn_networks(nets, tmp_path / "networks", notes=notes)   # FigureResult.files["networks"]
    names = sorted(f.name for f in files if f.parent.name == "networks")
    assert len(notes) == 1 and all(n in notes[0] for n in names)
    assert names == sorted(f"fig1_{p}_z{z:g}.{e}" for p, z in zip("bcd", (4.5, 5, 6))
                           for e in ("npz", "csv"))
    for d, p in zip(nets, "bcd"):
        for e in ("npz", "csv"):
            back = read_networks(tmp_path / "networks" / f"fig1_{p}_z{d['z']:g}.{e}")
            np.testing.assert_array_equal(back.forces, d["f"][None, :])
            np.testing.assert_array_equal(back.pairs, network.pairs)
    assert "networks/" in notes[0] and "fig1_b_z4.5.npz" in notes[0]
