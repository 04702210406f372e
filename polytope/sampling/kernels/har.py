"""Hit-and-run (HAR) along uniformly random directions of the hull.

Each step draws ``u ~ N(0, I_D)``, sets ``d = W u`` (``W = Q T``; isotropic in
the hull, or in the rounded coordinates when ``T`` is given), computes the
chord ``{t : x + t d >= 0} = [lo, hi]`` and moves to a uniform point of it
(Smith 1984, doi:10.1287/opre.32.6.1296; Lovasz & Vempala 2006,
doi:10.1137/S009753970544727X for its mixing time).

Forming ``d`` costs O(n D) per step (inherent: a random direction of a
D-dimensional subspace of R^n); directions of a chunk of steps are formed by
matrix products ``Z W^T`` (BLAS-3) of exactly ``DIRECTION_BLOCK`` rows aligned
to the chain's step counter (``state["steps_done"]``, part of the chain
state), so that they are bit-identical however the run is chunked; the chords
and moves run in a compiled loop.

Random numbers: per step one row of ``rng.standard_normal((steps, D + 1))``:
``z[:D]`` the direction, ``Phi(z[D])`` (uniform) the position on the chord,
so blocks of k and k' steps consume the stream exactly as k + k'.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .base import Kernel, check_status, gaussian_direction_chunks, register_kernel
from .chr import chord

_SQRT1_2 = 1.0 / math.sqrt(2.0)


@njit(cache=True)
def _har_loop(x, dirs, z_last, s0, thin, out, k0):
    """Steps along rows of ``dirs``; returns (status, number of outputs written)."""
    c, n = dirs.shape
    k = k0
    for s in range(c):
        lo, hi = chord(x, dirs[s])
        if not (lo > -np.inf and hi < np.inf):
            return 1, k
        u = 0.5 * math.erfc(-z_last[s] * _SQRT1_2)
        t = lo + u * (hi - lo)
        for i in range(n):
            xi = x[i] + t * dirs[s, i]
            x[i] = xi if xi > 0.0 else 0.0
        if (s0 + s + 1) % thin == 0:
            for i in range(n):
                out[k, i] = x[i]
            k += 1
    return 0, k


@register_kernel
class HARKernel(Kernel):
    """Hit-and-run with Gaussian directions ``d = W u`` (isotropic in the rounded hull)."""

    name = "har"
    state_defaults = {"steps_done": 0}

    def run(self, x, n_out, thin, rng, out, state=None):
        state = self._state(state)
        D = self.geom.D
        total = n_out * thin
        g = int(state["steps_done"])
        k = 0
        for s0, Z, dirs in gaussian_direction_chunks(self.geom.W, total, rng, g):
            st, k = _har_loop(x, dirs, np.ascontiguousarray(Z[:, D]), s0, thin, out, k)
            check_status(st, "har")
        state["steps_done"] = g + total
        return {"steps": total}

    @classmethod
    def cost_per_step(cls, geom):
        return 2.0 * max(1, geom.n_free) * max(1, geom.D)
