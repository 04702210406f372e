"""Force balance and stress of a contact network, and the force space F.

A force network of a frictionless packing is one non-negative number per
contact, ``f (n_contacts,)``: the magnitude of the repulsive normal force that
the two grains exert on each other. This module holds the two linear maps the
force spaces of Snoeijer, Ellenbroek, Vlugt & van Hecke, Phys. Rev. Lett. 96,
098001 (2006), doi:10.1103/PhysRevLett.96.098001, are made of, the
force-balance matrix ``B`` (:func:`force_balance_matrix`) and the stress rows
``S`` (:func:`stress_rows`), and the force space
``F = {f >= 0 : B f = 0, sigma_xx = sigma_yy = 1/2}`` with ``sigma_xy`` free
(:func:`force_space_free_shear`), over which :func:`yielding.yield_stress`
solves its two LPs. :mod:`yielding.force_space` builds ``F_tau`` on top of
both.

Sign conventions
----------------
Contact ``c`` joins packing particles ``i = pairs[c, 0] < j = pairs[c, 1]``;
``branch[c] = r_i - r_j`` (minimum image) and ``normal[c] = branch[c] /
length[c]`` is the unit vector *from j to i*. A repulsive force ``f_c >= 0``
pushes ``i`` along ``+normal[c]`` and ``j`` along ``-normal[c]``. Force balance
of grain ``i`` (paper, Eq. 1) is ``sum_j f_ij n_ij = 0``.

Stress normalisation
--------------------
``sigma_ab = (1/V) sum_c f_c (n_c)_a (r_c)_b`` with ``r_c = branch[c]`` and
``V = sum_c |r_c|`` (see :func:`stress_rows` for why).

Boundary grains
---------------
A network in a box with walls (:meth:`yielding.ContactNetwork.from_contacts`
with ``boundary=``) has grains whose wall forces are unknown: their
force-balance rows are left out of ``B``; the stress rows keep every
grain-grain contact (see :func:`stress_rows`, Notes).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from polytope import Polytope
from polytope.validation import check_array, readonly

from .contacts import check_forces
from .errors import EmptyNetworkError, InvalidNetworkError

__all__ = ["force_balance_matrix", "stress_rows", "stress_rows_dense", "stress_tensor",
           "force_space_free_shear", "constrained_space", "checked_geometry", "balance_blocks"]

# |n| = 1 is checked to this tolerance: normals are computed as branch/length
# in float64, so they are unit vectors to a few ulps.
_NORMAL_TOL = 1e-9


def checked_geometry(network):
    """Validate the fields of a contact network that the force space needs.

    Returns
    -------
    local : (n_contacts, 2) int
        Row-block index (position in ``network.particles``) of both ends.
    branch : (n_contacts, 2) float
    length : (n_contacts,) float
    normal : (n_contacts, 2) float
    """
    try:
        particles = np.asarray(network.particles)
        pairs = np.asarray(network.pairs)
        branch = np.asarray(network.branch, dtype=np.float64)
        length = np.asarray(network.length, dtype=np.float64)
        normal = np.asarray(network.normal, dtype=np.float64)
        n_total = int(network.n_total)
    except AttributeError as e:
        raise InvalidNetworkError(
            f"network must be a ContactNetwork (fields particles, pairs, branch, "
            f"length, normal, n_total); got {type(network).__name__}: {e}") from e
    except (TypeError, ValueError) as e:
        raise InvalidNetworkError(f"network has a field that is not numeric: {e}") from e
    n_c = pairs.shape[0] if pairs.ndim == 2 else -1
    if pairs.ndim != 2 or pairs.shape[1] != 2 or not np.issubdtype(pairs.dtype, np.integer):
        raise InvalidNetworkError(f"network.pairs must be an (n_contacts, 2) int array; "
                                  f"got shape {pairs.shape}, dtype {pairs.dtype}")
    if particles.ndim != 1 or (particles.size and not np.issubdtype(particles.dtype, np.integer)):
        raise InvalidNetworkError(f"network.particles must be a 1-d int array; got shape "
                                  f"{particles.shape}, dtype {particles.dtype}")
    if n_c == 0 or particles.size == 0:
        raise EmptyNetworkError(f"the contact network has {n_c} contacts and "
                                f"{particles.size} non-rattler particles: no force space")
    for name, arr, shape in (("branch", branch, (n_c, 2)), ("length", length, (n_c,)),
                             ("normal", normal, (n_c, 2))):
        check_array(f"network.{name}", arr, shape=shape, error=InvalidNetworkError)
    if np.any(length <= 0):
        c = int(np.flatnonzero(length <= 0)[0])
        raise InvalidNetworkError(f"network.length[{c}] = {length[c]!r} is not positive")
    bad = np.abs(np.hypot(normal[:, 0], normal[:, 1]) - 1.0) > _NORMAL_TOL
    if np.any(bad):
        c = int(np.flatnonzero(bad)[0])
        raise InvalidNetworkError(f"network.normal[{c}] = {normal[c]} is not a unit vector")
    if np.any((particles < 0) | (particles >= n_total)):
        raise InvalidNetworkError(f"network.particles must lie in [0, n_total = {n_total})")
    local_of = np.full(n_total, -1, dtype=np.int64)
    local_of[particles] = np.arange(particles.size)
    if np.any((pairs < 0) | (pairs >= n_total)):
        raise InvalidNetworkError(f"network.pairs must lie in [0, n_total = {n_total})")
    local = local_of[pairs]
    if np.any(local < 0):
        c = int(np.flatnonzero((local < 0).any(axis=1))[0])
        raise InvalidNetworkError(
            f"contact {c} = {tuple(pairs[c])} touches a particle that is not in "
            f"network.particles (a rattler?): contact_network must remove such contacts")
    return local, branch, length, normal


def force_balance_matrix(network) -> sp.csr_array:
    """Force-balance rows of every non-rattler grain.

    Parameters
    ----------
    network : ContactNetwork
        ``n_particles`` grains (``network.particles``), ``n_contacts`` contacts,
        none of them touching a rattler.

    Returns
    -------
    B : (2 n_balanced, n_contacts) scipy.sparse.csr_array, float64, dimensionless
        Row ``2 k`` (``2 k + 1``) is the x (y) component of the net force on
        grain ``network.balanced[k]``: ``(B f)[2k:2k+2] = sum_j f_kj n_kj``,
        with ``n_kj`` the unit vector from ``j`` to ``k``. Column ``c`` holds
        ``+normal[c]`` in the rows of ``pairs[c, 0]`` and ``-normal[c]`` in those
        of ``pairs[c, 1]``. A force network is balanced iff ``B f = 0``.
        The balanced grains are the non-rattlers without the boundary grains
        (``network.boundary``, grains held by walls with unknown forces,
        :meth:`yielding.ContactNetwork.from_contacts`), which have no rows;
        without boundary grains ``n_balanced = n_particles``.

    Notes
    -----
    The ``x`` rows (and the ``y`` rows) sum to zero column by column, since each
    contact pushes its two grains in opposite directions: the total force
    vanishes identically, so ``rank B <= 2 n_particles - 2``. In a periodic box
    there is no further identity (a global torque identity exists only for an
    open cluster), so for a generic network ``rank B = 2 n_particles - 2``.
    With boundary grains the rows of the balanced grains alone obey no such
    identity (a contact to a boundary grain appears in one row block only):
    generically ``rank B = 2 n_balanced``.
    """
    local, _, _, normal = checked_geometry(network)
    block, n_b = balance_blocks(network)
    local = block[local]
    n_c = local.shape[0]
    cols = np.tile(np.arange(n_c), 4)
    rows = np.concatenate([2 * local[:, 0], 2 * local[:, 0] + 1,
                           2 * local[:, 1], 2 * local[:, 1] + 1])
    vals = np.concatenate([normal[:, 0], normal[:, 1], -normal[:, 0], -normal[:, 1]])
    on = np.concatenate([local[:, 0] >= 0, local[:, 0] >= 0, local[:, 1] >= 0, local[:, 1] >= 0])
    return sp.csr_array((vals[on], (rows[on], cols[on])), shape=(2 * n_b, n_c))


def balance_blocks(network) -> tuple[np.ndarray, int]:
    """Row block of each particle (position in ``network.particles``): its place
    among the balanced particles, -1 for a boundary grain; and their number."""
    particles = np.asarray(network.particles)
    boundary = getattr(network, "boundary", None)
    boundary = np.zeros(0, dtype=np.int64) if boundary is None else np.asarray(boundary)
    if boundary.size and (boundary.ndim != 1 or not np.issubdtype(boundary.dtype, np.integer)
                          or not np.all(np.isin(boundary, particles))):
        raise InvalidNetworkError("network.boundary must be a 1-d int array of indices in "
                                  "network.particles")
    keep = ~np.isin(particles, boundary)
    block = np.full(particles.size, -1, dtype=np.int64)
    block[keep] = np.arange(int(keep.sum()))
    return block, int(keep.sum())


def stress_rows_dense(network) -> np.ndarray:
    """The rows of :func:`stress_rows` as a dense ``(3, n_contacts)`` array."""
    _, branch, length, normal = checked_geometry(network)
    V = float(length.sum())
    rows = np.empty((3, branch.shape[0]))
    rows[0] = normal[:, 0] * branch[:, 0] / V
    rows[1] = normal[:, 1] * branch[:, 1] / V
    # (n_c)_x (r_c)_y == (n_c)_y (r_c)_x since n_c is parallel to r_c: the
    # stress is symmetric by construction, so one off-diagonal row suffices.
    rows[2] = normal[:, 0] * branch[:, 1] / V
    return rows


def stress_rows(network) -> sp.csr_array:
    """Linear map from a force network to its stress components.

    Parameters
    ----------
    network : ContactNetwork

    Returns
    -------
    S : (3, n_contacts) scipy.sparse.csr_array, float64
        Rows ``sigma_xx``, ``sigma_yy``, ``sigma_xy``:
        ``(S f)[k] = (1/V) sum_c f_c (n_c)_a (r_c)_b`` (paper, Eq. 1) with
        ``r_c = network.branch[c]``, ``n_c = network.normal[c]`` and
        ``V = sum_c |r_c|``. Stress has units of force (``f`` is in the unit of
        force, lengths cancel): ``S`` is invariant under rescaling all lengths.

    Notes
    -----
    *Normalisation.* With ``V = sum_c |r_c|`` the trace is
    ``sigma_xx + sigma_yy = sum_c f_c |r_c| / sum_c |r_c|``: the
    branch-length-weighted mean force. Imposing ``sigma_xx = sigma_yy = 1/2``
    (as the paper does) therefore makes that weighted mean exactly 1, and the
    plain mean ``f.mean()`` close to 1: branch lengths vary with the size
    ratio 1.4 of the binary mixture, and are only weakly correlated with the
    forces.

    The paper's continuum version (its Eq. 2) writes the prefactor as
    ``rbar N_c / V`` and sets it to 1 so that the mean force is 1. Since
    ``sigma_xx + sigma_yy = (N_c <|r|> / V) <f>_|r|`` exactly, the choice here
    is that prefactor with ``rbar`` read as the mean *branch length*
    ``<|r_c|>`` (centre-to-centre distance, about twice the mean radius) and
    ``V`` the "volume" that makes it 1: ``V = N_c <|r|> = sum_c |r_c|``
    (exactly what Eq. 2 needs to follow from Eq. 1 when f and |r| are
    uncorrelated). Read literally with ``V`` the box area ``A``, the
    prefactor ``N_c <|r|> / A = z N <|r|> / (2 A)`` is not 1 and grows with
    z, so the mean force would depend on the density: that is why the box
    area is not used.

    *Boundary grains.* For a network with boundary grains (walls) the sum
    runs over the grain-grain contacts only: the unknown wall forces are not
    in ``f``. ``sigma`` is then the contact stress of the grain-grain
    network, with ``sigma_xx + sigma_yy`` its branch-weighted mean force, not
    the stress on the walls (which adds the moments of the wall forces).

    The off-diagonal row uses ``(n_c)_x (r_c)_y``; it equals
    ``(n_c)_y (r_c)_x`` since ``n_c`` is parallel to ``r_c``, so the stress is
    symmetric by construction.
    """
    return sp.csr_array(stress_rows_dense(network))


def stress_tensor(network, f) -> np.ndarray:
    """Stress tensor of a force network.

    Parameters
    ----------
    network : ContactNetwork
    f : (n_contacts,) array_like of float
        Contact-force magnitudes (repulsive > 0), in any unit of force.

    Returns
    -------
    sigma : (2, 2) ndarray, float64
        ``[[sigma_xx, sigma_xy], [sigma_xy, sigma_yy]]`` normalised as in
        :func:`stress_rows` (symmetric by construction).
    """
    rows = stress_rows_dense(network)
    f = check_forces(f, rows.shape[1])
    s = rows @ f
    return np.array([[s[0], s[2]], [s[2], s[1]]])


def constrained_space(network, rows_extra: np.ndarray, b_extra: np.ndarray) -> Polytope:
    """``{f >= 0 : B f = 0, rows_extra f = b_extra}`` (B of :func:`force_balance_matrix`)."""
    B = force_balance_matrix(network)
    A = sp.vstack([B, sp.csr_array(rows_extra)], format="csr")
    b = np.concatenate([np.zeros(B.shape[0]), b_extra])
    return Polytope(A, b)


def force_space_free_shear(network) -> tuple[Polytope, np.ndarray]:
    """Force space F: balanced repulsive networks with sigma_xx = sigma_yy = 1/2.

    Parameters
    ----------
    network : ContactNetwork

    Returns
    -------
    F : polytope.Polytope
        ``{f >= 0 : B f = 0, sigma_xx = sigma_yy = 1/2}``, ``m = 2 n_balanced
        + 2`` rows. In a periodic network two are redundant and the generic
        dimension is ``n_contacts - (2 n_particles - 2) - 2 = (z - 4)
        n_particles / 2``; with boundary grains none is, and it is
        ``n_contacts - 2 n_balanced - 2``.
    c_xy : (n_contacts,) ndarray, float64, read-only
        ``sigma_xy = c_xy @ f`` on F, so ``tau = 2 c_xy @ f``.
    """
    rows = stress_rows_dense(network)
    F = constrained_space(network, rows[:2], np.array([0.5, 0.5]))
    return F, readonly(rows[2].copy())
