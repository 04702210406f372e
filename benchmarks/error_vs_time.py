"""Relative error of L against CPU time, per sampling method.

For N = 1024 force spaces F_tau (one WCA packing per z, the one of
benchmarks/bench_billiard.py), z in {5, 6} and tau in {0, 0.5 tau_m,
0.9 tau_m} (``tau_m = yield_stress(net).tau_max``).  Default (public API:
everything through ``polytope.sample`` with its defaults, so this measures
what the package currently does):

1. Reference: ``sample(F, chains=--ref-chains, time_budget=--tref)``
   (method ``"auto"``, dispersed starts); ``L_ref`` with the sampler's own
   error (``inf`` and flagged when the reference has not converged).
2. For each method (``billiard``, ``chr_pilot`` = CHR with
   ``rounding="pilot"``; any ``sample`` method, ``_pilot`` for pilot
   rounding), ``--chains`` independent single chains, each a first call
   ``sample(F, method, chains=1, time_budget=t_1, rng=seed)`` (burn-in
   included) continued by ``sample(F, state=res.state, time_budget=dt)`` up
   to 8 log-spaced checkpoints ``t_1 = tmax / 20 .. tmax``; the estimate at a
   checkpoint pools all its post-burn-in samples exactly; its time is the
   cumulative ``cpu_time`` of the calls (burn-in and each call's set-up
   included).  ``e(t) = rms_k (L_k(t) - L_ref) / L_ref``.
   Note: a variance about an estimated mean is biased low by a factor
   ``1 - tau_int / n``, so at short times (ESS below ~ the inverse squared
   relative fluctuation of g) the error falls like 1/t, not 1/sqrt(t); the
   free-exponent fit shows which regime was reached.
3. The law ``e = c / sqrt(t)`` is fitted on the second half of the
   checkpoints (free-exponent fit of ``log e`` on ``log t`` reported too);
   ``(c / 0.01)^2`` is the CPU time one chain needs for 1 %.

``--kernel-level``: a runner that drives the kernels directly
(billiard with fixed m = 4 or 8 and no tuning, CHR in the principal axes of
the reference samples; reference = billiard m = 8 chains, first 20 %
discarded, each estimate from the samples of ``[0.2 t, t]``).  It uses
kernel internals (``KERNELS[...]`` options ``tune``, ``m``) and may need
updating when those change.

Run from the repository root::

    OMP_NUM_THREADS=1 python -m benchmarks.error_vs_time --quick       # reference not converged
    OMP_NUM_THREADS=1 python -m benchmarks.error_vs_time                # 6 cases x (tref + 2 x 3 x tmax)
    OMP_NUM_THREADS=1 python -m benchmarks.error_vs_time --cases 6:0.9 --tref 300 --tmax 20
    OMP_NUM_THREADS=1 python -m benchmarks.error_vs_time --kernel-level --methods billiard,chr_pilot \
        --chains 2 --ref-chains 2 --tmax 6 --tref 10
    OMP_NUM_THREADS=1 python -m benchmarks.error_vs_time --replot benchmarks/out/error_vs_time.csv

Writes ``benchmarks/out/error_vs_time[_quick][_kernel].csv`` and ``.png``.
The reference error is reported next to each case: errors below ~2x the
reference's own relative error are not resolved.  CPU times are
``time.process_time`` on a shared machine: noisy.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from .common import OUT, argument_parser, force_space_case, parse_cases, split_method, write_csv


def _moments_L(S, n):  # pooled reference
    """L from accumulated (count, sum, sumsq) of the free coordinates."""
    mean = S[1] / n
    var = S[2] / n - mean ** 2
    return float(np.sqrt(2.0 * np.maximum(var, 0.0).sum()))


def run_chain(kernel, x, thin, rng, tmax, checkpoints, block, burn_frac=0.2):
    """One chain for ``tmax`` CPU-s; the estimate of L at each checkpoint ``t``
    uses the samples of ``[burn_frac t, t]`` (the usual "discard the first
    part of the run"), nan if fewer than 2."""
    n = x.size
    out = np.empty((block, n))
    chunks, times = [], []
    t0 = time.process_time()
    while True:
        kernel.run(x, block, thin, rng, out)
        t = time.process_time() - t0
        chunks.append(out.copy())
        times.append(np.full(block, t))
        if t >= tmax:
            break
    X = np.concatenate(chunks)
    tt = np.concatenate(times)
    res = np.full(len(checkpoints), np.nan)
    for ci, tc in enumerate(checkpoints):
        k = int(np.searchsorted(tt, tc, side="right"))
        k0 = int(burn_frac * k)
        if k - k0 >= 2:
            res[ci] = float(np.sqrt(2.0 * X[k0:k].var(axis=0).sum()))
    return res


def make_kernel(name, geom, geom_r):
    from polytope.sampling import KERNELS

    if name == "billiard":
        return KERNELS["billiard"](geom, tune=False), 1, 4
    if name.startswith("billiard_m"):
        return KERNELS["billiard"](geom, tune=False, m=float(name[len("billiard_m"):])), 1, 4
    if name == "chr_pilot":
        return KERNELS["chr"](geom_r), geom.D, 4
    if name == "chr":
        return KERNELS["chr"](geom), geom.D, 4
    raise ValueError(f"unknown method {name!r}")


def run_case(z, tf, a, methods):
    from polytope.sampling import KERNELS, build_geometry, dispersed_starts
    from polytope.sampling.rounding import pilot_rounding

    F, info = force_space_case(a.N, z, tf)
    geom = build_geometry(F)
    label = f"z{z:g}_tau{tf:g}tau_m"
    print(f"\n== {label}: D={geom.D} n_free={geom.n_free} r_cheb={geom.r_cheb:.4g}", flush=True)
    # ---- reference
    kref = KERNELS["billiard"](geom, tune=False, m=8.0)
    starts = dispersed_starts(F, geom, a.ref_chains, np.random.default_rng(int(1e4 * z + 100 * tf)))
    Ls, pooled, kept = [], None, []
    for k in range(a.ref_chains):
        x = starts[k].copy()
        rng = np.random.default_rng([int(1e4 * z + 100 * tf), k])
        out = np.empty((4, geom.n_free))
        chunks = []
        t0 = time.process_time()
        while time.process_time() - t0 < a.tref:
            kref.run(x, 4, 1, rng, out)
            chunks.append(out.copy())
        X = np.concatenate(chunks)
        X = X[X.shape[0] // 5:]
        kept.append(X[:: max(1, X.shape[0] // 200)])
        Ls.append(float(np.sqrt(2 * X.var(axis=0).sum())))
        s = (X.shape[0], X.sum(axis=0), (X * X).sum(axis=0))
        pooled = s if pooled is None else tuple(p + q for p, q in zip(pooled, s))
    L_ref = _moments_L((0, pooled[1], pooled[2]), pooled[0])
    # error of the reference: spread of the per-chain values, plus its own
    # bias.  A variance about an estimated mean is low by a factor
    # (1 - tau_int / n): per chain by K times more than pooled, so
    # (L_ref - mean L_chain) / (K - 1) estimates the pooled bias.
    K = len(Ls)
    L_ref_spread = float(np.std(Ls, ddof=1) / np.sqrt(K)) if K > 1 else np.nan
    L_ref_bias = float((L_ref - np.mean(Ls)) / (K - 1)) if K > 1 else np.nan
    L_ref_se = float(np.hypot(L_ref_spread, L_ref_bias))
    print(f"reference L = {L_ref:.6g} +- {L_ref_se:.2g} (rel {L_ref_se / L_ref:.2e}: spread "
          f"{L_ref_spread:.2g}, bias {L_ref_bias:.2g}); per chain {np.round(Ls, 5)}", flush=True)
    T = pilot_rounding(geom, np.concatenate(kept))
    geom_r = geom.with_rounding(T)
    checkpoints = np.geomspace(a.tmax / 40, a.tmax, 12)
    rows = []
    starts = dispersed_starts(F, geom, a.chains, np.random.default_rng(int(2e4 * z + 100 * tf)))
    for name in methods:
        kern, thin, block = make_kernel(name, geom, geom_r)
        kern.run(starts[0].copy(), 1, thin, np.random.default_rng(0), np.empty((1, geom.n_free)))  # compile
        E = []
        for k in range(a.chains):
            Lk = run_chain(kern, starts[k].copy(), thin, np.random.default_rng([7, k, int(100 * z + tf * 10)]),
                           a.tmax, checkpoints, block)
            E.append((Lk - L_ref) / L_ref)
        E = np.array(E)
        rows.extend(_law_rows(E, np.asarray(checkpoints, float), name,
                              {"case": label, "z": z, "tau_frac": tf, "tau": info["tau"], "method": name,
                               "chains": a.chains, "L_ref": L_ref, "L_ref_rel_se": L_ref_se / L_ref}))
    return rows


def _law_rows(E, t, name, base):
    """Rows of the error table for one method: rms relative error per CPU checkpoint.

    ``E (chains, checkpoints)`` relative errors of L (nan where a chain has no
    estimate yet), ``t (checkpoints,)`` CPU seconds.  Fits ``e = c / sqrt(t)``
    (c from the second half of the checkpoints) and the free log-log slope, and
    finds the first checkpoint after which the error stays below 1 %.
    """
    have = np.isfinite(E).any(axis=0)
    rms = np.full(E.shape[1], np.nan)
    mean_e = np.full(E.shape[1], np.nan)
    rms[have] = np.sqrt(np.nanmean(E[:, have] ** 2, axis=0))
    mean_e[have] = np.nanmean(E[:, have], axis=0)
    half = np.arange(t.size) >= t.size // 2
    ok = half & np.isfinite(rms) & (rms > 0)
    c = float(np.exp(np.mean(np.log(rms[ok]) + 0.5 * np.log(t[ok])))) if ok.any() else np.nan
    slope = float(np.polyfit(np.log(t[ok]), np.log(rms[ok]), 1)[0]) if ok.sum() > 2 else np.nan
    below = np.flatnonzero(np.isfinite(rms) & (rms <= 0.01))
    t1 = float(t[below[0]]) if below.size and np.all(rms[below[0]:] <= 0.01) else np.nan
    print(f"{name:12s} e(t_max)={rms[-1]:.3e}  c=e*sqrt(t)={c:.3e} s^0.5  fitted slope={slope:+.2f}  "
          f"1 % reached (one chain) at {t1:.3g} CPU-s; c/sqrt(t) law: {(c / 0.01) ** 2:.3g} CPU-s",
          flush=True)
    return [{**base, "cpu_s": float(tk), "rms_rel_err": float(e), "mean_rel_err": float(sgn),
             "fit_c": c, "fit_slope": slope, "t_1pct_observed": t1}
            for tk, e, sgn in zip(t, rms, mean_e)]


# ------------------------------------------------------------------ public-API path (default)
def api_chain(F, method, seed, checkpoints):
    """One chain through ``polytope.sample`` and its continuation, L at each checkpoint.

    ``sample(F, base, chains=1, time_budget=checkpoints[0], rng=seed)``
    (its default burn-in, tuning and, for ``*_pilot``, ``rounding="pilot"``),
    then ``sample(F, state=res.state, time_budget=dt)`` up to each next
    checkpoint.  The estimate at a checkpoint pools every post-burn-in sample
    so far (exact moments); its time is the cumulative ``cpu_time`` of the
    calls (burn-in and the set-up of each call included).

    Returns
    -------
    (t (k,), L (k,)) : CPU seconds reached and the estimate there.
    """
    import warnings

    from analysis.convergence import pool_chunks
    from polytope.sampling import sample

    base, kw = split_method(method)

    segs, ts, Ls = [], [], []
    cpu = 0.0
    res = None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a single chain has no R-hat: never "converged"
        for tc in checkpoints:
            dt = max(0.05, tc - cpu)
            if res is None:
                res = sample(F, base, chains=1, time_budget=dt, rng=seed, **kw)
            else:
                res = sample(F, state=res.state, time_budget=dt)
            cpu += res.cpu_time
            segs.append(res)
            ts.append(cpu)
            # the package's estimate from all segments so far: exact pooling
            # of their moments plus each one's O(1/ESS) bias correction
            Ls.append(float(np.sqrt(pool_chunks(segs)[0])))
    return np.array(ts), np.array(Ls)


def run_case_api(z, tf, a, methods):
    """Reference and per-method error curves through the public API (see module docstring)."""
    import warnings

    from polytope.sampling import sample

    F, info = force_space_case(a.N, z, tf)
    label = f"z{z:g}_tau{tf:g}tau_m"
    print(f"\n== {label}: dim={F.hull.dim} n={F.n} tau={info['tau']:.4g}", flush=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref = sample(F, chains=a.ref_chains, time_budget=a.tref, rng=int(1e4 * z + 100 * tf))
    L_ref, L_ref_se = ref.L, ref.L_stderr
    print(f"reference ({ref.method}, {a.ref_chains} chains, {ref.wall_time:.0f} s wall): L = {L_ref:.6g} "
          f"+- {L_ref_se:.2g} (rel {L_ref_se / L_ref:.2e}), R-hat {ref.rhat:.4f}, converged {ref.converged}"
          + ("" if ref.converged else "  -- NOT converged: errors below the reference's own spread are not "
             "resolved"), flush=True)
    checkpoints = np.geomspace(a.tmax / 20, a.tmax, 8)
    rows = []
    for name in methods:
        E, T = [], []
        for k in range(a.chains):
            t, Lk = api_chain(F, name, [7, k, int(100 * z + tf * 10)], checkpoints)
            E.append((Lk - L_ref) / L_ref)
            T.append(t)
        E, T = np.array(E), np.array(T)
        tm = T.mean(axis=0)  # checkpoints actually reached (CPU), averaged over chains
        rows.extend(_law_rows(E, tm, name,
                              {"case": label, "z": z, "tau_frac": tf, "tau": info["tau"], "method": name,
                               "chains": a.chains, "L_ref": L_ref, "L_ref_rel_se": L_ref_se / L_ref,
                               "ref_converged": ref.converged, "ref_method": ref.method}))
    return rows


def plot(rows, path):
    import matplotlib.ticker
    from matplotlib.figure import Figure

    cases = list(dict.fromkeys(r["case"] for r in rows))
    nc = len(cases)
    ncol = min(3, nc)
    nrow = (nc + ncol - 1) // ncol
    fig = Figure(figsize=(4.2 * ncol, 3.4 * nrow))
    axes = fig.subplots(nrow, ncol, squeeze=False)
    for ax, case in zip(axes.flat, cases):
        rr = [r for r in rows if r["case"] == case]
        for j, m in enumerate(dict.fromkeys(r["method"] for r in rr)):
            q = [r for r in rr if r["method"] == m]
            t = np.array([r["cpu_s"] for r in q])
            e = np.array([r["rms_rel_err"] for r in q])
            (ln,) = ax.loglog(t, e, "o-", ms=3, label=m)
            c = q[0]["fit_c"]
            if np.isfinite(c):
                ax.loglog(t, c / np.sqrt(t), "--", color=ln.get_color(), lw=0.8)
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.axhline(rr[0]["L_ref_rel_se"], color="gray", lw=0.6, ls=":")
        ax.axhline(0.01, color="k", lw=0.6)
        ax.set_title(case, fontsize=9)
        ax.set_xlabel("CPU seconds (one chain)")
        ax.set_ylabel("rms relative error of L")
        ax.legend(fontsize=7)
    for ax in list(axes.flat)[nc:]:
        ax.set_visible(False)
    fig.suptitle("N = 1024: error of L vs CPU time (dashed: c / sqrt(t) fit; dotted: reference error)",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main(argv=None):
    ap = argument_parser("error_vs_time", __doc__)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--N", type=int, default=1024)
    ap.add_argument("--cases", default=None, help="z:tau_frac pairs, e.g. 6:0,6:0.9")
    ap.add_argument("--methods", default=None,
                    help="default billiard,chr_pilot (public API: any sample() method, '_pilot' = "
                         "rounding='pilot'); --kernel-level: billiard,billiard_m8,chr_pilot")
    ap.add_argument("--kernel-level", action="store_true",
                    help="drive the kernels directly (fixed m, own reference; kernel internals)")
    ap.add_argument("--chains", type=int, default=None)
    ap.add_argument("--ref-chains", type=int, default=None)
    ap.add_argument("--tmax", type=float, default=None, help="CPU-s per chain per method")
    ap.add_argument("--tref", type=float, default=None,
                    help="reference: CPU-s per chain (--kernel-level) or wall s of the sample() call")
    ap.add_argument("--replot", default=None, metavar="CSV", help="only redraw the PNG from a CSV")
    a = ap.parse_args(argv)
    if a.replot:
        import pandas as pd

        rows = pd.read_csv(a.replot).to_dict("records")
        plot(rows, Path(a.replot).with_suffix(".png"))
        return 0
    if a.quick:
        a.cases = a.cases or "6:0,6:0.9"
        a.chains = a.chains or 2
        a.ref_chains = a.ref_chains or 2
        a.tmax = a.tmax or 4.0
        a.tref = a.tref or 8.0
    else:
        a.cases = a.cases or "5:0,5:0.5,5:0.9,6:0,6:0.5,6:0.9"
        a.chains = a.chains or 3
        a.ref_chains = a.ref_chains or 4
        a.tmax = a.tmax or 12.0
        a.tref = a.tref or (20.0 if a.kernel_level else 240.0)
    methods = (a.methods or ("billiard,billiard_m8,chr_pilot" if a.kernel_level else "billiard,chr_pilot")).split(",")
    if not a.kernel_level:
        a.ref_chains = max(2, a.ref_chains)
    rows = []
    for z, tf in parse_cases(a.cases):
        rows += (run_case if a.kernel_level else run_case_api)(z, tf, a, methods)
    stem = ("error_vs_time_quick" if a.quick else "error_vs_time") + ("_kernel" if a.kernel_level else "")
    write_csv(OUT / f"{stem}.csv", rows)
    plot(rows, OUT / f"{stem}.png")
    print(f"\nwrote {OUT / (stem + '.csv')} and .png")


if __name__ == "__main__":
    raise SystemExit(main())
