"""Fast versions (N <= 256) of the stiff cases of the stability benchmark.

The full-size study is ``python -m benchmarks.stability``; the cases are built
by ``_stability_cases`` (network surgery), shared with it.

Near yield, near isostaticity, units, near-degenerate geometry, and the
flagging of uncertain results (an LP ending NUMERICAL, a sampler with R-hat >
1.01, and the paper_figs report that must print both).

Known answers used:

* near tau_m, when the optimal face at tau_m is a single vertex, F_tau is a
  slice of that vertex's cone, so its Chebyshev radius is exactly linear in
  ``tau_m - tau``: ``r(0.999 tau_m) / r(0.99 tau_m) = 0.1``;
* a vertex of F_tau has ``rank = 2 n_active + 1`` non-zero forces: the network
  of its support is at the isostatic count and its F_tau is that single point;
* lengths enter the force space only through ratios (normals, and the stress
  normalisation ``V = sum |r_c|``), so rescaling all lengths changes nothing
  beyond rounding.
"""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace as NS

import numpy as np
import pytest

import polytope
import yielding
from polytope.errors import ConvergenceWarning, LPError, NumericalWarning
from polytope.lp import LPStatus, solve_lp
from yielding.errors import (DegenerateGeometryError, EmptyForceSpaceError,
                             InfeasibleStressError)

from _stability_cases import edited_network, isostatic_networks, rattler_packing

HERE = Path(__file__).parent
DATA = HERE / "data"


@pytest.fixture(scope="module")
def pk128():
    return yielding.load_packing(DATA / "force_packing_N128_z4.50_seed2.npz")


@pytest.fixture(scope="module")
def net128(pk128):
    return yielding.contact_network(pk128)


@pytest.fixture(scope="module")
def ys128(net128):
    return yielding.yield_stress(net128, cross_check=("scipy", "cvxpy"))


# ---------------------------------------------------------------- near yield
def test_backends_agree_on_the_interval(ys128):
    for be, lo, hi, rel in ys128.cross_check:
        assert rel <= 1e-7, be
    assert ys128.status_min is LPStatus.OPTIMAL and ys128.status_max is LPStatus.OPTIMAL


def test_near_yield_radius_is_linear_and_dim_is_generic(net128, ys128):
    generic = net128.n_contacts - 2 * net128.n_particles - 1
    radii = {}
    for frac in (0.99, 0.999, 0.9999):
        P = yielding.force_space(net128, frac * ys128.tau_m, interval=ys128)
        assert P.dim == generic
        c = P.chebyshev_center()
        assert c.status is LPStatus.OPTIMAL
        eq, mn = P.residuals(c.center)
        assert eq <= 1e-12 and mn >= 0.0
        radii[frac] = c.radius
    # exact cone slice: the ratios are 0.1 up to the LP's rounding
    assert radii[0.999] / radii[0.99] == pytest.approx(0.1, rel=1e-8)
    assert radii[0.9999] / radii[0.999] == pytest.approx(0.1, rel=1e-8)
    # the simplex backends agree to rounding on the thinnest one
    P = yielding.force_space(net128, 0.9999 * ys128.tau_m, interval=ys128)
    assert P.chebyshev_center(backend="scipy").radius == pytest.approx(radii[0.9999], rel=1e-9)


def test_at_and_beyond_tau_m(net128, ys128):
    P = yielding.force_space(net128, ys128.tau_m, interval=ys128)
    assert P.dim == 0
    assert np.allclose(P.hull.x0, ys128.f_max, rtol=0, atol=1e-9)
    res = polytope.sample(P)
    assert res.dim == 0 and res.mean_sq_distance == 0.0
    with pytest.raises(InfeasibleStressError, match="outside the feasible interval") as info:
        yielding.force_space(net128, 1.0001 * ys128.tau_m, interval=ys128)
    assert info.value.tau_max == ys128.tau_max


def test_hull_of_thin_polytope_at_z6_does_not_fail():
    # a thin polytope: a warm-started round of the hull reduction's
    # implicit-equality LP may end "Optimal" slightly above the primal
    # feasibility tolerance; the reduction must re-solve it, not fail
    net = yielding.contact_network(yielding.load_packing(DATA / "force_packing_N256_z6.00_seed1.npz"))
    ys = yielding.yield_stress(net)
    P = yielding.force_space(net, 0.9999 * ys.tau_m, interval=ys)
    assert P.dim == net.n_contacts - 2 * net.n_particles - 1
    r = P.chebyshev_center()
    assert r.status is LPStatus.OPTIMAL and 0 < r.radius < 1e-3


# -------------------------------------------------------- near isostaticity
def test_isostatic_count_point_and_empty(net128):
    iso, iso_empty, v = isostatic_networks(net128, 0.0)
    assert iso.n_contacts == 2 * iso.n_particles + 1
    P = yielding.force_space(iso, 0.0)
    assert P.dim == 0
    assert P.chebyshev_center().radius == 0.0
    assert np.abs(P.hull.x0 - v).max() <= 1e-9 * v.max()
    assert iso_empty.n_contacts == 2 * iso_empty.n_particles
    # F is at most a point here: either empty, or a point with tau != 0
    with pytest.raises((EmptyForceSpaceError, InfeasibleStressError)):
        yielding.force_space(iso_empty, 0.0)
    try:
        ys = yielding.yield_stress(iso_empty)
    except EmptyForceSpaceError:
        return
    # the two polished vertices of a single-point F may cross by rounding:
    # the interval must still be ordered and accepted by force_space
    assert ys.tau_min <= ys.tau_max and ys.width <= 1e-12
    P = yielding.force_space(iso_empty, ys.tau_max, interval=ys)
    assert P.dim == 0


# --------------------------------------------------------------------- units
@pytest.mark.parametrize("how", ["x1e-8", "x1e8", "+1e6"])
def test_units_do_not_change_results(pk128, net128, ys128, how):
    meta = dict(pk128.meta)
    if how == "+1e6":
        pk = yielding.Packing(pk128.positions + 1e6, pk128.radii, pk128.box, meta)
        rtol = 1e-9        # positions lose ~1e-10 when wrapped back into the box
    else:
        s = {"x1e-8": 1e-8, "x1e8": 1e8}[how]
        pk = yielding.Packing(pk128.positions * s, pk128.radii * s, pk128.box * s, meta)
        rtol = 1e-12       # only rounding
    net = yielding.contact_network(pk)
    assert net.n_contacts == net128.n_contacts and net.n_rattlers == net128.n_rattlers
    ys = yielding.yield_stress(net)
    assert ys.tau_max == pytest.approx(ys128.tau_max, rel=rtol)
    assert ys.tau_min == pytest.approx(ys128.tau_min, rel=rtol)
    P = yielding.force_space(net, 0.0, interval=ys)
    P0 = yielding.force_space(net128, 0.0, interval=ys128)
    assert P.dim == P0.dim
    assert P.chebyshev_center().radius == pytest.approx(P0.chebyshev_center().radius, rel=rtol)


# ------------------------------------------------- near-degenerate geometry
def test_two_contacts_at_the_same_angle(net128):
    k = net128.particles[0]
    cs = np.flatnonzero((net128.pairs == k).any(axis=1))
    c1, c2 = cs[0], cs[1]
    sgn = 1.0 if net128.pairs[c1, 0] == k else -1.0
    sgn2 = 1.0 if net128.pairs[c2, 0] == k else -1.0
    a = np.arctan2(*(sgn * net128.normal[c1])[::-1])
    out = {}
    for delta in (1e-8, 0.0):
        e = edited_network(net128, c2, normal=sgn2 * np.array([np.cos(a + delta), np.sin(a + delta)]))
        ys = yielding.yield_stress(e, cross_check=("scipy",))
        assert ys.max_backend_rel_diff <= 1e-7
        P = yielding.force_space(e, 0.0, interval=ys)
        out[delta] = (ys.tau_m, P.dim, P.chebyshev_center().radius)
    # exactly parallel is the continuous limit of nearly parallel
    assert out[0.0][1] == out[1e-8][1]
    assert out[0.0][0] == pytest.approx(out[1e-8][0], rel=1e-6)
    assert out[0.0][2] == pytest.approx(out[1e-8][2], rel=1e-6)


def test_very_short_contact(pk128, net128):
    mean = float(net128.length.mean())
    e = edited_network(net128, 0, length=1e-10 * mean)
    P = yielding.force_space(e, 0.0)
    assert P.dim == yielding.force_space(net128, 0.0).dim
    assert P.chebyshev_center().status is LPStatus.OPTIMAL
    # in a packing, centres that close have no defined normal: a named error
    pos = np.array(pk128.positions)
    i, j = net128.pairs[0]
    pos[j] = pos[i] + [1e-10 * mean, 0.0]
    with pytest.raises(DegenerateGeometryError, match="coincident centres"):
        yielding.contact_network(yielding.Packing(pos, pk128.radii, pk128.box, dict(pk128.meta)))


def test_thirty_percent_rattlers_change_nothing(pk128, net128, ys128):
    p, net = rattler_packing(pk128, 0.30)
    assert net.n_rattlers >= 0.30 * p.n
    assert np.array_equal(net.pairs, net128.pairs)
    ys = yielding.yield_stress(net)
    assert ys.tau_max == pytest.approx(ys128.tau_max, rel=1e-12)
    P = yielding.force_space(net, 0.0, interval=ys)
    assert P.chebyshev_center().radius == pytest.approx(
        yielding.force_space(net128, 0.0, interval=ys128).chebyshev_center().radius, rel=1e-12)


# ------------------------------------------------ uncertain results flagged
def test_cvxpy_optimal_inaccurate_is_numerical_with_warning(monkeypatch):
    import cvxpy as cp
    real = cp.Problem.solve

    def inaccurate(self, *a, **kw):
        out = real(self, *a, **kw)
        self._status = cp.OPTIMAL_INACCURATE
        return out

    monkeypatch.setattr(cp.Problem, "solve", inaccurate)
    P = polytope.Polytope([[1.0, 1.0, 1.0]], [1.0])
    with pytest.warns(NumericalWarning, match="optimal_inaccurate"):
        r = P.maximize([1.0, 0.0, 0.0], backend="cvxpy")
    assert r.status is LPStatus.NUMERICAL and not r.ok
    with pytest.raises(LPError, match="NUMERICAL"):
        r.strict()


def test_highs_numerical_status_is_flagged_in_yield_stress(monkeypatch, net128):
    import polytope.highs as hi
    real = hi.run

    def unknown(h):
        name, x, fun, msg = real(h)
        return "NUMERICAL", x, fun, "Unknown (injected)"

    monkeypatch.setattr(hi, "run", unknown)
    with pytest.warns(NumericalWarning, match="Unknown"):
        r = solve_lp([1.0, 0.0], A_eq=[[1.0, 1.0]], b_eq=[1.0])
    assert r.status is LPStatus.NUMERICAL
    with pytest.warns(NumericalWarning), pytest.raises(LPError, match="NUMERICAL"):
        yielding.yield_stress(net128)
    with pytest.warns(NumericalWarning):
        ys = yielding.yield_stress(net128, strict=False)
    assert ys.status_max is LPStatus.NUMERICAL and np.isnan(ys.tau_max) and ys.f_max is None


def test_sampler_with_large_rhat_is_not_converged_and_warns(net128, ys128):
    P = yielding.force_space(net128, 0.0, interval=ys128)
    with pytest.warns(ConvergenceWarning, match="not converged: R-hat"):
        res = polytope.sample(P, "chr", chains=4, n_steps=8, thin=1, burn_in=0, rng=3)
    assert res.rhat > 1.01 and res.converged is False
    assert any("not converged" in w for w in res.warnings)


def test_paper_figs_report_prints_the_flags(tmp_path, monkeypatch, pk128, net128, ys128):
    from paper_figs.run.cache import CacheStats
    from paper_figs.cli import SampleView
    from paper_figs.run.codecs import encode_sample
    from paper_figs.run.plan import PackingTask
    from paper_figs.report import FigureResult, FigureStatus, write_report
    from paper_figs.run.workers import run_packing_task

    # a non-converged ensemble is uncertain, and says why
    P = yielding.force_space(net128, 0.0, interval=ys128)
    with pytest.warns(ConvergenceWarning):
        res = polytope.sample(P, "chr", chains=4, n_steps=8, thin=1, burn_in=0, rng=3)
    rhat = f"R-hat = {res.rhat:.4g} > 1.01"
    task = NS(packing=NS(z=5.0), tau=0.1, tau_m=0.4, endpoint=False)
    v = SampleView(task, {**encode_sample(res), "warnings": list(res.warnings)}, cached=False)
    assert rhat in v.uncertain and "converged = False" in v.uncertain
    # an LP that did not end OPTIMAL reaches the packing payload
    real = yielding.yield_stress

    def numerical(net, **kw):
        ys = real(net)
        import dataclasses
        return dataclasses.replace(ys, status_max=LPStatus.NUMERICAL)

    monkeypatch.setattr(yielding, "yield_stress", numerical)
    pay = {"positions": np.asarray(pk128.positions), "radii": np.asarray(pk128.radii),
           "box": np.asarray(pk128.box), "meta_json": json.dumps(dict(pk128.meta))}
    out = run_packing_task(PackingTask(N=128, z=4.5, seed=2), existing=pay)
    assert out["yield_status"] == "NUMERICAL"
    # and the report lists uncertain results instead of hiding them
    st = FigureStatus("fig4", "test", state="built", result=FigureResult(
        uncertain=[f"z = 4.5: tau_m LP status {out['yield_status']}", f"{v.describe()}: {v.uncertain}"]))
    path = write_report(tmp_path / "report.md", statuses=[st], header={}, packings=None, tasks_table=None,
                        notes=[], cache_stats=CacheStats(), wall_seconds=0.0)
    text = path.read_text()
    assert "UNCERTAIN: z = 4.5: tau_m LP status NUMERICAL" in text
    assert f"UNCERTAIN: z = 5, tau = 0.1 (0.25 tau_m): {v.uncertain}" in text
