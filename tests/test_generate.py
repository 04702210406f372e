"""Jammed bidisperse packings from yielding.generate_packing."""

from __future__ import annotations

import numpy as np
import pytest

from yielding import contact_network, generate_packing, load_packing, write_packing
from yielding.errors import PackingGenerationError


def _strip_time(meta):
    return {k: v for k, v in meta.items() if k != "seconds"}


@pytest.mark.parametrize("N, z, potential, seed", [
    (128, 4.5, "wca", 1),
    (256, 5.0, "wca", 2),
    (256, 6.0, "wca", 3),
    (256, 4.1, "wca", 6),
    (128, 4.25, "harmonic", 4),
    (256, 6.0, "harmonic", 5),
])
def test_z_reaches_target(N, z, potential, seed):
    p = generate_packing(N, z=z, potential=potential, rng=seed)
    net = contact_network(p)
    # the meta z is the measured one, and it is within the documented tolerance
    assert net.z == p.meta["z"]
    assert abs(net.z - z) <= 0.05
    assert p.meta["z_target"] == z
    assert p.meta["n_rattlers"] == net.n_rattlers
    # 50:50 bidisperse, diameter ratio 1.4, square box
    assert np.count_nonzero(p.radii == 0.5) == N // 2
    assert np.count_nonzero(p.radii == 0.7) == N - N // 2
    assert p.box[0] == p.box[1]
    lam = 2 ** (1 / 6) if potential == "wca" else 1.0
    assert p.meta["range_factor"] == lam
    assert p.meta["phi_eff"] == pytest.approx(lam ** 2 * p.phi, rel=1e-14)
    # minimised: largest net force (all disks) below 1e-12 of the mean contact force,
    # or the round-off floor, and still far below 1e-9 on the stored float64 positions
    assert p.meta["max_force_ratio"] < max(1e-12, p.meta["roundoff_floor_ratio"])
    assert p.meta["max_force_ratio_stored"] < 1e-10
    fn = net.net_forces(net.md_forces)[net.particles]
    assert np.sqrt((fn ** 2).sum(axis=1)).max() < 1e-9 * net.md_forces.mean()


def test_phi_mode_and_monotone_z():
    lam2 = 2 ** (1 / 3)
    zs = []
    for phi_eff in (0.88, 0.95, 1.2):
        p = generate_packing(128, phi=phi_eff / lam2, rng=7)
        assert p.meta["phi_eff"] == pytest.approx(phi_eff, rel=1e-12)
        assert p.phi == pytest.approx(phi_eff / lam2, rel=1e-12)
        assert p.meta["z_target"] is None
        zs.append(p.meta["z"])
    assert zs[0] < zs[1] < zs[2]


def test_unjammed_phi_has_no_contacts():
    p = generate_packing(64, phi=0.6, potential="harmonic", rng=0)
    assert p.meta["z"] == 0.0
    assert p.meta["energy"] == 0.0


def test_same_rng_same_packing_different_rng_different():
    a = generate_packing(128, z=5.0, rng=42)
    b = generate_packing(128, z=5.0, rng=np.random.default_rng(42))
    c = generate_packing(128, z=5.0, rng=43)
    assert a.positions.tobytes() == b.positions.tobytes()
    assert _strip_time(a.meta) | {"seed": None} == _strip_time(b.meta) | {"seed": None}
    assert a.meta["seed"] == 42 and b.meta["seed"] is None
    assert not np.array_equal(a.positions, c.positions)


def test_round_trip_of_a_generated_packing(tmp_path):
    p = generate_packing(64, z=5.0, rng=3)
    for name in ("g.npz", "g.txt"):
        r = load_packing(write_packing(tmp_path / name, p))
        assert r == p
        assert contact_network(r).z == p.meta["z"]


def test_unreachable_z_raises():
    with pytest.raises(PackingGenerationError, match="z = 3.0 is not reachable"):
        generate_packing(64, z=3.0, rng=0)
    with pytest.raises(PackingGenerationError, match="not reachable"):
        generate_packing(64, z=11.5, rng=0)


@pytest.mark.parametrize("kwargs, match", [
    (dict(N=8, z=5.0), "N must be an integer >= 16, got N=8"),
    (dict(N=100.0, z=5.0), "N must be an integer"),
    (dict(N=True, z=5.0), "N must be an integer"),
    (dict(N=64), "exactly one of z and phi"),
    (dict(N=64, z=5.0, phi=0.8), "exactly one of z and phi"),
    (dict(N=64, z=np.nan), "z must be a finite"),
    (dict(N=64, z=-1.0), "z must be a finite"),
    (dict(N=64, phi=0.0), "phi must be finite and > 0"),
    (dict(N=64, phi=np.inf), "phi must be finite and > 0"),
    (dict(N=64, z=5.0, potential="lj"), "potential must be one of"),
    (dict(N=64, z=5.0, z_tol=0.0), "z_tol must be > 0"),
])
def test_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        generate_packing(**kwargs)


def test_box_too_small_for_few_disks_at_high_density():
    with pytest.raises(PackingGenerationError, match="too small"):
        generate_packing(16, phi=2.5, rng=0)


@pytest.mark.slow
@pytest.mark.parametrize("z", [4.1, 5.0, 6.0])
def test_n1024_reaches_target(z):
    # the time target (< 60 s) is measured by benchmarks/bench_packing.py, not asserted here
    p = generate_packing(1024, z=z, rng=0)
    assert abs(contact_network(p).z - z) <= 0.05


def test_progress_bar_runs(capsys):
    p = generate_packing(64, z=5.0, rng=0, progress=True)
    assert abs(p.meta["z"] - 5.0) <= 0.05
    assert "generate_packing N=64" in capsys.readouterr().err


# -- anisotropic preparation: quasi-static pure shear before the network is frozen ---------------

def test_zero_shear_strain_is_the_isotropic_default_bit_for_bit():
    a = generate_packing(64, z=5.0, rng=1)
    b = generate_packing(64, z=5.0, rng=1, shear_strain=0.0)
    assert a.positions.tobytes() == b.positions.tobytes() and a.box.tobytes() == b.box.tobytes()
    assert _strip_time(a.meta) == _strip_time(b.meta) and "shear_strain" not in a.meta


@pytest.mark.parametrize("strain", [0.1, -0.1])
def test_sheared_packings_hold_the_deviatoric_load_they_were_prepared_under(strain):
    """Compressing x (strain > 0) leaves sigma_xx > sigma_yy in the frozen packing's own forces, and
    the reverse for strain < 0; each packing is force-balanced at the target z in the sheared box."""
    from yielding import stress_rows

    dev = []
    for seed in (1, 2, 3):
        p = generate_packing(256, z=4.5, rng=seed, shear_strain=strain)
        net = contact_network(p)
        assert p.box[0] / p.box[1] == pytest.approx(np.exp(-2 * strain), rel=1e-14)
        assert abs(net.z - 4.5) <= 0.05 and p.meta["shear_strain"] == strain and p.meta["shear_steps"] == 10
        assert p.meta["max_force_ratio_stored"] < 1e-10
        s = stress_rows(net) @ net.md_forces
        dev.append((s[0] - s[1]) / (s[0] + s[1]))
    # every packing keeps the load's sign (an isotropic packing's own sigma_xx - sigma_yy is of either sign)
    assert np.all(np.sign(dev) == np.sign(strain)), dev


def test_shear_in_phi_mode_keeps_the_area():
    p = generate_packing(64, phi=0.75, potential="harmonic", rng=2, shear_strain=0.05)
    assert p.phi == pytest.approx(0.75, rel=1e-12)
    assert p.box[0] < p.box[1] and p.meta["shear_steps"] == 5


@pytest.mark.parametrize("value, match", [(np.nan, "shear_strain must be a finite strain"),
                                          (1.5, "shear_strain must be a finite strain in \\[-1, 1\\], got "
                                                "shear_strain=1.5"),
                                          ("0.1", "shear_strain must be a real number")])
def test_bad_shear_strain(value, match):
    with pytest.raises(ValueError, match=match):
        generate_packing(64, z=5.0, shear_strain=value)
