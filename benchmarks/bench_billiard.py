"""Billiard walk against coordinate hit-and-run on N = 1024 force spaces (issue 5).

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

Run::

    OMP_NUM_THREADS=1 python benchmarks/bench_billiard.py --quick      # ~3 min
    OMP_NUM_THREADS=1 python benchmarks/bench_billiard.py --budget 20   # ~15 min
    OMP_NUM_THREADS=1 python benchmarks/bench_billiard.py --big 4096:5:0 --budget 900 --jobs 2

Polytopes (with their affine hull) are cached in ``benchmarks/out/cache/``;
results go to ``benchmarks/out/bench_billiard.csv``.  CPU times are
``time.process_time`` on a machine shared by several users: noisy.
"""

from __future__ import annotations

import argparse
import csv
import pickle
import sys
import time
from pathlib import Path

import numpy as np

OUT = Path(__file__).resolve().parent / "out"
CACHE = OUT / "cache"


# ------------------------------------------------------------------ cases
def force_space_case(N: int, z: float, tau_frac: float, *, seed: int | None = None):
    """F_tau at ``tau = tau_frac * tau_max`` of one WCA packing (cached on disk).

    Returns ``(F, info)`` with ``info = {"tau": .., "tau_max": .., "z": ..}``.
    """
    import yielding

    seed = int(1000 * z) + N if seed is None else seed
    CACHE.mkdir(parents=True, exist_ok=True)
    path = CACHE / f"F_N{N}_z{z:g}_t{tau_frac:g}_s{seed}.pkl"
    if path.exists():
        with open(path, "rb") as fh:
            return pickle.load(fh)
    pk_path = CACHE / f"packing_N{N}_z{z:g}_s{seed}.npz"
    if pk_path.exists():
        pk = yielding.load_packing(pk_path)
    else:
        pk = yielding.generate_packing(N, z=z, rng=seed)
        pk.save(pk_path)
    net = yielding.contact_network(pk)
    ys = yielding.yield_stress(net)
    tau = tau_frac * ys.tau_max
    F = yielding.force_space(net, tau, interval=ys)
    F.hull  # noqa: B018  (cached_property: computed once, pickled with F)
    info = {"tau": float(tau), "tau_max": float(ys.tau_max), "z": float(net.z),
            "n_particles": int(net.n_particles)}
    with open(path, "wb") as fh:
        pickle.dump((F, info), fh)
    return F, info


def equilibrate(geom, n_traj: int, rng):
    """A billiard run (m = 4) from the Chebyshev centre: (x_end, samples)."""
    from polytope.sampling.kernels.billiard import BilliardKernel

    k = BilliardKernel(geom, tune=False)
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
    from polytope.sampling.geometry import build_geometry
    from polytope.sampling.kernels import KERNELS
    from polytope.sampling.kernels import billiard as bmod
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


def run_big(N, z, tf, budget, route, jobs, probe=True):
    """L of one large force space through ``polytope.sample`` (the driver's
    defaults: 4 dispersed chains, tuned m), plus the per-bounce cost of the
    dense and sparse routes side by side."""
    import warnings

    from polytope.sampling import sample
    from polytope.sampling.geometry import build_geometry
    from polytope.sampling.kernels.billiard import BilliardKernel

    t0 = time.perf_counter()
    F, info = force_space_case(N, z, tf)
    t_build = time.perf_counter() - t0
    geom = build_geometry(F)
    print(f"\n== N={N} z={info['z']:.3f} tau={info['tau']:.4g}: n_free={geom.n_free} D={geom.D} "
          f"r_cheb={geom.r_cheb:.4g} (build {t_build:.0f} s)", flush=True)
    rows = []
    for rt in ("dense", "sparse") if probe else ():
        t = time.perf_counter()
        k = BilliardKernel(geom, tune=False, route=rt)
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
        rows.append({"case": f"N{N}_z{z:g}_tau{tf:g}", "method": f"billiard_{rt}", "n_free": geom.n_free,
                     "D": geom.D, "us_per_bounce": 1e6 * dc / cnt["bounces"], "init_s": t_init})
    with warnings.catch_warnings(record=True):
        warnings.simplefilter("always")
        r = sample(F, "billiard", chains=4, time_budget=budget, jobs=jobs, rng=1,
                   options={"route": route})
    L = float(np.sqrt(r.mean_sq_distance))
    Lse = 0.5 * r.mean_sq_distance_stderr / L
    print(f"  sample(route={route}, jobs={jobs}, time_budget={budget}): L = {L:.5f} +- {Lse:.5f} "
          f"(rel {Lse / L:.2e}), R-hat {r.rhat:.4f}, ESS {r.ess:.0f}, {r.n_steps} trajectories/chain, "
          f"wall {r.wall_time:.0f} s, cpu {r.cpu_time:.0f} s, converged={r.converged}, "
          f"m per chain {[p.get('m') for p in r.state.kernel_params]}", flush=True)
    rows.append({"case": f"N{N}_z{z:g}_tau{tf:g}", "method": f"sample_{route}", "n_free": geom.n_free,
                 "D": geom.D, "L": L, "L_stderr": Lse, "rhat": r.rhat, "ess": r.ess,
                 "wall_s": r.wall_time, "cpu_s": r.cpu_time, "converged": r.converged})
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="short budget, fewer methods")
    ap.add_argument("--budget", type=float, default=None, help="CPU-s per chain per method")
    ap.add_argument("--N", type=int, default=1024)
    ap.add_argument("--cases", default="5:0,6:0.9", help="z:tau_frac pairs")
    ap.add_argument("--methods", default=None)
    ap.add_argument("--big", default=None, metavar="N:z:tau_frac",
                    help="instead: L of one large force space via sample(), e.g. 4096:5:0")
    ap.add_argument("--route", default="auto", help="billiard route for --big")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--skip-probe", action="store_true", help="--big: skip the per-bounce route timing")
    a = ap.parse_args(argv)
    if a.big:
        N, z, tf = a.big.split(":")
        rows = run_big(int(N), float(z), float(tf), a.budget or 600.0, a.route, a.jobs,
                       probe=not a.skip_probe)
        OUT.mkdir(parents=True, exist_ok=True)
        path = OUT / f"bench_billiard_big_N{N}_z{z}_t{tf}_jobs{a.jobs}.csv"
        with open(path, "w", newline="") as fh:
            keys = list(dict.fromkeys(k_ for r in rows for k_ in r))
            w = csv.DictWriter(fh, fieldnames=keys)
            w.writeheader()
            w.writerows(rows)
        print(f"\nwrote {path}")
        return 0
    budget = a.budget if a.budget is not None else (4.0 if a.quick else 15.0)
    if a.methods:
        methods = a.methods.split(",")
    elif a.quick:
        methods = ["billiard_m2", "billiard_m4", "billiard_m8", "billiard_pilot", "chr_pilot"]
    else:
        methods = ["billiard_m1", "billiard_m2", "billiard_m4", "billiard_m8", "billiard_m16",
                   "billiard_tuned", "billiard_pilot", "billiard_f32", "chr", "chr_pilot"]
    rows = []
    for case in a.cases.split(","):
        z, tf = (float(s) for s in case.split(":"))
        F, info = force_space_case(a.N, z, tf)
        rows += run_case(f"N{a.N}_z{z:g}_tau{tf:g}tau_m", F, info, budget, methods)
    OUT.mkdir(parents=True, exist_ok=True)
    path = OUT / ("bench_billiard_quick.csv" if a.quick else "bench_billiard.csv")
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print(f"\nwrote {path}")


if __name__ == "__main__":
    sys.exit(main())
