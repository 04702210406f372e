"""Contact networks of disk packings: periodic packings, or contacts you bring.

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

Contacts you bring
------------------
:meth:`ContactNetwork.from_contacts` builds the same value from positions and
a list of contacts (measured, e.g. in a photoelastic experiment, or found by
:func:`contact_pairs`), in a periodic box or without periodicity (branch
vectors are then plain differences of centres), with optional *boundary*
grains: grains that touch a wall or a driving boundary with unknown forces.
Their force balance is not imposed (their rows are left out of the
force-balance matrix, :func:`yielding.force_balance_matrix`); their
grain-grain contacts stay, and so do their stress rows. Boundary grains are
never rattlers (the wall can balance them), unless they have no contact left.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from polytope.validation import check_array, check_scalar, readonly

from ._neighbours import candidate_pairs
from ._potentials import POTENTIALS, pair_force
from .errors import (ContactIndexError, DegenerateGeometryError, DuplicateContactError,
                     InvalidContactsError, InvalidNetworkError, InvalidOptionError, InvalidPackingError,
                     InvalidTypeError, SelfContactError)
from .packing import Packing

__all__ = ["ContactNetwork", "contact_network", "contact_pairs", "DEFAULT_TOL",
           "HALF_PLANE_TOL", "DEGENERATE_REL"]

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
    box : (2,) float or None
        Periodic box ``(Lx, Ly)``; ``None`` for a network without periodicity
        (:meth:`from_contacts` with ``box=None``: branch vectors are plain
        differences of centres).
    n_particles, n_contacts : int
    z : float
        ``2 n_contacts / n_particles`` (0.0 when no particle is left).
    potential : str or None
        ``meta["potential"]`` of the packing if it is a known potential.
    range_factor : float
        ``lambda``: contacts are pairs with ``d < lambda (R_i + R_j) (1 + tol)``.
    tol : float
        Relative contact tolerance used (``nan`` for contacts given by the
        caller, as is ``range_factor``).
    boundary : (n_boundary,) int
        Packing indices of the boundary grains, a subset of ``particles``:
        grains whose force balance is not imposed (they touch walls with
        unknown forces); empty for a periodic packing.
    positions : (n_total, 2) float or None
        Centres of every disk (rattlers included), as given.
    radii : (n_total,) float or None
        Radii of every disk, when known.
    md_tangential : (n_contacts,) float or None
        Tangential forces of a frictional simulation (along ``normal`` rotated
        by +90 degrees, on ``pairs[c, 0]``; :mod:`yielding.friction`), with
        its normal forces in ``md_forces`` (:func:`yielding.dem.dem_packing`);
        ``None`` otherwise.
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
    boundary: np.ndarray = field(default_factory=lambda: readonly(np.zeros(0, dtype=np.int64)))
    positions: np.ndarray | None = None
    radii: np.ndarray | None = None
    md_tangential: np.ndarray | None = None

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

    @property
    def periodic(self) -> bool:
        """Whether the network lives in a periodic box (``box`` is not None)."""
        return self.box is not None

    @property
    def n_boundary(self) -> int:
        """Number of boundary grains (force balance not imposed)."""
        return int(self.boundary.shape[0])

    @functools.cached_property
    def balanced(self) -> np.ndarray:
        """(n_balanced,) int: the particles whose force balance is imposed
        (``particles`` without ``boundary``), increasing."""
        return readonly(np.setdiff1d(self.particles, self.boundary, assume_unique=True))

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

    @classmethod
    def from_contacts(cls, positions, pairs, *, radii=None, box=None, boundary=None,
                      remove_rattlers: bool = True) -> "ContactNetwork":
        """Contact network from positions and a list of contacts.

        Parameters
        ----------
        positions : (N, 2) array_like of float
            Grain centres (length unit of the radii).
        pairs : (P, 2) array_like of int
            Contacts ``(i, j)`` as grain indices in ``[0, N)``, in any order and
            orientation; each contact once.
        radii : (N,) array_like of float, optional
            Grain radii (> 0), kept for writing and drawing; they do not
            decide the contacts. Without them a branch vector is degenerate
            when shorter than ``1e-9`` of the median branch length.
        box : (2,) array_like of float, or float, optional
            Periodic box ``(Lx, Ly)``: branch vectors follow the minimum-image
            convention (each contact must be shorter than half a box side).
            ``None`` (default): no periodicity, branch vectors are plain
            differences ``r_i - r_j``.
        boundary : array_like of int, optional
            Grains whose force balance is NOT imposed: they touch walls (or
            any body outside the network) with unknown forces. Their rows are
            left out of :func:`yielding.force_balance_matrix`; their contacts
            and stress rows stay.
        remove_rattlers : bool
            Remove rattlers iteratively as :func:`contact_network` does;
            boundary grains are rattlers only when no contact is left to them.

        Returns
        -------
        ContactNetwork
            ``potential`` and ``md_forces`` are None, ``range_factor`` and
            ``tol`` nan; ``boundary`` holds the boundary grains that are not
            rattlers.

        Raises
        ------
        InvalidContactsError
            Wrong shapes, NaN or inf, radii <= 0, bad box, boundary indices
            out of range or repeated.
        ContactIndexError, SelfContactError, DuplicateContactError
            (subclasses of InvalidContactsError) A pair index outside
            ``[0, N)``; a contact ``(i, i)``; a contact listed twice (also as
            ``(i, j)`` and ``(j, i)``).
        DegenerateGeometryError
            A zero-length branch vector (coincident centres).

        Notes
        -----
        *Stress with boundary grains.* The stress rows of
        :func:`yielding.stress_rows` sum over the grain-grain contacts only,
        ``sigma_ab = (1/V) sum_c f_c (n_c)_a (r_c)_b`` with
        ``V = sum_c |r_c|``; the unknown wall forces do not enter. In a
        periodic packing this is the whole stress (Love-Weber). In a box with
        walls it is the contact stress of the grain-grain network, normalised
        so that ``sigma_xx + sigma_yy`` is the branch-weighted mean
        grain-grain force; the stress on the walls differs from it by the
        moments of the wall forces on the boundary grains. The force space
        ``{f >= 0 : B f = 0, S f = s}`` then holds the grain-grain force
        networks that balance every interior grain and carry the imposed
        contact stress, whatever the walls do.

        Without periodicity every grain must not be balanced: for a free
        cluster in which every grain balances, ``sum_c f_c n_c r_c^T =
        sum_i F_i x_i^T = 0`` (virial theorem), so no stress can be carried
        and :func:`yielding.yield_stress` raises
        :class:`~yielding.errors.EmptyForceSpaceError`.

        Examples
        --------
        One grain held by six boundary grains at 60 degree steps:

        >>> import numpy as np
        >>> from yielding import ContactNetwork, yield_stress
        >>> ang = np.arange(6) * np.pi / 3
        >>> xy = np.vstack([[0.0, 0.0], np.column_stack([np.cos(ang), np.sin(ang)])])
        >>> net = ContactNetwork.from_contacts(xy, [(0, k) for k in range(1, 7)],
        ...                                    boundary=range(1, 7))
        >>> net.n_contacts, net.n_boundary, net.balanced.tolist()
        (6, 6, [0])
        >>> round(float(yield_stress(net).tau_max * np.sqrt(3)), 12)    # exactly 1 / sqrt(3)
        1.0
        """
        return _network_from_contacts(positions, pairs, radii, box, boundary, remove_rattlers)

    def __setstate__(self, state):
        # unpickled arrays come back writeable: keep the read-only promise
        for v in state.values():
            if isinstance(v, np.ndarray):
                readonly(v)
        self.__dict__.update(state)

    def summary(self) -> str:
        """One-line description."""
        extra = f", n_boundary={self.n_boundary}" if self.n_boundary else ""
        extra += "" if self.periodic else ", periodic=False"
        return (f"ContactNetwork(n_total={self.n_total}, n_particles={self.n_particles}, "
                f"n_rattlers={self.n_rattlers}, n_contacts={self.n_contacts}, z={self.z:.6g}, "
                f"potential={self.potential!r}{extra})")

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


def find_rattlers(n: int, i: np.ndarray, j: np.ndarray, branch: np.ndarray,
                  exempt: np.ndarray | None = None) -> np.ndarray:
    """Iterative rattler removal; returns the (n,) bool mask of rattlers.

    Parameters
    ----------
    n : int
        Number of disks.
    i, j : (P,) int
        Contacts.
    branch : (P, 2) float
        ``r_i - r_j`` of each contact.
    exempt : (n,) bool, optional
        Grains balanced by forces outside the network (boundary grains): they
        are rattlers only once they have no contact left.
    """
    exempt = np.zeros(n, dtype=bool) if exempt is None else exempt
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
        unbalanceable = (count < 3) | (gap >= np.pi - HALF_PLANE_TOL)
        new = ~rattler & np.where(exempt, count == 0, unbalanceable)
        if not new.any():
            return rattler
        rattler |= new


def _contact_range(packing: Packing, tol, potential=None, range_factor=None) -> tuple[float, str | None, float]:
    """Validated ``tol``, the potential (argument, else the packing's, or None) and its range ``lambda``."""
    import warnings

    from .errors import PackingWarning

    if not isinstance(packing, Packing):
        raise InvalidTypeError(f"packing must be a yielding.Packing, got {type(packing).__name__}")
    tol = check_scalar("tol", tol, lo=0.0, hi=0.1, hi_open=True, error=InvalidOptionError,
                       message="tol must be a relative tolerance in [0, 0.1), got tol={value!r}")
    known = sorted(POTENTIALS) + ["disks"]
    if potential is not None:
        if potential not in known:
            raise InvalidOptionError(f"potential must be one of {known}, got potential={potential!r}")
        had = packing.meta.get("potential")
        if had is not None and had != potential:
            warnings.warn(f"contact_network(potential={potential!r}) overrides the packing's own "
                          f"meta['potential'] = {had!r}", PackingWarning, stacklevel=3)
        potential = None if potential == "disks" else potential
    else:
        potential = packing.meta.get("potential")
        if potential is not None and potential not in POTENTIALS:
            raise InvalidPackingError(
                f"packing.meta['potential'] = {potential!r} is not a known potential "
                f"{sorted(POTENTIALS)}; remove it to use plain disk contacts")
    lam = POTENTIALS[potential][1] if potential is not None else 1.0
    if range_factor is not None:
        if potential is not None:
            raise InvalidOptionError(f"range_factor is for plain disks; the potential {potential!r} has its "
                                     f"own range {lam:.6g} (pass potential='disks' to set a range)")
        lam = check_scalar("range_factor", range_factor, lo=1.0, hi=3.0, error=InvalidOptionError,
                           message="range_factor must be in [1, 3] (units of R_i + R_j), got {value!r}")
    return tol, potential, lam


def _check_periodic(packing: Packing) -> None:
    per = packing.meta.get("periodic")
    if per is not None and not all(bool(p) for p in per):
        raise InvalidPackingError(
            f"the packing's file declares walls (meta['periodic'] = {list(per)}): contact_network builds "
            "periodic networks only. Build this one with ContactNetwork.from_contacts(..., box=None, "
            "boundary=...) from yielding.contact_pairs, or, if the box is in fact periodic, drop the flag "
            "(Packing(p.positions, p.radii, p.box, {**p.meta, 'periodic': [True, True]})).")


def _warn_if_loose(n: int, n_rattlers: int, n_contacts: int, potential, lam, source=None) -> None:
    import warnings

    from .errors import PackingWarning

    from .io import DOUBT_MIN_N

    if n < DOUBT_MIN_N:              # a few disks (an example, a test) are no jammed packing to judge
        return
    if source is not None:
        what, ask = source, "are the walls (boundary grains) and the contacts right?"
    else:
        what = f"potential {potential!r}" if potential else f"plain disks, contact range {lam:g} (R_i + R_j)"
        ask = "is the box right, and does the packing carry its interaction (contact_network(..., potential=))?"
    if n_contacts == 0:
        warnings.warn(f"the contact network is empty: all {n} grains are rattlers ({what}); {ask}",
                      PackingWarning, stacklevel=4)
    elif n_rattlers > n / 2:
        warnings.warn(f"{n_rattlers} of {n} grains are rattlers ({what}); {ask}", PackingWarning, stacklevel=4)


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
            f"disks {i[k]} and {j[k]} have (nearly) coincident centres: distance {float(dist[k])!r} "
            f"< {DEGENERATE_REL:g} * (R_i + R_j) = {float(DEGENERATE_REL * sig[k])!r}; "
            "the contact normal is undefined")
    contact = dist < lam * sig * (1.0 + tol)
    return i[contact], j[contact], branch[contact], dist[contact], sig[contact]


def contact_network(packing: Packing, *, remove_rattlers: bool = True,
                    tol: float = DEFAULT_TOL, potential: str | None = None,
                    range_factor: float | None = None) -> ContactNetwork:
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
    potential : str, optional
        The interaction, for a packing whose file does not carry it
        (``"wca"``, ``"harmonic"``, or ``"disks"`` for touching hard disks
        without forces); overrides ``packing.meta["potential"]`` (with a
        warning when the two differ).
    range_factor : float, optional
        The contact range ``lambda`` in units of ``R_i + R_j`` for plain disks
        (no potential): e.g. 1.0 for touching disks, more for a soft
        interaction of longer range. Refused with a potential (whose range is
        its own).

    Returns
    -------
    ContactNetwork

    Warns
    -----
    PackingWarning
        The network has no contact, or more than half of the grains are
        rattlers (for N >= 16 grains): usually a wrong box, or an interaction
        the file did not carry.

    Raises
    ------
    DegenerateGeometryError
        Two centres closer than ``1e-9 (R_i + R_j)`` (coincident centres,
        zero-length contact: the normal is undefined).
    InvalidPackingError
        The box is too small for minimum-image contacts (a contact range
        reaching half a box side), an unknown potential, or a packing whose
        file declares walls (``meta["periodic"]`` False in some direction):
        its network is built with :meth:`ContactNetwork.from_contacts`.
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
    tol, potential, lam = _contact_range(packing, tol, potential, range_factor)
    _check_periodic(packing)
    return _network_in_range(packing, tol, potential, lam, remove_rattlers)


def _network_in_range(packing: Packing, tol: float, potential, lam: float, remove_rattlers: bool) -> ContactNetwork:
    """The network of the pairs within ``lam (R_i + R_j)(1 + tol)``, rattlers removed or not."""
    n = packing.n
    i, j, branch, dist, sig = _pairs_in_range(packing, lam, tol)
    if remove_rattlers:
        rattler = find_rattlers(n, i, j, branch)
    else:
        rattler = np.zeros(n, dtype=bool)
    keep = ~rattler[i] & ~rattler[j]
    _warn_if_loose(n, int(rattler.sum()), int(keep.sum()), potential, lam)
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
        positions=packing.positions,
        radii=packing.radii,
    )


def check_forces(f, n_contacts: int) -> np.ndarray:
    """Validate contact-force magnitudes: real, finite, shape ``(n_contacts,)``.

    Returns them as a float64 array (not copied when already one); raises
    :class:`InvalidNetworkError` naming the argument ``f`` and the offending
    value otherwise (:func:`polytope.validation.check_array`).
    """
    return check_array("f", f, shape=(n_contacts,), error=InvalidNetworkError)


# ---------------------------------------------------------------- contacts you bring

def _index_array(a, name: str, n: int, ndim: int) -> np.ndarray:
    """Integer indices (int64) with ``ndim`` dims; integral floats accepted."""
    arr = np.asarray(a)
    if arr.size == 0:
        return np.zeros((0, 2) if ndim == 2 else (0,), dtype=np.int64)
    if not (np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)):
        raise InvalidContactsError(f"{name} must hold integer grain indices, got dtype {arr.dtype}")
    if np.issubdtype(arr.dtype, np.floating):
        if not np.all(np.isfinite(arr)) or np.any(arr != np.round(arr)):
            raise InvalidContactsError(f"{name} must hold integer grain indices, got {arr!r:.80}")
    if arr.ndim != ndim or (ndim == 2 and arr.shape[1] != 2):
        want = "(P, 2)" if ndim == 2 else "(k,)"
        raise InvalidContactsError(f"{name} must have shape {want}, got shape {arr.shape}")
    idx = arr.astype(np.int64)
    bad = (idx < 0) | (idx >= n)
    if bad.any():
        k = int(np.argwhere(bad)[0][0])
        raise ContactIndexError(f"{name}[{k}] = {idx[k].tolist()} names a grain outside [0, N = {n})")
    return idx


def _canonical_pairs(pairs: np.ndarray) -> np.ndarray:
    """Pairs as ``i < j``, sorted; refuses self contacts and duplicates."""
    self_c = pairs[:, 0] == pairs[:, 1]
    if self_c.any():
        k = int(np.flatnonzero(self_c)[0])
        raise SelfContactError(f"pairs[{k}] = {pairs[k].tolist()} joins grain {pairs[k, 0]} to itself")
    i, j = pairs.min(axis=1), pairs.max(axis=1)
    order = np.lexsort((j, i))
    same = (np.diff(i[order]) == 0) & (np.diff(j[order]) == 0)
    if same.any():
        a, b = order[np.flatnonzero(same)[0]], order[np.flatnonzero(same)[0] + 1]
        a, b = min(a, b), max(a, b)
        raise DuplicateContactError(
            f"pairs[{a}] = {pairs[a].tolist()} and pairs[{b}] = {pairs[b].tolist()} are the same "
            f"contact ({i[order][np.flatnonzero(same)[0]]}, {j[order][np.flatnonzero(same)[0]]})")
    return np.column_stack([i[order], j[order]]).reshape(-1, 2)


def _checked_box(box) -> np.ndarray | None:
    if box is None:
        return None
    b = check_array("box", box, shape=(2,) if np.ndim(box) else (), lo=0.0, lo_open=True, copy=True,
                    error=InvalidContactsError)
    return np.array([b, b]) if b.ndim == 0 else b


def _branch_vectors(pos, pairs, radii, box):
    """``r_i - r_j`` (minimum image in a periodic box) and lengths; refuses zero length."""
    branch = pos[pairs[:, 0]] - pos[pairs[:, 1]]
    if box is not None:
        branch -= box * np.round(branch / box)
    dist = np.hypot(branch[:, 0], branch[:, 1])
    if dist.size:
        scale = (radii[pairs[:, 0]] + radii[pairs[:, 1]] if radii is not None
                 else np.full(dist.size, np.median(dist)))
        bad = ~(dist >= DEGENERATE_REL * scale) | (dist == 0)
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise DegenerateGeometryError(
                f"contact ({pairs[k, 0]}, {pairs[k, 1]}) has a (nearly) zero branch vector: "
                f"length {float(dist[k])!r} < {DEGENERATE_REL:g} * {float(scale[k])!r}; the contact normal is undefined")
    return branch, dist


def _boundary_indices(boundary, n: int) -> np.ndarray:
    """Boundary grains as int64 indices (a list, range or array of indices, or an (N,) bool mask)."""
    if boundary is None:
        return np.zeros(0, dtype=np.int64)
    arr = boundary if isinstance(boundary, np.ndarray) else np.asarray(list(boundary))
    if arr.dtype == bool:
        if arr.shape != (n,):
            raise InvalidContactsError(f"a boolean boundary mask must have shape ({n},), got {arr.shape}")
        return np.flatnonzero(arr)
    return _index_array(arr, "boundary", n, 1)


def _network_from_contacts(positions, pairs, radii, box, boundary, remove_rattlers) -> ContactNetwork:
    """Validate the inputs of :meth:`ContactNetwork.from_contacts` and build the network."""
    pos = check_array("positions", positions, shape=(None, 2), copy=True, error=InvalidContactsError)
    n = pos.shape[0]
    if radii is not None:
        radii = check_array("radii", radii, shape=(n,), lo=0.0, lo_open=True, copy=True,
                            error=InvalidContactsError)
    box = _checked_box(box)
    pairs = _canonical_pairs(_index_array(pairs, "pairs", n, 2))
    bnd = _boundary_indices(boundary, n)
    if np.unique(bnd).size != bnd.size:
        raise InvalidContactsError(f"boundary lists a grain more than once: {bnd.tolist()!r:.80}")
    branch, dist = _branch_vectors(pos, pairs, radii, box)
    i, j = pairs[:, 0], pairs[:, 1]
    is_bnd = np.zeros(n, dtype=bool)
    is_bnd[bnd] = True
    rattler = (find_rattlers(n, i, j, branch, exempt=is_bnd) if remove_rattlers
               else np.zeros(n, dtype=bool))
    keep = ~rattler[i] & ~rattler[j]
    _warn_if_loose(n, int(rattler.sum()), int(keep.sum()), None, None, source="the given contacts")
    pairs, branch, dist = pairs[keep], branch[keep], dist[keep]
    normal = branch / dist[:, None]
    phi = np.mod(np.arctan2(normal[:, 1], normal[:, 0]), np.pi)
    phi[phi >= np.pi] = 0.0
    return ContactNetwork(
        n_total=n, particles=readonly(np.flatnonzero(~rattler)),
        rattlers=readonly(np.flatnonzero(rattler)), pairs=readonly(pairs.astype(np.int64)),
        branch=readonly(branch.reshape(-1, 2)), length=readonly(dist),
        normal=readonly(normal.reshape(-1, 2)), phi=readonly(phi), md_forces=None,
        box=None if box is None else readonly(box), potential=None,
        range_factor=float("nan"), tol=float("nan"),
        boundary=readonly(np.flatnonzero(is_bnd & ~rattler)),
        positions=readonly(pos), radii=None if radii is None else readonly(radii))


def contact_pairs(positions, radii, *, box=None, tol: float = DEFAULT_TOL) -> np.ndarray:
    """Touching or overlapping disks: pairs with ``d < (R_i + R_j)(1 + tol)``.

    Parameters
    ----------
    positions : (N, 2) array_like of float
    radii : (N,) array_like of float
    box : (2,) array_like of float, optional
        Periodic box (minimum-image distances); None: no periodicity.
    tol : float
        Relative contact tolerance, ``0 <= tol < 0.1``.

    Returns
    -------
    (P, 2) int64
        Pairs ``i < j``, sorted; ready for :meth:`ContactNetwork.from_contacts`.

    Examples
    --------
    >>> contact_pairs([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0]], [0.5, 0.5, 0.5]).tolist()
    [[0, 1]]
    """
    tol = check_scalar("tol", tol, lo=0.0, hi=0.1, hi_open=True, error=InvalidOptionError,
                       message="tol must be a relative tolerance in [0, 0.1), got tol={value!r}")
    pos = check_array("positions", positions, shape=(None, 2), copy=True, error=InvalidContactsError)
    r = check_array("radii", radii, shape=(pos.shape[0],), lo=0.0, lo_open=True, copy=True,
                    error=InvalidContactsError)
    box = _checked_box(box)
    reach = 2.0 * r.max() * (1.0 + tol) if r.size else 0.0
    if box is not None:
        if reach >= 0.5 * box.min():
            raise InvalidContactsError(f"box = {box.tolist()} is too small: the contact range "
                                       f"{reach:.6g} must be below half the smallest box side")
        wrapped = np.mod(pos, box)
        wrapped[wrapped >= box] = 0.0      # np.mod of a tiny negative number can round to L
        i, j, _, dist = candidate_pairs(wrapped, box, reach)
    else:
        found = cKDTree(pos).query_pairs(reach, output_type="ndarray").astype(np.int64)
        found = found.reshape(-1, 2)
        i, j = found.min(axis=1), found.max(axis=1)
        order = np.lexsort((j, i))
        i, j = i[order], j[order]
        d = pos[i] - pos[j]
        dist = np.hypot(d[:, 0], d[:, 1])
    touch = dist < (r[i] + r[j]) * (1.0 + tol)
    return np.column_stack([i[touch], j[touch]]).astype(np.int64).reshape(-1, 2)
