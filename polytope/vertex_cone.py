r"""How far below an optimal vertex a polytope stays its tangent cone: the gap to the next vertex.

For ``P = {x >= 0 : A x = b}``, a vertex ``v`` that uniquely maximises
``c . x`` and its zero set ``Z = {j : v_j = 0}``, the tangent cone of P at v
is ``T = {d : A d = 0, d_Z >= 0}`` and its slice ``T_1 = T cap {c . d = -1}``
is bounded (v is the unique maximiser). The slice of P at ``c . x =
c . v - delta`` is ``v + delta T_1`` intersected with ``{x_S >= 0}`` (``S``
the support of v), so it *is* the scaled cone slice exactly while

    delta <= gap = min_{i in S} v_i / max(0, -m_i),   m_i = min {d_i : d in T_1},

and not beyond: at ``delta = gap`` an edge of the cone reaches a facet
``x_i = 0``, a vertex of P (the second best, necessarily adjacent to v).
The ``|S|`` minimisations share their feasible set and run warm-started in
one HiGHS model. Degenerate vertices (``|S|`` below the rank of A) need no
special care: the cone is defined by the zero set, not by a basis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from . import highs
from .errors import LPError

__all__ = ["VertexConeGap", "vertex_cone_gap"]

#: A coordinate of ``v`` at or below this (relative to ``max |v|``) is in the zero set.
ZERO_RTOL = 1e-9
#: HiGHS options of the cone-slice LPs: its default feasibility tolerances (1e-7), which
#: bound the gap's relative error by about that much; the geometry LPs' 1e-9 is not met on
#: the long slices of a nearly flat optimum (N = 1024), where it ends without a feasible point.
LP_OPTIONS = {"primal_feasibility_tolerance": 1e-7, "dual_feasibility_tolerance": 1e-7}
#: Smallest objective decrease the cone slice is solved at (see :func:`_cone_minima`).
MIN_SCALE = 1e-12


@dataclass(frozen=True)
class VertexConeGap:
    """Result of :func:`vertex_cone_gap`.

    Attributes
    ----------
    gap : float
        Largest decrease of ``c . x`` below ``c . v`` over which the slice of P
        is the scaled slice of v's tangent cone (the objective gap to the next
        vertex).
    limiting : int
        Coordinate ``i`` of the support that reaches zero first.
    m : (|S|,) float
        ``min d_i`` over the unit cone slice, for each coordinate of the support.
    support : (|S|,) int
        The support of ``v``.
    n_lp : int
        LPs solved.
    """

    gap: float
    limiting: int
    m: np.ndarray
    support: np.ndarray
    n_lp: int


def vertex_cone_gap(A, b, c, v, *, zero_rtol: float = ZERO_RTOL) -> VertexConeGap:
    """The objective gap below which ``{x >= 0 : A x = b}`` near its optimal vertex ``v`` is v's tangent cone.

    Parameters
    ----------
    A : (m, n) sparse or dense
    b : (m,) float
        ``v`` must satisfy ``A v = b`` (it is not re-checked beyond its sign).
    c : (n,) float
        Objective, maximised uniquely at ``v``.
    v : (n,) float
        The optimal vertex, ``v >= 0`` (coordinates below ``zero_rtol max v``
        are its zero set).
    zero_rtol : float

    Returns
    -------
    VertexConeGap

    Raises
    ------
    ValueError
        ``v`` has negative coordinates or the shapes disagree.
    LPError
        A minimisation over the cone slice is not optimal (the slice is empty
        or unbounded: ``v`` is not the unique maximiser), or HiGHS fails.

    Examples
    --------
    The triangle ``x1 + x2 + x3 = 1`` maximising ``x1``: the slice ``x1 = 1 - delta``
    is a segment, the scaled slice of the cone at ``(1, 0, 0)`` for every
    ``delta`` up to 1, where it reaches the opposite edge:

    >>> import numpy as np
    >>> g = vertex_cone_gap(np.ones((1, 3)), [1.0], [1.0, 0.0, 0.0], [1.0, 0.0, 0.0])
    >>> round(g.gap, 12), g.limiting
    (1.0, 0)
    """
    A = sp.csr_array(A, dtype=np.float64)
    c = np.asarray(c, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    m, n = A.shape
    if c.shape != (n,) or v.shape != (n,) or np.asarray(b).shape != (m,):
        raise ValueError(f"vertex_cone_gap: A is {A.shape}, b {np.asarray(b).shape}, c {c.shape}, v {v.shape}")
    if np.any(v < -zero_rtol * max(float(np.abs(v).max()), 1e-300)):
        raise ValueError(f"vertex_cone_gap: v has negative coordinates (min {float(v.min()):.3g})")
    support = np.flatnonzero(v > zero_rtol * float(v.max()))
    mins = _cone_minima(A, c, support, n)
    with np.errstate(divide="ignore"):
        ratio = np.where(mins < 0, v[support] / np.maximum(-mins, 1e-300), np.inf)
    j = int(np.argmin(ratio))
    return VertexConeGap(gap=float(ratio[j]), limiting=int(support[j]), m=mins, support=support,
                         n_lp=int(support.size))


def _cone_minima(A, c, support, n) -> np.ndarray:
    """``min d_i`` over ``{A d = 0, c . d = -1, d_j >= 0 off the support}`` for each i of the support.

    The slice is solved at ``c . d = -s`` with ``s`` chosen from a first
    solve so that its extent is of order one (the feasibility tolerance is
    absolute, and a nearly flat optimum makes the unit slice very long),
    and the minima are divided by ``s``.
    """
    m = A.shape[0]
    rows = sp.vstack([A, sp.csr_array(c[None, :])]).tocsr()
    lo = np.zeros(n)
    lo[support] = -np.inf
    scale, mins = 1.0, np.empty(support.size)
    h, prev, k = None, None, 0
    while k < support.size:
        if h is None:                 # (re)load the slice at c . d = -scale, every cost zero
            h = highs.new_highs(LP_OPTIONS)
            rhs = np.r_[np.zeros(m), -scale]
            highs.pass_lp(h, np.zeros(n), rows, rhs, rhs, lo, np.full(n, np.inf))
            prev = None
        i = int(support[k])
        if prev is not None:
            h.changeColCost(prev, 0.0)
        h.changeColCost(i, 1.0)
        prev = i
        status, _, fun, msg = highs.run(h)
        if status == "NUMERICAL" and scale > MIN_SCALE:
            # the slice too long for the absolute tolerance: shrink it; the minima found so
            # far scale with it and stand
            scale, h = scale * 1e-2, None
            continue
        if status != "OPTIMAL":
            raise LPError(status, f"vertex_cone_gap: min d_{i} over the slice of the tangent cone: {msg}; "
                          "v may not be the unique maximiser of c", "highs")
        if abs(fun) > 10.0:           # rescale the slice to extent ~1 and solve this one again
            scale, h = scale / abs(fun), None
            continue
        mins[k] = fun / scale
        k += 1
    return mins
