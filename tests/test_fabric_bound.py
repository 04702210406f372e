"""The fabric tensor and the truncated-series bound on q/p for an anisotropic fabric and friction:
the isotropic limit (the paper's 2/3 and positivity's 1/sqrt 2), the closed forms along the fabric,
symmetries, and an independent semidefinite formulation of the same truncated problem."""

from types import SimpleNamespace

import numpy as np
import pytest

from analysis import (InvalidInputError, fabric_bound, fabric_bound_aligned, fabric_bound_surface, fabric_tensor,
                      untruncated_bound)

TOL = 1e-9          # the cutting planes' constraint violation; the optimum carries an error of this order
# (a violating optimum becomes feasible by adding tol, or tol/mu with friction, to fbar_n's constant
# term: an error O(tol / min(mu, 1)), with a prefactor of the stress rows, up to 100); at the
# minor-axis reading's fourth-order zero the repair vanishes there and costs O(sqrt(tol))
TOL_DOUBLE = np.sqrt(TOL)


def tolerance(reading, mu=0.0):
    return TOL_DOUBLE if reading == "minor_axis" else 100 * TOL / min(mu, 1.0) if mu > 0 else 100 * TOL


# -- the fabric tensor ---------------------------------------------------------------------------

def _net(phi, length=None):
    phi = np.asarray(phi, dtype=float)
    return SimpleNamespace(phi=phi, length=np.ones(phi.size) if length is None else np.asarray(length, float))


def test_fabric_tensor_is_twice_the_eigenvalue_gap_along_the_major_eigenvector():
    rng = np.random.default_rng(3)
    phi = np.mod(rng.vonmises(0.7, 1.5, 400) / 2, np.pi)       # contacts gathered about 0.35 rad
    length = rng.uniform(0.9, 1.3, phi.size)
    r = fabric_tensor(_net(phi, length)).iloc[0]
    w = length / length.sum()
    n = np.column_stack([np.cos(phi), np.sin(phi)])
    R = (w[:, None, None] * n[:, :, None] * n[:, None, :]).sum(axis=0)
    lam, vec = np.linalg.eigh(R)
    np.testing.assert_allclose([r["R_xx"], r["R_yy"], r["R_xy"]], [R[0, 0], R[1, 1], R[0, 1]], atol=1e-14)
    assert r["anisotropy"] == pytest.approx(2 * (lam[1] - lam[0]), abs=1e-13)
    assert r["direction"] == pytest.approx(np.mod(np.arctan2(vec[1, 1], vec[0, 1]), np.pi), abs=1e-12)
    # rotating every contact by alpha rotates the direction by alpha and keeps the amplitude
    rot = fabric_tensor(_net(phi + 0.4, length)).iloc[0]
    assert rot["anisotropy"] == pytest.approx(r["anisotropy"], abs=1e-13)
    assert rot["direction"] == pytest.approx(r["direction"] + 0.4, abs=1e-12)
    plain = fabric_tensor(_net(phi, length), weighted=False).iloc[0]
    assert plain["anisotropy"] != r["anisotropy"] and not plain["weighted"]


def test_fabric_tensor_of_crystals_and_bad_input():
    assert fabric_tensor(_net([0.0, np.pi / 2])).iloc[0]["anisotropy"] == pytest.approx(0.0, abs=1e-15)
    tri = fabric_tensor(_net([0.0, np.pi / 3, 2 * np.pi / 3])).iloc[0]
    assert tri["anisotropy"] == pytest.approx(0.0, abs=1e-15)
    one = fabric_tensor(_net([0.3, 0.3])).iloc[0]          # every contact along 0.3: R = n n, a = 2
    assert one["anisotropy"] == pytest.approx(2.0) and one["direction"] == pytest.approx(0.3)
    with pytest.raises(InvalidInputError, match="phi is empty"):
        fabric_tensor(_net([]))
    with pytest.raises(InvalidInputError, match="same length"):
        fabric_tensor(_net([0.1, 0.2], [1.0]))


# -- the bound -------------------------------------------------------------------------------

def test_isotropic_limit_is_the_paper_s_two_thirds_and_eq_4():
    b = fabric_bound(0.0)
    assert b.t_max == pytest.approx(2 / 3, abs=10 * TOL)
    phi = np.linspace(0, np.pi, 181)
    fn, ft = b.curve(phi)
    np.testing.assert_allclose(fn, 1 + 4 / 3 * np.sin(2 * phi) - 1 / 3 * np.cos(4 * phi), atol=1e-6)
    assert np.all(ft == 0) and fn.min() >= -TOL
    free = fabric_bound(0.0, reading="free")
    assert free.t_max == pytest.approx(2 ** -0.5, abs=10 * TOL)
    # an isotropic fabric: the same bound in every direction
    for th in (0.0, 0.3, 2.0):
        assert fabric_bound(0.0, th).t_max == pytest.approx(2 / 3, abs=10 * TOL)


@pytest.mark.parametrize("a", [-0.6, -0.2, 0.05, 0.3, 0.9])
@pytest.mark.parametrize("reading", ["minor_axis", "free"])
def test_loaded_along_the_fabric_the_closed_forms(a, reading):
    b = fabric_bound(a, 0.7, fabric_direction=0.7, reading=reading)
    assert b.t_max == pytest.approx(fabric_bound_aligned(a, reading=reading), abs=10 * TOL)
    if reading == "minor_axis":
        assert fabric_bound_aligned(a) == (8 + 7 * a) / (12 + 8 * a)
    # across the fabric is the fabric turned by 90 degrees
    across = fabric_bound(a, 0.7 + np.pi / 2, fabric_direction=0.7, reading=reading)
    assert across.t_max == pytest.approx(fabric_bound_aligned(-a, reading=reading), abs=10 * TOL)


def test_first_order_in_a_the_bound_is_a_cos_2_theta_harmonic():
    a = 1e-3
    th = np.linspace(0, np.pi, 8, endpoint=False)
    t = fabric_bound_surface(a, 0.2, th)["t_bound"].to_numpy()
    np.testing.assert_allclose(t, 2 / 3 + 5 / 36 * a * np.cos(2 * (th - 0.2)), atol=2 * a ** 2 + 10 * TOL)


def test_rotation_covariance_of_the_bound():
    for reading in ("minor_axis", "free"):
        for mu in (0.0, 0.4):
            b = fabric_bound(0.25, 0.3, fabric_direction=1.1, mu=mu, reading=reading).t_max
            r = fabric_bound(0.25, 0.3 + 0.77, fabric_direction=1.1 + 0.77, mu=mu, reading=reading).t_max
            assert r == pytest.approx(b, abs=tolerance(reading, mu))


def test_friction_raises_the_bound_between_its_construction_and_the_untruncated_limit():
    """f_t = mu f_n turns the frictionless optimum by atan(mu)/2 and stretches it by sqrt(1 + mu^2): a
    feasible point, so t_b(mu) >= sqrt(1 + mu^2) t_b(0) for an isotropic fabric; and t <= sqrt(1 + mu^2)
    holds for every network."""
    last = fabric_bound(0.0, reading="free").t_max
    for mu in (0.1, 0.3, 0.6, 1.0):
        b = fabric_bound(0.0, mu=mu, reading="free")
        assert b.t_max >= np.hypot(1, mu) * 2 ** -0.5 - 10 * TOL
        # ... and no more: Coulomb's cone only turns and stretches positivity's optimum (found, not derived)
        assert b.t_max == pytest.approx(np.hypot(1, mu) * 2 ** -0.5, abs=tolerance("free", mu))
        assert last - 10 * TOL <= b.t_max <= untruncated_bound(mu) + 10 * TOL
        fn, ft = b.curve(np.linspace(0, np.pi, 721))
        assert np.all(np.abs(ft) <= mu * fn + 1e-8)
        last = b.t_max


def test_an_independent_semidefinite_formulation_agrees():
    """The same truncated problem with f_n and mu f_n +- f_t written as sums of squares (Fejer-Riesz: a
    non-negative trigonometric polynomial of degree 2 in psi is v^T Q v, v = (1, cos psi, sin psi),
    Q >= 0), stress functionals by quadrature, solved by CLARABEL."""
    cp = pytest.importorskip("cvxpy")
    a, tc, th, mu = 0.35, 0.4, 1.0, 0.3
    psi = 2 * np.pi * np.arange(64) / 64
    E = np.column_stack([np.ones(64), np.cos(psi), np.sin(psi), np.cos(2 * psi), np.sin(2 * psi)])
    w = 1 + a * np.cos(psi - 2 * tc)

    def coef(Q):    # v^T Q v on (1, cos, sin, cos 2, sin 2)
        return cp.hstack([Q[0, 0] + (Q[1, 1] + Q[2, 2]) / 2, 2 * Q[0, 1], 2 * Q[0, 2], (Q[1, 1] - Q[2, 2]) / 2,
                          Q[1, 2]])
    Qp, Qm = cp.Variable((3, 3), PSD=True), cp.Variable((3, 3), PSD=True)
    fn, ft = (coef(Qp) + coef(Qm)) / (2 * mu), (coef(Qp) - coef(Qm)) / 2
    Fn, Ft = E @ fn, E @ ft
    re = cp.sum(cp.multiply(w * np.cos(psi), Fn) - cp.multiply(w * np.sin(psi), Ft)) / 64
    im = cp.sum(cp.multiply(w * np.sin(psi), Fn) + cp.multiply(w * np.cos(psi), Ft)) / 64
    along = re * np.cos(2 * th) + im * np.sin(2 * th)
    perp = im * np.cos(2 * th) - re * np.sin(2 * th)
    prob = cp.Problem(cp.Maximize(along), [cp.sum(cp.multiply(w, Fn)) / 64 == 1, perp == 0])
    prob.solve(solver="CLARABEL")
    assert prob.status == "optimal"
    ours = fabric_bound(a, th, fabric_direction=tc, mu=mu, reading="free").t_max
    assert ours == pytest.approx(prob.value, abs=1e-6)       # CLARABEL's own accuracy is ~1e-8


@pytest.mark.parametrize("kwargs, match", [
    (dict(anisotropy=1.0), "anisotropy must be in \\(-1, 1\\)"),
    (dict(anisotropy=0.1, theta=np.nan), "theta must be finite"),
    (dict(anisotropy=0.1, mu=-0.1), "mu must be a finite friction coefficient >= 0"),
    (dict(anisotropy=0.1, reading="tight"), "reading must be one of"),
])
def test_bad_input_names_the_argument(kwargs, match):
    with pytest.raises(InvalidInputError, match=match):
        fabric_bound(**kwargs)
