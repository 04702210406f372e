"""Stiff cases built from a packing or a contact network (network surgery).

Used by ``tests/test_stability.py`` and, at full size, by the benchmark
``python -m benchmarks.stability``.
"""

from __future__ import annotations

import dataclasses

import numpy as np

import yielding
from polytope.validation import readonly as _ro


def sub_network(net, keep):
    """The network restricted to the contacts ``keep`` (bool (n_contacts,) or indices).

    Particles touching no kept contact become rattlers. The result is a
    :class:`yielding.ContactNetwork` (fields sliced, not recomputed from a
    packing).
    """
    keep = np.asarray(keep)
    if keep.dtype == bool:
        keep = np.flatnonzero(keep)
    pairs = net.pairs[keep]
    parts = np.unique(pairs)
    ratt = np.setdiff1d(np.arange(net.n_total), parts)
    return dataclasses.replace(
        net, particles=_ro(parts), rattlers=_ro(ratt), pairs=_ro(pairs),
        branch=_ro(net.branch[keep]), length=_ro(net.length[keep]), normal=_ro(net.normal[keep]),
        phi=_ro(net.phi[keep]), md_forces=None if net.md_forces is None else _ro(net.md_forces[keep]))


def edited_network(net, c, *, normal=None, length=None):
    """A copy of ``net`` with the normal and/or length of contact ``c`` replaced.

    The branch vector becomes ``normal * length`` and the contact angle
    ``phi`` in ``[0, pi)`` is recomputed from the normal.
    """
    nrm = np.array(net.normal)
    ln = np.array(net.length)
    if normal is not None:
        nrm[c] = np.asarray(normal, float) / np.hypot(*normal)
    if length is not None:
        ln[c] = float(length)
    br = nrm * ln[:, None]
    ph = np.mod(np.arctan2(nrm[:, 1], nrm[:, 0]), np.pi)
    ph[ph >= np.pi] = 0.0
    return dataclasses.replace(net, normal=_ro(nrm), length=_ro(ln), branch=_ro(br), phi=_ro(ph))


def isostatic_networks(net, tau=0.0, *, rng=0):
    """Two networks at the isostatic count built from ``net`` (F_tau non-empty).

    A vertex ``v`` of F_tau (maximiser of a random linear functional) has
    ``rank = 2 n_active + 1`` non-zero forces (``2 n_active - 2`` independent
    balance rows + 3 stress rows). Keeping only those contacts gives a network
    with ``n_contacts = 2 n_particles + 1`` on which F_tau = {v}: a single point.
    Removing one more force-carrying contact gives ``n_contacts = 2 n_particles``
    (F is then at most a point, generically with tau != 0): F_tau must be empty.

    Returns
    -------
    (iso_point_net, iso_empty_net, v_restricted)
        The two networks and the vertex restricted to the first one's contacts.
    """
    from yielding.interval_lp import polish_vertex

    rng = np.random.default_rng(rng)
    F0 = yielding.force_space(net, tau)
    r = F0.maximize(rng.standard_normal(F0.n)).strict()
    # re-solve the equalities on the support: the raw vertex satisfies them
    # only to the LP's primal feasibility tolerance
    v = np.array(polish_vertex(F0, np.array(r.x)))
    keep = v > 1e-9 * v.max()
    iso = sub_network(net, keep)
    # the contact to drop: the one carrying the smallest force (the least
    # perturbation of the vertex)
    idx = np.flatnonzero(keep)
    drop = idx[np.argmin(v[idx])]
    keep2 = keep.copy()
    keep2[drop] = False
    # the stress normalisation V = sum_c |r_c| runs over the network's own
    # contacts, so on the sub-network the same forces are rescaled by V_sub / V
    v_sub = v[keep] * (net.length[keep].sum() / net.length.sum())
    return iso, sub_network(net, keep2), v_sub


def rattler_packing(pk, target=0.30, *, rho=0.005, rng=0, max_tries=2_000_000):
    """``pk`` plus tiny disks (radius ``rho``) in its voids, until ``target`` of
    all disks are rattlers.

    A tiny disk is placed only where it is out of the potential's range of
    every disk (``|p - x_i| > lambda (R_i + rho) (1 + 1e-6)``) and of every
    tiny disk placed before, so it has no contact: the contact network of the
    original disks is unchanged, and the force-space results must be identical
    to the original packing's (the rattler bookkeeping is what is tested).

    Returns
    -------
    (yielding.Packing, yielding.ContactNetwork)
    """
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(rng)
    net0 = yielding.contact_network(pk)
    lam = net0.range_factor
    need = int(np.ceil((target * pk.n - net0.n_rattlers) / (1 - target)))
    tree = cKDTree(pk.positions, boxsize=pk.box)
    reach = lam * (pk.radii.max() + rho) * (1 + 1e-6)
    sep = 2 * lam * rho * (1 + 1e-3)
    placed = []
    tried = 0
    while len(placed) < need and tried < max_tries:
        p = rng.uniform(0, 1, size=(20000, 2)) * pk.box
        tried += p.shape[0]
        for q, nb in zip(p, tree.query_ball_point(p, reach)):
            if nb:
                d = pk.positions[nb] - q
                d -= pk.box * np.round(d / pk.box)
                if np.any(np.hypot(d[:, 0], d[:, 1]) <= lam * (pk.radii[nb] + rho) * (1 + 1e-6)):
                    continue
            if placed:
                d = np.array(placed) - q
                d -= pk.box * np.round(d / pk.box)
                if np.any(np.hypot(d[:, 0], d[:, 1]) <= sep):
                    continue
            placed.append(q)
            if len(placed) >= need:
                break
    if len(placed) < need:
        raise RuntimeError(f"only {len(placed)} of {need} void positions found")
    pos = np.vstack([pk.positions, np.array(placed)])
    radii = np.concatenate([pk.radii, np.full(len(placed), rho)])
    p = yielding.Packing(pos, radii, pk.box, dict(pk.meta))
    return p, yielding.contact_network(p)
