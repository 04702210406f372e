"""The polytope as the samplers see it: free coordinates, with or without a basis.

For ``P = {x in R^n : A x = b, x >= 0}`` with affine hull
``{x0 + basis y}``, the coordinates with ``hull.free == False`` are zero on all
of ``P`` and are dropped.  On the ``n_free`` remaining coordinates a chain
state is ``x (n_free,)``, the inequalities are simply ``x >= 0`` (the slacks
*are* the coordinates) and every move is ``x + t d`` with ``d = W u``,
``W = Q T``, ``Q = basis[free] (n_free, D)`` orthonormal and ``T (D, D)`` an
optional rounding map (``None`` = identity).

Large polytopes have no dense basis (``hull.basis is None``: ``n_free x D``
doubles would not fit).  Their geometry lives in x-space only (``Q = None``):
the directions of the hull are ``{d : M d = 0}`` with ``M = A_red``, and the
orthogonal projector ``P = I - M^T (M M^T)^{-1} M`` is applied through the
sparse factorisation of ``M M^T`` (:attr:`SamplerGeometry.projector`, the
hull's own ``hull.factor`` when it has one).  Re-syncs and projections then
cost a sparse solve; hull coordinates, ``W`` and rounding maps do not exist,
and the samplers that need them (CHR, HAR, the ball walk, rounding) refuse
such a geometry; the billiard walk runs on it.
"""

from __future__ import annotations

import dataclasses
import weakref
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from polytope.validation import check_array, readonly
from polytope.memory import check_fits
from polytope.errors import (
    InfeasiblePolytopeError,
    SamplingError,
    UnboundedPolytopeError,
)

__all__ = ["SamplerGeometry", "build_geometry", "dense_basis", "solve_many", "NO_BASIS_HINT"]

#: what to use on a geometry without a basis (appended to the refusals)
NO_BASIS_HINT = "use method='billiard' (its dense and sparse routes work from the sparse factor)"

#: re-sync clips coordinates in [-CLIP_TOL * scale, 0) to 0: they are round-off
#: of points on (or within rounding error of) a facet.
CLIP_TOL = 1e-12


@dataclass(frozen=True, eq=False)
class SamplerGeometry:
    """A bounded polytope in the free coordinates of its affine hull.

    Attributes
    ----------
    n : int
        Number of coordinates of the original polytope.
    free : (n,) bool
        Coordinates not fixed to zero on the polytope.
    Q : (n_free, D) float64 or None
        Orthonormal basis of the direction space ``{d : A_red d = 0}``;
        ``None`` for an x-space geometry (no dense basis: ``dim``,
        ``A_red``, ``b_red`` are then required).
    x0 : (n_free,) float64
        A point of the relative interior (the affine hull's reference point).
    T : (D, D) float64 or None
        Rounding map: directions are ``W = Q T`` (``None``: ``W = Q``).
    r_cheb : float
        Chebyshev radius within the hull (same units as x).
    center : (n_free,) float64
        Chebyshev centre within the hull.
    A_red : sparse (rank, n_free) or None
        Independent equality rows on the free columns (the billiard walk's
        sparse route applies its projector from them).
    b_red : (rank,) float64 or None
    dim : int or None
        Dimension ``D`` when there is no basis (ignored when ``Q`` is given).
    factor : SparseProjector or None
        A factorisation of ``(A_red, b_red)`` already made (the hull's
        ``hull.factor``); None: made on first use by :attr:`projector`.
    metric : (n_free,) float64 or None
        Diagonal rounding of a geometry without a basis: the walk runs in
        ``y = x / metric`` (:attr:`scaled`), the polytope ``{A_red S y =
        b_red, y >= 0}`` with ``S = diag(metric)``.  With ``metric`` the
        analytic centre ``x_c`` this is the Dikin rounding without a basis:
        the metric ``|S^-1 dx|`` on the hull is the Dikin ellipsoid's
        (:func:`polytope.sampling.rounding.dikin_metric`).
    """

    n: int
    free: np.ndarray
    Q: np.ndarray | None
    x0: np.ndarray
    T: np.ndarray | None
    r_cheb: float
    center: np.ndarray
    A_red: object = None
    b_red: np.ndarray | None = None
    dim: int | None = None
    factor: object = dataclasses.field(default=None, repr=False)
    metric: np.ndarray | None = dataclasses.field(default=None, repr=False)

    def __post_init__(self):
        if self.metric is not None and self.Q is not None:
            raise SamplingError("SamplerGeometry: a diagonal metric is for a geometry without a basis "
                                "(with a basis use a rounding map T)")
        if self.Q is None:
            if self.dim is None or self.A_red is None or self.b_red is None:
                raise SamplingError("SamplerGeometry without a basis (Q = None) needs dim, A_red and b_red")
            if self.T is not None:
                raise SamplingError("SamplerGeometry: a rounding map T needs a basis Q; "
                                    f"this geometry has none ({NO_BASIS_HINT})")

    def __reduce__(self):
        # pickled for worker processes: the fields only (cached products are
        # rebuilt), the sparse factor included so that no worker factorises
        # again, and an identity token so that a worker receiving the same
        # geometry again reuses the object (and the kernels' caches on it)
        fields = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        fields["factor"] = self.__dict__.get("projector", self.factor)
        return _restore_geometry, (self.token, fields)

    @cached_property
    def token(self) -> str:
        """Identity of this geometry across processes (a new one per object)."""
        import uuid

        return uuid.uuid4().hex

    @property
    def has_basis(self) -> bool:
        """Whether the geometry has the orthonormal basis ``Q`` (else: x-space only)."""
        return self.Q is not None

    @property
    def n_free(self) -> int:
        return int(self.Q.shape[0]) if self.Q is not None else int(self.x0.shape[0])

    @property
    def D(self) -> int:
        return int(self.Q.shape[1]) if self.Q is not None else int(self.dim)

    def require_basis(self, what: str) -> None:
        """Raise :class:`SamplingError` naming ``what`` if there is no basis."""
        if self.Q is None:
            raise SamplingError(
                f"{what} needs an orthonormal basis of the affine hull, and this polytope has none "
                f"(n_free = {self.n_free}, dim = {self.D}: its hull is sparse, hull.basis is None); "
                f"{NO_BASIS_HINT}")

    @cached_property
    def projector(self):
        """The :class:`SparseProjector` of ``(A_red, b_red)``: ``factor``, or made once here."""
        if self.factor is not None:
            return self.factor
        if self.A_red is None or self.b_red is None:
            raise SamplingError("SamplerGeometry.projector: needs A_red and b_red")
        from polytope.sparse_factor import SparseProjector

        return SparseProjector(self.A_red, self.b_red)

    @cached_property
    def W(self) -> np.ndarray:
        """(n_free, D) C-contiguous direction matrix ``Q T``."""
        self.require_basis("the direction matrix W = Q T (CHR, HAR, the ball walk, rounding)")
        W = self.Q if self.T is None else self.Q @ self.T
        W = np.ascontiguousarray(W)
        W.setflags(write=False)
        return W

    @cached_property
    def WT(self) -> np.ndarray:
        """(D, n_free) C-contiguous: row ``j`` is direction ``j`` (contiguous for CHR)."""
        WT = np.ascontiguousarray(self.W.T)
        WT.setflags(write=False)
        return WT

    @cached_property
    def IWT(self) -> np.ndarray:
        """(D, n_free) reciprocals ``1 / WT`` (NaN where ``WT == 0``) for CHR chords."""
        with np.errstate(divide="ignore"):
            IWT = np.where(self.WT != 0.0, 1.0 / np.where(self.WT != 0.0, self.WT, 1.0), np.nan)
        IWT = np.ascontiguousarray(IWT)
        IWT.setflags(write=False)
        return IWT

    @cached_property
    def scale(self) -> float:
        """Typical coordinate size (for relative tolerances)."""
        return float(max(1e-300, np.max(np.abs(self.x0)) if self.n_free else 1.0))

    def with_metric(self, s) -> "SamplerGeometry":
        """Same polytope, walked in ``y = x / s`` (``s (n_free,) > 0``; None removes it)."""
        if s is not None:
            s = check_array("diagonal metric", s, shape=(self.n_free,), frozen=True, error=SamplingError)
            if not np.all(np.isfinite(s) & (s > 0)):
                raise SamplingError("diagonal metric: every entry must be positive and finite")
        return dataclasses.replace(self, metric=s)

    @cached_property
    def scaled(self) -> "SamplerGeometry":
        """The geometry of ``y = x / metric``: ``{A_red S y = b_red, y >= 0}``, no basis.

        Its centre is ``center / metric`` and its radius 1 when ``metric`` is the
        centre itself (the Dikin ellipsoid at ``x_c`` becomes the unit ball at
        ``y = 1``, inside ``y >= 0``); otherwise ``min(center / metric)``, a
        lower bound of the inscribed radius (``|P e_i| <= 1``).
        """
        if self.metric is None:
            return self
        import scipy.sparse as sp

        from polytope.sparse_factor import conditioned_rows

        s = np.asarray(self.metric)
        c = np.asarray(self.center) / s
        # the same hull in rows that stay well conditioned in the metric (a thin slab's
        # reduced-cost row would otherwise make A S^2 A^T singular to working precision)
        A, b, _ = conditioned_rows(self.A_red, self.b_red, s)
        return SamplerGeometry(
            n=self.n, free=self.free, Q=None, x0=readonly(np.asarray(self.x0) / s), T=None,
            r_cheb=float(np.min(c)), center=readonly(c),
            A_red=sp.csr_array(A @ sp.diags_array(s)), b_red=readonly(b), dim=self.dim)

    def with_rounding(self, T) -> "SamplerGeometry":
        """Same polytope with rounding map ``T (D, D)`` (``None`` removes it)."""
        if T is not None:
            self.require_basis("a rounding map")
            T = check_array("rounding matrix", T, shape=(self.D, self.D), frozen=True, error=SamplingError)
        return dataclasses.replace(self, T=T)

    def resync(self, x: np.ndarray) -> tuple[np.ndarray, float]:
        """Re-project ``x`` onto the affine hull in float64.

        ``x <- x0 + Q Q^T (x - x0)`` (exact orthogonal projection because the
        columns of ``Q`` are orthonormal and span the hull's directions), or
        without a basis ``x <- x - M^T (M M^T)^{-1} (M x - b)`` (the same
        projection, one sparse solve per row), then
        coordinates within ``CLIP_TOL * scale`` below zero are set to zero.
        Incremental updates ``x += t d`` drift off the hull by ~1e-16 |x| per
        step (a random walk), so a re-sync every ~1e5 steps keeps the
        equality residual at round-off level.

        Parameters
        ----------
        x : (n_free,) or (k, n_free) float64

        Returns
        -------
        x_new : same shape as ``x`` (a new array)
        correction : float
            ``max |x_new - x|`` (before clipping).
        """
        x = np.asarray(x, dtype=np.float64)
        if self.Q is not None:
            x_new = self.x0 + ((x - self.x0) @ self.Q) @ self.Q.T
        else:
            x_new = x - self._normal_component(x, self.b_red)
        corr = float(np.max(np.abs(x_new - x))) if x.size else 0.0
        # -0.0 -> +0.0: the CHR chord code reads signs of x * (1 / q)
        x_new[x_new == 0.0] = 0.0
        neg = x_new < 0.0
        if np.any(neg):
            small = neg & (x_new >= -CLIP_TOL * self.scale)
            x_new[small] = 0.0
        return x_new, corr

    def project_direction(self, v: np.ndarray) -> np.ndarray:
        """Orthogonal projection of ``v (n_free,)`` onto the direction space."""
        v = np.asarray(v, dtype=np.float64)
        if self.Q is None:
            return v - self._normal_component(v, None)
        return (v @ self.Q) @ self.Q.T

    def _normal_component(self, x: np.ndarray, b) -> np.ndarray:
        """``M^T (M M^T)^{-1} (M x - b)`` (``b`` None: 0) for ``x (n_free,)`` or ``(k, n_free)``."""
        M = self.A_red
        R = M @ np.atleast_2d(x).T                      # (m, k)
        if b is not None:
            R = R - np.asarray(b, dtype=np.float64)[:, None]
        C = (M.T @ solve_many(self.projector, R)).T     # (k, n_free)
        return C.reshape(x.shape)

    def to_hull(self, x: np.ndarray) -> np.ndarray:
        """Hull coordinates ``y = Q^T (x - x0)``: ``(..., n_free) -> (..., D)``."""
        self.require_basis("hull coordinates y = Q^T (x - x0) (rounding='pilot', to_hull)")
        return (np.asarray(x) - self.x0) @ self.Q

    def to_full(self, x: np.ndarray) -> np.ndarray:
        """Embed free coordinates into all ``n``: ``(..., n_free) -> (..., n)``."""
        x = np.asarray(x)
        out = np.zeros(x.shape[:-1] + (self.n,), dtype=np.float64)
        out[..., self.free] = x
        return out


def _restore_geometry(token: str, fields: dict) -> SamplerGeometry:
    """Unpickle a geometry: the object already received by this process if it is alive."""
    g = _RECEIVED.get(token)
    if g is None:
        g = SamplerGeometry(**fields)
        g.__dict__["token"] = token
        _RECEIVED[token] = g
    # a worker drops its arguments after each call: hold the last geometry
    # received (and so the products cached on it) until the next one arrives
    _HELD[:] = [g]
    return g


#: geometries received from other processes, by token (alive while used)
_RECEIVED: "weakref.WeakValueDictionary[str, SamplerGeometry]" = weakref.WeakValueDictionary()
#: the last geometry received by this process (a worker's strong reference)
_HELD: list = []


def solve_many(factor, R: np.ndarray) -> np.ndarray:
    """``(M M^T)^{-1} R`` for ``R (m, k)`` with a :class:`SparseProjector` ``factor``.

    One call of :meth:`SparseProjector.solve_many` (blocks of right-hand sides).
    """
    R = np.asarray(R, dtype=np.float64)
    return np.asarray(factor.solve_many(R), dtype=np.float64).reshape(R.shape)


def check_bounded(P) -> None:
    """Raise :class:`UnboundedPolytopeError` if ``P`` is unbounded (``P.is_bounded``: one LP)."""
    if not P.is_bounded:
        raise UnboundedPolytopeError(
            f"the polytope (n={P.n}) is unbounded (its recession cone {{d >= 0 : A d = 0}} "
            "is not {0}); a uniform distribution needs a bounded polytope"
        )


def dense_basis_bytes(hull) -> float:
    """Bytes of :func:`dense_basis` of ``hull``: the QR's ``n_free x rank`` array and the basis."""
    return 8.0 * hull.n_free * (hull.rank + hull.dim) + 8.0 * hull.n * hull.dim


def check_dense_basis_fits(hull, why: str) -> None:
    """MemoryLimitError (naming ``why``) if :func:`dense_basis` of ``hull`` would not fit."""
    check_fits(f"{why}: a dense orthonormal basis of the affine hull (n_free = {hull.n_free}, "
               f"dim = {hull.dim})", dense_basis_bytes(hull), hint=NO_BASIS_HINT)


def dense_basis(hull) -> np.ndarray:
    """``(n, D)`` orthonormal basis of the directions of a hull that has none (the sparse route).

    A pivoted QR of ``A_red^T`` (LAPACK dgeqp3, as the dense hull route),
    computed on demand for the samplers that move along a basis (CHR, HAR,
    the ball walk) and for rounding maps; memory is checked first.

    Raises
    ------
    MemoryLimitError
        If the dense arrays would not fit (:func:`polytope.memory.check_fits`).
    SamplingError
        If the QR finds another rank than the hull's (the hull's rows are
        independent by construction: this would be a numerical failure).
    """
    from polytope.hull import pivoted_qr_null_space

    check_dense_basis_fits(hull, "this sampler")
    free = np.asarray(hull.free, dtype=bool)
    if hull.rank == 0:
        N = np.eye(hull.n_free)
    else:
        rank, _, _, N, _ = pivoted_qr_null_space(hull.A_red.toarray().T)
        if rank != hull.rank:
            raise SamplingError(f"the dense QR of the hull's {hull.rank} independent rows found rank {rank}")
    basis = np.zeros((hull.n, N.shape[1]))
    basis[free] = N
    return readonly(basis)


def build_geometry(P, *, need_basis: bool = False) -> SamplerGeometry:
    """Sampler geometry of a non-empty, bounded polytope ``P`` of dim >= 1.

    With ``hull.basis`` the geometry has the orthonormal basis ``Q``; a hull
    without one (``hull.basis is None``, a large polytope) gives an x-space
    geometry (``Q = None``) that reuses the hull's sparse factor
    ``hull.factor`` when there is one, unless ``need_basis``: then the basis
    is computed (:func:`dense_basis`, memory checked first).

    Parameters
    ----------
    P : Polytope
        Needs ``P.hull`` (AffineHull), ``P.n``, ``P.is_bounded``,
        ``P.chebyshev_center``.
    need_basis : bool
        The sampler moves along a basis or uses a rounding map.

    Raises
    ------
    InfeasiblePolytopeError, UnboundedPolytopeError, MemoryLimitError
    """
    hull = P.hull
    if hull.empty:
        raise InfeasiblePolytopeError(f"the polytope (n={P.n}) is empty: nothing to sample")
    check_bounded(P)
    free = np.asarray(hull.free, dtype=bool)
    basis = getattr(hull, "basis", None)
    if basis is None and need_basis:
        basis = dense_basis(hull)
    Q = None if basis is None else readonly(np.asarray(basis, dtype=np.float64)[free])
    x0 = np.asarray(hull.x0, dtype=np.float64)[free]
    cheb = P.chebyshev_center()
    if cheb.status.name == "UNBOUNDED":
        raise UnboundedPolytopeError(f"Chebyshev centre LP unbounded: the polytope (n={P.n}) is unbounded")
    center = np.asarray(cheb.center, dtype=np.float64)[free]
    r = float(cheb.radius)
    if not np.isfinite(r) or not np.all(np.isfinite(center)):
        raise UnboundedPolytopeError(f"Chebyshev radius {r!r}: the polytope (n={P.n}) looks unbounded")
    return SamplerGeometry(
        n=int(P.n), free=readonly(free.copy()), Q=Q, x0=readonly(x0), T=None,
        r_cheb=r, center=readonly(center), A_red=hull.A_red,
        b_red=readonly(np.array(hull.b_red, dtype=np.float64)), dim=int(hull.dim),
        factor=getattr(hull, "factor", None),
    )
