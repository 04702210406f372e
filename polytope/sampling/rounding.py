"""Rounding maps ``T (D, D)`` that make the polytope near-isotropic.

Directions become ``d = Q T u``; the estimates stay in the original
coordinates (the map only changes how the chain moves).

- ``"pilot"``: eigen-decomposition of the covariance ``C`` of pilot samples
  in hull coordinates ``y = Q^T (x - x0)``, shrunk toward ``(tr C / D) I``
  with weight ``D / (D + n_samples)`` so that it stays well conditioned with
  few samples; ``T = V diag(sqrt(lambda / mean(lambda)))``.  For CHR only the
  rotation ``V`` matters (a chord is scale-free); HAR and the ball walk also
  use the scales.  The driver refits it after each of ``PILOT_ROUNDS``
  short phases in the first half of every burn-in phase, each fit pooling the
  later half of all burn-in samples so far (per chain).  It is not the
  default: a map fitted from chains that have not mixed yet can slow the
  walk down (for the billiard walk near yield it did not pay reliably).
- ``"dikin"``: the Dikin ellipsoid at the analytic centre ``x_c``
  (:mod:`polytope.centre`): ``H = Q^T diag(1 / x_c^2) Q`` and ``T =
  V diag(lambda^-1/2)`` from ``H = V diag(lambda) V^T``, scaled to unit
  mean square.  No samples are needed, so it cannot be misled by chains
  that have not mixed; each direction gets the extent that the barrier
  assigns to it, which on a slab (a force space near the end of its shear
  interval, extent O(1) along a face and O(tau_m - tau) across it, with
  "soft" directions between) is the slab's own shape.  Cost: a few dozen
  sparse Newton steps and one ``n D^2`` product.
- ``"auto"`` (the default of :func:`polytope.sample`): the Dikin map when
  the body is elongated, none when it is round.  The decision is the spread
  of the Dikin ellipsoid's axes, ``max / min`` of ``lambda^-1/2``
  (:func:`dikin_spread`): at or above :data:`AUTO_SPREAD` the Dikin map is
  used.  Measured on force spaces (``benchmarks/near_yield.md``): the spread
  is 2-3 at tau = 0 for most networks and grows as the force space becomes
  a slab near yield (5-11 at 0.5 tau_m, 35-50 at 0.9, 10^3 and more at
  0.999).  On a hull with a dense basis the map is ``T``; on a hull
  without one (large force spaces, the sparse hull route) the billiard walk
  takes the same rounding as a diagonal metric, walking in ``y = x / x_c``
  (:func:`dikin_metric`, the spread by Lanczos): no basis is built.  Other
  samplers build the basis for it when it takes at most 1 GB.
- ``"ellipsoid"``: maximum-volume inscribed ellipsoid ``{c + B u : |u| <= 1}``
  of ``{y : -Q_i y <= x0_i}`` (Boyd & Vandenberghe, Convex Optimization,
  sec. 8.4.2), solved with cvxpy; ``T = B / mean(eig B)``.  Only for
  ``D <= 50``: an SDP in D^2 unknowns, whose solve time grows steeply with D.
"""

from __future__ import annotations

import numpy as np

from polytope.errors import SamplingError
from polytope.validation import readonly

__all__ = ["rounding_matrix", "pilot_rounding", "ellipsoid_rounding", "dikin_rounding", "dikin_spread",
           "auto_rounding", "dikin_metric", "ROUNDINGS", "AUTO_SPREAD"]

#: names of the rounding maps :func:`rounding_matrix` computes
ROUNDINGS = ("pilot", "ellipsoid", "dikin")
#: Spread of the Dikin axes (max / min) from which ``rounding="auto"`` uses the Dikin map.
AUTO_SPREAD = 4.0

MAX_ELLIPSOID_DIM = 50


def pilot_rounding(geom, samples: np.ndarray) -> np.ndarray:
    """Rounding map from pilot samples ``(k, n_free)``; returns ``T (D, D)``."""
    Y = geom.to_hull(np.asarray(samples, dtype=np.float64))
    D = geom.D
    k = Y.shape[0]
    if k < 2:
        raise SamplingError(f"rounding='pilot' needs >= 2 pilot samples; got {k} (increase burn_in)")
    C = np.cov(Y, rowvar=False).reshape(D, D)
    mu = np.trace(C) / D
    if not mu > 0:
        raise SamplingError("rounding='pilot': pilot samples have zero spread (chains did not move)")
    a = D / (D + k)
    C = (1 - a) * C + a * mu * np.eye(D)
    lam, V = np.linalg.eigh(C)
    lam = np.maximum(lam, 1e-12 * lam.max())
    return V * np.sqrt(lam / lam.mean())[None, :]


def ellipsoid_rounding(geom) -> np.ndarray:
    """Rounding map from the maximum-volume inscribed ellipsoid; ``T (D, D)``."""
    D = geom.D
    if D > MAX_ELLIPSOID_DIM:
        raise SamplingError(
            f"rounding='ellipsoid' is limited to dim <= {MAX_ELLIPSOID_DIM}; got dim={D} (use 'pilot')"
        )
    import cvxpy as cp

    A = -np.asarray(geom.Q)
    b = np.asarray(geom.x0)
    B = cp.Variable((D, D), PSD=True)
    c = cp.Variable(D)
    # one vectorised SOC block (a Python list of m constraints canonicalises slowly)
    cons = [cp.norm(A @ B, 2, axis=1) + A @ c <= b]
    prob = cp.Problem(cp.Maximize(cp.log_det(B)), cons)
    try:
        prob.solve()
    except cp.error.SolverError as e:
        raise SamplingError(f"rounding='ellipsoid': cvxpy failed ({e})") from e
    if prob.status not in ("optimal", "optimal_inaccurate") or B.value is None:
        raise SamplingError(f"rounding='ellipsoid': cvxpy status {prob.status!r}")
    Bv = 0.5 * (B.value + B.value.T)
    lam = np.linalg.eigvalsh(Bv)
    if not lam.min() > 0:
        raise SamplingError("rounding='ellipsoid': degenerate ellipsoid")
    return Bv / lam.mean()


#: rows of Q per block of the product Q^T diag(w) Q (bounds the temporary copy)
_ROW_BLOCK = 2048


def dikin_rounding(geom) -> np.ndarray:
    """Rounding map from the Dikin ellipsoid at the analytic centre; ``T (D, D)``.

    The centre is found by Newton's method from the geometry's Chebyshev
    centre (:func:`polytope.centre.centre_of`).
    """
    return _dikin(geom)[0]


def dikin_spread(geom) -> float:
    """Spread ``max / min`` of the Dikin ellipsoid's axes at the analytic centre (1: a ball)."""
    return _dikin(geom)[1]


def auto_rounding(geom) -> tuple:
    """``(T or None, what)``: the Dikin map when its axes spread by :data:`AUTO_SPREAD` or more,
    else none; ``what`` says which and why (``counters["rounding"]``)."""
    T, spread = _dikin(geom)
    if spread >= AUTO_SPREAD:
        return T, f"auto: dikin (axis spread {spread:.3g} >= {AUTO_SPREAD:g})"
    return None, f"auto: none (axis spread {spread:.3g} < {AUTO_SPREAD:g})"


def _dikin(geom) -> tuple:
    from polytope.centre import centre_of

    xc, _, _ = centre_of(geom.A_red, geom.center)
    Q = np.asarray(geom.Q)
    D = geom.D
    H = np.zeros((D, D))
    for i in range(0, Q.shape[0], _ROW_BLOCK):
        B = Q[i:i + _ROW_BLOCK] / xc[i:i + _ROW_BLOCK, None]
        H += B.T @ B
    lam, V = np.linalg.eigh(0.5 * (H + H.T))
    if not lam.min() > 0:
        raise SamplingError("rounding='dikin': the barrier's Hessian is singular (a coordinate is "
                            "unbounded along the hull?)")
    s = 1.0 / np.sqrt(lam)
    return V * (s / np.sqrt(np.mean(s * s)))[None, :], float(s.max() / s.min())


def dikin_metric(geom, *, spread: bool = True, tol: float = 1e-2) -> tuple:
    """``(x_c, spread)``: the Dikin rounding of a geometry without a basis, as a diagonal metric.

    At the analytic centre ``x_c`` the Dikin ellipsoid is ``{x_c + d : A d = 0,
    |X_c^-1 d| <= 1}``: in ``y = x / x_c`` it is the unit ball of the hull
    at ``y = 1``.  Walking in ``y`` (``SamplerGeometry.with_metric(x_c)``) is
    therefore the walk whitened by :func:`dikin_rounding`: both give the hull
    the metric ``|X_c^-1 dx|``, and a billiard walk depends on its metric
    only.  No basis is needed: the scaled polytope ``{A X_c y = b, y >= 0}``
    is sparse like the original.

    ``spread`` is that of :func:`dikin_spread`, ``sqrt(lambda_max /
    lambda_min)`` of ``H = P X_c^-2 P`` on the hull, by Lanczos (ARPACK) with
    the projector ``P`` applied by sparse solves (relative tolerance
    ``tol``; the complement of the hull is shifted above ``lambda_max``).
    ``inf`` if the smallest eigenvalue does not converge; ``nan`` when not
    asked for (``spread=False``).
    """
    import scipy.sparse.linalg as spla
    from polytope.centre import centre_of

    xc, _, _ = centre_of(geom.A_red, geom.center)
    xc = readonly(np.array(xc, dtype=np.float64))
    if not spread:
        return xc, float("nan")
    fac = geom.projector
    w = 1.0 / np.asarray(xc) ** 2
    n = w.shape[0]
    shift = 2.0 * float(w.max())

    def h(v):
        return fac.project(w * fac.project(np.ravel(v)))

    def shifted(v):
        v = np.ravel(v)
        pv = fac.project(v)
        return fac.project(w * pv) + shift * (v - pv)

    kw = dict(k=1, tol=tol, maxiter=max(300, n // 10), ncv=min(n, 24))
    try:
        lmax = float(spla.eigsh(spla.LinearOperator((n, n), matvec=h), which="LA",
                                return_eigenvectors=False, **kw)[0])
        lmin = float(spla.eigsh(spla.LinearOperator((n, n), matvec=shifted), which="SA",
                                return_eigenvectors=False, **kw)[0])
    except spla.ArpackNoConvergence:
        return xc, float("inf")
    if not (lmin > 0 and lmax >= lmin):
        raise SamplingError("rounding='dikin': the barrier's Hessian is singular on the hull "
                            "(a coordinate is unbounded along the hull?)")
    return xc, float(np.sqrt(lmax / lmin))


def rounding_matrix(geom, kind: str, samples=None) -> np.ndarray:
    """``T (D, D)`` for ``kind`` in :data:`ROUNDINGS`."""
    geom.require_basis(f"rounding={kind!r}")
    if kind == "pilot":
        return pilot_rounding(geom, samples)
    if kind == "ellipsoid":
        return ellipsoid_rounding(geom)
    if kind == "dikin":
        return dikin_rounding(geom)
    raise SamplingError(f"rounding must be one of {ROUNDINGS}; got {kind!r}")
