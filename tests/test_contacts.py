"""Contact detection, rattler removal and the potential's forces (yielding.contacts)."""

from __future__ import annotations

import numpy as np
import pytest

from yielding import ContactNetwork, Packing, contact_network, generate_packing
from yielding.contacts import find_rattlers
from yielding.errors import DegenerateGeometryError, InvalidPackingError

SQ3 = np.sqrt(3.0)


def triangular(nx=8, ny=8, a=1.0, offset=(0.0, 0.0), extra=None, remove=(), radius=None):
    """Triangular crystal, spacing a, radius a/2 (touching); optional extra disks."""
    pos = [((i + 0.5 * (j % 2)) * a, j * a * SQ3 / 2) for j in range(ny) for i in range(nx)]
    pos = np.array(pos) + np.asarray(offset)
    radii = np.full(len(pos), a / 2 if radius is None else radius)
    keep = np.setdiff1d(np.arange(len(pos)), remove)
    pos, radii = pos[keep], radii[keep]
    if extra is not None:
        xp, xr = extra
        pos = np.vstack([pos, xp])
        radii = np.concatenate([radii, xr])
    return Packing(pos, radii, [nx * a, ny * a * SQ3 / 2])


def vacancy_site(nx=8, ny=8):
    """Index and position of a central site of the crystal (j even row)."""
    j, i = ny // 2, nx // 2
    return j * nx + i, np.array([i * 1.0, j * SQ3 / 2])


def residual(net: ContactNetwork) -> float:
    fn = net.net_forces(net.md_forces)[net.particles]
    return float(np.sqrt((fn ** 2).sum(axis=1)).max() / net.md_forces.mean())


# -- crystals and touching hard disks ------------------------------------------------

def test_triangular_crystal_touching_disks():
    # offset makes the coordinates non-representable, so distances are 1 +- ulps
    p = triangular(offset=(0.1234567, 0.7654321))
    d = np.abs(np.hypot(*(p.positions[0] - p.positions[1])) - 1.0)
    net = contact_network(p)
    assert net.n_contacts == 3 * p.n
    assert net.z == 6.0
    assert net.n_rattlers == 0
    assert net.md_forces is None and net.potential is None
    # each disk has contact angles 0, 60, 120 degrees (mod 180) three times over
    counts = np.bincount(net.pairs.ravel(), minlength=p.n)
    assert np.all(counts == 6)
    np.testing.assert_allclose(np.sort(np.unique(np.round(np.degrees(net.phi), 6))), [0, 60, 120],
                               atol=1e-6)
    assert d < 1e-14


def test_tolerance_is_what_catches_round_off():
    # a contact at distance (R_i + R_j)(1 + 1e-12): contact with the default tol, not with tol=0
    p = Packing([[1.0, 1.0], [2.0 + 1e-12, 1.0]], [0.5, 0.5], [10.0, 10.0])
    assert contact_network(p, remove_rattlers=False).n_contacts == 1
    assert contact_network(p, remove_rattlers=False, tol=0.0).n_contacts == 0
    # beyond the tolerance: no contact
    q = Packing([[1.0, 1.0], [2.0 + 1e-8, 1.0]], [0.5, 0.5], [10.0, 10.0])
    assert contact_network(q, remove_rattlers=False).n_contacts == 0


def test_bidisperse_square_checkerboard_of_touching_disks():
    # species alternate, spacing a = R_small + R_big: every disk touches 4 of the other kind
    n = 8
    rs, rb = 0.5, 0.7
    a = rs + rb
    pos = np.array([(i * a, j * a) for j in range(n) for i in range(n)]) + [0.31415926, 0.2718281]
    radii = np.array([rs if (i + j) % 2 == 0 else rb for j in range(n) for i in range(n)])
    p = Packing(pos, radii, [n * a, n * a])
    net = contact_network(p)
    assert net.n_rattlers == 0
    assert net.z == 4.0
    np.testing.assert_allclose(net.length, a, rtol=1e-14)
    assert set(np.round(np.degrees(net.phi), 9)) == {0.0, 90.0}
    # contacts are only between unlike species
    assert np.all(radii[net.pairs[:, 0]] != radii[net.pairs[:, 1]])


def test_minimum_image_branch_normal_and_angle():
    # disk 1 sits across the periodic boundary from disk 0
    p = Packing([[0.1, 5.0], [9.3, 5.4]], [0.5, 0.5], [10.0, 10.0])
    net = contact_network(p, remove_rattlers=False)
    assert net.pairs.tolist() == [[0, 1]]
    np.testing.assert_allclose(net.branch, [[0.8, -0.4]], atol=1e-12)
    np.testing.assert_allclose(net.length, [np.hypot(0.8, 0.4)], rtol=1e-14)
    np.testing.assert_allclose(net.normal, net.branch / net.length[:, None], rtol=1e-15)
    np.testing.assert_allclose(net.phi, [np.pi - np.arctan(0.5)], rtol=1e-14)
    for a in (net.pairs, net.branch, net.length, net.normal, net.phi, net.particles, net.rattlers):
        assert not a.flags.writeable
    with pytest.raises(AttributeError):
        net.z = 3  # frozen


# -- rattlers ---------------------------------------------------------------------------

def test_disk_with_two_contacts_is_a_rattler():
    site, c = vacancy_site()
    # small disk on the bisector towards neighbours at 0 and 60 degrees:
    # distance to both = sqrt(1 + t^2 - 2 t cos 30) = 0.7553 < 0.5 + 0.2553 + 1e-3
    t = 0.3
    xp = c + t * np.array([np.cos(np.pi / 6), np.sin(np.pi / 6)])
    r = np.sqrt(1 + t * t - 2 * t * np.cos(np.pi / 6)) - 0.5 + 1e-3
    p = triangular(remove=[site], extra=([xp], [r]))
    new = p.n - 1
    raw = contact_network(p, remove_rattlers=False)
    assert np.count_nonzero(raw.pairs == new) == 2
    net = contact_network(p)
    assert net.rattlers.tolist() == [new]
    assert net.n_particles == p.n - 1
    assert not np.any(net.pairs == new)


def test_three_contacts_in_a_half_plane_is_a_rattler():
    site, c = vacancy_site()
    # towards the 60-degree neighbour: contacts with the 0, 60, 120 degree neighbours,
    # whose directions (-17, 60, 137 degrees) leave a gap of 206 degrees
    xp = c + 0.3 * np.array([0.5, SQ3 / 2])
    p = triangular(remove=[site], extra=([xp], [0.45]))
    new = p.n - 1
    raw = contact_network(p, remove_rattlers=False)
    assert np.count_nonzero(raw.pairs == new) == 3
    net = contact_network(p)
    assert net.rattlers.tolist() == [new]
    # the crystal around is intact: 6 neighbours of the vacancy have 5 contacts each
    counts = np.bincount(net.pairs.ravel(), minlength=p.n)
    assert sorted(counts[:new])[:6] == [5] * 6 and np.all(counts[:new] >= 5)


def test_chain_reaction():
    site, c = vacancy_site()
    # A touches the 0-degree neighbour and B (2 contacts: rattler in the first pass);
    # B touches the 180 and 240 degree neighbours and A: 3 spanning contacts, so B
    # becomes a rattler only once A is gone.
    xa, xb = c + [0.25, 0.0], c + [-0.25, -0.1]
    p = triangular(remove=[site], extra=([xa, xb], [0.30, 0.35]))
    a, b = p.n - 2, p.n - 1
    raw = contact_network(p, remove_rattlers=False)
    nb_a = set(raw.pairs[(raw.pairs == a).any(axis=1)].ravel()) - {a}
    nb_b = set(raw.pairs[(raw.pairs == b).any(axis=1)].ravel()) - {b}
    assert len(nb_a) == 2 and b in nb_a
    assert len(nb_b) == 3 and a in nb_b
    # first pass alone: only A
    i, j = raw.pairs[:, 0], raw.pairs[:, 1]
    assert np.flatnonzero(_first_pass(p.n, i, j, raw.branch)).tolist() == [a]
    net = contact_network(p)
    assert net.rattlers.tolist() == [a, b]
    # 64 sites minus the vacancy: 3 * 64 - 6 contacts among 63 disks
    assert net.n_contacts == 3 * 64 - 6
    assert net.z == pytest.approx(2 * (3 * 64 - 6) / 63, rel=1e-15)


def _first_pass(n, i, j, branch):
    """The rattler rule applied once (no iteration), to see the chain's order."""
    import yielding.contacts as C
    owner = np.concatenate([i, j])
    ang = np.concatenate([np.arctan2(-branch[:, 1], -branch[:, 0]), np.arctan2(branch[:, 1], branch[:, 0])])
    count = np.bincount(owner, minlength=n)
    return (count < 3) | (C._max_gap(owner, ang, n) >= np.pi - C.HALF_PLANE_TOL)


def test_closed_half_plane_counts_as_rattler():
    # synthetic contact lists: disk 0 has contacts at exactly 0, 90 and 180 degrees
    # (gap exactly pi); disks 1..3 are each held by three frame contacts of their own.
    i, j, br = [], [], []
    for k, ang in zip((1, 2, 3), (0.0, 90.0, 180.0)):
        d = np.array([np.cos(np.radians(ang)), np.sin(np.radians(ang))])
        i.append(0); j.append(k); br.append(-d)          # r_0 - r_k = -d
        for m, extra in enumerate((0.0, 120.0, 240.0)):
            e = np.array([np.cos(np.radians(extra + 10)), np.sin(np.radians(extra + 10))])
            i.append(k); j.append(10 + 3 * k + m); br.append(-e)
    i, j, br = np.array(i), np.array(j), np.array(br)
    # frame disks (>= 10) have one contact each and go first; count only disks 0..3
    r = find_rattlers(30, i, j, br)
    assert r[0]
    # spanning version: move the 180-degree contact to 181 degrees -> gap < pi for disk 0,
    # but still all of 0..3 end as rattlers through the frame: so test the gap directly
    import yielding.contacts as C
    owner = np.zeros(3, dtype=int)
    assert C._max_gap(owner, np.radians([0.0, 90.0, 180.0]), 1)[0] >= np.pi - C.HALF_PLANE_TOL
    assert C._max_gap(owner, np.radians([0.0, 90.0, 180.5]), 1)[0] < np.pi - C.HALF_PLANE_TOL
    assert C._max_gap(owner, np.radians([-170.0, -10.0, 0.0]), 1)[0] == pytest.approx(np.radians(190))


def test_all_rattlers_gives_empty_network():
    p = Packing([[1.0, 1.0], [1.9, 1.0], [5.0, 5.0]], [0.5, 0.5, 0.5], [10.0, 10.0])
    net = contact_network(p)
    assert net.n_particles == 0 and net.n_contacts == 0 and net.z == 0.0
    assert net.rattlers.tolist() == [0, 1, 2]
    assert net.pairs.shape == (0, 2) and net.normal.shape == (0, 2)
    raw = contact_network(p, remove_rattlers=False)
    assert raw.n_contacts == 1 and raw.n_particles == 3


# -- bad geometry and arguments ------------------------------------------------------

def test_coincident_centres_raise():
    p = Packing([[1.0, 1.0], [1.0, 1.0], [5.0, 5.0]], [0.5, 0.5, 0.5], [10.0, 10.0])
    with pytest.raises(DegenerateGeometryError, match="disks 0 and 1 .*coincident"):
        contact_network(p)
    q = Packing([[1.0, 1.0], [1.0 + 1e-13, 1.0], [5.0, 5.0]], [0.5, 0.5, 0.5], [10.0, 10.0])
    with pytest.raises(DegenerateGeometryError):
        contact_network(q)


def test_bad_arguments():
    p = Packing([[1.0, 1.0], [2.0, 1.0]], [0.5, 0.5], [10.0, 10.0])
    with pytest.raises(ValueError, match="tol must be"):
        contact_network(p, tol=-1e-3)
    with pytest.raises(ValueError, match="tol must be"):
        contact_network(p, tol=np.nan)
    with pytest.raises(TypeError, match="yielding.Packing"):
        contact_network(p.positions)
    small = Packing([[0.5, 0.5], [1.5, 0.5]], [0.5, 0.5], [1.8, 1.8])
    with pytest.raises(InvalidPackingError, match="too small"):
        contact_network(small)
    odd = Packing([[1.0, 1.0], [2.0, 1.0]], [0.5, 0.5], [10.0, 10.0], {"potential": "morse"})
    with pytest.raises(InvalidPackingError, match="not a known potential"):
        contact_network(odd)


# -- the potential's own forces --------------------------------------------------------

@pytest.fixture(scope="module")
def packings():
    return {
        "wca": generate_packing(128, z=4.5, rng=11),
        "harmonic": generate_packing(128, z=5.0, potential="harmonic", rng=12),
        "wca_dense": generate_packing(256, z=6.0, rng=13),
    }


@pytest.mark.parametrize("name", ["wca", "harmonic", "wca_dense"])
def test_md_forces_balance_on_every_non_rattler(packings, name):
    net = contact_network(packings[name])
    assert net.md_forces is not None and net.potential == packings[name].meta["potential"]
    assert np.all(net.md_forces > 0)  # no zero-force contacts in generated packings
    assert residual(net) < 1e-9
    # rattlers of an energy minimum carry (essentially) no force
    full = contact_network(packings[name], remove_rattlers=False)
    is_r = np.isin(full.pairs, net.rattlers).any(axis=1)
    if is_r.any():
        assert full.md_forces[is_r].max() < 1e-9 * net.md_forces.mean()


def test_md_forces_match_the_potential_formula(packings):
    net = contact_network(packings["wca"])
    p = packings["wca"]
    sig = p.radii[net.pairs].sum(axis=1)
    s6 = (sig / net.length) ** 6
    np.testing.assert_allclose(net.md_forces, 24 * (2 * s6 ** 2 - s6) / net.length, rtol=1e-13)
    assert np.all(net.length < 2 ** (1 / 6) * sig)
    assert net.range_factor == 2 ** (1 / 6)


def test_forces_do_not_balance_when_perturbed(packings):
    # the residual check itself can fail: move one non-rattler by 1e-6
    p = packings["wca"]
    net = contact_network(p)
    pos = p.positions.copy()
    pos[net.particles[0]] += [1e-6, 0.0]
    q = Packing(pos, p.radii, p.box, p.meta)
    assert residual(contact_network(q)) > 1e-7


def test_network_pickles_read_only(packings):
    import pickle
    net = contact_network(packings["wca"])
    m = pickle.loads(pickle.dumps(net))
    assert m.z == net.z and np.array_equal(m.pairs, net.pairs)
    assert np.array_equal(m.md_forces, net.md_forces)
    assert not m.pairs.flags.writeable and not m.md_forces.flags.writeable
