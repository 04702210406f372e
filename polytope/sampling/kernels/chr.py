"""Coordinate hit-and-run (CHR) along the columns of ``W = Q T``.

Each step picks a direction ``w_j`` (a column of ``W``, uniformly at random),
computes the chord ``{x + t w_j : x + t w_j >= 0}`` = ``[lo, hi]`` from the
coordinates themselves (the slacks of ``x >= 0``), and moves to a uniform
point of it.  Cost O(n_free) per step: no O(n D) work.

Notes
-----
The uniform distribution on a bounded convex body is stationary for every
hit-and-run kernel with a fixed, symmetric direction distribution; choosing
among ``D`` linearly independent directions makes the chain irreducible
(Smith 1984, doi:10.1287/opre.32.6.1296; coordinate directions: Kaufman &
Smith 1998, doi:10.1287/opre.46.1.84).  ``T`` from a pilot covariance
(``rounding="pilot"``) aligns the directions with the principal axes, which
is what makes CHR mix on elongated force spaces.

Speed.  With ``r_i = x_i / q_i`` the chord is ``lo = -min{r_i : q_i > 0}``,
``hi = -max{r_i : q_i < 0}``.  Since ``x >= +0``, ``r_i`` carries the sign of
``q_i`` (``+0 * negative = -0.0``), so reading the IEEE-754 bit patterns of
``r`` as int64 gives ``hi`` from one *signed* min (negatives order by
magnitude) and ``lo`` from one *unsigned* min (non-negatives first): two
branch-free integer reductions that compile to SIMD, instead of a masked
float min/max that LLVM does not vectorise.  ``1 / q`` is precomputed
(``geom.IWT``, NaN where ``q == 0``: NaN bit patterns sort after every finite
value in both orders, so such coordinates never bound the chord), and the
move of step s is fused with the ratios of step s + 1 (one pass over x).
Coordinates are kept at ``+0.0`` or above (never ``-0.0``), and ``x * (1/q)``
may differ from ``x / q`` in the last bit; the binding coordinate then lands
within round-off of 0 and is set to +0.

Random numbers: per step two doubles from one ``rng.random((steps, 2))``
call (column 0 -> direction index ``floor(u D)``, column 1 -> position on the
chord), so blocks of k and k' steps consume the stream exactly as k + k'.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .base import Kernel, check_status, register_kernel

_IMAX = np.int64(0x7FFFFFFFFFFFFFFF)
_UMAX = np.uint64(0xFFFFFFFFFFFFFFFF)
_UINF = np.uint64(0x7FF0000000000000)  # bits of +inf


@njit(cache=True)
def _chord_bits(si, su):
    mn = _IMAX
    mu = _UMAX
    for i in range(si.shape[0]):
        a = si[i]
        mn = a if a < mn else mn
        b = su[i]
        mu = b if b < mu else mu
    return mn, mu


@njit(cache=True)
def _apply(x, q, t):
    for i in range(x.shape[0]):
        xi = x[i] + t * q[i]
        x[i] = xi if xi > 0.0 else 0.0


@njit(cache=True)
def _move_and_ratios(x, qp, t, inv, s):
    for i in range(x.shape[0]):
        xi = x[i] + t * qp[i]
        xi = xi if xi > 0.0 else 0.0
        x[i] = xi
        s[i] = xi * inv[i]


@njit(cache=True)
def chord(x, q):
    """Chord ``[lo, hi]`` of ``{t : x + t q >= 0}`` (reference implementation).

    A coordinate already (round-off) below zero gives a bound of the wrong
    sign; the chord is then clamped to contain 0 so no step moves further out.
    """
    lo = -np.inf
    hi = np.inf
    for i in range(x.shape[0]):
        qi = q[i]
        if qi > 0.0:
            r = -x[i] / qi
            if r > lo:
                lo = r
        elif qi < 0.0:
            r = -x[i] / qi
            if r < hi:
                hi = r
    if lo > 0.0:
        lo = 0.0
    if hi < 0.0:
        hi = 0.0
    return lo, hi


@njit(cache=True)
def _chr_loop(x, WT, IWT, u, n_out, thin, out, s):
    """``n_out * thin`` CHR steps; returns a status (0 ok, 1 unbounded chord)."""
    D, n = WT.shape
    si = s.view(np.int64)
    su = s.view(np.uint64)
    b = np.empty(2, dtype=np.int64)
    bf = b.view(np.float64)
    bu = b.view(np.uint64)
    for i in range(n):  # -0.0 / round-off negatives -> +0.0 (the sign trick needs x >= +0)
        x[i] = x[i] if x[i] > 0.0 else 0.0
    st = 0
    for k in range(n_out):
        jp = 0
        tp = 0.0
        for _ in range(thin):
            j = int(u[st, 0] * D)
            if j >= D:
                j = D - 1
            _move_and_ratios(x, WT[jp], tp, IWT[j], s)
            mn, mu = _chord_bits(si, su)
            if mn >= 0 or mu >= _UINF:
                return 1
            b[0] = mn
            bu[1] = mu
            hi = -bf[0]
            lo = -bf[1]
            tp = lo + u[st, 1] * (hi - lo)
            jp = j
            st += 1
        _apply(x, WT[jp], tp)
        for i in range(n):
            out[k, i] = x[i]
    return 0


@register_kernel
class CHRKernel(Kernel):
    """Coordinate hit-and-run in the (optionally rounded) hull basis.

    Options
    -------
    max_chunk : int
        Steps per draw of random numbers (memory only; results do not depend
        on it).
    """

    name = "chr"
    option_defaults = {"max_chunk": 1 << 16}

    def __init__(self, geom, **options):
        super().__init__(geom, **options)
        self._s = np.empty(geom.n_free)

    def run(self, x, n_out, thin, rng, out, state=None):
        WT, IWT = self.geom.WT, self.geom.IWT
        per = max(1, int(self.options["max_chunk"]) // max(1, thin))
        done = 0
        while done < n_out:
            k = min(per, n_out - done)
            u = rng.random((k * thin, 2))
            st = _chr_loop(x, WT, IWT, u, k, thin, out[done:done + k], self._s)
            check_status(st, "chr")
            done += k
        return {"steps": n_out * thin}

    @classmethod
    def cost_per_step(cls, geom):
        return 2.0 * max(1, geom.n_free)
