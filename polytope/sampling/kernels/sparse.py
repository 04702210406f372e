"""Sparse projector of the billiard walk's sparse route (large polytopes).

The orthogonal projector onto the directions of the affine hull
``{x : M x = b}`` of the free coordinates is

    P = I - M^T (M M^T)^{-1} M ,

with ``M = A_red`` sparse and of full row rank.  A dense ``n x n`` ``P``
takes ``8 n^2`` bytes; here ``M M^T`` is factorised once (SuperLU through
:func:`scipy.sparse.linalg.splu`, with a symmetric fill-reducing ordering and
no pivoting since ``M M^T`` is SPD), and

* a random direction costs one sparse solve: ``d = P g / |P g|``
  (:func:`project_sparse`),
* a facet normal costs one sparse solve: ``P e_i = e_i - M^T w``,
  ``w = (M M^T)^{-1} M e_i`` (:func:`normal_sparse`; ``M e_i`` has a handful
  of non-zeros),
* a re-synchronisation ``x <- x - M^T (M M^T)^{-1} (M x - b)`` one more
  (:func:`resync_sparse`).

The billiard trajectories of both routes are run by one compiled loop,
:func:`polytope.sampling.kernels.billiard.billiard_trajectories`, which
calls these helpers on the sparse route.  It consumes the random stream
exactly as the dense route does with ``direction="projector"``: the two
routes give the same chain for the same seed, to round-off.

SuperLU runs on the SPD matrix with ``SymmetricMode``, which gives a
symmetric-structure factor of the fill a sparse Cholesky factor (CHOLMOD)
would have.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numba import njit

from polytope.errors import SamplingError

__all__ = ["SparseProjector", "lu_solve", "project_sparse", "normal_sparse", "resync_sparse",
           "DENSE_MAX_N", "DENSE_MAX_BYTES"]

#: Memory allowed for the dense projector of the billiard kernel (bytes).
DENSE_MAX_BYTES = 2.0e9
#: Largest number of free coordinates for which ``route="auto"`` stores the
#: dense ``n x n`` projector (``8 n^2 <= DENSE_MAX_BYTES``).  The limit is
#: memory, not speed: a sparse-route bounce costs a sparse solve, far more
#: than the O(n) dense one, and the factor's fill grows faster than n.
DENSE_MAX_N = int((DENSE_MAX_BYTES / 8.0) ** 0.5)


class SparseProjector:
    """Factorised projector ``P = I - M^T (M M^T)^{-1} M`` of a sparse ``M``.

    Parameters
    ----------
    M : (m, n) sparse or dense array, float64
        Equality constraints on the free coordinates, of full row rank
        (``AffineHull.A_red``).
    b : (m,) float64
        Right-hand side (``AffineHull.b_red``), used by :meth:`resync`.

    Raises
    ------
    SamplingError
        If ``M`` or ``b`` is malformed, or ``M M^T`` is singular (``M`` not
        of full row rank).

    Notes
    -----
    ``cond(M M^T) = cond(M)^2``: the normal equations lose twice the digits
    that the conditioning of ``M`` costs, so the residual of the
    factorisation is checked at construction (``self.solve_residual``).
    """

    def __init__(self, M, b):
        try:
            Mc = sp.csc_array(M, dtype=np.float64)
        except (TypeError, ValueError) as e:
            raise SamplingError(f"M: cannot convert to a sparse float64 matrix ({type(M).__name__})") from e
        m, n = Mc.shape
        b = np.asarray(b, dtype=np.float64)
        if b.shape != (m,):
            raise SamplingError(f"b: expected shape ({m},), got {b.shape}")
        if not (np.all(np.isfinite(Mc.data)) and np.all(np.isfinite(b))):
            raise SamplingError("M, b: non-finite entries")
        if m == 0:
            raise SamplingError("M: has no rows; use the dense route (P = I)")
        Mc.sum_duplicates()
        Mc.sort_indices()
        self.m, self.n = m, n
        MMT = (Mc @ Mc.T).tocsc()
        try:
            lu = spla.splu(MMT, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                           options={"SymmetricMode": True})
        except RuntimeError as e:
            raise SamplingError(f"M: M M^T is singular, M (shape {Mc.shape}) is not of full row rank") from e
        L = sp.csc_array(lu.L)
        U = sp.csc_array(lu.U)
        L.sort_indices()
        U.sort_indices()
        self.Mp = Mc.indptr.astype(np.int64)
        self.Mi = Mc.indices.astype(np.int64)
        self.Mx = Mc.data.copy()
        self.b = b.copy()
        self.Lp, self.Li, self.Lx = L.indptr.astype(np.int64), L.indices.astype(np.int64), L.data.copy()
        self.Up, self.Ui, self.Ux = U.indptr.astype(np.int64), U.indices.astype(np.int64), U.data.copy()
        self.perm_r = lu.perm_r.astype(np.int64)
        self.perm_c = lu.perm_c.astype(np.int64)
        for a in (self.Mp, self.Mi, self.Mx, self.b, self.Lp, self.Li, self.Lx,
                  self.Up, self.Ui, self.Ux, self.perm_r, self.perm_c):
            a.setflags(write=False)
        self.nnz_factor = int(L.nnz + U.nnz)
        # check the factorisation on a random right-hand side (fixed seed:
        # a diagnostic, not a sample)
        r = np.random.default_rng(0).standard_normal(m)
        y = self.solve(r)
        self.solve_residual = float(np.linalg.norm(MMT @ y - r) / max(np.linalg.norm(r), 1e-300))
        if not self.solve_residual < 1e-8:
            raise SamplingError(
                f"M: M M^T is numerically singular (relative solve residual "
                f"{self.solve_residual:.2e}); M is not of full row rank")

    def _args(self):
        return (self.Lp, self.Li, self.Lx, self.Up, self.Ui, self.Ux, self.perm_r, self.perm_c)

    def solve(self, r):
        """``(M M^T)^{-1} r`` for ``r (m,)``."""
        r = np.ascontiguousarray(r, dtype=np.float64)
        y = np.empty(self.m)
        lu_solve(*self._args(), r, np.empty(self.m), y)
        return y

    def project(self, v):
        """``P v`` for ``v (n,)``: the component of ``v`` along the hull."""
        v = np.ascontiguousarray(v, dtype=np.float64)
        if v.shape != (self.n,):
            raise SamplingError(f"v: expected shape ({self.n},), got {v.shape}")
        out = np.empty(self.n)
        project_sparse(self.Mp, self.Mi, self.Mx, *self._args(), v, out,
                        np.empty(self.m), np.empty(self.m), np.empty(self.m))
        return out

    def column(self, i):
        """``P e_i (n,)``: the (unnormalised) normal of facet ``x_i = 0`` within the hull."""
        e = np.zeros(self.n)
        e[int(i)] = 1.0
        return self.project(e)

    def resync(self, x):
        """Nearest point of ``{M x = b}`` to ``x``; returns ``(x_new, max correction)``."""
        x = np.asarray(x, dtype=np.float64)
        M = sp.csc_array((self.Mx, self.Mi, self.Mp), shape=(self.m, self.n))
        c = M.T @ self.solve(M @ x - self.b)
        return x - c, float(np.max(np.abs(c), initial=0.0))

    @property
    def arrays(self) -> tuple:
        """``(Mp, Mi, Mx, b, Lp, Li, Lx, Up, Ui, Ux, perm_r, perm_c)``: what the
        compiled helpers of this module take (``M`` in CSC, the LU factors)."""
        return (self.Mp, self.Mi, self.Mx, self.b) + self._args()


@njit(cache=True)
def lu_solve(Lp, Li, Lx, Up, Ui, Ux, perm_r, perm_c, r, work, y):
    """Solve ``A y = r`` from SuperLU factors ``Pr A Pc = L U`` (CSC arrays).

    ``A = Pr^T L U Pc^T`` (scipy's convention): ``w[perm_r[k]] = r[k]``,
    ``w <- U^{-1} L^{-1} w``, ``y[k] = w[perm_c[k]]``.
    """
    m = r.shape[0]
    for k in range(m):
        work[perm_r[k]] = r[k]
    # forward: L unit lower (diagonal stored or not)
    for j in range(m):
        wj = work[j]
        if wj != 0.0:
            for p in range(Lp[j], Lp[j + 1]):
                i = Li[p]
                if i > j:
                    work[i] -= Lx[p] * wj
    # backward: U upper with stored diagonal
    for j in range(m - 1, -1, -1):
        diag = 0.0
        for p in range(Up[j], Up[j + 1]):
            if Ui[p] == j:
                diag = Ux[p]
        wj = work[j] / diag
        work[j] = wj
        if wj != 0.0:
            for p in range(Up[j], Up[j + 1]):
                i = Ui[p]
                if i < j:
                    work[i] -= Ux[p] * wj
    for k in range(m):
        y[k] = work[perm_c[k]]


@njit(cache=True)
def project_sparse(Mp, Mi, Mx, Lp, Li, Lx, Up, Ui, Ux, perm_r, perm_c,
                    v, out, r, work, w):
    """out = v - M^T (M M^T)^{-1} M v (M in CSC, columns = coordinates)."""
    n = v.shape[0]
    r[:] = 0.0
    for j in range(n):
        vj = v[j]
        if vj != 0.0:
            for p in range(Mp[j], Mp[j + 1]):
                r[Mi[p]] += Mx[p] * vj
    lu_solve(Lp, Li, Lx, Up, Ui, Ux, perm_r, perm_c, r, work, w)
    for j in range(n):
        s = v[j]
        for p in range(Mp[j], Mp[j + 1]):
            s -= Mx[p] * w[Mi[p]]
        out[j] = s


@njit(cache=True)
def normal_sparse(i, Mp, Mi, Mx, Lp, Li, Lx, Up, Ui, Ux, perm_r, perm_c, r, work, w, out):
    """out = P e_i = e_i - M^T w, w = (M M^T)^{-1} M e_i: the normal of facet ``x_i = 0``.

    ``out[i] = P_ii``.  ``r``, ``work``, ``w`` are (m,) scratch arrays.
    """
    r[:] = 0.0
    for p in range(Mp[i], Mp[i + 1]):
        r[Mi[p]] = Mx[p]
    lu_solve(Lp, Li, Lx, Up, Ui, Ux, perm_r, perm_c, r, work, w)
    for j in range(out.shape[0]):
        pj = 1.0 if j == i else 0.0
        for p in range(Mp[j], Mp[j + 1]):
            pj -= Mx[p] * w[Mi[p]]
        out[j] = pj


@njit(cache=True)
def resync_sparse(x, Mp, Mi, Mx, bvec, Lp, Li, Lx, Up, Ui, Ux, perm_r, perm_c, r, work, w):
    """x <- x - M^T (M M^T)^{-1} (M x - b) in place (no clipping); returns max |correction|."""
    n = x.shape[0]
    r[:] = 0.0
    for j in range(n):
        xj = x[j]
        for p in range(Mp[j], Mp[j + 1]):
            r[Mi[p]] += Mx[p] * xj
    for q in range(bvec.shape[0]):
        r[q] -= bvec[q]
    lu_solve(Lp, Li, Lx, Up, Ui, Ux, perm_r, perm_c, r, work, w)
    corr = 0.0
    for j in range(n):
        s = 0.0
        for p in range(Mp[j], Mp[j + 1]):
            s += Mx[p] * w[Mi[p]]
        if abs(s) > corr:
            corr = abs(s)
        x[j] = x[j] - s
    return corr
