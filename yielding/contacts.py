"""Contact networks of periodic disk packings.

:func:`contact_network` turns a :class:`~yielding.Packing` into the fixed
contact geometry on which the force ensemble is built (Snoeijer, Ellenbroek,
Vlugt, van Hecke, PRL 96, 098001 (2006), doi:10.1103/PhysRevLett.96.098001,
"Force ensemble" paragraph): which pairs touch, their branch vectors and unit
normals, which grains are rattlers, the coordination number ``z`` and, for
generated packings, the contact forces of the packing's own potential.

Contact rule
------------
Pair ``i < j`` is a contact when its minimum-image centre distance ``d`` obeys
``d < lambda * (R_i + R_j) * (1 + tol)``, where ``lambda`` is the range of the
packing's potential in units of ``R_i + R_j`` (``meta["potential"]``:
``"wca"`` -> ``2^(1/6)``, ``"harmonic"`` -> 1; see :mod:`yielding._potentials`)
and ``lambda = 1`` for a packing without a known potential (user packings:
contact = overlapping or touching disks). The relative tolerance ``tol``
(default 1e-9) is what makes touching hard disks (``d == R_i + R_j`` up to
round-off) and perfect crystals count as contacts; for generated soft packings
it adds a contact only for a pair closer than ``1e-9`` relative to the edge of
the range (such a pair carries ``md_force == 0``).

Rattlers
--------
Removed iteratively: a grain is a rattler when it has fewer than 3 contacts
with non-rattlers, or when all its contact directions lie in a closed
half-plane (the largest angular gap between consecutive contact directions is
``>= pi - 1e-12``), i.e. its contact normals do not positively span the
plane, so no set of positive forces can balance on it. Removing a rattler
removes its contacts, which can turn neighbours into rattlers (chain
reaction); the loop runs until no rattler is left.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from ._checks import check_real, readonly
from ._neighbours import candidate_pairs
from ._potentials import POTENTIALS, pair_force
from .errors import (DegenerateGeometryError, InvalidNetworkError, InvalidPackingError,
                     InvalidTypeError)
from .packing import Packing

__all__ = ["ContactNetwork", "contact_network", "DEFAULT_TOL", "HALF_PLANE_TOL",
           "DEGENERATE_REL"]

#: Default relative contact tolerance of :func:`contact_network`.
DEFAULT_TOL = 1e-9
#: Angular slack (radians) of the half-plane rattler test: a largest gap
#: ``>= pi - HALF_PLANE_TOL`` counts as "all contacts in a closed half-plane".
#: Round-off in the angles of exactly built configurations is ~1e-15 rad.
HALF_PLANE_TOL = 1e-12
#: A pair closer than ``DEGENERATE_REL * (R_i + R_j)`` has no defined normal.
DEGENERATE_REL = 1e-9


@dataclass(frozen=True)
class ContactNetwork:
    """Fixed contact geometry of a packing (frozen, read-only arrays).

    Attributes
    ----------
    n_total : int
        Number of disks in the packing.
    particles : (n_particles,) int
        Packing indices of the non-rattlers, increasing.
    rattlers : (n_rattlers,) int
        Packing indices of the rattlers, increasing.
    pairs : (n_contacts, 2) int
        Packing indices ``(i, j)``, ``i < j``, both non-rattlers, sorted.
    branch : (n_contacts, 2) float
        ``r_i - r_j`` under the minimum-image convention (length unit).
    length : (n_contacts,) float
        ``|branch|``.
    normal : (n_contacts, 2) float
        ``branch / length``: unit vector from ``j`` to ``i``. A repulsive
        contact force ``f > 0`` acts as ``+f * normal`` on ``i`` and
        ``-f * normal`` on ``j``.
    phi : (n_contacts,) float
        Contact angle of the normal modulo ``pi``, in ``[0, pi)``.
    md_forces : (n_contacts,) float or None
        Force magnitudes of the packing's own potential (``>= 0``, units of
        ``epsilon / length``); ``None`` when the packing has no known potential.
    box : (2,) float
        Periodic box ``(Lx, Ly)``.
    n_particles, n_contacts : int
    z : float
        ``2 n_contacts / n_particles`` (0.0 when no particle is left).
    potential : str or None
        ``meta["potential"]`` of the packing if it is a known potential.
    range_factor : float
        ``lambda``: contacts are pairs with ``d < lambda (R_i + R_j) (1 + tol)``.
    tol : float
        Relative contact tolerance used.
    """

    n_total: int
    particles: np.ndarray
    rattlers: np.ndarray
    pairs: np.ndarray
    branch: np.ndarray
    length: np.ndarray
    normal: np.ndarray
    phi: np.ndarray
    md_forces: np.ndarray | None
    box: np.ndarray
    potential: str | None
    range_factor: float
    tol: float

    @property
    def n_particles(self) -> int:
        """Number of non-rattler grains."""
        return int(self.particles.shape[0])

    @property
    def n_rattlers(self) -> int:
        """Number of rattlers."""
        return int(self.rattlers.shape[0])

    @property
    def n_contacts(self) -> int:
        """Number of contacts between non-rattlers."""
        return int(self.pairs.shape[0])

    @property
    def z(self) -> float:
        """Coordination number ``2 n_contacts / n_particles`` (0.0 if empty)."""
        if self.n_particles == 0:
            return 0.0
        return 2.0 * self.n_contacts / self.n_particles

    @functools.cached_property
    def row_of(self) -> np.ndarray:
        """(n_total,) int: position of each disk in ``particles``; -1 for rattlers."""
        rows = np.full(self.n_total, -1, dtype=np.int64)
        rows[self.particles] = np.arange(self.n_particles)
        return readonly(rows)

    def net_forces(self, f) -> np.ndarray:
        """Net force on every disk for contact force magnitudes ``f``.

        Parameters
        ----------
        f : (n_contacts,) array_like of float
            Contact force magnitudes (repulsive > 0).

        Returns
        -------
        (n_total, 2) float
            ``sum_c f_c n_c`` on the first disk of each contact minus the same
            on the second (rattlers get 0).
        """
        f = check_forces(f, self.n_contacts)
        fn = f[:, None] * self.normal
        out = np.zeros((self.n_total, 2))
        np.add.at(out, self.pairs[:, 0], fn)
        np.add.at(out, self.pairs[:, 1], -fn)
        return out

    def __setstate__(self, state):
        # unpickled arrays come back writeable: keep the read-only promise
        for v in state.values():
            if isinstance(v, np.ndarray):
                readonly(v)
        self.__dict__.update(state)

    def summary(self) -> str:
        """One-line description."""
        return (f"ContactNetwork(n_total={self.n_total}, n_particles={self.n_particles}, "
                f"n_rattlers={self.n_rattlers}, n_contacts={self.n_contacts}, z={self.z:.6g}, "
                f"potential={self.potential!r})")

    def __repr__(self) -> str:
        return self.summary()


def _max_gap(owner: np.ndarray, angle: np.ndarray, n: int) -> np.ndarray:
    """Largest angular gap between consecutive contact directions of each owner.

    Owners without contacts get ``2 pi``.
    """
    gap = np.full(n, 2.0 * np.pi)
    if owner.size == 0:
        return gap
    order = np.lexsort((angle, owner))
    o, a = owner[order], angle[order]
    starts = np.flatnonzero(np.r_[True, o[1:] != o[:-1]])
    d = np.diff(a, append=np.nan)
    ends = np.r_[starts[1:], o.size] - 1
    # the wrap-around gap from the last direction back to the first
    d[ends] = a[starts] + 2.0 * np.pi - a[ends]
    gap[o[starts]] = np.maximum.reduceat(d, starts)
    return gap


def find_rattlers(n: int, i: np.ndarray, j: np.ndarray, branch: np.ndarray) -> np.ndarray:
    """Iterative rattler removal; returns the (n,) bool mask of rattlers.

    Parameters
    ----------
    n : int
        Number of disks.
    i, j : (P,) int
        Contacts.
    branch : (P, 2) float
        ``r_i - r_j`` of each contact.
    """
    # direction from i towards j is -branch, from j towards i is +branch
    ang_i = np.arctan2(-branch[:, 1], -branch[:, 0])
    ang_j = np.arctan2(branch[:, 1], branch[:, 0])
    rattler = np.zeros(n, dtype=bool)
    while True:
        keep = ~rattler[i] & ~rattler[j]
        owner = np.concatenate([i[keep], j[keep]])
        angle = np.concatenate([ang_i[keep], ang_j[keep]])
        count = np.bincount(owner, minlength=n)
        gap = _max_gap(owner, angle, n)
        new = ~rattler & ((count < 3) | (gap >= np.pi - HALF_PLANE_TOL))
        if not new.any():
            return rattler
        rattler |= new


def _contact_range(packing: Packing, tol) -> tuple[float, str | None, float]:
    """Validated ``tol``, the packing's potential (or None) and its range factor ``lambda``."""
    if not isinstance(packing, Packing):
        raise InvalidTypeError(f"packing must be a yielding.Packing, got {type(packing).__name__}")
    tol = check_real("tol", tol, "tol must be a relative tolerance in [0, 0.1), got tol={value!r}",
                     lo=0.0, hi=0.1, hi_open=True)
    potential = packing.meta.get("potential")
    if potential is not None and potential not in POTENTIALS:
        raise InvalidPackingError(
            f"packing.meta['potential'] = {potential!r} is not a known potential "
            f"{sorted(POTENTIALS)}; remove it to use plain disk contacts")
    lam = POTENTIALS[potential][1] if potential is not None else 1.0
    return tol, potential, lam


def _pairs_in_range(packing: Packing, lam: float, tol: float):
    """Pairs ``i < j`` with ``d < lam (R_i + R_j) (1 + tol)``: ``i, j, branch, dist, sigma``."""
    pos, radii, box = packing.positions, packing.radii, packing.box
    reach = lam * 2.0 * radii.max() * (1.0 + tol)
    if reach >= 0.5 * box.min():
        raise InvalidPackingError(
            f"box = {box.tolist()} is too small: the contact range {reach:.6g} must be below "
            "half the smallest box side for minimum-image contacts")
    i, j, branch, dist = candidate_pairs(pos, box, reach)
    sig = radii[i] + radii[j]
    degenerate = dist < DEGENERATE_REL * sig
    if degenerate.any():
        k = np.flatnonzero(degenerate)[0]
        raise DegenerateGeometryError(
            f"disks {i[k]} and {j[k]} have (nearly) coincident centres: distance {dist[k]!r} "
            f"< {DEGENERATE_REL:g} * (R_i + R_j) = {DEGENERATE_REL * sig[k]!r}; "
            "the contact normal is undefined")
    contact = dist < lam * sig * (1.0 + tol)
    return i[contact], j[contact], branch[contact], dist[contact], sig[contact]


def contact_network(packing: Packing, *, remove_rattlers: bool = True,
                    tol: float = DEFAULT_TOL) -> ContactNetwork:
    """Contact network of a packing.

    Parameters
    ----------
    packing : Packing
        Disks in a periodic box. If ``packing.meta["potential"]`` names a
        known potential (``"wca"``, ``"harmonic"``) its range sets the contacts
        and ``md_forces`` is filled; otherwise contacts are touching or
        overlapping disks and ``md_forces`` is ``None``.
    remove_rattlers : bool
        Remove rattlers iteratively (see the module docstring). With
        ``False`` every disk is kept in ``particles``.
    tol : float
        Relative contact tolerance, ``0 <= tol < 0.1``: pairs with
        ``d < lambda (R_i + R_j) (1 + tol)`` are contacts.

    Returns
    -------
    ContactNetwork

    Raises
    ------
    DegenerateGeometryError
        Two centres closer than ``1e-9 (R_i + R_j)`` (coincident centres,
        zero-length contact: the normal is undefined).
    InvalidPackingError
        The box is too small for minimum-image contacts (a contact range
        reaching half a box side), or an unknown ``meta["potential"]``.
    InvalidTypeError
        (a ``TypeError``) ``packing`` is not a :class:`~yielding.Packing`.
    InvalidOptionError
        (a ``ValueError``) Bad ``tol``.

    Notes
    -----
    With ``md_forces`` given, ``sum_c f_c n_c`` balances on every
    non-rattler to the precision the packing was minimised to
    (``meta["max_force_ratio"]``, below ``1e-12`` of the mean force for
    generated packings): rattlers of an energy minimum carry no force, so
    removing them does not unbalance their neighbours.

    Examples
    --------
    A square crystal of touching hard disks (no potential: contacts are
    touching disks, no forces):

    >>> import numpy as np
    >>> from yielding import Packing, contact_network, generate_packing
    >>> xy = np.array([(i + 0.5, j + 0.5) for i in range(4) for j in range(4)])
    >>> net = contact_network(Packing(xy, np.full(16, 0.5), 4.0))
    >>> net.n_contacts, net.z, net.n_rattlers, net.md_forces is None
    (32, 4.0, 0, True)

    A generated WCA packing, whose own forces balance on every grain:

    >>> net = contact_network(generate_packing(64, z=5.0, rng=1))
    >>> net.n_particles + net.n_rattlers == net.n_total == 64
    True
    >>> fn = net.net_forces(net.md_forces)[net.particles]
    >>> bool(np.abs(fn).max() < 1e-10 * net.md_forces.mean())
    True
    """
    tol, potential, lam = _contact_range(packing, tol)
    n = packing.n
    i, j, branch, dist, sig = _pairs_in_range(packing, lam, tol)
    if remove_rattlers:
        rattler = find_rattlers(n, i, j, branch)
    else:
        rattler = np.zeros(n, dtype=bool)
    keep = ~rattler[i] & ~rattler[j]
    i, j, branch, dist, sig = i[keep], j[keep], branch[keep], dist[keep], sig[keep]
    normal = branch / dist[:, None]
    phi = np.mod(np.arctan2(normal[:, 1], normal[:, 0]), np.pi)
    phi[phi >= np.pi] = 0.0
    md = None
    if potential is not None:
        eps = float(packing.meta.get("epsilon", 1.0))
        md = readonly(pair_force(dist, sig, potential, eps))
    return ContactNetwork(
        n_total=n,
        particles=readonly(np.flatnonzero(~rattler)),
        rattlers=readonly(np.flatnonzero(rattler)),
        pairs=readonly(np.column_stack([i, j]).astype(np.int64).reshape(-1, 2)),
        branch=readonly(branch.reshape(-1, 2)),
        length=readonly(dist),
        normal=readonly(normal.reshape(-1, 2)),
        phi=readonly(phi),
        md_forces=md,
        box=readonly(packing.box.copy()),
        potential=potential,
        range_factor=lam,
        tol=tol,
    )


def check_forces(f, n_contacts: int) -> np.ndarray:
    """Validate contact-force magnitudes: real, finite, shape ``(n_contacts,)``.

    Returns them as a float64 array; raises :class:`InvalidNetworkError`
    naming the argument ``f`` and the offending value otherwise.
    """
    if np.iscomplexobj(f):
        raise InvalidNetworkError(f"f must be real force magnitudes, got complex values {f!r:.80}")
    try:
        f = np.asarray(f, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise InvalidNetworkError(f"f must be an array of numbers, got {f!r:.80}") from e
    if f.shape != (n_contacts,):
        raise InvalidNetworkError(f"f must have shape ({n_contacts},), got {f.shape}")
    if not np.all(np.isfinite(f)):
        k = int(np.flatnonzero(~np.isfinite(f))[0])
        raise InvalidNetworkError(f"f must be finite, got f[{k}] = {float(f[k])!r}")
    return f
