"""Billiard walk: uniform sampling by specular reflections inside the polytope.

From ``x`` in the polytope draw a direction ``d`` uniform on the unit sphere
of the affine hull, a length ``L = ell * E`` with ``E ~ Exp(1)``, and move
along ``d``; at the first facet ``x_i = 0`` hit (smallest ``t_i = -x_i / d_i``
over ``d_i < 0``) reflect specularly within the hull,

    d <- d - 2 (d . n_i) n_i ,   n_i = P e_i / |P e_i| ,

and continue with the remaining length (Gryazina & Polyak 2014,
doi:10.1134/S0005117914060056; Polyak & Gryazina's billiard walk as
implemented in volesti, ``include/random_walks/uniform_billiard_walk.hpp``).
The uniform distribution is invariant: the billiard flow preserves phase-space
volume and is time-reversible, and the direction is refreshed isotropically
at every trajectory.

Implementation
--------------
* ``P = W W^T`` with ``W = Q T`` (``geom.W``; ``T = None``: the orthogonal
  projector onto the hull, so ``P e_i`` is column ``i`` of ``P``).  With a
  rounding map ``T`` the walk runs in the whitened coordinates
  ``y = T^{-1} Q^T (x - x0)`` (uniform stays uniform under a linear map);
  in x-space only the facet normals change and the same formulas hold with
  the "metric projector" ``W W^T``: ``d <- d - 2 d_i / P_ii P[:, i]``
  (``d . (P e_i) = d_i`` because ``d`` is in the range of ``W``).
  A bounce is O(n) instead of the O(n D) of forming ``Q Q_i`` on the fly,
  and one pass over memory: ``x += t d; d -= c P[i]``, the round-off clip
  and the approach rates ``max(-d_j, 0) / x_j`` in one branch-free (SIMD)
  loop over blocks of :data:`HIT_BLOCK` coordinates, whose largest rate is
  found on its bit pattern (integer max-reductions vectorise, floating ones
  do not in LLVM); the first hit is then searched exactly, in float64, in
  the one block that holds it (:func:`_reflect`).  Per bounce the pass
  streams ``x`` and ``d`` (read and write) and one row of ``P``: at
  N = 4096 it is below the time of streaming ``5 n`` doubles from memory
  (``x`` and ``d`` stay in cache; benchmarks/scale.md).
* Routes, one compiled trajectory loop (:func:`billiard_trajectories`):
  the dense route stores ``P`` (``8 n^2`` bytes, or ``4 n^2`` in float32:
  ``p_dtype="auto"`` above ``DENSE_MAX_BYTES`` = 2 GB), one copy per process
  shared by every chain (the chains of ``jobs > 1`` run as threads: the
  compiled loop releases the GIL); the sparse route (``route="sparse"``, or
  ``"auto"`` when the dense ``P`` does not fit the memory limit of
  :mod:`polytope.memory`) applies it by sparse solves (:mod:`polytope.sparse_factor`): one
  per direction and one per bounce, no dense array at all.  Without a hull
  basis (``geom.Q is None``, large polytopes) the dense ``P`` is built in
  blocks of columns from the sparse factor, ``P e_j = e_j - M^T (M M^T)^{-1}
  M e_j``, and the directions ``d = P g / |P g|`` cost one sparse solve
  (O(nnz of the factor)) instead of a dense product: the hybrid route
  (``direction="sparse"``, also available with a basis).  Re-syncs use
  ``Q`` when there is one, else one sparse solve.
* Every iterate is feasible: the hit coordinate is set to exactly 0, other
  coordinates that round-off pushes below 0 are clipped (counted in
  ``"clipped"``, largest magnitude in ``"max_clip"``), and ``x`` is
  re-projected onto the affine hull in float64 after a random 1 in
  ``resync_every`` trajectories (see the random-stream layout below).
* Capped trajectories: after ``max_bounces`` reflections (default ``50 D``,
  volesti's ``50 * n`` cap in ``BilliardWalk::apply``) the trajectory is
  abandoned and the chain stays at its start (volesti restores ``p0``).
  Since the reversed trajectory has the same number of bounces this is a
  symmetric rejection and keeps the uniform distribution invariant; it is
  counted in ``"capped"``.  It is a safety net: a trajectory has O(D)
  bounces at the default length and the length is exponential, so capping
  is exponentially rare.
* Trajectory length: ``ell = m * r * sqrt(D)`` with ``r`` the inscribed
  radius in the walk's metric (``geom.r_cheb`` without rounding; with
  rounding ``min_i c_i / sqrt(P_ii)``, the distance of the Chebyshev centre
  ``c`` to the nearest facet in the whitened metric) and ``m = 4`` by
  default.
* Tuning of ``m`` (``tune=True``, during burn-in only, through
  :meth:`adapt`): the burn-in blocks cycle through ``m`` in
  ``TUNE_GRID = (1, 2, 4, 8, 16)`` (after the first ``TUNE_WARMUP = 10 %``
  of burn-in, a transient run at the default); each block measures the expected squared
  jump of ``g = |x - c|^2`` between consecutive trajectories (``c`` the
  running mean of the burn-in samples) per unit of *modelled* cost
  (dense route: ``n D`` per direction + ``BOUNCE_COST * n`` per bounce, a
  sparse direction counting the stored entries of the factor and of ``M``;
  sparse route: one solve each; deterministic, so the tuned value and the
  chain are reproducible for a seed).  Once every
  candidate has been measured and half of the burn-in is done, ``m`` is
  frozen at the best score.  For an AR(1)-like trace ``E (dg)^2 = 2 var(g)
  (1 - rho_1)``, so this maximises (1 - rho_1) per cost, a proxy of the ESS
  of ``g`` per CPU-second.  A burn-in phase too short to measure every
  candidate leaves ``m`` at its default (4) and tuning on for the next
  phase (the driver's pilot-rounding phases are short: the last, longest
  burn-in phase then does the tuning, in the rounded metric).
* ``p_dtype="float32"`` stores ``P`` in float32 for the reflections (half
  the memory; ``"auto"`` above 2 GB); directions, positions and the re-sync
  stay float64.  The float32 normals move the direction off the hull at
  their round-off (about 1e-7 relative per bounce), so along a trajectory
  the iterate leaves ``A x = b`` by that much; with a float32 projector
  every trajectory's end point is therefore re-projected onto the hull in
  float64 (``resync_every=None``), and every kept iterate is feasible as
  with float64.  The largest correction a re-sync made is reported
  (``"max_resync"``); benchmarks/scale.md gives it at N = 16384.

Random stream (chunk-invariant)
-------------------------------
Each trajectory consumes one row of ``rng.standard_normal((k, ncol + 2))``
(``ncol = D``, or ``n_free`` when directions are drawn as ``P g / |P g|``:
``direction="projector"`` or ``"sparse"`` and the sparse route, which thus
give the same chain to round-off): ``u = z[:ncol]`` gives the
direction, ``E = (z[ncol]^2 + z[ncol+1]^2) / 2 ~ Exp(1)`` the length, and the
angle ``atan2(z[ncol+1], z[ncol])`` (uniform, independent of ``E``) decides
the re-sync.  Blocks of k and k' trajectories thus consume the stream exactly
as one block of k + k'.
"""

from __future__ import annotations

import math
import os
import threading
import time
import weakref
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import scipy.sparse as sp
from numba import njit

from polytope import memory
from polytope.errors import SamplingError

from ..geometry import solve_many
from .base import Kernel, register_kernel
from polytope.sparse_factor import normal_sparse, project_sparse, resync_sparse

__all__ = ["BilliardKernel", "billiard_trajectories", "resolve_route", "dense_bytes", "N_STATS",
           "TUNE_GRID", "BOUNCE_COST", "DIR_BASIS", "DIR_PROJECTOR", "DIR_SPARSE", "DENSE_MAX_BYTES",
           "DENSE_MAX_N", "dense_route_arrays", "p_block", "release_arrays", "build_threads", "HIT_BLOCK"]

#: Largest dense projector stored in float64 by ``p_dtype="auto"`` (bytes); a
#: larger one is stored in float32 if it fits the memory limit.
DENSE_MAX_BYTES = 2.0e9
#: mean trajectories between float64 re-syncs with a float64 projector
RESYNC_EVERY = 16
#: Largest number of free coordinates whose dense ``n x n`` projector
#: ``p_dtype="auto"`` stores in float64 (``8 n^2 <= DENSE_MAX_BYTES``).
DENSE_MAX_N = int((DENSE_MAX_BYTES / 8.0) ** 0.5)

N_STATS = 7
_TWO_PI = 2.0 * math.pi
#: how a trajectory's direction is drawn (``billiard_trajectories``' ``dir_mode``)
DIR_BASIS, DIR_PROJECTOR, DIR_SPARSE = 0, 1, 2
_DIR_MODES = {"basis": DIR_BASIS, "projector": DIR_PROJECTOR, "sparse": DIR_SPARSE}
#: doubles of one block of columns of ``P`` built from the sparse factor
P_BLOCK_DOUBLES = 1 << 23
#: most threads that build a dense ``P`` from the sparse factor
MAX_BUILD_THREADS = 4
#: candidate trajectory-length multipliers scanned during burn-in
TUNE_GRID = (1.0, 2.0, 4.0, 8.0, 16.0)
#: share of burn-in run at the default m before scoring starts
TUNE_WARMUP = 0.1
#: modelled cost of a bounce in units of n (a direction costs n D units):
#: a bounce is a few O(n) passes, a direction one O(n D) product
BOUNCE_COST = 3.0
#: random doubles per block (memory bound of one z block)
_BLOCK_DOUBLES = 1 << 20
_NO_ROWS = np.empty((0, 0))
_NO_VALUES = np.empty(0)
_NO_INDICES = np.empty(0, dtype=np.int64)
#: the dense arrays of the sparse route (unused) and the sparse ones of the dense route
_NO_DENSE = (_NO_ROWS, _NO_ROWS, _NO_VALUES, _NO_ROWS, _NO_VALUES)
_NO_SPARSE = (_NO_INDICES, _NO_INDICES, _NO_VALUES, _NO_VALUES, _NO_INDICES, _NO_INDICES, _NO_VALUES,
              _NO_INDICES, _NO_INDICES, _NO_VALUES, _NO_INDICES, _NO_INDICES)


# ---------------------------------------------------------------- compiled helpers
# stats layout (N_STATS): 0 trajectories, 1 bounces, 2 capped, 3 clipped,
# 4 max clip, 5 resyncs, 6 max resync correction
#: coordinates per block of the fused bounce pass (the block's rates stay in L1)
HIT_BLOCK = 512
#: the fused pass: fast-math (reassociation and FMA; no division check), so that
#: LLVM vectorises it; max-reductions are done on the rates' bit patterns below
_FAST = dict(cache=True, fastmath=True, error_model="numpy", nogil=True)


@njit(cache=True, nogil=True)
def _clip_negatives(x, stats):
    """Set round-off negatives of ``x`` to 0, counting them in ``stats``."""
    for j in range(x.shape[0]):
        xj = x[j]
        if xj < 0.0:
            stats[3] += 1.0
            if -xj > stats[4]:
                stats[4] = -xj
            x[j] = 0.0


@njit(**_FAST)
def _pass_block(x, d, prow, coef, t, rate):
    """One block of the fused pass; returns (clipped count, clipped magnitude summed).

    ``x += t d``, ``d -= coef prow``, round-off negatives of ``x`` set to 0, and
    the approach rate ``rate_j = max(-d_j, 0) / x_j`` (the hit time is its
    inverse; ``x_j = 0`` with ``d_j < 0`` gives a huge finite rate: a hit at
    ``t = 0``).  Branch-free, so that it runs in SIMD lanes.  Clips are
    counted where the coordinate approaches its facet (``d_j < 0``).
    """
    nclip = 0
    sclip = 0.0
    for k in range(x.shape[0]):
        xj = x[k] + t * d[k]
        dj = d[k] - coef * prow[k]
        neg = (xj < 0.0) & (dj < 0.0)
        nclip += neg
        sclip += neg * max(-xj, 0.0)
        xj = max(xj, 0.0)
        x[k] = xj
        d[k] = dj
        rate[k] = max(-dj, 0.0) / max(xj, 1e-300)
    return nclip, sclip


@njit(**_FAST)
def _max_bits(bits):
    """Largest entry of an int64 array: the bit patterns of non-negative doubles
    order as the doubles do, and integer max-reductions vectorise."""
    m = bits[0]
    for k in range(bits.shape[0]):
        v = bits[k]
        m = v if v > m else m
    return m


@njit(cache=True, nogil=True)
def _first_in(x, d, j0, j1):
    """Smallest ``t = x_j / -d_j`` over ``d_j < 0``, ``j0 <= j < j1``, and its index."""
    tmin = np.inf
    imin = -1
    for j in range(j0, j1):
        dj = d[j]
        if dj < 0.0:
            tj = x[j] / (-dj)
            if tj < tmin:
                tmin = tj
                imin = j
    return tmin, imin


@njit(cache=True, nogil=True)
def _reflect(x, d, prow, coef, t, hit, stats, rate):
    """Move by ``t`` along ``d``, reflect off facet ``hit``; return the next first hit.

    One fused pass over the coordinates (:func:`_pass_block`, blocks of
    :data:`HIT_BLOCK`): ``x += t d``, ``d -= coef * prow`` (``prow = P e_hit``,
    ``coef = 2 d_hit / P_hit,hit``), round-off negatives clipped (counted
    where ``d_j < 0``, largest block sum of their magnitudes in
    ``stats[4]``), and the block holding the largest approach rate; the hit
    coordinate is then set to exactly 0 (the step was computed to land on
    the facet: leaving ``+-1e-17`` there would make the next hit spurious or
    the iterate infeasible) and the exact first hit ``t_j = x_j / -d_j`` is
    found in that block.  ``hit = -1`` with ``coef = t = 0`` finds the first
    hit from ``x`` along ``d`` without moving.  A rate that ties across two
    blocks to the last bit can pick either: the other coordinate is then
    met at ``t = 0`` on the next bounce, as a simultaneous hit is.
    """
    n = x.shape[0]
    bits = rate.view(np.int64)
    best = np.int64(-1)
    b0 = 0
    for j0 in range(0, n, HIT_BLOCK):
        j1 = min(n, j0 + HIT_BLOCK)
        c, s = _pass_block(x[j0:j1], d[j0:j1], prow[j0:j1], coef, t, rate[:j1 - j0])
        if c > 0:
            stats[3] += c
            if s > stats[4]:
                stats[4] = s
        m = _max_bits(bits[:j1 - j0])
        if m > best:
            best = m
            b0 = j0
    if hit >= 0:
        x[hit] = 0.0
    return _first_in(x, d, b0, min(n, b0 + HIT_BLOCK))


@njit(cache=True, nogil=True)
def _normalize(d):
    """d <- d / |d|."""
    nrm = 0.0
    for j in range(d.shape[0]):
        nrm += d[j] * d[j]
    inv = 1.0 / math.sqrt(nrm)
    for j in range(d.shape[0]):
        d[j] *= inv


@njit(cache=True, nogil=True)
def _direction_basis(B, u, d):
    """d = B u / |u| (B = Q or Q T): uniform on the unit sphere of the hull
    (in the metric that makes ``T`` whitening)."""
    n, D = B.shape
    nu = 0.0
    for k in range(D):
        nu += u[k] * u[k]
    inv = 1.0 / math.sqrt(nu)
    for j in range(n):
        s = 0.0
        for k in range(D):
            s += B[j, k] * u[k]
        d[j] = s * inv


@njit(cache=True, nogil=True)
def _direction_projector(P, g, d):
    """d = P g / |P g| with the orthogonal projector P onto the hull."""
    n = P.shape[0]
    for j in range(n):
        s = 0.0
        for k in range(n):
            s += P[j, k] * g[k]
        d[j] = s
    _normalize(d)


@njit(cache=True, nogil=True)
def _project_dense(x, x0, Q):
    """x <- x0 + Q Q^T (x - x0) in float64 in place (no clipping); returns max |correction|."""
    n, D = Q.shape
    y = np.zeros(D)
    for j in range(n):
        r = x[j] - x0[j]
        if r != 0.0:
            for k in range(D):
                y[k] += Q[j, k] * r
    corr = 0.0
    for j in range(n):
        s = x0[j]
        for k in range(D):
            s += Q[j, k] * y[k]
        c = abs(s - x[j])
        if c > corr:
            corr = c
        x[j] = s
    return corr


@njit(cache=True, nogil=True)
def billiard_trajectories(x, z, thin, out, stats, c, gtrace, ell, cap, resync_every,
                          dir_mode, sparse_reflect, sparse_resync, dense_arrays, sparse_arrays):
    """Run ``z.shape[0]`` trajectories from ``x`` (in place), on any route.

    Parameters
    ----------
    x : (n,) float64, modified in place
    z : (k, D + 2) or (k, n + 2) float64
        Standard normals, one row per trajectory (``n + 2`` columns with
        projector directions: ``dir_mode`` 1 or 2).
    thin : int
        Every ``thin``-th iterate is written to ``out``.
    out : (k // thin, n) float64
    stats : (N_STATS,) float64, accumulated in place
    c : (n,) float64
        Centre of the tuning trace ``g = |x - c|^2``.
    gtrace : (k,) or (0,) float64
        Receives ``g`` after each trajectory (skipped if empty).
    ell : float
        Mean trajectory length (in the whitened metric).
    cap : int
        Maximal number of bounces; a capped trajectory is restored to its
        start (volesti's ``BilliardWalk::apply``).
    resync_every : int
        Mean period of the re-synchronisation onto the hull (0: never).
    dir_mode : int
        How a direction is drawn: ``DIR_BASIS`` (0) ``d = B u / |u|``,
        ``DIR_PROJECTOR`` (1) ``d = P g / |P g|`` with the dense ``P``,
        ``DIR_SPARSE`` (2) ``d = P g / |P g|`` by one sparse solve.
    sparse_reflect : bool
        Facet normals ``P e_i`` by one sparse solve per bounce (the sparse
        route) instead of row ``i`` of the dense ``P``.
    sparse_resync : bool
        Re-syncs by one sparse solve instead of the basis ``Q``.
    dense_arrays : tuple
        ``(B (n, D), P (n, n) float64 or float32, diag P (n,), Q (n, D),
        x0 (n,))``: direction map ``Q`` or ``Q T``, metric projector
        ``B B^T``, its diagonal in float64, and the orthonormal hull basis and
        a hull point for the float64 re-sync (empty where unused).
    sparse_arrays : tuple
        :attr:`SparseProjector.arrays` (empty where unused).

    Returns
    -------
    int
        Number of iterates written to ``out``.
    """
    B, P, pdiag, Q, x0 = dense_arrays
    m = sparse_arrays[3].shape[0]
    n = x.shape[0]
    ncol = z.shape[1] - 2
    d = np.empty(n)
    xstart = np.empty(n)
    prow = np.empty(n)
    rate = np.empty(HIT_BLOCK)
    r, work, w = np.empty(m), np.empty(m), np.empty(m)
    window = _TWO_PI / resync_every if resync_every > 0 else -1.0
    k_out = 0
    for it in range(z.shape[0]):
        zr = z[it]
        _draw_direction(zr[:ncol], dir_mode, B, P, sparse_arrays, d, r, work, w)
        a = zr[ncol]
        b = zr[ncol + 1]
        xstart[:] = x
        length, nb, capped = _bounce(x, d, ell * 0.5 * (a * a + b * b), cap, sparse_reflect, P, pdiag,
                                     sparse_arrays, prow, rate, r, work, w, stats)
        if capped:
            x[:] = xstart
            stats[2] += 1.0
        else:
            for j in range(n):
                x[j] += length * d[j]
            _clip_negatives(x, stats)
        stats[0] += 1.0
        stats[1] += nb
        if window > 0.0 and math.atan2(b, a) + math.pi < window:
            _resync(x, sparse_resync, Q, x0, sparse_arrays, r, work, w, stats)
        if gtrace.shape[0] > 0:
            g = 0.0
            for j in range(n):
                g += (x[j] - c[j]) ** 2
            gtrace[it] = g
        if (it + 1) % thin == 0:
            out[k_out] = x
            k_out += 1
    return k_out


@njit(cache=True, nogil=True)
def _draw_direction(u, dir_mode, B, P, sparse_arrays, d, r, work, w):
    """d <- the unit direction of the normals ``u`` (``dir_mode``, see :func:`billiard_trajectories`)."""
    if dir_mode == DIR_SPARSE:
        Mp, Mi, Mx, _, Lp, Li, Lx, Up, Ui, Ux, perm_r, perm_c = sparse_arrays
        project_sparse(Mp, Mi, Mx, Lp, Li, Lx, Up, Ui, Ux, perm_r, perm_c, u, d, r, work, w)
        _normalize(d)
    elif dir_mode == DIR_PROJECTOR:
        _direction_projector(P, u, d)
    else:
        _direction_basis(B, u, d)


@njit(cache=True, nogil=True)
def _bounce(x, d, length, cap, sparse_reflect, P, pdiag, sparse_arrays, prow, rate, r, work, w, stats):
    """Follow ``d`` from ``x`` for ``length``, reflecting off the facets met (in place).

    Stops before the last straight piece; returns ``(length left, bounces,
    capped)``, ``capped`` when ``cap`` bounces did not suffice (``x`` is then
    wherever the last bounce left it).
    """
    Mp, Mi, Mx, _, Lp, Li, Lx, Up, Ui, Ux, perm_r, perm_c = sparse_arrays
    tmin, imin = _reflect(x, d, d, 0.0, 0.0, -1, stats, rate)
    nb = 0
    while not length <= tmin:
        if nb >= cap:
            return length, nb, True
        if sparse_reflect:
            normal_sparse(imin, Mp, Mi, Mx, Lp, Li, Lx, Up, Ui, Ux, perm_r, perm_c, r, work, w, prow)
            coef = 2.0 * d[imin] / prow[imin]
            length -= tmin
            tmin, imin = _reflect(x, d, prow, coef, tmin, imin, stats, rate)
        else:
            coef = 2.0 * d[imin] / pdiag[imin]
            length -= tmin
            tmin, imin = _reflect(x, d, P[imin], coef, tmin, imin, stats, rate)
        nb += 1
    return length, nb, False


@njit(cache=True, nogil=True)
def _resync(x, sparse_resync, Q, x0, sparse_arrays, r, work, w, stats):
    """Re-project ``x`` onto the hull (one sparse solve, or the basis ``Q``) and clip; counted."""
    if sparse_resync:
        Mp, Mi, Mx, bvec, Lp, Li, Lx, Up, Ui, Ux, perm_r, perm_c = sparse_arrays
        corr = resync_sparse(x, Mp, Mi, Mx, bvec, Lp, Li, Lx, Up, Ui, Ux, perm_r, perm_c, r, work, w)
    else:
        corr = _project_dense(x, x0, Q)
    _clip_negatives(x, stats)
    stats[5] += 1.0
    if corr > stats[6]:
        stats[6] = corr


# The driver rebuilds a kernel per chain and phase: the O(n^2 D) products are
# cached per geometry object (frozen, identity-hashed; entries die with it;
# a worker process keeps the geometry it last received, see geometry.py).
_CACHE: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()
_BUILD_LOCK = threading.RLock()


def release_arrays(geom) -> None:
    """Drop the dense projectors (and radii) cached for ``geom`` (their memory is freed
    once no kernel holds them)."""
    with _BUILD_LOCK:
        _CACHE.pop(geom, None)


def dense_bytes(geom, p_dtype: str = "float64") -> tuple[float, float]:
    """``(bytes of P, peak bytes of building it)`` for the dense route of ``geom``.

    With a basis ``P = W W^T`` is formed in float64 from a copy of ``W``
    (and cast for float32); without one it is filled by blocks of columns
    ``e_j - M^T (M M^T)^{-1} M e_j`` (:data:`P_BLOCK_DOUBLES` per block).
    """
    n = geom.n_free
    item = 4.0 if p_dtype == "float32" else 8.0
    p = item * n * n
    if geom.Q is not None:
        return p, 8.0 * n * n + (p if p_dtype == "float32" else 0.0) + 8.0 * n * geom.D
    m = geom.A_red.shape[0]
    return p, p + 8.0 * 2 * p_block(n, m) * (n + m) * build_threads()


def build_threads() -> int:
    """Threads that build a dense ``P`` from the sparse factor: the cores this
    process may use, at most :data:`MAX_BUILD_THREADS` (the solves release the GIL)."""
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cores = os.cpu_count() or 1
    return max(1, min(MAX_BUILD_THREADS, cores))


def p_block(n: int, m: int) -> int:
    """Columns of ``P`` per block when it is built from the sparse factor."""
    return int(max(1, min(n, P_BLOCK_DOUBLES // max(1, 2 * (n + m)))))


def dense_route_arrays(geom, p_dtype):
    """(W, P = W W^T, diag P, build seconds) of a geometry, cached per geometry and dtype.

    Without a basis ``W`` is empty and ``P`` comes from the sparse factor
    (:func:`_projector_from_factor`).
    """
    key = ("dense", p_dtype)
    with _BUILD_LOCK:   # chains running as threads build one P between them
        entry = _CACHE.setdefault(geom, {})
        if key not in entry:
            entry[key] = _build_dense(geom, p_dtype)
    return entry[key]


def _build_dense(geom, p_dtype):
    """(W, P, diag P, seconds) of :func:`dense_route_arrays`, built now."""
    t0 = time.perf_counter()
    if geom.Q is None:
        W = _NO_ROWS
        P, pdiag = _projector_from_factor(geom, p_dtype)
    else:
        W = np.ascontiguousarray(geom.W, dtype=np.float64)
        pdiag = np.einsum("ij,ij->i", W, W)
        # a coordinate constant on the hull (P_ii ~ 0, only round-off left in
        # its row) can never be hit: zero its row so that d_i == 0 exactly.
        fixed = pdiag <= 1e-24 * max(1.0, float(np.max(pdiag)))
        if np.any(fixed):
            W = W.copy()
            W[fixed] = 0.0
            pdiag[fixed] = 1.0
        P = np.ascontiguousarray(W @ W.T, dtype=np.float32 if p_dtype == "float32" else np.float64)
    for a in (W, P, pdiag):
        a.setflags(write=False)
    return W, P, pdiag, time.perf_counter() - t0


def _projector_from_factor(geom, p_dtype):
    """``P = I - M^T (M M^T)^{-1} M`` dense, by blocks of columns, without a basis.

    Column ``j`` is ``e_j - M^T w_j`` with ``(M M^T) w_j = M e_j``: ``k``
    right-hand sides per block (:func:`polytope.sampling.geometry.solve_many`
    on the geometry's factor); ``P`` is symmetric, so each block is stored as
    rows (contiguous).  Rows and columns of coordinates constant on the hull
    (``P_ii`` at round-off) are zeroed, as the basis route does.

    Returns
    -------
    P : (n, n) float64 or float32
    pdiag : (n,) float64
    """
    fac = geom.projector
    M = sp.csc_array(geom.A_red, dtype=np.float64)
    MT = sp.csr_array(M.T)
    m, n = M.shape
    k = p_block(n, m)
    P = np.empty((n, n), dtype=np.float32 if p_dtype == "float32" else np.float64)
    pdiag = np.empty(n)

    def fill(starts):
        for j0 in starts:
            j1 = min(n, j0 + k)
            Y = solve_many(fac, M[:, j0:j1].toarray())
            blk = -(MT @ Y)                               # (n, j1 - j0)
            cols = np.arange(j1 - j0)
            blk[j0 + cols, cols] += 1.0
            pdiag[j0:j1] = blk[j0 + cols, cols]
            P[j0:j1] = blk.T

    starts = list(range(0, n, k))
    nt = min(build_threads(), len(starts))
    if nt == 1:
        fill(starts)
    else:   # disjoint rows per thread; the sparse solves release the GIL
        with ThreadPoolExecutor(nt) as pool:
            list(pool.map(fill, [starts[i::nt] for i in range(nt)]))
    fixed = pdiag <= 1e-24 * max(1.0, float(np.max(pdiag)))
    if np.any(fixed):
        P[fixed, :] = 0.0
        P[:, fixed] = 0.0
        pdiag[fixed] = 1.0
    return P, pdiag


def _radius_in_metric(center, pdiag):
    """Distance of ``center`` to the nearest facet in the metric of ``W``."""
    ok = pdiag > 0.0
    if not np.any(ok):
        return 0.0
    return float(np.min(center[ok] / np.sqrt(pdiag[ok])))


def _rounded_radius(geom, pdiag):
    """Inscribed radius of the polytope in the metric of a rounding map, cached per geometry.

    The Chebyshev LP ``max r  s.t.  x in hull, x_i >= r |W_i|`` with ``W = Q T``
    (the distance of x to facet i in rounded coordinates is ``x_i / |W_i|``).
    The original Chebyshev centre is a poor stand-in: where the centre of the
    unrounded body is not unique (a slab), the LP returns a point at an end
    of its optimal set, whose distance to the nearest facet in the rounded
    metric can be orders of magnitude below the rounded body's inradius, and
    the trajectories (length ``m r sqrt(D)``) would be that much too short.
    Falls back to the distance of the original centre if the LP fails.
    """
    with _BUILD_LOCK:
        return _rounded_radius_locked(geom, pdiag)


def _rounded_radius_locked(geom, pdiag):
    from polytope.hull import chebyshev_lp
    from polytope.lp import LPStatus

    entry = _CACHE.setdefault(geom, {})
    if "rounded_radius" not in entry:
        r0 = _radius_in_metric(np.asarray(geom.center), pdiag)
        w = np.sqrt(np.where(pdiag > 1e-24 * max(1.0, float(np.max(pdiag))), pdiag, 0.0))
        s = float(geom.scale)
        lp = chebyshev_lp(geom.A_red, np.asarray(geom.b_red) / s, w, None, "highs")
        r = r0
        if lp.status is LPStatus.OPTIMAL and lp.x is not None:
            r = max(r0, float(lp.x[-1]) * s)
        entry["rounded_radius"] = r
    return entry["rounded_radius"]


def _check_option_values(o: dict) -> float:
    """Validate the billiard options (named in the messages); return ``m``."""
    try:
        m = float(o["m"])
    except (TypeError, ValueError) as e:
        raise SamplingError(f"billiard: option m must be a positive number, got {o['m']!r}") from e
    if not (np.isfinite(m) and m > 0):
        raise SamplingError(f"billiard: option m must be a positive number, got {o['m']!r}")
    if o["route"] not in ("auto", "dense", "sparse"):
        raise SamplingError(f"billiard: option route must be 'auto', 'dense' or 'sparse', got {o['route']!r}")
    if o["p_dtype"] not in ("auto", "float64", "float32"):
        raise SamplingError(f"billiard: option p_dtype must be 'auto', 'float64' or 'float32', got {o['p_dtype']!r}")
    if o["direction"] not in ("auto",) + tuple(_DIR_MODES):
        raise SamplingError("billiard: option direction must be 'auto', 'basis', 'projector' or 'sparse', "
                            f"got {o['direction']!r}")
    re = o["resync_every"]
    if not (re is None or (isinstance(re, (int, np.integer)) and re >= 0)):
        raise SamplingError(f"billiard: option resync_every must be None or an int >= 0, got {re!r}")
    return m


def resolve_route(geom, route: str = "auto", direction: str = "auto",
                  p_dtype: str = "auto", copies: int = 1) -> tuple[str, str, str]:
    """The billiard route, direction mode and projector storage ``geom`` gets.

    ``route="auto"`` is ``"dense"`` when a dense ``P`` and its build fit the
    memory limit (:func:`polytope.memory.fits`): in float64 when it is
    within ``DENSE_MAX_BYTES``, else in float32 (``p_dtype="auto"``); else
    ``"sparse"``.  ``route="dense"`` that does not fit raises.
    ``direction="auto"`` is ``"basis"`` with a basis, else ``"sparse"`` (the
    hybrid: dense reflections, sparse directions); the sparse route always
    draws ``"sparse"`` directions.  ``copies``: processes that each hold
    their own ``P`` (worker processes; chains run as threads share one).

    Returns
    -------
    (route, direction, p_dtype) : (str, str, str)
        ``p_dtype`` is ``"float64"`` on the sparse route (no dense array).

    Raises
    ------
    MemoryLimitError
        ``route="dense"`` and the build of ``P`` exceeds the memory limit.
    SamplingError
        ``direction="basis"`` without a basis, or ``"projector"`` with rounding.
    """
    n = geom.n_free
    copies = max(1, int(copies))

    def need(dtype):
        p_bytes, build = dense_bytes(geom, dtype)
        return p_bytes, build + (copies - 1) * p_bytes

    if p_dtype == "auto":
        p64, need64 = need("float64")
        p_dtype = "float64" if p64 <= DENSE_MAX_BYTES and memory.fits(need64) else "float32"
    if route == "auto":
        route = "dense" if memory.fits(need(p_dtype)[1]) else "sparse"
    elif route == "dense":
        each = f", one per process x {copies}" if copies > 1 else ""
        memory.check_fits(f"billiard route 'dense': the projector P ({n} x {n}, {p_dtype}{each}) and its build",
                          need(p_dtype)[1], hint="route='sparse' needs no dense array (one sparse solve per "
                                                 "bounce), route='auto' falls back to it")
    if route == "sparse":
        return route, "sparse", "float64"
    if direction == "auto":
        direction = "basis" if geom.Q is not None else "sparse"
    if direction == "basis" and geom.Q is None:
        geom.require_basis("billiard: direction='basis'")
    if direction == "projector" and geom.T is not None:
        raise SamplingError("billiard: direction='projector' needs T = None (no rounding)")
    return route, direction, p_dtype


@register_kernel
class BilliardKernel(Kernel):
    """Billiard walk (see the module docstring for the algorithm and options).

    Parameters
    ----------
    geom : SamplerGeometry
        Uses ``W (n_free, D)``, ``Q``, ``x0``, ``T``, ``r_cheb``, ``center``
        (a geometry without a basis, ``Q = None``, works: see ``route``);
        on the sparse route and for sparse directions ``geom.projector``.
    m : float, default 4
        Trajectory-length multiplier: mean length ``m r sqrt(D)``.
    tune : bool, default True
        Tune ``m`` in burn-in (:meth:`adapt`); frozen afterwards.
    max_bounces : int or None
        Bounce cap per trajectory (default ``50 D``).
    resync_every : int or None
        Mean number of trajectories between float64 re-syncs onto the hull
        (0: never); None: 16 with a float64 projector, 1 (every trajectory's
        end point) with a float32 one.
    route : {"auto", "dense", "sparse"}
        ``"dense"`` stores the ``n x n`` projector (from ``W`` or, without
        a basis, from the sparse factor); ``"sparse"`` one sparse solve per
        bounce; ``"auto"`` (:func:`resolve_route`): dense if ``P`` fits the
        memory limit, else sparse.
    p_dtype : {"auto", "float64", "float32"}
        Storage of the dense ``P`` used by the reflections; ``"auto"``:
        float64 up to ``DENSE_MAX_BYTES`` (2 GB), else float32.
    direction : {"auto", "basis", "projector", "sparse"}
        Dense route: ``d = W u / |u|`` (O(n D), ``"auto"`` with a basis),
        ``d = P g / |P g|`` by the dense ``P`` (O(n^2)) or by one sparse
        solve (O(nnz of the factor), ``"auto"`` without a basis: the hybrid
        route).  ``"projector"`` and ``"sparse"`` consume the random stream
        as the sparse route does and need ``T = None``.

    Raises
    ------
    SamplingError
        On bad option values (the message names the option and the value).
    MemoryLimitError
        ``route="dense"`` whose projector does not fit the memory limit.
    """

    name = "billiard"
    needs_basis = False
    threads = True
    diagonal_metric = True
    option_defaults = {"m": 4.0, "tune": True, "max_bounces": None, "resync_every": None,
                       "route": "auto", "p_dtype": "auto", "direction": "auto"}

    @classmethod
    def prepare(cls, geom, options, processes=1):
        """Options with ``route`` and ``direction`` resolved (:func:`resolve_route`).

        The driver calls this once, before any chain moves, so that every
        chain (and every worker process) runs the same route, and a
        continued chain keeps it; ``processes`` hold one dense ``P`` each.
        """
        o = {**cls.option_defaults, **options}
        _check_option_values(o)
        route, direction, p_dtype = resolve_route(geom.scaled, o["route"], o["direction"], o["p_dtype"],
                                                  copies=processes)
        return {**options, "route": route, "direction": direction, "p_dtype": p_dtype}

    def __init__(self, geom, **options):
        super().__init__(geom, **options)
        # a diagonal metric (the Dikin rounding without a basis): the walk runs in
        # y = x / s on the scaled polytope, whose geometry replaces geom here
        self._s = None if geom.metric is None else np.ascontiguousarray(geom.metric, dtype=np.float64)
        if self._s is not None:
            with _BUILD_LOCK:
                self.geom = geom = geom.scaled
        o = self.options
        self.m = _check_option_values(o)
        n, D = geom.n_free, geom.D
        if D < 1:
            raise SamplingError(f"billiard: needs dim >= 1, got dim {D}")
        self.route, direction, p_dtype = resolve_route(geom, o["route"], o["direction"], o["p_dtype"])
        o["route"], o["direction"], o["p_dtype"] = self.route, direction, p_dtype
        # float32 normals move the direction off the hull at their round-off:
        # every trajectory's end point is re-projected in float64 by default
        re = o["resync_every"]
        self.resync_every = int(re) if re is not None else (1 if p_dtype == "float32" else RESYNC_EVERY)
        cap = o["max_bounces"]
        if cap is None:
            cap = 50 * D
        if not (isinstance(cap, (int, np.integer)) and cap >= 1):
            raise SamplingError(f"billiard: option max_bounces must be an int >= 1, got {cap!r}")
        self.cap = int(cap)
        self._center = np.ascontiguousarray(geom.center, dtype=np.float64)
        self._dir_mode = _DIR_MODES[direction]
        self._ncol = D if self._dir_mode == DIR_BASIS else n
        self.p_build_time = 0.0
        if self.route == "dense":
            self._setup_dense(p_dtype)
        else:
            self._setup_sparse()
        if not (np.isfinite(self.radius) and self.radius > 0):
            raise SamplingError(f"billiard: inscribed radius must be > 0, got {self.radius!r} (flat polytope?)")
        self.ell = self.m * self.radius * math.sqrt(D)
        self._report_build = self.p_build_time
        # burn-in tuning state (not part of the Markov chain)
        self._tuning = bool(o["tune"])
        self._scores: dict[float, list[float]] = {}
        self._g_c = self._center.copy()
        self._g_n = 0
        self._block_g: list[np.ndarray] = []
        self._block_cost = 0.0
        self._block_traj = 0.0

    def _setup_dense(self, p_dtype):
        geom = self.geom
        with _BUILD_LOCK:
            built = ("dense", p_dtype) not in _CACHE.get(geom, {})
            W, P, pdiag, seconds = dense_route_arrays(geom, p_dtype)
        self.p_build_time = seconds if built else 0.0
        if geom.Q is None:
            self._dense = (W, P, pdiag, _NO_ROWS, _NO_VALUES)
        else:
            self._dense = (W, P, pdiag, np.ascontiguousarray(geom.Q, dtype=np.float64),
                           np.ascontiguousarray(geom.x0, dtype=np.float64))
        # sparse directions (hybrid) and x-space re-syncs use the factor
        self._sparse = self._factor() if (self._dir_mode == DIR_SPARSE or geom.Q is None) else None
        self.radius = float(geom.r_cheb) if geom.T is None else _rounded_radius(geom, pdiag)

    def _setup_sparse(self):
        geom = self.geom
        if geom.T is not None:
            raise SamplingError("billiard: the sparse route does not support rounding (T must be None)")
        if geom.A_red is None or geom.b_red is None:
            raise SamplingError("billiard: the sparse route needs geom.A_red and geom.b_red")
        self._dense = _NO_DENSE
        self._sparse = self._factor()
        self.radius = float(geom.r_cheb)

    def _factor(self):
        """The geometry's sparse factor (its build time counted if made here)."""
        geom = self.geom
        with _BUILD_LOCK:
            made = geom.factor is None and "projector" not in geom.__dict__
            t0 = time.perf_counter()
            fac = geom.projector
        if made:
            self.p_build_time += time.perf_counter() - t0
        if fac.n != geom.n_free:
            raise SamplingError(f"billiard: A_red has {fac.n} columns, expected n_free = {geom.n_free}")
        return fac

    @property
    def route_label(self) -> str:
        """``"dense"``, ``"hybrid"`` (dense reflections, sparse directions) or ``"sparse"``."""
        if self.route == "dense" and self._dir_mode == DIR_SPARSE:
            return "hybrid"
        return self.route

    # -------------------------------------------------------------- contract
    def run(self, x, n_out, thin, rng, out, state=None):
        """Advance one chain by ``n_out * thin`` trajectories (see :class:`Kernel`).

        The walk keeps no per-chain counters (``state`` is not used).

        Returns
        -------
        dict
            ``steps`` (trajectories), ``bounces``, ``capped``, ``clipped``,
            ``max_clip``, ``resyncs``, ``max_resync`` (the two ``max_*`` are
            maxima over this call; the tuned ``m`` is in :attr:`params`),
            ``billiard_route`` (:attr:`route_label`) and ``p_build_time``
            (seconds this kernel spent building its projector or factor,
            reported by its first call only).
        """
        n_out, thin = int(n_out), int(thin)
        if n_out < 0 or thin < 1:
            raise SamplingError(f"billiard.run: need n_out >= 0 and thin >= 1, got n_out={n_out}, thin={thin}")
        n = self.geom.n_free
        if x.shape != (n,) or out.shape[0] < n_out or out.shape[1:] != (n,):
            raise SamplingError(f"billiard.run: x must be ({n},) and out (>= {n_out}, {n}); got {x.shape}, {out.shape}")
        xc = np.ascontiguousarray(x, dtype=np.float64)
        if xc is x and not x.flags.writeable:
            raise SamplingError("billiard.run: x must be writeable")
        if self._s is not None:
            xc = xc / self._s                    # y = x / s: the walk's coordinates
        stats = np.zeros(N_STATS)
        ncol = self._ncol
        per_block = max(1, _BLOCK_DOUBLES // ((ncol + 2) * thin))
        k_done = 0
        record = self._tuning
        sparse_reflect = self.route == "sparse"
        sparse_resync = sparse_reflect or self.geom.Q is None
        sparse_arrays = self._sparse.arrays if self._sparse is not None else _NO_SPARSE
        while k_done < n_out:
            k = min(per_block, n_out - k_done)
            s0 = stats.copy()
            z = rng.standard_normal((k * thin, ncol + 2))
            g = np.empty(k * thin) if record else np.empty(0)
            dst = out[k_done:k_done + k]
            buf = dst if dst.flags.c_contiguous and dst.dtype == np.float64 else np.empty((k, n))
            billiard_trajectories(xc, z, thin, buf, stats, self._g_c, g, self.ell, self.cap,
                                  self.resync_every, self._dir_mode, sparse_reflect,
                                  sparse_resync, self._dense, sparse_arrays)
            if record:
                self._record(g, stats - s0, buf)
            if self._s is not None:
                buf *= self._s
            if buf is not dst:
                dst[...] = buf
            k_done += k
        if self._s is not None:
            x[...] = xc * self._s
        elif xc is not x:
            x[...] = xc
        built, self._report_build = self._report_build, 0.0
        return {"steps": int(stats[0]), "bounces": int(stats[1]), "capped": int(stats[2]),
                "clipped": int(stats[3]), "max_clip": float(stats[4]), "resyncs": int(stats[5]),
                "max_resync": float(stats[6]), "billiard_route": self.route_label, "p_build_time": built}

    # --------------------------------------------------------------- tuning
    def _costs(self):
        """Modelled (direction, bounce) costs: dense ``(n ncol, BOUNCE_COST n)``,
        with sparse directions ``(nnz(L + U) + 2 nnz(M) + 2 n, BOUNCE_COST n)``
        (one multiply-add per stored entry); sparse: one solve each, ``(1, 1)``."""
        if self.route == "sparse":
            return 1.0, 1.0
        n = float(self.geom.n_free)
        if self._dir_mode == DIR_SPARSE:
            f = self._sparse
            return float(f.nnz_factor + 2 * f.Mx.shape[0]) + 2.0 * n, BOUNCE_COST * n
        return n * self._ncol, BOUNCE_COST * n

    def _record(self, g, stats, samples):
        # squared jumps of g between consecutive trajectories of this block
        if g.size >= 2:
            self._block_g.append(np.diff(g) ** 2)
        c_dir, c_bounce = self._costs()
        self._block_cost += stats[0] * c_dir + stats[1] * c_bounce
        self._block_traj += stats[0]
        # running centre of g: mean of the burn-in samples
        if samples.shape[0]:
            k = samples.shape[0]
            self._g_c = (self._g_c * self._g_n + samples.sum(axis=0)) / (self._g_n + k)
            self._g_n += k

    def adapt(self, counters, fraction, state=None):
        """Burn-in tuning of ``m`` (see module docstring); frozen once done."""
        if not self._tuning:
            return
        if fraction < TUNE_WARMUP:
            # the start of burn-in is a transient (g drifts): its jumps are
            # not those of the stationary chain, so they are not scored
            self._block_g, self._block_cost, self._block_traj = [], 0.0, 0.0
            return
        jumps = np.concatenate(self._block_g) if self._block_g else np.empty(0)
        if jumps.size >= 1 and self._block_cost > 0:
            # cost per trajectory of this block, and jump per cost
            score = float(jumps.mean()) / (self._block_cost / self._block_traj)
            self._scores.setdefault(self.m, []).append(score)
        self._block_g, self._block_cost, self._block_traj = [], 0.0, 0.0
        untried = [c for c in TUNE_GRID if c not in self._scores]
        if fraction >= 0.5 and not untried:
            best = max(self._scores, key=lambda c: float(np.mean(self._scores[c])))
            self._set_m(best)
            self._tuning = False
        elif fraction >= 1.0:
            # this burn-in phase ended before every candidate was measured
            # (e.g. the driver's short pilot-rounding phases): back to the
            # default m, and `params` keeps tuning on for the next phase.
            self._set_m(float(self.options["m"]))
        else:
            self._set_m(untried[0] if untried else
                        max(self._scores, key=lambda c: float(np.mean(self._scores[c]))))

    def _set_m(self, m):
        self.m = float(m)
        self.ell = self.m * self.radius * math.sqrt(self.geom.D)

    @property
    def params(self):
        """Options that rebuild this kernel exactly.

        After a completed tuning: the tuned ``m`` with tuning off.  If tuning
        is still on (burn-in phase too short): the original options, so that
        the next burn-in phase tunes afresh and a production run uses the
        default ``m`` (constant: the chain stays time-homogeneous).
        """
        p = dict(self.options)
        if not self._tuning:
            p["m"] = self.m
            p["tune"] = False
        return p

    @classmethod
    def default_thin(cls, geom):
        """One trajectory per kept sample (a trajectory is ~D bounces)."""
        return 1

    @classmethod
    def cost_per_step(cls, geom):
        """Flops of a trajectory at m = 4: ``n D`` (direction) plus ~``D``
        bounces of ``BOUNCE_COST n`` each."""
        n, D = geom.n_free, geom.D
        return float(n * D * (1.0 + BOUNCE_COST))
