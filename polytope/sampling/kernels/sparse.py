"""Sparse projector of the billiard walk's sparse route (large polytopes).

The factorised projector ``P = I - M^T (M M^T)^{-1} M`` and its compiled
helpers live in :mod:`polytope.sparse_factor` (the hull reduction uses them
too); this module gives the billiard kernel its names and the size limit of
its dense route.

The billiard trajectories of both routes are run by one compiled loop,
:func:`polytope.sampling.kernels.billiard.billiard_trajectories`, which
calls these helpers on the sparse route.  It consumes the random stream
exactly as the dense route does with ``direction="projector"``: the two
routes give the same chain for the same seed, to round-off.
"""

from __future__ import annotations

from polytope.sparse_factor import (SparseProjector, lu_solve, lu_solve_many, normal_sparse,
                                    project_sparse, resync_sparse)

__all__ = ["SparseProjector", "lu_solve", "lu_solve_many", "project_sparse", "normal_sparse",
           "resync_sparse", "DENSE_MAX_N", "DENSE_MAX_BYTES"]

#: Memory allowed for the dense projector of the billiard kernel (bytes).
DENSE_MAX_BYTES = 2.0e9
#: Largest number of free coordinates for which ``route="auto"`` stores the
#: dense ``n x n`` projector (``8 n^2 <= DENSE_MAX_BYTES``).  The limit is
#: memory, not speed: a sparse-route bounce costs a sparse solve, far more
#: than the O(n) dense one, and the factor's fill grows faster than n.
DENSE_MAX_N = int((DENSE_MAX_BYTES / 8.0) ** 0.5)
