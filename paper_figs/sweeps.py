"""What several figures draw on besides their own tasks: one packing's tau sweep, the packings
of the tau_m spread, and the sentence on the error bar of a packing mean.

Figs. 1(a) and 4(a) draw the same L(tau) sweeps (Fig. 1 their ellipse-fit tau_m), and both
draw the exact tau_m of the main and the extra packings of each z.  These are the plumbing
from a build's data (:class:`~paper_figs.cli.BuildData`) to the tables of :mod:`analysis`.
"""

from __future__ import annotations

import math

from .run.codecs import exact_row
from .run.plan import plan_spread_packings

__all__ = ["sweep", "spread_packings_table", "bar_note"]


def sweep(config, data, z, need_list, seed=None):
    """``(size table, ellipse fit, views)`` of one z from the ensembles of ``need_list``
    on the packing of ``seed`` (default: the build's own) (:func:`analysis.size_and_fit`; views in tau
    order; the table carries ``seed``)."""
    from analysis.tau_sweep import size_and_fit

    seed = int(config.seed) if seed is None else int(seed)
    views = [data.get(n) for n in need_list if float(n.z) == float(z) and n.packing_seed(config) == seed]
    views = sorted({v.task.key: v for v in views}.values(), key=lambda v: v.tau)
    pk = data.packing(z, seed)
    params = dict(N=config.N, z=float(z), z_reached=float(pk["z_reached"]), seed=seed)
    table, fit = size_and_fit([(v.tau, v.result) for v in views], float(pk["tau_max"]), params)
    return table, fit, views


def spread_packings_table(config, data):
    """One row per packing (the main one, then the extra ones) of every z, and what is missing.

    Returns
    -------
    table : pandas.DataFrame
        ``z_target, role ("main" | "extra"), seed, z, N_particles, tau_min_exact,
        tau_m_exact, tau_m_pred = 2(z-4)/z, tau_m_ratio = tau_m_exact / tau_m_pred``
        (each packing's own z), ``z_vertex_at_tau_m`` (2 (contacts with f > 1e-6) / (all
        non-rattler particles) at the LP vertex that carries tau_m), ``zero_in_interval, LP_status``,
        ``packing_s, yield_s`` (wall seconds of its generation and of its two LPs).
    problems : list of str
        Extra packings that failed, LPs that did not end OPTIMAL.
    """
    import pandas as pd

    extra = {}
    for t in plan_spread_packings(config):
        extra.setdefault(float(t.z), []).append(t)
    rows, problems = [], []
    for z in config.z_values:
        z = float(z)
        entries = [("main", int(config.seed), data.packing(z))]
        for t in extra.get(z, []):
            pk = data.packing_of(t)
            if pk is None:
                problems.append(f"{t.label()} failed ({data.packing_errors.get(t.key, 'no result')}): "
                                "left out of the tau_m spread")
                continue
            entries.append(("extra", int(t.seed), pk))
        for role, seed, pk in entries:
            ex = exact_row(pk)
            if not (math.isfinite(ex["tau_min_exact"]) and math.isfinite(ex["tau_m_exact"])):
                # an LP that gave no interval: no number to average (never a silent nan)
                problems.append(f"z = {z:g}, seed {seed}: no finite yield interval (LP status "
                                f"{pk['yield_status']}): left out of the tau_m spread")
                continue
            rows.append(dict(z_target=z, role=role, seed=seed, **ex, packing_s=float(pk["packing_seconds"]),
                             yield_s=float(pk["yield_seconds"])))
            if str(pk["yield_status"]) != "OPTIMAL" and role == "extra":
                problems.append(f"z = {z:g}, seed {seed}: tau_m LP status {pk['yield_status']}")
    return pd.DataFrame(rows), problems


def bar_note(K: int, what: str) -> str:
    """The report's sentence on the error bar of a packing mean over ``K`` packings."""
    if K > 1:
        return (f"{what}: the mean over K_s = {K} packings per z; error bar: the two-level error of the "
                "mean (between-packing variance by REML and each packing's sampling error, "
                "Hartung-Knapp), which is the error of the mean over all packings at that z; "
                "between_sd is the packings' own spread, sampling_stderr (sqrt(sum se_i^2) / K_s) the "
                "sampling error alone.")
    return (f"{what}: one packing per z (K_s = 1; --packings K for more): the packing-to-packing spread "
            "is not measured, so the error of the mean is unknown and no error bar is drawn; the "
            "packing's own sampling error is in the per-packing table.")
