r"""Statistics of sampled frictional force networks: L, P(f_n), mobilisation, fbar_n(phi), fbar_t(phi).

A frictional force space (:func:`yielding.friction.frictional_force_space`)
is sampled in its own coordinates ``x``; the forces are ``(f_n, f_t) =
space.forces(x)``. Two kinds of estimates come out of one run of
:func:`polytope.sample`:

* linear ones, streamed over every sample: the angle-resolved means
  ``fbar_n(phi)`` and ``fbar_t(phi)`` from one :class:`polytope.LabelMean`
  (:func:`friction_observables`) whose per-sample traces give their errors;
* the rest from the kept samples (``max_keep`` per chain, evenly spread over
  the run by the sampler): ``L`` in the force metric, ``P(f_n)``, the mean
  mobilisation ``|f_t| / (mu f_n)`` and the fraction of fully mobilised
  contacts.

Size
----
``L^2 = <sum_c (f_n,c - f_n,c')^2 + (f_t,c - f_t,c')^2>`` over pairs of
independent force networks (Snoeijer et al., PRL 96, 098001 (2006),
doi:10.1103/PhysRevLett.96.098001, the definition before their Eq. 6),
over all ``2 N_c`` components; it is twice the mean squared distance to the
mean. The sampler's own ``mean_sq_distance`` is this ``L^2`` where the
metric of ``x`` is the force metric up to a factor: ``mu = 0`` (``x = f_n``)
and ``mu = 1`` (``|f|^2 = 2 |x|^2``); it is then used (all samples, its
bias-corrected estimate and error). Otherwise ``L^2`` is the mean of
``|f - f'|^2`` over all pairs of kept samples from different chains (free of
the ``O(1/ESS)`` low bias of a pooled variance), with error ``2 MCSE`` of the
mean of ``h = |f - fbar|^2`` (Geyer ESS over split chains, Vehtari et al.
2021, doi:10.1214/20-BA1221), as :mod:`polytope.sampling.estimates` does.

One network against its ensemble
--------------------------------
:func:`network_histograms` and :func:`network_typicality` put one network of
the space (a DEM packing's own forces, :meth:`yielding.DEMPacking.own_stress_space`)
beside the kept samples: its ``P(f_n)`` and ``P(|f_t| / mu f_n)`` against the
ensemble's, and its percentile in the ensemble's own distribution of a few
statistics (the test is calibrated by the ensemble, not by a Gaussian law).

Errors are ``inf`` where the run did not converge, as everywhere in the
package.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from polytope.sampling.diagnostics import ess_bulk, mcse_mean, rhat

from .angular import angle_bin_centres, angle_labels
from .errors import InvalidInputError

__all__ = ["FBAR_NAME", "NEAR_CAP", "friction_observables", "friction_summary", "fbar_table", "p_fn_table",
           "network_histograms", "network_typicality"]

#: Name of the LabelMean of :func:`friction_observables`.
FBAR_NAME = "friction_fbar"


def _n_per(space) -> int:
    return {"normal": 1, "coulomb": 2, "split": 3}[space.representation]


def friction_observables(space, phi, n_phi_bins: int) -> tuple:
    """The streaming observable behind :func:`fbar_table`: one :class:`polytope.LabelMean`.

    Parameters
    ----------
    space : FrictionalForceSpace
    phi : (n_contacts,) float or ContactNetwork
        Contact angles.
    n_phi_bins : int

    Returns
    -------
    tuple of one LabelMean
        Label ``k + K r`` for the coordinates of block ``r`` (``u_+``, ``u_-``)
        of the contacts in angle bin ``k`` (``K = n_phi_bins``).
    """
    from polytope import LabelMean

    if not space.flat:
        raise InvalidInputError("a split (mu = inf) force space is not sampled: no observables")
    lab = angle_labels(phi, n_phi_bins)
    if lab.shape != (space.n_contacts,):
        raise InvalidInputError(f"phi must have {space.n_contacts} entries; got {lab.shape}")
    block = np.repeat(np.arange(_n_per(space)), space.n_contacts)
    return (LabelMean(space.coordinate_labels(lab) + n_phi_bins * block, name=FBAR_NAME,
                      n_labels=n_phi_bins * _n_per(space)),)


def _trace_stats(draws, converged: bool) -> tuple[float, float, float, float]:
    """``(mean, stderr, rhat, ess)`` of a scalar trace ``(chains, n)``; stderr inf unless converged."""
    d = np.asarray(draws, dtype=np.float64)
    mean = float(d.mean())
    if d.shape[1] < 4 or np.ptp(d) == 0:
        return mean, (0.0 if np.ptp(d) == 0 and converged else math.inf), math.nan, math.nan
    r, e = float(rhat(d)), float(ess_bulk(d))
    se = float(mcse_mean(d))
    return mean, (se if converged else math.inf), r, e


def fbar_table(space, result, phi, n_phi_bins: int) -> pd.DataFrame:
    """Angle-resolved mean normal and tangential force from the LabelMean traces.

    Returns
    -------
    DataFrame
        One row per angle bin: ``phi`` (bin centre), ``n_contacts``,
        ``fbar_n``, ``fbar_n_stderr``, ``fbar_t``, ``fbar_t_stderr``.
    """
    K = int(n_phi_bins)
    lab = angle_labels(phi, K)
    counts = np.bincount(lab, minlength=K)
    if result.dim == 0:       # a single network: exact
        f_n, f_t = space.forces(np.asarray(result.mean))
        rows = [(f_n[lab == k].mean() if counts[k] else np.nan, 0.0,
                 f_t[lab == k].mean() if counts[k] else np.nan, 0.0) for k in range(K)]
    else:
        tr = np.asarray(result.traces[FBAR_NAME])
        if space.representation == "normal":
            tn, tt = tr[:, :, :K], np.zeros_like(tr[:, :, :K])
        else:
            tn, tt = tr[:, :, :K] + tr[:, :, K:], space.mu * (tr[:, :, :K] - tr[:, :, K:])
        rows = []
        for k in range(K):
            mn, sn, _, _ = _trace_stats(tn[:, :, k], result.converged)
            mt, st, _, _ = _trace_stats(tt[:, :, k], result.converged)
            rows.append((mn, sn, mt, st))
    out = pd.DataFrame(rows, columns=["fbar_n", "fbar_n_stderr", "fbar_t", "fbar_t_stderr"])
    out.insert(0, "n_contacts", counts)
    out.insert(0, "phi", angle_bin_centres(K))
    return out


def _kept_forces(space, result):
    if result.samples is None:
        raise InvalidInputError("the result holds no kept samples: sample with max_keep=")
    f_n, f_t = space.forces(np.asarray(result.samples))
    return f_n, f_t


def p_fn_table(space, result, edges) -> pd.DataFrame:
    """``P(f_n)`` over all contacts, from the kept samples.

    Parameters
    ----------
    edges : (n_bins + 1,) float
        Force bins.

    Returns
    -------
    DataFrame
        ``f_lo, f_hi, f`` (centre), ``p``, ``p_stderr`` (MCSE of the per-sample
        density over the chains); the density integrates to the fraction of
        ``f_n`` inside the bins.
    """
    e = np.asarray(edges, dtype=np.float64)
    f_n, _ = _kept_forces(space, result)
    dens = _densities(f_n, np.ones(f_n.shape, dtype=bool), e)
    rows = [(e[b], e[b + 1], 0.5 * (e[b] + e[b + 1]), *_trace_stats(dens[:, :, b], result.converged)[:2])
            for b in range(e.size - 1)]
    return pd.DataFrame(rows, columns=["f_lo", "f_hi", "f", "p", "p_stderr"])


def _densities(values, valid, edges) -> np.ndarray:
    """Per network (leading axes), the histogram density of ``values[valid]`` over ``edges``
    (the last edge closed), normalised by the number of valid entries: ``(..., n_bins)``."""
    e = np.asarray(edges, dtype=np.float64)
    idx = np.clip(np.searchsorted(e, values, side="right") - 1, -1, e.size - 1)
    idx = np.where(values == e[-1], e.size - 2, idx)
    inside = valid & (idx >= 0) & (idx < e.size - 1)
    count = np.maximum(valid.sum(axis=-1), 1)
    width = np.diff(e)
    dens = np.zeros(values.shape[:-1] + (e.size - 1,))
    for b in range(e.size - 1):
        dens[..., b] = ((idx == b) & inside).sum(axis=-1) / (count * width[b])
    return dens


def _pairwise_L2(f: np.ndarray) -> float:
    """Mean of ``|f - f'|^2`` over all pairs of samples from different chains; ``f (chains, k, p)``."""
    ch = f.shape[0]
    m = f.mean(axis=1)
    within = ((f - m[:, None, :]) ** 2).sum(axis=2).mean(axis=1)
    tot, pairs = 0.0, 0
    for a in range(ch):
        for b in range(a + 1, ch):
            tot += within[a] + within[b] + float(((m[a] - m[b]) ** 2).sum())
            pairs += 1
    return tot / pairs


def _size(space, result, f) -> dict:
    """``L`` and its error: the sampler's where the metric is exact, else from kept samples."""
    h = ((f - f.mean(axis=(0, 1))) ** 2).sum(axis=2)
    _, h_se, h_rhat, h_ess = _trace_stats(h, result.converged)
    kept_L2 = _pairwise_L2(f) if f.shape[0] > 1 else 2.0 * float(h.mean())
    scale = {"normal": 1.0}.get(space.representation, 2.0 if space.mu == 1.0 else None)
    if scale is not None:
        L2, L2_se, how = scale * result.mean_sq_distance, scale * result.mean_sq_distance_stderr, "sampler"
    else:
        L2, L2_se, how = kept_L2, 2.0 * h_se, "kept samples"
    L = math.sqrt(max(L2, 0.0))
    return dict(L2=float(L2), L2_stderr=float(L2_se), L=L, L_stderr=(L2_se / (2 * L) if L > 0 else 0.0),
                L2_kept=float(kept_L2), L2_kept_stderr=2.0 * h_se, L_method=how, h_rhat=h_rhat, h_ess=h_ess)


def friction_summary(space, result, *, eps: float | None = None) -> dict:
    """Scalars of one sampled frictional ensemble (a table row).

    Parameters
    ----------
    space : FrictionalForceSpace
    result : polytope.sampling.SampleResult
        Of ``space.P``, with kept samples (``max_keep``).
    eps : float, optional
        Fully mobilised: ``|f_t| >= (1 - eps) mu f_n``; default
        :data:`yielding.friction.MOBILISED_EPS`.

    Returns
    -------
    dict
        ``mu, tau, dim, L, L_stderr, L2, L2_stderr, L2_kept, L2_kept_stderr, L_method``;
        ``mobilisation`` (per sample, the mean over contacts with ``f_n > 0``
        of ``|f_t| / (mu f_n)``, then averaged), ``mobilisation_stderr``,
        ``fully_mobilised`` (fraction of contacts), its ``_stderr``;
        ``fn_mean``, ``ft_abs_mean`` (per contact, ensemble means);
        the sampler's ``rhat``, ``ess``, ``converged``, ``n_samples``,
        ``n_kept`` (per chain) and the R-hat / ESS of the kept-sample traces.
    """
    from yielding.friction import MOBILISED_EPS

    eps = MOBILISED_EPS if eps is None else float(eps)
    row = dict(mu=space.mu, tau=space.tau, dim=int(result.dim), rhat=float(result.rhat),
               ess=float(result.ess), converged=bool(result.converged) or result.dim == 0,
               n_samples=int(result.n_samples))
    if result.dim == 0:
        x = np.asarray(result.mean)[None, None, :]
    else:
        if result.samples is None:
            raise InvalidInputError("the result holds no kept samples: sample with max_keep=")
        x = np.asarray(result.samples)
    f_n, f_t = space.forces(x)
    row["n_kept"] = int(f_n.shape[1])
    f = np.concatenate([f_n, f_t], axis=2)
    if result.dim == 0:
        row.update(L2=0.0, L2_stderr=0.0, L=0.0, L_stderr=0.0, L2_kept=0.0, L2_kept_stderr=0.0, L_method="exact",
                   h_rhat=math.nan, h_ess=math.nan)
    else:
        row.update(_size(space, result, f))
    coulomb = space.representation == "coulomb"
    carrying = f_n > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        mob = np.where(carrying, np.abs(f_t) / (space.mu * f_n), np.nan) if coulomb else None
    conv = row["converged"]
    for name, per in (("mobilisation", None if mob is None else np.nanmean(mob, axis=2)),
                      ("fully_mobilised", None if mob is None else
                       (carrying & (np.abs(f_t) >= (1 - eps) * space.mu * f_n)).mean(axis=2))):
        if per is None:
            row[name], row[f"{name}_stderr"], row[f"{name}_rhat"] = math.nan, math.nan, math.nan
        elif result.dim == 0:
            row[name], row[f"{name}_stderr"], row[f"{name}_rhat"] = float(per.mean()), 0.0, math.nan
        else:
            m, s, r, _ = _trace_stats(per, conv)
            row[name], row[f"{name}_stderr"], row[f"{name}_rhat"] = m, s, r
    row["fn_mean"] = float(f_n.mean())
    row["ft_abs_mean"] = float(np.abs(f_t).mean())
    row["mobilised_eps"] = eps
    return row


# ---------------------------------------------------------------- one network against the ensemble

#: Fraction of the cap beyond which a contact counts as near it in :func:`network_typicality`.
NEAR_CAP = 0.99


def _mobilisations(space, f_n, f_t) -> tuple[np.ndarray, np.ndarray]:
    """``|f_t| / (mu f_n)`` and the mask of carrying contacts (``f_n > 0``)."""
    carrying = f_n > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        m = np.where(carrying, np.abs(f_t) / (space.mu * np.where(carrying, f_n, 1.0)), 0.0)
    return m, carrying


def _coulomb(space) -> None:
    if space.representation != "coulomb":
        raise InvalidInputError(f"a network against its ensemble needs a Coulomb space (0 < mu < inf); "
                                f"got the {space.representation!r} representation (mu = {space.mu:g})")


def _network_point(space, x) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    if x.shape != (space.P.n,):
        raise InvalidInputError(f"x must be one point of the space, shape ({space.P.n},); got {x.shape}")
    return x


def network_histograms(space, result, x, fn_edges, mob_edges) -> pd.DataFrame:
    """``P(f_n)`` and ``P(|f_t| / mu f_n)`` of the ensemble and of one network ``x`` of the space.

    Parameters
    ----------
    space : FrictionalForceSpace
        A Coulomb space (``0 < mu < inf``).
    result : polytope.sampling.SampleResult
        Of ``space.P``, with kept samples.
    x : (n,) float
        The network, in the space's coordinates.
    fn_edges, mob_edges : (n_bins + 1,) float
        Bins of ``f_n`` (over all contacts) and of ``|f_t| / (mu f_n)`` (over the carrying ones).

    Returns
    -------
    DataFrame
        Per bin: ``quantity`` (``"f_n"`` or ``"mobilisation"``), ``lo, hi, centre``; ``p``, the
        ensemble's density (mean over the kept networks), ``p_stderr`` its MCSE (inf unless
        converged), ``p_sd`` the sd of one network's histogram over the ensemble (the spread one
        network's histogram has about ``p``), and ``p_network``, the histogram of ``x``.
    """
    _coulomb(space)
    x = _network_point(space, x)
    f_n, f_t = _kept_forces(space, result)
    g_n, g_t = space.forces(x)
    m, carrying = _mobilisations(space, f_n, f_t)
    gm, gc = _mobilisations(space, g_n, g_t)
    parts = []
    for name, ens, own, e in (("f_n", _densities(f_n, np.ones(f_n.shape, bool), fn_edges),
                               _densities(g_n, np.ones(g_n.shape, bool), fn_edges), fn_edges),
                              ("mobilisation", _densities(m, carrying, mob_edges), _densities(gm, gc, mob_edges),
                               mob_edges)):
        e = np.asarray(e, dtype=np.float64)
        stats = [_trace_stats(ens[:, :, b], result.converged)[:2] for b in range(e.size - 1)]
        parts.append(pd.DataFrame({"quantity": name, "lo": e[:-1], "hi": e[1:], "centre": 0.5 * (e[:-1] + e[1:]),
                                   "p": [s[0] for s in stats], "p_stderr": [s[1] for s in stats],
                                   "p_sd": ens.reshape(-1, e.size - 1).std(axis=0), "p_network": own}))
    return pd.concat(parts, ignore_index=True)


def _chi2(dens: np.ndarray, own: np.ndarray) -> tuple[np.ndarray, float]:
    """``sum_b (h_b - p_b)^2 / var_b`` over bins with ``var_b > 0``, for every kept network and ``own``."""
    flat = dens.reshape(-1, dens.shape[-1])
    p, var = flat.mean(axis=0), flat.var(axis=0)
    use = var > 0
    ens = (((flat[:, use] - p[use]) ** 2) / var[use]).sum(axis=1)
    return ens.reshape(dens.shape[:-1]), float((((own[use] - p[use]) ** 2) / var[use]).sum())


def _distances(f: np.ndarray, g: np.ndarray, c: np.ndarray) -> dict:
    """Distance statistics of every kept network ``f (chains, k, p)`` and of ``g (p,)`` from the
    ensemble's centre ``c``: ``dist2`` (squared, over the ensemble's mean square) and
    ``dist_along`` (the distance over the ensemble's sd along the direction to the network)."""
    shape = f.shape[:2]
    D = f.reshape(-1, f.shape[-1]) - c
    d = g - c
    sq = (D ** 2).sum(axis=1)
    tiny = np.finfo(float).tiny
    along = sq / np.maximum(_sd_of_others(D @ D.T, shape), tiny)
    d_along = float(d @ d) / max(float((D @ d).std()), tiny)
    return {"dist2": ((sq / sq.mean()).reshape(shape), float(d @ d) / float(sq.mean())),
            "dist_along": (along.reshape(shape), d_along)}


def _sd_of_others(G: np.ndarray, shape) -> np.ndarray:
    """Per column ``i`` of the Gram matrix ``G`` (the projections of every kept network onto
    network ``i``'s direction, times its length): their sd over the networks of the other chains
    (over the others but ``i`` with one chain), so that ``i`` and its correlated neighbours do
    not widen their own spread."""
    ch, k = shape
    if ch == 1:
        n = G.shape[0] - 1
        s1, s2 = G.sum(axis=0) - np.diag(G), (G ** 2).sum(axis=0) - np.diag(G) ** 2
    else:
        Gc = G.reshape(ch, k, ch * k)
        own = np.repeat(np.arange(ch), k)
        s1c, s2c = Gc.sum(axis=1), (Gc ** 2).sum(axis=1)          # (chains, networks)
        cols = np.arange(ch * k)
        n = (ch - 1) * k
        s1, s2 = s1c.sum(axis=0) - s1c[own, cols], s2c.sum(axis=0) - s2c[own, cols]
    return np.sqrt(np.maximum(s2 / n - (s1 / n) ** 2, 0.0))


def _statistics(space, f_n, f_t, carrying_m) -> dict:
    """Per network: ``var(f_n)/<f_n>^2``, the mean mobilisation, the fraction near the cap."""
    m, carrying = carrying_m
    fbar = f_n.mean(axis=-1, keepdims=True)
    n_carry = np.maximum(carrying.sum(axis=-1), 1)
    return {"var_fn": (((f_n - fbar) / fbar) ** 2).mean(axis=-1),
            "mobilisation": np.where(carrying, m, 0.0).sum(axis=-1) / n_carry,
            "near_cap": (carrying & (m >= NEAR_CAP)).sum(axis=-1) / n_carry}


def network_typicality(space, result, x, fn_edges, mob_edges, *, alpha: float = 0.01) -> pd.DataFrame:
    """Is the network ``x`` a typical member of the flat ensemble of its space?

    Parameters
    ----------
    space, result, x, fn_edges, mob_edges
        As :func:`network_histograms`.
    alpha : float
        Level of the test.

    Returns
    -------
    DataFrame
        One row per statistic ``s``: ``network`` (its value at ``x``), ``ens_mean``, ``ens_sd``
        (over the kept networks), ``z = (network - ens_mean) / ens_sd``, ``pct`` the fraction of
        the ensemble below the network (ties counted half) with ``pct_stderr`` (MCSE of the indicator over the chains;
        inf unless converged), ``side`` and ``typical`` (1.0 or 0.0; NaN where the run did not
        converge: no verdict).

    Notes
    -----
    Statistics: ``var_fn`` = var(f_n)/<f_n>^2; ``mobilisation``, the mean of ``|f_t| / (mu
    f_n)`` over carrying contacts; ``near_cap``, the fraction with ``|f_t| >= 0.99 mu f_n``
    (two-sided: typical when ``alpha/2 <= pct <= 1 - alpha/2``); ``chi2_fn`` and ``chi2_mob``,
    ``sum_b (h_b - p_b)^2 / var_b`` of the network's histogram ``h`` against the ensemble's
    ``P(f_n)`` (``P(|f_t|/mu f_n)``) with the per-network variance ``var_b`` of the bins;
    ``dist2``, the squared distance in ``(f_n, f_t)`` to the ensemble's centre (the sampler's
    mean over every sample) over the
    ensemble's mean square (``L^2 / 2``); ``dist_along``, that distance over the ensemble's sd
    along the direction to the network (for a kept network, the sd over the other chains'
    networks; one-sided: typical when ``pct <= 1 - alpha``). Every
    statistic is computed for each kept network the same way, so its distribution over the
    ensemble calibrates the network's value: no Gaussian or chi2 law is assumed (bins are
    correlated, the space is a polytope). The kept networks of one chain are correlated: the
    error of ``pct`` is the indicator's MCSE over the chains.
    """
    _coulomb(space)
    x = _network_point(space, x)
    f_n, f_t = _kept_forces(space, result)
    g_n, g_t = space.forces(x)
    mm, gm = _mobilisations(space, f_n, f_t), _mobilisations(space, g_n, g_t)
    ens, own = _statistics(space, f_n, f_t, mm), _statistics(space, g_n, g_t, gm)
    pairs = {k: (ens[k], float(own[k])) for k in ens}
    ones, one = np.ones(f_n.shape, bool), np.ones(g_n.shape, bool)
    pairs["chi2_fn"] = _chi2(_densities(f_n, ones, fn_edges), _densities(g_n, one, fn_edges))
    pairs["chi2_mob"] = _chi2(_densities(mm[0], mm[1], mob_edges), _densities(gm[0], gm[1], mob_edges))
    c_n, c_t = space.forces(np.asarray(result.mean))      # the centre from every sample, not the kept ones
    pairs.update(_distances(np.concatenate([f_n, f_t], axis=2), np.concatenate([g_n, g_t]),
                            np.concatenate([c_n, c_t])))
    rows = []
    for name, (per, val) in pairs.items():
        side = "two-sided" if name in ens else "upper"
        below = (per < val) + 0.5 * (per == val)          # mid-rank: ties count half
        pct, se = _trace_stats(below, result.converged)[:2]
        sd = float(per.std())
        ok = (alpha / 2 <= pct <= 1 - alpha / 2) if side == "two-sided" else (pct <= 1 - alpha)
        rows.append(dict(statistic=name, network=val, ens_mean=float(per.mean()), ens_sd=sd,
                         z=(val - float(per.mean())) / sd if sd > 0 else math.nan, pct=pct, pct_stderr=se,
                         side=side, typical=float(ok) if result.converged else math.nan))
    return pd.DataFrame(rows)
