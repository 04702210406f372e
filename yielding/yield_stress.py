"""The exact yield stress of a contact network: the feasible interval of tau.

For a fixed contact network the set of shear stresses ``tau`` that some
balanced repulsive force network can carry (with ``sigma_xx = sigma_yy = 1/2``)
is an interval ``[tau_min, tau_max]``: the image of the convex polytope F under
the linear functional ``tau = 2 sigma_xy``. Its end points are two linear
programs over F. ``tau_m = tau_max`` is the yield stress of Snoeijer,
Ellenbroek, Vlugt & van Hecke, Phys. Rev. Lett. 96, 098001 (2006),
doi:10.1103/PhysRevLett.96.098001 (their Fig. 1a and Eq. 7,
``tau_m ~ 2 (z - 4) / z``).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from polytope.lp import LPStatus, check_backend, solve_lp

from .errors import (EmptyForceSpaceError, InvalidNetworkError, InvalidOptionError,
                     YieldingWarning)
from .force_space import force_space_free_shear

__all__ = ["YieldStress", "yield_stress", "effective_coordination"]

#: Default threshold below which a contact force counts as zero ("broken").
#: Forces are normalised to a (branch-weighted) mean of 1; simplex vertices
#: have exact zeros, interior-point backends (cvxpy) leave residues of
#: 1e-9..1e-8, and genuine vertex forces below 1e-6 are rare.
ZERO_TOL = 1e-6


def effective_coordination(network, f, zero_tol: float = ZERO_TOL) -> tuple[float, int, int]:
    """Coordination number of the contacts that carry force.

    Parameters
    ----------
    network : ContactNetwork
    f : (n_contacts,) array_like of float
        A force network (mean of order 1).
    zero_tol : float
        Contacts with ``f <= zero_tol`` are removed ("broken").

    Returns
    -------
    z_eff : float
        ``2 n_eff / n_active``, with ``n_eff`` the contacts with
        ``f > zero_tol`` and ``n_active`` the particles touching at least one
        of them (particles left with no force-carrying contact are new
        rattlers and are not counted, as rattlers are not counted in
        ``network.z``). ``nan`` if no contact carries force.
    n_eff : int
    n_active : int

    Notes
    -----
    At a vertex of F (a simplex optimum) at most ``rank = 2 n_active`` forces
    are non-zero among the active particles (``2 n_active - 2`` independent
    balance rows plus the two normal-stress rows), so ``z_eff <= 4``: the
    optimal networks at the ends of the tau interval are effectively
    isostatic (paper, Fig. 4e).
    """
    f = np.asarray(f, dtype=np.float64)
    pairs = np.asarray(network.pairs)
    if f.shape != (pairs.shape[0],):
        raise InvalidNetworkError(f"f must have shape ({pairs.shape[0]},); got {f.shape}")
    carrying = f > zero_tol
    n_eff = int(carrying.sum())
    n_active = int(np.unique(pairs[carrying]).size)
    z = 2.0 * n_eff / n_active if n_active else float("nan")
    return z, n_eff, n_active


def _ro(x):
    if x is None:
        return None
    x = np.array(x, dtype=np.float64)
    x.setflags(write=False)
    return x


@dataclass(frozen=True)
class YieldStress:
    """Feasible interval of the shear stress tau for one contact network.

    Attributes
    ----------
    tau_min, tau_max : float
        End points of the feasible interval (``nan`` if the LP failed and
        ``strict=False``). ``tau_max = 2 c_xy @ f_max`` recomputed from the
        optimal network after re-solving the equalities on its support
        (residual ~1e-15; the solver's objective differs by ~1e-12 at most),
        so that ``force_space(network, tau_max)`` contains ``f_max``.
    f_min, f_max : (n_contacts,) ndarray, read-only, or None
        Optimal force networks at ``tau_min`` and ``tau_max``: vertices of F
        (None if the LP failed). The optimal network is not always unique
        (see :func:`yielding.force_space`, Notes); these are the vertices the
        solver ended at.
    z_eff_min, z_eff_max : float
        Effective coordination of ``f_min`` / ``f_max``, see
        :func:`effective_coordination` (contacts with ``f <= zero_tol`` removed,
        particles left without contacts not counted). At a non-degenerate
        vertex ``n_eff = 2 n_active`` exactly, so ``z_eff = 4``: measured 4.000
        for every packing tried (N = 128..1024, z = 4.25..6); the paper's
        Fig. 4e (``z_eff -> z_c`` at tau_m). :attr:`z_eff_all_max` counts all
        particles instead (3.8 to 3.95).
    n_eff_min, n_eff_max, n_active_min, n_active_max : int
        Force-carrying contacts and the particles they touch.
    zero_tol : float
    status_min, status_max : polytope.LPStatus
    message_min, message_max : str
        Solver messages.
    backend : str
        Backend of the primary solve.
    n_particles, n_contacts : int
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
    z_eff_min: float
    z_eff_max: float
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

        Not guaranteed: near z = 4 the interval can lie entirely on one side of
        0 (e.g. N = 256, z = 4.21 admits only tau in [-0.0995, -0.0101]).
        """
        return bool(self.tau_min <= 0.0 <= self.tau_max)

    @property
    def z_eff_all_min(self) -> float:
        """``2 n_eff_min / n_particles``: like ``z_eff_min`` but counting the
        particles left without force-carrying contacts (3.8 to 3.95 measured)."""
        return 2.0 * self.n_eff_min / self.n_particles

    @property
    def z_eff_all_max(self) -> float:
        """``2 n_eff_max / n_particles`` (see :attr:`z_eff_all_min`)."""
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
    import scipy.sparse as sp

    from polytope import Polytope

    from .force_space import force_balance_matrix, stress_rows

    B = force_balance_matrix(network)
    S = stress_rows(network).toarray()
    Q = Polytope(sp.vstack([B, sp.csr_array((S[0] + S[1])[None, :])], format="csr"),
                 np.concatenate([np.zeros(B.shape[0]), [1.0]]))
    lo, hi = Q.minimize(S[0] - S[1], backend=backend), Q.maximize(S[0] - S[1], backend=backend)
    if lo.status is LPStatus.INFEASIBLE or hi.status is LPStatus.INFEASIBLE:
        return "the network cannot carry any pressure with repulsive forces"
    return (f"at sigma_xx + sigma_yy = 1 the feasible sigma_xx - sigma_yy is "
            f"[{lo.fun:.6g}, {hi.fun:.6g}], which excludes 0")


def _polish_vertex(F, x: np.ndarray) -> np.ndarray:
    """Re-solve the equalities on the support of a vertex (basic solution).

    An LP vertex satisfies ``A x = b`` only to the solver's primal tolerance
    (measured: residuals 1e-13 to 1e-9 at N = 128..1024). At the end points of
    the tau interval F_tau is a single point (or a thin face), so a residual of
    1e-9 can decide whether ``force_space(network, tau_max)`` is empty. With
    ``S = {x > 0}`` (non-zero basic variables: linearly independent columns)
    the least-squares correction ``d`` of ``A_S d = b - A x`` is computed from
    the sparse augmented system ``[[I, A_S], [A_S^T, 0]] [r; d] = [b - A x; 0]``
    (one sparse LU; the two dense stress rows make ``A_S^T A_S`` dense, the
    augmented system avoids that), with one step of iterative refinement:
    residuals of about 1e-15 remain. Interior-point answers (no exact zeros,
    more support columns than rows) and failures are returned unchanged.
    """
    import scipy.sparse as sp
    import scipy.sparse.linalg as sla

    S = np.flatnonzero(x > 0)
    if S.size == 0 or S.size > F.m:
        return x
    A = F.A.tocsc()[:, S]
    m, k = A.shape
    g = np.array(x, dtype=np.float64)
    r0 = float(np.abs(F.b - F.A @ g).max())
    K = sp.block_array([[sp.eye_array(m), A], [A.T, None]], format="csc")
    try:
        with warnings.catch_warnings():
            # a singular system (dependent support) is detected below
            warnings.simplefilter("ignore", sla.MatrixRankWarning)
            lu = sla.splu(K)
            for _ in range(2):
                sol = lu.solve(np.concatenate([F.b - F.A @ g, np.zeros(k)]))
                if not np.all(np.isfinite(sol)):
                    return x
                g[S] += sol[m:]
    except RuntimeError:        # "Factor is exactly singular"
        return x
    r1 = float(np.abs(F.b - F.A @ g).max())
    if not (r1 <= r0 and np.all(g[S] >= 0)):
        return x
    return g


#: HiGHS options of the two interval LPs: interior point + crossover ends at a
#: vertex like the simplex, and was 3x faster than the default dual simplex at
#: N = 1024, z = 6 (0.31 s vs 1.0 s), with the same optimum to 2e-15.
_HIGHS_LP_OPTIONS = {"solver": "ipm", "run_crossover": "on"}
#: The same for the scipy backend (linprog's "highs-ipm" runs crossover):
#: measured N = 1024, z = 5.5 and 6, 0.24-0.25 CPU s against 0.49-0.53 s with
#: linprog's default, the same vertex (same support) and optimum to 3e-15.
_SCIPY_LP_OPTIONS = {"method": "highs-ipm"}
_LP_OPTIONS = {"highs": _HIGHS_LP_OPTIONS, "scipy": _SCIPY_LP_OPTIONS}


def _solve(F, c, sense, backend):
    # lp.solve_lp is the front end behind Polytope.maximize; called directly
    # only to pass the HiGHS options above (Polytope.maximize takes none).
    check_backend(backend)
    return solve_lp(c, A_eq=F.A, b_eq=F.b, lb=0.0, maximize=sense > 0, backend=backend,
                    options=_LP_OPTIONS.get(backend))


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
        simplex gives, in a third of the time at N = 1024), ``"scipy"`` the
        same through ``linprog(method="highs-ipm")``; ``"cvxpy"``
        (CLARABEL, interior point) ends near, not at, a vertex.
    cross_check : sequence of str
        Further backends to re-solve both LPs with; the results and relative
        differences are stored in ``YieldStress.cross_check``.
    strict : bool
        If True (default) an LP that does not end OPTIMAL raises
        :class:`polytope.errors.LPError`; if False the failure is recorded in
        the statuses and the affected end point is ``nan``.
    zero_tol : float
        Threshold for broken contacts in ``z_eff`` (default 1e-6, forces have
        mean 1).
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
    optimal vertex (see ``_polish_vertex``), and tau recomputed from it. The interval is not symmetric about 0 at finite N,
    and need not contain 0 near z = 4 (see :attr:`YieldStress.contains_zero`).
    """
    for name, v in (("zero_tol", zero_tol), ("cross_check_rtol", cross_check_rtol)):
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)) \
                or not (np.isfinite(v) and v >= 0):
            raise InvalidOptionError(f"{name} must be a finite non-negative number; got {v!r}")
    zero_tol, cross_check_rtol = float(zero_tol), float(cross_check_rtol)
    if isinstance(cross_check, str):
        raise InvalidOptionError(f"cross_check must be a sequence of backend names, e.g. "
                                 f"('scipy',); got the string {cross_check!r}")
    F, c_xy = force_space_free_shear(network)
    obj = 2.0 * np.asarray(c_xy)
    # c_xy has entries O(1 / n_contacts): solvers' absolute dual / gap
    # tolerances (1e-7 .. 1e-10) are then loose relative to the objective.
    # The LP is posed with the objective scaled to entries O(1) (the optimum
    # is the same; tau is recomputed from the vertex): measured at N = 1024,
    # z = 5, the CLARABEL-vs-HiGHS difference drops from 1.6e-7 to 1.3e-9.
    lp_obj = obj * obj.size

    def solve_both(be):
        out = []
        for sense in (-1, +1):
            r = _solve(F, lp_obj, sense, be)
            if r.status is LPStatus.INFEASIBLE:
                raise EmptyForceSpaceError(
                    f"no repulsive force network balances every grain with "
                    f"sigma_xx = sigma_yy = 1/2 ({be}: {r.message}); "
                    f"{_normal_stress_difference_range(network, be)}")
            if strict:
                r.strict()
            out.append(r)
        return out

    r_min, r_max = solve_both(backend)

    def end(r):
        if r.status is LPStatus.OPTIMAL and r.x is not None:
            x = _polish_vertex(F, r.x)
            return float(obj @ x), x
        return float("nan"), None

    tau_min, f_min = end(r_min)
    tau_max, f_max = end(r_max)
    if tau_min > tau_max and tau_min - tau_max <= 1e-12 * max(1.0, abs(tau_max)):
        # F is a single point (e.g. n_contacts = 2 n_particles): the two polished
        # vertices coincide and their tau differ by rounding only (measured
        # 1.2e-16, in either order); an interval with tau_min > tau_max would be
        # refused by force_space as malformed instead of deciding feasibility.
        tau_min = tau_max

    def zeff(f):
        if f is None:
            return float("nan"), 0, 0
        return effective_coordination(network, f, zero_tol)

    zmin, nemin, namin = zeff(f_min)
    zmax, nemax, namax = zeff(f_max)

    checks = []
    width = tau_max - tau_min
    for be in cross_check:
        s_min, s_max = solve_both(be)
        a, _ = end(s_min)
        b, _ = end(s_max)
        scale = width if width > 0 else max(abs(tau_max), np.finfo(float).tiny)
        rel = max(abs(a - tau_min), abs(b - tau_max)) / scale
        checks.append((str(be), a, b, float(rel)))
        if not rel <= cross_check_rtol:
            warnings.warn(f"yield_stress: backend {be!r} gives [{a:.12g}, {b:.12g}], "
                          f"{backend!r} gives [{tau_min:.12g}, {tau_max:.12g}] "
                          f"(relative difference {rel:.3g} > {cross_check_rtol:g})",
                          YieldingWarning, stacklevel=2)

    pairs = np.asarray(network.pairs)
    n_particles = int(np.asarray(network.particles).size)
    return YieldStress(
        tau_min=tau_min, tau_max=tau_max, f_min=_ro(f_min), f_max=_ro(f_max),
        z_eff_min=zmin, z_eff_max=zmax, n_eff_min=nemin, n_eff_max=nemax,
        n_active_min=namin, n_active_max=namax, zero_tol=zero_tol,
        status_min=r_min.status, status_max=r_max.status,
        message_min=r_min.message, message_max=r_max.message, backend=r_max.backend,
        n_particles=n_particles, n_contacts=int(pairs.shape[0]),
        z=2.0 * pairs.shape[0] / n_particles, cross_check=tuple(checks))
