"""The force spaces F_tau of a contact network, at a given shear stress.

The force spaces of Snoeijer, Ellenbroek, Vlugt & van Hecke, Phys. Rev. Lett.
96, 098001 (2006), doi:10.1103/PhysRevLett.96.098001, are polytopes
``{f >= 0 : A f = b}`` of force networks ``f (n_contacts,)``:

* ``F_tau`` (:func:`force_space`): every grain balanced,
  ``sigma_xx = sigma_yy = 1/2`` and ``sigma_xy = tau/2``;
* ``F`` (:func:`yielding.force_space_free_shear`): the same with
  ``sigma_xy`` left free;
* the general form (:func:`force_space_stress`) with any symmetric 2x2 stress.

The force-balance matrix, the stress rows and F live in
:mod:`yielding.balance` (with the sign conventions and the stress
normalisation); F_tau needs the feasible interval of tau, which
:func:`yielding.yield_stress` computes over F.
"""

from __future__ import annotations

import numpy as np

from polytope import Polytope
from polytope.validation import check_array, check_scalar

from .balance import constrained_space, force_space_free_shear, stress_rows_dense
from .errors import InfeasibleStressError, InvalidStressError
from .yield_stress import yield_stress

__all__ = ["force_space", "force_space_stress", "checked_interval"]


def force_space_stress(network, sigma) -> Polytope:
    """Force space of all balanced repulsive networks carrying a given stress.

    Parameters
    ----------
    network : ContactNetwork
    sigma : (2, 2) array_like of float
        Symmetric stress tensor, normalised as in :func:`yielding.stress_rows`
        (``sigma_xx + sigma_yy`` is the branch-length-weighted mean force).

    Returns
    -------
    P : polytope.Polytope
        ``{f in R^n_contacts : B f = 0, S f = (s_xx, s_yy, s_xy), f >= 0}``
        with ``B`` from :func:`yielding.force_balance_matrix`, ``S`` from
        :func:`yielding.stress_rows`; ``m = 2 n_balanced + 3`` rows, two of which are
        redundant in a periodic network (``n_balanced = n_particles``; with boundary
        grains generically none, see :func:`yielding.force_balance_matrix`). Feasibility is not
        decided here: for a stress outside the feasible set ``P.is_empty``.

    Raises
    ------
    InvalidStressError
        ``sigma`` is not a finite symmetric (2, 2) array.
    """
    s = check_array("sigma", sigma, shape=(2, 2), copy=True, error=InvalidStressError)
    if abs(s[0, 1] - s[1, 0]) > 1e-12 * max(np.abs(s).max(), np.finfo(float).tiny):
        raise InvalidStressError(f"sigma must be symmetric (frictionless grains carry no "
                                 f"torque); got sigma_xy = {s[0, 1]!r}, sigma_yx = {s[1, 0]!r}")
    rows = stress_rows_dense(network)
    return constrained_space(network, rows,
                             np.array([s[0, 0], s[1, 1], 0.5 * (s[0, 1] + s[1, 0])]))


def checked_interval(interval, network) -> tuple[float, float]:
    """``(tau_min, tau_max)`` of a feasible interval given for `network`, validated.

    Parameters
    ----------
    interval : YieldStress or (float, float)
        A result of :func:`yielding.yield_stress` (refused when it has another
        number of contacts than `network`) or a pair, trusted as given.
    network : ContactNetwork

    Returns
    -------
    (float, float)
        Finite, ``tau_min <= tau_max``.

    Raises
    ------
    InvalidStressError
        Not a YieldStress or a pair of finite numbers in order, or the
        interval of another network.

    Examples
    --------
    >>> checked_interval((-0.25, 0.5), None)
    (-0.25, 0.5)
    """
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
        ``m = 2 n_balanced + 3`` rows (:func:`yielding.force_balance_matrix`).
        For a generic network and ``tau_min < tau < tau_max``: periodic
        (``n_balanced = n_particles``, two rows redundant),
        ``P.dim = n_contacts - (2 n_particles - 2) - 3 = (z - 4) n_particles / 2 - 1``;
        with boundary grains (no row redundant) ``P.dim = n_contacts - 2 n_balanced - 3``.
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
    Eq. 1, with the stress normalisation of :func:`yielding.stress_rows`.

    *Dimension at the end points.* The optimal face need not be a point even
    for generic geometry: a self-stress ``d`` of a finite sub-cluster of grains
    (balanced on every grain, zero outside the cluster) changes no stress
    component, since ``sum_c d_c n_c r_c^T = sum_i F_i x_i^T = 0`` for a
    balanced free body (virial theorem), so ``sigma_xy`` is flat along it. If
    the optimal (effectively isostatic) network contains a rigid cluster whose
    extra internal contacts carry zero force, switching them on is such a
    direction, and the face at the end point has that dimension.

    *Why the optimal face.* Posing ``sigma_xy = tau_m / 2`` as an equality
    instead leaves a sliver whose thickness is the rounding error of
    ``tau_m``: its hull reduction cannot tell the coordinates that vanish on
    the face from merely small ones, and reports a face that is too large.
    The optimal face is decided by the strict complementarity partition of an
    interior-point solve, which separates the support from the vanishing
    coordinates by many decades. The end point itself is feasible to
    rounding: :func:`yielding.yield_stress` re-solves the equalities on the
    support of the optimal vertex, so ``tau_max`` and ``f_max`` agree to
    rounding.

    Examples
    --------
    >>> from yielding import contact_network, force_space, generate_packing, yield_stress
    >>> net = contact_network(generate_packing(64, z=5.0, rng=1))
    >>> ys = yield_stress(net)
    >>> P = force_space(net, 0.3, interval=ys)
    >>> P.dim == net.n_contacts - (2 * net.n_particles - 2) - 3
    True
    >>> force_space(net, ys.tau_max, interval=ys).dim    # the optimal network f_max
    0
    >>> force_space(net, ys.tau_min, interval=ys).dim    # a face, not a point
    1
    >>> force_space(net, 0.9, interval=ys)
    Traceback (most recent call last):
    ...
    yielding.errors.InfeasibleStressError: tau = 0.9 is outside the feasible interval ...
    """
    t, lo, hi = _feasible_tau(network, tau, interval, backend)
    if t == hi or t == lo:
        return _end_point_face(network, "max" if t == hi else "min")
    rows = stress_rows_dense(network)
    return constrained_space(network, rows, np.array([0.5, 0.5, 0.5 * t]))


def _feasible_tau(network, tau, interval, backend) -> tuple[float, float, float]:
    """``(tau, tau_min, tau_max)``: tau validated and inside the interval (solved if not given)."""
    t = check_scalar("tau", tau, error=InvalidStressError,
                     message="tau must be a finite real number; got {value!r} ({type})")
    if interval is None:
        interval = yield_stress(network, backend=backend)
    lo, hi = checked_interval(interval, network)
    if t < lo or t > hi:
        raise InfeasibleStressError(t, lo, hi)
    return t, lo, hi


def _end_point_face(network, sense: str) -> Polytope:
    """F_tau at an end of the interval: the optimal face of max / min sigma_xy over F.

    Posing sigma_xy = tau/2 instead leaves a sliver as thick as the rounding
    error of tau, through which coordinates that vanish on the face stay far
    from zero: no tolerance decides that face (see :func:`force_space`, Notes).
    """
    F, c_xy = force_space_free_shear(network)
    return F.optimal_face(c_xy, sense=sense).face
