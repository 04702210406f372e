r"""Frictional disk packings from a DEM engine: LAMMPS (GRANULAR package), read back with their forces.

:func:`dem_packing` compresses ``N`` frictional disks, 50:50 bidisperse as
:func:`yielding.generate_packing` makes them (radii 0.5 and 0.7), in a periodic
square box to a target pressure near jamming and quenches them until every
grain balances in force and torque; it returns a :class:`DEMPacking`: the
:class:`~yielding.Packing`, its :class:`~yielding.ContactNetwork` with the
DEM's normal forces (``md_forces``) and tangential forces (``md_tangential``)
attached, and what LAMMPS reported (per-grain net forces and torques, the
virial stress).  LAMMPS is the field's standard DEM engine; it is an optional
extra (``pip install -e ".[dem]"``: the ``lammps`` and ``mpich`` wheels) and
is imported only when a packing is generated, so this module imports without it.

Contact model
-------------
``pair_style granular`` with ``hooke k_n eta_n`` (normal force ``k_n delta -
eta_n m_eff v_n``, ``damping mass_velocity``) and ``tangential
linear_history k_t x_gamma_t mu`` (a tangential spring on the accumulated
tangential displacement, capped at Coulomb's ``|f_t| <= mu f_n`` by rescaling
the spring when it slides); ``fix nve/sphere disc`` (moment of inertia ``m
R^2 / 2``), ``fix enforce2d``, and a global drag on velocities and angular
velocities (``fix viscous``, ``fix viscous/sphere``) that vanishes at rest.
Units: ``k_n = 1``, small diameter 1, areal density 1; time in LAMMPS ``lj``
units, the time step a fraction of the binary collision time.

Protocol
--------
Random positions at packing fraction ``phi_start`` are relaxed, then the box
is compressed affinely in small steps at a constant strain rate, each step a
``change_box ... remap`` and a short run.  Once the (dynamic) pressure passes
the target the box is held and the packing quenched; if the quenched pressure
is off the target by more than ``pressure_tol``, the box is rescaled (a
secant in ``ln L`` on the quenched states, bisection once the target is
bracketed; an unjammed state continues the compression) and quenched again.
The quench stops when the largest net force on any grain is below ``ftol``
times the mean normal force and the largest net torque below ``ftol`` times
the mean normal force times the small radius (or below the round-off floor
``16 eps_mach L k_n``, where that is larger), both computed from the contact
forces read back; the state is not run further, so those are the forces of the
packing returned.  Which contacts stay fully mobilised depends on the quench as
well as on mu: an underdamped relaxation (small ``drag``) unloads contacts that
slid during the compression, an overdamped one keeps them at the cap, at a much
larger cost (``benchmarks/dem.md``).

Contacts and rattlers
---------------------
Contacts are the overlapping pairs (``d < R_i + R_j``), whose forces are
read with ``compute pair/local dist fx fy p1 p2`` (``fx fy``: the normal part of
the force on the first grain, with its damping; ``p1 p2``: its tangential
part); normal and tangential components are taken along the package's
``normal`` and ``t = normal`` rotated by +90 degrees.
Rattlers are removed iteratively as :mod:`yielding.contacts` does, with the
frictional count: a grain with friction can balance force and torque on two
contacts (the forces along the chord between the contact points, within the
Coulomb cones), so a grain is a rattler when it has fewer than two contacts
with non-rattlers (frictionless grains need three and the half-plane test;
with friction the half-plane test does not apply).  The forces a rattler
carried are at most the quench tolerance, which bounds the balance residual
it leaves on its neighbours (:meth:`DEMPacking.residuals`).

References
----------
Silbert, Ertas, Grest, Halsey, Levine, Plimpton, Phys. Rev. E 64, 051302 (2001),
doi:10.1103/PhysRevE.64.051302 (the Hookean contact model with tangential history).
Shundyak, van Hecke, van Saarloos, Phys. Rev. E 75, 010301 (2007),
doi:10.1103/PhysRevE.75.010301; Somfai, van Hecke, Ellenbroek, Shundyak, van Saarloos,
Phys. Rev. E 75, 020301 (2007), doi:10.1103/PhysRevE.75.020301 (z(mu) and the
mobilised contacts of frictional packings near jamming).
Thompson et al., Comput. Phys. Commun. 271, 108171 (2022), doi:10.1016/j.cpc.2021.108171 (LAMMPS).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from polytope.validation import check_scalar, readonly

from ._dem_run import disk_radii, run_protocol
from .contacts import ContactNetwork
from .errors import DEMUnavailableError, InvalidOptionError, PackingGenerationError
from .generate import DIAMETER_RATIO
from .packing import Packing

__all__ = ["DEMSettings", "DEMPacking", "DEMResiduals", "dem_packing", "load_lammps",
           "frictional_rattlers", "dem_residuals", "own_force_space", "own_stress_space",
           "own_stress_range", "PROTOCOL_VERSION",
           "MOBILISED_DEM_EPS"]

#: Bumped whenever the protocol changes what a seed produces (part of the cache key).
PROTOCOL_VERSION = 1
#: A DEM contact is fully mobilised when ``|f_t| >= (1 - MOBILISED_DEM_EPS) mu f_n``: LAMMPS
#: rescales a sliding spring to ``|f_t| = mu f_n`` exactly, up to round-off.
MOBILISED_DEM_EPS = 1e-6
_INSTALL = 'pip install -e ".[dem]"'


@dataclass(frozen=True)
class DEMSettings:
    """Parameters of the DEM protocol (module docstring); the defaults are the package's.

    Attributes
    ----------
    kt_ratio : float
        ``k_t / k_n`` of the tangential spring.
    eta_n : float
        Normal damping ``eta_n m_eff v_n`` (per effective mass, ``damping mass_velocity``).
    x_gamma_t : float
        Tangential damping as a fraction of the normal damping.
    drag : float
        Global drag ``-drag v`` and ``-drag omega`` (force per velocity, torque per angular velocity).
    dt_fraction : float
        Time step as a fraction of the small-small collision time ``pi sqrt(m_eff / k_n)``.
    phi_start : float
        Packing fraction of the random start.
    rate : float
        Compression rate ``-d ln L / dt`` (per unit time).
    chunk : int
        Steps between two checks of the quench.
    compress_chunk : int
        Steps per affine compression step (between two pressure checks).
    ftol : float
        Quench tolerance relative to the mean normal force (forces) and to it times the small
        radius (torques).
    pressure_tol : float
        The quenched pressure is accepted within a factor ``pressure_tol`` of the target.
    max_quench_steps : int
        Steps a quench may take before the packing is refused.
    max_adjust : int
        Box rescalings after the first quench before the packing is refused.
    """

    kt_ratio: float = 0.5
    eta_n: float = 0.5
    x_gamma_t: float = 0.5
    drag: float = 0.02
    dt_fraction: float = 1.0 / 40.0
    phi_start: float = 0.6
    rate: float = 2e-5
    chunk: int = 1000
    compress_chunk: int = 100
    ftol: float = 1e-9
    pressure_tol: float = 1.5
    max_quench_steps: int = 2_000_000
    max_adjust: int = 20

    def __post_init__(self):
        positive = ("kt_ratio", "drag", "dt_fraction", "phi_start", "rate", "ftol")
        for name in positive + ("eta_n", "x_gamma_t"):
            v = getattr(self, name)
            lo_open = name in positive
            check_scalar(f"DEMSettings.{name}", v, lo=0.0, lo_open=lo_open, error=InvalidOptionError,
                         message=f"DEMSettings.{name} must be a finite number {'>' if lo_open else '>='} 0, "
                                 "got {value!r}")
        for name in ("chunk", "compress_chunk", "max_quench_steps", "max_adjust"):
            check_scalar(f"DEMSettings.{name}", getattr(self, name), kind="int", lo=1, error=InvalidOptionError,
                         message=f"DEMSettings.{name} must be an integer >= 1, got {{value!r}}")
        if not self.phi_start < 0.8:
            raise InvalidOptionError(f"DEMSettings.phi_start must be below 0.8 (an unjammed start), "
                                     f"got {self.phi_start!r}")
        if not self.pressure_tol > 1.0:
            raise InvalidOptionError(f"DEMSettings.pressure_tol must be > 1, got {self.pressure_tol!r}")

    def key(self) -> dict:
        """The settings as a plain dict (cache key, ``meta``)."""
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class DEMResiduals:
    """How well a DEM force network satisfies its own frictional force space.

    Attributes
    ----------
    force, torque : float
        Largest net force (torque) on a non-rattler from the network's own contact forces,
        relative to the mean normal force (times the small radius for torques).
    force_bound, torque_bound : float
        What the protocol guarantees for them: the quench tolerance reached, plus the largest
        load a grain lost with its rattler contacts, plus the round-off of a grain's sum
        (``16 eps z_max max |F_c|``), relative as above.
    coulomb : float
        ``max(|f_t| - mu f_n) / <f_n>`` (<= 0 when Coulomb holds).
    coulomb_bound : float
        The largest contact damping force the final velocities allow (LAMMPS caps the spring
        and damping force at ``mu`` times the normal force with its damping) plus round-off.
    stress : float
        Largest ``|sigma - sigma_DEM|`` of the Love-Weber stress ``(1/A) sum_c F_c r_c`` of all
        DEM contacts against LAMMPS's own virial stress, relative to the pressure.
    stress_bound : float
        Its tolerance: ``N_c`` contact damping forces (as ``lammps_bound``) times the longest
        branch 1.4, over ``A p``.
    lammps_force, lammps_torque : float
        Largest difference between the package's net forces (torques) from the contact list,
        rattlers included, and LAMMPS's per-grain arrays (the drag fixes' forces taken out),
        relative as ``force`` (torques: to ``<f_n>`` times the small radius).
    lammps_bound : float
        Their tolerance: ``z_max`` contact damping forces (the read-back evaluates the damping
        at the velocities of the end of the step, the force loop at the half step) plus round-off.
    """

    force: float
    force_bound: float
    torque: float
    torque_bound: float
    coulomb: float
    coulomb_bound: float
    stress: float
    stress_bound: float
    lammps_force: float
    lammps_torque: float
    lammps_bound: float


@dataclass(frozen=True, eq=False)
class DEMPacking:
    """A quenched frictional packing with its DEM forces.

    Attributes
    ----------
    packing : Packing
        Positions, radii, box; ``meta`` holds ``generator``, ``mu``, ``pressure`` (LAMMPS's
        virial pressure, units of ``k_n``), ``pressure_target``, ``phi``, ``z``,
        ``n_rattlers``, ``n_contacts``, ``n_mobilised`` (at :data:`MOBILISED_DEM_EPS`), ``max_force_ratio``,
        ``max_torque_ratio`` (the quench criterion reached), ``max_speed``, ``max_spin``,
        ``steps``, ``seconds``, ``seed``, ``settings``, ``lammps_version``.
    network : ContactNetwork
        The overlapping pairs between non-rattlers, ``md_forces`` = ``f_n`` and
        ``md_tangential`` = ``f_t`` (units of ``k_n`` times the small diameter).
    mu : float
    pairs_all : (P, 2) int
        Every overlapping pair, rattlers included (``i < j``, sorted).
    f_n_all, f_t_all : (P,) float
        Their normal and tangential forces.
    force, torque : (N, 2) float, (N,) float
        LAMMPS's net force and torque on every grain at the end, the drag fixes' ``-drag v`` and
        ``-drag omega`` taken out (the contact forces' sum, as LAMMPS computed it).
    stress : (2, 2) float
        LAMMPS's virial stress ``[[p_xx, p_xy], [p_xy, p_yy]]`` (``compute pressure NULL
        virial``, positive in compression, per unit box area; its ``p_xy`` is ``(1/A) sum_c
        r_x F_y``, the package's ``sigma_yx``).
    """

    packing: Packing
    network: ContactNetwork
    mu: float
    pairs_all: np.ndarray
    f_n_all: np.ndarray
    f_t_all: np.ndarray
    force: np.ndarray
    torque: np.ndarray
    stress: np.ndarray

    @property
    def f_n(self) -> np.ndarray:
        """Normal forces of :attr:`network`'s contacts."""
        return self.network.md_forces

    @property
    def f_t(self) -> np.ndarray:
        """Tangential forces of :attr:`network`'s contacts."""
        return self.network.md_tangential

    @property
    def z(self) -> float:
        """Coordination number of the non-rattlers."""
        return self.network.z

    def mobilised(self, eps: float = MOBILISED_DEM_EPS) -> np.ndarray:
        """(n_contacts,) bool: ``|f_t| >= (1 - eps) mu f_n`` (and ``f_n > 0``)."""
        return (self.f_n > 0) & (np.abs(self.f_t) >= (1.0 - eps) * self.mu * self.f_n)

    def isostatic_excess(self, eps: float = MOBILISED_DEM_EPS) -> int:
        """``2 N_c - N_m - (3 N' + 1)``: the dimension the generalised counting gives the face
        of the force space at the DEM's own stress on which its network lies (>= 0 generically)."""
        net = self.network
        return int(2 * net.n_contacts - self.mobilised(eps).sum() - 3 * net.n_particles - 1)

    def residuals(self) -> DEMResiduals:
        """Force and torque balance, Coulomb and stress of the DEM network (:class:`DEMResiduals`)."""
        return dem_residuals(self)

    def own_force_space(self):
        """The frictional force space at the DEM's own stress, and the DEM network's point in it.

        Returns
        -------
        F : polytope.Polytope
            :func:`yielding.friction.frictional_direction_space` at the direction ``theta``
            of the DEM's deviator: balanced, Coulomb, pressure ``sigma_xx + sigma_yy = 1`` (the
            package's normalisation by ``V = sum |r_c|``), no deviator across ``theta``.
        objective : (n,) float
            ``t = q / p`` along ``theta``.
        x : (n,) float
            The DEM network, scaled to the pressure of F, in F's coordinates.
        t : float
            Its ``t``: ``objective @ x``.
        """
        return own_force_space(self)

    def own_stress_space(self):
        """The frictional force space at the DEM's whole stress tensor, and the DEM network in it.

        Returns
        -------
        space : yielding.FrictionalForceSpace
            :meth:`own_force_space`'s F with ``t = q / p`` fixed at the DEM's own value as well:
            every balanced Coulomb network of the contacts carrying the DEM's stress tensor
            (``sigma_xx != sigma_yy`` and ``sigma_xy != 0`` in general) up to its scale, the
            pressure normalised as in F. ``space.tau`` holds that ``t``. Generic dimension
            ``2 N_c - 3 N' - 1``: the three stress rows replace the frictionless shear space's
            two and the symmetric shear, and two of the balance rows are dependent.
        x : (2 N_c,) float
            The DEM network in its coordinates (:meth:`own_force_space`).
        """
        return own_stress_space(self)

    def own_stress_range(self):
        """``(t_dem, t_min, t_max)``: the DEM's own ``t = q / p`` and the least and largest ``t``
        of :meth:`own_force_space` (two LPs): the yield stress ratio of the frictional network
        along the principal direction of its own stress, at its own pressure.

        Raises
        ------
        yielding.errors.LPError
            An LP did not end optimal (a solver failure is not reported as a range).
        """
        return own_stress_range(self)

    def save(self, path) -> None:
        """Write to ``path`` (``.npz``); :meth:`load` reads it back."""
        net = self.network
        np.savez_compressed(
            path, positions=self.packing.positions, radii=self.packing.radii, box=self.packing.box,
            meta=json.dumps(dict(self.packing.meta)), mu=self.mu, pairs=net.pairs,
            f_n=net.md_forces, f_t=net.md_tangential, rattlers=net.rattlers, pairs_all=self.pairs_all,
            f_n_all=self.f_n_all, f_t_all=self.f_t_all, force=self.force, torque=self.torque,
            stress=self.stress)

    @classmethod
    def load(cls, path) -> "DEMPacking":
        """Read a file written by :meth:`save`."""
        with np.load(path, allow_pickle=False) as d:
            pk = Packing(d["positions"], d["radii"], d["box"], json.loads(str(d["meta"])))
            net = _network(pk, d["pairs"], d["rattlers"], d["f_n"], d["f_t"])
            return cls(packing=pk, network=net, mu=float(d["mu"]), pairs_all=readonly(d["pairs_all"]),
                       f_n_all=readonly(d["f_n_all"]), f_t_all=readonly(d["f_t_all"]),
                       force=readonly(d["force"]), torque=readonly(d["torque"]),
                       stress=readonly(d["stress"]))

    def __repr__(self) -> str:
        m = self.packing.meta
        return (f"DEMPacking(N={self.packing.n}, mu={self.mu:g}, pressure={m.get('pressure'):.3g}, "
                f"z={self.z:.4g}, n_rattlers={self.network.n_rattlers}, "
                f"n_mobilised={m.get('n_mobilised')})")


def load_lammps():
    """The ``lammps`` class of the LAMMPS Python package, its MPI runtime loaded first.

    The ``mpich`` wheel puts ``libmpi.so.12`` into the environment's ``lib/`` folder, which the
    loader does not search; it is loaded here with ``RTLD_GLOBAL`` so that no environment
    variable is needed.

    Raises
    ------
    DEMUnavailableError
        (an ``ImportError``) LAMMPS or its MPI runtime is not installed, or LAMMPS lacks
        the GRANULAR package; the message says how to install them.
    """
    import ctypes
    import os
    import sys

    lib = os.path.join(sys.prefix, "lib", "libmpi.so.12")
    if os.path.exists(lib):
        ctypes.CDLL(lib, mode=ctypes.RTLD_GLOBAL)
    try:
        from lammps import lammps
    except (ImportError, OSError) as e:
        raise DEMUnavailableError(
            f"frictional DEM packings need LAMMPS and its MPI runtime ({e}); install them with "
            f"{_INSTALL} (the lammps and mpich wheels)") from e
    return lammps


def frictional_rattlers(n: int, pairs) -> np.ndarray:
    """Iterative rattler removal with friction: ``(n,)`` bool, True for grains with fewer than
    two contacts among non-rattlers (module docstring).

    Examples
    --------
    >>> frictional_rattlers(4, [(0, 1), (1, 2), (2, 0), (2, 3)]).tolist()
    [False, False, False, True]
    """
    p = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    rattler = np.zeros(n, dtype=bool)
    while True:
        keep = ~rattler[p[:, 0]] & ~rattler[p[:, 1]]
        count = np.bincount(p[keep].ravel(), minlength=n)
        new = ~rattler & (count < 2)
        if not new.any():
            return rattler
        rattler |= new


def _network(packing: Packing, pairs, rattlers, f_n, f_t) -> ContactNetwork:
    """The network of ``pairs`` (among non-rattlers) with the DEM forces attached."""
    base = ContactNetwork.from_contacts(packing.positions, pairs, radii=packing.radii, box=packing.box,
                                        remove_rattlers=False)
    is_r = np.zeros(packing.n, dtype=bool)
    is_r[np.asarray(rattlers, dtype=np.int64)] = True
    # from_contacts sorts the pairs as (i < j) lexicographically, as the pairs here already are
    if not np.array_equal(base.pairs, np.asarray(pairs)):
        raise PackingGenerationError("DEM contacts must be given sorted with i < j")
    return dataclasses.replace(base, particles=readonly(np.flatnonzero(~is_r)),
                               rattlers=readonly(np.flatnonzero(is_r)),
                               md_forces=readonly(np.array(f_n, dtype=np.float64)),
                               md_tangential=readonly(np.array(f_t, dtype=np.float64)))


def _check_arguments(N, mu, pressure, settings):
    N = check_scalar("N", N, kind="int", lo=16, error=InvalidOptionError,
                     message="N must be an integer >= 16, got N={value!r}")
    mu = check_scalar("mu", mu, lo=0.0, lo_open=True, error=InvalidOptionError,
                      message="mu must be a finite friction coefficient > 0, got mu={value!r}")
    pressure = check_scalar("pressure", pressure, lo=0.0, hi=0.1, lo_open=True, error=InvalidOptionError,
                            message="pressure must be in (0, 0.1] (units of k_n), got pressure={value!r}")
    if settings is None:
        settings = DEMSettings()
    if not isinstance(settings, DEMSettings):
        raise InvalidOptionError(f"settings must be a DEMSettings, got {type(settings).__name__}")
    return N, mu, pressure, settings


def _cache_file(cache_dir, N, mu, pressure, seed, settings: DEMSettings) -> Path:
    key = json.dumps({"N": N, "mu": mu, "pressure": pressure, "seed": seed, "settings": settings.key(),
                      "protocol": PROTOCOL_VERSION}, sort_keys=True)
    digest = hashlib.sha256(key.encode()).hexdigest()[:16]
    return Path(cache_dir) / f"dem_N{N}_mu{mu:g}_p{pressure:g}_seed{seed}_{digest}.npz"


def dem_packing(N: int, mu: float, *, pressure: float = 1e-4, rng=None, settings: DEMSettings | None = None,
                cache_dir=None) -> DEMPacking:
    """A jammed frictional 50:50 bidisperse disk packing from LAMMPS, with its DEM forces.

    Parameters
    ----------
    N : int
        Number of disks (``>= 16``): ``N // 2`` of radius 0.5, the rest 0.7.
    mu : float
        Coulomb friction coefficient, ``> 0`` and finite.
    pressure : float
        Target pressure in units of ``k_n`` (per unit length in 2D), ``(0, 0.1]``: overlaps are
        of order ``pressure`` times the diameter. Reached within ``settings.pressure_tol``.
    rng : None, int or numpy.random.Generator
        Initial positions (and LAMMPS's own seeds, drawn from it).
    settings : DEMSettings, optional
    cache_dir : path-like, optional
        Read the packing from, or write it to, this directory (keyed by every argument, the
        settings and :data:`PROTOCOL_VERSION`; needs an int seed).

    Returns
    -------
    DEMPacking

    Raises
    ------
    InvalidOptionError
        Bad arguments (the message names the argument and its value).
    DEMUnavailableError
        LAMMPS is not installed (``pip install -e ".[dem]"``).
    PackingGenerationError
        The quench or the pressure search did not converge within the settings' budgets.

    Notes
    -----
    Module docstring: the contact model, the protocol, the rattler rule. With friction a
    packing jams below the frictionless ``z = 4``: ``z`` falls from about 4 at ``mu -> 0`` to
    about 3 at ``mu -> inf`` (Shundyak et al. 2007; Somfai et al. 2007), the generalised
    isostatic count ``2 N_c - N_m >= 3 N' + 1`` with ``N_m`` fully mobilised contacts.

    Examples
    --------
    >>> import pytest; _ = pytest.importorskip("lammps")
    >>> d = dem_packing(64, 0.5, pressure=1e-3, rng=1)
    >>> bool(3.0 < d.z < 4.2), d.packing.meta["mu"]
    (True, 0.5)
    >>> r = d.residuals()
    >>> bool(r.force <= r.force_bound and r.coulomb <= r.coulomb_bound)
    True
    """
    N, mu, pressure, settings = _check_arguments(N, mu, pressure, settings)
    seed = int(rng) if isinstance(rng, (int, np.integer)) and not isinstance(rng, bool) else None
    path = None
    if cache_dir is not None:
        if seed is None:
            raise InvalidOptionError(f"cache_dir needs an int seed as rng, got rng={rng!r}")
        path = _cache_file(cache_dir, N, mu, pressure, seed, settings)
        if path.exists():
            return DEMPacking.load(path)
    t0 = time.perf_counter()
    raw = run_protocol(load_lammps(), N, mu, pressure, settings, np.random.default_rng(rng))
    out = _assemble(raw, N, mu, pressure, settings, seed, time.perf_counter() - t0)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp.npz")
        out.save(tmp)
        tmp.replace(path)
    return out


def _assemble(raw: dict, N, mu, pressure, settings, seed, seconds) -> DEMPacking:
    """The :class:`DEMPacking` of a finished run (``raw``: arrays read back from LAMMPS)."""
    pairs, f_n, f_t = raw["pairs"], raw["f_n"], raw["f_t"]
    rattler = frictional_rattlers(N, pairs)
    keep = ~rattler[pairs[:, 0]] & ~rattler[pairs[:, 1]]
    stress = raw["stress"]
    meta = {"generator": "yielding.dem_packing", "engine": "LAMMPS", "lammps_version": raw["version"],
            "protocol_version": PROTOCOL_VERSION, "mu": mu, "pressure_target": pressure,
            "pressure": 0.5 * float(stress[0, 0] + stress[1, 1]), "diameter_ratio": DIAMETER_RATIO,
            "n_small": N // 2, "max_force_ratio": raw["force_ratio"], "max_torque_ratio": raw["torque_ratio"],
            "quench_tol": raw["quench_tol"],
            "max_speed": raw["max_speed"], "max_spin": raw["max_spin"], "steps": raw["steps"],
            "adjustments": raw["adjustments"], "seconds": seconds, "seed": seed, "settings": settings.key(),
            "k_n": 1.0, "eta_n": settings.eta_n, "x_gamma_t": settings.x_gamma_t}
    pk = Packing(raw["positions"], raw["radii"], raw["box"], meta)
    net = _network(pk, pairs[keep], np.flatnonzero(rattler), f_n[keep], f_t[keep])
    mob = (net.md_forces > 0) & (np.abs(net.md_tangential) >= (1 - MOBILISED_DEM_EPS) * mu * net.md_forces)
    meta.update(phi=pk.phi, z=net.z, n_rattlers=net.n_rattlers, n_contacts=net.n_contacts,
                n_mobilised=int(mob.sum()))
    pk = Packing(pk.positions, pk.radii, pk.box, meta)
    net = dataclasses.replace(net, positions=pk.positions)
    return DEMPacking(packing=pk, network=net, mu=mu, pairs_all=readonly(pairs), f_n_all=readonly(f_n),
                      f_t_all=readonly(f_t), force=readonly(raw["force"]), torque=readonly(raw["torque"]),
                      stress=readonly(stress))


def _mean_positive(f) -> float:
    f = np.asarray(f)
    f = f[f > 0]
    return float(f.mean()) if f.size else math.nan


def _contact_forces(network, f_n, f_t) -> np.ndarray:
    """(n_contacts, 2) force on ``pairs[c, 0]``: ``f_n n + f_t t``."""
    n = np.asarray(network.normal)
    return f_n[:, None] * n + f_t[:, None] * np.column_stack([-n[:, 1], n[:, 0]])


def _balance(network, f_n, f_t) -> tuple[np.ndarray, np.ndarray]:
    """Net force ``(n_balanced, 2)`` and torque ``(n_balanced,)`` by the package's matrices."""
    from .balance import force_balance_matrix
    from .friction import tangential_balance_matrix, torque_balance_matrix

    f = force_balance_matrix(network) @ f_n + tangential_balance_matrix(network) @ f_t
    return f.reshape(-1, 2), torque_balance_matrix(network) @ f_t


def _lost_loads(dem) -> tuple[np.ndarray, np.ndarray]:
    """Per grain: the force and the torque magnitudes its contacts with rattlers carried."""
    net, pairs = dem.network, dem.pairs_all
    r = np.zeros(dem.packing.n, dtype=bool)
    r[net.rattlers] = True
    gone = r[pairs[:, 0]] | r[pairs[:, 1]]
    force, torque = np.zeros(dem.packing.n), np.zeros(dem.packing.n)
    if gone.any():
        p, fn, ft = pairs[gone], dem.f_n_all[gone], dem.f_t_all[gone]
        radii = dem.packing.radii
        for end in (0, 1):
            np.add.at(force, p[:, end], np.hypot(fn, ft))
            np.add.at(torque, p[:, end], radii[p[:, end]] * np.abs(ft))
    return force, torque


def _all_contacts(dem) -> ContactNetwork:
    pk = dem.packing
    return ContactNetwork.from_contacts(pk.positions, dem.pairs_all, radii=pk.radii, box=pk.box,
                                        remove_rattlers=False)


def _damping_bound(dem) -> float:
    """The largest contact damping force the final velocities allow: ``eta_n m_eff (1 +
    x_gamma_t) (1 + mu)`` times the largest relative contact velocity ``2 (v + omega R)``."""
    m = dem.packing.meta
    r_max = float(dem.packing.radii.max())
    m_eff = 0.5 * math.pi * r_max ** 2
    v_rel = 2.0 * (m["max_speed"] + m["max_spin"] * r_max)
    return m["eta_n"] * m_eff * (1.0 + m["x_gamma_t"]) * v_rel * (1.0 + dem.mu)


def _roundoff(dem) -> float:
    """Round-off of a sum of a grain's contact forces: ``16 eps z_max max |F_c|``."""
    z_max = int(np.bincount(dem.pairs_all.ravel(), minlength=dem.packing.n).max(initial=1))
    return 16 * np.finfo(float).eps * z_max * float(np.hypot(dem.f_n_all, dem.f_t_all).max(initial=0.0))


def dem_residuals(dem) -> DEMResiduals:
    """The checks of :meth:`DEMPacking.residuals` (see :class:`DEMResiduals`)."""
    net, mu = dem.network, dem.mu
    f_n, f_t = np.asarray(net.md_forces), np.asarray(net.md_tangential)
    fbar, fbar_all = _mean_positive(f_n), _mean_positive(dem.f_n_all)
    r0 = float(dem.packing.radii.min())
    force, torque = _balance(net, f_n, f_t)
    lost_f, lost_t = _lost_loads(dem)
    kept = np.asarray(net.balanced)
    meta = dem.packing.meta
    full = _all_contacts(dem)
    ff, tt = _balance(full, np.asarray(dem.f_n_all), np.asarray(dem.f_t_all))
    F = _contact_forces(full, np.asarray(dem.f_n_all), np.asarray(dem.f_t_all))
    love = F.T @ np.asarray(full.branch) / dem.packing.volume     # [a, b] = sum F_a r_b / A
    # LAMMPS tallies sum r_x F_y as its xy component: the package's [y, x]
    lv = np.array([[love[0, 0], love[1, 0]], [love[1, 0], love[1, 1]]])
    st = np.asarray(dem.stress)
    p = 0.5 * float(np.trace(st))
    eps, damping = _roundoff(dem), _damping_bound(dem)
    z_max = int(np.bincount(dem.pairs_all.ravel(), minlength=dem.packing.n).max(initial=1))
    return DEMResiduals(
        force=float(np.hypot(force[:, 0], force[:, 1]).max() / fbar),
        force_bound=(meta["max_force_ratio"] * fbar_all + float(lost_f[kept].max(initial=0.0)) + eps) / fbar,
        torque=float(np.abs(torque).max() / (fbar * r0)),
        torque_bound=(meta["max_torque_ratio"] * fbar_all * r0 + float(lost_t[kept].max(initial=0.0))
                      + eps * r0) / (fbar * r0),
        coulomb=float(np.max(np.abs(f_t) - mu * f_n) / fbar),
        coulomb_bound=(damping + eps) / fbar,
        stress=float(np.abs(lv - st).max() / p),
        stress_bound=float(1.4 * full.n_contacts * (damping + eps) / (dem.packing.volume * p)),
        lammps_force=float(np.abs(ff - np.asarray(dem.force)[full.balanced]).max() / fbar),
        lammps_torque=float(np.abs(tt - np.asarray(dem.torque)[full.balanced]).max() / (fbar * r0)),
        lammps_bound=(z_max * damping + eps) / fbar)


def own_force_space(dem):
    """The space and point of :meth:`DEMPacking.own_force_space`."""
    from .friction import frictional_direction_space, frictional_stress_rows

    net = dem.network
    f_n, f_t = np.asarray(net.md_forces), np.asarray(net.md_tangential)
    S_n, S_t = frictional_stress_rows(net)
    s = S_n @ f_n + S_t @ f_t                     # xx, yy, xy, yx (normalised by sum |r_c|)
    scale = 1.0 / (s[0] + s[1])
    dev, xy = 0.5 * (s[0] - s[1]), 0.5 * (s[2] + s[3])
    theta = float(np.mod(0.5 * math.atan2(xy, dev), math.pi))
    F, objective = frictional_direction_space(net, dem.mu, theta)
    fn, ft = scale * f_n, scale * f_t
    x = np.concatenate([0.5 * (fn + ft / dem.mu), 0.5 * (fn - ft / dem.mu)])
    return F, objective, x, float(objective @ x)



def own_stress_space(dem):
    """The space and point of :meth:`DEMPacking.own_stress_space`."""
    import scipy.sparse as sp

    from polytope import Polytope

    from .friction import frictional_space_of

    F, obj, x, t = own_force_space(dem)
    P = Polytope(sp.vstack([F.A, sp.csr_array(obj[None, :])], format="csr"), np.r_[F.b, t])
    return frictional_space_of(P, dem.mu, t, dem.network.n_contacts), x


def own_stress_range(dem) -> tuple[float, float, float]:
    """The range of :meth:`DEMPacking.own_stress_range`."""
    from polytope.errors import LPError
    from polytope.lp import LPStatus, solve_lp

    F, obj, x, t = own_force_space(dem)
    ends = []
    for sign in (+1, -1):
        r = solve_lp(sign * obj, A_eq=F.A, b_eq=F.b, lb=0.0, backend="highs")
        if r.status is not LPStatus.OPTIMAL:
            raise LPError(r.status, f"the {'least' if sign > 0 else 'largest'} t of the DEM network's own "
                          f"force space (N = {dem.packing.n}, mu = {dem.mu:g})", "highs")
        ends.append(sign * float(r.fun))
    return t, ends[0], ends[1]
