"""Sampling F_tau near yield: the face rounding of the slab F_tau -> G as tau -> tau_m.

As ``tau -> tau_m`` the force space ``F_tau`` collapses onto the optimal face
``G`` of ``max sigma_xy`` over F (Snoeijer et al., Phys. Rev. Lett. 96,
098001 (2006), doi:10.1103/PhysRevLett.96.098001: the yield stress is that
maximum). When ``G`` is not a single network (dimension ``k > 0``: extra
contacts of rigid clusters whose self-stresses leave every stress component
unchanged, see :func:`yielding.force_space`), F_tau is a slab: extent O(1)
along G's ``k`` directions, O(tau_m - tau) across them.
:func:`near_yield_setup` builds what :func:`polytope.sampling.sample` needs
to sample such a slab: the rounding map of
:mod:`polytope.sampling.face_rounding` (face directions scaled by the
face's own spread, transversal ones by their measured spread) and start
points dispersed along the face.
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np

from polytope import sample
from polytope.errors import ConvergenceWarning
from polytope.sampling import KERNELS, build_geometry
from polytope.sampling.face_rounding import (face_directions, face_rounding, face_starts,
                                             transversal_scale)
from polytope.validation import check_scalar

from .balance import force_space_free_shear
from .errors import InfeasibleStressError, InvalidOptionError, InvalidStressError
from .force_space import checked_interval, force_space

__all__ = ["near_yield_setup", "face_at_yield", "vertex_gap", "VertexGap"]

#: steps per chain of the face's own sampler run (CHR for k <= 50): its covariance
FACE_STEPS = 2000
#: billiard trajectories from the centre that measure the transversal spread
PILOT_TRAJECTORIES = 60


def face_at_yield(network, *, interval=None):
    """The optimal face of ``max sigma_xy`` over F: where F_tau ends at ``tau_m``.

    Parameters
    ----------
    network : ContactNetwork
    interval : YieldStress or (float, float), optional
        Not used for the face itself (decided by an interior-point solve of
        its own), only checked against ``network`` when given.

    Returns
    -------
    polytope.OptimalFace
        ``.face`` (the polytope G, ``G.dim = k``) and ``.support`` (contacts
        that carry force on G's relative interior).
    """
    if interval is not None:
        checked_interval(interval, network)
    F, c_xy = force_space_free_shear(network)
    return F.optimal_face(c_xy, sense="max")


@dataclasses.dataclass(frozen=True)
class VertexGap:
    """Result of :func:`vertex_gap`.

    Attributes
    ----------
    eps_gap : float
        ``gap / |tau_m|``: the largest ``1 - tau/tau_m`` at which F_tau is the
        scaled slice of the tangent cone of the yield vertex (for a positive
        tau_m).
    gap : float
        The same in units of tau: ``tau_m`` minus the tau of the next vertex of F.
    tau_m : float
    limiting_contact : int
        The contact whose force reaches zero first along the cone (where the
        next vertex is).
    n_lp : int
        LPs solved (one per contact carrying force at the vertex).
    """

    eps_gap: float
    gap: float
    tau_m: float
    limiting_contact: int
    n_lp: int


def vertex_gap(network, *, interval=None) -> VertexGap:
    """How close to tau_m F_tau is the slice of the yield vertex's tangent cone.

    Parameters
    ----------
    network : ContactNetwork
    interval : YieldStress, optional
        :func:`yielding.yield_stress` of ``network``, or any object with its
        ``tau_max`` and ``f_max`` (the vertex); computed when None.

    Returns
    -------
    VertexGap

    Raises
    ------
    polytope.errors.LPError
        The optimal face at tau_m is not a single network (an LP over the
        cone slice is unbounded): the gap is defined at a vertex only.

    Notes
    -----
    With F the force space at free shear and v the vertex carrying tau_m,
    :func:`polytope.vertex_cone.vertex_cone_gap` gives the decrease of tau
    below tau_m over which ``F_tau = v + (tau_m - tau) T_1`` exactly (T_1 the
    unit slice of the tangent cone): there every force is linear in
    ``tau_m - tau`` and ``L`` is proportional to eps. Beyond it the slice
    meets the next vertex of F.
    """
    from polytope.vertex_cone import vertex_cone_gap

    from .yield_stress import yield_stress

    ys = yield_stress(network) if interval is None else interval
    F, c_xy = force_space_free_shear(network)
    g = vertex_cone_gap(F.A, F.b, 2.0 * np.asarray(c_xy), np.asarray(ys.f_max))
    tau_m = float(ys.tau_max)
    # relative to |tau_m|: a network near z = 4 can have its whole interval below zero
    return VertexGap(eps_gap=g.gap / abs(tau_m), gap=g.gap, tau_m=tau_m, limiting_contact=g.limiting,
                     n_lp=g.n_lp)


def _face_scale(of, geom_free, Q_face, rng) -> np.ndarray:
    """Square root ``S (k, k)`` of the covariance of G's uniform distribution, in U's coordinates."""
    G = of.face
    with warnings.catch_warnings():
        # a short run: its covariance is a rounding map, not a reported estimate
        warnings.simplefilter("ignore", ConvergenceWarning)
        res = sample(G, n_steps=FACE_STEPS, keep_samples=True, rng=rng, rounding=None)
    X = res.samples.reshape(-1, G.n)[:, geom_free]
    Y = X @ Q_face
    C = np.atleast_2d(np.cov(Y, rowvar=False))
    lam, V = np.linalg.eigh(C)
    lam = np.maximum(lam, 1e-12 * max(lam.max(), 1e-300))
    return (V * np.sqrt(lam)[None, :]) @ V.T


def _transversal_eps(geom, U, rng) -> float:
    """Spread per transversal direction from a short unrounded billiard run from the centre."""
    kern = KERNELS["billiard"](geom, tune=False)
    x = np.array(geom.center, dtype=np.float64)
    out = np.empty((PILOT_TRAJECTORIES, geom.n_free))
    kern.run(x, PILOT_TRAJECTORIES, 1, rng, out)
    return transversal_scale(geom, U, out[PILOT_TRAJECTORIES // 3:])


def near_yield_setup(network, tau, *, interval, chains: int = 4, face=None, rng=None) -> dict:
    """Keyword arguments of :func:`polytope.sampling.sample` for F_tau near ``tau_m``.

    Parameters
    ----------
    network : ContactNetwork
    tau : float
        Shear stress, ``tau_min < tau < tau_max``.
    interval : YieldStress or (float, float)
        The feasible interval (:func:`yielding.yield_stress`).
    chains : int
        Number of start points.
    face : polytope.OptimalFace, optional
        :func:`face_at_yield` of this network, if already computed (it is
        the same for every tau).
    rng : seed or Generator

    Returns
    -------
    dict
        The arguments of ``polytope.sample(**setup, ...)``: ``"P"`` (F_tau,
        with the dense hull route: the map needs its orthonormal basis),
        ``"method": "billiard"``, ``"rounding"``: T (D, D) in the hull
        coordinates of that ``P``, ``"state"``: start points (chains,
        n_contacts). With a face of dimension 0 (a single optimal network:
        nothing to separate) only ``P`` and the method, i.e. the default
        walk.

    Raises
    ------
    InvalidOptionError
        ``chains`` is not a positive integer.
    InvalidStressError, InfeasibleStressError
        As :func:`yielding.force_space`; also for ``tau`` at an end point
        (F_tau is then the face itself: sample it directly).

    Notes
    -----
    Cost: the face's interior-point LP (one solve over F) unless ``face``
    is given, F_tau's hull and Chebyshev LP (as any sampling of F_tau
    needs), a short CHR run on the k-dimensional face for its covariance and
    ``PILOT_TRAJECTORIES`` billiard trajectories from F_tau's centre for the
    transversal spread. The map is that of
    :func:`polytope.sampling.face_rounding.face_rounding` with the face's
    covariance square root and the transversal standard deviation, so the
    rounded slab has unit spread in every direction whatever
    ``tau_m - tau``.

    Examples
    --------
    >>> from yielding import contact_network, generate_packing, yield_stress
    >>> net = contact_network(generate_packing(64, z=5.0, rng=1))
    >>> ys = yield_stress(net)
    >>> setup = near_yield_setup(net, 0.99 * ys.tau_max, interval=ys, rng=0)
    >>> sorted(setup)                      # a vertex at tau_m: the default walk
    ['P', 'method']
    """
    rng = np.random.default_rng(rng)
    chains = check_scalar("chains", chains, kind="int", lo=1, error=InvalidOptionError,
                          message="chains must be a positive integer; got {value!r}")
    t = check_scalar("tau", tau, error=InvalidStressError,
                     message="tau must be a finite real number; got {value!r} ({type})")
    lo, hi = checked_interval(interval, network)
    if t == hi or t == lo:
        raise InfeasibleStressError(t, lo, hi, "near_yield_setup needs tau inside the interval: at an "
                                    "end point F_tau is the optimal face, sample it directly")
    P = force_space(network, t, interval=interval)
    of = face_at_yield(network) if face is None else face
    if of.face.dim <= 0:
        return {"P": P, "method": "billiard"}
    # the map lives in the hull coordinates: it needs the orthonormal basis
    P = dataclasses.replace(P, hull_route="dense")
    geom = build_geometry(P)
    U = face_directions(geom, support=np.asarray(of.support))
    if U.shape[1] == 0 or U.shape[1] >= geom.D:
        return {"P": P, "method": "billiard"}
    S = _face_scale(of, geom.free, geom.Q @ U, rng)
    eps = _transversal_eps(geom, U, rng)
    T = face_rounding(geom, U, eps, S)
    starts = face_starts(P, geom, U, chains, scale=S, rng=rng)
    return {"P": P, "method": "billiard", "rounding": T, "state": starts}
