"""Rounding maps and start points for a polytope slice near the end of a functional's range.

Let ``P`` be a bounded polytope, ``c`` a linear functional with maximum
``c_max`` over ``P``, and ``P_t = P ∩ {c . x = t}`` a slice with
``t = c_max - delta``, ``delta`` small. The maximiser of ``c`` is a face
``G`` of ``P`` of dimension ``k``; as ``delta -> 0`` the slice is a slab:
extent O(1) along the ``k`` directions of ``G`` (``span(G - v)`` for a point
``v`` of ``G``), extent O(delta) across them. A random walk with isotropic
directions then spends its moves on the thin directions while the long
ones, which carry the variance, mix slowly.

Here the directions of ``G`` are embedded in the hull coordinates of the
slice (:func:`face_directions`), and a map ``T (D, D)`` for
:func:`polytope.sampling.sample` (``rounding=T``) scales them by their own
extent and the transversal ones by ``eps`` (:func:`face_rounding`). The walk
then runs on the image of the slice under ``T^{-1}``, whose shape no longer
degenerates as ``delta -> 0``. Start points dispersed along the face's
directions (:func:`face_starts`) let the chains start far apart along the
long directions, where the between-chain diagnostics can see them.

The module is pure geometry: it knows the slice through its
:class:`~polytope.sampling.SamplerGeometry` and the face through its
support (or a basis of its directions) only.
"""

from __future__ import annotations

import numpy as np

from polytope.validation import check_array, check_scalar
from polytope.errors import SamplingError, StartPointError

__all__ = ["face_directions", "face_rounding", "face_starts", "transversal_scale"]

#: singular values of the off-support rows below this (relative to the largest) span the face
NULL_RTOL = 1e-9
#: start points go at most this fraction of the chord from the centre to the boundary
START_REACH = 0.7


def _as_matrix(name, a, shape0=None) -> np.ndarray:
    return check_array(name, a, ndim=2, shape=None if shape0 is None else (shape0, None), copy=True,
                       error=SamplingError)


def face_directions(geom, *, support=None, basis=None, tol: float = 1e-7) -> np.ndarray:
    """Orthonormal basis ``U (D, k)`` of a face's directions in a geometry's hull coordinates.

    Parameters
    ----------
    geom : SamplerGeometry
        The slice (``build_geometry(P_t)``): ``Q (n_free, D)``, ``free (n,)``.
    support : (n,) bool, optional
        Coordinates positive on the relative interior of the face
        (:attr:`polytope.OptimalFace.support`). The face's directions are then
        the directions of the slice that vanish off the support: the null
        space of ``Q[off support]``.
    basis : (n, k) float, optional
        Instead of ``support``: a basis of ``span(G - v)`` in all ``n``
        coordinates (e.g. the face's ``hull.basis``); it must lie in the
        slice's direction space (checked to ``tol``).
    tol : float
        Largest residual ``|Q Q^T b - b| / |b|`` accepted for a column of
        ``basis``.

    Returns
    -------
    U : (D, k) float64
        Orthonormal columns; ``Q U`` spans the face's directions (``k = 0``:
        shape ``(D, 0)``).

    Raises
    ------
    SamplingError
        Neither or both of ``support`` / ``basis``, wrong shapes, or a basis
        that leaves the slice's direction space.

    Examples
    --------
    The square ``[0, 1]^2`` as ``{x + s = 1}`` (coordinates ``x0, x1, s0, s1``):
    its face ``x0 = 1`` (support: all but ``s0``) has the direction ``x1``.

    >>> import numpy as np
    >>> from polytope import Polytope
    >>> from polytope.sampling import build_geometry
    >>> P = Polytope(np.hstack([np.eye(2), np.eye(2)]), np.ones(2))
    >>> g = build_geometry(P)
    >>> U = face_directions(g, support=np.array([True, True, False, True]))
    >>> np.round(np.abs(g.Q @ U).ravel(), 6).tolist()
    [0.0, 0.707107, 0.0, 0.707107]
    """
    if (support is None) == (basis is None):
        raise SamplingError("face_directions: give exactly one of support= and basis=")
    Q = np.asarray(geom.Q, dtype=np.float64)
    free = np.asarray(geom.free, dtype=bool)
    D = Q.shape[1]
    if support is not None:
        s = np.asarray(support)
        if s.shape != free.shape or s.dtype != bool:
            raise SamplingError(f"support must be a bool array of shape {free.shape}; got "
                                f"{s.dtype} {s.shape}")
        off = ~s[free]
        if not off.any():
            return np.eye(D)
        _, sv, Vt = np.linalg.svd(Q[off], full_matrices=True)
        big = sv.max() if sv.size else 0.0
        rank = int(np.sum(sv > NULL_RTOL * max(big, 1.0)))
        return np.ascontiguousarray(Vt[rank:].T)
    B = _as_matrix("basis", basis, free.size)
    if B.shape[1] == 0:
        return np.zeros((D, 0))
    if np.any(np.abs(B[~free]) > tol * np.linalg.norm(B, axis=0).max()):
        raise SamplingError("basis: the face's directions move coordinates that are zero on the slice")
    Bf = B[free]
    Y = Q.T @ Bf
    res = np.linalg.norm(Q @ Y - Bf, axis=0) / np.maximum(np.linalg.norm(Bf, axis=0), 1e-300)
    if res.max() > tol:
        raise SamplingError(f"basis: column {int(res.argmax())} leaves the slice's direction space "
                            f"(relative residual {res.max():.3g} > tol {tol:g})")
    U, sv, _ = np.linalg.svd(Y, full_matrices=False)
    return np.ascontiguousarray(U[:, sv > NULL_RTOL * sv.max()])


def transversal_scale(geom, U, samples) -> float:
    """Standard deviation per transversal direction, from samples of the slice.

    ``sqrt(tr((I - U U^T) C) / (D - k))`` with ``C`` the sample covariance of
    ``samples (s, n_free)`` in hull coordinates: one number, so a handful of
    samples from a short run suffice (the thin directions mix first).

    Raises
    ------
    SamplingError
        Fewer than 2 samples, a wrong shape, or no transversal direction.
    """
    X = check_array("samples", samples, shape=(None, geom.n_free), finite=False, error=SamplingError)
    if X.shape[0] < 2:
        raise SamplingError(f"samples must have shape (>= 2, {geom.n_free}); got {X.shape}")
    U = np.asarray(U, dtype=np.float64)
    k = U.shape[1]
    if k >= geom.D:
        raise SamplingError("transversal_scale: the face spans every direction (k = D)")
    Y = geom.to_hull(X)
    Y = Y - Y.mean(axis=0)
    Yt = Y - (Y @ U) @ U.T
    return float(np.sqrt(np.sum(Yt ** 2) / (X.shape[0] - 1) / (geom.D - k)))


def face_rounding(geom, U, eps: float, extent) -> np.ndarray:
    """Rounding map ``T (D, D)``: face directions scaled by their extent, the rest by ``eps``.

    Parameters
    ----------
    geom : SamplerGeometry
        The slice (only ``D`` is used).
    U : (D, k) float
        Orthonormal face directions (:func:`face_directions`).
    eps : float > 0
        Scale of the transversal directions (their standard deviation, or
        the slice's Chebyshev radius: only ratios matter).
    extent : float > 0, (k,) or (k, k)
        Scale of the face directions, in the same sense as ``eps``: one
        number, one per column of ``U``, or a square root ``S`` of their
        covariance ``C = S S^T`` in the coordinates of ``U``.

    Returns
    -------
    T : (D, D) float64
        ``U S U^T + eps (I - U U^T)`` divided by its largest entry in
        absolute value (the overall scale is irrelevant: the billiard
        walk's trajectory length follows the inscribed radius in the metric
        of ``T``). Directions are ``d = Q T u``, ``u`` isotropic.

    Raises
    ------
    SamplingError
        Bad shapes, non-orthonormal ``U``, non-positive scales.

    Notes
    -----
    A linear map keeps the uniform distribution uniform, so any invertible
    ``T`` gives a valid walk; ``T`` only decides how well its directions fit
    the body. With ``S`` the square root of the face's covariance and
    ``eps`` the transversal standard deviation, the image ``T^{-1}(P_t)``
    has unit spread in every direction, whatever ``delta``.

    Examples
    --------
    >>> import numpy as np
    >>> from types import SimpleNamespace
    >>> T = face_rounding(SimpleNamespace(D=3), np.eye(3)[:, :1], 0.01, 2.0)
    >>> np.diag(T).tolist()
    [1.0, 0.005, 0.005]
    """
    D = int(geom.D)
    U = _as_matrix("U", U, D)
    k = U.shape[1]
    if k and np.abs(U.T @ U - np.eye(k)).max() > 1e-8:
        raise SamplingError("U must have orthonormal columns (use face_directions)")
    eps = check_scalar("eps", eps, lo=0.0, lo_open=True, error=SamplingError)
    S = np.asarray(extent, dtype=np.float64)
    if S.ndim == 0:
        S = float(check_scalar("extent", float(S), lo=0.0, lo_open=True, error=SamplingError)) * np.eye(k)
    elif S.ndim == 1:
        S = np.diag(check_array("extent", S, shape=(k,), lo=0.0, lo_open=True, error=SamplingError))
    else:
        S = check_array("extent", S, shape=(k, k), error=SamplingError)
    if k and np.linalg.matrix_rank(S) < k:
        raise SamplingError("extent: the face's scale matrix is singular")
    T = eps * np.eye(D) + U @ (S - eps * np.eye(k)) @ U.T
    return T / np.abs(T).max()


def face_starts(P, geom, U, chains: int, *, scale=None, rng=None) -> np.ndarray:
    """Start points ``(chains, n)`` spread along the face directions through the centre.

    Chain 0 starts at the Chebyshev centre ``c`` of the slice; chain ``i > 0``
    at ``c + t d`` with ``d = Q U w`` (``w = S g`` for a Gaussian ``g``, ``S``
    the face's scale: ``scale``, default isotropic) and ``t`` uniform in
    ``(-START_REACH t_-, START_REACH t_+)``, ``[-t_-, t_+]`` the chord of the
    slice through ``c`` along ``d``: by convexity every start is inside.
    Each is checked (:meth:`polytope.Polytope.contains`).

    Raises
    ------
    StartPointError
        A start point failed the check (it would be a defect of the chord).
    SamplingError
        Bad arguments.
    """
    rng = np.random.default_rng(rng)
    chains = check_scalar("chains", chains, kind="int", lo=1, error=SamplingError)
    U = _as_matrix("U", U, geom.D)
    k = U.shape[1]
    c = np.asarray(geom.center, dtype=np.float64)
    S = np.eye(k) if scale is None else np.asarray(scale, dtype=np.float64).reshape(k, -1)
    out = np.empty((chains, geom.n_free))
    out[0] = c
    for i in range(1, chains):
        if k == 0:
            out[i] = c
            continue
        d = geom.Q @ (U @ (S @ rng.standard_normal(S.shape[1])))
        d /= np.linalg.norm(d)
        neg, pos = d < -1e-15, d > 1e-15
        t_plus = np.min(c[neg] / -d[neg]) if neg.any() else 0.0
        t_minus = np.min(c[pos] / d[pos]) if pos.any() else 0.0
        out[i] = c + rng.uniform(-START_REACH * t_minus, START_REACH * t_plus) * d
    X = geom.to_full(np.maximum(geom.resync(out)[0], 0.0))
    for i, x in enumerate(X):
        if not P.contains(x):
            eq, mn = P.residuals(x)
            raise StartPointError(f"face_starts: start {i} is outside the polytope "
                                  f"(equality residual {eq:.3g}, min coordinate {mn:.3g})")
    return X
