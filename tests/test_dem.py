"""Frictional DEM packings (yielding.dem): the protocol's decisions, the rattler rule, bad input,
and, with LAMMPS installed, the DEM force network as a point of its own frictional force space."""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest

from polytope.lp import LPStatus, solve_lp
from yielding._dem_run import UNJAMMED, next_log_scale, quench_tolerance
from yielding.dem import DEMPacking, DEMSettings, dem_packing, frictional_rattlers, load_lammps
from yielding.errors import DEMUnavailableError, InvalidOptionError
from yielding.friction import frictional_stress_tensor, frictional_yield_stress

# ---------------------------------------------------------------- without LAMMPS


def test_pressure_search_decisions():
    target, tol = 1e-4, 1.5
    assert next_log_scale([(0.0, 1.2e-4)], target, tol) is None
    assert next_log_scale([(0.0, 0.0)], target, tol) == -math.inf          # nothing denser: compress on
    assert next_log_scale([(0.0, 1e-6)], target, tol) == -math.inf
    assert next_log_scale([(0.0, 5e-4)], target, tol) == pytest.approx(4e-4)   # expand by the guess
    # bracketed by two jammed states: the secant in ln L hits the target of a linear p(ln L)
    hist = [(0.0, 5e-4), (1e-3, 0.5e-4)]
    x_next = hist[-1][0] + next_log_scale(hist, target, tol)
    assert x_next == pytest.approx(1e-3 * (5e-4 - 1e-4) / (5e-4 - 0.5e-4))
    # an unjammed state in the bracket: bisection, and the tightest bracket is used
    hist = [(0.0, 5e-4), (2e-3, UNJAMMED * target / 2), (1e-3, UNJAMMED * target / 2)]
    assert hist[-1][0] + next_log_scale(hist, target, tol) == pytest.approx(0.5e-3)


def test_quench_tolerance_has_a_roundoff_floor():
    assert quench_tolerance(1e-9, 20.0, 1e-4) == 1e-9
    assert quench_tolerance(1e-9, 20.0, 1e-8) == pytest.approx(16 * np.finfo(float).eps * 20.0 / 1e-8)
    assert quench_tolerance(1e-9, 20.0, 0.0) == math.inf


def test_frictional_rattlers_two_contacts_suffice_chain_reaction():
    # a triangle 0-1-2 with a tail 2-3-4: 4 has one contact, then 3 has one left
    pairs = [(0, 1), (1, 2), (0, 2), (2, 3), (3, 4)]
    assert frictional_rattlers(6, pairs).tolist() == [False, False, False, True, True, True]
    # a ring: every grain has two contacts, none is a rattler (friction can hold it)
    ring = [(k, (k + 1) % 5) for k in range(5)]
    assert not frictional_rattlers(5, ring).any()


@pytest.mark.parametrize("kw, name", [({"N": 8}, "N"), ({"mu": 0.0}, "mu"), ({"mu": math.inf}, "mu"),
                                      ({"mu": -1.0}, "mu"), ({"pressure": 0.0}, "pressure"),
                                      ({"pressure": 1.0}, "pressure"), ({"settings": {}}, "settings")])
def test_bad_input_names_the_argument(kw, name):
    args = {"N": 64, "mu": 0.5, **kw}
    N, mu = args.pop("N"), args.pop("mu")
    with pytest.raises(InvalidOptionError, match=name):
        dem_packing(N, mu, **args)


@pytest.mark.parametrize("field, value", [("rate", 0.0), ("drag", -1.0), ("eta_n", float("nan")),
                                          ("chunk", 0), ("phi_start", 0.9), ("pressure_tol", 1.0),
                                          ("ftol", "small")])
def test_bad_settings_name_the_field(field, value):
    with pytest.raises(InvalidOptionError, match=f"DEMSettings.{field}"):
        DEMSettings(**{field: value})


def test_cache_needs_an_int_seed(tmp_path):
    with pytest.raises(InvalidOptionError, match="rng"):
        dem_packing(64, 0.5, rng=np.random.default_rng(1), cache_dir=tmp_path)


def test_missing_lammps_says_how_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "lammps", None)       # import lammps -> ImportError
    with pytest.raises(DEMUnavailableError, match=r'pip install -e "\.\[dem\]"') as e:
        load_lammps()
    assert isinstance(e.value, ImportError)


# ---------------------------------------------------------------- with LAMMPS

@pytest.fixture(scope="module", params=[0.1, 1.0])
def dem_and_cache(request, tmp_path_factory):
    pytest.importorskip("lammps")
    cache = tmp_path_factory.mktemp("dem")
    return dem_packing(128, request.param, pressure=1e-3, rng=2, cache_dir=cache), cache


@pytest.fixture
def dem(dem_and_cache):
    return dem_and_cache[0]


def _fbar(f):
    f = np.asarray(f)
    return float(f[f > 0].mean())


def test_extraction_matches_lammps(dem):
    """The package's net forces and torques of the read-back contacts equal LAMMPS's own."""
    r = dem.residuals()
    assert r.lammps_force <= r.lammps_bound
    assert r.lammps_torque <= r.lammps_bound
    assert r.stress <= r.stress_bound


def test_dem_network_balances_within_the_quench_tolerance(dem):
    r = dem.residuals()
    assert r.force <= r.force_bound
    assert r.torque <= r.torque_bound
    assert r.coulomb <= r.coulomb_bound
    # the bounds are the stated quench criterion (plus what rattlers carried), not something loose
    m = dem.packing.meta
    assert m["max_force_ratio"] <= m["quench_tol"] and m["max_torque_ratio"] <= m["quench_tol"]
    assert r.force_bound < 10 * m["quench_tol"]


def test_dem_network_is_a_point_of_its_own_force_space(dem):
    """Balance, torque and stress rows of F at the DEM's own stress hold at the DEM network to the
    quench residual; Coulomb holds to its bound; its t is at most the LP's largest t."""
    F, obj, x, t = dem.own_force_space()
    r = dem.residuals()
    net = dem.network
    scale = x.sum() / np.asarray(net.md_forces).sum()        # u_+ + u_- = f_n at F's pressure
    fbar = _fbar(net.md_forces)
    res = F.A @ x - F.b
    n_b = net.balanced.size
    force_rows, torque_rows, stress_rows = res[: 2 * n_b], res[2 * n_b: 3 * n_b], res[3 * n_b:]
    assert np.abs(force_rows).max() <= r.force_bound * fbar * scale
    assert np.abs(torque_rows).max() <= r.torque_bound * fbar * scale * net.radii.min()
    assert np.abs(stress_rows).max() <= 1e3 * np.finfo(float).eps
    assert x.min() >= -r.coulomb_bound * fbar * scale / (2 * dem.mu)
    lp = solve_lp(-obj, A_eq=F.A, b_eq=F.b, lb=0.0, backend="highs")
    assert lp.status is LPStatus.OPTIMAL
    assert t <= -lp.fun * (1 + 1e-9)


def test_dem_network_is_a_point_of_the_space_at_its_whole_stress(dem):
    """The space at the DEM's stress tensor (pressure, principal direction and q/p imposed) holds
    the DEM network: balance and torque rows to the quench residual, the three stress rows to
    round-off, Coulomb to its bound; its dimension is the generic count 2 N_c - 3 N' - 1 (a check);
    the DEM's q/p lies in the LP range along its own direction."""
    space, x = dem.own_stress_space()
    F, obj, x0, t = dem.own_force_space()
    assert np.array_equal(x, x0) and space.tau == t and space.representation == "coulomb"
    r, net = dem.residuals(), dem.network
    f_n, f_t = space.forces(x)
    scale = f_n.sum() / np.asarray(net.md_forces).sum()
    fbar = _fbar(net.md_forces) * scale
    res = space.P.A @ x - space.P.b
    n_b = net.balanced.size
    assert np.abs(res[: 2 * n_b]).max() <= r.force_bound * fbar
    assert np.abs(res[2 * n_b: 3 * n_b]).max() <= r.torque_bound * fbar * net.radii.min()
    assert res.size == 3 * n_b + 3 and np.abs(res[3 * n_b:]).max() <= 1e3 * np.finfo(float).eps
    assert np.max(np.abs(f_t) - dem.mu * f_n) <= r.coulomb_bound * fbar
    assert space.P.dim == 2 * net.n_contacts - 3 * net.n_particles - 1
    t_dem, lo, hi = dem.own_stress_range()
    assert t_dem == t and lo <= t <= hi * (1 + 1e-9)


def test_stress_tensor_of_the_network_is_the_dem_stress(dem):
    """frictional_stress_tensor of the kept network, times V / A (it is normalised by V = sum |r_c|),
    is LAMMPS's virial stress up to what the rattler contacts carried (a branch is at most 1.4 long)."""
    net = dem.network
    V, A = float(np.sum(net.length)), dem.packing.volume
    s = frictional_stress_tensor(net, net.md_forces, net.md_tangential) * V / A
    s = np.array([[s[0, 0], s[1, 0]], [s[1, 0], s[1, 1]]])      # LAMMPS's xy is sum r_x F_y
    F_all, F_kept = np.hypot(dem.f_n_all, dem.f_t_all), np.hypot(net.md_forces, net.md_tangential)
    r = dem.residuals()
    tol = 1.4 * (F_all.sum() - F_kept.sum()) / A + r.stress_bound * dem.packing.meta["pressure"]
    assert np.abs(s - dem.stress).max() <= tol


def test_generalised_isostaticity_and_frictional_z(dem):
    """A stable frictional packing: 2 N_c - N_m >= 3 N' + 1 (generic), hence z > 3."""
    net = dem.network
    assert dem.isostatic_excess() >= 0
    assert dem.z >= 3.0 + 1.0 / net.n_particles
    ys = frictional_yield_stress(net, dem.mu)
    assert ys.tau_max > 0
    # at the yield vertex, at most 3 N' positive coordinates: 2 N_c' - N_m' <= 3 N'
    assert 2 * ys.n_carrying_max - ys.n_mobilised_max <= 3 * net.n_particles


def test_cache_round_trip(dem, tmp_path):
    f = tmp_path / "d.npz"
    dem.save(f)
    back = DEMPacking.load(f)
    assert back.packing == dem.packing
    assert np.array_equal(back.network.pairs, dem.network.pairs)
    assert np.array_equal(back.f_t, dem.f_t) and np.array_equal(back.network.rattlers, dem.network.rattlers)
    assert back.residuals() == dem.residuals()


def test_the_cache_returns_the_stored_packing(dem_and_cache):
    dem, cache = dem_and_cache
    again = dem_packing(128, dem.mu, pressure=1e-3, rng=2, cache_dir=cache)
    assert again.packing == dem.packing
    assert len(list(cache.glob("*.npz"))) == 1


def test_settings_are_part_of_the_key(dem):
    assert dem.packing.meta["settings"] == DEMSettings().key()
