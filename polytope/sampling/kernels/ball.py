"""Ball walk: propose a uniform point of a small ball, accept if inside.

Each step draws ``z ~ N(0, I_{D+1})``; ``u = (z[:D] / |z[:D]|) Phi(z[D])^(1/D)``
is uniform in the unit D-ball, the proposal is ``y = x + delta W u`` and it is
accepted iff ``y >= 0`` (the hull equalities hold by construction).  The
proposal is symmetric, so the uniform distribution is stationary
(Lovasz & Simonovits 1993, doi:10.1002/rsa.3240040402; Kannan, Lovasz &
Simonovits 1997, doi:10.1002/(SICI)1098-2418(199708)11:1<1::AID-RSA1>3.0.CO;2-X).

Step-size rule
--------------
``delta`` (in the units of x, along the rounded directions ``W u``) starts at
``r_cheb / sqrt(D)`` -- a ball of that radius around a typical point stays
mostly inside -- unless given.  During burn-in only (``adapt``), after every
burn-in block it is updated by a Robbins-Monro step on ``log delta`` toward
the acceptance rate ``target_accept`` (default 0.35, within the 0.25-0.5
range where the ball walk's expected squared jump per step is close to
maximal): ``log delta += (a - target) * 2 / sqrt(k)``, ``k`` = block index.
The block index ``k`` is a counter of the chain (``state["adapt_steps"]``);
``delta`` is then frozen (a kernel parameter, stored with the chain state),
so the post-burn-in chain is a time-homogeneous Markov chain.

Random numbers: per step one row of ``rng.standard_normal((steps, D + 1))``,
chunk-invariant; directions ``Z W^T`` are formed as in ``har`` (blocks aligned
to the chain's step counter ``state["steps_done"]``, bit-reproducible).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .base import Kernel, gaussian_direction_chunks, register_kernel

_SQRT1_2 = 1.0 / math.sqrt(2.0)


@njit(cache=True)
def _ball_loop(x, dirs, Z, delta, s0, thin, out, k0):
    """Returns (accepted, outputs written)."""
    c, n = dirs.shape
    D = Z.shape[1] - 1
    acc = 0
    k = k0
    for s in range(c):
        nz = 0.0
        for j in range(D):
            nz += Z[s, j] * Z[s, j]
        u = 0.5 * math.erfc(-Z[s, D] * _SQRT1_2)
        scale = delta * u ** (1.0 / D) / math.sqrt(nz) if nz > 0.0 else 0.0
        ok = True
        for i in range(n):
            if x[i] + scale * dirs[s, i] < 0.0:
                ok = False
                break
        if ok:
            for i in range(n):
                x[i] = x[i] + scale * dirs[s, i]
            acc += 1
        if (s0 + s + 1) % thin == 0:
            for i in range(n):
                out[k, i] = x[i]
            k += 1
    return acc, k


@register_kernel
class BallKernel(Kernel):
    """Ball walk in the (optionally rounded) hull.

    Options
    -------
    delta : float or None
        Ball radius (None: ``r_cheb / sqrt(D)`` then adapted in burn-in).
    target_accept : float
        Acceptance rate the burn-in adaptation aims at.

    State
    -----
    steps_done : int
        Steps of the chain so far (aligns the direction products).
    adapt_steps : int
        Burn-in blocks used for adaptation so far.
    """

    name = "ball"
    option_defaults = {"delta": None, "target_accept": 0.35}
    state_defaults = {"steps_done": 0, "adapt_steps": 0}

    def __init__(self, geom, **options):
        super().__init__(geom, **options)
        if self.options["delta"] is None:
            self.options["delta"] = float(geom.r_cheb) / math.sqrt(max(1, geom.D))
        d = float(self.options["delta"])
        if not (np.isfinite(d) and d > 0):
            from polytope.errors import SamplingError

            raise SamplingError(f"ball: delta must be a positive finite number; got {d!r}")
        self.options["delta"] = d

    def run(self, x, n_out, thin, rng, out, state=None):
        state = self._state(state)
        total = n_out * thin
        g = int(state["steps_done"])
        k = 0
        acc = 0
        delta = float(self.options["delta"])
        for s0, Z, dirs in gaussian_direction_chunks(self.geom.W, total, rng, g):
            a, k = _ball_loop(x, dirs, Z, delta, s0, thin, out, k)
            acc += a
        state["steps_done"] = g + total
        return {"steps": total, "accepted": acc}

    def adapt(self, counters, fraction, state=None):
        state = self._state(state)
        steps = counters.get("steps", 0)
        if not steps:
            return
        a = counters.get("accepted", 0) / steps
        k = int(state["adapt_steps"]) + 1
        state["adapt_steps"] = k
        tgt = float(self.options["target_accept"])
        self.options["delta"] = float(self.options["delta"] * math.exp((a - tgt) * 2.0 / math.sqrt(k)))

    @classmethod
    def cost_per_step(cls, geom):
        return 2.0 * max(1, geom.n_free) * max(1, geom.D)
