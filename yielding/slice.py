"""A three-dimensional slice of the force space F, cut into the polygons F_tau.

F (balanced repulsive networks with ``sigma_xx = sigma_yy = 1/2``, tau free;
:func:`yielding.force_space_free_shear`) has dimension ``(z - 4) N' / 2``, far
too many to draw. :func:`force_space_slice` takes the affine 3-space through
an interior point ``x_0`` of F_{tau_0}, the LP vertex ``v_m`` that carries
``tau_m`` (:attr:`yielding.YieldStress.f_max`) and two random unit directions
``d_1, d_2`` along which force balance and the whole stress stay fixed::

    x(t, u, w) = x_0 + t (v_m - x_0) + u d_1 + w d_2

tau grows linearly with ``t`` from ``tau_0`` to ``tau_m``, and at fixed ``t``
the slice of F_tau is the convex polygon ``{(u, w) : x(t, u, w) >= 0}``,
which shrinks to the single network ``v_m`` at ``t = 1`` (``u, w`` in units
of force). This is the picture of the force space collapsing onto the
optimal vertex as ``tau -> tau_m`` in Snoeijer, Ellenbroek, Vlugt & van
Hecke, Phys. Rev. Lett. 96, 098001 (2006), doi:10.1103/PhysRevLett.96.098001
(their Fig. 4b), drawn from a real packing.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.optimize import linprog
from scipy.sparse.linalg import lsqr
from scipy.spatial import ConvexHull, HalfspaceIntersection

from polytope.validation import check_array, check_scalar, readonly

from .balance import force_balance_matrix, stress_rows
from .errors import InvalidOptionError, InvalidStressError
from .force_space import checked_interval, force_space

__all__ = ["ForceSpaceSlice", "force_space_slice", "fixed_stress_directions", "slice_polygon",
           "polygon_rms_radius"]


@dataclass(frozen=True, eq=False)
class ForceSpaceSlice:
    """Polygons of a 3D slice of F at constant tau (:func:`force_space_slice`).

    Attributes
    ----------
    tau, t : (n_cuts,) float, read-only
        The shear stress of each cut and its position ``t`` in ``[0, 1]``
        along ``x_0 -> v_m``.
    polygons : tuple of (k, 2) float arrays, read-only
        Vertices ``(u, w)`` of each cut, counter-clockwise; a cut at tau_m
        (and one too thin to resolve) holds the single point ``(0, 0)``.
    rms_radius : (n_cuts,) float, read-only
        RMS distance of each polygon's area from its centroid (0 for a point).
    tau_0, tau_m : float
        The ends of the slice.
    origin, vertex : (n_contacts,) float, read-only
        ``x_0`` (the centre of F_{tau_0}'s hull) and ``v_m``.
    directions : (n_contacts, 2) float, read-only
        ``d_1, d_2``: orthonormal, zero on the coordinates fixed at 0 on F.
    residual : float
        Largest ``|B d|`` and ``|S d|`` of the directions (balance and stress rows).
    """

    tau: np.ndarray
    t: np.ndarray
    polygons: tuple = field(repr=False)
    rms_radius: np.ndarray = field(repr=False)
    tau_0: float
    tau_m: float
    origin: np.ndarray = field(repr=False)
    vertex: np.ndarray = field(repr=False)
    directions: np.ndarray = field(repr=False)
    residual: float

    @property
    def n_cuts(self) -> int:
        return len(self.polygons)

    @property
    def offsets(self) -> np.ndarray:
        """``(n_cuts + 1,)`` int: the vertices of cut ``k`` are rows ``offsets[k]:offsets[k+1]``
        of :attr:`vertices`."""
        return np.r_[0, np.cumsum([len(p) for p in self.polygons])]

    @property
    def vertices(self) -> np.ndarray:
        """``(sum k, 2)``: every cut's vertices, cut after cut."""
        return np.concatenate(self.polygons)

    def networks(self, k: int) -> np.ndarray:
        """The force networks ``(len(polygons[k]), n_contacts)`` at the vertices of cut ``k``."""
        p = self.polygons[k]
        base = self.origin + self.t[k] * (self.vertex - self.origin)
        return base[None, :] + p[:, :1] * self.directions[:, 0] + p[:, 1:] * self.directions[:, 1]


def fixed_stress_directions(network, free, rng, k: int = 2) -> tuple[np.ndarray, float]:
    """``k`` orthonormal directions on which force balance and every stress component stay fixed.

    Parameters
    ----------
    network : ContactNetwork
    free : (n_contacts,) bool
        The coordinates that may move (the others stay 0).
    rng : numpy.random.Generator
    k : int

    Returns
    -------
    D : (n_contacts, k) float
        Projections of random vectors onto the null space of the balance and
        stress rows (restricted to `free`), by sparse least squares,
        orthonormalised; zero off `free`.
    residual : float
        ``max |M D|`` over those rows.
    """
    M = sp.vstack([force_balance_matrix(network), stress_rows(network)], format="csr")[:, free]
    D = []
    for _ in range(k):
        r = rng.standard_normal(int(free.sum()))
        for _ in range(2):      # twice: the second pass removes what lsqr left
            y = lsqr(M.T, r, atol=1e-14, btol=1e-14, iter_lim=20 * M.shape[0])[0]
            r = r - M.T @ y
            for d in D:
                r = r - (d @ r) * d
        D.append(r / np.linalg.norm(r))
    out = np.zeros((free.size, k))
    out[free] = np.stack(D, axis=1)
    return out, float(np.abs(M @ out[free]).max())


def slice_polygon(a, c) -> np.ndarray:
    """Vertices ``(k, 2)`` in counter-clockwise order of ``{y : a y + c >= 0}`` (``(0, 2)`` if empty).

    Parameters
    ----------
    a : (m, 2) float
    c : (m,) float

    Examples
    --------
    >>> import numpy as np
    >>> square = slice_polygon(np.array([[1.0, 0], [-1, 0], [0, 1], [0, -1]]), np.ones(4))
    >>> sorted(map(tuple, square.round(12).tolist()))
    [(-1.0, -1.0), (-1.0, 1.0), (1.0, -1.0), (1.0, 1.0)]
    """
    norm = np.linalg.norm(a, axis=1)
    keep = norm > 1e-12
    a, c, norm = a[keep], c[keep], norm[keep]
    # Chebyshev centre: max r s.t. a y + c >= r |a|
    res = linprog([0, 0, -1], A_ub=np.c_[-a, norm], b_ub=c, bounds=[(None, None)] * 2 + [(0, None)],
                  method="highs")
    if res.status != 0 or res.x[2] <= 1e-9 * max(1.0, float(np.abs(c).max())):
        return np.zeros((0, 2))
    hs = HalfspaceIntersection(np.c_[-a, -c], res.x[:2])
    v = hs.intersections
    return v[ConvexHull(v).vertices]


def polygon_rms_radius(p) -> float:
    """RMS distance from the centroid over the area of a convex polygon ``(k, 2)`` (0 for k < 3).

    Examples
    --------
    A square of side 2: ``sqrt((2^2 + 2^2) / 12)``.

    >>> import numpy as np
    >>> round(polygon_rms_radius(np.array([[-1.0, -1], [1, -1], [1, 1], [-1, 1]])), 12)
    0.816496580928
    """
    if len(p) < 3:
        return 0.0
    c0 = p.mean(axis=0)
    tot_a = tot_m = 0.0
    cen = np.zeros(2)
    tris = [(c0, p[i], p[(i + 1) % len(p)]) for i in range(len(p))]
    for a, b, c in tris:
        ar = 0.5 * abs((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))
        tot_a += ar
        cen += ar * (a + b + c) / 3
    cen /= tot_a
    for a, b, c in tris:
        ar = 0.5 * abs((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))
        q = [a - cen, b - cen, c - cen]
        # second moment of a triangle about the origin: A/6 (sum |q_i|^2 + sum_i<j q_i.q_j)
        tot_m += ar / 6 * (sum(x @ x for x in q) + q[0] @ q[1] + q[1] @ q[2] + q[0] @ q[2])
    return float(np.sqrt(tot_m / tot_a))


def _slice_ends(network, interval, vertex) -> tuple[float, float, np.ndarray]:
    """``(tau_min, tau_m, v_m)`` validated: a proper interval and the vertex at its top."""
    lo, hi = checked_interval(interval, network)
    if vertex is None:
        vertex = getattr(interval, "f_max", None)
        if vertex is None:
            raise InvalidStressError("force_space_slice needs the optimal network at tau_max: give a "
                                     "YieldStress with f_max, or vertex=")
    n_c = int(np.asarray(network.pairs).shape[0])
    v_m = check_array("vertex", vertex, shape=(n_c,), error=InvalidStressError)
    if not hi > lo:
        raise InvalidStressError(f"the interval [{lo!r}, {hi!r}] is a single point: F is one "
                                 "network and has no slice")
    return lo, hi, v_m


def force_space_slice(network, interval, n_cuts: int = 9, *, vertex=None, rng=None) -> ForceSpaceSlice:
    """Polygons of a 3D slice of F at ``n_cuts`` values of tau from tau_0 to tau_m.

    Parameters
    ----------
    network : ContactNetwork
    interval : YieldStress or (float, float)
        The feasible interval of tau (:func:`yielding.yield_stress`); a pair
        needs `vertex`.
    n_cuts : int
        Number of constant-tau cuts (>= 2), evenly spaced in ``t``.
    vertex : (n_contacts,) array_like of float, optional
        The LP vertex at tau_m; default ``interval.f_max``.
    rng : seed or Generator
        Picks the two in-plane directions.

    Returns
    -------
    ForceSpaceSlice

    Raises
    ------
    InvalidStressError
        A malformed interval, one that is a single point, or no vertex.
    InvalidOptionError
        ``n_cuts`` not an integer >= 2.

    Notes
    -----
    ``tau_0 = 0`` when 0 is inside the interval, else its middle; ``x_0`` is
    the centre of the affine hull of F_{tau_0} (:attr:`polytope.Polytope.hull`).
    The directions solve ``B d = 0, S d = 0`` on the coordinates free on F_{tau_0}
    (:func:`fixed_stress_directions`), so every point of a cut carries exactly
    the stress of its tau; the cut is ``x >= 0`` (:func:`slice_polygon`). The
    construction is that of the module docstring (Snoeijer et al., PRL 96,
    098001 (2006), Fig. 4b).

    Examples
    --------
    >>> import numpy as np
    >>> from yielding import contact_network, generate_packing, yield_stress
    >>> net = contact_network(generate_packing(64, z=5.0, rng=1))
    >>> sl = force_space_slice(net, yield_stress(net), 5, rng=0)
    >>> sl.n_cuts, bool(np.isclose(sl.tau[-1], sl.tau_m)), float(sl.rms_radius[-1])
    (5, True, 0.0)
    >>> bool(sl.rms_radius[0] > sl.rms_radius[-2] > 0)      # shrinking to the vertex
    True
    >>> bool(sl.networks(1).min() >= -1e-9)                   # repulsive networks of F_tau
    True
    """
    rng = np.random.default_rng(rng)
    n_cuts = check_scalar("n_cuts", n_cuts, kind="int", lo=2, error=InvalidOptionError)
    tau_min, tau_m, v_m = _slice_ends(network, interval, vertex)
    tau0 = 0.0 if tau_min < 0.0 < tau_m else 0.5 * (tau_min + tau_m)
    hull = force_space(network, tau0, interval=(tau_min, tau_m)).hull
    x0 = np.asarray(hull.x0, float)
    D, resid = fixed_stress_directions(network, np.asarray(hull.free, bool), rng)
    ts = np.linspace(0.0, 1.0, n_cuts)
    polys = [slice_polygon(D, x0 + t * (v_m - x0)) if t < 1 else np.zeros((1, 2)) for t in ts]
    polys = [p if len(p) else np.zeros((1, 2)) for p in polys]   # a cut too thin to resolve: a point
    return ForceSpaceSlice(
        tau=readonly(tau0 + ts * (tau_m - tau0)), t=readonly(ts),
        polygons=tuple(readonly(p) for p in polys),
        rms_radius=readonly(np.array([polygon_rms_radius(p) for p in polys])),
        tau_0=tau0, tau_m=tau_m, origin=readonly(np.array(x0)), vertex=readonly(np.array(v_m)),
        directions=readonly(D), residual=resid)
