"""FIRE energy minimisation kernels for repulsive pair potentials (private, numba).

The state is split as ``x = x_ref + u``: ``x_ref`` are the positions at the last
neighbour-list build and ``u`` the displacements since. A pair's separation is
``d_ref + u_i - u_j`` with ``d_ref`` the minimum-image ``x_ref,i - x_ref,j``
fixed at the build. This keeps the separations at the precision of ``u``
(not of ``x ~ L``), which is what lets the force balance reach 1e-12 of the
typical force for barely compressed packings (overlaps ~1e-4 of a diameter).

FIRE: Bitzek, Koskinen, Gaehler, Moseler, Gumbsch, PRL 97, 170201 (2006),
doi:10.1103/PhysRevLett.97.170201, with the FIRE 2.0 modifications of
Guenole et al., Comput. Mater. Sci. 175, 109584 (2020),
doi:10.1016/j.commatsci.2020.109584 (mixing after the velocity update, half
step back on P <= 0, dt_min). Unit masses.
"""

from __future__ import annotations

import numpy as np
from numba import njit

# return codes of fire_block
CONVERGED = 0
REBUILD = 1
MAX_STEPS = 2
UNJAMMED = 3

N_DELAY = 5
F_INC = 1.1
F_DEC = 0.5
ALPHA0 = 0.1
F_ALPHA = 0.99
EPS_MACH = 2.220446049250313e-16
#: FIRE stagnates at max|F| of a few eps_mach <k r> near jamming (the force
#: noise of one-ulp changes of the separations); 4 leaves room for the max
#: over N disks of that noise.
ROUNDOFF_FACTOR = 4.0


@njit(cache=True)
def pair_terms(r, sig, pot, eps):
    """Force magnitude -V'(r), energy V(r) and stiffness bound max(|V''|, |V'/r|)."""
    if pot == 0:
        s2 = sig * sig / (r * r)
        s6 = s2 * s2 * s2
        f = 24.0 * eps * (2.0 * s6 * s6 - s6) / r
        e = 4.0 * eps * (s6 * s6 - s6) + eps
        k = 4.0 * eps * (156.0 * s6 * s6 - 42.0 * s6) / (r * r)
    else:
        f = eps / sig * (1.0 - r / sig)
        e = 0.5 * eps * (1.0 - r / sig) ** 2
        k = eps / (sig * sig)
    kr = f / r
    if kr > k:
        k = kr
    return f, e, k


@njit(cache=True)
def compute_forces(u, pi, pj, dref, sig, rc2, pot, eps, F):
    """Net forces F (N, 2) in place.

    Returns (energy, sum of contact forces, n contacts, sum of k * r), with k
    the stiffness bound of each contact (for the round-off floor).
    """
    F[:, :] = 0.0
    energy = 0.0
    fsum = 0.0
    krsum = 0.0
    nc = 0
    for p in range(pi.shape[0]):
        i = pi[p]
        j = pj[p]
        dx = dref[p, 0] + (u[i, 0] - u[j, 0])
        dy = dref[p, 1] + (u[i, 1] - u[j, 1])
        r2 = dx * dx + dy * dy
        if r2 < rc2[p]:
            r = np.sqrt(r2)
            f, e, k = pair_terms(r, sig[p], pot, eps)
            fx = f * dx / r
            fy = f * dy / r
            F[i, 0] += fx
            F[i, 1] += fy
            F[j, 0] -= fx
            F[j, 1] -= fy
            energy += e
            fsum += f
            krsum += k * r
            nc += 1
    return energy, fsum, nc, krsum


@njit(cache=True)
def stiffness_bound(u, pi, pj, dref, sig, rc2, pot, eps, n):
    """Gershgorin-type bound on the largest Hessian eigenvalue (unit masses)."""
    row = np.zeros(n)
    for p in range(pi.shape[0]):
        i = pi[p]
        j = pj[p]
        dx = dref[p, 0] + (u[i, 0] - u[j, 0])
        dy = dref[p, 1] + (u[i, 1] - u[j, 1])
        r2 = dx * dx + dy * dy
        if r2 < rc2[p]:
            f, e, k = pair_terms(np.sqrt(r2), sig[p], pot, eps)
            row[i] += k
            row[j] += k
    return 2.0 * row.max()


@njit(cache=True)
def max_norm(F):
    m = 0.0
    for i in range(F.shape[0]):
        a = F[i, 0] * F[i, 0] + F[i, 1] * F[i, 1]
        if a > m:
            m = a
    return np.sqrt(m)


@njit(cache=True)
def fire_block(u, v, pi, pj, dref, sig, rc2, pot, eps, state, dt_max,
               max_steps, half_skin, ftol_rel, max_move, force_floor):
    """Run FIRE from (u, v) until converged, rebuild needed, or max_steps.

    ``state`` (3,) float holds (dt, alpha, n_positive) and is updated in
    place, like u and v, so that a block can be resumed after a rebuild.

    Converged means ``max|F| < ftol_rel * <f>``, or ``max|F|`` below the
    round-off floor ``ROUNDOFF_FACTOR * eps_mach * <k r>`` (the force change
    of a one-ulp change of the separations, which no float64 minimiser can
    go below; it matters only within ~1e-4 of jamming).

    Returns (code, steps, energy, mean contact force, max |F|, n contacts,
    round-off floor).
    """
    n = u.shape[0]
    F = np.empty_like(u)
    dt = state[0]
    alpha = state[1]
    npos = int(state[2])
    dt_min = 0.02 * dt_max
    half_skin2 = half_skin * half_skin
    max_move2 = max_move * max_move
    energy, fsum, nc, krsum = compute_forces(u, pi, pj, dref, sig, rc2, pot, eps, F)
    code = MAX_STEPS
    steps = 0
    fmax = max_norm(F)
    fmean = fsum / nc if nc > 0 else 0.0
    floor = ROUNDOFF_FACTOR * EPS_MACH * krsum / nc if nc > 0 else 0.0
    while steps < max_steps:
        if nc == 0 or fmean < force_floor:
            code = UNJAMMED
            break
        if fmax < ftol_rel * fmean or fmax < floor:
            code = CONVERGED
            break
        P = 0.0
        for i in range(n):
            P += F[i, 0] * v[i, 0] + F[i, 1] * v[i, 1]
        if P > 0.0:
            npos += 1
            if npos > N_DELAY:
                dt = min(dt * F_INC, dt_max)
                alpha *= F_ALPHA
        else:
            npos = 0
            dt = max(dt * F_DEC, dt_min)
            alpha = ALPHA0
            # FIRE 2.0: step half back, so the uphill move is undone
            for i in range(n):
                u[i, 0] -= 0.5 * dt * v[i, 0]
                u[i, 1] -= 0.5 * dt * v[i, 1]
                v[i, 0] = 0.0
                v[i, 1] = 0.0
        # semi-implicit Euler, then FIRE mixing v <- (1-a) v + a |v| F/|F|
        vn2 = 0.0
        fn2 = 0.0
        for i in range(n):
            v[i, 0] += dt * F[i, 0]
            v[i, 1] += dt * F[i, 1]
            vn2 += v[i, 0] * v[i, 0] + v[i, 1] * v[i, 1]
            fn2 += F[i, 0] * F[i, 0] + F[i, 1] * F[i, 1]
        scale = alpha * np.sqrt(vn2 / fn2) if fn2 > 0.0 else 0.0
        umax2 = 0.0
        for i in range(n):
            v[i, 0] = (1.0 - alpha) * v[i, 0] + scale * F[i, 0]
            v[i, 1] = (1.0 - alpha) * v[i, 1] + scale * F[i, 1]
            mx = dt * v[i, 0]
            my = dt * v[i, 1]
            m2 = mx * mx + my * my
            if m2 > max_move2:
                # cap single moves: protects against huge forces at big overlaps
                c = max_move / np.sqrt(m2)
                mx *= c
                my *= c
            u[i, 0] += mx
            u[i, 1] += my
            a2 = u[i, 0] * u[i, 0] + u[i, 1] * u[i, 1]
            if a2 > umax2:
                umax2 = a2
        steps += 1
        energy, fsum, nc, krsum = compute_forces(u, pi, pj, dref, sig, rc2, pot, eps, F)
        fmax = max_norm(F)
        fmean = fsum / nc if nc > 0 else 0.0
        floor = ROUNDOFF_FACTOR * EPS_MACH * krsum / nc if nc > 0 else 0.0
        if umax2 > half_skin2:
            code = REBUILD
            break
    state[0] = dt
    state[1] = alpha
    state[2] = npos
    return code, steps, energy, fmean, fmax, nc, floor
