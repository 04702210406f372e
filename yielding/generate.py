"""Jammed 50:50 bidisperse disk packings by FIRE energy minimisation.

:func:`generate_packing` builds the kind of packing the force ensemble of
Snoeijer et al. (PRL 96, 098001 (2006), doi:10.1103/PhysRevLett.96.098001)
starts from: ``N`` frictionless disks, half of radius 0.5 and half of radius
0.7 (diameter ratio 1.4), in a periodic square box, interacting by a purely
repulsive potential (repulsive Lennard-Jones/WCA, or harmonic), relaxed to an
energy minimum.

How ``z`` is set
----------------
The coordination number is controlled by the packing fraction. Contacts are
the pairs inside the potential's range ``lambda (R_i + R_j)``
(``lambda = 2^(1/6)`` for WCA, 1 for harmonic), so ``z`` depends only on
``phi_eff = lambda^2 phi``, the packing fraction of disks whose diameter is
that range (``phi = sum(pi R_i^2) / L^2`` of the stored radii). Rattlers are
removed before counting (see :mod:`yielding.contacts`). ``z`` rises from
about 4 at jamming (``phi_eff ~ 0.84``) as the soft disks are compressed; with
WCA, z = 6 needs ``phi_eff ~ 1.7`` (strong compression), which is what the
paper's "different densities" of a purely repulsive LJ system amount to.
Given a target ``z`` the generator searches ``phi`` (secant steps inside a
bracket, falling back to bisection); each new trial starts from the previous
minimised configuration rescaled to the new box, which is both faster and
follows ``z(phi)`` continuously. The returned packing is an evaluated trial
whose measured ``z`` is within ``z_tol`` of the target.

Anisotropic preparation
-----------------------
``shear_strain=e`` prepares the packing under a deviatoric load: the jammed
packing is sheared athermally and quasi-statically (affine steps of at most
:data:`SHEAR_STEP`, each followed by a FIRE minimisation; Maloney and Lemaitre,
PRE 74, 016118 (2006), doi:10.1103/PhysRevE.74.016118) at constant area from the
square box to ``(L e^-e, L e^e)``, and with a target ``z`` the packing fraction
is searched again at that box shape. The frozen packing holds the load (its
own forces have ``sigma_xx > sigma_yy`` for ``e > 0``) and a fabric gathered
along the compressed axis; its size is measured (``analysis.fabric_tensor``),
not set: once the packing flows it no longer grows with ``e``.

Minimisation
------------
FIRE (Bitzek et al. 2006, doi:10.1103/PhysRevLett.97.170201, with the
FIRE 2.0 details of Guenole et al. 2020, doi:10.1016/j.commatsci.2020.109584)
from uniformly random positions, until the largest net force on any disk is
below ``1e-12`` of the mean contact force, or below the float64 round-off
floor ``4 eps_mach <k r>`` (``k`` contact stiffness, ``r`` contact length:
the force change of a one-ulp change of a separation). The floor matters only
close to jamming, where forces are small; the stored float64 positions
(rounded to ulp(L)) then balance a little less well than the minimiser's own
state (``meta`` reports both). Random starts are first relaxed with a
harmonic potential of the same range (WCA forces at random overlaps
diverge). Neighbour lists come from ``scipy.spatial.cKDTree(boxsize=...)``
with a skin of 0.2 and are rebuilt when a disk has moved more than half the
skin; the force loop is compiled with numba.
"""

from __future__ import annotations

import math
import numbers
import time

import numpy as np

from polytope.validation import check_scalar

from ._fire import ALPHA0, REBUILD, fire_block, stiffness_bound
from ._fire import MAX_STEPS as FIRE_MAX_STEPS
from ._fire import UNJAMMED as FIRE_UNJAMMED
from ._neighbours import candidate_pairs
from ._potentials import POTENTIALS
from .contacts import contact_network
from .errors import InvalidOptionError, PackingGenerationError
from .packing import Packing

__all__ = ["generate_packing", "SMALL_RADIUS", "DIAMETER_RATIO", "FTOL_REL", "SHEAR_STEP"]

SMALL_RADIUS = 0.5
DIAMETER_RATIO = 1.4
#: Convergence: max |net force| < FTOL_REL * mean contact force.
FTOL_REL = 1e-12
SKIN = 0.2
#: dt_max = DT_FACTOR / sqrt(stiffness bound); 2 / sqrt(lambda_max) is the
#: stability limit of the integrator and the bound overestimates lambda_max.
DT_FACTOR = 0.5
#: Mean contact force below this (units epsilon / sigma_small) = unjammed:
#: such a state relaxes to zero energy (z of a jammed state there is 4 + O(1e-4)).
FORCE_FLOOR = 1e-9
MAX_STEPS = 1_000_000
MIN_N = 16
#: Largest strain increment of one affine step of the quasi-static pure shear (``shear_strain``).
SHEAR_STEP = 0.01
MAX_TRIALS = 60

# Starting guesses phi_eff(z) of the search, read off large (N = 1024)
# packings; only where the search starts, never the answer.
_GUESS = {
    "wca": ([4.0, 4.5, 5.0, 5.5, 6.0, 6.5], [0.843, 0.868, 0.93, 1.11, 1.70, 2.6]),
    "harmonic": ([4.0, 4.5, 5.0, 5.5, 6.0, 6.5], [0.843, 0.87, 0.95, 1.08, 1.30, 1.8]),
}
_PHI_EFF_MAX = {"wca": 3.0, "harmonic": 2.5}
_PHI_EFF_MIN = 0.5


def _radii(n: int) -> np.ndarray:
    r = np.full(n, SMALL_RADIUS * DIAMETER_RATIO)
    r[: n // 2] = SMALL_RADIUS
    return r


def _box_for(radii: np.ndarray, phi: float) -> float:
    return math.sqrt(math.pi * float(np.sum(radii ** 2)) / phi)


class _Minimiser:
    """FIRE minimisation of one configuration with a rebuilt Verlet list."""

    def __init__(self, radii: np.ndarray, potential: str, epsilon: float = 1.0):
        self.radii = radii
        self.code, self.lam = POTENTIALS[potential]
        self.eps = epsilon
        self.steps = 0
        self.rebuilds = 0

    def run(self, x: np.ndarray, L: float, *, code: int | None = None,
            range_scale: float = 1.0, ftol: float = FTOL_REL,
            max_steps: int = MAX_STEPS, shape=None) -> tuple[np.ndarray, dict]:
        """Minimise from x (N, 2) in the box (L, L), or ``L * shape`` (a rectangle); returns (x, info)."""
        code = self.code if code is None else code
        box = np.array([L, L]) if shape is None else L * np.asarray(shape, dtype=float)
        # sigma used by the kernel; the pre-relaxation uses harmonic disks
        # whose sigma is the WCA range (range_scale = lambda).
        n = x.shape[0]
        cut_max = self.lam * 2.0 * self.radii.max()
        if cut_max + SKIN >= 0.5 * float(box.min()):
            raise PackingGenerationError(
                f"box L = {float(box.min()):.4g} too small for N = {n} at this density: the "
                f"neighbour range {cut_max + SKIN:.4g} reaches half the box; use more disks")
        u = np.zeros_like(x)
        v = np.zeros_like(x)
        state = np.array([np.nan, ALPHA0, 0.0])
        remaining = max_steps
        while True:
            x = np.mod(x, box)
            x[x >= box] = 0.0
            i, j, dref, dist = candidate_pairs(x, box, cut_max + SKIN)
            sig_pair = self.radii[i] + self.radii[j]
            keep = dist < self.lam * sig_pair + SKIN
            i, j, dref, sig_pair = i[keep], j[keep], np.ascontiguousarray(dref[keep]), sig_pair[keep]
            rc2 = (self.lam * sig_pair) ** 2
            sig_k = sig_pair * range_scale
            self.rebuilds += 1
            kmax = stiffness_bound(u, i, j, dref, sig_k, rc2, code, self.eps, n)
            dt_max = DT_FACTOR / math.sqrt(kmax) if kmax > 0 else DT_FACTOR
            if not np.isfinite(state[0]):
                state[0] = 0.1 * dt_max
            state[0] = min(state[0], dt_max)
            res = fire_block(u, v, i, j, dref, sig_k, rc2, code, self.eps, state,
                                   dt_max, remaining, 0.5 * SKIN, ftol, 0.1 * SMALL_RADIUS,
                                   FORCE_FLOOR * self.eps)
            status, steps, energy, fmean, fmax, nc, floor = res
            remaining -= steps
            self.steps += steps
            x = x + u
            u[:] = 0.0
            if status == REBUILD and remaining > 0:
                continue
            break
        x = np.mod(x, box)
        x[x >= box] = 0.0
        info = dict(status=int(status), energy=float(energy), mean_force=float(fmean),
                    max_force=float(fmax), n_overlaps=int(nc), roundoff_floor=float(floor))
        return x, info


_REAL = "{name} must be a real number, got {name}={value!r} ({type})"


def _check_arguments(N, z, phi, potential, z_tol):
    """Validated ``(N, z, phi, z_tol)``; the message names the argument and its value."""
    N = check_scalar("N", N, kind="int", lo=MIN_N, error=InvalidOptionError,
                     message=f"N must be an integer >= {MIN_N}, got N={{value!r}}")
    if not isinstance(potential, str) or potential not in POTENTIALS:
        raise InvalidOptionError(f"potential must be one of {sorted(POTENTIALS)}, got potential={potential!r}")
    if (z is None) == (phi is None):
        raise InvalidOptionError(f"give exactly one of z and phi, got z={z!r}, phi={phi!r}")
    if z is not None:
        z = check_scalar("z", z, lo=0.0, hi=12.0, lo_open=True, hi_open=True, error=InvalidOptionError,
                         message="z must be a finite coordination number in (0, 12), got z={value!r}",
                         type_message=_REAL)
    if phi is not None:
        phi = check_scalar("phi", phi, lo=0.0, lo_open=True, error=InvalidOptionError,
                           message="phi must be finite and > 0, got phi={value!r}", type_message=_REAL)
    z_tol = check_scalar("z_tol", z_tol, lo=0.0, lo_open=True, error=InvalidOptionError,
                         message="z_tol must be > 0, got z_tol={value!r}", type_message=_REAL)
    return N, z, phi, z_tol


def _as_int_seed(rng):
    return int(rng) if isinstance(rng, numbers.Integral) else None


class _Trials:
    """The phi trials of one generation: starts, evaluations, their log and the progress bar."""

    def __init__(self, N: int, potential: str, rng: np.random.Generator, progress: bool):
        self.N = N
        self.potential = potential
        self.lam = POTENTIALS[potential][1]
        self.radii = _radii(N)
        self.mini = _Minimiser(self.radii, potential)
        self.rng = rng
        self.log: list[list[float]] = []     # [phi_eff, z] of every evaluated trial
        self.shape = None                     # box (L, L); after a pure shear (L e^-e, L e^e)
        self.shear_steps = 0
        self.bar = None
        if progress:
            from tqdm import tqdm
            self.bar = tqdm(desc=f"generate_packing N={N}", unit="trial")

    def random_start(self, phi_nom: float) -> tuple[np.ndarray, float]:
        """Uniformly random positions in the box of nominal packing fraction `phi_nom`."""
        L = _box_for(self.radii, phi_nom)
        x = self.rng.uniform(0.0, L, size=(self.N, 2))
        # soft pre-relaxation: harmonic disks with the full range as diameter
        x, _ = self.mini.run(x, L, code=1, range_scale=self.lam, ftol=1e-3)
        return x, L

    def evaluate(self, x: np.ndarray, L: float):
        """Minimise from `x` in the box `L`; returns ``(x, L, packing, network, info, z)``."""
        lam, radii = self.lam, self.radii
        x, info = self.mini.run(x, L, shape=self.shape)
        if info["status"] == FIRE_MAX_STEPS:
            raise PackingGenerationError(
                f"FIRE did not converge in {MAX_STEPS} steps at phi_eff = "
                f"{lam ** 2 * np.pi * np.sum(radii ** 2) / L ** 2:.6g} "
                f"(max force / mean force = {info['max_force'] / max(info['mean_force'], 1e-300):.3g})")
        box = np.array([L, L]) if self.shape is None else L * self.shape
        pk = Packing(x, radii, box, {"potential": self.potential, "epsilon": 1.0})
        if info["status"] == FIRE_UNJAMMED:
            zz = 0.0
            net = None
        else:
            net = _network(pk)
            zz = net.z
        phi_eff = lam ** 2 * pk.phi
        self.log.append([phi_eff, zz])
        return x, L, pk, net, info, zz

    def shear(self, x: np.ndarray, L: float, strain: float) -> np.ndarray:
        """Athermal quasi-static pure shear at constant area from the minimised ``x`` in the
        square box of side ``L`` to the box ``(L e^-strain, L e^strain)``: affine steps of at
        most :data:`SHEAR_STEP` in strain, each followed by a FIRE minimisation."""
        n = max(1, math.ceil(abs(strain) / SHEAR_STEP))
        old = np.ones(2)
        for k in range(1, n + 1):
            e = strain * k / n
            new = np.array([math.exp(-e), math.exp(e)])
            x = x * (new / old)
            self.shape, old = new, new
            x, info = self.mini.run(x, L, shape=new)
            if info["status"] == FIRE_MAX_STEPS:
                raise PackingGenerationError(f"FIRE did not converge in {MAX_STEPS} steps at shear strain "
                                             f"{e:.4g} of shear_strain={strain!r}")
        self.shear_steps = n
        return x

    def tick(self, zz: float, phi_eff: float) -> None:
        if self.bar is not None:
            self.bar.update(1)
            self.bar.set_postfix(phi_eff=f"{phi_eff:.5g}", z=f"{zz:.4g}")

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def generate_packing(N: int, *, z: float | None = None, phi: float | None = None,
                     potential: str = "wca", rng=None, progress: bool = False,
                     z_tol: float = 0.05, shear_strain: float = 0.0) -> Packing:
    """Generate a jammed 50:50 bidisperse packing of disks (periodic square box).

    Parameters
    ----------
    N : int
        Number of disks, ``N >= 16``: ``N // 2`` of radius 0.5 and the rest of
        radius 0.7 (diameter ratio 1.4). Lengths in units of the small
        diameter; energies in units of ``epsilon = 1``.
    z : float, optional
        Target coordination number after rattler removal (contacts = pairs
        inside the potential's range). The packing fraction is searched until
        ``|z_reached - z| <= z_tol / 2``; if the search ends (bracket
        collapsed, trial budget spent) the nearest trial is returned when it is
        within ``z_tol``, else PackingGenerationError.
    phi : float, optional
        Nominal packing fraction ``sum(pi R_i^2) / L^2`` of the stored radii
        (``phi_eff = lambda^2 phi``). Give exactly one of ``z`` and ``phi``.
    potential : {"wca", "harmonic"}
        ``"wca"``: ``V = 4 [(sigma/r)^12 - (sigma/r)^6] + 1`` for
        ``r < 2^(1/6) sigma``; ``"harmonic"``: ``V = (1 - r/sigma)^2 / 2`` for
        ``r < sigma``; ``sigma = R_i + R_j``.
    rng : None, int or numpy.random.Generator
        Randomness of the initial positions. The same seed gives the same
        packing, bit for bit, on the same machine.
    progress : bool
        Show a tqdm bar over the phi trials.
    z_tol : float
        Largest accepted ``|z_reached - z|`` (default 0.05; the search aims at
        half of it).
    shear_strain : float
        Pure-shear strain ``e`` (``|e| <= 1``) applied quasi-statically to the jammed
        packing before the network is frozen (anisotropic fabric): at constant area
        from the square box to ``(L e^-e, L e^e)`` in affine steps of at most
        :data:`SHEAR_STEP`, each FIRE-minimised; with ``z`` the packing fraction is
        then searched again at that shape. ``e > 0`` compresses along x. Default 0:
        the isotropic packing, bit for bit as without it.

    Returns
    -------
    Packing
        With ``meta``: ``potential``, ``epsilon``, ``range_factor`` (lambda),
        ``phi``, ``phi_eff``, ``z_target``, ``z``, ``n_rattlers``,
        ``n_contacts``, ``energy`` (total, units epsilon), ``pressure``
        (virial ``sum_c f_c r_c / (2 L^2)``), ``mean_force``,
        ``max_force_ratio`` (max net force / mean contact force reached by the
        minimiser), ``max_force_ratio_stored`` (the same recomputed from the
        stored float64 positions), ``fire_steps``, ``trials`` (list of
        ``[phi_eff, z]`` evaluated), ``seconds``, ``seed`` (the int seed, or
        None), ``generator``; with a shear, ``shear_strain`` and
        ``shear_steps`` too.

    Raises
    ------
    InvalidOptionError
        (a ``ValueError``) Bad arguments: not a real number, non-finite, out
        of range (the message names the argument and its value).
    PackingGenerationError
        The target ``z`` cannot be reached (below jamming, ``z < ~4``, or
        beyond the largest density tried), or a minimisation did not converge.

    Notes
    -----
    FIRE: Bitzek et al., PRL 97, 170201 (2006), doi:10.1103/PhysRevLett.97.170201.
    Convergence: ``max_i |F_i| < max(1e-12 <f>, 4 eps_mach <k r>)`` (round-off
    floor, see the module docstring). See the module docstring for the
    ``phi`` search. FIRE slows down near jamming, so packings close to
    ``z = 4`` take longest.

    Examples
    --------
    >>> from yielding import generate_packing
    >>> p = generate_packing(64, z=5.0, rng=1)
    >>> p.n, p.meta["z"], p.meta["potential"]
    (64, 5.0, 'wca')
    >>> bool(p.meta["max_force_ratio"] < 1e-12)
    True
    >>> again = generate_packing(64, z=5.0, rng=1)    # same seed, same packing
    >>> bool((again.positions == p.positions).all())
    True
    >>> q = generate_packing(32, phi=0.8, potential="harmonic", rng=3)
    >>> round(q.phi, 12), q.meta["z_target"]
    (0.8, None)
    >>> s = generate_packing(64, z=5.0, rng=1, shear_strain=0.2)    # compressed along x
    >>> bool(s.box[0] < s.box[1]), abs(s.meta["z"] - 5.0) <= 0.05, s.meta["shear_steps"]
    (True, True, 20)
    """
    t0 = time.perf_counter()
    N, z, phi, z_tol = _check_arguments(N, z, phi, potential, z_tol)
    shear_strain = check_scalar("shear_strain", shear_strain, lo=-1.0, hi=1.0, error=InvalidOptionError,
                                message="shear_strain must be a finite strain in [-1, 1], got shear_strain={value!r}",
                                type_message=_REAL)
    run = _Trials(N, potential, np.random.default_rng(rng), progress)
    try:
        pk, net, info = _prepare(run, z, phi, z_tol, shear_strain)
    finally:
        run.close()
    return _finish(pk, net, info, run, z, _as_int_seed(rng), t0, shear_strain)


def _prepare(run: _Trials, z, phi, z_tol, shear_strain):
    """The minimised trial at `phi`, or the one the search for `z` ends on; sheared first if asked."""
    if phi is not None:
        x, L = run.random_start(phi)
        x, L, pk, net, info, zz = run.evaluate(x, L)
        if shear_strain != 0.0:
            x, L, pk, net, info, zz = run.evaluate(run.shear(x, L, shear_strain), L)
        run.tick(zz, run.lam ** 2 * phi)
        return pk, net, info
    pk, net, info, _ = _search_z(z, z_tol, run)
    if shear_strain != 0.0:     # shear the jammed packing, then reach z at the new box shape
        L = math.sqrt(pk.volume)
        start = (run.shear(np.array(pk.positions), L, shear_strain), L)
        pk, net, info, _ = _search_z(z, z_tol, run, start=start)
    return pk, net, info


def _search_z(z, z_tol, run: _Trials, start=None):
    """Search phi for the target z: bracket, then safeguarded secant steps (from ``start = (x, L)``,
    else from random positions at the guessed packing fraction)."""
    potential, lam, radii = run.potential, run.lam, run.radii
    random_start, evaluate, tick = run.random_start, run.evaluate, run.tick
    phi_of_L = lambda L: np.pi * np.sum(radii ** 2) / L ** 2  # noqa: E731
    zs, ps = _GUESS[potential]
    if start is None:
        phi_eff = float(np.interp(z, zs, ps))
        phi_eff = min(max(phi_eff, _PHI_EFF_MIN), _PHI_EFF_MAX[potential])
        x, L = random_start(phi_eff / lam ** 2)
    else:
        x, L = start
    lo = hi = None   # (phi_eff, z, x, L) with z below / above the target
    best = None      # the evaluated trial nearest to the target
    for _ in range(MAX_TRIALS):
        x, L, pk, net, info, zz = evaluate(x, L)
        pe = lam ** 2 * phi_of_L(L)
        tick(zz, pe)
        if best is None or abs(zz - z) < abs(best[3] - z):
            best = (pk, net, info, zz)
        # aim at half the tolerance; the result is guaranteed within z_tol
        if abs(zz - z) <= 0.5 * z_tol:
            return best
        if zz < z:
            lo = (pe, zz, x, L)
        else:
            hi = (pe, zz, x, L)
        if lo is not None and hi is not None:
            if hi[0] - lo[0] < 1e-7 * hi[0]:
                if abs(best[3] - z) <= z_tol:
                    return best
                raise PackingGenerationError(
                    f"z = {z} is not reachable: z jumps from {lo[1]:.4g} to {hi[1]:.4g} "
                    f"between phi_eff = {lo[0]:.8g} and {hi[0]:.8g} (jamming: z < ~4 has no "
                    "mechanically stable packing)")
            # secant (linear interpolation) inside the bracket, kept 10% away from its ends
            w = hi[0] - lo[0]
            t = (z - lo[1]) / (hi[1] - lo[1]) if hi[1] > lo[1] else 0.5
            if lo[1] == 0.0:
                t = 0.5   # unjammed side: z(phi) jumps, interpolation is meaningless
            t = min(max(t, 0.1), 0.9)
            new = lo[0] + t * w
            # start from the trial nearest in phi (continuation)
            start = lo if abs(lo[0] - new) < abs(hi[0] - new) else hi
        else:
            # expand: secant extrapolation from the latest point, step clipped to [0.3%, 25%]
            side = 1.0 if zz < z else -1.0
            slope = _slope_guess(zz, potential)
            step = (z - zz) / slope / pe if slope > 0 else 0.05 * side
            step = side * min(max(abs(step), 0.003), 0.25)
            new = pe * (1.0 + step)
            start = lo if lo is not None else hi
        if new > _PHI_EFF_MAX[potential] or new < _PHI_EFF_MIN:
            raise PackingGenerationError(
                f"z = {z} is not reachable with potential {potential!r}: z = {zz:.4g} at "
                f"phi_eff = {pe:.5g}, next trial phi_eff = {new:.5g} is outside "
                f"[{_PHI_EFF_MIN}, {_PHI_EFF_MAX[potential]}]")
        L_new = math.sqrt(np.pi * np.sum(radii ** 2) * lam ** 2 / new)
        x = start[2] * (L_new / start[3])
        L = L_new
    if abs(best[3] - z) <= z_tol:
        return best
    raise PackingGenerationError(
        f"z = {z}: no trial within z_tol = {z_tol} in {MAX_TRIALS} trials "
        f"(nearest: z = {best[3]:.4g})")


def _slope_guess(zz: float, potential: str) -> float:
    """dz/dphi_eff of the starting-guess table at z (for the bracket search)."""
    zs, ps = _GUESS[potential]
    zq = min(max(zz, zs[0]), zs[-1] - 1e-9)
    k = int(np.searchsorted(zs, zq, side="right")) - 1
    k = min(k, len(zs) - 2)
    return (zs[k + 1] - zs[k]) / (ps[k + 1] - ps[k])


def _network(pk, **kw):
    """contact_network of a trial packing, without its warnings on loose networks: the search
    passes through unjammed states on purpose, and ``meta`` reports the z it reached."""
    import warnings

    from .errors import PackingWarning

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PackingWarning)
        return contact_network(pk, **kw)


def _finish(pk, net, info, run: _Trials, z_target, seed, t0, shear_strain=0.0):
    """The packing with its ``meta``: the reached state and how it was reached."""
    potential, lam = run.potential, run.lam
    if net is None:
        net = _network(pk)
    # force balance on the stored float64 positions (all disks, rattlers too)
    full = _network(pk, remove_rattlers=False)
    fnet = full.net_forces(full.md_forces)
    pos_f = full.md_forces[full.md_forces > 0]
    mean_f = float(pos_f.mean()) if pos_f.size else 0.0
    stored_ratio = float(np.sqrt((fnet ** 2).sum(axis=1)).max() / mean_f) if mean_f > 0 else float("nan")
    pressure = float(np.sum(full.md_forces * full.length) / (2.0 * pk.volume))
    meta = {
        "generator": "yielding.generate_packing",
        "potential": potential,
        "epsilon": 1.0,
        "range_factor": lam,
        "diameter_ratio": DIAMETER_RATIO,
        "n_small": int(pk.n // 2),
        "phi": pk.phi,
        "phi_eff": lam ** 2 * pk.phi,
        "z_target": z_target,
        "z": net.z,
        "n_rattlers": net.n_rattlers,
        "n_contacts": net.n_contacts,
        "energy": info["energy"],
        "pressure": pressure,
        "mean_force": info["mean_force"],
        "max_force_ratio": info["max_force"] / info["mean_force"] if info["mean_force"] > 0 else None,
        "max_force_ratio_stored": stored_ratio,
        "ftol_rel": FTOL_REL,
        "roundoff_floor_ratio": info["roundoff_floor"] / info["mean_force"] if info["mean_force"] > 0 else None,
        "fire_steps": run.mini.steps,
        "trials": run.log,
        "seconds": time.perf_counter() - t0,
        "seed": seed,
    }
    if shear_strain != 0.0:    # the isotropic default's meta stays as it was
        meta.update(shear_strain=shear_strain, shear_steps=run.shear_steps)
    return Packing(pk.positions, pk.radii, pk.box, meta)
