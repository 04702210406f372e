"""The polytope as the samplers see it: free coordinates and an orthonormal basis.

For ``P = {x in R^n : A x = b, x >= 0}`` with affine hull
``{x0 + basis y}``, the coordinates with ``hull.free == False`` are zero on all
of ``P`` and are dropped.  On the ``n_free`` remaining coordinates a chain
state is ``x (n_free,)``, the inequalities are simply ``x >= 0`` (the slacks
*are* the coordinates) and every move is ``x + t d`` with ``d = W u``,
``W = Q T``, ``Q = basis[free] (n_free, D)`` orthonormal and ``T (D, D)`` an
optional rounding map (``None`` = identity).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from polytope._checks import readonly
from polytope.errors import (
    InfeasiblePolytopeError,
    SamplingError,
    UnboundedPolytopeError,
)

__all__ = ["SamplerGeometry", "build_geometry"]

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
    Q : (n_free, D) float64
        Orthonormal basis of the direction space ``{d : A_red d = 0}``.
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
    """

    n: int
    free: np.ndarray
    Q: np.ndarray
    x0: np.ndarray
    T: np.ndarray | None
    r_cheb: float
    center: np.ndarray
    A_red: object = None
    b_red: np.ndarray | None = None

    @property
    def n_free(self) -> int:
        return int(self.Q.shape[0])

    @property
    def D(self) -> int:
        return int(self.Q.shape[1])

    @cached_property
    def W(self) -> np.ndarray:
        """(n_free, D) C-contiguous direction matrix ``Q T``."""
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

    def with_rounding(self, T) -> "SamplerGeometry":
        """Same polytope with rounding map ``T (D, D)`` (``None`` removes it)."""
        if T is not None:
            T = readonly(np.array(T, dtype=np.float64))
            if T.shape != (self.D, self.D) or not np.all(np.isfinite(T)):
                raise SamplingError(
                    f"rounding matrix must be finite of shape ({self.D}, {self.D}); got {T.shape}"
                )
        return dataclasses.replace(self, T=T)

    def resync(self, x: np.ndarray) -> tuple[np.ndarray, float]:
        """Re-project ``x`` onto the affine hull in float64.

        ``x <- x0 + Q Q^T (x - x0)`` (exact orthogonal projection because the
        columns of ``Q`` are orthonormal and span the hull's directions), then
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
        dx = x - self.x0
        x_new = self.x0 + (dx @ self.Q) @ self.Q.T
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
        return (v @ self.Q) @ self.Q.T

    def to_hull(self, x: np.ndarray) -> np.ndarray:
        """Hull coordinates ``y = Q^T (x - x0)``: ``(..., n_free) -> (..., D)``."""
        return (np.asarray(x) - self.x0) @ self.Q

    def to_full(self, x: np.ndarray) -> np.ndarray:
        """Embed free coordinates into all ``n``: ``(..., n_free) -> (..., n)``."""
        x = np.asarray(x)
        out = np.zeros(x.shape[:-1] + (self.n,), dtype=np.float64)
        out[..., self.free] = x
        return out


def check_bounded(P) -> None:
    """Raise :class:`UnboundedPolytopeError` if ``P`` is unbounded (``P.is_bounded``: one LP)."""
    if not P.is_bounded:
        raise UnboundedPolytopeError(
            f"the polytope (n={P.n}) is unbounded (its recession cone {{d >= 0 : A d = 0}} "
            "is not {0}); a uniform distribution needs a bounded polytope"
        )


def build_geometry(P) -> SamplerGeometry:
    """Sampler geometry of a non-empty, bounded polytope ``P`` of dim >= 1.

    Parameters
    ----------
    P : Polytope
        Needs ``P.hull`` (AffineHull), ``P.n``, ``P.is_bounded``,
        ``P.chebyshev_center``.

    Raises
    ------
    InfeasiblePolytopeError, UnboundedPolytopeError
    """
    hull = P.hull
    if hull.empty:
        raise InfeasiblePolytopeError(f"the polytope (n={P.n}) is empty: nothing to sample")
    check_bounded(P)
    free = np.asarray(hull.free, dtype=bool)
    Q = np.asarray(hull.basis, dtype=np.float64)[free]
    x0 = np.asarray(hull.x0, dtype=np.float64)[free]
    cheb = P.chebyshev_center()
    if cheb.status.name == "UNBOUNDED":
        raise UnboundedPolytopeError(f"Chebyshev centre LP unbounded: the polytope (n={P.n}) is unbounded")
    center = np.asarray(cheb.center, dtype=np.float64)[free]
    r = float(cheb.radius)
    if not np.isfinite(r) or not np.all(np.isfinite(center)):
        raise UnboundedPolytopeError(f"Chebyshev radius {r!r}: the polytope (n={P.n}) looks unbounded")
    return SamplerGeometry(
        n=int(P.n), free=readonly(free.copy()), Q=readonly(Q), x0=readonly(x0), T=None,
        r_cheb=r, center=readonly(center), A_red=hull.A_red,
        b_red=readonly(np.array(hull.b_red, dtype=np.float64)),
    )
