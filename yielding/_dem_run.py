"""The LAMMPS side of :func:`yielding.dem.dem_packing`: set up, compress, quench, read back.

The phases are short functions over one LAMMPS instance; the decisions between them (how far to
rescale the box next) are pure functions of the quenched states (:func:`next_log_scale`).
"""

from __future__ import annotations

import math

import numpy as np

from .errors import PackingGenerationError
from .generate import DIAMETER_RATIO, SMALL_RADIUS

__all__ = ["run_protocol", "next_log_scale", "quench_converged"]

#: A quenched pressure below this fraction of the target is an unjammed state.
UNJAMMED = 1e-3
#: Initial guess of d p / d(-ln L) near jamming, units of k_n (Hookean disks: p ~ k_n strain).
STIFFNESS_GUESS = 1.0


def next_log_scale(history, target: float, tol: float):
    """Next ``d ln L`` of the box from the quenched states, or None when the last is accepted.

    Parameters
    ----------
    history : list of (ln L, p)
        Quenched states in the order reached; ``p < UNJAMMED target`` is unjammed.
    target, tol : float
        Accepted: ``target / tol <= p <= target tol``.

    Examples
    --------
    >>> next_log_scale([(0.0, 1.0e-4)], 1.0e-4, 1.5) is None
    True
    >>> next_log_scale([(0.0, 4.0e-4)], 1.0e-4, 1.5) > 0    # too dense: expand
    True
    >>> round(next_log_scale([(0.0, 4.0e-4), (1e-3, 0.0)], 1.0e-4, 1.5), 6)   # bracketed: bisect
    -0.0005
    """
    x, p = history[-1]
    if target / tol <= p <= target * tol:
        return None
    above = [(a, q) for a, q in history if q > target]
    below = [(a, q) for a, q in history if q < target]
    # the tightest bracket: the least dense state above the target, the densest below it
    lo = max(above, key=lambda h: h[0], default=None)
    hi = min(below, key=lambda h: h[0], default=None)
    if lo is not None and hi is not None:
        if hi[1] >= UNJAMMED * target:
            # both jammed: secant in ln L (p linear in the strain near jamming), kept inside
            t = (lo[1] - target) / (lo[1] - hi[1])
            t = min(max(t, 0.1), 0.9)
        else:
            t = 0.5
        return lo[0] + t * (hi[0] - lo[0]) - x
    if lo is not None:
        return (p - target) / STIFFNESS_GUESS     # only denser states known: expand by the guessed stiffness
    return -math.inf                              # nothing denser known: compress on


def quench_tolerance(ftol: float, box: float, mean_force: float) -> float:
    """The quench tolerance relative to the mean normal force: ``ftol``, or the round-off floor
    ``16 eps_mach L k_n / <f_n>`` (a one-ulp change of a position in a box of side L changes a
    Hookean force by ``k_n ulp(L)``) where that is larger."""
    if not mean_force > 0:
        return math.inf
    return max(ftol, 16.0 * np.finfo(float).eps * box / mean_force)


def quench_converged(force_ratio: float, torque_ratio: float, tol: float) -> bool:
    """Whether the largest net force and torque (relative) are below the quench tolerance."""
    return force_ratio <= tol and torque_ratio <= tol


def _commands(lmp, text: str) -> None:
    for line in text.strip().splitlines():
        lmp.command(line.strip())


def _setup(lmp, x, radii, L, mu, settings) -> float:
    """Box, disks, contact model, integrators; returns the time step."""
    kt = settings.kt_ratio
    _commands(lmp, f"""
        units lj
        dimension 2
        atom_style sphere
        atom_modify map array sort 0 0
        boundary p p p
        comm_modify vel yes
        newton off
        region box block 0 {float(L)!r} 0 {float(L)!r} -0.5 0.5
        create_box 1 box
        neighbor {float(0.6 * radii.min())!r} bin
        neigh_modify delay 0 every 1 check yes
        pair_style granular
        pair_coeff * * hooke 1.0 {settings.eta_n!r} tangential linear_history {kt!r} {settings.x_gamma_t!r} {mu!r} damping mass_velocity
    """)
    for k in range(x.shape[0]):
        lmp.command(f"create_atoms 1 single {float(x[k, 0])!r} {float(x[k, 1])!r} 0.0")
        lmp.command(f"set atom {k + 1} diameter {float(2.0 * radii[k])!r}")
    m_eff = 0.5 * math.pi * float(radii.min()) ** 2
    dt = settings.dt_fraction * math.pi * math.sqrt(m_eff)
    _commands(lmp, f"""
        set type 1 density/disc 1.0
        fix integrate all nve/sphere disc
        fix plane all enforce2d
        fix drag all viscous {settings.drag!r}
        fix spin all viscous/sphere {settings.drag!r}
        timestep {dt!r}
        compute p all pressure NULL virial
        compute pl all pair/local dist fx fy p1 p2
        compute pp all property/local patom1 patom2
        thermo_style custom step c_p
        thermo 0
    """)
    return dt


def _pressure(lmp) -> float:
    return float(lmp.extract_compute("p", 0, 0))


def _compress_until(lmp, target: float, settings, dt: float, budget: int) -> int:
    """Affine compression steps at the settings' rate until the pressure passes the target."""
    scale = math.exp(-settings.rate * settings.compress_chunk * dt)
    steps = 0
    while _pressure(lmp) <= target:
        if steps >= budget:
            raise PackingGenerationError(
                f"the compression did not reach the pressure {target:g} in {budget} steps")
        lmp.command(f"change_box all x scale {scale!r} y scale {scale!r} remap")
        lmp.command(f"run {settings.compress_chunk} post no")      # with setup: ghosts follow the new box
        steps += settings.compress_chunk
    return steps


def _rescale(lmp, dlnL: float) -> None:
    s = math.exp(dlnL)
    lmp.command(f"change_box all x scale {s!r} y scale {s!r} remap")
    lmp.command("run 0 post no")


def _quench(lmp, N, target, settings) -> tuple[int, dict]:
    """Run until the quench criterion holds or the packing unjams; returns (steps, state)."""
    steps = 0
    while True:
        st = read_state(lmp, N, settings.drag)
        tol = quench_tolerance(settings.ftol, float(st["box"].max()), st["mean_force"])
        if st["pressure"] < UNJAMMED * target or quench_converged(st["force_ratio"], st["torque_ratio"], tol):
            return steps, {**st, "quench_tol": tol}
        if steps >= settings.max_quench_steps:
            raise PackingGenerationError(
                f"the quench did not converge in {steps} steps: max net force / mean normal force = "
                f"{st['force_ratio']:.3g}, max torque ratio = {st['torque_ratio']:.3g} "
                f"(ftol = {settings.ftol:g})")
        lmp.command(f"run {settings.chunk} pre no post no")
        steps += settings.chunk


def _contacts(lmp, N, x, radii, box):
    """Overlapping pairs ``i < j`` (sorted) with the normal and tangential force on ``i``."""
    from lammps import LMP_STYLE_LOCAL, LMP_TYPE_ARRAY

    pl = np.array(lmp.numpy.extract_compute("pl", LMP_STYLE_LOCAL, LMP_TYPE_ARRAY), dtype=np.float64)
    pp = np.array(lmp.numpy.extract_compute("pp", LMP_STYLE_LOCAL, LMP_TYPE_ARRAY)).reshape(-1, 2)
    pl = pl.reshape(-1, 5)
    a, b = pp[:, 0].astype(np.int64) - 1, pp[:, 1].astype(np.int64) - 1
    # fx, fy: the normal part of the force on patom1; p1, p2: its tangential part
    F = pl[:, 1:3] + pl[:, 3:5]
    flip = a > b
    i, j = np.where(flip, b, a), np.where(flip, a, b)
    F = np.where(flip[:, None], -F, F)
    d = x[i] - x[j]
    d -= box * np.round(d / box)
    dist = np.hypot(d[:, 0], d[:, 1])
    touch = dist < radii[i] + radii[j]
    i, j, F, d, dist = i[touch], j[touch], F[touch], d[touch], dist[touch]
    key = i * N + j
    key, first = np.unique(key, return_index=True)     # newton off lists a pair across the box twice
    i, j, F, d, dist = i[first], j[first], F[first], d[first], dist[first]
    n = d / dist[:, None]
    f_n = F[:, 0] * n[:, 0] + F[:, 1] * n[:, 1]
    f_t = -F[:, 0] * n[:, 1] + F[:, 1] * n[:, 0]
    return np.column_stack([i, j]), f_n, f_t


def contact_balance(pairs, f_n, f_t, x, radii, box):
    """Net force ``(N, 2)`` and torque ``(N,)`` on every grain from its contacts' forces (the
    contact point at the middle of the overlap, as :func:`yielding.friction.contact_levers`)."""
    i, j = pairs[:, 0], pairs[:, 1]
    d = x[i] - x[j]
    d -= box * np.round(d / box)
    dist = np.hypot(d[:, 0], d[:, 1])
    n = d / dist[:, None]
    F = f_n[:, None] * n + f_t[:, None] * np.column_stack([-n[:, 1], n[:, 0]])
    net = np.zeros((x.shape[0], 2))
    np.add.at(net, i, F)
    np.add.at(net, j, -F)
    tq = np.zeros(x.shape[0])
    np.add.at(tq, i, -0.5 * (dist + radii[i] - radii[j]) * f_t)
    np.add.at(tq, j, -0.5 * (dist + radii[j] - radii[i]) * f_t)
    return net, tq


def read_state(lmp, N, drag: float) -> dict:
    """Positions, radii, box, contacts and forces, their net forces and torques, LAMMPS's own
    (its contact forces: the drag fixes' forces ``-drag v``, ``-drag omega`` taken out) and stress."""
    ids = np.array(lmp.numpy.extract_atom("id")[:N], dtype=np.int64)
    order = np.argsort(ids)
    x = np.array(lmp.numpy.extract_atom("x")[:N, :2])[order]
    radii = np.array(lmp.numpy.extract_atom("radius")[:N])[order]
    force = np.array(lmp.numpy.extract_atom("f")[:N, :2])[order]
    torque = np.array(lmp.numpy.extract_atom("torque")[:N, 2])[order]
    v = np.array(lmp.numpy.extract_atom("v")[:N, :2])[order]
    omega = np.array(lmp.numpy.extract_atom("omega")[:N, 2])[order]
    lo, hi = lmp.extract_box()[:2]
    box = np.array([hi[0] - lo[0], hi[1] - lo[1]])
    x = x - np.array(lo[:2])
    pairs, f_n, f_t = _contacts(lmp, N, x, radii, box)
    net_f, net_t = contact_balance(pairs, f_n, f_t, x, radii, box)
    p = np.array(lmp.numpy.extract_compute("p", 0, 1), dtype=np.float64)   # xx yy zz xy xz yz
    fbar = float(f_n[f_n > 0].mean()) if np.any(f_n > 0) else 0.0
    scale = fbar if fbar > 0 else math.inf
    return {"positions": x, "radii": radii, "box": box, "pairs": pairs, "f_n": f_n, "f_t": f_t,
            "force": force + drag * v, "torque": torque + drag * omega, "stress": np.array([[p[0], p[3]], [p[3], p[1]]]),
            "pressure": 0.5 * float(p[0] + p[1]), "mean_force": fbar,
            "force_ratio": float(np.hypot(net_f[:, 0], net_f[:, 1]).max() / scale),
            "torque_ratio": float(np.abs(net_t).max() / (scale * radii.min())),
            "max_speed": float(np.hypot(v[:, 0], v[:, 1]).max()), "max_spin": float(np.abs(omega).max())}


def disk_radii(N: int) -> np.ndarray:
    """Radii of the 50:50 bidisperse packing: ``N // 2`` small (0.5), the rest 1.4 times larger."""
    r = np.full(N, SMALL_RADIUS * DIAMETER_RATIO)
    r[: N // 2] = SMALL_RADIUS
    return r


def run_protocol(lammps_cls, N: int, mu: float, target: float, settings, rng) -> dict:
    """Compress and quench ``N`` disks to the target pressure; the final state read back.

    Returns the dict of :func:`read_state` with ``steps``, ``adjustments`` and ``version``.
    """
    radii = disk_radii(N)
    L = math.sqrt(math.pi * float(np.sum(radii ** 2)) / settings.phi_start)
    x = rng.uniform(0.0, L, size=(N, 2))
    lmp = lammps_cls(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
    try:
        dt = _setup(lmp, x, radii, L, mu, settings)
        lmp.command(f"run {2 * settings.chunk} post no")     # relax the random overlaps
        steps, history, rescales = 2 * settings.chunk, [], 0
        budget = int(math.log(2.0) / (settings.rate * dt)) + settings.chunk
        while rescales <= settings.max_adjust:
            done, st = _quench(lmp, N, target, settings)
            steps += done
            history.append((math.log(float(st["box"][0])), st["pressure"]))
            dlnL = next_log_scale(history, target, settings.pressure_tol)
            if dlnL is None:
                return {**st, "steps": steps, "adjustments": rescales, "version": int(lmp.version())}
            if dlnL == -math.inf:          # unjammed, nothing denser known: compress on
                steps += _compress_until(lmp, target, settings, dt, budget)
            else:
                _rescale(lmp, dlnL)
                rescales += 1
        raise PackingGenerationError(
            f"the pressure search did not reach {target:g} within a factor {settings.pressure_tol:g} in "
            f"{settings.max_adjust} rescalings (quenched pressures: "
            f"{[f'{q:.3g}' for _, q in history]})")
    finally:
        lmp.close()
