"""Sparse projector route for large polytopes (N = 4096, n ~ 12 000).

The orthogonal projector onto the directions of the affine hull
``{x : M x = b}`` of the free coordinates is

    P = I - M^T (M M^T)^{-1} M ,

with ``M = A_red`` sparse and of full row rank.  A dense ``n x n`` ``P``
would take ``8 n^2`` bytes (1.2 GB at n = 12 000); here ``M M^T`` is
factorised once (SuperLU through :func:`scipy.sparse.linalg.splu`, with a
symmetric fill-reducing ordering and no pivoting since ``M M^T`` is SPD), and

* a random direction costs one sparse solve: ``d = P g / |P g|``,
* a facet normal costs one sparse solve: ``P e_i = e_i - M^T w``,
  ``w = (M M^T)^{-1} M e_i`` (``M e_i`` has a handful of non-zeros),
* a re-synchronisation ``x <- x - M^T (M M^T)^{-1} (M x - b)`` one more.

The billiard trajectories of this route are run by the numba core
:func:`billiard_sparse`, which consumes the random stream exactly as the dense
core does with ``projector_dirs=True``: the two routes give the same chain for
the same seed, to round-off (tested in ``tests/test_sparse_route.py``).

scikit-sparse (CHOLMOD) is not used: it does not install here; SuperLU on the
SPD matrix with ``SymmetricMode`` gives a symmetric-structure factor of the
same fill.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numba import njit

from polytope.errors import SamplingError

__all__ = ["SparseProjector", "billiard_sparse", "lu_solve", "DENSE_MAX_N", "DENSE_MAX_BYTES"]

#: Memory allowed for the dense projector of the billiard kernel (bytes).
DENSE_MAX_BYTES = 2.0e9
#: Largest number of free coordinates for which ``route="auto"`` stores the
#: dense ``n x n`` projector (8 n^2 <= DENSE_MAX_BYTES: n <= 15 811, which
#: covers N = 4096 force spaces, n ~ 10 000 to 12 300).  The limit is memory,
#: not speed: measured at N = 1024, z = 5 (n = 2558, m = 2047, nnz(L + U) =
#: 1.6e5), a sparse-route bounce costs ~225 us against ~10-20 us dense, and
#: the factor's fill grows faster than n.
DENSE_MAX_N = int((DENSE_MAX_BYTES / 8.0) ** 0.5)
_TWO_PI = 2.0 * math.pi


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
    ``cond(M M^T) = cond(M)^2``; for force-balance matrices ``cond(M)`` is
    1e2 to 1e3, so the normal equations lose at most ~6 digits; the residual
    of the factorisation is checked at construction (``self.solve_residual``).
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
        _project_sparse(self.Mp, self.Mi, self.Mx, *self._args(), v, out,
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
        res = sp.csc_array((self.Mx, self.Mi, self.Mp), shape=(self.m, self.n)) @ x - self.b
        w = self.solve(res)
        c = sp.csc_array((self.Mx, self.Mi, self.Mp), shape=(self.m, self.n)).T @ w
        return x - c, float(np.max(np.abs(c), initial=0.0))

    def run_billiard(self, x, ell, cap, resync_every, z, thin, out, stats, c, gtrace):
        """Run billiard trajectories in place on ``x`` (see :func:`billiard_sparse`)."""
        return billiard_sparse(x, self.Mp, self.Mi, self.Mx, self.b, *self._args(),
                               ell, cap, resync_every, z, thin, out, stats, c, gtrace)


@njit(cache=True)
def _first_hit(x, d):
    # duplicate of the dense kernel's helper: keeps this module free of the
    # kernels package (which imports it)
    tmin = np.inf
    imin = -1
    for j in range(x.shape[0]):
        dj = d[j]
        if dj < 0.0:
            t = -x[j] / dj
            if t < tmin:
                tmin = t
                imin = j
    if tmin < 0.0:
        tmin = 0.0
    return tmin, imin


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
def _project_sparse(Mp, Mi, Mx, Lp, Li, Lx, Up, Ui, Ux, perm_r, perm_c,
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
def billiard_sparse(x, Mp, Mi, Mx, bvec, Lp, Li, Lx, Up, Ui, Ux, perm_r, perm_c,
                    ell, cap, resync_every, z, thin, out, stats, c, gtrace):
    """Billiard trajectories with ``P = I - M^T (M M^T)^{-1} M`` applied by
    sparse solves (no dense ``n x n`` or ``n x D`` array).

    Same random-stream layout and counters as :func:`billiard_dense` with
    ``projector_dirs=True`` (``z`` rows of length ``n + 2``), so both routes
    follow the same chain up to round-off.
    """
    n = x.shape[0]
    m = bvec.shape[0]
    k_traj = z.shape[0]
    d = np.empty(n)
    xstart = np.empty(n)
    r = np.empty(m)
    work = np.empty(m)
    w = np.empty(m)
    window = _TWO_PI / resync_every if resync_every > 0 else -1.0
    k_out = 0
    for it in range(k_traj):
        zr = z[it]
        _project_sparse(Mp, Mi, Mx, Lp, Li, Lx, Up, Ui, Ux, perm_r, perm_c,
                        zr[:n], d, r, work, w)
        nrm = 0.0
        for j in range(n):
            nrm += d[j] * d[j]
        inv = 1.0 / math.sqrt(nrm)
        for j in range(n):
            d[j] *= inv
        a = zr[n]
        b = zr[n + 1]
        length = ell * 0.5 * (a * a + b * b)
        for j in range(n):
            xstart[j] = x[j]
        tmin, imin = _first_hit(x, d)
        nb = 0
        while True:
            if length <= tmin:
                for j in range(n):
                    xj = x[j] + length * d[j]
                    if xj < 0.0:
                        stats[3] += 1.0
                        if -xj > stats[4]:
                            stats[4] = -xj
                        xj = 0.0
                    x[j] = xj
                break
            if nb >= cap:
                for j in range(n):
                    x[j] = xstart[j]
                stats[2] += 1.0
                break
            # facet normal P e_i = e_i - M^T w, w = (M M^T)^{-1} M e_i
            i = imin
            r[:] = 0.0
            for p in range(Mp[i], Mp[i + 1]):
                r[Mi[p]] = Mx[p]
            lu_solve(Lp, Li, Lx, Up, Ui, Ux, perm_r, perm_c, r, work, w)
            pii = 1.0
            for p in range(Mp[i], Mp[i + 1]):
                pii -= Mx[p] * w[Mi[p]]
            coef = 2.0 * d[i] / pii
            t = tmin
            length -= t
            tmin = np.inf
            imin = -1
            for j in range(n):
                pj = 1.0 if j == i else 0.0
                for p in range(Mp[j], Mp[j + 1]):
                    pj -= Mx[p] * w[Mi[p]]
                xj = x[j] + t * d[j]
                dj = d[j] - coef * pj
                if j == i:
                    xj = 0.0
                elif xj < 0.0:
                    stats[3] += 1.0
                    if -xj > stats[4]:
                        stats[4] = -xj
                    xj = 0.0
                x[j] = xj
                d[j] = dj
                if dj < 0.0:
                    tj = -xj / dj
                    if tj < tmin:
                        tmin = tj
                        imin = j
            nb += 1
        stats[0] += 1.0
        stats[1] += nb
        if window > 0.0:
            ang = math.atan2(b, a) + math.pi
            if ang < window:
                # x <- x - M^T (M M^T)^{-1} (M x - b)
                r[:] = 0.0
                for j in range(n):
                    xj = x[j]
                    for p in range(Mp[j], Mp[j + 1]):
                        r[Mi[p]] += Mx[p] * xj
                for q in range(m):
                    r[q] -= bvec[q]
                lu_solve(Lp, Li, Lx, Up, Ui, Ux, perm_r, perm_c, r, work, w)
                corr = 0.0
                for j in range(n):
                    s = 0.0
                    for p in range(Mp[j], Mp[j + 1]):
                        s += Mx[p] * w[Mi[p]]
                    if abs(s) > corr:
                        corr = abs(s)
                    xj = x[j] - s
                    if xj < 0.0:
                        stats[3] += 1.0
                        if -xj > stats[4]:
                            stats[4] = -xj
                        xj = 0.0
                    x[j] = xj
                stats[5] += 1.0
                if corr > stats[6]:
                    stats[6] = corr
        if gtrace.shape[0] > 0:
            g = 0.0
            for j in range(n):
                g += (x[j] - c[j]) ** 2
            gtrace[it] = g
        if (it + 1) % thin == 0:
            for j in range(n):
                out[k_out, j] = x[j]
            k_out += 1
    return k_out

