"""Pair potentials of the packing generator (private).

Convention (shared by :mod:`yielding.generate` and :mod:`yielding.contacts`):
a pair ``i, j`` has the length scale ``sigma_ij = R_i + R_j`` (the radii stored
in a :class:`~yielding.Packing`), the energy scale ``epsilon`` and the range
``r_c = lambda * sigma_ij``. Two grains are in contact when their centre
distance is below ``r_c``, i.e. when the disks of radius ``lambda R_i`` overlap.
The potentials are purely repulsive (the force is > 0 inside the range and 0
outside it).

- ``"wca"``: repulsive Lennard-Jones (Weeks, Chandler, Andersen 1971,
  doi:10.1063/1.1674820),
  ``V(r) = 4 eps [(sigma/r)^12 - (sigma/r)^6] + eps`` for ``r < 2^(1/6) sigma``,
  so ``lambda = 2^(1/6)``.
- ``"harmonic"``: ``V(r) = (eps/2) (1 - r/sigma)^2`` for ``r < sigma``
  (Durian 1995, doi:10.1103/PhysRevLett.75.4780; O'Hern et al. 2003,
  doi:10.1103/PhysRevE.68.011306), so ``lambda = 1``.
"""

from __future__ import annotations

import numpy as np

#: Potential name -> (integer code used by the numba kernels, range factor lambda).
POTENTIALS: dict[str, tuple[int, float]] = {
    "wca": (0, 2.0 ** (1.0 / 6.0)),
    "harmonic": (1, 1.0),
}


def range_factor(potential: str) -> float:
    """Range ``lambda`` of the potential in units of ``sigma_ij = R_i + R_j``."""
    return POTENTIALS[potential][1]


def pair_force(r: np.ndarray, sigma: np.ndarray, potential: str,
               epsilon: float = 1.0) -> np.ndarray:
    """Repulsive force magnitude ``-dV/dr`` of the pair potential.

    Parameters
    ----------
    r : (P,) float
        Centre distances.
    sigma : (P,) float
        ``R_i + R_j`` of each pair (same length unit as ``r``).
    potential : {"wca", "harmonic"}
    epsilon : float
        Energy scale; forces are in units of ``epsilon / length``.

    Returns
    -------
    (P,) float
        ``f >= 0``; zero at and beyond the range ``lambda * sigma``.
    """
    r = np.asarray(r, dtype=np.float64)
    sigma = np.asarray(sigma, dtype=np.float64)
    lam = range_factor(potential)
    inside = r < lam * sigma
    f = np.zeros_like(r)
    ri, si = r[inside], sigma[inside]
    if potential == "wca":
        sr6 = (si / ri) ** 6
        f[inside] = 24.0 * epsilon * (2.0 * sr6 * sr6 - sr6) / ri
    else:
        f[inside] = epsilon / si * (1.0 - ri / si)
    return f
