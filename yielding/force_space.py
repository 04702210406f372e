"""Force balance, stress and the force spaces F, F_tau of a contact network.

A force network of a frictionless packing is one non-negative number per
contact, ``f (n_contacts,)``: the magnitude of the repulsive normal force that
the two grains exert on each other. The force spaces of Snoeijer, Ellenbroek,
Vlugt & van Hecke, Phys. Rev. Lett. 96, 098001 (2006),
doi:10.1103/PhysRevLett.96.098001, are polytopes ``{f >= 0 : A f = b}``:

* ``F_tau`` (:func:`force_space`): every grain balanced,
  ``sigma_xx = sigma_yy = 1/2`` and ``sigma_xy = tau/2``;
* ``F`` (:func:`force_space_free_shear`): the same with ``sigma_xy`` left free;
* the general form (:func:`force_space_stress`) with any symmetric 2x2 stress.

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
"""

from __future__ import annotations

import numbers

import numpy as np
import scipy.sparse as sp

from polytope import Polytope

from .contacts import check_forces
from .errors import (EmptyNetworkError, InfeasibleStressError,
                     InvalidNetworkError, InvalidStressError)

__all__ = [
    "force_balance_matrix",
    "stress_rows",
    "stress_tensor",
    "force_space",
    "force_space_free_shear",
    "force_space_stress",
]

# |n| = 1 is checked to this tolerance: normals are computed as branch/length
# in float64, so they are unit vectors to a few ulps.
_NORMAL_TOL = 1e-9


def _checked_geometry(network):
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
        if arr.shape != shape:
            raise InvalidNetworkError(f"network.{name} must have shape {shape}; got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise InvalidNetworkError(f"network.{name} contains non-finite values")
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
    B : (2 n_particles, n_contacts) scipy.sparse.csr_array, float64, dimensionless
        Row ``2 k`` (``2 k + 1``) is the x (y) component of the net force on
        grain ``network.particles[k]``: ``(B f)[2k:2k+2] = sum_j f_kj n_kj``,
        with ``n_kj`` the unit vector from ``j`` to ``k``. Column ``c`` holds
        ``+normal[c]`` in the rows of ``pairs[c, 0]`` and ``-normal[c]`` in those
        of ``pairs[c, 1]``. A force network is balanced iff ``B f = 0``.

    Notes
    -----
    The ``x`` rows (and the ``y`` rows) sum to zero column by column, since each
    contact pushes its two grains in opposite directions: the total force
    vanishes identically, so ``rank B <= 2 n_particles - 2``. In a periodic box
    there is no further identity (a global torque identity exists only for an
    open cluster), so for a generic network ``rank B = 2 n_particles - 2``.
    """
    local, _, _, normal = _checked_geometry(network)
    n_p = int(np.asarray(network.particles).size)
    n_c = local.shape[0]
    cols = np.arange(n_c)
    rows = np.concatenate([2 * local[:, 0], 2 * local[:, 0] + 1,
                           2 * local[:, 1], 2 * local[:, 1] + 1])
    vals = np.concatenate([normal[:, 0], normal[:, 1], -normal[:, 0], -normal[:, 1]])
    return sp.csr_array((vals, (rows, np.tile(cols, 4))), shape=(2 * n_p, n_c))


def _stress_rows_dense(network) -> np.ndarray:
    _, branch, length, normal = _checked_geometry(network)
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
    plain mean ``f.mean()`` then lies within about 1 % of 1 (branch lengths
    vary with the size ratio 1.4 of the binary mixture, weakly correlated with
    the forces; measured at the Chebyshev centre of F_0: 0.989 to 0.996 for
    N = 128..256, z = 4.25..6). Taking ``V`` as the box area instead would
    give mean forces ``mean(f) A / sum_c |r_c|`` of 0.28 (z = 6) to 0.59
    (z = 4.25) for the same networks.

    The paper's continuum version (its Eq. 2) writes the prefactor as
    ``rbar N_c / V`` and sets it to 1 so that the mean force is 1. Since
    ``sigma_xx + sigma_yy = (N_c <|r|> / V) <f>_|r|`` exactly, the choice here
    is that prefactor with ``rbar`` read as the mean *branch length*
    ``<|r_c|>`` (centre-to-centre distance, about twice the mean radius) and
    ``V`` the "volume" that makes it 1: ``V = N_c <|r|> = sum_c |r_c|``
    (exactly what Eq. 2 needs to follow from Eq. 1 when f and |r| are
    uncorrelated). Read literally with ``V`` the box area, the prefactor
    ``N_c <|r|> / A`` is 1.7 (z = 4.25) to 3.5 (z = 6) for these packings,
    and with ``rbar`` the mean radius it is half that: neither is 1, which is
    why the box area is not used.

    The off-diagonal row uses ``(n_c)_x (r_c)_y``; it equals
    ``(n_c)_y (r_c)_x`` since ``n_c`` is parallel to ``r_c``, so the stress is
    symmetric by construction.
    """
    return sp.csr_array(_stress_rows_dense(network))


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
    rows = _stress_rows_dense(network)
    f = check_forces(f, rows.shape[1])
    s = rows @ f
    return np.array([[s[0], s[2]], [s[2], s[1]]])


def _check_tau(tau) -> float:
    if isinstance(tau, (bool, np.bool_)) or not isinstance(tau, numbers.Real):
        raise InvalidStressError(f"tau must be a finite real number; got {tau!r} "
                                 f"({type(tau).__name__})")
    t = float(tau)
    if not np.isfinite(t):
        raise InvalidStressError(f"tau must be a finite real number; got {tau!r}")
    return t


def _polytope(network, rows_extra: np.ndarray, b_extra: np.ndarray) -> Polytope:
    B = force_balance_matrix(network)
    A = sp.vstack([B, sp.csr_array(rows_extra)], format="csr")
    b = np.concatenate([np.zeros(B.shape[0]), b_extra])
    return Polytope(sp.csr_array(A), b)


def force_space_stress(network, sigma) -> Polytope:
    """Force space of all balanced repulsive networks carrying a given stress.

    Parameters
    ----------
    network : ContactNetwork
    sigma : (2, 2) array_like of float
        Symmetric stress tensor, normalised as in :func:`stress_rows`
        (``sigma_xx + sigma_yy`` is the branch-length-weighted mean force).

    Returns
    -------
    P : polytope.Polytope
        ``{f in R^n_contacts : B f = 0, S f = (s_xx, s_yy, s_xy), f >= 0}``
        with ``B`` from :func:`force_balance_matrix`, ``S`` from
        :func:`stress_rows`; ``m = 2 n_particles + 3`` rows, two of which are
        redundant (see :func:`force_balance_matrix`). Feasibility is not
        decided here: for a stress outside the feasible set ``P.is_empty``.

    Raises
    ------
    InvalidStressError
        ``sigma`` is not a finite symmetric (2, 2) array.
    """
    if np.iscomplexobj(sigma):   # the cast would drop the imaginary part silently
        raise InvalidStressError(f"sigma must be real; got complex values {sigma!r}")
    try:
        s = np.array(sigma, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise InvalidStressError(f"sigma must be a (2, 2) array of floats; got {sigma!r}") from e
    if s.shape != (2, 2):
        raise InvalidStressError(f"sigma must have shape (2, 2); got {s.shape}")
    if not np.all(np.isfinite(s)):
        raise InvalidStressError(f"sigma must be finite; got {s.tolist()}")
    if abs(s[0, 1] - s[1, 0]) > 1e-12 * max(np.abs(s).max(), np.finfo(float).tiny):
        raise InvalidStressError(f"sigma must be symmetric (frictionless grains carry no "
                                 f"torque); got sigma_xy = {s[0, 1]!r}, sigma_yx = {s[1, 0]!r}")
    rows = _stress_rows_dense(network)
    return _polytope(network, rows, np.array([s[0, 0], s[1, 1], 0.5 * (s[0, 1] + s[1, 0])]))


def force_space_free_shear(network) -> tuple[Polytope, np.ndarray]:
    """Force space F: balanced repulsive networks with sigma_xx = sigma_yy = 1/2.

    Parameters
    ----------
    network : ContactNetwork

    Returns
    -------
    F : polytope.Polytope
        ``{f >= 0 : B f = 0, sigma_xx = sigma_yy = 1/2}``, ``m = 2 n_particles
        + 2`` rows (two redundant). Its generic dimension is
        ``n_contacts - (2 n_particles - 2) - 2 = (z - 4) n_particles / 2``.
    c_xy : (n_contacts,) ndarray, float64, read-only
        ``sigma_xy = c_xy @ f`` on F, so ``tau = 2 c_xy @ f``.
    """
    rows = _stress_rows_dense(network)
    F = _polytope(network, rows[:2], np.array([0.5, 0.5]))
    c_xy = rows[2].copy()
    c_xy.setflags(write=False)
    return F, c_xy


def _interval_of(interval, network) -> tuple[float, float]:
    if hasattr(interval, "tau_min") and hasattr(interval, "tau_max"):
        n_c = getattr(interval, "n_contacts", None)
        if n_c is not None and n_c != int(np.asarray(network.pairs).shape[0]):
            raise InvalidStressError(
                f"interval belongs to a network with {n_c} contacts, not to this one "
                f"({np.asarray(network.pairs).shape[0]} contacts)")
        lo, hi = interval.tau_min, interval.tau_max
    else:
        try:
            lo, hi = interval
        except (TypeError, ValueError) as e:
            raise InvalidStressError(f"interval must be a YieldStress or a pair "
                                     f"(tau_min, tau_max); got {interval!r}") from e
    try:
        lo, hi = float(lo), float(hi)
    except (TypeError, ValueError) as e:
        raise InvalidStressError(f"interval must hold two real numbers; got {interval!r}") from e
    if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
        raise InvalidStressError(f"interval must be finite with tau_min <= tau_max; "
                                 f"got ({lo!r}, {hi!r})")
    return lo, hi


def force_space(network, tau, *, interval=None, backend: str = "highs") -> Polytope:
    """Force space F_tau of a contact network at dimensionless shear stress tau.

    Parameters
    ----------
    network : ContactNetwork
    tau : float
        Dimensionless shear stress ``tau = sigma_xy / sigma_xx`` (paper, after
        Eq. 1); must lie in the feasible interval ``[tau_min, tau_max]``.
    interval : YieldStress or (float, float), optional
        The feasible interval, if already known (e.g. ``yield_stress(network)``),
        to avoid solving its two LPs again when building F_tau at many tau.
        Trusted as given (it must belong to this network; a YieldStress with a
        different number of contacts is refused).
    backend : {"highs", "scipy", "cvxpy"}
        LP backend used to compute the interval when ``interval`` is None.

    Returns
    -------
    P : polytope.Polytope
        ``{f >= 0 : B f = 0, sigma_xx = sigma_yy = 1/2, sigma_xy = tau/2}``;
        ``m = 2 n_particles + 3`` rows, two of them redundant. For a generic
        network and ``tau_min < tau < tau_max``,
        ``P.dim = n_contacts - (2 n_particles - 2) - 3 = (z - 4) n_particles / 2 - 1``.
        At an end point of the interval (``tau`` equal to ``tau_min`` or
        ``tau_max`` as given) P is the optimal face of the LP of
        :func:`yield_stress`, found by :meth:`polytope.Polytope.optimal_face`
        (an interior-point solve without crossover; a NumericalWarning if its
        partition is not resolved): usually a single point, ``P.dim == 0``
        (the optimal network ``f_max`` / ``f_min``), but see Notes. Its rows
        are those of F (sigma_xx, sigma_yy) plus ``f_j = 0`` off the face's
        support; sigma_xy equals ``tau / 2`` on it to rounding.

    Raises
    ------
    InvalidStressError
        ``tau`` is not a finite real number.
    InfeasibleStressError
        ``tau`` lies outside ``[tau_min, tau_max]``. Feasibility is decided from
        the interval (two LPs solved to optimality over F), never by posing an
        LP at this tau: just beyond tau_m such LPs are nearly infeasible and
        HiGHS may end with "Unknown" / numerical difficulties.
    EmptyForceSpaceError
        Not even sigma_xx = sigma_yy = 1/2 can be carried.

    Notes
    -----
    Snoeijer et al., PRL 96, 098001 (2006), doi:10.1103/PhysRevLett.96.098001,
    Eq. 1, with the stress normalisation of :func:`stress_rows`.

    *Dimension at the end points.* The optimal face need not be a point even
    for generic geometry: a self-stress ``d`` of a finite sub-cluster of grains
    (balanced on every grain, zero outside the cluster) changes no stress
    component, since ``sum_c d_c n_c r_c^T = sum_i F_i x_i^T = 0`` for a
    balanced free body (virial theorem), so ``sigma_xy`` is flat along it. If
    the optimal (effectively isostatic) network contains a rigid cluster whose
    extra internal contacts carry zero force, switching them on is such a
    direction, and the face at ``tau_max`` has that dimension. Measured: the
    N = 256, z = 6 packing of the tests has ``dim 3`` at ``tau_max`` (two
    clusters of 8 and 6 grains, 25 contacts, face width 0.08) and ``dim 0``
    at ``tau_min``; the N = 128..256 packings at z = 4.25, 4.5 and the
    perturbed crystals have ``dim 0`` at both ends. At N = 1024 (z >= 5) the
    hull reduction of the sliver ``sigma_xy = tau_m / 2`` reported end faces
    of dim 9 to 34 whose Chebyshev radius (~1e-7) is at its tolerance, and in
    2 of 8 end points it ended with an LPError; the optimal face separates
    its support from the vanishing coordinates by 17 to 28 decades at all
    ten end points of the five N = 1024 packings of
    ``benchmarks/bench_polytope.py`` and has dim 0 to 11 (z = 5: dim 1 with
    Chebyshev radius 0.35, not the sliver's dim 21).
    The end point itself is feasible to rounding: ``yield_stress`` re-solves
    the equalities on the support of the optimal vertex, so ``tau_max`` and
    ``f_max`` are consistent to ~1e-15.
    """
    t = _check_tau(tau)
    if interval is None:
        from .yield_stress import yield_stress  # local: yield_stress imports this module
        interval = yield_stress(network, backend=backend)
    lo, hi = _interval_of(interval, network)
    if t < lo or t > hi:
        raise InfeasibleStressError(t, lo, hi)
    rows = _stress_rows_dense(network)
    if t == hi or t == lo:
        # At an end point F_tau is the optimal face of max / min sigma_xy over
        # F. Posing sigma_xy = t/2 instead leaves a sliver as thick as the
        # rounding error of t (~1e-10), through which coordinates that vanish
        # on the face reach 1e-5: no tolerance decides that face (see Notes).
        F = _polytope(network, rows[:2], np.array([0.5, 0.5]))
        return F.optimal_face(rows[2], sense="max" if t == hi else "min").face
    return _polytope(network, rows, np.array([0.5, 0.5, 0.5 * t]))
