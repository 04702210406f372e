"""Periodic neighbour search with ``scipy.spatial.cKDTree(boxsize=...)`` (private)."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


def candidate_pairs(positions: np.ndarray, box: np.ndarray, cutoff: float):
    """All pairs ``i < j`` with minimum-image centre distance ``<= cutoff``.

    Parameters
    ----------
    positions : (N, 2) float
        Centres inside ``[0, Lx) x [0, Ly)``.
    box : (2,) float
        Periodic box ``(Lx, Ly)``; ``cutoff < min(box) / 2`` is the caller's job.
    cutoff : float
        Search radius.

    Returns
    -------
    i, j : (P,) int64
        Pair indices, ``i < j``, sorted lexicographically (deterministic order).
    branch : (P, 2) float
        ``r_i - r_j`` under the minimum-image convention.
    dist : (P,) float
        ``|branch|``.

    Notes
    -----
    Cost O(N log N) for the tree plus O(P) for the pairs, not O(N^2).
    """
    tree = cKDTree(positions, boxsize=box)
    pairs = tree.query_pairs(cutoff, output_type="ndarray").astype(np.int64, copy=False)
    if pairs.size == 0:
        pairs = np.empty((0, 2), dtype=np.int64)
    i = np.minimum(pairs[:, 0], pairs[:, 1])
    j = np.maximum(pairs[:, 0], pairs[:, 1])
    order = np.lexsort((j, i))
    i, j = i[order], j[order]
    branch = positions[i] - positions[j]
    branch -= box * np.round(branch / box)
    dist = np.hypot(branch[:, 0], branch[:, 1])
    return i, j, branch, dist
