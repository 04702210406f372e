r"""Frictional force networks: normal and tangential contact forces under Coulomb's law.

A force network of a packing of frictional disks has two numbers per contact,
the normal force ``f_n >= 0`` (repulsive, along ``normal``) and the tangential
force ``f_t`` (along ``t = normal`` rotated by +90 degrees), with Coulomb's
condition ``|f_t| <= mu f_n``. Every grain balances its forces (two rows) and
its torque (one row), and the network carries the imposed stress
``sigma_xx = sigma_yy = 1/2``, ``sigma_xy = tau/2`` normalised as in
:func:`yielding.stress_rows`. This is the force network ensemble of
Snoeijer, Ellenbroek, Vlugt & van Hecke, Phys. Rev. Lett. 96, 098001 (2006),
doi:10.1103/PhysRevLett.96.098001, with friction (as in Snoeijer, Vlugt, van
Hecke & van Saarloos, Phys. Rev. Lett. 92, 054302 (2004),
doi:10.1103/PhysRevLett.92.054302, and Unger, Kertesz & Wolf, Phys. Rev. Lett.
94, 178001 (2005), doi:10.1103/PhysRevLett.94.178001).

Coordinates
-----------
In 2D the Coulomb cone is two linear inequalities per contact. With
``u_+ = (f_n + f_t / mu) / 2 >= 0`` and ``u_- = (f_n - f_t / mu) / 2 >= 0``,
i.e. ``f_n = u_+ + u_-``, ``f_t = mu (u_+ - u_-)``, the frictional force
space is a polytope ``{x = (u_+, u_-) : A x = b, x >= 0}`` in standard form:
a linear change of variables with a constant Jacobian, so the flat measure
on ``(f_n, f_t)`` is the flat measure on ``x`` and the whole engine
(:class:`polytope.Polytope`, the exact LPs, :func:`polytope.sample`) applies
unchanged. ``u_+ = 0`` (``u_- = 0``) is a contact sliding with ``f_t = -mu
f_n`` (``+mu f_n``). The two limits have their own coordinates
(:class:`FrictionalForceSpace`): ``mu = 0`` is exactly the frictionless
space of :func:`yielding.force_space` (``x = f_n``, ``f_t = 0``), and
``mu = inf`` leaves ``f_t`` free, written ``f_t = f_+ - f_-`` with ``x =
(f_n, f_+, f_-)``: exact for the LPs, but unbounded along ``f_+ = f_-`` and
not a flat measure on the forces, so it is not sampled.

Sign conventions and the contact point
--------------------------------------
Contact ``c`` joins ``i = pairs[c, 0]`` and ``j = pairs[c, 1]``,
``normal[c]`` points from ``j`` to ``i`` (:mod:`yielding.balance`). The
force on ``i`` is ``f_n n + f_t t`` with ``t = (-n_y, n_x)``; ``j`` gets the
opposite. The contact point lies on the branch vector at the midpoint of the
overlap (of the gap, for a pair inside a soft potential's range but not
overlapping): at distance ``a_i = (d + R_i - R_j) / 2`` from the centre of
``i`` and ``a_j = (d + R_j - R_i) / 2`` from that of ``j``, ``d = |r|``; for
touching hard disks ``a_i = R_i``. Both grains then feel the torque
``-a f_t`` (``n x t = 1``), and since ``a_i + a_j = d`` exactly, the sum of
all torques is ``-sum_c d_c f_t,c = V (sigma_xy - sigma_yx)``: where every
grain balances its torque the stress is symmetric identically.

Stress
------
``sigma_ab = (1/V) sum_c F_c,a r_c,b`` with ``F_c = f_n n + f_t t`` and ``V =
sum_c |r_c|`` (:func:`yielding.stress_rows`). Its trace involves ``f_n``
only (``t`` is perpendicular to ``r``), so ``sigma_xx + sigma_yy = 1`` is
still the branch-weighted mean normal force. The imposed rows are
``sigma_xx``, ``sigma_yy`` and the symmetric shear ``(sigma_xy + sigma_yx) /
2 = tau / 2``; the antisymmetric part is not imposed (it vanishes with
torque balance in a periodic box, and is free where boundary grains take
torques from walls).

Boundary grains
---------------
As for the frictionless space, grains of ``network.boundary`` (held by walls
with unknown forces and torques) have neither force nor torque rows.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from polytope import Polytope
from polytope.lp import LPStatus, solve_lp
from polytope.validation import check_array, check_scalar, readonly

from .balance import balance_blocks, checked_geometry, force_balance_matrix, stress_rows_dense
from .errors import (EmptyForceSpaceError, InfeasibleStressError, InvalidNetworkError,
                     InvalidOptionError, InvalidStressError)
from .interval_lp import resolve_by_simplex, solve_interval
from .yield_stress import ZERO_TOL

__all__ = ["frictional_direction_space", "ShearRay", "shear_ray", "MOBILISED_EPS", "FrictionalForceSpace", "FrictionalYieldStress", "FrictionDimension",
           "contact_levers", "tangential_balance_matrix", "torque_balance_matrix",
           "frictional_stress_rows", "frictional_stress_tensor", "frictional_free_shear",
           "frictional_force_space", "frictional_space_of", "frictional_yield_stress", "friction_dimension",
           "mobilisation"]

#: A contact is fully mobilised when ``|f_t| >= (1 - MOBILISED_EPS) mu f_n``.
MOBILISED_EPS = 1e-3


# ---------------------------------------------------------------- inputs

def _checked_mu(mu) -> float:
    """``mu`` as a float in ``[0, inf]`` (inf allowed; NaN, negative, non-real refused)."""
    if isinstance(mu, numbers.Real) and not isinstance(mu, (bool, np.bool_)) and mu == math.inf:
        return math.inf     # no sliding at all; check_scalar takes finite numbers only
    return check_scalar("mu", mu, lo=0.0, error=InvalidOptionError,
                        message="mu must be a real friction coefficient in [0, inf]; got mu = {value!r}")


def contact_levers(network) -> tuple[np.ndarray, np.ndarray]:
    """Distances from each grain's centre to the contact point (midpoint of the overlap).

    Parameters
    ----------
    network : ContactNetwork
        With ``radii`` (the torques need them).

    Returns
    -------
    a_i, a_j : (n_contacts,) float
        ``a_i = (d + R_i - R_j) / 2`` and ``a_j = (d + R_j - R_i) / 2`` for
        ``i, j = pairs[c]``, ``d = length[c]``; ``a_i + a_j = d``.

    Raises
    ------
    InvalidNetworkError
        The network has no radii, radii of the wrong shape or not positive,
        or a contact whose overlap midpoint is not between the centres
        (``d <= |R_i - R_j|``: one disk holds the other's centre).

    Examples
    --------
    >>> import numpy as np
    >>> from yielding import ContactNetwork
    >>> net = ContactNetwork.from_contacts([[0.0, 0.0], [1.1, 0.0]], [(0, 1)], radii=[0.5, 0.7],
    ...                                    remove_rattlers=False)
    >>> [a.round(12).tolist() for a in contact_levers(net)]
    [[0.45], [0.65]]
    """
    _, _, length, _ = checked_geometry(network)
    radii = getattr(network, "radii", None)
    if radii is None:
        raise InvalidNetworkError(
            "network.radii is None: torques need the grains' radii (the lever arm of each "
            "tangential force); build the network from a packing or pass radii= to "
            "ContactNetwork.from_contacts")
    r = check_array("network.radii", radii, shape=(int(network.n_total),), lo=0.0, lo_open=True,
                    error=InvalidNetworkError)
    pairs = np.asarray(network.pairs)
    ri, rj = r[pairs[:, 0]], r[pairs[:, 1]]
    a_i, a_j = 0.5 * (length + ri - rj), 0.5 * (length + rj - ri)
    bad = (a_i <= 0) | (a_j <= 0)
    if np.any(bad):
        c = int(np.flatnonzero(bad)[0])
        raise InvalidNetworkError(
            f"contact {c} = {tuple(pairs[c])}: centre distance {length[c]!r} <= |R_i - R_j| = "
            f"{abs(ri[c] - rj[c])!r}; the contact point is not between the centres")
    return a_i, a_j


# ---------------------------------------------------------------- linear maps

def _tangents(normal: np.ndarray) -> np.ndarray:
    """``t = n`` rotated by +90 degrees: ``(-n_y, n_x)``."""
    return np.column_stack([-normal[:, 1], normal[:, 0]])


def _rows_on_grains(network, values_i, values_j, width: int) -> sp.csr_array:
    """Sparse ``(width * n_balanced, n_contacts)``: contact ``c`` adds ``values_i[c]`` to the rows
    of grain ``pairs[c, 0]`` and ``values_j[c]`` to those of ``pairs[c, 1]`` (balanced grains only)."""
    local, _, _, _ = checked_geometry(network)
    block, n_b = balance_blocks(network)
    local = block[local]
    n_c = local.shape[0]
    rows, cols, vals = [], [], []
    for end, v in ((0, values_i), (1, values_j)):
        on = local[:, end] >= 0
        for k in range(width):
            rows.append(width * local[on, end] + k)
            cols.append(np.flatnonzero(on))
            vals.append(v[on, k])
    return sp.csr_array((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                        shape=(width * n_b, n_c))


def tangential_balance_matrix(network) -> sp.csr_array:
    """Force-balance rows of the tangential forces.

    Returns
    -------
    B_t : (2 n_balanced, n_contacts) scipy.sparse.csr_array
        Rows as in :func:`yielding.force_balance_matrix` (x and y of each
        balanced grain); column ``c`` holds ``+t_c`` in the rows of
        ``pairs[c, 0]`` and ``-t_c`` in those of ``pairs[c, 1]``. The net
        force on the balanced grains is ``B_n f_n + B_t f_t``.
    """
    _, _, _, normal = checked_geometry(network)
    t = _tangents(normal)
    return _rows_on_grains(network, t, -t, 2)


def torque_balance_matrix(network) -> sp.csr_array:
    """Torque-balance rows: the net torque on every balanced grain, from the tangential forces.

    Returns
    -------
    T : (n_balanced, n_contacts) scipy.sparse.csr_array
        ``(T f_t)[k]`` is the torque (z component) on grain
        ``network.balanced[k]``: ``-a f_t`` from each of its contacts, ``a``
        the lever arm of :func:`contact_levers`. Normal forces act through
        the centres and exert none.
    """
    a_i, a_j = contact_levers(network)
    return _rows_on_grains(network, -a_i[:, None], -a_j[:, None], 1)


def frictional_stress_rows(network) -> tuple[np.ndarray, np.ndarray]:
    """Stress components as linear maps of the normal and the tangential forces.

    Returns
    -------
    S_n, S_t : (4, n_contacts) float
        Rows ``sigma_xx, sigma_yy, sigma_xy, sigma_yx`` with ``sigma_ab =
        (1/V) sum_c F_c,a r_c,b``, ``F_c = f_n n + f_t t`` the force on
        ``pairs[c, 0]``: ``sigma = S_n @ f_n + S_t @ f_t``. ``S_n`` is
        :func:`yielding.stress_rows` (with ``sigma_yx = sigma_xy``).
    """
    _, branch, length, normal = checked_geometry(network)
    V = float(length.sum())
    t = _tangents(normal)
    base = stress_rows_dense(network)
    S_n = np.vstack([base[0], base[1], base[2], base[2]])
    S_t = np.vstack([t[:, 0] * branch[:, 0], t[:, 1] * branch[:, 1],
                     t[:, 0] * branch[:, 1], t[:, 1] * branch[:, 0]]) / V
    return S_n, S_t


def frictional_stress_tensor(network, f_n, f_t) -> np.ndarray:
    """Stress tensor ``[[s_xx, s_xy], [s_yx, s_yy]]`` of a frictional force network.

    Parameters
    ----------
    network : ContactNetwork
    f_n, f_t : (n_contacts,) array_like of float

    Returns
    -------
    (2, 2) float
        Not symmetrised: ``s_xy - s_yx = -(1/V) sum_c |r_c| f_t,c``, which is
        ``1/V`` times the total torque (zero when every grain balances).
    """
    from .contacts import check_forces

    S_n, S_t = frictional_stress_rows(network)
    s = S_n @ check_forces(f_n, S_n.shape[1]) + S_t @ check_forces(f_t, S_t.shape[1])
    return np.array([[s[0], s[2]], [s[3], s[1]]])


def mobilisation(f_n, f_t, mu: float) -> np.ndarray:
    """``|f_t| / (mu f_n)`` per contact (``nan`` where ``f_n = 0`` or ``mu`` is 0 or inf).

    Works on any shape (e.g. ``(n_samples, n_contacts)``).
    """
    mu = _checked_mu(mu)
    f_n, f_t = np.asarray(f_n, dtype=np.float64), np.asarray(f_t, dtype=np.float64)
    if mu == 0 or math.isinf(mu):
        return np.full(np.broadcast(f_n, f_t).shape, np.nan)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(f_n > 0, np.abs(f_t) / (mu * f_n), np.nan)


# ---------------------------------------------------------------- coordinates

def _representation(mu: float) -> str:
    return "normal" if mu == 0 else ("split" if math.isinf(mu) else "coulomb")


def _coordinate_map(mu: float, n_c: int) -> tuple[sp.csr_array, sp.csr_array]:
    """Sparse ``M_n, M_t`` with ``f_n = M_n x``, ``f_t = M_t x`` in the coordinates of ``mu``."""
    eye = sp.eye_array(n_c, format="csr")
    zero = sp.csr_array((n_c, n_c))
    rep = _representation(mu)
    if rep == "normal":
        return eye, zero
    if rep == "split":
        return sp.hstack([eye, zero, zero], format="csr"), sp.hstack([zero, eye, -eye], format="csr")
    return sp.hstack([eye, eye], format="csr"), sp.hstack([mu * eye, -mu * eye], format="csr")


def _system(network, mu: float):
    """``(A, b, c_xy)``: balance, torque, sigma_xx, sigma_yy rows in the coordinates of ``mu``,
    and the symmetric shear row ``sigma_xy`` (tau = 2 c_xy . x)."""
    B_n = force_balance_matrix(network)
    S_n, S_t = frictional_stress_rows(network)
    n_c = S_n.shape[1]
    M_n, M_t = _coordinate_map(mu, n_c)
    sym_n, sym_t = 0.5 * (S_n[2] + S_n[3]), 0.5 * (S_t[2] + S_t[3])
    if mu == 0:
        A = sp.vstack([B_n, sp.csr_array(S_n[:2])], format="csr")
        c_xy = sym_n
    else:
        B_t, T = tangential_balance_matrix(network), torque_balance_matrix(network)
        blocks = [B_n @ M_n + B_t @ M_t, T @ M_t, sp.csr_array(S_n[:2]) @ M_n + sp.csr_array(S_t[:2]) @ M_t]
        A = sp.vstack(blocks, format="csr")
        c_xy = M_n.T @ sym_n + M_t.T @ sym_t
    b = np.zeros(A.shape[0])
    b[-2:] = 0.5
    return A, b, np.asarray(c_xy, dtype=np.float64)


def frictional_direction_space(network, mu, theta) -> tuple[Polytope, np.ndarray]:
    """Frictional force space at pressure 1/2 with the deviator along ``D(theta)``, and ``t = q/p``.

    The force and torque balanced Coulomb networks with ``sigma_xx + sigma_yy = 1`` and no
    deviator along ``D(theta + pi/4)`` (:mod:`yielding.yield_surface`), in the coordinates of
    ``mu``; ``t = objective @ x`` is the ratio of deviator to pressure along ``D(theta)``. The
    stress is the symmetric part of ``S_n f_n + S_t f_t`` (torque balance makes it symmetric).
    At ``theta = pi/4`` it is :func:`frictional_free_shear`'s F with ``t = tau``.

    Returns
    -------
    F : polytope.Polytope
    objective : (n,) float, read-only
    """
    mu = _checked_mu(mu)
    B_n = force_balance_matrix(network)
    S_n, S_t = frictional_stress_rows(network)
    M_n, M_t = _coordinate_map(mu, S_n.shape[1])
    rows = [sp.csr_array(S_n[k][None, :]) @ M_n + sp.csr_array(S_t[k][None, :]) @ M_t for k in range(4)]
    xx, yy, xy = rows[0], rows[1], 0.5 * (rows[2] + rows[3])
    c2, s2 = math.cos(2.0 * theta), math.sin(2.0 * theta)
    dev = 0.5 * (xx - yy)
    blocks = [B_n @ M_n] if mu == 0 else [B_n @ M_n + tangential_balance_matrix(network) @ M_t,
                                          torque_balance_matrix(network) @ M_t]
    A = sp.vstack(blocks + [xx + yy, -s2 * dev + c2 * xy], format="csr")
    b = np.zeros(A.shape[0])
    b[-2] = 1.0
    obj = (2.0 * (c2 * dev + s2 * xy)).toarray().ravel()
    return Polytope(A, b), readonly(obj)


def frictional_free_shear(network, mu) -> tuple[Polytope, np.ndarray]:
    """Frictional force space F with the shear stress free.

    Parameters
    ----------
    network : ContactNetwork
        With radii when ``mu > 0`` (torques).
    mu : float
        Friction coefficient in ``[0, inf]``.

    Returns
    -------
    F : polytope.Polytope
        Balanced (forces and torques), Coulomb, ``sigma_xx = sigma_yy = 1/2``,
        in the coordinates of ``mu`` (module docstring). At ``mu = 0`` it is
        :func:`yielding.force_space_free_shear`'s F, row for row.
    c_xy : (n,) float, read-only
        ``tau = 2 c_xy @ x`` (symmetric shear stress).
    """
    mu = _checked_mu(mu)
    A, b, c_xy = _system(network, mu)
    return Polytope(A, b), readonly(c_xy)


# ---------------------------------------------------------------- the force space

@dataclass(frozen=True, eq=False)
class FrictionalForceSpace:
    """The frictional force space F_tau(mu) as a polytope, with the map back to the forces.

    Attributes
    ----------
    P : polytope.Polytope
        ``{x : A x = b, x >= 0}`` in the coordinates of :attr:`representation`.
    mu, tau : float
    representation : {"normal", "coulomb", "split"}
        ``"normal"`` (``mu = 0``): ``x = f_n``, ``f_t = 0``, n = n_contacts;
        ``"coulomb"`` (``0 < mu < inf``): ``x = (u_+, u_-)``, ``f_n = u_+ +
        u_-``, ``f_t = mu (u_+ - u_-)``, n = 2 n_contacts;
        ``"split"`` (``mu = inf``): ``x = (f_n, f_+, f_-)``, ``f_t = f_+ -
        f_-``, n = 3 n_contacts.
    n_contacts : int
    contact_of : (n,) int, read-only
        The contact each coordinate belongs to.
    flat : bool
        Whether the uniform measure on P is the flat measure on the force
        networks ``(f_n, f_t)`` (False only for ``"split"``, which is also
        unbounded: use it for LPs, not for sampling).
    """

    P: Polytope
    mu: float
    tau: float
    representation: str
    n_contacts: int
    contact_of: np.ndarray = field(repr=False)

    @property
    def flat(self) -> bool:
        return self.representation != "split"

    def forces(self, x) -> tuple[np.ndarray, np.ndarray]:
        """``(f_n, f_t)`` of one point ``(n,)`` or many ``(..., n)`` of P."""
        x = np.asarray(x, dtype=np.float64)
        if x.shape[-1:] != (self.P.n,):
            raise InvalidStressError(f"x must have last axis of length {self.P.n}; got shape {x.shape}")
        n_c = self.n_contacts
        if self.representation == "normal":
            return x.copy(), np.zeros_like(x)
        if self.representation == "split":
            return x[..., :n_c].copy(), x[..., n_c:2 * n_c] - x[..., 2 * n_c:]
        up, um = x[..., :n_c], x[..., n_c:]
        return up + um, self.mu * (up - um)

    def coordinates(self, f_n, f_t) -> np.ndarray:
        """The point of P's coordinates of a force network (inverse of :meth:`forces`; for
        ``"split"`` the one with ``min(f_+, f_-) = 0``)."""
        f_n, f_t = np.asarray(f_n, dtype=np.float64), np.asarray(f_t, dtype=np.float64)
        if self.representation == "normal":
            return f_n.copy()
        if self.representation == "split":
            return np.concatenate([f_n, np.maximum(f_t, 0), np.maximum(-f_t, 0)], axis=-1)
        return np.concatenate([0.5 * (f_n + f_t / self.mu), 0.5 * (f_n - f_t / self.mu)], axis=-1)

    def coordinate_labels(self, contact_labels) -> np.ndarray:
        """Labels of P's coordinates from labels per contact (e.g. contact-angle bins), for
        :class:`polytope.LabelMean` / :class:`polytope.LabelHistogram`."""
        lab = np.asarray(contact_labels)
        if lab.shape != (self.n_contacts,):
            raise InvalidStressError(f"contact_labels must have shape ({self.n_contacts},); got {lab.shape}")
        return lab[self.contact_of]


def frictional_space_of(P, mu, tau, n_contacts) -> FrictionalForceSpace:
    """A :class:`FrictionalForceSpace` around a polytope ``P`` in this module's coordinates at ``mu``.

    Parameters
    ----------
    P : polytope.Polytope
        Over the coordinates of the representation that ``mu`` selects
        (normal forces only at mu = 0, Coulomb pairs, or split tangential
        parts at mu = inf), with whatever stress rows the caller imposed.
    mu : float
    tau : float
        The stress coordinate recorded with it.
    n_contacts : int

    Returns
    -------
    FrictionalForceSpace
    """
    rep = _representation(mu)
    k = {"normal": 1, "coulomb": 2, "split": 3}[rep]
    return FrictionalForceSpace(P=P, mu=mu, tau=float(tau), representation=rep, n_contacts=n_contacts,
                                contact_of=readonly(np.tile(np.arange(n_contacts), k)))


def frictional_force_space(network, tau, mu, *, interval=None, backend: str = "highs") -> FrictionalForceSpace:
    """Frictional force space F_tau(mu): balanced, Coulomb networks carrying shear stress tau.

    Parameters
    ----------
    network : ContactNetwork
        With radii when ``mu > 0``.
    tau : float
        ``tau = 2 sigma_xy`` (symmetric part) at ``sigma_xx = sigma_yy = 1/2``;
        must lie in the feasible interval of this ``mu``.
    mu : float
        Friction coefficient in ``[0, inf]``.
    interval : FrictionalYieldStress or (float, float), optional
        The feasible interval of tau at this mu, if known (trusted as given;
        a :class:`FrictionalYieldStress` of another mu or network is refused).
    backend : str
        LP backend for the interval when it is not given.

    Returns
    -------
    FrictionalForceSpace
        Generic dimension ``2 n_contacts - 3 n_particles - 1`` for ``mu > 0``
        in a periodic box (:func:`friction_dimension`). At an end point of
        the interval, the optimal face of the yield LP (as
        :func:`yielding.force_space` does).

    Raises
    ------
    InvalidOptionError
        ``mu`` negative, NaN or not a real number.
    InvalidNetworkError
        ``mu > 0`` and the network has no radii.
    InvalidStressError, InfeasibleStressError, EmptyForceSpaceError

    Examples
    --------
    >>> from yielding import contact_network, generate_packing
    >>> net = contact_network(generate_packing(64, z=5.0, rng=1))
    >>> ys = frictional_yield_stress(net, 0.3)
    >>> S = frictional_force_space(net, 0.5 * ys.tau_max, 0.3, interval=ys)
    >>> S.representation, S.P.n == 2 * net.n_contacts
    ('coulomb', True)
    >>> S.P.dim == 2 * net.n_contacts - 3 * net.n_particles - 1
    True
    """
    mu = _checked_mu(mu)
    t = check_scalar("tau", tau, error=InvalidStressError,
                     message="tau must be a finite real number; got {value!r} ({type})")
    if interval is None:
        interval = frictional_yield_stress(network, mu, backend=backend)
    lo, hi = _interval_of(interval, network, mu)
    if t < lo or t > hi:
        raise InfeasibleStressError(t, lo, hi, detail=f"mu = {mu:g}")
    A, b, c_xy = _system(network, mu)
    n_c = int(np.asarray(network.pairs).shape[0])
    if t == hi or t == lo:
        F = Polytope(A, b)
        P = F.optimal_face(c_xy, sense="max" if t == hi else "min").face
    else:
        P = Polytope(sp.vstack([A, sp.csr_array(c_xy[None, :])], format="csr"), np.r_[b, 0.5 * t])
    return frictional_space_of(P, mu, t, n_c)


def _interval_of(interval, network, mu) -> tuple[float, float]:
    if isinstance(interval, FrictionalYieldStress):
        if interval.n_contacts != int(np.asarray(network.pairs).shape[0]) or interval.mu != mu:
            raise InvalidStressError(
                f"interval belongs to mu = {interval.mu:g} and {interval.n_contacts} contacts, "
                f"not to mu = {mu:g} and this network")
        lo, hi = interval.tau_min, interval.tau_max
    else:
        try:
            lo, hi = (float(v) for v in interval)
        except (TypeError, ValueError) as e:
            raise InvalidStressError(f"interval must be a FrictionalYieldStress or a pair "
                                     f"(tau_min, tau_max); got {interval!r}") from e
    if not (lo <= hi) or math.isnan(lo) or math.isnan(hi):
        raise InvalidStressError(f"interval must have tau_min <= tau_max; got ({lo!r}, {hi!r})")
    return lo, hi


# ---------------------------------------------------------------- yield stress

@dataclass(frozen=True)
class FrictionalYieldStress:
    """Feasible interval of tau for one contact network at friction coefficient mu.

    Attributes
    ----------
    mu : float
    tau_min, tau_max : float
        End points; ``-inf`` / ``inf`` when unbounded, which at ``mu = inf``
        is stated only with a certificate (``ray_min``, ``ray_max``: a
        tangential self-stress that shears, :func:`shear_ray`); ``nan`` when
        the LP failed with ``strict=False`` (an "unbounded" or "infeasible"
        answer at ``mu = inf`` without a certificate is such a failure).
    status_min, status_max : polytope.LPStatus
    message_min, message_max : str
    f_n_max, f_t_max, f_n_min, f_t_min : (n_contacts,) float or None
        The optimal networks (LP vertices, polished) at the two ends.
    n_mobilised_max, n_mobilised_min : int
        Contacts with ``f_n > zero_tol`` and ``|f_t| >= (1 - MOBILISED_EPS) mu f_n``
        at each end (0 for ``mu`` 0 or inf).
    n_carrying_max, n_carrying_min : int
        Contacts with ``f_n > zero_tol``.
    backend : str
    n_particles, n_contacts : int
    z : float
    ray_min, ray_max : ShearRay or None
        At ``mu = inf``, for an end whose LP did not end optimal: the homogeneous LP that
        decides boundedness (None where the optimum itself is finite, or mu is finite).
    """

    mu: float
    tau_min: float
    tau_max: float
    status_min: LPStatus
    status_max: LPStatus
    message_min: str = field(repr=False)
    message_max: str = field(repr=False)
    f_n_min: np.ndarray | None = field(repr=False)
    f_t_min: np.ndarray | None = field(repr=False)
    f_n_max: np.ndarray | None = field(repr=False)
    f_t_max: np.ndarray | None = field(repr=False)
    n_mobilised_min: int
    n_mobilised_max: int
    n_carrying_min: int
    n_carrying_max: int
    backend: str
    n_particles: int
    n_contacts: int
    z: float
    ray_min: object = None
    ray_max: object = None

    @property
    def tau_m(self) -> float:
        """The yield stress ``tau_m = tau_max``."""
        return self.tau_max

    @property
    def contains_zero(self) -> bool:
        return bool(self.tau_min <= 0.0 <= self.tau_max)

    @property
    def tensile_at_yield(self) -> bool:
        """``tau_max > 1``: the minor principal stress ``(1 - tau_m)/2`` is tensile at yield, which
        Coulomb contacts allow (a frictionless network cannot: its tau_m <= 1)."""
        return bool(self.tau_max > 1.0)


def _frictionless_feasible(network, backend) -> bool:
    """Whether F(mu = 0) is non-empty: then every F(mu) is (the Coulomb cones nest), and an
    "infeasible" verdict at mu > 0 is a solver failure, reported as such (nan), not an empty space."""
    A, b, _ = _system(network, 0.0)
    r = solve_lp(np.zeros(A.shape[1]), A_eq=A, b_eq=b, lb=0.0, backend=backend)
    return r.status is LPStatus.OPTIMAL


def _end(space_of, end, strict, zero_tol):
    """``(tau, f_n, f_t, n_mobilised, n_carrying)`` of one classified interval end."""
    if end.status is LPStatus.UNBOUNDED:
        return end.value, None, None, 0, 0
    if end.x is None:
        if strict:
            end.lp.strict()
        return math.nan, None, None, 0, 0
    f_n, f_t = space_of.forces(end.x)
    carrying = f_n > zero_tol
    mob = carrying & (np.abs(f_t) >= (1 - MOBILISED_EPS) * space_of.mu * f_n) if space_of.representation == "coulomb" \
        else np.zeros_like(carrying)
    return end.value, readonly(f_n), readonly(f_t), int(mob.sum()), int(carrying.sum())


def _resolver(F, mu):
    """The re-solve of an INFEASIBLE or NUMERICAL interior-point answer (HiGHS only).

    The dual simplex tells an unbounded LP from an infeasible one; at ``mu =
    inf`` the re-solve poses ``f_t`` as free variables instead of the split
    ``f_+ - f_-`` (whose unbounded directions ``f_+ = f_-`` can make a solver
    end "infeasible"), and its vertex is carried back as the split vertex
    ``(f_n, max(f_t, 0), max(-f_t, 0))``. A NUMERICAL re-solve keeps the first answer.
    """
    def resolve(c, sense, r):
        if not math.isinf(mu):
            r2 = resolve_by_simplex(c, F.A, F.b, sense)
            return r2 if r2.status is not LPStatus.NUMERICAL else r
        n_c = F.n // 3
        lb = np.r_[np.zeros(n_c), np.full(n_c, -np.inf)]
        r2 = resolve_by_simplex(c[:2 * n_c], F.A[:, :2 * n_c], F.b, sense, lb=lb)
        if r2.status is LPStatus.NUMERICAL:
            return r
        if r2.x is not None:
            x = np.r_[r2.x[:n_c], np.maximum(r2.x[n_c:], 0.0), np.maximum(-r2.x[n_c:], 0.0)]
            r2 = dataclasses.replace(r2, x=x)
        return r2
    return resolve


@dataclass(frozen=True, eq=False)
class ShearRay:
    """Whether the shear stress is unbounded on F(mu = inf), with the certificate.

    Attributes
    ----------
    unbounded : bool
        A recession direction of F(inf) raises tau (``sense`` +1) or lowers it (-1).
    f_n, f_t : (n_contacts,) float or None
        The certificate: a direction with ``f_n = 0`` (the trace of the stress fixes the normal
        forces), its tangential forces a self-stress (every grain balanced in force and
        torque, ``sigma_xx = sigma_yy = 0``) with ``tau = sense`` (scaled to 1), or None.
    residual : float
        Largest absolute residual of the homogeneous equalities at the certificate.
    status : str
        LP status of the homogeneous LP.
    """

    unbounded: bool
    f_n: np.ndarray | None = field(repr=False)
    f_t: np.ndarray | None = field(repr=False)
    residual: float
    status: str


def shear_ray(network, sense: int = +1) -> ShearRay:
    r"""Decide whether tau is unbounded on the force space at ``mu = inf``, with a certificate.

    F(inf) = {f_n >= 0, f_t free : balance, torque, sigma_xx = sigma_yy = 1/2}. tau is
    unbounded above iff its recession cone holds a direction d with ``2 c_xy . d > 0``: the
    homogeneous LP ``max 2 c_xy . d`` over ``{A_0 d = 0, d_n >= 0, 2 c_xy . d <= 1}`` (A_0: the
    rows of F with right-hand side 0) has the value 1 then, 0 otherwise. Its optimum is exact,
    a vertex of a bounded LP (the dual simplex): unboundedness is stated only with this
    certificate (``sense = -1``: below).

    Notes
    -----
    The trace row has weights ``r_c . n_c / V > 0`` on the normal forces and none on the
    tangential ones, so every recession direction has ``d_n = 0``: a purely tangential
    self-stress that keeps ``sigma_xx = sigma_yy`` and shears. Counting such self-stresses
    (N_c tangential unknowns against the 3 N' force and torque equations and the normal
    stress difference) makes the shear unbounded generically when ``N_c >= 3 N'`` (z >= 6);
    this LP decides it for the network at hand, degenerate or not.
    """
    if sense not in (+1, -1):
        raise InvalidOptionError(f"sense must be +1 or -1; got {sense!r}")
    A, _, c_xy = _system(network, math.inf)
    n_c = int(np.asarray(network.pairs).shape[0])
    # split coordinates (f_n, f_+, f_-) -> direct ones (d_n, d_t): d_t = f_+ - f_-
    A0 = sp.hstack([A[:, :n_c], A[:, n_c:2 * n_c]], format="csr")
    c = np.r_[c_xy[:n_c], c_xy[n_c:2 * n_c]] * 2.0 * sense
    scale = float(n_c)
    A_eq = sp.vstack([sp.hstack([A0, sp.csr_array((A0.shape[0], 1))]),
                      sp.csr_array(np.r_[c * scale, 1.0][None, :])], format="csr")
    b_eq = np.r_[np.zeros(A0.shape[0]), scale]
    lb = np.r_[np.zeros(n_c), np.full(n_c, -np.inf), 0.0]
    r = resolve_by_simplex(np.r_[c * scale, 0.0], A_eq, b_eq, +1, lb=lb)
    if r.status is not LPStatus.OPTIMAL or r.x is None:
        return ShearRay(False, None, None, math.nan, r.status.name)
    d = np.asarray(r.x[:2 * n_c])
    value = float(c @ d)
    res = float(np.abs(A0 @ d).max()) if A0.shape[0] else 0.0
    if value > 0.5:
        return ShearRay(True, readonly(d[:n_c].copy()), readonly(d[n_c:].copy()), res, r.status.name)
    return ShearRay(False, None, None, res, r.status.name)


def frictional_yield_stress(network, mu, *, backend: str = "highs", strict: bool = True,
                            zero_tol: float = ZERO_TOL) -> FrictionalYieldStress:
    """Exact feasible interval ``[tau_min, tau_max]`` of the shear stress at friction ``mu``.

    Parameters
    ----------
    network : ContactNetwork
        With radii when ``mu > 0``.
    mu : float
        Friction coefficient in ``[0, inf]``.
    backend : {"highs", "scipy", "cvxpy"}
        As for :func:`yielding.yield_stress` (the same solver options).
    strict : bool
        Raise :class:`polytope.errors.LPError` when an LP ends neither
        optimal, infeasible nor unbounded (else record it, ``nan``).
    zero_tol : float
        Normal forces below this count as zero in the contact counts.

    Returns
    -------
    FrictionalYieldStress

    Raises
    ------
    InvalidOptionError, InvalidNetworkError
    EmptyForceSpaceError
        No balanced Coulomb network carries ``sigma_xx = sigma_yy = 1/2``.

    Notes
    -----
    ``tau_max = max {2 c_xy . x : x in F(mu)}`` over
    :func:`frictional_free_shear`, solved and polished as
    :func:`yielding.yield_stress` does (objective scaled to entries O(1),
    the equalities re-solved on the support of the vertex). F(mu) grows with
    mu (the Coulomb cones nest), so ``tau_max`` is non-decreasing in mu, from
    the frictionless ``tau_m`` at ``mu = 0``. At ``mu = inf`` F is bounded
    unless a tangential self-stress shears it (generically ``n_contacts >= 3
    n_particles``, z >= 6); an infinite end is reported only with the
    certificate of :func:`shear_ray`, and an "unbounded" or "infeasible"
    solver answer without one is a solver failure (nan, or LPError).

    Examples
    --------
    >>> from yielding import contact_network, generate_packing, yield_stress
    >>> net = contact_network(generate_packing(64, z=5.0, rng=1))
    >>> abs(frictional_yield_stress(net, 0.0).tau_max - yield_stress(net).tau_max) < 1e-12
    True
    >>> [round(frictional_yield_stress(net, mu).tau_max, 4) for mu in (0.1, 1.0)]
    [0.4617, 0.8707]
    """
    mu = _checked_mu(mu)
    zero_tol = check_scalar("zero_tol", zero_tol, lo=0.0, error=InvalidOptionError,
                            message="{name} must be a finite number >= 0; got {value!r}")
    A, b, c_xy = _system(network, mu)
    F = Polytope(A, b)
    n_c = int(np.asarray(network.pairs).shape[0])
    space_of = frictional_space_of(F, mu, 0.0, n_c)
    # objective scaled to entries O(1), the ends polished (yielding.interval_lp)
    iv = solve_interval(F, 2.0 * c_xy, scale=n_c, backend=backend, quiet=True,
                     resolve=_resolver(F, mu) if backend == "highs" else None)
    # at mu = inf an end that did not come back optimal is decided by the shear-ray certificate; a
    # finite optimum is its own certificate, so no ray LP is solved for it
    rays = tuple(shear_ray(network, sense) if math.isinf(mu) and end.status is not LPStatus.OPTIMAL else None
                 for sense, end in ((-1, iv.lower), (+1, iv.upper)))
    if math.isinf(mu) and backend == "highs":
        iv = _second_solver(F, c_xy, n_c, iv, rays)
    r_min, r_max = iv.lower, iv.upper
    for r in (r_min, r_max):
        if r.status is LPStatus.INFEASIBLE and (mu == 0 or not _frictionless_feasible(network, backend)):
            raise EmptyForceSpaceError(
                f"no balanced force network with |f_t| <= mu f_n (mu = {mu:g}) carries "
                f"sigma_xx = sigma_yy = 1/2 ({r.backend}: {r.message})")
    lo = _end(space_of, r_min, strict and not math.isinf(mu), zero_tol)
    hi = _end(space_of, r_max, strict and not math.isinf(mu), zero_tol)
    tau_min, tau_max = iv.bounds     # F a single point: the polished vertices differ by rounding
    if math.isinf(mu):
        tau_min = _certified(tau_min, rays[0], -1, r_min, strict)
        tau_max = _certified(tau_max, rays[1], +1, r_max, strict)
    n_p = int(np.asarray(network.particles).size)
    return FrictionalYieldStress(
        mu=mu, tau_min=tau_min, tau_max=tau_max, status_min=r_min.status, status_max=r_max.status,
        message_min=r_min.message, message_max=r_max.message, f_n_min=lo[1], f_t_min=lo[2],
        f_n_max=hi[1], f_t_max=hi[2], n_mobilised_min=lo[3], n_mobilised_max=hi[3],
        n_carrying_min=lo[4], n_carrying_max=hi[4], backend=r_max.backend, n_particles=n_p,
        n_contacts=n_c, z=2.0 * n_c / n_p, ray_min=rays[0], ray_max=rays[1])


def _second_solver(F, c_xy, n_c, iv, rays):
    """At ``mu = inf``: an end that HiGHS did not solve although no shear ray exists (a nearly
    unbounded LP: the z = 6, N = 1024 network has N_c - 3 N' = -4 and tau_m near 220) is solved
    again by CLARABEL's interior point through cvxpy, which reaches it; its vertex is polished."""
    from .interval_lp import IntervalLP

    need = [ray is not None and not ray.unbounded for ray in rays]
    if not any(need):
        return iv
    iv2 = solve_interval(F, 2.0 * c_xy, scale=n_c, backend="cvxpy", quiet=True)
    lower = iv2.lower if need[0] and iv2.lower.status is LPStatus.OPTIMAL else iv.lower
    upper = iv2.upper if need[1] and iv2.upper.status is LPStatus.OPTIMAL else iv.upper
    return IntervalLP(lower, upper)


def _certified(value: float, ray, sense: int, end, strict: bool) -> float:
    """An end at ``mu = inf``: infinite only with the ray's certificate; a solver's unbounded or
    infeasible answer without one is a failure (nan, or LPError with `strict`)."""
    from polytope.errors import LPError

    if end.status is LPStatus.OPTIMAL and math.isfinite(value):
        return value
    if ray is not None and ray.unbounded:
        return sense * math.inf
    msg = (f"the {'upper' if sense > 0 else 'lower'} end of tau at mu = inf came back {end.status.name} "
           f"({end.message}), but no tangential self-stress shears this network (shear_ray: bounded): "
           "the LP failed on a nearly unbounded problem; tau is finite but unknown")
    if strict:
        raise LPError(end.status, msg, getattr(end, "backend", "highs"))
    return math.nan


# ---------------------------------------------------------------- counting

@dataclass(frozen=True)
class FrictionDimension:
    """Measured and counted dimension of F_tau(mu).

    Attributes
    ----------
    mu, tau : float
    measured : int
        ``P.dim`` of the force space (for ``mu = inf``, of the split
        polytope minus its ``n_contacts`` directions ``f_+ = f_-``).
    formula : int
        ``n_unknowns - (n_rows - n_dependent)``.
    n_unknowns : int
        ``2 n_contacts`` (``n_contacts`` at ``mu = 0``).
    n_rows : int
        ``3 n_balanced + 3`` (``2 n_balanced + 3`` at ``mu = 0``): force,
        torque, sigma_xx, sigma_yy, sigma_xy.
    n_dependent : int
        2 in a periodic box without boundary grains (the total force
        vanishes identically), else 0.
    n_contacts, n_particles, n_balanced : int
    z, z_c : float
        ``z = 2 n_contacts / n_particles``; ``z_c`` the z at which the
        formula gives 0 (``3 + 1/N'`` periodic with friction, ``4 + 2/N'``
        frictionless).
    """

    mu: float
    tau: float
    measured: int
    formula: int
    n_unknowns: int
    n_rows: int
    n_dependent: int
    n_contacts: int
    n_particles: int
    n_balanced: int
    z: float
    z_c: float


def friction_dimension(network, mu, *, tau=None, interval=None) -> FrictionDimension:
    """Dimension of F_tau(mu), measured (hull of the polytope) and counted.

    Parameters
    ----------
    network : ContactNetwork
    mu : float
        Friction coefficient in ``[0, inf]``.
    tau : float, optional
        Default: the midpoint of the feasible interval (an interior tau).
    interval : FrictionalYieldStress or (float, float), optional
        The interval at this mu, if known.

    Returns
    -------
    FrictionDimension

    Notes
    -----
    For a generic periodic network with friction, ``D = 2 N_c - (3 N' - 2)
    - 3 = 2 N_c - 3 N' - 1`` (``N_c`` contacts, ``N'`` non-rattlers: two
    unknowns per contact, three rows per grain of which two are dependent,
    three stress rows), zero at ``z_c = 3 + 1/N'``; frictionless, ``D = N_c -
    2 N' - 1``, ``z_c = 4 + 2/N'``. The sum of the torque rows is not an
    identity (it is ``V`` times the antisymmetric stress, which is not
    imposed), so it adds no dependency. With boundary grains no row is
    dependent generically: ``D = 2 N_c - 3 N_b - 3``. Every Coulomb cone
    has an interior in the relative interior of F_tau generically, so the
    formula is the same for every ``0 < mu <= inf``.

    Examples
    --------
    >>> from yielding import contact_network, generate_packing
    >>> net = contact_network(generate_packing(64, z=5.0, rng=1))
    >>> d = friction_dimension(net, 1.0)
    >>> d.measured == d.formula == 2 * net.n_contacts - 3 * net.n_particles - 1
    True
    """
    mu = _checked_mu(mu)
    if interval is None:
        interval = frictional_yield_stress(network, mu)
    lo, hi = _interval_of(interval, network, mu)
    if tau is None:
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise InvalidStressError(f"the interval ({lo!r}, {hi!r}) is not finite: give tau")
        tau = 0.5 * (lo + hi)
    S = frictional_force_space(network, tau, mu, interval=(lo, hi))
    n_c, n_p = S.n_contacts, int(np.asarray(network.particles).size)
    _, n_b = balance_blocks(network)
    measured = S.P.dim - (n_c if S.representation == "split" else 0)
    periodic = getattr(network, "box", None) is not None and n_b == n_p
    n_dep = 2 if periodic else 0
    per_grain, n_unk = (2, n_c) if mu == 0 else (3, 2 * n_c)
    n_rows = per_grain * n_b + 3
    # D = 0 at n_unknowns = n_rows - n_dependent: k n_c = R with k unknowns per contact
    z_c = 2.0 * (n_rows - n_dep) / (n_unk // n_c) / n_p if n_p and n_c else math.nan
    return FrictionDimension(mu=mu, tau=float(tau), measured=int(measured),
                             formula=int(n_unk - (n_rows - n_dep)), n_unknowns=n_unk, n_rows=n_rows,
                             n_dependent=n_dep, n_contacts=n_c, n_particles=n_p, n_balanced=n_b,
                             z=2.0 * n_c / n_p, z_c=z_c)
