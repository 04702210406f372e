r"""Sparse factorisation of ``M M^T``: projector, rank and leverages without dense arrays.

For ``M`` sparse with full row rank, the orthogonal projector onto
``{d : M d = 0}`` is

    P = I - M^T (M M^T)^{-1} M .

:class:`SparseProjector` factorises ``K = M M^T`` once (SuperLU through
:func:`scipy.sparse.linalg.splu`, with a symmetric fill-reducing ordering
and no pivoting, as ``K`` is SPD) and applies P by sparse solves:

* a random direction costs one solve: ``d = P g / |P g|``
  (:func:`project_sparse`),
* a facet normal costs one solve: ``P e_i = e_i - M^T w``,
  ``w = K^{-1} M e_i`` (:func:`normal_sparse`; ``M e_i`` has a handful of
  non-zeros),
* a re-synchronisation ``x <- x - M^T K^{-1} (M x - b)`` one more
  (:func:`resync_sparse`),
* the diagonal ``P_ii`` (the squared row norms of any orthonormal basis of
  the null space) by one selected inversion of ``K``
  (:meth:`SparseProjector.projector_diag`).

:func:`independent_rows` finds the dependent rows of a rank-deficient ``M``
from the pivots of the same factorisation and verifies its answer.

SuperLU runs on the SPD matrix with ``SymmetricMode``: the factor has the
symmetric structure (and the fill) a sparse Cholesky factor would have,
``K = L U`` with L unit lower triangular and ``U = D L^T`` (D the pivots).

References
----------
.. [1] Takahashi, Fagan & Chen, "Formation of a sparse bus impedance matrix
   and its application to short circuit study", Proc. 8th PICA Conference
   (1973), 63-69 (the entries of ``K^{-1}`` on the pattern of its factor).
.. [2] Erisman & Tinney, "On computing certain elements of the inverse of a
   sparse matrix", Commun. ACM 18, 177 (1975), doi:10.1145/360680.360704.
.. [3] Higham, "Accuracy and Stability of Numerical Algorithms", 2nd ed.
   (SIAM 2002), ch. 10 (Cholesky factorisation of semidefinite matrices,
   complete pivoting not needed for the stability of the SPD case).
.. [4] Li, "An overview of SuperLU", ACM TOMS 31, 302 (2005),
   doi:10.1145/1089014.1089017.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numba import njit

from .errors import SamplingError
from .validation import check_array

__all__ = ["SparseProjector", "RowRank", "independent_rows", "conditioned_rows", "lu_solve", "lu_solve_many",
           "project_sparse", "normal_sparse", "resync_sparse", "PIVOT_RTOL", "PIVOT_GAP_MIN"]

#: Pivots of ``M M^T`` below ``PIVOT_RTOL * max pivot`` mark dependent rows.
#: A pivot of the Gram matrix is the squared distance of its row from the
#: span of the rows before it, so this is a relative distance of 1e-5.
PIVOT_RTOL = 1e-10
#: The rank is trusted only if the smallest kept pivot exceeds the largest
#: dropped one by this factor.
PIVOT_GAP_MIN = 1e6
#: Shift of ``M M^T`` (relative to its largest diagonal entry) in the
#: rank-revealing factorisation when the unshifted one meets an exactly zero
#: pivot (on which SuperLU stops): a dependent row k then has a pivot
#: ``shift (1 + |w_k|^2)``, w_k its coefficients on the rows before it.
_RANK_SHIFT = 64 * np.finfo(float).eps
#: :func:`conditioned_rows`: eigenvalues of the Gram matrix of the unit rows below this
#: fraction of the largest are weak modes, replaced by rows of their own.
COND_RTOL = 1e-7
#: :func:`conditioned_rows`: at most this many weak modes (more: the rows are rank deficient).
COND_MAX_MODES = 256
#: :func:`conditioned_rows`: Gram matrices up to this size are diagonalised densely.
COND_DENSE_MAX = 1500


class SparseProjector:
    """Factorised projector ``P = I - M^T (M M^T)^{-1} M`` of a sparse ``M``.

    Parameters
    ----------
    M : (m, n) sparse or dense array, float64
        Equality constraints on the free coordinates, of full row rank
        (``AffineHull.A_red``).
    b : (m,) float64
        Right-hand side (``AffineHull.b_red``), used by :meth:`resync`.

    Attributes
    ----------
    m, n : int
        Shape of M.
    nnz_factor : int
        Stored entries of the factors L and U.
    solve_residual : float
        Relative residual of one solve with a random right-hand side.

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
    The object holds only numpy arrays (no SuperLU handle): it pickles.

    Examples
    --------
    >>> import numpy as np
    >>> M = np.array([[1.0, 1.0, 1.0]])
    >>> F = SparseProjector(M, np.array([1.0]))
    >>> F.project(np.array([1.0, 0.0, 0.0])).round(6)
    array([ 0.666667, -0.333333, -0.333333])
    >>> F.projector_diag().round(6)
    array([0.666667, 0.666667, 0.666667])
    """

    def __init__(self, M, b):
        Mc, b = _checked_system(M, b)
        m, n = Mc.shape
        self.m, self.n = m, n
        MMT = (Mc @ Mc.T).tocsc()
        try:
            lu = _splu_spd(MMT)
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
        # U = D L^T holds when SuperLU kept to the diagonal (symmetric permutation)
        self._symmetric = bool(np.array_equal(self.perm_r, self.perm_c))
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

    @property
    def M(self) -> sp.csc_array:
        """M (m, n) as a CSC array sharing this object's arrays."""
        return sp.csc_array((self.Mx, self.Mi, self.Mp), shape=(self.m, self.n))

    def solve(self, r):
        """``(M M^T)^{-1} r`` for ``r (m,)``."""
        r = np.ascontiguousarray(r, dtype=np.float64)
        y = np.empty(self.m)
        lu_solve(*self._args(), r, np.empty(self.m), y)
        return y

    def solve_many(self, R):
        """``(M M^T)^{-1} R`` for ``R (m, k)``: k right-hand sides, the factor read once.

        Parameters
        ----------
        R : (m, k) float

        Returns
        -------
        (m, k) float
        """
        R = np.asarray(R, dtype=np.float64)
        if R.ndim != 2 or R.shape[0] != self.m:
            raise SamplingError(f"R: expected shape ({self.m}, k), got {R.shape}")
        Y = np.empty(R.shape)
        if R.shape[1] == 1:
            Y[:, 0] = self.solve(R[:, 0])
        elif R.shape[1]:
            lu_solve_many(*self._args(), np.ascontiguousarray(R), np.empty(R.shape), Y)
        return Y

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
        M = self.M
        c = M.T @ self.solve(M @ x - self.b)
        return x - c, float(np.max(np.abs(c), initial=0.0))

    def projector_diag(self) -> np.ndarray:
        """The diagonal of P: ``P_ii = 1 - m_i^T (M M^T)^{-1} m_i`` (m_i the i-th column of M).

        Returns
        -------
        (n,) float
            In [0, 1]; ``sqrt(P_ii)`` is the norm of row i of any orthonormal
            basis of ``{d : M d = 0}``.

        Notes
        -----
        Selected inversion [1]_ [2]_: with ``K = L D L^T``, the entries of
        ``Z = K^{-1}`` on the pattern of L follow from
        ``Z = D^{-1} L^{-1} + (I - L^T) Z`` column by column from the last,

            Z_ij = -sum_{k in S_j} Z_ik L_kj        (i in S_j),
            Z_jj = 1 / d_j - sum_{k in S_j} L_kj Z_kj,

        ``S_j`` the rows below j in column j of L: every ``Z_ik`` needed lies
        on that pattern (it is closed under elimination). ``m_i m_i^T`` lies
        on the pattern of ``K``, hence of ``L + L^T``, so
        ``m_i^T Z m_i`` needs no other entry of Z. Cost and memory are those
        of the factorisation, against n solves for the columns of P.
        Entries ``1 - m_i^T Z m_i`` below a cancellation threshold are
        recomputed as ``|P e_i|^2`` (one solve each), which keeps a relative
        accuracy that the difference of two numbers near 1 has lost.
        """
        if self._symmetric:
            q = self._quad_forms(_DIAG_METHOD)
        else:
            q = np.full(self.n, np.nan)
        p = 1.0 - q
        small = np.flatnonzero(~(p >= _DIAG_REFINE))   # nan: entry off the pattern
        if small.size:
            p[small] = self._diag_by_columns(small)
        return np.clip(p, 0.0, 1.0)

    def _quad_forms(self, method: str) -> np.ndarray:
        """``m_c^T (M M^T)^{-1} m_c`` for every column c (nan where not available)."""
        d = np.empty(self.m)
        _diag_of(self.Up, self.Ui, self.Ux, d)
        q = np.empty(self.n)
        if method == "forward":
            quad_forms_forward(self.Mp, self.Mi, self.Mx, self.perm_r, self.Lp, self.Li, self.Lx,
                               d, q)
            return q
        Z = np.empty(self.Lx.size)
        if selected_inverse(self.Lp, self.Li, self.Lx, d, Z) != 0:
            # the pattern of the factor is not closed under elimination
            quad_forms_forward(self.Mp, self.Mi, self.Mx, self.perm_r, self.Lp, self.Li, self.Lx,
                               d, q)
            return q
        quad_forms(self.Mp, self.Mi, self.Mx, self.perm_r, self.Lp, self.Li, Z, q)
        return q

    def _diag_by_columns(self, idx: np.ndarray) -> np.ndarray:
        """``|P e_i|^2`` for the coordinates ``idx``, in blocks of right-hand sides."""
        M = self.M
        out = np.empty(idx.size)
        for s in range(0, idx.size, _BLOCK):
            cols = idx[s:s + _BLOCK]
            E = sp.csc_array((np.ones(cols.size), (cols, np.arange(cols.size))),
                             shape=(self.n, cols.size))
            W = self.solve_many((M @ E).toarray())
            C = E.toarray() - M.T @ W
            out[s:s + _BLOCK] = np.einsum("ij,ij->j", C, C)
        return out

    @property
    def arrays(self) -> tuple:
        """``(Mp, Mi, Mx, b, Lp, Li, Lx, Up, Ui, Ux, perm_r, perm_c)``: what the
        compiled helpers of this module take (``M`` in CSC, the LU factors)."""
        return (self.Mp, self.Mi, self.Mx, self.b) + self._args()


#: ``P_ii`` below this is recomputed as ``|P e_i|^2`` (see projector_diag).
_DIAG_REFINE = 1e-6
#: How :meth:`SparseProjector.projector_diag` gets ``m_i^T K^{-1} m_i``:
#: "selinv" (selected inversion) or "forward" (one sparse forward solve per column).
_DIAG_METHOD = "selinv"
#: Right-hand sides per block in the column-wise refinement.
_BLOCK = 64


def _checked_system(M, b) -> tuple[sp.csc_array, np.ndarray]:
    """M as a sorted CSC float64 array with at least one row, b (m,) float64, both finite."""
    try:
        Mc = sp.csc_array(M, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise SamplingError(f"M: cannot convert to a sparse float64 matrix ({type(M).__name__})") from e
    m, _ = Mc.shape
    b = check_array("b", b, shape=(m,), error=SamplingError)
    if not np.all(np.isfinite(Mc.data)):
        raise SamplingError("M: non-finite entries")
    if m == 0:
        raise SamplingError("M: has no rows; use the dense route (P = I)")
    Mc = Mc.copy()
    Mc.sum_duplicates()
    Mc.sort_indices()
    return Mc, b


def _splu_spd(K: sp.csc_array):
    """SuperLU of a symmetric positive (semi)definite K: symmetric ordering, no pivoting."""
    return spla.splu(K, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                     options={"SymmetricMode": True})


# ------------------------------------------------------------------ rank

@dataclass(frozen=True, eq=False)
class RowRank:
    """The independent rows of ``M`` found by :func:`independent_rows`, and the evidence.

    Attributes
    ----------
    kept : (r,) int
        Rows kept (increasing): a basis of the row space.
    dropped : (m - r,) int
        Rows found dependent on the kept ones.
    pivots : (m,) float
        Pivot of each row in the factorisation of ``M M^T``, relative to the
        largest.
    pivot_gap : float
        Smallest kept pivot / largest dropped pivot (inf if none dropped).
    span_residual : float
        Largest ``|m_k - P_kept m_k| / |m_k|`` over the dropped rows k
        (``P_kept`` the projector onto the kept rows' span); 0 if none.
    b_residual : float
        Largest ``|b_k - w_k . b_kept|`` over the dropped rows, w_k the
        combination of kept rows closest to row k, relative to
        ``|b_k| + |w_k| |b_kept|`` (0 without b or without dropped rows).
    clear : bool
        ``pivot_gap >= gap_min`` and ``span_residual <= span_tol``: the rank
        is established.
    consistent : bool
        ``b_residual <= b_tol``: the dropped equations follow from the kept
        ones (otherwise ``M x = b`` has no solution).
    factor : SparseProjector or None
        The factorisation of the kept rows (None if no row is kept).
    """

    kept: np.ndarray
    dropped: np.ndarray
    pivots: np.ndarray
    pivot_gap: float
    span_residual: float
    b_residual: float
    clear: bool
    consistent: bool
    factor: SparseProjector | None


def independent_rows(M, b=None, *, rtol: float = PIVOT_RTOL, gap_min: float = PIVOT_GAP_MIN,
                     span_tol: float = 1e-9, b_tol: float = 1e-9) -> RowRank:
    r"""Independent rows of a sparse M by the pivots of ``M M^T``, verified.

    Parameters
    ----------
    M : (m, n) sparse or dense array
        No zero rows.
    b : (m,) float, optional
        Right-hand side whose consistency with the dropped rows is checked.
    rtol : float
        Rows with a pivot below ``rtol`` times the largest are dropped.
    gap_min, span_tol, b_tol : float
        Thresholds of :attr:`RowRank.clear` and :attr:`RowRank.consistent`.

    Returns
    -------
    RowRank

    Raises
    ------
    SamplingError
        If M is malformed or has a zero row.

    Notes
    -----
    ``K = M M^T + s I`` (``s = 1e-13 max K_ii``) is factorised without
    pivoting in a symmetric fill-reducing order. A pivot of the Gram matrix
    is the squared distance of its row from the span of the rows eliminated
    before it, so a dependent row shows up as a pivot of order s (plus
    rounding) where an independent one keeps a pivot of order its distance
    squared. No pivoting is safe here: Cholesky without pivoting is
    backward stable on SPD matrices [3]_, and at a (near-)zero pivot of a
    PSD matrix the whole remaining column of the Schur complement is of the
    order of the rounding (``|S_ik|^2 <= S_ii S_kk``), so the multipliers
    it produces, however large, are multiplied back by that pivot and
    perturb the later pivots by no more than the rounding itself; the shift
    bounds the multipliers. The answer is then verified on an unshifted
    factorisation of the kept rows alone: each dropped row must lie in
    their span to ``span_tol``, and its b must be the same combination of
    theirs.

    Examples
    --------
    >>> import numpy as np
    >>> M = np.array([[1.0, 1, 0], [0, 1, 1], [1, 2, 1]])
    >>> rr = independent_rows(M, np.array([1.0, 1, 2]))
    >>> rr.kept.size, rr.dropped.size, rr.clear, rr.consistent    # any one row is dependent
    (2, 1, True, True)
    >>> independent_rows(M, np.array([1.0, 1, 3])).consistent
    False
    """
    Mc, b = _checked_system(M, np.zeros(M.shape[0]) if b is None else b)
    norms = np.sqrt(np.asarray((Mc.multiply(Mc)).sum(axis=1))).ravel()
    if np.any(norms == 0):
        raise SamplingError(f"M: row {int(np.flatnonzero(norms == 0)[0])} is zero")
    pivots = _rank_pivots(Mc)
    if pivots is None:
        m = Mc.shape[0]
        return RowRank(kept=np.arange(m), dropped=np.zeros(0, int), pivots=np.full(m, np.nan),
                       pivot_gap=float("nan"), span_residual=float("nan"), b_residual=float("nan"),
                       clear=False, consistent=True, factor=None)
    tiny = pivots < rtol
    kept, dropped = np.flatnonzero(~tiny), np.flatnonzero(tiny)
    gap = float(pivots[kept].min() / pivots[dropped].max()) if dropped.size else float("inf")
    Mr = sp.csr_array(Mc)
    factor = SparseProjector(Mr[kept], b[kept]) if kept.size else None
    span_res, b_res = _verify_dropped(Mr, b, kept, dropped, norms, factor)
    return RowRank(kept=kept, dropped=dropped, pivots=pivots, pivot_gap=gap,
                   span_residual=span_res, b_residual=b_res,
                   clear=bool(gap >= gap_min and span_res <= span_tol),
                   consistent=bool(b_res <= b_tol), factor=factor)


def _rank_pivots(Mc: sp.csc_array) -> np.ndarray | None:
    """Relative pivot of each row of M in the unpivoted factorisation of ``M M^T``.

    None if SuperLU had to leave the diagonal even on the shifted matrix.
    """
    K = (Mc @ Mc.T).tocsc()
    lu = None
    try:
        lu = _splu_spd(K)
    except RuntimeError:
        pass
    if lu is None or not np.array_equal(lu.perm_r, lu.perm_c):
        # an exactly zero pivot (e.g. a duplicated row) stops SuperLU or makes
        # it leave the diagonal: shift the diagonal
        shift = _RANK_SHIFT * float(K.diagonal().max())
        lu = _splu_spd((K + shift * sp.eye_array(K.shape[0], format="csc")).tocsc())
        if not np.array_equal(lu.perm_r, lu.perm_c):
            return None
    d = np.abs(sp.csc_array(lu.U).diagonal())
    # position k of the factor holds row i with perm_r[i] == k (== perm_c[i])
    piv = d[lu.perm_r]
    return piv / piv.max()


def _verify_dropped(Mr, b, kept, dropped, norms, factor):
    """(span residual, b residual) of the dropped rows against the kept ones."""
    if dropped.size == 0:
        return 0.0, 0.0
    if factor is None:
        return float("inf"), float("inf")
    Mk = Mr[kept]
    span_res, b_res = 0.0, 0.0
    for s in range(0, dropped.size, _BLOCK):
        rows = dropped[s:s + _BLOCK]
        Md = Mr[rows]
        W = factor.solve_many((Mk @ Md.T).toarray())           # (r, k): least-squares combinations
        R = Md.T.toarray() - Mk.T @ W                            # (n, k) residual rows
        span_res = max(span_res, float((np.linalg.norm(R, axis=0) / norms[rows]).max()))
        db = np.abs(b[rows] - W.T @ b[kept])
        ref = np.abs(b[rows]) + np.linalg.norm(W, axis=0) * np.linalg.norm(b[kept])
        b_res = max(b_res, float((db / np.maximum(ref, np.finfo(float).tiny)).max()))
    return span_res, b_res


# ------------------------------------------------------------- compiled helpers

@njit(cache=True, nogil=True)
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


@njit(cache=True, nogil=True)
def lu_solve_many(Lp, Li, Lx, Up, Ui, Ux, perm_r, perm_c, R, work, Y):
    """:func:`lu_solve` for the k columns of ``R (m, k)`` at once (row-major work ``(m, k)``).

    Each factor entry is read once and applied to all k right-hand sides.
    """
    m, k = R.shape
    for q in range(m):
        for c in range(k):
            work[perm_r[q], c] = R[q, c]
    for j in range(m):
        for p in range(Lp[j], Lp[j + 1]):
            i = Li[p]
            if i > j:
                lij = Lx[p]
                for c in range(k):
                    work[i, c] -= lij * work[j, c]
    for j in range(m - 1, -1, -1):
        diag = 0.0
        for p in range(Up[j], Up[j + 1]):
            if Ui[p] == j:
                diag = Ux[p]
        inv = 1.0 / diag
        for c in range(k):
            work[j, c] *= inv
        for p in range(Up[j], Up[j + 1]):
            i = Ui[p]
            if i < j:
                uij = Ux[p]
                for c in range(k):
                    work[i, c] -= uij * work[j, c]
    for q in range(m):
        for c in range(k):
            Y[q, c] = work[perm_c[q], c]


@njit(cache=True, nogil=True)
def _diag_of(Up, Ui, Ux, d):
    """d[j] = U[j, j] (CSC)."""
    for j in range(d.shape[0]):
        d[j] = 0.0
        for p in range(Up[j], Up[j + 1]):
            if Ui[p] == j:
                d[j] = Ux[p]


@njit(cache=True, nogil=True)
def _find(Li, lo, hi, i):
    """Position of row i in the sorted Li[lo:hi], or -1."""
    while lo < hi:
        mid = (lo + hi) // 2
        v = Li[mid]
        if v < i:
            lo = mid + 1
        elif v > i:
            hi = mid
        else:
            return mid
    return -1


@njit(cache=True, nogil=True)
def selected_inverse(Lp, Li, Lx, d, Z):
    """``Z = K^{-1}`` on the pattern of L, ``K = L diag(d) L^T`` (L CSC, sorted, unit diagonal).

    Z shares L's index arrays: ``Z[p]`` is ``(K^{-1})[Li[p], j]`` for p in
    column j. Returns 0, or 1 if the pattern is not closed under
    elimination (an entry needed is missing).

    Column j needs ``Z_ik`` for i, k in ``S_j``; rather than searching for
    each pair, the columns c of ``S_j`` are walked once with ``S_j``
    scattered into a dense map: ``Z_rc`` (r >= c, both in ``S_j``) adds
    ``Z_rc L_cj`` to row r and, for r > c, ``Z_rc L_rj`` to row c.
    """
    m = d.shape[0]
    pos = np.full(m, -1, np.int64)      # row -> position in column j, or -1
    acc = np.zeros(m)                   # accumulated -Z_ij, indexed by row
    for j in range(m - 1, -1, -1):
        p0 = Lp[j]
        p1 = Lp[j + 1]
        pd = -1
        while p0 < p1 and Li[p0] <= j:   # the stored unit diagonal
            if Li[p0] == j:
                pd = p0
            p0 += 1
        if pd < 0:
            return 1
        for a in range(p0, p1):
            pos[Li[a]] = a
        found = 0
        for a in range(p0, p1):
            c = Li[a]
            lc = Lx[a]
            for q in range(Lp[c], Lp[c + 1]):
                r = Li[q]
                if r < c or pos[r] < 0:
                    continue
                zq = Z[q]
                acc[r] += zq * lc
                found += 1
                if r != c:
                    acc[c] += zq * Lx[pos[r]]
        s = 1.0 / d[j]
        for a in range(p0, p1):
            i = Li[a]
            Z[a] = -acc[i]
            s -= Lx[a] * Z[a]
            acc[i] = 0.0
            pos[i] = -1
        Z[pd] = s
        # every pair (r >= c) of S_j must have been met: |S_j| (|S_j| + 1) / 2
        k = p1 - p0
        if found != k * (k + 1) // 2:
            return 1
    return 0


@njit(cache=True, nogil=True)
def quad_forms(Mp, Mi, Mx, perm_r, Lp, Li, Z, q):
    """``q[c] = m_c^T K^{-1} m_c`` for every column c of M (CSC), from the selected inverse Z.

    ``q[c]`` is nan where an entry needed lies outside the pattern of L (an
    entry of ``M M^T`` that cancelled to an exact 0 and was not stored).
    """
    for c in range(q.shape[0]):
        s = 0.0
        for a in range(Mp[c], Mp[c + 1]):
            ra = perm_r[Mi[a]]
            va = Mx[a]
            for e in range(Mp[c], Mp[c + 1]):
                rb = perm_r[Mi[e]]
                lo = ra if ra < rb else rb
                hi = rb if ra < rb else ra
                pos = _find(Li, Lp[lo], Lp[lo + 1], hi)
                if pos < 0:
                    s = np.nan
                    break
                s += va * Mx[e] * Z[pos]
            if s != s:
                break
        q[c] = s


@njit(cache=True, nogil=True)
def _heap_push(h, size, v):
    h[size] = v
    i = size
    while i > 0:
        parent = (i - 1) // 2
        if h[parent] <= h[i]:
            break
        t = h[parent]
        h[parent] = h[i]
        h[i] = t
        i = parent
    return size + 1


@njit(cache=True, nogil=True)
def _heap_pop(h, size):
    top = h[0]
    size -= 1
    h[0] = h[size]
    i = 0
    while True:
        a = 2 * i + 1
        if a >= size:
            break
        if a + 1 < size and h[a + 1] < h[a]:
            a += 1
        if h[i] <= h[a]:
            break
        t = h[a]
        h[a] = h[i]
        h[i] = t
        i = a
    return top, size


@njit(cache=True, nogil=True)
def quad_forms_forward(Mp, Mi, Mx, perm_r, Lp, Li, Lx, d, q):
    """``q[c] = m_c^T K^{-1} m_c = |D^{-1/2} L^{-1} P_r m_c|^2`` by sparse forward solves.

    Only the reach of ``m_c`` in the graph of L is visited: a heap gives the
    rows in increasing order, a topological order of the lower triangle.
    """
    m = d.shape[0]
    y = np.zeros(m)
    mark = np.zeros(m, np.bool_)
    heap = np.empty(m, np.int64)
    for c in range(q.shape[0]):
        size = 0
        for a in range(Mp[c], Mp[c + 1]):
            r = perm_r[Mi[a]]
            y[r] += Mx[a]
            if not mark[r]:
                mark[r] = True
                size = _heap_push(heap, size, r)
        s = 0.0
        while size > 0:
            j, size = _heap_pop(heap, size)
            yj = y[j]
            y[j] = 0.0
            mark[j] = False
            s += yj * yj / d[j]
            if yj != 0.0:
                for p in range(Lp[j], Lp[j + 1]):
                    i = Li[p]
                    if i > j:
                        y[i] -= Lx[p] * yj
                        if not mark[i]:
                            mark[i] = True
                            size = _heap_push(heap, size, i)
        q[c] = s


@njit(cache=True, nogil=True)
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


@njit(cache=True, nogil=True)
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


@njit(cache=True, nogil=True)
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


def conditioned_rows(A, b, s=None, *, rtol: float = COND_RTOL) -> tuple:
    r"""Rows with the same solution set ``{A x = b}`` whose Gram matrix under the metric ``s`` is well conditioned.

    Parameters
    ----------
    A : (m, n) sparse or dense array
        Independent rows.
    b : (m,) float64
    s : (n,) float64 > 0, optional
        Column metric: the conditioning is that of ``A diag(s)`` (the rows'
        Gram matrix in ``y = x / s``). None: ``s = 1``.
    rtol : float
        Eigenvalues of the Gram matrix of the unit rows below ``rtol`` times
        the largest are weak modes.

    Returns
    -------
    A_new : (m, n) scipy.sparse.csr_array
        ``T A`` for an invertible ``T``: each row of ``A diag(s)`` scaled to
        unit norm, and each weak mode ``u`` (an eigenvector of the unit rows'
        Gram matrix ``K`` with eigenvalue ``lambda < rtol lambda_max``)
        replacing one row by ``u^T A / |u^T A diag(s)|`` (dense).
    b_new : (m,) float64
        ``T b``.
    n_modes : int
        Number of rows replaced.

    Raises
    ------
    SamplingError
        If more than ``COND_MAX_MODES`` modes are weak (the rows are not
        independent).

    Notes
    -----
    The solution set, the null space and the orthogonal projector onto it
    in the metric are those of any invertible row transformation of ``A``;
    only the conditioning of ``K = A S^2 A^T`` changes. A polytope thinned
    to a slab of width eps (a slice of ``{x >= 0, A x = b}`` near an
    optimal face of a linear objective) walked in the metric of its
    analytic centre has ``K`` with eigenvalues ``O(eps^2)``: a row
    combination that vanishes on the coordinates of order one (the
    objective's reduced-cost row, which by LP duality is zero on the
    face's support) has norm ``O(eps)``. Its eigenvector ``u`` is
    orthogonal in ``K`` to the others, and the unit row ``u^T A S / sqrt(lambda)``
    has inner product ``sqrt(lambda) u_q`` with row ``q``: replacing the row
    ``q`` on which the modes weigh most (pivoted QR of the modes' matrix,
    so that ``T`` stays well conditioned) by it removes the small
    eigenvalue, at the price of one dense row per mode.
    """
    A = sp.csr_array(A, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    As = A if s is None else sp.csr_array(A @ sp.diags_array(np.asarray(s, dtype=np.float64)))
    norms = np.sqrt(np.asarray(As.multiply(As).sum(axis=1)).ravel())
    if A.shape[0] == 0 or not np.all(norms > 0):
        raise SamplingError("conditioned_rows: A has an empty row (every row must constrain a coordinate)")
    w = 1.0 / norms
    A, As, b = sp.csr_array(sp.diags_array(w) @ A), sp.csr_array(sp.diags_array(w) @ As), b * w
    U = _weak_modes(As, rtol)
    if U.shape[1] == 0:
        return A, b, 0
    import scipy.linalg as sla

    rows = sla.qr(U.T, pivoting=True, mode="economic")[2][:U.shape[1]]
    new_s = (As.T @ U).T
    scale = 1.0 / np.linalg.norm(new_s, axis=1)
    new = ((A.T @ U).T) * scale[:, None]
    out = A.tolil()
    out[rows] = new
    b_new = b.copy()
    b_new[rows] = (U.T @ b) * scale
    return sp.csr_array(out), b_new, int(U.shape[1])


def _weak_modes(As, rtol: float):
    """Orthonormal eigenvectors ``(m, k)`` of ``As As^T`` with eigenvalue below ``rtol`` x the largest."""
    m = As.shape[0]
    K = (As @ As.T).tocsc()
    if m <= COND_DENSE_MAX:
        lam, V = np.linalg.eigh(K.toarray())
        return V[:, lam < rtol * lam[-1]]
    lam_max = float(spla.eigsh(K, k=1, which="LA", tol=1e-3, return_eigenvectors=False)[0])
    k = 8
    while True:
        lam, V = spla.eigsh(K, k=min(k, m - 1), sigma=0.0, which="LM")
        weak = lam < rtol * lam_max
        if not weak.all() or k >= m - 1:
            return V[:, weak]
        if k >= COND_MAX_MODES:
            raise SamplingError(f"conditioned_rows: more than {COND_MAX_MODES} weak modes: the rows of A "
                                "are not independent")
        k *= 2
