"""The exact yield stress of a contact network: the feasible interval of tau.

For a fixed contact network the set of shear stresses ``tau`` that some
balanced repulsive force network can carry (with ``sigma_xx = sigma_yy = 1/2``)
is an interval ``[tau_min, tau_max]``: the image of the convex polytope F under
the linear functional ``tau = 2 sigma_xy``. Its end points are two linear
programs over F. ``tau_m = tau_max`` is the yield stress of Snoeijer,
Ellenbroek, Vlugt & van Hecke, Phys. Rev. Lett. 96, 098001 (2006),
doi:10.1103/PhysRevLett.96.098001 (their Fig. 1a and Eq. 7,
``tau_m ~ 2 (z - 4) / z``).

Coordination at the end points
------------------------------
The optimal networks ``f_min``, ``f_max`` are vertices of F, in which some
contacts carry no force. Two exact coordination numbers describe them, both
counting the contacts with ``f > zero_tol`` (default 1e-6 of the mean force),
``n_eff``:

* ``z_backbone = 2 n_eff / n_active`` over the ``n_active`` particles that
  keep such a contact (particles left without one are new rattlers and are
  not counted, as rattlers are not counted in ``network.z``); 4 at every
  non-degenerate vertex;
* ``z_vertex = 2 n_eff / N'`` over all ``N' = network.n_particles``
  non-rattler particles of the network, the new rattlers included.

Neither is the paper's ``z_eff`` of its Fig. 4e, an average over the uniform
ensemble on F_tau with a threshold of 1e-3 of the mean force
(:func:`analysis.z_eff`); ``z_vertex`` is its exact value at the end point,
where F_tau is a single network.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from polytope.lp import LPStatus
from polytope.validation import check_scalar, readonly

from .balance import constrained_space, force_space_free_shear, stress_rows_dense
from .contacts import check_forces
from .errors import EmptyForceSpaceError, InvalidOptionError, YieldingWarning
from .interval_lp import solve_interval

__all__ = ["YieldStress", "yield_stress", "effective_coordination"]

#: Default threshold below which a contact force counts as zero ("broken").
#: Forces are normalised to a (branch-weighted) mean of 1; simplex vertices
#: have exact zeros, and interior-point backends (cvxpy) leave residues of
#: the order of their tolerance, far below it.
ZERO_TOL = 1e-6


def effective_coordination(network, f, zero_tol: float = ZERO_TOL) -> tuple[float, int, int]:
    """Backbone coordination of a force network: the contacts that carry force.

    Parameters
    ----------
    network : ContactNetwork
    f : (n_contacts,) array_like of float
        A force network (mean of order 1).
    zero_tol : float
        Contacts with ``f <= zero_tol`` are removed ("broken").

    Returns
    -------
    z_backbone : float
        ``2 n_eff / n_active``, with ``n_eff`` the contacts with
        ``f > zero_tol`` and ``n_active`` the particles touching at least one
        of them (particles left with no force-carrying contact are new
        rattlers and are not counted, as rattlers are not counted in
        ``network.z``). ``nan`` if no contact carries force.
    n_eff : int
    n_active : int

    Notes
    -----
    At a vertex of F (a simplex optimum) of a periodic network at most
    ``rank = 2 n_active`` forces are non-zero among the active particles
    (``2 n_active - 2`` independent balance rows plus the two normal-stress
    rows), so ``z_backbone <= 4``: the optimal networks at the ends of the
    tau interval are effectively isostatic (paper, Fig. 4e). With boundary
    grains only the balanced particles have balance rows (``2 n_balanced``,
    generically independent): at most ``2 n_b + 2`` forces are non-zero,
    ``n_b`` the balanced active particles, so ``z_backbone <= 4`` still
    holds once a boundary grain is active. ``2 n_eff / network.n_particles`` counts the
    new rattlers too (:attr:`YieldStress.z_vertex_max`).
    """
    pairs = np.asarray(network.pairs)
    f = check_forces(f, pairs.shape[0])
    carrying = f > zero_tol
    n_eff = int(carrying.sum())
    n_active = int(np.unique(pairs[carrying]).size)
    z = 2.0 * n_eff / n_active if n_active else float("nan")
    return z, n_eff, n_active


@dataclass(frozen=True)
class YieldStress:
    """Feasible interval of the shear stress tau for one contact network.

    Attributes
    ----------
    tau_min, tau_max : float
        End points of the feasible interval (``nan`` if the LP failed and
        ``strict=False``). ``tau_max = 2 c_xy @ f_max`` recomputed from the
        optimal network after re-solving the equalities on its support
        (residual at rounding level), so that ``force_space(network,
        tau_max)`` contains ``f_max``.
    f_min, f_max : (n_contacts,) ndarray, read-only, or None
        Optimal force networks at ``tau_min`` and ``tau_max``: vertices of F
        (None if the LP failed). The optimal network is not always unique
        (see :func:`yielding.force_space`, Notes); these are the vertices the
        solver ended at.
    z_backbone_min, z_backbone_max : float
        Backbone coordination of ``f_min`` / ``f_max``:
        ``2 n_eff / n_active``, the contacts with ``f > zero_tol`` over the
        particles that keep at least one of them (see
        :func:`effective_coordination`; ``nan`` without a network). At a
        non-degenerate vertex of a periodic network ``n_eff = 2 n_active`` exactly, so
        ``z_backbone = 4``, the isostatic value (paper, Fig. 4e:
        ``z_eff -> z_c`` at tau_m).
    n_eff_min, n_eff_max, n_active_min, n_active_max : int
        Force-carrying contacts (``f > zero_tol``) and the particles they touch.
    zero_tol : float
    status_min, status_max : polytope.LPStatus
    message_min, message_max : str
        Solver messages.
    backend : str
        Backend of the primary solve.
    n_particles, n_contacts : int
        Non-rattler particles ``N'`` and contacts of the network.
    z : float
        ``network.z`` (all contacts).
    cross_check : tuple of (backend, tau_min, tau_max, rel_diff)
        Re-solves on other backends; ``rel_diff = max(|dtau_min|, |dtau_max|) /
        (tau_max - tau_min)`` relative to the primary backend.
    """

    tau_min: float
    tau_max: float
    f_min: np.ndarray | None = field(repr=False)
    f_max: np.ndarray | None = field(repr=False)
    z_backbone_min: float
    z_backbone_max: float
    n_eff_min: int
    n_eff_max: int
    n_active_min: int
    n_active_max: int
    zero_tol: float
    status_min: LPStatus
    status_max: LPStatus
    message_min: str = field(repr=False)
    message_max: str = field(repr=False)
    backend: str
    n_particles: int
    n_contacts: int
    z: float
    cross_check: tuple = ()

    @property
    def tau_m(self) -> float:
        """The yield stress ``tau_m = tau_max``."""
        return self.tau_max

    @property
    def contains_zero(self) -> bool:
        """Whether ``tau = 0`` (the unsheared state) is feasible.

        Not guaranteed: the interval is not symmetric about 0 at finite N,
        and near z = 4 it can lie entirely on one side of 0.
        """
        return bool(self.tau_min <= 0.0 <= self.tau_max)

    @property
    def z_vertex_min(self) -> float:
        """Vertex coordination of ``f_min``: ``2 n_eff_min / n_particles``.

        The contacts with ``f > zero_tol`` over all ``N' = n_particles``
        non-rattler particles of the network, including those that keep no
        such contact (so ``z_vertex <= z_backbone``).
        """
        return 2.0 * self.n_eff_min / self.n_particles

    @property
    def z_vertex_max(self) -> float:
        """Vertex coordination of ``f_max``: ``2 n_eff_max / n_particles``
        (see :attr:`z_vertex_min`)."""
        return 2.0 * self.n_eff_max / self.n_particles

    @property
    def width(self) -> float:
        return self.tau_max - self.tau_min

    @property
    def max_backend_rel_diff(self) -> float:
        """Largest ``rel_diff`` of :attr:`cross_check` (0 if none)."""
        return max((c[3] for c in self.cross_check), default=0.0)


def _normal_stress_difference_range(network, backend) -> str:
    """Describe the feasible range of sigma_xx - sigma_yy at unit trace.

    Called only when F is empty, to say why: near z = 4 the few degrees of
    freedom may not reach sigma_xx = sigma_yy at all.
    """
    S = stress_rows_dense(network)
    Q = constrained_space(network, (S[0] + S[1])[None, :], np.array([1.0]))
    lo, hi = Q.minimize(S[0] - S[1], backend=backend), Q.maximize(S[0] - S[1], backend=backend)
    if lo.status is LPStatus.INFEASIBLE or hi.status is LPStatus.INFEASIBLE:
        return "the network cannot carry any pressure with repulsive forces"
    return (f"at sigma_xx + sigma_yy = 1 the feasible sigma_xx - sigma_yy is "
            f"[{lo.fun:.6g}, {hi.fun:.6g}], which excludes 0")


def _check_options(zero_tol, cross_check_rtol, cross_check) -> tuple[float, float]:
    """Validated ``zero_tol`` and ``cross_check_rtol`` (the backends are checked by the LPs)."""
    message = "{name} must be a finite non-negative number; got {value!r}"
    zero_tol = check_scalar("zero_tol", zero_tol, lo=0.0, error=InvalidOptionError, message=message)
    cross_check_rtol = check_scalar("cross_check_rtol", cross_check_rtol, lo=0.0,
                                    error=InvalidOptionError, message=message)
    if isinstance(cross_check, str):
        raise InvalidOptionError(f"cross_check must be a sequence of backend names, e.g. "
                                 f"('scipy',); got the string {cross_check!r}")
    return zero_tol, cross_check_rtol


def _interval(network, F, obj, backend, strict):
    """The interval LPs of ``obj . f`` over F on one backend (:func:`yielding.interval_lp.solve_interval`).

    Raises EmptyForceSpaceError when an end is infeasible and, with `strict`,
    LPError when one did not end OPTIMAL.
    """
    # c_xy has entries O(1 / n_contacts): the LP is posed with the objective
    # scaled to entries O(1) (see yielding.interval_lp)
    iv = solve_interval(F, obj, scale=obj.size, backend=backend)
    for end in (iv.lower, iv.upper):
        if end.status is LPStatus.INFEASIBLE:
            raise EmptyForceSpaceError(
                f"no repulsive force network balances every grain with "
                f"sigma_xx = sigma_yy = 1/2 ({backend}: {end.message}); "
                f"{_normal_stress_difference_range(network, backend)}")
        if strict:
            end.lp.strict()
    return iv


def _coordination(network, f, zero_tol) -> tuple[float, int, int]:
    if f is None:
        return float("nan"), 0, 0
    return effective_coordination(network, f, zero_tol)


def _cross_checks(network, F, obj, backends, strict, primary, tau_min, tau_max, rtol):
    """Re-solve both LPs on each of `backends`; warn where one differs by more than `rtol`."""
    checks = []
    width = tau_max - tau_min
    for be in backends:
        iv = _interval(network, F, obj, be, strict)
        a, b = iv.lower.value, iv.upper.value
        scale = width if width > 0 else max(abs(tau_max), np.finfo(float).tiny)
        rel = max(abs(a - tau_min), abs(b - tau_max)) / scale
        checks.append((str(be), a, b, float(rel)))
        if not rel <= rtol:
            warnings.warn(f"yield_stress: backend {be!r} gives [{a:.12g}, {b:.12g}], "
                          f"{primary!r} gives [{tau_min:.12g}, {tau_max:.12g}] "
                          f"(relative difference {rel:.3g} > {rtol:g})",
                          YieldingWarning, stacklevel=3)
    return tuple(checks)


def yield_stress(network, *, backend: str = "highs", cross_check=(), strict: bool = True,
                 zero_tol: float = ZERO_TOL, cross_check_rtol: float = 1e-7) -> YieldStress:
    """Exact feasible interval ``[tau_min, tau_max]`` of the shear stress.

    Parameters
    ----------
    network : ContactNetwork
    backend : {"highs", "scipy", "cvxpy"}
        LP backend (:func:`polytope.lp.solve_lp`, the front end behind
        :meth:`polytope.Polytope.maximize`) for the primary solve. ``"highs"``
        runs HiGHS's interior point method with crossover (a vertex, as the
        simplex gives, and faster on large networks; above
        :data:`yielding.interval_lp.CLARABEL_MIN_COLS` contacts CLARABEL's interior point method
        with HiGHS' crossover, backend ``"clarabel+highs"``), ``"scipy"`` the same
        through ``linprog(method="highs-ipm")``; ``"cvxpy"`` (CLARABEL,
        interior point) ends near, not at, a vertex.
    cross_check : sequence of str
        Further backends to re-solve both LPs with; the results and relative
        differences are stored in ``YieldStress.cross_check``.
    strict : bool
        If True (default) an LP that does not end OPTIMAL raises
        :class:`polytope.errors.LPError`; if False the failure is recorded in
        the statuses and the affected end point is ``nan``.
    zero_tol : float
        Threshold for broken contacts in ``z_backbone`` and ``z_vertex``
        (default 1e-6, forces have mean 1).
    cross_check_rtol : float
        A :class:`YieldingWarning` is emitted if a cross-check backend differs
        by more than this (relative to the interval width).

    Returns
    -------
    YieldStress

    Raises
    ------
    EmptyForceSpaceError
        F is empty (the network cannot carry an isotropic pressure).
    polytope.errors.LPError
        With ``strict=True``, an LP ended with a status other than OPTIMAL or
        INFEASIBLE.

    Notes
    -----
    ``tau_max = max {2 c_xy . f : f in F}``, ``tau_min = min {...}`` with F and
    ``c_xy`` from :func:`yielding.force_space_free_shear`. F is bounded
    (``f >= 0`` and ``sum_c f_c |r_c| = sum_c |r_c|``), so both LPs are either
    optimal or infeasible. The equalities are re-solved on the support of each
    optimal vertex (see :func:`yielding.interval_lp.polish_vertex`), and tau recomputed from it. The
    interval is not symmetric about 0 at finite N, and need not contain 0
    near z = 4 (see :attr:`YieldStress.contains_zero`).

    Examples
    --------
    >>> from yielding import contact_network, generate_packing, yield_stress
    >>> net = contact_network(generate_packing(64, z=5.0, rng=1))
    >>> ys = yield_stress(net)
    >>> print(f"[{ys.tau_min:.4f}, {ys.tau_max:.4f}]")
    [-0.3193, 0.3505]
    >>> ys.z_backbone_max, ys.n_eff_max == 2 * ys.n_active_max   # an isostatic vertex
    (4.0, True)
    >>> round(ys.z_vertex_max, 4)                                 # over all N' particles
    3.8125
    """
    zero_tol, cross_check_rtol = _check_options(zero_tol, cross_check_rtol, cross_check)
    F, c_xy = force_space_free_shear(network)
    obj = 2.0 * np.asarray(c_xy)
    iv = _interval(network, F, obj, backend, strict)
    r_min, r_max = iv.lower, iv.upper
    tau_min, tau_max = iv.bounds
    f_min, f_max = r_min.x, r_max.x
    zmin, nemin, namin = _coordination(network, f_min, zero_tol)
    zmax, nemax, namax = _coordination(network, f_max, zero_tol)
    checks = _cross_checks(network, F, obj, cross_check, strict, backend,
                           tau_min, tau_max, cross_check_rtol)
    n_contacts = int(np.asarray(network.pairs).shape[0])
    n_particles = int(np.asarray(network.particles).size)
    return YieldStress(
        tau_min=tau_min, tau_max=tau_max, f_min=_frozen(f_min), f_max=_frozen(f_max),
        z_backbone_min=zmin, z_backbone_max=zmax, n_eff_min=nemin, n_eff_max=nemax,
        n_active_min=namin, n_active_max=namax, zero_tol=zero_tol,
        status_min=r_min.status, status_max=r_max.status,
        message_min=r_min.message, message_max=r_max.message, backend=r_max.backend,
        n_particles=n_particles, n_contacts=n_contacts,
        z=2.0 * n_contacts / n_particles, cross_check=checks)


def _frozen(f):
    """A read-only private float64 copy of an optimal network (None passes through)."""
    return None if f is None else readonly(np.array(f, dtype=np.float64))
