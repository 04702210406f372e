"""Tests of the LP front end polytope.lp.solve_lp on every backend."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from polytope import lp as lpmod
from polytope.errors import InvalidPolytopeError, LPError, NumericalWarning
from polytope.lp import BACKENDS, LPResult, LPStatus, solve_lp

TOL = {"highs": 1e-9, "scipy": 1e-9, "cvxpy": 1e-7}


@pytest.mark.parametrize("backend", BACKENDS)
def test_textbook_lp(backend):
    # max 3x + 5y s.t. x <= 4, 2y <= 12, 3x + 2y <= 18, x, y >= 0
    # (Hillier & Lieberman's Wyndor example): optimum (2, 6), value 36.
    r = solve_lp([3.0, 5.0], A_ub=[[1.0, 0], [0, 2], [3, 2]], b_ub=[4.0, 12, 18],
                 maximize=True, backend=backend).strict()
    assert r.status is LPStatus.OPTIMAL and r.backend == backend and r.ok
    assert r.fun == pytest.approx(36.0, rel=TOL[backend])
    np.testing.assert_allclose(r.x, [2.0, 6.0], atol=10 * TOL[backend])
    assert not r.x.flags.writeable


@pytest.mark.parametrize("backend", BACKENDS)
def test_equalities_and_bounds(backend):
    # min x0 - x1 s.t. x0 + x1 + x2 = 2, -1 <= x0 <= 1, x1 <= 0.5, x2 free in [0, inf)
    A = sp.csr_array(np.array([[1.0, 1.0, 1.0]]))
    r = solve_lp([1.0, -1.0, 0.0], A_eq=A, b_eq=[2.0], lb=[-1.0, -np.inf, 0.0],
                 ub=[1.0, 0.5, np.inf], backend=backend).strict()
    assert r.fun == pytest.approx(-1.5, rel=TOL[backend])
    np.testing.assert_allclose(r.x[:2], [-1.0, 0.5], atol=10 * TOL[backend])


@pytest.mark.parametrize("backend", BACKENDS)
def test_infeasible(backend):
    r = solve_lp([1.0, 1.0], A_eq=[[1.0, 1.0]], b_eq=[-1.0], backend=backend)
    assert r.status is LPStatus.INFEASIBLE and r.x is None and np.isnan(r.fun)
    with pytest.raises(LPError) as ei:
        r.strict()
    assert ei.value.status is LPStatus.INFEASIBLE and ei.value.backend == backend


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("maximize", [False, True])
def test_unbounded(backend, maximize):
    sign = 1.0 if maximize else -1.0
    r = solve_lp([sign, 0.0], A_eq=[[1.0, -1.0]], b_eq=[1.0], maximize=maximize, backend=backend)
    assert r.status is LPStatus.UNBOUNDED and r.x is None
    assert r.fun == (np.inf if maximize else -np.inf)


@pytest.mark.parametrize("backend", BACKENDS)
def test_infeasible_and_dual_infeasible(backend):
    # Primal infeasible with an unconstrained improving column: a conic
    # solver reports "unbounded"; the front end must say INFEASIBLE.
    r = solve_lp([0.0, 0.0, 1.0], A_eq=[[1.0, 1, 0], [1, 1, 0]], b_eq=[1.0, 2.0],
                 maximize=True, backend=backend)
    assert r.status is LPStatus.INFEASIBLE


def test_ambiguous_status_is_resolved(monkeypatch):
    # Fake a backend that can only say "infeasible or unbounded" on the
    # first call, then answer the feasibility LP honestly.
    calls = []
    real = lpmod.solve_highs

    def fake(c, *args):
        calls.append(np.array(c))
        if len(calls) == 1:
            return lpmod._Raw("AMBIGUOUS", None, np.nan, "unbounded or infeasible")
        return real(c, *args)

    monkeypatch.setattr(lpmod, "solve_highs", fake)
    r = solve_lp([1.0, 0.0], A_eq=[[1.0, -1.0]], b_eq=[1.0], maximize=True)
    assert r.status is LPStatus.UNBOUNDED and "unbounded" in r.message
    assert len(calls) == 2 and np.all(calls[1] == 0)


def test_numerical_status_warns_and_keeps_message(monkeypatch):
    monkeypatch.setattr(lpmod, "solve_highs",
                        lambda *a: lpmod._Raw("NUMERICAL", np.array([1.0, 0.0]), 1.0,
                                              "Solve error: numerical difficulties"))
    with pytest.warns(NumericalWarning, match="numerical difficulties"):
        r = solve_lp([1.0, 0.0], A_eq=[[1.0, 1.0]], b_eq=[1.0])
    assert r.status is LPStatus.NUMERICAL and "numerical difficulties" in r.message
    np.testing.assert_array_equal(r.x, [1.0, 0.0])      # the inaccurate point is kept
    with pytest.raises(LPError, match="numerical difficulties"):
        r.strict()


def test_cvxpy_inaccurate_maps_to_numerical():
    # Two CLARABEL iterations cannot reach the tolerances: cvxpy says
    # "optimal_inaccurate" / "user_limit"; the front end must not say OPTIMAL.
    A = sp.random_array((20, 40), density=0.3, rng=np.random.default_rng(0)) + sp.eye_array(20, 40)
    b = A @ np.ones(40)
    with _maybe_warns():
        r = solve_lp(np.arange(40.0), A_eq=A, b_eq=b, backend="cvxpy",
                     options={"max_iter": 2})
    assert r.status in (LPStatus.NUMERICAL, LPStatus.LIMIT)
    assert "cvxpy/CLARABEL" in r.message


class _maybe_warns:
    """Accept a NumericalWarning (status NUMERICAL) or none (status LIMIT)."""

    def __enter__(self):
        import warnings
        self._cm = warnings.catch_warnings(record=True)
        self.caught = self._cm.__enter__()
        warnings.simplefilter("always")
        return self

    def __exit__(self, *exc):
        self._cm.__exit__(*exc)
        assert all(issubclass(w.category, NumericalWarning) for w in self.caught)
        return False


def test_highs_time_limit_is_limit():
    A = sp.random_array((200, 400), density=0.05, rng=np.random.default_rng(1)) + sp.eye_array(200, 400)
    b = A @ np.ones(400)
    r = solve_lp(np.random.default_rng(2).normal(size=400), A_eq=A, b_eq=b,
                 backend="highs", options={"time_limit": 0.0})
    assert r.status is LPStatus.LIMIT
    assert "time limit" in r.message.lower()


@pytest.mark.parametrize("backend", BACKENDS)
def test_no_variables(backend):
    assert solve_lp(np.zeros(0), A_eq=np.zeros((1, 0)), b_eq=[0.0], backend=backend).ok
    r = solve_lp(np.zeros(0), A_eq=np.zeros((1, 0)), b_eq=[1.0], backend=backend)
    assert r.status is LPStatus.INFEASIBLE


def test_backends_agree_on_random_lp():
    rng = np.random.default_rng(5)
    A = sp.random_array((30, 60), density=0.1, rng=rng) + sp.eye_array(30, 60)
    b = A @ rng.uniform(0.5, 1.5, 60)
    c = rng.normal(size=60)
    A_ub = np.ones((1, 60))
    funs = [solve_lp(c, A_eq=A, b_eq=b, A_ub=A_ub, b_ub=[200.0], backend=be).strict().fun
            for be in BACKENDS]
    assert funs[1] == pytest.approx(funs[0], rel=1e-10)
    assert funs[2] == pytest.approx(funs[0], rel=1e-7)


@pytest.mark.parametrize("method", ["highs", "highs-ds", "highs-ipm"])
def test_scipy_method_option(method):
    # options={"method": ...} picks linprog's HiGHS solver (the rest are
    # linprog options); every method ends at the Wyndor optimum (2, 6).
    r = solve_lp([3.0, 5.0], A_ub=[[1.0, 0], [0, 2], [3, 2]], b_ub=[4.0, 12, 18],
                 maximize=True, backend="scipy", options={"method": method}).strict()
    assert r.fun == pytest.approx(36.0, rel=1e-9)
    np.testing.assert_allclose(r.x, [2.0, 6.0], atol=1e-8)


def test_scipy_unknown_method_is_a_status_with_the_message():
    with pytest.warns(NumericalWarning):
        r = solve_lp([1.0], A_ub=[[1.0]], b_ub=[1.0], backend="scipy", options={"method": "simplex2"})
    assert r.status is LPStatus.NUMERICAL and "simplex2" in r.message


@pytest.mark.parametrize("kwargs,match", [
    (dict(c=[1.0, np.nan]), r"c must be finite; entry 1 is nan"),
    (dict(c=[1.0, 1.0], A_eq=[[1.0]], b_eq=[1.0]), r"A_eq must have shape \(k, 2\)"),
    (dict(c=[1.0, 1.0], A_eq=[[1.0, 1.0]]), "A_eq and b_eq must be given together"),
    (dict(c=[1.0, 1.0], A_eq=[[1.0, 1.0]], b_eq=[1.0, 2.0]), r"b_eq must have shape \(1,\)"),
    (dict(c=[1.0, 1.0], A_ub=[[1.0, np.inf]], b_ub=[1.0]), "A_ub must be finite"),
    (dict(c=[1.0, 1.0], lb=[0.0, np.nan]), r"lb must be free of nan; entry 1 is nan"),
    (dict(c=[1.0, 1.0], lb=np.inf), "lb must be < inf"),
    (dict(c=[1.0, 1.0], backend="glpk"), "backend must be one of"),
])
def test_bad_input(kwargs, match):
    c = kwargs.pop("c")
    with pytest.raises(InvalidPolytopeError, match=match):
        solve_lp(c, **kwargs)


def test_result_is_frozen():
    r = LPResult(LPStatus.OPTIMAL, np.ones(2), 1.0, "ok", "highs")
    with pytest.raises(AttributeError):
        r.fun = 2.0
    assert r.strict() is r
