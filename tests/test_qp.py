"""Tests of polytope.qp.project_nonneg (OSQP projection onto {A x = b, x >= 0})."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from polytope.errors import InvalidPolytopeError, LPError
from polytope.lp import LPStatus
from polytope.qp import project_nonneg


def test_simplex_projection_known_answer():
    # Projection onto the probability simplex has the closed form
    # y = max(x - theta, 0) with sum y = 1 (Held, Wolfe & Crowder 1974;
    # Duchi et al. 2008, doi:10.1145/1390156.1390191).
    rng = np.random.default_rng(0)
    x = rng.normal(size=12)
    u = np.sort(x)[::-1]
    css = np.cumsum(u) - 1
    k = np.max(np.flatnonzero(u - css / np.arange(1, 13) > 0)) + 1
    theta = css[k - 1] / k
    expect = np.maximum(x - theta, 0)
    r = project_nonneg(np.ones((1, 12)), [1.0], x).strict()
    assert r.status is LPStatus.OPTIMAL and r.polished and r.backend == "osqp"
    np.testing.assert_allclose(r.x, expect, atol=1e-9)


def test_point_inside_is_fixed():
    A = sp.csr_array(np.array([[1.0, 1, 0], [0, 1, 1]]))
    x = np.array([0.3, 0.7, 0.3])
    r = project_nonneg(A, A @ x, x).strict()
    np.testing.assert_allclose(r.x, x, atol=1e-9)


def test_infeasible_qp():
    r = project_nonneg(np.ones((1, 2)), [-1.0], np.zeros(2))
    assert r.status is LPStatus.INFEASIBLE and r.x is None
    with pytest.raises(LPError):
        r.strict()


@pytest.mark.parametrize("args,match", [
    ((np.ones((1, 2)), [1.0], [np.nan, 0.0]), "x must be finite"),
    ((np.ones((1, 2)), [1.0, 2.0], [0.0, 0.0]), r"b must have shape \(1,\)"),
    ((np.ones((1, 2)), [1.0], [0.0]), r"x must have shape \(2,\)"),
])
def test_bad_input(args, match):
    with pytest.raises(InvalidPolytopeError, match=match):
        project_nonneg(*args)
