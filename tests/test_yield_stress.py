"""The exact feasible interval [tau_min, tau_max] (yielding.yield_stress)."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import yielding
from yielding.errors import (EmptyForceSpaceError, InfeasibleStressError,
                             InvalidStressError, YieldingWarning)
from yielding.balance import force_space_free_shear
from yielding.force_space import force_space
from yielding.yield_stress import YieldStress, effective_coordination, yield_stress

from test_force_space import lattice_network, load_network, stored_packing_files

DATA = Path(__file__).parent / "data"


def test_perfect_crystal_known_answer():
    # Perfect triangular crystal: averaging an optimal network over the lattice
    # translations (a symmetry of F and of sigma_xy) gives an optimal network
    # that is uniform per direction (0, 60, 120 deg), f_0, f_60, f_120 with
    # sigma_xx = sigma_yy = 1/2  =>  f_0 = 1, f_60 + f_120 = 2, and
    # tau = (f_60 - f_120) / (2 sqrt 3). So tau_max = -tau_min = 1/sqrt(3).
    net = lattice_network(8, 6, noise=0.0)
    ys = yield_stress(net)
    assert ys.tau_max == pytest.approx(1 / np.sqrt(3), abs=1e-10)
    assert ys.tau_min == pytest.approx(-1 / np.sqrt(3), abs=1e-10)
    assert ys.contains_zero and ys.tau_m == ys.tau_max


def _check_optimal_networks(net, ys):
    F, c_xy = force_space_free_shear(net)
    for tau, f in ((ys.tau_min, ys.f_min), (ys.tau_max, ys.f_max)):
        assert F.contains(f, tol=1e-9)
        assert 2 * c_xy @ f == tau          # tau recomputed from the network itself
        assert not f.flags.writeable


def test_lattice_interval_and_optimal_networks():
    net = lattice_network(8, 8, z=5.5, noise=0.1, rng=2)
    ys = yield_stress(net)
    assert isinstance(ys, YieldStress)
    assert ys.status_min.name == ys.status_max.name == "OPTIMAL"
    assert -1 < ys.tau_min < 0 < ys.tau_max < 1
    _check_optimal_networks(net, ys)
    # a vertex of F has at most rank = 2 n_active non-zero forces
    for z, n_eff, n_act in ((ys.z_backbone_min, ys.n_eff_min, ys.n_active_min),
                            (ys.z_backbone_max, ys.n_eff_max, ys.n_active_max)):
        assert n_eff <= 2 * n_act
        assert 3.8 <= z <= 4.0
        assert z == 2 * n_eff / n_act
    # z_vertex counts all N' non-rattlers, also those left without a force
    for zv, zb, n_eff, n_act in ((ys.z_vertex_min, ys.z_backbone_min, ys.n_eff_min, ys.n_active_min),
                                 (ys.z_vertex_max, ys.z_backbone_max, ys.n_eff_max, ys.n_active_max)):
        assert zv == 2 * n_eff / net.n_particles
        assert n_act <= net.n_particles and zv <= zb


def test_effective_coordination_known_answer():
    net = SimpleNamespace(pairs=np.array([[0, 1], [1, 2], [2, 3], [0, 3], [4, 5]]))
    f = np.array([1.0, 0.0, 2.0, 1e-7, 3.0])
    z, n_eff, n_act = effective_coordination(net, f, zero_tol=1e-6)
    # contacts (0,1), (2,3), (4,5) carry force; particles 0..5 all touch one
    assert (n_eff, n_act) == (3, 6) and z == 1.0
    z, n_eff, n_act = effective_coordination(net, f, zero_tol=0.0)
    assert (n_eff, n_act) == (4, 6)


def test_contains_zero_is_reported_plainly():
    kw = dict(f_min=None, f_max=None, z_backbone_min=4.0, z_backbone_max=4.0, n_eff_min=0,
              n_eff_max=0, n_active_min=0, n_active_max=0, zero_tol=1e-6,
              status_min=None, status_max=None, message_min="", message_max="",
              backend="highs", n_particles=1, n_contacts=1, z=4.2)
    assert not YieldStress(tau_min=-0.0995, tau_max=-0.0101, **kw).contains_zero
    assert YieldStress(tau_min=-0.1, tau_max=0.0, **kw).contains_zero


def test_empty_force_space_is_named():
    # this crystal with contacts removed at random cannot carry an isotropic
    # pressure with repulsive forces (checked: F is empty on all backends)
    net = lattice_network(8, 8, z=5.0, noise=0.1, rng=1)
    with pytest.raises(EmptyForceSpaceError, match="sigma_xx = sigma_yy"):
        yield_stress(net)
    with pytest.raises(EmptyForceSpaceError):
        force_space(net, 0.0)


def test_empty_force_space_real_packing():
    # near z = 4 a packing may be unable to carry sigma_xx = sigma_yy at all
    # (found by tests/data/force_make_data.py; its own md forces have
    # sigma_xx != sigma_yy): no tau is feasible, and the error says why
    net = load_network(DATA / "force_empty_N256.npz")
    assert net.z < 4.3
    with pytest.raises(EmptyForceSpaceError, match="excludes 0"):
        yield_stress(net)
    for be in ("scipy", "cvxpy"):
        F, _ = force_space_free_shear(net)
        assert F.maximize(np.ones(F.n), backend=be).status.name == "INFEASIBLE"


@pytest.mark.parametrize("scale", [1e-6, 1e6])
def test_scale_invariance_lattice(scale):
    ref = yield_stress(lattice_network(8, 8, z=5.5, noise=0.1, rng=2))
    ys = yield_stress(lattice_network(8, 8, z=5.5, noise=0.1, rng=2, scale=scale))
    assert ys.tau_max == pytest.approx(ref.tau_max, rel=1e-9)
    assert ys.tau_min == pytest.approx(ref.tau_min, rel=1e-9)


# ----------------------------------------------------------- real packings --

@pytest.fixture(scope="module", params=[p.name for p in stored_packing_files()])
def net_and_ys(request):
    net = load_network(DATA / request.param)
    return DATA / request.param, net, yield_stress(net)


# dim F_tau at (tau_min, tau_max) of the stored packings, measured with
# yielding.force_space + Polytope.hull; for N256_z6.00 the face at tau_max is
# spanned by self-stresses of two rigid clusters (8 and 6 grains, 25 contacts)
END_FACE_DIMS = {
    "force_packing_N128_z4.50_seed2.npz": (0, 0),
    "force_packing_N256_z4.25_seed1.npz": (0, 0),
    "force_packing_N256_z6.00_seed1.npz": (0, 3),
}


def test_real_packing_interval(net_and_ys):
    path, net, ys = net_and_ys
    assert ys.tau_min < ys.tau_max
    _check_optimal_networks(net, ys)
    # a vertex of F: at most 2 n_active forces are non-zero (z_backbone <= 4)
    assert 3.8 <= ys.z_backbone_max <= 4.0 and 3.8 <= ys.z_backbone_min <= 4.0
    assert ys.contains_zero == (ys.tau_min <= 0 <= ys.tau_max)
    for k, (tau, f) in enumerate(((ys.tau_min, ys.f_min), (ys.tau_max, ys.f_max))):
        # F_tau at an end point is the optimal face of the LP (unique,
        # whatever the solver): a point, or a small face spanned by
        # self-stresses of rigid sub-clusters (see force_space, Notes)
        P = force_space(net, tau, interval=ys)
        assert P.dim == END_FACE_DIMS[path.name][k]
        assert P.contains(f, tol=1e-9)
        # the face (built by Polytope.optimal_face, without a sigma_xy row)
        # carries the end-point shear stress at its reference point
        _, c_xy = force_space_free_shear(net)
        assert 2.0 * c_xy @ P.hull.x0 == pytest.approx(tau, rel=1e-9, abs=1e-12)
        if P.dim == 0:
            np.testing.assert_allclose(P.hull.x0, f, atol=1e-7)
        else:
            support = P.hull.row_norms > 1e-9       # coordinates that move along the face
            assert support.sum() < 0.05 * net.n_contacts        # local
    with pytest.raises(InfeasibleStressError):
        force_space(net, ys.tau_max + 1e-6 * ys.width, interval=ys)
    other = lattice_network(8, 8, z=5.5, noise=0.1, rng=2)
    with pytest.raises(InvalidStressError, match="contacts"):
        force_space(other, 0.0, interval=ys)


@pytest.mark.parametrize("scale", [1e-6, 1e6])
def test_scale_invariance_real_packing(net_and_ys, scale):
    path, net, ys = net_and_ys
    scaled = load_network(path, scale=scale)
    assert scaled.n_contacts == net.n_contacts
    ys_s = yield_stress(scaled)
    assert ys_s.tau_max == pytest.approx(ys.tau_max, rel=1e-9)
    assert ys_s.tau_min == pytest.approx(ys.tau_min, rel=1e-9)


@pytest.mark.parametrize("other", ["scipy", "cvxpy"])
def test_backends_agree(net_and_ys, other):
    _, net, ys = net_and_ys
    ys2 = yield_stress(net, cross_check=(other,))
    assert ys2.cross_check[0][0] == other
    # relative to the interval width; CLARABEL (cvxpy) is an interior-point
    # method with default tolerances 1e-8
    assert ys2.max_backend_rel_diff <= 1e-7
    assert (ys2.tau_min, ys2.tau_max) == (ys.tau_min, ys.tau_max)


def test_cross_check_disagreement_warns(net_and_ys):
    _, net, _ = net_and_ys
    # CLARABEL's answer differs from the simplex vertex at the 1e-9 level,
    # so a zero tolerance must warn
    with pytest.warns(YieldingWarning, match="cvxpy"):
        yield_stress(net, cross_check=("cvxpy",), cross_check_rtol=0.0)


def _regression_cases():
    return sorted(DATA.glob("tau_m_*.json"))


@pytest.mark.parametrize("ref", [p.name for p in _regression_cases()])
def test_regression_tau_m_from_stored_geometry(ref):
    meta = json.loads((DATA / ref).read_text())
    net = yielding.contact_network(yielding.load_packing(DATA / meta["packing"]))
    assert net.n_contacts == meta["n_contacts"] and net.n_particles == meta["n_particles"]
    ys = yield_stress(net)
    assert ys.tau_max == pytest.approx(meta["tau_max"], rel=1e-9)
    assert ys.tau_min == pytest.approx(meta["tau_min"], rel=1e-9)
    assert ys.n_eff_max == meta["n_eff_max"]
