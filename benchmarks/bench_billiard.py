"""Billiard walk against coordinate hit-and-run on N = 1024 force spaces.

Side by side, in one run, from the same equilibrated start point and with the
same CPU budget per method, on F_tau of one WCA packing at (z = 5, tau = 0)
and (z = 6, tau = 0.9 tau_m) (``tau_m = yield_stress(net).tau_max``):

* cost per kernel step (CHR step or billiard trajectory) and per bounce;
* integrated autocorrelation time of ``g = |x - xbar|^2`` (``xbar`` the mean
  of an equilibration run) in steps and in CPU-seconds;
* ESS of g per CPU-second, and its ratio to CHR (pilot-rotated basis, the
  CHR as the driver runs it with ``rounding="pilot"``) measured in the
  same run.

Methods: billiard with fixed ``m`` in (1, 2, 4, 8, 16), billiard with the
burn-in tuning of ``m``, billiard with pilot rounding, billiard with a
float32 projector, CHR without and with pilot rounding.

CHR's autocorrelation time of g at this size is far longer than the budget,
so its ESS (Geyer's initial monotone sequence, over 2 chains) is an upper
bound and the ratios are lower bounds; the output says so.

Run from the repository root::

    OMP_NUM_THREADS=1 python -m benchmarks.bench_billiard --quick
    OMP_NUM_THREADS=1 python -m benchmarks.bench_billiard --budget 20
    OMP_NUM_THREADS=1 python -m benchmarks.bench_billiard --big 4096:5:0 --budget 900 --jobs 2 --target 0

    # the headline: L at N = 1024, z = 6, 0.9 tau_m to 1 %, R-hat < 1.01,
    # 4 dispersed chains, < 5 min on both cores -> PASS/FAIL (exit status 0/1)
    OMP_NUM_THREADS=1 python -m benchmarks.bench_billiard --big 1024:6:0.9 --budget 300 --jobs 2
    OMP_NUM_THREADS=1 python -m benchmarks.bench_billiard --big 1024:6:0.9 --budget 300 --jobs 2 --rounding dikin
    # the L table: z in {4.5, 5, 5.5, 6} x tau in {0, 0.9 tau_m}, each to 1 %
    # (or --budget s), with error, R-hat, wall time and PASS/FAIL
    OMP_NUM_THREADS=1 python -m benchmarks.bench_billiard --table --budget 300 --jobs 2

Polytopes (with their affine hull) are cached in ``benchmarks/out/cache/``;
results go to ``benchmarks/out/bench_billiard.csv`` (``--big``:
``bench_billiard_big_N*_z*_t*_jobs*.csv``; ``--table``:
``bench_billiard_L_table_N{N}.csv`` and ``.md``).  CPU times are
``time.process_time`` on a machine shared by several users: noisy.
"""

from __future__ import annotations

import time

import numpy as np

from .common import (OUT, SAMPLER_CASES, argument_parser, case_label, command_line, force_space_case,
                      parse_cases, write_csv)


# ------------------------------------------------------------------ kernel-level runs
def equilibrate(geom, n_traj: int, rng):
    """A billiard run (m = 4) from the Chebyshev centre: (x_end, samples)."""
    from polytope.sampling import KERNELS

    k = KERNELS["billiard"](geom, tune=False)
    x = geom.center.copy()
    out = np.empty((n_traj, geom.n_free))
    k.run(x, n_traj, 1, rng, out)
    return x, out


def timed_chain(kernel, x, budget, thin, rng, c, block=8):
    """Run one chain for ``budget`` CPU-seconds; return (g trace, cpu, counters)."""
    n = x.size
    out = np.empty((block, n))
    gs, cnt = [], {}
    t0 = time.process_time()
    while time.process_time() - t0 < budget:
        r = kernel.run(x, block, thin, rng, out)
        for k_, v in r.items():
            if isinstance(v, (int, float)):
                cnt[k_] = cnt.get(k_, 0) + v
        gs.append(((out - c) ** 2).sum(axis=1))
    return np.concatenate(gs), time.process_time() - t0, cnt


def tau_int(traces):
    """Integrated autocorrelation time (in kept samples) from equal-length traces."""
    from polytope.sampling import diagnostics as dg

    k = min(t.size for t in traces)
    draws = np.stack([t[:k] for t in traces])
    ess = dg.ess_mean(draws)
    return draws.size / ess, ess, draws.size


# ------------------------------------------------------------------ main
def run_case(label, F, info, budget, methods, chains=2, seed=0):
    from polytope.sampling import KERNELS, build_geometry
    from polytope.sampling.rounding import pilot_rounding

    geom = build_geometry(F)
    rng = np.random.default_rng(seed)
    x_eq, pilot = equilibrate(geom, 150 if budget < 10 else 400, rng)
    c = pilot[pilot.shape[0] // 3:].mean(axis=0)
    T = pilot_rounding(geom, pilot[pilot.shape[0] // 3:])
    geom_r = geom.with_rounding(T)
    rows = []
    print(f"\n== {label}: n_free={geom.n_free} D={geom.D} r_cheb={geom.r_cheb:.4g} "
          f"tau={info['tau']:.4g} (tau_max {info['tau_max']:.4g})", flush=True)
    for name in methods:
        if name.startswith("billiard"):
            opts = {"tune": False}
            g_ = geom
            if name.startswith("billiard_m"):
                opts["m"] = float(name[len("billiard_m"):])
            elif name == "billiard_f32":
                opts["p_dtype"] = "float32"
            elif name == "billiard_pilot":
                g_ = geom_r
            elif name == "billiard_tuned":
                opts = {"tune": True}
            kern = KERNELS["billiard"](g_, **opts)
            if name == "billiard_tuned":
                # the driver's burn-in schedule: 20 blocks of 10 trajectories
                xb = x_eq.copy()
                ob = np.empty((10, geom.n_free))
                for i in range(20):
                    kern.adapt(kern.run(xb, 10, 1, rng, ob), (i + 1) / 20)
                kern = KERNELS["billiard"](g_, **kern.params)
            thin, block = 1, 8
        else:
            g_ = geom_r if name == "chr_pilot" else geom
            kern = KERNELS["chr"](g_)
            thin, block = geom.D, 16
        # warm up (compile, caches) outside the timing
        kern.run(x_eq.copy(), 1, thin, np.random.default_rng(99), np.empty((1, geom.n_free)))
        traces, cpu, cnt = [], 0.0, {}
        for ch in range(chains):
            t_, cpu_, cnt_ = timed_chain(kern, x_eq.copy(), budget, thin, np.random.default_rng(1000 + ch), c, block)
            traces.append(t_)
            cpu += cpu_
            for k_, v in cnt_.items():
                cnt[k_] = cnt.get(k_, 0) + v
        tau_s, ess, nsamp = tau_int(traces)
        steps = cnt.get("steps", nsamp * thin)
        cpu_per_sample = cpu / sum(t.size for t in traces)
        row = {
            "case": label, "method": name, "n_free": geom.n_free, "D": geom.D,
            "m": getattr(kern, "m", ""),
            "cpu_s": cpu, "samples": nsamp, "steps": steps,
            "us_per_step": 1e6 * cpu / steps,
            "bounces_per_traj": cnt.get("bounces", 0) / steps if "bounces" in cnt else "",
            "us_per_bounce": 1e6 * cpu / cnt["bounces"] if cnt.get("bounces") else "",
            "tau_int_samples": tau_s, "tau_int_cpu_s": tau_s * cpu_per_sample,
            "ess": ess, "ess_per_cpu_s": ess / cpu,
            "g_mean": float(np.mean(np.concatenate(traces))),
            "max_clip": cnt.get("max_clip", ""), "max_resync": cnt.get("max_resync", ""),
        }
        rows.append(row)
        print(f"{name:16s} m={row['m']!s:5s} {row['us_per_step']:10.1f} us/step "
              f"{row['us_per_bounce'] if row['us_per_bounce'] == '' else round(row['us_per_bounce'], 2)!s:>7s} us/bounce "
              f"tau_int={tau_s:8.2f} samples = {row['tau_int_cpu_s']:8.3f} CPU-s  "
              f"ESS/CPU-s={row['ess_per_cpu_s']:9.3f}  <g>={row['g_mean']:.5g}", flush=True)
    ref = {r["method"]: r["ess_per_cpu_s"] for r in rows}
    base = ref.get("chr_pilot", ref.get("chr"))
    for r in rows:
        r["ratio_vs_chr_pilot"] = r["ess_per_cpu_s"] / base if base else ""
    print("ESS/CPU-s relative to chr_pilot (CHR's ESS is an upper bound: ratios are lower bounds):")
    print("  " + ", ".join(f"{r['method']}: {r['ratio_vs_chr_pilot']:.1f}x" for r in rows))
    return rows


def run_big(N, z, tf, budget, route, jobs, probe=False, *, chains=4, target=0.01, limit=300.0, seed=1,
            method="auto", rounding=None):
    """L of one force space through ``polytope.sample`` with its defaults.

    ``sample(F, method, chains=chains, jobs=jobs, time_budget=budget,
    target="L", target_rel_error=target, rng=seed)`` (``"auto"``: the
    billiard walk for dim > 50): dispersed starts, adaptive burn-in, tuned
    trajectory length; the run stops once L is known
    to ``target`` (relative) *and* the chains have converged (split R-hat
    < 1.01, bulk ESS >= 400), or when ``budget`` seconds are spent
    (``target=0``: always the full budget).  ``route`` other than ``"auto"``
    is passed as the billiard's ``route`` option, ``rounding`` (e.g.
    ``"dikin"``) as the sampler's rounding; ``probe`` adds the
    per-bounce cost of the dense and sparse routes (kernel internals).

    The verdict is PASS iff converged, R-hat < 1.01, relative error of L
    <= ``target`` and the sampling wall time <= ``limit`` seconds.

    Returns
    -------
    list of dict (CSV rows); the last is the sampling run.
    """
    import warnings

    from polytope.sampling import KERNELS, build_geometry, sample

    t0 = time.perf_counter()
    F, info = force_space_case(N, z, tf)
    t_build = time.perf_counter() - t0
    geom = build_geometry(F)
    case = f"N{N}_z{z:g}_tau{tf:g}"
    print(f"\n== N={N} z={info['z']:.3f} tau={info['tau']:.4g} ({tf:g} tau_m): n_free={geom.n_free} "
          f"D={geom.D} r_cheb={geom.r_cheb:.4g} (load/build {t_build:.0f} s)", flush=True)
    rows = []
    for rt in ("dense", "sparse") if probe else ():
        t = time.perf_counter()
        k = KERNELS["billiard"](geom, tune=False, route=rt)
        t_init = time.perf_counter() - t
        x = geom.center.copy()
        rng = np.random.default_rng(0)
        k.run(x, 1, 1, rng, np.empty((1, geom.n_free)))
        c0 = time.process_time()
        cnt = k.run(x, 2, 1, rng, np.empty((2, geom.n_free)))
        dc = time.process_time() - c0
        extra = f" nnz(L+U)={k._sparse.nnz_factor}" if rt == "sparse" else ""
        print(f"  route={rt:6s} init {t_init:6.1f} s  {1e6 * dc / cnt['bounces']:8.1f} us/bounce  "
              f"{cnt['bounces'] / 2:.0f} bounces/trajectory{extra}", flush=True)
        rows.append({"case": case, "method": f"billiard_{rt}", "n_free": geom.n_free,
                     "D": geom.D, "us_per_bounce": 1e6 * dc / cnt["bounces"], "init_s": t_init})
    kw = {} if route == "auto" else {"options": {"route": route}}
    if rounding is not None:
        kw["rounding"] = rounding
    if target:
        kw.update(target="L", target_rel_error=target)
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        r = sample(F, method, chains=chains, time_budget=budget, jobs=jobs, rng=seed, **kw)
    L, Lse = r.L, r.L_stderr
    rel = Lse / L
    ok = bool(r.converged and r.rhat < 1.01 and rel <= (target or np.inf) and r.wall_time <= limit)
    verdict = "PASS" if ok else "FAIL"
    print(f"  sample({r.method!r}, chains={chains}, jobs={jobs}, time_budget={budget:g}, target_rel_error={target or None}): "
          f"L = {L:.5f} +- {Lse:.3g} (rel {rel:.2e}), R-hat {r.rhat:.4f}, ESS {r.ess:.0f}, "
          f"{r.n_steps} trajectories/chain, stopped by {r.stopped_by}, wall {r.wall_time:.0f} s "
          f"(+ {t_build:.0f} s load), cpu {r.cpu_time:.0f} s (parent only), converged={r.converged}", flush=True)
    print(f"  {verdict}: target rel error <= {target or 'n/a'}, split R-hat < 1.01, {chains} dispersed chains, "
          f"wall <= {limit:g} s", flush=True)
    rows.append({"case": case, "method": f"sample_{r.method}", "rounding": str(rounding), "N": N, "z": info["z"], "tau": info["tau"],
                 "tau_frac": tf, "n_free": geom.n_free, "D": geom.D, "chains": chains, "jobs": jobs,
                 "budget_s": budget, "target_rel_error": target, "L": L, "L_stderr": Lse, "rel_err": rel,
                 "rhat": r.rhat, "ess": r.ess, "n_steps_per_chain": r.n_steps, "stopped_by": r.stopped_by,
                 "wall_s": r.wall_time, "cpu_s_parent": r.cpu_time, "load_s": t_build,
                 "converged": r.converged, "n_warnings": len(w), "verdict": verdict,
                 "m_per_chain": str([p.get("m") for p in r.state.kernel_params])})
    return rows


TABLE_Z = (4.5, 5.0, 5.5, 6.0)
TABLE_TAU = (0.0, 0.9)


def run_table(N, zs, tfs, budget, jobs, *, chains=4, target=0.01, limit=300.0, method="auto"):
    """The L table: ``run_big`` for every (z, tau_frac); writes CSV + markdown."""
    t0 = time.perf_counter()
    rows = []
    for z in zs:
        for tf in tfs:
            rows.append(run_big(N, z, tf, budget, "auto", jobs, chains=chains, target=target, limit=limit,
                                method=method)[-1])
    OUT.mkdir(parents=True, exist_ok=True)
    csv_path = OUT / f"bench_billiard_L_table_N{N}.csv"
    write_csv(csv_path, rows)
    lines = [f"# L at N = {N} (`sample(F, {method!r})` defaults, {chains} dispersed chains, jobs = {jobs})", "",
             f"Command: `{command_line('bench_billiard')}`", "",
             f"Each run stops at a relative error of L <= {target or 'n/a'} with R-hat < 1.01 and ESS >= 400, "
             f"or after {budget:g} s wall. PASS = converged, R-hat < 1.01, rel. error <= target, wall <= {limit:g} s. "
             "Errors of non-converged runs are inf (the sampler's contract). Wall time of `sample` only "
             "(polytopes cached). Shared, loaded machine: noisy.", "",
             "| z | tau/tau_m | tau | D | L | stderr | rel | R-hat | ESS | wall s | stopped by | verdict |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['z']:.3f} | {r['tau_frac']:g} | {r['tau']:.4g} | {r['D']} | {r['L']:.4f} | "
                     f"{r['L_stderr']:.3g} | {r['rel_err']:.2e} | {r['rhat']:.4f} | {r['ess']:.0f} | "
                     f"{r['wall_s']:.0f} | {r['stopped_by']} | {r['verdict']} |")
    head = [r for r in rows if abs(r["z"] - 6) < 0.1 and r["tau_frac"] == 0.9]
    if head:
        h = head[0]
        lines += ["", f"Headline (N = {N}, z = 6, 0.9 tau_m, 1 %, R-hat < 1.01, {chains} chains, < {limit:g} s): "
                      f"**{h['verdict']}** (L = {h['L']:.4f} ± {h['L_stderr']:.3g}, rel {h['rel_err']:.2e}, "
                      f"R-hat {h['rhat']:.4f}, {h['wall_s']:.0f} s wall)."]
    lines += ["", f"Total wall time {time.perf_counter() - t0:.0f} s (including polytope builds)."]
    md = "\n".join(lines) + "\n"
    (OUT / f"bench_billiard_L_table_N{N}.md").write_text(md)
    print("\n" + md)
    print(f"wrote {csv_path} and .md")
    return rows


def main(argv=None):
    ap = argument_parser("bench_billiard", __doc__)
    ap.add_argument("--quick", action="store_true", help="short budget, fewer methods")
    ap.add_argument("--budget", type=float, default=None,
                    help="CPU-s per chain per method; --big/--table: wall s cap of each sample() call (default 300)")
    ap.add_argument("--method", default="auto", help="--big/--table: sampling method (auto: billiard for dim > 50)")
    ap.add_argument("--N", type=int, default=1024)
    ap.add_argument("--cases", default=",".join(f"{z:g}:{t:g}" for z, t in SAMPLER_CASES),
                    help="z:tau_frac pairs")
    ap.add_argument("--methods", default=None)
    ap.add_argument("--big", default=None, metavar="N:z:tau_frac",
                    help="instead: L of one force space via sample() with PASS/FAIL, e.g. 1024:6:0.9")
    ap.add_argument("--table", action="store_true",
                    help="instead: the L table at --N for z in --zs and tau/tau_m in --tau-fracs via sample()")
    ap.add_argument("--zs", default=",".join(f"{v:g}" for v in TABLE_Z), help="--table: z values")
    ap.add_argument("--tau-fracs", default=",".join(f"{v:g}" for v in TABLE_TAU), help="--table: tau/tau_m values")
    ap.add_argument("--target", type=float, default=0.01,
                    help="--big/--table: stop at this relative error of L (and convergence); 0: full budget")
    ap.add_argument("--limit", type=float, default=300.0, help="--big/--table: wall seconds allowed for PASS")
    ap.add_argument("--chains", type=int, default=4, help="--big/--table: chains (dispersed starts)")
    ap.add_argument("--route", default="auto", help="billiard route for --big (auto: the sampler's choice)")
    ap.add_argument("--rounding", default=None, help="--big: the sampler's rounding (e.g. dikin; default none)")
    ap.add_argument("--jobs", type=int, default=1, help="--big/--table: processes for the chains (2: both cores)")
    ap.add_argument("--probe", action="store_true", help="--big: also time a bounce of the dense and sparse routes")
    a = ap.parse_args(argv)
    if a.table:
        run_table(a.N, [float(v) for v in a.zs.split(",")], [float(v) for v in a.tau_fracs.split(",")],
                  a.budget or 300.0, a.jobs, chains=a.chains, target=a.target, limit=a.limit,
                  method=a.method)
        return 0
    if a.big:
        N, z, tf = a.big.split(":")
        rows = run_big(int(N), float(z), float(tf), a.budget or 300.0, a.route, a.jobs,
                       probe=a.probe, chains=a.chains, target=a.target, limit=a.limit,
                       method=a.method, rounding=a.rounding)
        OUT.mkdir(parents=True, exist_ok=True)
        tag = "" if a.rounding is None else f"_{a.rounding}"
        path = OUT / f"bench_billiard_big_N{N}_z{z}_t{tf}_jobs{a.jobs}{tag}.csv"
        write_csv(path, rows)
        print(f"\nwrote {path}")
        return 0 if rows[-1]["verdict"] == "PASS" else 1
    budget = a.budget if a.budget is not None else (4.0 if a.quick else 15.0)
    if a.methods:
        methods = a.methods.split(",")
    elif a.quick:
        methods = ["billiard_m2", "billiard_m4", "billiard_m8", "billiard_pilot", "chr_pilot"]
    else:
        methods = ["billiard_m1", "billiard_m2", "billiard_m4", "billiard_m8", "billiard_m16",
                   "billiard_tuned", "billiard_pilot", "billiard_f32", "chr", "chr_pilot"]
    rows = []
    for z, tf in parse_cases(a.cases):
        F, info = force_space_case(a.N, z, tf)
        rows += run_case(case_label(a.N, z, tf), F, info, budget, methods)
    path = OUT / ("bench_billiard_quick.csv" if a.quick else "bench_billiard.csv")
    write_csv(path, rows)
    print(f"\nwrote {path}")


if __name__ == "__main__":
    raise SystemExit(main())
