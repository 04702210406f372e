"""Cost of the windowed tail of P(f) of all contacts of one packing: per drawn contact and in total.

    OMP_NUM_THREADS=1 python -m benchmarks.bench_tails --N 1024 --floor 1e-30

Runs the tail figure's procedure for one case (tau = 0, all contacts) with
the paper settings of :class:`paper_figs.fig_tails.Settings`: the census
sample, the LP maxima of the candidate contacts
(:func:`paper_figs.fig_tails.lp_maxima`, warm-started; ``--no-lp``: the
Gaussian proxy alone), the depth-graded design
(:func:`analysis.tails.design_tail`), the
direct sample shared as window 0, and
:func:`polytope.sampling.windowed.windowed_marginal` for each distinct
drawn contact, in one process.  Prints one row per contact (draw
probability, windows, where it stopped, CPU seconds, largest R-hat) and the
totals, and the overlap check against the census.  The figure runs the
same work as ``parts`` tasks per case on the build's workers.
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

from .common import packing


def main(argv=None) -> int:
    from paper_figs.fig_tails import Settings, lp_maxima

    d0 = Settings()
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--N", type=int, default=1024)
    ap.add_argument("--z", type=float, default=5.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--floor", type=float, default=d0.floor)
    ap.add_argument("--n-samples", type=int, default=d0.n_samples)
    ap.add_argument("--max-contacts", type=int, default=None, help="measure only the first K contacts (by depth)")
    ap.add_argument("--levels", default=None,
                    help="depth levels as P:m pairs, the last none:m (default: the settings' levels of N)")
    ap.add_argument("--no-lp", action="store_true", help="the Gaussian proxy alone (no LP maxima)")
    a = ap.parse_args(argv)

    import yielding
    from analysis.tails import design_tail, ensemble_tail, overlap_check
    from polytope import sample
    from polytope.errors import ConvergenceWarning
    from polytope.sampling import LabelHistogram
    from polytope.sampling.windowed import windowed_marginal

    s = d0
    net = yielding.contact_network(packing(a.N, a.z, a.seed)[0])
    P = yielding.force_space(net, 0.0)
    edges = np.arange(0.0, 3.0 * np.sqrt(np.log(1.0 / a.floor)) + s.df, s.df)
    warnings.simplefilter("ignore", ConvergenceWarning)
    c0 = time.process_time()
    cen = sample(P, "billiard", chains=s.chains, n_steps=s.census_samples, rng=a.seed,
                 observables=(LabelHistogram(np.ones(P.n, np.int64), edges, name="c", n_labels=2),))
    sd = np.sqrt(cen.var)
    live = np.flatnonzero(sd > 0)
    levels = s.for_N(a.N)[1] if a.levels is None else tuple(
        (None if p.lower() == "none" else float(p), int(k)) for p, k in (x.split(":") for x in a.levels.split(",")))
    lp = (dict(f_max=None, lp_cpu=0.0, lp_n=0, lp_pivots=0, lp_solved=np.arange(0)) if a.no_lp else
          lp_maxima(P, live, cen.mean[live], sd[live], a.floor, s, a.N, rng=a.seed + 4))
    c1 = time.process_time()
    d = design_tail(cen.mean[live], sd[live], floor=a.floor, levels=levels, defensive=s.defensive, eta=s.eta,
                    rng=a.seed + 1, f_max=lp["f_max"], reach=s.reach)
    direct = sample(P, "billiard", chains=s.chains, n_steps=s.direct_samples, max_keep=s.direct_samples,
                    rng=a.seed + 2)
    c2 = time.process_time()
    print(f"N = {a.N}, z = {a.z:g}, n = {P.n} ({live.size} carry a force), dim = {P.dim}; draws per level "
          f"{d['m'].tolist()}, {len(d['contacts'])} distinct; census {c1 - c0 - lp['lp_cpu']:.1f} CPU-s, direct "
          f"{c2 - c1:.1f} CPU-s; LP maxima of {len(lp['lp_solved'])} contacts: {lp['lp_n']} LPs, {lp['lp_pivots']} "
          f"pivots, {lp['lp_cpu']:.1f} CPU-s")
    print("| contact | levels drawn | pi_mix | f_max | windows | reached | last lo | R-hat g | R-hat f | CPU s |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    order = np.lexsort((-d["pi_mix"][d["contacts"]], -d["deepest"]))[:a.max_contacts]   # deepest first
    meas = {}
    for i in order:
        j = int(d["contacts"][i])
        wm = windowed_marginal(P, np.eye(P.n)[live[j]], floor=float(d["floor"][i]), overlap=s.overlap,
                               n_samples=a.n_samples, chains=s.chains, method="billiard", max_windows=s.max_windows,
                               edges=edges, window_burn_in=s.window_burn_in, direct=direct,
                               t_stop=float(d["t_stop"][i]) if np.isfinite(d["t_stop"][i]) else None,
                               rng=a.seed + 10 + j)
        meas[j] = (wm.density, wm.log_density_cov())
        lv = sorted({lvl for lvl, x in enumerate(d["draws"]) if j in x})
        dg = wm.diagnostics
        print(f"| {live[j]} | {lv} | {d['pi_mix'][j]:.3g} | {d['f_max'][j]:.3f} | {wm.n_windows} | {wm.reached} | "
              f"{wm.lo[-1]:.2f} | "
              f"{np.nanmax(dg['rhat']):.4f} | {np.nanmax(dg['rhat_t']):.4f} | {wm.cpu_time:.1f} |")
    c3 = time.process_time()
    print(f"total: {c3 - c0:.1f} CPU-s ({c3 - c2:.1f} in the windows)")
    if a.max_contacts is None:
        h = cen.observables["c"]
        t, _ = ensemble_tail(edges, d, meas, census=(h.density[1], h.density_stderr[1]), floor=a.floor)
        chk = overlap_check(t, f_from=float(d["depth"][0, 0]))
        print(f"overlap with the census: {chk}; smallest P {t['P'].min():.3g} at f = {t['f'].max():.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
